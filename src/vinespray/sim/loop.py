"""The simulated closed loop (paper Figure 3): plant -> sensors -> controller -> plant.

``simulate(config, row)`` sprays the whole row: the robot starts at rest with the spray frame
``SimConfig.lead_in`` before the first segment (:func:`vinespray.assembly.start_state`), and the
run ends when the controller has passed the end of the reference and the robot is at rest. The
result is a :class:`vinespray.runlog.RunLog` with the plant's true state beside what the
controller measured.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from vinespray.assembly import RunParts, build_run
from vinespray.config import RunConfig
from vinespray.controller import Command
from vinespray.row.model import Row
from vinespray.runlog import RunLog, StepRecorder
from vinespray.sim.plants import Plant, build_plant
from vinespray.sim.sensors import FaultSchedule, Sensors
from vinespray.sim_settings import FaultKind

log = logging.getLogger(__name__)


def build_simulation(config: RunConfig, row: Row) -> tuple[RunParts, Plant]:
    """The parts of a simulated run and its plant, the robot at rest at the start; the MPC's
    deadline on the wall clock only with ``sim.real_time_deadlines`` (else simulated time waits
    for the solver, so that a run does not depend on the machine's load)."""
    clock = time.perf_counter if config.sim.real_time_deadlines else None
    parts = build_run(config, row, deadline_clock=clock)
    return parts, build_plant(config.sim, parts.arm, parts.start)


def simulate(
    config: RunConfig,
    row: Row,
    *,
    progress: Callable[[float], None] | None = None,
) -> RunLog:
    """Spray ``row`` in simulation; ``progress(fraction)`` is called about once per second of
    simulated time."""
    parts, plant = build_simulation(config, row)
    return run_closed_loop(parts, plant, progress=progress)


def run_closed_loop(
    parts: RunParts,
    plant: Plant,
    *,
    progress: Callable[[float], None] | None = None,
) -> RunLog:
    """The loop of :func:`simulate` on parts the caller built (e.g. with another planner in place
    of the MPC, as the constant-speed baseline does)."""
    config, ctl = parts.config, parts.controller
    sim = config.sim
    dt = config.controller.control_dt
    faults = FaultSchedule(sim.faults)
    sensors = Sensors(sim.sensors, faults, rng=np.random.default_rng(sim.seed))
    horizon = parts.reference.duration + config.controller.tail
    max_t = sim.max_duration or 3.0 * horizon + 30.0
    recorder = StepRecorder(
        config, parts.row, ctl, reference=parts.reference, truth=True, source="simulation"
    )
    latency_steps = round(sim.sensors.latency / dt)
    pending: deque[Command] = deque()
    # stop requests as [request time, resume time or None], each fired once when reached
    stop_events = [
        [f.start, f.start + f.duration if f.duration > 0 else None]
        for f in sim.faults
        if f.kind is FaultKind.STOP
    ]
    next_progress = 1.0
    while True:
        t = plant.t
        q, _, p_base, v_base = plant.state()
        for event in stop_events:
            if event[0] is not None and t >= event[0]:
                ctl.request_stop("stop requested (fault scenario)")
                event[0] = None
            elif event[0] is None and event[1] is not None and t >= event[1]:
                ctl.resume()
                event[1] = None
        fb = sensors.read(t, q, p_base, v_base)
        push = faults.active(FaultKind.PUSH, t)
        plant.push(push.magnitude if push else 0.0)
        cmd = ctl.step(fb, now=t)
        pending.append(cmd)
        if len(pending) > latency_steps:
            sent = pending.popleft()
            plant.apply(sent.v_base, sent.qdot)
        else:
            plant.apply(0.0, np.zeros_like(q))
        # the feedback the step used: the last fresh one (None until the first arrives)
        recorder.record(t, ctl.last_feedback, cmd, q_true=q, p_base_true=p_base, v_base_true=v_base)
        if ctl.done or t >= max_t:
            break
        plant.advance(dt)
        if progress is not None and t >= next_progress:
            next_progress += 1.0
            progress(min(ctl.tau / horizon, 1.0))
    if not ctl.done:
        why = f": {ctl.reason}" if ctl.reason else ""
        log.warning(
            "run stopped at the time limit %.1f s (controller %s%s)", max_t, ctl.status.value, why
        )
    return recorder.log(arm=parts.arm, finished=ctl.done)
