"""The fixpoint update, compiled: sweeps of the model over the pairs, to a fixpoint.

One sweep (the same floats as the NumPy loop of :func:`visloc.estimate.update.contract_to_fixpoint`,
which it replaces for built-in separators and priors)::

    [x_i] ∩= C_i([x_i], [x_j])   for the active pairs (i, j), all from the same boxes
    [x_i]  = P([x_i])            for the boxes that moved (the prior: region, free space)

or, with ``q`` tolerated wrong readings per robot, ``[x_i] ∩= hull{x : x in all but q of the
latest C_i([x_i], [x_j])}`` (:mod:`visloc.core.compiled.relaxed`).

A box emptied is reset to its predicted box and *frozen* (it takes no further part; the
caller reports it); the pairs of the robots that moved by more than ``tol`` are active in
the next sweep. Sweeps repeat until none is active or ``max_sweeps`` is reached.

The pair contractions are :func:`visloc.core.compiled.kernels.pair_results` (threads for large
batches); everything else of a sweep is one compiled call (:func:`_finish`), so that a
step costs a few calls per sweep, whatever the team size.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled import kernels
from visloc.core.compiled.freespace import free_one
from visloc.core.compiled.kernels import scatter
from visloc.core.compiled.relaxed import exact_hull_one
from visloc.core.compiled.rounding import INF, JIT, NO

__all__ = ["PriorForm", "run_sweeps", "contract_prior", "NO_PRIOR"]

#: A prior in compiled form: ``(region, edges, index, bbox)``: the region box ``(2, 2)``
#: (``±inf``: none) and the free-space polygons packed by
#: :func:`visloc.core.compiled.freespace.pack`
#: (no polygon, ``bbox`` empty: no free-space prior). The region is applied first.
PriorForm = tuple

NO_PRIOR: PriorForm = (np.array([[-INF, INF], [-INF, INF]]), np.zeros((0, 4)),
                       np.zeros(3, dtype=np.int64), np.zeros((0, 4)))

#: Causes of a dead robot, in the records :func:`run_sweeps` returns.
BY_PAIR, BY_PRIOR, NO_PAIR = 0, 1, 2


@njit(**JIT)
def _is_empty(b):
    return not (b[0, 0] <= b[0, 1] and b[1, 0] <= b[1, 1])


@njit(**JIT)
def _is_empty_row(h):
    """Whether ``(x_lo, x_hi, y_lo, y_hi)`` is empty."""
    return not (h[0] <= h[1] and h[2] <= h[3])


@njit(**JIT)
def _prior(box, region, verts, starts, bbox, nearest, out):
    """``out`` = the prior of the (non-empty) ``box``: region, then free space (canonical
    empty when emptied)."""
    for a in range(2):
        out[a, 0] = max(box[a, 0], region[a, 0])
        out[a, 1] = min(box[a, 1], region[a, 1])
    if _is_empty(out):
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF
        return
    if bbox.shape[0] == 0:
        return
    tmp = out.copy()
    free_one(tmp, verts, starts, bbox, nearest, out)


@njit(**JIT)
def _prior_all(boxes, region, verts, starts, bbox, nearest):
    out = np.empty_like(boxes)
    for k in range(boxes.shape[0]):
        if _is_empty(boxes[k]):
            out[k] = boxes[k]
        else:
            _prior(boxes[k], region, verts, starts, bbox, nearest, out[k])
    return out


def contract_prior(boxes: np.ndarray, prior: PriorForm, nearest: bool) -> np.ndarray:
    """Every box ``(p, 2, 2)`` (finite or empty) contracted by the prior in compiled form:
    the same floats as the prior's ``contract`` (an emptied box comes out canonical)."""
    return _prior_all(np.ascontiguousarray(boxes, dtype=np.float64), *prior, nearest)


@njit(**JIT)
def _prior_moved(new, boxes, region, verts, starts, bbox, nearest):
    """The prior on every box of ``new`` that moved from ``boxes`` (in place); returns the
    mask of the boxes it emptied."""
    n = boxes.shape[0]
    by_prior = np.zeros(n, np.bool_)
    has_prior = bbox.shape[0] > 0 or not (region[0, 0] == -INF and region[0, 1] == INF
                                          and region[1, 0] == -INF and region[1, 1] == INF)
    if not has_prior:
        return by_prior
    out = np.empty((2, 2))
    for r in range(n):
        moved = (new[r, 0, 0] != boxes[r, 0, 0] or new[r, 0, 1] != boxes[r, 0, 1]
                 or new[r, 1, 0] != boxes[r, 1, 0] or new[r, 1, 1] != boxes[r, 1, 1])
        if moved and not _is_empty(new[r]):
            _prior(new[r], region, verts, starts, bbox, nearest, out)
            new[r] = out
            by_prior[r] = _is_empty(out)
    return by_prior


