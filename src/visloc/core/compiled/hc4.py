"""Forward/backward (HC4) contraction of affine constraints, compiled.

The visibility contractors reduce to affine constraints ``a x + b y + c <= 0`` on a box
``[x] x [y]``: ``orient(p, q, x)`` is affine in ``x`` for fixed points ``p, q`` (paper
Section III). The coefficients are intervals enclosing the exact reals, so a contraction is
sound for the exact constraint. In the compiled functions a constraint is a ``(3, 2)`` array
``[[a_lo, a_hi], [b_lo, b_hi], [c_lo, c_hi]]`` and a box is passed as its bounds
``[xlo, xhi, ylo, yhi]``.

- :func:`halfplane`: one HC4 pass, which for one affine constraint in two variables is the
  exact hull of ``box ∩ half-plane`` (up to outward rounding).
- :func:`polygon`: HC4 alone is not exact on an intersection of half-planes (a corner cut by
  two constraints together is missed); adding the pairwise Fourier-Motzkin eliminations
  (the exact projection of a 2-D polygon on each axis) first makes it exact.

The paper's CSP example over arrays, HC4 on ``x1 = x2 + x3``, is
:func:`visloc.core.interval.contract_add`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import (
    INF,
    JIT,
    add_dn,
    add_up,
    dn,
    min_product,
    nan_max,
    nan_min,
    up,
)

__all__ = ["halfplane", "polygon"]


@njit(**JIT)
def _solve_le(alo, ahi, r, lo, hi):
    """Contract ``[lo, hi]`` to the hull of ``{t : exists a in [alo, ahi], a t <= r}``: for
    ``a > 0`` ``t <= r / a`` (its largest value), for ``a < 0`` the mirror image; nothing
    where ``0 ∈ [a]``."""
    rpos = r >= 0
    ub = up(r / (alo if rpos else ahi))
    lb = dn(r / (ahi if rpos else alo))
    if ahi < 0:
        lo = nan_max(lo, lb)
    if alo > 0:
        hi = nan_min(hi, ub)
    return lo, hi


@njit(**JIT)
def halfplane(b, c, nearest):
    """HC4 of ``c[0] x + c[1] y + c[2] <= 0`` on bounds ``b = [xlo, xhi, ylo, yhi]`` in place;
    ``c`` is ``(3, 2)``."""
    alo, ahi, blo, bhi, clo = c[0, 0], c[0, 1], c[1, 0], c[1, 1], c[2, 0]
    rx = -add_dn(min_product(blo, bhi, b[2], b[3]), clo, nearest)
    b[0], b[1] = _solve_le(alo, ahi, rx, b[0], b[1])
    ry = -add_dn(min_product(alo, ahi, b[0], b[1]), clo, nearest)
    b[2], b[3] = _solve_le(blo, bhi, ry, b[2], b[3])
    if alo <= 0 and ahi >= 0 and blo <= 0 and bhi >= 0:
        fmin = add_dn(add_dn(min_product(alo, ahi, b[0], b[1]),
                               min_product(blo, bhi, b[2], b[3]), nearest), clo, nearest)
        if fmin > 0:
            b[0] = INF
            b[1] = -INF


@njit(**JIT)
def _scaled(lam, ci, mu, cj, out, nearest):
    """``out = lam [ci] + mu [cj]`` for float multipliers ``lam, mu >= 0``, outward (a positive
    combination of two constraints is implied by them, whatever the float multipliers)."""
    for t in range(3):
        out[t, 0] = add_dn(dn(lam * ci[t, 0]), dn(mu * cj[t, 0]), nearest)
        out[t, 1] = add_up(up(lam * ci[t, 1]), up(mu * cj[t, 1]), nearest)


@njit(**JIT)
def polygon(X, cons, nearest):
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
            halfplane(b, tmp, nearest)
    for t in range(3):
        halfplane(b, cons[t], nearest)
    return b
