"""Heading as state (visloc.estimate.heading): the angular hull of a box against sampling,
the contraction of a heading by "seen" readings sound (hypothesis, with wrong readings up
to q) and tight against a dense-sampling oracle, and the state's turn and reset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.estimate.heading import HeadingState, angular_hull, contract_headings


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def _in_interval(theta, lo, hi):
    """``theta`` in ``[lo, hi]`` modulo 2π."""
    return (theta - lo) % (2 * math.pi) <= (hi - lo) + 1e-12 or hi - lo >= 2 * math.pi


@pytest.mark.parametrize("seed", range(5))
def test_the_angular_hull_covers_every_direction_of_the_box_and_no_more(seed):
    rng = np.random.default_rng(seed)
    for _ in range(100):
        c, w = rng.uniform(-3, 3, 2), rng.uniform(0.01, 1.5, 2)
        d = np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]])
        a, b = angular_hull(d[None])[0]
        if d[0, 0] <= 0 <= d[0, 1] and d[1, 0] <= 0 <= d[1, 1]:
            assert (a, b) == (-math.inf, math.inf)
            continue
        assert 0 < b - a < math.pi
        pts = rng.uniform(d[:, 0], d[:, 1], (2000, 2))
        corners = np.array([[x, y] for x in d[0] for y in d[1]])
        ang = np.arctan2(np.r_[pts[:, 1], corners[:, 1]], np.r_[pts[:, 0], corners[:, 0]])
        rel = _wrap(ang - (a + b) / 2)
        assert np.all(np.abs(rel) <= (b - a) / 2)  # sound
        assert np.max(rel) >= (b - a) / 2 - 1e-9 and np.min(rel) <= -(b - a) / 2 + 1e-9


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 2), st.booleans())
def test_the_true_heading_survives_its_readings_and_q_wrong_ones(seed, q, measured):
    """A robot with true heading θ in its interval sees subjects (their true positions in
    boxes) whose directions lie in its camera's cone (±α) or, measured, within δ of the true
    bearing; up to ``q`` more readings are wrong (any cone). With ``outliers=q`` the
    contracted heading still holds θ."""
    rng = np.random.default_rng(seed)
    n_sub = int(rng.integers(1, 6))
    p = rng.uniform(-2, 2, 2)
    theta = rng.uniform(-10, 10)
    width = rng.uniform(0.0, 4.0)
    off = rng.uniform(0, width)
    H = np.array([[theta - off, theta - off + width]])
    box_p = np.stack([p - rng.uniform(0, 0.3, 2), p + rng.uniform(0, 0.3, 2)], axis=-1)
    boxes, cones = [box_p], []
    alpha, delta = rng.uniform(0.2, 1.2), rng.uniform(0.01, 0.2)
    while len(cones) < n_sub:
        s = p + rng.uniform(-4, 4, 2)
        bearing = _wrap(math.atan2(*(s - p)[::-1]) - theta)
        if not measured and abs(bearing) > alpha:
            continue  # not in the cone: no detection
        cone = ([bearing - rng.uniform(0, delta), bearing + rng.uniform(0, delta)]
                if measured else [-alpha, alpha])
        boxes.append(np.stack([s - rng.uniform(0, 0.3, 2), s + rng.uniform(0, 0.3, 2)],
                              axis=-1))
        cones.append(cone)
    wrong = int(rng.integers(0, q + 1))
    for _ in range(wrong):
        s = p + rng.uniform(-4, 4, 2)
        boxes.append(np.stack([s - 0.1, s + 0.1], axis=-1))
        b0 = rng.uniform(-math.pi, math.pi)
        cones.append([b0 - 0.05, b0 + 0.05])
    B = np.array(boxes)
    S = np.arange(1, len(B))
    out, dead = contract_headings(H, B, np.zeros(len(S), np.int64), S, np.array(cones),
                                  outliers=q)
    assert not dead[0]
    assert out[0, 0] >= H[0, 0] - 1e-12 and out[0, 1] <= H[0, 1] + 1e-12
    assert _in_interval(theta, out[0, 0], out[0, 1]), (theta, H, out)


@pytest.mark.parametrize("seed", range(6))
def test_the_contraction_is_the_hull_of_the_consistent_headings(seed):
    """Point robot and point subjects: the contracted interval against a dense grid of
    headings over the prior interval, each kept if every reading's cone holds (or all
    but q)."""
    rng = np.random.default_rng(100 + seed)
    q = seed % 2
    p = np.zeros(2)
    theta = rng.uniform(-math.pi, math.pi)
    H = np.array([[theta - 1.0, theta + 1.2]])
    subjects = p + rng.uniform(-4, 4, (4, 2))
    bearings = np.arctan2(subjects[:, 1], subjects[:, 0]) - theta
    cones = np.stack([bearings - 0.3, bearings + 0.2], axis=-1)
    cones[0] += 0.5 * q  # with q = 1 one reading is off
    B = np.concatenate([[np.stack([p, p], axis=-1)], np.stack([subjects, subjects], -1)])
    out, dead = contract_headings(H, B, np.zeros(4, np.int64), np.arange(1, 5), cones,
                                  outliers=q)
    grid = np.linspace(H[0, 0], H[0, 1], 200001)
    ok = np.zeros((4, len(grid)), dtype=bool)
    for r in range(4):
        phi = math.atan2(subjects[r, 1], subjects[r, 0])
        rel = _wrap(phi - grid - (cones[r, 0] + cones[r, 1]) / 2)
        ok[r] = np.abs(rel) <= (cones[r, 1] - cones[r, 0]) / 2
    keep = grid[ok.sum(axis=0) >= 4 - q]
    assert len(keep) and not dead[0]
    step = grid[1] - grid[0]
    assert out[0, 0] <= keep.min() + 1e-12 and out[0, 1] >= keep.max() - 1e-12
    assert out[0, 0] >= keep.min() - step - 1e-9 and out[0, 1] <= keep.max() + step + 1e-9


def test_a_box_around_the_observer_says_nothing_and_contradictions_are_reported():
    H = np.array([[0.0, 1.0]])
    B = np.array([[[0.0, 1.0], [0.0, 1.0]], [[0.5, 0.6], [0.5, 0.6]]])  # inside the box
    out, dead = contract_headings(H, B, np.array([0]), np.array([1]), np.array([[-0.1, 0.1]]))
    assert np.array_equal(out, H) and not dead[0]
    # a subject straight behind a robot facing 0..1 rad, seen dead ahead: no heading fits
    B = np.array([[[0.0, 0.0], [0.0, 0.0]], [[-2.0, -2.0], [-0.1, 0.1]]])
    hs = HeadingState(H)
    gone = hs.contract(B, np.array([0]), np.array([1]), np.array([[-0.1, 0.1]]))
    assert gone[0] and hs.resets == 1
    assert hs.headings[0, 1] - hs.headings[0, 0] == pytest.approx(2 * math.pi)
    # one reading and q = 1: it may be the wrong one, nothing is concluded
    out, dead = contract_headings(H, B, np.array([0]), np.array([1]), np.array([[-0.1, 0.1]]),
                                  outliers=1)
    assert np.array_equal(out, H) and not dead[0]


def test_the_state_turns_outward_and_stays_within_a_turn():
    hs = HeadingState(np.array([[3.0, 3.1], [0.0, 0.0]]), margin=0.02)
    step, axes = hs.predict(np.array([[0.3, 0.4], [-0.1, 0.1]]))
    # robot 0 turned past π: its interval is shifted by 2π so lo is near [-π, π)
    assert axes[0, 0] == pytest.approx(3.3 - 2 * math.pi) and axes[0, 1] > axes[0, 0]
    assert _in_interval(3.35, *axes[0]) and _in_interval(3.3, *axes[0])
    assert step[1, 0] <= -0.12 and step[1, 1] >= 0.12  # hull of before and after ± margin
    for _ in range(100):  # turning without bound ends all around, not wider
        hs.predict(np.array([[0.0, 0.5], [0.0, 0.5]]))
    w = hs.headings[:, 1] - hs.headings[:, 0]
    assert np.all(w <= 2 * math.pi + 1e-9) and np.all(w >= 2 * math.pi - 1e-9)
    with pytest.raises(ValueError, match="turns"):
        hs.predict(np.array([[0.1, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="initial"):
        HeadingState(np.array([[1.0, 0.0]]))
