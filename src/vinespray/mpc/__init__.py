"""Task-space MPC (paper section 2.2): base and arm plans that follow the spray reference.

``TaskSpaceMPC(MPCConfig()).solve(x0, y_ref)`` returns a :class:`Solution` with the planned
inputs ``u`` (N, 3), states ``x`` (N+1, 6) and outputs ``y`` (N, 2).
"""

from vinespray.mpc.config import FIGURE5_WEIGHT_SETS, INPUT_NAMES, STATE_NAMES, MPCConfig
from vinespray.mpc.model import criterion, rollout_channels, system_matrices
from vinespray.mpc.solver import MPCInputError, Solution, SolveStatus, TaskSpaceMPC

__all__ = [
    "FIGURE5_WEIGHT_SETS",
    "INPUT_NAMES",
    "STATE_NAMES",
    "MPCConfig",
    "MPCInputError",
    "Solution",
    "SolveStatus",
    "TaskSpaceMPC",
    "criterion",
    "rollout_channels",
    "system_matrices",
]
