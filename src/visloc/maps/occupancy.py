"""Occupancy-grid maps (ROS map_server / nav2: a YAML file and a PGM or PNG image).

Reading follows nav2's ``map_io`` exactly (docs/occupancy.md, DESIGN.md s.9):

- ``image`` is relative to the YAML file (or absolute); ``resolution`` is metres per cell;
  ``origin: [x, y, yaw]`` is the pose of the lower-left corner of the lower-left cell (only
  ``yaw = 0`` is supported: any other yaw is a :class:`~visloc.errors.UserError`, since a
  rotated grid would no longer give axis-aligned cells); the first image row is the top of
  the map (largest y);
- per pixel, ``shade`` = the mean of R, G, B (and, in ``trinary`` mode for an image with an
  alpha channel, the alpha too, opaque = 1) on a 0..1 scale, computed as nav2 does with a
  16-bit quantum; ``occ = shade`` if ``negate`` else ``1 - shade``;
- ``mode: trinary`` (default): occupied (100) if ``occ > occupied_thresh``, free (0) if
  ``occ < free_thresh``, else unknown (-1); ``scale``: a pixel that is not fully opaque is
  unknown, otherwise as trinary but with values strictly between the thresholds mapped
  linearly to ``rint((occ - free) / (occupied - free) * 100)``; ``raw``: the value
  ``round(255 shade)`` when it is in 0..100, else unknown.

The cells whose value is 0 are free, those whose value is 100 are occupied, all others
(unknown, or an intermediate probability) are neither.

Characterizations (sound by construction; ``S`` = the closed non-free cells, ``O`` = the
closed occupied cells; margins are applied in whole cells, rounded up):

- ``E+`` (outer) = the boundary of ``S`` dilated by ``ceil(outer_margin / resolution)``
  cells (only outward), as maximal segments: unit cell edges between a cell in the set and
  one outside it, merged when collinear, adjacent and with the set on the same side (two
  cells touching at a corner stay apart). No marching squares, no pixel-centre contours.
- ``E-`` (inner) = the boundary of the sealed solid ``O*``: ``O`` eroded by
  ``ceil(inner_margin / resolution)`` cells (only inward), with every 4-connected group of
  other cells that holds no free cell (:func:`visloc.maps.chords.sealed_cells`), merged the
  same way; and ``inner_chords`` chords across ``O*`` per place of its boundary
  (:func:`visloc.maps.chords.ring_chords`). Assumption: an occupied cell is solid over its
  whole square (then a line of sight between robots in free cells that meets ``O*`` meets
  ``O``).
- The true obstacles ``E`` are the non-free cells ``S``, as rectangles: runs of non-free
  cells in a row, merged with identical runs of the rows above (interior-disjoint simple
  polygons); the simulator tests lines of sight against the boundary of their union
  (:meth:`OccupancyGrid.nonfree_edges`). So robots are placed and moved in free cells,
  ``E- ⊆ O* ⊆ E = S ⊆ E+``, and ``bounds`` is the map's extent.
- ``solid`` (the region robots never enter) = ``S`` dilated like E+, merged exactly into
  polygons with holes (:mod:`visloc.maps.trace`): its boundary is E+, and free space that
  walls enclose (a bounded face of E+) is a hole, so it stays free. ``visloc env import``
  writes the grid itself (a version-2 grid file), from which all this is derived again.

A ``free_thresh`` above ``50/255 ≈ 0.196`` makes the value 205 that map savers write for
unknown cells load as free (nav2's own default 0.25 does this): :class:`MapWarning`.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from visloc.errors import UserError
from visloc.inputs import read_user_text
from visloc.maps.environment import Environment

__all__ = [
    "MapWarning", "MapInfo", "OccupancyGrid", "UNKNOWN_OCC", "read_map_yaml",
    "read_map_image", "cell_values", "load_occupancy_grid", "grid_environment",
    "load_occupancy_map", "boundary_segments", "rectangles", "dilate", "erode",
    "warehouse_image", "office_image", "lab_image", "write_map", "is_map_yaml",
]

#: ``occ`` of the pixel value 205 that map savers write for unknown cells (non-negated).
UNKNOWN_OCC = 50 / 255
MODES = ("trinary", "scale", "raw")
#: Largest coordinate magnitude accepted (m), as for JSON maps.
MAX_COORD = 1e6
_FREE, _OCCUPIED, _UNKNOWN = 0, 100, -1


class MapWarning(UserWarning):
    """A map setting that loads, but probably not as its author meant."""


def is_map_yaml(path: str | os.PathLike) -> bool:
    """Whether ``path`` names an occupancy-grid map (``.yaml`` / ``.yml``)."""
    return Path(path).suffix.lower() in (".yaml", ".yml")


# ----------------------------------------------------------------------------- YAML

@dataclass(frozen=True)
class MapInfo:
    """The fields of a map YAML file (nav2 names and meanings)."""

    yaml: Path  #: the YAML file
    image: Path  #: the image, resolved against the YAML's folder
    resolution: float  #: metres per cell
    origin: tuple[float, float, float]  #: pose of the lower-left corner of the lower-left cell
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str  #: "trinary", "scale" or "raw"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _num(v: Any) -> Any:
    """A YAML scalar as a number where nav2 (yaml-cpp) would read one: numbers, and strings
    such as ``3.0e9`` that YAML 1.1 leaves as text; anything else unchanged."""
    if isinstance(v, str):
        try:
            return float(v.strip())
        except ValueError:
            return v
    return v


def read_map_yaml(path: str | os.PathLike) -> MapInfo:
    """Parse and check a map YAML file; every problem is one ``UserError`` naming the file
    and the field. Required (as in nav2): ``image``, ``resolution``, ``origin``, ``negate``,
    ``occupied_thresh``, ``free_thresh``; optional: ``mode`` (default ``trinary``). Other
    keys are ignored, as nav2 does."""
    import yaml

    p = Path(path)
    text = read_user_text(p, "a map YAML file")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark else ""
        what = getattr(exc, "problem", None) or str(exc)
        raise UserError(f"{p}: invalid YAML{where}: {what}") from None
    except RecursionError:
        raise UserError(f"{p}: YAML nested too deeply (a map YAML file is a flat mapping)") \
            from None
    if not isinstance(data, dict):
        raise UserError(f"{p}: expected a YAML mapping with image, resolution, origin, "
                        f"negate, occupied_thresh and free_thresh, got {type(data).__name__}")

    def err(field: str, msg: str) -> UserError:
        return UserError(f"{p}: {field}: {msg}")

    for key in ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"):
        if key not in data:
            raise UserError(f"{p}: missing required field {key!r}")
    image = data["image"]
    if not isinstance(image, str) or not image.strip():
        raise err("image", f"expected the image file name, got {image!r}")
    res = _num(data["resolution"])
    if not _is_number(res) or not math.isfinite(res) or res <= 0:
        raise err("resolution", f"expected a positive number of metres per cell, got {res!r}")
    origin = data["origin"]
    if isinstance(origin, list):
        origin = [_num(v) for v in origin]
    if not (isinstance(origin, list) and len(origin) == 3
            and all(_is_number(v) and math.isfinite(v) for v in origin)):
        raise err("origin", f"expected [x, y, yaw] (3 finite numbers), got {origin!r}")
    if max(abs(origin[0]), abs(origin[1])) > MAX_COORD:
        raise err("origin", f"{origin[:2]!r} is beyond ±{MAX_COORD:,.0f} m (coordinates are "
                  "in metres)")
    if origin[2] != 0:
        raise err("origin", f"yaw {origin[2]!r} is not supported: visloc needs an "
                  "axis-aligned grid (yaw 0); rotate the image and set yaw to 0")
    negate = data["negate"]
    if not isinstance(negate, (int, bool)):
        raise err("negate", f"expected 0, 1, true or false, got {negate!r}")
    thresh = {}
    for key in ("occupied_thresh", "free_thresh"):
        v = _num(data[key])
        if not _is_number(v) or not math.isfinite(v) or not 0 <= v <= 1:
            raise err(key, f"expected a number between 0 and 1, got {v!r}")
        thresh[key] = float(v)
    mode = data.get("mode", "trinary")
    if mode not in MODES:
        raise err("mode", f"expected one of {', '.join(MODES)}, got {mode!r}")
    if thresh["free_thresh"] >= thresh["occupied_thresh"] and mode != "raw":
        raise err("free_thresh", f"{thresh['free_thresh']:g} must be below occupied_thresh "
                  f"{thresh['occupied_thresh']:g}")
    img = Path(image)
    if not img.is_absolute():
        img = p.parent / img
    return MapInfo(yaml=p, image=img, resolution=float(res),
                   origin=(float(origin[0]), float(origin[1]), 0.0), negate=bool(negate),
                   occupied_thresh=thresh["occupied_thresh"],
                   free_thresh=thresh["free_thresh"], mode=mode)


# ----------------------------------------------------------------------------- image

def read_map_image(info: MapInfo) -> tuple[np.ndarray, np.ndarray | None, int]:
    """The image as channels: ``rgb`` ``(h, w, 3)`` integers, ``alpha`` ``(h, w)`` (opaque =
    ``maxval``) or ``None`` when the image has no alpha channel, and ``maxval`` (255 or
    65535). Row 0 is the image's first row (the top of the map)."""
    from PIL import Image, UnidentifiedImageError

    where = f"{info.yaml}: image"
    try:
        im = Image.open(info.image)
        im.load()
    except FileNotFoundError:
        raise UserError(f"{where}: no such file {str(info.image)!r}") from None
    except IsADirectoryError:
        raise UserError(f"{where}: {str(info.image)!r} is a directory") from None
    except UnidentifiedImageError:
        raise UserError(f"{where}: {str(info.image)!r} is not an image that can be read "
                        "(expected PGM, PNG or another common format)") from None
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        raise UserError(f"{where}: cannot read {str(info.image)!r}: {exc}") from None
    if im.width == 0 or im.height == 0:
        raise UserError(f"{where}: {str(info.image)!r} is empty")
    far = max(abs(info.origin[0]) + im.width * info.resolution,
              abs(info.origin[1]) + im.height * info.resolution)
    if far > MAX_COORD:
        raise UserError(f"{info.yaml}: resolution: {info.resolution!r} m per cell puts the "
                        f"{im.width} x {im.height} image beyond ±{MAX_COORD:,.0f} m")
    mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L", "I;16N", "I"):
        g = np.asarray(im, dtype=np.int64)
        if g.min() < 0 or g.max() > 65535:
            raise UserError(f"{where}: {str(info.image)!r}: pixel values outside 0..65535")
        return np.repeat(g[:, :, None], 3, axis=2), None, 65535
    has_alpha = mode in ("RGBA", "LA", "PA", "La", "RGBa") or "transparency" in im.info
    try:
        arr = np.asarray(im.convert("RGBA" if has_alpha else "RGB"), dtype=np.int64)
    except (ValueError, OSError) as exc:
        raise UserError(f"{where}: {str(info.image)!r}: unsupported image mode {mode!r} "
                        f"({exc})") from None
    return arr[:, :, :3], (arr[:, :, 3] if has_alpha else None), 255


