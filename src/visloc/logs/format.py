"""The visloc log: recorded readings of a team (and optionally the truth), JSON Lines.

Version 1 (``docs/logs.md`` has a worked example). Line 1 is the header::

    {"format": "visloc-log", "version": 1, "robots": n,
     "distance_error": e, "heading_error": h,            # |d~/d - 1| <= e, |θ~ - θ| <= h (rad)
     "initial_boxes": [[[x_lo, x_hi], [y_lo, y_hi]], ...],   # n boxes, each holds its robot
     "env": "E3" | "maps/office.json",                    # optional; a path is relative to the log
     "truth": [[x, y], ...],                              # optional: true positions at step 0
     "time": t0,                                          # optional: time of step 0 (s)
     "faults": {...},                                     # optional: faults visloc simulate
                                                          # injected
     "sensor": {"conditions": [...]},                     # optional: the sensor (SensorSpec)
     ...}                                                 # other keys: metadata

then line ``k + 1`` is step ``k = 1, 2, ...``: the motion from step ``k - 1`` to ``k``, then the
readings taken at ``k``::

    {"step": k, "distance": [n numbers >= 0, m], "heading": [n numbers, rad],
     "visibility": [n strings of n characters], "truth": [[x, y], ...], "time": t}

``visibility[i][j]`` is ``"1"`` (i sees j), ``"0"`` (i does not see j) or ``"."`` (no
reading); the diagonal is ignored. ``truth`` and ``time`` are optional, but all or nothing:
on the header and every step line, or nowhere (``truth`` may also be on every step line
and not on the header: step 0's is then NaN); times must increase. A header ``truth`` lies
in its ``initial_boxes``; coordinates and distances are at most :data:`MAX_COORD`.

:func:`read_log` checks every line and raises one :class:`~visloc.errors.UserError`
``"<file>: line <k>: <field>: <problem>"`` for the first problem (bad JSON, duplicate, missing
or unknown fields, wrong lengths or characters, steps out of order, non-finite numbers,
negative distances, an unknown format or version); nothing is skipped. :class:`LogWriter`
writes a log atomically and validates what it writes with the reader's own checks.

Version 2 is a strict superset (version 1 files read unchanged; their other header keys stay
metadata). The header may also have::

     "distance_absolute_error": a,                        # |d - d~| <= a + ...: metres per step
     "displacement_error": b,                             # direction-free: metres per step, axis
     "landmarks": [{"name": "L6", "box": [[x_lo, x_hi], [y_lo, y_hi]]}, ...],  # m fixed subjects
     "names": ["r1", ...],                                # n robot names
     "emulated": ["compass: motion capture + noise within ±3°", ...],  # what was not measured
     "horizons": [{"steps": H, "distance_error": e, "distance_absolute_error": a,
                   "displacement_error": b}, ...],    # bounds on the chord of H steps
     "initial_headings": [[lo, hi], ...]                  # heading as state: at step 0

landmarks (DESIGN section 10) are subjects ``n .. n + m - 1``: they move by zero, are seen, see
nothing. A step line's ``heading`` entries may be intervals ``[lo, hi]`` (the chord's direction
is in ``[lo - h, hi + h]``), its ``visibility`` has ``n`` strings of ``n + m`` characters, and
``"bearing"`` / ``"range"`` (optional) are ``n`` lists of ``n + m`` entries, ``null`` or
``[lo, hi]`` (radians from the observer's camera axis; metres), given only where the reading
is ``"1"``. ``"axis"`` (optional, on every step line or on none) is ``n`` intervals
``[lo, hi]``: each robot's camera axis (its heading) at the step's end, when the step's
readings are taken; without it the cameras face the step's heading intervals ``± h`` (which
hold the chord's direction, a wider set). With ``"initial_headings"`` in the header, every
step line has ``"turn"``: ``n`` intervals ``[lo, hi]`` holding each robot's change of heading
over the step, and the replay keeps the headings as state (:mod:`visloc.estimate.heading`):
turned by ``turn``, contracted by the robots' detections, facing the cameras; the step's
``heading`` is then a dead-reckoned interval that holds without that state (``initial
+ turns``), for a reader that does not keep it. :class:`LogWriter` writes version 1 unless
a version 2 feature is used.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from visloc.errors import UserError
from visloc.outputs import atomic_path, check_output

if TYPE_CHECKING:
    from visloc.core.conditions import SensorSpec

__all__ = ["FORMAT", "VERSION", "VERSIONS", "HEADER_FIELDS", "STEP_FIELDS", "Log", "LogWriter",
           "read_log", "write_log", "readings_to_strings"]

FORMAT = "visloc-log"
#: The newest version (this visloc reads :data:`VERSIONS`).
VERSION = 2
VERSIONS = (1, 2)
#: Header fields of version 1 with a meaning; any other header key is free metadata.
HEADER_FIELDS_V1 = ("format", "version", "robots", "distance_error", "heading_error",
                    "initial_boxes", "env", "truth", "time", "faults", "sensor")
#: The header fields version 2 adds (in a version 1 log these keys are metadata).
HEADER_FIELDS_V2 = ("distance_absolute_error", "landmarks", "names", "emulated",
                    "displacement_error", "horizons", "initial_headings")
#: Header fields with a meaning (in the newest version).
HEADER_FIELDS = HEADER_FIELDS_V1 + HEADER_FIELDS_V2
#: The fields of a step line of version 1 (no others are allowed).
STEP_FIELDS_V1 = ("step", "distance", "heading", "visibility", "truth", "time")
#: The fields of a step line (version 2 adds the measured bearing and range).
STEP_FIELDS = STEP_FIELDS_V1 + ("bearing", "range", "axis", "turn")

#: Reading codes: 1 seen, 0 not seen, -1 no reading.
SEEN, NOT_SEEN, NO_READING = 1, 0, -1
_CODE = np.full(256, 2, dtype=np.int8)  # 2: not a reading character
_CODE[ord("1")], _CODE[ord("0")], _CODE[ord(".")] = SEEN, NOT_SEEN, NO_READING
_CHAR = np.frombuffer(b".01", dtype=np.uint8)  # indexed by code + 1


class _Bad(Exception):
    """A problem with one field of one line (turned into a UserError with file and line)."""

    def __init__(self, field: str | None, message: str) -> None:
        super().__init__(message)
        self.field = field
        self.message = message


def _short(v: Any, n: int = 60) -> str:
    try:
        s = json.dumps(v)
    except (TypeError, ValueError):
        s = repr(v)
    return s if len(s) <= n else s[: n - 3] + "..."


def _is_number(v: Any) -> bool:
    return type(v) is float or type(v) is int  # JSON numbers; not bool


def _number(v: Any, name: str) -> float:
    if not _is_number(v):
        raise _Bad(name, f"expected a number, got {_short(v)}")
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise _Bad(name, f"expected a finite number, got {_short(v)}")
    return x


def _numbers(v: Any, n: int, name: str, what: str = "numbers") -> np.ndarray:
    """A list of ``n`` finite JSON numbers as float64 ``(n,)``."""
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {n} {what} (one per robot), got {_short(v)}")
    if len(v) != n:
        raise _Bad(name, f"expected {n} {what} (one per robot), got {len(v)}")
    if not all(type(x) is float or type(x) is int for x in v):
        i = next(i for i, x in enumerate(v) if not _is_number(x))
        raise _Bad(f"{name}[{i}]", f"expected a number, got {_short(v[i])}")
    try:
        arr = np.array(v, dtype=np.float64)
    except OverflowError:  # an integer beyond float range
        arr = np.array([_number(x, f"{name}[{i}]") for i, x in enumerate(v)])  # raises
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise _Bad(f"{name}[{i}]", f"expected a finite number, got {_short(v[i])}")
    return arr


#: Largest coordinate magnitude and step distance a log may hold (m): 1,000 km, the maps'
#: own limit (:data:`visloc.maps.files.MAX_COORD`). Beyond it a value is a unit mistake, and
#: the prediction's squared terms would come near float overflow.
MAX_COORD = 1e6


def _bounded(arr: np.ndarray, name: str, what: str) -> np.ndarray:
    """``arr`` if every ``|value| <= MAX_COORD``, else a :class:`_Bad` naming the first."""
    big = np.abs(arr) > MAX_COORD
    if big.any():
        idx = "".join(f"[{int(i)}]" for i in np.argwhere(big)[0])
        raise _Bad(f"{name}{idx}", f"{what} beyond 1,000 km ({MAX_COORD:g} m), got "
                                   f"{float(arr[big][0])!r}")
    return arr


def _points(v: Any, n: int, name: str) -> np.ndarray:
    """``n`` points ``[x, y]`` as float64 ``(n, 2)``."""
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {n} points [x, y] (one per robot), got {_short(v)}")
    if len(v) != n:
        raise _Bad(name, f"expected {n} points [x, y] (one per robot), got {len(v)}")
    out = np.empty((n, 2))
    for i, p in enumerate(v):
        if not (isinstance(p, list) and len(p) == 2):
            raise _Bad(f"{name}[{i}]", f"expected a point [x, y] of two numbers, got {_short(p)}")
        out[i] = _numbers(p, 2, f"{name}[{i}]", "coordinates")
    return _bounded(out, name, "a coordinate")


def _boxes(v: Any, n: int, name: str) -> np.ndarray:
    """``n`` boxes ``[[x_lo, x_hi], [y_lo, y_hi]]`` as float64 ``(n, 2, 2)``, ``lo <= hi``."""
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {n} boxes [[x_lo, x_hi], [y_lo, y_hi]], "
                         f"got {_short(v)}")
    if len(v) != n:
        raise _Bad(name, f"expected {n} boxes (one per robot), got {len(v)}")
    out = np.empty((n, 2, 2))
    for i, b in enumerate(v):
        out[i] = _box(b, f"{name}[{i}]")
    return _bounded(out, name, "a bound")


def _box(b: Any, where: str) -> np.ndarray:
    """One box ``[[x_lo, x_hi], [y_lo, y_hi]]`` as ``(2, 2)``, ``lo <= hi``."""
    if not (isinstance(b, list) and len(b) == 2):
        raise _Bad(where, f"expected a box [[x_lo, x_hi], [y_lo, y_hi]], got {_short(b)}")
    out = np.empty((2, 2))
    for a in range(2):
        iv = b[a]
        if not (isinstance(iv, list) and len(iv) == 2):
            raise _Bad(f"{where}[{a}]", f"expected an interval [lo, hi], got {_short(iv)}")
        out[a] = _numbers(iv, 2, f"{where}[{a}]", "bounds")
        if out[a, 0] > out[a, 1]:
            raise _Bad(f"{where}[{a}]", f"lower bound above upper bound: {_short(iv)}")
    return out


def _visibility(v: Any, n: int, name: str = "visibility", m: int = 0) -> np.ndarray:
    """``n`` strings of ``n + m`` reading characters (robots, then ``m`` landmarks) as an
    int8 ``(n, n + m)`` matrix (the robots' diagonal 1)."""
    c = n + m
    per = "one per robot" if not m else "one per robot, then one per landmark"
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {n} strings of {c} characters '1', '0' or '.', "
                         f"got {_short(v)}")
    if len(v) != n:
        raise _Bad(name, f"expected {n} strings (one per robot), got {len(v)}")
    for i, s in enumerate(v):
        if not isinstance(s, str):
            raise _Bad(f"{name}[{i}]", f"expected a string of {c} characters '1', '0' or '.', "
                                       f"got {_short(s)}")
        if len(s) != c:
            raise _Bad(f"{name}[{i}]", f"expected {c} characters ({per}), "
                                       f"got {len(s)}: {_short(s)}")
    text = "".join(v)
    if text.isascii():
        codes = _CODE[np.frombuffer(text.encode("ascii"), dtype=np.uint8)]
        bad = codes == 2
        k = int(np.argmax(bad)) if bad.any() else -1
    else:
        k = next(k for k, ch in enumerate(text) if not ch.isascii() or ch not in "10.")
    if k >= 0:
        i, j = divmod(k, c)
        raise _Bad(f"{name}[{i}][{j}]", f"expected '1' (seen), '0' (not seen) or '.' "
                                        f"(no reading), got {text[k]!r}")
    out = codes.reshape(n, c).copy()
    np.fill_diagonal(out[:, :n], SEEN)
    return out


