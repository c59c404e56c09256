"""Fixed-lag smoothing: the last ``W`` steps as one window of constraints.

With ``Δ_k`` the interval displacement of step ``k`` (odometry × compass, as in the
prediction), the true positions satisfy ``x_k ∈ x_{k-1} + Δ_k`` and ``x_{k-1} ∈ x_k − Δ_k``.
The window keeps, for its last ``W`` steps, each robot's box, ``Δ_k`` and the step's readings
(every update of the step, in order).
``Δ_k`` is the displacement since the window's previous step, whatever the calls in between:
the sum of the displacements of every prediction since then (a dropped frame is two moves
between two updates), and a step updated twice is one step with two sets of readings.
After each new step it propagates backward (``x_{k-1} ∩= x_k − Δ_k``, then the readings of
step ``k-1`` are contracted again with the new boxes) and forward (``x_k ∩= x_{k-1} + Δ_k``, then
step ``k``'s readings), until no bound moves by more than ``tol`` or ``max_passes`` is hit.
Every operation is a sound contraction (outward-rounded), so the boxes stay guaranteed; the
current boxes are the filter estimate, and a step's boxes leaving the window are its
smoothed (lagged) estimate.

If a contraction inside the window empties a box, the data contradict the model: the window's
work for that step is discarded (the boxes before it are kept, which are sound) and the step
is reported.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from visloc.core.interval import iadd, intersect, is_empty, isub

__all__ = ["Window", "WindowStep"]

#: ``recontract(boxes, readings) -> (boxes, ok)``: the step's readings applied again to
#: ``boxes`` ``(n, 2, 2)`` by the team's update schedule; ``ok`` False if it found an
#: inconsistency.
Recontract = Callable[[np.ndarray, object], tuple[np.ndarray, bool]]


@dataclass
class WindowStep:
    """One step in the window: its number, boxes, displacement from the window's step
    before and its readings (each update's, whatever the team's schedule takes)."""

    step: int
    boxes: np.ndarray      #: (n, 2, 2)
    delta: np.ndarray | None  #: (n, 2, 2) displacement from the step before (None: none)
    readings: list         #: the readings of each update of this step, in order


class Window:
    """The last ``size`` steps and their smoothing (see the module docstring)."""

    def __init__(self, size: int, *, tol: float = 1e-6, max_passes: int = 10) -> None:
        if size < 1:
            raise ValueError(f"window: expected a size >= 1, got {size}")
        self.size = int(size)
        self.tol = float(tol)
        self.max_passes = int(max_passes)
        self.steps: deque[WindowStep] = deque()
        self.anchor: np.ndarray | None = None  # boxes of the step just before the window
        self.smoothed: list[tuple[int, np.ndarray]] = []  # (step, boxes) that left it
        self.passes = 0  # passes used by the last smoothing

    def push(self, step: int, boxes: np.ndarray, delta: np.ndarray | None, readings,
             recontract: Recontract, prior=None) -> tuple[np.ndarray, bool]:
        """Add step ``step`` (its boxes after the update, ``delta`` the displacement since
        the last step pushed) and smooth; returns the current boxes and whether the window's
        constraints were consistent. ``delta=None``: no move since the last step pushed, so
        ``readings`` are one more update of that step (its boxes become ``boxes``); with an
        empty window, a first step with no step before it."""
        if delta is None and self.steps:
            last = self.steps[-1]
            last.boxes = boxes.copy()
            last.readings.append(readings)
        else:
            self.steps.append(WindowStep(step, boxes.copy(),
                                         None if delta is None else delta.copy(), [readings]))
        while len(self.steps) > self.size:
            old = self.steps.popleft()
            self.anchor = old.boxes
            self.smoothed.append((old.step, old.boxes))
        saved = [s.boxes.copy() for s in self.steps]
        ok = self._smooth(recontract, prior)
        if not ok:
            for s, b in zip(self.steps, saved, strict=True):
                s.boxes = b
        return self.steps[-1].boxes.copy(), ok

    def _narrow(self, k: int, new: np.ndarray, recontract: Recontract, prior) -> bool | None:
        """``steps[k].boxes ∩= new``, then its readings again if anything moved: True if it
        moved, False if unchanged, None if inconsistent."""
        s = self.steps[k]
        cut = intersect(s.boxes, new)
        if is_empty(cut).any():
            return None
        if not np.any(np.abs(cut - s.boxes) > self.tol):
            return False
        if prior is not None:
            cut = prior.contract(cut)
            if is_empty(cut).any():
                return None
        for readings in s.readings:
            cut, ok = recontract(cut, readings)
            if not ok:
                return None
        s.boxes = cut
        return True

    def _smooth(self, recontract: Recontract, prior) -> bool:
        self.passes = 0
        m = len(self.steps)
        for _ in range(self.max_passes):
            self.passes += 1
            moved = False
            for k in range(m - 1, 0, -1):     # backward: x_{k-1} ∩= x_k − Δ_k
                r = self._narrow(k - 1, isub(self.steps[k].boxes, self.steps[k].delta),
                                 recontract, prior)
                if r is None:
                    return False
                moved |= r
            if self.anchor is not None and self.steps[0].delta is not None:
                # the step before the window bounds the first
                r = self._narrow(0, iadd(self.anchor, self.steps[0].delta), recontract, prior)
                if r is None:
                    return False
                moved |= r
            for k in range(1, m):              # forward: x_k ∩= x_{k-1} + Δ_k
                r = self._narrow(k, iadd(self.steps[k - 1].boxes, self.steps[k].delta),
                                 recontract, prior)
                if r is None:
                    return False
                moved |= r
            if not moved:
                break
        return True
