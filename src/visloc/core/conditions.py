"""The sensor as data: the conditions for seeing, each a *kind* with named parameters.

A :class:`SensorSpec` lists the conditions a reading "i sees j" needs (DESIGN.md §8: seen ⇔
every condition holds, not seen ⇔ some condition fails), each by its kind and parameters,
e.g. ``{"conditions": [{"kind": "occlusion"}, {"kind": "max_range", "r": 3.0},
{"kind": "fov", "degrees": 90, "mount": 0}]}``. It is validated once, when built
(:meth:`SensorSpec.from_dict` names the field and the value of bad input), and it is what
the estimator (:class:`visloc.estimate.config.Estimator`), the simulated sensor
(:class:`visloc.sim.sensor.Sensor`), the sweeps' runs, the log header and the command-line
flags (``--max-range``, ``--fov``, ``--fov-mount``) carry.

:data:`KINDS` is the table of kinds: each row names its parameters (unit, default, the
check), says whether the condition is symmetric, and builds its separator
(:mod:`visloc.core.separators`) for a map.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = ["Param", "Kind", "KINDS", "register", "within", "ConditionSpec", "SensorSpec"]


@dataclass(frozen=True)
class Param:
    """One parameter of a condition kind: its ``name``, ``default`` (``None``: required),
    ``check`` (True for a valid float) and what is ``expected`` (for the error message)."""

    name: str
    default: float | None
    check: Callable[[float], bool]
    expected: str


@dataclass(frozen=True)
class Kind:
    """A row of the condition table: ``name``, ``params``, whether it is ``symmetric`` (the
    same for i about j as for j about i), ``build(params, env)`` its separator, ``text``
    its parameters in words, ``sense(d, headings, clear, params)`` the simulated sensor's
    exact test (``(n, n)`` bool, ``[i, j]`` the condition holds for robot i about robot j,
    from ``d[i, j] = x_j − x_i`` ``(n, n, 2)``, the true headings ``(n,)`` and the clear lines
    of sight ``clear`` ``(n, n)``), and ``vacuous(params)`` True when it constrains nothing
    (a 360° field of view): such a condition is dropped from the normal form.

    ``reading``: the names of its per-reading parameters (a measured bearing's or range's
    ``lo``, ``hi``: given with each reading, per pair and step, not in the spec; empty for
    a condition of the sensor alone). Such a condition holds for the measurement a reading
    carries and is absent from a reading that carries none (:mod:`visloc.core.compiled.measured`);
    the simulated sensor's test of it is True everywhere (it measures the truth)."""

    name: str
    params: tuple[Param, ...]
    symmetric: bool
    build: Callable[[Mapping[str, float], Any], Any]
    text: Callable[[Mapping[str, float]], str]
    sense: Callable[..., np.ndarray]
    vacuous: Callable[[Mapping[str, float]], bool] = lambda p: False
    reading: tuple[str, ...] = ()


def _occlusion(p, env):
    from visloc.core.separators import Occlusion

    return Occlusion(env.inner, env.outer)


def _max_range(p, env):
    from visloc.core.separators import MaxRange

    return MaxRange(p["r"])


def _fov(p, env):
    from visloc.core.separators import FieldOfView

    return FieldOfView(math.radians(p["degrees"]) / 2.0, math.radians(p["mount"]))


def _zone(p, env):
    from visloc.core.separators import DetectionZone

    return DetectionZone(math.radians(p["degrees"]) / 2.0, p["r"], math.radians(p["mount"]))


def _in_zone(d, headings, clear, p) -> np.ndarray:
    """Inside the zone's cone and within its range (the simulated camera then detects in
    the zone exactly: it keeps the guarantee)."""
    return _in_cone(d, headings, clear, p) & within(d, p["r"])


def _bearing(p, env):
    from visloc.core.separators import MeasuredBearing

    return MeasuredBearing(math.radians(p["mount"]))


def _measured_range(p, env):
    from visloc.core.separators import MeasuredRange

    return MeasuredRange()


