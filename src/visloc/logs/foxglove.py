"""A run as an MCAP file that Foxglove opens with no set-up (``visloc run/track --mcap``).

Topics (docs/ros.md):

- ``/visloc/map``: one ``foxglove.SceneUpdate`` at the first step: the region's border and
  the edges of the true obstacles, as line lists, and each landmark's box as a flat gold
  cube labelled with its name (``landmark/NAME``);
- ``/visloc/scene``: one ``foxglove.SceneUpdate`` per step ``k = 0..K``: each robot's box
  ``[x] x [y]`` as a flat cube (centre, size = widths) with its name as a label, the truth
  (small green spheres) when known, the point estimates (orange spheres) when given, and the
  lines of sight of the step (a segment between the box centres of every pair of which at
  least one robot read "seen", and from a robot to each landmark it read "seen");
- ``/<robot>/pose``: one ``geometry_msgs/msg/PoseWithCovarianceStamped`` (ROS 2, CDR) per
  robot and step: position = box centre ``c`` (or the point estimate ``p``), identity
  orientation, covariance = the second moments about that position of the *uniform*
  distribution over the box: ``var_x = w_x^2 / 12 + (c_x - p_x)^2``, likewise ``y``,
  ``cov_xy = (c_x - p_x)(c_y - p_y)``; the yaw (not estimated) uniform over a full turn,
  ``(2 pi)^2 / 12``; z, roll and pitch 0 (planar robots). It is not a Gaussian: the box is a
  guaranteed set, the covariance only summarises it for ROS tools.

Step ``k`` is stamped ``times[k]`` (seconds) when the run has times, else ``k x period``.
The packages ``mcap``, ``mcap-protobuf-support``, ``foxglove-schemas-protobuf`` and
``rosbags`` are optional (``pip install 'visloc[ros]'``) and imported only here, when writing.
"""

from __future__ import annotations

import importlib
import io
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from visloc.errors import UserError
from visloc.outputs import check_output, write_bytes

__all__ = ["write_mcap", "mcap_bytes", "check_mcap_output", "require_ros_packages", "McapRecorder",
           "SCENE_TOPIC", "MAP_TOPIC", "POSE_TYPE", "pose_topic", "robot_names"]

SCENE_TOPIC = "/visloc/scene"
MAP_TOPIC = "/visloc/map"
POSE_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
FRAME = "map"
#: The optional packages (distribution name, module name).
ROS_PACKAGES = (("mcap", "mcap"), ("mcap-protobuf-support", "mcap_protobuf"),
                ("foxglove-schemas-protobuf", "foxglove_schemas_protobuf"),
                ("rosbags", "rosbags"))
_ROS_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
#: Yaw variance: uniform over a full turn (the estimator tracks positions only).
YAW_VARIANCE = (2.0 * math.pi) ** 2 / 12.0


def require_ros_packages(option: str = "--mcap") -> None:
    """Raise a one-line :class:`UserError` naming the missing optional packages."""
    missing = []
    for dist, module in ROS_PACKAGES:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(dist)
    if missing:
        names = ", ".join(d for d, _ in ROS_PACKAGES)
        raise UserError(f"{option} needs the optional packages {names} (missing: "
                        f"{', '.join(missing)}): pip install 'visloc[ros]'")


def check_mcap_output(path: str | os.PathLike, overwrite: bool = False,
                      option: str = "--mcap", inputs=()) -> Path:
    """Before any work: the optional packages are there and ``path`` can be written (never
    one of the command's ``inputs``, see :func:`visloc.outputs.check_output`)."""
    require_ros_packages(option)
    return check_output(path, option, extensions=(".mcap",), overwrite=overwrite,
                        inputs=inputs)


def robot_names(n: int, names: Any = None) -> list[str]:
    """``names`` if they are ``n`` distinct ROS names (``[A-Za-z][A-Za-z0-9_]*``), else
    ``robot_00``, ``robot_01``, ... (as the TUM files)."""
    if (isinstance(names, (list, tuple)) and len(names) == n
            and all(isinstance(s, str) and _ROS_NAME.fullmatch(s) for s in names)
            and len(set(names)) == n):
        return list(names)
    w = max(2, len(str(n - 1)))
    return [f"robot_{i:0{w}d}" for i in range(n)]


def pose_topic(name: str) -> str:
    """The pose topic of robot ``name``."""
    return f"/{name}/pose"


