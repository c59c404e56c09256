"""The range model ``r ∈ [ρ (1 - u) - ε, ρ (1 + o) + ε]``: outward rounding (exact
rationals), the import's intervals, their rebuilding by ``--bounds``, and its calibration on
the fixture (every figure known exactly)."""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mrclam_fixture import write_fixture

from visloc.cli import main
from visloc.logs import read_log
from visloc.logs.bounds import apply_bounds, range_interval
from visloc.logs.calibrate import RANGE_ABSOLUTE_ERRORS, calibrate_import
from visloc.logs.mrclam import read_mrclam

BOUNDS = ["--distance-error", "0.1", "--distance-absolute-error", "0.01",
          "--heading-margin", "1", "--camera-half-angle", "35", "--camera-range", "8",
          "--bearing-error", "2", "--range-error", "0.02", "--range-relative-below", "0.05",
          "--range-relative-above", "0.1"]


def exact(rho: float, eps: float, u: float, o: float) -> tuple[Fraction, Fraction]:
    r, e = Fraction(rho), Fraction(eps)
    return max(Fraction(0), r * (1 - Fraction(u)) - e), r * (1 + Fraction(o)) + e


@settings(max_examples=300, deadline=None)
@given(st.floats(0, 1e4), st.floats(0, 10), st.floats(0, 0.99), st.floats(0, 5))
def test_range_interval_holds_the_exact_interval(rho, eps, u, o):
    lo, hi = range_interval(rho, eps, u, o)
    want_lo, want_hi = exact(rho, eps, u, o)
    assert Fraction(float(lo)) <= want_lo and Fraction(float(hi)) >= want_hi
    assert lo >= 0
    # and is no wider than a few ulps of the terms
    slack = 8 * Fraction(math.ulp(rho * (1 + o) + eps + 1e-300))
    assert want_lo - Fraction(float(lo)) <= slack and Fraction(float(hi)) - want_hi <= slack


def test_range_interval_without_relative_parts_is_the_absolute_one():
    rho = np.array([0.5, 2.1, 7.0])
    from visloc.core.interval import add_up, sub_down

    lo, hi = range_interval(rho, 0.2)
    assert lo.tolist() == sub_down(rho, 0.2).tolist()
    assert hi.tolist() == add_up(rho, 0.2).tolist()


@pytest.fixture
def imported(tmp_path):
    write_fixture(tmp_path / "run")
    log = tmp_path / "run.jsonl"
    assert main(["import", "mrclam", str(tmp_path / "run"), "--out", str(log), *BOUNDS]) == 0
    return log, tmp_path


def test_the_import_writes_the_relative_intervals(imported):
    log, _ = imported
    row = json.loads(log.read_text().splitlines()[4])  # step 4: robot 1 sees landmark 3
    lo, hi = row["range"][0][2]
    want_lo, want_hi = exact(2.1, 0.02, 0.05, 0.1)  # measured 2.1 (truly 2.0)
    assert Fraction(lo) <= want_lo and Fraction(hi) >= want_hi
    assert lo == pytest.approx(float(want_lo)) and hi == pytest.approx(float(want_hi))
    head = json.loads(log.read_text().splitlines()[0])
    assert head["source"]["bounds"]["range_relative_below"] == 0.05
    assert head["source"]["bounds"]["range_relative_above"] == 0.1


def test_bounds_rebuild_the_relative_intervals_around_the_reading(imported):
    log, _ = imported
    lg = read_log(log)
    new, said = apply_bounds(lg, {"range_error": 0.1, "range_relative_below": 0.2,
                                  "range_relative_above": 0.3})
    lo, hi = new.ranges[3, 0, 2]
    want_lo, want_hi = exact(2.1, 0.1, 0.2, 0.3)
    assert Fraction(float(lo)) <= want_lo and Fraction(float(hi)) >= want_hi
    assert lo == pytest.approx(float(want_lo)) and hi == pytest.approx(float(want_hi))
    assert said[-1] == "range range_error 0.1, range_relative_below 0.2, " \
                       "range_relative_above 0.3"
    # only an absolute bound in the file: the relative parts are 0, the old model
    back, _ = apply_bounds(lg, {"range_error": 0.2})
    assert back.ranges[3, 0, 2] == pytest.approx([1.9, 2.3])
    assert back.ranges[3, 0, 2, 0] <= 1.9 <= 2.3 <= back.ranges[3, 0, 2, 1]
    # a log imported before the relative bounds existed (no source.bounds for them)
    for key in ("range_relative_below", "range_relative_above"):
        lg.metadata["source"]["bounds"].pop(key)
    lg.metadata["source"]["bounds"]["range_error"] = float(lg.ranges[3, 0, 2, 1] - 2.1)
    old, _ = apply_bounds(lg, {"range_error": 0.1, "range_relative_above": 0.3})
    assert old.ranges[3, 0, 2] == pytest.approx([2.0, 2.1 * 1.3 + 0.1])


