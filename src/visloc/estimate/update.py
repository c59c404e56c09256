"""Update schedules: how the pair contractions of one step are ordered and repeated.

- :func:`fixpoint` (default): all pairs are contracted at once from the same boxes by the
  model (one compiled call per sweep for built-in separators), the results are combined
  per robot (intersected, or with ``outliers=q`` the hull of the points covered by all
  but ``q`` of them: :func:`visloc.estimate.robust.relaxed_hull`), and sweeps repeat over the pairs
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

import functools
from dataclasses import dataclass

import numpy as np

from visloc.core import fixpoint as core_fixpoint
from visloc.core.interval import is_empty
from visloc.core.priors import Prior
from visloc.core.rounding import rounds_to_nearest
from visloc.core.separators import COMPILED, Separator
from visloc.estimate.events import Event
from visloc.estimate.robust import combine

__all__ = ["Readings", "readings_matrix", "pair_readings", "ordered_readings", "fixpoint",
           "guarded", "sequential", "apply_prior"]


# ----------------------------------------------------------------------------- readings

@dataclass(frozen=True)
class Readings:
    """The unordered pairs ``(I[k], J[k])`` to apply with reading ``seen[k]``, and the
    asymmetric pairs set aside: ``asymmetric[a] = (i, j, reading of i about j)``.

    For a directional model (:func:`ordered_readings`): ``seen[k]`` is robot ``I[k]``'s
    reading about ``J[k]``, ``back[k]`` ``J[k]``'s about ``I[k]`` (-1 none), and ``axes``
    ``(n, 2)`` the robots' camera axes at that step; nothing is set aside.

    ``measured``: the per-reading parameters of the pairs' readings, name (``"bearing"``,
    ``"range"``) -> ``(p, 2)`` or ``(p, 4)`` (:meth:`visloc.core.separators.Separator.
    contract`'s ``params``; NaN: no measurement), or ``None``."""

    I: np.ndarray
    J: np.ndarray
    seen: np.ndarray
    asymmetric: np.ndarray
    back: np.ndarray | None = None
    axes: np.ndarray | None = None
    measured: dict | None = None


@functools.lru_cache(maxsize=8)
def _upper(n: int) -> tuple[np.ndarray, np.ndarray]:
    I, J = np.triu_indices(n, 1)
    I.flags.writeable = False
    J.flags.writeable = False
    return I, J


def readings_matrix(visibility, n: int, name: str = "visibility",
                    cols: int | None = None) -> np.ndarray:
    """An ``(n, n)`` reading matrix (``[i, j]``: i about j; ``(n, cols)`` when ``cols`` is
    given: the robots about the robots, then about the landmarks) as int8: booleans (True
    = i sees j), or integers ``1`` seen, ``0`` not seen, ``-1`` no reading; else a
    ``ValueError`` naming ``name``."""
    vis = np.asarray(visibility)
    c = n if cols is None else cols
    if vis.shape != (n, c):
        raise ValueError(f"{name}: expected an ({n}, {c}) matrix, got shape {vis.shape}")
    if vis.dtype != bool and not np.all(np.isin(vis, (-1, 0, 1))):
        raise ValueError(f"{name}: entries must be booleans (True = i sees j) or integers "
                         "1 (seen), 0 (not seen), -1 (no reading)")
    return vis.astype(np.int8)


def pair_readings(vis: np.ndarray) -> Readings:
    """Pairs from an ``(n, n)`` int matrix (``1`` seen, ``0`` not seen, ``-1`` no reading).

    A pair with both readings equal, or one of them missing, is applied with the reading it
    has; a pair with no reading is not applied (nothing is concluded); a pair whose two
    readings differ is not applied either (one of them is wrong, and which one is unknown).
    """
    I, J = _upper(len(vis))
    a, b = vis[I, J], vis[J, I]
    asym = (a >= 0) & (b >= 0) & (a != b)
    use = ((a >= 0) | (b >= 0)) & ~asym
    seen = np.where(a >= 0, a, b)[use] == 1
    return Readings(I[use], J[use], seen, np.column_stack([I[asym], J[asym], a[asym]]))


def ordered_readings(vis: np.ndarray, axes: np.ndarray) -> Readings:
    """Pairs of a directional model (a field of view) from an ``(n, n)`` int matrix: each
    unordered pair with a reading, oriented so that its first robot has one (``seen``), with
    the other robot's reading in ``back`` (-1: none). A pair whose readings differ is not a
    fault here (i may face j while j faces away): both are applied."""
    I, J = _upper(len(vis))
    a, b = vis[I, J], vis[J, I]
    fwd = a >= 0
    use = fwd | (b >= 0)
    I2 = np.where(fwd, I, J)[use]
    J2 = np.where(fwd, J, I)[use]
    seen = np.where(fwd, a, b)[use] == 1
    back = np.where(fwd, b, -1)[use].astype(np.int8)
    return Readings(I2, J2, seen, np.zeros((0, 3), dtype=np.int64), back,
                    np.ascontiguousarray(axes, dtype=np.float64))


# ----------------------------------------------------------------------------- fixpoint

def _blame(step, dead, owner, which, res, I, J, seen, by_prior):
    """One :class:`~visloc.estimate.events.Event` per dead robot: the first applied pair
    whose result for it is empty, else the first pair it is in (``owner[k]`` gets ``res[k]``
    from pair ``which[k]``); ``by_prior[r]``: robot ``r``'s box emptied by the prior."""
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
             prior: Prior | None = None, outliers=0, apply=None, compiled: bool = True,
             hints: np.ndarray | None = None, axes: np.ndarray | None = None,
             back: np.ndarray | None = None, latest=None, params=None):
    """Contract ``boxes`` ``(n, 2, 2)`` by the readings ``seen[k]`` of pairs ``(I[k], J[k])``
    to a fixpoint, with ``prior`` applied to the boxes that changed after every sweep.

    ``outliers``: ``q`` (an int or one per robot). For ``q = 0`` each robot's box is
    intersected, in every sweep, with the contractions of all its pairs (the paper). For
    ``q >= 1`` the latest contraction of each of its pairs is kept; the ``e`` of them that
    leave nothing of the box (a reading proven wrong, or a box) are set aside, and the box
    becomes the exact hull of its points covered by all but ``q`` of the ``N − e`` others
    (:func:`~visloc.estimate.robust.relaxed_hull` of the contractions clipped to the box);
    the box empties when none of its points is covered by all but ``q`` of all ``N``, the
    set-aside ones counted (more than ``q`` are then proven wrong). Guarantee: if at the
    start every box contains its robot's truth and, for each
    robot, at most ``q`` of its applied readings are wrong, every box contains its truth at
    the end. (Induction over sweeps: a pair contraction from boxes that contain the truths,
    by a right reading, contains the truth and is not empty; so at most ``q`` of a robot's
    contractions miss its truth, empty ones included, and the truth is covered by all but at
    most ``q`` of the non-empty ones.) Setting the empty ones aside *and* tolerating ``q``
    more is looser than counting them, but it stays sound while at most ``q`` wrong
    readings are not proven wrong: with flips at 1 % and ``q = 2``, counting them lost
    truths in 5 of 18 runs, this did not.

    ``apply``: ``(to_I, to_J)`` bool ``(p,)``: whether pair ``k``'s result is applied to
    ``I[k]`` / ``J[k]`` (default: both); a result not applied does not count in ``N``.
    ``compiled``: with a built-in model and prior and finite boxes, the whole fixpoint runs
    compiled (:func:`visloc.core.fixpoint.fixpoint`: the same boxes and events as this
    function's NumPy loop, which runs otherwise or with ``False``);
    ``hints``: for it, an int64 ``(n * n, 2)`` table kept by the caller from step to step
    (``-1`` at first; the occluding segment found for pair ``(i, j)`` in row ``i * n + j``:
    the same boxes, faster; :func:`visloc.core.kernels.pair_results`).
    ``axes`` ``(n, 2)``, ``back``: a directional model's camera axes and reverse readings
    (:func:`ordered_readings`).
    ``latest``: ``(C1, C2)``, two float64 arrays ``(p, 2, 2)`` that receive, for ``q >= 1``,
    every pair's latest contraction (of ``I[k]``'s and ``J[k]``'s box; a pair never
    contracted: its boxes). Each one holds its robot's truth if the boxes it was contracted
    from did and the reading is right (the history detector's input, ``Team._history``).
    ``params``: the pairs' per-reading parameters (:attr:`Readings.measured`), or ``None``.
    Returns ``(boxes, events, sweeps)``.
    """
    n = len(boxes)
    q = np.broadcast_to(np.asarray(outliers, dtype=np.int64), (n,))
    relaxed = bool(np.any(q > 0))
    to_i, to_j = (np.ones(len(I), dtype=bool),) * 2 if apply is None else apply
    if compiled:
        form = _compiled_form(model, prior, boxes)
        if form is not None:
            return _compiled_fixpoint(boxes, I, J, seen, model, form, step=step, tol=tol,
                                      max_sweeps=max_sweeps, apply=(to_i, to_j),
                                      table=hints, axes=axes, back=back,
                                      outliers=q if relaxed else None,
                                      latest=latest if relaxed else None, params=params)
    predicted = boxes.copy()
    boxes = boxes.copy()
    frozen = np.zeros(n, dtype=bool)
    active = np.ones(len(I), dtype=bool)
    events: list[Event] = []
    sweeps = 0
    if relaxed:  # the latest result of every pair (a pair not yet contracted: its boxes)
        if latest is None:
            C1, C2 = boxes[I], boxes[J]
        else:
            C1, C2 = latest
            C1[:], C2[:] = boxes[I], boxes[J]
        owner = np.concatenate([I[to_i], J[to_j]])
        which = np.concatenate([np.flatnonzero(to_i), np.flatnonzero(to_j)])
    while active.any() and sweeps < max_sweeps:
        sweeps += 1
        sel = np.flatnonzero(active & ~frozen[I] & ~frozen[J])
        if len(sel) == 0:
            break
        R1, R2 = model.contract(boxes[I[sel]], boxes[J[sel]], seen[sel], **_direction(
            model, sel, I, J, axes, back), params=None if params is None else {
                k: v[sel] for k, v in params.items()})
        new = boxes.copy()
        if relaxed:
            C1[sel], C2[sel] = R1, R2
            res = np.concatenate([C1[to_i], C2[to_j]])
            idx, pair = owner, which
            keep = ~frozen
            new[keep] = combine(boxes, res, owner, q)[keep]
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


