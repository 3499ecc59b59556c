"""Task-space MPC: the condensed QPs solved by DAQP against an independent solve.

The reference is the sparse QP written directly from the paper's equations (2-12): states and
inputs as variables, the dynamics as equality constraints, solved by cvxpy + Clarabel with tight
tolerances. Both solutions are scored by one cost function written here from eq. 8.
"""

from __future__ import annotations

import math
from typing import Any

import cvxpy as cp
import numpy as np
import pytest

from vinespray.errors import ConfigError, SolverError, VinesprayError
from vinespray.mpc import (
    FIGURE5_WEIGHT_SETS,
    MPCConfig,
    MPCInputError,
    SolveStatus,
    TaskSpaceMPC,
)
from vinespray.schema import from_mapping

INF = math.inf


# -- the paper's model, written out independently ---------------------------------------------


def paper_abc(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = np.eye(6)
    a[0, 3] = a[1, 4] = a[2, 5] = dt
    b = np.zeros((6, 3))
    b[0, 0] = b[1, 1] = b[2, 2] = dt * dt / 2
    b[3, 0] = b[4, 1] = b[5, 2] = dt
    c = np.array([[1.0, 1.0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0]])
    return a, b, c


def paper_cost(cfg: MPCConfig, x: np.ndarray, u: np.ndarray, y_ref: np.ndarray) -> float:
    """Eq. 8 over x(1..N), y(1..N), u(0..N-1); weights inside the norms."""
    _, _, c = paper_abc(cfg.dt)
    y = x[1:] @ c.T
    w_x = np.array([0.0, cfg.w_arm_offset, 0, 0, 0, 0])
    return float(
        cfg.w_track * np.sum((y - y_ref) ** 2)
        + np.sum((u * np.array(cfg.w_accel)) ** 2)
        + np.sum((x[1:] * w_x) ** 2)
    )


def state_violation(cfg: MPCConfig, x: np.ndarray) -> np.ndarray:
    """(N, 6) how far x(1..N) lies outside the state bounds (0 inside)."""
    lo, hi = np.array(cfg.x_min), np.array(cfg.x_max)
    return np.maximum(0.0, np.maximum(lo - x[1:], x[1:] - hi))


def input_violation(cfg: MPCConfig, u: np.ndarray) -> float:
    lo, hi = np.array(cfg.u_min), np.array(cfg.u_max)
    return float(np.max(np.maximum(0.0, np.maximum(lo - u, u - hi))))


def reference_solve(
    cfg: MPCConfig, x0: np.ndarray, y_ref: np.ndarray, *, soft: bool
) -> tuple[str, np.ndarray, np.ndarray]:
    """The sparse QP of eq. 8 (soft: state bounds with L1-penalised slacks) by Clarabel."""
    n = cfg.horizon
    a, b, c = paper_abc(cfg.dt)
    x = cp.Variable((n + 1, 6))
    u = cp.Variable((n, 3))
    cons = [x[0] == x0, x[1:] == x[:-1] @ a.T + u @ b.T]
    w_x = np.array([0.0, cfg.w_arm_offset, 0, 0, 0, 0])
    cost = (
        cfg.w_track * cp.sum_squares(x[1:] @ c.T - y_ref)
        + cp.sum_squares(u @ np.diag(cfg.w_accel))
        + cp.sum_squares(x[1:] @ np.diag(w_x))
    )
    for i in range(3):
        if math.isfinite(cfg.u_min[i]):
            cons.append(u[:, i] >= cfg.u_min[i])
        if math.isfinite(cfg.u_max[i]):
            cons.append(u[:, i] <= cfg.u_max[i])
    slack = cp.Variable((n, 6), nonneg=True)
    for i in range(6):
        s_i = slack[:, i] if soft else 0.0
        if math.isfinite(cfg.x_min[i]):
            cons.append(x[1:, i] >= cfg.x_min[i] - s_i)
        if math.isfinite(cfg.x_max[i]):
            cons.append(x[1:, i] <= cfg.x_max[i] + s_i)
    if soft:
        cost = cost + cfg.state_penalty * cp.sum(slack)
    # Scaled by 1 / W_y, which Clarabel needs to reach these tolerances.
    prob = cp.Problem(cp.Minimize(cost / max(cfg.w_track, 1.0)), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    return prob.status, x.value, u.value


# -- problem generators ------------------------------------------------------------------------


def random_problem(
    rng: np.random.Generator, n: int, dt: float, kind: str
) -> tuple[np.ndarray, np.ndarray]:
    """x0 inside the default bounds and a reference; ``kind`` sets how hard it pushes."""
    x0 = np.array(
        [
            rng.uniform(-2, 2),
            rng.uniform(-0.3, 0.3),
            rng.uniform(0.2, 1.9),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
        ]
    )
    t = dt * np.arange(1, n + 1)
    if kind == "smooth":  # lawnmower-like: 0.3 m/s along the row, strokes up and down
        x0[1] *= 0.3
        x0[3:] *= 0.3
        r_x = x0[0] + x0[1] + 0.3 * t + 0.05 * np.sin(4 * t)
        r_z = x0[2] + 0.3 * np.sin(2 * t)
    elif kind == "jump":  # large steps: saturates inputs, velocities and the arm offset
        r_x = np.full(n, x0[0] + x0[1] + rng.choice([-1, 1]) * rng.uniform(1.0, 4.0))
        r_z = np.full(n, rng.uniform(-0.5, 2.6))
    else:  # "edge": state near its bounds, moving outwards (it cannot stop in time: the hard
        # bounds are infeasible and the solution softens them), reference beyond them
        x0[1] = 0.29 * rng.choice([-1, 1])
        x0[4] = 0.49 * np.sign(x0[1])
        x0[2] = rng.choice([0.21, 1.89])
        x0[5] = 0.45 * (1 if x0[2] > 1 else -1)
        r_x = x0[0] + x0[1] + rng.uniform(-2, 2) + rng.uniform(-1, 1) * t
        r_z = np.full(n, 2.2 if x0[2] > 1 else 0.0)
    return x0, np.stack([r_x, r_z], axis=1)


def assert_matches_reference(
    cfg: MPCConfig,
    x0: np.ndarray,
    y_ref: np.ndarray,
    *,
    soft: bool,
    rel: float = 1e-6,
    solution: Any = None,
) -> Any:
    """Check ``solution`` (default: a cold solve of a fresh solver) against cvxpy + Clarabel."""
    sol = TaskSpaceMPC(cfg).solve(x0, y_ref) if solution is None else solution
    status, x_ref, u_ref = reference_solve(cfg, x0, y_ref, soft=soft)
    assert status == cp.OPTIMAL
    a, b, c = paper_abc(cfg.dt)
    # Shapes, initial state, dynamics and outputs of our solution.
    n = cfg.horizon
    assert sol.u.shape == (n, 3) and sol.x.shape == (n + 1, 6) and sol.y.shape == (n, 2)
    np.testing.assert_array_equal(sol.x[0], x0)
    np.testing.assert_allclose(sol.x[1:], sol.x[:-1] @ a.T + sol.u @ b.T, atol=1e-9, rtol=0)
    np.testing.assert_allclose(sol.y, sol.x[1:] @ c.T, atol=1e-12, rtol=0)
    # Constraints: inputs hard; states hard unless softened (then reported by slack_max).
    assert input_violation(cfg, sol.u) <= 1e-6
    viol = state_violation(cfg, sol.x)
    if not soft:
        assert viol.max() <= 1e-6
    assert sol.slack_max == pytest.approx(viol.max(), abs=1e-6)
    # The objective: same shared function for both, penalty included when soft.
    penalty = cfg.state_penalty if soft else 0.0
    ours = paper_cost(cfg, sol.x, sol.u, y_ref) + penalty * viol.sum()
    theirs = paper_cost(cfg, x_ref, u_ref, y_ref) + penalty * state_violation(cfg, x_ref).sum()
    assert abs(ours - theirs) <= rel * max(1.0, abs(theirs)), (ours, theirs)
    assert sol.objective == pytest.approx(paper_cost(cfg, sol.x, sol.u, y_ref), rel=1e-12)
    for arr in (sol.u, sol.x, sol.y):  # a record of the solve: read-only
        with pytest.raises(ValueError, match="read-only"):
            arr[0, 0] = 1.0
    return sol


# -- configuration -----------------------------------------------------------------------------


def test_config_defaults_are_the_papers() -> None:
    cfg = MPCConfig()
    assert (cfg.horizon, cfg.dt, cfg.w_track) == (40, 0.1, 800.0)
    assert cfg.w_accel == (80.0, 8.0, 8.0) and cfg.w_arm_offset == 1.0
    assert cfg.x_min == (-INF, -0.3, 0.2, -0.5, -0.5, -0.5)
    assert cfg.x_max == (INF, 0.3, 1.9, 0.5, 0.5, 0.5)
    assert cfg.u_min == (-0.3, -1.5, -1.5) and cfg.u_max == (0.3, 1.5, 1.5)
    assert all(isinstance(v, float) for v in cfg.x_min + cfg.u_max + cfg.w_accel)


def test_figure5_presets_are_table1() -> None:
    a, b, c = (MPCConfig.figure5(k) for k in "abc")
    assert (a.w_track, a.w_accel, a.w_arm_offset) == (800.0, (800.0, 4.0, 4.0), 0.5)
    assert (b.w_track, b.w_accel, b.w_arm_offset) == (800.0, (80.0, 8.0, 8.0), 1.0)
    assert (c.w_track, c.w_accel, c.w_arm_offset) == (800.0, (8.0, 16.0, 16.0), 2.0)
    assert MPCConfig.figure5("b", horizon=7).horizon == 7
    assert set(FIGURE5_WEIGHT_SETS) == {"a", "b", "c"}
    with pytest.raises(ConfigError, match="'d'"):
        MPCConfig.figure5("d")


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"horizon": 0}, "horizon"),
        ({"horizon": 2.0}, "horizon"),
        ({"horizon": True}, "horizon"),
        ({"dt": 0.0}, "dt"),
        ({"dt": INF}, "dt"),
        ({"w_track": -1.0}, "w_track"),
        ({"w_track": math.nan}, "w_track"),
        ({"w_arm_offset": -0.1}, "w_arm_offset"),
        ({"w_accel": (80.0, 0.0, 8.0)}, "w_accel[1]"),
        ({"w_accel": (80.0, 8.0)}, "w_accel"),
        ({"w_accel": (80.0, 8.0, INF)}, "w_accel[2]"),
        ({"x_min": (-INF, 0.4, 0.2, -0.5, -0.5, -0.5)}, "x_max[1]"),
        ({"x_min": (-INF, -0.3, math.nan, -0.5, -0.5, -0.5)}, "x_min[2]"),
        ({"x_max": (INF, 0.3, 1.9, 0.5, 0.5, -INF)}, "x_max[5]"),
        ({"u_min": (0.3, -1.5, -1.5)}, "u_max[0]"),
        ({"u_min": (INF, -1.5, -1.5)}, "u_min[0]"),
        ({"state_penalty": 0.0}, "state_penalty"),
        ({"max_iter": 0}, "max_iter"),
    ],
)
def test_config_rejects_bad_values(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ConfigError) as info:
        MPCConfig(**changes)
    assert str(info.value).startswith(field)


