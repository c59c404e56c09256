"""Environment files (JSON): read, validate, derive characterizations, write.

Format (all coordinates in metres)::

    {
      "name": "office",                      # optional, default: the file's stem
      "bounds": [0, 0, 10, 10],              # [xmin, ymin, xmax, ymax], the robots' region
      "obstacles": [[[1, 1], [3, 1], [3, 2], [1, 2]], ...],   # simple polygons, not closed
      "inner": [[[1.05, 1.05], [2.95, 1.05]], ...],           # optional segments (E-)
      "outer": [[[0.95, 0.95], [3.05, 0.95]], ...],           # optional segments (E+)
      "inner_margin": 0.01,                  # optional, used only when "inner" is absent
      "outer_margin": 0.05,                  # optional, used only when "outer" is absent
      "robots_outside_outer": true,          # optional (default true): the regions bounded
                                             # by E+ are solid (free-space prior); false: only
                                             # the faces of E- inside obstacles
      "solid": [[[0.95, 0.95], [3.05, 0.95], [3.05, 2.05], [0.95, 2.05]], ...]
    }                                        # optional: the region robots never enter

Absent ``outer`` is derived from each obstacle by a mitre offset of ``outer_margin`` (shapely
``buffer(margin, join_style="mitre")``: exact edge offsets for convex polygons, robust for
non-convex ones; every ring of the result becomes segments). Absent ``inner`` is derived by
the inward offset ``buffer(-inner_margin)`` (default 1 cm, :data:`DEFAULT_INNER_MARGIN`;
``outer_margin`` 5 cm); an obstacle too thin for it gets no inner segments (allowed: an
obstacle may have an empty inner characterization).

Validation (each failure is a :class:`visloc.errors.UserError` naming the file and item):
JSON syntax (line/column), unknown or missing fields, wrong types or shapes, non-finite
numbers, polygons with < 3 vertices, repeated vertices, zero area or self-intersections
(decided exactly with rational arithmetic), obstacles outside ``bounds``, inner segments
not inside an obstacle (``E- ⊆ E``), obstacles not enclosed by the outer segments
(``E ⊆`` the bounded faces of ``E+``).

``solid`` (optional; simple polygons without holes, listed like obstacles, may overlap or
extend beyond ``bounds``) states the region ``R`` robots never enter: their closed union.
Without it ``R`` is the union of the bounded faces of E+, which is wrong for free space
that walls enclose (a room is a bounded face of its walls' E+). With it, the simulator keeps
robots out of ``R`` and the free-space prior uses the ``solid`` rings. Checked: every
obstacle lies in ``R`` and the boundary of ``R`` lies on the outer segments (so ``R`` is a
union of closed bounded faces of E+, and a line of sight from outside ``R`` into an obstacle
crosses E+: the "not seen" lemma holds for robots outside ``R``); free space
``bounds`` minus ``R`` is not empty; ``robots_outside_outer`` is not false.

Why shapely (a runtime dependency): mitre offsets of non-convex polygons and the
enclosure test (polygonize the arrangement of the outer segments) are easy to get subtly
wrong by hand; shapely (GEOS) does both robustly and is a NumPy-only binary wheel.
"""

from __future__ import annotations

import json
import math
import os
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from visloc.core.compiled.geometry import orient_exact, segments_cross_exact
from visloc.errors import UserError
from visloc.maps.builtins import BUILTIN_NAMES, builtin_environment
from visloc.maps.environment import Environment

__all__ = [
    "DEFAULT_MARGIN", "DEFAULT_INNER_MARGIN", "load_environment", "environment_from_dict",
    "environment_to_dict", "save_environment", "resolve_environment", "derive_inner",
    "derive_outer", "outer_region", "validate_environment", "check_room", "grid_to_dict",
    "VERSIONS",
]

#: Default offset (m) for a derived outer characterization (``outer_margin``).
DEFAULT_MARGIN = 0.05
#: Default inward offset (m) for a derived inner characterization (``inner_margin``). A
#: file's obstacles are the true obstacles ``E`` (the simulator's), so any inward offset
#: keeps ``E- ⊆ E``; a larger one states that the obstacles may be smaller than drawn. On
#: small obstacles it decides whether "seen" readings cut at all: on ``forest40.json``
#: (docs/environments.md: 40 obstacles of 0.2-0.5 m in 10 x 10 m, 8 robots, 300 steps,
#: seeds 0-2) 1 cm tracked in 3 of 3 seeds, 2 cm in 2, 5 cm in none.
DEFAULT_INNER_MARGIN = 0.01
#: Chords per obstacle added to a derived inner characterization (``inner_chords``): on a
#: forest-like map (40 small obstacles, 8 robots, 300 steps, seeds 0-2) 2 chords tracked in
#: 3 of 3 seeds, the rings alone in 1, with a 5 cm inner margin (docs/environments.md).
DEFAULT_CHORDS = 2

#: Largest coordinate magnitude accepted (m): 1,000 km. Robots move 20 cm per step and
#: start in 1 m boxes; coordinates far beyond this are a unit mistake, and squared
#: coordinates (orientation tests) must stay far from float overflow.
MAX_COORD = 1e6

#: Image file suffixes (a map's image given where its YAML file belongs).
_IMAGE_SUFFIXES = (".pgm", ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".gif", ".ppm",
                   ".pbm", ".webp")

_FIELDS = {"version", "name", "bounds", "obstacles", "inner", "outer", "inner_margin",
           "outer_margin", "robots_outside_outer", "solid", "inner_chords"}
#: The fields of a grid file (version 2 with ``grid``): the rest is derived from the cells.
_GRID_FIELDS = {"version", "name", "grid"}
_GRID_KEYS = {"resolution", "origin", "width", "height", "cells", "inner_cells", "outer_cells",
              "inner_chords"}
