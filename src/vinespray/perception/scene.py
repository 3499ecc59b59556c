"""A leafy MuJoCo scene of a row: the robot, uneven ground, leaf clusters inside the row's
foliage band (with holes), trunks, trellis posts and wires, weeds, and optionally the next row.

Built with ``mujoco.MjSpec`` on the robot's own model (:func:`vinespray.robot.model.build_spec`);
the robot's geoms are moved to geom group :data:`ROBOT_GROUP`, which the depth camera does not
render (a sensor mounted to see past the vehicle), and the robot's flat floor is replaced by a
height field. World frame = row frame: x along the row, the vehicle's path at y = 0, the canopy
on the +y side, z up; heights of the row file are above the local ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vinespray.perception.synthetic import ground_height
from vinespray.row.model import Row
from vinespray.schema import require

FloatArray = NDArray[np.float64]

#: geom group of the robot (not rendered by the scanner)
ROBOT_GROUP = 3
#: geom group of everything the scanner sees
SCENE_GROUP = 1

LEAF_RGBA = ((0.22, 0.45, 0.12, 1.0), (0.30, 0.55, 0.15, 1.0), (0.18, 0.38, 0.10, 1.0))
TRUNK_RGBA = (0.40, 0.28, 0.18, 1.0)
POST_RGBA = (0.55, 0.52, 0.48, 1.0)
WIRE_RGBA = (0.25, 0.25, 0.27, 1.0)
WEED_RGBA = (0.45, 0.60, 0.20, 1.0)


@dataclass(frozen=True)
class SceneConfig:
    """The scene around a row (lengths [m])."""

    canopy_y: float = 0.86  # the foliage's near face, distance from the path
    depth: float = 0.3  # foliage thickness across the row
    leaf_size: float = 0.05  # leaf side
    leaf_spacing: float = 0.04  # leaves' grid spacing in the front layer
    layers: int = 3  # leaf layers across the row (the deeper ones sparser)
    holes_per_m: float = 1.0  # holes in the foliage per metre of row, inside the band
    trunks: bool = True
    post_spacing: float = 5.0  # trellis posts (0: none)
    wires: tuple[float, ...] = (0.55, 1.0, 1.45, 1.85)  # wire heights above the ground
    wire_radius: float = 0.002
    slope_x: float = 0.0  # ground rise along the row [m/m]
    slope_y: float = 0.0  # ground rise across the row [m/m]
    bumps: float = 0.03  # amplitude of the uneven ground
    weeds_per_m: float = 6.0  # weed tufts per metre of row (at most 0.2 m tall)
    next_row: float = 2.2  # distance to the next row behind (0: none)
    margin: float = 2.0  # ground beyond the row's ends

    def __post_init__(self) -> None:
        for name in ("canopy_y", "depth", "leaf_size", "leaf_spacing", "wire_radius", "margin"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, value, "must be > 0 [m]")
        require(self.layers >= 1, "layers", self.layers, "must be >= 1")
        require(
            self.next_row == 0 or self.next_row >= self.depth + 0.5,
            "next_row",
            self.next_row,
            "must be 0 (none) or at least the foliage depth + 0.5 m",
        )


def _leaf_turns(theta: FloatArray, tilt: FloatArray) -> FloatArray:
    """Rotation matrices (n, 3, 3): a turn ``theta`` (n,) about y (in the canopy plane), then
    ``tilt`` (n,) about z (out of it) [rad], both about the fixed axes. No leaves, no call to
    scipy (1.15.0-1.15.2 reject an empty array)."""
    if len(theta) == 0:
        return np.zeros((0, 3, 3))
    matrices: FloatArray = Rotation.from_euler("yz", np.column_stack((theta, tilt))).as_matrix()
    return matrices


_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ]
)  # fmt: skip


def _box_mesh(
    centres: FloatArray, turns: FloatArray, half: tuple[float, float]
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Vertices (8n, 3) and faces (12n, 3) of n thin boxes (leaves) of half sizes
    (half[0], half[1], half[0]) at ``centres`` (n, 3), turned by the rotation matrices ``turns``
    (n, 3, 3)."""
    corners = _CORNERS * np.array([half[0], half[1], half[0]])
    verts = np.einsum("nij,kj->nki", turns, corners) + centres[:, None, :]
    faces = _FACES[None, :, :] + 8 * np.arange(len(centres))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def leaf_positions(
    row: Row, cfg: SceneConfig, rng: np.random.Generator, *, y0: float, shift: float = 0.0
) -> FloatArray:
    """(n, 3) leaf centres (x, y, height above ground): a jittered grid inside each segment's
    band, the leaves' edges within the boundaries, the deeper layers sparser; holes (discs in the
    band's interior) through every layer."""
    half = 0.5 * cfg.leaf_size
    out = []
    for seg in row.segments:
        holes = []
        n_holes = rng.poisson(cfg.holes_per_m * seg.length)
        for _ in range(n_holes):
            hx = rng.uniform(seg.start, seg.end)
            h_lo, h_up = float(seg.lower_at(hx)), float(seg.upper_at(hx))
            radius = rng.uniform(0.04, 0.09)
            if h_up - h_lo < 2 * radius + 0.25 or not seg.start + 0.2 < hx < seg.end - 0.2:
                continue
            holes.append((hx, rng.uniform(h_lo + radius + 0.12, h_up - radius - 0.12), radius))
        for layer in range(cfg.layers):
            spacing = cfg.leaf_spacing * (1.0 + 0.35 * layer)
            xs = np.arange(seg.start + half, seg.end - half + 1e-9, spacing)
            zs = np.arange(0.0, 3.0, spacing)
            gx, gz = np.meshgrid(xs, zs, indexing="ij")
            gx = gx.ravel() + rng.uniform(-0.3, 0.3, gx.size) * spacing
            gz = gz.ravel() + rng.uniform(-0.3, 0.3, gz.size) * spacing
            gx = np.clip(gx, seg.start + half, seg.end - half)
            lo, up = seg.lower_at(gx), seg.upper_at(gx)
            keep = (gz >= lo - 0.5 * spacing) & (gz <= up + 0.5 * spacing)
            gx, gz, lo, up = gx[keep], gz[keep], lo[keep], up[keep]
            gz = np.clip(gz, lo + half, np.maximum(up - half, lo + half))
            for hx, hz, r in holes:
                inside = (gx - hx) ** 2 + (gz - hz) ** 2 < r**2
                gx, gz = gx[~inside], gz[~inside]
            depth_at = (layer + rng.uniform(0.0, 1.0, gx.size)) / cfg.layers
            gy = y0 + half * 0.3 + (cfg.depth - half) * depth_at
            out.append(np.column_stack((gx + shift, gy, gz)))
    return np.concatenate(out) if out else np.empty((0, 3))


