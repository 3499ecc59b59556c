"""The run's figures as PNG files, the paper's set (Figs. 10, 11, 12, 17), solve times and the
spray dose, and the dose-map drawing the comparison shares. Every figure of the package is set
up (:func:`pyplot`, the Agg backend) and saved (:func:`save_figure`, atomically) through this
module.

Long rows are drawn in stacked panels of at most :data:`PANEL_WIDTH` metres (:func:`_panels`) so
a 50 m row stays as readable as a 3 m one, and plots over time in panels of at most
:data:`TIME_PANEL` seconds. Lines that are compared are drawn so both stay
visible: the measured path as a wide light line underneath, the reference (or plan) as a thin
dark line on top. Each ``*_figure`` function returns the matplotlib Figure (the tests inspect
it); each ``plot_*`` writes it as PNG.
"""

from __future__ import annotations

import itertools
import logging
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.controller.types import FloatArray
from vinespray.evaluation import BoolArray, tracking_mask
from vinespray.io_util import atomic_write
from vinespray.row.model import Row
from vinespray.runlog import RunLog

REF_COLOR = "black"  # the reference or plan: thin, on top of the measured path
UPPER_COLOR = "tab:blue"
LOWER_COLOR = "tab:red"
MEAS_COLOR = "tab:orange"  # the measured path: wide and light, under the reference
MEAS_ALPHA = 0.55
BASE_COLOR = "tab:green"
ARM_COLOR = "tab:purple"
GAP_COLOR = "tab:olive"
MPC_COLOR = "tab:blue"
TSC_COLOR = "tab:orange"
DOSE_CMAP = "viridis"
DOSE_VMAX = 2.5  # [x nominal] top of the dose colour scale
PANEL_WIDTH = 8.0  # [m] widest stretch of row in one panel
TIME_PANEL = 160.0  # [s] longest stretch of time in one panel
DPI = 110

# z-orders: the measured line under the reference, both above the foliage boundaries
Z_BAND, Z_MEAS, Z_REF = 2, 3, 4

log = logging.getLogger(__name__)


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: float = DPI) -> Path:
    """Write ``fig`` to ``path`` as PNG (atomically) at ``dpi`` [pixels per inch], cropped to
    its content, and close it (also when the save fails). Every PNG the project draws is
    written here."""
    try:
        with atomic_write(path, mode="wb") as fh:
            fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.05)
    finally:
        pyplot().close(fig)
    return Path(path)


def fit_height(fig: Any, axes: Sequence[Any], *, rows: int, rounds: int = 4) -> None:
    """Resize ``fig``'s height so its fixed-aspect ``axes`` (``rows`` of them stacked, all
    alike) fill the cells the layout gives them: no empty bands between the panels (too tall)
    or beside them (too short). The layout is redone (without rendering) up to ``rounds``
    times; each step goes 80 % of the way, since a colour bar's width follows the height."""
    for _ in range(rounds):
        fig.draw_without_rendering()
        width, height = fig.get_size_inches()
        cell, box = axes[0].get_position(original=True), axes[0].get_position()
        aspect = (box.height * height) / max(box.width * width, 1e-9)  # box height / width
        delta = cell.width * width * aspect - cell.height * height  # [in] per row
        log.debug("fit_height: %.3f in per row", delta)
        if abs(delta) < 0.05:
            return
        fig.set_size_inches(width, max(1.0, height + 0.8 * rows * delta))


def _band_lines(ax: Any, row: Row, *, on_image: bool = False) -> None:
    """The foliage band of ``row``: blue upper and red lower boundary; on a dose image white
    lines with a black outline, which stand out on every colour of the map."""
    style: dict[str, Any] = {"lw": 1.5, "zorder": Z_BAND}
    if on_image:
        from matplotlib import patheffects

        style = {
            "lw": 1.2,
            "color": "white",
            "zorder": Z_BAND,
            "path_effects": [patheffects.withStroke(linewidth=2.6, foreground="black")],
        }
    for i, seg in enumerate(row.segments):
        first = i == 0
        ax.plot(
            seg.x,
            seg.upper,
            **({"color": UPPER_COLOR} | style),
            label="upper boundary" if first and not on_image else None,
        )
        ax.plot(
            seg.x,
            seg.lower,
            **({"color": LOWER_COLOR} | style),
            ls="--" if on_image else "-",
            label="lower boundary" if first and not on_image else None,
        )


