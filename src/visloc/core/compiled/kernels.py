"""The compiled model: a table of conditions, each one kernel pair, over batches of pairs.

A *model* is the compiled form of a conjunction of conditions for seeing
(:class:`visloc.core.separators.Compiled`): :data:`Model` ``(table, inner, outer)``, the
condition table ``table`` ``(c, ROW)`` float64, one row per condition (column 0 its kind,
:data:`OCCLUSION`, :data:`RANGE`, :data:`FOV`, :data:`ZONE`, :data:`BEARING` or
:data:`RING`, then its parameters), and the map's inner
and outer segments (for the occlusion condition). Every condition is one kernel pair on one
signature, :func:`condition`, the one dispatch point::

    condition(kind, holds, X, Y, ax, table, c, rd, occ, nearest, scratch, stats, hints)
        -> (X1, Y1, hints)

``X``, ``Y``: the pair's boxes as tuples ``(xlo, xhi, ylo, yhi)``, ``X`` the observer's;
``holds``: contract to the points where the condition holds (else: where it fails);
``ax``: the observer's camera axis interval ``(lo, hi)`` (per-robot interval data);
``table[c]``: the condition's row (its parameters ``table[c, 1:]``, read in place);
``rd[c]``: its per-reading parameters ``(lo, hi)`` for this reading (a measured bearing
or range, per pair and step, :mod:`visloc.core.compiled.measured`; NaN: none, the condition is then
absent; unread by the conditions of the sensor alone); ``occ``: the map's
segments and their grids and scratch (:func:`_occlusion_data`). A new condition is a new
kind: its kernel pair, its row, a branch of :func:`condition`, and whether it is
directional (:func:`directional`).

For one pair and its reading (the first robot of the pair the observer):

- seen: every condition holds, applied in turn, in the table's order (occlusion's C_V,
  range's ``<= r``, the observer's cone);
- not seen: some condition fails: the hull of the union of each condition's "fails"
  contraction, the cheap ones first (the table's order reversed); empty if none can fail.

With a directional condition (a field of view) a pair may carry the second robot's reading
too (``back``: -1 none, 0, 1): both readings hold, so the pair is contracted by both; when
they agree the symmetric conditions' work is shared (seen: one pass of all conditions, then
the other's directional ones; not seen: one union of the symmetric conditions' "fails",
then ``hull(F ∪ out_i) ∩ hull(F ∪ out_j)``); when they differ, the robot that sees proves
the symmetric conditions hold, so the other's "not seen" is its directional conditions':
the seen contraction, then those "fails".

:func:`contract_pairs` contracts a batch of pairs, each from its own boxes (one sweep of the
fixpoint update); :func:`paper_pass` is the paper's sequential Algorithm 2, each pair seeing
the boxes already contracted.

Speed (same results): the candidate segments of a pair come from a grid built once per
segment set (:mod:`visloc.core.compiled.index`, :func:`visloc.core.compiled.occlusion.query`)
instead of a scan;
the pairs of a batch are split into chunks contracted by parallel threads (each pair depends
on its own boxes only, so the results do not depend on the split or the thread count); no
array is allocated per pair (each chunk has its scratch). :data:`STATS` counts the work.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import get_num_threads, njit, prange, set_parallel_chunksize

from visloc.core.compiled.fov import cone_angles, fov_pair
from visloc.core.compiled.index import grid_for
from visloc.core.compiled.measured import bearing_cone, measured
from visloc.core.compiled.occlusion import occlusion_pair, segment_scale, workspace
from visloc.core.compiled.range import range_pair
from visloc.core.compiled.rounding import FALSE, INF, JIT, NO, TRUE, nan_max, nan_min
from visloc.core.compiled.threads import use_threads

__all__ = ["Model", "model_of", "OCCLUSION", "RANGE", "FOV", "RING", "BEARING", "ZONE",
           "DIRECTIONAL", "ROW",
           "condition",
           "directional", "model_pair", "model_both", "contract_pairs", "paper_pass",
           "pair_results", "sweep", "scatter", "intersect_at", "STATS", "PARALLEL_MIN",
           "warm_parallel"]

#: Work counters, summed over calls: ``pairs`` contracted, ``kept`` candidate segments
#: listed (summed over pairs), ``rows`` per-segment contractions computed, ``seconds`` in
#: the compiled calls.
STATS = {"pairs": 0, "kept": 0, "rows": 0, "seconds": 0.0}

#: Batches of fewer pairs run on one thread (starting threads costs more than they save).
PARALLEL_MIN = 4096

#: The kinds of the condition table (column 0 of a row) and their parameters (columns 1..):
#: occlusion by the map (``prune`` 0/1, ``rounds``), a range ``r`` (metres), a field of view
#: of half-angle ``half`` (radians; directional: needs the observers' camera axes).
OCCLUSION, RANGE, FOV = 0, 1, 2
#: The per-reading kinds (:mod:`visloc.core.compiled.measured`; no row parameter, their ``[lo, hi]``
#: in the per-reading parameters ``rd[c]``): a measured range ring ``lo <= |x_j − x_i| <= hi``
#: (symmetric) and a measured bearing (directional: the observer's camera axis + ``[lo, hi]``).
RING, BEARING = 3, 4
#: A guaranteed detection zone (DESIGN.md §10: the sensor's inner characterization): the
#: cone of half-angle ``half`` (radians, ``inf``: all around) about the observer's camera
#: axis, out to ``r`` metres; the observer detects every subject in it with a clear line of
#: sight. Directional. *holds* (seen) removes nothing: a detection may come from outside the
#: zone; *fails* (not seen): the subject outside the zone, the hull of outside the cone (the
#: field of view's "fails" of ``half``) and beyond ``r`` (the range's "fails" of ``r``).
ZONE = 5
#: The directional kinds: they take the observer's camera axis.
DIRECTIONAL = (FOV, BEARING, ZONE)
#: Columns of a table row: the kind, then up to three parameters.
ROW = 4
#: Which conditions of the table a call applies (int64 values, not literals: one compilation
#: of :func:`model_pair` for all three, :data:`visloc.core.compiled.rounding.TRUE`).
_ALL, _SYMMETRIC, _DIRECTIONAL = np.int64(0), np.int64(1), np.int64(2)

#: A compiled model: ``(table, inner, outer)`` (module docstring).
Model = tuple

_PAR_JIT = dict(JIT, parallel=True)

_NO_HINTS = np.zeros((0, 2), np.int64)
_NO_HEADS = np.zeros((0, 2))
_NO_BACK = np.zeros(0, np.int8)
_NO_PARAMS = np.zeros((0, 0, 0))
_NO_SEGMENTS = np.zeros((0, 2, 2))
_EMPTY = (INF, -INF, INF, -INF)


def model_of(inner=None, outer=None, *, max_range: float = math.inf, fov_half: float = math.inf,
             prune: bool = True, rounds: int = 1) -> Model:
    """The :data:`Model` of the built-in conditions: occlusion by ``inner`` / ``outer`` if
    given, a range if ``max_range`` is finite, a field of view if ``fov_half`` is."""
    rows = []
    occ = inner is not None or outer is not None
    if occ:
        rows.append((OCCLUSION, float(bool(prune)), float(int(rounds)), 0.0))
    if not math.isinf(max_range):
        rows.append((RANGE, float(max_range), 0.0, 0.0))
    if not math.isinf(fov_half):
        rows.append((FOV, float(fov_half), 0.0, 0.0))
    table = np.array(rows, dtype=np.float64).reshape(len(rows), ROW)
    return (table, _as_segments(inner), _as_segments(outer))


def _as_segments(s) -> np.ndarray:
    return _NO_SEGMENTS if s is None else np.ascontiguousarray(s, dtype=np.float64)


def _check_model(model) -> Model:
    table, inner, outer = model
    table = np.ascontiguousarray(table, dtype=np.float64)
    if table.ndim != 2 or table.shape[1] != ROW:
        raise ValueError(f"table: expected a float64 array (conditions, {ROW}), got "
                         f"{table.shape}")
    return table, inner, outer


def _is_directional(table) -> bool:
    return bool(np.isin(table[:, 0], DIRECTIONAL).any())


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
    """:func:`visloc.core.compiled.range.range_pair` on box tuples (through ``scratch``
    (4, 2, 2))."""
    _load(X, Y, scratch)
    range_pair(scratch[0], scratch[1], holds, rmax, nearest, scratch[2], scratch[3])
    return _results(scratch)


@njit(**JIT)
def _fov(X, Y, holds, a, b, nearest, scratch):
    """:func:`visloc.core.compiled.fov.fov_pair` on box tuples (``X`` the observer's box)."""
    _load(X, Y, scratch)
    fov_pair(scratch[0], scratch[1], holds, a, b, nearest, scratch[2], scratch[3])
    return _results(scratch)


@njit(**JIT)
def directional(kind):
    """Whether a condition of ``kind`` depends on who observes whom (it takes the
    observer's camera axis)."""
    return kind in DIRECTIONAL


@njit(**JIT)
def _zone(X, Y, holds, ax, half, r, nearest, scratch):
    """:data:`ZONE`: holds, the boxes unchanged; fails, the hull of the field of view's
    "fails" of ``half`` about the axis ``ax`` (none when ``half >= π``: the zone is all
    around) and the range's "fails" of ``r``."""
    if holds:
        return X, Y
    X1, Y1 = _range(X, Y, FALSE, r, nearest, scratch)
    if half < math.pi:
        a, b = cone_angles(ax[0], ax[1], half, FALSE, nearest)
        A, B = _fov(X, Y, FALSE, a, b, nearest, scratch)
        X1, Y1 = _hull(X1, A), _hull(Y1, B)
    return X1, Y1


@njit(**JIT)
def _ring(X, Y, holds, lo, hi, nearest, scratch):
    """``lo <= |x_1 − x_2| <= hi`` (:mod:`visloc.core.compiled.measured`) by the range
    kernels: holds,
    ``<= hi`` then ``>= lo``; fails, the hull of ``<= lo`` and ``>= hi``."""
    if holds:
        X1, Y1 = _range(X, Y, TRUE, hi, nearest, scratch)
        if lo > 0 and not _empty(X1):
            X1, Y1 = _range(X1, Y1, FALSE, lo, nearest, scratch)
        return X1, Y1
    X1, Y1 = _range(X, Y, FALSE, hi, nearest, scratch)
    if lo > 0:
        A, B = _range(X, Y, TRUE, lo, nearest, scratch)
        X1, Y1 = _hull(X1, A), _hull(Y1, B)
    return X1, Y1


@njit(**JIT)
def condition(kind, holds, X, Y, ax, table, c, rd, occ, nearest, scratch, stats, hints):
    """The one dispatch point: the kernel pair of ``kind`` (module docstring), ``X`` the
    observer's box, contracted to "holds" or "fails". Returns ``(X1, Y1, hints)``, both
    boxes canonical-empty when the pair is inconsistent with it."""
    if kind == OCCLUSION:
        inner, outer, inmax, outmax, gin, gout, use_index, ws_in, ws_out = occ
        prune = table[c, 1] != 0.0
        rounds = int(table[c, 2])
        if holds:
            return occlusion_pair(X, Y, TRUE, inner, inmax, gin[0], gin[1], gin[2], gin[3],
                                  gin[4], use_index, ws_in[0], ws_in[1], ws_in[2], prune,
                                  rounds, nearest, stats, hints)
        return occlusion_pair(X, Y, FALSE, outer, outmax, gout[0], gout[1], gout[2], gout[3],
                              gout[4], use_index, ws_out[0], ws_out[1], ws_out[2], prune,
                              rounds, nearest, stats, hints)
    if kind == RANGE:
        X1, Y1 = _range(X, Y, holds, table[c, 1], nearest, scratch)
        return X1, Y1, hints
    if kind == ZONE:
        X1, Y1 = _zone(X, Y, holds, ax, table[c, 1], table[c, 2], nearest, scratch)
        return X1, Y1, hints
    if kind == FOV:  # the observer's cone
        a, b = cone_angles(ax[0], ax[1], table[c, 1], holds, nearest)
    else:  # RING, BEARING: absent without a measurement (holds everywhere, never fails)
        if not measured(rd, c):
            return (X, Y, hints) if holds else (_EMPTY, _EMPTY, hints)
        if kind == RING:
            X1, Y1 = _ring(X, Y, holds, rd[c, 0], rd[c, 1], nearest, scratch)
            return X1, Y1, hints
        a, b = bearing_cone(ax[0], ax[1], rd[c, 0], rd[c, 1], holds, nearest)
    X1, Y1 = _fov(X, Y, holds, a, b, nearest, scratch)
    return X1, Y1, hints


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
def _selected(kind, which, cam):
    """Whether a call of ``which`` (all, symmetric, directional conditions) applies a
    condition of ``kind``; a directional one needs the camera axes (``cam``)."""
    if directional(kind):
        return cam and which != _SYMMETRIC
    return which != _DIRECTIONAL


@njit(**JIT)
def model_pair(X, Y, seen, which, table, cam, ax, rd, occ, nearest, scratch, stats, hints):
    """One pair (boxes as tuples ``(xlo, xhi, ylo, yhi)``), one reading of ``X``'s robot
    about ``Y``'s, the conditions of ``table`` that ``which`` selects (all, the symmetric
    ones, the directional ones): returns ``(X1, Y1, hints)`` (``hints``: see
    :func:`visloc.core.compiled.occlusion.occlusion_pair`, for the "not seen" contractions).

    ``cam``: whether the observer's camera axis ``ax`` ``(lo, hi)`` is given (without it a
    directional condition is not applied); ``rd`` ``(c, k)``: the pair's per-reading
    parameters of each condition; ``occ``: the map's data (:func:`_occlusion_data`);
    ``scratch`` ``(4, 2, 2)`` for the array kernels; ``stats`` (3,) counts the work."""
    nc = table.shape[0]
    if seen:  # every condition holds: each one's in turn
        X1, Y1 = X, Y
        for c in range(nc):
            kind = int(table[c, 0])
            if not _selected(kind, which, cam) or (kind != OCCLUSION and _empty(X1)):
                continue
            X1, Y1, _ = condition(kind, TRUE, X1, Y1, ax, table, c, rd, occ, nearest, scratch,
                                  stats, hints)
        return X1, Y1, hints
    # not seen: hull of the union of the conditions' "fails"; the cheap conditions first (the
    # table lists them last): when one keeps both boxes whole, so does the hull (every
    # contraction lies in the boxes)
    X1 = Y1 = _EMPTY
    for c in range(nc - 1, -1, -1):
        kind = int(table[c, 0])
        if not _selected(kind, which, cam):
            continue
        R1, R2, hints = condition(kind, FALSE, X, Y, ax, table, c, rd, occ, nearest, scratch,
                                  stats, hints)
        if kind != OCCLUSION and R1 == X and R2 == Y:
            return X, Y, hints
        X1, Y1 = _hull(X1, R1), _hull(Y1, R2)
    return X1, Y1, hints


@njit(**JIT)
def _has_directional(table):
    for c in range(table.shape[0]):
        if directional(int(table[c, 0])):
            return True
    return False


@njit(**JIT)
def model_both(X, Y, seen, back, table, cam, ax, ay, rd, rdb, occ, nearest, scratch, stats,
               hints):
    """:func:`model_pair` for a pair that may carry the reverse reading too (``back``: ``Y``'s
    robot about ``X``'s, -1 none; ``ay`` the camera axis of ``Y``'s robot, ``rdb`` its
    reading's per-reading parameters): both readings hold, the result is contained in both
    contractions; the symmetric conditions' work is shared when they agree (a symmetric
    per-reading condition, a range ring, takes the pair's ``rd``: both readings' in one)."""
    if not (cam and _has_directional(table)) or back < 0:
        return model_pair(X, Y, seen, _ALL, table, cam, ax, rd, occ, nearest, scratch, stats,
                          hints)
    if seen and back == 1:  # one pass of every condition, then the other's directional ones
        X1, Y1, hints = model_pair(X, Y, TRUE, _ALL, table, cam, ax, rd, occ, nearest,
                                   scratch, stats, hints)
        if not _empty(X1):
            Y1, X1, _ = model_pair(Y1, X1, TRUE, _DIRECTIONAL, table, cam, ay, rdb, occ,
                                   nearest, scratch, stats, hints)
        return X1, Y1, hints
    if not seen and back == 0:  # F = the symmetric conditions' "fails", once
        AX, AY, _ = model_pair(X, Y, FALSE, _DIRECTIONAL, table, cam, ax, rd, occ, nearest,
                               scratch, stats, hints)
        BY, BX, _ = model_pair(Y, X, FALSE, _DIRECTIONAL, table, cam, ay, rdb, occ, nearest,
                               scratch, stats, hints)
        if AX == X and AY == Y and BX == X and BY == Y:  # both cameras keep the boxes whole
            return X, Y, hints
        FX, FY, hints = model_pair(X, Y, FALSE, _SYMMETRIC, table, cam, ax, rd, occ, nearest,
                                   scratch, stats, hints)
        X1 = _meet(_hull(FX, AX), _hull(FX, BX))
        Y1 = _meet(_hull(FY, AY), _hull(FY, BY))
        if _empty(X1) or _empty(Y1):
            return _EMPTY, _EMPTY, hints
        return X1, Y1, hints
    # the readings differ: the one who sees proves the symmetric conditions (a clear line
    # of sight, within range), so the other's "not seen" can only be its directional
    # conditions': the seen contraction, then those "fails" (a subset of its full "fails")
    if seen:
        X1, Y1, hints = model_pair(X, Y, TRUE, _ALL, table, cam, ax, rd, occ, nearest,
                                   scratch, stats, hints)
        if _empty(X1):
            return X1, Y1, hints
        Y2, X2, _ = model_pair(Y1, X1, FALSE, _DIRECTIONAL, table, cam, ay, rdb, occ, nearest,
                               scratch, stats, hints)
    else:
        Y1, X1, hints = model_pair(Y, X, TRUE, _ALL, table, cam, ay, rdb, occ, nearest,
                                   scratch, stats, hints)
        if _empty(X1):
            return X1, Y1, hints
        X2, Y2, _ = model_pair(X1, Y1, FALSE, _DIRECTIONAL, table, cam, ax, rd, occ, nearest,
                               scratch, stats, hints)
    if _empty(X2) or _empty(Y2):
        return _EMPTY, _EMPTY, hints
    return X2, Y2, hints


@njit(**JIT)
def _occlusion_data(inner, outer, gin, gout, use_index):
    """The map's data of a chunk of pairs (:func:`condition`'s ``occ``): the segments, their
    scales, grids (``gin``, ``gout``: :meth:`visloc.core.compiled.index.Grid.args`; used with
    ``use_index``) and workspaces."""
    return (inner, outer, segment_scale(inner), segment_scale(outer), gin, gout, use_index,
            workspace(inner.shape[0]), workspace(outer.shape[0]))


@njit(**JIT)
def _pairs_chunk(lo, hi, boxes, I, J, sel, seen, back, table, heads, params, inner, outer,
                 gin, gout, use_index, nearest, R1, R2, stats, hints):
    """Pairs ``k = sel[q]``, ``q`` in ``lo..hi-1``, contracted from ``boxes[I[k]]``,
    ``boxes[J[k]]`` (read in place) into ``R1[q], R2[q]``, with one scratch for all.
    ``back`` ``(len(I),)`` the reverse readings (or empty), ``heads`` ``(n, 2)`` the robots'
    camera axes (or empty), ``params`` ``(len(I), c, k)`` the per-reading parameters (or
    empty); the map's segments and grids as in :func:`_occlusion_data`."""
    occ = _occlusion_data(inner, outer, gin, gout, use_index)
    scratch = np.empty((4, 2, 2))
    cam = heads.shape[0] > 0 and _has_directional(table)
    has_back = back.shape[0] > 0
    nc = table.shape[0]
    rd = np.full((nc, 2), np.nan)  # this pair's per-reading parameters (NaN: none), and
    rdb = np.full((nc, 2), np.nan)  # the reverse reading's
    kp = params.shape[2] if params.shape[0] > 0 else 0
    ax = ay = (math.nan, math.nan)
    for q in range(lo, hi):
        k = sel[q]
        i, j = I[k], J[k]
        X = (boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1])
        Y = (boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1])
        rev = back[k] if has_back else NO
        if cam:
            ax = (heads[i, 0], heads[i, 1])
            ay = (heads[j, 0], heads[j, 1])
        for c in range(nc if kp else 0):  # a symmetric condition's: the pair's, both ways
            rd[c, 0], rd[c, 1] = params[k, c, 0], params[k, c, 1]
            if not directional(int(table[c, 0])):
                rdb[c, 0], rdb[c, 1] = rd[c, 0], rd[c, 1]
            elif kp == 4:
                rdb[c, 0], rdb[c, 1] = params[k, c, 2], params[k, c, 3]
        h = (hints[k, 0], hints[k, 1]) if hints.shape[0] else (NO, NO)
        X1, Y1, h = model_both(X, Y, seen[k], rev, table, cam, ax, ay, rd, rdb, occ, nearest,
                               scratch, stats, h)
        if hints.shape[0]:
            hints[k, 0], hints[k, 1] = h
        R1[q, 0, 0], R1[q, 0, 1], R1[q, 1, 0], R1[q, 1, 1] = X1
        R2[q, 0, 0], R2[q, 0, 1], R2[q, 1, 0], R2[q, 1, 1] = Y1
    stats[0] += hi - lo


