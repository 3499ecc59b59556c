"""Pure conversions between ROS messages and vinespray types.

Readers only use message fields, never ROS APIs, and accept both ROS 1 stamps (``secs``/``nsecs``)
and ROS 2 stamps (``sec``/``nanosec``); builders take the ``stamp`` object ready-made from the
caller's clock. The message modules imported here have the same names and fields in ROS 1 and
ROS 2 (``sensor_msgs.msg.JointState``, ...), so a ROS 2 node can use this module as it is.

Stamps: a message's header stamp is the time its measurement was taken. The controller combines
the joint state and the odometry conservatively (the older of the two stamps, see
:class:`vinespray.ros.feedback.FeedbackAssembler`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from std_msgs.msg import (
    Bool,
    ColorRGBA,
    Float64MultiArray,
    Header,
    MultiArrayDimension,
    MultiArrayLayout,
)
from visualization_msgs.msg import Marker, MarkerArray

from vinespray.controller.types import Command, FloatArray, Status
from vinespray.errors import MessageError
from vinespray.ros_names import DIAGNOSTIC_NAME
from vinespray.row.model import Row

# ------------------------------------------------------------------ stamps


def stamp_to_sec(stamp: Any) -> float:
    """[s] of a ROS 1 (``secs``, ``nsecs``) or ROS 2 (``sec``, ``nanosec``) time stamp."""
    secs = getattr(stamp, "secs", None)
    if secs is not None:
        return float(secs) + 1e-9 * float(stamp.nsecs)
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _header(stamp: Any, frame_id: str = "") -> Header:
    return Header(stamp=stamp, frame_id=frame_id)


# ------------------------------------------------------------------ robot -> controller


class JointOrder:
    """Picks the configured joints, in the configured order, out of a ``JointState``.

    A joint state may list more joints (a gripper, the tracks) and in any order; the index map is
    cached per name list, so the usual case (the same names every time) costs one comparison.
    """

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = tuple(joints)
        self._names: tuple[str, ...] | None = None
        self._index: list[int] = []

    def positions(self, msg: Any) -> FloatArray:
        """(n,) [rad] positions of ``self.joints`` in ``msg``; ValueError naming what is wrong."""
        names = tuple(msg.name)
        if names != self._names:
            missing = [j for j in self.joints if j not in names]
            if missing:
                raise MessageError(f"joint state has no {', '.join(missing)} (has {list(names)})")
            self._index = [names.index(j) for j in self.joints]
            self._names = names
        position = msg.position
        if len(position) != len(names):
            raise MessageError(f"joint state has {len(names)} names but {len(position)} positions")
        return np.array([position[i] for i in self._index], dtype=float)


def base_state(msg: Any, *, odom_offset: float = 0.0) -> tuple[float, float]:
    """``(p_base [m], v_base [m/s])`` from a ``nav_msgs/Odometry``: the row runs along the
    odometry frame's x axis (``p_base = x + odom_offset``) and the base drives along its own x."""
    return float(msg.pose.pose.position.x) + odom_offset, float(msg.twist.twist.linear.x)


# ------------------------------------------------------------------ controller -> robot


def joint_velocity_msg(qdot: FloatArray) -> Float64MultiArray:
    """(n,) [rad/s] as ros_control's joint-group velocity controller takes them."""
    n = len(qdot)
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label="joints", size=n, stride=n)])
    return Float64MultiArray(layout=layout, data=[float(v) for v in qdot])


def base_velocity_msg(v_base: float) -> Twist:
    """[m/s] along the row as the base's forward speed."""
    msg = Twist()
    msg.linear.x = float(v_base)
    return msg


def command_msgs(cmd: Command) -> tuple[Float64MultiArray, Twist, Bool]:
    """The three messages of one command: joint velocities, base velocity, pump."""
    return joint_velocity_msg(cmd.qdot), base_velocity_msg(cmd.v_base), Bool(data=bool(cmd.pump))


def joint_velocities(msg: Any, n: int) -> FloatArray:
    """(n,) [rad/s] from a ``Float64MultiArray``; ValueError if the length is wrong or a value
    is not finite (a robot must not act on it)."""
    data = np.asarray(msg.data, dtype=float)
    if data.shape != (n,):
        raise MessageError(f"joint velocity command has {data.size} values, expected {n}")
    if not np.isfinite(data).all():
        raise MessageError("joint velocity command contains NaN or infinite values")
    return data


