"""The visibility contractor C_V and the non-visibility contractor C_notV (DESIGN.md s. 4).

Both take boxes ``b1``, ``b2`` of shape ``(2, 2)`` or ``(p, 2, 2)`` (``p`` pairs at once) and
segments ``(m, 2, 2)``, are vectorized over pairs and segments, and are symmetric: ``[x1]`` is
contracted using ``[x2]``, then ``[x2]`` using the contracted ``[x1]``.

- :func:`contract_visible` (paper Algorithm 1, Algorithm 2 line 7): the pair sees each other,
  so ``Seg(x1, x2)`` crosses no segment of ``E-``. Per segment, ``x1`` must lie outside the
  umbra ``U = ∩_v NV(v)`` over the vertices ``v`` of ``[x2]``: ``[x1] \\ U`` is the union of
  ``[x1]`` cut by the 12 closed complements of the half-planes of the ``NV(v)`` (eq. 22-23);
  results are intersected over segments.
- :func:`contract_hidden` (Algorithm 2 line 9): the pair does not see each other, so
  ``Seg(x1, x2)`` crosses at least one segment of ``E+``: ``x1`` lies in the penumbra
  ``P = ∪_{b in [x2]} NV(b)``. On each side ``σ`` of the segment's line ``L`` that ``[x2]``
  reaches, ``[x1] ∩ P`` is covered by the convex pieces
  ``σ orient(e1, e2, x) <= 0, σ orient(e1, q, x) <= 0, σ orient(e2, q', x) >= 0`` over vertex
  pairs ``(q, q')`` of the polygon ``[x2] ∩ side σ``. On the far side of ``L`` only one
  vertex matters for each condition (the one of least angle from ``e1 -> e2`` for ``q``, of
  greatest angle seen from ``e2`` for ``q'``; a chord of ``[x2]`` along ``L`` can make a
  condition hold outright), so each side gives about one convex piece, clipped exactly
  (:func:`visloc.hc4.contract_polygon`): the result is exact for one segment up to the hull.
  Results are joined by the hull of the union over segments. A segment that ``[x2]``
  touches blocks every ``x1`` (any ``x1`` is consistent), and the points of ``[x1]`` on the
  segment are kept.

Pruning (exact, DESIGN.md end of s. 4): a segment that misses the convex hull of
``[x1] ∪ [x2]`` leaves C_V's result unchanged and contributes nothing to C_notV's union.
:func:`candidates` finds the segments that may meet it by separating-axis tests (the two box
axes, the segment's normal and the two bridge edges of the hull); it only ever keeps too many.
C_notV's result is defined over candidate segments, so pruned and unpruned paths are identical.
"""

from __future__ import annotations

import os

import numpy as np

from .environment import as_segments
from .geometry import _diff, orient_coef, orient_sign, segment_boxes, signed, vertices
from .hc4 import contract_halfplane, contract_polygon
from .interval import (
    INF,
    empty_boxes,
    hull,
    hull_reduce,
    iadd,
    idiv,
    imul,
    intersect,
    interval,
    is_empty,
    isub,
    rounds_to_nearest,
)

__all__ = ["contract_visible", "contract_hidden", "candidates", "set_backend", "get_backend",
           "BACKENDS"]

_EMPTY = np.array([[INF, -INF], [INF, -INF]])


def _pairs(b1, b2):
    b1 = np.asarray(b1, dtype=np.float64)
    b2 = np.asarray(b2, dtype=np.float64)
    for name, b in (("b1", b1), ("b2", b2)):
        if b.ndim not in (2, 3) or b.shape[-2:] != (2, 2):
            raise ValueError(f"{name}: expected a box (2, 2) or boxes (p, 2, 2) "
                             f"([axis, lower/upper]), got shape {b.shape}")
    single = b1.ndim == 2
    b1 = b1.reshape(-1, 2, 2)
    b2 = b2.reshape(-1, 2, 2)
    if b1.shape != b2.shape:
        raise ValueError(f"b1 and b2 must have the same shape (p, 2, 2), got {b1.shape} "
                         f"and {b2.shape}")
    return b1, b2, single


