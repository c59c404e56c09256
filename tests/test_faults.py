"""Faults: q-relaxed update, missing and asymmetric readings, flags and recovery, fault
injection (simulator and CLI), fault metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visloc import Team, contains, is_empty, width
from visloc.cli import main
from visloc.cli.main import build_parser
from visloc.cli.options import faults_from_args
from visloc.core.compiled.sweeps import combine_latest
from visloc.core.interval import boxes_around, intersect
from visloc.estimate.config import Estimator
from visloc.estimate.relocalize import Paving
from visloc.estimate.robust import combine, relaxed_hull, relaxed_intersection
from visloc.estimate.update import _blame as blame_events
from visloc.maps import Environment, builtin_environment
from visloc.sim import iterate, simulate
from visloc.sim.faults import FaultInjector, Faults, Kidnap
from visloc.sim.metrics import kidnap_metrics
from visloc.sim.simulator import Simulator, true_visibility

ENVS = {name: builtin_environment(name) for name in ("E1", "E2", "E3")}


# ----------------------------------------------------------------------------- helpers

def _coverage_hull(boxes: np.ndarray, need: int) -> np.ndarray:
    """Oracle: per axis, the smallest / largest endpoint covered by ``need`` of the closed
    non-empty intervals (the extremes of a union of closed intervals are endpoints)."""
    live = boxes[~is_empty(boxes)] if len(boxes) else boxes
    if need <= 0:
        return np.array([[-np.inf, np.inf], [-np.inf, np.inf]])
    out = np.array([[np.inf, -np.inf], [np.inf, -np.inf]])
    for ax in range(2):
        lo, hi = live[:, ax, 0], live[:, ax, 1]
        pts = np.concatenate([lo, hi])
        cover = ((lo[None, :] <= pts[:, None]) & (pts[:, None] <= hi[None, :])).sum(axis=1)
        ok = pts[cover >= need]
        if len(ok) == 0:
            return np.array([[np.inf, -np.inf], [np.inf, -np.inf]])
        out[ax] = ok.min(), ok.max()
    return out


def _scene(env_name: str, n: int, seed: int):
    """Admissible true positions, boxes around them (random sizes and offsets) and the true
    visibility."""
    env = ENVS[env_name]
    sim = Simulator(env, robots=n, seed=seed)
    rng = np.random.default_rng(seed)
    truth = sim.positions
    lo = truth - rng.uniform(0.02, 1.2, (n, 2))
    hi = truth + rng.uniform(0.02, 1.2, (n, 2))
    boxes = np.stack([lo, hi], axis=2)
    return env, truth, boxes, true_visibility(truth, env.obstacle_edges)


def _flip_at_most(vis: np.ndarray, q: int, rng: np.random.Generator, tries: int = 40):
    """Flip random pairs (both directions) so that no robot is in more than ``q`` of them."""
    n = len(vis)
    vis = vis.copy()
    count = np.zeros(n, dtype=int)
    flipped = 0
    for _ in range(tries):
        i, j = rng.choice(n, 2, replace=False)
        if count[i] < q and count[j] < q:
            vis[i, j] = vis[j, i] = not vis[i, j]
            count[i] += 1
            count[j] += 1
            flipped += 1
    return vis, count, flipped


def _team(env, boxes, history: bool = True, **kw):
    est = Estimator(**kw)
    return Team(boxes, model=est.model(env), prior=est.prior(env), outliers=est.outliers,
                region=env.bounds, history=history)


# ----------------------------------------------------------------------------- q-relaxed

@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4), st.integers(0, 9), st.integers(0, 3), st.integers(0, 2**31 - 1))
def test_relaxed_intersection_equals_the_coverage_oracle(n, per, q, seed):
    rng = np.random.default_rng(seed)
    owner = rng.integers(0, n, n * per)
    lo = np.round(rng.uniform(0, 4, (len(owner), 2)), 1)  # ties on purpose
    hi = lo + np.round(rng.uniform(0, 3, (len(owner), 2)), 1)
    boxes = np.stack([lo, hi], axis=2)
    boxes[rng.random(len(owner)) < 0.15] = [[np.inf, -np.inf], [np.inf, -np.inf]]
    got = relaxed_intersection(boxes, owner, n, q)
    for r in range(n):
        mine = boxes[owner == r]
        want = _coverage_hull(mine, len(mine) - q)
        if is_empty(want):
            assert is_empty(got[r])
        else:
            assert np.array_equal(got[r], want), (r, got[r], want)
        if q == 0 and len(mine) and not is_empty(want):  # the plain intersection
            assert np.array_equal(got[r], np.stack([mine[:, :, 0].max(0),
                                                    mine[:, :, 1].min(0)], -1))


def _planar_hull(boxes: np.ndarray, need: int) -> np.ndarray:
    """Oracle: the hull of the grid points (every box endpoint x every box endpoint) covered
    by ``need`` of the closed non-empty boxes. The set covered ``need`` times is a union of
    intersections of boxes, whose corners are such grid points, so this is its hull."""
    if need <= 0:
        return np.array([[-np.inf, np.inf], [-np.inf, np.inf]])
    live = boxes[~is_empty(boxes)] if len(boxes) else boxes
    xs, ys = np.unique(live[:, 0, :]), np.unique(live[:, 1, :])
    X, Y = (g.ravel() for g in np.meshgrid(xs, ys, indexing="ij"))
    cover = ((live[None, :, 0, 0] <= X[:, None]) & (X[:, None] <= live[None, :, 0, 1])
             & (live[None, :, 1, 0] <= Y[:, None]) & (Y[:, None] <= live[None, :, 1, 1]))
    ok = cover.sum(axis=1) >= need
    if not ok.any():
        return np.array([[np.inf, -np.inf], [np.inf, -np.inf]])
    return np.array([[X[ok].min(), X[ok].max()], [Y[ok].min(), Y[ok].max()]])


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4), st.integers(0, 9), st.integers(0, 3), st.integers(0, 2**31 - 1))
def test_relaxed_hull_equals_the_planar_oracle(n, per, q, seed):
    """Exact hull of the points covered by all but q boxes (empty ones counted in N); inside
    the per-axis box of relaxed_intersection; the plain intersection for q = 0."""
    rng = np.random.default_rng(seed)
    owner = rng.integers(0, n, n * per)
    lo = np.round(rng.uniform(0, 4, (len(owner), 2)), 1)  # ties on purpose
    hi = lo + np.round(rng.uniform(0, 3, (len(owner), 2)), 1)
    boxes = np.stack([lo, hi], axis=2)
    boxes[rng.random(len(owner)) < 0.15] = [[np.inf, -np.inf], [np.inf, -np.inf]]
    got = relaxed_hull(boxes, owner, n, q)
    axis = relaxed_intersection(boxes, owner, n, q)
    for r in range(n):
        mine = boxes[owner == r]
        want = _planar_hull(mine, len(mine) - q)
        if is_empty(want):
            assert is_empty(got[r]), (r, got[r])
            continue
        assert np.array_equal(got[r], want), (r, got[r], want)
        assert np.all(axis[r, :, 0] <= got[r, :, 0]) and np.all(got[r, :, 1] <= axis[r, :, 1])
        if q == 0 and len(mine):  # the plain intersection
            assert np.array_equal(got[r], np.stack([mine[:, :, 0].max(0),
                                                    mine[:, :, 1].min(0)], -1))


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 12), st.integers(0, 3), st.integers(0, 2**31 - 1))
def test_relaxed_hull_keeps_a_point_missed_by_at_most_q_boxes(k, q, seed):
    """A point in all but at most q of the boxes is in the hull (soundness, directly)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1, 1, 2)
    lo = p[None, :] - rng.uniform(0, 1, (k, 2))
    hi = p[None, :] + rng.uniform(0, 1, (k, 2))
    boxes = np.stack([lo, hi], axis=2)
    miss = rng.choice(k, min(q, k), replace=False)
    shift = rng.uniform(1.5, 3, (len(miss), 2)) * rng.choice([-1, 1], (len(miss), 2))
    boxes[miss] += shift[:, :, None]  # these miss p (or come out empty below)
    boxes[miss[: len(miss) // 2]] = [[np.inf, -np.inf], [np.inf, -np.inf]]
    got = relaxed_hull(boxes, np.zeros(k, dtype=np.int64), 1, q)[0]
    assert np.all(got[:, 0] <= p) and np.all(p <= got[:, 1]), (got, p)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4), st.integers(0, 8), st.integers(0, 3), st.integers(0, 2**31 - 1))
