"""An MRCLAM run (:mod:`visloc.logs.mrclam`) as a visloc log of version 2 (docs/real-data.md).

What the log says, and the assumptions each part needs (DESIGN section 10):

- **Steps at the reading times.** A step at every distinct detection time of any robot (a
  reading at time ``t`` constrains the positions at ``t``: the sound treatment of
  asynchronous readings), at every command time where a robot's forward velocity changes
  sign to or from backward, and as many evenly spaced steps as make no step longer than
  ``max_step`` seconds. Steps run from the latest first command or motion-capture sample
  of any robot to the earliest last one.
- **Odometry.** Per robot and step, ``d~ = ∫ |v| dt`` of the commands, each held until the
  next. Assumed: the true chord ``d`` between the step's end positions satisfies
  ``d ∈ [max(0, d~/(1+e) - a), d~/(1-e) + a]`` (``e``, ``a``: the bounds), and the chord
  lies in the displacement box ``[d] (cos, sin)([lo - h, hi + h])`` grown by ``[-b, b]`` on
  each axis (``b``: ``displacement_error``, covering the motion capture's marker off the
  wheels' axis and its noise).
- **Heading: a compass emulated from the motion capture.** At every step time the true
  heading (interpolated) plus seeded uniform noise within ``± compass_error``; per step the
  interval ``[lo, hi]`` is the hull of the emulated headings at its start and end; the
  header's ``heading_error`` ``h`` is the compass bound plus ``heading_margin`` (the largest
  excursion of the heading beyond its end values within a step, measured by calibration).
  Assumed: the chord's direction lies in ``[lo - h, hi + h]``. A step commanded backward
  (``∫ v dt < 0``) moves against the heading: its interval is the heading's plus π. The
  camera axis at a step's end, when its detections were taken, is the step line's
  ``axis``: the emulated heading there ``± compass_error`` (the camera faces the heading,
  forward or backward). The truth and the compass come from the same motion capture.
- **Landmarks.** Fixed subjects, each a box of ``± landmark_sigmas`` standard deviations of
  its survey (Landmark_Groundtruth.dat) around its surveyed position.
- **Camera.** A detection is a "seen" reading (``"1"``) of that subject by that robot at
  that step; no detection is no reading (``"."``, never ``"0"``: a camera misses subjects in
  its cone). The header's ``sensor``: field of view ``2 α`` (camera facing the heading) and
  range ``R``. Unless the user states a guaranteed detection zone (``detection_zone``:
  every subject within ``± β`` of the camera axis and ``r`` metres is detected in every
  frame): then at each step where a robot has a detection (a frame it took), every other
  subject it did not detect gets a "not seen" reading (``"0"``), and the sensor a
  ``detection_zone`` condition (the subject is outside the zone; frames without any
  detection are not in the dataset, so they give no reading). The robots are not obstacles
  of the map: the statement includes "no robot hides another inside the zone". Each
  detection's measured bearing ``β`` and range ``ρ`` become
  ``[β - δ, β + δ]`` and ``[max(0, ρ (1 - u) - ε), ρ (1 + o) + ε]`` (``u``, ``o``: the
  relative range bounds, 0 unless given).
- **Start and arena.** The initial boxes are the motion capture at step 0 ``± initial_error``
  (emulated: a team whose start is known that well); the open area's map is the bounding
  box of the motion capture and the landmarks grown by ``arena_margin`` metres.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from visloc.core.interval import add_up, sub_down, up
from visloc.errors import UserError
from visloc.logs.bounds import BOUND_FIELDS as ALL_BOUNDS
from visloc.logs.bounds import range_interval
from visloc.logs.mrclam import MrclamRun, commanded_path, commanded_turn, truth_at

__all__ = ["ImportBounds", "ImportOptions", "MrclamSteps", "mrclam_steps", "write_mrclam_log",
           "arena_map", "emulated_lines", "BOUND_FIELDS"]

#: The bounds an import needs (the keys of a bounds file's "bounds" it reads).
BOUND_FIELDS = {k: v for k, v in ALL_BOUNDS.items() if k != "heading_error"}


@dataclass(frozen=True)
class ImportBounds:
    """The error bounds an import states (each ``>= 0``; DESIGN section 10)."""

    distance_error: float
    distance_absolute_error: float
    heading_margin: float
    camera_half_angle: float
    camera_range: float
    bearing_error: float
    range_error: float
    displacement_error: float = 0.0
    range_relative_below: float = 0.0
    range_relative_above: float = 0.0
    #: the turn of a step: ``|Δθ - Δθ~| <= turn_error + turn_relative_error |Δθ~|``
    turn_error: float = 0.0
    turn_relative_error: float = 0.0
    #: bounds on the chord of H consecutive steps (:class:`~visloc.estimate.horizons.Horizon`)
    horizons: tuple = ()

    def __post_init__(self) -> None:
        from visloc.estimate.horizons import Horizon

        if not all(isinstance(h, Horizon) for h in self.horizons):
            raise ValueError(f"horizons: expected Horizon objects, got {self.horizons!r}")
        for f in fields(self):
            if f.name == "horizons":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"{f.name}: expected a finite number >= 0 "
                                 f"({BOUND_FIELDS[f.name]}), got {v!r}")
        if not self.range_relative_below < 1:
            raise ValueError(f"range_relative_below: expected 0 <= u < 1, got "
                             f"{self.range_relative_below!r}")
        if not self.turn_relative_error < 1:
            raise ValueError(f"turn_relative_error: expected 0 <= e < 1, got "
                             f"{self.turn_relative_error!r}")
        if not self.distance_error < 1:
            raise ValueError(f"distance_error: expected 0 <= e < 1, got {self.distance_error!r}")
        if not 0 < self.camera_half_angle <= math.pi:
            raise ValueError(f"camera_half_angle: expected 0 < alpha <= pi radians, got "
                             f"{self.camera_half_angle!r}")
        if not self.camera_range > 0:
            raise ValueError(f"camera_range: expected R > 0 metres, got {self.camera_range!r}")


@dataclass(frozen=True)
class ImportOptions:
    """How an import builds its steps and what it emulates (module docstring)."""

    max_step: float = 0.25
    compass_error: float = math.radians(3.0)
    landmark_sigmas: float = 5.0
    initial_error: float = 0.1
    arena_margin: float = 1.0
    seed: int = 0
    max_gap: float = 0.1
    #: ``(degrees, r)``: the guaranteed detection zone (its full angle about the camera
    #: axis, its range in metres), or None
    detection_zone: tuple[float, float] | None = None
    #: "compass" (emulated) or "dead-reckoned" (heading as state, no compass)
    heading: str = "compass"
    #: with "dead-reckoned": the headings at step 0, the motion capture ± this (radians)
    initial_heading_error: float = math.radians(5.0)

    def zone_condition(self):
        """The ``detection_zone`` condition of :attr:`detection_zone` (ValueError
        ``"detection_zone.<field>: ..."`` for a bad one)."""
        from visloc.core.conditions import ConditionSpec

        degrees, r = self.detection_zone
        return ConditionSpec.make("detection_zone", "detection_zone", degrees=degrees, r=r)

    def __post_init__(self) -> None:
        if self.heading not in ("compass", "dead-reckoned"):
            raise ValueError(f"heading: expected 'compass' or 'dead-reckoned', got "
                             f"{self.heading!r}")
        if not (0 <= self.initial_heading_error < math.pi):
            raise ValueError(f"initial_heading_error: expected 0 <= it < pi radians, got "
                             f"{self.initial_heading_error!r}")
        if self.detection_zone is not None:  # the condition kind's own checks
            self.zone_condition()
        for name in ("max_step", "max_gap"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name}: expected a duration > 0 seconds, got {v!r}")
        for name in ("compass_error", "landmark_sigmas", "initial_error", "arena_margin"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        if not self.compass_error < math.pi / 2:
            raise ValueError(f"compass_error: expected less than pi/2 radians, got "
                             f"{self.compass_error!r}")


@dataclass
class MrclamSteps:
    """The steps of an import, as arrays (``K`` steps, ``n`` robots, ``m`` landmarks).

    times ``(K + 1,)``; distances ``(K, n)`` the commanded ``d~``; backward ``(K, n)`` bool;
    compass ``(K + 1, n)`` the emulated headings (unwrapped); headings ``(K, n, 2)`` the
    intervals (backward steps turned by π, each shifted by a multiple of 2π so ``lo`` is in
    ``(-π, π]``); axes ``(K, n, 2)`` the cameras' axes at each step's end (the compass
    there ± its bound, shifted the same way); truth ``(K + 1, n, 2)`` and true_heading
    ``(K + 1, n)`` (unwrapped) of the motion capture; truth_ok ``(K + 1, n)``: the truth
    there interpolates samples at most ``max_gap`` apart; detections: ``(step, robot,
    column, range, bearing)`` rows (column: robots then landmarks), and the counts of
    detections outside the steps' time span.
    """

    times: np.ndarray
    distances: np.ndarray
    backward: np.ndarray
    compass: np.ndarray
    headings: np.ndarray
    axes: np.ndarray
    truth: np.ndarray
    true_heading: np.ndarray
    truth_ok: np.ndarray
    detections: np.ndarray
    outside: int
    landmark_boxes: np.ndarray
    names: list[str]
    landmark_names: list[str]
    turns: np.ndarray | None = None  #: (K, n) the commanded turns ``∫ w dt`` (radians)

    @property
    def steps(self) -> int:
        return len(self.distances)


def _step_times(run: MrclamRun, max_step: float) -> np.ndarray:
    """The step times (module docstring): detections, backward-sign changes, fillers."""
    t0 = max(max(float(o[0, 0]) for o in run.odometry),
             max(float(g[0, 0]) for g in run.groundtruth))
    t1 = min(min(float(o[-1, 0]) for o in run.odometry),
             min(float(g[-1, 0]) for g in run.groundtruth))
    if not t1 > t0:
        raise UserError(f"{run.directory}: the robots' odometry and motion capture share no "
                        f"time span (from {t0!r} to {t1!r})")
    parts = [np.array([t0, t1])]
    parts += [m[:, 0] for m in run.measurements]
    for odo in run.odometry:  # a step where v turns to or from backward
        v = odo[:, 1]
        change = (np.sign(v[1:]) != np.sign(v[:-1])) & (np.minimum(v[1:], v[:-1]) < 0)
        parts.append(odo[1:, 0][change])
    t = np.unique(np.concatenate(parts))
    t = t[(t >= t0) & (t <= t1)]
    gaps = np.diff(t)
    pieces = np.ceil(gaps / max_step * (1 - 1e-12)).astype(np.int64)  # sub-steps per gap
    pieces = np.maximum(pieces, 1)
    if np.any(pieces > 1):
        starts = np.repeat(t[:-1], pieces - 1)
        widths = np.repeat(gaps / pieces, pieces - 1)
        offsets = np.concatenate([np.arange(1, p) for p in pieces if p > 1])
        t = np.unique(np.concatenate([t, starts + widths * offsets]))
    return t


def _wrap_lo(iv: np.ndarray) -> np.ndarray:
    """Intervals ``(..., 2)`` shifted by multiples of 2π so ``lo`` lies in ``(-π, π]``."""
    shift = 2.0 * math.pi * np.ceil((iv[..., 0] - math.pi) / (2.0 * math.pi))
    return iv - shift[..., None]


def mrclam_steps(run: MrclamRun, options: ImportOptions, landmark_sigmas: float | None = None
                 ) -> MrclamSteps:
    """The steps of ``run`` (module docstring), as arrays: what an import writes."""
    opt = options
    t = _step_times(run, opt.max_step)
    n = run.n
    rng = np.random.default_rng(opt.seed)
    dist = np.empty((len(t) - 1, n))
    back = np.zeros((len(t) - 1, n), dtype=bool)
    truth = np.empty((len(t), n, 2))
    heading = np.empty((len(t), n))
    ok = np.empty((len(t), n), dtype=bool)
    turns = np.empty((len(t) - 1, n))
    for i, (odo, gt) in enumerate(zip(run.odometry, run.groundtruth, strict=True)):
        turns[:, i] = np.diff(commanded_turn(odo, t))
        absolute, signed = commanded_path(odo, t)
        dist[:, i] = np.maximum(np.diff(absolute), 0.0)
        back[:, i] = np.diff(signed) < 0
        x, y, th, ok[:, i] = truth_at(gt, t, opt.max_gap)
        truth[:, i, 0], truth[:, i, 1], heading[:, i] = x, y, th
    compass = heading + rng.uniform(-opt.compass_error, opt.compass_error, size=heading.shape)
    iv = np.stack([np.minimum(compass[:-1], compass[1:]),
                   np.maximum(compass[:-1], compass[1:])], axis=-1)
    iv = iv + np.where(back, math.pi, 0.0)[..., None]
    iv = _wrap_lo(iv)
    # the cameras at each step's end (the readings' time): the compass there ± its bound
    axes = _wrap_lo(np.stack([sub_down(compass[1:], opt.compass_error),
                              add_up(compass[1:], opt.compass_error)], axis=-1))
    # detections -> (step, robot, column, range, bearing)
    robot_col = {int(r): i for i, r in enumerate(run.robots)}
    lm = run.landmarks
    lm_col = {int(s): n + j for j, s in enumerate(lm[:, 0])}
    rows, outside = [], 0
    for i, meas in enumerate(run.measurements):
        inside = (meas[:, 0] >= t[0]) & (meas[:, 0] <= t[-1])
        outside += int(np.count_nonzero(~inside))
        meas = meas[inside]
        cols = np.array([robot_col.get(int(s), lm_col.get(int(s), -1)) for s in meas[:, 1]],
                        dtype=np.int64)
        keep = (cols >= 0) & (cols != i)
        outside += int(np.count_nonzero(~keep))
        k = np.searchsorted(t, meas[keep, 0])  # the step whose end is the detection time
        rows.append(np.column_stack([k, np.full(len(k), i), cols[keep], meas[keep, 2],
                                     meas[keep, 3]]))
    det = np.concatenate(rows) if rows else np.zeros((0, 5))
    det = det[det[:, 0] >= 1]  # a detection at step 0's time: no step holds it (counted)
    outside += sum(len(r) for r in rows) - len(det)
    sig = opt.landmark_sigmas if landmark_sigmas is None else landmark_sigmas
    # x ± sig·sx with the product rounded up, then the sum and difference outward
    boxes = np.stack([np.stack([sub_down(lm[:, c], up(sig * lm[:, c + 2])),
                                add_up(lm[:, c], up(sig * lm[:, c + 2]))], -1)
                      for c in (1, 2)], axis=1) if len(lm) else np.zeros((0, 2, 2))
    return MrclamSteps(times=t, distances=dist, backward=back, compass=compass, headings=iv,
                       axes=axes,
                       truth=truth, true_heading=heading, truth_ok=ok, detections=det,
                       outside=outside, landmark_boxes=boxes,
                       names=[f"Robot{int(r)}" for r in run.robots],
                       landmark_names=[f"L{int(s)}" for s in lm[:, 0]], turns=turns)


def arena_map(run: MrclamRun, steps: MrclamSteps, margin: float) -> dict:
    """The open area as a visloc map (no obstacles): the bounding box of the motion capture
    (every sample) and the landmark boxes, grown by ``margin`` metres."""
    xy = np.concatenate([g[:, 1:3] for g in run.groundtruth]
                        + [steps.landmark_boxes[:, :, 0], steps.landmark_boxes[:, :, 1]])
    lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
    return {"name": f"{Path(run.directory).name or 'mrclam'}-arena",
            "bounds": [float(math.floor(lo[0])), float(math.floor(lo[1])),
                       float(math.ceil(hi[0])), float(math.ceil(hi[1]))],
            "obstacles": []}


def emulated_lines(options: ImportOptions) -> list[str]:
    """What an import emulates, one line each (the header's ``emulated``)."""
    degrees = math.degrees(options.compass_error)
    heading = (
        f"compass: motion capture + seeded uniform noise within ±{degrees:g}° "
        f"(seed {options.seed}); the truth comes from the same motion capture"
        if options.heading == "compass" else
        f"initial headings: motion capture at step 0 ± "
        f"{math.degrees(options.initial_heading_error):g}° (no compass: the headings are "
        "dead-reckoned from the angular velocity and kept as state)")
    return [
        heading,
        f"initial boxes: motion capture at step 0 ± {options.initial_error:g} m",
        f"arena: the extent of the motion capture and the landmarks + "
        f"{options.arena_margin:g} m",
    ]


def write_mrclam_log(path: str | os.PathLike, run: MrclamRun, steps: MrclamSteps,
                     bounds: ImportBounds, options: ImportOptions, env: str | None,
                     extra: dict | None = None, force: bool = False,
                     option: str | None = "--out") -> Path:
    """Write the version 2 log of ``steps`` to ``path`` through
    :class:`~visloc.logs.format.LogWriter` (every line checked by the reader's own checks;
    atomic; an existing file replaced only with ``force``)."""
    from visloc.core.conditions import SensorSpec
    from visloc.logs.format import LogWriter

    n, m = run.n, len(steps.landmark_boxes)
    opt, b = options, bounds
    reckoned = opt.heading == "dead-reckoned"
    h = b.heading_margin if reckoned else opt.compass_error + b.heading_margin
    if not h < math.pi:
        raise UserError(f"heading_error: the compass bound plus the heading margin is {h!r} "
                        "rad, expected less than pi")
    fov = min(360.0, math.degrees(2.0 * b.camera_half_angle))
    sensor = SensorSpec.from_limits(max_range=b.camera_range, fov=fov, occlusion=False)
    zone = opt.detection_zone
    if zone is not None:
        try:
            sensor = SensorSpec(sensor.conditions + (opt.zone_condition(),))
        except ValueError as exc:
            raise UserError(f"detection zone {zone[0]:g} deg, {zone[1]:g} m: "
                            f"{str(exc).split(': ', 1)[-1]}") from None
    t0 = steps.truth[0]
    initial = np.stack([sub_down(t0, opt.initial_error), add_up(t0, opt.initial_error)],
                       axis=-1)
    source = {
        "dataset": "UTIAS MRCLAM (Leung, Halpern, Barfoot, Liu, IJRR 2011)",
        "directory": run.directory,
        "robots": run.robots.tolist(),
        "max_step": opt.max_step,
        "compass_error": opt.compass_error,
        "heading_margin": b.heading_margin,
        "landmark_sigmas": opt.landmark_sigmas,
        "bounds": {**asdict(b), "horizons": [h.to_dict() for h in b.horizons]},
        "detection_zone": None if zone is None else {"degrees": zone[0], "r": zone[1]},
        "detections": int(len(steps.detections)),
        "detections_left_out": int(steps.outside),
        "truth_across_gaps": int(np.count_nonzero(~steps.truth_ok)),
        "truth_note": "truth: the motion capture interpolated at the step times (robots "
                      "only); the compass is emulated from the same motion capture",
        **(extra or {}),
    }
    det = steps.detections[np.argsort(steps.detections[:, 0], kind="stable")]
    starts = np.searchsorted(det[:, 0].astype(np.int64), np.arange(1, steps.steps + 2))
    headings, axes, turns, initial_headings = steps.headings, steps.axes, None, None
    if reckoned:
        if steps.backward.any():
            k, i = np.argwhere(steps.backward)[0]
            raise UserError(f"{run.directory}: --heading dead-reckoned: robot "
                            f"{steps.names[i]} is commanded backward (first at step {k + 1}); "
                            "headings kept as state are for forward motion only")
        initial_headings, turns, headings = reckoned_headings(steps, b, opt)
        axes = None  # the replay's heading state faces the cameras
    with LogWriter(path, distance_error=b.distance_error, heading_error=h,
                   distance_absolute_error=b.distance_absolute_error,
                   displacement_error=b.displacement_error, horizons=b.horizons,
                   initial_boxes=initial,
                   env=env, truth=t0, time=float(steps.times[0]),
                   sensor=sensor, landmarks=steps.landmark_boxes,
                   landmark_names=steps.landmark_names, names=steps.names,
                   emulated=emulated_lines(opt), metadata={"source": source}, force=force,
                   option=option, version=2, initial_headings=initial_headings) as w:
        for k in range(1, steps.steps + 1):
            vis, bear, rng = _readings(det[starts[k - 1]:starts[k]], n, n + m, b,
                                       zone is not None)
            w.write_step(steps.distances[k - 1], headings[k - 1], vis,
                         truth=steps.truth[k], time=float(steps.times[k]),
                         bearings=bear, ranges=rng,
                         axes=None if axes is None else axes[k - 1],
                         turns=None if turns is None else turns[k - 1])
    return Path(path)


def reckoned_headings(steps: MrclamSteps, b: ImportBounds, opt: ImportOptions):
    """Headings without a compass: the initial intervals (the motion capture at step 0 ±
    ``initial_heading_error``), each step's turn ``Δθ~ ± (turn_error + turn_relative_error
    |Δθ~|)`` and the dead-reckoned step intervals, the hull of the sums of the turns at the
    step's start and end (at most one turn wide), each ``lo`` in ``(-π, π]``."""
    err = opt.initial_heading_error
    initial = _wrap_lo(np.stack([sub_down(steps.true_heading[0], err),
                                 add_up(steps.true_heading[0], err)], axis=-1))
    spread = add_up(b.turn_error, up(b.turn_relative_error * np.abs(steps.turns)))
    turns = np.stack([sub_down(steps.turns, spread), add_up(steps.turns, spread)], axis=-1)
    lo = np.concatenate([initial[None, :, 0], initial[:, 0] + np.cumsum(turns[..., 0], 0)])
    hi = np.concatenate([initial[None, :, 1], initial[:, 1] + np.cumsum(turns[..., 1], 0)])
    # the sums' rounding: half an ulp of the largest partial sum so far per term added
    big = np.maximum.accumulate(np.abs(lo) + np.abs(hi) + 1.0, axis=0)
    slack = np.spacing(big) * np.arange(len(lo))[:, None]
    lo, hi = lo - slack, hi + slack
    step = _wrap_lo(np.stack([np.minimum(lo[:-1], lo[1:]), np.maximum(hi[:-1], hi[1:])],
                             axis=-1))
    # all around, not wider (fl(2π) falls 2.4e-16 short: the log's h > 0 covers it)
    step[..., 1] = np.minimum(step[..., 1], step[..., 0] + 2.0 * math.pi)
    return initial, turns, step


def _readings(rows: np.ndarray, n: int, columns: int, b: ImportBounds, zone: bool = False):
    """The readings of one step from its detection rows ``(step, robot, column, range,
    bearing)``: visibility ``(n, columns)`` (1 seen, -1 no reading; with ``zone``, 0 for
    every other subject of a robot that has a detection: its frame), and the bearing and
    range intervals ``(n, columns, 2)`` (NaN where not measured; ``[β - δ, β + δ]`` and
    :func:`~visloc.logs.bounds.range_interval`), or None for a step without detections.
    The same pair twice at one time: the hull of both (sound)."""
    vis = np.full((n, columns), -1, dtype=np.int8)
    if len(rows) == 0:
        return vis, None, None
    if zone:
        frames = np.unique(rows[:, 1].astype(np.int64))
        vis[frames] = 0
        vis[frames, frames] = -1
    bear = np.full((n, columns, 2), np.nan)
    rng = np.full((n, columns, 2), np.nan)
    i, j = rows[:, 1].astype(np.int64), rows[:, 2].astype(np.int64)
    lo_b, hi_b = sub_down(rows[:, 4], b.bearing_error), add_up(rows[:, 4], b.bearing_error)
    lo_r, hi_r = range_interval(rows[:, 3], b.range_error, b.range_relative_below,
                                b.range_relative_above)
    for r in range(len(rows)):
        if vis[i[r], j[r]] == 1:  # the hull with the pair's earlier detection
            bear[i[r], j[r]] = min(lo_b[r], bear[i[r], j[r], 0]), max(hi_b[r],
                                                                    bear[i[r], j[r], 1])
            rng[i[r], j[r]] = min(lo_r[r], rng[i[r], j[r], 0]), max(hi_r[r], rng[i[r], j[r], 1])
        else:
            vis[i[r], j[r]] = 1
            bear[i[r], j[r]] = lo_b[r], hi_b[r]
            rng[i[r], j[r]] = lo_r[r], hi_r[r]
    return vis, bear, rng
