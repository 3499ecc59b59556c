"""Settings of the two ROS nodes, read from their private parameters (``~row``, ``~config``, ...).

Plain frozen dataclasses (no ROS needed): :func:`vinespray.schema.from_mapping` builds them from
the node's private parameter dictionary, so an unknown or mistyped parameter is an error that
names it (``~lockstep_timeout = 'x': expected a number``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, Protocol, TypeVar

from vinespray.errors import ConfigError
from vinespray.ros_names import BASE_FRAME, JOINT_NAMES, ODOM_FRAME
from vinespray.schema import from_mapping, require

T = TypeVar("T")


def from_params(cls: type[T], params: Mapping[str, Any]) -> T:
    """Settings ``cls`` from a node's private parameters; errors name the parameter
    (``parameter ~plant = 'wheels': expected one of ...``). A yes/no setting also takes 1 and 0,
    as roslaunch's ``if=`` and its ``type="bool"`` do (``lockstep:=1`` gives the parameter the
    integer 1)."""
    flags = {f.name for f in dataclasses.fields(cls) if f.type in (bool, "bool")}  # type: ignore[arg-type]
    params = {
        k: bool(v) if k in flags and type(v) is int and v in (0, 1) else v
        for k, v in params.items()
    }
    try:
        return from_mapping(cls, params)
    except ConfigError as exc:
        message = str(exc)  # (a rule between parameters names them itself: ~a = 1 with ~b ...)
        raise ConfigError(f"parameter {'' if message.startswith('~') else '~'}{message}") from None


class Naming(Protocol):
    """How an error about settings names them: as a node's parameters (:class:`ParamNaming`) or
    as the launch arguments that set them (``vinespray-ros launch``)."""

    @property
    def where(self) -> str:
        """Appended to the settings as given: "" or " in sim.launch"."""
        ...

    def name(self, field: str) -> str:
        """The setting ``field`` itself: ``~lockstep``."""
        ...

    def given(self, field: str) -> str:
        """The setting ``field`` as it was given: ``~lockstep = False``."""
        ...

    def give(self, field: str, value: str) -> str:
        """The setting ``field`` set to ``value`` (as the user would write it): ``~lockstep:
        true``."""
        ...


@dataclass(frozen=True)
class ParamNaming:
    """Settings named as the private parameters of a node (``settings``: the node's settings)."""

    settings: object
    where: str = ""

    def name(self, field: str) -> str:
        return f"~{field}"

    def given(self, field: str) -> str:
        return f"~{field} = {getattr(self.settings, field)!r}"

    def give(self, field: str, value: str) -> str:
        return f"~{field}: {value}"


def require_lockstep_when_fastest(
    *, real_time_factor: float, lockstep: bool, naming: Naming
) -> None:
    """The simulated robot as fast as it can (``real_time_factor`` 0) needs ``lockstep``: without
    it the robot's clock runs ahead of a controller that cannot keep up (any busy machine), and
    the controller stops safely on feedback stamped in the future. Raises :class:`ConfigError`
    naming the two settings as ``naming`` does (the robot node's settings and, before roslaunch
    starts it, ``vinespray-ros launch``: the one place of this rule)."""
    if real_time_factor != 0 or lockstep:
        return
    n = naming
    raise ConfigError(
        f"{n.given('real_time_factor')} with {n.given('lockstep')}{n.where}: the simulated robot"
        " would run ahead of the controller's clock and the controller stop safely on feedback"
        f" stamped in the future (give {n.give('lockstep', 'true')} with"
        f" {n.give('real_time_factor', '0')}, or a {n.name('real_time_factor')} above 0 such as 1)"
    )


def _require_rate(name: str, value: float, *, allow_zero: bool, zero: str = "off") -> None:
    """``value`` finite and > 0, or 0 too when ``allow_zero`` (what 0 means: ``zero``)."""
    ok = math.isfinite(value) and (value > 0 or (allow_zero and value == 0))
    require(ok, name, value, f"must be >= 0 (0 = {zero})" if allow_zero else "must be > 0")


def _require_preset(preset: str) -> None:
    from vinespray.config import PRESETS

    require(preset in PRESETS, "preset", preset, f"expected one of {', '.join(PRESETS)}")


def _require_joints(joints: tuple[str, ...]) -> None:
    require(len(joints) == len(JOINT_NAMES), "joints", joints, f"expected {len(JOINT_NAMES)} names")
    require(len(set(joints)) == len(joints), "joints", joints, "names must be distinct")


@dataclass(frozen=True)
class ControllerNodeSettings:
    """Private parameters of ``vinespray-ros controller``."""

    row: str = ""  # row file (.yaml or .csv), required
    config: str = ""  # run configuration (YAML); empty: the preset's defaults
    preset: str = "default"  # settings to start from without ~config (vinespray.config.PRESETS)
    joints: tuple[str, ...] = JOINT_NAMES  # arm joints, in the velocity command's order
    odom_offset: float = 0.0  # [m] row x of the odometry frame's origin (row x = odom x + this)
    frame_id: str = ODOM_FRAME  # frame of the published paths and markers
    status_rate: float = 10.0  # [Hz] diagnostics rate (also published on every change)
    viz_rate: float = 2.0  # [Hz] MPC plan path rate (0 = off); reference and band are latched
    clock_timeout: float = 0.5  # [s] wall time without a ROS time update before extrapolating
    lockstep: bool = False  # wait for the robot's state stamped at each step's time (a lockstep
    # simulator: the clock and the state arrive on different topics in no fixed order)
    lockstep_timeout: float = 0.2  # [s] wall time to wait for it before stepping without it
    log_dir: str = ""  # write trajectory.csv, metrics.json, events.json here at the end
    bag: bool = False  # also write run.bag (ROS 1) and run.mcap (ROS 2, CDR) into log_dir
    exit_when_done: bool = False  # exit once the row is finished (0) or on a safe stop (3)
    stop_timeout: float = 2.0  # [s] with exit_when_done: a stop that clears by itself (stale
    # feedback, ...) ends the node if it has not resumed this long after it began

    def __post_init__(self) -> None:
        require(bool(self.row), "row", self.row, "a row file is required (~row)")
        _require_preset(self.preset)
        _require_joints(self.joints)
        require(math.isfinite(self.odom_offset), "odom_offset", self.odom_offset, "must be finite")
        _require_rate("status_rate", self.status_rate, allow_zero=False)
        _require_rate("viz_rate", self.viz_rate, allow_zero=True)
        _require_rate("clock_timeout", self.clock_timeout, allow_zero=False)
        _require_rate("lockstep_timeout", self.lockstep_timeout, allow_zero=False)
        _require_rate("stop_timeout", self.stop_timeout, allow_zero=False)
        require(not self.bag or bool(self.log_dir), "bag", self.bag, "needs ~log_dir")


@dataclass(frozen=True)
class SimNodeSettings:
    """Private parameters of ``vinespray-ros sim`` (the simulated robot)."""

    row: str = ""  # row file (required): the robot starts before it, as in `vinespray run`
    config: str = ""  # run configuration (YAML); empty: the preset's defaults
    preset: str = "default"  # (vinespray.config.PRESETS)
    plant: Literal["", "kinematic", "physics"] = ""  # empty: the configuration's sim.plant
    rate: float = 0.0  # [Hz] step and publish rate; 0: the configuration's control rate
    real_time_factor: float = 1.0  # sim seconds per wall second; 0: as fast as possible (lockstep)
    lockstep: bool = False  # wait for the controller's commands after each step (tests, batch)
    lockstep_timeout: float = 0.2  # [s] wall time to wait for them before stepping anyway
    wait_for_controller: float = 30.0  # [s] wall time to wait for a controller (lockstep only)
    command_timeout: float = 0.5  # [s] sim time: velocities older than this are dropped (zero)
    publish_clock: bool = True  # be the time source: publish /clock, stamp with sim time
    # (run the controller with /use_sim_time true); false: stamp with the current ROS time
    joints: tuple[str, ...] = JOINT_NAMES
    frame_id: str = ODOM_FRAME  # odometry frame
    child_frame_id: str = BASE_FRAME  # odometry child frame
    log: str = ""  # write the robot's own log (.npz) here on shutdown
    max_duration: float = 0.0  # [s] sim time after which the node stops (0 = never)

    def __post_init__(self) -> None:
        require(bool(self.row), "row", self.row, "a row file is required (~row)")
        _require_preset(self.preset)
        _require_joints(self.joints)
        _require_rate("rate", self.rate, allow_zero=True, zero="the control rate")
        _require_rate("real_time_factor", self.real_time_factor, allow_zero=True, zero="fastest")
        require_lockstep_when_fastest(
            real_time_factor=self.real_time_factor,
            lockstep=self.lockstep,
            naming=ParamNaming(self),
        )
        _require_rate("lockstep_timeout", self.lockstep_timeout, allow_zero=False)
        _require_rate(
            "wait_for_controller", self.wait_for_controller, allow_zero=True, zero="no wait"
        )
        _require_rate("command_timeout", self.command_timeout, allow_zero=False)
        _require_rate("max_duration", self.max_duration, allow_zero=True, zero="never")
