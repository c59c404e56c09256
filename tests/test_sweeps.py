"""The compiled sweeps (visloc.core.compiled.sweeps) against the NumPy loop of
update.contract_to_fixpoint,
the compiled prior form against Prior.contract, the compiled motion step against the
interval formula: the same floats, and the same events."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.core.compiled import sweeps
from visloc.core.compiled.rounding import rounds_to_nearest
from visloc.core.conditions import SensorSpec
from visloc.core.interval import (
    add_down,
    add_up,
    icos,
    idiv,
    imul,
    interval,
    isin,
    sub_down,
    sub_up,
)
from visloc.core.priors import FreeSpace, Region
from visloc.core.separators import MaxRange
from visloc.estimate import update
from visloc.estimate.config import Estimator
from visloc.estimate.motion import MotionModel
from visloc.estimate.update import contract_to_fixpoint as to_fixpoint
from visloc.maps.files import resolve_environment
from visloc.sim import Simulator


def _same(a, b) -> bool:
    """Same boxes (bit for bit, NaN-free), same events, same sweep count."""
    return np.array_equal(a[0], b[0]) and a[1] == b[1] and a[2] == b[2]


def _perturbed_steps(team, sim, rng, steps, flip_every, flip_rate, mask_every):
    """The steps of a real run: yields ``(k, readings, seen, apply)`` after the prediction,
    with ``flip_rate`` of the readings flipped every ``flip_every`` steps and random result
    masks every ``mask_every`` (from step 1), then updates ``team`` with the true readings."""
    for k in range(steps):
        m = sim.step()
        vis = sim.visibility()
        team.predict(m.distances, m.headings)
        r = update.pair_readings(vis.astype(np.int8))
        seen = r.seen.copy()
        if k % flip_every == 0:
            flip = rng.random(len(seen)) < flip_rate
            seen[flip] = ~seen[flip]
        apply = None
        if k % mask_every == 1:
            apply = (rng.random(len(seen)) < 0.8, rng.random(len(seen)) < 0.8)
        yield k, r, seen, apply
        team.update(vis)


@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
@pytest.mark.parametrize("priors", ["none", "all"])
def test_compiled_fixpoint_is_the_numpy_loop(name, priors):
    """Real states, a tenth of the readings flipped every third step (robots die and are
    blamed), random result masks: boxes, events and sweeps are identical."""
    env = resolve_environment(name)
    rng = np.random.default_rng(7)
    sim = Simulator(env, robots=9, seed=2)
    est = Estimator(priors=priors)
    team = est.team(env, sim.initial_boxes())
    models = [team.model, team.model & MaxRange(4.0)]
    table = np.full((9 * 9, 2), -1, dtype=np.int64)
    events = 0
    for k, r, seen, apply in _perturbed_steps(team, sim, rng, 36, 3, 0.1, 4):
        for model in models:
            kw = dict(step=k, tol=team.tol, max_sweeps=team.max_sweeps, prior=team.prior,
                      apply=apply)
            fast = to_fixpoint(team.boxes, r.I, r.J, seen, model, **kw)
            slow = to_fixpoint(team.boxes, r.I, r.J, seen, model, compiled=False, **kw)
            hinted = to_fixpoint(team.boxes, r.I, r.J, seen, model, hints=table, **kw)
            assert _same(fast, slow), (name, priors, k)
            assert _same(hinted, slow), (name, priors, k)
            events += len(slow[1])
    assert events > 0  # the flips made boxes empty: the blame was compared too
    assert np.any(table >= 0)  # hints were found and kept


@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
def test_compiled_relaxed_fixpoint_is_the_numpy_loop(name):
    """``outliers = q`` (1, 2, one per robot), with and without a range limit: real states,
    three tenths of the readings flipped every other step, random result masks: the compiled
    sweeps give the boxes, events and sweeps of the NumPy loop, and every pair's latest
    contraction (``latest``, the history detector's input)."""
    env = resolve_environment(name)
    rng = np.random.default_rng(11)
    sim = Simulator(env, robots=9, seed=3)
    team = Estimator(priors="all", outliers=1).team(env, sim.initial_boxes())
    qs = [1, 2, rng.integers(0, 3, 9)]
    models = [team.model, team.model & MaxRange(4.0)]
    events = relaxed = 0
    for k, r, seen, apply in _perturbed_steps(team, sim, rng, 24, 2, 0.3, 3):
        for q, model in itertools.product(qs, models):
            kw = dict(step=k, tol=team.tol, max_sweeps=team.max_sweeps, prior=team.prior,
                      apply=apply, outliers=q)
            got = [tuple(np.full((len(r.I), 2, 2), np.nan) for _ in "ab") for _ in "fs"]
            fast = to_fixpoint(team.boxes, r.I, r.J, seen, model, latest=got[0], **kw)
            slow = to_fixpoint(team.boxes, r.I, r.J, seen, model, compiled=False,
                                   latest=got[1], **kw)
            assert _same(fast, slow), (name, q, k)
            assert all(np.array_equal(a, b) for a, b in zip(*got, strict=True)), (name, q, k)
            assert not np.isnan(got[0][0]).any()
            exact = to_fixpoint(team.boxes, r.I, r.J, seen, model, compiled=False,
                                    **{**kw, "outliers": 0})
            relaxed += not np.array_equal(exact[0], slow[0])
            events += len(slow[1])
    assert events > 0 and relaxed > 0  # robots died and the relaxation mattered


def test_compiled_relaxed_fixpoint_with_a_field_of_view_is_the_numpy_loop():
    """A directional model (field of view and range), ordered readings, a fifth of them
    flipped every other step, ``q`` = 1 and 2: the same boxes, events, sweeps and latest
    pair contractions."""
    from visloc.sim.sensor import Sensor

    env = resolve_environment("E2")
    rng = np.random.default_rng(5)
    sim = Simulator(env, robots=8, seed=1)
    spec = SensorSpec.from_limits(max_range=4.0, fov=120.0)
    team = Estimator(outliers=1, sensor=spec).team(env, sim.initial_boxes())
    sensor = Sensor(spec)
    events = 0
    for k in range(30):
        m = sim.step()
        vis = sensor.readings(sim.positions, sim.headings_true, sim.visibility())
        team.predict(m.distances, m.headings)
        r = update.ordered_readings(np.asarray(vis).astype(np.int8), team._axes)
        seen = r.seen.copy()
        if k % 2 == 0:
            flip = rng.random(len(seen)) < 0.2
            seen[flip] = ~seen[flip]
        for q in (1, 2):
            kw = dict(step=k, tol=team.tol, max_sweeps=team.max_sweeps, prior=team.prior,
                      outliers=q, axes=r.axes, back=r.back)
            got = [tuple(np.full((len(r.I), 2, 2), np.nan) for _ in "ab") for _ in "fs"]
            fast = to_fixpoint(team.boxes, r.I, r.J, seen, team.model, latest=got[0],
                                   **kw)
            slow = to_fixpoint(team.boxes, r.I, r.J, seen, team.model, compiled=False,
                                   latest=got[1], **kw)
            assert _same(fast, slow), (q, k)
            assert all(np.array_equal(a, b) for a, b in zip(*got, strict=True)), (q, k)
            events += len(slow[1])
        team.update(vis)
    assert events > 0


def test_compiled_fixpoint_stops_at_max_sweeps_like_the_loop():
    """A state that needs several sweeps, stopped after 1, 2, 3 and all of them."""
    env = resolve_environment("E3")
    sim = Simulator(env, robots=12, seed=0)
    team = Estimator().team(env, sim.initial_boxes())
    kw = dict(tol=1e-12, prior=team.prior)
    for k in range(200):
        m = sim.step()
        vis = sim.visibility()
        team.predict(m.distances, m.headings)
        r = update.pair_readings(vis.astype(np.int8))
        done = to_fixpoint(team.boxes, r.I, r.J, r.seen, team.model, step=k,
                               max_sweeps=50, **kw)[2]
        if done > 3:
            break
        team.update(vis)
    assert done > 3
    for cap in (1, 2, 3, done):
        fast = to_fixpoint(team.boxes, r.I, r.J, r.seen, team.model, step=k,
                               max_sweeps=cap, **kw)
        slow = to_fixpoint(team.boxes, r.I, r.J, r.seen, team.model, step=k,
                               max_sweeps=cap, compiled=False, **kw)
        assert _same(fast, slow) and fast[2] == cap


coord = st.floats(-2.0, 12.0, allow_nan=False)


@st.composite
def boxes(draw):
    n = draw(st.integers(1, 12))
    out = np.empty((n, 2, 2))
    for i in range(n):
        for a in range(2):
            u, v = draw(coord), draw(coord)
            out[i, a] = (min(u, v), max(u, v))
    return out


RINGS = [np.array([[1.0, 1.0], [4.0, 1.0], [4.0, 3.0], [1.0, 3.0]]),
         np.array([[3.0, 2.0], [6.0, 2.5], [5.0, 6.0]]),
         np.array([[7.0, 7.0], [9.0, 7.5], [8.0, 9.0], [7.5, 8.0]])]


@given(boxes(), st.sampled_from(["region", "free", "both"]))
@settings(max_examples=150, deadline=None)
def test_compiled_prior_is_the_prior(b, which):
    """Region, FreeSpace and Region & FreeSpace in compiled form give the floats of
    ``Prior.contract`` on boxes inside, across and outside (empty boxes too)."""
    region, free = Region([0.0, 0.0, 10.0, 10.0]), FreeSpace(RINGS)
    prior = {"region": region, "free": free, "both": region & free}[which]
    empty = np.array([[[1.0, 0.0], [0.0, 1.0]]])
    out = sweeps.contract_prior(np.concatenate([b, empty]), prior.form(),
                                       rounds_to_nearest())
    assert np.array_equal(out[:-1], prior.contract(b))
    assert np.array_equal(out[-1], empty[0])  # an empty box is left as it is


def test_priors_without_a_compiled_form():
    free, region = FreeSpace(RINGS), Region([0.0, 0.0, 10.0, 10.0])
    assert (free & region).form() is None  # another order: the NumPy path
    assert (region & free).form() is not None


@given(st.lists(st.tuples(st.floats(0.0, 5.0), st.floats(-1e4, 1e4)), min_size=1,
                max_size=20),
       st.floats(0.0, 0.2), st.floats(0.0, 0.5))
@settings(max_examples=150, deadline=None)
def test_compiled_motion_is_the_interval_formula(readings, e, h):
    """``[d] (cos [θ], sin [θ])`` compiled equals the array formula bit for bit."""
    d = np.array([u for u, _ in readings])
    th = np.array([v for _, v in readings])
    one_plus = interval(add_down(1.0, e), add_up(1.0, e))
    one_minus = interval(sub_down(1.0, e), sub_up(1.0, e))
    dist = np.stack([idiv(interval(d), one_plus)[..., 0],
                     idiv(interval(d), one_minus)[..., 1]], axis=-1)
    theta = np.stack([sub_down(th, h), add_up(th, h)], axis=-1)
    ref = np.stack([imul(dist, icos(theta)), imul(dist, isin(theta))], axis=-2)
    mm = MotionModel(e, h)
    assert np.array_equal(mm.displacement(d, th), ref)
    assert np.array_equal(mm.headings(th), theta)


@given(st.floats(0.0, 5.0), st.floats(-1e3, 1e3), st.floats(-0.99, 0.99),
       st.floats(-1.0, 1.0))
@settings(max_examples=200, deadline=None)
def test_motion_encloses_the_true_displacement(d_true, th_true, eps, frac):
    """A measured ``d~ = d (1 + ε)``, ``|ε| <= e``, and ``θ~`` within ``h`` of ``θ``: the
    displacement box contains ``d (cos θ, sin θ)``."""
    e, h = 0.05, math.radians(2.0)
    d_meas = d_true * (1.0 + eps * e)
    th_meas = th_true + frac * h * 0.999
    box = MotionModel(e, h).displacement(np.array([d_meas]), np.array([th_meas]))[0]
    x, y = d_true * math.cos(th_true), d_true * math.sin(th_true)
    # the true point, up to the float error of computing it here (a few ulps of d)
    slack = 8 * np.finfo(float).eps * max(d_true, 1e-300)
    assert box[0, 0] - slack <= x <= box[0, 1] + slack
    assert box[1, 0] - slack <= y <= box[1, 1] + slack
