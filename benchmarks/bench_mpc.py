"""Benchmark of the task-space MPC solve on closed-loop sequences of QPs, beside the previous code.

The sequences (recorded once, in this process, with the code under ``src/``):

- per horizon N, the paper's MPC (``MPCConfig(horizon=N)``) in closed loop on its own nominal
  model (``x(k+1) = A x(k) + B u0``, 10 Hz) from rest, following the lawnmower reference of
  ``examples/rows/paper_row.yaml`` at 0.3 m/s;
- the QPs the controller posed to its MPC in a simulated run over the same row (kinematic plant)
  for the default run configuration (``RunConfig()``: ``COVERAGE_MPC``) and for the paper's
  set-up (``paper_config()``).

Each sequence is replayed in order on a fresh solver (warm started as in operation, reset before
each repeat) by worker processes, one per code: this code and, with ``--baseline-src``, the
previous code's ``src`` directory. Workers alternate over rounds, so both codes see the same load;
each QP's time is its best over all repeats. The table prints median, p99 and max per code, the
ratios (new / old) and the largest difference of the inputs ``u`` between the two codes' solutions.

The previous code, e.g. the commit before the MPC moved to DAQP::

    git worktree add /tmp/mpc-old 21dfb83
    python benchmarks/bench_mpc.py --baseline-src /tmp/mpc-old/src

Usage: ``python benchmarks/bench_mpc.py [--quick] [--baseline-src DIR] [--rounds R]
[--blas-threads K] [--run-only | --no-run]``. BLAS threads default to 1 (small matrix-vector
products, which BLAS threads only slow down on a 2-core machine); ``--blas-threads 0`` leaves
BLAS alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
ROW_FILE = ROOT / "examples" / "rows" / "paper_row.yaml"
HORIZONS = (10, 40, 100, 200, 400)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short sequences, fewer repeats")
    ap.add_argument("--blas-threads", type=int, default=1, help="0: leave BLAS threads alone")
    ap.add_argument("--rounds", type=int, default=5, help="alternating replays per code (quick: 1)")
    ap.add_argument(
        "--baseline-src",
        type=Path,
        default=None,
        help="the previous code's src directory (holding vinespray/), run beside this code",
    )
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--run-only", action="store_true", help="only the run configurations")
    which.add_argument("--no-run", action="store_true", help="skip the run configurations")
    # internal: one worker process replaying the sequences with the code in SRC
    ap.add_argument(
        "--worker", nargs=3, metavar=("SRC", "SEQUENCES", "OUT"), help=argparse.SUPPRESS
    )
    return ap.parse_args(argv)


ARGS = _parse(sys.argv[1:] if __name__ == "__main__" else [])
if ARGS.blas_threads > 0:  # must happen before numpy is imported
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.blas_threads)

import numpy as np  # noqa: E402

# The code whose vinespray is imported: the worker's SRC, else this checkout's.
sys.path.insert(0, str(Path(ARGS.worker[0]).resolve() if ARGS.worker else ROOT / "src"))


def machine_info() -> str:
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    return (
        f"CPU: {cpu}; cores: {os.cpu_count()}; Python {platform.python_version()}; "
        f"numpy {np.__version__}; BLAS threads: {threads}; "
        f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )


# -- the sequences ------------------------------------------------------------------------------


def nominal_sequence(horizon: int, steps: int | None) -> list[tuple[np.ndarray, np.ndarray]]:
    """The paper's MPC of horizon ``horizon`` in closed loop on its nominal model, following the
    paper row's lawnmower reference at 0.3 m/s: the QPs ``(x0, y_ref)`` in order."""
    from vinespray.mpc import MPCConfig, TaskSpaceMPC, system_matrices
    from vinespray.reference import lawnmower
    from vinespray.row.io import load_row

    ref = lawnmower(
        load_row(ROW_FILE), spray_width=0.25, height_offset=0.1, speed=0.3, start=(0.0, 0.8)
    )
    cfg = MPCConfig(horizon=horizon)
    mpc = TaskSpaceMPC(cfg)
    a, b, _ = system_matrices(cfg.dt)
    x = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
    n_steps = int(ref.duration / cfg.dt) if steps is None else steps
    problems = []
    for k in range(n_steps):
        y_ref = ref.window(k * cfg.dt, horizon, cfg.dt)
        problems.append((x.copy(), y_ref))
        x = a @ x + b @ mpc.solve(x, y_ref).u[0]
    return problems


