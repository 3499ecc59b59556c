"""The speed profile along the lawnmower path: hand-worked trapezoids, its limits, the corner rule,
toppra's time-optimal parametrisation edge by edge, and the joint-speed bound."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vinespray.reference import LawnmowerReference, ReferenceConfig, lawnmower
from vinespray.reference.pattern import SprayPath
from vinespray.reference.timing import (
    PathLimits,
    arm_speed_limits,
    corner_speeds,
    edge_bounds,
    speed_profile,
)
from vinespray.row import load_row

SHORT_ROW = Path(__file__).resolve().with_name("data") / "short_row.yaml"


def straight(length: float, direction=(0.0, 1.0)) -> np.ndarray:
    return np.array([[0.0, 0.0], [length * direction[0], length * direction[1]]])


def test_long_stroke_is_a_trapezoid():
    lim = PathLimits(max_speed=0.5, accel_z=1.5)
    prof = speed_profile(straight(0.6), lim)
    assert prof.duration == pytest.approx(0.6 / 0.5 + 0.5 / 1.5, rel=1e-12)
    assert prof.peak_speed[0] == pytest.approx(0.5)


def test_short_stroke_is_a_triangle():
    lim = PathLimits(max_speed=0.5, accel_z=1.5)
    prof = speed_profile(straight(0.1), lim)  # 0.1 m < v^2 / a = 0.167 m
    assert prof.duration == pytest.approx(2.0 * math.sqrt(0.1 / 1.5), rel=1e-12)
    assert prof.peak_speed[0] == pytest.approx(math.sqrt(1.5 * 0.1), rel=1e-12)


def test_edge_bounds_by_component_and_base():
    lim = PathLimits(max_speed=0.5, speed_x=0.4, accel_x=1.0, accel_z=2.0, base_speed=0.3)
    v = np.array([[0.0, 0.0], [0.2, 0.2], [0.2, 0.5], [1.2, 0.5]])
    length, _, v_edge, a_edge = edge_bounds(v, lim)
    np.testing.assert_allclose(length, [math.hypot(0.2, 0.2), 0.3, 1.0])
    # 45 deg: x bounds 0.4 / cos45 = 0.566 > cap; accel min(1/0.707, 2/0.707)
    np.testing.assert_allclose(v_edge, [0.5, 0.5, 0.3])  # the last edge is the base's (1 m > 0.3)
    np.testing.assert_allclose(a_edge, [1.0 / math.sqrt(0.5), 2.0, 0.3])


def test_corner_speed_is_the_junction_deviation_rule():
    lim = PathLimits(corner_deviation=0.002, accel_x=1.5, accel_z=1.5)
    u = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    a = np.full(4, 1.5)
    v = corner_speeds(u, a, lim)
    s = math.sin(math.pi / 4)
    assert v[0] == 0.0 and v[-1] == 0.0
    assert v[1] == pytest.approx(math.sqrt(1.5 * 0.002 * s / (1 - s)))  # 90 deg
    assert v[2] == math.inf  # straight on
    assert v[3] == pytest.approx(0.0, abs=1e-9)  # a reversal stops


def _lawnmower_profile():
    row = load_row(SHORT_ROW)
    cfg = ReferenceConfig(spray_width=0.2, height_offset=0.05)
    ref = lawnmower(row, config=cfg, start=(row.start - 0.3, 1.0))
    return ref, cfg.with_defaults().limits


def test_lawnmower_profile_stays_within_its_limits():
    ref, lim = _lawnmower_profile()
    t = np.linspace(0.0, ref.duration, 40001)
    p = ref.position(t)
    v = np.diff(p, axis=0) / np.diff(t)[:, None]
    speed = np.hypot(v[:, 0], v[:, 1])
    assert speed.max() <= lim.max_speed * (1 + 1e-6)
    assert np.abs(v[:, 1]).max() <= lim.speed_z * (1 + 1e-6)
    # acceleration along each edge from the dense samples (the profile is exact within edges)
    prof = speed_profile(ref.vertices, lim, edge_cap=None)
    ds = np.diff(prof.s) / np.diff(prof.t)
    tm = 0.5 * (prof.t[1:] + prof.t[:-1])
    acc = np.diff(ds) / np.diff(tm)
    edge = np.clip(np.searchsorted(prof.vertex_times, tm[1:], side="right") - 1, 0, None)
    same = edge == np.clip(np.searchsorted(prof.vertex_times, tm[:-1], side="right") - 1, 0, None)
    _, _, _, a_edge = edge_bounds(ref.vertices, lim)
    assert np.all(np.abs(acc[same]) <= a_edge[edge[same]] * (1 + 1e-6))
    # the vertices are passed at their times
    np.testing.assert_allclose(ref.position(ref.times), ref.vertices, atol=1e-9)


def test_profile_is_faster_than_the_constant_speed_at_its_mean():
    ref, lim = _lawnmower_profile()
    const = LawnmowerReference(
        SprayPath(ref.vertices, ref.pump_on_edge, ref.segment_of_edge), speed=lim.max_speed
    )
    assert const.duration < ref.duration  # a constant 0.5 m/s through corners is infeasible
    assert ref.length / ref.duration > 0.4 * lim.max_speed


def test_toppra_reaches_the_same_times_edge_by_edge():
    """TOPP-RA, the maintained solver, on each straight edge with the same component bounds,
    the cap (a third coordinate: the arc length itself) and the same speeds at the vertices:
    the summed time agrees with the closed form within 0.5 %."""
    ta = pytest.importorskip("toppra")
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("WARNING")
    ref, lim = _lawnmower_profile()
    prof = speed_profile(ref.vertices, lim)
    length, u, _, _ = edge_bounds(ref.vertices, lim)
    total = 0.0
    for e in range(0, length.size, 3):  # every third edge keeps the test short
        big_l = float(length[e])
        by_base = abs(u[e, 0] * big_l) > lim.arm_reach_x
        vx = lim.base_speed if by_base else lim.speed_x
        ax = lim.base_accel if by_base else lim.accel_x
        way = np.array([[0.0, 0.0, 0.0], [u[e, 0] * big_l, u[e, 1] * big_l, big_l]])
        path = ta.SplineInterpolator([0.0, big_l], way)
        vlim = np.array([[-vx, vx], [-lim.speed_z, lim.speed_z], [-lim.max_speed, lim.max_speed]])
        alim = np.array([[-ax, ax], [-lim.accel_z, lim.accel_z], [-1e6, 1e6]])
        inst = algo.TOPPRA(
            [
                constraint.JointVelocityConstraint(vlim),
                constraint.JointAccelerationConstraint(alim),
            ],
            path,
            gridpoints=np.linspace(0.0, big_l, 301),
            parametrizer="ParametrizeConstAccel",
        )
        traj = inst.compute_trajectory(float(prof.vertex_speed[e]), float(prof.vertex_speed[e + 1]))
        assert traj is not None, f"edge {e}: toppra finds the vertex speeds infeasible"
        mine = prof.vertex_times[e + 1] - prof.vertex_times[e]
        assert traj.duration == pytest.approx(mine, rel=0.01)
        total += traj.duration - mine
    assert abs(total) < 0.005 * prof.duration


def test_joint_speed_bound_through_the_jacobian():
    """At the returned speed the least-norm joint velocities reach one joint's limit exactly and
    move the spray frame along the asked direction (an independent evaluation)."""
    from vinespray.robot import Gen3Sprayer

    arm = Gen3Sprayer()
    vx, vz = arm_speed_limits(arm, dz=np.linspace(-0.6, 0.6, 7))
    assert np.all(vx > 0.5) and np.all(vz > 0.5)  # the 0.5 m/s cap binds first on this arm
    vx, vz = arm_speed_limits(arm, dz=np.array([0.0]))  # at the preferred pose itself
    q = np.array(arm.q_preferred, dtype=float)
    jac = arm.task_jacobian(q)
    qdot = np.linalg.pinv(jac) @ np.array([0.0, 0.0, vz[0], 0.0])
    assert np.max(np.abs(qdot) / arm.qdot_max) == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(jac @ qdot, [0.0, 0.0, vz[0], 0.0], atol=1e-9)
