"""Settings of the spray controller: rates, feedback, pump timing and safety."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from vinespray.controller.safety import SafetyConfig
from vinespray.schema import require


@dataclass(frozen=True)
class ControllerConfig:
    """How the MPC plan is turned into commands between MPC steps.

    The MPC runs every ``MPCConfig.dt`` (10 Hz by default); the task-space controller runs at
    ``control_rate``. Between MPC steps the arm follows the plan's velocity profile (constant
    acceleration over each MPC step), corrected by ``plan_feedback`` times the error between the
    planned and the measured spray position (0 reproduces the paper, which had no such term).
    """

    control_rate: float = 100.0  # [Hz] task-space control rate (10 = the paper's set-up)
    plan_feedback: float = 2.0  # [1/s] gain on (planned - measured) spray position, x and z
    pump_lead: float = 0.0  # [s] the pump decides on the planned position this far ahead
    tail: float = 2.0  # [s] after the reference ends, time to come to rest before finishing
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.control_rate) and 1.0 <= self.control_rate <= 2000.0,
            "control_rate",
            self.control_rate,
            "expected 1 to 2000 Hz",
        )
        require(
            math.isfinite(self.plan_feedback) and self.plan_feedback >= 0.0,
            "plan_feedback",
            self.plan_feedback,
            "must be >= 0",
        )
        require(
            math.isfinite(self.pump_lead) and 0.0 <= self.pump_lead <= 2.0,
            "pump_lead",
            self.pump_lead,
            "expected 0 to 2 s",
        )
        require(math.isfinite(self.tail) and self.tail >= 0.0, "tail", self.tail, "must be >= 0")

    @property
    def control_dt(self) -> float:
        """[s] task-space control period."""
        return 1.0 / self.control_rate
