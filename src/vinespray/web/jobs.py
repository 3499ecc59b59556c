"""Simulations started from the page, run one at a time in a background thread.

:func:`run_simulation` is the only place the editor calls the simulator and the report writer,
so a change of their interface is adapted here alone.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vinespray.config import RunConfig
from vinespray.errors import VinesprayError, one_line
from vinespray.evaluation import run_problems
from vinespray.row.model import Row

log = logging.getLogger(__name__)


def run_simulation(
    row: Row,
    config: RunConfig,
    out_dir: Path,
    progress: Callable[[float], None],
) -> dict[str, Any]:
    """Spray ``row`` on the kinematic plant, write the run's directory ``out_dir`` (report,
    metrics, figures) and answer its metrics; ``progress(fraction)`` as the run goes."""
    from vinespray.report.run_report import write_run_report
    from vinespray.sim.loop import simulate

    kinematic = config.replace(sim=dataclasses.replace(config.sim, plant="kinematic"))
    run = simulate(kinematic, row, progress=progress)
    metrics = write_run_report(run, out_dir, title=f"vinespray edit: {row.display_name}")
    return metrics


#: the figures the page shows first, in this order; any others follow by name
FIGURE_ORDER = ("tracking_reference.png", "x_components.png", "dose.png", "tracking_optimal.png")


def _figure_rank(name: str) -> tuple[int, str]:
    return (FIGURE_ORDER.index(name) if name in FIGURE_ORDER else len(FIGURE_ORDER), name)


@dataclass
class Job:
    """One simulation: ``state`` is "running", "done" or "failed"."""

    id: str
    out_dir: Path
    state: str = "running"
    progress: float = 0.0
    metrics: dict[str, Any] | None = None
    error: str | None = None
    figures: list[str] = field(default_factory=list)  # file names in out_dir

    def view(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "state": self.state,
            "progress": self.progress,
            "metrics": self.metrics,
            "error": self.error,
        }


#: runs that may wait or run at once (each takes a core for seconds to minutes)
MAX_WAITING = 4


class JobsBusy(VinesprayError):
    """Too many simulations are waiting already (HTTP 400)."""


Runner = Callable[[Row, RunConfig, Path, Callable[[float], None]], dict[str, Any]]


class Jobs:
    """Simulations by id, run one after the other by one worker thread (runs queue rather than
    share the cores). The thread is a daemon: stopping the editor does not wait for a run."""

    def __init__(self, *, runner: Runner = run_simulation) -> None:
        self._runner = runner
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._queue: queue.Queue[tuple[Job, Row, RunConfig] | None] = queue.Queue()
        self._worker: threading.Thread | None = None

    def start(self, row: Row, config: RunConfig, *, out_dir: Path | None, runs_dir: Path) -> Job:
        """Queue a run of ``row``; it writes ``out_dir``, or ``runs_dir/run-<id>`` if None.
        Raises :class:`JobsBusy` when :data:`MAX_WAITING` runs are already waiting or running."""
        with self._lock:
            waiting = sum(1 for j in self._jobs.values() if j.state == "running")
            if waiting >= MAX_WAITING:
                raise JobsBusy(
                    f"{waiting} simulations are waiting or running (at most {MAX_WAITING}); "
                    "start this one when one has finished"
                )
            job_id = str(len(self._jobs) + 1)
            job = Job(id=job_id, out_dir=out_dir or runs_dir / f"run-{job_id}")
            self._jobs[job.id] = job
            if self._worker is None:
                self._worker = threading.Thread(
                    target=self._work, name="vinespray-sim", daemon=True
                )
                self._worker.start()
        self._queue.put((job, row, config))
        return job

    def get(self, job_id: str) -> Job | None:
        with self._lock:
            return self._jobs.get(job_id)

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            self._run(*item)

    def _run(self, job: Job, row: Row, config: RunConfig) -> None:
        def progress(fraction: float) -> None:
            job.progress = min(max(float(fraction), 0.0), 0.99)

        try:
            metrics = self._runner(row, config, job.out_dir, progress)
            # the metrics as written (plain JSON), not the objects in memory
            metrics_file = job.out_dir / "metrics.json"
            if metrics_file.is_file():
                metrics = json.loads(metrics_file.read_text(encoding="utf-8"))
            job.figures = sorted((p.name for p in job.out_dir.glob("*.png")), key=_figure_rank)
            job.metrics = metrics
            job.progress = 1.0
            problems = run_problems(metrics, config)  # a run that went wrong never reads done
            job.error = "; ".join(problems) if problems else None
            job.state = "failed" if problems else "done"
        except Exception as exc:  # any failure is the job's state, shown as one line
            log.exception("simulation %s failed", job.id)
            job.error = one_line(exc)
            job.state = "failed"

    def shutdown(self) -> None:
        """Let the worker end after the run in progress; queued runs are dropped."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                item[0].state, item[0].error = "failed", "the editor stopped before it began"
        self._queue.put(None)
