"""The compiled model: every built-in separator's kernel, composed, over batches of pairs.

A *program* is the compiled form of a conjunction of built-in conditions for seeing
(:class:`visloc.core.separators.Program`): an occlusion condition (inner and outer
segments, or none), a maximal range ``r`` (``inf``: none) and a field of view of half-angle
``α`` (``inf``: none; the observer's heading interval per robot, ``heads``). For one pair and
its reading (the first robot of the pair the observer):

- seen: every condition holds, applied in turn (occlusion's C_V, range's ``<= r``, the
  observer's cone);
- not seen: some condition fails: the hull of the union of each condition's "fails"
  contraction (occlusion's C_notV, range's ``> r``, outside the cone); empty if none can
  fail.

With a field of view a pair may carry the second robot's reading too (``back``: -1 none, 0,
1): both readings hold, so the pair is contracted by both; when they agree the occlusion and
range work is shared (seen: one C_V, then both cones; not seen: one union of the symmetric
conditions' "fails", then ``hull(F ∪ out_i) ∩ hull(F ∪ out_j)``); when they differ, the
robot that sees proves the symmetric conditions hold, so the other's "not seen" is its
camera's: the seen contraction, then "outside the other's cone".

:func:`contract_pairs` contracts a batch of pairs, each from its own boxes (one sweep of the
fixpoint update); :func:`paper_pass` is the paper's sequential Algorithm 2, each pair seeing
the boxes already contracted.

Speed (same results): the candidate segments of a pair come from a grid built once per
segment set (:mod:`visloc.core.index`, :func:`visloc.core.occlusion.query`) instead of a scan;
the pairs of a batch are split into chunks contracted by parallel threads (each pair depends
on its own boxes only, so the results do not depend on the split or the thread count); no
array is allocated per pair (each chunk has its scratch). :data:`STATS` counts the work.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import get_num_threads, njit, prange, set_parallel_chunksize

from visloc.core.fov import cone_angles, fov_pair
from visloc.core.index import grid_for
from visloc.core.occlusion import occlusion_pair, segment_scale, workspace
from visloc.core.range import range_pair
from visloc.core.rounding import INF, JIT, nan_max, nan_min
from visloc.core.threads import use_threads

__all__ = ["model_pair", "contract_pairs", "paper_pass", "pair_results", "sweep", "scatter",
           "intersect_at", "STATS", "PARALLEL_MIN", "warm_parallel"]

#: Work counters, summed over calls: ``pairs`` contracted, ``kept`` candidate segments
#: listed (summed over pairs), ``rows`` per-segment contractions computed, ``seconds`` in
#: the compiled calls.
STATS = {"pairs": 0, "kept": 0, "rows": 0, "seconds": 0.0}

#: Batches of fewer pairs run on one thread (starting threads costs more than they save).
PARALLEL_MIN = 4096

_PAR_JIT = dict(JIT, parallel=True)

_NO_HINTS = np.zeros((0, 2), np.int64)
_NO_HEADS = np.zeros((0, 2))
_NO_BACK = np.zeros(0, np.int8)
_NO_CONE = (-INF, INF, INF, -INF)


@njit(**JIT)
def _empty(b):
    return not (b[0] <= b[1] and b[2] <= b[3])


@njit(**JIT)
def _load(X, Y, scratch):
    """Box tuples ``X``, ``Y`` into ``scratch[0]``, ``scratch[1]``: the array kernels' inputs
    (their outputs go to ``scratch[2]``, ``scratch[3]``, read back by :func:`_results`)."""
    A, B = scratch[0], scratch[1]
    A[0, 0], A[0, 1], A[1, 0], A[1, 1] = X
    B[0, 0], B[0, 1], B[1, 0], B[1, 1] = Y


@njit(**JIT)
def _results(scratch):
    R1, R2 = scratch[2], scratch[3]
    return (R1[0, 0], R1[0, 1], R1[1, 0], R1[1, 1]), (R2[0, 0], R2[0, 1], R2[1, 0], R2[1, 1])


@njit(**JIT)
def _range(X, Y, holds, rmax, nearest, scratch):
    """:func:`visloc.core.range.range_pair` on box tuples (through ``scratch`` (4, 2, 2))."""
    _load(X, Y, scratch)
    range_pair(scratch[0], scratch[1], holds, rmax, nearest, scratch[2], scratch[3])
    return _results(scratch)


@njit(**JIT)
def _fov(X, Y, holds, a, b, nearest, scratch):
    """:func:`visloc.core.fov.fov_pair` on box tuples (``X`` the observer's box)."""
    _load(X, Y, scratch)
    fov_pair(scratch[0], scratch[1], holds, a, b, nearest, scratch[2], scratch[3])
    return _results(scratch)


@njit(**JIT)
def cones(hlo, hhi, half, nearest):
    """The observer's cones for a heading interval ``[hlo, hhi]``: ``(a, b)`` of "seen"
    then of "not seen" (:func:`visloc.core.fov.cone_angles`)."""
    ah, bh = cone_angles(hlo, hhi, half, True, nearest)
    af, bf = cone_angles(hlo, hhi, half, False, nearest)
    return ah, bh, af, bf


@njit(**JIT)
def _hull(A, B):
    """Hull of two box tuples (an empty one adds nothing)."""
    if _empty(A):
        return B
    if _empty(B):
        return A
    return (min(A[0], B[0]), max(A[1], B[1]), min(A[2], B[2]), max(A[3], B[3]))


@njit(**JIT)
def _meet(A, B):
    """Intersection of two box tuples."""
    return (max(A[0], B[0]), min(A[1], B[1]), max(A[2], B[2]), min(A[3], B[3]))


@njit(**JIT)
def model_pair(X, Y, seen, occ, inner, outer, inmax, outmax, gin, gout, use_index, ws_in,
               ws_out, rmax, fov, cone, prune, rounds, nearest, scratch, stats, hints):
    """One pair (boxes as tuples ``(xlo, xhi, ylo, yhi)``), one reading of ``X``'s robot
    about ``Y``'s, every condition of the program: returns ``(X1, Y1, hints)`` (``hints``:
    see :func:`visloc.core.occlusion.occlusion_pair`, for the "not seen" contractions).

    ``gin``, ``gout``: the grids of ``inner``, ``outer`` (:meth:`visloc.core.index.Grid.args`);
    ``ws_in``, ``ws_out``: their workspaces (:func:`visloc.core.occlusion.workspace`);
    ``fov``: whether the observer's ``cone`` (:func:`cones`) is a condition;
    ``scratch`` ``(4, 2, 2)`` for the range and cone kernels; ``stats`` (3,) counts the work."""
    has_range = not math.isinf(rmax)
    if seen:
        X1, Y1 = X, Y
        if occ:
            X1, Y1, _ = occlusion_pair(X1, Y1, True, inner, inmax, gin[0], gin[1], gin[2],
                                       gin[3], gin[4], use_index, ws_in[0], ws_in[1],
                                       ws_in[2], prune, rounds, nearest, stats, hints)
        if has_range and not _empty(X1):
            X1, Y1 = _range(X1, Y1, True, rmax, nearest, scratch)
        if fov and not _empty(X1):
            X1, Y1 = _fov(X1, Y1, True, cone[0], cone[1], nearest, scratch)
        return X1, Y1, hints
    # not seen: hull of the union of the conditions' "fails"; the cheap conditions first: when
    # one keeps both boxes whole, so does the hull (every contraction lies in the boxes)
    X1 = Y1 = (INF, -INF, INF, -INF)
    if has_range:
        R1, R2 = _range(X, Y, False, rmax, nearest, scratch)
        if R1 == X and R2 == Y:
            return X, Y, hints
        X1, Y1 = _hull(X1, R1), _hull(Y1, R2)
    if fov:
        R1, R2 = _fov(X, Y, False, cone[2], cone[3], nearest, scratch)
        if R1 == X and R2 == Y:
            return X, Y, hints
        X1, Y1 = _hull(X1, R1), _hull(Y1, R2)
    if occ:
        R1, R2, hints = occlusion_pair(X, Y, False, outer, outmax, gout[0], gout[1], gout[2],
                                       gout[3], gout[4], use_index, ws_out[0], ws_out[1],
                                       ws_out[2], prune, rounds, nearest, stats, hints)
        X1, Y1 = _hull(X1, R1), _hull(Y1, R2)
    return X1, Y1, hints


@njit(**JIT)
def model_both(X, Y, seen, back, occ, inner, outer, inmax, outmax, gin, gout, use_index,
               ws_in, ws_out, rmax, fov, cone_x, cone_y, prune, rounds, nearest, scratch,
               stats, hints):
    """:func:`model_pair` for a pair that may carry the reverse reading too (``back``: ``Y``'s
    robot about ``X``'s, -1 none): both readings hold, the result is contained in both
    contractions; the symmetric conditions' work is shared when they agree."""
    if not fov or back < 0:
        return model_pair(X, Y, seen, occ, inner, outer, inmax, outmax, gin, gout, use_index,
                          ws_in, ws_out, rmax, fov, cone_x, prune, rounds, nearest, scratch,
                          stats, hints)
    if seen and back == 1:  # one C_V and range, then both cones
        X1, Y1, hints = model_pair(X, Y, True, occ, inner, outer, inmax, outmax, gin, gout,
                                   use_index, ws_in, ws_out, rmax, True, cone_x, prune, rounds,
                                   nearest, scratch, stats, hints)
        if not _empty(X1):
            Y1, X1 = _fov(Y1, X1, True, cone_y[0], cone_y[1], nearest, scratch)
        return X1, Y1, hints
    if not seen and back == 0:  # F = the symmetric conditions' "fails", once
        AX, AY = _fov(X, Y, False, cone_x[2], cone_x[3], nearest, scratch)
        BY, BX = _fov(Y, X, False, cone_y[2], cone_y[3], nearest, scratch)
        if AX == X and AY == Y and BX == X and BY == Y:  # both cones keep the boxes whole
            return X, Y, hints
        FX, FY, hints = model_pair(X, Y, False, occ, inner, outer, inmax, outmax, gin, gout,
                                   use_index, ws_in, ws_out, rmax, False, cone_x, prune,
                                   rounds, nearest, scratch, stats, hints)
        X1 = _meet(_hull(FX, AX), _hull(FX, BX))
        Y1 = _meet(_hull(FY, AY), _hull(FY, BY))
        if _empty(X1) or _empty(Y1):
            return (INF, -INF, INF, -INF), (INF, -INF, INF, -INF), hints
        return X1, Y1, hints
    # the readings differ: the one who sees proves the symmetric conditions (a clear line
    # of sight, within range), so the other's "not seen" can only be its camera's: the seen
    # contraction, then the other robot's "outside my cone" (a subset of its full "fails")
    if seen:
        X1, Y1, hints = model_pair(X, Y, True, occ, inner, outer, inmax, outmax, gin, gout,
                                   use_index, ws_in, ws_out, rmax, True, cone_x, prune,
                                   rounds, nearest, scratch, stats, hints)
        if _empty(X1):
            return X1, Y1, hints
        Y2, X2 = _fov(Y1, X1, False, cone_y[2], cone_y[3], nearest, scratch)
    else:
        Y1, X1, hints = model_pair(Y, X, True, occ, inner, outer, inmax, outmax, gin, gout,
                                   use_index, ws_in, ws_out, rmax, True, cone_y, prune,
                                   rounds, nearest, scratch, stats, hints)
        if _empty(X1):
            return X1, Y1, hints
        X2, Y2 = _fov(X1, Y1, False, cone_x[2], cone_x[3], nearest, scratch)
    if _empty(X2) or _empty(Y2):
        return (INF, -INF, INF, -INF), (INF, -INF, INF, -INF), hints
    return X2, Y2, hints


@njit(**JIT)
def _pairs_chunk(lo, hi, boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index,
                 rmax, half, heads, back, prune, rounds, nearest, R1, R2, stats, hints):
    """Pairs ``k = sel[q]``, ``q`` in ``lo..hi-1``, contracted from ``boxes[I[k]]``,
    ``boxes[J[k]]`` (read in place) into ``R1[q], R2[q]``, with one scratch for all.
    ``half``: the field of view's half-angle (``inf``: none), ``heads`` ``(n, 2)`` the
    observers' heading intervals, ``back`` ``(len(I),)`` the reverse readings (or empty)."""
    ws_in = workspace(inner.shape[0])
    ws_out = workspace(outer.shape[0])
    inmax = segment_scale(inner)
    outmax = segment_scale(outer)
    scratch = np.empty((4, 2, 2))
    fov = not math.isinf(half) and heads.shape[0] > 0
    has_back = back.shape[0] > 0
    cx = cy = _NO_CONE
    for q in range(lo, hi):
        k = sel[q]
        i, j = I[k], J[k]
        X = (boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1])
        Y = (boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1])
        rev = back[k] if has_back else -1
        if fov:
            cx = cones(heads[i, 0], heads[i, 1], half, nearest)
            if rev >= 0:
                cy = cones(heads[j, 0], heads[j, 1], half, nearest)
        if hints.shape[0]:
            X1, Y1, h = model_both(X, Y, seen[k], rev, occ, inner, outer, inmax, outmax, gin,
                                   gout, use_index, ws_in, ws_out, rmax, fov, cx, cy, prune,
                                   rounds, nearest, scratch, stats, (hints[k, 0], hints[k, 1]))
            hints[k, 0], hints[k, 1] = h
        else:
            X1, Y1, _ = model_both(X, Y, seen[k], rev, occ, inner, outer, inmax, outmax, gin,
                                   gout, use_index, ws_in, ws_out, rmax, fov, cx, cy, prune,
                                   rounds, nearest, scratch, stats, (-1, -1))
        R1[q, 0, 0], R1[q, 0, 1], R1[q, 1, 0], R1[q, 1, 1] = X1
        R2[q, 0, 0], R2[q, 0, 1], R2[q, 1, 0], R2[q, 1, 1] = Y1
    stats[0] += hi - lo


