"""A visloc log as a rosbag2 bag and back (``visloc export-bag``, ``visloc track BAG``).

Per robot ``NAME`` (docs/ros.md):

- ``/NAME/odom``, ``nav_msgs/msg/Odometry``, one per step ``k = 0..K``: the odometry the log
  records, integrated in the frame ``odom`` from ``(0, 0)``:
  ``p_k = p_{k-1} + d_k (cos θ_k, sin θ_k)``, orientation the yaw ``θ_k``; the twist
  ``linear.x = d_k / Δt``;
- ``/NAME/imu``, ``sensor_msgs/msg/Imu``, one per step ``k = 1..K``: orientation the yaw
  ``θ_k`` (the compass);
- ``/NAME/detections``, ``vision_msgs/msg/Detection2DArray``, one per step ``k = 1..K`` with
  readings: one detection per robot seen (``results[0].hypothesis.class_id`` its name); an
  empty array when it sees none; no message when it has no reading (or, with
  ``detections="apriltag"``, ``apriltag_msgs/msg/AprilTagDetectionArray``: robot ``i``
  wears the tag ``i``, the topics file's ``tag``);
- ``/NAME/ground_truth``, ``geometry_msgs/msg/PoseStamped``, per step when the log has the
  truth.

The bag's ``topics.yaml`` (:func:`topics_document`) names the topics and carries what no
message holds: the initial boxes, the error bounds, the map, the sensor. Reading a bag
(:func:`read_bag`) gives back a :class:`~visloc.logs.format.Log`: steps at the odometry
stamps, ``d_k = |p_k - p_{k-1}|``, ``θ_k`` the Imu's yaw (else the odometry's), checked with
the log reader's own checks. ``vision_msgs`` and ``apriltag_msgs`` are registered from the ``.msg``
text in ``visloc/logs/msg``; definitions embedded in the bag win when present.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from visloc.errors import UserError
from visloc.logs.format import NO_READING, SEEN, Log

__all__ = ["write_bag", "read_bag", "is_bag", "topics_document", "typestore", "STORAGES",
           "DETECTION_TYPES"]

STORAGES = ("mcap", "sqlite3")
ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
DETECTIONS = "vision_msgs/msg/Detection2DArray"
APRILTAGS = "apriltag_msgs/msg/AprilTagDetectionArray"
#: ``export-bag --detections``: the message type of each kind of detections topic.
DETECTION_TYPES = {"vision_msgs": DETECTIONS, "apriltag": APRILTAGS}
TRUTH = "geometry_msgs/msg/PoseStamped"
_MSG_DIR = Path(__file__).parent / "msg"


def _packaged_types() -> dict:
    """The message types visloc keeps as ``.msg`` text (``logs/msg/PACKAGE/NAME.msg``)."""
    from rosbags.typesys import get_types_from_msg

    typs: dict = {}
    for p in sorted(_MSG_DIR.glob("*/*.msg")):
        typs.update(get_types_from_msg(p.read_text(encoding="utf-8"),
                                       f"{p.parent.name}/msg/{p.stem}"))
    return typs


def typestore(embedded: dict | None = None):
    """ROS 2 Humble's types, visloc's packaged ``.msg`` types, then ``embedded`` (the
    definitions a bag carries), each later one winning."""
    from rosbags.typesys import Stores, get_typestore

    typs = dict(get_typestore(Stores.ROS2_HUMBLE).fielddefs)
    typs.update(_packaged_types())
    typs.update(embedded or {})
    store = get_typestore(Stores.EMPTY)
    store.register(typs)
    return store


def is_bag(path: str | os.PathLike) -> bool:
    """A rosbag2: a directory with a ``metadata.yaml``, or a ``.mcap`` / ``.db3`` file
    beside one."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix in (".mcap", ".db3") and (p.parent / "metadata.yaml").is_file()


def _yaw_quaternion(theta: float) -> tuple[float, float]:
    """``(z, w)`` of the rotation by ``theta`` about z."""
    return math.sin(theta / 2.0), math.cos(theta / 2.0)


