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
- ``bearing_error`` ``δ``, ``range_error`` ``ε``, ``range_relative_below`` ``u`` and
  ``range_relative_above`` ``o``: each measured interval is rebuilt around its reading,
  ``[β - δ, β + δ]`` and :func:`range_interval` ``[max(0, ρ (1 - u) - ε), ρ (1 + o) + ε]``,
  with ``β`` and ``ρ`` recovered from the log's own ``[β - δ0, β + δ0]`` and
  ``[.., ρ (1 + o0) + ε0]`` (``source.bounds`` of the log).

- ``horizons``: a list of objects ``{"steps": H, "distance_error": e, "distance_absolute_error":
  a, "displacement_error": b}``, bounds on the chord of ``H`` consecutive steps
  (:mod:`visloc.estimate.horizons`), in place of the log's.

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
from visloc.inputs import read_user_text

__all__ = ["BOUND_FIELDS", "read_bounds", "apply_bounds", "range_interval"]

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
    "range_error": "range error epsilon (m), the absolute part",
    "range_relative_below": "relative range error u below the reading (0 <= u < 1)",
    "range_relative_above": "relative range error o above the reading",
    "turn_error": "absolute turn bound (rad per step): |true turn - measured| <= it + "
                  "turn_relative_error |measured|",
    "turn_relative_error": "relative turn bound (0 <= it < 1)",
}

#: The range bounds: (absolute, below, above), each 0 when a file or log does not give it.
RANGE_BOUNDS = ("range_error", "range_relative_below", "range_relative_above")


def range_interval(rho, eps: float, below: float = 0.0, above: float = 0.0):
    """``[max(0, ρ (1 - u) - ε), ρ (1 + o) + ε]`` for measured ranges ``ρ`` (arrays or
    numbers), every operation rounded outward: the true distance when the camera's range
    is off by at most ``ε`` plus ``u`` (short) or ``o`` (long) of the reading (a range from a
    barcode's apparent size errs in proportion). Returns ``(lo, hi)``."""
    from visloc.core.interval import add_up, down, sub_down, up

    rho = np.asarray(rho, dtype=np.float64)
    lo = sub_down(down(rho * down(1.0 - below)), eps) if below else sub_down(rho, eps)
    hi = add_up(up(rho * up(1.0 + above)), eps) if above else add_up(rho, eps)
    return np.maximum(lo, 0.0), hi


def read_bounds(path: str | os.PathLike) -> dict[str, Any]:
    """The ``"bounds"`` object of a bounds file (``visloc calibrate --out``): some of
    :data:`BOUND_FIELDS`, each a finite number >= 0, and ``"horizons"`` (a tuple of
    :class:`~visloc.estimate.horizons.Horizon`). UserError naming the file and field."""
    from visloc.estimate.horizons import horizons_from_data

    p = Path(path)
    text = read_user_text(p, "a bounds file (JSON)")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{p}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    b = data.get("bounds") if isinstance(data, dict) else None
    if not isinstance(b, dict):
        raise UserError(f"{p}: bounds: missing (expected the object visloc calibrate writes, "
                        "with a \"bounds\" object)")
    out: dict[str, Any] = {}
    for key, v in b.items():
        if key == "horizons":
            try:
                out[key] = horizons_from_data(v, "bounds.horizons")
            except ValueError as exc:
                raise UserError(f"{p}: {exc}") from None
            continue
        if key not in BOUND_FIELDS:
            raise UserError(f"{p}: bounds.{key}: unknown bound (expected "
                            f"{', '.join(BOUND_FIELDS)} or horizons)")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                or v < 0:
            raise UserError(f"{p}: bounds.{key}: expected a finite number >= 0, got {v!r}")
        out[key] = float(v)
    return out


def _source(log: Any) -> dict:
    src = log.metadata.get("source") if isinstance(log.metadata, dict) else None
    return src if isinstance(src, dict) else {}


