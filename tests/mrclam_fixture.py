"""A small run in the MRCLAM dataset's own text format, written by the tests.

Two robots (subjects 1, 2), two landmarks (3, 4), four seconds, built so every figure the
reader and the calibration must find is known exactly:

- robot 1 is commanded 0.2 m/s straight ahead (heading 0) but truly drives 0.22 m/s: per
  0.25 s step the command integrates to 0.05 m and the truth moves 0.055 m;
- robot 2 is commanded to stand (v = 0) but creeps 0.004 m/s along y while turning at
  0.04 rad/s (heading pi/2 + 0.04 t): 0.001 m and 0.01 rad per 0.25 s step;
- detections: robot 1 sees landmark 3 at t = 1 (truth: range 2, bearing 0; measured 2.1 and
  0.05), robot 2 sees landmark 4 at t = 2 (truth: range 3, bearing 0.3; measured 2.95 and
  0.28), robot 1 sees robot 2 at t = 3 (measured = truth), and robot 2 reports barcode 99,
  which is no subject's.

``marker_offset`` ``r`` (default 0) writes the motion capture of a marker ``r`` metres ahead
of the wheels' axis instead of the axis itself, as on the real robots: turning in place then
moves the tracked point sideways (robot 2's chord leaves the direction of its heading).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HEADER = "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset (test fixture)\n"
BARCODES = np.array([[1, 5], [2, 14], [3, 41], [4, 32]])


def pose1(t):
    """Robot 1's true pose at ``t``: (0.22 t, 0), heading 0."""
    t = np.asarray(t, dtype=float)
    return np.stack([0.22 * t, 0.0 * t, 0.0 * t], axis=-1)


def pose2(t):
    """Robot 2's true pose at ``t``: (1, 1 + 0.004 t), heading pi/2 + 0.04 t."""
    t = np.asarray(t, dtype=float)
    return np.stack([1.0 + 0.0 * t, 1.0 + 0.004 * t, math.pi / 2 + 0.04 * t], axis=-1)


def _polar(pose, point):
    dx, dy = point[0] - pose[0], point[1] - pose[1]
    bearing = math.atan2(dy, dx) - pose[2]
    return math.hypot(dx, dy), math.atan2(math.sin(bearing), math.cos(bearing))


def marker(pose: np.ndarray, offset: float) -> np.ndarray:
    """Poses ``(..., 3)`` with the position moved ``offset`` metres along the heading."""
    out = np.array(pose, dtype=float)
    out[..., 0] += offset * np.cos(out[..., 2])
    out[..., 1] += offset * np.sin(out[..., 2])
    return out


def expected(marker_offset: float = 0.0) -> dict:
    """The arrays :func:`write_fixture` writes (measurements with subjects, not barcodes)."""
    tg = np.arange(17) * 0.25  # groundtruth every 0.25 s, 0 .. 4 s
    to = np.arange(9) * 0.5    # odometry every 0.5 s
    lm3 = pose1(1.0)[:2] + np.array([2.0, 0.0])  # 2 m straight ahead of robot 1 at t = 1
    q2 = pose2(2.0)
    lm4 = q2[:2] + 3.0 * np.array([math.cos(q2[2] + 0.3), math.sin(q2[2] + 0.3)])
    r12, b12 = _polar(pose1(3.0), pose2(3.0))
    landmarks = np.array([[3, lm3[0], lm3[1], 0.001, 0.002],
                          [4, lm4[0], lm4[1], 0.003, 0.004]])
    return {
        "barcodes": BARCODES,
        "landmarks": landmarks,
        "odometry": (np.column_stack([to, np.full(9, 0.2), np.zeros(9)]),
                     np.column_stack([to, np.zeros(9), np.zeros(9)])),
        "groundtruth": (np.column_stack([tg, marker(pose1(tg), marker_offset)]),
                        np.column_stack([tg, marker(pose2(tg), marker_offset)])),
        "measurements": (np.array([[1.0, 3, 2.1, 0.05], [3.0, 2, r12, b12]]),
                         np.array([[2.0, 4, 2.95, 0.28]])),
        # what a calibration must find
        "true_ranges": (2.0, 3.0, r12),
        "true_bearings": (0.0, 0.3, b12),
        "step_distance": (0.055, 0.001),  # true move per 0.25 s step
        "step_command": (0.05, 0.0),      # integrated command per 0.25 s step
        "step_turn": 0.01,
    }


def _write(path: Path, rows, fmt=repr) -> None:
    with path.open("w") as fh:
        fh.write(HEADER)
        fh.write("# columns as in the dataset\n")
        for row in rows:
            fh.write(" \t ".join(fmt(v) for v in row) + "\n")


def _num(v) -> str:
    v = float(v)
    return str(int(v)) if v == int(v) and abs(v) < 1e6 else repr(v)


def write_fixture(directory, marker_offset: float = 0.0) -> dict:
    """Write the fixture's five kinds of files into ``directory``; return :func:`expected`."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ex = expected(marker_offset)
    _write(d / "Barcodes.dat", ex["barcodes"].tolist(), _num)
    _write(d / "Landmark_Groundtruth.dat", ex["landmarks"].tolist(), _num)
    code = dict(ex["barcodes"].tolist())
    for r in (1, 2):
        _write(d / f"Robot{r}_Odometry.dat", ex["odometry"][r - 1].tolist(), _num)
        _write(d / f"Robot{r}_Groundtruth.dat", ex["groundtruth"][r - 1].tolist(), _num)
        rows = [[t, code[int(s)], rg, b] for t, s, rg, b in ex["measurements"][r - 1]]
        if r == 2:
            rows.append([2.5, 99, 1.0, 0.0])  # a barcode of no subject
        _write(d / f"Robot{r}_Measurement.dat", rows, _num)
    return ex