def test_config_from_mapping_accepts_inf_and_rejects_unknown_keys() -> None:
    cfg = from_mapping(MPCConfig, {"horizon": 12, "x_max": [".inf", 0.3, 1.9, 0.5, 0.5, 0.5]})
    assert cfg.horizon == 12 and cfg.x_max[0] == INF
    with pytest.raises(ConfigError, match="horizn"):
        from_mapping(MPCConfig, {"horizn": 12})
    assert MPCConfig().replace(horizon=3).horizon == 3


# -- hand-worked cases -------------------------------------------------------------------------


def test_one_step_unconstrained_closed_form() -> None:
    """N = 1, no active bound: each axis is a small least-squares problem solved by hand."""
    dt = 0.1
    cfg = MPCConfig(horizon=1, dt=dt, w_track=800.0, w_accel=(80.0, 8.0, 8.0), w_arm_offset=1.0)
    x0 = np.array([1.0, 0.05, 1.0, 0.1, 0.0, 0.1])
    y_ref = np.array([[1.07, 1.02]])
    sol = TaskSpaceMPC(cfg).solve(x0, y_ref)
    h = dt * dt / 2
    # z axis: min 800 (z1 - r)^2 + 64 a^2, z1 = 1 + 0.01 + h a  =>  a = -800 h e0 / (800 h^2 + 64)
    e0 = x0[2] + dt * x0[5] - y_ref[0, 1]
    a_z = -800 * h * e0 / (800 * h * h + 64)
    assert sol.u[0, 2] == pytest.approx(a_z, rel=1e-12)
    # x axis: e = pB1 + pA1 - r = e0 + h (aB + aA); pA1 = pA0 + h aA.
    # Normal equations of 800 e^2 + 6400 aB^2 + 64 aA^2 + 1 * pA1^2.
    ex = x0[0] + x0[1] + dt * (x0[3] + x0[4]) - y_ref[0, 0]
    pa = x0[1] + dt * x0[4]
    m = np.array([[800 * h * h + 6400, 800 * h * h], [800 * h * h, 800 * h * h + 64 + h * h]])
    rhs = -np.array([800 * h * ex, 800 * h * ex + h * pa])
    a_b, a_a = np.linalg.solve(m, rhs)
    np.testing.assert_allclose(sol.u[0, :2], [a_b, a_a], rtol=1e-12)
    assert sol.n_active == 0 and sol.iterations == 0 and sol.found
    np.testing.assert_allclose(sol.x[1], paper_abc(dt)[0] @ x0 + paper_abc(dt)[1] @ sol.u[0])


