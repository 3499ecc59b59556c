"""The run's figures as PNG files, the paper's set (Figs. 10, 11, 12, 17), solve times and the
spray dose. Only this module (and figure5) imports matplotlib; it uses the Agg backend."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.controller.types import FloatArray
from vinespray.report.metrics import tracking_mask
from vinespray.runlog import RunLog

REF_COLOR = "tab:orange"
UPPER_COLOR = "tab:blue"
LOWER_COLOR = "tab:red"
MEAS_COLOR = "black"


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return path


def _band_lines(ax: Any, run: RunLog) -> None:
    for i, seg in enumerate(run.row.segments):
        ax.plot(
            seg.x, seg.upper, color=UPPER_COLOR, lw=1.5, label="upper boundary" if i == 0 else None
        )
        ax.plot(
            seg.x, seg.lower, color=LOWER_COLOR, lw=1.5, label="lower boundary" if i == 0 else None
        )


def spray_angles(d_world_spray: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pitch and yaw [rad] of spray directions (K, 3): pitch = elevation above the horizontal,
    yaw = turn of the direction from +y (toward the canopy) toward +x (along the row)."""
    d = d_world_spray
    pitch = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    yaw = np.arctan2(d[:, 0], d[:, 1])
    return pitch, yaw


def _panels(x_min: float, x_max: float, *, width: float = 8.0) -> list[tuple[float, float]]:
    """Split [x_min, x_max] into equal panels no wider than ``width`` [m] (long rows)."""
    n = max(1, int(np.ceil((x_max - x_min) / width)))
    edges = np.linspace(x_min, x_max, n + 1)
    return [(float(a), float(b)) for a, b in itertools.pairwise(edges)]


