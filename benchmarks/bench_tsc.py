"""Speed of the task-space QP (eq. 18), beside the previous code and independent solvers.

Inputs (the same for every solver):

* *closed-loop steps*: the controller's own closed loop (kinematic integration at the control
  period) sweeping the spray frame up and down the canopy plane in a lawnmower pattern
  (v_z = +-0.3 m/s between 0.5 and 1.5 m above the ground, the arm's x velocity alternating)
  while the y and roll P-controllers and the posture task act;
* *random hard inputs*: random poses, task and posture velocities, so that bounds are active and
  many tasks cannot be tracked (the eq. 18 fallback).

Each (q, v_d, qdot_d) is solved by ``TaskSpaceController.solve`` (kinematics + bounds + QP),
timed call by call (best of ``--repeat``). The code under test runs in a subprocess with this
tree's ``src``; with ``--baseline-src DIR`` the same inputs are also solved, in a subprocess, by
the ``vinespray`` found in ``DIR/src`` (the previous code), in ``--rounds`` alternating rounds so
that both see the same machine load (a call's time is its best over the rounds). The table prints
median, p99 and max per call of both, their ratio, and the largest difference between the two
solutions. A subset is also solved by the same QP stated with cvxpy (parameters, compiled once)
+ Clarabel and by the controller's "clarabel" reference solver. The paper reports 0.201 ms mean
for its task-space QP (BPMPD, Intel i7-10710U).

The previous code (the hand-written active-set solver) is commit 21dfb83::

    git worktree add /tmp/tsc-old 21dfb83
    PYTHONPATH=src python benchmarks/bench_tsc.py --baseline-src /tmp/tsc-old

Targets (issue 11): closed-loop median within 1.5x of the previous code's; random hard inputs
<= 0.10 ms median; solutions equal to the previous code's within 1e-6 rad/s.
"""

from __future__ import annotations

import argparse
import functools
import gc
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
TARGET_RATIO = 1.5  # closed-loop median, new / previous
TARGET_HARD_MS = 0.10  # [ms] median on the random hard inputs
TARGET_DIFF = 1e-6  # [rad/s] largest |qdot_new - qdot_previous|


def lawnmower_inputs(steps: int) -> np.ndarray:
    """(steps, 18) rows (q (7), v_d (4), qdot_d (7)) of a closed-loop lawnmower sweep."""
    from vinespray.control import TaskSpaceController
    from vinespray.robot import Gen3Sprayer

    arm = Gen3Sprayer()
    tsc = TaskSpaceController(arm)
    dt = tsc.config.dt
    low, high = 0.5 - arm.mount_offset[2], 1.5 - arm.mount_offset[2]  # arm-base z [m]
    q = arm.q_preferred.copy()
    direction = 1.0
    rows = []
    for k in range(steps):
        z = arm.spray_position(q)[2]
        if (direction > 0 and z >= high) or (direction < 0 and z <= low):
            direction = -direction
        v_x = 0.1 * np.sin(2 * np.pi * k * dt / 4.0)
        res = tsc.track(q, v_x, 0.3 * direction)
        rows.append(np.concatenate((q, res.v_d, res.qdot_d)))
        q = q + res.qdot * dt
    return np.array(rows)


def random_inputs(n: int, seed: int = 0) -> np.ndarray:
    """(n, 18) random poses, task and posture velocities (bounds often active)."""
    from vinespray.robot import Gen3Sprayer

    arm = Gen3Sprayer()
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        q = np.clip(arm.q_preferred + rng.normal(0, 0.6, 7), arm.q_min + 0.06, arm.q_max - 0.06)
        rows.append(np.concatenate((q, rng.normal(0, 0.4, 4), rng.normal(0, 1.0, 7))))
    return np.array(rows)