@njit(**JIT)
def _pairs_serial(boxes, I, J, sel, seen, back, table, heads, params, inner, outer, gin, gout,
                  use_index, nearest, hints):
    p = sel.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    stats = np.zeros((1, 3), np.int64)
    _pairs_chunk(np.int64(0), p, boxes, I, J, sel, seen, back, table, heads, params, inner,
                 outer, gin, gout, use_index, nearest, R1, R2, stats[0], hints)
    return R1, R2, stats


@njit(**_PAR_JIT)
def _pairs_parallel(boxes, I, J, sel, seen, back, table, heads, params, inner, outer, gin,
                    gout, use_index, nearest, hints, chunks):
    """:func:`_pairs_serial` with the pairs split into ``chunks`` taken by the threads (each
    pair depends on its own boxes only: the same results for any split)."""
    p = sel.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    stats = np.zeros((chunks, 3), np.int64)
    for c in prange(chunks):
        _pairs_chunk(c * p // chunks, (c + 1) * p // chunks, boxes, I, J, sel, seen, back,
                     table, heads, params, inner, outer, gin, gout, use_index, nearest, R1, R2,
                     stats[c], hints)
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


def _direction_args(fov, table, n: int, p: int) -> tuple:
    """``fov`` = ``None`` or ``(heads, back)`` checked: ``heads`` float64 ``(n, 2)``,
    ``back`` int8 ``(p,)`` or ``None``; none when the table has no directional condition."""
    if fov is None or not _is_directional(table):
        return _NO_HEADS, _NO_BACK
    heads, back = fov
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
    return heads, back