def plot_tracking(run: RunLog, path: Path, *, against: str) -> Path:
    """Spray path in the row plane against the reference (Fig. 10) or against p_S* (Fig. 11).

    Long rows are drawn in stacked panels of at most 8 m each."""
    plt = _plt()
    c = run.columns
    mask = tracking_mask(run)
    if against == "reference":
        target, label = c["y_ref"], r"reference $p_S^{Ref}$"
        title = "Spray frame vs the lawnmower reference (cf. paper Fig. 10)"
    else:
        target, label = c["p_star"], r"MPC plan $p_S^*$"
        title = "Spray frame vs the MPC's optimal trajectory (cf. paper Fig. 11)"
    p = c["p_spray_meas"]
    x_lo = min(float(np.nanmin(p[:, 0])), run.row.start) - 0.1
    x_hi = max(float(np.nanmax(p[:, 0])), run.row.end) + 0.1
    panels = _panels(x_lo, x_hi)
    span = max(b - a for a, b in panels)
    z_hi = run.row.z_max + 0.15
    fig, axes = plt.subplots(
        len(panels),
        1,
        figsize=(min(14.0, 2.0 + 1.5 * span), 0.6 + 2.6 * len(panels)),
        squeeze=False,
    )
    for i, (ax, (a, _)) in enumerate(zip(axes[:, 0], panels, strict=True)):
        _band_lines(ax, run)
        ax.plot(target[mask, 0], target[mask, 1], color=REF_COLOR, lw=1.2, label=label)
        ax.plot(p[mask, 0], p[mask, 2], color=MEAS_COLOR, lw=0.7, ls="--", label=r"measured $p_S$")
        ax.set_xlim(a, a + span)
        ax.set_ylim(0.0, z_hi)
        ax.set_ylabel("z [m]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title(title)
            ax.legend(loc="lower right", fontsize=8, ncol=4)
    axes[-1, 0].set_xlabel("x along the row [m]")
    fig.tight_layout()
    return _save(fig, path)


def plot_x_components(run: RunLog, path: Path) -> Path:
    """x components of the spray frame and the base speed over time (cf. paper Fig. 12)."""
    plt = _plt()
    c = run.columns
    t = c["t"]
    p = c["p_spray_meas"]
    p_base = c["p_base_meas"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(12, 6), sharex=True)
    ax1.plot(t, c["y_ref"][:, 0], color=REF_COLOR, lw=1.2, label=r"reference $p_{S,x}$")
    ax1.plot(t, p[:, 0], color=MEAS_COLOR, lw=0.8, label=r"$p_{S,x}$")
    ax1.plot(t, p_base, color="tab:green", lw=1.0, label=r"base $p_{B,x}$")
    ax1b = ax1.twinx()
    ax1b.plot(t, p[:, 0] - p_base, color="tab:purple", lw=0.8, label=r"arm $p_{A,x}$")
    ax1b.set_ylabel(r"$p_{A,x}$ [m]", color="tab:purple")
    ax1.set_ylabel("x [m]")
    ax1.legend(loc="upper left", fontsize=8)
    ax1b.legend(loc="lower right", fontsize=8)
    ax1.grid(alpha=0.3)
    ax1.set_title("x components of the spray frame and base speed (cf. paper Fig. 12)")
    ax2.plot(t, run.best("v_base"), color="tab:green", lw=1.0, label="base speed")
    ax2.plot(t, c["v_base_cmd"], color="tab:gray", lw=0.6, ls="--", label="commanded")
    gap = np.isnan(run.row.band(p[:, 0])[0])
    ax2.fill_between(
        t,
        0,
        1,
        where=gap,
        transform=ax2.get_xaxis_transform(),
        color="tab:olive",
        alpha=0.15,
        label="spray frame over a gap",
    )
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("v [m/s]")
    ax2.legend(loc="upper left", fontsize=8)
    ax2.grid(alpha=0.3)
    return _save(fig, path)


def plot_orientation(run: RunLog, path: Path) -> Path:
    """Roll, pitch and yaw of the spray frame over time (cf. paper Fig. 17)."""
    plt = _plt()
    c = run.columns
    pitch, yaw = spray_angles(run.best("d_spray"))
    fig, ax = plt.subplots(figsize=(12, 3.5))
    ax.plot(c["t"], np.degrees(pitch), label=r"pitch $\theta_T$")
    ax.plot(c["t"], np.degrees(yaw), label=r"yaw $\psi_T$")
    ax.plot(c["t"], np.degrees(c["roll_meas"]), label=r"roll $\phi_T$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[deg]")
    ax.set_title("Spray frame orientation (cf. paper Fig. 17)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_solve_times(run: RunLog, path: Path) -> Path:
    """MPC and task-space solve times: over time and as histograms."""
    plt = _plt()
    c = run.columns
    solved = c["mpc_solved"] > 0
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.5))
    axes[0].plot(c["t"][solved], c["mpc_ms"][solved], ".", ms=2, label="MPC")
    axes[0].plot(c["t"], c["tsc_ms"], ".", ms=1, alpha=0.5, label="task-space QP")
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("solve time [ms]")
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    axes[0].grid(alpha=0.3)
    for values, label in ((c["mpc_ms"][solved], "MPC"), (c["tsc_ms"], "task-space QP")):
        v = values[np.isfinite(values) & (values > 0)]
        if v.size:
            axes[1].hist(
                v, bins=np.geomspace(v.min(), v.max() * 1.01 + 1e-9, 40), alpha=0.6, label=label
            )
    axes[1].set_xscale("log")
    axes[1].set_xlabel("solve time [ms]")
    axes[1].set_ylabel("count")
    axes[1].legend(fontsize=8)
    fig.suptitle("Solve times (wall clock, this machine)")
    return _save(fig, path)


def plot_dose(dep: Any, run: RunLog, path: Path, *, nominal: float) -> Path:
    """Dose map over the canopy plane with the foliage band, and the dose histogram over the
    foliage. ``dep`` is a :class:`vinespray.spray.Deposit`; ``nominal`` [L/m^2]."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(
        1, 2, figsize=(15, 3.8), gridspec_kw={"width_ratios": [3, 1], "wspace": 0.3}
    )
    x0, x1, z0, z1 = dep.grid.extent
    im = ax1.imshow(
        1e3 * dep.dose,
        origin="lower",
        extent=(x0, x1, z0, z1),
        aspect="equal",
        cmap="viridis",
        vmin=0.0,
        vmax=1e3 * 2.5 * nominal,
    )
    _band_lines(ax1, run)
    fig.colorbar(im, ax=ax1, label="dose [mL/m$^2$]", fraction=0.025, pad=0.01)
    ax1.set_xlabel("x along the row [m]")
    ax1.set_ylabel("z [m]")
    ax1.set_title("Spray dose on the canopy plane")
    doses, weights = dep.foliage_doses()
    if doses.size:
        ax2.hist(1e3 * doses, bins=60, weights=weights, color="tab:green", alpha=0.8)
    for f, style in ((0.5, ":"), (1.0, "-"), (2.0, ":")):
        ax2.axvline(1e3 * nominal * f, color="black", ls=style, lw=1)
    ax2.set_xlabel("dose over the foliage [mL/m$^2$]")
    ax2.set_ylabel("foliage area [m$^2$]")
    ax2.set_title("nominal (solid), 0.5x and 2x (dotted)", fontsize=9)
    return _save(fig, path)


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
