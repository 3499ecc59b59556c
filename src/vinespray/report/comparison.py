"""The comparison of :mod:`vinespray.experiments.compare` as files: Markdown, JSON, figures."""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.experiments.compare import (
    LABELS,
    MAIN,
    Comparison,
    SweepPoint,
    least_waste_at,
)
from vinespray.io_util import atomic_directory
from vinespray.report.figures import (
    dose_colorbar,
    dose_window,
    draw_dose,
    fit_height,
    pyplot,
    save_figure,
)

log = logging.getLogger(__name__)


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
        f"- Flow following the spray frame's speed: dose CV {vs.metrics['uniformity_cv']:.3f}; "
        "the same run with the valve always fully open: "
        f"{r['vinespray_constant_flow'].metrics['uniformity_cv']:.3f} (overdose "
        f"{_pct(r['vinespray_constant_flow'].metrics['overdose'])}, waste "
        f"{_pct(r['vinespray_constant_flow'].metrics['waste'])}).",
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


def dose_maps_figure(comp: Comparison, *, keys: Sequence[str] | None = None) -> Any:
    """The dose maps [mL/m^2] of ``keys`` (default: every method of the comparison), one panel
    each with the method's row time and spray metrics as its title, on one colour scale with
    the nominal dose marked. Short rows get two columns of panels, long ones one; a long row is
    stretched in height (the z label says by how much) so its foliage stays visible."""
    plt = pyplot()
    results = [comp.results[k] for k in (comp.results if keys is None else keys)]
    nominal = comp.nominal_dose_l_per_m2
    windows = [dose_window(r.deposit, nominal=nominal) for r in results]
    x0, x1 = min(w[0] for w in windows), max(w[1] for w in windows)
    z0, z1 = min(w[2] for w in windows), max(w[3] for w in windows)
    ncols = 2 if x1 - x0 <= 6.0 and len(results) > 1 else 1
    nrows = math.ceil(len(results) / ncols)
    panel_w = 5.6 if ncols == 2 else 12.0  # [in]
    natural_h = (panel_w - 0.6) * (z1 - z0) / (x1 - x0)  # [in] at equal scales
    panel_h = max(natural_h, 1.4)
    stretch = panel_h / natural_h
    fig = plt.figure(
        figsize=(ncols * panel_w + 1.8, nrows * (panel_h + 0.75) + 0.5), layout="constrained"
    )
    grid = fig.add_gridspec(nrows, ncols + 1, width_ratios=[1] * ncols + [0.022 * ncols])
    axes = np.empty((nrows, ncols), dtype=object)
    for i, j in np.ndindex(nrows, ncols):
        first = axes[0, 0] if i or j else None
        ax = fig.add_subplot(grid[i, j], sharex=first, sharey=first)
        ax.label_outer()
        axes[i, j] = ax
    image = None
    for ax, res in zip(axes.flat, results, strict=False):
        image = draw_dose(ax, res.deposit, comp.row, nominal=nominal)
        ax.set_aspect(stretch)
        m = res.metrics
        ax.set_title(
            f"{res.label}: {res.row_time_s:.0f} s, {m['liquid_l']:.2f} L\n"
            f"coverage {_pct(m['coverage'])}, waste {_pct(m['waste'])}, "
            f"overdose {_pct(m['overdose'])}",
            fontsize=9,
        )
    for ax in axes.flat[len(results) :]:
        ax.set_visible(False)
    axes[0, 0].set_xlim(x0, x1)
    axes[0, 0].set_ylim(z0, z1)
    z_label = "z [m]" if stretch < 1.01 else f"z [m] (stretched {stretch:.1f}x)"
    for ax in axes[:, 0]:
        ax.set_ylabel(z_label)
    for i, ax in enumerate(axes.flat):
        # the lowest visible panel of each column carries the x axis
        if i + ncols >= len(results) and i < len(results):
            ax.set_xlabel("x along the row [m]")
            ax.tick_params(labelbottom=True)
    dose_colorbar(fig, image, fig.add_subplot(grid[:, ncols]), nominal=nominal)
    fig.suptitle(
        f"Dose on the canopy plane, {comp.row.name or 'row'} ({comp.plant} plant; "
        "foliage band in white)",
        fontsize=10,
    )
    fit_height(fig, list(axes.flat), rows=nrows)
    return fig


def plot_dose_maps(comp: Comparison, path: Path, *, keys: Sequence[str] | None = None) -> Path:
    """Write :func:`dose_maps_figure` to ``path``."""
    return save_figure(dose_maps_figure(comp, keys=keys), path)


def write_comparison(comp: Comparison, out_dir: str | Path, *, sweep_points: Any = None) -> None:
    """Write ``comparison.md``, ``comparison.json`` and ``dose_maps.png`` (and, with
    ``sweep_points`` from :func:`sweep`, ``sweep.md``, ``sweep.json``, ``tradeoff.png``) into
    ``out_dir``, replacing it only once complete."""
    with atomic_directory(out_dir, kind="compare") as tmp:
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


def tradeoff_figure(points: Sequence[SweepPoint]) -> Any:
    """Waste and row time against coverage for every sweep point, one colour per method."""
    plt = pyplot()
    fig, (ax_w, ax_t) = plt.subplots(1, 2, figsize=(12, 4.5))
    markers = dict(zip(MAIN, "osD^", strict=True))
    for key in dict.fromkeys(p.key for p in points):
        pts = [p for p in points if p.key == key]
        cov = [100 * p.coverage for p in pts]
        kw = {"marker": markers.get(key, "o"), "ls": "none", "label": LABELS[key], "alpha": 0.8}
        ax_w.plot(cov, [100 * p.waste for p in pts], **kw)
        ax_t.plot(cov, [p.row_time_s for p in pts], **kw)
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for ax in (ax_w, ax_t):
        ax.axvline(99.0, color="k", lw=0.8, ls=":", label="99 % coverage")
        ax.set_xlabel("coverage [%]")
        ax.grid(alpha=0.3)
    ax_w.set_ylabel("waste [%]")
    ax_t.set_ylabel("row time [s]")
    ax_t.set_yscale("log")
    ax_t.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax_t.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax_t.yaxis.set_minor_formatter(NullFormatter())
    ax_w.legend(fontsize=8)
    fig.suptitle("spray width and edge offset sweep (kinematic plant)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_tradeoff(points: Sequence[SweepPoint], path: Path) -> Path:
    """Write :func:`tradeoff_figure` to ``path``."""
    return save_figure(tradeoff_figure(points), path)


def write_sweep(points: Sequence[SweepPoint], out_dir: Path) -> None:
    """``sweep.json``, ``sweep.md`` and ``tradeoff.png`` into the (temporary) ``out_dir``."""
    plot_tradeoff(points, out_dir / "tradeoff.png")
    data = {
        "points": [p.as_dict() for p in points],
        "least_waste_at_99_coverage": least_waste_at(points),
    }
    (out_dir / "sweep.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    (out_dir / "sweep.md").write_text(sweep_markdown(points), encoding="utf-8")
