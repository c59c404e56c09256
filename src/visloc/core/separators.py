"""Separators: the one abstraction the estimator talks to.

A *separator* for a condition on a pair of robots (paper Section III: "i sees j" needs a clear
line of sight) is a pair of complementary contractors on batches of box pairs:
:meth:`Separator.holds` contracts ``([x1], [x2])`` to the points for which the condition
holds, :meth:`Separator.fails` to those for which it fails. A reading is a conjunction:
"i sees j" ⇔ every condition holds, "i does not see j" ⇔ at least one fails; ``a & b`` builds
it (:class:`All`), with ``holds`` applying each part's in turn and ``fails`` the hull of the
union of the parts'. The algebra has its two other operations: ``a | b`` (:class:`Any`: holds
⇔ either holds; ``holds`` the hull of the union of the parts', ``fails`` each part's in
turn) and ``~a`` (:class:`Not`: ``holds`` and ``fails`` swapped), composable with ``&``, for
built-in and Python separators alike (on the Python path, each built-in part compiled).

Built-in separators (:class:`Occlusion`, :class:`MaxRange`, :class:`FieldOfView`) carry a
:class:`Compiled` form, rows of the compiled condition table
(:mod:`visloc.core.compiled.kernels`); a
conjunction of built-ins is one table, so it runs in one compiled call per batch
(:data:`COMPILED` counts them). A separator written in Python subclasses
:class:`Separator` and implements ``_holds`` and ``_fails`` on checked ``(p, 2, 2)`` arrays;
it works anywhere a built-in does, on the (slower) Python path.

Batches: ``b1``, ``b2`` are ``(2, 2)`` or ``(p, 2, 2)``; NaN, inverted or ill-shaped boxes
raise ``ValueError``; a pair with an infinite bound is returned unchanged; an empty result
(:func:`visloc.is_empty`) means the reading is inconsistent with the boxes.

Direction: a reading is the first robot's about the second (``b1`` observes ``b2``). The
occlusion and range conditions are symmetric; a field of view is not (a *directional*
model): its contractions need the observers' camera axes, ``axes`` ``(p, 2)`` heading
intervals, and a pair may carry the second robot's reading about the first too (``back``,
-1 for none, with ``axes2``): both are applied.

Per-reading conditions (:class:`MeasuredBearing`, :class:`MeasuredRange`; DESIGN.md §10)
take their parameters with each pair: ``params`` (:meth:`Separator.contract`), a mapping
name -> ``(p, 2)`` ``[lo, hi]``; NaN: no measurement, the condition is absent for that pair.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from visloc.core.boxes import as_segments, check_pairs, restore_shape
from visloc.core.compiled import kernels
from visloc.core.compiled.rounding import rounds_to_nearest
from visloc.core.interval import add_down, add_up, empty_boxes, hull

__all__ = ["Separator", "Condition", "Compiled", "Occlusion", "MaxRange", "FieldOfView",
           "DetectionZone", "MeasuredBearing", "MeasuredRange", "All", "Any", "Not",
           "VisibilityModel", "COMPILED"]

#: How often the compiled path ran: ``calls`` (batches) and ``pairs`` (pairs contracted).
COMPILED = {"calls": 0, "pairs": 0}

_NO_SEGMENTS = np.zeros((0, 2, 2))
_NAMES = {0: "occlusion", 1: "range", 2: "field of view", 3: "measured range",
          4: "measured bearing", 5: "detection zone"}


#: The order of the kinds in a compiled model's condition table: "seen" applies them in
#: this order, "not seen" in the reverse one (the cheap conditions first).
_KIND_ORDER = (kernels.OCCLUSION, kernels.RANGE, kernels.FOV, kernels.ZONE, kernels.BEARING,
               kernels.RING)
#: The per-reading kinds by the name their parameters are given under (``params=``).
_READING = {kernels.RING: "range", kernels.BEARING: "bearing"}


@dataclass(frozen=True)
class Compiled:
    """The compiled form of a conjunction of built-in conditions: the rows of the condition
    table (:mod:`.kernels`; a row ``(kind, parameters...)``, one per kind, in
    :data:`_KIND_ORDER`) and the map's ``inner`` and ``outer`` segments (occlusion).

    ``a & b`` merges the rows kind by kind: one occlusion over both segment sets (pruning if
    both prune, the larger ``rounds``), the smaller range; at most one field of view, one
    measured bearing and one measured range.

    Examples
    --------
    The rows of the condition table: a kind and its parameters (a conjunction keeps the
    smaller range).

    >>> Occlusion(np.zeros((0, 2, 2)), np.zeros((0, 2, 2))).program.rows
    ((0, 1.0, 1.0, 0.0),)
    >>> (MaxRange(2.0) & MaxRange(3.0)).program.rows
    ((1, 2.0, 0.0, 0.0),)
    """

    rows: tuple[tuple[float, ...], ...] = ()
    inner: np.ndarray = field(default_factory=lambda: _NO_SEGMENTS)
    outer: np.ndarray = field(default_factory=lambda: _NO_SEGMENTS)

    def row(self, kind: int) -> tuple[float, ...] | None:
        """The row of ``kind``, or None."""
        for r in self.rows:
            if int(r[0]) == kind:
                return r
        return None

    def __and__(self, other: Compiled) -> Compiled:
        rows = []
        for kind in _KIND_ORDER:
            a, b = self.row(kind), other.row(kind)
            if a is None or b is None:
                if a is not None or b is not None:
                    rows.append(a if b is None else b)
                continue
            if kind in (kernels.FOV, kernels.ZONE) or kind in _READING:
                raise ValueError(f"a model has at most one {_NAMES[kind]}")
            if kind == kernels.OCCLUSION:
                rows.append((kind, float(a[1] and b[1]), max(a[2], b[2]), 0.0))
            else:
                rows.append((kind, min(a[1], b[1]), 0.0, 0.0))
        return Compiled(
            rows=tuple(rows),
            inner=np.ascontiguousarray(np.concatenate([self.inner, other.inner])),
            outer=np.ascontiguousarray(np.concatenate([self.outer, other.outer])))

    @property
    def model(self) -> kernels.Model:
        """The kernels' :data:`~visloc.core.compiled.kernels.Model` ``(table, inner, outer)``."""
        table = np.array(self.rows, dtype=np.float64).reshape(len(self.rows), kernels.ROW)
        return table, self.inner, self.outer

    def args(self) -> tuple:
        """The model arguments of the kernels' batch functions (``(model,)``)."""
        return (self.model,)

    @property
    def fov_half(self) -> float:
        """The field of view's half-angle (radians; ``inf``: none)."""
        r = self.row(kernels.FOV)
        return math.inf if r is None else r[1]

    @property
    def directional(self) -> bool:
        """Whether the readings depend on who observes whom (a field of view, a bearing)."""
        return any(self.row(k) is not None for k in kernels.DIRECTIONAL)

    @property
    def per_reading(self) -> tuple[str, ...]:
        """The names of its per-reading conditions (``params=`` keys)."""
        return tuple(_READING[int(r[0])] for r in self.rows if int(r[0]) in _READING)

    def params_table(self, params, p: int) -> np.ndarray | None:
        """The kernels' per-reading parameters ``(p, c, 4)`` (NaN: none) of ``params``, a
        mapping name -> ``(p, 4)`` (:meth:`Separator.contract`); ``None`` without any."""
        names = self.per_reading
        if params is None or not names:
            return None
        out = np.full((p, len(self.rows), 4), np.nan)
        for c, r in enumerate(self.rows):
            name = _READING.get(int(r[0]))
            if name in params:
                out[:, c, :] = params[name]
        return out

    def contract(self, X, Y, seen, fov=None, params=None):
        """Compiled contraction of checked, finite pairs ``(p, 2, 2)`` by readings ``(p,)``;
        ``fov``: ``(axes, axes2, back)``, ``params``: per-reading parameters
        (:meth:`Separator._contract_checked`)."""
        COMPILED["calls"] += 1
        COMPILED["pairs"] += len(X)
        if self.directional and fov is None:
            raise ValueError("a field of view needs the observers' camera axes (axes=)")
        return kernels.contract_pairs(X, Y, np.ascontiguousarray(seen, dtype=np.bool_),
                                      self.model, rounds_to_nearest(),
                                      fov=fov if self.directional else None,
                                      params=self.params_table(params, len(X)))


