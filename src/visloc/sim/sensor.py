"""The simulated visibility sensor: a clear line of sight, within range, inside the camera's cone.

The sensor is a :class:`~visloc.core.conditions.SensorSpec` (the estimator's, by default).
Robot i reports seeing robot j iff every condition holds: the segment between them meets no
obstacle (exact; with an ``occlusion`` condition), and, when set, ``|x_j − x_i| <=
max_range`` (decided exactly: floats, and rational arithmetic where the float comparison is
too close to tell), and the bearing of ``x_j − x_i`` lies
within ``θ_i + mount ± fov / 2`` (``θ_i`` robot i's true heading, the direction of its last
move). The bearing test is computed in floats (``atan2`` of the vector in the camera's frame,
within an ulp or two of the exact angle); the estimator's cone is widened (seen) or
narrowed (not seen) by the compass error, so only a bearing within about 1e-15 rad of the
cone's edge with the compass error exactly at its bound could be misjudged. With a limited
field of view readings are ordered: i may see j while j does not see i.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from visloc.core.conditions import SensorSpec

__all__ = ["Sensor"]


@dataclass(frozen=True)
class Sensor:
    """The simulated sensor of ``spec`` (default: the paper's, a clear line of sight)."""

    spec: SensorSpec = field(default_factory=SensorSpec)

    def __post_init__(self) -> None:
        if not isinstance(self.spec, SensorSpec):
            raise ValueError(f"spec: expected a SensorSpec, got {self.spec!r}")

    @property
    def limited(self) -> bool:
        """Whether the sensor is not the paper's (occlusion alone)."""
        return self.spec.limited

    def readings(self, positions: np.ndarray, headings: np.ndarray,
                 clear: np.ndarray) -> np.ndarray:
        """``(n, n)`` bool: ``[i, j]`` robot i sees robot j, from the clear lines of sight
        ``clear`` ``(n, n)``, the positions ``(n, 2)`` and true headings ``(n,)``."""
        spec = self.spec
        seen = np.array(clear, dtype=bool, copy=True)
        if not spec.occlusion:
            seen[:] = True
        if not self.limited:
            return seen
        p = np.asarray(positions, dtype=np.float64)
        d = p[None, :, :] - p[:, None, :]  # d[i, j] = x_j - x_i
        for c in spec.conditions:  # each kind's own exact test (its row of the table)
            if c.kind != "occlusion":
                seen &= c.sense(d, headings, clear)
        np.fill_diagonal(seen, True)
        return seen
