"""Calibration: the smallest error bounds that hold on a recorded run with ground truth.

From an :class:`~visloc.logs.mrclam.MrclamRun` (odometry commands, camera detections and
motion-capture truth), :func:`calibrate` measures, per step of ``step`` seconds:

- the odometry bounds of :class:`~visloc.estimate.motion.MotionModel`: the commanded path
  ``d~ = ∫ |v| dt`` (each command held until the next) against the true displacement ``d`` (the
  chord between the interpolated true positions at the step's ends, the length the estimator's
  displacement box must contain), ``d ∈ [max(0, d~ / (1 + e) - a), d~ / (1 - e) + a]``: for
  each relative bound ``e`` of a grid, the smallest absolute bound
  ``a(e) = max(0, max(d~ / (1 + e) - d), max(d - d~ / (1 - e)))``;
- the largest turn within a step (the spread of the true heading over the step);
- (:func:`calibrate_import`) the direction-free displacement error ``b``: the largest
  L-infinity distance of a true chord from the motion model's displacement box of the other
  bounds, so that the box grown by ``[-b, b]`` on each axis holds every chord;
- per detection, against the truth interpolated at its time: the camera half-angle (largest
  ``|true bearing|``, the camera facing the heading) and range (largest true range), the
  largest measured ``|bearing|`` and range, and the errors of the measured bearing ``δ`` and
  range ``ε``; (:func:`calibrate_import`) the range model ``[ρ (1 - u) - ε, ρ (1 + o) + ε]``:
  for each ``ε`` of a grid the smallest ``u`` and ``o``, and the triple with the narrowest
  mean interval.

Each bound is the largest value on the run (so it covers every sample used), reported with
the number of samples, the samples left out (ground truth missing around them), quantiles
(what a bound covering only part of the data would be) and the bound times ``1 + margin``.
These bounds are assumptions for another run, not guarantees (DESIGN section 10).
"""

from __future__ import annotations

import math

import numpy as np

from visloc.estimate.motion import MotionModel
from visloc.logs.mrclam import MrclamRun, commanded_path, truth_at

__all__ = ["calibrate", "RELATIVE_ERRORS"]

#: The absolute range bounds ``ε`` (m) for which the smallest relative ones are measured.
RANGE_ABSOLUTE_ERRORS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
#: The horizons (steps) measured by default (:mod:`visloc.estimate.horizons`).
HORIZON_STEPS = (2, 4, 8, 16, 32, 64, 128, 256)
#: The relative odometry bounds ``e`` for which the smallest ``a`` is measured.
RELATIVE_ERRORS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3)
#: The detection zones tried (full cone in degrees, range in metres): how often a subject
#: inside one was missed in a frame (:func:`_detection_zones`).
ZONE_DEGREES = (10.0, 20.0, 30.0, 40.0, 60.0)
ZONE_RANGES = (1.0, 2.0, 3.0, 4.0, 6.0)
QUANTILES = (0.5, 0.9, 0.99, 0.999)


