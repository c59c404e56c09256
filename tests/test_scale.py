"""The speed-ups of issue 15 change no result: bit steps, rows, grid candidates, threads.

Oracles: ``numpy.nextafter`` and the functions of ``visloc.core.compiled.rounding`` /
``hc4`` (for the
scalar steps), the row kernels and candidate scan as they were before (``kernels_before``,
kept verbatim in the test tree), and kernel batches of short real runs recorded with the
code before the change (``data/kernels_before.npz``).
"""

from __future__ import annotations

from pathlib import Path

import kernels_before as before
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visloc import builtin_environment
from visloc.core.compiled import hc4, index, kernels, occlusion, rounding
from visloc.core.compiled.rounding import rounds_to_nearest
from visloc.estimate.config import Estimator
from visloc.experiments.bench import generated_environment
from visloc.sim import Simulator

DATA = Path(__file__).parent / "data"
SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(allow_nan=False, allow_infinity=False)
special = st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308,
                           -2.2250738585072014e-308, 1.7976931348623157e308,
                           -1.7976931348623157e308, np.inf, -np.inf, np.nan, 1.0, -1.0])
value = st.one_of(any_float, special)


def same_bits(a, b) -> bool:
    a, b = np.float64(a), np.float64(b)
    return (a != a and b != b) or a.view(np.int64) == b.view(np.int64)


# ----------------------------------------------------------------------- one-ulp steps
@given(value)
@settings(max_examples=2000, deadline=None)
def test_bit_steps_are_nextafter(x):
    with np.errstate(over="ignore"):
        assert same_bits(rounding.next_up(x), np.nextafter(x, np.inf))
        assert same_bits(rounding.next_dn(x), np.nextafter(x, -np.inf))


def test_bit_steps_at_the_edges():
    top = np.finfo(np.float64).max
    cases = [(0.0, 5e-324), (-0.0, 5e-324), (-5e-324, -0.0), (top, np.inf), (-np.inf, -top)]
    for x, want in cases:
        assert same_bits(rounding.next_up(x), want), x
    assert np.signbit(rounding.next_up(-5e-324)) and rounding.next_dn(5e-324) == 0.0
    assert rounding.next_up(np.inf) == np.inf and rounding.next_dn(-np.inf) == -np.inf


def _nx_dn(x):
    return np.nextafter(np.float64(x), -np.inf)


def _nx_up(x):
    return np.nextafter(np.float64(x), np.inf)


def _old_add(a, b, nearest, lower):
    """The sums of ``visloc.core.compiled.rounding`` as they were, on ``numpy.nextafter``."""
    a, b = np.float64(a), np.float64(b)
    s = a + b
    if np.isinf(a) or np.isinf(b):
        return s
    step = _nx_dn if lower else _nx_up
    if not nearest:
        return step(s)
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    if (e < 0 if lower else e > 0) or e != e:
        return step(s)
    return s


def _old_mul(alo, ahi, blo, bhi):
    ps = [np.float64(u) * np.float64(v) for u in (alo, ahi) for v in (blo, bhi)]
    ps = [0.0 if p != p else p for p in ps]
    return _nx_dn(min(min(ps[0], ps[1]), min(ps[2], ps[3]))), \
        _nx_up(max(max(ps[0], ps[1]), max(ps[2], ps[3])))


@given(value, value, value, value, st.booleans())
@SETTINGS
def test_scalar_operations_match_nextafter_versions_bit_for_bit(a, b, c, d, nearest):
    """The outward-rounded operations on the bit steps equal their ``nextafter`` forms."""
    with np.errstate(all="ignore"):
        lo1, hi1 = min(a, b), max(a, b)
        lo2, hi2 = min(c, d), max(c, d)
        assert same_bits(rounding.add_dn(a, b, nearest), _old_add(a, b, nearest, True))
        assert same_bits(rounding.add_up(a, b, nearest), _old_add(a, b, nearest, False))
        r, q = rounding.mul_lo_hi(lo1, hi1, lo2, hi2), _old_mul(lo1, hi1, lo2, hi2)
        assert same_bits(r[0], q[0]) and same_bits(r[1], q[1])
    assert rounding.next_up is rounding.up and rounding.next_dn is rounding.dn


