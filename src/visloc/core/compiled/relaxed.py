"""The q-relaxed intersection of boxes, compiled: the points covered by all but ``q`` of them.

For boxes ``B_1..B_N`` (a robot's pair contractions at a step) and ``m = N − q``, the set
``S_m = {x ∈ R^2 : #{k : x ∈ B_k} >= m}`` holds every point missed by at most ``q`` boxes.
:func:`per_axis_hull` gives a per-axis outer box of it (a point covered by ``m`` boxes projects to
a point covered by ``m`` intervals); :func:`exact_hull_one` / :func:`exact_hull` its exact hull: its
lowest ``x`` is a left endpoint of some ``B_k`` (slide a lowest point of ``S_m`` left: it
stays in the boxes that hold it until it reaches the largest of their left ends), the first
one ``x0`` at which the boxes whose ``x``-interval holds ``x0`` have ``m`` ``y``-intervals
sharing a point; likewise for the other three sides. ``O(N^2 log N)`` per robot.

No arithmetic is done (bounds are selected among the inputs), so nothing needs rounding.
The public forms are in :mod:`visloc.estimate.robust`; :mod:`visloc.core.compiled.sweeps` calls
these kernels inside the compiled sweep.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import INF, JIT

__all__ = ["per_axis_hull", "exact_hull", "exact_hull_one"]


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
def per_axis_hull(boxes, order, first, need, out):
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
def exact_hull_one(boxes, live, c, m):
    """The exact hull of the points covered by ``m >= 1`` of the boxes ``live[:c]``
    (module docstring), as ``(x_lo, x_hi, y_lo, y_hi)``; the canonical empty box if none is."""
    lo_hi = np.array([INF, -INF, INF, -INF])
    if c < m:
        return lo_hi
    ls = np.empty(c)
    us = np.empty(c)
    cand = np.empty(c)
    for ax in range(2):
        for side in range(2):
            for t in range(c):
                cand[t] = boxes[live[t], ax, side]
            cs = np.sort(cand)
            found = False
            for t in range(c):  # lower side: ascending left ends; upper: descending
                x = cs[t] if side == 0 else cs[c - 1 - t]
                if _depth_at(boxes, live, c, ax, x, m, ls, us):
                    lo_hi[2 * ax + side] = x
                    found = True
                    break
            if not found:  # S_m is empty (then no side is found)
                return np.array([INF, -INF, INF, -INF])
    return lo_hi


@njit(**JIT)
def exact_hull(boxes, order, first, need, out):
    """``out[r]``: the exact hull of the points covered by ``need[r]`` of robot ``r``'s boxes
    (module docstring); the canonical empty box if there are none; untouched where
    ``need[r] <= 0``."""
    n = out.shape[0]
    for r in range(n):
        m = need[r]
        if m <= 0:
            continue
        live, c = _live(boxes, order, first[r], first[r + 1])
        h = exact_hull_one(boxes, live, c, m)
        out[r, 0, 0], out[r, 0, 1], out[r, 1, 0], out[r, 1, 1] = h[0], h[1], h[2], h[3]