def test_combine_is_the_hull_of_the_box_points_covered_by_all_but_q(n, per, q, seed):
    """One tolerant sweep's combination (``robust.combine``): the results clipped to the box,
    empty ones set aside, against the planar oracle on the clipped results; empty when the
    oracle with the empty ones counted is. Many results hold the whole box (they are left
    out of the hull, which must not change it)."""
    rng = np.random.default_rng(seed)
    box = np.stack([np.zeros((n, 2)), np.full((n, 2), 3.0)], axis=2)
    owner = rng.integers(0, n, n * per)
    lo = np.round(rng.uniform(-1, 3, (len(owner), 2)), 1)
    res = np.stack([lo, lo + np.round(rng.uniform(0, 3, (len(owner), 2)), 1)], axis=2)
    res[rng.random(len(owner)) < 0.4] = [[-1.0, 5.0], [-1.0, 5.0]]  # hold the whole box
    res[rng.random(len(owner)) < 0.1] = [[np.inf, -np.inf], [np.inf, -np.inf]]
    got = combine(box, res, owner, q)
    for r in range(n):
        mine = intersect(res[owner == r], box[r])
        live = mine[~is_empty(mine)]
        want = _planar_hull(live, len(live) - q) if len(live) > q else box[r]
        if is_empty(_planar_hull(mine, len(mine) - q)) and len(mine) > q:
            want = np.array([[np.inf, -np.inf], [np.inf, -np.inf]])
        assert np.array_equal(got[r], want) or (is_empty(got[r]) and is_empty(want)), r


