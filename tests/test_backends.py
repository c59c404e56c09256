"""The compiled (Numba) kernels give the same boxes as the vectorized NumPy code, bit for bit;
and the staged, pruned evaluation gives the same results as computing every segment."""

from __future__ import annotations

import numpy as np
import pytest

import visloc.contractors as C
from visloc import builtin_environment, contract_hidden, contract_visible
from visloc.simulate import Simulator

needs_numba = pytest.mark.skipif("numba" not in C.BACKENDS, reason="numba not installed")


def _rows(seed, c=3000):
    rng = np.random.default_rng(seed)
    cc = rng.uniform(0, 10, (c, 2, 2))
    w = rng.uniform(0.005, 2.0, (c, 2, 2))
    X = np.stack([cc[:, 0] - w[:, 0], cc[:, 0] + w[:, 0]], -1)
    Y = np.stack([cc[:, 1] - w[:, 1], cc[:, 1] + w[:, 1]], -1)
    e = rng.uniform(0, 10, (c, 2, 2))
    e[:50, 1] = e[:50, 0]                  # degenerate segments
    e[50:100, :, 1] = e[50:100, :1, 1]     # horizontal segments
    X[100:150, 0] = np.round(X[100:150, 0], 1)  # boxes on grid lines
    return X, Y, np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1])


@needs_numba
@pytest.mark.parametrize("seed", range(3))
def test_kernels_equal_numpy_bit_for_bit(seed):
    X, Y, e1, e2 = _rows(seed)
    for nearest in (True, False):
        assert np.array_equal(C._KERNELS.hidden_rows(X, Y, e1, e2, nearest),
                              _numpy_rows(C._hidden_side_numpy, X, Y, e1, e2, nearest))
        assert np.array_equal(C._KERNELS.visible_rows(X, Y, e1, e2, nearest),
                              _numpy_rows(C._visible_side_numpy, X, Y, e1, e2, nearest))


def _numpy_rows(f, X, Y, e1, e2, nearest):
    import visloc.interval as iv

    saved = iv.rounds_to_nearest
    iv.rounds_to_nearest = lambda: nearest  # the NumPy path under the same rounding rule
    try:
        return f(X, Y, e1, e2)
    finally:
        iv.rounds_to_nearest = saved


def _state(env_name, n, steps, seed=0):
    env = builtin_environment(env_name)
    sim = Simulator(env, robots=n, seed=seed)
    from visloc import Team

    team = Team(sim.initial_boxes(), env.inner, env.outer)
    for _ in range(steps):
        m = sim.step()
        team.predict(m.distances, m.headings)
        team.update(sim.visibility())
    return env, team.boxes, sim.visibility()


@pytest.mark.parametrize("backend", C.BACKENDS)
def test_optimized_paths_equal_unoptimized_on_real_states(backend):
    env, boxes, vis = _state("E3", 12, 25)
    I, J = np.triu_indices(len(boxes), 1)
    C.set_backend(backend)
    try:
        for f, segs in ((contract_visible, env.inner), (contract_hidden, env.outer)):
            a = f(boxes[I], boxes[J], segs, prune=True)
            b = f(boxes[I], boxes[J], segs, prune=False)
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    finally:
        C.set_backend(C.BACKENDS[0])


def test_backend_switch():
    assert C.get_backend() in C.BACKENDS
    with pytest.raises(ValueError, match="backend"):
        C.set_backend("fortran")


@needs_numba
@pytest.mark.parametrize("env_name, n", [("E1", 5), ("E3", 8)])
def test_compiled_paper_pass_equals_the_python_loop(env_name, n):
    from visloc import Team

    env, boxes, vis = _state(env_name, n, 15)
    vis = vis.copy()
    vis[0, 1] = not vis[0, 1]  # an asymmetric (faulty) reading too
    out = {}
    for backend in ("numba", "numpy"):
        C.set_backend(backend)
        try:
            team = Team(boxes, env.inner, env.outer, mode="paper")
            team.predict(np.full(n, 0.2), np.zeros(n))
            ev = team.update(vis)
            out[backend] = (team.boxes, [(e.robot, e.pair, e.seen) for e in ev])
        finally:
            C.set_backend(C.BACKENDS[0])
    assert np.array_equal(out["numba"][0], out["numpy"][0])
    assert out["numba"][1] == out["numpy"][1]


@needs_numba
def test_compiled_paper_pass_reports_inconsistencies_like_the_loop():
    from visloc import Team

    sq = np.array([[8.0, 8.0], [9.0, 8.0], [9.0, 9.0], [8.0, 9.0]])
    outer = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)   # one obstacle, far away
    boxes = np.array([[[0.5, 1.0], [0.5, 1.0]], [[0.5, 1.0], [1.5, 2.0]]])
    out = {}
    for backend in ("numba", "numpy"):
        C.set_backend(backend)
        try:
            team = Team(boxes, outer[:0], outer, mode="paper")
            team.predict([0.0, 0.0], [0.0, 0.0])
            ev = team.update(np.eye(2, dtype=bool))  # "not seen": nothing can block them
            out[backend] = (team.boxes, [(e.step, e.robot, e.pair, e.seen) for e in ev])
        finally:
            C.set_backend(C.BACKENDS[0])
    assert out["numba"][1] == out["numpy"][1] and len(out["numba"][1]) == 2
    assert np.array_equal(out["numba"][0], out["numpy"][0])


@needs_numba
@pytest.mark.parametrize("env_name, n", [("E2", 6), ("E3", 12)])
def test_compiled_fixpoint_sweeps_equal_numpy(env_name, n):
    from visloc import Team

    env, boxes, vis = _state(env_name, n, 20)
    out = {}
    for backend in ("numba", "numpy"):
        C.set_backend(backend)
        try:
            team = Team(boxes, env.inner, env.outer)
            for _ in range(3):
                team.predict(np.full(n, 0.2), np.full(n, 0.5))
                team.update(vis)
            out[backend] = (team.boxes, team.sweeps)
        finally:
            C.set_backend(C.BACKENDS[0])
    assert np.array_equal(out["numba"][0], out["numpy"][0])
    assert out["numba"][1] == out["numpy"][1]
