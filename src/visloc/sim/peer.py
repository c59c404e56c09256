"""The peer baseline of ``visloc run`` / ``visloc track --compare particles``: an
unconstrained cooperative particle filter on the same readings.

It is :class:`~visloc.estimate.particles.PointEstimator` with ``confine=False``: the same
particles, motion model, readings and false-reading rate, started uniform in the same
initial boxes with the same seed, but never held inside the guaranteed boxes. It is stepped
as a :func:`~visloc.sim.simulate` callback on each frame's odometry and readings (faults
included), or over a log's recorded odometry, compass and readings (:meth:`PeerFilter.replay`),
and judged like the boxes: the RMSE of its mean against the truth, and the *containment of
its hull* (the bounding box of its particles of positive weight), the share of robot-steps
whose truth is inside it. Without the truth (a log that has none) only its time is known.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from visloc.core.interval import contains
from visloc.maps.environment import Environment

__all__ = ["PeerFilter"]


class PeerFilter:
    """An unconstrained cooperative particle filter following a run (a frame callback) or a
    log (:meth:`replay`); ``estimator`` gives the particle count and the sensor, ``seed`` the
    random stream, ``distance_error`` / ``heading_error`` the motion model's bounds;
    ``particles`` (if given) replaces the estimator's particle count."""

    def __init__(self, env: Environment, estimator: Any, seed: int | None = 0, *,
                 distance_error: float = 0.01, heading_error: float | None = None,
                 particles: int | None = None):
        if particles is not None:
            estimator = dataclasses.replace(estimator, particles=particles)
        self.env, self.estimator, self.seed = env, estimator, seed
        self.motion = {"distance_error": distance_error}
        if heading_error is not None:
            self.motion["heading_error"] = heading_error
        from visloc.estimate.particles import warm_up

        warm_up()  # not inside the first timed step
        self.filter: Any = None
        self.errors: list[np.ndarray] = []
        self.in_hull: list[np.ndarray] = []
        self.seconds: list[float] = []

    def start(self, boxes, truth=None) -> None:
        """The filter uniform in the initial boxes ``(n, 2, 2)``; judged at step 0 when the
        truth ``(n, 2)`` is known."""
        self.filter = self.estimator.point_estimator(self.env, boxes, seed=self.seed,
                                                     confine=False, **self.motion)
        self._judge(truth, first=True)

    def step(self, distances, headings, readings, truth=None) -> None:
        """One timed step on the odometry, compass and readings ``(n, n)``; judged against
        the truth ``(n, 2)`` when it is known."""
        t0 = time.perf_counter()
        self.filter.step(distances, headings, readings)
        self.seconds.append(time.perf_counter() - t0)
        self._judge(truth, first=False)

    def _judge(self, truth, first: bool) -> None:
        if truth is None:
            return
        truth = np.asarray(truth, dtype=np.float64)
        self.in_hull.append(contains(self.filter.hull, truth))
        if not first:
            self.errors.append(np.linalg.norm(self.filter.mean - truth, axis=1))

    def __call__(self, frame: Any) -> None:
        if frame.step == 0:
            self.start(frame.boxes, frame.truth)
        else:
            m = frame.measurement
            self.step(m.distances, m.headings, frame.readings, frame.truth)

    def replay(self, boxes, distances, headings, readings: Callable[[int], Any],
               truth=None) -> None:
        """Follow a log: started in its initial boxes ``(n, 2, 2)``, stepped on its odometry
        and compass ``(K, n)`` and readings ``readings(k)`` ``(n, n)`` of steps ``k >= 1``;
        judged against ``truth`` ``(K + 1, n, 2)`` if the log has it."""
        self.start(boxes, None if truth is None else truth[0])
        for k in range(1, len(distances) + 1):
            self.step(distances[k - 1], headings[k - 1], readings(k),
                      None if truth is None else truth[k])

    def summary(self) -> dict[str, float]:
        """``peer_ms`` (a step) and, when it was judged against the truth, ``peer_rmse_cm``,
        ``peer_p95_cm`` (steps 1..K, as the point estimate's), ``peer_hull_containment``
        (steps 0..K, as the boxes')."""
        out = {"peer_ms": float(np.mean(self.seconds) * 1e3) if self.seconds else 0.0}
        if not self.in_hull:
            return out
        err = np.asarray(self.errors) * 100.0
        return {"peer_rmse_cm": float(np.sqrt(np.mean(err ** 2))) if err.size else 0.0,
                "peer_p95_cm": float(np.percentile(err, 95)) if err.size else 0.0,
                "peer_hull_containment": float(np.mean(self.in_hull)), **out}