coef = st.floats(-1e3, 1e3)


@given(st.lists(coef, min_size=4, max_size=4), st.lists(coef, min_size=18, max_size=18),
       st.booleans(), st.booleans())
@SETTINGS
def test_halfplane_and_polygon_match_hc4(box, c, has1, has2):
    x = sorted(box[:2])
    y = sorted(box[2:])
    cons = np.array(c, dtype=float).reshape(3, 3, 2)
    cons.sort(axis=2)
    if not has1:
        cons[1] = 0.0
    if not has2:
        cons[2] = 0.0
    nearest = rounds_to_nearest()
    b = np.array([x[0], x[1], y[0], y[1]])
    hc4.halfplane(b, cons[0], nearest)
    got = occlusion.halfplane(x[0], x[1], y[0], y[1], *cons[0].ravel()[:5], nearest)
    assert all(same_bits(u, v) for u, v in zip(got, b, strict=True))
    X = np.array([x, y])
    want = hc4.polygon(X, cons, nearest)
    tup = [tuple(cons[t].ravel()) for t in range(3)]
    got = occlusion.polygon(x[0], x[1], y[0], y[1], tup[0], tup[1], tup[2], has1, has2, nearest)
    assert all(same_bits(u, v) for u, v in zip(got, want, strict=True))


# ----------------------------------------------------------------------- rows
coord = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
half = st.one_of(st.just(0.0), st.floats(1e-9, 1e-6), st.floats(1e-3, 2.0), st.floats(2.0, 25.0))


@st.composite
def boxes(draw):
    cx, cy, wx, wy = draw(coord), draw(coord), draw(half), draw(half)
    return np.array([[cx - wx, cx + wx], [cy - wy, cy + wy]])


@st.composite
def segment_near(draw, b):
    """A segment with the structures that matter: random, from a vertex, along an edge,
    touching an edge, through the box, degenerate, tiny."""
    kind = draw(st.sampled_from(["random", "vertex", "collinear", "touching", "crossing",
                                 "point", "tiny", "long"]))
    vert = np.array([b[0, draw(st.integers(0, 1))], b[1, draw(st.integers(0, 1))]])
    p = np.array([draw(coord), draw(coord)])
    if kind == "random":
        s = [p, [draw(coord), draw(coord)]]
    elif kind == "vertex":
        s = [vert, p]
    elif kind == "collinear":
        if draw(st.booleans()):
            s = [[draw(coord), vert[1]], [draw(coord), vert[1]]]
        else:
            s = [[vert[0], draw(coord)], [vert[0], draw(coord)]]
    elif kind == "touching":
        t = draw(st.floats(0, 1))
        s = [[b[0, 0] + t * (b[0, 1] - b[0, 0]), vert[1]], p]
    elif kind == "crossing":
        c = b.mean(axis=1)
        d = np.array([draw(st.floats(-1, 1)), draw(st.floats(-1, 1))]) * 40
        s = [c - d, c + d]
    elif kind == "point":
        s = [p, p]
    elif kind == "tiny":
        s = [p, p + np.array([draw(st.sampled_from([1e-300, 1e-12, 5e-324])), 0.0])]
    else:
        s = [p * 30, -p * 30 + draw(coord)]
    return np.asarray(s, dtype=float)


@st.composite
def row_case(draw):
    b1, b2 = draw(boxes()), draw(boxes())
    seg = draw(segment_near(b1 if draw(st.booleans()) else b2))
    return b1, b2, seg


def _rows_equal(b1, b2, seg):
    nearest = rounds_to_nearest()
    for new, old in ((occlusion.visible_one, before.visible_one),
                     (occlusion.hidden_one, before.hidden_one)):
        for X, Y in ((b1, b2), (b2, b1)):
            r1, r2 = np.empty((2, 2)), np.empty((2, 2))
            new(X, Y, *seg.ravel(), nearest, r1)
            old(X, Y, *seg.ravel(), nearest, r2)
            assert np.array_equal(r1, r2), (new.__name__, X, Y, seg, r1, r2)


