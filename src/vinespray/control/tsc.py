"""The task-space controller: MPC task velocities in, joint velocity commands out (section 2.3).

``solve(q, v_d, qdot_d)`` is eq. 18 on its own (with the task as the primary objective, see
:mod:`vinespray.control.solvers`). ``track(q, v_x, v_z)`` is one control step: it measures the
spray frame, forms ``v_d`` from the MPC's x/z velocities and the y and roll P-controllers
(eqs. 13-15) and ``qdot_d`` from the posture P-controller (eq. 17), and solves. All task
quantities are in the arm-base frame.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vinespray.control.config import TaskSpaceConfig
from vinespray.control.limits import BoundsCache, PositionLimit, VelocityLimit, combine
from vinespray.control.solvers import Bounds, SolveInfo, make_solver
from vinespray.control.tasks import PostureTask, SprayTask
from vinespray.errors import SolverError
from vinespray.robot.kinematics import Gen3Sprayer

FloatArray = NDArray[np.float64]


class TaskSpaceResult(NamedTuple):
    """One control step of :meth:`TaskSpaceController.track` (immutable)."""

    qdot: FloatArray  # (7,) [rad/s] joint velocity command
    v_d: FloatArray  # (4,) desired task velocity (v_x, v_y, v_z [m/s], roll rate [rad/s])
    qdot_d: FloatArray  # (7,) [rad/s] posture velocity (eq. 17)
    p_arm_spray: FloatArray  # (3,) [m] measured spray frame position, arm-base frame
    roll: float  # [rad] measured roll of the spray frame
    status: str  # "tracked" (J qdot = scale * v_d exactly) or "saturated" (eq. 18)
    task_scale: float  # [-] < 1 near a singularity
    manipulability: float  # [-] sqrt(det(J4D J4D^T))
    iterations: int  # active-set changes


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
        self.solver = make_solver(
            cfg.solver,
            w_p=cfg.w_p,
            manipulability_min=cfg.manipulability_min,
            max_iterations=cfg.max_iterations,
        )
        self._bounds_cache = BoundsCache(self.position_limit, self.velocity_limit)
        self._box = np.empty((2, 7))
        self._lower = self._box[0]
        self._upper = self._box[1]
        #: [m] desired y of the spray frame in the arm-base frame (the canopy plane)
        self.y_desired = arm.config.canopy_y_arm

    @property
    def info(self) -> SolveInfo:
        """What the last solve did: status, iterations, manipulability, task scale."""
        return self.solver.info

    def _period(self, dt: float | None) -> float:
        """``dt`` [s], or the configured period when None; refuses a period that is not > 0."""
        if dt is None:
            return self.config.dt
        if not 0.0 < dt < math.inf:
            raise ValueError(f"dt = {dt}: the control period must be finite and > 0 s")
        return dt

    def bounds(self, q: ArrayLike, dt: float | None = None) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) joint velocity bounds (7,) [rad/s] at ``q`` for a period ``dt`` [s].

        Views of an internal buffer, overwritten by the next call.
        """
        dt = self._period(dt)
        combine(self.position_limit, self.velocity_limit, q, dt, self._box)
        return self._lower, self._upper

    def _solve(
        self,
        q: ArrayLike,
        jac: FloatArray,
        v_d: FloatArray,
        qdot_d: FloatArray,
        lower: Bounds,
        upper: Bounds,
    ) -> FloatArray:
        try:
            return self.solver.solve(jac, v_d, qdot_d, lower, upper)
        except SolverError as exc:
            exc.problem["q"] = np.array(q, dtype=float)
            raise

    def solve(
        self, q: ArrayLike, v_d: ArrayLike, qdot_d: ArrayLike, *, dt: float | None = None
    ) -> FloatArray:
        """eq. 18: (7,) joint velocities [rad/s] at joint angles ``q`` (7,) [rad].

        ``v_d`` (4,): desired (v_x, v_y, v_z) [m/s] and roll rate [rad/s] of the spray frame in the
        arm-base frame; ``qdot_d`` (7,) [rad/s]: desired joint velocities (posture). ``dt`` [s]:
        period for the joint position limits (default ``config.dt``). Raises
        :class:`~vinespray.errors.SolverError` (with ``.problem``) if the QP cannot be solved.
        """
        jac = self.arm.evaluate(q)[2]
        lower, upper = self.bounds(q, dt)
        return self._solve(
            q, jac, np.asarray(v_d, dtype=float), np.asarray(qdot_d, dtype=float), lower, upper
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
        a forward-kinematics pass on the hot path).
        """
        q = np.asarray(q, dtype=float)
        p, roll, jac = self.arm.evaluate(q) if kinematics is None else kinematics
        p_arm_spray = p.copy()
        y_d = self.y_desired if y_desired is None else float(y_desired)
        v_d = self.spray_task.velocity(
            v_x=v_x, v_z=v_z, y=float(p_arm_spray[1]), y_desired=y_d, roll=roll
        )
        qdot_d = self.posture_task.velocity(q)
        lower, upper = self._bounds_cache.bounds(q, q.tolist(), self._period(dt))
        qdot = self._solve(q, jac, v_d, qdot_d, lower, upper)
        info = self.solver.info
        return TaskSpaceResult(
            qdot=qdot,  # a new array from the solver (QPSolver.solve)
            v_d=v_d,
            qdot_d=qdot_d,
            p_arm_spray=p_arm_spray,
            roll=roll,
            status=info.status,
            task_scale=info.task_scale,
            manipulability=info.manipulability,
            iterations=info.iterations,
        )
