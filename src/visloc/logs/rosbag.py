"""A visloc log as a rosbag2 bag and back (``visloc export-bag``, ``visloc track BAG``).

Per robot ``NAME`` (docs/ros.md):

- ``/NAME/odom``, ``nav_msgs/msg/Odometry``, one per step ``k = 0..K``: the odometry the log
  records, integrated in the frame ``odom`` from ``(0, 0)``:
  ``p_k = p_{k-1} + d_k (cos θ_k, sin θ_k)``, orientation the yaw ``θ_k``; the twist
  ``linear.x = d_k / Δt``;
- ``/NAME/imu``, ``sensor_msgs/msg/Imu``, one per step ``k = 1..K``: orientation the yaw
  ``θ_k`` (the compass);
- ``/NAME/detections``, one per step ``k = 1..K`` with readings, listing the subjects seen
  (robots and landmarks): ``vision_msgs/msg/Detection2DArray`` or ``Detection3DArray``
  (``results[0].hypothesis.class_id`` the subject's name) or
  ``apriltag_msgs/msg/AprilTagDetectionArray`` (robot ``i`` wears the tag ``i``, landmark
  ``l`` the tag ``n + l``: the topics file's ``tag``); no message when the robot has no
  reading. A subject not listed is "not seen", or "no reading" for a robot whose topics
  entry says ``undetected: no_reading``;
- ``/NAME/ground_truth``, ``geometry_msgs/msg/PoseStamped``, per step when the log has the
  truth.

The bag's ``topics.yaml`` (:func:`topics_document`, read by :func:`read_topics`) names the
topics and carries what no message holds: the initial boxes, the landmarks, the error
bounds, the map, the sensor. Reading a bag (:func:`read_bag`) gives back a
:class:`~visloc.logs.format.Log`: steps at the odometry stamps, ``d_k = |p_k - p_{k-1}|``,
``θ_k`` the Imu's yaw (else the odometry's), checked with the log reader's own checks.
``vision_msgs`` and ``apriltag_msgs`` are registered from the ``.msg`` text in
``visloc/logs/msg``; definitions embedded in the bag win when present.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from visloc.errors import UserError
from visloc.logs.format import NO_READING, NOT_SEEN, SEEN, Log

__all__ = ["write_bag", "read_bag", "read_topics", "Topics", "is_bag", "topics_document",
           "typestore", "undetected_modes", "landmark_box", "STORAGES", "DETECTION_TYPES",
           "BOUND_KEYS", "UNDETECTED"]

STORAGES = ("mcap", "sqlite3")
ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
DETECTIONS = "vision_msgs/msg/Detection2DArray"
DETECTIONS_3D = "vision_msgs/msg/Detection3DArray"
APRILTAGS = "apriltag_msgs/msg/AprilTagDetectionArray"
#: ``export-bag --detections``: the message type of each kind of detections topic.
DETECTION_TYPES = {"vision_msgs": DETECTIONS, "detection3d": DETECTIONS_3D,
                   "apriltag": APRILTAGS}
TRUTH = "geometry_msgs/msg/PoseStamped"
#: The keys of ``bounds`` (inline, or at the top level of a bounds JSON file): the log
#: header's error bounds; the first two are required.
BOUND_KEYS = ("distance_error", "heading_error", "distance_absolute_error",
              "displacement_error")
#: What a subject a detections message does not list is: ``undetected`` of a robot.
UNDETECTED = ("not_seen", "no_reading")
TOPICS_FIELDS = ("robots", "landmarks", "bounds", "env", "sensor", "metadata", "undetected")
ROBOT_FIELDS = ("name", "odometry", "heading", "detections", "truth", "initial_box", "tag",
                "undetected")
LANDMARK_FIELDS = ("name", "x", "y", "half_width", "box", "tag")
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


def _landmarks_of(log: Log) -> tuple[np.ndarray, list[str]]:
    """The log's landmark boxes ``(m, 2, 2)`` and names."""
    return log.landmarks, list(log.landmark_names)


# ----------------------------------------------------------------------------- writing

