"""``visloc table``: reproduce the paper's Table I (or any sweep) and report it side by side."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from visloc.cli.checks import check_run_memory, warm_up_kernels
from visloc.cli.options import add_sensor_options, sensor_spec_from_args
from visloc.errors import UserError

DEFAULT_OUT = "visloc-table"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "table", help="run a sweep (maps x teams x seeds) and report it beside the paper's Table I",
        description="Run every env x team size x seed of the grid, plus one odometry-only "
                    "baseline run per env and seed (smallest team of the grid), appending each "
                    "finished run to DIR/runs.jsonl; rerunning with the same --out skips the "
                    "runs already there. Then write DIR/table.md, DIR/table.csv and PNG plots "
                    "with visloc's numbers beside the paper's. With sensor limits (--max-range, "
                    "--fov) every estimator's runs see only within them, and know it; runs "
                    "with other limits in DIR/runs.jsonl are kept but not used.")
    p.add_argument("--envs", default="E1,E2,E3", metavar="E1,E2,...",
                   help="comma-separated built-ins or environment files (default: E1,E2,E3)")
    p.add_argument("--robots", default="2,3,4,8,12,16,20,24", metavar="N,N,...",
                   help="team sizes, each >= 2 (default: 2,3,4,8,12,16,20,24: the paper's "
                        "and the small teams visloc's default estimator tracks)")
    p.add_argument("--seeds", default="5", metavar="N",
                   help="number of seeds per cell: seeds 0..N-1 (default: 5)")
    p.add_argument("--steps", default="1500", metavar="K",
                   help="steps per run (default: 1500, as in the paper)")
    p.add_argument("--estimators", default="paper,default", metavar="NAME,NAME",
                   help="estimators to run, reported side by side: paper (the paper's method: "
                        "sequential pass, no prior), default (visloc's default: fixpoint and "
                        "the region and free-space priors), fixpoint (visloc 0.1: fixpoint, no "
                        "prior); default: paper,default")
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
    add_sensor_options(p)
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
    from visloc.estimate.config import ESTIMATOR_NAMES
    from visloc.experiments.sweep import Grid, check_out_dir, default_jobs, run_grid
    from visloc.experiments.table import (
        make_table,
        plot_widths_over_time,
        plot_widths_vs_robots,
        report,
    )
    from visloc.outputs import staged

    envs = [e.strip() for e in args.envs.split(",") if e.strip()]
    if not envs:
        raise UserError(f"--envs {args.envs!r}: needs at least one environment")
    robots = _int_list("--robots", args.robots, 2)
    seeds = _int("--seeds", args.seeds, 1)
    steps = _int("--steps", args.steps, 1)
    jobs = _int("--jobs", args.jobs, 1) if args.jobs is not None else default_jobs()
    out = Path(args.out)
    names = list(dict.fromkeys(e.strip() for e in args.estimators.split(",") if e.strip()))
    bad = [e for e in names if e not in ESTIMATOR_NAMES]
    if not names or bad:
        raise UserError(f"--estimators {args.estimators!r}: expected names among "
                        f"{', '.join(ESTIMATOR_NAMES)}")
    sensor = sensor_spec_from_args(args)
    try:
        grids = {name: Grid(envs=envs, robots=robots, seeds=seeds, steps=steps, mode=name,
                            errors=args.errors, baseline=not args.no_baseline, sensor=sensor)
                 for name in names}
    except UserError as exc:  # "fov: ..." -> "--fov: ..."
        raise UserError(f"--{exc}") from None
    grid = grids[names[0]]
    try:
        grid.resolve()
    except UserError as exc:
        raise UserError(f"--{exc}") from None  # "envs: ..." -> "--envs: ..."
    check_out_dir(out)
    segments = max(len(e.inner) + len(e.outer) for e in grid.resolve().values())
    check_run_memory(max(robots), steps, record=False, segments=segments)
    # Compile the kernels here, once, before any worker starts (workers then load them from
    # the disk cache): two steps of the grid's largest run with every estimator.
    warm_up_kernels("visloc table", rehearse=lambda: _rehearse(grids, args.errors))

    def log(msg: str) -> None:
        if msg.startswith("warning: "):
            print(f"visloc table: {msg}", file=sys.stderr)
        # the summary line: the final line reports each estimator's counts (stats)

    # every grid first, then the outputs: an interrupted sweep changes none of them
    stats: dict[str, dict] = {name: {} for name in grids}
    done = {name: run_grid(g, out=out, jobs=jobs, scheduler=args.scheduler, progress=None,
                           log=log, stats=stats[name])
            for name, g in grids.items()}
    tables = {}
    plots = []
    with staged() as stage:  # all the outputs replaced together, or none (Ctrl-C)
        for name, g in grids.items():
            records = done[name]
            table = make_table(records, envs=list(g.resolve()), robots=g.robots)
            tables[name] = table
            if not args.no_plots:
                plot_widths_vs_robots(table, stage(out / f"widths_vs_robots_{name}.png"))
                plots.append(f"widths_vs_robots_{name}.png")
                over_time = stage(out / f"widths_over_time_{name}.png")
                if plot_widths_over_time(records, out, over_time):
                    plots.append(f"widths_over_time_{name}.png")
                else:  # no widths saved: no such plot (and nothing to rename)
                    over_time.unlink()
        _write(stage(out / "table.md"), report(tables))
        _write(stage(out / "table.csv"), "".join(
            t.to_csv() if i == 0 else t.to_csv().split("\n", 1)[1]
            for i, t in enumerate(tables.values())))
    minimal = "; ".join(f"{name}: " + ", ".join(f"{e} {t.minimal_team(e) or '-'}"
                                                 for e in t.envs)
                        for name, t in tables.items())
    stale = _remove_stale(out, plots)
    print(f"visloc table: {run_counts(stats, out)}; minimal team {minimal}; wrote "
          f"{out}/table.md, table.csv"
          + (", " + ", ".join(plots) if plots else "")
          + (f"; removed the earlier sweep's {', '.join(stale)}" if stale else ""))
    return 0


def run_counts(stats: dict[str, dict], out: Path) -> str:
    """Each estimator's runs (its grid's, baselines included), run now or already done:
    ``paper 6 runs (4 run now, 2 already done), default 6 runs (2 run now, 4 already done)
    in DIR, 2.1 s`` (``stats``: :func:`~visloc.experiments.sweep.run_grid`'s, by name)."""
    from visloc.text import plural

    parts = [f"{name} {plural(s['runs'], 'run')} ({s['run_now']} run now, {s['resumed']} "
             "already done)" for name, s in stats.items()]
    seconds = sum(s["seconds"] for s in stats.values())
    return f"{', '.join(parts)} in {out}, {seconds:.1f} s"


def _rehearse(grids: dict, errors: str) -> None:
    """Two steps of the largest team on the first map with each grid's estimator (and the
    odometry-only baseline): compiles what the sweep's runs use."""
    from visloc.estimate.config import Estimator
    from visloc.sim import simulate

    for g in grids.values():
        env = next(iter(g.resolve().values()))
        simulate(env, robots=max(g.robots), steps=2, estimator=g.estimator(),
                 errors=errors, record=False)
        if g.baseline:
            simulate(env, robots=min(g.robots), steps=2, estimator=Estimator(priors="none"),
                     visibility=False, errors=errors, record=False)


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all (a temporary file, then a rename)."""
    from visloc.outputs import write_text

    write_text(path, text)


#: Plots a sweep writes into ``--out`` (one per estimator name); see :func:`_remove_stale`.
PLOT_PATTERNS = ("widths_vs_robots*.png", "widths_over_time*.png")


def _remove_stale(out: Path, written: list[str]) -> list[str]:
    """Remove the plots of an earlier sweep that this one did not redraw (``--no-plots``, an
    estimator or a widths plot no longer in the report), so that every plot in ``out``
    matches ``table.md``; return their names. They are derived files: rerunning without
    ``--no-plots`` redraws them from ``runs.jsonl`` in seconds."""
    removed = []
    for pattern in PLOT_PATTERNS:
        for f in sorted(out.glob(pattern)):
            if f.name not in written and f.is_file():
                try:
                    f.unlink()
                except OSError:
                    continue
                removed.append(f.name)
    return removed