#: The file format versions this reader knows (1: no ``version`` field; 2: ``solid``
#: polygons may have holes, and a file may hold an occupancy grid instead of polygons).
VERSIONS = (1, 2)


# ----------------------------------------------------------------------------- exact geometry

def _self_intersection(poly: np.ndarray) -> tuple[int, int] | None:
    """First pair of edges ``(i, j)`` of the closed polygon that meet illegally, else ``None``.

    Edge ``i`` joins vertices ``i`` and ``i + 1``. Adjacent edges may share only their common
    vertex (a collinear fold-back is illegal); non-adjacent edges may not meet at all.
    All predicates are exact (rational arithmetic).
    """
    k = len(poly)
    pts = [(float(x), float(y)) for x, y in poly]

    def folds(prev, shared, nxt) -> bool:
        # edges prev->shared and shared->nxt overlap iff collinear and nxt turns back
        sx, sy = Fraction(shared[0]), Fraction(shared[1])
        dot = ((Fraction(prev[0]) - sx) * (Fraction(nxt[0]) - sx)
               + (Fraction(prev[1]) - sy) * (Fraction(nxt[1]) - sy))
        return orient_exact(prev, shared, nxt) == 0 and dot > 0

    for i in range(k):
        a, b = pts[i], pts[(i + 1) % k]
        for j in range(i + 1, k):
            c, d = pts[j], pts[(j + 1) % k]
            if j == i + 1:
                if folds(a, b, d):
                    return (i, j)
            elif i == 0 and j == k - 1:
                if folds(c, a, b):
                    return (i, j)
            elif segments_cross_exact(a, b, c, d):
                return (i, j)
    return None


def _area2_exact(poly: np.ndarray) -> Fraction:
    """Twice the signed area, exactly."""
    pts = [(Fraction(float(x)), Fraction(float(y))) for x, y in poly]
    return sum((pts[i][0] * pts[(i + 1) % len(pts)][1] - pts[(i + 1) % len(pts)][0] * pts[i][1]
                for i in range(len(pts))), Fraction(0))


# ----------------------------------------------------------------------------- derivation

def _rings_to_segments(geom) -> list[np.ndarray]:
    """All rings (exterior and holes) of a shapely (Multi)Polygon as ``(k, 2, 2)`` segments."""
    out = []
    for poly in getattr(geom, "geoms", [geom]):
        if poly.is_empty or poly.geom_type != "Polygon":
            continue
        for ring in [poly.exterior, *poly.interiors]:
            c = np.asarray(ring.coords, dtype=np.float64)[:-1]
            if len(c) >= 3:
                out.append(np.stack([c, np.roll(c, -1, axis=0)], axis=1))
    return out


def derive_outer(obstacles, margin: float = DEFAULT_MARGIN) -> np.ndarray:
    """Outer segments: each polygon's boundary offset outward by ``margin`` (mitre joins)."""
    from shapely.geometry import Polygon

    segs: list[np.ndarray] = []
    for p in obstacles:
        segs += _rings_to_segments(Polygon(p).buffer(margin, join_style="mitre"))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 2))


def derive_inner(obstacles, margin: float = DEFAULT_INNER_MARGIN,
                 chords: int = 0) -> np.ndarray:
    """Inner segments: each polygon shrunk inward by ``margin``; none when too thin. With
    ``chords > 0``, also the ``chords`` longest chords between vertices of each shrunk
    polygon that lie inside the obstacle (decided exactly, :func:`_segment_in_polygon`):
    segments across the obstacle, which a "seen" reading's line of sight cannot cross
    either, and which cut more lines per segment than the ring's short edges."""
    from shapely.geometry import Polygon

    segs: list[np.ndarray] = []
    for p in obstacles:
        shrunk = Polygon(p).buffer(-margin, join_style="mitre")
        if not shrunk.is_empty:
            segs += _rings_to_segments(shrunk)
            if chords > 0:
                segs += _chords(shrunk, np.asarray(p, dtype=np.float64), chords)
    return np.concatenate(segs) if segs else np.zeros((0, 2, 2))


def _chords(shrunk, obstacle: np.ndarray, count: int) -> list[np.ndarray]:
    """The ``count`` longest vertex-to-vertex chords of each piece of ``shrunk`` (not its
    edges) that lie exactly inside ``obstacle``, as ``(k, 2, 2)`` segments."""
    out = []
    for poly in getattr(shrunk, "geoms", [shrunk]):
        v = np.asarray(poly.exterior.coords, dtype=np.float64)[:-1]
        k = len(v)
        if k < 4 or k > 40:
            continue
        i, j = np.triu_indices(k, 2)
        keep = ~((i == 0) & (j == k - 1))  # adjacent around the ring
        i, j = i[keep], j[keep]
        order = np.argsort(-np.hypot(*(v[i] - v[j]).T), kind="stable")
        found = []
        for q in order:
            seg = np.stack([v[i[q]], v[j[q]]])
            if _segment_in_polygon(seg, obstacle):
                found.append(seg)
                if len(found) == count:
                    break
        if found:
            out.append(np.array(found))
    return out


def outer_region(outer: np.ndarray):
    """The union of the bounded faces of the arrangement of the outer segments (shapely).

    A point outside this region that sees into an obstacle enclosed by it must cross an outer
    segment: this is the region robots must avoid for the "not seen" lemma to hold.
    """
    import shapely

    if len(outer) == 0:
        return shapely.Polygon()
    lines = shapely.union_all(shapely.multilinestrings(shapely.linestrings(outer)))
    faces = shapely.get_parts(shapely.polygonize(shapely.get_parts(lines)))
    return shapely.union_all(faces) if len(faces) else shapely.Polygon()


