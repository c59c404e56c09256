"""Priors: contractors of one box at a time, from what is known about where robots can be.

A prior is a sound contractor on boxes ``(n, 2, 2)``: it removes only points where no robot
can be. Priors compose with ``&`` (:class:`AllPriors`: applied in turn).

- :class:`Region`: robots stay inside the map's rectangle ``bounds``: ``[x] ∩ bounds``.
- :class:`FreeSpace`: robots never enter the interiors of some closed polygons, possibly
  with holes (the solid region bounded by E+: the "not seen" contractor already assumes
  it): the exact hull of ``[x] \\ ∪ int(P)``, compiled (:mod:`visloc.core.compiled.freespace`).

An emptied box means the robot cannot be anywhere the prior allows: the data contradict the
model (the estimator reports it, never hides it).
"""

from __future__ import annotations

import numpy as np

from visloc.core.boxes import check_boxes
from visloc.core.interval import intersect

__all__ = ["Prior", "Region", "FreeSpace", "AllPriors"]


class Prior:
    """Base of the priors: ``contract(boxes)`` returns the contracted boxes (same shape)."""

    def contract(self, boxes) -> np.ndarray:
        boxes = check_boxes(boxes, "boxes")
        flat = boxes.reshape(-1, 2, 2)
        return self._contract(np.ascontiguousarray(flat)).reshape(boxes.shape)

    def _contract(self, boxes: np.ndarray) -> np.ndarray:  # checked (p, 2, 2)
        raise NotImplementedError

    def form(self) -> tuple | None:
        """The compiled form (:data:`visloc.core.compiled.sweeps.PriorForm`: a region, then free
        space), giving the same floats as :meth:`contract`; ``None`` when this prior has
        none (a Python prior, or built-in ones in another order)."""
        return None

    def __and__(self, other: Prior) -> AllPriors:
        return AllPriors([self, other])


class Region(Prior):
    """Robots stay in the closed rectangle ``bounds = [xmin, ymin, xmax, ymax]``."""

    def __init__(self, bounds) -> None:
        b = np.asarray(bounds, dtype=np.float64)
        if b.shape != (4,) or not np.isfinite(b).all() or not (b[0] <= b[2] and b[1] <= b[3]):
            raise ValueError(f"bounds: expected finite [xmin, ymin, xmax, ymax], got {bounds!r}")
        self.bounds = b
        self.box = np.array([[b[0], b[2]], [b[1], b[3]]])

    def _contract(self, boxes):
        out = intersect(boxes, self.box)
        empty = ~np.all(out[..., 0] <= out[..., 1], axis=-1)
        out[empty] = [[np.inf, -np.inf], [np.inf, -np.inf]]
        return out

    def form(self) -> tuple:
        from visloc.core.compiled.sweeps import NO_PRIOR

        return (self.box,) + NO_PRIOR[1:]

    def __repr__(self) -> str:
        return f"Region({self.bounds.tolist()})"


class FreeSpace(Prior):
    """Robots never enter the interiors of the closed ``polygons``: each item one ring
    ``(k, 2)`` or a sequence of rings ``(exterior, *holes)`` (even-odd inside).

    ``disjoint=True`` states that the interiors are pairwise disjoint (an exact union, e.g.
    :meth:`visloc.maps.environment.Environment.free_space_polygons`); then a shared edge of
    two solids, which a union has not, cannot be mistaken for free space, and the kernel
    skips the tests that only overlapping polygons need. Claiming it for overlapping
    polygons would drop their crossings (unsound), so only exact unions should claim it."""

    def __init__(self, polygons, disjoint: bool = False) -> None:
        from visloc.core.compiled import freespace

        self.polygons = freespace.as_polygons(polygons)
        self.disjoint = bool(disjoint)
        self._data = freespace.pack(self.polygons, self.disjoint)

    def _contract(self, boxes):
        from visloc.core.compiled import freespace
        from visloc.core.compiled.rounding import rounds_to_nearest

        if not self.polygons:
            return boxes.copy()
        return freespace.contract_free(boxes, *self._data, rounds_to_nearest())

    def form(self) -> tuple:
        from visloc.core.compiled.sweeps import NO_PRIOR

        return (NO_PRIOR[0],) + self._data

    def __repr__(self) -> str:
        holes = sum(len(p) - 1 for p in self.polygons)
        return (f"FreeSpace({len(self.polygons)} polygons"
                + (f", {holes} holes" if holes else "")
                + (", disjoint)" if self.disjoint else ")"))


class AllPriors(Prior):
    """Several priors, applied in turn."""

    def __init__(self, priors) -> None:
        parts: list[Prior] = []
        for p in priors:
            parts.extend(p.priors if isinstance(p, AllPriors) else [p])
        self.priors = parts

    def _contract(self, boxes):
        for p in self.priors:
            alive = np.all(boxes[..., 0] <= boxes[..., 1], axis=-1)
            if not alive.any():
                break
            out = boxes.copy()
            out[alive] = p._contract(np.ascontiguousarray(boxes[alive]))
            boxes = out
        return boxes

    def form(self) -> tuple | None:
        kinds = [type(p) for p in self.priors]
        if kinds not in ([Region], [FreeSpace], [Region, FreeSpace]):
            return None
        forms = [p.form() for p in self.priors]
        return (forms[0][0],) + forms[-1][1:]

    def __repr__(self) -> str:
        return " & ".join(repr(p) for p in self.priors)
