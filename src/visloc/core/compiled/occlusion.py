"""The occlusion separator's compiled kernels: C_V and C_notV for one pair of boxes.

A reading "i sees j" says ``Seg(x_i, x_j)`` crosses no inner segment (``E-``), "i does not see
j" that it crosses some outer segment (``E+``), paper Lemma 5, eqs. (19)-(20). For one segment
``s = [e1, e2]`` with line ``L``, the shadow ``NV(p)`` of a point is the intersection of three
half-planes affine in ``x``; everything below is outward-rounded and exact per segment up to
the final hull:

- C_V (paper Algorithm 1, eqs. 22-23), :func:`visible_one`: ``x1`` lies outside the umbra
  ``∩_v NV(v)`` over the vertices ``v`` of ``[x2]``: the hull of ``[x1]`` cut by the 12 closed
  complements of the half-planes. Results over segments are intersected (Algorithm 2, line 7).
- C_notV (Algorithm 2, line 9), :func:`hidden_one`: ``x1`` lies in the penumbra
  ``∪_{b in [x2]} NV(b)``. On each side ``σ`` of ``L`` that ``[x2]`` reaches, the pieces
  ``σ o(e1, e2, x) <= 0, σ o(e1, q, x) <= 0, σ o(e2, q', x) >= 0`` over vertices ``q, q'`` of
  ``[x2] ∩ side σ``; on the far side only one extreme vertex matters per condition (least angle
  from ``e1 -> e2`` for ``q``, greatest seen from ``e2`` for ``q'``; a chord of ``[x2]`` along
  ``L`` can make a condition hold outright), so each side gives about one convex piece, clipped
  exactly (:func:`polygon`, the allocation-free form of :func:`visloc.core.compiled.hc4.polygon`). A
  segment that ``[x2]`` touches blocks every ``x1``; the points of ``[x1]`` on the segment are
  kept. Results are hulled over segments.

Pruning (exact): a segment that misses the convex hull of ``[x1] ∪ [x2]`` leaves C_V's result
unchanged and gives C_notV nothing; :func:`candidates` drops only segments separated from that
hull by an axis with a margin of :data:`PRUNE_MARGIN` (relative), so it only ever keeps too many.
:func:`query` finds the same candidates from the segments' grid (:mod:`visloc.core.compiled.index`)
instead of testing all of them (the argument is in its docstring).

Cost (the results are those of the straightforward evaluation, value for value): inside, a
box is a tuple ``(xlo, xhi, ylo, yhi)`` and every per-row function takes and returns scalars
(no array is allocated, and none is passed, which would cost reference counting per call);
one-ulp steps are bit operations (:mod:`visloc.core.compiled.rounding`); a row stops as soon
as its hull is
the whole box ``[x1]`` (later pieces can only lie inside it); of a C_V row's 12 half-planes,
the ``σ o(e1, e2, x) >= 0`` one is the same for vertices of the same side and is clipped once
per side; C_notV tests whether ``[x1]`` lies inside one convex piece before clipping any (the
row is then ``[x1]``), and over segments it stops as soon as each corner of ``[x1]`` is
certified hidden by some segment, or the hull of the rows is ``[x1]`` (both mean the result
is ``[x1]``); its candidates are taken lazily, walking the grid from the shadow-casting box
(:func:`occlusion_pair`), and a hint (the segment that hid the box last time) is tried first.
Boxes here are finite and non-empty (the public wrappers check it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled.geometry import orient_sign_scalar
from visloc.core.compiled.index import cell, column_bounds, visit_column
from visloc.core.compiled.rounding import (
    FALSE,
    INF,
    JIT,
    TRUE,
    add_dn,
    add_up,
    div_lo_hi,
    min_product,
    mul_lo_hi,
    nan_max,
    nan_min,
    next_dn,
    next_up,
)

__all__ = ["PRUNE_MARGIN", "visible_one", "hidden_one", "candidates", "occlusion_pair",
           "segment_scale", "candidates_batch", "query", "polygon", "halfplane", "frame",
           "workspace"]

#: Relative margin of the separating-axis test of :func:`candidates`. The support values it
#: compares are sums of two products of coordinates, in error by a few ulps, i.e. below
#: ``1e-15 * scale``; a margin of ``1e-9 * scale`` is far above that, so a segment that meets
#: the hull is never dropped (and one that misses it by less is merely kept).
PRUNE_MARGIN = 1e-9


# ----------------------------------------------------------------------------- scalars
@njit(**JIT)
def _diff(q, p, nearest):
    return add_dn(q, -p, nearest), add_up(q, -p, nearest)


@njit(**JIT)
def _zero_nan(p):
    return 0.0 if p != p else p


@njit(**JIT)
def _mul_point(lo, hi, p):
    """``[lo, hi] * [p, p]``: :func:`visloc.core.compiled.rounding.mul_lo_hi` with
    ``blo = bhi = p``,
    whose four products are then two (each twice; ``min(u, u) = u``)."""
    p0 = _zero_nan(lo * p)
    p2 = _zero_nan(hi * p)
    return next_dn(min(p0, p2)), next_up(max(p0, p2))


@njit(**JIT)
def _coef_base(px, py, qx, qy, nearest):
    """``q - p`` and ``det(q - p | p)`` bounds, from which :func:`_coef` forms the
    coefficients of ``± orient(p, q, x)`` (``orient(p, q, x) = -dy x + dx y + (dy px - dx
    py)``)."""
    dxl, dxh = _diff(qx, px, nearest)
    dyl, dyh = _diff(qy, py, nearest)
    m1l, m1h = _mul_point(dyl, dyh, px)
    m2l, m2h = _mul_point(dxl, dxh, py)
    cl = add_dn(m1l, -m2h, nearest)
    ch = add_up(m1h, -m2l, nearest)
    return dxl, dxh, dyl, dyh, cl, ch


@njit(**JIT)
def _coef(base, sign):
    """Coefficients ``(a_lo, a_hi, b_lo, b_hi, c_lo, c_hi)`` of ``sign * orient(p, q, x)``."""
    dxl, dxh, dyl, dyh, cl, ch = base
    if sign > 0:
        return -dyh, -dyl, dxl, dxh, cl, ch
    return dyl, dyh, -dxh, -dxl, -ch, -cl


@njit(**JIT)
def _orient_coef(px, py, qx, qy, sign, nearest):
    return _coef(_coef_base(px, py, qx, qy, nearest), sign)


@njit(**JIT)
def _solve_le(alo, ahi, r, lo, hi):
    """:func:`visloc.core.compiled.hc4._solve_le` (each bound is computed only where it is used)."""
    rpos = r >= 0
    if ahi < 0:
        lo = nan_max(lo, next_dn(r / (ahi if rpos else alo)))
    if alo > 0:
        hi = nan_min(hi, next_up(r / (alo if rpos else ahi)))
    return lo, hi


@njit(**JIT)
def halfplane(x0, x1, y0, y1, alo, ahi, blo, bhi, clo, nearest):
    """HC4 of ``a x + b y + c <= 0`` on ``[x0, x1] x [y0, y1]``: returns the new bounds
    (:func:`visloc.core.compiled.hc4.halfplane`, operation for operation)."""
    rx = -add_dn(min_product(blo, bhi, y0, y1), clo, nearest)
    x0, x1 = _solve_le(alo, ahi, rx, x0, x1)
    ry = -add_dn(min_product(alo, ahi, x0, x1), clo, nearest)
    y0, y1 = _solve_le(blo, bhi, ry, y0, y1)
    if alo <= 0 and ahi >= 0 and blo <= 0 and bhi >= 0:
        fmin = add_dn(add_dn(min_product(alo, ahi, x0, x1), min_product(blo, bhi, y0, y1),
                             nearest), clo, nearest)
        if fmin > 0:
            x0 = INF
            x1 = -INF
    return x0, x1, y0, y1


@njit(**JIT)
def _fm(b, ci, cj, li, hi_, lj, hj, nearest):
    """One Fourier-Motzkin combination of :func:`visloc.core.compiled.hc4.polygon` applied to ``b``.

    Where the multipliers are 0 (no elimination) the combination has coefficients
    ``[-1e-323, 1e-323]`` (``0 * c`` rounded outward, twice), which contain 0 strictly, and a
    negative constant, so :func:`halfplane` provably leaves ``b`` unchanged (no division
    branch applies; ``fmin`` is negative or NaN): it is skipped. Only the first five of the
    combined coefficients are formed (``halfplane`` never reads ``c_hi``).
    """
    if not ((li > 0 and hj < 0) or (hi_ < 0 and lj > 0)):
        return b
    lam = abs(0.5 * (lj + hj))
    mu = abs(0.5 * (li + hi_))
    alo = add_dn(next_dn(lam * ci[0]), next_dn(mu * cj[0]), nearest)
    ahi = add_up(next_up(lam * ci[1]), next_up(mu * cj[1]), nearest)
    blo = add_dn(next_dn(lam * ci[2]), next_dn(mu * cj[2]), nearest)
    bhi = add_up(next_up(lam * ci[3]), next_up(mu * cj[3]), nearest)
    clo = add_dn(next_dn(lam * ci[4]), next_dn(mu * cj[4]), nearest)
    return halfplane(b[0], b[1], b[2], b[3], alo, ahi, blo, bhi, clo, nearest)


@njit(**JIT)
def polygon(x0, x1, y0, y1, c0, c1, c2, has1, has2, nearest):
    """Exact hull of ``[x0, x1] x [y0, y1] ∩`` the half-planes ``c0`` and (if ``has1``,
    ``has2``) ``c1``, ``c2`` (each ``(a_lo, a_hi, b_lo, b_hi, c_lo, ...)``): the
    Fourier-Motzkin pairs, eliminating y then x, then the constraints themselves, in the
    order of :func:`visloc.core.compiled.hc4.polygon`. An absent constraint is that function's zero
    constraint, under which :func:`halfplane` changes nothing (all coefficients 0: no
    division branch, ``fmin = -1e-323 < 0``) and no combination applies: skipped."""
    b = (x0, x1, y0, y1)
    # var = 1 (y eliminated): coefficients of y are entries 2, 3
    if has1:
        b = _fm(b, c0, c1, c0[2], c0[3], c1[2], c1[3], nearest)
    if has2:
        b = _fm(b, c0, c2, c0[2], c0[3], c2[2], c2[3], nearest)
    if has1 and has2:
        b = _fm(b, c1, c2, c1[2], c1[3], c2[2], c2[3], nearest)
    # var = 0 (x eliminated)
    if has1:
        b = _fm(b, c0, c1, c0[0], c0[1], c1[0], c1[1], nearest)
    if has2:
        b = _fm(b, c0, c2, c0[0], c0[1], c2[0], c2[1], nearest)
    if has1 and has2:
        b = _fm(b, c1, c2, c1[0], c1[1], c2[0], c2[1], nearest)
    b = halfplane(b[0], b[1], b[2], b[3], c0[0], c0[1], c0[2], c0[3], c0[4], nearest)
    if has1:
        b = halfplane(b[0], b[1], b[2], b[3], c1[0], c1[1], c1[2], c1[3], c1[4], nearest)
    if has2:
        b = halfplane(b[0], b[1], b[2], b[3], c2[0], c2[1], c2[2], c2[3], c2[4], nearest)
    return b


#: The empty box.
_EMPTY = (INF, -INF, INF, -INF)
#: No corner certified hidden (a corner mask), and the sign +1: int64 values, not literals
#: (one compilation for every value, :data:`visloc.core.compiled.rounding.TRUE`).
_NO_CORNERS, _PLUS = np.int64(0), np.int64(1)


@njit(**JIT)
def _bad(b):
    return (b[0] > b[1]) or (b[2] > b[3]) or (b[0] != b[0]) or (b[2] != b[2])


@njit(**JIT)
def _join(acc, b):
    """``hull(acc, b)`` for bounds ``(xlo, xhi, ylo, yhi)`` (``b`` skipped if empty)."""
    if _bad(b):
        return acc
    return min(acc[0], b[0]), max(acc[1], b[1]), min(acc[2], b[2]), max(acc[3], b[3])


@njit(**JIT)
def _is_box(acc, A):
    return acc[0] == A[0] and acc[1] == A[1] and acc[2] == A[2] and acc[3] == A[3]


@njit(**JIT)
def _stored(acc):
    """A row's result: ``acc``, canonical-empty when its x-interval is empty."""
    if acc[0] > acc[1]:
        return _EMPTY
    return acc


