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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visloc.core.occlusion import occlusion_pair, segment_scale
from visloc.core.range import range_pair
from visloc.core.rounding import INF, JIT

__all__ = ["model_pair", "contract_pairs", "paper_pass"]


@njit(**JIT)
def _empty(B):
    return not (B[0, 0] <= B[0, 1] and B[1, 0] <= B[1, 1])


@njit(**JIT)
def model_pair(X, Y, seen, occ, inner, outer, inmax, outmax, keep_in, keep_out, rmax, prune,
               rounds, nearest, X1, Y1):
    """One pair, one reading, every condition of the program, into ``X1, Y1``."""
    has_range = not math.isinf(rmax)
    if seen:
        X1[:, :] = X
        Y1[:, :] = Y
        if occ:
            A = X1.copy()
            B = Y1.copy()
            occlusion_pair(A, B, True, inner, inmax, keep_in, prune, rounds, nearest, X1, Y1)
        if has_range and not _empty(X1):
            A = X1.copy()
            B = Y1.copy()
            range_pair(A, B, True, rmax, nearest, X1, Y1)
        return
    # not seen: hull of the union of the conditions' "fails"
    X1[0, 0], X1[0, 1], X1[1, 0], X1[1, 1] = INF, -INF, INF, -INF
    Y1[:, :] = X1
    if occ:
        occlusion_pair(X, Y, False, outer, outmax, keep_out, prune, rounds, nearest, X1, Y1)
    if has_range:
        R1 = np.empty((2, 2))
        R2 = np.empty((2, 2))
        range_pair(X, Y, False, rmax, nearest, R1, R2)
        if not _empty(R1):
            if _empty(X1):
                X1[:, :] = R1
                Y1[:, :] = R2
            else:
                for ax in range(2):
                    X1[ax, 0] = min(X1[ax, 0], R1[ax, 0])
                    X1[ax, 1] = max(X1[ax, 1], R1[ax, 1])
                    Y1[ax, 0] = min(Y1[ax, 0], R2[ax, 0])
                    Y1[ax, 1] = max(Y1[ax, 1], R2[ax, 1])


@njit(**JIT)
def contract_pairs(B1, B2, seen, occ, inner, outer, rmax, prune, rounds, nearest):
    """Every pair ``k`` contracted from its own boxes ``(B1[k], B2[k])`` by its reading
    ``seen[k]``; returns ``(R1, R2)``, canonical-empty pairs where inconsistent."""
    p = B1.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    keep_in = np.empty(inner.shape[0], np.bool_)
    keep_out = np.empty(outer.shape[0], np.bool_)
    inmax = segment_scale(inner)
    outmax = segment_scale(outer)
    for k in range(p):
        model_pair(B1[k], B2[k], seen[k], occ, inner, outer, inmax, outmax, keep_in, keep_out,
                   rmax, prune, rounds, nearest, R1[k], R2[k])
    return R1, R2


@njit(**JIT)
def paper_pass(boxes, predicted, I, J, seen, occ, inner, outer, rmax, prune, rounds, nearest,
               frozen, events):
    """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])``, in place.

    A box emptied is reset to ``predicted`` and frozen (it takes no further part in this
    pass), and ``events[e] = (k, robot)`` is recorded. Returns the number of events.
    """
    keep_in = np.empty(inner.shape[0], np.bool_)
    keep_out = np.empty(outer.shape[0], np.bool_)
    inmax = segment_scale(inner)
    outmax = segment_scale(outer)
    X1 = np.empty((2, 2))
    Y1 = np.empty((2, 2))
    ne = 0
    for k in range(I.shape[0]):
        i, j = I[k], J[k]
        if frozen[i] or frozen[j]:
            continue
        model_pair(boxes[i].copy(), boxes[j].copy(), seen[k], occ, inner, outer, inmax, outmax,
                   keep_in, keep_out, rmax, prune, rounds, nearest, X1, Y1)
        dead = _empty(X1) or _empty(Y1)
        for r, box in ((i, X1), (j, Y1)):
            if dead:
                events[ne, 0], events[ne, 1] = k, r
                ne += 1
                frozen[r] = True
                boxes[r] = predicted[r]
            else:
                boxes[r] = box
    return ne
