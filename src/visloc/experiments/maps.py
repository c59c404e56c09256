"""Generated 10 m x 10 m maps of four kinds, for the informativeness study.

Kinds (:data:`KINDS`), each a family of deterministic generators (no randomness: the same
name always gives the same map):

- ``open``: an open room, empty or with a little furniture;
- ``pillars``: a regular grid of square pillars (side from 0.15 m to 1.5 m, so both
  smaller and larger than the robots' 1 m initial boxes);
- ``offices``: rooms separated by 0.2 m walls with door gaps;
- ``corridors``: serpentine lanes between long walls, or a ring corridor around a block.

Every map is built from obstacle polygons only: wall networks are merged into one simple
polygon per connected component (shapely union; every room has a door, so no polygon has a
hole), ``E+`` and ``E-`` are derived with :func:`visloc.maps.files.derive_outer` /
:func:`~visloc.maps.files.derive_inner` (5 cm mitre offsets) and the result is checked with
:func:`~visloc.maps.files.validate_environment` (``E- ⊆ E ⊆ E+``).

>>> from visloc.experiments.maps import generated_map, MAP_NAMES
>>> env = generated_map("pillars-4x4-0.8")
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np

from visloc.maps.environment import Environment

__all__ = ["KINDS", "MAP_NAMES", "generated_map", "generated_maps", "map_kind", "build_map"]

SIZE = 10.0
WALL = 0.2  # thickness of generated walls (m): thick enough for an inner characterization
MARGIN = 0.05


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _square(cx: float, cy: float, side: float) -> np.ndarray:
    h = side / 2
    return _rect(cx - h, cy - h, cx + h, cy + h)


def _merge(rects: list[np.ndarray]) -> list[np.ndarray]:
    """The union of rectangles as simple polygons (one per connected component), vertices
    rounded to the micrometre, collinear vertices dropped. Raises if a hole would appear."""
    import shapely
    from shapely.geometry import Polygon

    union = shapely.union_all([Polygon(r) for r in rects]).simplify(0.0)
    out = []
    for poly in getattr(union, "geoms", [union]):
        if len(poly.interiors):
            raise ValueError("generated walls enclose a room without a door")
        c = np.round(np.asarray(poly.exterior.coords, dtype=np.float64)[:-1], 6)
        out.append(c)
    return out


def build_map(name: str, obstacles: list[np.ndarray]) -> Environment:
    """An :class:`Environment` on ``[0, 10]²`` from obstacle polygons, with derived, validated
    characterizations (5 cm mitre offsets)."""
    from visloc.maps.files import derive_inner, derive_outer, validate_environment

    obstacles = [np.round(np.asarray(p, dtype=np.float64), 6) for p in obstacles]
    env = Environment(name=name, bounds=np.array([0.0, 0.0, SIZE, SIZE]),
                      obstacles=tuple(obstacles), inner=derive_inner(obstacles, MARGIN),
                      outer=derive_outer(obstacles, MARGIN))
    validate_environment(env)
    return env


# ----------------------------------------------------------------------------- kinds

def _open_empty() -> list[np.ndarray]:
    return []


def _open_furniture() -> list[np.ndarray]:
    """Three pieces of furniture (a 1.6 x 0.8 m table, two 0.5 m cabinets) in a big room."""
    return [_rect(4.2, 4.6, 5.8, 5.4), _square(2.0, 8.0, 0.5), _square(8.0, 2.0, 0.5)]


def _pillars(k: int, side: float) -> Callable[[], list[np.ndarray]]:
    """A ``k x k`` grid of square pillars of side ``side``, centred in equal cells."""
    def make() -> list[np.ndarray]:
        cell = SIZE / k
        return [_square(cell * (i + 0.5), cell * (j + 0.5), side)
                for i in range(k) for j in range(k)]
    return make


def _offices(nx: int, ny: int, door: float) -> Callable[[], list[np.ndarray]]:
    """``nx x ny`` rooms: interior walls on the cell boundaries, one door of width ``door``
    in the middle of every wall piece between two rooms."""
    def make() -> list[np.ndarray]:
        rects = []
        t = WALL / 2
        wx, wy = SIZE / nx, SIZE / ny
        for i in range(1, nx):  # vertical walls x = i wx, one piece per row of rooms
            x = i * wx
            for j in range(ny):
                y0, y1 = j * wy, (j + 1) * wy
                ym = (y0 + y1) / 2
                rects += [_rect(x - t, y0, x + t, ym - door / 2),
                          _rect(x - t, ym + door / 2, x + t, y1)]
        for j in range(1, ny):  # horizontal walls y = j wy
            y = j * wy
            for i in range(nx):
                x0, x1 = i * wx, (i + 1) * wx
                xm = (x0 + x1) / 2
                rects += [_rect(x0, y - t, xm - door / 2, y + t),
                          _rect(xm + door / 2, y - t, x1, y + t)]
        rects = [r for r in rects if r[1, 0] - r[0, 0] > 1e-9 and r[2, 1] - r[1, 1] > 1e-9]
        return _merge(rects)
    return make


def _serpentine(lanes: int, gap: float) -> Callable[[], list[np.ndarray]]:
    """``lanes`` horizontal lanes separated by walls that leave a ``gap`` alternately at the
    right and at the left end: one long winding corridor."""
    def make() -> list[np.ndarray]:
        t = WALL / 2
        out = []
        for j in range(1, lanes):
            y = j * SIZE / lanes
            if j % 2:
                out.append(_rect(0.0, y - t, SIZE - gap, y + t))
            else:
                out.append(_rect(gap, y - t, SIZE, y + t))
        return out
    return make


def _ring_corridor(width: float) -> list[np.ndarray]:
    """A corridor of ``width`` around one central block."""
    return [_rect(width, width, SIZE - width, SIZE - width)]


def _blocks(k: int, street: float) -> Callable[[], list[np.ndarray]]:
    """A ``k x k`` grid of blocks separated by streets of width ``street`` (corridors
    crossing at right angles)."""
    def make() -> list[np.ndarray]:
        side = (SIZE - (k + 1) * street) / k
        return [_rect(street + i * (side + street), street + j * (side + street),
                      street + i * (side + street) + side, street + j * (side + street) + side)
                for i in range(k) for j in range(k)]
    return make


#: name -> (kind, obstacle generator)
_GENERATORS: dict[str, tuple[str, Callable[[], list[np.ndarray]]]] = {
    "open-empty": ("open", _open_empty),
    "open-furniture": ("open", _open_furniture),
    "pillars-6x6-0.15": ("pillars", _pillars(6, 0.15)),
    "pillars-3x3-0.3": ("pillars", _pillars(3, 0.3)),
    "pillars-4x4-0.8": ("pillars", _pillars(4, 0.8)),
    "pillars-3x3-1.5": ("pillars", _pillars(3, 1.5)),
    "offices-2x2": ("offices", _offices(2, 2, 1.0)),
    "offices-3x3": ("offices", _offices(3, 3, 1.0)),
    "offices-2x3-wide": ("offices", _offices(2, 3, 2.0)),
    "corridors-serpentine-3": ("corridors", _serpentine(3, 1.5)),
    "corridors-serpentine-5": ("corridors", _serpentine(5, 1.2)),
    "corridors-ring": ("corridors", lambda: _ring_corridor(2.0)),
    "corridors-blocks-3x3": ("corridors", _blocks(3, 1.0)),
}

#: The generated maps' names, by kind.
MAP_NAMES: tuple[str, ...] = tuple(_GENERATORS)
#: The kinds of generated maps.
KINDS: tuple[str, ...] = ("open", "pillars", "offices", "corridors")


def map_kind(name: str) -> str:
    """The kind of a generated map (``"builtin"`` for E1-E3)."""
    if name in _GENERATORS:
        return _GENERATORS[name][0]
    return "builtin"


@cache
def generated_map(name: str) -> Environment:
    """The generated map ``name`` (one of :data:`MAP_NAMES`), validated."""
    try:
        _, make = _GENERATORS[name]
    except KeyError:
        raise ValueError(f"unknown generated map {name!r}; expected one of "
                         f"{', '.join(MAP_NAMES)}") from None
    return build_map(name, make())


def generated_maps() -> list[Environment]:
    """Every generated map, in :data:`MAP_NAMES` order."""
    return [generated_map(n) for n in MAP_NAMES]