def _compiled_form(model: Separator, prior: Prior | None, boxes: np.ndarray):
    """The compiled prior form when the whole fixpoint can run compiled, else ``None``."""
    if not model.compiled or not np.isfinite(boxes).all():
        return None
    return core_fixpoint.NO_PRIOR if prior is None else prior.form()


def _check_axes(model: Separator, axes) -> None:
    if model.directional and axes is None:
        raise ValueError(f"{model!r} is directional (a field of view): give axes")


def _direction(model: Separator, sel, I, J, axes, back) -> dict:
    """The direction keywords of ``model.contract`` for pairs ``sel``."""
    if not model.directional:
        return {}
    _check_axes(model, axes)
    out = {"axes": axes[I[sel]]}
    if back is not None:
        out.update(back=back[sel], axes2=axes[J[sel]])
    return out


def _compiled_fixpoint(boxes, I, J, seen, model, form, *, step, tol, max_sweeps, apply,
                       table=None, axes=None, back=None, outliers=None, latest=None,
                       params=None):
    """:func:`fixpoint` by :func:`visloc.core.fixpoint.fixpoint`."""
    _check_axes(model, axes)
    fov = (axes, back) if model.directional else None
    n = len(boxes)
    if table is not None and table.shape != (n * n, 2):
        raise ValueError(f"hints: expected an int64 table of shape ({n * n}, 2)")
    pid = np.asarray(I, dtype=np.int64) * n + np.asarray(J, dtype=np.int64)
    hints = (np.full((len(I), 2), -1, dtype=np.int64) if table is None
             else np.ascontiguousarray(table[pid], dtype=np.int64))
    out, sweeps, dead = core_fixpoint.fixpoint(
        boxes, I, J, seen, apply[0], apply[1], model.program.args(), form, tol=tol,
        max_sweeps=max_sweeps, nearest=rounds_to_nearest(), hints=hints, fov=fov,
        outliers=outliers, latest=latest,
        params=None if params is None else model.program.params_table(
            model._params_spec(len(I), params), len(I)))
    if table is not None:
        table[pid] = hints
    COMPILED["calls"] += sweeps
    COMPILED["pairs"] += len(I)
    events: list[Event] = []
    for r, k, cause in dead.tolist():
        if cause == core_fixpoint.BY_PAIR:
            events.append(Event(step, r, (int(I[k]), int(J[k])), bool(seen[k])))
        else:
            by_prior = cause == core_fixpoint.BY_PRIOR
            events.append(Event(step, r, (r, r), False, "prior" if by_prior else "reading"))
    return out, events, sweeps