def _always(d, headings, clear, p) -> np.ndarray:
    """A per-reading condition's simulated test: a measurement of the truth holds."""
    return np.ones(d.shape[:-1], dtype=bool)


def within(d: np.ndarray, r: float) -> np.ndarray:
    """``|d| <= r`` for vectors ``(..., 2)``, exactly (floats, and rational arithmetic where
    the float comparison is too close to tell)."""
    sq = d[..., 0] ** 2 + d[..., 1] ** 2
    r2 = r * r
    out = sq <= r2
    unsure = np.abs(sq - r2) <= 1e-12 * r2
    fr = Fraction(r) ** 2
    for idx in zip(*np.nonzero(unsure), strict=True):
        dx, dy = Fraction(float(d[idx][0])), Fraction(float(d[idx][1]))
        out[idx] = dx * dx + dy * dy <= fr
    return out


def _in_cone(d, headings, clear, p) -> np.ndarray:
    """The bearing of ``d`` within the camera's axis (heading + mount) ± half the field of
    view, in floats (``atan2`` in the camera's frame); ``d = 0`` counts as inside."""
    half = math.radians(p["degrees"]) / 2.0
    axis = np.asarray(headings, dtype=np.float64) + math.radians(p["mount"])
    c, s = np.cos(axis)[:, None], np.sin(axis)[:, None]
    along = c * d[..., 0] + s * d[..., 1]
    across = c * d[..., 1] - s * d[..., 0]
    bearing = np.arctan2(across, along)
    zero = (d[..., 0] == 0) & (d[..., 1] == 0)
    return (np.abs(bearing) <= half) | zero


def _fov_text(p) -> str:
    return f"field of view {p['degrees']:g} deg" + (
        f" (mount {p['mount']:g} deg)" if p["mount"] else "")


#: The condition kinds, by name (the table a new condition is added to).
KINDS: dict[str, Kind] = {}


def register(kind: Kind) -> Kind:
    """Add ``kind`` to :data:`KINDS` (a new condition; docs/extending.md). ValueError if the
    name is taken."""
    if kind.name in KINDS:
        raise ValueError(f"kind: {kind.name!r} is a condition kind already")
    KINDS[kind.name] = kind
    return kind


register(Kind("occlusion", (), True, _occlusion, lambda p: "line of sight",
              lambda d, headings, clear, p: np.asarray(clear, dtype=bool)))
register(Kind("max_range", (Param("r", None, lambda v: v > 0 and math.isfinite(v),
                                  "a finite range > 0 metres"),),
              True, _max_range, lambda p: f"range {p['r']:g} m",
              lambda d, headings, clear, p: within(d, p["r"])))
register(Kind("fov", (Param("degrees", None, lambda v: 0 < v <= 360,
                            "a field of view in (0, 360] degrees"),
                      Param("mount", 0.0, math.isfinite, "a finite angle in degrees")),
              False, _fov, _fov_text, _in_cone, vacuous=lambda p: p["degrees"] == 360))
#: A guaranteed detection zone (DESIGN.md §10): the camera detects every subject within
#: ``degrees`` / 2 of its axis (heading + ``mount``) and ``r`` metres when the line of sight
#: is clear; the sensor's inner characterization: "not seen" proves the subject outside it,
#: "seen" nothing more than the other conditions (it lies within the field of view and range).
register(Kind("detection_zone", (
    Param("degrees", None, lambda v: 0 < v <= 360, "a cone in (0, 360] degrees"),
    Param("r", None, lambda v: v > 0 and math.isfinite(v), "a finite range > 0 metres"),
    Param("mount", 0.0, math.isfinite, "a finite angle in degrees")),
    False, _zone, lambda p: f"detection guaranteed within {p['degrees']:g} deg and "
                            f"{p['r']:g} m", _in_zone))
#: Per-reading conditions (DESIGN.md §10): a detection's measured bearing ``[lo, hi]``
#: (radians from the camera axis, heading + ``mount`` degrees) and range ``[lo, hi]`` (metres).
register(Kind("bearing", (Param("mount", 0.0, math.isfinite, "a finite angle in degrees"),),
              False, _bearing, lambda p: "measured bearing" + (
                  f" (mount {p['mount']:g} deg)" if p["mount"] else ""),
              _always, reading=("lo", "hi")))