def readings_to_strings(readings: np.ndarray) -> list[str]:
    """The ``visibility`` strings of an ``(n, n + m)`` bool or int (1 / 0 / -1) reading matrix
    (robots, then ``m >= 0`` landmarks)."""
    mat = np.asarray(readings)
    if mat.ndim != 2 or mat.shape[0] > mat.shape[1]:
        raise ValueError(f"visibility: expected an (n, n + m) matrix, got shape {mat.shape}")
    if mat.dtype != bool and not np.isin(mat, (SEEN, NOT_SEEN, NO_READING)).all():
        raise ValueError("visibility: entries must be booleans or 1 (seen), 0 (not seen), "
                         "-1 (no reading)")
    n, c = mat.shape
    raw = _CHAR[mat.astype(np.int8) + 1].tobytes().decode("ascii")
    return [raw[i * c:(i + 1) * c] for i in range(n)]


def _heading_entries(v: Any, n: int, name: str = "heading") -> np.ndarray:
    """Version 2 ``heading``: ``n`` entries, each a number or an interval ``[lo, hi]``
    (``lo <= hi``, ``hi - lo <= 2π``), as ``(n,)`` when all are numbers, else ``(n, 2)``
    (a number ``θ`` as ``[θ, θ]``)."""
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {n} headings (one per robot: a number or "
                         f"[lo, hi], radians), got {_short(v)}")
    if not any(isinstance(x, list) for x in v):
        return _numbers(v, n, name)
    if len(v) != n:
        raise _Bad(name, f"expected {n} headings (one per robot), got {len(v)}")
    out = np.empty((n, 2))
    for i, x in enumerate(v):
        where = f"{name}[{i}]"
        if isinstance(x, list):
            if len(x) != 2:
                raise _Bad(where, f"expected a number or an interval [lo, hi] (radians), "
                                  f"got {_short(x)}")
            out[i] = _numbers(x, 2, where, "bounds")
            if not out[i, 0] <= out[i, 1]:
                raise _Bad(where, f"lower bound above upper bound: {_short(x)}")
            if out[i, 1] - out[i, 0] > 2 * math.pi * (1 + 1e-12):  # all around: 2 pi
                raise _Bad(where, f"an interval wider than 2 pi says nothing: {_short(x)}")
        else:
            out[i] = _number(x, where)
    return out


