"""Separators: composition, the compiled path, boundary checks, and the holes of visloc 0.1.

The Python path (a separator written in Python, wrapping the same contractors) is the
independent schedule the compiled one is compared with, bit for bit.
"""

from __future__ import annotations

import inspect
import math

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numba.core.registry import CPUDispatcher
from oracle import crossing_matrix, sample_box

import visloc.core as core
from visloc import (
    All,
    MaxRange,
    Occlusion,
    Team,
    builtin_environment,
    contract_hidden,
    contract_visible,
    is_empty,
)
from visloc.core import separators
from visloc.core.interval import icos, idiv, isin
from visloc.sim import Simulator


class PyOcclusion:
    """The occlusion condition written as a plain Python object (the slow path)."""

    def __init__(self, inner, outer):
        self.inner, self.outer = inner, outer

    def holds(self, b1, b2):
        return contract_visible(b1, b2, self.inner, rounds=1)

    def fails(self, b1, b2):
        return contract_hidden(b1, b2, self.outer, rounds=1)


class PyRange(separators.Separator):
    """A Python separator delegating to the compiled range kernel (to compare schedules)."""

    def __init__(self, r):
        self.inner = MaxRange(r)

    def _holds(self, X, Y):
        return self.inner.holds(X, Y)

    def _fails(self, X, Y):
        return self.inner.fails(X, Y)


def _state(env_name, n, steps, seed=0):
    env = builtin_environment(env_name)
    sim = Simulator(env, robots=n, seed=seed)
    team = Team(sim.initial_boxes(), env.inner, env.outer)
    for _ in range(steps):
        m = sim.step()
        team.predict(m.distances, m.headings)
        team.update(sim.visibility())
    return env, team.boxes, sim.visibility()


# ----------------------------------------------------------------------- compiled path
def test_a_model_of_two_builtin_separators_runs_compiled():
    env = builtin_environment("E3")
    model = Occlusion(env.inner, env.outer) & MaxRange(4.0)
    assert isinstance(model, All) and model.compiled
    _, boxes, vis = _state("E3", 8, 5)
    before = dict(separators.COMPILED)
    team = Team(boxes, model=model)
    team.predict(np.full(8, 0.2), np.zeros(8))
    team.update(vis)
    assert separators.COMPILED["calls"] > before["calls"]
    assert separators.COMPILED["pairs"] >= before["pairs"] + 28


def test_a_python_separator_runs_on_the_python_path_and_composes():
    env = builtin_environment("E1")
    model = Occlusion(env.inner, env.outer) & PyOcclusion(env.inner, env.outer)
    assert not model.compiled
    b1 = np.array([[[1.0, 2.0], [1.0, 2.0]]])
    r1, r2 = model.holds(b1, b1 + 3)
    assert r1.shape == (1, 2, 2) and not is_empty(r1).any()


@pytest.mark.parametrize("env_name, n", [("E1", 5), ("E3", 8)])
def test_compiled_paper_pass_equals_the_python_loop(env_name, n):
    env, boxes, vis = _state(env_name, n, 15)
    vis = vis.copy()
    vis[0, 1] = not vis[0, 1]  # an asymmetric (faulty) reading too
    out = []
    for model in (Occlusion(env.inner, env.outer), All([PyOcclusion(env.inner, env.outer)])):
        team = Team(boxes, model=model, mode="paper")
        team.predict(np.full(n, 0.2), np.zeros(n))
        ev = team.update(vis)
        out.append((team.boxes, [(e.robot, e.pair, e.seen) for e in ev]))
    assert np.array_equal(out[0][0], out[1][0])
    assert out[0][1] == out[1][1]


def test_compiled_paper_pass_reports_inconsistencies_like_the_loop():
    sq = np.array([[8.0, 8.0], [9.0, 8.0], [9.0, 9.0], [8.0, 9.0]])
    outer = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)   # one obstacle, far away
    boxes = np.array([[[0.5, 1.0], [0.5, 1.0]], [[0.5, 1.0], [1.5, 2.0]]])
    out = []
    for model in (Occlusion(outer[:0], outer), All([PyOcclusion(outer[:0], outer)])):
        team = Team(boxes, model=model, mode="paper")
        team.predict([0.0, 0.0], [0.0, 0.0])
        ev = team.update(np.eye(2, dtype=bool))  # "not seen": nothing can block them
        out.append((team.boxes, [(e.step, e.robot, e.pair, e.seen) for e in ev]))
    assert out[0][1] == out[1][1] and len(out[0][1]) == 2
    assert np.array_equal(out[0][0], out[1][0])


