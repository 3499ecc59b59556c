"""The task-space controller: MPC task velocities in, joint velocity commands out (section 2.3).

``solve(q, v_d, qdot_d)`` is eq. 18 on its own (with the task as the primary objective, see
:mod:`vinespray.control.solvers`). ``track(q, v_x, v_z)`` is one control step: it measures the
spray frame, forms ``v_d`` from the MPC's x/z velocities and the y and roll P-controllers
(eqs. 13-15) and ``qdot_d`` from the posture P-controller (eq. 17), and solves. All task
quantities are in the arm-base frame.

*Task scaling* (beyond the paper): with the manipulability ``m = sqrt(det(J J^T))`` below
``manipulability_min`` the task is shrunk, ``v_d <- (m / manipulability_min) v_d``, so that joint
speeds stay moderate near a singularity instead of rising to the bounds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vinespray.control.config import TaskSpaceConfig
from vinespray.control.limits import PositionLimit, VelocityLimit, combine
from vinespray.control.solvers import TaskStatus, make_solver
from vinespray.control.tasks import PostureTask, SprayTask
from vinespray.errors import ConfigError, SolverError
from vinespray.robot.kinematics import Gen3Sprayer, manipulability

FloatArray = NDArray[np.float64]


class TaskSpaceResult(NamedTuple):
    """One solve of :meth:`TaskSpaceController.solve` or :meth:`~TaskSpaceController.track`."""

    qdot: FloatArray  # (7,) [rad/s] joint velocity command (a new array)
    v_d: FloatArray  # (4,) desired task velocity (v_x, v_y, v_z [m/s], roll rate [rad/s])
    qdot_d: FloatArray  # (7,) [rad/s] posture velocity (eq. 17)
    p_arm_spray: FloatArray  # (3,) [m] measured spray frame position, arm-base frame
    roll: float  # [rad] measured roll of the spray frame
    status: TaskStatus  # TRACKED (J qdot = task_scale * v_d exactly) or SATURATED (eq. 18)
    iterations: int  # active-set iterations of the QP solves
    solve_time_s: float  # [s] wall time of the QP solves
    task_scale: float  # [-] < 1 near a singularity
    manipulability: float  # [-] sqrt(det(J4D J4D^T))


def task_scale(manipulability: float, manipulability_min: float) -> float:
    """[-] factor on the task velocity: 1 above ``manipulability_min``, linear to 0 below."""
    if manipulability >= manipulability_min:
        return 1.0
    return manipulability / manipulability_min


class TaskSpaceController:
    """Joint velocities that follow the 4-D spray-frame velocity within the joint limits.

    ``arm`` gives the kinematics and limits; ``config`` the gains, weights and solver.
    """

    def __init__(self, arm: Gen3Sprayer, config: TaskSpaceConfig | None = None) -> None:
        self.arm = arm
        self.config = cfg = config or TaskSpaceConfig()
        q_d = arm.q_preferred if cfg.q_d is None else np.array(cfg.q_d, dtype=float)
        self.spray_task = SprayTask(k_y=cfg.k_y, k_roll=cfg.k_roll)
        self.posture_task = PostureTask(q_d, k_posture=cfg.k_posture)
        self.velocity_limit = VelocityLimit(arm.qdot_max, fraction=cfg.velocity_fraction)
        self.position_limit = PositionLimit(arm.q_min, arm.q_max, margin=cfg.position_margin)
        self.solver = make_solver(cfg.solver, w_p=cfg.w_p, max_iterations=cfg.max_iterations)
        #: [m] desired y of the spray frame in the arm-base frame (the canopy plane)
        self.y_desired = arm.config.canopy_y_arm

    def _period(self, dt: float | None) -> float:
        """``dt`` [s], or the configured period when None; refuses a period that is not > 0."""
        if dt is None:
            return self.config.dt
        if not 0.0 < dt < math.inf:
            raise ConfigError(f"dt = {dt}: the control period must be finite and > 0 s")
        return dt

    def bounds(self, q: ArrayLike, dt: float | None = None) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) joint velocity bounds (7,) [rad/s] at ``q`` for a period ``dt`` [s]."""
        return combine(self.position_limit, self.velocity_limit, q, self._period(dt))

    def solve(
        self,
        q: ArrayLike,
        v_d: ArrayLike,
        qdot_d: ArrayLike,
        *,
        dt: float | None = None,
        kinematics: tuple[FloatArray, float, FloatArray] | None = None,
    ) -> TaskSpaceResult:
        """eq. 18 at joint angles ``q`` (7,) [rad].

        ``v_d`` (4,): desired (v_x, v_y, v_z) [m/s] and roll rate [rad/s] of the spray frame in the
        arm-base frame; ``qdot_d`` (7,) [rad/s]: desired joint velocities (posture). ``dt`` [s]:
        period for the joint position limits (default ``config.dt``). ``kinematics`` is
        ``arm.evaluate(q)`` when the caller has it already. Raises
        :class:`~vinespray.errors.SolverError` (with ``.problem``) if the QP cannot be solved.
        """
        q = np.asarray(q, dtype=float)
        p, roll, jac = self.arm.evaluate(q) if kinematics is None else kinematics
        # the result keeps v_d and qdot_d: copies of the caller's arrays
        v_d, qdot_d = np.array(v_d, dtype=float), np.array(qdot_d, dtype=float)
        return self._solve(q, v_d, qdot_d, dt, p, roll, jac)

    def _solve(
        self,
        q: FloatArray,
        v_d: FloatArray,
        qdot_d: FloatArray,
        dt: float | None,
        p: FloatArray,
        roll: float,
        jac: FloatArray,
    ) -> TaskSpaceResult:
        """:meth:`solve` on arrays the result may keep, with the kinematics at ``q``."""
        lower, upper = self.bounds(q, dt)
        m = manipulability(jac)
        scale = task_scale(m, self.config.manipulability_min)
        try:
            v_task = v_d if scale == 1.0 else scale * v_d  # (1.0 * v_d: the same, slower)
            sol = self.solver.solve(jac, v_task, qdot_d, lower, upper)
        except SolverError as exc:
            exc.problem["q"] = np.array(q)
            raise
        return TaskSpaceResult(
            qdot=sol.qdot,
            v_d=v_d,
            qdot_d=qdot_d,
            p_arm_spray=p.copy(),
            roll=roll,
            status=sol.status,
            iterations=sol.iterations,
            solve_time_s=sol.solve_time_s,
            task_scale=scale,
            manipulability=m,
        )

    def track(
        self,
        q: ArrayLike,
        v_x: float,
        v_z: float,
        *,
        y_desired: float | None = None,
        dt: float | None = None,
        kinematics: tuple[FloatArray, float, FloatArray] | None = None,
    ) -> TaskSpaceResult:
        """One control step: MPC velocities ``v_x``, ``v_z`` [m/s] of the spray frame -> qdot.

        ``v_x`` is the arm's share of the spray frame's x velocity (the paper's p_A,x rate) and
        ``v_z`` its z velocity, both relative to the arm base. ``y_desired`` [m] is the target y of
        the spray frame in the arm-base frame (default: the canopy plane, ``RobotConfig``).
        ``kinematics`` is ``arm.evaluate(q)`` for this ``q`` when the caller has it already (saves
        a forward-kinematics pass).
        """
        q = np.asarray(q, dtype=float)
        p, roll, jac = self.arm.evaluate(q) if kinematics is None else kinematics
        y_d = self.y_desired if y_desired is None else float(y_desired)
        v_d = self.spray_task.velocity(v_x=v_x, v_z=v_z, y=float(p[1]), y_desired=y_d, roll=roll)
        qdot_d = self.posture_task.velocity(q)  # (both new arrays)
        return self._solve(q, v_d, qdot_d, dt, p, roll, jac)
