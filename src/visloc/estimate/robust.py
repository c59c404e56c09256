"""Outlier-tolerant combination of pair contractions: the q-relaxed intersection.

Robot ``r`` takes part in ``N`` applied readings at a step; each gives a box ``B_k`` (the pair
contraction of ``r``'s box by that reading). If at most ``q`` of those readings are wrong
(and the team-mates' boxes contain their truths), the true position lies in at least
``N − q`` of the ``B_k``. :func:`relaxed_intersection` returns, for each robot and axis, the
hull of the points covered by at least ``N − q`` of the projected intervals: a sound outer box
of ``{x : #{k : x ∈ B_k} >= N − q}`` (the projection of a point covered by ``m`` boxes is
covered by ``m`` intervals). ``q = 0`` is the plain intersection ``∩ B_k``.

:func:`relaxed_hull` (what the estimator uses) is tighter: the exact hull of the planar set
``S_m = {x ∈ R^2 : #{k : x ∈ B_k} >= m}``, ``m = N − q``. Its lowest ``x`` is attained at a
left endpoint of some ``B_k`` (slide a lowest point of ``S_m`` left: it stays in the boxes
that hold it until it reaches the largest of their left ends), so it is the first left
endpoint ``x0`` at which the boxes whose ``x``-interval holds ``x0`` have ``m`` ``y``-intervals
sharing a point (then that point is in ``S_m``); likewise for the three other sides. ``S_m``
holds the truth (at most ``q`` boxes miss it), so its hull does; and a point of ``S_m``
projects, on each axis, to a point covered by ``m`` intervals, so the hull lies inside the
per-axis box of :func:`relaxed_intersection`. (On the built-in maps the two give the same
boxes: one robot's contractions mostly cut single sides of its box.) ``O(N^2 log N)`` per
robot.

No arithmetic is done (the bounds are selected among the inputs), so nothing needs rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.rounding import INF, JIT

__all__ = ["relaxed_intersection", "relaxed_hull", "warm_up"]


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
def _live(boxes, order, a, b):
    """The non-empty boxes among ``boxes[order[a:b]]`` (only they cover anything): their
    indices ``live[:c]``, and ``c``."""
    live = np.empty(b - a, np.int64)
    c = 0
    for t in range(a, b):
        k = order[t]
        if boxes[k, 0, 0] <= boxes[k, 0, 1] and boxes[k, 1, 0] <= boxes[k, 1, 1]:
            live[c] = k
            c += 1
    return live, c


@njit(**JIT)
def _relaxed(boxes, order, first, need, out):
    """``out[r]``: per-axis hull of the points covered by ``need[r]`` of robot ``r``'s boxes
    ``boxes[order[first[r]:first[r + 1]]]``; untouched where ``need[r] <= 0``."""
    n = out.shape[0]
    for r in range(n):
        m = need[r]
        if m <= 0:
            continue
        live, c = _live(boxes, order, first[r], first[r + 1])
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


@njit(**JIT)
def _depth_at(boxes, live, c, ax, x, m, ls, us):
    """Whether ``m`` of the boxes ``live[:c]`` whose ``ax``-interval holds ``x`` share a
    point on the other axis (``ls``, ``us``: scratch of length ``c``)."""
    o = 1 - ax
    k = 0
    for t in range(c):
        b = live[t]
        if boxes[b, ax, 0] <= x <= boxes[b, ax, 1]:
            ls[k] = boxes[b, o, 0]
            us[k] = boxes[b, o, 1]
            k += 1
    if k < m:
        return False
    a, u = np.sort(ls[:k]), np.sort(us[:k])
    return _lowest(a, u, m) < INF


@njit(**JIT)
def _hull2d(boxes, order, first, need, out):
    """``out[r]``: the exact hull of the points covered by ``need[r]`` of robot ``r``'s boxes
    (module docstring); the canonical empty box if there are none; untouched where
    ``need[r] <= 0``."""
    n = out.shape[0]
    for r in range(n):
        m = need[r]
        if m <= 0:
            continue
        live, c = _live(boxes, order, first[r], first[r + 1])
        out[r, 0, 0], out[r, 0, 1], out[r, 1, 0], out[r, 1, 1] = INF, -INF, INF, -INF
        if c < m:
            continue
        ls = np.empty(c)
        us = np.empty(c)
        cand = np.empty(c)
        found = np.zeros(4, np.bool_)
        for ax in range(2):
            for side in range(2):
                for t in range(c):
                    cand[t] = boxes[live[t], ax, side]
                cs = np.sort(cand)
                for t in range(c):  # lower side: ascending left ends; upper: descending
                    x = cs[t] if side == 0 else cs[c - 1 - t]
                    if _depth_at(boxes, live, c, ax, x, m, ls, us):
                        out[r, ax, side] = x
                        found[2 * ax + side] = True
                        break
        if not found.all():  # S_m is empty (then no side is found)
            out[r, 0, 0], out[r, 0, 1], out[r, 1, 0], out[r, 1, 1] = INF, -INF, INF, -INF


def _prepare(boxes, owner, n: int, q) -> tuple[np.ndarray, ...]:
    """The kernels' inputs: boxes, the order grouping them by owner, each owner's first
    index, the coverage needed ``N_r − q_r``, and the output (the whole plane)."""
    boxes = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 2, 2)
    owner = np.asarray(owner, dtype=np.int64)
    counts = np.bincount(owner, minlength=n)[:n]
    need = counts - np.broadcast_to(np.asarray(q, dtype=np.int64), (n,))
    order = np.argsort(owner, kind="stable").astype(np.int64)
    first = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    out = np.empty((n, 2, 2))
    out[:, :, 0] = -INF
    out[:, :, 1] = INF
    return boxes, order, first, np.ascontiguousarray(need), out


def relaxed_hull(boxes: np.ndarray, owner: np.ndarray, n: int, q) -> np.ndarray:
    """For robots ``0..n-1``: the exact hull of the points of the plane covered by at least
    ``N_r − q_r`` of the boxes ``boxes[owner == r]`` (``N_r`` of them, empty ones included
    in ``N_r``; they cover nothing). Contains the truth if at most ``q_r`` of the boxes miss
    it; inside :func:`relaxed_intersection`'s box (module docstring).

    ``q``: an int or an ``(n,)`` array. A robot with ``N_r − q_r <= 0`` gets the whole plane
    ``(-inf, inf)^2``; one with no point covered often enough gets the canonical empty box.
    Returns ``(n, 2, 2)``.
    """
    boxes, order, first, need, out = _prepare(boxes, owner, n, q)
    _hull2d(boxes, order, first, need, out)
    return out


def relaxed_intersection(boxes: np.ndarray, owner: np.ndarray, n: int, q) -> np.ndarray:
    """For robots ``0..n-1``: the per-axis hull of the points covered by at least ``N_r − q_r``
    of the boxes ``boxes[owner == r]`` (``N_r`` of them, empty ones included in ``N_r``).

    ``q``: an int or an ``(n,)`` array. A robot with ``N_r − q_r <= 0`` (no readings, or no
    more than it tolerates wrong) gets the whole plane ``(-inf, inf)^2``; one with no point
    covered often enough gets the canonical empty box. Returns ``(n, 2, 2)``.
    """
    boxes, order, first, need, out = _prepare(boxes, owner, n, q)
    _relaxed(boxes, order, first, need, out)
    return out


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernel of :func:`relaxed_hull`, the one the
    estimator uses (:func:`relaxed_intersection` compiles on its first call)."""
    b = np.array([[[0.0, 1.0], [0.0, 1.0]]] * 2)
    relaxed_hull(b, np.array([0, 0]), 1, 1)
