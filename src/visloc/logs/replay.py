"""Replaying a recorded log through the estimator (``visloc track``).

Step ``k`` of the log is ``team.predict(distance_k, heading_k)`` then
``team.update(visibility_k)``, exactly the loop of :func:`visloc.sim.run.iterate` with the
simulator replaced by the log, so a log written by ``visloc simulate`` replays to the very
boxes of :func:`visloc.sim.simulate` with the same settings. The result is a
:class:`~visloc.sim.run.RunResult`: its :meth:`~visloc.sim.run.RunResult.summary` is the
``visloc run --json`` record (``containment`` is ``None`` when the log has no truth).

A version 2 log (:mod:`visloc.logs.format`) replays with what it adds: its landmarks are the
team's fixed subjects (:class:`~visloc.estimate.team.Team`'s ``landmarks``), its
``distance_absolute_error`` and ``displacement_error`` the motion model's ``a`` and ``b``,
its heading intervals the prediction's ``[θ]`` (and the cameras' axes, unless its
step lines state them: ``axis``), and, when asked for
(``use_bearing``, ``use_range``), its measured bearings and ranges the per-reading
conditions of :meth:`~visloc.estimate.team.Team.update`. Boxes, containment and widths
are the robots' only.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from visloc.errors import UserError
from visloc.estimate.config import Estimator
from visloc.logs.format import Log
from visloc.maps.builtins import BUILTIN_NAMES, builtin_environment
from visloc.maps.environment import Environment
from visloc.maps.files import resolve_environment
from visloc.progress import progress as _progress
from visloc.sim.run import RunResult, _contains, resolve_estimator

__all__ = ["track", "log_environment", "log_sensor"]


def log_environment(log: Log, env: str | Environment | None = None) -> Environment:
    """The map of a replay: ``env`` if given (a built-in name, a map file or an
    :class:`Environment`), else the log's ``env`` (a built-in name, or a path relative to
    the log's directory)."""
    if env is not None:
        return resolve_environment(env)
    where = f"{log.path or '<log>'}: line 1: env"
    if log.env is None:
        raise UserError(f"{log.path or '<log>'}: the header has no 'env'; give the map "
                        f"(e.g. --env E3 or --env map.json)")
    if log.env.upper() in BUILTIN_NAMES:
        return builtin_environment(log.env)
    base = log.path.parent if log.path is not None else Path(".")
    path = base / log.env
    if not path.exists():
        raise UserError(f"{where}: map file {path} does not exist (a path in the log is "
                        f"relative to the log's directory; or give --env)")
    return resolve_environment(str(path))


def log_sensor(log: Log):
    """The sensor the log's header states (:attr:`~visloc.logs.format.Log.sensor`, checked
    when the log was read), or None when it states none or the paper's."""
    return log.sensor if log.sensor is not None and log.sensor.limited else None