def undetected_modes(log: Log) -> list[str]:
    """Per robot, what the subjects its detections do not list are (:data:`UNDETECTED`):
    ``"no_reading"`` if one of its robot steps has both readings and ``"."``, else
    ``"not_seen"``. A robot with both a ``"0"`` and such a partial row is refused (a
    detections message lists the subjects detected, nothing else): one line naming the
    log line."""
    from visloc.logs.format import readings_to_strings

    r = log.readings
    n = log.robots
    modes = []
    for i in range(n):
        others = np.delete(r[:, i, :], i, axis=1)  # (K, n + m - 1)
        none = others == NO_READING
        partial = np.flatnonzero(none.any(axis=1) & ~none.all(axis=1))
        zeros = np.flatnonzero((others == NOT_SEEN).any(axis=1))
        if len(partial) and len(zeros):
            both = np.intersect1d(partial, zeros)
            k = int(both[0]) if len(both) else int(partial[0])
            also = "" if len(both) else f"; 'not seen' at line {int(zeros[0]) + 2}"
            row = readings_to_strings(r[k])[i]
            raise UserError(
                f"{log.path or 'log'}: line {k + 2}: visibility[{i}]: {row!r}: "
                "a detections message lists the subjects detected, so the subjects a robot "
                "does not detect are all 'not seen' or all 'no reading' (the topics file's "
                f"undetected), not both{also} (docs/ros.md)")
        modes.append("no_reading" if len(partial) else "not_seen")
    return modes


def topics_document(log: Log, names: list[str], env: str | None,
                    apriltag: bool = False, undetected: list[str] | None = None) -> dict:
    """The ``topics.yaml`` of a bag exported from ``log`` (docs/ros.md's schema): with
    ``apriltag`` robot ``i`` carries the tag id ``i`` and landmark ``l`` the id ``n + l``;
    ``undetected`` per robot (:func:`undetected_modes`), written when ``"no_reading"``."""
    n = log.robots
    robots = []
    for i, name in enumerate(names):
        r: dict[str, Any] = {"name": name, "odometry": f"/{name}/odom",
                             "heading": f"/{name}/imu",
                             "detections": f"/{name}/detections"}
        if apriltag:
            r["tag"] = i
        if undetected is not None and undetected[i] != "not_seen":
            r["undetected"] = undetected[i]
        if log.truth is not None:
            r["truth"] = f"/{name}/ground_truth"
        r["initial_box"] = log.initial_boxes[i].tolist()
        robots.append(r)
    doc: dict[str, Any] = {"robots": robots}
    boxes, lnames = _landmarks_of(log)
    if len(boxes):
        doc["landmarks"] = [{"name": lnames[l], "box": boxes[l].tolist(),
                             **({"tag": n + l} if apriltag else {})}
                            for l in range(len(boxes))]
    bounds: dict[str, Any] = {"distance_error": log.distance_error,
                              "heading_error": log.heading_error}
    if log.distance_absolute_error:
        bounds["distance_absolute_error"] = log.distance_absolute_error
    if log.displacement_error:
        bounds["displacement_error"] = log.displacement_error
    doc["bounds"] = bounds
    if log.sensor is not None:
        doc["sensor"] = log.sensor.to_dict()
    if env is not None:
        doc["env"] = env
    from visloc.logs.format import HEADER_FIELDS

    # a version 1 log's metadata named as a version 2 field cannot be metadata again
    meta = {k: v for k, v in log.metadata.items()
            if k != "robot_names" and k not in HEADER_FIELDS}
    if log.faults is not None:
        meta["faults"] = log.faults
    if log.emulated:
        meta["emulated"] = list(log.emulated)
    if meta:
        doc["metadata"] = meta
    return doc


