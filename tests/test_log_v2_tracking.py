"""The estimator on version 2 logs: landmarks, heading intervals, the absolute odometry bound,
measured bearings and ranges, what is emulated; version 1 logs track exactly as before."""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visloc.cli import main
from visloc.estimate.config import Estimator
from visloc.estimate.motion import MotionModel
from visloc.estimate.team import Team
from visloc.logs import LogWriter, read_log, track
from visloc.maps import builtin_environment
from visloc.sim import true_visibility

DATA = Path(__file__).resolve().parent / "data"


# ----------------------------------------------------------------------------- heading hulls

#: An enclosure of libm's error on cos and sin (glibc: < 1 ulp on [-1, 1], 1 ulp <= 2**-52).
LIBM = Fraction(1, 2**52)


def chord_enclosure(pieces: list[tuple[Fraction, float]]) -> tuple[tuple[Fraction, Fraction],
                                                                      tuple[Fraction, Fraction]]:
    """The exact chord ``Σ ℓ_k (cos θ_k, sin θ_k)`` of a path of straight pieces ``(ℓ_k, θ_k)``
    (rational lengths), enclosed in rational arithmetic from libm's cos and sin widened by
    :data:`LIBM` within ``[-1, 1]`` (the oracle: it holds the real chord whatever the
    rounding)."""
    x_lo = x_hi = y_lo = y_hi = Fraction(0)
    for ell, theta in pieces:
        c, s = Fraction(math.cos(theta)), Fraction(math.sin(theta))
        x_lo += ell * max(c - LIBM, Fraction(-1))
        x_hi += ell * min(c + LIBM, Fraction(1))
        y_lo += ell * max(s - LIBM, Fraction(-1))
        y_hi += ell * min(s + LIBM, Fraction(1))
    return (x_lo, x_hi), (y_lo, y_hi)


@st.composite
def arcs(draw):
    """A measured step and a true path consistent with it: the heading interval ``[lo, hi]``,
    the bounds ``e``, ``a``, ``h``, the measured distance, and the path's pieces (lengths
    summing to a true distance the odometry bound allows, every heading in ``[lo - h,
    hi + h]``)."""
    lo = draw(st.floats(-10.0, 10.0))
    hi = lo + draw(st.floats(0.0, 3.0))
    e, a, h = draw(st.floats(0.0, 0.3)), draw(st.floats(0.0, 0.1)), draw(st.floats(0.0, 0.2))
    d_meas = draw(st.floats(0.0, 5.0))
    dlo, dhi = MotionModel(e, h, a).distances(np.array([d_meas]))[0]
    t = Fraction(draw(st.floats(0.0, 1.0)))
    d_true = Fraction(dlo) + t * (Fraction(dhi) - Fraction(dlo))  # exact, in [dlo, dhi]
    k = draw(st.integers(1, 12))
    shares = [Fraction(x) + Fraction(1, 1000)
              for x in draw(st.lists(st.floats(0.0, 1.0), min_size=k, max_size=k))]
    lengths = [d_true * x / sum(shares) for x in shares]  # summing to d_true exactly
    if draw(st.booleans()):  # a constant turn: the arc from one end of the hull to the other
        thetas = np.linspace(lo - h, hi + h, k)
    else:
        thetas = [lo - h + draw(st.floats(0.0, 1.0)) * (hi - lo + 2 * h) for _ in range(k)]
    thetas = np.clip(thetas, lo - h, hi + h)
    return (lo, hi), e, a, h, d_meas, list(zip(lengths, np.asarray(thetas).tolist(),
                                               strict=True))