def _support(boxes, n):
    """Min and max of ``n · v`` over boxes ``(..., 2, 2)`` for directions ``n`` ``(..., 2)``."""
    nx, ny = n[..., 0], n[..., 1]
    xlo, xhi = boxes[..., 0, 0], boxes[..., 0, 1]
    ylo, yhi = boxes[..., 1, 0], boxes[..., 1, 1]
    mx = np.where(nx > 0, nx * xhi, nx * xlo) + np.where(ny > 0, ny * yhi, ny * ylo)
    mn = np.where(nx > 0, nx * xlo, nx * xhi) + np.where(ny > 0, ny * ylo, ny * yhi)
    return mn, mx


def candidates(b1, b2, segments) -> np.ndarray:
    """Boolean ``(p, m)``: segment ``k`` may meet the convex hull of ``[x1_i] ∪ [x2_i]``.

    False only when a separating axis is found with a margin far above rounding error, so a
    segment that meets the hull is always kept (the test is conservative, never unsound).
    """
    X, Y, _ = _pairs(b1, b2)
    segs = as_segments(segments)
    p, m = len(X), len(segs)
    if p == 0 or m == 0:
        return np.zeros((p, m), dtype=bool)
    # a margin far above rounding error, per pair (so a pair's result never depends on the
    # other pairs of the batch)
    scale = 1.0 + np.maximum(np.maximum(np.abs(X).max(axis=(1, 2)), np.abs(Y).max(axis=(1, 2))),
                             np.abs(segs).max())
    tol = 1e-9 * scale
    U = np.stack([np.minimum(X[..., 0], Y[..., 0]), np.maximum(X[..., 1], Y[..., 1])], -1)
    sb = segment_boxes(segs)
    tp = tol[:, None]
    keep = ((sb[None, :, 0, 0] <= U[:, None, 0, 1] + tp)
            & (sb[None, :, 0, 1] >= U[:, None, 0, 0] - tp)
            & (sb[None, :, 1, 0] <= U[:, None, 1, 1] + tp)
            & (sb[None, :, 1, 1] >= U[:, None, 1, 0] - tp))
    pi, si = np.nonzero(keep)
    if len(pi) == 0:
        return keep
    e1, e2 = segs[si, 0], segs[si, 1]
    Xc, Yc = X[pi], Y[pi]

    def separated(n):
        """Axis ``n`` (c, 2) separates the segment from both boxes."""
        t = tol[pi] * (np.abs(n[..., 0]) + np.abs(n[..., 1]))
        a1, b1_ = _support(Xc, n)
        a2, b2_ = _support(Yc, n)
        lo = np.minimum(a1, a2)
        hi = np.maximum(b1_, b2_)
        s1 = n[..., 0] * e1[..., 0] + n[..., 1] * e1[..., 1]
        s2 = n[..., 0] * e2[..., 0] + n[..., 1] * e2[..., 1]
        return (np.maximum(s1, s2) < lo - t) | (np.minimum(s1, s2) > hi + t)

    d = e2 - e1
    sep = separated(np.stack([-d[:, 1], d[:, 0]], -1))
    # bridge edges of conv(X ∪ Y): join same-type corners, chosen by the centre offset
    c = 0.5 * (Yc[..., 1] + Yc[..., 0]) - 0.5 * (Xc[..., 1] + Xc[..., 0])
    same = (c[:, 0] * c[:, 1]) >= 0
    for first in (True, False):
        # same-sign offsets: upper-left and lower-right corners; otherwise the other diagonal
        cx = np.where(same, 0 if first else 1, 1 if first else 0)
        cy = np.where(same, 1 if first else 0, 1 if first else 0)
        r = np.arange(len(pi))
        P1 = np.stack([Xc[r, 0, cx], Xc[r, 1, cy]], -1)
        P2 = np.stack([Yc[r, 0, cx], Yc[r, 1, cy]], -1)
        dd = P2 - P1
        sep |= separated(np.stack([-dd[:, 1], dd[:, 0]], -1))
    keep[pi[sep], si[sep]] = False
    return keep


