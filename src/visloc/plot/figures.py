"""Figures and animations of environments and runs (headless, matplotlib Agg).

Every function returns a :class:`matplotlib.figure.Figure` drawn on an Agg canvas (no pyplot,
no GUI, and the user's interactive backend is left alone), or draws into an ``ax`` you pass:

- :func:`plot_environment` -- the map alone: true obstacles (filled, hatched), inner segments
  ``E-`` (solid) and outer segments ``E+`` (dashed), the region border, a 1 m scale bar;
- :func:`plot_state` -- the map plus robots: true positions, their boxes and the lines of
  sight of the pairs that see each other;
- :func:`plot_run` -- :func:`plot_state` at one step of a recorded
  :class:`~visloc.sim.RunResult`;
- :func:`plot_widths` -- box widths over time (per robot thin, team mean thick, cm), beside
  an optional odometry-only baseline run;
- :func:`animate_run` -- a GIF (Pillow) or MP4 (ffmpeg) of a recorded run, one frame per
  ``every`` steps.

Styles are chosen to survive greyscale printing: obstacles light grey with hatching, ``E-``
solid mid-dark blue, ``E+`` dashed black, boxes solid vermillion outlines with a faint fill,
lines of sight dotted green, robots black dots (Okabe-Ito colour-blind-safe colours, with
distinct lightness and line styles).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse, Patch, Polygon, Rectangle

from visloc.errors import UserError
from visloc.maps.environment import Environment
from visloc.text import plural

__all__ = [
    "STYLE", "FIGURE_EXTENSIONS", "ANIMATION_EXTENSIONS", "new_figure", "plot_environment",
    "plot_state", "plot_run", "plot_widths", "animate_run", "animation_steps",
    "ffmpeg_available", "check_output_path", "save_figure", "environment_title",
]

#: File extensions :func:`save_figure` writes.
FIGURE_EXTENSIONS: tuple[str, ...] = (".png", ".svg", ".pdf")
#: File extensions :func:`animate_run` writes (``.mp4`` needs ffmpeg).
ANIMATION_EXTENSIONS: tuple[str, ...] = (".gif", ".mp4")

#: Drawing styles (Okabe-Ito colours; lightness and line style differ so greyscale works).
STYLE: dict[str, dict[str, Any]] = {
    "obstacle": dict(facecolor="#c8c8c8", edgecolor="#8a8a8a", hatch="////", linewidth=0.5),
    "inner": dict(color="#0072B2", linestyle="solid", linewidth=1.5),
    "outer": dict(color="#000000", linestyle=(0, (4.0, 2.0)), linewidth=1.0),
    "region": dict(color="#000000", linestyle="solid", linewidth=1.2),
    "box": dict(edgecolor="#D55E00", facecolor=(0.835, 0.369, 0.0, 0.10), linewidth=1.4),
    "sight": dict(color="#009E73", linestyle=(0, (1.0, 1.5)), linewidth=0.9, alpha=0.9),
    "robot": dict(marker="o", markersize=5.0, markerfacecolor="#000000",
                  markeredgecolor="#ffffff", markeredgewidth=0.8, linestyle="none"),
    "point": dict(marker="+", markersize=7.0, markeredgecolor="#0072B2",
                  markeredgewidth=1.3, linestyle="none"),
    "ellipse": dict(edgecolor="#0072B2", facecolor="none", linewidth=1.0),
    "lost": dict(marker="X", markersize=8.0, markerfacecolor="#CC79A7",
                 markeredgecolor="#000000", markeredgewidth=0.8, linestyle="none"),
    "label": dict(fontsize=7, color="#000000", ha="left", va="top"),
    "landmark": dict(edgecolor="#56B4E9", facecolor=(0.337, 0.706, 0.914, 0.25),
                     linewidth=1.2),
    "landmark_marker": dict(marker="*", markersize=9.0, markerfacecolor="#56B4E9",
                            markeredgecolor="#000000", markeredgewidth=0.6, linestyle="none"),
}

_MAP_FIGSIZE = (8.4, 6.4)  # inches; map axes on the left, legend and scale bar on the right
_MAP_RECT = (0.12, 0.08, 0.56, 0.84)  # axes position (left, bottom, width, height), figure fraction
_PAD = 0.25  # metres of margin around the region


# ----------------------------------------------------------------------------- files

def new_figure(figsize: tuple[float, float] = _MAP_FIGSIZE, dpi: float = 100) -> Figure:
    """A :class:`~matplotlib.figure.Figure` on its own Agg canvas (no pyplot, no GUI)."""
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def check_output_path(path: str | os.PathLike, extensions: Sequence[str],
                      option: str = "--out") -> Path:
    """Validate an output path: known extension, not a directory, existing and writable
    parent directory (:func:`visloc.outputs.check_output`).

    Overwrites are allowed (the user named the file); the file is replaced only once the new
    one is complete (:func:`visloc.outputs.atomic_path`). Raises :class:`UserError`.
    """
    from visloc.outputs import check_output

    p = Path(path)
    if p.is_dir():
        raise UserError(f"{option} {p}: is a directory; give a file name such as "
                        f"{p / ('figure' + extensions[0])}")
    return check_output(path, option, extensions=extensions)


def save_figure(fig: Figure, path: str | os.PathLike, dpi: float | None = None) -> Path:
    """Write ``fig`` to ``path`` (.png, .svg or .pdf, by extension) and return the path.

    The image keeps the figure's size: a PNG is ``figsize * dpi`` pixels (no tight crop).
    """
    from visloc.outputs import atomic_path

    p = check_output_path(path, FIGURE_EXTENSIONS)
    try:
        with atomic_path(p) as tmp:  # an interrupted save never leaves a partial file at p
            fig.savefig(tmp, dpi=dpi if dpi is not None else fig.dpi,
                        format=p.suffix[1:].lower())
    except OSError as exc:
        raise UserError(f"{p}: cannot write: {exc.strerror or exc}") from None
    return p


# ----------------------------------------------------------------------------- environment

def environment_title(env: Environment) -> str:
    """``"E2 — 16 obstacles, 59 inner / 69 outer segments"``."""
    return (f"{env.name} — {plural(len(env.obstacles), 'obstacle')}, {len(env.inner)} inner / "
            f"{plural(len(env.outer), 'outer segment')}")


def _map_axes(ax: Axes | None, figsize: tuple[float, float], dpi: float) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure, ax
    fig = new_figure(figsize, dpi)
    return fig, fig.add_axes(_MAP_RECT)


def _scale_bar(ax: Axes, env: Environment) -> None:
    """A 1 m (or larger, for big maps) scale bar just right of the axes, at the bottom."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    f = map_frame(env)
    span = float(max(f[2] - f[0], f[3] - f[1]))
    length = next(v for v in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, np.inf)
                  if v >= span / 10)
    if not np.isfinite(length):
        length = span / 10
    bar = AnchoredSizeBar(ax.transData, length, f"{length:g} m", loc="lower left",
                          bbox_to_anchor=(1.03, 0.0), bbox_transform=ax.transAxes,
                          pad=0.3, borderpad=0.0, sep=4, frameon=False, size_vertical=0,
                          label_top=False)
    bar.size_bar.get_children()[0].set_linewidth(3.0)
    ax.add_artist(bar)


