"""The record of one run, the same whether a simulator or a robot (over ROS) produced it.

A :class:`RunLog` holds one row per control step in named columns (:data:`COLUMNS`), the status
changes (:class:`Event`), the settings and the row. What the controller measured is in columns
ending ``_meas``; what really happened (``_true``) is known only in simulation, so over ROS those
columns are absent rather than filled with measurements. :class:`StepRecorder` fills a log step
by step; :func:`write_log` and :func:`read_log` store it as a folder::

    log.json         source, finished, wall time, events, and anything extra (ROS timing)
    trajectory.csv   the columns, one row per control step (docs/trajectory.md)
    config.yaml      every setting of the run
    row.yaml         the row that was sprayed

``vinespray report LOG_DIR --out DIR`` turns such a folder into a full report.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vinespray.config import RunConfig, config_to_yaml, load_config
from vinespray.controller import Command, Feedback, SprayController, Status
from vinespray.controller.types import Fault, FloatArray
from vinespray.errors import VinesprayError
from vinespray.io_util import atomic_write
from vinespray.reference import LawnmowerReference
from vinespray.robot import Gen3Sprayer
from vinespray.row.io import load_row, save_row
from vinespray.row.model import Row

#: The log's format version (``log.json``).
LOG_VERSION = 1

#: Columns every log has, one row per control step: name -> width (docs/trajectory.md).
COLUMNS: dict[str, int] = {
    "t": 1,  # [s] controller time of the step (from the log's start)
    "tau": 1,  # [s] reference time
    "q_meas": 7,  # [rad] joint positions the step used (encoders; NaN while no feedback)
    "p_base_meas": 1,  # [m] base position the step used (odometry; NaN while no feedback)
    "v_base_meas": 1,  # [m/s] base velocity the step used (odometry)
    "v_base_cmd": 1,  # [m/s] commanded base velocity
    "qdot_cmd": 7,  # [rad/s] commanded joint velocities
    "pump": 1,  # 1 = pump commanded on
    "status": 1,  # vinespray.controller.Status.code (0 running ... 4 finished)
    "p_spray_meas": 3,  # [m] spray frame position from encoders + odometry, world
    "roll_meas": 1,  # [rad] roll of the spray frame from the encoders
    "p_star": 2,  # [m] MPC-planned [p_Sx, p_Sz] at this time (the paper's p_S*)
    "p_base_plan": 1,  # [m] planned base position
    "p_arm_x_plan": 1,  # [m] planned arm x offset p_Ax
    "mpc_solved": 1,  # 1 = an MPC solve ran in this step
    "mpc_ms": 1,  # [ms] its wall time (NaN when none ran)
    "mpc_slack": 1,  # softened state-bound violation of the last solve
    "tsc_ms": 1,  # [ms] wall time of the task-space step
    "manipulability": 1,  # of the 4D task Jacobian
}
#: Columns only a simulator knows (the plant's true state).
TRUE_COLUMNS: dict[str, int] = {
    "q_true": 7,  # [rad] true joint positions
    "p_base_true": 1,  # [m] true base position
    "v_base_true": 1,  # [m/s] true base velocity
}
#: Columns made after the run from the others (:func:`derived_columns`).
DERIVED_COLUMNS: dict[str, int] = {
    "d_spray_meas": 3,  # unit spray direction from the encoders, world
    "y_ref": 2,  # [m] lawnmower reference [p_Sx, p_Sz] at tau
    "ref_pump": 1,  # 1 = the reference has the pump on at tau
}
DERIVED_TRUE_COLUMNS: dict[str, int] = {
    "p_spray_true": 3,  # [m] true spray frame position, world
    "d_spray_true": 3,  # true unit spray direction, world
}


class Event(NamedTuple):
    """A change of the controller's status (or of its reason)."""

    t: float  # [s] log time
    status: Status
    fault: Fault | None
    reason: str