def run_sequence(config: Any) -> tuple[list[tuple[np.ndarray, np.ndarray]], int]:
    """The QPs ``(x0, y_ref)`` the controller posed to its MPC in a simulated run of ``config``
    (a ``RunConfig``) over the paper row on the kinematic plant, in order; and the number of
    control steps of the run."""
    from vinespray.row.io import load_row
    from vinespray.sim.loop import build_simulation, run_closed_loop

    cfg = config.replace(sim=dataclasses.replace(config.sim, plant="kinematic"))
    row = load_row(ROW_FILE)
    parts, plant = build_simulation(cfg, row)
    mpc = parts.controller.mpc
    solve = mpc.solve
    problems: list[tuple[np.ndarray, np.ndarray]] = []

    def recording(x0: Any, y_ref: Any, **options: Any) -> Any:
        problems.append((np.array(x0, dtype=float), np.array(y_ref, dtype=float)))
        return solve(x0, y_ref, **options)

    mpc.solve = recording  # type: ignore[method-assign]
    run = run_closed_loop(parts, plant)
    return problems, int(run.columns["t"].size)


# -- the worker: replay with one code ------------------------------------------------------------


def replay(sequences: list[dict[str, Any]], repeats: int) -> list[dict[str, Any]]:
    """For each sequence: the best wall time [s] of ``TaskSpaceMPC.solve`` per QP over
    ``repeats`` replays (reset before each), the inputs ``u`` (first replay), whether a bound
    was active and the construction time [s]."""
    import vinespray
    from vinespray.mpc import MPCConfig, TaskSpaceMPC

    src = Path(sys.path[0])
    if src not in Path(vinespray.__file__).resolve().parents:
        raise SystemExit(f"worker: imported {vinespray.__file__}, not the code in {src}")
    out = []
    for seq in sequences:
        t = time.perf_counter()
        mpc = TaskSpaceMPC(MPCConfig(**seq["mpc"]))
        build_s = time.perf_counter() - t
        problems = seq["problems"]
        best = np.full(len(problems), np.inf)
        u = np.empty((len(problems), mpc.horizon, 3))
        active = np.zeros(len(problems), dtype=bool)
        for r in range(repeats):
            mpc.reset()
            for i, (x0, y_ref) in enumerate(problems):
                t = time.perf_counter()
                sol = mpc.solve(x0, y_ref)
                best[i] = min(best[i], time.perf_counter() - t)
                if r == 0:
                    u[i] = sol.u
                    active[i] = sol.n_active > 0
        out.append({"best": best, "u": u, "active": active, "build_s": build_s})
    return out


def worker(src: str, sequences_file: str, out_file: str) -> int:
    with open(sequences_file, "rb") as fh:
        job = pickle.load(fh)
    with open(out_file, "wb") as fh:
        pickle.dump(replay(job["sequences"], job["repeats"]), fh)
    return 0


def measure(
    sequences: list[dict[str, Any]], codes: dict[str, Path], *, rounds: int, repeats: int
) -> dict[str, list[dict[str, Any]]]:
    """Replay ``sequences`` with each code (name -> src directory) in worker processes,
    alternating over ``rounds``; per code and sequence the best time per QP over all of them."""
    results: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        seq_file = Path(tmp) / "sequences.pkl"
        seq_file.write_bytes(pickle.dumps({"sequences": sequences, "repeats": repeats}))
        for _ in range(rounds):
            for name, src in codes.items():
                out_file = Path(tmp) / f"{name}.pkl"
                cmd = [sys.executable, __file__, f"--blas-threads={ARGS.blas_threads}"]
                cmd += ["--worker", str(src), str(seq_file), str(out_file)]
                subprocess.run(cmd, check=True)
                got = pickle.loads(out_file.read_bytes())
                if name not in results:
                    results[name] = got
                    continue
                for acc, new in zip(results[name], got, strict=True):
                    acc["best"] = np.minimum(acc["best"], new["best"])
    return results


# -- the tables ----------------------------------------------------------------------------------


def ms(values: np.ndarray) -> tuple[float, float, float]:
    v = 1e3 * np.asarray(values)
    return float(np.median(v)), float(np.percentile(v, 99)), float(v.max())


