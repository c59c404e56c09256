"""The peer baseline of ``visloc run --compare particles``: an unconstrained cooperative
particle filter on the same readings.

It is :class:`~visloc.estimate.particles.PointEstimator` with ``confine=False``: the same
particles, motion model, readings and false-reading rate, started uniform in the same
initial boxes with the same seed, but never held inside the guaranteed boxes. It is stepped
as a :func:`~visloc.sim.simulate` callback on each frame's odometry and readings (faults
included), and judged like the boxes: the RMSE of its mean against the truth, and the
*containment of its hull* (the bounding box of its particles of positive weight), the share
of robot-steps whose truth is inside it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from visloc.maps.environment import Environment

__all__ = ["PeerFilter"]


class PeerFilter:
    """An unconstrained cooperative particle filter following a run (a frame callback);
    ``estimator`` gives the particle count and the sensor, ``seed`` the random stream."""

    def __init__(self, env: Environment, estimator: Any, seed: int | None = 0, *,
                 distance_error: float = 0.01, heading_error: float | None = None):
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

    def __call__(self, frame: Any) -> None:
        if frame.step == 0:
            self.filter = self.estimator.point_estimator(self.env, frame.boxes, seed=self.seed,
                                                         confine=False, **self.motion)
        else:
            m = frame.measurement
            t0 = time.perf_counter()
            self.filter.step(m.distances, m.headings, frame.readings)
            self.seconds.append(time.perf_counter() - t0)
        truth, hull = frame.truth, self.filter.hull
        self.in_hull.append(np.all((hull[..., 0] <= truth) & (truth <= hull[..., 1]), axis=1))
        if frame.step:
            self.errors.append(np.linalg.norm(self.filter.mean - truth, axis=1))

    def summary(self) -> dict[str, float]:
        """``peer_rmse_cm``, ``peer_p95_cm`` (steps 1..K, as the point estimate's),
        ``peer_hull_containment`` (steps 0..K, as the boxes'), ``peer_ms`` (a step)."""
        err = np.asarray(self.errors) * 100.0
        return {"peer_rmse_cm": float(np.sqrt(np.mean(err ** 2))) if err.size else 0.0,
                "peer_p95_cm": float(np.percentile(err, 95)) if err.size else 0.0,
                "peer_hull_containment": float(np.mean(self.in_hull)),
                "peer_ms": float(np.mean(self.seconds) * 1e3) if self.seconds else 0.0}
