"""The three built-in 10 m x 10 m environments ``E1``, ``E2``, ``E3``.

The paper (Guyonneau et al., IROS 2013, Fig. 9 and Section V) does not publish its maps,
only a small figure and the number of segments of each characterization:

====  =====  =====
env   E-     E+
====  =====  =====
E1    19     26
E2    59     69
E3    89     101
====  =====  =====

The maps below are **our own designs that match these counts exactly, not the paper's
drawings**. Each uses walls and furniture-sized shapes (what makes visibility informative):

- ``E1``: few large obstacles -- two big L-shaped blocks, one large table, a thin L-shaped
  partition and a thin straight wall (5 obstacles);
- ``E2``: many medium obstacles on a jittered 4 x 4 layout -- 10 rectangles (0.9-1.4 m),
  2 L-shapes, a triangle, 2 thin walls and a thin L-shaped partition (16 obstacles);
- ``E3``: many small-to-medium obstacles on a jittered 5 x 5 layout with an open centre --
  16 rectangles (0.8-1.3 m), 3 L-shapes, a triangle and 4 thin walls (24 obstacles).

Characterizations (``E- ⊆ E ⊆ E+``): the outer characterization of every obstacle is its
polygon offset outward by 5 cm (mitre joins; one outer segment per obstacle edge, so it is a
closed polygon enclosing the obstacle). The inner characterization of a thick obstacle is its
polygon offset inward by 5 cm (one inner segment per edge); a thin wall (10 cm thick) gets
its centre line instead (1 segment for a straight wall, 2 for an L-shaped partition), which
is where ``|E+| - |E-|`` comes from: 3 per straight wall, 4 per L-shaped partition.
The simulator keeps robots 10 cm away from every obstacle and also out of the region the
outer polygons enclose (mitre corners reach 5 sqrt(2) ~ 7.1 cm from a right angle and
~10.4 cm from the triangles' acute corners), as the "not seen" lemma requires.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from visloc.errors import UserError
from visloc.maps.environment import Environment

__all__ = ["BUILTIN_NAMES", "builtin_environment", "offset_polygon", "PAPER_COUNTS"]

#: Names of the built-in environments.
BUILTIN_NAMES: tuple[str, ...] = ("E1", "E2", "E3")

#: Segment counts (inner, outer) of the paper's Table I environments; ours match them.
PAPER_COUNTS: dict[str, tuple[int, int]] = {"E1": (19, 26), "E2": (59, 69), "E3": (89, 101)}

BOUNDS = (0.0, 0.0, 10.0, 10.0)
MARGIN = 0.05  # inner / outer offset (m)
WALL = 0.10  # thickness of thin walls (m)


def signed_area(poly: np.ndarray) -> float:
    """Shoelace formula: ``A = 1/2 sum (x_i y_{i+1} - x_{i+1} y_i)`` (> 0 counter-clockwise)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def ccw(poly) -> np.ndarray:
    """The polygon as a float array with counter-clockwise vertex order."""
    p = np.asarray(poly, dtype=np.float64)
    return p if signed_area(p) > 0 else p[::-1].copy()


def offset_polygon(poly, d: float) -> np.ndarray:
    """Mitre offset of a simple polygon: every edge line moved by ``d`` (> 0 outward).

    Vertex ``i`` moves to ``p_i + d (n_{i-1} + n_i) / (1 + n_{i-1} . n_i)``, the
    intersection of the two shifted edge lines (``n`` = outward unit normals). Meant for the
    built-ins (right angles and blunt triangles); no self-intersection repair.
    """
    p = ccw(poly)
    e = np.roll(p, -1, axis=0) - p
    n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]
    n_prev = np.roll(n, 1, axis=0)
    m = (n_prev + n) / (1.0 + np.sum(n_prev * n, axis=1))[:, None]
    return p + d * m


def _ring(poly: np.ndarray) -> np.ndarray:
    return np.stack([poly, np.roll(poly, -1, axis=0)], axis=1)


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _r(v) -> np.ndarray:
    return np.round(np.asarray(v, dtype=np.float64), 6)