@given(row_case())
@SETTINGS
def test_rows_match_the_previous_kernels(case):
    _rows_equal(*case)


def _real_rows(env, n, steps, seed=0):
    sim = Simulator(env, robots=n, seed=seed)
    team = Estimator(priors="none").team(env, sim.initial_boxes())
    states = [team.boxes]
    for _ in range(steps):
        m = sim.step()
        team.predict(m.distances, m.headings)
        states.append(team.boxes)
        team.update(sim.visibility())
        states.append(team.boxes)
    return states


def test_rows_on_real_states_match_the_previous_kernels():
    env = builtin_environment("E3")
    rng = np.random.default_rng(0)
    for boxes_ in _real_rows(env, 8, 6)[::3]:
        I, J = np.triu_indices(len(boxes_), 1)
        for segs in (env.inner, env.outer):
            keep = np.zeros(len(segs), np.bool_)
            for i, j in zip(I, J, strict=True):
                before.candidates(boxes_[i], boxes_[j], segs, np.abs(segs).max(), keep)
                for k in rng.permutation(np.flatnonzero(keep))[:3]:
                    _rows_equal(boxes_[i], boxes_[j], segs[k])


# ----------------------------------------------------------------------- candidates
@st.composite
def map_case(draw):
    b1, b2 = draw(boxes()), draw(boxes())
    segs = [draw(segment_near(b1 if draw(st.booleans()) else b2))
            for _ in range(draw(st.integers(1, 40)))]
    return b1, b2, np.stack(segs)


def _query(b1, b2, segs, grid):
    stamp, ids, _ = occlusion.workspace(len(segs))
    n = occlusion.query(b1, b2, segs, *grid.args(), stamp, 1, ids)
    return np.sort(ids[:n])


def _scan(b1, b2, segs):
    keep = np.zeros(len(segs), np.bool_)
    before.candidates(b1, b2, segs, occlusion.segment_scale(segs), keep)
    return np.flatnonzero(keep)


@given(map_case(), st.sampled_from([None, 0.05, 0.7, 5.0]))
@SETTINGS
def test_grid_candidates_are_the_scans(case, side):
    b1, b2, segs = case
    grid = index.build(segs, cell_side=side)
    for X, Y in ((b1, b2), (b2, b1)):
        want = _scan(X, Y, segs)
        assert np.array_equal(_query(X, Y, segs, grid), want)
        keep = np.zeros(len(segs), np.bool_)
        occlusion.candidates(X, Y, segs, occlusion.segment_scale(segs), keep)
        assert np.array_equal(np.flatnonzero(keep), want)


def test_grid_candidates_on_generated_maps_and_real_states():
    env = generated_environment(400)
    grid_in, grid_out = index.build(env.inner), index.build(env.outer)
    for boxes_ in _real_rows(env, 20, 2)[:3]:
        I, J = np.triu_indices(len(boxes_), 1)
        for segs, grid in ((env.inner, grid_in), (env.outer, grid_out)):
            for i, j in zip(I, J, strict=True):
                assert np.array_equal(_query(boxes_[i], boxes_[j], segs, grid),
                                      _scan(boxes_[i], boxes_[j], segs))


def test_grid_registers_every_point_of_a_segment():
    rng = np.random.default_rng(1)
    segs = rng.uniform(-5, 5, (60, 2, 2))
    segs[:10, 1] = segs[:10, 0] + rng.uniform(-1e-9, 1e-9, (10, 2))  # nearly points
    segs[10:20, 1, 0] = segs[10:20, 0, 0]                             # vertical
    grid = index.build(segs, cell_side=0.3)
    geo, dims, start, items, _ = grid.args()
    for k, s in enumerate(segs):
        for t in np.linspace(0.0, 1.0, 101):
            p = s[0] + t * (s[1] - s[0])
            cx = index.cell(p[0], geo[0], geo[3], dims[0])
            cy = index.cell(p[1], geo[1], geo[3], dims[1])
            c = cx * dims[1] + cy
            assert k in items[start[c]:start[c + 1]]


