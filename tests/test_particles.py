"""The particle point estimator confined to the boxes (visloc.estimate.particles)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visloc
from visloc.estimate import particle_kernels as K
from visloc.estimate.config import Estimator
from visloc.estimate.particles import PointEstimator
from visloc.sim import Simulator, simulate
from visloc.sim.faults import Faults, Kidnap


def _inside(boxes, pts):
    """``pts`` ``(n, ..., 2)`` inside ``boxes`` ``(n, 2, 2)``, per point."""
    lo, hi = boxes[:, None, :, 0], boxes[:, None, :, 1]
    p = pts.reshape(len(boxes), -1, 2)
    return np.all((lo <= p) & (p <= hi), axis=-1)


def test_moments_match_numpy_reference():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(3, 40, 2)) * [2.0, 0.5]
    W = rng.random((3, 40))
    W[1, :30] = 0.0
    W /= W.sum(axis=1, keepdims=True)
    mean, cov, hull = K.moments(X, W)
    for i in range(3):
        np.testing.assert_allclose(mean[i], np.average(X[i], axis=0, weights=W[i]), rtol=1e-12)
        ref = np.cov(X[i].T, aweights=W[i], bias=True)
        np.testing.assert_allclose(cov[i], ref, rtol=1e-10, atol=1e-14)
        pos = X[i][W[i] > 0]
        np.testing.assert_array_equal(hull[i, :, 0], pos.min(axis=0))
        np.testing.assert_array_equal(hull[i, :, 1], pos.max(axis=0))


def test_pairing_is_a_permutation_per_robot():
    rng = np.random.default_rng(0)
    X = rng.random((3, 50, 2))
    X0 = X.copy()
    Y = K.paired(X, rng.random((3, 50)))
    np.testing.assert_array_equal(X, X0)  # X itself untouched
    for j in range(3):
        assert sorted(map(tuple, Y[j])) == sorted(map(tuple, X[j]))
    assert not np.array_equal(Y, X)


def test_systematic_resampling_exact():
    X = np.array([[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]])
    W = np.array([[0.5, 0.5, 0.0, 0.0]])  # ESS 2 < 0.75 * 4: resampled
    done = K.resample(X, W, np.array([0.5]), 0.75)
    assert done.tolist() == [True]
    np.testing.assert_array_equal(X[0, :, 0], [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(W, np.full((1, 4), 0.25))
    X2, W2 = X.copy(), W.copy()  # equal weights: ESS = P, not resampled
    assert K.resample(X2, W2, np.array([0.1]), 0.5).tolist() == [False]
    np.testing.assert_array_equal(X2, X)


def test_confine_moves_outside_particles_and_keeps_inside_distribution():
    X = np.array([[[0.5, 0.5], [0.2, 0.8], [5.0, 5.0], [-1.0, 0.5]]])
    W = np.full((1, 4), 0.25)
    box = np.array([[[0.0, 1.0], [0.0, 1.0]]])
    reseeded = K.confine(X, W, box, np.array([[0.1, 0.9, 0.3, 0.7]]))
    assert reseeded.tolist() == [False]
    assert _inside(box, X).all()
    np.testing.assert_allclose(W, [[0.5, 0.5, 0.0, 0.0]])
    mean, _, _ = K.moments(X, W)
    np.testing.assert_allclose(mean[0], [0.35, 0.65])  # the inside particles' mean


def test_collapsed_set_is_reseeded_uniformly_in_the_box():
    pe = PointEstimator(np.array([[[0.0, 1.0], [0.0, 1.0]]] * 2), np.zeros((0, 2, 2)),
                        particles=300, seed=1)
    far = np.array([[[5.0, 6.0], [5.0, 7.0]], [[0.0, 1.0], [0.0, 1.0]]])
    pe.update(np.ones((2, 2), dtype=bool), far)
    assert pe.last_reseeded.tolist() == [True, False] and pe.reseeds == 1
    assert _inside(far, pe.X).all()
    # uniform in [5, 6] x [5, 7]: both halves of each side are populated
    x, y = pe.X[0, :, 0], pe.X[0, :, 1]
    assert 0.3 < np.mean(x < 5.5) < 0.7 and 0.3 < np.mean(y < 6.0) < 0.7
    np.testing.assert_allclose(pe.mean[0], [5.5, 6.0], atol=0.1)


@pytest.mark.parametrize("seen", [True, False])
def test_weights_are_the_reading_likelihoods(seen):
    # a wall x = 1, y in [-1, 1]; robot 1 exactly at (2, 0); robot 0's particles spread over
    # [0, 0.9] x [-2, 2]. The segment from (x, y) to (2, 0) crosses x = 1 at height
    # y / (2 - x): robot 0 sees robot 1 iff |y| > 2 - x. Without a field of view the two
    # equal readings of the pair count once: weight 1 - alpha if consistent, else alpha.
    rng = np.random.default_rng(3)
    wall = np.array([[[1.0, -1.0], [1.0, 1.0]]])
    X = np.empty((2, 500, 2))
    X[0] = rng.uniform([0.0, -2.0], [0.9, 2.0], (500, 2))
    X[1] = [2.0, 0.0]
    W = np.ones((2, 500))
    vis = np.full((2, 2), int(seen), dtype=np.int8)
    K.weigh(X, W, X.copy(), vis, np.ones((2, 2), bool), wall, 0.1, np.inf, np.pi, np.zeros(2),
            np.inf, np.pi)
    consistent = (np.abs(X[0, :, 1]) > 2.0 - X[0, :, 0]) == seen
    np.testing.assert_allclose(W[0], np.where(consistent, 0.9, 0.1), rtol=1e-15)
    # robot 1 (one point) is consistent with the particles it is paired with, the same way
    np.testing.assert_allclose(W[1], np.where(consistent, 0.9, 0.1), rtol=1e-15)
    # with a field of view (here 360°, given as just under pi) both readings count
    W2 = np.ones((2, 500))
    K.weigh(X, W2, X.copy(), vis, np.ones((2, 2), bool), wall, 0.1, np.inf, np.pi - 1e-9,
            np.array([0.0, np.pi]), np.inf, np.pi - 1e-9)
    np.testing.assert_allclose(W2[0], np.where(consistent, 0.81, 0.01), rtol=1e-14)
    # a reading set aside (use False) or missing (-1) changes nothing
    W3 = np.ones((2, 500))
    K.weigh(X, W3, X.copy(), -np.ones((2, 2), np.int8), np.ones((2, 2), bool), wall, 0.1,
            np.inf, np.pi, np.zeros(2), np.inf, np.pi)
    K.weigh(X, W3, X.copy(), vis, np.zeros((2, 2), bool), wall, 0.1, np.inf, np.pi,
            np.zeros(2), np.inf, np.pi)
    np.testing.assert_array_equal(W3, 1.0)


@pytest.mark.parametrize("seen", [True, False])
def test_a_detection_zone_weighs_not_seen_against_the_zone(seen):
    """A camera of 180° and 4 m that detects for sure within ±20° and 1.5 m: "seen" is
    consistent inside the camera's cone and range, "not seen" outside the zone (a subject
    between the zone and the cone may be missed); without the zone "not seen" is judged by
    the camera's own cone and range."""
    rng = np.random.default_rng(4)
    X = np.empty((2, 400, 2))
    X[0] = rng.uniform([-2.5, -2.0], [2.6, 2.0], (400, 2))
    X[1] = [2.0, 0.0]
    vis = np.array([[-1, int(seen)], [-1, -1]], dtype=np.int8)
    d = X[1] - X[0]
    dist, bearing = np.hypot(d[:, 0], d[:, 1]), np.abs(np.arctan2(d[:, 1], d[:, 0]))
    in_camera = (dist <= 4.0) & (bearing <= np.pi / 2)
    in_zone = (dist <= 1.5) & (bearing <= np.radians(20))
    none = np.zeros((0, 2, 2))
    W = np.ones((2, 400))
    K.weigh(X, W, X.copy(), vis, np.ones((2, 2), bool), none, 0.1, 4.0, np.pi / 2,
            np.zeros(2), 1.5, np.radians(20))
    consistent = in_camera if seen else ~in_zone
    np.testing.assert_allclose(W[0], np.where(consistent, 0.9, 0.1), rtol=1e-15)
    assert 0 < consistent.sum() < 400
    W = np.ones((2, 400))
    K.weigh(X, W, X.copy(), vis, np.ones((2, 2), bool), none, 0.1, 4.0, np.pi / 2,
            np.zeros(2), 4.0, np.pi / 2)
    np.testing.assert_allclose(W[0], np.where(in_camera == seen, 0.9, 0.1), rtol=1e-15)
    pe = PointEstimator(np.zeros((2, 2, 2)), none, particles=3, max_range=4.0, fov=180.0,
                        zone=(40.0, 1.5))
    assert (pe.zone_range, pe.zone_half) == (1.5, pytest.approx(np.radians(20)))