def calibrate(run: MrclamRun, step: float = 0.25, margin: float = 0.2,
              max_gap: float | None = None,
              relative_errors: tuple[float, ...] = RELATIVE_ERRORS) -> dict:
    """The smallest bounds that hold on ``run``, as plain data (JSON-serialisable).

    ``step``: the odometry step in seconds. ``margin``: the stated safety margin; every
    bound is also given times ``1 + margin`` (``"with_margin"``). ``max_gap``: the truth is
    interpolated only between motion-capture samples at most this far apart in seconds
    (default ``step``); steps and detections elsewhere are left out and counted.
    ``relative_errors``: the grid of ``e`` (each ``0 <= e < 1``). The odometry pair
    ``"chosen"`` is the one of the grid whose interval ``[d]`` is narrowest on average over
    the run's steps: the least conservative pair that still holds on every step.
    """
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"step: expected a duration > 0 seconds, got {step!r}")
    if not (margin >= 0 and math.isfinite(margin)):
        raise ValueError(f"margin: expected a finite margin >= 0, got {margin!r}")
    gap = step if max_gap is None else float(max_gap)
    if not gap > 0:
        raise ValueError(f"max_gap: expected a duration > 0 seconds, got {max_gap!r}")
    es = tuple(float(e) for e in relative_errors)
    if not es or not all(0 <= e < 1 for e in es):
        raise ValueError(f"relative_errors: expected values 0 <= e < 1, got {relative_errors!r}")

    commanded, true, turns, left_out, reverse = [], [], [], 0, 0
    for odo, gt in zip(run.odometry, run.groundtruth, strict=True):
        d_cmd, d_true, turn, ok = _steps(odo, gt, step, gap)
        commanded.append(d_cmd[ok])
        true.append(d_true[ok])
        turns.append(turn[ok])
        left_out += int(np.count_nonzero(~ok))
        reverse += int(np.count_nonzero(odo[:, 1] < 0))
    d_cmd, d_true = np.concatenate(commanded), np.concatenate(true)
    turn = np.concatenate(turns)

    det = _detections(run, gap)
    return {
        "source": run.directory,
        "robots": run.robots.tolist(),
        "step": float(step),
        "margin": float(margin),
        "max_gap": gap,
        "odometry": _odometry(d_cmd, d_true, es, margin, left_out, reverse),
        "turn": _bound(turn, margin, left_out, "rad per step"),
        "camera_half_angle": _bound(np.abs(det["bearing"]), margin, det["left_out"], "rad",
                                    cap=math.pi),
        "camera_range": _bound(det["range"], margin, det["left_out"], "m"),
        "measured_bearing": _bound(np.abs(det["measured_bearing"]), margin, det["left_out"],
                                   "rad", cap=math.pi),
        "measured_range": _bound(det["measured_range"], margin, det["left_out"], "m"),
        "bearing_error": _bound(np.abs(_wrap(det["measured_bearing"] - det["bearing"])),
                                margin, det["left_out"], "rad", cap=math.pi),
        "range_error": _bound(np.abs(det["measured_range"] - det["range"]), margin,
                              det["left_out"], "m"),
        "unknown_barcodes": int(run.unknown_barcodes.sum()),
    }


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to ``(-π, π]``."""
    return np.arctan2(np.sin(angle), np.cos(angle))


def _steps(odo: np.ndarray, gt: np.ndarray, step: float, gap: float):
    """Per step ``[t_k, t_k + step]`` of one robot (from the later of its first command and
    first truth to the earlier of their last): the commanded path ``∫ |v| dt``, the true
    chord, the true heading's spread over the step, and whether the truth covers both ends."""
    t0, t1 = max(odo[0, 0], gt[0, 0]), min(odo[-1, 0], gt[-1, 0])
    k = int(np.floor((t1 - t0) / step + 1e-9)) if t1 > t0 else 0
    if k < 1:
        empty = np.zeros(0)
        return empty, empty, empty, np.zeros(0, dtype=bool)
    ends = t0 + step * np.arange(k + 1)
    # ∫ |v| dt with each command held until the next one (zero-order hold)
    path = commanded_path(odo, ends)[0]
    x, y, th, ok = truth_at(gt, ends, gap)
    chord = np.hypot(np.diff(x), np.diff(y))
    # heading spread: the ends and every motion-capture sample strictly inside the step
    heading = np.unwrap(gt[:, 3])
    lo, hi = np.minimum(th[:-1], th[1:]), np.maximum(th[:-1], th[1:])
    first = np.searchsorted(gt[:, 0], ends[:-1], side="right")
    last = np.searchsorted(gt[:, 0], ends[1:], side="left")  # inside: [first, last)
    inside = last > first
    if np.any(inside):
        padded = np.append(heading, heading[-1])  # reduceat needs indices < len
        cuts = np.stack([first[inside], last[inside]], axis=1).reshape(-1)
        hi[inside] = np.maximum(hi[inside], np.maximum.reduceat(padded, cuts)[::2])
        lo[inside] = np.minimum(lo[inside], np.minimum.reduceat(padded, cuts)[::2])
    return np.diff(path), chord, hi - lo, ok[:-1] & ok[1:]


