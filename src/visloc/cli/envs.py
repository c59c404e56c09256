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
ENV_COMMAND_MODULES: list[str] = ["visloc.cli.plot", "visloc.cli.envinfo"]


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

    _register_import(env_sub)

    for mod in ENV_COMMAND_MODULES:
        importlib.import_module(mod).register_env(env_sub)


def _env_help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 1


def _counts(env) -> str:
    w, h = env.bounds[2] - env.bounds[0], env.bounds[3] - env.bounds[1]
    from visloc.text import plural

    solid = ("" if env.solid is None
             else f", {plural(len(env.solid), 'solid polygon')}")
    return (f"{plural(len(env.obstacles), 'obstacle')}, {len(env.inner)} inner / "
            f"{plural(len(env.outer), 'outer segment')}{solid}, region {w:g} x {h:g} m")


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
    from visloc.maps.files import check_room, load_environment, validate_environment
    from visloc.maps.occupancy import is_map_yaml

    env = load_environment(args.file)
    if is_map_yaml(args.file):  # a JSON file is validated as it is read
        validate_environment(env, args.file)
    check_room(env, args.file)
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


# ----------------------------------------------------------------------------- env import

def _margin(text: str) -> float:
    """An argparse type: a margin >= 0 metres."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of metres, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a margin >= 0 metres, got {text!r}")
    return v


def _register_import(env_sub: argparse._SubParsersAction) -> None:
    i = env_sub.add_parser(
        "import", help="convert an occupancy-grid map (nav2 YAML) to a JSON polygon map",
        description="Read a ROS map_server / nav2 map (YAML + PGM/PNG image) and write the "
                    "JSON polygon map: obstacles = the non-free cells (as rectangles), inner "
                    "segments E- = the boundary of the occupied cells, outer segments E+ = the "
                    "boundary of the non-free cells, solid = the (grown) non-free cells as "
                    "rectangles, so that free space enclosed by walls stays free "
                    "(docs/occupancy.md). Refuses to overwrite without --force.")
    i.add_argument("map", metavar="MAP.yaml")
    i.add_argument("--out", required=True, metavar="FILE.json", help="the JSON map to write")
    i.add_argument("--force", action="store_true", help="overwrite FILE.json if it exists")
    i.add_argument("--inner-margin", type=_margin, default=0.0, metavar="M",
                   help="shrink E- by M metres, rounded up to whole cells (default 0)")
    i.add_argument("--outer-margin", type=_margin, default=0.0, metavar="M",
                   help="grow E+ by M metres, rounded up to whole cells (default 0)")
    i.add_argument("--name", default=None, help="the map's name (default: the YAML's stem)")
    i.set_defaults(func=import_map)


def import_map(args: argparse.Namespace) -> int:
    from visloc.cli.checks import map_inputs
    from visloc.maps.files import check_room, save_environment, validate_environment
    from visloc.maps.occupancy import is_map_yaml, load_occupancy_map
    from visloc.outputs import check_output

    if not is_map_yaml(args.map):
        raise UserError(f"{args.map}: expected a map YAML file (.yaml or .yml)")
    # never an output equal to an input (the YAML or its image), whatever --force
    check_output(args.out, "--out", overwrite=args.force, inputs=map_inputs(args.map))
    env = load_occupancy_map(args.map, inner_margin=args.inner_margin,
                             outer_margin=args.outer_margin, name=args.name)
    # the checks `visloc env check` makes on the written file, before writing it
    validate_environment(env, args.map)
    check_room(env, args.map)
    path = save_environment(env, args.out, force=args.force)
    print(f"wrote {env.name} to {path} ({_counts(env)})")
    return 0
