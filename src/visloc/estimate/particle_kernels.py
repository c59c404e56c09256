"""Compiled kernels of the particle point estimator (:mod:`visloc.estimate.particles`).

Batched over robots x particles (arrays ``(n, P, ...)``); the random numbers come in as
arrays drawn by the caller's NumPy generator, so a seed fixes every result. None of this is
part of the guarantee: the particles only give a point estimate inside the guaranteed
boxes, so plain float arithmetic is used.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visloc.core.compiled.rounding import JIT

__all__ = ["propagate", "paired", "weigh", "confine", "resample", "moments"]


@njit(**JIT)
def propagate(X, d, th, e, h, U):
    """Move every particle by a displacement drawn in the motion model's bounds:
    ``x += δ (cos φ, sin φ)``, ``δ ~ U[d~ / (1 + e), d~ / (1 - e)]``, ``φ ~ U[θ~ - h, θ~ + h]``
    (``U`` ``(n, P, 2)`` uniforms in [0, 1))."""
    n, P = X.shape[0], X.shape[1]
    for i in range(n):
        lo, hi = d[i] / (1.0 + e), d[i] / (1.0 - e)
        for p in range(P):
            dist = lo + U[i, p, 0] * (hi - lo)
            phi = th[i] - h + 2.0 * h * U[i, p, 1]
            X[i, p, 0] += dist * math.cos(phi)
            X[i, p, 1] += dist * math.sin(phi)


@njit(**JIT)
def paired(X, U):
    """``X`` with each robot's particles in a random order (Fisher–Yates with the uniforms
    ``U`` ``(n, P)``): ``out[j, p]`` is the particle of robot j paired with particle p of any
    other robot."""
    n, P = X.shape[0], X.shape[1]
    out = X.copy()
    for j in range(n):
        for p in range(P - 1, 0, -1):
            q = min(int(U[j, p] * (p + 1)), p)
            out[j, p, 0], out[j, q, 0] = out[j, q, 0], out[j, p, 0]
            out[j, p, 1], out[j, q, 1] = out[j, q, 1], out[j, p, 1]
    return out


@njit(**JIT)
def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(**JIT)
def _on(ax, ay, bx, by, px, py):
    """``p`` (collinear with ``[a, b]``) lies within the segment's bounding box."""
    return min(ax, bx) <= px <= max(ax, bx) and min(ay, by) <= py <= max(ay, by)


@njit(**JIT)
def _meets(ax, ay, bx, by, cx, cy, dx, dy):
    """Closed segments ``[a, b]`` and ``[c, d]`` meet (float orientation signs)."""
    d1 = _orient(cx, cy, dx, dy, ax, ay)
    d2 = _orient(cx, cy, dx, dy, bx, by)
    d3 = _orient(ax, ay, bx, by, cx, cy)
    d4 = _orient(ax, ay, bx, by, dx, dy)
    if ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0)
                                                          or (d3 < 0 and d4 > 0)):
        return True
    return ((d1 == 0 and _on(cx, cy, dx, dy, ax, ay)) or (d2 == 0 and _on(cx, cy, dx, dy, bx, by))
            or (d3 == 0 and _on(ax, ay, bx, by, cx, cy))
            or (d4 == 0 and _on(ax, ay, bx, by, dx, dy)))


@njit(**JIT)
def _hull(pts):
    """Convex hull (counter-clockwise, collinear points dropped) of ``pts`` ``(m, 2)``:
    Andrew's monotone chain; returns ``(hull (m + 1, 2), count)``."""
    m = pts.shape[0]
    idx = np.arange(m)  # insertion sort by (x, y)
    for a in range(1, m):
        k = idx[a]
        b = a - 1
        while b >= 0 and (pts[idx[b], 0] > pts[k, 0] or (pts[idx[b], 0] == pts[k, 0]
                                                          and pts[idx[b], 1] > pts[k, 1])):
            idx[b + 1] = idx[b]
            b -= 1
        idx[b + 1] = k
    H = np.empty((2 * m + 1, 2))
    c = 0
    for a in range(m):  # lower chain
        px, py = pts[idx[a], 0], pts[idx[a], 1]
        while c >= 2 and _orient(H[c - 2, 0], H[c - 2, 1], H[c - 1, 0], H[c - 1, 1], px,
                                 py) <= 0:
            c -= 1
        H[c, 0], H[c, 1] = px, py
        c += 1
    low = c + 1
    for a in range(m - 2, -1, -1):  # upper chain
        px, py = pts[idx[a], 0], pts[idx[a], 1]
        while c >= low and _orient(H[c - 2, 0], H[c - 2, 1], H[c - 1, 0], H[c - 1, 1], px,
                                   py) <= 0:
            c -= 1
        H[c, 0], H[c, 1] = px, py
        c += 1
    return H, max(c - 1, 1)


