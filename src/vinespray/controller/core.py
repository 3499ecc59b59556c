"""The spray controller: one object, one method per control step (paper Figure 3).

``cmd = controller.step(feedback, now=t)`` runs at the task-space control rate. Every
``MPCConfig.dt`` it re-plans the base and arm with the task-space MPC from the measured state; in
between, the arm follows the plan's velocity profile through the task-space QP and the base takes
the plan's velocity. The simulator, the ROS node and the tests all drive this same object.

Frames: *world* (x along the row, z up, ground level), *vehicle* (the base frame L_B, moving along
world x by ``p_base``), *arm base* (Kinova's base frame, fixed on the vehicle at the mount offset,
axes parallel to the world's). The MPC state is
``x = [p_Bx, p_Ax, p_Sz, v_Bx, v_Ax, v_Sz]`` with ``p_Ax`` the spray frame's x in the vehicle frame
and ``p_Sz`` its height above the ground.
"""

from __future__ import annotations

import bisect
import logging
import math
import operator
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vinespray.controller.config import ControllerConfig
from vinespray.controller.safety import FeedbackMonitor, ramp_toward_zero
from vinespray.controller.types import Command, Feedback, FloatArray, Status
from vinespray.errors import ConfigError, SolverError
from vinespray.row.model import Row

log = logging.getLogger(__name__)


class _BandLookup:
    """Fast scalar test of a point against the foliage band (called every control step).

    Remembers the last boundary interval: the spray frame moves little between two steps, so
    the next point is nearly always in the same one and needs no search.
    """

    def __init__(self, row: Row) -> None:
        self._starts = [s.start for s in row.segments]
        self._segments = [
            (s.end, s.x.tolist(), s.lower.tolist(), s.upper.tolist()) for s in row.segments
        ]
        # the last interval: x range [x0, x1), its width and its lower/upper (start, rise)
        self._x0, self._x1, self._w = math.inf, -math.inf, 1.0
        self._lo = self._up = (0.0, 0.0)

    def contains(self, x: float, z: float) -> bool:
        x0 = self._x0
        if not x0 <= x < self._x1:
            i = bisect.bisect_right(self._starts, x) - 1
            if i < 0:
                return False
            end, xs, lo, up = self._segments[i]
            if x > end:
                return False
            j = min(max(bisect.bisect_right(xs, x) - 1, 0), len(xs) - 2)
            x0, x1 = xs[j], xs[j + 1]
            self._x0, self._w = x0, x1 - x0
            self._x1 = x1 if j < len(xs) - 2 else math.nextafter(x1, math.inf)  # end included
            self._lo = (lo[j], lo[j + 1] - lo[j])
            self._up = (up[j], up[j + 1] - up[j])
        f = (x - x0) / self._w
        lo_a, lo_d = self._lo
        up_a, up_d = self._up
        return lo_a + f * lo_d <= z <= up_a + f * up_d


@dataclass
class StepInfo:
    """Diagnostics of the last control step, for logging and evaluation (overwritten each step)."""

    tau: float = 0.0  # [s] reference time (advances only while running)
    #: measured spray frame position [m] (3), world (plain floats: fast on the control path)
    p_world_spray: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    roll: float = 0.0  # [rad] measured roll of the spray frame
    #: [m] planned [p_Sx, p_Sz] for now, by the plan made before this step (the paper's p_S*:
    #: at an MPC step, the end of the previous solution's first step); NaN without a plan
    p_star: list[float] = field(default_factory=lambda: [0.0, 0.0])
    p_base_plan: float = 0.0  # [m] planned base position now
    p_arm_x_plan: float = 0.0  # [m] planned arm x offset now
    mpc_solved: bool = False  # an MPC solve ran in this step
    mpc_time_s: float = 0.0  # [s] wall time of that solve
    mpc_slack: float = 0.0  # largest softened state-bound violation of that solve
    tsc_time_s: float = 0.0  # [s] wall time of the task-space step
    manipulability: float = 0.0


