"""The robot: Kinova Gen3 7-DoF with a spray stick on a tracked vehicle (model + kinematics).

``Gen3Sprayer`` gives the spray frame's pose and 4-D task Jacobian in the arm-base frame;
``load_model`` gives the MuJoCo physics model built from the same MJCF.
"""

from vinespray.robot.config import RobotConfig, SprayerConfig
from vinespray.robot.kinematics import Gen3Sprayer
from vinespray.robot.model import (
    ACTUATOR_NAMES,
    ARM_BASE_BODY,
    BASE_ACTUATOR,
    BASE_JOINT,
    FLANGE_SITE,
    JOINT_NAMES,
    KEY_SPRAY,
    KEY_ZERO,
    MODEL_PATH,
    NOZZLE_SITE,
    Q_MAX,
    Q_MIN,
    Q_PREFERRED,
    QDOT_MAX,
    SPRAY_SITE,
    TAU_MAX,
    VEHICLE_BODY,
    RobotLimits,
    build_spec,
    kinematic_model,
    load_model,
    model_xml,
    read_limits,
    template_limits,
)

__all__ = [
    "ACTUATOR_NAMES",
    "ARM_BASE_BODY",
    "BASE_ACTUATOR",
    "BASE_JOINT",
    "FLANGE_SITE",
    "JOINT_NAMES",
    "KEY_SPRAY",
    "KEY_ZERO",
    "MODEL_PATH",
    "NOZZLE_SITE",
    "QDOT_MAX",
    "Q_MAX",
    "Q_MIN",
    "Q_PREFERRED",
    "SPRAY_SITE",
    "TAU_MAX",
    "VEHICLE_BODY",
    "Gen3Sprayer",
    "RobotConfig",
    "RobotLimits",
    "SprayerConfig",
    "build_spec",
    "kinematic_model",
    "load_model",
    "model_xml",
    "read_limits",
    "template_limits",
]
