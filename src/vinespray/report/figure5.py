"""The paper's Figure 5 and Table 1 as files: the cases of :mod:`vinespray.experiments.figure5`
(one MPC solve per weight set of Table 1) drawn and tabulated.

``write_figure5(out_dir)`` writes ``figure5.png`` (three panels: p_Sx, p_Ax, p_Bx against time,
and the reference) and ``figure5_table1.md`` (the weights and the peaks they produce).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vinespray.experiments.figure5 import LABELS, Figure5Case, figure5_cases
from vinespray.io_util import atomic_directory, check_replaceable

PNG_NAME = "figure5.png"
TABLE_NAME = "figure5_table1.md"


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


def figure5_figure(cases: dict[str, Figure5Case]) -> Any:
    """Three panels like the paper's Figure 5 (p_Sx, p_Ax, p_Bx against time, and the
    reference drawn thin on top of p_Sx) with the base acceleration below and Table 1
    underneath."""
    from vinespray.report.figures import MEAS_ALPHA, REF_COLOR, Z_MEAS, Z_REF, pyplot

    plt = pyplot()
    cols = [cases[k] for k in LABELS if k in cases]
    fig, axes = plt.subplots(
        2,
        len(cols),
        figsize=(4.2 * len(cols), 5.6),
        sharex="col",
        sharey="row",
        gridspec_kw={"height_ratios": [3.0, 1.0]},
        squeeze=False,
    )
    for ax, c in zip(axes[0], cols, strict=True):
        ax.plot(c.t, c.p_sx, color="tab:green", lw=3.5, alpha=MEAS_ALPHA, zorder=Z_MEAS,
                label="$p_{S,x}$")  # fmt: skip
        ax.plot(c.t, c.p_bx, color="tab:blue", lw=1.4, zorder=Z_MEAS, label="$p_{B,x}$")
        ax.plot(c.t, c.p_ax, color="tab:red", lw=1.4, zorder=Z_MEAS, label="$p_{A,x}$")
        ax.plot(c.t, c.ref_x, color=REF_COLOR, ls="--", lw=0.9, zorder=Z_REF,
                label="reference $p_{S,x}$")  # fmt: skip
        ax.set_title(f"({c.label})")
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
    fig.subplots_adjust(bottom=0.27, hspace=0.2)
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
    return fig


def plot_figure5(cases: dict[str, Figure5Case], path: Path) -> Path:
    """:func:`figure5_figure` written atomically to ``path`` as PNG."""
    from vinespray.report.figures import save_figure

    return save_figure(figure5_figure(cases), path)


def write_figure5(out_dir: Path, *, cases: dict[str, Figure5Case] | None = None) -> list[Path]:
    """Write ``figure5.png`` and ``figure5_table1.md`` into ``out_dir`` (computing the cases
    with :func:`figure5_cases` unless given), a folder of its own: absent, empty or an earlier
    figure5 output (:func:`vinespray.io_util.atomic_directory`; another command's output is
    refused before the cases are computed)."""
    out = Path(out_dir)
    check_replaceable(out, kind="figure5")
    cases = figure5_cases() if cases is None else cases
    with atomic_directory(out, kind="figure5") as tmp:
        plot_figure5(cases, tmp / PNG_NAME)
        (tmp / TABLE_NAME).write_text(table1_markdown(cases), encoding="utf-8")
    return [out / PNG_NAME, out / TABLE_NAME]
