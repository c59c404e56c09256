"""Update schedules: how the pair contractions of one step are ordered and repeated.

- :func:`fixpoint` (default): all pairs are contracted at once from the same boxes by the
  model (one compiled call per sweep for built-in separators), the results are intersected
  per robot, and sweeps repeat over the pairs whose boxes changed until no bound moves by
  more than ``tol`` or ``max_sweeps`` is reached. Sound (every pair contraction is), and at
  least as tight as one sequential pass.
- :func:`sequential`: the paper's single pass over the ordered pairs (Algorithm 2, lines
  4-9), each contraction seeing the boxes already contracted.

Inconsistency policy (both): a box emptied by a contraction is reset to its *predicted* box
for this step (sound if the motion model holds), the robot takes no further part in this
step's update, and an :class:`~visloc.estimate.events.Inconsistency` is recorded.
"""

from __future__ import annotations

import numpy as np

from visloc.core.interval import is_empty
from visloc.core.priors import Prior
from visloc.core.separators import Separator
from visloc.estimate.events import Inconsistency

__all__ = ["fixpoint", "sequential", "apply_prior"]


def fixpoint(boxes: np.ndarray, I: np.ndarray, J: np.ndarray, seen: np.ndarray,
             model: Separator, *, step: int, tol: float, max_sweeps: int,
             prior: Prior | None = None):
    """Contract ``boxes`` ``(n, 2, 2)`` by the readings ``seen[k]`` of pairs ``(I[k], J[k])``
    to a fixpoint, with ``prior`` applied to the boxes that changed after every sweep.
    Returns ``(boxes, events, sweeps)``."""
    predicted = boxes.copy()
    boxes = boxes.copy()
    n = len(boxes)
    frozen = np.zeros(n, dtype=bool)
    active = np.ones(len(I), dtype=bool)
    events: list[Inconsistency] = []
    sweeps = 0
    while active.any() and sweeps < max_sweeps:
        sweeps += 1
        sel = np.flatnonzero(active & ~frozen[I] & ~frozen[J])
        if len(sel) == 0:
            break
        R1, R2 = model.contract(boxes[I[sel]], boxes[J[sel]], seen[sel])
        new = boxes.copy()
        idx = np.concatenate([I[sel], J[sel]])
        res = np.concatenate([R1, R2])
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
            bad = is_empty(res)
            for r in dead:  # the first pair that emptied r, else the first r is in
                if by_prior[r]:
                    events.append(Inconsistency(step, int(r), (int(r), int(r)), False, "prior"))
                    continue
                mine = idx == r
                k = int(np.argmax(mine & bad)) if np.any(mine & bad) else int(np.argmax(mine))
                s = sel[k % len(sel)]
                events.append(Inconsistency(step, int(r), (int(I[s]), int(J[s])), bool(seen[s])))
            new[dead] = predicted[dead]
            frozen[dead] = True
        changed = np.any(np.abs(new - boxes) > tol, axis=(1, 2)) & ~frozen
        boxes = new
        active = changed[I] | changed[J]
    return boxes, events, sweeps


def sequential(boxes: np.ndarray, I: np.ndarray, J: np.ndarray, seen: np.ndarray,
               model: Separator, *, step: int, prior: Prior | None = None):
    """The paper's sequential pass over ordered pairs (then ``prior`` on the boxes that
    changed). Returns ``(boxes, events)``."""
    predicted = boxes.copy()
    boxes = boxes.copy()
    frozen = np.zeros(len(boxes), dtype=bool)
    hits = model.sequential(boxes, predicted, I, J, seen, frozen)
    events = [Inconsistency(step, r, (int(I[k]), int(J[k])), bool(seen[k])) for k, r in hits]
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
    events: list[Inconsistency] = []
    if len(sel) == 0:
        return boxes, events
    out = prior.contract(boxes[sel])
    dead = is_empty(out)
    for r in sel[dead]:
        events.append(Inconsistency(step, int(r), (int(r), int(r)), False, "prior"))
    keep = fallback if fallback is not None else boxes
    out[dead] = keep[sel[dead]]
    boxes[sel] = out
    return boxes, events
