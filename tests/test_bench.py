"""visloc bench: captured states are realistic, every method computes the same kind of
result on the same inputs, the records have the documented keys, bad options are named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from visloc import builtin_environment, contains, is_empty
from visloc.cli import main
from visloc.experiments.bench import (
    METHODS,
    bench_cell,
    capture_states,
    generated_environment,
    reference_iteration,
)


def test_captured_states_are_warmed_up_runs():
    env = builtin_environment("E3")
    states = capture_states(env, 6, count=3, warmup=20)
    assert len(states) == 3
    w0 = 1.0
    for s in states:
        assert s.boxes.shape == (6, 2, 2) and s.visibility.shape == (6, 6)
        assert not np.allclose(s.boxes[:, :, 1] - s.boxes[:, :, 0], w0)  # not the initial boxes


def test_reference_and_visloc_iterations_are_sound_and_comparable():
    env = builtin_environment("E1")
    s = capture_states(env, 4, count=1, warmup=10)[0]
    ref = reference_iteration(s, env)
    fix = METHODS["fixpoint"](s, env)
    pap = METHODS["paper"](s, env)
    for b in (ref, fix, pap):
        assert not is_empty(b).any()
    # the fixpoint is at least as tight as one sequential pass, up to rounding margins
    assert np.all(fix[:, :, 0] >= ref[:, :, 0] - 1e-6)
    assert np.all(fix[:, :, 1] <= ref[:, :, 1] + 1e-6)
    # the paper mode and the reference implement the same sequential pass
    np.testing.assert_allclose(pap, ref, atol=1e-6)


def test_bench_cell_record():
    env = builtin_environment("E3")
    r = bench_cell(env, 4, count=2, repeat=1, warmup=5, reference_count=1)
    for key in ("fixpoint_ms", "paper_mode_ms", "reference_ms", "ratio_reference_fixpoint",
                "fixpoint_peak_mib", "pairs", "inner", "outer"):
        assert key in r
    assert r["paper_2013_ms"] == 15 and r["pairs"] == 6
    assert r["fixpoint_ms"] > 0 and r["reference_ms"] > 0


def test_bench_cell_times_the_default_and_a_limited_sensor():
    """The default estimator (priors) and the same with a range and a field of view, each
    on states of its own run: the limited run's readings are ordered, both stay sound."""
    env = builtin_environment("E2")
    r = bench_cell(env, 6, methods=("default",), count=2, repeat=1, warmup=10,
                   limits={"max_range": 3.0, "fov": 90.0})
    assert r["default_ms"] > 0 and r["limited_ms"] > 0
    assert r["ratio_limited_default"] == r["limited_ms"] / r["default_ms"]
    assert r["limits"] == {"max_range": 3.0, "fov": 90.0}
    from visloc.core.conditions import SensorSpec
    from visloc.estimate.config import Estimator

    states = capture_states(env, 6, count=3, warmup=10,
                            estimator=Estimator(sensor=SensorSpec.from_limits(3.0, 90.0)))
    assert any(np.any(s.visibility != s.visibility.T) for s in states)
    assert all(not is_empty(METHODS["limited"](s, env)).any() for s in states)


def test_bench_cell_times_the_outlier_tolerant_estimator():
    """``outliers=q``: the default estimator tolerating q wrong readings, on states of its
    own run, the team continuing that run (its companion boxes kept): the first timed
    iteration gives the boxes the run had at the next state."""
    from visloc.estimate.config import Estimator

    env = builtin_environment("E3")
    r = bench_cell(env, 6, methods=("default",), count=2, repeat=1, warmup=10, outliers=1)
    assert r["default_ms"] > 0 and r["outliers_ms"] > 0 and r["outliers"] == 1
    assert r["ratio_outliers_default"] == r["outliers_ms"] / r["default_ms"]
    states = capture_states(env, 6, count=3, warmup=30, estimator=Estimator(outliers=1))
    first = states[0].team
    assert first is not None and all(s.team is None for s in states[1:])
    assert not np.array_equal(first._shadow, first.boxes)  # a companion with a history
    assert np.array_equal(METHODS["outliers"](states[0], env), states[1].boxes)
    assert np.array_equal(first.boxes, states[0].boxes)  # the capture is left as it was


