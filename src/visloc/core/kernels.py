"""The compiled model: every built-in separator's kernel, composed, over batches of pairs.

A *program* is the compiled form of a conjunction of built-in conditions for seeing
(:class:`visloc.core.separators.Program`): an occlusion condition (inner and outer
segments, or none) and a maximal range ``r`` (``inf``: none). For one pair and its reading:

- seen: every condition holds, applied in turn (occlusion's C_V, then range's ``<= r``);
- not seen: some condition fails: the hull of the union of each condition's "fails"
  contraction (occlusion's C_notV, range's ``> r``); empty if none can fail.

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

from visloc.core.index import grid_for
from visloc.core.occlusion import occlusion_pair, segment_scale, workspace
from visloc.core.range import range_pair
from visloc.core.rounding import INF, JIT, nan_max, nan_min
from visloc.core.threads import use_threads

__all__ = ["model_pair", "contract_pairs", "paper_pass", "sweep", "intersect_at", "STATS",
           "PARALLEL_MIN", "warm_parallel"]

#: Work counters, summed over calls: ``pairs`` contracted, ``kept`` candidate segments
#: listed (summed over pairs), ``rows`` per-segment contractions computed, ``seconds`` in
#: the compiled calls.
STATS = {"pairs": 0, "kept": 0, "rows": 0, "seconds": 0.0}

#: Batches of fewer pairs run on one thread (starting threads costs more than they save).
PARALLEL_MIN = 4096

_PAR_JIT = dict(JIT, parallel=True)

_NO_HINTS = np.zeros((0, 2), np.int64)


@njit(**JIT)
def _empty(b):
    return not (b[0] <= b[1] and b[2] <= b[3])


@njit(**JIT)
def _range(X, Y, holds, rmax, nearest, scratch):
    """:func:`visloc.core.range.range_pair` on box tuples (through ``scratch`` (4, 2, 2))."""
    A, B, R1, R2 = scratch[0], scratch[1], scratch[2], scratch[3]
    A[0, 0], A[0, 1], A[1, 0], A[1, 1] = X
    B[0, 0], B[0, 1], B[1, 0], B[1, 1] = Y
    range_pair(A, B, holds, rmax, nearest, R1, R2)
    return (R1[0, 0], R1[0, 1], R1[1, 0], R1[1, 1]), (R2[0, 0], R2[0, 1], R2[1, 0], R2[1, 1])


@njit(**JIT)
def model_pair(X, Y, seen, occ, inner, outer, inmax, outmax, gin, gout, use_index, ws_in,
               ws_out, rmax, prune, rounds, nearest, scratch, stats, hints):
    """One pair (boxes as tuples ``(xlo, xhi, ylo, yhi)``), one reading, every condition of
    the program: returns ``(X1, Y1, hints)`` (``hints``: see
    :func:`visloc.core.occlusion.occlusion_pair`, for the "not seen" contractions).

    ``gin``, ``gout``: the grids of ``inner``, ``outer`` (:meth:`visloc.core.index.Grid.args`);
    ``ws_in``, ``ws_out``: their workspaces (:func:`visloc.core.occlusion.workspace`);
    ``scratch`` ``(4, 2, 2)`` for the range kernels; ``stats`` (3,) counts the work."""
    has_range = not math.isinf(rmax)
    if seen:
        X1, Y1 = X, Y
        if occ:
            X1, Y1, _ = occlusion_pair(X1, Y1, True, inner, inmax, gin[0], gin[1], gin[2],
                                       gin[3], gin[4], use_index, ws_in[0], ws_in[1],
                                       ws_in[2], prune, rounds, nearest, stats, hints)
        if has_range and not _empty(X1):
            X1, Y1 = _range(X1, Y1, True, rmax, nearest, scratch)
        return X1, Y1, hints
    # not seen: hull of the union of the conditions' "fails"
    X1 = Y1 = (INF, -INF, INF, -INF)
    if occ:
        X1, Y1, hints = occlusion_pair(X, Y, False, outer, outmax, gout[0], gout[1], gout[2],
                                       gout[3], gout[4], use_index, ws_out[0], ws_out[1],
                                       ws_out[2], prune, rounds, nearest, stats, hints)
    if has_range:
        R1, R2 = _range(X, Y, False, rmax, nearest, scratch)
        if not _empty(R1):
            if _empty(X1):
                X1, Y1 = R1, R2
            else:
                X1 = (min(X1[0], R1[0]), max(X1[1], R1[1]), min(X1[2], R1[2]),
                      max(X1[3], R1[3]))
                Y1 = (min(Y1[0], R2[0]), max(Y1[1], R2[1]), min(Y1[2], R2[2]),
                      max(Y1[3], R2[3]))
    return X1, Y1, hints


@njit(**JIT)
def _pairs_chunk(lo, hi, boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index,
                 rmax, prune, rounds, nearest, R1, R2, stats, hints):
    """Pairs ``k = sel[q]``, ``q`` in ``lo..hi-1``, contracted from ``boxes[I[k]]``,
    ``boxes[J[k]]`` (read in place) into ``R1[q], R2[q]``, with one scratch for all."""
    ws_in = workspace(inner.shape[0])
    ws_out = workspace(outer.shape[0])
    inmax = segment_scale(inner)
    outmax = segment_scale(outer)
    scratch = np.empty((4, 2, 2))
    for q in range(lo, hi):
        k = sel[q]
        i, j = I[k], J[k]
        X = (boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1])
        Y = (boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1])
        if hints.shape[0]:
            X1, Y1, h = model_pair(X, Y, seen[k], occ, inner, outer, inmax, outmax, gin, gout,
                                   use_index, ws_in, ws_out, rmax, prune, rounds, nearest,
                                   scratch, stats, (hints[k, 0], hints[k, 1]))
            hints[k, 0], hints[k, 1] = h
        else:
            X1, Y1, _ = model_pair(X, Y, seen[k], occ, inner, outer, inmax, outmax, gin, gout,
                                   use_index, ws_in, ws_out, rmax, prune, rounds, nearest,
                                   scratch, stats, (-1, -1))
        R1[q, 0, 0], R1[q, 0, 1], R1[q, 1, 0], R1[q, 1, 1] = X1
        R2[q, 0, 0], R2[q, 0, 1], R2[q, 1, 0], R2[q, 1, 1] = Y1
    stats[0] += hi - lo


@njit(**JIT)
def _pairs_serial(boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index, rmax, prune,
                  rounds, nearest, hints):
    p = sel.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    stats = np.zeros((1, 3), np.int64)
    _pairs_chunk(0, p, boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index, rmax,
                 prune, rounds, nearest, R1, R2, stats[0], hints)
    return R1, R2, stats


@njit(**_PAR_JIT)
def _pairs_parallel(boxes, I, J, sel, seen, occ, inner, outer, gin, gout, use_index, rmax,
                    prune, rounds, nearest, hints, chunks):
    """:func:`_pairs_serial` with the pairs split into ``chunks`` taken by the threads (each
    pair depends on its own boxes only: the same results for any split)."""
    p = sel.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    stats = np.zeros((chunks, 3), np.int64)
    for c in prange(chunks):
        _pairs_chunk(c * p // chunks, (c + 1) * p // chunks, boxes, I, J, sel, seen, occ,
                     inner, outer, gin, gout, use_index, rmax, prune, rounds, nearest, R1, R2,
                     stats[c], hints)
    return R1, R2, stats


@njit(**JIT)
def _scatter(boxes, I, J, sel, to_i, to_j, R1, R2):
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


def _pairs(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest, hints,
           index, parallel):
    """Contract pairs ``sel`` (threads or not): ``(R1, R2)``, counted in :data:`STATS`."""
    t0 = time.perf_counter()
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
                                            gout, bool(index), rmax, prune, rounds, nearest,
                                            hints, chunks)
        finally:
            set_parallel_chunksize(before)
    else:
        R1, R2, stats = _pairs_serial(boxes, I, J, sel, seen, occ, inner, outer, gin, gout,
                                      bool(index), rmax, prune, rounds, nearest, hints)
    _count(stats.sum(axis=0), t0)
    return R1, R2


def sweep(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest, *,
          to_i=None, to_j=None, hints=None, index: bool = True, parallel: bool | None = None):
    """One sweep of the fixpoint update, compiled: pairs ``k`` in ``sel`` contracted from
    ``boxes`` ``(n, 2, 2)`` (finite) by their readings ``seen[k]``, and every robot's box
    intersected with its pairs' results. Returns ``(new, R1, R2)``: the new boxes and the
    results of the selected pairs (``R1[q]`` for robot ``I[sel[q]]``, ``R2[q]`` for
    ``J[sel[q]]``, canonical-empty pairs where inconsistent). ``to_i``, ``to_j`` (bool per
    pair, default all): whether a result is applied to ``I[k]`` / ``J[k]``. ``hints``: int64
    ``(len(I), 2)``, -1 at first, kept by the caller from sweep to sweep (and step to step,
    for the same pairs), updated in place: the segment that hid each box of a pair whole,
    tried first next time (:func:`visloc.core.occlusion.occlusion_pair`; the same results,
    faster).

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
    if hints is None:
        hints = _NO_HINTS
    elif hints.shape != (len(I), 2) or hints.dtype != np.int64 or not hints.flags.c_contiguous:
        raise ValueError(f"hints: expected a C-contiguous int64 array of shape ({len(I)}, 2)")
    R1, R2 = _pairs(boxes, I, J, sel, seen, occ, inner, outer, rmax, prune, rounds, nearest,
                    hints, index, parallel)
    return _scatter(boxes, I, J, sel, to_i, to_j, R1, R2), R1, R2


