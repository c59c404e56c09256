"""Checking a log against its map and its own declared bounds (``visloc check-log``).

A log declares bounds the estimator relies on: robot ``i`` is inside ``initial_boxes[i]`` at
step 0, a measured distance is ``d~ = d (1 + ε)`` with ``|ε| <= distance_error``, a measured
heading is within ``heading_error`` of the true one, and the readings are the visibility of
the map it names. When a bound is broken the boxes may lose the robots without any sign;
these checks find where, with the truth when the log has it:

- **truth outside the region** (the map's ``bounds``) and **truth inside the solid region**
  (inside E+ when the map says robots stay outside it, else inside an obstacle): robot-steps
  the priors would wrongly exclude;
- **odometry beyond its bound**: ``|d~ - d| > e d`` with ``d = |p_k - p_(k-1)|`` the true
  move (with an absolute part ``a``, a version 2 log: ``d`` outside ``[d~ / (1 + e) - a,
  d~ / (1 - e) + a]``); **compass beyond its bound**: the heading of a true move ``d > 0``
  more than ``h`` away from the measured one, or from a measured interval ``[lo, hi]``
  (angles compared modulo 2π); with a direction-free part ``b`` (``displacement_error > 0``,
  version 2) instead: **odometry** the true move outside the motion model's displacement
  box grown by ``[-b, b]`` on each axis (what the estimator adds), **compass** no direction
  of ``[θ]`` points into the square ``move + [-b, b]²`` (so no true heading in the compass's
  bound explains the move); **horizon** (a version 2 log's ``horizons``): the true chord of
  ``H`` consecutive steps outside the horizon's box;
- **readings contradicting exact visibility**: a "seen" reading where the segment between
  the true positions meets an obstacle edge, or (for a sensor without range or field-of-view
  limits) a "not seen" reading where it meets none (the robots' readings of each other: a
  landmark's true position is only known to be in its box, so its readings are not
  checked);
- **'not seen' inside the detection zone** (a sensor with a ``detection_zone``): a "not
  seen" reading whose subject the truth puts inside the zone for every camera axis of the
  step (the step's ``axis``, else its heading interval ``± h``), within its range: the
  stated guarantee fails there (a landmark: every corner of its box inside, for a zone of
  at most 180°);

- **measured ranges and bearings** (a version 2 log): a range ``[lo, hi]`` the true distance
  is outside of (to a landmark: the distances from the robot's truth to the landmark's box),
  a bearing ``[lo, hi]`` whose cone ``[θ~ - h + lo, θ~ + h + hi]`` (plus the camera's mount;
  a heading interval's ``[lo - h, hi + h]``; the step's camera ``axis`` when the log states
  one) misses the true direction to a robot (a landmark's bearing is not checked);

and, truth or not: **distances longer than the map's diagonal** (no move inside the map is
that long), **initial boxes outside the region**, and a **map that differs from the log's
``env``** (the ``--env`` given is not the map the log names).

Each finding is one kind with a count (:class:`Finding`). :func:`check_log` with
``cheap=True`` leaves out the readings check (``O(K n² m)``), the one ``visloc track`` skips
when it runs the others before replaying.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visloc.logs.format import NOT_SEEN, SEEN, Log
from visloc.maps.environment import Environment

__all__ = ["Finding", "check_log", "KINDS"]

#: The kinds of finding, in the order they are reported.
KINDS = ("map", "initial boxes", "distance", "truth region", "truth solid", "odometry",
         "compass", "horizon", "seen", "not seen", "zone", "range", "bearing")

#: Relative slack of the comparisons (floats written with ~17 digits, recomputed moves).
_TOL = 1e-9


@dataclass(frozen=True)
class Finding:
    """``count`` occurrences of one ``kind`` (:data:`KINDS`); ``text`` says what, in one
    line, with the count's unit (``"12 robot-steps: odometry beyond its declared bound"``);
    ``first``: the first occurrence, ``(step, robot)`` or ``(step, i, j)``, or None."""

    kind: str
    count: int
    text: str
    first: tuple | None = None

    def line(self) -> str:
        where = ""
        if self.first is not None:
            where = (f" (first: step {self.first[0]}, robot {self.first[1]})"
                     if len(self.first) == 2 else
                     f" (first: step {self.first[0]}, robot {self.first[1]} about robot "
                     f"{self.first[2]})")
        return f"{self.text}{where}"


def _first(mask: np.ndarray, offset: int = 0) -> tuple | None:
    idx = np.argwhere(mask)
    if not len(idx):
        return None
    first = tuple(int(v) for v in idx[0])
    return (first[0] + offset, *first[1:])


def _count(findings: list, kind: str, mask: np.ndarray, unit: str, what: str,
           offset: int = 0) -> None:
    n = int(np.count_nonzero(mask))
    if n:
        findings.append(Finding(kind, n, f"{n} {unit}{'' if n == 1 else 's'}: {what}",
                                _first(mask, offset)))


def _inside_solid(env: Environment, points: np.ndarray) -> np.ndarray:
    """``points`` ``(..., 2)`` strictly inside the region robots never enter: E+'s solid
    region when the map says robots stay outside E+, else the true obstacles."""
    import shapely
    from shapely.geometry import Polygon

    if env.robots_outside_outer:
        region = env.solid_region()
    else:
        region = shapely.union_all([Polygon(p) for p in env.obstacles])
    flat = points.reshape(-1, 2)
    if region is None or region.is_empty or not len(flat):
        return np.zeros(points.shape[:-1], dtype=bool)
    inside = shapely.contains_xy(region, flat[:, 0], flat[:, 1])
    return np.asarray(inside, dtype=bool).reshape(points.shape[:-1])


def _horizon_finding(out: list, log: Log, hz, known: np.ndarray, scale: float) -> None:
    """The windows of ``hz.steps`` steps whose true chord ``x_k - x_{k-H}`` lies outside the
    horizon's box (what the estimator adds to the box of H steps ago;
    visloc.estimate.horizons)."""
    from visloc.estimate.horizons import windows
    from visloc.estimate.motion import MotionModel

    H = hz.steps
    if H > log.steps:
        return
    D, hull = windows(log.distances, log.heading_bounds, H)
    excess = MotionModel(hz.distance_error, log.heading_error, hz.distance_absolute_error,
                         hz.displacement_error).excess(D, hull, log.truth[H:] - log.truth[:-H])
    with np.errstate(invalid="ignore"):
        bad = known[H:] & known[:-H] & (excess > scale)
    _count(out, "horizon", bad, "window",
           f"the true chord of {H} steps outside its horizon's box (distance_error "
           f"{hz.distance_error:g}, distance_absolute_error {hz.distance_absolute_error:g} m, "
           f"displacement_error {hz.displacement_error:g} m)", offset=H)


def check_log(log: Log, env: Environment, log_env: Environment | None = None,
              cheap: bool = False, sensor_limited: bool = False) -> list[Finding]:
    """The findings of ``log`` against ``env`` (module docstring), in :data:`KINDS` order.

    ``log_env``: the map the log's header names, when ``env`` was given instead of it (a
    finding when they differ). ``cheap``: leave out the readings check. ``sensor_limited``:
    the sensor had range or field-of-view limits (a "not seen" reading of a visible pair is
    then no contradiction).
    """
    from visloc.sim.simulator import true_visibility

    out: list[Finding] = []
    if log_env is not None and log_env != env:
        out.append(Finding("map", 1, f"the map given ({env.name}) differs from the log's env "
                                     f"({log.env})"))
    xlo, ylo, xhi, yhi = (float(v) for v in env.bounds)
    b = log.initial_boxes
    outside = (b[:, 0, 1] < xlo) | (b[:, 0, 0] > xhi) | (b[:, 1, 1] < ylo) | (b[:, 1, 0] > yhi)
    _count(out, "initial boxes", outside[None, :], "initial box",
           f"outside the map's region {env.bounds.tolist()}")
    diag = math.hypot(xhi - xlo, yhi - ylo)
    a = log.distance_absolute_error
    _count(out, "distance", log.distances > (diag * (1 + log.distance_error) + a) * (1 + _TOL),
           "robot-step", f"a distance longer than the map's diagonal ({diag:g} m)", offset=1)
    if log.truth is None:
        return out
    t = log.truth
    known = np.isfinite(t).all(axis=-1)  # (K + 1, n)
    x, y = t[..., 0], t[..., 1]
    scale = _TOL * max(1.0, diag)
    with np.errstate(invalid="ignore"):
        off = known & ((x < xlo - scale) | (x > xhi + scale) | (y < ylo - scale)
                       | (y > yhi + scale))
    _count(out, "truth region", off, "robot-step", "the truth outside the map's region")
    solid = np.zeros_like(known)
    solid[known] = _inside_solid(env, t[known])
    where = "inside E+ (robots stay outside it)" if env.robots_outside_outer else \
        "inside an obstacle"
    _count(out, "truth solid", solid, "robot-step", f"the truth {where}")
    if log.steps:
        move = t[1:] - t[:-1]  # (K, n, 2)
        both = known[1:] & known[:-1]
        d = np.hypot(move[..., 0], move[..., 1])
        e, h, b = log.distance_error, log.heading_error, log.displacement_error
        with np.errstate(invalid="ignore"):
            if b > 0:  # the motion model's box grown by b (visloc.estimate.motion)
                from visloc.estimate.motion import MotionModel

                excess = MotionModel(e, h, a, b).excess(log.distances, log.headings, move)
                odo = both & (excess > scale)
            elif a == 0:
                odo = both & (np.abs(log.distances - d) > e * d + scale)
            else:  # the motion model's [d] (visloc.estimate.motion)
                dm = log.distances
                odo = both & ((d < dm / (1 + e) - a - scale) | (d > dm / (1 - e) + a + scale))
            theta = np.arctan2(move[..., 1], move[..., 0])
            if log.heading_intervals:  # the distance from theta to [lo, hi], modulo 2 pi
                lo, hi = log.headings[..., 0], log.headings[..., 1]
                mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
                diff = np.abs((mid - theta + math.pi) % (2 * math.pi) - math.pi) - half
            else:
                diff = np.abs((log.headings - theta + math.pi) % (2 * math.pi) - math.pi)
            if b > 0:
                compass = both & _square_misses_cone(move, b, log.headings, h)
            else:
                compass = both & (d > scale) & (diff > h + _TOL)
        bound = f"distance_error {e:g}" + (f", distance_absolute_error {a:g} m" if a else "")
        if b > 0:
            _count(out, "odometry", odo, "robot-step",
                   f"the true move outside the motion model's displacement box ({bound}, "
                   f"heading_error {h:g} rad, displacement_error {b:g} m)", offset=1)
        else:
            _count(out, "odometry", odo, "robot-step",
                   f"odometry beyond its declared bound ({bound})", offset=1)
        grown = f", displacement_error {b:g} m" if b > 0 else ""
        _count(out, "compass", compass, "robot-step",
               f"compass beyond its declared bound (heading_error {h:g} rad{grown})", offset=1)
        for hz in log.horizons:
            _horizon_finding(out, log, hz, known, scale)
    if not cheap and log.steps:
        edges = env.obstacle_edges
        n = log.robots
        off_diag = ~np.eye(n, dtype=bool)
        shape = (log.steps, n, n)  # the robots' readings of each other
        seen_bad = np.zeros(shape, dtype=bool)
        hidden_bad = np.zeros(shape, dtype=bool)
        for k in range(1, log.steps + 1):  # one exact visibility matrix per step
            if not known[k].all():
                continue
            vis = true_visibility(t[k], edges)
            r = log.readings[k - 1][:, :n]
            seen_bad[k - 1] = (r == SEEN) & ~vis & off_diag
            hidden_bad[k - 1] = (r == NOT_SEEN) & vis & off_diag
        _count(out, "seen", seen_bad, "reading",
               "'seen' where an obstacle is between the true positions", offset=1)
        if not sensor_limited:
            _count(out, "not seen", hidden_bad, "reading",
                   "'not seen' where nothing is between the true positions", offset=1)
    if log.steps and log.sensor is not None and log.sensor.zone is not None:
        _zone_findings(out, log, known, scale)
    if log.steps and (log.ranges is not None or log.bearings is not None):
        _measured_findings(out, log, known, scale)
    return out


def _camera_axes(log: Log, mount: float) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` ``(K, n)``: every camera axis a step allows, the step's ``axis`` when the
    log states them, else its heading interval ``± h``, turned by ``mount`` (radians)."""
    if log.axes is not None:
        th, h = log.axes, 0.0
    else:
        th, h = log.heading_bounds, log.heading_error
    return th[..., 0] - h + mount, th[..., 1] + h + mount


