"""A uniform grid over a segment set: which segments may meet a region, without a scan.

The grid covers the segments' bounding box with ``nx x ny`` square cells of side ``h``; a
point ``(x, y)`` falls in cell ``(cell(x), cell(y))`` with ``cell(v) = floor((v - v0) / h)``
computed in floats and clamped to the grid (points outside it fall in the border cells).
Every segment is *registered* in each cell that one of its points falls in (and a few more):
column by column, its y-range over the column (widened by a margin) gives the rows.
:func:`cells_of_segment` and the region queries of the callers enumerate, column by column,
a superset of the cells their region's points fall in; a segment meeting the region at a
point ``P`` is registered in ``P``'s cell, which the query visits, so it is found.

Why the superset is certain despite rounding: ``cell`` is monotone (a difference, a product
by a positive constant and ``floor`` are monotone in floats), so the cells of the points of
an interval are those between the cells of its ends. Within column ``c``, a point that falls
in it has ``x`` within a few ulps of the nominal column ``[x0 + c h, x0 + (c + 1) h]``, and
the y-range of a segment over an x-interval is computed within a few ulps of the grid's
scale; both are far below the margins (:data:`MARGIN` times the scale, ``1e-9``), so every
computed range contains the exact one.

Arrays (the *grid* of a segment set, built once by :func:`build`): ``geo`` float64
``[x0, y0, h, 1/h, margin]``, ``dims`` int64 ``[nx, ny]``, ``start`` int64 ``(nx ny + 1,)``
and ``items`` int64: the segments of cell ``k = cx * ny + cy`` are
``items[start[k]:start[k + 1]]``, in increasing order; ``tiny`` int64: the segments shorter
than :data:`TINY_SEGMENT` (``|dx| + |dy|``), which a query tests whatever its region (for
them, rounding errors are not small against the margins of the candidates' test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import INF, JIT

__all__ = ["MARGIN", "TINY_SEGMENT", "Grid", "build", "grid_for", "cell", "column_bounds",
           "segment_yrange", "segment_columns", "segment_rows", "cells_of_segment",
           "visit_column"]

#: Relative margin of the cell ranges (times the scale ``1 + max |coordinate|``): far above
#: the few ulps (``~1e-15`` relative) by which the float cell and range computations err.
MARGIN = 1e-9

#: Segments with ``|dx| + |dy|`` below this are listed apart (:attr:`Grid.tiny`).
TINY_SEGMENT = 1e-280

#: Cells per segment (about); the grid has at most this many cells per segment plus 16.
_CELLS_PER_SEGMENT = 2.0
_MAX_SIDE = 2048


@njit(**JIT)
def cell(v, v0, inv_h, n):
    """``clamp(floor((v - v0) / h), 0, n - 1)``, monotone in ``v`` (NaN counts as -inf)."""
    t = (v - v0) * inv_h
    if not (t >= 1.0):  # also NaN
        return 0
    if t >= n:
        return n - 1
    return int(t)


@njit(**JIT)
def column_bounds(c, v0, h, n, margin):
    """The coordinates of the points that may fall in column (or row) ``c``, widened by
    ``margin``: ``(-inf, ...)`` and ``(..., inf)`` at the clamped border cells."""
    lo = -INF if c == 0 else (v0 + c * h) - margin
    hi = INF if c == n - 1 else (v0 + (c + 1) * h) + margin
    return lo, hi


@njit(**JIT)
def segment_yrange(ax, ay, bx, by, xa, xb):
    """Range of ``y`` over the points of segment ``[a, b]`` with ``x`` in ``[xa, xb]``
    (``(inf, -inf)`` if none; to a few ulps: callers widen it)."""
    xlo, xhi = min(ax, bx), max(ax, bx)
    ulo, uhi = max(xa, xlo), min(xb, xhi)
    if ulo > uhi:
        return INF, -INF
    if ax == bx:
        return min(ay, by), max(ay, by)
    dx = bx - ax
    t1 = min(max((ulo - ax) / dx, 0.0), 1.0)
    t2 = min(max((uhi - ax) / dx, 0.0), 1.0)
    y1 = ay + t1 * (by - ay)
    y2 = ay + t2 * (by - ay)
    return min(y1, y2), max(y1, y2)


@njit(**JIT)
def segment_columns(ax, bx, geo, dims, margin):
    """The columns ``c0 .. c1`` that the points of segment ``[a, b]`` may fall in (its
    x-range widened by ``margin``)."""
    return (cell(min(ax, bx) - margin, geo[0], geo[3], dims[0]),
            cell(max(ax, bx) + margin, geo[0], geo[3], dims[0]))


@njit(**JIT)
def segment_rows(cx, ax, ay, bx, by, geo, dims, margin):
    """The rows ``r0 .. r1`` of column ``cx`` that the points of segment ``[a, b]`` may fall
    in (the column and the segment's y-range over it widened by ``margin``); ``r0 > r1``
    where the segment misses the column."""
    xa, xb = column_bounds(cx, geo[0], geo[2], dims[0], margin)
    ylo, yhi = segment_yrange(ax, ay, bx, by, xa, xb)
    if ylo > yhi:
        return 1, 0
    return (cell(ylo - margin, geo[1], geo[3], dims[1]),
            cell(yhi + margin, geo[1], geo[3], dims[1]))


@njit(**JIT)
def cells_of_segment(ax, ay, bx, by, geo, dims, out):
    """The cells ``cx * ny + cy`` that the points of segment ``[a, b]`` may fall in, into
    ``out``; returns their number (``out`` needs ``nx * ny`` entries at most)."""
    margin, ny = geo[4], dims[1]
    c0, c1 = segment_columns(ax, bx, geo, dims, margin)
    count = 0
    for cx in range(c0, c1 + 1):
        r0, r1 = segment_rows(cx, ax, ay, bx, by, geo, dims, margin)
        for cy in range(r0, r1 + 1):
            out[count] = cx * ny + cy
            count += 1
    return count


@njit(**JIT)
def visit_column(cx, r0, r1, up, dims, start, items, stamp, gen, out, n):
    """The grid walk every query shares: the segments registered in the cells of column
    ``cx``, rows ``r0..r1`` (increasing when ``up``, else decreasing), each cell's in
    increasing order, that were not visited yet in generation ``gen`` (``stamp[k] !=
    gen``): each is marked visited and appended to ``out`` from ``out[n]``; returns the new
    count. A segment is therefore listed once per generation, whatever the cells it is
    registered in, and ``out`` needs one entry per segment of the set. The caller chooses
    the columns, their order and their rows (the cells its region's points may fall in),
    then tests ``out`` in order (stopping early changes nothing listed before)."""
    ny = dims[1]
    for j in range(r1 - r0 + 1):
        cy = r0 + j if up else r1 - j
        c = cx * ny + cy
        for t in range(start[c], start[c + 1]):
            k = items[t]
            if stamp[k] != gen:
                stamp[k] = gen
                out[n] = k
                n += 1
    return n


@njit(**JIT)
def _fill(segs, geo, dims):
    nx, ny = dims[0], dims[1]
    ncell = nx * ny
    counts = np.zeros(ncell + 1, np.int64)
    scratch = np.empty(ncell, np.int64)
    for k in range(segs.shape[0]):
        c = cells_of_segment(segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1], geo,
                             dims, scratch)
        for i in range(c):
            counts[scratch[i] + 1] += 1
    start = np.cumsum(counts)
    items = np.empty(start[ncell], np.int64)
    pos = start[:ncell].copy()
    for k in range(segs.shape[0]):
        c = cells_of_segment(segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1], geo,
                             dims, scratch)
        for i in range(c):
            items[pos[scratch[i]]] = k
            pos[scratch[i]] += 1
    return start, items


@dataclass(frozen=True, eq=False)
class Grid:
    """The grid of a segment set (see the module docstring); :meth:`args` for the kernels."""

    segments: np.ndarray  #: (m, 2, 2), a private copy (to tell whether a set changed)
    geo: np.ndarray
    dims: np.ndarray
    start: np.ndarray
    items: np.ndarray
    tiny: np.ndarray

    def args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.geo, self.dims, self.start, self.items, self.tiny

    @property
    def cell_side(self) -> float:
        return float(self.geo[2])


def build(segments, cell_side: float | None = None) -> Grid:
    """The grid of ``segments`` ``(m, 2, 2)`` (finite). ``cell_side`` default: about
    :data:`_CELLS_PER_SEGMENT` cells per segment over the bounding box, and no smaller than
    a quarter of the mean segment length."""
    segs = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    m = len(segs)
    if m and not np.isfinite(segs).all():
        raise ValueError("segments: coordinates must be finite")
    if m:
        lo = segs.reshape(-1, 2).min(axis=0)
        hi = segs.reshape(-1, 2).max(axis=0)
    else:
        lo, hi = np.zeros(2), np.ones(2)
    span = np.maximum(hi - lo, 1e-9 * (1.0 + np.abs(np.concatenate([lo, hi])).max()))
    if cell_side is None:
        area = float(span[0] * span[1])
        h = math.sqrt(area / (_CELLS_PER_SEGMENT * max(m, 1)))
        if m:
            mean_len = float(np.hypot(*(segs[:, 1] - segs[:, 0]).T).mean())
            h = max(h, 0.25 * mean_len)
        h = max(h, float(span.max()) / _MAX_SIDE)
    else:
        h = float(cell_side)
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"cell_side: expected a finite length > 0, got {cell_side!r}")
    nx = max(1, min(_MAX_SIDE, math.ceil(span[0] / h)))
    ny = max(1, min(_MAX_SIDE, math.ceil(span[1] / h)))
    scale = 1.0 + float(np.abs(np.concatenate([lo, hi])).max())
    geo = np.array([lo[0], lo[1], h, 1.0 / h, MARGIN * scale])
    dims = np.array([nx, ny], dtype=np.int64)
    start, items = _fill(segs, geo, dims)
    length = np.abs(segs[:, 1] - segs[:, 0]).sum(axis=1)
    tiny = np.flatnonzero(length < TINY_SEGMENT).astype(np.int64)
    return Grid(segs.copy(), geo, dims, start, items, tiny)


_CACHE: dict[int, tuple[object, Grid]] = {}


def grid_for(segments: np.ndarray) -> Grid:
    """The grid of a segment array, built once per array: cached by identity while the
    array lives, and rebuilt if its contents changed."""
    import weakref

    key = id(segments)
    hit = _CACHE.get(key)
    if hit is not None:
        ref, grid = hit
        if ref() is segments and np.array_equal(grid.segments, segments):
            return grid
    grid = build(segments)
    try:
        ref = weakref.ref(segments, lambda _r, key=key: _CACHE.pop(key, None))
    except TypeError:  # not weakly referable: do not cache
        return grid
    _CACHE[key] = (ref, grid)
    return grid