def _grid_args(segs: np.ndarray) -> tuple:
    return grid_for(segs).args()


def contract_pairs(B1, B2, seen, occ, inner, outer, rmax, prune, rounds, nearest, *,
                   index: bool = True, parallel: bool | None = None):
    """Every pair ``k`` contracted from its own boxes ``(B1[k], B2[k])`` by its reading
    ``seen[k]``; returns ``(R1, R2)``, canonical-empty pairs where inconsistent.

    ``index``: candidate segments from the segment sets' grids (built once per array), else
    from a scan (the same results); ``parallel``: threads for the batch (default: when it
    has at least :data:`PARALLEL_MIN` pairs and a core is free,
    :func:`visloc.core.threads.use_threads`; the same results either way)."""
    p = len(B1)
    boxes = np.concatenate([np.asarray(B1, dtype=np.float64), np.asarray(B2, dtype=np.float64)])
    I = np.arange(p, dtype=np.int64)
    return _pairs(boxes, I, I + p, I, np.ascontiguousarray(seen, dtype=np.bool_), occ, inner,
                  outer, rmax, prune, rounds, nearest, _NO_HINTS, index, parallel)


def _count(tot, t0: float) -> None:
    STATS["pairs"] += int(tot[0])
    STATS["kept"] += int(tot[1])
    STATS["rows"] += int(tot[2])
    STATS["seconds"] += time.perf_counter() - t0


