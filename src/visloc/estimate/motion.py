"""The interval motion model: odometry and compass readings to a displacement box.

``x(k) = x(k-1) + d (cos θ, sin θ)`` (paper Algorithm 2, line 2). A measured distance
``d~ = d (1 + ε)``, ``|ε| <= e``, gives ``d ∈ [d~ / (1 + e), d~ / (1 - e)]``; a measured heading
``θ~`` with ``|θ - θ~| <= h`` gives ``θ ∈ [θ~ - h, θ~ + h]``; every bound is rounded outward.

An absolute part ``a`` (metres, default 0: the paper's model) adds a creep the relative part
cannot express (a robot commanded to stand still moves): ``d = d~ / (1 + ε) + η``, ``|η| <= a``,
gives ``d ∈ [max(0, d~ / (1 + e) - a), d~ / (1 - e) + a]``. It covers the bound
``|d - d~| <= a + e' d~`` of DESIGN section 10 with ``e = e' / (1 - e')`` (``e' < 1/2``): then
``d~ / (1 + e) = d~ (1 - e')`` and ``d~ / (1 - e) >= d~ (1 + e')``.

A heading may also be read as an interval ``[lo, hi]`` (``(n, 2)`` instead of ``(n,)``): the
chord of a step during which the robot turned has its direction in the hull of the headings
read at its start and end (DESIGN section 10, "Turning within a step"), so ``θ ∈ [lo - h,
hi + h]``; ``[θ~, θ~]`` gives the very bounds of the number ``θ~``.

A direction-free part ``b`` (``displacement_error``, metres per step per axis, default 0: the
paper's model) covers a displacement that is not along the heading at all: the true
displacement is ``Δ = d (cos θ, sin θ) + ν``, ``|ν_x|, |ν_y| <= b``, so ``Δ ∈ [d] (cos [θ],
sin [θ]) + [-b, b]²`` (e.g. a tracked point off the wheels' axis, which moves sideways when
the robot turns in place, or the position noise of the truth the bounds were measured with).
``b = 0`` leaves every box bit for bit as without it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visloc.core.compiled import rounding as _r
from visloc.core.compiled.rounding import JIT, rounds_to_nearest

__all__ = ["MotionModel", "check_vector", "check_headings", "warm_up"]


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


def check_headings(value, n: int, name: str = "headings") -> np.ndarray:
    """Measured headings: ``(n,)`` numbers (:func:`check_vector`) or ``(n, 2)`` finite
    intervals ``[lo, hi]``, ``lo <= hi``, else ``ValueError`` naming ``name``."""
    arr = np.asarray(value, dtype=np.float64) if np.ndim(value) == 2 else None
    if arr is None:
        return check_vector(name, value, n)
    if arr.shape != (n, 2):
        raise ValueError(f"{name}: expected shape ({n},) or ({n}, 2) (one heading or "
                         f"interval [lo, hi] per robot), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite, got {arr.tolist()}")
    if not np.all(arr[:, 0] <= arr[:, 1]):
        i = int(np.argmax(arr[:, 0] > arr[:, 1]))
        raise ValueError(f"{name}[{i}]: expected an interval [lo, hi] with lo <= hi, got "
                         f"{arr[i].tolist()}")
    return arr


class MotionModel:
    """Bounded odometry and compass errors: ``distance_error`` ``e`` (relative, default 1 %),
    ``heading_error`` ``h`` (radians, default 1°), ``distance_absolute_error`` ``a``
    (metres per step, default 0) and ``displacement_error`` ``b`` (metres per step and axis,
    direction-free, default 0).

    Examples
    --------
    A step of 1 m at heading 0 with 1 % and 1° bounds:

    >>> m = MotionModel(distance_error=0.01, heading_error=math.radians(1.0))
    >>> m.distances([1.0])  # [d / (1 + e), d / (1 - e)]
    array([[0.99009901, 1.01010101]])
    >>> m.displacement(np.array([1.0]), np.array([0.0]))  # [d] (cos [θ], sin [θ])
    array([[[ 0.98994821,  1.01010101],
            [-0.01762869,  0.01762869]]])
    """

    def __init__(self, distance_error: float = 0.01, heading_error: float = math.radians(1.0),
                 distance_absolute_error: float = 0.0, displacement_error: float = 0.0):
        if not 0 <= distance_error < 1:
            raise ValueError(f"distance_error: expected 0 <= e < 1, got {distance_error}")
        if not 0 <= heading_error < math.pi:
            raise ValueError(f"heading_error: expected 0 <= h < pi radians, got {heading_error}")
        if not (0 <= distance_absolute_error and math.isfinite(distance_absolute_error)):
            raise ValueError(f"distance_absolute_error: expected a finite a >= 0 metres, got "
                             f"{distance_absolute_error}")
        if not (0 <= displacement_error and math.isfinite(displacement_error)):
            raise ValueError(f"displacement_error: expected a finite b >= 0 metres, got "
                             f"{displacement_error}")
        self.distance_error = float(distance_error)
        self.heading_error = float(heading_error)
        self.distance_absolute_error = float(distance_absolute_error)
        self.displacement_error = float(displacement_error)

    def headings(self, headings: np.ndarray) -> np.ndarray:
        """The heading intervals ``[θ~ - h, θ~ + h]`` ``(n, 2)`` of headings ``(n,)``, or
        ``[lo - h, hi + h]`` of heading intervals ``(n, 2)``, outward-rounded."""
        th = np.asarray(headings, dtype=np.float64)
        if th.ndim == 2:
            return _heading_hulls(np.ascontiguousarray(th), self.heading_error,
                                  rounds_to_nearest())
        return _headings(th.reshape(-1), self.heading_error,
                         rounds_to_nearest()).reshape(th.shape + (2,))

    def distances(self, distances: np.ndarray) -> np.ndarray:
        """The path-length intervals ``[max(0, d~ / (1 + e) - a), d~ / (1 - e) + a]`` ``(n, 2)``
        of measured steps ``d~ >= 0``, outward-rounded."""
        d = np.ascontiguousarray(distances, dtype=np.float64)
        if np.any(d < 0):
            raise ValueError("distances: measured distances must be >= 0")
        return _distances(d.reshape(-1), self.distance_error, self.distance_absolute_error,
                          rounds_to_nearest()).reshape(d.shape + (2,))

    def displacement(self, distances: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """The displacement boxes ``[d] (cos [θ], sin [θ]) + [-b, b]²`` ``(n, 2, 2)`` of one
        step; ``headings`` ``(n,)`` (``[θ] = [θ~ - h, θ~ + h]``) or ``(n, 2)`` intervals
        (``[θ] = [lo - h, hi + h]``)."""
        d = np.ascontiguousarray(distances, dtype=np.float64)
        if np.any(d < 0):
            raise ValueError("distances: measured distances must be >= 0")
        th = np.ascontiguousarray(headings, dtype=np.float64)
        if th.ndim == 2:
            return _displacement_hulls(d, th, self.distance_error,
                                       self.distance_absolute_error, self.heading_error,
                                       self.displacement_error, rounds_to_nearest())
        return _displacement(d, th, self.distance_error, self.distance_absolute_error,
                             self.heading_error, self.displacement_error, rounds_to_nearest())

    def excess(self, distances: np.ndarray, headings: np.ndarray,
               displacements: np.ndarray) -> np.ndarray:
        """How far each displacement ``(..., 2)`` lies outside its box :meth:`displacement`
        (measured ``distances`` ``(...)``, ``headings`` ``(...)`` or ``(..., 2)``): the
        L-infinity distance ``max over axes of max(lo - Δ, Δ - hi, 0)`` (0 inside; NaN where
        ``Δ`` is NaN). Not rounded (a measurement): the smallest ``displacement_error`` for
        which the grown box holds ``Δ`` is this distance plus the model's own ``b``, within
        rounding."""
        d = np.asarray(distances, dtype=np.float64)
        th = np.asarray(headings, dtype=np.float64)
        flat = th.reshape(-1, 2) if th.ndim == d.ndim + 1 else th.reshape(-1)
        box = self.displacement(d.reshape(-1), flat).reshape(d.shape + (2, 2))
        delta = np.asarray(displacements, dtype=np.float64)
        out = np.maximum(np.maximum(box[..., 0] - delta, delta - box[..., 1]), 0.0)
        return out.max(axis=-1)  # NaN propagates


_warm = False


def warm_up() -> None:
    """Compile (or load) the motion kernels now, not inside the first timed step."""
    global _warm
    if not _warm:
        MotionModel().displacement(np.zeros(1), np.zeros(1))
        MotionModel().displacement(np.zeros(1), np.zeros((1, 2)))
        MotionModel().headings(np.zeros(1))
        MotionModel().headings(np.zeros((1, 2)))
        MotionModel().distances(np.zeros(1))
        _warm = True


@njit(**JIT)
def _heading(th, h, nearest):
    """``[θ~ - h, θ~ + h]``, outward-rounded."""
    return _r.add_dn(th, -h, nearest), _r.add_up(th, h, nearest)


@njit(**JIT)
def _headings(th, h, nearest):
    out = np.empty((th.shape[0], 2))
    for i in range(th.shape[0]):
        out[i, 0], out[i, 1] = _heading(th[i], h, nearest)
    return out


@njit(**JIT)
def _distance(d, e, a, nearest):
    """``[max(0, d~ / (1 + e) - a), d~ / (1 - e) + a]``, outward-rounded."""
    plo, phi = _r.add_dn(1.0, e, nearest), _r.add_up(1.0, e, nearest)
    mlo, mhi = _r.add_dn(1.0, -e, nearest), _r.add_up(1.0, -e, nearest)
    dlo = _r.div_lo_hi(d, d, plo, phi)[0]
    dhi = _r.div_lo_hi(d, d, mlo, mhi)[1]
    if a > 0.0:  # a = 0 leaves the relative model's bounds untouched, bit for bit
        dlo = max(0.0, _r.add_dn(dlo, -a, nearest))
        dhi = _r.add_up(dhi, a, nearest)
    return dlo, dhi


@njit(**JIT)
def _distances(d, e, a, nearest):
    out = np.empty((d.shape[0], 2))
    for i in range(d.shape[0]):
        out[i, 0], out[i, 1] = _distance(d[i], e, a, nearest)
    return out


@njit(**JIT)
def _polar(dlo, dhi, tlo, thi, b, nearest, out):
    """``out`` ``(2, 2)`` := ``[dlo, dhi] (cos, sin)([tlo, thi]) + [-b, b]²``, outward-rounded
    (``b = 0``: the box without the direction-free part, bit for bit)."""
    clo, chi = _r.cos_lo_hi(tlo, thi)
    slo, shi = _r.sin_lo_hi(tlo, thi)
    out[0, 0], out[0, 1] = _r.mul_lo_hi(dlo, dhi, clo, chi)
    out[1, 0], out[1, 1] = _r.mul_lo_hi(dlo, dhi, slo, shi)
    if b > 0.0:
        for c in range(2):
            out[c, 0] = _r.add_dn(out[c, 0], -b, nearest)
            out[c, 1] = _r.add_up(out[c, 1], b, nearest)


@njit(**JIT)
def _displacement(d, th, e, a, h, b, nearest):
    """``[d] (cos [θ], sin [θ]) + [-b, b]²`` per robot: ``[d]`` of :func:`_distance`,
    ``[θ] = [θ~ - h, θ~ + h]``, every bound outward-rounded."""
    out = np.empty((d.shape[0], 2, 2))
    for i in range(d.shape[0]):
        dlo, dhi = _distance(d[i], e, a, nearest)
        tlo, thi = _heading(th[i], h, nearest)
        _polar(dlo, dhi, tlo, thi, b, nearest, out[i])
    return out


@njit(**JIT)
def _heading_hull(lo, hi, h, nearest):
    """``[lo - h, hi + h]``, outward-rounded (``lo = hi = θ~``: :func:`_heading`'s bounds)."""
    return _r.add_dn(lo, -h, nearest), _r.add_up(hi, h, nearest)


@njit(**JIT)
def _heading_hulls(th, h, nearest):
    out = np.empty((th.shape[0], 2))
    for i in range(th.shape[0]):
        out[i, 0], out[i, 1] = _heading_hull(th[i, 0], th[i, 1], h, nearest)
    return out


@njit(**JIT)
def _displacement_hulls(d, th, e, a, h, b, nearest):
    """:func:`_displacement` with heading intervals ``th`` ``(n, 2)``: ``[θ] = [lo - h,
    hi + h]`` (DESIGN section 10: the chord's direction is in the hull of the step's
    headings)."""
    out = np.empty((d.shape[0], 2, 2))
    for i in range(d.shape[0]):
        dlo, dhi = _distance(d[i], e, a, nearest)
        tlo, thi = _heading_hull(th[i, 0], th[i, 1], h, nearest)
        _polar(dlo, dhi, tlo, thi, b, nearest, out[i])
    return out

