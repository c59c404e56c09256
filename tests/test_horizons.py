"""Horizons (visloc.estimate.horizons): the box of H steps holds every path it states,
the heading hull every direction, the team's boxes keep the truth and narrow, and the
log, bounds file, calibration and check-log carry them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mrclam_fixture import write_fixture
from test_log_v2_tracking import simulated

from visloc.cli import main
from visloc.errors import UserError
from visloc.estimate.events import Event
from visloc.estimate.horizons import (
    Horizon,
    HorizonMemory,
    horizons_from_data,
    window_hull,
    windows,
)
from visloc.estimate.motion import MotionModel
from visloc.logs import read_log, track, write_log
from visloc.logs.bounds import apply_bounds, read_bounds
from visloc.logs.calibrate import calibrate_import
from visloc.logs.mrclam import read_mrclam
from visloc.maps import builtin_environment


def _in(theta: float, lo: float, hi: float) -> bool:
    """Direction ``theta`` in ``[lo, hi]`` modulo 2π (plain Python, the oracle)."""
    if hi - lo >= 2 * math.pi:
        return True
    t = lo + (theta - lo) % (2 * math.pi)
    return t <= hi + 1e-12


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-20, 20), st.floats(0, 1.5), st.floats(0, 1)),
                min_size=1, max_size=12))
def test_window_hull_holds_every_direction_of_every_interval(items):
    iv = np.array([[[lo, lo + w]] for lo, w, _ in items])  # (H, 1, 2)
    hull = window_hull(iv)[0]
    for (lo, w, f) in items:
        theta = lo + f * w
        assert _in(theta, hull[0], hull[1])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 2), st.floats(-4, 4), st.floats(0, 0.3),
                          st.floats(0, 1), st.floats(-1, 1), st.floats(0, 1)),
                min_size=1, max_size=10),
       st.floats(0, 0.3), st.floats(0, 0.2), st.floats(0, 0.5), st.floats(0, 1))
def test_a_window_box_holds_every_path_within_its_bounds(moves, e, h, a, where):
    """A path of moves whose total true length is in ``[max(0, D~ / (1 + e) - a),
    D~ / (1 - e) + a]`` (``D~`` the summed commands) and whose directions are within ``h``
    of their step's interval: its chord is in the window's box (one step of length ``D~``
    with the hull of the intervals), what a horizon adds."""
    d = np.array([m[0] for m in moves])
    iv = np.array([[[m[1], m[1] + m[2]]] for m in moves])
    lo, hi = max(0.0, d.sum() / (1 + e) - a), d.sum() / (1 - e) + a
    total = lo + where * (hi - lo)  # the true path length, split as the weights say
    weights = np.array([m[5] for m in moves]) + 1e-9
    chord = np.zeros(2)
    for (_, start, w, f, g, _), r in zip(moves, total * weights / weights.sum(), strict=True):
        theta = start + f * w + g * h  # inside [lo - h, hi + h]
        chord += r * np.array([math.cos(theta), math.sin(theta)])
    box = MotionModel(e, h, a).displacement(np.array([d.sum()]), window_hull(iv))[0]
    assert (box[:, 0] <= chord + 1e-9).all() and (chord <= box[:, 1] + 1e-9).all()


def test_horizons_from_data_names_the_bad_field():
    assert horizons_from_data([{"steps": 16}, {"steps": 4, "distance_error": 0.1}]) == (
        Horizon(4, 0.1), Horizon(16))
    for data, message in (
            ([{"steps": 1}], r"horizons\[0\]\.steps: expected a whole number of steps >= 2"),
            ([{"steps": 4, "distance_error": 1.0}], r"horizons\[0\]\.distance_error: "
                                                    r"expected 0 <= e < 1"),
            ([{"steps": 4, "b": 1}], r"horizons\[0\]\.b: unknown field"),
            ([{"distance_error": 0.1}], r"horizons\[0\]\.steps: missing"),
            ([{"steps": 4}, {"steps": 4}], r"horizons\[1\]\.steps: 4 given twice"),
            ({"steps": 4}, r"horizons: expected a list")):
        with pytest.raises(ValueError, match=message):
            horizons_from_data(data)


def test_memory_bounds_by_the_box_of_h_steps_ago_and_forgets():
    mem = HorizonMemory([Horizon(2, 0.0, 0.1)], heading_error=0.0, n=2)
    far = np.array([[[-9.0, 9.0], [-9.0, 9.0]]] * 2)
    start = np.array([[[0.0, 0.0], [0.0, 0.0]]] * 2)
    d, th = np.zeros(2), np.zeros((2, 2))
    out, dead = mem.predict(start, far, d, th)  # step 1: no box of 2 steps ago yet
    assert out.tolist() == far.tolist() and not dead.any()
    mem.forget(1, 1)  # robot 1's boxes before step 1 may be wrong
    out2, dead = mem.predict(far, far, d, th)  # step 2: step 0's box + up to 0.1 along x
    assert out2[0] == pytest.approx(np.array([[0.0, 0.1], [0.0, 0.0]]), abs=1e-15)
    assert out2[0, 0, 0] <= 0.0 and out2[0, 0, 1] >= 0.1
    assert out2[0, 1, 0] <= 0.0 <= out2[0, 1, 1]
    assert out2[1].tolist() == far[1].tolist() and not dead.any()  # robot 1: forgotten
    away = np.array([[[5.0, 6.0], [5.0, 6.0]]] * 2)
    out, dead = mem.predict(out2, away, d, th)  # step 3: from step 1's box (far): no cut
    assert out.tolist() == away.tolist() and not dead.any()
    out, dead = mem.predict(out, away, d, th)  # step 4: from step 2's (robot 0: near 0)
    assert dead.tolist() == [True, False]  # disjoint from [5, 6]: reported, box kept
    assert out.tolist() == away.tolist()
    text = Event(4, 0, (0, 0), False, "horizon").reason
    assert "box of a horizon ago" in text and "robot flagged" in text


def _with_horizons(tmp_path, a: float, horizons):
    """A simulated E1 log (relative errors within e, headings within h) given a per-step
    absolute bound ``a`` (sound: more slack) and ``horizons``."""
    lg = read_log(simulated(tmp_path))
    lg.distance_absolute_error = a
    lg.horizons = tuple(horizons)
    return read_log(write_log(tmp_path / f"h{len(horizons)}.jsonl", lg, force=True))


def test_a_team_with_horizons_keeps_the_truth_and_narrows(tmp_path):
    """The simulated true path of H steps is at most D~ / (1 - e) long with every heading
    within h of its reading: Horizon(H, e, 0, 0) holds; with a per-step a of 5 cm the
    horizons cap the growth, and the truth stays in every box."""
    env = builtin_environment("E1")
    e = read_log(simulated(tmp_path)).distance_error
    plain = _with_horizons(tmp_path, 0.05, [])
    capped = _with_horizons(tmp_path, 0.05, [Horizon(4, e), Horizon(16, e)])
    assert capped.horizons == (Horizon(4, e), Horizon(16, e)) and capped.version == 2
    a, b = track(plain, env), track(capped, env)
    assert a.contained.all() and b.contained.all()
    assert not b.summary()["empty_boxes"]
    assert b.widths.mean() < 0.95 * a.widths.mean()
    assert b.widths[-1].mean() < 0.9 * a.widths[-1].mean()
    assert main(["check-log", str(capped.path)]) == 0  # no window outside its box


def test_check_log_finds_a_window_beyond_its_horizon(tmp_path, capsys):
    lg = _with_horizons(tmp_path, 0.0, [Horizon(8, 0.0, 0.0)])
    lg.distances = lg.distances * 0.5  # the robots went twice as far as the log says
    bad = write_log(tmp_path / "bad.jsonl", lg)
    assert main(["check-log", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "windows: the true chord of 8 steps outside its horizon's box" in out


def test_header_horizons_are_checked_with_line_and_field(tmp_path):
    lg = _with_horizons(tmp_path, 0.0, [Horizon(4)])
    lines = lg.path.read_text().splitlines()
    head = json.loads(lines[0])
    head["horizons"] = [{"steps": 4, "distance_absolute_error": -1}]
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([json.dumps(head)] + lines[1:]) + "\n")
    with pytest.raises(UserError, match=r"bad\.jsonl: line 1: horizons\[0\]\."
                                        r"distance_absolute_error: expected a finite number"):
        read_log(bad)


def test_calibration_measures_horizons_and_the_import_and_bounds_carry_them(tmp_path,
                                                                           capsys):
    """Fixture robot 1: commanded 0.2 m/s, truly 0.22 m/s, straight: over 4 steps of 0.25 s
    the chord is 0.22 m against a commanded 0.2 m, so with e = 0 the smallest a is 2 cm."""
    run_dir = tmp_path / "run"
    write_fixture(run_dir)
    c = calibrate_import(read_mrclam(run_dir), margin=0.2, horizon_steps=(4,))
    (hz,) = c["horizons"]
    e0 = next(r for r in hz["by_e"] if r["e"] == 0.0)
    assert hz["steps"] == 4 and e0["a"] == pytest.approx(0.02, abs=1e-12)
    assert c["bounds"]["horizons"] == [hz["with_margin"]]
    bounds = tmp_path / "b.json"
    assert main(["calibrate", str(run_dir), "--out", str(bounds)]) == 0
    out = capsys.readouterr().out
    assert "horizon of 4 steps" in out and "horizon of 32 steps" not in out
    given = read_bounds(bounds)
    assert [h.steps for h in given["horizons"]] == [2, 4, 8, 16]  # the fixture: 16 steps
    log = tmp_path / "run.jsonl"
    assert main(["import", "mrclam", str(run_dir), "--bounds", str(bounds), "--out",
                 str(log)]) == 0
    lg = read_log(log)
    assert lg.horizons == given["horizons"]
    new, said = apply_bounds(lg, {"horizons": (Horizon(8, 0.1, 0.05),)})
    assert new.horizons == (Horizon(8, 0.1, 0.05),) and said == ["horizons 8 steps"]
    capsys.readouterr()
    assert main(["track", str(log), "--use-bearing", "--use-range", "--json",
                 str(tmp_path / "s.json")]) == 0
    assert json.loads((tmp_path / "s.json").read_text())["containment"] == 1.0
    main(["check-log", str(log)])  # (the fixture's robot 2 creeps sideways: compass)
    assert "horizon's box" not in capsys.readouterr().out
    data = json.loads(bounds.read_text())
    data["bounds"]["horizons"] = [{"steps": 0}]
    bounds.write_text(json.dumps(data))
    with pytest.raises(UserError, match=r"bounds\.horizons\[0\]\.steps: expected a whole"):
        read_bounds(bounds)


def test_windows_match_a_plain_sum_and_hull():
    rng = np.random.default_rng(3)
    d = rng.uniform(0, 1, (20, 3))
    lo = rng.uniform(-math.pi, math.pi, (20, 3))
    iv = np.stack([lo, lo + rng.uniform(0, 0.2, (20, 3))], axis=-1)
    D, hull = windows(d, iv, 5)
    assert D.shape == (16, 3) and hull.shape == (16, 3, 2)
    for j in range(16):
        assert D[j] == pytest.approx(d[j:j + 5].sum(axis=0))
        assert hull[j].tolist() == window_hull(iv[j:j + 5]).tolist()


def _oracle_bound(past_box, dists, heads, hz: Horizon, h: float) -> np.ndarray:
    """Plain Python: the box of one window (math.fsum path, hull relative to the last
    interval, the motion model's box) added to the box of H steps ago, unrounded."""
    total = math.fsum(dists)
    ref = heads[-1][0]
    lo, hi = math.inf, -math.inf
    for a, b in heads:
        m = math.floor((a - ref) / (2 * math.pi) + 0.5)
        lo, hi = min(lo, a - 2 * math.pi * m), max(hi, b - 2 * math.pi * m)
    box = MotionModel(hz.distance_error, h, hz.distance_absolute_error,
                      hz.displacement_error).displacement(np.array([total]),
                                                          np.array([[lo, hi]]))[0]
    return past_box + box


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([Horizon(2, 0.05, 0.01, 0.002),
                                                   Horizon(5, 0.02, 0.03, 0.0),
                                                   Horizon(9, 0.0, 0.0, 0.01)]))