@njit(**JIT)
def _box(B):
    """Box array ``(2, 2)`` to the tuple ``(xlo, xhi, ylo, yhi)``."""
    return B[0, 0], B[0, 1], B[1, 0], B[1, 1]


@njit(**JIT)
def _put(B, b):
    B[0, 0], B[0, 1], B[1, 0], B[1, 1] = b[0], b[1], b[2], b[3]


@njit(**JIT)
def _vx(B, k):
    """x of vertex ``k`` of box ``B`` (ll, lr, ur, ul, as geometry.vertices)."""
    return B[1] if (k == 1 or k == 2) else B[0]


@njit(**JIT)
def _vy(B, k):
    return B[3] if k >= 2 else B[2]


@njit(**JIT)
def _is_empty(b):
    return not (b[0] <= b[1] and b[2] <= b[3])


# ----------------------------------------------------------------------------- C_V row
@njit(**JIT)
def _visible(A, B, ax, ay, bx, by, nearest):
    """Hull of ``[A]`` minus the umbra of ``[B]`` behind segment ``[a, b]``.

    Every clipped piece lies in ``[A]`` (HC4 only contracts: a bound is NaN, or inside), so
    once the hull equals ``[A]`` the remaining pieces cannot change it (``min``/``max`` keep
    their first argument on ties, and an empty or NaN-low piece is skipped): the row stops
    there, with the same bits."""
    z0 = orient_sign_scalar(ax, ay, bx, by, B[0], B[2])  # the vertices of _vx, _vy
    z1 = orient_sign_scalar(ax, ay, bx, by, B[1], B[2])
    z2 = orient_sign_scalar(ax, ay, bx, by, B[1], B[3])
    z3 = orient_sign_scalar(ax, ay, bx, by, B[0], B[3])
    if z0 == 0 or z1 == 0 or z2 == 0 or z3 == 0:
        return A
    acc = _EMPTY
    base = _coef_base(ax, ay, bx, by, nearest)
    done_pos = False  # the h = 0 piece of z = +1 (resp. -1) already joined
    done_neg = False
    for k in range(4):
        z = z0 if k == 0 else (z1 if k == 1 else (z2 if k == 2 else z3))
        vx, vy = _vx(B, k), _vy(B, k)
        for h in range(3):
            if h == 0:      # ζ o(e1, e2, x) >= 0: the same piece for every vertex of side ζ
                if (done_pos if z > 0 else done_neg):
                    continue
                if z > 0:
                    done_pos = True
                else:
                    done_neg = True
                c = _coef(base, -z)
            elif h == 1:    # ζ o(v, e1, x) <= 0
                c = _orient_coef(vx, vy, ax, ay, z, nearest)
            else:           # ζ o(v, e2, x) >= 0
                c = _orient_coef(vx, vy, bx, by, -z, nearest)
            acc = _join(acc, halfplane(A[0], A[1], A[2], A[3], c[0], c[1], c[2], c[3], c[4],
                                       nearest))
            if _is_box(acc, A):
                return acc  # later pieces lie in [A]: the hull stays acc (min/max keep it)
    return _stored(acc)


