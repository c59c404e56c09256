"""``--mcap``: the run written for Foxglove, read back with the ``mcap`` reader."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

import visloc
from visloc.cli.main import main
from visloc.errors import UserError
from visloc.logs.foxglove import MAP_TOPIC, POSE_TYPE, SCENE_TOPIC, YAW_VARIANCE, write_mcap
from visloc.sim import simulate

mcap_reader = pytest.importorskip("mcap.reader")
protobuf_decoder = pytest.importorskip("mcap_protobuf.decoder")
typesys = pytest.importorskip("rosbags.typesys")
STORE = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)


def read_back(path):
    """Channels {topic: (message encoding, schema name, schema encoding, schema text)}, the
    message counts per topic, and the decoded messages per topic with their log times."""
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[protobuf_decoder.DecoderFactory()])
        summary = reader.get_summary()
        channels = {}
        for c in summary.channels.values():
            s = summary.schemas[c.schema_id]
            channels[c.topic] = (c.message_encoding, s.name, s.encoding, s.data)
        counts = {summary.channels[cid].topic: count
                  for cid, count in summary.statistics.channel_message_counts.items()}
        messages: dict[str, list] = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=[SCENE_TOPIC, MAP_TOPIC]):
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
        f.seek(0)
        reader = mcap_reader.make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "cdr":
                msg = STORE.deserialize_cdr(message.data, schema.name)
                messages.setdefault(channel.topic, []).append((message.log_time, msg))
    return channels, counts, messages


def check_run(path, boxes, truth, seen, names, stamps, env):
    """Every topic, count and value of the file against the run's arrays."""
    steps, n = boxes.shape[:2]
    channels, counts, messages = read_back(path)
    poses = [f"/{s}/pose" for s in names]
    assert set(channels) == {SCENE_TOPIC, MAP_TOPIC, *poses}
    assert channels[SCENE_TOPIC][:3] == ("protobuf", "foxglove.SceneUpdate", "protobuf")
    assert channels[MAP_TOPIC][:3] == ("protobuf", "foxglove.SceneUpdate", "protobuf")
    for t in poses:
        assert channels[t] == ("cdr", POSE_TYPE, "ros2msg",
                               STORE.generate_msgdef(POSE_TYPE)[0].encode())
    assert counts == {SCENE_TOPIC: steps, MAP_TOPIC: 1, **{t: steps for t in poses}}
    centres = 0.5 * (boxes[..., 0] + boxes[..., 1])
    widths = boxes[..., 1] - boxes[..., 0]
    # the map: the region's border and every edge of every obstacle
    (t0, m), = messages[MAP_TOPIC]
    assert t0 == stamps[0]
    ids = {e.id: e for e in m.entities}
    x0, y0, x1, y1 = env.bounds.tolist()
    assert [(p.x, p.y) for p in ids["region"].lines[0].points] == [(x0, y0), (x1, y0), (x1, y1),
                                                                  (x0, y1)]
    assert len(ids["obstacles"].lines[0].points) == 2 * sum(len(p) for p in env.obstacles)
    # one scene per step: cube = box, sphere = truth, one segment per pair read as seen
    assert [t for t, _ in messages[SCENE_TOPIC]] == stamps
    for k, (_, update) in enumerate(messages[SCENE_TOPIC]):
        ids = {e.id: e for e in update.entities}
        for i, name in enumerate(names):
            cube = ids[f"box/{name}"].cubes[0]
            assert (cube.pose.position.x, cube.pose.position.y) == tuple(centres[k, i])
            assert (cube.size.x, cube.size.y) == tuple(widths[k, i])
            assert ids[f"box/{name}"].texts[0].text == name
            sphere = ids[f"truth/{name}"].spheres[0]
            assert (sphere.pose.position.x, sphere.pose.position.y) == tuple(truth[k, i])
        pairs = 0 if k == 0 else int(np.triu(seen[k - 1] | seen[k - 1].T, 1).sum())
        assert len(ids["sight"].lines[0].points) == 2 * pairs
    # the poses: centre, covariance of the uniform distribution over the box
    for i, t in enumerate(poses):
        assert [s for s, _ in messages[t]] == stamps
        for k, (_, msg) in enumerate(messages[t]):
            p = msg.pose.pose.position
            assert (p.x, p.y, p.z) == (*centres[k, i], 0.0)
            assert msg.header.frame_id == "map"
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamps[k]
            cov = np.zeros(36)
            cov[0], cov[7], cov[35] = widths[k, i, 0] ** 2 / 12, widths[k, i, 1] ** 2 / 12, \
                YAW_VARIANCE
            assert msg.pose.covariance.tolist() == cov.tolist()


