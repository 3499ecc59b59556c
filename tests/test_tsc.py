"""The task-space controller: the QP against an independent solver (cvxpy + Clarabel), exact
tracking, bounds, P-controller convergence, null-space posture, singularities, reach."""

from __future__ import annotations

import itertools
import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vinespray.control import (
    PositionLimit,
    PostureTask,
    SprayTask,
    TaskSpaceConfig,
    TaskSpaceController,
    TaskStatus,
    VelocityLimit,
)
from vinespray.control.limits import combine
from vinespray.errors import ConfigError, SolverError
from vinespray.robot import Q_PREFERRED, Gen3Sprayer


@pytest.fixture(scope="module")
def arm() -> Gen3Sprayer:
    return Gen3Sprayer()


@pytest.fixture(scope="module")
def tsc(arm) -> TaskSpaceController:
    return TaskSpaceController(arm)


TRACKED, SATURATED = TaskStatus.TRACKED, TaskStatus.SATURATED


def reference_qp(jac, v, d, lb, ub, w_p):
    """The same two problems, stated independently: exact tracking if feasible, else eq. 18."""
    x = cp.Variable(7)
    tight = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
    exact = cp.Problem(cp.Minimize(cp.sum_squares(x - d)), [jac @ x == v, x >= lb, x <= ub])
    exact.solve(solver=cp.CLARABEL, **tight)
    if exact.status == cp.OPTIMAL:
        return TRACKED, x.value
    assert exact.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE), exact.status
    weighted = cp.Problem(
        cp.Minimize(cp.sum_squares(jac @ x - v) + w_p * cp.sum_squares(x - d)), [x >= lb, x <= ub]
    )
    weighted.solve(solver=cp.CLARABEL, **tight)
    assert weighted.status == cp.OPTIMAL
    return SATURATED, x.value


def random_problem(rng, arm):
    q = np.clip(Q_PREFERRED + rng.normal(0.0, 0.6, 7), arm.q_min + 0.06, arm.q_max - 0.06)
    return q, rng.normal(0.0, 0.4, 4), rng.normal(0.0, 1.0, 7)


# ------------------------------------------------------------------- against an independent QP
def test_solution_matches_independent_solver(arm, tsc):
    rng = np.random.default_rng(7)
    seen = {TRACKED: 0, SATURATED: 0, "tracked with active bounds": 0}
    for _ in range(120):
        q, v, d = random_problem(rng, arm)
        res = tsc.solve(q, v, d)
        qdot = res.qdot
        jac = arm.task_jacobian(q)
        lb, ub = tsc.bounds(q)
        kind, want = reference_qp(jac, v * res.task_scale, d, lb, ub, tsc.config.w_p)
        assert res.status is kind
        np.testing.assert_allclose(qdot, want, atol=2e-6)
        if kind == TRACKED:  # DAQP's "solved" is the test for J qdot = v: it holds to rounding
            assert np.abs(jac @ qdot - v * res.task_scale).max() <= 1e-10
        seen[kind] += 1
        active = np.isclose(qdot, lb, atol=1e-12) | np.isclose(qdot, ub, atol=1e-12)
        if kind == TRACKED and active.any():
            seen["tracked with active bounds"] += 1
    # the sample exercised every branch
    assert min(seen.values()) >= 10, seen


def test_clarabel_solver_agrees_with_daqp(arm, tsc):
    ref = TaskSpaceController(arm, TaskSpaceConfig(solver="clarabel"))
    rng = np.random.default_rng(8)
    for _ in range(30):
        q, v, d = random_problem(rng, arm)
        want, got = ref.solve(q, v, d), tsc.solve(q, v, d)
        np.testing.assert_allclose(want.qdot, got.qdot, atol=1e-6)
        assert want.status is got.status


def test_feasible_task_is_tracked_exactly(arm, tsc):
    rng = np.random.default_rng(9)
    for _ in range(100):
        q, _, d = random_problem(rng, arm)
        lb, ub = tsc.bounds(q)
        jac = arm.task_jacobian(q)
        v = jac @ rng.uniform(0.9 * lb, 0.9 * ub)  # reachable within the bounds by construction
        res = tsc.solve(q, v, 3.0 * d)  # a large posture pull activates bounds
        assert res.status is TRACKED and res.task_scale == 1.0
        qdot = res.qdot
        assert np.abs(jac @ qdot - v).max() <= 1e-9
        assert np.all(qdot >= lb) and np.all(qdot <= ub)