def _measured(v: Any, n: int, c: int, name: str, reads: np.ndarray) -> np.ndarray:
    """Version 2 ``bearing`` / ``range``: ``n`` lists of ``c = n + m`` entries, ``null`` or
    ``[lo, hi]`` (``lo <= hi``; a bearing ``|.| <= 4π`` radians, a range ``lo >= 0``
    metres), only where ``reads`` is seen (off the diagonal); ``(n, c, 2)``, NaN: none."""
    what = "[lo, hi] radians" if name == "bearing" else "[lo, hi] metres"
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {n} lists (one per robot) of {c} entries, "
                         f"null or {what}, got {_short(v)}")
    if len(v) != n:
        raise _Bad(name, f"expected {n} lists (one per robot), got {len(v)}")
    out = np.full((n, c, 2), np.nan)
    for i, row in enumerate(v):
        if not isinstance(row, list) or len(row) != c:
            got = f"{len(row)} entries" if isinstance(row, list) else _short(row)
            raise _Bad(f"{name}[{i}]", f"expected a list of {c} entries (null or {what}), "
                                       f"got {got}")
        for j, x in enumerate(row):
            if x is None:
                continue
            where = f"{name}[{i}][{j}]"
            if not (isinstance(x, list) and len(x) == 2):
                raise _Bad(where, f"expected null or {what}, got {_short(x)}")
            lo, hi = _numbers(x, 2, where, "bounds")
            if not lo <= hi:
                raise _Bad(where, f"lower bound above upper bound: {_short(x)}")
            if name == "bearing" and max(abs(lo), abs(hi)) > 4 * math.pi:
                raise _Bad(where, f"a bearing beyond 4 pi radians, got {_short(x)}")
            if name == "range":
                if lo < 0:
                    raise _Bad(where, f"a range must be >= 0 metres, got {_short(x)}")
                if hi > MAX_COORD:
                    raise _Bad(where, f"a range beyond 1,000 km ({MAX_COORD:g} m), got "
                                      f"{_short(x)}")
            if i == j or reads[i, j] != SEEN:
                state = "the robot itself" if i == j else f"visibility[{i}][{j}] is " + \
                    repr(".01"[int(reads[i, j]) + 1])
                raise _Bad(where, f"a measurement needs a '1' (seen) reading ({state})")
            out[i, j] = lo, hi
    return out


# ----------------------------------------------------------------------------- the log