def cell_values(info: MapInfo, rgb: np.ndarray, alpha: np.ndarray | None,
                maxval: int = 255) -> np.ndarray:
    """nav2's cell values ``(h, w)`` int8 (0 free, 100 occupied, -1 unknown, 1..99 scale or
    raw probabilities), row 0 = the image's first row. Same arithmetic as nav2 with a 16-bit
    quantum (a channel value ``v`` of 8 bits is the quantum ``257 v``)."""
    q = 65535 // maxval  # 257 for 8-bit images, 1 for 16-bit ones
    channels = rgb.astype(np.float64)
    total = channels.sum(axis=2) * q
    count = 3
    if info.mode == "trinary" and alpha is not None:
        total = total + alpha.astype(np.float64) * q
        count = 4
    shade = (total / count) / 65535.0
    out = np.empty(shade.shape, dtype=np.int8)
    if info.mode == "raw":
        pct = np.floor(shade * 255 + 0.5)  # std::round, for non-negative values
        ok = (pct >= 0) & (pct <= 100)
        out[:] = _UNKNOWN
        out[ok] = pct[ok].astype(np.int8)
        return out
    occ = shade if info.negate else 1.0 - shade
    occupied = info.occupied_thresh < occ
    free = ~occupied & (occ < info.free_thresh)
    if info.mode == "trinary":
        out[:] = _UNKNOWN
    else:  # scale
        mid = np.rint((occ - info.free_thresh)
                      / (info.occupied_thresh - info.free_thresh) * 100.0)
        out[:] = np.clip(mid, -128, 127).astype(np.int8)
        if alpha is not None:
            transparent = alpha != maxval
            occupied &= ~transparent
            free &= ~transparent
            out[transparent] = _UNKNOWN
    out[occupied] = _OCCUPIED
    out[free] = _FREE
    return out