def _reduce_per_pair(p, pi, res, how):
    """Hull (``how='hull'``) or intersection of candidate results ``res`` grouped by pair.

    ``pi`` is sorted. Pairs without any candidate get the empty box (hull) or are absent
    (intersection: caller keeps its own box). Returns ``(boxes (p, 2, 2), has (p,))``.
    """
    out = empty_boxes(p)
    has = np.zeros(p, dtype=bool)
    if len(pi) == 0:
        return out, has
    starts = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])
    if how == "hull":
        lo = np.minimum.reduceat(res[:, :, 0], starts, axis=0)
        hi = np.maximum.reduceat(res[:, :, 1], starts, axis=0)
    else:
        lo = np.maximum.reduceat(res[:, :, 0], starts, axis=0)
        hi = np.minimum.reduceat(res[:, :, 1], starts, axis=0)
    out[pi[starts]] = np.stack([lo, hi], -1)
    has[pi[starts]] = True
    return out, has


# ----------------------------------------------------------------------------------- C_V
def _visible_side_numpy(X, Y, e1, e2) -> np.ndarray:
    """``[X] \\ U`` hull for one segment per row: ``X, Y`` ``(c, 2, 2)``, ``e1, e2`` ``(c, 2)``.

    With ``ζ = sign orient(e1, e2, v)`` for a vertex ``v`` of ``[Y]``, the closed complements of
    ``NV(v)``'s half-planes are ``ζ orient(e1, e2, x) >= 0``, ``ζ orient(v, e1, x) <= 0`` and
    ``ζ orient(v, e2, x) >= 0`` (Algorithm 1, lines 4-6). Where a vertex lies on ``L`` (sign not
    certain), nothing is removed.
    """
    V = vertices(Y)                                          # (c, 4, 2)
    E1 = e1[:, None, :]
    E2 = e2[:, None, :]
    zeta = orient_sign(E1, E2, V)                            # (c, 4): sign of o(e1,e2,v)
    sure = np.all(zeta != 0, axis=1)
    L = np.broadcast_to(orient_coef(e1, e2)[:, None], (len(X), 4, 3, 2))
    coef = np.stack([signed(L, -zeta),                       # ζ o(e1,e2,x) >= 0
                     signed(orient_coef(V, E1), zeta),       # ζ o(v,e1,x) <= 0
                     signed(orient_coef(V, E2), -zeta)],     # ζ o(v,e2,x) >= 0
                    axis=2).reshape(len(X), 12, 3, 2)
    res = hull_reduce(contract_halfplane(X[:, None], coef), axis=1)
    return np.where(sure[:, None, None], res, X)


# ------------------------------------------------------------------------------- backends
def _load_kernels():
    if os.environ.get("VISLOC_BACKEND", "").lower() == "numpy":
        return None
    try:
        from . import _kernels
    except ImportError:  # Numba is optional (visloc[fast])
        return None
    return _kernels


_KERNELS = _load_kernels()
BACKENDS = ("numba", "numpy") if _KERNELS is not None else ("numpy",)
_backend = BACKENDS[0]


def set_backend(name: str) -> None:
    """Choose how per-segment rows are computed: ``"numba"`` (compiled kernels, the default
    when Numba is installed) or ``"numpy"`` (vectorized NumPy). Both give identical boxes;
    the environment variable ``VISLOC_BACKEND=numpy`` selects NumPy at import."""
    global _backend
    if name not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {name!r}")
    _backend = name