@njit(**JIT)
def _kill(new, predicted, frozen, dead, nd, r, first, bad, by_prior):
    """Robot ``r`` is dead: its box back to ``predicted[r]``, frozen, and its record
    ``(robot, pair, cause)`` at ``dead[nd]``: its first applied pair whose result is empty
    (``bad``), else its first one (``first``), else none."""
    new[r] = predicted[r]
    frozen[r] = True
    dead[nd, 0] = r
    if by_prior:
        dead[nd, 1], dead[nd, 2] = -1, BY_PRIOR
    elif first < 0:
        dead[nd, 1], dead[nd, 2] = -1, NO_PAIR
    else:
        dead[nd, 1], dead[nd, 2] = bad if bad >= 0 else first, BY_PAIR


@njit(**JIT)
def _next(new, boxes, frozen, tol, I, J):
    """The pairs active in the next sweep (a robot moved by more than ``tol``, neither
    frozen), and whether any pair has a robot that moved."""
    n = boxes.shape[0]
    changed = np.zeros(n, np.bool_)
    for r in range(n):
        if frozen[r]:
            continue
        for a in range(2):
            for b in range(2):
                if abs(new[r, a, b] - boxes[r, a, b]) > tol:
                    changed[r] = True
    count = 0
    any_active = False
    keep = np.empty(I.shape[0], np.int64)
    for k in range(I.shape[0]):
        if changed[I[k]] or changed[J[k]]:
            any_active = True
            if not (frozen[I[k]] or frozen[J[k]]):
                keep[count] = k
                count += 1
    return keep[:count], any_active


@njit(**JIT)
def _finish(boxes, predicted, I, J, sel, to_i, to_j, R1, R2, frozen, tol, region, verts,
            starts, bbox, nearest, dead):
    """The rest of a sweep after the pair contractions ``R1, R2`` of pairs ``sel``: the
    intersection per robot, the prior on the boxes that moved, the dead robots (reset to
    ``predicted``, frozen; one record ``(robot, pair, cause)`` each in ``dead``), and the
    pairs active in the next sweep. Returns ``(new, next_sel, any_active, n_dead)``."""
    n = boxes.shape[0]
    new = scatter(boxes, I, J, sel, to_i, to_j, R1, R2)
    by_prior = _prior_moved(new, boxes, region, verts, starts, bbox, nearest)
    nd = np.int64(0)  # int64 values, not literals (visloc.core.compiled.rounding.TRUE)
    for r in range(n):
        if not _is_empty(new[r]):
            continue
        # blame: the first applied result for r that is empty, else the first one
        first, bad = NO, NO
        for side in range(2):
            for q in range(sel.shape[0]):
                k = sel[q]
                if side == 0 and to_i[k] and I[k] == r:
                    R = R1[q]
                elif side == 1 and to_j[k] and J[k] == r:
                    R = R2[q]
                else:
                    continue
                if first < 0:
                    first = k
                if bad < 0 and _is_empty(R):
                    bad = k
        _kill(new, predicted, frozen, dead, nd, r, first, bad, by_prior[r])
        nd += 1
    keep, any_active = _next(new, boxes, frozen, tol, I, J)
    return new, keep, any_active, nd


