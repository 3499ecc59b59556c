"""A whole block as one mission: plan the passes, simulate them (resumably), add up the route.

:func:`run_mission` plans the passes (:mod:`vinespray.mission.plan`), simulates those the store
does not hold yet on an executor (:mod:`vinespray.mission.executors`), stores each finished pass
as soon as it arrives, places the refills from the passes' liquid and returns the
``mission.json`` content with the plan and the route it was added up on (a
:class:`MissionResult`: :func:`vinespray.mission.report.write_mission` draws those very passes
and legs, it does not plan again). A pass's result is keyed by a hash of everything it depends
on (the row as simulated, every setting, its seed, the vinespray version), so a resumed mission
reuses exactly the passes an uninterrupted one would compute, and the same inputs give the same
file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vinespray import __version__
from vinespray.config import RunConfig
from vinespray.errors import VinesprayError, one_line
from vinespray.io_util import atomic_write, check_writable, make_dirs
from vinespray.mission.block import Block
from vinespray.mission.executors import Executor, SerialExecutor
from vinespray.mission.plan import Leg, Pass, place_refills, plan, route, totals
from vinespray.mission.run_pass import PASS_METRICS, run_pass
from vinespray.row.io import row_to_mapping, show
from vinespray.row.model import Row
from vinespray.schema import to_mapping

log = logging.getLogger(__name__)

PASSES_DIR = "passes"
MISSION_JSON = "mission.json"
_KEY = re.compile(r"[0-9a-f]{32}\.json")
#: keys of ``mission.json`` that depend on the machine and the run, not on the inputs
RUN_KEYS = ("run",)
PASS_RUN_KEYS = ("wall_s", "cpu_s", "reused")


class MissionError(VinesprayError):
    """A mission cannot start (output directory, nothing to resume, ...)."""


@dataclass(frozen=True)
class PassTask:
    """What a worker needs to simulate one pass (picklable)."""

    key: str
    label: str
    row: Row
    config: RunConfig


@dataclass(frozen=True)
class MissionResult:
    """A mission's outcome: the ``mission.json`` content ``doc`` and the plan (``passes``, in
    the order driven) and route (``legs``, with their drawn paths) it was added up on."""

    block: Block = field(repr=False)
    passes: tuple[Pass, ...] = field(repr=False)
    legs: tuple[Leg, ...] = field(repr=False)
    doc: dict[str, Any] = field(repr=False)


def execute(task: PassTask) -> dict[str, Any]:
    """Simulate one pass; errors are returned as ``{"error": ...}``, never raised. A pass the
    controller did not finish (time limit) is an error too, with its metrics kept."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        out: dict[str, Any] = run_pass(task.row, task.config)
        if not out["finished"]:
            out["error"] = "the controller did not finish the row (time limit reached)"
    except Exception as exc:
        out = {"error": one_line(exc)}
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - cpu0
    return out


def pass_seed(base_seed: int, p: Pass) -> int:
    """The seed of pass ``p``'s random numbers: from the configuration's seed, its row and side
    (so it does not depend on the order, the executor or the worker)."""
    seq = np.random.SeedSequence([base_seed, p.row_index, 0 if p.side == "left" else 1])
    return int(seq.generate_state(1)[0] >> 1)


def row_config(block: Block, index: int, *, config: RunConfig | None) -> RunConfig:
    """The settings of row ``index``'s passes as given: ``config`` if given, else the row's,
    the block's or the defaults."""
    return config or block.rows[index].config or block.config or RunConfig()


def config_warnings(block: Block, *, config: RunConfig | None = None) -> list[str]:
    """The warnings of the settings the mission's rows are sprayed with
    (:meth:`RunConfig.warnings`), each once: those of ``config`` (or of the block's, for the
    rows without their own) as they are, those of rows' own configurations with the names of
    the rows that have them (one line for the rows whose files give the same warning)."""
    said: dict[tuple[str, bool], list[str]] = {}  # (message, from a row's own) -> those rows
    for r in block.rows:
        if r.left is None and r.right is None:
            continue  # (no pass)
        own = config is None and r.config is not None
        for message in row_config(block, r.index, config=config).warnings():
            said.setdefault((message, own), []).append(r.name)
    return [
        f"{_rows(names)}: {message}" if own else message for (message, own), names in said.items()
    ]


def _rows(names: list[str]) -> str:
    return f"row{'s' if len(names) > 1 else ''} {', '.join(names)}"


