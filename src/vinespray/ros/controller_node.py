"""``vinespray-ros controller``: the spray controller as a ROS 1 node (rospy plumbing only).

Subscribes ``joint_states`` (sensor_msgs/JointState) and ``odom`` (nav_msgs/Odometry); every
control period, on a ROS-time timer (so ``/use_sim_time`` with a simulator's ``/clock`` works), it
steps :class:`vinespray.controller.SprayController` with the newest feedback and publishes
``joint_group_velocity_controller/command`` (std_msgs/Float64MultiArray), ``cmd_vel``
(geometry_msgs/Twist) and ``pump`` (std_msgs/Bool); ``diagnostics`` carries its status and reason.
After them ``vinespray/step`` (std_msgs/Header) carries the step's time, so a simulator in
lockstep knows which step the commands belong to. ``~stop`` and ``~resume`` (std_srvs/Trigger)
request a safe stop and clear it. RViz gets the reference and the MPC plan
(``vinespray/reference``, ``vinespray/plan``: nav_msgs/Path) and the foliage band
(``vinespray/foliage``: visualization_msgs/MarkerArray). All names are relative, so they can be
remapped. Private parameters: :class:`vinespray.ros.settings.ControllerNodeSettings`.

With ``~lockstep`` (a lockstep simulator) each step first waits, up to ``~lockstep_timeout`` of
wall time, for the joint state and odometry stamped at the step's time: the clock and the state
arrive on different topics in no fixed order, and a step on the previous state would make the
run differ from the in-process one (docs/ros.md, "Lockstep accuracy").

If ROS time stops (a simulator publishing ``/clock`` died), a wall-clock watchdog keeps stepping
the controller after ``~clock_timeout``, one control period of extrapolated time per period of
wall time, so the stale feedback stops the robot (with its usual deceleration ramp) as it would
in real time. ROS time that jumps backwards latches a safe stop.

With ``~exit_when_done`` the node exits 0 once the row is finished, and
:data:`~vinespray.ros.stops.EXIT_STOPPED` (3) on a safe stop that is final or has not resumed
within ``~stop_timeout`` (:class:`vinespray.ros.stops.StopWatch`), with the reason on one line.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import rospy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, Header
from std_srvs.srv import Trigger, TriggerResponse
from visualization_msgs.msg import MarkerArray

from vinespray import ros_names as names
from vinespray.assembly import build_run
from vinespray.config import run_config, say_warnings
from vinespray.controller import Command, Feedback, Status
from vinespray.controller.types import Fault
from vinespray.errors import ConfigError, VinesprayError
from vinespray.ros.conversions import (
    command_msgs,
    diagnostics_msg,
    foliage_markers,
    path_msg,
)
from vinespray.ros.feedback import FeedbackAssembler
from vinespray.ros.runlog import RosRunLog
from vinespray.ros.settings import ControllerNodeSettings, from_params
from vinespray.ros.stops import EXIT_STOPPED, StopWatch
from vinespray.row.io import load_row

log = logging.getLogger(__name__)

REFERENCE_SAMPLE = 0.05  # [s] reference time between the reference path's points


class ControllerNode:
    """The controller, its ROS interfaces, the watchdog and the run log."""

    def __init__(self, settings: ControllerNodeSettings) -> None:
        self.settings = settings
        self.row = load_row(settings.row)
        self.config = run_config(settings.config, preset=settings.preset)
        say_warnings(self.config)  # (the run starts here; the sim node and the launcher say none)
        # an MPC solve longer than a control period is late on the clock the controller runs on:
        # the wall clock on a robot, the ROS clock on simulated time (which does not move while
        # a lockstep simulator waits for the controller, and does at real_time_factor 1)
        self.sim_time = bool(rospy.get_param("/use_sim_time", False))
        clock = rospy.get_time if self.sim_time else time.perf_counter
        self.parts = build_run(self.config, self.row, deadline_clock=clock)
        self.arm, self.ctl = self.parts.arm, self.parts.controller
        self.dt = self.config.controller.control_dt
        self.timeout = self.config.controller.safety.feedback_timeout
        self.canopy_y = self.config.robot.canopy_y
        self.feedback = FeedbackAssembler(settings.joints, odom_offset=settings.odom_offset)
        self.runlog = RosRunLog(self.parts)
        resume_after = self.config.controller.safety.resume_after
        if settings.exit_when_done and settings.stop_timeout <= resume_after:
            raise ConfigError(
                f"parameter ~stop_timeout = {settings.stop_timeout}: must be above the"
                f" configuration's controller.safety.resume_after ({resume_after} s), else no"
                " stop could resume before it ends the node"
            )
        self.stops = StopWatch(timeout=settings.stop_timeout)
        self.exit_code = 0  # of main(): EXIT_STOPPED once a safe stop ended the node
        self._held = False  # an operator's ~stop holds the controller (until ~resume)
        self._lock = threading.RLock()
        self._last_now: float | None = None  # [s] controller time of the last step
        self._real_now = math.nan  # [s] ROS time of the last timer step
        self._real_wall = math.nan  # [s] wall time of the last timer step
        self._extrapolating = False
        self._last_fb: Feedback | None = None
        self._status_key: tuple[Status, Fault | None] | None = None  # status and fault kind
        self._next_status = -math.inf
        self._next_viz = -math.inf
        self._future = ""  # why the last feedback was not used (stamped ahead of the clock)
        self._written = False
        self._hw = rospy.get_name()

        def pub(name: str, kind: Any, *, latch: bool = False, queue: int = 1) -> rospy.Publisher:
            return rospy.Publisher(name, kind, queue_size=queue, latch=latch, tcp_nodelay=True)

        self.pub_qdot = pub(names.JOINT_VELOCITY, Float64MultiArray)
        self.pub_base = pub(names.BASE_VELOCITY, Twist)
        self.pub_pump = pub(names.PUMP, Bool)
        self.pub_step = pub(names.STEP, Header, queue=10)
        self.pub_status = pub(names.DIAGNOSTICS, DiagnosticArray, queue=10)
        self.pub_reference = pub(names.REFERENCE_PATH, Path, latch=True)
        self.pub_plan = pub(names.PLAN_PATH, Path)
        self.pub_foliage = pub(names.FOLIAGE, MarkerArray, latch=True)
        rospy.Subscriber(
            names.JOINT_STATES, JointState, self._on_joint_state, queue_size=10, tcp_nodelay=True
        )
        rospy.Subscriber(
            names.ODOMETRY, Odometry, self._on_odometry, queue_size=10, tcp_nodelay=True
        )
        rospy.Service("~stop", Trigger, self._on_stop)
        rospy.Service("~resume", Trigger, self._on_resume)
        self._publish_static()

    # ------------------------------------------------------------------ callbacks
    def _on_joint_state(self, msg: JointState) -> None:
        why = self.feedback.on_joint_state(msg, arrival=time.perf_counter())
        if why:
            rospy.logwarn_throttle(5.0, f"joint state rejected: {why}")

    def _on_odometry(self, msg: Odometry) -> None:
        why = self.feedback.on_odometry(msg, arrival=time.perf_counter())
        if why:
            rospy.logwarn_throttle(5.0, f"odometry rejected: {why}")

    def _on_stop(self, _req: Any) -> TriggerResponse:
        with self._lock:
            self.ctl.request_stop("stop requested over ROS (~stop)")
            self._held = True
        return TriggerResponse(success=True, message="stopping safely; call ~resume to continue")

    def _on_resume(self, _req: Any) -> TriggerResponse:
        with self._lock:
            self.ctl.resume()
            self._held = False
        return TriggerResponse(
            success=True, message="stop cleared; resuming once the feedback is good"
        )

    # ------------------------------------------------------------------ the control loop
    def on_timer(self, event: Any) -> None:
        """One control step on ROS time (the rospy timer)."""
        now = event.current_real.to_sec()
        if self.settings.lockstep and not self.feedback.wait_for(
            now, timeout=self.settings.lockstep_timeout
        ):
            rospy.logwarn_throttle(
                5.0, f"lockstep: no state stamped {now:.3f} s within ~lockstep_timeout"
            )
        with self._lock:
            last = self._last_now
            if last is not None and abs(now - last) <= 1e-9:
                return  # no time has passed (the timer's first period under sim time)
            if last is not None and now < last:
                self.ctl.request_stop(f"ROS time went back from {last:.3f} s to {now:.3f} s")
            if self._extrapolating:
                rospy.logwarn("ROS time runs again")
                self._extrapolating = False
            self._real_now, self._real_wall = now, time.monotonic()
            self.step(now, extrapolated=False)

    def watchdog(self) -> None:
        """Keeps the controller stepping on wall time while ROS time stands still."""
        timeout = self.settings.clock_timeout
        while not rospy.is_shutdown():
            time.sleep(self.dt)
            with self._lock:
                if math.isnan(self._real_wall):
                    continue  # not started yet: nothing to protect
                stalled = time.monotonic() - self._real_wall
                if stalled < timeout:
                    continue
                if not self._extrapolating:
                    rospy.logwarn(
                        f"ROS time has not advanced for {stalled:.2f} s of wall time; "
                        "stepping on extrapolated time"
                    )
                    self._extrapolating = True
                last = self._last_now if self._last_now is not None else self._real_now
                self.step(last + self.dt, extrapolated=True)  # one period on: smooth ramps

    def step(self, now: float, *, extrapolated: bool) -> None:
        """Step the controller at ``now`` [s], publish and record (called under the lock)."""
        t0 = time.perf_counter()
        fb = self.feedback.latest()
        if fb is not None and now < fb.t <= now + self.timeout:
            # a state from a tick this timer has not seen yet (one /clock, the robot published
            # first, or this timer ran late on a busy machine): ROS time is there, so the step
            # is at its stamp, not stopped as "future"; farther ahead is dropped below
            now = fb.t
        self._last_now = now
        if fb is not None and fb.t > now + self.timeout:
            self._future = (
                f"feedback stamped {fb.t - now:.3f} s ahead of the controller's clock "
                "(clocks not synchronised? /use_sim_time?)"
            )
            rospy.logwarn_throttle(5.0, self._future)
            fb = None
        fb_new = fb is not None and fb is not self._last_fb
        arrival = self.feedback.arrival
        try:
            cmd = self.ctl.step(fb, now=now)
        except Exception as exc:  # a bug must not leave the robot on its last command
            rospy.logerr(f"controller step failed: {exc!r}; stopping")
            self.ctl.request_stop(f"controller step failed: {exc}")
            cmd = self.ctl.step(None, now=now)
        qdot_msg, base_msg, pump_msg = command_msgs(cmd)
        self.pub_qdot.publish(qdot_msg)
        self.pub_base.publish(base_msg)
        self.pub_pump.publish(pump_msg)
        t1 = time.perf_counter()
        self.pub_step.publish(Header(stamp=self._stamp(now)))
        if fb is not None:
            self._last_fb = fb
        event = self.runlog.record(
            now,
            fb,
            cmd,
            fb_new=fb_new,
            extrapolated=extrapolated,
            step_ms=1e3 * (t1 - t0),
            latency_ms=1e3 * (t1 - arrival) if fb_new else math.nan,
        )
        key = (cmd.status, cmd.fault)  # (not the reason: "0.110 s old" changes every step)
        changed = event is not None and key != self._status_key
        if changed:
            self._status_key = key
            level = rospy.loginfo if cmd.status.value in ("running", "finished") else rospy.logwarn
            level(f"status {cmd.status.value}" + (f": {cmd.reason}" if cmd.reason else ""))
        if changed or now >= self._next_status:
            self._next_status = now + 1.0 / self.settings.status_rate
            self._publish_status(now, cmd, fb, extrapolated)
        if self.settings.viz_rate > 0 and now >= self._next_viz:
            self._next_viz = now + 1.0 / self.settings.viz_rate
            self._publish_plan(now)
        if self.ctl.done and not self._written:
            self.write_log()
            if self.settings.exit_when_done:
                rospy.signal_shutdown("row finished")
        elif self.settings.exit_when_done and self.exit_code == 0:
            why = self.stops.update(cmd, now=now, latched=self.ctl.latched, held=self._held)
            if why is not None:
                self.exit_code = EXIT_STOPPED
                rospy.logerr(f"exiting with code {EXIT_STOPPED} (~exit_when_done): {why}")
                self.write_log()
                rospy.signal_shutdown(why)

    # ------------------------------------------------------------------ outputs
    def _stamp(self, now: float) -> rospy.Time:
        ns = round(max(now, 0.0) * 1e9)  # rounded (Time.from_sec truncates 0.29 to 0.289999999)
        return rospy.Time(ns // 1_000_000_000, ns % 1_000_000_000)

    def _publish_status(
        self, now: float, cmd: Command, fb: Feedback | None, extrapolated: bool
    ) -> None:
        t_j, t_o = self.feedback.stamps
        values: dict[str, object] = {
            "tau_s": self.ctl.tau,
            "reference_duration_s": self.runlog.reference.duration,
            "p_base_m": fb.p_base if fb is not None else math.nan,
            "v_base_cmd_mps": cmd.v_base,
            "pump": cmd.pump,
            "feedback_age_s": now - fb.t if fb is not None else math.nan,
            "joint_states_stamp_s": t_j,
            "odometry_stamp_s": t_o,
            "rejected_joint_states": self.feedback.rejected["joint_states"],
            "rejected_odometry": self.feedback.rejected["odometry"],
            "feedback_problem": self._future or self.feedback.problem,
            "clock": "stopped: stepping on extrapolated wall time" if extrapolated else "ok",
            "done": self.ctl.done,
        }
        self.pub_status.publish(
            diagnostics_msg(self._stamp(now), cmd.status, cmd.reason, values, hardware_id=self._hw)
        )

    def _publish_static(self) -> None:
        stamp = rospy.Time(0)
        frame, offset, y = self.settings.frame_id, self.settings.odom_offset, self.canopy_y
        ref = self.runlog.reference
        n = max(int(ref.duration / REFERENCE_SAMPLE), 1) + 1
        tau = [ref.duration * i / (n - 1) for i in range(n)]
        pos = ref.position(tau)
        self.pub_reference.publish(path_msg(stamp, frame, pos[:, 0] - offset, pos[:, 1], y=y))
        self.pub_foliage.publish(foliage_markers(stamp, frame, self.row, y=y, x_offset=offset))

    def _publish_plan(self, now: float) -> None:
        plan = self.ctl.plan_states  # (N+1, 6) planned MPC states, or None
        if plan is None:
            return
        x_row, z = plan[:, 0] + plan[:, 1], plan[:, 2]
        self.runlog.record_plan(now, np.column_stack([x_row, z]))
        x = x_row - self.settings.odom_offset
        self.pub_plan.publish(
            path_msg(self._stamp(now), self.settings.frame_id, x, z, y=self.canopy_y)
        )

    def write_log(self) -> None:
        """Write the run log into ``~log_dir`` (once; nothing when it is empty)."""
        with self._lock:
            if self._written or not self.settings.log_dir:
                self._written = True
                return
            self._written = True
            s = self.settings
            try:
                run = self.runlog.write(
                    s.log_dir,
                    bags=s.bag,
                    status_rate=s.status_rate,
                    viz_rate=s.viz_rate,
                    progress=_progress_log("writing run.bag and run.mcap"),
                )
            except (VinesprayError, OSError) as exc:
                rospy.logerr(f"could not write the run log to {self.settings.log_dir}: {exc}")
                return
        timing = run.extra["ros"]
        rospy.loginfo(
            f"run log in {self.settings.log_dir}: {timing['steps']} steps, latency "
            f"{timing['latency_ms']['median']:.2f} ms median, "
            f"{timing['latency_ms']['p99']:.2f} ms p99"
        )


def _progress_log(what: str, *, period: float = 2.0) -> Callable[[float], None]:
    """A ``progress(fraction)`` that logs ``what: NN %`` every ``period`` [s] of wall time (and
    at the end)."""
    state = {"next": time.monotonic() + period}

    def say(fraction: float) -> None:
        now = time.monotonic()
        if now >= state["next"] or fraction >= 1.0:
            state["next"] = now + period
            rospy.loginfo(f"{what}: {100 * fraction:3.0f} %")

    return say


def read_settings() -> ControllerNodeSettings:
    """The node's settings from its private parameters."""
    return from_params(ControllerNodeSettings, rospy.get_param("~", {}))


def main(argv: list[str]) -> int:
    """Run the controller node until ROS shuts down; ``argv`` carries the ROS remappings."""
    rospy.init_node("vinespray_controller", argv=argv)
    node = ControllerNode(read_settings())
    rospy.on_shutdown(node.write_log)
    rospy.Timer(rospy.Duration.from_sec(node.dt), node.on_timer, reset=True)
    threading.Thread(target=node.watchdog, name="clock-watchdog", daemon=True).start()
    rospy.loginfo(
        f"spraying {node.row.name or node.settings.row} at {1 / node.dt:.0f} Hz "
        f"(reference {node.runlog.reference.duration:.1f} s; MPC deadline on the "
        f"{'ROS clock (simulated time)' if node.sim_time else 'wall clock'})"
    )
    rospy.spin()
    return node.exit_code
