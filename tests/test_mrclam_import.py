"""visloc import mrclam and visloc calibrate DIR: the log's structure on the fixture (every
figure known exactly), the direction check against a plain-Python oracle, the real run."""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from mrclam_fixture import pose1, pose2, write_fixture

from visloc.cli import main
from visloc.logs import read_log
from visloc.logs.calibrate import calibrate_import
from visloc.logs.mrclam import MrclamRun, read_mrclam, window
from visloc.logs.mrclam_import import ImportOptions, mrclam_steps

ROOT = Path(__file__).resolve().parents[1]
MRCLAM7 = ROOT / ".." / "shared" / "data" / "mrclam7"

BOUNDS = ["--distance-error", "0.1", "--distance-absolute-error", "0.01",
          "--heading-margin", "1", "--camera-half-angle", "35", "--camera-range", "8",
          "--bearing-error", "2", "--range-error", "0.2"]


def _lines(path: Path) -> tuple[dict, list[dict]]:
    rows = [json.loads(t) for t in path.read_text().splitlines()]
    return rows[0], rows[1:]


@pytest.fixture
def imported(tmp_path):
    ex = write_fixture(tmp_path / "run")
    log = tmp_path / "run.jsonl"
    assert main(["import", "mrclam", str(tmp_path / "run"), "--out", str(log), *BOUNDS]) == 0
    return ex, log, tmp_path


def test_header_states_the_bounds_landmarks_and_what_was_emulated(imported):
    ex, log, tmp = imported
    head, steps = _lines(log)
    assert head["version"] == 2 and head["robots"] == 2
    assert head["names"] == ["Robot1", "Robot2"]
    assert head["distance_error"] == 0.1 and head["distance_absolute_error"] == 0.01
    assert head["heading_error"] == pytest.approx(math.radians(3 + 1))  # compass + margin
    lm = ex["landmarks"]
    assert [m["name"] for m in head["landmarks"]] == ["L3", "L4"]
    for m, (_, x, y, sx, sy) in zip(head["landmarks"], lm, strict=True):  # ± 5 sigma
        want = np.array([[x - 5 * sx, x + 5 * sx], [y - 5 * sy, y + 5 * sy]])
        box = np.array(m["box"])  # rounded outward
        assert (box[:, 0] <= want[:, 0]).all() and (box[:, 1] >= want[:, 1]).all()
        for (lo, hi), c, sd in zip(box, (x, y), (sx, sy), strict=True):  # exactly
            assert Fraction(lo) <= Fraction(c) - 5 * Fraction(sd) <= Fraction(c)
            assert Fraction(hi) >= Fraction(c) + 5 * Fraction(sd)
        assert box == pytest.approx(want, abs=1e-15)
    assert head["sensor"] == {"conditions": [{"kind": "max_range", "r": 8.0},
                                             {"kind": "fov", "degrees": pytest.approx(70.0),
                                              "mount": 0.0}]}
    assert any(e.startswith("compass: motion capture + seeded uniform noise within ±3°")
               and "same motion capture" in e for e in head["emulated"])
    assert head["truth"] == [[0.0, 0.0], pose2(0.0)[:2].tolist()]
    assert np.array(head["initial_boxes"][0]) == pytest.approx(np.array([[-0.1, 0.1]] * 2))
    arena = json.loads((tmp / head["env"]).read_text())
    assert arena["obstacles"] == [] and head["env"] == "run.arena.json"


def test_steps_odometry_truth_and_headings(imported):
    ex, log, _ = imported
    head, steps = _lines(log)
    # odometry and truth from 0 to 4 s; detections at 1, 2, 3 s: all on the 0.25 s grid
    assert [s["time"] for s in steps] == [0.25 * k for k in range(1, 17)]
    for s in steps:
        assert s["distance"] == [pytest.approx(0.05), 0.0]  # 0.2 m/s held for 0.25 s
        t = s["time"]
        assert s["truth"] == [pytest.approx(pose1(t)[:2].tolist()),
                              pytest.approx(pose2(t)[:2].tolist())]
    c = math.radians(3)
    for k, s in enumerate(steps, start=1):  # [lo, hi] = hull of the compass at both ends
        t0, t1 = 0.25 * (k - 1), 0.25 * k
        for i, pose in enumerate((pose1, pose2)):
            lo, hi = s["heading"][i]
            true = sorted([pose(t0)[2], pose(t1)[2]])
            assert lo <= hi and -math.pi < lo <= math.pi
            assert lo - c - 1e-12 <= true[0] and true[1] <= hi + c + 1e-12  # holds the truth
            assert hi - lo <= (true[1] - true[0]) + 2 * c + 1e-12


