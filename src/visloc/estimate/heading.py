"""Heading as state (DESIGN.md §10): no compass, each robot's heading an interval of the
estimate, turned by its measured turn and contracted by what its camera sees.

Without a compass a robot's heading is ``[θ]``, an interval propagated by the turn of each
step, ``[θ_k] = [θ_(k-1)] + [Δθ_k]`` (``[Δθ]`` the turn measured by odometry, e.g. the
integrated angular velocity, with its error bound). A detection of subject ``s`` by robot
``i`` proves that the direction of ``x_s − x_i`` lies in the camera's cone about its axis
(``θ_i + mount + [-α, α]``), or, with a measured bearing, in ``θ_i + mount + [β]``; so

    θ_i ∈ Φ([x_s] − [x_i]) − mount − [c]

with ``Φ(D)`` the angular hull of the directions of the box ``D`` (outward-rounded; no
information when ``D`` holds the origin) and ``[c]`` the bearing interval ``[-α, α]`` or
``[β]``. :func:`contract_headings` intersects each robot's ``[θ]`` with these intervals
over its "seen" readings (modulo 2π), tolerating ``q`` wrong readings per robot (the
q-relaxed intersection: the hull of the headings consistent with all but ``q`` of them).
The contracted heading then gives the next step's camera axis and its direction interval
(:class:`HeadingState`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import JIT, add_dn, add_up, rounds_to_nearest

__all__ = ["HeadingState", "contract_headings", "angular_hull"]

_TWO_PI = 2.0 * math.pi
#: Padding (radians) of every computed angle: atan2 and the sums are within a few ulps of
#: angles below 8 rad (ulp 8.9e-16); 1e-14 covers them.
_PAD = 1e-14


@njit(**JIT)
def _hull_of_box(xlo, xhi, ylo, yhi):
    """The angular hull ``(a, b)`` of the directions of the box (``b - a < π``), padded
    outward; ``(-inf, inf)`` when the box holds the origin."""
    if xlo <= 0.0 <= xhi and ylo <= 0.0 <= yhi:
        return -math.inf, math.inf
    ref = math.atan2(0.5 * (ylo + yhi), 0.5 * (xlo + xhi))
    lo, hi = math.inf, -math.inf
    for x in (xlo, xhi):
        for y in (ylo, yhi):
            d = math.atan2(y, x) - ref
            if d > math.pi:
                d -= _TWO_PI
            elif d < -math.pi:
                d += _TWO_PI
            lo, hi = min(lo, d), max(hi, d)
    return ref + lo - _PAD, ref + hi + _PAD


def angular_hull(d: np.ndarray) -> np.ndarray:
    """The angular hulls ``(p, 2)`` of boxes ``d`` ``(p, 2, 2)`` of vectors (``±inf``: the
    box holds the origin), outward-rounded.

    Examples
    --------
    >>> angular_hull(np.array([[[1.0, 2.0], [0.5, 1.0]]])).round(4)  # atan2(0.5, 2), π/4
    array([[0.245 , 0.7854]])
    """
    d = np.asarray(d, dtype=np.float64).reshape(-1, 2, 2)
    out = np.empty((len(d), 2))
    for k in range(len(d)):  # not a hot path: the kernel below uses _hull_of_box
        out[k] = _hull_of_box(d[k, 0, 0], d[k, 0, 1], d[k, 1, 0], d[k, 1, 1])
    return out


@njit(**JIT)
def _turns_of(k):
    """``k`` turns, ``k fl(2π)``, and how far that may be from ``2πk``: ``fl(2π)`` is
    2.4e-16 from 2π and the product rounds (plus :data:`_PAD`)."""
    return k * _TWO_PI, _PAD + abs(k) * 4.5e-16


@njit(**JIT)
def _in_frame(lo, hi, clo, chi):
    """``[clo, chi]`` shifted by a multiple of 2π to lie nearest ``[lo, hi]`` (their centres
    within π), intersected with it: ``(a, b)``, ``a > b`` when they do not meet; the whole
    ``[lo, hi]`` when the two cover the circle together (no information)."""
    if (hi - lo) + (chi - clo) >= _TWO_PI:
        return lo, hi
    k = math.floor(((0.5 * (lo + hi)) - (0.5 * (clo + chi))) / _TWO_PI + 0.5)
    shift, pad = _turns_of(k)
    a = max(lo, clo + shift - pad)
    b = min(hi, chi + shift + pad)
    return a, b


@njit(**JIT)
def _contract(H, boxes, I, S, clo, chi, mount, q, nearest, out, dead):
    n = H.shape[0]
    m = I.shape[0]
    a = np.empty(m)
    b = np.empty(m)
    for i in range(n):
        out[i, 0], out[i, 1] = H[i, 0], H[i, 1]
        dead[i] = False
        c = 0
        for r in range(m):
            if I[r] != i:
                continue
            s = S[r]
            dxlo = add_dn(boxes[s, 0, 0], -boxes[i, 0, 1], nearest)
            dxhi = add_up(boxes[s, 0, 1], -boxes[i, 0, 0], nearest)
            dylo = add_dn(boxes[s, 1, 0], -boxes[i, 1, 1], nearest)
            dyhi = add_up(boxes[s, 1, 1], -boxes[i, 1, 0], nearest)
            flo, fhi = _hull_of_box(dxlo, dxhi, dylo, dyhi)
            if math.isinf(flo):
                a[c], b[c] = H[i, 0], H[i, 1]  # no information: holds everywhere
            else:  # θ ∈ Φ − mount − [c]
                lo = add_dn(add_dn(flo, -mount, nearest), -chi[r], nearest) - _PAD
                hi = add_up(add_up(fhi, -mount, nearest), -clo[r], nearest) + _PAD
                a[c], b[c] = _in_frame(H[i, 0], H[i, 1], lo, hi)
            c += 1
        if c <= q:
            continue
        need = c - q  # a heading consistent with at least c - q readings
        lo, hi = math.inf, -math.inf
        for u in range(c):
            if a[u] > b[u]:
                continue
            for end in (a[u], b[u]):
                k = 0
                for v in range(c):
                    if a[v] <= end <= b[v]:
                        k += 1
                if k >= need:
                    lo, hi = min(lo, end), max(hi, end)
        if lo > hi:
            dead[i] = True
        else:
            out[i, 0], out[i, 1] = lo, hi


def contract_headings(headings: np.ndarray, boxes: np.ndarray, observers: np.ndarray,
                      subjects: np.ndarray, cones: np.ndarray, mount: float = 0.0,
                      outliers: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The headings ``(n, 2)`` contracted by "seen" readings: reading ``r`` is observer
    ``observers[r]`` (a robot) seeing ``subjects[r]`` (an index into ``boxes`` ``(s, 2, 2)``)
    with the subject's direction in ``θ + mount + cones[r]`` (``(p, 2)`` radians: the field
    of view's ``[-α, α]`` or a measured bearing). ``outliers`` ``q``: up to ``q`` of a
    robot's readings may be wrong (q-relaxed intersection). Returns the headings and
    ``(n,)`` bool, the robots whose readings no heading of their interval satisfies (left
    as they were: an inconsistency).

    Examples
    --------
    A robot at the origin sees a landmark at (1, 1) dead ahead (bearing 0 ± 0.1 rad): its
    heading, unknown within [0, π/2], is π/4 ± 0.1.

    >>> boxes = np.array([[[0.0, 0.0], [0.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]]])
    >>> th, dead = contract_headings(np.array([[0.0, math.pi / 2]]), boxes, np.array([0]),
    ...                              np.array([1]), np.array([[-0.1, 0.1]]))
    >>> th.round(4), dead
    (array([[0.6854, 0.8854]]), array([False]))
    """
    H = np.ascontiguousarray(headings, dtype=np.float64)
    B = np.ascontiguousarray(boxes, dtype=np.float64)
    I = np.ascontiguousarray(observers, dtype=np.int64)
    S = np.ascontiguousarray(subjects, dtype=np.int64)
    C = np.ascontiguousarray(cones, dtype=np.float64).reshape(-1, 2)
    if H.ndim != 2 or H.shape[1] != 2 or not np.all(H[:, 0] <= H[:, 1]):
        raise ValueError(f"headings: expected intervals (n, 2) with lo <= hi, got {H.shape}")
    if not (len(I) == len(S) == len(C)):
        raise ValueError("observers, subjects, cones: one entry per reading")
    if len(I) and (I.min() < 0 or I.max() >= len(H) or S.min() < 0 or S.max() >= len(B)):
        raise ValueError("observers, subjects: indices out of range")
    out, dead = np.empty_like(H), np.zeros(len(H), dtype=np.bool_)
    _contract(H, B, I, S, np.ascontiguousarray(C[:, 0]), np.ascontiguousarray(C[:, 1]),
              float(mount), int(outliers), rounds_to_nearest(), out, dead)
    return out, dead


