"""Pose tracking of a team of robots from odometry, compass and visibility (paper Alg. 2).

::

    [x_i(k)] = f([x_i(k-1)], [u_i(k-1)])                 # predict: interval motion model
    for every pair (i, j):  seen     -> C_V   over E-    # update: contract the boxes
                            not seen -> C_notV over E+

Motion (DESIGN.md s. 5): ``x(k+1) = x(k) + d (cos θ, sin θ)``; a measured distance
``d~ = d (1 + ε)``, ``|ε| <= distance_error``, gives ``d ∈ [d~ / (1 + e), d~ / (1 - e)]``; a
measured heading ``θ~`` gives ``θ ∈ [θ~ - h, θ~ + h]``.

Two update modes:

- ``"fixpoint"`` (default): all pairs are contracted at once from the same boxes, the results
  are intersected per robot, and sweeps repeat (only over pairs whose boxes changed) until no
  bound moves by more than ``tol`` or ``max_sweeps`` is reached. Sound, vectorized over pairs
  and segments, and at least as tight as one sequential pass.
- ``"paper"``: the paper's single sequential pass over the ordered pairs ``(i, j)``, ``i != j``,
  each contraction seeing the boxes already contracted (a Python loop over pairs, vectorized
  over segments).

Inconsistency: when a contraction empties a box, the data contradict the model (wrong map,
faulty sensor, error bounds too small). The robot's box is then reset to its *predicted* box
for this step (sound if the motion model holds), it takes no further part in this step's
update, and an :class:`Inconsistency` naming the step, the robot and the pair is recorded in
``Team.inconsistencies`` and returned by :meth:`Team.update`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .interval import (
    add_down,
    add_up,
    boxes_around,
    canonical,
    iadd,
    icos,
    idiv,
    imul,
    interval,
    is_empty,
    isin,
    sub_down,
    sub_up,
)
from .observation import VisibilityModel

__all__ = ["Team", "Inconsistency", "MODES"]

MODES = ("fixpoint", "paper")


@dataclass(frozen=True)
class Inconsistency:
    """A box emptied by contraction at ``step`` for ``robot``, while processing ``pair``."""

    step: int
    robot: int
    pair: tuple[int, int]
    seen: bool

    @property
    def reason(self) -> str:
        i, j = self.pair
        what = "sees" if self.seen else "does not see"
        return (f"step {self.step}: robot {self.robot}'s box became empty ({i} {what} {j} "
                f"contradicts the boxes and the map); kept its predicted box")


def _check_vector(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == ():
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},) (one value per robot), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got {arr.tolist()}")
    return arr


class Team:
    """The boxes of ``n`` robots and the estimator that tracks them.

    Parameters
    ----------
    boxes : ``(n, 2, 2)`` initial boxes (each must contain the robot's true position).
    inner, outer : ``(m, 2, 2)`` segments of ``E-`` and ``E+`` (or pass ``model``).
    model : a :class:`~visloc.observation.VisibilityModel` (default: occlusion only).
    mode : ``"fixpoint"`` (default) or ``"paper"``.
    distance_error : relative odometry bound ``e`` (default 0.01, ±1 %).
    heading_error : compass bound ``h`` in radians (default 1°).
    max_sweeps, tol : fixpoint stopping rule (sweeps; bound change in metres).
    """

    def __init__(self, boxes, inner=None, outer=None, *, model: VisibilityModel | None = None,
                 mode: str = "fixpoint", distance_error: float = 0.01,
                 heading_error: float = math.radians(1.0), max_sweeps: int = 50,
                 tol: float = 1e-6) -> None:
        boxes = np.array(boxes, dtype=np.float64)
        if boxes.ndim != 3 or boxes.shape[1:] != (2, 2):
            raise ValueError(f"boxes: expected shape (n, 2, 2), got {boxes.shape}")
        if np.any(is_empty(boxes)) or not np.all(np.isfinite(boxes)):
            raise ValueError("boxes: every initial box must be finite and non-empty")
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
        if not 0 <= distance_error < 1:
            raise ValueError(f"distance_error: expected 0 <= e < 1, got {distance_error}")
        if not 0 <= heading_error < math.pi:
            raise ValueError(f"heading_error: expected 0 <= h < pi radians, got {heading_error}")
        if model is None:
            if inner is None or outer is None:
                raise ValueError("give inner and outer segments, or a model")
            model = VisibilityModel.occlusion(inner, outer)
        self.model = model
        self.mode = mode
        self.distance_error = float(distance_error)
        self.heading_error = float(heading_error)
        self.max_sweeps = int(max_sweeps)
        self.tol = float(tol)
        self._boxes = boxes
        if self._compiled() is not None:
            from .contractors import warm_up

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

    # ----------------------------------------------------------------------- prediction
    def predict(self, distances, headings) -> np.ndarray:
        """Interval motion step: ``[x] + [d] (cos [θ], sin [θ])`` (DESIGN.md s. 5).

        ``distances`` ``(n,)``: measured distances ``d~ >= 0``; ``headings`` ``(n,)``: measured
        headings ``θ~`` (radians). Returns the predicted boxes.
        """
        d = _check_vector("distances", distances, self.n)
        th = _check_vector("headings", headings, self.n)
        if np.any(d < 0):
            raise ValueError("distances: measured distances must be >= 0")
        e, h = self.distance_error, self.heading_error
        one_plus = interval(add_down(1.0, e), add_up(1.0, e))
        one_minus = interval(sub_down(1.0, e), sub_up(1.0, e))
        dist = np.stack([idiv(interval(d), one_plus)[..., 0],
                         idiv(interval(d), one_minus)[..., 1]], axis=-1)
        theta = np.stack([sub_down(th, h), add_up(th, h)], axis=-1)
        step = np.stack([imul(dist, icos(theta)), imul(dist, isin(theta))], axis=-2)
        self._boxes = iadd(self._boxes, step)
        self.step += 1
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
            events = self._update_paper(I, J, vis[I, J])
        else:
            # unordered pairs; where the two readings differ (a faulty sensor) both are applied
            I, J = np.triu_indices(self.n, 1)
            asym = vis[I, J] != vis[J, I]
            I, J, seen = (np.concatenate([I, I[asym]]), np.concatenate([J, J[asym]]),
                          np.concatenate([vis[I, J], vis[J, I][asym]]))
            events = self._update_fixpoint(I, J, seen)
        self.inconsistencies.extend(events)
        return events

    def _contract(self, B1, B2, seen):
        """Contract pair batches ``B1, B2`` ``(p, 2, 2)`` by their readings ``seen`` ``(p,)``."""
        kernels = self._compiled()
        if kernels is not None:  # the same contractions, compiled (identical boxes)
            from .interval import rounds_to_nearest

            occ = self.model.conditions[0]
            return kernels.contract_pairs(np.ascontiguousarray(B1), np.ascontiguousarray(B2),
                                          np.ascontiguousarray(seen, dtype=np.bool_),
                                          occ.inner, occ.outer, rounds_to_nearest())
        R1, R2 = B1.copy(), B2.copy()
        if seen.any():
            R1[seen], R2[seen] = self.model.contract_seen(B1[seen], B2[seen])
        if (~seen).any():
            R1[~seen], R2[~seen] = self.model.contract_unseen(B1[~seen], B2[~seen])
        return canonical(R1), canonical(R2)

    def _update_fixpoint(self, I, J, seen) -> list[Inconsistency]:
        predicted = self._boxes.copy()
        boxes = self._boxes.copy()
        frozen = np.zeros(self.n, dtype=bool)
        active = np.ones(len(I), dtype=bool)
        events: list[Inconsistency] = []
        self.sweeps = 0
        while active.any() and self.sweeps < self.max_sweeps:
            self.sweeps += 1
            sel = np.flatnonzero(active & ~frozen[I] & ~frozen[J])
            if len(sel) == 0:
                break
            R1, R2 = self._contract(boxes[I[sel]], boxes[J[sel]], seen[sel])
            new = boxes.copy()
            idx = np.concatenate([I[sel], J[sel]])
            res = np.concatenate([R1, R2])
            np.maximum.at(new[:, :, 0], idx, res[:, :, 0])
            np.minimum.at(new[:, :, 1], idx, res[:, :, 1])
            dead = np.flatnonzero(is_empty(new))
            if len(dead):
                bad = is_empty(res)
                for r in dead:
                    mine = idx == r  # the first pair that emptied r, else the first r is in
                    k = int(np.argmax(mine & bad)) if np.any(mine & bad) else int(np.argmax(mine))
                    s = sel[k % len(sel)]
                    events.append(Inconsistency(self.step, int(r), (int(I[s]), int(J[s])),
                                                bool(seen[s])))
                new[dead] = predicted[dead]
                frozen[dead] = True
            changed = np.any(np.abs(new - boxes) > self.tol, axis=(1, 2)) & ~frozen
            boxes = new
            active = changed[I] | changed[J]
        self._boxes = boxes
        return events

    def _compiled(self):
        """The compiled kernels, when they compute exactly what the NumPy code does: Numba
        backend, and the paper's model (one occlusion condition, pruned, one round)."""
        from . import contractors
        from .observation import Occlusion

        conds = self.model.conditions
        if (contractors.get_backend() != "numba" or len(conds) != 1
                or type(conds[0]) is not Occlusion or not conds[0].prune
                or conds[0].rounds != 1):
            return None
        return contractors._KERNELS

    def _update_paper(self, I, J, seen) -> list[Inconsistency]:
        predicted = self._boxes.copy()
        boxes = self._boxes
        frozen = np.zeros(self.n, dtype=bool)
        events: list[Inconsistency] = []
        kernels = self._compiled()
        if kernels is not None:  # the same pass, compiled (identical boxes; see test_backends)
            from .interval import rounds_to_nearest

            occ = self.model.conditions[0]
            ev = np.zeros((2 * len(I), 2), dtype=np.int64)
            ne = kernels.paper_pass(boxes, predicted, I.astype(np.int64), J.astype(np.int64),
                        seen.astype(np.bool_), occ.inner, occ.outer, rounds_to_nearest(),
                        frozen, ev)
            for k, r in ev[:ne].tolist():
                events.append(Inconsistency(self.step, int(r), (int(I[k]), int(J[k])),
                                            bool(seen[k])))
            self._boxes = boxes
            return events
        for i, j, s in zip(I.tolist(), J.tolist(), seen.tolist(), strict=True):
            if frozen[i] or frozen[j]:
                continue
            r1, r2 = self._contract(boxes[[i]], boxes[[j]], np.array([s]))
            for r, box in ((i, r1[0]), (j, r2[0])):
                if is_empty(box):
                    events.append(Inconsistency(self.step, int(r), (int(i), int(j)), bool(s)))
                    frozen[r] = True
                    box = predicted[r]
                boxes[r] = box
        self._boxes = boxes
        return events