@settings(max_examples=150, deadline=None)
@given(st.integers(2, 7), st.integers(0, 2**31 - 1))
def test_the_compiled_companion_step_is_the_numpy_one(n, seed):
    """The history detector's step (``core.compiled.sweeps.combine_latest``, q of 0, 1 or 2 per
    robot) gives the floats of ``robust.combine`` from the start boxes (companion ∩ box,
    the box where that is empty or the robot is skipped), and the pair ``update._blame``
    names for every emptied robot."""
    rng = np.random.default_rng(seed)
    I, J = np.triu_indices(n, 1)
    I, J = I.astype(np.int64), J.astype(np.int64)
    B = np.stack([rng.uniform(0, 2, (n, 2)), rng.uniform(3, 5, (n, 2))], axis=2)
    shadow = B + rng.uniform(-2, 2, (n, 1, 1))
    skip = rng.random(n) < 0.2
    q = rng.integers(0, 3, n)

    def results():
        lo = np.round(rng.uniform(-1, 4, (len(I), 2)), 1)  # some hold the whole box
        out = np.stack([lo, lo + np.round(rng.uniform(0.5, 6, (len(I), 2)), 1)], axis=2)
        out[rng.random(len(I)) < 0.1] = [[np.inf, -np.inf], [np.inf, -np.inf]]
        return out
    C1, C2 = results(), results()
    got, blame = combine_latest(shadow, B, skip, I, J, C1, C2, q)
    S = intersect(shadow, B)
    S[is_empty(S) | skip] = B[is_empty(S) | skip]
    k = np.flatnonzero(~skip[I] & ~skip[J])
    owner = np.concatenate([I[k], J[k]])
    res = np.concatenate([C1[k], C2[k]])
    want = combine(S, res, owner, q)
    assert np.array_equal(got, want)
    struck = np.flatnonzero(is_empty(want) & ~skip)
    assert np.array_equal(np.flatnonzero(blame >= 0), struck)
    events = blame_events(0, struck, owner, np.concatenate([k, k]), intersect(res, S[owner]),
                          I, J, np.ones(len(I), bool), np.zeros(n, bool))
    assert [e.pair for e in events] == [(int(I[b]), int(J[b])) for b in blame[struck]]


@pytest.mark.parametrize("fn", [relaxed_hull, relaxed_intersection])
@pytest.mark.parametrize("q", [-1, np.array([1, -2]), 1.5, np.array([0.5, 1.0]), "1"])
def test_relaxed_combinations_refuse_a_q_that_is_not_a_count(fn, q):
    """q is a number of wrong readings: a negative one (which asked for more coverage than
    there are boxes, and emptied every box), a fraction or a string is refused."""
    boxes = np.array([[[0.0, 1.0], [0.0, 1.0]]] * 4)
    owner = np.array([0, 0, 1, 1])
    with pytest.raises(ValueError, match=r"^q: expected an integer >= 0"):
        fn(boxes, owner, 2, q)
    assert np.array_equal(fn(boxes, owner, 2, np.array([0, 1]))[0], boxes[0])


def test_relaxed_hull_is_tighter_than_per_axis():
    """Three boxes, q = 1: per axis, x in [0, 1] is covered twice (A, C) and y in [2, 3]
    (B, C), but no two boxes meet: the per-axis box is C, the exact hull is empty."""
    boxes = np.array([[[0.0, 1.0], [0.0, 1.0]],   # A
                      [[2.0, 3.0], [2.0, 3.0]],   # B
                      [[0.0, 1.0], [2.0, 3.0]]])  # C
    owner = np.zeros(3, dtype=np.int64)
    assert np.array_equal(relaxed_intersection(boxes, owner, 1, 1)[0], [[0.0, 1.0], [2.0, 3.0]])
    assert is_empty(relaxed_hull(boxes, owner, 1, 1)[0])
    boxes[2] = [[0.0, 1.0], [1.0, 3.0]]  # C now meets A on the segment y = 1
    assert np.array_equal(relaxed_intersection(boxes, owner, 1, 1)[0], [[0.0, 1.0], [1.0, 3.0]])
    assert np.array_equal(relaxed_hull(boxes, owner, 1, 1)[0], [[0.0, 1.0], [1.0, 1.0]])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["E1", "E2", "E3"]), st.integers(3, 9), st.integers(1, 3),
       st.integers(0, 10**6))
