"""Guaranteed interval arithmetic over arrays, with outward rounding.

An interval is a NumPy array of shape ``(..., 2)``: ``[..., 0]`` the lower and ``[..., 1]``
the upper bound. A box is an array of shape ``(..., 2, 2)``: ``box[..., axis, 0]`` the lower
and ``box[..., axis, 1]`` the upper bound, axis 0 = x, axis 1 = y (DESIGN.md section 2).

Guarantee: every lower bound is rounded down and every upper bound up, so the computed
interval encloses the exact real result. Sums and differences are rounded *exactly* in the
requested direction (an error-free TwoSum tells whether the float result is exact), so exact
results stay exact (the paper's CSP example contracts to exactly ``[7, 11]``). Products and
quotients are rounded one ulp outward (``numpy.nextafter``), which encloses the exact result
under any rounding mode. If the FPU is not rounding to nearest (a library such as Codac may
switch it to upward), sums are widened by one ulp too (:func:`rounds_to_nearest`).

An empty interval has ``lo > hi`` (or a NaN bound); the canonical empty interval is
``[+inf, -inf]``, which behaves correctly under :func:`hull` and :func:`intersect`.
"""

from __future__ import annotations

import math

import numpy as np

INF = np.inf

__all__ = [
    "down", "up", "add_down", "add_up", "sub_down", "sub_up",
    "interval", "iadd", "isub", "ineg", "imul", "idiv", "icos", "isin", "iscale",
    "width", "is_empty", "hull", "hull_reduce", "intersect", "empty_boxes", "contains",
    "boxes_around", "canonical",
]


# --------------------------------------------------------------------------- rounding
def down(x):
    """The next float below ``x`` (``-inf`` stays ``-inf``)."""
    return np.nextafter(x, -INF)


def up(x):
    """The next float above ``x`` (``+inf`` stays ``+inf``)."""
    return np.nextafter(x, INF)


_ONE = np.float64(1.0)
_THREE = np.float64(3.0)
_TIE_BREAKER = np.float64(2.0**-53 * (1.0 + 2.0**-7))  # 1 + this rounds up only to nearest


def rounds_to_nearest() -> bool:
    """Whether the FPU currently rounds to nearest (some libraries switch it: importing
    ``codac`` sets round-upward). Sums are rounded exactly only under round-to-nearest;
    otherwise every sum is widened by one ulp, which is sound under any rounding mode."""
    return bool((_ONE + _TIE_BREAKER == 1.0 + 2.0**-52) & (_ONE / _THREE == 0.3333333333333333))


def _two_sum_err(a, b, s):
    """Exact error ``(a + b) - s`` of the float sum ``s = fl(a + b)`` (Knuth's TwoSum).

    NaN when an operand or ``s`` is infinite; callers then round outward.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        bb = s - a
        return (a - (s - bb)) + (b - bb)


def add_down(a, b):
    """``a + b`` rounded toward ``-inf`` (the largest float ``<=`` the exact sum)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        s = a + b
    exact_inf = np.isinf(a) | np.isinf(b)  # inf + finite is exact
    if not rounds_to_nearest():
        return np.where(exact_inf, s, down(s))
    e = _two_sum_err(a, b, s)
    return np.where((e < 0) | (np.isnan(e) & ~exact_inf), down(s), s)


def add_up(a, b):
    """``a + b`` rounded toward ``+inf``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        s = a + b
    exact_inf = np.isinf(a) | np.isinf(b)
    if not rounds_to_nearest():
        return np.where(exact_inf, s, up(s))
    e = _two_sum_err(a, b, s)
    return np.where((e > 0) | (np.isnan(e) & ~exact_inf), up(s), s)


def sub_down(a, b):
    """``a - b`` rounded toward ``-inf``."""
    return add_down(a, -np.asarray(b, dtype=np.float64))


def sub_up(a, b):
    """``a - b`` rounded toward ``+inf``."""
    return add_up(a, -np.asarray(b, dtype=np.float64))


# --------------------------------------------------------------------------- intervals
def interval(lo, hi=None) -> np.ndarray:
    """Build interval array(s) ``[lo, hi]`` of shape ``(..., 2)`` (``hi`` defaults to ``lo``)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = lo if hi is None else np.asarray(hi, dtype=np.float64)
    lo, hi = np.broadcast_arrays(lo, hi)
    return np.stack([lo, hi], axis=-1)


