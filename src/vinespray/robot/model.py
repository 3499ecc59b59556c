"""The MuJoCo model of the mobile manipulator (one MJCF file, patched from the settings at load).

``assets/gen3_sprayer.xml`` is this project's own model of the Kinova Gen3 7-DoF on a tracked
vehicle, with primitive shapes only. :func:`build_spec` loads it and writes the sprayer and mount
settings into it; :func:`load_model` compiles it for physics and :func:`model_xml` gives the
patched XML. Joint, actuator, site and body names are exposed as constants for simulators.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from vinespray.robot.config import RobotConfig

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


def _readonly(values: object) -> FloatArray:
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class RobotLimits:
    """The robot's limits and dimensions, read from the MJCF (its one source of truth).

    Arrays are read-only, one entry per arm joint (:data:`JOINT_NAMES` order).
    """

    q_min: FloatArray  # [rad] joint ranges (``range`` of each arm joint)
    q_max: FloatArray
    qdot_max: FloatArray  # [rad/s] joint speed limits (``ctrlrange`` of each velocity servo)
    tau_max: FloatArray  # [N m] joint torque limits (``forcerange`` of each velocity servo)
    q_preferred: FloatArray  # [rad] the preferred spraying pose (keyframe :data:`KEY_SPRAY`)
    v_base_max: float  # [m/s] the vehicle's speed limit (``ctrlrange`` of its servo)
    hull_half: tuple[float, float]  # [m] half length (x) and half width (y) of the hull
    hull_top_z: float  # [m] top of the hull in the vehicle frame

    @property
    def n_joints(self) -> int:
        return int(self.q_min.size)


def read_limits(model: mujoco.MjModel) -> RobotLimits:
    """The :class:`RobotLimits` of a full model (:func:`load_model`)."""
    joints = [model.joint(name) for name in JOINT_NAMES]
    servos = [model.actuator(name) for name in ACTUATOR_NAMES]
    qpos_adr = [int(j.qposadr[0]) for j in joints]
    key = model.key(KEY_SPRAY)
    hull = model.geom("hull")
    base = model.actuator(BASE_ACTUATOR)
    return RobotLimits(
        q_min=_readonly([j.range[0] for j in joints]),
        q_max=_readonly([j.range[1] for j in joints]),
        qdot_max=_readonly([s.ctrlrange[1] for s in servos]),
        tau_max=_readonly([s.forcerange[1] for s in servos]),
        q_preferred=_readonly(key.qpos[qpos_adr]),
        v_base_max=float(min(-base.ctrlrange[0], base.ctrlrange[1])),
        hull_half=(float(hull.size[0]), float(hull.size[1])),
        hull_top_z=float(hull.pos[2] + hull.size[2]),
    )


@functools.cache
def template_limits() -> RobotLimits:
    """The limits of the shipped MJCF (the settings patch the sprayer and mount, never these)."""
    return read_limits(mujoco.MjModel.from_xml_path(str(MODEL_PATH)))


_LIMITS = template_limits()
#: [rad] joint ranges. Joints 1, 3, 5, 7 are continuous on the real arm; the model (and the
#: controller) give them one full turn each way so that nothing winds up without bound.
Q_MIN = _LIMITS.q_min
Q_MAX = _LIMITS.q_max
#: [rad/s] joint speed limits.
QDOT_MAX = _LIMITS.qdot_max
#: [N m] joint torque limits.
TAU_MAX = _LIMITS.tau_max
#: [rad] the preferred spraying pose q_d: spray frame about (0, 0.858, 0.638) m from the arm base,
#: spraying towards +y (18 deg upwards) with level roll.
Q_PREFERRED = _LIMITS.q_preferred


def _quat_about_x(angle: float) -> list[float]:
    return [math.cos(angle / 2.0), math.sin(angle / 2.0), 0.0, 0.0]


def build_spec(config: RobotConfig | None = None) -> mujoco.MjSpec:
    """Load the MJCF and write ``config`` (sprayer, mount) into it; returns an uncompiled spec."""
    config = config or RobotConfig()
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    mx, my, mz = config.mount_offset
    spec.body(ARM_BASE_BODY).pos = [mx, my, mz]
    spec.geom("mount").fromto = [mx, my, template_limits().hull_top_z, mx, my, mz]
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