@settings(max_examples=400, deadline=None)
@given(arcs())
def test_interval_heading_prediction_holds_every_chord(arc):
    """``[d] (cos [lo - h, hi + h], sin [...])`` holds the chord of every path whose length the
    odometry allows and whose heading stays in ``[lo - h, hi + h]`` (DESIGN section 10)."""
    (lo, hi), e, a, h, d_meas, pieces = arc
    box = MotionModel(e, h, a).displacement(np.array([d_meas]), np.array([[lo, hi]]))[0]
    (x_lo, x_hi), (y_lo, y_hi) = chord_enclosure(pieces)
    assert Fraction(box[0, 0]) <= x_lo and x_hi <= Fraction(box[0, 1])
    assert Fraction(box[1, 0]) <= y_lo and y_hi <= Fraction(box[1, 1])


@settings(max_examples=400, deadline=None)
@given(arcs(), st.floats(0.0, 0.05))
def test_displacement_error_holds_every_chord_within_b(arc, b):
    """``[d] (cos [θ], sin [θ]) + [-b, b]²`` holds every displacement within ``b`` (on each
    axis) of a chord of the exact sector: a path the odometry and compass allow plus any
    direction-free ``ν``, ``|ν_x|, |ν_y| <= b`` (exact rational arithmetic: the chord's
    enclosure widened by exactly ``b``, the extreme ``ν``, lies in the box)."""
    (lo, hi), e, a, h, d_meas, pieces = arc
    box = MotionModel(e, h, a, b).displacement(np.array([d_meas]), np.array([[lo, hi]]))[0]
    (x_lo, x_hi), (y_lo, y_hi) = chord_enclosure(pieces)
    nu = Fraction(b)
    assert Fraction(box[0, 0]) <= x_lo - nu and x_hi + nu <= Fraction(box[0, 1])
    assert Fraction(box[1, 0]) <= y_lo - nu and y_hi + nu <= Fraction(box[1, 1])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 5.0), st.floats(-1e3, 1e3)), min_size=1,
                max_size=10), st.floats(0.0, 0.3), st.floats(0.0, 0.5), st.floats(0.0, 0.2))
def test_a_point_interval_is_the_number_bit_for_bit(readings, e, h, a):
    """``[θ~, θ~]`` gives the very displacement and heading bounds of ``θ~``."""
    d = np.array([u for u, _ in readings])
    th = np.array([v for _, v in readings])
    mm = MotionModel(e, h, a)
    both = np.stack([th, th], axis=-1)
    assert mm.displacement(d, both).tobytes() == mm.displacement(d, th).tobytes()
    assert mm.headings(both).tobytes() == mm.headings(th).tobytes()


def test_interval_heading_exact_values():
    """A step of 1 m turning from 0 to 90° (h = 0): the box is ``[0, 1] x [0, 1]`` up to
    outward rounding, and the cameras' axes are ``[0, π/2]``."""
    mm = MotionModel(0.0, 0.0)
    box = mm.displacement(np.array([1.0]), np.array([[0.0, math.pi / 2]]))[0]
    assert box[0, 0] <= 0.0 and box[0, 0] == pytest.approx(0.0, abs=1e-15)
    assert box[1, 0] <= 0.0 and box[1, 0] == pytest.approx(0.0, abs=1e-15)
    assert box[0, 1] >= 1.0 and box[0, 1] == pytest.approx(1.0, abs=1e-15)
    assert box[1, 1] >= 1.0 and box[1, 1] == pytest.approx(1.0, abs=1e-15)
    team = Team.around([[0.0, 0.0]], 0.5, inner=np.zeros((0, 2, 2)),
                       outer=np.zeros((0, 2, 2)), heading_error=0.0, distance_error=0.0)
    team.predict([1.0], [[0.0, math.pi / 2]])
    assert team._axes.tolist() == [[0.0, math.pi / 2]]
    with pytest.raises(ValueError, match=r"headings\[0\]: expected an interval \[lo, hi\]"):
        team.predict([1.0], [[1.0, 0.0]])
    with pytest.raises(ValueError, match=r"headings: expected shape \(1,\) or \(1, 2\)"):
        team.predict([1.0], [[0.0, 1.0, 2.0]])


# ----------------------------------------------------------------------------- v2 logs

