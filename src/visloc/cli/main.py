"""The ``visloc`` command line: one sub-command per module in :mod:`visloc.commands`.

Each command module defines ``register(subparsers)`` which adds its parser and sets
``func`` (called with the parsed ``argparse.Namespace``, returning an exit code).
Errors meant for the user are raised as :class:`visloc.errors.UserError` and printed as
one clear line (no traceback), exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from visloc._version import __version__
from visloc.errors import UserError

#: Modules that register sub-commands, in the order they appear in ``visloc --help``.
COMMAND_MODULES = [
    "visloc.cli.run",
    "visloc.cli.envs",
    "visloc.cli.table",
    "visloc.cli.plot",
    "visloc.cli.bench",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="visloc",
        description="Guaranteed multi-robot localization from visibility alone.",
    )
    parser.add_argument("--version", action="version", version=f"visloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"visloc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"visloc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
