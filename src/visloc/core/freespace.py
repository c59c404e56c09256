"""The free-space prior's compiled kernel: the hull of a box minus the interiors of rings.

Robots never enter the interiors of some closed rings ``R`` (those of E+: a "not seen"
reading already assumes it). So ``[x]`` may be replaced by the hull of
``F = [x] \\ ∪ int(R)``. ``F`` is a closed polygonal set; its hull is the hull of its
vertices, each of which is one of

1. a corner of ``[x]`` not in any ring's interior,
2. a ring vertex in ``[x]`` not in any ring's interior,
3. a crossing of an edge of ``[x]`` with a ring edge,
4. a crossing of two ring edges inside ``[x]`` (rings that overlap).

Points of kinds 1-2 are floats, tested exactly: a point on an edge (certified orientation
sign 0, or too close to tell) counts as on the boundary, so it is kept; otherwise the even-odd
crossing count decides. Points of kind 3 are enclosed by interval arithmetic (outward
rounded) and always kept; those of kind 4 are enclosed by the intersection of the two edges'
bounding boxes and always kept. Keeping more points only enlarges the hull, so the result
always contains ``F``, and equals its exact hull when rings do not overlap (up to the
rounding of the kind-3 crossings). A box entirely inside an interior comes back empty.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.geometry import orient_sign_scalar
from visloc.core.rounding import INF, JIT, add_dn, add_up, div_lo_hi, mul_lo_hi

__all__ = ["pack", "free_one", "contract_free"]


def pack(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rings ``(k_i, 2)`` as flat arrays: vertices ``(V, 2)``, ``starts`` ``(r + 1,)`` (ring
    ``i`` is ``verts[starts[i]:starts[i+1]]``) and bounding boxes ``(r, 4)``
    ``[xmin, xmax, ymin, ymax]``."""
    if not rings:
        return np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros((0, 4))
    verts = np.ascontiguousarray(np.concatenate(rings), dtype=np.float64)
    starts = np.cumsum([0] + [len(r) for r in rings]).astype(np.int64)
    bbox = np.array([[r[:, 0].min(), r[:, 0].max(), r[:, 1].min(), r[:, 1].max()]
                     for r in rings], dtype=np.float64).reshape(-1, 4)
    return verts, starts, bbox


@njit(**JIT)
def _in_interior(px, py, verts, starts, bbox, rings):
    """Whether the float point ``p`` is certainly in the interior of one of ``rings``."""
    for i in rings:
        if not (bbox[i, 0] <= px <= bbox[i, 1] and bbox[i, 2] <= py <= bbox[i, 3]):
            continue
        s, e = starts[i], starts[i + 1]
        inside = False
        boundary = False
        for k in range(s, e):
            ax, ay = verts[k, 0], verts[k, 1]
            nk = k + 1 if k + 1 < e else s
            bx, by = verts[nk, 0], verts[nk, 1]
            on_box = min(ax, bx) <= px <= max(ax, bx) and min(ay, by) <= py <= max(ay, by)
            sgn = orient_sign_scalar(ax, ay, bx, by, px, py)
            if on_box and sgn == 0:
                boundary = True
                break
            if (ay > py) != (by > py):
                if sgn == 0:
                    boundary = True  # too close to tell: count as the boundary (kept)
                    break
                if (by > ay and sgn > 0) or (by < ay and sgn < 0):
                    inside = not inside
        if inside and not boundary:
            return True
    return False


@njit(**JIT)
def _grow(acc, xlo, xhi, ylo, yhi):
    acc[0] = min(acc[0], xlo)
    acc[1] = max(acc[1], xhi)
    acc[2] = min(acc[2], ylo)
    acc[3] = max(acc[3], yhi)


@njit(**JIT)
def _line_crossing(c, au, bu, av, bv, nearest):
    """Enclosure ``(lo, hi)`` of the coordinate ``v`` where the segment from ``(au, av)`` to
    ``(bu, bv)`` meets the line ``u = c``: ``v = av + t (bv - av)``, ``t = (c - au) / (bu - au)``,
    outward-rounded; empty (``lo > hi``) where they do not meet (or the segment lies on it)."""
    if not (min(au, bu) <= c <= max(au, bu)) or au == bu:
        return INF, -INF
    tlo, thi = div_lo_hi(add_dn(c, -au, nearest), add_up(c, -au, nearest),
                         add_dn(bu, -au, nearest), add_up(bu, -au, nearest))
    tlo, thi = max(tlo, 0.0), min(thi, 1.0)
    mlo, mhi = mul_lo_hi(tlo, thi, add_dn(bv, -av, nearest), add_up(bv, -av, nearest))
    lo = add_dn(av, mlo, nearest)
    hi = add_up(av, mhi, nearest)
    return max(lo, min(av, bv)), min(hi, max(av, bv))


