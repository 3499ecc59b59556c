"""Loop latency of the controller over ROS 1: feedback in -> commands out, at the control rate.

Starts a private rosmaster (127.0.0.1, free port), the simulated robot (kinematic plant) and the
controller node, sprays ``--seconds`` of the short row and prints median, p99 and max of

- the controller's step (timer tick -> the three commands published),
- feedback in -> commands out inside the controller (newest measurement's arrival -> published;
  on wall time this includes waiting for the next timer tick, up to one control period),
- the robot's round trip (state published -> the step's commands received),

on wall time at the control rate (as on a robot) and in lockstep on sim time (as fast as it goes),
beside the in-process baseline (the controller's step without ROS, from ``simulate``).

    PYTHONPATH=src .venv/bin/python benchmarks/bench_ros_latency.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from vinespray.config import RunConfig
from vinespray.ros.local import LocalRos
from vinespray.row.io import load_row
from vinespray.sim.loop import simulate
from vinespray.trajectory_csv import read_trajectory_csv

ROOT = Path(__file__).resolve().parents[1]
ROW = ROOT / "tests" / "data" / "short_row.yaml"


def _stats(values: np.ndarray) -> tuple[float, float, float]:
    v = values[np.isfinite(values)]
    return float(np.median(v)), float(np.percentile(v, 99)), float(v.max())


def _row(label: str, values: np.ndarray) -> str:
    med, p99, mx = _stats(values)
    return f"  {label:<44} {med:8.3f} {p99:8.3f} {mx:8.3f}  (n={np.isfinite(values).sum()})"


def over_ros(work: Path, *, lockstep: bool, seconds: float) -> dict[str, np.ndarray]:
    """Per-step timings [ms] of one run over ROS: on wall time for ``seconds`` after the
    controller starts running, in lockstep the whole row."""
    log_dir, robot_log = work / "run", work / "robot.npz"
    with LocalRos(work, sim_time=lockstep, python_path=str(ROOT / "src")) as ros:
        robot = [f"_row:={ROW}", "_plant:=kinematic", f"_log:={robot_log}"]
        robot += ["_lockstep:=true"] if lockstep else ["_publish_clock:=false"]
        ros.node("robot", "sim", *robot)
        ctl = [f"_row:={ROW}", f"_log_dir:={log_dir}", f"_exit_when_done:={lockstep}"]
        ctl += ["_lockstep:=true"] if lockstep else []
        controller = ros.node("controller", "controller", *ctl)
        deadline = time.monotonic() + 300.0
        while "status running" not in ros.output("controller") and time.monotonic() < deadline:
            time.sleep(0.1)
        if lockstep:
            controller.wait(max(deadline - time.monotonic(), 1.0))
        else:
            time.sleep(seconds)
        ros.stop("controller")
        ros.stop("robot")
        t = read_trajectory_csv(log_dir / "timing.csv")
        robot_ms = np.load(robot_log)["command_ms"]
    return {
        "step": t["step_ms"],
        "latency": np.where(t["fb_new"] > 0, t["latency_ms"], np.nan),
        "robot": robot_ms,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds on wall time")
    args, _ = parser.parse_known_args()  # `./dev bench` passes its arguments to every benchmark
    if shutil.which("rosmaster") is None or importlib.util.find_spec("rospy") is None:
        print("bench_ros_latency: skipped, ROS 1 is not installed (tools/install-ros.sh)")
        return
    cfg = RunConfig()
    cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, plant="kinematic"))
    run = simulate(cfg, load_row(ROW))
    c = run.columns
    baseline = c["tsc_ms"] + np.nan_to_num(c["mpc_ms"])
    print(f"controller over ROS 1, {cfg.controller.control_rate:.0f} Hz, short row  [ms]")
    print(f"  {'':<44} {'median':>8} {'p99':>8} {'max':>8}")
    print(_row("in-process step (no ROS), baseline", baseline))
    with tempfile.TemporaryDirectory() as tmp:
        wall = over_ros(Path(tmp) / "wall", lockstep=False, seconds=args.seconds)
        print("wall time, robot at the control rate:")
        print(_row("controller step (tick -> published)", wall["step"]))
        print(_row("feedback in -> commands out (controller)", wall["latency"]))
        print(_row("robot: state out -> commands in", wall["robot"]))
        lock = over_ros(Path(tmp) / "lock", lockstep=True, seconds=args.seconds)
        print("sim time, lockstep (as fast as it goes):")
        print(_row("controller step (tick -> published)", lock["step"]))
        print(_row("feedback in -> commands out (controller)", lock["latency"]))
        print(_row("robot: state out -> commands in", lock["robot"]))
    summary = {k: _stats(v) for k, v in wall.items()}
    print(json.dumps({"wall_time_ms": summary}))


if __name__ == "__main__":
    main()
