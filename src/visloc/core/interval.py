"""Guaranteed interval arithmetic over arrays, with outward rounding.

An interval is a NumPy array of shape ``(..., 2)``: ``[..., 0]`` the lower and ``[..., 1]``
the upper bound. A box is an array of shape ``(..., 2, 2)``: ``box[..., axis, 0]`` the lower
and ``box[..., axis, 1]`` the upper bound, axis 0 = x, axis 1 = y.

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

import numpy as np
from numba import vectorize

from visloc.core.compiled import rounding as _r
from visloc.core.compiled.rounding import INF, JIT, rounds_to_nearest

_UFUNC = dict(cache=JIT["cache"])

__all__ = [
    "down", "up", "add_down", "add_up", "sub_down", "sub_up",
    "interval", "iadd", "isub", "ineg", "imul", "idiv", "icos", "isin", "iscale",
    "width", "is_empty", "hull", "hull_reduce", "intersect", "empty_boxes", "contains",
    "boxes_around", "canonical", "contract_add",
]


# --------------------------------------------------------------------------- rounding
# The array forms of the scalar rules of :mod:`visloc.core.compiled.rounding` (one implementation).
@vectorize(["float64(float64)"], **_UFUNC)
def down(x):
    """The next float below ``x`` (``-inf`` stays ``-inf``)."""
    return _r.dn(x)


@vectorize(["float64(float64)"], **_UFUNC)
def up(x):
    """The next float above ``x`` (``+inf`` stays ``+inf``)."""
    return _r.up(x)


@vectorize(["float64(float64, float64, boolean)"], **_UFUNC)
def _add_dn(a, b, nearest):
    return _r.add_dn(a, b, nearest)


@vectorize(["float64(float64, float64, boolean)"], **_UFUNC)
def _add_up(a, b, nearest):
    return _r.add_up(a, b, nearest)


@vectorize(["float64(float64, float64, float64, float64)"], **_UFUNC)
def _mul_lo(alo, ahi, blo, bhi):
    return _r.mul_lo_hi(alo, ahi, blo, bhi)[0]


@vectorize(["float64(float64, float64, float64, float64)"], **_UFUNC)
def _mul_hi(alo, ahi, blo, bhi):
    return _r.mul_lo_hi(alo, ahi, blo, bhi)[1]


@vectorize(["float64(float64, float64, float64, float64)"], **_UFUNC)
def _div_lo(alo, ahi, blo, bhi):
    return _r.div_lo_hi(alo, ahi, blo, bhi)[0]


@vectorize(["float64(float64, float64, float64, float64)"], **_UFUNC)
def _div_hi(alo, ahi, blo, bhi):
    return _r.div_lo_hi(alo, ahi, blo, bhi)[1]


def add_down(a, b):
    """``a + b`` rounded toward ``-inf`` (the largest float ``<=`` the exact sum)."""
    return np.asarray(_add_dn(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64),
                              rounds_to_nearest()))


def add_up(a, b):
    """``a + b`` rounded toward ``+inf``."""
    return np.asarray(_add_up(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64),
                              rounds_to_nearest()))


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


def imul(a, b) -> np.ndarray:
    """``[a] * [b]``: min and max of the four endpoint products, one ulp outward."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    args = (a[..., 0], a[..., 1], b[..., 0], b[..., 1])
    return np.stack(np.broadcast_arrays(_mul_lo(*args), _mul_hi(*args)), axis=-1)


def iscale(a, s) -> np.ndarray:
    """``s * [a]`` for a float ``s`` (array broadcastable to the intervals), one ulp outward."""
    return imul(a, interval(s))