@dataclass(eq=False)
class RunLog:
    """One run: its settings, row, reference, columns and status changes."""

    config: RunConfig
    row: Row
    reference: LawnmowerReference
    columns: dict[str, FloatArray]
    events: list[Event] = field(default_factory=list)
    wall_time_s: float = math.nan  # [s]
    finished: bool = False  # the controller reached FINISHED (not a time limit or an abort)
    source: str = "simulation"  # or "ros"
    extra: dict[str, Any] = field(default_factory=dict)  # e.g. the ROS loop's timing

    @property
    def has_truth(self) -> bool:
        """True if the log has the plant's true state (a simulation)."""
        return "q_true" in self.columns

    def best(self, name: str) -> FloatArray:
        """The true column ``name_true`` when the log has it, else the measured ``name_meas``."""
        return self.columns[f"{name}_true" if self.has_truth else f"{name}_meas"]

    @property
    def statuses(self) -> list[Status]:
        """The status of each step."""
        return [Status.from_code(c) for c in self.columns["status"]]

    @property
    def sim_time_s(self) -> float:
        t = self.columns["t"]
        return float(t[-1] - t[0]) if t.size else 0.0

    @property
    def realtime_factor(self) -> float:
        wall = self.wall_time_s
        return self.sim_time_s / wall if wall > 0 and math.isfinite(wall) else math.inf

    @property
    def outcome(self) -> Event:
        """How the run ended: its last status, and when the controller went into it and why. A
        stop is dated and explained by its first status change (``stopping`` with the fault
        that caused it), not by the ``stopped`` that followed; a log without events gives the
        last step's status."""
        t = self.columns["t"]
        last = self.statuses[-1] if t.size else Status.RUNNING
        ending = [e for e in self.events if e.status is last]
        if not ending:
            return Event(float(t[-1]) if t.size else 0.0, last, None, "")
        if last not in (Status.STOPPING, Status.STOPPED):
            return ending[-1]
        end = max(i for i, e in enumerate(self.events) if e.status is last)
        first = end  # back to where this stop began
        while first > 0 and self.events[first - 1].status in (Status.STOPPING, Status.STOPPED):
            first -= 1
        stop = self.events[first : end + 1]
        reason = next((e.reason for e in stop if e.reason), "")
        fault = next((e.fault for e in stop if e.fault is not None), None)
        return Event(stop[0].t, last, fault, reason)

    def spray_pose_known(self) -> NDArray[np.bool_]:
        """(K,) True where the spray frame's pose (``best("p_spray")`` and ``best("d_spray")``)
        is finite. A robot's log has none before its first feedback, nor where the controller
        went on without feedback (after a stop on feedback it refused, say)."""
        p, d = self.best("p_spray"), self.best("d_spray")
        return np.asarray(np.isfinite(p).all(axis=1) & np.isfinite(d).all(axis=1))


class StepRecorder:
    """Builds a :class:`RunLog` one control step at a time (the simulator and the ROS node)."""

    def __init__(
        self,
        config: RunConfig,
        row: Row,
        controller: SprayController,
        *,
        reference: LawnmowerReference,
        truth: bool,
        source: str,
    ) -> None:
        self.config, self.row, self.ctl = config, row, controller
        self.reference = reference
        self.source = source
        self._layout = {**COLUMNS, **(TRUE_COLUMNS if truth else {})}
        self._rows: list[list[float]] = []
        self.events: list[Event] = []
        self._last: tuple[Status, str] | None = None
        self._wall0 = time.perf_counter()
        self._nan_q = np.full(7, math.nan)

    @property
    def n(self) -> int:
        """Steps recorded."""
        return len(self._rows)

    def record(
        self,
        t: float,
        fb: Feedback | None,
        cmd: Command,
        *,
        q_true: FloatArray | None = None,
        p_base_true: float = math.nan,
        v_base_true: float = math.nan,
    ) -> Event | None:
        """Add the step at log time ``t`` [s] that used feedback ``fb`` and sent ``cmd``;
        returns the :class:`Event` if the status or its reason changed."""
        info = self.ctl.info
        q_meas, p_meas, v_meas = (
            (self._nan_q, math.nan, math.nan) if fb is None else (fb.q, fb.p_base, fb.v_base)
        )
        row = [
            t,
            self.ctl.tau,
            *q_meas.tolist(),
            p_meas,
            v_meas,
            cmd.v_base,
            *cmd.qdot.tolist(),
            float(cmd.pump),
            cmd.status.code,
            *info.p_world_spray.tolist(),
            info.roll,
            *info.p_star.tolist(),
            info.p_base_plan,
            info.p_arm_x_plan,
            float(info.mpc_solved),
            1e3 * info.mpc_time_s if info.mpc_solved else math.nan,
            info.mpc_slack,
            1e3 * info.tsc_time_s,
            info.manipulability,
        ]
        if "q_true" in self._layout:
            q = self._nan_q if q_true is None else q_true
            row += [*q.tolist(), p_base_true, v_base_true]
        self._rows.append(row)
        if (cmd.status, cmd.reason) != self._last:
            self._last = (cmd.status, cmd.reason)
            event = Event(t, cmd.status, cmd.fault, cmd.reason)
            self.events.append(event)
            return event
        return None

    def log(
        self, *, arm: Gen3Sprayer, finished: bool, extra: dict[str, Any] | None = None
    ) -> RunLog:
        """The log so far, with the derived columns (:func:`derived_columns`)."""
        columns = split_columns(self._rows, self._layout)
        columns.update(derived_columns(columns, arm=arm, reference=self.reference))
        return RunLog(
            config=self.config,
            row=self.row,
            reference=self.reference,
            columns=columns,
            events=list(self.events),
            wall_time_s=time.perf_counter() - self._wall0,
            finished=finished,
            source=self.source,
            extra=dict(extra or {}),
        )