@njit(**JIT)
def _candidates(lo_a, hi_a, lo_b, hi_b, edges, out):
    """The edges that may meet the convex hull of two boxes (``lo``/``hi`` ``(2,)``): every
    segment from a point of one to a point of the other lies in that hull, so only these
    edges can block it. Separating-axis test: the hull's edge normals (the axes among them),
    and the edge's own normal. Returns the number written to ``out``."""
    pts = np.empty((8, 2))
    k = 0
    for lo, hi in ((lo_a, hi_a), (lo_b, hi_b)):
        for cx in (lo[0], hi[0]):
            for cy in (lo[1], hi[1]):
                pts[k, 0], pts[k, 1] = cx, cy
                k += 1
    xlo, xhi = min(lo_a[0], lo_b[0]), max(hi_a[0], hi_b[0])
    ylo, yhi = min(lo_a[1], lo_b[1]), max(hi_a[1], hi_b[1])
    H, c = _hull(pts)
    count = 0
    for e in range(edges.shape[0]):
        ex, ey, fx, fy = edges[e, 0, 0], edges[e, 0, 1], edges[e, 1, 0], edges[e, 1, 1]
        if max(ex, fx) < xlo or min(ex, fx) > xhi or max(ey, fy) < ylo or min(ey, fy) > yhi:
            continue
        apart = False
        if c >= 2:
            for a in range(c):
                b = (a + 1) % c
                if (_orient(H[a, 0], H[a, 1], H[b, 0], H[b, 1], ex, ey) < 0
                        and _orient(H[a, 0], H[a, 1], H[b, 0], H[b, 1], fx, fy) < 0):
                    apart = True
                    break
        if not apart:  # the edge's own line
            pos = neg = 0
            for q in range(8):
                s = _orient(ex, ey, fx, fy, pts[q, 0], pts[q, 1])
                pos += s > 0
                neg += s < 0
            apart = pos == 8 or neg == 8
        if not apart:
            out[count] = e
            count += 1
    return count


@njit(**JIT)
def _in_cone(fx, fy, tx, ty, heading, half):
    """The bearing from ``f`` to ``t`` is within ``heading ± half`` (``half >= π``: always)."""
    if half >= math.pi:
        return True
    if fx == tx and fy == ty:
        return True
    diff = math.atan2(ty - fy, tx - fx) - heading
    diff = (diff + math.pi) % (2.0 * math.pi) - math.pi
    return abs(diff) <= half


