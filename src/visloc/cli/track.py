"""``visloc track``: replay a recorded log through the estimator; boxes as CSV and TUM."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from typing import Any

from visloc.cli.options import (
    SENSOR_FLAGS,
    add_compare_option,
    add_estimator_options,
    add_point_options,
    check_compare,
    estimator_from_args,
    sensor_spec_from_args,
)
from visloc.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "track", help="track the robots of a recorded log (JSON Lines)",
        description="Replay a visloc log (docs/logs.md) through the estimator and print the "
                    "same summary as 'visloc run' (containment only when the log has the "
                    "truth). Writes the boxes of every step as CSV (--out), the summary as "
                    "JSON (--json) and the box centres as TUM trajectories (--tum). When the "
                    "log's header states the sensor's limits (visloc simulate --max-range, "
                    "--fov), the estimator uses them, except those given as options.")
    p.add_argument("log", metavar="LOG", help="the log file (e.g. run.jsonl), or a rosbag2 "
                   "bag (a directory with a metadata.yaml; docs/ros.md)")
    p.add_argument("--topics", metavar="YAML", default=None,
                   help="a bag's topics file (default: BAG/topics.yaml)")
    p.add_argument("--env", metavar="E1|E2|E3|FILE", default=None,
                   help="the map (default: the log's 'env')")
    p.add_argument("--out", metavar="CSV",
                   help="write the boxes: step,robot,x_lo,x_hi,y_lo,y_hi[,inside]")
    p.add_argument("--json", metavar="PATH", help="write the summary as JSON to PATH")
    p.add_argument("--tum", metavar="DIR",
                   help="write box centres per robot as TUM trajectories in DIR "
                        "(robot_<i>.tum; truth_<i>.tum when the log has the truth)")
    p.add_argument("--mcap", metavar="OUT.mcap", help="write the run for Foxglove (docs/ros.md)")
    p.add_argument("--force", action="store_true", help="replace output files that exist")
    p.add_argument("--no-visibility", action="store_true",
                   help="odometry and compass only, without priors unless --priors is given "
                        "(ignore the visibility readings)")
    p.add_argument("--bounds", metavar="JSON", default=None,
                   help="error bounds learned on another run (visloc calibrate --out): they "
                        "replace the log's odometry, horizon, heading, sensor and "
                        "measured-interval bounds (docs/real-data.md)")
    p.add_argument("--use-bearing", action="store_true",
                   help="also use the log's measured bearings (a version 2 log's 'bearing': "
                        "each detection's bearing interval from the camera axis)")
    p.add_argument("--use-range", action="store_true",
                   help="also use the log's measured ranges (a version 2 log's 'range')")
    add_estimator_options(p)
    add_point_options(p)
    add_compare_option(p)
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


def _follow_points(log: Any, estimator: Any, env: Any, result: Any, visibility: bool) -> None:
    """Fill ``result``'s point estimates (``--point``): the particles over the boxes of the
    replay (:func:`visloc.estimate.particles.follow`), seeded by the log's seed."""
    import numpy as np

    from visloc.estimate.particles import follow

    seed = result.seed if result.seed is not None else 0
    point = estimator.point_estimator(env, result.boxes[0], seed=seed,
                                      distance_error=log.distance_error,
                                      heading_error=log.heading_error)
    n = log.robots
    none = -np.ones((n, n), dtype=np.int8)
    headings, readings = _robot_readings(log)
    fields = follow(point, result.boxes, log.distances, headings,
                    readings if visibility else (lambda k: none), result.flagged)
    for name, value in fields.items():
        setattr(result, name, value)


def _compare(log: Any, estimator: Any, env: Any, result: Any, particles: int) -> dict:
    """The peer filter's summary keys (``--compare particles``): the unconstrained filter
    over the log's odometry, compass and readings, from the replay's initial boxes, seeded
    as the point estimate; judged against the log's truth when it has one."""
    from visloc.sim.peer import PeerFilter

    peer = PeerFilter(env, estimator, result.seed if result.seed is not None else 0,
                      distance_error=log.distance_error, heading_error=log.heading_error,
                      particles=particles)
    headings, readings = _robot_readings(log)
    peer.replay(result.boxes[0], log.distances, headings, readings, log.truth)
    return peer.summary()


def _robot_readings(log: Any):
    """What a particle filter takes of a log: one heading per robot and step ``(K, n)`` (a
    heading interval's middle) and the readings about robots ``readings(k)`` ``(n, n)`` (a
    version 2 log's landmark columns left out: the particles do not use landmarks)."""
    headings = log.headings
    if headings.ndim == 3:
        headings = 0.5 * (headings[..., 0] + headings[..., 1])
    n = log.robots
    return headings, (lambda k: log.visibility(k)[:, :n])


def _inputs(args: argparse.Namespace, log: Any = None) -> list[str]:
    """The files ``track`` reads (never an output): the log, the ``--env`` map file, and the
    map file the log's header names, with an occupancy grid's image
    (:func:`~visloc.cli.checks.map_inputs`)."""
    from visloc.cli.checks import map_inputs

    maps = [args.env]
    if log is not None and log.env is not None and log.path is not None:
        maps.append(str(log.path.parent / log.env))
    return [args.log, *([args.bounds] if getattr(args, "bounds", None) else []),
            *map_inputs(*maps)]


