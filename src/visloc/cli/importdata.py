"""``visloc import mrclam DIR --out LOG``: a dataset in its own format as a visloc log.

The ``import`` group has one command per dataset format (today: ``mrclam``, the UTIAS
MRCLAM dataset; :mod:`visloc.logs.mrclam_import` says what the log states and assumes).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from visloc.cli.checks import add_force_option, distinct_outputs
from visloc.cli.options import nonnegative_float, nonnegative_int, positive_float
from visloc.errors import UserError

#: The options that give one bound (overriding ``--bounds``), with their unit conversion.
BOUND_OPTIONS = {
    "distance_error": ("--distance-error", "E", 1.0, "relative odometry bound e"),
    "distance_absolute_error": ("--distance-absolute-error", "METRES", 1.0,
                                "absolute odometry bound a per step"),
    "displacement_error": ("--displacement-error", "METRES", 1.0,
                           "direction-free displacement bound b per step and axis (default "
                           "0 when --bounds does not give it)"),
    "heading_margin": ("--heading-margin", "DEGREES", math.pi / 180,
                       "heading excursion within a step, added to the compass bound"),
    "camera_half_angle": ("--camera-half-angle", "DEGREES", math.pi / 180,
                          "camera half-angle (the camera facing the heading)"),
    "camera_range": ("--camera-range", "METRES", 1.0, "camera range"),
    "bearing_error": ("--bearing-error", "DEGREES", math.pi / 180, "bearing error"),
    "range_error": ("--range-error", "METRES", 1.0, "range error (its absolute part)"),
    "range_relative_below": ("--range-relative-below", "U", 1.0,
                             "relative range error below the reading: the true range is at "
                             "least rho (1 - U) - the range error (0 <= U < 1)"),
    "range_relative_above": ("--range-relative-above", "O", 1.0,
                             "relative range error above the reading: the true range is at "
                             "most rho (1 + O) + the range error (default 0 for both when "
                             "--bounds does not give them)"),
    "turn_error": ("--turn-error", "DEGREES", math.pi / 180,
                   "absolute bound on a step's turn against the integrated angular velocity "
                   "(--heading dead-reckoned; default 0 when --bounds does not give it)"),
    "turn_relative_error": ("--turn-relative-error", "E", 1.0,
                            "relative bound on a step's turn (default 0)"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    group = subparsers.add_parser(
        "import", help="import a dataset in its own format as a visloc log",
        description="Import a dataset in its own format as a visloc log (version 2, "
                    "docs/logs.md). One command per format.")
    sub = group.add_subparsers(dest="format", metavar="FORMAT")
    group.set_defaults(func=lambda args: (group.print_help(), 1)[1])
    p = sub.add_parser(
        "mrclam", help="a run of the UTIAS MRCLAM dataset (docs/real-data.md)",
        description="Import a run of the UTIAS MRCLAM dataset (a directory with "
                    "Barcodes.dat, Landmark_Groundtruth.dat and RobotN_Odometry, "
                    "_Measurement, _Groundtruth.dat) as a visloc log: a step at every "
                    "detection time (and at most --max-step apart), the odometry "
                    "integrated between steps, the landmarks as fixed subjects, a compass "
                    "emulated from the motion capture, each detection a 'seen' reading with "
                    "its bearing and range intervals, and the truth from the motion "
                    "capture. Writes the open area's map beside the log. The error bounds "
                    "come from --bounds (visloc calibrate) or the options; each option "
                    "overrides the file's value. docs/real-data.md states every "
                    "assumption.")
    p.add_argument("directory", metavar="DIR", help="the MRCLAM run's directory")
    p.add_argument("--out", metavar="LOG", required=True, help="the log to write (JSON Lines)")
    p.add_argument("--map", metavar="MAP.json", default=None,
                   help="the open area's map to write (default: LOG's name with "
                        ".arena.json); the log's 'env' names it")
    p.add_argument("--bounds", metavar="JSON", default=None,
                   help="the error bounds (the 'bounds' of visloc calibrate --out)")
    for key, (flag, metavar, _, text) in BOUND_OPTIONS.items():
        p.add_argument(flag, dest=key, metavar=metavar, default=None,
                       type=nonnegative_float(flag), help=f"the {text} (overrides --bounds)")
    p.add_argument("--max-step", type=positive_float("--max-step"), default=0.25,
                   metavar="SECONDS", help="the longest step (default 0.25 s)")
    p.add_argument("--compass-error", type=nonnegative_float("--compass-error"), default=3.0,
                   metavar="DEGREES", help="the emulated compass's noise bound: uniform within "
                                           "± this (default 3 deg)")
    p.add_argument("--landmark-sigmas", type=nonnegative_float("--landmark-sigmas"),
                   default=5.0, metavar="K",
                   help="each landmark's box: ± K standard deviations of its survey "
                        "(default 5)")
    p.add_argument("--initial-error", type=nonnegative_float("--initial-error"), default=0.1,
                   metavar="METRES", help="the initial boxes: the motion capture at step 0 ± "
                                          "this (default 0.1 m)")
    p.add_argument("--seed", type=nonnegative_int("--seed"), default=0,
                   help="the seed of the emulated compass's noise (default 0)")
    p.add_argument("--heading", choices=("compass", "dead-reckoned"), default="compass",
                   help="compass (default): a compass emulated from the motion capture "
                        "(--compass-error); dead-reckoned: no compass, each robot's heading "
                        "kept as state, turned by its integrated angular velocity "
                        "(--turn-error) and contracted by what its camera sees")
    p.add_argument("--initial-heading-error", type=nonnegative_float("--initial-heading-error"),
                   default=5.0, metavar="DEGREES",
                   help="with --heading dead-reckoned: the headings at step 0, the motion "
                        "capture there ± this (default 5 deg)")
    p.add_argument("--detection-zone", type=detection_zone, default=None,
                   metavar="DEGREES,METRES",
                   help="state that the cameras detect every subject within this cone "
                        "(full angle about the axis) and range in every frame: each other "
                        "subject of a frame is then a 'not seen' reading (default: none, no "
                        "detection is no reading; visloc calibrate prints how often MRCLAM's "
                        "cameras missed subjects in such zones)")
    add_window_options(p)
    add_force_option(p)
    p.set_defaults(func=run_mrclam)


def detection_zone(text: str) -> tuple[float, float]:
    """``--detection-zone DEGREES,METRES`` as ``(degrees, r)``, checked by the condition
    kind's own parameter checks."""
    from visloc.core.conditions import ConditionSpec

    try:
        degrees, r = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected DEGREES,METRES (e.g. 40,3), got {text!r}") from None
    try:
        ConditionSpec.make("detection_zone", "detection_zone", degrees=degrees, r=r)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {str(exc).split(': ', 1)[-1]}") from None
    return degrees, r