class _Builder:
    """Accumulates obstacles with their inner and outer segments."""

    def __init__(self) -> None:
        self.obstacles: list[np.ndarray] = []
        self.inner: list[np.ndarray] = []
        self.outer: list[np.ndarray] = []

    def solid(self, poly) -> None:
        """A thick obstacle: inner = inward offset, outer = outward offset."""
        p = _r(ccw(poly))
        self.obstacles.append(p)
        self.inner.append(_ring(_r(offset_polygon(p, -MARGIN))))
        self.outer.append(_ring(_r(offset_polygon(p, MARGIN))))

    def rect(self, cx: float, cy: float, w: float, h: float) -> None:
        self.solid(_rect(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))

    def ell(self, cx: float, cy: float, s: float, t: float, quarter: int) -> None:
        """An L of bounding square ``s`` and arm thickness ``t``, rotated ``quarter`` x 90 deg."""
        h = s / 2
        local = np.array([[-h, -h], [h, -h], [h, -h + t], [-h + t, -h + t], [-h + t, h], [-h, h]])
        rot = np.array([[1, 0], [0, 1]])
        for _ in range(quarter % 4):
            rot = np.array([[0, -1], [1, 0]]) @ rot
        self.solid(local @ rot.T + [cx, cy])

    def wall(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """A thin axis-aligned wall along the centre line (x0, y0)-(x1, y1)."""
        a, b = np.array([x0, y0], float), np.array([x1, y1], float)
        u = (b - a) / np.linalg.norm(b - a)
        v = np.array([-u[1], u[0]]) * WALL / 2
        poly = np.array([a - v, b - v, b + v, a + v])
        p = _r(ccw(poly))
        self.obstacles.append(p)
        inset = u * MARGIN
        self.inner.append(_r([[a + inset, b - inset]]))
        self.outer.append(_ring(_r(offset_polygon(p, MARGIN))))

    def partition(self, corner, arm1, arm2) -> None:
        """A thin L-shaped wall: centre lines corner->corner+arm1 and corner->corner+arm2."""
        c = np.array(corner, float)
        a1, a2 = np.array(arm1, float), np.array(arm2, float)
        u1, u2 = a1 / np.linalg.norm(a1), a2 / np.linalg.norm(a2)
        t = WALL / 2
        # Outline: go around the L, offsetting by t on both sides of the centre lines.
        p1, p2 = c + a1, c + a2
        poly = np.array([
            c - t * u1 - t * u2, p1 - t * u2, p1 + t * u2, c + t * u1 + t * u2,
            p2 + t * u1, p2 - t * u1,
        ])
        p = _r(ccw(poly))
        self.obstacles.append(p)
        self.inner.append(_r([[c, p1 - MARGIN * u1], [c, p2 - MARGIN * u2]]))
        self.outer.append(_ring(_r(offset_polygon(p, MARGIN))))

    def build(self, name: str) -> Environment:
        return Environment(name=name, bounds=np.array(BOUNDS), obstacles=tuple(self.obstacles),
                           inner=np.concatenate(self.inner), outer=np.concatenate(self.outer))


def _e1() -> Environment:
    b = _Builder()
    b.solid([[1.0, 1.0], [4.0, 1.0], [4.0, 2.0], [2.0, 2.0], [2.0, 4.0], [1.0, 4.0]])
    b.solid([[6.0, 8.0], [8.0, 8.0], [8.0, 5.5], [9.0, 5.5], [9.0, 9.0], [6.0, 9.0]])
    b.solid(_rect(5.5, 1.5, 8.0, 3.5))
    b.partition((1.55, 8.45), (0.0, -2.45), (2.45, 0.0))
    b.wall(4.55, 4.0, 4.55, 6.5)
    return b.build("E1")


def _jitter(i: int, j: int, amp: float) -> tuple[float, float]:
    """Deterministic small offsets (no randomness: the maps are fixed data)."""
    return (((7 * i + 3 * j) % 5 - 2) * amp / 2, ((3 * i + 5 * j + 1) % 5 - 2) * amp / 2)


def _place_grid(b: _Builder, layout: dict, cell: float, jitter: float,
                triangle: tuple[float, float, float]) -> None:
    """Place one obstacle per grid cell ``(col, row)``: ``r`` rectangle (w, h), ``l`` L-shape
    (size, arm, rotation), ``t`` triangle (``triangle`` = half base, below, above the centre),
    ``w`` wall (``h``/``v``, length), ``p`` partition; centres jittered deterministically."""
    for (i, j), spec in layout.items():
        dx, dy = _jitter(i, j, jitter)
        cx, cy = cell * (i + 0.5) + dx, cell * (j + 0.5) + dy
        kind = spec[0]
        if kind == "r":
            b.rect(cx, cy, spec[1], spec[2])
        elif kind == "l":
            b.ell(cx, cy, spec[1], spec[2], spec[3])
        elif kind == "t":
            hw, below, above = triangle
            b.solid([[cx - hw, cy - below], [cx + hw, cy - below], [cx, cy + above]])
        elif kind == "w":
            half = spec[2] / 2
            if spec[1] == "h":
                b.wall(cx - half, cy, cx + half, cy)
            else:
                b.wall(cx, cy - half, cx, cy + half)
        else:
            b.partition((cx - 0.6, cy - 0.6), (1.3, 0.0), (0.0, 1.3))


def _e2() -> Environment:
    b = _Builder()
    # kind per cell (col, row): r = rectangle (w, h), l = L, t = triangle, w = wall, p = partition
    layout = {
        (0, 0): ("r", 1.2, 1.0), (1, 0): ("r", 1.3, 0.8), (2, 0): ("w", "h", 1.6),
        (3, 0): ("r", 1.0, 1.2), (0, 1): ("l", 1.4, 0.5, 0), (1, 1): ("r", 1.0, 1.4),
        (2, 1): ("r", 1.4, 0.9), (3, 1): ("p",), (0, 2): ("t",), (1, 2): ("w", "v", 1.6),
        (2, 2): ("r", 0.9, 1.3), (3, 2): ("r", 1.2, 1.1), (0, 3): ("r", 1.3, 0.9),
        (1, 3): ("r", 1.0, 1.0), (2, 3): ("l", 1.4, 0.5, 2), (3, 3): ("r", 1.1, 1.3),
    }
    _place_grid(b, layout, cell=2.5, jitter=0.2, triangle=(0.7, 0.5, 0.6))
    return b.build("E2")


def _e3() -> Environment:
    b = _Builder()
    layout = {
        (0, 0): ("r", 1.2, 0.9), (1, 0): ("w", "h", 1.6), (2, 0): ("r", 0.9, 1.3),
        (3, 0): ("l", 1.3, 0.45, 1), (4, 0): ("r", 1.1, 1.1), (0, 1): ("r", 0.8, 1.3),
        (1, 1): ("r", 1.3, 0.8), (2, 1): ("w", "v", 1.5), (3, 1): ("r", 1.0, 1.0),
        (4, 1): ("t",), (0, 2): ("l", 1.3, 0.45, 0), (1, 2): ("r", 1.1, 1.2),
        (3, 2): ("r", 1.2, 0.8), (4, 2): ("w", "v", 1.6), (0, 3): ("r", 1.0, 1.0),
        (1, 3): ("w", "h", 1.5), (2, 3): ("r", 1.3, 0.9), (3, 3): ("l", 1.3, 0.45, 3),
        (4, 3): ("r", 0.8, 1.2), (0, 4): ("r", 1.2, 0.8), (1, 4): ("r", 0.9, 1.1),
        (2, 4): ("r", 1.1, 0.9), (3, 4): ("r", 0.8, 0.8), (4, 4): ("r", 1.2, 1.2),
    }
    _place_grid(b, layout, cell=2.0, jitter=0.15, triangle=(0.6, 0.45, 0.6))
    return b.build("E3")


_FACTORIES = {"E1": _e1, "E2": _e2, "E3": _e3}


@cache
def _cached(name: str) -> Environment:
    return _FACTORIES[name]()


def builtin_environment(name: str) -> Environment:
    """The built-in environment ``name`` (``"E1"``, ``"E2"`` or ``"E3"``, case-insensitive).

    Raises :class:`visloc.errors.UserError` for an unknown name.
    """
    key = str(name).upper()
    if key not in _FACTORIES:
        raise UserError(f"unknown built-in environment {name!r} "
                        f"(choose from {', '.join(BUILTIN_NAMES)})")
    env = _cached(key)
    # Environment is frozen but holds arrays: hand out copies so callers cannot corrupt the cache.
    return Environment(name=env.name, bounds=env.bounds.copy(),
                       obstacles=tuple(p.copy() for p in env.obstacles),
                       inner=env.inner.copy(), outer=env.outer.copy())
