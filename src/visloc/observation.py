"""The observation model: what "i sees j" and "i does not see j" say about the two boxes.

A reading "i sees j" means that *every* condition for seeing holds; "i does not see j" means
that *at least one* fails. The paper has one condition, a clear line of sight
(:class:`Occlusion`): seen ⇒ ``Seg(x_i, x_j)`` crosses no inner segment (C_V), not seen ⇒ it
crosses some outer segment (C_notV). Further conditions, such as a maximal visibility range
or a restricted field of view (the paper's future work), are further :class:`Condition`
objects: :class:`VisibilityModel` intersects their ``holds`` contractions for a "seen" reading
and takes the hull of the union of their ``fails`` contractions for a "not seen" reading, so
adding one does not touch the existing contractors.

Every contractor here takes batches ``b1, b2`` of shape ``(p, 2, 2)`` and returns the
contracted pair; an empty box (:func:`visloc.is_empty`) signals an inconsistency.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .contractors import contract_hidden, contract_visible
from .environment import as_segments
from .interval import empty_boxes, hull

__all__ = ["Condition", "Occlusion", "VisibilityModel"]


class Condition(Protocol):
    """One condition for seeing, as a pair of contractors over batches of box pairs."""

    def holds(self, b1: np.ndarray, b2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contract the pairs to the points for which the condition holds."""
        ...

    def fails(self, b1: np.ndarray, b2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Contract the pairs to the points for which the condition fails."""
        ...


class Occlusion:
    """Line of sight w.r.t. the map ``E- ⊆ E ⊆ E+`` (paper Lemma 5, eqs. 19-20).

    ``holds``: no inner segment is crossed (:func:`contract_visible`);
    ``fails``: some outer segment is crossed (:func:`contract_hidden`).
    ``rounds``: how often each contractor repeats its two phases per call (default 1: the
    tracker's fixpoint sweeps repeat the contractions anyway; the paper makes one pass).
    """

    def __init__(self, inner, outer, *, prune: bool = True, rounds: int = 1) -> None:
        self.inner = as_segments(inner, "inner")
        self.outer = as_segments(outer, "outer")
        self.prune = prune
        self.rounds = rounds

    def holds(self, b1, b2):
        return contract_visible(b1, b2, self.inner, prune=self.prune, rounds=self.rounds)

    def fails(self, b1, b2):
        return contract_hidden(b1, b2, self.outer, prune=self.prune, rounds=self.rounds)


class VisibilityModel:
    """Seen ⇔ all conditions hold; not seen ⇔ at least one condition fails."""

    def __init__(self, conditions: list[Condition]) -> None:
        if not conditions:
            raise ValueError("a visibility model needs at least one condition")
        self.conditions = list(conditions)

    @classmethod
    def occlusion(cls, inner, outer, *, prune: bool = True, rounds: int = 1) -> VisibilityModel:
        """The paper's model: visibility is a clear line of sight, nothing else."""
        return cls([Occlusion(inner, outer, prune=prune, rounds=rounds)])

    def contract_seen(self, b1, b2):
        """Conjunction: apply every condition's ``holds`` in turn."""
        for cond in self.conditions:
            b1, b2 = cond.holds(b1, b2)
        return b1, b2

    def contract_unseen(self, b1, b2):
        """Disjunction: hull of the union of every condition's ``fails``."""
        if len(self.conditions) == 1:
            return self.conditions[0].fails(b1, b2)
        out1 = empty_boxes(np.shape(b1)[:-2])
        out2 = empty_boxes(np.shape(b2)[:-2])
        for cond in self.conditions:
            r1, r2 = cond.fails(b1, b2)
            out1, out2 = hull(out1, r1), hull(out2, r2)
        return out1, out2