_warm = False


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the Numba kernels now, on tiny inputs, so
    that the first timed iteration does not pay for it. A no-op on the NumPy backend."""
    global _warm
    if _warm or _backend != "numba":
        return
    box = np.array([[[0.0, 1.0], [0.0, 1.0]]])
    far = box + 3.0
    seg = np.array([[[2.0, -1.0], [2.0, 5.0]]])
    e1, e2 = seg[:, 0].copy(), seg[:, 1].copy()
    _KERNELS.hidden_rows(box, far, e1, e2, True)
    _KERNELS.visible_rows(box, far, e1, e2, True)
    pairs = np.concatenate([box, far])
    for seen in (True, False):
        _KERNELS.contract_pairs(box, far, np.array([seen]), seg, seg, True)
    _KERNELS.paper_pass(pairs.copy(), pairs.copy(), np.array([0, 1]), np.array([1, 0]),
                        np.array([True, False]), seg, seg, True, np.zeros(2, np.bool_),
                        np.zeros((4, 2), np.int64))
    _warm = True


def get_backend() -> str:
    """The backend in use (see :func:`set_backend`)."""
    return _backend


def _rows(X, Y, e1, e2):
    return (np.ascontiguousarray(X, dtype=np.float64), np.ascontiguousarray(Y, dtype=np.float64),
            np.ascontiguousarray(e1, dtype=np.float64), np.ascontiguousarray(e2, dtype=np.float64))


def _visible_side(X, Y, e1, e2) -> np.ndarray:
    if len(X) == 0:
        return np.zeros((0, 2, 2))
    if _backend == "numba":
        return _KERNELS.visible_rows(*_rows(X, Y, e1, e2), rounds_to_nearest())
    return _visible_side_numpy(X, Y, e1, e2)


def _hidden_side(X, Y, e1, e2) -> np.ndarray:
    if len(X) == 0:
        return np.zeros((0, 2, 2))
    if _backend == "numba":
        return _KERNELS.hidden_rows(*_rows(X, Y, e1, e2), rounds_to_nearest())
    return _hidden_side_numpy(X, Y, e1, e2)


def _hull_staged(X, Y, p_, s_, segs, side):
    """Hull over candidate rows, likely blockers first: a union with a member equal to ``[x]``
    is ``[x]``, so once a segment crossing the line between the box centres gives back the
    whole box, the pair's other segments need not be computed (same result, less work)."""
    e1, e2 = segs[s_, 0], segs[s_, 1]
    c1 = 0.5 * (X[p_, :, 0] + X[p_, :, 1])
    c2 = 0.5 * (Y[p_, :, 0] + Y[p_, :, 1])
    first = ((orient_sign(c1, c2, e1) * orient_sign(c1, c2, e2) <= 0)
             & (orient_sign(e1, e2, c1) * orient_sign(e1, e2, c2) <= 0))
    f = np.flatnonzero(first)
    res1 = side(X[p_[f]], Y[p_[f]], e1[f], e2[f])
    whole = np.zeros(len(X), dtype=bool)
    whole[p_[f][np.all(res1 == X[p_[f]], axis=(1, 2))]] = True
    g = np.flatnonzero(~first & ~whole[p_])
    res2 = side(X[p_[g]], Y[p_[g]], e1[g], e2[g])
    r1, has1 = _reduce_per_pair(len(X), p_[f], res1, "hull")
    r2, has2 = _reduce_per_pair(len(X), p_[g], res2, "hull")
    return hull(r1, r2), has1 | has2


def _phase(X, Y, pi, si, segs, side, how, active, keep=None):
    """Contract ``X`` (all pairs) from ``Y`` over the candidate rows of the ``active`` pairs
    (rows outside ``keep``, if given, are computed and then counted as empty)."""
    rows = np.flatnonzero(active[pi])
    p_, s_ = pi[rows], si[rows]
    if how == "hull" and keep is None:
        r, has = _hull_staged(X, Y, p_, s_, segs, side)
    else:
        res = side(X[p_], Y[p_], segs[s_, 0], segs[s_, 1])
        if keep is not None:
            res = np.where(keep[rows][:, None, None], res, _EMPTY)
        r, has = _reduce_per_pair(len(X), p_, res, how)
    out = X.copy()
    if how == "hull":  # the union over candidate segments; no candidate: empty
        out[active] = intersect(X[active], r[active])
    else:              # the intersection over candidate segments; no candidate: unchanged
        out[has] = intersect(X[has], r[has])
    return out


def _contract_pairs(X, Y, pi, si, segs, side, how, rounds, keep=None):
    """Alternate the ``[x1]`` and ``[x2]`` phases, repeating for the pairs that changed."""
    active = np.ones(len(X), dtype=bool)
    for _ in range(max(1, rounds)):
        X1 = _phase(X, Y, pi, si, segs, side, how, active, keep)
        active &= ~is_empty(X1)
        Y1 = _phase(Y, X1, pi, si, segs, side, how, active, keep)
        dead = is_empty(X1) | is_empty(Y1)
        X1[dead] = _EMPTY
        Y1[dead] = _EMPTY
        changed = np.any(X1 != X, axis=(1, 2)) | np.any(Y1 != Y, axis=(1, 2))
        X, Y = X1, Y1
        active = changed & ~dead
        if not active.any():
            break
    return X, Y


