"""Inner segments of grid maps (visloc.maps.chords): the sealed solid against a plain flood
fill, the lattice test of a segment against shapely on integer coordinates, chords inside
the sealed cells, a long chord along a diagonal wall, and the simulator's "sees" never
crossing an inner segment on turtlebot3_world."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracle import sealed_oracle

from visloc.maps.chords import ring_chords, sealed_cells, segment_in_cells
from visloc.maps.occupancy import OccupancyGrid, grid_environment, load_occupancy_map
from visloc.maps.trace import lattice_rings

TB3 = Path(__file__).resolve().parents[2] / "shared" / "maps" / "turtlebot3_world" / "map.yaml"


def cells_union(mask, xs, ys):
    i, j = np.nonzero(mask)
    if len(i) == 0:
        return shapely.Polygon()
    return shapely.union_all(shapely.box(xs[j], ys[i], xs[j + 1], ys[i + 1]))


values = st.integers(2, 10).flatmap(lambda h: st.integers(2, 10).flatmap(
    lambda w: st.lists(st.lists(st.sampled_from([0, 100, 100, -1]), min_size=w, max_size=w),
                       min_size=h, max_size=h)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values)
def test_sealed_cells_against_a_flood_fill(v):
    v = np.array(v, dtype=np.int8)
    occupied, free = v == 100, v == 0
    assert np.array_equal(sealed_cells(occupied, free), sealed_oracle(occupied, free))


def test_sealed_cells_fill_what_walls_close_off():
    v = np.full((7, 9), -1, dtype=np.int8)  # unknown all round
    v[1:6, 1:8] = 100  # a wall ...
    v[2:5, 2:7] = 0  # ... around a free room
    v[3, 4] = -1  # an unknown cell in the room: reachable, stays open
    sealed = sealed_cells(v == 100, v == 0)
    assert sealed[0].all() and sealed[:, 0].all()  # the unknown outside: sealed
    assert not sealed[2:5, 2:7].any()  # the room and its unknown cell
    v[0, 0] = 0  # a free cell outside: the outside is open now
    assert not sealed_cells(v == 100, v == 0)[0].any()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(st.booleans(), min_size=7, max_size=7), min_size=6, max_size=6),
       st.tuples(*[st.integers(0, 7)] * 2), st.tuples(*[st.integers(0, 7)] * 2))
def test_segment_in_cells_against_shapely(cells, a, b):
    """Integer coordinates (shapely exact): ``True`` only for a segment inside the closed
    cells (sound), and exactly shapely's answer for one through no grid vertex but its
    ends (the rule at a vertex it passes through asks for all four cells)."""
    m = np.array(cells, dtype=bool)
    (r0, c0), (r1, c1) = (min(a[0], 6), a[1]), (min(b[0], 6), b[1])
    if (r0, c0) == (r1, c1):
        return
    union = cells_union(m, np.arange(8.0), np.arange(7.0))
    inside = bool(union.covers(shapely.LineString([(c0, r0), (c1, r1)])))
    got = segment_in_cells(m, r0, c0, r1, c1)
    if got:
        assert inside
    g = np.gcd(abs(r1 - r0), abs(c1 - c0))
    if g == 1 or r0 == r1 or c0 == c1:
        assert got == inside


def test_ring_chords_lie_inside_and_span_a_diagonal_wall():
    """A staircase wall three cells thick along the diagonal: its boundary is cell-edge
    steps (the longest 0.3 m), a chord along it is much longer; every chord lies in the
    cells."""
    n = 40
    m = np.zeros((n, n), dtype=bool)
    for i in range(n):
        m[i, max(0, i - 1): i + 2] = True
    xs = ys = np.arange(n + 1) * 0.1
    rings, _, _ = lattice_rings(m)
    chords = ring_chords(m, rings, xs, ys)
    union = cells_union(m, xs, ys)
    assert len(chords) and all(union.covers(shapely.LineString(s)) for s in chords)
    longest = np.hypot(*(chords[:, 1] - chords[:, 0]).T).max()
    assert longest > 0.9 * np.hypot(4.0, 4.0)


def test_grid_inner_segments_lie_in_the_sealed_non_free_cells():
    rng = np.random.default_rng(5)
    v = rng.choice(np.array([0, 0, 0, 100, 100, -1], dtype=np.int8), size=(30, 40))
    v[:, :3] = -1
    v[:, 3] = 100  # a wall sealing off unknown space on the left
    grid = OccupancyGrid(values=v, origin=(-1.0, 2.0), resolution=0.1, source="g.yaml")
    env = grid_environment(grid)
    xs, ys = grid.xs(), grid.ys()
    sealed = cells_union(sealed_oracle(grid.occupied[::-1], grid.free[::-1]), xs, ys)
    nonfree = cells_union(~grid.free[::-1], xs, ys)
    lines = shapely.linestrings(env.inner)
    assert shapely.covers(sealed, lines).all() and shapely.covers(nonfree, lines).all()
    behind = shapely.box(-0.95, 2.05, -0.75, 4.95)  # inside the sealed unknown space
    assert shapely.length(shapely.intersection(shapely.linestrings(env.inner), behind)).max() > 0.1


@pytest.mark.skipif(not TB3.exists(), reason="shared turtlebot3 map not present")
def test_turtlebot3_seen_never_crosses_e_minus():
    """The premise of C_V on the real map: random free positions, the simulator's exact
    visibility (the merged non-free cells), no seen pair whose segment meets E-."""
    from visloc.sim.simulator import Simulator, characterization_violations

    env = load_occupancy_map(TB3)
    assert len(env.inner) > 700
    for seed in range(3):
        sim = Simulator(env, robots=60, seed=seed)
        assert characterization_violations(env, sim.positions, sim.visibility()) == []
