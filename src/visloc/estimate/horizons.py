"""Horizons: a robot's box bounded by its box ``H`` steps ago plus the move of those steps.

The motion model's absolute bounds ``a`` and ``b`` hold for one step. Much of what they cover
does not accumulate: a tracked point off the wheels' axis swings back when the robot turns
back, motion-capture noise is the same size whatever the step. Charged at every step of a
log whose steps are short (a step at every reading time), they widen the boxes by far more
than the robot can have drifted. A **horizon** states bounds for the chord of ``H``
consecutive steps instead (DESIGN section 10): with ``D~`` the commanded path of the ``H``
steps and ``[lo, hi]`` the hull of their heading intervals (:func:`window_hull`),

    x_k - x_{k-H}  ∈  [max(0, D~ / (1 + e_H) - a_H), D~ / (1 - e_H) + a_H]
                      (cos, sin)([lo - h, hi + h]) + [-b_H, b_H]²

(the motion model's box of one step of length ``D~``,
:meth:`~visloc.estimate.motion.MotionModel.displacement`, with the horizon's ``e_H``, ``a_H``,
``b_H`` and the step's ``h``: it holds the sum of moves whose total length is in the interval
and whose headings are in the hull, and calibration measures it on the chords themselves).
So ``x_k ∈ X_{k-H} + box``, where ``X_{k-H}`` is the robot's box after the update of step
``k - H``; the prediction of step ``k`` is intersected with it. Both bounds hold, so the
intersection holds the truth; an empty one contradicts the assumptions and is reported (an
``"inconsistent"`` event, cause ``"horizon"``). A robot re-initialised or flagged forgets
its boxes before that step.

Examples
--------
A robot standing still (``d~ = 0``) at the origin, with per-step bounds ``a = 1 cm``: after
10 steps the per-step chain has grown its box by 10 cm on each side; a 4-step horizon with
``a_H = 1 cm`` caps the growth at 1 cm over any 4 steps (``X_10 ⊆ X_6 + 1 cm ⊆ X_2 + 2 cm``,
and ``X_2`` is 2 cm):

>>> import numpy as np
>>> from visloc.estimate.team import Team
>>> free = Team(np.array([[[0.0, 0.0], [0.0, 0.0]]]), model=None, inner=np.zeros((0, 4)),
...             outer=np.zeros((0, 4)), distance_absolute_error=0.01)
>>> capped = Team(np.array([[[0.0, 0.0], [0.0, 0.0]]]), model=None, inner=np.zeros((0, 4)),
...               outer=np.zeros((0, 4)), distance_absolute_error=0.01,
...               horizons=[Horizon(steps=4, distance_error=0.0,
...                                 distance_absolute_error=0.01)])
>>> for _ in range(10):
...     _ = free.predict([0.0], [0.0]), capped.predict([0.0], [0.0])
>>> round(float(free.boxes[0, 0, 1]), 6), round(float(capped.boxes[0, 0, 1]), 6)
(0.1, 0.04)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from visloc.core.compiled import rounding as _r
from visloc.core.compiled.rounding import JIT, rounds_to_nearest
from visloc.core.interval import down, up
from visloc.estimate.motion import MotionModel, _distance, _heading_hull, _polar

__all__ = ["Horizon", "HorizonMemory", "horizons_from_data", "window_hull", "windows",
           "warm_up"]

#: math.tau is the float nearest 2π: the true 2π lies in [down(tau), up(tau)]
_TAU_NEAR, _TAU_LO, _TAU_HI = math.tau, float(down(math.tau)), float(up(math.tau))


@dataclass(frozen=True)
class Horizon:
    """Bounds on the chord of ``steps`` consecutive steps (module docstring): relative and
    absolute path bounds ``distance_error`` ``e_H``, ``distance_absolute_error`` ``a_H``
    (metres per ``steps`` steps) and the direction-free ``displacement_error`` ``b_H``
    (metres per axis). The heading bound is the motion model's ``h``.

    Examples
    --------
    >>> hz = Horizon(steps=16, distance_error=0.05, distance_absolute_error=0.04)
    >>> hz.to_dict()["steps"], hz.to_dict()["distance_absolute_error"]
    (16, 0.04)
    >>> Horizon(steps=1)
    Traceback (most recent call last):
    ...
    ValueError: steps: expected a whole number of steps >= 2, got 1
    """

    steps: int
    distance_error: float = 0.0
    distance_absolute_error: float = 0.0
    displacement_error: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.steps, bool) or not isinstance(self.steps, int | np.integer) \
                or self.steps < 2:
            raise ValueError(f"steps: expected a whole number of steps >= 2, got "
                             f"{self.steps!r}")
        for name in ("distance_error", "distance_absolute_error", "displacement_error"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        if not self.distance_error < 1:
            raise ValueError(f"distance_error: expected 0 <= e < 1, got {self.distance_error!r}")

    def to_dict(self) -> dict:
        return {k: (int(v) if k == "steps" else float(v)) for k, v in asdict(self).items()}


def horizons_from_data(items, where: str = "horizons") -> tuple[Horizon, ...]:
    """Horizons from plain data: a list of objects with the fields of :class:`Horizon`
    (``steps`` required, distinct). ``ValueError`` naming ``where[i].field``."""
    if not isinstance(items, list | tuple):
        raise ValueError(f"{where}: expected a list of objects {{\"steps\": H, "
                         f"\"distance_error\": e, \"distance_absolute_error\": a, "
                         f"\"displacement_error\": b}}, got {items!r}"[:300])
    out, seen = [], set()
    fields = set(Horizon.__dataclass_fields__)
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ValueError(f"{where}[{i}]: expected an object, got {item!r}"[:300])
        unknown = sorted(set(item) - fields)
        if unknown:
            raise ValueError(f"{where}[{i}].{unknown[0]}: unknown field (a horizon has "
                             f"{', '.join(Horizon.__dataclass_fields__)})")
        if "steps" not in item:
            raise ValueError(f"{where}[{i}].steps: missing")
        try:
            h = Horizon(**item)
        except ValueError as exc:
            raise ValueError(f"{where}[{i}].{exc}") from None
        if h.steps in seen:
            raise ValueError(f"{where}[{i}].steps: {h.steps} given twice")
        seen.add(h.steps)
        out.append(h)
    return tuple(sorted(out, key=lambda h: h.steps))


def window_hull(headings: np.ndarray) -> np.ndarray:
    """The hull ``(n, 2)`` of ``H`` steps' heading intervals ``(H, n, 2)`` as directions:
    each interval shifted by the multiple of 2π that brings it nearest the last one, the
    shift bounded outward (``2π`` is not a float). It holds every direction of every
    interval (modulo 2π), which is what a horizon's box needs (it bounds each axis of a sum
    of moves with those directions)."""
    iv = np.ascontiguousarray(headings, dtype=np.float64)
    return windows(np.zeros(iv.shape[:2]), iv, len(iv))[1][0]


def windows(distances: np.ndarray, headings: np.ndarray, steps: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Every window of ``steps`` consecutive steps of a run (``distances`` ``(K, n)``,
    ``headings`` ``(K, n, 2)`` intervals): its commanded path ``(K - H + 1, n)`` (a plain
    sum, not rounded: a measurement) and its heading hull ``(K - H + 1, n, 2)``
    (:func:`window_hull`); window ``j`` holds steps ``j + 1 .. j + H``, so its chord is
    ``x_{j + H} - x_j``. What calibration and ``visloc check-log`` test a horizon on."""
    d = np.ascontiguousarray(distances, dtype=np.float64)
    iv = np.ascontiguousarray(headings, dtype=np.float64)
    if not 1 <= steps <= len(d):
        raise ValueError(f"steps: expected 1 <= H <= {len(d)} (the steps), got {steps!r}")
    return _windows(d, iv, int(steps), rounds_to_nearest())