class HeadingState:
    """The robots' headings as intervals of the estimate (module docstring).

    ``initial`` ``(n, 2)``: the headings at step 0; ``margin`` (radians): how far the
    heading may leave the hull of its values at a step's ends within the step (the step's
    direction interval is that hull ± ``margin``). :meth:`predict` turns them by a step's
    measured turns ``(n, 2)`` and returns the step's direction intervals (for
    :meth:`visloc.estimate.team.Team.predict`, whose ``heading_error`` should be 0: the
    margin is added here) and the camera axes at its end; :meth:`contract` narrows them
    with the step's "seen" readings.

    Examples
    --------
    >>> hs = HeadingState(np.array([[0.0, 0.1]]), margin=0.01)
    >>> th, axes = hs.predict(np.array([[0.2, 0.3]]))
    >>> th.round(3), axes.round(3)
    (array([[-0.01,  0.41]]), array([[0.2, 0.4]]))
    """

    def __init__(self, initial: np.ndarray, margin: float = 0.0) -> None:
        H = np.array(initial, dtype=np.float64)
        if H.ndim != 2 or H.shape[1] != 2 or not np.all(np.isfinite(H)) \
                or not np.all(H[:, 0] <= H[:, 1]):
            raise ValueError(f"initial: expected finite intervals (n, 2), lo <= hi, got "
                             f"{np.asarray(initial).tolist()!r}")
        if not (margin >= 0 and math.isfinite(margin)):
            raise ValueError(f"margin: expected a finite angle >= 0 radians, got {margin!r}")
        self.headings = H
        self.margin = float(margin)
        self.resets = 0  #: robot-steps whose heading was re-initialised (an inconsistency)

    def predict(self, turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Turn by ``turns`` ``(n, 2)`` ``[lo, hi]``: the step's direction intervals (the hull
        of the headings before and after, ± margin) and the new headings (the axes)."""
        T = np.asarray(turns, dtype=np.float64)
        if T.shape != self.headings.shape or not np.all(T[:, 0] <= T[:, 1]):
            raise ValueError(f"turns: expected intervals {self.headings.shape}, lo <= hi, "
                             f"got {T.shape}")
        before = self.headings
        after = np.empty_like(before)
        _turn(before, np.ascontiguousarray(T), rounds_to_nearest(), after)
        self.headings = after
        step = np.stack([np.minimum(before[:, 0], after[:, 0]) - self.margin - _PAD,
                         np.maximum(before[:, 1], after[:, 1]) + self.margin + _PAD], axis=-1)
        return step, after.copy()

    def contract(self, boxes, observers, subjects, cones, mount: float = 0.0,
                 outliers: int = 0) -> np.ndarray:
        """:func:`contract_headings` of the current headings; a robot whose readings no
        heading satisfies gets the whole circle about its interval (counted in
        :attr:`resets`). Returns the ``(n,)`` bool of those robots."""
        H, dead = contract_headings(self.headings, boxes, observers, subjects, cones, mount,
                                    outliers)
        if dead.any():
            H[dead, 1] = H[dead, 0] + _TWO_PI
            self.resets += int(dead.sum())
        self.headings = H
        return dead


@njit(**JIT)
def _turn(H, T, nearest, out):
    """``out = H + T`` outward, kept at most one turn wide (all around) and shifted by a
    multiple of 2π so that ``lo`` lies in about ``[-π, π)`` (the shift widened by its
    rounding error)."""
    for i in range(H.shape[0]):
        lo = add_dn(H[i, 0], T[i, 0], nearest)
        hi = add_up(H[i, 1], T[i, 1], nearest)
        if hi - lo >= _TWO_PI:
            hi = lo + _TWO_PI
        k = math.floor(lo / _TWO_PI + 0.5)
        if k != 0:
            shift, pad = _turns_of(k)
            lo, hi = lo - shift - pad, hi - shift + pad
        out[i, 0], out[i, 1] = lo, hi
