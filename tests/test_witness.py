"""Witnesses (visloc.sim.witness): trajectories the data cannot tell from the truth, so every
sound box must contain them; a soundness test that runs along the boxes' boundaries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visloc.estimate.config import Estimator
from visloc.estimate.motion import MotionModel
from visloc.maps import builtin_environment
from visloc.sim import simulate
from visloc.sim.faults import Faults
from visloc.sim.witness import DIRECTIONS, Witnesses, pair_readings


def _run(env_name, n, steps, seed, q_witness, q_estimator, faults=None):
    env = builtin_environment(env_name)
    w = Witnesses(env, outliers=q_witness)
    positions = []
    r = simulate(env, robots=n, steps=steps, seed=seed, record=True,
                 estimator=Estimator(outliers=q_estimator), faults=faults,
                 callback=lambda f: (w(f), positions.append(w.positions.copy())))
    return w, r, np.array(positions)


@pytest.mark.parametrize("env_name, n, seed, q, faults", [
    ("E1", 6, 0, 0, None),
    ("E2", 6, 1, 0, Faults(miss_rate=0.3)),
    ("E3", 6, 2, 1, Faults(flips_per_step=1)),
    ("E1", 5, 3, 2, Faults(flips_per_step=2)),
])
def test_every_witness_stays_inside_the_boxes_of_the_estimator(env_name, n, seed, q, faults):
    """The default estimator tolerating q wrong readings, witnesses of worlds with at most q
    wrong pair readings per robot and step: none outside its robot's box, at any step; and
    they do leave the truth (more than 5 cm away at some step)."""
    w, r, pos = _run(env_name, n, 150, seed, q, q, faults)
    assert r.contained.all()
    assert w.outside == 0
    boxes = r.boxes[:, :, None]  # (K+1, n, 1, 2, 2)
    assert np.all((boxes[..., 0] <= pos) & (pos <= boxes[..., 1]))
    away = np.abs(pos - r.truth[:, :, None, :]).max()
    assert away > 0.05, away
    lower = np.array(w.widths)
    assert np.all(lower <= r.widths + 1e-12)  # the hull of truth and witnesses, in the box


def test_witnesses_of_one_wrong_reading_leave_the_boxes_of_the_exact_estimator():
    """The negative control: worlds with one wrong reading per robot are not what the
    default estimator (q = 0) assumes, and some of their witnesses fall outside its boxes,
    though the truth never does."""
    w, r, _ = _run("E1", 8, 200, 0, 1, 0)
    assert r.contained.all()
    assert w.outside > 0


def test_witnesses_catch_boxes_shrunk_by_one_percent_which_the_truth_does_not():
    """Why witnesses: an unsound estimator whose boxes are shrunk by 1 % about their centres
    after every update keeps every true position (150 steps, E1, 6 robots), but its boxes
    leave out witnesses; unshrunk, none."""
    from visloc.core.interval import contains
    from visloc.sim import Simulator

    env = builtin_environment("E1")
    counts = {}
    for shrink in (0.0, 0.01):
        sim = Simulator(env, robots=6, seed=0)
        team = Estimator().team(env, sim.initial_boxes())
        w = Witnesses(env)
        w.start(sim.positions, team.boxes)
        outside = lost = 0
        for _ in range(150):
            m = sim.step()
            vis = sim.visibility()
            team.predict(m.distances, m.headings)
            team.update(vis)
            b = team._boxes
            mid, half = b.mean(axis=-1, keepdims=True), (b[..., 1:] - b[..., :1]) / 2
            team._boxes = np.concatenate([mid - half * (1 - shrink),
                                          mid + half * (1 - shrink)], axis=-1)
            g = w.step(sim.positions, m.distances, m.headings, vis)
            box = team.boxes[:, None]
            outside += int((~np.all((box[..., 0] <= g) & (g <= box[..., 1]), -1)).sum())
            lost += int((~contains(team.boxes, sim.positions)).sum())
        counts[shrink] = (outside, lost)
    assert counts[0.0] == (0, 0)
    assert counts[0.01][1] == 0 and counts[0.01][0] > 0


def test_the_moves_are_inside_the_motion_model_and_its_interval_box():
    env = builtin_environment("E1")
    w = Witnesses(env, distance_error=0.01, heading_error=math.radians(1.0), grid=4)
    w.start(np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]))
    d = np.array([0.2, 0.0, 0.2 * 1.01])
    th = np.array([0.3, -2.0, math.pi])
    moves = w.moves(d, th)
    assert moves.shape == (3, 16, 2)
    length = np.hypot(moves[..., 0], moves[..., 1])
    ang = np.arctan2(moves[..., 1], moves[..., 0])
    diff = np.angle(np.exp(1j * (ang - th[:, None])))
    keep = d > 0
    assert np.all(length[keep] >= d[keep, None] / 1.01)
    assert np.all(length[keep] <= d[keep, None] / 0.99)
    assert np.all(np.abs(diff[keep]) <= math.radians(1.0))
    assert np.all(length[~keep] == 0)
    box = MotionModel(0.01, math.radians(1.0)).displacement(d, th)  # what the estimator adds
    assert np.all((box[:, None, :, 0] <= moves) & (moves <= box[:, None, :, 1]))


def test_pair_readings_as_the_estimator_applies_them():
    R = np.array([[1, 1, 0, -1],
                  [1, 1, 1, -1],
                  [-1, 0, 1, 1],
                  [-1, -1, 0, 1]])
    want = np.array([[-1, 1, 0, -1],
                     [1, -1, -1, -1],
                     [0, -1, -1, -1],
                     [-1, -1, -1, -1]])
    want[2, 3] = want[3, 2] = -1  # 1 against 0: the pair says nothing
    assert np.array_equal(pair_readings(R), want)
    B = np.array([[True, True, False], [True, True, True], [False, False, True]])
    assert np.array_equal(pair_readings(B), [[-1, 1, 0], [1, -1, -1], [0, -1, -1]])


def test_a_witness_with_no_consistent_move_starts_again_at_the_truth():
    """Readings no position near the start agrees with (every pair 'not seen' in an open
    corner, q = 0): every witness ends at once and starts again at the truth."""
    env = builtin_environment("E1")
    w = Witnesses(env)
    truth = np.array([[0.3, 0.3], [0.6, 0.3]])
    w.start(truth)
    readings = np.zeros((2, 2), dtype=np.int8)  # they see each other, yet report "not"
    got = w.step(truth, np.zeros(2), np.zeros(2), readings)
    assert np.array_equal(got, np.repeat(truth[:, None], len(DIRECTIONS), axis=1))
    assert np.all(w.restarts == 1)


def test_bad_input_is_named():
    env = builtin_environment("E1")
    with pytest.raises(ValueError, match="outliers"):
        Witnesses(env, outliers=-1)
    w = Witnesses(env)
    with pytest.raises(ValueError, match="start first"):
        w.step(np.zeros((2, 2)), np.zeros(2), np.zeros(2), np.ones((2, 2), bool))
    w.start(np.array([[1.0, 1.0], [2.0, 2.0]]))
    with pytest.raises(ValueError, match="readings"):
        w.step(np.array([[1.0, 1.0], [2.0, 2.0]]), np.zeros(2), np.zeros(2), np.ones((3, 3)))
    with pytest.raises(ValueError, match="distances"):
        w.step(np.array([[1.0, 1.0], [2.0, 2.0]]), [-0.1, 0.0], np.zeros(2),
               np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="boxes"):
        w.start(np.array([[1.0, 1.0]]), boxes=np.array([[[2.0, 3.0], [0.0, 2.0]]]))


def test_run_witnesses_in_the_summary(tmp_path, capsys):
    import json

    from visloc.cli import main

    out = tmp_path / "r.json"
    assert main(["run", "--env", "E2", "--robots", "5", "--steps", "40", "--seed", "2",
                 "--flips-per-step", "1", "--outliers", "1", "--witnesses", "--no-baseline",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["witnesses_outside"] == 0 and data["witness_steps"] == 41 * 5 * 4
    assert 0 < data["witness_avg_width_x_cm"] <= data["avg_width_x_cm"]
    assert 0 < data["witness_final_width_y_cm"] <= data["final_width_y_cm"]
    assert "0 of 820 witness-steps outside their boxes" in text


@pytest.mark.parametrize("extra, message", [
    (["--kidnap", "5"], "odometry within its bounds"),
    (["--odometry-fault", "0.1"], "odometry within its bounds"),
    (["--fov", "90"], "plain visibility sensor"),
    (["--no-visibility"], "needs visibility"),
])
def test_run_witnesses_refuses_what_they_do_not_model(extra, message, capsys):
    from visloc.cli import main

    assert main(["run", "--robots", "3", "--steps", "5", "--witnesses", *extra]) == 2
    assert message in capsys.readouterr().err
