"""Solid regions as polygons with holes: the exact union of a grid's cells (against
shapely), and the free-space prior on merged polygons (no seams; sound against shapely's
exact difference; E+ around the non-free cells, E- inside the occupied ones)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracle import sealed_oracle

from visloc import is_empty
from visloc.core.priors import FreeSpace
from visloc.maps.environment import Environment
from visloc.maps.occupancy import OccupancyGrid, grid_environment
from visloc.maps.trace import cell_polygons

A = np.array([[0.0, 0.0], [0.4, 0.0], [0.4, 0.5], [0.0, 0.5]])  # below y = 0.5
B = np.array([[0.0, 0.5], [0.4, 0.5], [0.4, 1.0], [0.0, 1.0]])  # above it
SEAM_BOX = np.array([[[0.2, 0.8], [0.3, 0.7]]])


def cells_union(mask, xs, ys):
    i, j = np.nonzero(mask)
    if len(i) == 0:
        return shapely.Polygon()
    return shapely.union_all(shapely.box(xs[j], ys[i], xs[j + 1], ys[i + 1]))


def as_geometry(polygons):
    return shapely.union_all([shapely.Polygon(p[0], p[1:]) for p in polygons])


# ----------------------------------------------------------------------------- the seam

def test_a_box_across_a_seam_is_cut_exactly():
    """Two rectangles sharing y = 0.5: as separate pieces the seam is free space and the
    box keeps x_lo = 0.2; merged, it is cut back to the exact x_lo = 0.4."""
    apart = FreeSpace([A, B]).contract(SEAM_BOX)
    assert apart[0, 0, 0] == 0.2  # what a seam costs
    env = Environment("seam", np.array([-1.0, -1.0, 2.0, 2.0]), obstacles=(A, B),
                      outer=np.zeros((0, 2, 2)), solid=(A, B))
    polygons, disjoint = env.free_space_polygons()
    assert disjoint and len(polygons) == 1 and len(polygons[0]) == 1
    out = FreeSpace(polygons, disjoint=True).contract(SEAM_BOX)
    assert out.tolist() == [[[0.4, 0.8], [0.3, 0.7]]]


def test_the_same_seam_in_a_grid():
    """A grid of two solid cells one above the other (0.4 x 0.5 m each): a box across
    their shared edge is cut to x_lo = 0.4, and a box inside the wall is emptied."""
    v = np.array([[100, 0], [100, 0]], dtype=np.int8)  # column 0 occupied, column 1 free
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.5, source="s.yaml")
    env = grid_environment(grid)
    polygons, disjoint = env.free_space_polygons()
    assert disjoint and len(polygons) == 1
    prior = FreeSpace(polygons, disjoint=True)
    assert prior.contract(np.array([[[0.2, 0.8], [0.3, 0.7]]])).tolist() == \
        [[[0.5, 0.8], [0.3, 0.7]]]
    assert is_empty(prior.contract(np.array([[[0.1, 0.4], [0.2, 0.8]]]))[0])


def test_a_box_inside_a_wall_of_cells_is_emptied():
    """A 4-cell-thick wall of 1-cell rectangles (the old pieces): a box inside it but across
    cells was kept whole by the pieces; the merged wall empties it."""
    v = np.zeros((6, 6), dtype=np.int8)
    v[1:5, 1:5] = 100
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.25, source="w.yaml")
    env = grid_environment(grid)
    box = np.array([[[0.4, 1.1], [0.4, 1.1]]])  # inside [0.25, 1.25]^2, across seams
    cells = [np.array([[x, y], [x + 0.25, y], [x + 0.25, y + 0.25], [x, y + 0.25]])
             for x in np.arange(0.25, 1.25, 0.25) for y in np.arange(0.25, 1.25, 0.25)]
    assert not is_empty(FreeSpace(cells).contract(box)[0])
    assert is_empty(FreeSpace(*env.free_space_polygons()).contract(box)[0])


# ----------------------------------------------------------------------------- the tracer

grids = st.integers(1, 9).flatmap(lambda h: st.integers(1, 9).flatmap(
    lambda w: st.lists(st.lists(st.booleans(), min_size=w, max_size=w), min_size=h,
                       max_size=h)))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids, st.sampled_from([0.05, 0.1, 0.25, 1 / 3]), st.floats(-50, 50), st.floats(-50, 50))
def test_cell_polygons_are_the_exact_union(cells, r, x0, y0):
    """Against shapely's union of the cell boxes (same coordinates): equal as point sets,
    valid polygons (exterior counter-clockwise, holes clockwise), interiors disjoint."""
    m = np.array(cells, dtype=bool)
    xs = x0 + np.arange(m.shape[1] + 1) * r
    ys = y0 + np.arange(m.shape[0] + 1) * r
    polygons = cell_polygons(m, xs, ys)
    oracle = cells_union(m, xs, ys)
    if not m.any():
        assert polygons == []
        return
    geoms = [shapely.Polygon(p[0], p[1:]) for p in polygons]
    assert all(g.is_valid for g in geoms)
    assert all(shapely.LinearRing(p[0]).is_ccw for p in polygons)
    assert all(not shapely.LinearRing(h).is_ccw for p in polygons for h in p[1:])
    assert shapely.MultiPolygon(geoms).equals(oracle)
    assert sum(g.area for g in geoms) == pytest.approx(oracle.area, rel=1e-12)
    # every vertex is a cell corner, exactly
    v = np.concatenate([r for p in polygons for r in p])
    assert np.isin(v[:, 0], xs).all() and np.isin(v[:, 1], ys).all()


# ----------------------------------------------------------------------------- soundness

half = st.one_of(st.just(0.0), st.floats(1e-3, 1.5))  # (GEOS errs on areas that underflow)
boxes_st = st.lists(st.tuples(st.floats(-0.5, 3.5), st.floats(-0.5, 3.5), half, half),
                    min_size=1, max_size=8)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(st.sampled_from([0, 0, 100, -1]), min_size=6, max_size=6),
                min_size=6, max_size=6), boxes_st, st.booleans())
def test_prior_on_merged_cells_is_exact_and_sound(cells, boxes, snap):
    """No free point of a box is removed: the result is the bounds of the exact
    ``box \\ int(solid)`` (shapely: the box minus the solid, and the solid's boundary in the
    box), equal to them (rectilinear edges: every crossing exact)."""
    v = np.array(cells, dtype=np.int8)
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.5, source="p.yaml")
    env = grid_environment(grid)
    polygons, disjoint = env.free_space_polygons()
    assert disjoint
    solid = env.solid_region()
    prior = FreeSpace(polygons, disjoint=True)
    for cx, cy, wx, wy in boxes:
        if snap:
            cx, cy, wx, wy = (round(c * 4) / 4 for c in (cx, cy, wx, wy))
        b = np.array([[cx - wx, cx + wx], [cy - wy, cy + wy]])
        out = prior.contract(b)
        if wx > 0 and wy > 0:
            sb = shapely.box(b[0, 0], b[1, 0], b[0, 1], b[1, 1])
            d = shapely.union(sb.difference(solid), sb.intersection(solid.boundary))
            if d.is_empty:
                assert is_empty(out)
                continue
            x0, y0, x1, y1 = d.bounds
            assert out.tolist() == [[x0, x1], [y0, y1]], (b, out, d.bounds)
        else:
            assert np.all(out[:, 0] >= b[:, 0]) and np.all(out[:, 1] <= b[:, 1])


def test_e_plus_holds_the_non_free_cells_and_e_minus_lies_in_the_sealed_ones():
    """E+ is the boundary of the non-free cells; E- lies in the sealed cells (the occupied
    ones and the non-free groups no free cell reaches, tests/oracle.py), its boundary and
    chords; without chords it is that boundary exactly."""
    rng = np.random.default_rng(3)
    v = rng.choice(np.array([0, 0, 0, 100, -1], dtype=np.int8), size=(30, 40))
    grid = OccupancyGrid(values=v, origin=(-1.0, 2.0), resolution=0.1, source="g.yaml")
    env = grid_environment(grid)
    xs, ys = grid.xs(), grid.ys()
    nonfree = cells_union(~grid.free[::-1], xs, ys)
    sealed = cells_union(sealed_oracle(grid.occupied[::-1], grid.free[::-1]), xs, ys)
    assert env.solid_region().equals(nonfree)
    e_plus = shapely.MultiLineString([s.tolist() for s in env.outer])
    assert shapely.union_all(e_plus).equals(shapely.union_all(nonfree.boundary))
    assert shapely.covers(sealed, shapely.linestrings(env.inner)).all()
    plain = grid_environment(grid, inner_chords=0)
    e_minus = shapely.MultiLineString([s.tolist() for s in plain.inner])
    assert shapely.union_all(e_minus).equals(shapely.union_all(sealed.boundary))


# ------------------------------------------------------------- robots_outside_outer false

def u_with_lid(**extra):
    """A thin U-shaped wall and a thin lid touching it, centre lines as E-: the inner
    segments of the two obstacles close a ring around the free room inside."""
    u = [[0, 0], [3, 0], [3, 3], [2.9, 3], [2.9, 0.1], [0.1, 0.1], [0.1, 3], [0, 3]]
    lid = [[0, 3], [3, 3], [3, 3.1], [0, 3.1]]
    inner = [[[0.05, 3], [0.05, 0.05]], [[0.05, 0.05], [2.95, 0.05]],
             [[2.95, 0.05], [2.95, 3]], [[2.95, 3], [0.05, 3]]]
    return {"bounds": [-1, -1, 5, 5], "obstacles": [u, lid], "inner": inner,
            "robots_outside_outer": False, **extra}


def test_inner_rings_of_touching_obstacles_do_not_make_free_space_solid():
    """Issue 26: with robots_outside_outer false the prior used every closed ring of E-,
    and the ring the U and its lid close empties a box in the free room. The prior now
    keeps only the faces of E- that the obstacles cover."""
    from visloc.estimate.config import Estimator
    from visloc.maps.environment import closed_rings
    from visloc.maps.files import environment_from_dict

    env = environment_from_dict(u_with_lid(), "u.json")
    room = np.array([[[1.0, 2.0], [1.0, 2.0]]])
    assert is_empty(FreeSpace(closed_rings(env.inner)).contract(room)[0])  # the defect
    assert np.array_equal(Estimator().prior(env).contract(room), room)
    assert env.free_space_polygons() == ([], True)  # E- encloses no solid face here


def test_inner_faces_inside_an_obstacle_still_give_the_prior():
    from visloc.estimate.config import Estimator
    from visloc.maps.files import environment_from_dict

    env = environment_from_dict({"bounds": [0, 0, 4, 4], "obstacles": [
        [[1, 1], [3, 1], [3, 3], [1, 3]]], "inner_margin": 0.1,
        "robots_outside_outer": False}, "sq.json")
    polygons, disjoint = env.free_space_polygons()
    assert disjoint and len(polygons) == 1
    assert is_empty(Estimator().prior(env).contract(np.array([[1.5, 2.5], [1.5, 2.5]])))
    # a box reaching out of the inner square keeps the free part and the 0.1 m margin
    out = Estimator().prior(env).contract(np.array([[0.5, 2.0], [1.5, 2.5]]))
    assert out.tolist() == [[0.5, 1.1], [1.5, 2.5]]


# ----------------------------------------------------------------------------- plots

def test_plots_draw_the_merged_solid_and_frame_the_known_free_space():
    """A grid map framed by its free cells (and 1 m), not by the unknown space around them;
    a polygon map with a solid draws its merged polygons, one patch each (here 1, not the
    16 cells); the y-axis label lies inside the figure."""
    from visloc.plot.figures import map_frame, plot_environment

    v = np.full((40, 40), -1, dtype=np.int8)  # unknown, 4 x 4 m at 10 cm
    v[10:20, 5:15] = 100
    v[11:19, 6:14] = 0  # a room x 0.6..1.4, y 2.1..2.9
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.1, source="r.yaml")
    env = grid_environment(grid)
    assert map_frame(env).tolist() == pytest.approx([0.0, 1.1, 2.4, 3.9])
    fig = plot_environment(env)
    ax = fig.axes[0]
    assert ax.get_xlim() == pytest.approx((-0.25, 2.65))
    fig.canvas.draw()
    assert ax.yaxis.label.get_window_extent().x0 >= 0
    far = grid_environment(OccupancyGrid(values=v, origin=(-1000.0, -1000.0), resolution=0.1,
                                         source="far.yaml"))
    fig = plot_environment(far)  # tick labels such as -1000.5: the label was cut off
    fig.canvas.draw()
    assert fig.axes[0].yaxis.label.get_window_extent().x0 >= 0
    cells = tuple(np.array([[x, y], [x + 0.25, y], [x + 0.25, y + 0.25], [x, y + 0.25]])
                  for x in np.arange(0, 1, 0.25) for y in np.arange(0, 1, 0.25))
    poly = Environment("p", np.array([-1.0, -1.0, 3.0, 3.0]), obstacles=cells, solid=cells,
                       outer=np.array([[[0, 0], [1, 0]], [[1, 0], [1, 1]], [[1, 1], [0, 1]],
                                       [[0, 1], [0, 0]]], dtype=float))
    fig = plot_environment(poly)
    patches = [c for c in fig.axes[0].collections if len(c.get_paths()) and
               c.get_paths()[0].codes is not None]
    assert len(patches) == 1 and len(patches[0].get_paths()) == 1


# ----------------------------------------------------------------------------- chords in E-

def test_inner_chords_lie_inside_their_obstacle():
    """``inner_chords``: the longest vertex-to-vertex chords of each shrunk obstacle that lie
    in it (exact test), in addition to its ring: a rectangle gets its two diagonals, an
    L-shape only chords that stay inside, a triangle none (no chord that is not an edge)."""
    from visloc.maps.files import _segment_in_polygon, derive_inner, environment_from_dict

    rect = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    ell = np.array([[3.0, 0.0], [5.0, 0.0], [5.0, 0.5], [3.5, 0.5], [3.5, 2.0], [3.0, 2.0]])
    tri = np.array([[6.0, 0.0], [7.0, 0.0], [6.5, 1.0]])
    ring = derive_inner([rect, ell, tri], 0.05)
    more = derive_inner([rect, ell, tri], 0.05, chords=4)
    assert len(more) - len(ring) == 2 + 4
    known = {tuple(x.ravel()) for x in ring}
    extra = np.array([x for x in more if tuple(x.ravel()) not in known])  # each ring, then
    assert len(extra) == 6                                               # its chords
    for seg in extra:
        assert any(_segment_in_polygon(seg, p) for p in (rect, ell))
        assert any(shapely.Polygon(p).covers(shapely.LineString(seg)) for p in (rect, ell))
    diag = np.hypot(*(extra[:2, 1] - extra[:2, 0]).T)
    assert diag == pytest.approx([np.hypot(1.9, 0.9)] * 2)
    # an L-shape's chord across its notch would leave it: none of those is kept
    notch = np.array([[3.05, 1.95], [4.95, 0.05]])
    assert not _segment_in_polygon(notch, ell)
    env = environment_from_dict({"bounds": [-1, -1, 8, 3], "obstacles": [
        rect.tolist(), ell.tolist(), tri.tolist()], "inner_chords": 4, "inner_margin": 0.05},
        "c.json")
    assert np.array_equal(env.inner, more)


def test_grid_chords_lie_inside_the_occupied_cells():
    """``grid_environment(inner_chords=k)``: E- is the boundary of the occupied cells and,
    for k >= 1, chords between its vertices inside them (against the union of the cell
    boxes), none across the free hole of the ring; a chord across the L is longer than any
    of its edges; k = 2 keeps those of k = 1 and more."""
    v = np.zeros((12, 12), dtype=np.int8)
    v[2:10, 2:5] = 100  # an L: a vertical bar and a foot
    v[7:10, 5:10] = 100
    v[3:6, 7:10] = 100  # a ring with a free hole in it
    v[4, 8] = 0
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.25, source="c.yaml")
    plain, one, two = (grid_environment(grid, inner_chords=k) for k in (0, 1, 2))
    assert np.array_equal(one.inner[:len(plain.inner)], plain.inner)
    assert np.array_equal(two.inner[:len(one.inner)][:len(plain.inner)], plain.inner)
    chords1 = {tuple(s.ravel()) for s in one.inner[len(plain.inner):]}
    chords2 = {tuple(s.ravel()) for s in two.inner[len(plain.inner):]}
    assert chords1 and chords1 <= chords2 and len(chords2) > len(chords1)
    occupied = cells_union(grid.occupied[::-1], grid.xs(), grid.ys())
    assert shapely.covers(occupied, shapely.linestrings(two.inner)).all()
    hole = shapely.box(2.0, 1.5, 2.25, 1.75)  # the free cell (4, 8)
    assert not shapely.intersects(hole.buffer(-1e-9), shapely.linestrings(two.inner)).any()
    length = np.hypot(*(one.inner[:, 1] - one.inner[:, 0]).T)
    assert length[len(plain.inner):].max() > length[:len(plain.inner)].max()


def test_grid_chords_round_trip_and_validate(tmp_path):
    """The grid file records inner_chords; a chord across several obstacle rectangles is
    accepted by the full validation (inside their union)."""
    from dataclasses import replace

    from visloc.maps.files import load_environment, save_environment, validate_environment

    v = np.zeros((12, 12), dtype=np.int8)
    v[2:10, 2:5] = 100
    v[7:10, 5:10] = 100
    grid = OccupancyGrid(values=v, origin=(0.0, 0.0), resolution=0.25, source="c.yaml")
    env = grid_environment(grid, inner_chords=3)
    back = load_environment(save_environment(env, tmp_path / "c.json"))
    assert back == env and back.grid.inner_chords == 3
    validate_environment(replace(env, grid=None), "c")  # the full checks, not by construction
