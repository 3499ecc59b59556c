"""The whole run's settings in one frozen tree, loaded from one YAML file.

Every section is the settings dataclass of its layer; unknown keys are rejected and errors name
the dotted field, e.g. ``mpc.horizon = 0: must be >= 1``. ``vinespray config --print-defaults``
prints the defaults as YAML.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from vinespray.control.config import TaskSpaceConfig
from vinespray.controller.config import ControllerConfig
from vinespray.errors import ConfigError
from vinespray.mpc.config import MPCConfig
from vinespray.reference.config import ReferenceConfig
from vinespray.robot.config import RobotConfig
from vinespray.schema import from_mapping, to_mapping
from vinespray.sim.config import SimConfig
from vinespray.spray.deposition import DepositionConfig
from vinespray.spray.dose import DoseConfig, resolve_reference
from vinespray.spray.nozzle import NozzleConfig, footprint_radius, reference_for_nozzle

#: The run's default MPC: the paper's bounds, horizon and step, but weighted for coverage rather
#: than smoothness. Ten times the paper's tracking weight and a quarter of its arm acceleration
#: weights keep the spray frame within about 1 cm RMS of the reference (the paper's weights cut
#: the pattern's corners by about 4 cm RMS); the base weight stays, so the base still speeds up
#: in gaps and slows down in tall foliage. ``MPCConfig()`` keeps the paper's values.
COVERAGE_MPC = MPCConfig(w_track=8000.0, w_accel=(80.0, 2.0, 2.0), w_arm_offset=1.0)


def default_reference(nozzle: NozzleConfig | None = None) -> ReferenceConfig:
    """The run's default reference: every derived field auto (None), resolved from the nozzle,
    the dose and the limits when the RunConfig is built
    (:func:`vinespray.spray.dose.resolve_reference`)."""
    return ReferenceConfig()


def paper_reference(nozzle: NozzleConfig | None = None) -> ReferenceConfig:
    """The paper's plain lawnmower (no boundary pass, strokes at the segment ends), its stroke
    spacing derived from the nozzle's footprint and its height offset a quarter of the footprint
    radius."""
    noz = nozzle or NozzleConfig()
    width = reference_for_nozzle(noz).spray_width
    return ReferenceConfig(
        spray_width=width,
        height_offset=round(0.25 * footprint_radius(noz), 4),
        speed=0.3,
        timing="constant",
        end_offset=0.0,
        lead_out=0.0,
    )


@dataclass(frozen=True)
class RunConfig:
    """Settings of one run: robot, reference, MPC, task-space control, controller, simulation,
    nozzle and deposition.

    The defaults are chosen for coverage: the edge-covering reference of the default nozzle
    (:func:`default_reference`) and the tighter-tracking :data:`COVERAGE_MPC`. :func:`paper_config`
    is the paper's set-up.
    """

    robot: RobotConfig = field(default_factory=RobotConfig)
    reference: ReferenceConfig = field(default_factory=default_reference)
    mpc: MPCConfig = field(default_factory=lambda: COVERAGE_MPC)
    #: the paper's gains, but K_P,y = 5 /s: at 100 Hz the y loop can be stiffer than the paper's
    #: 0.9 /s (tuned for 10 Hz), which holds the spray frame on the canopy plane 4x closer
    tsc: TaskSpaceConfig = field(default_factory=lambda: TaskSpaceConfig(k_y=5.0))
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    nozzle: NozzleConfig = field(default_factory=NozzleConfig)
    deposition: DepositionConfig = field(default_factory=DepositionConfig)
    dose: DoseConfig = field(default_factory=DoseConfig)

    def __post_init__(self) -> None:
        # ``reference`` holds every field resolved; ``reference_settings`` what was given (None =
        # auto), which is what is printed and what ``replace`` derives from again
        settings = getattr(self.reference, "_settings", self.reference)
        resolved = resolve_reference(
            settings,
            nozzle=self.nozzle,
            dose=self.dose,
            mpc=self.mpc,
            base_accel_max=self.sim.base_accel_max,
            robot=self.robot,
        )
        object.__setattr__(resolved, "_settings", settings)
        object.__setattr__(self, "reference", resolved)
        robot_d = self.robot.sprayer.spray_distance
        if self.nozzle.spray_distance != robot_d:
            raise ConfigError(
                f"nozzle.spray_distance = {self.nozzle.spray_distance}: must equal "
                f"robot.sprayer.spray_distance = {robot_d} (the spray frame is that far from the "
                "nozzle)"
            )

        steps = self.controller.control_dt / self.sim.physics_dt
        if self.sim.plant == "physics" and abs(steps - round(steps)) > 1e-6:
            raise ConfigError(
                f"sim.physics_dt = {self.sim.physics_dt}: must divide the control period "
                f"{self.controller.control_dt:g} s (controller.control_rate = "
                f"{self.controller.control_rate:g} Hz) into whole physics steps"
            )

    @property
    def reference_settings(self) -> ReferenceConfig:
        """The reference as given (auto fields None), before :func:`resolve_reference`."""
        settings: ReferenceConfig = getattr(self.reference, "_settings", self.reference)
        return settings

    def replace(self, **sections: Any) -> RunConfig:
        """A copy with whole sections replaced (auto reference fields derived again)."""
        return dataclasses.replace(self, **sections)


def paper_config() -> RunConfig:
    """The paper's set-up: its plain lawnmower (:func:`paper_reference`), its MPC weights and
    gains (``MPCConfig()``, ``TaskSpaceConfig()``), MPC and task-space control both at 10 Hz with
    one Jacobian per MPC step, no position feedback between MPC steps."""
    return RunConfig(
        reference=paper_reference(),
        mpc=MPCConfig(),
        tsc=TaskSpaceConfig(),
        controller=ControllerConfig(control_rate=10.0, plan_feedback=0.0),
    )


PRESETS = {"default": RunConfig, "paper": paper_config}
#: how each preset derives its reference from the nozzle
_REFERENCE_FOR = {"default": default_reference, "paper": paper_reference}


def load_config(path: str | Path) -> RunConfig:
    """Read a YAML run configuration; missing sections and fields take their defaults.

    An optional top-level ``preset: paper`` starts from a named preset instead of the defaults.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{source}: cannot read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {' '.join(str(exc).split())}") from None
    try:
        return config_from_mapping(data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def config_from_mapping(data: Any) -> RunConfig:
    """Build a :class:`RunConfig` from parsed YAML (a mapping of sections, or nothing)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"expected a mapping of sections, got {type(data).__name__}")
    data = dict(data)
    preset = data.pop("preset", "default")
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ConfigError(f"preset = {preset!r}: expected one of {', '.join(PRESETS)}")
    base = to_mapping(PRESETS[preset]())
    for key, section in data.items():
        if isinstance(section, dict) and isinstance(base.get(key), dict):
            base[key] = _merge(base[key], section)
        else:
            base[key] = section
    if isinstance(data.get("nozzle"), dict):
        # the reference's defaults follow the configured nozzle, not the default one
        nozzle = from_mapping(NozzleConfig, base["nozzle"], path="nozzle")
        derived = to_mapping(_REFERENCE_FOR[preset](nozzle))
        given = data.get("reference")
        base["reference"] = _merge(derived, given) if isinstance(given, dict) else given or derived
    return from_mapping(RunConfig, base)


def _merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def config_to_yaml(config: RunConfig) -> str:
    """The configuration as YAML text that :func:`load_config` reads back."""
    data = to_mapping(config)
    data["reference"] = to_mapping(config.reference_settings)  # auto fields stay null
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
