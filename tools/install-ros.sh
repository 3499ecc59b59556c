#!/bin/sh
# Install Debian 12's ROS 1 (Noetic generation) Python packages that vinespray's ROS adapter
# and its tests use: rospy, rosmaster, roslaunch, rosbag, the command-line tools (rostopic,
# rosnode, rosparam, rosservice) and the standard message packages (tools/install-debian.sh).
exec "$(dirname "$0")/install-debian.sh" "ROS 1" \
  python3-rospy python3-rosmaster python3-roslaunch python3-rosbag \
  python3-rostopic python3-rosnode python3-rosparam python3-rosservice rosout \
  python3-rosgraph-msgs python3-std-msgs python3-std-srvs python3-sensor-msgs \
  python3-nav-msgs python3-geometry-msgs python3-diagnostic-msgs python3-visualization-msgs
