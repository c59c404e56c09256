"""Which query segments meet a segment set: exact, from the set's grid, linear memory.

Closed segments ``[a, b]`` and ``[c, d]`` meet iff the signs of ``orient(a, b, c)``,
``orient(a, b, d)`` and of ``orient(c, d, a)``, ``orient(c, d, b)`` are not both strict and
equal (:mod:`visloc.core.compiled.geometry`). Here a query is first decided with the certified float
signs: a proper crossing with four certain signs is a hit; four certain signs otherwise a
miss; an uncertain sign leaves the pair to the exact rational test
(:func:`visloc.core.compiled.geometry.segments_cross_exact`), run in Python on those few pairs only.

Only the segments registered in the grid cells that the query segment's points may fall in
are tested (:func:`visloc.core.compiled.index.cells_of_segment`): a segment meeting the query at
``P`` is registered in ``P``'s cell, which the query visits, so every hit is found; the
others cannot meet the query. The answers are therefore exactly those of
:func:`visloc.core.compiled.geometry.segments_cross` (``.any(axis=1)``), without its ``(p, m)``
arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from visloc.core.compiled.geometry import orient_sign, orient_sign_scalar, segments_cross_exact
from visloc.core.compiled.index import (
    MARGIN,
    grid_for,
    segment_columns,
    segment_rows,
    visit_column,
)
from visloc.core.compiled.rounding import JIT
from visloc.core.compiled.threads import use_threads

__all__ = ["meets_certified", "first_hit", "hits_any", "pair_hits"]

_PAR = dict(JIT, parallel=True)


@njit(**JIT)
def meets_certified(ax, ay, bx, by, cx, cy, dx, dy):
    """Closed ``[a, b]`` and ``[c, d]``: 1 they meet (a proper crossing with certain signs),
    0 they do not (four certain signs), 2 some sign is uncertain (exact test needed)."""
    s1 = orient_sign_scalar(ax, ay, bx, by, cx, cy)
    s2 = orient_sign_scalar(ax, ay, bx, by, dx, dy)
    s3 = orient_sign_scalar(cx, cy, dx, dy, ax, ay)
    s4 = orient_sign_scalar(cx, cy, dx, dy, bx, by)
    if s1 == 0 or s2 == 0 or s3 == 0 or s4 == 0:
        return 2
    return 1 if (s1 * s2 < 0 and s3 * s4 < 0) else 0


@njit(**JIT)
def first_hit(ax, ay, bx, by, segs, geo, dims, start, items, stamp, gen, buf):
    """Walk the cells of ``[a, b]`` from ``a`` and test their segments: 1 at the first
    certain hit, else 2 if some test was uncertain, else 0. ``stamp`` ``(m,)`` never holds
    ``gen`` on entry (each segment is tested once: :func:`visloc.core.compiled.index.visit_column`);
    ``buf`` ``(m,)`` int64 scratch."""
    s = max(max(abs(ax), abs(ay)), max(abs(bx), abs(by)))
    margin = max(geo[4], MARGIN * (1.0 + s))
    c0, c1 = segment_columns(ax, bx, geo, dims, margin)
    unsure = False
    for i in range(c1 - c0 + 1):
        cx = c0 + i if ax <= bx else c1 - i
        r0, r1 = segment_rows(cx, ax, ay, bx, by, geo, dims, margin)
        if r0 > r1:
            continue
        for u in range(visit_column(cx, r0, r1, ay <= by, dims, start, items, stamp, gen, buf,
                                    np.int64(0))):
            e = buf[u]
            r = meets_certified(ax, ay, bx, by, segs[e, 0, 0], segs[e, 0, 1], segs[e, 1, 0],
                                segs[e, 1, 1])
            if r == 1:
                return 1
            if r == 2:
                unsure = True
    return 2 if unsure else 0


@njit(**JIT)
def _query_range(lo, hi, a, b, segs, geo, dims, start, items, out):
    stamp = np.zeros(segs.shape[0], np.int64)
    buf = np.empty(segs.shape[0], np.int64)
    for k in range(lo, hi):
        out[k] = first_hit(a[k, 0], a[k, 1], b[k, 0], b[k, 1], segs, geo, dims, start, items,
                           stamp, k - lo + 1, buf)


@njit(**_PAR)
def _queries(a, b, segs, geo, dims, start, items, out):
    p = a.shape[0]
    chunks = max(1, min(p, 64))
    for c in prange(chunks):
        _query_range(c * p // chunks, (c + 1) * p // chunks, a, b, segs, geo, dims, start,
                     items, out)


@njit(**JIT)
def _rows(t, n, pos, segs, geo, dims, start, items, stamp, gen, buf, out):
    """Rows ``t`` and ``n - 1 - t`` of the upper triangle (as much work as any other pair
    of rows); returns the generation counter."""
    for q in range(2):
        i = t if q == 0 else n - 1 - t
        if q == 1 and i == t:
            break
        for j in range(i + 1, n):
            gen += 1
            out[i, j] = first_hit(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], segs, geo, dims,
                                  start, items, stamp, gen, buf)
    return gen


@njit(**JIT)
def _all_pairs_serial(pos, segs, geo, dims, start, items, out):
    n = pos.shape[0]
    stamp = np.zeros(segs.shape[0], np.int64)
    buf = np.empty(segs.shape[0], np.int64)
    gen = np.int64(0)  # a value, not a literal (visloc.core.compiled.rounding.TRUE)
    for t in range((n + 1) // 2):
        gen = _rows(t, n, pos, segs, geo, dims, start, items, stamp, gen, buf, out)


@njit(**_PAR)
def _all_pairs(pos, segs, geo, dims, start, items, out):
    """``out[i, j]`` (``i < j``) = :func:`first_hit` of ``[pos_i, pos_j]``, in threads."""
    n = pos.shape[0]
    for task in prange((n + 1) // 2):
        stamp = np.zeros(segs.shape[0], np.int64)
        buf = np.empty(segs.shape[0], np.int64)
        _rows(np.int64(task), n, pos, segs, geo, dims, start, items, stamp, np.int64(0), buf,
              out)


#: Fewer queries (pairs) than this run on one thread.
PARALLEL_MIN = 4096


def _resolve(a, b, segs, status) -> np.ndarray:
    """Statuses 0/1/2 to booleans: an uncertain query is decided exactly, on the segments
    whose float signs are uncertain (the others are certain misses or hits)."""
    hit = status == 1
    for k in np.flatnonzero(status == 2):
        A, B = a[k], b[k]
        C, D = segs[:, 0], segs[:, 1]
        s1, s2 = orient_sign(A, B, C), orient_sign(A, B, D)
        s3, s4 = orient_sign(C, D, A), orient_sign(C, D, B)
        if np.any((s1 * s2 < 0) & (s3 * s4 < 0) & (s1 != 0) & (s3 != 0)):
            hit[k] = True
            continue
        unsure = np.flatnonzero((s1 == 0) | (s2 == 0) | (s3 == 0) | (s4 == 0))
        hit[k] = any(segments_cross_exact(A, B, segs[e, 0], segs[e, 1]) for e in unsure)
    return hit


def _segments(segs) -> np.ndarray:
    """``segs`` as float64 ``(m, 2, 2)`` C-contiguous: the same object when it already is (so
    that its grid is found in the cache of :func:`visloc.core.compiled.index.grid_for`)."""
    if (isinstance(segs, np.ndarray) and segs.dtype == np.float64 and segs.ndim == 3
            and segs.shape[1:] == (2, 2) and segs.flags.c_contiguous):
        return segs
    return np.ascontiguousarray(segs, dtype=np.float64).reshape(-1, 2, 2)


def hits_any(a, b, segs) -> np.ndarray:
    """``(p,)`` bool: closed query segment ``[a_k, b_k]`` meets some segment of ``segs``
    (exact; the grid of ``segs`` is built once per array)."""
    a = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.ascontiguousarray(b, dtype=np.float64).reshape(-1, 2)
    segs = _segments(segs)
    if len(a) == 0 or len(segs) == 0:
        return np.zeros(len(a), dtype=bool)
    status = np.zeros(len(a), np.int8)
    if use_threads(len(a), PARALLEL_MIN):
        _queries(a, b, segs, *grid_for(segs).args()[:4], status)
    else:
        _query_range(0, len(a), a, b, segs, *grid_for(segs).args()[:4], status)
    return _resolve(a, b, segs, status)


def pair_hits(pos, segs) -> np.ndarray:
    """``(n, n)`` bool, symmetric, False on the diagonal: the closed segment between points
    ``i`` and ``j`` meets some segment of ``segs`` (exact; memory ``n**2`` bytes)."""
    pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
    n = len(pos)
    hit = np.zeros((n, n), dtype=bool)
    segs = _segments(segs)
    if n < 2 or len(segs) == 0:
        return hit
    status = np.zeros((n, n), np.int8)
    kernel = _all_pairs if use_threads(n * (n - 1) // 2, PARALLEL_MIN) else _all_pairs_serial
    kernel(pos, segs, *grid_for(segs).args()[:4], status)
    i, j = np.nonzero(status)
    res = _resolve(pos[i], pos[j], segs, status[i, j])
    hit[i, j] = res
    hit[j, i] = res
    return hit
