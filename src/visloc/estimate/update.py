"""Update schedules: how the pair contractions of one step are ordered and repeated.

- :func:`fixpoint` (default): all pairs are contracted at once from the same boxes by the
  model (one compiled call per sweep for built-in separators), the results are combined
  per robot (intersected, or q-relaxed-intersected with ``outliers=q``:
  :func:`visloc.estimate.robust.relaxed_intersection`), and sweeps repeat over the pairs
  whose boxes changed until no bound moves by more than ``tol`` or ``max_sweeps`` is reached.
  Sound (every pair contraction is), and at least as tight as one sequential pass.
- :func:`guarded`: :func:`fixpoint` with fault recovery (what :class:`~visloc.estimate.team.
  Team` runs): a robot whose box empties is flagged and re-initialised, and the step is
  redone without letting the flagged robots' readings contract anyone else.
- :func:`sequential`: the paper's single pass over the ordered pairs (Algorithm 2, lines
  4-9), each contraction seeing the boxes already contracted.

Inconsistency policy of :func:`fixpoint` and :func:`sequential`: a box emptied by a
contraction is reset to its box at the start of the update (the *predicted* box), the robot
takes no further part in this update, and an ``"inconsistent"``
:class:`~visloc.estimate.events.Event` is recorded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visloc.core.interval import empty_boxes, is_empty
from visloc.core.priors import Prior
from visloc.core.separators import Separator
from visloc.estimate.events import Event
from visloc.estimate.robust import relaxed_intersection

__all__ = ["Readings", "pair_readings", "fixpoint", "guarded", "sequential", "apply_prior"]


# ----------------------------------------------------------------------------- readings

@dataclass(frozen=True)
class Readings:
    """The unordered pairs ``(I[k], J[k])`` to apply with reading ``seen[k]``, and the
    asymmetric pairs set aside: ``asymmetric[a] = (i, j, reading of i about j)``."""

    I: np.ndarray
    J: np.ndarray
    seen: np.ndarray
    asymmetric: np.ndarray


def pair_readings(vis: np.ndarray) -> Readings:
    """Pairs from an ``(n, n)`` int matrix (``1`` seen, ``0`` not seen, ``-1`` no reading).

    A pair with both readings equal, or one of them missing, is applied with the reading it
    has; a pair with no reading is not applied (nothing is concluded); a pair whose two
    readings differ is not applied either (one of them is wrong, and which one is unknown).
    """
    I, J = np.triu_indices(len(vis), 1)
    a, b = vis[I, J], vis[J, I]
    asym = (a >= 0) & (b >= 0) & (a != b)
    use = ((a >= 0) | (b >= 0)) & ~asym
    seen = np.where(a >= 0, a, b)[use] == 1
    return Readings(I[use], J[use], seen, np.column_stack([I[asym], J[asym], a[asym]]))


# ----------------------------------------------------------------------------- fixpoint

def _blame(step, dead, owner, which, res, I, J, seen, by_prior):
    """One event per dead robot: the first applied pair whose result for it is empty, else
    the first pair it is in (``owner[k]`` gets ``res[k]`` from pair ``which[k]``)."""
    events: list[Event] = []
    bad = is_empty(res)
    for r in dead:
        r = int(r)
        mine = owner == r
        if by_prior[r] or not mine.any():
            events.append(Event(step, r, (r, r), False, "prior" if by_prior[r] else "reading"))
            continue
        k = int(np.argmax(mine & bad)) if np.any(mine & bad) else int(np.argmax(mine))
        s = which[k]
        events.append(Event(step, r, (int(I[s]), int(J[s])), bool(seen[s])))
    return events


def fixpoint(boxes: np.ndarray, I: np.ndarray, J: np.ndarray, seen: np.ndarray,
             model: Separator, *, step: int, tol: float, max_sweeps: int,
             prior: Prior | None = None, outliers=0, apply=None):
    """Contract ``boxes`` ``(n, 2, 2)`` by the readings ``seen[k]`` of pairs ``(I[k], J[k])``
    to a fixpoint, with ``prior`` applied to the boxes that changed after every sweep.

    ``outliers``: ``q`` (an int or one per robot). For ``q = 0`` each robot's box is
    intersected, in every sweep, with the contractions of all its pairs (the paper). For
    ``q >= 1`` the latest contraction of each of its pairs is kept; the empty ones (a reading
    proven wrong, or a box) are set aside, and the box is intersected with the q-relaxed
    intersection of the others (:func:`~visloc.estimate.robust.relaxed_intersection`); the
    box empties when no point is covered by all but ``q`` of all of them, empty ones
    counted (more than ``q`` are then proven wrong). Guarantee: if at the start every box
    contains its robot's truth and, for each robot, at most ``q`` of its applied readings
    are wrong, every box contains its truth at the end. (Induction over sweeps: a pair
    contraction from boxes that contain the truths, by a right reading, contains the truth
    and is not empty; so at most ``q`` of a robot's contractions miss its truth, empty ones
    included, and the truth is covered by all but at most ``q`` of the non-empty ones.)

    ``apply``: ``(to_I, to_J)`` bool ``(p,)``: whether pair ``k``'s result is applied to
    ``I[k]`` / ``J[k]`` (default: both); a result not applied does not count in ``N``.
    Returns ``(boxes, events, sweeps)``.
    """
    predicted = boxes.copy()
    boxes = boxes.copy()
    n = len(boxes)
    q = np.broadcast_to(np.asarray(outliers, dtype=np.int64), (n,))
    relaxed = bool(np.any(q > 0))
    to_i, to_j = (np.ones(len(I), dtype=bool),) * 2 if apply is None else apply
    frozen = np.zeros(n, dtype=bool)
    active = np.ones(len(I), dtype=bool)
    events: list[Event] = []
    sweeps = 0
    if relaxed:  # the latest result of every pair (a pair not yet contracted: its boxes)
        C1, C2 = boxes[I], boxes[J]
        owner = np.concatenate([I[to_i], J[to_j]])
        which = np.concatenate([np.flatnonzero(to_i), np.flatnonzero(to_j)])
    while active.any() and sweeps < max_sweeps:
        sweeps += 1
        sel = np.flatnonzero(active & ~frozen[I] & ~frozen[J])
        if len(sel) == 0:
            break
        R1, R2 = model.contract(boxes[I[sel]], boxes[J[sel]], seen[sel])
        new = boxes.copy()
        if relaxed:
            C1[sel], C2[sel] = R1, R2
            res = np.concatenate([C1[to_i], C2[to_j]])
            idx, pair = owner, which
            bad = is_empty(res)  # readings proven wrong (or a box): set aside
            combined = relaxed_intersection(res[~bad], owner[~bad], n, q)
            # more than q readings must go for the rest to agree (empty ones included)
            proven = is_empty(relaxed_intersection(res, owner, n, q))
            combined[proven] = empty_boxes()
            keep = ~frozen
            new[keep, :, 0] = np.maximum(boxes[keep, :, 0], combined[keep, :, 0])
            new[keep, :, 1] = np.minimum(boxes[keep, :, 1], combined[keep, :, 1])
        else:
            a, b = to_i[sel], to_j[sel]
            idx = np.concatenate([I[sel][a], J[sel][b]])
            res = np.concatenate([R1[a], R2[b]])
            pair = np.concatenate([sel[a], sel[b]])
            np.maximum.at(new[:, :, 0], idx, res[:, :, 0])
            np.minimum.at(new[:, :, 1], idx, res[:, :, 1])
        by_prior = np.zeros(n, dtype=bool)
        if prior is not None:
            moved = np.flatnonzero(np.any(new != boxes, axis=(1, 2)) & ~is_empty(new))
            if len(moved):
                new[moved] = prior.contract(new[moved])
                by_prior[moved] = is_empty(new[moved])
        dead = np.flatnonzero(is_empty(new))
        if len(dead):
            events += _blame(step, dead, idx, pair, res, I, J, seen, by_prior)
            new[dead] = predicted[dead]
            frozen[dead] = True
        changed = np.any(np.abs(new - boxes) > tol, axis=(1, 2)) & ~frozen
        boxes = new
        active = changed[I] | changed[J]
    return boxes, events, sweeps


def guarded(boxes: np.ndarray, readings: Readings, model: Separator, *, step: int,
            tol: float, max_sweeps: int, prior: Prior | None, outliers: int,
            flagged: np.ndarray, reset: np.ndarray | None, fresh: np.ndarray | None = None):
    """:func:`fixpoint` with fault detection and recovery, from the predicted ``boxes``.

    A pair's result is applied to a robot unless the robot is trusted and its partner is
    flagged (a flagged robot's readings contract only flagged boxes). Each robot tolerates
    ``outliers`` wrong readings among those applied.
    When a trusted robot's box empties, it is flagged, its box is re-initialised to
    ``reset`` (global uncertainty; its predicted box when ``reset`` is ``None``) and the
    update is redone from the predicted boxes, so that nothing it contracted this step stays
    contracted. A flagged robot whose box empties is re-initialised. A robot re-initialised
    in this step (or before it, ``fresh``) takes no part in it: its readings of this step
    are the suspects. Returns ``(boxes, events, sweeps, flagged)``.
    """
    I, J, seen = readings.I, readings.J, readings.seen
    was = flagged.copy()
    flagged = flagged.copy()
    fresh = np.zeros(len(boxes), dtype=bool) if fresh is None else fresh.copy()
    start = boxes.copy()
    events: list[Event] = []
    total = 0
    while True:
        idle = fresh[I] | fresh[J]
        apply = ((flagged[I] | ~flagged[J]) & ~idle, (flagged[J] | ~flagged[I]) & ~idle)
        out, found, sweeps = fixpoint(start, I, J, seen, model, step=step, tol=tol,
                                      max_sweeps=max_sweeps, prior=prior, outliers=outliers,
                                      apply=apply)
        total += sweeps
        new = [e for e in found if not flagged[e.robot]]
        if not new:
            break
        events += new
        rs = np.array([e.robot for e in new])
        flagged[rs] = True
        if reset is not None:
            start[rs] = reset[rs]
            fresh[rs] = True
            events += [Event(step, int(r), (int(r), int(r)), False, kind="reinitialised")
                       for r in rs]
    for e in found:  # robots flagged before this step, inconsistent again
        if was[e.robot]:
            events.append(e)
            if reset is not None:
                out[e.robot] = reset[e.robot]
                events.append(Event(step, e.robot, (e.robot, e.robot), False,
                                    kind="reinitialised"))
    return out, events, total, flagged


# ----------------------------------------------------------------------------- the paper

def sequential(boxes: np.ndarray, I: np.ndarray, J: np.ndarray, seen: np.ndarray,
               model: Separator, *, step: int, prior: Prior | None = None):
    """The paper's sequential pass over ordered pairs (then ``prior`` on the boxes that
    changed). Returns ``(boxes, events)``."""
    predicted = boxes.copy()
    boxes = boxes.copy()
    frozen = np.zeros(len(boxes), dtype=bool)
    hits = model.sequential(boxes, predicted, I, J, seen, frozen)
    events = [Event(step, r, (int(I[k]), int(J[k])), bool(seen[k])) for k, r in hits]
    if prior is not None:
        boxes, more = apply_prior(boxes, prior, step, only=np.any(boxes != predicted, axis=(1, 2))
                                  & ~frozen, fallback=predicted)
        events += more
    return boxes, events


def apply_prior(boxes: np.ndarray, prior: Prior, step: int, *, only=None, fallback=None):
    """``prior`` on ``boxes`` (those selected by ``only``); a box it empties is reported and
    replaced by ``fallback`` (default: itself, unconstrained). Returns ``(boxes, events)``."""
    boxes = boxes.copy()
    sel = np.flatnonzero(np.ones(len(boxes), dtype=bool) if only is None else only)
    events: list[Event] = []
    if len(sel) == 0:
        return boxes, events
    out = prior.contract(boxes[sel])
    dead = is_empty(out)
    for r in sel[dead]:
        events.append(Event(step, int(r), (int(r), int(r)), False, "prior"))
    keep = fallback if fallback is not None else boxes
    out[dead] = keep[sel[dead]]
    boxes[sel] = out
    return boxes, events