@njit(**JIT)
def weigh(X, W, partner, readings, use, edges, alpha, max_range, half_fov, headings,
          zone_range, zone_half):
    """Multiply every weight by the likelihood of the readings about its robot:
    for each robot ``i``, other robot ``j`` and particle ``p``, the pair is the particle
    ``X[i, p]`` and ``partner[j, p]`` (robot j's stand-in: its mean, or a paired particle);
    ``v`` = the segment between them meets no edge of ``edges`` (and, for ``i`` seeing
    ``j``, is within ``max_range`` and in ``i``'s cone ``headings[i] ± half_fov``; for ``j``
    seeing ``i``, in ``j``'s cone). A reading (``readings[i, j]`` and ``readings[j, i]``, 1 seen,
    0 not, -1 none) equal to ``v`` has likelihood ``1 - alpha``, else ``alpha``; a "not
    seen" is compared with the detection zone's ``v`` instead (within ``zone_range`` and
    ``zone_half`` of the camera axis: the camera's own range and cone without a zone, so
    that a subject between the zone and the cone may go undetected); without a
    field of view the two readings of a pair are about one event, so when they agree only
    one counts. Pairs with
    ``use[i, j]`` False are skipped. The candidate edges of a pair are those that may meet
    the hull of the particles' and the partner's bounding boxes (:func:`_candidates`)."""
    n, P = X.shape[0], X.shape[1]
    lo = np.empty((n, 2))
    hi = np.empty((n, 2))
    plo = np.empty((n, 2))
    phi = np.empty((n, 2))
    for i in range(n):
        for a in range(2):
            lo[i, a], hi[i, a] = X[i, 0, a], X[i, 0, a]
            plo[i, a], phi[i, a] = partner[i, 0, a], partner[i, 0, a]
            for p in range(1, P):
                lo[i, a] = min(lo[i, a], X[i, p, a])
                hi[i, a] = max(hi[i, a], X[i, p, a])
                plo[i, a] = min(plo[i, a], partner[i, p, a])
                phi[i, a] = max(phi[i, a], partner[i, p, a])
    cand = np.empty(max(edges.shape[0], 1), np.int64)
    once = half_fov >= math.pi  # a symmetric sensor: two equal readings are one event
    good, bad = 1.0 - alpha, alpha
    r2 = max_range * max_range
    z2 = zone_range * zone_range
    for i in range(n):
        for j in range(n):
            if i == j or not use[i, j]:
                continue
            rij, rji = readings[i, j], readings[j, i]
            if rij < 0 and rji < 0:
                continue
            m = _candidates(lo[i], hi[i], plo[j], phi[j], edges, cand)
            for p in range(P):
                ax, ay = X[i, p, 0], X[i, p, 1]
                bx, by = partner[j, p, 0], partner[j, p, 1]
                clear = True
                for t in range(m):
                    e = cand[t]
                    if _meets(ax, ay, bx, by, edges[e, 0, 0], edges[e, 0, 1], edges[e, 1, 0],
                              edges[e, 1, 1]):
                        clear = False
                        break
                sq = (ax - bx) * (ax - bx) + (ay - by) * (ay - by)
                like = 1.0
                if rij >= 0:
                    like *= good if _consistent(rij, clear, sq, r2, z2, ax, ay, bx, by,
                                                headings[i], half_fov, zone_half) else bad
                if rji >= 0 and not (once and rij == rji):
                    like *= good if _consistent(rji, clear, sq, r2, z2, bx, by, ax, ay,
                                                headings[j], half_fov, zone_half) else bad
                W[i, p] *= like


@njit(**JIT)
def _consistent(reading, clear, sq, r2, z2, ax, ay, bx, by, heading, half_fov, zone_half):
    """Whether the observer at ``(ax, ay)`` facing ``heading`` may give ``reading`` (1 or 0)
    about ``(bx, by)`` at squared distance ``sq``: seen, inside the camera's range and cone
    with a clear line; not seen, outside the detection zone (``z2``, ``zone_half``; the
    camera's own without a zone) or hidden."""
    if reading == 1:
        return clear and sq <= r2 and _in_cone(ax, ay, bx, by, heading, half_fov)
    return not (clear and sq <= z2 and _in_cone(ax, ay, bx, by, heading, zone_half))


@njit(**JIT)
def _draw(cum, total, u):
    """The index ``k`` with ``cum[k - 1] <= u total < cum[k]`` (binary search)."""
    t = u * total
    a, b = 0, cum.shape[0] - 1
    while a < b:
        c = (a + b) // 2
        if cum[c] > t:
            b = c
        else:
            a = c + 1
    return a


