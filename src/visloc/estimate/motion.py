"""The interval motion model: odometry and compass readings to a displacement box.

``x(k) = x(k-1) + d (cos θ, sin θ)`` (paper Algorithm 2, line 2). A measured distance
``d~ = d (1 + ε)``, ``|ε| <= e``, gives ``d ∈ [d~ / (1 + e), d~ / (1 - e)]``; a measured heading
``θ~`` with ``|θ - θ~| <= h`` gives ``θ ∈ [θ~ - h, θ~ + h]``; every bound is rounded outward.
"""

from __future__ import annotations

import math

import numpy as np

from visloc.core.interval import (
    add_down,
    add_up,
    icos,
    idiv,
    imul,
    interval,
    isin,
    sub_down,
    sub_up,
)

__all__ = ["MotionModel", "check_vector"]


def check_vector(name: str, value, n: int) -> np.ndarray:
    """``value`` as a finite float array ``(n,)`` (a scalar is repeated), else ``ValueError``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers, got {value!r}") from None
    if arr.shape == ():
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},) (one value per robot), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got {arr.tolist()}")
    return arr


class MotionModel:
    """Bounded odometry and compass errors: ``distance_error`` ``e`` (relative, default 1 %)
    and ``heading_error`` ``h`` (radians, default 1°)."""

    def __init__(self, distance_error: float = 0.01, heading_error: float = math.radians(1.0)):
        if not 0 <= distance_error < 1:
            raise ValueError(f"distance_error: expected 0 <= e < 1, got {distance_error}")
        if not 0 <= heading_error < math.pi:
            raise ValueError(f"heading_error: expected 0 <= h < pi radians, got {heading_error}")
        self.distance_error = float(distance_error)
        self.heading_error = float(heading_error)

    def headings(self, headings: np.ndarray) -> np.ndarray:
        """The heading intervals ``[θ~ - h, θ~ + h]`` ``(n, 2)``, outward-rounded."""
        h = self.heading_error
        return np.stack([sub_down(headings, h), add_up(headings, h)], axis=-1)

    def displacement(self, distances: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """The displacement boxes ``[d] (cos [θ], sin [θ])`` ``(n, 2, 2)`` of one step."""
        if np.any(distances < 0):
            raise ValueError("distances: measured distances must be >= 0")
        e = self.distance_error
        one_plus = interval(add_down(1.0, e), add_up(1.0, e))
        one_minus = interval(sub_down(1.0, e), sub_up(1.0, e))
        dist = np.stack([idiv(interval(distances), one_plus)[..., 0],
                         idiv(interval(distances), one_minus)[..., 1]], axis=-1)
        theta = self.headings(headings)
        return np.stack([imul(dist, icos(theta)), imul(dist, isin(theta))], axis=-2)
