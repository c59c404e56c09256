"""A point estimate and covariance that never leave the guaranteed boxes: particles.

Per robot a set of ``P`` particles (positions, weights), stepped alongside a
:class:`~visloc.estimate.team.Team` (:meth:`PointEstimator.step`, after the team's predict
and update of the same step):

1. **Motion**: every particle moves by ``δ (cos φ, sin φ)`` with ``δ`` uniform in
   ``[d~ / (1 + e), d~ / (1 - e)]`` and ``φ`` uniform in ``[θ~ - h, θ~ + h]``: a draw from
   the bounded error model the boxes use (:mod:`visloc.estimate.motion`).
2. **Readings**: the weight of particle ``p`` of robot ``i`` is multiplied, for every other
   robot ``j`` and each of the readings ``i`` about ``j`` and ``j`` about ``i``, by ``1 - α``
   if the reading agrees with the visibility between the particle and ``j``'s stand-in,
   else by ``α`` (the likelihood's false-reading rate). Without a field of view the two
   readings of a pair are one event: when they agree it counts once. Visibility is that of
   the map's true obstacles (the segment meets no obstacle edge, in floats), within the
   range and the cones of the estimator's sensor (the cones around the measured headings).
   ``j``'s stand-in is one of its particles paired at random (``partner="particles"``, the
   default: a one-sample average over ``j``'s distribution) or its mean
   (``partner="mean"``); either way ``n (n - 1) P`` segments a step, each tested only
   against the edges that may meet the hull of the two sets. A robot the team flags as a
   suspect weighs no team-mate's particles; its own are weighed by its readings with its
   trusted team-mates (as its paving re-localizes its box, :mod:`visloc.estimate.relocalize`).

   ``α`` = :data:`ALPHA` = 10 %, not 1 %: every reading weighs the particles of both robots,
   each against the other's particles as if the two sets were independent, so the same
   information is counted again and again (a cooperative filter's circular reasoning), and
   a sharp likelihood makes the sets collapse onto a few particles. Measured on E3, 8
   robots, 300 steps, 500 particles (RMSE of the point; share of robot-steps with the
   truth inside the 2-sigma ellipse, 86 % for a calibrated Gaussian): α = 1 %: 6.2 cm, 43 %;
   5 %: 4.8 cm, 63 %; 10 %: 4.4 cm, 82 %; 20 %: 4.6 cm, 89 %. The stand-in: 6.1 cm paired,
   8.5 cm with the mean (1 %, before counting a pair's readings once).
3. **Confinement**: a particle outside its robot's box (the team's box after this step's
   update) is impossible under the assumptions (DESIGN.md §10: conditioning on a certain
   event): its weight becomes 0 and it is moved onto a copy of an inside particle, so no
   particle is ever outside the box. A robot left with no weight is **re-seeded** uniformly
   in its box; so is a set the readings keep contradicting: its likelihood per reading
   (``Σ w · likelihood`` of the step, the weights summing to 1 before it, to the power
   ``1 / k`` for its ``k`` readings), averaged over the steps (``fit ← FIT_DECAY · fit +
   (1 - FIT_DECAY) · log``), below :data:`FIT_FLOOR` (more than about a quarter of its
   readings contradicted, step after step: a set left in the wrong place, for example inside
   a box the team re-initialised after it lost its robot). On clean readings it never fired
   (E1-E3 and a forest map, 8 robots, 1500 steps, seed 0).
4. **Resampling**: systematic, when the effective sample size ``1 / Σ w²`` falls below
   ``P / 2``.

The point estimate is the weighted mean and the covariance the weighted covariance
``Σ w (x - μ)(x - μ)ᵀ`` (weights summing to 1): the mean is a convex combination of points
of the box, so it is inside the box (it is clamped to the particles' bounding box only
against rounding). ``confine=False`` gives the same filter without boxes (the peer baseline
of ``visloc run --compare particles``): a robot with no weight left then keeps its particles
with equal weights. Seeded: the same seed and inputs give the same particles.
"""

from __future__ import annotations

import math

import numpy as np

from visloc.estimate import particle_kernels as _k
from visloc.estimate.motion import check_vector
from visloc.estimate.update import readings_matrix

__all__ = ["PointEstimator", "PARTNERS", "follow", "warm_up"]

#: The false-reading rate of the likelihood (see the module docstring for why not 1 %).
ALPHA = 0.1

#: How robot j stands in for robot i's particles: its mean, or a particle paired at random.
PARTNERS = ("mean", "particles")


#: A set whose likelihood per reading, averaged over the steps (weight ``1 - FIT_DECAY`` on
#: the last), falls below ``FIT_FLOOR`` is re-seeded uniformly in its box.
FIT_DECAY, FIT_FLOOR = 0.8, 0.5