def simulated(tmp_path: Path, env: str = "E1", robots: int = 4, steps: int = 30,
              seed: int = 1) -> Path:
    path = tmp_path / f"sim_{env}_{robots}_{steps}_{seed}.jsonl"
    if not path.exists():
        assert main(["simulate", "--env", env, "--robots", str(robots), "--steps", str(steps),
                     "--seed", str(seed), "--out", str(path)]) == 0
    return path


def to_v2(v1: Path, out: Path, landmarks_xy=None, half: float = 0.02, *,
          bearing_delta: float | None = None, range_eps: float | None = None,
          widen: float = 0.0, emulated=(), landmark_columns: bool = True,
          camera: tuple[float, float] | None = None) -> Path:
    """A version 2 log of a simulated log: landmarks at ``landmarks_xy`` (boxes ± ``half``)
    with the exact readings of the robots about them (the robots' own readings kept),
    measured bearings (from the measured heading, ± ``bearing_delta`` + the compass bound:
    sound, see below) and ranges (± ``range_eps``), headings widened to ``[θ~ - widen,
    θ~ + widen]``. ``landmark_columns=False``: the landmarks' columns are all "." (no
    reading), the log otherwise the same. ``camera``: ``(half-angle rad, range m)`` of the
    log's sensor: a landmark is then "1" where it is visible, in range and inside the cone
    about every heading within ``h`` of the measured one (so inside the true cone), else
    "." (a "0" of a limited sensor proves nothing about occlusion)."""
    lg = read_log(v1)
    env = builtin_environment(lg.env)
    n = lg.robots
    lm_xy = np.zeros((0, 2)) if landmarks_xy is None else np.asarray(landmarks_xy, float)
    m = len(lm_xy)
    lm = np.stack([lm_xy - half, lm_xy + half], axis=-1)
    with LogWriter(out, distance_error=lg.distance_error, heading_error=lg.heading_error,
                   initial_boxes=lg.initial_boxes, env=lg.env, truth=lg.truth[0],
                   landmarks=lm, landmark_names=[f"L{j + 1}" for j in range(m)],
                   names=[f"r{i + 1}" for i in range(n)], emulated=list(emulated),
                   version=2, force=True) as w:
        for k in range(1, lg.steps + 1):
            pos = np.concatenate([lg.truth[k], lm_xy])
            exact = true_visibility(pos, env.obstacle_edges)
            rel = pos[None, :, :] - lg.truth[k][:, None, :]  # (n, n + m, 2)
            cols = exact[:n, n:].astype(np.int8)
            if camera is not None:
                half, reach = camera
                off = np.arctan2(rel[:, n:, 1], rel[:, n:, 0]) - lg.headings[k - 1][:, None]
                off = np.abs((off + math.pi) % (2 * math.pi) - math.pi)
                sure = (exact[:n, n:] & (off <= half - lg.heading_error - 1e-9)
                        & (np.hypot(rel[:, n:, 0], rel[:, n:, 1]) <= reach - 1e-9))
                cols = np.where(sure, 1, -1).astype(np.int8)
            reads = np.concatenate([lg.readings[k - 1], cols if landmark_columns
                                    else -np.ones((n, m), np.int8)], axis=1)
            seen = reads == 1
            seen[np.arange(n), np.arange(n)] = False
            bearings = ranges = None
            if bearing_delta is not None:
                # the bearing from the measured heading θ~: the camera axis is in θ~ ± h, so
                # the cone θ~ ± h + β holds the true direction whatever the true heading
                beta = np.arctan2(rel[..., 1], rel[..., 0]) - lg.headings[k - 1][:, None]
                beta = (beta + math.pi) % (2 * math.pi) - math.pi
                bearings = np.stack([beta - bearing_delta, beta + bearing_delta], axis=-1)
                bearings[~seen] = np.nan
            if range_eps is not None:
                r = np.hypot(rel[..., 0], rel[..., 1])
                ranges = np.stack([np.maximum(0.0, r - range_eps), r + range_eps], axis=-1)
                ranges[~seen] = np.nan
            head = lg.headings[k - 1]
            if widen:
                head = np.stack([head - widen, head + widen], axis=-1)
            w.write_step(lg.distances[k - 1], head, reads, truth=lg.truth[k],
                         bearings=bearings, ranges=ranges)
    return out


