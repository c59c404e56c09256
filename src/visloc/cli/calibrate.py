"""``visloc calibrate DIR --out bounds.json``: the smallest error bounds that hold on a run
with truth, measured on the steps ``visloc import`` makes of it (docs/real-data.md).

It reads the dataset's directory, not an imported log: a log holds the true positions but
not the true headings, which the camera's half-angle and the bearing errors need. It builds
exactly the steps (and the emulated compass) that ``visloc import mrclam`` with the same
``--max-step``, ``--compass-error`` and ``--seed`` writes, so each bound is measured on what
the estimator will assume (:func:`visloc.logs.calibrate.calibrate_import`).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from visloc.cli.checks import add_force_option
from visloc.cli.importdata import add_window_options
from visloc.cli.options import (
    fraction,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    whole_numbers,
)
from visloc.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate", help="the smallest error bounds that hold on a run with truth",
        description="Measure, on a run of the MRCLAM dataset (its directory; a log holds no "
                    "true headings), the smallest bounds that hold on the steps 'visloc "
                    "import mrclam' makes of it: odometry (a, e), the heading excursion "
                    "within a step, the direction-free displacement error (how far a true "
                    "chord leaves the displacement box of the others), the camera's "
                    "half-angle and range, the bearing and range errors; each printed with "
                    "how much of the data it covers, then times 1 + --margin into --out "
                    "(the 'bounds' that import --bounds and track --bounds read). Also "
                    "checks the direction of every true chord against the displacement the "
                    "estimator predicts.")
    p.add_argument("directory", metavar="DIR|LOG",
                   help="the MRCLAM run's directory; or a visloc log with truth (then only "
                        "the odometry bounds and the direction check of its own bounds)")
    p.add_argument("--out", metavar="JSON", required=True, help="the bounds file to write")
    p.add_argument("--margin", type=nonnegative_float("--margin"), default=0.2,
                   help="the stated safety margin: every bound times 1 + this (default 0.2)")
    p.add_argument("--cover", type=fraction("--cover"), default=1.0, metavar="Q",
                   help="the detection bounds cover this fraction of the detections (default "
                        "1: all; below 1 the others are wrong readings, counted)")
    p.add_argument("--max-step", type=positive_float("--max-step"), default=0.25,
                   metavar="SECONDS", help="as for visloc import mrclam (default 0.25 s)")
    p.add_argument("--compass-error", type=nonnegative_float("--compass-error"), default=3.0,
                   metavar="DEGREES", help="as for visloc import mrclam (default 3 deg)")
    p.add_argument("--seed", type=nonnegative_int("--seed"), default=0,
                   help="as for visloc import mrclam (default 0)")
    p.add_argument("--horizons", metavar="H,H,...", default=None,
                   help="the horizons to measure, in steps (default: 2, 4, 8, ..., 256; "
                        "'none': no horizons)")
    add_window_options(p)
    add_force_option(p)
    p.set_defaults(func=run)


def report_lines(c: dict) -> list[str]:
    """The lines ``visloc calibrate`` prints for the result ``c`` of
    :func:`~visloc.logs.calibrate.calibrate_import`."""
    odo, ch = c["odometry"], c["odometry"]["chosen"]
    m = c["margin"]
    lines = [f"{c['steps']} steps, {odo['samples']} robot-steps with truth at both ends "
             f"({odo['left_out']} left out: motion-capture gaps over {c['max_gap']:g} s)",
             f"odometry: e = {ch['e']:g}, a = {100 * ch['a']:.3g} cm per step (the grid's "
             f"narrowest mean [d], {100 * ch['mean_width']:.3g} cm) covers {ch['covered']:g} "
             f"of {odo['samples']}; times {1 + m:g}: e = {ch['with_margin']['e']:.3g}, "
             f"a = {100 * ch['with_margin']['a']:.3g} cm"]
    hm = c["heading_margin"]
    lines.append(f"heading margin (excursion within a step): {math.degrees(hm['value']):.3g} "
                 f"deg covers {hm['covered']:g} of {hm['samples']}; times {1 + m:g}: "
                 f"{math.degrees(hm['with_margin']):.3g} deg; heading error = compass "
                 f"{math.degrees(c['compass_error']):g} deg + it = "
                 f"{math.degrees(c['heading_error']):.3g} deg")
    tc = c.get("turns", {}).get("chosen")
    if tc is not None:
        lines.append(f"turn (heading as state, against the integrated angular velocity): "
                     f"e = {tc['e']:g}, a = {math.degrees(tc['a']):.3g} deg per step (the "
                     f"grid's narrowest mean interval, {math.degrees(tc['mean_width']):.3g} "
                     f"deg); times {1 + m:g}: e = {tc['with_margin']['e']:.3g}, a = "
                     f"{math.degrees(tc['with_margin']['a']):.3g} deg")
    b = c["displacement_error"]
    if b["value"] is not None:
        q = b["quantiles"]
        lines.append(f"displacement error (direction-free, the chord's L-infinity distance from "
                     f"the box of e, a, h times {1 + m:g}): {1000 * b['value']:.3g} mm per step "
                     f"covers {b['covered']:g} of {b['samples']}; 99%: "
                     f"{1000 * q['0.99']:.3g}, 99.9%: {1000 * q['0.999']:.3g}; times "
                     f"{1 + m:g}: {1000 * b['with_margin']:.3g} mm")
    for key, unit, scale in (("camera_half_angle", "deg", 180 / math.pi),
                             ("camera_range", "m", 1.0),
                             ("bearing_error", "deg", 180 / math.pi),
                             ("range_error", "m", 1.0)):
        b = c[key]
        if b["value"] is None:
            lines.append(f"{key.replace('_', ' ')}: no detection with truth")
            continue
        q = b["quantiles"]
        text = (f"{key.replace('_', ' ')}: {scale * b['value']:.4g} {unit} covers "
                f"{b['covered']:.6g} of {b['samples']} detections ({b['left_out']} left out)")
        if "largest" in b:
            text += f" (all: {scale * b['largest']:.4g} {unit})"
        text += (f"; 99%: {scale * q['0.99']:.4g}, 99.9%: {scale * q['0.999']:.4g}; times "
                 f"{1 + m:g}: {scale * b['with_margin']:.4g} {unit}")
        if b.get("beyond"):
            text += f"; {b['beyond']} detections beyond it (wrong readings)"
        lines.append(text)
    rm = c.get("range_model", {}).get("chosen")
    if rm is not None:
        alone = c["range_model"]["by_range_error"][-1]
        wm = rm["with_margin"]
        lines.append(f"range model [rho (1 - u) - eps, rho (1 + o) + eps]: eps = "
                     f"{100 * rm['range_error']:.3g} cm, u = {rm['below']:.3g}, o = "
                     f"{rm['above']:.3g} (the grid's narrowest mean interval, "
                     f"{rm['mean_width']:.3g} m with the margin; eps alone: "
                     f"{alone['mean_width']:.3g} m); times {1 + m:g}: eps = "
                     f"{100 * wm['range_error']:.3g} cm, u = {wm['below']:.3g}, o = "
                     f"{wm['above']:.3g}; {rm['beyond']} detections beyond it")
    dz = c.get("detection_zones")
    if dz is not None:
        shown = "; ".join(f"{z['degrees']:g} deg {z['r']:g} m: {z['missed']} of {z['inside']}"
                          for z in dz["zones"] if z["inside"])
        held = ", ".join(f"{d:g} deg {r:g} m" for d, r in dz["guaranteed"]) or "none"
        lines.append(f"detection zones (subjects inside the cone and range in a frame, missed "
                     f"of inside, over {dz['frames']} frames): {shown or 'no subject inside'}; "
                     f"with none missed: {held}")
    for hz in c.get("horizons", []):
        ch = hz["chosen"]
        if ch is None:
            continue
        wm = hz["with_margin"]
        lines.append(f"horizon of {hz['steps']} steps ({hz['samples']} windows): e = "
                     f"{ch['e']:g}, a = {100 * ch['a']:.3g} cm, b = {1000 * ch['b']:.3g} mm "
                     f"(the per-step bounds would add up to a = "
                     f"{100 * hz['steps'] * c['odometry']['chosen']['a']:.3g} cm); times "
                     f"{1 + m:g}: e = {wm['distance_error']:.3g}, a = "
                     f"{100 * wm['distance_absolute_error']:.3g} cm, b = "
                     f"{1000 * wm['displacement_error']:.3g} mm")
    d = c["direction"]
    lines.append(f"direction: {d['outside_model']} of {d['samples']} true chords outside the "
                 f"displacement box the estimator adds (b = "
                 f"{1000 * d['displacement_error']:.3g} mm); without b {d['outside_box']} "
                 f"outside it (largest {1000 * d['largest_outside_box']:.3g} mm), "
                 f"{d['outside_sector']} outside the exact sector, {d['outside_length']} "
                 f"outside [d]")
    for row in d["by_chord_length"]:
        if row["samples"]:
            to = "" if row["chord_to"] is None else f"{1000 * row['chord_to']:g}"
            lines.append(f"  chords {1000 * row['chord_from']:g}-{to} mm: "
                         f"{row['outside_box']} of {row['samples']} outside the box without "
                         f"b, {row['outside_sector']} outside the sector")
    grown = ", ".join(f"a = {100 * g['a']:.3g} cm: {g['outside_box']}" for g in d["grown_a"])
    lines.append(f"  growing a instead (b = 0): {grown} outside the box")
    return lines


def log_report_lines(c: dict) -> list[str]:
    """The lines ``visloc calibrate LOG`` prints (:func:`~visloc.logs.calibrate.calibrate_log`)."""
    odo, ch, d = c["odometry"], c["odometry"]["chosen"], c["direction"]
    lines = [f"{c['steps']} steps, {odo['samples']} robot-steps with truth at both ends"]
    if ch is not None:
        lines.append(f"odometry: e = {ch['e']:g}, a = {100 * ch['a']:.3g} cm per step covers "
                     f"{ch['covered']:g} of {odo['samples']}; times {1 + c['margin']:g}: "
                     f"e = {ch['with_margin']['e']:.3g}, a = "
                     f"{100 * ch['with_margin']['a']:.3g} cm")
    lines.append(f"the log's own bounds (e = {d['e']:g}, a = {100 * d['a']:.3g} cm, h = "
                 f"{math.degrees(d['heading_error']):.3g} deg, b = "
                 f"{1000 * d['displacement_error']:.3g} mm): {d['outside_length']} of "
                 f"{d['samples']} true chords outside [d], {d['outside_sector']} outside the "
                 f"sector, {d['outside_model']} outside the displacement box (without b "
                 f"{d['outside_box']}, largest {1000 * d['largest_outside_box']:.3g} mm: the "
                 f"smallest b for these e, a, h is "
                 f"{1000 * d['smallest_displacement_error']:.3g} mm)")
    lines.append("the camera bounds need the true headings, which a log does not hold: "
                 "calibrate the dataset's directory for them")
    return lines


def _run_log(args: argparse.Namespace, out: Path) -> int:
    """``visloc calibrate LOG``: the motion bounds a log with truth holds."""
    import json

    from visloc.logs.calibrate import calibrate_log
    from visloc.logs.format import read_log
    from visloc.outputs import write_text

    log = read_log(args.directory)
    if log.truth is None:
        raise UserError(f"{args.directory}: the log has no truth to calibrate against")
    c = calibrate_log(log, margin=args.margin)
    for line in log_report_lines(c):
        print(line)
    write_text(out, json.dumps(c, indent=1) + "\n", option="--out", overwrite=args.force)
    print(f"{out}: the odometry bounds times {1 + args.margin:g}")
    return 0


def run(args: argparse.Namespace) -> int:
    import json

    from visloc.logs.calibrate import HORIZON_STEPS, calibrate_import
    from visloc.logs.mrclam import read_mrclam, window
    from visloc.logs.mrclam_import import ImportOptions
    from visloc.outputs import check_output, write_text

    directory = Path(args.directory)
    inputs = list(directory.glob("*.dat")) if directory.is_dir() else [directory]
    out = check_output(args.out, "--out", overwrite=args.force, inputs=inputs)
    if directory.is_file():
        return _run_log(args, out)
    run_ = read_mrclam(directory)
    run_ = window(run_, args.start, args.end)
    options = ImportOptions(max_step=args.max_step,
                            compass_error=math.radians(args.compass_error), seed=args.seed)
    horizons = (HORIZON_STEPS if args.horizons is None else () if args.horizons == "none"
                else tuple(whole_numbers(args.horizons, "--horizons")))
    c = calibrate_import(run_, options, margin=args.margin, cover=args.cover,
                         horizon_steps=horizons)
    c["window"] = [args.start, args.end]
    for line in report_lines(c):
        print(line)
    write_text(out, json.dumps(c, indent=1) + "\n", option="--out", overwrite=args.force)
    print(f"{out}: the bounds times {1 + args.margin:g} (import mrclam --bounds, track "
          "--bounds)")
    return 0
