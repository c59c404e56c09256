"""``visloc bench``: iteration time against the paper and the reference implementation."""

from __future__ import annotations

import argparse
import json
import sys

from visloc.cli.checks import add_force_option, map_inputs
from visloc.cli.options import add_point_options, positive_float, whole_numbers
from visloc.errors import UserError

HEADER = (f"{'env':>5} {'robots':>6} {'pairs':>6} {'in/out':>8} {'fixpoint ms':>12} "
          f"{'paper ms':>9} {'default ms':>11} {'reference ms':>13} {'ref/fix':>8} "
          f"{'ref/paper':>9} {'paper(2013) ms':>14} {'peak MiB':>9}")


#: Columns of the scaling study: first and steady iteration (ms) and their fixpoint sweeps,
#: pair contractions per pair in a steady iteration, candidate segments listed and rows
#: (one segment's contraction of one box) per contraction, the kernels' time per row (ns,
#: candidate search included), the simulator's step (ms), the peak resident memory (MiB).
SCALING_HEADER = (f"{'segments':>8} {'robots':>6} {'pairs':>7} {'first ms':>9} {'sw':>3} "
                  f"{'steady ms':>9} {'sw':>4} {'contr/pair':>10} {'cand':>5} {'rows':>5} "
                  f"{'ns/row':>7} {'sim ms':>7} {'peak MiB':>8}")


def _scaling_row(r: dict) -> str:
    return (f"{r['segments']:>8} {r['robots']:>6} {r['pairs']:>7} {r['first_ms']:>9.0f} "
            f"{r['first_sweeps']:>3} {r['steady_ms']:>9.1f} {r['steady_sweeps']:>4.1f} "
            f"{r['pair_contractions'] / max(r['pairs'], 1):>10.2f} "
            f"{r['candidates_per_pair']:>5.1f} {r['rows_per_pair']:>5.1f} "
            f"{r['row_ns']:>7.0f} {r['sim_ms']:>7.1f} {r['peak_rss_mib']:>8.0f}")


def _note(message: str) -> None:
    print(f"  {message}", file=sys.stderr, flush=True)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="time one estimator iteration against the reference implementation",
        description="Time one estimator iteration (prediction + all contractions) on states "
                    "captured from a simulated run after warm-up: visloc's fixpoint and paper "
                    "modes (no prior) and the scalar reference implementation, side by side on "
                    "the same boxes and readings, and visloc's default estimator (priors) on "
                    "states of its own run, with the paper's times and the peak memory. "
                    "--scaling adds the scaling study: teams up to 1,000 robots on generated "
                    "maps up to 5,000 segments, first and steady iterations timed apart; "
                    "--segments runs the scaling study alone (with --robots as its team "
                    "sizes), e.g. --robots 1000 --segments 5000 for one cell. --point "
                    "particles also times the default estimator with its point estimator "
                    "(the boxes and the particles in one iteration), beside the boxes alone.")
    p.add_argument("--envs", default="E1,E2,E3", help="built-ins or files (default: E1,E2,E3)")
    p.add_argument("--robots", default=None,
                   help="team sizes (default: the paper's 4,...,24; with --segments: "
                        "--scaling-robots)")
    p.add_argument("--repeat", type=int, default=3, help="passes over the captured states")
    p.add_argument("--max-range", type=positive_float("--max-range"), default=None,
                   metavar="R", help="also time the default estimator with visibility limited "
                                     "to R metres (a 'limited' column and its ratio to default)")
    p.add_argument("--fov", type=positive_float("--fov"), default=None, metavar="DEGREES",
                   help="also time the default estimator with a field of view (with or "
                        "without --max-range)")
    p.add_argument("--outliers", type=int, default=None, metavar="Q",
                   help="also time the default estimator tolerating Q wrong readings per robot "
                        "and step (an 'outliers' column and its ratio to default)")
    p.add_argument("--states", type=int, default=5, help="captured states per cell (default 5)")
    p.add_argument("--warmup", type=int, default=100, help="simulated steps before capture")
    p.add_argument("--reference-states", type=int, default=2,
                   help="states timed with the (slow) reference implementation (default 2)")
    p.add_argument("--no-reference", action="store_true", help="skip the reference")
    p.add_argument("--scaling", action="store_true",
                   help="also time teams of --scaling-robots on generated maps of "
                        "--scaling-segments segments (sweeps mode, no prior)")
    p.add_argument("--segments", default=None, metavar="LIST",
                   help="generated map sizes: run only the scaling study, on these maps")
    p.add_argument("--scaling-robots", default="10,100,500,1000",
                   help="team sizes of the scaling study (default 10,100,500,1000)")
    p.add_argument("--scaling-segments", default="100,1000,5000",
                   help="map sizes of the scaling study (default 100,1000,5000)")
    p.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                   help="time each iteration by the wall clock (default) or by the process's "
                        "CPU time, which other processes on a busy machine inflate far less")
    add_point_options(p)  # times the boxes with the point estimate beside the boxes alone
    p.add_argument("--json", metavar="PATH", help="write all records as JSON to PATH")
    add_force_option(p, "the --json file if it exists")
    p.set_defaults(func=run)


