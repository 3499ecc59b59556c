"""The one place that builds a run's parts from its settings and its row.

:func:`build_run` makes the robot model, the lawnmower reference, the task-space MPC, the
task-space QP controller and the :class:`~vinespray.controller.SprayController` that drives them,
and the robot's start state (at rest, the spray frame ``sim.lead_in`` before the row). The
simulator, the ROS nodes and the experiments all build through it; a plant for a simulated run
is built beside it by :func:`vinespray.sim.plants.build_plant` from the same start state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vinespray.config import RunConfig
from vinespray.control import TaskSpaceController
from vinespray.controller import SprayController
from vinespray.controller.protocols import Planner
from vinespray.controller.types import FloatArray
from vinespray.mpc import TaskSpaceMPC
from vinespray.reference import LawnmowerReference, lawnmower
from vinespray.robot import Gen3Sprayer
from vinespray.row.model import Row


@dataclass(frozen=True)
class StartState:
    """Where a run starts: the robot at rest in its preferred pose, the spray frame
    ``sim.lead_in`` before the row's first segment, at the pose's height."""

    q: FloatArray  # (7,) [rad] joint positions
    p_base: float  # [m] world x of the vehicle frame
    p_world_spray_xz: tuple[float, float]  # [m] the spray frame's world (x, z) there


@dataclass(frozen=True)
class RunParts:
    """Everything one run's controller is made of (a plant is built separately)."""

    config: RunConfig
    row: Row
    arm: Gen3Sprayer
    reference: LawnmowerReference
    tsc: TaskSpaceController
    controller: SprayController
    start: StartState


def start_state(config: RunConfig, row: Row, arm: Gen3Sprayer) -> StartState:
    """The :class:`StartState` of a run of ``row`` with ``config``."""
    q0 = np.array(arm.q_preferred, dtype=float)
    p_arm = arm.spray_position(q0)
    mount = arm.mount_offset
    x_start = row.start - config.sim.lead_in
    p_base0 = x_start - float(mount[0]) - float(p_arm[0])
    return StartState(q=q0, p_base=p_base0, p_world_spray_xz=(x_start, float(mount[2] + p_arm[2])))


def build_run(
    config: RunConfig,
    row: Row,
    *,
    deadline_clock: Callable[[], float] | None = None,
    planner: Callable[[RunConfig, LawnmowerReference], Planner] | None = None,
    reference: Callable[[RunConfig, Row, StartState], LawnmowerReference] | None = None,
) -> RunParts:
    """The parts of a run of ``row`` with ``config``.

    ``deadline_clock`` [s] is the clock on which an MPC solve must fit in one control period
    (see :class:`~vinespray.controller.SprayController`): the wall clock on a robot, the ROS
    clock on simulated time, None in a simulator whose time waits for the solver. ``planner``
    and ``reference`` replace the task-space MPC and the lawnmower reference (the baselines do);
    each is called with the parts it needs.
    """
    arm = Gen3Sprayer(config.robot)
    start = start_state(config, row, arm)
    if reference is None:
        ref = lawnmower(row, config=config.reference, start=start.p_world_spray_xz)
    else:
        ref = reference(config, row, start)
    mpc: Planner = TaskSpaceMPC(config.mpc) if planner is None else planner(config, ref)
    tsc = TaskSpaceController(arm, config=config.tsc)
    mount = arm.mount_offset
    ctl = SprayController(
        reference=ref,
        row=row,
        mpc=mpc,
        tsc=tsc,
        mount_offset=(float(mount[0]), float(mount[1]), float(mount[2])),
        canopy_y=config.robot.canopy_y,
        config=config.controller,
        deadline_clock=deadline_clock,
    )
    return RunParts(
        config=config, row=row, arm=arm, reference=ref, tsc=tsc, controller=ctl, start=start
    )
