"""rosbag2 in and out: ``visloc export-bag LOG --out BAG`` and ``visloc track BAG``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

import visloc
from visloc.cli.main import main
from visloc.errors import UserError
from visloc.logs.format import Log, read_log, write_log

rosbag2 = pytest.importorskip("rosbags.rosbag2")
rb = pytest.importorskip("visloc.logs.rosbag")

#: How far the boxes of ``track BAG`` may be from those of ``track LOG`` (m). The bag holds
#: the odometry as poses integrated from the log's distances and headings, and the compass
#: as a quaternion; the distance read back (the norm of the pose change) and the yaw
#: (atan2 of the quaternion) differ from the logged values by a few ulps (about 1e-15 m and
#: rad at map coordinates of 10 m), and the boxes by the same order: 1e-9 m is a million
#: times that, and far below any width that matters (cm).
BOX_TOLERANCE = 1e-9


def simulated(tmp_path, *extra):
    log = tmp_path / "run.jsonl"
    assert main(["simulate", "--env", "E1", "--robots", "4", "--steps", "30", "--seed", "3",
                 *extra, "--out", str(log)]) == 0
    return log


def rows(path):
    lines = path.read_text().splitlines()
    return lines[0], [line.split(",") for line in lines[1:]]


def assert_same_tracking(a_csv, b_csv):
    """The CSVs of two replays: same header, steps, robots and ``inside``; boxes within
    :data:`BOX_TOLERANCE`."""
    ha, ra = rows(a_csv)
    hb, rbs = rows(b_csv)
    assert ha == hb and len(ra) == len(rbs)
    assert [r[:2] for r in ra] == [r[:2] for r in rbs]
    assert [r[6:] for r in ra] == [r[6:] for r in rbs]  # inside (containment), row by row
    a = np.array([[float(v) for v in r[2:6]] for r in ra])
    b = np.array([[float(v) for v in r[2:6]] for r in rbs])
    assert np.abs(a - b).max() <= BOX_TOLERANCE


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_track_bag_gives_the_boxes_of_track_log(tmp_path, storage, capsys):
    log = simulated(tmp_path, "--fov", "120")
    bag = tmp_path / "run_bag"
    assert main(["export-bag", str(log), "--out", str(bag), "--storage", storage]) == 0
    assert (bag / "metadata.yaml").is_file() and (bag / "topics.yaml").is_file()
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert (bag / f"run_bag{suffix}").is_file()
    for src, out in ((log, "a"), (bag, "b")):
        assert main(["track", str(src), "--out", str(tmp_path / f"{out}.csv"),
                     "--json", str(tmp_path / f"{out}.json")]) == 0
    assert_same_tracking(tmp_path / "a.csv", tmp_path / "b.csv")
    sa = json.loads((tmp_path / "a.json").read_text())
    sb = json.loads((tmp_path / "b.json").read_text())
    for key in ("containment", "lost_robot_steps", "inconsistencies", "success", "seed",
                "steps", "robots", "env"):
        if key in sa:
            assert sa[key] == sb[key], key
    for key in ("avg_width_x_cm", "avg_width_y_cm", "final_width_x_cm", "final_width_y_cm"):
        assert sb[key] == pytest.approx(sa[key], abs=1e-7)
    assert sa["containment"] == 1.0


def test_the_bag_holds_the_log(tmp_path):
    """Read back: readings, truth, times (step x 1 s), initial boxes, bounds and sensor
    exactly; distances and headings to a few ulps; the messages' topics and counts."""
    log_path = simulated(tmp_path, "--fov", "120")
    log = read_log(log_path)
    bag = tmp_path / "bag"
    rb.write_bag(bag, log, env="E1")
    back = rb.read_bag(bag)
    assert np.array_equal(back.readings, log.readings)
    assert np.array_equal(back.truth, log.truth)
    assert np.array_equal(back.initial_boxes, log.initial_boxes)
    assert np.array_equal(back.times, np.arange(log.steps + 1.0))
    assert (back.distance_error, back.heading_error) == (log.distance_error, log.heading_error)
    assert back.sensor == log.sensor and back.env == "E1"
    assert back.metadata["seed"] == 3
    assert rb.is_bag(bag / "bag.mcap") and not rb.is_bag(log_path)
    assert np.array_equal(rb.read_bag(bag / "bag.mcap").distances, back.distances)
    np.testing.assert_allclose(back.distances, log.distances, rtol=0, atol=1e-13)
    wrapped = np.angle(np.exp(1j * (back.headings - log.headings)))
    assert np.abs(wrapped).max() < 1e-13
    store = rb.typestore()
    with rosbag2.Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        seen0 = None
        for c, _, raw in reader.messages():
            if c.topic == "/robot_00/detections" and seen0 is None:
                msg = store.deserialize_cdr(raw, c.msgtype)
                seen0 = [d.results[0].hypothesis.class_id for d in msg.detections]
    k = log.steps
    for name in ("robot_00", "robot_01", "robot_02", "robot_03"):
        assert types[f"/{name}/odom"] == "nav_msgs/msg/Odometry"
        assert types[f"/{name}/imu"] == "sensor_msgs/msg/Imu"
        assert types[f"/{name}/detections"] == "vision_msgs/msg/Detection2DArray"
        assert types[f"/{name}/ground_truth"] == "geometry_msgs/msg/PoseStamped"
        assert counts[f"/{name}/odom"] == k + 1 and counts[f"/{name}/imu"] == k
        assert counts[f"/{name}/detections"] == k and counts[f"/{name}/ground_truth"] == k + 1
    assert seen0 == [f"robot_{j:02d}" for j in range(1, 4) if log.readings[0, 0, j] == 1]