# ----------------------------------------------------------------------------- parsing

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _point(v: Any, where: str, err) -> list[float]:
    if not (isinstance(v, list) and len(v) == 2 and all(_is_number(c) for c in v)):
        raise err(f"{where}: expected a point [x, y] of two numbers, got {_short(v)}")
    if not all(math.isfinite(c) for c in v):
        raise err(f"{where}: coordinates must be finite numbers, got {_short(v)}")
    if not all(abs(c) <= MAX_COORD for c in v):
        raise err(f"{where}: {_short(v)} is beyond ±{MAX_COORD:,.0f} m (coordinates are in "
                  "metres; robots move 20 cm per step)")
    return [float(v[0]), float(v[1])]


def _short(v: Any, n: int = 60) -> str:
    s = json.dumps(v) if not isinstance(v, float) or math.isfinite(v) else repr(v)
    return s if len(s) <= n else s[: n - 3] + "..."


_NUMBER_TYPES = (int, float)


def _numbers(v: Any, tail: tuple[int, ...]) -> np.ndarray | None:
    """``v`` as a float array of shape ``(len(v), *tail)`` when it is exactly that: nested
    lists of JSON numbers (``int`` or ``float``, not ``bool``), all finite and within
    :data:`MAX_COORD`; else ``None`` (the per-item checks then name the first bad item).
    One vectorized pass instead of a Python call per coordinate."""
    try:
        obj = np.array(v, dtype=object)
    except ValueError:  # ragged
        return None
    if obj.shape != (len(v), *tail):
        return None
    kinds = np.frompyfunc(type, 1, 1)(obj) if obj.size else obj
    if not np.isin(kinds, _NUMBER_TYPES).all():
        return None
    try:
        arr = obj.astype(np.float64)
    except OverflowError:  # an integer beyond float range
        return None
    if not (np.isfinite(arr).all() and (np.abs(arr) <= MAX_COORD).all()):
        return None
    return arr


def _segments(v: Any, field: str, err) -> np.ndarray:
    if not isinstance(v, list):
        raise err(f"{field}: expected a list of segments [[x1, y1], [x2, y2]], got {_short(v)}")
    fast = _numbers(v, (2, 2))
    if fast is not None and not (fast[:, 0] == fast[:, 1]).all(axis=1).any():
        return fast.reshape(-1, 2, 2)
    out = []
    for k, s in enumerate(v):
        where = f"{field}[{k}]"
        if not (isinstance(s, list) and len(s) == 2):
            raise err(f"{where}: expected a segment [[x1, y1], [x2, y2]], got {_short(s)}")
        a, b = _point(s[0], f"{where}[0]", err), _point(s[1], f"{where}[1]", err)
        if a == b:
            raise err(f"{where}: zero-length segment {_short(s)}")
        out.append([a, b])
    return np.array(out, dtype=np.float64).reshape(-1, 2, 2)


def _margin(v: Any, field: str, err) -> float:
    if not _is_number(v) or not math.isfinite(v) or v <= 0:
        raise err(f"{field}: expected a positive number (metres), got {_short(v)}")
    if v > MAX_COORD:
        raise err(f"{field}: {_short(v)} is beyond {MAX_COORD:,.0f} m")
    return float(v)


def _axis_rectangle(p: np.ndarray) -> bool:
    """``p`` ``(4, 2)`` is an axis-aligned rectangle of positive area, vertices in order
    (either orientation, any start): a simple polygon, no exact test needed."""
    if p.shape != (4, 2):
        return False
    x, y = p[:, 0], p[:, 1]
    for a, b in ((x, y), (y, x)):  # edges 0-1, 2-3 along one axis, 1-2, 3-0 along the other
        if (a[0] != a[1] and a[1] == a[2] and a[2] != a[3] and a[3] == a[0]
                and b[0] == b[1] and b[1] != b[2] and b[2] == b[3]):
            return True
    return False


def _rectangles_fast(polys: Any) -> list[np.ndarray] | None:
    """A list of polygons that are all axis-aligned rectangles (four corners in order,
    :func:`_axis_rectangle`) given as JSON numbers, checked in one vectorized pass; else
    ``None`` (then each is checked on its own)."""
    if not (isinstance(polys, list) and polys):
        return None
    arr = _numbers(polys, (4, 2))
    if arr is None:
        return None
    x, y = arr[:, :, 0], arr[:, :, 1]
    ok = np.zeros(len(arr), dtype=bool)
    for a, b in ((x, y), (y, x)):
        ok |= ((a[:, 0] != a[:, 1]) & (a[:, 1] == a[:, 2]) & (a[:, 2] != a[:, 3])
               & (a[:, 3] == a[:, 0]) & (b[:, 0] == b[:, 1]) & (b[:, 1] != b[:, 2])
               & (b[:, 2] == b[:, 3]))
    return list(arr) if ok.all() else None


