<?xml version="1.0"?>
<package format="2">
  <!-- Makes the bundled launch files and node wrapper findable by roslaunch
       (`vinespray-ros launch` puts this folder's parent on ROS_PACKAGE_PATH). -->
  <name>vinespray_ros</name>
  <version>0.1.0</version>
  <description>vinespray's spray controller and simulated robot as ROS 1 nodes</description>
  <maintainer email="vinespray@example.invalid">vinespray developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
</package>
