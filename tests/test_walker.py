"""The grid walk shared by occlusion, crossings and the simulator (index.visit_column),
against a brute-force scan of the cells and of the segments' points."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.core.compiled import index


def _walk(grid, cells, order_x, up, stamp, gen):
    """The walker over columns ``cells[0]..cells[1]`` (in ``order_x``), rows
    ``cells[2]..cells[3]``: the listed segments, in order."""
    geo, dims, start, items, _ = grid.args()
    out = np.empty(len(grid.segments), np.int64)
    n = 0
    c0, c1, r0, r1 = cells
    for cx in (range(c0, c1 + 1) if order_x else range(c1, c0 - 1, -1)):
        n = index.visit_column(cx, r0, r1, up, dims, start, items, stamp, gen, out, n)
    return out[:n].tolist()


def _brute(grid, cells, order_x, up):
    """The same list by brute force: each cell in walking order, its segments in increasing
    order, each segment at its first cell."""
    geo, dims, start, items, _ = grid.args()
    c0, c1, r0, r1 = cells
    seen: list[int] = []
    for cx in (range(c0, c1 + 1) if order_x else range(c1, c0 - 1, -1)):
        for cy in (range(r0, r1 + 1) if up else range(r1, r0 - 1, -1)):
            c = cx * dims[1] + cy
            seen += [int(k) for k in items[start[c]:start[c + 1]] if k not in seen]
    return seen


@st.composite
def walk_case(draw):
    m = draw(st.integers(1, 30))
    seed = draw(st.integers(0, 2**32 - 1))
    side = draw(st.sampled_from([0.2, 0.7, 3.0]))
    rng = np.random.default_rng(seed)
    segs = rng.uniform(-4, 4, (m, 2, 2))
    segs[:, 1] = segs[:, 0] + rng.uniform(-2, 2, (m, 2))
    grid = index.build(segs, cell_side=side)
    nx, ny = (int(v) for v in grid.dims)
    c0 = draw(st.integers(0, nx - 1))
    c1 = draw(st.integers(c0, nx - 1))
    r0 = draw(st.integers(0, ny - 1))
    r1 = draw(st.integers(r0, ny - 1))
    return grid, (c0, c1, r0, r1), draw(st.booleans()), draw(st.booleans())


@given(walk_case())
@settings(max_examples=200, deadline=None)
def test_the_walk_lists_each_segment_of_the_cells_once_in_walking_order(case):
    grid, cells, order_x, up = case
    stamp = np.zeros(len(grid.segments), np.int64)
    stamp[::2] = 7  # another generation's marks change nothing
    got = _walk(grid, cells, order_x, up, stamp, 1)
    assert got == _brute(grid, cells, order_x, up)
    assert sorted(np.flatnonzero(stamp == 1).tolist()) == sorted(got)
    assert _walk(grid, cells, order_x, up, stamp, 1) == []  # the same generation: done
    assert _walk(grid, cells, order_x, up, stamp, 2) == got  # a new one: all again


def test_the_walk_finds_every_segment_with_a_point_in_the_cells():
    """Geometric brute force: a segment with a point (of 201 along it) in one of the walked
    cells is listed, and every listed segment is registered in one of them."""
    rng = np.random.default_rng(3)
    segs = rng.uniform(-5, 5, (80, 2, 2))
    grid = index.build(segs, cell_side=0.6)
    geo, dims, start, items, _ = grid.args()
    t = np.linspace(0.0, 1.0, 201)[:, None]
    for _ in range(40):
        c0, c1 = sorted(rng.integers(0, dims[0], 2))
        r0, r1 = sorted(rng.integers(0, dims[1], 2))
        got = _walk(grid, (c0, c1, r0, r1), True, True, np.zeros(len(segs), np.int64), 1)
        assert len(got) == len(set(got))
        for k, s in enumerate(segs):
            pts = s[0] + t * (s[1] - s[0])
            cx = [index.cell(x, geo[0], geo[3], dims[0]) for x in pts[:, 0]]
            cy = [index.cell(y, geo[1], geo[3], dims[1]) for y in pts[:, 1]]
            inside = any(c0 <= a <= c1 and r0 <= b <= r1 for a, b in zip(cx, cy, strict=True))
            if inside:
                assert k in got, (k, (c0, c1, r0, r1))
        registered = {int(items[q]) for a in range(c0, c1 + 1) for b in range(r0, r1 + 1)
                      for q in range(start[a * dims[1] + b], start[a * dims[1] + b + 1])}
        assert set(got) == registered