def apply_bounds(log: Any, bounds: dict[str, Any],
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
    if "horizons" in bounds:
        changes["horizons"] = tuple(bounds["horizons"])
        said.append("horizons " + (", ".join(str(h.steps) for h in bounds["horizons"])
                                   or "none") + " steps")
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
        mount = 0.0 if old is None or old.fov is None else (old.mount or 0.0)
        try:  # the log's occlusion and other conditions (a detection zone) kept
            base = old if old is not None else SensorSpec(())
            changes["sensor"] = base.with_limits(rng, fov, mount)
        except ValueError as exc:
            raise UserError(f"{where}: {exc}") from None
        said.append(f"sensor {changes['sensor'].text()}")
    if "bearing_error" in bounds and log.bearings is not None:
        delta0 = _own(own, "bearing_error", where)
        iv = log.bearings
        reading = iv[..., 1] - delta0  # hi = reading + own bound (exact up to ulps)
        # the reading is known to the rounding of the sums: widen by a few ulps of them
        slack = 4.0 * np.spacing(np.abs(iv[..., 1]) + delta0 + bounds["bearing_error"])
        changes["bearings"] = np.stack([reading - bounds["bearing_error"] - slack,
                                        reading + bounds["bearing_error"] + slack], axis=-1)
        said.append(f"bearing_error {bounds['bearing_error']:.4g}")
    if any(k in bounds for k in RANGE_BOUNDS) and log.ranges is not None:
        eps0, below0, above0 = (_own(own, k, where, k != "range_error") for k in RANGE_BOUNDS)
        new = [bounds.get(k, 0.0) for k in RANGE_BOUNDS]
        if not new[1] < 1:
            raise UserError(f"{where}: bounds.range_relative_below: expected 0 <= u < 1, got "
                            f"{new[1]!r}")
        hi0 = log.ranges[..., 1]
        # hi0 = ρ (1 + o0) + ε0, each step rounded up: ρ to a few ulps of the sums
        slack = 8.0 * np.spacing(np.abs(hi0) + eps0)
        rho_lo = (hi0 - eps0 - slack) / (1.0 + above0) * (1.0 - 4 * np.finfo(float).eps)
        rho_hi = (hi0 - eps0 + slack) / (1.0 + above0) * (1.0 + 4 * np.finfo(float).eps)
        lo, _ = range_interval(np.maximum(rho_lo, 0.0), *new)
        _, hi = range_interval(rho_hi, *new)
        changes["ranges"] = np.stack([lo, hi], axis=-1)
        said.append("range " + ", ".join(f"{k} {v:.4g}" for k, v in zip(RANGE_BOUNDS, new,
                                                                        strict=True)))
    turn_keys = ("turn_error", "turn_relative_error")
    if any(k in bounds for k in turn_keys) and log.turns is not None:
        a0, e0 = (_own(own, k, where, True) for k in turn_keys)
        a, e = (bounds.get(k, 0.0) for k in turn_keys)
        if not e < 1:
            raise UserError(f"{where}: bounds.turn_relative_error: expected 0 <= e < 1, got "
                            f"{e!r}")
        t0 = log.turns
        # each turn is [w - s0, w + s0], s0 = a0 + e0 |w|: w its middle, to the rounding of
        # the sums; the new spread a + e |w| is taken over that small range of w
        mid = 0.5 * (t0[..., 0] + t0[..., 1])
        slack = 8.0 * np.spacing(np.abs(t0).max(axis=-1) + a0 + 1.0)
        spread = a + e * (np.abs(mid) + slack) + slack
        changes["turns"] = np.stack([mid - spread, mid + spread], axis=-1)
        said.append(f"turn_error {math.degrees(a):.4g} deg, turn_relative_error {e:.4g}")
    return dataclasses.replace(log, **changes), said


def _own(own: dict, key: str, where: str, optional: bool = False) -> float:
    """The log's own bound ``key`` of its measured intervals (``source.bounds``): a
    relative range bound a log does not state is 0 (the import before it existed)."""
    v = own.get(key)
    if isinstance(v, int | float) and not isinstance(v, bool):
        return float(v)
    if optional and v is None:
        return 0.0
    raise UserError(f"{where}: bounds.{key}: the log does not state the {key} of its "
                    f"intervals (source.bounds.{key}), so they cannot be rebuilt")