def test_q_relaxed_update_never_loses_a_true_position(env_name, n, q, seed):
    """At most q wrong readings per robot: every truth stays in its box, nothing empties
    (the history detector, tolerating q - 1, may suspect a robot: that is its job)."""
    env, truth, boxes, vis = _scene(env_name, n, seed)
    rng = np.random.default_rng(seed + 1)
    wrong, count, _ = _flip_at_most(vis, q, rng)
    missing = rng.random((n, n)) < 0.1
    readings = np.where(missing, -1, wrong.astype(np.int8))
    assert count.max() <= q
    team = _team(env, boxes, outliers=q)
    events = team.update(readings)
    assert contains(team.boxes, truth).all(), np.flatnonzero(~contains(team.boxes, truth))
    assert [e for e in events if e.kind == "inconsistent" and e.cause != "history"] == []
    assert not any(e.kind == "reinitialised" for e in events)
    quiet = _team(env, boxes, outliers=q, history=False)
    assert quiet.update(readings) == [] and not quiet.flagged.any()
    assert np.array_equal(quiet.boxes, team.boxes)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["E1", "E2", "E3"]), st.integers(3, 9), st.integers(1, 3),
       st.integers(0, 10**6))
def test_the_history_detector_is_quiet_below_q(env_name, n, q, seed):
    """At most q - 1 wrong readings per robot, over three steps: no robot is suspected, no
    truth is lost (the companion boxes tolerate q - 1 wrong readings per step)."""
    env, truth, boxes, vis = _scene(env_name, n, seed)
    rng = np.random.default_rng(seed + 2)
    team = _team(env, boxes, outliers=q)
    for _ in range(3):
        wrong, count, _ = _flip_at_most(vis, q - 1, rng)
        assert count.max() <= q - 1
        team.predict(np.zeros(n), np.zeros(n))
        assert team.update(wrong) == []
        assert not team.flagged.any() and contains(team.boxes, truth).all()


def test_one_wrong_reading_loses_a_truth_at_q0_but_not_at_q1():
    """The negative control of the property above: found by a fixed search, not tuned."""
    lost0 = kept1 = 0
    for seed in range(40):
        env, truth, boxes, vis = _scene("E3", 6, seed)
        wrong, _, flipped = _flip_at_most(vis, 1, np.random.default_rng(seed + 1))
        assert flipped >= 1
        t0, t1 = _team(env, boxes, outliers=0), _team(env, boxes, outliers=1)
        t0.update(wrong)
        t1.update(wrong)
        # a flagged robot's box is re-initialised (it contains its truth again), so look at
        # the truths lost silently at q = 0
        lost0 += int(np.any(~contains(t0.boxes, truth) & ~t0.flagged))
        kept1 += int(contains(t1.boxes, truth).all())
    assert lost0 >= 1
    assert kept1 == 40


def test_relaxed_boxes_contain_the_plain_ones_on_clean_readings():
    env, truth, boxes, vis = _scene("E2", 8, 3)
    t0, t1, t2 = (_team(env, boxes, outliers=q) for q in (0, 1, 2))
    for t in (t0, t1, t2):
        t.update(vis)
        assert contains(t.boxes, truth).all() and t.events == []
    for a, b in ((t0, t1), (t1, t2)):
        assert np.all(b.boxes[:, :, 0] <= a.boxes[:, :, 0])
        assert np.all(a.boxes[:, :, 1] <= b.boxes[:, :, 1])


def test_outliers_is_checked():
    with pytest.raises(ValueError, match="outliers"):
        Team(boxes_around(np.zeros((2, 2)), 0.5), ENVS["E1"].inner, ENVS["E1"].outer,
             outliers=-1)
    with pytest.raises(ValueError, match="outliers"):
        Team(boxes_around(np.zeros((2, 2)), 0.5), ENVS["E1"].inner, ENVS["E1"].outer,
             outliers=1, mode="paper")
    with pytest.raises(ValueError, match="outliers"):
        Estimator(mode="paper", outliers=1)


# ----------------------------------------------------------------------------- readings

def test_missing_readings_conclude_nothing():
    env, truth, boxes, vis = _scene("E3", 6, 11)
    t = _team(env, boxes)
    t.update(np.full((6, 6), -1))
    assert t.events == []
    prior_only = Estimator().prior(env).contract(boxes)
    assert np.array_equal(t.boxes, boxes) or np.array_equal(t.boxes, prior_only)
    # one direction missing: the pair is applied with the other reading
    half = vis.astype(np.int8)
    half[np.tril_indices(6, -1)] = -1
    a, b = _team(env, boxes), _team(env, boxes)
    a.update(vis)
    b.update(half)
    assert np.array_equal(a.boxes, b.boxes)


def test_an_asymmetric_pair_is_set_aside_and_reported():
    env, truth, boxes, vis = _scene("E3", 6, 5)
    bad = vis.astype(np.int8)
    bad[0, 1] = 1 - bad[0, 1]  # 0 about 1 wrong, 1 about 0 right
    a = _team(env, boxes)
    events = a.update(bad)
    assert [(e.kind, e.robot, e.pair, e.seen) for e in events] == [
        ("asymmetric", 0, (0, 1), bool(bad[0, 1]))]
    assert "one reading is wrong" in events[0].reason
    without = vis.astype(np.int8)
    without[0, 1] = without[1, 0] = -1
    b = _team(env, boxes)
    b.update(without)
    assert np.array_equal(a.boxes, b.boxes)
    assert contains(a.boxes, truth).all()


