"""Render the mobile manipulator in its spraying pose beside a vine row to a PNG.

The robot is the package's own MJCF (``vinespray.robot``); the row's foliage band is drawn at the
canopy plane as thin green boxes following its lower and upper boundaries, the spray as a
translucent stick from the nozzle to the spray frame. Uses MuJoCo's offscreen renderer (headless:
``MUJOCO_GL=egl``, the default here, or ``osmesa``).

Run: ``PYTHONPATH=src python tools/render_robot.py [--row examples/rows/demo_row.yaml]
[--out docs/img/robot.png] [--base-x 0.9]``
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # (after MUJOCO_GL is set)
import numpy as np
from PIL import Image

from vinespray.io_util import atomic_write
from vinespray.robot import KEY_SPRAY, SPRAY_SITE, Gen3Sprayer, RobotConfig, build_spec
from vinespray.row import load_row

ROOT = Path(__file__).resolve().parents[1]
FOLIAGE_DEPTH = 0.35  # [m] thickness of the drawn foliage band behind the canopy plane
SLICE = 0.05  # [m] width of one foliage box along the row


def add_row(spec: mujoco.MjSpec, row, canopy_y: float) -> None:
    """Foliage boxes, trunks and the trellis wire of ``row`` at world y = ``canopy_y``."""
    world = spec.worldbody
    y = canopy_y + FOLIAGE_DEPTH / 2
    for k, seg in enumerate(row.segments):
        edges = np.arange(seg.start, seg.end + 1e-9, SLICE)
        if edges[-1] < seg.end:
            edges = np.append(edges, seg.end)
        for i, (x0, x1) in enumerate(itertools.pairwise(edges)):
            xm = 0.5 * (x0 + x1)
            lo, hi = float(seg.lower_at(xm)), float(seg.upper_at(xm))
            world.add_geom(
                name=f"leaves_{k}_{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[xm, y, 0.5 * (lo + hi)],
                size=[0.5 * (x1 - x0), FOLIAGE_DEPTH / 2, 0.5 * (hi - lo)],
                rgba=[0.24, 0.50, 0.17, 1.0],
                contype=0,
                conaffinity=0,
            )
        for j, xt in enumerate(np.linspace(seg.start + 0.1, seg.end - 0.1, 3)):
            world.add_geom(
                name=f"trunk_{k}_{j}",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[xt, y, 0.0, xt, y, float(seg.lower_at(xt))],
                size=[0.025, 0, 0],
                rgba=[0.40, 0.27, 0.15, 1.0],
                contype=0,
                conaffinity=0,
            )
    x_end = row.segments[-1].end
    world.add_geom(
        name="wire",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[row.segments[0].start - 0.3, y, 0.45, x_end + 0.3, y, 0.45],
        size=[0.004, 0, 0],
        rgba=[0.5, 0.5, 0.5, 1.0],
        contype=0,
        conaffinity=0,
    )
    for i, xp in enumerate((row.segments[0].start - 0.3, x_end + 0.3)):
        world.add_geom(
            name=f"post_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[xp, y, 0.9],
            size=[0.03, 0.03, 0.9],
            rgba=[0.55, 0.42, 0.28, 1.0],
            contype=0,
            conaffinity=0,
        )


def add_spray(spec: mujoco.MjSpec, spray_distance: float) -> None:
    """A translucent spray jet from the nozzle along its axis and its footprint at the canopy."""
    nozzle = spec.body("nozzle")
    nozzle.add_geom(
        name="jet",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0, 0, 0.02, 0, 0, spray_distance],
        size=[0.03, 0, 0],
        rgba=[0.55, 0.75, 1.0, 0.35],
        contype=0,
        conaffinity=0,
    )
    nozzle.add_geom(
        name="footprint",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        pos=[0, 0, spray_distance],
        size=[0.12, 0.004, 0],
        rgba=[0.55, 0.75, 1.0, 0.55],
        contype=0,
        conaffinity=0,
    )


def render(row_path: Path, out: Path, *, base_x: float, width: int, height: int) -> None:
    config = RobotConfig()
    arm = Gen3Sprayer(config)
    spec = build_spec(config)
    row = load_row(row_path)
    add_row(spec, row, config.canopy_y)
    add_spray(spec, config.sprayer.spray_distance)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(KEY_SPRAY).id)
    data.qpos[0] = base_x
    mujoco.mj_forward(model, data)
    p_spray = data.site_xpos[model.site(SPRAY_SITE).id]
    expected = arm.spray_pose_world(arm.q_preferred, base_x)[:3, 3]
    if not np.allclose(p_spray, expected, atol=1e-9):
        raise SystemExit("the rendered model does not match vinespray.robot's kinematics")

    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = [base_x + 1.15, 0.5, 0.82]
    camera.distance = 3.8
    camera.azimuth = 97.0
    camera.elevation = -13.0
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera)
        pixels = renderer.render()
    image = Image.fromarray(pixels).quantize(colors=192, method=Image.Quantize.MEDIANCUT)
    with atomic_write(out, mode="wb") as fh:
        image.save(fh, format="PNG", optimize=True)
    size_kb = out.stat().st_size / 1024
    print(f"wrote {out} ({size_kb:.0f} kB), spray frame at {np.round(p_spray, 3)} m (world)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--row", type=Path, default=ROOT / "examples/rows/demo_row.yaml")
    parser.add_argument("--out", type=Path, default=ROOT / "docs/img/robot.png")
    parser.add_argument("--base-x", type=float, default=0.9, help="vehicle position [m]")
    parser.add_argument("--width", type=int, default=1200)
    parser.add_argument("--height", type=int, default=660)
    args = parser.parse_args(argv)
    render(args.row, args.out, base_x=args.base_x, width=args.width, height=args.height)
    return 0


if __name__ == "__main__":
    sys.exit(main())