def _detections(run: MrclamRun, gap: float) -> dict:
    """True range and bearing of every detection whose observer and subject have a truth at
    its time (landmarks: their surveyed position), beside the measured ones."""
    where = {int(s): (float(x), float(y)) for s, x, y, _, _ in run.landmarks}
    robot_index = {int(r): i for i, r in enumerate(run.robots)}
    parts: dict[str, list] = {"range": [], "bearing": [], "measured_range": [],
                              "measured_bearing": []}
    left_out = 0
    for i, meas in enumerate(run.measurements):
        t, subject = meas[:, 0], meas[:, 1].astype(np.int64)
        ox, oy, oth, ok = truth_at(run.groundtruth[i], t, gap)
        sx, sy = np.full(len(t), np.nan), np.full(len(t), np.nan)
        for s in np.unique(subject):
            rows = subject == s
            if int(s) in where:
                sx[rows], sy[rows] = where[int(s)]
            elif int(s) in robot_index:
                x, y, _, sok = truth_at(run.groundtruth[robot_index[int(s)]], t[rows], gap)
                sx[rows], sy[rows] = np.where(sok, x, np.nan), np.where(sok, y, np.nan)
        ok &= np.isfinite(sx)
        left_out += int(np.count_nonzero(~ok))
        dx, dy = sx[ok] - ox[ok], sy[ok] - oy[ok]
        parts["range"].append(np.hypot(dx, dy))
        parts["bearing"].append(_wrap(np.arctan2(dy, dx) - oth[ok]))
        parts["measured_range"].append(meas[ok, 2])
        parts["measured_bearing"].append(meas[ok, 3])
    out: dict = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    out["left_out"] = left_out
    return out


def _bound(values: np.ndarray, margin: float, left_out: int, unit: str,
           cap: float = math.inf) -> dict:
    """The largest of ``values`` (the smallest bound holding on all), with its coverage."""
    n = len(values)
    if n == 0:
        return {"value": None, "with_margin": None, "unit": unit, "samples": 0,
                "left_out": left_out, "covered": None, "quantiles": {}}
    value = float(values.max())
    return {
        "value": value,
        "with_margin": min(value * (1.0 + margin), cap),
        "unit": unit,
        "samples": n,
        "left_out": left_out,
        "covered": float(np.count_nonzero(values <= value)) / n,
        "quantiles": {str(q): float(np.quantile(values, q)) for q in QUANTILES},
    }


def _odometry(d_cmd: np.ndarray, d_true: np.ndarray, es: tuple[float, ...], margin: float,
              left_out: int, reverse: int) -> dict:
    """For each ``e`` the smallest ``a``; the pair with the narrowest mean ``[d]``. Its
    ``with_margin`` scales both by ``1 + margin`` (``e`` kept as measured if that reached 1)."""
    by_e = []
    for e in es:
        if len(d_cmd):
            need = max(0.0, float(np.max(d_cmd / (1.0 + e) - d_true)),
                       float(np.max(d_true - d_cmd / (1.0 - e))))
            a = math.nextafter(need, math.inf) if need > 0 else 0.0
            d = MotionModel(e, 0.0, a).distances(d_cmd)
            covered = float(np.count_nonzero((d[:, 0] <= d_true) & (d_true <= d[:, 1])))
            by_e.append({"e": e, "a": a, "mean_width": float(np.mean(d[:, 1] - d[:, 0])),
                         "covered": covered / len(d_cmd)})
        else:
            by_e.append({"e": e, "a": None, "mean_width": None, "covered": None})
    chosen = min((b for b in by_e if b["mean_width"] is not None),
                 key=lambda b: b["mean_width"], default=None)
    out = {
        "model": "d in [max(0, d~/(1+e) - a), d~/(1-e) + a]; d~ the commanded path over a "
                 "step, d the true displacement (chord)",
        "samples": int(len(d_cmd)),
        "left_out": left_out,
        "reverse_commands": reverse,
        "commanded_median": float(np.median(d_cmd)) if len(d_cmd) else None,
        "true_median": float(np.median(d_true)) if len(d_true) else None,
        "by_e": by_e,
        "chosen": None,
    }
    if chosen is not None:
        e_m = chosen["e"] * (1.0 + margin)
        a_m = chosen["a"] * (1.0 + margin)
        out["chosen"] = dict(chosen, with_margin={"e": e_m if e_m < 1 else chosen["e"],
                                                  "a": a_m})
    return out