def _reading_counts(vis: np.ndarray, use: np.ndarray, once: bool) -> np.ndarray:
    """The readings weighing each robot's particles (:func:`particle_kernels.weigh`)."""
    rij, rji = vis >= 0, vis.T >= 0
    both = rij & rji
    c = rij.astype(np.int64) + rji
    if once:
        c = np.where(both & (vis == vis.T), 1, c)
    np.fill_diagonal(c, 0)
    return np.where(use, c, 0).sum(axis=1)


_warm = False


def warm_up() -> None:
    """Compile (or load) the particle kernels now, not inside the first timed step."""
    global _warm
    if not _warm:
        boxes = np.array([[[0.0, 1.0], [0.0, 1.0]], [[2.0, 3.0], [0.0, 1.0]]])
        pe = PointEstimator(boxes, np.array([[[1.5, -1.0], [1.5, 2.0]]]), particles=4)
        pe.step([0.1, 0.1], [0.0, 0.0], np.ones((2, 2), dtype=bool), boxes)
        _warm = True


class PointEstimator:
    """Particles per robot, confined to boxes (see the module docstring).

    boxes : ``(n, 2, 2)`` initial boxes; the particles start uniform in them.
    obstacle_edges : ``(m, 2, 2)`` the map's true obstacle edges (visibility of particles).
    particles : ``P`` per robot. alpha : the false-reading rate, in (0, 0.5).
    distance_error, heading_error : the motion model's bounds (relative; radians).
    max_range, fov, mount : the sensor (metres; full field of view and mount in degrees).
    zone : ``(degrees, r)``, the sensor's guaranteed detection zone (a "not seen" reading
    is then "outside the zone"), or None (outside the field of view and range).
    seed : the random seed. confine : keep the particles in the boxes (False: the peer
    baseline). partner : :data:`PARTNERS`. threshold : resample below ``threshold · P``.
    """

    def __init__(self, boxes, obstacle_edges, *, particles: int = 500, alpha: float = ALPHA,
                 distance_error: float = 0.01, heading_error: float = math.radians(1.0),
                 max_range: float | None = None, fov: float | None = None, mount: float = 0.0,
                 zone: tuple[float, float] | None = None, seed: int | None = 0,
                 confine: bool = True, partner: str = "particles",
                 threshold: float = 0.5):
        boxes = np.asarray(boxes, dtype=np.float64)
        if boxes.ndim != 3 or boxes.shape[1:] != (2, 2):
            raise ValueError(f"boxes: expected shape (n, 2, 2), got {boxes.shape}")
        if not isinstance(particles, (int, np.integer)) or particles < 1:
            raise ValueError(f"particles: expected an integer >= 1, got {particles!r}")
        if not 0 < alpha < 0.5:
            raise ValueError(f"alpha: expected a false-reading rate in (0, 0.5), got {alpha!r}")
        if partner not in PARTNERS:
            raise ValueError(f"partner: expected one of {PARTNERS}, got {partner!r}")
        self.n, self.P = boxes.shape[0], int(particles)
        self.alpha = float(alpha)
        self.distance_error, self.heading_error = float(distance_error), float(heading_error)
        self.max_range = math.inf if max_range is None else float(max_range)
        self.half_fov = math.pi if fov is None or fov >= 360 else math.radians(fov) / 2.0
        self.mount = math.radians(mount)
        if zone is None:
            self.zone_range, self.zone_half = self.max_range, self.half_fov
        else:
            self.zone_range = float(zone[1])
            self.zone_half = math.pi if zone[0] >= 360 else math.radians(zone[0]) / 2.0
        self.confine, self.partner, self.threshold = bool(confine), partner, float(threshold)
        self.edges = np.ascontiguousarray(obstacle_edges, dtype=np.float64).reshape(-1, 2, 2)
        self._rng = np.random.default_rng(np.random.SeedSequence(seed))
        self._headings = np.zeros(self.n)
        self._fit = np.full(self.n, math.log(1.0 - self.alpha))
        self.X = self._uniform(boxes)
        self.W = np.full((self.n, self.P), 1.0 / self.P)
        self.reseeds = 0  #: robot-steps re-seeded (the set had collapsed)
        self.resamples = 0  #: robot-steps resampled
        self._moments()

    def _uniform(self, boxes: np.ndarray) -> np.ndarray:
        """Particles uniform in ``boxes`` ``(m, 2, 2)``: ``(m, P, 2)``."""
        u = self._rng.random((len(boxes), self.P, 2))
        lo, hi = boxes[:, None, :, 0], boxes[:, None, :, 1]
        return np.clip(lo + u * (hi - lo), lo, hi)

    def _moments(self) -> None:
        self.mean, self.covariance, self.hull = _k.moments(self.X, self.W)

    def predict(self, distances, headings) -> None:
        """Move the particles with the odometry ``(n,)`` and compass ``(n,)`` radians."""
        d = check_vector("distances", distances, self.n)
        th = check_vector("headings", headings, self.n)
        if np.any(d < 0):
            raise ValueError("distances: measured distances must be >= 0")
        self._headings = th
        _k.propagate(self.X, d, th, self.distance_error, self.heading_error,
                     self._rng.random((self.n, self.P, 2)))

    def update(self, readings, boxes=None, flagged=None) -> np.ndarray:
        """Weigh by the readings ``(n, n)`` (bool, or 1 / 0 / -1 as :meth:`Team.update`),
        confine to ``boxes`` ``(n, 2, 2)`` (required when ``confine``), resample; returns
        the point estimates ``(n, 2)`` (also :attr:`mean`, :attr:`covariance`)."""
        vis = readings_matrix(readings, self.n, "readings")
        use = np.ones((self.n, self.n), dtype=bool)
        if flagged is not None:  # use[i, j]: the pair weighs robot i's particles
            f = np.asarray(flagged, dtype=bool)
            use &= ~f[None, :]  # never by a suspect partner; a suspect by trusted ones
        if self.partner == "mean":
            stand_in = np.broadcast_to(_k.moments(self.X, self.W)[0][:, None, :],
                                       self.X.shape).copy()
        else:
            stand_in = _k.paired(self.X, self._rng.random((self.n, self.P)))
        _k.weigh(self.X, self.W, stand_in, vis, use, self.edges, self.alpha, self.max_range,
                 self.half_fov, self._headings + self.mount, self.zone_range, self.zone_half)
        if self.confine:
            if boxes is None:
                raise ValueError("boxes: a confined point estimator needs the boxes")
            b = np.ascontiguousarray(boxes, dtype=np.float64)
            if b.shape != (self.n, 2, 2):
                raise ValueError(f"boxes: expected shape ({self.n}, 2, 2), got {b.shape}")
        else:
            b = np.zeros((0, 2, 2))
        # the set's likelihood per reading (its weights summed to 1 before the weighing),
        # averaged over the last steps: a set the readings keep contradicting is re-seeded
        k = _reading_counts(vis, use, self.half_fov >= math.pi)
        L = self.W.sum(axis=1)
        on = k > 0
        self._fit[on] = (FIT_DECAY * self._fit[on] + (1.0 - FIT_DECAY)
                         * np.log(np.maximum(L[on], 1e-300)) / k[on])
        stale = self._fit < math.log(FIT_FLOOR)
        self.last_reseeded = _k.confine(self.X, self.W, b, self._rng.random((self.n, self.P)))
        if self.confine and stale.any():
            self.last_reseeded |= stale
        gone = np.flatnonzero(self.last_reseeded)
        if len(gone):  # uniform in the box; without a box, the particles with equal weights
            if self.confine:
                self.X[gone] = self._uniform(b[gone])
            self.W[gone] = 1.0 / self.P
        self._fit[gone] = math.log(1.0 - self.alpha)
        self.reseeds += len(gone)
        self._moments()  # before resampling: the weighted set is the less noisy estimate
        self.resamples += int(_k.resample(self.X, self.W, self._rng.random(self.n),
                                          self.threshold).sum())
        return self.mean

    def step(self, distances, headings, readings, boxes=None, flagged=None) -> np.ndarray:
        """:meth:`predict` then :meth:`update`; the point estimates ``(n, 2)``."""
        self.predict(distances, headings)
        return self.update(readings, boxes, flagged)