def test_one_step_with_active_input_bound() -> None:
    """N = 1, z axis with a cheap input: the closed form (2 / 0.03 m/s^2) is clipped."""
    cfg = MPCConfig(horizon=1, w_accel=(80.0, 8.0, 0.1))
    x0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    sol = TaskSpaceMPC(cfg).solve(x0, np.array([[0.0, 1.5]]))
    assert sol.u[0, 2] == pytest.approx(1.5, abs=1e-12)
    assert sol.dual_u[0, 2] < 0  # raising u_max lowers the cost
    assert sol.u[0, 0] == pytest.approx(0.0, abs=1e-15) and sol.dual_u[0, 0] == 0


# -- against the independent sparse formulation ------------------------------------------------


CASES = [
    (n, label, kind, seed)
    for seed, (n, label, kind) in enumerate(
        [
            (1, "b", "jump"),
            (3, "a", "edge"),
            (5, "c", "jump"),
            (10, "b", "smooth"),
            (10, "a", "edge"),
            (17, "c", "jump"),
            (25, "b", "jump"),
            (40, "b", "smooth"),
            (40, "a", "jump"),
            (40, "c", "edge"),
            (40, "b", "edge"),
            (60, "c", "smooth"),
            (60, "b", "jump"),
        ]
    )
]


