"""Field of view: the cone contractors are sound for every cone width, and tight."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import sample_box

from visloc.core.compiled.fov import cone_angles, fov_pair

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


def _in_cone_with_hc4(P, B, a, b):
    """The cone contraction as first written: hc4.polygon with a zero third constraint."""
    from visloc.core.compiled import fov
    from visloc.core.compiled.hc4 import polygon

    lo, hi = [P[0, 0], P[1, 0]], [P[0, 1], P[1, 1]]
    axl, axh, ayl, ayh = fov._unit(a)
    bxl, bxh, byl, byh = fov._unit(b)
    if axl >= 0 and bxl >= 0:
        lo[0] = max(lo[0], B[0, 0])
    if axh <= 0 and bxh <= 0:
        hi[0] = min(hi[0], B[0, 1])
    if ayl >= 0 and byl >= 0:
        lo[1] = max(lo[1], B[1, 0])
    if ayh <= 0 and byh <= 0:
        hi[1] = min(hi[1], B[1, 1])
    if lo[0] > hi[0] or lo[1] > hi[1]:
        return None
    Q = np.array([[lo[0], hi[0]], [lo[1], hi[1]]])
    cons = np.zeros((3, 3, 2))
    cons[0] = np.reshape(fov._left_of(a, 1, B, True), (3, 2))
    cons[1] = np.reshape(fov._left_of(b, -1, B, True), (3, 2))
    r = polygon(Q, cons, True)
    if r[0] > r[1] or r[2] > r[3]:
        return None
    return np.array([[r[0], r[1]], [r[2], r[3]]])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=4, max_size=4),
       st.lists(st.floats(0.01, 3), min_size=4, max_size=4),
       st.floats(-4, 4), st.floats(0.05, 3.1))
def test_cone_hulls_are_the_hc4_ones(c, w, a, width):
    """The allocation-free hulls of the cone contractions give hc4's floats: the cone
    (hc4.polygon with a zero third constraint) and its complement (two hc4.halfplane)."""
    from visloc.core.compiled import fov
    from visloc.core.compiled.hc4 import halfplane

    P, B = _box(c[:2], w[:2]), _box(c[2:], w[2:])
    out = np.empty((2, 2))
    fov._in_cone(P, B, a, a + width, True, out)
    want = _in_cone_with_hc4(P, B, a, a + width)
    if want is None:
        assert out[0, 0] > out[0, 1]
    else:
        assert np.array_equal(out, want)
    fov._out_cone(P, B, a, a + width, True, out)
    acc = [np.inf, -np.inf, np.inf, -np.inf]
    for ang, sign in ((a, -1), (a + width, 1)):
        bb = np.array([P[0, 0], P[0, 1], P[1, 0], P[1, 1]])
        halfplane(bb, np.reshape(fov._left_of(ang, sign, B, True), (3, 2)), True)
        if bb[0] <= bb[1] and bb[2] <= bb[3]:
            acc = [min(acc[0], bb[0]), max(acc[1], bb[1]), min(acc[2], bb[2]),
                   max(acc[3], bb[3])]
    if acc[0] > acc[1]:
        assert out[0, 0] > out[0, 1]
    else:
        assert out.ravel().tolist() == acc