@njit(**JIT)
def _paper_pass(boxes, predicted, I, J, seen, occ, inner, outer, gin, gout, use_index, rmax,
                prune, rounds, nearest, frozen, events, stats):
    ws_in = workspace(inner.shape[0])
    ws_out = workspace(outer.shape[0])
    inmax = segment_scale(inner)
    outmax = segment_scale(outer)
    scratch = np.empty((4, 2, 2))
    ne = 0
    for k in range(I.shape[0]):
        i, j = I[k], J[k]
        if frozen[i] or frozen[j]:
            continue
        X = (boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1])
        Y = (boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1])
        X1, Y1, _ = model_pair(X, Y, seen[k], occ, inner, outer, inmax, outmax, gin, gout,
                               use_index, ws_in, ws_out, rmax, prune, rounds, nearest, scratch,
                               stats, (-1, -1))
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
               frozen, events, *, index: bool = True):
    """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])``, in place.

    A box emptied is reset to ``predicted`` and frozen (it takes no further part in this
    pass), and ``events[e] = (k, robot)`` is recorded. Returns the number of events.
    """
    t0 = time.perf_counter()
    stats = np.zeros(3, np.int64)
    ne = _paper_pass(boxes, predicted, I, J, seen, occ, inner, outer, _grid_args(inner),
                     _grid_args(outer), bool(index), rmax, prune, rounds, nearest, frozen,
                     events, stats)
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
