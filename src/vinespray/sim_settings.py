"""Settings of the simulated robot (the `sim:` section of a run configuration): plant, physics
step, sensor imperfections and faults. Kept outside `vinespray.sim` so that loading a configuration
(as the ROS controller node does for a real robot) imports nothing of the simulator."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Literal

from vinespray.schema import require, require_seed


class FaultKind(enum.StrEnum):
    """The faults a simulated run can inject (:class:`FaultConfig`)."""

    DROPOUT = "dropout"
    FROZEN_ENCODER = "frozen_encoder"
    ODOMETRY_JUMP = "odometry_jump"
    PUSH = "push"
    NAN_BURST = "nan_burst"
    STOP = "stop"


@dataclass(frozen=True)
class FaultConfig:
    """One injected fault: ``kind`` from ``start`` [s] (reference-free sim time) for ``duration``.

    ``dropout``: no feedback reaches the controller. ``frozen_encoder``: joint readings stop
    changing. ``odometry_jump``: odometry jumps by ``magnitude`` [m] and stays offset.
    ``push``: a force of ``magnitude`` [N] along the row on the vehicle.
    ``nan_burst``: feedback values are NaN. ``stop``: an external stop request at ``start``,
    cleared (resume) after ``duration`` (0 = never).
    """

    kind: FaultKind = FaultKind.DROPOUT
    start: float = 1.0  # [s]
    duration: float = 0.5  # [s]
    magnitude: float = 0.0  # [m] for odometry_jump, [N] for push

    def __post_init__(self) -> None:
        kinds = ", ".join(k.value for k in FaultKind)
        require(self.kind in set(FaultKind), "kind", self.kind, f"expected one of {kinds}")
        object.__setattr__(self, "kind", FaultKind(self.kind))
        require(math.isfinite(self.start) and self.start >= 0, "start", self.start, "must be >= 0")
        require(
            math.isfinite(self.duration) and self.duration >= 0,
            "duration",
            self.duration,
            "must be >= 0",
        )
        require(math.isfinite(self.magnitude), "magnitude", self.magnitude, "must be finite")


@dataclass(frozen=True)
class SensorConfig:
    """Imperfect feedback, like the real robot's encoders and odometry. All off by default."""

    joint_noise: float = 0.0  # [rad] standard deviation of joint encoder noise
    joint_resolution: float = 0.0  # [rad] encoder quantisation step (0 = none)
    odometry_noise: float = 0.0  # [m] standard deviation of odometry position noise
    odometry_slip: float = 0.0  # relative odometry scale error (0.01 = reads 1 % long)
    latency: float = 0.0  # [s] delay of commands reaching the robot (whole control steps)

    def __post_init__(self) -> None:
        for name in ("joint_noise", "joint_resolution", "odometry_noise", "latency"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, value, "must be >= 0")
        require(
            math.isfinite(self.odometry_slip) and abs(self.odometry_slip) < 0.5,
            "odometry_slip",
            self.odometry_slip,
            "expected |slip| < 0.5",
        )


@dataclass(frozen=True)
class SimConfig:
    """The simulated robot and run."""

    plant: Literal["physics", "kinematic"] = "physics"  # MuJoCo physics or exact kinematics
    physics_dt: float = 0.002  # [s] MuJoCo step
    base_accel_max: float = 0.5  # [m/s^2] the vehicle's own acceleration limit
    lead_in: float = 0.3  # [m] the spray frame starts this far before the first segment
    seed: int = 0  # seeds every random number (sensor noise)
    max_duration: float = 0.0  # [s] give up after this sim time (0 = 3x the reference)
    #: hold the controller to wall-clock deadlines as on the robot (an MPC solve longer than one
    #: control period is late and its plan dropped); off: simulated time waits for the solver,
    #: so a run's result does not depend on the machine's load
    real_time_deadlines: bool = False
    sensors: SensorConfig = field(default_factory=SensorConfig)
    faults: tuple[FaultConfig, ...] = ()  # injected faults: kind, start [s], duration [s], ...

    def __post_init__(self) -> None:
        require_seed("seed", self.seed)
        require(
            math.isfinite(self.physics_dt) and 1e-4 <= self.physics_dt <= 0.01,
            "physics_dt",
            self.physics_dt,
            "expected 0.0001 to 0.01 s",
        )
        require(
            math.isfinite(self.base_accel_max) and self.base_accel_max > 0,
            "base_accel_max",
            self.base_accel_max,
            "must be > 0",
        )
        require(
            math.isfinite(self.lead_in) and 0 <= self.lead_in <= 5,
            "lead_in",
            self.lead_in,
            "expected 0 to 5 m",
        )
        require(
            math.isfinite(self.max_duration) and self.max_duration >= 0,
            "max_duration",
            self.max_duration,
            "must be >= 0",
        )
