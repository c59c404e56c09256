"""Pose tracking of a team of robots from odometry, compass and visibility (paper Alg. 2).

::

    [x_i(k)] = f([x_i(k-1)], [u_i(k-1)])                 # predict: interval motion model
    for every pair (i, j):  seen     -> the model's "holds" contraction
                            not seen -> the model's "fails" contraction

:class:`Team` composes small pieces: a :class:`~visloc.estimate.motion.MotionModel`, an
observation model (a :class:`~visloc.core.separators.Separator`; the paper's is
:class:`~visloc.core.separators.Occlusion`), and an update schedule
(:mod:`visloc.estimate.update`: ``"fixpoint"``, the default, or the paper's sequential
``"paper"`` pass). It calls only the model's contractors and never looks inside it.
"""

from __future__ import annotations

import math

import numpy as np

from visloc.core.boxes import check_boxes
from visloc.core.interval import boxes_around, iadd
from visloc.core.priors import Prior
from visloc.core.separators import All, Separator
from visloc.estimate import update
from visloc.estimate.events import Inconsistency
from visloc.estimate.motion import MotionModel, check_vector

__all__ = ["Team", "Inconsistency", "MODES"]

MODES = ("fixpoint", "paper")


class Team:
    """The boxes of ``n`` robots and the estimator that tracks them.

    Parameters
    ----------
    boxes : ``(n, 2, 2)`` initial boxes (each must contain the robot's true position).
    inner, outer : ``(m, 2, 2)`` segments of ``E-`` and ``E+`` (or pass ``model``).
    model : a :class:`~visloc.core.separators.Separator` (default: occlusion by the map).
    mode : ``"fixpoint"`` (default) or ``"paper"``.
    distance_error : relative odometry bound ``e`` (default 0.01, ±1 %).
    heading_error : compass bound ``h`` in radians (default 1°).
    max_sweeps, tol : fixpoint stopping rule (sweeps; bound change in metres).
    prior : a :class:`~visloc.core.priors.Prior` (e.g. ``Region(bounds) & FreeSpace(rings)``)
        applied after every prediction and inside every update; ``None``: none (the paper).
    """

    def __init__(self, boxes, inner=None, outer=None, *, model: Separator | None = None,
                 mode: str = "fixpoint", distance_error: float = 0.01,
                 heading_error: float = math.radians(1.0), max_sweeps: int = 50,
                 tol: float = 1e-6, prior: Prior | None = None) -> None:
        boxes = check_boxes(boxes, "boxes", finite=True)
        if boxes.ndim != 3:
            raise ValueError(f"boxes: expected shape (n, 2, 2), got {boxes.shape}")
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
        if model is None:
            if inner is None or outer is None:
                raise ValueError("give inner and outer segments, or a model")
            model = All.occlusion(inner, outer)
        elif not isinstance(model, Separator):
            model = All([model])
        self.model = model
        self.mode = mode
        self.motion = MotionModel(distance_error, heading_error)
        self.max_sweeps = int(max_sweeps)
        self.tol = float(tol)
        if prior is not None and not isinstance(prior, Prior):
            raise ValueError(f"prior: expected a visloc.core.priors.Prior, got {prior!r}")
        self.prior = prior
        self._boxes = boxes
        if model.compiled:
            from visloc.core.warmup import warm_up

            warm_up()  # compile the kernels here, not inside the first timed iteration
        self.step = 0
        self.sweeps = 0  # sweeps used by the last fixpoint update
        self.inconsistencies: list[Inconsistency] = []

    @classmethod
    def around(cls, positions, half_width: float = 0.5, **kwargs) -> Team:
        """A team whose initial boxes are ``position ± half_width`` (paper: ±50 cm)."""
        return cls(boxes_around(np.asarray(positions, dtype=np.float64), half_width), **kwargs)

    @property
    def n(self) -> int:
        return len(self._boxes)

    @property
    def boxes(self) -> np.ndarray:
        """Current boxes ``(n, 2, 2)`` (a copy)."""
        return self._boxes.copy()

    @property
    def distance_error(self) -> float:
        return self.motion.distance_error

    @property
    def heading_error(self) -> float:
        return self.motion.heading_error

    # ----------------------------------------------------------------------- prediction
    def predict(self, distances, headings) -> np.ndarray:
        """Interval motion step ``[x] + [d] (cos [θ], sin [θ])`` (Algorithm 2, line 2).

        ``distances`` ``(n,)``: measured distances ``d~ >= 0``; ``headings`` ``(n,)``: measured
        headings ``θ~`` (radians). Returns the predicted boxes.
        """
        d = check_vector("distances", distances, self.n)
        th = check_vector("headings", headings, self.n)
        self._boxes = iadd(self._boxes, self.motion.displacement(d, th))
        self.step += 1
        if self.prior is not None:
            self._boxes, events = update.apply_prior(self._boxes, self.prior, self.step)
            self.inconsistencies.extend(events)
        return self.boxes

    # ----------------------------------------------------------------------- update
    def _matrix(self, visibility) -> np.ndarray:
        vis = np.asarray(visibility)
        if vis.shape != (self.n, self.n):
            raise ValueError(f"visibility: expected an ({self.n}, {self.n}) boolean matrix, "
                             f"got shape {vis.shape}")
        if vis.dtype != bool:
            if not np.all(np.isin(vis, (0, 1))):
                raise ValueError("visibility: entries must be booleans (True = i sees j)")
            vis = vis.astype(bool)
        return vis

    def update(self, visibility) -> list[Inconsistency]:
        """Contract all boxes with an ``(n, n)`` boolean visibility matrix (``[i, j]``: i sees j).

        Returns the inconsistencies found in this update (also appended to
        ``self.inconsistencies``).
        """
        vis = self._matrix(visibility)
        if self.mode == "paper":
            # the paper visits every ordered pair (i, j), i != j, with the reading of i about j
            I, J = np.nonzero(~np.eye(self.n, dtype=bool))
            self._boxes, events = update.sequential(self._boxes, I, J, vis[I, J], self.model,
                                                    step=self.step, prior=self.prior)
        else:
            # unordered pairs; where the two readings differ (a faulty sensor) both are applied
            I, J = np.triu_indices(self.n, 1)
            asym = vis[I, J] != vis[J, I]
            I, J, seen = (np.concatenate([I, I[asym]]), np.concatenate([J, J[asym]]),
                          np.concatenate([vis[I, J], vis[J, I][asym]]))
            self._boxes, events, self.sweeps = update.fixpoint(
                self._boxes, I, J, seen, self.model, step=self.step, tol=self.tol,
                max_sweeps=self.max_sweeps, prior=self.prior)
        self.inconsistencies.extend(events)
        return events
