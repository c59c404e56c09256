"""``python -m visloc``: the command line (same as the ``visloc`` script)."""

import sys

from visloc.cli import main

if __name__ == "__main__":
    sys.exit(main())
