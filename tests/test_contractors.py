"""C_V and C_notV: soundness (hypothesis), tightness (shapely oracle), reference, pruning."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracle import (
    crossing_matrix,
    exact_visible_hull,
    inner_hidden_hull,
    polygon_visible_hulls,
    sample_box,
)
from reference import ref_contract_hidden, ref_contract_visible

from visloc import candidates, contract_hidden, contract_visible, is_empty


def _inside(boxes, pts):
    return ((boxes[0, 0] <= pts[:, 0]) & (pts[:, 0] <= boxes[0, 1])
            & (boxes[1, 0] <= pts[:, 1]) & (pts[:, 1] <= boxes[1, 1]))


def check_sound(b1, b2, segs, seed=0, k=14):
    rng = np.random.default_rng(seed)
    P1, P2 = sample_box(rng, b1, k), sample_box(rng, b2, k)
    cross = crossing_matrix(P1, P2, segs)
    v1, v2 = contract_visible(b1, b2, segs)
    h1, h2 = contract_hidden(b1, b2, segs)
    for ok, r1, r2, what in ((~cross, v1, v2, "C_V"), (cross, h1, h2, "C_notV")):
        a, b = np.nonzero(ok)
        if len(a) == 0:
            continue
        assert not is_empty(r1) and not is_empty(r2), f"{what} emptied a consistent pair"
        lost1 = ~_inside(r1, P1[a])
        lost2 = ~_inside(r2, P2[b])
        assert not lost1.any(), f"{what} removed consistent x1 {P1[a][lost1][0]} -> {r1}"
        assert not lost2.any(), f"{what} removed consistent x2 {P2[b][lost2][0]} -> {r2}"
    return cross


# ------------------------------------------------------------------ hypothesis scenes
coord = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
half = st.one_of(st.just(0.0), st.floats(1e-9, 1e-6), st.floats(1e-3, 2.0), st.floats(2.0, 25.0))


@st.composite
def boxes(draw):
    cx, cy, wx, wy = draw(coord), draw(coord), draw(half), draw(half)
    return np.array([[cx - wx, cx + wx], [cy - wy, cy + wy]])


@st.composite
def scene(draw):
    b1, b2 = draw(boxes()), draw(boxes())
    segs = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["random", "vertex", "collinear", "touching", "crossing",
                                     "point"]))
        b = b1 if draw(st.booleans()) else b2
        vert = np.array([b[0, draw(st.integers(0, 1))], b[1, draw(st.integers(0, 1))]])
        p = np.array([draw(coord), draw(coord)])
        if kind == "random":
            s = [p, [draw(coord), draw(coord)]]
        elif kind == "vertex":      # an endpoint on a box vertex
            s = [vert, p]
        elif kind == "collinear":   # along the line of a box edge
            if draw(st.booleans()):
                s = [[draw(coord), vert[1]], [draw(coord), vert[1]]]
            else:
                s = [[vert[0], draw(coord)], [vert[0], draw(coord)]]
        elif kind == "touching":    # an endpoint on a box edge
            t = draw(st.floats(0, 1))
            s = [[b[0, 0] + t * (b[0, 1] - b[0, 0]), vert[1]], p]
        elif kind == "crossing":    # straight through a box
            c = b.mean(axis=1)
            d = np.array([draw(st.floats(-1, 1)), draw(st.floats(-1, 1))]) * 40
            s = [c - d, c + d]
        else:                       # a degenerate, zero-length segment
            s = [p, p]
        segs.append(np.asarray(s, dtype=float))
    return b1, b2, np.stack(segs)


@settings(max_examples=1500, deadline=None, suppress_health_check=list(HealthCheck))
@given(scene(), st.integers(0, 2**31))
def test_contractors_never_remove_a_consistent_pair(sc, seed):
    b1, b2, segs = sc
    check_sound(b1, b2, segs, seed)


def test_soundness_on_random_batches():
    """Thousands of random (boxes, segments) cases through the batched path."""
    rng = np.random.default_rng(7)
    for trial in range(300):
        c = rng.uniform(0, 10, (2, 2))
        w = rng.uniform(0.01, 2.0, (2, 2))
        b1 = np.stack([c[0] - w[0], c[0] + w[0]], -1)
        b2 = np.stack([c[1] - w[1], c[1] + w[1]], -1)
        segs = rng.uniform(0, 10, (int(rng.integers(1, 8)), 2, 2))
        check_sound(b1, b2, segs, seed=trial, k=10)


def test_batches_match_one_pair_at_a_time():
    rng = np.random.default_rng(3)
    p = 25
    c = rng.uniform(0, 10, (p, 2, 2))
    w = rng.uniform(0.05, 1.5, (p, 2, 2))
    B1 = np.stack([c[:, 0] - w[:, 0], c[:, 0] + w[:, 0]], -1)
    B2 = np.stack([c[:, 1] - w[:, 1], c[:, 1] + w[:, 1]], -1)
    segs = rng.uniform(0, 10, (12, 2, 2))
    for f in (contract_visible, contract_hidden):
        R1, R2 = f(B1, B2, segs)
        for i in range(p):
            r1, r2 = f(B1[i], B2[i], segs)
            assert np.array_equal(R1[i], r1) and np.array_equal(R2[i], r2)


# ------------------------------------------------------------------ exact examples
def test_hidden_exact_shadow_example():
    seg = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    b1 = np.array([[-2.0, 3.0], [-2.0, -1.0]])
    b2 = np.array([[0.4, 0.6], [1.0, 1.5]])
    r1, r2 = contract_hidden(b1, b2, seg)
    # the rays from (0.6, 1) through e1 and from (0.4, 1) through e2 reach y = -2 at -1.2, 2.2
    assert r1 == pytest.approx(np.array([[-1.2, 2.2], [-2.0, -1.0]]), abs=1e-12)
    assert r1[0, 0] <= -1.2 and r1[0, 1] >= 2.2
    assert np.array_equal(r2, b2)


def test_visible_empties_a_box_entirely_in_the_umbra():
    seg = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    b1 = np.array([[0.2, 0.8], [-2.0, -1.0]])
    b2 = np.array([[0.4, 0.6], [1.0, 1.5]])
    r1, r2 = contract_visible(b1, b2, seg)
    assert is_empty(r1) and is_empty(r2)


def test_hidden_with_no_blocker_is_empty():
    seg = np.array([[[20.0, 20.0], [21.0, 20.0]]])
    b = np.array([[0.0, 1.0], [0.0, 1.0]])
    r1, r2 = contract_hidden(b, b + 3, seg)
    assert is_empty(r1) and is_empty(r2)
    r1, r2 = contract_hidden(b, b + 3, np.zeros((0, 2, 2)))
    assert is_empty(r1) and is_empty(r2)


# ------------------------------------------------------------------ tightness vs shapely
def _random_pair(rng):
    c = rng.uniform(0, 10, (2, 2))
    w = rng.uniform(0.1, 1.5, (2, 2))
    b1 = np.stack([c[0] - w[0], c[0] + w[0]], -1)
    b2 = np.stack([c[1] - w[1], c[1] + w[1]], -1)
    return b1, b2


def _area(b):
    return (b[0, 1] - b[0, 0]) * (b[1, 1] - b[1, 0])


def tightness_ratios(n=60, seed=11):
    """Area of the oracle hull / area of ours (1 = exact), over single-segment cases where the
    oracle removes at least 5 % of ``[x1]`` (the informative ones), for C_V and C_notV."""
    rng = np.random.default_rng(seed)
    vis, hid = [], []
    while len(vis) < n or len(hid) < n:
        b1, b2 = _random_pair(rng)
        mid = 0.5 * (b1.mean(1) + b2.mean(1))
        d = rng.normal(size=2) * rng.uniform(0.3, 3.0)
        seg = np.array([[mid - d, mid + d]])
        ours = contract_visible(b1, b2, seg)[0]
        exact = exact_visible_hull(b1, b2, seg[0, 0], seg[0, 1])
        if len(vis) < n and exact is not None and _area(exact) < 0.95 * _area(b1):
            assert not is_empty(ours)
            assert np.all(ours[:, 0] <= exact[:, 0] + 1e-9)
            assert np.all(ours[:, 1] >= exact[:, 1] - 1e-9)
            vis.append(_area(exact) / _area(ours))
        ours = contract_hidden(b1, b2, seg)[0]
        if len(hid) >= n or is_empty(ours) or _area(ours) >= 0.95 * _area(b1):
            continue  # (the oracle is inside ours: an uncontracted case is uninformative)
        inner = inner_hidden_hull(b1, b2, seg[0, 0], seg[0, 1])
        if inner is not None and 0 < _area(inner):
            assert not is_empty(ours)
            assert np.all(ours[:, 0] <= inner[:, 0] + 1e-9)
            assert np.all(ours[:, 1] >= inner[:, 1] - 1e-9)
            hid.append(_area(inner) / _area(ours))
    return np.array(vis), np.array(hid)


def test_tightness_against_polygon_clipping():
    vis, hid = tightness_ratios()
    for name, r in (("C_V    exact/ours ", vis), ("C_notV oracle/ours", hid)):
        print(f"\n{name} area ratio: median {np.median(r):.9f} worst {r.min():.9f} (n={len(r)})")
    assert vis.min() > 1 - 1e-6          # C_V is exact for one segment
    assert np.median(hid) > 0.999        # C_notV: the sampled oracle is an inner bound
    assert hid.min() > 0.98


def test_all_chords_of_a_convex_obstacle_give_its_exact_umbra():
    """C_V over the segments between all pairs of vertices of a convex obstacle ``Q`` is the
    exact C_V of the whole obstacle, up to points of ``Q`` (where no robot is): ``[x1]``
    minus the umbra of ``[x2]`` behind ``Q`` (polygon clipping) lies in the result, and the
    result lies in the hull of that set and ``[x1] ∩ Q``. (The umbra is bounded by the two
    outer common tangents of ``[x2]`` and ``Q``; they touch ``Q`` at two vertices, and the
    chord between them casts it.) So a rectangle's ring and two diagonals, or a triangle's
    ring, already give its exact umbra."""
    rng = np.random.default_rng(3)
    tested = cut = 0
    for _ in range(300):
        c = rng.uniform(-1, 1, 2)
        t = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(3, 7)))
        pts = c + rng.uniform(0.1, 0.5) * np.stack([np.cos(t), np.sin(t)], 1)
        q = np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]
        i, j = np.triu_indices(len(q), 1)
        chords = np.stack([q[i], q[j]], axis=1)
        lo1 = c + rng.uniform(-2.5, 0.5, 2)
        b1 = np.stack([lo1, lo1 + rng.uniform(0.2, 1.5, 2)], axis=1)
        d = rng.normal(size=2)
        lo2 = c + 3.0 * d / np.linalg.norm(d)
        b2 = np.stack([lo2, lo2 + rng.uniform(0.1, 1.0, 2)], axis=1)
        if shapely.box(b2[0, 0], b2[1, 0], b2[0, 1], b2[1, 1]).intersects(shapely.Polygon(q)):
            continue
        exact, loose = polygon_visible_hulls(b1, b2, q)
        ours = contract_visible(b1, b2, chords, rounds=1)[0]
        tested += 1
        if exact is None:  # all of [x1] outside Q is hidden: emptied, or cut to a part of Q
            assert is_empty(ours) or (loose is not None and np.all(ours[:, 0] >= loose[:, 0] - 1e-9)
                                      and np.all(ours[:, 1] <= loose[:, 1] + 1e-9))
            continue
        assert np.all(ours[:, 0] <= exact[:, 0] + 1e-9) and np.all(ours[:, 1] >= exact[:, 1] - 1e-9)
        assert np.all(ours[:, 0] >= loose[:, 0] - 1e-9) and np.all(ours[:, 1] <= loose[:, 1] + 1e-9)
        cut += not np.array_equal(ours, b1)
    assert tested > 150 and cut >= 10, (tested, cut)  # (300 and 16 when written)


# ------------------------------------------------------------------ reference, pruning
def _random_batch(rng, p, m):
    c = rng.uniform(0, 10, (p, 2, 2))
    w = rng.uniform(0.05, 2.0, (p, 2, 2))
    B1 = np.stack([c[:, 0] - w[:, 0], c[:, 0] + w[:, 0]], -1)
    B2 = np.stack([c[:, 1] - w[:, 1], c[:, 1] + w[:, 1]], -1)
    return B1, B2, rng.uniform(0, 10, (m, 2, 2))


@pytest.mark.parametrize("seed", range(4))
def test_vectorized_equals_reference(seed):
    rng = np.random.default_rng(seed)
    B1, B2, segs = _random_batch(rng, 30, 8)
    for vec, ref in ((contract_visible, ref_contract_visible),
                     (contract_hidden, ref_contract_hidden)):
        R1, R2 = vec(B1, B2, segs)
        for i in range(len(B1)):
            q1, q2 = ref(B1[i], B2[i], segs)
            for a, b in ((R1[i], q1), (R2[i], q2)):
                assert is_empty(a) == is_empty(b), (vec.__name__, i)
                if not is_empty(a):
                    np.testing.assert_allclose(a, b, atol=1e-6, err_msg=vec.__name__)


@pytest.mark.parametrize("seed", range(6))
def test_pruning_changes_no_result(seed):
    rng = np.random.default_rng(100 + seed)
    B1, B2, segs = _random_batch(rng, 60, 40)
    for f in (contract_visible, contract_hidden):
        a = f(B1, B2, segs, prune=True)
        b = f(B1, B2, segs, prune=False)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_pruned_segments_cannot_meet_the_hull():
    """Every segment dropped by ``candidates`` misses the convex hull of the two boxes."""
    from shapely.geometry import LineString, MultiPoint

    rng = np.random.default_rng(5)
    B1, B2, segs = _random_batch(rng, 40, 60)
    keep = candidates(B1, B2, segs)
    assert 0 < keep.sum() < keep.size
    for i in range(len(B1)):
        pts = [(b[0, a], b[1, c]) for b in (B1[i], B2[i]) for a in (0, 1) for c in (0, 1)]
        hull = MultiPoint(pts).convex_hull
        for k in np.flatnonzero(~keep[i]):
            assert not hull.intersects(LineString(segs[k])), (i, k)


@pytest.mark.parametrize("f", [contract_visible, contract_hidden])
def test_bad_shapes_are_named(f):
    seg = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    with pytest.raises(ValueError, match="b1: expected a box"):
        f(np.zeros((3, 2)), np.zeros((3, 2)), seg)
    with pytest.raises(ValueError, match="do not broadcast"):
        f(np.zeros((2, 2, 2)), np.zeros((3, 2, 2)), seg)
    with pytest.raises(ValueError, match="segments"):
        f(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((3, 2)))
