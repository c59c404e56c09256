"""The free-space prior's compiled kernel: the hull of a box minus the interiors of polygons.

Robots never enter the interiors of some closed polygons ``P`` (with holes: a polygon is an
exterior ring and hole rings; a point is inside when the even-odd count over all its rings
is odd). So ``[x]`` may be replaced by the hull of ``F = [x] \\ ∪ int(P)``. ``F`` is a closed
polygonal set; its hull is the hull of its vertices, each of which is one of

1. a corner of ``[x]`` not in any polygon's interior,
2. a polygon vertex in ``[x]`` not in any polygon's interior,
3. a crossing of an edge of ``[x]`` with a polygon edge,
4. a crossing of two polygon edges inside ``[x]`` (polygons that overlap).

Points of kinds 1-2 are floats, tested exactly: a point on an edge (certified orientation
sign 0, or too close to tell) counts as on the boundary, so it is kept; otherwise the even-odd
crossing count decides. Points of kind 3 are enclosed by interval arithmetic (outward
rounded) and always kept; those of kind 4 are enclosed by the intersection of the two edges'
bounding boxes and always kept. Keeping more points only enlarges the hull, so the result
always contains ``F``, and equals its exact hull when polygons do not overlap (up to the
rounding of the kind-3 crossings). A box entirely inside an interior comes back empty.

*Merged* (interior-disjoint) polygons, e.g. the exact union of a grid's non-free cells
(:func:`visloc.maps.trace.cell_polygons`), need no kind 4 and no test of kind 2 (a vertex
of one lies on its boundary, so in no interior): :func:`pack` with ``disjoint=True``. A
seam between two solid cells is then no edge at all, so it is not taken for free space.

The edges are stored polygon by polygon in chunks of :data:`CHUNK` edges with a bounding box
each, so that a long ring (a wall around a whole map) costs a few box tests per chunk that
misses the box.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from visloc.core.compiled.geometry import orient_sign_scalar
from visloc.core.compiled.rounding import INF, JIT, add_dn, add_up, div_lo_hi, mul_lo_hi

__all__ = ["CHUNK", "as_polygons", "pack", "free_one", "contract_free"]

#: Edges per chunk (one bounding box each).
CHUNK = 16
#: Header of the packed index: polygons, chunks, disjoint flag.
_HEAD = 3


def as_polygons(regions) -> list[tuple[np.ndarray, ...]]:
    """Polygons as tuples of rings ``(exterior, *holes)``, each ``(k, 2)`` float with
    ``k >= 3`` finite vertices (not repeated at the end); an item of ``regions`` is either
    one ring (a polygon without holes) or a sequence of rings."""
    out = []
    for i, reg in enumerate(regions):
        if isinstance(reg, np.ndarray) and reg.ndim == 2:
            rings: Sequence = [reg]
        else:
            rings = list(reg)
        poly = []
        for j, r in enumerate(rings):
            r = np.ascontiguousarray(r, dtype=np.float64)
            if r.ndim != 2 or r.shape[1] != 2 or len(r) < 3:
                where = f"polygons[{i}]" + (f"[{j}]" if len(rings) > 1 else "")
                raise ValueError(f"{where}: expected a ring of at least 3 finite [x, y] "
                                 "vertices")
            poly.append(r)
        if not poly:
            raise ValueError(f"polygons[{i}]: expected at least one ring")
        out.append(tuple(poly))
    if out and not np.isfinite(np.concatenate([r for p in out for r in p])).all():
        raise ValueError("polygons: every vertex must be finite")
    return out


def pack(polygons, disjoint: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polygons (:func:`as_polygons`) as flat arrays ``(edges, index, bbox)``:

    - ``edges`` ``(E, 4)`` ``[ax, ay, bx, by]``, every ring closed, polygon by polygon;
    - ``index`` int64: ``[P, C, disjoint, pstart (P + 1), cstart (P + 1)]``: polygon ``p``'s
      edges are ``edges[pstart[p]:pstart[p+1]]``, its chunks ``cstart[p]..cstart[p+1]``
      (chunk ``c`` of ``p`` holds :data:`CHUNK` edges from ``pstart[p] + CHUNK (c -
      cstart[p])``);
    - ``bbox`` ``(P + C, 4)`` ``[xmin, xmax, ymin, ymax]``: the polygons', then the chunks'.

    ``disjoint``: the caller states that the polygons' interiors are pairwise disjoint (an
    exact union); kinds 2 and 4 of the module docstring are then skipped."""
    polys = as_polygons(polygons)
    if not polys:
        return np.zeros((0, 4)), np.zeros(_HEAD, dtype=np.int64), np.zeros((0, 4))
    rings = [r for poly in polys for r in poly]
    verts = np.concatenate(rings)
    rlen = np.fromiter((len(r) for r in rings), np.int64, len(rings))
    rstart = np.concatenate([[0], np.cumsum(rlen)])
    nxt = np.arange(1, len(verts) + 1)
    nxt[rstart[1:] - 1] = rstart[:-1]  # the last vertex of a ring joins its first
    edges = np.ascontiguousarray(np.concatenate([verts, verts[nxt]], axis=1))
    pcount = np.add.reduceat(rlen, np.cumsum([0] + [len(p) for p in polys[:-1]]))
    P = len(polys)
    pstart = np.concatenate([[0], np.cumsum(pcount)]).astype(np.int64)
    nchunks = (np.asarray(pcount) + CHUNK - 1) // CHUNK
    cstart = np.concatenate([[0], np.cumsum(nchunks)]).astype(np.int64)
    C = int(cstart[-1])
    xs = np.minimum(edges[:, 0], edges[:, 2])
    xl = np.maximum(edges[:, 0], edges[:, 2])
    ys = np.minimum(edges[:, 1], edges[:, 3])
    yl = np.maximum(edges[:, 1], edges[:, 3])
    # chunk c covers edges [first[c], last[c])
    poly_of_chunk = np.repeat(np.arange(P), nchunks)
    first = pstart[poly_of_chunk] + CHUNK * (np.arange(C) - cstart[poly_of_chunk])
    cb = np.stack([np.minimum.reduceat(xs, first), np.maximum.reduceat(xl, first),
                   np.minimum.reduceat(ys, first), np.maximum.reduceat(yl, first)], axis=1)
    pb = np.stack([np.minimum.reduceat(xs, pstart[:-1]), np.maximum.reduceat(xl, pstart[:-1]),
                   np.minimum.reduceat(ys, pstart[:-1]), np.maximum.reduceat(yl, pstart[:-1])],
                  axis=1)
    index = np.concatenate([[P, C, int(bool(disjoint))], pstart, cstart]).astype(np.int64)
    bbox = np.ascontiguousarray(np.concatenate([pb, cb]), dtype=np.float64)
    return edges, index, bbox


