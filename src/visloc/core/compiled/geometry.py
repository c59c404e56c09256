"""Plane predicates with certified answers: orientation signs and segment crossings.

``orient(p, q, r) = det(q - p | r - p)`` (> 0: ``r`` left of ``p -> q``). There is one
orientation predicate, :func:`orient_sign_scalar` (compiled; the kernels call it), with its
array form :func:`orient_sign`, and one exact fallback, :func:`orient_exact` (rational
arithmetic). Closed segments ``[a, b]`` and ``[c, d]`` meet iff ``orient(a, b, c)`` and
``orient(a, b, d)`` are not of one strict sign and ``orient(c, d, a)``, ``orient(c, d, b)``
neither, collinear touching included (:func:`segments_cross_exact`; :func:`segments_cross`
decides all pairs of two sets at once, exactly, with the float signs where certified).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from numba import njit, vectorize

from visloc.core.compiled.rounding import JIT, ORIENT_ERRBOUND, TINY

__all__ = ["orient_sign_scalar", "orient_sign", "orient_exact", "segments_cross_exact",
           "segments_cross", "vertices", "segment_boxes"]


@njit(**JIT)
def orient_sign_scalar(px, py, qx, qy, rx, ry):
    """Certified sign of ``orient(p, q, r)``: ``+1``, ``-1``, or ``0`` where the float value is
    within its error bound (:data:`~visloc.core.compiled.rounding.ORIENT_ERRBOUND`) of zero."""
    t1 = (qx - px) * (ry - py)
    t2 = (qy - py) * (rx - px)
    det = t1 - t2
    if abs(det) > ORIENT_ERRBOUND * (abs(t1) + abs(t2)) + TINY:
        return 1 if det > 0 else -1
    return 0


@vectorize(["int8(float64, float64, float64, float64, float64, float64)"],
           cache=JIT["cache"])
def _orient_sign_v(px, py, qx, qy, rx, ry):
    return orient_sign_scalar(px, py, qx, qy, rx, ry)


def orient_sign(p, q, r) -> np.ndarray:
    """Certified signs of ``orient(p, q, r)`` for points ``(..., 2)`` (broadcast), int8:
    ``0`` where zero or too close to zero to tell in floats."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    return np.asarray(_orient_sign_v(p[..., 0], p[..., 1], q[..., 0], q[..., 1], r[..., 0],
                                     r[..., 1]))


def orient_exact(a, b, c) -> int:
    """Sign of ``det(b - a | c - a)`` computed exactly (floats converted to Fractions)."""
    ax, ay = Fraction(float(a[0])), Fraction(float(a[1]))
    bx, by = Fraction(float(b[0])), Fraction(float(b[1]))
    cx, cy = Fraction(float(c[0])), Fraction(float(c[1]))
    v = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return (v > 0) - (v < 0)


def _on_box(a, b, c) -> bool:
    """``c`` (collinear with a, b) lies in the bounding box of segment ``[a, b]``."""
    return (min(a[0], b[0]) <= c[0] <= max(a[0], b[0])
            and min(a[1], b[1]) <= c[1] <= max(a[1], b[1]))


def _decide(d1: int, d2: int, d3: int, d4: int, a, b, c, d) -> bool:
    """Closed segments meet, from the four exact orientation signs."""
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True
    return ((d1 == 0 and _on_box(c, d, a)) or (d2 == 0 and _on_box(c, d, b))
            or (d3 == 0 and _on_box(a, b, c)) or (d4 == 0 and _on_box(a, b, d)))


def segments_cross_exact(a, b, c, d) -> bool:
    """Closed segments ``[a, b]`` and ``[c, d]`` share a point (exact, collinear-aware)."""
    return _decide(orient_exact(c, d, a), orient_exact(c, d, b), orient_exact(a, b, c),
                   orient_exact(a, b, d), a, b, c, d)


def segments_cross(a, b, segs) -> np.ndarray:
    """``(p, m)`` bool: closed query segment ``[a_k, b_k]`` (``a, b`` ``(p, 2)``) meets
    segment ``segs[l]`` (``(m, 2, 2)``). Exact: certified float signs, and rational arithmetic
    for the pairs where one of the four signs is uncertain."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 2, 2)
    if len(a) == 0 or len(segs) == 0:
        return np.zeros((len(a), len(segs)), dtype=bool)
    A, B = a[:, None], b[:, None]
    C, D = segs[None, :, 0], segs[None, :, 1]
    s1, s2 = orient_sign(A, B, C), orient_sign(A, B, D)   # sides of c, d w.r.t. a -> b
    s3, s4 = orient_sign(C, D, A), orient_sign(C, D, B)   # sides of a, b w.r.t. c -> d
    hit = (s1 * s2 < 0) & (s3 * s4 < 0)
    unsure = (s1 == 0) | (s2 == 0) | (s3 == 0) | (s4 == 0)
    for k, l in zip(*np.nonzero(unsure), strict=True):
        hit[k, l] = segments_cross_exact(a[k], b[k], segs[l, 0], segs[l, 1])
    return hit


def vertices(boxes) -> np.ndarray:
    """The 4 vertices ``(..., 4, 2)`` of boxes ``(..., 2, 2)``: ll, lr, ur, ul."""
    boxes = np.asarray(boxes, dtype=np.float64)
    x = boxes[..., 0, :]
    y = boxes[..., 1, :]
    vx = np.stack([x[..., 0], x[..., 1], x[..., 1], x[..., 0]], axis=-1)
    vy = np.stack([y[..., 0], y[..., 0], y[..., 1], y[..., 1]], axis=-1)
    return np.stack([vx, vy], axis=-1)


def segment_boxes(segments) -> np.ndarray:
    """Bounding boxes ``(m, 2, 2)`` of segments ``(m, 2, 2)`` (exact: min/max of endpoints)."""
    segments = np.asarray(segments, dtype=np.float64)
    return np.stack([segments.min(axis=-2), segments.max(axis=-2)], axis=-1)