def iadd(a, b) -> np.ndarray:
    """``[a] + [b] = [a_lo + b_lo, a_hi + b_hi]``, rounded outward."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.stack([add_down(a[..., 0], b[..., 0]), add_up(a[..., 1], b[..., 1])], axis=-1)


def isub(a, b) -> np.ndarray:
    """``[a] - [b] = [a_lo - b_hi, a_hi - b_lo]``, rounded outward."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.stack([sub_down(a[..., 0], b[..., 1]), sub_up(a[..., 1], b[..., 0])], axis=-1)


def ineg(a) -> np.ndarray:
    """``-[a] = [-a_hi, -a_lo]`` (exact)."""
    a = np.asarray(a, dtype=np.float64)
    return -a[..., ::-1]


def _products(a, b):
    with np.errstate(invalid="ignore"):
        p = np.stack([a[..., 0] * b[..., 0], a[..., 0] * b[..., 1],
                      a[..., 1] * b[..., 0], a[..., 1] * b[..., 1]], axis=-1)
    return np.where(np.isnan(p), 0.0, p)  # 0 * inf = 0 in interval arithmetic


def imul(a, b) -> np.ndarray:
    """``[a] * [b]``: min and max of the four endpoint products, one ulp outward."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    p = _products(a, b)
    lo = down(p.min(axis=-1))
    hi = up(p.max(axis=-1))
    return np.stack([lo, hi], axis=-1)


def iscale(a, s) -> np.ndarray:
    """``s * [a]`` for a float ``s`` (array broadcastable to the intervals), one ulp outward."""
    return imul(a, interval(s))


def idiv(a, b) -> np.ndarray:
    """``[a] / [b]``; the entire line ``[-inf, inf]`` where ``0 ∈ [b]`` (sound hull)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    zero_in_b = (b[..., 0] <= 0) & (b[..., 1] >= 0)
    safe = np.where(zero_in_b[..., None], 1.0, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.stack([a[..., 0] / safe[..., 0], a[..., 0] / safe[..., 1],
                      a[..., 1] / safe[..., 0], a[..., 1] / safe[..., 1]], axis=-1)
    lo = down(q.min(axis=-1))
    hi = up(q.max(axis=-1))
    lo = np.where(zero_in_b, -INF, lo)
    hi = np.where(zero_in_b, INF, hi)
    return np.stack([lo, hi], axis=-1)


# Absolute error allowance for libm's cos/sin on [-1, 1] (glibc: < 1 ulp, i.e. < 2.3e-16).
_TRIG_SLACK = 4.0 * np.finfo(np.float64).eps
_TWO_PI = 2.0 * math.pi


def _contains_phase(lo, hi, phase):
    """Whether ``[lo, hi]`` contains a point ``phase + 2 k pi`` (conservative: True if unsure)."""
    k = np.ceil((lo - phase) / _TWO_PI - 1e-9)
    t = phase + k * _TWO_PI
    tol = 1e-9 * np.maximum(1.0, np.abs(t))
    return t <= hi + tol


def _trig(a, f, top: float, bottom: float) -> np.ndarray:
    """Enclosure of ``{f(t) : t in [a]}`` for ``f`` = cos or sin: endpoint values widened by
    the libm error bound, ``+1`` where the interval contains ``top + 2k pi``, ``-1`` where it
    contains ``bottom + 2k pi``."""
    a = np.asarray(a, dtype=np.float64)
    lo_t, hi_t = a[..., 0], a[..., 1]
    v0, v1 = f(lo_t), f(hi_t)
    lo = np.minimum(v0, v1) - _TRIG_SLACK
    hi = np.maximum(v0, v1) + _TRIG_SLACK
    full = (hi_t - lo_t) >= _TWO_PI
    hi = np.where(full | _contains_phase(lo_t, hi_t, top), 1.0, hi)
    lo = np.where(full | _contains_phase(lo_t, hi_t, bottom), -1.0, lo)
    return np.stack([np.maximum(lo, -1.0), np.minimum(hi, 1.0)], axis=-1)


def icos(a) -> np.ndarray:
    """Enclosure of ``{cos t : t in [a]}`` (maximum at ``2k pi``, minimum at ``(2k+1) pi``)."""
    return _trig(a, np.cos, 0.0, math.pi)


def isin(a) -> np.ndarray:
    """Enclosure of ``{sin t : t in [a]}`` (maximum at ``pi/2 + 2k pi``, minimum at ``-pi/2``)."""
    return _trig(a, np.sin, 0.5 * math.pi, -0.5 * math.pi)


# --------------------------------------------------------------------------- boxes
def width(boxes) -> np.ndarray:
    """``w([a, b]) = b - a`` per axis: shape ``(..., 2)`` for boxes ``(..., 2, 2)``
    (rounded up; 0 for empty intervals)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    w = sub_up(boxes[..., 1], boxes[..., 0])
    return np.where(boxes[..., 1] >= boxes[..., 0], w, 0.0)


def is_empty(boxes) -> np.ndarray:
    """True where a box (``(..., 2, 2)``) is empty: some axis has ``lo > hi`` or a NaN bound."""
    boxes = np.asarray(boxes, dtype=np.float64)
    return ~np.all(boxes[..., 0] <= boxes[..., 1], axis=-1)


def canonical(boxes) -> np.ndarray:
    """Replace every empty box by the canonical empty box ``[+inf, -inf]^2``."""
    boxes = np.asarray(boxes, dtype=np.float64)
    empty = is_empty(boxes)
    if not empty.any():
        return boxes
    out = boxes.copy()
    out[empty, :, 0] = INF
    out[empty, :, 1] = -INF
    return out


def empty_boxes(shape: int | tuple[int, ...] = ()) -> np.ndarray:
    """Canonical empty boxes ``[+inf, -inf]^2`` of the given leading shape: ``(*shape, 2, 2)``."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    out = np.empty((*shape, 2, 2))
    out[..., 0] = INF
    out[..., 1] = -INF
    return out


def hull(a, b) -> np.ndarray:
    """Smallest box containing ``[a] ∪ [b]`` (empty operands are neutral if canonical)."""
    a = canonical(a)
    b = canonical(b)
    return np.stack([np.minimum(a[..., 0], b[..., 0]), np.maximum(a[..., 1], b[..., 1])], axis=-1)


def hull_reduce(boxes, axis: int = 0) -> np.ndarray:
    """Hull of boxes along a leading ``axis`` (an empty stack gives the empty box)."""
    boxes = canonical(boxes)
    axis = axis % (boxes.ndim - 2)
    lo = boxes[..., 0].min(axis=axis, initial=INF)
    hi = boxes[..., 1].max(axis=axis, initial=-INF)
    return np.stack([lo, hi], axis=-1)


def intersect(a, b) -> np.ndarray:
    """``[a] ∩ [b]`` (may be empty; check with :func:`is_empty`)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.stack([np.maximum(a[..., 0], b[..., 0]), np.minimum(a[..., 1], b[..., 1])], axis=-1)


def contains(boxes, points) -> np.ndarray:
    """True where point ``(..., 2)`` lies in the closed box ``(..., 2, 2)``."""
    boxes = np.asarray(boxes, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    return np.all((boxes[..., 0] <= points) & (points <= boxes[..., 1]), axis=-1)


def boxes_around(points, half_width) -> np.ndarray:
    """Boxes ``[p - h, p + h]`` per axis around points ``(..., 2)``, rounded outward."""
    points = np.asarray(points, dtype=np.float64)
    h = np.asarray(half_width, dtype=np.float64)
    return np.stack([sub_down(points, h), add_up(points, h)], axis=-1)
