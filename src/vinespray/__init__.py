"""vinespray: canopy-adaptive vineyard spraying with a mobile manipulator.

Layers, importing in one direction only::

    row -> reference -> mpc          (what to spray, and the base/arm plan)
    robot -> control                 (Gen3 kinematics, task-space QP, safety)
    sim, ros, spray, report, cli     (adapters and tools on top of the core)

The core (``row``, ``reference``, ``mpc``, ``robot``, ``control``) never imports the MuJoCo viewer,
matplotlib, ROS or the command line.
"""

from vinespray.errors import ConfigError, RowError, SolverError, VinesprayError

__version__ = "0.1.0"

__all__ = ["ConfigError", "RowError", "SolverError", "VinesprayError", "__version__"]
