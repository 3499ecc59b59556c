"""The simulated depth camera: drive the robot past a row's MuJoCo scene and record what it sees.

Two depth cameras (intrinsics of a common RGB-D camera: 848 x 480 at 90 deg horizontal field of
view, like an Intel RealSense D435's depth stream) sit on a mast on the vehicle, looking at the
canopy side (+y), level, at heights ``heights`` (0.55 and 1.45 m): at the canopy's distance
(about 1.06 m from the mast) together they see the band from the ground to 2 m. The vehicle
stops every ``frame_spacing`` along the row and both cameras take a frame, rendered offscreen
by MuJoCo (``MUJOCO_GL=egl``, or ``osmesa``).

Noise, seeded (``seed``): a stereo-like depth error with standard deviation ``noise_1m * d^2``
[m] at depth ``d`` [m]; dropouts (no data, depth 0) at depth edges (a jump of more than
``edge_jump`` times the depth to a neighbour pixel, with probability ``edge_dropout``) and at
random (``dropout``), beyond ``max_depth`` and where nothing was hit.

The scan folder (documented in docs/scan.md): ``scan.json`` (intrinsics, noise, frames with
their row-from-camera 4x4 poses), ``depth/NNNN_CAM.png`` (16-bit, millimetres, 0 = no data),
``color/NNNN_CAM.png`` (8-bit RGB), ``cloud.ply`` (every frame's points in the row frame,
thinned to one point per ``voxel`` cube), ``truth.yaml`` (the row scanned, with its
``canopy_y``), and with ``bag=True`` ``scan.bag`` (ROS 1) and ``scan.mcap``
(:mod:`vinespray.perception.bag`).
"""

from __future__ import annotations

import importlib
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vinespray.errors import VinesprayError, one_line
from vinespray.perception.scene import ROBOT_GROUP, SceneConfig, build_scene
from vinespray.row.model import Row
from vinespray.schema import require, require_seed

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

SCAN_FORMAT = "vinespray-scan"
SCAN_VERSION = 1
#: OpenCV camera axes (x right, y down, z forward) from MuJoCo's (x right, y up, -z forward)
CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


#: [m] the travel between frames: below, a scan renders thousands of frames a metre; above,
#: the cameras' view (about 1.7 m wide across the canopy) leaves holes between frames
MIN_FRAME_SPACING, MAX_FRAME_SPACING = 0.01, 2.0


