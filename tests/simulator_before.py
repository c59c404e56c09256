"""The simulator as it was before issue 15 (vectorized NumPy, memory n**2 m): the oracle of
``test_scale.py`` for the compiled simulator (same trajectories, same visibility). Kept
verbatim apart from this docstring.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from visloc.core.compiled.geometry import orient_sign, segments_cross
from visloc.maps.environment import Environment

__all__ = ["Simulator", "Measurement", "true_visibility", "segments_hit_any",
           "characterization_violations"]

def segments_hit_any(a: np.ndarray, b: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """For each query segment ``[a_k, b_k]`` (``(p, 2)`` each): does it meet any of ``segs``?

    Closed-segment intersection, exact (:func:`visloc.core.compiled.geometry.segments_cross`).
    """
    return segments_cross(a, b, segs).any(axis=1)


def true_visibility(positions: np.ndarray, obstacle_edges: np.ndarray) -> np.ndarray:
    """``(n, n)`` bool, True where the closed segment between robots meets no obstacle edge.

    Symmetric, with a True diagonal. Exact (see :func:`segments_hit_any`).
    """
    pos = np.asarray(positions, dtype=np.float64)
    n = len(pos)
    vis = np.ones((n, n), dtype=bool)
    if n < 2:
        return vis
    i, j = np.triu_indices(n, 1)
    blocked = segments_hit_any(pos[i], pos[j], obstacle_edges)
    vis[i, j] = ~blocked
    vis[j, i] = ~blocked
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
    hits_inner = segments_hit_any(pos[i], pos[j], env.inner)
    hits_outer = segments_hit_any(pos[i], pos[j], env.outer)
    out = [(int(a), int(b), "inner") for a, b in zip(i[seen & hits_inner],
                                                   j[seen & hits_inner], strict=True)]
    out += [(int(a), int(b), "outer") for a, b in zip(i[~seen & ~hits_outer],
                                                    j[~seen & ~hits_outer], strict=True)]
    return out


# ----------------------------------------------------------------------------- clearance

def _point_segment_dist(px, py, segs: np.ndarray) -> np.ndarray:
    """Distances ``(k, m)`` from points ``(k,)`` to segments ``(m, 2, 2)``."""
    cx, cy = segs[None, :, 0, 0], segs[None, :, 0, 1]
    ex, ey = segs[None, :, 1, 0] - cx, segs[None, :, 1, 1] - cy
    wx, wy = px[:, None] - cx, py[:, None] - cy
    den = ex * ex + ey * ey
    t = np.clip((wx * ex + wy * ey) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.hypot(wx - t * ex, wy - t * ey)


def _path_clearance(a: np.ndarray, b: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Minimum distance ``(k,)`` between paths ``[a_k, b_k]`` and all segments (float)."""
    if len(segs) == 0:
        return np.full(len(a), np.inf)
    d = np.minimum(_point_segment_dist(a[:, 0], a[:, 1], segs),
                   _point_segment_dist(b[:, 0], b[:, 1], segs))
    rev = np.stack([a, b], axis=1)
    for end in (0, 1):  # obstacle endpoints to the path
        q = segs[:, end]
        d = np.minimum(d, _point_segment_dist(q[:, 0], q[:, 1], rev).T)
    # proper crossings (distance 0)
    ax, ay, bx, by = (v[:, None] for v in (a[:, 0], a[:, 1], b[:, 0], b[:, 1]))
    cx, cy, dx, dy = (v[None, :] for v in (segs[:, 0, 0], segs[:, 0, 1], segs[:, 1, 0],
                                           segs[:, 1, 1]))
    A, B = a[:, None], b[:, None]
    C, D = segs[None, :, 0], segs[None, :, 1]
    cross = ((orient_sign(A, B, C) * orient_sign(A, B, D) <= 0)
             & (orient_sign(C, D, A) * orient_sign(C, D, B) <= 0))  # or too close to tell
    return np.where(cross, 0.0, d).min(axis=1)


def _inside_polygons(px: np.ndarray, py: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Even-odd test against all obstacle edges at once (overlapping obstacles aside)."""
    if len(edges) == 0:
        return np.zeros(len(px), dtype=bool)
    x1, y1 = edges[None, :, 0, 0], edges[None, :, 0, 1]
    x2, y2 = edges[None, :, 1, 0], edges[None, :, 1, 1]
    y = py[:, None]
    straddle = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    crossings = straddle & (px[:, None] < xc)
    return (crossings.sum(axis=1) % 2) == 1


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
        if errors not in ("uniform", "bounds"):
            raise ValueError(f"errors must be 'uniform' or 'bounds', got {errors!r}")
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
        self.edges = env.obstacle_edges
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
        ok = ((p[:, 0] >= b[0] + c) & (p[:, 0] <= b[2] - c)
              & (p[:, 1] >= b[1] + c) & (p[:, 1] <= b[3] - c))
        if len(self.edges):
            ok &= _point_segment_dist(p[:, 0], p[:, 1], self.edges).min(axis=1) >= c
            ok &= ~_inside_polygons(p[:, 0], p[:, 1], self.edges)
        if self._region is not None:
            import shapely

            ok &= ~shapely.intersects_xy(self._region, p[:, 0], p[:, 1])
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
        ok = self.admissible(end)
        if len(self.edges):
            idx = np.flatnonzero(ok)
            ok[idx] = _path_clearance(start[idx], end[idx], self.edges) >= self.clearance
        ok = ok.reshape(n, K)
        moved = ok.any(axis=1)
        choice = np.argmax(ok, axis=1)
        theta = np.where(moved, cand[np.arange(n), choice], self.headings_true)
        d = np.where(moved, L, 0.0)
        new = end.reshape(n, K, 2)[np.arange(n), choice]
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