def table(
    names: list[str],
    sequences: list[dict[str, Any]],
    results: dict[str, list[dict[str, Any]]],
    steps: list[int] | None = None,
) -> float:
    """Print one table (a row per sequence); the largest |du| between the codes."""
    has_old = "old" in results
    head = f"{'':<28} {'QPs':>5} {'constr.':>8} {'build s':>8} {'median ms':>10} {'p99 ms':>8}"
    head += f" {'max ms':>8}"
    if steps is not None:
        head += f" {'us/step':>8}"
    if has_old:
        head += f" | {'old median':>10} {'old p99':>8} {'old max':>8} {'median x':>9} {'p99 x':>6}"
        head += f" {'max |du|':>9}"
    print(head)
    print("-" * len(head))
    worst = 0.0
    for i, (name, seq) in enumerate(zip(names, sequences, strict=True)):
        new = results["new"][i]
        med, p99, mx = ms(new["best"])
        line = (
            f"{name:<28} {len(seq['problems']):>5} {np.mean(new['active']):>7.0%} "
            f"{new['build_s']:>8.2f} {med:>10.4f} {p99:>8.4f} {mx:>8.3f}"
        )
        if steps is not None:
            line += f" {1e6 * float(new['best'].sum()) / steps[i]:>8.2f}"
        if has_old:
            old = results["old"][i]
            o_med, o_p99, o_mx = ms(old["best"])
            du = float(np.abs(new["u"] - old["u"]).max())
            worst = max(worst, du)
            line += (
                f" | {o_med:>10.4f} {o_p99:>8.4f} {o_mx:>8.3f} {med / o_med:>8.2f}x "
                f"{p99 / o_p99:>5.2f}x {du:>9.1e}"
            )
        print(line)
    return worst


def main() -> int:
    if ARGS.worker:
        return worker(*ARGS.worker)
    quick = ARGS.quick
    from vinespray.config import RunConfig, paper_config
    from vinespray.mpc import MPCConfig

    codes = {"new": ROOT / "src"}
    if ARGS.baseline_src is not None:
        src = ARGS.baseline_src.resolve()
        if not (src / "vinespray" / "mpc").is_dir():
            print(f"--baseline-src {src}: no vinespray/mpc package there", file=sys.stderr)
            return 2
        codes["old"] = src
    rounds, repeats = (1, 1) if quick else (ARGS.rounds, 1)
    print(machine_info())
    print(
        f"codes: {', '.join(f'{k} = {v}' for k, v in codes.items())}; {rounds} round(s) of "
        f"{repeats} replay(s) each, alternating; times are each QP's best"
    )
    worst = 0.0
    if not ARGS.run_only:
        steps = 600 if quick else None
        names, seqs = [], []
        for n in HORIZONS:
            names.append(f"paper MPC, nominal, N={n}")
            seqs.append({"mpc": {"horizon": n}, "problems": nominal_sequence(n, steps)})
        print()
        print(f"Nominal closed loop of the paper's MPC over {ROW_FILE.name} (lawnmower, 0.3 m/s)")
        worst = max(worst, table(names, seqs, measure(seqs, codes, rounds=rounds, repeats=repeats)))
    if not ARGS.no_run:
        names, seqs, run_steps = [], [], []
        for name, config in (
            ("default run (COVERAGE_MPC)", RunConfig()),
            ("paper set-up (MPCConfig())", paper_config()),
        ):
            problems, n_steps = run_sequence(config)
            fields = {f.name: getattr(config.mpc, f.name) for f in dataclasses.fields(MPCConfig)}
            names.append(name)
            seqs.append({"mpc": fields, "problems": problems})
            run_steps.append(n_steps)
        print()
        print(f"QPs of a simulated run over {ROW_FILE.name} (kinematic plant), replayed in order")
        results = measure(seqs, codes, rounds=rounds, repeats=repeats)
        worst = max(worst, table(names, seqs, results, run_steps))
    print()
    print(
        "constr.: share of solves with an active bound; build: TaskSpaceMPC construction; "
        "median/p99/max: wall time of\nTaskSpaceMPC.solve, each QP's best over all replays; "
        "us/step: the QPs' total over the run's control steps;\nold: the --baseline-src code "
        "on the same QPs in the same run; median x, p99 x: new / old; max |du|: the largest\n"
        "difference of the inputs u [m/s^2] between the two codes' solutions.\n"
        "Targets (issue 11): N=40 and both runs: median <= 1.5x old, p99 <= 1x old; "
        "max |du| <= 1e-6."
    )
    if "old" in codes:
        print(f"largest |du| new vs old over every QP: {worst:.1e} m/s^2")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
