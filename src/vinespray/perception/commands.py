"""``vinespray scan`` and ``vinespray detect``: the CLI of :mod:`vinespray.perception`."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from vinespray.errors import VinesprayError
from vinespray.perception.defaults import DEFAULT_MIN_GAP


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number [m]") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive length [m]")
    return value


def register(sub: Any) -> None:
    """Add the ``scan`` and ``detect`` sub-commands to the CLI's sub-parsers."""
    p = sub.add_parser("scan", help="scan a row with a simulated depth camera (MuJoCo)")
    p.add_argument("row", help="row description (.yaml or .csv): the scene's ground truth")
    p.add_argument("--out", required=True, help="scan folder to write (replaced when complete)")
    p.add_argument("--width", type=int, default=848, help="image width [px] (default 848)")
    p.add_argument("--height", type=int, default=480, help="image height [px] (default 480)")
    p.add_argument(
        "--frame-spacing",
        type=_positive,
        default=0.4,
        help="travel between frames [m] (default 0.4)",
    )
    p.add_argument("--seed", type=int, default=0, help="scene and noise seed (default 0)")
    p.add_argument("--no-next-row", action="store_true", help="no next row behind")
    p.add_argument(
        "--bag",
        action="store_true",
        help="also write the scan as a ROS 1 bag and MCAP (scan.bag, scan.mcap)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_scan)

    p = sub.add_parser("detect", help="detect a row's foliage in a scan -> row description")
    p.add_argument(
        "scan", help="point cloud (.ply, .pcd, .las, .laz, .xyz/.txt/.csv) or scan folder"
    )
    p.add_argument("--out", required=True, help="row file to write (.yaml, or .csv)")
    p.add_argument("--figure", help="also write a side view of the detection (PNG)")
    p.add_argument(
        "--min-gap",
        type=_positive,
        default=DEFAULT_MIN_GAP,
        help=f"foliage gaps at least this long split segments [m] (default {DEFAULT_MIN_GAP})",
    )
    p.add_argument("--transform", help="4x4 row-from-sensor matrix file (four lines of four)")
    p.add_argument("--name", default="", help="the row's name (default: the scan's file name)")
    p.set_defaults(func=cmd_detect)


def cmd_scan(args: argparse.Namespace) -> int:
    from vinespray.cli import Progress
    from vinespray.io_util import check_replaceable
    from vinespray.perception.scan import ScanConfig, write_scan
    from vinespray.perception.scene import SceneConfig
    from vinespray.row.io import load_row

    row = load_row(args.row)
    out = Path(args.out)
    check_replaceable(out, kind="scan")  # before the rendering, not after
    scene = SceneConfig(canopy_y=row.canopy_y or SceneConfig().canopy_y)
    if args.no_next_row:
        scene = dataclasses.replace(scene, next_row=0.0)
    cfg = ScanConfig(
        width=args.width,
        height=args.height,
        frame_spacing=args.frame_spacing,
        seed=args.seed,
        scene=scene,
    )
    progress = Progress(f"scanning {row.name or args.row}", enabled=not args.quiet)
    try:
        meta = write_scan(row, out, cfg, source=str(args.row), bag=args.bag, progress=progress)
    finally:
        progress.close()
    print(
        f"{args.row}: {len(meta['frames'])} frames, {meta['cloud']['points']} points "
        f"-> {out}/cloud.ply"
    )
    return 0


def _canopy_csv(detection: Any) -> str:
    lines = ["x,density,depth"]
    for x, d, w in zip(detection.x, detection.density, detection.depth, strict=True):
        lines.append(f"{float(x):.4f},{float(d):.4f},{float(w):.4f}")
    return "\n".join(lines) + "\n"


def cmd_detect(args: argparse.Namespace) -> int:
    from vinespray.io_util import atomic_write, check_writable
    from vinespray.perception.cloud import read_cloud
    from vinespray.perception.detect import detect_row
    from vinespray.row.io import save_row

    out = Path(args.out)
    if out.suffix.lower() not in (".yaml", ".yml", ".csv"):
        raise VinesprayError(f"--out {out}: expected a .yaml or .csv row file")
    for flag, given in (("--out", out), ("--figure", args.figure)):
        if given:  # before anything is written: all of them or none
            check_writable(given)
            if Path(given).is_dir():
                raise VinesprayError(f"{flag} {given}: is a folder, expected a file name")
    if args.figure and Path(args.figure).suffix.lower() != ".png":
        raise VinesprayError(f"--figure {args.figure}: expected a .png file name (it is a PNG)")
    points = read_cloud(args.scan, transform=args.transform)
    name = args.name or Path(args.scan).stem
    detection = detect_row(points, min_gap=args.min_gap, name=name)
    row = detection.row
    comment = (
        f"vinespray row file: detected by `vinespray detect` from {args.scan}"
        f"{' with --transform ' + args.transform if args.transform else ''}, "
        f"min_gap {args.min_gap} m; {detection.n_points} points, {detection.n_foliage} foliage.\n"
        "x [m] along the row, lower/upper [m] foliage boundaries above the ground; canopy_y [m]"
        " the foliage's near face from the path.\n"
        f"Per-slice density and depth: {out.with_suffix('').name}.canopy.csv"
    )
    save_row(row, out, comment=comment)
    with atomic_write(out.with_name(out.with_suffix("").name + ".canopy.csv")) as fh:
        fh.write(_canopy_csv(detection))
    if args.figure:
        from vinespray.perception.figure import write_detection_figure

        write_detection_figure(args.figure, points, detection)
    print(
        f"{args.scan}: {len(row.segments)} segment(s), {row.length:.2f} m, foliage "
        f"{row.z_min:.2f}-{row.z_max:.2f} m, canopy at y = {detection.canopy_y:.3f} m -> {out}"
    )
    return 0


__all__ = ["register"]