@njit(**JIT)
def confine(X, W, boxes, U):
    """Keep every particle inside its robot's box ``boxes`` ``(n, 2, 2)`` (pass an empty
    array for no box): a particle outside gets weight 0 and is moved onto a copy of an
    inside particle drawn by weight (``U`` ``(n, P)``), so the set never leaves the box and
    the weighted distribution of the inside particles is unchanged. Weights are then
    normalized. Returns ``(n,)`` bool: the robots left with no weight (every particle
    outside, or every likelihood 0), whose particles the caller re-seeds."""
    n, P = X.shape[0], X.shape[1]
    boxed = boxes.shape[0] == n
    collapsed = np.zeros(n, np.bool_)
    cum = np.empty(P)
    for i in range(n):
        if boxed:
            for p in range(P):
                if not (boxes[i, 0, 0] <= X[i, p, 0] <= boxes[i, 0, 1]
                        and boxes[i, 1, 0] <= X[i, p, 1] <= boxes[i, 1, 1]):
                    W[i, p] = -1.0  # marks an outside particle
        total = 0.0
        for p in range(P):
            total += max(W[i, p], 0.0)
            cum[p] = total
        if not (total > 0.0):
            collapsed[i] = True
            continue
        for p in range(P):
            if W[i, p] < 0.0:
                k = _draw(cum, total, U[i, p])
                X[i, p, 0], X[i, p, 1] = X[i, k, 0], X[i, k, 1]
                W[i, p] = 0.0
        for p in range(P):
            W[i, p] /= total
    return collapsed


@njit(**JIT)
def resample(X, W, u0, threshold):
    """Systematic resampling of the robots whose effective sample size
    ``1 / Σ w²`` is below ``threshold · P`` (``u0`` ``(n,)`` uniforms: the comb's offset);
    weights then equal. Returns ``(n,)`` bool, the robots resampled."""
    n, P = X.shape[0], X.shape[1]
    done = np.zeros(n, np.bool_)
    tmp = np.empty((P, 2))
    for i in range(n):
        s2 = 0.0
        for p in range(P):
            s2 += W[i, p] * W[i, p]
        if s2 * threshold * P <= 1.0:
            continue
        done[i] = True
        c = W[i, 0]
        k = 0
        for p in range(P):
            t = (p + u0[i]) / P
            while c < t and k < P - 1:
                k += 1
                c += W[i, k]
            tmp[p, 0], tmp[p, 1] = X[i, k, 0], X[i, k, 1]
        for p in range(P):
            X[i, p, 0], X[i, p, 1] = tmp[p, 0], tmp[p, 1]
            W[i, p] = 1.0 / P
    return done


@njit(**JIT)
def moments(X, W):
    """Weighted mean ``μ = Σ w x / Σ w`` and covariance ``Σ w (x - μ)(x - μ)ᵀ / Σ w``
    (``(n, 2)``, ``(n, 2, 2)``, symmetric by construction), and the bounding box
    ``(n, 2, 2)`` of the particles of positive weight."""
    n, P = X.shape[0], X.shape[1]
    mean = np.zeros((n, 2))
    cov = np.zeros((n, 2, 2))
    hull = np.empty((n, 2, 2))
    for i in range(n):
        total = 0.0
        hull[i, :, 0] = np.inf
        hull[i, :, 1] = -np.inf
        for p in range(P):
            w = W[i, p]
            total += w
            mean[i, 0] += w * X[i, p, 0]
            mean[i, 1] += w * X[i, p, 1]
            if w > 0:
                for a in range(2):
                    hull[i, a, 0] = min(hull[i, a, 0], X[i, p, a])
                    hull[i, a, 1] = max(hull[i, a, 1], X[i, p, a])
        mean[i] /= total
        for a in range(2):  # rounding may put the mean a hair outside the particles
            mean[i, a] = min(max(mean[i, a], hull[i, a, 0]), hull[i, a, 1])
        sxx = sxy = syy = 0.0
        for p in range(P):
            w = W[i, p]
            dx, dy = X[i, p, 0] - mean[i, 0], X[i, p, 1] - mean[i, 1]
            sxx += w * dx * dx
            sxy += w * dx * dy
            syy += w * dy * dy
        cov[i, 0, 0], cov[i, 0, 1] = sxx / total, sxy / total
        cov[i, 1, 0], cov[i, 1, 1] = sxy / total, syy / total
    return mean, cov, hull
