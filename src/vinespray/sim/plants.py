"""Simulated robots: a MuJoCo physics plant and a fast kinematic plant, with one interface.

A plant holds the true state of the vehicle and the arm. ``apply`` sets the velocity command
(held until the next one), ``advance`` moves time on. The vehicle's drive follows the base velocity
command within its own acceleration limit; the arm's joints follow joint-velocity commands (as the
Gen3's low-level velocity control does).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np

from vinespray.controller.types import FloatArray
from vinespray.robot import Gen3Sprayer

if TYPE_CHECKING:
    from vinespray.assembly import StartState
    from vinespray.sim_settings import SimConfig
from vinespray.robot.model import (
    ACTUATOR_NAMES,
    BASE_ACTUATOR,
    BASE_JOINT,
    JOINT_NAMES,
    VEHICLE_BODY,
)

VEHICLE_MASS = 150.0  # [kg] used by the kinematic plant to turn a push into an acceleration


class Plant(Protocol):
    """What the simulation loop needs of a robot."""

    t: float  # [s] simulation time

    def apply(self, v_base: float, qdot: FloatArray) -> None:
        """Command the base velocity [m/s] and the (n_joints,) joint velocities [rad/s]."""

    def advance(self, dt: float) -> None:
        """Move the simulation on by ``dt`` [s]."""

    def state(self) -> tuple[FloatArray, FloatArray, float, float]:
        """True ``(q (n_joints,) [rad], qdot (n_joints,) [rad/s], p_base [m], v_base [m/s])``
        (copies)."""

    def push(self, force: float) -> None:
        """Apply a force [N] along the row on the vehicle until the next call (0 = none)."""


def _ramp(current: float, target: float, max_step: float) -> float:
    return current + min(max(target - current, -max_step), max_step)


class KinematicPlant:
    """Integrates the commanded velocities exactly: joints follow their commands at once, the
    vehicle's velocity ramps to its command within ``base_accel_max`` [m/s^2]."""

    def __init__(self, *, q0: FloatArray, p_base0: float, base_accel_max: float) -> None:
        self.t = 0.0
        self._q = np.array(q0, dtype=float)
        self._qdot = np.zeros_like(self._q)
        self._p = float(p_base0)
        self._v = 0.0
        self._v_cmd = 0.0
        self._a_max = float(base_accel_max)
        self._force = 0.0

    def apply(self, v_base: float, qdot: FloatArray) -> None:
        self._v_cmd = float(v_base)
        np.copyto(self._qdot, qdot)

    def push(self, force: float) -> None:
        self._force = float(force)

    def advance(self, dt: float) -> None:
        v0 = self._v + self._force / VEHICLE_MASS * dt  # a push disturbs the drive's velocity
        v1 = _ramp(v0, self._v_cmd, self._a_max * dt)
        self._p += 0.5 * (v0 + v1) * dt
        self._v = v1
        self._q = self._q + self._qdot * dt
        self.t += dt

    def state(self) -> tuple[FloatArray, FloatArray, float, float]:
        return self._q.copy(), self._qdot.copy(), self._p, self._v


class MujocoPlant:
    """Rigid-body physics of the vehicle and arm in MuJoCo (gravity on, the arm's gravity
    compensated by its own controller as on the Gen3), stepped at ``physics_dt`` [s]."""

    def __init__(
        self,
        arm: Gen3Sprayer,
        *,
        q0: FloatArray,
        p_base0: float,
        base_accel_max: float,
        physics_dt: float,
    ) -> None:
        model = arm.physics_model()
        model.opt.timestep = physics_dt
        self.model = model
        self.data = mujoco.MjData(model)
        self.t = 0.0
        self._dt = physics_dt
        self._a_max = float(base_accel_max)
        base = model.joint(BASE_JOINT)
        self._base_qpos = int(base.qposadr[0])
        self._base_dof = int(base.dofadr[0])
        joints = [model.joint(name) for name in JOINT_NAMES]
        self._arm_qpos = np.array([int(j.qposadr[0]) for j in joints])
        self._arm_dof = np.array([int(j.dofadr[0]) for j in joints])
        self._base_act = int(model.actuator(BASE_ACTUATOR).id)
        self._arm_act = np.array([int(model.actuator(name).id) for name in ACTUATOR_NAMES])
        self._vehicle = int(model.body(VEHICLE_BODY).id)
        self._has_act = model.na > 0
        data = self.data
        data.qpos[self._arm_qpos] = q0
        data.qpos[self._base_qpos] = p_base0
        if self._has_act:  # integrated-velocity servos start at the measured joint angles
            for a, qa in zip(self._arm_act, self._arm_qpos, strict=True):
                adr = int(model.actuator_actadr[a])
                if adr >= 0:
                    data.act[adr] = data.qpos[qa]
        mujoco.mj_forward(model, data)
        self._v_cmd = 0.0
        self._v_ramp = 0.0

    def apply(self, v_base: float, qdot: FloatArray) -> None:
        self._v_cmd = float(v_base)
        self.data.ctrl[self._arm_act] = qdot

    def push(self, force: float) -> None:
        self.data.xfrc_applied[self._vehicle, 0] = float(force)

    def advance(self, dt: float) -> None:
        n = max(1, round(dt / self._dt))
        step = self._a_max * self._dt
        data, model = self.data, self.model
        ctrl = data.ctrl
        for i in range(n):
            if self._v_ramp == self._v_cmd:  # the drive is at its command: the control is
                mujoco.mj_step(model, data, n - i)  # constant over the remaining steps
                break
            self._v_ramp = _ramp(self._v_ramp, self._v_cmd, step)
            ctrl[self._base_act] = self._v_ramp
            mujoco.mj_step(model, data)
        self.t += n * self._dt

    def state(self) -> tuple[FloatArray, FloatArray, float, float]:
        d = self.data
        return (
            d.qpos[self._arm_qpos],  # (indexing with an array makes a copy)
            d.qvel[self._arm_dof],
            float(d.qpos[self._base_qpos]),
            float(d.qvel[self._base_dof]),
        )


def build_plant(sim: SimConfig, arm: Gen3Sprayer, start: StartState) -> Plant:
    """The plant ``sim.plant`` of the robot ``arm`` at rest in ``start``
    (:func:`vinespray.assembly.start_state`)."""
    if sim.plant == "physics":
        return MujocoPlant(
            arm,
            q0=start.q,
            p_base0=start.p_base,
            base_accel_max=sim.base_accel_max,
            physics_dt=sim.physics_dt,
        )
    return KinematicPlant(q0=start.q, p_base0=start.p_base, base_accel_max=sim.base_accel_max)
