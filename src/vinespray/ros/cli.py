"""``vinespray-ros``: run the spray controller or the simulated robot as ROS 1 nodes.

    vinespray-ros controller [ROS remappings and _param:=value ...]
    vinespray-ros sim        [ROS remappings and _param:=value ...]
    vinespray-ros launch sim.launch row:=examples/rows/demo_row.yaml [roslaunch args ...]
    vinespray-ros launch-dir

``launch`` runs Debian's ``roslaunch`` on one of the bundled launch files (or any path) with the
bundled ``vinespray_ros`` package on ``ROS_PACKAGE_PATH`` and this Python for the nodes; relative
paths given as ``row:=``, ``config:=``, ``log_dir:=`` or ``robot_log:=`` are made absolute (the
nodes run in ``ROS_HOME``). Errors are one line on stderr, exit code 2 for bad input.
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from vinespray.errors import VinesprayError

LAUNCH_DIR = Path(__file__).with_name("launch")
PATH_ARGS = ("row", "config", "log_dir", "robot_log")
USAGE = "usage: vinespray-ros {controller,sim,launch FILE [ARGS],launch-dir} [ROS args]"
EXIT_BAD_INPUT = 2


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> int:
    sys.stderr.write(f"vinespray-ros: error: {' '.join(message.split())}\n")
    return code


def _absolute_args(args: Sequence[str]) -> list[str]:
    out = []
    for arg in args:
        key, sep, value = arg.partition(":=")
        if sep and key in PATH_ARGS and value and not os.path.isabs(value):
            arg = f"{key}:={os.path.abspath(value)}"
        out.append(arg)
    return out


def launch(args: Sequence[str]) -> int:
    """Exec roslaunch on a bundled launch file (by name) or a path."""
    if not args:
        return _fail("launch needs a launch file: " + ", ".join(_launch_files()))
    roslaunch = shutil.which("roslaunch")
    if roslaunch is None:
        return _fail("roslaunch not found: install ROS 1 (tools/install-ros.sh)")
    name, rest = args[0], _absolute_args(args[1:])
    path = LAUNCH_DIR / name if (LAUNCH_DIR / name).is_file() else Path(name)
    if not path.is_file():
        return _fail(f"{name}: no such launch file (bundled: {', '.join(_launch_files())})")
    env = dict(os.environ)
    pkg_path = str(LAUNCH_DIR.parent)
    env["ROS_PACKAGE_PATH"] = os.pathsep.join(
        p for p in (pkg_path, env.get("ROS_PACKAGE_PATH", "")) if p
    )
    env["VINESPRAY_PYTHON"] = sys.executable
    os.execve(roslaunch, [roslaunch, str(path), *rest], env)
    return 0  # not reached


def _launch_files() -> list[str]:
    return sorted(p.name for p in LAUNCH_DIR.glob("*.launch"))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vinespray-ros``; returns the exit code."""
    full = list(sys.argv if argv is None else ["vinespray-ros", *argv])
    words = [a for a in full[1:] if ":=" not in a]
    if not words or words[0] in ("-h", "--help"):
        print(__doc__ if words else USAGE)
        return 0 if words else EXIT_BAD_INPUT
    command = words[0]
    if command == "launch-dir":
        print(LAUNCH_DIR)
        return 0
    if command == "launch":
        return launch(full[full.index("launch") + 1 :])
    if command not in ("controller", "sim"):
        return _fail(f"unknown command {command!r}; {USAGE}")
    logging.basicConfig(level=logging.INFO, format="vinespray: %(levelname)s: %(message)s")
    try:
        import rospy  # noqa: F401
    except ImportError as exc:
        return _fail(f"ROS 1 is not available ({exc}); install it with tools/install-ros.sh")
    try:
        if command == "controller":
            from vinespray.ros.controller_node import main as node_main
        else:
            from vinespray.ros.sim_node import main as node_main
        return node_main(full)
    except VinesprayError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
