"""The field of view wired into the model: the FieldOfView separator, ordered readings
(both directions of a pair), the team, the simulator and the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import sample_box

from visloc.core.conditions import SensorSpec
from visloc.core.separators import All, FieldOfView, MaxRange, Occlusion
from visloc.estimate import update
from visloc.estimate.config import Estimator
from visloc.maps.files import resolve_environment
from visloc.sim import simulate

MARGIN = 1e-7  # samples this close (rad) to a cone edge are ambiguous in floats: skipped


def _box(c, w):
    return np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]], dtype=float)


def _sees(p, q, heading, half, rmax):
    """Robot at ``p`` facing ``heading`` sees ``q`` (no obstacle), and whether that is
    decidable away from the float edges."""
    d = q - p
    rel = math.atan2(d[1], d[0]) - heading
    rel = (rel + math.pi) % (2 * math.pi) - math.pi
    dist = math.hypot(d[0], d[1])
    clear = abs(abs(rel) - half) > MARGIN and dist > 1e-9 and abs(dist - rmax) > 1e-9
    return abs(rel) <= half and dist <= rmax, clear


def _inside(box, p):
    return box[0, 0] <= p[0] <= box[0, 1] and box[1, 0] <= p[1] <= box[1, 1]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-4, 4), min_size=4, max_size=4),
       st.lists(st.floats(0.05, 2.5), min_size=4, max_size=4),
       st.floats(-10, 10), st.floats(-10, 10), st.floats(0, 0.1),
       st.sampled_from([0.3, 1.0, math.pi / 2, 2.4, math.pi]),
       st.sampled_from([math.inf, 3.0]), st.booleans(), st.integers(0, 2**32 - 1))
def test_ordered_readings_never_lose_the_truth(c, w, h1, h2, herr, half, rmax, both, seed):
    """Random boxes, true points in them, true headings in the compass intervals; the
    readings the truth gives (one direction, or both): the contraction keeps the truth."""
    X, Y = _box(c[:2], w[:2]), _box(c[2:], w[2:])
    rng = np.random.default_rng(seed)
    p, q = sample_box(rng, X, 1)[0], sample_box(rng, Y, 1)[0]
    t1 = h1 - herr + rng.uniform() * 2 * herr
    t2 = h2 - herr + rng.uniform() * 2 * herr
    a, ok_a = _sees(p, q, t1, half, rmax)
    b, ok_b = _sees(q, p, t2, half, rmax)
    if not (ok_a and ok_b):
        return
    model = FieldOfView(half) if math.isinf(rmax) else FieldOfView(half) & MaxRange(rmax)
    axes1 = np.array([[h1 - herr, h1 + herr]])
    axes2 = np.array([[h2 - herr, h2 + herr]])
    kw = dict(axes=axes1)
    if both:
        kw.update(back=np.array([int(b)]), axes2=axes2)
    R1, R2 = model.contract(X[None], Y[None], np.array([a]), **kw)
    assert _inside(R1[0], p) and _inside(R2[0], q), (X, Y, a, b, R1, R2)
    if both:  # both readings at once: inside each one's contraction (up to rounding)
        S1, S2 = model.contract(X[None], Y[None], np.array([a]), axes=axes1)
        T2, T1 = model.contract(Y[None], X[None], np.array([b]), axes=axes2)
        for R, S, T in ((R1, S1, T1), (R2, S2, T2)):
            assert np.all(R[0, :, 0] >= np.maximum(S[0, :, 0], T[0, :, 0]) - 1e-9)
            assert np.all(R[0, :, 1] <= np.minimum(S[0, :, 1], T[0, :, 1]) + 1e-9)


def test_field_of_view_contracts_exactly_on_a_simple_case():
    """Observer at [0, 1]^2 facing +x with a 90° cone (±45°) sees a robot in [2, 3] x
    [-10, 10]: the robot is within 45° of +x from some observer point: y in [-3, 4]."""
    fov = FieldOfView(math.pi / 4)
    X = np.array([[0.0, 1.0], [0.0, 1.0]])
    Y = np.array([[2.0, 3.0], [-10.0, 10.0]])
    R1, R2 = fov.contract(X, Y, True, axes=np.array([0.0, 0.0]))
    assert R1.tolist() == X.tolist()
    assert R2[0].tolist() == [2.0, 3.0]
    assert -3.0 - 1e-12 <= R2[1, 0] <= -3.0 and 4.0 <= R2[1, 1] <= 4.0 + 1e-12


def test_directional_models_need_axes_and_compose_once():
    env = resolve_environment("E1")
    model = Occlusion(env.inner, env.outer) & FieldOfView(1.0)
    assert model.directional and model.compiled
    assert not (Occlusion(env.inner, env.outer) & MaxRange(2.0)).directional
    box = np.array([[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match="axes"):
        model.contract(box, box + 3.0, True)
    with pytest.raises(ValueError, match="one field of view"):
        FieldOfView(1.0) & FieldOfView(0.5)
    with pytest.raises(ValueError, match="half_angle"):
        FieldOfView(0.0)


def test_mount_offsets_the_axes():
    fov = All([FieldOfView(0.5, mount=[0.0, math.pi / 2])])
    axes = fov.axes(np.array([[0.0, 0.1], [0.0, 0.1]]))
    assert axes[0].tolist() == [0.0, 0.1]
    assert axes[1, 0] <= math.pi / 2 <= axes[1, 1] and axes[1, 1] >= math.pi / 2 + 0.1


def test_ordered_readings_keep_both_directions():
    vis = np.array([[1, 1, 0, -1],
                    [0, 1, -1, -1],
                    [1, 1, 1, 0],
                    [-1, 1, -1, 1]], dtype=np.int8)
    r = update.ordered_readings(vis, np.zeros((4, 2)))
    got = {(int(i), int(j)): (bool(s), int(b))
           for i, j, s, b in zip(r.I, r.J, r.seen, r.back, strict=True)}
    assert got == {(0, 1): (True, 0), (0, 2): (False, 1), (2, 1): (True, -1),
                   (3, 1): (True, -1), (2, 3): (False, -1)}
    assert len(r.asymmetric) == 0


@pytest.mark.parametrize("name", ["E1", "E2", "E3"])
@pytest.mark.parametrize("fov,max_range", [(90.0, None), (270.0, None), (90.0, 3.0)])
def test_simulated_runs_keep_the_truth_with_a_field_of_view(name, fov, max_range):
    """Containment with ordered readings from the simulated camera (both update
    schedules), and the readings are really asymmetric."""
    sensor = SensorSpec.from_limits(max_range, fov)
    for est in (Estimator(sensor=sensor), Estimator.paper(sensor=sensor)):
        res = simulate(resolve_environment(name), robots=8, steps=80, seed=1, estimator=est)
        s = res.summary()
        assert s["containment"] == 1.0, (name, fov, est.mode)
        assert s["lost_robot_steps"] == 0 and s["empty_boxes"] == 0


def test_the_camera_makes_readings_asymmetric():
    from visloc.sim.sensor import Sensor
    from visloc.sim.simulator import Simulator

    env = resolve_environment("E2")
    sim = Simulator(env, robots=10, seed=0)
    sensor = Sensor(SensorSpec.from_limits(fov=90.0))
    asym = 0
    for _ in range(20):
        sim.step()
        vis = sensor.readings(sim.positions, sim.headings_true, sim.visibility())
        asym += int(np.sum(vis != vis.T))
    assert asym > 0


def test_cli_run_with_a_field_of_view(tmp_path):
    from visloc.cli.main import main

    out = tmp_path / "run.json"
    rc = main(["run", "--steps", "40", "--robots", "6", "--fov", "120", "--fov-mount", "10",
               "--max-range", "4", "--json", str(out)])
    assert rc in (0, None)
    rec = json.loads(out.read_text())
    assert rec["estimator"]["sensor"] == SensorSpec.from_limits(4, 120, 10).to_dict()
    assert rec["containment"] == 1.0


def test_simulate_then_track_with_a_field_of_view(tmp_path, capsys):
    """A log of ordered readings (a 100° camera, 4 m range) replayed with the same sensor
    options gives the boxes of the run, bit for bit."""
    from visloc.cli.main import main
    from visloc.logs import read_log, track

    log = tmp_path / "cam.jsonl"
    opts = ["--fov", "100", "--max-range", "4"]
    assert main(["simulate", "--env", "E2", "--robots", "6", "--steps", "25", "--seed", "4",
                 "--out", str(log), *opts]) == 0
    lg = read_log(log)
    assert np.any(lg.readings != np.swapaxes(lg.readings, 1, 2))  # ordered readings
    est = Estimator(sensor=SensorSpec.from_limits(4.0, 100.0))
    env = resolve_environment("E2")
    ref = simulate(env, robots=6, steps=25, seed=4, estimator=est)
    res = track(lg, env, estimator=est)
    assert res.boxes.tobytes() == ref.boxes.tobytes()
    assert res.summary()["containment"] == 1.0


@pytest.mark.parametrize("name", ["E1", "E3"])
def test_the_compiled_conjunction_is_its_parts(name):
    """Occlusion & MaxRange & FieldOfView in one compiled call gives, bit for bit, "seen":
    each part's holds applied in turn; "not seen": the hull of the parts' fails (the
    shortcuts taken when a cheap part keeps both boxes whole change nothing)."""
    from visloc.core.interval import hull

    env = resolve_environment(name)
    rng = np.random.default_rng(3)
    occ, rng_sep, fov = Occlusion(env.inner, env.outer), MaxRange(3.0), FieldOfView(0.8)
    model = occ & rng_sep & fov
    c1, c2 = rng.uniform(0, 10, (400, 2)), rng.uniform(0, 10, (400, 2))
    w1, w2 = rng.uniform(0.02, 1.5, (400, 2)), rng.uniform(0.02, 1.5, (400, 2))
    B1 = np.stack([c1 - w1, c1 + w1], -1)
    B2 = np.stack([c2 - w2, c2 + w2], -1)
    h = rng.uniform(-4, 4, 400)
    axes = np.stack([h - 0.02, h + 0.02], -1)
    for seen in (True, False):
        R1, R2 = model.contract(B1, B2, seen, axes=axes)
        if seen:
            a1, a2 = occ.contract(B1, B2, True)
            alive = np.all(a1[:, :, 0] <= a1[:, :, 1], axis=1)
            b1, b2 = a1.copy(), a2.copy()
            b1[alive], b2[alive] = rng_sep.contract(a1[alive], a2[alive], True)
            alive = np.all(b1[:, :, 0] <= b1[:, :, 1], axis=1)
            e1, e2 = b1.copy(), b2.copy()
            e1[alive], e2[alive] = fov.contract(b1[alive], b2[alive], True, axes=axes[alive])
        else:
            parts = [occ.contract(B1, B2, False), rng_sep.contract(B1, B2, False),
                     fov.contract(B1, B2, False, axes=axes)]
            e1 = hull(hull(parts[0][0], parts[1][0]), parts[2][0])
            e2 = hull(hull(parts[0][1], parts[1][1]), parts[2][1])
        dead = ~np.all(e1[:, :, 0] <= e1[:, :, 1], axis=1)
        assert np.array_equal(R1[~dead], e1[~dead]) and np.array_equal(R2[~dead], e2[~dead])
        assert np.all(~np.all(R1[dead, :, 0] <= R1[dead, :, 1], axis=1))
        assert 10 < (~dead).sum() and (seen or np.any(R1 != B1))


@pytest.mark.parametrize("est", [
    Estimator(sensor=SensorSpec.from_limits(fov=120.0), window=4),
    Estimator(sensor=SensorSpec.from_limits(4.0, 120.0), outliers=1),
    Estimator(sensor=SensorSpec.from_limits(fov=200.0), priors="none")])
def test_window_outliers_and_no_prior_with_a_field_of_view(est):
    from visloc.sim.faults import Faults

    env = resolve_environment("E2")
    faults = Faults(flips_per_step=1) if est.outliers else None
    res = simulate(env, robots=8, steps=60, seed=2, estimator=est, faults=faults)
    s = res.summary()
    assert s["containment"] == 1.0 and s["lost_robot_steps"] == 0


def test_no_history_option_reaches_the_team(tmp_path):
    from visloc.cli.main import main

    out = tmp_path / "run.json"
    assert main(["run", "--steps", "20", "--robots", "5", "--outliers", "1", "--no-history",
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["estimator"]["history"] is False
    team = Estimator(outliers=1, history=False).team(resolve_environment("E1"),
                                                     np.array([[[1.0, 2.0], [1.0, 2.0]]] * 3))
    assert team._shadow is None