def small_log(readings, times=None):
    """Three robots, two steps of 20 cm, the given readings ``(2, 3, 3)``."""
    return Log(distance_error=0.01, heading_error=0.02,
               initial_boxes=[[[0, 1], [0, 1]], [[2, 3], [0, 1]], [[4, 5], [0, 1]]],
               distances=[[0.2, 0.2, 0.2]] * 2, headings=[[0.0, 1.0, -2.0]] * 2,
               readings=readings, times=times, env="E1",
               metadata={"robot_names": ["ada", "bob", "cy"]})


def test_no_detection_and_no_reading_are_told_apart(tmp_path):
    """A robot that sees no one writes an empty array (read back: all '0'); a robot without
    readings writes no message (read back: all '.'); the log's times are the stamps."""
    r = np.ones((2, 3, 3), dtype=np.int8)
    r[0, 0] = [1, 0, 0]      # ada sees no one at step 1
    r[0, 1] = [-1, 1, -1]    # bob has no reading at step 1
    r[1, 2] = [0, 1, 1]
    log = small_log(r, times=[0.5, 1.25, 2.0])
    bag = tmp_path / "bag"
    rb.write_bag(bag, log, storage="sqlite3", env="E1")
    back = rb.read_bag(bag)
    assert np.array_equal(back.readings, r)
    assert np.array_equal(back.times, [0.5, 1.25, 2.0])
    assert back.metadata["robot_names"] == ["ada", "bob", "cy"]
    with rosbag2.Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/ada/detections"] == 2 and counts["/bob/detections"] == 1


def test_partial_rows_of_detections_only_round_trip(tmp_path):
    """A robot whose rows hold '1' and '.' only (a detector that proves nothing by missing
    a subject) is written with ``undetected: no_reading``: its detections list the seen,
    the rest reads back '.'; the other robots keep 'not seen'."""
    r = np.ones((2, 3, 3), dtype=np.int8)
    r[0, 0] = [1, 1, -1]     # ada: sees bob, no reading about cy
    r[1, 0] = [1, -1, -1]    # ada: nothing detected (a message with no detection)
    r[1, 2] = [0, 1, 1]      # cy: does not see ada
    for kind in ("vision_msgs", "detection3d"):
        bag = tmp_path / kind
        rb.write_bag(bag, small_log(r), env="E1", detections=kind)
        doc = yaml.safe_load((bag / "topics.yaml").read_text())
        assert [rob.get("undetected") for rob in doc["robots"]] == ["no_reading", None, None]
        back = rb.read_bag(bag)
        assert np.array_equal(back.readings, r)
        with rosbag2.Reader(bag) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/ada/detections"] == 1  # step 2's row has no reading: no message


def test_not_seen_and_partial_rows_of_one_robot_are_refused(tmp_path):
    r = np.ones((2, 3, 3), dtype=np.int8)
    r[0, 0] = [1, 0, 1]      # ada: 'not seen' of bob at step 1
    r[1, 0] = [1, -1, 1]     # ada: no reading about bob at step 2
    with pytest.raises(UserError) as exc:
        rb.write_bag(tmp_path / "bag", small_log(r))
    assert str(exc.value) == (
        "log: line 3: visibility[0]: '1.1': a detections message lists the subjects "
        "detected, so the subjects a robot does not detect are all 'not seen' or all 'no "
        "reading' (the topics file's undetected), not both; 'not seen' at line 2 "
        "(docs/ros.md)")
    r[1, 0] = [1, -1, 0]     # both in one row
    with pytest.raises(UserError, match=r"^log: line 3: visibility\[0\]: '1\.0': .*not both "
                                        r"\(docs/ros\.md\)$"):
        rb.write_bag(tmp_path / "bag", small_log(r))
    assert not (tmp_path / "bag").exists()


def test_undetected_in_the_topics_file(tmp_path):
    """``undetected`` at the top level is every robot's default; a robot's own wins."""
    r = np.ones((2, 3, 3), dtype=np.int8)
    r[0, 1] = [0, 1, 1]
    bag = tmp_path / "bag"
    rb.write_bag(bag, small_log(r), env="E1")
    doc = yaml.safe_load((bag / "topics.yaml").read_text())
    doc["undetected"] = "no_reading"
    doc["robots"][2]["undetected"] = "not_seen"
    (bag / "topics.yaml").write_text(yaml.safe_dump(doc))
    back = rb.read_bag(bag)
    expect = r.copy()
    expect[0, 1] = [-1, 1, 1]  # bob: not listed is now no reading; cy keeps 'not seen'
    assert np.array_equal(back.readings, expect)


def test_existing_output_kept_without_force(tmp_path, capsys):
    log = simulated(tmp_path)
    bag = tmp_path / "bag"
    assert main(["export-bag", str(log), "--out", str(bag)]) == 0
    before = (bag / "topics.yaml").read_text()
    assert main(["export-bag", str(log), "--out", str(bag)]) == 2
    assert "--out " + str(bag) + ": exists; not overwriting it (use --force)" in \
        capsys.readouterr().err
    assert main(["export-bag", str(log), "--out", str(bag), "--storage", "sqlite3",
                 "--force"]) == 0
    assert (bag / "bag.db3").is_file() and not (bag / "bag.mcap").exists()
    assert (bag / "topics.yaml").read_text() == before
    plain = tmp_path / "notabag"
    plain.mkdir()
    assert main(["export-bag", str(log), "--out", str(plain), "--force"]) == 2
    assert "it is not a bag" in capsys.readouterr().err