@njit(**JIT)
def visible_one(Xr, Yr, ax, ay, bx, by, nearest, outr):
    """Hull of ``[Xr]`` minus the umbra of ``[Yr]`` behind segment ``[a, b]``, into ``outr``
    (boxes ``(2, 2)``)."""
    _put(outr, _visible(_box(Xr), _box(Yr), ax, ay, bx, by, nearest))


# ----------------------------------------------------------------------------- C_notV row
@njit(**JIT)
def _chord(B, ex, ey, d00, d01, d10, d11, nearest):
    t0, t1 = -INF, INF
    for axis in range(2):
        e = ex if axis == 0 else ey
        blo, bhi = (B[0], B[1]) if axis == 0 else (B[2], B[3])
        nlo = add_dn(blo, -e, nearest)
        nhi = add_up(bhi, -e, nearest)
        dlo, dhi = (d00, d01) if axis == 0 else (d10, d11)
        if dlo == 0 and dhi == 0:
            if nlo > 0 or nhi < 0:
                t0, t1 = INF, -INF
        else:
            tl, th = div_lo_hi(nlo, nhi, dlo, dhi)
            t0 = nan_max(t0, tl)
            t1 = nan_min(t1, th)
    return t0, t1


@njit(**JIT)
def _corners_inside(A, px, py, qx, qy, want):
    """All 4 corners of box ``A`` have certified ``sign orient(p, q, corner) == want``."""
    for i in range(2):
        for j in range(2):
            if orient_sign_scalar(px, py, qx, qy, A[i], A[2 + j]) != want:
                return False
    return True


