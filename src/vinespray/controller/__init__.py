"""The spray controller: MPC + task-space control + safety, one ``step`` per control period."""

from vinespray.controller.config import ControllerConfig
from vinespray.controller.core import SprayController, StepInfo
from vinespray.controller.safety import SafetyConfig
from vinespray.controller.types import Command, Feedback, Status

__all__ = [
    "Command",
    "ControllerConfig",
    "Feedback",
    "SafetyConfig",
    "SprayController",
    "Status",
    "StepInfo",
]