def test_consistent_mass_after_an_update():
    # the same scene through PointEstimator: the mass on consistent particles follows
    wall = np.array([[[1.0, -1.0], [1.0, 1.0]]])
    boxes = np.array([[[0.0, 0.9], [-2.0, 2.0]], [[2.0, 2.0], [0.0, 0.0]]])
    pe = PointEstimator(boxes, wall, particles=4000, seed=0, alpha=0.01)
    pe.update(np.ones((2, 2), dtype=bool), boxes)
    x, y = pe.X[0, :, 0], pe.X[0, :, 1]
    # prior mass 0.225 -> 0.225 * 0.99 / (0.225 * 0.99 + 0.775 * 0.01) = 0.966
    assert 0.95 < np.sum(pe.W[0] * (np.abs(y) > 2.0 - x)) < 0.98


def test_a_flagged_robots_readings_weigh_only_its_own_particles():
    """docs/estimator.md: the readings of a robot the team flags no longer weigh its
    team-mates' particles (flagging robot 1 gives them exactly the update with every reading
    about or by robot 1 missing), but they weigh its own against its trusted team-mates'
    (as its paving re-localizes its box): its weights are those of the unflagged update."""
    # a wall x = 1, y in [-1, 1]; robot 0 at (2, 0); robots 1 and 2 spread over
    # [0, 0.9] x [-2, 2] (as in test_weights_are_the_reading_likelihoods); all seen
    wall = np.array([[[1.0, -1.0], [1.0, 1.0]]])
    boxes = np.array([[[2.0, 2.0], [0.0, 0.0]], [[0.0, 0.9], [-2.0, 2.0]],
                      [[0.0, 0.9], [-2.0, 2.0]]])
    vis = np.ones((3, 3), dtype=np.int8)
    missing = vis.copy()
    missing[1, :] = missing[:, 1] = -1
    runs = []
    for readings, f in ((vis, np.array([False, True, False])), (missing, None), (vis, None)):
        pe = PointEstimator(boxes, wall, particles=200, seed=9, threshold=0.0)  # no resampling
        pe.update(readings, boxes, f)
        runs.append(pe)
    flagged, without, plain = runs
    for i in (0, 2):
        np.testing.assert_array_equal(flagged.X[i], without.X[i])
        np.testing.assert_array_equal(flagged.W[i], without.W[i])
    np.testing.assert_array_equal(flagged.W[1], plain.W[1])
    assert np.ptp(flagged.W[1]) > 0  # robot 1's readings do weigh its own particles
    assert not np.array_equal(plain.W[0], flagged.W[0])  # and, unflagged, robot 0's


