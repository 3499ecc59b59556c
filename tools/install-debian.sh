#!/bin/sh
# tools/install-debian.sh LABEL PACKAGE...: install the Debian packages that are missing, with
# apt-get, non-interactively. Does nothing when all are installed; when some are missing and
# this is not root (or there is no apt-get) it says which and exits 1. The one installer behind
# tools/install-ros.sh, tools/install-system.sh and ./dev's own set-up.
set -eu
label=$1
shift

missing=""
for p in "$@"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  echo "install: $label: already installed"
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "install: $label: no apt-get here; please install:$missing" >&2
  exit 1
fi
if [ "$(id -u)" != 0 ]; then
  echo "install: $label: not root; to install: sudo apt-get install -y --no-install-recommends$missing" >&2
  exit 1
fi
if [ ! -f /tmp/.vinespray-apt-updated ]; then
  if apt-get update -qq; then touch /tmp/.vinespray-apt-updated; fi
fi
echo "install: $label: installing$missing"
# shellcheck disable=SC2086
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