@njit(**JIT)
def _chunk_range(index, P, p, c):
    """Edges ``[a, b)`` of chunk ``c`` of polygon ``p``."""
    ps = index[_HEAD + p]
    pe = index[_HEAD + p + 1]
    cs = index[_HEAD + P + 1 + p]
    a = ps + CHUNK * (c - cs)
    return a, min(a + CHUNK, pe)


@njit(**JIT)
def _in_interior(px, py, edges, index, bbox, polys):
    """Whether the float point ``p`` is certainly in the interior of one of ``polys``."""
    P = index[0]
    for p in polys:
        if not (bbox[p, 0] <= px <= bbox[p, 1] and bbox[p, 2] <= py <= bbox[p, 3]):
            continue
        inside = False
        boundary = False
        for c in range(index[_HEAD + P + 1 + p], index[_HEAD + P + 2 + p]):
            row = P + c
            # the ray from p towards +x meets no edge of a chunk right of it, above or below
            if py < bbox[row, 2] or py > bbox[row, 3] or px > bbox[row, 1]:
                continue
            a, b = _chunk_range(index, P, p, c)
            for k in range(a, b):
                ax, ay, bx, by = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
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
            if boundary:
                break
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
def _meets(bbox, row, xlo, xhi, ylo, yhi):
    return (bbox[row, 0] <= xhi and bbox[row, 1] >= xlo and bbox[row, 2] <= yhi
            and bbox[row, 3] >= ylo)