@pytest.mark.parametrize("seen", [1, 0])
def test_a_set_the_readings_keep_contradicting_is_re_seeded(seen):
    """Robot 0's particles all at (0.5, 0), hidden from robot 1 at (2, 0) by the wall
    x = 1: every "seen" reading contradicts the whole set (likelihood alpha per reading), so
    its average likelihood per reading, log(1 - alpha) at first and then
    FIT_DECAY * fit + (1 - FIT_DECAY) * log(alpha), falls below log(FIT_FLOOR) after t
    updates, and the set is re-seeded uniformly in its box at that update (and so is robot
    1's); "not seen" readings agree with both: never re-seeded."""
    from visloc.estimate import particles

    wall = np.array([[[1.0, -1.0], [1.0, 1.0]]])
    boxes = np.array([[[0.0, 0.9], [-2.0, 2.0]], [[2.0, 2.0], [0.0, 0.0]]])
    pe = PointEstimator(boxes, wall, particles=300, seed=4)
    pe.X[0] = [0.5, 0.0]
    a, d, floor = pe.alpha, particles.FIT_DECAY, math.log(particles.FIT_FLOOR)
    fit, expected = math.log(1 - a), None
    for t in range(1, 30):
        fit = d * fit + (1 - d) * math.log(a)
        if fit < floor:
            expected = t
            break
    assert expected is not None and expected > 1
    vis = np.full((2, 2), seen, dtype=np.int8)
    for t in range(1, 21):
        pe.update(vis, boxes)
        if seen and t < expected or not seen:
            assert pe.reseeds == 0 and np.all(pe.X[0] == [0.5, 0.0]), t
        if seen and t == expected:
            # robot 1's set (all at its point box) is contradicted alike: re-seeded there
            assert pe.reseeds == 2 and pe.last_reseeded.tolist() == [True, True]
            assert _inside(boxes, pe.X).all() and np.ptp(pe.X[0, :, 1]) > 2.0
            np.testing.assert_array_equal(pe.X[1], np.broadcast_to([2.0, 0.0], (300, 2)))
            break


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_point_and_particles_inside_box_every_robot_step_e1(seed):
    env = visloc.builtin_environment("E1")
    sim = Simulator(env, robots=5, seed=seed)
    team = Estimator().team(env, sim.initial_boxes())
    pe = Estimator(point="particles", particles=64).point_estimator(env, team.boxes, seed=seed)
    for _ in range(40):
        m = sim.step()
        team.predict(m.distances, m.headings)
        team.update(sim.visibility())
        pe.step(m.distances, m.headings, sim.visibility(), team.boxes, team.flagged)
        B = team.boxes
        assert _inside(B, pe.X).all()
        assert _inside(B, pe.mean[:, None, :]).all()
        np.testing.assert_allclose(pe.W.sum(axis=1), 1.0)
        np.testing.assert_array_equal(pe.covariance, np.swapaxes(pe.covariance, 1, 2))
        assert np.all(np.linalg.eigvalsh(pe.covariance) >= -1e-15)