@njit(**JIT)
def _far_ok(B, ex, ey, a, sigma, sides, flip):
    """Whether vertex ``a`` of ``[B]`` may serve in a piece on side ``sigma``: ``[B]``
    reaches side ``sigma`` of ``a`` as seen from ``e`` nowhere (``flip``: the mirror
    condition of ``e2``). ``sides`` packs the certified sides of the 4 vertices (2 bits
    each: 0 -> -1, 1 -> 0, 2 -> +1)."""
    if ((sides >> (2 * a)) & 3) - 1 == -sigma:
        return False
    for k in range(4):
        if ((sides >> (2 * k)) & 3) - 1 == sigma and k != a:
            s = orient_sign_scalar(ex, ey, _vx(B, a), _vy(B, a), _vx(B, k), _vy(B, k))
            if sigma * s == (1 if flip else -1):
                return False
    return True


@njit(**JIT)
def _corner_mask(A, px, py, qx, qy, want, among):
    """The corners of ``A`` among ``among`` (bit ``2 i + j``: corner ``(A[i], A[2 + j])``)
    with certified ``sign orient(p, q, corner) == want``."""
    m = 0
    for c in range(4):
        if (among >> c) & 1:
            if orient_sign_scalar(px, py, qx, qy, A[c >> 1], A[2 + (c & 1)]) == want:
                m |= 1 << c
    return m


@njit(**JIT)
def _hidden(A, B, ax, ay, bx, by, nearest, cover):
    """C_notV of ``[A]`` from ``[B]`` for one segment: ``(corners, row)``.

    ``corners`` (4 bits): corners of ``[A]`` certified inside the penumbra; 15 when
    ``[A]`` is hidden whole (the row is ``[A]``): ``[B]`` touches the segment, or ``[A]``
    lies inside one convex piece. With ``cover`` only the corners are decided (each corner
    against each piece: certified signs of the piece's three half-planes), the row is
    meaningless; otherwise the row is the hull of the pieces (and the points of ``[A]`` on
    the segment) and ``corners`` is 15 or 0.

    The choices of vertices are those of the straightforward loop (module docstring);
    orientations that cannot change a choice are not computed, and the whole-box test of
    every choice runs before any piece is clipped (if one succeeds, the union is ``[A]``
    whatever the pieces are).
    """
    d00, d01 = _diff(bx, ax, nearest)
    d10, d11 = _diff(by, ay, nearest)
    degenerate = ax == bx and ay == by
    ty0, ty1 = _chord(B, ax, ay, d00, d01, d10, d11, nearest)
    chord = ty0 <= ty1
    if degenerate or max(ty0, 0.0) <= min(ty1, 1.0):
        return 15, A
    sides = 0
    for k in range(4):
        s = orient_sign_scalar(ax, ay, bx, by, _vx(B, k), _vy(B, k))
        sides |= (s + 1) << (2 * k)
    triv1 = chord and ty1 > 1
    triv2 = chord and ty0 < 0
    # ok1[σ], ok2[σ]: bit a set when vertex a (4: the chord) may serve, per side σ
    ok1p = ok1n = ok2p = ok2n = 0
    for si in range(2):
        sigma = 1 if si == 0 else -1
        m1 = 0
        m2 = 0
        for a in range(4):
            if not triv1 and _far_ok(B, ax, ay, a, sigma, sides, FALSE):
                m1 |= 1 << a
            if not triv2 and _far_ok(B, bx, by, a, sigma, sides, TRUE):
                m2 |= 1 << a
        if triv1:
            m1 |= 1 << 4
        if triv2:
            m2 |= 1 << 4
        if si == 0:
            ok1p, ok2p = m1, m2
        else:
            ok1n, ok2n = m1, m2
    if cover:
        mask = 0
        for si in range(2):
            sigma = 1 if si == 0 else -1
            m1 = ok1p if si == 0 else ok1n
            m2 = ok2p if si == 0 else ok2n
            if m1 == 0 or m2 == 0:
                continue
            base = _corner_mask(A, ax, ay, bx, by, -sigma, 15 & ~mask)
            for a in range(5):
                if base == 0:
                    break
                if not (m1 >> a) & 1:
                    continue
                ma = base if a == 4 else _corner_mask(A, ax, ay, _vx(B, a), _vy(B, a), -sigma,
                                                      base)
                for b in range(5):
                    if ma == 0:
                        break
                    if not (m2 >> b) & 1:
                        continue
                    mb = ma if b == 4 else _corner_mask(A, bx, by, _vx(B, b), _vy(B, b),
                                                        sigma, ma)
                    mask |= mb
                    ma &= ~mb
                    base &= ~mb
                    if mask == 15:
                        return 15, A
        return mask, A
    for si in range(2):
        sigma = 1 if si == 0 else -1
        m1 = ok1p if si == 0 else ok1n
        m2 = ok2p if si == 0 else ok2n
        if m1 == 0 or m2 == 0:
            continue
        if not _corners_inside(A, ax, ay, bx, by, -sigma):
            continue
        for a in range(5):
            if not (m1 >> a) & 1:
                continue
            if a < 4 and not _corners_inside(A, ax, ay, _vx(B, a), _vy(B, a), -sigma):
                continue
            for b in range(5):
                if not (m2 >> b) & 1:
                    continue
                if b == 4 or _corners_inside(A, bx, by, _vx(B, b), _vy(B, b), sigma):
                    return 15, A
    acc = _EMPTY
    # points of A on the segment
    tx0, tx1 = _chord(A, ax, ay, d00, d01, d10, d11, nearest)
    tx0, tx1 = max(tx0, 0.0), min(tx1, 1.0)
    if tx0 <= tx1:
        ml, mh = mul_lo_hi(tx0, max(tx0, tx1), d00, d01)
        x0 = max(add_dn(ax, ml, nearest), A[0])
        x1 = min(add_up(ax, mh, nearest), A[1])
        ml, mh = mul_lo_hi(tx0, max(tx0, tx1), d10, d11)
        y0 = max(add_dn(ay, ml, nearest), A[2])
        y1 = min(add_up(ay, mh, nearest), A[3])
        acc = _join(acc, (x0, x1, y0, y1))
    L = _orient_coef(ax, ay, bx, by, _PLUS, nearest)
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for si in range(2):
        sigma = 1 if si == 0 else -1
        m1 = ok1p if si == 0 else ok1n
        m2 = ok2p if si == 0 else ok2n
        # σ o(x) <= 0
        c0 = L if sigma > 0 else (-L[1], -L[0], -L[3], -L[2], -L[5], -L[4])
        for a in range(5):
            if not (m1 >> a) & 1:
                continue
            if a < 4:   # σ o(e1, q, x) <= 0
                c1 = _orient_coef(ax, ay, _vx(B, a), _vy(B, a), sigma, nearest)
            else:
                c1 = zero
            for b in range(5):
                if not (m2 >> b) & 1:
                    continue
                if b < 4:   # σ o(e2, q', x) >= 0
                    c2 = _orient_coef(bx, by, _vx(B, b), _vy(B, b), -sigma, nearest)
                else:
                    c2 = zero
                acc = _join(acc, polygon(A[0], A[1], A[2], A[3], c0, c1, c2, a < 4, b < 4,
                                         nearest))
    return 0, _stored(acc)