def _zone_findings(out: list, log: Log, known: np.ndarray, scale: float) -> None:
    """The "not seen" readings the truth puts inside the detection zone (module docstring):
    the subject within ``r`` of the observer's truth and in the cone ``[hi - β, lo + β]``
    that every axis ``[lo, hi]`` of the step covers (``β`` half the zone's angle)."""
    z = log.sensor.get("detection_zone").values
    n, t = log.robots, log.truth
    half, r = math.radians(z["degrees"]) / 2.0, z["r"]
    lo, hi = _camera_axes(log, math.radians(z["mount"]))
    centre, width = 0.5 * (lo + hi), half - 0.5 * (hi - lo)  # the sure cone

    def inside(rel: np.ndarray) -> np.ndarray:  # rel (K, n, s, 2), from each observer
        phi = np.arctan2(rel[..., 1], rel[..., 0])
        off = np.abs((phi - centre[:, :, None] + math.pi) % (2 * math.pi) - math.pi)
        near = np.hypot(rel[..., 0], rel[..., 1]) < r - scale
        return near & ((off < width[:, :, None] - _TOL) | (half >= math.pi))

    ok = known[1:]
    rel = t[1:, None, :, :] - t[1:, :, None, :]  # (K, n, n, 2): from i to j
    bad = np.zeros(log.readings.shape, dtype=bool)
    bad[:, :, :n] = inside(rel) & ok[:, :, None] & ok[:, None, :] & ~np.eye(n, dtype=bool)
    if log.landmark_count and half <= math.pi / 2:  # a convex zone: the box's corners
        lm = log.landmarks  # (m, 2, 2)
        every = np.ones(bad[:, :, n:].shape, dtype=bool)
        for cx in (0, 1):
            for cy in (0, 1):
                corner = np.stack([lm[:, 0, cx], lm[:, 1, cy]], axis=-1)  # (m, 2)
                every &= inside(corner[None, None] - t[1:, :, None, :])
        bad[:, :, n:] = every & ok[:, :, None]
    bad &= log.readings == NOT_SEEN
    _count(out, "zone", bad, "reading", "'not seen' where the truth is inside the detection "
           "zone (the stated guarantee fails)", offset=1)


