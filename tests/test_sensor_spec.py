"""The sensor as one value (:class:`visloc.core.conditions.SensorSpec`): its data form, its
checks, and what carries it (estimator, simulated sensor, log header, command-line flags);
and the defects of issue 26 in the flags and in a 360-degree field of view."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from visloc.cli import main

SPEC = {"conditions": [{"kind": "occlusion"}, {"kind": "max_range", "r": 3.0},
                       {"kind": "fov", "degrees": 90, "mount": 0}]}


def test_round_trip_and_normal_form():
    from visloc.core.conditions import ConditionSpec, SensorSpec

    s = SensorSpec.from_dict(SPEC)
    assert s.to_dict() == {"conditions": [
        {"kind": "occlusion"}, {"kind": "max_range", "r": 3.0},
        {"kind": "fov", "degrees": 90.0, "mount": 0.0}]}
    assert SensorSpec.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    assert s == SensorSpec.from_limits(max_range=3, fov=90) and hash(s) == hash(
        SensorSpec.from_limits(3.0, 90.0, 0.0))
    assert (s.max_range, s.fov, s.mount, s.occlusion, s.limited) == (3.0, 90.0, 0.0, True, True)
    # the paper's sensor; a 360-degree camera constrains nothing and is dropped
    assert SensorSpec() == SensorSpec.from_limits() == SensorSpec.from_limits(fov=360, mount=5)
    assert not SensorSpec().limited and SensorSpec().text() == "unlimited sensor"
    assert SensorSpec.from_dict({"conditions": [{"kind": "fov", "degrees": 120}]}).conditions \
        == (ConditionSpec("fov", (("degrees", 120.0), ("mount", 0.0))),)  # mount defaults
    assert SensorSpec.from_limits(None, 100, -0.0).mount == 0.0 and not math.copysign(
        1, SensorSpec.from_limits(None, 100, -0.0).mount) < 0


@pytest.mark.parametrize("data, message", [
    ([], "sensor: expected an object {\"conditions\": [...]}, got []"),
    ({"conditions": [], "x": 1}, "sensor.x: unknown field (expected conditions)"),
    ({}, "sensor.conditions: missing"),
    ({"conditions": "occlusion"}, "sensor.conditions: expected a list of conditions, got "
                                  "'occlusion'"),
    ({"conditions": [3]}, "sensor.conditions[0]: expected an object {\"kind\": ...}, got 3"),
    ({"conditions": [{"r": 3}]}, "sensor.conditions[0].kind: missing (expected one of "
                                 "occlusion, max_range, fov, detection_zone, bearing, range)"),
    ({"conditions": [{"kind": "lidar"}]}, "sensor.conditions[0].kind: expected one of "
                                          "occlusion, max_range, fov, detection_zone, "
                                          "bearing, range, got 'lidar'"),
    ({"conditions": [{"kind": "max_range", "r": 0}]},
     "sensor.conditions[0].r: expected a finite range > 0 metres, got 0"),
    ({"conditions": [{"kind": "max_range", "r": "3"}]},
     "sensor.conditions[0].r: expected a number, got '3'"),
    ({"conditions": [{"kind": "max_range", "r": True}]},
     "sensor.conditions[0].r: expected a number, got True"),
    ({"conditions": [{"kind": "max_range", "range": 3}]},
     "sensor.conditions[0].range: unknown parameter of max_range (expected r)"),
    ({"conditions": [{"kind": "occlusion", "r": 3}]},
     "sensor.conditions[0].r: unknown parameter of occlusion (expected no parameter)"),
    ({"conditions": [{"kind": "fov", "degrees": 361}]},
     "sensor.conditions[0].degrees: expected a field of view in (0, 360] degrees, got 361"),
    ({"conditions": [{"kind": "fov", "degrees": 90, "mount": float("nan")}]},
     "sensor.conditions[0].mount: expected a finite angle in degrees, got nan"),
    ({"conditions": [{"kind": "fov"}]},
     "sensor.conditions[0].degrees: missing (fov needs a field of view in (0, 360] degrees)"),
    ({"conditions": [{"kind": "max_range", "r": 3}, {"kind": "max_range", "r": 4}]},
     "sensor.conditions[1].kind: max_range appears twice (a sensor has at most one "
     "condition of each kind)"),
])
def test_bad_input_names_the_field_and_the_value(data, message):
    from visloc.core.conditions import SensorSpec

    with pytest.raises(ValueError) as exc:
        SensorSpec.from_dict(data)
    assert str(exc.value) == message


def test_loose_limits_name_their_field():
    from visloc.core.conditions import SensorSpec

    for args, message in (((0, None), "max_range: expected a finite range > 0 metres, got 0"),
                          ((None, 400), "fov: expected a field of view in (0, 360] degrees, "
                                        "got 400"),
                          ((None, None, 10), "mount: 10 needs a field of view (fov)")):
        with pytest.raises(ValueError) as exc:
            SensorSpec.from_limits(*args)
        assert str(exc.value) == message


def test_the_estimator_and_the_simulated_sensor_carry_it():
    from visloc.core.conditions import SensorSpec
    from visloc.core.separators import FieldOfView, MaxRange, Occlusion
    from visloc.estimate.config import Estimator, estimator_name, settings_sensor
    from visloc.maps.files import resolve_environment
    from visloc.sim.sensor import Sensor

    s = SensorSpec.from_dict(SPEC)
    est = Estimator(sensor=s)
    assert (est.max_range, est.fov, est.mount) == (3.0, 90.0, 0.0)
    d = est.to_dict()
    assert d["sensor"] == s.to_dict() and "fov" not in d and "max_range" not in d
    assert settings_sensor(json.loads(json.dumps(d))) == s
    assert estimator_name(d) is None and estimator_name(d, ignore_sensor=True) == "default"
    assert estimator_name(Estimator().to_dict()) == "default"
    # a record of an earlier version: the loose limits, read as the same sensor
    old = {k: v for k, v in Estimator().to_dict().items() if k != "sensor"}
    assert settings_sensor({**old, "max_range": 3.0, "fov": 90.0, "mount": 0.0}) == s
    assert estimator_name({**old, "max_range": None, "fov": None, "mount": 0.0}) == "default"
    assert estimator_name({**old, "max_range": 3.0, "fov": None, "mount": 0.0}) is None
    model = est.model(resolve_environment("E1"))
    assert [type(c) for c in model.conditions] == [Occlusion, MaxRange, FieldOfView]
    assert model.conditions[1].r == 3.0 and model.conditions[2].half_angle == math.pi / 4
    with pytest.raises(ValueError, match="^sensor: expected a SensorSpec"):
        Estimator(sensor={"conditions": []})
    # the simulated sensor: every condition holds (occlusion from the clear lines of sight)
    pos = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 3.5], [-1.0, 0.0]])
    clear = np.ones((4, 4), dtype=bool)
    clear[0, 1] = clear[1, 0] = False
    seen = Sensor(s).readings(pos, np.zeros(4), clear)
    assert not seen[0, 1]                   # hidden by the map
    assert not seen[0, 2] and not seen[2, 0]  # 3.5 m: out of range
    assert not seen[0, 3] and seen[3, 0]    # behind robot 0's camera; in front of robot 3's
    no_map = SensorSpec.from_dict({"conditions": [{"kind": "max_range", "r": 3.0}]})
    assert Sensor(no_map).readings(pos, np.zeros(4), clear)[0, 1]  # sees through the map


def test_an_old_log_header_still_reads(tmp_path):
    from visloc.core.conditions import SensorSpec
    from visloc.logs import read_log

    log = tmp_path / "old.jsonl"
    header = {"format": "visloc-log", "version": 1, "robots": 1, "distance_error": 0.01,
              "heading_error": 0.0175, "initial_boxes": [[[0, 1], [0, 1]]],
              "sensor": {"max_range": 4, "fov": 100, "mount": 10}, "seed": 3}
    log.write_text(json.dumps(header) + "\n")
    lg = read_log(log)
    assert lg.sensor == SensorSpec.from_limits(4.0, 100.0, 10.0)
    assert lg.metadata == {"seed": 3}
    header["sensor"] = {"max_range": None, "fov": None, "mount": 5}  # no limit at all
    log.write_text(json.dumps(header) + "\n")
    assert read_log(log).sensor == SensorSpec()


# ----------------------------------------------------------------------------- issue 26


def test_fov_mount_without_fov_is_an_error_naming_the_option(capsys):
    """Before, ``--fov-mount`` without ``--fov`` was silently ignored (the run went on)."""
    assert main(["run", "--env", "E1", "--robots", "2", "--steps", "1", "--fov-mount",
                 "10"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "visloc run: error: --fov-mount 10: needs --fov (a camera with a field of view)")


def test_max_range_zero_names_the_option_once(capsys):
    """Before: ``argument --max-range: --max-range: expected ...``."""
    with pytest.raises(SystemExit) as exc:
        main(["run", "--max-range", "0"])
    assert exc.value.code == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line == "visloc run: error: argument --max-range: expected a finite number > 0, got 0"
    assert line.count("--max-range") == 1


def test_a_half_angle_of_pi_is_the_whole_circle():
    """``FieldOfView(math.pi)`` is a 360-degree camera: every bearing is inside the cone.
    Before, fl(pi) < pi left the cone a sliver short of the circle, as the rounding of the
    heading interval decided: "not seen" gave that sliver for a heading [0.3, 0.3] but
    nothing for [0, 0], the same camera."""
    from visloc.core.separators import FieldOfView, Occlusion

    rng = np.random.default_rng(0)
    for mount in (0.0, 1.0):
        cam = FieldOfView(math.pi, mount)
        for _ in range(50):
            lo = rng.uniform(-5, 5, size=(2, 2))
            b1 = np.stack([lo[0], lo[0] + rng.uniform(0, 2, 2)], axis=-1)
            b2 = np.stack([lo[1], lo[1] + rng.uniform(0, 2, 2)], axis=-1)
            h = rng.uniform(-3, 3)
            axes = np.array([h, h + rng.choice([0.0, 0.01])])
            r1, r2 = cam.contract(b1, b2, True, axes=axes)
            assert np.array_equal(r1, b1) and np.array_equal(r2, b2)  # seen: nothing removed
            f1, f2 = cam.contract(b1, b2, False, axes=axes)
            assert np.all(f1[:, 0] > f1[:, 1])  # not seen by a 360-degree camera: impossible
        assert cam.half_angle == math.pi and not cam.directional
    wall = np.array([[[4.0, 0.0], [4.0, 2.0]]])
    occ = Occlusion(wall, wall)
    b1 = np.array([[1.0, 3.0], [1.0, 10.0]])
    b2 = np.array([[5.0, 7.0], [0.0, 2.0]])
    for seen in (True, False):  # with a map: the map's contraction alone
        want = occ.contract(b1, b2, seen)
        got = (occ & FieldOfView(math.pi)).contract(b1, b2, seen, axes=np.array([0.3, 0.3]))
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))


def test_a_half_angle_just_below_pi_keeps_the_sliver_behind():
    """Just below fl(pi) the cone is a sliver short of the circle: a robot exactly behind
    is outside it, so "not seen" keeps it (sound)."""
    from visloc.core.separators import FieldOfView

    cam = FieldOfView(np.nextafter(math.pi, 0))
    assert cam.directional
    b1 = np.array([[0.0, 0.0], [0.0, 0.0]])
    b2 = np.array([[-1.0, -1.0], [0.0, 0.0]])   # exactly behind a camera facing east
    f1, f2 = cam.contract(b1, b2, False, axes=np.array([0.0, 0.0]))
    assert np.array_equal(f1, b1) and np.array_equal(f2, b2)