def pass_config(block: Block, p: Pass, *, config: RunConfig | None, plant: str | None) -> RunConfig:
    """The settings of pass ``p``: its row's (:func:`row_config`); ``plant`` overrides
    ``sim.plant``; its own seed (:func:`pass_seed`)."""
    cfg = row_config(block, p.row_index, config=config)
    sim = cfg.sim
    if plant is not None:
        sim = dataclasses.replace(sim, plant=plant)  # type: ignore[arg-type]
    return cfg.replace(sim=dataclasses.replace(sim, seed=pass_seed(sim.seed, p)))


def pass_key(row: Row, config: RunConfig) -> str:
    """A hash of everything a pass's result depends on."""
    inputs = {"row": row_to_mapping(row), "config": to_mapping(config), "vinespray": __version__}
    text = json.dumps(inputs, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def pass_tasks(
    block: Block, passes: list[Pass], *, config: RunConfig | None = None, plant: str | None = None
) -> list[PassTask]:
    """One task per pass, in the order of ``passes``."""
    tasks = []
    for p in passes:
        row = p.sim_row()
        cfg = pass_config(block, p, config=config, plant=plant)
        tasks.append(PassTask(key=pass_key(row, cfg), label=p.label, row=row, config=cfg))
    return tasks


class PassStore:
    """Finished passes, one JSON file each under ``DIR/passes/``, written atomically."""

    def __init__(self, out: Path) -> None:
        self.dir = out / PASSES_DIR

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored result of ``key``, or None (absent, unreadable or damaged: computed
        again). A stored result is a finished pass: :data:`PASS_METRICS` with ``finished``
        true and finite numbers (a file edited by hand or half-restored is not reused)."""
        try:
            data = json.loads(self.path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        result = data.get("result") if isinstance(data, dict) else None
        if not isinstance(result, dict) or data.get("key") != key:
            return None
        problem = _stored_problem(result)
        if problem is not None:
            log.warning("%s: %s; simulating the pass again", self.path(key), problem)
            return None
        return result

    def put(self, key: str, label: str, result: dict[str, Any]) -> None:
        with atomic_write(self.path(key)) as fh:
            json.dump({"key": key, "pass": label, "result": result}, fh, indent=1)

    def clear(self) -> int:
        """Remove the pass files this store wrote (nothing else); their number."""
        n = 0
        if self.dir.is_dir():
            for path in self.dir.iterdir():
                if _KEY.fullmatch(path.name):
                    path.unlink()
                    n += 1
        return n


def _stored_problem(result: dict[str, Any]) -> str | None:
    """What makes a stored pass result unusable (starting with the field), else None."""
    if "error" in result or result.get("finished") is not True:
        return f"finished = {show(result.get('finished'))}: a stored pass is a finished one"
    for name in PASS_METRICS:
        if name == "finished":
            continue
        value = result.get(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{name} = {show(value)}: expected a number"
        if not math.isfinite(value) or value < 0:
            return f"{name} = {value!r}: expected a finite number >= 0"
    return None


def prepare_out(out: Path, *, resume: bool) -> PassStore:
    """Check ``out`` and return its store: it must be absent, empty or a mission's directory;
    ``resume`` keeps its finished passes, otherwise they are removed (only those)."""
    check_writable(out)
    store = PassStore(out)
    is_mission = store.dir.is_dir() or (out / MISSION_JSON).is_file()
    if out.exists():
        if not out.is_dir():
            raise MissionError(f"{out}: exists and is not a directory")
        if any(out.iterdir()) and not is_mission:
            raise MissionError(
                f"{out}: exists, is not empty and is not a mission's directory; choose another "
                "--out (or empty it)"
            )
    if resume and not is_mission:
        log.warning("%s: no mission to resume; starting one", out)
    if not resume:
        store.clear()
    make_dirs(store.dir)
    return store


def run_mission(
    block: Block,
    out: str | Path,
    *,
    executor: Executor | None = None,
    resume: bool = False,
    config: RunConfig | None = None,
    plant: str | None = None,
    progress: Callable[[float], None] | None = None,
) -> MissionResult:
    """Plan, simulate and add up ``block``; finished passes are stored under ``out/passes/`` as
    they arrive. Returns the ``mission.json`` content with its plan and route (not written; see
    :func:`vinespray.mission.report.write_mission`). ``progress(fraction)`` after each pass."""
    wall0 = time.perf_counter()
    out = Path(out)
    executor = executor or SerialExecutor()
    store = prepare_out(out, resume=resume)
    passes = plan(block)
    tasks = pass_tasks(block, passes, config=config, plant=plant)
    results: list[dict[str, Any] | None] = [store.get(t.key) if resume else None for t in tasks]
    reused = sum(r is not None for r in results)
    # largest canopies first (about the longest simulations): the workers finish together
    todo = sorted(
        (i for i, r in enumerate(results) if r is None),
        key=lambda i: -passes[i].canopy.foliage_area,
    )
    done = reused
    if progress is not None:
        progress(done / max(len(tasks), 1))
    for j, result in executor.run(execute, [tasks[i] for i in todo]):
        i = todo[j]
        results[i] = result
        if "error" not in result:
            store.put(tasks[i].key, tasks[i].label, result)
        else:
            log.warning("pass %s failed: %s", tasks[i].label, result["error"])
        done += 1
        if progress is not None:
            progress(done / max(len(tasks), 1))
    final = [r if r is not None else {"error": "not run"} for r in results]
    mission = mission_result(block, passes, tasks, final)
    doc = mission.doc
    doc["run"] = {
        "executor": executor.description,
        "wall_time_s": time.perf_counter() - wall0,
        "passes_reused": reused,
        "passes_simulated": len(todo),
        "vinespray": __version__,
    }
    for i in range(len(passes)):
        doc["passes"][i]["reused"] = i not in todo
    return mission


def mission_result(
    block: Block,
    passes: list[Pass],
    tasks: list[PassTask],
    results: list[dict[str, Any]],
) -> MissionResult:
    """The ``mission.json`` content (without its ``run`` section) from each pass's result, with
    ``passes`` and the route placed between them from the passes' liquid."""
    # a failed pass sprays nothing and takes no time in the totals
    liquid = [0.0 if "error" in r else float(r["liquid_l"]) for r in results]
    times = [0.0 if "error" in r else float(r["time_s"]) for r in results]
    refills = place_refills(liquid, tank_l=block.tank_l)
    legs = route(block, passes, refills)
    warnings = [
        f"pass {p.label} needs {need:.2f} L, more than the {block.tank_l:g} L tank"
        for p, need in zip(passes, liquid, strict=True)
        if need > block.tank_l
    ]
    rows = []
    for i, (p, task, r) in enumerate(zip(passes, tasks, results, strict=True)):
        entry: dict[str, Any] = {
            "order": i,
            "row": p.row,
            "side": p.side,
            "alley": p.alley,
            "direction": "+x" if p.direction > 0 else "-x",
            "y_m": p.y_m,
            "length_m": p.length_m,
            "foliage_area_m2": p.canopy.foliage_area,
            "refill_before": i in refills,
            "key": task.key,
        }
        entry.update(r)
        rows.append(entry)
    failed = [
        {"row": p.row, "side": p.side, "error": r["error"]}
        for p, r in zip(passes, results, strict=True)
        if "error" in r
    ]
    doc = {
        "block": block_summary(block),
        "complete": not failed,
        "passes": rows,
        "legs": [
            {
                "kind": leg.kind,
                "before": leg.before,
                "distance_m": leg.distance_m,
                "time_s": leg.time_s,
            }
            for leg in legs
        ],
        "totals": totals(block, passes, legs, time_s=times, liquid_l=liquid),
        "failed": failed,
        "warnings": warnings,
    }
    return MissionResult(block=block, passes=tuple(passes), legs=tuple(legs), doc=doc)


def block_summary(block: Block) -> dict[str, Any]:
    """The block's settings for ``mission.json``."""
    return {
        "name": block.name,
        "source": block.source,
        "rows": len(block.rows),
        "length_m": block.length_m,
        "row_spacing": block.row_spacing,
        "headland": block.headland,
        "arm_side": block.arm_side,
        "tank_l": block.tank_l,
        "refill": dataclasses.asdict(block.refill),
        "vehicle": dataclasses.asdict(block.vehicle),
    }


def strip_run(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` without what depends on the machine and the run (wall times, executor, which
    passes were reused): equal for equal inputs."""
    out = {k: v for k, v in doc.items() if k not in RUN_KEYS}
    out["passes"] = [
        {k: v for k, v in p.items() if k not in PASS_RUN_KEYS} for p in doc.get("passes", [])
    ]
    return out
