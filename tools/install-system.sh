#!/bin/sh
# Install the Debian packages vinespray's tests need beside Python: Chromium and its driver (the
# browser editor's tests) and Mesa's EGL with its software renderer (MuJoCo's offscreen
# rendering for `vinespray scan`). Idempotent and non-interactive; does nothing when everything
# is installed, and only explains what is missing when not run as root.
set -eu

PACKAGES="
chromium
chromium-driver
libegl1
libegl-mesa0
libgl1-mesa-dri
libgbm1
libgles2
libosmesa6
"

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  echo "install-system: browser and offscreen-rendering packages already installed"
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "install-system: apt-get not found; please install:$missing" >&2
  exit 1
fi
if [ "$(id -u)" != 0 ]; then
  echo "install-system: run as root (or install them yourself):$missing" >&2
  exit 1
fi
if [ ! -f /tmp/.vinespray-apt-updated ]; then
  apt-get update -qq && touch /tmp/.vinespray-apt-updated
fi
# shellcheck disable=SC2086
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
echo "install-system: installed$missing"