@njit(**JIT)
def _pairs_serial(boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index, rmax, half,
                  heads, back, prune, rounds, nearest, hints):
    p = sel.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    stats = np.zeros((1, 3), np.int64)
    _pairs_chunk(0, p, boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index, rmax,
                 half, heads, back, prune, rounds, nearest, R1, R2, stats[0], hints)
    return R1, R2, stats


@njit(**_PAR_JIT)
def _pairs_parallel(boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index, rmax,
                    half, heads, back, prune, rounds, nearest, hints, chunks):
    """:func:`_pairs_serial` with the pairs split into ``chunks`` taken by the threads (each
    pair depends on its own boxes only: the same results for any split)."""
    p = sel.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    stats = np.zeros((chunks, 3), np.int64)
    for c in prange(chunks):
        _pairs_chunk(c * p // chunks, (c + 1) * p // chunks, boxes, I, J, sel, seen, occ,
                     inner, outer, gin, gout, use_index, rmax, half, heads, back, prune,
                     rounds, nearest, R1, R2, stats[c], hints)
    return R1, R2, stats


@njit(**JIT)
def scatter(boxes, I, J, sel, to_i, to_j, R1, R2):
    """``boxes`` with robot ``I[sel[q]]`` intersected with ``R1[q]`` (if ``to_i``), robot
    ``J[sel[q]]`` with ``R2[q]`` (if ``to_j``): a new array (NaN propagates)."""
    new = boxes.copy()
    for q in range(sel.shape[0]):
        k = sel[q]
        for r, R, use in ((I[k], R1, to_i[k]), (J[k], R2, to_j[k])):
            if use:
                for a in range(2):
                    new[r, a, 0] = nan_max(new[r, a, 0], R[q, a, 0])
                    new[r, a, 1] = nan_min(new[r, a, 1], R[q, a, 1])
    return new


