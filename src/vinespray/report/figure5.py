"""The paper's Figure 5 and Table 1: how the criterion weights split the x motion between base
and arm.

One MPC problem (paper eq. 8) is solved for each of Table 1's weight sets (a), (b), (c) on the
same reference: the lawnmower pattern of one segment of vines (1 m long, strokes 0.25 m apart,
0.3 m/s), from rest at the pattern's first vertex, with a horizon that covers the whole pattern
plus a short hold at its end. Like the figure, it shows the criterion alone: the bounds are off
unless ``bounded=True`` (with the default bounds, (a) and (b) both hold the arm at its 0.3 m
limit). Expected, as the paper says: from (a) to (c) the arm moves less and the base accelerates
more; (b) lets the base follow the slow, global motion and the arm the fast, local steps.

``write_figure5(out_dir)`` writes ``figure5.png`` (three panels: p_Sx, p_Ax, p_Bx against time,
and the reference) and ``figure5_table1.md`` (the weights and the peaks they produce).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vinespray.io_util import atomic_write
from vinespray.mpc import FIGURE5_WEIGHT_SETS, MPCConfig, TaskSpaceMPC
from vinespray.reference import LawnmowerReference, lawnmower
from vinespray.row import Row, make_segment

FloatArray = NDArray[np.float64]

LABELS = tuple(FIGURE5_WEIGHT_SETS)  # ("a", "b", "c")
PNG_NAME = "figure5.png"
TABLE_NAME = "figure5_table1.md"


@dataclass(frozen=True, eq=False)
class Figure5Case:
    """One weight set's solution. Arrays over steps ``0..N`` (``a_bx``: ``0..N-1``)."""

    label: str
    config: MPCConfig
    t: FloatArray  # (N+1,) [s]
    ref_x: FloatArray  # (N+1,) [m] desired p_Sx (step 0: the start)
    p_sx: FloatArray  # (N+1,) [m] spray frame along the row, p_Bx + p_Ax
    p_ax: FloatArray  # (N+1,) [m] arm offset along the row
    p_bx: FloatArray  # (N+1,) [m] base along the row
    a_bx: FloatArray  # (N,) [m/s^2] base acceleration

    @property
    def peak_arm_offset(self) -> float:
        """[m] largest |p_Ax|."""
        return float(np.abs(self.p_ax).max())

    @property
    def peak_base_accel(self) -> float:
        """[m/s^2] largest |a_Bx|."""
        return float(np.abs(self.a_bx).max())

    @property
    def rms_error_x(self) -> float:
        """[m] RMS of p_Sx - desired p_Sx over steps 1..N."""
        e = self.p_sx[1:] - self.ref_x[1:]
        return float(np.sqrt(np.mean(e * e)))


def figure5_reference(*, speed: float = 0.3, spray_width: float = 0.25) -> LawnmowerReference:
    """The lawnmower reference of one 1 m segment of vines (foliage 0.45-1.3 m)."""
    segment = make_segment([0.5, 0.8, 1.2, 1.5], [0.5, 0.45, 0.45, 0.5], [1.1, 1.3, 1.3, 1.1])
    row = Row((segment,), name="figure5")
    return lawnmower(row, spray_width=spray_width, height_offset=0.1, speed=speed)


def figure5_cases(
    *, bounded: bool = False, dt: float = 0.1, hold_s: float = 2.0
) -> dict[str, Figure5Case]:
    """Solve the Figure 5 problem for Table 1's weight sets; keyed by ``"a"``, ``"b"``, ``"c"``.

    ``hold_s`` [s]: how long the horizon runs past the end of the pattern.
    """
    ref = figure5_reference()
    n = math.ceil(ref.duration / dt + hold_s / dt)
    y_ref = ref.window(0.0, n, dt)
    start = ref.position(0.0)
    x0 = np.array([start[0], 0.0, start[1], 0.0, 0.0, 0.0])
    free: dict[str, Any] = {}
    if not bounded:
        inf = math.inf
        free = {"x_min": (-inf,) * 6, "x_max": (inf,) * 6, "u_min": (-inf,) * 3}
        free["u_max"] = (inf,) * 3
    t = dt * np.arange(n + 1, dtype=np.float64)
    cases = {}
    for label in LABELS:
        cfg = MPCConfig.figure5(label, horizon=n, dt=dt, **free)
        sol = TaskSpaceMPC(cfg).solve(x0, y_ref)
        cases[label] = Figure5Case(
            label=label,
            config=cfg,
            t=t,
            ref_x=np.concatenate(([start[0]], y_ref[:, 0])),
            p_sx=sol.x[:, 0] + sol.x[:, 1],
            p_ax=sol.x[:, 1].copy(),
            p_bx=sol.x[:, 0].copy(),
            a_bx=sol.u[:, 0].copy(),
        )
    return cases