def mean_width(result) -> float:
    return float(result.widths.mean())


@pytest.fixture(scope="module")
def e1_log(tmp_path_factory) -> Path:
    return simulated(tmp_path_factory.mktemp("sim"))


#: Landmarks near E1's corners (outside its obstacles).
E1_LANDMARKS = [[0.5, 0.5], [9.5, 9.5], [0.5, 9.5], [9.5, 0.5]]


def test_landmark_sightings_tighten_the_boxes_and_keep_the_truth(e1_log, tmp_path):
    env = builtin_environment("E1")
    with_lm = read_log(to_v2(e1_log, tmp_path / "lm.jsonl", E1_LANDMARKS))
    without = read_log(to_v2(e1_log, tmp_path / "none.jsonl", E1_LANDMARKS,
                             landmark_columns=False))
    n = with_lm.robots
    assert (with_lm.readings[:, :, n:] == 1).sum() >= 10  # robots do see landmarks
    assert (without.readings[:, :, n:] == -1).all()
    a, b = track(with_lm, env), track(without, env)
    plain = track(read_log(e1_log), env)
    assert a.contained.all() and b.contained.all()
    # no landmark reading: the boxes of the version 1 log, bit for bit
    assert b.boxes.tobytes() == plain.boxes.tobytes()
    assert mean_width(a) < 0.9 * mean_width(b)
    assert (a.widths <= b.widths + 1e-12).all()  # never wider (more sound contractions)
    assert a.summary()["containment"] == 1.0 and not a.summary()["empty_boxes"]


@pytest.mark.parametrize("kind", ["outliers", "fov"])
def test_landmarks_with_tolerated_outliers_and_a_camera(kind, e1_log, tmp_path):
    """With ``outliers=1`` (the history detector on) and with a field of view (ordered
    readings, the cameras' axes): sound, tighter, the landmarks unchanged."""
    env = builtin_environment("E1")
    if kind == "fov":
        v1 = DATA / "track_v1_fov.jsonl"  # E1, fov 120 degrees, range 6 m
        est = Estimator(sensor=read_log(v1).sensor)
        camera = (math.radians(60), 6.0)
    else:
        v1, est, camera = e1_log, Estimator(outliers=1), None
    with_lm = read_log(to_v2(v1, tmp_path / "lm.jsonl", E1_LANDMARKS, camera=camera))
    without = read_log(to_v2(v1, tmp_path / "none.jsonl", E1_LANDMARKS, camera=camera,
                             landmark_columns=False))
    n = with_lm.robots
    assert (with_lm.readings[:, :, n:] == 1).sum() >= 10
    a, b = track(with_lm, env, est), track(without, env, est)
    assert a.contained.all() and b.contained.all()
    assert b.boxes.tobytes() == track(read_log(v1), env, est).boxes.tobytes()
    assert mean_width(a) < mean_width(b)
    assert not a.flagged.any() and not a.summary()["empty_boxes"]


