"""The tracker (paper Algorithm 2) on a hand-made scene: containment, inconsistency, inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracle import crossing_matrix

from visloc import Team, contains, is_empty, width
from visloc.core.interval import boxes_around

# four square obstacles in a 10 m x 10 m room; true edges, inner (-5 cm), outer (+5 cm)
SQUARES = [(2.0, 2.0, 1.5), (6.0, 1.5, 2.0), (2.0, 6.5, 2.0), (6.5, 6.5, 1.2)]


def _square(x, y, s, m):
    p = np.array([[x - m, y - m], [x + s + m, y - m], [x + s + m, y + s + m], [x - m, y + s + m]])
    return np.stack([p, np.roll(p, -1, axis=0)], axis=1)


TRUE = np.concatenate([_square(*q, 0.0) for q in SQUARES])
INNER = np.concatenate([_square(*q, -0.05) for q in SQUARES])
OUTER = np.concatenate([_square(*q, 0.05) for q in SQUARES])


def _free(p, clearance=0.1):
    if not (0.2 <= p[0] <= 9.8 and 0.2 <= p[1] <= 9.8):
        return False
    return not any(x - clearance <= p[0] <= x + s + clearance
                   and y - clearance <= p[1] <= y + s + clearance for x, y, s in SQUARES)


def simulate(n, steps, mode, seed):
    """Random walk at 20 cm/step with sensor errors at their bounds (+-1 %, +-1 deg)."""
    rng = np.random.default_rng(seed)
    pos = []
    while len(pos) < n:
        p = rng.uniform(0.3, 9.7, 2)
        if _free(p):
            pos.append(p)
    pos = np.array(pos)
    heading = rng.uniform(0, 2 * math.pi, n)
    team = Team(boxes_around(pos, 0.5), INNER, OUTER, mode=mode)
    odometry_only = Team(boxes_around(pos, 0.5), INNER, OUTER)
    inside = [contains(team.boxes, pos)]
    widths = [width(team.boxes).mean(axis=0)]
    for _ in range(steps):
        new = pos.copy()
        for i in range(n):
            for _ in range(100):
                t = heading[i] + rng.normal(0, 0.4)
                q = pos[i] + 0.2 * np.array([math.cos(t), math.sin(t)])
                if _free(q):
                    heading[i], new[i] = t, q
                    break
        d = np.linalg.norm(new - pos, axis=1)
        eps = rng.choice([-0.01, 0.01], n)           # at the bound
        eta = np.radians(rng.choice([-1.0, 1.0], n))  # at the bound
        moved = d > 0
        true_heading = np.where(moved, np.arctan2(*(new - pos).T[::-1]), heading)
        pos = new
        vis = ~crossing_matrix(pos, pos, TRUE)
        np.fill_diagonal(vis, True)
        team.predict(d * (1 + eps), true_heading + eta)
        odometry_only.predict(d * (1 + eps), true_heading + eta)
        events = team.update(vis)
        assert events == [], events
        inside.append(contains(team.boxes, pos))
        widths.append(width(team.boxes).mean(axis=0))
    team.last_visibility = vis
    team.odometry_only = odometry_only
    return team, np.array(inside), np.array(widths)


@pytest.mark.parametrize("mode", ["fixpoint", "paper"])
@pytest.mark.parametrize("seed", [0, 1])
def test_true_position_always_inside_its_box(mode, seed):
    n, steps = (6, 60) if mode == "fixpoint" else (4, 30)
    team, inside, widths = simulate(n, steps, mode, seed)
    assert inside.all(), np.argwhere(~inside)
    assert team.inconsistencies == []
    assert np.all(width(team.boxes) <= width(team.odometry_only.boxes) + 1e-9)


def test_visibility_contracts_compared_with_odometry_only():
    team, inside, widths = simulate(8, 80, "fixpoint", 3)
    assert inside.all()
    assert width(team.boxes).mean() < 0.9 * width(team.odometry_only.boxes).mean()


def test_prediction_widths_follow_the_interval_motion_model():
    pos = np.array([[1.0, 1.0], [5.0, 5.0]])
    team = Team(boxes_around(pos, 0.5), INNER, OUTER)
    for _ in range(10):
        team.predict([0.2, 0.2], [0.0, math.pi / 2])
    w = width(team.boxes)
    # along the heading: d in [0.2/1.01, 0.2/0.99] times cos in [cos 1deg, 1]
    along = 10 * (0.2 / 0.99 - 0.2 / 1.01 * math.cos(math.radians(1)))
    across = 10 * 2 * 0.2 / 0.99 * math.sin(math.radians(1))
    assert w[0, 0] == pytest.approx(1.0 + along, abs=1e-9)
    assert w[0, 1] == pytest.approx(1.0 + across, abs=1e-9)
    assert w[1, 1] == pytest.approx(1.0 + along, abs=1e-9)
    assert w[1, 0] == pytest.approx(1.0 + across, abs=1e-9)
    assert w.min() > 1.0


def test_contradicting_readings_are_reported_and_boxes_stay_sound():
    # two robots in open space with no obstacle between them, reported "not seen"
    pos = np.array([[0.5, 5.0], [9.5, 5.0]])
    inner = INNER[:0]
    outer = _square(4.5, 0.5, 1.0, 0.05)  # a box nowhere near the line of sight
    for mode in ("fixpoint", "paper"):
        team = Team(boxes_around(pos, 0.5), inner, outer, mode=mode)
        team.predict([0.0, 0.0], [0.0, 0.0])
        predicted = team.boxes
        events = team.update(np.array([[True, False], [False, True]]))
        assert {e.robot for e in events} == {0, 1}
        assert all(e.step == 1 and e.pair == (0, 1) and not e.seen for e in events)
        assert "robot" in events[0].reason and "step 1" in events[0].reason
        assert np.array_equal(team.boxes, predicted)  # the predicted box is kept
        assert not is_empty(team.boxes).any()
        assert team.inconsistencies == events


def test_fixpoint_update_is_a_fixpoint():
    team, inside, _ = simulate(6, 20, "fixpoint", 5)
    assert team.sweeps < team.max_sweeps
    before = team.boxes
    team.update(team.last_visibility)  # the same readings again change nothing (beyond tol)
    assert np.abs(team.boxes - before).max() <= team.tol
    assert team.sweeps == 1


@pytest.mark.parametrize("kwargs, message", [
    (dict(boxes=np.zeros((3, 2))), "boxes"),
    (dict(boxes=np.array([[[1.0, 0.0], [0.0, 1.0]]])), "inverted or empty"),
    (dict(mode="greedy"), "mode"),
    (dict(distance_error=1.5), "distance_error"),
    (dict(heading_error=-0.1), "heading_error"),
])
def test_bad_construction_is_named(kwargs, message):
    args = dict(boxes=boxes_around(np.array([[1.0, 1.0]]), 0.5), inner=INNER, outer=OUTER)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        Team(**args)


def test_bad_step_inputs_are_named():
    team = Team(boxes_around(np.array([[1.0, 1.0], [8.0, 8.0]]), 0.5), INNER, OUTER)
    with pytest.raises(ValueError, match="distances"):
        team.predict([0.2], [0.0, 0.0])
    with pytest.raises(ValueError, match="headings"):
        team.predict([0.2, 0.2], [0.0, float("nan")])
    with pytest.raises(ValueError, match="distances"):
        team.predict([-0.2, 0.2], [0.0, 0.0])
    with pytest.raises(ValueError, match="visibility"):
        team.update(np.ones((3, 3), dtype=bool))
    with pytest.raises(ValueError, match="visibility"):
        team.update(np.full((2, 2), 2))


class _Never:
    """A condition that always holds (so it never explains a "not seen")."""

    def holds(self, b1, b2):
        return b1, b2

    def fails(self, b1, b2):
        from visloc.core.interval import empty_boxes

        return empty_boxes(len(b1)), empty_boxes(len(b2))


class _Maybe:
    """A condition that may fail anywhere (e.g. an unknown range limit)."""

    def holds(self, b1, b2):
        return b1, b2

    def fails(self, b1, b2):
        return b1, b2


def test_observation_model_combines_further_conditions():
    from visloc import Occlusion, VisibilityModel

    pos = np.array([[0.5, 5.0], [9.5, 5.0], [5.0, 9.5]])
    vis = np.array([[True, False, True], [False, True, True], [True, True, True]])
    base = Team(boxes_around(pos, 0.5), INNER, OUTER)
    never = Team(boxes_around(pos, 0.5), model=VisibilityModel([Occlusion(INNER, OUTER),
                                                                 _Never()]))
    maybe = Team(boxes_around(pos, 0.5), model=VisibilityModel([Occlusion(INNER, OUTER),
                                                                 _Maybe()]))
    for t in (base, never, maybe):
        t.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    ev_base, ev_never, ev_maybe = base.update(vis), never.update(vis), maybe.update(vis)
    # a condition that never fails changes nothing
    assert np.array_equal(never.boxes, base.boxes) and len(ev_never) == len(ev_base)
    # robots 0 and 1 are 9 m apart in the open: "not seen" contradicts occlusion alone ...
    assert {e.robot for e in ev_base} == {0, 1}
    # ... but not a model in which another reason (say, range) may explain it
    assert ev_maybe == [] and not is_empty(maybe.boxes).any()