# ----------------------------------------------------------------------------- events

def test_inconsistency_flags_and_reinitialises_then_clears():
    # two robots 9 m apart in the open, reported "not seen": nothing can hide them
    sq = np.array([[4.5, 0.5], [5.5, 0.5], [5.5, 1.5], [4.5, 1.5]])
    outer = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)
    env = Environment("open", np.array([0.0, 0.0, 10.0, 10.0]), (sq,), outer[:0], outer)
    pos = np.array([[0.5, 5.0], [9.5, 5.0]])
    team = Team(boxes_around(pos, 0.5), model=Estimator().model(env), region=env.bounds,
                clear_after=3)
    assert team.inconsistencies is team.events
    team.predict([0.0, 0.0], [0.0, 0.0])
    events = team.update(np.eye(2, dtype=bool))
    assert [(e.step, e.robot, e.kind) for e in events] == [
        (1, 0, "inconsistent"), (1, 1, "inconsistent"),
        (1, 0, "reinitialised"), (1, 1, "reinitialised")]
    assert events[0].pair == (0, 1) and not events[0].seen
    assert "became empty" in events[0].reason and "flagged" in events[0].reason
    assert team.flagged.tolist() == [True, True]
    assert np.array_equal(team.global_box, [[0.0, 10.0], [0.0, 10.0]])
    assert contains(team.boxes, pos).all()
    # consistent readings: "seen" (nothing blocks them): cleared after clear_after steps
    kinds = []
    for _ in range(3):
        team.predict([0.0, 0.0], [0.0, 0.0])
        kinds.append([(e.robot, e.kind) for e in team.update(np.ones((2, 2), dtype=bool))])
    assert kinds == [[], [], [(0, "cleared"), (1, "cleared")]]
    assert not team.flagged.any()
    assert [e.kind for e in team.events].count("reinitialised") == 2


def test_the_readings_that_flagged_a_robot_are_not_applied_to_it():
    """A robot flagged for too many wrong readings: its box is the global one, whatever
    those readings said (they are the suspects of that step)."""
    flagged = 0
    for seed in range(12):
        env, truth, _, vis = _scene("E3", 9, seed)
        boxes = boxes_around(truth, 0.05)  # tight boxes: wrong readings contradict them
        wrong = vis.copy()
        wrong[0, 1:] = wrong[1:, 0] = ~vis[0, 1:]  # all of robot 0's readings wrong
        team = _team(env, boxes, outliers=1)
        team.update(wrong)
        if team.flagged[0]:
            flagged += 1
            assert np.array_equal(team.boxes[0], team.global_box)
        assert contains(team.boxes[team.flagged], truth[team.flagged]).all()
    assert flagged >= 1


def test_without_a_region_a_flagged_robot_keeps_its_predicted_box():
    sq = np.array([[4.5, 0.5], [5.5, 0.5], [5.5, 1.5], [4.5, 1.5]])
    outer = np.stack([sq, np.roll(sq, -1, axis=0)], axis=1)
    pos = np.array([[0.5, 5.0], [9.5, 5.0]])
    team = Team(boxes_around(pos, 0.5), outer[:0], outer)
    assert team.global_box is None
    team.predict([0.0, 0.0], [0.0, 0.0])
    predicted = team.boxes
    events = team.update(np.eye(2, dtype=bool))
    assert [e.kind for e in events] == ["inconsistent", "inconsistent"]
    assert np.array_equal(team.boxes, predicted) and team.flagged.all()


def test_a_flagged_robot_contracts_no_trusted_box():
    env, truth, boxes, vis = _scene("E2", 6, 8)
    a, b = _team(env, boxes), _team(env, boxes)
    a._flag([0])  # robot 0 flagged: its readings must not change the others
    assert a.flagged.tolist() == [True] + [False] * 5
    zero = np.zeros(6)
    a.predict(zero, zero)  # from the next step on, its readings contract its own box
    a.update(vis)
    only = vis.astype(np.int8)
    only[0, :] = only[:, 0] = -1
    only[0, 0] = 1
    b.predict(zero, zero)
    b.update(only)
    assert np.array_equal(a.boxes[1:], b.boxes[1:])
    # ... while its own position is narrowed down from theirs (on its paving)
    cells = a._pavings[0].cells
    assert np.prod(width(cells), axis=1).sum() < 0.8 * 100.0
    assert contains(cells, truth[0]).any()


# ----------------------------------------------------------------------------- paving

@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["E1", "E3"]), st.integers(3, 8), st.integers(0, 2),
       st.integers(0, 10**6))