def _params_args(params, table, p: int) -> np.ndarray:
    if params is None:
        return _NO_PARAMS
    params = np.ascontiguousarray(params, dtype=np.float64)
    if params.ndim != 3 or params.shape[:2] != (p, table.shape[0]) or params.shape[2] not in (
            2, 4):
        raise ValueError(f"params: expected the per-reading parameters ({p}, "
                         f"{table.shape[0]}, 2 or 4), got {params.shape}")
    return params


def _segments(inner, outer, index: bool) -> tuple:
    return inner, outer, grid_for(inner).args(), grid_for(outer).args(), bool(index)


def _pairs(boxes, I, J, sel, seen, model, nearest, hints, index, parallel, fov=None,
           params=None):
    """Contract pairs ``sel`` (threads or not): ``(R1, R2)``, counted in :data:`STATS`."""
    t0 = time.perf_counter()
    table, inner, outer = _check_model(model)
    heads, back = _direction_args(fov, table, len(boxes), len(I))
    params = _params_args(params, table, len(I))
    segments = _segments(inner, outer, index)
    p = len(sel)
    if parallel is None:
        parallel = use_threads(p, PARALLEL_MIN)
    if parallel and p > 1:
        chunks = max(1, min(p // 16, 16 * get_num_threads()))
        before = set_parallel_chunksize(1)  # chunks handed out as threads free up
        try:
            R1, R2, stats = _pairs_parallel(boxes, I, J, sel, seen, back, table, heads, params,
                                            *segments, nearest, hints, chunks)
        finally:
            set_parallel_chunksize(before)
    else:
        R1, R2, stats = _pairs_serial(boxes, I, J, sel, seen, back, table, heads, params,
                                      *segments, nearest, hints)
    _count(stats.sum(axis=0), t0)
    return R1, R2


def _checked_hints(hints, p: int) -> np.ndarray:
    if hints is None:
        return _NO_HINTS
    if hints.shape != (p, 2) or hints.dtype != np.int64 or not hints.flags.c_contiguous:
        raise ValueError(f"hints: expected a C-contiguous int64 array of shape ({p}, 2)")
    return hints


def pair_results(boxes, I, J, sel, seen, model, nearest, *, hints=None, index: bool = True,
                 parallel: bool | None = None, fov=None, params=None):
    """Pairs ``k`` in ``sel`` contracted from ``boxes`` ``(n, 2, 2)`` (finite, C-contiguous
    float64; ``I``, ``J``, ``sel`` int64, ``seen`` bool) by their readings ``seen[k]`` under
    ``model`` (:data:`Model`): ``(R1, R2)``, ``R1[q]`` for robot ``I[sel[q]]`` and ``R2[q]``
    for ``J[sel[q]]``, canonical-empty pairs where inconsistent. ``hints``: int64
    ``(len(I), 2)``, -1 at first, kept by the caller from sweep to sweep (and step to step,
    for the same pairs), updated in place: the segment that hid each box of a pair whole,
    tried first next time (:func:`visloc.core.compiled.occlusion.occlusion_pair`; the same results,
    faster). ``fov``: ``(heads, back)`` for a directional model: ``heads`` ``(n, 2)`` every
    robot's camera axis interval, ``back`` ``(len(I),)`` int8 the reverse readings (robot
    ``J[k]`` about ``I[k]``; -1 none) or ``None``. ``params``: ``(len(I), c, k)`` the
    per-reading parameters of the table's conditions (NaN: none), or ``None``: ``[..., 0:2]``
    the ``(lo, hi)`` of robot ``I[k]``'s reading about ``J[k]`` (a symmetric condition's,
    a measured range, for both readings of the pair), ``[..., 2:4]`` (when ``k = 4``) those
    of ``J[k]``'s reading about ``I[k]`` (a directional condition's, a measured bearing)."""
    return _pairs(boxes, I, J, sel, seen, model, nearest, _checked_hints(hints, len(I)),
                  index, parallel, fov, params)


def sweep(boxes, I, J, sel, seen, model, nearest, *, to_i=None, to_j=None, hints=None,
          index: bool = True, parallel: bool | None = None, fov=None, params=None):
    """One sweep of the fixpoint update: :func:`pair_results`, then every robot's box
    intersected with its pairs' results. Returns ``(new, R1, R2)``: the new boxes and the
    results. ``to_i``, ``to_j`` (bool per pair, default all): whether a result is applied
    to ``I[k]`` / ``J[k]``; ``params``: as in :func:`pair_results`.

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
    R1, R2 = pair_results(boxes, I, J, sel, seen, model, nearest, hints=hints, index=index,
                          parallel=parallel, fov=fov, params=params)
    return scatter(boxes, I, J, sel, to_i, to_j, R1, R2), R1, R2


def contract_pairs(B1, B2, seen, model, nearest, *, index: bool = True,
                   parallel: bool | None = None, fov=None, params=None):
    """Every pair ``k`` contracted from its own boxes ``(B1[k], B2[k])`` by its reading
    ``seen[k]`` under ``model`` (:data:`Model`); returns ``(R1, R2)``, canonical-empty pairs
    where inconsistent.

    ``index``: candidate segments from the segment sets' grids (built once per array), else
    from a scan (the same results); ``parallel``: threads for the batch (default: when it
    has at least :data:`PARALLEL_MIN` pairs and a core is free,
    :func:`visloc.core.compiled.threads.use_threads`; the same results either way). ``fov``:
    ``(h1, h2, back)`` for a directional model: ``h1``, ``h2`` ``(p, 2)`` the camera axes of
    the robots of ``B1`` (the observers) and ``B2`` (``None`` when ``back`` is), ``back``
    ``(p,)`` the readings of ``B2``'s robots about ``B1``'s or ``None``. ``params``: the
    per-reading parameters ``(p, c, k)``, or ``None``."""
    p = len(B1)
    boxes = np.concatenate([np.asarray(B1, dtype=np.float64), np.asarray(B2, dtype=np.float64)])
    I = np.arange(p, dtype=np.int64)
    spec = None
    if fov is not None:
        h1, h2, back = fov
        h1 = np.asarray(h1, dtype=np.float64).reshape(p, 2)
        h2 = np.full((p, 2), np.nan) if h2 is None else np.asarray(h2, np.float64).reshape(p, 2)
        spec = (np.concatenate([h1, h2]), back)
    return _pairs(boxes, I, I + p, I, np.ascontiguousarray(seen, dtype=np.bool_), model,
                  nearest, _NO_HINTS, index, parallel, spec, params)


def _count(tot, t0: float) -> None:
    STATS["pairs"] += int(tot[0])
    STATS["kept"] += int(tot[1])
    STATS["rows"] += int(tot[2])
    STATS["seconds"] += time.perf_counter() - t0


@njit(**JIT)
def _paper_pass(boxes, predicted, I, J, seen, table, heads, inner, outer, gin, gout, use_index,
                nearest, frozen, events, stats):
    occ = _occlusion_data(inner, outer, gin, gout, use_index)
    scratch = np.empty((4, 2, 2))
    cam = heads.shape[0] > 0 and _has_directional(table)
    none = np.full((table.shape[0], 2), np.nan)  # no per-reading parameters
    ax = (math.nan, math.nan)
    ne = 0
    for k in range(I.shape[0]):
        i, j = I[k], J[k]
        if frozen[i] or frozen[j]:
            continue
        X = (boxes[i, 0, 0], boxes[i, 0, 1], boxes[i, 1, 0], boxes[i, 1, 1])
        Y = (boxes[j, 0, 0], boxes[j, 0, 1], boxes[j, 1, 0], boxes[j, 1, 1])
        if cam:
            ax = (heads[i, 0], heads[i, 1])
        X1, Y1, _ = model_pair(X, Y, seen[k], _ALL, table, cam, ax, none, occ, nearest,
                               scratch, stats, (NO, NO))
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


def paper_pass(boxes, predicted, I, J, seen, model, nearest, frozen, events, *,
               index: bool = True, heads=None):
    """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])`` (robot
    ``I[k]``'s reading about ``J[k]``) under ``model`` (:data:`Model`), in place.

    A box emptied is reset to ``predicted`` and frozen (it takes no further part in this
    pass), and ``events[e] = (k, robot)`` is recorded. Returns the number of events.
    ``heads``: ``(n, 2)`` every robot's camera axis, for a directional model (no reverse
    readings here).
    """
    t0 = time.perf_counter()
    stats = np.zeros(3, np.int64)
    table, inner, outer = _check_model(model)
    h, _ = _direction_args(None if heads is None else (heads, None), table, len(boxes), len(I))
    ne = _paper_pass(boxes, predicted, I, J, seen, table, h, *_segments(inner, outer, index),
                     nearest, frozen, events, stats)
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
    from visloc.core.compiled.rounding import rounds_to_nearest

    box = np.array([[[0.0, 1.0], [0.0, 1.0]]] * 2)
    seg = np.array([[[2.0, -1.0], [2.0, 5.0]]])
    nearest = rounds_to_nearest()
    model = model_of(seg, seg, max_range=2.0)
    for seen in (True, False):
        contract_pairs(box, box + 3.0, np.array([seen, seen]), model, nearest, parallel=True)
    boxes = np.concatenate([box, box + 3.0])
    I, J = np.array([0, 1]), np.array([2, 3])
    for par in (False, True):
        sweep(boxes, I, J, np.array([0, 1]), np.array([True, False]), model_of(seg, seg),
              nearest, parallel=par)
