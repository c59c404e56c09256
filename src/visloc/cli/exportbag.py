"""``visloc export-bag``: a visloc log written as a rosbag2 bag with its ``topics.yaml``."""

from __future__ import annotations

import argparse

from visloc.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export-bag", help="write a visloc log as a rosbag2 bag (MCAP or sqlite3)",
        description="Write a visloc log (docs/logs.md) as a rosbag2 directory: per robot "
                    "nav_msgs/Odometry, sensor_msgs/Imu, detections (vision_msgs/"
                    "Detection2DArray, Detection3DArray or apriltag_msgs/"
                    "AprilTagDetectionArray) and, with the truth, geometry_msgs/PoseStamped "
                    "topics, and BAG/topics.yaml naming them with the log's landmarks and "
                    "bounds, which 'visloc track BAG' reads (docs/ros.md).")
    p.add_argument("log", metavar="LOG", help="the log file (e.g. run.jsonl)")
    p.add_argument("--out", required=True, metavar="BAG", help="the bag directory to write")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="the bag's storage plugin (default: mcap)")
    p.add_argument("--detections", choices=("vision_msgs", "detection3d", "apriltag"),
                   default="vision_msgs",
                   help="the detections' type: vision_msgs/Detection2DArray (default) or, "
                        "with detection3d, vision_msgs/Detection3DArray (class_id = the seen "
                        "robot's or landmark's name); or apriltag_msgs/AprilTagDetectionArray "
                        "(robot i wears tag i, landmark l tag n + l)")
    p.add_argument("--force", action="store_true", help="replace BAG if it is a bag")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    from pathlib import Path

    from visloc.logs.format import read_log
    from visloc.logs.foxglove import require_ros_packages
    from visloc.logs.rosbag import write_bag
    from visloc.maps.builtins import BUILTIN_NAMES

    require_ros_packages("export-bag")
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: the directory {out.parent} does not exist")
    log = read_log(args.log)
    parts = [what for what, used in (
        ("heading intervals", log.heading_intervals),
        ("measured bearings", log.bearings is not None),
        ("measured ranges", log.ranges is not None),
        ("camera axes", log.axes is not None),
        ("horizons", bool(log.horizons)),
        ("headings kept as state", log.turns is not None),
        ("detection zone", log.sensor is not None and log.sensor.zone is not None)) if used]
    if parts:  # what the bag's topics cannot say yet
        raise UserError(f"{args.log}: a bag cannot hold this log's {', '.join(parts)} "
                        "(version 2): its topics carry one heading per step, no measured "
                        "bearing or range, no camera axis, no horizon and no detection zone")
    env = log.env
    if env is not None and env.upper() not in BUILTIN_NAMES:  # relative to the bag's directory
        env = Path(os.path.relpath(os.path.abspath(Path(args.log).parent / env),
                                   os.path.abspath(out))).as_posix()
    write_bag(out, log, storage=args.storage, env=env, force=args.force,
              detections=args.detections)
    m = len(log.landmarks)
    what = (f"{log.robots} robots, " + (f"{m} landmark{'s' if m > 1 else ''}, " if m else "")
            + f"{log.steps} steps" + (", with truth" if log.truth is not None else ""))
    print(f"wrote {out} ({args.storage}: {what}) and {out / 'topics.yaml'}")
    return 0
