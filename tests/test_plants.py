"""The MuJoCo plant against MuJoCo stepped by hand, one physics step at a time."""

from __future__ import annotations

import mujoco
import numpy as np

from vinespray.robot import Q_PREFERRED, Gen3Sprayer
from vinespray.sim.plants import MujocoPlant


def test_physics_plant_equals_single_steps_bit_for_bit() -> None:
    # advance() runs the steps after the drive has reached its command in one mj_step call:
    # the same physics as stepping one by one with the base ramp recomputed every step
    arm = Gen3Sprayer()
    physics_dt, control_dt, a_max = 0.002, 0.01, 0.5
    plant = MujocoPlant(
        arm, q0=Q_PREFERRED, p_base0=0.3, base_accel_max=a_max, physics_dt=physics_dt
    )
    model = arm.physics_model()
    model.opt.timestep = physics_dt
    data = mujoco.MjData(model)
    data.qpos[:] = plant.data.qpos
    mujoco.mj_forward(model, data)
    base_act, arm_act = plant._base_act, plant._arm_act
    rng = np.random.default_rng(3)
    v_ramp = 0.0
    for k in range(120):
        # the base command changes now and then (ramps of a few steps), else it is held
        v_cmd = [0.0, 0.0041, 0.0041, -0.0023, 0.0][k // 25]
        qdot = rng.normal(0.0, 0.2, 7)
        force = 40.0 if 60 <= k < 70 else 0.0
        plant.push(force)
        plant.apply(v_cmd, qdot)
        plant.advance(control_dt)
        data.xfrc_applied[plant._vehicle, 0] = force
        data.ctrl[arm_act] = qdot
        for _ in range(5):
            v_ramp += min(max(v_cmd - v_ramp, -a_max * physics_dt), a_max * physics_dt)
            data.ctrl[base_act] = v_ramp
            mujoco.mj_step(model, data)
        assert np.array_equal(plant.data.qpos, data.qpos), k
        assert np.array_equal(plant.data.qvel, data.qvel), k
    q, qdot, p_base, v_base = plant.state()
    assert np.array_equal(q, data.qpos[plant._arm_qpos])
    assert np.array_equal(qdot, data.qvel[plant._arm_dof])
    assert p_base == data.qpos[plant._base_qpos] and v_base == data.qvel[plant._base_dof]
    q[0] += 1.0  # state() returns copies
    assert plant.state()[0][0] != q[0]
