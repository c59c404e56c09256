"""Independent oracles for the tests: exact segment crossing (rationals) and shapely hulls."""

from __future__ import annotations

from collections import deque
from fractions import Fraction

import numpy as np
import shapely
from shapely.geometry import Polygon, box


def _o(p, q, r):
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])


def _on_segment(p, c, d) -> bool:
    return (_o(c, d, p) == 0 and min(c[0], d[0]) <= p[0] <= max(c[0], d[0])
            and min(c[1], d[1]) <= p[1] <= max(c[1], d[1]))


def crosses(a, b, c, d) -> bool:
    """Closed segments [a, b] and [c, d] intersect, decided exactly with rationals
    (points and collinear overlaps included)."""
    a, b, c, d = ([Fraction(float(v)) for v in p] for p in (a, b, c, d))
    if a == b:
        return _on_segment(a, c, d)
    if c == d:
        return _on_segment(c, a, b)
    o1, o2, o3, o4 = _o(a, b, c), _o(a, b, d), _o(c, d, a), _o(c, d, b)
    if o1 == o2 == 0:  # c, d on the line (a, b): collinear, overlap of the projections
        return all(min(a[k], b[k]) <= max(c[k], d[k]) and min(c[k], d[k]) <= max(a[k], b[k])
                   for k in (0, 1))
    return o1 * o2 <= 0 and o3 * o4 <= 0


def crosses_any(a, b, segments) -> bool:
    return any(crosses(a, b, s[0], s[1]) for s in segments)


def sample_box(rng, b, k):
    """``k`` points of box ``b`` ``(2, 2)``: its 4 vertices, edge points and interior points."""
    xs, ys = b[0], b[1]
    verts = np.array([[xs[0], ys[0]], [xs[1], ys[0]], [xs[1], ys[1]], [xs[0], ys[1]]])
    u = rng.uniform(size=(k, 2))
    pts = np.stack([xs[0] + u[:, 0] * (xs[1] - xs[0]), ys[0] + u[:, 1] * (ys[1] - ys[0])], 1)
    edge = pts[: k // 3].copy()
    edge[: len(edge) // 2, 0] = xs[rng.integers(0, 2, len(edge) // 2)]
    edge[len(edge) // 2:, 1] = ys[rng.integers(0, 2, len(edge) - len(edge) // 2)]
    return np.concatenate([verts, edge, pts])


def inside(b, p, tol=0.0) -> bool:
    return bool(b[0, 0] - tol <= p[0] <= b[0, 1] + tol and b[1, 0] - tol <= p[1] <= b[1, 1] + tol)


def shadow(p, e1, e2, far=1e3) -> Polygon:
    """``NV(p)`` for a point ``p`` off the segment's line, cut to a big region (a quadrilateral)."""
    p, e1, e2 = (np.asarray(v, float) for v in (p, e1, e2))
    f1 = e1 + far * (e1 - p) / max(np.linalg.norm(e1 - p), 1e-12)
    f2 = e2 + far * (e2 - p) / max(np.linalg.norm(e2 - p), 1e-12)
    return Polygon([e1, e2, f2, f1]).buffer(0)


def bounds_of(geom):
    if geom.is_empty:
        return None
    x0, y0, x1, y1 = geom.bounds
    return np.array([[x0, x1], [y0, y1]])


def exact_visible_hull(X, Y, e1, e2):
    """Hull of ``X minus ∩_v NV(v)`` (v the vertices of Y): the exact C_V result, one segment."""
    Xp = box(X[0, 0], X[1, 0], X[0, 1], X[1, 1])
    verts = [(Y[0, i], Y[1, j]) for i in (0, 1) for j in (0, 1)]
    U = shadow(verts[0], e1, e2)
    for v in verts[1:]:
        U = U.intersection(shadow(v, e1, e2))
    return bounds_of(Xp.difference(U))


def polygon_visible_hulls(X, Y, q, far=200.0):
    """For a convex polygon ``q`` ``(k, 2)`` and the vertices ``v`` of ``Y`` outside it: the
    hull of ``X`` minus the exact umbra ``∩_v NV_Q(v)`` (``NV_Q(v)`` cut at ``far``: the
    hull of ``Q`` and of ``Q`` scaled by ``far`` about ``v``), and the hull of that set
    together with ``X ∩ Q``. ``None`` for an empty set."""
    Xp = box(X[0, 0], X[1, 0], X[0, 1], X[1, 1])
    Q = Polygon(q)
    U = None
    for v in [np.array([Y[0, i], Y[1, j]]) for i in (0, 1) for j in (0, 1)]:
        nv = shapely.MultiPoint(np.concatenate([q, v + far * (q - v)])).convex_hull
        U = nv if U is None else U.intersection(nv)
    keep = Xp.difference(U)
    return bounds_of(keep), bounds_of(keep.union(Xp.intersection(Q)))


def inner_hidden_hull(X, Y, e1, e2, k=60):
    """Hull of ``X ∩ ∪_{b ∈ ∂Y} NV(b)`` over ``k`` samples per edge of Y: inside the exact C_notV
    result, converging to it (the penumbra is the union over the boundary of the source)."""
    Xp = box(X[0, 0], X[1, 0], X[0, 1], X[1, 1])
    t = np.linspace(0, 1, k)
    x0, x1, y0, y1 = Y[0, 0], Y[0, 1], Y[1, 0], Y[1, 1]
    pts = np.concatenate([np.stack([x0 + t * (x1 - x0), np.full(k, y0)], 1),
                          np.stack([x0 + t * (x1 - x0), np.full(k, y1)], 1),
                          np.stack([np.full(k, x0), y0 + t * (y1 - y0)], 1),
                          np.stack([np.full(k, x1), y0 + t * (y1 - y0)], 1)])
    shadows = [shadow(p, e1, e2) for p in pts]
    return bounds_of(Xp.intersection(shapely.union_all(shadows)))


def _orient(p, q, r):
    return ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))


def crossing_matrix(P1, P2, segs):
    """``(k1, k2)`` bool: Seg(P1[a], P2[b]) meets some segment; floats with exact fallback."""
    A = P1[:, None, None, :]
    B = P2[None, :, None, :]
    E1 = segs[None, None, :, 0]
    E2 = segs[None, None, :, 1]
    o1, o2 = _orient(A, B, E1), _orient(A, B, E2)
    o3, o4 = _orient(E1, E2, A), _orient(E1, E2, B)
    scale = 1.0 + max(np.abs(P1).max(), np.abs(P2).max(), np.abs(segs).max())
    tol = 1e-6 * scale * scale
    least = np.minimum(np.minimum(np.abs(o1), np.abs(o2)), np.minimum(np.abs(o3), np.abs(o4)))
    unsure = least < tol
    cross = (o1 * o2 <= 0) & (o3 * o4 <= 0) & ~unsure
    for a, b, s in zip(*np.nonzero(unsure), strict=True):
        cross[a, b, s] = crosses(P1[a], P2[b], segs[s, 0], segs[s, 1])
    return cross.any(axis=2)


def sealed_oracle(occupied, free):
    """Plain Python: flood the non-occupied cells 4-wise from every free cell; the rest of
    them is sealed."""
    h, w = occupied.shape
    reached = np.zeros((h, w), dtype=bool)
    todo = deque((i, j) for i in range(h) for j in range(w) if free[i, j] and not occupied[i, j])
    for i, j in todo:
        reached[i, j] = True
    while todo:
        i, j = todo.popleft()
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < h and 0 <= b < w and not occupied[a, b] and not reached[a, b]:
                reached[a, b] = True
                todo.append((a, b))
    return occupied | ~reached
