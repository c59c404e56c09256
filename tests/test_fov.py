"""Field of view: the cone contractors are sound for every cone width, and tight."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import sample_box

from visloc.core.fov import cone_angles, fov_pair

MARGIN = 1e-7  # samples this close (rad) to a cone edge are ambiguous in floats: skipped


def _contract(X, Y, holds, hlo, hhi, half):
    a, b = cone_angles(hlo, hhi, half, holds, True)
    X1, Y1 = np.empty((2, 2)), np.empty((2, 2))
    fov_pair(np.ascontiguousarray(X), np.ascontiguousarray(Y), holds, a, b, True, X1, Y1)
    return X1, Y1


def _in_cone(P1, P2, hlo, hhi, half):
    """(k1, k2) bool: the bearing of p2 - p1 within [hlo - half, hhi + half]; and a mask of
    the pairs that are unambiguous (away from the edges and from p1 == p2)."""
    d = P2[None, :, :] - P1[:, None, :]
    ang = np.arctan2(d[..., 1], d[..., 0])
    lo, width = hlo - half, (hhi + half) - (hlo - half)
    rel = np.mod(ang - lo, 2 * math.pi)
    inside = (rel <= width) | (width >= 2 * math.pi)
    dist_edge = np.minimum(np.abs(rel - width), np.minimum(rel, 2 * math.pi - rel))
    clear = (dist_edge > MARGIN) & (np.hypot(d[..., 0], d[..., 1]) > 1e-9)
    return inside, clear


def _box(c, w):
    return np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]], dtype=float)


@settings(max_examples=400, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=4, max_size=4),
       st.lists(st.floats(0, 3), min_size=4, max_size=4),
       st.floats(-20, 20), st.floats(0, 0.2),
       st.sampled_from([0.05, 0.5, 1.0, math.pi / 2 - 1e-3, math.pi / 2, 2.0, 2.9, 3.1]),
       st.integers(0, 2**32 - 1))
def test_fov_is_sound(c, w, heading, herr, half, seed):
    X, Y = _box(c[:2], w[:2]), _box(c[2:], w[2:])
    rng = np.random.default_rng(seed)
    P1, P2 = sample_box(rng, X, 30), sample_box(rng, Y, 30)
    hlo, hhi = heading - herr, heading + herr
    true_heading = hlo + rng.uniform() * (hhi - hlo)  # the truth, somewhere in the interval
    inside, clear = _in_cone(P1, P2, true_heading, true_heading, half)
    for holds, ok in ((True, inside & clear), (False, ~inside & clear)):
        X1, Y1 = _contract(X, Y, holds, hlo, hhi, half)
        a, b = np.nonzero(ok)
        if len(a):
            assert X1[0, 0] <= X1[0, 1] and Y1[0, 0] <= Y1[0, 1], (holds, X, Y, X1, Y1)
        for i, j in zip(a, b, strict=True):
            assert X1[0, 0] <= P1[i, 0] <= X1[0, 1] and X1[1, 0] <= P1[i, 1] <= X1[1, 1], (
                holds, P1[i], X1)
            assert Y1[0, 0] <= P2[j, 0] <= Y1[0, 1] and Y1[1, 0] <= P2[j, 1] <= Y1[1, 1], (
                holds, P2[j], Y1)


def test_fov_exact_values():
    X = np.array([[0.0, 0.0], [0.0, 0.0]])          # the observer at the origin, facing +x
    Y = np.array([[-2.0, 2.0], [-2.0, 2.0]])
    X1, Y1 = _contract(X, Y, True, 0.0, 0.0, math.pi / 4)   # a 90° cone: |y| <= x
    assert Y1[0, 0] == 0.0 and Y1[0, 1] == 2.0
    assert -2.0 <= Y1[1, 0] <= -2.0 + 1e-12 and 2.0 - 1e-12 <= Y1[1, 1] <= 2.0
    X1, Y1 = _contract(X, np.array([[1.0, 2.0], [-0.1, 0.1]]), False, 0.0, 0.0, math.pi / 4)
    assert not (Y1[0, 0] <= Y1[0, 1])                 # in the cone for sure: cannot fail
    X1, Y1 = _contract(X, Y, True, 0.0, 0.0, 3 * math.pi / 4)  # 270°: the box minus a wedge
    assert np.array_equal(Y1, Y)                     # its hull is the whole box


def test_fov_is_tight_against_sampling():
    rng = np.random.default_rng(5)
    ratios = []
    for _ in range(60):
        c = rng.uniform(-3, 3, 4)
        w = rng.uniform(0.1, 1.5, 4)
        X, Y = _box(c[:2], w[:2]), _box(c[2:], w[2:])
        heading, half = rng.uniform(-math.pi, math.pi), rng.choice([0.4, 0.8, 1.5, 2.4])
        P1, P2 = sample_box(rng, X, 300), sample_box(rng, Y, 300)
        for holds in (True, False):
            inside, _ = _in_cone(P1, P2, heading, heading, half)
            ok = inside if holds else ~inside
            if ok.any(axis=0).sum() < 30:  # too few consistent samples to draw a hull
                continue
            _, Y1 = _contract(X, Y, holds, heading, heading, half)
            pts = P2[ok.any(axis=0)]
            area = np.prod(pts.max(0) - pts.min(0))
            ours = np.prod(Y1[:, 1] - Y1[:, 0])
            if ours > 1e-9:
                ratios.append(area / ours)
    med = float(np.median(ratios))
    print(f"FieldOfView: sampled / ours area, median {med:.4f}, worst {min(ratios):.4f} "
          f"over {len(ratios)} cases")
    assert med > 0.95
