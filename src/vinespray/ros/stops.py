"""When a controller node with ``~exit_when_done`` gives up on a safe stop (no ROS needed).

Without an end, a run that stops safely would hold the robot for ever and ``vinespray-ros
launch`` never return. :class:`StopWatch` watches the controller's commands and says when the
node should exit with :data:`EXIT_STOPPED`, once the robot is at rest (status ``stopped``):

- at once for a *final* stop, one the controller latches
  (:attr:`vinespray.controller.SprayController.latched`: it never clears by itself, only an
  explicit resume does): the MPC failed too often in a row or its plan ran out,
  the task-space QP failed, a computed command was not finite, or the node itself stopped the
  controller (ROS time went backwards, a controller step raised);
- after ``timeout`` [s] of controller time since the stop began for a *resumable* one (stale,
  refused or implausible feedback, a joint past its limits, a frozen encoder: the controller
  resumes by itself ``safety.resume_after`` after the feedback is good again) that has not
  resumed by then.

Not a stop here: waiting for the robot's first feedback (``no feedback received yet``), and an
operator's ``~stop``, which holds until ``~resume`` as it says.
"""

from __future__ import annotations

from vinespray.controller import Command, Status
from vinespray.controller.types import Fault

#: exit code of a controller node that ended on a safe stop (2 is bad input)
EXIT_STOPPED = 3

_STOPS = (Status.STOPPING, Status.STOPPED)


class StopWatch:
    """Decides, one command at a time, when a safe stop ends the node (see the module's text).

    ``timeout`` [s] of controller time: how long a resumable stop may last before the node gives
    up on it.
    """

    def __init__(self, *, timeout: float) -> None:
        self.timeout = timeout
        self._since: float | None = None  # [s] controller time the current stop began

    def update(self, cmd: Command, *, now: float, latched: bool, held: bool = False) -> str | None:
        """The one-line reason to exit after ``cmd``, the command of controller time ``now``
        [s], or None to go on. ``latched``: the controller holds a stop that only a resume
        clears (:attr:`~vinespray.controller.SprayController.latched`); ``held``: that stop is
        an operator's ``~stop``, which holds until ``~resume``."""
        waiting = cmd.fault is Fault.NO_FEEDBACK  # not started yet: the robot may come up late
        if cmd.status not in _STOPS or waiting or held:
            self._since = None
            return None
        if self._since is None:
            self._since = now
        if cmd.status is not Status.STOPPED:
            return None  # still ramping down: exit at rest
        if latched:
            return f"stopped safely, for good: {cmd.reason}"
        lasted = now - self._since
        if lasted >= self.timeout - 1e-9:  # (times summed from control periods)
            return (
                f"stopped safely and not resumed within ~stop_timeout ({self.timeout:g} s):"
                f" {cmd.reason}"
            )
        return None