def test_landmarks_do_not_move_take_no_prior_and_see_nothing(e1_log, tmp_path):
    """A landmark inside an obstacle of E1 (where no robot may be: the free-space prior would
    empty a robot's box there) is kept as given; the landmarks' boxes never change."""
    env = builtin_environment("E1")
    inside = [7.0, 2.5]  # in the obstacle [5.5, 8] x [1.5, 3.5]
    from visloc.logs.check import _inside_solid

    assert _inside_solid(env, np.array([inside]))[0]
    assert Estimator().prior(env).contract(np.array([[[6.95, 7.05], [2.45, 2.55]]]))[0, 0, 0] \
        > 7.05  # the prior empties such a box
    lg = read_log(to_v2(e1_log, tmp_path / "lm.jsonl", E1_LANDMARKS + [inside], half=0.05))
    est = Estimator()
    team = est.team(env, lg.initial_boxes, distance_error=lg.distance_error,
                    heading_error=lg.heading_error, landmarks=lg.landmarks)
    assert team.n == lg.robots and team.subjects == lg.robots + 5
    for k in range(1, lg.steps + 1):
        team.predict(lg.distances[k - 1], lg.headings[k - 1])
        team.update(lg.visibility(k))
        assert team.landmarks.tobytes() == lg.landmarks.tobytes()
        assert team.boxes.shape == (lg.robots, 2, 2) and team.flagged.shape == (lg.robots,)
    assert not any(e.robot >= lg.robots for e in team.events)
    with pytest.raises(ValueError, match=r"visibility: expected an \(4, 9\) matrix"):
        team.update(np.ones((4, 4), bool))
    with pytest.raises(ValueError, match="landmarks: the paper's sequential pass"):
        Estimator.paper().team(env, lg.initial_boxes, landmarks=lg.landmarks)
    with pytest.raises(ValueError, match="landmarks: not supported with a smoothing window"):
        Estimator(window=3).team(env, lg.initial_boxes, landmarks=lg.landmarks)


def test_heading_intervals_track_soundly_and_a_point_interval_changes_nothing(e1_log,
                                                                             tmp_path):
    env = builtin_environment("E1")
    plain = track(read_log(e1_log), env)
    point = read_log(to_v2(e1_log, tmp_path / "point.jsonl", widen=0.0))
    assert point.version == 2 and not point.heading_intervals
    lg = read_log(to_v2(e1_log, tmp_path / "wide.jsonl", widen=0.05))
    assert lg.heading_intervals and lg.headings.shape == (lg.steps, lg.robots, 2)
    wide = track(lg, env)
    assert track(point, env).boxes.tobytes() == plain.boxes.tobytes()
    assert wide.contained.all()
    assert mean_width(wide) > mean_width(plain)  # a wider heading: wider boxes


@pytest.mark.parametrize("field", ["distance_absolute_error", "displacement_error"])
def test_motion_bounds_of_the_header_reach_the_motion_model(e1_log, tmp_path, field):
    """The header's ``distance_absolute_error`` (the motion model's ``a``) and
    ``displacement_error`` (its ``b``): written (version 2) and read back, the boxes are
    those of a team built with it, wider than without it, and hold the truth."""
    env = builtin_environment("E1")
    lg = read_log(e1_log)
    setattr(lg, field, 0.01)
    out = tmp_path / "a.jsonl"
    from visloc.logs import write_log

    write_log(out, lg)
    assert json.loads(out.read_text().splitlines()[0])[field] == 0.01
    back = read_log(out)
    assert back.version == 2 and getattr(back, field) == 0.01
    for est, visibility in ((Estimator(priors="none"), False), (Estimator(), True)):
        got = track(back, env, est, visibility=visibility)
        team = est.team(env, lg.initial_boxes, distance_error=lg.distance_error,
                        heading_error=lg.heading_error, **{field: 0.01})
        for k in range(1, lg.steps + 1):
            team.predict(lg.distances[k - 1], lg.headings[k - 1])
            if visibility:
                team.update(lg.visibility(k))
            assert got.boxes[k].tobytes() == team.boxes.tobytes()
        base = track(read_log(e1_log), env, est, visibility=visibility)
        assert got.contained.all()
        assert mean_width(got) > mean_width(base)
        if not visibility:  # the prediction alone: wider at every step
            assert np.all(got.widths[1:] > base.widths[1:])