# ----------------------------------------------------------------------- whole batches
def _env(name):
    return generated_environment(100) if name == "G100" else builtin_environment(name)


def test_batches_of_real_runs_match_the_code_before():
    """Sweeps of short runs (first, wide-box steps included) recorded before the change:
    every contraction (fixpoint batches and the paper's pass), grid or scan, one thread or
    two, gives the same floats."""
    d = np.load(DATA / "kernels_before.npz")
    calls = sorted({int(k.split("__")[0]) for k in d.files})
    nearest = rounds_to_nearest()
    kinds = set()
    for c in calls:
        def g(key, c=c):
            return d[f"{c}__{key}"]
        env = _env(str(g("env")))
        rmax = float(g("rmax"))
        kinds.add((int(g("kind")), np.isfinite(rmax)))
        if int(g("kind")) == 0:
            args = (g("B1"), g("B2"), g("seen"),
                    kernels.model_of(env.inner, env.outer, max_range=rmax), nearest)
            for idx, par in ((True, False), (False, False), (True, True)):
                R1, R2 = kernels.contract_pairs(*args, index=idx, parallel=par)
                assert np.array_equal(R1, g("R1")) and np.array_equal(R2, g("R2"))
        else:
            for idx in (True, False):
                boxes_, frozen = g("B1").copy(), g("frozen").copy()
                ev = np.zeros((2 * len(g("I")), 2), np.int64)
                ne = kernels.paper_pass(boxes_, g("B2"), g("I"), g("J"), g("seen"),
                                        kernels.model_of(env.inner, env.outer, max_range=rmax),
                                        nearest, frozen, ev, index=idx)
                assert np.array_equal(boxes_, g("R1"))
                assert np.array_equal(ev[:ne], g("ev"))
    assert kinds == {(0, False), (0, True), (1, False)}


def test_threads_and_grid_change_nothing_on_random_batches():
    env = generated_environment(100)
    rng = np.random.default_rng(7)
    p = 700
    c = rng.uniform(0, env.bounds[2], (p, 2, 2))
    w = rng.choice([0.0, 0.05, 0.5, 3.0], (p, 2, 2))
    B1 = np.stack([c[:, 0] - w[:, 0], c[:, 0] + w[:, 1]], axis=-1)
    B2 = np.stack([c[:, 1] - w[:, 0], c[:, 1] + w[:, 1]], axis=-1)
    seen = rng.random(p) < 0.4
    nearest = rounds_to_nearest()
    out = [kernels.contract_pairs(B1, B2, seen,
                                  kernels.model_of(env.inner, env.outer, max_range=rmax,
                                                   rounds=rounds),
                                  nearest, index=idx, parallel=par)
           for rmax in (np.inf, 6.0) for rounds in (1, 3)
           for idx, par in ((False, False), (True, False), (True, True))]
    for k in range(0, len(out), 3):
        for j in (1, 2):
            assert np.array_equal(out[k][0], out[k + j][0])
            assert np.array_equal(out[k][1], out[k + j][1])


def test_stats_count_the_work():
    env = builtin_environment("E3")
    before_ = dict(kernels.STATS)
    box = np.array([[[1.0, 1.5], [1.0, 1.5]]])
    kernels.contract_pairs(box, box + 6.0, np.array([False]),
                           kernels.model_of(env.inner, env.outer), rounds_to_nearest())
    assert kernels.STATS["pairs"] == before_["pairs"] + 1
    assert kernels.STATS["kept"] >= before_["kept"]
    assert kernels.STATS["rows"] >= before_["rows"]