def test_bench_cell_times_the_boxes_with_the_point_estimator():
    """``particles=P``: the default estimator and its point estimator in one timed
    iteration, continuing their own run: the first timed iteration gives the run's next boxes
    (the particles do not change them) and moves the captured particles' copy, never the
    capture; the point stays inside the boxes."""
    from visloc.estimate.config import Estimator
    from visloc.experiments.bench import TEAMS, TeamWithPoint

    env = builtin_environment("E3")
    r = bench_cell(env, 5, methods=("default",), count=2, repeat=1, warmup=10, particles=20)
    assert r["default_ms"] > 0 and r["point_ms"] > 0 and r["particles"] == 20
    assert r["ratio_point_default"] == r["point_ms"] / r["default_ms"]
    est = Estimator(point="particles", particles=20)
    states = capture_states(env, 5, count=3, warmup=15, estimator=est)
    plain = capture_states(env, 5, count=3, warmup=15, estimator=Estimator())
    for s, p in zip(states, plain, strict=True):
        assert np.array_equal(s.boxes, p.boxes)
    first = states[0].point
    assert first is not None and first.P == 20 and all(s.point is None for s in states[1:])
    before = first.X.copy()
    team = TEAMS["point"](states[0], env)
    assert isinstance(team, TeamWithPoint)
    team.predict(states[0].distances, states[0].headings)
    team.update(states[0].visibility)
    assert np.array_equal(team.boxes, states[1].boxes)
    assert np.array_equal(first.X, before) and not np.array_equal(team.point.X, before)
    assert contains(team.boxes, team.point.mean).all()


def test_cli_bench_point(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "--envs", "E1", "--robots", "3", "--states", "2", "--repeat", "1",
                 "--warmup", "3", "--no-reference", "--point", "particles",
                 "--particles", "10", "--clock", "cpu", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "boxes + point (10 particles):" in text and "for the boxes alone" in text
    assert "CPU time" in text
    (r,) = json.loads(out.read_text())
    assert r["clock"] == "cpu" and r["point_ms"] > 0 and r["particles"] == 10


def test_the_cpu_clock_counts_work_not_waiting(monkeypatch):
    """``clock="cpu"``: an iteration that sleeps costs (almost) nothing by the CPU clock and
    its whole sleep by the wall clock."""
    import time

    from visloc.experiments import bench

    env = builtin_environment("E1")
    states = capture_states(env, 3, count=3, warmup=2)
    real = bench._iterate

    def slow(team, state):
        time.sleep(0.02)
        return real(team, state)

    monkeypatch.setattr(bench, "_iterate", slow)
    wall = bench._pass("fixpoint", states, env, "wall")
    cpu = bench._pass("fixpoint", states, env, "cpu")
    assert min(wall) >= 0.02 and max(cpu) < 0.015


def test_generated_environment_counts_and_validity():
    env = generated_environment(100)
    assert len(env.outer) == 100 and len(env.inner) == 100
    # every inner segment inside an obstacle, every obstacle inside its outer square
    mids = env.inner.mean(axis=1)
    lo = np.array([p.min(axis=0) for p in env.obstacles])
    hi = np.array([p.max(axis=0) for p in env.obstacles])
    inside = ((mids[:, None] > lo[None]) & (mids[:, None] < hi[None])).all(-1).any(1)
    assert inside.all()
    outer_lo = env.outer.reshape(-1, 4, 2, 2).min(axis=(1, 2))
    assert np.all(outer_lo < lo)
    box = np.array([[0.0, env.bounds[2]], [0.0, env.bounds[3]]])
    assert contains(box, env.inner.reshape(-1, 2)).all()


def test_cli_bench_small(tmp_path, capsys):
    out = tmp_path / "b.json"
    code = main(["bench", "--envs", "E1", "--robots", "3", "--states", "2", "--repeat", "1",
                 "--warmup", "3", "--reference-states", "1", "--scaling",
                 "--scaling-robots", "3", "--scaling-segments", "40", "--json", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "fixpoint ms" in text and "scaling" in text
    recs = json.loads(out.read_text())
    assert len(recs) == 2 and recs[1]["scaling"] and recs[1]["outer"] == 40


@pytest.mark.parametrize("args, message", [
    (["--robots", "4,x"], "--robots"),
    (["--robots", "1"], "--robots"),
    (["--repeat", "0"], "--repeat"),
    (["--envs", "E9"], "E9"),
    (["--outliers", "0"], "--outliers"),
    (["--point", "particles", "--particles", "0"], "--particles"),
])
def test_cli_bench_bad_options(args, message, capsys):
    assert main(["bench", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
