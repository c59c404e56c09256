"""visloc min-team (the search, resume, options) and the map informativeness numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.cli.main import main
from visloc.experiments import minteam, sweep
from visloc.experiments.informativeness import free_points, informativeness, spearman
from visloc.experiments.minteam import min_team, search_sizes, tracks
from visloc.experiments.sweep import Grid, load_records, run_grid
from visloc.maps.environment import Environment
from visloc.maps.files import derive_inner, derive_outer, validate_environment

# ----------------------------------------------------------------------------- the search


@settings(max_examples=200, deadline=None)
@given(max_robots=st.integers(2, 64), threshold=st.integers(2, 70))
def test_search_finds_the_threshold_of_a_monotone_rule(max_robots, threshold):
    asked = []

    def ok(n):
        asked.append(n)
        return n >= threshold

    answer, lower, tried = search_sizes(ok, max_robots)
    brute = next((n for n in range(2, max_robots + 1) if n >= threshold), None)
    assert answer == brute
    assert tried == asked and len(set(tried)) == len(tried)  # no size asked twice
    assert all(2 <= n <= max_robots for n in tried)
    if brute is None:
        assert lower == max_robots and tried[-1] == max_robots
    else:
        assert lower == brute - 1
        # doubling then bisection: about 2 log2(answer) sizes, not every size
        assert len(tried) <= 2 * int(np.ceil(np.log2(max(brute, 2)))) + 1


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=40))
def test_search_on_a_non_monotone_rule_returns_an_adjacent_bracket(outcomes):
    max_robots = len(outcomes) + 1
    rule = dict(zip(range(2, max_robots + 1), outcomes, strict=True))
    answer, lower, tried = search_sizes(rule.__getitem__, max_robots)
    if answer is None:  # only when the largest size fails, and every power of two below
        assert not rule[max_robots]
        assert all(not rule[n] for n in tried)
    else:
        assert rule[answer] and answer - lower == 1
        assert lower == 1 or (lower in tried and not rule[lower])


def test_search_rejects_a_max_below_two():
    with pytest.raises(ValueError):
        search_sizes(lambda n: True, 1)


def test_min_team_matches_brute_force_and_resumes_without_rerunning(tmp_path, monkeypatch):
    # E1, visloc 0.1's estimator, 100 steps, seed 0: a size tracks from 8 robots on.
    out = tmp_path / "runs"
    grid = Grid(envs=["E1"], robots=list(range(2, 9)), seeds=[0], steps=100, mode="fixpoint",
                baseline=False)
    records = run_grid(grid, out=out, jobs=1, progress=False)
    outcome = {r["robots"]: tracks(r) for r in records}
    brute = min(n for n, good in outcome.items() if good)
    assert all(outcome[n] == (n >= brute) for n in outcome)  # monotone here
    assert brute == 8

    def no_run(task):
        raise AssertionError(f"run {task[0].run_id} was redone")

    monkeypatch.setattr(sweep, "_task", no_run)
    lines = []
    res = min_team("E1", estimator="fixpoint", seeds=1, steps=100, max_robots=8, out=out,
                   log=lines.append)
    assert res.answer == brute and res.bracket == (brute - 1, brute)
    assert [s.robots for s in res.tried] == [2, 4, 8, 6, 7]
    assert [s.success for s in res.tried] == [outcome[n] for n in (2, 4, 8, 6, 7)]
    assert len(lines) == 5 and lines[2].strip().startswith("8 robots: tracked 1/1 seeds")
    assert len(load_records(out)) == 7  # nothing appended
    d = res.to_dict()
    assert d["answer"] == 8 and d["bracket"] == [7, 8] and len(d["tried"]) == 5
    json.dumps(d)


def test_min_team_stop_early_skips_the_remaining_seeds(tmp_path):
    out = tmp_path / "runs"
    res = min_team("E3", estimator="paper", seeds=2, steps=20, max_robots=2, out=out,
                   stop_early=True)
    first = res.tried[0]
    recs = load_records(out)
    if first.ran == 1:  # seed 0 failed: seed 1 never ran
        assert first.tracked == 0 and len(recs) == 1 and recs[0]["seed"] == 0
    else:
        assert first.ran == 2 and len(recs) == 2
    assert res.answer == (2 if first.success else None)


def test_min_team_rejects_unknown_estimators_and_maps():
    from visloc.errors import UserError

    with pytest.raises(UserError, match="estimator"):
        min_team("E3", estimator="odometry", steps=5)
    with pytest.raises(UserError, match="unknown environment"):
        min_team("no-such-map.json", steps=5)
    with pytest.raises(UserError, match="--max"):
        min_team("E3", max_robots=1, steps=5)


# ----------------------------------------------------------------------------- the CLI


@pytest.mark.parametrize("argv, message", [
    (["--env", "E3", "--max", "1"], "--max 1: must be >= 2"),
    (["--env", "E3", "--seeds", "0"], "--seeds 0: must be >= 1"),
    (["--env", "E3", "--steps", "x"], "--steps x: not an integer"),
    (["--env", "E3", "--window", "2"], "not one of the named estimators"),
    (["--env", "E3", "--mode", "paper", "--priors", "all"], "not one of the named"),
    (["--env", "nowhere.json"], "--env: unknown environment"),
])
def test_cli_bad_options_are_one_line_errors(argv, message, capsys, tmp_path):
    out = tmp_path / "never"
    assert main(["min-team", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # no work before the options are checked


def test_cli_checks_output_paths_before_any_work(capsys, tmp_path):
    out = tmp_path / "never"
    assert main(["min-team", "--env", "E3", "--out", str(out),
                 "--json", str(tmp_path / "missing" / "x.json")]) == 2
    assert "directory" in capsys.readouterr().err and not out.exists()
    a_file = tmp_path / "file"
    a_file.write_text("keep me")
    assert main(["min-team", "--env", "E3", "--out", str(a_file)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert a_file.read_text() == "keep me"


def test_cli_prints_a_line_per_size_and_writes_the_record(capsys, tmp_path):
    js = tmp_path / "s.json"
    argv = ["min-team", "--env", "E3", "--seeds", "1", "--steps", "10", "--max", "2",
            "--out", str(tmp_path / "r"), "--json", str(js), "--jobs", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    rec = json.loads(js.read_text())
    assert rec["env"] == "E3" and rec["estimator"] == "default" and rec["steps"] == 10
    assert [t["robots"] for t in rec["tried"]] == [2]
    assert out[1].strip().startswith("2 robots: tracked ")
    assert out[-1].startswith("visloc min-team: minimal team in E3: ")
    assert ("2 robots" if rec["answer"] == 2 else "none up to 2 robots") in out[-1]
    assert rec["rule"] == minteam.RULE


# ----------------------------------------------------------------------------- informativeness


def _room(obstacles, name="room"):
    obstacles = [np.asarray(p, dtype=float) for p in obstacles]
    env = Environment(name=name, bounds=np.array([0.0, 0.0, 10.0, 10.0]),
                      obstacles=tuple(obstacles), inner=derive_inner(obstacles),
                      outer=derive_outer(obstacles))
    validate_environment(env)
    return env


def test_empty_room_every_pair_sees_and_nothing_contracts():
    info = informativeness(_room([]), pairs=500)
    assert info.visibility == 1.0
    assert info.informativeness == 0.0 and info.informativeness_seen == 0.0
    assert info.removed_x == 0.0 and info.removed_y == 0.0 and info.area_removed == 0.0
    assert np.isnan(info.informativeness_hidden)


def test_room_split_by_a_wall_about_half_the_pairs_see_each_other():
    wall = [[4.9, 0.0], [5.1, 0.0], [5.1, 10.0], [4.9, 10.0]]
    env = _room([wall])
    pairs, seed = 2000, 3
    info = informativeness(env, pairs=pairs, seed=seed)
    # independent oracle: the same points (same generator), seen iff on the same side
    pts, _ = free_points(env, 2 * pairs, np.random.default_rng(seed))
    same_side = (pts[:pairs, 0] < 5.0) == (pts[pairs:, 0] < 5.0)
    assert info.visibility == same_side.mean()
    assert abs(info.visibility - 0.5) < 0.05  # two equal halves: 1/4 + 1/4 + ...
    # a wall longer than the boxes contracts boxes that straddle it, across it (x) only:
    # along it (y) no reading can cut a 1 m box (no wall end within reach of most pairs)
    assert info.removed_x > 0.0 and info.informativeness_hidden >= 0.0
    assert info.removed_y < info.removed_x / 10
    assert info.informativeness == info.removed_y
    again = informativeness(env, pairs=pairs, seed=seed).to_dict()  # deterministic
    assert {**again, "seconds": 0} == {**info.to_dict(), "seconds": 0}


def test_free_points_avoid_obstacles_and_their_clearance():
    block = [[3.0, 3.0], [7.0, 3.0], [7.0, 7.0], [3.0, 7.0]]
    pts, free = free_points(_room([block]), 3000, np.random.default_rng(0))
    inside = ((pts[:, 0] > 2.9) & (pts[:, 0] < 7.1) & (pts[:, 1] > 2.9) & (pts[:, 1] < 7.1))
    assert not inside.any()
    assert (pts >= 0.1).all() and (pts <= 9.9).all()
    expected = (9.8 * 9.8 - (4.2 * 4.2 - (4 - np.pi) * 0.01)) / 100.0  # rounded corners
    assert abs(free - expected) < 0.03


def test_spearman():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # ties get average ranks: x ranks 1.5 1.5 3 4, y ranks 1 2 3 4
    rx, ry = np.array([1.5, 1.5, 3, 4]), np.array([1, 2, 3, 4.0])
    expected = np.corrcoef(rx, ry)[0, 1]
    assert spearman([5, 5, 6, 7], [1, 2, 3, 4]) == pytest.approx(expected)
    assert np.isnan(spearman([1, 1, 1], [1, 2, 3]))


def test_generated_maps_are_valid_and_of_four_kinds():
    from visloc.experiments.maps import KINDS, MAP_NAMES, generated_map, map_kind

    assert len(MAP_NAMES) >= 10
    assert {map_kind(n) for n in MAP_NAMES} == set(KINDS)
    env = generated_map("offices-2x2")  # validated on construction
    assert len(env.inner) and len(env.outer) and env.name == "offices-2x2"
    with pytest.raises(ValueError, match="unknown generated map"):
        generated_map("nope")


def test_a_size_whose_runs_lose_robots_does_not_track():
    """Issue 26: narrow boxes that lost the truth counted as tracking."""
    narrow = {"avg_width_x_cm": 60.0, "avg_width_y_cm": 60.0, "final_width_x_cm": 50.0,
              "final_width_y_cm": 50.0}
    assert tracks({**narrow, "lost_robot_steps": 0, "containment": 1.0})
    assert not tracks({**narrow, "lost_robot_steps": 12, "containment": 0.99})
    assert not tracks({**narrow, "containment": 0.5})  # an older record: its containment
