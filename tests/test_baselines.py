"""The comparison baselines: boom speed and heights, the canopy-sensing boom's switching, the
constant-speed arm's timing, base speed and planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vinespray.config import RunConfig
from vinespray.errors import ConfigError
from vinespray.experiments.baselines import (
    ArmRange,
    ConstantSpeedPlanner,
    arm_keeps_up,
    boom_heights,
    boom_run,
    boom_speed,
    constant_speed_times,
    max_constant_speed,
    waiting_reference,
)
from vinespray.mpc import MPCConfig
from vinespray.reference import ReferenceConfig, lawnmower
from vinespray.row import Row, make_segment
from vinespray.spray import DepositionConfig, NozzleConfig, deposit, nominal_dose, spray_metrics

RATED = DepositionConfig(modulate_flow=False)  # booms spray at the rated flow

INSTANT = NozzleConfig(pump_on_delay_s=0.0, pump_off_delay_s=0.0, flow_time_constant_s=0.0)


def rect_row(*spans: tuple[float, float], lower: float = 0.5, upper: float = 1.5) -> Row:
    return Row(
        segments=tuple(
            make_segment([a, b], [lower, lower], [upper, upper], index=i)
            for i, (a, b) in enumerate(spans)
        )
    )


def test_boom_speed_gives_the_nominal_dose():
    nozzle = NozzleConfig()
    n = nominal_dose(nozzle, reference_speed=0.3, spray_width=0.111)
    # the same spacing: the same speed; half the spacing: twice the speed (hand-worked)
    assert boom_speed(nozzle, nominal_dose=n, spacing=0.111) == pytest.approx(0.3)
    assert boom_speed(nozzle, nominal_dose=n, spacing=0.0555) == pytest.approx(0.6)
    # and the deposit far inside a tall block is that dose (independent: the grid integration)
    row = rect_row((0.0, 6.0), lower=0.0, upper=3.0)
    heights = boom_heights(row, spacing=0.111)
    run = boom_run(row, heights=heights, speed=0.3, canopy_y=0.0, sensing=False, lead=0.0)
    dep = deposit(run.t, run.p_world_spray, run.d_world_spray, run.pump_on, row=row,
                  canopy_y=0.0, nozzle=INSTANT, config=RATED)  # fmt: skip
    m = spray_metrics(dep, reference_speed=0.3, spray_width=float(np.diff(heights)[0]))
    core = dep.dose[np.ix_((dep.z > 0.8) & (dep.z < 2.2), (dep.x > 2.0) & (dep.x < 4.0))]
    assert np.mean(core) == pytest.approx(m.nominal_dose_l_per_m2, rel=0.01)


def test_boom_heights_span_the_row_within_the_spacing():
    row = rect_row((0.0, 1.0), lower=0.4, upper=1.4)
    z = boom_heights(row, spacing=0.3)
    np.testing.assert_allclose(z, [0.4, 0.65, 0.9, 1.15, 1.4])
    np.testing.assert_allclose(boom_heights(row, spacing=0.3, height_offset=0.6), [0.9])
    with pytest.raises(ConfigError, match="spacing"):
        boom_heights(row, spacing=0.0)


def test_boom_run_kinematics_ramp_cruise_brake():
    row = rect_row((1.0, 3.0))
    run = boom_run(row, heights=[1.0], speed=0.3, canopy_y=0.0, sensing=False, lead=0.0,
                   accel=0.3, lead_in=0.5)  # fmt: skip
    x = run.p_world_spray[:, 0, 0]
    # 1 s ramp (0.15 m), cruise to the row's end (2.35 m at 0.3 m/s), 1 s braking
    assert run.duration == pytest.approx(1.0 + 2.35 / 0.3 + 1.0, abs=0.02)
    assert x[0] == pytest.approx(0.5) and np.all(np.diff(x) >= 0)
    assert x[-1] == pytest.approx(3.15, abs=1e-3)


def test_canopy_sensing_boom_sprays_nothing_in_gaps():
    row = rect_row((0.5, 1.5), (3.0, 4.0))
    heights = boom_heights(row, spacing=0.1)
    run = boom_run(row, heights=heights, speed=0.3, canopy_y=0.0, sensing=True, lead=0.0)
    x = run.p_world_spray[:, 0, 0]
    in_gap = (x > 1.5 + 1e-9) & (x < 3.0 - 1e-9)
    assert in_gap.any() and not run.pump_on[in_gap].any()
    assert run.pump_on[(x > 0.6) & (x < 1.4)].all()  # every nozzle over the foliage: on
    # nothing lands in the gap beyond the footprints' reach of the segment ends
    dep = deposit(run.t, run.p_world_spray, run.d_world_spray, run.pump_on, row=row,
                  canopy_y=0.0, nozzle=INSTANT, config=RATED)  # fmt: skip
    reach = 0.35 * math.tan(math.radians(30.0))
    far = (dep.x > 1.5 + reach + 0.02) & (dep.x < 3.0 - reach - 0.02)
    assert dep.dose[:, far].max() == 0.0
    # the conventional boom sprays across the gap
    conv = boom_run(row, heights=heights, speed=0.3, canopy_y=0.0, sensing=False, lead=0.0)
    assert conv.pump_on[in_gap].all()


def test_sensing_boom_switches_by_nozzle_height_and_looks_ahead():
    row = Row(segments=(make_segment([1.0, 2.0], [0.5, 0.5], [1.0, 1.0]),))
    heights = np.array([0.4, 0.75, 1.2])
    run = boom_run(row, heights=heights, speed=0.3, canopy_y=0.0, sensing=True, lead=0.5)
    x = run.p_world_spray[:, 0, 0]
    assert not run.pump_on[:, [0, 2]].any()  # below and above the foliage: never on
    on = run.pump_on[:, 1]
    # on from 0.15 m (0.5 s at 0.3 m/s) before the segment
    first = x[np.argmax(on)]
    assert first == pytest.approx(1.0 - 0.15, abs=0.3 * 0.02 + 1e-6)


# ------------------------------------------------------------------------ constant-speed arm


def plain_reference(row: Row):
    cfg = ReferenceConfig(spray_width=0.1, height_offset=0.05, speed=0.3, timing="constant")
    return lawnmower(row, config=cfg, start=(row.start - 0.3, 1.0))


def test_waiting_reference_cuts_gap_edges_at_the_segment_ends():
    row = rect_row((0.5, 1.5), (2.5, 3.5))
    ref = plain_reference(row)
    cut, wait = waiting_reference(ref, row)
    assert cut.duration == pytest.approx(ref.duration)
    t = np.linspace(0, ref.duration, 97)
    np.testing.assert_allclose(cut.position(t), ref.position(t), atol=1e-12)
    mid = 0.5 * (cut.vertices[:-1, 0] + cut.vertices[1:, 0])
    assert np.all(row.segment_index(mid[wait]) < 0)
    assert wait.sum() == 2  # the lead-in and the gap crossing, each outside the foliage once


@pytest.mark.parametrize("upper", [1.0, 1.6])
def test_constant_speed_keeps_the_arm_within_its_range_in_the_tallest_vine(upper: float):
    # a short vine and a tall one: the tall one sets the speed
    row = Row(
        segments=(
            make_segment([0.5, 1.5], [0.5, 0.5], [0.9, 0.9]),
            make_segment([2.5, 4.0], [0.4, 0.4], [upper, upper], index=1),
        )
    )
    ref, wait = waiting_reference(plain_reference(row), row)
    arm = ArmRange()
    v = max_constant_speed(ref, wait=wait, p_base0=0.2, arm=arm)
    times = constant_speed_times(ref, wait=wait, base_speed=v, p_base0=0.2, arm=arm)
    assert arm_keeps_up(ref, times, base_speed=v, p_base0=0.2, arm=arm)
    faster = v + 0.003
    t_fast = constant_speed_times(ref, wait=wait, base_speed=faster, p_base0=0.2, arm=arm)
    assert not arm_keeps_up(ref, t_fast, base_speed=faster, p_base0=0.2, arm=arm)
    # independent check of p_Ax over the tall vine: sample the timed path and the base
    t = np.linspace(0.0, times[-1], 20001)
    x_s = np.interp(t, times, ref.vertices[:, 0])
    t_ramp = v / 0.3
    p_b = np.where(t < t_ramp, 0.2 + 0.15 * t**2, 0.2 + 0.5 * v * t_ramp + v * (t - t_ramp))
    tall = row.segment_index(x_s) == 1
    p_ax = x_s[tall] - p_b[tall]
    assert p_ax.min() >= -0.25 - 1e-6 and p_ax.max() <= 0.25 + 1e-6
    # where the spray frame sprays the tall vine it keeps the path's speed (0.3 m/s): the
    # tall vine is what limits the base
    on = np.flatnonzero((ref.segment_of_edge == 1) & ref.pump_on_edge)
    length = np.linalg.norm(np.diff(ref.vertices, axis=0), axis=1)
    np.testing.assert_allclose(length[on] / np.diff(times)[on], 0.3)


def test_a_taller_vine_slows_the_constant_speed_base():
    speeds = []
    for upper in (1.0, 1.6):
        row = Row(segments=(make_segment([0.5, 2.5], [0.4, 0.4], [upper, upper]),))
        ref, wait = waiting_reference(plain_reference(row), row)
        speeds.append(max_constant_speed(ref, wait=wait, p_base0=0.2, arm=ArmRange()))
    # strokes of 0.5 m and 1.1 m every 0.1 m at 0.3 m/s: 0.05 and 0.025 m/s of row progress,
    # plus what the arm's 0.5 m range takes up over the 2 m vine
    assert speeds[1] < speeds[0]
    for v, stroke in zip(speeds, (0.5, 1.1), strict=True):
        progress = 0.3 * 0.1 / (stroke + 0.1)
        assert progress <= v <= progress * (2.0 + 0.5) / 2.0 + 1e-3


def test_constant_speed_planner_holds_the_speed_and_tracks_with_the_arm():
    cfg = RunConfig().mpc
    planner = ConstantSpeedPlanner(cfg, base_speed=0.05)
    n = cfg.horizon
    y_ref = np.column_stack([np.full(n, 0.2), np.full(n, 1.0)])
    plan = planner.solve(np.array([0.0, 0.0, 1.0, 0.05, 0.0, 0.0]), y_ref)
    assert plan.found
    np.testing.assert_allclose(plan.x[:, 3], 0.05)
    np.testing.assert_allclose(plan.x[:, 0], 0.05 * cfg.dt * np.arange(n + 1), atol=1e-12)
    # the arm alone brings the spray frame to the (still) reference: p_Bx + p_Ax -> 0.2
    assert plan.x[-1, 0] + plan.x[-1, 1] == pytest.approx(0.2, abs=5e-3)
    # from rest the base ramps at its acceleration bound
    ramp = planner.solve(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), y_ref)
    np.testing.assert_allclose(ramp.u[:1, 0], min(0.3, 0.05 / cfg.dt))
    with pytest.raises(ConfigError, match="base_speed"):
        ConstantSpeedPlanner(MPCConfig(), base_speed=0.0)
