"""Settings of the task-space controller (paper section 2.3, eqs. 13-18)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from vinespray.schema import require

SolverName = Literal["daqp", "clarabel"]


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


@dataclass(frozen=True, kw_only=True)
class TaskSpaceConfig:
    """Gains, weights and limits of the task-space QP.

    The paper's gains are the defaults (``k_y`` = K_P,y, ``k_roll`` = K_P,phi, ``k_posture`` =
    K_P,q). The paper does not give ``w_p``; here it weighs the posture term of eq. 18 only when the
    task cannot be tracked exactly (see :mod:`vinespray.control.solvers`).
    """

    k_y: float = 0.9  # [1/s] eq. 13: v_y = k_y (p_y_desired - p_y)
    k_roll: float = 0.1  # [1/s] eq. 14: roll rate = -k_roll * roll
    k_posture: float = 1.5  # [1/s] eq. 17: qdot_d = k_posture (q_d - q)
    w_p: float = 1e-3  # [(m/s)^2 / (rad/s)^2] eq. 18 posture weight (fallback when infeasible)
    dt: float = 0.01  # [s] control period: horizon of the joint position limits
    position_margin: float = 0.05  # [rad] joints stop this far inside their ranges
    velocity_fraction: float = 1.0  # [-] fraction of the joint speed limits the QP may use
    manipulability_min: float = 0.2  # [-] below this sqrt(det(J J^T)) the task is scaled down
    solver: SolverName = "daqp"  # QP library; "clarabel" is a slow reference
    max_iterations: int = 50  # active-set iterations per QP (DAQP's iter_limit)
    q_d: tuple[float, ...] | None = None  # [rad] preferred pose (7,); None: the robot's q_d

    def __post_init__(self) -> None:
        for name in ("k_y", "k_roll", "k_posture", "w_p", "dt"):
            value = getattr(self, name)
            require(_positive(value), name, value, "expected a positive finite number")
        require(
            math.isfinite(self.position_margin) and 0.0 <= self.position_margin <= 0.5,
            "position_margin",
            self.position_margin,
            "expected a margin in [0, 0.5] rad",
        )
        require(
            math.isfinite(self.velocity_fraction) and 0.0 < self.velocity_fraction <= 1.0,
            "velocity_fraction",
            self.velocity_fraction,
            "expected a fraction in (0, 1]",
        )
        require(
            math.isfinite(self.manipulability_min) and self.manipulability_min >= 0.0,
            "manipulability_min",
            self.manipulability_min,
            "expected a non-negative number (0 disables task scaling)",
        )
        require(
            self.solver in ("daqp", "clarabel"),
            "solver",
            self.solver,
            "expected 'daqp' or 'clarabel'",
        )
        require(self.max_iterations >= 1, "max_iterations", self.max_iterations, "expected >= 1")
        if self.q_d is not None:
            require(
                len(self.q_d) == 7 and all(math.isfinite(v) for v in self.q_d),
                "q_d",
                self.q_d,
                "expected 7 finite joint angles [rad]",
            )
