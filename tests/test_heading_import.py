"""Heading as state end to end: the log's ``initial_headings`` and ``turn`` (read, written,
refused when malformed), ``visloc import mrclam --heading dead-reckoned`` and the turn bound
``visloc calibrate`` measures, on the dataset-format fixture; on mrclam7 when present."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from mrclam_fixture import pose2, write_fixture

from visloc.cli import main
from visloc.errors import UserError
from visloc.logs import read_log, write_log
from visloc.logs.calibrate import calibrate_import
from visloc.logs.mrclam import MrclamRun, read_mrclam
from visloc.logs.mrclam_import import ImportOptions

ROOT = Path(__file__).resolve().parents[1]
MRCLAM7 = ROOT / ".." / "shared" / "data" / "mrclam7"


@pytest.fixture
def reckoned(tmp_path, capsys):
    run = tmp_path / "run"
    write_fixture(run)
    assert main(["calibrate", str(run), "--out", str(tmp_path / "b.json")]) == 0
    log = tmp_path / "dr.jsonl"
    assert main(["import", "mrclam", str(run), "--bounds", str(tmp_path / "b.json"),
                 "--heading", "dead-reckoned", "--out", str(log)]) == 0
    return log, capsys.readouterr().out


def test_the_calibration_measures_the_turn_against_the_angular_velocity(tmp_path):
    """Robot 2 is commanded to stand (w = 0) but turns 0.01 rad per 0.25 s step."""
    write_fixture(tmp_path)
    c = calibrate_import(read_mrclam(tmp_path), ImportOptions(compass_error=0.0), margin=0.5)
    t = c["turns"]["chosen"]
    assert t["e"] == 0.0 and t["a"] == pytest.approx(0.01, rel=1e-9)
    assert c["bounds"]["turn_error"] == pytest.approx(0.015, rel=1e-9)


def test_the_import_writes_initial_headings_turns_and_dead_reckoned_headings(reckoned):
    log, out = reckoned
    assert "initial headings: motion capture at step 0 ± 5°" in out
    lg = read_log(log)
    assert lg.turns is not None and lg.axes is None
    assert lg.turns.shape == (lg.steps, 2, 2)
    b = json.loads((log.parent / "b.json").read_text())["bounds"]
    # robot 2 commanded 0: every turn is [-a, a] with the calibrated a
    assert np.allclose(lg.turns[:, 1], [-b["turn_error"], b["turn_error"]])
    # the headings at step 0 hold the truth, and the dead-reckoned step intervals hold the
    # true heading at both ends of every step (modulo 2 pi)
    true0 = np.array([0.0, math.pi / 2])
    assert np.all((lg.initial_headings[:, 0] <= true0) & (true0 <= lg.initial_headings[:, 1]))
    t = lg.times
    truth2 = pose2(t)[:, 2]
    for k in range(lg.steps):
        lo, hi = lg.headings[k, 1]
        for th in (truth2[k], truth2[k + 1]):
            assert (th - lo) % (2 * math.pi) <= hi - lo + 1e-12
    assert lg.heading_error == pytest.approx(b["heading_margin"])  # no compass part


def test_a_heading_state_log_tracks_and_round_trips(reckoned, tmp_path):
    log, _ = reckoned
    summary = tmp_path / "s.json"
    assert main(["track", str(log), "--use-bearing", "--use-range", "--json",
                 str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0
    assert "initial headings" in s["emulated"][0]
    lg = read_log(log)
    again = read_log(write_log(tmp_path / "again.jsonl", lg))
    assert np.array_equal(again.turns, lg.turns)
    assert np.array_equal(again.initial_headings, lg.initial_headings)


def test_malformed_turns_are_refused(reckoned, tmp_path):
    log, _ = reckoned
    lines = log.read_text().splitlines()
    head, steps = json.loads(lines[0]), [json.loads(x) for x in lines[1:]]

    cases = []
    no_turn = [dict(steps[0]), *steps[1:]]
    del no_turn[0]["turn"]
    cases.append((head, no_turn, "line 2: turn: missing: the header has 'initial_headings'"))
    plain = {k: v for k, v in head.items() if k != "initial_headings"}
    cases.append((plain, steps, "line 2: turn: unexpected: the header has no "
                                "'initial_headings'"))
    inverted = [dict(steps[0], turn=[[0.1, 0.0], [0.0, 0.0]]), *steps[1:]]
    cases.append((head, inverted, "line 2: turn[0]: lower bound above upper bound"))
    short = dict(head, initial_headings=[[0.0, 0.1]])
    cases.append((short, steps, "line 1: initial_headings: expected 2 headings"))
    for h, ss, message in cases:
        path = tmp_path / "bad.jsonl"
        path.write_text("\n".join(json.dumps(x) for x in [h, *ss]) + "\n")
        with pytest.raises(UserError, match=re.escape(message)):
            read_log(path)


def test_dead_reckoning_refuses_backward_motion(tmp_path):
    from visloc.logs.mrclam_import import ImportBounds, mrclam_steps, write_mrclam_log

    t = np.arange(9) * 0.2
    odo = np.column_stack([t, np.where(t < 0.6, 0.1, -0.1), np.zeros(9)])
    gt = np.column_stack([t, np.zeros(9), np.zeros(9), np.zeros(9)])
    run = MrclamRun(str(tmp_path), np.array([1]), (odo,), (np.zeros((0, 4)),), (gt,),
                    np.zeros((0, 5)), np.array([[1, 5]]), np.array([0]))
    opt = ImportOptions(heading="dead-reckoned")
    b = ImportBounds(0.1, 0.01, 0.01, 0.5, 5.0, 0.1, 0.1)
    with pytest.raises(UserError, match="commanded backward .* forward motion only"):
        write_mrclam_log(tmp_path / "x.jsonl", run, mrclam_steps(run, opt), b, opt, None)
    assert not (tmp_path / "x.jsonl").exists()


@pytest.mark.skipif(not MRCLAM7.is_dir(), reason="../shared/data/mrclam7 is not present")
def test_mrclam7_without_a_compass_keeps_the_truth(tmp_path, capsys):
    """The first 120 s of mrclam7, calibrated on itself, no compass: heading as state,
    bearing and range, one wrong reading tolerated: containment 1.0."""
    b = tmp_path / "b.json"
    assert main(["calibrate", str(MRCLAM7), "--end", "120", "--cover", "0.999", "--out",
                 str(b), "--horizons", "none"]) == 0
    log = tmp_path / "m.jsonl"
    assert main(["import", "mrclam", str(MRCLAM7), "--end", "120", "--bounds", str(b),
                 "--heading", "dead-reckoned", "--out", str(log)]) == 0
    s = tmp_path / "s.json"
    assert main(["track", str(log), "--use-bearing", "--use-range", "--outliers", "1",
                 "--json", str(s)]) == 0
    out = json.loads(s.read_text())
    assert out["containment"] == 1.0 and out["empty_boxes"] == 0


def test_bounds_learned_elsewhere_rebuild_the_turns(reckoned, tmp_path, capsys):
    from visloc.logs.bounds import apply_bounds

    log, _ = reckoned
    lg = read_log(log)
    wider, said = apply_bounds(lg, {"turn_error": 0.05, "turn_relative_error": 0.1})
    mid = lg.turns.mean(axis=-1)
    spread = 0.05 + 0.1 * np.abs(mid)
    assert np.all(wider.turns[..., 0] <= mid - spread) and np.all(wider.turns[..., 1] >= mid +
                                                                   spread)
    assert np.allclose(wider.turns, np.stack([mid - spread, mid + spread], -1), atol=1e-12)
    assert said == ["turn_error 2.865 deg, turn_relative_error 0.1"]
    bounds = tmp_path / "wide.json"
    bounds.write_text(json.dumps({"bounds": {"turn_error": 0.05}}))
    assert main(["track", str(log), "--bounds", str(bounds)]) == 0
    assert "turn_error 2.865 deg" in capsys.readouterr().out


def test_export_bag_refuses_headings_kept_as_state(reckoned, tmp_path, capsys):
    pytest.importorskip("rosbags")
    log, _ = reckoned
    assert main(["export-bag", str(log), "--out", str(tmp_path / "bag")]) == 2
    assert "headings kept as state" in capsys.readouterr().err
    assert not (tmp_path / "bag").exists()
