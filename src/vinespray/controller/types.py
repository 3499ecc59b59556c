"""What goes into and comes out of one control step: feedback, command, status."""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Status(enum.Enum):
    """The controller's state, reported with every command."""

    RUNNING = "running"  # spraying the row normally
    DEGRADED = "degraded"  # running on a fallback (previous MPC plan, implausible odometry, ...)
    STOPPING = "stopping"  # safe stop in progress: decelerating, pump off
    STOPPED = "stopped"  # at rest, pump off, holding; resumes when the fault clears
    FINISHED = "finished"  # the reference has passed the end of the row and the robot is at rest


class Feedback(NamedTuple):
    """One measurement of the robot, as the controller sees it (immutable).

    ``t`` is the time the measurement was taken [s] on the controller's clock; the controller
    compares it with its own ``now`` to detect stale feedback. (A named tuple rather than a
    frozen dataclass: one is made every control step, and a tuple is cheaper to build.)
    """

    t: float  # [s] measurement time stamp
    q: FloatArray  # (7,) [rad] arm joint positions (encoders)
    p_base: float  # [m] base position along the row (odometry), world x of the base frame
    v_base: float = 0.0  # [m/s] base velocity along the row (odometry)


class Command(NamedTuple):
    """One command to the robot (immutable). Always finite and within limits (the controller
    guarantees it)."""

    t: float  # [s] time the command was computed (controller clock)
    v_base: float  # [m/s] base velocity along the row
    qdot: FloatArray  # (7,) [rad/s] arm joint velocities
    pump: bool  # spray pump on
    status: Status
    reason: str = ""  # why the status is not RUNNING (empty when running)