def _fov_args(fov, n: int, p: int) -> tuple:
    """``fov`` = ``None`` or ``(half, heads, back)`` checked: ``half`` float, ``heads``
    float64 ``(n, 2)``, ``back`` int8 ``(p,)`` or ``None``."""
    if fov is None:
        return INF, _NO_HEADS, _NO_BACK
    half, heads, back = fov
    heads = np.ascontiguousarray(heads, dtype=np.float64)
    if heads.shape != (n, 2):
        raise ValueError(f"heads: expected the heading intervals ({n}, 2), got {heads.shape}")
    if back is None:
        back = _NO_BACK
    else:
        back = np.ascontiguousarray(back, dtype=np.int8)
        if back.shape != (p,):
            raise ValueError(f"back: expected one reverse reading per pair ({p},), got "
                             f"{back.shape}")
    return float(half), heads, back


def _pairs(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest, hints,
           index, parallel, fov=None):
    """Contract pairs ``sel`` (threads or not): ``(R1, R2)``, counted in :data:`STATS`."""
    t0 = time.perf_counter()
    half, heads, back = _fov_args(fov, len(boxes), len(I))
    gin = _grid_args(inner)
    gout = _grid_args(outer)
    p = len(sel)
    if parallel is None:
        parallel = use_threads(p, PARALLEL_MIN)
    if parallel and p > 1:
        chunks = max(1, min(p // 16, 16 * get_num_threads()))
        before = set_parallel_chunksize(1)  # chunks handed out as threads free up
        try:
            R1, R2, stats = _pairs_parallel(boxes, I, J, sel, seen, occ, inner, outer, gin,
                                            gout, bool(index), rmax, half, heads, back, prune,
                                            rounds, nearest, hints, chunks)
        finally:
            set_parallel_chunksize(before)
    else:
        R1, R2, stats = _pairs_serial(boxes, I, J, sel, seen, occ, inner, outer, gin, gout,
                                      bool(index), rmax, half, heads, back, prune, rounds,
                                      nearest, hints)
    _count(stats.sum(axis=0), t0)
    return R1, R2


def _checked_hints(hints, p: int) -> np.ndarray:
    if hints is None:
        return _NO_HINTS
    if hints.shape != (p, 2) or hints.dtype != np.int64 or not hints.flags.c_contiguous:
        raise ValueError(f"hints: expected a C-contiguous int64 array of shape ({p}, 2)")
    return hints


def pair_results(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest, *,
                 hints=None, index: bool = True, parallel: bool | None = None, fov=None):
    """Pairs ``k`` in ``sel`` contracted from ``boxes`` ``(n, 2, 2)`` (finite, C-contiguous
    float64; ``I``, ``J``, ``sel`` int64, ``seen`` bool) by their readings ``seen[k]``:
    ``(R1, R2)``, ``R1[q]`` for robot ``I[sel[q]]`` and ``R2[q]`` for ``J[sel[q]]``,
    canonical-empty pairs where inconsistent. ``hints``: int64 ``(len(I), 2)``, -1 at
    first, kept by the caller from sweep to sweep (and step to step, for the same pairs),
    updated in place: the segment that hid each box of a pair whole, tried first next time
    (:func:`visloc.core.occlusion.occlusion_pair`; the same results, faster).
    ``fov``: ``(half, heads, back)`` for a field of view of half-angle ``half``: ``heads``
    ``(n, 2)`` every robot's heading interval (its camera axis), ``back`` ``(len(I),)``
    int8 the reverse readings (robot ``J[k]`` about ``I[k]``; -1 none) or ``None``."""
    return _pairs(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest,
                  _checked_hints(hints, len(I)), index, parallel, fov)


def sweep(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest, *,
          to_i=None, to_j=None, hints=None, index: bool = True, parallel: bool | None = None,
          fov=None):
    """One sweep of the fixpoint update: :func:`pair_results`, then every robot's box
    intersected with its pairs' results. Returns ``(new, R1, R2)``: the new boxes and the
    results. ``to_i``, ``to_j`` (bool per pair, default all): whether a result is applied
    to ``I[k]`` / ``J[k]``.

    The same floats as :func:`contract_pairs` on ``boxes[I[sel]], boxes[J[sel]]`` followed by
    ``numpy.maximum.at`` / ``numpy.minimum.at`` (see :func:`intersect_at`), without the
    gathered copies."""
    boxes = np.ascontiguousarray(boxes, dtype=np.float64)
    I = np.ascontiguousarray(I, dtype=np.int64)
    J = np.ascontiguousarray(J, dtype=np.int64)
    sel = np.ascontiguousarray(sel, dtype=np.int64)
    ones = None
    if to_i is None or to_j is None:
        ones = np.ones(len(I), dtype=np.bool_)
    to_i = ones if to_i is None else np.ascontiguousarray(to_i, dtype=np.bool_)
    to_j = ones if to_j is None else np.ascontiguousarray(to_j, dtype=np.bool_)
    seen = np.ascontiguousarray(seen, dtype=np.bool_)
    R1, R2 = pair_results(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds,
                          nearest, hints=hints, index=index, parallel=parallel, fov=fov)
    return scatter(boxes, I, J, sel, to_i, to_j, R1, R2), R1, R2


def _grid_args(segs: np.ndarray) -> tuple:
    return grid_for(segs).args()


def contract_pairs(B1, B2, seen, occ, inner, outer, rmax, prune, rounds, nearest, *,
                   index: bool = True, parallel: bool | None = None, fov=None):
    """Every pair ``k`` contracted from its own boxes ``(B1[k], B2[k])`` by its reading
    ``seen[k]``; returns ``(R1, R2)``, canonical-empty pairs where inconsistent.

    ``index``: candidate segments from the segment sets' grids (built once per array), else
    from a scan (the same results); ``parallel``: threads for the batch (default: when it
    has at least :data:`PARALLEL_MIN` pairs and a core is free,
    :func:`visloc.core.threads.use_threads`; the same results either way). ``fov``:
    ``(half, h1, h2, back)``: a field of view of half-angle ``half``, ``h1``, ``h2`` ``(p, 2)``
    the heading intervals of the robots of ``B1`` (the observers) and ``B2`` (``None`` when
    ``back`` is), ``back`` ``(p,)`` the readings of ``B2``'s robots about ``B1``'s or
    ``None``."""
    p = len(B1)
    boxes = np.concatenate([np.asarray(B1, dtype=np.float64), np.asarray(B2, dtype=np.float64)])
    I = np.arange(p, dtype=np.int64)
    spec = None
    if fov is not None:
        half, h1, h2, back = fov
        h1 = np.asarray(h1, dtype=np.float64).reshape(p, 2)
        h2 = np.full((p, 2), np.nan) if h2 is None else np.asarray(h2, np.float64).reshape(p, 2)
        spec = (half, np.concatenate([h1, h2]), back)
    return _pairs(boxes, I, I + p, I, np.ascontiguousarray(seen, dtype=np.bool_), occ, inner,
                  outer, rmax, prune, rounds, nearest, _NO_HINTS, index, parallel, spec)


def _count(tot, t0: float) -> None:
    STATS["pairs"] += int(tot[0])
    STATS["kept"] += int(tot[1])
    STATS["rows"] += int(tot[2])
    STATS["seconds"] += time.perf_counter() - t0


@njit(**JIT)
def _paper_pass(boxes, predicted, I, J, seen, occ, inner, outer, gin, gout, use_index, rmax,
                half, heads, prune, rounds, nearest, frozen, events, stats):
    ws_in = workspace(inner.shape[0])
    ws_out = workspace(outer.shape[0])
    inmax = segment_scale(inner)
    outmax = segment_scale(outer)
    scratch = np.empty((4, 2, 2))
    fov = not math.isinf(half) and heads.shape[0] > 0
    cx = _NO_CONE
    ne = 0
    for k in range(I.shape[0]):
        i, j = I[k], J[k]
        if frozen[i] or frozen[j]:
            continue
        X = (boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1])
        Y = (boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1])
        if fov:
            cx = cones(heads[i, 0], heads[i, 1], half, nearest)
        X1, Y1, _ = model_pair(X, Y, seen[k], occ, inner, outer, inmax, outmax, gin, gout,
                               use_index, ws_in, ws_out, rmax, fov, cx, prune, rounds, nearest,
                               scratch, stats, (-1, -1))
        stats[0] += 1
        if _empty(X1) or _empty(Y1):
            for r in (i, j):
                events[ne, 0], events[ne, 1] = k, r
                ne += 1
                frozen[r] = True
                boxes[r] = predicted[r]
        else:
            boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1] = X1
            boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1] = Y1
    return ne


