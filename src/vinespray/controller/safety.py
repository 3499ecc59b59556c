"""Safety checks on feedback and commands, and the safe-stop ramp.

The controller calls :meth:`FeedbackMonitor.check` on every feedback before using it and
:class:`CommandGuard` on every command before sending it. Each returns a reason (a one-line
string) when something is wrong, so the status always says why the controller stopped.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np

from vinespray.controller.types import Feedback, FloatArray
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
        self._q_lo_list = self._q_lo.tolist()
        self._q_hi_list = self._q_hi.tolist()
        self._v_base_max = float(v_base_max)
        self.last_fresh: Feedback | None = None
        self._same_ticks = [0] * self._q_lo.size  # per joint: identical readings while commanded
        self._counting = False  # some entry of _same_ticks may be non-zero
        self._last_q_of: Feedback | None = None  # the feedback _last_q_list was read from
        self._last_q_list: list[float] = []  # its q, as a list
        self._frozen: tuple[int, float] | None = None  # (joint, reading) of a detected freeze

    def is_new(self, fb: Feedback | None) -> bool:
        """True if ``fb`` is newer than the last fresh feedback (late or repeated ones are not)."""
        return fb is not None and (self.last_fresh is None or fb.t > self.last_fresh.t)

    def check(self, fb: Feedback | None, now: float, qdot_commanded: FloatArray) -> str:
        """Return ``""`` if ``fb`` is good to use at time ``now`` [s], else the reason."""
        if fb is None or not self.is_new(fb):
            last = self.last_fresh
            if last is None:
                return "no feedback received yet"
            age = now - last.t
            if age > self.config.feedback_timeout:
                timeout = self.config.feedback_timeout
                return f"stale feedback: none fresh for more than {timeout} s"
            return ""  # keep using the last fresh feedback until the time-out
        q = fb.q
        if q.shape != self._q_lo.shape:
            return f"feedback has {q.size} joint positions, expected {self._q_lo.size}"
        # the sum is not finite if any value is NaN or infinite
        q_list = q.tolist()
        if not math.isfinite(fb.t + fb.p_base + fb.v_base + sum(q_list)):
            return "feedback contains NaN or infinite values"
        age = now - fb.t
        if age > self.config.feedback_timeout:
            timeout = self.config.feedback_timeout
            return f"stale feedback: a measurement older than {timeout} s"
        if age < -FUTURE_TOLERANCE:
            return "feedback stamped in the future (clock mismatch?)"
        if not (
            all(map(operator.le, self._q_lo_list, q_list))
            and all(map(operator.le, q_list, self._q_hi_list))
        ):
            for j, (v, lo, hi) in enumerate(
                zip(q_list, self._q_lo_list, self._q_hi_list, strict=True)
            ):
                if v < lo or v > hi:
                    return f"joint {j + 1} at {v:.4f} rad is outside its limits"
        frozen = self._frozen_joint(q_list, qdot_commanded)
        if frozen:
            return frozen
        self.last_fresh = fb
        self._last_q_of, self._last_q_list = fb, q_list
        return ""

    def _frozen_joint(self, q_list: list[float], qdot_commanded: FloatArray) -> str:
        """A reason if a joint's encoder reads the same while it is commanded to move; a detected
        freeze holds until that joint's reading changes."""
        if self._frozen is not None:
            j, value = self._frozen
            if q_list[j] == value:
                return f"joint {j + 1} encoder frozen"
            self._frozen = None
        last = self.last_fresh
        if last is None:
            return ""
        previous = self._last_q_list if self._last_q_of is last else last.q.tolist()
        same = self._same_ticks
        if not any(map(operator.eq, q_list, previous)):  # every joint's reading changed
            if self._counting:
                same[:] = [0] * len(same)
                self._counting = False
            return ""
        self._counting = True
        threshold = self.config.frozen_encoder_qdot
        ticks = self.config.frozen_encoder_ticks
        for j, (v, prev, qd) in enumerate(
            zip(q_list, previous, qdot_commanded.tolist(), strict=True)
        ):
            if v == prev and abs(qd) > threshold:
                same[j] += 1
                if same[j] >= ticks:
                    same[j] = 0
                    self._frozen = (j, v)
                    return f"joint {j + 1} encoder frozen"
            else:
                same[j] = 0
        return ""

    def odometry_jumped(self, fb: Feedback, previous: Feedback | None) -> bool:
        """True if the base moved further between two feedbacks than it physically can."""
        if previous is None:
            return False
        dt = max(fb.t - previous.t, 0.0)
        return abs(fb.p_base - previous.p_base) > self._v_base_max * dt + self.config.odometry_jump


def ramp_toward_zero(value: FloatArray, max_step: FloatArray | float) -> FloatArray:
    """Each element of ``value`` moved toward 0 by at most ``max_step`` (same units)."""
    return np.sign(value) * np.maximum(np.abs(value) - max_step, 0.0)
