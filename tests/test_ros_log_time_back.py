"""A ROS controller's run log stays readable when ROS time goes back: the node stops safely on
it (and with ``~exit_when_done`` exits 3, its log written), and ``vinespray report`` must read
that log, whose steps ``read_log`` and the deposit require in increasing time (no ROS needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vinespray.config import RunConfig
from vinespray.controller.types import Feedback, Status
from vinespray.ros.runlog import RosRunLog
from vinespray.row.model import Row
from vinespray.runlog import read_log
from vinespray.sim.loop import build_simulation
from vinespray.sim_settings import SimConfig

BACK_AT = 40  # the step at which ROS time jumps back
BACK_S = 0.5  # [s] by how much


def test_a_log_whose_ros_time_went_back_reads(short_row: Row, tmp_path: Path) -> None:
    config = RunConfig(sim=SimConfig(plant="kinematic"))
    parts, plant = build_simulation(config, short_row)
    ctl, dt = parts.controller, config.controller.control_dt
    record = RosRunLog(parts)
    now, stamps = 100.0, []
    for k in range(60):
        if k == BACK_AT:  # as ControllerNode.on_timer does when ROS time goes back
            last, now = now - dt, now - dt - BACK_S
            ctl.request_stop(f"ROS time went back from {last:.3f} s to {now:.3f} s")
        q, _, p, v = plant.state()
        fb = Feedback(t=now, q=q, p_base=p, v_base=v)
        cmd = ctl.step(fb, now=now)
        record.record(now, fb, cmd, fb_new=True, extrapolated=False, step_ms=1.0, latency_ms=1.0)
        stamps.append(now)
        plant.apply(cmd.v_base, cmd.qdot)
        plant.advance(dt)
        now += dt
    record.write(tmp_path)
    run = read_log(tmp_path)
    t = run.columns["t"]
    assert t.size == 60 and np.all(np.diff(t) > 0)
    # the steps after the jump keep their spacing on ROS time, one period after the last
    assert np.allclose(np.diff(t), dt)
    assert not run.finished
    assert Status.from_code(run.columns["status"][-1]) is not Status.RUNNING
    assert any("went back" in e.reason for e in run.events)
