"""A run's log as a ROS 1 bag and as MCAP (ROS 2 message encoding, CDR), with standard messages.

:func:`write_bags` turns the columns of a :class:`~vinespray.runlog.RunLog` (see
:data:`vinespray.runlog.COLUMNS`) into the messages the ROS nodes exchange, on the same topics
(:mod:`vinespray.ros_names`, made absolute), stamped with the run's time. The robot's interface
is logged at every control step; status and visualisation topics at their own low rates, as the
ROS controller node publishes them (``~status_rate``, ``~viz_rate``; defaults
:data:`STATUS_RATE`, :data:`VIZ_RATE`, :data:`POINT_RATE`):

=========================================== ================================ ====================
topic                                       type                             rate
=========================================== ================================ ====================
/joint_states                               sensor_msgs/JointState           every step: q
/odom                                       nav_msgs/Odometry                every step: p_base,
                                                                             v_base
/joint_group_velocity_controller/command    std_msgs/Float64MultiArray       every step: qdot_cmd
/cmd_vel                                    geometry_msgs/Twist              every step:
                                                                             v_base_cmd
/pump                                       std_msgs/Bool                    every step: pump
/diagnostics                                diagnostic_msgs/DiagnosticArray  on change and
                                                                             ``status_rate``
/vinespray/spray_position                   geometry_msgs/PointStamped       ``point_rate``:
                                                                             p_spray_meas
/vinespray/spray_target                     geometry_msgs/PointStamped       ``point_rate``: p_star
/vinespray/reference_point                  geometry_msgs/PointStamped       ``point_rate``: y_ref
/vinespray/plan                             nav_msgs/Path                    ``viz_rate``: the MPC
                                                                             plan (see below)
/vinespray/reference                        nav_msgs/Path                    once, at the start
/vinespray/foliage                          visualization_msgs/MarkerArray   once, at the start
=========================================== ================================ ====================

``/vinespray/plan`` holds the MPC's planned spray positions over its horizon where the writer is
given them (``plans``: the ROS controller node records them at ``~viz_rate``); a
:class:`~vinespray.runlog.RunLog` alone keeps only the plan's current point per step (``p_star``),
so without ``plans`` the path is the ``p_star`` the controller went on to use over the next
horizon (``mpc.horizon`` x ``mpc.dt``), marked ``frame_id`` ``odom`` like the rest.

The files are compressed: the ROS 1 bag in bz2 chunks (``compression="lz4"`` writes faster and
larger files, which Debian's ``rosbag`` reads with ``python3-roslz4``), the MCAP file in zstd
chunks. Written by :func:`vinespray.bagfile.write_bag` (rosbags; no ROS installation needed,
never rospy), atomically.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from vinespray import ros_names as names
from vinespray.bagfile import Compression, Messages, write_bag
from vinespray.controller.types import FloatArray, Status
from vinespray.runlog import RunLog

log = logging.getLogger(__name__)

STATUS_RATE = 10.0  # [Hz] diagnostics are logged at least this often (and on every change)
VIZ_RATE = 2.0  # [Hz] rate of the MPC plan path (the controller node's ~viz_rate default)
POINT_RATE = 10.0  # [Hz] rate of the spray position, target and reference points
REFERENCE_SAMPLE = 0.05  # [s] reference time between the reference path's points
#: One MPC plan: its time [s] (run time, as the log's ``t``) and its (M, 2) world [x, z] [m].
Plan = tuple[float, FloatArray]
IntArray = npt.NDArray[np.intp]

_LEVELS = {"running": 0, "finished": 0, "degraded": 1, "stopping": 2, "stopped": 2}


def _topic(name: str) -> str:
    return "/" + name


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
    _topic(names.PLAN_PATH): "nav_msgs/msg/Path",
    _topic(names.REFERENCE_PATH): "nav_msgs/msg/Path",
    _topic(names.FOLIAGE): "visualization_msgs/msg/MarkerArray",
}
"""Every topic of a bag and its message type."""

_JOINT_STATES, _ODOMETRY, _JOINT_VELOCITY, _BASE_VELOCITY, _PUMP = (
    _topic(names.JOINT_STATES),
    _topic(names.ODOMETRY),
    _topic(names.JOINT_VELOCITY),
    _topic(names.BASE_VELOCITY),
    _topic(names.PUMP),
)
_POINTS = (
    _topic(names.SPRAY_POSITION),
    _topic(names.SPRAY_TARGET),
    _topic(names.REFERENCE_POINT),
)


def _path(m: Messages, t: float, xz: FloatArray, y: float) -> Any:
    header = m.header(t, names.ODOM_FRAME)
    poses = [
        m.make("geometry_msgs/msg/PoseStamped", header=header, pose=m.pose(x, y, z))
        for x, z in xz.tolist()
    ]
    return m.make("nav_msgs/msg/Path", header=header, poses=poses)


def _static_messages(run: RunLog, m: Messages, t0: float) -> Iterator[tuple[str, Any]]:
    """The reference path and the foliage band outlines, once."""
    y = run.config.robot.canopy_y
    ref = run.reference
    n = max(int(ref.duration / REFERENCE_SAMPLE), 1) + 1
    pos = np.asarray(ref.position(np.linspace(0.0, ref.duration, n)), dtype=float)
    yield _topic(names.REFERENCE_PATH), _path(m, t0, pos, y)
    header = m.header(t0, names.ODOM_FRAME)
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


def _status_message(m: Messages, header: Any, status: str, reason: str, tau: float) -> Any:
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


def _reasons(run: RunLog) -> Callable[[float], str]:
    """The status reason in force at run time t (from the run's events)."""
    times = [e.t for e in run.events]
    texts = [e.reason for e in run.events]

    def at(t: float) -> str:
        i = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
        return texts[i] if i >= 0 else ""

    return at


def plans_from_columns(run: RunLog, times: FloatArray) -> list[Plan]:
    """For each of ``times`` [s] (run time), the ``p_star`` the controller used over the next
    MPC horizon, one point per MPC step: the plan path when the log holds no plans."""
    t, p_star = run.columns["t"], run.columns["p_star"]
    mpc = run.config.mpc
    offsets = mpc.dt * np.arange(mpc.horizon + 1)
    plans: list[Plan] = []
    for t_k in times.tolist():
        idx = np.unique(np.searchsorted(t, t_k + offsets - 1e-9))
        idx = idx[idx < t.size]
        xz = p_star[idx]
        plans.append((t_k, xz[np.isfinite(xz).all(axis=1)]))
    return plans


def _samples(t: FloatArray, rate: float) -> IntArray:
    """Indices of the steps at times ``t`` [s] that a topic at ``rate`` [Hz] takes: the first
    step at or after each multiple of 1/rate from the first step (none for rate 0)."""
    if rate <= 0 or t.size == 0:
        return np.zeros(0, dtype=int)
    if math.isinf(rate):
        return np.arange(t.size)
    grid = np.arange(t[0], t[-1] + 1e-9, 1.0 / rate)
    return np.unique(np.searchsorted(t, grid - 1e-9))


def run_messages(
    run: RunLog,
    m: Messages,
    *,
    start_time: float = 0.0,
    status_rate: float = STATUS_RATE,
    viz_rate: float = VIZ_RATE,
    point_rate: float = POINT_RATE,
    plans: Sequence[Plan] | None = None,
) -> Iterator[tuple[str, float, Any]]:
    """Every message of the run's log as ``(topic, t [s], message)``, in time order, stamped
    ``start_time`` [s] + the run's time; diagnostics on every status change and at
    ``status_rate`` [Hz], the spray points at ``point_rate`` and the plan paths at ``viz_rate``
    [Hz] (0: none), from ``plans`` if given (else :func:`plans_from_columns` of the columns)."""
    c = run.columns
    q_all, p_base_all, v_base_all = run.best("q"), run.best("p_base"), run.best("v_base")
    t_run: FloatArray = c["t"]
    if t_run.size == 0:
        return
    t_all = (t_run + start_time).tolist()
    y = run.config.robot.canopy_y
    joints = list(names.JOINT_NAMES)
    frame, child = names.ODOM_FRAME, names.BASE_FRAME
    reason_at = _reasons(run)
    empty = np.zeros(0)
    layout = m.make(
        "std_msgs/msg/MultiArrayLayout",
        dim=[m.make("std_msgs/msg/MultiArrayDimension", label="joints", size=7, stride=7)],
    )
    for topic, msg in _static_messages(run, m, t_all[0]):
        yield topic, t_all[0], msg
    at_points = set(_samples(t_run, point_rate).tolist())
    if plans is None:
        plans = plans_from_columns(run, t_run[_samples(t_run, viz_rate)])
    plan_times = np.array([p[0] for p in plans], dtype=float)
    next_plan = 0
    points = (
        c["p_spray_meas"],
        np.column_stack([c["p_star"][:, 0], np.full(t_run.size, y), c["p_star"][:, 1]]),
        np.column_stack([c["y_ref"][:, 0], np.full(t_run.size, y), c["y_ref"][:, 1]]),
    )
    pumps = [m.make("std_msgs/msg/Bool", data=False), m.make("std_msgs/msg/Bool", data=True)]
    status_period = 1.0 / status_rate if status_rate > 0 else math.inf
    last_status: tuple[str, str] | None = None
    next_status = -math.inf
    for k, t in enumerate(t_all):
        header, header_odom = m.header(t), m.header(t, frame)
        q = q_all[k]
        if np.isfinite(q).all():
            js = m.make(
                "sensor_msgs/msg/JointState",
                header=header,
                name=joints,
                position=np.array(q, dtype=np.float64),
                velocity=empty,
                effort=empty,
            )
            yield _JOINT_STATES, t, js
        p_base, v_base = float(p_base_all[k]), float(v_base_all[k])
        if math.isfinite(p_base):
            pose = m.make("geometry_msgs/msg/PoseWithCovariance", pose=m.pose(p_base, 0.0, 0.0))
            twist = m.make(
                "geometry_msgs/msg/TwistWithCovariance",
                twist=m.make("geometry_msgs/msg/Twist", linear=m.vector(v_base)),
            )
            odom = m.make(
                "nav_msgs/msg/Odometry",
                header=header_odom,
                child_frame_id=child,
                pose=pose,
                twist=twist,
            )
            yield _ODOMETRY, t, odom
        qdot = np.array(c["qdot_cmd"][k], dtype=np.float64)
        yield (
            _JOINT_VELOCITY,
            t,
            m.make("std_msgs/msg/Float64MultiArray", layout=layout, data=qdot),
        )
        v_cmd = m.vector(float(c["v_base_cmd"][k]))
        yield _BASE_VELOCITY, t, m.make("geometry_msgs/msg/Twist", linear=v_cmd)
        yield _PUMP, t, pumps[bool(c["pump"][k] > 0.5)]
        if k in at_points:
            for topic, column in zip(_POINTS, points, strict=True):
                px, py, pz = column[k].tolist()
                if math.isfinite(px + py + pz):
                    point = m.point(px, py, pz)
                    yield (
                        topic,
                        t,
                        m.make("geometry_msgs/msg/PointStamped", header=header_odom, point=point),
                    )
        while next_plan < plan_times.size and plan_times[next_plan] <= t_run[k] + 1e-9:
            xz = plans[next_plan][1]
            next_plan += 1
            if xz.size:
                yield _topic(names.PLAN_PATH), t, _path(m, t, xz, y)
        status = Status.from_code(c["status"][k]).value
        now = (status, reason_at(float(t_run[k])))
        if now != last_status or t >= next_status:
            last_status, next_status = now, t + status_period
            yield _topic(names.DIAGNOSTICS), t, _status_message(m, header, *now, float(c["tau"][k]))


def _progress(
    run: RunLog, progress: Callable[[float], None] | None, lo: float, hi: float, start_time: float
) -> Callable[[float], None]:
    """A function of the message time t [s] that calls ``progress`` with ``lo`` .. ``hi`` as t
    goes through the run, about every 2 %."""
    if progress is None or run.columns["t"].size == 0:
        return lambda _t: None
    report = progress
    t0 = float(run.columns["t"][0]) + start_time
    span = max(float(run.columns["t"][-1]) + start_time - t0, 1e-9)
    state = {"next": 0.0}

    def at(t: float) -> None:
        f = (t - t0) / span
        if f >= state["next"]:
            state["next"] = f + 0.02
            report(lo + (hi - lo) * min(f, 1.0))

    return at


def write_ros1_bag(
    run: RunLog,
    path: str | Path,
    *,
    start_time: float = 0.0,
    compression: Compression = "bz2",
    progress: Callable[[float], None] | None = None,
    **rates: Any,
) -> Path:
    """Write the run as a ROS 1 bag at ``path`` (atomically; chunks compressed with
    ``compression``), stamped ``start_time`` [s] + the run's time; ``progress(fraction)`` follows
    the writing; ``rates`` go to :func:`run_messages`. Returns the path."""
    return write_bag(
        path,
        store="ros1",
        types=TYPES,
        messages=lambda m: run_messages(run, m, start_time=start_time, **rates),
        compression=compression,
        on_message=_progress(run, progress, 0.0, 1.0, start_time),
    )


def write_mcap(
    run: RunLog,
    path: str | Path,
    *,
    start_time: float = 0.0,
    compression: bool = True,
    progress: Callable[[float], None] | None = None,
    **rates: Any,
) -> Path:
    """Write the run as one MCAP file at ``path`` (ROS 2 Humble message definitions, CDR; zstd
    chunks with ``compression``), atomically, stamped ``start_time`` [s] + the run's time;
    ``progress(fraction)`` follows the writing; ``rates`` go to :func:`run_messages`. Returns
    the path."""
    return write_bag(
        path,
        store="ros2",
        types=TYPES,
        messages=lambda m: run_messages(run, m, start_time=start_time, **rates),
        compression="bz2" if compression else "none",  # for MCAP any but "none" means zstd
        on_message=_progress(run, progress, 0.0, 1.0, start_time),
    )


def write_bags(
    run: RunLog,
    out_dir: str | Path,
    *,
    start_time: float = 0.0,
    plans: Sequence[Plan] | None = None,
    status_rate: float = STATUS_RATE,
    viz_rate: float = VIZ_RATE,
    point_rate: float = POINT_RATE,
    compression: Compression = "bz2",
    progress: Callable[[float], None] | None = None,
) -> list[Path]:
    """Write ``out_dir/run.bag`` (ROS 1, chunks compressed with ``compression``) and
    ``out_dir/run.mcap`` (ROS 2, CDR, zstd chunks unless ``compression`` is "none"), stamped
    ``start_time`` [s] + the run's time (e.g. the ROS time its ``t = 0`` was); return both.

    ``plans`` are the MPC plans to log on ``/vinespray/plan`` (else :func:`plans_from_columns`),
    ``status_rate``, ``viz_rate`` and ``point_rate`` [Hz] the rates of the diagnostics, the plan
    and the spray points; ``progress(fraction)`` is called about every 1 % of the writing (both
    files)."""
    out = Path(out_dir)
    say = progress or (lambda _f: None)
    rates: dict[str, Any] = {
        "status_rate": status_rate,
        "viz_rate": viz_rate,
        "point_rate": point_rate,
        "plans": plans,
    }
    paths = [
        write_ros1_bag(
            run,
            out / "run.bag",
            start_time=start_time,
            compression=compression,
            progress=lambda f: say(0.5 * f),
            **rates,
        ),
        write_mcap(
            run,
            out / "run.mcap",
            start_time=start_time,
            compression=compression != "none",
            progress=lambda f: say(0.5 + 0.5 * f),
            **rates,
        ),
    ]
    say(1.0)
    log.info("wrote %s", ", ".join(str(p) for p in paths))
    return paths


__all__ = [
    "TYPES",
    "Plan",
    "plans_from_columns",
    "run_messages",
    "write_bags",
    "write_mcap",
    "write_ros1_bag",
]