def test_detections_are_seen_readings_with_intervals(imported):
    ex, log, _ = imported
    _, steps = _lines(log)
    seen = {(k, i, j) for k, s in enumerate(steps, 1) for i, row in enumerate(s["visibility"])
            for j, ch in enumerate(row) if ch == "1"}
    # columns: robots 0, 1, then landmarks 3 (column 2) and 4 (column 3)
    assert seen == {(4, 0, 2), (8, 1, 3), (12, 0, 1)}
    assert all(set(row) <= {".", "1"} for s in steps for row in s["visibility"])  # never "0"
    assert all(len(row) == 4 for s in steps for row in s["visibility"])
    d, e = math.radians(2), 0.2
    s = steps[3]
    assert s["bearing"][0][2] == pytest.approx([0.05 - d, 0.05 + d])
    assert s["range"][0][2] == pytest.approx([2.1 - e, 2.1 + e])
    assert s["bearing"][1] == [None] * 4 and s["range"][0][0] is None
    assert "bearing" not in steps[0]  # no detection at that step


def test_backward_steps_are_split_and_turned(tmp_path):
    """v > 0 until 0.6 s, then v < 0: a step ends at 0.6 s and the backward steps' heading
    interval is the compass's plus pi."""
    t = np.arange(9) * 0.2
    odo = np.column_stack([t, np.where(t < 0.6, 0.1, -0.1), np.zeros(9)])
    gt = np.column_stack([t, np.zeros(9), np.zeros(9), np.zeros(9)])
    run = MrclamRun(str(tmp_path), np.array([1]), (odo,), (np.zeros((0, 4)),), (gt,),
                    np.zeros((0, 5)), np.array([[1, 5]]), np.array([0]))
    st = mrclam_steps(run, ImportOptions(compass_error=0.0))
    assert t[3] in st.times.tolist() and np.all(np.diff(st.times) <= 0.25)  # 0.6 s
    back = st.times[1:] > t[3]
    assert st.backward[:, 0].tolist() == back.tolist()
    assert np.allclose(st.headings[back, 0], math.pi) and np.allclose(st.headings[~back, 0], 0)
    assert np.allclose(st.distances[:, 0], 0.1 * np.diff(st.times))


