"""Benchmark of the task-space MPC solve on closed-loop sequences of QPs.

First table, the paper's MPC per horizon. The sequence: the lawnmower reference of
``examples/rows/paper_row.yaml`` at 0.3 m/s, the MPC run in closed loop on its own nominal model
(``x(k+1) = A x(k) + B u0``, 10 Hz) from rest, one solve per step, warm started as in
operation. For each horizon it prints the median, p99 and max wall time of
:meth:`TaskSpaceMPC.solve` over the sequence (repeated), what the slowest 1 % of solves are
(active-set size, share needing dual iterations), the floor (one mat-vec of the unconstrained
input gain), and for short horizons the same QPs solved by a cvxpy formulation re-solved with
Parameters (warm, Clarabel), side by side with the ratio.

Second table, the MPC of the default run configuration (``RunConfig()``: ``COVERAGE_MPC``, whose
tighter tracking makes bounds active far more often) beside the paper's set-up
(``paper_config()``): the QPs its controller actually posed in a simulated run over the same row
(kinematic plant), replayed in order on a fresh solver; median, p99, max and mean per solve, the
mean cost per control step, and the cvxpy baseline on every k-th of those QPs.

Usage: ``python benchmarks/bench_mpc.py [--quick] [--blas-threads K] [--run-only | --no-run]``.
BLAS threads default to 1: these are small matrix-vector products, which BLAS threads only slow
down on a 2-core machine (set the same in the controller's process); ``--blas-threads 0`` leaves
BLAS alone.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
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
    ap.add_argument("--no-cvxpy", action="store_true", help="skip the cvxpy baseline")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--run-only", action="store_true", help="only the run configurations")
    which.add_argument("--no-run", action="store_true", help="skip the run configurations")
    return ap.parse_args(argv)


ARGS = _parse(sys.argv[1:] if __name__ == "__main__" else [])
if ARGS.blas_threads > 0:  # must happen before numpy is imported
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.blas_threads)

import numpy as np  # noqa: E402

sys.path.insert(0, str(ROOT / "src"))
from vinespray.mpc import MPCConfig, TaskSpaceMPC, system_matrices  # noqa: E402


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


def reference_source(speed: float = 0.3):
    """``window(t0, n, dt) -> (n, 2)`` of the paper row's lawnmower reference, and its
    duration [s]. Without the reference package, a lawnmower-like stand-in (vertical strokes
    0.25 m apart between 0.5 and 1.4 m at 0.3 m/s)."""
    try:
        from vinespray.reference import lawnmower
        from vinespray.row.io import load_row

        ref = lawnmower(
            load_row(ROW_FILE), spray_width=0.25, height_offset=0.1, speed=speed, start=(0.0, 0.8)
        )
        return ref.window, ref.duration, f"lawnmower over {ROW_FILE.name}"
    except ImportError:
        pass
    width, low, high = 0.25, 0.5, 1.4
    vx, vz = [0.0], [0.8]
    x = 0.0
    for i in range(60):
        vx += [x, x + width]
        vz += [high, high] if i % 2 == 0 else [low, low]
        x += width
    verts = np.column_stack([vx, vz])
    times = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(verts, axis=0).T)) / speed])

    def window(t0: float, n: int, dt: float) -> np.ndarray:
        t = t0 + dt * np.arange(1, n + 1)
        return np.column_stack([np.interp(t, times, verts[:, 0]), np.interp(t, times, verts[:, 1])])

    return window, float(times[-1]), "built-in lawnmower-like stand-in"


def closed_loop(
    mpc: TaskSpaceMPC, window, steps: int
) -> tuple[list, np.ndarray, np.ndarray, np.ndarray]:
    """Run the MPC in closed loop on its nominal model; the QPs (x0, y_ref), solve times [s],
    active-set sizes and dual active-set iterations."""
    cfg = mpc.cfg
    a, b, _ = system_matrices(cfg.dt)
    x = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
    problems, times = [], np.empty(steps)
    active, iterations = np.empty(steps, dtype=int), np.empty(steps, dtype=int)
    mpc.reset()
    for k in range(steps):
        y_ref = window(k * cfg.dt, cfg.horizon, cfg.dt)
        sol = mpc.solve(x, y_ref)
        times[k] = sol.solve_time_s
        active[k] = sol.n_active
        iterations[k] = sol.iterations
        problems.append((x.copy(), y_ref, sol.u))
        x = a @ x + b @ sol.u[0]
    return problems, times, active, iterations


def replay(mpc: TaskSpaceMPC, problems: list, repeats: int) -> np.ndarray:
    """Wall times [s] of ``solve`` over the sequence, (repeats, steps); the warm start is reset
    before each repeat, so every repeat sees the same sequence of solves."""
    out = np.empty((repeats, len(problems)))
    for r in range(repeats):
        mpc.reset()
        for i, (x0, y_ref, _) in enumerate(problems):
            t = time.perf_counter()
            mpc.solve(x0, y_ref)
            out[r, i] = time.perf_counter() - t
    return out


def floor_time(mpc: TaskSpaceMPC, problems: list, repeats: int) -> float:
    """Median time [s] of one mat-vec of the unconstrained input gain (3N x (6 + 2N))."""
    n = mpc.horizon
    gain = np.zeros((3 * n, 6 + 2 * n))
    row = 0
    for ax in mpc._axes:
        rows = ax.gain_u.shape[0]
        gain[row : row + rows, ax.theta_cols] = ax.gain_u
        row += rows
    thetas = [np.concatenate((x0, y.reshape(-1))) for x0, y, _ in problems[:200]]
    out = []
    for _ in range(repeats):
        for th in thetas:
            t = time.perf_counter()
            gain @ th
            out.append(time.perf_counter() - t)
    return float(np.median(out))


def cvxpy_baseline(
    cfg: MPCConfig, problems: list, solver: str, *, scale: float
) -> tuple[np.ndarray, float]:
    """Wall times [s] of the sparse QP (eq. 8, hard bounds, criterion times ``scale``) in cvxpy
    with x0 and y_ref as Parameters, re-solved warm; and the largest difference of its u from
    ours [m/s^2]. (The state bounds never soften on this sequence, so it is the same QP.)"""
    import warnings

    import cvxpy as cp

    n = cfg.horizon
    a, b, c = system_matrices(cfg.dt)
    x0p = cp.Parameter(6)
    yp = cp.Parameter((n, 2))
    x = cp.Variable((n + 1, 6))
    u = cp.Variable((n, 3))
    w_x = np.array([0.0, cfg.w_arm_offset, 0, 0, 0, 0])
    cost = (
        cfg.w_track * cp.sum_squares(x[1:] @ c.T - yp)
        + cp.sum_squares(u @ np.diag(cfg.w_accel))
        + cp.sum_squares(x[1:] @ np.diag(w_x))
    )
    cons = [x[0] == x0p, x[1:] == x[:-1] @ a.T + u @ b.T]
    cons += [u >= np.array(cfg.u_min), u <= np.array(cfg.u_max)]
    for i in range(6):
        if np.isfinite(cfg.x_min[i]):
            cons.append(x[1:, i] >= cfg.x_min[i])
        if np.isfinite(cfg.x_max[i]):
            cons.append(x[1:, i] <= cfg.x_max[i])
    prob = cp.Problem(cp.Minimize(scale * cost), cons)
    times, worst = [], 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cvxpy's notes on its canonicalisation backend
        for i, (x0, y_ref, u_ours) in enumerate(problems):
            x0p.value, yp.value = x0, y_ref
            t = time.perf_counter()
            prob.solve(solver=solver, warm_start=True)
            if i:  # the first solve compiles the problem
                times.append(time.perf_counter() - t)
            if u.value is not None:
                worst = max(worst, float(np.abs(u.value - u_ours).max()))
    return np.array(times), worst


def run_problems(config: Any) -> tuple[list, int, Any]:
    """The QPs ``(x0, y_ref, u)`` the controller posed to its MPC in a simulated run of
    ``config`` (a ``RunConfig``) over the paper row on the kinematic plant, in order; the number
    of control steps; the run."""
    import dataclasses

    from vinespray.row.io import load_row
    from vinespray.sim.loop import build, run_closed_loop

    cfg = config.replace(sim=dataclasses.replace(config.sim, plant="kinematic"))
    row = load_row(ROW_FILE)
    arm, ctl, plant = build(cfg, row)
    mpc = ctl.mpc
    solve = mpc.solve
    problems: list = []

    def recording(x0: Any, y_ref: Any, **options: Any) -> Any:
        sol = solve(x0, y_ref, **options)
        problems.append((np.array(x0, dtype=float), np.array(y_ref, dtype=float), sol.u.copy()))
        return sol

    mpc.solve = recording
    run = run_closed_loop(cfg, row, arm=arm, controller=ctl, plant=plant)
    return problems, int(run.columns["t"].size), run


def run_table(quick: bool) -> None:
    """The second table: the default run configuration's MPC beside the paper's set-up."""
    from vinespray.config import RunConfig, paper_config

    repeats = 1 if quick else 5
    every = 30 if quick else 10  # the cvxpy baseline on every k-th QP
    print(
        f"QPs of a simulated run over {ROW_FILE.name} (kinematic plant), replayed in order on a "
        f"fresh solver, {repeats} repeat(s)"
    )
    head = (
        f"{'configuration':<28} {'QPs':>5} {'constr.':>8} {'median ms':>10} {'p99 ms':>8} "
        f"{'max ms':>8} {'mean ms':>8} {'us/step':>8} {'cvxpy ms (max |du|)':>21} {'ratio':>7}"
    )
    print(head)
    print("-" * len(head))
    for name, config in (
        ("default run (COVERAGE_MPC)", RunConfig()),
        ("paper set-up (MPCConfig())", paper_config()),
    ):
        problems, steps, _ = run_problems(config)
        mpc = TaskSpaceMPC(config.mpc)
        active = np.array([mpc.solve(x0, y_ref).n_active for x0, y_ref, _ in problems])
        best = replay(mpc, problems, repeats).min(axis=0)  # each QP's best of the repeats
        med, p99, mx = ms(best)
        per_step = 1e6 * float(best.sum()) / steps
        base = ratio = ""
        if not ARGS.no_cvxpy:
            cfg = config.mpc
            btimes, diff = cvxpy_baseline(
                cfg, problems[::every], "CLARABEL", scale=1.0 / cfg.w_track
            )
            bmed = ms(btimes)[0]
            base = f"{bmed:.3f} ({diff:.0e})"
            ratio = f"{bmed / med:.0f}x"
        print(
            f"{name:<28} {len(problems):>5} {np.mean(active > 0):>7.0%} {med:>10.4f} "
            f"{p99:>8.4f} {mx:>8.3f} {1e3 * best.mean():>8.4f} {per_step:>8.2f} {base:>21} "
            f"{ratio:>7}"
        )
    print()
    print(
        "constr.: share of solves with an active bound; median/p99/max/mean: wall time of "
        "TaskSpaceMPC.solve, each QP's\nbest of the repeats; us/step: the QPs' total over the "
        "run's control steps (the MPC's share of a control\nstep); cvxpy: the sparse QP with "
        f"Parameters, warm, Clarabel, on every {every}th QP: median, in brackets the largest\n"
        "difference of its u from ours [m/s^2]; ratio: cvxpy median / ours."
    )


def ms(values: np.ndarray) -> tuple[float, float, float]:
    v = 1e3 * np.asarray(values)
    return float(np.median(v)), float(np.percentile(v, 99)), float(v.max())


def main() -> int:
    quick = ARGS.quick
    print(machine_info())
    if not ARGS.run_only:
        horizon_table(quick)
    if not ARGS.no_run:
        if not ARGS.run_only:
            print()
        run_table(quick)
    return 0


def horizon_table(quick: bool) -> None:
    """The first table: the paper's MPC per horizon on its nominal closed loop."""
    window, duration, what = reference_source()
    dt = MPCConfig().dt
    steps = min(int(duration / dt), 600 if quick else 10**9)
    repeats = 1 if quick else 3
    print(f"Sequence: {what}, {duration:.1f} s; {steps} closed-loop steps, {repeats} repeat(s)")
    print()
    head = (
        f"{'N':>4} {'build s':>8} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} {'raw p99':>8} "
        f"{'floor ms':>9} {'constr.':>8} {'tail k/it':>10} {'cvxpy ms (max |du|)':>21} "
        f"{'ratio':>7}"
    )
    print(head)
    print("-" * len(head))
    for n in HORIZONS:
        cfg = MPCConfig(horizon=n)
        t = time.perf_counter()
        mpc = TaskSpaceMPC(cfg)
        build = time.perf_counter() - t
        problems, _, active, iters = closed_loop(mpc, window, steps)
        times = replay(mpc, problems, repeats)
        best = times.min(axis=0)  # each QP's best of the repeats
        med, p99, mx = ms(best)
        tail = best >= np.percentile(best, 99)
        tail_info = f"{active[tail].mean():.1f}/{np.mean(iters[tail] > 0):.0%}"
        raw_p99 = ms(times.ravel())[1]
        floor = 1e3 * floor_time(mpc, problems, repeats)
        base = ratio = ""
        if not ARGS.no_cvxpy and n <= (40 if quick else 100):
            sub = problems if n <= 40 else problems[:: max(1, len(problems) // 300)]
            # Clarabel, on the criterion scaled by 1 / W_y (it needs that to be accurate).
            btimes, diff = cvxpy_baseline(cfg, sub, "CLARABEL", scale=1.0 / cfg.w_track)
            bmed = ms(btimes)[0]
            base = f"{bmed:.3f} ({diff:.0e})"
            ratio = f"{bmed / med:.0f}x"
        print(
            f"{n:>4} {build:>8.2f} {med:>10.4f} {p99:>8.4f} {mx:>8.3f} {raw_p99:>8.4f} "
            f"{floor:>9.4f} "
            f"{np.mean(active > 0):>7.0%} {tail_info:>10} {base:>21} {ratio:>7}"
        )
    print()
    print(
        "median/p99/max: wall time of TaskSpaceMPC.solve over the sequence, each QP's best of the "
        "repeats (filters\nother processes' interruptions); raw p99: over all repeats; floor: one "
        "mat-vec of the unconstrained input gain\n(the issue's author measured 0.002 ms for N=40 "
        "on this machine type: scale by it to compare);\nconstr.: share of solves with an "
        "active bound; tail k/it: over the slowest 1 % of solves, the mean active-set\nsize and "
        "the share that needed dual active-set iterations; cvxpy: the sparse QP with Parameters, "
        "warm,\nClarabel: median, in brackets the largest difference of its u from ours [m/s^2]; "
        "ratio: cvxpy median / ours.\nTargets: N=40 median <= 0.05 "
        "ms, p99 <= 0.25 ms, >= 50x; N=400 median <= 1.5 ms."
    )


if __name__ == "__main__":
    raise SystemExit(main())