def _polygon(poly: Any, where: str, err) -> np.ndarray:
    """A simple polygon ``(k, 2)`` from JSON: >= 3 distinct vertices, not closed, positive
    area, no self-intersection (exact)."""
    if not isinstance(poly, list):
        raise err(f"{where}: expected a polygon (list of [x, y] vertices), got {_short(poly)}")
    fast = _numbers(poly, (2,)) if len(poly) >= 3 else None
    if fast is not None and _axis_rectangle(fast):  # four distinct corners: simple
        return fast
    pts = [_point(v, f"{where}[{k}]", err) for k, v in enumerate(poly)]
    if len(pts) < 3:
        raise err(f"{where}: a polygon needs at least 3 vertices, got {len(pts)}")
    if len(pts) > 3 and pts[0] == pts[-1]:
        raise err(f"{where}: last vertex repeats the first; list each vertex once "
                  "(polygons are closed implicitly)")
    seen: dict[tuple[float, float], int] = {}
    for k, p in enumerate(pts):
        if tuple(p) in seen:
            raise err(f"{where}: vertex {k} {p} repeats vertex {seen[tuple(p)]}")
        seen[tuple(p)] = k
    arr = np.array(pts, dtype=np.float64)
    if _axis_rectangle(arr):  # distinct vertices, alternating axis-parallel edges: simple
        return arr
    if all(orient_exact(pts[0], pts[1], q) == 0 for q in pts[2:]):
        raise err(f"{where}: polygon has zero area (all vertices on one line)")
    bad = _self_intersection(arr)
    if bad is not None:
        raise err(f"{where}: polygon is self-intersecting (edges {bad[0]} and {bad[1]} meet)")
    if _area2_exact(arr) == 0:  # pragma: no cover - a simple polygon has positive area
        raise err(f"{where}: polygon has zero area (degenerate)")
    return arr


def _solid_piece(poly: Any, where: str, err, version: int):
    """A ``solid`` item: a simple polygon (a ring), or in version 2 also a polygon with
    holes ``[exterior, hole, ...]`` (each a ring; the holes inside the exterior, apart)."""
    nested = (isinstance(poly, list) and poly and isinstance(poly[0], list) and poly[0]
              and isinstance(poly[0][0], list))
    if not nested:
        return _polygon(poly, where, err)
    if version < 2:
        raise err(f"{where}: a polygon with holes needs \"version\": 2")
    import shapely

    rings = tuple(_polygon(r, f"{where}[{k}]", err) for k, r in enumerate(poly))
    g = shapely.Polygon(rings[0], rings[1:])
    if not g.is_valid:
        raise err(f"{where}: the holes must lie inside the exterior ring [0] and apart from "
                  f"each other ({shapely.is_valid_reason(g)})")
    return rings


def _grid_from_dict(data: dict, source: str, err, inner_margin, outer_margin) -> Environment:
    """A version-2 grid file: an occupancy grid's cell values (nav2's: 0 free, 100
    occupied, -1 unknown, 1..99), from which E-, E, E+ and the solid are derived exactly as
    from the map's YAML (:func:`visloc.maps.occupancy.grid_environment`)."""
    import base64
    import binascii
    import zlib

    from visloc.maps.occupancy import OccupancyGrid, grid_environment

    unknown = sorted(set(data) - _GRID_FIELDS)
    if unknown:
        raise err(f"unknown field {unknown[0]!r} in a grid file (allowed: "
                  f"{', '.join(sorted(_GRID_FIELDS))}; the rest is derived from the cells)")
    g = data["grid"]
    if not isinstance(g, dict):
        raise err(f"grid: expected an object with {', '.join(sorted(_GRID_KEYS))}, got "
                  f"{_short(g)}")
    missing = sorted(_GRID_KEYS - set(g))
    extra = sorted(set(g) - _GRID_KEYS)
    if missing or extra:
        raise err(f"grid: missing field {missing[0]!r}" if missing
                  else f"grid: unknown field {extra[0]!r}")
    res = g["resolution"]
    if not (_is_number(res) and math.isfinite(res) and res > 0):
        raise err(f"grid.resolution: expected a positive number of metres, got {_short(res)}")
    origin = _point(g["origin"], "grid.origin", err)
    dims = []
    for key in ("width", "height"):
        v = g[key]
        if not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 10**6):
            raise err(f"grid.{key}: expected a whole number of cells >= 1, got {_short(v)}")
        dims.append(v)
    cells = []
    for key in ("inner_cells", "outer_cells", "inner_chords"):
        v = g[key]
        if not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 10**4):
            raise err(f"grid.{key}: expected a whole number of cells >= 0, got {_short(v)}")
        cells.append(v)
    w, h = dims
    if not isinstance(g["cells"], str):
        raise err("grid.cells: expected the cell values as a base64 string of zlib-compressed "
                  "int8 bytes, rows from the top")
    try:
        raw = zlib.decompress(base64.b64decode(g["cells"], validate=True), bufsize=w * h)
    except (binascii.Error, ValueError, zlib.error) as exc:
        raise err(f"grid.cells: not base64 zlib-compressed bytes ({exc})") from None
    if len(raw) != w * h:
        raise err(f"grid.cells: {len(raw)} cell values, expected width x height = {w * h}")
    values = np.frombuffer(raw, dtype=np.int8).reshape(h, w).copy()
    bad = (values < -1) | (values > 100)
    if bad.any():
        raise err(f"grid.cells: value {int(values[bad][0])} is not a cell value (-1 unknown, "
                  "0 free .. 100 occupied)")
    far = max(abs(origin[0]) + w * res, abs(origin[1]) + h * res)
    if far > MAX_COORD:
        raise err(f"grid: the {w} x {h} cells reach beyond ±{MAX_COORD:,.0f} m")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise err(f"name: expected a non-empty string, got {_short(name)}")
    grid = OccupancyGrid(values=values, origin=(origin[0], origin[1]), resolution=float(res),
                         source=source)
    r = float(res)
    inner = cells[0] * r if inner_margin is None else inner_margin
    outer = cells[1] * r if outer_margin is None else outer_margin
    env = grid_environment(grid, name=name, inner_margin=inner, outer_margin=outer,
                           inner_chords=cells[2])
    if (inner_margin is None and env.grid.inner_cells != cells[0]) or (
            outer_margin is None and env.grid.outer_cells != cells[1]):  # pragma: no cover
        raise err("grid: margins in cells do not round-trip")  # (cells x r / r, rounded up)
    validate_environment(env, source)
    return env