@settings(max_examples=150, deadline=None)
@given(
    q=st.lists(st.floats(-6.2, 6.2), min_size=7, max_size=7),
    v=st.lists(st.floats(-50.0, 50.0), min_size=4, max_size=4),
    d=st.lists(st.floats(-50.0, 50.0), min_size=7, max_size=7),
)
def test_bounds_always_hold(arm, tsc, q, v, d):
    qdot = tsc.solve(q, v, d).qdot
    lb, ub = tsc.bounds(q)
    assert np.all(lb <= ub)
    assert np.all(qdot >= lb) and np.all(qdot <= ub)
    assert np.all(np.abs(qdot) <= arm.qdot_max)


def test_position_bounds_formula(arm):
    q = Q_PREFERRED.copy()
    q[1] = 2.24 - 0.055  # 5 mm of margin left before joint 2's margin
    limit = PositionLimit(arm.q_min, arm.q_max, margin=0.05)
    with np.errstate(divide="ignore"):  # a zero period: the position limit does not bind
        lower, upper = PositionLimit(arm.q_min, arm.q_max, margin=0.05).bounds(q, 0.0)
    assert np.all(lower == -np.inf) and np.all(upper == np.inf)
    lower, upper = limit.bounds(q, 0.01)
    assert upper[1] == pytest.approx(0.005 / 0.01)
    np.testing.assert_allclose(lower, (arm.q_min + 0.05 - q) / 0.01)
    for dt in (0.02, 0.01, 0.1):  # another period, and back
        lower, upper = limit.bounds(q, dt)
        assert np.array_equal(lower, (arm.q_min + 0.05 - q) / dt)
        assert np.array_equal(upper, (arm.q_max - 0.05 - q) / dt)
    velocity = VelocityLimit(arm.qdot_max, fraction=0.5)
    lower, upper = combine(limit, velocity, q, 0.01)
    np.testing.assert_allclose(upper[1], 0.5)  # position wins
    np.testing.assert_allclose(upper[0], 0.5 * arm.qdot_max[0])
    inside = q.copy()
    inside[1] = 2.24 - 0.01  # inside the margin: driven back out at no more than the speed limit
    lower, upper = combine(limit, velocity, inside, 0.01)
    assert lower[1] == upper[1] == -0.5 * arm.qdot_max[1]


def test_joint_never_runs_into_its_limit(arm):
    # keep rolling the spray frame about its axis: the wrist winds up until joints meet their
    # ranges (joint 4 at -2.57 rad, the continuous joints at their +-2 pi software range)
    tsc = TaskSpaceController(arm)
    cfg = tsc.config
    lowest = arm.q_min + cfg.position_margin
    highest = arm.q_max - cfg.position_margin
    q = Q_PREFERRED.copy()
    closest = math.inf
    for _ in range(1300):
        qdot = tsc.solve(q, [0.0, 0.0, 0.0, 1.0], np.zeros(7)).qdot
        q = q + qdot * cfg.dt
        assert np.all(q >= lowest - 1e-12) and np.all(q <= highest + 1e-12)
        closest = min(closest, float(np.min(np.minimum(q - lowest, highest - q))))
    assert closest < 1e-9  # joints did reach their margins: the limit was active


def test_nan_input_raises_solver_error_with_problem(arm, tsc):
    with pytest.raises(SolverError) as err:
        tsc.solve(Q_PREFERRED, [math.nan, 0, 0, 0], np.zeros(7))
    assert set(err.value.problem) >= {"J", "v", "qdot_d", "lower", "upper", "q"}
    assert err.value.problem["J"].shape == (4, 7)


# --------------------------------------------------------------------------- closed loops
def integrate(tsc, q, steps, dt, *, v_x=0.0, v_z=0.0):
    history = []
    for _ in range(steps):
        res = tsc.track(q, v_x, v_z, dt=dt)
        history.append(res)
        q = q + res.qdot * dt
    return q, history


