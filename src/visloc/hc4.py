"""Forward/backward (HC4) contraction of the constraints the contractors need.

The visibility contractors reduce to affine constraints ``a x + b y + c <= 0`` on a box
``[x] x [y]`` (DESIGN.md sections 3-4): ``orient(p, q, x)`` is affine in ``x`` for fixed
points ``p, q``. The coefficients are intervals (``(..., 2)`` arrays) that enclose the exact
real coefficients, so a contraction is sound for the exact constraint.

A constraint set is an array ``coef`` of shape ``(..., 3, 2)``: ``coef[..., 0, :] = [a]``,
``coef[..., 1, :] = [b]``, ``coef[..., 2, :] = [c]``. All functions broadcast over leading
axes and never loop in Python over boxes or constraints.
"""

from __future__ import annotations

import numpy as np

from .interval import INF, add_down, add_up, down, iadd, intersect, isub, up

__all__ = ["contract_add", "contract_halfplane", "contract_polygon", "eliminations"]


def contract_add(x1, x2, x3):
    """HC4 on ``x1 = x2 + x3`` (the paper's CSP example, Section II-A).

    Forward ``[x1] ∩= [x2] + [x3]``, then backward ``[x2] ∩= [x1] - [x3]`` and
    ``[x3] ∩= [x1] - [x2]``. Intervals are ``(..., 2)`` arrays; returns the three contracted.
    """
    x1 = np.asarray(x1, dtype=np.float64)
    x2 = np.asarray(x2, dtype=np.float64)
    x3 = np.asarray(x3, dtype=np.float64)
    x1 = intersect(x1, iadd(x2, x3))
    x2 = intersect(x2, isub(x1, x3))
    x3 = intersect(x3, isub(x1, x2))
    return x1, x2, x3


def _min_product(alo, ahi, xlo, xhi):
    """Lower bound of ``[a] * [x]`` rounded down (``0 * inf`` counts as 0)."""
    with np.errstate(invalid="ignore"):
        p = np.fmin(np.fmin(alo * xlo, alo * xhi), np.fmin(ahi * xlo, ahi * xhi))
    return down(np.where(np.isnan(p), 0.0, p))


def _solve_le(alo, ahi, r, lo, hi):
    """Contract ``[lo, hi]`` to the hull of ``{t : exists a in [alo, ahi], a t <= r}``.

    For ``a > 0``: ``t <= r / a_lo`` if ``r >= 0`` else ``r / a_hi``; for ``a < 0`` the mirror
    image gives a lower bound; where ``0 ∈ [a]`` nothing is removed (the hull is the line).
    """
    pos = alo > 0
    neg = ahi < 0
    rpos = r >= 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ub = up(r / np.where(rpos, alo, ahi))
        lb = down(r / np.where(rpos, ahi, alo))
    return np.where(neg, np.maximum(lo, lb), lo), np.where(pos, np.minimum(hi, ub), hi)


def _halfplane(xlo, xhi, ylo, yhi, alo, ahi, blo, bhi, clo):
    """One HC4 pass of ``a x + b y + c <= 0`` on bounds arrays; returns the four new bounds
    (empty where a lower bound exceeds its upper bound)."""
    rx = -add_down(_min_product(blo, bhi, ylo, yhi), clo)
    xlo, xhi = _solve_le(alo, ahi, rx, xlo, xhi)
    ry = -add_down(_min_product(alo, ahi, xlo, xhi), clo)
    ylo, yhi = _solve_le(blo, bhi, ry, ylo, yhi)
    # where both coefficients may vanish, only the forward test can see infeasibility
    flat = (alo <= 0) & (ahi >= 0) & (blo <= 0) & (bhi >= 0)
    if np.any(flat):
        fmin = add_down(add_down(_min_product(alo, ahi, xlo, xhi),
                                 _min_product(blo, bhi, ylo, yhi)), clo)
        bad = flat & (fmin > 0)
        xlo = np.where(bad, INF, xlo)
        xhi = np.where(bad, -INF, xhi)
    return xlo, xhi, ylo, yhi


def _pack(xlo, xhi, ylo, yhi) -> np.ndarray:
    out = np.stack([np.stack([xlo, xhi], -1), np.stack([ylo, yhi], -1)], -2)
    bad = (xlo > xhi) | (ylo > yhi) | np.isnan(xlo) | np.isnan(ylo)
    if np.any(bad):
        out = np.where(bad[..., None, None], np.array([[INF, -INF], [INF, -INF]]), out)
    return out


