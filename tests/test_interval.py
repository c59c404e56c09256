"""Interval arithmetic: exact CSP example, outward rounding against exact rationals / mpmath."""

from fractions import Fraction

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.core.interval import (
    boxes_around,
    canonical,
    contains,
    contract_add,
    empty_boxes,
    hull,
    hull_reduce,
    iadd,
    icos,
    idiv,
    imul,
    intersect,
    interval,
    is_empty,
    isin,
    isub,
    width,
)

INF = np.inf
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def test_csp_example_contracts_exactly():
    """Paper Section II-A / DESIGN.md s. 2: x1 = x2 + x3."""
    x1, x2, x3 = contract_add(interval(7, INF), interval(-INF, 2), interval(-INF, 9))
    assert x1.tolist() == [7.0, 11.0]
    assert x2.tolist() == [-2.0, 2.0]
    assert x3.tolist() == [5.0, 9.0]


def test_point_one_plus_point_two_encloses_three_tenths():
    s = iadd(interval(0.1), interval(0.2))
    exact = Fraction(0.1) + Fraction(0.2)
    assert Fraction(s[0]) <= exact <= Fraction(s[1])
    assert Fraction(s[0]) < Fraction(s[1])  # the float sum is inexact, so it is widened
    assert Fraction(3, 10) != exact  # (the decimal 0.3 is not what the floats add up to)


def test_exact_sums_stay_exact():
    assert iadd(interval(1.5), interval(2.25)).tolist() == [3.75, 3.75]
    assert isub(interval(1.0, 2.0), interval(0.5, 0.75)).tolist() == [0.25, 1.5]


def _enclosed(iv, exact):
    return Fraction(iv[0]) <= exact <= Fraction(iv[1])


@settings(max_examples=500, deadline=None)
@given(finite, finite, finite, finite)
def test_add_sub_mul_enclose_exact_rationals(a, b, c, d):
    A = interval(min(a, b), max(a, b))
    B = interval(min(c, d), max(c, d))
    for x in (A[0], A[1]):
        for y in (B[0], B[1]):
            fx, fy = Fraction(float(x)), Fraction(float(y))
            assert _enclosed(iadd(A, B), fx + fy)
            assert _enclosed(isub(A, B), fx - fy)
            assert _enclosed(imul(A, B), fx * fy)


@settings(max_examples=500, deadline=None)
@given(finite, finite, st.floats(min_value=1e-3, max_value=1e6), st.floats(0, 10))
def test_div_encloses_exact_rationals(a, b, lo, extra):
    A = interval(min(a, b), max(a, b))
    for sign in (1, -1):
        B = interval(lo, lo + extra) if sign > 0 else interval(-lo - extra, -lo)
        q = idiv(A, B)
        for x in A:
            for y in B:
                assert _enclosed(q, Fraction(float(x)) / Fraction(float(y)))


def test_division_by_interval_containing_zero_is_the_line():
    assert idiv(interval(1.0, 2.0), interval(-1.0, 1.0)).tolist() == [-INF, INF]


@settings(max_examples=400, deadline=None)
@given(st.floats(-50, 50), st.floats(0, 7))
def test_cos_sin_enclose_mpmath(t, w):
    mpmath.mp.prec = 200
    iv = interval(t, t + w)
    c, s = icos(iv), isin(iv)
    for u in np.linspace(t, t + w, 41):
        mu = mpmath.mpf(float(u))
        assert mpmath.mpf(float(c[0])) <= mpmath.cos(mu) <= mpmath.mpf(float(c[1]))
        assert mpmath.mpf(float(s[0])) <= mpmath.sin(mu) <= mpmath.mpf(float(s[1]))


def test_cos_sin_extrema_inside():
    assert icos(interval(-0.1, 0.1))[1] == 1.0
    assert icos(interval(3.0, 3.3))[0] == -1.0
    assert isin(interval(1.5, 1.7))[1] == 1.0
    assert isin(interval(-1.7, -1.5))[0] == -1.0
    assert icos(interval(0.0, 7.0)).tolist() == [-1.0, 1.0]
    lo, hi = icos(interval(0.5, 0.6))
    assert hi - lo < np.cos(0.5) - np.cos(0.6) + 1e-14


def test_box_helpers():
    a = np.array([[0.0, 2.0], [1.0, 3.0]])
    b = np.array([[1.0, 5.0], [-1.0, 2.0]])
    assert hull(a, b).tolist() == [[0.0, 5.0], [-1.0, 3.0]]
    assert intersect(a, b).tolist() == [[1.0, 2.0], [1.0, 2.0]]
    assert width(a).tolist() == [2.0, 2.0]
    c = np.array([[3.0, 4.0], [0.0, 1.0]])
    assert bool(is_empty(intersect(a, c)))
    assert not bool(is_empty(a))
    e = empty_boxes(3)
    assert e.shape == (3, 2, 2) and is_empty(e).all()
    assert hull(a, empty_boxes()).tolist() == a.tolist()
    assert hull_reduce(np.stack([a, b, empty_boxes()])).tolist() == hull(a, b).tolist()
    assert is_empty(hull_reduce(np.zeros((0, 2, 2))))
    nan_box = np.array([[np.nan, 1.0], [0.0, 1.0]])
    assert is_empty(nan_box)
    assert is_empty(canonical(nan_box)) and np.isinf(canonical(nan_box)).all()
    assert contains(a, [1.0, 3.0]) and not contains(a, [2.5, 2.0])
    w = width(intersect(a, c))
    assert w.tolist()[0] == 0.0


def test_boxes_around_are_outward():
    bx = boxes_around(np.array([[0.1, 0.7]]), 0.5)
    assert Fraction(bx[0, 0, 0]) <= Fraction(0.1) - Fraction(0.5)
    assert Fraction(bx[0, 1, 1]) >= Fraction(0.7) + Fraction(0.5)


@pytest.mark.parametrize("shape", [(), (4,), (2, 3)])
def test_vectorized_shapes(shape):
    rng = np.random.default_rng(0)
    lo = rng.uniform(-1, 1, shape)
    A = interval(lo, lo + 1)
    assert iadd(A, A).shape == (*shape, 2)
    assert imul(A, A).shape == (*shape, 2)
    assert icos(A).shape == (*shape, 2)