def test_y_and_roll_controllers_converge(arm):
    tsc = TaskSpaceController(arm)
    cfg = tsc.config
    # start beside the canopy plane and rolled: move joint 7 and joint 1 a little off q_d
    q0 = Q_PREFERRED + np.array([0.05, 0.0, 0.0, 0.12, 0.0, 0.0, 0.3])
    y0 = arm.spray_position(q0)[1] - tsc.y_desired
    roll0 = arm.roll(q0)
    assert abs(y0) > 0.02 and abs(roll0) > 0.1
    dt, steps = 0.01, 500
    _, history = integrate(tsc, q0, steps, dt)
    assert all(r.status == TRACKED for r in history)
    y_err = np.array([r.p_arm_spray[1] - tsc.y_desired for r in history])
    rolls = np.array([r.roll for r in history])
    n = np.arange(steps)
    # exact tracking makes both first-order systems: e_n = (1 - k dt)^n e_0 (+ Euler error)
    np.testing.assert_allclose(y_err, y0 * (1 - cfg.k_y * dt) ** n, atol=2e-3 * abs(y0))
    np.testing.assert_allclose(rolls, roll0 * (1 - cfg.k_roll * dt) ** n, atol=5e-3 * abs(roll0))
    # v_d is formed from eqs. 13 and 14
    first = history[0]
    assert first.v_d[1] == pytest.approx(cfg.k_y * (tsc.y_desired - first.p_arm_spray[1]))
    assert first.v_d[3] == pytest.approx(-cfg.k_roll * first.roll)
    np.testing.assert_allclose(first.qdot_d, cfg.k_posture * (Q_PREFERRED - q0))


def self_motion(arm, q, direction, steps=60, step=0.01):
    """Move along the task's null space (spray x, y, z and roll unchanged)."""
    for _ in range(steps):
        jac = arm.task_jacobian(q)
        null = np.linalg.svd(jac)[2][4:]  # (3, 7) orthonormal basis of the null space
        q = q + step * null.T @ (null @ direction)
    return q


def test_posture_converges_in_the_null_space(arm):
    tsc = TaskSpaceController(arm)
    # a pose with the same spray frame as q_d but a different arm configuration
    q0 = self_motion(arm, Q_PREFERRED.copy(), np.array([1.0, -1.0, 1.0, 0.5, 1.0, -1.0, 0.5]))
    p_d = arm.spray_position(Q_PREFERRED)
    p0 = arm.spray_position(q0)
    assert np.linalg.norm(q0 - Q_PREFERRED) > 0.3
    assert np.abs(p0 - p_d).max() < 2e-3 and abs(arm.roll(q0)) < 2e-3
    q = q0.copy()
    dt = 0.005
    for _ in range(1200):
        res = tsc.solve(q, np.zeros(4), tsc.posture_task.velocity(q))
        assert res.status is TRACKED
        qdot = res.qdot
        np.testing.assert_allclose(arm.task_jacobian(q) @ qdot, 0.0, atol=1e-9)
        q = q + qdot * dt
    assert np.linalg.norm(q - Q_PREFERRED) < 0.02
    assert np.abs(arm.spray_position(q) - p0).max() < 3e-3  # only the Euler drift moves it


def test_task_is_scaled_down_near_a_singularity(arm):
    tsc = TaskSpaceController(arm)
    raw = TaskSpaceController(arm, TaskSpaceConfig(manipulability_min=0.0))
    # stretched straight up (q = 0) is singular; approach it while asking to go further up
    v = np.array([0.0, 0.0, 0.3, 0.1])
    previous = math.inf
    for eps in (0.05, 0.02, 1e-2, 1e-3, 1e-4, 1e-6, 0.0):
        q = np.full(7, eps)
        res = tsc.solve(q, v, np.zeros(7))
        qdot = res.qdot
        assert np.all(np.isfinite(qdot))
        assert res.task_scale < 1.0
        assert res.manipulability < tsc.config.manipulability_min
        speed = np.abs(qdot).max()
        assert speed < 0.6 * arm.qdot_max.min()  # moderate joint speeds ...
        assert speed <= previous  # ... that fade out towards the singularity
        previous = speed
        if eps >= 0.02:
            # without the scaling the same request drives joints to their speed limits
            assert np.abs(raw.solve(q, v, np.zeros(7)).qdot).max() >= arm.qdot_max.min()
    assert previous < 1e-9  # at the singularity itself the scaled task is zero