@njit(**JIT)
def _turn(head, first, H, L, i, nearest):
    """The hull of ``head[(first + t) % L, i]``, ``t < H``: each interval shifted by the
    whole turns ``m`` that bring it nearest the last one, ``m 2π`` bounded outward."""
    ref = head[(first + H - 1) % L, i, 0]
    lo, hi = math.inf, -math.inf
    for t in range(H):
        r = (first + t) % L
        m = math.floor((head[r, i, 0] - ref) / _TAU_NEAR + 0.5)
        slo, shi = _r.mul_lo_hi(m, m, _TAU_LO, _TAU_HI)
        lo = min(lo, _r.add_dn(head[r, i, 0], -shi, nearest))
        hi = max(hi, _r.add_up(head[r, i, 1], -slo, nearest))
    return lo, hi


@njit(**JIT)
def _windows(dist, head, H, nearest):
    K, n = dist.shape
    total = np.empty((K - H + 1, n))
    hull = np.empty((K - H + 1, n, 2))
    for j in range(K - H + 1):
        for i in range(n):
            s = 0.0
            for t in range(j, j + H):
                s += dist[t, i]
            total[j, i] = s
            hull[j, i, 0], hull[j, i, 1] = _turn(head, j, H, K, i, nearest)
    return total, hull


