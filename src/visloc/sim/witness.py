"""Witnesses: trajectories other than the truth that every sound estimator must keep.

A *witness* for robot ``i`` is a trajectory ``g(0..k)`` that, the other robots at their
true positions, agrees with all the data up to step ``k`` under the estimator's assumptions:

- it starts at the truth (inside the initial box);
- each move is one the odometry and compass allow (:mod:`visloc.estimate.motion`):
  ``g(k) - g(k-1) = d (cos θ, sin θ)``, ``d ∈ [d~ / (1 + e), d~ / (1 - e)]``,
  ``θ ∈ [θ~ - h, θ~ + h]``;
- ``g(k)`` lies strictly inside the region, outside the obstacles and outside the solid
  region robots never enter (:meth:`~visloc.maps.environment.Environment.solid_region`);
- at every step, in the world where robot ``i`` stands at ``g(k)``, at most ``q`` of the pair
  readings that involve each robot are wrong (``Team(outliers=q)``'s assumption; true
  visibility is the clear line of sight, exact). A missing reading, and a pair whose two
  readings differ, agree with anything, as in the estimator.

The data cannot tell that world from the real one, so **the box of every estimator that is
sound under these assumptions contains** ``g(k)``. Witnesses are a test of soundness
stronger than the truth's containment (they run along the boundary of what the data allow)
and, with the truth, inner points of the tightest sound box: the width of their hull is a
lower bound on the width any sound estimator can reach (an oracle for tightness).

They are built greedily: one per robot and direction (``+x, -x, +y, -y``); at each step it
takes, of a ``grid`` x ``grid`` set of allowed moves (the bounds shrunk by a relative 1e-9),
the consistent one farthest in its direction; one with no consistent move ends, and a new one
starts at the truth. Only the plain visibility sensor is supported (no range or field of
view).
"""

from __future__ import annotations

import math

import numpy as np

from visloc.core.compiled.crossings import hits_any
from visloc.estimate import update
from visloc.estimate.motion import check_vector
from visloc.maps.environment import Environment

__all__ = ["DIRECTIONS", "Witnesses", "pair_readings"]

#: The directions the witnesses of a robot push towards, ``(4, 2)``: +x, -x, +y, -y.
DIRECTIONS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])

_SHRINK = 1e-9  # the allowed moves' bounds, shrunk so that float rounding stays inside


def pair_readings(readings: np.ndarray) -> np.ndarray:
    """``(n, n)`` int8, symmetric: the reading of each pair as the estimator applies it,
    ``1`` seen, ``0`` not seen, ``-1`` none (both readings missing, or they differ; the
    diagonal). ``readings`` ``(n, n)``: bool, or int ``1``/``0``/``-1`` (``[i, j]``: i about j).
    """
    r = np.asarray(readings).astype(np.int8)
    p = update.pair_readings(r)  # the estimator's own rule
    out = np.full(r.shape, -1, dtype=np.int8)
    out[p.I, p.J] = out[p.J, p.I] = p.seen
    return out


