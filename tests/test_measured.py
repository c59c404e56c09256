"""The per-reading conditions (a measured bearing, a measured range): tightness against an
independent oracle, the exact floats of the cone and ring kernels, and NaN as "no
measurement". (Soundness, compiled == Python, ``~`` and ``|``: tests/test_conditions.py,
where both kinds are rows of the table.)"""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon, box

from visloc import FieldOfView, MaxRange
from visloc.core.separators import MeasuredBearing, MeasuredRange

#: Quadrant segments of Shapely's discs: a polygon within r (1 − cos(π/4096)) < 3e-7 r of
#: its circle, so a box edge grazing the circle moves the cut's end by < sqrt(2 · 3e-7) r.
RES = 1024


def _bounds(shape) -> np.ndarray:
    x0, y0, x1, y1 = shape.bounds
    return np.array([[x0, x1], [y0, y1]])


def _cone(p, a, b, far=100.0) -> Polygon:
    """The cone of angles ``[a, b]`` (at most π wide) from ``p``, cut at ``far`` metres."""
    angles = np.linspace(a, b, 64)
    ring = [tuple(p)] + [(p[0] + far * math.cos(t), p[1] + far * math.sin(t)) for t in angles]
    return Polygon(ring)


def _annulus(p, lo, hi):
    """Inside the annulus: the outer disc inscribed, the inner one circumscribed."""
    disc = Point(p).buffer(hi, quad_segs=RES)
    if lo <= 0:
        return disc
    return disc.difference(Point(p).buffer(lo / math.cos(math.pi / (4 * RES)) * (1 + 1e-12),
                                           quad_segs=RES))


def _cases(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = rng.uniform(-1, 1, 2)
        c, w = rng.uniform(-3, 3, 2), rng.uniform(0.2, 2.5, 2)
        yield p, np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]]), rng


def _point_box(p) -> np.ndarray:
    return np.array([[p[0], p[0]], [p[1], p[1]]])


def test_a_bearing_cuts_a_box_as_the_cone_does():
    """From a known observer (a point, a known heading), "seen at bearing [lo, hi]" keeps
    exactly the hull of the box's part inside the cone (Shapely's polygon), and "not
    seen there" the hull of its part outside it; within 1e-9."""
    checked = 0
    for p, Y, rng in _cases(1, 300):
        heading = rng.uniform(-3, 3)
        lo = rng.uniform(-1.5, 1.0)
        hi = lo + rng.uniform(0.05, 2.0)
        sep = MeasuredBearing()
        axes = np.array([[heading, heading]])
        cone = _cone(p, heading + lo, heading + hi)
        for seen, part in ((True, box(*Y[:, 0], *Y[:, 1]).intersection(cone)),
                           (False, box(*Y[:, 0], *Y[:, 1]).difference(cone))):
            _, got = sep.contract(_point_box(p)[None], Y[None], np.array([seen]), axes=axes,
                                  params=np.array([[lo, hi]]))
            if part.is_empty or part.area < 1e-9:
                continue  # an empty or degenerate cut: its hull is a float tie
            checked += 1
            want = _bounds(part)
            assert np.all(got[0][:, 0] <= want[:, 0] + 1e-12)   # sound
            assert np.all(got[0][:, 1] >= want[:, 1] - 1e-12)
            assert np.allclose(got[0], want, atol=1e-9), (p, Y, heading, lo, hi, seen)
    assert checked > 300


def test_a_range_cuts_a_box_as_the_ring_does():
    """From a known observer, "seen at range [lo, hi]" keeps the hull of the box's part in
    the annulus (Shapely's polygon inside it: within 1e-3 of the larger radius, the error of
    the polygon where a box edge grazes a circle)."""
    checked = 0
    for p, Y, rng in _cases(2, 300):
        lo = rng.uniform(-0.5, 2.5)
        hi = max(lo, 0.0) + rng.uniform(0.05, 1.5)
        part = box(*Y[:, 0], *Y[:, 1]).intersection(_annulus(p, lo, hi))
        _, got = MeasuredRange().contract(_point_box(p)[None], Y[None], np.array([True]),
                                          params=np.array([[lo, hi]]))
        if part.is_empty or part.area < 1e-6:
            continue
        checked += 1
        want = _bounds(part)
        tol = 1e-3 * max(hi, 1.0)
        assert np.all(got[0][:, 0] <= want[:, 0] + 1e-12)   # sound (the polygon is inside)
        assert np.all(got[0][:, 1] >= want[:, 1] - 1e-12)
        assert np.allclose(got[0], want, atol=tol), (p, Y, lo, hi, got[0], want)
    assert checked > 150


