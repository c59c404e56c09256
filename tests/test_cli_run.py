"""``visloc run`` and the progress helper."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import visloc
from visloc.cli import main
from visloc.progress import ProgressBar, progress

KEYS = ["env", "robots", "steps", "seed", "mode", "avg_width_x_cm", "avg_width_y_cm",
        "final_width_x_cm", "final_width_y_cm", "verdict", "success", "widths_rule",
        "iteration_ms", "containment", "empty_boxes", "flagged_robot_steps",
        "centre_error_mean_cm", "centre_error_median_cm", "lost_robot_steps",
        "unflagged_lost_robot_steps", "events", "suspected",
        "estimator", "version"]


def test_run_json_keys_exactly(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--env", "E1", "--robots", "3", "--steps", "6", "--seed", "4",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "average width" in text and "containment" in text
    data = json.loads(out.read_text())
    assert list(data) == KEYS
    assert data["env"] == "E1" and data["robots"] == 3 and data["steps"] == 6
    assert data["seed"] == 4 and data["mode"] == "sweeps"
    assert data["containment"] == 1.0 and data["empty_boxes"] == 0
    assert data["version"] == visloc.__version__
    assert data["iteration_ms"] > 0
    assert 0 < data["avg_width_x_cm"] < 200 and 0 < data["final_width_y_cm"] < 200


def test_run_defaults_to_e3(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--steps", "2", "--robots", "2", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["env"] == "E3"


def test_run_no_visibility_and_paper_mode(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--robots", "2", "--steps", "20", "--no-visibility",
                 "--errors", "bounds", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["mode"] == "odometry" and d["containment"] == 1.0
    assert d["final_width_x_cm"] > d["avg_width_x_cm"] > 100
    assert "visibility off" in capsys.readouterr().out
    assert main(["run", "--robots", "3", "--steps", "5", "--mode", "paper",
                 "--json", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["mode"] == "paper"


def test_run_same_seed_same_json(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for p in (a, b):
        assert main(["run", "--robots", "3", "--steps", "8", "--seed", "7",
                     "--json", str(p)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    da.pop("iteration_ms"), db.pop("iteration_ms")
    assert da == db


def test_run_with_env_file(tmp_path, capsys):
    f = tmp_path / "room.json"
    f.write_text(json.dumps({"name": "room", "bounds": [0, 0, 6, 4],
                             "obstacles": [[[2, 1], [4, 1], [4, 3], [2, 3]]]}))
    out = tmp_path / "r.json"
    assert main(["run", "--env", str(f), "--robots", "4", "--steps", "10",
                 "--errors", "bounds", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["env"] == "room" and d["containment"] == 1.0


@pytest.mark.parametrize(("argv", "word"), [
    (["run", "--env", "E7"], "E7"),
    (["run", "--robots", "0"], "--robots"),
    (["run", "--steps", "-1"], "--steps"),
    (["run", "--steps", "1", "--json", "/nonexistent-dir/x.json"], "--json"),
])
def test_run_bad_arguments_one_line(argv, word, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and word in err and "Traceback" not in err


def test_progress_helper():
    buf = io.StringIO()  # not a terminal: auto mode draws nothing
    assert list(progress(range(5), desc="x", stream=buf)) == [0, 1, 2, 3, 4]
    assert buf.getvalue() == ""
    buf = io.StringIO()
    items = progress(iter(range(3)), total=3, desc="job", enabled=True, stream=buf)
    assert list(items) == [0, 1, 2]
    text = buf.getvalue()
    assert "job" in text and "3/3" in text and "100.0%" in text and text.endswith("\n")
    buf = io.StringIO()
    with ProgressBar(total=None, enabled=True, stream=buf) as bar:
        bar.update(2)
    assert "2" in buf.getvalue()
    buf = io.StringIO()
    list(progress(range(3), enabled=False, stream=buf))
    assert buf.getvalue() == ""


# ----------------------------------------------------------------------------- summary

def test_summary_verdict_map_share_and_baseline(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["run", "--env", "E3", "--robots", "8", "--steps", "120",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    s = json.loads(out.read_text())
    lines = {line.split()[0]: line for line in text.splitlines()[1:]}
    assert s["success"] and lines["verdict"].split()[1] == "tracked:"
    share = f"{s['final_width_x_cm'] / 1000:.1%} x {s['final_width_y_cm'] / 1000:.1%}"
    assert f"({share} of the 10 x 10 m map)" in lines["final"]
    # the odometry-only line equals a real --no-visibility run of the same seed
    base = tmp_path / "b.json"
    assert main(["run", "--env", "E3", "--robots", "8", "--steps", "120", "--no-visibility",
                 "--json", str(base)]) == 0
    b = json.loads(base.read_text())
    assert b["mode"] == "odometry" and b["estimator"]["priors"] == "none"
    assert f"x {b['final_width_x_cm']:8.1f} cm   y {b['final_width_y_cm']:8.1f} cm" in (
        lines["odometry"])
    ratio = (b["final_width_x_cm"] + b["final_width_y_cm"]) / (
        s["final_width_x_cm"] + s["final_width_y_cm"])
    assert f"{ratio:.1f}x wider" in lines["odometry"] and ratio > 1
    assert "odometry only" not in capsys.readouterr().out  # not for the baseline itself


def test_summary_not_tracked_and_no_baseline_option(capsys):
    from visloc.cli.run import _verdict, format_summary

    s = {"env": "E2", "robots": 1, "steps": 1, "seed": 0, "mode": "paper",
         "avg_width_x_cm": 300.0, "avg_width_y_cm": 300.0, "final_width_x_cm": 400.0,
         "final_width_y_cm": 390.0, "success": False, "iteration_ms": 1.0,
         "containment": 1.0, "empty_boxes": 0, "lost_robot_steps": 0}
    assert _verdict(s).startswith("not tracked: final widths above 110 cm")
    grows_not = {**s, "final_width_x_cm": 290.0, "final_width_y_cm": 300.0}
    assert _verdict(grows_not).startswith("tracked: no robot-step lost, the "
                                          "widths do not grow")
    text = format_summary(s, "uniform", 1.0)
    assert text.startswith("env E2, 1 robot, 1 step, seed 0")  # singular wording
    assert main(["run", "--robots", "2", "--steps", "3", "--no-baseline"]) == 0
    assert "odometry only" not in capsys.readouterr().out


def test_verdict_is_lost_when_robot_steps_are_lost(tmp_path, capsys):
    """Issue 26: odometry faults lose 62 % of the robot-steps while the widths do not grow;
    the widths rule alone said "tracked" and ``success: true``."""
    out = tmp_path / "r.json"
    assert main(["run", "--steps", "300", "--robots", "8", "--odometry-fault", "0.5:0.05",
                 "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["containment"] < 0.9 and s["lost_robot_steps"] > 0
    assert s["widths_rule"] is True  # what the widths alone say, kept apart
    assert s["verdict"] == "lost" and s["success"] is False
    line = [t for t in capsys.readouterr().out.splitlines() if "verdict" in t][0]
    assert line == (f"  verdict         lost: {s['lost_robot_steps']} robot-steps outside their "
                    f"boxes ({s['unflagged_lost_robot_steps']} unflagged), whatever the widths "
                    "(the widths do not grow (average >= final))")


def test_verdict_rules_exactly():
    from visloc.sim.metrics import verdict

    assert verdict(True, 0, 0, 0) == "tracked"
    assert verdict(True, 0, 3, 7) == "tracked"  # nothing lost: the flags were false alarms
    assert verdict(False, 0, 0, 0) == "not tracked"
    assert verdict(True, 1, 0, 0) == "lost" and verdict(False, 5, 0, 0) == "lost"
    assert verdict(True, None, 0, 0) == "consistent"  # no truth: never "tracked"
    assert verdict(True, None, 1, 0) == "inconsistent"
    assert verdict(True, None, 0, 1) == "inconsistent"


def test_summary_sections_are_extensible(monkeypatch):
    from visloc.cli import run as run_cli

    monkeypatch.setattr(run_cli, "SUMMARY_SECTIONS",
                        [*run_cli.SUMMARY_SECTIONS, lambda s, ctx: ["  extra           1"]])
    s = {"env": "E1", "robots": 2, "steps": 2, "seed": 0, "mode": "fixpoint",
         "avg_width_x_cm": 1.0, "avg_width_y_cm": 1.0, "final_width_x_cm": 1.0,
         "final_width_y_cm": 1.0, "success": True, "iteration_ms": 1.0, "containment": 1.0,
         "empty_boxes": 0}
    assert run_cli.format_summary(s, "uniform", 0.5).endswith("  extra           1")


@pytest.mark.parametrize(("argv", "needle"), [
    (["run", "--json", "{tmp}"], "--json {tmp}: is a directory"),
    (["run", "--json", ""], "--json: empty file name"),
    (["run", "--json", "/proc/visloc-test.json"], "--json /proc/visloc-test.json: cannot write"),
    (["run", "--steps", "100000000", "--robots", "100"], "--steps 100000000 with --robots 100"),
])
def test_run_rejects_outputs_and_sizes_before_simulating(argv, needle, tmp_path, capsys,
                                                          monkeypatch):
    import visloc.sim

    def never(*a, **k):
        raise AssertionError("simulated before checking the arguments")

    monkeypatch.setattr(visloc.sim, "simulate", never)
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"visloc run: error: {needle.format(tmp=tmp_path)}" or (
        err.startswith(f"visloc run: error: {needle.format(tmp=tmp_path)}")), err
    assert "\n" not in err


def test_seed_error_names_the_option(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--seed", "-1"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "visloc run: error: argument --seed: expected an integer >= 0, got -1")


def test_json_is_written_whole_and_replaces_atomically(tmp_path, capsys, monkeypatch):
    out = tmp_path / "r.json"
    out.write_text("earlier\n")
    import visloc.outputs as outputs

    real = outputs.os.replace

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs.os, "replace", interrupted)
    assert main(["run", "--robots", "2", "--steps", "2", "--json", str(out), "--force"]) == 130
    assert out.read_text() == "earlier\n"  # the earlier file is untouched ...
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # ... and no temporary
    monkeypatch.setattr(outputs.os, "replace", real)
    assert main(["run", "--robots", "2", "--steps", "2", "--json", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["steps"] == 2


def test_tiny_map_warns_that_robots_cannot_move(tmp_path, capsys):
    f = tmp_path / "tiny.json"
    f.write_text(json.dumps({"bounds": [0, 0, 0.3, 0.3], "obstacles": []}))
    assert main(["run", "--env", str(f), "--robots", "50", "--steps", "25"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["visloc run: warning: tiny: the robots can never move: 10 cm from the "
                   "region's border leaves 0.10 x 0.10 m, too small for one 20 cm step"]


def test_robots_that_never_move_are_named():
    import warnings

    from visloc.sim.run import MotionWarning, _warn_never_moved

    class Env:
        name = "m"

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        _warn_never_moved(Env(), np.array([True, False, True, False]), 30)
        _warn_never_moved(Env(), np.array([True, True]), 30)
        _warn_never_moved(Env(), np.array([False]), 5)  # too short to tell
    assert [str(x.message) for x in w] == [
        "m: robots 1, 3 moved in 30 steps: no room for a step where they are"]
    assert w[0].category is MotionWarning


def test_progress_eta_leaves_out_the_setup_before_the_first_item(monkeypatch):
    import visloc.progress as prog

    clock = [100.0]
    monkeypatch.setattr(prog.time, "perf_counter", lambda: clock[0])
    buf = io.StringIO()
    bar = ProgressBar(total=11, enabled=True, stream=buf, max_rate=0)
    clock[0] += 50.0  # 50 s of compilation before the first item
    bar.update()
    assert buf.getvalue().rstrip("\x1b[K").endswith("eta    ?")
    for _ in range(2):  # then 1 s per item
        clock[0] += 1.0
        bar.update()
    assert buf.getvalue().rstrip("\x1b[K").endswith("eta  8.0s")  # 8 items left at 1 s each


@pytest.mark.parametrize("cmd", ["run", "simulate"])
def test_kidnap_after_the_last_step_is_refused(cmd, tmp_path, capsys):
    """Issue 26: ``--kidnap 99999 --steps 10`` ran and reported "re-localized after 0 steps"."""
    argv = [cmd, "--steps", "10", "--robots", "2", "--kidnap", "99999"]
    if cmd == "simulate":
        argv[1:1] = ["--out", str(tmp_path / "k.jsonl")]
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == (
        f"visloc {cmd}: error: --kidnap 99999: step 99999 is after the run's last step "
        "(10, --steps)")
    assert main([*argv[:-1], "10"]) == 0  # the last step itself is fine


def test_baseline_narrower_than_the_run_says_narrower():
    from visloc.cli.run import _width_lines

    s = {"avg_width_x_cm": 400.0, "avg_width_y_cm": 400.0, "final_width_x_cm": 368.1,
         "final_width_y_cm": 410.6}
    base = {"final_width_x_cm": 329.3, "final_width_y_cm": 332.8}
    lines = _width_lines(s, {"baseline": base})
    assert lines[-1].endswith("(final without visibility: 1.2x narrower)")
    lines = _width_lines({**s, "final_width_x_cm": 30.0, "final_width_y_cm": 30.0},
                         {"baseline": base})
    assert lines[-1].endswith("(final without visibility: 11.0x wider)")


# ----------------------------------------------------------------------------- --out, --tum

RUN = ["--env", "E1", "--robots", "3", "--steps", "12", "--seed", "5"]


def _files(d) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(d.iterdir())}


def test_run_out_and_tum_equal_track_of_the_simulated_log(tmp_path, capsys):
    """``run --out --tum`` writes the very files ``track`` writes on the log ``simulate``
    writes with the same seed (the same readings, so the same boxes)."""
    log = tmp_path / "run.jsonl"
    assert main(["simulate", *RUN, "--out", str(log)]) == 0
    assert main(["track", str(log), "--out", str(tmp_path / "track.csv"),
                 "--tum", str(tmp_path / "track_tum")]) == 0
    capsys.readouterr()
    assert main(["run", *RUN, "--out", str(tmp_path / "run.csv"),
                 "--tum", str(tmp_path / "run_tum"), "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert f"wrote {tmp_path / 'run.csv'} (13 steps x 3 robots)" in out
    assert "wrote 6 TUM trajectories" in out
    csv = (tmp_path / "run.csv").read_text()
    assert csv == (tmp_path / "track.csv").read_text()
    assert csv.splitlines()[0] == "step,robot,x_lo,x_hi,y_lo,y_hi,inside"
    assert len(csv.splitlines()) == 1 + 13 * 3
    assert _files(tmp_path / "run_tum") == _files(tmp_path / "track_tum")
    assert sorted(_files(tmp_path / "run_tum")) == [
        *(f"robot_0{i}.tum" for i in range(3)), *(f"truth_0{i}.tum" for i in range(3))]
    assert json.loads((tmp_path / "r.json").read_text())["steps"] == 12


def test_run_out_tum_output_policy(tmp_path, capsys):
    """Existing files are kept without --force (checked before the run), replaced with it;
    the map file is never an output; --out and --json are two files."""
    csv, tum = tmp_path / "b.csv", tmp_path / "tum"
    csv.write_text("mine\n")
    assert main(["run", *RUN, "--out", str(csv)]) == 2
    err = capsys.readouterr().err
    assert str(csv) in err and "--force" in err and "Traceback" not in err
    assert csv.read_text() == "mine\n"
    tum.mkdir()
    (tum / "robot_00.tum").write_text("mine\n")
    assert main(["run", *RUN, "--tum", str(tum)]) == 2
    assert (tum / "robot_00.tum").read_text() == "mine\n"
    capsys.readouterr()
    assert main(["run", *RUN, "--out", str(csv), "--tum", str(tum), "--force"]) == 0
    assert csv.read_text().startswith("step,robot,")
    assert (tum / "robot_00.tum").read_text().startswith("# timestamp")
    assert main(["run", *RUN, "--out", str(csv), "--json", str(csv), "--force"]) == 2
    assert "is also the --json file" in capsys.readouterr().err
    env = tmp_path / "e1.json"
    assert main(["env", "export", "E1", str(env)]) == 0
    before = env.read_bytes()
    assert main(["run", "--env", str(env), "--robots", "3", "--steps", "2",
                 "--out", str(env), "--force"]) == 2
    assert env.read_bytes() == before


def test_run_records_boxes_only_for_out_and_tum(monkeypatch, tmp_path):
    """The run keeps every step's boxes (and checks their memory) only when --out or --tum
    asks for them."""
    import visloc.cli.run as cli_run
    import visloc.sim as sim

    calls = []
    real = sim.simulate

    def spy(*args, **kwargs):
        calls.append(kwargs["record"])
        return real(*args, **kwargs)

    memory = []
    monkeypatch.setattr(sim, "simulate", spy)
    monkeypatch.setattr(cli_run, "check_run_memory",
                        lambda *a, **k: memory.append(k["record"]))
    assert main(["run", *RUN, "--no-baseline"]) == 0
    assert calls[-1] is False and memory[-1] is False
    assert main(["run", *RUN, "--no-baseline", "--out", str(tmp_path / "b.csv")]) == 0
    assert calls[-1] is True and memory[-1] is True


def test_the_box_centre_error_is_the_mean_distance_from_centre_to_truth():
    from visloc.maps import builtin_environment
    from visloc.sim import simulate

    r = simulate(builtin_environment("E1"), robots=3, steps=12, seed=2)
    s = r.summary()
    err = np.linalg.norm(r.boxes[1:].mean(axis=-1) - r.truth[1:], axis=-1) * 100
    assert s["centre_error_mean_cm"] == pytest.approx(err.mean(), rel=1e-12)
    assert s["centre_error_median_cm"] == pytest.approx(np.median(err), rel=1e-12)
    assert 0 < s["centre_error_mean_cm"] < 100
