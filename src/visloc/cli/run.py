"""``visloc run``: one simulated pose-tracking run (the paper's experiment), summarized."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from visloc.cli.options import add_estimator_options, estimator_from_args
from visloc.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run", help="simulate robots and track them (paper's experiment)",
        description="Simulate point robots moving randomly (20 cm per step) in an environment "
                    "and track them with guaranteed boxes from odometry, compass and visibility. "
                    "Widths are averaged over robots (and over steps 0..K inclusive for the "
                    "averages), in cm, as in the paper's Table I.")
    p.add_argument("--env", default="E3", metavar="E1|E2|E3|FILE",
                   help="built-in environment or a JSON environment file (default: E3)")
    p.add_argument("--robots", type=int, default=8, help="team size (default: 8)")
    p.add_argument("--steps", type=int, default=1500, help="number of steps K (default: 1500)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--no-visibility", action="store_true",
                   help="odometry and compass only (the paper's baseline; no contraction)")
    p.add_argument("--errors", choices=["uniform", "bounds"], default="uniform",
                   help="sensor errors uniform within their bounds (default) or at ±bound")
    p.add_argument("--json", metavar="PATH", help="also write the summary as JSON to PATH")
    add_estimator_options(p)
    p.set_defaults(func=run)


def format_summary(s: dict, errors: str, total_seconds: float) -> str:
    """The human-readable summary printed by ``visloc run``."""
    vis = "off (odometry + compass only)" if s["mode"] == "odometry" else "on"
    lines = [
        f"env {s['env']}, {s['robots']} robots, {s['steps']} steps, seed {s['seed']}, "
        f"mode {s['mode']}, errors {errors}, visibility {vis}",
        f"  average width   x {s['avg_width_x_cm']:8.1f} cm   y {s['avg_width_y_cm']:8.1f} cm"
        "   (robots x steps 0..K)",
        f"  final width     x {s['final_width_x_cm']:8.1f} cm   y {s['final_width_y_cm']:8.1f} cm",
        f"  iteration time  {s['iteration_ms']:.2f} ms (prediction + contractions), "
        f"run {total_seconds:.1f} s",
        f"  containment     {100 * s['containment']:.3f} % of robot-steps",
        f"  inconsistencies {s['empty_boxes']}",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from visloc.maps.files import resolve_environment
    from visloc.sim import simulate

    if args.robots < 1:
        raise UserError(f"--robots must be at least 1, got {args.robots}")
    if args.steps < 0:
        raise UserError(f"--steps must be >= 0, got {args.steps}")
    estimator = estimator_from_args(args)
    env = resolve_environment(args.env)
    json_path = Path(args.json) if args.json else None
    if json_path is not None and json_path.parent and not json_path.parent.is_dir():
        raise UserError(f"--json {json_path}: directory {json_path.parent} does not exist")
    t0 = time.perf_counter()
    try:
        result = simulate(env, robots=args.robots, steps=args.steps, seed=args.seed,
                          estimator=estimator, visibility=not args.no_visibility,
                          errors=args.errors, record=False, progress=None)
    except ValueError as exc:  # e.g. no room for the robots in a user map
        raise UserError(str(exc)) from None
    total = time.perf_counter() - t0
    summary = result.summary()
    print(format_summary(summary, args.errors, total))
    if json_path is not None:
        try:
            json_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            raise UserError(f"--json {json_path}: cannot write: {exc.strerror or exc}") from None
    return 0
