"""Fixed-lag smoothing: sound (truth inside every filtered and lagged box), and it propagates
information backward and forward through the motion model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visloc import builtin_environment, contains
from visloc.core.interval import isub
from visloc.estimate.config import Estimator
from visloc.estimate.smoothing import Window
from visloc.sim import Simulator, iterate


@pytest.mark.parametrize("name, n, window, errors", [
    ("E1", 3, 4, "uniform"), ("E2", 6, 8, "bounds"), ("E3", 4, 12, "uniform"),
    ("E3", 10, 5, "bounds")])
def test_filter_and_lagged_boxes_contain_the_truth(name, n, window, errors):
    env = builtin_environment(name)
    truth = {}
    team_boxes = []
    for f in iterate(env, robots=n, steps=80, seed=3, errors=errors,
                     estimator=Estimator(window=window)):
        truth[f.step] = f.truth
        team_boxes.append(f.boxes)
        assert contains(f.boxes, f.truth).all(), f"step {f.step}"
        assert not f.events


def test_lagged_estimate_is_inside_the_filter_estimate_and_contains_the_truth():
    env = builtin_environment("E3")
    sim = Simulator(env, robots=5, seed=2)
    team = Estimator(window=6).team(env, sim.initial_boxes())
    filt, truth = {}, {}
    for _ in range(60):
        m = sim.step()
        team.predict(m.distances, m.headings)
        team.update(sim.visibility())
        filt[team.step] = team.boxes
        truth[team.step] = sim.positions.copy()
    assert len(team.window.smoothed) == 60 - 6
    tighter = 0
    for step, boxes in team.window.smoothed:
        assert contains(boxes, truth[step]).all()
        assert np.all(boxes[..., 0] >= filt[step][..., 0]) and np.all(
            boxes[..., 1] <= filt[step][..., 1])
        tighter += np.any(boxes != filt[step])
    assert tighter > 0  # the window does add information


def test_backward_propagation_through_the_motion_model():
    """A box known tightly at step 2 tightens step 1 to x2 - Δ2 (outward-rounded)."""
    w = Window(3)
    wide = np.array([[[0.0, 10.0], [0.0, 10.0]]])
    delta = np.array([[[1.0, 1.1], [0.0, 0.1]]])
    keep = lambda boxes, readings: (boxes, True)  # noqa: E731 - no readings to re-apply
    w.push(1, wide, delta, None, keep)
    tight = np.array([[[5.0, 5.2], [5.0, 5.2]]])
    boxes, ok = w.push(2, tight, delta, None, keep)
    assert ok and np.array_equal(boxes, tight)
    expected = isub(tight, delta)  # [3.9, 4.2] x [4.9, 5.2]
    assert np.array_equal(w.steps[0].boxes, expected)


def test_inconsistent_window_is_reported_and_discarded():
    w = Window(2)
    delta = np.array([[[0.0, 0.1], [0.0, 0.1]]])
    keep = lambda boxes, readings: (boxes, True)  # noqa: E731
    w.push(1, np.array([[[0.0, 1.0], [0.0, 1.0]]]), delta, None, keep)
    far = np.array([[[5.0, 6.0], [5.0, 6.0]]])  # cannot follow from step 1 by Δ
    boxes, ok = w.push(2, far, delta, None, keep)
    assert not ok and np.array_equal(boxes, far)
    assert np.array_equal(w.steps[0].boxes, [[[0.0, 1.0], [0.0, 1.0]]])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(calls=st.lists(st.sampled_from(["predict", "update"]), min_size=1, max_size=30),
       n=st.integers(1, 4), window=st.integers(1, 4), seed=st.integers(0, 50),
       errors=st.sampled_from(["uniform", "bounds"]))
def test_any_sequence_of_predict_and_update_keeps_the_truth(calls, n, window, seed, errors):
    """Smoothing is sound whatever the order of the calls: a dropped frame (two predictions
    in a row), two updates in one step, an update before any prediction. (Before: the window
    took only the last prediction's displacement as the whole step's, and a second update as
    a new step of that displacement.)"""
    env = builtin_environment("E1")
    sim = Simulator(env, robots=n, seed=seed, errors=errors)
    team = Estimator(window=window).team(env, sim.initial_boxes(),
                                         distance_error=sim.distance_error,
                                         heading_error=sim.heading_error)
    for t, call in enumerate(calls):
        if call == "predict":
            m = sim.step()
            team.predict(m.distances, m.headings)
        else:
            team.update(sim.visibility())
        assert contains(team.boxes, sim.positions).all(), f"call {t} ({call})"
    assert not [e for e in team.events if e.cause == "window"]


@pytest.mark.parametrize("pattern", ["ppu", "puu"])
def test_dropped_frames_and_repeated_updates_with_one_robot_and_exact_odometry(pattern):
    """The issue's case: window 2, one robot, exact odometry; every other frame dropped
    (``ppu``: the truth missed its box by up to 27 cm) or every step updated twice
    (``puu``: by up to 1.16 m)."""
    env = builtin_environment("E1")
    sim = Simulator(env, robots=1, seed=0, distance_error=0.0, heading_error=0.0)
    team = Estimator(window=2).team(env, sim.initial_boxes(), distance_error=0.0,
                                    heading_error=0.0)
    for _ in range(40):
        for call in pattern:
            if call == "p":
                m = sim.step()
                team.predict(m.distances, m.headings)
            else:
                team.update(sim.visibility())
        assert contains(team.boxes, sim.positions).all(), f"step {team.step}"
    assert not team.events


def test_a_second_update_of_a_step_adds_its_readings_to_that_step():
    """``push(..., delta=None)``: no move since the last step, so it is the same step with
    one more set of readings: the window keeps one step, and re-contracts it with both."""
    w = Window(3)
    seen = []

    def record(boxes, readings):
        seen.append(readings)
        return boxes, True

    delta = np.array([[[1.0, 1.1], [0.0, 0.1]]])
    w.push(1, np.array([[[0.0, 10.0], [0.0, 10.0]]]), None, "a", record)
    w.push(2, np.array([[[1.0, 11.1], [0.0, 10.1]]]), delta, "b", record)
    tight = np.array([[[5.0, 5.2], [5.0, 5.2]]])
    seen.clear()
    boxes, ok = w.push(2, tight, None, "c", record)
    assert ok and np.array_equal(boxes, tight)
    assert [s.step for s in w.steps] == [1, 2] and w.steps[1].readings == ["b", "c"]
    assert w.steps[0].delta is None and np.array_equal(w.steps[0].boxes, isub(tight, delta))
    assert seen[:1] == ["a"]  # step 1 narrowed by x2 - Δ2, then its readings again