def track(log: Log, env: Environment, estimator: Estimator | None = None, *,
          visibility: bool = True, progress: bool | None = False, use_bearing: bool = False,
          use_range: bool = False) -> RunResult:
    """Replay ``log`` in ``env`` with ``estimator`` (default: :class:`Estimator`()).

    The team starts from the log's initial boxes with its distance / heading error bounds;
    step ``k``: ``predict`` with the recorded distances and headings, then (if
    ``visibility``) ``update`` with the recorded readings (a ``"."`` reading is passed as -1,
    no reading). The events are all those of the step, the prediction's (a prior emptying a
    box, the re-initialisation that follows) and the update's, as in
    :func:`visloc.sim.run.iterate`. Boxes of steps ``0..K`` are kept in ``result.boxes``;
    with truth, ``result.contained[k, i]`` says whether robot ``i``'s true position is in
    its box. The header's ``faults`` (written by ``visloc simulate``) go to
    ``result.faults``, so that the summary reports them as ``visloc run`` does.
    ``use_bearing``, ``use_range``: also use the log's measured bearings / ranges (a
    ``ValueError`` when it has none).
    """
    est = resolve_estimator(estimator, None)
    if estimator is None and not visibility:  # the paper's baseline, as in simulate()
        est = replace(est, priors="none")
    n, steps = log.robots, log.steps
    where = log.path or "<log>"
    measured = {}
    for name, wanted, values in (("bearings", use_bearing, log.bearings),
                                 ("ranges", use_range, log.ranges)):
        if wanted and visibility:
            if values is None:
                raise ValueError(f"{name}: the log has no measured {name[:-1]} (no step line "
                                 f"has '{name[:-1]}')")
            measured[name] = values
    try:
        team = est.team(env, log.initial_boxes, distance_error=log.distance_error,
                        heading_error=log.heading_error,
                        distance_absolute_error=log.distance_absolute_error,
                        displacement_error=log.displacement_error,
                        landmarks=log.landmarks if visibility and log.landmark_count else None,
                        horizons=log.horizons)
    except ValueError as exc:
        raise UserError(f"{where}: line 1: {exc}") from None
    state = _heading_state(log)
    boxes = np.empty((steps + 1, n, 2, 2))
    boxes[0] = team.boxes
    flagged = np.zeros((steps + 1, n), dtype=bool)
    flagged[0] = _flagged(team, n)
    secs = np.zeros(steps)
    events: list = []
    name = log.path.name if log.path is not None else "log"
    for k in _progress(range(1, steps + 1), total=steps, desc=f"{name} n={n}",
                       enabled=progress):
        vis = log.visibility(k)
        t0 = time.perf_counter()
        before = len(team.events)
        if state is None:
            team.predict(log.distances[k - 1], log.headings[k - 1],
                         None if log.axes is None else log.axes[k - 1])
        else:  # the headings are state: turned, facing the cameras, then contracted
            team.predict(log.distances[k - 1], *state.predict(log.turns[k - 1]))
        if visibility:
            try:
                team.update(vis, **{key: v[k - 1] for key, v in measured.items()})
            except ValueError as exc:  # readings this estimator cannot use
                raise UserError(f"{where}: line {k + 1}: visibility: {exc}") from None
            if state is not None:
                _contract_seen(state, team, vis, None if "bearings" not in measured
                               else measured["bearings"][k - 1], est)
        secs[k - 1] = time.perf_counter() - t0
        events.extend(team.events[before:])  # the prediction's (priors) and the update's
        boxes[k] = team.boxes
        flagged[k] = _flagged(team, n)
    if log.truth is not None:
        truth = log.truth
        contained = _contains(boxes, truth)
    else:
        truth = np.zeros((0, n, 2))
        contained = np.zeros((0, n), dtype=bool)
    seed = log.metadata.get("seed")
    errors = log.metadata.get("errors")
    return RunResult(env=env.name, robots=n, steps=steps,
                     seed=seed if type(seed) is int else None, mode=est.mode,
                     use_visibility=visibility,
                     errors=errors if isinstance(errors, str) else "as recorded", truth=truth,
                     widths=boxes[..., 1] - boxes[..., 0], contained=contained,
                     iteration_seconds=secs, events=events, boxes=boxes,
                     estimator=est.to_dict(), flagged=flagged, faults=dict(log.faults or {}),
                     centres=boxes.mean(axis=-1))


def _heading_state(log: Log):
    """The replay's :class:`~visloc.estimate.heading.HeadingState` of a log whose headings
    are state (``turns``), or None."""
    if log.turns is None:
        return None
    from visloc.estimate.heading import HeadingState

    return HeadingState(log.initial_headings)


def _contract_seen(state, team, vis: np.ndarray, bearings: np.ndarray | None,
                   est: Estimator) -> None:
    """Contract the heading ``state`` by the step's "seen" readings ``vis`` ``(n, n + m)``,
    each with its measured bearing when the replay uses them (``bearings``), else the
    camera's cone (none without one); ``q`` wrong readings tolerated, the estimator's."""
    n, fov = len(vis), est.sensor.fov
    seen = vis == 1
    seen[np.arange(n), np.arange(n)] = False
    i, s = np.nonzero(seen)
    cones = bearings[i, s] if bearings is not None else np.full((len(i), 2), np.nan)
    if fov is not None and fov < 360:
        cones[np.isnan(cones).any(axis=1)] = (-math.radians(fov) / 2.0, math.radians(fov) / 2.0)
    keep = ~np.isnan(cones).any(axis=1)
    if keep.any():
        state.contract(np.concatenate([team.boxes, team.landmarks]), i[keep], s[keep],
                       cones[keep], math.radians(est.sensor.mount), est.outliers)


def _flagged(team, n: int) -> np.ndarray:
    """The robots the estimator flags as suspect (none if it has no such notion)."""
    f = getattr(team, "flagged", None)
    return np.zeros(n, dtype=bool) if f is None else np.asarray(f, dtype=bool)