@njit(**JIT)
def hidden_one(Xr, Yr, ax, ay, bx, by, nearest, outr):
    """Hull of ``[Xr] ∩ P`` (``P`` the penumbra of ``[Yr]`` behind segment ``[a, b]``) into
    ``outr`` (boxes ``(2, 2)``)."""
    _put(outr, _hidden(_box(Xr), _box(Yr), ax, ay, bx, by, nearest, FALSE)[1])


# ----------------------------------------------------------------------------- candidates
@njit(**JIT)
def _support(B, nx, ny):
    mx = (nx * B[1] if nx > 0 else nx * B[0]) + (ny * B[3] if ny > 0 else ny * B[2])
    mn = (nx * B[0] if nx > 0 else nx * B[1]) + (ny * B[2] if ny > 0 else ny * B[3])
    return mn, mx


@njit(**JIT)
def _separated(X, Y, ax, ay, bx, by, nx, ny, tol):
    t = tol * (abs(nx) + abs(ny))
    a1, b1 = _support(X, nx, ny)
    a2, b2 = _support(Y, nx, ny)
    lo = min(a1, a2)
    hi = max(b1, b2)
    s1 = nx * ax + ny * ay
    s2 = nx * bx + ny * by
    return max(s1, s2) < lo - t or min(s1, s2) > hi + t


@njit(**JIT)
def _axis(X, Y, tol, first, same):
    """One tangent axis of the hull (from corresponding corners): ``nx, ny``, the support
    bounds ``lo, hi`` over both boxes, ``lo - t, hi + t`` and ``t = tol |n|_1``."""
    if same:
        ix = 0 if first else 1
        iy = 1 if first else 0
    else:
        ix = 1 if first else 0
        iy = 1 if first else 0
    ddx = Y[ix] - X[ix]
    ddy = Y[2 + iy] - X[2 + iy]
    nx, ny = -ddy, ddx
    t = tol * (abs(nx) + abs(ny))
    a1, b1 = _support(X, nx, ny)
    a2, b2 = _support(Y, nx, ny)
    lo = min(a1, a2)
    hi = max(b1, b2)
    return nx, ny, lo, hi, lo - t, hi + t, t


@njit(**JIT)
def frame(X, Y, segmax):
    """The pair's part of :func:`candidates`' test (boxes as tuples), computed once per
    pair: ``(tol, (uxlo, uxhi, uylo, uyhi), (uxhi + tol, uxlo - tol, uyhi + tol,
    uylo - tol), axis1, axis2)`` (:func:`_axis`). The same float operations as the
    per-segment test, so the same values."""
    scale = 1.0 + max(max(max(max(abs(X[0]), abs(X[1])), max(abs(X[2]), abs(X[3]))),
                          max(max(abs(Y[0]), abs(Y[1])), max(abs(Y[2]), abs(Y[3])))),
                      segmax)
    tol = PRUNE_MARGIN * scale
    uxlo, uxhi = min(X[0], Y[0]), max(X[1], Y[1])
    uylo, uyhi = min(X[2], Y[2]), max(X[3], Y[3])
    cx = 0.5 * (Y[1] + Y[0]) - 0.5 * (X[1] + X[0])
    cy = 0.5 * (Y[3] + Y[2]) - 0.5 * (X[3] + X[2])
    same = (cx * cy) >= 0
    return (tol, (uxlo, uxhi, uylo, uyhi), (uxhi + tol, uxlo - tol, uyhi + tol, uylo - tol),
            _axis(X, Y, tol, TRUE, same), _axis(X, Y, tol, FALSE, same))


@njit(**JIT)
def _keep(X, Y, ax, ay, bx, by, fr):
    """:func:`candidates`' test of one segment (``fr`` from :func:`frame`): kept when no
    axis separates it; the cheap axes are tried first (the order changes no answer)."""
    w = fr[2]
    if not (min(ax, bx) <= w[0] and max(ax, bx) >= w[1]
            and min(ay, by) <= w[2] and max(ay, by) >= w[3]):
        return False
    for q in range(2):
        n = fr[3] if q == 0 else fr[4]
        s1 = n[0] * ax + n[1] * ay
        s2 = n[0] * bx + n[1] * by
        if max(s1, s2) < n[4] or min(s1, s2) > n[5]:
            return False
    return not _separated(X, Y, ax, ay, bx, by, -(by - ay), bx - ax, fr[0])


