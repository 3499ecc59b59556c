"""Faults injected into a closed-loop run: the controller stops safely, says why, keeps every
command within limits, and resumes where the fault clears."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import build
from vinespray.config import RunConfig
from vinespray.controller import Status
from vinespray.controller.types import Feedback
from vinespray.evaluation import limit_violations
from vinespray.row.model import Row
from vinespray.runlog import RunLog
from vinespray.sim.loop import simulate
from vinespray.sim_settings import FaultConfig, SimConfig

STOPPED = (Status.STOPPING.code, Status.STOPPED.code)


def _run(row: Row, *faults: FaultConfig, max_duration: float = 0.0) -> RunLog:
    sim = SimConfig(plant="kinematic", faults=faults, max_duration=max_duration)
    return simulate(RunConfig(sim=sim), row)


def _check_commands(run: RunLog) -> None:
    c = run.columns
    assert sum(limit_violations(run).values()) == 0
    for name in ("v_base_cmd", "qdot_cmd"):
        assert np.isfinite(c[name]).all()
    a_max = run.config.mpc.u_max[0]
    dt = run.config.controller.control_dt
    assert np.abs(np.diff(c["v_base_cmd"])).max() <= a_max * dt + 1e-12
    stopped = np.isin(c["status"], STOPPED)
    assert not (c["pump"][stopped] > 0).any(), "pump on while stopping or stopped"


def _reasons(run: RunLog, status: str) -> list[str]:
    return [e.reason for e in run.events if e.status.value == status]


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        (FaultConfig(kind="dropout", start=6.0, duration=0.6), "stale feedback"),
        (FaultConfig(kind="nan_burst", start=6.0, duration=0.2), "NaN"),
        (FaultConfig(kind="frozen_encoder", start=6.0, duration=1.0), "frozen"),
        (FaultConfig(kind="stop", start=6.0, duration=2.0), "stop requested"),
    ],
)
def test_fault_stops_safely_then_resumes_and_finishes(
    short_row: Row, fault: FaultConfig, reason: str
) -> None:
    run = _run(short_row, fault)
    _check_commands(run)
    stops = _reasons(run, "stopping")
    assert stops and reason in stops[0]
    assert "stopped" in [e.status.value for e in run.events]
    t_stop = next(e.t for e in run.events if e.status is Status.STOPPING)
    assert fault.start <= t_stop <= fault.start + 0.25
    assert run.finished, run.events


def test_stop_request_without_resume_holds_still(short_row: Row) -> None:
    run = _run(short_row, FaultConfig(kind="stop", start=4.0, duration=0.0), max_duration=12.0)
    _check_commands(run)
    assert not run.finished
    c = run.columns
    late = c["t"] > 8.0
    assert (c["status"][late] == Status.STOPPED.code).all()
    assert not c["qdot_cmd"][late].any() and not c["v_base_cmd"][late].any()
    assert np.ptp(c["p_base_true"][late]) == 0.0


def test_odometry_jump_degrades_and_replans(short_row: Row) -> None:
    run = _run(short_row, FaultConfig(kind="odometry_jump", start=6.0, duration=0.0, magnitude=0.1))
    _check_commands(run)
    degraded = _reasons(run, "degraded")
    assert degraded and re.search(r"odometry jumped by \+0\.10\d m", degraded[0])
    assert run.finished


def test_push_on_the_base_is_absorbed(short_row: Row) -> None:
    run = _run(short_row, FaultConfig(kind="push", start=6.0, duration=0.5, magnitude=60.0))
    _check_commands(run)
    assert run.finished
    assert not _reasons(run, "stopping")


def test_late_or_repeated_feedback_is_never_fresh(short_row: Row) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    _, ctl, plant = build(cfg, short_row)
    q, _, p, _ = plant.state()
    timeout = cfg.controller.safety.feedback_timeout
    fb = Feedback(t=0.0, q=q, p_base=p)
    cmd = ctl.step(fb, now=0.0)
    assert cmd.status is Status.RUNNING
    now = 0.0
    while now < timeout + 0.05:  # the same old message again and again
        now += 0.01
        cmd = ctl.step(fb, now=now)
    assert cmd.status in (Status.STOPPING, Status.STOPPED) and "stale feedback" in cmd.reason
    older = Feedback(t=-0.5, q=q, p_base=p)  # a late, reordered message
    assert not ctl._monitor.is_new(older)


def test_joint_outside_its_limits_stops(short_row: Row) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    arm, ctl, plant = build(cfg, short_row)
    q, _, p, _ = plant.state()
    ctl.step(Feedback(t=0.0, q=q, p_base=p), now=0.0)
    bad = q.copy()
    bad[1] = arm.q_max[1] + 0.1
    cmd = ctl.step(Feedback(t=0.01, q=bad, p_base=p), now=0.01)
    assert cmd.status in (Status.STOPPING, Status.STOPPED)
    assert "joint 2" in cmd.reason
    assert not cmd.pump


def test_no_feedback_yet_holds_still(short_row: Row) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    _, ctl, _ = build(cfg, short_row)
    cmd = ctl.step(None, now=0.0)
    assert cmd.v_base == 0.0 and not cmd.qdot.any() and not cmd.pump


def test_feedback_from_the_future_is_refused(short_row: Row) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    _, ctl, plant = build(cfg, short_row)
    q, _, p, _ = plant.state()
    ctl.step(Feedback(t=0.0, q=q, p_base=p), now=0.0)
    cmd = ctl.step(Feedback(t=1e6, q=q, p_base=p), now=0.01)
    assert cmd.status in (Status.STOPPING, Status.STOPPED)
    assert "future" in cmd.reason
    now = 0.01
    for _ in range(30):  # later real messages are fresh again: not blocked by the future one
        now += 0.01
        cmd = ctl.step(Feedback(t=now, q=q, p_base=p), now=now)
    assert "stale" not in cmd.reason


def test_a_single_frozen_joint_is_detected(short_row: Row) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    _, ctl, plant = build(cfg, short_row)
    dt = cfg.controller.control_dt
    reasons = []
    now = 0.0
    frozen = None
    for _ in range(600):
        q, _, p, v = plant.state()
        if now > 2.0:
            frozen = q[1] if frozen is None else frozen
            q = q.copy()
            q[1] = frozen  # joint 2 encoder stops changing
        cmd = ctl.step(Feedback(t=now, q=q, p_base=p, v_base=v), now=now)
        reasons.append(cmd.reason)
        plant.apply(cmd.v_base, cmd.qdot)
        plant.advance(dt)
        now += dt
    assert any("joint 2 encoder frozen" in r for r in reasons)


def test_base_limits_must_straddle_zero(short_row: Row) -> None:
    import dataclasses

    from vinespray.errors import ConfigError

    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    bad = cfg.replace(mpc=dataclasses.replace(cfg.mpc, u_min=(0.05, -1.5, -1.5)))
    with pytest.raises(ConfigError, match=r"u_min\[0\]"):
        build(bad, short_row)


class _SlowMPC:
    """The run's MPC with every solve made to take ``delay`` [s] of wall time."""

    def __init__(self, mpc: object, delay: float) -> None:
        self._mpc, self._delay, self.cfg = mpc, delay, mpc.cfg  # type: ignore[attr-defined]

    def solve(self, x0: np.ndarray, y_ref: np.ndarray) -> object:
        import time

        time.sleep(self._delay)
        return self._mpc.solve(x0, y_ref)  # type: ignore[attr-defined]