class RecordError(VinesprayError, ValueError):
    """Rows that do not fit their layout."""


def split_columns(rows: list[list[float]], layout: dict[str, int]) -> dict[str, FloatArray]:
    """Rows of numbers, each the values of ``layout`` (name -> width) one after the other, as
    columns: (K,) for width 1, else (K, width)."""
    width = sum(layout.values())
    bad = next((i for i, row in enumerate(rows) if len(row) != width), None)
    if bad is not None:
        raise RecordError(f"row {bad} has {len(rows[bad])} values, expected {width}")
    table = np.array(rows, dtype=float).reshape(len(rows), width)
    columns: dict[str, FloatArray] = {}
    start = 0
    for name, w in layout.items():
        block = table[:, start : start + w]
        columns[name] = block[:, 0].copy() if w == 1 else block.copy()
        start += w
    return columns


def spray_poses(
    q: FloatArray, p_base: FloatArray, arm: Gen3Sprayer
) -> tuple[FloatArray, FloatArray]:
    """World spray positions (K, 3) [m] and unit directions (K, 3) for joint positions ``q``
    (K, 7) and base positions ``p_base`` (K,); NaN where an input is not finite."""
    n = q.shape[0]
    p_world, d_world = np.full((n, 3), math.nan), np.full((n, 3), math.nan)
    finite = np.isfinite(q).all(axis=1) & np.isfinite(p_base)
    for i in np.flatnonzero(finite):
        p_arm, d_arm = arm.spray_point_direction(q[i])
        p_world[i] = np.add(p_arm, arm.mount_offset)
        p_world[i, 0] += p_base[i]
        d_world[i] = d_arm
    return p_world, d_world


def derived_columns(
    columns: dict[str, FloatArray], *, arm: Gen3Sprayer, reference: LawnmowerReference
) -> dict[str, FloatArray]:
    """The :data:`DERIVED_COLUMNS` (and, with the true state, :data:`DERIVED_TRUE_COLUMNS`) of
    recorded columns: spray directions from the joint positions, the reference at ``tau``."""
    tau = columns["tau"]
    out: dict[str, FloatArray] = {
        "d_spray_meas": spray_poses(columns["q_meas"], columns["p_base_meas"], arm)[1],
        "y_ref": np.asarray(reference.position(tau), dtype=float).reshape(tau.size, 2),
        "ref_pump": np.asarray(reference.pump(tau), dtype=float).reshape(tau.size),
    }
    if "q_true" in columns:
        out["p_spray_true"], out["d_spray_true"] = spray_poses(
            columns["q_true"], columns["p_base_true"], arm
        )
    return out


# ----------------------------------------------------------------------------- on disk


class LogError(VinesprayError):
    """A run-log folder is missing a file or holds something that is not a run log."""


def write_log(log: RunLog, out_dir: str | Path) -> list[Path]:
    """Write ``log`` into the folder ``out_dir`` (each file atomically); returns the files."""
    from vinespray.trajectory_csv import write_trajectory_csv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "version": LOG_VERSION,
        "source": log.source,
        "finished": log.finished,
        "wall_time_s": log.wall_time_s if math.isfinite(log.wall_time_s) else None,
        "reference_duration_s": log.reference.duration,
        "events": [
            {
                "t": e.t,
                "status": e.status.value,
                "fault": None if e.fault is None else e.fault.value,
                "reason": e.reason,
            }
            for e in log.events
        ],
        **({"extra": log.extra} if log.extra else {}),
    }
    paths = [out / "log.json", out / "config.yaml", out / "row.yaml", out / "trajectory.csv"]
    with atomic_write(paths[0]) as fh:
        json.dump(meta, fh, indent=1)
        fh.write("\n")
    with atomic_write(paths[1]) as fh:
        fh.write(config_to_yaml(log.config))
    save_row(log.row, paths[2])
    write_trajectory_csv(log.columns, paths[3])
    return paths


