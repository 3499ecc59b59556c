"""Simulated feedback: joint encoders and odometry with optional noise, quantisation, slip and
injected faults (dropout, frozen encoder, odometry jump, NaN burst). Seeded: the same seed gives
the same readings, bit for bit."""

from __future__ import annotations

import numpy as np

from vinespray.controller.types import Feedback, FloatArray
from vinespray.sim_settings import FaultConfig, SensorConfig


class FaultSchedule:
    """Which injected faults are active at a given time."""

    def __init__(self, faults: tuple[FaultConfig, ...]) -> None:
        self.faults = faults

    def active(self, kind: str, t: float) -> FaultConfig | None:
        for f in self.faults:
            if f.kind == kind and f.start <= t < f.start + f.duration:
                return f
        return None

    def started(self, kind: str, t: float) -> float:
        """Sum of ``magnitude`` of the faults of ``kind`` that have started by ``t``."""
        return sum(f.magnitude for f in self.faults if f.kind == kind and f.start <= t)


class Sensors:
    """Reads a plant's true state the way the robot's encoders and odometry would."""

    def __init__(
        self, config: SensorConfig, faults: FaultSchedule, *, rng: np.random.Generator
    ) -> None:
        self.config = config
        self.faults = faults
        self._rng = rng
        self._frozen_q: FloatArray | None = None

    def read(self, t: float, q: FloatArray, p_base: float, v_base: float) -> Feedback | None:
        """Feedback taken at ``t`` [s] from the true joints ``q`` (7,), base position and speed."""
        c = self.config
        faults = self.faults
        if faults.active("dropout", t):
            return None
        q_meas = q
        if c.joint_noise > 0:
            q_meas = q_meas + self._rng.normal(0.0, c.joint_noise, size=q.shape)
        if c.joint_resolution > 0:
            q_meas = np.round(q_meas / c.joint_resolution) * c.joint_resolution
        if faults.active("frozen_encoder", t):
            if self._frozen_q is None:
                self._frozen_q = q_meas.copy()
            q_meas = self._frozen_q
        else:
            self._frozen_q = None
        p_meas = p_base * (1.0 + c.odometry_slip) if c.odometry_slip else p_base
        p_meas += faults.started("odometry_jump", t)
        if c.odometry_noise > 0:
            p_meas += float(self._rng.normal(0.0, c.odometry_noise))
        v_meas = v_base * (1.0 + c.odometry_slip) if c.odometry_slip else v_base
        if faults.active("nan_burst", t):
            q_meas = np.full_like(q, np.nan)
            p_meas = float("nan")
        return Feedback(t=t, q=np.array(q_meas, dtype=float), p_base=float(p_meas), v_base=v_meas)
