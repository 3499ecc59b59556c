"""A run's log as a ROS 1 bag and as MCAP (ROS 2 message encoding, CDR), with standard messages.

:func:`write_bags` turns the columns of a :class:`~vinespray.runlog.RunLog` (see
:data:`vinespray.runlog.COLUMNS`) into the messages the ROS nodes exchange, on the same topics
(:mod:`vinespray.ros.names`, made absolute), stamped with the run's time:

=========================================== ================================ ====================
topic                                       type                             per step / once
=========================================== ================================ ====================
/joint_states                               sensor_msgs/JointState           q (the arm joints)
/odom                                       nav_msgs/Odometry                p_base, v_base
/joint_group_velocity_controller/command    std_msgs/Float64MultiArray       qdot_cmd
/cmd_vel                                    geometry_msgs/Twist              v_base_cmd
/pump                                       std_msgs/Bool                    pump
/vinespray/spray_position                   geometry_msgs/PointStamped       p_spray_meas
/vinespray/spray_target                     geometry_msgs/PointStamped       p_star (y: canopy)
/vinespray/reference_point                  geometry_msgs/PointStamped       y_ref (y: canopy)
/diagnostics                                diagnostic_msgs/DiagnosticArray  on change, 10 Hz
/vinespray/reference                        nav_msgs/Path                    once, at the start
/vinespray/foliage                          visualization_msgs/MarkerArray   once, at the start
=========================================== ================================ ====================

Written with the ``rosbags`` library (no ROS installation needed); this module never imports
rospy. Files are written to a temporary name and renamed, so none is ever left half-written.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.controller.types import FloatArray, Status
from vinespray.errors import VinesprayError
from vinespray.ros import names
from vinespray.runlog import RunLog

log = logging.getLogger(__name__)

STATUS_PERIOD = 0.1  # [s] diagnostics are logged at least this often (and on every change)
REFERENCE_SAMPLE = 0.05  # [s] reference time between the reference path's points

_LEVELS = {"running": 0, "finished": 0, "degraded": 1, "stopping": 2, "stopped": 2}
_DTYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def _rosbags() -> Any:
    try:
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError as exc:
        raise VinesprayError(
            f"writing bags needs the rosbags library ({exc}): pip install 'rosbags>=0.11,<0.12'"
        ) from None
    return rosbags


class _Messages:
    """Builds messages of one rosbags type store; fields not given take their zero value.

    The zero values are made once per type and shared between messages (nothing here changes a
    message after making it)."""

    def __init__(self, typestore: Any) -> None:
        self.ts = typestore
        self._defaults: dict[str, dict[str, Any]] = {}

    def make(self, msgtype: str, **given: Any) -> Any:
        """A ``msgtype`` message (e.g. ``"std_msgs/msg/Bool"``) with the ``given`` fields."""
        defaults = self._defaults.get(msgtype)
        if defaults is None:
            fields = self.ts.fielddefs[msgtype][1]
            defaults = self._defaults[msgtype] = {name: self._zero(kind) for name, kind in fields}
        return self.ts.types[msgtype](**{**defaults, **given})

    def _zero(self, kind: tuple[int, Any]) -> Any:
        node, spec = kind
        if node == 1:  # BASE: (type, string bound)
            base = spec[0]
            if base == "string":
                return ""
            return False if base == "bool" else _DTYPES[base](0).item()
        if node == 2:  # NAME: a nested message
            return self.make(spec)
        sub, count = spec  # ARRAY (3) of fixed length, SEQUENCE (4) of any length
        if sub[0] == 1 and sub[1][0] in _DTYPES:
            return np.zeros(count if node == 3 else 0, dtype=_DTYPES[sub[1][0]])
        return [self._zero(sub) for _ in range(count)] if node == 3 else []

    def header(self, t: float, frame_id: str = "") -> Any:
        sec, nanosec = divmod(_ns(t), 1_000_000_000)
        stamp = self.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)
        return self.make("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def point(self, x: float, y: float, z: float) -> Any:
        return self.make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z))

    def pose(self, x: float, y: float, z: float) -> Any:
        unit = self.make("geometry_msgs/msg/Quaternion", w=1.0)
        return self.make("geometry_msgs/msg/Pose", position=self.point(x, y, z), orientation=unit)

    def vector(self, x: float) -> Any:
        return self.make("geometry_msgs/msg/Vector3", x=float(x))


def _topic(name: str) -> str:
    return "/" + name


_TOPIC_KEYS = (
    "JOINT_STATES",
    "ODOMETRY",
    "JOINT_VELOCITY",
    "BASE_VELOCITY",
    "PUMP",
    "SPRAY_POSITION",
    "SPRAY_TARGET",
    "REFERENCE_POINT",
    "DIAGNOSTICS",
)


TYPES: dict[str, str] = {
    _topic(names.JOINT_STATES): "sensor_msgs/msg/JointState",
    _topic(names.ODOMETRY): "nav_msgs/msg/Odometry",
    _topic(names.JOINT_VELOCITY): "std_msgs/msg/Float64MultiArray",
    _topic(names.BASE_VELOCITY): "geometry_msgs/msg/Twist",
    _topic(names.PUMP): "std_msgs/msg/Bool",
    _topic(names.SPRAY_POSITION): "geometry_msgs/msg/PointStamped",
    _topic(names.SPRAY_TARGET): "geometry_msgs/msg/PointStamped",
    _topic(names.REFERENCE_POINT): "geometry_msgs/msg/PointStamped",
    _topic(names.DIAGNOSTICS): "diagnostic_msgs/msg/DiagnosticArray",
    _topic(names.REFERENCE_PATH): "nav_msgs/msg/Path",
    _topic(names.FOLIAGE): "visualization_msgs/msg/MarkerArray",
}
"""Every topic of a bag and its message type."""


def _static_messages(run: RunLog, m: _Messages, t0: float) -> Iterator[tuple[str, Any]]:
    """The reference path and the foliage band outlines, once."""
    y = run.config.robot.canopy_y
    frame = names.ODOM_FRAME
    ref = run.reference
    n = max(int(ref.duration / REFERENCE_SAMPLE), 1) + 1
    pos = ref.position(np.linspace(0.0, ref.duration, n))
    header = m.header(t0, frame)
    poses = [
        m.make("geometry_msgs/msg/PoseStamped", header=header, pose=m.pose(x, y, z))
        for x, z in pos.tolist()
    ]
    yield _topic(names.REFERENCE_PATH), m.make("nav_msgs/msg/Path", header=header, poses=poses)
    green = m.make("std_msgs/msg/ColorRGBA", r=0.1, g=0.7, b=0.2, a=1.0)
    markers = []
    for i, seg in enumerate(run.row.segments):
        xs = [*seg.x.tolist(), *seg.x[::-1].tolist(), float(seg.x[0])]
        zs = [*seg.lower.tolist(), *seg.upper[::-1].tolist(), float(seg.lower[0])]
        markers.append(
            m.make(
                "visualization_msgs/msg/Marker",
                header=header,
                ns="foliage",
                id=i,
                type=4,  # LINE_STRIP
                action=0,  # ADD
                pose=m.pose(0.0, 0.0, 0.0),
                scale=m.make("geometry_msgs/msg/Vector3", x=0.01),
                color=green,
                points=[m.point(x, y, z) for x, z in zip(xs, zs, strict=True)],
            )
        )
    yield _topic(names.FOLIAGE), m.make("visualization_msgs/msg/MarkerArray", markers=markers)


def _status_message(m: _Messages, header: Any, status: str, reason: str, tau: float) -> Any:
    kv = "diagnostic_msgs/msg/KeyValue"
    entry = m.make(
        "diagnostic_msgs/msg/DiagnosticStatus",
        level=_LEVELS[status],
        name=names.DIAGNOSTIC_NAME,
        message=f"{status}: {reason}" if reason else status,
        values=[
            m.make(kv, key="status", value=status),
            m.make(kv, key="reason", value=reason),
            m.make(kv, key="tau_s", value=f"{tau:.6g}"),
        ],
    )
    return m.make("diagnostic_msgs/msg/DiagnosticArray", header=header, status=[entry])


def _reasons(run: RunLog, start_time: float) -> Callable[[float], str]:
    """The status reason in force at time t (from the run's events)."""
    times = [e.t + start_time for e in run.events]
    texts = [e.reason for e in run.events]

    def at(t: float) -> str:
        i = int(np.searchsorted(times, t, side="right")) - 1
        return texts[i] if i >= 0 else ""

    return at


def run_messages(
    run: RunLog, m: _Messages, *, start_time: float = 0.0
) -> Iterator[tuple[str, float, Any]]:
    """Every message of the run's log as ``(topic, t [s], message)``, in time order, stamped
    ``start_time`` [s] + the run's time."""
    c = run.columns
    q_all, p_base_all, v_base_all = run.best("q"), run.best("p_base"), run.best("v_base")
    t_all: FloatArray = c["t"] + start_time
    if t_all.size == 0:
        return
    y = run.config.robot.canopy_y
    joints = list(names.JOINT_NAMES)
    frame, child = names.ODOM_FRAME, names.BASE_FRAME
    reason_at = _reasons(run, start_time)
    empty = np.zeros(0)
    layout = m.make(
        "std_msgs/msg/MultiArrayLayout",
        dim=[m.make("std_msgs/msg/MultiArrayDimension", label="joints", size=7, stride=7)],
    )
    for topic, msg in _static_messages(run, m, float(t_all[0])):
        yield topic, float(t_all[0]), msg
    last_status: tuple[str, str] | None = None
    next_status = -math.inf
    topics = {key: _topic(getattr(names, key)) for key in _TOPIC_KEYS}
    for k, t in enumerate(t_all.tolist()):
        header, header_odom = m.header(t), m.header(t, frame)
        q = q_all[k]
        if np.isfinite(q).all():
            yield (
                topics["JOINT_STATES"],
                t,
                m.make(
                    "sensor_msgs/msg/JointState",
                    header=header,
                    name=joints,
                    position=np.array(q, dtype=np.float64),
                    velocity=empty,
                    effort=empty,
                ),
            )
        p_base, v_base = float(p_base_all[k]), float(v_base_all[k])
        if math.isfinite(p_base):
            pose = m.make("geometry_msgs/msg/PoseWithCovariance", pose=m.pose(p_base, 0.0, 0.0))
            twist = m.make(
                "geometry_msgs/msg/TwistWithCovariance",
                twist=m.make("geometry_msgs/msg/Twist", linear=m.vector(v_base)),
            )
            yield (
                topics["ODOMETRY"],
                t,
                m.make(
                    "nav_msgs/msg/Odometry",
                    header=header_odom,
                    child_frame_id=child,
                    pose=pose,
                    twist=twist,
                ),
            )
        qdot = np.array(c["qdot_cmd"][k], dtype=np.float64)
        yield (
            topics["JOINT_VELOCITY"],
            t,
            m.make("std_msgs/msg/Float64MultiArray", layout=layout, data=qdot),
        )
        v_cmd = m.vector(float(c["v_base_cmd"][k]))
        yield topics["BASE_VELOCITY"], t, m.make("geometry_msgs/msg/Twist", linear=v_cmd)
        yield topics["PUMP"], t, m.make("std_msgs/msg/Bool", data=bool(c["pump"][k] > 0.5))
        points = (
            ("SPRAY_POSITION", c["p_spray_meas"][k]),
            ("SPRAY_TARGET", (c["p_star"][k][0], y, c["p_star"][k][1])),
            ("REFERENCE_POINT", (c["y_ref"][k][0], y, c["y_ref"][k][1])),
        )
        for key, (px, py, pz) in points:
            if math.isfinite(px + py + pz):
                yield (
                    topics[key],
                    t,
                    m.make(
                        "geometry_msgs/msg/PointStamped",
                        header=header_odom,
                        point=m.point(px, py, pz),
                    ),
                )
        status = Status.from_code(c["status"][k]).value
        now = (status, reason_at(t))
        if now != last_status or t >= next_status:
            last_status, next_status = now, t + STATUS_PERIOD
            yield topics["DIAGNOSTICS"], t, _status_message(m, header, *now, float(c["tau"][k]))


def _ns(t: float) -> int:
    return max(round(t * 1e9), 0)


def write_ros1_bag(run: RunLog, path: str | Path, *, start_time: float = 0.0) -> Path:
    """Write the run as a ROS 1 bag at ``path`` (atomically), stamped ``start_time`` [s] + the
    run's time; returns the path."""
    rb = _rosbags()
    m = _Messages(rb.typesys.get_typestore(rb.typesys.Stores.ROS1_NOETIC))
    target = Path(path)
    with _temporary(target) as tmp:
        with rb.rosbag1.Writer(tmp) as writer:
            conns = {
                topic: writer.add_connection(topic, kind, typestore=m.ts)
                for topic, kind in TYPES.items()
            }
            for topic, t, msg in run_messages(run, m, start_time=start_time):
                writer.write(conns[topic], _ns(t), m.ts.serialize_ros1(msg, TYPES[topic]))
        os.replace(tmp, target)
    return target


def write_mcap(run: RunLog, path: str | Path, *, start_time: float = 0.0) -> Path:
    """Write the run as one MCAP file at ``path`` (ROS 2 Humble message definitions, CDR),
    atomically, stamped ``start_time`` [s] + the run's time; returns the path."""
    rb = _rosbags()
    m = _Messages(rb.typesys.get_typestore(rb.typesys.Stores.ROS2_HUMBLE))
    target = Path(path)
    with _temporary(target) as tmp:
        storage = rb.rosbag2.StoragePlugin.MCAP
        with rb.rosbag2.Writer(tmp, version=9, storage_plugin=storage) as writer:
            conns = {
                topic: writer.add_connection(topic, kind, typestore=m.ts)
                for topic, kind in TYPES.items()
            }
            for topic, t, msg in run_messages(run, m, start_time=start_time):
                writer.write(conns[topic], _ns(t), bytes(m.ts.serialize_cdr(msg, TYPES[topic])))
        files = list(tmp.glob("*.mcap"))
        if len(files) != 1:
            raise VinesprayError(f"{target}: the MCAP writer made {len(files)} files, expected 1")
        os.replace(files[0], target)
    return target


class _temporary:
    """A fresh temporary name beside ``target`` (removed afterwards, whatever it became)."""

    def __init__(self, target: Path) -> None:
        self.target = target

    def __enter__(self) -> Path:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self._dir = Path(
            tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".tmp", dir=self.target.parent)
        )
        return self._dir / self.target.name

    def __exit__(self, *exc: object) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)


def write_bags(run: RunLog, out_dir: str | Path, *, start_time: float = 0.0) -> list[Path]:
    """Write ``out_dir/run.bag`` (ROS 1) and ``out_dir/run.mcap`` (ROS 2, CDR), stamped
    ``start_time`` [s] + the run's time (e.g. the ROS time its ``t = 0`` was); return both."""
    out = Path(out_dir)
    paths = [
        write_ros1_bag(run, out / "run.bag", start_time=start_time),
        write_mcap(run, out / "run.mcap", start_time=start_time),
    ]
    log.info("wrote %s", ", ".join(str(p) for p in paths))
    return paths


__all__ = ["TYPES", "run_messages", "write_bags", "write_mcap", "write_ros1_bag"]
