"""``visloc env info MAP``: how informative a map is (:mod:`visloc.experiments.informativeness`)."""

from __future__ import annotations

import argparse
import json

from visloc.cli.checks import add_force_option, map_inputs
from visloc.errors import UserError


def register_env(env_subparsers: argparse._SubParsersAction) -> None:
    """Add ``visloc env info NAME|FILE [--pairs N] [--json FILE]``."""
    s = env_subparsers.add_parser(
        "info", help="how informative a map's visibility is (numbers from the map alone)",
        description="Numbers computed from the map alone (docs/informativeness.md): the "
                    "informativeness, the mean fraction of a 1 m box's width that one "
                    "visibility reading removes on the weaker axis (boxes around random free "
                    "points, the true reading, one pass of the occlusion contractor; also per "
                    "axis, split by seen / not seen, and as area), the mutual visibility "
                    "(fraction of pairs of free points that see each other) and the free "
                    "fraction of the region. Sampled with a fixed seed: the same map always "
                    "gives the same numbers.")
    s.add_argument("env", metavar="NAME|FILE", help="E1, E2, E3 or a JSON environment file")
    s.add_argument("--pairs", default="2000", metavar="N",
                   help="pairs of free points sampled (default: 2000)")
    s.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    add_force_option(s, "the --json file if it exists")
    s.set_defaults(func=info_cmd)


def info_cmd(args: argparse.Namespace) -> int:
    from visloc.cli.checks import warm_up_kernels
    from visloc.experiments.informativeness import informativeness
    from visloc.maps.files import resolve_environment
    from visloc.outputs import check_output, write_text

    try:
        pairs = int(str(args.pairs).strip())
    except ValueError:
        raise UserError(f"--pairs {args.pairs}: not an integer") from None
    if pairs < 1:
        raise UserError(f"--pairs {args.pairs}: must be >= 1")
    env = resolve_environment(args.env)
    json_path = (check_output(args.json, "--json", overwrite=args.force,
                              inputs=map_inputs(args.env)) if args.json is not None else None)
    warm_up_kernels("visloc env info")
    info = informativeness(env, pairs=pairs)
    print(f"{env.name}: {info.line()}")
    if json_path is not None:
        write_text(json_path, json.dumps(info.to_dict(), indent=2) + "\n", option="--json",
                   overwrite=args.force)
    return 0
