"""``vinespray-ros sim``: the simulated robot (MuJoCo or kinematic plant) as a ROS 1 node.

It takes the controller's commands (``joint_group_velocity_controller/command``, ``cmd_vel``,
``pump``), steps the plant at the control rate and publishes ``joint_states``, ``odom`` and, as
the time source, ``/clock`` (run the controller with ``/use_sim_time`` true). Real time by
default; ``~real_time_factor`` runs it faster (0: as fast as it can, for ``~lockstep`` only), and
``~lockstep`` makes each step wait for the controller's commands (deterministic and fast, for
tests and batch runs).
Like a robot's drivers it drops velocity commands older than ``~command_timeout``. Private
parameters: :class:`vinespray.ros.settings.SimNodeSettings`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time
from typing import Any

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, Header

from vinespray import ros_names as names
from vinespray.assembly import start_state
from vinespray.config import run_config
from vinespray.controller.types import FloatArray
from vinespray.io_util import atomic_write
from vinespray.robot import Gen3Sprayer
from vinespray.ros.conversions import (
    base_velocity,
    joint_state_msg,
    joint_velocities,
    odometry_msg,
    stamp_to_sec,
)
from vinespray.ros.settings import SimNodeSettings, from_params
from vinespray.row.io import load_row
from vinespray.runlog import split_columns
from vinespray.sim.plants import build_plant

#: Columns of the robot's log, one row per step.
SIM_LAYOUT: dict[str, int] = {
    "t": 1,  # [s] sim time of the state
    "q": 7,  # [rad] true joint positions
    "p_base": 1,  # [m] true base position
    "v_base": 1,  # [m/s] true base velocity
    "v_base_cmd": 1,  # [m/s] base velocity applied over the next step
    "qdot_cmd": 7,  # [rad/s] joint velocities applied over the next step
    "pump": 1,  # 1 = pump on over the next step
    "command_ms": 1,  # [ms] wall time from publishing the state to the step's last command
}

#: [s] wall time between publishing the state and the clock in lockstep, so that the controller's
#: step at that time normally finds the state already received (two topics, no common order).
LOCKSTEP_SETTLE = 0.0003


class SimNode:
    """The plant, its ROS interfaces and its step loop."""

    def __init__(self, settings: SimNodeSettings) -> None:
        self.settings = settings
        row = load_row(settings.row)
        config = run_config(settings.config, preset=settings.preset)
        if settings.plant:
            config = config.replace(sim=dataclasses.replace(config.sim, plant=settings.plant))
        arm = Gen3Sprayer(config.robot)
        self.plant = build_plant(config.sim, arm, start_state(config, row, arm))
        rate = settings.rate or config.controller.control_rate
        self.dt_ns = round(1e9 / rate)
        self.dt = self.dt_ns * 1e-9
        self.n_joints = len(settings.joints)
        self._cond = threading.Condition()
        self._qdot = np.zeros(self.n_joints)
        self._v_base = 0.0
        self._pump = False
        self._t_qdot = self._t_base = -math.inf  # [s] sim time the commands were received
        self._counts = [0, 0, 0, 0]  # messages received: joint velocities, base, pump, step
        self._skew = [0, 0, 0]  # command counts minus step count after the last resync
        self._step_t = -math.inf  # [s] controller time of the last step message
        self._wall_cmd = math.nan  # [s] wall time the last command message arrived
        self._t = 0.0
        self.log: list[list[float]] = []  # rows of SIM_LAYOUT

        def pub(name: str, kind: Any) -> rospy.Publisher:
            return rospy.Publisher(name, kind, queue_size=10, tcp_nodelay=True)

        self.pub_joints = pub(names.JOINT_STATES, JointState)
        self.pub_odom = pub(names.ODOMETRY, Odometry)
        self.pub_clock = pub("/clock", Clock) if settings.publish_clock else None
        self.sub_qdot = rospy.Subscriber(
            names.JOINT_VELOCITY, Float64MultiArray, self._on_qdot, queue_size=10, tcp_nodelay=True
        )
        self.sub_base = rospy.Subscriber(
            names.BASE_VELOCITY, Twist, self._on_base, queue_size=10, tcp_nodelay=True
        )
        rospy.Subscriber(names.PUMP, Bool, self._on_pump, queue_size=10, tcp_nodelay=True)
        self.sub_step = rospy.Subscriber(
            names.STEP, Header, self._on_step, queue_size=10, tcp_nodelay=True
        )

    # ------------------------------------------------------------------ commands
    def _on_qdot(self, msg: Float64MultiArray) -> None:
        self._take(0, "joint velocity", lambda: joint_velocities(msg, self.n_joints))

    def _on_base(self, msg: Twist) -> None:
        self._take(1, "base velocity", lambda: base_velocity(msg))

    def _take(self, i: int, what: str, parse: Any) -> None:
        """Store a velocity command (``i``: 0 joints, 1 base) unless ``parse()`` rejects it."""
        try:
            value = parse()
        except ValueError as exc:
            rospy.logwarn_throttle(5.0, f"{what} command ignored: {exc}")
            return
        with self._cond:
            if i == 0:
                self._qdot, self._t_qdot = value, self._t
            else:
                self._v_base, self._t_base = value, self._t
            self._received(i)

    def _on_pump(self, msg: Bool) -> None:
        with self._cond:
            self._pump = bool(msg.data)
            self._received(2)

    def _on_step(self, msg: Header) -> None:
        with self._cond:
            self._step_t = stamp_to_sec(msg.stamp)
            self._received(3)

    def _received(self, i: int) -> None:
        """Count a message of kind ``i`` (called under the condition's lock)."""
        self._counts[i] += 1
        if i < 3:
            self._wall_cmd = time.perf_counter()
        self._cond.notify_all()

    def _step_complete(self, t: float) -> bool:
        """True once the controller's step for sim time ``t`` [s] and all its commands arrived."""
        n_step = self._counts[3]
        return self._step_t >= t - 1e-6 and all(
            self._counts[i] >= n_step + self._skew[i] for i in range(3)
        )

    def _resync(self) -> None:
        """After a lockstep time-out: count commands from here (a message may have been lost)."""
        self._skew = [self._counts[i] - self._counts[3] for i in range(3)]

    def _commands(self, t: float) -> tuple[float, FloatArray, bool]:
        """The commands to apply from sim time ``t`` [s]: stale velocities are dropped."""
        timeout = self.settings.command_timeout
        with self._cond:
            v = self._v_base if t - self._t_base <= timeout else 0.0
            qdot = self._qdot if t - self._t_qdot <= timeout else np.zeros(self.n_joints)
            return v, qdot, self._pump

    # ------------------------------------------------------------------ the step loop
    def _wait_for_controller(self) -> None:
        deadline = time.monotonic() + self.settings.wait_for_controller
        while not rospy.is_shutdown() and time.monotonic() < deadline:
            connected = (
                self.pub_joints.get_num_connections() > 0
                and self.pub_odom.get_num_connections() > 0
                and self.sub_qdot.get_num_connections() > 0
                and self.sub_base.get_num_connections() > 0
                and self.sub_step.get_num_connections() > 0
            )
            if connected:
                return
            self._publish(0)
            time.sleep(0.05)
        rospy.logwarn("no controller connected; stepping anyway")

    def _publish(self, k: int, *, settle: float = 0.0) -> None:
        """Publish the state at step ``k``, then (``settle`` [s] of wall time later) the clock."""
        if self.pub_clock is None:  # ROS time is someone else's (wall time): stamp with it
            stamp = rospy.get_rostime()
        else:
            t_ns = k * self.dt_ns
            stamp = rospy.Time(t_ns // 1_000_000_000, t_ns % 1_000_000_000)
        q, qdot, p_base, v_base = self.plant.state()
        s = self.settings
        self.pub_joints.publish(joint_state_msg(stamp, s.joints, q, qdot))
        self.pub_odom.publish(
            odometry_msg(
                stamp, p_base, v_base, frame_id=s.frame_id, child_frame_id=s.child_frame_id
            )
        )
        if self.pub_clock is not None:  # after the state, so a step at this time finds it
            if settle > 0:
                time.sleep(settle)
            self.pub_clock.publish(Clock(clock=stamp))

    def run(self) -> None:
        """Step until ROS shuts down or ``~max_duration`` of sim time has passed."""
        s = self.settings
        if s.lockstep:
            self._wait_for_controller()
        rtf = s.real_time_factor
        wall0 = time.monotonic()
        k = 0
        while not rospy.is_shutdown():
            t = k * self.dt_ns * 1e-9
            with self._cond:
                self._t = t
                n_cmd = sum(self._counts[:3])
            sent = time.perf_counter()
            self._publish(k, settle=LOCKSTEP_SETTLE if s.lockstep else 0.0)
            if s.lockstep:
                with self._cond:
                    if not self._cond.wait_for(
                        functools.partial(self._step_complete, t), timeout=s.lockstep_timeout
                    ):
                        self._resync()
            elif rtf > 0:
                target = wall0 + (k + 1) * self.dt / rtf
                delay = target - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -10 * self.dt / rtf:  # far behind: do not try to catch up
                    wall0 -= delay
            with self._cond:
                arrived = sum(self._counts[:3]) >= n_cmd + 3
                latency = self._wall_cmd - sent if arrived else math.nan
            v, qdot, pump = self._commands(t)
            q, _, p_base, v_base = self.plant.state()
            self.log.append(
                [t, *q.tolist(), p_base, v_base, v, *qdot.tolist(), float(pump), 1e3 * latency]
            )
            self.plant.apply(v, qdot)
            self.plant.advance(self.dt)
            k += 1
            if s.max_duration and t >= s.max_duration:
                rospy.signal_shutdown("max_duration reached")

    def write_log(self) -> None:
        """Write the robot's log to ``~log`` (.npz), if set."""
        if not self.settings.log:
            return
        with atomic_write(self.settings.log, mode="wb") as fh:
            np.savez(fh, **split_columns(self.log, SIM_LAYOUT))  # type: ignore[arg-type]


def read_settings() -> SimNodeSettings:
    """The node's settings from its private parameters."""
    return from_params(SimNodeSettings, rospy.get_param("~", {}))


def main(argv: list[str]) -> int:
    """Run the robot node until ROS shuts down; ``argv`` carries the ROS remappings."""
    rospy.init_node("vinespray_robot", argv=argv)
    node = SimNode(read_settings())
    try:
        node.run()
    finally:
        node.write_log()
    return 0