def add_window_options(p: argparse.ArgumentParser) -> None:
    """``--start``, ``--end``: a part of the run (seconds after its first time)."""
    p.add_argument("--start", type=nonnegative_float("--start"), default=None,
                   metavar="SECONDS", help="use the run from SECONDS after its first time")
    p.add_argument("--end", type=positive_float("--end"), default=None, metavar="SECONDS",
                   help="use the run until SECONDS after its first time")


def import_bounds(args: argparse.Namespace):
    """The :class:`~visloc.logs.mrclam_import.ImportBounds` of ``--bounds`` and the options
    (an option overrides the file); UserError naming what is missing."""
    from visloc.logs.bounds import read_bounds
    from visloc.logs.mrclam_import import ImportBounds

    values = read_bounds(args.bounds) if args.bounds is not None else {}
    values.pop("heading_error", None)  # the log's is its compass bound + heading_margin
    for key, (_, _, scale, _) in BOUND_OPTIONS.items():
        given = getattr(args, key)
        if given is not None:
            values[key] = given * scale
    for key in ("displacement_error", "range_relative_below", "range_relative_above",
                "turn_error", "turn_relative_error"):
        values.setdefault(key, 0.0)  # a bounds file of before them: 0
    missing = [BOUND_OPTIONS[k][0] for k in BOUND_OPTIONS if k not in values]
    if missing:
        raise UserError(f"no {', '.join(missing)}: give --bounds (visloc calibrate --out) "
                        f"or the option{'s' if len(missing) > 1 else ''}")
    try:
        return ImportBounds(**{k: values[k] for k in BOUND_OPTIONS},
                            horizons=values.get("horizons", ()))
    except ValueError as exc:
        raise UserError(f"{args.bounds or 'bounds'}: {exc}") from None


def run_mrclam(args: argparse.Namespace) -> int:
    import json

    from visloc.logs.mrclam import read_mrclam, window
    from visloc.logs.mrclam_import import (
        ImportOptions,
        arena_map,
        emulated_lines,
        mrclam_steps,
        write_mrclam_log,
    )
    from visloc.outputs import check_output, write_text

    bounds = import_bounds(args)
    inputs = [p for p in Path(args.directory).glob("*.dat")] if Path(args.directory).is_dir() \
        else []
    if args.bounds is not None:
        inputs.append(Path(args.bounds))
    out = check_output(args.out, "--out", overwrite=args.force, inputs=inputs)
    map_path = Path(args.map) if args.map is not None else \
        out.with_name(out.stem + ".arena.json")
    map_path = check_output(map_path, "--map", overwrite=args.force, inputs=inputs)
    distinct_outputs([("--out", out), ("--map", map_path)])
    options = ImportOptions(max_step=args.max_step,
                            compass_error=math.radians(args.compass_error),
                            landmark_sigmas=args.landmark_sigmas,
                            initial_error=args.initial_error, seed=args.seed,
                            detection_zone=args.detection_zone, heading=args.heading,
                            initial_heading_error=math.radians(args.initial_heading_error))
    run = window(read_mrclam(args.directory), args.start, args.end)
    steps = mrclam_steps(run, options)
    arena = arena_map(run, steps, options.arena_margin)
    env = os.path.relpath(map_path.resolve(), out.resolve().parent)
    extra = {"bounds_file": args.bounds} if args.bounds is not None else {}
    if args.start is not None or args.end is not None:
        extra["window"] = [args.start, args.end]
    write_mrclam_log(out, run, steps, bounds, options, env, extra, force=args.force)
    write_text(map_path, json.dumps(arena, indent=1) + "\n", option="--map",
               overwrite=args.force)
    m = len(steps.landmark_boxes)
    span = steps.times[-1] - steps.times[0]
    print(f"{out}: {run.n} robots, {m} landmarks, {steps.steps} steps over {span:.1f} s "
          f"(longest {max(steps.times[1:] - steps.times[:-1]):.3g} s), "
          f"{len(steps.detections)} detections ({steps.outside} outside the steps or of "
          f"the observer itself, {int(run.unknown_barcodes.sum())} of an unknown barcode "
          "dropped)")
    print(f"{map_path}: the open area {arena['bounds']} (no obstacles)")
    for line in emulated_lines(options):
        print(f"emulated: {line}")
    if options.detection_zone is not None:
        degrees, r = options.detection_zone
        print(f"assumed: the cameras detect every subject within ±{degrees / 2:g} deg "
              f"of their axis and {r:g} m in every frame (each other subject of a frame is "
              "'not seen')")
    return 0