@njit(**JIT)
def free_one(B, edges, index, bbox, nearest, out):
    """``out`` ``(2, 2)`` = the hull of box ``B`` minus the polygons' interiors (canonical
    empty when nothing is left); the polygons packed by :func:`pack`."""
    xlo, xhi, ylo, yhi = B[0, 0], B[0, 1], B[1, 0], B[1, 1]
    P = index[0] if bbox.shape[0] > 0 else 0
    disjoint = P > 0 and index[2] != 0
    near = np.empty(P, np.int64)
    m = 0
    for i in range(P):
        if _meets(bbox, i, xlo, xhi, ylo, yhi):
            near[m] = i
            m += 1
    if m == 0:
        out[:, :] = B
        return
    polys = near[:m]
    acc = np.array([INF, -INF, INF, -INF])
    # 1. corners of the box
    for cx in (xlo, xhi):
        for cy in (ylo, yhi):
            if not _in_interior(cx, cy, edges, index, bbox, polys):
                _grow(acc, cx, cx, cy, cy)
    for i in polys:
        for c in range(index[_HEAD + P + 1 + i], index[_HEAD + P + 2 + i]):
            if not _meets(bbox, P + c, xlo, xhi, ylo, yhi):
                continue
            a0, a1 = _chunk_range(index, P, i, c)
            for k in range(a0, a1):
                ax, ay, bx, by = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
                # 2. polygon vertices in the box (each vertex starts one edge)
                if xlo <= ax <= xhi and ylo <= ay <= yhi:
                    if disjoint or not _in_interior(ax, ay, edges, index, bbox, polys):
                        _grow(acc, ax, ax, ay, ay)
                if (max(ax, bx) < xlo or min(ax, bx) > xhi or max(ay, by) < ylo
                        or min(ay, by) > yhi):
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
                if disjoint:
                    continue
                # 4. crossings with edges of the other polygons (overlapping polygons)
                exlo, exhi = max(min(ax, bx), xlo), min(max(ax, bx), xhi)
                eylo, eyhi = max(min(ay, by), ylo), min(max(ay, by), yhi)
                for j in polys:
                    if j <= i:
                        continue
                    for c2 in range(index[_HEAD + P + 1 + j], index[_HEAD + P + 2 + j]):
                        if not _meets(bbox, P + c2, exlo, exhi, eylo, eyhi):
                            continue
                        b0, b1 = _chunk_range(index, P, j, c2)
                        for q in range(b0, b1):
                            cxa, cya = edges[q, 0], edges[q, 1]
                            dxa, dya = edges[q, 2], edges[q, 3]
                            s1 = orient_sign_scalar(ax, ay, bx, by, cxa, cya)
                            s2 = orient_sign_scalar(ax, ay, bx, by, dxa, dya)
                            s3 = orient_sign_scalar(cxa, cya, dxa, dya, ax, ay)
                            s4 = orient_sign_scalar(cxa, cya, dxa, dya, bx, by)
                            if s1 * s2 > 0 or s3 * s4 > 0:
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
def contract_free(boxes, edges, index, bbox, nearest):
    """Every box ``(p, 2, 2)`` contracted to the hull of itself minus the polygons'
    interiors (packed by :func:`pack`)."""
    out = np.empty_like(boxes)
    for k in range(boxes.shape[0]):
        free_one(boxes[k], edges, index, bbox, nearest, out[k])
    return out
