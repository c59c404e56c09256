"""The cameras' axes at a step's end (log v2 ``axis``, ``Team.predict(..., axes=)``).

A step's heading intervals hold the direction of its chord (the hull of the headings along
the way, ``± h``); the readings are taken at the step's end, where the heading is known
better. ``axis`` states that heading, and the cameras face it instead of ``[θ]``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_log_v2_tracking import DATA, E1_LANDMARKS, simulated, to_v2

from visloc.cli import main
from visloc.estimate.config import Estimator
from visloc.logs import LogWriter, read_log, track, write_log
from visloc.maps import builtin_environment

FOV_LOG = DATA / "track_v1_fov.jsonl"  # E1, field of view 120 degrees, range 6 m


def with_axes(log_path: Path, out: Path, widen: float) -> tuple[Path, Path]:
    """Two copies of a version 2 log whose headings are widened by ``widen`` on each side:
    one without ``axis``, one stating each step's axis as its measured heading ``± h``
    (the heading of the v1 log is within ``h`` of the truth, so the axis holds it)."""
    lg = read_log(log_path)
    th = lg.headings if not lg.heading_intervals else lg.headings.mean(axis=-1)
    h = lg.heading_error
    wide = lg.__class__(**{**lg.__dict__, "headings": np.stack([th - widen, th + widen], -1),
                           "path": None})
    plain = write_log(out / "wide.jsonl", wide, force=True)
    wide.axes = np.stack([th - h, th + h], axis=-1)
    axes = write_log(out / "axes.jsonl", wide, force=True)
    return plain, axes


@pytest.fixture(scope="module")
def fov_v2(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("axes")
    return to_v2(FOV_LOG, tmp / "fov_v2.jsonl", E1_LANDMARKS,
                 camera=(math.radians(60), 6.0))


def test_axes_round_trip_and_read_back(fov_v2, tmp_path):
    plain, axes = with_axes(fov_v2, tmp_path, 0.2)
    a, p = read_log(axes), read_log(plain)
    assert p.axes is None
    assert a.axes.shape == (a.steps, a.robots, 2) and a.version == 2
    row = json.loads(axes.read_text().splitlines()[1])
    assert len(row["axis"]) == a.robots and all(len(x) == 2 for x in row["axis"])
    again = write_log(tmp_path / "again.jsonl", a)
    assert read_log(again).axes.tobytes() == a.axes.tobytes()


def test_axes_on_every_step_line_or_none(fov_v2, tmp_path):
    _, axes = with_axes(fov_v2, tmp_path, 0.2)
    lines = axes.read_text().splitlines()
    dropped = json.loads(lines[3])
    del dropped["axis"]
    bad = tmp_path / "missing.jsonl"
    bad.write_text("\n".join(lines[:3] + [json.dumps(dropped)] + lines[4:]) + "\n")
    with pytest.raises(Exception, match=r"missing\.jsonl: line 4: axis: missing: the earlier "
                                        r"step lines have 'axis'"):
        read_log(bad)
    plain = [json.loads(x) for x in lines]
    for row in plain[1:]:
        del row["axis"]
    plain[2]["axis"] = json.loads(lines[2])["axis"]
    bad2 = tmp_path / "unexpected.jsonl"
    bad2.write_text("\n".join(json.dumps(x) for x in plain) + "\n")
    with pytest.raises(Exception, match=r"line 3: axis: unexpected: the earlier step lines "
                                        r"have no 'axis'"):
        read_log(bad2)
    lg = read_log(fov_v2)
    with LogWriter(tmp_path / "w.jsonl", distance_error=0.01, heading_error=0.01,
                   initial_boxes=lg.initial_boxes, landmarks=lg.landmarks, version=2) as w:
        w.write_step(lg.distances[0], lg.headings[0], lg.readings[0],
                     axes=np.stack([lg.headings[0]] * 2, axis=-1))
        with pytest.raises(ValueError, match="step 2: axis: give it on every step or on none"):
            w.write_step(lg.distances[1], lg.headings[1], lg.readings[1])


def test_the_cameras_face_the_stated_axes(fov_v2, tmp_path):
    """With wide heading intervals (the chord's direction) the cameras' cones are wide; the
    axes at the step's end give the same sound boxes, narrower, and the truth stays in."""
    env = builtin_environment("E1")
    est = Estimator(sensor=read_log(FOV_LOG).sensor)
    plain, axes = with_axes(fov_v2, tmp_path, 0.3)
    wide, sharp = track(read_log(plain), env, est), track(read_log(axes), env, est)
    assert wide.contained.all() and sharp.contained.all()
    assert sharp.widths.mean() < wide.widths.mean()
    assert (sharp.widths <= wide.widths + 1e-9).mean() > 0.99  # narrower cones cut more
    assert not sharp.summary()["empty_boxes"]


def test_axes_equal_to_the_heading_intervals_change_nothing(fov_v2):
    """``axes`` = ``[θ]`` (the default) gives the very boxes of a prediction without."""
    env = builtin_environment("E1")
    lg = read_log(fov_v2)
    est = Estimator(sensor=read_log(FOV_LOG).sensor)
    teams = [est.team(env, lg.initial_boxes, distance_error=lg.distance_error,
                      heading_error=lg.heading_error, landmarks=lg.landmarks)
             for _ in range(2)]
    h = lg.heading_error
    for k in range(1, lg.steps + 1):
        th = lg.headings[k - 1]
        teams[0].predict(lg.distances[k - 1], th)
        teams[1].predict(lg.distances[k - 1], th, axes=np.stack([th - h, th + h], -1))
        for t in teams:
            t.update(lg.visibility(k))
        assert teams[0].boxes.tobytes() == teams[1].boxes.tobytes()
    with pytest.raises(ValueError, match=r"axes\[0\]: expected an interval \[lo, hi\]"):
        teams[0].predict(lg.distances[0], lg.headings[0],
                         axes=np.tile([1.0, 0.0], (lg.robots, 1)))


def test_check_log_reads_the_bearings_from_the_axes(tmp_path, capsys):
    """A measured bearing taken from the stated axis: check-log finds nothing wrong with
    it, and finds it wrong once the axis is moved away by more than the bearing's width."""
    base = to_v2(simulated(tmp_path), tmp_path / "b.jsonl", E1_LANDMARKS, bearing_delta=0.05)
    lg = read_log(base)
    h = lg.heading_error
    lg.axes = np.stack([lg.headings - h, lg.headings + h], axis=-1)
    good = write_log(tmp_path / "good.jsonl", lg)
    assert main(["check-log", str(good)]) == 0
    capsys.readouterr()
    lg.axes = lg.axes + 0.5
    bad = write_log(tmp_path / "bad.jsonl", lg)
    assert main(["check-log", str(bad)]) == 1
    assert "a measured bearing the truth is outside of" in capsys.readouterr().out
