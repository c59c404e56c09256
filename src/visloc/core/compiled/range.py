"""The range separator's compiled kernels: ``|x1 - x2| <= r`` holds, or fails.

- holds: ``x1 ∈ [x2] ⊕ D(r)``, the box grown by a disc: the union of the box grown by ``r``
  along x, along y, and the four discs ``D(c, r)`` at its corners ``c``. The hull of
  ``[x1] ∩`` each piece is exact (for a disc: ``x`` ranges over
  ``cx ± sqrt(r² - dy²)``, ``dy`` the distance from ``cy`` to ``[x1]``'s y-interval), so the
  hull of their union is the exact hull of ``[x1] ∩ ([x2] ⊕ D(r))``.
- fails: some point of ``[x2]`` is farther than ``r``, i.e. the farthest corner is:
  ``x1 ∈ ∪_c ([x1] \\ D(c, r))``. The x-projection of ``[x1] \\ D(c, r)`` is ``[x1]``'s
  x-interval minus the open interval ``cx ± sqrt(r² - M²)``, ``M`` the largest y-distance
  from ``cy`` to ``[x1]``; its hull, exactly, and likewise in y.

Both are applied to ``[x1]`` from ``[x2]``, then to ``[x2]`` from the new ``[x1]``. Square
roots are correctly rounded (IEEE 754), so one ulp outward after each encloses the reals.
(The one-ulp steps and sums are the bit operations of :mod:`visloc.core.compiled.rounding`,
without a library call; the bounds travel as tuples.)
"""

from __future__ import annotations

import math

from numba import njit

from visloc.core.compiled.rounding import INF, JIT, add_dn, add_up
from visloc.core.compiled.rounding import next_dn as dn
from visloc.core.compiled.rounding import next_up as up

__all__ = ["range_pair"]


@njit(**JIT)
def _dist_lo(c, lo, hi, nearest):
    """Lower bound of the distance from ``c`` to ``[lo, hi]``."""
    if c < lo:
        return add_dn(lo, -c, nearest)
    if c > hi:
        return add_dn(c, -hi, nearest)
    return 0.0


@njit(**JIT)
def _far_up(c, lo, hi, nearest):
    """Upper bound of the largest distance from ``c`` to a point of ``[lo, hi]``."""
    return max(add_up(hi, -c, nearest), add_up(c, -lo, nearest))


@njit(**JIT)
def _grow(acc, xlo, xhi, ylo, yhi):
    """``acc`` (bounds ``(xlo, xhi, ylo, yhi)``) grown to hold a non-empty box."""
    if xlo <= xhi and ylo <= yhi:
        return min(acc[0], xlo), max(acc[1], xhi), min(acc[2], ylo), max(acc[3], yhi)
    return acc


@njit(**JIT)
def _near(X, Y, r, nearest, out):
    """Hull of ``[X] ∩ ([Y] ⊕ D(r))`` into ``out`` (canonical empty if empty)."""
    acc = (INF, -INF, INF, -INF)
    # the box grown along x, and along y
    acc = _grow(acc, max(X[0, 0], add_dn(Y[0, 0], -r, nearest)),
                min(X[0, 1], add_up(Y[0, 1], r, nearest)), max(X[1, 0], Y[1, 0]),
                min(X[1, 1], Y[1, 1]))
    acc = _grow(acc, max(X[0, 0], Y[0, 0]), min(X[0, 1], Y[0, 1]),
                max(X[1, 0], add_dn(Y[1, 0], -r, nearest)),
                min(X[1, 1], add_up(Y[1, 1], r, nearest)))
    r2 = up(r * r)
    for i in range(2):
        cx = Y[0, i]
        for j in range(2):
            cy = Y[1, j]
            dy = _dist_lo(cy, X[1, 0], X[1, 1], nearest)
            dx = _dist_lo(cx, X[0, 0], X[0, 1], nearest)
            if dy > r or dx > r:
                continue
            hx = up(math.sqrt(max(add_up(r2, -dn(dy * dy), nearest), 0.0)))
            hy = up(math.sqrt(max(add_up(r2, -dn(dx * dx), nearest), 0.0)))
            acc = _grow(acc, max(X[0, 0], add_dn(cx, -hx, nearest)),
                        min(X[0, 1], add_up(cx, hx, nearest)),
                        max(X[1, 0], add_dn(cy, -hy, nearest)),
                        min(X[1, 1], add_up(cy, hy, nearest)))
    _store(acc, out)


@njit(**JIT)
def _outside(lo, hi, c, s, nearest):
    """Hull of ``[lo, hi]`` minus the open interval ``(c - s, c + s)`` (shrunk to be safe)."""
    rlo = add_up(c, -s, nearest)  # the removed interval, inside the exact one
    rhi = add_dn(c, s, nearest)
    nlo = lo if (lo <= rlo or lo >= rhi) else rhi
    nhi = hi if (hi >= rhi or hi <= rlo) else rlo
    return nlo, nhi


@njit(**JIT)
def _far(X, Y, r, nearest, out):
    """Hull of ``{x ∈ [X] : some point of [Y] is farther than r}`` into ``out``."""
    acc = (INF, -INF, INF, -INF)
    r2 = dn(r * r)
    for i in range(2):
        cx = Y[0, i]
        for j in range(2):
            cy = Y[1, j]
            my = _far_up(cy, X[1, 0], X[1, 1], nearest)
            mx = _far_up(cx, X[0, 0], X[0, 1], nearest)
            sx2 = add_dn(r2, -up(my * my), nearest)
            sy2 = add_dn(r2, -up(mx * mx), nearest)
            xlo, xhi, ylo, yhi = X[0, 0], X[0, 1], X[1, 0], X[1, 1]
            if sx2 > 0:
                xlo, xhi = _outside(xlo, xhi, cx, dn(math.sqrt(sx2)), nearest)
            if sy2 > 0:
                ylo, yhi = _outside(ylo, yhi, cy, dn(math.sqrt(sy2)), nearest)
            acc = _grow(acc, xlo, xhi, ylo, yhi)
    _store(acc, out)


@njit(**JIT)
def _store(acc, out):
    if acc[0] > acc[1] or acc[2] > acc[3]:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = INF, -INF, INF, -INF
    else:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = acc[0], acc[1], acc[2], acc[3]


@njit(**JIT)
def range_pair(X, Y, holds, r, nearest, X1, Y1):
    """One pair: contract ``(X, Y)`` to ``|x1 - x2| <= r`` (``holds``) or ``> r`` into
    ``X1, Y1``, ``[x1]`` first then ``[x2]`` from it; both canonical-empty if inconsistent."""
    if holds:
        _near(X, Y, r, nearest, X1)
    else:
        _far(X, Y, r, nearest, X1)
    if X1[0, 0] > X1[0, 1]:
        Y1[:, :] = X1
        return
    if holds:
        _near(Y, X1, r, nearest, Y1)
    else:
        _far(Y, X1, r, nearest, Y1)
    if Y1[0, 0] > Y1[0, 1]:
        X1[:, :] = Y1