def hand_bag(path, odom_stamps, imu_stamps, bare_detections=False, extra=None):
    """A bag written with rosbags alone: robot ``r1``'s odometry stamped ``odom_stamps``
    (recorded at 1, 2, ... s, moving 10 cm east per message) and an Imu topic with
    messages at ``imu_stamps``; with ``bare_detections``, a detections topic (one empty
    array at 2 s) whose definition the bag does not embed; ``extra(writer)`` writes more."""
    store = rb.typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    with rosbag2.Writer(path, version=9, storage_plugin=rosbag2.StoragePlugin.MCAP) as w:
        if extra is not None:
            extra(w)
        odom = w.add_connection("/r1/odom", rb.ODOMETRY, typestore=store)
        imu = w.add_connection("/r1/imu", rb.IMU, typestore=store)
        if bare_detections:
            det = w.add_connection("/r1/detections", rb.DETECTIONS, msgdef="",
                                   rihs01="RIHS01_" + "0" * 64)
            empty = T[rb.DETECTIONS](header=Header(stamp=Time(sec=2, nanosec=0),
                                                   frame_id="cam"), detections=[])
            w.write(det, 2 * 10**9, store.serialize_cdr(empty, rb.DETECTIONS))
        for k, t in enumerate(odom_stamps):
            msg = T[rb.ODOMETRY](
                header=Header(stamp=Time(sec=t, nanosec=0), frame_id="odom"),
                child_frame_id="r1",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                     w=1.0)),
                    covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36)))
            # recorded in order; the header stamps as given
            w.write(odom, (k + 1) * 10**9, store.serialize_cdr(msg, rb.ODOMETRY))
        for t in imu_stamps:
            z, qw = math.sin(0.25), math.cos(0.25)
            msg = T[rb.IMU](header=Header(stamp=Time(sec=t, nanosec=0), frame_id="imu"),
                            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=z,
                                                                         w=qw),
                            orientation_covariance=np.zeros(9),
                            angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0,
                                                                           z=0.0),
                            angular_velocity_covariance=np.zeros(9),
                            linear_acceleration=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0,
                                                                              z=0.0),
                            linear_acceleration_covariance=np.zeros(9))
            w.write(imu, t * 10**9, store.serialize_cdr(msg, rb.IMU))
    topics = {"env": "E1", "bounds": {"distance_error": 0.01, "heading_error": 0.02},
              "robots": [{"name": "r1", "odometry": "/r1/odom", "heading": "/r1/imu",
                          "initial_box": [[1, 2], [1, 2]]}]}
    if bare_detections:
        topics["robots"][0]["detections"] = "/r1/detections"
    (path / "topics.yaml").write_text(yaml.safe_dump(topics))
    return topics