def test_python_api(tmp_path):
    env = visloc.builtin_environment("E1")
    r = simulate(env, robots=3, steps=8, seed=1)
    path = write_mcap(tmp_path / "run.mcap", r.boxes, env, truth=r.truth,
                      readings=r.visibility[1:], period=0.5)
    assert r.visibility[1:].any()  # the run has lines of sight to check
    check_run(path, r.boxes, r.truth, r.visibility[1:], ["robot_00", "robot_01", "robot_02"],
              [k * 500_000_000 for k in range(9)], env)
    assert YAW_VARIANCE == (2 * math.pi) ** 2 / 12


def test_point_estimate_moves_the_pose_and_the_covariance(tmp_path):
    """With a point p the pose is p and the covariance the second moments about p."""
    env = visloc.builtin_environment("E1")
    boxes = np.array([[[[1.0, 3.0], [2.0, 3.0]]]])          # one step, one robot: 2 x 1 m
    points = np.array([[[1.5, 2.75]]])                      # centre (2, 2.5): d = (0.5, -0.25)
    path = write_mcap(tmp_path / "p.mcap", boxes, env, points=points, names=["ada"])
    _, _, messages = read_back(path)
    (_, msg), = messages["/ada/pose"]
    assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == (1.5, 2.75)
    cov = msg.pose.covariance.reshape(6, 6)
    assert cov[0, 0] == 4 / 12 + 0.25 and cov[1, 1] == 1 / 12 + 0.0625
    assert cov[0, 1] == cov[1, 0] == -0.125
    (_, update), = messages[SCENE_TOPIC]
    ids = {e.id: e for e in update.entities}
    assert (ids["point/ada"].spheres[0].pose.position.x,
            ids["point/ada"].spheres[0].pose.position.y) == (1.5, 2.75)
    assert "truth/ada" not in ids