def run(args: argparse.Namespace) -> int:
    from visloc.cli.checklog import track_warnings
    from visloc.cli.checks import (
        check_run_memory,
        distinct_outputs,
        warm_up_kernels,
        write_together,
    )
    from visloc.core.conditions import SensorSpec
    from visloc.logs.export import boxes_csv_text, check_tum_dir, tum_texts
    from visloc.logs.format import read_log
    from visloc.logs.foxglove import check_mcap_output, mcap_bytes, require_ros_packages
    from visloc.logs.replay import log_environment, track
    from visloc.outputs import check_output
    from visloc.sim.run import baseline_estimator

    check_compare(args)
    if args.no_visibility and args.priors is None:
        args.priors = "none"  # as visloc run: odometry and compass alone
    # the sensor flags are read over the log's sensor (with_log_sensor), once it is read
    estimator = estimator_from_args(args, sensor=None if args.no_visibility else SensorSpec())
    force = args.force

    def check_outputs(inputs: list[str], robots: int = 1, truth: bool = False,
                      tum_files: bool = False) -> tuple[Any, Any, Any]:
        csv = (check_output(args.out, "--out", overwrite=force, inputs=inputs)
               if args.out else None)
        js = (check_output(args.json, "--json", overwrite=force, inputs=inputs)
              if args.json else None)
        mc = (check_mcap_output(args.mcap, overwrite=force, inputs=inputs)
              if args.mcap is not None else None)
        distinct_outputs([("--out", csv), ("--json", js), ("--mcap", mc)])
        if args.tum:  # before reading: the directory; after: its files
            check_tum_dir(args.tum, robots, truth, "--tum", force=force or not tum_files,
                          inputs=inputs, points=estimator.point is not None)
        return csv, js, mc

    check_outputs(_inputs(args))
    from visloc.logs.rosbag import is_bag, read_bag

    if is_bag(args.log):
        require_ros_packages("track BAG")
        log = read_bag(args.log, args.topics)
    elif args.topics is not None:
        raise UserError(f"--topics: {args.log} is not a rosbag2 bag (a directory with a "
                        "metadata.yaml); a visloc log needs no topics file")
    else:
        log = read_log(args.log)
    if args.bounds is not None:
        from visloc.logs.bounds import apply_bounds, read_bounds

        log, replaced = apply_bounds(log, read_bounds(args.bounds))
        print(f"using the bounds of {args.bounds}: {', '.join(replaced) or 'none applies'}")
    for flag, values in (("--use-bearing", log.bearings), ("--use-range", log.ranges)):
        if getattr(args, flag[2:].replace("-", "_")):
            if args.no_visibility:
                raise UserError(f"{flag}: needs the visibility readings (not with "
                                "--no-visibility)")
            if values is None:
                raise UserError(f"{flag}: {args.log} has no measured {flag[6:]} (no step "
                                f"line has '{flag[6:]}')")
    if not args.no_visibility:  # the sensor's limits matter only to the readings
        estimator, line = with_log_sensor(estimator, args, log)
        if line:
            print(line)
    env = log_environment(log, args.env)
    for line in track_warnings(log, args.env):  # the cheap checks of visloc check-log
        print(f"visloc track: warning: {line}", file=sys.stderr)
    csv_path, json_path, mcap_path = check_outputs(_inputs(args, log), log.robots,
                                        log.truth is not None, tum_files=True)
    check_run_memory(log.robots, log.steps, record=True,
                     segments=len(env.inner) + len(env.outer))
    warm_up_kernels("visloc track")  # before the clock: compilation is not the replay's time
    t0 = time.perf_counter()
    result = track(log, env, estimator, visibility=not args.no_visibility, progress=None,
                   use_bearing=args.use_bearing, use_range=args.use_range)
    total = time.perf_counter() - t0
    if estimator.point is not None:  # the particles after the boxes (they do not change them)
        _follow_points(log, estimator, env, result, not args.no_visibility)
    summary = result.summary()
    if log.emulated:
        summary["emulated"] = list(log.emulated)
    if args.compare == "particles":
        summary.update(_compare(log, estimator, env, result, args.particles))
    b = env.bounds
    context = {"size": (100.0 * (b[2] - b[0]), 100.0 * (b[3] - b[1])), "baseline": None}
    if not args.no_visibility:  # the odometry-only widths of the same readings, as visloc run
        context["baseline"] = track(log, env, baseline_estimator(),
                                    visibility=False).summary()
    print(summary_text(summary, result.errors, total, context))
    for line in log.emulated:  # what the log did not measure, under the figures it qualifies
        print(f"emulated: {line}")
    outputs: list[tuple[Any, str | bytes]] = []
    if csv_path is not None:
        outputs.append((csv_path, boxes_csv_text(result.boxes, truth=log.truth,
                                                 points=result.points,
                                                 covariances=result.covariances)))
    if json_path is not None:
        outputs.append((json_path, json.dumps(summary, indent=2) + "\n"))
    tum = (tum_texts(args.tum, result.boxes, times=log.times, truth=log.truth,
                     points=result.points) if args.tum else [])
    if mcap_path is not None:
        outputs.append((mcap_path, mcap_bytes(result.boxes, env, truth=log.truth,
                                              readings=log.readings,
                                              points=result.points,
                                              times=log.times,
                                              names=(list(log.names) if log.names
                                                     else log.metadata.get("robot_names")),
                                              landmarks=log.landmarks,
                                              landmark_names=log.landmark_names)))
    write_together(outputs + tum, tum_dir=args.tum or None)
    if csv_path is not None:
        print(f"wrote {csv_path} ({log.steps + 1} steps x {log.robots} robots)")
    if args.tum:
        print(f"wrote {len(tum)} TUM trajectories to {args.tum}")
    if mcap_path is not None:
        print(f"wrote {mcap_path}")
    return 0