def _turns(t_cmd: np.ndarray, t_true: np.ndarray, es: tuple[float, ...],
           margin: float) -> dict:
    """The turn bound of heading as state: for each relative ``e`` the smallest absolute
    ``a`` with ``|Δθ - Δθ~| <= a + e |Δθ~|`` on every step (``Δθ~`` the integrated angular
    velocity, ``Δθ`` the true change of heading); the pair with the narrowest mean interval,
    and it times ``1 + margin``."""
    by_e = []
    for e in es:
        if not len(t_cmd) or e >= 1:
            continue
        need = float(np.max(np.abs(t_true - t_cmd) - e * np.abs(t_cmd)))
        a = math.nextafter(max(need, 0.0), math.inf) if need > 0 else 0.0
        by_e.append({"e": e, "a": a, "mean_width": float(np.mean(2 * (a + e * np.abs(t_cmd))))})
    chosen = min(by_e, key=lambda b: b["mean_width"], default=None)
    out = {"model": "|true turn - integrated w| <= a + e |integrated w| per step",
           "samples": int(len(t_cmd)), "by_e": by_e, "chosen": None}
    if chosen is not None:
        e_m = chosen["e"] * (1.0 + margin)
        out["chosen"] = dict(chosen, with_margin={"e": e_m if e_m < 1 else chosen["e"],
                                                  "a": chosen["a"] * (1.0 + margin)})
    return out


# ------------------------------------------------- calibration on the steps of an import

def calibrate_import(run: MrclamRun, options=None, margin: float = 0.2, cover: float = 1.0,
                     relative_errors: tuple[float, ...] = RELATIVE_ERRORS,
                     horizon_steps: tuple[int, ...] = HORIZON_STEPS) -> dict:
    """The smallest bounds that hold on the steps ``visloc import mrclam`` makes of ``run``
    (:func:`visloc.logs.mrclam_import.mrclam_steps` with ``options``), as plain data.

    Measured exactly as the estimator assumes (DESIGN section 10): per robot and step, the
    true chord between the interpolated true positions at the step's ends against
    ``[max(0, d~/(1+e) - a), d~/(1-e) + a]`` (length) and the step's emulated-compass
    interval ``[lo - h, hi + h]`` (direction); the displacement error ``b``, the largest
    L-infinity distance of a true chord from the motion model's box ``[d] (cos, sin)([lo - h,
    hi + h])`` of the bounds with their margin (the direction-free part that box needs to
    hold every chord); the heading margin is the largest excursion of
    the true heading beyond its values at the step's ends (so ``h`` = compass bound + it);
    per detection, the camera half-angle and range and the bearing and range errors.
    ``cover``: the detection bounds are the ``cover`` quantile (1: the largest value, a bound
    holding on every detection); the readings beyond are counted (wrong readings for an
    estimator that tolerates them). ``horizon_steps``: the horizons measured (:func:`_horizons`;
    ``()``: none). ``"bounds"``: every bound times ``1 + margin``, what ``visloc import
    mrclam --bounds`` reads (``"horizons"``: a list of objects).
    """
    from visloc.logs.mrclam_import import ImportOptions, mrclam_steps

    opt = options if options is not None else ImportOptions()
    if not (margin >= 0 and math.isfinite(margin)):
        raise ValueError(f"margin: expected a finite margin >= 0, got {margin!r}")
    if not 0 < cover <= 1:
        raise ValueError(f"cover: expected a fraction 0 < cover <= 1, got {cover!r}")
    es = tuple(float(e) for e in relative_errors)
    steps = mrclam_steps(run, opt)
    ok = steps.truth_ok[:-1] & steps.truth_ok[1:]  # (K, n)
    chord = np.diff(steps.truth, axis=0)  # (K, n, 2)
    length = np.hypot(chord[..., 0], chord[..., 1])
    left_out = int(np.count_nonzero(~ok))
    reverse = int(sum(np.count_nonzero(o[:, 1] < 0) for o in run.odometry))
    odometry = _odometry(steps.distances[ok], length[ok], es, margin, left_out, reverse)
    excursion = _excursions(run, steps)[ok]
    turn = _bound(excursion, margin, left_out, "rad per step")
    turns = _turns(steps.turns[ok], np.diff(steps.true_heading, axis=0)[ok], es, margin)
    det = _detections(run, opt.max_gap)
    half = np.abs(det["bearing"])
    bearing_error = np.abs(_wrap(det["measured_bearing"] - det["bearing"]))
    range_error = np.abs(det["measured_range"] - det["range"])
    detection = {name: _covering(values, cover, margin, det["left_out"], unit, cap)
                 for name, values, unit, cap in (
                     ("camera_half_angle", half, "rad", math.pi),
                     ("camera_range", det["range"], "m", math.inf),
                     ("bearing_error", bearing_error, "rad", math.pi),
                     ("range_error", range_error, "m", math.inf))}
    ranges = _range_model(det["measured_range"], det["range"], cover, margin)
    chosen = odometry["chosen"]
    bounds = {
        "distance_error": chosen["with_margin"]["e"],
        "distance_absolute_error": chosen["with_margin"]["a"],
        "heading_margin": turn["with_margin"] or 0.0,
        **{name: detection[name]["with_margin"] for name in detection},
    }
    if turns["chosen"] is not None:
        bounds.update(turn_error=turns["chosen"]["with_margin"]["a"],
                      turn_relative_error=turns["chosen"]["with_margin"]["e"])
    if ranges["chosen"] is not None:
        rm = ranges["chosen"]["with_margin"]
        bounds.update(range_error=rm["range_error"], range_relative_below=rm["below"],
                      range_relative_above=rm["above"])
    h = opt.compass_error + bounds["heading_margin"]
    bounds["heading_error"] = h  # the compass bound of this calibration + the margin
    # the direction-free part: how far each chord is outside the box of e, a, h (with margin)
    excess = MotionModel(bounds["distance_error"], h, bounds["distance_absolute_error"]
                         ).excess(steps.distances, steps.headings, chord)
    displacement = _smallest(excess[ok], margin, left_out, "m per step and axis")
    bounds["displacement_error"] = displacement["with_margin"] or 0.0
    horizons = _horizons(steps, h, margin, es, tuple(horizon_steps))
    bounds["horizons"] = [x["with_margin"] for x in horizons if x["with_margin"] is not None]
    direction = _direction_check(steps, ok, length, chord, bounds["distance_error"],
                                 bounds["distance_absolute_error"], h,
                                 bounds["displacement_error"])
    beyond = {name: detection[name]["beyond"] for name in detection}
    zones = _detection_zones(run, steps)
    return {
        "source": run.directory,
        "robots": run.robots.tolist(),
        "steps": steps.steps,
        "max_step": opt.max_step,
        "compass_error": opt.compass_error,
        "seed": opt.seed,
        "margin": float(margin),
        "cover": float(cover),
        "max_gap": opt.max_gap,
        "odometry": odometry,
        "heading_margin": turn,
        "turns": turns,
        "displacement_error": displacement,
        **detection,
        "range_model": ranges,
        "horizons": horizons,
        "direction": direction,
        "wrong_readings": beyond,
        "detection_zones": zones,
        "unknown_barcodes": int(run.unknown_barcodes.sum()),
        "bounds": bounds,
        "heading_error": h,
    }


