#!/bin/sh
# Install the Debian packages vinespray's tests need beside Python and ROS: Chromium and its
# driver (the browser editor's tests) and Mesa's EGL with its software renderer (MuJoCo's
# offscreen rendering for `vinespray scan`) (tools/install-debian.sh).
exec "$(dirname "$0")/install-debian.sh" "browser and offscreen rendering" \
  chromium chromium-driver libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgles2 libosmesa6
