"""Inner segments of a grid map that carry information: the sealed solid and chords across it.

A "seen" reading (C_V) cuts a box only where one inner segment hides *all* of the other
robot's box (an umbra exists), so short segments (the cell-edge steps of a diagonal wall, a
wall face broken by speckles) give nothing, while one long segment across the same wall
does. Two sound extensions of the boundary of the occupied cells ``O`` are made here:

- **The sealed solid** (:func:`sealed_cells`): ``O`` together with every 4-connected group
  of non-occupied cells that holds no free cell (the unknown space behind an outer wall, the
  unknown core of a pillar). A line of sight runs between two robots, in free cells; a
  straight path from a free cell into such a group must touch a closed occupied cell (the
  groups are the 4-connected components of the cells outside ``O``, and a path leaving a
  component crosses an edge or a corner of ``O``), so it is blocked: every segment inside
  the sealed cells is a sound inner segment. The sealed cells are non-free, so they lie in
  the true obstacles ``E`` too.
- **Chords** (:func:`ring_chords`): for each vertex of each ring of the sealed cells' union,
  the longest segment to another vertex of the same ring that lies inside the closed sealed
  cells (decided exactly on the integer lattice, :func:`segment_in_cells`); of these, the
  longest first, each kept when it passes within :data:`COVER` cells of a ring vertex that
  no kept chord passes near. So a straight wall gets one chord along it, bridging the steps
  and the speckles, and a pillar a few chords across it in different directions.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import JIT

__all__ = ["COVER", "sealed_cells", "segment_in_cells", "ring_chords"]

#: A kept chord covers the ring vertices within this many cells of it (:func:`ring_chords`).
COVER = 1.5


def sealed_cells(occupied: np.ndarray, free: np.ndarray) -> np.ndarray:
    """``occupied`` ``(h, w)`` bool together with every 4-connected component of
    ``~occupied`` that holds no cell of ``free`` (module docstring). Row order is kept."""
    from visloc.maps.trace import component_labels

    occ = np.asarray(occupied, dtype=bool)
    rest = ~occ
    lab, n = component_labels(rest)
    if n == 0:
        return occ.copy()
    has_free = np.zeros(n, dtype=bool)
    has_free[lab[free & rest]] = True
    sealed = rest & ~has_free[np.maximum(lab, 0)]
    return occ | sealed


@njit(**JIT)
def _in(mask, i, j):
    h, w = mask.shape
    return 0 <= i < h and 0 <= j < w and mask[i, j]


@njit(**JIT)
def segment_in_cells(mask, r0, c0, r1, c1):
    """Whether the segment from lattice point ``(r0, c0)`` to ``(r1, c1)`` (row, column:
    the corner ``(xs[c], ys[r])``) lies in the closed union of the cells of ``mask``
    (``(h, w)`` bool, row 0 at the bottom, cell ``(i, j)`` = ``[j, j+1] x [i, i+1]``).
    Exact, in integers: along a grid line, each unit edge needs a cell of the set beside it;
    otherwise every cell whose interior the segment crosses must be in the set (the points
    on cell edges then lie in the closure of such a cell), and at a grid vertex it passes
    through, all four cells around it. The last rule makes the answer hold for the float
    corners ``xs[c], ys[r]`` too, which are not exactly a uniform lattice: a segment
    between lattice points passes a lattice point not on it at ``1 / |b - a|`` cells at
    least (far above rounding), and near one it passes through it stays in the four cells
    around it."""
    if c0 == c1:
        lo, hi = min(r0, r1), max(r0, r1)
        for r in range(lo, hi):
            if not (_in(mask, r, c0 - 1) or _in(mask, r, c0)):
                return False
        return True
    if r0 == r1:
        lo, hi = min(c0, c1), max(c0, c1)
        for c in range(lo, hi):
            if not (_in(mask, r0 - 1, c) or _in(mask, r0, c)):
                return False
        return True
    if c1 < c0:
        r0, c0, r1, c1 = r1, c1, r0, c0
    dx = c1 - c0
    dy = r1 - r0
    for j in range(c0, c1):
        na = r0 * dx + dy * (j - c0)  # y at x = j, times dx
        nb = na + dy  # y at x = j + 1, times dx
        nlo, nhi = min(na, nb), max(na, nb)
        first = nlo // dx  # floor(lo)
        last = -((-nhi) // dx) - 1  # ceil(hi) - 1
        for i in range(first, last + 1):
            if not _in(mask, i, j):
                return False
        if j > c0 and na % dx == 0:  # through the grid vertex (j, y): all four cells
            y = na // dx
            if not (_in(mask, y - 1, j - 1) and _in(mask, y - 1, j) and _in(mask, y, j - 1)
                    and _in(mask, y, j)):
                return False
    return True


@njit(**JIT)
def _best_chords(mask, ring):
    """For each vertex ``a`` of ``ring`` ``(k, 2)`` (lattice ``(row, column)``), the vertex
    ``b`` (not ``a`` nor a neighbour) farthest from it with ``[a, b]`` inside the closed
    cells of ``mask``, or -1; candidates tried from the farthest."""
    k = ring.shape[0]
    best = np.full(k, -1, np.int64)
    d2 = np.empty(k, np.int64)
    for a in range(k):
        for b in range(k):
            dr = ring[b, 0] - ring[a, 0]
            dc = ring[b, 1] - ring[a, 1]
            d2[b] = dr * dr + dc * dc
        d2[a] = -1
        d2[(a + 1) % k] = -1
        d2[(a - 1) % k] = -1
        order = np.argsort(-d2, kind="mergesort")
        for t in range(k):
            b = order[t]
            if d2[b] <= 0:
                break
            if segment_in_cells(mask, ring[a, 0], ring[a, 1], ring[b, 0], ring[b, 1]):
                best[a] = b
                break
    return best


@njit(**JIT)
def _cover(ring, best, cover, times):
    """The chords ``(a, best[a])`` kept, longest first: each that passes within ``cover``
    (lattice units) of a ring vertex that fewer than ``times`` kept chords pass near.
    Returns the kept ``a``."""
    k = ring.shape[0]
    length = np.zeros(k)
    for a in range(k):
        if best[a] >= 0:
            b = best[a]
            length[a] = np.hypot(ring[b, 0] - ring[a, 0], ring[b, 1] - ring[a, 1])
    order = np.argsort(-length, kind="mergesort")
    covered = np.zeros(k, np.int64)
    kept = np.empty(k, np.int64)
    nk = 0
    c2 = cover * cover
    for t in range(k):
        a = order[t]
        if best[a] < 0:
            break
        b = best[a]
        ay, ax = float(ring[a, 0]), float(ring[a, 1])
        ey, ex = float(ring[b, 0]) - ay, float(ring[b, 1]) - ax
        den = ex * ex + ey * ey
        near = np.zeros(k, np.bool_)
        new = False
        for v in range(k):
            wy, wx = ring[v, 0] - ay, ring[v, 1] - ax
            s = (wx * ex + wy * ey) / den
            s = min(max(s, 0.0), 1.0)
            qx, qy = wx - s * ex, wy - s * ey
            if qx * qx + qy * qy <= c2:
                near[v] = True
                if covered[v] < times:
                    new = True
        if new:
            covered += near
            kept[nk] = a
            nk += 1
    return kept[:nk]


@njit(**JIT)
def _chords(mask, verts, starts, cover, times):
    """:func:`_best_chords` and :func:`_cover` for every ring ``verts[starts[r]:
    starts[r + 1]]``: the kept chords as pairs of indices into ``verts``."""
    out_a = np.empty(verts.shape[0], np.int64)
    out_b = np.empty(verts.shape[0], np.int64)
    n = 0
    for r in range(starts.shape[0] - 1):
        lo, hi = starts[r], starts[r + 1]
        if hi - lo < 4:
            continue
        ring = verts[lo:hi]
        best = _best_chords(mask, ring)
        kept = _cover(ring, best, cover, times)
        for t in range(kept.shape[0]):
            out_a[n] = lo + kept[t]
            out_b[n] = lo + best[kept[t]]
            n += 1
    return out_a[:n], out_b[:n]


def ring_chords(mask: np.ndarray, rings: list[np.ndarray], xs: np.ndarray,
                ys: np.ndarray, times: int = 1, cover: float = COVER) -> np.ndarray:
    """Chords of ``rings`` (each ``(k, 2)`` lattice ``(row, column)`` vertices of the union
    of ``mask``'s cells, row 0 at the bottom) that lie in that closed union (module
    docstring), as segments ``(m, 2, 2)`` in map coordinates (``xs[column], ys[row]``).
    ``times``: a chord is kept while it passes near a vertex that fewer than ``times`` kept
    chords pass near (1: each place of a ring gets one chord; 0: none)."""
    if times <= 0 or not rings:
        return np.zeros((0, 2, 2))
    verts = np.ascontiguousarray(np.concatenate(rings), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum([len(r) for r in rings])]).astype(np.int64)
    a, b = _chords(np.ascontiguousarray(mask, dtype=np.bool_), verts, starts, float(cover),
                   int(times))
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    return np.stack([np.stack([xs[verts[a, 1]], ys[verts[a, 0]]], axis=1),
                     np.stack([xs[verts[b, 1]], ys[verts[b, 0]]], axis=1)], axis=1)
