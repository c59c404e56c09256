"""Runs: the simulator and the estimator stepped together, and what a run produced.

:func:`iterate` yields one :class:`Frame` per step; :func:`simulate` runs it to the end and
returns a :class:`RunResult` whose :meth:`~RunResult.summary` is the ``visloc run --json``
record.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from visloc.estimate.config import Estimator
from visloc.estimate.names import mode_name
from visloc.maps.environment import Environment
from visloc.progress import progress as _progress
from visloc.sim.faults import FaultInjector, Faults
from visloc.sim.metrics import fault_metrics, is_success, verdict
from visloc.sim.sensor import Sensor
from visloc.sim.simulator import Measurement, Simulator

__all__ = ["Frame", "RunResult", "simulate", "iterate", "resolve_estimator", "MotionWarning",
           "baseline_estimator"]


class MotionWarning(UserWarning):
    """The robots cannot move as the motion rule asks (a map too small or too cluttered for
    a step): the run is valid, but nothing in it moves."""


def _check_room(env: Environment, sim: Simulator) -> bool:
    """Warn (and return False) when no step fits in the region: the robots keep
    ``clearance`` from its border, so they can move only if the shrunk rectangle has a
    diagonal of at least one step."""
    b = env.bounds
    c, step = getattr(sim, "clearance", 0.1), getattr(sim, "step_length", 0.2)
    w, h = max(0.0, b[2] - b[0] - 2 * c), max(0.0, b[3] - b[1] - 2 * c)
    if math.hypot(w, h) < step:
        warnings.warn(MotionWarning(
            f"{env.name}: the robots can never move: {c * 100:g} cm from the region's border "
            f"leaves {w:.2f} x {h:.2f} m, too small for one {step * 100:g} cm step"),
            stacklevel=3)
        return False
    return True


def _warn_never_moved(env: Environment, moved: np.ndarray, steps: int) -> None:
    """Warn about robots that stayed put for a whole run of at least 20 steps."""
    if steps < 20 or moved.all():
        return
    idx = np.flatnonzero(~moved)
    who = ("no robot" if len(idx) == len(moved) else
           ("robot " if len(idx) == 1 else "robots ") + ", ".join(map(str, idx[:10]))
           + (", ..." if len(idx) > 10 else ""))
    warnings.warn(MotionWarning(f"{env.name}: {who} moved in {steps} steps: no room for a "
                                "step where they are"), stacklevel=3)


# ----------------------------------------------------------------------------- runs

@dataclass(frozen=True)
class Frame:
    """State after one estimator iteration (``step`` 0 = the initial state)."""

    step: int
    truth: np.ndarray  #: (n, 2) true positions
    boxes: np.ndarray  #: (n, 2, 2) estimated boxes (a copy)
    visibility: np.ndarray  #: (n, n) true visibility
    events: list  #: inconsistencies found in this iteration
    seconds: float  #: wall time of team.predict + team.update (0 at step 0)
    measurement: Measurement | None = None  #: the odometry fed to the estimator (with truth)
    readings: np.ndarray | None = None  #: (n, n) readings fed to the estimator (faults applied)
    flagged: np.ndarray | None = None  #: (n,) bool, robots the estimator flags as suspect
    faults: dict | None = None  #: faults injected so far (FaultInjector.counts), if any
    point: np.ndarray | None = None  #: (n, 2) point estimates (Estimator.point), if on
    covariance: np.ndarray | None = None  #: (n, 2, 2) their covariances
    point_seconds: float = 0.0  #: wall time of the point estimator's step


def resolve_estimator(estimator: Estimator | None, mode: str | None) -> Estimator:
    """The estimator of a run: ``estimator`` if given, else the default one, or the paper's
    method for ``mode="paper"`` (its sequential pass, no prior, no window)."""
    if estimator is not None:
        if mode is not None and mode_name(mode) != estimator.mode:
            raise ValueError(f"mode {mode!r} contradicts the estimator's mode "
                             f"{estimator.mode!r}; give one of them")
        return estimator
    if mode == "paper":
        return Estimator.paper()
    return Estimator() if mode is None else Estimator(mode=mode)


def baseline_estimator() -> Estimator:
    """The paper's baseline, the one definition every command uses (``visloc run``'s
    odometry-only line and ``--no-visibility``, ``track``, ``plot-widths --baseline``): the
    interval prediction ``[x] + [d] (cos [θ], sin [θ])`` alone, without priors; run it with
    ``visibility=False``."""
    return Estimator(priors="none")


def iterate(env: Environment, robots: int = 8, steps: int = 1500, seed: int | None = 0,
            mode: str | None = None, visibility: bool = True, errors: str = "uniform",
            estimator: Estimator | None = None, faults: Faults | None = None,
            sensor: Sensor | None = None, **sim_options: Any) -> Iterator[Frame]:
    """Yield a :class:`Frame` for steps ``0..steps`` of a simulated pose-tracking run.

    Step ``k >= 1``: the simulator moves the robots, then (timed) ``team.predict`` with the
    readings and, if ``visibility``, ``team.update`` with the true visibility matrix.
    The team is built by ``estimator`` (:func:`resolve_estimator`). ``faults``
    (:mod:`visloc.sim.faults`) corrupt the readings fed to the team, never the truth.
    ``sensor`` (:class:`~visloc.sim.sensor.Sensor`) limits what a robot sees; by default the
    estimator's (``estimator.sensor``).
    """
    est = resolve_estimator(estimator, mode)
    if estimator is None and not visibility:  # the paper's baseline: the motion model alone
        est = replace(est, priors="none")
    if sensor is None:
        sensor = Sensor(est.sensor)
    sim = Simulator(env, robots=robots, seed=seed, errors=errors, **sim_options)

    def true_readings():
        return sensor.readings(sim.positions, sim.headings_true, sim.visibility())
    room = _check_room(env, sim)
    team = est.team(env, sim.initial_boxes(), distance_error=sim.distance_error,
                    heading_error=sim.heading_error)
    inject = FaultInjector(faults, sim, seed) if faults is not None and faults.any else None
    vis = true_readings()
    counts = (lambda: None) if inject is None else (lambda: dict(inject.counts))
    point = est.point_estimator(env, team.boxes, seed=seed, distance_error=sim.distance_error,
                                heading_error=sim.heading_error)
    if point is not None:
        from visloc.estimate.particles import warm_up

        warm_up()  # not inside the first timed step

    def estimate():
        return {} if point is None else {"point": point.mean.copy(),
                                         "covariance": point.covariance.copy()}
    yield Frame(0, sim.positions.copy(), np.array(team.boxes, dtype=np.float64), vis, [], 0.0,
                readings=vis, flagged=team.flagged, faults=counts(), **estimate())
    start = sim.positions.copy()
    moved = np.zeros(len(start), dtype=bool)
    for k in range(1, steps + 1):
        m = sim.step()
        moved |= np.any(sim.positions != start, axis=1)
        if inject is not None:
            inject.move(k)
            m = inject.odometry(m)
        vis = true_readings()
        readings = vis if inject is None else inject.readings(vis)
        t0 = time.perf_counter()
        before = len(team.events)
        team.predict(m.distances, m.headings)
        if visibility:
            team.update(readings)
        dt = time.perf_counter() - t0
        dp = 0.0
        if point is not None:  # after the team: the particles stay in this step's boxes
            point.step(m.distances, m.headings, readings if visibility else -np.ones_like(
                readings, dtype=np.int8), team.boxes, team.flagged)
            dp = time.perf_counter() - t0 - dt
        events = team.events[before:]  # the prediction's (priors) and the update's
        yield Frame(k, sim.positions.copy(), np.array(team.boxes, dtype=np.float64), vis,
                    events, dt, m, readings=readings, flagged=team.flagged, faults=counts(),
                    point_seconds=dp, **estimate())
    if room:
        _warn_never_moved(env, moved, steps)


@dataclass
class RunResult:
    """Everything a run produced; :meth:`summary` gives the ``visloc run --json`` record.

    Widths are per robot and axis, ``widths[k, i, a] = hi - lo`` (m), for steps ``0..K``.
    """

    env: str
    robots: int
    steps: int
    seed: int | None
    mode: str
    use_visibility: bool
    errors: str
    truth: np.ndarray  #: (steps+1, n, 2)
    widths: np.ndarray  #: (steps+1, n, 2) box widths (m)
    contained: np.ndarray  #: (steps+1, n) bool, truth inside its box
    iteration_seconds: np.ndarray  #: (steps,) wall time of predict + update per step
    events: list = field(default_factory=list)  #: all Inconsistency events
    boxes: np.ndarray | None = None  #: (steps+1, n, 2, 2) when recorded
    visibility: np.ndarray | None = None  #: (steps+1, n, n) bool when recorded
    estimator: dict = field(default_factory=dict)  #: the settings (Estimator.to_dict())
    flagged: np.ndarray | None = None  #: (steps+1, n) bool, robots flagged as suspect
    faults: dict = field(default_factory=dict)  #: injected faults: settings and "counts"
    points: np.ndarray | None = None  #: (steps+1, n, 2) point estimates, if on
    covariances: np.ndarray | None = None  #: (steps+1, n, 2, 2) their covariances
    point_seconds: np.ndarray | None = None  #: (steps,) wall time of the point estimator
    point_inside: np.ndarray | None = None  #: (steps+1, n) bool, point inside its box
    centres: np.ndarray | None = None  #: (steps+1, n, 2) the boxes' centres

    def centre_summary(self, known: np.ndarray) -> dict[str, Any]:
        """The boxes' centres against the truth (empty without them or the truth):
        the mean and median distance (cm) over the robot-steps ``1..K`` with a known truth
        (step 0's boxes are centred on it when made from the truth)."""
        if self.centres is None or not self.steps or not known[1:].any():
            return {}
        err = np.linalg.norm(self.centres[1:] - self.truth[1:], axis=-1)[known[1:]] * 100.0
        return {"centre_error_mean_cm": float(err.mean()),
                "centre_error_median_cm": float(np.median(err))}

    def point_summary(self) -> dict[str, Any]:
        """The point estimate's keys of :meth:`summary` (empty without one): the RMSE and
        95th percentile of its distance to the truth over robot-steps ``1..K`` (cm; step 0,
        the centre of boxes centred on the truth, is left out), the share of robot-steps
        ``0..K`` whose point is inside its box, and its mean time a step."""
        if self.points is None:
            return {}
        out: dict[str, Any] = {
            "point_inside_box": float(self.point_inside.mean()),
            "point_ms": (float(self.point_seconds.mean() * 1e3)
                         if self.point_seconds is not None and len(self.point_seconds)
                         else 0.0)}
        if self.contained.size and self.steps:
            err = np.linalg.norm(self.points[1:] - self.truth[1:], axis=-1) * 100.0
            out["point_rmse_cm"] = float(np.sqrt(np.mean(err ** 2)))
            out["point_p95_cm"] = float(np.percentile(err, 95))
        return out

    def summary(self) -> dict[str, Any]:
        """The ``--json`` record (widths in cm, averaged over robots and steps 0..K inclusive).

        ``mode`` is ``"odometry"`` for a run without visibility (no contractor runs);
        ``containment`` is ``None`` when there is no truth (``contained`` empty: a log).
        """
        from visloc._version import __version__

        w = self.widths * 100.0
        widths = {
            "avg_width_x_cm": float(w[:, :, 0].mean()),
            "avg_width_y_cm": float(w[:, :, 1].mean()),
            "final_width_x_cm": float(w[-1, :, 0].mean()),
            "final_width_y_cm": float(w[-1, :, 1].mean()),
        }
        # robot-steps whose truth is unknown (a log with truth from step 1 on) are not scored
        contained = self.contained
        known = (np.isfinite(self.truth).all(axis=-1)
                 if self.truth.shape[:2] == contained.shape else np.ones_like(contained))
        faults = fault_metrics(contained | ~known, self.flagged, self.events, self.faults)
        empty = sum(getattr(e, "kind", "inconsistent") == "inconsistent"
                    and getattr(e, "cause", "reading") != "history" for e in self.events)
        flagged = int(self.flagged.sum()) if self.flagged is not None else 0
        rule = is_success(*widths.values())
        judged = verdict(rule, faults["lost_robot_steps"], empty + faults["suspected"],
                         flagged)
        return {
            "env": self.env,
            "robots": self.robots,
            "steps": self.steps,
            "seed": self.seed,
            "mode": self.mode if self.use_visibility else "odometry",
            **widths,
            "verdict": judged,
            "success": (judged == "tracked") if known.any() else None,
            "widths_rule": rule,
            "iteration_ms": (float(self.iteration_seconds.mean() * 1e3)
                             if len(self.iteration_seconds) else 0.0),
            "containment": float(contained[known].mean()) if known.any() else None,
            "empty_boxes": empty,
            "flagged_robot_steps": flagged,
            **self.centre_summary(known),
            **self.point_summary(),
            **faults,
            **({"faults": self.faults} if self.faults else {}),
            "estimator": dict(self.estimator),
            "version": __version__,
        }


def _contains(boxes: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.all((boxes[..., 0] <= truth) & (truth <= boxes[..., 1]), axis=-1)


def simulate(env: Environment, robots: int = 8, steps: int = 1500, seed: int | None = 0,
             mode: str | None = None, visibility: bool = True, errors: str = "uniform",
             record: bool = True, progress: bool | None = False,
             callback: Callable[[Frame], None] | None = None,
             estimator: Estimator | None = None, faults: Faults | None = None,
             sensor: Sensor | None = None, **sim_options: Any) -> RunResult:
    """Run the paper's experiment once: simulate, estimate with :class:`visloc.Team`.

    ``visibility=False`` is the odometry-and-compass-only baseline (no update).
    ``record`` keeps all boxes and visibility matrices. ``progress``: ``True``/``False`` to
    force a bar on stderr, ``None`` for one only when stderr is a terminal. ``callback`` is
    called with every :class:`Frame`. ``faults`` corrupt the readings fed to the estimator
    (:mod:`visloc.sim.faults`). Extra keywords go to :class:`Simulator`.
    """
    est = resolve_estimator(estimator, mode)
    if estimator is None and not visibility:  # the paper's baseline: the motion model alone
        est = replace(est, priors="none")
    n = int(robots)
    truth = np.zeros((steps + 1, n, 2))
    widths = np.zeros((steps + 1, n, 2))
    contained = np.zeros((steps + 1, n), dtype=bool)
    centres = np.zeros((steps + 1, n, 2))
    secs = np.zeros(steps)
    boxes = np.zeros((steps + 1, n, 2, 2)) if record else None
    vis = np.zeros((steps + 1, n, n), dtype=bool) if record else None
    events: list = []
    flagged = np.zeros((steps + 1, n), dtype=bool)
    counts = None
    on = est.point is not None
    points = np.zeros((steps + 1, n, 2)) if on else None
    covs = np.zeros((steps + 1, n, 2, 2)) if on else None
    point_secs = np.zeros(steps) if on else None
    point_inside = np.zeros((steps + 1, n), dtype=bool) if on else None
    frames = iterate(env, robots=n, steps=steps, seed=seed, visibility=visibility,
                     errors=errors, estimator=est, faults=faults, sensor=sensor,
                     **sim_options)
    for f in _progress(frames, total=steps + 1, desc=f"{env.name} n={n}", enabled=progress):
        k = f.step
        truth[k] = f.truth
        widths[k] = f.boxes[:, :, 1] - f.boxes[:, :, 0]
        contained[k] = _contains(f.boxes, f.truth)
        centres[k] = f.boxes.mean(axis=-1)
        if k:
            secs[k - 1] = f.seconds
        if record:
            boxes[k] = f.boxes
            vis[k] = f.visibility
        if on:
            points[k], covs[k] = f.point, f.covariance
            point_inside[k] = _contains(f.boxes, f.point)
            if k:
                point_secs[k - 1] = f.point_seconds
        events.extend(f.events)
        flagged[k] = f.flagged
        counts = f.faults
        if callback is not None:
            callback(f)
    return RunResult(env=env.name, robots=n, steps=steps, seed=seed, mode=est.mode,
                     use_visibility=visibility, errors=errors, truth=truth, widths=widths,
                     contained=contained, iteration_seconds=secs, events=events, boxes=boxes,
                     visibility=vis, estimator=est.to_dict(), flagged=flagged,
                     faults={} if counts is None else {**faults.to_dict(), "counts": counts},
                     points=points, covariances=covs, point_seconds=point_secs,
                     point_inside=point_inside, centres=centres)