def _detection_zones(run: MrclamRun, steps) -> dict:
    """Whether a detection zone (``visloc import mrclam --detection-zone``) holds on the
    run: in every frame (a step where a robot has a detection), each other subject whose
    truth (a landmark's surveyed position) lies within ``± degrees / 2`` of the robot's true
    heading and ``r`` metres, for the zones of :data:`ZONE_DEGREES` x :data:`ZONE_RANGES`:
    ``inside`` such subjects, ``missed`` those the frame did not detect; ``guaranteed``
    the zones with none missed (a zone is only an assumption for another run)."""
    n, det = len(run.robots), steps.detections
    k, i, col = (det[:, c].astype(np.int64) for c in range(3))
    frames = np.unique(np.column_stack([k, i]), axis=0)  # (F, 2)
    fk, fi = frames[:, 0], frames[:, 1]
    where = np.concatenate([steps.truth[fk], np.broadcast_to(
        run.landmarks[:, 1:3], (len(frames), len(run.landmarks), 2))], axis=1)  # (F, S, 2)
    known = np.concatenate([steps.truth_ok[fk], np.ones((len(frames), len(run.landmarks)),
                                                        dtype=bool)], axis=1)
    rel = where - steps.truth[fk, fi][:, None, :]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.abs(_wrap(np.arctan2(rel[..., 1], rel[..., 0])
                           - steps.true_heading[fk, fi][:, None]))
    seen = np.zeros(dist.shape, dtype=bool)
    row = np.searchsorted(fk * n + fi, k * n + i)  # each detection's frame
    seen[row, col] = True
    other = known & steps.truth_ok[fk, fi][:, None]
    other[np.arange(len(frames)), fi] = False
    rows = []
    for degrees in ZONE_DEGREES:
        for r in ZONE_RANGES:
            inside = other & (bearing <= math.radians(degrees) / 2) & (dist <= r)
            rows.append({"degrees": degrees, "r": r, "inside": int(inside.sum()),
                         "missed": int((inside & ~seen).sum())})
    return {"frames": int(len(frames)), "zones": rows,
            "guaranteed": [(z["degrees"], z["r"]) for z in rows
                           if z["inside"] and not z["missed"]]}