@pytest.mark.parametrize(("n", "label", "kind", "seed"), CASES)
def test_matches_independent_qp(n: int, label: str, kind: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    cfg = MPCConfig.figure5(label, horizon=n)
    x0, y_ref = random_problem(rng, n, cfg.dt, kind)
    soft = kind == "edge"
    sol = assert_matches_reference(cfg, x0, y_ref, soft=soft)
    assert (sol.slack_max > 0.0) == soft
    if kind == "jump" and n >= 17:
        assert sol.n_active >= 10  # the cases meant to have many active bounds do


def test_many_active_bounds_and_custom_bounds() -> None:
    """Asymmetric, tight bounds (including p_Bx bounded and u_min = 0 for the base)."""
    cfg = MPCConfig(
        horizon=30,
        x_min=(-0.2, -0.1, 0.5, 0.0, -0.2, -0.3),
        x_max=(1.0, 0.25, 1.2, 0.4, 0.2, 0.3),
        u_min=(0.0, -1.0, -0.5),
        u_max=(0.2, 0.8, 1.5),
    )
    x0 = np.array([0.0, 0.0, 0.8, 0.1, 0.0, 0.0])
    t = cfg.dt * np.arange(1, 31)
    y_ref = np.stack([2.0 + 0 * t, 0.8 + 0.6 * np.sign(np.sin(3 * t))], axis=1)
    sol = assert_matches_reference(cfg, x0, y_ref, soft=False)
    assert sol.n_active >= 15
    # A bound with a multiplier holds with equality: raising a lower bound costs (dual > 0),
    # raising an upper bound saves (dual < 0).
    lower, upper = sol.dual_x > 0, sol.dual_x < 0
    assert (lower | upper).sum() >= 5
    lo, hi = np.broadcast_to(cfg.x_min, lower.shape), np.broadcast_to(cfg.x_max, upper.shape)
    np.testing.assert_allclose(sol.x[1:][lower], lo[lower], atol=1e-9)
    np.testing.assert_allclose(sol.x[1:][upper], hi[upper], atol=1e-9)


def test_equality_bound_and_dependent_active_rows() -> None:
    """v_Sz held at 0 (x_min = x_max) and a base that may not reverse (a_Bx >= 0, v_Bx >= 0)
    while the reference goes backwards: many active rows are linearly dependent
    (v(k+1) = v(k) + T a(k) with all three on a bound). Cold and warm solves agree with the
    independent QP."""
    inf = INF
    cfg = MPCConfig(
        horizon=30,
        u_min=(0.0, -1.5, -1.5),
        x_min=(-inf, -0.3, 0.2, 0.0, -0.5, 0.0),
        x_max=(inf, 0.3, 1.9, 0.2, 0.5, 0.0),
    )
    x0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    t = cfg.dt * np.arange(1, 31)
    y_ref = np.stack([-0.5 - 0.2 * t + 0.5 * (t > 1.5) * (t - 1.5), 1.3 + 0 * t], axis=1)
    sol = assert_matches_reference(cfg, x0, y_ref, soft=False)
    np.testing.assert_allclose(sol.x[:, 2], 1.0, atol=1e-9)  # the height cannot move
    assert np.all(sol.u[:, 0] >= -1e-12) and sol.n_active >= 40
    mpc = TaskSpaceMPC(cfg)
    cold = mpc.solve(x0, y_ref, warm_start=False)
    again = mpc.solve(x0, y_ref)  # warm, from the (shifted) previous set
    np.testing.assert_allclose(again.u, cold.u, atol=1e-9)
    np.testing.assert_allclose(cold.u, sol.u, atol=1e-9)


def test_unbounded_config_is_the_least_squares_solution() -> None:
    cfg = MPCConfig(
        horizon=12,
        x_min=(-INF,) * 6,
        x_max=(INF,) * 6,
        u_min=(-INF,) * 3,
        u_max=(INF,) * 3,
    )
    rng = np.random.default_rng(5)
    x0, y_ref = random_problem(rng, 12, cfg.dt, "jump")
    sol = assert_matches_reference(cfg, x0, y_ref, soft=False)
    assert sol.n_active == 0


def test_input_bounds_only() -> None:
    """No state bound at all: DAQP sees the inputs' simple bounds only."""
    cfg = MPCConfig(horizon=10, x_min=(-INF,) * 6, x_max=(INF,) * 6)
    x0 = np.zeros(6)
    sol = assert_matches_reference(cfg, x0, np.tile([5.0, 3.0], (10, 1)), soft=False)
    assert sol.n_active >= 10 and np.abs(sol.u).max() == pytest.approx(1.5)


@pytest.mark.parametrize("seed", range(3))
def test_measured_state_outside_bounds_is_softened(seed: int) -> None:
    """x0 beyond the arm offset, height and velocity bounds: still a solution, equal to the
    L1-softened QP solved independently, and the violation is reported."""
    rng = np.random.default_rng(seed)
    cfg = MPCConfig(horizon=20)
    x0 = np.array([0.0, 0.36, 1.95, 0.6, 0.55, 0.3]) * rng.choice([1, -1], size=6)
    x0[2] = abs(x0[2])
    y_ref = np.stack([np.linspace(0, 0.6, 20), np.full(20, 1.5)], axis=1)
    sol = assert_matches_reference(cfg, x0, y_ref, soft=True)
    assert sol.found and sol.slack_max > 0.01
    assert np.isclose(np.abs(sol.dual_x), cfg.state_penalty).any()  # softened
    # The penalty is exact: the softened rows are as few and as small as the dynamics allow, so
    # the arm offset comes back inside its bound within the horizon.
    assert abs(sol.x[-1, 1]) <= 0.3 + 1e-9


def test_hard_state_bounds_infeasible_raise_with_problem() -> None:
    cfg = MPCConfig(horizon=10, state_penalty=INF)
    x0 = np.array([0.0, 0.35, 1.0, 0.0, 0.0, 0.0])
    y_ref = np.tile([0.0, 1.0], (10, 1))
    mpc = TaskSpaceMPC(cfg)
    with pytest.raises(SolverError) as info:
        mpc.solve(x0, y_ref)
    assert info.value.problem["status"] == "infeasible"
    np.testing.assert_array_equal(info.value.problem["x0"], x0)
    np.testing.assert_array_equal(info.value.problem["y_ref"], y_ref)
    sol = mpc.solve(x0, y_ref, check=False)
    assert not sol.found and sol.status is SolveStatus.INFEASIBLE


def test_hard_state_bounds_feasible_match_soft() -> None:
    rng = np.random.default_rng(11)
    hard = MPCConfig(horizon=30, state_penalty=INF)
    x0, y_ref = random_problem(rng, 30, hard.dt, "jump")
    a = TaskSpaceMPC(hard).solve(x0, y_ref)
    b = TaskSpaceMPC(MPCConfig(horizon=30)).solve(x0, y_ref)
    assert a.n_active >= 5
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)