@pytest.mark.parametrize("real_time", [True, False])
def test_a_late_mpc_solve_degrades_only_under_real_time_deadlines(
    short_row: Row, real_time: bool
) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic", real_time_deadlines=real_time))
    _, ctl, plant = build(cfg, short_row)
    assert (ctl.deadline_clock is not None) is real_time
    ctl.mpc = _SlowMPC(ctl.mpc, delay=2.0 * cfg.controller.control_dt)
    dt = cfg.controller.control_dt
    statuses, now = [], 0.0
    for _ in range(40):  # 0.4 s: the first plan (late but the only one) and three late re-plans
        q, _, p, v = plant.state()
        cmd = ctl.step(Feedback(t=now, q=q, p_base=p, v_base=v), now=now)
        statuses.append((cmd.status, cmd.reason))
        plant.apply(cmd.v_base, cmd.qdot)
        plant.advance(dt)
        now += dt
    degraded = [r for s, r in statuses if s is Status.DEGRADED]
    if real_time:
        assert degraded and all("MPC took longer than its step" in r for r in degraded)
        assert statuses[-1][0] is Status.DEGRADED  # following the previous plan, not stopped
    else:
        assert not degraded and all(s is Status.RUNNING for s, _ in statuses)


class _BadTSC:
    """The run's task-space controller with its joint velocities replaced by ``qdot``."""

    def __init__(self, tsc: object, qdot: np.ndarray) -> None:
        self._tsc, self._qdot, self.arm = tsc, qdot, tsc.arm  # type: ignore[attr-defined]

    def track(self, *args: object, **kwargs: object) -> object:
        res = self._tsc.track(*args, **kwargs)  # type: ignore[attr-defined]
        return res._replace(qdot=self._qdot.copy())


@pytest.mark.parametrize("bad", ["over_limit", "nan"])
def test_the_last_guard_never_lets_a_bad_joint_command_through(short_row: Row, bad: str) -> None:
    cfg = RunConfig(sim=SimConfig(plant="kinematic"))
    arm, ctl, plant = build(cfg, short_row)
    qdot = 3.0 * arm.qdot_max * np.array([1, -1, 1, -1, 1, -1, 1])
    if bad == "nan":
        qdot[2] = np.nan
    dt = cfg.controller.control_dt
    now = 0.0
    for _ in range(50):  # settle into running first
        q, _, p, v = plant.state()
        cmd = ctl.step(Feedback(t=now, q=q, p_base=p, v_base=v), now=now)
        plant.apply(cmd.v_base, cmd.qdot)
        plant.advance(dt)
        now += dt
    previous = cmd.qdot
    ctl.tsc = _BadTSC(ctl.tsc, qdot)
    q, _, p, v = plant.state()
    cmd = ctl.step(Feedback(t=now, q=q, p_base=p, v_base=v), now=now)
    assert np.isfinite(cmd.qdot).all()
    assert (np.abs(cmd.qdot) <= arm.qdot_max).all()
    if bad == "over_limit":  # clipped to the speed limits, still running
        np.testing.assert_array_equal(np.abs(cmd.qdot), arm.qdot_max)
        assert cmd.status is Status.RUNNING
    else:  # holds the last good command and stops safely
        np.testing.assert_array_equal(cmd.qdot, previous)
        assert cmd.status is Status.STOPPING and "non-finite" in cmd.reason
        assert not cmd.pump