@pytest.mark.parametrize("m", [0, 1])
def test_grid_of_small_sets(m):
    segs = np.array([[[0.0, 0.0], [1.0, 1.0]]])[:m]
    g = index.build(segs)
    assert len(g.items) == g.start[-1] == (2 * 2 if m else 0)  # the diagonal: 2 x 2 cells
    box = np.array([[0.4, 0.6], [0.4, 0.6]])
    assert _query(box, box + 0.05, segs, g).tolist() == list(range(m))
    assert index.grid_for(segs) is index.grid_for(segs)


# ----------------------------------------------------------------------- simulator
@pytest.mark.parametrize("name, n, seed", [("E1", 10, 0), ("E3", 12, 1), ("G200", 30, 2)])
def test_simulator_runs_as_before(name, n, seed):
    """Same seed, same trajectories, readings and true visibility as the vectorized
    simulator (kept in the test tree as the oracle)."""
    import simulator_before

    from visloc.sim import simulator

    env = generated_environment(200) if name == "G200" else builtin_environment(name)
    old = simulator_before.Simulator(env, robots=n, seed=seed)
    new = simulator.Simulator(env, robots=n, seed=seed)
    assert np.array_equal(old.positions, new.positions)
    for _ in range(40):
        a, b = old.step(), new.step()
        assert np.array_equal(old.positions, new.positions)
        assert np.array_equal(a.distances, b.distances)
        assert np.array_equal(a.headings, b.headings)
        assert np.array_equal(old.visibility(), new.visibility())


def test_admissibility_and_crossings_match_the_vectorized_code():
    import simulator_before

    from visloc.sim import simulator

    env = builtin_environment("E3")
    old = simulator_before.Simulator(env, robots=4, seed=0)
    new = simulator.Simulator(env, robots=4, seed=0)
    rng = np.random.default_rng(3)
    b = env.bounds
    pts = np.column_stack([rng.uniform(b[0] - 1, b[2] + 1, 4000),
                           rng.uniform(b[1] - 1, b[3] + 1, 4000)])
    edges = env.obstacle_edges
    # points on and near the edges and their vertices
    t = rng.random((500, 1))
    on = edges[rng.integers(len(edges), size=500)]
    near = on[:, 0] + t * (on[:, 1] - on[:, 0]) + rng.normal(0, 0.1, (500, 2))
    pts = np.concatenate([pts, near, edges.reshape(-1, 2)])
    got = new.admissible(pts)
    assert np.array_equal(got, old.admissible(pts))
    assert 0 < got.sum() < len(got)
    a, c = pts[:-1], pts[1:]
    for segs in (edges, env.inner, env.outer):
        assert np.array_equal(simulator.segments_hit_any(a, c, segs),
                              simulator_before.segments_hit_any(a, c, segs))
    pos = new.positions
    vis = new.visibility()
    assert (simulator.characterization_violations(env, pos, vis)
            == simulator_before.characterization_violations(env, pos, vis))


def test_visibility_of_many_robots_with_exact_ties():
    """Robots on the lines of axis-parallel edges (exact zeros of orientations): the grid
    walk and the exact fallback agree with the all-pairs oracle."""
    import simulator_before

    from visloc.sim import simulator

    env = generated_environment(100)
    edges = env.obstacle_edges
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, env.bounds[2], (90, 2))
    pos[:30, 1] = edges[rng.integers(len(edges), size=30), 0, 1]   # on edge lines
    pos[30:40] = edges[rng.integers(len(edges), size=10), 0]        # on vertices
    assert np.array_equal(simulator.true_visibility(pos, edges),
                          simulator_before.true_visibility(pos, edges))


def test_threaded_crossing_loops_equal_the_serial_ones():
    from visloc.core.compiled import crossings

    env = generated_environment(100)
    edges = np.ascontiguousarray(env.obstacle_edges)
    rng = np.random.default_rng(8)
    pos = rng.uniform(0, env.bounds[2], (41, 2))
    pos[:10, 0] = edges[rng.integers(len(edges), size=10), 1, 0]
    grid = index.grid_for(edges).args()[:4]
    out = [np.zeros((41, 41), np.int8) for _ in range(2)]
    crossings._all_pairs(pos, edges, *grid, out[0])
    crossings._all_pairs_serial(pos, edges, *grid, out[1])
    assert np.array_equal(out[0], out[1]) and (out[0] == 1).any() and (out[0] == 0).any()
    a, b = pos[:-1], pos[1:]
    st = [np.zeros(40, np.int8) for _ in range(2)]
    crossings._queries(a, b, edges, *grid, st[0])
    crossings._query_range(0, 40, a, b, edges, *grid, st[1])
    assert np.array_equal(st[0], st[1])


