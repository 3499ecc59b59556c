"""Default ROS names shared by the nodes and the bag writer (plain Python, no ROS needed).

Topic names are relative, so they resolve in the node's namespace and can be remapped
(``joint_states:=/my_gen3/joint_states``). Frame ids follow REP 105.
"""

from __future__ import annotations

from vinespray.robot.model import JOINT_NAMES as _MODEL_JOINTS

#: Arm joints in the order of the controller's ``q`` and of the velocity command (Kinova naming).
JOINT_NAMES: tuple[str, ...] = _MODEL_JOINTS

# robot -> controller
JOINT_STATES = "joint_states"  # sensor_msgs/JointState: arm encoders
ODOMETRY = "odom"  # nav_msgs/Odometry: base odometry (x along the row)
# controller -> robot
JOINT_VELOCITY = "joint_group_velocity_controller/command"  # std_msgs/Float64MultiArray [rad/s]
BASE_VELOCITY = "cmd_vel"  # geometry_msgs/Twist, linear.x [m/s]
PUMP = "pump"  # std_msgs/Bool
STEP = "vinespray/step"  # std_msgs/Header: stamp = controller time of the step just published
# controller status and visualisation
DIAGNOSTICS = "diagnostics"  # diagnostic_msgs/DiagnosticArray
REFERENCE_PATH = "vinespray/reference"  # nav_msgs/Path: the lawnmower reference
PLAN_PATH = "vinespray/plan"  # nav_msgs/Path: the MPC's planned spray positions p_S*
FOLIAGE = "vinespray/foliage"  # visualization_msgs/MarkerArray: the foliage band outlines
# logs only (the bag writer)
SPRAY_POSITION = "vinespray/spray_position"  # geometry_msgs/PointStamped: measured spray frame
SPRAY_TARGET = "vinespray/spray_target"  # geometry_msgs/PointStamped: p_S* now
REFERENCE_POINT = "vinespray/reference_point"  # geometry_msgs/PointStamped: reference now

ODOM_FRAME = "odom"  # world frame of the row: x along the row, z up
BASE_FRAME = "base_link"  # the vehicle frame

DIAGNOSTIC_NAME = "vinespray: spray controller"
