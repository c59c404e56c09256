"""Priors: the region, and the free space against an exact polygon-difference oracle."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry import box as sbox

from visloc import builtin_environment, is_empty
from visloc.core.priors import FreeSpace, Region
from visloc.estimate.config import Estimator
from visloc.maps.environment import Environment, closed_rings
from visloc.sim import simulate


def _oracle(b, union):
    """Bounds of the exact ``box \\ interior(union)`` (shapely), or None if empty.

    A box of zero width is a segment or a point, not a polygon (GEOS's difference of a
    zero-area polygon is not the point set's): its free points are those outside the union
    or on its boundary."""
    (x0, x1), (y0, y1) = b
    if x0 < x1 and y0 < y1:
        d = sbox(x0, y0, x1, y1).difference(union)
        return None if d.is_empty or d.area == 0 and d.length == 0 else d.bounds
    g = Point(x0, y0) if x0 == x1 and y0 == y1 else LineString([(x0, y0), (x1, y1)])
    if union.contains_properly(g):  # (GEOS's difference errs on segments of length 1e-100)
        return None
    d = g.difference(union).union(g.intersection(union.boundary))
    return None if d.is_empty else d.bounds


def _check(boxes, rings, ratios=None, disjoint=False):
    """``rings``: rings or polygons ``(exterior, *holes)``."""
    polys = [p if isinstance(p, tuple) else (p,) for p in rings]
    union = shapely.union_all([Polygon(p[0], p[1:]) for p in polys])
    out = FreeSpace(rings, disjoint=disjoint).contract(boxes)
    for b, r in zip(boxes, out, strict=True):
        exact = _oracle(b, union)
        if exact is None:
            continue  # nothing of the box is free: emptying it is right, keeping it is sound
        x0, y0, x1, y1 = exact
        assert not is_empty(r), f"free space emptied a box with free points: {b} -> {r}"
        assert r[0, 0] <= x0 and x1 <= r[0, 1] and r[1, 0] <= y0 and y1 <= r[1, 1], (b, r, exact)
        assert np.all(r[:, 0] >= b[:, 0]) and np.all(r[:, 1] <= b[:, 1])
        area = (r[0, 1] - r[0, 0]) * (r[1, 1] - r[1, 0])
        if ratios is not None and area > 0:
            ratios.append((x1 - x0) * (y1 - y0) / area)
    return out


@st.composite
def polygon(draw):
    """A star-shaped (possibly non-convex) simple polygon with 3-9 vertices."""
    k = draw(st.integers(3, 9))
    cx, cy = draw(st.floats(0, 10)), draw(st.floats(0, 10))
    angles = np.sort(np.array([draw(st.floats(0, 2 * np.pi)) for _ in range(k)]))
    if len(np.unique(np.round(angles, 3))) < k:
        angles = np.linspace(0, 2 * np.pi, k, endpoint=False)
    radii = np.array([draw(st.floats(0.2, 3.0)) for _ in range(k)])
    pts = np.stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)], -1)
    if not Polygon(pts).is_valid:
        pts = np.stack([cx + np.cos(angles), cy + np.sin(angles)], -1)
    if draw(st.booleans()):
        pts = np.round(pts, 1)  # vertices on a grid: collinear and touching cases
        if not Polygon(pts).is_valid or Polygon(pts).area == 0:
            pts = np.array([[cx, cy], [cx + 1, cy], [cx + 1, cy + 1], [cx, cy + 1]])
    return pts


@st.composite
def box(draw):
    cx, cy = draw(st.floats(-1, 11)), draw(st.floats(-1, 11))
    wx, wy = draw(st.floats(0, 4)), draw(st.floats(0, 4))
    if draw(st.booleans()):
        cx, cy, wx, wy = (round(v, 1) for v in (cx, cy, wx, wy))
    return np.array([[cx - wx, cx + wx], [cy - wy, cy + wy]])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(polygon(), min_size=1, max_size=3), st.lists(box(), min_size=1, max_size=6))
def test_free_space_is_sound_against_polygon_difference(rings, boxes):
    _check(np.array(boxes), rings)


def test_free_space_is_tight_on_the_builtins():
    rng = np.random.default_rng(0)
    for name in ("E1", "E2", "E3"):
        env = builtin_environment(name)
        c = rng.uniform(0, 10, (400, 2))
        w = rng.uniform(0.02, 2.0, (400, 2))
        boxes = np.stack([c - w, c + w], -1)
        ratios: list[float] = []
        polygons, disjoint = env.free_space_polygons()
        assert disjoint  # E1-E3: E+ rings apart, merged exactly
        out = _check(boxes, polygons, ratios, disjoint)
        ratios = np.array(ratios)
        print(f"{name}: oracle / ours area, median {np.median(ratios):.9f}, worst "
              f"{ratios.min():.9f} over {len(ratios)} boxes; "
              f"{np.mean(np.any(out != boxes, axis=(1, 2))):.0%} contracted")
        assert np.median(ratios) == pytest.approx(1.0, abs=1e-9)
        assert ratios.min() > 0.999


def test_free_space_exact_values():
    square = np.array([[2.0, 2.0], [4.0, 2.0], [4.0, 4.0], [2.0, 4.0]])
    fs = FreeSpace([square])
    # a box whose right part lies in the square: cut back to the square's left edge
    out = fs.contract(np.array([[[0.0, 3.0], [2.5, 3.5]]]))
    assert out.tolist() == [[[0.0, 2.0], [2.5, 3.5]]]
    # inside the interior: empty; touching the boundary: the boundary points stay
    assert is_empty(fs.contract(np.array([[2.5, 3.5], [2.5, 3.5]])))
    assert fs.contract(np.array([[2.0, 3.0], [2.5, 3.5]])).tolist() == [[2.0, 2.0], [2.5, 3.5]]
    # a box around the whole square is unchanged
    assert fs.contract(np.array([[1.0, 5.0], [1.0, 5.0]])).tolist() == [[1.0, 5.0], [1.0, 5.0]]


def test_region():
    r = Region([0, 0, 10, 5])
    assert r.contract(np.array([[-1.0, 3.0], [4.0, 7.0]])).tolist() == [[0.0, 3.0], [4.0, 5.0]]
    assert is_empty(r.contract(np.array([[11.0, 12.0], [0.0, 1.0]])))
    with pytest.raises(ValueError, match="bounds"):
        Region([0, 0, 1])


def test_closed_rings_ignore_open_chains():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    ring = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)
    chain = np.array([[[5.0, 5.0], [6.0, 5.0]], [[6.0, 5.0], [6.0, 6.0]]])
    rings = closed_rings(np.concatenate([chain, ring[::-1]]))
    assert len(rings) == 1 and sorted(map(tuple, rings[0])) == sorted(map(tuple, sq))
    assert closed_rings(chain) == []


# ------------------------------------------------------------------------- in the tracker
@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
@pytest.mark.parametrize("priors", ["region", "all"])
@pytest.mark.parametrize("n, errors", [(2, "uniform"), (5, "bounds"), (12, "uniform")])
def test_containment_with_priors(name, priors, n, errors):
    r = simulate(builtin_environment(name), robots=n, steps=60, seed=n, errors=errors,
                 estimator=Estimator(priors=priors), record=False)
    assert r.contained.all() and not r.events


def test_map_without_rings_uses_the_region_only():
    env = builtin_environment("E1")
    open_env = Environment("open", env.bounds, env.obstacles, env.inner,
                           env.outer[np.arange(len(env.outer)) % 2 == 0])  # broken rings
    assert open_env.free_space_polygons() == ([], True)
    assert isinstance(Estimator().prior(open_env), Region)  # the region prior only
    r = simulate(open_env, robots=4, steps=40, seed=1, record=False,
                 estimator=Estimator(priors="all"))
    assert r.contained.all()


def test_priors_tighten_a_small_team():
    env = builtin_environment("E3")
    widths = {p: simulate(env, robots=4, steps=300, seed=0, record=False,
                          estimator=Estimator(priors=p)).summary()["final_width_x_cm"]
              for p in ("none", "region", "all")}
    assert widths["all"] <= widths["region"] < widths["none"]