def _polygon_patch(rings):
    """A patch of a polygon with holes ``(exterior, *holes)`` (a compound path)."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    verts, codes = [], []
    for r in rings:
        verts += [*r.tolist(), r[0].tolist()]
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 1) + [MplPath.CLOSEPOLY]
    return PathPatch(MplPath(verts, codes))


def map_frame(env: Environment) -> np.ndarray:
    """``[xmin, ymin, xmax, ymax]`` to frame a map: its known free space and one metre
    around it, within the map (the free cells of a grid map; ``bounds`` minus ``solid``),
    else its region ``bounds``."""
    b = env.bounds
    grid = getattr(env, "grid", None)
    if grid is None and env.solid:  # a polygon map with a solid: the free space it leaves
        import shapely

        free = shapely.box(*b).difference(env.solid_region())
        if free.is_empty:
            return b
        f = np.array(free.bounds) + [-1.0, -1.0, 1.0, 1.0]
        return np.array([max(f[0], b[0]), max(f[1], b[1]), min(f[2], b[2]), min(f[3], b[3])])
    if grid is None or not grid.free.any():
        return b
    rows, cols = np.nonzero(grid.free[::-1])
    xs, ys = grid.xs(), grid.ys()
    f = np.array([xs[cols.min()] - 1.0, ys[rows.min()] - 1.0, xs[cols.max() + 1] + 1.0,
                  ys[rows.max() + 1] + 1.0])
    return np.array([max(f[0], b[0]), max(f[1], b[1]), min(f[2], b[2]), min(f[3], b[3])])


def _draw_environment(ax: Axes, env: Environment) -> list[Any]:
    """Draw obstacles, E-, E+ and the region border; return legend handles."""
    b = env.bounds
    ax.add_patch(Rectangle((b[0], b[1]), b[2] - b[0], b[3] - b[1], fill=False, zorder=1,
                           **STYLE["region"]))
    grid = getattr(env, "grid", None)
    if grid is not None:  # an occupancy grid: its image in map coordinates, under the segments
        ax.imshow(grid.display_image(), cmap="gray", vmin=0, vmax=255, origin="upper",
                  extent=grid.extent, interpolation="nearest", zorder=0.5)
    elif env.solid is not None and env.solid:  # the solid region, merged (holes: free)
        ax.add_collection(PatchCollection([_polygon_patch(p) for p in env.solid_polygons()[0]],
                                          zorder=2, match_original=False, **STYLE["obstacle"]))
    elif env.obstacles:
        ax.add_collection(PatchCollection([Polygon(p, closed=True) for p in env.obstacles],
                                          zorder=2, match_original=False, **STYLE["obstacle"]))
    if len(env.inner):
        ax.add_collection(LineCollection(env.inner, zorder=3, capstyle="round",
                                         **STYLE["inner"]))
    if len(env.outer):
        ax.add_collection(LineCollection(env.outer, zorder=3, **STYLE["outer"]))
    f = map_frame(env)
    ax.set_xlim(f[0] - _PAD, f[2] + _PAD)
    ax.set_ylim(f[1] - _PAD, f[3] + _PAD)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return [
        (Patch(label="grid: free, occupied, unknown", facecolor="#cdcdcd", edgecolor="#000000",
               linewidth=0.5) if grid is not None
         else Patch(label="solid region (merged)", **STYLE["obstacle"]) if env.solid
         else Patch(label="obstacle E (true)", **STYLE["obstacle"])),
        Line2D([], [], label=f"inner segments E− ({len(env.inner)})", **STYLE["inner"]),
        Line2D([], [], label=f"outer segments E+ ({len(env.outer)})", **STYLE["outer"]),
        Line2D([], [], label="region border", **STYLE["region"]),
    ]


def _legend(ax: Axes, handles: list[Any]) -> None:
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.03, 1.0),
              borderaxespad=0.0, fontsize=8, handlelength=2.6, frameon=False)


def plot_environment(env: Environment, ax: Axes | None = None, *, title: str | None = None,
                     legend: bool = True, scale_bar: bool = True,
                     figsize: tuple[float, float] = _MAP_FIGSIZE, dpi: float = 100) -> Figure:
    """The environment alone (see module docstring for styles); returns the Figure.

    ``title`` defaults to :func:`environment_title` (name and segment counts).
    """
    fig, ax = _map_axes(ax, figsize, dpi)
    handles = _draw_environment(ax, env)
    ax.set_title(environment_title(env) if title is None else title, fontsize=10)
    if legend:
        _legend(ax, handles)
    if scale_bar:
        _scale_bar(ax, env)
    return fig


# ----------------------------------------------------------------------------- robots

def _contains(boxes: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(..., n)`` bool: truth inside its (closed) box."""
    return np.all((boxes[..., 0] <= truth) & (truth <= boxes[..., 1]), axis=-1)