@njit(**JIT)
def candidates(X, Y, segs, segmax, keep):
    """Whether each segment may meet the convex hull of ``[X] ∪ [Y]``, into ``keep`` ``(m,)``:
    no separating axis among the box axes, the segment's normal and the two tangents of the
    hull (from corresponding corners), each with a margin of ``PRUNE_MARGIN * scale``."""
    x, y = _box(X), _box(Y)
    fr = frame(x, y, segmax)
    for k in range(segs.shape[0]):
        keep[k] = _keep(x, y, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1], fr)


#: Pairs whose scale (``1 + max |coordinate|``) exceeds this are scanned (:func:`query`).
_QUERY_MAX_SCALE = 1e150


@njit(**JIT)
def _column_rows(cx, fr, geo, dims):
    """The rows of column ``cx`` that the pair's region ``R`` may reach (see :func:`query`):
    ``(r0, r1)``, ``r0 > r1`` if none."""
    tol = fr[0]
    w = 3.0 * tol
    bxlo, bxhi = fr[1][0] - w, fr[1][1] + w
    xa, xb = column_bounds(cx, geo[0], geo[2], dims[0], tol)
    u1, u2 = max(xa, bxlo), min(xb, bxhi)
    if u1 > u2:
        return 0, -1
    ylo, yhi = fr[1][2] - w, fr[1][3] + w
    for q in range(2):
        n = fr[3] if q == 0 else fr[4]
        nx, ny = n[0], n[1]
        if abs(ny) >= 1e-3 * (abs(nx) + abs(ny)) and abs(nx) + abs(ny) >= 1e-280:
            L = n[2] - 3.0 * n[6]
            U = n[3] + 3.0 * n[6]
            v1 = (L - nx * u1) / ny
            v2 = (L - nx * u2) / ny
            v3 = (U - nx * u1) / ny
            v4 = (U - nx * u2) / ny
            ylo = max(ylo, min(min(v1, v2), min(v3, v4)) - tol)
            yhi = min(yhi, max(max(v1, v2), max(v3, v4)) + tol)
    if not (ylo <= yhi):
        return 0, -1
    return cell(ylo, geo[1], geo[3], dims[1]), cell(yhi, geo[1], geo[3], dims[1])


@njit(**JIT)
def _take(X, Y, fr, segs, k, ids, n, covered, hidden, A, B, nearest):
    """One candidate of :func:`_walk`: segment ``k``, if :func:`_keep` keeps it, is listed at
    ``ids[n]`` and, with ``hidden``, the corners of ``[A]`` it hides from ``[B]`` are added
    to the bit set ``covered`` (:func:`_hidden`). Returns ``(n, covered)`` after it."""
    ax, ay, bx, by = segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1]
    if not _keep(X, Y, ax, ay, bx, by, fr):
        return n, covered
    ids[n] = k
    if hidden:
        covered |= _hidden(A, B, ax, ay, bx, by, nearest, TRUE)[0]
    return n + 1, covered


@njit(**JIT)
def _walk(X, Y, fr, segs, geo, dims, start, items, tiny, stamp, gen, ids, from_y, hidden,
          A, B, nearest):
    """Walk the candidates of the pair ``(X, Y)`` (``fr`` its :func:`frame`): each kept
    segment once (``stamp`` never holds ``gen`` before) into ``ids``, in the order met
    walking the cells from ``[X]``'s side (``[Y]``'s with ``from_y``). With ``hidden``,
    each is also tested at once for the corners of ``[A]`` it hides from ``[B]``, and the
    walk stops when all four are (:func:`_hidden_phase`). Returns ``(listed, complete,
    corners)``."""
    covered = 0
    n = 0
    tol = fr[0]
    if not (tol <= _QUERY_MAX_SCALE * PRUNE_MARGIN):  # also NaN: scan every segment
        for k in range(segs.shape[0]):
            n, covered = _take(X, Y, fr, segs, k, ids, n, covered, hidden, A, B, nearest)
            if covered == 15:
                return n, False, covered
        return n, True, covered
    w = 3.0 * tol
    c0 = cell(fr[1][0] - w, geo[0], geo[3], dims[0])
    c1 = cell(fr[1][1] + w, geo[0], geo[3], dims[0])
    right = (X[0] + X[1] <= Y[0] + Y[1]) != from_y
    up = (X[2] + X[3] <= Y[2] + Y[3]) != from_y
    for i in range(c1 - c0 + 1):
        cx = c0 + i if right else c1 - i
        r0, r1 = _column_rows(cx, fr, geo, dims)
        # the column's new segments go to ids[n:end], then the kept ones move down to ids[n:]
        end = visit_column(cx, r0, r1, up, dims, start, items, stamp, gen, ids, n)
        for u in range(n, end):
            n, covered = _take(X, Y, fr, segs, ids[u], ids, n, covered, hidden, A, B, nearest)
            if covered == 15:
                return n, False, covered
    for t in range(tiny.shape[0]):
        k = tiny[t]
        if stamp[k] == gen:
            continue
        stamp[k] = gen
        n, covered = _take(X, Y, fr, segs, k, ids, n, covered, hidden, A, B, nearest)
        if covered == 15:
            return n, False, covered
    return n, True, covered