@pytest.mark.parametrize("env_name, n", [("E2", 6), ("E3", 12)])
def test_compiled_fixpoint_equals_the_python_composition(env_name, n):
    env, boxes, vis = _state(env_name, n, 20)
    out = []
    for model in (Occlusion(env.inner, env.outer) & MaxRange(5.0),
                  All([PyOcclusion(env.inner, env.outer), PyRange(5.0)])):
        team = Team(boxes, model=model)
        for _ in range(3):
            team.predict(np.full(n, 0.2), np.full(n, 0.5))
            team.update(vis & (np.arange(n)[:, None] != 0))  # robot 0 sees no one
        out.append((team.boxes, team.sweeps))
    assert np.array_equal(out[0][0], out[1][0])
    assert out[0][1] == out[1][1]


def test_pruning_changes_nothing_on_real_states():
    env, boxes, vis = _state("E3", 12, 25)
    I, J = np.triu_indices(len(boxes), 1)
    for f, segs in ((contract_visible, env.inner), (contract_hidden, env.outer)):
        a = f(boxes[I], boxes[J], segs, prune=True)
        b = f(boxes[I], boxes[J], segs, prune=False)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_kernels_are_compiled_without_fast_math():
    """fastmath would let the compiler reassociate sums and break outward rounding."""
    import visloc.core.compiled.geometry
    import visloc.core.compiled.hc4
    import visloc.core.compiled.kernels
    import visloc.core.compiled.occlusion
    import visloc.core.compiled.range
    import visloc.core.compiled.rounding
    import visloc.core.interval

    compiled = visloc.core.compiled
    mods = [compiled.rounding, visloc.core.interval, compiled.geometry, compiled.hc4,
            compiled.occlusion, compiled.range, compiled.kernels]
    found = 0
    for mod in mods:
        assert "fastmath=True" not in inspect.getsource(mod)
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher):
                found += 1
                assert not obj.targetoptions.get("fastmath"), obj
    assert found >= 20
    assert visloc.core.compiled.rounding.JIT["fastmath"] is False


# ----------------------------------------------------------------------- boundary checks
@pytest.mark.parametrize("bad, what", [
    (np.array([[np.nan, 1.0], [0.0, 1.0]]), "NaN"),
    (np.array([[2.0, 1.0], [0.0, 1.0]]), "inverted"),
    (np.array([[np.inf, -np.inf], [np.inf, -np.inf]]), "inverted"),
    (np.zeros((3, 2)), "shape"),
])
@pytest.mark.parametrize("f", [contract_visible, contract_hidden])
def test_contractors_reject_bad_boxes_naming_the_argument(f, bad, what):
    good = np.array([[0.0, 1.0], [0.0, 1.0]])
    seg = np.array([[[0.5, -1.0], [0.5, 2.0]]])
    with pytest.raises(ValueError, match=rf"b2: .*{what}"):
        f(good, bad, seg)
    with pytest.raises(ValueError, match=r"b1: "):
        f(bad, good, seg)


def test_team_and_separators_reject_bad_boxes():
    env = builtin_environment("E1")
    with pytest.raises(ValueError, match="boxes: box 1 has a NaN"):
        Team([[[0, 1], [0, 1]], [[np.nan, 1], [0, 1]]], env.inner, env.outer)
    with pytest.raises(ValueError, match="boxes: box 0 has an infinite"):
        Team([[[0, np.inf], [0, 1]]], env.inner, env.outer)
    with pytest.raises(ValueError, match="b1: box 0 is inverted"):
        MaxRange(2.0).holds([[1, 0], [0, 1]], [[0, 1], [0, 1]])


def test_each_output_keeps_its_input_shape():
    env = builtin_environment("E3")
    b = np.array([[1.0, 2.0], [1.0, 2.0]])
    r1, r2 = contract_visible(b, b[None] + 6, env.inner)
    assert r1.shape == (2, 2) and r2.shape == (1, 2, 2)
    r1, r2 = contract_hidden(b, np.stack([b + 6, b + 3]), env.outer)
    assert r1.shape == (2, 2, 2) and r2.shape == (2, 2, 2)


