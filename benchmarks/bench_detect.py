"""Speed of foliage detection on a 15 m row scanned at about one million points.

The cloud: the paper row (14.8 m, six vines), or ``--scan DIR`` (a ``vinespray scan`` folder),
with every kind of clutter of :mod:`vinespray.perception.synthetic` (sloped, bumpy ground,
trunks, posts, wires, weeds, the next row, holes, noise, outliers, missing returns). Each run
times ``detect_row`` on the whole cloud; printed: median, p99 and max wall-clock time and the
median CPU time, beside two baselines on the same points: one ``np.argsort`` of the points' x
(the least any detector that orders the points pays) and the issue's 2 s target.

Run: ``PYTHONPATH=src python benchmarks/bench_detect.py [--runs N] [--points N] [--scan DIR]``
"""

from __future__ import annotations

import argparse
import gc
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vinespray.perception import detect_row, read_cloud
from vinespray.perception.synthetic import Clutter, synthetic_cloud
from vinespray.row import load_row

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 2.0


def timed(fn: Callable[[], object], runs: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall-clock and CPU (process) times [s] of ``runs`` calls."""
    wall, cpu = [], []
    for _ in range(runs):
        gc.collect()
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return np.array(wall), np.array(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--points", type=int, default=1_000_000, help="about this many points")
    ap.add_argument("--scan", help="time a scan folder / cloud file instead")
    args = ap.parse_args()
    if args.scan:
        pts = read_cloud(args.scan)
        label = args.scan
    else:
        row = load_row(ROOT / "examples" / "rows" / "paper_row.yaml")
        clutter = Clutter(
            slope_x=0.05,
            slope_y=0.03,
            bumps=0.03,
            weeds=2000.0,
            next_row=2.2,
            holes=1,
            outliers=0.002,
            missing=0.01,
        )
        probe = synthetic_cloud(row, clutter, seed=0).shape[0]
        scale = args.points / probe
        clutter = Clutter(
            **{
                **clutter.__dict__,
                "density": clutter.density * scale,
                "ground_density": clutter.ground_density * scale,
            }
        )
        pts = synthetic_cloud(row, clutter, seed=0)
        label = "paper_row (14.8 m), all clutter"
    det = detect_row(pts)
    t, t_cpu = timed(lambda: detect_row(pts), args.runs)
    base, base_cpu = timed(lambda: np.argsort(pts[:, 0]), args.runs)
    print(f"{label}: {pts.shape[0]:,} points, {len(det.row.segments)} segments found")
    print(
        f"{'':24s} {'median [s]':>11s} {'p99 [s]':>9s} {'max [s]':>9s} {'x median':>9s} "
        f"{'CPU median [s]':>15s}"
    )
    ref = float(np.median(t))
    for name, v, c in (("detect_row", t, t_cpu), ("baseline: argsort x", base, base_cpu)):
        med = float(np.median(v))
        print(
            f"{name:24s} {med:11.3f} {np.percentile(v, 99):9.3f} {v.max():9.3f} "
            f"{med / ref:9.2f} {float(np.median(c)):15.3f}"
        )
    print(f"{'target (issue 12)':24s} {TARGET_S:11.3f} {'':9s} {'':9s} {TARGET_S / ref:9.2f}")
    print("(on a busy machine the wall clock waits for other processes; CPU time does not)")


if __name__ == "__main__":
    main()