def _known(truth: np.ndarray | None, n: int) -> np.ndarray:
    """``(n,)`` bool: the robots whose true position is known (none without truth)."""
    if truth is None:
        return np.zeros(n, dtype=bool)
    return np.isfinite(np.asarray(truth, dtype=np.float64).reshape(-1, 2)).all(axis=1)


class _StateArtists:
    """The moving parts of a state figure (boxes, robots, lines of sight, labels), updatable
    in place. ``labels``: one name per robot, written inside its box's upper left corner."""

    def __init__(self, ax: Axes, n: int, labels: Sequence[str] | None = None,
                 landmarks: np.ndarray | None = None,
                 landmark_labels: Sequence[str] | None = None):
        self.ax = ax
        self.landmarks = (np.zeros((0, 2, 2)) if landmarks is None
                          else np.asarray(landmarks, dtype=np.float64).reshape(-1, 2, 2))
        self._draw_landmarks(landmark_labels)
        if labels is not None and len(labels) != n:
            raise ValueError(f"labels: expected {n} names, got {len(labels)}")
        self.labels = [ax.text(0.0, 0.0, str(name), zorder=8, visible=False,
                               clip_on=True, **STYLE["label"])
                       for name in (labels or [])]
        self.truth_known = True
        self.sight = LineCollection(np.zeros((0, 2, 2)), zorder=4, **STYLE["sight"])
        ax.add_collection(self.sight)
        self.boxes = [Rectangle((0.0, 0.0), 0.0, 0.0, zorder=5, **STYLE["box"])
                      for _ in range(n)]
        for r in self.boxes:
            ax.add_patch(r)
        (self.robots,) = ax.plot([], [], zorder=6, **STYLE["robot"])
        (self.lost,) = ax.plot([], [], zorder=7, **STYLE["lost"])
        (self.points,) = ax.plot([], [], zorder=6, **STYLE["point"])
        self.ellipses = [Ellipse((0.0, 0.0), 0.0, 0.0, zorder=5, visible=False,
                                 **STYLE["ellipse"]) for _ in range(n)]
        for e in self.ellipses:
            ax.add_patch(e)
        self.has_points = False

    def _draw_landmarks(self, labels: Sequence[str] | None) -> None:
        """The landmarks (fixed subjects, DESIGN section 10): each box, a star at its centre
        and its name; drawn once (they do not move)."""
        lm = self.landmarks
        if not len(lm):
            return
        if labels is not None and len(labels) != len(lm):
            raise ValueError(f"landmark_labels: expected {len(lm)} names, got {len(labels)}")
        for b in lm:
            self.ax.add_patch(Rectangle((b[0, 0], b[1, 0]), b[0, 1] - b[0, 0],
                                        b[1, 1] - b[1, 0], zorder=3, **STYLE["landmark"]))
        c = 0.5 * (lm[..., 0] + lm[..., 1])
        self.ax.plot(c[:, 0], c[:, 1], zorder=3, **STYLE["landmark_marker"])
        for name, b in zip(labels or [], lm, strict=False):
            self.ax.text(b[0, 1], b[1, 0], f" {name}", zorder=8, clip_on=True,
                         **{**STYLE["label"], "va": "bottom", "color": "#1f5f8b"})

    def update_points(self, points: np.ndarray | None, covariances: np.ndarray | None) -> None:
        """The point estimates ``(n, 2)`` and their 2-sigma ellipses (from the covariances
        ``(n, 2, 2)``; the ellipse of ``x`` with ``(x - μ)ᵀ Σ⁻¹ (x - μ) <= 4``), clipped to
        the boxes; ``None``: none drawn."""
        if points is None:
            self.points.set_data([], [])
            for e in self.ellipses:
                e.set_visible(False)
            return
        self.has_points = True
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.points.set_data(pts[:, 0], pts[:, 1])
        lam, vec = np.linalg.eigh(np.asarray(covariances, dtype=np.float64).reshape(-1, 2, 2))
        for e, r, p, lm, v in zip(self.ellipses, self.boxes, pts, lam, vec, strict=True):
            e.set_clip_path(r)  # drawn inside the box only (its place at this step)
            e.set_center(tuple(p))
            e.set_width(4.0 * np.sqrt(max(lm[1], 0.0)))  # 2 sigma each side
            e.set_height(4.0 * np.sqrt(max(lm[0], 0.0)))
            e.set_angle(float(np.degrees(np.arctan2(v[1, 1], v[0, 1]))))
            e.set_visible(True)

    def update(self, truth: np.ndarray | None, boxes: np.ndarray,
               visibility: np.ndarray | None) -> None:
        """Draw step's ``boxes`` ``(n, 2, 2)``, the ``truth`` ``(n, 2)`` where known (``None``
        or NaN: unknown, no marker) and a line of sight for every pair that sees each other
        (``visibility`` ``(n, n)``, 1 = seen), between the true positions when both are
        known, else between the box centres; with landmarks (``visibility`` ``(n, n + m)``)
        also from each robot to each landmark it sees (the landmark box's centre)."""
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 2, 2)
        n = len(boxes)
        known = _known(truth, n)
        pos = (np.full((n, 2), np.nan) if truth is None
               else np.asarray(truth, dtype=np.float64).reshape(-1, 2))
        for r, bx in zip(self.boxes, boxes, strict=True):
            ok = bool(np.all(np.isfinite(bx)) and np.all(bx[:, 1] >= bx[:, 0]))
            r.set_visible(ok)
            if ok:
                r.set_xy((bx[0, 0], bx[1, 0]))
                r.set_width(bx[0, 1] - bx[0, 0])
                r.set_height(bx[1, 1] - bx[1, 0])
        for t, bx in zip(self.labels, boxes, strict=False):
            ok = bool(np.all(np.isfinite(bx)))
            t.set_visible(ok)
            if ok:
                t.set_position((bx[0, 0], bx[1, 1]))  # inside, at the upper left
        inside = known & _contains(boxes, np.where(known[:, None], pos, 0.0))
        lost = known & ~inside
        self.robots.set_data(pos[inside, 0], pos[inside, 1])
        self.lost.set_data(pos[lost, 0], pos[lost, 1])
        if visibility is not None and n > 1:
            centres = np.where(known[:, None], pos, 0.5 * (boxes[..., 0] + boxes[..., 1]))
            i, j = np.triu_indices(n, 1)
            seen = (np.asarray(visibility) == 1)[i, j]
            segs = np.stack([centres[i[seen]], centres[j[seen]]], axis=1)
        else:
            segs = np.zeros((0, 2, 2))
        if visibility is not None and len(self.landmarks):
            centres = np.where(known[:, None], pos, 0.5 * (boxes[..., 0] + boxes[..., 1]))
            marks = 0.5 * (self.landmarks[..., 0] + self.landmarks[..., 1])
            r, j = np.nonzero(np.asarray(visibility)[:, n:] == 1)
            segs = np.concatenate([segs, np.stack([centres[r], marks[j]], axis=1)])
        segs = segs[np.isfinite(segs).all(axis=(1, 2))]
        self.sight.set_segments(segs)

    def handles(self, lost: bool = False) -> list[Any]:
        """Legend handles; the "outside its box" entry only when ``lost``."""
        if self.truth_known:
            out = [Line2D([], [], label="robot (true position)", **STYLE["robot"]),
                   Patch(label="box estimate", **STYLE["box"]),
                   Line2D([], [], label="line of sight (pair sees)", **STYLE["sight"])]
        else:
            out = [Line2D([], [], label="no truth (not in the log)", linestyle="none"),
                   Patch(label="box estimate", **STYLE["box"]),
                   Line2D([], [], label="line of sight (box centres)",
                          **STYLE["sight"])]
        if len(self.landmarks):
            out.append(Line2D([], [], label="landmark (fixed, its box)",
                              **STYLE["landmark_marker"]))
        if self.has_points:
            out.append(Line2D([], [], label="point estimate, 2σ (in its box)",
                              **STYLE["point"]))
        if lost:
            out.append(Line2D([], [], label="outside its box (never expected)",
                              **STYLE["lost"]))
        return out


