"""The fixpoint update, compiled: sweeps of the model over the pairs, to a fixpoint.

One sweep (the same floats as :func:`visloc.estimate.update.fixpoint` with ``outliers=0``,
which it replaces for built-in separators and priors)::

    [x_i] ∩= C_i([x_i], [x_j])   for the active pairs (i, j), all from the same boxes
    [x_i]  = P([x_i])            for the boxes that moved (the prior: region, free space)

A box emptied is reset to its predicted box and *frozen* (it takes no further part; the
caller reports it); the pairs of the robots that moved by more than ``tol`` are active in
the next sweep. Sweeps repeat until none is active or ``max_sweeps`` is reached.

The pair contractions are :func:`visloc.core.kernels.pair_results` (threads for large
batches); everything else of a sweep is one compiled call (:func:`_finish`), so that a
step costs a few calls per sweep, whatever the team size.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core import kernels
from visloc.core.freespace import free_one
from visloc.core.kernels import scatter
from visloc.core.rounding import INF, JIT

__all__ = ["PriorForm", "fixpoint", "contract_prior", "NO_PRIOR"]

#: A prior in compiled form: ``(region, verts, starts, bbox)``: the region box ``(2, 2)``
#: (``±inf``: none) and the free-space rings packed by :func:`visloc.core.freespace.pack`
#: (no ring: no free-space prior). The region is applied first.
PriorForm = tuple

NO_PRIOR: PriorForm = (np.array([[-INF, INF], [-INF, INF]]), np.zeros((0, 2)),
                       np.zeros(1, dtype=np.int64), np.zeros((0, 4)))

#: Causes of a dead robot, in the records :func:`fixpoint` returns.
BY_PAIR, BY_PRIOR, NO_PAIR = 0, 1, 2


@njit(**JIT)
def _is_empty(b):
    return not (b[0, 0] <= b[0, 1] and b[1, 0] <= b[1, 1])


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
def _finish(boxes, predicted, I, J, sel, to_i, to_j, R1, R2, frozen, tol, region, verts,
            starts, bbox, nearest, dead):
    """The rest of a sweep after the pair contractions ``R1, R2`` of pairs ``sel``: the
    intersection per robot, the prior on the boxes that moved, the dead robots (reset to
    ``predicted``, frozen; one record ``(robot, pair, cause)`` each in ``dead``), and the
    pairs active in the next sweep. Returns ``(new, next_sel, any_active, n_dead)``."""
    n = boxes.shape[0]
    new = scatter(boxes, I, J, sel, to_i, to_j, R1, R2)
    by_prior = np.zeros(n, np.bool_)
    has_prior = bbox.shape[0] > 0 or not (region[0, 0] == -INF and region[0, 1] == INF
                                          and region[1, 0] == -INF and region[1, 1] == INF)
    out = np.empty((2, 2))
    if has_prior:
        for r in range(n):
            moved = (new[r, 0, 0] != boxes[r, 0, 0] or new[r, 0, 1] != boxes[r, 0, 1]
                     or new[r, 1, 0] != boxes[r, 1, 0] or new[r, 1, 1] != boxes[r, 1, 1])
            if moved and not _is_empty(new[r]):
                _prior(new[r], region, verts, starts, bbox, nearest, out)
                new[r] = out
                by_prior[r] = _is_empty(out)
    nd = 0
    for r in range(n):
        if not _is_empty(new[r]):
            continue
        # blame: the first applied result for r that is empty, else the first one
        first, bad = -1, -1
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
        dead[nd, 0] = r
        if by_prior[r]:
            dead[nd, 1], dead[nd, 2] = -1, BY_PRIOR
        elif first < 0:
            dead[nd, 1], dead[nd, 2] = -1, NO_PAIR
        else:
            dead[nd, 1], dead[nd, 2] = bad if bad >= 0 else first, BY_PAIR
        nd += 1
        new[r] = predicted[r]
        frozen[r] = True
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
    return new, keep[:count], any_active, nd


def fixpoint(boxes, I, J, seen, to_i, to_j, program_args: tuple, prior: PriorForm, *,
             tol: float, max_sweeps: int, nearest: bool, hints=None, index: bool = True,
             parallel: bool | None = None, fov=None):
    """Contract finite ``boxes`` ``(n, 2, 2)`` by readings ``seen[k]`` of pairs
    ``(I[k], J[k])`` (results applied to ``I[k]`` where ``to_i[k]``, to ``J[k]`` where
    ``to_j[k]``) to a fixpoint, the prior applied to every box that moved in a sweep.

    ``program_args``: :meth:`visloc.core.separators.Program.args`; ``prior``: a
    :data:`PriorForm` (:data:`NO_PRIOR`: none); ``hints``, ``fov``: as in
    :func:`visloc.core.kernels.pair_results`. Returns ``(boxes, sweeps, dead)``: ``dead`` ``(d, 3)``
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
    while active and sweeps < max_sweeps:
        sweeps += 1
        if len(sel) == 0:
            break
        R1, R2 = kernels.pair_results(boxes, I, J, sel, seen, *program_args, nearest,
                                      hints=hints, index=index, parallel=parallel, fov=fov)
        boxes, sel, active, nd = _finish(boxes, predicted, I, J, sel, to_i, to_j, R1, R2,
                                         frozen, tol, region, verts, starts, bbox, nearest,
                                         dead)
        if nd:
            records.append(dead[:nd].copy())
    out = np.concatenate(records) if records else np.zeros((0, 3), dtype=np.int64)
    return boxes, sweeps, out
