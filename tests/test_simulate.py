"""Simulator, built-in environments and guaranteed containment (DESIGN.md s. 7)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from visloc.core.compiled.geometry import segments_cross_exact as segments_intersect_exact
from visloc.estimate.config import Estimator
from visloc.maps.builtins import BUILTIN_NAMES, PAPER_COUNTS, builtin_environment
from visloc.sim import (
    Simulator,
    characterization_violations,
    iterate,
    simulate,
    true_visibility,
)

ENVS = list(BUILTIN_NAMES)


@pytest.mark.parametrize("name", ENVS)
def test_builtin_segment_counts_match_paper(name):
    env = builtin_environment(name)
    assert (len(env.inner), len(env.outer)) == PAPER_COUNTS[name]
    assert env.bounds.tolist() == [0.0, 0.0, 10.0, 10.0]
    assert env.name == name


@pytest.mark.parametrize("name", ENVS)
def test_builtin_inner_inside_obstacles(name):
    """E- ⊆ E: every inner segment is covered by some (closed) obstacle polygon."""
    env = builtin_environment(name)
    polys = [Polygon(p) for p in env.obstacles]
    assert all(p.is_valid and p.area > 0 for p in polys)
    for seg in env.inner:
        line = LineString(seg)
        assert any(p.covers(line) for p in polys), seg


@pytest.mark.parametrize("name", ENVS)
def test_builtin_obstacles_inside_outer_polygons(name):
    """E ⊆ E+: each obstacle lies inside a closed polygon of outer segments, close to it."""
    env = builtin_environment(name)
    faces = shapely.get_parts(shapely.polygonize(
        shapely.get_parts(shapely.union_all(shapely.MultiLineString(env.outer.tolist())))))
    region = shapely.union_all(faces)
    for p in env.obstacles:
        obstacle = Polygon(p)
        assert region.contains(obstacle)
        # the enclosing outer polygon hugs the obstacle (5 cm offset, mitre corners <= ~10.4 cm)
        enclosing = [f for f in faces if f.contains(obstacle)]
        assert enclosing and min(f.hausdorff_distance(obstacle) for f in enclosing) < 0.11


@pytest.mark.parametrize("name", ENVS)
def test_builtin_is_a_copy(name):
    env = builtin_environment(name)
    env.inner[0, 0, 0] = -99.0
    assert builtin_environment(name).inner[0, 0, 0] != -99.0


def _oracle_visibility(pos, env):
    """Independent oracle: exact closed-segment test against every edge, pair by pair."""
    n = len(pos)
    vis = np.ones((n, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            hit = any(segments_intersect_exact(pos[i], pos[j], e[0], e[1])
                      for e in env.obstacle_edges)
            vis[i, j] = vis[j, i] = not hit
    return vis


@pytest.mark.parametrize("name", ENVS)
def test_true_visibility_matches_oracles(name):
    env = builtin_environment(name)
    sim = Simulator(env, robots=14, seed=5)
    union = shapely.union_all([Polygon(p) for p in env.obstacles])
    for _ in range(3):
        for _ in range(7):
            sim.step()
        pos = sim.positions
        vis = true_visibility(pos, env.obstacle_edges)
        assert np.array_equal(vis, _oracle_visibility(pos, env))
        assert np.array_equal(vis, vis.T) and vis.diagonal().all()
        for i in range(len(pos)):
            for j in range(i + 1, len(pos)):
                assert vis[i, j] == (not LineString([pos[i], pos[j]]).intersects(union))


def test_true_visibility_borderline_cases_are_exact():
    """Touching a vertex or grazing an edge blocks (closed obstacles); one ulp off sees."""
    sq = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    edges = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)

    def sees(a, b):
        return bool(true_visibility(np.array([a, b], dtype=float), edges)[0, 1])

    assert not sees([0.0, 2.0], [3.0, 2.0])  # along the top edge
    assert not sees([0.0, 4.0], [4.0, 0.0])  # x + y = 4 touches the corner (2, 2)
    up, down = np.nextafter(4.0, 5.0), np.nextafter(4.0, 3.0)
    assert sees([0.0, up], [up, 0.0])  # misses the corner by a hair
    assert not sees([0.0, down], [down, 0.0])  # cuts the corner by a hair
    # robust against float ambiguity: agree with the exact oracle on a fan of lines
    for t in np.linspace(-1e-15, 1e-15, 41):
        a, b = np.array([0.0, 4.0 + t]), np.array([4.0 + t, 0.0])
        exp = not any(segments_intersect_exact(a, b, e[0], e[1]) for e in edges)
        assert sees(a, b) == exp


def test_near_degenerate_random_lines_match_exact_oracle():
    """Points on lines through obstacle vertices (the float-ambiguous cases) agree exactly."""
    rng = np.random.default_rng(11)
    env = builtin_environment("E3")
    edges = env.obstacle_edges
    verts = edges[:, 0]
    for _ in range(200):
        v = verts[rng.integers(len(verts))]
        d = rng.normal(size=2)
        a, b = v - rng.uniform(0.2, 2) * d, v + rng.uniform(0.2, 2) * d
        got = true_visibility(np.array([a, b]), edges)[0, 1]
        exp = not any(segments_intersect_exact(a, b, e[0], e[1]) for e in edges)
        assert got == exp


@pytest.mark.parametrize("name", ENVS)
def test_motion_rule_clearance_and_step_length(name):
    env = builtin_environment(name)
    sim = Simulator(env, robots=10, seed=2)
    union = shapely.union_all([Polygon(p) for p in env.obstacles])
    prev = sim.positions.copy()
    for _ in range(60):
        m = sim.step()
        pos = sim.positions
        step = np.linalg.norm(pos - prev, axis=1)
        assert np.allclose(step, m.true_distances, atol=1e-12)
        assert np.all((m.true_distances == 0.2) | (m.true_distances == 0.0))
        assert np.all((pos >= 0.1 - 1e-12) & (pos <= 9.9 + 1e-12))
        for p, q in zip(prev, pos, strict=True):
            path = LineString([p, q]) if not np.array_equal(p, q) else shapely.Point(p)
            assert path.distance(union) >= 0.1 - 1e-9
        assert characterization_violations(env, pos, sim.visibility()) == []
        prev = pos.copy()


@pytest.mark.parametrize("errors", ["uniform", "bounds"])
def test_sensor_errors_within_bounds_exactly(errors):
    env = builtin_environment("E1")
    sim = Simulator(env, robots=6, seed=9, errors=errors)
    de, he = Fraction(sim.distance_error), Fraction(sim.heading_error)
    for _ in range(40):
        m = sim.step()
        for dm, d, hm, h in zip(m.distances, m.true_distances, m.headings, m.true_headings,
                                strict=True):
            assert abs(Fraction(dm) - Fraction(d)) <= de * Fraction(d)
            assert abs(Fraction(hm) - Fraction(h)) <= he
            if errors == "bounds":
                assert abs(hm - h) > 0.999999 * float(he)
                if d > 0:
                    assert abs(dm / d - 1) > 0.999999 * float(de)


CASES = [  # (env, robots, mode, seed): every env x team size x mode, several seeds
    (env, n, mode, seed)
    for k, (env, n) in enumerate([(e, n) for e in ENVS for n in (2, 5, 9)])
    for mode, seed in (("fixpoint", k), ("paper", 100 + k))
]


@pytest.mark.parametrize(("name", "robots", "mode", "seed"), CASES)
def test_truth_always_inside_box_errors_at_bounds(name, robots, mode, seed):
    env = builtin_environment(name)
    # the paper's sequential mode loops over pairs in Python: keep its runs short
    steps = {2: 80, 5: 50, 9: 40}[robots] if mode == "fixpoint" else {2: 30, 5: 10, 9: 6}[robots]
    r = simulate(env, robots=robots, steps=steps, seed=seed, mode=mode, errors="bounds")
    assert r.contained.all(), np.argwhere(~r.contained)[:5]
    assert r.summary()["containment"] == 1.0
    assert r.events == []
    assert r.boxes.shape == (steps + 1, robots, 2, 2)
    assert r.visibility.shape == (steps + 1, robots, robots)
    assert r.truth.shape == (steps + 1, robots, 2)
    assert r.iteration_seconds.shape == (steps,)


def test_same_seed_same_numbers():
    env = builtin_environment("E2")
    a = simulate(env, robots=5, steps=30, seed=42)
    b = simulate(env, robots=5, steps=30, seed=42)
    c = simulate(env, robots=5, steps=30, seed=43)
    assert np.array_equal(a.truth, b.truth) and np.array_equal(a.boxes, b.boxes)
    assert np.array_equal(a.visibility, b.visibility)
    sa, sb = a.summary(), b.summary()
    sa.pop("iteration_ms"), sb.pop("iteration_ms")
    assert sa == sb
    assert not np.array_equal(a.truth, c.truth)


def test_trajectory_independent_of_errors_and_visibility():
    env = builtin_environment("E3")
    a = simulate(env, robots=4, steps=20, seed=3, errors="uniform")
    b = simulate(env, robots=4, steps=20, seed=3, errors="bounds", visibility=False)
    assert np.array_equal(a.truth, b.truth)


def _interval_step_width(d, th, e, h):
    """Width of [d] cos[θ] and [d] sin[θ] in reals (no rounding): the expected growth."""
    dlo, dhi = d / (1 + e), d / (1 - e)
    out = []
    for f, crit in ((np.cos, (0.0, np.pi, -np.pi, 2 * np.pi, -2 * np.pi)),
                    (np.sin, (np.pi / 2, -np.pi / 2, 3 * np.pi / 2, -3 * np.pi / 2))):
        vals = [f(th - h), f(th + h)] + [f(c) for c in crit if th - h <= c <= th + h]
        lo, hi = min(vals), max(vals)
        prods = [dlo * lo, dlo * hi, dhi * lo, dhi * hi]
        out.append(max(prods) - min(prods))
    return out


def test_no_visibility_widths_grow_as_odometry_predicts():
    env = builtin_environment("E1")
    steps, n = 120, 3
    frames = list(iterate(env, robots=n, steps=steps, seed=7, visibility=False,
                          estimator=Estimator(priors="none")))  # the motion model alone
    widths = np.array([f.boxes[:, :, 1] - f.boxes[:, :, 0] for f in frames])  # (K+1, n, 2)
    assert np.allclose(widths[0], 1.0)
    assert np.all(np.diff(widths, axis=0) >= 0)  # monotone growth
    expected = np.ones((n, 2))
    for k, f in enumerate(frames[1:], start=1):
        m = f.measurement
        for i in range(n):
            expected[i] += _interval_step_width(m.distances[i], m.headings[i], 0.01,
                                                math.radians(1.0))
        assert np.allclose(widths[k], expected, rtol=1e-9, atol=1e-9)
    # the growth rate is the odometry's: 2 * 0.2 m * (1 % + 1 deg) per step, roughly
    per_step = (widths[-1] - widths[0]).mean() / steps
    assert 0.2 * 0.01 < per_step < 0.2 * (0.03 + math.radians(2))
    r = simulate(env, robots=n, steps=steps, seed=7, visibility=False)
    assert r.summary()["mode"] == "odometry" and r.contained.all()
    assert np.allclose(r.widths, widths)


def test_simulator_rejects_bad_arguments():
    env = builtin_environment("E1")
    with pytest.raises(ValueError):
        Simulator(env, robots=0)
    with pytest.raises(ValueError):
        Simulator(env, errors="gaussian")


def test_grid_obstacle_edges_are_the_merged_cells():
    """A grid map's true obstacles for the simulator are the merged non-free cells (their
    boundary, no seams): fewer edges than the rectangles', the same exact visibility for
    free positions, and the edges are E+ (zero outer margin), the geometry "not seen" and
    the prior assume."""
    from visloc.core.compiled.crossings import pair_hits
    from visloc.maps.occupancy import OccupancyGrid, grid_environment

    rng = np.random.default_rng(7)
    v = rng.choice(np.array([0, 0, 0, 0, 100, -1], dtype=np.int8), size=(40, 50))
    grid = OccupancyGrid(values=v, origin=(1.0, -2.0), resolution=0.1, source="g.yaml")
    env = grid_environment(grid)
    rect_edges = np.concatenate([np.stack([p, np.roll(p, -1, axis=0)], axis=1)
                                 for p in env.obstacles])
    assert len(env.obstacle_edges) < len(rect_edges)
    assert {tuple(s.ravel()) for s in env.obstacle_edges} == {tuple(s.ravel())
                                                              for s in env.outer}
    sim = Simulator(env, robots=40, seed=1, clearance=0.0)
    for _ in range(5):
        sim.step()
        assert np.array_equal(sim.visibility(), true_visibility(sim.positions, rect_edges))
        hit = pair_hits(sim.positions, rect_edges)
        assert np.array_equal(hit, pair_hits(sim.positions, env.obstacle_edges))


def _forest40() -> dict:
    """The forest of docs/estimator.md: 40 rectangles (0.2-0.5 m sides) and triangles
    (0.2-0.3 m radius) in 10 x 10 m, centres 1.1 m apart (the same generator)."""
    rng = np.random.default_rng(24)
    obstacles, centres = [], []
    while len(obstacles) < 40:
        c = rng.uniform(0.8, 9.2, 2)
        if any(np.hypot(*(c - d)) < 1.1 for d in centres):
            continue
        centres.append(c)
        if len(obstacles) % 4 == 3:
            r, a0 = rng.uniform(0.2, 0.3), rng.uniform(0, 2 * math.pi)
            pts = [[c[0] + r * math.cos(a0 + k * 2 * math.pi / 3),
                    c[1] + r * math.sin(a0 + k * 2 * math.pi / 3)] for k in range(3)]
        else:
            w, h = rng.uniform(0.2, 0.5, 2)
            pts = [[c[0] - w / 2, c[1] - h / 2], [c[0] + w / 2, c[1] - h / 2],
                   [c[0] + w / 2, c[1] + h / 2], [c[0] - w / 2, c[1] + h / 2]]
        obstacles.append([[round(x, 3), round(y, 3)] for x, y in pts])
    return {"name": "forest40", "bounds": [0.0, 0.0, 10.0, 10.0], "obstacles": obstacles}


@pytest.mark.parametrize("errors", ["uniform", "bounds"])
def test_a_dense_forest_tracks_with_the_default_inner_margin(errors):
    """Issue #22's forest target on seed 0 (docs/environments.md): with the derived inner
    characterization 1 cm inside the small obstacles, 8 robots track (the paper's rule) and
    every truth stays in its box, also with the sensor errors at their bounds; with a 5 cm
    inset they do not track (boxes 1.5-1.9 m wide after 300 steps)."""
    from visloc.maps.files import environment_from_dict

    forest = _forest40()
    env = environment_from_dict(forest, "forest40")
    s = simulate(env, robots=8, steps=300, seed=0, record=False, errors=errors).summary()
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0
    assert s["verdict"] == "tracked", s
    if errors == "uniform":
        coarse = environment_from_dict({**forest, "inner_margin": 0.05}, "forest40")
        c = simulate(coarse, robots=8, steps=300, seed=0, record=False).summary()
        assert c["containment"] == 1.0 and c["verdict"] == "not tracked"
