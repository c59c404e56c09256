"""Simulator: random robot motion, exact true visibility, bounded sensor errors, runs.

Motion rule (one step, every robot, ``step_length`` = 20 cm by default): the heading does a
random walk, ``θ' = θ + N(0, σ²)`` (``σ = turn_sigma``, 0.3 rad); the move
``p' = p + L (cos θ', sin θ')`` is accepted when the whole path ``[p, p']`` stays at least
``clearance`` (10 cm) from every obstacle edge, ``p'`` stays ``clearance`` inside the region
and ``p'`` is outside the region enclosed by the outer segments. Otherwise up to
``tries - 1`` fresh uniformly random headings are tried (in a fixed order, so the random
stream does not depend on geometry); if none is admissible the robot stays put for that
step (true distance 0). Robots are points and may pass through each other.

Because ``clearance`` exceeds the outer margin, robots are never inside ``E+``: a blocked
line of sight between two robots then always crosses an outer segment, as the "not seen"
lemma needs (``E- ⊆ E`` gives the "seen" one for any positions outside the obstacles).

True visibility: robots ``i`` and ``j`` see each other iff the closed segment between them
meets no obstacle edge (both are outside every obstacle, so this is "meets no obstacle").
Exact: certified float orientation signs, and rational arithmetic where a sign is within its
rounding bound of 0 (:mod:`visloc.core.compiled.crossings`).

Cost: the edges are put in a grid once (:mod:`visloc.core.compiled.index`); each line of sight tests
only the edges of the cells it passes through (from one robot towards the other, stopping at
the first edge it certainly crosses), each move only the edges near its path, in compiled
loops over pairs (two threads) with memory linear in the number of pairs. The answers are
those of testing every edge: an edge that meets a line of sight or comes within the
clearance of a path has a point in a visited cell. (One difference from testing every edge
with float signs, of probability ~1e-16 per edge: an edge far from a path whose line is
within rounding of the path's no longer counts as touching it.) The tries of a step are
decided in rounds, try ``k`` only for the robots whose tries before ``k`` all failed: the
first admissible try, as before.

Sensors (the estimator's motion model, the paper's Section V-A): measured distance
``d̃ = d (1 + ε)``, ``|ε| <= distance_error``; measured heading ``θ̃ = θ + η``,
``|η| <= heading_error``. ``errors="uniform"`` draws ε, η uniformly in their bounds;
``errors="bounds"`` puts them at ``±bound`` with a random sign (nudged by at most an ulp
so that the realised error never exceeds the bound); ``errors="bias"`` draws one ε and one η
per robot uniformly in their bounds, at the first step, and keeps them for the whole run (a
miscalibrated wheel and compass: errors that do not average out). Initial boxes: true position
``± initial_halfwidth`` (50 cm) on each axis.

Randomness: ``numpy.random.SeedSequence(seed)`` spawns three independent streams
(initial positions, motion, sensor errors), so the same seed gives the same numbers and the
trajectories do not depend on ``errors`` or on whether visibility is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numba import njit

from visloc.core.compiled.crossings import hits_any, pair_hits
from visloc.core.compiled.geometry import orient_sign_scalar
from visloc.core.compiled.index import cell, grid_for, visit_column
from visloc.core.compiled.rounding import JIT, TRUE
from visloc.maps.environment import Environment

#: The sensor error models (``errors=``): see the module docstring.
ERRORS = ("uniform", "bounds", "bias")

__all__ = ["ERRORS", "Simulator", "Measurement", "true_visibility", "segments_hit_any",
           "characterization_violations"]

def segments_hit_any(a: np.ndarray, b: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """For each query segment ``[a_k, b_k]`` (``(p, 2)`` each): does it meet any of ``segs``?

    Closed-segment intersection, exact (:func:`visloc.core.compiled.crossings.hits_any`).
    """
    return hits_any(a, b, segs)


def true_visibility(positions: np.ndarray, obstacle_edges: np.ndarray) -> np.ndarray:
    """``(n, n)`` bool, True where the closed segment between robots meets no obstacle edge.

    Symmetric, with a True diagonal. Exact (:func:`visloc.core.compiled.crossings.pair_hits`).
    """
    pos = np.asarray(positions, dtype=np.float64)
    vis = ~pair_hits(pos, obstacle_edges)
    np.fill_diagonal(vis, True)
    return vis


def characterization_violations(env: Environment, positions: np.ndarray,
                                visibility: np.ndarray) -> list[tuple[int, int, str]]:
    """Pairs breaking the premises of the contractors: ``(i, j, "inner" | "outer")``.

    "inner": i sees j but the segment meets an inner segment; "outer": i does not see j but
    the segment meets no outer segment. Empty for a valid map and admissible positions.
    """
    pos = np.asarray(positions, dtype=np.float64)
    i, j = np.triu_indices(len(pos), 1)
    seen = np.asarray(visibility)[i, j]
    hits_inner = pair_hits(pos, env.inner)[i, j]
    hits_outer = pair_hits(pos, env.outer)[i, j]
    out = [(int(a), int(b), "inner") for a, b in zip(i[seen & hits_inner],
                                                   j[seen & hits_inner], strict=True)]
    out += [(int(a), int(b), "outer") for a, b in zip(i[~seen & ~hits_outer],
                                                    j[~seen & ~hits_outer], strict=True)]
    return out


# ----------------------------------------------------------------------------- clearance
# The float formulas are those the simulator always used, evaluated on the edges the grid
# gives instead of on all edges: the decisions are the same, because an edge left out is
# farther than the clearance plus a margin (1e-9 of the scale, far above the few ulps by
# which the formulas err) from the point or path, or reaches the ray of the even-odd test
# only to the left of the point by more than that margin.

@njit(**JIT)
def _point_segment_dist(px, py, cx, cy, qx, qy):
    """Float distance from ``p`` to segment ``[c, q]`` (``t`` clipped to ``[0, 1]``)."""
    ex, ey = qx - cx, qy - cy
    wx, wy = px - cx, py - cy
    den = ex * ex + ey * ey
    t = (wx * ex + wy * ey) / (den if den > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(wx - t * ex, wy - t * ey)


@njit(**JIT)
def _box_cells(xlo, xhi, ylo, yhi, geo, dims):
    nx, ny = dims[0], dims[1]
    return (cell(xlo, geo[0], geo[3], nx), cell(xhi, geo[0], geo[3], nx),
            cell(ylo, geo[1], geo[3], ny), cell(yhi, geo[1], geo[3], ny))


@njit(**JIT)
def _point_free(px, py, c, segs, geo, dims, start, items, stamp, gen, buf):
    """``p`` at least ``c`` from every edge, and outside the edges' polygons (even-odd).
    The edges come from the grid walk (:func:`visloc.core.compiled.index.visit_column`; ``buf``
    ``(m,)`` int64 scratch)."""
    mu = 2.0 * max(geo[4], 1e-9 * (1.0 + max(abs(px), abs(py))))
    c0, c1, r0, r1 = _box_cells(px - c - mu, px + c + mu, py - c - mu, py + c + mu, geo, dims)
    gen += 1
    for cx in range(c0, c1 + 1):
        for u in range(visit_column(cx, r0, r1, TRUE, dims, start, items, stamp, gen, buf,
                                    np.int64(0))):
            e = buf[u]
            if not (_point_segment_dist(px, py, segs[e, 0, 0], segs[e, 0, 1], segs[e, 1, 0],
                                        segs[e, 1, 1]) >= c):
                return False, gen
    # even-odd: edges crossing the ray from p to +x
    gen += 1
    cy = cell(py, geo[1], geo[3], dims[1])
    crossings = 0
    for cx in range(cell(px - mu, geo[0], geo[3], dims[0]), dims[0]):
        for u in range(visit_column(cx, cy, cy, TRUE, dims, start, items, stamp, gen, buf,
                                    np.int64(0))):
            e = buf[u]
            x1, y1, x2, y2 = segs[e, 0, 0], segs[e, 0, 1], segs[e, 1, 0], segs[e, 1, 1]
            if (y1 > py) != (y2 > py):
                xc = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
                if px < xc:
                    crossings += 1
    return crossings % 2 == 0, gen


@njit(**JIT)
def _admissible(P, bounds, c, segs, geo, dims, start, items):
    """The compiled part of :meth:`Simulator.admissible` (all but the E+ region)."""
    ok = np.empty(P.shape[0], np.bool_)
    stamp = np.zeros(segs.shape[0], np.int64)
    buf = np.empty(segs.shape[0], np.int64)
    gen = np.int64(0)  # a value, not a literal (visloc.core.compiled.rounding.TRUE)
    for k in range(P.shape[0]):
        px, py = P[k, 0], P[k, 1]
        ok[k] = (px >= bounds[0] + c and px <= bounds[2] - c and py >= bounds[1] + c
                 and py <= bounds[3] - c)
        if ok[k] and segs.shape[0]:
            ok[k], gen = _point_free(px, py, c, segs, geo, dims, start, items, stamp, gen, buf)
    return ok


@njit(**JIT)
def _path_clear(A, B, c, segs, geo, dims, start, items):
    """``(k,)``: path ``[A_k, B_k]`` stays at least ``c`` from every edge (float distances
    of the endpoints to the edges and of the edges' endpoints to the path; 0 where the
    orientation signs say the two cross, or cannot tell)."""
    ok = np.ones(A.shape[0], np.bool_)
    stamp = np.zeros(segs.shape[0], np.int64)
    buf = np.empty(segs.shape[0], np.int64)
    gen = 0
    for k in range(A.shape[0]):
        ax, ay, bx, by = A[k, 0], A[k, 1], B[k, 0], B[k, 1]
        s = max(max(abs(ax), abs(ay)), max(abs(bx), abs(by)))
        mu = 2.0 * max(geo[4], 1e-9 * (1.0 + s))
        c0, c1, r0, r1 = _box_cells(min(ax, bx) - c - mu, max(ax, bx) + c + mu,
                                    min(ay, by) - c - mu, max(ay, by) + c + mu, geo, dims)
        gen += 1
        for cx in range(c0, c1 + 1):
            for u in range(visit_column(cx, r0, r1, TRUE, dims, start, items, stamp, gen, buf,
                                        np.int64(0))):
                e = buf[u]
                ex, ey, fx, fy = segs[e, 0, 0], segs[e, 0, 1], segs[e, 1, 0], segs[e, 1, 1]
                cross = (orient_sign_scalar(ax, ay, bx, by, ex, ey)
                         * orient_sign_scalar(ax, ay, bx, by, fx, fy) <= 0
                         and orient_sign_scalar(ex, ey, fx, fy, ax, ay)
                         * orient_sign_scalar(ex, ey, fx, fy, bx, by) <= 0)
                if cross:
                    d = 0.0
                else:
                    d = min(min(_point_segment_dist(ax, ay, ex, ey, fx, fy),
                                _point_segment_dist(bx, by, ex, ey, fx, fy)),
                            min(_point_segment_dist(ex, ey, ax, ay, bx, by),
                                _point_segment_dist(fx, fy, ax, ay, bx, by)))
                if not (d >= c):
                    ok[k] = False
                    break
            if not ok[k]:
                break
    return ok


# ----------------------------------------------------------------------------- simulator

@dataclass(frozen=True)
class Measurement:
    """Odometry and compass readings for one move, with the truth they came from."""

    distances: np.ndarray  #: measured d̃ (n,)
    headings: np.ndarray  #: measured θ̃ (n,) radians
    true_distances: np.ndarray  #: d (n,)
    true_headings: np.ndarray  #: θ (n,)


class Simulator:
    """Ground truth and sensors for ``robots`` point robots in ``env`` (see module docstring).

    >>> sim = Simulator(env, robots=8, seed=0)
    >>> boxes0 = sim.initial_boxes()
    >>> m = sim.step()            # moves the robots; m.distances, m.headings for Team.predict
    >>> vis = sim.visibility()    # true (n, n) visibility at the new positions
    """

    def __init__(self, env: Environment, robots: int = 8, seed: int | None = 0, *,
                 errors: str = "uniform", step_length: float = 0.2, clearance: float = 0.1,
                 distance_error: float = 0.01, heading_error: float = float(np.deg2rad(1.0)),
                 initial_halfwidth: float = 0.5, turn_sigma: float = 0.3, tries: int = 24):
        if robots < 1:
            raise ValueError(f"robots must be >= 1, got {robots}")
        if errors not in ERRORS:
            raise ValueError(f"errors must be one of {ERRORS}, got {errors!r}")
        self.env = env
        self.n = int(robots)
        self.errors = errors
        self.step_length = float(step_length)
        self.clearance = float(clearance)
        self.distance_error = float(distance_error)
        self.heading_error = float(heading_error)
        self.initial_halfwidth = float(initial_halfwidth)
        self.turn_sigma = float(turn_sigma)
        self.tries = int(tries)
        self.edges = np.ascontiguousarray(env.obstacle_edges, dtype=np.float64).reshape(-1, 2, 2)
        self._grid = grid_for(self.edges).args()[:4]
        self._region = None
        if len(env.outer):
            import shapely

            self._region = env.solid_region()
            shapely.prepare(self._region)
        ss = np.random.SeedSequence(seed)
        r_init, r_move, r_noise = (np.random.default_rng(s) for s in ss.spawn(3))
        self._rng_move, self._rng_noise = r_move, r_noise
        self.k = 0
        self.positions = self._initial_positions(r_init)
        self.headings_true = r_init.uniform(-np.pi, np.pi, self.n)

    # -- admissibility
    def admissible(self, points: np.ndarray) -> np.ndarray:
        """Points at least ``clearance`` from edges and region border, outside E and E+."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        b, c = self.env.bounds, self.clearance
        ok = _admissible(np.ascontiguousarray(p), np.asarray(b, dtype=np.float64), float(c),
                         self.edges, *self._grid)
        if self._region is not None:
            import shapely

            idx = np.flatnonzero(ok)
            ok[idx] = ~shapely.intersects_xy(self._region, p[idx, 0], p[idx, 1])
        return ok

    def _moves_ok(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Moves ``start -> end`` ``(k, 2)`` that the motion rule accepts."""
        ok = self.admissible(end)
        if len(self.edges):
            idx = np.flatnonzero(ok)
            ok[idx] = _path_clear(np.ascontiguousarray(start[idx]),
                                  np.ascontiguousarray(end[idx]), self.clearance, self.edges,
                                  *self._grid)
        return ok

    def _initial_positions(self, rng: np.random.Generator) -> np.ndarray:
        b, c = self.env.bounds, self.clearance
        out = np.zeros((0, 2))
        for _ in range(1000):
            cand = np.column_stack([rng.uniform(b[0] + c, b[2] - c, 4 * self.n),
                                    rng.uniform(b[1] + c, b[3] - c, 4 * self.n)])
            out = np.concatenate([out, cand[self.admissible(cand)]])
            if len(out) >= self.n:
                return out[: self.n].copy()
        raise ValueError(f"{self.env.name}: could not place {self.n} robots in the free space")

    # -- public API
    def initial_boxes(self) -> np.ndarray:
        """``(n, 2, 2)``: true initial position ``± initial_halfwidth`` on each axis."""
        h = self.initial_halfwidth
        return np.stack([self.positions - h, self.positions + h], axis=2)

    def visibility(self) -> np.ndarray:
        """True ``(n, n)`` visibility at the current positions (exact)."""
        return true_visibility(self.positions, self.edges)

    def step(self) -> Measurement:
        """Move every robot one step (motion rule above) and return the sensor readings."""
        n, K, L = self.n, self.tries, self.step_length
        rng = self._rng_move
        cand = np.empty((n, K))
        cand[:, 0] = self.headings_true + rng.normal(0.0, self.turn_sigma, n)
        cand[:, 1:] = rng.uniform(-np.pi, np.pi, (n, K - 1))
        cand = (cand + np.pi) % (2 * np.pi) - np.pi
        start = np.repeat(self.positions, K, axis=0)
        end = start + L * np.column_stack([np.cos(cand.ravel()), np.sin(cand.ravel())])
        end = end.reshape(n, K, 2)
        choice = np.full(n, -1)
        todo = np.arange(n)
        for k in range(K):  # try k for the robots whose earlier tries all failed
            if len(todo) == 0:
                break
            ok = self._moves_ok(self.positions[todo], end[todo, k])
            choice[todo[ok]] = k
            todo = todo[~ok]
        moved = choice >= 0
        choice = np.maximum(choice, 0)
        theta = np.where(moved, cand[np.arange(n), choice], self.headings_true)
        d = np.where(moved, L, 0.0)
        new = end[np.arange(n), choice]
        self.positions = np.where(moved[:, None], new, self.positions)
        self.headings_true = theta
        self.k += 1
        dm, hm = self._measure(d, theta)
        return Measurement(distances=dm, headings=hm, true_distances=d, true_headings=theta)

    def _measure(self, d: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``d̃ = d (1 + ε)``, ``θ̃ = θ + η`` with the realised ``|ε|``, ``|η|`` within bounds."""
        rng, n = self._rng_noise, self.n
        de, he = self.distance_error, self.heading_error
        if self.errors == "uniform":
            eps = rng.uniform(-de, de, n)
            eta = rng.uniform(-he, he, n)
        elif self.errors == "bias":  # drawn once, on the first step: constant over the run
            if getattr(self, "_bias", None) is None:
                self._bias = (rng.uniform(-de, de, n), rng.uniform(-he, he, n))
            eps, eta = self._bias
        else:
            eps = de * rng.choice([-1.0, 1.0], n)
            eta = he * rng.choice([-1.0, 1.0], n)
        dm = d * (1.0 + eps)
        hm = theta + eta
        # Rounding may push a realised error a hair past its bound: check exactly, pull back.
        for k in np.flatnonzero(np.abs(np.abs(eps) - de) <= 1e-9 * de):
            fd, fb = Fraction(float(d[k])), Fraction(de)
            while abs(Fraction(float(dm[k])) - fd) > fb * fd:
                dm[k] = np.nextafter(dm[k], d[k])
        for k in np.flatnonzero(np.abs(np.abs(eta) - he) <= 1e-9 * he):
            ft, fb = Fraction(float(theta[k])), Fraction(he)
            while abs(Fraction(float(hm[k])) - ft) > fb:
                hm[k] = np.nextafter(hm[k], theta[k])
        return dm, hm
