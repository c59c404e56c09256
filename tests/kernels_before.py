"""The row kernels and the candidate scan as they were before the speed-ups of issue 15.

Kept verbatim as the oracle of ``test_scale.py``: the new kernels must give the same floats.
They use the unchanged modules (``rounding``, ``geometry``, ``hc4``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled.geometry import orient_sign_scalar
from visloc.core.compiled.hc4 import halfplane, polygon
from visloc.core.compiled.rounding import (
    INF,
    JIT,
    add_dn,
    add_up,
    div_lo_hi,
    mul_lo_hi,
    nan_max,
    nan_min,
)

PRUNE_MARGIN = 1e-9


@njit(**JIT)
def _bad(b):
    return (b[0] > b[1]) or (b[2] > b[3]) or (b[0] != b[0]) or (b[2] != b[2])


@njit(**JIT)
def _join(acc, b):
    """``acc = hull(acc, b)`` for bounds ``[xlo, xhi, ylo, yhi]`` (``b`` skipped if empty)."""
    if _bad(b):
        return
    acc[0] = min(acc[0], b[0])
    acc[1] = max(acc[1], b[1])
    acc[2] = min(acc[2], b[2])
    acc[3] = max(acc[3], b[3])


@njit(**JIT)
def _vertices(B, V):
    """The 4 vertices of box ``B`` into ``V`` ``(4, 2)``: ll, lr, ur, ul (as geometry.vertices)."""
    V[0, 0], V[0, 1] = B[0, 0], B[1, 0]
    V[1, 0], V[1, 1] = B[0, 1], B[1, 0]
    V[2, 0], V[2, 1] = B[0, 1], B[1, 1]
    V[3, 0], V[3, 1] = B[0, 0], B[1, 1]


@njit(**JIT)
def _store(acc, outr):
    """Bounds ``[xlo, xhi, ylo, yhi]`` into box ``outr`` ``(2, 2)`` (canonical if empty)."""
    if acc[0] > acc[1]:
        outr[0, 0], outr[0, 1], outr[1, 0], outr[1, 1] = INF, -INF, INF, -INF
    else:
        outr[0, 0], outr[0, 1], outr[1, 0], outr[1, 1] = acc[0], acc[1], acc[2], acc[3]


@njit(**JIT)
def _diff(q, p, nearest):
    return add_dn(q, -p, nearest), add_up(q, -p, nearest)


@njit(**JIT)
def _orient_coef(px, py, qx, qy, sign, out, nearest):
    """``out`` ``(3, 2)`` = coefficients of ``sign * orient(p, q, x)`` (see geometry)."""
    dxl, dxh = _diff(qx, px, nearest)
    dyl, dyh = _diff(qy, py, nearest)
    m1l, m1h = mul_lo_hi(dyl, dyh, px, px)
    m2l, m2h = mul_lo_hi(dxl, dxh, py, py)
    cl = add_dn(m1l, -m2h, nearest)
    ch = add_up(m1h, -m2l, nearest)
    if sign > 0:
        out[0, 0], out[0, 1] = -dyh, -dyl
        out[1, 0], out[1, 1] = dxl, dxh
        out[2, 0], out[2, 1] = cl, ch
    else:
        out[0, 0], out[0, 1] = dyl, dyh
        out[1, 0], out[1, 1] = -dxh, -dxl
        out[2, 0], out[2, 1] = -ch, -cl


@njit(**JIT)
def _chord(B, ex, ey, d, nearest):
    t0, t1 = -INF, INF
    for axis in range(2):
        e = ex if axis == 0 else ey
        nlo = add_dn(B[axis, 0], -e, nearest)
        nhi = add_up(B[axis, 1], -e, nearest)
        dlo, dhi = d[axis, 0], d[axis, 1]
        if dlo == 0 and dhi == 0:
            if nlo > 0 or nhi < 0:
                t0, t1 = INF, -INF
        else:
            tl, th = div_lo_hi(nlo, nhi, dlo, dhi)
            t0 = nan_max(t0, tl)
            t1 = nan_min(t1, th)
    return t0, t1


@njit(**JIT)
def _corners_inside(Xr, px, py, qx, qy, want):
    """All 4 corners of box ``Xr`` have certified ``sign orient(p, q, corner) == want``."""
    for i in range(2):
        for j in range(2):
            if orient_sign_scalar(px, py, qx, qy, Xr[0, i], Xr[1, j]) != want:
                return False
    return True


@njit(**JIT)
def hidden_one(Xr, Yr, ax, ay, bx, by, nearest, outr):
    """Hull of ``[Xr] ∩ P`` (``P`` the penumbra of ``[Yr]`` behind segment ``[a, b]``) into
    ``outr`` ``(2, 2)``."""
    V = np.empty((4, 2))
    d = np.empty((2, 2))
    side = np.empty(4, np.int64)
    S1 = np.empty((4, 4), np.int64)
    S2 = np.empty((4, 4), np.int64)
    L = np.empty((3, 2))
    cons = np.empty((3, 3, 2))
    acc = np.empty(4)
    xs = np.empty(4)
    d[0, 0], d[0, 1] = _diff(bx, ax, nearest)
    d[1, 0], d[1, 1] = _diff(by, ay, nearest)
    degenerate = ax == bx and ay == by
    ty0, ty1 = _chord(Yr, ax, ay, d, nearest)
    chord = ty0 <= ty1
    if degenerate or max(ty0, 0.0) <= min(ty1, 1.0):
        outr[:, :] = Xr
        return
    acc[0], acc[1], acc[2], acc[3] = INF, -INF, INF, -INF
    # points of X on the segment
    tx0, tx1 = _chord(Xr, ax, ay, d, nearest)
    tx0, tx1 = max(tx0, 0.0), min(tx1, 1.0)
    if tx0 <= tx1:
        for k in range(2):
            ek = ax if k == 0 else ay
            ml, mh = mul_lo_hi(tx0, max(tx0, tx1), d[k, 0], d[k, 1])
            xs[2 * k] = max(add_dn(ek, ml, nearest), Xr[k, 0])
            xs[2 * k + 1] = min(add_up(ek, mh, nearest), Xr[k, 1])
        _join(acc, xs)
    _vertices(Yr, V)
    for k in range(4):
        side[k] = orient_sign_scalar(ax, ay, bx, by, V[k, 0], V[k, 1])
        for j in range(4):
            S1[k, j] = orient_sign_scalar(ax, ay, V[k, 0], V[k, 1], V[j, 0], V[j, 1])
            S2[k, j] = orient_sign_scalar(bx, by, V[k, 0], V[k, 1], V[j, 0], V[j, 1])
    triv1 = chord and ty1 > 1
    triv2 = chord and ty0 < 0
    _orient_coef(ax, ay, bx, by, 1, L, nearest)
    whole = False
    for sigma in (1, -1):
        if whole:
            break
        for a in range(5):
            if whole:
                break
            if a < 4:
                ok1 = side[a] != -sigma and not triv1
                for k in range(4):
                    if side[k] == sigma and sigma * S1[a, k] == -1:
                        ok1 = False
            else:
                ok1 = triv1
            if not ok1:
                continue
            for b in range(5):
                if b < 4:
                    ok2 = side[b] != -sigma and not triv2
                    for k in range(4):
                        if side[k] == sigma and sigma * S2[b, k] == 1:
                            ok2 = False
                else:
                    ok2 = triv2
                if not ok2:
                    continue
                # shortcut: [X] inside this convex piece, so the hull is [X] itself
                if (_corners_inside(Xr, ax, ay, bx, by, -sigma)
                        and (a == 4 or _corners_inside(Xr, ax, ay, V[a, 0], V[a, 1],
                                                       -sigma))
                        and (b == 4 or _corners_inside(Xr, bx, by, V[b, 0], V[b, 1],
                                                       sigma))):
                    acc[0], acc[1], acc[2], acc[3] = (Xr[0, 0], Xr[0, 1], Xr[1, 0],
                                                      Xr[1, 1])
                    whole = True
                    break
                for t in range(3):  # σ o(x) <= 0
                    if sigma > 0:
                        cons[0, t, 0], cons[0, t, 1] = L[t, 0], L[t, 1]
                    else:
                        cons[0, t, 0], cons[0, t, 1] = -L[t, 1], -L[t, 0]
                if a < 4:   # σ o(e1, q, x) <= 0
                    _orient_coef(ax, ay, V[a, 0], V[a, 1], sigma, cons[1], nearest)
                else:
                    cons[1, :, :] = 0.0
                if b < 4:   # σ o(e2, q', x) >= 0
                    _orient_coef(bx, by, V[b, 0], V[b, 1], -sigma, cons[2], nearest)
                else:
                    cons[2, :, :] = 0.0
                _join(acc, polygon(Xr, cons, nearest))
    if whole:
        outr[:, :] = Xr
    else:
        _store(acc, outr)


@njit(**JIT)
def visible_one(Xr, Yr, ax, ay, bx, by, nearest, outr):
    """Hull of ``[Xr]`` minus the umbra of ``[Yr]`` behind segment ``[a, b]``, into ``outr``."""
    V = np.empty((4, 2))
    zeta = np.empty(4, np.int64)
    coef = np.empty((3, 2))
    b = np.empty(4)
    acc = np.empty(4)
    _vertices(Yr, V)
    sure = True
    for k in range(4):
        zeta[k] = orient_sign_scalar(ax, ay, bx, by, V[k, 0], V[k, 1])
        if zeta[k] == 0:
            sure = False
    if not sure:
        outr[:, :] = Xr
        return
    acc[0], acc[1], acc[2], acc[3] = INF, -INF, INF, -INF
    for k in range(4):
        z = zeta[k]
        for h in range(3):
            if h == 0:      # ζ o(e1, e2, x) >= 0
                _orient_coef(ax, ay, bx, by, -z, coef, nearest)
            elif h == 1:    # ζ o(v, e1, x) <= 0
                _orient_coef(V[k, 0], V[k, 1], ax, ay, z, coef, nearest)
            else:           # ζ o(v, e2, x) >= 0
                _orient_coef(V[k, 0], V[k, 1], bx, by, -z, coef, nearest)
            b[0], b[1], b[2], b[3] = Xr[0, 0], Xr[0, 1], Xr[1, 0], Xr[1, 1]
            halfplane(b, coef, nearest)
            _join(acc, b)
    _store(acc, outr)


@njit(**JIT)
def _support(B, nx, ny):
    mx = (nx * B[0, 1] if nx > 0 else nx * B[0, 0]) + (ny * B[1, 1] if ny > 0 else ny * B[1, 0])
    mn = (nx * B[0, 0] if nx > 0 else nx * B[0, 1]) + (ny * B[1, 0] if ny > 0 else ny * B[1, 1])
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
def candidates(X, Y, segs, segmax, keep):
    scale = 1.0 + max(max(np.abs(X).max(), np.abs(Y).max()), segmax)
    tol = PRUNE_MARGIN * scale
    uxlo, uxhi = min(X[0, 0], Y[0, 0]), max(X[0, 1], Y[0, 1])
    uylo, uyhi = min(X[1, 0], Y[1, 0]), max(X[1, 1], Y[1, 1])
    cx = 0.5 * (Y[0, 1] + Y[0, 0]) - 0.5 * (X[0, 1] + X[0, 0])
    cy = 0.5 * (Y[1, 1] + Y[1, 0]) - 0.5 * (X[1, 1] + X[1, 0])
    same = (cx * cy) >= 0
    for k in range(segs.shape[0]):
        ax, ay, bx, by = segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1]
        ok = (min(ax, bx) <= uxhi + tol and max(ax, bx) >= uxlo - tol
              and min(ay, by) <= uyhi + tol and max(ay, by) >= uylo - tol)
        if ok:
            sep = _separated(X, Y, ax, ay, bx, by, -(by - ay), bx - ax, tol)
            for first in (True, False):
                if same:
                    ix = 0 if first else 1
                    iy = 1 if first else 0
                else:
                    ix = 1 if first else 0
                    iy = 1 if first else 0
                ddx = Y[0, ix] - X[0, ix]
                ddy = Y[1, iy] - X[1, iy]
                sep = sep or _separated(X, Y, ax, ay, bx, by, -ddy, ddx, tol)
            ok = not sep
        keep[k] = ok
