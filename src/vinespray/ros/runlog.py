"""The controller node's record of a run: a :class:`vinespray.runlog.RunLog` without truth.

Over ROS the controller knows only what it measures, so the log has the measured columns and no
``_true`` ones; ``vinespray report LOG_DIR`` turns it into the same report as a simulated run.
The ROS loop's own timing is kept beside it (``timing.csv``, and ``ros`` in ``log.json``).
Plain Python, no ROS imports.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.assembly import RunParts
from vinespray.controller import Command, Feedback
from vinespray.controller.types import FloatArray
from vinespray.evaluation import summary_stats
from vinespray.runlog import Event, RunLog, StepRecorder, write_log
from vinespray.trajectory_csv import write_trajectory_csv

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


class RosRunLog:
    """Records one row per control step of a controller driven over ROS."""

    def __init__(self, parts: RunParts) -> None:
        self.parts = parts
        self.reference = parts.reference
        self._recorder = StepRecorder(
            parts.config,
            parts.row,
            parts.controller,
            reference=parts.reference,
            truth=False,
            source="ros",
        )
        self._timing: list[list[float]] = []
        #: the MPC plans published on vinespray/plan: (log time [s], (N+1, 2) world [x, z] [m])
        self.plans: list[tuple[float, FloatArray]] = []
        #: [s] whole second of the first step's ROS time; the log's times are relative to it
        #: (0 on sim time; on wall time it keeps the CSV's 9 digits for the fraction)
        self.t0: float | None = None
        #: [s] added to the steps' times since ROS time last went back, so that the log's time
        #: keeps increasing (the report's deposit and read_log need it; the node stops safely
        #: on such a jump, and its log must still read): each jump puts the next step one
        #: control period after the step before it
        self._shift = 0.0
        self._last: float | None = None  # [s] log time of the last step

    @property
    def n(self) -> int:
        """Number of recorded steps."""
        return self._recorder.n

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
    ) -> Event | None:
        """Add the step at controller time ``now`` [s]; the :class:`Event` if the status or its
        reason changed. The log's times are ``now`` from :attr:`t0`, increasing even when ROS
        time goes back (see ``_shift``; ``timing.csv`` is on the same times)."""
        if self.t0 is None:
            self.t0 = float(math.floor(now))
        now -= self.t0
        if self._last is not None and now + self._shift <= self._last:  # ROS time went back
            self._shift = self._last + self.parts.config.controller.control_dt - now
        now += self._shift
        self._last = now
        self._timing.append(
            [
                now,
                fb.t - self.t0 + self._shift if fb is not None else math.nan,
                float(fb_new),
                float(extrapolated),
                step_ms,
                latency_ms,
            ]
        )
        if fb is not None:  # the log's times are relative to t0, its feedback's stamp too
            fb = fb._replace(t=fb.t - self.t0 + self._shift)
        return self._recorder.record(now, fb, cmd)

    def record_plan(self, now: float, xz_world: FloatArray) -> None:
        """Keep the MPC plan published at controller time ``now`` [s] (for the bags): its
        planned spray positions, (N+1, 2) world [x, z] [m]."""
        if self.t0 is not None:
            self.plans.append((now - self.t0 + self._shift, np.array(xz_world, dtype=float)))

    def run(self) -> RunLog:
        """The recorded run (``wall_time_s`` from construction until now)."""
        return self._recorder.log(
            arm=self.parts.arm,
            finished=self.parts.controller.done,
            extra={"ros": {"t0_s": self.t0 or 0.0, **self.timing()}},
        )

    def _timing_columns(self) -> dict[str, FloatArray]:
        table = np.array(self._timing, dtype=float).reshape(len(self._timing), len(TIMING))
        return {name: table[:, i] for i, name in enumerate(TIMING)}

    def timing(self) -> dict[str, Any]:
        """Statistics of the ROS loop: step and latency [ms], steps on extrapolated time."""
        c = self._timing_columns()
        new = c["fb_new"] > 0
        return {
            "steps": int(c["t"].size),
            "new_feedback_steps": int(new.sum()),
            "extrapolated_steps": int((c["extrapolated"] > 0).sum()),
            "step_ms": summary_stats(c["step_ms"]),
            "latency_ms": summary_stats(c["latency_ms"][new]),
        }

    def write(
        self,
        out_dir: str | Path,
        *,
        bags: bool = False,
        status_rate: float = 10.0,
        viz_rate: float = 2.0,
        progress: Callable[[float], None] | None = None,
    ) -> RunLog:
        """Write the run log (:func:`vinespray.runlog.write_log`) and ``timing.csv`` into
        ``out_dir``, and ``run.bag``/``run.mcap`` if ``bags`` (diagnostics at ``status_rate``,
        the recorded plans at ``viz_rate`` [Hz], as the node published them;
        ``progress(fraction)`` follows their writing); return the log."""
        out = Path(out_dir)
        run = self.run()
        write_log(run, out)
        write_trajectory_csv(self._timing_columns(), out / "timing.csv")
        if bags:
            from vinespray.report.bag import write_bags

            write_bags(
                run,
                out,
                start_time=self.t0 or 0.0,
                plans=self.plans,
                status_rate=status_rate,
                viz_rate=viz_rate,
                progress=progress,
            )
        log.info("wrote the run log to %s", out)
        return run