@njit(**JIT)
def query(X, Y, segs, geo, dims, start, items, tiny, stamp, gen, out):
    """The segments :func:`candidates` keeps (boxes ``(2, 2)``), found from the grid of
    ``segs`` (:mod:`visloc.core.compiled.index`), into ``out`` in the order met walking the cells
    from ``[X]`` towards ``[Y]``; returns their number. ``stamp`` ``(m,)`` int64 scratch,
    never holding ``gen`` on entry.

    Exactly the scan's set. Every segment visited is put to the scan's test, so only kept
    segments are returned; and every kept segment is visited. Let ``R`` be the polygon cut
    from the hull's bounding box, widened by ``3 tol``, by the two tangent slabs
    ``lo - 3t <= n.x <= hi + 3t``. A segment that misses ``R`` is separated from it by the
    line of an edge of ``R`` or by its own line (separating axes of two convex polygons in
    the plane can be taken along an edge of one of them). In the first case the segment is
    beyond that edge, more than ``2 tol`` (or ``2 t``) outside the bound the test compares,
    far above rounding: the test drops it. In the second, ``R`` contains the hull widened by
    ``3 tol`` in every direction, so the hull's support along the segment's normal misses
    the segment by more than the ``tol |n|_1 <= 1.5 tol |n|`` the test allows, plus
    rounding: dropped too. So a kept segment meets ``R`` at some ``P``; it is registered in
    ``P``'s cell, and the query visits a superset of the cells of ``R``'s points: per grid
    column, the y-range allowed by the bounding box and by each slab with a usable slope
    (``|ny| >= 1e-3 |n|_1``, so that the division errs by far less than ``tol``) over the
    column's x-range, widened by ``tol`` (:mod:`visloc.core.compiled.index`).

    The error bounds above need moderate magnitudes: coordinates below ``1e150`` (no
    product overflows), tangents with ``|n|_1 >= 1e-280`` (else that slab is not used) and
    segments with ``|n|_1 >= 1e-280`` (the grid lists shorter ones apart: they are tested
    always). A pair beyond the first bound is scanned.
    """
    x, y = _box(X), _box(Y)
    fr = frame(x, y, segment_scale(segs))
    return _walk(x, y, fr, segs, geo, dims, start, items, tiny, stamp, gen, out, FALSE, FALSE,
                 x, y, TRUE)[0]


@njit(**JIT)
def _scan(X, Y, segs, fr, out):
    """The kept segments of the scan, in increasing order, into ``out``; their number."""
    n = 0
    for k in range(segs.shape[0]):
        if _keep(X, Y, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1], fr):
            out[n] = k
            n += 1
    return n


@njit(**JIT)
def segment_scale(segs):
    """``max |coordinate|`` of a segment set (0 if empty), for :func:`candidates`' margin."""
    return np.abs(segs).max() if segs.shape[0] else 0.0


@njit(**JIT)
def candidates_batch(X, Y, segs, keep):
    """:func:`candidates` for every pair: ``keep`` ``(p, m)`` filled in place."""
    smax = segment_scale(segs)
    for k in range(X.shape[0]):
        candidates(X[k], Y[k], segs, smax, keep[k])


# ----------------------------------------------------------------------------- one pair
@njit(**JIT)
def workspace(m):
    """Scratch for pairs over a set of ``m`` segments: ``stamp`` (m,), ``ids`` (m,) and the
    generation counter ``gen`` (1,)."""
    return np.zeros(m, np.int64), np.empty(m, np.int64), np.zeros(1, np.int64)


@njit(**JIT)
def _phase_one(A, B, segs, ids, n, visible, reverse, nearest):
    """``A`` contracted from ``B`` over the kept segments ``ids[:n]`` (in reverse order with
    ``reverse``): the intersection of the per-segment results (C_V) or their hull (C_notV;
    none kept: empty, see :func:`_hidden_phase`). Returns ``(box, rows computed)``.

    C_V stops once the intersection is empty (later rows only shrink it, and an empty
    result is reported as such); the order of the segments changes no value
    (intersection is min/max)."""
    if not visible:
        return _hidden_phase(A, B, segs, ids, n, reverse, nearest, _NO_CORNERS, FALSE)
    out = A
    for i in range(n):
        k = ids[n - 1 - i] if reverse else ids[i]
        row = _visible(A, B, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1],
                       nearest)
        out = (nan_max(out[0], row[0]), nan_min(out[1], row[1]), nan_max(out[2], row[2]),
               nan_min(out[3], row[3]))
        if _is_empty(out):
            return out, i + 1
    return out, n


@njit(**JIT)
def _hidden_phase(A, B, segs, ids, n, reverse, nearest, covered, tested):
    """C_notV: ``A`` contracted to the hull of its per-segment results over ``ids[:n]``
    (``reverse``: in reverse order). Returns ``(box, rows computed)``.

    The result is ``[A]`` as soon as each corner of ``[A]`` is certified inside a piece of
    some segment's penumbra (``covered`` comes in with the corners already known): a row
    contains the exact ``[A] ∩ piece`` (HC4 is sound), so the corner, and the hull of the
    rows then reaches all four sides of ``[A]`` (rows lie in ``[A]``): it is ``[A]``
    exactly (``tested``: every segment's corners are in ``covered`` already). Otherwise the
    rows are computed, and stop once their hull is ``[A]`` (later rows cannot change it).
    The order of the segments changes no value (a hull is min/max); callers put first the
    segments nearest ``[B]``, whose shadows on ``[A]`` are widest."""
    rows = 0
    for i in range(0 if tested else n):
        if covered == 15:
            return A, rows
        k = ids[n - 1 - i] if reverse else ids[i]
        covered |= _hidden(A, B, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1],
                           nearest, TRUE)[0]
        rows += 1
    if covered == 15:
        return A, rows
    acc = _EMPTY
    for i in range(n):
        k = ids[n - 1 - i] if reverse else ids[i]
        acc = _join(acc, _hidden(A, B, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0],
                                 segs[k, 1, 1], nearest, FALSE)[1])
        rows += 1
        if _is_box(acc, A):
            break  # the union already covers [A]
    return _cut(A, acc), rows