def follow(point: PointEstimator, boxes, distances, headings, readings, flagged=None
           ) -> dict[str, np.ndarray]:
    """Run ``point`` over a finished run's boxes ``(K + 1, n, 2, 2)`` (the particles do not
    change the boxes, so this equals stepping it alongside the team): odometry and compass
    ``(K, n)``, ``readings(k)`` the ``(n, n)`` readings of step ``k >= 1``, ``flagged``
    ``(K + 1, n)``. Returns the :class:`~visloc.sim.run.RunResult` fields ``points``,
    ``covariances``, ``point_seconds``, ``point_inside``."""
    import time

    warm_up()
    B = np.asarray(boxes, dtype=np.float64)
    steps, n = B.shape[0] - 1, B.shape[1]
    pts, covs = np.empty((steps + 1, n, 2)), np.empty((steps + 1, n, 2, 2))
    secs = np.zeros(steps)
    pts[0], covs[0] = point.mean, point.covariance
    for k in range(1, steps + 1):
        t0 = time.perf_counter()
        point.step(distances[k - 1], headings[k - 1], readings(k), B[k],
                   None if flagged is None else flagged[k])
        secs[k - 1] = time.perf_counter() - t0
        pts[k], covs[k] = point.mean, point.covariance
    inside = np.all((B[..., 0] <= pts) & (pts <= B[..., 1]), axis=-1)
    return {"points": pts, "covariances": covs, "point_seconds": secs, "point_inside": inside}
