"""The estimator's settings in one value: what :class:`Team` is built with for a map.

``Estimator()`` is visloc's default (fixpoint sweeps with the region and free-space priors);
``Estimator.paper()`` is the paper's method exactly (its sequential Algorithm 2, no prior, no
window), kept for an honest reproduction of Table I. The simulator, ``visloc run``,
``visloc track`` and the sweeps all build their team through :meth:`Estimator.team`, and
record :meth:`Estimator.to_dict` with their results.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from visloc.core.priors import FreeSpace, Prior, Region
from visloc.core.separators import All, FieldOfView, MaxRange, Occlusion, Separator
from visloc.estimate.names import MODES, PRIORS
from visloc.maps.environment import Environment

__all__ = ["Estimator", "PRIORS", "MODES", "ESTIMATOR_NAMES", "named_estimator",
           "estimator_name"]



@dataclass(frozen=True)
class Estimator:
    """Estimator settings.

    mode : ``"fixpoint"`` (default) or ``"paper"`` (the sequential pass of Algorithm 2).
    priors : ``"all"`` (region and free space, the default), ``"region"`` or ``"none"``.
    window : fixed-lag smoothing over the last ``window`` steps (0: off).
    outliers : ``q``, the number of wrong readings per robot and step tolerated (0: the paper;
        fixpoint mode only; docs/faults.md).
    max_range : visibility range in metres (``None``: unlimited, the paper).
    fov : full field of view in degrees (``None``: 360°, the paper); readings become
        ordered (i may see j while j does not see i).
    mount : the cameras' offset from the heading, degrees (``fov`` only).
    history : with ``outliers >= 1``, the history detector of faults (a robot whose readings
        over time contradict its box is made a suspect; docs/faults.md).
    max_sweeps, tol : the fixpoint's stopping rule.
    """

    mode: str = "fixpoint"
    priors: str = "all"
    window: int = 0
    outliers: int = 0
    max_range: float | None = None
    fov: float | None = None
    mount: float = 0.0
    history: bool = True
    max_sweeps: int = 50
    tol: float = 1e-6

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {self.mode!r}")
        if self.priors not in PRIORS:
            raise ValueError(f"priors: expected one of {PRIORS}, got {self.priors!r}")
        for name in ("window", "outliers"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}: expected an integer >= 0, got {v!r}")
        if self.max_range is not None and not (self.max_range > 0
                                               and math.isfinite(self.max_range)):
            raise ValueError(f"max_range: expected a finite range > 0 metres, got "
                             f"{self.max_range!r}")
        if self.fov is not None and not (0 < self.fov <= 360):
            raise ValueError(f"fov: expected a field of view in (0, 360] degrees, got "
                             f"{self.fov!r}")
        if not math.isfinite(self.mount):
            raise ValueError(f"mount: expected a finite angle in degrees, got {self.mount!r}")
        if self.outliers and self.mode == "paper":
            raise ValueError("outliers: the paper's sequential pass does not tolerate wrong "
                             "readings; use mode fixpoint")
        if self.max_sweeps < 1:
            raise ValueError(f"max_sweeps: expected >= 1, got {self.max_sweeps}")

    @classmethod
    def paper(cls, **changes) -> Estimator:
        """The paper's method: sequential pass, no prior, no window."""
        return replace(cls(mode="paper", priors="none"), **changes)

    def to_dict(self) -> dict:
        """The settings as plain data (recorded in run summaries)."""
        return asdict(self)

    def model(self, env: Environment) -> Separator:
        """The observation model: occlusion by the map, and a range limit and a field of
        view if set (one compiled conjunction)."""
        parts: list[Separator] = [Occlusion(env.inner, env.outer)]
        if self.max_range is not None:
            parts.append(MaxRange(self.max_range))
        if self.fov is not None and self.fov < 360:
            parts.append(FieldOfView(math.radians(self.fov) / 2.0, math.radians(self.mount)))
        return All(parts)

    def prior(self, env: Environment) -> Prior | None:
        """The priors: ``Region(bounds)``, and ``FreeSpace`` of the map's closed rings
        (:meth:`~visloc.maps.environment.Environment.free_space_rings`) for ``"all"``."""
        if self.priors == "none":
            return None
        prior: Prior = Region(env.bounds)
        if self.priors == "all":
            rings = env.free_space_rings()
            if rings:
                prior = prior & FreeSpace(rings)
        return prior

    def team(self, env: Environment, boxes, *, distance_error: float = 0.01,
             heading_error: float = math.radians(1.0)):
        """A :class:`~visloc.estimate.team.Team` for ``env`` with these settings."""
        from visloc.estimate.team import Team

        return Team(boxes, model=self.model(env), mode=self.mode,
                    distance_error=distance_error, heading_error=heading_error,
                    max_sweeps=self.max_sweeps, tol=self.tol, prior=self.prior(env),
                    window=self.window, outliers=self.outliers, region=env.bounds,
                    history=self.history)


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


def estimator_name(settings: dict) -> str | None:
    """The name of :data:`ESTIMATOR_NAMES` whose settings are ``settings``
    (:meth:`Estimator.to_dict`), else ``None``. A setting missing from ``settings`` (a
    record written before it existed) counts as its default."""
    for name in ESTIMATOR_NAMES:
        want = named_estimator(name).to_dict()
        if set(settings) <= set(want) and all(settings.get(k, v) == v
                                              for k, v in want.items()):
            return name
    return None
