"""Separators: the one abstraction the estimator talks to.

A *separator* for a condition on a pair of robots (paper Section III: "i sees j" needs a clear
line of sight) is a pair of complementary contractors on batches of box pairs:
:meth:`Separator.holds` contracts ``([x1], [x2])`` to the points for which the condition
holds, :meth:`Separator.fails` to those for which it fails. A reading is a conjunction:
"i sees j" ⇔ every condition holds, "i does not see j" ⇔ at least one fails; ``a & b`` builds
it (:class:`All`), with ``holds`` applying each part's in turn and ``fails`` the hull of the
union of the parts'.

Built-in separators (:class:`Occlusion`, :class:`MaxRange`) carry a compiled
:class:`Program`; a conjunction of built-ins is one program, so it runs in one compiled call
per batch (:data:`COMPILED` counts them). A separator written in Python subclasses
:class:`Separator` and implements ``_holds`` and ``_fails`` on checked ``(p, 2, 2)`` arrays;
it works anywhere a built-in does, on the (slower) Python path.

Batches: ``b1``, ``b2`` are ``(2, 2)`` or ``(p, 2, 2)``; NaN, inverted or ill-shaped boxes
raise ``ValueError``; a pair with an infinite bound is returned unchanged; an empty result
(:func:`visloc.is_empty`) means the reading is inconsistent with the boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from visloc.core import kernels
from visloc.core.boxes import as_segments, check_pairs, restore_shape
from visloc.core.interval import empty_boxes, hull
from visloc.core.rounding import rounds_to_nearest

__all__ = ["Separator", "Condition", "Program", "Occlusion", "MaxRange", "All",
           "VisibilityModel", "COMPILED"]

#: How often the compiled path ran: ``calls`` (batches) and ``pairs`` (pairs contracted).
COMPILED = {"calls": 0, "pairs": 0}

_NO_SEGMENTS = np.zeros((0, 2, 2))


@dataclass(frozen=True)
class Program:
    """The compiled form of a conjunction of built-in conditions (see :mod:`.kernels`).

    ``occlusion``: whether a line-of-sight condition is present, over ``inner`` (seen) and
    ``outer`` (not seen) segments; ``max_range``: the range limit (``inf``: none);
    ``prune``: candidate-segment pruning (exact); ``rounds``: how often the occlusion
    contractors repeat their two phases per pair.
    """

    occlusion: bool = False
    inner: np.ndarray = field(default_factory=lambda: _NO_SEGMENTS)
    outer: np.ndarray = field(default_factory=lambda: _NO_SEGMENTS)
    max_range: float = math.inf
    prune: bool = True
    rounds: int = 1

    def __and__(self, other: Program) -> Program:
        return Program(
            occlusion=self.occlusion or other.occlusion,
            inner=np.ascontiguousarray(np.concatenate([self.inner, other.inner])),
            outer=np.ascontiguousarray(np.concatenate([self.outer, other.outer])),
            max_range=min(self.max_range, other.max_range),
            prune=self.prune and other.prune,
            rounds=max(self.rounds, other.rounds),
        )

    def args(self) -> tuple:
        return (self.occlusion, self.inner, self.outer, float(self.max_range), self.prune,
                int(self.rounds))

    def contract(self, X, Y, seen):
        """Compiled contraction of checked, finite pairs ``(p, 2, 2)`` by readings ``(p,)``."""
        COMPILED["calls"] += 1
        COMPILED["pairs"] += len(X)
        return kernels.contract_pairs(X, Y, np.ascontiguousarray(seen, dtype=np.bool_),
                                      *self.args(), rounds_to_nearest())


class Separator:
    """Base of every separator: the pair of contractors of one condition for seeing."""

    #: The compiled form (built-in separators and their conjunctions), else ``None``.
    program: Program | None = None

    # -- to implement in a Python separator (checked, finite (p, 2, 2) arrays) -------------
    def _holds(self, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _fails(self, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    # -- the public contractors -----------------------------------------------------------
    @property
    def compiled(self) -> bool:
        """Whether this separator runs on the compiled path."""
        return self.program is not None

    def contract(self, b1, b2, seen) -> tuple[np.ndarray, np.ndarray]:
        """Contract each pair by its reading: ``seen[k]`` True → :meth:`holds`, else
        :meth:`fails`. ``seen`` is a bool scalar or ``(p,)``."""
        X, Y, finite = check_pairs(b1, b2)
        seen = np.broadcast_to(np.asarray(seen, dtype=bool), (len(X),))
        R1, R2 = X.copy(), Y.copy()
        f = np.flatnonzero(finite)
        if len(f):
            r1, r2 = self._contract_checked(X[f], Y[f], seen[f])
            R1[f], R2[f] = r1, r2
        return restore_shape(R1, b1, b2), restore_shape(R2, b2, b1)

    def holds(self, b1, b2) -> tuple[np.ndarray, np.ndarray]:
        """The pairs contracted to the points for which the condition holds."""
        return self.contract(b1, b2, True)

    def fails(self, b1, b2) -> tuple[np.ndarray, np.ndarray]:
        """The pairs contracted to the points for which the condition fails."""
        return self.contract(b1, b2, False)

    def separate(self, b1, b2):
        """Both contractions: ``((holds_1, holds_2), (fails_1, fails_2))``."""
        return self.holds(b1, b2), self.fails(b1, b2)

    def __and__(self, other: Separator) -> All:
        return All([self, other])

    # -- batch internals (checked, finite pairs) ------------------------------------------
    def _contract_checked(self, X, Y, seen):
        if self.program is not None:
            return self.program.contract(X, Y, seen)
        R1, R2 = X.copy(), Y.copy()
        if seen.any():
            R1[seen], R2[seen] = self._holds(X[seen], Y[seen])
        if (~seen).any():
            R1[~seen], R2[~seen] = self._fails(X[~seen], Y[~seen])
        return _canonical_pairs(R1, R2)

    def sequential(self, boxes: np.ndarray, predicted: np.ndarray, I, J, seen,
                   frozen: np.ndarray) -> list[tuple[int, int]]:
        """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])`` with
        readings ``seen[k]``, on ``boxes`` ``(n, 2, 2)`` in place, each pair seeing the boxes
        already contracted. An emptied box is reset to ``predicted`` and ``frozen``; returns
        the ``(k, robot)`` of each emptied box."""
        I = np.asarray(I, dtype=np.int64)
        J = np.asarray(J, dtype=np.int64)
        seen = np.asarray(seen, dtype=np.bool_)
        if self.program is not None:
            COMPILED["calls"] += 1
            COMPILED["pairs"] += len(I)
            ev = np.zeros((2 * len(I), 2), dtype=np.int64)
            ne = kernels.paper_pass(boxes, predicted, I, J, seen, *self.program.args(),
                                    rounds_to_nearest(), frozen, ev)
            return [(int(k), int(r)) for k, r in ev[:ne].tolist()]
        events = []
        for k, (i, j, s) in enumerate(zip(I.tolist(), J.tolist(), seen.tolist(), strict=True)):
            if frozen[i] or frozen[j]:
                continue
            r1, r2 = self._contract_checked(boxes[[i]], boxes[[j]], np.array([s]))
            dead = not (np.all(r1[0, :, 0] <= r1[0, :, 1]) and np.all(r2[0, :, 0] <= r2[0, :, 1]))
            for r, box in ((i, r1[0]), (j, r2[0])):
                if dead:
                    events.append((k, r))
                    frozen[r] = True
                    box = predicted[r]
                boxes[r] = box
        return events


#: A condition for seeing is a separator (the name used by visloc 0.1).
Condition = Separator


def _canonical_pairs(R1, R2):
    """Both boxes of a pair canonical-empty where either is empty (an inconsistent pair)."""
    dead = ~(np.all(R1[..., 0] <= R1[..., 1], axis=-1) & np.all(R2[..., 0] <= R2[..., 1], axis=-1))
    if dead.any():
        R1, R2 = R1.copy(), R2.copy()
        R1[dead] = empty_boxes()
        R2[dead] = empty_boxes()
    return R1, R2


class Occlusion(Separator):
    """Line of sight w.r.t. the map ``E- ⊆ E ⊆ E+`` (paper Lemma 5, eqs. 19-20).

    ``holds``: ``Seg(x1, x2)`` crosses no inner segment (C_V, Algorithm 1); ``fails``: it
    crosses some outer segment (C_notV). ``rounds``: how often each contractor repeats its two
    phases per pair (1: the tracker's fixpoint sweeps repeat the contractions anyway; the
    paper makes one pass). ``prune`` (exact) only saves work.
    """

    def __init__(self, inner, outer, *, prune: bool = True, rounds: int = 1) -> None:
        self.inner = as_segments(inner, "inner")
        self.outer = as_segments(outer, "outer")
        self.prune = bool(prune)
        self.rounds = int(rounds)
        if self.rounds < 1:
            raise ValueError(f"rounds: expected an integer >= 1, got {rounds}")
        self.program = Program(occlusion=True, inner=self.inner, outer=self.outer,
                               prune=self.prune, rounds=self.rounds)

    def __repr__(self) -> str:
        return f"Occlusion(inner={len(self.inner)}, outer={len(self.outer)})"


class MaxRange(Separator):
    """A limited visibility range: ``holds`` ⇔ ``|x1 - x2| <= r`` (exact per pair up to the
    hull; :mod:`visloc.core.range`)."""

    def __init__(self, r: float) -> None:
        r = float(r)
        if not (r > 0 and math.isfinite(r)):
            raise ValueError(f"max range: expected a finite r > 0 metres, got {r}")
        self.r = r
        self.program = Program(max_range=r)

    def __repr__(self) -> str:
        return f"MaxRange({self.r})"


def _as_separator(cond) -> Separator:
    if isinstance(cond, Separator):
        return cond
    if callable(getattr(cond, "holds", None)) and callable(getattr(cond, "fails", None)):
        return _Wrapped(cond)
    raise TypeError(f"expected a Separator (or an object with holds and fails), got {cond!r}")


class _Wrapped(Separator):
    """An object with ``holds(b1, b2)`` and ``fails(b1, b2)`` methods, as a separator."""

    def __init__(self, cond) -> None:
        self.cond = cond

    def _holds(self, X, Y):
        return self.cond.holds(X, Y)

    def _fails(self, X, Y):
        return self.cond.fails(X, Y)

    def __repr__(self) -> str:
        return repr(self.cond)


class All(Separator):
    """Conjunction: seen ⇔ every part holds; not seen ⇔ some part fails.

    ``holds`` applies each part's ``holds`` in turn; ``fails`` is the hull of the union of the
    parts' ``fails``. A conjunction of built-ins is compiled as one :class:`Program`.
    """

    def __init__(self, conditions) -> None:
        parts: list[Separator] = []
        for c in conditions:
            c = _as_separator(c)
            parts.extend(c.conditions if isinstance(c, All) else [c])
        if not parts:
            raise ValueError("a visibility model needs at least one condition")
        self.conditions = parts
        programs = [p.program for p in parts]
        if all(p is not None for p in programs):
            prog = programs[0]
            for p in programs[1:]:
                prog = prog & p
            self.program = prog
        else:
            self.program = None

    @classmethod
    def occlusion(cls, inner, outer, *, prune: bool = True, rounds: int = 1) -> All:
        """The paper's model: visibility is a clear line of sight, nothing else."""
        return cls([Occlusion(inner, outer, prune=prune, rounds=rounds)])

    def _holds(self, X, Y):
        X, Y = X.copy(), Y.copy()
        alive = np.ones(len(X), dtype=bool)
        for c in self.conditions:
            a = np.flatnonzero(alive)
            X[a], Y[a] = c._contract_checked(X[a], Y[a], np.ones(len(a), dtype=bool))
            alive[a] = np.all(X[a, :, 0] <= X[a, :, 1], axis=-1)
        return _canonical_pairs(X, Y)

    def _fails(self, X, Y):
        out1, out2 = empty_boxes(len(X)), empty_boxes(len(X))
        for c in self.conditions:
            r1, r2 = c._contract_checked(X, Y, np.zeros(len(X), dtype=bool))
            out1, out2 = hull(out1, r1), hull(out2, r2)
        return out1, out2

    def __repr__(self) -> str:
        return " & ".join(repr(c) for c in self.conditions)


#: The observation model of a team: a conjunction of conditions (the name used by visloc 0.1).
VisibilityModel = All