def test_a_bearing_is_a_field_of_view_about_the_shifted_axis():
    """``[lo, hi] = [β − δ, β + δ]`` about the axis θ is the field of view ``±δ`` about
    ``θ + β``: the same floats (the same cone kernels), when θ + β is exact."""
    X = np.array([[[0.0, 0.5], [0.0, 0.5]]])
    Y = np.array([[[1.0, 4.0], [-2.0, 3.0]]])
    for seen in (True, False):
        got = MeasuredBearing().contract(X, Y, np.array([seen]), axes=np.array([[0.25, 0.5]]),
                                         params=np.array([[0.25 - 0.125, 0.25 + 0.125]]))
        want = FieldOfView(0.125).contract(X, Y, np.array([seen]),
                                           axes=np.array([[0.5, 0.75]]))
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


def test_a_range_is_two_max_ranges():
    """``[lo, hi]`` seen: the holds side of ``MaxRange(hi)``, then the fails side of
    ``MaxRange(lo)``: the same floats."""
    X = np.array([[[0.0, 0.5], [0.0, 0.5]]])
    Y = np.array([[[0.2, 4.0], [-2.0, 3.0]]])
    got = MeasuredRange().contract(X, Y, True, params=np.array([[1.5, 2.5]]))
    a = MaxRange(2.5).holds(X, Y)
    want = MaxRange(1.5).fails(*a)
    assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


@pytest.mark.parametrize("sep, kw", [(MeasuredBearing(), {"axes": np.array([[0.0, 0.1]])}),
                                     (MeasuredRange(), {})])
def test_no_measurement_is_no_condition(sep, kw):
    """NaN (or no params): seen keeps the boxes whole, not seen is impossible (the
    condition holds everywhere), and ``&`` with another condition is that condition."""
    X = np.array([[[0.0, 0.5], [0.0, 0.5]]])
    Y = np.array([[[1.0, 4.0], [-2.0, 3.0]]])
    for params in (None, np.array([[np.nan, np.nan]])):
        h = sep.contract(X, Y, True, **kw, params=params)
        assert np.array_equal(h[0], X) and np.array_equal(h[1], Y)
        f = sep.contract(X, Y, False, **kw, params=params)
        assert np.all(np.isinf(f[0])) and f[0][0, 0, 0] > f[0][0, 0, 1]
        both = (sep & MaxRange(2.0)).contract(X, Y, False, **kw, params=params)
        want = MaxRange(2.0).fails(X, Y)
        assert all(np.array_equal(g, w) for g, w in zip(both, want, strict=True))


def test_bad_params_are_named():
    sep = MeasuredRange() & MeasuredBearing()
    X = np.array([[[0.0, 0.5], [0.0, 0.5]]])
    with pytest.raises(ValueError, match="give a mapping name"):
        sep.contract(X, X + 2, True, axes=np.array([[0.0, 0.1]]), params=np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"params.range: expected \(1, 2\)"):
        sep.contract(X, X + 2, True, axes=np.array([[0.0, 0.1]]),
                     params={"range": np.zeros((1, 3))})
    with pytest.raises(ValueError, match="params.fov: not a per-reading condition"):
        sep.contract(X, X + 2, True, axes=np.array([[0.0, 0.1]]),
                     params={"fov": np.zeros((1, 2))})


# ----------------------------------------------------------------------------- Team.update