def test_a_bag_written_by_rosbags_alone(tmp_path):
    """Distances from the pose changes, headings from the Imu's yaw (0.5 rad)."""
    hand_bag(tmp_path / "b", [1, 2, 3], [2, 3])
    log = rb.read_bag(tmp_path / "b")
    np.testing.assert_allclose(log.distances[:, 0], [0.1, 0.1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(log.headings[:, 0], [0.5, 0.5], rtol=0, atol=1e-15)
    assert np.array_equal(log.times, [1.0, 2.0, 3.0])
    assert (log.readings == -1).sum() == 0  # one robot: no pair, no reading to miss


@pytest.mark.parametrize("case, message", [
    ("missing", "/r9/odom: no such topic in the bag"),
    ("empty", "/r1/imu: no messages"),
    ("unsorted", "/r1/odom: stamps not increasing (message 3: 2.0 s after 3.0 s)"),
    ("gap", "/r1/imu: no message for step 2 (stamps in (2.0, 3.0] s)"),
    ("type", "/r1/imu: expected nav_msgs/msg/Odometry, got sensor_msgs/msg/Imu"),
])
def test_bad_topics_are_one_line(tmp_path, capsys, case, message):
    bag = tmp_path / "b"
    odom, imu = ([1, 2, 3], [2, 3])
    if case == "empty":
        imu = []
    if case == "unsorted":
        odom = [1, 3, 2]
    if case == "gap":
        imu = [2]
    topics = hand_bag(bag, odom, imu)
    if case == "missing":
        topics["robots"][0]["odometry"] = "/r9/odom"
    if case == "type":
        topics["robots"][0]["odometry"] = "/r1/imu"
    (bag / "topics.yaml").write_text(yaml.safe_dump(topics))
    assert main(["track", str(bag)]) == 2
    err = capsys.readouterr().err
    assert err == f"visloc track: error: {bag}: {message}\n"


def test_embedded_definitions_are_used(tmp_path, monkeypatch):
    """Without visloc's packaged .msg files the bag's own definitions of vision_msgs
    (embedded by the writer, MCAP and sqlite3) are enough."""
    log = read_log(simulated(tmp_path))
    for storage in ("mcap", "sqlite3"):
        rb.write_bag(tmp_path / storage, log, storage=storage, env="E1")
    empty = tmp_path / "no_msgs"
    empty.mkdir()
    monkeypatch.setattr(rb, "_MSG_DIR", empty)
    assert "vision_msgs/msg/Detection2DArray" not in rb.typestore().types
    for storage in ("mcap", "sqlite3"):
        back = rb.read_bag(tmp_path / storage)
        assert np.array_equal(back.readings, log.readings)


def test_topics_file_errors(tmp_path, capsys):
    log = simulated(tmp_path)
    bag = tmp_path / "bag"
    assert main(["export-bag", str(log), "--out", str(bag)]) == 0
    doc = yaml.safe_load((bag / "topics.yaml").read_text())
    del doc["robots"][1]["initial_box"]
    other = tmp_path / "t.yaml"
    other.write_text(yaml.safe_dump(doc))
    assert main(["track", str(bag), "--topics", str(other)]) == 2
    assert capsys.readouterr().err == \
        f"visloc track: error: {other}: robots[1].initial_box: missing\n"
    doc["robots"][1]["initial_box"] = [[1, 0], [0, 1]]
    other.write_text(yaml.safe_dump(doc))
    assert main(["track", str(bag), "--topics", str(other)]) == 2
    assert "initial_boxes[1][0]: lower bound above upper bound" in capsys.readouterr().err


def test_round_trip_through_a_log_file(tmp_path):
    """The Log a bag gives is a valid visloc log: written and read back unchanged."""
    log = read_log(simulated(tmp_path))
    rb.write_bag(tmp_path / "bag", log, env="E1")
    back = rb.read_bag(tmp_path / "bag")
    write_log(tmp_path / "again.jsonl", back)
    again = read_log(tmp_path / "again.jsonl")
    assert np.array_equal(again.distances, back.distances)
    assert np.array_equal(again.readings, back.readings)



def test_a_type_without_definition_is_one_line(tmp_path, capsys, monkeypatch):
    """A bag that embeds no definition of vision_msgs: read with the packaged .msg text;
    without it too, the detections topic's type is unknown, in one line naming the topic."""
    bag = tmp_path / "b"
    hand_bag(bag, [1, 2, 3], [2, 3], bare_detections=True)
    log = rb.read_bag(bag)
    assert log.readings.shape == (2, 1, 1)  # read: the packaged definition
    empty = tmp_path / "no_msgs"
    empty.mkdir()
    monkeypatch.setattr(rb, "_MSG_DIR", empty)
    assert main(["track", str(bag)]) == 2
    assert capsys.readouterr().err == (f"visloc track: error: {bag}: /r1/detections: type "
                                       "vision_msgs/msg/Detection2DArray unknown (no "
                                       "definition in the bag)\n")


def test_a_log_of_no_steps_and_topics_without_a_bag(tmp_path, capsys):
    """A 0-step log: a bag of step 0 only (no Imu, no detections message), read back.
    ``--topics`` with a visloc log is an error, not ignored."""
    log = read_log(simulated(tmp_path))
    empty = Log(distance_error=log.distance_error, heading_error=log.heading_error,
                initial_boxes=log.initial_boxes, distances=[], headings=[], readings=[],
                truth=log.truth[:1], env="E1")
    rb.write_bag(tmp_path / "bag", empty, env="E1")
    back = rb.read_bag(tmp_path / "bag")
    assert back.steps == 0 and np.array_equal(back.truth, log.truth[:1])
    assert main(["track", str(tmp_path / "bag")]) == 0
    capsys.readouterr()
    assert main(["track", str(tmp_path / "run.jsonl"), "--topics", "t.yaml"]) == 2
    assert capsys.readouterr().err.startswith(
        f"visloc track: error: --topics: {tmp_path / 'run.jsonl'} is not a rosbag2 bag")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_apriltag_and_detection3d(tmp_path, storage, capsys):
    """``--detections apriltag``: AprilTagDetectionArray topics, robot i wearing tag i (the
    topics file's ``tag``); ``--detections detection3d``: Detection3DArray topics. Read back,
    the readings are the log's and the boxes those of the Detection2DArray bag, bit for bit
    (the same odometry messages), which are those of the log (test above)."""
    log = simulated(tmp_path)
    kinds = ("vision_msgs", "detection3d", "apriltag")
    for kind in kinds:
        assert main(["export-bag", str(log), "--out", str(tmp_path / kind), "--storage",
                     storage, "--detections", kind]) == 0
        assert main(["track", str(tmp_path / kind), "--out", str(tmp_path / f"{kind}.csv")]) \
            == 0
    for kind in kinds[1:]:
        assert (tmp_path / f"{kind}.csv").read_text() == \
            (tmp_path / "vision_msgs.csv").read_text()
        assert np.array_equal(rb.read_bag(tmp_path / kind).readings, read_log(log).readings)
    store = rb.typestore()
    with rosbag2.Reader(tmp_path / "detection3d") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        first = next(store.deserialize_cdr(raw, c.msgtype)
                     for c, _, raw in reader.messages() if c.topic == "/robot_00/detections")
    assert types["/robot_00/detections"] == "vision_msgs/msg/Detection3DArray"
    seen = read_log(log).readings[0, 0]
    assert [d.results[0].hypothesis.class_id for d in first.detections] == \
        [f"robot_{j:02d}" for j in range(1, 4) if seen[j] == 1]
    with rosbag2.Reader(tmp_path / "apriltag") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types["/robot_00/detections"] == "apriltag_msgs/msg/AprilTagDetectionArray"
    doc = yaml.safe_load((tmp_path / "apriltag" / "topics.yaml").read_text())
    assert [r["tag"] for r in doc["robots"]] == [0, 1, 2, 3]
    doc["robots"][3]["tag"] = 9
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(doc))
    capsys.readouterr()
    assert main(["track", str(tmp_path / "apriltag"), "--topics", str(tmp_path / "t.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"visloc track: error: {tmp_path / 'apriltag'}: /robot_")
    assert err.endswith(": tag id 3 is no robot's or landmark's tag in the topics file\n")


def test_detection3d_definitions_are_those_of_vision_msgs():
    """The packaged Detection3DArray, Detection3D and BoundingBox3D have the fields (names
    and types, in order) of vision_msgs 4.1.1; a bag recorded by ROS embeds its own."""
    T = rb.typestore().fielddefs

    def kind(t):
        node, arg = t
        if node.name == "SEQUENCE":
            return kind(arg[0]) + "[]"
        return arg[0] if node.name == "BASE" else arg

    def fields(name):
        return [(f, kind(t)) for f, t in T[f"vision_msgs/msg/{name}"][1]]

    assert fields("Detection3DArray") == [("header", "std_msgs/msg/Header"),
                                          ("detections", "vision_msgs/msg/Detection3D[]")]
    assert fields("Detection3D") == [
        ("header", "std_msgs/msg/Header"),
        ("results", "vision_msgs/msg/ObjectHypothesisWithPose[]"),
        ("bbox", "vision_msgs/msg/BoundingBox3D"), ("id", "string")]
    assert fields("BoundingBox3D") == [("center", "geometry_msgs/msg/Pose"),
                                       ("size", "geometry_msgs/msg/Vector3")]


# ----------------------------------------------------------------------------- topics file

def topics_file(tmp_path, **changes):
    """A topics file of two robots (``changes`` replace or, as None, drop its keys)."""
    doc = {"robots": [{"name": "r1", "odometry": "/r1/odom", "initial_box": [[0, 1], [0, 1]]},
                      {"name": "r2", "odometry": "/r2/odom", "initial_box": [[2, 3], [0, 1]]}],
           "bounds": {"distance_error": 0.01, "heading_error": 0.02}, "env": "E1"}
    doc.update(changes)
    doc = {k: v for k, v in doc.items() if v is not None}
    path = tmp_path / "topics.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_landmark_box_is_rounded_outward():
    """``[x - w, x + w]``: holds the real interval, and is at most one ulp wider per bound
    (exact when the float difference is)."""
    from fractions import Fraction as F

    for x, y, w in ((0.1, 0.7, 0.3), (1.0, 2.0, 0.01), (3.0, -4.5, 0.0), (1e5, 1e-3, 1e-9)):
        box = rb.landmark_box(x, y, w)
        for c, (lo, hi) in zip((x, y), box, strict=True):
            assert F(lo) <= F(c) - F(w) and F(hi) >= F(c) + F(w)
            assert math.nextafter(lo, math.inf) > F(c) - F(w) or F(lo) == F(c) - F(w)
            assert math.nextafter(hi, -math.inf) < F(c) + F(w) or F(hi) == F(c) + F(w)
    assert rb.landmark_box(3.0, -4.5, 0.0) == [[3.0, 3.0], [-4.5, -4.5]]
    assert rb.landmark_box(1.0, 2.0, 0.5) == [[0.5, 1.5], [1.5, 2.5]]


@pytest.mark.parametrize("rows, message", [
    ("L1", "landmarks: expected a list of landmarks"),
    (["L1"], "landmarks[0]: expected {name: L1, x: 1.0, y: 2.0, half_width: 0.01} or"),
    ([{"name": "L1", "x": 1, "y": 2, "half_width": 0.1, "colour": 3}],
     "landmarks[0].colour: unknown field (a landmark has name, x, y, half_width, box, tag)"),
    ([{"x": 1, "y": 2, "half_width": 0.1}], "landmarks[0].name: missing"),
    ([{"name": "r2", "x": 1, "y": 2, "half_width": 0.1}],
     "landmarks[0].name: 'r2': two subjects (robots and landmarks) are named the same"),
    ([{"name": "L1", "x": 1, "y": 2, "half_width": 0.1},
      {"name": "L1", "x": 1, "y": 2, "half_width": 0.1}],
     "landmarks[1].name: 'L1': two subjects (robots and landmarks) are named the same"),
    ([{"name": "L1", "y": 2, "half_width": 0.1}],
     "landmarks[0].x: missing (or give box: [[x_lo, x_hi], [y_lo, y_hi]])"),
    ([{"name": "L1", "x": "1", "y": 2, "half_width": 0.1}],
     "landmarks[0].x: expected a number, got \"1\""),
    ([{"name": "L1", "x": 1, "y": float("nan"), "half_width": 0.1}],
     "landmarks[0].y: expected a finite number, got NaN"),
    ([{"name": "L1", "x": 1, "y": 2, "half_width": -0.1}],
     "landmarks[0].half_width: expected a half-width >= 0 (m), got -0.1"),
    ([{"name": "L1", "x": 1, "y": 2, "half_width": 0.1, "box": [[0, 1], [0, 1]]}],
     "landmarks[0].x: give box or x, y, half_width, not both"),
    ([{"name": "L1", "x": 1, "y": 2, "half_width": 0.1, "tag": 4},
      {"name": "L2", "x": 1, "y": 2, "half_width": 0.1, "tag": 4}],
     "landmarks[1].tag: expected an AprilTag id (an integer >= 0, one per subject), got 4"),
])
def test_bad_landmark_rows_are_one_line(tmp_path, rows, message):
    path = topics_file(tmp_path, landmarks=rows)
    with pytest.raises(UserError) as exc:
        rb.read_topics(path)
    assert str(exc.value).startswith(f"{path}: {message}")
    assert "\n" not in str(exc.value)


def test_a_landmark_tag_shared_with_a_robot_is_refused(tmp_path):
    robots = [{"name": "r1", "odometry": "/r1/odom", "tag": 11, "initial_box": [[0, 1], [0, 1]]}]
    path = topics_file(tmp_path, robots=robots,
                       landmarks=[{"name": "L1", "x": 1, "y": 2, "half_width": 0, "tag": 11}])
    with pytest.raises(UserError, match=r"topics.yaml: landmarks\[0\].tag: expected an AprilTag "
                                        r"id \(an integer >= 0, one per subject\), got 11$"):
        rb.read_topics(path)


@pytest.mark.parametrize("bounds, message", [
    (None, "bounds: missing (distance_error, heading_error: docs/ros.md)"),
    (0.01, "bounds: expected {distance_error: e, heading_error: h} or the name of a JSON"),
    ({"distance_error": 0.01}, "bounds.heading_error: missing"),
    ({"distance_error": 0.01, "heading_error": 0.02, "turn": 1},
     "bounds.turn: unknown field (bounds are distance_error, heading_error, "
     "distance_absolute_error, displacement_error)"),
    ({"distance_error": 1.5, "heading_error": 0.02},
     "bounds.distance_error: expected a relative bound 0 <= e < 1, got 1.5"),
    ({"distance_error": 0.01, "heading_error": "x"},
     "bounds.heading_error: expected a number, got \"x\""),
    ("nofile.json", "bounds: {dir}/nofile.json: no such file"),
    ("list.json", "bounds: {dir}/list.json: expected a JSON object with distance_error, "
                  "heading_error, distance_absolute_error, displacement_error"),
    ("short.json", "bounds: {dir}/short.json: heading_error: missing"),
    ("bad.json", "bounds: {dir}/bad.json: heading_error: expected a bound 0 <= h < pi "
                 "(radians), got 4.0"),
])
def test_bad_bounds_are_one_line(tmp_path, bounds, message):
    (tmp_path / "list.json").write_text("[0.01, 0.02]")
    (tmp_path / "short.json").write_text('{"distance_error": 0.01}')
    (tmp_path / "bad.json").write_text('{"distance_error": 0.01, "heading_error": 4.0}')
    path = topics_file(tmp_path, bounds=bounds)  # None: no bounds
    with pytest.raises(UserError) as exc:
        rb.read_topics(path)
    assert str(exc.value).startswith(f"{path}: " + message.replace("{dir}", str(tmp_path)))
    assert "\n" not in str(exc.value)


def test_bounds_from_a_json_file(tmp_path):
    """A bounds file: the keys at its top level (relative to the topics file); its other
    keys (what ``visloc calibrate`` reports besides) are ignored."""
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "bounds.json").write_text(json.dumps(
        {"distance_error": 0.05, "heading_error": 0.03, "source": "run 1",
         "samples": {"distance": 1200}}))
    tp = rb.read_topics(topics_file(tmp_path, bounds="cal/bounds.json"))
    assert (tp.header["distance_error"], tp.header["heading_error"]) == (0.05, 0.03)
    assert "source" not in tp.header and "samples" not in tp.header


def test_bounds_from_the_file_visloc_calibrate_writes(tmp_path):
    """The file of ``visloc calibrate --out`` (its ``"bounds"`` object, the one
    :func:`visloc.logs.bounds.read_bounds` reads) gives the topics file its bounds."""
    from visloc.logs.bounds import read_bounds

    cal = {"bounds": {"distance_error": 0.24, "distance_absolute_error": 0.0203,
                      "displacement_error": 0.009, "heading_error": 0.11,
                      "camera_half_angle": 0.6},
           "margin": 0.2, "coverage": {"distance": 0.999}}
    (tmp_path / "bounds.json").write_text(json.dumps(cal))
    assert read_bounds(tmp_path / "bounds.json")["heading_error"] == 0.11
    tp = rb.read_topics(topics_file(tmp_path, bounds="bounds.json"))
    assert [tp.header[k] for k in ("distance_error", "heading_error",
                                   "distance_absolute_error", "displacement_error")] == \
        [0.24, 0.11, 0.0203, 0.009]
    assert "camera_half_angle" not in tp.header


@pytest.mark.parametrize("change, message", [
    ({"robots": []}, "robots: expected a list of robots (name, odometry, ...)"),
    ({"colour": 1}, "colour: unknown field (a topics file has robots, landmarks, bounds"),
    ({"undetected": "maybe"}, "undetected: expected not_seen or no_reading, got 'maybe'"),
    ({"robots": [{"name": "r1", "odometry": "/r1/odom", "initial_box": [[0, 1], [0, 1]],
                  "undetected": True}]},
     "robots[0].undetected: expected not_seen or no_reading, got True"),
    ({"robots": [{"name": "r1", "odometry": 3, "initial_box": [[0, 1], [0, 1]]}]},
     "robots[0].odometry: expected a topic name, got 3"),
    ({"robots": [{"name": "r1", "odometry": "/a", "initial_box": [[0, 1], [0, 1]]},
                 {"name": "r1", "odometry": "/b", "initial_box": [[0, 1], [0, 1]]}]},
     "robots[1].name: 'r1': two subjects (robots and landmarks) are named the same"),
    ({"metadata": [1]}, "metadata: expected a mapping, got [1]"),
    ({"metadata": {"landmarks": []}},
     "metadata.landmarks: a log header field, not free metadata (the topics file gives it"),
])
def test_bad_topics_fields_are_one_line(tmp_path, change, message):
    path = topics_file(tmp_path, **change)
    with pytest.raises(UserError) as exc:
        rb.read_topics(path)
    assert str(exc.value).startswith(f"{path}: {message}")


# ----------------------------------------------------------------------------- landmarks (log v2)

def landmark_log(readings=None, **extra):
    """``small_log`` with two landmarks (subjects 3 and 4) and log v2 fields."""
    if readings is None:
        readings = np.ones((2, 3, 5), dtype=np.int8)
        readings[0, 0] = [1, 0, 1, 1, 0]   # ada sees cy and L1
        readings[0, 2] = [0, 0, 1, 0, 1]   # cy sees L2 only
        readings[1, 1] = [0, 1, 0, 0, 0]   # bob sees no one
    base = small_log(np.ones((2, 3, 3), dtype=np.int8))
    return Log(distance_error=base.distance_error, heading_error=base.heading_error,
               initial_boxes=base.initial_boxes, distances=base.distances,
               headings=base.headings, readings=readings, env="E1",
               landmarks=[[[0.99, 1.01], [1.99, 2.01]], [[4.5, 4.5], [3.0, 3.25]]],
               landmark_names=("L1", "L2"), names=("ada", "bob", "cy"),
               distance_absolute_error=0.002, displacement_error=0.003,
               emulated=("compass: the logged heading",), **extra)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("kind", ["vision_msgs", "detection3d", "apriltag"])
def test_landmarks_round_trip(tmp_path, storage, kind):
    """A v2 log with landmarks: the bag's detections name (or tag) the landmarks seen, its
    topics file lists their boxes (and tags n + l); read back, the log's landmarks, readings
    (n + m columns), names, absolute distance error and emulated lines are the log's."""
    log = landmark_log()
    bag = tmp_path / "bag"
    rb.write_bag(bag, log, storage=storage, env="E1", detections=kind)
    doc = yaml.safe_load((bag / "topics.yaml").read_text())
    tags = [{"tag": 3}, {"tag": 4}] if kind == "apriltag" else [{}, {}]
    assert doc["landmarks"] == [{"name": "L1", "box": [[0.99, 1.01], [1.99, 2.01]], **tags[0]},
                                {"name": "L2", "box": [[4.5, 4.5], [3.0, 3.25]], **tags[1]}]
    assert doc["bounds"] == {"distance_error": 0.01, "heading_error": 0.02,
                             "distance_absolute_error": 0.002, "displacement_error": 0.003}
    back = rb.read_bag(bag)
    assert back.version == 2
    assert np.array_equal(back.readings, log.readings)
    assert np.array_equal(back.landmarks, log.landmarks)
    assert back.landmark_names == ("L1", "L2") and back.names == ("ada", "bob", "cy")
    assert back.distance_absolute_error == 0.002 and back.displacement_error == 0.003
    assert back.emulated == ("compass: the logged heading",)
    write_log(tmp_path / "again.jsonl", back)
    again = read_log(tmp_path / "again.jsonl")
    assert np.array_equal(again.readings, log.readings)
    assert np.array_equal(again.landmarks, log.landmarks)


def test_landmark_rows_of_the_topics_file(tmp_path):
    """A topics file written by hand: landmarks as ``{name, x, y, half_width, tag}``; a
    detection of the landmark's name or of its tag is a 'seen' reading of that landmark."""
    log = landmark_log()
    rb.write_bag(tmp_path / "names", log, env="E1")
    rb.write_bag(tmp_path / "tags", log, env="E1", detections="apriltag")
    for sub in ("names", "tags"):
        doc = yaml.safe_load((tmp_path / sub / "topics.yaml").read_text())
        doc["landmarks"] = [{"name": "L1", "x": 1.0, "y": 2.0, "half_width": 0.01, "tag": 3},
                            {"name": "L2", "x": 4.5, "y": 3.125, "half_width": 0.125,
                             "tag": 4}]
        (tmp_path / sub / "topics.yaml").write_text(yaml.safe_dump(doc))
        back = rb.read_bag(tmp_path / sub)
        assert np.array_equal(back.readings, log.readings)
        assert back.landmarks.tolist() == [rb.landmark_box(1.0, 2.0, 0.01),
                                           [[4.375, 4.625], [3.0, 3.25]]]


def test_a_detection_of_no_subject_is_one_line(tmp_path, capsys):
    log = landmark_log()
    bag = tmp_path / "bag"
    rb.write_bag(bag, log, env="E1")
    doc = yaml.safe_load((bag / "topics.yaml").read_text())
    doc["landmarks"] = doc["landmarks"][:1]  # L2, seen by ada at step 2, no longer in it
    (bag / "topics.yaml").write_text(yaml.safe_dump(doc))
    assert main(["track", str(bag)]) == 2
    assert capsys.readouterr().err == (f"visloc track: error: {bag}: /ada/detections: step 2: "
                                       "class_id 'L2' is not a robot or landmark of the "
                                       "topics file\n")


def test_what_a_bag_cannot_hold_is_refused(tmp_path):
    """Interval headings (one Imu orientation per step) and measured bearings or ranges
    (the detections say who is seen): one line naming the log line."""
    heads = np.array(landmark_log().headings)[:, :, None].repeat(2, axis=2)
    heads[1, 2, 1] += 0.1
    with pytest.raises(UserError, match=r"^log: line 3: heading: an interval heading cannot"):
        rb.write_bag(tmp_path / "b", Log(**{**vars(landmark_log()), "headings": heads}))
    bearings = np.full((2, 3, 5, 2), np.nan)
    bearings[0, 0, 3] = [0.1, 0.2]
    with pytest.raises(UserError, match=r"^log: line 2: bearing: a bag's detections carry no"):
        rb.write_bag(tmp_path / "b", landmark_log(bearings=bearings))
    assert not (tmp_path / "b").exists()


#: Two fixed landmarks in the free space of E1 (m), each in a box of half-width 1 cm.
LANDMARKS_E1 = ((3.0, 5.0), (7.0, 5.0))


def with_landmarks(log, max_range, margin=0.05):
    """``log`` (simulated on E1 with ``max_range``) as a v2 log with :data:`LANDMARKS_E1`,
    readings a detector could give that proves nothing by a miss: "1" where the true
    position sees the landmark with room to spare (within ``max_range - margin``, the sight
    line ``margin`` away from every segment of the map's inner and outer obstacles), "."
    elsewhere; the robots' "0" made "." too (weaker, still true)."""
    from shapely.geometry import LineString, MultiLineString

    env = visloc.builtin_environment("E1")
    walls = MultiLineString([s.tolist() for s in (*env.inner, *env.outer)])
    n, k = log.robots, log.steps
    marks = np.array(LANDMARKS_E1)
    reads = np.full((k, n, n + len(marks)), -1, dtype=np.int8)
    reads[:, :, :n] = np.where(log.readings == 1, 1, -1)
    for s in range(k):
        for i in range(n):
            p = log.truth[s + 1, i]
            for l, q in enumerate(marks):
                clear = LineString([p, q]).distance(walls) > margin
                if np.hypot(*(q - p)) <= max_range - margin and clear:
                    reads[s, i, n + l] = 1
    boxes = [rb.landmark_box(x, y, 0.01) for x, y in LANDMARKS_E1]
    return Log(**{**vars(log), "readings": reads, "landmarks": boxes,
                  "landmark_names": ("L1", "L2"), "path": None, "version": 2})


def test_a_bag_with_landmark_detections_tracks_as_its_log(tmp_path):
    """A v2 log with landmark readings and the bag export-bag makes of it (Detection2DArray
    naming the landmarks): ``track`` gives containment 1.0 and the same boxes (to
    :data:`BOX_TOLERANCE`); the landmark readings narrow the boxes (the same log with its
    landmarks never seen is wider)."""
    sim = read_log(simulated(tmp_path, "--max-range", "4"))
    log = with_landmarks(sim, 4.0)
    seen = (log.readings[:, :, 4:] == 1).sum()
    assert seen > 20  # the landmarks are seen often enough to matter
    write_log(tmp_path / "lm.jsonl", log)
    unseen = Log(**{**vars(log), "readings": np.concatenate(
        [log.readings[:, :, :4], np.full((log.steps, 4, 2), -1, dtype=np.int8)], axis=2)})
    write_log(tmp_path / "unseen.jsonl", unseen)
    assert main(["export-bag", str(tmp_path / "lm.jsonl"), "--out", str(tmp_path / "bag")]) == 0
    doc = yaml.safe_load((tmp_path / "bag" / "topics.yaml").read_text())
    assert [r["undetected"] for r in doc["robots"]] == ["no_reading"] * 4
    for src, out in (("lm.jsonl", "a"), ("bag", "b"), ("unseen.jsonl", "c")):
        assert main(["track", str(tmp_path / src), "--out", str(tmp_path / f"{out}.csv"),
                     "--json", str(tmp_path / f"{out}.json"),
                     "--mcap", str(tmp_path / f"{out}.mcap")]) == 0
    assert_same_tracking(tmp_path / "a.csv", tmp_path / "b.csv")
    sa, sb, sc = (json.loads((tmp_path / f"{o}.json").read_text()) for o in "abc")
    assert sa["containment"] == sb["containment"] == 1.0
    assert sb["avg_width_x_cm"] + sb["avg_width_y_cm"] < \
        sc["avg_width_x_cm"] + sc["avg_width_y_cm"]
    # the Foxglove file of track BAG shows the landmarks, and lines of sight to them
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_protobuf.decoder")
    with open(tmp_path / "b.mcap", "rb") as f:
        scenes = [(c.topic, m) for _, c, _, m in mcap_reader.make_reader(
            f, decoder_factories=[decoder.DecoderFactory()]).iter_decoded_messages(
                topics=["/visloc/map", "/visloc/scene"])]
    (_, the_map), = [(t, m) for t, m in scenes if t == "/visloc/map"]
    assert sorted(e.id for e in the_map.entities if e.id.startswith("landmark/")) == \
        ["landmark/L1", "landmark/L2"]
    sights = [len({e.id: e for e in m.entities}["sight"].lines[0].points) // 2
              for t, m in scenes if t == "/visloc/scene"]
    robot_pairs = [0] + [int(np.triu((r == 1) | (r == 1).T, 1).sum())
                         for r in log.readings[:, :, :4]]
    assert sum(sights) == sum(robot_pairs) + seen


def test_detections_of_vision_msgs_2_embedded_in_the_bag(tmp_path):
    """A bag whose embedded vision_msgs is the older one (ROS 2 Foxy's vision_msgs 2: the
    result's subject is ``id``, no ``hypothesis``): its definitions win, the ``id`` names
    the subject seen (here a landmark)."""
    from rosbags.typesys import get_types_from_msg

    old = get_types_from_msg("string id\nfloat64 score\ngeometry_msgs/PoseWithCovariance pose\n",
                             "vision_msgs/msg/ObjectHypothesisWithPose")
    store = rb.typestore(old)
    T = store.types

    def detections(w):
        c = w.add_connection("/r1/detections", rb.DETECTIONS, typestore=store)
        for t, who in ((2, ["L1"]), (3, [])):
            pose = T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
                covariance=np.zeros(36))
            box = T["vision_msgs/msg/BoundingBox2D"](
                center=T["vision_msgs/msg/Pose2D"](
                    position=T["vision_msgs/msg/Point2D"](x=0.0, y=0.0), theta=0.0),
                size_x=0.0, size_y=0.0)
            head = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=t, nanosec=0), frame_id="cam")
            dets = [T["vision_msgs/msg/Detection2D"](
                header=head, results=[T["vision_msgs/msg/ObjectHypothesisWithPose"](
                    id=name, score=1.0, pose=pose)], bbox=box, id=name) for name in who]
            msg = T[rb.DETECTIONS](header=head, detections=dets)
            w.write(c, t * 10**9, store.serialize_cdr(msg, rb.DETECTIONS))

    bag = tmp_path / "b"
    topics = hand_bag(bag, [1, 2, 3], [2, 3], extra=detections)
    topics["robots"][0]["detections"] = "/r1/detections"
    topics["landmarks"] = [{"name": "L1", "x": 1.5, "y": 3.0, "half_width": 0.1}]
    (bag / "topics.yaml").write_text(yaml.safe_dump(topics))
    log = rb.read_bag(bag)
    assert log.readings[:, 0].tolist() == [[1, 1], [1, 0]]
    assert log.landmark_names == ("L1",)