def _square_misses_cone(move: np.ndarray, b: float, headings: np.ndarray, h: float
                        ) -> np.ndarray:
    """``(K, n)``: no direction of ``[θ]`` (``θ~ ± h``, or ``[lo - h, hi + h]`` of an
    interval) points into the square ``move + [-b, b]²``: the directions of a square not
    holding the origin form the interval between its corners' (angles modulo 2π). False
    where the square holds the origin (any direction then) or ``move`` is NaN."""
    lo, hi = (headings[..., 0], headings[..., 1]) if headings.ndim == move.ndim else \
        (headings, headings)
    lo, hi = lo - h, hi + h
    phi = np.arctan2(move[..., 1], move[..., 0])
    rel = [np.arctan2(move[..., 1] + sy * b, move[..., 0] + sx * b) - phi
           for sx in (-1, 1) for sy in (-1, 1)]
    rel = [(r + math.pi) % (2 * math.pi) - math.pi for r in rel]  # within (-π, π) of phi
    r_lo, r_hi = np.minimum.reduce(rel), np.maximum.reduce(rel)
    mid_q, half_q = phi + 0.5 * (r_lo + r_hi), 0.5 * (r_hi - r_lo)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    gap = np.abs((mid_q - mid + math.pi) % (2 * math.pi) - math.pi) - half_q - half
    holds_origin = np.max(np.abs(move), axis=-1) <= b
    return ~holds_origin & (gap > _TOL)