@dataclass(frozen=True)
class ScanConfig:
    """The simulated scan (lengths [m], angles [deg])."""

    width: int = 848  # [px]
    height: int = 480  # [px]
    hfov_deg: float = 90.0
    heights: tuple[float, ...] = (0.55, 1.45)  # camera heights above the path's ground
    mast: tuple[float, float] = (0.5, -0.2)  # camera (x, y) on the vehicle
    frame_spacing: float = 0.4  # vehicle travel between frames
    lead: float = 0.6  # first frame this far before the row's start (and after its end)
    min_depth: float = 0.2
    max_depth: float = 6.0
    noise_1m: float = 0.004  # depth noise at 1 m [m], grows with d^2
    edge_jump: float = 0.05  # a neighbour this much farther (relative) makes an edge
    edge_dropout: float = 0.6  # chance of no data at an edge pixel
    dropout: float = 0.005  # chance of no data anywhere
    voxel: float = 0.02  # cloud.ply keeps one point per voxel of this side (~1 M points per 15 m)
    seed: int = 0
    scene: SceneConfig = field(default_factory=SceneConfig)

    def __post_init__(self) -> None:
        require(16 <= self.width <= 4096, "width", self.width, "expected 16 to 4096 px")
        require(16 <= self.height <= 4096, "height", self.height, "expected 16 to 4096 px")
        require(10.0 <= self.hfov_deg <= 150.0, "hfov_deg", self.hfov_deg, "expected 10-150 deg")
        require(
            MIN_FRAME_SPACING <= self.frame_spacing <= MAX_FRAME_SPACING,
            "frame_spacing",
            self.frame_spacing,
            f"expected {MIN_FRAME_SPACING:g} to {MAX_FRAME_SPACING:g} m between frames",
        )
        require_seed("seed", self.seed)
        require(0 < self.min_depth < self.max_depth, "min_depth", self.min_depth, "< max_depth")
        require(self.noise_1m >= 0, "noise_1m", self.noise_1m, "must be >= 0 [m]")
        for name in ("edge_dropout", "dropout"):
            value = getattr(self, name)
            require(0.0 <= value < 1.0, name, value, "expected a probability in [0, 1)")
        require(self.voxel >= 0, "voxel", self.voxel, "must be >= 0 [m] (0: keep every point)")

    @property
    def fx(self) -> float:
        """[px] focal length (square pixels)."""
        return 0.5 * self.width / math.tan(math.radians(0.5 * self.hfov_deg))

    @property
    def fovy_deg(self) -> float:
        """[deg] vertical field of view."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fx))

    def intrinsics(self) -> dict[str, Any]:
        """The pinhole intrinsics as written to scan.json."""
        return {
            "model": "pinhole",
            "axes": "OpenCV: x right, y down, z forward (optical axis)",
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fx,
            "cx": 0.5 * (self.width - 1),
            "cy": 0.5 * (self.height - 1),
            "hfov_deg": self.hfov_deg,
            "vfov_deg": self.fovy_deg,
            "depth_unit_m": 0.001,
            "min_depth_m": self.min_depth,
            "max_depth_m": self.max_depth,
        }


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame: depth (H, W) float32 [m] (0 = no data), colour (H, W, 3) uint8 and the
    (4, 4) row-from-camera pose (OpenCV camera axes)."""

    index: int
    camera: str
    x_vehicle: float
    depth: NDArray[np.float32]
    color: NDArray[np.uint8]
    row_from_camera: FloatArray

    @property
    def depth_mm(self) -> NDArray[np.uint16]:
        """(H, W) depth in whole millimetres (0 = no data), as the scan folder's depth PNGs and
        the bags' ``16UC1`` images hold it."""
        return np.clip(np.round(self.depth * 1000.0), 0, 65535).astype(np.uint16)


def _noisy(depth: FloatArray, cfg: ScanConfig, rng: np.random.Generator) -> NDArray[np.float32]:
    """The noise model of the module docstring applied to a true depth image (H, W) [m]."""
    d = depth.copy()
    valid = (d >= cfg.min_depth) & (d <= cfg.max_depth)
    jump = np.zeros(d.shape, dtype=bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(d, axis=axis))
        edge = diff > cfg.edge_jump * np.minimum(
            np.delete(d, -1, axis=axis), np.delete(d, 0, axis=axis)
        )
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1)
        jump |= np.pad(edge, pad)
        pad[axis] = (1, 0)
        jump |= np.pad(edge, pad)
    drop = (jump & (rng.uniform(size=d.shape) < cfg.edge_dropout)) | (
        rng.uniform(size=d.shape) < cfg.dropout
    )
    d = d + rng.normal(size=d.shape) * cfg.noise_1m * d * d
    d[~valid | drop] = 0.0
    return (np.round(d * 1000.0) / 1000.0).astype(np.float32)  # millimetres, as in the PNG


def back_project(
    depth: NDArray[np.floating[Any]], cfg: ScanConfig, row_from_camera: FloatArray
) -> FloatArray:
    """(m, 3) row-frame points of the pixels of ``depth`` (H, W) [m] that hold data."""
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(np.float64)
    intr = cfg.intrinsics()
    x = (u - intr["cx"]) * z / intr["fx"]
    y = (v - intr["cy"]) * z / intr["fy"]
    cam = np.column_stack((x, y, z))
    return cam @ row_from_camera[:3, :3].T + row_from_camera[:3, 3]


def voxel_thin(points: FloatArray, voxel: float) -> FloatArray:
    """``points`` (n, 3) with one point (the first) per cube of side ``voxel`` [m]."""
    if voxel <= 0 or points.shape[0] == 0:
        return points
    cube = np.floor(points / voxel).astype(np.int64)
    cube -= cube.min(axis=0)
    span = cube.max(axis=0) + 1
    key = (cube[:, 0] * span[1] + cube[:, 1]) * span[2] + cube[:, 2]
    _, first = np.unique(key, return_index=True)
    return points[np.sort(first)]