def test_iteration_limit_raises() -> None:
    cfg = MPCConfig(horizon=40, max_iter=1)
    rng = np.random.default_rng(3)
    x0, y_ref = random_problem(rng, 40, cfg.dt, "jump")
    mpc = TaskSpaceMPC(cfg)
    with pytest.raises(SolverError, match="max_iter"):
        mpc.solve(x0, y_ref, warm_start=False)
    sol = mpc.solve(x0, y_ref, warm_start=False, check=False)
    assert sol.status is SolveStatus.MAX_ITER and not sol.found


# -- multipliers, warm start, the two unconstrained paths -------------------------------------


def test_duals_are_sensitivities_to_the_bounds() -> None:
    """dual_u / dual_x are d(optimal criterion)/d(bound): compare with finite differences."""
    cfg = MPCConfig(horizon=30)
    x0 = np.array([0.0, 0.2, 1.0, 0.0, 0.3, 0.0])
    t = cfg.dt * np.arange(1, 31)
    y_ref = np.stack([1.5 + 0.0 * t, 1.0 + 0.0 * t], axis=1)
    sol = TaskSpaceMPC(cfg).solve(x0, y_ref)
    assert sol.n_active >= 3
    h = 1e-6
    checked = 0
    for name, dual, codes in (
        ("u_min", sol.dual_u, 1),
        ("u_max", sol.dual_u, -1),
        ("x_min", sol.dual_x, 1),
        ("x_max", sol.dual_x, -1),
    ):
        for i, bound in enumerate(getattr(cfg, name)):
            if not math.isfinite(bound):
                continue
            # a lower bound's multiplier is >= 0, an upper bound's <= 0
            expected = float(np.sum(dual[:, i][np.sign(dual[:, i]) == codes]))
            moved = list(getattr(cfg, name))
            moved[i] += h
            again = TaskSpaceMPC(cfg.replace(**{name: tuple(moved)})).solve(x0, y_ref)
            fd = (again.objective - sol.objective) / h
            assert fd == pytest.approx(expected, rel=1e-3, abs=1e-2), (name, i)
            checked += expected != 0.0
    assert checked >= 2