def build_scene(row: Row, cfg: SceneConfig | None = None, *, seed: int = 0) -> mujoco.MjSpec:
    """The scene's spec (uncompiled; cameras are added by :mod:`vinespray.perception.scan`)."""
    from vinespray.robot.model import build_spec

    cfg = cfg or SceneConfig()
    rng = np.random.default_rng(seed)
    spec = build_spec()
    for geom in spec.geoms:
        geom.group = ROBOT_GROUP
    world = spec.worldbody

    def ground(x: FloatArray | float, y: FloatArray | float) -> FloatArray:
        return ground_height(
            np.asarray(x, dtype=float),
            np.asarray(y, dtype=float),
            slope_x=cfg.slope_x,
            slope_y=cfg.slope_y,
            bumps=cfg.bumps,
        )

    # the ground: a height field over the whole scene
    x0, x1 = row.start - cfg.margin, row.end + cfg.margin
    y0, y1 = -1.5, cfg.canopy_y + cfg.depth + (cfg.next_row or 0.0) + 1.5
    res = 0.05
    ncol = int((x1 - x0) / res) + 1
    nrow = int((y1 - y0) / res) + 1
    gx, gy = np.meshgrid(np.linspace(x0, x1, ncol), np.linspace(y0, y1, nrow))
    gz = ground(gx, gy)
    z_lo, z_hi = float(gz.min()), float(gz.max())
    span = max(z_hi - z_lo, 1e-3)
    spec.add_hfield(
        name="terrain",
        size=[0.5 * (x1 - x0), 0.5 * (y1 - y0), span, 0.1],
        nrow=nrow,
        ncol=ncol,
        userdata=((gz - z_lo) / span).ravel().tolist(),
    )
    world.add_geom(
        name="terrain",
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname="terrain",
        pos=[0.5 * (x0 + x1), 0.5 * (y0 + y1), z_lo],
        rgba=[0.45, 0.38, 0.28, 1.0],
        group=SCENE_GROUP,
    )
    trellis_y = cfg.canopy_y + 0.5 * cfg.depth
    rows = [(row, cfg.canopy_y, 0.0)]
    if cfg.next_row:
        rows.append((row, cfg.canopy_y + cfg.next_row, 0.9))
    for this, near_y, shift in rows:
        leaves = leaf_positions(this, cfg, rng, y0=near_y, shift=shift)
        leaves = leaves[(leaves[:, 0] > x0) & (leaves[:, 0] < x1)]
        zg = ground(leaves[:, 0], leaves[:, 1])
        leaves[:, 2] += zg
        turns = _leaf_turns(
            rng.uniform(-0.5, 0.5, len(leaves)), rng.uniform(-0.5, 0.5, len(leaves))
        )
        # one mesh per metre of row and colour: a draw call per leaf makes software rendering slow
        chunk = np.floor(leaves[:, 0]).astype(np.int64) * len(LEAF_RGBA) + rng.integers(
            0, len(LEAF_RGBA), len(leaves)
        )
        for key in np.unique(chunk):
            sel = chunk == key
            verts, faces = _box_mesh(leaves[sel], turns[sel], (0.5 * cfg.leaf_size, 0.002))
            name = f"leaves_{len(spec.meshes)}"
            spec.add_mesh(
                name=name,
                uservert=verts.ravel().tolist(),
                userface=faces.ravel().tolist(),
                inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
            )
            world.add_geom(
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=name,
                rgba=list(LEAF_RGBA[int(key) % len(LEAF_RGBA)]),
                group=SCENE_GROUP,
            )
        ty = near_y + 0.5 * cfg.depth
        if cfg.trunks:
            for seg in this.segments:
                n = max(1, round(seg.length / 1.2))
                for xt in np.linspace(seg.start, seg.end, n + 2)[1:-1] + shift:
                    zb = float(ground(xt, ty))
                    top = float(seg.lower_at(xt - shift)) + 0.15
                    world.add_geom(
                        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                        fromto=[xt, ty, zb - 0.05, xt + 0.03, ty, zb + top],
                        size=[0.035, 0, 0],
                        rgba=list(TRUNK_RGBA),
                        group=SCENE_GROUP,
                    )
        if cfg.post_spacing:
            for xp in np.arange(row.start - 0.3, row.end + 0.3, cfg.post_spacing):
                zb = float(ground(xp, ty))
                world.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=[0.04, 0.04, 1.05],
                    pos=[xp + shift, ty, zb + 1.0],
                    rgba=list(POST_RGBA),
                    group=SCENE_GROUP,
                )
        for zw in cfg.wires:
            # straight between the scene's ends, following the ground's mean slope
            xa, xb = row.start - 0.3, row.end + 0.3
            za, zb = float(ground(xa, ty)) + zw, float(ground(xb, ty)) + zw
            world.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                fromto=[xa, ty - 0.05, za, xb, ty - 0.05, zb],
                size=[cfg.wire_radius, 0, 0],
                rgba=list(WIRE_RGBA),
                group=SCENE_GROUP,
            )
    n_weeds = rng.poisson(cfg.weeds_per_m * (x1 - x0))
    for _ in range(n_weeds):
        wx, wy = rng.uniform(x0, x1), rng.uniform(0.3, trellis_y + 0.3)
        hgt = rng.uniform(0.05, 0.2)
        world.add_geom(
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[rng.uniform(0.03, 0.1), rng.uniform(0.03, 0.1), 0.5 * hgt],
            pos=[wx, wy, float(ground(wx, wy)) + 0.5 * hgt],
            rgba=list(WEED_RGBA),
            group=SCENE_GROUP,
        )
    return spec


__all__ = ["ROBOT_GROUP", "SCENE_GROUP", "SceneConfig", "build_scene", "leaf_positions"]
