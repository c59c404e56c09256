"""Outlier-tolerant combination of pair contractions: the q-relaxed intersection.

Robot ``r`` takes part in ``N`` applied readings at a step; each gives a box ``B_k`` (the pair
contraction of ``r``'s box by that reading). If at most ``q`` of those readings are wrong
(and the team-mates' boxes contain their truths), the true position lies in at least
``N − q`` of the ``B_k``. :func:`relaxed_intersection` returns, for each robot and axis, the
hull of the points covered by at least ``N − q`` of the projected intervals: a sound outer box
of ``{x : #{k : x ∈ B_k} >= N − q}`` (the projection of a point covered by ``m`` boxes is
covered by ``m`` intervals). ``q = 0`` is the plain intersection ``∩ B_k``.

:func:`relaxed_hull` (what the estimator uses) is tighter: the exact hull of the planar set
``S_m = {x ∈ R^2 : #{k : x ∈ B_k} >= m}``, ``m = N − q``, which holds the truth (at most
``q`` boxes miss it) and lies inside the per-axis box of :func:`relaxed_intersection`. The
kernels, and why the hull's sides are found among the boxes' endpoints, are in
:mod:`visloc.core.compiled.relaxed` (the compiled fixpoint calls them directly). On the
built-in maps
the two give the same boxes: one robot's contractions mostly cut single sides of its box.
"""

from __future__ import annotations

import numpy as np

from visloc.core.compiled.relaxed import exact_hull, per_axis_hull
from visloc.core.compiled.rounding import INF
from visloc.core.interval import intersect, is_empty

__all__ = ["relaxed_intersection", "relaxed_hull", "combine", "warm_up"]


def _check_q(q) -> np.ndarray:
    """``q``, the numbers of wrong readings tolerated (an int or an integer array), as an
    int64 array; a ``ValueError`` naming the value unless every one is an integer >= 0."""
    arr = np.asarray(q)
    what = "q: expected an integer >= 0 (or an integer array of them), got"
    if isinstance(q, bool) or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{what} {q!r}")
    if np.any(arr < 0):
        raise ValueError(f"{what} {int(arr[arr < 0].flat[0])}")
    return arr.astype(np.int64)


def _prepare(boxes, owner, n: int, q) -> tuple[np.ndarray, ...]:
    """The kernels' inputs: boxes, the order grouping them by owner, each owner's first
    index, the coverage needed ``N_r − q_r``, and the output (the whole plane)."""
    q = _check_q(q)
    boxes = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 2, 2)
    owner = np.asarray(owner, dtype=np.int64)
    counts = np.bincount(owner, minlength=n)[:n]
    need = counts - np.broadcast_to(q, (n,))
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

    ``q``: an int >= 0 or an ``(n,)`` integer array of them (else a ``ValueError``). A robot
    with ``N_r − q_r <= 0`` gets the whole plane ``(-inf, inf)^2``; one with no point covered
    often enough gets the canonical empty box. Returns ``(n, 2, 2)``.
    """
    boxes, order, first, need, out = _prepare(boxes, owner, n, q)
    exact_hull(boxes, order, first, need, out)
    return out


def relaxed_intersection(boxes: np.ndarray, owner: np.ndarray, n: int, q) -> np.ndarray:
    """For robots ``0..n-1``: the per-axis hull of the points covered by at least ``N_r − q_r``
    of the boxes ``boxes[owner == r]`` (``N_r`` of them, empty ones included in ``N_r``).

    ``q``: an int >= 0 or an ``(n,)`` integer array of them (else a ``ValueError``). A robot
    with ``N_r − q_r <= 0`` (no readings, or no more than it tolerates wrong) gets the whole
    plane ``(-inf, inf)^2``; one with no point covered often enough gets the canonical empty
    box. Returns ``(n, 2, 2)``.
    """
    boxes, order, first, need, out = _prepare(boxes, owner, n, q)
    per_axis_hull(boxes, order, first, need, out)
    return out


def combine(boxes: np.ndarray, results: np.ndarray, owner: np.ndarray, q) -> np.ndarray:
    """Each box ``boxes[r]`` ``(n, 2, 2)`` combined with its pair contractions
    ``results[owner == r]`` as one sweep of the tolerant fixpoint does
    (:func:`visloc.estimate.update.contract_to_fixpoint`): the results are clipped to the
    box, the empty
    ones (readings proven wrong) are set aside, and the box becomes the exact hull of its
    points covered by all but ``q_r`` of the others (:func:`relaxed_hull`); it is empty when
    none of its points is covered by all but ``q_r`` of all of them, the empty ones counted.
    Holds the truth if the box does and at most ``q_r`` of its results miss it.
    ``q``: an int or an ``(n,)`` array. Returns ``(n, 2, 2)``.
    """
    n = len(boxes)
    owner = np.asarray(owner, dtype=np.int64)
    mine = intersect(results, boxes[owner])  # what each result leaves of the box
    # a result holding the whole box covers every point of it: leaving it out of both hulls
    # and of N (need N - q) gives the same set inside the box, faster
    cuts = np.any(mine != boxes[owner], axis=(1, 2))
    mine, owner = mine[cuts], owner[cuts]
    bad = is_empty(mine)
    out = intersect(boxes, relaxed_hull(mine[~bad], owner[~bad], n, q))
    out[is_empty(relaxed_hull(mine, owner, n, q))] = [[INF, -INF], [INF, -INF]]
    return out


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels of :func:`relaxed_hull` and of the
    history detector's companion boxes, the ones the estimator uses
    (:func:`relaxed_intersection` compiles on its first call)."""
    b = np.array([[[0.0, 1.0], [0.0, 1.0]]] * 2)
    relaxed_hull(b, np.array([0, 0]), 1, 1)
    from visloc.core.compiled.sweeps import combine_latest

    one = np.zeros(1, np.int64)
    combine_latest(b, b, np.zeros(2, np.bool_), one, one + 1, b[:1], b[:1], 1)