def test_paving_keeps_the_truth(env_name, n, q, seed):
    env, truth, boxes, vis = _scene(env_name, n, seed)
    wrong, _, _ = _flip_at_most(vis, q, np.random.default_rng(seed + 2))
    model = Estimator().model(env)
    pav = Paving(np.array([[0.0, 10.0], [0.0, 10.0]]), cells=16, budget=400)
    box = np.array([[0.0, 10.0], [0.0, 10.0]])
    for _ in range(2):
        h = pav.update(box, boxes[1:], wrong[0, 1:], model, q)
        assert contains(pav.cells, truth[0]).any()
        assert contains(h, truth[0])
        box = h
    pav.predict(np.array([[0.0, 0.1], [-0.05, 0.0]]))
    assert contains(pav.cells, truth[0] + [0.05, -0.02]).any()


# ----------------------------------------------------------------------------- injection

def _faults(*argv: str) -> Faults | None:
    args = build_parser().parse_args(["run", *argv])
    return faults_from_args(args)


def _frames(faults, env="E3", robots=6, steps=40, seed=1):
    return list(iterate(ENVS[env], robots=robots, steps=steps, seed=seed, faults=faults))


def _wrong_pairs(f) -> int:
    i, j = np.triu_indices(len(f.truth), 1)
    r = np.asarray(f.readings).astype(np.int8)
    v = f.visibility.astype(np.int8)
    both_wrong = (r[i, j] == 1 - v[i, j]) & (r[j, i] == 1 - v[j, i])
    return int(both_wrong.sum())


def test_flip_rate_flips_pairs_both_ways():
    frames = _frames(_faults("--flip-rate", "0.1"), robots=8, steps=60)
    flips = sum(_wrong_pairs(f) for f in frames[1:])
    assert frames[-1].faults["flipped_pairs"] == flips
    assert 0.05 * 28 * 60 < flips < 0.15 * 28 * 60
    for f in frames[1:]:  # wrong in both directions: never asymmetric
        r = np.asarray(f.readings)
        assert np.array_equal(r, r.T)


def test_flips_per_step_flips_exactly_k_pairs():
    frames = _frames(_faults("--flips-per-step", "3"))
    assert [_wrong_pairs(f) for f in frames[1:]] == [3] * 40
    assert frames[-1].faults["flipped_pairs"] == 120


def test_miss_rate_removes_readings():
    frames = _frames(_faults("--miss-rate", "0.3"), robots=8, steps=50)
    off = ~np.eye(8, dtype=bool)
    missing = sum(int((np.asarray(f.readings)[off] == -1).sum()) for f in frames[1:])
    assert frames[-1].faults["missing_readings"] == missing
    assert 0.25 * 56 * 50 < missing < 0.35 * 56 * 50
    for f in frames[1:]:  # present readings are true
        r = np.asarray(f.readings)
        assert np.array_equal(r[r >= 0], f.visibility.astype(np.int8)[r >= 0])


def test_odometry_fault_puts_distances_beyond_the_bound():
    frames = _frames(_faults("--odometry-fault", "0.05:0.2"), robots=8, steps=50)
    beyond = 0
    for f in frames[1:]:
        m = f.measurement
        d, dm = m.true_distances, m.distances
        err = np.abs(dm - d)
        bad = err > 0.01 * d + 1e-12
        beyond += int(bad.sum())
        assert np.allclose(err[bad], 0.01 * d[bad] + 0.05)
        assert np.all(dm >= 0)
    assert frames[-1].faults["odometry_faults"] == beyond
    assert 0.1 * 400 < beyond < 0.3 * 400


def test_kidnap_moves_the_robot_unknown_to_odometry():
    frames = _frames(_faults("--kidnap", "10:2:1.5"), steps=20)
    clean = _frames(None, steps=20)
    jump = frames[10].truth - frames[9].truth
    step = clean[10].truth - clean[9].truth
    assert np.isclose(np.linalg.norm(jump[2] - step[2]), 1.5)
    assert np.array_equal(np.delete(jump, 2, axis=0), np.delete(step, 2, axis=0))
    assert frames[10].measurement.distances[2] == clean[10].measurement.distances[2]
    assert frames[-1].faults["kidnaps"] == 1
    assert np.array_equal(frames[9].truth, clean[9].truth)
    env = ENVS["E3"]
    sim = Simulator(env, robots=1)
    assert sim.admissible(frames[-1].truth).all()


def test_faults_leave_the_truth_as_it_is():
    a = _frames(_faults("--flip-rate", "0.2", "--miss-rate", "0.2"), steps=25)
    b = _frames(None, steps=25)
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(fa.truth, fb.truth)
        assert np.array_equal(fa.visibility, fb.visibility)