# ----------------------------------------------------------------------- the holes of 0.1
def test_hidden_with_an_infinite_bound_keeps_the_consistent_pair():
    X = np.array([[-3.0, -2.0], [-0.5, 0.5]])
    Y = np.array([[1.0, np.inf], [-0.5, 0.5]])
    seg = np.array([[[0.0, -1.0], [0.0, 1.0]]])
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        r1, r2 = contract_hidden(X, Y, seg)
    # (-2.5, 0) and (1.5, 0) cross the segment: both must survive
    assert r1[0, 0] <= -2.5 <= r1[0, 1] and r2[0, 0] <= 1.5 <= r2[0, 1]
    assert np.array_equal(r1, X) and np.array_equal(r2, Y)  # documented: returned unchanged


def test_idiv_handles_infinities():
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        lo, hi = idiv([1.0, np.inf], [1.0, np.inf])
        assert -1e-300 < lo <= 0.0 and hi == np.inf
        lo, hi = idiv([1.0, np.inf], [-np.inf, -1.0])
        assert lo == -np.inf and 0.0 <= hi < 1e-300
    assert idiv([-np.inf, np.inf], [2.0, np.inf]).tolist() == [-np.inf, np.inf]
    assert not np.isnan(idiv([[-np.inf, -1.0], [1.0, np.inf]], [[1.0, np.inf]] * 2)).any()


def test_icos_big_angle_from_the_issue():
    lo = icos([2770552732.6625295, 2770552732.6975293])[0]
    assert lo == -1.0  # the interval contains an odd multiple of pi


def _mp_range(f, lo, hi):
    """Exact range of cos/sin over [lo, hi] (mpmath, 60 digits)."""
    with mpmath.workdps(60):
        a, b = mpmath.mpf(lo), mpmath.mpf(hi)
        vals = [f(a), f(b)]
        shift = mpmath.mpf(0) if f is mpmath.cos else mpmath.pi / 2
        k0 = mpmath.ceil((a - shift) / mpmath.pi)
        k = k0
        while shift + k * mpmath.pi <= b and k - k0 < 8:
            vals.append(f(shift + k * mpmath.pi))
            k += 1
        return min(vals), max(vals)


@settings(max_examples=400, deadline=None)
@given(st.floats(-1e15, 1e15), st.sampled_from([0.0, 1e-9, 1e-3, 0.0349, 1.0, 3.2, 7.0]),
       st.booleans())
def test_trig_enclosures_are_sound_up_to_1e15(t, w, use_cos):
    hi = t + w
    enc = (icos if use_cos else isin)([t, hi])
    lo_ex, hi_ex = _mp_range(mpmath.cos if use_cos else mpmath.sin, t, hi)
    assert enc[0] <= lo_ex and hi_ex <= enc[1], (t, hi, enc, lo_ex, hi_ex)
    if abs(t) < 1e3:  # and tight where the phase can be certified
        assert enc[1] - enc[0] <= float(hi_ex - lo_ex) + 1e-12


# ----------------------------------------------------------------------- infinite bounds
fin = st.floats(-10, 10)


@st.composite
def box_with_infinities(draw):
    c = np.array([draw(fin), draw(fin)])
    w = np.array([draw(st.floats(0, 3)), draw(st.floats(0, 3))])
    b = np.stack([c - w, c + w], -1)
    for _ in range(draw(st.integers(0, 2))):
        ax, end = draw(st.integers(0, 1)), draw(st.integers(0, 1))
        b[ax, end] = np.inf if end else -np.inf
    return b


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_with_infinities(), box_with_infinities(), st.integers(0, 2**32 - 1))
def test_contractors_with_infinite_bounds_are_sound(X, Y, seed):
    rng = np.random.default_rng(seed)
    segs = rng.uniform(-10, 10, (3, 2, 2))
    cut = lambda b: np.clip(b, -40, 40)  # noqa: E731 - sample the finite part
    P1, P2 = sample_box(rng, cut(X), 10), sample_box(rng, cut(Y), 10)
    cross = crossing_matrix(P1, P2, segs)
    with np.errstate(invalid="raise", divide="raise", over="raise"):  # no warning, no NaN inside
        results = {"V": contract_visible(X, Y, segs), "H": contract_hidden(X, Y, segs)}
    for key, ok in (("V", ~cross), ("H", cross)):
        r1, r2 = results[key]
        a, b = np.nonzero(ok)
        for i, j in zip(a, b, strict=True):
            assert r1[0, 0] <= P1[i, 0] <= r1[0, 1] and r1[1, 0] <= P1[i, 1] <= r1[1, 1]
            assert r2[0, 0] <= P2[j, 0] <= r2[0, 1] and r2[1, 0] <= P2[j, 1] <= r2[1, 1]