def idiv(a, b) -> np.ndarray:
    """``[a] / [b]``; the entire line ``[-inf, inf]`` where ``0 ∈ [b]`` (sound hull);
    ``inf / inf`` endpoints stand for their limit sets (``[1, inf] / [1, inf] = [0, inf]``)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    args = (a[..., 0], a[..., 1], b[..., 0], b[..., 1])
    return np.stack(np.broadcast_arrays(_div_lo(*args), _div_hi(*args)), axis=-1)


@vectorize(["float64(float64, float64)"], **_UFUNC)
def _cos_lo(lo, hi):
    return _r.cos_lo_hi(lo, hi)[0]


@vectorize(["float64(float64, float64)"], **_UFUNC)
def _cos_hi(lo, hi):
    return _r.cos_lo_hi(lo, hi)[1]


@vectorize(["float64(float64, float64)"], **_UFUNC)
def _sin_lo(lo, hi):
    return _r.sin_lo_hi(lo, hi)[0]


@vectorize(["float64(float64, float64)"], **_UFUNC)
def _sin_hi(lo, hi):
    return _r.sin_lo_hi(lo, hi)[1]


def icos(a) -> np.ndarray:
    """Enclosure of ``{cos t : t in [a]}`` (maximum at ``2k pi``, minimum at ``(2k+1) pi``;
    :func:`visloc.core.compiled.rounding.cos_lo_hi`)."""
    a = np.asarray(a, dtype=np.float64)
    return np.stack([_cos_lo(a[..., 0], a[..., 1]), _cos_hi(a[..., 0], a[..., 1])], axis=-1)


def isin(a) -> np.ndarray:
    """Enclosure of ``{sin t : t in [a]}`` (maximum at ``pi/2 + 2k pi``, minimum at
    ``-pi/2``; :func:`visloc.core.compiled.rounding.sin_lo_hi`)."""
    a = np.asarray(a, dtype=np.float64)
    return np.stack([_sin_lo(a[..., 0], a[..., 1]), _sin_hi(a[..., 0], a[..., 1])], axis=-1)


# --------------------------------------------------------------------------- boxes
def width(boxes) -> np.ndarray:
    """``w([a, b]) = b - a`` per axis: shape ``(..., 2)`` for boxes ``(..., 2, 2)``
    (rounded up; 0 for empty intervals).

    Examples
    --------
    >>> width([[0.0, 2.0], [0.0, 1.0]])
    array([2., 1.])
    >>> width([[1.0, 0.0], [0.0, 1.0]])  # an empty x interval
    array([0., 1.])
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    w = sub_up(boxes[..., 1], boxes[..., 0])
    return np.where(boxes[..., 1] >= boxes[..., 0], w, 0.0)


def is_empty(boxes) -> np.ndarray:
    """True where a box (``(..., 2, 2)``) is empty: some axis has ``lo > hi`` or a NaN bound.

    Examples
    --------
    >>> is_empty([[[0.0, 2.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]])
    array([False,  True])
    """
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
    """Smallest box containing ``[a] ∪ [b]`` (empty operands are neutral if canonical).

    Examples
    --------
    >>> hull([[0.0, 2.0], [0.0, 1.0]], [[1.0, 3.0], [0.5, 4.0]])
    array([[0., 3.],
           [0., 4.]])
    """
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
    """``[a] ∩ [b]`` (may be empty; check with :func:`is_empty`).

    Examples
    --------
    >>> a = np.array([[0.0, 2.0], [0.0, 1.0]])
    >>> intersect(a, [[1.0, 3.0], [0.5, 4.0]])
    array([[1. , 2. ],
           [0.5, 1. ]])
    >>> bool(is_empty(intersect(a, [[5.0, 6.0], [0.0, 1.0]])))
    True
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.stack([np.maximum(a[..., 0], b[..., 0]), np.minimum(a[..., 1], b[..., 1])], axis=-1)


def contains(boxes, points) -> np.ndarray:
    """True where point ``(..., 2)`` lies in the closed box ``(..., 2, 2)``.

    Examples
    --------
    >>> contains([[0.0, 2.0], [0.0, 1.0]], [[1.0, 1.0], [2.5, 0.5]])  # one box, two points
    array([ True, False])
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    return np.all((boxes[..., 0] <= points) & (points <= boxes[..., 1]), axis=-1)


def boxes_around(points, half_width) -> np.ndarray:
    """Boxes ``[p - h, p + h]`` per axis around points ``(..., 2)``, rounded outward."""
    points = np.asarray(points, dtype=np.float64)
    h = np.asarray(half_width, dtype=np.float64)
    return np.stack([sub_down(points, h), add_up(points, h)], axis=-1)


def contract_add(x1, x2, x3):
    """HC4 on ``x1 = x2 + x3`` (the paper's CSP example, Section II-A).

    Forward ``[x1] ∩= [x2] + [x3]``, then backward ``[x2] ∩= [x1] - [x3]`` and
    ``[x3] ∩= [x1] - [x2]``. Intervals are ``(..., 2)`` arrays; returns the three contracted.
    """
    x1 = np.asarray(x1, dtype=np.float64)
    x2 = np.asarray(x2, dtype=np.float64)
    x3 = np.asarray(x3, dtype=np.float64)
    x1 = intersect(x1, iadd(x2, x3))
    x2 = intersect(x2, isub(x1, x3))
    x3 = intersect(x3, isub(x1, x2))
    return x1, x2, x3
