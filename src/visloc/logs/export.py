"""Outputs other tools read: per-step boxes as CSV, box centres as TUM trajectories.

CSV (one row per step and robot, steps ``0..K``)::

    step,robot,x_lo,x_hi,y_lo,y_hi[,inside]

``inside`` (only with truth) is 1 when the true position is in the box, else 0. With point
estimates (``visloc track --point particles``) the columns ``x,y,cov_xx,cov_xy,cov_yy`` follow:
the point and its covariance (m, m²). Numbers are
written with Python's shortest round-trip ``repr``: reading them back gives the same floats.

TUM (one file per robot, ``robot_<i>.tum``; with truth also ``truth_<i>.tum``)::

    # timestamp tx ty tz qx qy qz qw
    t x y 0 0 0 0 1

the box centre ``((x_lo + x_hi) / 2, (y_lo + y_hi) / 2)``, ``z = 0`` and the identity rotation
(the estimator tracks positions only); ``t`` is the step index, or the log's ``time``. With
point estimates, ``point_<i>.tum`` holds them (the box centres stay in ``robot_<i>.tum``).
All files are written atomically (temporary file, then rename).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from visloc.errors import UserError
from visloc.outputs import check_output, write_text

__all__ = ["write_boxes_csv", "write_tum", "tum_paths", "check_tum_dir", "CSV_COLUMNS",
           "boxes_csv_text", "tum_texts", "make_tum_dir"]

CSV_COLUMNS = ("step", "robot", "x_lo", "x_hi", "y_lo", "y_hi")


def _check(boxes: np.ndarray, truth: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim != 4 or b.shape[2:] != (2, 2):
        raise ValueError(f"boxes: expected shape (K + 1, n, 2, 2), got {b.shape}")
    if truth is not None:
        truth = np.asarray(truth, dtype=np.float64)
        if truth.shape != b.shape[:2] + (2,):
            raise ValueError(f"truth: expected shape {b.shape[:2] + (2,)}, got {truth.shape}")
    return b, truth


def write_boxes_csv(path: str | os.PathLike, boxes, truth=None, force: bool = False,
                    option: str | None = None, points=None, covariances=None) -> Path:
    """Write boxes ``(K + 1, n, 2, 2)`` (and ``inside`` when ``truth`` ``(K + 1, n, 2)`` is
    given) as CSV rows ``step,robot,x_lo,x_hi,y_lo,y_hi[,inside]``; an existing file is
    replaced only with ``force``. ``option`` names the path in errors (e.g. ``"--out"``)."""
    return write_text(path, boxes_csv_text(boxes, truth, points, covariances), option=option,
                      overwrite=force)


def boxes_csv_text(boxes, truth=None, points=None, covariances=None) -> str:
    """The text :func:`write_boxes_csv` writes (with ``points`` ``(K + 1, n, 2)`` and
    ``covariances`` ``(K + 1, n, 2, 2)``: the columns ``x,y,cov_xx,cov_xy,cov_yy``)."""
    b, truth = _check(boxes, truth)
    steps, n = b.shape[:2]
    flat = b.reshape(-1, 4).tolist()  # x_lo, x_hi, y_lo, y_hi
    header = ",".join(CSV_COLUMNS)
    if truth is not None:
        inside = np.all((b[..., 0] <= truth) & (truth <= b[..., 1]), axis=-1).ravel().tolist()
        known = np.isfinite(truth).all(axis=-1).ravel().tolist()
        header += ",inside"
    if points is not None:
        c = np.asarray(covariances, dtype=np.float64).reshape(-1, 4)
        point = np.column_stack([np.asarray(points, dtype=np.float64).reshape(-1, 2),
                                 c[:, [0, 1, 3]]]).tolist()
        header += ",x,y,cov_xx,cov_xy,cov_yy"
    rows = [header]
    for r, (xl, xh, yl, yh) in enumerate(flat):
        k, i = divmod(r, n)
        row = f"{k},{i},{xl!r},{xh!r},{yl!r},{yh!r}"
        if truth is not None:  # empty where the truth is unknown (a log without it at step 0)
            row += ",1" if inside[r] else ",0" if known[r] else ","
        if points is not None:
            row += "".join(f",{v!r}" for v in point[r])
        rows.append(row)
    return "\n".join(rows) + "\n"


def tum_paths(directory: str | os.PathLike, robots: int, truth: bool = False,
              points: bool = False) -> list[Path]:
    """The files :func:`write_tum` writes: ``robot_<i>.tum`` (and ``truth_<i>.tum``, and
    ``point_<i>.tum``), ``i`` zero-padded to the same width so that they sort in robot
    order."""
    d = Path(directory)
    w = max(2, len(str(robots - 1)))
    names = [f"robot_{i:0{w}d}.tum" for i in range(robots)]
    if truth:
        names += [f"truth_{i:0{w}d}.tum" for i in range(robots)]
    if points:
        names += [f"point_{i:0{w}d}.tum" for i in range(robots)]
    return [d / name for name in names]


def _tum_text(t: list, xy: np.ndarray) -> str:
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    lines += [f"{tk!r} {x!r} {y!r} 0 0 0 0 1" for tk, (x, y) in zip(t, xy.tolist(), strict=True)
              if math.isfinite(x) and math.isfinite(y)]  # an unknown truth has no pose
    return "\n".join(lines) + "\n"


def write_tum(directory: str | os.PathLike, boxes, times=None, truth=None,
              force: bool = False, points=None) -> list[Path]:
    """Write one TUM trajectory per robot (box centres; see the module docstring) in
    ``directory`` (created if missing), and one per robot for ``truth`` when given.

    ``times`` ``(K + 1,)``: the timestamps of steps ``0..K`` (default: the step index).
    """
    texts = tum_texts(directory, boxes, times=times, truth=truth, points=points)
    paths = [p for p, _ in texts]
    if not force:
        for p in paths:  # refuse before writing any of them
            if p.exists():
                raise UserError(f"{p}: file exists; not overwriting it (use --force)")
    make_tum_dir(directory)
    for p, text in texts:
        write_text(p, text, overwrite=force)
    return paths


def make_tum_dir(directory: str | os.PathLike) -> bool:
    """Create ``directory`` if missing (one-line error if it cannot be); True if created."""
    d = Path(directory)
    if d.is_dir():
        return False
    try:
        d.mkdir()
    except OSError as exc:
        raise UserError(f"{directory}: cannot create the directory: "
                        f"{exc.strerror or exc}") from None
    return True


def tum_texts(directory: str | os.PathLike, boxes, times=None, truth=None, points=None
              ) -> list[tuple[Path, str]]:
    """The files :func:`write_tum` writes and their texts (``points`` ``(K + 1, n, 2)``:
    also ``point_<i>.tum``)."""
    b, truth = _check(boxes, truth)
    steps, n = b.shape[:2]
    if times is None:
        t = list(range(steps))
    else:
        t = np.asarray(times, dtype=np.float64).tolist()
        if len(t) != steps:
            raise ValueError(f"times: expected {steps} timestamps (steps 0..K), got {len(t)}")
    paths = tum_paths(directory, n, truth is not None, points is not None)
    centres = 0.5 * (b[..., 0] + b[..., 1])  # (K + 1, n, 2)
    tracks = [centres[:, i] for i in range(n)]
    if truth is not None:
        tracks += [truth[:, i] for i in range(n)]
    if points is not None:
        tracks += [np.asarray(points, dtype=np.float64)[:, i] for i in range(n)]
    return [(p, _tum_text(t, xy)) for p, xy in zip(paths, tracks, strict=True)]


def check_tum_dir(directory: str | os.PathLike, robots: int, truth: bool,
                  option: str = "--tum", force: bool = False, inputs=(),
                  points: bool = False) -> Path:
    """Check before any work that :func:`write_tum` can write there: ``directory`` is a
    directory whose files may be written (existing ones only with ``force``, never one of
    ``inputs``), or does not exist and can be created."""
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise UserError(f"{option} {d}: exists and is not a directory")
    if not d.exists():
        check_output(d, option)  # its parent exists and is writable
        return d
    for p in tum_paths(d, robots, truth, points):
        check_output(p, option, overwrite=force, inputs=inputs)
    return d
