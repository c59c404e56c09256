"""``visloc bench``: iteration time against the paper and the reference implementation."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from visloc.errors import UserError

HEADER = (f"{'env':>5} {'robots':>6} {'pairs':>6} {'in/out':>8} {'fixpoint ms':>12} "
          f"{'paper ms':>9} {'reference ms':>13} {'ref/fix':>8} {'ref/paper':>9} "
          f"{'paper(2013) ms':>14} {'peak MiB':>9}")


def _ints(text: str, option: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UserError(f"{option}: expected comma-separated integers, got {text!r}") from None
    if not vals or any(v < 2 for v in vals):
        raise UserError(f"{option}: every value must be >= 2, got {text!r}")
    return vals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="time one estimator iteration against the reference implementation",
        description="Time one estimator iteration (prediction + all contractions) on states "
                    "captured from a simulated run after warm-up: visloc's fixpoint and paper "
                    "modes and the scalar reference implementation, side by side on the same "
                    "boxes and readings, with the paper's times and the peak memory. "
                    "--scaling adds teams up to 100 robots on generated maps up to 1,000 "
                    "segments.")
    p.add_argument("--envs", default="E1,E2,E3", help="built-ins or files (default: E1,E2,E3)")
    p.add_argument("--robots", default="4,8,12,16,20,24", help="team sizes (default: the paper's)")
    p.add_argument("--repeat", type=int, default=3, help="passes over the captured states")
    p.add_argument("--states", type=int, default=5, help="captured states per cell (default 5)")
    p.add_argument("--warmup", type=int, default=100, help="simulated steps before capture")
    p.add_argument("--reference-states", type=int, default=2,
                   help="states timed with the (slow) reference implementation (default 2)")
    p.add_argument("--no-reference", action="store_true", help="skip the reference")
    p.add_argument("--scaling", action="store_true",
                   help="also time teams of 10..100 robots on generated maps of 100..1000 "
                        "segments (fixpoint mode)")
    p.add_argument("--scaling-robots", default="10,25,50,100")
    p.add_argument("--scaling-segments", default="100,250,500,1000")
    p.add_argument("--json", metavar="PATH", help="write all records as JSON to PATH")
    p.set_defaults(func=run)


def _row(r: dict) -> str:
    def f(key, fmt):
        v = r.get(key)
        return format(v, fmt) if v is not None else "-"
    return (f"{r['env']:>5} {r['robots']:>6} {r['pairs']:>6} {r['inner']:>3}/{r['outer']:<4} "
            f"{f('fixpoint_ms', '12.2f')} {f('paper_mode_ms', '9.1f')} "
            f"{f('reference_ms', '13.1f')} {f('ratio_reference_fixpoint', '8.0f')} "
            f"{f('ratio_reference_paper_mode', '9.1f')} {f('paper_2013_ms', '14')} "
            f"{f('fixpoint_peak_mib', '9.2f')}")


def run(args: argparse.Namespace) -> int:
    from visloc.experiments.bench import bench_cell, generated_environment
    from visloc.maps.files import resolve_environment

    for name in ("repeat", "states", "reference_states"):
        if getattr(args, name) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.warmup < 0:
        raise UserError(f"--warmup must be >= 0, got {args.warmup}")
    robots = _ints(args.robots, "--robots")
    envs = [resolve_environment(e.strip()) for e in args.envs.split(",") if e.strip()]
    if args.json and Path(args.json).is_dir():
        raise UserError(f"--json: {args.json} is a directory")
    methods = ("fixpoint", "paper") if args.no_reference else ("fixpoint", "paper", "reference")
    records = []
    print(HEADER, flush=True)
    for env in envs:
        for n in robots:
            r = bench_cell(env, n, methods=methods, count=args.states, repeat=args.repeat,
                           warmup=args.warmup, reference_count=args.reference_states)
            records.append(r)
            print(_row(r), flush=True)
    if args.scaling:
        seg_list = _ints(args.scaling_segments, "--scaling-segments")
        team_list = _ints(args.scaling_robots, "--scaling-robots")
        print("\nscaling (fixpoint mode, generated maps)", flush=True)
        print(f"{'segments':>8} {'robots':>6} {'pairs':>6} {'pairs*segs':>11} {'ms':>9} "
              f"{'ns/(pair*seg)':>13} {'peak MiB':>9}", flush=True)
        for m in seg_list:
            env = generated_environment(m)
            for n in team_list:
                r = bench_cell(env, n, methods=("fixpoint",), count=max(2, args.states // 2),
                               repeat=1, warmup=min(args.warmup, 20))
                ps = r["pairs"] * r["outer"]
                r.update(scaling=True, pairs_x_segments=ps)
                records.append(r)
                print(f"{r['outer']:>8} {n:>6} {r['pairs']:>6} {ps:>11} "
                      f"{r['fixpoint_ms']:>9.1f} {1e6 * r['fixpoint_ms'] / ps:>13.1f} "
                      f"{r['fixpoint_peak_mib']:>9.1f}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1) + "\n")
    return 0