def measured_run(env_name: str, *, robots: int = 8, steps: int = 300, seed: int = 0,
                 measure: bool = True, delta: float = math.radians(2.0),
                 eps: float = 0.05, sensor=None) -> dict:
    """A simulated run of the default estimator, given each detection's bearing and range
    (the truth plus a uniform error within ``0.9 delta`` / ``0.9 eps``, as the intervals
    ``± delta`` / ``± eps`` about the measurement) when ``measure``. Returns the
    containment, the inconsistencies and the mean box widths (x, y) over robots and steps.
    ``sensor``: the estimator's and the simulated sensor's
    :class:`~visloc.core.conditions.SensorSpec` (default: the paper's)."""
    from visloc import builtin_environment
    from visloc.estimate.config import Estimator
    from visloc.sim.sensor import Sensor
    from visloc.sim.simulator import Simulator

    env = builtin_environment(env_name)
    est = Estimator() if sensor is None else Estimator(sensor=sensor)
    sim = Simulator(env, robots=robots, seed=seed)
    sensor = Sensor(est.sensor)
    team = est.team(env, sim.initial_boxes(), distance_error=sim.distance_error,
                    heading_error=sim.heading_error)
    rng = np.random.default_rng(seed + 1000)
    inside, widths = [], []
    for _ in range(steps):
        m = sim.step()
        pos = sim.positions
        vis = sensor.readings(pos, sim.headings_true, sim.visibility())
        team.predict(m.distances, m.headings)
        kw = {}
        if measure:
            d = pos[None, :, :] - pos[:, None, :]  # d[i, j] = x_j - x_i
            mount = math.radians(est.sensor.mount)  # bearings from the camera axis
            beta = np.arctan2(d[..., 1], d[..., 0]) - sim.headings_true[:, None] - mount
            beta = (beta + math.pi) % (2 * math.pi) - math.pi
            beta = beta + rng.uniform(-0.9, 0.9, beta.shape) * delta
            rho = np.hypot(d[..., 0], d[..., 1]) + rng.uniform(-0.9, 0.9, beta.shape) * eps
            none = (vis != 1) | np.eye(robots, dtype=bool)
            bearings = np.stack([beta - delta, beta + delta], axis=-1)
            ranges = np.stack([rho - eps, rho + eps], axis=-1)
            bearings[none] = ranges[none] = np.nan
            kw = {"bearings": bearings, "ranges": ranges}
        team.update(vis, **kw)
        b = team.boxes
        inside.append(np.all((b[:, :, 0] <= pos) & (pos <= b[:, :, 1]), axis=1))
        widths.append(b[:, :, 1] - b[:, :, 0])
    w = np.array(widths)
    return {"containment": float(np.mean(inside)),
            "inconsistencies": sum(e.kind == "inconsistent" for e in team.events),
            "width": w.mean(axis=(0, 1)).tolist(), "boxes": b}


@pytest.mark.parametrize("env", ["E1", "E3"])
def test_measured_bearings_and_ranges_narrow_the_boxes_soundly(env):
    """The truth stays in its box at every step, and the boxes are narrower on both axes
    than from the booleans alone (the same run, the same readings)."""
    plain = measured_run(env, steps=60, measure=False)
    both = measured_run(env, steps=60, measure=True)
    assert plain["containment"] == 1.0 and both["containment"] == 1.0
    assert both["inconsistencies"] == 0
    assert both["width"][0] < plain["width"][0] and both["width"][1] < plain["width"][1]


def test_measured_bearings_with_a_field_of_view():
    """A camera of 120° mounted at 30° and 4 m: both readings of a pair, each with its own
    bearing from its own camera axis; the truth stays in its box, the boxes narrow."""
    from visloc.core.conditions import SensorSpec

    sensor = SensorSpec.from_limits(max_range=4.0, fov=120, mount=30)
    plain = measured_run("E1", steps=60, measure=False, sensor=sensor)
    both = measured_run("E1", steps=60, measure=True, sensor=sensor)
    assert plain["containment"] == 1.0 and both["containment"] == 1.0
    assert both["inconsistencies"] == 0
    assert both["width"][0] < plain["width"][0] and both["width"][1] < plain["width"][1]


def test_measurements_are_checked():
    from visloc import builtin_environment
    from visloc.estimate.config import Estimator

    env = builtin_environment("E1")
    team = Estimator().team(env, np.array([[[1.0, 2.0], [1.0, 2.0]], [[3.0, 4.0], [1.0, 2.0]]]))
    vis = np.array([[True, True], [True, True]])
    nan = np.full((2, 2, 2), np.nan)
    with pytest.raises(ValueError, match=r"ranges: expected an \(2, 2, 2\) array"):
        team.update(vis, ranges=np.zeros((2, 2)))
    bad = nan.copy()
    bad[0, 1] = [2.0, 1.0]
    with pytest.raises(ValueError, match=r"ranges\[0, 1\]: expected \[lo, hi\] with lo <= hi"):
        team.update(vis, ranges=bad)
    one = nan.copy()
    one[1, 0] = [0.5, 0.6]
    with pytest.raises(ValueError, match=r"bearings\[1, 0\]: a measurement needs a seen "
                                         r"reading \(visibility\[1, 0\] is 0\)"):
        team.update(np.array([[True, True], [False, True]]), bearings=one)
    paper = Estimator(mode="paper").team(env, team.boxes)
    with pytest.raises(ValueError, match="the paper's sequential pass"):
        paper.update(vis, ranges=nan)