@njit(**JIT)
def _relax_one(x, r, C1, C2, own_k, own_side, first, q, cut, live):
    """Robot ``r``'s box ``x`` ``(2, 2)``, in place, combined with its latest results
    (``C1[own_k[t]]`` if ``own_side[t] == 0``, else ``C2[own_k[t]]``, ``first[r] <= t <
    first[r + 1]``) tolerating ``q`` of them: the exact hull of the points of ``x`` covered
    by all but ``q`` of those that meet it (:func:`visloc.core.compiled.relaxed.exact_hull_one`), or
    empty when no point of it is covered by all but ``q`` of all of them. ``cut``, ``live``:
    scratch of at least the robot's number of results.

    Cost: a result that holds all of ``x`` covers every point of it, so only the ``K``
    results that cut ``x`` go to the hull, needing ``m − f`` of them (``f`` whole ones):
    ``O(K^2 log K)``, ``K`` mostly 0 to 3."""
    x0, x1, y0, y1 = x[0, 0], x[0, 1], x[1, 0], x[1, 1]
    N = first[r + 1] - first[r]
    whole = 0  # results holding all of the box
    K = 0      # results cutting it (clipped to it, in cut[:K])
    for t in range(first[r], first[r + 1]):
        k = own_k[t]
        R = C1[k] if own_side[t] == 0 else C2[k]
        a0, a1 = max(R[0, 0], x0), min(R[0, 1], x1)
        b0, b1 = max(R[1, 0], y0), min(R[1, 1], y1)
        if not (a0 <= a1 and b0 <= b1):
            continue  # proven wrong (or a box): set aside
        if a0 == x0 and a1 == x1 and b0 == y0 and b1 == y1:
            whole += 1
            continue
        cut[K, 0, 0], cut[K, 0, 1], cut[K, 1, 0], cut[K, 1, 1] = a0, a1, b0, b1
        K += 1
    m = whole + K - q  # coverage needed among the results that meet the box
    if m > whole:
        h = exact_hull_one(cut, live, K, m - whole)
        x[0, 0], x[0, 1], x[1, 0], x[1, 1] = h[0], h[1], h[2], h[3]
    mall = N - q  # more than q readings must go for the rest to agree (set aside ones
    # counted): checked when some were set aside (else it is the hull above)
    if (mall > m and mall > whole and not _is_empty(x)
            and _is_empty_row(exact_hull_one(cut, live, K, mall - whole))):
        x[0, 0], x[0, 1], x[1, 0], x[1, 1] = INF, -INF, INF, -INF


@njit(**JIT)
def _finish_relaxed(boxes, predicted, I, J, sel, R1, R2, C1, C2, own_k, own_side, first,
                    q, frozen, tol, region, verts, starts, bbox, nearest, dead):
    """:func:`_finish` with ``q[r]`` tolerated wrong readings per robot: the latest result
    of every pair is kept (``C1``, ``C2``, updated here from ``R1, R2``), and robot ``r``'s
    box ``[x_r]`` becomes the exact hull of the points of ``[x_r]`` covered by all but
    ``q[r]`` of its latest results that meet ``[x_r]`` (:func:`visloc.core.compiled.relaxed.
    exact_hull_one`), or empty when no point of it is covered by all but ``q[r]`` of all of
    them. Its results are ``C1[own_k[t]]`` (``own_side[t] == 0``) or ``C2[own_k[t]]``,
    ``first[r] <= t < first[r + 1]`` (:func:`_relax_one`). The same floats as the NumPy
    loop of :func:`visloc.estimate.update.contract_to_fixpoint`."""
    n = boxes.shape[0]
    for t in range(sel.shape[0]):
        C1[sel[t]] = R1[t]
        C2[sel[t]] = R2[t]
    new = boxes.copy()
    cut = np.empty((max(first[n], 1), 2, 2))
    live = np.arange(max(first[n], 1))
    for r in range(n):
        if not frozen[r]:
            _relax_one(new[r], r, C1, C2, own_k, own_side, first, q[r], cut, live)
    by_prior = _prior_moved(new, boxes, region, verts, starts, bbox, nearest)
    nd = np.int64(0)
    for r in range(n):
        if not _is_empty(new[r]):
            continue
        fst, bad = NO, NO
        for t in range(first[r], first[r + 1]):
            k = own_k[t]
            if fst < 0:
                fst = k
            R = C1[k] if own_side[t] == 0 else C2[k]
            if bad < 0 and _is_empty(R):
                bad = k
        _kill(new, predicted, frozen, dead, nd, r, fst, bad, by_prior[r])
        nd += 1
    keep, any_active = _next(new, boxes, frozen, tol, I, J)
    return new, keep, any_active, nd


def _owners(I, J, to_i, to_j, n):
    """Every applied result grouped by the robot it goes to, in the order of the NumPy loop
    (a robot's results as ``I``, then as ``J``, each in pair order): ``(own_k, own_side,
    first)`` (:func:`_group`)."""
    return _group(I, J, np.ascontiguousarray(to_i, dtype=np.bool_),
                  np.ascontiguousarray(to_j, dtype=np.bool_), n)


