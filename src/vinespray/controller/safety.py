"""Safety checks on feedback and commands, and the safe-stop ramp.

The controller calls :meth:`FeedbackMonitor.check` on every feedback before using it; it
returns a :class:`~vinespray.controller.types.Problem` (the fault's kind and a one-line reason)
when something is wrong, so the status always says why the controller stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinespray.controller.types import Fault, Feedback, FloatArray, Problem
from vinespray.schema import require


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and time-outs of the safety layer."""

    feedback_timeout: float = 0.1  # [s] feedback older than this is stale: safe stop
    joint_limit_tolerance: float = 0.02  # [rad] a measured joint this far past a limit: safe stop
    odometry_jump: float = 0.05  # [m] base position change beyond v_max*dt + this: implausible
    frozen_encoder_ticks: int = 20  # identical joint readings while commanding motion: frozen
    frozen_encoder_qdot: float = 0.02  # [rad/s] command above which the joints must move
    mpc_fallback_steps: int = 5  # consecutive MPC failures run on the previous plan, then stop
    joint_accel_max: float = 5.0  # [rad/s^2] joint deceleration during a safe stop
    resume_after: float = 0.5  # [s] of good feedback before a stopped controller resumes

    def __post_init__(self) -> None:
        for name in ("feedback_timeout", "joint_accel_max", "odometry_jump", "frozen_encoder_qdot"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, value, "must be > 0 and finite")
        require(
            math.isfinite(self.joint_limit_tolerance) and 0 <= self.joint_limit_tolerance <= 0.5,
            "joint_limit_tolerance",
            self.joint_limit_tolerance,
            "expected 0 to 0.5 rad",
        )
        require(
            self.frozen_encoder_ticks >= 2,
            "frozen_encoder_ticks",
            self.frozen_encoder_ticks,
            "must be >= 2",
        )
        require(
            self.mpc_fallback_steps >= 0,
            "mpc_fallback_steps",
            self.mpc_fallback_steps,
            "must be >= 0",
        )
        require(
            math.isfinite(self.resume_after) and self.resume_after >= 0,
            "resume_after",
            self.resume_after,
            "must be >= 0 and finite",
        )


#: [s] feedback stamped later than ``now`` by more than this is refused (clock mismatch)
FUTURE_TOLERANCE = 1e-6


class FeedbackMonitor:
    """Decides whether a feedback may be used: fresh, finite, within joint limits, plausible."""

    def __init__(
        self,
        config: SafetyConfig,
        *,
        q_min: FloatArray,
        q_max: FloatArray,
        v_base_max: float,
    ) -> None:
        self.config = config
        self._q_lo = np.asarray(q_min, dtype=float) - config.joint_limit_tolerance
        self._q_hi = np.asarray(q_max, dtype=float) + config.joint_limit_tolerance
        self._v_base_max = float(v_base_max)
        self.last_fresh: Feedback | None = None
        #: per joint: identical readings in a row while commanded to move
        self._same_ticks = np.zeros(self._q_lo.size, dtype=int)
        self._frozen: tuple[int, float] | None = None  # (joint, reading) of a detected freeze

    def is_new(self, fb: Feedback | None) -> bool:
        """True if ``fb`` is newer than the last fresh feedback (late or repeated ones are not)."""
        return fb is not None and (self.last_fresh is None or fb.t > self.last_fresh.t)

    def check(self, fb: Feedback | None, now: float, qdot_commanded: FloatArray) -> Problem | None:
        """None if ``fb`` is good to use at time ``now`` [s], else the problem with it."""
        timeout = self.config.feedback_timeout
        if fb is None or not self.is_new(fb):
            last = self.last_fresh
            if last is None:
                return Problem(Fault.NO_FEEDBACK, "no feedback received yet")
            if now - last.t > timeout:
                return Problem(
                    Fault.STALE_FEEDBACK, f"stale feedback: none fresh for more than {timeout} s"
                )
            return None  # keep using the last fresh feedback until the time-out
        q = fb.q
        if q.shape != self._q_lo.shape:
            return Problem(
                Fault.BAD_FEEDBACK,
                f"feedback has {q.size} joint positions, expected {self._q_lo.size}",
            )
        if not (np.isfinite(q).all() and math.isfinite(fb.t + fb.p_base + fb.v_base)):
            return Problem(Fault.BAD_FEEDBACK, "feedback contains NaN or infinite values")
        age = now - fb.t
        if age > timeout:
            return Problem(
                Fault.STALE_FEEDBACK, f"stale feedback: a measurement older than {timeout} s"
            )
        if age < -FUTURE_TOLERANCE:
            return Problem(Fault.BAD_FEEDBACK, "feedback stamped in the future (clock mismatch?)")
        outside = (q < self._q_lo) | (q > self._q_hi)
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            return Problem(
                Fault.JOINT_LIMIT, f"joint {j + 1} at {q[j]:.4f} rad is outside its limits"
            )
        frozen = self._frozen_joint(q, qdot_commanded)
        if frozen is not None:
            return Problem(Fault.FROZEN_ENCODER, f"joint {frozen + 1} encoder frozen")
        self.last_fresh = fb
        return None

    def _frozen_joint(self, q: FloatArray, qdot_commanded: FloatArray) -> int | None:
        """The joint whose encoder reads the same while it is commanded to move (for
        ``frozen_encoder_ticks`` readings in a row), else None; a detected freeze holds until
        that joint's reading changes."""
        if self._frozen is not None:
            j, value = self._frozen
            if q[j] == value:
                return j
            self._frozen = None
        last = self.last_fresh
        if last is None:
            return None
        same = q == last.q
        if not same.any():  # every reading changed: nothing is frozen
            self._same_ticks[:] = 0
            return None
        stuck = same & (np.abs(qdot_commanded) > self.config.frozen_encoder_qdot)
        self._same_ticks = np.where(stuck, self._same_ticks + 1, 0)
        frozen = np.flatnonzero(self._same_ticks >= self.config.frozen_encoder_ticks)
        if frozen.size == 0:
            return None
        j = int(frozen[0])
        self._same_ticks[j] = 0
        self._frozen = (j, float(q[j]))
        return j

    def odometry_jumped(self, fb: Feedback, previous: Feedback | None) -> bool:
        """True if the base moved further between two feedbacks than it physically can."""
        if previous is None:
            return False
        dt = max(fb.t - previous.t, 0.0)
        return abs(fb.p_base - previous.p_base) > self._v_base_max * dt + self.config.odometry_jump


def ramp_toward_zero(value: FloatArray, max_step: FloatArray | float) -> FloatArray:
    """Each element of ``value`` moved toward 0 by at most ``max_step`` (same units)."""
    return np.sign(value) * np.maximum(np.abs(value) - max_step, 0.0)