def closed_loop(mpc: TaskSpaceMPC, steps: int, *, warm: bool) -> list[Any]:
    cfg = mpc.cfg
    a, b, _ = paper_abc(cfg.dt)
    n = cfg.horizon
    x = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
    out = []
    for k in range(steps):
        t = cfg.dt * np.arange(k + 1, k + n + 1)
        # strokes 0.25 m apart, up and down at 0.3 m/s: steps in x, ramps in z
        y_ref = np.stack([0.25 * np.floor(t / 3.0), 0.6 + 0.9 * np.abs(((t / 3.0) % 2) - 1)], 1)
        sol = mpc.solve(x, y_ref, warm_start=warm)
        out.append(sol)
        x = a @ x + b @ sol.u[0]
    return out


def test_warm_start_gives_the_same_solutions() -> None:
    cfg = MPCConfig(horizon=40)
    warm = closed_loop(TaskSpaceMPC(cfg), 80, warm=True)
    cold = closed_loop(TaskSpaceMPC(cfg), 80, warm=False)
    assert sum(s.n_active > 0 for s in warm) >= 10
    for w, c in zip(warm, cold, strict=True):
        np.testing.assert_allclose(w.u, c.u, atol=1e-9)
        assert w.objective == pytest.approx(c.objective, rel=1e-9)
    # and warm starting saves work on this sequence
    assert sum(s.iterations for s in warm) < sum(s.iterations for s in cold)