def read_log(log_dir: str | Path) -> RunLog:
    """Read a folder written by :func:`write_log` (a simulated run or the ROS controller's
    ``~log_dir``). Every problem of its files (not JSON, a field of the wrong type, a
    trajectory cut short, a bad number, a status that is none) is a one-line :class:`LogError`
    naming the file and the place; a log whose ``finished`` its trajectory does not bear out
    is refused rather than reported as a finished run."""
    from vinespray.assembly import build_run
    from vinespray.io_util import path_kind

    folder = Path(log_dir)
    meta_path = folder / "log.json"
    kind = path_kind(folder, what="run log folder", error=LogError)
    if kind == "missing":
        raise LogError(f"{folder}: no such folder (expected a run's log folder)")
    if kind == "file":
        raise LogError(f"{folder}: is a file, not a run's log folder")
    for name in ("log.json", "config.yaml", "row.yaml", "trajectory.csv"):
        if not (folder / name).is_file():
            raise LogError(f"{folder}: not a vinespray run log (no {name})")
    meta = _read_meta(meta_path)
    config = load_config(folder / "config.yaml")
    row = load_row(folder / "row.yaml")
    csv_path = folder / "trajectory.csv"
    flat, lines = _read_trajectory(csv_path)
    columns = _unflatten(flat, csv_path)
    _check_columns(columns, csv_path, lines=lines)
    last = Status.from_code(columns["status"][-1])
    if meta["finished"] and last is not Status.FINISHED:
        raise LogError(
            f"{meta_path}: finished = true, but the last step of {csv_path.name} (t = "
            f"{columns['t'][-1]:g} s) is {last.value}: the trajectory is cut short, or not "
            "this run's"
        )
    parts = build_run(config, row)
    return RunLog(
        config=config,
        row=row,
        reference=parts.reference,
        columns=columns,
        events=meta["events"],
        wall_time_s=meta["wall_time_s"],
        finished=meta["finished"],
        source=meta["source"],
        extra=meta["extra"],
    )


def _read_meta(path: Path) -> dict[str, Any]:
    """``log.json``, its fields checked: ``version``, ``finished`` (a JSON true or false),
    ``source``, ``wall_time_s`` (a number >= 0 or null), ``extra`` (an object) and
    ``events`` (``t`` [s] finite, a known ``status`` and ``fault``, a ``reason`` text)."""
    from vinespray.io_util import read_text
    from vinespray.row.io import finite_number, show

    try:
        meta = json.loads(read_text(path, what="run log", error=LogError))
    except ValueError as exc:
        raise LogError(f"{path}: not a vinespray run log (not JSON: {exc})") from None
    if not isinstance(meta, dict):
        raise LogError(f"{path}: not a vinespray run log (expected an object, got {show(meta)})")

    def fail(where: str, value: Any, what: str) -> LogError:
        return LogError(f"{path}: {where} = {show(value)}: {what}")

    version = meta.get("version")
    if isinstance(version, bool) or version != LOG_VERSION:
        raise fail("version", version, f"expected {LOG_VERSION}")
    finished = meta.get("finished", False)
    if not isinstance(finished, bool):
        raise fail("finished", finished, "expected true or false")
    source = meta.get("source", "simulation")
    if not isinstance(source, str):
        raise fail("source", source, "expected a text")
    wall = meta.get("wall_time_s")
    wall_s = (
        math.nan if wall is None else finite_number(wall, f"{path}: wall_time_s", error=LogError)
    )
    if wall_s < 0:
        raise fail("wall_time_s", wall, "must be >= 0 (or null)")
    extra = meta.get("extra", {})
    if not isinstance(extra, dict):
        raise fail("extra", extra, "expected an object")
    raw_events = meta.get("events")
    if not isinstance(raw_events, list):
        raise fail("events", raw_events, "expected a list of status changes")
    events = []
    for i, e in enumerate(raw_events):
        at = f"events[{i}]"
        if not isinstance(e, dict):
            raise fail(at, e, "expected an object with t, status, fault, reason")
        missing = [k for k in ("t", "status", "fault", "reason") if k not in e]
        if missing:
            raise LogError(f"{path}: {at}.{missing[0]}: missing")
        t = finite_number(e["t"], f"{path}: {at}.t", error=LogError)
        try:
            status = Status(e["status"])
        except (ValueError, TypeError):
            known = ", ".join(s.value for s in Status)
            raise fail(f"{at}.status", e["status"], f"expected one of {known}") from None
        try:
            fault = Fault(e["fault"]) if e["fault"] is not None else None
        except (ValueError, TypeError):
            raise fail(f"{at}.fault", e["fault"], "expected null or a known fault") from None
        if not isinstance(e["reason"], str):
            raise fail(f"{at}.reason", e["reason"], "expected a text")
        events.append(Event(t, status, fault, e["reason"]))
    return {
        "finished": finished,
        "source": source,
        "wall_time_s": wall_s,
        "extra": extra,
        "events": events,
    }