@pytest.mark.parametrize("faults", [
    Faults(flip_rate=0.05),
    Faults(flips_per_step=1, miss_rate=0.1),
    Faults(kidnap=Kidnap(step=10, robot=1, metres=2.0)),
])
def test_point_inside_box_every_robot_step_with_faults(faults):
    est = Estimator(outliers=1, point="particles", particles=48)
    r = simulate(visloc.builtin_environment("E1"), robots=5, steps=40, seed=3, estimator=est,
                 faults=faults, record=True)
    assert r.point_inside.all()
    assert _inside(r.boxes.reshape(-1, 2, 2), r.points.reshape(-1, 1, 2)).all()
    cov = r.covariances
    np.testing.assert_array_equal(cov, np.swapaxes(cov, -1, -2))
    assert np.all(np.linalg.eigvalsh(cov) >= -1e-15)


def test_seed_makes_it_reproducible():
    env = visloc.builtin_environment("E2")
    est = Estimator(point="particles", particles=40)
    a = simulate(env, robots=4, steps=15, seed=7, estimator=est, record=False)
    b = simulate(env, robots=4, steps=15, seed=7, estimator=est, record=False)
    c = simulate(env, robots=4, steps=15, seed=8, estimator=est, record=False)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.covariances, b.covariances)
    assert not np.array_equal(a.points[1:], c.points[1:])


