"""Closed-loop speed: real-time factor of whole simulated rows, physics and kinematic plants.

Prints, per row and plant: simulated time, wall time, real-time factor, median and p99 of the
controller's MPC and task-space solve times, and the peak resident memory growth over the run
(a 50 m row checks that memory stays flat apart from the trajectory log itself).

Every run is a subprocess with this tree's ``src`` first on the import path. With
``--baseline-src DIR`` the same runs are also made by the ``vinespray`` in ``DIR/src`` (e.g. a git
worktree of the previous commit), in ``--rounds`` alternating rounds so that both see the same
machine load; a run's wall time is its best over the rounds, and the table gains the baseline's
real-time factor, the ratio, and whether the two runs' trajectories are the same (largest
difference of the logged state over the run). Target (issue 11): physics plant >= 30x real time.

    python benchmarks/bench_loop.py [--rows paper_row,long_row_50m] [--plants physics,kinematic]
    python benchmarks/bench_loop.py --quick --baseline-src /tmp/base --rounds 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from machine import cpu_name  # benchmarks/machine.py (run as scripts)

HERE = Path(__file__).resolve()
ROWS = HERE.parents[1] / "examples" / "rows"
TARGET_PHYSICS_RTF = 30.0
#: logged columns compared between the code under test and the baseline (not the wall times)
STATE_COLUMNS = ("q_meas", "qdot_cmd", "v_base_cmd", "p_spray_meas", "q_true", "p_base_true")


def worker(row_name: str, plant: str, out_file: str) -> int:
    """One run of ``row_name`` on ``plant`` with the ``vinespray`` on ``sys.path``; writes its
    numbers (JSON) and logged state (npz) next to ``out_file``."""
    import dataclasses
    import logging
    import resource

    from vinespray.config import RunConfig
    from vinespray.row.io import load_row
    from vinespray.sim.loop import simulate

    def rss_mb() -> float:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    logging.basicConfig(level=logging.WARNING)
    row = load_row(ROWS / f"{row_name}.yaml")
    cfg = RunConfig()
    cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, plant=plant))
    before = rss_mb()
    run = simulate(cfg, row)
    c = run.columns
    mpc = c["mpc_ms"][c["mpc_solved"] > 0]
    result = {
        "sim_s": run.sim_time_s,
        "wall_s": run.wall_time_s,
        "mpc_ms": [float(np.median(mpc)), float(np.percentile(mpc, 99))],
        "tsc_ms": [float(np.median(c["tsc_ms"])), float(np.percentile(c["tsc_ms"], 99))],
        "log_mb": sum(v.nbytes for v in c.values()) / 1e6,
        "rss_mb": rss_mb() - before,
        "finished": bool(run.finished),
    }
    Path(out_file).write_text(json.dumps(result))
    np.savez(out_file + ".npz", **{k: c[k] for k in STATE_COLUMNS if k in c})
    return 0


def run_once(src: Path, row: str, plant: str) -> tuple[dict, dict[str, np.ndarray]]:
    """:func:`worker` in a subprocess with ``src`` first on the import path."""
    with tempfile.TemporaryDirectory() as tmp:
        out_file = os.path.join(tmp, "out.json")
        env = {**os.environ, "PYTHONPATH": str(src)}
        cmd = [sys.executable, str(HERE), "--worker", row, plant, out_file]
        subprocess.run(cmd, env=env, check=True)
        with np.load(out_file + ".npz") as data:
            return json.loads(Path(out_file).read_text()), {k: data[k] for k in data.files}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default="paper_row,long_row_50m")
    parser.add_argument("--plants", default="physics,kinematic")
    parser.add_argument("--quick", action="store_true", help="only the paper row")
    parser.add_argument(
        "--baseline-src",
        type=Path,
        default=None,
        help="a checkout of the code to compare with (its src/ is imported in a subprocess)",
    )
    parser.add_argument("--rounds", type=int, default=1, help="alternating rounds (default 1)")
    args = parser.parse_args(argv)

    import vinespray

    src = Path(vinespray.__file__).resolve().parents[1]
    trees = {"new": src}
    if args.baseline_src is not None:
        trees["base"] = args.baseline_src / "src"
    rows = ["paper_row"] if args.quick else args.rows.split(",")
    runs = [(row, plant) for row in rows for plant in args.plants.split(",")]
    best: dict[tuple[str, str, str], dict] = {}
    state: dict[tuple[str, str, str], dict[str, np.ndarray]] = {}
    for _ in range(max(1, args.rounds)):  # alternate, so that both see the same load
        for row, plant in runs:
            for name, tree in trees.items():
                result, columns = run_once(tree, row, plant)
                key = (name, row, plant)
                if key not in best or result["wall_s"] < best[key]["wall_s"]:
                    best[key] = result
                state[key] = columns

    print(
        f"# closed loop on {cpu_name()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
        f"numpy {np.__version__}; best of {max(1, args.rounds)} round(s)"
    )
    print(f"#   code under test: {src}")
    if "base" in trees:
        print(f"#   baseline:        {trees['base']}")
    header = (
        f"{'row':<14} {'plant':<10} {'sim [s]':>8} {'wall [s]':>9} {'RTF':>7} "
        f"{'MPC med/p99 [ms]':>17} {'TSC med/p99 [ms]':>17} {'log [MB]':>9} {'RSS+ [MB]':>10}"
    )
    if "base" in trees:
        header += f" {'base RTF':>9} {'ratio':>6} {'max |state - base|':>19}"
    print(header)
    met = True
    for row, plant in runs:
        r = best[("new", row, plant)]
        rtf = r["sim_s"] / r["wall_s"]
        line = (
            f"{row:<14} {plant:<10} {r['sim_s']:8.1f} {r['wall_s']:9.2f} {rtf:6.1f}x "
            f"{r['mpc_ms'][0]:8.3f}/{r['mpc_ms'][1]:<8.3f} "
            f"{r['tsc_ms'][0]:8.3f}/{r['tsc_ms'][1]:<8.3f} "
            f"{r['log_mb']:9.1f} {r['rss_mb']:10.1f}"
        )
        if "base" in trees:
            b = best[("base", row, plant)]
            base_rtf = b["sim_s"] / b["wall_s"]
            new, old = state[("new", row, plant)], state[("base", row, plant)]
            same = new.keys() == old.keys() and all(new[k].shape == old[k].shape for k in new)
            diff = (
                max(float(np.nanmax(np.abs(new[k] - old[k]), initial=0.0)) for k in new)
                if same
                else float("inf")
            )
            line += f" {base_rtf:8.1f}x {rtf / base_rtf:5.2f}x {diff:19.2e}"
        if not r["finished"]:
            line += "  NOT FINISHED"
        print(line)
        if plant == "physics":
            met = met and rtf >= TARGET_PHYSICS_RTF
    if any(plant == "physics" for _, plant in runs):
        print(
            f"target (issue 11): physics plant >= {TARGET_PHYSICS_RTF:g}x real time: "
            f"{'met' if met else 'NOT met'}"
        )
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--worker":
        sys.exit(worker(sys.argv[2], sys.argv[3], sys.argv[4]))
    raise SystemExit(main())
