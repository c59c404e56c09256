"""``python -m visloc``: the command line (same as the ``visloc`` script)."""

from visloc.cli.main import entry

if __name__ == "__main__":
    entry()