def mean_widths_cm(boxes: np.ndarray) -> tuple[float, float]:
    """Team mean box width along x and y, in cm (finite boxes only)."""
    w = (np.asarray(boxes)[..., 1] - np.asarray(boxes)[..., 0]).reshape(-1, 2) * 100.0
    w = w[np.all(np.isfinite(w), axis=1)]
    if not len(w):
        return float("nan"), float("nan")
    return float(w[:, 0].mean()), float(w[:, 1].mean())


def _state_title(env: Environment, n: int, boxes: np.ndarray, step: int | None,
                 steps: int | None, truth: bool = True) -> str:
    wx, wy = mean_widths_cm(boxes)
    where = "" if step is None else (f", step {step}" + ("" if steps is None else f"/{steps}"))
    return (f"{env.name} — {plural(n, 'robot')}{where}{'' if truth else ', no truth'}\n"
            f"mean box width x {wx:.0f} cm, y {wy:.0f} cm")


def plot_state(env: Environment, truth: np.ndarray | None, boxes: np.ndarray,
               visibility: np.ndarray | None = None, *, ax: Axes | None = None,
               step: int | None = None, steps: int | None = None, title: str | None = None,
               legend: bool = True, scale_bar: bool = True, fit_boxes: bool = True,
               figsize: tuple[float, float] = _MAP_FIGSIZE, dpi: float = 100,
               points: np.ndarray | None = None,
               covariances: np.ndarray | None = None,
               labels: Sequence[str] | None = None, landmarks: np.ndarray | None = None,
               landmark_labels: Sequence[str] | None = None) -> Figure:
    """The environment with robots: true positions ``(n, 2)``, boxes ``(n, 2, 2)`` (m) and,
    if ``visibility`` ``(n, n)`` is given, a line of sight for every pair that sees each other.

    A robot outside its own box (a broken guarantee) is drawn as a pink cross. The title
    gives the step (if ``step`` is given) and the team mean box widths. ``fit_boxes``: widen
    the axes so that boxes reaching beyond the region are drawn whole (else they are clipped
    a little outside the region border); a grid map keeps its frame (:func:`map_frame`, the
    known free space), where boxes are clipped. ``points`` ``(n, 2)`` and ``covariances``
    ``(n, 2, 2)`` (a point estimate, ``--point particles``): a cross and its 2-sigma ellipse,
    clipped to the box. ``truth`` ``None`` (a log without it): no robot markers, the lines of
    sight join the box centres, and the title and legend say "no truth". ``labels``: a name
    per robot, inside its box's upper left corner. ``landmarks`` ``(m, 2, 2)`` (a version 2
    log's fixed subjects): drawn as marked boxes, named by ``landmark_labels``; then
    ``visibility`` is ``(n, n + m)``.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 2, 2)
    if truth is not None:
        truth = np.asarray(truth, dtype=np.float64).reshape(-1, 2)
        if len(truth) != len(boxes):
            raise ValueError(f"truth has {len(truth)} robots but boxes has {len(boxes)}")
    n = len(boxes)
    fig, ax = _map_axes(ax, figsize, dpi)
    handles = _draw_environment(ax, env)
    art = _StateArtists(ax, n, labels, landmarks, landmark_labels)
    art.truth_known = truth is not None
    art.update(truth, boxes, visibility)
    art.update_points(points, covariances)
    finite = boxes[np.all(np.isfinite(boxes), axis=(1, 2))]
    if fit_boxes and len(finite) and getattr(env, "grid", None) is None:
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        ax.set_xlim(min(x0, finite[:, 0, 0].min() - _PAD), max(x1, finite[:, 0, 1].max() + _PAD))
        ax.set_ylim(min(y0, finite[:, 1, 0].min() - _PAD), max(y1, finite[:, 1, 1].max() + _PAD))
    ax.set_title(_state_title(env, n, boxes, step, steps, truth is not None)
                 if title is None else title, fontsize=10)
    if legend:
        _legend(ax, handles + art.handles(lost=_any_lost(boxes, truth)))
    if scale_bar:
        _scale_bar(ax, env)
    return fig


def _any_lost(boxes: np.ndarray, truth: np.ndarray | None) -> bool:
    """Whether some known true position is outside its box (NaN or ``None``: unknown)."""
    if truth is None:
        return False
    t = np.asarray(truth, dtype=np.float64)
    known = np.isfinite(t).all(axis=-1)
    return bool((known & ~_contains(boxes, np.where(known[..., None], t, 0.0))).any())


def _run_truth(result: Any) -> np.ndarray | None:
    """The run's truth ``(K + 1, n, 2)``, or None when it has none (a replayed log without
    it has an empty ``truth``)."""
    t = getattr(result, "truth", None)
    return None if t is None or len(t) == 0 else t


def _run_env(result: Any, env: Environment | str | None) -> Environment:
    from visloc.maps.builtins import BUILTIN_NAMES
    from visloc.maps.files import resolve_environment

    if env is None:
        if str(result.env).upper() not in BUILTIN_NAMES:
            raise ValueError(f"run on environment {result.env!r} (not a built-in): pass its "
                             "Environment (or file path) as env=...")
        env = result.env
    return resolve_environment(env)


def _check_recorded(result: Any) -> None:
    if getattr(result, "boxes", None) is None:
        raise ValueError("this RunResult has no recorded boxes: simulate(..., record=True)")


def _check_step(result: Any, at: int | None) -> int:
    steps = int(result.steps)
    k = steps if at is None else int(at)
    if not 0 <= k <= steps:
        raise UserError(f"step {at} is outside the run: choose a step between 0 and {steps}")
    return k


def plot_run(result: Any, at: int | None = None, env: Environment | str | None = None,
             **kwargs: Any) -> Figure:
    """:func:`plot_state` at step ``at`` (default: the last) of a recorded run.

    ``env``: the run's :class:`Environment` or file path (default: the built-in named
    ``result.env``; required for a run on another map). A run without truth (a replayed log
    without it, :func:`visloc.logs.replay.track`) is drawn without truth markers. Keywords
    go to :func:`plot_state`.
    """
    _check_recorded(result)
    k = _check_step(result, at)
    vis = None if result.visibility is None else result.visibility[k]
    if getattr(result, "points", None) is not None:
        kwargs.setdefault("points", result.points[k])
        kwargs.setdefault("covariances", result.covariances[k])
    truth = _run_truth(result)
    return plot_state(_run_env(result, env), None if truth is None else truth[k],
                      result.boxes[k], vis, step=k, steps=int(result.steps), **kwargs)


# ----------------------------------------------------------------------------- widths

def plot_widths(result: Any, baseline: Any | None = None, *,
                figsize: tuple[float, float] = (9.0, 4.2), dpi: float = 100,
                threshold_cm: float | None = 100.0) -> Figure:
    """Box width over time, x and y in two panels (cm): each robot thin, team mean thick.

    ``baseline``: an odometry-only run (``simulate(..., visibility=False)``, same seed), drawn
    as a thick dashed mean. ``threshold_cm``: a dotted reference line (the paper calls
    tracking successful around 100 cm); ``None`` for none.
    """
    fig = new_figure(figsize, dpi)
    axes = fig.subplots(1, 2, sharey=True)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.13, top=0.80, wspace=0.10)
    w = np.asarray(result.widths) * 100.0
    steps = np.arange(len(w))
    for a, ax in enumerate(axes):
        for i in range(w.shape[1]):
            ax.plot(steps, w[:, i, a], color="#56B4E9", linewidth=0.6, alpha=0.7, zorder=2)
        ax.plot(steps, w[:, :, a].mean(axis=1), color="#0072B2", linewidth=2.4, zorder=4)
        if baseline is not None:
            bw = np.asarray(baseline.widths) * 100.0
            ax.plot(np.arange(len(bw)), bw[:, :, a].mean(axis=1), color="#000000",
                    linestyle=(0, (5.0, 2.5)), linewidth=2.0, zorder=3)
        if threshold_cm is not None:
            ax.axhline(threshold_cm, color="#666666", linestyle=":", linewidth=1.0, zorder=1)
        ax.set_title(f"{'xy'[a]} width  w([x{a + 1}])", fontsize=10)
        ax.set_xlabel("step")
        ax.set_xlim(0, max(1, len(w) - 1))
        ax.grid(True, color="#e4e4e4", linewidth=0.6, zorder=0)
    axes[0].set_ylabel("box width (cm)")
    axes[0].set_ylim(bottom=0)
    handles = [
        Line2D([], [], color="#56B4E9", linewidth=0.8, label="each robot"),
        Line2D([], [], color="#0072B2", linewidth=2.4, label="team mean (with visibility)"),
    ]
    if baseline is not None:
        handles.append(Line2D([], [], color="#000000", linestyle=(0, (5.0, 2.5)),
                              linewidth=2.0, label="team mean, odometry only"))
    if threshold_cm is not None:
        handles.append(Line2D([], [], color="#666666", linestyle=":", linewidth=1.0,
                              label=f"{threshold_cm:g} cm (paper: success)"))
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.53, 0.93),
               ncol=len(handles), fontsize=8, frameon=False)
    seed = "" if result.seed is None else f", seed {result.seed}"
    fig.suptitle(f"{result.env} — {plural(result.robots, 'robot')}, "
                 f"{plural(result.steps, 'step')}{seed}", fontsize=11, y=0.99)
    return fig


# ----------------------------------------------------------------------------- animation

def ffmpeg_available() -> bool:
    """True when matplotlib can find an ``ffmpeg`` executable (needed for .mp4)."""
    from matplotlib.animation import FFMpegWriter

    return bool(FFMpegWriter.isAvailable())


def animation_steps(steps: int, every: int = 1) -> list[int]:
    """The steps an animation shows: ``0, every, 2*every, ...`` and always the last one."""
    if every < 1:
        raise UserError(f"--every must be at least 1, got {every}")
    ks = list(range(0, int(steps) + 1, int(every)))
    if ks[-1] != steps:
        ks.append(int(steps))
    return ks


def animate_run(result: Any, path: str | os.PathLike, fps: float = 20, every: int = 1,
                env: Environment | str | None = None, *, dpi: float = 80,
                figsize: tuple[float, float] = _MAP_FIGSIZE,
                progress: bool | None = None, labels: Sequence[str] | None = None,
                landmarks: np.ndarray | None = None,
                landmark_labels: Sequence[str] | None = None) -> Path:
    """Write an animation of a recorded run to ``path`` (.gif with Pillow, .mp4 with ffmpeg).

    One frame per step in :func:`animation_steps` (``steps // every + 1`` frames, plus the
    last step when ``every`` does not divide ``steps``); each frame shows the step number and
    the team mean box width. The run is not re-simulated: frames come from
    ``result.truth``, ``result.boxes`` and ``result.visibility``. ``progress``: a bar on
    stderr (``None``: only when stderr is a terminal). ``labels``: a name per robot;
    ``landmarks``, ``landmark_labels``: as :func:`plot_state`. A run
    without truth is drawn as :func:`plot_run` draws it. Returns the path written.
    """
    from matplotlib.animation import FFMpegWriter, PillowWriter

    from visloc.progress import progress as _progress

    _check_recorded(result)
    p = check_output_path(path, ANIMATION_EXTENSIONS)
    if not fps > 0:
        raise UserError(f"--fps must be positive, got {fps}")
    ks = animation_steps(int(result.steps), every)
    if p.suffix.lower() == ".mp4":
        if not ffmpeg_available():
            raise UserError(f"{p}: writing .mp4 needs ffmpeg, which was not found; write a "
                            ".gif instead, or install ffmpeg (e.g. `apt-get install ffmpeg`, "
                            "`conda install ffmpeg`) and put it on PATH")
        writer: Any = FFMpegWriter(fps=fps, codec="h264",
                                   extra_args=["-pix_fmt", "yuv420p"])
    else:
        writer = PillowWriter(fps=fps)
    e = _run_env(result, env)
    n = int(result.robots)
    fig = new_figure(figsize, dpi)
    ax = fig.add_axes(_MAP_RECT)
    handles = _draw_environment(ax, e)
    art = _StateArtists(ax, n, labels, landmarks, landmark_labels)
    truth = _run_truth(result)
    art.truth_known = truth is not None
    title = ax.set_title("", fontsize=10)
    points = getattr(result, "points", None)
    art.has_points = points is not None
    _legend(ax, handles + art.handles(lost=_any_lost(result.boxes, truth)))
    _scale_bar(ax, e)
    vis = result.visibility
    import matplotlib as mpl

    from visloc.outputs import atomic_path

    try:
        # Written to a temporary file renamed onto p when complete. Not writer.saving():
        # it finishes (writes out) the frames so far even when interrupted.
        with atomic_path(p) as tmp, mpl.rc_context({"savefig.bbox": None}):
            writer.setup(fig, str(tmp), dpi)
            try:
                for k in _progress(ks, total=len(ks), desc=f"frames {p.name}",
                                   enabled=progress):
                    art.update(None if truth is None else truth[k], result.boxes[k],
                               None if vis is None else vis[k])
                    if points is not None:
                        art.update_points(points[k], result.covariances[k])
                    title.set_text(_state_title(e, n, result.boxes[k], k, int(result.steps),
                                                truth is not None))
                    writer.grab_frame()
            except BaseException:
                if isinstance(writer, FFMpegWriter):  # stop ffmpeg; its file is discarded
                    with contextlib.suppress(Exception):
                        writer.finish()
                raise
            writer.finish()
    except OSError as exc:
        raise UserError(f"{p}: cannot write: {exc.strerror or exc}") from None
    return p
