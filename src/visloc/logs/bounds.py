"""Error bounds learned on one run (``visloc calibrate --out bounds.json``), applied to a log.

A bounds file is the JSON ``visloc calibrate`` writes; its ``"bounds"`` object maps some of
:data:`BOUND_FIELDS` to numbers (each already times ``1 + margin``). :func:`apply_bounds`
gives a log those bounds in place of its header's (``visloc track LOG --bounds FILE``):

- ``distance_error`` ``e``, ``distance_absolute_error`` ``a``: the odometry bounds;
- ``displacement_error`` ``b``: the direction-free displacement bound;
- ``heading_error`` ``h``: the log's compass bound (its ``source.compass_error``, as
  ``visloc import`` states it) plus ``heading_margin``; for a log that states no compass
  bound, the file's ``heading_error``;
- ``camera_half_angle`` ``α``, ``camera_range`` ``R``: the sensor's field of view ``2 α``
  and range;
- ``bearing_error`` ``δ``, ``range_error`` ``ε``: each measured interval is rebuilt around
  its reading, ``[β - δ, β + δ]`` and ``[max(0, ρ - ε), ρ + ε]``, with ``β`` and ``ρ`` recovered
  from the log's own ``[β - δ0, β + δ0]`` and ``[.., ρ + ε0]`` (``source.bounds`` of the log).

These bounds are assumptions for the other run, not guarantees (DESIGN section 10).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from visloc.errors import UserError

__all__ = ["BOUND_FIELDS", "read_bounds", "apply_bounds"]

#: The bounds a file may give, with what each means (the keys of its "bounds").
BOUND_FIELDS = {
    "distance_error": "relative odometry bound e (0 <= e < 1)",
    "distance_absolute_error": "absolute odometry bound a (metres per step)",
    "displacement_error": "direction-free displacement bound b (metres per step and axis)",
    "heading_margin": "largest heading excursion beyond a step's end values (rad)",
    "heading_error": "the compass bound of the calibration plus the heading margin (rad)",
    "camera_half_angle": "camera half-angle alpha (rad), the camera facing the heading",
    "camera_range": "camera range R (m)",
    "bearing_error": "bearing error delta (rad)",
    "range_error": "range error epsilon (m)",
}


def read_bounds(path: str | os.PathLike) -> dict[str, float]:
    """The ``"bounds"`` object of a bounds file (``visloc calibrate --out``): some of
    :data:`BOUND_FIELDS`, each a finite number >= 0. UserError naming the file and field."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{p}: is a directory, expected a bounds file (JSON)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{p}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    b = data.get("bounds") if isinstance(data, dict) else None
    if not isinstance(b, dict):
        raise UserError(f"{p}: bounds: missing (expected the object visloc calibrate writes, "
                        "with a \"bounds\" object)")
    out = {}
    for key, v in b.items():
        if key not in BOUND_FIELDS:
            raise UserError(f"{p}: bounds.{key}: unknown bound (expected "
                            f"{', '.join(BOUND_FIELDS)})")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or v < 0:
            raise UserError(f"{p}: bounds.{key}: expected a finite number >= 0, got {v!r}")
        out[key] = float(v)
    return out


def _source(log: Any) -> dict:
    src = log.metadata.get("source") if isinstance(log.metadata, dict) else None
    return src if isinstance(src, dict) else {}


def apply_bounds(log: Any, bounds: dict[str, float],
                 where: str = "--bounds") -> tuple[Any, list[str]]:
    """``log`` (a :class:`~visloc.logs.format.Log`) with ``bounds`` in place of its own
    (module docstring), and one line per bound replaced (what ``visloc track`` prints).
    UserError when a bound cannot be applied (e.g. a measured interval whose reading the log
    does not state)."""
    from visloc.core.conditions import SensorSpec

    src = _source(log)
    own = src.get("bounds") if isinstance(src.get("bounds"), dict) else {}
    changes: dict[str, Any] = {}
    said: list[str] = []
    if "distance_error" in bounds:
        if not bounds["distance_error"] < 1:
            raise UserError(f"{where}: bounds.distance_error: expected 0 <= e < 1, got "
                            f"{bounds['distance_error']!r}")
        changes["distance_error"] = bounds["distance_error"]
        said.append(f"distance_error {bounds['distance_error']:.4g}")
    if "distance_absolute_error" in bounds:
        changes["distance_absolute_error"] = bounds["distance_absolute_error"]
        said.append(f"distance_absolute_error {bounds['distance_absolute_error']:.4g} m")
    if "displacement_error" in bounds:
        changes["displacement_error"] = bounds["displacement_error"]
        said.append(f"displacement_error {bounds['displacement_error']:.4g} m")
    compass = src.get("compass_error")
    if "heading_margin" in bounds and isinstance(compass, int | float):
        h = float(compass) + bounds["heading_margin"]
    else:
        h = bounds.get("heading_error")
    if h is not None:
        if not h < math.pi:
            raise UserError(f"{where}: the heading bound {h!r} rad is not below pi")
        changes["heading_error"] = h
        said.append(f"heading_error {math.degrees(h):.4g} deg")
    if "camera_half_angle" in bounds or "camera_range" in bounds:
        old = log.sensor
        fov = (min(360.0, math.degrees(2 * bounds["camera_half_angle"]))
               if "camera_half_angle" in bounds else (old.fov if old is not None else None))
        rng = bounds.get("camera_range", old.max_range if old is not None else None)
        occlusion = old.occlusion if old is not None else False
        mount = 0.0 if old is None or old.fov is None else (old.mount or 0.0)
        try:
            changes["sensor"] = SensorSpec.from_limits(max_range=rng, fov=fov, mount=mount,
                                                       occlusion=occlusion)
        except ValueError as exc:
            raise UserError(f"{where}: {exc}") from None
        said.append(f"sensor {changes['sensor'].text()}")
    for key, attr, clip in (("bearing_error", "bearings", False), ("range_error", "ranges",
                                                                      True)):
        if key not in bounds or getattr(log, attr) is None:
            continue
        if not isinstance(own.get(key), int | float):
            raise UserError(f"{where}: bounds.{key}: the log does not state the {key} of its "
                            f"intervals (source.bounds.{key}), so they cannot be rebuilt")
        iv = getattr(log, attr)
        reading = iv[..., 1] - float(own[key])  # hi = reading + own bound (exact up to ulps)
        lo, hi = reading - bounds[key], reading + bounds[key]
        # the reading is known to the rounding of the sums: widen by a few ulps of them
        slack = 4.0 * np.spacing(np.abs(iv[..., 1]) + float(own[key]) + bounds[key])
        lo, hi = lo - slack, hi + slack
        if clip:
            lo = np.maximum(lo, 0.0)
        changes[attr] = np.stack([lo, hi], axis=-1)
        said.append(f"{key} {bounds[key]:.4g}")
    return dataclasses.replace(log, **changes), said
