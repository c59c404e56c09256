"""The field-of-view separator's compiled kernels: robot i's camera cone, holds or fails.

"i sees j" needs the bearing of ``v = x_j − x_i`` within ``θ ± α`` (``θ`` robot i's true
heading, known to lie in its compass interval ``[θ_lo, θ_hi]``; ``α`` the camera's half-angle;
``v = 0`` counts as inside). Seen: ``v`` lies in the closed cone ``C`` of angles
``[θ_lo − α, θ_hi + α]``; not seen because of the camera: ``v`` lies outside the cone
``[θ_hi − α, θ_lo + α]`` (:func:`cone_angles`). For a cone ``[a, b]`` with ``w = b − a``:

- ``w >= 2π``: no constraint (holds: nothing removed; fails: impossible, empty);
- ``w <= π``: ``C`` is convex, ``C = H_a ∩ H_b`` (``H_a``: left of the ray at angle ``a``,
  ``H_b``: right of the ray at ``b``). *holds*: ``x_j ∈ [x_i] ⊕ C``; *fails*: ``v`` is in the
  closure of the complement, ``x_j ∈ ([x_i] ⊕ H̄_a^c) ∪ ([x_i] ⊕ H̄_b^c)``;
- ``π < w < 2π``: the complement is the convex open cone ``K`` of angles ``(b, a + 2π)``; the
  roles swap: *holds* is "v outside int K", *fails* is "v in the closure of K".

Building blocks, exact up to the hull and outward-rounded: ``[x_i] ⊕ H`` for a half-plane
``H = {v : det(u, v) >= 0}`` is ``{p : det(u, p) >= min over the corners c of det(u, c)}``;
``[x_i] ⊕ K`` for a convex cone is the intersection of its two ray half-planes and of the
box's own edge half-planes whose outward normals ``n`` satisfy ``n · v <= 0`` on all of ``K``;
the hull of a box cut by two half-planes is exact (:func:`visloc.core.compiled.hc4.polygon`, in its
allocation-free form :func:`visloc.core.compiled.occlusion.polygon`; one half-plane:
:func:`visloc.core.compiled.occlusion.halfplane`, the floats of
:func:`visloc.core.compiled.hc4.halfplane`). The
direction ``u = (cos a, sin a)`` is an interval vector, so each half-plane is the union of
those of all directions in it (a superset: sound). ``[x_i]`` is contracted from ``[x_j]``
through ``x_i ∈ [x_j] ⊕ (−C)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visloc.core.compiled.occlusion import halfplane as box_halfplane
from visloc.core.compiled.occlusion import polygon as box_polygon
from visloc.core.compiled.rounding import (
    FALSE,
    INF,
    JIT,
    TRIG_SLACK,
    TRUE,
    add_dn,
    add_up,
    dn,
    mul_lo_hi,
    up,
)

__all__ = ["cone_angles", "fov_pair"]

_TWO_PI = 2.0 * math.pi
_PI = math.pi
#: The sides of :func:`_left_of` (int64 values, not literals: one compilation for both,
#: :data:`visloc.core.compiled.rounding.TRUE`).
_LEFT, _RIGHT = np.int64(1), np.int64(-1)
#: Angular slack for the float constants: |fl(π) − π| < 1.3e-16 and |fl(2π) − 2π| < 2.5e-16.
_PI_SLACK = 1e-15


@njit(**JIT)
def _unit(a):
    """Interval enclosure of ``(cos a, sin a)`` for a float ``a`` (``a`` within ±20 rad)."""
    c, s = math.cos(a), math.sin(a)
    return (max(-1.0, c - TRIG_SLACK), min(1.0, c + TRIG_SLACK),
            max(-1.0, s - TRIG_SLACK), min(1.0, s + TRIG_SLACK))


@njit(**JIT)
def cone_angles(hlo, hhi, half, holds, nearest):
    """The cone ``[a, b]`` a reading is tested against, for a true heading ``θ ∈ [hlo, hhi]``.

    holds (seen for some θ): the union of the cones, ``[hlo − half, hhi + half]``, rounded
    outward. fails (outside the cone of the true θ, whichever it is): the complement of the
    union of the complements, i.e. outside their intersection ``[hhi − half, hlo + half]``,
    rounded inward (empty, ``a > b``, when the heading is too uncertain). ``a`` is reduced to
    about ``[-π, π)``; the shift by ``k fl(2π)`` is widened (holds) or narrowed (fails) by its
    rounding error. ``(-inf, inf)`` stands for the whole plane.
    """
    if holds:
        a = add_dn(hlo, -half, nearest)
        b = add_up(hhi, half, nearest)
        if not (b - a < _TWO_PI):
            return -INF, INF
    else:
        a = add_up(hhi, -half, nearest)
        b = add_dn(hlo, half, nearest)
        if not (a <= b):
            return INF, -INF
    k = math.floor(a / _TWO_PI + 0.5)
    if k != 0:
        shift = k * _TWO_PI  # fl(2π) and the product err: widen or narrow by the error
        err = abs(shift) * 4.4408920985006262e-16 + 1e-300
        if holds:
            a = dn(add_dn(a, -shift, nearest) - err)
            b = up(add_up(b, -shift, nearest) + err)
        else:
            a = up(add_up(a, -shift, nearest) + err)
            b = dn(add_dn(b, -shift, nearest) - err)
    return a, b


@njit(**JIT)
def _det_min(ux_lo, ux_hi, uy_lo, uy_hi, B, nearest):
    """Lower bound of ``min over the corners c of B`` of ``det(u, c) = u_x c_y − u_y c_x``."""
    best = INF
    for i in range(2):
        for j in range(2):
            p_lo, _ = mul_lo_hi(ux_lo, ux_hi, B[1, j], B[1, j])
            _, q_hi = mul_lo_hi(uy_lo, uy_hi, B[0, i], B[0, i])
            best = min(best, add_dn(p_lo, -q_hi, nearest))
    return best


@njit(**JIT)
def _left_of(a, sign, B, nearest):
    """The half-plane ``sign · det(u_a, p) >= min_{c ∈ B} sign · det(u_a, c)`` (``sign = +1``:
    left of the ray, ``-1``: right of it), as ``A x + B y + C <= 0``: the tuple
    ``(A_lo, A_hi, B_lo, B_hi, C_lo, C_hi)``."""
    cxl, cxh, syl, syh = _unit(a)
    if sign > 0:
        ux_lo, ux_hi, uy_lo, uy_hi = cxl, cxh, syl, syh
    else:
        ux_lo, ux_hi, uy_lo, uy_hi = -cxh, -cxl, -syh, -syl
    m = _det_min(ux_lo, ux_hi, uy_lo, uy_hi, B, nearest)
    # det(u, p) >= m  <=>  u_y x − u_x y + m <= 0
    return uy_lo, uy_hi, -ux_hi, -ux_lo, m, m


@njit(**JIT)
def _in_cone(P, B, a, b, nearest, out):
    """Hull of ``P ∩ (B ⊕ K)``, ``K`` the closed convex cone of angles ``[a, b]``
    (``b − a <= π``), into ``out``."""
    lo0, hi0, lo1, hi1 = P[0, 0], P[0, 1], P[1, 0], P[1, 1]
    # the box's edge half-planes: an axis direction n with n · v <= 0 on all of K
    axl, axh, ayl, ayh = _unit(a)
    bxl, bxh, byl, byh = _unit(b)
    # n = -x: every v in K has v_x >= 0. Both rays strictly right (certified: the enclosure
    # of cos is >= 0, so cos >= the slack > 0) and the cone at most π wide: it is the short
    # arc between them, inside the right half-plane.
    if axl >= 0 and bxl >= 0:
        lo0 = max(lo0, B[0, 0])
    if axh <= 0 and bxh <= 0:
        hi0 = min(hi0, B[0, 1])
    if ayl >= 0 and byl >= 0:
        lo1 = max(lo1, B[1, 0])
    if ayh <= 0 and byh <= 0:
        hi1 = min(hi1, B[1, 1])
    if lo0 > hi0 or lo1 > hi1:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF
        return
    c0 = _left_of(a, _LEFT, B, nearest)
    c1 = _left_of(b, _RIGHT, B, nearest)
    # the exact hull of the box cut by the two half-planes: hc4.polygon's floats (with its
    # third constraint absent), without allocations (visloc.core.compiled.occlusion.polygon)
    r = box_polygon(lo0, hi0, lo1, hi1, c0, c1, c1, TRUE, FALSE, nearest)
    if r[0] > r[1] or r[2] > r[3] or r[0] != r[0] or r[2] != r[2]:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF
    else:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = r[0], r[1], r[2], r[3]


@njit(**JIT)
def _out_cone(P, B, a, b, nearest, out):
    """Hull of ``P ∩ (B ⊕ closure(complement of K))``, ``K`` the convex cone ``[a, b]``:
    the union of ``B ⊕`` (right of ray ``a``) and ``B ⊕`` (left of ray ``b``)."""
    acc0, acc1, acc2, acc3 = INF, -INF, INF, -INF
    for side in range(2):
        c = _left_of(a, _RIGHT, B, nearest) if side == 0 else _left_of(b, _LEFT, B, nearest)
        r = box_halfplane(P[0, 0], P[0, 1], P[1, 0], P[1, 1], c[0], c[1], c[2], c[3], c[4],
                          nearest)
        if r[0] <= r[1] and r[2] <= r[3]:
            acc0, acc1 = min(acc0, r[0]), max(acc1, r[1])
            acc2, acc3 = min(acc2, r[2]), max(acc3, r[3])
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = acc0, acc1, acc2, acc3
    if acc0 > acc1:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF


@njit(**JIT)
def _contract(P, B, a, b, holds, nearest, out):
    """``P`` (the box of the end of ``v``) from ``B`` (its start), cone ``[a, b]``."""
    if a > b:                    # fails with an empty cone: every bearing is outside it
        out[:, :] = P
        return
    w = b - a
    if not (w < _TWO_PI):        # the whole plane: holds always, fails never
        if holds:
            out[:, :] = P
        else:
            out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF
        return
    if w <= _PI:
        if holds:
            _in_cone(P, B, a, b, nearest, out)
        else:
            _out_cone(P, B, a, b, nearest, out)
        return
    # wider than π: the complement (b, a + 2π) is a convex cone; the roles swap. "holds" cuts
    # the box by the complement, so a smaller complement is sound; "fails" keeps points in
    # it, so a larger one is. fl(2π) differs from 2π by < 2.5e-16: _PI_SLACK covers it.
    if holds:
        a2 = add_up(b, _PI_SLACK, nearest)
        b2 = add_dn(add_dn(a, _TWO_PI, nearest), -_PI_SLACK, nearest)
        _out_cone(P, B, a2, b2, nearest, out)
    else:
        a2 = add_dn(b, -_PI_SLACK, nearest)
        b2 = add_up(add_up(a, _TWO_PI, nearest), _PI_SLACK, nearest)
        if b2 - a2 > _PI:  # the widened complement is no longer convex: keep everything
            out[:, :] = P
            return
        _in_cone(P, B, a2, b2, nearest, out)


@njit(**JIT)
def fov_pair(X, Y, holds, a, b, nearest, X1, Y1):
    """One ordered pair (``X`` the observer's box, ``Y`` the observed): contract to
    "``Y − X`` within the cone ``[a, b]``" (``holds``) or outside it, ``Y`` first, then ``X``
    from the new ``Y`` through the opposite cone ``[a + π, b + π]``; into ``X1, Y1``, both
    canonical-empty if inconsistent."""
    _contract(Y, X, a, b, holds, nearest, Y1)
    if not (Y1[0, 0] <= Y1[0, 1]):
        X1[:, :] = Y1
        return
    if a <= b and b - a < _TWO_PI:  # the opposite cone, widened (holds) or narrowed (fails)
        if holds:                     # for fl(π) != π
            ao = add_dn(add_dn(a, _PI, nearest), -_PI_SLACK, nearest)
            bo = add_up(add_up(b, _PI, nearest), _PI_SLACK, nearest)
        else:
            ao = add_up(add_up(a, _PI, nearest), _PI_SLACK, nearest)
            bo = add_dn(add_dn(b, _PI, nearest), -_PI_SLACK, nearest)
    else:
        ao, bo = a, b
    _contract(X, Y1, ao, bo, holds, nearest, X1)
    if not (X1[0, 0] <= X1[0, 1]):
        Y1[:, :] = X1
