"""``vinespray tune``: search the MPC weights and the reference settings for the least row time
at the quality bar (coverage >= 99 % and waste <= 10 % on every row), with Optuna.

The search (:data:`SPACE`): the MPC's tracking weight, its base and arm acceleration weights and
its arm offset weight (log scales), and the reference's stroke spacing, edge offsets and boundary
pass speed as multiples of the ones derived from the nozzle
(:func:`vinespray.spray.reference_for_nozzle`). The path speed follows the stroke spacing so
that their product, and with it the design dose per square metre, stays that of the starting
configuration: a trial cannot buy row time by spraying less per square metre.

Trial 0 is the starting configuration itself, so the study says how the defaults compare. The
sampler is Optuna's TPE with the quality bar as constraints (``constraints_func``); trials run in
batches, each trial's rows as independent jobs on the mission executors. The study lives in
``DIR/study.db`` (SQLite): running the command again on the same ``--out`` continues it (a trial
that was cut off is run again), until ``--trials`` trials are finished.

Optuna is an optional extra (``pip install vinespray[tune]``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vinespray.config import RunConfig, config_to_yaml
from vinespray.errors import VinesprayError
from vinespray.io_util import atomic_write, check_replaceable, make_dirs
from vinespray.mission.executors import Executor, SerialExecutor
from vinespray.mission.mission import PassTask, execute, pass_key
from vinespray.row.model import Row
from vinespray.schema import SEED_RANGE, is_seed
from vinespray.spray.nozzle import (
    BOUNDARY_SPEED_SHARE,
    EDGE_OFFSETS_PER_RADIUS,
    STROKE_OFFSETS_PER_RADIUS,
    reference_for_nozzle,
)

log = logging.getLogger(__name__)

COVERAGE_MIN = 0.99
WASTE_MAX = 0.10
STUDY_DB = "study.db"
STUDY_NAME = "vinespray-tune"
#: name -> (low, high, log scale); the reference's are multiples of the derived settings
SPACE: dict[str, tuple[float, float, bool]] = {
    "w_track": (1.0e3, 3.0e4, True),
    "w_accel_base": (8.0, 800.0, True),
    "w_accel_arm": (0.5, 20.0, True),
    "w_arm_offset": (0.1, 10.0, True),
    "width_scale": (0.8, 1.4, False),
    "offset_scale": (0.7, 1.3, False),
    "boundary_speed_scale": (0.8, 1.4, False),
}


class TuneError(VinesprayError):
    """A tuning run cannot start (Optuna missing, bad options)."""


def import_optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise TuneError(
            "tune needs Optuna, which is not installed: pip install 'vinespray[tune]'"
        ) from None
    return optuna


def start_params(base: RunConfig) -> dict[str, float]:
    """The search's coordinates of ``base`` (the reference's scales are 1)."""
    mpc = base.mpc
    return {
        "w_track": mpc.w_track,
        "w_accel_base": mpc.w_accel[0],
        "w_accel_arm": mpc.w_accel[1],
        "w_arm_offset": mpc.w_arm_offset,
        "width_scale": 1.0,
        "offset_scale": 1.0,
        "boundary_speed_scale": 1.0,
    }


def trial_config(base: RunConfig, params: dict[str, float]) -> RunConfig:
    """``base`` with the trial's MPC weights and reference: the stroke spacing and the edge
    offsets scaled (a scale of 1 keeps ``base``'s own setting); the dose speed stays derived
    from the dose, so the design dose per m^2 stays whatever the spacing (a pinned dose speed
    is scaled by ``1 / width_scale`` to the same effect); the boundary pass's speed scaled when
    ``base`` has the pass."""
    mpc = base.mpc.replace(
        w_track=params["w_track"],
        w_accel=(params["w_accel_base"], params["w_accel_arm"], params["w_accel_arm"]),
        w_arm_offset=params["w_arm_offset"],
    )
    given = base.reference_settings
    changes: dict[str, Any] = {}
    ws, osc = params["width_scale"], params["offset_scale"]
    if ws != 1.0:
        changes["spray_width"] = round(ws * base.reference.spray_width, 6)
        if given.speed is not None:
            changes["speed"] = round(given.speed / ws, 6)
    if osc != 1.0:
        derived = reference_for_nozzle(
            base.nozzle, offset_scale=osc, boundary_pass=base.reference.boundary_pass
        )
        # the offsets the reference uses (the pass's own only with the pass; pinned ones stay)
        with_pass = base.reference.boundary_pass
        for name in EDGE_OFFSETS_PER_RADIUS if with_pass else STROKE_OFFSETS_PER_RADIUS:
            changes[name] = getattr(derived, name)
    if base.reference.boundary_pass and params["boundary_speed_scale"] != 1.0:
        path = base.reference.path_speed
        share = min(BOUNDARY_SPEED_SHARE * params["boundary_speed_scale"], 1.0)
        changes["boundary_speed"] = round(share * path, 6)
    return base.replace(mpc=mpc, reference=dataclasses.replace(given, **changes))


@dataclass
class TrialResult:
    """One trial: its parameters and, per row, the pass's metrics (or its error)."""

    number: int
    params: dict[str, float]
    rows: list[dict[str, Any]]
    config: RunConfig = field(repr=False)

    @property
    def ok(self) -> bool:
        return all("error" not in r for r in self.rows)

    @property
    def row_time_s(self) -> float:
        """[s] summed over the rows (inf when a row failed)."""
        return sum(r["time_s"] for r in self.rows) if self.ok else math.inf

    @property
    def coverage_min(self) -> float:
        return min((r.get("coverage", 0.0) for r in self.rows), default=0.0)

    @property
    def waste_max(self) -> float:
        return max((r.get("waste", 1.0) for r in self.rows), default=1.0)

    @property
    def feasible(self) -> bool:
        return self.ok and self.coverage_min >= COVERAGE_MIN and self.waste_max <= WASTE_MAX

    def constraints(self) -> list[float]:
        """Optuna's constraint values (feasible when all are <= 0)."""
        return [COVERAGE_MIN - self.coverage_min, self.waste_max - WASTE_MAX]


@dataclass
class TuneResult:
    """Every finished trial of the study, the rows' names and the best feasible trial."""

    trials: list[TrialResult]
    row_names: list[str]
    base: RunConfig = field(repr=False)  # the trials' starting point (on the tuning plant)
    given: RunConfig | None = field(default=None, repr=False)  # as the user gave it

    def best_config(self) -> RunConfig | None:
        """The best trial's settings on the user's configuration: its plant and every setting
        the trial did not change as given (auto ones stay auto)."""
        best = self.best
        if best is None:
            return None
        given = self.given or self.base
        return trial_config(self.base, best.params).replace(sim=given.sim)

    @property
    def start(self) -> TrialResult | None:
        return next((t for t in self.trials if t.number == 0), None)

    @property
    def best(self) -> TrialResult | None:
        feasible = [t for t in self.trials if t.feasible]
        return min(feasible, key=lambda t: (t.row_time_s, t.number)) if feasible else None

    def summary(self) -> str:
        best, start = self.best, self.start
        text = f"tune: {len(self.trials)} trials on {len(self.row_names)} row(s)"
        if start is not None:
            text += (
                f"; starting settings {start.row_time_s:.1f} s "
                f"({'meet' if start.feasible else 'miss'} the bar: coverage "
                f"{100 * start.coverage_min:.1f} %, waste {100 * start.waste_max:.1f} %)"
            )
        if best is None:
            return text + "; no trial meets coverage >= 99 % and waste <= 10 %"
        return text + (
            f"; best trial {best.number}: {best.row_time_s:.1f} s, coverage "
            f"{100 * best.coverage_min:.1f} %, waste {100 * best.waste_max:.1f} %"
        )


def _suggest(trial: Any) -> dict[str, float]:
    return {
        name: trial.suggest_float(name, low, high, log=log_scale)
        for name, (low, high, log_scale) in SPACE.items()
    }


def _constraints(frozen: Any) -> list[float]:
    return list(frozen.user_attrs.get("constraints", [1.0, 1.0]))


def run_tune(
    rows: list[Row],
    out: str | Path,
    *,
    trials: int,
    executor: Executor | None = None,
    config: RunConfig | None = None,
    plant: str | None = "kinematic",
    seed: int = 0,
    batch: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> TuneResult:
    """Run (or continue) the study in ``out`` until ``trials`` trials are finished."""
    optuna = import_optuna()
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise TuneError(f"--trials = {trials!r}: expected an integer >= 1")
    if not is_seed(seed):
        raise TuneError(f"--seed = {seed!r}: expected {SEED_RANGE}")
    if not rows:
        raise TuneError("tune needs at least one row")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise TuneError(f"--out {out}: is a file, expected a folder")
    check_replaceable(out, kind="tune")  # a study's folder, or a new one: no other output
    make_dirs(out)
    executor = executor or SerialExecutor()
    base = config or RunConfig()
    if plant is not None:
        base = base.replace(sim=dataclasses.replace(base.sim, plant=plant))  # type: ignore[arg-type]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # Optuna 5 reads constraints set on the trial; Optuna 4 asks a function for them
    on_trial = hasattr(optuna.trial.Trial, "set_constraint")
    kwargs = {} if on_trial else {"constraints_func": _constraints}
    sampler = optuna.samplers.TPESampler(seed=seed, **kwargs)
    study = optuna.create_study(
        study_name=STUDY_NAME,
        storage=f"sqlite:///{out / STUDY_DB}",
        direction="minimize",
        sampler=sampler,
        load_if_exists=True,
    )
    states = optuna.trial.TrialState
    # a trial cut off last time (still RUNNING, no results) is closed and asked for again
    for t in study.get_trials(deepcopy=False, states=(states.RUNNING,)):
        study.enqueue_trial(t.params)
        study.tell(t.number, state=states.FAIL)
    if not study.trials:
        study.enqueue_trial(start_params(base))
    size = int(batch or getattr(executor, "workers", 1) or 1)

    def finished() -> int:  # trials with results (not those cut off)
        done = study.get_trials(deepcopy=False, states=(states.COMPLETE, states.FAIL))
        return sum(1 for t in done if "rows" in t.user_attrs)

    while (n_done := finished()) < trials:
        if progress is not None:
            progress(n_done / trials)
        asked = [study.ask() for _ in range(min(size, trials - n_done))]
        params = [_suggest(t) for t in asked]
        configs = [trial_config(base, p) for p in params]
        tasks = [
            PassTask(key=pass_key(row, cfg), label=f"trial {t.number} row {j}", row=row, config=cfg)
            for t, cfg in zip(asked, configs, strict=True)
            for j, row in enumerate(rows)
        ]
        results: list[dict[str, Any]] = [{} for _ in tasks]
        for i, result in executor.run(execute, tasks):
            results[i] = result
        for k, (t, p, cfg) in enumerate(zip(asked, params, configs, strict=True)):
            tr = TrialResult(t.number, p, results[k * len(rows) : (k + 1) * len(rows)], cfg)
            t.set_user_attr("rows", tr.rows)
            t.set_user_attr("constraints", tr.constraints())
            if on_trial:
                for name, value in zip(("coverage", "waste"), tr.constraints(), strict=True):
                    t.set_constraint(name, value)
            t.set_user_attr("config", config_to_yaml(cfg))
            if tr.ok:
                study.tell(t, tr.row_time_s)
            else:
                study.tell(t, state=states.FAIL)
    if progress is not None:
        progress(1.0)
    return collect(study, rows, base, given=config or RunConfig())


def collect(
    study: Any, rows: list[Row], base: RunConfig, *, given: RunConfig | None = None
) -> TuneResult:
    """The study's finished trials as :class:`TrialResult` (their configurations re-derived)."""
    import yaml

    from vinespray.config import config_from_mapping

    out = []
    for t in study.trials:
        if "rows" not in t.user_attrs:
            continue
        cfg = config_from_mapping(yaml.safe_load(t.user_attrs["config"]))
        out.append(TrialResult(t.number, dict(t.params), list(t.user_attrs["rows"]), cfg))
    return TuneResult(
        trials=out,
        row_names=[r.name or f"row {i}" for i, r in enumerate(rows)],
        base=base,
        given=given,
    )


# ------------------------------------------------------------------------------------ outputs


def trial_table(result: TuneResult) -> str:
    """The trial table as CSV text: number, parameters, row time, worst coverage and waste."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(
        ["trial", *SPACE, "row_time_s", "coverage_min", "waste_max", "feasible", "error"]
    )
    for t in result.trials:
        errors = "; ".join(r["error"] for r in t.rows if "error" in r)
        writer.writerow(
            [
                t.number,
                *(repr(t.params.get(name, math.nan)) for name in SPACE),
                repr(t.row_time_s),
                repr(t.coverage_min),
                repr(t.waste_max),
                int(t.feasible),
                errors,
            ]
        )
    return buf.getvalue()


def write_tune(result: TuneResult, out: str | Path) -> list[Path]:
    """Write ``best.yaml`` (when a trial meets the bar), ``trials.csv``, ``tradeoff.png``,
    ``tune.json`` and ``tune.md`` into ``out``."""
    out = Path(out)
    written = []
    best, best_config = result.best, result.best_config()
    if best is not None and best_config is not None:
        with atomic_write(out / "best.yaml") as fh:
            fh.write(
                f"# vinespray tune: trial {best.number}, {best.row_time_s:.1f} s over "
                f"{len(result.row_names)} row(s), coverage >= {100 * best.coverage_min:.1f} %, "
                f"waste <= {100 * best.waste_max:.1f} % on the {result.base.sim.plant} plant; "
                "the plant and the settings it did not tune are yours (auto ones stay auto)\n"
            )
            fh.write(config_to_yaml(best_config, derived_as_auto=True))
        written.append(out / "best.yaml")
    with atomic_write(out / "trials.csv") as fh:
        fh.write(trial_table(result))
    written.append(out / "trials.csv")
    _write_figure(result, out / "tradeoff.png")
    written.append(out / "tradeoff.png")
    summary = {
        "rows": result.row_names,
        "quality_bar": {"coverage_min": COVERAGE_MIN, "waste_max": WASTE_MAX},
        "trials": [
            {
                "number": t.number,
                "params": t.params,
                "row_time_s": t.row_time_s if math.isfinite(t.row_time_s) else None,
                "coverage_min": t.coverage_min,
                "waste_max": t.waste_max,
                "feasible": t.feasible,
                "rows": t.rows,
            }
            for t in result.trials
        ],
        "best": best.number if best is not None else None,
        "start": result.start.number if result.start is not None else None,
    }
    with atomic_write(out / "tune.json") as fh:
        json.dump(summary, fh, indent=1)
    written.append(out / "tune.json")
    with atomic_write(out / "tune.md") as fh:
        fh.write(_markdown(result))
    written.append(out / "tune.md")
    return written


def _markdown(result: TuneResult) -> str:
    lines = [
        "# vinespray tune",
        "",
        f"Rows: {', '.join(result.row_names)}. Quality bar: coverage >= {100 * COVERAGE_MIN:g} % "
        f"and waste <= {100 * WASTE_MAX:g} % on every row. {len(result.trials)} trials.",
        "",
        result.summary(),
        "",
        "| trial | row time [s] | coverage (worst row) | waste (worst row) | meets the bar | "
        + " | ".join(SPACE)
        + " |",
        "|---|---|---|---|---|" + "---|" * len(SPACE),
    ]
    shown = {t.number: t for t in (result.start, result.best) if t is not None}
    for t in shown.values():
        params = " | ".join(f"{t.params.get(n, math.nan):.4g}" for n in SPACE)
        lines.append(
            f"| {t.number}{' (start)' if t.number == 0 else ''}"
            f"{' (best)' if t is result.best else ''} | {t.row_time_s:.1f} | "
            f"{100 * t.coverage_min:.2f} % | {100 * t.waste_max:.2f} % | "
            f"{'yes' if t.feasible else 'no'} | {params} |"
        )
    lines += ["", "![row time against waste over the trials](tradeoff.png)", ""]
    if result.best is not None:
        lines.append("`best.yaml` is the best trial's configuration (use it with `--config`).")
    lines.append("`trials.csv` has every trial.")
    return "\n".join(lines) + "\n"


def _write_figure(result: TuneResult, path: Path) -> None:
    from vinespray.report.figures import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = [t for t in result.trials if t.ok]
    groups = (
        ("tab:green", "meets the bar", lambda t: t.feasible),
        ("tab:orange", "coverage < 99 %", lambda t: t.coverage_min < COVERAGE_MIN),
        (
            "tab:red",
            "waste > 10 % only",
            lambda t: not t.feasible and t.coverage_min >= COVERAGE_MIN,
        ),
    )
    for colour, label, member in groups:
        pts = [t for t in ok if member(t)]
        ax.scatter(
            [100 * t.waste_max for t in pts],
            [t.row_time_s for t in pts],
            c=colour,
            s=22,
            label=f"{label} ({len(pts)})",
            alpha=0.8,
        )
    for t, marker, label in ((result.start, "s", "starting settings"), (result.best, "*", "best")):
        if t is not None and t.ok:
            ax.scatter(
                [100 * t.waste_max],
                [t.row_time_s],
                marker=marker,
                s=160,
                facecolors="none",
                edgecolors="k",
                label=f"{label} (trial {t.number})",
            )
    ax.axvline(100 * WASTE_MAX, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("waste, worst row [%]")
    ax.set_ylabel(f"row time, sum over {len(result.row_names)} row(s) [s]")
    ax.set_title("vinespray tune: row time against waste")
    ax.legend(fontsize=8)
    fig.tight_layout()
    from vinespray.report.figures import save_figure

    save_figure(fig, path, dpi=120)