@dataclass
class Log:
    """A recorded run: ``K`` steps of ``n`` robots and ``m >= 0`` landmarks (module docstring).

    ``readings[k - 1]`` is the int8 matrix of step ``k``, ``(n, n + m)`` (columns: robots,
    then landmarks): 1 seen, 0 not seen, -1 no reading (the robots' diagonal 1). ``truth``
    ``(K + 1, n, 2)`` and ``times`` ``(K + 1,)`` include step 0. ``headings`` is ``(K, n)``
    (measured headings ``θ~``) or, when a step of the log gives intervals, ``(K, n, 2)``
    (``[lo, hi]``; a number ``θ~`` as ``[θ~, θ~]``). ``bearings`` / ``ranges``: ``(K, n,
    n + m, 2)`` ``[lo, hi]``, NaN where not measured, or None when no step has any.
    """

    distance_error: float
    heading_error: float
    initial_boxes: np.ndarray  #: (n, 2, 2)
    distances: np.ndarray  #: (K, n) measured distances (m)
    headings: np.ndarray  #: (K, n) measured headings, or (K, n, 2) intervals (rad)
    readings: np.ndarray  #: (K, n, n + m) int8: 1 seen, 0 not seen, -1 no reading
    truth: np.ndarray | None = None  #: (K + 1, n, 2), step 0 first
    times: np.ndarray | None = None  #: (K + 1,) seconds, step 0 first
    env: str | None = None  #: a built-in name or a map path relative to the log
    metadata: dict = field(default_factory=dict)  #: the header's other keys
    faults: dict | None = None  #: the faults injected by ``visloc simulate`` (settings, counts)
    path: Path | None = None  #: the file it was read from
    sensor: SensorSpec | None = None  #: the sensor that took the readings, if stated
    #: (m, 2, 2) the landmarks' boxes (fixed subjects n .. n + m - 1); (0, 2, 2): none
    landmarks: np.ndarray | None = None
    landmark_names: tuple[str, ...] = ()  #: m names (default ``"L0"``, ``"L1"``, ...)
    names: tuple[str, ...] | None = None  #: n robot names, if the header gives them
    emulated: tuple[str, ...] = ()  #: what the log emulates (one line each), for every output
    distance_absolute_error: float = 0.0  #: ``a``, metres per step (MotionModel)
    #: ``b``, metres per step and axis, direction-free (MotionModel)
    displacement_error: float = 0.0
    bearings: np.ndarray | None = None  #: (K, n, n + m, 2) radians from the camera axis
    ranges: np.ndarray | None = None  #: (K, n, n + m, 2) metres
    #: (K, n, 2) the cameras' axes at each step's end, ``[lo, hi]`` radians (None: the
    #: heading intervals ``± h``)
    axes: np.ndarray | None = None
    #: bounds on the chord of H consecutive steps (:mod:`visloc.estimate.horizons`)
    horizons: tuple = ()
    version: int | None = None  #: the version read (None: the writer chooses)
    #: (n, 2) the headings at step 0 when they are state (:mod:`visloc.estimate.heading`)
    initial_headings: np.ndarray | None = None
    #: (K, n, 2) each step's change of heading ``[lo, hi]`` (with ``initial_headings``)
    turns: np.ndarray | None = None

    def __post_init__(self) -> None:
        b = np.asarray(self.initial_boxes, dtype=np.float64)
        if b.ndim != 3 or b.shape[1:] != (2, 2) or len(b) < 1:
            raise ValueError(f"initial_boxes: expected shape (n, 2, 2), got {b.shape}")
        n = len(b)
        self.initial_boxes = b
        lm = np.zeros((0, 2, 2)) if self.landmarks is None else \
            np.asarray(self.landmarks, dtype=np.float64)
        if lm.size == 0:
            lm = lm.reshape(0, 2, 2)
        if lm.ndim != 3 or lm.shape[1:] != (2, 2):
            raise ValueError(f"landmarks: expected shape (m, 2, 2), got {lm.shape}")
        if not (np.isfinite(lm).all() and (lm[..., 0] <= lm[..., 1]).all()):
            raise ValueError("landmarks: expected finite boxes with lo <= hi")
        self.landmarks = lm
        m = len(lm)
        names = tuple(self.landmark_names) or tuple(f"L{j}" for j in range(m))
        if len(names) != m or not all(isinstance(x, str) for x in names):
            raise ValueError(f"landmark_names: expected {m} strings, got {self.landmark_names!r}")
        self.landmark_names = names
        if self.names is not None:
            self.names = tuple(self.names)
            if len(self.names) != n or not all(isinstance(x, str) for x in self.names):
                raise ValueError(f"names: expected {n} strings, got {self.names!r}")
        self.emulated = tuple(self.emulated)
        if not all(isinstance(x, str) for x in self.emulated):
            raise ValueError(f"emulated: expected strings, got {self.emulated!r}")
        a = float(self.distance_absolute_error)
        if not (math.isfinite(a) and a >= 0):
            raise ValueError(f"distance_absolute_error: expected a finite a >= 0, got {a!r}")
        self.distance_absolute_error = a
        b = float(self.displacement_error)
        if not (math.isfinite(b) and b >= 0):
            raise ValueError(f"displacement_error: expected a finite b >= 0, got {b!r}")
        self.displacement_error = b
        self.distances = np.asarray(self.distances, dtype=np.float64)
        if self.distances.size == 0:
            self.distances = self.distances.reshape(0, n)
        if self.distances.ndim != 2 or self.distances.shape[1] != n:
            raise ValueError(f"distances: expected shape (K, {n}), got {self.distances.shape}")
        k = len(self.distances)
        self.headings = np.asarray(self.headings, dtype=np.float64)
        self.readings = np.asarray(self.readings)
        shapes = [("headings", (k, n, 2) if self.headings.ndim == 3 else (k, n)),
                  ("readings", (k, n, n + m))]
        for name in ("bearings", "ranges"):
            if getattr(self, name) is not None:
                setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64))
                shapes.append((name, (k, n, n + m, 2)))
        if self.axes is not None:
            self.axes = np.asarray(self.axes, dtype=np.float64)
            shapes.append(("axes", (k, n, 2)))
        if (self.initial_headings is None) != (self.turns is None):
            raise ValueError("initial_headings, turns: give both (heading as state) or neither")
        if self.turns is not None:
            self.initial_headings = np.asarray(self.initial_headings, dtype=np.float64)
            self.turns = np.asarray(self.turns, dtype=np.float64)
            shapes += [("initial_headings", (n, 2)), ("turns", (k, n, 2))]
        for name, shape in shapes:
            arr = getattr(self, name)
            if k == 0 and arr.size == 0:
                setattr(self, name, arr.reshape(shape))
            elif arr.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
        if self.headings.ndim == 3 and not (self.headings[..., 0] <= self.headings[..., 1]).all():
            raise ValueError("headings: expected intervals [lo, hi] with lo <= hi")
        for name in ("axes", "initial_headings", "turns"):
            iv = getattr(self, name)
            if iv is not None and not (np.isfinite(iv).all() and (iv[..., 0] <= iv[..., 1]).all()):
                raise ValueError(f"{name}: expected finite intervals [lo, hi] with lo <= hi")
        if self.readings.dtype != np.int8:
            if self.readings.dtype != bool and not np.isin(self.readings, (-1, 0, 1)).all():
                raise ValueError("readings: entries must be 1 (seen), 0 (not seen) or -1 "
                                 "(no reading)")
            self.readings = self.readings.astype(np.int8)
        elif not np.isin(self.readings, (-1, 0, 1)).all():
            raise ValueError("readings: entries must be 1 (seen), 0 (not seen) or -1 "
                             "(no reading)")
        if self.truth is not None:
            self.truth = np.asarray(self.truth, dtype=np.float64)
            if self.truth.shape != (k + 1, n, 2):
                raise ValueError(f"truth: expected shape {(k + 1, n, 2)} (steps 0..K), "
                                 f"got {self.truth.shape}")
        if self.times is not None:
            self.times = np.asarray(self.times, dtype=np.float64)
            if self.times.shape != (k + 1,):
                raise ValueError(f"times: expected shape {(k + 1,)} (steps 0..K), "
                                 f"got {self.times.shape}")

    @property
    def robots(self) -> int:
        return len(self.initial_boxes)

    @property
    def landmark_count(self) -> int:
        """``m``, the number of landmarks (fixed subjects ``n .. n + m - 1``)."""
        return len(self.landmarks)

    @property
    def steps(self) -> int:
        return len(self.distances)

    @property
    def heading_intervals(self) -> bool:
        """Whether :attr:`headings` holds intervals ``(K, n, 2)``."""
        return self.headings.ndim == 3

    @property
    def heading_bounds(self) -> np.ndarray:
        """:attr:`headings` as intervals ``(K, n, 2)`` (a number ``θ~`` as ``[θ~, θ~]``)."""
        return self.headings if self.heading_intervals else \
            np.stack([self.headings] * 2, axis=-1)

    @property
    def missing(self) -> np.ndarray:
        """``(K,)`` bool: the steps with at least one missing reading (``"."``)."""
        return (self.readings == NO_READING).any(axis=(1, 2))

    def visibility(self, k: int) -> np.ndarray:
        """The readings of step ``k`` (1..K) for ``Team.update``, ``(n, n + m)``: a bool
        matrix when complete, the int8 matrix (-1 = no reading) when a reading is missing."""
        mat = self.readings[k - 1]
        return mat if (mat == NO_READING).any() else mat == SEEN


# ----------------------------------------------------------------------------- reading

