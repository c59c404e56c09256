"""A plain, slow, obviously-correct reference implementation of C_V and C_notV.

Written straight from DESIGN.md section 4 with scalar Python loops, independently of the
vectorized code in :mod:`visloc.core.contractors`: every piece (box ∩ a few closed half-planes) is
clipped as a polygon (Sutherland-Hodgman) and its bounding box is widened by a tiny margin
``MARGIN * (1 + |coordinates|)`` to absorb the floating-point error of the clipping.

Both contract ``[x1]`` from ``[x2]`` over all segments first, then ``[x2]`` from the
contracted ``[x1]``, and repeat until nothing changes (at most ``rounds`` times), as the
vectorized contractors do.

- C_V: for each segment, the hull over the 4 vertices ``v`` of ``[x2]`` and the 3 closed
  complements of the half-planes of ``NV(v)`` of ``[x1]`` cut by that complement; the
  intersection over segments (paper Algorithm 1 and Algorithm 2 line 7).
- C_notV: for each segment meeting the convex hull of ``[x1] ∪ [x2]``, for each side ``σ`` of
  its line reached by ``[x2]``, for *all* vertex pairs ``(q, q')`` of the polygon
  ``[x2] ∩ side σ``, the piece ``σ o(e1, e2, x) <= 0, σ o(e1, q, x) <= 0, σ o(e2, q', x) >= 0``
  (for a vertex on the segment's line, its condition is written out: it holds on the whole
  far side, or only on the line, which adds nothing); the hull of all pieces and segments
  (Algorithm 2 line 9), plus the points of ``[x1]`` on the segment.

Used by the tests (vectorized == reference up to rounding) and by ``visloc bench``.
"""

from __future__ import annotations

import numpy as np

MARGIN = 1e-9

__all__ = ["ref_contract_visible", "ref_contract_hidden", "MARGIN"]

Point = tuple[float, float]
Box = tuple[float, float, float, float]  # xlo, xhi, ylo, yhi


def _orient(p: Point, q: Point, x: Point) -> float:
    """``det(q - p | x - p)``."""
    return (q[0] - p[0]) * (x[1] - p[1]) - (q[1] - p[1]) * (x[0] - p[0])


def _clip(poly: list[Point], p: Point, q: Point, sign: float) -> list[Point]:
    """Keep the part of a convex polygon where ``sign * orient(p, q, x) <= 0``."""
    out: list[Point] = []
    k = len(poly)
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        fa, fb = sign * _orient(p, q, a), sign * _orient(p, q, b)
        if fa <= 0:
            out.append(a)
        if (fa < 0 < fb) or (fb < 0 < fa):
            t = fa / (fa - fb)
            out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    return out


def _box_poly(b: Box) -> list[Point]:
    xlo, xhi, ylo, yhi = b
    return [(xlo, ylo), (xhi, ylo), (xhi, yhi), (xlo, yhi)]


def _hull_of(poly: list[Point], within: Box) -> Box | None:
    """Bounding box of a polygon, widened by the margin and cut to ``within``."""
    if not poly:
        return None
    xs = [v[0] for v in poly]
    ys = [v[1] for v in poly]
    m = MARGIN * (1.0 + max(abs(c) for c in within))
    b = (max(min(xs) - m, within[0]), min(max(xs) + m, within[1]),
         max(min(ys) - m, within[2]), min(max(ys) + m, within[3]))
    return b if b[0] <= b[1] and b[2] <= b[3] else None


def _clip_box(b: Box, planes: list[tuple[Point, Point, float]]) -> Box | None:
    poly = _box_poly(b)
    for p, q, s in planes:
        poly = _clip(poly, p, q, s)
        if not poly:
            return None
    return _hull_of(poly, b)


def _join(a: Box | None, b: Box | None) -> Box | None:
    if a is None:
        return b
    if b is None:
        return a
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


def _meet(a: Box | None, b: Box | None) -> Box | None:
    if a is None or b is None:
        return None
    r = (max(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), min(a[3], b[3]))
    return r if r[0] <= r[1] and r[2] <= r[3] else None


