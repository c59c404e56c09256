"""Recorded logs: the format (reader, writer), ``visloc simulate`` / ``visloc track``, CSV, TUM."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.cli import main
from visloc.errors import UserError
from visloc.estimate.config import Estimator
from visloc.logs import Log, LogWriter, read_log, track, write_boxes_csv, write_log, write_tum
from visloc.logs.format import readings_to_strings
from visloc.maps import builtin_environment
from visloc.sim import simulate

DOCS = Path(__file__).resolve().parents[1] / "docs" / "logs.md"


def read_csv_boxes(path: Path, steps: int, n: int) -> tuple[np.ndarray, list[str]]:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    assert len(rows) == (steps + 1) * n
    assert [(int(r[0]), int(r[1])) for r in rows] == [(k, i) for k in range(steps + 1)
                                                       for i in range(n)]
    vals = np.array([[float(v) for v in r[2:6]] for r in rows]).reshape(steps + 1, n, 2, 2)
    return vals, header


# ----------------------------------------------------------------------------- round trip

@pytest.mark.parametrize("env", ["E1", "E2", "E3"])
@pytest.mark.parametrize("mode", ["fixpoint", "paper"])
def test_simulate_then_track_gives_the_boxes_of_a_run(tmp_path, capsys, env, mode):
    n, steps, seed = 4, 8, 5
    log, csv, summ = tmp_path / "run.jsonl", tmp_path / "boxes.csv", tmp_path / "s.json"
    assert main(["simulate", "--env", env, "--robots", str(n), "--steps", str(steps),
                 "--seed", str(seed), "--out", str(log)]) == 0
    assert main(["track", str(log), "--mode", mode, "--out", str(csv),
                 "--json", str(summ)]) == 0
    est = Estimator.paper() if mode == "paper" else Estimator()
    ref = simulate(builtin_environment(env), robots=n, steps=steps, seed=seed, estimator=est)
    boxes, header = read_csv_boxes(csv, steps, n)
    assert header == ["step", "robot", "x_lo", "x_hi", "y_lo", "y_hi", "inside"]
    assert boxes.tobytes() == ref.boxes.tobytes()  # bit for bit
    got, want = json.loads(summ.read_text()), ref.summary()
    got.pop("iteration_ms"), want.pop("iteration_ms")
    assert got == want
    assert got["containment"] == 1.0
    # and visloc run prints the same figures
    run_json = tmp_path / "run.json"
    assert main(["run", "--env", env, "--robots", str(n), "--steps", str(steps), "--seed",
                 str(seed), "--mode", mode, "--json", str(run_json)]) == 0
    r = json.loads(run_json.read_text())
    r.pop("iteration_ms")
    assert r == got


def test_round_trip_with_faults_and_missing_readings(tmp_path, capsys):
    """Injected faults (flips, missing readings as ".", odometry faults, a kidnap) are in the
    log; replaying it gives the boxes and the summary of the faulty run."""
    from visloc.sim.faults import Faults, Kidnap

    log, summ = tmp_path / "f.jsonl", tmp_path / "s.json"
    flags = ["--flip-rate", "0.05", "--miss-rate", "0.2", "--odometry-fault", "0.05:0.05",
             "--kidnap", "4:1:1.5"]
    assert main(["simulate", "--env", "E2", "--robots", "5", "--steps", "10", "--seed", "3",
                 "--out", str(log), *flags]) == 0
    lg = read_log(log)
    assert lg.missing.any() and ".\"" in log.read_text()  # readings written as "."
    assert lg.faults["kidnap"] == {"step": 4, "robot": 1, "metres": 1.5}
    assert main(["track", str(log), "--json", str(summ)]) == 0
    faults = Faults(flip_rate=0.05, miss_rate=0.2, odometry_fault=0.05, odometry_rate=0.05,
                    kidnap=Kidnap(4, 1, 1.5))
    ref = simulate(builtin_environment("E2"), robots=5, steps=10, seed=3, faults=faults)
    res = track(lg, builtin_environment("E2"))
    assert res.boxes.tobytes() == ref.boxes.tobytes()
    assert lg.truth.tobytes() == ref.truth.tobytes()
    got, want = json.loads(summ.read_text()), ref.summary()
    got.pop("iteration_ms"), want.pop("iteration_ms")
    assert got == want and got["faults"]["counts"]["kidnaps"] == 1


def test_track_reports_the_events_of_the_prediction_as_run_does(tmp_path, capsys):
    """Events raised inside ``predict`` (a prior emptying a wrong box, the re-initialisation
    that follows) are reported by ``track`` exactly as by a simulated run of the same
    readings (before: only ``Team.update``'s events were kept, 7 of 15 here)."""
    from visloc.sim.faults import Faults

    log = tmp_path / "o.jsonl"
    assert main(["simulate", "--env", "E1", "--robots", "6", "--steps", "120", "--seed", "0",
                 "--odometry-fault", "0.3:0.05", "--out", str(log)]) == 0
    env = builtin_environment("E1")
    ref = simulate(env, robots=6, steps=120, seed=0,
                   faults=Faults(odometry_fault=0.3, odometry_rate=0.05))
    res = track(read_log(log), env)
    assert res.boxes.tobytes() == ref.boxes.tobytes()
    in_predict = [e for e in ref.events if e.cause == "prior" or e.kind == "reinitialised"]
    assert in_predict  # the case this test is about: a prior empties a box in predict
    assert res.events == ref.events
    assert res.summary()["events"] == ref.summary()["events"]


def test_track_api_matches_simulate_and_options(tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    assert main(["simulate", "--env", "E1", "--robots", "3", "--steps", "6", "--seed", "2",
                 "--errors", "bounds", "--out", str(log)]) == 0
    lg = read_log(log)
    assert lg.env == "E1" and lg.metadata["seed"] == 2 and lg.metadata["errors"] == "bounds"
    env = builtin_environment("E1")
    for est in (Estimator(priors="region", window=2), Estimator(priors="none")):
        ref = simulate(env, robots=3, steps=6, seed=2, errors="bounds", estimator=est)
        res = track(lg, env, est)
        assert res.boxes.tobytes() == ref.boxes.tobytes()
    ref = simulate(env, robots=3, steps=6, seed=2, errors="bounds", visibility=False)
    res = track(lg, env, visibility=False)
    assert res.boxes.tobytes() == ref.boxes.tobytes()
    assert res.summary()["mode"] == "odometry"


def test_log_reads_back_and_rewrites_identically(tmp_path, capsys):
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    assert main(["simulate", "--env", "E2", "--robots", "3", "--steps", "5", "--out",
                 str(a)]) == 0
    lg = read_log(a)
    assert lg.robots == 3 and lg.steps == 5 and lg.truth.shape == (6, 3, 2)
    assert lg.readings.dtype == np.int8 and lg.readings.shape == (5, 3, 3)
    write_log(b, lg)
    assert b.read_bytes() == a.read_bytes()


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
coordinate = st.floats(-5e5, 5e5)  # a log's coordinates are at most 1,000 km


@st.composite
def logs(draw) -> Log:
    n, k = draw(st.integers(1, 4)), draw(st.integers(0, 4))
    lo = np.array(draw(st.lists(coordinate, min_size=2 * n, max_size=2 * n))).reshape(n, 2)
    width = np.array(draw(st.lists(st.floats(0, 5e5), min_size=2 * n, max_size=2 * n)))
    boxes = np.stack([lo, lo + width.reshape(n, 2)], axis=-1)
    boxes[..., 1] = np.where(np.isfinite(boxes[..., 1]), boxes[..., 1], boxes[..., 0])
    dist = draw(st.lists(st.floats(0, 1e6), min_size=k * n, max_size=k * n))
    head = draw(st.lists(finite, min_size=k * n, max_size=k * n))
    reads = np.array(draw(st.lists(st.sampled_from([-1, 0, 1]), min_size=k * n * n,
                                   max_size=k * n * n)), dtype=np.int8).reshape(k, n, n)
    for m in reads:
        np.fill_diagonal(m, 1)
    truth = None
    if draw(st.booleans()):
        truth = np.array(draw(st.lists(coordinate, min_size=(k + 1) * n * 2,
                                       max_size=(k + 1) * n * 2))).reshape(k + 1, n, 2)
        frac = np.array(draw(st.lists(st.floats(0, 1), min_size=2 * n, max_size=2 * n)))
        truth[0] = boxes[..., 0] + frac.reshape(n, 2) * (boxes[..., 1] - boxes[..., 0])
    times = np.cumsum(draw(st.lists(st.floats(1e-3, 10), min_size=k + 1, max_size=k + 1))) \
        if draw(st.booleans()) else None
    meta = draw(st.dictionaries(st.sampled_from(["seed", "robot", "note"]),
                                st.integers() | st.text(max_size=5)))
    return Log(draw(st.floats(0, 0.99)), draw(st.floats(0, 3.14)), boxes,
               np.array(dist).reshape(k, n), np.array(head).reshape(k, n), reads,
               truth=truth, times=times, env=draw(st.sampled_from([None, "E1", "m/a b.json"])),
               metadata=meta)


@settings(max_examples=40, deadline=None)
@given(logs())
def test_write_then_read_gives_the_same_log(tmp_path_factory, log):
    path = tmp_path_factory.mktemp("w") / "log.jsonl"
    write_log(path, log)
    back = read_log(path)
    for name in ("initial_boxes", "distances", "headings", "readings", "truth", "times"):
        a, b = getattr(log, name), getattr(back, name)
        assert (a is None and b is None) or a.tobytes() == b.tobytes(), name
    assert (back.distance_error, back.heading_error) == (log.distance_error, log.heading_error)
    assert back.env == log.env and back.metadata == log.metadata


# ----------------------------------------------------------------------------- malformed logs

N = 3


def tiny_lines() -> list[dict]:
    """A valid 3-robot, 2-step log in E1 (the docs' worked example without time)."""
    header = {"format": "visloc-log", "version": 1, "robots": N, "distance_error": 0.01,
              "heading_error": 0.017453292519943295,
              "initial_boxes": [[[2.5, 3.5], [4.5, 5.5]], [[5.5, 6.5], [4.5, 5.5]],
                                [[2.5, 3.5], [2.0, 3.0]]],
              "env": "E1", "truth": [[3.0, 5.0], [6.0, 5.0], [3.0, 2.5]]}
    s1 = {"step": 1, "distance": [0.201, 0.199, 0.2], "heading": [1.5708, 3.1416, 0.0],
          "visibility": ["101", "011", "111"], "truth": [[3.0, 5.2], [5.8, 5.0], [3.2, 2.5]]}
    s2 = {"step": 2, "distance": [0.2, 0.2005, 0.1998], "heading": [1.5705, 3.1412, 0.0003],
          "visibility": ["101", "011", "111"], "truth": [[3.0, 5.4], [5.6, 5.0], [3.4, 2.5]]}
    return [header, s1, s2]


def dump(lines: list) -> str:
    return "".join((json.dumps(x) if not isinstance(x, str) else x) + "\n" for x in lines)


def edit(line: int, **changes):
    """A mutation of tiny_lines(): set fields on line ``line`` (1-based; value None deletes)."""
    def f(lines):
        obj = lines[line - 1]
        for k, v in changes.items():
            if v is None:
                obj.pop(k)
            else:
                obj[k] = v
        return dump(lines)
    return f


def raw(line: int, text: str):
    def f(lines):
        lines[line - 1] = text
        return dump(lines)
    return f


def patch(line: int, old: str, new: str):
    """Replace text in line ``line`` as dumped (for what JSON cannot say: NaN, 1e999, ...)."""
    def f(lines):
        text = json.dumps(lines[line - 1])
        assert old in text
        lines[line - 1] = text.replace(old, new)
        return dump(lines)
    return f


def with_time(header, s1, s2):
    def f(lines):
        for obj, t in zip(lines, (header, s1, s2), strict=True):
            if t is not None:
                obj["time"] = t
        return dump(lines)
    return f


MALFORMED = [
    # (id, mutation, line, field or text expected after "line k: ")
    ("bad-json", raw(3, '{"step": 2, "distance": [0.2, 0.2 0.2]}'), 3, "invalid JSON at column"),
    ("trailing-garbage", raw(2, json.dumps(tiny_lines()[1]) + " x"), 2, "invalid JSON"),
    ("header-list", raw(1, "[1, 2]"), 1, "expected the header object"),
    ("no-format", edit(1, format=None), 1, "format: missing"),
    ("wrong-format", edit(1, format="rosbag"), 1, "format: expected 'visloc-log'"),
    ("no-version", edit(1, version=None), 1, "version: missing"),
    ("version-3", edit(1, version=3), 1, "version: unsupported version 3 (this visloc reads "
     "version 1 or 2)"),
    ("version-string", edit(1, version="1"), 1, "version: unsupported version"),
    ("no-robots", edit(1, robots=None), 1, "robots: missing"),
    ("robots-0", edit(1, robots=0), 1, "robots: expected an integer >= 1"),
    ("robots-bool", edit(1, robots=True), 1, "robots: expected an integer >= 1"),
    ("robots-mismatch", edit(1, robots=4), 1, "initial_boxes: expected 4 boxes"),
    ("no-distance-error", edit(1, distance_error=None), 1, "distance_error: missing"),
    ("distance-error-1", edit(1, distance_error=1.0), 1, "distance_error: expected"),
    ("distance-error-str", edit(1, distance_error="1%"), 1, "distance_error: expected a number"),
    ("heading-error-neg", edit(1, heading_error=-0.1), 1, "heading_error: expected"),
    ("heading-error-nan", patch(1, "0.017453292519943295", "NaN"), 1,
     "heading_error: expected a finite number"),
    ("boxes-inverted", edit(1, initial_boxes=[[[2.5, 3.5], [4.5, 5.5]], [[6.5, 5.5], [4.5, 5.5]],
                                              [[2.5, 3.5], [2.0, 3.0]]]),
     1, "initial_boxes[1][0]: lower bound above upper bound"),
    ("boxes-shape", edit(1, initial_boxes=[[[2.5, 3.5], [4.5, 5.5]], [[5.5, 6.5]],
                                           [[2.5, 3.5], [2.0, 3.0]]]), 1, "initial_boxes[1]:"),
    ("boxes-null", edit(1, initial_boxes=[[[2.5, 3.5], [4.5, 5.5]], [[5.5, 6.5], [4.5, None]],
                                          [[2.5, 3.5], [2.0, 3.0]]]),
     1, "initial_boxes[1][1][1]: expected a number"),
    ("env-number", edit(1, env=3), 1, "env: expected a built-in name or a map path"),
    ("header-truth-short", edit(1, truth=[[3.0, 5.0]]), 1, "truth: expected 3 points"),
    ("header-truth-point", edit(1, truth=[[3.0, 5.0], [6.0], [3.0, 2.5]]), 1,
     "truth[1]: expected a point [x, y]"),
    ("faults-list", edit(1, faults=[1]), 1, "faults: expected an object"),
    ("faults-kidnap", edit(1, faults={"kidnap": {"step": 2, "robot": 3}}), 1,
     "faults.kidnap: expected"),
    ("dup-field", raw(2, '{"step": 1, "step": 1}'), 2, "step: duplicate field"),
    ("step-list", raw(2, "[1]"), 2, "expected a step object"),
    ("unknown-field", edit(2, visibilty=["101", "011", "111"]), 2, "visibilty: unknown field"),
    ("no-step", edit(2, step=None), 2, "step: missing"),
    ("step-skip", edit(3, step=3), 3, "step: expected 2"),
    ("step-float", edit(2, step=1.0), 2, "step: expected 1"),
    ("step-zero", edit(2, step=0), 2, "step: expected 1"),
    ("no-distance", edit(2, distance=None), 2, "distance: missing"),
    ("distance-short", edit(2, distance=[0.2, 0.2]), 2, "distance: expected 3 numbers"),
    ("distance-str", edit(2, distance=[0.2, "0.2", 0.2]), 2, "distance[1]: expected a number"),
    ("distance-bool", edit(2, distance=[0.2, 0.2, True]), 2, "distance[2]: expected a number"),
    ("distance-neg", edit(3, distance=[0.2, -0.001, 0.2]), 3,
     "distance[1]: a measured distance must be >= 0"),
    ("distance-inf", patch(2, "0.199", "Infinity"), 2, "distance[1]: expected a finite number"),
    ("distance-minus-inf", patch(2, "0.199", "-Infinity"), 2,
     "distance[1]: expected a finite number"),
    ("distance-overflow", patch(2, "0.199", "1e999"), 2, "distance[1]: expected a finite number"),
    ("distance-bigint", patch(2, "0.199", "1" + "0" * 400), 2,
     "distance[1]: expected a finite number"),
    ("heading-nan", patch(3, "3.1412", "NaN"), 3, "heading[1]: expected a finite number"),
    ("heading-long", edit(2, heading=[0.0, 0.0, 0.0, 0.0]), 2, "heading: expected 3 numbers"),
    ("vis-count", edit(2, visibility=["101", "011"]), 2, "visibility: expected 3 strings"),
    ("vis-length", edit(3, visibility=["101", "0111", "111"]), 3,
     "visibility[1]: expected 3 characters"),
    ("vis-char", edit(3, visibility=["101", "011", "1x1"]), 3, "visibility[2][1]: expected '1'"),
    ("vis-space", edit(3, visibility=["101", "0 1", "111"]), 3, "visibility[1][1]:"),
    ("vis-unicode", edit(2, visibility=["101", "0é1", "111"]), 2, "visibility[1][1]:"),
    ("vis-number", edit(2, visibility=["101", 11, "111"]), 2, "visibility[1]: expected a string"),
    ("vis-bools", edit(2, visibility=[[1, 0, 1], [0, 1, 1], [1, 1, 1]]), 2,
     "visibility[0]: expected a string"),
    ("truth-missing", edit(3, truth=None), 3, "truth: missing"),
    ("truth-unexpected", lambda ls: edit(2, truth=None)(
        [{k: v for k, v in ls[0].items() if k != "truth"}, *ls[1:]]), 3, "truth: unexpected"),
    ("truth-nan", patch(2, "[5.8, 5.0]", "[5.8, NaN]"), 2, "truth[1][1]: expected a finite number"),
    ("time-missing", with_time(0.0, 0.5, None), 3, "time: missing"),
    ("time-unexpected", with_time(None, 0.5, 1.0), 2, "time: unexpected"),
    ("time-not-increasing", with_time(0.0, 0.5, 0.5), 3, "time: times must increase"),
    ("time-string", with_time(0.0, "0.5", 1.0), 2, "time: expected a number"),
    ("empty-line", lambda ls: dump(ls[:2]) + "\n" + dump(ls[2:]), 3, "empty line"),
    ("empty-file", lambda ls: "", 1, "empty file"),
    ("blank-header", lambda ls: "   \n" + dump(ls[1:]), 1, "empty line"),
]


@pytest.mark.parametrize("mutation,line,expected", [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_log_one_line_naming_file_line_field(tmp_path, capsys, mutation, line,
                                                       expected):
    path = tmp_path / "bad.jsonl"
    path.write_text(mutation(tiny_lines()), encoding="utf-8")
    with pytest.raises(UserError) as exc:
        read_log(path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: line {line}: "), msg
    assert expected in msg, msg
    # the command line says the same in one line, exit code 2
    assert main(["track", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"visloc track: error: {msg}\n"


def test_non_utf8_and_bom_lines(tmp_path):
    good = dump(tiny_lines()).encode()
    path = tmp_path / "bad.jsonl"
    lines = good.split(b"\n")
    path.write_bytes(b"\n".join([lines[0], b'{"step": 1, "x": "\xff"}', *lines[2:]]))
    with pytest.raises(UserError, match=re.escape(f"{path}: line 2: not UTF-8 text")):
        read_log(path)
    path.write_bytes(b"\xef\xbb\xbf" + good)
    with pytest.raises(UserError, match=re.escape(f"{path}: line 1: invalid JSON")):
        read_log(path)


def test_missing_file_directory_and_no_env(tmp_path, capsys):
    assert main(["track", str(tmp_path / "nope.jsonl")]) == 2
    assert capsys.readouterr().err.strip().endswith("nope.jsonl: no such file")
    assert main(["track", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    lines = tiny_lines()
    del lines[0]["env"]
    path = tmp_path / "noenv.jsonl"
    path.write_text(dump(lines))
    assert main(["track", str(path)]) == 2
    assert "the header has no 'env'" in capsys.readouterr().err
    assert main(["track", str(path), "--env", "E1"]) == 0
    lines = tiny_lines()
    lines[0]["env"] = "maps/missing.json"
    path.write_text(dump(lines))
    assert main(["track", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: line 1: env: map file {tmp_path / 'maps' / 'missing.json'} does not exist" \
        in err


def test_crlf_line_endings_are_accepted(tmp_path):
    path = tmp_path / "crlf.jsonl"
    path.write_bytes(dump(tiny_lines()).replace("\n", "\r\n").encode())
    assert read_log(path).steps == 2


# ----------------------------------------------------------------------------- readings

def test_readings_matrix_with_missing_and_diagonal_ignored(tmp_path):
    lines = tiny_lines()
    lines[1]["visibility"] = ["0.0", "11.", ".0."]
    lines[2]["visibility"] = [".11", "101", "110"]  # only the diagonal is odd: ignored
    path = tmp_path / "m.jsonl"
    path.write_text(dump(lines))
    lg = read_log(path)
    assert lg.readings.dtype == np.int8
    assert lg.readings[0].tolist() == [[1, -1, 0], [1, 1, -1], [-1, 0, 1]]
    assert lg.readings[1].tolist() == [[1, 1, 1], [1, 1, 1], [1, 1, 1]]
    assert lg.missing.tolist() == [True, False]
    v2 = lg.visibility(2)
    assert v2.dtype == bool and v2.all()
    assert lg.visibility(1).dtype == np.int8
    assert readings_to_strings(lg.readings[0]) == ["1.0", "11.", ".01"]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6).flatmap(lambda n: st.lists(
    st.lists(st.sampled_from("10."), min_size=n, max_size=n).map("".join),
    min_size=n, max_size=n)))
def test_visibility_strings_round_trip(strings):
    """Parsing then writing gives the strings back, except the diagonal (written "1")."""
    from visloc.logs.format import _visibility

    n = len(strings)
    m = _visibility(strings, n)
    code = {"1": 1, "0": 0, ".": -1}
    want = [[1 if i == j else code[c] for j, c in enumerate(s)] for i, s in enumerate(strings)]
    assert m.tolist() == want
    assert _visibility(readings_to_strings(m), n).tolist() == want


def test_replay_with_missing_readings(tmp_path):
    """All readings missing = no update: the boxes of odometry alone (no prior)."""
    lines = tiny_lines()
    for s in lines[1:]:
        s["visibility"] = ["...", "...", "..."]
    path = tmp_path / "m.jsonl"
    path.write_text(dump(lines))
    lg = read_log(path)
    env = builtin_environment("E1")
    est = Estimator(priors="none")
    res = track(lg, env, est)
    odo = track(lg, env, est, visibility=False)
    assert res.boxes.tobytes() == odo.boxes.tobytes()
    # one pair missing: the truth stays inside
    lines = tiny_lines()
    lines[1]["visibility"] = ["1.1", ".11", "111"]
    path.write_text(dump(lines))
    assert track(read_log(path), env).contained.all()


# ----------------------------------------------------------------------------- outputs

def test_csv_and_tum_contents_exactly(tmp_path):
    boxes = np.array([[[[0.0, 1.0], [2.0, 3.5]], [[-1.5, -0.5], [0.1, 0.30000000000000004]]],
                      [[[0.25, 1.0], [2.0, 3.0]], [[-1.0, 1.0], [1e-300, 2.0]]]])
    truth = np.array([[[0.5, 3.0], [-1.0, 0.2]], [[1.5, 2.5], [0.0, 0.0]]])
    csv = write_boxes_csv(tmp_path / "b.csv", boxes, truth=truth)
    assert csv.read_text() == (
        "step,robot,x_lo,x_hi,y_lo,y_hi,inside\n"
        "0,0,0.0,1.0,2.0,3.5,1\n"
        "0,1,-1.5,-0.5,0.1,0.30000000000000004,1\n"
        "1,0,0.25,1.0,2.0,3.0,0\n"
        "1,1,-1.0,1.0,1e-300,2.0,0\n")
    write_boxes_csv(tmp_path / "n.csv", boxes)
    assert (tmp_path / "n.csv").read_text().splitlines()[:2] == [
        "step,robot,x_lo,x_hi,y_lo,y_hi", "0,0,0.0,1.0,2.0,3.5"]
    paths = write_tum(tmp_path / "tum", boxes, truth=truth)
    assert [p.name for p in paths] == ["robot_00.tum", "robot_01.tum", "truth_00.tum",
                                       "truth_01.tum"]
    head = "# timestamp tx ty tz qx qy qz qw\n"
    assert paths[0].read_text() == head + "0 0.5 2.75 0 0 0 0 1\n1 0.625 2.5 0 0 0 0 1\n"
    assert paths[1].read_text() == head + "0 -1.0 0.2 0 0 0 0 1\n1 0.0 1.0 0 0 0 0 1\n"
    assert paths[3].read_text() == head + "0 -1.0 0.2 0 0 0 0 1\n1 0.0 0.0 0 0 0 0 1\n"
    with pytest.raises(UserError, match="robot_00.tum: file exists"):
        write_tum(tmp_path / "tum", boxes, times=[10.0, 10.5])
    write_tum(tmp_path / "tum", boxes, times=[10.0, 10.5], force=True)
    assert paths[0].read_text() == head + "10.0 0.5 2.75 0 0 0 0 1\n10.5 0.625 2.5 0 0 0 0 1\n"
    assert not paths[2].exists() or paths[2].read_text().startswith(head + "0 ")  # untouched


def test_track_outputs_on_a_tiny_log(tmp_path, capsys):
    lines = tiny_lines()
    path = tmp_path / "tiny.jsonl"
    path.write_text(dump(lines))
    out, tum, js = tmp_path / "b.csv", tmp_path / "tum", tmp_path / "s.json"
    assert main(["track", str(path), "--out", str(out), "--tum", str(tum), "--json",
                 str(js)]) == 0
    text = capsys.readouterr().out
    assert "containment     100.000 %" in text and "seed none" in text
    res = track(read_log(path), builtin_environment("E1"))
    boxes, header = read_csv_boxes(out, 2, N)
    assert header[-1] == "inside"
    assert boxes.tobytes() == res.boxes.tobytes()
    assert all(r.endswith(",1") for r in out.read_text().splitlines()[1:])
    centres = 0.5 * (res.boxes[..., 0] + res.boxes[..., 1])
    for i in range(N):
        rows = (tum / f"robot_{i:02d}.tum").read_text().splitlines()
        assert rows[0].startswith("#")
        got = np.array([[float(v) for v in r.split()] for r in rows[1:]])
        assert got[:, 0].tolist() == [0, 1, 2]
        assert got[:, 1:3].tobytes() == centres[:, i].tobytes()
        assert got[:, 3:].tolist() == [[0, 0, 0, 0, 1]] * 3
        truth = np.array([[float(v) for v in r.split()[1:3]]
                          for r in (tum / f"truth_{i:02d}.tum").read_text().splitlines()[1:]])
        assert truth.tolist() == [lines[k]["truth"][i] for k in range(3)]
    s = json.loads(js.read_text())
    assert s["seed"] is None and s["containment"] == 1.0 and s["steps"] == 2
    # outputs exist now: refused without --force, unchanged
    before = out.read_text()
    assert main(["track", str(path), "--out", str(out)]) == 2
    assert "file exists; not overwriting it (use --force)" in capsys.readouterr().err
    assert out.read_text() == before
    assert main(["track", str(path), "--tum", str(tum)]) == 2
    assert "robot_00.tum: file exists" in capsys.readouterr().err
    assert main(["track", str(path), "--out", str(out), "--tum", str(tum), "--force"]) == 0


def test_track_without_truth(tmp_path, capsys):
    lines = tiny_lines()
    for obj in lines:
        obj.pop("truth")
    path = tmp_path / "nt.jsonl"
    path.write_text(dump(lines))
    out, js, tum = tmp_path / "b.csv", tmp_path / "s.json", tmp_path / "tum"
    assert main(["track", str(path), "--out", str(out), "--json", str(js), "--tum",
                 str(tum)]) == 0
    text = capsys.readouterr().out
    assert "containment" not in text and "errors as recorded" in text
    assert "average width" in text and "final width" in text
    assert out.read_text().splitlines()[0] == "step,robot,x_lo,x_hi,y_lo,y_hi"
    s = json.loads(js.read_text())
    assert s["containment"] is None and math.isfinite(s["avg_width_x_cm"])
    # without truth the verdict never claims tracking: it says what the data can
    assert s["success"] is None and s["verdict"] == "consistent" and s["widths_rule"]
    verdict = [t for t in text.splitlines() if "verdict" in t][0]
    assert verdict == ("  verdict         consistent: no box emptied, no robot flagged; both "
                       "final widths within 110 cm; tracking not known (no truth to check the "
                       "boxes against)")
    assert sorted(p.name for p in tum.iterdir()) == ["robot_00.tum", "robot_01.tum",
                                                     "robot_02.tum"]


def test_output_paths_checked_before_any_work(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    cases = [
        (["--out", str(tmp_path / "nodir" / "b.csv")], "--out", "does not exist"),
        (["--out", str(tmp_path)], "--out", "is a directory"),
        (["--json", str(bad / "s.json")], "--json", "is not a directory"),
        (["--tum", str(bad)], "--tum", "exists and is not a directory"),
        (["--tum", str(tmp_path / "a" / "b")], "--tum", "does not exist"),
    ]
    if Path("/proc").is_dir():
        cases.append((["--out", "/proc/b.csv"], "--out", "cannot write in /proc"))
    for opts, option, text in cases:
        # the log is malformed: an output error first proves the outputs are checked first
        assert main(["track", str(bad), *opts]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"visloc track: error: {option} ")
        assert text in err
    assert main(["simulate", "--robots", "2", "--steps", "1", "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_simulate_never_overwrites_and_writes_atomically(tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    log.write_text("mine\n")
    assert main(["simulate", "--robots", "2", "--steps", "3", "--out", str(log)]) == 2
    assert "file exists; not overwriting it (use --force)" in capsys.readouterr().err
    assert log.read_text() == "mine\n"
    assert main(["simulate", "--robots", "2", "--steps", "3", "--out", str(log),
                 "--force"]) == 0
    assert read_log(log).steps == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.jsonl"]  # no temp file left
    # a writer that fails half way leaves nothing behind
    new = tmp_path / "new.jsonl"
    with pytest.raises(ValueError, match="distance: expected 2 numbers"):
        with LogWriter(new, distance_error=0.01, heading_error=0.01,
                       initial_boxes=np.zeros((2, 2, 2))) as w:
            w.write_step([0.1, 0.1], [0.0, 0.0], np.ones((2, 2), bool))
            w.write_step([0.1], [0.0, 0.0], np.ones((2, 2), bool))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.jsonl"]


def test_writer_refuses_what_the_reader_would(tmp_path):
    kw = dict(distance_error=0.01, heading_error=0.01, initial_boxes=np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="metadata: 'env' is a header field"):
        LogWriter(tmp_path / "a.jsonl", metadata={"env": "E1"}, **kw)
    with pytest.raises(ValueError, match=r"distance_error: expected a relative bound"):
        LogWriter(tmp_path / "a.jsonl", **{**kw, "distance_error": 2.0})
    with LogWriter(tmp_path / "a.jsonl", **kw) as w:
        with pytest.raises(ValueError, match=r"distance\[0\]: a measured distance"):
            w.write_step([-0.1, 0.1], [0.0, 0.0], np.ones((2, 2), bool))
        with pytest.raises(ValueError, match=r"heading\[1\]: expected a finite number"):
            w.write_step([0.1, 0.1], [0.0, np.nan], np.ones((2, 2), bool))
        w.write_step([0.1, 0.1], [0.0, 0.0], np.array([[1, -1], [0, 1]]))
        with pytest.raises(ValueError, match="truth: unexpected"):  # none on step 1
            w.write_step([0.1, 0.1], [0.0, 0.0], np.ones((2, 2), bool), truth=np.zeros((2, 2)))
    lg = read_log(tmp_path / "a.jsonl")
    assert lg.steps == 1 and lg.readings[0].tolist() == [[1, -1], [0, 1]]


def test_env_path_is_relative_to_the_log(tmp_path, capsys, monkeypatch):
    (tmp_path / "maps").mkdir()
    (tmp_path / "logs").mkdir()
    assert main(["env", "export", "E1", str(tmp_path / "maps" / "e1.json")]) == 0
    log = tmp_path / "logs" / "run.jsonl"
    assert main(["simulate", "--env", str(tmp_path / "maps" / "e1.json"), "--robots", "2",
                 "--steps", "3", "--out", str(log)]) == 0
    assert read_log(log).env == "../maps/e1.json"
    monkeypatch.chdir(tmp_path / "maps")  # somewhere else
    js = tmp_path / "s.json"
    assert main(["track", str(log), "--json", str(js)]) == 0
    ref = simulate(builtin_environment("E1"), robots=2, steps=3, seed=0)
    got, want = json.loads(js.read_text()), ref.summary()
    for key in ("avg_width_x_cm", "final_width_y_cm", "containment"):
        assert got[key] == want[key]


def test_log_dataclass_checks_shapes():
    z = np.zeros((1, 2, 2))
    Log(0.01, 0.01, z, np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((0, 1, 1)))
    with pytest.raises(ValueError, match="headings: expected shape"):
        Log(0.01, 0.01, z, np.zeros((2, 1)), np.zeros((1, 1)), np.zeros((2, 1, 1)))
    with pytest.raises(ValueError, match="readings: entries must be"):
        Log(0.01, 0.01, z, np.zeros((1, 1)), np.zeros((1, 1)), np.full((1, 1, 1), 3))
    with pytest.raises(ValueError, match="truth: expected shape"):
        Log(0.01, 0.01, z, np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1, 1)),
            truth=np.zeros((1, 1, 2)))


# ----------------------------------------------------------------------------- docs

def docs_block(info: str) -> list[str]:
    text = DOCS.read_text(encoding="utf-8")
    blocks = re.findall(rf"```{info}\n(.*?)```", text, flags=re.S)
    assert blocks, f"no ```{info} block in {DOCS}"
    return blocks


def test_docs_worked_example_parses_and_replays(tmp_path, capsys):
    path = tmp_path / "example.jsonl"
    path.write_text(docs_block("jsonl")[0], encoding="utf-8")
    lg = read_log(path)
    assert lg.robots == 3 and lg.steps == 2 and lg.env == "E1"
    assert lg.metadata == {"robot_names": ["ada", "bob", "cy"]}
    assert lg.times.tolist() == [0.0, 0.5, 1.0]
    assert lg.readings[0].tolist() == [[1, 0, 1], [0, 1, 1], [1, 1, 1]]
    # its readings are the true visibility of its truth, and the boxes keep the truth
    from visloc.sim import true_visibility

    env = builtin_environment("E1")
    for k in range(3):
        vis = true_visibility(lg.truth[k], env.obstacle_edges)
        if k:
            assert (lg.readings[k - 1] == vis).all()
    res = track(lg, env)
    assert res.contained.all() and not res.events
    # the CSV and TUM excerpts shown in the docs
    out, tum = tmp_path / "b.csv", tmp_path / "tum"
    assert main(["track", str(path), "--out", str(out), "--tum", str(tum)]) == 0
    text = DOCS.read_text(encoding="utf-8")
    csv_excerpt = re.search(r"```\n(step,robot,.*?)```", text, flags=re.S).group(1)
    assert out.read_text().startswith(csv_excerpt)
    tum_excerpt = re.search(r"```\n(# timestamp .*?)```", text, flags=re.S).group(1)
    assert (tum / "robot_00.tum").read_text().startswith(tum_excerpt)


def test_docs_commands_run(tmp_path, capsys, monkeypatch):
    """The ``$ visloc ...`` examples of docs/logs.md, in order, in one directory."""
    monkeypatch.chdir(tmp_path)
    text = DOCS.read_text(encoding="utf-8")
    # each command, and the exit status shown after it ("(exit status 1)"), else 0
    found = re.findall(r"^\$ visloc (.*)\n((?:(?!\$ |```).*\n)*)", text, flags=re.M)
    cmds = [(c, int(m.group(1)) if (m := re.search(r"^\(exit status (\d+)\)$", shown,
                                                  flags=re.M)) else 0)
            for c, shown in found]
    assert any(c.startswith("simulate") for c, _ in cmds) and any(c.startswith("track")
                                                                 for c, _ in cmds)
    assert any(code == 1 for c, code in cmds if c.startswith("check-log"))
    for c, code in cmds:
        assert main(c.split()) == code, c
    assert (tmp_path / "boxes.csv").exists() and (tmp_path / "tum" / "robot_03.tum").exists()


# ----------------------------------------------------------------------------- output policy

def test_track_never_writes_over_its_inputs(tmp_path, capsys):
    """Issue 26: ``track same.jsonl --out same.jsonl --force`` replaced the log with the CSV.
    An input is never an output, under any of its names, whatever --force."""
    import os

    path = tmp_path / "same.jsonl"
    path.write_text(dump(tiny_lines()))
    before = path.read_text()
    link = tmp_path / "link.csv"
    os.symlink(path, link)
    for opt, target in (("--out", path), ("--json", path), ("--out", link),
                        ("--out", tmp_path / "sub" / ".." / "same.jsonl")):
        if opt == "--out" and "sub" in str(target):
            (tmp_path / "sub").mkdir(exist_ok=True)
        assert main(["track", str(path), opt, str(target), "--force"]) == 2
        err = capsys.readouterr().err.strip()
        assert err == (f"visloc track: error: {opt} {target}: is an input of this command "
                       f"({path}); write the output to another file")
        assert path.read_text() == before
    mp = tmp_path / "map.json"
    assert main(["env", "export", "E1", str(mp)]) == 0
    map_before = mp.read_text()
    assert main(["track", str(path), "--env", str(mp), "--json", str(mp), "--force"]) == 2
    assert "is an input of this command" in capsys.readouterr().err
    assert mp.read_text() == map_before
    both = tmp_path / "both.txt"  # two outputs of one command in one file: neither whole
    assert main(["track", str(path), "--out", str(both), "--json", str(both)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"visloc track: error: --json {both}: is also the --out file; give two files")
    assert not both.exists()


def test_track_outputs_are_replaced_together_or_not_at_all(tmp_path, capsys, monkeypatch):
    """Issue 26: a Ctrl-C after ``track`` wrote its CSV left the TUM folder half new."""
    import visloc.logs.export as export

    path = tmp_path / "tiny.jsonl"
    path.write_text(dump(tiny_lines()))
    out, tum, js = tmp_path / "b.csv", tmp_path / "tum", tmp_path / "s.json"
    argv = ["track", str(path), "--out", str(out), "--tum", str(tum), "--json", str(js)]
    assert main(argv) == 0
    for f in (out, js, *tum.iterdir()):
        f.write_text("earlier\n")
    real, calls = export._tum_text, []

    def interrupted(t, xy):
        calls.append(1)
        if len(calls) == 2:  # Ctrl-C while the second trajectory is being written
            raise KeyboardInterrupt
        return real(t, xy)

    monkeypatch.setattr(export, "_tum_text", interrupted)
    assert main([*argv, "--force"]) == 130
    files = [out, js, *sorted(tum.iterdir())]
    assert [f.read_text() for f in files] == ["earlier\n"] * len(files)  # none replaced
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.csv", "s.json", "tiny.jsonl",
                                                          "tum"]  # no temporary left
    assert len(list(tum.iterdir())) == 2 * N
    monkeypatch.setattr(export, "_tum_text", real)
    assert main([*argv, "--force"]) == 0
    assert out.read_text().startswith("step,robot") and js.read_text().startswith("{")


@pytest.mark.parametrize("target", ["/dev/stdout", "-"])
def test_track_writes_to_standard_output(tmp_path, target):
    """Issue 26: ``track --out /dev/stdout`` said "file exists"."""
    import subprocess
    import sys

    path = tmp_path / "tiny.jsonl"
    path.write_text(dump(tiny_lines()))
    p = subprocess.run([sys.executable, "-m", "visloc", "track", str(path), "--out", target],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    start = lines.index("step,robot,x_lo,x_hi,y_lo,y_hi,inside")
    assert lines[0].startswith("env E1") and len(lines[start + 1:start + 1 + 3 * N]) == 3 * N
    assert lines[start + 1].startswith("0,0,2.5,3.5,4.5,5.5,1")
    assert not (tmp_path / "-").exists()


# ----------------------------------------------------------------------------- check-log

def _write(path: Path, lines: list) -> Path:
    path.write_text(dump(lines))
    return path


def test_header_truth_outside_its_initial_box_is_refused(tmp_path, capsys):
    """Issue 26: a header whose truth is outside its initial_boxes was accepted."""
    lines = tiny_lines()
    lines[0]["truth"][1] = [7.0, 5.0]  # initial_boxes[1] is [5.5, 6.5] x [4.5, 5.5]
    path = _write(tmp_path / "t.jsonl", lines)
    assert main(["track", str(path)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"visloc track: error: {path}: line 1: truth[1]: [7.0, 5.0] is outside "
        "initial_boxes[1] [[5.5, 6.5], [4.5, 5.5]], which must hold robot 1 at step 0")


@pytest.mark.parametrize(("field", "value", "message"), [
    ("distance", [0.201, 1e300, 0.2],
     "distance[1]: a measured distance beyond 1,000 km (1e+06 m), got 1e+300"),
    ("truth", [[3.0, 5.2], [5.8, -2e6], [3.2, 2.5]],
     "truth[1][1]: a coordinate beyond 1,000 km (1e+06 m), got -2000000.0"),
])
def test_values_beyond_any_map_are_refused(field, value, message, tmp_path, capsys):
    """Issue 26: ``distance: 1e300`` was accepted."""
    lines = tiny_lines()
    lines[1][field] = value
    path = _write(tmp_path / "big.jsonl", lines)
    assert main(["check-log", str(path)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"visloc check-log: error: {path}: line 2: {message}")


def test_truth_on_every_step_but_not_at_step_0_is_scored_from_step_1(tmp_path, capsys):
    """Issue 26: a log with truth on every step line but not in the header was refused,
    though the step truth is enough to score containment from step 1."""
    lines = tiny_lines()
    del lines[0]["truth"]
    path = _write(tmp_path / "st.jsonl", lines)
    log = read_log(path)
    assert np.isnan(log.truth[0]).all() and log.truth[1:].tolist() == [
        lines[1]["truth"], lines[2]["truth"]]
    js, csv = tmp_path / "s.json", tmp_path / "b.csv"
    assert main(["track", str(path), "--json", str(js), "--out", str(csv)]) == 0
    s = json.loads(js.read_text())
    assert s["containment"] == 1.0 and s["lost_robot_steps"] == 0
    assert s["verdict"] == "tracked" and s["success"] is True
    rows = csv.read_text().splitlines()
    assert rows[1].endswith(",") and rows[1 + N].endswith(",1")  # step 0 unknown, then 1
    # the writer writes such a log back the same way
    write_log(tmp_path / "back.jsonl", log)
    assert read_log(tmp_path / "back.jsonl").truth[1:].tolist() == log.truth[1:].tolist()
    assert "truth" not in json.loads((tmp_path / "back.jsonl").read_text().splitlines()[0])


def test_check_log_of_a_clean_log_is_ok(tmp_path, capsys):
    path = _write(tmp_path / "ok.jsonl", tiny_lines())
    assert main(["check-log", str(path)]) == 0
    assert capsys.readouterr().out.strip() == (
        f"{path}: OK: 3 robots, 2 steps, map E1, with truth")


def test_check_log_finds_a_map_other_than_the_logs_and_track_warns(tmp_path, capsys):
    """Issue 26: a log recorded in E1 tracked with --env E3 gave no warning (containment
    57.8 %)."""
    log = tmp_path / "e1.jsonl"
    assert main(["simulate", "--env", "E1", "--robots", "6", "--steps", "100", "--seed", "1",
                 "--out", str(log)]) == 0
    capsys.readouterr()
    assert main(["check-log", str(log)]) == 0
    capsys.readouterr()
    assert main(["check-log", str(log), "--env", "E3"]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{log}: the map given (E3) differs from the log's env (E1)"
    assert any("the truth inside E+ (robots stay outside it)" in line for line in out)
    assert out[-1] == f"{log}: 4 kinds of finding: 6 robots, 100 steps, map E3, with truth"
    assert main(["track", str(log), "--env", "E3"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (f"visloc track: warning: {log}: the map given (E3) differs from the "
                      f"log's env (E1) (visloc check-log {log} for all the checks)")
    assert main(["track", str(log)]) == 0
    assert capsys.readouterr().err == ""  # nothing to warn about with its own map


def test_check_log_counts_the_injected_faults_exactly(tmp_path, capsys):
    """Odometry beyond its bound and wrong readings, counted against what the simulator
    injected (the header's fault counts): each flipped pair is two wrong readings."""
    log = tmp_path / "f.jsonl"
    assert main(["simulate", "--env", "E1", "--robots", "6", "--steps", "100", "--seed", "1",
                 "--odometry-fault", "0.3:0.05", "--flip-rate", "0.02", "--out", str(log)]) == 0
    counts = read_log(log).faults["counts"]
    capsys.readouterr()
    assert main(["check-log", str(log)]) == 1
    out = capsys.readouterr().out.splitlines()
    found = {line.split(": ", 2)[2].split(" (first")[0]: int(line.split(": ")[1].split()[0])
             for line in out[:-1]}
    assert found.pop("odometry beyond its declared bound (distance_error 0.01)") == (
        counts["odometry_faults"])
    seen = found.pop("'seen' where an obstacle is between the true positions")
    hidden = found.pop("'not seen' where nothing is between the true positions")
    assert seen + hidden == 2 * counts["flipped_pairs"] and not found


def test_check_log_compass_region_and_distance(tmp_path, capsys):
    lines = tiny_lines()
    lines[2]["heading"][2] = 0.5  # robot 2 moved east (0 rad): 0.5 rad off, bound 1 degree
    lines[2]["truth"][1] = [-1.0, 5.0]  # robot 1 outside the 10 x 10 m region at step 2
    path = _write(tmp_path / "c.jsonl", lines)
    assert main(["check-log", str(path)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert f"{path}: 1 robot-step: the truth outside the map's region (first: step 2, robot 1)" \
        in out
    assert (f"{path}: 1 robot-step: compass beyond its declared bound (heading_error "
            "0.0174533 rad) (first: step 2, robot 2)") in out
    lines = tiny_lines()
    for obj in lines:
        obj.pop("truth")
    lines[1]["distance"][0] = 20.0  # longer than E1's diagonal, 14.1421 m
    path = _write(tmp_path / "d.jsonl", lines)
    assert main(["check-log", str(path)]) == 1
    assert capsys.readouterr().out.splitlines() == [
        f"{path}: 1 robot-step: a distance longer than the map's diagonal (14.1421 m) "
        "(first: step 1, robot 0)",
        f"{path}: 1 kind of finding: 3 robots, 2 steps, map E1, no truth (the bounds that "
        "need the truth are not checked)"]


# ----------------------------------------------------------------------------- version 2

@st.composite
def logs_v2(draw) -> Log:
    """A version 1 log of :func:`logs` with version 2 parts: landmarks, names, emulated,
    an absolute odometry bound, interval headings, bearings and ranges."""
    base = draw(logs())
    n, k = base.robots, base.steps
    m = draw(st.integers(0, 3))
    lo = np.array(draw(st.lists(coordinate, min_size=2 * m, max_size=2 * m))).reshape(m, 2)
    wid = np.array(draw(st.lists(st.floats(0, 10), min_size=2 * m, max_size=2 * m)))
    landmarks = np.stack([lo, lo + wid.reshape(m, 2)], axis=-1).reshape(m, 2, 2)
    reads = np.array(draw(st.lists(st.sampled_from([-1, 0, 1]), min_size=k * n * m,
                                   max_size=k * n * m)), dtype=np.int8).reshape(k, n, m)
    reads = np.concatenate([base.readings, reads], axis=2)
    head = base.headings
    if draw(st.booleans()):
        width = np.array(draw(st.lists(st.floats(0, 2 * math.pi), min_size=k * n,
                                       max_size=k * n))).reshape(k, n)
        head = np.stack([head, head + width], axis=-1)
        head[..., 1] = np.where(head[..., 1] - head[..., 0] <= 2 * math.pi, head[..., 1],
                                head[..., 0])
    measured = {}
    seen = reads == 1
    seen[:, np.arange(n), np.arange(n)] = False
    for name, low, high in (("bearings", -3.0, 3.0), ("ranges", 0.0, 50.0)):
        if draw(st.booleans()):
            a = np.array(draw(st.lists(st.floats(low, high), min_size=k * n * (n + m),
                                       max_size=k * n * (n + m)))).reshape(k, n, n + m)
            b = np.stack([a, a + 0.25], axis=-1)
            b[~seen] = np.nan
            measured[name] = b
    names = tuple(f"robot {i}" for i in range(n)) if draw(st.booleans()) else None
    emulated = tuple(draw(st.lists(st.sampled_from(["compass: motion capture ± 3°",
                                                    "range: simulated"]), max_size=2)))
    return Log(base.distance_error, base.heading_error, base.initial_boxes, base.distances,
               head, reads, truth=base.truth, times=base.times, env=base.env,
               metadata=base.metadata, landmarks=landmarks,
               landmark_names=tuple(f"L{j + 6}" for j in range(m)), names=names,
               emulated=emulated, distance_absolute_error=draw(st.floats(0, 1)),
               displacement_error=draw(st.sampled_from([0.0, 0.01]) | st.floats(0, 1)),
               version=2, **measured)


@settings(max_examples=40, deadline=None)
@given(logs_v2())
def test_version_2_writes_then_reads_the_same_log(tmp_path_factory, log):
    path = tmp_path_factory.mktemp("w") / "log.jsonl"
    write_log(path, log)
    back = read_log(path)
    assert back.version == 2
    interval = log.headings.ndim == 3 and bool((log.headings[..., 0] < log.headings[..., 1])
                                               .any())
    assert back.headings.ndim == (3 if interval else 2)
    want_headings = log.headings if interval or log.headings.ndim == 2 else log.headings[..., 0]
    assert back.headings.tobytes() == want_headings.tobytes()
    for name in ("initial_boxes", "distances", "readings", "truth", "times", "landmarks"):
        a, b = getattr(log, name), getattr(back, name)
        assert (a is None and b is None) or a.tobytes() == b.tobytes(), name
    for name in ("bearings", "ranges"):  # a step with nothing measured reads as NaN
        a, b = getattr(log, name), getattr(back, name)
        if a is None or np.isnan(a).all():
            assert b is None, name
        else:
            assert np.array_equal(a, b, equal_nan=True), name
    for name in ("distance_error", "heading_error", "distance_absolute_error",
                 "displacement_error", "env", "metadata", "landmark_names", "names",
                 "emulated"):
        assert getattr(back, name) == getattr(log, name), name
    write_log(path.with_name("again.jsonl"), back)  # and it rewrites byte for byte
    assert path.with_name("again.jsonl").read_bytes() == path.read_bytes()


def tiny_v2_lines() -> list[dict]:
    """:func:`tiny_lines` as version 2: one landmark L9 (seen by robot 2 with its bearing and
    range), names, an absolute odometry bound, an interval heading and what is emulated."""
    header, s1, s2 = tiny_lines()
    header.update(version=2, distance_absolute_error=0.01, names=["ada", "bob", "cy"],
                  landmarks=[{"name": "L9", "box": [[3.0, 3.2], [1.0, 1.2]]}],
                  emulated=["compass: motion capture + uniform noise within ±1°"])
    s1.update(heading=[[1.5, 1.6], 3.1416, 0.0], visibility=["1010", "0110", "1111"])
    s2.update(visibility=["101.", "0110", "1111"],
              bearing=[[None] * 4, [None] * 4, [None, None, None, [-1.7, -1.5]]],
              range=[[None] * 4, [None] * 4, [None, None, None, [1.2, 1.4]]])
    return [header, s1, s2]


def test_tiny_version_2_log_reads_exactly(tmp_path):
    path = tmp_path / "v2.jsonl"
    path.write_text(dump(tiny_v2_lines()), encoding="utf-8")
    lg = read_log(path)
    assert lg.version == 2 and lg.robots == 3 and lg.landmark_count == 1
    assert lg.landmarks.tolist() == [[[3.0, 3.2], [1.0, 1.2]]]
    assert lg.landmark_names == ("L9",) and lg.names == ("ada", "bob", "cy")
    assert lg.emulated == ("compass: motion capture + uniform noise within ±1°",)
    assert lg.distance_absolute_error == 0.01 and lg.metadata == {}
    assert lg.headings.tolist() == [[[1.5, 1.6], [3.1416, 3.1416], [0.0, 0.0]],
                                    [[1.5705, 1.5705], [3.1412, 3.1412], [0.0003, 0.0003]]]
    assert lg.readings.tolist() == [[[1, 0, 1, 0], [0, 1, 1, 0], [1, 1, 1, 1]],
                                    [[1, 0, 1, -1], [0, 1, 1, 0], [1, 1, 1, 1]]]
    assert lg.visibility(1).dtype == bool and lg.visibility(2).dtype == np.int8
    want = np.full((2, 3, 4, 2), np.nan)
    want[1, 2, 3] = [-1.7, -1.5]
    assert np.array_equal(lg.bearings, want, equal_nan=True)
    want[1, 2, 3] = [1.2, 1.4]
    assert np.array_equal(lg.ranges, want, equal_nan=True)


def test_version_1_keeps_its_meaning():
    """Version 1 is read as before: v2 keys are metadata, v2 step fields and interval
    headings are refused, ``Log``'s new attributes are empty."""
    header, s1, s2 = tiny_lines()
    header["names"] = ["x"]  # free metadata in version 1 (any length)
    header["displacement_error"] = "9 mm"  # so is a version 2 bound
    path = Path(pytest.importorskip("tempfile").mkdtemp()) / "v1.jsonl"
    path.write_text(dump([header, s1, s2]))
    lg = read_log(path)
    assert lg.version == 1 and lg.names is None and lg.displacement_error == 0.0
    assert lg.metadata == {"names": ["x"], "displacement_error": "9 mm"}
    assert lg.landmarks.shape == (0, 2, 2) and lg.landmark_names == () and lg.emulated == ()
    assert lg.distance_absolute_error == 0.0 and lg.bearings is None and lg.ranges is None
    assert lg.headings.shape == (2, 3) and lg.readings.shape == (2, 3, 3)
    out = path.with_name("again.jsonl")
    write_log(out, lg)  # still version 1, the metadata kept
    assert out.read_bytes() == path.read_bytes()


def test_writer_chooses_the_version(tmp_path):
    kw = dict(distance_error=0.01, heading_error=0.01, initial_boxes=np.zeros((2, 2, 2)))
    ones = np.ones((2, 2), bool)
    with LogWriter(tmp_path / "v1.jsonl", **kw) as w:  # nothing of version 2: version 1
        w.write_step([0.1, 0.1], [0.0, 0.0], ones)
        assert w.version == 1
    with LogWriter(tmp_path / "up.jsonl", **kw) as w:  # an interval on step 2: upgraded
        w.write_step([0.1, 0.1], [0.0, 0.0], ones)
        w.write_step([0.1, 0.1], [[0.0, 0.2], 0.0], ones)
        assert w.version == 2
    v1, up = (tmp_path / "v1.jsonl").read_text(), (tmp_path / "up.jsonl").read_text()
    assert up.splitlines()[0] == v1.splitlines()[0].replace('"version": 1', '"version": 2')
    assert up.splitlines()[1] == v1.splitlines()[1]
    assert read_log(tmp_path / "up.jsonl").headings[1].tolist() == [[0.0, 0.2], [0.0, 0.0]]
    with LogWriter(tmp_path / "one.jsonl", version=1, **kw) as w:
        with pytest.raises(ValueError, match="step 1: an interval heading needs version 2"):
            w.write_step([0.1, 0.1], [[0.0, 0.2], 0.0], ones)
    with pytest.raises(ValueError, match="landmarks: needs version 2"):
        LogWriter(tmp_path / "x.jsonl", version=1, landmarks=np.zeros((1, 2, 2)), **kw)
    with pytest.raises(ValueError, match="displacement_error: needs version 2"):
        LogWriter(tmp_path / "x.jsonl", version=1, displacement_error=0.01, **kw)
    with LogWriter(tmp_path / "b.jsonl", displacement_error=0.01, **kw) as w:  # version 2
        w.write_step([0.1, 0.1], [0.0, 0.0], ones)
        assert w.version == 2
    assert json.loads((tmp_path / "b.jsonl").read_text().splitlines()[0])[
        "displacement_error"] == 0.01
    assert read_log(tmp_path / "b.jsonl").displacement_error == 0.01
    with pytest.raises(ValueError, match="metadata: 'names' is a header field"):
        LogWriter(tmp_path / "x.jsonl", metadata={"names": ["a", "b"]}, **kw)
    with LogWriter(tmp_path / "two.jsonl", version=2, **kw) as w:
        w.write_step([0.1, 0.1], [0.0, 0.0], ones)
    assert read_log(tmp_path / "two.jsonl").version == 2
    with LogWriter(tmp_path / "lm.jsonl", landmarks=np.zeros((1, 2, 2)), **kw) as w:
        with pytest.raises(ValueError, match=r"visibility\[0\]: expected 3 characters \(one "
                                             r"per robot, then one per landmark\)"):
            w.write_step([0.1, 0.1], [0.0, 0.0], ones)
        b = np.full((2, 3, 2), np.nan)
        b[1, 2] = [0.0, 0.1]
        with pytest.raises(ValueError, match=r"bearing\[1\]\[2\]: a measurement needs a '1' "
                                             r"\(seen\) reading \(visibility\[1\]\[2\] is '0'\)"):
            w.write_step([0.1, 0.1], [0.0, 0.0], [[1, 1, 1], [1, 1, 0]], bearings=b)
        w.write_step([0.1, 0.1], [0.0, 0.0], [[1, 1, 1], [1, 1, 1]], bearings=b)
    lg = read_log(tmp_path / "lm.jsonl")
    assert lg.landmark_names == ("L0",) and lg.bearings[0, 1, 2].tolist() == [0.0, 0.1]


def _v2(line: int, **changes):
    """A mutation of tiny_v2_lines() (as :func:`edit`)."""
    def f(_lines):
        return edit(line, **changes)(tiny_v2_lines())
    return f


def _v2_landmark(**item):
    return _v2(1, landmarks=[item])


_NONE4 = [None] * 4
MALFORMED_V2 = [
    ("v2-abs-error-neg", _v2(1, distance_absolute_error=-0.1), 1,
     "distance_absolute_error: expected a bound 0 <= a"),
    ("v2-abs-error-str", _v2(1, distance_absolute_error="1cm"), 1,
     "distance_absolute_error: expected a number"),
    ("v2-landmarks-object", _v2(1, landmarks={"L9": [[0, 1], [0, 1]]}), 1,
     "landmarks: expected a list of"),
    ("v2-landmark-list", _v2(1, landmarks=[[[0, 1], [0, 1]]]), 1,
     "landmarks[0]: expected an object"),
    ("v2-landmark-no-box", _v2_landmark(name="L9"), 1, "landmarks[0].box: missing"),
    ("v2-landmark-no-name", _v2_landmark(box=[[0, 1], [0, 1]]), 1,
     "landmarks[0].name: missing"),
    ("v2-landmark-extra", _v2_landmark(name="L9", box=[[0, 1], [0, 1]], sd=0.1), 1,
     "landmarks[0].sd: unknown field"),
    ("v2-landmark-name-empty", _v2_landmark(name=" ", box=[[0, 1], [0, 1]]), 1,
     "landmarks[0].name: expected a non-empty string"),
    ("v2-landmark-box-inverted", _v2_landmark(name="L9", box=[[0, 1], [3.0, 2.0]]), 1,
     "landmarks[0].box[1]: lower bound above upper bound: [3.0, 2.0]"),
    ("v2-landmark-box-nan", patch(1, "3.2", "NaN"), 1, None),  # replaced below
    ("v2-names-short", _v2(1, names=["ada", "bob"]), 1, "names: expected 3 robot names"),
    ("v2-names-number", _v2(1, names=["ada", 2, "cy"]), 1,
     "names[1]: expected a non-empty string, got 2"),
    ("v2-names-duplicate", _v2(1, names=["ada", "bob", "ada"]), 1,
     "names[2]: duplicate name 'ada'"),
    ("v2-landmark-named-as-robot", _v2(1, names=["ada", "bob", "L9"]), 1,
     "landmarks[0].name: duplicate name 'L9'"),
    ("v2-emulated-string", _v2(1, emulated="compass"), 1, "emulated: expected a list of"),
    ("v2-emulated-empty", _v2(1, emulated=[""]), 1,
     "emulated[0]: expected a non-empty string"),
    ("v2-heading-inverted", _v2(2, heading=[[1.6, 1.5], 3.1416, 0.0]), 2,
     "heading[0]: lower bound above upper bound: [1.6, 1.5]"),
    ("v2-heading-three", _v2(2, heading=[[1.5, 1.6, 1.7], 3.1416, 0.0]), 2,
     "heading[0]: expected a number or an interval [lo, hi]"),
    ("v2-heading-wide", _v2(2, heading=[[0.0, 7.0], 3.1416, 0.0]), 2,
     "heading[0]: an interval wider than 2 pi"),
    ("v2-heading-str", _v2(2, heading=[[1.5, 1.6], "3.1", 0.0]), 2,
     "heading[1]: expected a number"),
    ("v2-heading-short", _v2(2, heading=[[1.5, 1.6], 3.1416]), 2,
     "heading: expected 3 headings"),
    ("v2-vis-robots-only", _v2(2, visibility=["101", "011", "111"]), 2,
     "visibility[0]: expected 4 characters (one per robot, then one per landmark)"),
    ("v2-vis-landmark-char", _v2(2, visibility=["1010", "0112", "1111"]), 2,
     "visibility[1][3]: expected '1' (seen)"),
    ("v2-bearing-rows", _v2(3, bearing=[_NONE4, _NONE4]), 3, "bearing: expected 3 lists"),
    ("v2-bearing-row-short", _v2(3, bearing=[_NONE4, [None] * 3, _NONE4]), 3,
     "bearing[1]: expected a list of 4 entries"),
    ("v2-bearing-number", _v2(3, bearing=[_NONE4, _NONE4, [None, None, None, 0.1]]), 3,
     "bearing[2][3]: expected null or [lo, hi] radians"),
    ("v2-bearing-inverted", _v2(3, bearing=[_NONE4, _NONE4, [None, None, None, [0.2, 0.1]]]),
     3, "bearing[2][3]: lower bound above upper bound"),
    ("v2-bearing-huge", _v2(3, bearing=[_NONE4, _NONE4, [None, None, None, [0.2, 20.0]]]), 3,
     "bearing[2][3]: a bearing beyond 4 pi radians"),
    ("v2-bearing-not-seen", _v2(3, bearing=[[None, [0.1, 0.2], None, None], _NONE4, _NONE4]),
     3, "bearing[0][1]: a measurement needs a '1' (seen) reading (visibility[0][1] is '0')"),
    ("v2-bearing-missing-reading", _v2(3, bearing=[[None, None, None, [0.1, 0.2]], _NONE4,
                                                   _NONE4]),
     3, "bearing[0][3]: a measurement needs a '1' (seen) reading (visibility[0][3] is '.')"),
    ("v2-bearing-diagonal", _v2(3, bearing=[[[0.1, 0.2], None, None, None], _NONE4, _NONE4]),
     3, "bearing[0][0]: a measurement needs a '1' (seen) reading (the robot itself)"),
    ("v2-range-negative", _v2(3, range=[_NONE4, _NONE4, [None, None, None, [-0.1, 1.0]]]), 3,
     "range[2][3]: a range must be >= 0 metres"),
    ("v2-range-nan", _v2(3, range=[_NONE4, _NONE4, [None, None, None, [1.0, "x"]]]), 3,
     "range[2][3][1]: expected a number"),
    ("v1-bearing", edit(3, bearing=[[None] * 3] * 3), 3,
     "bearing: needs a version 2 log (\"version\": 2 in the header)"),
    ("v1-interval-heading", edit(2, heading=[[1.5, 1.6], 3.1416, 0.0]), 2,
     "heading[0]: expected a number, got [1.5, 1.6]"),
]
MALFORMED_V2[9] = ("v2-landmark-box-nan",
                   lambda _ls: patch(1, "3.2", "NaN")(tiny_v2_lines()), 1,
                   "landmarks[0].box[0][1]: expected a finite number")
MALFORMED_V2 += [
    ("v2-disp-error-neg", _v2(1, displacement_error=-0.001), 1,
     "displacement_error: expected a bound 0 <= b (metres per step and axis"),
    ("v2-disp-error-inf", _v2(1, displacement_error=1e300), 1,
     "displacement_error: expected a bound 0 <= b"),
    ("v2-disp-error-str", _v2(1, displacement_error="9mm"), 1,
     "displacement_error: expected a number"),
]


@pytest.mark.parametrize("mutation,line,expected", [m[1:] for m in MALFORMED_V2],
                         ids=[m[0] for m in MALFORMED_V2])
def test_malformed_version_2_field_is_named(tmp_path, mutation, line, expected):
    path = tmp_path / "bad.jsonl"
    path.write_text(mutation(tiny_lines()), encoding="utf-8")
    with pytest.raises(UserError) as exc:
        read_log(path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: line {line}: {expected}"), msg


def test_docs_version_2_example_prints_its_step_line(tmp_path, monkeypatch, capsys):
    text = DOCS.read_text(encoding="utf-8")
    section = text[text.index("## Version 2"):text.index("## `visloc simulate`")]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    shown = re.search(r"```jsonl\n(.*?)```", section, flags=re.S).group(1)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/logs.md", "exec"), {})
    assert capsys.readouterr().out == shown