def _measured_findings(out: list, log: Log, known: np.ndarray, scale: float) -> None:
    """The measured ranges and bearings the truth contradicts (module docstring)."""
    n, t = log.robots, log.truth
    ok = known[1:]  # (K, n): the observers' truth known
    rel = t[1:, None, :, :] - t[1:, :, None, :]  # (K, n, n, 2): from i to j
    if log.ranges is not None:
        r = log.ranges
        dist = np.hypot(rel[..., 0], rel[..., 1])
        with np.errstate(invalid="ignore"):
            bad = np.zeros(r.shape[:3], dtype=bool)
            bad[:, :, :n] = (ok[:, :, None] & ok[:, None, :]
                             & ((dist < r[:, :, :n, 0] - scale) | (dist > r[:, :, :n, 1] + scale)))
            if log.landmark_count:  # the distances from the truth to a landmark's box
                lm = log.landmarks  # (m, 2, 2)
                p = t[1:, :, None, :]  # (K, n, 1, 2)
                gap = np.maximum(0.0, np.maximum(lm[None, None, :, :, 0] - p,
                                                 p - lm[None, None, :, :, 1]))
                far = np.maximum(np.abs(p - lm[None, None, :, :, 0]),
                                 np.abs(p - lm[None, None, :, :, 1]))
                near, reach = np.hypot(*np.moveaxis(gap, -1, 0)), np.hypot(*np.moveaxis(far, -1, 0))
                bad[:, :, n:] = ok[:, :, None] & ((reach < r[:, :, n:, 0] - scale)
                                                  | (near > r[:, :, n:, 1] + scale))
        _count(out, "range", bad, "reading", "a measured range the truth is outside of",
               offset=1)
    if log.bearings is not None:
        b = log.bearings[:, :, :n]
        mount = math.radians(log.sensor.mount) if log.sensor is not None else 0.0
        axlo, axhi = _camera_axes(log, mount)
        lo = axlo[:, :, None] + b[..., 0]  # (K, n, n)
        hi = axhi[:, :, None] + b[..., 1]
        phi = np.arctan2(rel[..., 1], rel[..., 0])
        with np.errstate(invalid="ignore"):
            off = np.abs((0.5 * (lo + hi) - phi + math.pi) % (2 * math.pi) - math.pi)
            bad = (ok[:, :, None] & ok[:, None, :] & (off > 0.5 * (hi - lo) + _TOL)
                   & (hi - lo < 2 * math.pi))
        _count(out, "bearing", bad, "reading", "a measured bearing the truth is outside of",
               offset=1)