def base_velocity(msg: Any) -> float:
    """[m/s] forward speed of a ``Twist``; ValueError if it is not finite."""
    v = float(msg.linear.x)
    if not math.isfinite(v):
        raise MessageError(f"base velocity command is {v}")
    return v


# ------------------------------------------------------------------ robot state (the sim node)


def joint_state_msg(
    stamp: Any, names: Sequence[str], q: FloatArray, qdot: FloatArray
) -> JointState:
    """Joint positions (n,) [rad] and velocities (n,) [rad/s] measured at ``stamp``."""
    return JointState(
        header=_header(stamp),
        name=list(names),
        position=[float(v) for v in q],
        velocity=[float(v) for v in qdot],
        effort=[],
    )


def odometry_msg(
    stamp: Any, p_base: float, v_base: float, *, frame_id: str, child_frame_id: str
) -> Odometry:
    """Base position [m] along the frame's x and forward speed [m/s] measured at ``stamp``."""
    msg = Odometry(header=_header(stamp, frame_id), child_frame_id=child_frame_id)
    msg.pose.pose.position.x = float(p_base)
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = float(v_base)
    return msg


# ------------------------------------------------------------------ status

LEVELS = {
    Status.RUNNING: DiagnosticStatus.OK,
    Status.FINISHED: DiagnosticStatus.OK,
    Status.DEGRADED: DiagnosticStatus.WARN,
    Status.STOPPING: DiagnosticStatus.ERROR,
    Status.STOPPED: DiagnosticStatus.ERROR,
}


def _text(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def diagnostics_msg(
    stamp: Any,
    status: Status,
    reason: str,
    values: Mapping[str, object],
    *,
    hardware_id: str = "",
) -> DiagnosticArray:
    """The controller's status as one ``DiagnosticStatus``: level OK (running, finished), WARN
    (degraded) or ERROR (stopping, stopped); message ``"<status>: <reason>"``; the keys
    ``status``, ``reason`` and then ``values``."""
    pairs = [KeyValue(key="status", value=status.value), KeyValue(key="reason", value=reason)]
    pairs += [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
    entry = DiagnosticStatus(
        level=LEVELS[status],
        name=DIAGNOSTIC_NAME,
        message=f"{status.value}: {reason}" if reason else status.value,
        hardware_id=hardware_id,
        values=pairs,
    )
    return DiagnosticArray(header=_header(stamp), status=[entry])


def parse_diagnostics(msg: Any) -> dict[str, str] | None:
    """The key/value pairs of the controller's entry in a ``DiagnosticArray`` (None if absent)."""
    for entry in msg.status:
        if entry.name == DIAGNOSTIC_NAME:
            return {kv.key: kv.value for kv in entry.values}
    return None


# ------------------------------------------------------------------ visualisation


def path_msg(
    stamp: Any, frame_id: str, x: Iterable[float], z: Iterable[float], *, y: float
) -> Path:
    """A ``nav_msgs/Path`` through the points ``(x, y, z)`` [m] (x and z of equal length)."""
    header = _header(stamp, frame_id)
    poses = []
    for xi, zi in zip(x, z, strict=True):
        pose = PoseStamped(header=header)
        pose.pose.position = Point(x=float(xi), y=y, z=float(zi))
        pose.pose.orientation.w = 1.0
        poses.append(pose)
    return Path(header=header, poses=poses)


def foliage_markers(
    stamp: Any, frame_id: str, row: Row, *, y: float, x_offset: float = 0.0
) -> MarkerArray:
    """One closed ``LINE_STRIP`` per segment around its foliage band, in the canopy plane ``y``
    [m]; ``x_offset`` [m] is subtracted from the row's x (row -> frame)."""
    markers = []
    green = ColorRGBA(r=0.1, g=0.7, b=0.2, a=1.0)
    for i, seg in enumerate(row.segments):
        xs = [*seg.x.tolist(), *seg.x[::-1].tolist(), float(seg.x[0])]
        zs = [*seg.lower.tolist(), *seg.upper[::-1].tolist(), float(seg.lower[0])]
        m = Marker(
            header=_header(stamp, frame_id),
            ns="foliage",
            id=i,
            type=Marker.LINE_STRIP,
            action=Marker.ADD,
            color=green,
            points=[Point(x=xv - x_offset, y=y, z=zv) for xv, zv in zip(xs, zs, strict=True)],
        )
        m.pose.orientation.w = 1.0
        m.scale.x = 0.01  # [m] line width
        markers.append(m)
    return MarkerArray(markers=markers)
