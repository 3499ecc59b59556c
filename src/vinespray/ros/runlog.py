"""The controller node's own record of a run, in the simulator's layout (plain Python, no ROS).

Over ROS the controller knows only what it measures, so the trajectory's "true" columns
(``q``, ``p_base``, ``v_base``, ``p_spray``, ``d_spray``) hold the measured values the step used;
everything else is as in :data:`vinespray.sim.loop.LAYOUT`. The result is a
:class:`~vinespray.sim.loop.SimRun`, so :func:`vinespray.report.metrics.run_metrics` and
:func:`vinespray.report.bag.write_bags` work on it unchanged. Timing of the ROS loop is kept in
separate columns (``TIMING``).
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

from vinespray.config import RunConfig
from vinespray.controller import Command, Feedback, SprayController
from vinespray.controller.types import FloatArray
from vinespray.io_util import atomic_write
from vinespray.reference import LawnmowerReference
from vinespray.report.metrics import run_metrics, summary_stats
from vinespray.report.trajectory import write_trajectory_csv
from vinespray.robot import Gen3Sprayer
from vinespray.row.model import Row
from vinespray.sim.loop import STEP_LAYOUT, SimRun, fill_after_run, step_row
from vinespray.sim.recorder import Recorder

log = logging.getLogger(__name__)

#: Per-step timing of the ROS loop.
TIMING: dict[str, int] = {
    "t": 1,  # [s] controller (ROS) time of the step, from RunLog.t0
    "fb_t": 1,  # [s] stamp of the feedback used, from RunLog.t0 (NaN: none)
    "fb_new": 1,  # 1 = the feedback was new in this step
    "extrapolated": 1,  # 1 = ROS time had stopped: the step ran on extrapolated wall time
    "step_ms": 1,  # [ms] wall time from the start of the step to the commands being published
    "latency_ms": 1,  # [ms] wall time from the new feedback's arrival to the commands published
}


class RunLog:
    """Records one row per control step of a controller driven over ROS."""

    def __init__(
        self, config: RunConfig, row: Row, controller: SprayController, arm: Gen3Sprayer
    ) -> None:
        self.config = config
        self.row = row
        self.ctl = controller
        self.arm = arm
        self.reference: LawnmowerReference = controller.reference  # type: ignore[assignment]
        capacity = int(1.3 * (self.reference.duration + 10.0) * config.controller.control_rate)
        self._rec = Recorder(STEP_LAYOUT, capacity=capacity)
        self._timing = Recorder(TIMING, capacity=capacity)
        self.events: list[tuple[float, str, str]] = []
        self._last_status: tuple[str, str] | None = None
        self._wall0 = time.perf_counter()
        #: [s] whole second of the first step's ROS time; the log's times are relative to it
        #: (0 on sim time; on wall time it keeps the CSV's 9 digits for the fraction)
        self.t0: float | None = None

    @property
    def n(self) -> int:
        """Number of recorded steps."""
        return self._rec.n

    def record(
        self,
        now: float,
        fb: Feedback | None,
        cmd: Command,
        *,
        fb_new: bool,
        extrapolated: bool,
        step_ms: float,
        latency_ms: float,
    ) -> bool:
        """Add the step at controller time ``now`` [s]; True if the status or reason changed."""
        if self.t0 is None:
            self.t0 = float(math.floor(now))
        now -= self.t0
        # the robot's state as the controller received it (p_spray etc. filled in by run())
        if fb is not None:
            q, p_base, v_base = fb.q.tolist(), fb.p_base, fb.v_base
        else:
            q, p_base, v_base = [math.nan] * 7, math.nan, math.nan
        self._rec.append(
            step_row(now, self.ctl, cmd, q=q, p_base=p_base, v_base=v_base, p_base_meas=p_base)
        )
        self._timing.append(
            [
                now,
                fb.t - self.t0 if fb is not None else math.nan,
                float(fb_new),
                float(extrapolated),
                step_ms,
                latency_ms,
            ]
        )
        status = (cmd.status.value, cmd.reason)
        if status != self._last_status:
            self._last_status = status
            self.events.append((now, *status))
            return True
        return False

    def run(self) -> SimRun:
        """The recorded run (``wall_time_s`` from construction until now)."""
        return SimRun(
            config=self.config,
            row=self.row,
            reference=self.reference,
            columns=self._columns(),
            wall_time_s=time.perf_counter() - self._wall0,
            events=list(self.events),
            finished=self.ctl.done,
        )

    def _columns(self) -> dict[str, FloatArray]:
        columns = self._rec.columns()
        fill_after_run(columns, arm=self.arm, reference=self.reference)
        return columns

    def timing(self) -> dict[str, Any]:
        """Statistics of the ROS loop: step and latency [ms], steps on extrapolated time."""
        c = self._timing.columns()
        new = c["fb_new"] > 0
        return {
            "steps": int(c["t"].size),
            "new_feedback_steps": int(new.sum()),
            "extrapolated_steps": int((c["extrapolated"] > 0).sum()),
            "step_ms": summary_stats(c["step_ms"]),
            "latency_ms": summary_stats(c["latency_ms"][new]),
        }

    def write(self, out_dir: str | Path, *, bags: bool = False) -> dict[str, Any]:
        """Write ``trajectory.csv``, ``timing.csv``, ``events.json`` and ``metrics.json`` (with the
        loop timing under ``"ros"``) into ``out_dir``, and ``run.bag``/``run.mcap`` if ``bags``;
        return the metrics."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        run = self.run()
        metrics = run_metrics(run)
        metrics["ros"] = {"t0_s": self.t0 or 0.0, **self.timing()}
        write_trajectory_csv(run.columns, out / "trajectory.csv")
        write_trajectory_csv(self._timing.columns(), out / "timing.csv")
        with atomic_write(out / "events.json") as fh:
            json.dump([list(e) for e in run.events], fh, indent=1)
        if bags:
            from vinespray.report.bag import write_bags

            paths = write_bags(run, out, start_time=self.t0 or 0.0)
            metrics["bags"] = [str(p) for p in paths]
        with atomic_write(out / "metrics.json") as fh:
            json.dump(metrics, fh, indent=2)
        log.info("wrote the run log to %s", out)
        return metrics