def _limits_text(limits: dict) -> str:
    parts = []
    if limits.get("max_range") is not None:
        parts.append(f"range {limits['max_range']:g} m")
    if limits.get("fov") is not None:
        parts.append(f"field of view {limits['fov']:g} deg")
    return ", ".join(parts)


def _row(r: dict) -> str:
    def f(key, fmt):
        v = r.get(key)
        return format(v, fmt) if v is not None else "-"
    return (f"{r['env']:>5} {r['robots']:>6} {r['pairs']:>6} {r['inner']:>3}/{r['outer']:<4} "
            f"{f('fixpoint_ms', '12.2f')} {f('paper_mode_ms', '9.1f')} "
            f"{f('default_ms', '11.2f')} "
            f"{f('reference_ms', '13.1f')} {f('ratio_reference_fixpoint', '8.0f')} "
            f"{f('ratio_reference_paper_mode', '9.1f')} {f('paper_2013_ms', '14')} "
            f"{f('fixpoint_peak_mib', '9.2f')}")


def run(args: argparse.Namespace) -> int:
    from visloc.experiments.bench import bench_cell, scaling_cell
    from visloc.maps.files import resolve_environment
    from visloc.outputs import check_output, write_text

    for name in ("repeat", "states", "reference_states"):
        if getattr(args, name) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.warmup < 0:
        raise UserError(f"--warmup must be >= 0, got {args.warmup}")
    if args.outliers is not None and args.outliers < 1:
        raise UserError(f"--outliers must be >= 1 (0 is the default column), got "
                        f"{args.outliers}")
    if args.particles < 1:
        raise UserError(f"--particles must be >= 1, got {args.particles}")
    only_scaling = args.segments is not None
    robots = whole_numbers(args.robots or "4,8,12,16,20,24", "--robots")
    envs = ([] if only_scaling else
            [resolve_environment(e.strip()) for e in args.envs.split(",") if e.strip()])
    json_path = (check_output(args.json, "--json", overwrite=args.force,
                              inputs=map_inputs(*args.envs.split(",")))
                 if args.json is not None else None)
    if args.scaling or only_scaling:  # checked now, not after the first part of the benchmark
        if only_scaling:
            seg_list = whole_numbers(args.segments, "--segments")
            if min(seg_list) < 4:
                raise UserError(f"--segments: a generated map has at least 4 segments (one "
                                f"square), got {args.segments!r}")
            team_list = (robots if args.robots is not None
                         else whole_numbers(args.scaling_robots, "--scaling-robots"))
        else:
            seg_list = whole_numbers(args.scaling_segments, "--scaling-segments")
            team_list = whole_numbers(args.scaling_robots, "--scaling-robots")
    methods = ("fixpoint", "paper", "default") + (() if args.no_reference else ("reference",))
    limits = None
    if args.max_range is not None or args.fov is not None:
        limits = {"max_range": args.max_range, "fov": args.fov}
    records = []
    if envs:
        if args.clock == "cpu":
            print("times: the process's CPU time per iteration (--clock cpu)", flush=True)
        print(HEADER, flush=True)
    for env in envs:
        for n in robots:
            r = bench_cell(env, n, methods=methods, count=args.states, repeat=args.repeat,
                           warmup=args.warmup, reference_count=args.reference_states,
                           limits=limits, outliers=args.outliers,
                           particles=args.particles if args.point else None,
                           clock=args.clock)
            records.append(r)
            print(_row(r), flush=True)
            if limits:
                print(f"{'':>5} {'':>6} {'':>6} {'':>8} limited ({_limits_text(limits)}): "
                      f"{r['limited_ms']:.2f} ms, {r['ratio_limited_default']:.2f}x default",
                      flush=True)
            if args.outliers:
                print(f"{'':>5} {'':>6} {'':>6} {'':>8} outliers {args.outliers}: "
                      f"{r['outliers_ms']:.2f} ms, {r['ratio_outliers_default']:.2f}x default",
                      flush=True)
            if args.point:
                print(f"{'':>5} {'':>6} {'':>6} {'':>8} boxes + point ({r['particles']} "
                      f"particles): {r['point_ms']:.2f} ms against {r['default_ms']:.2f} ms "
                      f"for the boxes alone, {r['ratio_point_default']:.2f}x", flush=True)
    if args.scaling or only_scaling:
        print(("\n" if envs else "") + "scaling (sweeps mode, no prior, generated maps; "
              "first: from the initial boxes; steady: after the warm-up)", flush=True)
        print(SCALING_HEADER, flush=True)
        for m in seg_list:
            for n in team_list:
                r = scaling_cell(n, m, warmup=min(args.warmup, 20),
                                 count=max(2, args.states // 2), progress=_note)
                records.append(r)
                print(_scaling_row(r), flush=True)
    if json_path is not None:
        write_text(json_path, json.dumps(records, indent=1) + "\n", option="--json",
                   overwrite=args.force)
    return 0