def guarded(boxes: np.ndarray, readings: Readings, model: Separator, *, step: int,
            tol: float, max_sweeps: int, prior: Prior | None, outliers: int,
            flagged: np.ndarray, reset: np.ndarray | None, fresh: np.ndarray | None = None,
            hints: np.ndarray | None = None, latest=None, fixed: np.ndarray | None = None):
    """:func:`fixpoint` with fault detection and recovery, from the predicted ``boxes``.

    A pair's result is applied to a robot unless the robot is trusted and its partner is
    flagged (a flagged robot's readings contract only flagged boxes). Each robot tolerates
    ``outliers`` wrong readings among those applied.
    When a trusted robot's box empties, it is flagged, its box is re-initialised to
    ``reset`` (global uncertainty; its predicted box when ``reset`` is ``None``) and the
    update is redone from the predicted boxes, so that nothing it contracted this step stays
    contracted. A flagged robot whose box empties is re-initialised. A robot re-initialised
    in this step (or before it, ``fresh``) takes no part in it: its readings of this step
    are the suspects. ``hints``, ``latest``: see :func:`fixpoint` (``latest`` ends holding
    the results of the update returned). ``fixed``: bool ``(n,)``, the subjects whose boxes
    are given and never contracted (landmarks): a pair's result is not applied to them, so
    they never empty.
    Returns ``(boxes, events, sweeps, flagged)``.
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
        if fixed is not None:
            apply = (apply[0] & ~fixed[I], apply[1] & ~fixed[J])
        out, found, sweeps = fixpoint(start, I, J, seen, model, step=step, tol=tol,
                                      max_sweeps=max_sweeps, prior=prior, outliers=outliers,
                                      apply=apply, hints=hints, axes=readings.axes,
                                      back=readings.back, latest=latest,
                                      params=readings.measured)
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
               model: Separator, *, step: int, prior: Prior | None = None, axes=None):
    """The paper's sequential pass over ordered pairs (then ``prior`` on the boxes that
    changed); ``axes``: the camera axes of a directional model. Returns ``(boxes, events)``."""
    predicted = boxes.copy()
    boxes = boxes.copy()
    frozen = np.zeros(len(boxes), dtype=bool)
    hits = model.sequential(boxes, predicted, I, J, seen, frozen,
                            **({"axes": axes} if model.directional else {}))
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
    form = prior.form() if np.isfinite(boxes[sel]).all() else None
    if form is not None:
        out = core_fixpoint.contract_prior(boxes[sel], form, rounds_to_nearest())
    else:
        out = prior.contract(boxes[sel])
    dead = is_empty(out)
    for r in sel[dead]:
        events.append(Event(step, int(r), (int(r), int(r)), False, "prior"))
    keep = fallback if fallback is not None else boxes
    out[dead] = keep[sel[dead]]
    boxes[sel] = out
    return boxes, events
