"""Runs: the simulator and the estimator stepped together, and what a run produced.

:func:`iterate` yields one :class:`Frame` per step; :func:`simulate` runs it to the end and
returns a :class:`RunResult` whose :meth:`~RunResult.summary` is the ``visloc run --json``
record.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from visloc.estimate.config import Estimator
from visloc.maps.environment import Environment
from visloc.progress import progress as _progress
from visloc.sim.metrics import is_success
from visloc.sim.simulator import Measurement, Simulator

__all__ = ["Frame", "RunResult", "simulate", "iterate", "resolve_estimator"]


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
    measurement: Measurement | None = None


def resolve_estimator(estimator: Estimator | None, mode: str | None) -> Estimator:
    """The estimator of a run: ``estimator`` if given, else the default one, or the paper's
    method for ``mode="paper"`` (its sequential pass, no prior, no window)."""
    if estimator is not None:
        if mode is not None and mode != estimator.mode:
            raise ValueError(f"mode {mode!r} contradicts the estimator's mode "
                             f"{estimator.mode!r}; give one of them")
        return estimator
    if mode == "paper":
        return Estimator.paper()
    return Estimator() if mode is None else Estimator(mode=mode)


def iterate(env: Environment, robots: int = 8, steps: int = 1500, seed: int | None = 0,
            mode: str | None = None, visibility: bool = True, errors: str = "uniform",
            estimator: Estimator | None = None, **sim_options: Any) -> Iterator[Frame]:
    """Yield a :class:`Frame` for steps ``0..steps`` of a simulated pose-tracking run.

    Step ``k >= 1``: the simulator moves the robots, then (timed) ``team.predict`` with the
    readings and, if ``visibility``, ``team.update`` with the true visibility matrix.
    The team is built by ``estimator`` (:func:`resolve_estimator`).
    """
    est = resolve_estimator(estimator, mode)
    sim = Simulator(env, robots=robots, seed=seed, errors=errors, **sim_options)
    team = est.team(env, sim.initial_boxes(), distance_error=sim.distance_error,
                    heading_error=sim.heading_error)
    vis = sim.visibility()
    yield Frame(0, sim.positions.copy(), np.array(team.boxes, dtype=np.float64), vis, [], 0.0)
    for k in range(1, steps + 1):
        m = sim.step()
        vis = sim.visibility()
        t0 = time.perf_counter()
        team.predict(m.distances, m.headings)
        events = list(team.update(vis)) if visibility else []
        dt = time.perf_counter() - t0
        yield Frame(k, sim.positions.copy(), np.array(team.boxes, dtype=np.float64), vis,
                    events, dt, m)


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

    def summary(self) -> dict[str, Any]:
        """The ``--json`` record (widths in cm, averaged over robots and steps 0..K inclusive).

        ``mode`` is ``"odometry"`` for a run without visibility (no contractor runs).
        """
        from visloc._version import __version__

        w = self.widths * 100.0
        widths = {
            "avg_width_x_cm": float(w[:, :, 0].mean()),
            "avg_width_y_cm": float(w[:, :, 1].mean()),
            "final_width_x_cm": float(w[-1, :, 0].mean()),
            "final_width_y_cm": float(w[-1, :, 1].mean()),
        }
        return {
            "env": self.env,
            "robots": self.robots,
            "steps": self.steps,
            "seed": self.seed,
            "mode": self.mode if self.use_visibility else "odometry",
            **widths,
            "success": is_success(*widths.values()),
            "iteration_ms": (float(self.iteration_seconds.mean() * 1e3)
                             if len(self.iteration_seconds) else 0.0),
            "containment": float(self.contained.mean()),
            "empty_boxes": len(self.events),
            "estimator": dict(self.estimator),
            "version": __version__,
        }


def _contains(boxes: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.all((boxes[..., 0] <= truth) & (truth <= boxes[..., 1]), axis=-1)


def simulate(env: Environment, robots: int = 8, steps: int = 1500, seed: int | None = 0,
             mode: str | None = None, visibility: bool = True, errors: str = "uniform",
             record: bool = True, progress: bool | None = False,
             callback: Callable[[Frame], None] | None = None,
             estimator: Estimator | None = None, **sim_options: Any) -> RunResult:
    """Run the paper's experiment once: simulate, estimate with :class:`visloc.Team`.

    ``visibility=False`` is the odometry-and-compass-only baseline (no update).
    ``record`` keeps all boxes and visibility matrices. ``progress``: ``True``/``False`` to
    force a bar on stderr, ``None`` for one only when stderr is a terminal. ``callback`` is
    called with every :class:`Frame`. Extra keywords go to :class:`Simulator`.
    """
    est = resolve_estimator(estimator, mode)
    n = int(robots)
    truth = np.zeros((steps + 1, n, 2))
    widths = np.zeros((steps + 1, n, 2))
    contained = np.zeros((steps + 1, n), dtype=bool)
    secs = np.zeros(steps)
    boxes = np.zeros((steps + 1, n, 2, 2)) if record else None
    vis = np.zeros((steps + 1, n, n), dtype=bool) if record else None
    events: list = []
    frames = iterate(env, robots=n, steps=steps, seed=seed, visibility=visibility,
                     errors=errors, estimator=est, **sim_options)
    for f in _progress(frames, total=steps + 1, desc=f"{env.name} n={n}", enabled=progress):
        k = f.step
        truth[k] = f.truth
        widths[k] = f.boxes[:, :, 1] - f.boxes[:, :, 0]
        contained[k] = _contains(f.boxes, f.truth)
        if k:
            secs[k - 1] = f.seconds
        if record:
            boxes[k] = f.boxes
            vis[k] = f.visibility
        events.extend(f.events)
        if callback is not None:
            callback(f)
    return RunResult(env=env.name, robots=n, steps=steps, seed=seed, mode=est.mode,
                     use_visibility=visibility, errors=errors, truth=truth, widths=widths,
                     contained=contained, iteration_seconds=secs, events=events, boxes=boxes,
                     visibility=vis, estimator=est.to_dict())