def test_the_compiled_bound_is_the_plain_one_rounded_outward(seed, hz):
    """Random boxes and motions (a ring longer than one turn of it): the compiled bound
    holds the plain one and is within 1e-9 m of it."""
    rng = np.random.default_rng(seed)
    h, n = 0.05, 3
    mem = HorizonMemory([hz], h, n)
    boxes, dists, heads = [], [], []
    for k in range(1, 3 * hz.steps):
        lo = rng.uniform(-5, 5, (n, 2))
        prev = np.stack([lo, lo + rng.uniform(0, 2, (n, 2))], axis=-1)
        boxes.append(prev)
        d = rng.uniform(0, 0.3, n) * (rng.uniform(size=n) < 0.8)
        th0 = rng.uniform(-4, 4, n)
        iv = np.stack([th0, th0 + rng.uniform(0, 0.4, n)], axis=-1)
        dists.append(d)
        heads.append(iv)
        wide = np.tile([[-50.0, 50.0]], (n, 2, 1))
        out, dead = mem.predict(prev, wide, d, iv)
        assert not dead.any()
        want = wide.copy()
        if k - hz.steps >= 0:
            for i in range(n):
                want[i] = _oracle_bound(boxes[k - hz.steps][i],
                                        [x[i] for x in dists[k - hz.steps:]],
                                        [tuple(x[i]) for x in heads[k - hz.steps:]], hz, h)
        assert (out[..., 0] <= want[..., 0]).all() and (out[..., 1] >= want[..., 1]).all()
        assert np.allclose(out, want, atol=1e-9)


def test_calibrate_horizons_option(tmp_path, capsys):
    run_dir = tmp_path / "run"
    write_fixture(run_dir)
    none = tmp_path / "none.json"
    assert main(["calibrate", str(run_dir), "--horizons", "none", "--out", str(none)]) == 0
    assert "horizon of" not in capsys.readouterr().out
    assert read_bounds(none)["horizons"] == ()
    some = tmp_path / "some.json"
    assert main(["calibrate", str(run_dir), "--horizons", "3,5", "--out", str(some)]) == 0
    assert [h.steps for h in read_bounds(some)["horizons"]] == [3, 5]
    capsys.readouterr()
    assert main(["calibrate", str(run_dir), "--horizons", "1,4", "--out",
                 str(tmp_path / "bad.json")]) == 2
    assert "--horizons: every value must be >= 2, got '1,4'" in capsys.readouterr().err
    assert not (tmp_path / "bad.json").exists()