register(Kind("range", (), True, _measured_range, lambda p: "measured range", _always,
              reading=("lo", "hi")))


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ValueError(f"{where}: expected a number, got {v!r}")
    return float(v) + 0.0  # -0.0 is 0.0


@dataclass(frozen=True)
class ConditionSpec:
    """One condition: its ``kind`` (a key of :data:`KINDS`) and its parameters, ``params``
    ``((name, value), ...)`` in the kind's order, every one present (defaults filled)."""

    kind: str
    params: tuple[tuple[str, float], ...] = ()

    @classmethod
    def make(cls, kind: str, where: str = "condition", **values: Any) -> ConditionSpec:
        """The checked condition of ``kind`` with ``values`` (ValueError naming ``where``,
        the field and the value)."""
        if kind not in KINDS:
            raise ValueError(f"{where}.kind: expected one of {', '.join(KINDS)}, got {kind!r}")
        row = KINDS[kind]
        names = [p.name for p in row.params]
        unknown = [k for k in values if k not in names]
        if unknown:
            expected = ", ".join(names) if names else "no parameter"
            raise ValueError(f"{where}.{unknown[0]}: unknown parameter of {kind} "
                             f"(expected {expected})")
        out = []
        for p in row.params:
            field = f"{where}.{p.name}"
            if values.get(p.name) is None:
                if p.default is None:
                    raise ValueError(f"{field}: missing ({kind} needs {p.expected})")
                v = p.default
            else:
                v = _number(values[p.name], field)
            if not p.check(v):
                raise ValueError(f"{field}: expected {p.expected}, got {values[p.name]!r}")
            out.append((p.name, v))
        return cls(kind, tuple(out))

    @property
    def values(self) -> dict[str, float]:
        """The parameters as a dict."""
        return dict(self.params)

    @property
    def row(self) -> Kind:
        """The kind's row of :data:`KINDS`."""
        return KINDS[self.kind]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, **self.values}

    def separator(self, env):
        """The condition's separator for the map ``env``."""
        return self.row.build(self.values, env)

    def text(self) -> str:
        return self.row.text(self.values)

    def sense(self, d: np.ndarray, headings: np.ndarray, clear: np.ndarray) -> np.ndarray:
        """The simulated sensor's exact test of the condition (:attr:`Kind.sense`)."""
        return self.row.sense(d, headings, clear, self.values)


def _as_condition(c: Any, where: str) -> ConditionSpec:
    if isinstance(c, ConditionSpec):
        return ConditionSpec.make(c.kind, where, **c.values)
    if not isinstance(c, Mapping):
        raise ValueError(f"{where}: expected an object {{\"kind\": ...}}, got {c!r}")
    if "kind" not in c:
        raise ValueError(f"{where}.kind: missing (expected one of {', '.join(KINDS)})")
    values = {k: v for k, v in c.items() if k != "kind"}
    if not isinstance(c["kind"], str):
        raise ValueError(f"{where}.kind: expected one of {', '.join(KINDS)}, got {c['kind']!r}")
    return ConditionSpec.make(c["kind"], where, **values)


_OCCLUSION = ConditionSpec("occlusion")
#: The kinds :meth:`SensorSpec.from_limits` builds.
_LIMITS = ("occlusion", "max_range", "fov")