def test_bounds_refuse_a_relative_bound_of_one_or_more(imported):
    from visloc.errors import UserError

    lg = read_log(imported[0])
    with pytest.raises(UserError, match="range_relative_below: expected 0 <= u < 1, got 1.0"):
        apply_bounds(lg, {"range_relative_below": 1.0})


def test_calibration_of_the_range_model_on_the_fixture(tmp_path):
    """Fixture detections (measured, true): (2.1, 2.0), (2.95, 3.0) and a robot at its true
    range: for ε the smallest u = (2.1 - ε - 2) / 2.1 and o = (3 - 2.95 - ε) / 2.95."""
    write_fixture(tmp_path / "run")
    c = calibrate_import(read_mrclam(tmp_path / "run"), margin=0.2)
    rows = c["range_model"]["by_range_error"]
    assert [r["range_error"] for r in rows[:-1]] == list(RANGE_ABSOLUTE_ERRORS)
    for r in rows[:-1]:
        eps = r["range_error"]
        assert r["below"] == pytest.approx(max(0.0, 0.1 - eps) / 2.1, abs=1e-12)
        assert r["above"] == pytest.approx(max(0.0, 0.05 - eps) / 2.95, abs=1e-12)
        assert r["beyond"] == 0  # with the margin every detection is inside
    assert rows[-1]["below"] == rows[-1]["above"] == 0  # ε alone: the largest |ρ - r|
    assert rows[-1]["range_error"] == pytest.approx(0.1)
    chosen = c["range_model"]["chosen"]
    assert chosen["mean_width"] == min(r["mean_width"] for r in rows)
    b = c["bounds"]
    assert b["range_error"] == pytest.approx(chosen["range_error"] * 1.2)
    assert b["range_relative_below"] == pytest.approx(chosen["below"] * 1.2)
    assert b["range_relative_above"] == pytest.approx(chosen["above"] * 1.2)


def test_calibrate_prints_the_range_model_and_import_reads_it(tmp_path, capsys):
    write_fixture(tmp_path / "run")
    bounds = tmp_path / "b.json"
    assert main(["calibrate", str(tmp_path / "run"), "--out", str(bounds)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("range model"))
    assert "detections beyond it" in line and "eps alone" in line
    log = tmp_path / "run.jsonl"
    assert main(["import", "mrclam", str(tmp_path / "run"), "--bounds", str(bounds),
                 "--out", str(log)]) == 0
    b = json.loads(bounds.read_text())["bounds"]
    head = json.loads(log.read_text().splitlines()[0])["source"]["bounds"]
    for key in ("range_error", "range_relative_below", "range_relative_above"):
        assert head[key] == b[key]
    capsys.readouterr()
    summary = tmp_path / "s.json"
    assert main(["track", str(log), "--use-bearing", "--use-range", "--json",
                 str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["containment"] == 1.0 and s["empty_boxes"] == 0


def test_a_relative_bound_below_of_one_is_refused_by_the_import(tmp_path, capsys):
    write_fixture(tmp_path / "run")
    args = [b if b != "0.05" else "1" for b in BOUNDS]
    assert main(["import", "mrclam", str(tmp_path / "run"), "--out",
                 str(tmp_path / "x.jsonl"), *args]) == 2
    assert "range_relative_below: expected 0 <= u < 1, got 1.0" in capsys.readouterr().err
    assert not Path(tmp_path / "x.jsonl").exists()
