"""Task-space control of the sprayer arm (paper section 2.3): tasks, limits, the QP and solvers.

``TaskSpaceController(arm).solve(q, v_d, qdot_d)`` is eq. 18 (task first, posture in its null
space, joint velocity and position limits); ``track(q, v_x, v_z)`` adds the P-controllers.
"""

from vinespray.control.config import TaskSpaceConfig
from vinespray.control.limits import PositionLimit, VelocityLimit
from vinespray.control.solvers import (
    SOLVERS,
    ClarabelSolver,
    DaqpSolver,
    QPSolution,
    TaskStatus,
    make_solver,
)
from vinespray.control.tasks import PostureTask, SprayTask
from vinespray.control.tsc import TaskSpaceController, TaskSpaceResult

__all__ = [
    "SOLVERS",
    "ClarabelSolver",
    "DaqpSolver",
    "PositionLimit",
    "PostureTask",
    "QPSolution",
    "SprayTask",
    "TaskSpaceConfig",
    "TaskSpaceController",
    "TaskSpaceResult",
    "TaskStatus",
    "VelocityLimit",
    "make_solver",
]