def grid_to_dict(env: Environment) -> dict[str, Any]:
    """The version-2 grid file of a map built from an occupancy grid (``env.grid``): the
    cell values (compressed), origin, resolution and margins in cells. Loading it gives an
    environment equal to ``env``, derived by the same code as from the map's YAML."""
    import base64
    import zlib

    g = env.grid
    if g is None:
        raise ValueError(f"{env.name}: not a map built from an occupancy grid")
    h, w = g.shape
    cells = base64.b64encode(zlib.compress(np.ascontiguousarray(g.values, np.int8).tobytes(),
                                           9)).decode("ascii")
    return {"version": 2, "name": env.name,
            "grid": {"resolution": g.resolution, "origin": [g.origin[0], g.origin[1]],
                     "width": w, "height": h, "inner_cells": g.inner_cells,
                     "outer_cells": g.outer_cells, "inner_chords": g.inner_chords,
                     "cells": cells}}


def environment_from_dict(data: Any, source: str = "<dict>", inner_margin: float | None = None,
                          outer_margin: float | None = None) -> Environment:
    """Build and validate an :class:`Environment` from parsed JSON ``data``.

    ``source`` prefixes every error message (usually the file name). Margins given here
    override the file's ``inner_margin`` / ``outer_margin``.
    """
    def err(msg: str) -> UserError:
        return UserError(f"{source}: {msg}")

    if not isinstance(data, dict):
        raise err("expected a JSON object with 'bounds' and 'obstacles', "
                  f"got {type(data).__name__}")
    version = data.get("version", 1)
    if not (isinstance(version, int) and not isinstance(version, bool)
            and version in VERSIONS):
        raise err(f"version: expected {' or '.join(map(str, VERSIONS))}, got "
                  f"{_short(version)} (a newer visloc may read this file)")
    if "grid" in data:
        if version < 2:
            raise err("grid: needs \"version\": 2")
        return _grid_from_dict(data, source, err, inner_margin, outer_margin)
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise err(f"unknown field {unknown[0]!r} (allowed: {', '.join(sorted(_FIELDS))})")
    for key in ("bounds", "obstacles"):
        if key not in data:
            raise err(f"missing required field {key!r}")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise err(f"name: expected a non-empty string, got {_short(name)}")

    b = data["bounds"]
    if not (isinstance(b, list) and len(b) == 4 and all(_is_number(c) for c in b)):
        raise err(f"bounds: expected [xmin, ymin, xmax, ymax] (4 numbers), got {_short(b)}")
    if not all(math.isfinite(c) for c in b):
        raise err(f"bounds: values must be finite numbers, got {_short(b)}")
    if not all(abs(c) <= MAX_COORD for c in b):
        raise err(f"bounds: {_short(b)} reaches beyond ±{MAX_COORD:,.0f} m (coordinates are in "
                  "metres; robots move 20 cm per step)")
    bounds = np.array(b, dtype=np.float64)
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise err(f"bounds: need xmin < xmax and ymin < ymax, got {_short(b)}")

    obs_raw = data["obstacles"]
    if not isinstance(obs_raw, list):
        raise err(f"obstacles: expected a list of polygons, got {_short(obs_raw)}")
    obstacles = []
    fast = _rectangles_fast(obs_raw)
    for i, poly in enumerate(obs_raw):
        where = f"obstacles[{i}]"
        arr = fast[i] if fast is not None else _polygon(poly, where, err)
        outside = np.flatnonzero((arr[:, 0] < bounds[0]) | (arr[:, 0] > bounds[2])
                                 | (arr[:, 1] < bounds[1]) | (arr[:, 1] > bounds[3]))
        if outside.size:
            k = int(outside[0])
            raise err(f"{where}: vertex {k} {arr[k].tolist()} is outside bounds "
                      f"{bounds.tolist()}")
        obstacles.append(arr)

    im = inner_margin if inner_margin is not None else (
        _margin(data["inner_margin"], "inner_margin", err) if "inner_margin" in data
        else DEFAULT_INNER_MARGIN)
    om = outer_margin if outer_margin is not None else (
        _margin(data["outer_margin"], "outer_margin", err) if "outer_margin" in data
        else DEFAULT_MARGIN)
    chords = data.get("inner_chords", DEFAULT_CHORDS)
    if not (isinstance(chords, int) and not isinstance(chords, bool) and 0 <= chords <= 100):
        raise err(f"inner_chords: expected a whole number from 0 to 100, got {_short(chords)}")
    inner = (_segments(data["inner"], "inner", err) if "inner" in data
             else derive_inner(obstacles, im, chords))
    outer = (_segments(data["outer"], "outer", err) if "outer" in data
             else derive_outer(obstacles, om))
    outside = data.get("robots_outside_outer", True)
    if not isinstance(outside, bool):
        raise err(f"robots_outside_outer: expected true or false, got {_short(outside)}")
    solid = None
    if "solid" in data:
        raw = data["solid"]
        if not isinstance(raw, list):
            raise err("solid: expected a list of polygons (each a list of [x, y] vertices), "
                      f"got {_short(raw)}")
        if not outside:
            raise err("solid: given with robots_outside_outer false; the solid region is "
                      "where robots never are, so it needs robots_outside_outer true")
        fast = _rectangles_fast(raw)
        solid = tuple(fast) if fast is not None else tuple(
            _solid_piece(poly, f"solid[{i}]", err, version) for i, poly in enumerate(raw))
    env = Environment(name=name, bounds=bounds, obstacles=tuple(obstacles), inner=inner,
                      outer=outer, robots_outside_outer=outside, solid=solid)
    validate_environment(env, source)
    return env


