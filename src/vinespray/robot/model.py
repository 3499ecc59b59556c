"""The MuJoCo model of the mobile manipulator (one MJCF file, patched from the settings at load).

``assets/gen3_sprayer.xml`` is this project's own model of the Kinova Gen3 7-DoF on a tracked
vehicle, with primitive shapes only. :func:`build_spec` loads it and writes the sprayer and mount
settings into it; :func:`load_model` compiles it for physics and :func:`model_xml` gives the
patched XML. Joint, actuator, site and body names are exposed as constants for simulators.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from vinespray.robot.config import HULL_TOP_Z, RobotConfig

FloatArray = NDArray[np.float64]

#: The MJCF template shipped as package data.
MODEL_PATH = Path(__file__).with_name("assets") / "gen3_sprayer.xml"

#: Arm joints, base to wrist (MuJoCo hinge joints, each about its child body's z axis).
JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 8))
#: Joint velocity servos (MuJoCo ``velocity`` actuators: ctrl = target speed [rad/s]).
ACTUATOR_NAMES: tuple[str, ...] = tuple(f"{name}_vel" for name in JOINT_NAMES)
#: The vehicle's slide joint along world x [m] and its velocity servo (ctrl [m/s]).
BASE_JOINT = "base_x"
BASE_ACTUATOR = "base_x_vel"
#: Bodies and sites.
VEHICLE_BODY = "vehicle"
ARM_BASE_BODY = "arm_base"
FLANGE_SITE = "flange"
NOZZLE_SITE = "nozzle"
SPRAY_SITE = "spray"
#: Keyframes in the MJCF: qpos = (base_x, q_1..q_7).
KEY_SPRAY = "spray"
KEY_ZERO = "zero"


def _readonly(values: list[float]) -> FloatArray:
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


_TURN = 2.0 * math.pi
#: [rad] joint ranges. Joints 1, 3, 5, 7 are continuous on the real arm; the model (and the
#: controller) give them one full turn each way so that nothing winds up without bound.
Q_MIN = _readonly([-_TURN, -2.24, -_TURN, -2.57, -_TURN, -2.09, -_TURN])
Q_MAX = _readonly([_TURN, 2.24, _TURN, 2.57, _TURN, 2.09, _TURN])
#: [rad/s] joint speed limits.
QDOT_MAX = _readonly([1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218])
#: [N m] joint torque limits.
TAU_MAX = _readonly([39.0, 39.0, 39.0, 39.0, 9.0, 9.0, 9.0])
#: [rad] the preferred spraying pose q_d: spray frame about (0, 0.858, 0.638) m from the arm base,
#: spraying towards +y (18 deg upwards) with level roll.
Q_PREFERRED = _readonly([-math.pi / 2, -1.2288, math.pi, -2.28, 0.0, -0.7211, math.pi / 2])


def _quat_about_x(angle: float) -> list[float]:
    return [math.cos(angle / 2.0), math.sin(angle / 2.0), 0.0, 0.0]


def build_spec(config: RobotConfig | None = None) -> mujoco.MjSpec:
    """Load the MJCF and write ``config`` (sprayer, mount) into it; returns an uncompiled spec."""
    config = config or RobotConfig()
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    mx, my, mz = config.mount_offset
    spec.body(ARM_BASE_BODY).pos = [mx, my, mz]
    spec.geom("mount").fromto = [mx, my, HULL_TOP_Z, mx, my, mz]
    sprayer = config.sprayer
    spec.geom("stick").fromto = [0.0, 0.0, 0.0, *sprayer.stick_offset]
    nozzle = spec.body("nozzle")
    nozzle.pos = list(sprayer.stick_offset)
    nozzle.quat = _quat_about_x(math.radians(sprayer.stick_angle_deg))
    spec.site(SPRAY_SITE).pos = [0.0, 0.0, sprayer.spray_distance]
    return spec


def load_model(config: RobotConfig | None = None) -> mujoco.MjModel:
    """The full physics model: vehicle slide joint + 7 arm joints, 8 velocity actuators.

    ``qpos = (base_x [m], q_1..q_7 [rad])``; ``ctrl`` in the order ``(BASE_ACTUATOR,
    *ACTUATOR_NAMES)``; gravity on, 2 ms implicit-fast time step.
    """
    return build_spec(config).compile()


def model_xml(config: RobotConfig | None = None) -> str:
    """The patched MJCF as text (for tools that want a file)."""
    spec = build_spec(config)
    spec.compile()
    return str(spec.to_xml())


def kinematic_model(config: RobotConfig | None = None) -> mujoco.MjModel:
    """The arm alone for kinematics: no vehicle joint, arm base at the world origin.

    ``qpos = q`` (7,), and world coordinates of this model are arm-base coordinates.
    """
    spec = build_spec(config)
    for key in list(spec.keys):
        spec.delete(key)
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    spec.delete(spec.joint(BASE_JOINT))
    spec.body(ARM_BASE_BODY).pos = [0.0, 0.0, 0.0]
    return spec.compile()