def pose_covariance(box: np.ndarray, position: np.ndarray) -> list[float]:
    """The 6 x 6 row-major covariance (x, y, z, roll, pitch, yaw) of the uniform distribution
    over ``box`` ``(2, 2)`` about ``position`` ``(2,)`` (see the module docstring)."""
    w = box[:, 1] - box[:, 0]
    d = 0.5 * (box[:, 0] + box[:, 1]) - position
    cov = np.zeros((6, 6))
    cov[0, 0] = w[0] ** 2 / 12.0 + d[0] ** 2
    cov[1, 1] = w[1] ** 2 / 12.0 + d[1] ** 2
    cov[0, 1] = cov[1, 0] = d[0] * d[1]
    cov[5, 5] = YAW_VARIANCE
    return cov.ravel().tolist()


def _stamps(steps: int, times: Any, period: float) -> list[int]:
    """Nanosecond stamps of steps ``0..steps-1``: ``times`` (shifted to start at 0 if it
    starts before 0) or ``k x period``."""
    if times is not None:
        t = np.asarray(times, dtype=np.float64)
        if t.shape != (steps,):
            raise ValueError(f"times: expected shape ({steps},), got {t.shape}")
        t = t - min(0.0, float(t[0]))
    else:
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period: expected a step period > 0 seconds, got {period}")
        t = np.arange(steps) * float(period)
    return [int(round(x * 1e9)) for x in t.tolist()]


def _map_update(env: Any, stamp: Any, landmarks: np.ndarray | None = None,
                landmark_names: list[str] | None = None) -> Any:
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.Point3_pb2 import Point3
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    update = SceneUpdate()
    x0, y0, x1, y1 = (float(v) for v in env.bounds)
    region = update.entities.add(id="region", frame_id=FRAME, timestamp=stamp)
    region.lines.add(type=LinePrimitive.LINE_LOOP, thickness=0.03,
                     color=Color(r=0.3, g=0.3, b=0.3, a=1.0),
                     points=[Point3(x=x, y=y) for x, y in
                             ((x0, y0), (x1, y0), (x1, y1), (x0, y1))])
    walls = update.entities.add(id="obstacles", frame_id=FRAME, timestamp=stamp)
    pts = []
    for poly in env.obstacles:
        p = np.asarray(poly, dtype=np.float64)
        for a, b in zip(p.tolist(), np.roll(p, -1, axis=0).tolist(), strict=True):
            pts += [Point3(x=a[0], y=a[1]), Point3(x=b[0], y=b[1])]
    walls.lines.add(type=LinePrimitive.LINE_LIST, thickness=0.05,
                    color=Color(r=0.1, g=0.1, b=0.1, a=1.0), points=pts)
    for box, name in zip(landmarks if landmarks is not None else [], landmark_names or [],
                         strict=True):
        (xl, xh), (yl, yh) = box.tolist()
        cx, cy = 0.5 * (xl + xh), 0.5 * (yl + yh)
        e = update.entities.add(id=f"landmark/{name}", frame_id=FRAME, timestamp=stamp)
        e.cubes.add(pose=Pose(position=Vector3(x=cx, y=cy)),
                    size=Vector3(x=xh - xl, y=yh - yl, z=0.02),
                    color=Color(r=0.9, g=0.7, b=0.1, a=0.9))
        e.texts.add(pose=Pose(position=Vector3(x=cx, y=cy, z=0.3)), billboard=True,
                    font_size=14.0, scale_invariant=True, text=name,
                    color=Color(r=0, g=0, b=0, a=1))
    return update


