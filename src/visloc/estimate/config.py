"""The estimator's settings in one value: what :class:`Team` is built with for a map.

``Estimator()`` is visloc's default (fixpoint sweeps with the region and free-space priors);
``Estimator.paper()`` is the paper's method exactly (its sequential Algorithm 2, no prior, no
window), kept for an honest reproduction of Table I. The simulator, ``visloc run``,
``visloc track`` and the sweeps all build their team through :meth:`Estimator.team`, and
record :meth:`Estimator.to_dict` with their results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from visloc.core.conditions import SensorSpec
from visloc.core.priors import FreeSpace, Prior, Region
from visloc.core.separators import Separator
from visloc.estimate.names import MODES, PRIORS, mode_name
from visloc.maps.environment import Environment

__all__ = ["Estimator", "PRIORS", "MODES", "ESTIMATOR_NAMES", "named_estimator",
           "estimator_name", "settings_sensor"]

#: The point estimators: none (boxes only) or particles confined to the boxes.
POINTS = (None, "particles")


@dataclass(frozen=True)
class Estimator:
    """Estimator settings.

    mode : ``"sweeps"`` (default: sweeps over all pairs to a fixpoint) or ``"paper"`` (the
        sequential pass of Algorithm 2); ``"fixpoint"``, the former name of ``"sweeps"``, is
        accepted and stored as ``"sweeps"``.
    priors : ``"all"`` (region and free space, the default), ``"region"`` or ``"none"``.
    window : fixed-lag smoothing over the last ``window`` steps (0: off).
    outliers : ``q``, the number of wrong pair results per robot and step tolerated (a pair
        whose two readings are both wrong counts once; 0: the paper; sweeps mode only;
        docs/faults.md).
    sensor : the conditions for seeing (:class:`~visloc.core.conditions.SensorSpec`;
        default: occlusion by the map alone, the paper), e.g.
        ``SensorSpec.from_limits(max_range=3, fov=90)``: a range limit in metres and a
        field of view in degrees (then readings are ordered: i may see j while j does not
        see i). ``max_range``, ``fov``, ``mount`` read its limits.
    history : with ``outliers >= 1``, the history detector of faults (a robot whose readings
        over time contradict its box is made a suspect; docs/faults.md).
    max_sweeps, tol : the fixpoint's stopping rule.
    point : ``"particles"`` for a point estimate and covariance inside the boxes
        (:meth:`point_estimator`, :mod:`visloc.estimate.particles`); ``None``: boxes only.
    particles : particles per robot of the point estimator.
    """

    mode: str = "sweeps"
    priors: str = "all"
    window: int = 0
    outliers: int = 0
    sensor: SensorSpec = field(default_factory=SensorSpec)
    history: bool = True
    max_sweeps: int = 50
    tol: float = 1e-6
    point: str | None = None
    particles: int = 500

    def __post_init__(self) -> None:
        if self.point not in POINTS:
            raise ValueError(f"point: expected one of {POINTS}, got {self.point!r}")
        if not isinstance(self.particles, (int, np.integer)) or self.particles < 1:
            raise ValueError(f"particles: expected an integer >= 1, got {self.particles!r}")
        object.__setattr__(self, "mode", mode_name(self.mode))
        if self.priors not in PRIORS:
            raise ValueError(f"priors: expected one of {PRIORS}, got {self.priors!r}")
        for name in ("window", "outliers"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}: expected an integer >= 0, got {v!r}")
        if not isinstance(self.sensor, SensorSpec):
            raise ValueError(f"sensor: expected a SensorSpec, got {self.sensor!r}")
        if self.outliers and self.mode == "paper":
            raise ValueError("outliers: the paper's sequential pass does not tolerate wrong "
                             "readings; use mode sweeps")
        if self.max_sweeps < 1:
            raise ValueError(f"max_sweeps: expected >= 1, got {self.max_sweeps}")

    @classmethod
    def paper(cls, **changes) -> Estimator:
        """The paper's method: sequential pass, no prior, no window."""
        return replace(cls(mode="paper", priors="none"), **changes)

    @property
    def max_range(self) -> float | None:
        """The sensor's range limit in metres (None: unlimited)."""
        return self.sensor.max_range

    @property
    def fov(self) -> float | None:
        """The sensor's full field of view in degrees (None: 360°)."""
        return self.sensor.fov

    @property
    def mount(self) -> float:
        """The cameras' offset from the heading in degrees (0 without a field of view)."""
        return self.sensor.mount

    def to_dict(self) -> dict:
        """The settings as plain data (recorded in run summaries; ``sensor`` as
        :meth:`SensorSpec.to_dict`)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["sensor"] = self.sensor.to_dict()
        return out

    def model(self, env: Environment) -> Separator:
        """The observation model: the sensor's conditions for ``env`` (one compiled
        conjunction of the built-ins)."""
        return self.sensor.model(env)

    def prior(self, env: Environment) -> Prior | None:
        """The priors: ``Region(bounds)``, and ``FreeSpace`` of the map's solid polygons
        (:meth:`~visloc.maps.environment.Environment.free_space_polygons`) for ``"all"``."""
        if self.priors == "none":
            return None
        prior: Prior = Region(env.bounds)
        if self.priors == "all":
            polygons, disjoint = env.free_space_polygons()
            if polygons:
                prior = prior & FreeSpace(polygons, disjoint=disjoint)
        return prior

    def team(self, env: Environment, boxes, *, distance_error: float = 0.01,
             heading_error: float = math.radians(1.0), distance_absolute_error: float = 0.0,
             landmarks=None, displacement_error: float = 0.0, horizons=()):
        """A :class:`~visloc.estimate.team.Team` for ``env`` with these settings (the motion
        bounds ``e``, ``h``, ``a``, ``b``: :class:`~visloc.estimate.motion.MotionModel`;
        ``landmarks`` ``(m, 2, 2)``: fixed subjects after the robots, ``Team``'s;
        ``horizons``: :class:`~visloc.estimate.horizons.Horizon` bounds, ``Team``'s)."""
        from visloc.estimate.team import Team

        return Team(boxes, model=self.model(env), mode=self.mode,
                    distance_error=distance_error, heading_error=heading_error,
                    distance_absolute_error=distance_absolute_error,
                    displacement_error=displacement_error, max_sweeps=self.max_sweeps,
                    tol=self.tol, prior=self.prior(env),
                    window=self.window, outliers=self.outliers, region=env.bounds,
                    history=self.history, landmarks=landmarks, horizons=horizons)

    def point_estimator(self, env: Environment, boxes, *, seed: int | None = 0,
                        distance_error: float = 0.01, heading_error: float = math.radians(1.0),
                        confine: bool = True):
        """The :class:`~visloc.estimate.particles.PointEstimator` of these settings, started
        in ``boxes`` (``None`` when ``point`` is ``None`` and ``confine``)."""
        if self.point is None and confine:
            return None
        from visloc.estimate.particles import PointEstimator

        return PointEstimator(boxes, env.obstacle_edges, particles=self.particles,
                              distance_error=distance_error, heading_error=heading_error,
                              max_range=self.max_range, fov=self.fov, mount=self.mount,
                              zone=self.sensor.zone,
                              seed=seed, confine=confine)


#: Named estimators of the experiment harness (sweeps, ``visloc table``): ``"paper"`` the
#: paper's method, ``"default"`` visloc's default, ``"fixpoint"`` visloc 0.1's estimator
#: (fixpoint sweeps, no prior).
ESTIMATOR_NAMES = ("paper", "default", "fixpoint")


def named_estimator(name: str) -> Estimator:
    """The estimator of a name of :data:`ESTIMATOR_NAMES`."""
    if name == "paper":
        return Estimator.paper()
    if name == "default":
        return Estimator()
    if name == "fixpoint":
        return Estimator(priors="none")
    raise ValueError(f"estimator: expected one of {ESTIMATOR_NAMES}, got {name!r}")


#: The sensor's settings as records written before :class:`SensorSpec` spelled them.
LEGACY_SENSOR_FIELDS = ("max_range", "fov", "mount")


def settings_sensor(settings: dict) -> SensorSpec:
    """The sensor of recorded settings (:meth:`Estimator.to_dict`): their ``sensor``, or,
    in a record of an earlier version, its ``max_range`` / ``fov`` / ``mount`` (a mount
    without a field of view meant nothing; none of them: the paper's sensor). ValueError
    naming the field for bad values."""
    if settings.get("sensor") is not None:
        return SensorSpec.from_dict(settings["sensor"])
    fov = settings.get("fov")
    return SensorSpec.from_limits(settings.get("max_range"), fov,
                                  settings.get("mount", 0.0) if fov is not None else 0.0)


def estimator_name(settings: dict, *, ignore_sensor: bool = False) -> str | None:
    """The name of :data:`ESTIMATOR_NAMES` whose settings are ``settings``
    (:meth:`Estimator.to_dict`, or a record of an earlier version), else ``None``. A
    setting missing from ``settings`` (a record written before it existed) counts as its
    default. ``ignore_sensor``: the sensor aside (the sweeps name an estimator and give
    the sensor beside it)."""
    if not ignore_sensor:  # in its normal form
        try:
            sensor = settings_sensor(settings).to_dict()
        except ValueError:
            return None
        settings = {**settings, "sensor": sensor}
    settings = {k: v for k, v in settings.items() if k not in LEGACY_SENSOR_FIELDS}
    if "mode" in settings:  # a record of an earlier version may name a mode by a former name
        try:
            settings["mode"] = mode_name(settings["mode"])
        except ValueError:
            return None
    if ignore_sensor:
        settings.pop("sensor", None)
    for name in ESTIMATOR_NAMES:
        want = named_estimator(name).to_dict()
        if ignore_sensor:
            want.pop("sensor")
        if set(settings) <= set(want) and all(settings.get(k, v) == v
                                              for k, v in want.items()):
            return name
    return None
