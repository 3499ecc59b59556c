"""Synthetic point clouds of a known row, with the clutter a real scan holds (for tests and
benchmarks; a rendered scan is :mod:`vinespray.perception.scan`).

The foliage is sampled inside the row's band on a layer ``depth`` thick behind the near face
``canopy_y``, with holes inside the band; around it: the ground (slope along and across the
row, bumps), trunks, trellis posts and wires, grass and weeds, the next row, sensor noise
growing with the square of the distance from the path, outliers and missing returns. All
heights are above the local ground, so the row's boundaries are the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vinespray.row.model import Row

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Clutter:
    """What a synthetic cloud holds besides the foliage (lengths [m], densities [points/m^2])."""

    canopy_y: float = 0.86  # near face of the foliage, distance from the path
    depth: float = 0.3  # foliage thickness across the row
    density: float = 20_000.0  # foliage points per m^2 of band (side view)
    slope_x: float = 0.0  # ground rise along the row [m/m]
    slope_y: float = 0.0  # ground rise across the row [m/m]
    bumps: float = 0.0  # amplitude of the uneven ground [m]
    ground_density: float = 2_000.0  # ground points per m^2 (0: none)
    trunks: bool = True
    posts: float = 5.0  # post spacing along the row (0: none)
    wires: tuple[float, ...] = (0.55, 1.0, 1.45, 1.85)  # wire heights above the ground
    weeds: float = 0.0  # weed points per m^2 of ground (heights up to 0.2 m)
    next_row: float = 0.0  # spacing to the next row behind (0: none)
    holes: int = 0  # holes per metre of foliage (inside the band)
    noise: float = 0.003  # depth noise at 1 m [m], growing with the distance squared
    outliers: float = 0.0  # share of points replaced by outliers anywhere in the box
    missing: float = 0.0  # share of missing returns (dropped in patches)


def ground_height(
    x: FloatArray, y: FloatArray, *, slope_x: float, slope_y: float, bumps: float
) -> FloatArray:
    """[m] the test ground's height at ``x``, ``y`` [m] (same shapes): a plane rising
    ``slope_x`` along and ``slope_y`` across the row, with bumps of amplitude ``bumps`` [m]
    (shared by the synthetic clouds and the rendered scene)."""
    bump = bumps * (np.sin(1.7 * x) * np.cos(2.3 * y) + 0.5 * np.sin(0.6 * x + 1.0))
    return slope_x * x + slope_y * y + bump


def _ground_z(x: FloatArray, y: FloatArray, c: Clutter) -> FloatArray:
    return ground_height(x, y, slope_x=c.slope_x, slope_y=c.slope_y, bumps=c.bumps)


def _foliage(
    row: Row, c: Clutter, rng: np.random.Generator, *, y0: float, shift: float = 0.0
) -> FloatArray:
    pts = []
    for seg in row.segments:
        area = seg.area
        n = int(c.density * area)
        if n == 0:
            continue
        # uniform in the band: x by area-weighted rejection, z uniform between the boundaries
        xs = rng.uniform(seg.start, seg.end, 3 * n)
        lo, up = seg.lower_at(xs), seg.upper_at(xs)
        accept = rng.uniform(0.0, 1.0, xs.size) < (up - lo) / max(
            float((seg.upper - seg.lower).max()), 1e-9
        )
        xs, lo, up = xs[accept][:n], lo[accept][:n], up[accept][:n]
        zs = lo + rng.uniform(0.0, 1.0, xs.size) * (up - lo)
        # most returns from the near face, fewer from deeper leaves
        ys = y0 + c.depth * rng.beta(1.0, 3.0, xs.size)
        if c.holes:
            n_holes = max(1, round(c.holes * seg.length))
            for _ in range(n_holes):
                hx = rng.uniform(seg.start + 0.15, max(seg.start + 0.15, seg.end - 0.15))
                hl, hu = float(seg.lower_at(hx)), float(seg.upper_at(hx))
                if hu - hl < 0.35:
                    continue
                hz = rng.uniform(hl + 0.15, hu - 0.15)
                radius = rng.uniform(0.04, min(0.1, 0.5 * (hu - hl) - 0.12))
                inside = (xs - hx) ** 2 + (zs - hz) ** 2 < radius**2
                xs, ys, zs = xs[~inside], ys[~inside], zs[~inside]
        pts.append(np.column_stack((xs + shift, ys, zs)))
    return np.concatenate(pts) if pts else np.empty((0, 3))


def synthetic_cloud(row: Row, clutter: Clutter | None = None, *, seed: int = 0) -> FloatArray:
    """(n, 3) row-frame points [m] of ``row`` seen from its path, with ``clutter``."""
    c = clutter or Clutter()
    rng = np.random.default_rng(seed)
    x_max = row.end + 0.5
    parts = [_foliage(row, c, rng, y0=c.canopy_y)]
    y_mid = c.canopy_y + 0.5 * c.depth
    if c.next_row:
        far = _foliage(row, c, rng, y0=c.canopy_y + c.next_row, shift=0.9)
        parts.append(far[far[:, 0] <= x_max])
    if c.ground_density:
        y_far = c.canopy_y + (c.next_row or 0.0) + c.depth + 0.5
        n = int(c.ground_density * x_max * y_far)
        parts.append(
            np.column_stack(
                (rng.uniform(0.0, x_max, n), rng.uniform(0.0, y_far, n), rng.normal(0, 0.01, n))
            )
        )
    if c.trunks:
        for seg in row.segments:
            for xt in np.linspace(seg.start, seg.end, max(1, round(seg.length / 1.2)) + 2)[1:-1]:
                top = float(seg.lower_at(xt)) + 0.1
                n = int(3000 * top)
                a = rng.uniform(-math.pi / 2, math.pi / 2, n)
                parts.append(
                    np.column_stack(
                        (
                            xt + 0.04 * np.sin(a),
                            y_mid - 0.04 * np.cos(a),
                            rng.uniform(0.0, top, n),
                        )
                    )
                )
    if c.posts:
        for xp in np.arange(0.0, x_max, c.posts):
            n = 4000
            parts.append(
                np.column_stack(
                    (
                        rng.uniform(xp - 0.04, xp + 0.04, n),
                        np.full(n, y_mid - 0.04),
                        rng.uniform(0, 2.0, n),
                    )
                )
            )
    for zw in c.wires:
        n = int(600 * x_max)
        parts.append(
            np.column_stack(
                (
                    rng.uniform(0.0, x_max, n),
                    y_mid + rng.normal(0, 0.002, n),
                    zw + rng.normal(0, 0.002, n),
                )
            )
        )
    if c.weeds:
        n = int(c.weeds * x_max * c.canopy_y)
        parts.append(
            np.column_stack(
                (rng.uniform(0, x_max, n), rng.uniform(0.3, y_mid + 0.3, n), rng.uniform(0, 0.2, n))
            )
        )
    pts = np.concatenate(parts)
    # heights above the local ground
    pts[:, 2] += _ground_z(pts[:, 0], pts[:, 1], c)
    # stereo-like noise along the line of sight from the path (y), growing with distance^2
    dist = np.maximum(pts[:, 1], 0.05)
    pts[:, 1] += rng.normal(0.0, 1.0, pts.shape[0]) * c.noise * dist**2
    if c.missing:
        # patches of missing returns: 10 cm squares in (x, z)
        key = np.floor(pts[:, 0] / 0.1) * 1000 + np.floor(pts[:, 2] / 0.1)
        cells = np.unique(key)
        gone = rng.uniform(0, 1, cells.size) < c.missing
        pts = pts[~np.isin(key, cells[gone])]
    if c.outliers:
        n = int(c.outliers * pts.shape[0])
        idx = rng.choice(pts.shape[0], n, replace=False)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pts[idx] = rng.uniform(lo, hi, (n, 3))
    return pts


__all__ = ["Clutter", "ground_height", "synthetic_cloud"]
