"""The UTIAS MRCLAM dataset's own text format, read into plain NumPy arrays.

The dataset (Leung, Halpern, Barfoot, Liu, "The UTIAS multi-robot cooperative localization and
mapping dataset", IJRR 30(8), 2011) stores each run as whitespace-separated text files with
``#`` comments (docs/real-data.md):

- ``Barcodes.dat``: subject number (robots first, then landmarks) and its barcode number;
- ``Landmark_Groundtruth.dat``: subject, x, y (m), x and y standard deviations (m);
- ``RobotN_Odometry.dat``: time (s), forward velocity v (m/s), angular velocity w (rad/s);
- ``RobotN_Measurement.dat``: time (s), barcode, range (m), bearing (rad) of each detection;
- ``RobotN_Groundtruth.dat``: time (s), x, y (m), orientation (rad) from motion capture.

:func:`read_mrclam` parses them with one vectorised ``np.loadtxt`` per file; only when that
fails is the file scanned line by line, to name the line and field of the first bad value.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from visloc.errors import UserError

__all__ = ["MrclamRun", "MrclamError", "read_mrclam", "commanded_path", "commanded_turn",
           "truth_at", "window",
           "ODOMETRY", "MEASUREMENT", "GROUNDTRUTH", "LANDMARKS", "BARCODES"]

#: The columns of each kind of file, in order.
BARCODES = ("subject", "barcode")
LANDMARKS = ("subject", "x", "y", "x std-dev", "y std-dev")
ODOMETRY = ("time", "forward velocity", "angular velocity")
MEASUREMENT = ("time", "barcode", "range", "bearing")
GROUNDTRUTH = ("time", "x", "y", "orientation")


class MrclamError(UserError):
    """A missing or malformed MRCLAM file: the message names the file, line and field."""


@dataclass(frozen=True)
class MrclamRun:
    """One MRCLAM run as plain arrays (times in seconds as in the files, lengths in metres,
    angles in radians).

    robots : ``(n,)`` int, the robots' subject numbers (the ``N`` of ``RobotN_*.dat``), sorted.
    odometry : ``n`` arrays ``(k, 3)``: time, forward velocity v, angular velocity w.
    measurements : ``n`` arrays ``(k, 4)``: time, subject seen (its barcode mapped through
        ``Barcodes.dat``), range, bearing (from the robot's heading, counter-clockwise).
    groundtruth : ``n`` arrays ``(k, 4)``: time, x, y, orientation.
    landmarks : ``(m, 5)``: subject, x, y, x std-dev, y std-dev.
    barcodes : ``(s, 2)`` int: subject, barcode.
    unknown_barcodes : ``(n,)`` int, per robot the detections of a barcode not in
        ``Barcodes.dat`` (dropped from ``measurements``).
    Every time column is non-decreasing.
    """

    directory: str
    robots: np.ndarray
    odometry: tuple[np.ndarray, ...]
    measurements: tuple[np.ndarray, ...]
    groundtruth: tuple[np.ndarray, ...]
    landmarks: np.ndarray
    barcodes: np.ndarray
    unknown_barcodes: np.ndarray

    @property
    def n(self) -> int:
        """The number of robots."""
        return len(self.robots)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last odometry or groundtruth time of any robot."""
        times = [a[:, 0] for a in (*self.odometry, *self.groundtruth) if len(a)]
        return float(max(t[-1] for t in times) - min(t[0] for t in times))


def read_mrclam(directory: str | os.PathLike) -> MrclamRun:
    """Read the MRCLAM run in ``directory`` (``Barcodes.dat``, ``Landmark_Groundtruth.dat`` and
    ``RobotN_{Odometry,Measurement,Groundtruth}.dat`` for each robot ``N``).

    Raises :class:`MrclamError` naming the file (and line and field) for a missing file, a
    wrong number of columns, a value that is not a finite number, or a time stamp smaller
    than the one before it. Detections of a barcode not in ``Barcodes.dat`` are counted in
    :attr:`MrclamRun.unknown_barcodes` and dropped.
    """
    root = Path(directory)
    if not root.is_dir():
        raise MrclamError(f"{root}: not a directory (expected an MRCLAM run)")
    barcodes = _table(root / "Barcodes.dat", BARCODES)
    landmarks = _table(root / "Landmark_Groundtruth.dat", LANDMARKS)
    for path, arr, what in ((root / "Barcodes.dat", barcodes, BARCODES),
                            (root / "Landmark_Groundtruth.dat", landmarks, LANDMARKS)):
        if len(arr) == 0:
            raise MrclamError(f"{path}: no data lines (expected {', '.join(what)})")
        bad = np.flatnonzero(arr[:, 0] != np.round(arr[:, 0]))
        if bad.size:
            raise MrclamError(f"{_where(path, int(bad[0]))}: field subject: expected an "
                              f"integer, got {float(arr[bad[0], 0])!r}")
    barcodes = barcodes.astype(np.int64)
    codes, first = np.unique(barcodes[:, 1], return_index=True)
    if len(codes) != len(barcodes):
        dup = np.setdiff1d(np.arange(len(barcodes)), first)[0]
        raise MrclamError(f"{_where(root / 'Barcodes.dat', int(dup))}: field barcode: "
                          f"{barcodes[dup, 1]} is already the barcode of another subject")
    robots = sorted(int(m.group(1)) for p in root.glob("Robot*_Odometry.dat")
                    if (m := re.fullmatch(r"Robot(\d+)_Odometry\.dat", p.name)))
    if not robots:
        raise MrclamError(f"{root / 'Robot1_Odometry.dat'}: no such file (no robot found)")
    odometry, measurements, groundtruth, unknown = [], [], [], []
    order = np.argsort(barcodes[:, 1])
    for r in robots:
        odo = _table(root / f"Robot{r}_Odometry.dat", ODOMETRY, times=True, nonempty=True)
        gt = _table(root / f"Robot{r}_Groundtruth.dat", GROUNDTRUTH, times=True, nonempty=True)
        meas = _table(root / f"Robot{r}_Measurement.dat", MEASUREMENT, times=True)
        # barcode -> subject: a sorted search over the table (vectorised)
        pos = np.searchsorted(barcodes[order, 1], meas[:, 1])
        pos = np.minimum(pos, len(order) - 1)
        known = barcodes[order[pos], 1] == meas[:, 1]
        meas = meas[known]
        meas[:, 1] = barcodes[order[pos[known]], 0]
        odometry.append(odo)
        groundtruth.append(gt)
        measurements.append(meas)
        unknown.append(int(np.count_nonzero(~known)))
    return MrclamRun(directory=str(root), robots=np.array(robots, dtype=np.int64),
                     odometry=tuple(odometry), measurements=tuple(measurements),
                     groundtruth=tuple(groundtruth), landmarks=landmarks, barcodes=barcodes,
                     unknown_barcodes=np.array(unknown, dtype=np.int64))


def window(run: MrclamRun, start: float | None = None, end: float | None = None) -> MrclamRun:
    """The part of ``run`` from ``start`` to ``end`` seconds after its first time (the
    earliest odometry or motion-capture time of any robot); None: the run's own end. Every
    record outside is dropped (calibrate on one part of a run, track another)."""
    times = [a[:, 0] for a in (*run.odometry, *run.groundtruth) if len(a)]
    first = min(float(t[0]) for t in times)
    lo = -math.inf if start is None else first + float(start)
    hi = math.inf if end is None else first + float(end)
    if not hi > lo:
        raise MrclamError(f"{run.directory}: the window from {start!r} to {end!r} s is empty")

    def cut(arrays: tuple[np.ndarray, ...], what: str) -> tuple[np.ndarray, ...]:
        out = tuple(a[(a[:, 0] >= lo) & (a[:, 0] <= hi)] for a in arrays)
        if what and any(len(a) == 0 for a in out):
            raise MrclamError(f"{run.directory}: a robot has no {what} from {start!r} to "
                              f"{end!r} s after the run's first time")
        return out

    return replace(run, odometry=cut(run.odometry, "odometry"),
                   groundtruth=cut(run.groundtruth, "motion capture"),
                   measurements=cut(run.measurements, ""))


def _held(to: np.ndarray, rate: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``∫ rate dt`` from the first command to each time ``t``, each ``rate[j]`` held from
    ``to[j]`` until the next command (zero-order hold; before the first command, 0; after
    the last, the last held)."""
    t = np.asarray(t, dtype=np.float64)
    total = np.concatenate([[0.0], np.cumsum(rate[:-1] * np.diff(to))])
    i = np.clip(np.searchsorted(to, t, side="right") - 1, 0, len(to) - 1)
    return total[i] + rate[i] * np.maximum(t - to[i], 0.0)


def commanded_path(odo: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The commanded path from the first command to each time ``t``: ``(∫ |v| dt, ∫ v dt)``,
    each command ``(t_j, v_j, w_j)`` held until the next (:func:`_held`). Differences of it
    are the ``d~`` of steps."""
    to, v = odo[:, 0], odo[:, 1]
    return _held(to, np.abs(v), t), _held(to, v, t)


def commanded_turn(odo: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The commanded turn ``∫ w dt`` from the first command to each time ``t`` (radians;
    :func:`_held`). Differences of it are the measured turns of steps."""
    return _held(odo[:, 0], odo[:, 2], t)


def truth_at(gt: np.ndarray, t: np.ndarray, gap: float):
    """The true ``x, y`` and unwrapped heading at times ``t`` (linear interpolation of the
    motion capture ``gt``), and ``ok``: ``t`` within the samples and its two neighbours at
    most ``gap`` seconds apart (or ``t`` a sample time)."""
    tg = gt[:, 0]
    t = np.asarray(t, dtype=np.float64)
    j = np.clip(np.searchsorted(tg, t, side="left"), 1, max(len(tg) - 1, 1))
    near = (tg[j] - tg[j - 1] <= gap) | (tg[j] == t) | (tg[j - 1] == t)
    ok = (t >= tg[0]) & (t <= tg[-1]) & near
    heading = np.unwrap(gt[:, 3])
    return (np.interp(t, tg, gt[:, 1]), np.interp(t, tg, gt[:, 2]),
            np.interp(t, tg, heading), ok)


def _table(path: Path, fields: tuple[str, ...], *, times: bool = False,
           nonempty: bool = False) -> np.ndarray:
    """The ``(k, len(fields))`` float table of ``path``; the first column non-decreasing if
    ``times``."""
    if not path.is_file():
        raise MrclamError(f"{path}: no such file (expected {', '.join(fields)})")
    try:
        with path.open("rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            arr = np.loadtxt(fh, comments="#", dtype=np.float64, ndmin=2)
    except ValueError:
        _diagnose(path, fields)
        raise MrclamError(f"{path}: could not be read as {len(fields)} numeric columns") \
            from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MrclamError(f"{path}: cannot read ({exc})") from None
    if arr.size == 0:
        arr = np.empty((0, len(fields)))
    if arr.shape[1] != len(fields) or not np.all(np.isfinite(arr)):
        _diagnose(path, fields)
    if nonempty and len(arr) == 0:
        raise MrclamError(f"{path}: no data lines (expected {', '.join(fields)})")
    if times and len(arr) > 1:
        back = np.flatnonzero(np.diff(arr[:, 0]) < 0)
        if back.size:
            i = int(back[0]) + 1
            now, before = float(arr[i, 0]), float(arr[i - 1, 0])
            raise MrclamError(f"{_where(path, i)}: field time: {now!r} is before the previous "
                              f"line's {before!r} (times must not decrease)")
    return arr


def _data_lines(path: Path):
    """``(line number, fields)`` of each data line (comments and blank lines skipped)."""
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for number, line in enumerate(fh, start=1):
            words = line.split("#", 1)[0].split()
            if words:
                yield number, words


def _where(path: Path, row: int) -> str:
    """``path:LINE`` of the data row ``row`` (0-based)."""
    for i, (number, _) in enumerate(_data_lines(path)):
        if i == row:
            return f"{path}:{number}"
    return str(path)


def _diagnose(path: Path, fields: tuple[str, ...]) -> None:
    """Raise :class:`MrclamError` at the first line of ``path`` with a wrong column count or
    a value that is not a finite number (the slow path, after the vectorised read failed)."""
    for number, words in _data_lines(path):
        if len(words) != len(fields):
            raise MrclamError(f"{path}:{number}: expected {len(fields)} columns "
                              f"({', '.join(fields)}), got {len(words)}")
        for name, word in zip(fields, words, strict=True):
            try:
                value = float(word)
            except ValueError:
                value = None
            if value is None or not np.isfinite(value):
                raise MrclamError(f"{path}:{number}: field {name}: expected a finite number, "
                                  f"got {word[:40]!r}")
