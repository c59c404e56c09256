"""The separator algebra: ``~s`` (complement), ``a | b`` (union) with ``&`` (intersection),
over the built-in separators and a separator written in Python.

Soundness, sampled: random boxes, points in them and true headings in the compass
intervals; the expression is decided exactly at each pair of points (rational arithmetic
for the line of sight and the range; the bearing in floats, skipping samples within
``MARGIN`` of a cone's edge); every pair of points consistent with a reading survives its
contraction (one reading, or both of an ordered pair)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import crosses, sample_box

from visloc.core.separators import All, Any, FieldOfView, MaxRange, Not, Occlusion, Separator

MARGIN = 1e-7
WALL = np.array([[[0.0, -1.5], [0.5, 1.5]]])


class LeftOf(Separator):
    """A separator written in Python: ``x1 <= x2`` (holds) or ``x1 >= x2`` (fails, the
    closure of ``x1 > x2``)."""

    def _holds(self, X, Y):
        X, Y = X.copy(), Y.copy()
        X[:, 0, 1] = np.minimum(X[:, 0, 1], Y[:, 0, 1])
        Y[:, 0, 0] = np.maximum(Y[:, 0, 0], X[:, 0, 0])
        return X, Y

    def _fails(self, X, Y):
        X, Y = X.copy(), Y.copy()
        X[:, 0, 0] = np.maximum(X[:, 0, 0], Y[:, 0, 0])
        Y[:, 0, 1] = np.minimum(Y[:, 0, 1], X[:, 0, 1])
        return X, Y

    def __repr__(self) -> str:
        return "LeftOf()"


# ----------------------------------------------------------------------------- atoms
# each atom: (separator, truth(p, q, heading) -> (holds, decidable))

def _occ():
    def truth(p, q, th):
        return not crosses(p, q, WALL[0, 0], WALL[0, 1]), True
    return Occlusion(WALL, WALL), truth


def _range(r):
    def truth(p, q, th):
        d2 = sum((Fraction(float(a)) - Fraction(float(b))) ** 2 for a, b in zip(p, q, strict=True))
        return d2 <= Fraction(r) ** 2, True
    return MaxRange(r), truth


def _fov(half):
    def truth(p, q, th):
        d = q - p
        if math.hypot(d[0], d[1]) < 1e-9:
            return True, False
        rel = (math.atan2(d[1], d[0]) - th + math.pi) % (2 * math.pi) - math.pi
        return abs(rel) <= half, abs(abs(rel) - half) > MARGIN
    return FieldOfView(half), truth


def _left():
    def truth(p, q, th):
        return p[0] <= q[0], p[0] != q[0]
    return LeftOf(), truth


ATOMS = {"occ": _occ, "range": lambda: _range(2.0), "fov": lambda: _fov(1.0),
         "wide": lambda: _fov(2.5), "left": _left}


def _build(expr):
    """``expr``: an atom name or ``("not", e)``, ``("or", a, b)``, ``("and", a, b)``."""
    if isinstance(expr, str):
        return ATOMS[expr]()
    op, *args = expr
    parts = [_build(a) for a in args]
    seps = [s for s, _ in parts]
    truths = [t for _, t in parts]

    def truth(p, q, th):
        vals = [t(p, q, th) for t in truths]
        ok = all(v[1] for v in vals)
        if op == "not":
            return not vals[0][0], ok
        if op == "or":
            return any(v[0] for v in vals), ok
        return all(v[0] for v in vals), ok
    sep = {"not": lambda: ~seps[0], "or": lambda: seps[0] | seps[1],
           "and": lambda: seps[0] & seps[1]}[op]()
    return sep, truth


EXPRS = [
    ("not", "occ"), ("not", "range"), ("not", "fov"), ("not", "wide"), ("not", "left"),
    ("or", "occ", "range"), ("or", "range", "fov"), ("or", "occ", "fov"),
    ("or", "left", "range"), ("or", "wide", "occ"),
    ("not", ("or", "occ", "range")), ("and", ("not", "range"), "occ"),
    ("or", ("not", "fov"), "range"), ("and", "fov", ("or", "occ", "left")),
    ("not", ("and", "occ", "fov")), ("or", ("and", "range", "occ"), ("not", "left")),
]


def _box(c, w):
    return np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]], dtype=float)


def _inside(box, p):
    return box[0, 0] <= p[0] <= box[0, 1] and box[1, 0] <= p[1] <= box[1, 1]


@pytest.mark.parametrize("expr", EXPRS, ids=str)
@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4),
       st.lists(st.floats(0.05, 2.0), min_size=4, max_size=4),
       st.floats(-4, 4), st.floats(-4, 4), st.floats(0, 0.1), st.booleans(),
       st.integers(0, 2**32 - 1))
def test_every_consistent_sample_survives(expr, c, w, h1, h2, herr, both, seed):
    sep, truth = _build(expr)
    X, Y = _box(c[:2], w[:2]), _box(c[2:], w[2:])
    rng = np.random.default_rng(seed)
    P, Q = sample_box(rng, X, 8), sample_box(rng, Y, 8)
    axes1 = np.array([[h1 - herr, h1 + herr]])
    axes2 = np.array([[h2 - herr, h2 + herr]])
    kw = {"axes": axes1} if sep.directional else {}
    results = {}
    for p in P:
        for q in Q:
            t1 = h1 - herr + rng.uniform() * 2 * herr
            a, ok_a = truth(p, q, t1)
            if not ok_a:
                continue
            if both and sep.directional:
                t2 = h2 - herr + rng.uniform() * 2 * herr
                b, ok_b = truth(q, p, t2)
                if not ok_b:
                    continue
                key = (a, b)
                if key not in results:
                    results[key] = sep.contract(X[None], Y[None], np.array([a]),
                                                back=np.array([int(b)]), axes2=axes2, **kw)
            else:
                key = (a,)
                if key not in results:
                    results[key] = sep.contract(X[None], Y[None], np.array([a]), **kw)
            R1, R2 = results[key]
            assert _inside(R1[0], p) and _inside(R2[0], q), (expr, X, Y, key, p, q, R1, R2)


# ----------------------------------------------------------------------------- structure


def test_complement_swaps_holds_and_fails_exactly():
    rng = np.random.default_rng(1)
    for make in (_occ, lambda: _range(2.0), _left):
        s, _ = make()
        for _ in range(20):
            X = _box(rng.uniform(-3, 3, 2), rng.uniform(0.1, 2, 2))
            Y = _box(rng.uniform(-3, 3, 2), rng.uniform(0.1, 2, 2))
            for a, b in (((~s).holds(X, Y), s.fails(X, Y)), ((~s).fails(X, Y), s.holds(X, Y))):
                assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        assert ~~s is s and isinstance(~s, Not)
    cam = FieldOfView(1.0)
    X, Y = _box((0, 0), (0.5, 0.5)), _box((3, 1), (0.5, 2))
    ax = np.array([0.1, 0.2])
    for seen in (True, False):
        got = (~cam).contract(X, Y, seen, axes=ax)
        want = cam.contract(X, Y, not seen, axes=ax)
        assert all(np.array_equal(g, h) for g, h in zip(got, want, strict=True))


def test_union_is_the_hull_of_holds_and_fails_in_turn():
    occ, _ = _occ()
    rng_, _ = _range(2.0)
    u = occ | rng_
    assert isinstance(u, Any) and not u.compiled and u.parts == (occ, rng_)
    assert (u | LeftOf()).parts[:2] == (occ, rng_)  # associative: flattened
    X = np.array([[-2.0, -0.5], [-1.0, 1.0]])
    Y = np.array([[1.0, 3.0], [-1.0, 1.0]])
    h, f = u.holds(X, Y), u.fails(X, Y)
    a, b = occ.holds(X, Y), rng_.holds(X, Y)
    for k in (0, 1):
        lo = np.minimum(a[k][:, 0], b[k][:, 0])
        hi = np.maximum(a[k][:, 1], b[k][:, 1])
        assert np.array_equal(h[k], np.stack([lo, hi], axis=-1))
    f1 = occ.fails(X, Y)
    f2 = rng_.fails(*f1)
    assert all(np.array_equal(g, w) for g, w in zip(f, f2, strict=True))
    # the fails of a union of complementary conditions is empty: one of them holds
    r = MaxRange(1.0)
    assert np.all(np.isinf((r | ~r).fails(X, Y)[0]) | (
        (r | ~r).fails(X, Y)[0][:, 0] > (r | ~r).fails(X, Y)[0][:, 1])[:, None])


def test_combinations_need_the_camera_axes_and_one_mount():
    cam = FieldOfView(1.0)
    for s in (~cam, cam | MaxRange(2.0), All([~cam, LeftOf()])):
        assert s.directional
        with pytest.raises(ValueError, match="directional"):
            s.holds(np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[2.0, 3.0], [0.0, 1.0]]))
    assert np.array_equal((~FieldOfView(1.0, 0.5)).axes(np.array([[0.0, 0.1]])),
                          FieldOfView(1.0, 0.5).axes(np.array([[0.0, 0.1]])))
    with pytest.raises(ValueError, match="same mount"):
        FieldOfView(1.0) | FieldOfView(0.5, 0.3)
    assert (FieldOfView(1.0) | ~FieldOfView(0.5)).directional  # the same camera: fine