#: Multiples of the smallest upper ``a_H`` tried for a horizon (a larger ``a_H`` lowers the
#: bound on the window's path, so it needs a smaller ``b_H``).
HORIZON_A_MULTIPLES = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)


def _horizons(steps, heading_error: float, margin: float, es: tuple[float, ...],
              horizon_steps: tuple[int, ...]) -> list[dict]:
    """For each ``H`` of ``horizon_steps`` (at most the number of steps), the bounds on the
    chord of ``H`` consecutive import steps (:mod:`visloc.estimate.horizons`): for each ``e``
    of ``es``, ``a_H`` from the smallest with ``|chord| <= D~ / (1 - e) + a_H`` (``D~`` the
    window's commanded path) times :data:`HORIZON_A_MULTIPLES` and the one that also holds
    ``|chord| >= D~ / (1 + e) - a_H``; then ``b_H``, the largest L-infinity distance of a chord
    from the window's box of ``e``, ``a_H`` (times ``1 + margin``) and the heading bound. The
    triple whose grown box is narrowest on average (summed over the axes) is chosen. Windows
    with a truth gap at an end are left out."""
    from visloc.estimate.horizons import windows

    K = steps.distances.shape[0]
    out = []
    for H in horizon_steps:
        if H > K:
            continue
        D, hull = windows(steps.distances, steps.headings, H)
        chord = steps.truth[H:] - steps.truth[:-H]
        ok = steps.truth_ok[H:] & steps.truth_ok[:-H]
        length = np.hypot(chord[..., 0], chord[..., 1])[ok]
        D, hull, chord = D[ok], hull[ok], chord[ok]
        rows = []
        for e in es:
            e_m = e * (1.0 + margin)
            if not e_m < 1 or not len(D):
                continue
            upper = float(np.max(length - D / (1.0 - e), initial=0.0))
            lower = float(np.max(D / (1.0 + e) - length, initial=0.0))
            for a in sorted({upper * m for m in HORIZON_A_MULTIPLES} | {max(upper, lower)}):
                a = math.nextafter(a, math.inf) if a > 0 else 0.0
                box = MotionModel(e_m, heading_error, a * (1.0 + margin)).displacement(D, hull)
                excess = np.maximum(np.maximum(box[..., 0] - chord, chord - box[..., 1]), 0.0)
                b = float(np.max(excess, initial=0.0))
                b = math.nextafter(b, math.inf) if b > 0 else 0.0
                width = float(np.mean(box[..., 1] - box[..., 0], axis=0).sum()) \
                    + 4 * b * (1.0 + margin)
                rows.append({"e": e, "a": a, "b": b, "mean_width": width})
        chosen = min(rows, key=lambda r: r["mean_width"], default=None)
        out.append({"steps": H, "samples": int(len(D)), "left_out": int(np.count_nonzero(~ok)),
                    "by_e": rows, "chosen": chosen,
                    "with_margin": None if chosen is None else {
                        "steps": H, "distance_error": chosen["e"] * (1.0 + margin),
                        "distance_absolute_error": chosen["a"] * (1.0 + margin),
                        "displacement_error": chosen["b"] * (1.0 + margin)}})
    return out