def test_bounds_file_and_errors(imported, capsys):
    ex, log, tmp = imported
    out = tmp / "again.jsonl"
    capsys.readouterr()
    assert main(["import", "mrclam", str(tmp / "run"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no --distance-error" in err and "--bounds" in err and len(err.splitlines()) == 1
    assert main(["import", "mrclam", str(tmp / "run"), "--out", str(log), *BOUNDS]) == 2
    assert "file exists" in capsys.readouterr().err
    bounds = tmp / "bounds.json"
    assert main(["calibrate", str(tmp / "run"), "--out", str(bounds)]) == 0
    assert main(["import", "mrclam", str(tmp / "run"), "--out", str(out), "--bounds",
                 str(bounds), "--range-error", "0.5"]) == 0
    head, _ = _lines(out)
    b = json.loads(bounds.read_text())["bounds"]
    assert head["distance_absolute_error"] == b["distance_absolute_error"]
    assert head["source"]["bounds"]["range_error"] == 0.5  # the option overrides the file


def test_calibration_on_the_import_steps(tmp_path):
    ex = write_fixture(tmp_path)
    run = read_mrclam(tmp_path)
    opt = ImportOptions(compass_error=0.0)
    c = calibrate_import(run, opt, margin=0.5)
    json.dumps(c)
    e0 = next(r for r in c["odometry"]["by_e"] if r["e"] == 0.0)
    assert e0["a"] == pytest.approx(0.005, abs=1e-12)  # robot 1: 0.055 true, 0.05 commanded
    assert c["bearing_error"]["value"] == pytest.approx(0.05)
    assert c["range_error"]["value"] == pytest.approx(0.1)
    assert c["camera_half_angle"]["value"] == pytest.approx(max(np.abs(ex["true_bearings"])))
    assert c["heading_margin"]["value"] == 0.0  # truth only at the step ends
    # the range model chosen: eps = 0 and relative parts (test_range_model.py)
    rm = c["range_model"]["chosen"]
    assert rm["range_error"] == 0.0 and rm["below"] == pytest.approx(0.1 / 2.1)
    assert c["bounds"]["range_error"] == 0.0
    assert c["bounds"]["range_relative_below"] == pytest.approx(0.15 / 2.1)
    # the direction: robot 2 creeps along +y while heading pi/2 + 0.04 t: from step 2 on the
    # chord leaves [lo - h, hi + h] (h = 0); an independent plain-Python check
    st = mrclam_steps(run, opt)
    h = c["heading_error"]
    outside = 0
    for k in range(st.steps):
        for i in range(run.n):
            dx, dy = st.truth[k + 1, i] - st.truth[k, i]
            if dx == dy == 0:
                continue
            lo, hi = st.headings[k, i]
            a = math.atan2(dy, dx)
            a += 2 * math.pi * math.ceil((lo - h - a) / (2 * math.pi))
            outside += not a <= hi + h
    assert outside == c["direction"]["outside_sector"] == 15


def _excess_oracle(d_meas: float, e: float, a: float, lo: float, hi: float,
                   chord: tuple[float, float]) -> float:
    """Plain Python: the L-infinity distance of ``chord`` from the exact box of the sector
    ``[max(0, d~/(1+e) - a), d~/(1-e) + a] x [lo, hi]`` (its corners and the axis
    directions ``k pi/2`` inside ``[lo, hi]``)."""
    dlo, dhi = max(0.0, d_meas / (1 + e) - a), d_meas / (1 - e) + a
    q = math.pi / 2
    angles = [lo, hi] + [k * q for k in range(math.ceil(lo / q), math.floor(hi / q) + 1)]
    xs = [r * math.cos(t) for r in (dlo, dhi) for t in angles]
    ys = [r * math.sin(t) for r in (dlo, dhi) for t in angles]
    cx, cy = chord
    return max(0.0, min(xs) - cx, cx - max(xs), min(ys) - cy, cy - max(ys))


def test_calibration_finds_the_displacement_error_of_a_marker_off_the_axis(tmp_path, capsys):
    """The motion capture of a marker 5 cm ahead of the axis: robot 2, turning while it
    stands, moves it sideways, out of the box ``[d] (cos, sin)([lo - h, hi + h])``; the
    calibration's ``b`` is the largest L-infinity distance from that box (a plain-Python
    oracle), and with it no chord is outside the model. On the axis itself: ``b = 0``."""
    write_fixture(tmp_path / "axis")
    axis = calibrate_import(read_mrclam(tmp_path / "axis"), ImportOptions(compass_error=0.0),
                            margin=0.5)
    assert axis["displacement_error"]["value"] == 0.0
    assert axis["bounds"]["displacement_error"] == 0.0
    write_fixture(tmp_path / "run", marker_offset=0.05)
    run = read_mrclam(tmp_path / "run")
    opt = ImportOptions(compass_error=0.0)
    c = calibrate_import(run, opt, margin=0.5)
    json.dumps(c)
    st = mrclam_steps(run, opt)
    e, a, h = (c["bounds"]["distance_error"], c["bounds"]["distance_absolute_error"],
               c["heading_error"])
    worst = max(_excess_oracle(st.distances[k, i], e, a, st.headings[k, i, 0] - h,
                               st.headings[k, i, 1] + h,
                               tuple(st.truth[k + 1, i] - st.truth[k, i]))
                for k in range(st.steps) for i in range(run.n))
    b = c["displacement_error"]
    assert worst > 1e-5  # (the model's box is rounded outward: equal up to ulps)
    assert b["value"] == pytest.approx(worst, rel=1e-9) and b["covered"] == 1.0
    assert c["bounds"]["displacement_error"] == pytest.approx(1.5 * b["value"])
    d = c["direction"]
    assert d["displacement_error"] == c["bounds"]["displacement_error"]
    assert d["outside_box"] > 0 and d["outside_model"] == 0
    assert d["largest_outside_box"] == pytest.approx(worst, rel=1e-9)
    # the command line: calibrate, import with the bounds, check-log finds nothing; the same
    # log with b = 0 has the sideways moves as compass findings
    bounds = tmp_path / "bounds.json"
    assert main(["calibrate", str(tmp_path / "run"), "--out", str(bounds)]) == 0
    out = capsys.readouterr().out
    assert "displacement error (direction-free" in out
    assert "direction: 0 of 32 true chords outside the displacement box" in out
    log, bare = tmp_path / "run.jsonl", tmp_path / "bare.jsonl"
    assert main(["import", "mrclam", str(tmp_path / "run"), "--bounds", str(bounds),
                 "--out", str(log)]) == 0
    assert main(["import", "mrclam", str(tmp_path / "run"), "--bounds", str(bounds),
                 "--displacement-error", "0", "--out", str(bare)]) == 0
    head, _ = _lines(log)
    assert head["displacement_error"] == json.loads(bounds.read_text())["bounds"][
        "displacement_error"] > 0
    assert "displacement_error" not in _lines(bare)[0]
    capsys.readouterr()
    assert main(["check-log", str(log)]) == 0
    capsys.readouterr()
    assert main(["check-log", str(bare)]) == 1
    assert "compass beyond its declared bound" in capsys.readouterr().out
    summary = tmp_path / "s.json"
    assert main(["track", str(log), "--use-bearing", "--use-range", "--json",
                 str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0


def test_window_keeps_a_part(tmp_path):
    write_fixture(tmp_path)
    run = window(read_mrclam(tmp_path), 1.0, 3.0)
    assert all(o[0, 0] >= 1.0 and o[-1, 0] <= 3.0 for o in run.odometry)
    assert run.measurements[0][:, 0].tolist() == [1.0, 3.0]


@pytest.mark.skipif(not MRCLAM7.is_dir(), reason="../shared/data/mrclam7 is not present")
def test_mrclam7_import(tmp_path):
    run = read_mrclam(MRCLAM7)
    st = mrclam_steps(run, ImportOptions())
    times = set(st.times.tolist())
    for m in run.measurements:  # every detection inside the span is at a step time
        inside = m[(m[:, 0] > st.times[0]) & (m[:, 0] <= st.times[-1]), 0]
        assert times.issuperset(inside.tolist())
    assert np.all(np.diff(st.times) > 0) and np.all(np.diff(st.times) <= 0.25 + 1e-9)
    assert np.all(st.headings[..., 1] >= st.headings[..., 0])
    err = np.abs(np.angle(np.exp(1j * (st.compass - st.true_heading))))
    assert err.max() <= math.radians(3) + 1e-9


def test_apply_bounds_rebuilds_the_log_around_its_readings(imported):
    from visloc.errors import UserError
    from visloc.logs.bounds import apply_bounds
    from visloc.logs.format import read_log

    _, path, _ = imported
    log = read_log(path)
    new, said = apply_bounds(log, {"distance_error": 0.2, "distance_absolute_error": 0.03,
                                   "heading_margin": math.radians(2),
                                   "camera_half_angle": math.radians(30), "camera_range": 5.0,
                                   "bearing_error": 0.1, "range_error": 3.0})
    assert new.distance_error == 0.2 and new.distance_absolute_error == 0.03
    assert new.heading_error == pytest.approx(math.radians(3 + 2))  # the log's compass + 2
    assert new.sensor.fov == pytest.approx(60.0) and new.sensor.max_range == 5.0
    b, r = new.bearings[3, 0, 2], new.ranges[3, 0, 2]  # step 4: robot 1 sees landmark 3
    assert b[0] <= 0.05 - 0.1 and b[1] >= 0.05 + 0.1 and b == pytest.approx([-0.05, 0.15])
    assert r.tolist() == [0.0, pytest.approx(5.1)]  # 2.1 - 3 clipped at 0
    assert np.isnan(new.bearings[3, 1]).all() and len(said) == 6  # camera bounds: one line
    assert new.displacement_error == 0.0  # the log's own, the file gives none
    assert apply_bounds(log, {"displacement_error": 0.009})[0].displacement_error == 0.009
    log.metadata["source"]["bounds"].pop("range_error")
    with pytest.raises(UserError, match="range_error"):
        apply_bounds(log, {"range_error": 1.0})


def test_track_uses_bounds_learned_elsewhere(imported, capsys):
    """visloc track LOG --bounds FILE: the file's bounds replace the log's (said on the
    first line); containment against the fixture's truth stays 1.0."""
    _, log, tmp = imported
    bounds = tmp / "bounds.json"
    assert main(["calibrate", str(tmp / "run"), "--out", str(bounds)]) == 0
    capsys.readouterr()
    summary = tmp / "s.json"
    assert main(["track", str(log), "--bounds", str(bounds), "--use-bearing", "--use-range",
                 "--json", str(summary)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"using the bounds of {bounds}: distance_error ")
    s = json.loads(summary.read_text())
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0
    assert any("emulated compass" in e or e.startswith("compass:") for e in s["emulated"])
    assert main(["track", str(log), "--bounds", str(tmp / "none.json")]) == 2
    assert "none.json: no such file" in capsys.readouterr().err


def test_a_range_error_beyond_the_reading_clips_at_zero(tmp_path):
    write_fixture(tmp_path / "run")
    log = tmp_path / "run.jsonl"
    bounds = [b if b != "0.2" else "5" for b in BOUNDS]  # range error 5 m > every reading
    assert main(["import", "mrclam", str(tmp_path / "run"), "--out", str(log), *bounds]) == 0
    _, steps = _lines(log)
    assert steps[3]["range"][0][2] == [0.0, pytest.approx(7.1)]


@pytest.mark.skipif(not MRCLAM7.is_dir(), reason="../shared/data/mrclam7 is not present")
def test_mrclam7_calibration_on_the_import_steps():
    c = calibrate_import(read_mrclam(MRCLAM7), cover=0.999)
    ch = c["odometry"]["chosen"]
    assert ch["covered"] == 1.0 and c["direction"]["outside_length"] == 0  # [d] holds all
    assert c["camera_half_angle"]["covered"] >= 0.999
    # the direction fails for some chords, and growing a does not cover them; the
    # direction-free b does: no chord outside the model
    d = c["direction"]
    assert d["outside_box"] > 0 and all(g["outside_box"] > 0 for g in d["grown_a"])
    b = c["displacement_error"]
    assert b["value"] > 0 and b["covered"] == 1.0 and b["samples"] == c["odometry"]["samples"]
    assert d["displacement_error"] == c["bounds"]["displacement_error"] > b["value"]
    assert d["outside_model"] == 0
    assert c["bounds"]["heading_error"] == pytest.approx(
        c["compass_error"] + c["bounds"]["heading_margin"])


def test_each_step_states_the_cameras_axes_at_its_end(imported):
    """A step's ``axis``: the emulated compass at the step's end ± its bound, so it holds
    the true heading at the detections' time (the truth the compass is made from), and it
    is the compass's interval there, not the hull of the step's two ends grown by h."""
    _, log, tmp = imported
    run = read_mrclam(tmp / "run")
    steps = mrclam_steps(run, ImportOptions())
    c = ImportOptions().compass_error
    lg = read_log(log)
    assert lg.axes.shape == (lg.steps, lg.robots, 2)
    assert lg.axes.tobytes() == steps.axes.tobytes()
    true = steps.true_heading[1:]  # (K, n), unwrapped
    lo, hi = lg.axes[..., 0], lg.axes[..., 1]
    turn = 2 * math.pi * np.round((0.5 * (lo + hi) - true) / (2 * math.pi))
    assert ((lo <= true + turn) & (true + turn <= hi)).all()
    assert (hi - lo) == pytest.approx(2 * c)
    assert (hi - lo <= lg.headings[..., 1] - lg.headings[..., 0] + 2 * lg.heading_error).all()
