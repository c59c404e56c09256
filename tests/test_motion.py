"""The odometry model's absolute part ``a``: ``d = d~ / (1 + ε) + η``, ``|ε| <= e``,
``|η| <= a``, so ``d ∈ [max(0, d~ / (1 + e) - a), d~ / (1 - e) + a]``, outward-rounded."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from visloc.core.interval import (
    add_down,
    add_up,
    icos,
    idiv,
    imul,
    interval,
    isin,
    sub_down,
    sub_up,
)
from visloc.estimate.motion import MotionModel
from visloc.estimate.team import Team


def distance_interval(mm: MotionModel, d_meas: float) -> tuple[float, float]:
    """``[d]`` of one measured step (:meth:`MotionModel.distances`)."""
    lo, hi = mm.distances(np.array([d_meas]))[0]
    return float(lo), float(hi)


@given(st.floats(0.0, 10.0), st.floats(0.0, 0.5), st.floats(-1.0, 1.0), st.floats(0.0, 0.2),
       st.floats(-1.0, 1.0))
@settings(max_examples=300, deadline=None)
def test_true_distance_inside(d_meas, e, eps_frac, a, eta_frac):
    """Every true ``d = d~ / (1 + ε) + η >= 0`` (exact rational arithmetic) is in ``[d]``."""
    eps, eta = eps_frac * e, eta_frac * a
    assume(abs(eps) <= e and abs(eta) <= a)
    d_true = Fraction(d_meas) / (1 + Fraction(eps)) + Fraction(eta)
    assume(d_true >= 0)
    lo, hi = distance_interval(MotionModel(e, 0.0, a), d_meas)
    assert Fraction(lo) <= d_true <= Fraction(hi)
    assert a == 0 or lo >= 0  # never a negative path length (a = 0: the relative model)


@given(st.floats(0.0, 10.0), st.floats(0.0, 0.45), st.floats(0.0, 0.2), st.floats(-1.0, 1.0))
@settings(max_examples=300, deadline=None)
def test_design_bound_inside(d_meas, e_design, a, frac):
    """DESIGN section 10's ``|d - d~| <= a + e' d~`` is covered with ``e = e' / (1 - e')``
    (rounded up here): every such ``d >= 0`` is in ``[d]``."""
    d_true = Fraction(d_meas) + Fraction(frac) * (Fraction(a) + Fraction(e_design)
                                                  * Fraction(d_meas))
    assume(d_true >= 0 and abs(frac) <= 1)
    e = math.nextafter(math.nextafter(e_design / (1.0 - e_design), math.inf), math.inf)
    assert Fraction(e) >= Fraction(e_design) / (1 - Fraction(e_design))
    lo, hi = distance_interval(MotionModel(e, 0.0, a), d_meas)
    assert Fraction(lo) <= d_true <= Fraction(hi)


@given(st.lists(st.tuples(st.floats(0.0, 5.0), st.floats(-1e4, 1e4)), min_size=1,
                max_size=20),
       st.floats(0.0, 0.2), st.floats(0.0, 0.5), st.floats(0.0, 0.3),
       st.sampled_from([0.0]) | st.floats(0.0, 0.05))
@settings(max_examples=150, deadline=None)
def test_compiled_motion_is_the_interval_formula(readings, e, h, a, b):
    """Compiled ``[d] (cos [θ], sin [θ]) + [-b, b]²`` with ``a`` equals the array formula bit
    for bit (``a = 0``: the relative model's formula; ``b = 0``: the box without ``b``, the
    very bytes of a model that never heard of it)."""
    d = np.array([u for u, _ in readings])
    th = np.array([v for _, v in readings])
    one_plus = interval(add_down(1.0, e), add_up(1.0, e))
    one_minus = interval(sub_down(1.0, e), sub_up(1.0, e))
    lo, hi = idiv(interval(d), one_plus)[..., 0], idiv(interval(d), one_minus)[..., 1]
    if a > 0:
        lo, hi = np.maximum(0.0, sub_down(lo, a)), add_up(hi, a)
    dist = np.stack([lo, hi], axis=-1)
    theta = np.stack([sub_down(th, h), add_up(th, h)], axis=-1)
    ref = np.stack([imul(dist, icos(theta)), imul(dist, isin(theta))], axis=-2)
    if b > 0:
        ref = np.stack([sub_down(ref[..., 0], b), add_up(ref[..., 1], b)], axis=-1)
    mm = MotionModel(e, h, a, b)
    assert np.array_equal(mm.displacement(d, th), ref)
    assert np.array_equal(mm.distances(d), dist)
    if b == 0:
        plain = MotionModel(e, h, a)
        assert mm.displacement(d, th).tobytes() == plain.displacement(d, th).tobytes()
        both = np.stack([th, th], axis=-1)
        assert mm.displacement(d, both).tobytes() == plain.displacement(d, both).tobytes()


def test_exact_values():
    """``d~ = 1``, ``e = 0.25``, ``a = 0.5``: ``[1/1.25 - 0.5, 1/0.75 + 0.5] = [0.3, 1.8333]``;
    a robot commanded to stand (``d~ = 0``) may creep ``a``; ``a`` never makes ``d < 0``."""
    lo, hi = distance_interval(MotionModel(0.25, 0.0, 0.5), 1.0)
    assert lo == pytest.approx(0.3, abs=1e-15) and lo <= 0.3
    assert hi == pytest.approx(1.0 / 0.75 + 0.5, abs=1e-15) and hi >= 1.0 / 0.75 + 0.5
    lo, hi = distance_interval(MotionModel(0.25, 0.0, 0.5), 0.0)
    assert lo == 0.0 and hi >= 0.5 and hi == pytest.approx(0.5, abs=1e-15)
    assert distance_interval(MotionModel(0.1, 0.0, 2.0), 1.0)[0] == 0.0


def test_team_and_estimator_carry_a():
    from visloc.estimate.config import Estimator
    from visloc.maps.builtins import builtin_environment

    team = Team.around([[1.0, 1.0]], 0.5, inner=np.zeros((0, 2, 2)), outer=np.zeros((0, 2, 2)),
                       distance_absolute_error=0.1, heading_error=0.0)
    assert team.distance_absolute_error == 0.1
    boxes = team.predict([0.0], [0.0])  # commanded to stand: it may creep a = 0.1 forward
    assert boxes[0, 0, 0] <= 0.5 and boxes[0, 0, 1] >= 1.6
    assert boxes[0, 0, 0] == pytest.approx(0.5) and boxes[0, 0, 1] == pytest.approx(1.6)
    env = builtin_environment("E1")
    t = Estimator().team(env, team.boxes, distance_absolute_error=0.02)
    assert t.distance_absolute_error == 0.02
    assert Estimator().team(env, team.boxes).distance_absolute_error == 0.0


@pytest.mark.parametrize("a", [-0.1, math.inf, math.nan])
def test_bad_a(a):
    with pytest.raises(ValueError, match="distance_absolute_error: expected a finite a >= 0"):
        MotionModel(0.01, 0.01, a)


# -------------------------------------------- the direction-free displacement error ``b``

def test_displacement_error_exact_values():
    """``b = 0.25``: a robot commanded to stand (``d~ = 0``, ``e = a = h = 0``) may be anywhere
    in ``[-0.25, 0.25]²``; a step of 1 m along ``x``: ``[0.75, 1.25] x [-0.25, 0.25]``;
    :meth:`MotionModel.excess` is the L-infinity distance from that box."""
    mm = MotionModel(0.0, 0.0, 0.0, 0.25)
    for d, th, want in ((0.0, np.array([0.0]), [[-0.25, 0.25], [-0.25, 0.25]]),
                        (1.0, np.array([[0.0, 0.0]]), [[0.75, 1.25], [-0.25, 0.25]])):
        box = mm.displacement(np.array([d]), th)[0]
        assert np.allclose(box, want, rtol=0, atol=1e-14)  # rounded outward
        assert (box[:, 0] <= np.array(want)[:, 0]).all()
        assert (box[:, 1] >= np.array(want)[:, 1]).all()
    got = mm.excess(np.array([1.0, 1.0, 1.0]), np.zeros(3),
                    np.array([[1.0, 0.2], [1.5, 0.0], [0.5, -0.5]]))
    assert got[0] == 0.0 and np.allclose(got[1:], 0.25, rtol=0, atol=1e-14)
    assert np.isnan(mm.excess(np.array([1.0]), np.zeros(1), np.array([[np.nan, 0.0]])))[0]


@pytest.mark.parametrize("b", [-0.1, math.inf, math.nan])
def test_bad_b(b):
    with pytest.raises(ValueError, match="displacement_error: expected a finite b >= 0"):
        MotionModel(0.01, 0.01, 0.0, b)


def test_team_and_estimator_carry_b():
    from visloc.estimate.config import Estimator
    from visloc.maps.builtins import builtin_environment

    team = Team.around([[1.0, 1.0]], 0.5, inner=np.zeros((0, 2, 2)), outer=np.zeros((0, 2, 2)),
                       displacement_error=0.1, heading_error=0.0, distance_error=0.0)
    assert team.displacement_error == 0.1 and team.distance_absolute_error == 0.0
    boxes = team.predict([1.0], [0.0])  # 1 m along x, anywhere within 0.1 m of it
    assert np.allclose(boxes[0], [[1.4, 2.6], [0.4, 1.6]], rtol=0, atol=1e-14)
    assert boxes[0, 0, 0] <= 1.4 and boxes[0, 0, 1] >= 2.6
    assert boxes[0, 1, 0] <= 0.4 and boxes[0, 1, 1] >= 1.6
    env = builtin_environment("E1")
    assert Estimator().team(env, team.boxes, displacement_error=0.02).displacement_error == 0.02
    assert Estimator().team(env, team.boxes).displacement_error == 0.0