def contract_halfplane(boxes, coef) -> np.ndarray:
    """Contract boxes to the half-plane ``a x + b y + c <= 0`` (one HC4 pass, exact hull).

    Backward on ``x``: ``a x <= -(b y + c)`` with ``y`` at its most favourable value; then on
    ``y`` with the contracted ``x``. For one affine constraint in two variables this single
    pass yields the exact hull of ``box ∩ half-plane`` (up to outward rounding).
    ``boxes`` ``(..., 2, 2)`` and ``coef`` ``(..., 3, 2)`` broadcast together.
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    coef = np.asarray(coef, dtype=np.float64)
    b = np.broadcast_arrays(boxes[..., 0, 0], boxes[..., 0, 1], boxes[..., 1, 0],
                            boxes[..., 1, 1], coef[..., 0, 0], coef[..., 0, 1],
                            coef[..., 1, 0], coef[..., 1, 1], coef[..., 2, 0])
    return _pack(*_halfplane(*b))


def _scaled_sum(lam, ci, mu, cj):
    """``lam [ci] + mu [cj]`` for float multipliers ``lam, mu >= 0``, rounded outward."""
    lo = add_down(down(lam * ci[..., 0]), down(mu * cj[..., 0]))
    hi = add_up(up(lam * ci[..., 1]), up(mu * cj[..., 1]))
    return np.stack([lo, hi], axis=-1)


def eliminations(coef) -> np.ndarray:
    """Fourier-Motzkin combinations of pairs of half-planes that eliminate one variable.

    For constraints ``i, j`` whose ``y`` coefficients have certainly opposite signs,
    ``|b_j| (a_i x + b_i y + c_i) + |b_i| (a_j x + b_j y + c_j) <= 0`` is implied (positive
    combination; multipliers are floats, so the result stays sound) and ``y`` nearly cancels;
    likewise for ``x``. Where a pair does not qualify the combination is the trivial
    ``0 <= 0``. Input ``(..., k, 3, 2)``, output ``(..., k (k - 1), 3, 2)``.
    """
    coef = np.asarray(coef, dtype=np.float64)
    k = coef.shape[-3]
    ii, jj = np.triu_indices(k, 1)
    ci = coef[..., ii, :, :]
    cj = coef[..., jj, :, :]
    out = []
    for var in (1, 0):  # eliminate y, then x
        li, hi_ = ci[..., var, 0], ci[..., var, 1]
        lj, hj = cj[..., var, 0], cj[..., var, 1]
        ok = ((li > 0) & (hj < 0)) | ((hi_ < 0) & (lj > 0))
        lam = np.where(ok, np.abs(0.5 * (lj + hj)), 0.0)[..., None]
        mu = np.where(ok, np.abs(0.5 * (li + hi_)), 0.0)[..., None]
        out.append(_scaled_sum(lam, ci, mu, cj))
    return np.concatenate(out, axis=-3)


def contract_polygon(boxes, coef) -> np.ndarray:
    """Hull of ``box ∩ {a_t x + b_t y + c_t <= 0, t = 1..k}`` (a convex polygon).

    HC4 alone is not exact on an intersection of half-planes (a corner cut by two constraints
    together is missed). Adding the pairwise Fourier-Motzkin eliminations (which give the exact
    projection of a 2-D polygon onto each axis) and contracting once by every constraint gives
    the exact hull, up to outward rounding. ``boxes`` ``(..., 2, 2)``, ``coef`` ``(..., k, 3, 2)``.
    """
    coef = np.asarray(coef, dtype=np.float64)
    allc = np.concatenate([eliminations(coef), coef], axis=-3)
    boxes = np.asarray(boxes, dtype=np.float64)
    shape = np.broadcast_shapes(boxes.shape[:-2], allc.shape[:-3])
    boxes = np.broadcast_to(boxes, (*shape, 2, 2))
    allc = np.broadcast_to(allc, (*shape, *allc.shape[-3:]))
    bounds = (boxes[..., 0, 0], boxes[..., 0, 1], boxes[..., 1, 0], boxes[..., 1, 1])
    for t in range(allc.shape[-3]):  # a fixed, small number of constraints (k + k(k-1))
        c = allc[..., t, :, :]
        bounds = _halfplane(*bounds, c[..., 0, 0], c[..., 0, 1], c[..., 1, 0], c[..., 1, 1],
                            c[..., 2, 0])
    return _pack(*bounds)