@pytest.mark.parametrize("height", [0.35, 0.6, 1.0, 1.4, 1.7])
def test_spray_frame_reaches_row_heights_on_canopy_plane(arm, height):
    """Spray heights 0.35..1.7 m above the ground at the canopy plane with level roll."""
    cfg = TaskSpaceConfig(k_y=5.0, k_roll=5.0)
    tsc = TaskSpaceController(arm, cfg)
    z_target = height - arm.config.mount_offset[2]
    q = Q_PREFERRED.copy()
    closest = math.inf
    history = []
    for _ in range(800):
        p = arm.spray_position(q)
        v_z = float(np.clip(3.0 * (z_target - p[2]), -0.3, 0.3))
        v_x = float(np.clip(-3.0 * p[0], -0.3, 0.3))
        res = tsc.track(q, v_x, v_z)
        history.append(res)
        q = q + res.qdot * cfg.dt
        closest = min(closest, float(np.min(np.minimum(q - arm.q_min, arm.q_max - q))))
    p = arm.spray_position(q)
    np.testing.assert_allclose(p, [0.0, arm.config.canopy_y_arm, z_target], atol=1e-4)
    assert abs(arm.roll(q)) < 1e-4
    assert closest >= cfg.position_margin - 1e-9  # never closer to a stop than the margin
    assert all(r.status == TRACKED and r.task_scale == 1.0 for r in history)


# ------------------------------------------------------------------------------ components
def test_tasks_form_the_paper_equations():
    task = SprayTask(k_y=0.9, k_roll=0.1)
    v = task.velocity(v_x=0.2, v_z=-0.1, y=0.8, y_desired=0.86, roll=0.3)
    np.testing.assert_allclose(v, [0.2, 0.9 * 0.06, -0.1, -0.03])
    posture = PostureTask(np.ones(7), k_posture=1.5)
    np.testing.assert_allclose(posture.velocity(np.zeros(7)), 1.5 * np.ones(7))


def test_config_is_validated():
    with pytest.raises(ConfigError, match="k_y"):
        TaskSpaceConfig(k_y=0.0)
    with pytest.raises(ConfigError, match="solver"):
        TaskSpaceConfig(solver="quadprog")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="q_d"):
        TaskSpaceConfig(q_d=(0.0, 1.0))
    defaults = TaskSpaceConfig()
    assert (defaults.k_y, defaults.k_roll, defaults.k_posture) == (0.9, 0.1, 1.5)


@pytest.mark.parametrize("solver", ["daqp", "clarabel"])
def test_every_result_owns_its_joint_velocities(arm, solver):
    tsc = TaskSpaceController(arm, TaskSpaceConfig(solver=solver))
    q = Q_PREFERRED.copy()
    results = [
        tsc.track(q, 0.05, 0.02),  # tracked, no bound active
        tsc.track(q, 5.0, -5.0),  # far beyond the speed limits: bounds active or eq. 18
        tsc.track(q, 0.05, 0.02),
    ]
    assert {r.status for r in results} >= {TRACKED}
    kept = [r.qdot.copy() for r in results]
    for a, b in itertools.pairwise(results):
        assert not np.shares_memory(a.qdot, b.qdot)
    tsc.track(q, -0.05, 0.0)  # a later solve leaves the earlier results as they were
    for r, k in zip(results, kept, strict=True):
        np.testing.assert_array_equal(r.qdot, k)


@pytest.mark.parametrize("dt", [0.0, -0.01, math.inf, math.nan])
def test_a_period_that_is_not_positive_is_refused(tsc, dt):
    q = Q_PREFERRED.copy()
    with pytest.raises(ConfigError, match="dt = "):
        tsc.track(q, 0.05, 0.0, dt=dt)
    with pytest.raises(ConfigError, match="dt = "):
        tsc.bounds(q, dt)


def test_result_has_the_shape_of_the_mpc_solution(arm, tsc):
    """Status as an enum, iterations and solve time, as the MPC's ``Solution``."""
    rng = np.random.default_rng(11)
    statuses = set()
    for _ in range(40):
        q, v, d = random_problem(rng, arm)
        res = tsc.solve(q, v, d)
        assert isinstance(res.status, TaskStatus)
        assert res.iterations >= 1 and 0.0 < res.solve_time_s < 1.0
        statuses.add(res.status)
    assert statuses == {TRACKED, SATURATED}


@pytest.mark.parametrize("which", ["J", "v", "qdot_d", "lower", "upper"])
def test_solver_refuses_non_finite_data(arm, tsc, which):
    # DAQP reports "solved" on NaN data: the finiteness check must still refuse it
    data = {"J": arm.task_jacobian(Q_PREFERRED), "v": np.array([0.1, 0.0, 0.0, 0.0])}
    data["qdot_d"] = np.zeros(7)
    data["lower"], data["upper"] = tsc.bounds(Q_PREFERRED)
    data = {key: np.array(value, dtype=float) for key, value in data.items()}
    data[which].flat[0] = math.nan
    with pytest.raises(SolverError):
        tsc.solver.solve(data["J"], data["v"], data["qdot_d"], data["lower"], data["upper"])