@njit(**JIT)
def _group(I, J, to_i, to_j, n):
    """:func:`_owners`, by a counting sort."""
    counts = np.zeros(n + 1, np.int64)
    for k in range(I.shape[0]):
        if to_i[k]:
            counts[I[k] + 1] += 1
        if to_j[k]:
            counts[J[k] + 1] += 1
    first = np.cumsum(counts)
    fill = first[:n].copy()
    own_k = np.empty(first[n], np.int64)
    own_side = np.empty(first[n], np.int64)
    for side in range(2):  # a robot's results as I, then as J, each in pair order
        for k in range(I.shape[0]):
            if not (to_i[k] if side == 0 else to_j[k]):
                continue
            r = I[k] if side == 0 else J[k]
            own_k[fill[r]] = k
            own_side[fill[r]] = side
            fill[r] += 1
    return own_k, own_side, first


def combine_latest(start, boxes, skip, I, J, C1, C2, q):
    """Boxes combined with pair results all at once, tolerating ``q`` of them per robot (an
    int or ``(n,)``), as one tolerant sweep combines them (:func:`_relax_one`): each robot's
    start box ``start[r] ∩ boxes[r]`` (``boxes[r]`` where that is empty, or where
    ``skip[r]``) with the results ``C1[k]`` (``I[k] = r``) and ``C2[k]`` (``J[k] = r``) of
    the pairs with neither robot in ``skip``. Holds a robot's truth if its start box does
    and at most ``q[r]`` of its results miss it (the history detector's companion boxes,
    :meth:`visloc.estimate.team.Team._history`). Returns ``(out, blame)``: ``out`` ``(n, 2,
    2)`` (emptied rows: the canonical empty box); ``blame[r]``, for an emptied robot, the
    first of its pairs (as ``I``, then as ``J``, each in pair order) whose result misses its
    start box, else its first pair; ``-1`` for the others."""
    n = len(boxes)
    q = (np.full(n, q, dtype=np.int64) if np.ndim(q) == 0
         else np.ascontiguousarray(np.broadcast_to(np.asarray(q, dtype=np.int64), (n,))))
    return _combine_latest(np.ascontiguousarray(start, dtype=np.float64),
                           np.ascontiguousarray(boxes, dtype=np.float64),
                           np.ascontiguousarray(skip, dtype=np.bool_),
                           np.ascontiguousarray(I, dtype=np.int64),
                           np.ascontiguousarray(J, dtype=np.int64),
                           np.ascontiguousarray(C1, dtype=np.float64),
                           np.ascontiguousarray(C2, dtype=np.float64), q)


@njit(**JIT)
def _combine_latest(start, boxes, skip, I, J, C1, C2, q):
    """:func:`combine_latest`, compiled."""
    n = boxes.shape[0]
    use = np.empty(I.shape[0], np.bool_)
    for k in range(I.shape[0]):
        use[k] = not (skip[I[k]] or skip[J[k]])
    own_k, own_side, first = _group(I, J, use, use, n)
    out = np.empty_like(boxes)
    blame = np.full(n, -1, np.int64)
    cut = np.empty((max(first[n], 1), 2, 2))
    live = np.arange(max(first[n], 1))
    for r in range(n):
        for ax in range(2):
            out[r, ax, 0] = max(start[r, ax, 0], boxes[r, ax, 0])
            out[r, ax, 1] = min(start[r, ax, 1], boxes[r, ax, 1])
        if skip[r] or _is_empty(out[r]):
            out[r] = boxes[r]
        if skip[r]:
            continue
        x = out[r].copy()
        _relax_one(out[r], r, C1, C2, own_k, own_side, first, q[r], cut, live)
        if not _is_empty(out[r]):
            continue
        out[r, 0, 0], out[r, 0, 1], out[r, 1, 0], out[r, 1, 1] = INF, -INF, INF, -INF
        for t in range(first[r], first[r + 1]):
            k = own_k[t]
            R = C1[k] if own_side[t] == 0 else C2[k]
            if (max(R[0, 0], x[0, 0]) > min(R[0, 1], x[0, 1])
                    or max(R[1, 0], x[1, 0]) > min(R[1, 1], x[1, 1])):
                blame[r] = k
                break
        if blame[r] < 0:
            blame[r] = own_k[first[r]]
    return out, blame