# ----------------------------------------------------------------------------- the grid

@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A loaded grid: nav2 cell ``values`` ``(h, w)`` int8, row 0 = the top of the map.

    Cell ``(i, j)`` (image row ``i``, column ``j``) covers
    ``[x0 + j r, x0 + (j+1) r] x [y0 + (h-1-i) r, y0 + (h-i) r]`` with ``r`` = resolution
    and ``(x0, y0)`` = origin.
    """

    values: np.ndarray
    origin: tuple[float, float]
    resolution: float
    source: str = ""
    #: The margins (whole cells) of the environment built from this grid: E+ is the boundary
    #: of the non-free cells dilated by ``outer_cells``, E- that of the occupied cells eroded
    #: by ``inner_cells`` (:func:`grid_environment`).
    inner_cells: int = 0
    outer_cells: int = 0
    #: Chords per occupied polygon added to E- (:func:`grid_environment`).
    inner_chords: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    @property
    def free(self) -> np.ndarray:
        """``(h, w)`` bool: free cells (value 0)."""
        return self.values == _FREE

    @property
    def occupied(self) -> np.ndarray:
        """``(h, w)`` bool: occupied cells (value 100)."""
        return self.values == _OCCUPIED

    def xs(self) -> np.ndarray:
        """Cell boundary abscissae ``x0 + j r``, ``j = 0..w`` (the one formula used for all
        geometry, so cells, E-, E and E+ share their coordinates exactly)."""
        return self.origin[0] + np.arange(self.shape[1] + 1) * self.resolution

    def ys(self) -> np.ndarray:
        """Cell boundary ordinates ``y0 + k r``, ``k = 0..h`` (k = 0 is the bottom)."""
        return self.origin[1] + np.arange(self.shape[0] + 1) * self.resolution

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(left, right, bottom, top)`` in metres (matplotlib ``imshow`` order)."""
        xs, ys = self.xs(), self.ys()
        return float(xs[0]), float(xs[-1]), float(ys[0]), float(ys[-1])

    @property
    def bounds(self) -> np.ndarray:
        """``[xmin, ymin, xmax, ymax]``: the map's extent."""
        left, right, bottom, top = self.extent
        return np.array([left, bottom, right, top])

    def _padded_xs_ys(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        h, w = self.shape
        r = self.resolution
        return (self.origin[0] + np.arange(-k, w + k + 1) * r,
                self.origin[1] + np.arange(-k, h + k + 1) * r)

    def outer_mask(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cells bounded by E+: the non-free cells dilated by :attr:`outer_cells`, as
        ``(mask, xs, ys)`` (row 0 = bottom; the array is padded by the margin)."""
        k = self.outer_cells
        xs, ys = self._padded_xs_ys(k)
        return dilate(~self.free[::-1], k), xs, ys

    def nonfree_edges(self) -> np.ndarray:
        """The boundary of the union of the closed non-free cells (the true obstacles) as
        maximal segments ``(m, 2, 2)`` (:func:`boundary_segments`): what the simulator's
        lines of sight are tested against."""
        return boundary_segments(~self.free[::-1], self.xs(), self.ys())

    def solid_rectangles(self, which: str = "outer") -> np.ndarray:
        """``(n, 4)`` ``[xmin, ymin, xmax, ymax]``: interior-disjoint rectangles whose union
        is the solid bounded by E+ (``"outer"``: robots never enter it) or by E-
        (``"inner"``: the sealed eroded occupied cells). Unlike the rings of E+, these pieces have
        no holes, so "a robot is never inside one of them" holds in free space that walls
        enclose."""
        mask, xs, ys = self._solid_mask(which)
        rects, _ = rectangles(mask)
        return np.stack([xs[rects[:, 2]], ys[rects[:, 0]], xs[rects[:, 3]], ys[rects[:, 1]]],
                        axis=1).reshape(-1, 4)

    def solid_rings(self, which: str = "outer") -> list[np.ndarray]:
        """The :meth:`solid_rectangles` as closed rings ``(4, 2)`` (counter-clockwise):
        rings whose interiors robots never enter, for the free-space prior."""
        r = self.solid_rectangles(which)
        return list(np.stack([r[:, [0, 1]], r[:, [2, 1]], r[:, [2, 3]], r[:, [0, 3]]], axis=1))

    def _solid_mask(self, which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if which == "outer":
            return self.outer_mask()
        if which == "inner":
            from visloc.maps.chords import sealed_cells

            cache = self.__dict__.setdefault("_polygons", {})
            if "sealed" not in cache:
                cache["sealed"] = sealed_cells(erode(self.occupied[::-1], self.inner_cells),
                                               self.free[::-1])
            return cache["sealed"], self.xs(), self.ys()
        raise ValueError(f"which: expected 'outer' or 'inner', got {which!r}")

    def solid_polygons(self, which: str = "outer") -> list[tuple[np.ndarray, ...]]:
        """The solid bounded by E+ (``"outer"``) or by E- (``"inner"``) as the exact union
        of its cells: polygons with holes ``(exterior, *holes)``, interior-disjoint
        (:func:`visloc.maps.trace.cell_polygons`). Free space that walls enclose is a hole,
        and two solid cells that share an edge share no edge of the union (no seam)."""
        from visloc.maps.trace import cell_polygons

        cache = self.__dict__.setdefault("_polygons", {})
        if which not in cache:
            cache[which] = cell_polygons(*self._solid_mask(which))
        return cache[which]

    def solid_region(self, which: str = "outer"):
        """The union of :meth:`solid_polygons` as a shapely geometry (may have holes)."""
        from visloc.maps.environment import polygons_geometry

        return polygons_geometry(self.solid_polygons(which), disjoint=True)

    def display_image(self) -> np.ndarray:
        """``(h, w)`` uint8 grey levels for drawing: free 254, occupied 0, unknown 205,
        intermediate values from 254 (0 %) down to 0 (100 %)."""
        v = self.values.astype(np.float64)
        img = np.where(v < 0, 205.0, np.round(254.0 * (1.0 - np.clip(v, 0, 100) / 100.0)))
        return img.astype(np.uint8)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OccupancyGrid):
            return NotImplemented
        return (np.array_equal(self.values, other.values) and self.origin == other.origin
                and self.resolution == other.resolution)

    def __repr__(self) -> str:
        h, w = self.shape
        return (f"OccupancyGrid({w} x {h} cells at {self.resolution:g} m, origin "
                f"{self.origin}, {int(self.free.sum())} free, {int(self.occupied.sum())} "
                "occupied)")


def load_occupancy_grid(path: str | os.PathLike) -> OccupancyGrid:
    """Read a map YAML and its image into an :class:`OccupancyGrid` (nav2 semantics); warn
    (:class:`MapWarning`) when ``free_thresh`` makes unknown (205) pixels free."""
    info = read_map_yaml(path)
    rgb, alpha, maxval = read_map_image(info)
    values = cell_values(info, rgb, alpha, maxval)
    if info.mode != "raw" and not info.negate and info.free_thresh > UNKNOWN_OCC:
        n205 = int(np.count_nonzero(np.all(rgb == 205 * (maxval // 255), axis=2)))
        warnings.warn(
            f"{info.yaml}: free_thresh {info.free_thresh:g} is above 50/255 ≈ 0.196, so "
            f"pixels of value 205 (the value map savers write for unknown space; {n205} in "
            "this image) load as free: unknown regions become open space. Set free_thresh "
            "to 0.196 or lower to keep them unknown.", MapWarning, stacklevel=2)
    return OccupancyGrid(values=values, origin=(info.origin[0], info.origin[1]),
                         resolution=info.resolution, source=str(info.yaml))


# ----------------------------------------------------------------------------- geometry

#: A grid map's chords by default (``inner_chords``: each place of the sealed solid's
#: boundary gets this many chords, :func:`visloc.maps.chords.ring_chords`; 0: none).
#: docs/occupancy.md has the measurements.
GRID_CHORDS = 1

def _runs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of equal non-zero values along each row of ``t`` ``(n, m)``.

    Returns ``(row, start, stop, value)``: ``t[row, start:stop] == value`` and the run cannot
    be extended. Vectorized (row-major order).
    """
    n, m = t.shape
    pad = np.zeros((n, m + 2), dtype=t.dtype)
    pad[:, 1:-1] = t
    change = pad[:, 1:] != pad[:, :-1]  # (n, m + 1): boundary b is between b - 1 and b
    starts = change & (pad[:, 1:] != 0)
    stops = change & (pad[:, :-1] != 0)
    rs, cs = np.nonzero(starts)
    re, ce = np.nonzero(stops)
    return rs, cs, ce, t[rs, cs]


def boundary_segments(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray,
                      labels: np.ndarray | None = None) -> np.ndarray:
    """The boundary of the closed union of the cells of ``mask``, as maximal segments.

    ``mask`` ``(h, w)`` bool with row 0 at the bottom; cell ``(k, j)`` is
    ``[xs[j], xs[j+1]] x [ys[k], ys[k+1]]``; outside the array counts as empty. A unit edge
    between a cell in the set and one outside it is on the boundary; consecutive collinear
    unit edges are merged when the set is on the same side (so cells touching at a corner
    stay apart) and, if ``labels`` ``(h, w)`` int >= 0 is given, when the cells of the set
    beside them have the same label. Segments are oriented with the set on their left
    (exterior rings counter-clockwise). Returns ``(m, 2, 2)``.
    """
    m = np.asarray(mask, dtype=bool)
    h, w = m.shape
    lab = (np.zeros((h, w), dtype=np.int64) if labels is None
           else np.asarray(labels, dtype=np.int64))
    key = np.where(m, lab + 1, 0)  # > 0 inside the set
    pad = np.zeros((h + 2, w + 2), dtype=np.int64)
    pad[1:-1, 1:-1] = key
    # Horizontal edges at y = ys[k], k = 0..h: below = row k-1, above = row k.
    below, above = pad[:-1, 1:-1], pad[1:, 1:-1]
    th = np.where((below > 0) & (above == 0), below, np.where((above > 0) & (below == 0),
                                                              -above, 0))
    k, a, b, v = _runs(th)
    y = ys[k]
    # set below (v > 0): heading west (xs[b] -> xs[a]); set above: heading east
    x1 = np.where(v > 0, xs[b], xs[a])
    x2 = np.where(v > 0, xs[a], xs[b])
    horiz = np.stack([np.stack([x1, y], axis=1), np.stack([x2, y], axis=1)], axis=1)
    # Vertical edges at x = xs[j], j = 0..w: left = column j-1, right = column j.
    left, right = pad[1:-1, :-1], pad[1:-1, 1:]
    tv = np.where((left > 0) & (right == 0), left, np.where((right > 0) & (left == 0),
                                                            -right, 0))
    j, a, b, v = _runs(np.ascontiguousarray(tv.T))
    x = xs[j]
    # set on the left (v > 0): heading north (ys[a] -> ys[b]); set on the right: south
    y1 = np.where(v > 0, ys[a], ys[b])
    y2 = np.where(v > 0, ys[b], ys[a])
    vert = np.stack([np.stack([x, y1], axis=1), np.stack([x, y2], axis=1)], axis=1)
    return np.concatenate([horiz, vert]).reshape(-1, 2, 2).astype(np.float64)


def rectangles(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interior-disjoint rectangles covering ``mask`` ``(h, w)`` exactly (row 0 = bottom).

    Each row's maximal runs of set cells, a run merged with the identical runs (same
    columns) of the rows just above it. Returns ``rects`` ``(n, 4)`` int
    ``[row0, row1, col0, col1]`` (half-open cell ranges) and ``labels`` ``(h, w)`` int
    (the rectangle of each set cell, -1 elsewhere).
    """
    m = np.asarray(mask, dtype=bool)
    h, w = m.shape
    r, c0, c1, _ = _runs(m.astype(np.int8))
    labels = np.full((h, w), -1, dtype=np.int64)
    if len(r) == 0:
        return np.zeros((0, 4), dtype=np.int64), labels
    order = np.lexsort((r, c1, c0))
    rs, a, b = r[order], c0[order], c1[order]
    new = np.ones(len(rs), dtype=bool)
    new[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1]) | (rs[1:] != rs[:-1] + 1)
    gid_sorted = np.cumsum(new) - 1
    gid = np.empty(len(r), dtype=np.int64)
    gid[order] = gid_sorted
    n = int(gid_sorted[-1]) + 1
    row0 = np.full(n, h, dtype=np.int64)
    row1 = np.zeros(n, dtype=np.int64)
    np.minimum.at(row0, gid, r)
    np.maximum.at(row1, gid, r + 1)
    col0 = np.zeros(n, dtype=np.int64)
    col1 = np.zeros(n, dtype=np.int64)
    col0[gid] = c0
    col1[gid] = c1
    lengths = c1 - c0
    rows = np.repeat(r, lengths)
    offs = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    labels[rows, np.repeat(c0, lengths) + offs] = np.repeat(gid, lengths)
    return np.stack([row0, row1, col0, col1], axis=1), labels


def _box_sum(a: np.ndarray, k: int, axis: int) -> np.ndarray:
    """Sum of ``a`` over windows ``[i - k, i + k]`` along ``axis`` (zero outside)."""
    a = np.moveaxis(a.astype(np.int64), axis, 0)
    pad = np.zeros((a.shape[0] + 2 * k + 1,) + a.shape[1:], dtype=np.int64)
    np.cumsum(a, axis=0, out=pad[k + 1: k + 1 + a.shape[0]])
    pad[k + 1 + a.shape[0]:] = pad[k + a.shape[0]]
    out = pad[2 * k + 1:] - pad[: a.shape[0]]
    return np.moveaxis(out, 0, axis)


def dilate(mask: np.ndarray, k: int) -> np.ndarray:
    """Cells within Chebyshev distance ``k`` of a set cell, on an array padded by ``k`` on
    every side (``(h + 2k, w + 2k)``): the union of the cells grown by ``k`` cells."""
    m = np.asarray(mask, dtype=bool)
    if k <= 0:
        return m.copy()
    p = np.zeros((m.shape[0] + 2 * k, m.shape[1] + 2 * k), dtype=bool)
    p[k:-k, k:-k] = m
    return (_box_sum(_box_sum(p, k, 0) > 0, k, 1)) > 0


def erode(mask: np.ndarray, k: int) -> np.ndarray:
    """Cells whose whole ``(2k+1)``-square neighbourhood is set (outside counts as unset):
    the set shrunk by ``k`` cells."""
    m = np.asarray(mask, dtype=bool)
    if k <= 0:
        return m.copy()
    full = 2 * k + 1
    return _box_sum(_box_sum(m, k, 0) == full, k, 1) == full


def _cells(margin: float, resolution: float, field: str) -> int:
    """A margin in whole cells, rounded up (a hair of tolerance for ``m / r`` integers)."""
    if not (_is_number(margin) and math.isfinite(margin) and margin >= 0):
        raise UserError(f"{field}: expected a margin >= 0 metres, got {margin!r}")
    return int(math.ceil(margin / resolution - 1e-9)) if margin > 0 else 0


def grid_environment(grid: OccupancyGrid, name: str | None = None, *,
                     inner_margin: float = 0.0, outer_margin: float = 0.0,
                     inner_chords: int | None = None) -> Environment:
    """The :class:`Environment` of an occupancy grid (module docstring): obstacles = the
    non-free cells as rectangles, ``E-`` = boundary of the sealed occupied cells (shrunk by
    ``inner_margin``) and ``inner_chords`` chords across them (default
    :data:`GRID_CHORDS`), ``E+`` = boundary of the non-free cells (grown by ``outer_margin``);
    margins in metres, applied in whole cells (rounded up); ``solid`` = the grown non-free
    cells merged into polygons with holes (:meth:`OccupancyGrid.solid_polygons`), so that
    free space enclosed by walls stays free (a hole). The grid rides along as ``env.grid``
    (for drawing, and written by :func:`visloc.maps.files.save_environment`)."""
    r = grid.resolution
    kin = _cells(inner_margin, r, "inner_margin")
    kout = _cells(outer_margin, r, "outer_margin")
    # Work with row 0 = the bottom of the map.
    nonfree = ~grid.free[::-1]
    xs, ys = grid.xs(), grid.ys()
    rects, _ = rectangles(nonfree)
    x_lo, x_hi = xs[rects[:, 2]], xs[rects[:, 3]]
    y_lo, y_hi = ys[rects[:, 0]], ys[rects[:, 1]]
    corners = np.stack([np.stack([x_lo, y_lo], 1), np.stack([x_hi, y_lo], 1),
                        np.stack([x_hi, y_hi], 1), np.stack([x_lo, y_hi], 1)], axis=1)
    obstacles = tuple(corners)
    if inner_chords is None:
        inner_chords = GRID_CHORDS
    if not (isinstance(inner_chords, int) and 0 <= inner_chords <= 100):
        raise UserError(f"inner_chords: expected a whole number from 0 to 100, got "
                        f"{inner_chords!r}")
    grid = replace(grid, inner_cells=kin, outer_cells=kout, inner_chords=inner_chords)
    # E-: the boundary of the sealed solid, and chords across it (visloc.maps.chords)
    sealed, _, _ = grid._solid_mask("inner")
    inner = boundary_segments(sealed, xs, ys)
    if inner_chords > 0:
        from visloc.maps.chords import ring_chords
        from visloc.maps.trace import lattice_rings

        rings, _, _ = lattice_rings(sealed)
        inner = np.concatenate([inner, ring_chords(sealed, rings, xs, ys, times=inner_chords)])
    outer = boundary_segments(*grid.outer_mask())
    stem = Path(grid.source).stem if grid.source else "grid"
    env = Environment(name=name or stem, bounds=grid.bounds, obstacles=obstacles,
                      inner=inner, outer=outer, robots_outside_outer=True,
                      solid=tuple(grid.solid_polygons("outer")), grid=grid)
    # derived here from the cells: E- ⊆ E ⊆ E+ and the solid hold by construction (a copy
    # made with dataclasses.replace is checked in full again)
    env.__dict__.setdefault("_cache", {})["derived"] = True
    return env


def load_occupancy_map(path: str | os.PathLike, inner_margin: float | None = None,
                       outer_margin: float | None = None,
                       name: str | None = None) -> Environment:
    """Read a nav2 map YAML (and its image) into an :class:`Environment`
    (:func:`grid_environment`; margins default to 0: the exact cell boundaries)."""
    grid = load_occupancy_grid(path)
    return grid_environment(grid, name=name, inner_margin=inner_margin or 0.0,
                            outer_margin=outer_margin or 0.0)


# ----------------------------------------------------------------------------- writing maps

def write_map(yaml_path: str | os.PathLike, image: np.ndarray, resolution: float,
              origin: tuple[float, float] = (0.0, 0.0), *, negate: int = 0,
              occupied_thresh: float = 0.65, free_thresh: float = 0.196,
              mode: str | None = None, image_name: str | None = None) -> Path:
    """Write ``image`` (``(h, w)`` uint8 grey, or ``(h, w, 2|3|4)``; row 0 = top) as a map:
    a PGM (grey without alpha) or PNG beside ``yaml_path``, and the YAML. Both files are
    written to temporary names first (:func:`visloc.outputs.atomic_path`), then renamed,
    the image first. Returns the YAML path."""
    from PIL import Image

    from visloc.outputs import atomic_path

    y = Path(yaml_path)
    img = np.asarray(image, dtype=np.uint8)
    ext = ".pgm" if img.ndim == 2 else ".png"
    name = image_name or (y.stem + ext)
    img_path = y.parent / name
    lines = [f"image: {name}", f"resolution: {resolution!r}",
             f"origin: [{float(origin[0])!r}, {float(origin[1])!r}, 0.0]",
             f"negate: {int(negate)}", f"occupied_thresh: {occupied_thresh!r}",
             f"free_thresh: {free_thresh!r}"]
    if mode is not None:
        lines.append(f"mode: {mode}")
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (2, 3, 4))):
        raise ValueError(f"image: expected (h, w) or (h, w, 2|3|4), got {img.shape}")
    # the inner context (the image) is renamed first; an error removes both temporaries
    with atomic_path(y) as tmp_yaml, atomic_path(img_path) as tmp_img:
        Image.fromarray(img).save(tmp_img, format="PPM" if ext == ".pgm" else "PNG")
        tmp_yaml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return y


def warehouse_image(width: int = 1000, height: int = 1700, seed: int = 0, *,
                    wall: int = 4, margin: int = 10, noise: float = 0.05) -> np.ndarray:
    """A synthetic warehouse grid image ``(height, width)`` uint8 (row 0 = top): unknown
    (205) around an outer wall (0) ``wall`` cells thick, free (254) inside, interior walls
    with door gaps, and rows of shelves (solid rectangles, some with unknown cells beside
    them, as a scanner leaves behind them). ``noise``: the chance that a free cell beside an
    occupied one is occupied too (ragged edges, as in maps built from scans), and a
    hundredth of it for isolated occupied speckles. Deterministic for a ``seed``."""
    if width < 200 or height < 200:
        raise ValueError(f"warehouse_image: needs at least 200 x 200 cells, got {width} x "
                         f"{height}")
    rng = np.random.default_rng(seed)
    img = _walled(height, width, margin, wall)
    t, b, lft, rgt = margin, height - margin, margin, width - margin
    # interior walls: two horizontal, one vertical, with doors
    for frac in (0.35, 0.7):
        y0 = int(height * frac)
        img[y0: y0 + wall - 1, lft + wall: rgt - wall] = 0
        for _ in range(3):
            d = int(rng.integers(lft + 40, rgt - 80))
            img[y0: y0 + wall - 1, d: d + 40] = 254
    x0 = int(width * 0.5)
    img[t + wall: int(height * 0.35), x0: x0 + wall - 1] = 0
    img[int(height * 0.15): int(height * 0.15) + 40, x0: x0 + wall - 1] = 254
    # shelves: rows of long thin blocks in each hall
    halls = [(t + wall + 30, int(height * 0.35) - 30), (int(height * 0.35) + 30,
                                                         int(height * 0.7) - 30),
             (int(height * 0.7) + 30, b - wall - 30)]
    for y_lo, y_hi in halls:
        y = y_lo
        while y + 25 < y_hi:
            x = lft + wall + 30
            while x + 60 < rgt - wall - 30:
                length = int(rng.integers(60, 160))
                length = min(length, rgt - wall - 30 - x)
                depth = int(rng.integers(8, 16))
                if rng.random() < 0.85 and not (x <= x0 + wall and x + length >= x0):
                    img[y: y + depth, x: x + length] = 0
                    if rng.random() < 0.3:
                        img[y + depth: y + depth + 3, x + 5: x + length - 5] = 205
                x += length + int(rng.integers(25, 45))
            y += int(rng.integers(45, 70))
    return _ragged(img, rng, noise)


def office_image(seed: int = 0, *, noise: float = 0.05) -> np.ndarray:
    """A synthetic office floor grid image ``(300, 400)`` uint8 (20 x 15 m at 5 cm cells):
    the outer wall of :func:`warehouse_image`, a corridor along the middle, four offices on
    each side with a door each, two desks or cabinets in every office, ragged edges
    (``noise`` as in :func:`warehouse_image`). Deterministic for a ``seed``."""
    rng = np.random.default_rng(seed)
    h, w, m, t = 300, 400, 14, 4
    img = _walled(h, w, 10, 4)
    cy0, cy1 = 130, 170  # the corridor's rows
    img[cy0 - t:cy0, m:w - m] = 0
    img[cy1:cy1 + t, m:w - m] = 0
    xs = np.linspace(m, w - m, 5).astype(int)
    for k in range(4):
        a, b = xs[k], xs[k + 1]
        if k:  # the wall between two offices, on both sides of the corridor
            img[m:cy0, a - 2:a + 2] = 0
            img[cy1:h - m, a - 2:a + 2] = 0
        for wy0, wy1, side in ((cy0 - t, cy0, -1), (cy1, cy1 + t, 1)):
            d = int(rng.integers(a + 10, b - 30))
            img[wy0:wy1, d:d + 18] = 254  # the door
            ry0, ry1 = (m + 10, cy0 - 20) if side < 0 else (cy1 + 20, h - m - 10)
            for _ in range(2):  # a desk and a cabinet
                dw, dh = int(rng.integers(15, 30)), int(rng.integers(8, 16))
                x = int(rng.integers(a + 8, b - 8 - dw))
                y = int(rng.integers(ry0, ry1 - dh))
                img[y:y + dh, x:x + dw] = 0
    return _ragged(img, rng, noise)


def lab_image(seed: int = 0, *, furniture: int = 120, noise: float = 0.05) -> np.ndarray:
    """A synthetic lab grid image ``(400, 400)`` uint8 (20 x 20 m at 5 cm cells): the outer
    wall of :func:`warehouse_image`, 4 x 4 rooms with a door in each inner wall piece,
    ``furniture`` solid blocks spread over the rooms, ragged edges (``noise`` as in
    :func:`warehouse_image`). Deterministic for a ``seed``."""
    rng = np.random.default_rng(seed)
    h = w = 400
    m = 14
    img = _walled(h, w, 10, 4)
    edges = np.linspace(m, w - m, 5).astype(int)
    for e in edges[1:-1]:
        img[m:h - m, e - 2:e + 2] = 0
        img[e - 2:e + 2, m:w - m] = 0
    rooms = [(edges[i], edges[i + 1], edges[j], edges[j + 1]) for i in range(4)
             for j in range(4)]
    for i in range(4):
        for j in range(4):
            x0, x1, y0, y1 = edges[i], edges[i + 1], edges[j], edges[j + 1]
            if i < 3:  # a door in the east wall
                d = int(rng.integers(y0 + 8, y1 - 28))
                img[d:d + 18, x1 - 2:x1 + 2] = 254
            if j < 3:  # a door in the south wall
                d = int(rng.integers(x0 + 8, x1 - 28))
                img[y1 - 2:y1 + 2, d:d + 18] = 254
    for k in range(furniture):
        x0, x1, y0, y1 = rooms[k % 16]
        fw, fh = int(rng.integers(5, 20)), int(rng.integers(5, 20))
        x = int(rng.integers(x0 + 6, x1 - 6 - fw))
        y = int(rng.integers(y0 + 6, y1 - 6 - fh))
        img[y:y + fh, x:x + fw] = 0
    return _ragged(img, rng, noise)


def _walled(height: int, width: int, margin: int, wall: int) -> np.ndarray:
    """Unknown (205) around an outer wall (0) ``wall`` cells thick, ``margin`` cells in from
    the image's edge, free (254) inside."""
    img = np.full((height, width), 205, dtype=np.uint8)
    img[margin:height - margin, margin:width - margin] = 0
    img[margin + wall:height - margin - wall, margin + wall:width - margin - wall] = 254
    return img


def _ragged(img: np.ndarray, rng: np.random.Generator, noise: float) -> np.ndarray:
    """Ragged edges, as in maps built from scans: a free cell beside an occupied one becomes
    occupied with chance ``noise``, any other free cell with chance ``noise / 100``."""
    if noise > 0:
        occ = img == 0
        near = np.zeros_like(occ)
        near[1:] |= occ[:-1]
        near[:-1] |= occ[1:]
        near[:, 1:] |= occ[:, :-1]
        near[:, :-1] |= occ[:, 1:]
        u = rng.random(img.shape)
        free = img == 254
        img[free & near & (u < noise)] = 0
        img[free & ~near & (u > 1 - noise / 100)] = 0
    return img