@njit(**JIT)
def _bound(out, dead, past, dist, head, k, steps, e, a, b, h, valid_from, nearest):
    """:meth:`HorizonMemory.predict`'s bounds, in place on ``out`` ``(n, 2, 2)``: for each
    horizon ``H`` (ascending) and robot, ``out ∩= past[k - H] + box`` with ``box`` the motion
    model's box of the window's path (its float sum bounded at both ends by ``H`` ulps) and
    heading hull; an empty intersection sets ``dead`` and leaves ``out`` as it was."""
    L = dist.shape[0]
    n = out.shape[0]
    box = np.empty((2, 2))
    cut = np.empty((2, 2))
    for q in range(steps.shape[0]):
        H = steps[q]
        if k - H < 0:
            break
        p = (k - H) % (L + 1)
        first = (k - H) % L  # the motion of step k - H + 1
        for i in range(n):
            if dead[i] or valid_from[i] > k - H:
                continue
            total = 0.0
            for t in range(H):
                total += dist[(first + t) % L, i]
            slack = H * 2.220446049250313e-16
            plo = max(0.0, _r.next_dn(total * (1.0 - slack)))
            phi = _r.next_up(total * (1.0 + slack))
            dlo = _distance(plo, e[q], a[q], nearest)[0]
            dhi = _distance(phi, e[q], a[q], nearest)[1]
            tlo, thi = _turn(head, first, H, L, i, nearest)
            tlo, thi = _heading_hull(tlo, thi, h, nearest)
            _polar(dlo, dhi, tlo, thi, b[q], nearest, box)
            empty = False
            for c in range(2):
                cut[c, 0] = max(out[i, c, 0], _r.add_dn(past[p, i, c, 0], box[c, 0], nearest))
                cut[c, 1] = min(out[i, c, 1], _r.add_up(past[p, i, c, 1], box[c, 1], nearest))
                empty = empty or not cut[c, 0] <= cut[c, 1]
            if empty:
                dead[i] = True
            else:
                out[i] = cut


class HorizonMemory:
    """The robots' boxes after each update and their motion, over the longest horizon, and
    the bound of each horizon on a prediction (module docstring)."""

    def __init__(self, horizons: Sequence[Horizon], heading_error: float, n: int) -> None:
        self.horizons = tuple(sorted(horizons, key=lambda h: h.steps))
        if not self.horizons:
            raise ValueError("horizons: expected at least one")
        MotionModel(0.0, heading_error)  # checks h
        self.heading_error = float(heading_error)
        self._steps = np.array([h.steps for h in self.horizons], dtype=np.int64)
        self._e, self._a, self._b = (np.array([getattr(h, f) for h in self.horizons])
                                     for f in ("distance_error", "distance_absolute_error",
                                               "displacement_error"))
        longest = self.horizons[-1].steps
        self._boxes = np.full((longest + 1, n, 2, 2), np.nan)  # box after step j: j % (L + 1)
        self._dist = np.zeros((longest, n))  # motion of step j: (j - 1) % L
        self._head = np.zeros((longest, n, 2))
        self._valid_from = np.zeros(n, dtype=np.int64)
        self.step = 0  # the last step predicted

    def forget(self, robot: int, step: int) -> None:
        """``robot``'s boxes before ``step`` may be wrong (re-initialised, flagged)."""
        self._valid_from[robot] = max(self._valid_from[robot], step)

    def predict(self, previous: np.ndarray, predicted: np.ndarray, distances: np.ndarray,
                headings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step ``k = self.step + 1``: ``previous`` ``(n, 2, 2)`` the boxes after step
        ``k - 1``'s update, ``predicted`` the motion model's prediction of step ``k``,
        ``distances`` ``(n,)`` and ``headings`` ``(n, 2)`` (intervals ``[lo, hi]``, no
        ``± h``) its motion. Returns ``predicted`` intersected with every horizon's bound
        and the robots ``(n,)`` bool whose intersection was empty (their box is the
        prediction, unbounded)."""
        L = self.horizons[-1].steps
        k = self.step + 1
        self._boxes[(k - 1) % (L + 1)] = previous
        self._dist[(k - 1) % L] = distances
        self._head[(k - 1) % L] = headings
        self.step = k
        out = np.array(predicted, dtype=np.float64)
        dead = np.zeros(len(out), dtype=bool)
        _bound(out, dead, self._boxes, self._dist, self._head, np.int64(k), self._steps,
               self._e, self._a, self._b, self.heading_error, self._valid_from,
               rounds_to_nearest())
        return out, dead


_warm = False


def warm_up() -> None:
    """Compile (or load) the horizon kernel now, not inside the first timed step."""
    global _warm
    if not _warm:
        mem = HorizonMemory([Horizon(2)], 0.0, 1)
        for _ in range(3):
            mem.predict(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)), np.zeros(1), np.zeros((1, 2)))
        _warm = True
