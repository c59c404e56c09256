"""``visloc track``: replay a recorded log through the estimator; boxes as CSV and TUM."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

from visloc.cli.options import (
    SENSOR_FLAGS,
    add_estimator_options,
    estimator_from_args,
    sensor_spec_from_args,
)
from visloc.core.conditions import SensorSpec


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "track", help="track the robots of a recorded log (JSON Lines)",
        description="Replay a visloc log (docs/logs.md) through the estimator and print the "
                    "same summary as 'visloc run' (containment only when the log has the "
                    "truth). Writes the boxes of every step as CSV (--out), the summary as "
                    "JSON (--json) and the box centres as TUM trajectories (--tum). When the "
                    "log's header states the sensor's limits (visloc simulate --max-range, "
                    "--fov), the estimator uses them, except those given as options.")
    p.add_argument("log", metavar="LOG", help="the log file (e.g. run.jsonl)")
    p.add_argument("--env", metavar="E1|E2|E3|FILE", default=None,
                   help="the map (default: the log's 'env')")
    p.add_argument("--out", metavar="CSV",
                   help="write the boxes: step,robot,x_lo,x_hi,y_lo,y_hi[,inside]")
    p.add_argument("--json", metavar="PATH", help="write the summary as JSON to PATH")
    p.add_argument("--tum", metavar="DIR",
                   help="write box centres per robot as TUM trajectories in DIR "
                        "(robot_<i>.tum; truth_<i>.tum when the log has the truth)")
    p.add_argument("--force", action="store_true", help="replace output files that exist")
    p.add_argument("--no-visibility", action="store_true",
                   help="odometry and compass only, without priors unless --priors is given "
                        "(ignore the visibility readings)")
    add_estimator_options(p)
    p.set_defaults(func=run)


def summary_text(s: dict, errors: str, total_seconds: float,
                 context: dict | None = None) -> str:
    """``visloc run``'s summary (:func:`visloc.cli.run.format_summary`) of a replay; without
    truth it has no containment figure."""
    from visloc.cli.run import format_summary

    shown = dict(s)
    if shown["seed"] is None:
        shown["seed"] = "none"
    return format_summary(shown, errors, total_seconds, context)


def with_log_sensor(estimator: Any, args: argparse.Namespace, log: Any) -> tuple[Any, str]:
    """``estimator`` with the sensor the flags build over the log header's
    (:func:`~visloc.logs.replay.log_sensor`): the limits of the flags not given are the
    log's; and the line saying so (``""`` when the log states no limits or every flag was
    given)."""
    from visloc.logs.replay import log_sensor

    stated = log_sensor(log)
    merged = sensor_spec_from_args(args, base=stated)
    estimator = dataclasses.replace(estimator, sensor=merged)
    if stated is None:
        return estimator, ""
    given = [flag for flag, (_, dest) in SENSOR_FLAGS.items() if getattr(args, dest) is not None]
    taken = {limit for flag, (limit, _) in SENSOR_FLAGS.items() if flag not in given}
    parts = []
    if "fov" in taken and stated.fov is not None:
        parts.append(f"field of view {stated.fov:g} deg")
    if "mount" in taken and stated.mount and merged.fov is not None:
        parts.append(f"camera mount {stated.mount:g} deg")
    if "max_range" in taken and stated.max_range is not None:
        parts.append(f"range {stated.max_range:g} m")
    if not parts:  # what the log states is what the options say
        return estimator, ""
    line = f"using the log's sensor limits: {', '.join(parts)}"
    if given:
        line += f" ({', '.join(given)} as given)"
    return estimator, line


def run(args: argparse.Namespace) -> int:
    from visloc.cli.checks import check_run_memory, warm_up_kernels
    from visloc.estimate.config import Estimator
    from visloc.logs.export import check_tum_dir, write_boxes_csv, write_tum
    from visloc.logs.format import read_log
    from visloc.logs.replay import log_environment, track
    from visloc.outputs import check_output, write_text

    if args.no_visibility and args.priors is None:
        args.priors = "none"  # as visloc run: odometry and compass alone
    # the sensor flags are read over the log's sensor (with_log_sensor), once it is read
    estimator = estimator_from_args(args, sensor=None if args.no_visibility else SensorSpec())
    force = args.force
    csv_path = check_output(args.out, "--out", overwrite=force) if args.out else None
    json_path = check_output(args.json, "--json", overwrite=force) if args.json else None
    if args.tum:
        check_tum_dir(args.tum, 1, False, "--tum", force=True)  # the directory, before reading
    log = read_log(args.log)
    if not args.no_visibility:  # the sensor's limits matter only to the readings
        estimator, line = with_log_sensor(estimator, args, log)
        if line:
            print(line)
    env = log_environment(log, args.env)
    if args.tum:
        check_tum_dir(args.tum, log.robots, log.truth is not None, "--tum", force=force)
    check_run_memory(log.robots, log.steps, record=True)
    warm_up_kernels("visloc track")  # before the clock: compilation is not the replay's time
    t0 = time.perf_counter()
    result = track(log, env, estimator, visibility=not args.no_visibility, progress=None)
    total = time.perf_counter() - t0
    summary = result.summary()
    b = env.bounds
    context = {"size": (100.0 * (b[2] - b[0]), 100.0 * (b[3] - b[1])), "baseline": None}
    if not args.no_visibility:  # the odometry-only widths of the same readings, as visloc run
        context["baseline"] = track(log, env, Estimator(priors="none"),
                                    visibility=False).summary()
    print(summary_text(summary, result.errors, total, context))
    if csv_path is not None:
        write_boxes_csv(csv_path, result.boxes, truth=log.truth, force=force, option="--out")
        print(f"wrote {csv_path} ({log.steps + 1} steps x {log.robots} robots)")
    if json_path is not None:
        write_text(json_path, json.dumps(summary, indent=2) + "\n", option="--json",
                   overwrite=force)
    if args.tum:
        paths = write_tum(args.tum, result.boxes, times=log.times, truth=log.truth,
                          force=force)
        print(f"wrote {len(paths)} TUM trajectories to {args.tum}")
    return 0