def _segment_in_polygon(seg: np.ndarray, poly: np.ndarray) -> bool:
    """Closed segment ``seg`` lies inside the closed simple polygon ``poly`` (exact test).

    Cut the segment at every parameter where it touches the boundary; the segment is inside
    iff both endpoints and the midpoint of every piece are in the closed polygon.
    """
    a, b = (Fraction(seg[0, 0]), Fraction(seg[0, 1])), (Fraction(seg[1, 0]), Fraction(seg[1, 1]))
    dx, dy = b[0] - a[0], b[1] - a[1]
    ts = {Fraction(0), Fraction(1)}
    k = len(poly)
    pts = [(Fraction(x), Fraction(y)) for x, y in poly.tolist()]
    for i in range(k):
        c, d = pts[i], pts[(i + 1) % k]
        ex, ey = d[0] - c[0], d[1] - c[1]
        den = dx * ey - dy * ex
        if den != 0:
            t = ((c[0] - a[0]) * ey - (c[1] - a[1]) * ex) / den
            u = ((c[0] - a[0]) * dy - (c[1] - a[1]) * dx) / den
            if 0 <= t <= 1 and 0 <= u <= 1:
                ts.add(t)
        else:  # parallel: the edge's endpoints projected on the segment (if collinear)
            for q in (c, d):
                if (q[0] - a[0]) * dy - (q[1] - a[1]) * dx == 0:
                    t = ((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / (dx * dx + dy * dy)
                    if 0 <= t <= 1:
                        ts.add(t)
    tl = sorted(ts)
    probes = list(tl) + [(t0 + t1) / 2 for t0, t1 in zip(tl, tl[1:], strict=False)]
    return all(_point_in_closed_polygon((a[0] + t * dx, a[1] + t * dy), pts) for t in probes)


def _point_in_closed_polygon(p, pts) -> bool:
    """Exact point-in-closed-polygon (boundary counts as inside), even-odd rule."""
    x, y = p
    inside = False
    k = len(pts)
    for i in range(k):
        (x1, y1), (x2, y2) = pts[i], pts[(i + 1) % k]
        # on the edge?
        if ((x2 - x1) * (y - y1) - (y2 - y1) * (x - x1) == 0
                and min(x1, x2) <= x <= max(x1, x2) and min(y1, y2) <= y <= max(y1, y2)):
            return True
        if (y1 > y) != (y2 > y):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < xc:
                inside = not inside
    return inside


def _inner_in_rectangles(inner: np.ndarray, obstacles, boxes: np.ndarray) -> np.ndarray:
    """``(m,)`` bool: inner segments that lie in an obstacle that is an axis-aligned
    rectangle (then its bounding box), decided by exact float comparisons of the
    endpoints (a rectangle is convex); candidate pairs from shapely's tree of the bounding
    boxes, in one vectorized query. Other segments: ``False`` (the exact test decides)."""
    import shapely

    out = np.zeros(len(inner), dtype=bool)
    if not len(inner) or not len(obstacles):
        return out
    rect = np.fromiter((_axis_rectangle(p) for p in obstacles), bool, len(obstacles))
    if not rect.any():
        return out
    idx = np.flatnonzero(rect)
    tree = shapely.STRtree(shapely.box(*boxes[idx].T))
    lo, hi = inner.min(axis=1), inner.max(axis=1)
    s, r = tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
    b = boxes[idx[r]]
    ok = ((b[:, 0] <= lo[s, 0]) & (b[:, 1] <= lo[s, 1]) & (hi[s, 0] <= b[:, 2])
          & (hi[s, 1] <= b[:, 3]))
    out[s[ok]] = True
    return out


def _check_solid(env: Environment, src: str):
    """Check ``env.solid`` (its union ``R``): ``E ⊆ R`` and ``∂R ⊆ E+``; return ``R``.

    Then a segment from a point outside ``R`` to a point of an obstacle (in ``R``) meets
    ``∂R``, hence an outer segment: the "not seen" lemma holds for robots outside ``R``,
    and ``R`` is a union of closed bounded faces of E+ (it claims no more than E+ does).
    Decided by shapely (GEOS), like ``E ⊆ E+``; exact for axis-aligned cells.
    """
    import shapely

    from visloc.maps.environment import solid_union

    solid = env.solid or ()
    region = solid_union(solid)
    shapely.prepare(region)
    # an obstacle that is one of the solid pieces (the same vertices) lies in it; the
    # others are tested with shapely, in one vectorized call
    pieces = {p.tobytes() for p in solid if not isinstance(p, tuple)}
    todo = [i for i, p in enumerate(env.obstacles) if p.tobytes() not in pieces]
    if todo:
        from visloc.maps.environment import shapely_polygons

        obstacles = shapely_polygons([env.obstacles[i] for i in todo])
        # first against single pieces (candidates from a tree), then the rest against R
        parts = shapely_polygons(list(solid))
        o, q = shapely.STRtree(parts).query(obstacles, predicate="covered_by")
        covered = np.zeros(len(todo), dtype=bool)
        covered[o] = True
        rest = np.flatnonzero(~covered)
        if len(rest):
            covered[rest] = shapely.covers(region, obstacles[rest])
        if not covered.all():
            i = todo[int(np.argmin(covered))]
            raise UserError(f"{src}: obstacles[{i}] is not inside the solid region (robots "
                            "never enter the solid polygons, so they must cover every "
                            "obstacle)")
    if region.is_empty:
        return region
    lines = (shapely.union_all(shapely.multilinestrings(shapely.linestrings(env.outer)))
             if len(env.outer) else shapely.MultiLineString())
    gap = shapely.difference(region.boundary, lines)
    if gap.length > 0:
        part = max(shapely.get_parts(gap), key=lambda g: g.length)
        mid = part.interpolate(0.5, normalized=True)
        k = int(np.argmin([shapely.LinearRing(r[0] if isinstance(r, tuple) else r)
                           .distance(mid) for r in solid]))
        raise UserError(f"{src}: solid[{k}]: its edge near ({mid.x:.6g}, {mid.y:.6g}) borders "
                        "free space but is not on an outer segment (the boundary of the "
                        "solid region must lie on E+, so that a line of sight from free "
                        "space into an obstacle crosses E+)")
    return region


def _check_grid_free(env: Environment, src: str) -> None:
    """A map derived from a grid (:func:`visloc.maps.occupancy.grid_environment`): E- ⊆ E ⊆
    E+ and the solid hold by construction; only the free space is left to check: some
    cell of the map outside the grown non-free cells."""
    mask, _, _ = env.grid.outer_mask()
    k = env.grid.outer_cells
    inside = mask[k:mask.shape[0] - k, k:mask.shape[1] - k]
    if inside.all():
        raise UserError(f"{src}: no free space: the non-free cells cover the whole region "
                        f"{_short(env.bounds.tolist())}, so robots have nowhere to be (no free "
                        "cell: check free_thresh, occupied_thresh and negate"
                        + (", or a smaller outer margin)" if k else ")"))


def validate_environment(env: Environment, source: str | None = None) -> None:
    """Check ``E- ⊆ E`` and ``E ⊆ E+`` (the guarantee's premises); raise ``UserError``.

    - every inner segment lies inside some obstacle (closed polygon, exact test), or inside
      the union of the obstacles (shapely: a segment across touching obstacles);
    - every obstacle is covered by the bounded faces of the outer segments' arrangement;
    - with ``solid``: every obstacle lies in its union ``R``, and ``∂R`` lies on the outer
      segments (:func:`_check_solid`);
    - some free space is left: ``bounds`` minus ``R`` (or the bounded faces of E+, or
      with ``robots_outside_outer`` false the obstacles) has positive area.
    """
    import shapely
    from shapely.geometry import Polygon

    src = source or env.name
    if env.grid is not None and env.__dict__.get("_cache", {}).get("derived"):
        _check_grid_free(env, src)  # derived from the cells: sound by construction
        return
    boxes = np.array([(p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max())
                      for p in env.obstacles]).reshape(-1, 4)
    inside = _inner_in_rectangles(env.inner, env.obstacles, boxes)
    union = None
    for k in np.flatnonzero(~inside):
        seg = env.inner[k]
        lo, hi = seg.min(axis=0), seg.max(axis=0)
        # candidates: the obstacles whose bounding box holds the segment's (exact floats)
        cand = np.flatnonzero((boxes[:, 0] <= lo[0]) & (boxes[:, 1] <= lo[1])
                              & (hi[0] <= boxes[:, 2]) & (hi[1] <= boxes[:, 3]))
        ok = any(_segment_in_polygon(seg, env.obstacles[c]) for c in cand)
        if not ok:  # across touching obstacles (a chord over a grid's cells): their union
            if union is None:
                from visloc.maps.environment import shapely_polygons

                union = shapely.union_all(shapely_polygons(list(env.obstacles)))
                shapely.prepare(union)
            ok = bool(union.covers(shapely.LineString(seg)))
        if not ok:
            raise UserError(f"{src}: inner[{k}] {seg.tolist()} is not inside any obstacle "
                            "(inner segments must lie in the obstacles, E- ⊆ E)")
    if env.solid is None:  # with a solid, _check_solid below implies E ⊆ the faces of E+
        region = outer_region(env.outer)
        shapely.prepare(region)
        for i, p in enumerate(env.obstacles):
            if not region.covers(Polygon(p)):
                raise UserError(f"{src}: obstacles[{i}] is not enclosed by the outer "
                                "segments (each obstacle must lie inside closed outer "
                                "polygons, E ⊆ E+)")
    b = env.bounds
    hint = "a smaller outer_margin, or larger bounds?"
    if env.solid is not None:
        taken = _check_solid(env, src)
        what, hint = "the solid region (solid) covers", "fewer solid polygons?"
        if env.grid is not None:
            what = "the non-free cells cover"
            hint = "no free cell: check free_thresh, occupied_thresh and negate"
    elif env.robots_outside_outer:
        taken = region
        what = "the regions enclosed by the outer segments (E+) cover"
        hint = ("a smaller outer_margin, or larger bounds? If walls enclose the free space, "
                "list the solid region in a 'solid' field")
    else:
        taken = shapely.union_all([Polygon(p) for p in env.obstacles])
        what = "the obstacles cover"
    free = shapely.box(*b).difference(taken)
    if free.is_empty or free.area <= 1e-12 * (b[2] - b[0]) * (b[3] - b[1]):
        raise UserError(f"{src}: no free space: {what} the whole region "
                        f"{_short(b.tolist())}, so robots have nowhere to be ({hint})")


def check_room(env: Environment, source: str | None = None, clearance: float = 0.1) -> None:
    """Refuse a map with no point ``clearance`` metres from its border and from the region
    robots never enter (:meth:`~visloc.maps.environment.Environment.solid_region`, or the
    obstacles): the simulator places robots only there, so ``visloc run`` could place
    none (a one-cell free grid, a grid with no free cell)."""
    import shapely

    src = source or env.name
    b = env.bounds
    if env.grid is not None:  # quick: a free cell whose neighbours within the clearance
        from visloc.maps.occupancy import erode  # are free (and in the map) has room

        mask, _, _ = env.grid.outer_mask()
        k = env.grid.outer_cells
        free = ~mask[k:mask.shape[0] - k, k:mask.shape[1] - k]
        if erode(free, int(math.ceil(clearance / env.grid.resolution))).any():
            return
    inner = (b[0] + clearance, b[1] + clearance, b[2] - clearance, b[3] - clearance)
    if inner[0] > inner[2] or inner[1] > inner[3]:
        raise UserError(f"{src}: no room for a robot: the region {_short(b.tolist())} is "
                        f"narrower than twice the {clearance:g} m robots keep from its border")
    taken = env.solid_region() if len(env.outer) else shapely.Polygon()
    if env.obstacles:
        taken = shapely.union(taken, shapely.union_all(
            [shapely.Polygon(p) for p in env.obstacles]))
    room = shapely.box(*inner).difference(taken.buffer(clearance, quad_segs=2))
    if room.is_empty:
        free = shapely.box(*b).difference(taken)
        what = ("no free space at all" if free.is_empty or free.area == 0
                else f"no free point is {clearance:g} m from the walls and the border")
        raise UserError(f"{src}: no room for a robot: {what} (robots keep {clearance:g} m "
                        "from walls; check free_thresh and occupied_thresh, or negate)")


class _DuplicateKey(ValueError):
    """A JSON object with the same key twice (``json`` would keep the last silently)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def load_environment(path: str | os.PathLike, inner_margin: float | None = None,
                     outer_margin: float | None = None) -> Environment:
    """Read and validate an environment file; errors name the file and the item.

    A ``.yaml`` / ``.yml`` path is an occupancy-grid map (ROS map_server / nav2), read by
    :func:`visloc.maps.occupancy.load_occupancy_map` (margins default to 0 there)."""
    p = Path(path)
    if p.suffix.lower() in (".yaml", ".yml"):
        from visloc.maps.occupancy import load_occupancy_map

        return load_occupancy_map(p, inner_margin=inner_margin, outer_margin=outer_margin)
    if p.suffix.lower() in _IMAGE_SUFFIXES:
        raise UserError(f"{p}: is an image; give the map's YAML file (the one whose 'image' "
                        "field names it, e.g. map.yaml) or a JSON environment file")
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{p}: is a directory, expected a JSON environment file") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot read: {exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{p}: not a text file (not UTF-8); expected a JSON environment file "
                        "or an occupancy-grid map's YAML file (.yaml)") from None
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise UserError(f"{p}: invalid JSON at line {exc.lineno} column {exc.colno}: "
                        f"{exc.msg}") from None
    except _DuplicateKey as exc:
        raise UserError(f"{p}: field {exc.args[0]!r} appears more than once (each field "
                        "may be given once)") from None
    except RecursionError:
        raise UserError(f"{p}: JSON nested too deeply (an environment file nests lists "
                        "4 levels deep)") from None
    try:
        return environment_from_dict(data, source=str(p), inner_margin=inner_margin,
                                     outer_margin=outer_margin)
    except RecursionError:
        raise UserError(f"{p}: JSON nested too deeply (an environment file nests lists "
                        "4 levels deep)") from None


def environment_to_dict(env: Environment) -> dict[str, Any]:
    """The file representation of ``env`` (inner and outer written explicitly; ``solid``
    when the map has one, e.g. one read from an occupancy grid)."""
    holes = env.solid is not None and any(isinstance(p, tuple) for p in env.solid)
    return {
        **({"version": 2} if holes else {}),
        "name": env.name,
        "bounds": env.bounds.tolist(),
        "obstacles": [p.tolist() for p in env.obstacles],
        "inner": env.inner.tolist(),
        "outer": env.outer.tolist(),
        "robots_outside_outer": env.robots_outside_outer,
        **({"solid": [[r.tolist() for r in p] if isinstance(p, tuple) else p.tolist()
                      for p in env.solid]} if env.solid is not None else {}),
    }


def _dumps(data: dict[str, Any]) -> str:
    """JSON with one polygon / segment per line (floats round-trip exactly)."""
    lines = ["{"]
    items = list(data.items())
    for n, (key, value) in enumerate(items):
        comma = "," if n < len(items) - 1 else ""
        if isinstance(value, list) and value and isinstance(value[0], list):
            inner = ",\n".join(f"    {json.dumps(v)}" for v in value)
            lines.append(f"  {json.dumps(key)}: [\n{inner}\n  ]{comma}")
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(value)}{comma}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def save_environment(env: Environment, path: str | os.PathLike, force: bool = False) -> Path:
    """Write ``env`` to ``path`` as JSON; refuses to overwrite an existing file unless
    ``force``. A map built from an occupancy grid is written as its grid (a version-2 grid
    file, :func:`grid_to_dict`), from which it is derived again exactly."""
    from visloc.outputs import write_text

    if not os.fspath(path).strip():
        raise UserError("empty file name; give the JSON file to write, e.g. e1.json")
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{p}: is a directory; give a file name, e.g. {p / (env.name + '.json')}")
    if not p.parent.is_dir():
        raise UserError(f"{p}: directory {p.parent} does not exist")
    if p.exists() and not force:
        raise UserError(f"{p}: file exists; not overwriting it (use --force)")
    # whole or not at all: a temporary file, then a rename (a hard link without --force,
    # which never replaces a file created meanwhile)
    data = grid_to_dict(env) if env.grid is not None else environment_to_dict(env)
    return write_text(p, _dumps(data), overwrite=force)


def resolve_environment(spec: str | Environment) -> Environment:
    """A built-in name (``E1``, ``E2``, ``E3``) or the path of an environment file (JSON, or
    an occupancy-grid map YAML: :func:`load_environment`)."""
    if isinstance(spec, Environment):
        return spec
    if str(spec).upper() in BUILTIN_NAMES:
        return builtin_environment(str(spec))
    if os.path.exists(spec):
        return load_environment(spec)
    raise UserError(f"unknown environment {spec!r}: not a built-in "
                    f"({', '.join(BUILTIN_NAMES)}) and no such file")