def test_track_uses_bearing_and_range_when_asked(e1_log, tmp_path, capsys):
    log = to_v2(e1_log, tmp_path / "br.jsonl", E1_LANDMARKS, bearing_delta=0.05,
                range_eps=0.05,
                emulated=["bearing, range: exact from the simulation's truth, ± 0.05"])
    runs = {}
    for name, flags in (("none", []), ("bearing", ["--use-bearing"]),
                        ("range", ["--use-range"]), ("both", ["--use-bearing", "--use-range"])):
        js = tmp_path / f"{name}.json"
        assert main(["track", str(log), "--json", str(js), *flags]) == 0
        out = capsys.readouterr().out
        assert out.rstrip().endswith(
            "emulated: bearing, range: exact from the simulation's truth, ± 0.05"), out
        runs[name] = json.loads(js.read_text())
        assert runs[name]["emulated"] == [
            "bearing, range: exact from the simulation's truth, ± 0.05"]
        assert runs[name]["containment"] == 1.0 and runs[name]["empty_boxes"] == 0
    width = {k: v["avg_width_x_cm"] + v["avg_width_y_cm"] for k, v in runs.items()}
    assert width["bearing"] < width["none"] and width["range"] < width["none"]
    assert width["both"] < min(width["bearing"], width["range"])
    assert width["both"] < 0.8 * width["none"]
    # the API agrees with the command
    lg = read_log(log)
    api = track(lg, builtin_environment("E1"), use_bearing=True, use_range=True)
    assert api.summary()["avg_width_x_cm"] == runs["both"]["avg_width_x_cm"]


def test_use_bearing_on_a_log_without_is_an_error(e1_log, capsys):
    assert main(["track", str(e1_log), "--use-bearing"]) == 2
    err = capsys.readouterr().err
    assert err == (f"visloc track: error: --use-bearing: {e1_log} has no measured bearing (no "
                   "step line has 'bearing')\n")
    assert main(["track", str(e1_log), "--use-range", "--no-visibility"]) == 2
    assert "--use-range: needs the visibility readings" in capsys.readouterr().err
    with pytest.raises(ValueError, match="ranges: the log has no measured range"):
        track(read_log(e1_log), builtin_environment("E1"), use_range=True)


# ----------------------------------------------------------------------------- version 1

V1_LOGS = {"e2": "track_v1_e2.jsonl", "fov": "track_v1_fov.jsonl"}


@pytest.mark.parametrize("name", sorted(V1_LOGS))
def test_version_1_logs_track_to_the_boxes_of_before(name):
    """The boxes recorded (``data/track_v1_before.npz``) by the code before version 2 (the
    commit before ``log v2:``) from the same logs: bit for bit, for the default estimator,
    ``outliers=1``, the paper's and the odometry-only baseline."""
    from visloc.core.conditions import SensorSpec

    want = np.load(DATA / "track_v1_before.npz")
    lg = read_log(DATA / V1_LOGS[name])
    env = builtin_environment(lg.env)
    sensor = lg.sensor if lg.sensor is not None else SensorSpec()
    for est_name, est in (("default", Estimator(sensor=sensor)),
                          ("outliers", Estimator(sensor=sensor, outliers=1)),
                          ("paper", Estimator.paper(sensor=sensor))):
        got = track(lg, env, est).boxes
        assert got.tobytes() == want[f"{name}_{est_name}"].tobytes(), est_name
    got = track(lg, env, Estimator(priors="none"), visibility=False).boxes
    assert got.tobytes() == want[f"{name}_odometry"].tobytes()


# ----------------------------------------------------------------------------- other commands