def _yaw(q: Any) -> float:
    """The yaw of a quaternion: ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec / 1e9


# ----------------------------------------------------------------------------- writing

def topics_document(log: Log, names: list[str], env: str | None,
                    apriltag: bool = False) -> dict:
    """The ``topics.yaml`` of a bag exported from ``log`` (docs/ros.md's schema); with
    ``apriltag`` robot ``i`` carries the tag id ``i``."""
    robots = []
    for i, name in enumerate(names):
        r: dict[str, Any] = {"name": name, "odometry": f"/{name}/odom",
                             "heading": f"/{name}/imu",
                             "detections": f"/{name}/detections"}
        if apriltag:
            r["tag"] = i
        if log.truth is not None:
            r["truth"] = f"/{name}/ground_truth"
        r["initial_box"] = log.initial_boxes[i].tolist()
        robots.append(r)
    doc: dict[str, Any] = {"robots": robots,
                           "bounds": {"distance_error": log.distance_error,
                                      "heading_error": log.heading_error}}
    if log.sensor is not None:
        doc["sensor"] = log.sensor.to_dict()
    if env is not None:
        doc["env"] = env
    meta = {k: v for k, v in log.metadata.items() if k != "robot_names"}
    if log.faults is not None:
        meta["faults"] = log.faults
    if meta:
        doc["metadata"] = meta
    return doc


def write_bag(path: str | os.PathLike, log: Log, *, storage: str = "mcap",
              env: str | None = None, force: bool = False,
              detections: str = "vision_msgs") -> Path:
    """Write ``log`` as the rosbag2 directory ``path`` (module docstring) with its
    ``topics.yaml``; atomically (a temporary directory renamed at the end). ``env``: the
    map as ``topics.yaml`` names it. An existing ``path`` is replaced only with ``force``
    and only if it is a bag. ``detections``: ``"vision_msgs"`` (``Detection2DArray``, the
    seen robot's name as ``class_id``) or ``"apriltag"`` (``AprilTagDetectionArray``, robot
    ``i`` wearing the tag ``i`` of family ``36h11``)."""
    import yaml
    from rosbags.rosbag2 import StoragePlugin, Writer

    from visloc.logs.format import readings_to_strings
    from visloc.logs.foxglove import robot_names

    out = Path(path)
    if out.exists() and not (force and is_bag(out) and out.is_dir()):
        raise UserError(f"--out {out}: exists; not overwriting it"
                        + (" (use --force)" if is_bag(out) else
                           " (it is not a bag, --force does not replace it)"))
    partial = [k for k in range(log.steps) for s in readings_to_strings(log.readings[k])
               if "." in s and s.count(".") < log.robots - 1]
    if partial:
        raise UserError(f"{log.path or 'log'}: line {partial[0] + 2}: visibility: a robot with "
                        "a '.' (no reading) among readings cannot be written as detections "
                        "(a Detection2DArray says seen or not seen of every robot)")
    if log.times is not None and log.times[0] < 0:
        raise UserError(f"{log.path or 'log'}: line 1: time: a bag's stamps are >= 0, "
                        f"got {log.times[0]!r}")
    n, steps = log.robots, log.steps
    names = robot_names(n, log.metadata.get("robot_names"))
    times = log.times if log.times is not None else np.arange(steps + 1, dtype=np.float64)
    store = typestore()
    T = store.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    tmp = stage / out.name  # the Writer makes it and names its storage file after it
    try:
        with Writer(tmp, version=9, storage_plugin=plugin) as w:
            _write_messages(w, store, T, log, names, times, detections == "apriltag")
        (tmp / "topics.yaml").write_text(
            "# visloc topics file (docs/ros.md): what track BAG reads\n"
            + yaml.safe_dump(topics_document(log, names, env, detections == "apriltag"),
                           sort_keys=False,
                             default_flow_style=None),
            encoding="utf-8")
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, old / "bag")
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out


def _write_messages(w: Any, store: Any, T: dict, log: Log, names: list[str],
                    times: np.ndarray, apriltag: bool = False) -> None:
    """Every message of the bag, in time order (see the module docstring)."""
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Point, Quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Pose, Vector3 = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Vector3"]
    PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
    Twist, TwistCov = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistWithCovariance"]
    zeros36, zeros9 = np.zeros(36), np.zeros(9)
    conns = {}
    det_type = APRILTAGS if apriltag else DETECTIONS
    for name in names:
        conns[name, "odom"] = w.add_connection(f"/{name}/odom", ODOMETRY, typestore=store)
        conns[name, "imu"] = w.add_connection(f"/{name}/imu", IMU, typestore=store)
        conns[name, "det"] = w.add_connection(f"/{name}/detections", det_type,
                                              typestore=store)
        if log.truth is not None:
            conns[name, "truth"] = w.add_connection(f"/{name}/ground_truth", TRUTH,
                                                    typestore=store)

    def header(t: float, frame: str):
        ns = _ns(t)
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    def pose(x: float, y: float, theta: float):
        z, qw = _yaw_quaternion(theta)
        return Pose(position=Point(x=x, y=y, z=0.0), orientation=Quat(x=0.0, y=0.0, z=z, w=qw))

    def put(key, t: float, msg, msgtype: str) -> None:
        w.write(conns[key], _ns(t), store.serialize_cdr(msg, msgtype))

    n = log.robots
    pos = np.zeros((n, 2))
    for k in range(log.steps + 1):
        t = float(times[k])
        for i, name in enumerate(names):
            d = float(log.distances[k - 1, i]) if k else 0.0
            th = float(log.headings[k - 1, i]) if k else 0.0
            if k:
                pos[i] += (d * math.cos(th), d * math.sin(th))
            speed = d / (t - float(times[k - 1])) if k else 0.0
            odom = T[ODOMETRY](
                header=header(t, "odom"), child_frame_id=f"{name}/base_link",
                pose=PoseCov(pose=pose(float(pos[i, 0]), float(pos[i, 1]), th),
                             covariance=zeros36),
                twist=TwistCov(twist=Twist(linear=Vector3(x=speed, y=0.0, z=0.0),
                                           angular=Vector3(x=0.0, y=0.0, z=0.0)),
                               covariance=zeros36))
            put((name, "odom"), t, odom, ODOMETRY)
            if k:
                z, qw = _yaw_quaternion(th)
                imu = T[IMU](header=header(t, f"{name}/imu"),
                             orientation=Quat(x=0.0, y=0.0, z=z, w=qw),
                             orientation_covariance=zeros9,
                             angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
                             angular_velocity_covariance=np.r_[-1.0, np.zeros(8)],
                             linear_acceleration=Vector3(x=0.0, y=0.0, z=0.0),
                             linear_acceleration_covariance=np.r_[-1.0, np.zeros(8)])
                put((name, "imu"), t, imu, IMU)
                row = log.readings[k - 1, i]
                others = np.arange(n) != i
                if (row[others] != NO_READING).any() or n == 1:
                    seen = [j for j in range(n) if j != i and row[j] == SEEN]
                    det = (_tags(T, header(t, f"{name}/camera"), seen) if apriltag else
                           _detections(T, header(t, f"{name}/camera"),
                                       [names[j] for j in seen]))
                    put((name, "det"), t, det, det_type)
            if log.truth is not None and np.isfinite(log.truth[k, i]).all():
                gt = T[TRUTH](header=header(t, "map"),
                              pose=pose(float(log.truth[k, i, 0]), float(log.truth[k, i, 1]),
                                        0.0))
                put((name, "truth"), t, gt, TRUTH)


def _detections(T: dict, header: Any, seen: list[str]) -> Any:
    """A ``Detection2DArray`` with one detection per name in ``seen`` (score 1)."""
    Hyp = T["vision_msgs/msg/ObjectHypothesis"]
    HypPose = T["vision_msgs/msg/ObjectHypothesisWithPose"]
    Pose = T["geometry_msgs/msg/Pose"]
    box = T["vision_msgs/msg/BoundingBox2D"](
        center=T["vision_msgs/msg/Pose2D"](position=T["vision_msgs/msg/Point2D"](x=0.0, y=0.0),
                                           theta=0.0), size_x=0.0, size_y=0.0)
    dets = [T["vision_msgs/msg/Detection2D"](
        header=header,
        results=[HypPose(hypothesis=Hyp(class_id=name, score=1.0),
                         pose=T["geometry_msgs/msg/PoseWithCovariance"](
                             pose=Pose(position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                       orientation=T["geometry_msgs/msg/Quaternion"](
                                           x=0.0, y=0.0, z=0.0, w=1.0)),
                             covariance=np.zeros(36)))],
        bbox=box, id=name) for name in seen]
    return T[DETECTIONS](header=header, detections=dets)


def _tags(T: dict, header: Any, ids: list[int]) -> Any:
    """An ``AprilTagDetectionArray`` with one detection of tag ``id`` per id in ``ids``."""
    P = T["apriltag_msgs/msg/Point"]
    dets = [T["apriltag_msgs/msg/AprilTagDetection"](
        family="36h11", id=int(i), hamming=0, goodness=0.0, decision_margin=0.0,
        centre=P(x=0.0, y=0.0), corners=[P(x=0.0, y=0.0) for _ in range(4)],
        homography=np.zeros(9)) for i in ids]
    return T[APRILTAGS](header=header, detections=dets)


# ----------------------------------------------------------------------------- reading

def _load_topics(path: Path) -> dict:
    import yaml

    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file (the topics file: docs/ros.md)") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f": line {mark.line + 1}" if mark is not None else ""
        raise UserError(f"{path}{where}: invalid YAML: {getattr(exc, 'problem', exc)}") \
            from None
    if not isinstance(doc, dict):
        raise UserError(f"{path}: expected a mapping with 'robots' (docs/ros.md)")
    return doc


def _bounds(value: Any, where: str, base: Path) -> tuple[Any, Any]:
    """``bounds``: inline ``{distance_error, heading_error}`` or a JSON file holding them."""
    if isinstance(value, str):
        import json

        p = base / value
        try:
            value = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise UserError(f"{where}: bounds: cannot read {p}: {exc}") from None
    if not isinstance(value, dict):
        raise UserError(f"{where}: bounds: expected {{distance_error: e, heading_error: h}} "
                        f"or a JSON file of them, got {value!r}")
    return value.get("distance_error"), value.get("heading_error")


def read_bag(bag: str | os.PathLike, topics: str | os.PathLike | None = None) -> Log:
    """The :class:`Log` a rosbag2 ``bag`` holds, as ``topics`` (default ``BAG/topics.yaml``)
    names its topics (module docstring). Errors: one line naming the bag and the topic."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg

    from visloc.logs.format import (
        _Bad,
        _parse_header,
        _parse_step,
        readings_to_strings,
    )
    from visloc.maps.builtins import BUILTIN_NAMES

    p = Path(bag)
    root = p if p.is_dir() else p.parent
    tpath = Path(topics) if topics is not None else root / "topics.yaml"
    doc = _load_topics(tpath)
    robots = doc.get("robots")
    if not isinstance(robots, list) or not robots:
        raise UserError(f"{tpath}: robots: expected a list of robots (name, odometry, ...)")
    names, specs = [], []
    for i, r in enumerate(robots):
        if not isinstance(r, dict) or not isinstance(r.get("name"), str):
            raise UserError(f"{tpath}: robots[{i}]: expected {{name: ..., odometry: ...}}")
        for key in r:
            if key not in ("name", "odometry", "heading", "detections", "truth",
                           "initial_box", "tag"):
                raise UserError(f"{tpath}: robots[{i}].{key}: unknown field")
        for key in ("odometry", "initial_box"):
            if key not in r:
                raise UserError(f"{tpath}: robots[{i}].{key}: missing")
        names.append(r["name"])
        specs.append(r)
    if len(set(names)) != len(names):
        raise UserError(f"{tpath}: robots: two robots are named the same")
    tags: dict[int, int] = {}
    for i, r in enumerate(specs):
        if "tag" in r:
            if type(r["tag"]) is not int or r["tag"] in tags:
                raise UserError(f"{tpath}: robots[{i}].tag: expected an AprilTag id (an "
                                f"integer, one per robot), got {r['tag']!r}")
            tags[r["tag"]] = i
    de, he = _bounds(doc.get("bounds"), str(tpath), tpath.parent)
    env = doc.get("env")
    if isinstance(env, str) and env.upper() not in BUILTIN_NAMES:
        env = str((tpath.parent / env).resolve())
    header: dict[str, Any] = {"format": "visloc-log", "version": 1, "robots": len(names),
                              "distance_error": de, "heading_error": he,
                              "initial_boxes": [r["initial_box"] for r in specs]}
    if env is not None:
        header["env"] = env
    if doc.get("sensor") is not None:
        header["sensor"] = doc["sensor"]
    meta = dict(doc.get("metadata") or {})
    if "faults" in meta:
        header["faults"] = meta.pop("faults")
    header.update({k: v for k, v in meta.items() if k not in header})
    header["robot_names"] = names
    try:
        hd = _parse_header(header)
    except _Bad as bad:
        raise UserError(f"{tpath}: {bad.field}: {bad.message}") from None

    def fail(topic: str, message: str) -> UserError:
        return UserError(f"{p}: {topic}: {message}")

    try:
        reader = Reader(root)
    except Exception as exc:  # rosbags' ReaderError and what its storage plugins raise
        raise UserError(f"{p}: cannot read the bag: {exc}") from None
    with reader:
        by_topic: dict[str, list] = {}
        embedded: dict = {}
        for c in reader.connections:
            by_topic.setdefault(c.topic, []).append(c)
            if c.msgdef.data and c.msgdef.format.name == "MSG":
                try:
                    embedded.update(get_types_from_msg(c.msgdef.data, c.msgtype))
                except Exception as exc:
                    raise fail(c.topic, f"bad embedded definition of {c.msgtype}: {exc}") \
                        from None
        store = typestore(embedded)

        def messages(topic: Any, expected: str | tuple[str, ...],
                     empty: bool = False) -> list[tuple[float, Any]]:
            """The messages of ``topic`` (of type ``expected``) with their header stamps;
            none only if ``empty``."""
            if not isinstance(topic, str) or topic not in by_topic:
                raise fail(str(topic), "no such topic in the bag")
            conns = by_topic[topic]
            allowed = (expected,) if isinstance(expected, str) else expected
            for c in conns:
                if c.msgtype not in allowed:
                    raise fail(topic, f"expected {' or '.join(allowed)}, got {c.msgtype}")
                if c.msgtype not in store.types:
                    raise fail(topic, f"type {c.msgtype} unknown (no definition in the bag)")
            out = []
            for c, _, raw in reader.messages(connections=conns):
                try:
                    msg = store.deserialize_cdr(raw, c.msgtype)
                except Exception as exc:
                    raise fail(topic, f"cannot decode a message: {exc}") from None
                out.append((_seconds(msg.header.stamp), msg))
            if not out and not empty:
                raise fail(topic, "no messages")
            stamps = [t for t, _ in out]
            if any(b <= a for a, b in zip(stamps, stamps[1:], strict=False)):
                k = next(k for k, (a, b) in enumerate(zip(stamps, stamps[1:], strict=False))
                         if b <= a)
                raise fail(topic, f"stamps not increasing (message {k + 2}: {stamps[k + 1]!r} "
                                  f"s after {stamps[k]!r} s)")
            return out

        odom = [messages(r["odometry"], ODOMETRY) for r in specs]
        times = [t for t, _ in odom[0]]
        for r, o in zip(specs, odom, strict=True):
            if [t for t, _ in o] != times:
                raise fail(r["odometry"], f"stamps differ from {specs[0]['odometry']}'s (visloc "
                                          "needs one odometry message per robot per step)")
        steps, n = len(times) - 1, len(names)

        def per_step(msgs: list[tuple[float, Any]], topic: str, first: int = 1) -> list:
            """The last message of each step ``k`` (stamp in ``(t_{k-1}, t_k]``), or None."""
            out: list = [None] * (steps + 1)
            lo = -math.inf
            j = 0
            for k in range(steps + 1):
                while j < len(msgs) and msgs[j][0] <= times[k]:
                    if msgs[j][0] > lo:
                        out[k] = msgs[j][1]
                    j += 1
                lo = times[k]
            if j < len(msgs):
                raise fail(topic, f"a message at {msgs[j][0]!r} s, after the last odometry "
                                  f"stamp {times[-1]!r} s")
            return out

        dist = np.zeros((steps, n))
        head = np.zeros((steps, n))
        reads = np.full((steps, n, n), NO_READING, dtype=np.int8)
        truth = None
        for i, r in enumerate(specs):
            xy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y]
                           for _, m in odom[i]])
            dist[:, i] = np.hypot(*(xy[1:] - xy[:-1]).T)
            if r.get("heading") is not None:
                imu = per_step(messages(r["heading"], IMU, steps == 0), r["heading"])
                for k in range(1, steps + 1):
                    if imu[k] is None:
                        raise fail(r["heading"], f"no message for step {k} (stamps in "
                                                 f"({times[k - 1]!r}, {times[k]!r}] s)")
                    head[k - 1, i] = _yaw(imu[k].orientation)
            else:
                head[:, i] = [_yaw(m.pose.pose.orientation) for _, m in odom[i][1:]]
            if r.get("detections") is not None:
                det = per_step(messages(r["detections"], (DETECTIONS, APRILTAGS), steps == 0),
                               r["detections"])
                for k in range(1, steps + 1):
                    if det[k] is None:
                        continue
                    reads[k - 1, i] = 0
                    if det[k].__msgtype__ == APRILTAGS:
                        for d in det[k].detections:
                            if d.id not in tags:
                                raise fail(r["detections"], f"step {k}: tag id {d.id} is no "
                                                            "robot's tag in the topics file")
                            reads[k - 1, i, tags[d.id]] = SEEN
                        continue
                    for d in det[k].detections:
                        for res in d.results:
                            who = res.hypothesis.class_id
                            if who not in names:
                                raise fail(r["detections"], f"step {k}: class_id {who!r} is "
                                                            "not a robot of the topics file")
                            reads[k - 1, i, names.index(who)] = SEEN
        have_truth = [r.get("truth") is not None for r in specs]
        if any(have_truth):
            if not all(have_truth):
                raise UserError(f"{tpath}: truth: give it for every robot or for none")
            truth = np.full((steps + 1, n, 2), np.nan)
            for i, r in enumerate(specs):
                gt = per_step(messages(r["truth"], TRUTH), r["truth"])
                for k in range(steps + 1):
                    if gt[k] is not None:
                        truth[k, i] = (gt[k].pose.position.x, gt[k].pose.position.y)
                    elif k:
                        raise fail(r["truth"], f"no message for step {k}")
    for k in range(steps):
        np.fill_diagonal(reads[k], SEEN)
    # the log reader's own checks, step by step (naming the step)
    if truth is not None and np.isfinite(truth[0]).all():
        header["truth"] = truth[0].tolist()
    header["time"] = times[0]
    try:
        hd = _parse_header(header)
    except _Bad as bad:
        raise UserError(f"{p}: step 0: {bad.field}: {bad.message}") from None
    for k in range(1, steps + 1):
        step: dict[str, Any] = {"step": k, "distance": dist[k - 1].tolist(),
                                "heading": head[k - 1].tolist(),
                                "visibility": readings_to_strings(reads[k - 1]),
                                "time": times[k]}
        if truth is not None:
            step["truth"] = truth[k].tolist()
        try:
            _parse_step(step, k, hd, times[k - 1], None if k == 1 else truth is not None)
        except _Bad as bad:
            raise UserError(f"{p}: step {k}: {bad.field}: {bad.message}") from None
    meta = dict(hd.metadata)
    return Log(distance_error=hd.distance_error, heading_error=hd.heading_error,
               initial_boxes=hd.initial_boxes, distances=dist, headings=head, readings=reads,
               truth=truth, times=np.array(times), env=hd.env, metadata=meta,
               faults=hd.faults, path=p, sensor=hd.sensor)
