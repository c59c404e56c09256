"""Sensor limits in the experiment commands (``visloc table``, ``visloc min-team``), the
log's sensor limits in ``visloc track``, and the shared simulation options."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from visloc.cli import build_parser, main
from visloc.core.conditions import SensorSpec
from visloc.errors import UserError
from visloc.estimate.config import Estimator, named_estimator
from visloc.experiments.minteam import min_team
from visloc.experiments.sweep import (
    TIMING_KEYS,
    Grid,
    RunSpec,
    load_records,
    record_key,
    run_grid,
    sensor_limits,
)
from visloc.experiments.table import make_table
from visloc.logs import read_log, track
from visloc.maps.files import resolve_environment
from visloc.sim import simulate

TABLE = ["table", "--envs", "E1", "--robots", "3", "--seeds", "2", "--steps", "8",
         "--jobs", "1", "--no-plots"]
S = SensorSpec.from_limits  # the sensor of the loose limits (max_range, fov, mount)
WIDTHS = ("avg_width_x_cm", "avg_width_y_cm", "final_width_x_cm", "final_width_y_cm")


def _final_line(capsys) -> str:
    return capsys.readouterr().out.strip().splitlines()[-1]


def _widths(rec: dict) -> tuple:
    return tuple(rec[k] for k in WIDTHS)


# ----------------------------------------------------------------------------- identity


def test_identity_and_run_id_without_limits_are_unchanged():
    spec = RunSpec("E1", 8, 0, 1500, "fixpoint")
    assert spec.key == ("E1", 8, 0, 1500, "fixpoint", "uniform")
    assert spec.run_id == "E1_n8_s0_k1500_fixpoint"
    assert RunSpec("E2", 4, 3, 10, "paper", "bounds").run_id == "E2_n4_s3_k10_paper_bounds"
    # a 360-degree camera is no limit
    assert RunSpec("E1", 8, 0, 1500, "paper", sensor=S(fov=360)).key == (
        "E1", 8, 0, 1500, "paper", "uniform")
    assert RunSpec("E1", 8, 0, 1500, "paper", sensor=S(fov=360, mount=20)).run_id == \
        "E1_n8_s0_k1500_paper"
    assert RunSpec("E1", 8, 0, 1500, "paper", sensor=SensorSpec()).run_id == \
        "E1_n8_s0_k1500_paper"


def test_identity_and_run_id_with_limits():
    spec = RunSpec("E1", 3, 1, 8, "default", sensor=S(fov=120))
    assert spec.key == ("E1", 3, 1, 8, "default", "uniform", ("sensor", None, 120.0, 0.0))
    assert spec.run_id == "E1_n3_s1_k8_default_fov120"
    spec = RunSpec("E1", 3, 1, 8, "paper", "bounds", S(2.5, 90, -10))
    assert spec.key[6] == ("sensor", 2.5, 90.0, -10.0)
    assert spec.run_id == "E1_n3_s1_k8_paper_bounds_r2.5_fov90_mount-10"
    assert RunSpec("E1", 3, 1, 8, "paper", sensor=S(4)).run_id == "E1_n3_s1_k8_paper_r4"
    # ids of different limits differ (exact floats, not rounded)
    assert (RunSpec("E1", 3, 1, 8, "paper", sensor=S(fov=120.0000001)).run_id
            != RunSpec("E1", 3, 1, 8, "paper", sensor=S(fov=120)).run_id)
    assert spec.estimator() == replace(Estimator.paper(), sensor=S(2.5, 90.0, -10.0))
    with pytest.raises(ValueError, match="odometry-only"):
        RunSpec("E1", 3, 1, 8, "odometry", sensor=S(fov=120))


#: Run ids as earlier versions of visloc wrote them for these limits (files in runs.jsonl
#: and widths/ keep resuming): (max_range, fov, mount) -> the id's suffix.
OLD_RUN_IDS = {(None, None, 0.0): "", (4.0, None, 0.0): "_r4", (None, 120.0, 0.0): "_fov120",
               (2.5, 90.0, -10.0): "_r2.5_fov90_mount-10", (None, 100.0, 10.0): "_fov100_mount10",
               (1e20, 0.5, 0.0): "_r1e20_fov0.5", (3.25, 360.0, 7.0): "_r3.25"}


@pytest.mark.parametrize("limits", list(OLD_RUN_IDS))
def test_run_ids_are_those_of_earlier_versions(limits):
    for mode, errors in (("paper", "uniform"), ("default", "bounds")):
        spec = RunSpec("E3", 8, 2, 1500, mode, errors, S(*limits))
        tail = "" if errors == "uniform" else f"_{errors}"
        assert spec.run_id == f"E3_n8_s2_k1500_{mode}{tail}{OLD_RUN_IDS[limits]}"


def test_sensor_limits_normal_form_and_errors():
    # a mount without a field of view means nothing in the loose limits of a record
    assert sensor_limits(None, None) is None
    assert sensor_limits(None, 360, 15) is None
    assert sensor_limits(4, None, 15) == (4.0, None, 0.0)
    assert sensor_limits(None, 100, -0.0) == (None, 100.0, 0.0)
    for args, field in (((0, None), "max_range"), ((float("inf"), None), "max_range"),
                        ((None, 400), "fov"), ((None, 0), "fov"),
                        ((None, 90, float("nan")), "mount"), (("4", None), "max_range")):
        with pytest.raises(ValueError, match=f"^{field}: "):
            sensor_limits(*args)


def test_record_key_reads_the_limits_from_the_estimator_settings():
    est = replace(named_estimator("default"), sensor=S(fov=120.0))
    rec = {"env": "E1", "robots": 3, "seed": 0, "steps": 8, "mode": "fixpoint",
           "estimator": est.to_dict()}  # a `visloc run --json --fov 120` record
    assert record_key(rec) == ("E1", 3, 0, 8, "default", "uniform",
                               ("sensor", None, 120.0, 0.0))
    # an earlier version's record: no sensor in its settings, the identity of before
    old = dict(named_estimator("paper").to_dict())
    del old["sensor"]
    rec = {"env": "E1", "robots": 3, "seed": 0, "steps": 8, "mode": "paper",
           "estimator": old}
    assert record_key(rec) == ("E1", 3, 0, 8, "paper", "uniform")
    # and one with the loose limits of before SensorSpec: the same identity as now
    rec["estimator"] = {**old, "max_range": None, "fov": 120.0, "mount": 0.0}
    assert record_key(rec) == ("E1", 3, 0, 8, "paper", "uniform",
                               ("sensor", None, 120.0, 0.0))
    rec["estimator"] = {**old, "max_range": None, "fov": None, "mount": 0.0}
    assert record_key(rec) == ("E1", 3, 0, 8, "paper", "uniform")


def test_grid_names_a_bad_limit_and_keeps_baselines_unlimited():
    with pytest.raises(UserError, match=r"^sensor: expected a SensorSpec"):
        Grid(envs=["E1"], robots=[3], seeds=1, steps=2, sensor={"fov": 120})
    g = Grid(envs=["E1"], robots=[3], seeds=1, steps=2, mode="paper", sensor=S(fov=120, mount=5))
    specs = g.specs()
    assert [s.limits for s in specs] == [(None, 120.0, 5.0), None]
    assert [s.sensor for s in specs] == [S(fov=120, mount=5), SensorSpec()]
    assert specs[1].baseline


def test_make_table_refuses_mixed_limits_and_states_them():
    recs = []
    for fov in (None, 120):
        recs += run_grid(Grid(envs=["E1"], robots=[2], seeds=1, steps=3, mode="paper",
                              sensor=S(fov=fov), baseline=False), jobs=1)
    with pytest.raises(ValueError, match="mix sensor limits"):
        make_table(recs)
    table = make_table(recs[1:])
    assert table.sensor == (None, 120.0, 0.0)
    md = table.to_markdown()
    assert md.splitlines()[0] == "# Table I: visloc beside the paper (sensor: field of view " \
                                 "120 deg)"
    row = table.rows()[0]
    assert (row["max_range"], row["fov"], row["mount"]) == (None, 120.0, 0.0)
    assert "fov" not in make_table(recs[:1]).rows()[0]  # no limits: the columns of before


# ----------------------------------------------------------------------------- visloc table


def test_table_with_a_field_of_view_records_resumes_and_stays_apart(tmp_path, capsys):
    out = tmp_path / "t"
    assert main([*TABLE, "--out", str(out), "--fov", "120"]) == 0
    assert _final_line(capsys).startswith(
        f"visloc table: paper 4 runs (4 run now, 0 already done), default 4 runs (2 run now, "
        f"2 already done) in {out}, ")
    records = load_records(out)
    assert len(records) == 6
    env = resolve_environment("E1")
    fov_widths = {}
    for rec in records:
        if rec["baseline"]:  # the baseline does not see: no sensor limits
            assert rec["mode"] == "odometry" and "sensor" not in rec
            assert rec["estimator"]["sensor"] == SensorSpec().to_dict()
            assert rec["run_id"] == f"E1_n3_s{rec['seed']}_k8_odometry"
            continue
        assert rec["sensor"] == {"max_range": None, "fov": 120.0, "mount": 0.0}
        assert rec["estimator"]["sensor"] == S(fov=120.0).to_dict()
        assert rec["run_id"] == f"E1_n3_s{rec['seed']}_k8_{rec['mode']}_fov120"
        assert (out / "widths" / f"{rec['run_id']}.npy").exists()
        # the numbers of the estimator with a 120-degree camera, on readings of one
        est = replace(named_estimator(rec["mode"]), sensor=S(fov=120.0))
        ref = simulate(env, robots=3, steps=8, seed=rec["seed"], estimator=est, record=False)
        assert _widths(rec) == _widths(ref.summary())
        assert rec["containment"] == 1.0
        fov_widths[(rec["mode"], rec["seed"])] = _widths(rec)
    md = (out / "table.md").read_text()
    assert md.startswith("# Table I: visloc beside the paper (sensor: field of view 120 deg)")
    assert "## paper: the paper's method" in md and "; sensor: field of view 120 deg" in md
    before = (out / "runs.jsonl").read_bytes()

    # rerun: nothing redone
    assert main([*TABLE, "--out", str(out), "--fov", "120"]) == 0
    assert _final_line(capsys).startswith(
        "visloc table: paper 4 runs (0 run now, 4 already done), default 4 runs (0 run now, "
        "4 already done)")
    assert (out / "runs.jsonl").read_bytes() == before

    # without --fov: the runs with a field of view are not taken (the baselines are)
    assert main([*TABLE, "--out", str(out)]) == 0
    assert _final_line(capsys).startswith(
        "visloc table: paper 4 runs (2 run now, 2 already done), default 4 runs (2 run now, "
        "2 already done)")
    records = load_records(out)
    assert len(records) == 10
    plain = records[6:]
    assert all("sensor" not in r and r["estimator"]["sensor"] == SensorSpec().to_dict()
               for r in plain)
    differ = 0
    for rec in plain:
        ref = simulate(env, robots=3, steps=8, seed=rec["seed"],
                       estimator=named_estimator(rec["mode"]), record=False)
        assert _widths(rec) == _widths(ref.summary())
        differ += _widths(rec) != fov_widths[(rec["mode"], rec["seed"])]
    assert differ  # the field of view changed some run's numbers: they were not mixed up
    md = (out / "table.md").read_text()
    assert md.startswith("# Table I: visloc beside the paper\n") and "sensor" not in md


def test_table_sensor_option_errors_are_one_line(tmp_path, capsys):
    for argv, message in (
            (["--fov", "400"], "visloc table: error: --fov: expected a field of view in "
                               "(0, 360] degrees, got 400.0"),
            (["--fov-mount", "10"], "visloc table: error: --fov-mount 10: needs --fov (a "
                                    "camera with a field of view)")):
        assert main([*TABLE, "--out", str(tmp_path / "t"), *argv]) == 2
        assert capsys.readouterr().err.strip().splitlines()[-1] == message
    assert not (tmp_path / "t" / "runs.jsonl").exists()


# ----------------------------------------------------------------------------- min-team


def test_min_team_with_a_field_of_view_keeps_its_runs_apart(tmp_path):
    out = tmp_path / "mt"
    res = min_team("E1", estimator="paper", seeds=2, steps=8, max_robots=3, out=out,
                   sensor=S(fov=120))
    assert res.sensor == {"max_range": None, "fov": 120.0, "mount": 0.0}
    recs = load_records(out)
    assert recs and all(r["sensor"]["fov"] == 120.0 and r["run_id"].endswith("_fov120")
                        for r in recs)
    n = len(recs)
    min_team("E1", estimator="paper", seeds=2, steps=8, max_robots=3, out=out,
             sensor=S(fov=120))
    assert len(load_records(out)) == n  # resumed: nothing redone
    plain = min_team("E1", estimator="paper", seeds=2, steps=8, max_robots=3, out=out)
    assert plain.sensor is None
    assert len(load_records(out)) == 2 * n  # not taken from the runs with a field of view
    assert {record_key(r) for r in load_records(out)[n:]}.isdisjoint(
        {record_key(r) for r in recs})


def test_min_team_cli_accepts_sensor_options(tmp_path, capsys):
    out, js = tmp_path / "mt", tmp_path / "mt.json"
    assert main(["min-team", "--env", "E1", "--seeds", "1", "--steps", "6", "--max", "2",
                 "--jobs", "1", "--mode", "paper", "--fov", "90", "--fov-mount", "15",
                 "--max-range", "5", "--out", str(out), "--json", str(js)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == ("visloc min-team: E1, paper estimator, 1 seed, 6 steps, sizes 2..2, "
                     "field of view 90 deg (mount 15 deg), range 5 m")
    rec = json.loads(js.read_text())
    assert rec["estimator"] == "paper"
    assert rec["sensor"] == {"max_range": 5.0, "fov": 90.0, "mount": 15.0}
    (run,) = load_records(out)
    assert run["run_id"] == "E1_n2_s0_k6_paper_r5_fov90_mount15"
    assert main(["min-team", "--env", "E1", "--fov-mount", "15", "--out", str(out)]) == 2
    assert "--fov-mount 15: needs --fov" in capsys.readouterr().err


# ----------------------------------------------------------------------------- track


def _simulate_log(tmp_path: Path, *opts: str) -> Path:
    log = tmp_path / "cam.jsonl"
    assert main(["simulate", "--env", "E2", "--robots", "6", "--steps", "25", "--seed", "4",
                 "--out", str(log), "--force", *opts]) == 0
    return log


def _track_boxes(log: Path, tmp_path: Path, capsys, *opts: str) -> tuple[np.ndarray, list]:
    csv = tmp_path / "boxes.csv"
    capsys.readouterr()
    assert main(["track", str(log), "--out", str(csv), "--force", *opts]) == 0
    rows = [line.split(",") for line in csv.read_text().splitlines()[1:]]
    assert len(rows) == 26 * 6
    boxes = np.array([[float(v) for v in r[2:6]] for r in rows]).reshape(26, 6, 2, 2)
    return boxes, capsys.readouterr().out.splitlines()


def test_track_uses_the_logs_sensor_limits(tmp_path, capsys):
    env = resolve_environment("E2")
    log = _simulate_log(tmp_path, "--fov", "100")
    assert read_log(log).sensor == S(fov=100)
    header = json.loads(log.read_text().splitlines()[0])
    assert header["sensor"] == {"conditions": [{"kind": "occlusion"},
                                               {"kind": "fov", "degrees": 100.0, "mount": 0.0}]}
    boxes, lines = _track_boxes(log, tmp_path, capsys)
    assert lines[0] == "using the log's sensor limits: field of view 100 deg"
    ref = simulate(env, robots=6, steps=25, seed=4, estimator=Estimator(sensor=S(fov=100)))
    assert boxes.tobytes() == ref.boxes.tobytes()
    assert ref.summary()["containment"] == 1.0
    # the same readings tracked as if seen all around give other boxes
    assert boxes.tobytes() != track(read_log(log), env, Estimator()).boxes.tobytes()
    # an option given explicitly wins
    boxes, lines = _track_boxes(log, tmp_path, capsys, "--fov", "360")
    assert not lines[0].startswith("using the log's")
    assert boxes.tobytes() == track(read_log(log), env,
                                    Estimator(sensor=S(fov=360))).boxes.tobytes()


def test_track_merges_explicit_options_with_the_logs(tmp_path, capsys):
    env = resolve_environment("E2")
    log = _simulate_log(tmp_path, "--fov", "100", "--max-range", "4", "--fov-mount", "10")
    boxes, lines = _track_boxes(log, tmp_path, capsys)
    assert lines[0] == ("using the log's sensor limits: field of view 100 deg, camera mount "
                        "10 deg, range 4 m")
    ref = simulate(env, robots=6, steps=25, seed=4,
                   estimator=Estimator(sensor=S(fov=100, max_range=4, mount=10)))
    assert boxes.tobytes() == ref.boxes.tobytes()
    boxes, lines = _track_boxes(log, tmp_path, capsys, "--max-range", "5")
    assert lines[0] == ("using the log's sensor limits: field of view 100 deg, camera mount "
                        "10 deg (--max-range as given)")
    want = track(read_log(log), env, Estimator(sensor=S(fov=100, max_range=5, mount=10))).boxes
    assert boxes.tobytes() == want.tobytes()
    # without visibility the sensor does not matter: no line
    _, lines = _track_boxes(log, tmp_path, capsys, "--no-visibility")
    assert not lines[0].startswith("using the log's")


@pytest.mark.parametrize("sensor, message", [
    ('"wide"', 'sensor: expected an object {"conditions": [...]}, got str'),
    ('{"fov": 400}', "sensor.fov: expected a field of view in (0, 360] degrees, got 400"),
    ('{"max_range": -1}', "sensor.max_range: expected a finite range > 0 metres, got -1"),
    ('{"fov": "90"}', "sensor.fov: expected a finite number, got '90'"),
    ('{"mount": null, "fov": 90}', "sensor.mount: expected a finite number, got None"),
    ('{"zoom": 2}', "sensor: unknown field 'zoom' (expected conditions; or max_range, fov, "
                    "mount)"),
    ('{"conditions": [{"kind": "fov", "degrees": 0}]}',
     "sensor.conditions[0].degrees: expected a field of view in (0, 360] degrees, got 0"),
    ('{"conditions": [{"kind": "max_range"}]}',
     "sensor.conditions[0].r: missing (max_range needs a finite range > 0 metres)"),
    ('{"conditions": [{"kind": "sonar"}]}',
     "sensor.conditions[0].kind: expected one of occlusion, max_range, fov, detection_zone, "
     "bearing, range, got 'sonar'"),
])
def test_track_names_a_bad_sensor_field(tmp_path, capsys, sensor, message):
    log = _simulate_log(tmp_path, "--fov", "100")
    lines = log.read_text().splitlines()
    header = json.loads(lines[0])
    header["sensor"] = json.loads(sensor)
    log.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    capsys.readouterr()
    assert main(["track", str(log)]) == 2
    assert capsys.readouterr().err.strip() == f"visloc track: error: {log}: line 1: {message}"


# ----------------------------------------------------------------------------- shared options


def _actions(command: str) -> dict:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a for a in sub.choices[command]._actions}


def test_run_and_simulate_declare_the_same_simulation_options():
    run, sim = _actions("run"), _actions("simulate")
    for dest in ("env", "robots", "steps", "seed", "errors"):
        a, b = run[dest], sim[dest]
        assert (a.option_strings, a.default, a.choices, a.help, a.metavar) == \
               (b.option_strings, b.default, b.choices, b.help, b.metavar), dest
        if dest in ("robots", "steps", "seed"):
            assert a.type("3") == b.type("3") == 3
    for t in (run["seed"].type, sim["seed"].type):
        with pytest.raises(argparse.ArgumentTypeError, match="expected an integer >= 0"):
            t("-1")


@pytest.mark.parametrize("command", ["run", "simulate"])
def test_negative_seed_is_one_clear_error(command, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--seed", "-1", "--out", str(tmp_path / "x.jsonl")]
             if command == "simulate" else [command, "--seed", "-1"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"visloc {command}: error: argument --seed: expected an integer >= 0, got -1")
    assert not (tmp_path / "x.jsonl").exists()


def test_lost_line_only_with_faults_or_losses(tmp_path, capsys):
    js = tmp_path / "s.json"
    assert main(["run", "--env", "E1", "--robots", "3", "--steps", "5", "--json",
                 str(js)]) == 0
    out = capsys.readouterr().out
    assert "  lost " not in out
    s = json.loads(js.read_text())
    assert s["lost_robot_steps"] == 0 and s["unflagged_lost_robot_steps"] == 0  # keys kept
    assert main(["run", "--env", "E1", "--robots", "3", "--steps", "5", "--flip-rate",
                 "0.3", "--outliers", "1"]) == 0
    out = capsys.readouterr().out
    lost = [line for line in out.splitlines() if line.startswith("  lost ")]
    assert len(lost) == 1 and lost[0].endswith("unflagged)")


def test_lost_line_when_something_is_lost_without_faults():
    from visloc.cli.run import format_summary

    s = {"env": "E1", "robots": 2, "steps": 2, "seed": 0, "mode": "fixpoint",
         "avg_width_x_cm": 1.0, "avg_width_y_cm": 1.0, "final_width_x_cm": 1.0,
         "final_width_y_cm": 1.0, "success": True, "iteration_ms": 0.1, "containment": 0.5,
         "empty_boxes": 0, "lost_robot_steps": 3, "unflagged_lost_robot_steps": 2}
    assert "  lost            3 robot-steps (2 unflagged)" in format_summary(s, "uniform")
    assert "  lost " not in format_summary({**s, "lost_robot_steps": 0,
                                            "unflagged_lost_robot_steps": 0}, "uniform")


def test_a_grid_with_limits_is_deterministic():
    """The same grid with sensor limits gives the same records, timing aside."""
    g = Grid(envs=["E1"], robots=[2], seeds=1, steps=3, mode="default",
             sensor=S(fov=150, max_range=3), baseline=False)
    a, b = run_grid(g, jobs=1), run_grid(g, jobs=1)
    strip = [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in (*a, *b)]
    assert strip[0] == strip[1] and strip[0]["sensor"]["max_range"] == 3.0


def test_a_cell_whose_runs_lost_the_truth_does_not_track():
    """The widths alone never make a cell of the table "tracked": a run with a robot-step
    outside its box (containment below 1) fails the cell and is no successful seed."""
    recs = run_grid(Grid(envs=["E1"], robots=[3], seeds=2, steps=3, mode="paper",
                         baseline=False), jobs=1)
    cell = make_table(recs).rows()[0]
    assert cell["success"] and cell["seeds_success"] == 2  # three steps: boxes still small
    lost = [dict(recs[0], containment=0.99), recs[1]]
    cell = make_table(lost).rows()[0]
    assert not cell["success"] and cell["seeds_success"] == 1
