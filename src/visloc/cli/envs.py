"""``visloc envs`` (list the built-ins) and ``visloc env check|export`` (environment files).

Extending ``visloc env``: a module listed in :data:`ENV_COMMAND_MODULES` defines
``register_env(env_subparsers)`` and adds its own sub-command to the ``env`` sub-parser
(e.g. ``visloc env show``), setting ``func`` like any command.
"""

from __future__ import annotations

import argparse
import importlib

from visloc.errors import UserError

#: Modules adding ``visloc env <sub-command>`` parsers through ``register_env(subparsers)``.
ENV_COMMAND_MODULES: list[str] = ["visloc.cli.plot"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("envs", help="list the built-in environments",
                              description="List the built-in environments with their segment "
                                          "counts (they match the paper's counts, not its "
                                          "drawings).")
    p.set_defaults(func=list_envs)

    env = subparsers.add_parser("env", help="check, export or show environment files",
                                description="Environment files: check, export, show.")
    env_sub = env.add_subparsers(dest="env_command", metavar="SUBCOMMAND")
    env.set_defaults(func=lambda args: _env_help(env))

    c = env_sub.add_parser("check", help="validate an environment file",
                           description="Validate a JSON environment file; print OK and its "
                                       "counts, or the first error (exit 2).")
    c.add_argument("file", metavar="FILE")
    c.set_defaults(func=check)

    x = env_sub.add_parser("export", help="write a built-in environment to a JSON file",
                           description="Write a built-in environment (obstacles, inner and outer "
                                       "segments) to FILE; refuses to overwrite without --force.")
    x.add_argument("name", metavar="NAME", help="E1, E2 or E3")
    x.add_argument("file", metavar="FILE")
    x.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    x.set_defaults(func=export)

    for mod in ENV_COMMAND_MODULES:
        importlib.import_module(mod).register_env(env_sub)


def _env_help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 1


def _counts(env) -> str:
    w, h = env.bounds[2] - env.bounds[0], env.bounds[3] - env.bounds[1]
    return (f"{len(env.obstacles)} obstacles, {len(env.inner)} inner / {len(env.outer)} outer "
            f"segments, region {w:g} x {h:g} m")


def list_envs(args: argparse.Namespace) -> int:
    from visloc.maps.builtins import BUILTIN_NAMES, PAPER_COUNTS, builtin_environment

    print(f"{'name':<5} {'obstacles':>9} {'inner':>6} {'outer':>6}  {'paper E-/E+':>11}  region")
    for name in BUILTIN_NAMES:
        env = builtin_environment(name)
        pi, po = PAPER_COUNTS[name]
        w, h = env.bounds[2] - env.bounds[0], env.bounds[3] - env.bounds[1]
        print(f"{name:<5} {len(env.obstacles):>9} {len(env.inner):>6} {len(env.outer):>6}  "
              f"{f'{pi}/{po}':>11}  {w:g} x {h:g} m")
    return 0


def check(args: argparse.Namespace) -> int:
    from visloc.maps.files import load_environment

    env = load_environment(args.file)
    print(f"{args.file}: OK: {env.name!r}, {_counts(env)}")
    return 0


def export(args: argparse.Namespace) -> int:
    from visloc.maps.builtins import builtin_environment
    from visloc.maps.files import save_environment

    env = builtin_environment(args.name)
    try:
        path = save_environment(env, args.file, force=args.force)
    except UserError:
        raise
    print(f"wrote {env.name} to {path} ({_counts(env)})")
    return 0
