"""The simulated closed loop (paper Figure 3): plant -> sensors -> controller -> plant.

``simulate(config, row)`` sprays the whole row: the robot starts at rest with the spray frame
``SimConfig.lead_in`` before the first segment, and the run ends when the controller has passed
the end of the reference and the robot is at rest.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vinespray.config import RunConfig
from vinespray.control import TaskSpaceController
from vinespray.controller import Command, SprayController, Status
from vinespray.controller.types import FloatArray
from vinespray.mpc import TaskSpaceMPC
from vinespray.reference import LawnmowerReference, lawnmower
from vinespray.robot import Gen3Sprayer
from vinespray.row.model import Row
from vinespray.sim.plants import KinematicPlant, MujocoPlant, Plant
from vinespray.sim.recorder import Recorder
from vinespray.sim.sensors import FaultSchedule, Sensors

log = logging.getLogger(__name__)

STATUS_CODES = {status: i for i, status in enumerate(Status)}
assert STATUS_CODES[Status.RUNNING] == 0  # (step_row takes the common case without a lookup)

#: Columns of the trajectory, one row per control step (docs/trajectory.md describes them).
LAYOUT: dict[str, int] = {
    "t": 1,  # [s] simulation time
    "tau": 1,  # [s] reference time
    "p_base": 1,  # [m] true base position along the row
    "v_base": 1,  # [m/s] true base velocity
    "p_base_meas": 1,  # [m] odometry (NaN while no feedback)
    "q": 7,  # [rad] true joint positions
    "v_base_cmd": 1,  # [m/s] commanded base velocity
    "qdot_cmd": 7,  # [rad/s] commanded joint velocities
    "pump": 1,  # 1 = pump commanded on
    "ref_pump": 1,  # 1 = the reference has the pump on at tau (filled in after the run)
    "status": 1,  # index into vinespray.controller.Status
    "p_spray": 3,  # [m] true spray frame position, world
    "d_spray": 3,  # true spray direction (unit), world
    "p_spray_meas": 3,  # [m] spray frame position from encoders + odometry, world
    "roll": 1,  # [rad] measured roll of the spray frame
    "p_star": 2,  # [m] MPC-planned [p_Sx, p_Sz] at this time (paper's p_S*)
    "y_ref": 2,  # [m] lawnmower reference [p_Sx, p_Sz] at tau (filled in after the run)
    "p_base_plan": 1,  # [m] planned base position
    "p_arm_x_plan": 1,  # [m] planned arm x offset p_Ax
    "mpc_solved": 1,  # 1 = an MPC solve ran in this step
    "mpc_ms": 1,  # [ms] its wall time (NaN when none ran)
    "mpc_slack": 1,  # softened state-bound violation of the last solve
    "tsc_ms": 1,  # [ms] wall time of the task-space step
    "manipulability": 1,  # of the 4D task Jacobian
}
#: the columns :func:`fill_after_run` derives after the run (not recorded in the loop)
AFTER_RUN = ("ref_pump", "p_spray", "d_spray", "y_ref")
#: the columns recorded each control step (:func:`step_row`), in :data:`LAYOUT` order
STEP_LAYOUT: dict[str, int] = {k: w for k, w in LAYOUT.items() if k not in AFTER_RUN}


@dataclass
class SimRun:
    """Everything a simulated run produced."""

    config: RunConfig
    row: Row
    reference: LawnmowerReference
    columns: dict[str, FloatArray]
    wall_time_s: float  # [s]
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (t, status, reason)
    finished: bool = False  # the controller reached FINISHED (not the time limit)

    @property
    def sim_time_s(self) -> float:
        t = self.columns["t"]
        return float(t[-1] - t[0]) if t.size else 0.0

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


def step_row(
    t: float,
    ctl: SprayController,
    cmd: Command,
    *,
    q: list[float],
    p_base: float,
    v_base: float,
    p_base_meas: float,
) -> list[float]:
    """One :data:`STEP_LAYOUT` row for the step at ``t`` [s]: the robot's state (``q`` (7), base
    position and speed), the command and the controller's diagnostics."""
    info = ctl.info
    p_meas = info.p_world_spray
    return [
        t,
        ctl.tau,
        p_base,
        v_base,
        p_base_meas,
        *q,
        cmd.v_base,
        *cmd.qdot.tolist(),
        float(cmd.pump),
        0.0 if cmd.status is Status.RUNNING else float(STATUS_CODES[cmd.status]),
        p_meas[0],
        p_meas[1],
        p_meas[2],
        info.roll,
        info.p_star[0],
        info.p_star[1],
        info.p_base_plan,
        info.p_arm_x_plan,
        float(info.mpc_solved),
        1e3 * info.mpc_time_s if info.mpc_solved else math.nan,
        info.mpc_slack,
        1e3 * info.tsc_time_s,
        info.manipulability,
    ]


def fill_after_run(
    columns: dict[str, FloatArray], *, arm: Gen3Sprayer, reference: LawnmowerReference
) -> None:
    """Add the columns derived after a run, off the control loop (:data:`AFTER_RUN`) to the
    recorded :data:`STEP_LAYOUT` columns, and put them all in :data:`LAYOUT` order: the spray
    frame's world pose ``p_spray``/``d_spray`` from the logged ``q`` and ``p_base`` (NaN where
    they are not finite), and the reference ``y_ref``/``ref_pump`` at the logged ``tau``."""
    n = columns["t"].shape[0]
    p_world, d_world = np.empty((n, 3)), np.empty((n, 3))
    finite = np.isfinite(columns["q"]).all(axis=1) & np.isfinite(columns["p_base"])
    for i, q in enumerate(columns["q"]):
        if finite[i]:
            p_world[i], d_world[i] = arm.spray_point_direction(q)
    p_world += arm.mount_offset
    p_world[:, 0] += columns["p_base"]
    p_world[~finite] = math.nan
    d_world[~finite] = math.nan
    derived = {
        "p_spray": p_world,
        "d_spray": d_world,
        "y_ref": reference.position(columns["tau"]),
        "ref_pump": np.asarray(reference.pump(columns["tau"]), dtype=float).reshape(n),
    }
    ordered = {name: derived[name] if name in AFTER_RUN else columns[name] for name in LAYOUT}
    columns.clear()
    columns.update(ordered)