def _zone_inside(conditions: list[ConditionSpec], where: str) -> None:
    """A detection zone lies inside the field of view and range (a subject detected for
    sure is one the camera can see): ValueError naming ``where`` otherwise."""
    got = {c.kind: c.values for c in conditions}
    zone = got.get("detection_zone")
    if zone is None:
        return
    fov, rng = got.get("fov"), got.get("max_range")
    if fov is not None and fov["degrees"] < 360:
        if zone["degrees"] > fov["degrees"]:
            raise ValueError(f"{where}: the detection zone's {zone['degrees']:g} deg exceed "
                             f"the field of view's {fov['degrees']:g} deg (a subject detected "
                             "for sure is one the camera can see)")
        if zone["mount"] != fov["mount"]:
            raise ValueError(f"{where}: the detection zone's mount {zone['mount']:g} deg "
                             f"differs from the field of view's {fov['mount']:g} deg (one "
                             "camera)")
    if rng is not None and zone["r"] > rng["r"]:
        raise ValueError(f"{where}: the detection zone's {zone['r']:g} m exceed the range "
                         f"{rng['r']:g} m (a subject detected for sure is one the camera can "
                         "see)")


@dataclass(frozen=True)
class SensorSpec:
    """The sensor: the conditions for seeing, in order (default: the paper's, occlusion by
    the map alone). Built checked (ValueError naming the field and value); a vacuous
    condition (a 360° field of view) is dropped; each kind appears at most once.

    Examples
    --------
    >>> s = SensorSpec.from_limits(max_range=3, fov=90)
    >>> s.to_dict()
    {'conditions': [{'kind': 'occlusion'}, {'kind': 'max_range', 'r': 3.0}, \
{'kind': 'fov', 'degrees': 90.0, 'mount': 0.0}]}
    >>> SensorSpec.from_dict(s.to_dict()) == s, s.max_range, s.fov, s.text()
    (True, 3.0, 90.0, 'range 3 m, field of view 90 deg')
    """

    conditions: tuple[ConditionSpec, ...] = (_OCCLUSION,)

    def __post_init__(self) -> None:
        self._check(self.conditions, "sensor.conditions")

    def _check(self, conditions: Any, where: str) -> None:
        if isinstance(conditions, str | bytes | Mapping) or not isinstance(conditions,
                                                                           Iterable):
            raise ValueError(f"{where}: expected a list of conditions, got {conditions!r}")
        out: list[ConditionSpec] = []
        for k, c in enumerate(conditions):
            cond = _as_condition(c, f"{where}[{k}]")
            if any(o.kind == cond.kind for o in out):
                raise ValueError(f"{where}[{k}].kind: {cond.kind} appears twice (a sensor has "
                                 "at most one condition of each kind)")
            out.append(cond)
        _zone_inside(out, where)
        object.__setattr__(self, "conditions",
                           tuple(c for c in out if not c.row.vacuous(c.values)))

    @classmethod
    def from_dict(cls, d: Any, where: str = "sensor") -> SensorSpec:
        """The spec of ``{"conditions": [{"kind": ..., params...}, ...]}`` (ValueError
        naming ``where``, the field and the value)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"{where}: expected an object {{\"conditions\": [...]}}, got "
                             f"{d!r}")
        unknown = sorted(set(d) - {"conditions"})
        if unknown:
            raise ValueError(f"{where}.{unknown[0]}: unknown field (expected conditions)")
        if "conditions" not in d:
            raise ValueError(f"{where}.conditions: missing")
        spec = cls.__new__(cls)
        spec._check(d["conditions"], f"{where}.conditions")
        return spec

    @classmethod
    def from_header(cls, raw: Any, where: str = "sensor") -> SensorSpec:
        """The spec of a log header's ``sensor``: :meth:`to_dict`'s form, or the form of
        earlier versions, ``{"max_range": R, "fov": F, "mount": M}`` (each optional,
        ``null``: no limit). ValueError naming ``where``, the field and the value."""
        if isinstance(raw, Mapping) and "conditions" in raw:
            return cls.from_dict(raw, where)
        if not isinstance(raw, Mapping):
            raise ValueError(f"{where}: expected an object {{\"conditions\": [...]}}, got "
                             f"{type(raw).__name__}")
        legacy = {"max_range": None, "fov": None, "mount": 0.0}
        unknown = sorted(set(raw) - set(legacy))
        if unknown:
            raise ValueError(f"{where}: unknown field {unknown[0]!r} (expected conditions; "
                             "or max_range, fov, mount)")
        for name, v in raw.items():
            if v is None and name != "mount":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{where}.{name}: expected a finite number, got {v!r}")
            legacy[name] = v
        if legacy["fov"] is None:
            legacy["mount"] = 0.0  # a mount without a field of view meant nothing
        try:
            return cls.from_limits(legacy["max_range"], legacy["fov"], legacy["mount"])
        except ValueError as exc:
            raise ValueError(f"{where}.{exc}") from None

    @classmethod
    def from_limits(cls, max_range: float | None = None, fov: float | None = None,
                    mount: float = 0.0, *, occlusion: bool = True) -> SensorSpec:
        """The spec of the loose limits (the command-line flags ``--max-range``, ``--fov``,
        ``--fov-mount``): occlusion, then a range, then a field of view; ``mount`` only
        with ``fov`` (a mount other than 0 without a field of view is a ValueError)."""
        if fov is None and mount is not None and _number(mount, "mount") != 0:
            raise ValueError(f"mount: {mount!r} needs a field of view (fov)")
        conds: list[dict] = [{"kind": "occlusion"}] if occlusion else []
        if max_range is not None:
            conds.append({"kind": "max_range", "r": max_range})
        if fov is not None:
            conds.append({"kind": "fov", "degrees": fov, "mount": mount})
        try:
            return cls(tuple(conds))
        except ValueError as exc:  # "sensor.conditions[1].r: ..." -> "max_range: ..."
            field = str(exc).split(": ", 1)
            name = {"r": "max_range", "degrees": "fov", "mount": "mount"}.get(
                field[0].rsplit(".", 1)[-1], field[0])
            raise ValueError(f"{name}: {field[1]}") from None

    def with_limits(self, max_range: float | None, fov: float | None,
                    mount: float = 0.0) -> SensorSpec:
        """This spec with its range and field of view replaced (:meth:`from_limits`'s
        arguments), its occlusion and every other condition (a detection zone) kept and
        checked against the new limits (ValueError)."""
        new = SensorSpec.from_limits(max_range, fov, mount, occlusion=self.occlusion)
        rest = tuple(c for c in self.conditions if c.kind not in _LIMITS)
        return SensorSpec(new.conditions + rest)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON), read back by :meth:`from_dict`."""
        return {"conditions": [c.to_dict() for c in self.conditions]}

    def get(self, kind: str) -> ConditionSpec | None:
        """The condition of ``kind``, or None."""
        for c in self.conditions:
            if c.kind == kind:
                return c
        return None

    @property
    def occlusion(self) -> bool:
        """Whether the map can hide a robot (a line-of-sight condition)."""
        return self.get("occlusion") is not None

    @property
    def max_range(self) -> float | None:
        """The range limit in metres (None: unlimited)."""
        c = self.get("max_range")
        return None if c is None else c.values["r"]

    @property
    def fov(self) -> float | None:
        """The full field of view in degrees (None: 360°)."""
        c = self.get("fov")
        return None if c is None else c.values["degrees"]

    @property
    def mount(self) -> float:
        """The camera's offset from the heading in degrees (0 without a field of view)."""
        c = self.get("fov")
        return 0.0 if c is None else c.values["mount"]

    @property
    def zone(self) -> tuple[float, float] | None:
        """The guaranteed detection zone ``(degrees, r)``, or None."""
        c = self.get("detection_zone")
        return None if c is None else (c.values["degrees"], c.values["r"])

    @property
    def limited(self) -> bool:
        """Whether the sensor is not the paper's (occlusion alone)."""
        return self.conditions != (_OCCLUSION,)

    def model(self, env):
        """The observation model for ``env``: the conjunction of the conditions'
        separators (:class:`visloc.core.separators.All`)."""
        from visloc.core.separators import All

        return All([c.separator(env) for c in self.conditions])

    def text(self) -> str:
        """The limits in words, e.g. ``range 3 m, field of view 90 deg``
        (``unlimited sensor`` for the paper's)."""
        parts = [c.text() for c in self.conditions if c.kind != "occlusion"]
        if not self.occlusion:
            parts.append("no occlusion")
        return ", ".join(parts) if parts else "unlimited sensor"
