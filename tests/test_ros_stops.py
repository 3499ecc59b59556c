"""When a controller node with ``~exit_when_done`` gives up on a safe stop
(:class:`vinespray.ros.stops.StopWatch`, no ROS needed): on the real controller in a closed loop
with the kinematic plant, the stops it calls final are the ones the controller never leaves with
good feedback, and a resumable stop ends the node only when it has not resumed in time. The
node and the launch around it: ``tests/test_ros.py`` (``*_safe_stop_ends_the_launch*``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from conftest import build
from vinespray.config import RunConfig
from vinespray.controller import Command, SprayController, Status
from vinespray.controller.types import Fault, Feedback
from vinespray.errors import SolverError
from vinespray.mpc import MPCConfig
from vinespray.robot import Gen3Sprayer
from vinespray.ros.stops import StopWatch
from vinespray.row.model import Row
from vinespray.sim.plants import Plant
from vinespray.sim_settings import SimConfig

TIMEOUT = 2.0  # [s] the node's default ~stop_timeout
FAULT_AT = 2.0  # [s] controller time of the injected fault


def _cmd(status: Status, fault: Fault | None, *, moving: bool = False) -> Command:
    qdot = np.full(7, 0.1 if moving else 0.0)
    return Command(0.0, 0.0, qdot, False, status, "why" if fault else "", fault)


def test_the_rules_on_single_commands() -> None:
    watch = StopWatch(timeout=TIMEOUT)
    stale = _cmd(Status.STOPPED, Fault.STALE_FEEDBACK)
    assert (
        watch.update(stale, now=10.0, latched=False) is None
    )  # the stop begins: the time-out starts
    assert watch.update(stale, now=11.9, latched=False) is None
    why = watch.update(stale, now=12.0, latched=False)
    assert why == "stopped safely and not resumed within ~stop_timeout (2 s): why"
    # resuming resets it; a stop still ramping down waits for rest
    assert watch.update(_cmd(Status.RUNNING, None), now=12.1, latched=False) is None
    for moving in (True, False):  # the command that reaches rest still says "stopping"
        final = _cmd(Status.STOPPING, Fault.MPC_FAILED, moving=moving)
        assert watch.update(final, now=12.2, latched=True) is None
    assert watch.update(_cmd(Status.STOPPED, Fault.MPC_FAILED), now=12.3, latched=True) == (
        "stopped safely, for good: why"
    )
    # not stops: waiting for the first feedback, an operator's ~stop, running or finished
    for cmd, latched, held in (
        (_cmd(Status.STOPPING, Fault.NO_FEEDBACK), False, False),
        (_cmd(Status.STOPPED, Fault.STOP_REQUESTED), True, True),
        (_cmd(Status.DEGRADED, Fault.MPC_FALLBACK), False, False),
        (_cmd(Status.FINISHED, None), False, False),
    ):
        watch = StopWatch(timeout=TIMEOUT)
        ends = [watch.update(cmd, now=t, latched=latched, held=held) for t in (0.0, 5.0, 50.0)]
        assert ends == [None] * 3, cmd
    stopped = _cmd(Status.STOPPED, Fault.STOP_REQUESTED)
    assert StopWatch(timeout=TIMEOUT).update(stopped, now=0.0, latched=True)


class _Loop:
    """The controller and the kinematic plant stepped together, the watch on every command."""

    def __init__(self, row: Row, *, config: RunConfig | None = None) -> None:
        self.config = config or RunConfig(sim=SimConfig(plant="kinematic"))
        parts: tuple[Gen3Sprayer, SprayController, Plant] = build(self.config, row)
        _, self.ctl, self.plant = parts
        self.watch = StopWatch(timeout=TIMEOUT)
        self.dt = self.config.controller.control_dt
        self.commands: list[Command] = []
        self.k = 0  # steps so far

    def run(
        self,
        until: float,
        *,
        feedback: Callable[[float], bool] = lambda t: True,
        inject: Callable[[SprayController], None] | None = None,
    ) -> tuple[float, str] | None:
        """Step on up to controller time ``until`` [s] (feedback sent while ``feedback(t)``,
        ``inject`` applied at FAULT_AT); the time and reason the watch ends it, or None."""
        while self.k * self.dt < until - 1e-9:
            now = self.k * self.dt
            self.k += 1
            if inject is not None and now >= FAULT_AT:
                inject(self.ctl)
                inject = None
            q, _, p, v = self.plant.state()
            fb = Feedback(t=now, q=q, p_base=p, v_base=v) if feedback(now) else None
            cmd = self.ctl.step(fb, now=now)
            self.commands.append(cmd)
            self.plant.apply(cmd.v_base, cmd.qdot)
            self.plant.advance(self.dt)
            why = self.watch.update(cmd, now=now, latched=self.ctl.latched)
            if why is not None:
                return now, why
        return None

    def stops(self) -> list[tuple[Status, Fault | None]]:
        kinds = [(c.status, c.fault) for c in self.commands if c.status is not Status.RUNNING]
        return list(dict.fromkeys(kinds))


def test_a_dropout_that_clears_in_time_rides_through(short_row: Row) -> None:
    loop = _Loop(short_row)
    back = FAULT_AT + 1.0  # resumes safety.resume_after (0.5 s) later: inside the time-out
    assert loop.run(FAULT_AT + 4.0, feedback=lambda t: not FAULT_AT <= t < back) is None
    assert (Status.STOPPED, Fault.STALE_FEEDBACK) in loop.stops()
    assert loop.commands[-1].status in (Status.RUNNING, Status.DEGRADED)


def test_a_dropout_that_does_not_clear_ends_the_run_after_the_time_out(short_row: Row) -> None:
    loop = _Loop(short_row)
    ended = loop.run(FAULT_AT + 10.0, feedback=lambda t: t < FAULT_AT)
    assert ended is not None
    t, why = ended
    timeout = loop.config.controller.safety.feedback_timeout
    t_stop = next(c.t for c in loop.commands if c.status is Status.STOPPING)
    assert t_stop == pytest.approx(FAULT_AT + timeout, abs=2 * loop.dt)
    assert t == pytest.approx(t_stop + TIMEOUT, abs=loop.dt / 2)
    assert why.startswith("stopped safely and not resumed within ~stop_timeout (2 s): stale")
    assert not loop.ctl.latched  # (a stop on feedback clears by itself)


class _FailingTSC:
    """The task-space controller, made to fail (``SolverError``) or to command NaN."""

    def __init__(self, tsc: object, *, nan: bool) -> None:
        self._tsc, self._nan = tsc, nan
        self.arm = tsc.arm  # type: ignore[attr-defined]

    def track(self, *args: object, **kwargs: object) -> object:
        if not self._nan:
            raise SolverError("made to fail")
        res = self._tsc.track(*args, **kwargs)  # type: ignore[attr-defined]
        return res._replace(qdot=np.full(7, np.nan))


def _fail_mpc(ctl: SprayController) -> None:
    ctl.mpc = _FailingMPC(ctl.mpc)  # type: ignore[assignment]


class _FailingMPC:
    def __init__(self, mpc: object) -> None:
        self.cfg: MPCConfig = mpc.cfg  # type: ignore[attr-defined]

    def solve(self, *args: object) -> object:
        raise SolverError("made to fail")


INJECTIONS: dict[Fault, Callable[[SprayController], None]] = {
    Fault.MPC_FAILED: _fail_mpc,
    Fault.TSC_FAILED: lambda ctl: setattr(ctl, "tsc", _FailingTSC(ctl.tsc, nan=False)),
    Fault.NONFINITE_COMMAND: lambda ctl: setattr(ctl, "tsc", _FailingTSC(ctl.tsc, nan=True)),
    Fault.STOP_REQUESTED: lambda ctl: ctl.request_stop("ROS time went back"),
}


@pytest.mark.parametrize("fault", list(INJECTIONS), ids=lambda f: f.value)
def test_a_final_stop_ends_the_run_at_rest_and_would_never_resume(
    short_row: Row, fault: Fault
) -> None:
    loop = _Loop(short_row)
    ended = loop.run(FAULT_AT + 10.0, inject=INJECTIONS[fault])
    assert ended is not None
    t, why = ended
    cmd = loop.commands[-1]
    assert (cmd.status, cmd.fault) == (Status.STOPPED, fault), loop.stops()
    assert loop.ctl.latched
    assert cmd.v_base == 0.0 and not cmd.qdot.any()
    assert why == f"stopped safely, for good: {cmd.reason}"
    assert t < FAULT_AT + TIMEOUT  # at rest: no time-out to wait for
    # final indeed: with good feedback all along, the controller stays stopped
    watch, loop.watch = loop.watch, StopWatch(timeout=np.inf)
    loop.commands.clear()
    loop.run(t + 2.0 * TIMEOUT)
    assert {c.status for c in loop.commands} == {Status.STOPPED}, loop.stops()
    assert loop.ctl.latched
    assert watch.update(loop.commands[-1], now=t + 2.0 * TIMEOUT, latched=True) is not None