def _read_trajectory(path: Path) -> tuple[dict[str, FloatArray], list[int]]:
    """The flat columns of ``trajectory.csv`` and the file's line number of each step (blank
    lines are skipped); a file that is not such a table (not UTF-8, a line cut short, a cell
    that is no number, no steps) is one line naming the line."""
    import warnings

    from vinespray.io_util import read_text
    from vinespray.trajectory_csv import read_trajectory_csv

    text = read_text(path, what="trajectory", error=LogError)
    lines = text.splitlines()
    header = lines[0].split(",") if lines else []
    if not header or header == [""]:
        raise LogError(f"{path}: empty (expected a header line and one line per step)")
    if len(set(header)) != len(header):
        twice = next(name for name in header if header.count(name) > 1)
        raise LogError(f"{path}: line 1: column {twice} appears twice")
    body = [(n, line) for n, line in enumerate(lines[1:], start=2) if line.strip()]
    if not body:
        raise LogError(f"{path}: no steps after the header line")
    for number, line in body:  # (the slow pass only to name what loadtxt would refuse)
        cells = line.split(",")
        if len(cells) != len(header):
            raise LogError(
                f"{path}: line {number}: has {len(cells)} values, the header has "
                f"{len(header)} (a trajectory cut short?)"
            )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return read_trajectory_csv(path), [number for number, _ in body]
    except ValueError:
        pass
    for number, line in body:
        for name, cell in zip(header, line.split(","), strict=True):
            try:
                float(cell)
            except ValueError:
                raise LogError(
                    f"{path}: line {number}: {name} = {cell.strip()[:30]!r}: expected a number"
                ) from None
    raise LogError(f"{path}: not a trajectory table")


def _check_columns(columns: dict[str, FloatArray], path: Path, *, lines: list[int]) -> None:
    """The columns every step needs: ``t`` and ``tau`` finite and ``t`` increasing, ``status`` a
    status code, ``pump`` 0 or 1; one line naming the first line (step) that is not."""

    def fail(k: int, name: str, what: str) -> LogError:
        return LogError(f"{path}: line {lines[k]}: {name} = {float(columns[name][k])!r}: {what}")

    for name in ("t", "tau", "status", "pump"):
        bad = np.flatnonzero(~np.isfinite(columns[name]))
        if bad.size:
            raise fail(int(bad[0]), name, "must be a finite number")
    t = columns["t"]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise fail(k, "t", f"must be greater than the step before's {float(t[k - 1])!r} [s]")
    codes = columns["status"]
    bad = np.flatnonzero((codes != np.round(codes)) | (codes < 0) | (codes >= len(Status)))
    if bad.size:
        raise fail(int(bad[0]), "status", f"expected a status code 0..{len(Status) - 1}")
    bad = np.flatnonzero((columns["pump"] != 0) & (columns["pump"] != 1))
    if bad.size:
        raise fail(int(bad[0]), "pump", "expected 0 or 1")


def _unflatten(flat: dict[str, FloatArray], path: Path) -> dict[str, FloatArray]:
    """Columns by name from the CSV's split ones (``q_meas_1..7``, ``p_spray_meas_x/y/z``)."""
    from vinespray.trajectory_csv import column_names

    layouts = {**COLUMNS, **DERIVED_COLUMNS, **TRUE_COLUMNS, **DERIVED_TRUE_COLUMNS}
    out: dict[str, FloatArray] = {}
    for name, width in layouts.items():
        example = {name: np.zeros((1, width)) if width > 1 else np.zeros(1)}
        parts = column_names(example)
        if all(p in flat for p in parts):
            out[name] = flat[parts[0]] if width == 1 else np.column_stack([flat[p] for p in parts])
        elif name in COLUMNS:
            raise LogError(f"{path}: column {parts[0]} is missing")
    return out
