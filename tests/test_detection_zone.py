"""A guaranteed detection zone (the sensor's inner characterization, DESIGN.md §10): its
"not seen" contraction against an independent polygon oracle, a pair's two readings under a
zone, a simulated team whose camera misses subjects outside the zone, and the MRCLAM import,
check-log and calibration of a stated zone."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest
from mrclam_fixture import write_fixture
from shapely.geometry import Polygon, box

from visloc.cli import main
from visloc.core.conditions import ConditionSpec, SensorSpec
from visloc.core.separators import DetectionZone, FieldOfView, MaxRange
from visloc.estimate.config import Estimator
from visloc.maps import builtin_environment
from visloc.sim import simulate
from visloc.sim.sensor import Sensor


def _sector(apex, axis: float, half: float, r: float, outer: bool, k: int = 720) -> Polygon:
    """The zone as a polygon: its arc by ``k`` chords, inside the disc (``outer`` False) or
    around it (vertices at ``r / cos(step / 2)``)."""
    n = max(2, int(k * half / math.pi))
    t = np.linspace(axis - half, axis + half, n + 1)
    rad = r / math.cos((2 * half / n) / 2) if outer else r
    arc = np.column_stack([apex[0] + rad * np.cos(t), apex[1] + rad * np.sin(t)])
    if half >= math.pi:
        return Polygon(arc[:-1])
    return Polygon(np.vstack([apex, arc]))


def _hull_outside(Y: np.ndarray, zone: Polygon):
    rest = box(Y[0, 0], Y[1, 0], Y[0, 1], Y[1, 1]).difference(zone)
    return None if rest.is_empty or rest.area < 1e-12 else rest.bounds


@pytest.mark.parametrize("degrees, r", [(40, 1.5), (120, 2.5), (250, 1.0), (360, 2.0)])
def test_not_seen_is_the_hull_of_the_box_outside_the_zone(degrees, r):
    """From a point observer with an exact axis, "not seen" keeps the hull of the box
    minus the zone: it contains the hull of the box minus a polygon around the zone
    (sound) and lies in the hull of the box minus a polygon inside it (tight)."""
    rng = np.random.default_rng(degrees)
    half = math.radians(degrees) / 2
    zone = DetectionZone(half, r)
    checked = 0
    for _ in range(60):
        p = rng.uniform(-1, 1, 2)
        axis = rng.uniform(-math.pi, math.pi)
        c, w = rng.uniform(-2.5, 2.5, 2), rng.uniform(0.05, 1.5, 2)
        Y = np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]])
        X = np.array([[p[0], p[0]], [p[1], p[1]]])
        _, got = zone.contract(X, Y, False, axes=[axis, axis])
        small = _hull_outside(Y, _sector(p, axis, half, r, outer=True))
        large = _hull_outside(Y, _sector(p, axis, half, r, outer=False))
        if large is None:  # the box lies inside the zone: "not seen" is impossible
            assert got[0, 0] > got[0, 1]
            continue
        if small is None:
            continue
        checked += 1
        xlo, ylo, xhi, yhi = small
        assert got[0, 0] <= xlo + 1e-12 and got[0, 1] >= xhi - 1e-12
        assert got[1, 0] <= ylo + 1e-12 and got[1, 1] >= yhi - 1e-12
        xlo, ylo, xhi, yhi = large
        assert got[0, 0] >= xlo - 1e-9 and got[0, 1] <= xhi + 1e-9
        assert got[1, 0] >= ylo - 1e-9 and got[1, 1] <= yhi + 1e-9
        # seen: a detection may come from outside the zone: nothing removed
        _, seen = zone.contract(X, Y, True, axes=[axis, axis])
        assert np.array_equal(seen, Y)
    assert checked >= 20


def _in(p, q, axis, half, r):
    d = q - p
    rel = (math.atan2(d[1], d[0]) - axis + math.pi) % (2 * math.pi) - math.pi
    return abs(rel) <= half and math.hypot(*d) <= r


@pytest.mark.parametrize("seed", range(4))
def test_both_readings_of_a_pair_keep_every_consistent_position(seed):
    """A camera (range 4 m, 120°) with a zone (2.5 m, 60°), both robots' readings of one
    another: for sampled true positions and axes, every pair of readings a detector could
    give (seen: inside the camera's cone and range; not seen: outside the zone) keeps both
    positions in their contracted boxes."""
    model = MaxRange(4.0) & FieldOfView(math.radians(60)) & DetectionZone(math.radians(30), 2.5)
    assert model.compiled and model.directional
    rng = np.random.default_rng(seed)
    for _ in range(40):
        c = rng.uniform(-2, 2, 4)
        w = rng.uniform(0.1, 1.2, 4)
        X = np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]])
        Y = np.array([[c[2] - w[2], c[2] + w[2]], [c[3] - w[3], c[3] + w[3]]])
        hx, hy = rng.uniform(-math.pi, math.pi, 2)
        ax, ay = np.array([hx - 0.05, hx + 0.05]), np.array([hy - 0.05, hy + 0.05])
        out = {(a, b): model.contract(X, Y, a, axes=ax, back=b, axes2=ay)
               for a in (True, False) for b in (1, 0, -1)}
        for _ in range(30):
            p = rng.uniform(X[:, 0], X[:, 1])
            q = rng.uniform(Y[:, 0], Y[:, 1])
            tx, ty = rng.uniform(*ax), rng.uniform(*ay)
            can = {}
            for who, (s, t, th) in {"i": (p, q, tx), "j": (q, p, ty)}.items():
                opts = []
                if _in(s, t, th, math.radians(60), 4.0):
                    opts.append(True)
                if not _in(s, t, th, math.radians(30), 2.5):
                    opts.append(False)
                can[who] = opts
            for a in can["i"]:
                for b in [*(int(v) for v in can["j"]), -1]:
                    R1, R2 = out[(a, b)]
                    assert np.all(R1[:, 0] <= p) and np.all(p <= R1[:, 1]), (a, b, X, Y, p, q)
                    assert np.all(R2[:, 0] <= q) and np.all(q <= R2[:, 1]), (a, b, X, Y, p, q)


@dataclass(frozen=True)
class FlakyCamera(Sensor):
    """Detects every robot in the zone (clear line of sight), and each other robot within
    the camera's cone and range with probability one half: a camera with a guaranteed zone
    that misses subjects outside it."""

    zone: tuple = (60.0, 2.5)
    seed: int = 0

    def readings(self, positions, headings, clear):
        outer = super().readings(positions, headings, clear)
        d = positions[None, :, :] - positions[:, None, :]
        c = ConditionSpec.make("detection_zone", degrees=self.zone[0], r=self.zone[1])
        sure = c.sense(d, headings, clear) & clear
        key = int(1e6 * abs(positions).sum()) + self.seed
        coin = np.random.default_rng(key).random(outer.shape) < 0.5
        return outer & (sure | coin)


def test_a_team_whose_camera_misses_outside_the_zone_keeps_the_truth():
    """E1, 8 robots, camera 120° and 4 m, detections guaranteed within 60° and 2.5 m only:
    with the zone the boxes hold the truth at every step; reading the same misses as the
    camera's own "not seen" (no zone) loses it."""
    env = builtin_environment("E1")
    camera = SensorSpec.from_limits(max_range=4.0, fov=120.0)
    with_zone = SensorSpec(camera.conditions + (ConditionSpec.make(
        "detection_zone", degrees=60.0, r=2.5),))
    flaky = FlakyCamera(camera)
    kept = simulate(env, robots=8, steps=150, seed=1, record=False, sensor=flaky,
                    estimator=Estimator(sensor=with_zone)).summary()
    assert kept["containment"] == 1.0 and kept["empty_boxes"] == 0
    wrong = simulate(env, robots=8, steps=150, seed=1, record=False, sensor=flaky,
                     estimator=Estimator(sensor=camera)).summary()
    assert wrong["containment"] < 1.0 or wrong["empty_boxes"] > 0
    alone = simulate(env, robots=8, steps=150, seed=1, record=False, visibility=False,
                     estimator=Estimator(sensor=with_zone)).summary()
    assert kept["avg_width_x_cm"] < alone["avg_width_x_cm"]


def test_a_zone_lies_inside_the_camera():
    spec = SensorSpec.from_limits(max_range=4.0, fov=120.0)
    for bad, why in (({"degrees": 150, "r": 2}, "exceed the field of view"),
                     ({"degrees": 60, "r": 5}, "exceed the range"),
                     ({"degrees": 60, "r": 2, "mount": 10}, "differs from the field")):
        with pytest.raises(ValueError, match=why):
            SensorSpec.from_dict({"conditions": [*spec.to_dict()["conditions"],
                                                 {"kind": "detection_zone", **bad}]})
    zoned = SensorSpec(spec.conditions + (ConditionSpec.make("detection_zone", degrees=60,
                                                              r=2),))
    # new limits keep the zone (a "not seen" reading must not lose what it assumes)
    wider = zoned.with_limits(6.0, 150.0)
    assert wider.get("detection_zone") == zoned.get("detection_zone")
    with pytest.raises(ValueError, match="exceed the range"):
        zoned.with_limits(1.5, 120.0)


def _import(tmp_path, zone: str | None, capsys):
    run = tmp_path / "run"
    if not (tmp_path / "b.json").exists():
        write_fixture(run)
        assert main(["calibrate", str(run), "--out", str(tmp_path / "b.json")]) == 0
    log = tmp_path / f"z{zone}.jsonl"
    extra = [] if zone is None else ["--detection-zone", zone]
    assert main(["import", "mrclam", str(run), "--bounds", str(tmp_path / "b.json"),
                 "--out", str(log), *extra]) == 0
    return log, capsys.readouterr().out


def test_import_writes_not_seen_readings_in_frames_and_the_zone(tmp_path, capsys):
    """The fixture's frames: robot 1 at t = 1 (sees landmark 3) and t = 3 (sees robot 2),
    robot 2 at t = 2 (sees landmark 4): each other subject of a frame is "0"."""
    log, out = _import(tmp_path, "60,1.5", capsys)
    assert "assumed: the cameras detect every subject within ±30 deg" in out
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    head = lines[0]
    assert head["sensor"]["conditions"][-1] == {"kind": "detection_zone", "degrees": 60.0,
                                                "r": 1.5, "mount": 0.0}
    assert head["source"]["detection_zone"] == {"degrees": 60.0, "r": 1.5}
    frames = {(s["time"], tuple(s["visibility"])) for s in lines[1:]
              if any(c in "01" for c in "".join(s["visibility"]))}
    assert frames == {(1.0, (".010", "....")), (2.0, ("....", "0.01")),
                      (3.0, (".100", "...."))}
    plain, _ = _import(tmp_path, None, capsys)
    assert "0" not in "".join("".join(json.loads(x).get("visibility", ""))
                              for x in plain.read_text().splitlines()[1:])


def test_a_zone_the_truth_breaks_is_found_and_a_zone_it_keeps_tracks(tmp_path, capsys):
    """At t = 3 landmark 3 is 1.56 m straight ahead of robot 1, not detected: a 1.6 m zone
    is broken there (check-log says so), a 1.5 m one holds (containment 1.0)."""
    broken, _ = _import(tmp_path, "60,1.6", capsys)
    assert main(["check-log", str(broken)]) == 1
    out = capsys.readouterr().out
    assert "1 reading: 'not seen' where the truth is inside the detection zone" in out
    assert "(first: step 12, robot 0 about robot 2)" in out
    kept, _ = _import(tmp_path, "60,1.5", capsys)
    main(["check-log", str(kept)])  # the fixture's compass findings remain
    assert "detection zone" not in capsys.readouterr().out
    summary = tmp_path / "s.json"
    assert main(["track", str(kept), "--json", str(summary)]) == 0
    assert json.loads(summary.read_text())["containment"] == 1.0


def test_import_refuses_a_zone_wider_than_the_camera(tmp_path, capsys):
    _import(tmp_path, None, capsys)
    out = tmp_path / "wide.jsonl"
    assert main(["import", "mrclam", str(tmp_path / "run"), "--bounds",
                 str(tmp_path / "b.json"), "--out", str(out), "--detection-zone", "350,1"]) == 2
    assert "detection zone 350 deg, 1 m: the detection zone's 350 deg exceed the field of " \
           "view's" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "wide.arena.json").exists()
    with pytest.raises(SystemExit):
        main(["import", "mrclam", str(tmp_path / "run"), "--out", str(tmp_path / "x.jsonl"),
              "--detection-zone", "60"])
    assert "expected DEGREES,METRES" in capsys.readouterr().err


def test_calibration_counts_the_subjects_a_frame_missed_inside_each_zone(tmp_path, capsys):
    from visloc.logs.calibrate import calibrate_import
    from visloc.logs.mrclam import read_mrclam

    write_fixture(tmp_path / "run")
    c = calibrate_import(read_mrclam(tmp_path / "run"))
    dz = c["detection_zones"]
    assert dz["frames"] == 3
    by = {(z["degrees"], z["r"]): z for z in dz["zones"]}
    # within 2 m and ±5°: landmark 3 at t = 1 (2 m ahead, detected) and at t = 3 (1.56 m,
    # missed); within 1 m nothing
    assert (by[(10.0, 2.0)]["inside"], by[(10.0, 2.0)]["missed"]) == (2, 1)
    assert by[(10.0, 1.0)]["inside"] == 0
    assert dz["guaranteed"] == []