def test_dense_gain_and_rollout_paths_agree() -> None:
    cfg = MPCConfig(horizon=40)
    dense = TaskSpaceMPC(cfg)
    rolled = TaskSpaceMPC(cfg)
    assert all(ax.dense for ax in dense._axes)
    for ax in rolled._axes:
        ax.dense = False
    for a, b in zip(
        closed_loop(dense, 30, warm=True), closed_loop(rolled, 30, warm=True), strict=True
    ):
        np.testing.assert_allclose(a.x, b.x, atol=1e-10)


def test_long_horizon_matches_reference() -> None:
    """N = 200: the x axis' states by integration (no full-trajectory gain)."""
    rng = np.random.default_rng(21)
    cfg = MPCConfig(horizon=200)
    x0, y_ref = random_problem(rng, 200, cfg.dt, "smooth")
    y_ref[100:, 1] += 0.8  # a height step half way: active bounds late in the horizon
    assert not TaskSpaceMPC(cfg)._axes[0].dense
    sol = assert_matches_reference(cfg, x0, y_ref, soft=False)
    assert sol.n_active > 0


# -- the input boundary ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("x0", "y_ref", "match"),
    [
        (np.zeros(5), np.zeros((4, 2)), r"x0: shape \(5,\)"),
        (np.zeros((6, 1)), np.zeros((4, 2)), "x0: shape"),
        (np.zeros(6), np.zeros((3, 2)), r"y_ref: shape \(3, 2\), expected \(4, 2\)"),
        (np.zeros(6), np.zeros((4, 3)), "y_ref: shape"),
        (np.array([0, 0, np.nan, 0, 0, 0]), np.zeros((4, 2)), r"x0\[2\] = nan"),
        (np.zeros(6), np.array([[0, 0], [0, 0], [0, np.inf], [0, 0]]), r"y_ref\[2, 1\] = inf"),
        (["a"] * 6, np.zeros((4, 2)), "expected arrays of numbers"),
    ],
)
def test_bad_inputs_are_rejected(x0: Any, y_ref: Any, match: str) -> None:
    mpc = TaskSpaceMPC(MPCConfig(horizon=4))
    with pytest.raises(MPCInputError, match=match) as info:
        mpc.solve(x0, y_ref)
    assert isinstance(info.value, VinesprayError) and isinstance(info.value, ValueError)


