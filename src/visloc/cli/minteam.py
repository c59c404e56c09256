"""``visloc min-team``: the smallest team size that tracks in a map (every seed)."""

from __future__ import annotations

import argparse
import json
import sys

from visloc.cli.checks import add_force_option, map_inputs
from visloc.cli.options import add_estimator_options, estimator_from_args
from visloc.errors import UserError

DEFAULT_OUT = "visloc-min-team"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "min-team", help="the smallest team size that tracks in a map (the paper's success "
                         "rule, in every seed)",
        description="Search the smallest team size that tracks in every seed (the paper's "
                    "success rule: both final widths <= 110 cm, or average >= final): sizes "
                    "2, 4, 8, ... up to --max until one tracks, then bisection between the "
                    "last failing and the first tracking size. Assumes success is monotone "
                    "in the team size (not strictly true: every size tried is reported). "
                    "Runs are appended to DIR/runs.jsonl as they finish; rerunning with the "
                    "same --out reuses them (as visloc table does). Estimators: the named "
                    "ones of visloc table -- default (the default options), paper (--mode "
                    "paper), fixpoint (--priors none) -- with the sensor limits given "
                    "(--max-range, --fov, --fov-mount), which are part of the saved runs' "
                    "identity.")
    p.add_argument("--env", required=True, metavar="E1|E2|E3|FILE",
                   help="built-in environment or a JSON environment file")
    p.add_argument("--seeds", default="3", metavar="S",
                   help="seeds 0..S-1 per team size; a size tracks when every seed does "
                        "(default: 3)")
    p.add_argument("--max", default="24", metavar="N", dest="max_robots",
                   help="largest team size tried, >= 2 (default: 24, the paper's largest)")
    p.add_argument("--steps", default="1500", metavar="K",
                   help="steps per run (default: 1500, as in the paper)")
    p.add_argument("--errors", choices=["uniform", "bounds"], default="uniform",
                   help="sensor errors uniform within their bounds (default) or at ±bound")
    p.add_argument("--stop-early", action="store_true",
                   help="run the seeds of a size one by one and stop at the first failing "
                        "seed (cheaper; the size's line then counts only the seeds run)")
    p.add_argument("--jobs", default=None, metavar="N",
                   help="worker processes for the seeds of a size (default: all cores; "
                        "1 = serial in this process)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"directory of the saved runs (default: {DEFAULT_OUT}/)")
    p.add_argument("--json", metavar="FILE", help="also write the search record as JSON")
    add_force_option(p, "the --json file if it exists")
    add_estimator_options(p)
    p.set_defaults(func=run)


def _int(option: str, text: str, minimum: int) -> int:
    try:
        v = int(str(text).strip())
    except ValueError:
        raise UserError(f"{option} {text}: not an integer") from None
    if v < minimum:
        raise UserError(f"{option} {text}: must be >= {minimum}")
    return v


def estimator_name_from_args(args: argparse.Namespace) -> str:
    """The name (``default``, ``paper``, ``fixpoint``) of the estimator the options select,
    sensor limits aside (:func:`sensor_from_estimator_args`); UserError for settings that
    are not a named estimator (the sweep's runs carry a name)."""
    from visloc.estimate.config import ESTIMATOR_NAMES, estimator_name

    est = estimator_from_args(args)
    settings = {k: v for k, v in est.to_dict().items() if k != "sensor"}
    name = estimator_name(settings, ignore_sensor=True)
    if name is None:
        changed = ", ".join(f"{k} {v}" for k, v in settings.items()
                            if v != _defaults().get(k))
        raise UserError(f"the estimator options ({changed}) are not one of the named "
                        f"estimators min-team runs ({', '.join(ESTIMATOR_NAMES)}: the "
                        f"default options, --mode paper, or --priors none)")
    return name


def sensor_from_estimator_args(args: argparse.Namespace):
    """The sensor of the estimator options (:func:`~visloc.cli.options.sensor_spec_from_args`;
    ``--fov-mount`` without ``--fov``: UserError, it would mean nothing)."""
    from visloc.cli.options import sensor_spec_from_args

    return sensor_spec_from_args(args)


def _defaults() -> dict:
    from visloc.estimate.config import Estimator

    return Estimator().to_dict()


def run(args: argparse.Namespace) -> int:
    from visloc.cli.checks import warm_up_kernels
    from visloc.experiments.minteam import min_team
    from visloc.experiments.sweep import check_out_dir, default_jobs
    from visloc.maps.files import resolve_environment
    from visloc.outputs import check_output, write_text

    seeds = _int("--seeds", args.seeds, 1)
    steps = _int("--steps", args.steps, 1)
    max_robots = _int("--max", args.max_robots, 2)
    jobs = _int("--jobs", args.jobs, 1) if args.jobs is not None else default_jobs()
    estimator = estimator_name_from_args(args)
    sensor = sensor_from_estimator_args(args)
    try:
        env = resolve_environment(args.env)
    except UserError as exc:
        raise UserError(f"--env: {exc}") from None
    json_path = (check_output(args.json, "--json", overwrite=args.force,
                              inputs=map_inputs(args.env)) if args.json is not None else None)
    check_out_dir(args.out)
    warm_up_kernels("visloc min-team")

    from visloc.experiments.sweep import sensor_text, spec_limits

    limits = spec_limits(sensor)
    print(f"visloc min-team: {env.name}, {estimator} estimator, {seeds} seed"
          f"{'s' if seeds != 1 else ''}, {steps} steps, sizes 2..{max_robots}"
          + (f", {sensor_text(limits)}" if limits is not None else ""), flush=True)

    def log(msg: str) -> None:
        if msg.startswith("warning: "):
            print(f"visloc min-team: {msg}", file=sys.stderr, flush=True)
        else:
            print(msg, flush=True)

    result = min_team(env, estimator=estimator, seeds=seeds, steps=steps,
                      max_robots=max_robots, errors=args.errors, out=args.out, jobs=jobs,
                      stop_early=args.stop_early, progress=None, log=log, sensor=sensor)
    tried = ", ".join(str(s.robots) for s in result.tried)
    below = (f"; {result.bracket[0]} failed" if result.answer is not None
             and result.bracket[0] >= 2 else "")
    print(f"visloc min-team: minimal team in {env.name}: {result.answer_text()}{below} "
          f"(sizes tried: {tried}; {result.wall_s:.1f} s; runs in {args.out}/)")
    if json_path is not None:
        write_text(json_path, json.dumps(result.to_dict(), indent=2) + "\n", option="--json",
                   overwrite=args.force)
    return 0