def _range_model(measured: np.ndarray, true: np.ndarray, cover: float, margin: float,
                 epsilons: tuple[float, ...] = RANGE_ABSOLUTE_ERRORS) -> dict:
    """The range model ``r ∈ [ρ (1 - u) - ε, ρ (1 + o) + ε]`` (``ρ`` measured, ``r`` true):
    for each ``ε`` of ``epsilons`` and for ``ε`` alone (``u = o = 0``, the largest
    ``|ρ - r|``), the smallest ``u`` and ``o`` holding on the ``cover`` quantile of the
    detections (``u`` below 1), and the triple whose interval, times ``1 + margin``, is
    narrowest on average. ``beyond``: the detections outside that interval."""
    from visloc.logs.bounds import range_interval

    rows = []
    if len(measured):
        rho = np.maximum(measured, np.finfo(float).tiny)
        absolute = _covering(np.abs(measured - true), cover, 0.0, 0, "m", math.inf)["value"]
        for eps in (*epsilons, absolute):
            alone = eps == absolute
            need_u = np.zeros(len(rho)) if alone else np.maximum(0, (rho - eps - true) / rho)
            need_o = np.zeros(len(rho)) if alone else np.maximum(0, (true - rho - eps) / rho)
            u = float(np.quantile(need_u, cover, method="higher"))
            o = float(np.quantile(need_o, cover, method="higher"))
            if not u * (1 + margin) < 1:
                continue
            u, o = (math.nextafter(x, math.inf) if x > 0 else 0.0 for x in (u, o))
            lo, hi = range_interval(measured, eps * (1 + margin), u * (1 + margin),
                                    o * (1 + margin))
            rows.append({"range_error": eps, "below": u, "above": o,
                         "mean_width": float(np.mean(hi - lo)),
                         "beyond": int(np.count_nonzero((true < lo) | (true > hi)))})
    chosen = min(rows, key=lambda r: r["mean_width"], default=None)
    out = {"model": "r in [max(0, rho (1 - u) - eps), rho (1 + o) + eps]; rho the measured "
                    "range, r the true distance", "samples": int(len(measured)),
           "cover": float(cover), "by_range_error": rows, "chosen": chosen}
    if chosen is not None:
        out["chosen"] = dict(chosen, with_margin={k: chosen[k] * (1 + margin)
                                                  for k in ("range_error", "below", "above")})
    return out


def _covering(values: np.ndarray, cover: float, margin: float, left_out: int, unit: str,
              cap: float) -> dict:
    """:func:`_bound` with the bound the ``cover`` quantile (1: the largest value)."""
    out = _bound(values, margin, left_out, unit, cap)
    if out["value"] is None or cover >= 1:
        out["beyond"] = 0
        return out
    value = float(np.quantile(values, cover, method="higher"))
    out["largest"] = out["value"]
    out["value"] = value
    out["with_margin"] = min(value * (1.0 + margin), cap)
    out["covered"] = float(np.count_nonzero(values <= value)) / len(values)
    out["beyond"] = int(np.count_nonzero(values > out["with_margin"]))
    return out


def _smallest(excess: np.ndarray, margin: float, left_out: int, unit: str) -> dict:
    """:func:`_bound` of ``excess`` >= 0 with the value one ulp above the largest (the
    smallest bound ``b`` with every ``excess <= b`` held by the outward-rounded box)."""
    out = _bound(excess, margin, left_out, unit)
    if out["value"]:
        out["value"] = math.nextafter(out["value"], math.inf)
        out["with_margin"] = out["value"] * (1.0 + margin)
    return out


def _excursions(run: MrclamRun, steps) -> np.ndarray:
    """``(K, n)``: how far the true heading leaves the hull of its values at a step's ends,
    at the motion-capture samples strictly inside the step (rad, >= 0)."""
    t = steps.times
    out = np.zeros((len(t) - 1, run.n))
    for i, gt in enumerate(run.groundtruth):
        th = steps.true_heading[:, i]
        lo, hi = np.minimum(th[:-1], th[1:]), np.maximum(th[:-1], th[1:])
        heading = np.unwrap(gt[:, 3])
        first = np.searchsorted(gt[:, 0], t[:-1], side="right")
        last = np.searchsorted(gt[:, 0], t[1:], side="left")
        inside = last > first
        if not np.any(inside):
            continue
        padded = np.append(heading, heading[-1])
        cuts = np.stack([first[inside], last[inside]], axis=1).reshape(-1)
        top = np.maximum.reduceat(padded, cuts)[::2]
        bottom = np.minimum.reduceat(padded, cuts)[::2]
        out[inside, i] = np.maximum(np.maximum(top - hi[inside], lo[inside] - bottom), 0.0)
    return out