def build(config: RunConfig, row: Row) -> tuple[Gen3Sprayer, SprayController, Plant]:
    """The robot model, the controller and the plant for a run, the robot at rest at the start."""
    arm = Gen3Sprayer(config.robot)
    q0 = np.array(arm.q_preferred, dtype=float)
    p_arm = arm.spray_position(q0)
    mount = arm.mount_offset
    x_start = row.start - config.sim.lead_in
    p_base0 = x_start - mount[0] - float(p_arm[0])
    z_start = float(mount[2] + p_arm[2])
    ref = lawnmower(row, config=config.reference, start=(x_start, z_start))
    mpc = TaskSpaceMPC(config.mpc)
    tsc = TaskSpaceController(arm, config=config.tsc)
    ctl = SprayController(
        reference=ref,
        row=row,
        mpc=mpc,
        tsc=tsc,
        mount_offset=tuple(float(v) for v in mount),  # type: ignore[arg-type]
        canopy_y=config.robot.canopy_y,
        config=config.controller,
        deadline_clock=time.perf_counter if config.sim.real_time_deadlines else None,
    )
    sim = config.sim
    plant: Plant
    if sim.plant == "physics":
        plant = MujocoPlant(
            arm,
            q0=q0,
            p_base0=p_base0,
            base_accel_max=sim.base_accel_max,
            physics_dt=sim.physics_dt,
        )
    else:
        plant = KinematicPlant(q0=q0, p_base0=p_base0, base_accel_max=sim.base_accel_max)
    return arm, ctl, plant


def simulate(
    config: RunConfig,
    row: Row,
    *,
    progress: Callable[[float], None] | None = None,
) -> SimRun:
    """Spray ``row`` in simulation; ``progress(fraction)`` is called about once per second of
    simulated time."""
    arm, ctl, plant = build(config, row)
    return run_closed_loop(config, row, arm=arm, controller=ctl, plant=plant, progress=progress)


def run_closed_loop(
    config: RunConfig,
    row: Row,
    *,
    arm: Gen3Sprayer,
    controller: SprayController,
    plant: Plant,
    progress: Callable[[float], None] | None = None,
) -> SimRun:
    """The loop of :func:`simulate` on parts the caller built (e.g. a controller with another
    planner in place of the MPC, as the constant-speed baseline does)."""
    ctl = controller
    ref: LawnmowerReference = ctl.reference  # type: ignore[assignment]
    sim = config.sim
    dt = config.controller.control_dt
    faults = FaultSchedule(sim.faults)
    sensors = Sensors(sim.sensors, faults, rng=np.random.default_rng(sim.seed))
    horizon = ref.duration + config.controller.tail
    max_t = sim.max_duration or 3.0 * horizon + 30.0
    rec = Recorder(STEP_LAYOUT, capacity=int(1.3 * horizon / dt) + 64)
    latency_steps = round(sim.sensors.latency / dt)
    pending: deque[Command] = deque()
    events: list[tuple[float, str, str]] = []
    # stop requests as [request time, resume time or None], each fired once when reached
    stop_events = [
        [f.start, f.start + f.duration if f.duration > 0 else None]
        for f in sim.faults
        if f.kind == "stop"
    ]
    pushes = any(f.kind == "push" for f in sim.faults)  # else the plant is never pushed
    last_status = (ctl.status, ctl.reason)
    next_progress = 1.0
    zero = np.zeros(7)
    wall0 = time.perf_counter()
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
        if pushes:
            push = faults.active("push", t)
            plant.push(push.magnitude if push else 0.0)
        cmd = ctl.step(fb, now=t)
        pending.append(cmd)
        sent = pending.popleft() if len(pending) > latency_steps else None
        if sent is not None:
            plant.apply(sent.v_base, sent.qdot)
        else:
            plant.apply(0.0, zero)
        if (cmd.status, cmd.reason) != last_status:
            last_status = (cmd.status, cmd.reason)
            events.append((t, cmd.status.value, cmd.reason))
        rec.append(
            step_row(
                t,
                ctl,
                cmd,
                q=q.tolist(),
                p_base=p_base,
                v_base=v_base,
                p_base_meas=fb.p_base if fb is not None else math.nan,
            )
        )
        if ctl.done or t >= max_t:
            break
        plant.advance(dt)
        if progress is not None and t >= next_progress:
            next_progress += 1.0
            progress(min(ctl.tau / horizon, 1.0))
    wall = time.perf_counter() - wall0
    columns = rec.columns()
    fill_after_run(columns, arm=arm, reference=ref)
    if not ctl.done:
        log.warning(
            "run stopped at the time limit %.1f s (status %s: %s)",
            max_t,
            ctl.status.value,
            ctl.reason,
        )
    return SimRun(
        config=config,
        row=row,
        reference=ref,
        columns=columns,
        wall_time_s=wall,
        events=events,
        finished=ctl.done,
    )
