"""The exact union of the cells of a grid, as polygons with holes (a rectilinear tracer).

A mask ``(h, w)`` (row 0 at the bottom) whose cell ``(i, j)`` is ``[xs[j], xs[j+1]] x
[ys[i], ys[i+1]]``. Its closed union is traced along the unit cell edges that separate a
cell of the set from one outside it, each directed with the set on its left, and walked end
to end into rings; at a vertex where two cells of the set touch only at a corner (a saddle)
the walk turns left, so such cells stay apart, as in :func:`~visloc.maps.occupancy.
boundary_segments`. Vertices are kept only where the direction changes. Every coordinate
is one of ``xs`` or ``ys``: the union is exact, with no rounding anywhere.

Each 4-connected component of the set gives one polygon: its exterior ring
(counter-clockwise) and its holes (clockwise), the rings that bound it. Polygons of
different components have disjoint interiors (they may touch at saddle points).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import JIT

__all__ = ["cell_polygons", "cell_rings", "lattice_rings", "component_labels"]


@njit(**JIT)
def _label(mask):
    """4-connected components of ``mask``: labels ``(h, w)`` (-1 outside the set) and
    their number (labels in row-major order of each component's first cell)."""
    h, w = mask.shape
    lab = np.full((h, w), -1, np.int64)
    stack = np.empty(h * w, np.int64)
    n = 0
    for i0 in range(h):
        for j0 in range(w):
            if not mask[i0, j0] or lab[i0, j0] >= 0:
                continue
            top = 0
            stack[top] = i0 * w + j0
            top += 1
            lab[i0, j0] = n
            while top > 0:
                top -= 1
                c = stack[top]
                i, j = c // w, c % w
                for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    a, b = i + di, j + dj
                    if 0 <= a < h and 0 <= b < w and mask[a, b] and lab[a, b] < 0:
                        lab[a, b] = n
                        stack[top] = a * w + b
                        top += 1
            n += 1
    return lab, n


@njit(**JIT)
def _cell(mask, i, j):
    h, w = mask.shape
    return 0 <= i < h and 0 <= j < w and mask[i, j]


@njit(**JIT)
def _out(mask, vi, vj, d):
    """Whether the directed boundary edge leaving vertex ``(vi, vj)`` in direction ``d``
    (0 east, 1 north, 2 west, 3 south) exists (the set on its left)."""
    if d == 0:
        return _cell(mask, vi, vj) and not _cell(mask, vi - 1, vj)
    if d == 2:
        return _cell(mask, vi - 1, vj - 1) and not _cell(mask, vi, vj - 1)
    if d == 1:
        return _cell(mask, vi, vj - 1) and not _cell(mask, vi, vj)
    return _cell(mask, vi - 1, vj) and not _cell(mask, vi - 1, vj - 1)


@njit(**JIT)
def _trace(mask):
    """All rings: ``verts`` ``(V, 2)`` int ``(row, column)`` grid vertices, ``starts``
    ``(R + 1,)``, ``seed`` ``(R, 2)`` a cell of the set beside each ring, ``area2`` ``(R,)``
    twice the signed area in cells (> 0: counter-clockwise, an exterior)."""
    h, w = mask.shape
    vis_h = np.zeros((h + 1, w), np.bool_)  # horizontal unit edge at row level i, column j
    vis_v = np.zeros((h, w + 1), np.bool_)  # vertical unit edge at column level j, row i
    cap = 16
    verts = np.empty((cap, 2), np.int64)
    nv = 0
    starts = [0]
    seeds = []
    areas = []
    di = (0, 1, 0, -1)
    dj = (1, 0, -1, 0)
    for i0 in range(h + 1):
        for j0 in range(w):
            if vis_h[i0, j0]:
                continue
            up = _cell(mask, i0, j0)
            down = _cell(mask, i0 - 1, j0)
            if up == down:
                continue
            # start at the edge's tail, heading east (set above) or west (set below)
            if up:
                vi, vj, d = i0, j0, 0
                seeds.append((i0, j0))
            else:
                vi, vj, d = i0, j0 + 1, 2
                seeds.append((i0 - 1, j0))
            si, sj, sd = vi, vj, d
            first = nv
            area = 0
            while True:
                # mark the unit edge leaving (vi, vj) in direction d, and step along it
                if d == 0:
                    vis_h[vi, vj] = True
                elif d == 2:
                    vis_h[vi, vj - 1] = True
                elif d == 1:
                    vis_v[vi, vj] = True
                else:
                    vis_v[vi - 1, vj] = True
                ni, nj = vi + di[d], vj + dj[d]
                area += vj * ni - nj * vi
                vi, vj = ni, nj
                nd = -1
                for t in ((d + 1) % 4, d, (d + 3) % 4):  # left turn first (saddles)
                    if _out(mask, vi, vj, t):
                        nd = t
                        break
                if nd != d:  # a corner: keep the vertex
                    if nv == cap:
                        cap *= 2
                        grown = np.empty((cap, 2), np.int64)
                        grown[:nv] = verts[:nv]
                        verts = grown
                    verts[nv, 0], verts[nv, 1] = vi, vj
                    nv += 1
                d = nd
                if vi == si and vj == sj and d == sd:
                    break
            starts.append(nv)
            areas.append(area)
            assert nv - first >= 4
    return verts[:nv], np.array(starts, np.int64), seeds, areas


def _split_pinches(ring: np.ndarray) -> list[np.ndarray]:
    """A ring that passes a vertex twice (a saddle) as the simple loops it is made of, each
    keeping its direction (so a pocket of the exterior becomes a hole that touches it)."""
    out: list[np.ndarray] = []
    path: list[int] = []
    where: dict[tuple, int] = {}
    keys = [tuple(v) for v in ring.tolist()]
    for k, key in enumerate(keys):
        if key in where:
            at = where[key]
            loop = path[at:]
            out.append(ring[loop])
            for q in loop[1:]:
                del where[keys[q]]
            del path[at + 1:]
        else:
            where[key] = len(path)
            path.append(k)
    out.append(ring[path])
    return [r for r in out if len(r) >= 3]


def component_labels(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The 4-connected components of ``mask`` ``(h, w)`` bool: labels ``(h, w)`` int (-1
    outside the set; components numbered in row-major order of their first cell) and their
    number."""
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    if m.size == 0:
        return np.full(m.shape, -1, np.int64), 0
    lab, n = _label(m)
    return lab, int(n)


def lattice_rings(mask: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
    """The rings of the union of ``mask``'s cells in lattice coordinates: a list of
    ``(k, 2)`` int arrays of grid vertices ``(row, column)`` (set on the left, vertices
    where the direction changes, each ring simple: one that passes a saddle twice is split
    there into loops that touch), the 4-connected component of each ring and the sign of its
    area (+1: counter-clockwise, an exterior; -1: a hole)."""
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    if m.size == 0 or not m.any():
        return [], np.zeros(0, np.int64), np.zeros(0, np.int64)
    verts, starts, seeds, areas = _trace(m)
    lab, _ = _label(m)
    seeds = np.array(seeds, dtype=np.int64).reshape(-1, 2)
    comp = lab[seeds[:, 0], seeds[:, 1]]
    # rings that pass a vertex twice: a duplicate (ring, vertex) key
    ring_of = np.repeat(np.arange(len(starts) - 1), np.diff(starts))
    key = (ring_of * (m.shape[0] + 1) + verts[:, 0]) * (m.shape[1] + 1) + verts[:, 1]
    srt = np.sort(key)
    pinched = set(np.unique(ring_of[np.isin(key, srt[1:][srt[1:] == srt[:-1]])]).tolist())
    signs = np.where(np.asarray(areas, dtype=np.int64) > 0, 1, -1)
    rings = np.split(verts, starts[1:-1])
    if not pinched:
        return rings, comp, signs
    out, comps, sgn = [], [], []
    for r, part in enumerate(rings):
        if r not in pinched:
            out.append(part)
            comps.append(comp[r])
            sgn.append(signs[r])
            continue
        for loop in _split_pinches(part):
            out.append(loop)
            comps.append(comp[r])
            sgn.append(1 if _area2_cells(loop) > 0 else -1)
    return out, np.array(comps, dtype=np.int64), np.array(sgn, dtype=np.int64)


def cell_rings(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> tuple[list, np.ndarray,
                                                                          np.ndarray]:
    """The rings of the union of ``mask``'s cells (:func:`lattice_rings`) in map
    coordinates: ``(k, 2)`` float arrays ``(xs[column], ys[row])``, with the component and
    the sign of each ring."""
    rings, comp, sign = lattice_rings(mask)
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    if rings and len(rings) > 1:
        allv = np.concatenate(rings)
        xy = np.stack([xs[allv[:, 1]], ys[allv[:, 0]]], axis=1)
        out = np.split(xy, np.cumsum([len(r) for r in rings])[:-1])
    else:
        out = [np.stack([xs[r[:, 1]], ys[r[:, 0]]], axis=1) for r in rings]
    return out, comp, sign


def _area2_cells(r: np.ndarray) -> int:
    """Twice the signed area of a ring of integer grid vertices ``(row, column)``, exactly
    (Python integers)."""
    x, y = r[:, 1].tolist(), r[:, 0].tolist()
    return sum(x[k] * y[k + 1 - len(x)] - x[k + 1 - len(x)] * y[k]
               for k in range(len(x)))


def cell_polygons(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> list[tuple]:
    """The closed union of the cells of ``mask`` as polygons with holes: one tuple
    ``(exterior, *holes)`` of ``(k, 2)`` rings per 4-connected component (module docstring),
    in the order of the components' first cells. Exact (coordinates taken from ``xs``,
    ``ys``); interiors pairwise disjoint."""
    rings, comp, sign = cell_rings(mask, xs, ys)
    if not rings:
        return []
    n = int(comp.max()) + 1
    exterior: list = [None] * n
    holes: list[list] = [[] for _ in range(n)]
    for r, c, a in zip(rings, comp.tolist(), sign.tolist(), strict=True):
        if a > 0:
            if exterior[c] is not None:  # pragma: no cover - (4, 8) digital topology
                raise AssertionError("a 4-connected component with two exterior rings")
            exterior[c] = r
        else:
            holes[c].append(r)
    return [(exterior[c], *holes[c]) for c in range(n)]
