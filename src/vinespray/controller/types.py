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

    @property
    def code(self) -> int:
        """The status as a number (its place in this enum: 0 running ... 4 finished), as run
        logs store it."""
        return _STATUS_CODES[self]

    @classmethod
    def from_code(cls, code: float) -> Status:
        return _STATUSES[int(code)]


_STATUSES = tuple(Status)
_STATUS_CODES = {status: i for i, status in enumerate(_STATUSES)}


class Fault(enum.Enum):
    """Why the controller is not simply running: the kind of the last fault or fallback (the
    status's ``reason`` says it in words)."""

    NO_FEEDBACK = "no_feedback"  # nothing measured yet
    STALE_FEEDBACK = "stale_feedback"  # feedback stopped coming (time-out)
    BAD_FEEDBACK = "bad_feedback"  # NaN/infinite values, wrong size, stamped in the future
    JOINT_LIMIT = "joint_limit"  # a measured joint outside its limits
    FROZEN_ENCODER = "frozen_encoder"  # a joint reads the same while commanded to move
    ODOMETRY_JUMP = "odometry_jump"  # the base moved further than it can (degraded, re-plans)
    STOP_REQUESTED = "stop_requested"  # request_stop(): holds until resume()
    MPC_FALLBACK = "mpc_fallback"  # the MPC failed or was late: following the previous plan
    MPC_FAILED = "mpc_failed"  # the MPC failed too often in a row, or its plan ran out
    TSC_FAILED = "tsc_failed"  # the task-space QP failed
    NONFINITE_COMMAND = "nonfinite_command"  # a computed command was not finite


class Problem(NamedTuple):
    """A fault and its one-line reason."""

    fault: Fault
    reason: str


class Feedback(NamedTuple):
    """One measurement of the robot, as the controller sees it (immutable).

    ``t`` is the time the measurement was taken [s] on the controller's clock; the controller
    compares it with its own ``now`` to detect stale feedback.
    """

    t: float  # [s] measurement time stamp
    q: FloatArray  # (n_joints,) [rad] arm joint positions (encoders)
    p_base: float  # [m] base position along the row (odometry), world x of the base frame
    v_base: float = 0.0  # [m/s] base velocity along the row (odometry)


class Command(NamedTuple):
    """One command to the robot (immutable). Always finite and within limits (the controller
    guarantees it)."""

    t: float  # [s] time the command was computed (controller clock)
    v_base: float  # [m/s] base velocity along the row
    qdot: FloatArray  # (n_joints,) [rad/s] arm joint velocities
    pump: bool  # spray pump on
    status: Status
    reason: str = ""  # why the status is not RUNNING (empty when running)
    fault: Fault | None = None  # the kind of that reason (None when running)