# ----------------------------------------------------------------------- MaxRange
def _dist_ok(P1, P2, r):
    d = np.sqrt(((P1[:, None, :] - P2[None, :, :]) ** 2).sum(-1))
    return d <= r


@settings(max_examples=300, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(0, 3), st.floats(0, 3),
       st.floats(-5, 5), st.floats(-5, 5), st.floats(0, 3), st.floats(0, 3),
       st.floats(0.05, 8), st.integers(0, 2**32 - 1))
def test_max_range_is_sound(x1, y1, w1, h1, x2, y2, w2, h2, r, seed):
    X = np.array([[x1 - w1, x1 + w1], [y1 - h1, y1 + h1]])
    Y = np.array([[x2 - w2, x2 + w2], [y2 - h2, y2 + h2]])
    rng = np.random.default_rng(seed)
    P1, P2 = sample_box(rng, X, 30), sample_box(rng, Y, 30)
    near = _dist_ok(P1, P2, r)
    sep = MaxRange(r)
    for ok, (r1, r2) in ((near, sep.holds(X, Y)), (~near, sep.fails(X, Y))):
        a, b = np.nonzero(ok)
        if len(a):
            assert not is_empty(r1) and not is_empty(r2)
        for i, j in zip(a, b, strict=True):
            assert r1[0, 0] <= P1[i, 0] <= r1[0, 1] and r1[1, 0] <= P1[i, 1] <= r1[1, 1]
            assert r2[0, 0] <= P2[j, 0] <= r2[0, 1] and r2[1, 0] <= P2[j, 1] <= r2[1, 1]


def test_max_range_is_tight_against_dense_sampling():
    """The hull of the sampled consistent points covers nearly all of the result."""
    rng = np.random.default_rng(3)
    ratios = {True: [], False: []}
    for _ in range(40):
        c = rng.uniform(-3, 3, (2, 2))
        w = rng.uniform(0.2, 2.0, (2, 2))
        X = np.stack([c[0] - w[0], c[0] + w[0]], -1)
        Y = np.stack([c[1] - w[1], c[1] + w[1]], -1)
        r = rng.uniform(0.5, 5)
        P1 = sample_box(rng, X, 400)
        P2 = sample_box(rng, Y, 400)
        ok = _dist_ok(P1, P2, r)
        for holds in (True, False):
            mask = (ok if holds else ~ok).any(axis=1)
            if not mask.any():
                continue
            r1, _ = (MaxRange(r).holds if holds else MaxRange(r).fails)(X, Y)
            pts = P1[mask]
            area = np.prod(pts.max(0) - pts.min(0))
            ours = np.prod(r1[:, 1] - r1[:, 0])
            if ours > 0:
                ratios[holds].append(area / ours)
    for holds, rs in ratios.items():
        assert len(rs) > 10
        med = float(np.median(rs))
        print(f"MaxRange {'holds' if holds else 'fails'}: sampled/ours median {med:.4f}, "
              f"worst {min(rs):.4f} over {len(rs)} cases")
        assert med > 0.97


def test_max_range_exact_values():
    X = np.array([[0.0, 10.0], [0.0, 1.0]])
    Y = np.array([[0.0, 0.0], [0.0, 0.0]])
    r1, _ = MaxRange(3.0).holds(X, Y)       # x1 within 3 of the origin
    assert r1[0, 0] == 0.0 and 3.0 <= r1[0, 1] <= 3.0 + 1e-12
    f1, _ = MaxRange(3.0).fails(np.array([[0.0, 1.0], [0.0, 1.0]]), Y)
    assert is_empty(f1)                      # all of [0,1]^2 is within 3 of the origin
    assert math.isclose(core.MaxRange(2.5).r, 2.5)
    with pytest.raises(ValueError, match="max range"):
        MaxRange(0.0)
