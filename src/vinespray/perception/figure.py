"""The detection seen from the side: the cloud's points (height above the ground against x) with
the detected boundaries over them, and optionally the true ones."""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import NDArray

from vinespray.perception.detect import Detection
from vinespray.row.model import Row

FloatArray = NDArray[np.float64]

#: at most this many points are drawn (a random, seeded subset)
MAX_DRAWN = 200_000


def write_detection_figure(
    path: str | os.PathLike[str],
    points: FloatArray,
    detection: Detection,
    *,
    truth: Row | None = None,
    title: str = "",
) -> None:
    """Write a PNG: (n, 3) row-frame ``points`` seen from the side, the row's own points (y
    inside the detected window) dark, the rest light; the detected lower and upper boundaries
    (and ``truth``'s, dashed); below, the per-slice density and depth. Atomic."""
    from vinespray.report.figures import pyplot, save_figure

    plt = pyplot()

    pts = points[points[:, 0] >= 0.0]
    if pts.shape[0] > MAX_DRAWN:
        pick = np.random.default_rng(0).choice(pts.shape[0], MAX_DRAWN, replace=False)
        pts = pts[pick]
    h = detection.ground.height(pts)
    y_lo, y_hi = detection.y_window
    in_row = (pts[:, 1] >= y_lo) & (pts[:, 1] <= y_hi)
    x_max = max(float(pts[:, 0].max()), detection.row.end) + 0.1
    width = float(np.clip(2.0 + 0.9 * x_max, 8.0, 24.0))
    fig, (ax, ax2) = plt.subplots(
        2, 1, figsize=(width, 5.2), sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    size = float(np.clip(3e4 / max(pts.shape[0], 1), 0.2, 4.0))
    ax.scatter(pts[~in_row, 0], h[~in_row], s=size, c="0.75", lw=0, label="other points")
    ax.scatter(
        pts[in_row, 0],
        h[in_row],
        s=size,
        c="tab:green",
        lw=0,
        alpha=0.6,
        label="this row's points",
    )
    for i, seg in enumerate(detection.row.segments):
        lab = "detected" if i == 0 else None
        ax.plot(seg.x, seg.lower, "-o", c="tab:red", ms=3, lw=1.5, label=lab)
        ax.plot(seg.x, seg.upper, "-o", c="tab:red", ms=3, lw=1.5)
        ax.axvspan(seg.start, seg.end, color="tab:red", alpha=0.05)
    if truth is not None:
        for i, seg in enumerate(truth.segments):
            lab = "true" if i == 0 else None
            ax.plot(seg.x, seg.lower, "--", c="k", lw=1.0, label=lab)
            ax.plot(seg.x, seg.upper, "--", c="k", lw=1.0)
    ax.set_ylim(-0.1, max(2.1, detection.row.z_max + 0.2))
    ax.set_xlim(-0.05, x_max)
    ax.set_ylabel("height above ground [m]")
    ax.set_title(
        title
        or f"{len(detection.row.segments)} segment(s), canopy at y = {detection.canopy_y:.3f} m"
    )
    ax.legend(loc="upper right", fontsize=8)
    ax2.plot(detection.x, detection.density, c="tab:blue", lw=1, label="density")
    ax2.set_ylabel("density")
    ax2.set_ylim(0, 1.05)
    twin = ax2.twinx()
    twin.plot(detection.x, detection.depth, c="tab:orange", lw=1, label="depth [m]")
    twin.set_ylabel("depth [m]")
    lines = ax2.get_lines() + twin.get_lines()  # one legend for both axes
    ax2.legend(lines, [str(line.get_label()) for line in lines], loc="upper right", fontsize=8)
    ax2.set_xlabel("x along the row [m]")
    fig.tight_layout()
    save_figure(fig, path)


__all__ = ["write_detection_figure"]