def spray_angles(d_world_spray: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pitch and yaw [rad] of spray directions (K, 3): pitch = elevation above the horizontal,
    yaw = turn of the direction from +y (toward the canopy) toward +x (along the row)."""
    d = d_world_spray
    pitch = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    yaw = np.arctan2(d[:, 0], d[:, 1])
    return pitch, yaw


def _panels(x_min: float, x_max: float, *, width: float = PANEL_WIDTH) -> list[tuple[float, float]]:
    """Split [x_min, x_max] into equal panels no wider than ``width`` [m] (long rows)."""
    n = max(1, int(np.ceil((x_max - x_min) / width)))
    edges = np.linspace(x_min, x_max, n + 1)
    return [(float(a), float(b)) for a, b in itertools.pairwise(edges)]


def _masked(values: FloatArray, keep: BoolArray) -> FloatArray:
    """``values`` (K, ...) with NaN where ``keep`` (K,) is false, so a line breaks there instead
    of joining the samples on either side with a straight stroke."""
    out = np.array(values, dtype=float)
    out[~keep] = np.nan
    return out


def _legend_below(fig: Any, axes: Sequence[Any], *, ncol: int = 4) -> None:
    """One legend for the figure, below its panels (never over the data or the title)."""
    handles: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="outside lower center",
        ncol=min(ncol, len(handles)),
        fontsize=8,
        frameon=False,
    )


def tracking_figure(run: RunLog, *, against: str) -> Any:
    """Spray path in the row plane against the reference (Fig. 10) or against p_S* (Fig. 11).

    The measured path is the wide light line, the reference (solid where the pump is on, dotted
    where it is off) or the plan the thin line on top. Only the samples tracking is judged on
    are drawn (:func:`vinespray.evaluation.tracking_mask`). Long rows are drawn in stacked
    panels of at most :data:`PANEL_WIDTH` each.

    The short vertical pieces of the reference at a segment's ends are its boundary pass
    reaching the corners (``corner_offset`` inside the ends, beyond the ``boundary_offset``
    band, :mod:`vinespray.reference.pattern`): the reference goes there; the spray frame cuts
    those corners by a few centimetres."""
    plt = pyplot()
    c = run.columns
    mask = tracking_mask(run)
    p = _masked(c["p_spray_meas"], mask)
    if against == "reference":
        title = "Spray frame vs the lawnmower reference (cf. paper Fig. 10)"
        pump = c["ref_pump"] > 0
        targets = [
            (_masked(c["y_ref"], mask & pump), r"reference $p_S^{Ref}$, pump on", "-"),
            (_masked(c["y_ref"], mask & ~pump), "reference, pump off", ":"),
        ]
    else:
        title = "Spray frame vs the MPC's optimal trajectory (cf. paper Fig. 11)"
        targets = [(_masked(c["p_star"], mask), r"MPC plan $p_S^*$", "-")]
    row = run.row
    x_lo = min(float(np.nanmin(p[:, 0], initial=row.start)), row.start) - 0.1
    x_hi = max(float(np.nanmax(p[:, 0], initial=row.end)), row.end) + 0.1
    z_lo = max(0.0, min(row.z_min, float(np.nanmin(p[:, 2], initial=row.z_min))) - 0.1)
    z_hi = max(row.z_max, float(np.nanmax(p[:, 2], initial=row.z_max))) + 0.1
    panels = _panels(x_lo, x_hi)
    span = max(b - a for a, b in panels)
    width = min(13.0, 1.0 + 2.4 * span)
    fig, axes = plt.subplots(
        len(panels),
        1,
        figsize=(width, 0.7 + len(panels) * (0.5 + (width - 1.0) / span * (z_hi - z_lo))),
        squeeze=False,
        layout="constrained",
    )
    for ax, (a, _) in zip(axes[:, 0], panels, strict=True):
        _band_lines(ax, row)
        ax.plot(
            p[:, 0], p[:, 2], color=MEAS_COLOR, lw=3.5, alpha=MEAS_ALPHA, zorder=Z_MEAS,
            solid_capstyle="butt", label=r"measured $p_S$",
        )  # fmt: skip
        for target, label, ls in targets:
            ax.plot(
                target[:, 0], target[:, 1], color=REF_COLOR, lw=0.8, ls=ls, zorder=Z_REF,
                solid_capstyle="butt", label=label,
            )  # fmt: skip
        ax.set_xlim(a, a + span)
        ax.set_ylim(z_lo, z_hi)
        ax.set_aspect("equal", adjustable="box")
        ax.set_ylabel("z [m]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("x along the row [m]")
    fig.suptitle(title)
    _legend_below(fig, [axes[0, 0]], ncol=5)
    fit_height(fig, list(axes[:, 0]), rows=len(panels))
    return fig


def plot_tracking(run: RunLog, path: Path, *, against: str) -> Path:
    """Write :func:`tracking_figure` to ``path``."""
    return save_figure(tracking_figure(run, against=against), path)


def _shade_gaps(ax: Any, t: FloatArray, gap: BoolArray, *, label: str | None = None) -> None:
    ax.fill_between(
        t, 0, 1, where=gap, transform=ax.get_xaxis_transform(), color=GAP_COLOR, alpha=0.15,
        lw=0, label=label,
    )  # fmt: skip


def _time_windows(t: FloatArray) -> list[tuple[float, float]]:
    """Equal time windows no longer than :data:`TIME_PANEL` [s] over the run (long rows)."""
    if t.size == 0:
        return [(0.0, 1.0)]
    return _panels(float(t[0]), float(t[-1]), width=TIME_PANEL)


def x_components_figure(run: RunLog) -> Any:
    """x components of the spray frame, the arm and the base, and the base speed over time, in
    three panels (cf. paper Fig. 12): p_Sx with its reference and p_Bx; the arm's share
    p_Ax = p_Sx - p_Bx (measured) with the MPC's plan; the base speed and its command. A long
    run is drawn in blocks of these three panels, each at most :data:`TIME_PANEL` long."""
    plt = pyplot()
    c = run.columns
    t = c["t"]
    p_sx = c["p_spray_meas"][:, 0]
    p_bx = c["p_base_meas"]
    gap = np.isnan(run.row.band(p_sx)[0]) & np.isfinite(p_sx)
    windows = _time_windows(t)
    ratios = [2.0, 1.1, 1.1]
    fig, axes = plt.subplots(
        3 * len(windows),
        1,
        figsize=(13, 0.8 + 5.0 * len(windows)),
        height_ratios=ratios * len(windows),
        layout="constrained",
        squeeze=False,
    )
    for k, (a, b) in enumerate(windows):
        ax_p, ax_a, ax_v = axes[3 * k : 3 * k + 3, 0]
        inside = (t >= a - 1.0) & (t <= b + 1.0)
        ti = t[inside]
        ax_p.plot(ti, p_sx[inside], color=MEAS_COLOR, lw=3.5, alpha=MEAS_ALPHA, zorder=Z_MEAS,
                  label=r"measured $p_{S,x}$")  # fmt: skip
        ax_p.plot(ti, c["y_ref"][inside, 0], color=REF_COLOR, lw=0.8, zorder=Z_REF,
                  label=r"reference $p_{S,x}$")  # fmt: skip
        ax_p.plot(ti, p_bx[inside], color=BASE_COLOR, lw=1.2, label=r"base $p_{B,x}$")
        ax_p.set_ylabel("x [m]")
        ax_a.plot(ti, (p_sx - p_bx)[inside], color=ARM_COLOR, lw=2.4, alpha=0.5,
                  label=r"arm $p_{A,x}$")  # fmt: skip
        ax_a.plot(ti, c["p_arm_x_plan"][inside], color=ARM_COLOR, lw=0.9, ls="--",
                  label="arm, MPC plan")  # fmt: skip
        ax_a.set_ylabel(r"$p_{A,x}$ [m]")
        ax_v.plot(ti, run.best("v_base")[inside], color=BASE_COLOR, lw=1.2, label="base speed")
        ax_v.plot(ti, c["v_base_cmd"][inside], color="0.2", lw=0.7, ls="--", label="commanded")
        ax_v.set_ylabel(r"$v_{B,x}$ [m/s]")
        ax_v.set_xlabel("t [s]")
        for ax in (ax_p, ax_a, ax_v):
            _shade_gaps(ax, ti, gap[inside], label="spray frame over a gap" if ax is ax_p else None)
            ax.set_xlim(a, b)
            ax.grid(alpha=0.3)
            if ax is not ax_p:
                ax.axhline(0.0, color="0.3", lw=0.6)
            if ax is not ax_v:
                ax.tick_params(labelbottom=False)
            if k == 0:
                ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8)
    fig.suptitle("x components of the spray frame, arm and base (cf. paper Fig. 12)")
    return fig


def plot_x_components(run: RunLog, path: Path) -> Path:
    """Write :func:`x_components_figure` to ``path``."""
    return save_figure(x_components_figure(run), path)


def orientation_figure(run: RunLog) -> Any:
    """Roll, pitch and yaw of the spray frame over time (cf. paper Fig. 17); a long run in
    stacked panels of at most :data:`TIME_PANEL` each."""
    plt = pyplot()
    c = run.columns
    t = c["t"]
    pitch, yaw = spray_angles(run.best("d_spray"))
    windows = _time_windows(t)
    fig, axes = plt.subplots(
        len(windows), 1, figsize=(13, 0.6 + 2.6 * len(windows)), squeeze=False, sharey=True,
        layout="constrained",
    )  # fmt: skip
    for ax, (a, b) in zip(axes[:, 0], windows, strict=True):
        inside = (t >= a - 1.0) & (t <= b + 1.0)
        for angle, label in (
            (pitch, r"pitch $\theta_T$"),
            (yaw, r"yaw $\psi_T$"),
            (c["roll_meas"], r"roll $\phi_T$"),
        ):
            ax.plot(t[inside], np.degrees(angle[inside]), lw=1.0, label=label)
        ax.set_xlim(a, b)
        ax.set_ylabel("[deg]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.005, 1.0))
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Spray frame orientation (cf. paper Fig. 17)")
    return fig


def plot_orientation(run: RunLog, path: Path) -> Path:
    """Write :func:`orientation_figure` to ``path``."""
    return save_figure(orientation_figure(run), path)


def _positive(values: FloatArray) -> FloatArray:
    return values[np.isfinite(values) & (values > 0)]


def solve_times_figure(run: RunLog) -> Any:
    """MPC and task-space solve times: over time (log scale), and one histogram each (log time
    axis shared, each with its own count axis, so the MPC's fewer solves stay visible), with
    the median and the 99th percentile marked."""
    plt = pyplot()
    c = run.columns
    solved = c["mpc_solved"] > 0
    series = (
        ("MPC", _positive(c["mpc_ms"][solved]), c["t"][solved], MPC_COLOR),
        ("task-space QP", _positive(c["tsc_ms"]), c["t"], TSC_COLOR),
    )
    fig = plt.figure(figsize=(13, 3.6), layout="constrained")
    ax_t = fig.add_subplot(1, 3, 1)
    ax_h = [fig.add_subplot(1, 3, 2)]
    ax_h.append(fig.add_subplot(1, 3, 3, sharex=ax_h[0]))
    ax_t.plot(c["t"][solved], c["mpc_ms"][solved], ".", ms=2.5, color=MPC_COLOR, label="MPC",
              zorder=3)  # fmt: skip
    ax_t.plot(c["t"], c["tsc_ms"], ".", ms=1, alpha=0.4, color=TSC_COLOR, label="task-space QP")
    ax_t.set_xlabel("t [s]")
    ax_t.set_ylabel("solve time [ms]")
    ax_t.set_yscale("log")
    ax_t.legend(fontsize=8, markerscale=4, loc="upper right")
    ax_t.grid(alpha=0.3)
    every = np.concatenate([v for _, v, _, _ in series])
    bins = np.geomspace(every.min(), every.max() * 1.01 + 1e-9, 50) if every.size else np.arange(2)
    for ax, (label, v, _, color) in zip(ax_h, series, strict=True):
        if v.size:
            ax.hist(v, bins=bins, color=color, alpha=0.85)
            for q, ls in ((50, "-"), (99, "--")):
                value = float(np.percentile(v, q))
                name = "median" if q == 50 else "p99"
                ax.axvline(value, color="black", ls=ls, lw=1.0, label=f"{name} {value:.3g} ms")
            ax.legend(fontsize=8, loc="upper right")
        ax.set_title(f"{label}: {v.size} solves", fontsize=10)
        ax.set_xscale("log")
        ax.set_xlabel("solve time [ms]")
        ax.set_ylabel("count")
        ax.grid(alpha=0.3)
    fig.suptitle("Solve times (wall clock, this machine)")
    return fig


def plot_solve_times(run: RunLog, path: Path) -> Path:
    """Write :func:`solve_times_figure` to ``path``."""
    return save_figure(solve_times_figure(run), path)


# ----------------------------------------------------------------------------- dose maps


def dose_window(dep: Any, *, nominal: float) -> tuple[float, float, float, float]:
    """``(x0, x1, z0, z1)`` [m]: the part of the deposit grid worth drawing, the cells with
    foliage or more than 1 % of the ``nominal`` dose [L/m^2], plus 5 cm around."""
    grid = dep.grid
    used = (dep.foliage > 0) | (dep.dose > 0.01 * nominal)
    x0, x1, z0, z1 = grid.extent
    if not used.any():
        return x0, x1, z0, z1
    cols, rows = np.flatnonzero(used.any(axis=0)), np.flatnonzero(used.any(axis=1))
    h, pad = grid.cell_size, 0.05
    return (
        max(x0, grid.x_min + cols[0] * h - pad),
        min(x1, grid.x_min + (cols[-1] + 1) * h + pad),
        max(z0, grid.z_min + rows[0] * h - pad),
        min(z1, grid.z_min + (rows[-1] + 1) * h + pad),
    )


def draw_dose(ax: Any, dep: Any, row: Row, *, nominal: float) -> Any:
    """The dose of ``dep`` (a :class:`vinespray.spray.Deposit`) on ``ax`` in mL/m^2, from 0 to
    :data:`DOSE_VMAX` times ``nominal`` [L/m^2], with the foliage band; returns the image."""
    image = ax.imshow(
        1e3 * dep.dose,
        origin="lower",
        extent=dep.grid.extent,
        aspect="equal",
        cmap=DOSE_CMAP,
        vmin=0.0,
        vmax=1e3 * DOSE_VMAX * nominal,
        interpolation="nearest",
    )
    _band_lines(ax, row, on_image=True)
    return image


def dose_colorbar(fig: Any, image: Any, cax: Any, *, nominal: float) -> Any:
    """The dose colour bar [mL/m^2] in the axes ``cax`` with the nominal dose (solid) and half
    and twice it (dotted: the coverage and overdose thresholds) marked and labelled."""
    nom = 1e3 * nominal
    cb = fig.colorbar(image, cax=cax, label="dose [mL/m$^2$]")
    ticks = [0.0, 0.5 * nom, nom, 2.0 * nom, DOSE_VMAX * nom]
    names = ["", " (0.5x)", " nominal", " (2x)", ""]
    cb.set_ticks(ticks, labels=[f"{v:.0f}{n}" for v, n in zip(ticks, names, strict=True)])
    for f, ls in ((0.5, ":"), (1.0, "-"), (2.0, ":")):
        cb.ax.axhline(f * nom, color="white", lw=1.5, ls=ls)
    return cb


def dose_figure(dep: Any, run: RunLog, *, nominal: float) -> Any:
    """Dose map over the canopy plane with the foliage band (stacked panels of at most
    :data:`PANEL_WIDTH` for long rows), cropped to where liquid landed (:func:`dose_window`),
    and below it the dose histogram over the foliage. ``dep`` is a
    :class:`vinespray.spray.Deposit`; ``nominal`` [L/m^2]."""
    plt = pyplot()
    x0, x1, z0, z1 = dose_window(dep, nominal=nominal)
    panels = _panels(x0, x1)
    span = max(b - a for a, b in panels)
    scale = min(2.2, 11.0 / span)  # [in/m] on the map
    map_w, map_h = scale * span, scale * (z1 - z0)
    hist_h = 2.2
    n = len(panels)
    fig = plt.figure(figsize=(map_w + 2.0, n * (map_h + 0.45) + hist_h + 1.0), layout="constrained")
    grid = fig.add_gridspec(n + 1, 2, height_ratios=[map_h] * n + [hist_h], width_ratios=[1, 0.02])
    maps = [fig.add_subplot(grid[i, 0]) for i in range(n)]
    ax_hist = fig.add_subplot(grid[n, 0])
    image = None
    for ax, (a, _) in zip(maps, panels, strict=True):
        image = draw_dose(ax, dep, run.row, nominal=nominal)
        ax.set_xlim(a, a + span)
        ax.set_ylim(z0, z1)
        ax.set_ylabel("z [m]")
    maps[-1].set_xlabel("x along the row [m]")
    maps[0].set_title("Spray dose on the canopy plane (foliage band in white)")
    dose_colorbar(fig, image, fig.add_subplot(grid[:n, 1]), nominal=nominal)
    fit_height(fig, maps, rows=n)
    doses, weights = dep.foliage_doses()
    if doses.size:
        top = max(float(np.percentile(doses, 99.9)), DOSE_VMAX * nominal)
        ax_hist.hist(1e3 * doses, bins=np.linspace(0, 1e3 * top, 81), weights=weights,
                     color=BASE_COLOR, alpha=0.85)  # fmt: skip
    nom = 1e3 * nominal
    ax_hist.axvline(nom, color="black", lw=1.2, label=f"nominal {nom:.0f} mL/m$^2$")
    ax_hist.axvline(0.5 * nom, color="black", ls=":", lw=1.2, label="0.5x and 2x nominal")
    ax_hist.axvline(2.0 * nom, color="black", ls=":", lw=1.2)
    ax_hist.set_xlabel("dose over the foliage [mL/m$^2$]")
    ax_hist.set_ylabel("foliage area [m$^2$]")
    ax_hist.set_title("Dose over the foliage", fontsize=10)
    ax_hist.legend(fontsize=8, loc="upper right")
    ax_hist.grid(alpha=0.3)
    return fig


def plot_dose(dep: Any, run: RunLog, path: Path, *, nominal: float) -> Path:
    """Write :func:`dose_figure` to ``path``."""
    return save_figure(dose_figure(dep, run, nominal=nominal), path)


def write_run_figures(
    run: RunLog,
    out: Path,
    *,
    dep: Any = None,
    nominal: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> list[Path]:
    """Every figure of a run into ``out``; returns the paths. ``progress(fraction)`` is called
    after each figure."""
    jobs: list[Callable[[], Path]] = [
        lambda: plot_tracking(run, out / "tracking_reference.png", against="reference"),
        lambda: plot_tracking(run, out / "tracking_optimal.png", against="optimal"),
        lambda: plot_x_components(run, out / "x_components.png"),
        lambda: plot_orientation(run, out / "orientation.png"),
        lambda: plot_solve_times(run, out / "solve_times.png"),
    ]
    if dep is not None:
        jobs.append(lambda: plot_dose(dep, run, out / "dose.png", nominal=nominal))
    paths = []
    for i, job in enumerate(jobs):
        paths.append(job())
        if progress is not None:
            progress((i + 1) / len(jobs))
    return paths