def test_cli_run(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert main(["run", "--env", "E1", "--robots", "3", "--steps", "6", "--seed", "2",
                 "--mcap", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    env = visloc.builtin_environment("E1")
    r = simulate(env, robots=3, steps=6, seed=2)  # the same run: the same boxes
    check_run(out, r.boxes, r.truth, r.visibility[1:], ["robot_00", "robot_01", "robot_02"],
              [k * 10**9 for k in range(7)], env)


WORKED = [  # docs/logs.md's worked example: names and times
    {"format": "visloc-log", "version": 1, "robots": 3, "distance_error": 0.01,
     "heading_error": 0.017453292519943295,
     "initial_boxes": [[[2.5, 3.5], [4.5, 5.5]], [[5.5, 6.5], [4.5, 5.5]],
                       [[2.5, 3.5], [2.0, 3.0]]],
     "env": "E1", "truth": [[3.0, 5.0], [6.0, 5.0], [3.0, 2.5]], "time": 0.0,
     "robot_names": ["ada", "bob", "cy"]},
    {"step": 1, "distance": [0.201, 0.199, 0.2], "heading": [1.5708, 3.1416, 0.0],
     "visibility": ["101", "011", "111"], "truth": [[3.0, 5.2], [5.8, 5.0], [3.2, 2.5]],
     "time": 0.5},
    {"step": 2, "distance": [0.2, 0.2005, 0.1998], "heading": [1.5705, 3.1412, 0.0003],
     "visibility": ["101", "011", "111"], "truth": [[3.0, 5.4], [5.6, 5.0], [3.4, 2.5]],
     "time": 1.0},
]


def test_cli_track_names_times_and_force(tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    log.write_text("".join(json.dumps(line) + "\n" for line in WORKED))
    out = tmp_path / "run.mcap"
    assert main(["track", str(log), "--mcap", str(out)]) == 0
    replay = visloc.logs.read_log(log)
    env = visloc.builtin_environment("E1")
    result = visloc.logs.track(replay, env)
    seen = replay.readings == 1
    check_run(out, result.boxes, replay.truth, seen, ["ada", "bob", "cy"],
              [0, 500_000_000, 1_000_000_000], env)
    # an existing output is kept without --force, replaced with it
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["track", str(log), "--mcap", str(out), "--no-visibility"]) == 2
    err = capsys.readouterr().err
    assert err == (f"visloc track: error: --mcap {out}: file exists; not overwriting it "
                   f"(use --force)\n")
    assert out.read_bytes() == before
    with pytest.raises(UserError, match="file exists"):
        write_mcap(out, result.boxes, env)
    assert out.read_bytes() == before
    assert main(["track", str(log), "--mcap", str(out), "--force", "--no-visibility"]) == 0
    assert out.read_bytes() != before
    assert main(["track", str(log), "--mcap", str(tmp_path / "run.bag")]) == 2
    assert "use one of .mcap" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["mcap", "mcap_protobuf", "foxglove_schemas_protobuf",
                                    "rosbags"])
def test_missing_package(tmp_path, capsys, monkeypatch, module):
    """Without an optional package: one line before the run, no file; without --mcap the
    command runs as before."""
    for name in list(sys.modules):
        if name == module or name.startswith(module + "."):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, module, None)  # `import module` raises ImportError
    out = tmp_path / "run.mcap"
    assert main(["run", "--env", "E1", "--robots", "2", "--steps", "2", "--mcap",
                 str(out)]) == 2
    dist = {"mcap_protobuf": "mcap-protobuf-support",
            "foxglove_schemas_protobuf": "foxglove-schemas-protobuf"}.get(module, module)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == ("visloc run: error: --mcap needs the optional packages mcap, "
                            "mcap-protobuf-support, foxglove-schemas-protobuf, rosbags "
                            f"(missing: {dist}): pip install 'visloc[ros]'\n")
    assert not out.exists()
    assert main(["run", "--env", "E1", "--robots", "2", "--steps", "2"]) == 0


def test_landmarks_in_the_map_and_lines_of_sight(tmp_path):
    """Landmarks: one gold cube per landmark (its box, its name) in the map update; a line
    of sight from a robot's box centre to the centre of each landmark it read "seen"."""
    env = visloc.builtin_environment("E1")
    boxes = np.array([[[[1.0, 2.0], [5.0, 6.0]], [[6.0, 7.0], [5.0, 5.5]]]] * 3)  # 3 steps
    marks = np.array([[[3.0, 3.5], [5.0, 5.25]], [[8.0, 8.0], [1.0, 1.0]]])
    readings = np.array([[[1, 0, 1, 0], [0, 1, 1, 1]],      # step 1: 0 sees L1, 1 sees L1, L2
                         [[1, 1, -1, -1], [1, 1, 0, 0]]])   # step 2: the robots' pair only
    path = write_mcap(tmp_path / "lm.mcap", boxes, env, readings=readings, names=["a", "b"],
                      landmarks=marks, landmark_names=["L1", "L2"])
    _, _, messages = read_back(path)
    (_, m), = messages[MAP_TOPIC]
    ids = {e.id: e for e in m.entities}
    for name, box in (("L1", marks[0]), ("L2", marks[1])):
        cube = ids[f"landmark/{name}"].cubes[0]
        assert (cube.pose.position.x, cube.pose.position.y) == tuple(box.mean(axis=1))
        assert (cube.size.x, cube.size.y) == tuple(box[:, 1] - box[:, 0])
        assert ids[f"landmark/{name}"].texts[0].text == name
    lines = [[(p.x, p.y) for p in {e.id: e for e in u.entities}["sight"].lines[0].points]
             for _, u in messages[SCENE_TOPIC]]
    assert lines[0] == []
    assert lines[1] == [(1.5, 5.5), (3.25, 5.125), (6.5, 5.25), (3.25, 5.125),
                        (6.5, 5.25), (8.0, 1.0)]
    assert lines[2] == [(1.5, 5.5), (6.5, 5.25)]
    with pytest.raises(ValueError, match=r"readings: expected shape \(2, 2, 4\)"):
        write_mcap(tmp_path / "bad.mcap", boxes, env, readings=readings[:, :, :3],
                   landmarks=marks)
