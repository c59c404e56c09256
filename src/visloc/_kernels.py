"""Compiled (Numba) per-row kernels of the two contractors, one segment per row.

The NumPy code in :mod:`visloc.contractors` is vectorized over rows, but each row needs a few
hundred tiny interval operations, so at the sizes of a real iteration (about a thousand rows)
NumPy's per-call overhead dominates (``visloc bench`` shows it). These kernels are a
line-by-line scalar transcription of :func:`visloc.contractors._visible_side_numpy` and
:func:`visloc.contractors._hidden_side_numpy`, with the same operations in the same order and
the same outward rounding (``nextafter``; TwoSum-exact sums under round-to-nearest), so they
return the same boxes; a test checks that they agree bit for bit.

Imported only when Numba is installed (``pip install visloc[fast]``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_INF = np.inf
_ERR = 2.0 * (3.0 + 16.0 * 2.0**-53) * 2.0**-53
_TINY = 1e-290

_opts = dict(cache=True, error_model="numpy", nogil=True)


@njit(**_opts)
def _dn(x):
    return np.nextafter(x, -_INF)


@njit(**_opts)
def _up(x):
    return np.nextafter(x, _INF)


@njit(**_opts)
def _add_dn(a, b, nearest):
    s = a + b
    if math.isinf(a) or math.isinf(b):
        return s
    if not nearest:
        return _dn(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if e < 0 or e != e:
        return _dn(s)
    return s


@njit(**_opts)
def _add_up(a, b, nearest):
    s = a + b
    if math.isinf(a) or math.isinf(b):
        return s
    if not nearest:
        return _up(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if e > 0 or e != e:
        return _up(s)
    return s


@njit(**_opts)
def _fmin(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a < b else b


@njit(**_opts)
def _nmax(a, b):
    if a != a or b != b:
        return np.nan
    return a if a > b else b


@njit(**_opts)
def _nmin(a, b):
    if a != a or b != b:
        return np.nan
    return a if a < b else b


@njit(**_opts)
def _min_product(alo, ahi, xlo, xhi):
    p = _fmin(_fmin(alo * xlo, alo * xhi), _fmin(ahi * xlo, ahi * xhi))
    if p != p:
        p = 0.0
    return _dn(p)


@njit(**_opts)
def _solve_le(alo, ahi, r, lo, hi):
    rpos = r >= 0
    ub = _up(r / (alo if rpos else ahi))
    lb = _dn(r / (ahi if rpos else alo))
    if ahi < 0:
        lo = _nmax(lo, lb)
    if alo > 0:
        hi = _nmin(hi, ub)
    return lo, hi


@njit(**_opts)
def _halfplane(b, c, nearest):
    """HC4 of ``c[0] x + c[1] y + c[2] <= 0`` on bounds ``b = [xlo, xhi, ylo, yhi]`` in place;
    ``c`` is ``(3, 2)``."""
    alo, ahi, blo, bhi, clo = c[0, 0], c[0, 1], c[1, 0], c[1, 1], c[2, 0]
    rx = -_add_dn(_min_product(blo, bhi, b[2], b[3]), clo, nearest)
    b[0], b[1] = _solve_le(alo, ahi, rx, b[0], b[1])
    ry = -_add_dn(_min_product(alo, ahi, b[0], b[1]), clo, nearest)
    b[2], b[3] = _solve_le(blo, bhi, ry, b[2], b[3])
    if alo <= 0 and ahi >= 0 and blo <= 0 and bhi >= 0:
        fmin = _add_dn(_add_dn(_min_product(alo, ahi, b[0], b[1]),
                               _min_product(blo, bhi, b[2], b[3]), nearest), clo, nearest)
        if fmin > 0:
            b[0] = _INF
            b[1] = -_INF


@njit(**_opts)
def _bad(b):
    return (b[0] > b[1]) or (b[2] > b[3]) or (b[0] != b[0]) or (b[2] != b[2])


@njit(**_opts)
def _join(acc, b):
    """``acc = hull(acc, b)`` for bounds ``[xlo, xhi, ylo, yhi]`` (``b`` skipped if empty)."""
    if _bad(b):
        return
    acc[0] = min(acc[0], b[0])
    acc[1] = max(acc[1], b[1])
    acc[2] = min(acc[2], b[2])
    acc[3] = max(acc[3], b[3])


@njit(**_opts)
def _vertices(B, V):
    """The 4 vertices of box ``B`` into ``V`` ``(4, 2)``: ll, lr, ur, ul (as geometry.vertices)."""
    V[0, 0], V[0, 1] = B[0, 0], B[1, 0]
    V[1, 0], V[1, 1] = B[0, 1], B[1, 0]
    V[2, 0], V[2, 1] = B[0, 1], B[1, 1]
    V[3, 0], V[3, 1] = B[0, 0], B[1, 1]


@njit(**_opts)
def _store(acc, outr):
    """Bounds ``[xlo, xhi, ylo, yhi]`` into box ``outr`` ``(2, 2)`` (canonical if empty)."""
    if acc[0] > acc[1]:
        outr[0, 0], outr[0, 1], outr[1, 0], outr[1, 1] = _INF, -_INF, _INF, -_INF
    else:
        outr[0, 0], outr[0, 1], outr[1, 0], outr[1, 1] = acc[0], acc[1], acc[2], acc[3]


@njit(**_opts)
def _scaled(lam, ci, mu, cj, out, nearest):
    for t in range(3):
        out[t, 0] = _add_dn(_dn(lam * ci[t, 0]), _dn(mu * cj[t, 0]), nearest)
        out[t, 1] = _add_up(_up(lam * ci[t, 1]), _up(mu * cj[t, 1]), nearest)


@njit(**_opts)
def _polygon(X, cons, nearest):
    """Exact hull of ``X ∩`` three half-planes ``cons`` ``(3, 3, 2)`` (Fourier-Motzkin pairs
    first, eliminating y then x, then the three originals), as bounds."""
    b = np.empty(4)
    b[0], b[1], b[2], b[3] = X[0, 0], X[0, 1], X[1, 0], X[1, 1]
    tmp = np.empty((3, 2))
    for var in (1, 0):
        for i, j in ((0, 1), (0, 2), (1, 2)):
            li, hi_, lj, hj = cons[i, var, 0], cons[i, var, 1], cons[j, var, 0], cons[j, var, 1]
            ok = (li > 0 and hj < 0) or (hi_ < 0 and lj > 0)
            lam = abs(0.5 * (lj + hj)) if ok else 0.0
            mu = abs(0.5 * (li + hi_)) if ok else 0.0
            _scaled(lam, cons[i], mu, cons[j], tmp, nearest)
            _halfplane(b, tmp, nearest)
    for t in range(3):
        _halfplane(b, cons[t], nearest)
    return b


@njit(**_opts)
def _diff(q, p, nearest):
    return _add_dn(q, -p, nearest), _add_up(q, -p, nearest)


@njit(**_opts)
def _mul_lo_hi(alo, ahi, blo, bhi):
    p0, p1, p2, p3 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
    p0 = 0.0 if p0 != p0 else p0
    p1 = 0.0 if p1 != p1 else p1
    p2 = 0.0 if p2 != p2 else p2
    p3 = 0.0 if p3 != p3 else p3
    return _dn(min(min(p0, p1), min(p2, p3))), _up(max(max(p0, p1), max(p2, p3)))


@njit(**_opts)
def _orient_coef(px, py, qx, qy, sign, out, nearest):
    """``out`` ``(3, 2)`` = coefficients of ``sign * orient(p, q, x)`` (see geometry)."""
    dxl, dxh = _diff(qx, px, nearest)
    dyl, dyh = _diff(qy, py, nearest)
    m1l, m1h = _mul_lo_hi(dyl, dyh, px, px)
    m2l, m2h = _mul_lo_hi(dxl, dxh, py, py)
    cl = _add_dn(m1l, -m2h, nearest)
    ch = _add_up(m1h, -m2l, nearest)
    if sign > 0:
        out[0, 0], out[0, 1] = -dyh, -dyl
        out[1, 0], out[1, 1] = dxl, dxh
        out[2, 0], out[2, 1] = cl, ch
    else:
        out[0, 0], out[0, 1] = dyl, dyh
        out[1, 0], out[1, 1] = -dxh, -dxl
        out[2, 0], out[2, 1] = -ch, -cl


@njit(**_opts)
def _sign(px, py, qx, qy, rx, ry):
    t1 = (qx - px) * (ry - py)
    t2 = (qy - py) * (rx - px)
    det = t1 - t2
    if abs(det) > _ERR * (abs(t1) + abs(t2)) + _TINY:
        return 1 if det > 0 else -1
    return 0


@njit(**_opts)
def _idiv_lo_hi(alo, ahi, blo, bhi):
    if blo <= 0 and bhi >= 0:
        return -_INF, _INF
    q0, q1, q2, q3 = alo / blo, alo / bhi, ahi / blo, ahi / bhi
    return _dn(min(min(q0, q1), min(q2, q3))), _up(max(max(q0, q1), max(q2, q3)))


@njit(**_opts)
def _chord(B, ex, ey, d, nearest):
    t0, t1 = -_INF, _INF
    for axis in range(2):
        e = ex if axis == 0 else ey
        nlo = _add_dn(B[axis, 0], -e, nearest)
        nhi = _add_up(B[axis, 1], -e, nearest)
        dlo, dhi = d[axis, 0], d[axis, 1]
        if dlo == 0 and dhi == 0:
            if nlo > 0 or nhi < 0:
                t0, t1 = _INF, -_INF
        else:
            tl, th = _idiv_lo_hi(nlo, nhi, dlo, dhi)
            t0 = _nmax(t0, tl)
            t1 = _nmin(t1, th)
    return t0, t1


@njit(**_opts)
def _corners_inside(Xr, px, py, qx, qy, want):
    """All 4 corners of box ``Xr`` have certified ``sign orient(p, q, corner) == want``."""
    for i in range(2):
        for j in range(2):
            if _sign(px, py, qx, qy, Xr[0, i], Xr[1, j]) != want:
                return False
    return True


@njit(**_opts)
def _hidden_one(Xr, Yr, ax, ay, bx, by, nearest, outr):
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
    acc[0], acc[1], acc[2], acc[3] = _INF, -_INF, _INF, -_INF
    # points of X on the segment
    tx0, tx1 = _chord(Xr, ax, ay, d, nearest)
    tx0, tx1 = max(tx0, 0.0), min(tx1, 1.0)
    if tx0 <= tx1:
        for k in range(2):
            ek = ax if k == 0 else ay
            ml, mh = _mul_lo_hi(tx0, max(tx0, tx1), d[k, 0], d[k, 1])
            xs[2 * k] = max(_add_dn(ek, ml, nearest), Xr[k, 0])
            xs[2 * k + 1] = min(_add_up(ek, mh, nearest), Xr[k, 1])
        _join(acc, xs)
    _vertices(Yr, V)
    for k in range(4):
        side[k] = _sign(ax, ay, bx, by, V[k, 0], V[k, 1])
        for j in range(4):
            S1[k, j] = _sign(ax, ay, V[k, 0], V[k, 1], V[j, 0], V[j, 1])
            S2[k, j] = _sign(bx, by, V[k, 0], V[k, 1], V[j, 0], V[j, 1])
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
                _join(acc, _polygon(Xr, cons, nearest))
    if whole:
        outr[:, :] = Xr
    else:
        _store(acc, outr)


@njit(**_opts)
def hidden_rows(X, Y, e1, e2, nearest):
    """Per row: hull of ``[X] ∩ P`` (``P`` the penumbra of ``[Y]`` behind segment ``[e1, e2]``)."""
    out = np.empty((X.shape[0], 2, 2))
    for r in range(X.shape[0]):
        _hidden_one(X[r], Y[r], e1[r, 0], e1[r, 1], e2[r, 0], e2[r, 1], nearest, out[r])
    return out


@njit(**_opts)
def _visible_one(Xr, Yr, ax, ay, bx, by, nearest, outr):
    """Hull of ``[Xr]`` minus the umbra of ``[Yr]`` behind segment ``[a, b]``, into ``outr``."""
    V = np.empty((4, 2))
    zeta = np.empty(4, np.int64)
    coef = np.empty((3, 2))
    b = np.empty(4)
    acc = np.empty(4)
    _vertices(Yr, V)
    sure = True
    for k in range(4):
        zeta[k] = _sign(ax, ay, bx, by, V[k, 0], V[k, 1])
        if zeta[k] == 0:
            sure = False
    if not sure:
        outr[:, :] = Xr
        return
    acc[0], acc[1], acc[2], acc[3] = _INF, -_INF, _INF, -_INF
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
            _halfplane(b, coef, nearest)
            _join(acc, b)
    _store(acc, outr)


@njit(**_opts)
def visible_rows(X, Y, e1, e2, nearest):
    """Per row: hull of ``[X]`` minus the umbra of ``[Y]`` behind segment ``[e1, e2]``."""
    out = np.empty((X.shape[0], 2, 2))
    for r in range(X.shape[0]):
        _visible_one(X[r], Y[r], e1[r, 0], e1[r, 1], e2[r, 0], e2[r, 1], nearest, out[r])
    return out


# ------------------------------------------------------------------ the paper's sequential pass
@njit(**_opts)
def _support(B, nx, ny):
    mx = (nx * B[0, 1] if nx > 0 else nx * B[0, 0]) + (ny * B[1, 1] if ny > 0 else ny * B[1, 0])
    mn = (nx * B[0, 0] if nx > 0 else nx * B[0, 1]) + (ny * B[1, 0] if ny > 0 else ny * B[1, 1])
    return mn, mx


@njit(**_opts)
def _separated(X, Y, ax, ay, bx, by, nx, ny, tol):
    t = tol * (abs(nx) + abs(ny))
    a1, b1 = _support(X, nx, ny)
    a2, b2 = _support(Y, nx, ny)
    lo = min(a1, a2)
    hi = max(b1, b2)
    s1 = nx * ax + ny * ay
    s2 = nx * bx + ny * by
    return max(s1, s2) < lo - t or min(s1, s2) > hi + t


@njit(**_opts)
def _candidates(X, Y, segs, segmax, keep):
    """``visloc.contractors.candidates`` for one pair, operation for operation."""
    scale = 1.0 + max(max(np.abs(X).max(), np.abs(Y).max()), segmax)
    tol = 1e-9 * scale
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


@njit(**_opts)
def _is_empty(B):
    return not (B[0, 0] <= B[0, 1] and B[1, 0] <= B[1, 1])


@njit(**_opts)
def _phase_one(A, B, segs, keep, visible, nearest, out):
    """``out`` = ``A`` contracted from ``B`` over the kept segments: intersection of the
    per-segment results (C_V) or their hull (C_notV; none kept: empty)."""
    row = np.empty((2, 2))
    if visible:
        out[:, :] = A
        for k in range(segs.shape[0]):
            if keep[k]:
                _visible_one(A, B, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1],
                             nearest, row)
                for ax in range(2):
                    out[ax, 0] = _nmax(out[ax, 0], row[ax, 0])
                    out[ax, 1] = _nmin(out[ax, 1], row[ax, 1])
        return
    acc = np.empty(4)
    acc[0], acc[1], acc[2], acc[3] = _INF, -_INF, _INF, -_INF
    flat = np.empty(4)
    for k in range(segs.shape[0]):
        if keep[k]:
            _hidden_one(A, B, segs[k, 0, 0], segs[k, 0, 1], segs[k, 1, 0], segs[k, 1, 1],
                        nearest, row)
            if (row[0, 0] == A[0, 0] and row[0, 1] == A[0, 1] and row[1, 0] == A[1, 0]
                    and row[1, 1] == A[1, 1]):
                acc[0], acc[1], acc[2], acc[3] = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
                break  # the union already covers [A]
            flat[0], flat[1], flat[2], flat[3] = row[0, 0], row[0, 1], row[1, 0], row[1, 1]
            _join(acc, flat)
    out[0, 0], out[0, 1] = _nmax(A[0, 0], acc[0]), _nmin(A[0, 1], acc[1])
    out[1, 0], out[1, 1] = _nmax(A[1, 0], acc[2]), _nmin(A[1, 1], acc[3])


@njit(**_opts)
def paper_pass(boxes, predicted, I, J, seen, inner, outer, nearest, frozen, events):
    """The paper's sequential pass (Algorithm 2) over ordered pairs ``(I[k], J[k])``, in place.

    Each pair is contracted with ``contract_visible`` / ``contract_hidden`` (one round) from the
    boxes as already contracted; a box emptied is reset to ``predicted`` and frozen, and
    ``events[e] = (k, robot)`` is recorded. Returns the number of events.
    """
    keep_in = np.empty(inner.shape[0], np.bool_)
    keep_out = np.empty(outer.shape[0], np.bool_)
    inmax = np.abs(inner).max() if inner.shape[0] else 0.0
    outmax = np.abs(outer).max() if outer.shape[0] else 0.0
    X1 = np.empty((2, 2))
    Y1 = np.empty((2, 2))
    ne = 0
    for k in range(I.shape[0]):
        i, j = I[k], J[k]
        if frozen[i] or frozen[j]:
            continue
        X = boxes[i].copy()
        Y = boxes[j].copy()
        _contract_one(X, Y, seen[k], inner, outer, inmax, outmax, keep_in, keep_out, nearest,
                      X1, Y1)
        dead = _is_empty(X1) or _is_empty(Y1)
        for r, box in ((i, X1), (j, Y1)):
            if dead:
                events[ne, 0], events[ne, 1] = k, r
                ne += 1
                frozen[r] = True
                boxes[r] = predicted[r]
            else:
                boxes[r] = box
    return ne


@njit(**_opts)
def _contract_one(X, Y, seen, inner, outer, inmax, outmax, keep_in, keep_out, nearest, X1, Y1):
    """One pair, one round: C_V (``seen``) or C_notV, ``[x1]`` then ``[x2]``; both empty when
    the pair is inconsistent. Exactly ``contract_visible`` / ``contract_hidden`` with
    ``rounds=1``."""
    if seen:
        segs, keep, smax = inner, keep_in, inmax
    else:
        segs, keep, smax = outer, keep_out, outmax
    if segs.shape[0] == 0:
        if seen:
            X1[:, :] = X
            Y1[:, :] = Y
            return
        X1[0, 0], X1[0, 1], X1[1, 0], X1[1, 1] = _INF, -_INF, _INF, -_INF
        Y1[:, :] = X1
        return
    _candidates(X, Y, segs, smax, keep)
    _phase_one(X, Y, segs, keep, seen, nearest, X1)
    if _is_empty(X1):
        Y1[:, :] = Y
    else:
        _phase_one(Y, X1, segs, keep, seen, nearest, Y1)
    if _is_empty(X1) or _is_empty(Y1):
        X1[0, 0], X1[0, 1], X1[1, 0], X1[1, 1] = _INF, -_INF, _INF, -_INF
        Y1[:, :] = X1


@njit(**_opts)
def contract_pairs(B1, B2, seen, inner, outer, nearest):
    """Every pair ``k`` contracted from the same boxes ``(B1[k], B2[k])`` (one round), as
    ``Team`` does per fixpoint sweep; returns ``(R1, R2)`` with canonical empty boxes."""
    p = B1.shape[0]
    R1 = np.empty((p, 2, 2))
    R2 = np.empty((p, 2, 2))
    keep_in = np.empty(inner.shape[0], np.bool_)
    keep_out = np.empty(outer.shape[0], np.bool_)
    inmax = np.abs(inner).max() if inner.shape[0] else 0.0
    outmax = np.abs(outer).max() if outer.shape[0] else 0.0
    for k in range(p):
        _contract_one(B1[k], B2[k], seen[k], inner, outer, inmax, outmax, keep_in, keep_out,
                      nearest, R1[k], R2[k])
    return R1, R2
