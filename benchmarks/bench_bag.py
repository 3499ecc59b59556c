"""Size and write time of a run's ROS 1 bag and MCAP file (issue 16, item 6).

Simulates an 8 m row (:data:`ROW_8M`: the segments of examples/rows/demo_row.yaml, twice) and
writes its bags as ``vinespray run --bag`` does (bz2 chunks in the bag, zstd chunks in the MCAP
file, visualisation topics at their own rates, the MPC plan on ``/vinespray/plan``), beside the
previous way (no compression, every topic at every step, no plan)::

    PYTHONPATH=src python benchmarks/bench_bag.py             # kinematic plant (about 1 min)
    PYTHONPATH=src python benchmarks/bench_bag.py --physics   # MuJoCo plant, as in the issue

Prints the sizes [MB] and write times [s] of each file (median of ``--repeat`` writes) and
their ratio to the previous way.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.config import RunConfig
from vinespray.report import bag
from vinespray.row.io import load_row
from vinespray.sim.loop import simulate

ROW_8M = """\
name: row-8m
segments:
  - x:     [0.0, 0.6, 1.2, 1.8]
    lower: [0.50, 0.45, 0.45, 0.50]
    upper: [1.20, 1.45, 1.60, 1.30]
  - x:     [3.2, 3.8, 4.4]
    lower: [0.50, 0.50, 0.50]
    upper: [1.00, 1.10, 1.00]
  - x:     [4.8, 5.4, 6.0, 6.6]
    lower: [0.50, 0.45, 0.45, 0.50]
    upper: [1.20, 1.45, 1.60, 1.30]
  - x:     [7.0, 7.5, 8.0]
    lower: [0.50, 0.50, 0.50]
    upper: [1.00, 1.10, 1.00]
"""


def _write(run: Any, out: Path, **options: Any) -> tuple[float, float, float, float]:
    """(bag MB, bag s, mcap MB, mcap s) of one write of each file."""
    t0 = time.perf_counter()
    b = bag.write_ros1_bag(run, out / "run.bag", **options.get("ros1", {}))
    t1 = time.perf_counter()
    m = bag.write_mcap(run, out / "run.mcap", **options.get("mcap", {}))
    t2 = time.perf_counter()
    sizes = b.stat().st_size / 1e6, m.stat().st_size / 1e6
    b.unlink()
    m.unlink()
    return sizes[0], t1 - t0, sizes[1], t2 - t1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--physics", action="store_true", help="the MuJoCo plant")
    parser.add_argument("--repeat", type=int, default=1, help="writes of each file")
    args = parser.parse_args()
    cfg = RunConfig()
    plant = "physics" if args.physics else "kinematic"
    cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, plant=plant))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "row_8m.yaml"
        path.write_text(ROW_8M, encoding="utf-8")
        row = load_row(path)
    t0 = time.perf_counter()
    run = simulate(cfg, row)
    print(
        f"{row.name}: {row.length:.1f} m, {plant} plant, {run.columns['t'].size} steps "
        f"({run.sim_time_s:.1f} s; simulated in {time.perf_counter() - t0:.0f} s)"
    )
    every_step = {"status_rate": np.inf, "viz_rate": 0.0, "point_rate": np.inf}
    ways = {
        "previous (no compression, every step)": {
            "ros1": {"compression": "none", **every_step},
            "mcap": {"compression": False, **every_step},
        },
        "now (bz2 / zstd, own rates, plan)": {},
        "lz4 bag (faster, larger)": {"ros1": {"compression": "lz4"}},
    }
    results: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, options in ways.items():
            writes = [_write(run, Path(tmp), **options) for _ in range(args.repeat)]
            results[name] = [statistics.median(w[i] for w in writes) for i in range(4)]
    base = results["previous (no compression, every step)"]
    print(f"{'':40s} {'bag MB':>8s} {'bag s':>7s} {'mcap MB':>8s} {'mcap s':>7s} {'total MB':>9s}")
    for name, (b_mb, b_s, m_mb, m_s) in results.items():
        total = b_mb + m_mb
        ratio = total / (base[0] + base[2])
        print(
            f"{name:40s} {b_mb:8.2f} {b_s:7.1f} {m_mb:8.2f} {m_s:7.1f} {total:9.2f} "
            f"(x{ratio:.2f} size, x{(b_s + m_s) / (base[1] + base[3]):.2f} time)"
        )


if __name__ == "__main__":
    main()