def _offscreen_gl() -> None:
    """Make MuJoCo's renderer use EGL (or ``$MUJOCO_GL``). mujoco reads the variable when it is
    first imported, which has usually happened already (the scene imports it): then the GL
    context class that ``mujoco.Renderer`` creates is swapped in the module it takes it from.
    That module is found through the Renderer (``mujoco.gl_context`` in mujoco 3.3,
    ``mujoco.rendering.classic.gl_context`` in 4.x), not by a path that moved; a mujoco laid
    out otherwise, with another backend already chosen, is a one-line error."""
    wanted = os.environ.setdefault("MUJOCO_GL", "egl").lower()
    if wanted in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", wanted)
    import mujoco

    source = getattr(sys.modules.get(mujoco.Renderer.__module__), "gl_context", None)
    current = getattr(source, "GLContext", getattr(mujoco, "GLContext", None))
    if wanted not in ("egl", "osmesa") or getattr(current, "__module__", "") == f"mujoco.{wanted}":
        return
    if source is None:
        raise _render_error(
            f"mujoco {mujoco.__version__} chose its GL backend when first imported and "
            f"vinespray cannot switch it to {wanted}: set MUJOCO_GL={wanted} before starting"
        )
    try:
        backend = importlib.import_module(f"mujoco.{wanted}")
    except Exception as exc:  # no libEGL / libOSMesa, or PyOpenGL without them
        raise _render_error(one_line(exc)) from None
    source.GLContext = backend.GLContext


def _render_error(why: str) -> VinesprayError:
    """The one-line error of a machine that cannot render offscreen."""
    return VinesprayError(
        f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')} ({why}); "
        "install libegl1 and libgl1-mesa-dri, or libosmesa6 and set MUJOCO_GL=osmesa"
    )


def truth_row(row: Row, cfg: ScanConfig) -> Row:
    """``row`` as the scene holds it: with the scene's canopy distance."""
    return Row(segments=row.segments, name=row.name, canopy_y=cfg.scene.canopy_y)


def iter_frames(
    row: Row, cfg: ScanConfig, *, progress: Callable[[float], None] | None = None
) -> Iterator[Frame]:
    """Render the scan of ``row`` frame by frame (a long row's frames need not all be kept)."""
    _offscreen_gl()
    import mujoco

    rng = np.random.default_rng(cfg.seed)
    spec = build_scene(row, cfg.scene, seed=cfg.seed)
    spec.visual.global_.offwidth = max(cfg.width, 64)
    spec.visual.global_.offheight = max(cfg.height, 64)
    # software rendering (llvmpipe) is slow with shadows and multisampling: a depth camera
    # needs neither
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    vehicle = spec.body("vehicle")
    names = []
    for i, hz in enumerate(cfg.heights):
        name = f"depth{i}"
        # turned +90 deg about x: looking along +y (MuJoCo cameras look along their -z), up +z
        half = math.sqrt(0.5)
        vehicle.add_camera(
            name=name,
            pos=[cfg.mast[0], cfg.mast[1], hz],
            quat=[half, half, 0.0, 0.0],
            fovy=cfg.fovy_deg,
        )
        names.append(name)
    model = spec.compile()
    model.vis.map.znear = 0.1 / max(model.stat.extent, 1e-6)
    data = mujoco.MjData(model)
    option = mujoco.MjvOption()
    option.geomgroup[ROBOT_GROUP] = 0
    option.sitegroup[:] = 0  # the robot's sites (nozzle, spray frame) are not things to see
    try:
        renderer = mujoco.Renderer(model, cfg.height, cfg.width, max_geom=model.ngeom + 100)
    except Exception as exc:  # no EGL / OSMesa: a set-up problem, said in one line
        raise _render_error(one_line(exc)) from None
    for flag in (
        mujoco.mjtRndFlag.mjRND_SHADOW,
        mujoco.mjtRndFlag.mjRND_REFLECTION,
        mujoco.mjtRndFlag.mjRND_SKYBOX,
    ):
        renderer.scene.flags[flag] = False
    base = model.joint("base_x").qposadr[0]
    xs = np.arange(row.start - cfg.lead, row.end + cfg.lead + 1e-9, cfg.frame_spacing)
    try:
        for k, xv in enumerate(xs):
            data.qpos[:] = model.key("spray").qpos if model.nkey else 0.0
            data.qpos[base] = xv
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            for name in names:
                cam_id = model.camera(name).id
                renderer.update_scene(data, camera=cam_id, scene_option=option)
                renderer.enable_depth_rendering()
                depth = np.asarray(renderer.render(), dtype=np.float64)
                renderer.disable_depth_rendering()
                color = renderer.render().copy()
                pose = np.eye(4)
                pose[:3, :3] = data.cam_xmat[cam_id].reshape(3, 3) @ CV_FROM_MJ
                pose[:3, 3] = data.cam_xpos[cam_id]
                yield (
                    Frame(
                        index=k,
                        camera=name,
                        x_vehicle=float(xv),
                        depth=_noisy(depth, cfg, rng),
                        color=color,
                        row_from_camera=pose,
                    )
                )
            if progress is not None:
                progress((k + 1) / len(xs))
    finally:
        renderer.close()