@njit(**JIT)
def free_one(B, verts, starts, bbox, nearest, out):
    """``out`` ``(2, 2)`` = the hull of box ``B`` minus the rings' interiors (canonical
    empty when nothing is left)."""
    xlo, xhi, ylo, yhi = B[0, 0], B[0, 1], B[1, 0], B[1, 1]
    r = bbox.shape[0]
    near = np.empty(r, np.int64)
    m = 0
    for i in range(r):
        if bbox[i, 0] <= xhi and bbox[i, 1] >= xlo and bbox[i, 2] <= yhi and bbox[i, 3] >= ylo:
            near[m] = i
            m += 1
    if m == 0:
        out[:, :] = B
        return
    rings = near[:m]
    acc = np.array([INF, -INF, INF, -INF])
    # 1. corners of the box
    for cx in (xlo, xhi):
        for cy in (ylo, yhi):
            if not _in_interior(cx, cy, verts, starts, bbox, rings):
                _grow(acc, cx, cx, cy, cy)
    for i in rings:
        s, e = starts[i], starts[i + 1]
        for k in range(s, e):
            ax, ay = verts[k, 0], verts[k, 1]
            nk = k + 1 if k + 1 < e else s
            bx, by = verts[nk, 0], verts[nk, 1]
            # 2. ring vertices in the box
            if xlo <= ax <= xhi and ylo <= ay <= yhi:
                if not _in_interior(ax, ay, verts, starts, bbox, rings):
                    _grow(acc, ax, ax, ay, ay)
            if max(ax, bx) < xlo or min(ax, bx) > xhi or max(ay, by) < ylo or min(ay, by) > yhi:
                continue
            # 3. crossings with the box's edges
            for cx in (xlo, xhi):
                lo, hi = _line_crossing(cx, ax, bx, ay, by, nearest)
                lo, hi = max(lo, ylo), min(hi, yhi)
                if lo <= hi:
                    _grow(acc, cx, cx, lo, hi)
            for cy in (ylo, yhi):
                lo, hi = _line_crossing(cy, ay, by, ax, bx, nearest)
                lo, hi = max(lo, xlo), min(hi, xhi)
                if lo <= hi:
                    _grow(acc, lo, hi, cy, cy)
            # 4. crossings with edges of the other rings (overlapping rings)
            for j in rings:
                if j <= i:
                    continue
                s2, e2 = starts[j], starts[j + 1]
                for q in range(s2, e2):
                    cxa, cya = verts[q, 0], verts[q, 1]
                    nq = q + 1 if q + 1 < e2 else s2
                    dxa, dya = verts[nq, 0], verts[nq, 1]
                    s1 = orient_sign_scalar(ax, ay, bx, by, cxa, cya)
                    s2_ = orient_sign_scalar(ax, ay, bx, by, dxa, dya)
                    s3 = orient_sign_scalar(cxa, cya, dxa, dya, ax, ay)
                    s4 = orient_sign_scalar(cxa, cya, dxa, dya, bx, by)
                    if s1 * s2_ > 0 or s3 * s4 > 0:
                        continue  # certainly apart
                    ilo = max(max(min(ax, bx), min(cxa, dxa)), xlo)
                    ihi = min(min(max(ax, bx), max(cxa, dxa)), xhi)
                    jlo = max(max(min(ay, by), min(cya, dya)), ylo)
                    jhi = min(min(max(ay, by), max(cya, dya)), yhi)
                    if ilo <= ihi and jlo <= jhi:
                        _grow(acc, ilo, ihi, jlo, jhi)
    if acc[0] > acc[1] or acc[2] > acc[3]:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF
        return
    out[0, 0], out[0, 1] = max(acc[0], xlo), min(acc[1], xhi)
    out[1, 0], out[1, 1] = max(acc[2], ylo), min(acc[3], yhi)


@njit(**JIT)
def contract_free(boxes, verts, starts, bbox, nearest):
    """Every box ``(p, 2, 2)`` contracted to the hull of itself minus the rings' interiors."""
    out = np.empty_like(boxes)
    for k in range(boxes.shape[0]):
        free_one(boxes[k], verts, starts, bbox, nearest, out[k])
    return out