def split(row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return row[:7], row[7:11], row[11:]


def timed(fn: Callable[[], object], repeat: int = 1) -> float:
    """[s] best of ``repeat`` single calls."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        best = min(best, time.perf_counter_ns() - t0)
    return best * 1e-9


def stats(times: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """(median, p99, max) [ms]."""
    a = 1e3 * np.asarray(times)
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def worker(inputs_file: str, out_file: str, repeat: int) -> int:
    """Solve and time every input with the ``vinespray`` on ``sys.path`` (old or new API)."""
    from vinespray.control import TaskSpaceController
    from vinespray.robot import Gen3Sprayer

    tsc = TaskSpaceController(Gen3Sprayer())
    out: dict[str, np.ndarray] = {}
    with np.load(inputs_file) as data:
        sets = {name: data[name] for name in data.files}
    gc.disable()
    try:
        for name, rows in sets.items():
            times, qdots, tracked, qp_times = [], [], [], []
            for row in rows:
                q, v, d = split(row)
                res = tsc.solve(q, v, d)
                # the previous code returned the array and kept the status in ``tsc.info``
                qdot = res if isinstance(res, np.ndarray) else res.qdot
                status = tsc.info.status if isinstance(res, np.ndarray) else res.status
                qdots.append(qdot)
                tracked.append(status == "tracked")
                best, best_qp = np.inf, np.nan
                for _ in range(repeat):
                    t0 = time.perf_counter_ns()
                    res = tsc.solve(q, v, d)
                    elapsed = (time.perf_counter_ns() - t0) * 1e-9
                    if elapsed < best:  # the QP's own time in the same call
                        best, best_qp = elapsed, getattr(res, "solve_time_s", np.nan)
                times.append(best)
                qp_times.append(best_qp)
            out[f"{name}_time"] = np.array(times)
            out[f"{name}_qdot"] = np.array(qdots)
            out[f"{name}_tracked"] = np.array(tracked)
            out[f"{name}_qp_time"] = np.array(qp_times)
    finally:
        gc.enable()
    np.savez(out_file, **out)
    return 0


def run_worker(src: Path, inputs_file: str, repeat: int) -> dict[str, np.ndarray]:
    """Run :func:`worker` in a subprocess with ``src`` first on the import path."""
    with tempfile.TemporaryDirectory() as tmp:
        out_file = os.path.join(tmp, "out.npz")
        env = {**os.environ, "PYTHONPATH": str(src)}
        cmd = [sys.executable, str(HERE), "--worker", inputs_file, out_file, str(repeat)]
        subprocess.run(cmd, env=env, check=True)
        with np.load(out_file) as data:
            return {name: data[name] for name in data.files}


class CvxpyBaseline:
    """The same two problems with cvxpy parameters (compiled once) and Clarabel."""

    def __init__(self, w_p: float) -> None:
        import cvxpy as cp

        self.cp = cp
        x = cp.Variable(7)
        self.x = x
        self.jac = cp.Parameter((4, 7))
        self.v = cp.Parameter(4)
        self.d = cp.Parameter(7)
        self.lb = cp.Parameter(7)
        self.ub = cp.Parameter(7)
        box = [x >= self.lb, x <= self.ub]
        self.exact = cp.Problem(
            cp.Minimize(cp.sum_squares(x - self.d)), [self.jac @ x == self.v, *box]
        )
        self.weighted = cp.Problem(
            cp.Minimize(cp.sum_squares(self.jac @ x - self.v) + w_p * cp.sum_squares(x - self.d)),
            box,
        )

    def solve(self, jac, v, d, lb, ub) -> np.ndarray:
        self.jac.value, self.v.value, self.d.value = jac, v, d
        self.lb.value, self.ub.value = lb, ub
        self.exact.solve(solver=self.cp.CLARABEL)
        if self.exact.status != self.cp.OPTIMAL:
            self.weighted.solve(solver=self.cp.CLARABEL)
        return np.array(self.x.value)


def independent_baselines(rows: np.ndarray, repeat: int) -> tuple[list, list, list, float]:
    """Times of the current code, cvxpy + Clarabel and the 'clarabel' solver on ``rows``, and
    the largest |qdot - cvxpy|."""
    from vinespray.control import TaskSpaceConfig, TaskSpaceController
    from vinespray.robot import Gen3Sprayer

    arm = Gen3Sprayer()
    tsc = TaskSpaceController(arm)
    cvx = CvxpyBaseline(tsc.config.w_p)
    ref = TaskSpaceController(arm, TaskSpaceConfig(solver="clarabel"))
    t_own, t_cvx, t_ref, deviation = [], [], [], 0.0
    for row in rows:
        q, v, d = split(row)
        jac = arm.task_jacobian(q)
        lb, ub = tsc.bounds(q)
        own = tsc.solve(q, v, d)
        v_scaled = v * own.task_scale
        t_own.append(timed(functools.partial(tsc.solve, q, v, d), repeat))
        t_cvx.append(timed(functools.partial(cvx.solve, jac, v_scaled, d, lb, ub)))
        t_ref.append(timed(functools.partial(ref.solve, q, v, d)))
        gap = np.abs(cvx.solve(jac, v_scaled, d, lb, ub) - own.qdot).max()
        deviation = max(deviation, float(gap))
    return t_own, t_cvx, t_ref, deviation


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="closed-loop steps (default 3000)")
    parser.add_argument("--hard", type=int, default=1000, help="random (hard) inputs")
    parser.add_argument("--repeat", type=int, default=3, help="best of N calls per input")
    parser.add_argument(
        "--baseline-src",
        type=Path,
        default=None,
        help="a checkout of the previous code (its src/ is imported in a subprocess)",
    )
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    parser.add_argument(
        "--independent", type=int, default=200, help="inputs solved by cvxpy and Clarabel"
    )
    args = parser.parse_args(argv)

    import vinespray

    src = Path(vinespray.__file__).resolve().parents[1]
    sets = {"closed_loop": lawnmower_inputs(args.steps), "hard": random_inputs(args.hard)}
    with tempfile.TemporaryDirectory() as tmp:
        inputs_file = os.path.join(tmp, "inputs.npz")
        np.savez(inputs_file, **sets)
        new: dict[str, np.ndarray] = {}
        old: dict[str, np.ndarray] = {}
        for _ in range(args.rounds):  # alternate, so that both see the same load
            for store, tree in ((new, src), (old, args.baseline_src)):
                if tree is None:
                    continue
                out = run_worker(tree / "src" if store is old else tree, inputs_file, args.repeat)
                for key, value in out.items():
                    keep = key.endswith("_time") and key in store
                    store[key] = np.minimum(store[key], value) if keep else value
    stride = max(1, args.steps // max(1, args.independent))
    t_own, t_cvx, t_ref, deviation = independent_baselines(
        sets["closed_loop"][::stride][: args.independent], args.repeat
    )

    print(
        f"task-space QP benchmark: {args.steps} closed-loop lawnmower steps, "
        f"{args.hard} random hard inputs; best of {args.repeat} calls x {args.rounds} rounds"
    )
    print(f"  code under test: {src}")
    if args.baseline_src is not None:
        print(f"  previous code:   {args.baseline_src / 'src'}")
    for name, label in (("closed_loop", "closed-loop steps"), ("hard", "random hard inputs")):
        tracked = new[f"{name}_tracked"]
        print(f"  {label}: {tracked.sum()} tracked exactly, {(~tracked).sum()} saturated (eq. 18)")
    header = f"  {'[ms] per solve (kinematics + bounds + QP)':46s}"
    header += f"{'median':>9s}{'p99':>9s}{'max':>9s}"
    if old:
        header += f"{'prev med':>10s}{'prev p99':>10s}{'prev max':>10s}{'ratio':>8s}"
    print(header)
    ratios = {}
    for name, label in (("closed_loop", "closed-loop steps"), ("hard", "random hard inputs")):
        line = f"  {label:46s}" + "".join(f"{x:9.4f}" for x in stats(new[f"{name}_time"]))
        if old:
            prev = stats(old[f"{name}_time"])
            ratios[name] = stats(new[f"{name}_time"])[0] / prev[0]
            line += "".join(f"{x:10.4f}" for x in prev) + f"{ratios[name]:7.2f}x"
        print(line)
        if np.isfinite(new[f"{name}_qp_time"]).all():
            qp = "".join(f"{x:9.4f}" for x in stats(new[f"{name}_qp_time"]))
            print(f"  {'  of which the QP (solve_time_s, one call)':46s}{qp}")
    n_ind = len(t_own)
    med_own = stats(t_own)[0]
    for label, times in (
        (f"{n_ind} closed-loop steps, code under test", t_own),
        ("  same, cvxpy + Clarabel (same QP, parameters)", t_cvx),
        ("  same, controller with 'clarabel' solver", t_ref),
    ):
        med, p99, mx = stats(times)
        print(f"  {label:46s}{med:9.4f}{p99:9.4f}{mx:9.4f}   ratio {med / med_own:6.1f}x")
    print(f"  max |qdot - cvxpy| over those {n_ind} steps: {deviation:.2e} rad/s")
    print("  paper (BPMPD, i7-10710U): 0.201 ms mean per task-space QP")

    hard_med = stats(new["hard_time"])[0]
    print("targets (issue 11):")
    print(
        f"  random hard inputs median {hard_med:.4f} ms <= {TARGET_HARD_MS} ms: "
        f"{'met' if hard_med <= TARGET_HARD_MS else 'NOT met'}"
    )
    if old:
        ratio = ratios["closed_loop"]
        print(
            f"  closed-loop median {ratio:.2f}x the previous code's <= {TARGET_RATIO}x: "
            f"{'met' if ratio <= TARGET_RATIO else 'NOT met'}"
        )
        for name in ("closed_loop", "hard"):
            diff = float(np.abs(new[f"{name}_qdot"] - old[f"{name}_qdot"]).max())
            same = int((new[f"{name}_tracked"] == old[f"{name}_tracked"]).sum())
            print(
                f"  {name}: max |qdot - previous| {diff:.2e} rad/s <= {TARGET_DIFF:g}: "
                f"{'met' if diff <= TARGET_DIFF else 'NOT met'}; same status on {same} of "
                f"{len(new[f'{name}_tracked'])}"
            )
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--worker":
        sys.exit(worker(sys.argv[2], sys.argv[3], int(sys.argv[4])))
    sys.exit(main())