def _scene_update(stamp: Any, names: list[str], boxes: np.ndarray, truth: Any,
                  points: Any, seen: Any, marks: np.ndarray | None = None) -> Any:
    """One step's SceneUpdate (module docstring); ``seen`` ``(n, n + m)``, ``marks`` the
    ``m`` landmarks' box centres."""
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.Point3_pb2 import Point3
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    def at(x: float, y: float, z: float = 0.0) -> Any:
        return Pose(position=Vector3(x=x, y=y, z=z))

    update = SceneUpdate()
    centres = 0.5 * (boxes[:, :, 0] + boxes[:, :, 1])
    for i, name in enumerate(names):
        (xl, xh), (yl, yh) = boxes[i].tolist()
        cx, cy = centres[i].tolist()
        e = update.entities.add(id=f"box/{name}", frame_id=FRAME, timestamp=stamp)
        e.cubes.add(pose=at(cx, cy), size=Vector3(x=xh - xl, y=yh - yl, z=0.02),
                    color=Color(r=0.2, g=0.4, b=1.0, a=0.35))
        e.texts.add(pose=at(cx, cy, 0.3), billboard=True, font_size=14.0,
                    scale_invariant=True, text=name, color=Color(r=0, g=0, b=0, a=1))
        if truth is not None:
            tx, ty = truth[i].tolist()
            t = update.entities.add(id=f"truth/{name}", frame_id=FRAME, timestamp=stamp)
            t.spheres.add(pose=at(tx, ty), size=Vector3(x=0.08, y=0.08, z=0.08),
                          color=Color(r=0.0, g=0.7, b=0.0, a=1.0))
        if points is not None:
            px, py = points[i].tolist()
            p = update.entities.add(id=f"point/{name}", frame_id=FRAME, timestamp=stamp)
            p.spheres.add(pose=at(px, py), size=Vector3(x=0.08, y=0.08, z=0.08),
                          color=Color(r=1.0, g=0.5, b=0.0, a=1.0))
    sight = update.entities.add(id="sight", frame_id=FRAME, timestamp=stamp)
    pts = []
    if seen is not None:
        n = len(names)
        pair = np.triu(seen[:, :n] | seen[:, :n].T, 1)
        for i, j in np.argwhere(pair).tolist():
            pts += [Point3(x=centres[i, 0], y=centres[i, 1]),
                    Point3(x=centres[j, 0], y=centres[j, 1])]
        for i, l in np.argwhere(seen[:, n:]).tolist():
            pts += [Point3(x=centres[i, 0], y=centres[i, 1]),
                    Point3(x=marks[l, 0], y=marks[l, 1])]
    sight.lines.add(type=LinePrimitive.LINE_LIST, thickness=0.02,
                    color=Color(r=0.9, g=0.1, b=0.1, a=0.8), points=pts)
    return update


def write_mcap(path: str | os.PathLike, boxes: Any, env: Any, *, truth: Any = None,
               readings: Any = None, points: Any = None, times: Any = None,
               period: float = 1.0, names: Any = None, force: bool = False,
               option: str | None = "--mcap", landmarks: Any = None,
               landmark_names: Any = None) -> Path:
    """Write a run as MCAP (module docstring): ``boxes`` ``(K + 1, n, 2, 2)`` of steps
    ``0..K``; ``truth`` and ``points`` ``(K + 1, n, 2)`` when known; ``readings`` of steps
    ``1..K``, ``(K, n, n + m)`` (1 or True = seen; anything else, no line of sight);
    ``times`` ``(K + 1,)`` seconds, else step ``k`` at ``k x period``; ``names`` the robots'
    (ROS names, see :func:`robot_names`); ``landmarks`` ``(m, 2, 2)`` the fixed subjects'
    boxes, ``landmark_names`` theirs (default ``L0``, ``L1``, ...). Atomic; an existing file
    is replaced only with ``force``."""
    data = mcap_bytes(boxes, env, truth=truth, readings=readings, points=points, times=times,
                      period=period, names=names, option=option, landmarks=landmarks,
                      landmark_names=landmark_names)
    return write_bytes(path, data, option=option, overwrite=force)