def test_check_log_plot_animate_and_widths_read_a_version_2_log(e1_log, tmp_path, capsys):
    log = to_v2(e1_log, tmp_path / "v2.jsonl", E1_LANDMARKS, bearing_delta=0.05,
                range_eps=0.05, widen=0.02, emulated=["compass: simulated"])
    assert main(["check-log", str(log)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [f"{log}: emulated: compass: simulated",
                   f"{log}: OK: 4 robots, 4 landmarks, 30 steps, map E1, with truth"]
    for cmd, name in (("plot", "state.png"), ("plot-widths", "widths.png"),
                      ("animate", "run.gif")):
        extra = ["--every", "10"] if cmd == "animate" else []
        assert main([cmd, str(log), "--out", str(tmp_path / name), *extra]) == 0, cmd
        text = capsys.readouterr().out
        assert "emulated: compass: simulated" in text and (tmp_path / name).stat().st_size
    # the landmarks are drawn as marked boxes, with their names
    from visloc.plot import plot_state

    lg = read_log(log)
    fig = plot_state(builtin_environment("E1"), lg.truth[5], lg.initial_boxes,
                     lg.readings[4], landmarks=lg.landmarks,
                     landmark_labels=list(lg.landmark_names))
    texts = {t.get_text().strip() for t in fig.axes[0].texts}
    assert {"L1", "L2", "L3", "L4"} <= texts
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "landmark (fixed, its box)" in labels


def test_check_log_with_a_displacement_error(e1_log, tmp_path, capsys):
    """A true position 5 cm sideways of the path: the compass check finds the two moves into
    and out of it; with ``b`` = 6 cm the motion model covers them (no finding); with ``b`` =
    1 cm the moves are outside the motion model's grown box."""
    from visloc.logs import write_log

    lg = read_log(e1_log)
    lg.truth = lg.truth.copy()
    th = lg.headings[3, 1]
    lg.truth[4, 1] += 0.05 * np.array([-math.sin(th), math.cos(th)])
    paths = {}
    for b in (0.0, 0.06, 0.01):
        lg.displacement_error = b
        paths[b] = tmp_path / f"b{b}.jsonl"
        write_log(paths[b], lg)
    assert main(["check-log", str(paths[0.0])]) == 1
    out = capsys.readouterr().out
    assert "robot-steps: compass beyond its declared bound (heading_error" in out
    assert main(["check-log", str(paths[0.06])]) == 0
    capsys.readouterr()
    assert main(["check-log", str(paths[0.01])]) == 1
    out = capsys.readouterr().out
    assert "2 robot-steps: the true move outside the motion model's displacement box " \
           "(distance_error 0.01, heading_error" in out and "displacement_error 0.01 m)" in out
    assert "(first: step 4, robot 1)" in out


def test_check_log_odometry_with_an_absolute_part(e1_log, tmp_path, capsys):
    """A creep within ``a`` is no finding; the check uses the motion model's ``[d]``."""
    lg = read_log(e1_log)
    lg.distances = lg.distances.copy()
    lg.distances[3, 1] = max(0.0, lg.distances[3, 1] - 0.004)  # 4 mm short
    from visloc.logs import write_log

    strict, loose = tmp_path / "strict.jsonl", tmp_path / "loose.jsonl"
    write_log(strict, lg)
    lg.distance_absolute_error = 0.005
    write_log(loose, lg)
    assert main(["check-log", str(strict)]) == 1
    assert "1 robot-step: odometry beyond its declared bound (distance_error 0.01) (first: " \
           "step 4, robot 1)" in capsys.readouterr().out
    assert main(["check-log", str(loose)]) == 0
    capsys.readouterr()


def test_track_outputs_of_a_version_2_log_are_the_robots(e1_log, tmp_path, capsys):
    """CSV, TUM and the point estimate (its readings: the robots' of each other; its heading:
    an interval's middle) of a log with landmarks and heading intervals."""
    log = to_v2(e1_log, tmp_path / "v2.jsonl", E1_LANDMARKS, widen=0.02)
    csv, tum = tmp_path / "b.csv", tmp_path / "tum"
    assert main(["track", str(log), "--out", str(csv), "--tum", str(tum), "--point",
                 "particles", "--particles", "50"]) == 0
    capsys.readouterr()
    rows = csv.read_text().splitlines()
    assert len(rows) == 1 + 31 * 4 and rows[-1].startswith("30,3,")
    assert sorted(p.name for p in tum.iterdir()) == sorted(
        [f"robot_0{i}.tum" for i in range(4)] + [f"truth_0{i}.tum" for i in range(4)]
        + [f"point_0{i}.tum" for i in range(4)])


def test_check_log_finds_ranges_and_bearings_the_truth_contradicts(e1_log, tmp_path, capsys):
    from visloc.logs import write_log

    lg = read_log(to_v2(e1_log, tmp_path / "v2.jsonl", E1_LANDMARKS, bearing_delta=0.05,
                        range_eps=0.05))
    n = lg.robots
    k, i = np.argwhere(~np.isnan(lg.ranges[:, :, :n, 0]))[0][:2]  # a robot's range of a robot
    j = int(np.flatnonzero(~np.isnan(lg.ranges[k, i, :n, 0]))[0])
    kl, il, jl = np.argwhere(~np.isnan(lg.ranges[:, :, n:, 0]))[0]  # of a landmark
    lg.ranges = lg.ranges.copy()
    lg.bearings = lg.bearings.copy()
    lg.ranges[k, i, j] += 0.2  # 20 cm too far: beyond the truth
    lg.ranges[kl, il, n + jl] -= 0.2  # too near the landmark's box
    lg.bearings[k, i, j] += 0.3  # 0.3 rad off, more than 0.05 + h
    bad = tmp_path / "bad.jsonl"
    write_log(bad, lg)
    assert main(["check-log", str(bad)]) == 1
    out = capsys.readouterr().out.splitlines()
    fk, fi, fj = min((int(k), int(i), j), (int(kl), int(il), n + int(jl)))
    assert out[0] == (f"{bad}: 2 readings: a measured range the truth is outside of (first: step "
                      f"{fk + 1}, robot {fi} about robot {fj})")
    assert out[1] == (f"{bad}: 1 reading: a measured bearing the truth is outside of (first: "
                      f"step {k + 1}, robot {i} about robot {j})")
    assert out[2] == f"{bad}: 2 kinds of finding: 4 robots, 4 landmarks, 30 steps, map E1, " \
                     "with truth"


def test_export_bag_refuses_what_a_bag_cannot_hold(e1_log, tmp_path, capsys):
    pytest.importorskip("rosbags")
    log = to_v2(e1_log, tmp_path / "v2.jsonl", E1_LANDMARKS, widen=0.02)
    assert main(["export-bag", str(log), "--out", str(tmp_path / "bag")]) == 2
    assert capsys.readouterr().err == (
        f"visloc export-bag: error: {log}: a bag cannot hold this log's heading intervals "
        "(version 2): its topics carry one heading per step, no measured bearing or range, "
        "no camera axis, no horizon and no detection zone\n")
    assert not (tmp_path / "bag").exists()
    from visloc.estimate.horizons import Horizon
    from visloc.logs import write_log

    lg = read_log(e1_log)
    lg.horizons = (Horizon(4),)
    with_h = write_log(tmp_path / "h.jsonl", lg)
    assert main(["export-bag", str(with_h), "--out", str(tmp_path / "bag2")]) == 2
    assert "a bag cannot hold this log's horizons (version 2)" in capsys.readouterr().err
    assert not (tmp_path / "bag2").exists()
    # a bag's "not seen" knows no detection zone: it would read as the camera's own
    from visloc.core.conditions import ConditionSpec, SensorSpec

    lg = read_log(e1_log)
    lg.sensor = SensorSpec(SensorSpec.from_limits(max_range=4.0, fov=120.0).conditions + (
        ConditionSpec.make("detection_zone", degrees=60, r=2),))
    zoned = write_log(tmp_path / "z.jsonl", lg)
    assert main(["export-bag", str(zoned), "--out", str(tmp_path / "bag3")]) == 2
    assert "a bag cannot hold this log's detection zone (version 2)" in capsys.readouterr().err
    assert not (tmp_path / "bag3").exists()
