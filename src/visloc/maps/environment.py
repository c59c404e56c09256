"""The environment model: true obstacles, their inner/outer characterizations, the region.

The map is bracketed by two sets of segments, ``E- ⊆ E ⊆ E+`` (paper Section II-B):
``inner`` (E-) lies inside the true obstacles, ``outer`` (E+) encloses them. The true
obstacle polygons are used only by a simulator to decide the real visibility; the estimator
sees ``inner`` and ``outer`` only.

Shapes (plain NumPy, as everywhere in visloc):

- ``bounds``: ``(4,)`` float array ``[xmin, ymin, xmax, ymax]`` (metres), the rectangular
  region the robots move in;
- ``obstacles``: tuple of ``(k_i, 2)`` float arrays, one simple polygon each (vertices in
  order, not repeated at the end);
- ``inner``, ``outer``: ``(m, 2, 2)`` float arrays of segments, ``seg[k, 0]`` = e1 and
  ``seg[k, 1]`` = e2 as (x, y);
- ``solid``: ``None``, or a tuple of ``(k_i, 2)`` float arrays, simple polygons without
  holes (rings) whose closed union ``R`` is the region robots never enter. ``None`` means
  ``R`` = the union of the bounded faces of the arrangement of E+ (every region the outer
  segments enclose). A map whose free space is itself enclosed (a room inside walls) needs
  ``solid``: there the bounded faces of E+ include the free space.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from visloc.core.boxes import as_segments

if TYPE_CHECKING:
    from visloc.maps.occupancy import OccupancyGrid


@dataclass(frozen=True, eq=False)
class Environment:
    """A map: region, true obstacles, inner segments ``E-`` and outer segments ``E+``."""

    name: str
    bounds: np.ndarray
    obstacles: tuple[np.ndarray, ...] = field(default_factory=tuple)
    inner: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    outer: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    #: The region E+ bounds (or :attr:`solid`) is solid for the free-space prior. When False,
    #: the prior removes only the faces of E- that the obstacles cover. Either way the "not
    #: seen" contractor assumes robots outside the regions E+ bounds (the simulator keeps
    #: them there): False does not let robots enter E+ (docs/environments.md).
    robots_outside_outer: bool = True
    #: Rings whose closed union is the region robots never enter (module docstring), or
    #: ``None`` for the bounded faces of E+. Sound when every obstacle lies in it and its
    #: boundary lies on E+ (checked by :func:`visloc.maps.files.validate_environment`): a
    #: line of sight from outside it into an obstacle then crosses E+. Needs
    #: :attr:`robots_outside_outer`.
    solid: tuple[np.ndarray, ...] | None = None
    #: The occupancy grid this map was built from (:class:`visloc.maps.occupancy.
    #: OccupancyGrid`), for drawing; ``None`` for polygon maps. Not part of equality.
    grid: OccupancyGrid | None = None

    def __post_init__(self) -> None:
        bounds = np.asarray(self.bounds, dtype=np.float64)
        if bounds.shape != (4,) or not np.all(np.isfinite(bounds)):
            raise ValueError(f"{self.name}: bounds must be 4 finite numbers "
                             f"[xmin, ymin, xmax, ymax], got {self.bounds!r}")
        if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
            raise ValueError(f"{self.name}: bounds need xmin < xmax and ymin < ymax, "
                             f"got {bounds.tolist()}")
        object.__setattr__(self, "bounds", bounds)
        obstacles = tuple(np.asarray(p, dtype=np.float64) for p in self.obstacles)
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "inner", as_segments(self.inner, f"{self.name}: inner"))
        object.__setattr__(self, "outer", as_segments(self.outer, f"{self.name}: outer"))
        if self.solid is not None:
            if not self.robots_outside_outer:
                raise ValueError(f"{self.name}: solid needs robots_outside_outer (the solid "
                                 "region is where robots never are)")
            solid = tuple(tuple(np.asarray(r, dtype=np.float64) for r in p)
                          if isinstance(p, tuple) else np.asarray(p, dtype=np.float64)
                          for p in self.solid)
            for i, p in enumerate(solid):
                for r in (p if isinstance(p, tuple) else (p,)):
                    if (r.ndim != 2 or r.shape[1] != 2 or len(r) < 3
                            or not np.isfinite(r).all()):
                        raise ValueError(f"{self.name}: solid[{i}]: expected a ring of at "
                                         "least 3 finite [x, y] vertices, got shape "
                                         f"{r.shape}")
            object.__setattr__(self, "solid", solid)

    @property
    def obstacle_edges(self) -> np.ndarray:
        """All edges of the true obstacle polygons, as segments ``(k, 2, 2)``. For a map
        built from a grid, the boundary of the union of its non-free cells (the
        rectangles' edges merged, no seam between two cells,
        :meth:`~visloc.maps.occupancy.OccupancyGrid.nonfree_edges`): a segment between two
        points outside the obstacles meets one edge exactly when it meets one of these."""
        if self.grid is not None:
            return self._cached("edges", self.grid.nonfree_edges)
        if not self.obstacles:
            return np.zeros((0, 2, 2))
        verts = np.concatenate(self.obstacles)
        k = np.fromiter((len(p) for p in self.obstacles), np.int64, len(self.obstacles))
        start = np.concatenate([[0], np.cumsum(k)])
        nxt = np.arange(1, len(verts) + 1)
        nxt[start[1:] - 1] = start[:-1]  # the last vertex of a polygon joins its first
        return np.stack([verts, verts[nxt]], axis=1)

    def _cached(self, key: str, make):
        cache = self.__dict__.setdefault("_cache", {})
        if key not in cache:
            cache[key] = make()
        return cache[key]

    def free_space_polygons(self) -> tuple[list[tuple[np.ndarray, ...]], bool]:
        """The closed polygons (each ``(exterior, *holes)``) whose interiors robots never
        enter, for the free-space prior, and whether they are an exact union
        (interior-disjoint: :class:`~visloc.core.priors.FreeSpace` ``disjoint``).

        With :attr:`robots_outside_outer`: the solid region merged into polygons with holes
        (:meth:`solid_polygons`). Otherwise only what lies inside the true obstacles: a
        grid's sealed eroded occupied cells, or the faces of the arrangement of E- that the
        obstacles cover (:func:`inner_solid`), so that inner segments of two obstacles that
        close a ring around free space do not make it solid."""
        if not self.robots_outside_outer:
            if self.grid is not None:
                return self._cached("inner", lambda: (self.grid.solid_polygons("inner"),
                                                      True))
            return self._cached("inner", lambda: inner_solid(self.inner, self.obstacles))
        return self.solid_polygons()

    def solid_polygons(self) -> tuple[list[tuple[np.ndarray, ...]], bool]:
        """The region robots never enter (:meth:`solid_region`) as polygons with holes
        ``(exterior, *holes)``, and whether they are its exact union (interior-disjoint, no
        seam between two pieces). A grid's cells are merged exactly
        (:func:`visloc.maps.trace.cell_polygons`); the :attr:`solid` polygons or the
        bounded faces of E+ by shapely, kept only when every vertex of the union is a
        vertex of the input (then it is exact), else the pieces as they are (sound, with
        seams)."""
        def make():
            if self.grid is not None:  # its solid is the grid's grown non-free cells
                return self.grid.solid_polygons("outer"), True
            if self.solid is not None:
                pieces = list(self.solid)
                rings = [r for p in pieces for r in (p if isinstance(p, tuple) else (p,))]
                return exact_union(pieces, np.concatenate(rings) if rings else None)
            faces = _outer_faces(self.outer)
            merged = exact_union(faces, self.outer.reshape(-1, 2)) if faces else ([], True)
            if merged[1] or not faces:
                return merged
            return closed_rings(self.outer), False
        return self._cached("solid", make)

    def solid_region(self):
        """The region robots never enter, as a shapely geometry (:meth:`solid_polygons`): a
        grid's grown non-free cells, else the union of the closed :attr:`solid` polygons
        when given (it may have holes), else the union of the bounded faces of E+
        (:func:`visloc.maps.files.outer_region`). A "not seen" reading is sound only for
        robots outside it (a blocked line of sight between two points outside it crosses
        E+)."""
        return self._cached("region", lambda: polygons_geometry(*self.solid_polygons()))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Environment):
            return NotImplemented
        return (
            self.name == other.name
            and np.array_equal(self.bounds, other.bounds)
            and len(self.obstacles) == len(other.obstacles)
            and all(np.array_equal(a, b)
                    for a, b in zip(self.obstacles, other.obstacles, strict=True))
            and np.array_equal(self.inner, other.inner)
            and np.array_equal(self.outer, other.outer)
            and self.robots_outside_outer == other.robots_outside_outer
            and (self.solid is None) == (other.solid is None)
            and (self.solid is None
                 or (len(self.solid) == len(other.solid)
                     and all(_same_polygon(a, b)
                             for a, b in zip(self.solid, other.solid, strict=True))))
        )

    def __repr__(self) -> str:
        return (f"Environment({self.name!r}, obstacles={len(self.obstacles)}, "
                f"inner={len(self.inner)}, outer={len(self.outer)}"
                + (f", solid={len(self.solid)})" if self.solid is not None else ")"))


def _same_polygon(a, b) -> bool:
    """Two solid items (a ring, or a tuple ``(exterior, *holes)``) equal exactly."""
    ta, tb = isinstance(a, tuple), isinstance(b, tuple)
    if ta != tb:
        return False
    if not ta:
        return np.array_equal(a, b)
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def polygons_geometry(polygons, disjoint: bool = False):
    """Polygons ``(exterior, *holes)`` as one shapely geometry (their union; empty for
    none). ``disjoint`` (interior-disjoint polygons) makes a MultiPolygon of them as they
    are, without computing a union."""
    import shapely

    if not len(polygons):
        return shapely.Polygon()
    geoms = shapely_polygons(polygons)
    if len(geoms) == 1:
        return geoms[0]
    return shapely.multipolygons(geoms) if disjoint else shapely.union_all(geoms)


def shapely_polygons(polygons) -> np.ndarray:
    """Polygons (each a ring ``(k, 2)``, or ``(exterior, *holes)``) as an array of shapely
    Polygons, built in three vectorized calls (all rings' vertices, the rings, the
    polygons) instead of one Python call per polygon."""
    import shapely

    rings = [r for p in polygons for r in (p if isinstance(p, tuple) else (p,))]
    if not rings:
        return np.zeros(0, dtype=object)
    per_poly = np.fromiter((len(p) if isinstance(p, tuple) else 1 for p in polygons),
                           np.int64, len(polygons))
    sizes = np.fromiter((len(r) for r in rings), np.int64, len(rings))
    coords = np.concatenate(rings).astype(np.float64, copy=False)
    closing = np.cumsum(sizes) - sizes  # each ring closed by repeating its first vertex
    xy = np.insert(coords, np.cumsum(sizes), coords[closing], axis=0)
    ring_id = np.repeat(np.arange(len(rings)), sizes + 1)
    lr = shapely.linearrings(xy, indices=ring_id)
    return shapely.polygons(lr, indices=np.repeat(np.arange(len(polygons)), per_poly))


def _shapely_polygons(geom) -> list[tuple[np.ndarray, ...]]:
    """The polygons of a shapely (Multi)Polygon / collection as ``(exterior, *holes)``
    rings, exterior counter-clockwise and holes clockwise, not closed."""
    import shapely

    out = []
    for g in shapely.get_parts(geom):
        if g.geom_type != "Polygon" or g.is_empty:
            continue
        g = shapely.orient_polygons(g) if hasattr(shapely, "orient_polygons") else \
            shapely.geometry.polygon.orient(g, 1.0)
        rings = [np.asarray(g.exterior.coords, dtype=np.float64)[:-1]]
        rings += [np.asarray(r.coords, dtype=np.float64)[:-1] for r in g.interiors]
        out.append(tuple(rings))
    return out


def exact_union(pieces, vertices) -> tuple[list[tuple[np.ndarray, ...]], bool]:
    """The union of the closed polygons ``pieces`` (rings, or ``(exterior, *holes)``) as
    interior-disjoint polygons with holes, and ``True``, when it is exact: every vertex of
    shapely's union is one of ``vertices`` ``(k, 2)`` (so every edge lies on an input
    edge between input vertices, and nothing was rounded). Otherwise the pieces
    unchanged and ``False`` (overlapping pieces whose edges cross: the free-space kernel
    then handles the crossings with enclosures)."""
    import shapely

    polys = [p if isinstance(p, tuple) else (p,) for p in pieces]
    if not polys:
        return [], True
    union = shapely.union_all(shapely_polygons(polys))
    merged = _shapely_polygons(union)
    got = np.concatenate([r for p in merged for r in p]) if merged else np.zeros((0, 2))
    allowed = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    ok = bool(np.isin(got[:, 0] + 1j * got[:, 1], allowed[:, 0] + 1j * allowed[:, 1]).all())
    return (merged, True) if ok else (polys, False)


def _outer_faces(outer: np.ndarray) -> list[np.ndarray]:
    """The bounded faces of the arrangement of the outer segments, as shapely polygons
    converted to rings (with holes)."""
    from visloc.maps.files import outer_region

    if len(outer) == 0:
        return []
    return _shapely_polygons(outer_region(outer))


def inner_solid(inner: np.ndarray, obstacles) -> tuple[list[tuple[np.ndarray, ...]], bool]:
    """The faces of the arrangement of the inner segments that the obstacles cover, merged
    (:func:`exact_union`), and whether exactly: the part of E- that provably encloses solid.
    Inner segments of two touching obstacles may close a ring around free space (a U-shaped
    wall with a lid); that face is not covered by the obstacles, so it is left out. When the
    merge is not exact: the closed rings of E- (:func:`closed_rings`) that the obstacles
    cover."""
    import shapely

    from visloc.maps.files import outer_region

    if len(inner) == 0 or not obstacles:
        return [], True
    solid = shapely.union_all(shapely_polygons(list(obstacles)))
    shapely.prepare(solid)
    faces = [f for f in shapely.get_parts(outer_region(inner)) if solid.covers(f)]
    if not faces:
        return [], True
    merged, exact = exact_union(_shapely_polygons(shapely.union_all(faces)),
                                inner.reshape(-1, 2))
    if exact:
        return merged, True
    rings = [r for r in closed_rings(inner) if solid.covers(shapely.Polygon(r))]
    return rings, False


def solid_union(rings):
    """The union of the closed polygons ``rings`` (a sequence of ``(k, 2)`` rings, or
    ``(exterior, *holes)``) as a shapely geometry (empty for no rings)."""
    import shapely

    rings = list(rings)
    if not rings:
        return shapely.Polygon()
    return shapely.union_all(shapely_polygons(rings))


def closed_rings(segments: np.ndarray) -> list[np.ndarray]:
    """The closed rings formed by segments joined end to end (endpoints equal exactly).

    Segments are followed from endpoint to endpoint where an endpoint is shared by exactly
    two segments; a walk that comes back to its start is a ring ``(k, 2)`` (its vertices in
    order, not repeated). Segments on open chains or at junctions of three or more belong to
    no ring (they give no free-space prior).
    """
    segs = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 2)
    if len(segs) == 0:
        return []
    pts, inv = np.unique(segs.reshape(-1, 2), axis=0, return_inverse=True)
    ends = inv.reshape(-1, 2)
    degree = np.bincount(ends.ravel(), minlength=len(pts))
    incident: dict[int, list[int]] = {}
    for k, (a, b) in enumerate(ends.tolist()):
        if a != b:
            incident.setdefault(a, []).append(k)
            incident.setdefault(b, []).append(k)
    used = np.zeros(len(segs), dtype=bool)
    rings = []
    for start in range(len(segs)):
        a, b = ends[start]
        if used[start] or a == b or degree[a] != 2 or degree[b] != 2:
            continue
        ring, seg, here = [int(a)], start, int(b)
        used[seg] = True
        ok = False
        while True:
            if here == ring[0]:
                ok = True
                break
            if degree[here] != 2:
                break
            ring.append(here)
            nxt = [k for k in incident[here] if k != seg]
            if len(nxt) != 1 or used[nxt[0]]:
                break
            seg = nxt[0]
            used[seg] = True
            a, b = ends[seg]
            here = int(b) if a == here else int(a)
        if ok and len(ring) >= 3:
            rings.append(pts[ring])
    return rings
