"""The ``visloc`` command line: :func:`main` and one module per sub-command."""

from visloc.cli.main import build_parser, main

__all__ = ["main", "build_parser"]