def _direction_check(steps, ok: np.ndarray, length: np.ndarray, chord: np.ndarray,
                     e: float, a: float, h: float, b: float = 0.0) -> dict:
    """Where the true chord leaves the displacement the estimator predicts: the sector
    ``[d] × [lo - h, hi + h]``, its box ``[d] (cos, sin)([lo - h, hi + h])`` and that box
    grown by ``[-b, b]`` (the box the motion model adds, :class:`MotionModel`); counts, by
    chord length, and how far outside the box without ``b`` (L-infinity)."""
    d = MotionModel(e, 0.0, a).distances(steps.distances)  # (K, n, 2)
    lo, hi = steps.headings[..., 0] - h, steps.headings[..., 1] + h
    angle = np.arctan2(chord[..., 1], chord[..., 0])
    mid = 0.5 * (lo + hi)
    off = np.abs(_wrap(angle - mid)) - 0.5 * (hi - lo)  # > 0: the direction is outside
    in_length = (d[..., 0] <= length) & (length <= d[..., 1])
    in_sector = in_length & ((off <= 0) | (length == 0))

    def excess(a_: float, b_: float) -> np.ndarray:
        return MotionModel(e, h, a_, b_).excess(steps.distances, steps.headings, chord)

    bare = excess(a, 0.0)  # the box without b
    model = bare if b == 0 else excess(a, b)
    samples = int(np.count_nonzero(ok))
    bins = (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, math.inf)
    by_length = []
    for b0, b1 in zip(bins[:-1], bins[1:], strict=True):
        sel = ok & (length >= b0) & (length < b1)
        by_length.append({"chord_from": b0, "chord_to": None if b1 == math.inf else b1,
                          "samples": int(np.count_nonzero(sel)),
                          "outside_sector": int(np.count_nonzero(sel & ~in_sector)),
                          "outside_box": int(np.count_nonzero(sel & (bare > 0))),
                          "outside_model": int(np.count_nonzero(sel & (model > 0)))})
    worst = bare[ok]
    return {
        "model": "chord in [d] x directions [lo - h, hi + h] (sector); the motion model adds "
                 "its box [d] (cos, sin)([lo - h, hi + h]) grown by [-b, b] on each axis",
        "e": e, "a": a, "heading_error": h, "displacement_error": b,
        "samples": samples,
        "outside_length": int(np.count_nonzero(ok & ~in_length)),
        "outside_sector": int(np.count_nonzero(ok & ~in_sector)),
        "outside_box": int(np.count_nonzero(worst > 0)),
        "outside_model": int(np.count_nonzero(ok & (model > 0))),
        "largest_outside_box": float(worst.max()) if worst.size else 0.0,
        "smallest_displacement_error": (math.nextafter(float(worst.max()), math.inf)
                                        if worst.size and worst.max() > 0 else 0.0),
        "quantiles_outside_box": ({str(q): float(np.quantile(worst, q)) for q in QUANTILES}
                                  if worst.size else {}),
        "by_chord_length": by_length,
        "grown_a": [{"a": a * f, "outside_box": int(np.count_nonzero(ok & (excess(a * f, 0.0)
                                                                         > 0)))}
                    for f in (1.5, 2.0, 3.0, 5.0, 10.0)],
    }


def calibrate_log(log, margin: float = 0.2,
                  relative_errors: tuple[float, ...] = RELATIVE_ERRORS) -> dict:
    """What a visloc log with truth (:class:`~visloc.logs.format.Log`) can tell of its own
    motion bounds: the smallest odometry pair ``(e, a)`` holding its true chords, and the
    direction check of every chord against the log's own bounds (its ``distance_error``,
    ``distance_absolute_error``, ``heading_error`` and heading readings: exactly what the
    estimator assumes from it). The camera bounds need the true headings, which a log does
    not hold (:func:`calibrate_import` measures them from the dataset)."""
    if log.truth is None:
        raise ValueError(f"{log.path or '<log>'}: the log has no truth to calibrate against")
    truth = log.truth
    ok = np.isfinite(truth[:-1]).all(-1) & np.isfinite(truth[1:]).all(-1)  # (K, n)
    chord = np.diff(truth, axis=0)
    length = np.hypot(chord[..., 0], chord[..., 1])
    es = tuple(float(e) for e in relative_errors)
    left_out = int(np.count_nonzero(~ok))
    odometry = _odometry(log.distances[ok], np.where(ok, length, 0.0)[ok], es, margin,
                         left_out, 0)
    class _Steps:  # the two arrays the direction check reads
        headings, distances = log.heading_bounds, log.distances

    chord = np.where(ok[..., None], chord, 0.0)
    direction = _direction_check(_Steps, ok, np.where(ok, length, 0.0), chord,
                                 log.distance_error, log.distance_absolute_error,
                                 log.heading_error, log.displacement_error)
    chosen = odometry["chosen"]
    return {
        "source": str(log.path) if log.path is not None else None,
        "steps": log.steps,
        "margin": float(margin),
        "odometry": odometry,
        "direction": direction,
        "bounds": ({"distance_error": chosen["with_margin"]["e"],
                    "distance_absolute_error": chosen["with_margin"]["a"]}
                   if chosen is not None else {}),
    }
