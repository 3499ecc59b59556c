"""Speed of the task-space QP (eq. 18) and of the task Jacobian, with baselines side by side.

The inputs are a realistic sequence: the controller's own closed loop (kinematic integration at
the control period) sweeping the spray frame up and down the canopy plane in a lawnmower pattern
(v_z = +-0.3 m/s between 0.5 and 1.5 m above the ground, the arm's x velocity alternating) while
the y and roll P-controllers and the posture task act. Every recorded (q, v_d, qdot_d) is then
solved again, timed call by call, by

* ``TaskSpaceController.solve`` (default "active_set" solver: kinematics + bounds + QP),
* the same QP stated independently with cvxpy (parameters, compiled once) and Clarabel, and
* the controller with its "clarabel" reference solver (Clarabel called directly),

and the median, p99 and max per call are printed with the ratio to the default solver. The paper
reports 0.201 ms mean for its task-space QP (BPMPD, Intel i7-10710U).

Run: ``PYTHONPATH=src python benchmarks/bench_tsc.py [--steps N] [--baseline-steps N]``
"""

from __future__ import annotations

import argparse
import functools
import gc
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np

from vinespray.control import TaskSpaceConfig, TaskSpaceController
from vinespray.robot import Gen3Sprayer


def lawnmower_inputs(arm: Gen3Sprayer, tsc: TaskSpaceController, steps: int) -> list[tuple]:
    """(q, v_d, qdot_d) of each step of a closed-loop lawnmower sweep."""
    dt = tsc.config.dt
    low, high = 0.5 - arm.mount_offset[2], 1.5 - arm.mount_offset[2]  # arm-base z [m]
    q = arm.q_preferred.copy()
    direction = 1.0
    inputs = []
    for k in range(steps):
        z = arm.spray_position(q)[2]
        if (direction > 0 and z >= high) or (direction < 0 and z <= low):
            direction = -direction
        v_x = 0.1 * np.sin(2 * np.pi * k * dt / 4.0)
        res = tsc.track(q, v_x, 0.3 * direction)
        inputs.append((q.copy(), res.v_d.copy(), res.qdot_d.copy()))
        q = q + res.qdot * dt
    return inputs


def random_inputs(arm: Gen3Sprayer, n: int, seed: int = 0) -> list[tuple]:
    """Harder inputs: random poses, task and posture velocities (bounds often active)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = np.clip(arm.q_preferred + rng.normal(0, 0.6, 7), arm.q_min + 0.06, arm.q_max - 0.06)
        out.append((q, rng.normal(0, 0.4, 4), rng.normal(0, 1.0, 7)))
    return out


def timed(fn: Callable[[], object], repeat: int = 1) -> float:
    """[s] best of ``repeat`` single calls."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        best = min(best, time.perf_counter_ns() - t0)
    return best * 1e-9


def stats(times: Sequence[float]) -> tuple[float, float, float]:
    """(median, p99, max) [ms]."""
    a = 1e3 * np.asarray(times)
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="closed-loop steps (default 3000)")
    parser.add_argument(
        "--baseline-steps", type=int, default=300, help="inputs solved by the baselines"
    )
    parser.add_argument("--hard", type=int, default=1000, help="random (hard) inputs")
    parser.add_argument("--repeat", type=int, default=3, help="best of N calls per input")
    args = parser.parse_args(argv)

    arm = Gen3Sprayer()
    tsc = TaskSpaceController(arm)
    inputs = lawnmower_inputs(arm, tsc, args.steps)

    gc.disable()
    try:
        t_jac, t_solve, statuses, iterations = [], [], [], []
        for q, v, d in inputs:
            t_jac.append(timed(functools.partial(arm.evaluate, q), args.repeat))
            t_solve.append(timed(functools.partial(tsc.solve, q, v, d), args.repeat))
            statuses.append(tsc.info.status)
            iterations.append(tsc.info.iterations)
        t_hard, hard_status = [], []
        for q, v, d in random_inputs(arm, args.hard):
            t_hard.append(timed(functools.partial(tsc.solve, q, v, d), args.repeat))
            hard_status.append((tsc.info.status, tsc.info.iterations))

        stride = max(1, len(inputs) // args.baseline_steps)
        subset = inputs[::stride][: args.baseline_steps]
        cvx = CvxpyBaseline(tsc.config.w_p)
        ref = TaskSpaceController(arm, TaskSpaceConfig(solver="clarabel"))
        t_cvx, t_ref, t_own, deviation = [], [], [], 0.0
        for q, v, d in subset:
            jac = arm.task_jacobian(q)
            lb, ub = (b.copy() for b in tsc.bounds(q))
            own = tsc.solve(q, v, d)
            scale = tsc.info.task_scale
            t_own.append(timed(functools.partial(tsc.solve, q, v, d), args.repeat))
            t_cvx.append(timed(functools.partial(cvx.solve, jac, v * scale, d, lb, ub)))
            t_ref.append(timed(functools.partial(ref.solve, q, v, d)))
            gap = np.abs(cvx.solve(jac, v * scale, d, lb, ub) - own).max()
            deviation = max(deviation, float(gap))
    finally:
        gc.enable()

    n = len(inputs)
    tracked = sum(s == "tracked" for s in statuses)
    print(f"task-space QP benchmark: {n} closed-loop lawnmower steps, dt = {tsc.config.dt} s")
    print(
        f"  statuses: {tracked} tracked exactly, {n - tracked} saturated; "
        f"steps with active bounds: {sum(i > 0 for i in iterations)}"
    )
    hard_tracked = sum(s == "tracked" for s, _ in hard_status)
    print(
        f"  random hard inputs: {hard_tracked} tracked (of which "
        f"{sum(s == 'tracked' and i > 0 for s, i in hard_status)} with active bounds), "
        f"{len(hard_status) - hard_tracked} saturated (eq. 18 fallback)"
    )
    header = f"  {'':44s}{'median':>10s}{'p99':>10s}{'max':>10s}{'ratio':>9s}"
    print(header + "   [ms]")
    med_own = stats(t_own)[0]
    rows = [
        ("Jacobian J4D (evaluate: FK + jac + roll row)", t_jac, False),
        ("solve, all steps (active_set)", t_solve, False),
        ("solve, random hard inputs (active_set)", t_hard, False),
        (f"solve, {len(subset)} baseline inputs (active_set)", t_own, True),
        ("cvxpy + Clarabel (same QP, parameters)", t_cvx, True),
        ("controller with 'clarabel' solver", t_ref, True),
    ]
    for name, times, compare in rows:
        med, p99, mx = stats(times)
        ratio = f"{med / med_own:8.1f}x" if compare else ""
        print(f"  {name:44s}{med:10.4f}{p99:10.4f}{mx:10.4f}{ratio:>9s}")
    print(f"  max |qdot - cvxpy| over the baseline inputs: {deviation:.2e} rad/s")
    print("  paper (BPMPD, i7-10710U): 0.201 ms mean per task-space QP")
    return 0


if __name__ == "__main__":
    sys.exit(main())
