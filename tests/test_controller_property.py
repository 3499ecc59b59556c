"""Property test: whatever the feedback (noise, NaN, late, repeated, missing, out of limits),
every command the controller sends is finite and within its limits, and the pump is off unless
the controller is running."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import build
from vinespray.config import RunConfig
from vinespray.controller import Feedback, Status
from vinespray.row.io import load_row
from vinespray.sim_settings import SimConfig

_CFG = RunConfig(sim=SimConfig(plant="kinematic"))
_ROW = load_row(Path(__file__).resolve().with_name("data") / "short_row.yaml")

_event = st.one_of(
    st.tuples(st.just("good"), st.floats(-0.3, 0.3), st.floats(-0.05, 0.05)),
    st.tuples(st.just("none"), st.just(0.0), st.just(0.0)),
    st.tuples(st.just("repeat"), st.just(0.0), st.just(0.0)),
    st.tuples(st.just("late"), st.floats(0.01, 1.0), st.just(0.0)),
    st.tuples(st.just("nan"), st.just(0.0), st.just(0.0)),
    st.tuples(st.just("inf"), st.just(0.0), st.just(0.0)),
    st.tuples(st.just("limit"), st.floats(0.0, 1.0), st.just(0.0)),
    st.tuples(st.just("jump"), st.floats(-1.0, 1.0), st.just(0.0)),
    st.tuples(st.just("stop"), st.just(0.0), st.just(0.0)),
    st.tuples(st.just("resume"), st.just(0.0), st.just(0.0)),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    events=st.lists(st.tuples(_event, st.integers(1, 40)), min_size=1, max_size=12),
    seed=st.integers(0, 2**16),
)
def test_every_command_is_finite_and_within_limits(
    events: list[tuple[tuple[str, float, float], int]], seed: int
) -> None:
    arm, ctl, plant = build(_CFG, _ROW)
    rng = np.random.default_rng(seed)
    dt = _CFG.controller.control_dt
    mpc = _CFG.mpc
    v_max = min(-mpc.x_min[3], mpc.x_max[3])
    a_max = min(-mpc.u_min[0], mpc.u_max[0])
    now = 0.0
    last_fb: Feedback | None = None
    v_prev = 0.0
    for (kind, a, b), repeat in events:
        for _ in range(repeat):
            q, _, p_base, v_base = plant.state()
            q_meas = q + rng.normal(0.0, 1e-4, 7) * (a if kind == "good" else 0.0)
            fb: Feedback | None = Feedback(t=now, q=q_meas, p_base=p_base + b, v_base=v_base)
            if kind == "none":
                fb = None
            elif kind == "repeat":
                fb = last_fb
            elif kind == "late":
                fb = Feedback(t=now - a, q=q, p_base=p_base)
            elif kind == "nan":
                fb = Feedback(t=now, q=np.full(7, np.nan), p_base=p_base)
            elif kind == "inf":
                fb = Feedback(t=now, q=q, p_base=math.inf)
            elif kind == "limit":
                bad = q.copy()
                bad[3] = arm.q_max[3] + 0.05 + a
                fb = Feedback(t=now, q=bad, p_base=p_base)
            elif kind == "jump":
                fb = Feedback(t=now, q=q, p_base=p_base + a)
            elif kind == "stop":
                ctl.request_stop()
            elif kind == "resume":
                ctl.resume()
            cmd = ctl.step(fb, now=now)
            assert math.isfinite(cmd.v_base) and np.isfinite(cmd.qdot).all()
            assert abs(cmd.v_base) <= v_max + 1e-12
            assert abs(cmd.v_base - v_prev) <= a_max * dt + 1e-12
            assert (np.abs(cmd.qdot) <= arm.qdot_max + 1e-12).all()
            if cmd.status not in (Status.RUNNING, Status.DEGRADED):
                assert not cmd.pump
            if cmd.status is not Status.RUNNING:
                assert cmd.reason or cmd.status is Status.FINISHED
            v_prev = cmd.v_base
            if fb is not None and kind == "good":
                last_fb = fb
            plant.apply(cmd.v_base, cmd.qdot)
            plant.advance(dt)
            now += dt