def table1_markdown(cases: dict[str, Figure5Case]) -> str:
    """Table 1 (the weights) with the peaks each weight set produces."""
    cols = [cases[k] for k in LABELS if k in cases]
    rows = [
        ("W_y", [f"{c.config.w_track:g}" for c in cols]),
        ("w_aBx", [f"{c.config.w_accel[0]:g}" for c in cols]),
        ("w_aAx = w_aSz", [f"{c.config.w_accel[1]:g}" for c in cols]),
        ("w_pAx", [f"{c.config.w_arm_offset:g}" for c in cols]),
        ("peak abs(p_Ax) [m]", [f"{c.peak_arm_offset:.3f}" for c in cols]),
        ("peak abs(a_Bx) [m/s^2]", [f"{c.peak_base_accel:.4f}" for c in cols]),
        ("RMS p_Sx error [m]", [f"{c.rms_error_x:.4f}" for c in cols]),
    ]
    lines = [
        "| Figure 5 | " + " | ".join(f"({c.label})" for c in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    lines += [f"| {name} | " + " | ".join(vals) + " |" for name, vals in rows]
    return "\n".join(lines) + "\n"


def plot_figure5(cases: dict[str, Figure5Case], path: Path) -> Path:
    """Three panels like the paper's Figure 5 (p_Sx, p_Ax, p_Bx against time, and the
    reference) with Table 1 underneath; written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = [cases[k] for k in LABELS if k in cases]
    fig, axes = plt.subplots(
        2,
        len(cols),
        figsize=(4.2 * len(cols), 5.6),
        sharey="row",
        gridspec_kw={"height_ratios": [3.0, 1.0]},
        squeeze=False,
    )
    for ax, c in zip(axes[0], cols, strict=True):
        ax.plot(c.t, c.ref_x, color="0.6", ls="--", lw=1.0, label="reference $p_{S,x}$")
        ax.plot(c.t, c.p_sx, color="tab:green", lw=1.6, label="$p_{S,x}$")
        ax.plot(c.t, c.p_bx, color="tab:blue", lw=1.4, label="$p_{B,x}$")
        ax.plot(c.t, c.p_ax, color="tab:red", lw=1.4, label="$p_{A,x}$")
        ax.set_title(f"({c.label})")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("x [m]")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    for ax, c in zip(axes[1], cols, strict=True):
        ax.plot(c.t[:-1], c.a_bx, color="tab:blue", lw=1.2)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[1, 0].set_ylabel("$a_{B,x}$ [m/s$^2$]")
    cells = [
        [f"{c.config.w_track:g}" for c in cols],
        [f"{c.config.w_accel[0]:g}" for c in cols],
        [f"{c.config.w_accel[1]:g}" for c in cols],
        [f"{c.config.w_arm_offset:g}" for c in cols],
    ]
    fig.subplots_adjust(bottom=0.27, hspace=0.35)
    table_ax = fig.add_axes((0.25, 0.01, 0.5, 0.15))
    table_ax.axis("off")
    table = table_ax.table(
        cellText=cells,
        rowLabels=["$W_y$", "$w_{a_{B,x}}$", "$w_{a_{A,x}}, w_{a_{S,z}}$", "$w_{p_{A,x}}$"],
        colLabels=[f"({c.label})" for c in cols],
        loc="center",
        cellLoc="center",
    )
    table.scale(1.0, 1.1)
    fig.suptitle("MPC solutions in x for the weight sets of Table 1 (from rest)")
    with atomic_write(path, mode="wb") as fh:
        fig.savefig(fh, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_figure5(out_dir: Path, *, cases: dict[str, Figure5Case] | None = None) -> list[Path]:
    """Write ``figure5.png`` and ``figure5_table1.md`` into ``out_dir`` (computing the cases
    with :func:`figure5_cases` unless given)."""
    out = Path(out_dir)
    cases = figure5_cases() if cases is None else cases
    png = plot_figure5(cases, out / PNG_NAME)
    table = out / TABLE_NAME
    with atomic_write(table) as fh:
        fh.write(table1_markdown(cases))
    return [png, table]
