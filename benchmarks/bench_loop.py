"""Closed-loop speed: real-time factor of whole simulated rows, physics and kinematic plants.

Prints, per row and plant: simulated time, wall time, real-time factor, median and p99 of the
controller's MPC and task-space solve times, and the peak resident memory growth over the run
(a 50 m row checks that memory stays flat apart from the trajectory log itself).

    python benchmarks/bench_loop.py [--rows paper_row,long_row_50m] [--plants physics,kinematic]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import resource
import sys
from pathlib import Path

import numpy as np

from machine import cpu_name  # benchmarks/machine.py (run as scripts)
from vinespray.config import RunConfig
from vinespray.row.io import load_row
from vinespray.sim.loop import simulate

ROWS = Path(__file__).resolve().parents[1] / "examples" / "rows"


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default="paper_row,long_row_50m")
    parser.add_argument("--plants", default="physics,kinematic")
    parser.add_argument("--quick", action="store_true", help="only the paper row")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    rows = ["paper_row"] if args.quick else args.rows.split(",")
    print(
        f"# closed loop on {cpu_name()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
        f"numpy {np.__version__}"
    )
    print(
        f"{'row':<14} {'plant':<10} {'sim [s]':>8} {'wall [s]':>9} {'RTF':>7} "
        f"{'MPC med/p99 [ms]':>17} {'TSC med/p99 [ms]':>17} {'log [MB]':>9} {'RSS+ [MB]':>10}"
    )
    for name in rows:
        row = load_row(ROWS / f"{name}.yaml")
        for plant in args.plants.split(","):
            cfg = RunConfig()
            cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, plant=plant))
            before = _rss_mb()
            run = simulate(cfg, row)
            grown = _rss_mb() - before
            c = run.columns
            mpc = c["mpc_ms"][c["mpc_solved"] > 0]
            tsc = c["tsc_ms"]
            log_mb = sum(v.nbytes for v in c.values()) / 1e6
            print(
                f"{name:<14} {plant:<10} {run.sim_time_s:8.1f} {run.wall_time_s:9.2f} "
                f"{run.realtime_factor:6.1f}x "
                f"{np.median(mpc):8.3f}/{np.percentile(mpc, 99):<8.3f} "
                f"{np.median(tsc):8.3f}/{np.percentile(tsc, 99):<8.3f} "
                f"{log_mb:9.1f} {grown:10.1f}" + ("" if run.finished else "  NOT FINISHED")
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