class Witnesses:
    """The witnesses of a team (module docstring), stepped along a run.

    ``Witnesses(env, outliers=q)`` is a :func:`~visloc.sim.run.simulate` callback: called
    with each :class:`~visloc.sim.run.Frame` it starts at step 0 (at the initial boxes'
    sides), steps with the frame's odometry and readings, and checks the frame's boxes.
    :meth:`start` and :meth:`step` do the same from plain arrays.

    Parameters
    ----------
    env : the map (its obstacles, region and solid region).
    outliers : ``q``, the wrong pair readings per robot and step the worlds may have.
    distance_error, heading_error : the motion model's bounds ``e`` and ``h`` (radians).
    grid : moves tried per step: ``grid`` distances x ``grid`` headings.

    Attributes
    ----------
    positions : ``(n, 4, 2)`` the witnesses at the current step (``[i, d]``: robot ``i``'s,
        pushing towards ``DIRECTIONS[d]``).
    restarts : ``(n, 4)`` how many times each witness ended and started again at the truth.
    outside : witness-steps found outside their robot's box (frames only; 0 for a sound
        estimator).
    widths : per frame, ``(n, 2)`` the widths of the hull of each robot's truth and
        witnesses: lower bounds on any sound box's widths.
    """

    def __init__(self, env: Environment, *, outliers: int = 0,
                 distance_error: float = 0.01, heading_error: float = math.radians(1.0),
                 grid: int = 3) -> None:
        import shapely

        if not isinstance(outliers, (int, np.integer)) or outliers < 0:
            raise ValueError(f"outliers: expected an integer >= 0, got {outliers!r}")
        if not isinstance(grid, (int, np.integer)) or grid < 2:
            raise ValueError(f"grid: expected an integer >= 2, got {grid!r}")
        if not 0 <= distance_error < 1 or not 0 <= heading_error < math.pi:
            raise ValueError(f"distance_error, heading_error: expected 0 <= e < 1 and "
                             f"0 <= h < pi, got {distance_error}, {heading_error}")
        self.q = int(outliers)
        self.e, self.h = float(distance_error), float(heading_error)
        self.bounds = np.asarray(env.bounds, dtype=np.float64)
        self.edges = env.obstacle_edges
        parts = [env.solid_region()] if env.robots_outside_outer else []
        parts += [shapely.Polygon(p) for p in env.obstacles]
        self.forbidden = shapely.union_all(parts) if parts else shapely.Polygon()
        shapely.prepare(self.forbidden)
        t = np.linspace(0.0, 1.0, int(grid))
        self._t = np.stack(np.meshgrid(t, t, indexing="ij"), -1).reshape(-1, 2)  # (C, 2)
        self.n = 0
        self.positions = np.zeros((0, len(DIRECTIONS), 2))
        self.restarts = np.zeros((0, len(DIRECTIONS)), dtype=np.int64)
        self.outside = 0
        self.widths: list[np.ndarray] = []

    def start(self, truth, boxes=None) -> np.ndarray:
        """Start at step 0: at the truth ``(n, 2)``, or, given the initial ``boxes``
        ``(n, 2, 2)`` (which hold the truth; no reading at step 0), at the side of its box
        each witness pushes towards. Returns :attr:`positions`."""
        truth = _points("truth", truth)
        self.n = len(truth)
        self.positions = np.repeat(truth[:, None, :], len(DIRECTIONS), axis=1)
        self.restarts = np.zeros((self.n, len(DIRECTIONS)), dtype=np.int64)
        if boxes is not None:
            bx = np.asarray(boxes, dtype=np.float64)
            if bx.shape != (self.n, 2, 2) or not np.all(
                    (bx[..., 0] <= truth) & (truth <= bx[..., 1])):
                raise ValueError(f"boxes: expected ({self.n}, 2, 2) boxes holding the truth")
            m = (bx[:, :, 1] - bx[:, :, 0]) * _SHRINK
            for d, u in enumerate(DIRECTIONS):
                a = int(np.flatnonzero(u)[0])
                self.positions[:, d, a] = (bx[:, a, 1] - m[:, a] if u[a] > 0
                                           else bx[:, a, 0] + m[:, a])
        return self.positions.copy()

    def __call__(self, frame) -> None:
        """Follow a run: :meth:`start` at step 0, :meth:`step` after, then count the
        witnesses outside the frame's boxes and record the widths."""
        if frame.step == 0:
            g = self.start(frame.truth, frame.boxes)
        else:
            m = frame.measurement
            g = self.step(frame.truth, m.distances, m.headings, frame.readings)
        box = np.asarray(frame.boxes, dtype=np.float64)
        inside = np.all((box[:, None, :, 0] <= g) & (g <= box[:, None, :, 1]), axis=-1)
        self.outside += int((~inside).sum())
        pts = np.concatenate([g, np.asarray(frame.truth)[:, None]], axis=1)
        self.widths.append(pts.max(axis=1) - pts.min(axis=1))

    def moves(self, distances, headings) -> np.ndarray:
        """``(n, C, 2)``: the moves tried for each robot, ``C = grid²``, from the measured
        distances and headings ``(n,)`` of a step, all inside the allowed set."""
        d = check_vector("distances", distances, self.n)
        th = check_vector("headings", headings, self.n)
        if np.any(d < 0):
            raise ValueError("distances: measured distances must be >= 0")
        lo = d / (1.0 + self.e) * (1.0 + _SHRINK)
        hi = d / (1.0 - self.e) * (1.0 - _SHRINK)
        hh = self.h * (1.0 - _SHRINK)
        dist = lo[:, None] + (hi - lo)[:, None] * self._t[None, :, 0]
        ang = th[:, None] - hh + 2.0 * hh * self._t[None, :, 1]
        return np.stack([dist * np.cos(ang), dist * np.sin(ang)], axis=-1)

    def step(self, truth, distances, headings, readings) -> np.ndarray:
        """Move the witnesses by one step: true positions ``(n, 2)`` after the step, the
        measured ``distances`` and ``headings`` ``(n,)`` of its move and the step's
        ``readings`` ``(n, n)``. Returns :attr:`positions` ``(n, 4, 2)``."""
        import shapely

        n, D = self.n, len(DIRECTIONS)
        if n == 0:
            raise ValueError("step: call start first")
        truth = _points("truth", truth, n)
        rd = pair_readings(update.readings_matrix(readings, n, "readings"))
        cand = self.positions[:, :, None, :] + self.moves(distances, headings)[:, None]
        C = cand.shape[2]
        b = self.bounds
        ok = ((cand[..., 0] > b[0]) & (cand[..., 0] < b[2]) & (cand[..., 1] > b[1])
              & (cand[..., 1] < b[3]))
        ok &= ~shapely.intersects_xy(self.forbidden, cand[..., 0], cand[..., 1])
        # lines of sight from every candidate of robot i to every robot j (j = i ignored)
        a = np.broadcast_to(cand[:, :, :, None, :], (n, D, C, n, 2))
        z = np.broadcast_to(truth[None, None, None, :, :], (n, D, C, n, 2))
        seen = (~hits_any(a.reshape(-1, 2), z.reshape(-1, 2), self.edges)).reshape(n, D, C, n)
        true_seen = ~_pair_hits(truth, self.edges)
        ref = rd[:, None, None, :]  # robot i's pair readings, against each candidate's view
        wrong = (ref >= 0) & (ref != seen)  # (n, D, C, n): pair (i, j) wrong in i's world
        base = (rd >= 0) & (rd != true_seen)  # pairs wrong in the true world
        ok &= wrong.sum(axis=-1) <= self.q  # robot i
        others = base.sum(axis=1)[None, None, None, :] - base[:, None, None, :] + wrong
        mask = ~np.eye(n, dtype=bool)[:, None, None, :]
        ok &= np.all((others <= self.q) | ~mask, axis=-1)  # every other robot j
        score = np.where(ok, np.einsum("idck,dk->idc", cand, DIRECTIONS), -np.inf)
        best = np.argmax(score, axis=-1)
        new = np.take_along_axis(cand, best[:, :, None, None], axis=2)[:, :, 0]
        dead = ~np.take_along_axis(ok, best[:, :, None], axis=2)[:, :, 0]
        new[dead] = np.broadcast_to(truth[:, None, :], (n, D, 2))[dead]
        self.restarts += dead
        self.positions = new
        return new.copy()


def _pair_hits(pos: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """``(n, n)`` bool: the segment between robots i and j meets an edge (diagonal False)."""
    from visloc.core.compiled.crossings import pair_hits

    out = pair_hits(pos, edges)
    np.fill_diagonal(out, False)
    return out


def _points(name: str, value, n: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an (n, 2) array of positions, got {value!r}") \
            from None
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and len(arr) != n):
        want = "(n, 2)" if n is None else f"({n}, 2)"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: positions must be finite")
    return arr