def contract_visible(b1, b2, segments, *, prune: bool = True, rounds: int = 8):
    """C_V: contract ``([x1], [x2])`` knowing ``x1`` sees ``x2`` (no segment is crossed).

    ``b1``, ``b2``: ``(2, 2)`` or ``(p, 2, 2)``; ``segments``: ``(m, 2, 2)`` inner segments.
    ``[x1]`` is contracted by every segment and the results intersected, then ``[x2]`` from the
    new ``[x1]``; this is repeated for the pairs that changed, at most ``rounds`` times (each
    segment then sees the boxes the others contracted, which the single pass misses).
    Returns the contracted ``(b1, b2)`` (same shapes); an empty result (``is_empty``) means no
    pair of points in the boxes sees each other.
    """
    X, Y, single = _pairs(b1, b2)
    segs = as_segments(segments)
    if len(X) and len(segs):
        mask = candidates(X, Y, segs) if prune else np.ones((len(X), len(segs)), dtype=bool)
        pi, si = np.nonzero(mask)
        X, Y = _contract_pairs(X, Y, pi, si, segs, _visible_side, "meet", rounds)
    return (X[0], Y[0]) if single else (X, Y)


# ------------------------------------------------------------------------------- C_notV
def _chord(B, e1, d):
    """Enclosure ``(t0, t1)`` of ``{t : e1 + t d ∈ B}`` (empty where ``t0 > t1``).

    ``B`` ``(c, 2, 2)`` boxes, ``e1`` ``(c, 2)`` points, ``d`` ``(c, 2, 2)`` intervals enclosing
    ``e2 - e1``; interval division keeps it sound (a clipped line, Liang-Barsky style).
    """
    t0 = np.full(len(B), -INF)
    t1 = np.full(len(B), INF)
    for axis in (0, 1):
        num = isub(B[:, axis], interval(e1[:, axis]))
        t = idiv(num, d[:, axis])
        flat = (d[:, axis, 0] == 0) & (d[:, axis, 1] == 0)
        off = flat & ((num[:, 0] > 0) | (num[:, 1] < 0))     # e1 outside the slab
        t0 = np.where(flat, np.where(off, INF, t0), np.maximum(t0, t[:, 0]))
        t1 = np.where(flat, np.where(off, -INF, t1), np.minimum(t1, t[:, 1]))
    return t0, t1