def _dict_no_duplicates(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _Bad(key, "duplicate field")
        out[key] = value
    return out


def _parse_json(text: str) -> Any:
    try:
        return json.loads(text, object_pairs_hook=_dict_no_duplicates)
    except json.JSONDecodeError as exc:
        raise _Bad(None, f"invalid JSON at column {exc.pos + 1}: {exc.msg}") from None


@dataclass
class _Header:
    robots: int
    distance_error: float
    heading_error: float
    initial_boxes: np.ndarray
    env: str | None
    truth: np.ndarray | None
    time: float | None
    metadata: dict
    faults: dict | None
    sensor: SensorSpec | None
    version: int = 1
    distance_absolute_error: float = 0.0
    displacement_error: float = 0.0
    landmarks: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    landmark_names: tuple[str, ...] = ()
    names: tuple[str, ...] | None = None
    emulated: tuple[str, ...] = ()
    horizons: tuple = ()
    initial_headings: np.ndarray | None = None

    @property
    def subjects(self) -> int:
        """``n + m``: the robots, then the landmarks."""
        return self.robots + len(self.landmarks)


def _texts(v: Any, name: str, what: str, n: int | None = None) -> tuple[str, ...]:
    """A list of non-empty strings (``n`` of them when given)."""
    count = f"{n} " if n is not None else ""
    if not isinstance(v, list):
        raise _Bad(name, f"expected a list of {count}{what} (strings), got {_short(v)}")
    if n is not None and len(v) != n:
        raise _Bad(name, f"expected {n} {what} (one per robot), got {len(v)}")
    for i, x in enumerate(v):
        if not (isinstance(x, str) and x.strip()):
            raise _Bad(f"{name}[{i}]", f"expected a non-empty string, got {_short(x)}")
    return tuple(v)


def _landmarks(v: Any) -> tuple[np.ndarray, tuple[str, ...]]:
    """Version 2 ``landmarks``: ``[{"name": str, "box": [[x_lo, x_hi], [y_lo, y_hi]]}, ...]``
    as boxes ``(m, 2, 2)`` and names."""
    if not isinstance(v, list):
        raise _Bad("landmarks", f"expected a list of {{\"name\": ..., \"box\": [[x_lo, x_hi], "
                                f"[y_lo, y_hi]]}}, got {_short(v)}")
    boxes = np.empty((len(v), 2, 2))
    names = []
    for j, item in enumerate(v):
        where = f"landmarks[{j}]"
        if not isinstance(item, dict):
            raise _Bad(where, f"expected an object {{\"name\": ..., \"box\": ...}}, "
                              f"got {_short(item)}")
        for key in item:
            if key not in ("name", "box"):
                raise _Bad(f"{where}.{key}", "unknown field (a landmark has name, box)")
        for key in ("name", "box"):
            if key not in item:
                raise _Bad(f"{where}.{key}", "missing (required for every landmark)")
        name = item["name"]
        if not (isinstance(name, str) and name.strip()):
            raise _Bad(f"{where}.name", f"expected a non-empty string, got {_short(name)}")
        names.append(name)
        boxes[j] = _bounded(_box(item["box"], f"{where}.box"), f"{where}.box", "a bound")
    return boxes, tuple(names)


def _distinct(names: tuple[str, ...], field_of) -> None:
    """Every subject's name is its own: a repeated name is a :class:`_Bad` naming it."""
    seen: set[str] = set()
    for k, x in enumerate(names):
        if x in seen:
            raise _Bad(field_of(k), f"duplicate name {x!r} (every robot and landmark needs "
                                    "its own)")
        seen.add(x)


def _sensor(v: Any) -> SensorSpec | None:
    """The header's ``sensor`` (:meth:`SensorSpec.from_header`: ``{"conditions": [...]}``,
    or the ``{"max_range", "fov", "mount"}`` of earlier versions), or None."""
    if v is None:
        return None
    from visloc.core.conditions import SensorSpec

    try:
        return SensorSpec.from_header(v)
    except ValueError as exc:
        where, message = str(exc).split(": ", 1)
        raise _Bad(where, message) from None


def _faults(v: Any, n: int) -> dict | None:
    """The header's ``faults``: an object; its ``kidnap``, if any, names a step and a robot."""
    if v is None:
        return None
    if not isinstance(v, dict):
        raise _Bad("faults", f"expected an object (the faults a simulation injected), "
                             f"got {_short(v)}")
    kid = v.get("kidnap")
    if kid is not None:
        ok = (isinstance(kid, dict) and type(kid.get("step")) is int and kid["step"] >= 1
              and type(kid.get("robot")) is int and 0 <= kid["robot"] < n)
        if not ok:
            raise _Bad("faults.kidnap", f"expected {{\"step\": k >= 1, \"robot\": 0..{n - 1}, "
                                        f"...}} or null, got {_short(kid)}")
    return v


def _parse_header(h: Any) -> _Header:
    if not isinstance(h, dict):
        raise _Bad(None, f"expected the header object {{\"format\": \"{FORMAT}\", ...}}, "
                         f"got {_short(h)}")
    if "format" not in h:
        raise _Bad("format", f"missing: not a visloc log (the first line must be the header "
                             f"with \"format\": \"{FORMAT}\")")
    if h["format"] != FORMAT:
        raise _Bad("format", f"expected {FORMAT!r}, got {_short(h['format'])}")
    readable = " or ".join(str(x) for x in VERSIONS)
    if "version" not in h:
        raise _Bad("version", f"missing (this visloc reads version {readable})")
    v = h["version"]
    if type(v) is not int or v not in VERSIONS:
        raise _Bad("version", f"unsupported version {_short(v)} (this visloc reads version "
                              f"{readable})")
    for key in ("robots", "distance_error", "heading_error", "initial_boxes"):
        if key not in h:
            raise _Bad(key, "missing (required in the header)")
    n = h["robots"]
    if type(n) is not int or n < 1:
        raise _Bad("robots", f"expected an integer >= 1, got {_short(n)}")
    e = _number(h["distance_error"], "distance_error")
    if not 0 <= e < 1:
        raise _Bad("distance_error", f"expected a relative bound 0 <= e < 1, got {e!r}")
    he = _number(h["heading_error"], "heading_error")
    if not 0 <= he < math.pi:
        raise _Bad("heading_error", f"expected a bound 0 <= h < pi (radians), got {he!r}")
    boxes = _boxes(h["initial_boxes"], n, "initial_boxes")
    env = h.get("env")
    if env is not None and not (isinstance(env, str) and env.strip()):
        raise _Bad("env", f"expected a built-in name or a map path (a non-empty string), "
                          f"got {_short(env)}")
    truth = _points(h["truth"], n, "truth") if "truth" in h else None
    if truth is not None:  # the header declares: robot i is in initial_boxes[i] at step 0
        out = ((truth < boxes[:, :, 0]) | (truth > boxes[:, :, 1])).any(axis=1)
        if out.any():
            i = int(np.argmax(out))
            raise _Bad(f"truth[{i}]", f"{truth[i].tolist()} is outside initial_boxes[{i}] "
                                      f"{boxes[i].tolist()}, which must hold robot {i} at "
                                      "step 0")
    t0 = _number(h["time"], "time") if "time" in h else None
    faults = _faults(h.get("faults"), n)
    sensor = _sensor(h.get("sensor"))
    fields = HEADER_FIELDS if v >= 2 else HEADER_FIELDS_V1
    meta = {k: val for k, val in h.items() if k not in fields}
    hd = _Header(n, e, he, boxes, env, truth, t0, meta, faults, sensor, version=v)
    if v >= 2:
        _header_v2(h, hd)
    return hd


def _header_v2(h: dict, hd: _Header) -> None:
    """The fields version 2 adds (module docstring), into ``hd``."""
    for key, what in (("distance_absolute_error", "a (metres per step"),
                      ("displacement_error", "b (metres per step and axis")):
        if key in h:
            v = _number(h[key], key)
            if not 0 <= v <= MAX_COORD:
                raise _Bad(key, f"expected a bound 0 <= {what}, at most {MAX_COORD:g}), "
                                f"got {v!r}")
            setattr(hd, key, v)
    if "landmarks" in h:
        hd.landmarks, hd.landmark_names = _landmarks(h["landmarks"])
    if "names" in h:
        hd.names = _texts(h["names"], "names", "robot names", hd.robots)
    if "emulated" in h:
        hd.emulated = _texts(h["emulated"], "emulated", "lines saying what is emulated")
    if "horizons" in h:
        from visloc.estimate.horizons import horizons_from_data

        try:
            hd.horizons = horizons_from_data(h["horizons"])
        except ValueError as exc:
            field_, _, message = str(exc).partition(": ")
            raise _Bad(field_, message) from None
    if "initial_headings" in h:
        iv = _heading_entries(h["initial_headings"], hd.robots, "initial_headings")
        hd.initial_headings = iv if iv.ndim == 2 else np.stack([iv, iv], axis=-1)
    robot_names = hd.names or ()
    if robot_names:
        _distinct(robot_names, lambda k: f"names[{k}]")
    _distinct(robot_names + hd.landmark_names,
              lambda k: f"names[{k}]" if k < len(robot_names)
              else f"landmarks[{k - len(robot_names)}].name")


@dataclass
class _Step:
    distance: np.ndarray
    heading: np.ndarray  #: (n,) or (n, 2)
    readings: np.ndarray  #: (n, n + m)
    truth: np.ndarray | None
    time: float | None
    bearing: np.ndarray | None = None  #: (n, n + m, 2), NaN: none
    range: np.ndarray | None = None
    axis: np.ndarray | None = None  #: (n, 2) the cameras' axes at the step's end
    turn: np.ndarray | None = None  #: (n, 2) the change of heading over the step


def _parse_step(s: Any, k: int, hd: _Header, prev_time: float | None,
                step_truth: bool | None = None) -> _Step:
    """Step line ``k``; ``step_truth``: whether the earlier step lines had ``truth`` (None
    for the first step line), which matters when the header has none (truth on every step
    line but not at step 0 is accepted: containment is then scored from step 1)."""
    n = hd.robots
    if not isinstance(s, dict):
        raise _Bad(None, f"expected a step object {{\"step\": {k}, ...}}, got {_short(s)}")
    allowed = STEP_FIELDS if hd.version >= 2 else STEP_FIELDS_V1
    for key in s:
        if key not in allowed:
            if key in STEP_FIELDS:
                raise _Bad(key, "needs a version 2 log (\"version\": 2 in the header)")
            raise _Bad(key, f"unknown field (a step line has {', '.join(allowed)})")
    for key in ("step", "distance", "heading", "visibility"):
        if key not in s:
            raise _Bad(key, "missing (required on every step line)")
    if type(s["step"]) is not int or s["step"] != k:
        raise _Bad("step", f"expected {k} (steps are numbered 1, 2, ... in order, one per "
                           f"line), got {_short(s['step'])}")
    d = _numbers(s["distance"], n, "distance")
    neg = d < 0
    if neg.any():
        i = int(np.argmax(neg))
        raise _Bad(f"distance[{i}]", f"a measured distance must be >= 0, got {float(d[i])!r}")
    _bounded(d, "distance", "a measured distance")
    th = _heading_entries(s["heading"], n) if hd.version >= 2 else \
        _numbers(s["heading"], n, "heading")
    m = _visibility(s["visibility"], n, m=hd.subjects - n)
    measured = {key: _measured(s[key], n, hd.subjects, key, m) if key in s else None
                for key in ("bearing", "range")}
    axis = turn = None
    if "axis" in s:
        axis = _heading_entries(s["axis"], n, "axis")
        if axis.ndim == 1:
            axis = np.stack([axis, axis], axis=-1)
    if "turn" in s:
        if hd.initial_headings is None:
            raise _Bad("turn", "unexpected: the header has no 'initial_headings' (turns are "
                               "for headings kept as state)")
        turn = _heading_entries(s["turn"], n, "turn")
        if turn.ndim == 1:
            turn = np.stack([turn, turn], axis=-1)
    elif hd.initial_headings is not None:
        raise _Bad("turn", "missing: the header has 'initial_headings', so every step line "
                           "needs it")
    truth = None
    if "truth" in s:
        if hd.truth is None and step_truth is False:
            raise _Bad("truth", "unexpected: the earlier step lines have no 'truth'; give "
                                "'truth' on every step line or on none")
        truth = _points(s["truth"], n, "truth")
    elif hd.truth is not None:
        raise _Bad("truth", "missing: the header has 'truth', so every step line needs it")
    elif step_truth:
        raise _Bad("truth", "missing: the earlier step lines have 'truth', so every step "
                            "line needs it")
    t = None
    if "time" in s:
        if hd.time is None:
            raise _Bad("time", "unexpected: the header has no 'time' (the time of step 0); "
                               "give 'time' on every line or on none")
        t = _number(s["time"], "time")
        if prev_time is not None and not t > prev_time:
            raise _Bad("time", f"times must increase from line to line, got {t!r} after "
                               f"{prev_time!r}")
    elif hd.time is not None:
        raise _Bad("time", "missing: the header has 'time', so every step line needs it")
    return _Step(d, th, m, truth, t, measured["bearing"], measured["range"], axis, turn)


def _user_error(path: Path | str, line: int, bad: _Bad) -> UserError:
    where = f"{path}: line {line}"
    return UserError(f"{where}: {bad.field}: {bad.message}" if bad.field
                     else f"{where}: {bad.message}")


def read_log(path: str | os.PathLike) -> Log:
    """Read and validate a visloc log (module docstring); errors name file, line and field."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{p}: is a directory, expected a visloc log file")
    try:
        f = open(p, "rb")
    except FileNotFoundError:
        raise UserError(f"{p}: no such file") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot read: {exc.strerror or exc}") from None
    hd: _Header | None = None
    dist: list[np.ndarray] = []
    head: list[np.ndarray] = []
    reads: list[np.ndarray] = []
    truth: list[np.ndarray] = []
    times: list[float] = []
    measured: dict[str, list] = {"bearing": [], "range": []}
    axes: list[np.ndarray] = []
    turns: list[np.ndarray] = []
    line = 0
    with f:
        try:
            for line, raw in enumerate(f, 1):
                try:
                    text = raw.decode("utf-8")
                except UnicodeDecodeError as exc:
                    raise _Bad(None, f"not UTF-8 text (byte {exc.start + 1} of the line)") \
                        from None
                if not text.strip():
                    raise _Bad(None, "empty line (every line must be one JSON object)")
                obj = _parse_json(text.rstrip("\r\n"))
                if hd is None:
                    hd = _parse_header(obj)
                    if hd.truth is not None:
                        truth.append(hd.truth)
                    if hd.time is not None:
                        times.append(hd.time)
                    continue
                st = _parse_step(obj, line - 1, hd, times[-1] if times else None,
                                 None if line == 2 else bool(truth))
                dist.append(st.distance)
                head.append(st.heading)
                reads.append(st.readings)
                measured["bearing"].append(st.bearing)
                measured["range"].append(st.range)
                if (st.axis is not None) != (len(axes) == len(dist) - 1) and line > 2:
                    raise _Bad("axis", "missing: the earlier step lines have 'axis', so "
                                       "every step line needs it" if st.axis is None else
                               "unexpected: the earlier step lines have no 'axis'; give it "
                               "on every step line or on none")
                if st.axis is not None:
                    axes.append(st.axis)
                if st.turn is not None:
                    turns.append(st.turn)
                if st.truth is not None:
                    truth.append(st.truth)
                if st.time is not None:
                    times.append(st.time)
        except _Bad as bad:
            raise _user_error(p, max(line, 1), bad) from None
        except OSError as exc:
            raise UserError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if hd is None:
        raise UserError(f"{p}: line 1: empty file; expected the header "
                        f"{{\"format\": \"{FORMAT}\", \"version\": 1 or 2, ...}}")
    n, c = hd.robots, hd.subjects
    return Log(distance_error=hd.distance_error, heading_error=hd.heading_error,
               initial_boxes=hd.initial_boxes,
               distances=np.array(dist).reshape(-1, n), headings=_stack_headings(head, n),
               readings=np.array(reads, dtype=np.int8).reshape(-1, n, c),
               truth=(np.array(truth) if hd.truth is not None else
                      _unknown_first(truth, n) if truth else None),
               times=np.array(times) if hd.time is not None else None,
               env=hd.env, metadata=hd.metadata, faults=hd.faults, path=p, sensor=hd.sensor,
               landmarks=hd.landmarks, landmark_names=hd.landmark_names, names=hd.names,
               emulated=hd.emulated, distance_absolute_error=hd.distance_absolute_error,
               displacement_error=hd.displacement_error,
               bearings=_stack_measured(measured["bearing"], n, c),
               ranges=_stack_measured(measured["range"], n, c),
               axes=np.array(axes) if axes else None, horizons=hd.horizons,
               version=hd.version, initial_headings=hd.initial_headings,
               turns=(None if hd.initial_headings is None else
                      np.array(turns).reshape(-1, n, 2)))


def _stack_headings(head: list[np.ndarray], n: int) -> np.ndarray:
    """The steps' headings as ``(K, n)``, or ``(K, n, 2)`` when a step has intervals (a
    number ``θ`` as ``[θ, θ]``)."""
    if not any(h.ndim == 2 for h in head):
        return np.array(head).reshape(-1, n)
    return np.array([h if h.ndim == 2 else np.stack([h, h], axis=-1) for h in head])


def _stack_measured(steps: list[np.ndarray | None], n: int, c: int) -> np.ndarray | None:
    """The steps' measurements as ``(K, n, c, 2)`` (NaN where none), None when no step has
    any."""
    if all(x is None for x in steps):
        return None
    out = np.full((len(steps), n, c, 2), np.nan)
    for k, x in enumerate(steps):
        if x is not None:
            out[k] = x
    return out


def _unknown_first(steps: list[np.ndarray], n: int) -> np.ndarray:
    """The truth of steps ``1..K`` with step 0 unknown (NaN): ``(K + 1, n, 2)``."""
    return np.concatenate([np.full((1, n, 2), np.nan), np.array(steps)])


# ----------------------------------------------------------------------------- writing

def _as_list(v: Any) -> Any:
    return np.asarray(v, dtype=np.float64).tolist()


class LogWriter:
    """Write a log step by step; the file appears (atomically) only when closed normally.

    >>> with LogWriter("run.jsonl", distance_error=0.01, heading_error=0.0175,
    ...                initial_boxes=boxes) as log:          # doctest: +SKIP
    ...     log.write_step(distances, headings, visibility)

    Every line is checked with the reader's own checks before it is written (``ValueError``
    naming the field), so a written log always reads back. An existing file is replaced
    only with ``force``.

    ``version``: ``None`` (default) writes version 1 unless a version 2 feature is used: in
    the header (``distance_absolute_error > 0``, ``displacement_error > 0``, ``landmarks``,
    ``names``, ``emulated``), or on a step (interval headings, ``bearings``, ``ranges``: the
    header's version is then changed to 2 in place, the other bytes unchanged). ``1``
    refuses version 2 features, ``2`` always writes version 2.
    """

    def __init__(self, path: str | os.PathLike, *, distance_error: float,
                 heading_error: float, initial_boxes, env: str | None = None,
                 truth=None, time: float | None = None, faults: dict | None = None,
                 metadata: dict | None = None, force: bool = False,
                 option: str | None = None, sensor: SensorSpec | None = None,
                 distance_absolute_error: float = 0.0, landmarks=None,
                 landmark_names=None, names=None, emulated=None,
                 version: int | None = None, displacement_error: float = 0.0,
                 horizons=(), initial_headings=None) -> None:
        if version is not None and version not in VERSIONS:
            raise ValueError(f"version: expected one of {VERSIONS} or None, got {version!r}")
        boxes = np.asarray(initial_boxes, dtype=np.float64)
        header: dict[str, Any] = {
            "format": FORMAT, "version": 1, "robots": len(boxes),
            "distance_error": float(distance_error), "heading_error": float(heading_error),
            "initial_boxes": boxes.tolist(),
        }
        if env is not None:
            header["env"] = env
        if truth is not None:
            header["truth"] = _as_list(truth)
        if time is not None:
            header["time"] = float(time)
        if faults is not None:
            header["faults"] = faults
        if sensor is not None:
            header["sensor"] = sensor.to_dict()
        v2: dict[str, Any] = {}
        if distance_absolute_error:
            v2["distance_absolute_error"] = float(distance_absolute_error)
        if displacement_error:
            v2["displacement_error"] = float(displacement_error)
        lm = np.zeros((0, 2, 2)) if landmarks is None else np.asarray(landmarks, np.float64)
        if lm.size or landmarks is not None and version == 2:
            lm = lm.reshape(-1, 2, 2)
            lnames = (list(landmark_names) if landmark_names is not None
                      else [f"L{j}" for j in range(len(lm))])
            if len(lnames) != len(lm):
                raise ValueError(f"landmark_names: expected {len(lm)} names, got "
                                 f"{len(lnames)}")
            v2["landmarks"] = [{"name": x, "box": b.tolist()}
                               for x, b in zip(lnames, lm, strict=True)]
        elif landmark_names:
            raise ValueError("landmark_names: given without landmarks")
        if names is not None:
            v2["names"] = list(names)
        if horizons:
            v2["horizons"] = [h.to_dict() for h in horizons]
        if initial_headings is not None:
            v2["initial_headings"] = np.asarray(initial_headings, dtype=np.float64).tolist()
        if emulated is not None and (len(emulated) or version == 2):
            v2["emulated"] = list(emulated)
        if v2 and version == 1:
            raise ValueError(f"{next(iter(v2))}: needs version 2 (version=1 was asked for)")
        self._auto = version is None
        fields = HEADER_FIELDS if version != 1 else HEADER_FIELDS_V1
        for key, value in (metadata or {}).items():
            if key in fields:
                raise ValueError(f"metadata: {key!r} is a header field, not metadata")
            header[key] = value
        if v2 or version == 2:
            header["version"] = 2
            header.update(v2)
        self._header = self._check(_parse_header, header)
        self._text = self._dumps(header)
        self.path = check_output(path, option or "log", overwrite=force)
        self.steps = 0
        self._step_truth: bool | None = None
        self._step_axis = False
        self._time = self._header.time
        self._where = f"{option} {self.path}" if option else str(self.path)
        self._cm = atomic_path(self.path, overwrite=force)
        tmp = self._cm.__enter__()
        try:
            self._f = open(tmp, "w", encoding="utf-8", newline="\n")
        except OSError as exc:
            self.abort()
            raise UserError(f"{self._where}: cannot write: {exc.strerror or exc}") from None
        self._write(self._text)

    @property
    def version(self) -> int:
        """The version being written (1 may still become 2: class docstring)."""
        return self._header.version

    def _upgrade(self) -> None:
        """Make the log version 2 in place: the header's ``"version": 1`` becomes ``2``
        (same length; the header, valid as version 1 without metadata named as a version 2
        field, is valid as version 2)."""
        at = self._text.index('"version": 1') + len('"version": ')
        hd = self._check(_parse_header, {**json.loads(self._text), "version": 2})
        try:
            self._f.flush()
            self._f.seek(at)
            self._f.write("2")
            self._f.seek(0, os.SEEK_END)
        except OSError as exc:
            self.abort()
            raise UserError(f"{self._where}: cannot write: {exc.strerror or exc}") from None
        self._header = hd
        self._text = self._text[:at] + "2" + self._text[at + 1:]

    def _write(self, text: str) -> None:
        try:
            self._f.write(text)
        except OSError as exc:
            self.abort()
            raise UserError(f"{self._where}: cannot write: {exc.strerror or exc}") from None

    @staticmethod
    def _check(fn, *args):
        try:
            return fn(*args)
        except _Bad as bad:
            raise ValueError(f"{bad.field}: {bad.message}" if bad.field else bad.message) \
                from None

    @staticmethod
    def _dumps(obj: dict) -> str:
        try:
            return json.dumps(obj, allow_nan=False) + "\n"
        except (TypeError, ValueError) as exc:
            raise ValueError(f"log line is not plain JSON: {exc}") from None

    def write_step(self, distances, headings, visibility, truth=None,
                   time: float | None = None, bearings=None, ranges=None,
                   axes=None, turns=None) -> None:
        """Append step ``self.steps + 1``: the motion readings, then the visibility readings
        (an ``(n, n + m)`` bool matrix, or int with -1 = no reading). ``headings``: ``(n,)``
        numbers or ``(n, 2)`` intervals (an interval ``[θ, θ]`` is written as the number
        ``θ``); ``bearings``, ``ranges``: ``(n, n + m, 2)`` ``[lo, hi]``, NaN where not
        measured (version 2); ``axes``: ``(n, 2)`` the cameras' axes at the step's end
        (version 2; on every step or on none); ``turns``: ``(n, 2)`` the change of heading
        over the step (required when the header has ``initial_headings``)."""
        k = self.steps + 1
        step: dict[str, Any] = {"step": k, "distance": _as_list(distances),
                                "heading": _heading_list(headings),
                                "visibility": readings_to_strings(visibility)}
        if truth is not None:
            step["truth"] = _as_list(truth)
        if time is not None:
            step["time"] = float(time)
        for key, value in (("bearing", bearings), ("range", ranges)):
            if value is not None:
                step[key] = _measured_list(value, key)
        if axes is not None:
            step["axis"] = _heading_list(axes)
        if turns is not None:
            step["turn"] = np.asarray(turns, dtype=np.float64).tolist()
        if k > 1 and (axes is not None) != self._step_axis:
            raise ValueError(f"step {k}: axis: give it on every step or on none")
        needs_v2 = (any(isinstance(x, list) for x in step["heading"])
                    or "bearing" in step or "range" in step or "axis" in step)
        if needs_v2 and self._header.version < 2:
            if not self._auto:
                what = "an interval heading" if "bearing" not in step and \
                    "range" not in step and "axis" not in step else \
                    "a measured bearing, range or camera axis"
                raise ValueError(f"step {k}: {what} needs version 2 (version=1 was asked for)")
            self._upgrade()
        st = self._check(_parse_step, step, k, self._header, self._time,
                         None if k == 1 else self._step_truth)
        self._write(self._dumps(step))
        self._time = st.time
        self._step_truth = st.truth is not None
        self._step_axis = axes is not None
        self.steps = k

    def close(self) -> Path:
        """Finish the file: it replaces ``path`` now (atomically)."""
        if self._cm is None:
            return self.path
        cm, self._cm = self._cm, None
        try:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
            cm.__exit__(None, None, None)
        except FileExistsError:
            raise UserError(f"{self._where}: file exists; not overwriting it (use --force)") \
                from None
        except OSError as exc:
            with contextlib.suppress(Exception):
                cm.__exit__(type(exc), exc, None)
            raise UserError(f"{self._where}: cannot write: {exc.strerror or exc}") from None
        return self.path

    def abort(self) -> None:
        """Drop the file being written (``path`` is left as it was)."""
        if self._cm is None:
            return
        cm, self._cm = self._cm, None
        with contextlib.suppress(OSError):
            self._f.close()
        stop = GeneratorExit()
        with contextlib.suppress(GeneratorExit):
            cm.__exit__(GeneratorExit, stop, None)

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _heading_list(headings) -> list:
    """A step's ``heading`` entries: numbers, and ``[lo, hi]`` for intervals with
    ``lo < hi`` (``[θ, θ]`` is the number ``θ``)."""
    if isinstance(headings, (list, tuple)) and any(np.ndim(x) == 1 for x in headings):
        headings = [x if np.ndim(x) == 1 else [x, x] for x in headings]  # mixed entries
    th = np.asarray(headings, dtype=np.float64)
    if th.ndim != 2:
        return th.tolist()
    if th.shape[-1] != 2:
        raise ValueError(f"heading: expected shape (n,) or (n, 2), got {th.shape}")
    return [lo if lo == hi else [lo, hi] for lo, hi in th.tolist()]


def _measured_list(values, name: str) -> list:
    """``(n, c, 2)`` ``[lo, hi]`` (NaN: none) as the step's lists of ``null`` or ``[lo, hi]``."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 3 or a.shape[-1] != 2:
        raise ValueError(f"{name}: expected shape (n, n + m, 2), got {a.shape}")
    return [[None if math.isnan(lo) and math.isnan(hi) else [lo, hi] for lo, hi in row]
            for row in a.tolist()]


def _measured_step(values: np.ndarray | None, k: int) -> np.ndarray | None:
    """Step ``k``'s measurements of a :class:`Log`, None when it has none."""
    return None if values is None or np.isnan(values[k - 1]).all() else values[k - 1]


def write_log(path: str | os.PathLike, log: Log, force: bool = False,
              option: str | None = None) -> Path:
    """Write ``log`` to ``path`` (atomically; an existing file only with ``force``).
    ``option`` names the path in error messages (e.g. ``"--out"``). The version is the
    log's :attr:`~Log.version` (None, or a version 1 log given version 2 parts:
    :class:`LogWriter` chooses)."""
    truth, times = log.truth, log.times
    bearings, ranges = log.bearings, log.ranges
    version = log.version
    if version == 1 and (log.distance_absolute_error or log.displacement_error
                         or log.landmark_count or log.names
                         or log.emulated or log.heading_intervals or bearings is not None
                         or ranges is not None or log.axes is not None or log.horizons
                         or log.turns is not None):
        version = None  # a version 1 log given version 2 parts: the writer chooses
    with LogWriter(path, distance_error=log.distance_error, heading_error=log.heading_error,
                   initial_boxes=log.initial_boxes, env=log.env,
                   truth=None if truth is None or not np.isfinite(truth[0]).all() else truth[0],
                   time=None if times is None else times[0], faults=log.faults,
                   metadata=log.metadata, force=force, option=option,
                   sensor=log.sensor, distance_absolute_error=log.distance_absolute_error,
                   displacement_error=log.displacement_error,
                   landmarks=log.landmarks if log.landmark_count else None,
                   landmark_names=log.landmark_names if log.landmark_count else None,
                   names=log.names, emulated=log.emulated or None,
                   horizons=log.horizons, version=version,
                   initial_headings=log.initial_headings) as w:
        for k in range(1, log.steps + 1):
            w.write_step(log.distances[k - 1], log.headings[k - 1], log.readings[k - 1],
                         truth=None if truth is None else truth[k],
                         time=None if times is None else times[k],
                         bearings=_measured_step(bearings, k), ranges=_measured_step(ranges, k),
                         axes=None if log.axes is None else log.axes[k - 1],
                         turns=None if log.turns is None else log.turns[k - 1])
    return Path(path)
