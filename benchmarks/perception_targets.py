"""Issue 12's targets, measured end to end: scan -> detect -> spray, judged on the true row.

For each row (default: every bundled row in examples/rows/*.yaml and the tests' short row):

1. ``vinespray scan`` renders it (the MuJoCo scene with leaves, holes, trunks, posts, wires,
   weeds, uneven ground and the next row; default noise) into a scan folder (kept in --work and
   reused when it is there);
2. ``detect_row`` on the fused cloud; printed: segments found vs true, the worst start/end
   error, RMS of the lower and upper boundary errors over the true foliage, the canopy's y
   against the scene's, and the detection time;
3. the detected row is sprayed in simulation (kinematic plant, default settings, the robot's
   canopy distance set to the detected ``canopy_y``) and the deposit of that run is measured
   on the *true* row at the true canopy plane: coverage, waste, overdose (the issue's targets:
   coverage >= 98 %, waste <= 15 %), beside the same run's deposit on the detected row.

Run: ``PYTHONPATH=src python benchmarks/perception_targets.py [ROW ...] [--work DIR]
[--width 848 --height 480] [--no-spray]``
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from vinespray.perception import detect_row, read_cloud
from vinespray.perception.scan import ScanConfig, write_scan
from vinespray.row import Row, load_row

ROOT = Path(__file__).resolve().parents[1]


def boundary_report(true: Row, found: Row) -> dict[str, float]:
    """Errors of ``found`` against ``true`` [m]; ``ends`` the worst start/end error of matched
    segments (inf when the counts differ)."""
    xs = np.concatenate([np.linspace(s.start + 0.01, s.end - 0.01, 400) for s in true.segments])
    lt, ut = true.band(xs)
    ld, ud = found.band(xs)
    ok = np.isfinite(ld)
    el, eu = (ld - lt)[ok], (ud - ut)[ok]
    ends = (
        max(
            max(abs(a.start - b.start), abs(a.end - b.end))
            for a, b in zip(true.segments, found.segments, strict=True)
        )
        if len(true.segments) == len(found.segments)
        else float("inf")
    )
    return {
        "rms": float(np.sqrt(np.mean(np.concatenate((el, eu)) ** 2))),
        "rms_lower": float(np.sqrt(np.mean(el**2))),
        "rms_upper": float(np.sqrt(np.mean(eu**2))),
        "missed_share": float((~ok).mean()),
        "ends": float(ends),
    }


def spray_on(run, row: Row, canopy_y: float) -> dict[str, float]:
    """Coverage, waste and overdose of ``run``'s spray deposited on ``row`` at ``canopy_y``."""
    import dataclasses

    from vinespray.evaluation import spray_deposit

    return spray_deposit(run, truth=dataclasses.replace(row, canopy_y=canopy_y))[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="*", help="row files (default: the bundled rows)")
    ap.add_argument("--work", default="out/perception-targets", help="scan folders go here")
    ap.add_argument("--width", type=int, default=848)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--no-spray", action="store_true", help="skip the spray simulation")
    args = ap.parse_args()
    rows = [Path(r) for r in args.rows] or [
        *sorted((ROOT / "examples" / "rows").glob("*.yaml")),
        ROOT / "tests" / "data" / "short_row.yaml",
    ]
    work = Path(args.work)
    failed = False
    for path in rows:
        true = load_row(path)
        scan_dir = work / f"{path.stem}-{args.width}x{args.height}"
        cfg = ScanConfig(width=args.width, height=args.height)
        if not (scan_dir / "scan.json").exists():
            t0 = time.perf_counter()
            write_scan(true, scan_dir, cfg, source=str(path))
            print(f"{path.name}: scanned in {time.perf_counter() - t0:.0f} s -> {scan_dir}")
        pts = read_cloud(scan_dir)
        t0, c0 = time.perf_counter(), time.process_time()
        det = detect_row(pts, name=true.name)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        rep = boundary_report(true, det.row)
        ok = (
            len(det.row.segments) == len(true.segments)
            and rep["rms"] <= 0.02
            and rep["ends"] <= 0.05
        )
        print(
            f"{path.name}: {pts.shape[0]:,} points, detect {wall:.2f} s ({cpu:.2f} s CPU); "
            f"segments {len(det.row.segments)} / {len(true.segments)} true, ends within "
            f"{100 * rep['ends']:.1f} cm, boundary RMS {100 * rep['rms']:.2f} cm (lower "
            f"{100 * rep['rms_lower']:.2f}, upper {100 * rep['rms_upper']:.2f}), canopy y "
            f"{det.canopy_y:.3f} m vs {cfg.scene.canopy_y:.3f} -> {'ok' if ok else 'MISSED'}"
        )
        failed |= not ok
        if args.no_spray:
            continue
        from vinespray.config import RunConfig
        from vinespray.sim.loop import simulate

        config = RunConfig()
        config = config.replace(
            sim=dataclasses.replace(config.sim, plant="kinematic"),
            robot=dataclasses.replace(config.robot, canopy_y=det.canopy_y),
        )
        run = simulate(config, det.row)
        on_true = spray_on(run, true, cfg.scene.canopy_y)
        on_det = spray_on(run, det.row, det.canopy_y)
        good = on_true["coverage"] >= 0.98 and on_true["waste"] <= 0.15
        print(
            f"    sprayed the detected row ({run.sim_time_s:.0f} s): on the TRUE row coverage "
            f"{100 * on_true['coverage']:.1f} %, waste {100 * on_true['waste']:.1f} %, overdose "
            f"{100 * on_true['overdose']:.1f} % (on the detected row: "
            f"{100 * on_det['coverage']:.1f} %, {100 * on_det['waste']:.1f} %) -> "
            f"{'ok' if good else 'MISSED'}"
        )
        failed |= not good
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