def run_sweeps(boxes, I, J, seen, to_i, to_j, program_args: tuple, prior: PriorForm, *,
             tol: float, max_sweeps: int, nearest: bool, hints=None, index: bool = True,
             parallel: bool | None = None, fov=None, outliers=None, latest=None, params=None):
    """Contract finite ``boxes`` ``(n, 2, 2)`` by readings ``seen[k]`` of pairs
    ``(I[k], J[k])`` (results applied to ``I[k]`` where ``to_i[k]``, to ``J[k]`` where
    ``to_j[k]``) to a fixpoint, the prior applied to every box that moved in a sweep.

    ``program_args``: :meth:`visloc.core.separators.Compiled.args`; ``prior``: a
    :data:`PriorForm` (:data:`NO_PRIOR`: none); ``hints``, ``fov``, ``params`` (the
    per-reading parameters of each pair, e.g. a measured bearing and range): as in
    :func:`visloc.core.compiled.kernels.pair_results`. ``outliers``: ``q`` (an int or one per robot;
    ``None`` or 0: the intersection): each robot's box is combined from its pairs' latest
    results by the q-relaxed hull (:func:`_finish_relaxed`; the guarantee is stated in
    :func:`visloc.estimate.update.contract_to_fixpoint`); ``latest``: ``(C1, C2)``, two
    float64 arrays
    ``(p, 2, 2)`` that receive these latest results (relaxed mode only; a pair never contracted:
    its boxes). Returns ``(boxes, sweeps, dead)``: ``dead`` ``(d, 3)``
    int64 records ``(robot, pair, cause)`` in the order found (sweep by sweep, robots in
    increasing order), ``cause`` :data:`BY_PAIR` (``pair``: the first applied pair whose
    result for the robot is empty, else its first applied pair), :data:`BY_PRIOR` or
    :data:`NO_PAIR` (``pair`` -1).
    """
    n = len(boxes)
    predicted = np.ascontiguousarray(boxes, dtype=np.float64)
    boxes = predicted
    I = np.ascontiguousarray(I, dtype=np.int64)
    J = np.ascontiguousarray(J, dtype=np.int64)
    seen = np.ascontiguousarray(seen, dtype=np.bool_)
    to_i = np.ascontiguousarray(to_i, dtype=np.bool_)
    to_j = np.ascontiguousarray(to_j, dtype=np.bool_)
    region, verts, starts, bbox = prior
    frozen = np.zeros(n, dtype=np.bool_)
    dead = np.zeros((n, 3), dtype=np.int64)
    records = []
    sel = np.arange(len(I), dtype=np.int64)
    active = len(I) > 0
    sweeps = 0
    q = None if outliers is None else np.broadcast_to(
        np.asarray(outliers, dtype=np.int64), (n,))
    relaxed = q is not None and bool(np.any(q > 0))
    if relaxed:  # the latest result of every pair (a pair not yet contracted: its boxes)
        q = np.ascontiguousarray(q)
        if latest is None:
            C1, C2 = boxes[I], boxes[J]
        else:
            C1, C2 = latest
            C1[:], C2[:] = boxes[I], boxes[J]
        own_k, own_side, first = _owners(I, J, to_i, to_j, n)
    while active and sweeps < max_sweeps:
        sweeps += 1
        if len(sel) == 0:
            break
        R1, R2 = kernels.pair_results(boxes, I, J, sel, seen, *program_args, nearest,
                                      hints=hints, index=index, parallel=parallel, fov=fov,
                                      params=params)
        if relaxed:
            boxes, sel, active, nd = _finish_relaxed(
                boxes, predicted, I, J, sel, R1, R2, C1, C2, own_k, own_side, first, q,
                frozen, tol, region, verts, starts, bbox, nearest, dead)
        else:
            boxes, sel, active, nd = _finish(boxes, predicted, I, J, sel, to_i, to_j, R1,
                                             R2, frozen, tol, region, verts, starts, bbox,
                                             nearest, dead)
        if nd:
            records.append(dead[:nd].copy())
    out = np.concatenate(records) if records else np.zeros((0, 3), dtype=np.int64)
    return boxes, sweeps, out