def test_use_threads_policy():
    from unittest import mock

    from numba import get_num_threads

    from visloc.core.compiled import threads

    assert not threads.use_threads(10, 100)
    with mock.patch.object(threads, "running_elsewhere", return_value=5.0):
        assert not threads.use_threads(10**6, 100)
    with mock.patch.object(threads, "running_elsewhere", return_value=0.0), \
            mock.patch.object(threads.os, "cpu_count", return_value=2):
        assert threads.use_threads(10**6, 100) == (get_num_threads() > 1)
    others = threads.running_elsewhere()
    assert others is None or others >= 0


def test_compiled_sweep_equals_contract_then_scatter():
    env = generated_environment(100)
    states = _real_rows(env, 25, 2)
    boxes = states[1]  # predicted boxes of the first step (wide)
    n = len(boxes)
    I, J = np.triu_indices(n, 1)
    rng = np.random.default_rng(4)
    seen = rng.random(len(I)) < 0.2
    sel = np.flatnonzero(rng.random(len(I)) < 0.7)
    to_i, to_j = rng.random(len(I)) < 0.9, rng.random(len(I)) < 0.9
    nearest = rounds_to_nearest()
    args = (kernels.model_of(env.inner, env.outer), nearest)
    R1, R2 = kernels.contract_pairs(boxes[I[sel]], boxes[J[sel]], seen[sel], *args)
    want = boxes.copy()
    a, b = to_i[sel], to_j[sel]
    idx = np.concatenate([I[sel][a], J[sel][b]])
    res = np.concatenate([R1[a], R2[b]])
    np.maximum.at(want[:, :, 0], idx, res[:, :, 0])
    np.minimum.at(want[:, :, 1], idx, res[:, :, 1])
    got = boxes.copy()
    kernels.intersect_at(got, idx, res)
    assert np.array_equal(got, want)
    for par in (False, True):
        new, S1, S2 = kernels.sweep(boxes, I, J, sel, seen, *args, to_i=to_i, to_j=to_j,
                                    parallel=par)
        assert np.array_equal(new, want)
        assert np.array_equal(S1, R1) and np.array_equal(S2, R2)


def test_hints_change_no_result():
    """Hints from earlier sweeps (and from other boxes entirely) give the same floats."""
    env = generated_environment(100)
    states = _real_rows(env, 25, 3)
    n = len(states[0])
    I, J = np.triu_indices(n, 1)
    rng = np.random.default_rng(6)
    seen = rng.random(len(I)) < 0.1
    sel = np.arange(len(I))
    args = (kernels.model_of(env.inner, env.outer), rounds_to_nearest())
    hints = np.full((len(I), 2), -1, np.int64)
    for boxes in states:
        want = kernels.sweep(boxes, I, J, sel, seen, *args)
        got = kernels.sweep(boxes, I, J, sel, seen, *args, hints=hints)
        for u, v in zip(want, got, strict=True):
            assert np.array_equal(u, v)
    assert (hints >= 0).mean() > 0.5  # most hidden pairs have a hint
    wild = rng.integers(-1, len(env.outer), hints.shape)  # arbitrary segments as hints
    got = kernels.sweep(states[-1], I, J, sel, seen, *args, hints=wild)
    want = kernels.sweep(states[-1], I, J, sel, seen, *args)
    assert all(np.array_equal(u, v) for u, v in zip(want, got, strict=True))
    with pytest.raises(ValueError, match="hints"):
        kernels.sweep(states[-1], I, J, sel, seen, *args, hints=np.zeros((3, 2), np.int64))