def _hidden_side_numpy(X, Y, e1, e2) -> np.ndarray:
    """Hull of ``[X] ∩ P`` for one segment per row (``P`` the penumbra of ``[Y]``).

    With ``Pσ = [Y] ∩ side σ`` (a convex polygon: the box corners on side ``σ`` and the chord
    ``[Y] ∩ L``), ``x`` on the far side is hidden from some ``b ∈ Pσ`` iff some vertex ``q`` of
    ``Pσ`` has ``σ o(e1, q, x) <= 0`` and some vertex ``q'`` has ``σ o(e2, q', x) >= 0`` (``Pσ``
    is convex and the two outer regions of the cone are apart). Within the far side each
    condition reduces to one extreme vertex: the corner of least angle from ``e1 -> e2`` (for
    ``q``), of greatest angle seen from ``e2`` (for ``q'``); a chord beyond ``e2`` (resp. before
    ``e1``) makes the first (resp. second) condition hold outright. Where rounding leaves the
    extreme uncertain, every candidate corner is kept. Each side thus gives about one convex
    piece, clipped exactly.
    """
    c = len(X)
    L = orient_coef(e1, e2)                                           # (c, 3, 2)
    d = np.stack([_diff(e2[:, 0], e1[:, 0]), _diff(e2[:, 1], e1[:, 1])], axis=1)
    degenerate = np.all(e1 == e2, axis=1)
    ty0, ty1 = _chord(Y, e1, d)
    chord = ty0 <= ty1
    y_on_s = (np.maximum(ty0, 0.0) <= np.minimum(ty1, 1.0)) | degenerate
    tx0, tx1 = _chord(X, e1, d)
    tx0, tx1 = np.maximum(tx0, 0.0), np.minimum(tx1, 1.0)
    t = interval(tx0, np.maximum(tx0, tx1))
    x_on_s = np.stack([iadd(interval(e1[:, k]), imul(t, d[:, k])) for k in (0, 1)], axis=1)
    x_on_s = intersect(x_on_s, X)
    x_on_s = np.where((tx0 <= tx1)[:, None, None], x_on_s, _EMPTY)

    V = vertices(Y)                                                   # (c, 4, 2)
    side = orient_sign(e1[:, None], e2[:, None], V)                   # (c, 4)
    S1 = orient_sign(e1[:, None, None], V[:, :, None], V[:, None, :])  # (c, 4, 4)
    S2 = orient_sign(e2[:, None, None], V[:, :, None], V[:, None, :])
    triv1 = chord & (ty1 > 1)                                         # chord beyond e2
    triv2 = chord & (ty0 < 0)                                         # chord before e1
    live = []
    for sigma in (1, -1):
        possible = side != -sigma                                     # maybe on side σ
        sure = side == sigma                                          # surely on side σ
        ext1 = possible & np.all(~sure[:, None, :] | (sigma * S1 != -1), axis=2)
        ext2 = possible & np.all(~sure[:, None, :] | (sigma * S2 != 1), axis=2)
        l1 = np.concatenate([ext1 & ~triv1[:, None], triv1[:, None]], axis=1)    # (c, 5)
        l2 = np.concatenate([ext2 & ~triv2[:, None], triv2[:, None]], axis=1)
        live.append(l1[:, :, None] & l2[:, None, :])
    live = np.stack(live, axis=1) & ~(y_on_s | degenerate)[:, None, None, None]  # (c,2,5,5)
    ci, si, a, b = np.nonzero(live)
    sigma = np.where(si == 0, 1, -1)
    E1, E2, Vc = e1[ci], e2[ci], V[ci]
    trivial = np.zeros((len(ci), 3, 2))
    q1 = Vc[np.arange(len(ci)), np.minimum(a, 3)]
    q2 = Vc[np.arange(len(ci)), np.minimum(b, 3)]
    coef = np.stack([
        signed(L[ci], sigma),                                                     # σ o(x) <= 0
        np.where((a == 4)[:, None, None], trivial, signed(orient_coef(E1, q1), sigma)),
        np.where((b == 4)[:, None, None], trivial, signed(orient_coef(E2, q2), -sigma)),
    ], axis=1)
    pieces = contract_polygon(X[ci], coef)                            # (P, 2, 2)
    res, _ = _reduce_per_pair(c, ci, pieces, "hull")
    res = hull(res, x_on_s)
    return np.where(y_on_s[:, None, None], X, res)


def contract_hidden(b1, b2, segments, *, prune: bool = True, rounds: int = 8):
    """C_notV: contract ``([x1], [x2])`` knowing ``x1`` does not see ``x2``.

    ``Seg(x1, x2)`` must cross at least one of ``segments`` (outer segments ``(m, 2, 2)``):
    ``[x1]`` becomes the hull of the union of the per-segment results, then ``[x2]`` likewise
    from the new ``[x1]``, repeated for the pairs that changed (at most ``rounds`` times). The
    union runs over the segments that may meet the hull of the two (initial) boxes; with
    ``prune=False`` every segment is computed and the others are discarded afterwards, which
    must give identical results. An empty result (no segment can block any pair of points of
    the boxes) is returned as empty boxes.
    """
    X, Y, single = _pairs(b1, b2)
    segs = as_segments(segments)
    if len(X) == 0:
        return (X, Y)
    mask = candidates(X, Y, segs)
    pi, si = np.nonzero(mask if prune else np.ones_like(mask))
    keep = None if prune else mask[pi, si]
    X, Y = _contract_pairs(X, Y, pi, si, segs, _hidden_side, "hull", rounds, keep)
    return (X[0], Y[0]) if single else (X, Y)