def test_summary_keys_and_off_by_default():
    env = visloc.builtin_environment("E1")
    off = simulate(env, robots=3, steps=5, seed=0, record=False).summary()
    assert not any(k.startswith("point_") for k in off)
    on = simulate(env, robots=3, steps=5, seed=0, record=False,
                  estimator=Estimator(point="particles", particles=20)).summary()
    assert on["point_inside_box"] == 1.0 and on["containment"] == 1.0
    assert 0 <= on["point_rmse_cm"] and on["point_rmse_cm"] <= on["point_p95_cm"] * 2
    assert on["estimator"]["point"] == "particles" and on["estimator"]["particles"] == 20
    for k in ("avg_width_x_cm", "final_width_y_cm", "containment"):  # the boxes unchanged
        assert on[k] == off[k]


def test_unconfined_filter_needs_no_boxes_and_may_leave_them():
    pe = PointEstimator(np.array([[[0.0, 1.0], [0.0, 1.0]]]), np.zeros((0, 2, 2)),
                        particles=50, seed=0, confine=False)
    pe.step([1.0], [0.0], np.ones((1, 1), dtype=bool))
    assert np.all(pe.X[0, :, 0] > 0.98)  # moved by 1 m along x, no box to stop them


@pytest.mark.parametrize("kwargs, match", [
    (dict(point="kalman"), "point"), (dict(particles=0), "particles"),
])
def test_estimator_rejects_bad_point_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Estimator(**kwargs)


def test_point_estimator_rejects_bad_input():
    box = np.array([[[0.0, 1.0], [0.0, 1.0]]])
    with pytest.raises(ValueError, match="alpha"):
        PointEstimator(box, np.zeros((0, 2, 2)), alpha=0.7)
    pe = PointEstimator(box, np.zeros((0, 2, 2)), particles=4)
    with pytest.raises(ValueError, match="boxes"):
        pe.update(np.ones((1, 1), dtype=bool))
    with pytest.raises(ValueError, match="distances"):
        pe.predict([-1.0], [0.0])