def mcap_bytes(boxes: Any, env: Any, *, truth: Any = None, readings: Any = None,
               points: Any = None, times: Any = None, period: float = 1.0, names: Any = None,
               option: str | None = "--mcap", landmarks: Any = None,
               landmark_names: Any = None) -> bytes:
    """The MCAP file :func:`write_mcap` writes, as bytes (the same arguments)."""
    require_ros_packages(option or "write_mcap")
    from mcap.writer import Writer
    from mcap_protobuf.schema import register_schema
    from rosbags.typesys import Stores, get_typestore

    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim != 4 or b.shape[2:] != (2, 2):
        raise ValueError(f"boxes: expected shape (K + 1, n, 2, 2), got {b.shape}")
    steps, n = b.shape[:2]
    arrays = {}
    for key, value in (("truth", truth), ("points", points)):
        if value is not None:
            value = np.asarray(value, dtype=np.float64)
            if value.shape != (steps, n, 2):
                raise ValueError(f"{key}: expected shape {(steps, n, 2)}, got {value.shape}")
        arrays[key] = value
    marks = (np.zeros((0, 2, 2)) if landmarks is None
             else np.asarray(landmarks, dtype=np.float64))
    if marks.ndim != 3 or marks.shape[1:] != (2, 2):
        raise ValueError(f"landmarks: expected shape (m, 2, 2), got {marks.shape}")
    m = len(marks)
    lnames = ([f"L{j}" for j in range(m)] if landmark_names is None
              else [str(x) for x in landmark_names])
    if len(lnames) != m:
        raise ValueError(f"landmark_names: expected {m} names, got {len(lnames)}")
    seen = None
    if readings is not None:
        r = np.asarray(readings)
        if r.shape != (steps - 1, n, n + m):
            raise ValueError(f"readings: expected shape {(steps - 1, n, n + m)}, "
                             f"got {r.shape}")
        seen = r == 1
    stamps = _stamps(steps, times, period)
    labels = robot_names(n, names)

    store = get_typestore(Stores.ROS2_HUMBLE)
    Pose = store.types[POSE_TYPE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    PoseCov = store.types["geometry_msgs/msg/PoseWithCovariance"]
    PoseG = store.types["geometry_msgs/msg/Pose"]
    Point = store.types["geometry_msgs/msg/Point"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]

    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from google.protobuf.timestamp_pb2 import Timestamp

    buffer = io.BytesIO()
    writer = Writer(buffer)
    writer.start(profile="", library="visloc")
    scene_schema = register_schema(writer, SceneUpdate)
    scene = writer.register_channel(SCENE_TOPIC, "protobuf", scene_schema)
    map_channel = writer.register_channel(MAP_TOPIC, "protobuf", scene_schema)
    pose_schema = writer.register_schema(POSE_TYPE, "ros2msg",
                                         store.generate_msgdef(POSE_TYPE)[0].encode())
    pose_channels = [writer.register_channel(pose_topic(s), "cdr", pose_schema)
                     for s in labels]
    centres = 0.5 * (b[..., 0] + b[..., 1])
    where = centres if arrays["points"] is None else arrays["points"]
    for k in range(steps):
        ns = stamps[k]
        stamp = Timestamp(seconds=ns // 10**9, nanos=ns % 10**9)
        if k == 0:
            data = _map_update(env, stamp, marks, lnames).SerializeToString()
            writer.add_message(map_channel, log_time=ns, data=data, publish_time=ns)
        update = _scene_update(stamp, labels, b[k],
                               None if arrays["truth"] is None else arrays["truth"][k],
                               None if arrays["points"] is None else arrays["points"][k],
                               None if seen is None or k == 0 else seen[k - 1],
                               0.5 * (marks[:, :, 0] + marks[:, :, 1]))
        writer.add_message(scene, log_time=ns, data=update.SerializeToString(),
                           publish_time=ns, sequence=k)
        header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=FRAME)
        for i, channel in enumerate(pose_channels):
            x, y = where[k, i].tolist()
            msg = Pose(header=header, pose=PoseCov(
                pose=PoseG(position=Point(x=x, y=y, z=0.0),
                           orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                covariance=np.array(pose_covariance(b[k, i], where[k, i]))))
            writer.add_message(channel, log_time=ns, data=bytes(store.serialize_cdr(
                msg, POSE_TYPE)), publish_time=ns, sequence=k)
    writer.finish()
    return buffer.getvalue()


class McapRecorder:
    """Collects what :func:`write_mcap` needs from the frames of a simulated run (a
    :func:`visloc.sim.simulate` callback): boxes, truth and the readings fed to the
    estimator at every step."""

    def __init__(self) -> None:
        self.boxes: list[np.ndarray] = []
        self.truth: list[np.ndarray] = []
        self.readings: list[np.ndarray] = []

    def __call__(self, frame: Any) -> None:
        self.boxes.append(np.array(frame.boxes, dtype=np.float64))
        self.truth.append(np.array(frame.truth, dtype=np.float64))
        if frame.step:
            r = frame.readings if frame.readings is not None else frame.visibility
            self.readings.append(np.asarray(r).astype(np.int8))

    def _arrays(self) -> dict[str, np.ndarray]:
        n = self.boxes[0].shape[0]
        readings = (np.stack(self.readings) if self.readings
                    else np.zeros((0, n, n), dtype=np.int8))
        return {"boxes": np.stack(self.boxes), "truth": np.stack(self.truth),
                "readings": readings}

    def write(self, path: str | os.PathLike, env: Any, **options: Any) -> Path:
        """:func:`write_mcap` of the recorded run."""
        a = self._arrays()
        return write_mcap(path, a.pop("boxes"), env, **a, **options)

    def data(self, env: Any, **options: Any) -> bytes:
        """:func:`mcap_bytes` of the recorded run."""
        a = self._arrays()
        return mcap_bytes(a.pop("boxes"), env, **a, **options)