def _png(path: Path, image: NDArray[Any]) -> None:
    from PIL import Image

    from vinespray.io_util import atomic_write

    with atomic_write(path, mode="wb") as fh:
        Image.fromarray(image).save(fh, format="PNG")


def write_scan(
    row: Row,
    out: str | os.PathLike[str],
    cfg: ScanConfig | None = None,
    *,
    source: str = "",
    bag: bool = False,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Scan ``row`` and write the scan folder ``out`` (replaced as a whole when complete);
    returns the contents of scan.json."""
    from vinespray.io_util import atomic_directory
    from vinespray.perception.cloud import write_ply
    from vinespray.row.io import save_row

    cfg = cfg or ScanConfig()
    truth = truth_row(row, cfg)
    kept: list[Frame] = []  # only for the bags
    parts: list[FloatArray] = []
    with atomic_directory(out, kind="scan") as tmp:
        (tmp / "depth").mkdir()
        (tmp / "color").mkdir()
        entries = []
        for f in iter_frames(row, cfg, progress=progress):
            stem = f"{f.index:04d}_{f.camera}"
            _png(tmp / "depth" / f"{stem}.png", f.depth_mm)
            _png(tmp / "color" / f"{stem}.png", f.color)
            parts.append(voxel_thin(back_project(f.depth, cfg, f.row_from_camera), cfg.voxel))
            if bag:
                kept.append(f)
            entries.append(
                {
                    "index": f.index,
                    "camera": f.camera,
                    "t": f.index * 1.0,
                    "vehicle_x": f.x_vehicle,
                    "depth": f"depth/{stem}.png",
                    "color": f"color/{stem}.png",
                    "row_from_camera": f.row_from_camera.tolist(),
                }
            )
        cloud = voxel_thin(np.concatenate(parts), cfg.voxel) if parts else np.empty((0, 3))
        write_ply(tmp / "cloud.ply", cloud)
        save_row(
            truth,
            tmp / "truth.yaml",
            comment=f"vinespray scan: the row scanned ({source or row.name})",
        )
        meta: dict[str, Any] = {
            "format": SCAN_FORMAT,
            "version": SCAN_VERSION,
            "row": source or row.name,
            "frame": "row: x along the row [m], y from the path toward the canopy, z up",
            "camera": cfg.intrinsics(),
            "cameras": {f"depth{i}": {"height_m": h} for i, h in enumerate(cfg.heights)},
            "noise": {
                "model": "sigma = noise_1m * depth^2; dropouts at depth edges and at random",
                "noise_1m": cfg.noise_1m,
                "edge_jump": cfg.edge_jump,
                "edge_dropout": cfg.edge_dropout,
                "dropout": cfg.dropout,
                "seed": cfg.seed,
            },
            "scene": asdict(cfg.scene),
            "frames": entries,
            "cloud": {"file": "cloud.ply", "points": int(cloud.shape[0]), "voxel_m": cfg.voxel},
            "truth": {"file": "truth.yaml", "canopy_y": truth.canopy_y},
        }
        if bag:
            from vinespray.perception.bag import write_scan_bags

            bags = write_scan_bags(kept, cloud, cfg.intrinsics(), tmp)
            meta["bags"] = [p.name for p in bags]
        with (tmp / "scan.json").open("w", encoding="utf-8") as fh:
            json.dump(meta, fh, indent=1)
            fh.write("\n")
    return meta


__all__ = [
    "ScanConfig",
    "back_project",
    "voxel_thin",
    "write_scan",
]