def _segments_cross(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Closed segments ``[a, b]`` and ``[c, d]`` intersect (collinear overlaps included)."""
    o1, o2 = _orient(a, b, c), _orient(a, b, d)
    o3, o4 = _orient(c, d, a), _orient(c, d, b)
    if o1 * o2 <= 0 and o3 * o4 <= 0:
        if o1 == o2 == 0:  # collinear: overlap of projections
            return (min(a[0], b[0]) <= max(c[0], d[0]) and min(c[0], d[0]) <= max(a[0], b[0])
                    and min(a[1], b[1]) <= max(c[1], d[1])
                    and min(c[1], d[1]) <= max(a[1], b[1]))
        return True
    return False


def _convex_hull(points: list[Point]) -> list[Point]:
    """Andrew's monotone chain, counter-clockwise."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts
    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and _orient(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _orient(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _meets_hull(e1: Point, e2: Point, b1: Box, b2: Box) -> bool:
    """Whether segment ``[e1, e2]`` meets the convex hull of two boxes."""
    hull = _convex_hull(_box_poly(b1) + _box_poly(b2))
    k = len(hull)
    inside = all(_orient(hull[i], hull[(i + 1) % k], e1) >= 0 for i in range(k))
    if inside:
        return True
    return any(_segments_cross(e1, e2, hull[i], hull[(i + 1) % k]) for i in range(k))


def _to_box(a) -> Box:
    a = np.asarray(a, dtype=float)
    return (float(a[0, 0]), float(a[0, 1]), float(a[1, 0]), float(a[1, 1]))


def _from_box(b: Box | None) -> np.ndarray:
    if b is None:
        return np.array([[np.inf, -np.inf], [np.inf, -np.inf]])
    return np.array([[b[0], b[1]], [b[2], b[3]]])


# ----------------------------------------------------------------------------- C_V
def _visible_one(x: Box, y: Box, e1: Point, e2: Point) -> Box | None:
    """``[x] \\ ∩_v NV(v)`` for the vertices ``v`` of ``[y]``, one segment."""
    out: Box | None = None
    for v in _box_poly(y):
        z = _orient(e1, e2, v)
        if z == 0:
            return x  # a vertex on the segment's line: the umbra is degenerate
        zeta = 1.0 if z > 0 else -1.0
        # closed complements of NV(v): ζ o(e1,e2,x) >= 0, ζ o(v,e1,x) <= 0, ζ o(v,e2,x) >= 0
        for plane in ((e1, e2, -zeta), (v, e1, zeta), (v, e2, -zeta)):
            out = _join(out, _clip_box(x, [plane]))
    return out


def _visible(x: Box, y: Box, segs) -> Box | None:
    out: Box | None = x
    for s in segs:  # every segment's result from the same [x], intersected
        out = _meet(out, _visible_one(x, y, tuple(s[0]), tuple(s[1])))
    return out


def _rounds(phase, b1, b2, segments, rounds):
    """``x = phase(x, y)``, ``y = phase(y, x)``, repeated until nothing changes."""
    segs = np.asarray(segments, dtype=float).reshape(-1, 2, 2).tolist()
    x, y = _to_box(b1), _to_box(b2)
    for _ in range(max(1, rounds)):
        x1 = phase(x, y, segs)
        y1 = phase(y, x1, segs) if x1 is not None else None
        if y1 is None:
            return _from_box(None), _from_box(None)
        if (x1, y1) == (x, y):
            break
        x, y = x1, y1
    return _from_box(x1), _from_box(y1)


def ref_contract_visible(b1, b2, segments, rounds: int = 8):
    """Reference C_V for one pair: boxes ``(2, 2)``, segments ``(m, 2, 2)``."""
    return _rounds(_visible, b1, b2, segments, rounds)


# -------------------------------------------------------------------------- C_notV
def _on_segment(b: Box, e1: Point, e2: Point) -> Box | None:
    """Hull of ``[b] ∩ [e1, e2]`` (Liang-Barsky clip of the segment to the box)."""
    t0, t1 = 0.0, 1.0
    d = (e2[0] - e1[0], e2[1] - e1[1])
    for axis, lo, hi in ((0, b[0], b[1]), (1, b[2], b[3])):
        if d[axis] == 0:
            if not lo <= e1[axis] <= hi:
                return None
            continue
        ta, tb = (lo - e1[axis]) / d[axis], (hi - e1[axis]) / d[axis]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        if t0 > t1:
            return None
    pts = [(e1[0] + t * d[0], e1[1] + t * d[1]) for t in (t0, t1)]
    return _hull_of(pts, b)


def _hidden_one(x: Box, y: Box, e1: Point, e2: Point) -> Box | None:
    """Hull of ``[x] ∩ ∪_{b in [y]} NV(b)``, one segment."""
    if _on_segment(y, e1, e2) is not None or e1 == e2:
        return x  # [y] touches the segment: every x is hidden from that point
    out = _on_segment(x, e1, e2)
    d = (e2[0] - e1[0], e2[1] - e1[1])
    dd = d[0] * d[0] + d[1] * d[1]
    for sigma in (1.0, -1.0):
        # vertices of the polygon [y] ∩ side σ: corners with σ o >= 0 and chord points on L
        corners = [v for v in _box_poly(y) if sigma * _orient(e1, e2, v) >= 0]
        chord = [v for v in _clip(_box_poly(y), e1, e2, -sigma) if v not in corners]
        # a vertex q gives the condition σ o(e1, q, x) <= 0; for a chord point at parameter t
        # (q = e1 + t (e2 - e1)) it reads t σ o(x) <= 0: true on the whole far side if t >= 0,
        # else only on L. Likewise σ o(e2, q', x) >= 0 reads (t - 1) σ o(x) >= 0. The "only on
        # L" case adds nothing: a consistent x on L is on the segment (kept above) or sees the
        # chord along L, and then a corner of the same side already satisfies the condition.
        cond1 = [[(e1, q, sigma)] for q in corners]
        cond2 = [[(e2, q, -sigma)] for q in corners]
        for q in chord:
            t = ((q[0] - e1[0]) * d[0] + (q[1] - e1[1]) * d[1]) / dd
            if t >= 0:
                cond1.append([])
            if t <= 1:
                cond2.append([])
        for c1 in cond1:
            for c2 in cond2:
                out = _join(out, _clip_box(x, [(e1, e2, sigma), *c1, *c2]))
    return out


def _hidden(x: Box, y: Box, segs) -> Box | None:
    out: Box | None = None
    for s in segs:
        e1, e2 = tuple(s[0]), tuple(s[1])
        if _meets_hull(e1, e2, x, y):
            out = _join(out, _hidden_one(x, y, e1, e2))
    return _meet(out, x)


def ref_contract_hidden(b1, b2, segments, rounds: int = 8):
    """Reference C_notV for one pair: boxes ``(2, 2)``, segments ``(m, 2, 2)``."""
    return _rounds(_hidden, b1, b2, segments, rounds)
