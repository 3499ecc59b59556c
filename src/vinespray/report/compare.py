"""vinespray beside the sprayers people use today, on one row and one deposition model.

:func:`compare` runs, on the same row, nozzle and deposition model:

1. ``vinespray``: the run's configuration (the edge-covering reference, the coverage MPC);
2. ``vinespray_paper``: the paper's set-up (:func:`vinespray.config.paper_config`: plain
   lawnmower, the paper's MPC weights, 10 Hz);
3. ``constant_speed_arm``: the same reference and arm on a base at the fastest constant speed at
   which the arm keeps up (:mod:`vinespray.spray.baselines`), simulated on the same plant with
   the same task-space controller, the MPC replaced by :class:`ConstantSpeedPlanner`;
4. ``boom``: a vertical boom over the row's whole height range, always on along the row, at the
   speed that gives the nominal dose with the nozzle spacing equal to the stroke spacing;
5. ``sensing_boom``: the same boom, each nozzle on only where there is foliage at its height.

The flow-modulated deposit of run 1 is evaluated too (``vinespray_modulated``). Every dose is
judged against one nominal dose, that of run 1's reference. :func:`write_comparison` writes
``comparison.md``, ``comparison.json`` and ``dose_maps.png``; :func:`sweep` varies the stroke
spacing (nozzle spacing) and the edge offsets for every method on the kinematic plant, and
:func:`write_sweep` writes ``sweep.json``, ``sweep.md`` and ``tradeoff.png``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.config import RunConfig, paper_config, paper_reference
from vinespray.controller import SprayController
from vinespray.io_util import atomic_directory
from vinespray.reference import LawnmowerReference, SprayPath
from vinespray.report.run_report import spray_deposit
from vinespray.row.model import Row
from vinespray.schema import from_mapping, require, to_mapping
from vinespray.sim.config import SimConfig
from vinespray.sim.loop import SimRun, build, run_closed_loop
from vinespray.spray import (
    Deposit,
    deposit,
    footprint_radius,
    nominal_dose,
    reference_for_nozzle,
    spray_metrics,
)
from vinespray.spray.baselines import (
    ArmRange,
    ConstantSpeedPlanner,
    boom_heights,
    boom_run,
    boom_speed,
    constant_speed_times,
    max_constant_speed,
    waiting_reference,
)

log = logging.getLogger(__name__)

LABELS = {
    "vinespray": "vinespray",
    "vinespray_modulated": "vinespray, flow modulation",
    "vinespray_paper": "vinespray, paper settings",
    "constant_speed_arm": "constant-speed arm",
    "boom": "conventional boom",
    "sensing_boom": "canopy-sensing boom",
}
MAIN = ("vinespray", "constant_speed_arm", "boom", "sensing_boom")  # the four dose maps

Progress = Callable[[str], None]


@dataclass(eq=False)
class MethodResult:
    """One method's run on the row: row time, liquid and the deposit's metrics."""

    key: str
    row_time_s: float  # [s] from rest at the start to rest past the row's end
    base_speed_mps: float  # [m/s] mean base speed over the run
    metrics: dict[str, float]  # vinespray.spray.SprayMetrics.as_dict()
    deposit: Deposit = field(repr=False)
    notes: str = ""

    @property
    def label(self) -> str:
        return LABELS[self.key]

    def as_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "row_time_s": self.row_time_s,
            "base_speed_mps": self.base_speed_mps,
            **self.metrics,
            "notes": self.notes,
        }


@dataclass(eq=False)
class Comparison:
    """The results of :func:`compare`, in :data:`LABELS` order."""

    row: Row
    config: RunConfig
    plant: str
    nominal_dose_l_per_m2: float
    results: dict[str, MethodResult]

    def as_dict(self) -> dict[str, Any]:
        return {
            "row": {
                "name": self.row.name,
                "length_m": self.row.length,
                "foliage_area_m2": self.row.foliage_area,
            },
            "plant": self.plant,
            "nominal_dose_l_per_m2": self.nominal_dose_l_per_m2,
            "nozzle": dataclasses.asdict(self.config.nozzle),
            "methods": {k: r.as_dict() for k, r in self.results.items()},
        }


# ------------------------------------------------------------------------------ the runs


def _with_plant(config: RunConfig, plant: str | None) -> RunConfig:
    if plant is None:
        return config
    require(plant in ("physics", "kinematic"), "plant", plant, "expected physics or kinematic")
    return config.replace(sim=from_mapping(SimConfig, {**to_mapping(config.sim), "plant": plant}))


def _arm_result(key: str, run: SimRun, nominal: float, notes: str = "") -> MethodResult:
    dep, metrics = spray_deposit(run)
    metrics["nominal_dose_l_per_m2"] = nominal
    c = run.columns
    t = c["t"]
    span = float(t[-1] - t[0])
    travel = float(c["p_base"][-1] - c["p_base"][0])
    return MethodResult(
        key=key,
        row_time_s=span,
        base_speed_mps=travel / span if span > 0 else 0.0,
        metrics=metrics,
        deposit=dep,
        notes=notes if run.finished else f"{notes} NOT finished".strip(),
    )


def simulate_constant_speed(config: RunConfig, row: Row) -> tuple[SimRun, float]:
    """The constant-speed arm on ``row``: same robot, plant and task-space controller as
    :func:`vinespray.sim.loop.simulate`, the reference path of ``config`` (the caller gives it a
    pattern the arm can follow at constant speed, e.g. :func:`constant_speed_config`), the base
    at the fastest constant speed at which the arm keeps up (:mod:`vinespray.spray.baselines`).
    Returns the run (the full closed-loop columns of :func:`vinespray.sim.loop.run_closed_loop`)
    and the base speed [m/s]."""
    arm, ctl0, plant = build(config, row)
    ref0, wait = waiting_reference(ctl0.reference, row)  # type: ignore[arg-type]
    mpc = config.mpc
    p_base0 = plant.state()[2]
    reach = ArmRange.from_mpc(mpc)
    accel = float(min(-mpc.u_min[0], mpc.u_max[0]))
    speed = max_constant_speed(
        ref0, wait=wait, p_base0=p_base0, arm=reach, accel=accel, v_max=mpc.x_max[3]
    )
    times = constant_speed_times(
        ref0, wait=wait, base_speed=speed, p_base0=p_base0, arm=reach, accel=accel
    )
    path = SprayPath(ref0.vertices, ref0.pump_on_edge, ref0.segment_of_edge)
    ref = LawnmowerReference(path, speed=ref0.speed, config=ref0.config, times=times)
    mount = arm.mount_offset
    ctl = SprayController(
        reference=ref,
        row=row,
        mpc=ConstantSpeedPlanner(mpc, base_speed=speed),
        tsc=ctl0.tsc,
        mount_offset=(float(mount[0]), float(mount[1]), float(mount[2])),
        canopy_y=config.robot.canopy_y,
        config=config.controller,
        deadline_clock=ctl0.deadline_clock,  # as build() set it from config.sim
    )
    run = run_closed_loop(config, row, arm=arm, controller=ctl, plant=plant)
    return run, speed


def _boom_result(
    key: str,
    row: Row,
    config: RunConfig,
    nominal: float,
    *,
    spacing: float,
    height_offset: float,
) -> MethodResult:
    nozzle = config.nozzle
    v_nominal = boom_speed(nozzle, nominal_dose=nominal, spacing=spacing)
    v = v_nominal
    notes = ""
    v_max = config.mpc.x_max[3]
    if v > v_max:
        notes = f"needs {v:.2f} m/s for the nominal dose, driven at the base's {v_max} m/s"
        v = v_max
    sensing = key == "sensing_boom"
    heights = boom_heights(row, spacing=spacing, height_offset=0.0 if sensing else height_offset)
    run = boom_run(
        row,
        heights=heights,
        speed=v,
        canopy_y=config.robot.canopy_y,
        sensing=sensing,
        lead=nozzle.pump_on_delay_s,
        height_offset=height_offset,
        accel=float(min(-config.mpc.u_min[0], config.mpc.u_max[0])),
        lead_in=config.sim.lead_in,
    )
    dep = deposit(
        run.t,
        run.p_world_spray,
        run.d_world_spray,
        run.pump_on,
        row=row,
        canopy_y=config.robot.canopy_y,
        nozzle=nozzle,
        config=dataclasses.replace(config.deposition, modulate_flow=False),
    )
    metrics = spray_metrics(dep, reference_speed=v_nominal, spray_width=spacing).as_dict()
    notes = (notes + f" {heights.size} nozzles {spacing * 100:.1f} cm apart").strip()
    return MethodResult(
        key=key,
        row_time_s=run.duration,
        base_speed_mps=(row.end - row.start + config.sim.lead_in) / run.duration,
        metrics=metrics,
        deposit=dep,
        notes=notes,
    )


def constant_speed_config(config: RunConfig, *, height_offset: float | None = None) -> RunConfig:
    """``config`` with the paper's plain lawnmower (:func:`vinespray.config.paper_reference`,
    ``height_offset`` [m] if given) at ``config``'s stroke spacing, the pattern a constant-speed
    arm can follow (a pass around a segment is longer than the arm's range), and flow modulation
    on (the spray frame slows down to the base's pace in small vines)."""
    plain = paper_reference(config.nozzle)
    ref = dataclasses.replace(
        plain,
        spray_width=config.reference.spray_width,
        speed=config.reference.speed,
        height_offset=plain.height_offset if height_offset is None else height_offset,
    )
    return config.replace(
        reference=ref, deposition=dataclasses.replace(config.deposition, modulate_flow=True)
    )


def _paper_for(config: RunConfig) -> RunConfig:
    """The paper's set-up on this run's robot, nozzle, deposition and plant."""
    return paper_config().replace(
        robot=config.robot, nozzle=config.nozzle, deposition=config.deposition, sim=config.sim
    )


def compare(
    row: Row,
    config: RunConfig | None = None,
    *,
    plant: str | None = None,
    progress: Progress | None = None,
) -> Comparison:
    """Run every method of the module docstring on ``row`` (``plant`` overrides
    ``config.sim.plant``); ``progress(label)`` is called before each run."""
    cfg = _with_plant(config or RunConfig(), plant)
    ref = cfg.reference
    nominal = nominal_dose(cfg.nozzle, reference_speed=ref.speed, spray_width=ref.spray_width)
    say = progress or (lambda _label: None)
    from vinespray.sim.loop import simulate

    results: dict[str, MethodResult] = {}
    say(LABELS["vinespray"])
    run = simulate(cfg, row)
    results["vinespray"] = _arm_result("vinespray", run, nominal)
    modulated = dataclasses.replace(
        run, config=cfg.replace(deposition=dataclasses.replace(cfg.deposition, modulate_flow=True))
    )
    results["vinespray_modulated"] = _arm_result(
        "vinespray_modulated", modulated, nominal, "the same run, flow scaled with speed"
    )
    say(LABELS["vinespray_paper"])
    paper = _paper_for(cfg)
    results["vinespray_paper"] = _arm_result(
        "vinespray_paper", simulate(paper, row), nominal, "plain lawnmower, paper MPC, 10 Hz"
    )
    say(LABELS["constant_speed_arm"])
    arm_run, speed = simulate_constant_speed(constant_speed_config(cfg), row)
    results["constant_speed_arm"] = _arm_result(
        "constant_speed_arm",
        arm_run,
        nominal,
        f"plain lawnmower, base at {speed:.3f} m/s, flow modulated",
    )
    for key in ("boom", "sensing_boom"):
        say(LABELS[key])
        results[key] = _boom_result(
            key, row, cfg, nominal, spacing=ref.spray_width, height_offset=0.0
        )
    order = ("vinespray", "vinespray_modulated", "vinespray_paper", *MAIN[1:])
    return Comparison(
        row=row,
        config=cfg,
        plant=cfg.sim.plant,
        nominal_dose_l_per_m2=nominal,
        results={k: results[k] for k in order},
    )


# --------------------------------------------------------------------------- the outputs


def _pct(value: float) -> str:
    return f"{100.0 * value:.1f} %"


def comparison_markdown(comp: Comparison) -> str:
    """The comparison table (and what it shows) as Markdown."""
    r = comp.results
    lines = [
        f"# vinespray beside today's sprayers: {comp.row.name or 'row'}",
        "",
        f"Row: {comp.row.length:.2f} m, {comp.row.foliage_area:.2f} m² of foliage; plant: "
        f"{comp.plant}; nominal dose {1e3 * comp.nominal_dose_l_per_m2:.0f} mL/m² "
        f"({comp.config.nozzle.spray_angle_deg:g}° {comp.config.nozzle.profile} nozzle, "
        f"{comp.config.nozzle.flow_l_per_min:g} L/min, stroke and nozzle spacing "
        f"{100 * comp.config.reference.spray_width:.1f} cm).",
        "",
        "| method | row time [s] | liquid [L] | coverage | waste | overdose | dose CV | notes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for res in r.values():
        m = res.metrics
        lines.append(
            f"| {res.label} | {res.row_time_s:.1f} | {m['liquid_l']:.3f} | "
            f"{_pct(m['coverage'])} | {_pct(m['waste'])} | {_pct(m['overdose'])} | "
            f"{m['uniformity_cv']:.3f} | {res.notes} |"
        )
    vs, arm = r["vinespray"], r["constant_speed_arm"]
    booms = [r["boom"], r["sensing_boom"]]
    fastest = min(booms, key=lambda b: b.row_time_s)
    lines += [
        "",
        f"- Row time: vinespray takes {vs.row_time_s / arm.row_time_s:.2f}x the constant-speed "
        f"arm's time; the booms are faster ({fastest.label}: "
        f"{fastest.row_time_s / vs.row_time_s:.2f}x vinespray's time): they cover the whole "
        "height at once.",
        f"- Liquid and waste: vinespray sprays {vs.metrics['liquid_l']:.2f} L "
        f"({_pct(vs.metrics['waste'])} waste), the conventional boom "
        f"{r['boom'].metrics['liquid_l']:.2f} L ({_pct(r['boom'].metrics['waste'])}), the "
        f"canopy-sensing boom {r['sensing_boom'].metrics['liquid_l']:.2f} L "
        f"({_pct(r['sensing_boom'].metrics['waste'])}).",
        f"- Flow modulation changes the dose CV from {vs.metrics['uniformity_cv']:.3f} to "
        f"{r['vinespray_modulated'].metrics['uniformity_cv']:.3f} (coverage "
        f"{_pct(r['vinespray_modulated'].metrics['coverage'])}, waste "
        f"{_pct(r['vinespray_modulated'].metrics['waste'])}).",
        "",
        "Coverage: share of the foliage with at least half the nominal dose; waste: share of the "
        "liquid that misses the foliage; overdose: share of the foliage above twice the nominal "
        "dose; dose CV: coefficient of variation over the foliage. Row time: from rest at the "
        "start to rest past the row's end.",
        "",
        "![dose maps](dose_maps.png)",
        "",
    ]
    return "\n".join(lines)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_dose_maps(comp: Comparison, path: Path, *, keys: Sequence[str] = MAIN) -> Path:
    """The dose maps of ``keys`` (relative to the nominal dose), one above the other."""
    plt = _plt()
    deps = [comp.results[k] for k in keys]
    fig, axes = plt.subplots(len(deps), 1, figsize=(12, 2.2 * len(deps) + 0.6), squeeze=False)
    xs = np.linspace(comp.row.start - 0.5, comp.row.end + 0.5, 2000)
    lower, upper = comp.row.band(xs)
    image = None
    for ax, res in zip(axes[:, 0], deps, strict=True):
        dep = res.deposit
        image = ax.imshow(
            dep.dose / comp.nominal_dose_l_per_m2,
            origin="lower",
            extent=dep.grid.extent,
            vmin=0.0,
            vmax=2.5,
            cmap="viridis",
            aspect="equal",
        )
        ax.plot(xs, lower, "r-", lw=0.8)
        ax.plot(xs, upper, "r-", lw=0.8)
        m = res.metrics
        ax.set_title(
            f"{res.label}: {res.row_time_s:.0f} s, {m['liquid_l']:.2f} L, coverage "
            f"{_pct(m['coverage'])}, waste {_pct(m['waste'])}, overdose {_pct(m['overdose'])}",
            fontsize=9,
        )
        ax.set_ylabel("z [m]")
    axes[-1, 0].set_xlabel("x along the row [m]")
    fig.colorbar(image, ax=axes[:, 0], label="dose / nominal dose", shrink=0.8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_comparison(comp: Comparison, out_dir: str | Path, *, sweep_points: Any = None) -> None:
    """Write ``comparison.md``, ``comparison.json`` and ``dose_maps.png`` (and, with
    ``sweep_points`` from :func:`sweep`, ``sweep.md``, ``sweep.json``, ``tradeoff.png``) into
    ``out_dir``, replacing it only once complete."""
    with atomic_directory(out_dir) as tmp:
        plot_dose_maps(comp, tmp / "dose_maps.png")
        text = comparison_markdown(comp)
        data = comp.as_dict()
        if sweep_points is not None:
            write_sweep(sweep_points, tmp)
            text += "\n" + sweep_markdown(sweep_points)
            data["sweep"] = [p.as_dict() for p in sweep_points]
        (tmp / "comparison.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        (tmp / "comparison.md").write_text(text, encoding="utf-8")
    log.info("wrote %s", out_dir)


# ------------------------------------------------------------------------------- the sweep

WIDTH_SCALES = (0.8, 1.0, 1.25, 1.5)
"""Stroke (nozzle) spacing as multiples of the footprint-derived spray width."""
OFFSET_SCALES = (0.7, 0.85, 1.0, 1.15)
"""Edge offsets as multiples of the footprint-derived ones for vinespray; the constant-speed
arm's plain lawnmower turns ``(scale - 0.7) R`` inside the boundaries and the booms' nozzles
span (sensing: switch on) ``(scale - 1) R`` inside them (R the footprint radius)."""


@dataclass(frozen=True)
class SweepPoint:
    """One method at one spray width and offset."""

    key: str
    width_scale: float
    offset_scale: float
    spray_width: float  # [m]
    row_time_s: float  # [s]
    coverage: float
    waste: float
    overdose: float
    liquid_l: float  # [L]

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def sweep(
    row: Row,
    config: RunConfig | None = None,
    *,
    width_scales: Sequence[float] = WIDTH_SCALES,
    offset_scales: Sequence[float] = OFFSET_SCALES,
    keys: Sequence[str] = MAIN,
    progress: Progress | None = None,
) -> list[SweepPoint]:
    """Coverage, waste and row time of each method in ``keys`` over the grid of spray width and
    offset scales, on the kinematic plant (it takes minutes on a 15 m row). Each point is
    judged against its own nominal dose (its own spray width)."""
    base = (config or RunConfig()).replace(sim=SimConfig(plant="kinematic"))
    from vinespray.sim.loop import simulate

    nozzle = base.nozzle
    radius = footprint_radius(nozzle)
    say = progress or (lambda _label: None)
    points: list[SweepPoint] = []
    for ws, osc in itertools.product(width_scales, offset_scales):
        derived = reference_for_nozzle(nozzle, speed=base.reference.speed, offset_scale=osc)
        ref = dataclasses.replace(derived, spray_width=round(ws * derived.spray_width, 4))
        cfg = base.replace(reference=ref)
        nominal = nominal_dose(nozzle, reference_speed=ref.speed, spray_width=ref.spray_width)
        for key in keys:
            say(f"{LABELS[key]} width x{ws:g} offsets x{osc:g}")
            if key == "vinespray":
                res = _arm_result(key, simulate(cfg, row), nominal)
            elif key == "constant_speed_arm":
                plain = constant_speed_config(cfg, height_offset=(osc - 0.7) * radius)
                res = _arm_result(key, simulate_constant_speed(plain, row)[0], nominal)
            else:
                res = _boom_result(
                    key,
                    row,
                    cfg,
                    nominal,
                    spacing=ref.spray_width,
                    height_offset=(osc - 1.0) * radius,
                )
            m = res.metrics
            points.append(
                SweepPoint(
                    key=key,
                    width_scale=float(ws),
                    offset_scale=float(osc),
                    spray_width=ref.spray_width,
                    row_time_s=res.row_time_s,
                    coverage=m["coverage"],
                    waste=m["waste"],
                    overdose=m["overdose"],
                    liquid_l=m["liquid_l"],
                )
            )
    return points


def least_waste_at(points: Sequence[SweepPoint], *, coverage: float = 0.99) -> dict[str, Any]:
    """Per method, the sweep point with the least waste among those covering at least
    ``coverage`` (None when none does)."""
    out: dict[str, Any] = {}
    for key in dict.fromkeys(p.key for p in points):
        ok = [p for p in points if p.key == key and p.coverage >= coverage]
        out[key] = min(ok, key=lambda p: p.waste).as_dict() if ok else None
    return out


def sweep_markdown(points: Sequence[SweepPoint], *, coverage: float = 0.99) -> str:
    """The least waste of each method at ``coverage`` or more, as Markdown."""
    best = least_waste_at(points, coverage=coverage)
    lines = [
        f"## Trade-off sweep (kinematic plant): least waste at >= {100 * coverage:.0f} % coverage",
        "",
        "| method | waste | coverage | row time [s] | liquid [L] | width x | offsets x |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, p in best.items():
        if p is None:
            lines.append(f"| {LABELS[key]} | none reaches it | | | | | |")
        else:
            lines.append(
                f"| {LABELS[key]} | {_pct(p['waste'])} | {_pct(p['coverage'])} | "
                f"{p['row_time_s']:.1f} | {p['liquid_l']:.3f} | {p['width_scale']:g} | "
                f"{p['offset_scale']:g} |"
            )
    lines += ["", "![trade-off](tradeoff.png)", ""]
    return "\n".join(lines)


def plot_tradeoff(points: Sequence[SweepPoint], path: Path) -> Path:
    """Waste and row time against coverage for every sweep point, one colour per method."""
    plt = _plt()
    fig, (ax_w, ax_t) = plt.subplots(1, 2, figsize=(12, 4.5))
    markers = dict(zip(MAIN, "osD^", strict=True))
    for key in dict.fromkeys(p.key for p in points):
        pts = [p for p in points if p.key == key]
        cov = [100 * p.coverage for p in pts]
        kw = {"marker": markers.get(key, "o"), "ls": "none", "label": LABELS[key], "alpha": 0.8}
        ax_w.plot(cov, [100 * p.waste for p in pts], **kw)
        ax_t.plot(cov, [p.row_time_s for p in pts], **kw)
    for ax in (ax_w, ax_t):
        ax.axvline(99.0, color="k", lw=0.6, ls=":")
        ax.set_xlabel("coverage [%]")
        ax.grid(alpha=0.3)
    ax_w.set_ylabel("waste [%]")
    ax_t.set_ylabel("row time [s]")
    ax_t.set_yscale("log")
    ax_w.legend(fontsize=8)
    fig.suptitle("spray width and edge offset sweep (kinematic plant)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_sweep(points: Sequence[SweepPoint], out_dir: Path) -> None:
    """``sweep.json``, ``sweep.md`` and ``tradeoff.png`` into the (temporary) ``out_dir``."""
    plot_tradeoff(points, out_dir / "tradeoff.png")
    data = {
        "points": [p.as_dict() for p in points],
        "least_waste_at_99_coverage": least_waste_at(points),
    }
    (out_dir / "sweep.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    (out_dir / "sweep.md").write_text(sweep_markdown(points), encoding="utf-8")
