"""Calibration from a run with truth: exact figures on the fixture, the real run's figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mrclam_fixture import write_fixture

from visloc.estimate.motion import MotionModel
from visloc.logs.calibrate import RELATIVE_ERRORS, calibrate
from visloc.logs.mrclam import read_mrclam

ROOT = Path(__file__).resolve().parents[1]
MRCLAM7 = ROOT / ".." / "shared" / "data" / "mrclam7"


@pytest.fixture
def fixture_run(tmp_path):
    ex = write_fixture(tmp_path)
    return read_mrclam(tmp_path), ex


def test_odometry_bounds_on_the_fixture(fixture_run):
    run, ex = fixture_run
    out = calibrate(run, step=0.25, margin=0.5)
    json.dumps(out)  # plain data
    odo = out["odometry"]
    assert odo["samples"] == 32 and odo["left_out"] == 0  # 2 robots x 16 steps of 0.25 s
    (d1, d2), (c1, c2) = ex["step_distance"], ex["step_command"]
    for row, e in zip(odo["by_e"], RELATIVE_ERRORS, strict=True):
        # robot 1 (commanded 0.05, truly 0.055) and robot 2 (commanded 0, creeping 0.001)
        a = max(0.0, c1 / (1 + e) - d1, d1 - c1 / (1 - e), c2 / (1 + e) - d2, d2 - c2 / (1 - e))
        assert row["e"] == e and row["a"] == pytest.approx(a, abs=1e-12)
        assert row["covered"] == 1.0
        width = 0.5 * (c1 / (1 - e) + a - (c1 / (1 + e) - a)) + 0.5 * a
        assert row["mean_width"] == pytest.approx(width, abs=1e-12)
    best = min(odo["by_e"], key=lambda r: r["mean_width"])
    assert odo["chosen"]["e"] == best["e"] == 0.05  # of the grid, the narrowest mean [d]
    assert odo["chosen"]["with_margin"] == {"e": 0.05 * 1.5, "a": best["a"] * 1.5}
    # a smaller a for the chosen e misses robot 1's steps
    lo, hi = MotionModel(0.05, 0.0, best["a"] * 0.99).distances(np.array([c1]))[0]
    assert not lo <= d1 <= hi


def test_turn_and_camera_on_the_fixture(fixture_run):
    run, ex = fixture_run
    out = calibrate(run, step=0.25, margin=0.5)
    assert out["turn"]["value"] == pytest.approx(ex["step_turn"], abs=1e-12)
    assert out["turn"]["samples"] == 32
    half = max(abs(b) for b in ex["true_bearings"])
    assert out["camera_half_angle"]["value"] == pytest.approx(half, abs=1e-12)
    assert out["camera_half_angle"]["with_margin"] == pytest.approx(1.5 * half, abs=1e-12)
    assert out["camera_range"]["value"] == pytest.approx(max(ex["true_ranges"]), abs=1e-12)
    assert out["bearing_error"]["value"] == pytest.approx(0.05, abs=1e-12)  # landmark 3
    assert out["range_error"]["value"] == pytest.approx(0.1, abs=1e-12)     # landmark 3
    assert out["measured_range"]["value"] == 2.95
    for key in ("camera_half_angle", "camera_range", "bearing_error", "range_error"):
        assert out[key]["samples"] == 3 and out[key]["left_out"] == 0
        assert out[key]["covered"] == 1.0
    assert out["unknown_barcodes"] == 1


def test_truth_gaps_are_left_out(fixture_run):
    """With motion-capture samples 0.25 s apart and ``max_gap`` 0.2 s, only the detections
    and step ends at sample times keep a truth."""
    run, _ = fixture_run
    out = calibrate(run, step=0.3, max_gap=0.2)
    # step ends 0, 0.3, 0.6, ...: only 0 and 3.0 are sample times; every step loses an end
    assert out["odometry"]["samples"] == 0 and out["odometry"]["left_out"] == 26
    assert out["turn"]["value"] is None
    assert out["range_error"]["samples"] == 3  # detections at t = 1, 2, 3: sample times


@pytest.mark.parametrize("kwargs, message", [
    ({"step": 0.0}, "step: expected a duration > 0"),
    ({"margin": -1.0}, "margin: expected a finite margin >= 0"),
    ({"relative_errors": (1.0,)}, "relative_errors: expected values 0 <= e < 1"),
])
def test_bad_settings(fixture_run, kwargs, message):
    with pytest.raises(ValueError, match=message):
        calibrate(fixture_run[0], **kwargs)


@pytest.mark.skipif(not (MRCLAM7 / "Barcodes.dat").exists(),
                    reason="../shared/data/mrclam7 not present")
def test_mrclam7_figures():
    out = calibrate(read_mrclam(MRCLAM7))
    odo = out["odometry"]
    print(json.dumps({k: out[k] for k in ("odometry", "turn", "camera_half_angle",
                                          "camera_range", "bearing_error", "range_error")},
                     indent=1))
    # 5 robots, ~15 minutes in steps of 0.25 s
    assert 5 * 3400 < odo["samples"] < 5 * 3700 and odo["left_out"] < 0.01 * odo["samples"]
    # the odometry error is not relative (issue 23): with e = 0 the absolute part is needed,
    # and a per 0.25 s step is about the median move
    assert all(r["covered"] == 1.0 and r["a"] > 0.01 for r in odo["by_e"])
    # every detection lies within the camera's measured cone of about ±34° except a few
    assert out["measured_bearing"]["value"] == pytest.approx(math.radians(34), abs=0.02)
    assert out["camera_half_angle"]["quantiles"]["0.999"] < 0.7
    assert out["bearing_error"]["quantiles"]["0.99"] < 0.1
    assert out["range_error"]["quantiles"]["0.9"] < 0.5