def paper_pass(boxes, predicted, I, J, seen, occ, inner, outer, rmax, prune, rounds, nearest,
               frozen, events, *, index: bool = True, fov=None):
    """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])`` (robot
    ``I[k]``'s reading about ``J[k]``), in place.

    A box emptied is reset to ``predicted`` and frozen (it takes no further part in this
    pass), and ``events[e] = (k, robot)`` is recorded. Returns the number of events.
    ``fov``: ``(half, heads)``, as in :func:`pair_results` (no reverse readings here).
    """
    t0 = time.perf_counter()
    stats = np.zeros(3, np.int64)
    half, heads, _ = _fov_args(None if fov is None else (fov[0], fov[1], None), len(boxes),
                               len(I))
    ne = _paper_pass(boxes, predicted, I, J, seen, occ, inner, outer, _grid_args(inner),
                     _grid_args(outer), bool(index), rmax, half, heads, prune, rounds, nearest,
                     frozen, events, stats)
    _count(stats, t0)
    return int(ne)


@njit(**JIT)
def intersect_at(boxes, idx, res):
    """In place, ``boxes[idx[k]] ∩= res[k]`` for every ``k`` (``boxes`` ``(n, 2, 2)``,
    ``res`` ``(p, 2, 2)``): the same floats as ``numpy.maximum.at(boxes[:, :, 0], idx,
    res[:, :, 0])`` and ``numpy.minimum.at(boxes[:, :, 1], idx, res[:, :, 1])`` (NaN
    propagates; max and min do not depend on the order), in one compiled pass."""
    for k in range(idx.shape[0]):
        r = idx[k]
        for a in range(2):
            boxes[r, a, 0] = nan_max(boxes[r, a, 0], res[k, a, 0])
            boxes[r, a, 1] = nan_min(boxes[r, a, 1], res[k, a, 1])


def warm_parallel() -> None:
    """Compile (or load) the threaded pair loops now (batches below :data:`PARALLEL_MIN`
    pairs, as in a warm-up on tiny inputs, use the one-thread loop only), and
    :func:`sweep`'s."""
    from visloc.core.rounding import rounds_to_nearest

    box = np.array([[[0.0, 1.0], [0.0, 1.0]]] * 2)
    seg = np.array([[[2.0, -1.0], [2.0, 5.0]]])
    nearest = rounds_to_nearest()
    for seen in (True, False):
        contract_pairs(box, box + 3.0, np.array([seen, seen]), True, seg, seg, 2.0, True, 1,
                       nearest, parallel=True)
    boxes = np.concatenate([box, box + 3.0])
    I, J = np.array([0, 1]), np.array([2, 3])
    for par in (False, True):
        sweep(boxes, I, J, np.array([0, 1]), np.array([True, False]), True, seg, seg, np.inf,
              True, 1, nearest, parallel=par)