def write_bag(path: str | os.PathLike, log: Log, *, storage: str = "mcap",
              env: str | None = None, force: bool = False,
              detections: str = "vision_msgs") -> Path:
    """Write ``log`` as the rosbag2 directory ``path`` (module docstring) with its
    ``topics.yaml``; atomically (a temporary directory renamed at the end). ``env``: the
    map as ``topics.yaml`` names it. An existing ``path`` is replaced only with ``force``
    and only if it is a bag. ``detections`` (:data:`DETECTION_TYPES`): ``"vision_msgs"``
    (``Detection2DArray``) or ``"detection3d"`` (``Detection3DArray``), the seen subject's
    name as ``class_id``; or ``"apriltag"`` (``AprilTagDetectionArray``, robot ``i``
    wearing the tag ``i``, landmark ``l`` the tag ``n + l``, family ``36h11``)."""
    import yaml
    from rosbags.rosbag2 import StoragePlugin, Writer

    from visloc.logs.foxglove import robot_names

    if detections not in DETECTION_TYPES:
        raise ValueError(f"detections: expected one of {', '.join(DETECTION_TYPES)}, "
                         f"got {detections!r}")
    out = Path(path)
    if out.exists() and not (force and is_bag(out) and out.is_dir()):
        raise UserError(f"--out {out}: exists; not overwriting it"
                        + (" (use --force)" if is_bag(out) else
                           " (it is not a bag, --force does not replace it)"))
    where = log.path or "log"
    if log.headings.ndim == 3:
        spread = (log.headings[:, :, 0] != log.headings[:, :, 1]).any(axis=1)
        if spread.any():
            k = int(np.argmax(spread))
            raise UserError(f"{where}: line {k + 2}: heading: an interval heading cannot be "
                            "written as a bag's compass (one Imu orientation per step)")
    for key, arr in (("bearing", log.bearings), ("range", log.ranges)):
        if arr is not None and np.isfinite(arr).any():
            k = int(np.flatnonzero(np.isfinite(arr).any(axis=(1, 2, 3)))[0])
            raise UserError(f"{where}: line {k + 2}: {key}: a bag's detections carry no "
                            f"measured {key} (visloc reads who is seen only; docs/ros.md)")
    undetected = undetected_modes(log)
    if log.times is not None and log.times[0] < 0:
        raise UserError(f"{log.path or 'log'}: line 1: time: a bag's stamps are >= 0, "
                        f"got {log.times[0]!r}")
    n, steps = log.robots, log.steps
    names = robot_names(n, log.names or log.metadata.get("robot_names"))
    _, lnames = _landmarks_of(log)
    clash = sorted(set(names) & set(lnames))
    if clash:
        raise UserError(f"{log.path or 'log'}: line 1: landmarks: the name {clash[0]!r} is "
                        "also a robot's in the bag (a detection's class_id names one subject)")
    times = log.times if log.times is not None else np.arange(steps + 1, dtype=np.float64)
    store = typestore()
    T = store.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    tmp = stage / out.name  # the Writer makes it and names its storage file after it
    try:
        with Writer(tmp, version=9, storage_plugin=plugin) as w:
            _write_messages(w, store, T, log, names + lnames, times, detections)
        (tmp / "topics.yaml").write_text(
            "# visloc topics file (docs/ros.md): what track BAG reads\n"
            + yaml.safe_dump(topics_document(log, names, env, detections == "apriltag",
                                             undetected),
                             sort_keys=False, default_flow_style=None),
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


def _write_messages(w: Any, store: Any, T: dict, log: Log, subjects: list[str],
                    times: np.ndarray, detections: str) -> None:
    """Every message of the bag, in time order (see the module docstring); ``subjects``:
    the robots' names then the landmarks'."""
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Point, Quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Pose, Vector3 = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Vector3"]
    PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
    Twist, TwistCov = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistWithCovariance"]
    zeros36, zeros9 = np.zeros(36), np.zeros(9)
    n = log.robots
    names = subjects[:n]
    conns = {}
    det_type = DETECTION_TYPES[detections]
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

    pos = np.zeros((n, 2))
    width = log.readings.shape[2]
    headings = log.headings[:, :, 0] if log.headings.ndim == 3 else log.headings  # [θ~, θ~]
    for k in range(log.steps + 1):
        t = float(times[k])
        for i, name in enumerate(names):
            d = float(log.distances[k - 1, i]) if k else 0.0
            th = float(headings[k - 1, i]) if k else 0.0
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
                others = np.arange(width) != i
                if (row[others] != NO_READING).any() or width == 1:
                    seen = [j for j in range(width) if j != i and row[j] == SEEN]
                    cam = header(t, f"{name}/camera")
                    det = (_tags(T, cam, seen) if detections == "apriltag" else
                           _detections(T, cam, [subjects[j] for j in seen], det_type))
                    put((name, "det"), t, det, det_type)
            if log.truth is not None and np.isfinite(log.truth[k, i]).all():
                gt = T[TRUTH](header=header(t, "map"),
                              pose=pose(float(log.truth[k, i, 0]), float(log.truth[k, i, 1]),
                                        0.0))
                put((name, "truth"), t, gt, TRUTH)


def _detections(T: dict, header: Any, seen: list[str], msgtype: str = DETECTIONS) -> Any:
    """A ``Detection2DArray`` (or ``Detection3DArray``) with one detection per name in
    ``seen`` (score 1; the box and the pose are zero: the message says who is seen)."""
    Hyp = T["vision_msgs/msg/ObjectHypothesis"]
    HypPose = T["vision_msgs/msg/ObjectHypothesisWithPose"]
    Pose = T["geometry_msgs/msg/Pose"]
    Point = T["geometry_msgs/msg/Point"]
    Quat = T["geometry_msgs/msg/Quaternion"]

    def identity():
        return Pose(position=Point(x=0.0, y=0.0, z=0.0), orientation=Quat(x=0.0, y=0.0,
                                                                          z=0.0, w=1.0))

    if msgtype == DETECTIONS_3D:
        Det = T["vision_msgs/msg/Detection3D"]
        box = T["vision_msgs/msg/BoundingBox3D"](
            center=identity(), size=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
    else:
        Det = T["vision_msgs/msg/Detection2D"]
        box = T["vision_msgs/msg/BoundingBox2D"](
            center=T["vision_msgs/msg/Pose2D"](
                position=T["vision_msgs/msg/Point2D"](x=0.0, y=0.0), theta=0.0),
            size_x=0.0, size_y=0.0)
    dets = [Det(header=header,
                results=[HypPose(hypothesis=Hyp(class_id=name, score=1.0),
                                 pose=T["geometry_msgs/msg/PoseWithCovariance"](
                                     pose=identity(), covariance=np.zeros(36)))],
                bbox=box, id=name) for name in seen]
    return T[msgtype](header=header, detections=dets)


def _tags(T: dict, header: Any, ids: list[int]) -> Any:
    """An ``AprilTagDetectionArray`` with one detection of tag ``id`` per id in ``ids``."""
    P = T["apriltag_msgs/msg/Point"]
    dets = [T["apriltag_msgs/msg/AprilTagDetection"](
        family="36h11", id=int(i), hamming=0, goodness=0.0, decision_margin=0.0,
        centre=P(x=0.0, y=0.0), corners=[P(x=0.0, y=0.0) for _ in range(4)],
        homography=np.zeros(9)) for i in ids]
    return T[APRILTAGS](header=header, detections=dets)


# ----------------------------------------------------------------------------- the topics file

def _load_yaml(path: Path) -> Any:
    import yaml

    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file (the topics file: docs/ros.md)") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f": line {mark.line + 1}" if mark is not None else ""
        raise UserError(f"{path}{where}: invalid YAML: {getattr(exc, 'problem', exc)}") \
            from None


def _bounds(value: Any, where: str, base: Path) -> tuple[dict, str]:
    """``bounds``: inline ``{distance_error, heading_error[, distance_absolute_error,
    displacement_error]}`` (no other key), or the name of a JSON file (relative to the topics
    file) holding them at its top level or in its ``"bounds"`` object (the file of ``visloc
    calibrate --out``); other keys there are ignored. Returns the bounds
    and how to name their fields in errors (``"bounds."`` or ``"bounds: FILE: "``)."""
    if isinstance(value, str):
        import json

        p = base / value
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise UserError(f"{where}: bounds: {p}: no such file") from None
        except OSError as exc:
            raise UserError(f"{where}: bounds: {p}: cannot read: {exc.strerror or exc}") \
                from None
        except ValueError as exc:
            raise UserError(f"{where}: bounds: {p}: invalid JSON: {exc}") from None
        if not isinstance(doc, dict):
            raise UserError(f"{where}: bounds: {p}: expected a JSON object with "
                            f"{', '.join(BOUND_KEYS)}")
        if isinstance(doc.get("bounds"), dict):  # what visloc calibrate writes
            doc = doc["bounds"]
        prefix = f"bounds: {p}: "
        found = {k: doc[k] for k in BOUND_KEYS if k in doc}
    elif isinstance(value, dict):
        prefix = "bounds."
        for key in value:
            if key not in BOUND_KEYS:
                raise UserError(f"{where}: bounds.{key}: unknown field (bounds are "
                                f"{', '.join(BOUND_KEYS)})")
        found = dict(value)
    else:
        raise UserError(f"{where}: bounds: expected {{distance_error: e, heading_error: h}} "
                        f"or the name of a JSON file of them, got {value!r}")
    for key in BOUND_KEYS[:2]:
        if key not in found:
            raise UserError(f"{where}: {prefix}{key}: missing")
    return found, prefix


def landmark_box(x: float, y: float, half_width: float) -> list[list[float]]:
    """The box ``[x - w, x + w] x [y - w, y + w]`` rounded outward: each float bound moved
    one ulp out only when the float difference or sum is not exact."""
    out = []
    for c in (x, y):
        lo, hi = c - half_width, c + half_width
        if Fraction(lo) > Fraction(c) - Fraction(half_width):
            lo = math.nextafter(lo, -math.inf)
        if Fraction(hi) < Fraction(c) + Fraction(half_width):
            hi = math.nextafter(hi, math.inf)
        out.append([lo, hi])
    return out


@dataclass
class Topics:
    """A parsed topics file (docs/ros.md): the robots' entries, the subjects' names (robots
    then landmarks), the AprilTag ids (id -> subject index), each robot's ``undetected``,
    and the visloc log header they give (without step 0's time and truth)."""

    path: Path
    robots: list[dict]
    names: list[str]
    landmark_names: list[str]
    tags: dict[int, int]
    undetected: list[str]
    header: dict

    @property
    def subjects(self) -> list[str]:
        return self.names + self.landmark_names


def _fail(where: str, message: str) -> UserError:
    return UserError(f"{where}: {message}")


def _name(v: Any, where: str, taken: list[str]) -> str:
    if not isinstance(v, str) or not v:
        raise _fail(where, f"expected a name (a non-empty string), got {v!r}")
    if v in taken:
        raise _fail(where, f"{v!r}: two subjects (robots and landmarks) are named the same")
    return v


def _tag(v: Any, where: str, tags: dict[int, int], subject: int) -> None:
    if type(v) is not int or v < 0 or v in tags:
        raise _fail(where, f"expected an AprilTag id (an integer >= 0, one per subject), "
                           f"got {v!r}")
    tags[v] = subject


def _undetected(v: Any, where: str) -> str:
    if v not in UNDETECTED:
        raise _fail(where, f"expected {' or '.join(UNDETECTED)}, got {v!r}")
    return v


def _landmark_entry(row: Any, where: str, n: int, l: int, taken: list[str],
                    tags: dict[int, int]) -> dict:
    """A ``landmarks`` row: ``{name, x, y, half_width[, tag]}`` or ``{name, box[, tag]}``;
    the log header's ``{"name", "box"}``."""
    from visloc.logs.format import _Bad, _number

    if not isinstance(row, dict):
        raise _fail(where, "expected {name: L1, x: 1.0, y: 2.0, half_width: 0.01} or "
                           f"{{name: L1, box: [[x_lo, x_hi], [y_lo, y_hi]]}}, got {row!r}")
    for key in row:
        if key not in LANDMARK_FIELDS:
            raise _fail(f"{where}.{key}", f"unknown field (a landmark has "
                                          f"{', '.join(LANDMARK_FIELDS)})")
    if "name" not in row:
        raise _fail(f"{where}.name", "missing")
    name = _name(row["name"], f"{where}.name", taken)
    if "tag" in row:
        _tag(row["tag"], f"{where}.tag", tags, n + l)
    if "box" in row:
        extra = [k for k in ("x", "y", "half_width") if k in row]
        if extra:
            raise _fail(f"{where}.{extra[0]}", "give box or x, y, half_width, not both")
        return {"name": name, "box": row["box"]}  # checked by the log reader
    vals = []
    for key in ("x", "y", "half_width"):
        if key not in row:
            raise _fail(f"{where}.{key}", "missing (or give box: [[x_lo, x_hi], [y_lo, y_hi]])")
        try:
            vals.append(_number(row[key], key))
        except _Bad as bad:
            raise _fail(f"{where}.{key}", bad.message) from None
    if vals[2] < 0:
        raise _fail(f"{where}.half_width", f"expected a half-width >= 0 (m), got {vals[2]!r}")
    return {"name": name, "box": landmark_box(*vals)}


def read_topics(path: str | os.PathLike) -> Topics:
    """Parse and check a topics file (docs/ros.md); errors: one line naming the file and the
    field (``robots[1].tag``, ``landmarks[0].x``, ``bounds.heading_error``, ...)."""
    from visloc.logs.format import HEADER_FIELDS, HEADER_FIELDS_V2, _Bad, _parse_header
    from visloc.maps.builtins import BUILTIN_NAMES

    tpath = Path(path)
    doc = _load_yaml(tpath)
    where = str(tpath)
    if not isinstance(doc, dict):
        raise _fail(where, "expected a mapping with 'robots' (docs/ros.md)")
    for key in doc:
        if key not in TOPICS_FIELDS:
            raise _fail(f"{where}: {key}", f"unknown field (a topics file has "
                                           f"{', '.join(TOPICS_FIELDS)})")
    robots = doc.get("robots")
    if not isinstance(robots, list) or not robots:
        raise _fail(f"{where}: robots", "expected a list of robots (name, odometry, ...)")
    default = (_undetected(doc["undetected"], f"{where}: undetected")
               if "undetected" in doc else "not_seen")
    names: list[str] = []
    tags: dict[int, int] = {}
    undetected: list[str] = []
    for i, r in enumerate(robots):
        at = f"{where}: robots[{i}]"
        if not isinstance(r, dict):
            raise _fail(at, "expected {name: ..., odometry: ..., initial_box: ...}")
        for key in r:
            if key not in ROBOT_FIELDS:
                raise _fail(f"{at}.{key}", "unknown field")
        for key in ("name", "odometry", "initial_box"):
            if key not in r:
                raise _fail(f"{at}.{key}", "missing")
        names.append(_name(r["name"], f"{at}.name", names))
        for key in ("odometry", "heading", "detections", "truth"):
            if key in r and r[key] is not None and not (isinstance(r[key], str) and r[key]):
                raise _fail(f"{at}.{key}", f"expected a topic name, got {r[key]!r}")
        if "tag" in r:
            _tag(r["tag"], f"{at}.tag", tags, i)
        undetected.append(_undetected(r["undetected"], f"{at}.undetected")
                          if "undetected" in r else default)
    n = len(names)
    rows = doc.get("landmarks")
    if rows is None:
        rows = []
    if not isinstance(rows, list):
        raise _fail(f"{where}: landmarks", f"expected a list of landmarks ({{name: L1, x: 1.0, "
                                           f"y: 2.0, half_width: 0.01}}), got {rows!r}")
    taken = list(names)
    landmarks = []
    for l, row in enumerate(rows):
        landmarks.append(_landmark_entry(row, f"{where}: landmarks[{l}]", n, l, taken, tags))
        taken.append(landmarks[-1]["name"])
    if "bounds" not in doc:
        raise _fail(f"{where}: bounds", "missing (distance_error, heading_error: docs/ros.md)")
    bounds, prefix = _bounds(doc["bounds"], where, tpath.parent)
    env = doc.get("env")
    if isinstance(env, str) and env.upper() not in BUILTIN_NAMES:
        env = str((tpath.parent / env).resolve())
    header: dict[str, Any] = {"format": "visloc-log", "version": 1, "robots": n,
                              **bounds, "initial_boxes": [r["initial_box"] for r in robots]}
    if landmarks:
        header["landmarks"] = landmarks
    if env is not None:
        header["env"] = env
    if doc.get("sensor") is not None:
        header["sensor"] = doc["sensor"]
    meta = doc.get("metadata") or {}
    if not isinstance(meta, dict):
        raise _fail(f"{where}: metadata", f"expected a mapping, got {meta!r}")
    meta = dict(meta)
    for key in ("faults", "emulated"):
        if key in meta:
            header[key] = meta.pop(key)
    for key in meta:
        if key in HEADER_FIELDS:
            raise _fail(f"{where}: metadata.{key}", "a log header field, not free metadata "
                                                    "(the topics file gives it: docs/ros.md)")
    header.update(meta)
    header["robot_names"] = names
    if any(key in header for key in HEADER_FIELDS_V2):  # version 1 when it is enough
        header["version"] = 2
        header["names"] = names
    try:
        _parse_header(header)
    except _Bad as bad:
        field = bad.field or ""
        if field in BOUND_KEYS:
            field = prefix + field
        raise _fail(where, f"{field}: {bad.message}" if field else bad.message) from None
    return Topics(tpath, list(robots), names, [lm["name"] for lm in landmarks], tags,
                  undetected, header)


# ----------------------------------------------------------------------------- reading

def _class_id(result: Any) -> str | None:
    """The subject a ``vision_msgs/ObjectHypothesisWithPose`` names: ``hypothesis.class_id``
    (vision_msgs 3 and later), or ``id`` (vision_msgs 2, ROS 2 Foxy, when the bag embeds that
    definition); None if it has neither."""
    hyp = getattr(result, "hypothesis", None)
    who = getattr(hyp, "class_id", None) if hyp is not None else getattr(result, "id", None)
    return who if isinstance(who, str) else None


def read_bag(bag: str | os.PathLike, topics: str | os.PathLike | None = None) -> Log:
    """The :class:`Log` a rosbag2 ``bag`` holds, as ``topics`` (default ``BAG/topics.yaml``)
    names its topics (module docstring). Errors: one line naming the bag and the topic."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg

    from visloc.logs.format import _Bad, _parse_header, _parse_step, readings_to_strings

    p = Path(bag)
    root = p if p.is_dir() else p.parent
    tp = read_topics(Path(topics) if topics is not None else root / "topics.yaml")
    specs, names, subjects, tags = tp.robots, tp.names, tp.subjects, tp.tags
    header = dict(tp.header)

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
        steps, n, width = len(times) - 1, len(names), len(subjects)

        def per_step(msgs: list[tuple[float, Any]], topic: str) -> list:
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
        reads = np.full((steps, n, width), NO_READING, dtype=np.int8)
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
                topic = r["detections"]
                det = per_step(messages(topic, (DETECTIONS, DETECTIONS_3D, APRILTAGS),
                                        steps == 0), topic)
                undetected = NOT_SEEN if tp.undetected[i] == "not_seen" else NO_READING
                for k in range(1, steps + 1):
                    if det[k] is None:
                        continue
                    reads[k - 1, i] = undetected
                    if det[k].__msgtype__ == APRILTAGS:
                        for d in det[k].detections:
                            if d.id not in tags:
                                raise fail(topic, f"step {k}: tag id {d.id} is no robot's or "
                                                  "landmark's tag in the topics file")
                            reads[k - 1, i, tags[d.id]] = SEEN
                        continue
                    for d in det[k].detections:
                        for res in d.results:
                            who = _class_id(res)
                            if who is None:
                                raise fail(topic, f"step {k}: a result with neither "
                                                  "hypothesis.class_id nor id (not a "
                                                  "vision_msgs ObjectHypothesisWithPose)")
                            if who not in subjects:
                                raise fail(topic, f"step {k}: class_id {who!r} is not a robot "
                                                  "or landmark of the topics file")
                            reads[k - 1, i, subjects.index(who)] = SEEN
        have_truth = [r.get("truth") is not None for r in specs]
        if any(have_truth):
            if not all(have_truth):
                raise UserError(f"{tp.path}: truth: give it for every robot or for none")
            truth = np.full((steps + 1, n, 2), np.nan)
            for i, r in enumerate(specs):
                gt = per_step(messages(r["truth"], TRUTH), r["truth"])
                for k in range(steps + 1):
                    if gt[k] is not None:
                        truth[k, i] = (gt[k].pose.position.x, gt[k].pose.position.y)
                    elif k:
                        raise fail(r["truth"], f"no message for step {k}")
    for i in range(n):
        reads[:, i, i] = SEEN
    # the log reader's own checks, step by step (naming the step)
    if truth is not None and np.isfinite(truth[0]).all():
        header["truth"] = truth[0].tolist()
    header["time"] = times[0]
    try:
        hd = _parse_header(header)
    except _Bad as bad:
        raise UserError(f"{p}: step 0: {bad.field}: {bad.message}") from None
    for k in range(1, steps + 1):
        rows = readings_to_strings(reads[k - 1])
        step: dict[str, Any] = {"step": k, "distance": dist[k - 1].tolist(),
                                "heading": head[k - 1].tolist(), "visibility": rows,
                                "time": times[k]}
        if truth is not None:
            step["truth"] = truth[k].tolist()
        try:
            _parse_step(step, k, hd, times[k - 1], None if k == 1 else truth is not None)
        except _Bad as bad:
            raise UserError(f"{p}: step {k}: {bad.field}: {bad.message}") from None
    return Log(distance_error=hd.distance_error, heading_error=hd.heading_error,
               initial_boxes=hd.initial_boxes, distances=dist, headings=head, readings=reads,
               truth=truth, times=np.array(times), env=hd.env, metadata=dict(hd.metadata),
               faults=hd.faults, path=p, sensor=hd.sensor, landmarks=hd.landmarks,
               landmark_names=hd.landmark_names, names=hd.names, emulated=hd.emulated,
               distance_absolute_error=hd.distance_absolute_error,
               displacement_error=hd.displacement_error, version=hd.version)
