"""Plane geometry with guaranteed enclosures: ``det``, ``orient`` and box vertices.

``det(u | v) = u1 v2 - u2 v1`` and ``orient(p, q, x) = det(q - p | x - p)`` (> 0: ``x`` left of
``p -> q``), DESIGN.md section 3. For fixed points ``p, q``, ``orient(p, q, x)`` is affine in
``x``: ``orient(p, q, x) = a x_1 + b x_2 + c`` with ``a = -(q_2 - p_2)``, ``b = q_1 - p_1``,
``c = (q_2 - p_2) p_1 - (q_1 - p_1) p_2``. The coefficients are returned as intervals that
enclose the exact reals (see :mod:`visloc.hc4` for the ``(..., 3, 2)`` layout).
"""

from __future__ import annotations

import numpy as np

from .interval import imul, interval, isub, sub_down, sub_up

__all__ = ["orient_coef", "orient_sign", "signed", "vertices", "segment_boxes"]


def _diff(q, p) -> np.ndarray:
    """Interval enclosing the exact ``q - p`` for float arrays (rounded exactly outward)."""
    return np.stack([sub_down(q, p), sub_up(q, p)], axis=-1)


def orient_coef(p, q) -> np.ndarray:
    """Interval coefficients ``(..., 3, 2)`` of ``x -> orient(p, q, x)`` for points ``(..., 2)``."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    dx = _diff(q[..., 0], p[..., 0])
    dy = _diff(q[..., 1], p[..., 1])
    a = -dy[..., ::-1]
    c = isub(imul(dy, interval(p[..., 0])), imul(dx, interval(p[..., 1])))
    return np.stack(np.broadcast_arrays(a, dx, c), axis=-2)


def signed(coef, sign) -> np.ndarray:
    """Coefficients of ``sign * (a x + b y + c)`` for ``sign`` in {+1, -1} (exact)."""
    coef = np.asarray(coef, dtype=np.float64)
    sign = np.asarray(sign)
    return np.where((sign > 0)[..., None, None], coef, -coef[..., ::-1])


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


# Shewchuk's static error bound for orient2d, (3 + 16 eps) eps, doubled so that it also holds
# when the FPU rounds in a fixed direction (errors then reach one ulp, not half an ulp).
_ORIENT_ERRBOUND = 2.0 * (3.0 + 16.0 * 2.0**-53) * 2.0**-53
_TINY = 1e-290  # below this, products may underflow: the sign is then reported uncertain


def orient_sign(p, q, r) -> np.ndarray:
    """Certified sign of ``orient(p, q, r)``: ``+1``, ``-1``, or ``0`` where the float value
    is within its rounding error bound of zero (zero or too close to tell), int8 array."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    t1 = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
    t2 = (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
    det = t1 - t2
    bound = _ORIENT_ERRBOUND * (np.abs(t1) + np.abs(t2)) + _TINY
    return (np.sign(det) * (np.abs(det) > bound)).astype(np.int8)