def test_cli_run_point_and_compare_keys(tmp_path, capsys):
    import json

    from visloc.cli import main

    out = tmp_path / "r.json"
    assert main(["run", "--env", "E1", "--robots", "3", "--steps", "6", "--point", "particles",
                 "--particles", "30", "--compare", "particles", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "point estimate  RMSE" in text and "(30 particles per robot)" in text
    assert "peer filter     RMSE" in text
    data = json.loads(out.read_text())
    for k in ("point_rmse_cm", "point_p95_cm", "point_inside_box", "point_ms", "peer_rmse_cm",
              "peer_p95_cm", "peer_hull_containment", "peer_ms"):
        assert isinstance(data[k], float), k
    assert data["point_inside_box"] == 1.0 and data["containment"] == 1.0
    assert 0.0 <= data["peer_hull_containment"] <= 1.0


def test_cli_compare_alone_and_bad_particles(tmp_path, capsys):
    import json

    from visloc.cli import main

    out = tmp_path / "r.json"
    assert main(["run", "--env", "E1", "--robots", "2", "--steps", "3", "--compare",
                 "particles", "--particles", "10", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert "peer_rmse_cm" in data and "point_rmse_cm" not in data
    capsys.readouterr()
    assert main(["run", "--steps", "2", "--point", "particles", "--particles", "0"]) == 2
    assert "particles: expected an integer >= 1, got 0" in capsys.readouterr().err
    assert main(["run", "--steps", "2", "--no-visibility", "--compare", "particles"]) == 2
    assert ("visloc run: error: --compare particles: needs visibility"
            in capsys.readouterr().err)


def test_bias_errors_are_constant_within_bounds_and_boxes_hold():
    env = visloc.builtin_environment("E2")
    sim = Simulator(env, robots=6, seed=4, errors="bias")
    eps, eta = [], []
    for _ in range(30):
        m = sim.step()
        ok = m.true_distances > 0
        eps.append(np.where(ok, m.distances / np.where(ok, m.true_distances, 1.0) - 1.0, np.nan))
        eta.append(m.headings - m.true_headings)
    eps, eta = np.array(eps), np.array(eta)
    for i in range(6):
        e = eps[:, i][~np.isnan(eps[:, i])]
        np.testing.assert_allclose(e, e[0], atol=1e-12)
        np.testing.assert_allclose(eta[:, i], eta[0, i], atol=1e-12)
    assert np.all(np.abs(eps[~np.isnan(eps)]) <= 0.01) and np.all(np.abs(eta) <= np.radians(1))
    assert len(np.unique(np.round(eta[0], 12))) == 6  # one bias per robot
    r = simulate(env, robots=6, steps=150, seed=4, errors="bias", record=False,
                 estimator=Estimator(point="particles", particles=32))
    assert r.contained.all() and r.point_inside.all()


def test_cli_track_point_csv_tum_and_same_as_the_run(tmp_path, capsys):
    import csv
    import json

    from visloc.cli import main

    log, out, tum, js = (tmp_path / n for n in ("run.jsonl", "b.csv", "tum", "t.json"))
    assert main(["simulate", "--env", "E2", "--robots", "3", "--steps", "12", "--seed", "2",
                 "--out", str(log)]) == 0
    assert main(["track", str(log), "--point", "particles", "--particles", "30", "--out",
                 str(out), "--tum", str(tum), "--json", str(js)]) == 0
    assert "point estimate  RMSE" in capsys.readouterr().out
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0])[-5:] == ["x", "y", "cov_xx", "cov_xy", "cov_yy"] and len(rows) == 39
    for r in rows:
        x, y = float(r["x"]), float(r["y"])
        assert float(r["x_lo"]) <= x <= float(r["x_hi"])
        assert float(r["y_lo"]) <= y <= float(r["y_hi"])
        cxx, cxy, cyy = float(r["cov_xx"]), float(r["cov_xy"]), float(r["cov_yy"])
        assert cxx >= 0 and cyy >= 0 and cxy * cxy <= cxx * cyy * (1 + 1e-9)
    lines = (tum / "point_01.tum").read_text().splitlines()[1:]
    mine = [r for r in rows if r["robot"] == "1"]
    assert [float(v) for v in lines[5].split()[1:3]] == [float(mine[5]["x"]),
                                                        float(mine[5]["y"])]
    assert (tum / "robot_01.tum").exists()  # the box centres stay
    # the replay's particles are those of the simulated run with the same seed
    data = json.loads(js.read_text())
    r = simulate(visloc.builtin_environment("E2"), robots=3, steps=12, seed=2, record=False,
                 estimator=Estimator(point="particles", particles=30)).summary()
    assert data["point_rmse_cm"] == r["point_rmse_cm"]
    assert data["point_inside_box"] == 1.0


def test_cli_track_compare_is_the_runs_peer_filter(tmp_path, capsys):
    """``track --compare particles``: the unconstrained filter on the log's readings, from
    its initial boxes and seed: the same figures as ``run --compare`` of the same run; a log
    without the truth gives its time alone; ``--no-visibility`` is refused before any work."""
    import json

    from visloc.cli import main

    log, js, ran = (tmp_path / n for n in ("run.jsonl", "t.json", "r.json"))
    assert main(["simulate", "--env", "E2", "--robots", "3", "--steps", "12", "--seed", "2",
                 "--out", str(log)]) == 0
    assert main(["track", str(log), "--compare", "particles", "--particles", "30", "--json",
                 str(js)]) == 0
    assert "peer filter     RMSE" in capsys.readouterr().out
    assert main(["run", "--env", "E2", "--robots", "3", "--steps", "12", "--seed", "2",
                 "--no-baseline", "--compare", "particles", "--particles", "30", "--json",
                 str(ran)]) == 0
    tracked, run = json.loads(js.read_text()), json.loads(ran.read_text())
    for k in ("peer_rmse_cm", "peer_p95_cm", "peer_hull_containment"):
        assert tracked[k] == run[k], k
    assert tracked["peer_ms"] > 0 and "point_rmse_cm" not in tracked
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    for line in lines:
        line.pop("truth", None)
    blind = tmp_path / "blind.jsonl"
    blind.write_text("".join(json.dumps(line) + "\n" for line in lines))
    capsys.readouterr()
    assert main(["track", str(blind), "--compare", "particles", "--particles", "30", "--json",
                 str(tmp_path / "b.json")]) == 0
    assert "no truth: no RMSE, no containment" in capsys.readouterr().out
    data = json.loads((tmp_path / "b.json").read_text())
    assert data["peer_ms"] > 0 and "peer_rmse_cm" not in data
    assert main(["track", str(log), "--no-visibility", "--compare", "particles"]) == 2
    assert ("visloc track: error: --compare particles: needs visibility"
            in capsys.readouterr().err)


def test_plot_draws_the_point_and_its_2_sigma_ellipse_clipped_to_the_box():
    from matplotlib.patches import Ellipse

    from visloc.plot.figures import plot_state

    env = visloc.builtin_environment("E1")
    truth = np.array([[2.0, 2.0]])
    boxes = np.array([[[1.5, 2.5], [1.8, 2.2]]])
    cov = np.array([[[0.04, 0.0], [0.0, 0.01]]])  # sigma 20 cm along x, 10 cm along y
    fig = plot_state(env, truth, boxes, points=np.array([[2.1, 2.0]]), covariances=cov)
    ax = fig.axes[0]
    (e,) = [p for p in ax.patches if isinstance(p, Ellipse)]
    assert e.get_visible() and e.get_center() == (2.1, 2.0)
    # eigh sorts the variances: width along the largest (x), 2 sigma each side
    assert np.isclose(e.get_width(), 0.8) and np.isclose(e.get_height(), 0.4)
    assert np.isclose(e.get_angle() % 180.0, 0.0)
    clip = e.get_clip_path() or e.get_clip_box()  # a rectangle clips as a box
    np.testing.assert_allclose(clip.get_points() if hasattr(clip, "get_points") else
                               clip.get_extents().get_points(),
                               ax.transData.transform([[1.5, 1.8], [2.5, 2.2]]), atol=1e-6)
    labels = [t.get_text() for t in fig.legends[0].get_texts()] if fig.legends else [
        t.get_text() for t in ax.get_legend().get_texts()]
    assert any("point estimate" in t for t in labels)
    fig_off = plot_state(env, truth, boxes)
    assert not any(isinstance(p, Ellipse) and p.get_visible() for p in fig_off.axes[0].patches)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), P=st.integers(1, 40),
       width=st.floats(0.0, 3.0), zeros=st.floats(0.0, 1.0))
def test_confine_then_moments_never_leave_the_box(seed, P, width, zeros):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(3, P, 2))
    W = rng.random((3, P)) * (rng.random((3, P)) > zeros)
    lo = rng.normal(size=(3, 2)) * 0.5
    boxes = np.stack([lo, lo + width * rng.random((3, 2))], axis=-1)
    W0 = W.copy()
    inside0 = np.all((boxes[:, None, :, 0] <= X) & (X <= boxes[:, None, :, 1]), axis=-1)
    collapsed = K.confine(X, W, boxes, rng.random((3, P)))
    ok = ~collapsed
    # collapsed exactly when no particle of positive weight was inside the box
    np.testing.assert_array_equal(collapsed, ~np.any(inside0 & (W0 > 0), axis=1))
    if ok.any():
        assert _inside(boxes[ok], X[ok]).all()
        np.testing.assert_allclose(W[ok].sum(axis=1), 1.0)
        mean, cov, _ = K.moments(X[ok], W[ok])
        assert _inside(boxes[ok], mean[:, None, :]).all()
        assert np.all(np.linalg.eigvalsh(cov) >= -1e-12)
