#!/bin/sh
# Install Debian 12's ROS 1 (Noetic generation) Python packages that vinespray's ROS adapter
# and its tests use: rospy, rosmaster, roslaunch, rosbag, the command-line tools (rostopic,
# rosnode, rosparam, rosservice) and the standard message packages.
# Idempotent and non-interactive; does nothing when everything is installed already, and only
# explains what is missing when not run as root or when apt-get is not available.
set -eu

PACKAGES="
python3-rospy
python3-rosmaster
python3-roslaunch
python3-rosbag
python3-rostopic
python3-rosnode
python3-rosparam
python3-rosservice
rosout
python3-rosgraph-msgs
python3-std-msgs
python3-std-srvs
python3-sensor-msgs
python3-nav-msgs
python3-geometry-msgs
python3-diagnostic-msgs
python3-visualization-msgs
"

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  echo "install-ros: ROS 1 packages already installed"
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "install-ros: no apt-get here; skipping (ROS tests will be skipped). Missing:$missing"
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "install-ros: not root; skipping (ROS tests will be skipped). To install:"
  echo "  sudo apt-get install -y --no-install-recommends$missing"
  exit 0
fi
echo "install-ros: installing$missing"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $missing
