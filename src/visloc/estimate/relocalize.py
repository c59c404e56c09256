"""Re-localization of a flagged robot on a paving: its uncertainty as a union of cells.

A flagged robot restarts from global uncertainty (the region, contracted by the priors). One
box that large learns little from the pair contractors (each result is a hull, and the hull
of what a reading allows in the whole map is most of the map). :class:`Paving` keeps the
robot's possible positions as a union of cells instead, a grid over the global box at first:

- prediction: every cell moves by the robot's interval displacement (``cell + Δ``), then the
  priors contract each cell;
- update: every cell is contracted by each reading of the robot with a team-mate's box (the
  team-mates' boxes are not changed), cells left empty are dropped; with ``q`` tolerated
  wrong readings a cell becomes the hull of the points covered by all but ``q`` of its
  contractions (:func:`visloc.estimate.robust.relaxed_hull`);
- the robot's box is its box intersected with the hull of the cells.

Soundness: the cells cover every position consistent with the readings so far (each cell
operation is a sound contraction of that cell), so if the truth was in the global box it is
in a cell. No cell left: the data contradict the model (the caller re-initialises).
"""

from __future__ import annotations

import numpy as np

from visloc.core.interval import hull_reduce, iadd, intersect, is_empty
from visloc.core.priors import Prior
from visloc.core.separators import Separator
from visloc.estimate.robust import relaxed_hull

__all__ = ["Paving"]


def _grid(box: np.ndarray, k: int) -> np.ndarray:
    """``box`` split into ``k x k`` cells sharing their bounds exactly (they cover it)."""
    xs = np.linspace(box[0, 0], box[0, 1], k + 1)
    ys = np.linspace(box[1, 0], box[1, 1], k + 1)
    xs[0], xs[-1], ys[0], ys[-1] = box[0, 0], box[0, 1], box[1, 0], box[1, 1]
    gx, gy = (g.ravel() for g in np.meshgrid(np.arange(k), np.arange(k), indexing="ij"))
    grid = np.empty((len(gx), 2, 2))
    grid[:, 0, 0], grid[:, 0, 1] = xs[gx], xs[gx + 1]
    grid[:, 1, 0], grid[:, 1, 1] = ys[gy], ys[gy + 1]
    return grid


def _bisect(cells: np.ndarray, split: np.ndarray) -> np.ndarray:
    """The cells with ``split`` bisected across their wider axis (the two halves share the
    midpoint, so they cover the cell)."""
    parts = cells[split]
    axis = np.argmax(parts[:, :, 1] - parts[:, :, 0], axis=1)
    rows = np.arange(len(parts))
    mid = 0.5 * (parts[rows, axis, 0] + parts[rows, axis, 1])
    a, b = parts.copy(), parts.copy()
    a[rows, axis, 1] = mid
    b[rows, axis, 0] = mid
    return np.concatenate([cells[~split], a, b])


class Paving:
    """Cells ``(m, 2, 2)`` whose union holds one robot's truth (see the module docstring).

    Starts as ``start x start`` cells over the global ``box`` (``(2, 2)``); each update
    contracts the cells, and bisects those wider than twice ``box / cells`` and contracts
    again, while the pair contractions of this update stay within ``budget`` (coarse to
    fine, and a bounded cost per step).
    """

    def __init__(self, box: np.ndarray, cells: int = 24, prior: Prior | None = None, *,
                 start: int = 4, budget: int = 600) -> None:
        box = np.asarray(box, dtype=np.float64)
        self.min_width = (box[:, 1] - box[:, 0]) / cells
        self.budget = int(budget)
        self.cells = _grid(box, max(1, min(start, cells)))
        self._contract_prior(prior)

    def __len__(self) -> int:
        return len(self.cells)

    def hull(self) -> np.ndarray:
        """The hull of the cells ``(2, 2)`` (the canonical empty box if there are none)."""
        return hull_reduce(self.cells)

    def _keep(self, cells: np.ndarray) -> None:
        self.cells = np.ascontiguousarray(cells[~is_empty(cells)])

    def _contract_prior(self, prior: Prior | None) -> None:
        if prior is not None and len(self.cells):
            self._keep(prior.contract(self.cells))

    def predict(self, delta: np.ndarray, prior: Prior | None = None) -> None:
        """Move every cell by the interval displacement ``delta`` ``(2, 2)``, then ``prior``."""
        self.cells = iadd(self.cells, delta)
        self._contract_prior(prior)

    def update(self, box: np.ndarray, partners: np.ndarray, seen: np.ndarray,
               model: Separator, q: int = 0) -> np.ndarray:
        """Contract the cells by ``box`` (the robot's current box, sound) and by the readings
        ``seen[t]`` with the team-mates' boxes ``partners[t]`` (at most ``q`` of them wrong),
        bisecting wide cells within the budget. Returns the hull of the cells left (empty:
        none left)."""
        self._keep(intersect(self.cells, box))
        spent = 0
        while True:
            spent += self._contract(partners, seen, model, q)
            w = self.cells[:, :, 1] - self.cells[:, :, 0]
            wide = np.any(w > 2 * self.min_width, axis=1)
            room = self.budget - spent - 2 * len(self.cells) * len(partners)
            if not len(self.cells) or not wide.any() or room < 0 or not len(partners):
                return self.hull()
            self.cells = _bisect(self.cells, wide)

    def _contract(self, partners: np.ndarray, seen: np.ndarray, model: Separator,
                  q: int) -> int:
        """One pass of the readings over the cells; returns the pair contractions done."""
        k = len(partners)
        spent = 0
        if q == 0:
            for t in range(k):  # one batch over all cells per team-mate; cells die early
                if not len(self.cells):
                    break
                spent += len(self.cells)
                Y = np.broadcast_to(partners[t], self.cells.shape)
                R1, _ = model.contract(self.cells, Y, np.full(len(self.cells), bool(seen[t])))
                self._keep(R1)
            return spent
        m = len(self.cells)
        res = np.empty((k, m, 2, 2))
        wrong = np.zeros(m, dtype=np.int64)
        alive = np.arange(m)
        for t in range(k):  # a cell is dropped once more than q of its readings fail
            if not len(alive):
                break
            spent += len(alive)
            cells = self.cells[alive]
            Y = np.broadcast_to(partners[t], cells.shape)
            R1, _ = model.contract(cells, Y, np.full(len(alive), bool(seen[t])))
            res[t, alive] = R1
            wrong[alive] += is_empty(R1)
            alive = alive[wrong[alive] <= q]
        if len(alive) == 0 or k == 0:
            self.cells = self.cells[alive]
            return spent
        flat = res[:, alive].reshape(-1, 2, 2)  # (k * a) entries, owner = cell
        owner = np.tile(np.arange(len(alive)), k)
        combined = relaxed_hull(flat, owner, len(alive), q)
        self._keep(intersect(self.cells[alive], combined))
        return spent
