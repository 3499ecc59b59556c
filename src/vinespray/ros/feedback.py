"""Joint states and odometry, arriving on two topics, combined into one controller feedback.

Rules (the controller's safety depends on them):

- a message's header stamp is its measurement time; a message not newer than the last accepted
  one *of its own topic* (late, reordered or repeated) is rejected and counted, never used;
- the feedback's time is the **older** of the two stamps, so it is only as fresh as its stalest
  part: if either topic stops, the feedback stops getting newer and the controller's monitor
  (:class:`vinespray.controller.safety.FeedbackMonitor`) stops the robot at its time-out;
- a joint state without the configured joints, or with a non-finite stamp, is rejected with a
  reason (kept in :attr:`FeedbackAssembler.problem`); non-finite positions are passed on, and the
  monitor stops on them with its own reason.

Plain Python on message fields (no ROS API), thread-safe: subscriber callbacks may run in
different threads from the control loop.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from typing import Any

from vinespray.controller.types import Feedback, FloatArray
from vinespray.ros.conversions import JointOrder, base_state, stamp_to_sec


class FeedbackAssembler:
    """Keeps the newest joint state and odometry and builds :class:`Feedback` from them.

    ``joints`` are the arm joints in the controller's order; ``odom_offset`` [m] is the row x of
    the odometry frame's origin.
    """

    def __init__(self, joints: Sequence[str], *, odom_offset: float = 0.0) -> None:
        self._order = JointOrder(joints)
        self._offset = float(odom_offset)
        self._lock = threading.Lock()
        self._fresh = threading.Condition(self._lock)  # notified on every accepted message
        self._joints: tuple[float, FloatArray, float] | None = None  # (t, q, arrival)
        self._odom: tuple[float, float, float, float] | None = None  # (t, p, v, arrival)
        self._feedback: Feedback | None = None
        self._arrival = math.nan
        self.rejected = {"joint_states": 0, "odometry": 0}
        self.problem = ""  # why the last rejected message was rejected

    def _reject(self, topic: str, why: str) -> str:
        self.rejected[topic] += 1
        self.problem = f"{topic}: {why}"
        return why

    def _stale(self, topic: str, t: float, last: tuple[Any, ...] | None) -> str:
        """Why a message of ``topic`` stamped ``t`` [s] must not be used ("" if it may)."""
        if not math.isfinite(t):
            return self._reject(topic, f"stamp is {t}")
        if last is not None and t <= last[0]:
            return self._reject(topic, f"stamp {t:.6f} s not newer than {last[0]:.6f} s")
        return ""

    def on_joint_state(self, msg: Any, *, arrival: float) -> str:
        """Take a ``JointState`` that arrived at wall time ``arrival`` [s]; ``""`` if accepted,
        else why it was rejected."""
        t = stamp_to_sec(msg.header.stamp)
        try:
            q = self._order.positions(msg)
        except ValueError as exc:
            with self._lock:
                return self._reject("joint_states", str(exc))
        with self._lock:
            why = self._stale("joint_states", t, self._joints)
            if why:
                return why
            self._joints = (t, q, arrival)
            self._feedback = None
            self._fresh.notify_all()
        return ""

    def on_odometry(self, msg: Any, *, arrival: float) -> str:
        """Take an ``Odometry`` that arrived at wall time ``arrival`` [s]; ``""`` if accepted,
        else why it was rejected."""
        t = stamp_to_sec(msg.header.stamp)
        p, v = base_state(msg, odom_offset=self._offset)
        with self._lock:
            why = self._stale("odometry", t, self._odom)
            if why:
                return why
            self._odom = (t, p, v, arrival)
            self._feedback = None
            self._fresh.notify_all()
        return ""

    def latest(self) -> Feedback | None:
        """The feedback from the newest joint state and odometry (the same object until one of
        them changes), or None until both have arrived."""
        with self._lock:
            if self._feedback is None and self._joints is not None and self._odom is not None:
                t_j, q, a_j = self._joints
                t_o, p, v, a_o = self._odom
                self._feedback = Feedback(t=min(t_j, t_o), q=q, p_base=p, v_base=v)
                self._arrival = max(a_j, a_o)
            return self._feedback

    def wait_for(self, t: float, *, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] of wall time until both parts are stamped ``t`` [s] or
        later (a lockstep simulator's state for the step at ``t``); True if they are."""

        def fresh() -> bool:
            eps = 1e-9
            return (
                self._joints is not None
                and self._odom is not None
                and min(self._joints[0], self._odom[0]) >= t - eps
            )

        with self._fresh:
            return self._fresh.wait_for(fresh, timeout=timeout)

    @property
    def arrival(self) -> float:
        """[s] wall time at which the newest part of :meth:`latest` arrived (NaN before)."""
        return self._arrival

    @property
    def stamps(self) -> tuple[float, float]:
        """[s] stamps of the newest accepted joint state and odometry (NaN before any)."""
        with self._lock:
            t_j = self._joints[0] if self._joints is not None else math.nan
            t_o = self._odom[0] if self._odom is not None else math.nan
            return t_j, t_o
