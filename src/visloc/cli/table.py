"""``visloc table``: reproduce the paper's Table I (or any sweep) and report it side by side."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from visloc.errors import UserError

DEFAULT_OUT = "visloc-table"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "table", help="run a sweep (maps x teams x seeds) and report it beside the paper's Table I",
        description="Run every env x team size x seed of the grid, plus one odometry-only "
                    "baseline run per env and seed (smallest team of the grid), appending each "
                    "finished run to DIR/runs.jsonl; rerunning with the same --out skips the "
                    "runs already there. Then write DIR/table.md, DIR/table.csv and PNG plots "
                    "with visloc's numbers beside the paper's.")
    p.add_argument("--envs", default="E1,E2,E3", metavar="E1,E2,...",
                   help="comma-separated built-ins or environment files (default: E1,E2,E3)")
    p.add_argument("--robots", default="4,8,12,16,20,24", metavar="N,N,...",
                   help="team sizes, each >= 2 (default: 4,8,12,16,20,24)")
    p.add_argument("--seeds", default="5", metavar="N",
                   help="number of seeds per cell: seeds 0..N-1 (default: 5)")
    p.add_argument("--steps", default="1500", metavar="K",
                   help="steps per run (default: 1500, as in the paper)")
    p.add_argument("--mode", choices=["fixpoint", "paper"], default="fixpoint",
                   help="update: vectorized fixpoint (default) or the paper's sequential pass")
    p.add_argument("--errors", choices=["uniform", "bounds"], default="uniform",
                   help="sensor errors uniform within their bounds (default) or at ±bound")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the odometry-only baseline runs")
    p.add_argument("--jobs", default=None, metavar="N",
                   help="worker processes (default: all cores; 1 = serial in this process); "
                        "with --scheduler local, the number of Dask workers")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed cluster: a scheduler address "
                        "(tcp://host:8786) or 'local' for a LocalCluster on this machine "
                        "(needs the optional extra visloc[dask])")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output directory (default: {DEFAULT_OUT}/)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=run)


def _int(option: str, text: str, minimum: int) -> int:
    try:
        v = int(text.strip())
    except ValueError:
        raise UserError(f"{option} {text}: not an integer") from None
    if v < minimum:
        raise UserError(f"{option} {text}: must be >= {minimum}")
    return v


def _int_list(option: str, text: str, minimum: int) -> list[int]:
    parts = [t for t in text.split(",") if t.strip()]
    if not parts:
        raise UserError(f"{option} {text!r}: needs at least one value")
    out = []
    for t in parts:
        try:
            v = int(t.strip())
        except ValueError:
            raise UserError(f"{option} {text}: {t.strip()!r} is not an integer") from None
        if v < minimum:
            raise UserError(f"{option} {text}: {v} is too small (each value must be "
                            f">= {minimum})")
        out.append(v)
    return out


def run(args: argparse.Namespace) -> int:
    from visloc.experiments.sweep import Grid, check_out_dir, default_jobs, run_grid
    from visloc.experiments.table import make_table, plot_widths_over_time, plot_widths_vs_robots

    envs = [e.strip() for e in args.envs.split(",") if e.strip()]
    if not envs:
        raise UserError(f"--envs {args.envs!r}: needs at least one environment")
    robots = _int_list("--robots", args.robots, 2)
    seeds = _int("--seeds", args.seeds, 1)
    steps = _int("--steps", args.steps, 1)
    jobs = _int("--jobs", args.jobs, 1) if args.jobs is not None else default_jobs()
    out = Path(args.out)
    grid = Grid(envs=envs, robots=robots, seeds=seeds, steps=steps, mode=args.mode,
                errors=args.errors, baseline=not args.no_baseline)
    try:
        grid.resolve()
    except UserError as exc:
        raise UserError(f"--{exc}") from None  # "envs: ..." -> "--envs: ..."
    check_out_dir(out)

    messages: list[str] = []

    def log(msg: str) -> None:
        if msg.startswith("warning: "):
            print(f"visloc table: {msg}", file=sys.stderr)
        else:  # the summary goes into the final line
            messages.append(msg)

    records = run_grid(grid, out=out, jobs=jobs, scheduler=args.scheduler, progress=None,
                       log=log)
    table = make_table(records, envs=list(grid.resolve()), robots=grid.robots)
    _write(out / "table.md", table.to_markdown())
    _write(out / "table.csv", table.to_csv())
    plots = []
    if not args.no_plots:
        plot_widths_vs_robots(table, out / "widths_vs_robots.png")
        plots.append("widths_vs_robots.png")
        if plot_widths_over_time(records, out, out / "widths_over_time.png"):
            plots.append("widths_over_time.png")
    minimal = ", ".join(f"{e} {table.minimal_team(e) or '-'}" for e in table.envs)
    summary = messages[-1] if messages else ""
    print(f"visloc table: {summary}; minimal team {minimal}; wrote {out}/table.md, table.csv"
          + (", " + ", ".join(plots) if plots else ""))
    return 0


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        raise UserError(f"{path}: cannot write: {exc.strerror or exc}") from None