def test_solution_metadata() -> None:
    mpc = TaskSpaceMPC(MPCConfig(horizon=8))
    sol = mpc.solve([0, 0, 1, 0, 0, 0], [[0.01 * k, 1.0] for k in range(1, 9)])
    assert sol.found and sol.status == "optimal" and sol.solve_time_s > 0
    assert sol.status is SolveStatus.OPTIMAL and sol.iterations == 0 and sol.n_active == 0
    assert sol.dual_u.shape == (8, 3) and sol.dual_x.shape == (8, 6)
    assert not sol.dual_u.any() and not sol.dual_x.any()
    assert mpc.horizon == 8


def test_reset_forgets_everything_a_solve_depends_on() -> None:
    """After :meth:`reset` the solver repeats a fresh solver's closed loop exactly."""
    cfg = MPCConfig.figure5("a", horizon=40)
    mpc = TaskSpaceMPC(cfg)
    first = closed_loop(mpc, 60, warm=True)
    assert sum(s.n_active > 0 for s in first) >= 10
    assert not all(ax.cold for ax in mpc._axes)
    mpc.reset()
    assert all(ax.cold for ax in mpc._axes)
    again = closed_loop(mpc, 60, warm=True)
    fresh = closed_loop(TaskSpaceMPC(cfg), 60, warm=True)
    for a, b, c in zip(first, again, fresh, strict=True):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(b.x, c.x)
        assert b.iterations == c.iterations and b.n_active == c.n_active


def test_hard_multipliers_above_the_soft_penalty() -> None:
    """A small state penalty: an input bound's multiplier exceeds it while a state bound is
    active (not softened) in the same set, so the multipliers' range is checked row by row;
    still the independent L1-softened QP's solution."""
    rng = np.random.default_rng(4)
    cfg = MPCConfig(horizon=20, state_penalty=100.0)
    x0, y_ref = random_problem(rng, 20, cfg.dt, "edge")
    sol = assert_matches_reference(cfg, x0, y_ref, soft=True)
    assert np.abs(sol.dual_u).max() > cfg.state_penalty
    held = np.abs(sol.dual_x)
    assert np.any((held > 1e-6) & (held < cfg.state_penalty - 1e-6))  # active, not softened


@pytest.mark.parametrize("state_penalty", [1e2, 1e3])
def test_softened_bounds_in_a_closed_loop_match_the_soft_reference(state_penalty: float) -> None:
    """Warm-started solves along a stroke pattern with softened state bounds that saturate, each
    against the independent soft QP (cvxpy + Clarabel)."""
    cfg = MPCConfig(state_penalty=state_penalty)
    mpc = TaskSpaceMPC(cfg)
    t = cfg.dt * np.arange(1, 201)
    y_all = np.stack(
        [0.25 * np.floor(t / 3.0) + 0.1 * t, 0.6 + 0.9 * np.abs(((t / 3.0) % 2) - 1)], axis=1
    )
    x0 = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
    saturated = 0
    for k in range(0, 120, 6):
        y_ref = y_all[k : k + cfg.horizon]
        sol = mpc.solve(x0, y_ref)
        saturated += sol.slack_max > 1e-9
        assert_matches_reference(cfg, x0, y_ref, soft=True, solution=sol)
        x0 = sol.x[1]
    assert saturated  # the softened bounds were exercised