@pytest.mark.parametrize("argv, message", [
    (["--flip-rate", "1.5"], "--flip-rate"),
    (["--miss-rate", "x"], "--miss-rate"),
    (["--flips-per-step", "-1"], "--flips-per-step"),
    (["--kidnap", "0"], "--kidnap 0: expected a step >= 1"),
    (["--kidnap", "5:a"], "--kidnap 5:a"),
    (["--kidnap", "5:7", "--robots", "4", "--steps", "6"], "kidnap: robot 7 does not exist"),
    (["--odometry-fault", "-0.1"], "--odometry-fault -0.1"),
    (["--flips-per-step", "9", "--robots", "4"], "more than the 6 pairs"),
    (["--outliers", "1", "--mode", "paper"], "outliers"),
])
def test_bad_fault_options_are_one_line_errors(argv, message, capsys):
    try:
        code = main(["run", "--steps", "2", *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# ----------------------------------------------------------------------------- runs

@pytest.mark.parametrize("env_name", ["E1", "E2", "E3"])
def test_one_wrong_pair_per_step_is_tolerated_with_outliers_1(env_name):
    """--flips-per-step 1 --outliers 1: a guarantee (each robot has at most 1 wrong)."""
    suspected = 0
    for seed in (0, 1):
        r = simulate(ENVS[env_name], robots=6, steps=60, seed=seed, record=False,
                     estimator=Estimator(outliers=1), faults=Faults(flips_per_step=1))
        s = r.summary()
        assert s["containment"] == 1.0 and s["lost_robot_steps"] == 0
        assert s["faults"]["counts"]["flipped_pairs"] == 60
        # the history detector's suspects are counted apart: their boxes were kept
        history = sum(e.kind == "inconsistent" and e.cause == "history" for e in r.events)
        assert s["suspected"] == history
        assert s["empty_boxes"] + history == s["events"]["inconsistent"]
        suspected += history
    assert suspected > 0  # the detector fired: the split was tested


@pytest.mark.parametrize("env_name", ["E1", "E3"])
def test_missing_readings_keep_the_guarantee(env_name):
    r = simulate(ENVS[env_name], robots=6, steps=60, seed=2, record=False,
                 faults=Faults(miss_rate=0.3))
    assert r.summary()["containment"] == 1.0 and r.summary()["events"]["inconsistent"] == 0


def _small_map() -> Environment:
    """A 6 m x 6 m room with four square blocks (outer +5 cm, inner -5 cm)."""
    def square(x, y, s, m):
        p = np.array([[x - m, y - m], [x + s + m, y - m], [x + s + m, y + s + m],
                      [x - m, y + s + m]])
        return p, np.stack([p, np.roll(p, -1, axis=0)], axis=1)
    blocks = [(1.0, 1.0, 1.0), (3.8, 1.2, 1.0), (1.2, 3.8, 1.0), (3.6, 3.6, 1.2)]
    return Environment("small", np.array([0.0, 0.0, 6.0, 6.0]),
                       tuple(square(*b, 0.0)[0] for b in blocks),
                       np.concatenate([square(*b, -0.05)[1] for b in blocks]),
                       np.concatenate([square(*b, 0.05)[1] for b in blocks]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_kidnapped_robot_is_flagged_and_relocalizes(seed):
    """Default estimator (q = 0): flagged within 20 steps, re-localized within 150; the
    others may only lose their truth before the flag (they trust every reading until then)."""
    r = simulate(_small_map(), robots=8, steps=220, seed=seed, record=False,
                 faults=Faults(kidnap=Kidnap(60, 0, 1.5)))
    s = r.summary()
    assert s["faults"]["counts"]["kidnaps"] == 1
    assert s["steps_to_flag"] is not None and s["steps_to_flag"] <= 20
    assert s["steps_to_relocalize"] is not None and s["steps_to_relocalize"] <= 150
    assert s["events"]["reinitialised"] >= 1 and s["events"]["cleared"] >= 1
    assert r.contained[:60].all()
    assert r.contained[60 + s["steps_to_flag"]:].all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_outliers_1_a_kidnapped_robot_harms_no_one(seed):
    """q = 1: the kidnapped robot's wrong box is one wrong partner for each team-mate."""
    r = simulate(_small_map(), robots=8, steps=220, seed=seed, record=False,
                 estimator=Estimator(outliers=1), faults=Faults(kidnap=Kidnap(60, 0, 1.5)))
    s = r.summary()
    assert s["kidnap_others_lost_robot_steps"] == 0
    assert s["steps_to_flag"] is not None and s["steps_to_flag"] <= 20
    assert s["steps_to_contain"] is not None and s["steps_to_contain"] <= 150
    assert s["steps_to_relocalize"] is not None and s["steps_to_relocalize"] <= 150


def test_a_rebuilt_robot_is_trusted_again_however_wide():
    """The issue's case (E3, 8 robots, seed 3, q = 1, kidnapped 2 m at step 300): flagged at
    once, re-initialised, then trusted again once consistent for 10 steps, though its box,
    rebuilt from the whole map, is still wider than its team-mates' (before: never cleared
    in the 300 steps left, as its box never got as narrow as every trusted robot's)."""
    r = simulate(ENVS["E3"], robots=8, steps=600, seed=3, record=False,
                 estimator=Estimator(outliers=1), faults=Faults(kidnap=Kidnap(300, 0, 2.0)))
    s = r.summary()
    assert s["steps_to_flag"] == 0 and s["kidnap_others_lost_robot_steps"] == 0
    assert s["steps_to_relocalize"] is not None and s["steps_to_relocalize"] <= 150
    cleared = [e for e in r.events if e.kind == "cleared" and e.robot == 0]
    reset = [e.step for e in r.events if e.kind == "reinitialised" and e.robot == 0]
    assert reset and cleared[-1].step == reset[-1] + 10
    assert np.any(r.widths[cleared[-1].step, 0] > np.delete(r.widths[cleared[-1].step], 0,
                                                            axis=0).max(axis=0))


def _kidnap_run(env, n: int, seed: int, steps: int, kidnap: Kidnap, **team):
    """``simulate``'s loop with a Team built here (to pass Team options): returns the
    contained and flagged ``(steps + 1, n)`` arrays and the events."""
    sim = Simulator(env, robots=n, seed=seed)
    est = Estimator(outliers=team.pop("outliers", 0))
    t = Team(sim.initial_boxes(), model=est.model(env), prior=est.prior(env),
             outliers=est.outliers, region=env.bounds, distance_error=sim.distance_error,
             heading_error=sim.heading_error, **team)
    inject = FaultInjector(Faults(kidnap=kidnap), sim, seed)
    contained = [contains(t.boxes, sim.positions)]
    flagged = [t.flagged]
    for k in range(1, steps + 1):
        m = sim.step()
        inject.move(k)
        t.predict(m.distances, m.headings)
        t.update(inject.readings(sim.visibility()))
        contained.append(contains(t.boxes, sim.positions))
        flagged.append(t.flagged)
    return np.array(contained), np.array(flagged), t.events


def test_the_history_detector_flags_a_kidnap_the_fixpoint_misses():
    """E1, 8 robots, seed 0, q = 1: the kidnapped robot's box stays consistent with every
    step's readings for 38 steps; its companion box (tolerating q - 1 = 0 wrong readings
    since the kidnap) empties after 13: it is suspected then, its box is kept (and contains
    it again once re-initialised, when the box itself empties)."""
    kid = Kidnap(300, 0, 2.0)
    got = {h: _kidnap_run(ENVS["E1"], 8, 0, 345, kid, outliers=1, history=h)
           for h in (False, True)}
    assert kidnap_metrics(*got[False][:2], 300, 0)["steps_to_flag"] == 38
    m = kidnap_metrics(*got[True][:2], 300, 0)
    assert m["steps_to_flag"] == 13 and m["kidnap_others_lost_robot_steps"] == 0
    assert m["steps_to_contain"] == 38
    assert kidnap_metrics(*got[False][:2], 300, 0)["steps_to_contain"] == 38
    first = [e for e in got[True][2] if e.kind == "inconsistent"][0]
    assert (first.step, first.robot, first.cause) == (313, 0, "history")


@pytest.mark.parametrize("env_name, n, seed", [("E1", 8, 1), ("E3", 16, 2)])
def test_the_history_detector_never_fires_on_clean_readings(env_name, n, seed):
    """With no wrong reading the companion boxes hold the truths: no event at all."""
    r = simulate(ENVS[env_name], robots=n, steps=200, seed=seed, record=False,
                 estimator=Estimator(outliers=1))
    assert r.events == [] and r.contained.all()


def test_kidnap_metrics_exact():
    contained = np.ones((10, 3), dtype=bool)
    flagged = np.zeros((10, 3), dtype=bool)
    contained[4:6, 1] = False      # robot 1 lost at 4-5 ...
    flagged[6:8, 1] = True         # ... flagged at 6-7, trusted again from 8
    contained[5, 2] = False        # another robot lost once
    m = kidnap_metrics(contained, flagged, 3, 1)
    assert m == {"steps_to_flag": 3, "steps_to_contain": 3, "steps_to_relocalize": 5,
                 "kidnap_others_lost_robot_steps": 1}
    contained[-1, 1] = False
    assert kidnap_metrics(contained, flagged, 3, 1)["steps_to_relocalize"] is None


def test_run_json_has_the_fault_metrics(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--env", "E3", "--robots", "5", "--steps", "30", "--seed", "1",
                 "--flips-per-step", "1", "--outliers", "1", "--kidnap", "15:1:1",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    for key in ("containment", "lost_robot_steps", "unflagged_lost_robot_steps", "events",
                "steps_to_flag", "steps_to_contain", "steps_to_relocalize", "faults"):
        assert key in data
    assert data["estimator"]["outliers"] == 1
    assert data["faults"]["flips_per_step"] == 1 and data["faults"]["kidnap"]["robot"] == 1
    assert data["faults"]["counts"]["flipped_pairs"] == 30
    assert set(data["events"]) >= {"inconsistent", "asymmetric", "reinitialised", "cleared"}
    assert "lost" in text and "kidnap" in text and "flipped pairs 30" in text
    assert data["suspected"] > 0 and f"suspected       {data['suspected']} " in text
