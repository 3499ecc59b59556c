"""Mission speed: the example block on 1 and on 2 local worker processes.

Prints, per worker count: the mission's wall time, the median, p99 and max of the passes' own
wall times, and the speed-up over 1 worker; checks that both give the same ``mission.json``
(wall times aside). "cores used" is the passes' CPU time over the mission's wall time: how
many cores the run actually had (below the worker count on a busy machine). Both runs use worker
processes (``ProcessExecutor``), so the ratio is the
parallel gain alone. The machine's load average is printed before and after: on a shared machine
the ratio is only meaningful when nothing else runs.

    python benchmarks/bench_mission.py [--block examples/blocks/block_a/block.yaml] [--rows N]
        [--workers 1,2] [--plant kinematic]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from machine import cpu_name  # benchmarks/machine.py (run as scripts)
from vinespray.mission.block import load_block
from vinespray.mission.executors import ProcessExecutor
from vinespray.mission.mission import run_mission, strip_run

BLOCK = Path(__file__).resolve().parents[1] / "examples" / "blocks" / "block_a" / "block.yaml"


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--block", type=Path, default=BLOCK)
    parser.add_argument("--rows", type=int, help="only the first N rows of the block")
    parser.add_argument("--workers", default="1,2", help="worker counts, the first the baseline")
    parser.add_argument("--plant", default="kinematic", choices=("kinematic", "physics"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    block = load_block(args.block)
    if args.rows:
        block = dataclasses.replace(block, rows=block.rows[: args.rows])
    counts = [int(w) for w in args.workers.split(",")]
    print(
        f"# mission {block.name} ({len(block.rows)} rows) on {cpu_name()}, {os.cpu_count()} cores, "
        f"Python {sys.version.split()[0]}, numpy {np.__version__}; load average {_load()}"
    )
    print(
        f"{'workers':>7} {'passes':>6} {'wall [s]':>9} {'pass median [s]':>16} "
        f"{'pass p99 [s]':>13} {'pass max [s]':>13} {'CPU [s]':>8} {'cores used':>10} "
        f"{'speed-up':>9}"
    )
    baseline = None
    reference = None
    for n in counts:
        with tempfile.TemporaryDirectory() as tmp:
            doc = run_mission(
                block, Path(tmp) / "m", executor=ProcessExecutor(n), plant=args.plant
            ).doc
        wall = doc["run"]["wall_time_s"]
        per_pass = np.array([p["wall_s"] for p in doc["passes"]])
        cpu = sum(p["cpu_s"] for p in doc["passes"])
        baseline = baseline or wall
        print(
            f"{n:>7} {len(per_pass):>6} {wall:>9.1f} {np.median(per_pass):>16.2f} "
            f"{np.percentile(per_pass, 99):>13.2f} {per_pass.max():>13.2f} {cpu:>8.1f} "
            f"{cpu / wall:>10.2f} {baseline / wall:>8.2f}x"
        )
        if reference is None:
            reference = strip_run(doc)
        elif strip_run(doc) != reference:
            print(f"!! {n} workers gave a different mission.json")
            return 1
    print(f"# same mission.json on every worker count; load average after {_load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
