"""Outlier-tolerant combination of pair contractions: the q-relaxed intersection.

Robot ``r`` takes part in ``N`` applied readings at a step; each gives a box ``B_k`` (the pair
contraction of ``r``'s box by that reading). If at most ``q`` of those readings are wrong
(and the team-mates' boxes contain their truths), the true position lies in at least
``N − q`` of the ``B_k``. :func:`relaxed_intersection` returns, for each robot and axis, the
hull of the points covered by at least ``N − q`` of the projected intervals: a sound outer box
of ``{x : #{k : x ∈ B_k} >= N − q}`` (the projection of a point covered by ``m`` boxes is
covered by ``m`` intervals). ``q = 0`` is the plain intersection ``∩ B_k``.

No arithmetic is done (the bounds are selected among the inputs), so nothing needs rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.rounding import INF, JIT

__all__ = ["relaxed_intersection", "warm_up"]


@njit(**JIT)
def _lowest(ls, us, m):
    """The smallest ``x`` covered by at least ``m`` of the closed intervals ``[ls, us]``
    (both sorted ascending, ``m >= 1``), or ``INF`` if none is."""
    n = ls.shape[0]
    ends = 0  # intervals with u < x
    t = 0
    while t < n:
        x = ls[t]
        while t + 1 < n and ls[t + 1] == x:
            t += 1
        while ends < n and us[ends] < x:
            ends += 1
        if (t + 1) - ends >= m:
            return x
        t += 1
    return INF


@njit(**JIT)
def _highest(ls, us, m):
    """The largest ``x`` covered by at least ``m`` of ``[ls, us]`` (sorted), or ``-INF``."""
    n = us.shape[0]
    starts = 0  # intervals with l > x, counted from the top
    t = n - 1
    while t >= 0:
        x = us[t]
        while t - 1 >= 0 and us[t - 1] == x:
            t -= 1
        while starts < n and ls[n - 1 - starts] > x:
            starts += 1
        if (n - t) - starts >= m:
            return x
        t -= 1
    return -INF


@njit(**JIT)
def _relaxed(boxes, order, first, need, out):
    """``out[r]``: per-axis hull of the points covered by ``need[r]`` of robot ``r``'s boxes
    ``boxes[order[first[r]:first[r + 1]]]``; untouched where ``need[r] <= 0``."""
    n = out.shape[0]
    for r in range(n):
        m = need[r]
        if m <= 0:
            continue
        a, b = first[r], first[r + 1]
        # only non-empty boxes cover anything
        live = np.empty(b - a, np.int64)
        c = 0
        for t in range(a, b):
            k = order[t]
            if boxes[k, 0, 0] <= boxes[k, 0, 1] and boxes[k, 1, 0] <= boxes[k, 1, 1]:
                live[c] = k
                c += 1
        if c < m:
            out[r, 0, 0], out[r, 0, 1], out[r, 1, 0], out[r, 1, 1] = INF, -INF, INF, -INF
            continue
        ls = np.empty(c)
        us = np.empty(c)
        for ax in range(2):
            for t in range(c):
                ls[t] = boxes[live[t], ax, 0]
                us[t] = boxes[live[t], ax, 1]
            ls.sort()
            us.sort()
            out[r, ax, 0] = _lowest(ls, us, m)
            out[r, ax, 1] = _highest(ls, us, m)


def relaxed_intersection(boxes: np.ndarray, owner: np.ndarray, n: int, q) -> np.ndarray:
    """For robots ``0..n-1``: the per-axis hull of the points covered by at least ``N_r − q_r``
    of the boxes ``boxes[owner == r]`` (``N_r`` of them, empty ones included in ``N_r``).

    ``q``: an int or an ``(n,)`` array. A robot with ``N_r − q_r <= 0`` (no readings, or no
    more than it tolerates wrong) gets the whole plane ``(-inf, inf)^2``; one with no point
    covered often enough gets the canonical empty box. Returns ``(n, 2, 2)``.
    """
    boxes = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 2, 2)
    owner = np.asarray(owner, dtype=np.int64)
    counts = np.bincount(owner, minlength=n)[:n]
    need = counts - np.broadcast_to(np.asarray(q, dtype=np.int64), (n,))
    order = np.argsort(owner, kind="stable").astype(np.int64)
    first = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    out = np.empty((n, 2, 2))
    out[:, :, 0] = -INF
    out[:, :, 1] = INF
    _relaxed(boxes, order, first, np.ascontiguousarray(need), out)
    return out


def warm_up() -> None:
    """Compile (or load from the disk cache) :func:`relaxed_intersection`'s kernel."""
    relaxed_intersection(np.array([[[0.0, 1.0], [0.0, 1.0]]] * 2), np.array([0, 0]), 1, 1)