class SprayController:
    """MPC + task-space control + safety: feedback in, command out, with a status.

    Parameters (keyword-only) are the parts it drives: ``reference`` (a
    :class:`~vinespray.reference.LawnmowerReference`), ``row``, ``mpc`` (a
    :class:`~vinespray.mpc.TaskSpaceMPC`), ``tsc`` (a
    :class:`~vinespray.control.TaskSpaceController`), the arm-base offset on the vehicle
    ``mount_offset`` [m] (3,) and the canopy plane's world ``canopy_y`` [m].

    ``deadline_clock`` [s]: an MPC solve that takes longer than one control period on this
    clock is late, and its plan is not used (the previous plan is followed, see
    ``SafetyConfig``). The wall clock (default) on a robot; a ROS node on simulated time passes
    the ROS clock; ``None`` turns the deadline off, for a simulator whose time waits for the
    solver, so that a run does not depend on how busy the machine is.
    """

    def __init__(
        self,
        *,
        reference: object,
        row: Row,
        mpc: object,
        tsc: object,
        mount_offset: tuple[float, float, float],
        canopy_y: float,
        config: ControllerConfig | None = None,
        deadline_clock: Callable[[], float] | None = time.perf_counter,
    ) -> None:
        self.config = config or ControllerConfig()
        self.deadline_clock = deadline_clock
        self.reference = reference
        self.row = row
        self.mpc = mpc
        self.tsc = tsc
        self.arm = tsc.arm  # type: ignore[attr-defined]
        mpc_cfg = mpc.cfg  # type: ignore[attr-defined]
        self._T = float(mpc_cfg.dt)
        self._N = int(mpc_cfg.horizon)
        self._v_base_max = float(min(-mpc_cfg.x_min[3], mpc_cfg.x_max[3]))
        self._a_base_max = float(min(-mpc_cfg.u_min[0], mpc_cfg.u_max[0]))
        # the command guard needs real, finite base limits around zero
        for name, lo, hi in (
            ("x_min[3]/x_max[3]", mpc_cfg.x_min[3], mpc_cfg.x_max[3]),
            ("u_min[0]/u_max[0]", mpc_cfg.u_min[0], mpc_cfg.u_max[0]),
        ):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0.0 < hi):
                raise ConfigError(
                    f"mpc.{name} = {lo}/{hi}: the base's velocity and acceleration bounds must be "
                    "finite, below and above zero"
                )
        self._mount = np.asarray(mount_offset, dtype=float)
        self._mount_list: list[float] = self._mount.tolist()
        self._p_sy_arm = float(canopy_y - self._mount[1])  # desired spray y, arm-base frame
        self._band = _BandLookup(row)
        safety = self.config.safety
        self._monitor = FeedbackMonitor(
            safety, q_min=self.arm.q_min, q_max=self.arm.q_max, v_base_max=self._v_base_max
        )
        self._qdot_max = np.asarray(self.arm.qdot_max, dtype=float)
        self._neg_qdot_max = -self._qdot_max
        self._qdot_max_list: list[float] = self._qdot_max.tolist()
        self._neg_qdot_max_list: list[float] = self._neg_qdot_max.tolist()
        self._dt = self.config.control_dt
        self._step_dt = self._dt
        self.info = StepInfo()
        # state
        self.status = Status.RUNNING
        self.reason = ""
        self._latched = ""  # a fault that needs an explicit resume() (stop request, ...)
        self._fault_at = -math.inf  # [s] controller time of the last transient fault
        self._tau = 0.0
        self._last_now: float | None = None
        self._plan_tau = 0.0
        self._plan_x: FloatArray | None = None  # (N+1, 6) planned states
        self._plan_u: FloatArray | None = None  # (N, 3) planned inputs
        #: step k -> (x[k], u[k]) as lists, made when first needed (plain floats are fast to use)
        self._plan_rows: dict[int, tuple[list[float], list[float]]] = {}
        self._next_mpc = 0.0
        self._mpc_failures = 0
        self._v_base_cmd = 0.0
        self._v_task_cmd = np.zeros(2)  # commanded arm task velocity [v_Ax, v_Sz] [m/s]
        self._qdot_cmd = np.zeros(7)
        self._prev_fb: Feedback | None = None
        self._duration = float(reference.duration)  # type: ignore[attr-defined]

    # ------------------------------------------------------------------ public interface
    @property
    def done(self) -> bool:
        """True once the row is finished and the robot is at rest."""
        return self.status is Status.FINISHED and self._at_rest()

    @property
    def tau(self) -> float:
        """[s] reference time: how far along the lawnmower reference the controller is."""
        return self._tau

    @property
    def plan_states(self) -> list[list[float]] | None:
        """The current MPC plan's states ``x(0..N)`` (N+1 rows of
        ``[p_Bx, p_Ax, p_Sz, v_Bx, v_Ax, v_Sz]``, a fresh copy), or None before the first plan."""
        return None if self._plan_x is None else self._plan_x.tolist()

    def request_stop(self, reason: str = "stop requested") -> None:
        """Stop safely and stay stopped until :meth:`resume` is called."""
        self._latched = reason
        self._begin_stop(reason)

    def resume(self) -> None:
        """Clear a latched stop; the controller resumes once the feedback is good."""
        self._latched = ""

    def step(self, feedback: Feedback | None, *, now: float) -> Command:
        """One control step at controller time ``now`` [s] with the latest ``feedback``.

        ``feedback`` may be ``None`` or the same as last time (no new measurement): the last fresh
        one is used until it is older than the feedback time-out, then the controller stops.
        """
        dt = self._dt if self._last_now is None else max(now - self._last_now, 0.0)
        self._last_now = now
        self._step_dt = dt  # [s] since the last command: the rate limits use the real step
        info = self.info
        info.mpc_solved = False
        previous_fresh = self._monitor.last_fresh
        fault = self._monitor.check(feedback, now, self._qdot_cmd)
        fb = self._monitor.last_fresh
        if fault:
            self._fault_at = now
            self._begin_stop(fault)
        elif fb is not None and fb is not previous_fresh and self.status is not Status.FINISHED:
            if self._monitor.odometry_jumped(fb, previous_fresh):
                jump = fb.p_base - previous_fresh.p_base  # type: ignore[union-attr]
                self._set_degraded(f"odometry jumped by {jump:+.3f} m; re-planning from it")
                self._next_mpc = self._tau  # re-plan at once from the new position
        if fb is None:  # nothing measured yet: hold still
            return self._finish_command(now, 0.0, np.zeros(7), pump=False)

        self._measure(fb)
        if self.status in (Status.STOPPING, Status.STOPPED):
            if self._may_resume(now, fault):
                self._resume_running()
            else:
                return self._stopping_command(now, dt)
        if self.status is Status.FINISHED:
            return self._stopping_command(now, dt)

        self._tau += min(dt, 2.0 * self._dt)  # a late call does not skip the reference ahead
        if self._tau >= self._duration + self.config.tail:
            self.status, self.reason = Status.FINISHED, ""
            return self._stopping_command(now, dt)
        if self._tau >= self._next_mpc - 1e-9 or self._plan_x is None:
            self._record_plan_now()  # p_S*: what the previous plan predicted for this instant
            self._replan(fb, now)
            if self.status is Status.STOPPING:
                return self._stopping_command(now, dt)
        return self._track(fb, now, dt)

    # ------------------------------------------------------------------ internals
    def _measure(self, fb: Feedback) -> None:
        """Spray frame position [m] in the world and the MPC's measured positions."""
        self._kinematics = self.arm.evaluate(fb.q)  # (p (3,), roll, J (4, 7)), reused by the QP
        self._p_arm_spray = self._kinematics[0]
        self._roll = float(self._kinematics[1])
        ax, ay, az = self._p_arm_spray.tolist()
        mx, my, mz = self._mount_list
        self.info.p_world_spray = [fb.p_base + mx + ax, my + ay, mz + az]
        self.info.roll = self._roll

    def _replan(self, fb: Feedback, now: float) -> None:
        p = self.info.p_world_spray
        x0 = np.array(
            [
                fb.p_base,
                p[0] - fb.p_base,
                p[2],
                self._v_base_cmd,
                self._v_task_cmd[0],
                self._v_task_cmd[1],
            ]
        )
        y_ref = self.reference.window(self._tau, self._N, self._T)  # type: ignore[attr-defined]
        clock = self.deadline_clock
        t0 = time.perf_counter()
        c0 = 0.0 if clock is None else clock()
        try:
            sol = self.mpc.solve(x0, y_ref)  # type: ignore[attr-defined]
            ok = bool(sol.found)
        except Exception as exc:  # a failed solve must never stop the loop uncontrolled
            log.warning("MPC solve raised %s", exc)
            sol, ok = None, False
        elapsed = time.perf_counter() - t0
        self.info.mpc_solved, self.info.mpc_time_s = True, elapsed
        self._next_mpc += self._T
        if self._next_mpc <= self._tau:
            self._next_mpc = self._tau + self._T
        late = clock is not None and clock() - c0 > self._dt  # must fit in one control period
        if ok and (not late or self._plan_x is None):  # late but nothing better to follow
            self._plan_tau = self._tau
            self._plan_x, self._plan_u = np.array(sol.x, dtype=float), np.array(sol.u, dtype=float)
            self._plan_rows.clear()
            if late:
                self._set_degraded("MPC took longer than its step; using its late plan")
                return
            self.info.mpc_slack = float(getattr(sol, "slack_max", 0.0))
            self._mpc_failures = 0
            if self.status is Status.DEGRADED and self.reason.startswith("MPC"):
                self.status, self.reason = Status.RUNNING, ""
            return
        self._mpc_failures += 1
        why = "took longer than its step" if ok else f"failed ({getattr(sol, 'status', 'error')})"
        limit = self.config.safety.mpc_fallback_steps
        if self._plan_x is None or self._mpc_failures > limit:
            self._latched = f"MPC {why} {self._mpc_failures} times in a row"
            self._begin_stop(self._latched)
        else:
            self._set_degraded(
                f"MPC {why}; following the previous plan ({self._mpc_failures}/{limit})"
            )

    def _plan_at(self, s: float, ahead: float = 0.0) -> tuple[list[float], list[float]] | None:
        """Planned positions ``[p_Bx, p_Ax, p_Sz]`` ``s`` [s] after the plan's start and planned
        velocities ``[v_Bx, v_Ax, v_Sz]`` ``ahead`` [s] later (constant acceleration over each
        MPC step); None past the plan's end."""
        assert self._plan_x is not None and self._plan_u is not None
        T = self._T
        s_v = s + ahead
        k = int(s // T)
        k_v = int(s_v // T)
        if k >= self._N or k_v >= self._N:
            return None
        if k < 0:
            k, s = 0, 0.0
        else:
            s -= k * T
        if k_v < 0:
            k_v, s_v = 0, 0.0
        else:
            s_v -= k_v * T
        x, u = self._plan_row(k)
        h = 0.5 * s * s
        pos = [
            x[0] + x[3] * s + u[0] * h,
            x[1] + x[4] * s + u[1] * h,
            x[2] + x[5] * s + u[2] * h,
        ]
        x, u = self._plan_row(k_v)
        vel = [x[3] + u[0] * s_v, x[4] + u[1] * s_v, x[5] + u[2] * s_v]
        return pos, vel

    def _plan_row(self, k: int) -> tuple[list[float], list[float]]:
        """The plan's state ``x[k]`` (6) and input ``u[k]`` (3) as lists (cached)."""
        row = self._plan_rows.get(k)
        if row is None:
            assert self._plan_x is not None and self._plan_u is not None
            row = self._plan_rows[k] = (self._plan_x[k].tolist(), self._plan_u[k].tolist())
        return row

    def _record_plan_now(self) -> None:
        """Log the current plan's prediction for this instant (NaN when there is no plan)."""
        info = self.info
        planned = None if self._plan_x is None else self._plan_at(self._tau - self._plan_tau)
        if planned is None:
            info.p_base_plan = info.p_arm_x_plan = math.nan
            info.p_star = [math.nan, math.nan]
        else:
            pos = planned[0]
            info.p_base_plan, info.p_arm_x_plan = pos[0], pos[1]
            info.p_star = [pos[0] + pos[1], pos[2]]

    def _track(self, fb: Feedback, now: float, dt: float) -> Command:
        s_now = self._tau - self._plan_tau
        planned = self._plan_at(s_now, 0.5 * self._dt)  # mid-step velocity: exact for a ramp
        if planned is None:
            self._latched = "MPC plan ran out"
            self._begin_stop(self._latched)
            return self._stopping_command(now, dt)
        pos, v_mid = planned
        info = self.info
        p = info.p_world_spray
        if not info.mpc_solved:
            info.p_base_plan, info.p_arm_x_plan = pos[0], pos[1]
            info.p_star = [pos[0] + pos[1], pos[2]]
        k_fb = self.config.plan_feedback
        v_ax = v_mid[1] + k_fb * (pos[0] + pos[1] - p[0])
        v_sz = v_mid[2] + k_fb * (pos[2] - p[2])
        t0 = time.perf_counter()
        try:
            res = self.tsc.track(  # type: ignore[attr-defined]
                fb.q,
                v_ax,
                v_sz,
                y_desired=self._p_sy_arm,
                dt=self._dt,
                kinematics=self._kinematics,
            )
        except SolverError as exc:
            self._latched = f"task-space QP failed: {exc}"
            self._begin_stop(self._latched)
            return self._stopping_command(now, dt)
        info.tsc_time_s = time.perf_counter() - t0
        info.manipulability = res.manipulability
        qdot = res.qdot
        self._v_task_cmd[0], self._v_task_cmd[1] = v_mid[1], v_mid[2]
        v_base = float(v_mid[0])
        lead = self.config.pump_lead
        # over foliage, and only while the reference runs (not while coming to rest after it)
        pump = self._tau <= self._duration and self._band.contains(
            p[0] + lead * (v_base + v_ax), p[2] + lead * v_sz
        )
        return self._finish_command(now, v_base, qdot, pump=pump)

    def _finish_command(
        self, now: float, v_base: float, qdot: FloatArray, *, pump: bool
    ) -> Command:
        """Guard the command: finite, within velocity limits, base within its acceleration."""
        q_list = qdot.tolist()
        # a sum of Python floats is not finite if any term is NaN or infinite
        if not math.isfinite(v_base + sum(q_list)):
            self._latched = "computed a non-finite command"
            self._begin_stop(self._latched)
            v_base = self._v_base_cmd if math.isfinite(self._v_base_cmd) else 0.0
            qdot = np.where(np.isfinite(self._qdot_cmd), self._qdot_cmd, 0.0)
            q_list = qdot.tolist()
            pump = False
        dv = self._a_base_max * self._step_dt
        v_prev = self._v_base_cmd
        v_base = min(max(v_base, v_prev - dv, -self._v_base_max), v_prev + dv, self._v_base_max)
        if not (
            all(map(operator.le, self._neg_qdot_max_list, q_list))
            and all(map(operator.le, q_list, self._qdot_max_list))
        ):  # (the task-space QP keeps within them: this is the last guard)
            qdot = np.minimum(np.maximum(qdot, self._neg_qdot_max), self._qdot_max)
        self._v_base_cmd = v_base
        self._qdot_cmd = qdot
        return Command(
            t=now, v_base=v_base, qdot=qdot, pump=pump, status=self.status, reason=self.reason
        )

    def _stopping_command(self, now: float, dt: float) -> Command:
        v_base = float(ramp_toward_zero(np.array(self._v_base_cmd), self._a_base_max * dt))
        qdot = ramp_toward_zero(self._qdot_cmd, self.config.safety.joint_accel_max * dt)
        self._v_task_cmd[:] = 0.0
        cmd = self._finish_command(now, v_base, qdot, pump=False)
        if self.status is Status.STOPPING and self._at_rest():
            self.status = Status.STOPPED
            log.info("stopped: %s", self.reason)
        return cmd

    def _at_rest(self) -> bool:
        return self._v_base_cmd == 0.0 and not self._qdot_cmd.any()

    def _begin_stop(self, reason: str) -> None:
        if self.status in (Status.RUNNING, Status.DEGRADED):
            log.warning("safe stop: %s", reason)
            self.status = Status.STOPPING
        if self.status is not Status.FINISHED:
            self.reason = self._latched or reason  # a latched stop keeps saying why it holds

    def _set_degraded(self, reason: str) -> None:
        if self.status in (Status.RUNNING, Status.DEGRADED):
            if self.reason != reason:
                log.warning("degraded: %s", reason)
            self.status, self.reason = Status.DEGRADED, reason

    def _may_resume(self, now: float, fault: str) -> bool:
        return (
            self.status is Status.STOPPED
            and not fault
            and not self._latched
            and now - self._fault_at >= self.config.safety.resume_after
        )

    def _resume_running(self) -> None:
        log.info("resuming after: %s", self.reason)
        self.status, self.reason = Status.RUNNING, ""
        self._plan_x = None  # re-plan from rest at once
        self._next_mpc = self._tau
        self._mpc_failures = 0