@njit(**JIT)
def _cut(A, acc):
    """``[A] ∩ acc``."""
    return (nan_max(A[0], acc[0]), nan_min(A[1], acc[1]), nan_max(A[2], acc[2]),
            nan_min(A[3], acc[3]))


@njit(**JIT)
def _hint_covers(A, B, X, Y, fr, segs, h, nearest):
    """Whether segment ``h`` (a hint: it hid ``[A]`` whole for this pair before) is a
    candidate of the pair ``(X, Y)`` now and hides every corner of ``[A]`` from ``[B]``."""
    if h < 0 or h >= segs.shape[0]:
        return False
    ax, ay, bx, by = segs[h, 0, 0], segs[h, 0, 1], segs[h, 1, 0], segs[h, 1, 1]
    if not _keep(X, Y, ax, ay, bx, by, fr):
        return False
    return _hidden(A, B, ax, ay, bx, by, nearest, TRUE)[0] == 15


@njit(**JIT)
def occlusion_pair(X, Y, visible, segs, smax, geo, dims, start, items, tiny, use_index,
                   stamp, ids, gen, prune, rounds, nearest, stats, hints):
    """One pair (boxes as tuples) under occlusion: C_V over ``segs`` (``visible``) or
    C_notV, ``[x1]`` from ``[x2]`` then ``[x2]`` from the new ``[x1]``, repeated while the
    pair changes, at most ``rounds`` times. Returns ``(X1, Y1, hints)``, both boxes
    canonical-empty when the reading is inconsistent.

    The candidate segments come from the grid (``geo, dims, start, items, tiny`` of
    :mod:`visloc.core.compiled.index`) with ``use_index``, else from a scan of all segments (the
    same set, the same results). With the grid and one round, C_notV takes the candidates
    as a walk meets them, from the side of the box that casts the shadow, and stops when
    all four corners of the box are hidden: most pairs that do not see each other are
    hidden whole by the first obstacle met. ``hints`` ``(h1, h2)`` (-1: none) are segments
    that hid ``[x1]``, resp. ``[x2]``, whole for this pair before (an earlier sweep or
    step): each is tried first, and used if it is still a candidate that hides the box
    whole (the result is the same, without the walk); the returned hints are those of this
    contraction. ``prune=False`` makes C_V use every segment (same result). ``stamp``,
    ``ids``, ``gen``: a :func:`workspace` for ``segs``; ``stats`` (int64, 3) accumulates
    candidates listed and rows computed.
    """
    h1, h2 = hints
    if segs.shape[0] == 0:  # no segment: nothing hides (C_V keeps all; C_notV: impossible)
        if visible:
            return X, Y, hints
        return _EMPTY, _EMPTY, hints
    fr = frame(X, Y, smax)
    if use_index and not visible and rounds <= 1:
        n = 0
        complete = False
        X1 = X
        if _hint_covers(X, Y, X, Y, fr, segs, h1, nearest):
            stats[2] += 1
        else:
            h1 = -1
            gen[0] += 1
            n, complete, cov = _walk(X, Y, fr, segs, geo, dims, start, items, tiny, stamp,
                                     gen[0], ids, TRUE, TRUE, X, Y, nearest)
            stats[1] += n
            stats[2] += n
            if cov == 15:
                h1 = ids[n - 1]
            else:  # the list is complete: the rows decide, from [Y]'s side
                X1, r = _hidden_phase(X, Y, segs, ids, n, FALSE, nearest, cov, TRUE)
                stats[2] += r
            if _is_empty(X1):
                return _EMPTY, _EMPTY, (h1, h2)
        if _hint_covers(Y, X1, X, Y, fr, segs, h2, nearest):
            stats[2] += 1
            return X1, Y, (h1, h2)
        h2 = -1
        if complete:  # listed from [Y]'s side: now from [X1]'s (the other end)
            Y1, r = _hidden_phase(Y, X1, segs, ids, n, TRUE, nearest, _NO_CORNERS, FALSE)
            stats[2] += r
        else:
            gen[0] += 1
            n, complete, cov = _walk(X, Y, fr, segs, geo, dims, start, items, tiny, stamp,
                                     gen[0], ids, FALSE, TRUE, Y, X1, nearest)
            stats[1] += n
            stats[2] += n
            Y1 = Y
            if cov == 15:
                h2 = ids[n - 1]
            else:
                Y1, r = _hidden_phase(Y, X1, segs, ids, n, FALSE, nearest, cov, TRUE)
                stats[2] += r
        if _is_empty(Y1):
            return _EMPTY, _EMPTY, (h1, h2)
        return X1, Y1, (h1, h2)
    if visible and not prune:
        n = segs.shape[0]
        for k in range(n):
            ids[k] = k
    elif use_index:
        gen[0] += 1
        n = _walk(X, Y, fr, segs, geo, dims, start, items, tiny, stamp, gen[0], ids, FALSE,
                  FALSE, X, Y, nearest)[0]
    else:
        n = _scan(X, Y, segs, fr, ids)
    stats[1] += n
    A, B = X, Y
    X1, Y1 = X, Y
    for _ in range(max(1, rounds)):
        X1, r = _phase_one(A, B, segs, ids, n, visible, TRUE, nearest)
        stats[2] += r
        if _is_empty(X1):
            break
        Y1, r = _phase_one(B, X1, segs, ids, n, visible, FALSE, nearest)
        stats[2] += r
        if _is_empty(Y1):
            break
        same = _is_box(X1, A) and _is_box(Y1, B)
        A, B = X1, Y1
        if same:
            break
    if _is_empty(X1) or _is_empty(Y1):
        return _EMPTY, _EMPTY, hints
    return X1, Y1, hints