class Separator:
    """Base of every separator: the pair of contractors of one condition for seeing.

    Examples
    --------
    A separator written in Python: "robot i sees robot j only if ``x_i <= x_j``" (its
    ``_holds`` and ``_fails`` get checked, finite ``(p, 2, 2)`` arrays; the closure of the
    strict ``x_i > x_j`` is a sound ``fails``).

    >>> class RightOf(Separator):
    ...     def _holds(self, X, Y):
    ...         X, Y = X.copy(), Y.copy()
    ...         X[:, 0, 1] = np.minimum(X[:, 0, 1], Y[:, 0, 1])
    ...         Y[:, 0, 0] = np.maximum(Y[:, 0, 0], X[:, 0, 0])
    ...         return X, Y
    ...     def _fails(self, X, Y):
    ...         X, Y = X.copy(), Y.copy()
    ...         X[:, 0, 0] = np.maximum(X[:, 0, 0], Y[:, 0, 0])
    ...         Y[:, 0, 1] = np.minimum(Y[:, 0, 1], X[:, 0, 1])
    ...         return X, Y
    >>> b1, b2 = [[0.0, 4.0], [0.0, 1.0]], [[1.0, 2.0], [0.0, 1.0]]
    >>> RightOf().holds(b1, b2)
    (array([[0., 2.],
           [0., 1.]]), array([[1., 2.],
           [0., 1.]]))
    >>> RightOf().fails(b1, b2)[0]
    array([[1., 4.],
           [0., 1.]])
    >>> RightOf().compiled, (RightOf() & MaxRange(2.5)).compiled
    (False, False)
    """

    #: The compiled form (built-in separators and their conjunctions), else ``None``.
    program: Compiled | None = None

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

    @property
    def directional(self) -> bool:
        """Whether a reading depends on who observes whom (a field of view): then
        :meth:`contract` needs the observers' ``axes``."""
        return self.program is not None and self.program.directional

    #: The separators a combination is made of (none for a single condition).
    parts: tuple[Separator, ...] = ()

    def axes(self, headings: np.ndarray) -> np.ndarray:
        """The camera axes ``(n, 2)`` of robots whose heading intervals are ``headings``
        ``(n, 2)`` (the mounting offsets of a field of view added, outward-rounded)."""
        return np.asarray(headings, dtype=np.float64)

    @property
    def per_reading(self) -> tuple[str, ...]:
        """The names of its per-reading conditions (``"bearing"``, ``"range"``): the keys
        of :meth:`contract`'s ``params``."""
        if self.program is not None:
            return self.program.per_reading
        return tuple(dict.fromkeys(n for p in self.parts for n in p.per_reading))

    def contract(self, b1, b2, seen, *, axes=None, back=None, axes2=None,
                 params=None) -> tuple[np.ndarray, np.ndarray]:
        """Contract each pair by its reading: ``seen[k]`` True → :meth:`holds`, else
        :meth:`fails`. ``seen`` is a bool scalar or ``(p,)``.

        A directional model needs ``axes`` ``(p, 2)``, the camera axis intervals of
        ``b1``'s robots (the observers; :meth:`axes`), and may take ``back`` ``(p,)`` int,
        ``b2``'s robots' readings about ``b1``'s (1, 0, -1 none), with their ``axes2``.
        ``params``: the per-reading parameters of its per-reading conditions
        (:attr:`per_reading`): a mapping name -> ``(p, 2)`` ``[lo, hi]`` of the reading of
        ``b1``'s robot about ``b2``'s (a bearing: also ``(p, 4)``, then the reverse
        reading's ``[lo, hi]``), or one such array when there is one such condition; NaN
        (or a name left out): no measurement, the condition is absent for that reading."""
        X, Y, finite = check_pairs(b1, b2)
        seen = np.broadcast_to(np.asarray(seen, dtype=bool), (len(X),))
        fov = self._fov_spec(len(X), axes, back, axes2)
        prm = self._params_spec(len(X), params)
        R1, R2 = X.copy(), Y.copy()
        f = np.flatnonzero(finite)
        if len(f):
            part = None
            if fov is not None:
                a1, a2, bk = fov
                part = (a1[f], None if a2 is None else a2[f], None if bk is None else bk[f])
            r1, r2 = self._contract_checked(X[f], Y[f], seen[f], part, _sub(prm, f))
            R1[f], R2[f] = r1, r2
        return restore_shape(R1, b1, b2), restore_shape(R2, b2, b1)

    def _fov_spec(self, p: int, axes, back, axes2):
        """The checked direction arguments of :meth:`contract` (``None``: symmetric)."""
        if not self.directional:
            return None
        if axes is None:
            raise ValueError(f"{self!r} is directional (a field of view): give the observers' "
                             "camera axes (axes=)")
        axes = np.broadcast_to(np.asarray(axes, dtype=np.float64), (p, 2))
        if back is not None:
            back = np.broadcast_to(np.asarray(back, dtype=np.int8), (p,))
            if axes2 is None and np.any(back >= 0):
                raise ValueError("back: the reverse readings need their observers' axes2")
            axes2 = None if axes2 is None else np.broadcast_to(
                np.asarray(axes2, dtype=np.float64), (p, 2))
        return axes, axes2, back

    def _params_spec(self, p: int, params) -> dict[str, np.ndarray] | None:
        """The checked ``params`` of :meth:`contract`: name -> float64 ``(p, 4)``."""
        if params is None:
            return None
        names = self.per_reading
        if not isinstance(params, dict):
            if len(names) != 1:
                raise ValueError(f"params: {self!r} has the per-reading conditions "
                                 f"{names or 'none'}: give a mapping name -> (p, 2) array")
            params = {names[0]: params}
        out = {}
        for name, v in params.items():
            if name not in names:
                raise ValueError(f"params.{name}: not a per-reading condition of {self!r} "
                                 f"(expected {', '.join(names) or 'none'})")
            a = np.asarray(v, dtype=np.float64)
            if a.ndim == 1:
                a = np.broadcast_to(a, (p, a.shape[0]))
            if a.shape not in ((p, 2), (p, 4)) or (name == "range" and a.shape[1] != 2):
                raise ValueError(f"params.{name}: expected ({p}, 2) [lo, hi]"
                                 f"{' or (p, 4)' if name == 'bearing' else ''}, got {a.shape}")
            full = np.full((p, 4), np.nan)
            full[:, :a.shape[1]] = a
            out[name] = full
        return out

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
        """Conjunction: holds ⇔ both hold (:class:`All`)."""
        return All([self, other])

    def __or__(self, other: Separator) -> Any:
        """Disjunction: holds ⇔ either holds (:class:`Any`)."""
        return Any([self, other])

    def __invert__(self) -> Separator:
        """Complement: holds ⇔ this fails (:class:`Not`; ``~~s`` is ``s``)."""
        return Not(self)

    # -- batch internals (checked, finite pairs) ------------------------------------------
    def _contract_checked(self, X, Y, seen, fov=None, params=None):
        """Pairs ``(p, 2, 2)`` contracted by their readings ``seen`` ``(p,)``; ``fov``
        (directional models): ``(axes, axes2, back)``, the observers' camera axes, and the
        reverse readings (``back``, -1 none) with their observers' axes (or ``None``);
        ``params``: name -> ``(p, 4)`` per-reading parameters (or ``None``)."""
        if self.program is not None:
            return self.program.contract(X, Y, seen, fov, params)
        axes = None if fov is None else fov[0]
        R1, R2 = self._one_way(X, Y, seen, axes, params)
        back = None if fov is None else fov[2]
        if back is not None and np.any(back >= 0):  # both readings hold: then the reverse
            b = np.flatnonzero(back >= 0)
            r2, r1 = self._one_way(R2[b], R1[b], back[b] == 1, fov[1][b],
                                   _sub(_reverse(params), b))
            R1[b], R2[b] = r1, r2
        return _canonical_pairs(R1, R2)

    def _one_way(self, X, Y, seen, axes, params=None):
        """The Python path: each pair by its reading (``X``'s robot about ``Y``'s; ``axes``
        ``(p, 2)`` the observers' camera axes, or ``None``): :meth:`_holds` where seen,
        :meth:`_fails` elsewhere. Combinations override it (their parts may be directional)."""
        R1, R2 = X.copy(), Y.copy()
        if seen.any():
            R1[seen], R2[seen] = self._holds(X[seen], Y[seen])
        if (~seen).any():
            R1[~seen], R2[~seen] = self._fails(X[~seen], Y[~seen])
        return _canonical_pairs(R1, R2)

    def _part_contract(self, X, Y, seen, axes, params=None):
        """This separator as a part of a combination: one-way readings, ``axes`` given to a
        directional part only, ``params`` to a part with per-reading conditions only."""
        names = self.per_reading
        mine = None if params is None or not names else {
            k: v for k, v in params.items() if k in names}
        return self._contract_checked(X, Y, seen, None if axes is None or not self.directional
                                      else (axes, None, None), mine)

    def sequential(self, boxes: np.ndarray, predicted: np.ndarray, I, J, seen,
                   frozen: np.ndarray, *, axes=None) -> list[tuple[int, int]]:
        """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])`` with
        readings ``seen[k]`` (robot ``I[k]`` about ``J[k]``), on ``boxes`` ``(n, 2, 2)`` in
        place, each pair seeing the boxes already contracted. An emptied box is reset to
        ``predicted`` and ``frozen``; returns the ``(k, robot)`` of each emptied box.
        ``axes`` ``(n, 2)``: every robot's camera axis (a directional model)."""
        I = np.asarray(I, dtype=np.int64)
        J = np.asarray(J, dtype=np.int64)
        seen = np.asarray(seen, dtype=np.bool_)
        if self.directional and axes is None:
            raise ValueError(f"{self!r} is directional (a field of view): give the robots' "
                             "camera axes (axes=)")
        if self.program is not None:
            COMPILED["calls"] += 1
            COMPILED["pairs"] += len(I)
            ev = np.zeros((2 * len(I), 2), dtype=np.int64)
            ne = kernels.paper_pass(boxes, predicted, I, J, seen, self.program.model,
                                    rounds_to_nearest(), frozen, ev,
                                    heads=axes if self.directional else None)
            return [(int(k), int(r)) for k, r in ev[:ne].tolist()]
        events = []
        for k, (i, j, s) in enumerate(zip(I.tolist(), J.tolist(), seen.tolist(), strict=True)):
            if frozen[i] or frozen[j]:
                continue
            fov = (axes[[i]], None, None) if self.directional else None
            r1, r2 = self._contract_checked(boxes[[i]], boxes[[j]], np.array([s]), fov)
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

    Examples
    --------
    A wall ``x = 2`` up to ``y = 0.9`` between two boxes:

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> wall = np.array([[[2.0, -5.0], [2.0, 0.9]]])
    >>> Occlusion(wall, wall).holds(b1, b2)  # seen: over the wall's top
    (array([[0. , 1. ],
           [0.7, 1. ]]), array([[3. , 4. ],
           [0.7, 1. ]]))
    >>> Occlusion(wall, wall).fails(b1, b2)  # not seen: nothing to remove
    (array([[0., 1.],
           [0., 1.]]), array([[3., 4.],
           [0., 1.]]))
    """

    def __init__(self, inner, outer, *, prune: bool = True, rounds: int = 1) -> None:
        self.inner = as_segments(inner, "inner")
        self.outer = as_segments(outer, "outer")
        self.prune = bool(prune)
        self.rounds = int(rounds)
        if self.rounds < 1:
            raise ValueError(f"rounds: expected an integer >= 1, got {rounds}")
        self.program = Compiled(rows=((kernels.OCCLUSION, float(self.prune),
                                       float(self.rounds), 0.0),),
                                inner=self.inner, outer=self.outer)

    def __repr__(self) -> str:
        return f"Occlusion(inner={len(self.inner)}, outer={len(self.outer)})"


class MaxRange(Separator):
    """A limited visibility range: ``holds`` ⇔ ``|x1 - x2| <= r`` (exact per pair up to the
    hull; :mod:`visloc.core.compiled.range`).

    Examples
    --------
    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> MaxRange(2.5).holds(b1, b2)
    (array([[0.5, 1. ],
           [0. , 1. ]]), array([[3. , 3.5],
           [0. , 1. ]]))
    """

    def __init__(self, r: float) -> None:
        r = float(r)
        if not (r > 0 and math.isfinite(r)):
            raise ValueError(f"max range: expected a finite r > 0 metres, got {r}")
        self.r = r
        self.program = Compiled(rows=((kernels.RANGE, r, 0.0, 0.0),))

    def __repr__(self) -> str:
        return f"MaxRange({self.r})"


class FieldOfView(Separator):
    """A camera's field of view: robot i sees robot j only if the bearing of ``x_j - x_i``
    lies within i's camera axis ``± half_angle`` (radians; the axis is i's heading, the
    compass interval of the step, plus ``mount``, in radians: one offset, or one per robot).
    Directional: :meth:`~Separator.contract` needs the observers' axes
    (:meth:`axes`). Exact per pair up to the hull, for cones wider than π too (their
    complement is the convex one; :mod:`visloc.core.compiled.fov`).

    A half-angle of at least ``math.pi`` (fl(π), a hair below π) is the whole circle, a
    360° camera (as ``--fov 360`` and the simulated sensor, whose bearings never exceed
    fl(π)): every bearing is inside, so "seen" removes nothing, "not seen" is impossible,
    and the camera is not directional.

    Examples
    --------
    A camera of half-angle 0.1 rad whose axis is 0.3 rad (the observer's heading interval
    plus ``mount``): ``x_j`` is seen between 0.2 and 0.4 rad from ``x_i``.

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> x1, x2 = FieldOfView(0.1).contract(b1, b2, True, axes=[0.3, 0.3])
    >>> x1.round(4), x2.round(4)
    (array([[0.    , 1.    ],
           [0.    , 0.5946]]), array([[3.    , 4.    ],
           [0.4054, 1.    ]]))
    >>> FieldOfView(0.1).contract(b1, b2, True, axes=[0.8, 0.8])[0]  # no such pair: empty
    array([[ inf, -inf],
           [ inf, -inf]])
    """

    def __init__(self, half_angle: float, mount=0.0) -> None:
        half = float(half_angle)
        if not (0 < half <= math.pi):
            raise ValueError(f"half_angle: expected 0 < half_angle <= pi radians, got {half}")
        m = _mount(mount)
        whole = half >= math.pi  # the whole circle: no condition at all
        self.half_angle = math.pi if whole else half
        self.mount = m
        self.program = Compiled() if whole else Compiled(rows=((kernels.FOV, half, 0.0, 0.0),))

    def axes(self, headings: np.ndarray) -> np.ndarray:
        return _turned(headings, self.mount)

    def __repr__(self) -> str:
        return f"FieldOfView({self.half_angle!r})"


class DetectionZone(Separator):
    """A guaranteed detection zone (DESIGN.md §10): the camera detects every subject within
    ``half_angle`` (radians; at least π: all around) of its axis (the heading interval plus
    ``mount``) and within ``r`` metres, when the line of sight is clear. It is the sensor's
    inner characterization, as E- is the map's: a detection may come from outside it, so
    ``holds`` (seen) removes nothing; ``fails`` (not seen) leaves the subject outside the
    zone: the hull of outside the cone (:class:`FieldOfView`'s ``fails``) and beyond ``r``
    (:class:`MaxRange`'s ``fails``). With the other conditions, ``MaxRange(R) &
    FieldOfView(α) & DetectionZone(β, r)`` (``β <= α``, ``r <= R``): seen proves the outer
    cone and range, not seen only that the subject is out of the zone (or hidden).
    Directional.

    Examples
    --------
    Not seen by a camera facing +x (axis ``[0, 0]``) that detects everything within 30° and
    2 m: the subject's box, 1-3 m ahead on the axis, keeps only its part beyond 2 m.

    >>> b1, b2 = np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([[1.0, 3.0], [-0.1, 0.1]])
    >>> zone = DetectionZone(math.radians(30), 2.0)
    >>> zone.contract(b1, b2, False, axes=[0.0, 0.0])[1].round(4)
    array([[ 1.9975,  3.    ],
           [-0.1   ,  0.1   ]])
    >>> zone.contract(b1, b2, True, axes=[0.0, 0.0])[1]  # seen: nothing removed
    array([[ 1. ,  3. ],
           [-0.1,  0.1]])
    """

    def __init__(self, half_angle: float, r: float, mount=0.0) -> None:
        half, r = float(half_angle), float(r)
        if not (0 < half <= math.pi):
            raise ValueError(f"half_angle: expected 0 < half_angle <= pi radians, got {half}")
        if not (0 < r < math.inf):
            raise ValueError(f"r: expected a finite range > 0 metres, got {r}")
        self.half_angle = math.pi if half >= math.pi else half
        self.r = r
        self.mount = _mount(mount)
        self.program = Compiled(rows=((kernels.ZONE, math.inf if half >= math.pi else half,
                                       r, 0.0),))

    def axes(self, headings: np.ndarray) -> np.ndarray:
        return _turned(headings, self.mount)

    def __repr__(self) -> str:
        return f"DetectionZone({self.half_angle!r}, {self.r!r})"


def _turned(headings, mount) -> np.ndarray:
    """Heading intervals ``(..., 2)`` turned by ``mount`` (outward-rounded)."""
    h = np.asarray(headings, dtype=np.float64)
    if not np.any(mount):
        return h
    m = np.broadcast_to(mount, h.shape[:-1])
    return np.stack([add_down(h[..., 0], m), add_up(h[..., 1], m)], axis=-1)


def _mount(mount) -> np.ndarray:
    m = np.asarray(mount, dtype=np.float64)
    if m.ndim > 1 or not np.all(np.isfinite(m)):
        raise ValueError(f"mount: expected a finite angle (radians) or one per robot, "
                         f"got {mount!r}")
    return m


class MeasuredBearing(Separator):
    """A measured bearing (DESIGN.md §10), a per-reading condition: robot i sees robot j at a
    bearing within ``[lo, hi]`` (radians, per reading: ``params``) of i's camera axis (its
    heading interval plus ``mount``). ``holds``: ``x_j − x_i`` in the cone
    ``θ_lo + lo .. θ_hi + hi`` (the field-of-view kernels of :mod:`visloc.core.compiled.fov`, via
    :mod:`visloc.core.compiled.measured`); ``fails``: outside ``θ_hi + lo .. θ_lo + hi``. A reading
    without a measurement (NaN) leaves the condition out (holds: nothing removed, fails:
    empty). The estimator applies it to "seen" readings only (a detection's bearing).

    Examples
    --------
    A detection at a bearing in ``[0.2, 0.4]`` rad from a camera axis in ``[-0.01, 0.01]``:

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> x1, x2 = MeasuredBearing().contract(b1, b2, True, axes=[-0.01, 0.01],
    ...                                     params=[0.2, 0.4])
    >>> x1.round(4), x2.round(4)
    (array([[0.    , 1.    ],
           [0.    , 0.6154]]), array([[3.    , 4.    ],
           [0.3846, 1.    ]]))
    """

    def __init__(self, mount=0.0) -> None:
        self.mount = _mount(mount)
        self.program = Compiled(rows=((kernels.BEARING, 0.0, 0.0, 0.0),))

    def axes(self, headings: np.ndarray) -> np.ndarray:
        return _turned(headings, self.mount)

    def __repr__(self) -> str:
        return "MeasuredBearing()"


class MeasuredRange(Separator):
    """A measured range (DESIGN.md §10), a per-reading condition: ``lo <= |x_j − x_i| <= hi``
    (metres, per reading: ``params``), the holds side of a max range ``hi`` and the fails
    side of a max range ``lo`` (the range kernels, :mod:`visloc.core.compiled.range`);
    ``fails``: the
    hull of ``|x_j − x_i| <= lo`` and ``>= hi``. Symmetric. A reading without a measurement
    (NaN) leaves the condition out. The estimator applies it to "seen" readings only.

    Examples
    --------
    A detection at a range in ``[3.5, 4]`` metres:

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> x1, x2 = MeasuredRange().contract(b1, b2, True, params=[3.5, 4.0])
    >>> x1.round(4), x2.round(4)
    (array([[0.    , 0.6459],
           [0.    , 1.    ]]), array([[3.3541, 4.    ],
           [0.    , 1.    ]]))
    """

    def __init__(self) -> None:
        self.program = Compiled(rows=((kernels.RING, 0.0, 0.0, 0.0),))

    def __repr__(self) -> str:
        return "MeasuredRange()"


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


def _camera(parts: list[Separator]) -> Separator | None:
    """The one directional part (the camera whose axes a combination takes), or ``None``;
    ValueError for two cameras of different mounts (a model has one camera axis per robot)."""
    cams = [p for p in parts if p.directional]
    for c in cams[1:]:
        if not np.array_equal(np.asarray(c.axes(np.zeros((1, 2)))),
                              np.asarray(cams[0].axes(np.zeros((1, 2))))):
            raise ValueError("a model has one camera axis per robot: its fields of view "
                             "need the same mount")
    return cams[0] if cams else None


class _Combination(Separator):
    """A separator made of others (:attr:`parts`), on the Python path unless compiled."""

    #: Whether a part of the same kind is flattened into this one (associativity).
    _flat = True

    def __init__(self, parts) -> None:
        flat: list[Separator] = []
        for c in parts:
            c = _as_separator(c)
            flat.extend(c.parts if self._flat and type(c) is type(self) else [c])
        if not flat:
            raise ValueError("a visibility model needs at least one condition")
        self.parts = tuple(flat)
        self._cam = _camera(flat)

    @property
    def directional(self) -> bool:
        return self._cam is not None

    def axes(self, headings: np.ndarray) -> np.ndarray:
        if self._cam is not None:
            return self._cam.axes(headings)
        return np.asarray(headings, dtype=np.float64)


def _alive(X, Y):
    return np.all(X[:, :, 0] <= X[:, :, 1], axis=-1) & np.all(Y[:, :, 0] <= Y[:, :, 1], axis=-1)


def _reverse(params):
    """The per-reading parameters of the reverse readings: a bearing's two halves swapped
    (a range is the pair's, both ways)."""
    if params is None:
        return None
    return {k: (v[:, [2, 3, 0, 1]] if k == "bearing" else v) for k, v in params.items()}


def _in_turn(parts, X, Y, seen, axes, params=None):
    """Each part's contraction by ``seen`` (a bool) applied in turn (a conjunction of the
    parts' sets), an emptied pair dropping out."""
    X, Y = X.copy(), Y.copy()
    alive = np.ones(len(X), dtype=bool)
    for c in parts:
        a = np.flatnonzero(alive)
        if not len(a):
            break
        X[a], Y[a] = c._part_contract(X[a], Y[a], np.full(len(a), seen), _sub(axes, a),
                                      _sub(params, a))
        alive[a] = _alive(X[a], Y[a])
    return _canonical_pairs(X, Y)


def _hull_of(parts, X, Y, seen, axes, params=None):
    """The hull of the union of the parts' contractions by ``seen`` (a bool)."""
    out1, out2 = empty_boxes(len(X)), empty_boxes(len(X))
    for c in parts:
        r1, r2 = c._part_contract(X, Y, np.full(len(X), seen), axes, params)
        out1, out2 = hull(out1, r1), hull(out2, r2)
    return _canonical_pairs(out1, out2)


def _sub(axes, idx):
    """``axes[idx]`` (each array's, for a mapping), or ``None``."""
    if axes is None:
        return None
    if isinstance(axes, dict):
        return {k: v[idx] for k, v in axes.items()}
    return axes[idx]


def _by_reading(X, Y, seen, axes, params, holds, fails):
    """``holds(X, Y, axes, params)`` on the pairs seen, ``fails`` on the others."""
    R1, R2 = X.copy(), Y.copy()
    for want, fn in ((True, holds), (False, fails)):
        k = np.flatnonzero(seen == want)
        if len(k):
            R1[k], R2[k] = fn(X[k], Y[k], _sub(axes, k), _sub(params, k))
    return R1, R2


class All(_Combination):
    """Conjunction: seen ⇔ every part holds; not seen ⇔ some part fails.

    ``holds`` applies each part's ``holds`` in turn; ``fails`` is the hull of the union of the
    parts' ``fails``. A conjunction of built-ins is compiled as one :class:`Compiled` table.

    Examples
    --------
    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> wall = np.array([[[2.0, -5.0], [2.0, 0.9]]])
    >>> model = MaxRange(2.5) & Occlusion(wall, wall)  # All([MaxRange(2.5), Occlusion(...)])
    >>> model, model.compiled
    (MaxRange(2.5) & Occlusion(inner=1, outer=1), True)
    >>> model.holds(b1, b2)
    (array([[0.5, 1. ],
           [0.7, 1. ]]), array([[3. , 3.5],
           [0.7, 1. ]]))
    """

    def __init__(self, conditions) -> None:
        super().__init__(conditions)
        programs = [p.program for p in self.parts]
        self.program = None
        if all(p is not None for p in programs):
            prog = programs[0]
            for p in programs[1:]:
                prog = prog & p
            self.program = prog

    @property
    def conditions(self) -> list[Separator]:
        """The parts (the name used by visloc 0.1)."""
        return list(self.parts)

    @property
    def directional(self) -> bool:
        if self.program is not None:
            return self.program.directional
        return self._cam is not None

    @classmethod
    def occlusion(cls, inner, outer, *, prune: bool = True, rounds: int = 1) -> All:
        """The paper's model: visibility is a clear line of sight, nothing else."""
        return cls([Occlusion(inner, outer, prune=prune, rounds=rounds)])

    def _one_way(self, X, Y, seen, axes, params=None):
        return _by_reading(X, Y, seen, axes, params,
                           lambda x, y, a, m: _in_turn(self.parts, x, y, True, a, m),
                           lambda x, y, a, m: _hull_of(self.parts, x, y, False, a, m))

    def __repr__(self) -> str:
        return " & ".join(repr(c) for c in self.parts)


class Any(_Combination):
    """Disjunction: holds ⇔ some part holds; fails ⇔ every part fails.

    ``holds`` is the hull of the union of the parts' ``holds``; ``fails`` applies each part's
    ``fails`` in turn (the dual of :class:`All`). Runs on the Python path (each part compiled
    or not).

    Examples
    --------
    Seen within 2.5 m *or* over the wall: the hull of ``[0.5, 1] x [0, 1]`` (in range) and
    ``[0, 1] x [0.7, 1]`` (over the wall) removes nothing from ``[x1]``.

    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> wall = np.array([[[2.0, -5.0], [2.0, 0.9]]])
    >>> either = MaxRange(2.5) | Occlusion(wall, wall)
    >>> either, either.compiled
    ((MaxRange(2.5) | Occlusion(inner=1, outer=1)), False)
    >>> either.holds(b1, b2)[0]
    array([[0., 1.],
           [0., 1.]])
    """

    def _one_way(self, X, Y, seen, axes, params=None):
        return _by_reading(X, Y, seen, axes, params,
                           lambda x, y, a, m: _hull_of(self.parts, x, y, True, a, m),
                           lambda x, y, a, m: _in_turn(self.parts, x, y, False, a, m))

    def __repr__(self) -> str:
        return "(" + " | ".join(repr(c) for c in self.parts) + ")"


class Not(_Combination):
    """Complement: holds ⇔ the part fails (its ``holds`` and ``fails`` swapped).

    Examples
    --------
    >>> b1, b2 = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[3.0, 4.0], [0.0, 1.0]])
    >>> far = ~MaxRange(2.5)  # seen only beyond 2.5 m
    >>> far.fails(b1, b2)  # MaxRange(2.5).holds
    (array([[0.5, 1. ],
           [0. , 1. ]]), array([[3. , 3.5],
           [0. , 1. ]]))
    >>> ~far
    MaxRange(2.5)
    """

    _flat = False

    def __init__(self, part) -> None:
        super().__init__([part])

    @property
    def part(self) -> Separator:
        return self.parts[0]

    def __invert__(self) -> Separator:
        return self.part

    def _one_way(self, X, Y, seen, axes, params=None):
        return self.part._part_contract(X, Y, ~seen, axes, params)

    def __repr__(self) -> str:
        return f"~{self.part!r}"


#: The observation model of a team: a conjunction of conditions (the name used by visloc 0.1).
VisibilityModel = All
