"""Everything a run writes into its output folder, each file whole:

the run log (``log.json``, ``trajectory.csv``, ``config.yaml``, ``row.yaml``), ``metrics.json``,
the figures (PNG) and ``report.md`` that puts them together. The same for a simulated run and
for a log the ROS controller node wrote on a robot (``vinespray report``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.controller import Status
from vinespray.io_util import atomic_directory
from vinespray.report.figures import write_run_figures
from vinespray.report.metrics import run_metrics
from vinespray.row.model import Row
from vinespray.runlog import LogError, RunLog, write_log
from vinespray.spray import Deposit, agronomic_metrics, deposit, spray_metrics

log = logging.getLogger(__name__)

#: runs of samples without a finite spray pose listed in metrics.json (all are counted)
MAX_SPANS = 20


def unknown_pose_spans(run: RunLog) -> list[tuple[int, int]]:
    """``[(first, last), ...]``: the runs of samples (indices, inclusive) whose spray pose is not
    finite (:meth:`RunLog.spray_pose_known`), in order."""
    unknown = ~run.spray_pose_known()
    edges = np.flatnonzero(np.diff(np.concatenate(([0], unknown.astype(np.int8), [0]))))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _spans_text(run: RunLog, spans: list[tuple[int, int]], *, most: int = 3) -> str:
    t = run.columns["t"]
    shown = [f"{a}-{b} (t {t[a]:.2f}-{t[b]:.2f} s)" for a, b in spans[:most]]
    more = f" and {len(spans) - most} more runs" if len(spans) > most else ""
    return ", ".join(shown) + more


def _outcome_text(run: RunLog) -> str:
    """``the run stopped at 12.30 s: REASON`` (or finished, or ended running)."""
    end = run.outcome
    how = {
        Status.FINISHED: "finished",
        Status.STOPPED: "stopped",
        Status.STOPPING: "was stopping",
    }.get(end.status, f"ended {end.status.value} (not finished)")
    return f"the run {how} at {end.t:.2f} s" + (f": {end.reason}" if end.reason else "")


def spray_deposit(
    run: RunLog, *, truth: Row | None = None, nominal: float | None = None
) -> tuple[Deposit, dict[str, float]]:
    """Deposit of the run from the spray-frame pose (true in simulation, measured over ROS) and
    the pump, and its metrics (against ``nominal`` [L/m^2] when given, else the run's own design
    dose); on the canopy ``truth`` (its own distance from the path where it records one) instead
    of the row the run sprayed, when given. Samples whose pose is not finite (a robot's log
    before its first feedback, or after a stop on refused feedback) are left out, with a
    warning that names them and how the run ended; the pose is linear across them."""
    c = run.columns
    cfg = run.config
    canopy = truth or run.row
    canopy_y = canopy.canopy_y
    known = run.spray_pose_known()
    if not known.all():
        spans = unknown_pose_spans(run)
        names = "true" if run.has_truth else "p_spray_meas, d_spray_meas"
        where = (
            f"spray pose ({names}) not finite at {int((~known).sum())} of {known.size}"
            f" samples: {_spans_text(run, spans)};"
            f" {_outcome_text(run)}"
        )
        if known.sum() < 2:
            raise LogError(f"{where}; fewer than two finite samples: no deposit to report")
        log.warning("%s; the deposit is from the %d finite samples", where, known.sum())
    dep = deposit(
        c["t"][known],
        run.best("p_spray")[known],
        run.best("d_spray")[known],
        c["pump"][known] > 0.5,
        row=canopy,
        canopy_y=cfg.robot.canopy_y if canopy_y is None else float(canopy_y),
        nozzle=cfg.nozzle,
        config=cfg.deposition,
        reference_speed=cfg.reference.speed,
    )
    metrics = spray_metrics(
        dep,
        reference_speed=cfg.reference.speed,
        spray_width=cfg.reference.spray_width,
        nominal=nominal,
    ).as_dict()
    return dep, metrics


def evaluate(run: RunLog, *, truth: Row | None = None) -> tuple[dict[str, Any], Deposit]:
    """The run's metrics (including spray, measured on ``truth`` when given) and its deposit."""
    dep, spray = spray_deposit(run, truth=truth)
    metrics = run_metrics(run, spray=spray)
    metrics["agronomy"] = agronomic_metrics(dep, row=truth or run.row, dose=run.config.dose)
    metrics["canopy"] = {
        "sprayed": run.row.source or run.row.display_name,
        "truth": (truth.source or truth.display_name) if truth is not None else None,
    }
    end = run.outcome
    metrics["status"] = {
        "final": end.status.value,
        "since_s": end.t,
        "fault": None if end.fault is None else end.fault.value,
        "reason": end.reason,
    }
    t, spans = run.columns["t"], unknown_pose_spans(run)
    metrics["spray_poses"] = {
        "samples": int(t.size),
        "not_finite": int((~run.spray_pose_known()).sum()),
        "not_finite_runs": len(spans),
        "not_finite_spans_s": [[float(t[a]), float(t[b])] for a, b in spans[:MAX_SPANS]],
    }
    return metrics, dep


def _fmt(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.0f}"


def _summary_rows(m: dict[str, Any]) -> list[tuple[str, str]]:
    opt = m["tracking_mm"]["vs_optimal"]
    ref = m["tracking_mm"]["vs_reference"]
    speed = m["base_speed_mps"]
    comp = m["compute_ms"]
    rows = [
        _status_row(m),
        (
            "row",
            f"{m['row']['name'] or '-'}: {m['row']['length_m']:.2f} m, "
            f"{m['row']['foliage_area_m2']:.2f} m² foliage",
        ),
        ("row time [s]", _fmt(m["duration_s"], 4)),
        (
            "tracking vs p_S* RMS / max [mm]",
            f"{opt['rms']['total']:.2f} / {opt['max']['total']:.2f}",
        ),
        ("  x, y, z RMS [mm]", ", ".join(f"{opt['rms'][k]:.2f}" for k in "xyz")),
        (
            "tracking vs reference RMS / max [mm]",
            f"{ref['rms']['total']:.1f} / {ref['max']['total']:.1f}",
        ),
        ("base speed mean / max [m/s]", f"{speed['mean']:.3f} / {speed['max']:.3f}"),
        (
            "base speed gaps / foliage / tallest 20 % [m/s]",
            " / ".join(
                f"{speed[k]:.3f}" for k in ("gaps_mean", "foliage_mean", "tallest_foliage_mean")
            ),
        ),
        (
            "MPC solve median / p99 / max [ms]",
            f"{comp['mpc']['median']:.3f} / {comp['mpc']['p99']:.3f} / {comp['mpc']['max']:.3f}",
        ),
        (
            "task-space QP median / p99 / max [ms]",
            f"{comp['tsc']['median']:.3f} / {comp['tsc']['p99']:.3f} / {comp['tsc']['max']:.3f}",
        ),
        ("real-time factor", f"{m['realtime_factor']:.1f}x"),
        (
            "limit violations (joint pos / joint vel / base vel)",
            " / ".join(str(v) for v in m["limits"].values()),
        ),
        (
            "safety: stops / fallbacks / max slack",
            f"{m['safety']['stops']} / {m['safety']['fallbacks']} / {m['safety']['slack_max']:.3g}",
        ),
    ]
    poses = m.get("spray_poses", {})
    if poses.get("not_finite"):
        spans = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in poses["not_finite_spans_s"][:3])
        rows.append(
            (
                "spray pose not finite (left out of the deposit)",
                f"{poses['not_finite']} of {poses['samples']} samples, t {spans} s"
                + (f" ({poses['not_finite_runs']} runs)" if poses["not_finite_runs"] > 3 else ""),
            )
        )
    if "spray" in m:
        s = m["spray"]
        rows += [
            (
                "coverage / waste / overdose",
                f"{100 * s['coverage']:.1f} % / {100 * s['waste']:.1f} % / "
                f"{100 * s['overdose']:.1f} %",
            ),
            (
                "dose CV / liquid [L] / nominal dose [mL/m²]",
                f"{s['uniformity_cv']:.3f} / {s['liquid_l']:.3f} / "
                f"{1e3 * s['nominal_dose_l_per_m2']:.1f}",
            ),
        ]
    if "agronomy" in m:
        a = m["agronomy"]
        dep = a["deposit_ul_per_cm2"]
        off = a["off_target"]
        cards = a["wsp_cards"]
        rows += [
            (
                "applied / target volume [L/ha LWA]",
                f"{a['applied_l_per_ha_lwa']:.0f} / {a['target_l_per_ha_lwa']:.0f}"
                + (
                    f" ({a['applied_l_per_ha_ground']:.0f} L/ha of ground)"
                    if "applied_l_per_ha_ground" in a
                    else ""
                ),
            ),
            (
                "deposit on the foliage mean / CV / p10-p90 [µL/cm²]",
                f"{dep['mean']:.2f} / {dep['cv']:.3f} / {dep.get('p10', float('nan')):.2f}-"
                f"{dep.get('p90', float('nan')):.2f}",
            ),
            (
                "off target: drift-prone (above, gaps) / ground (below)",
                f"{100 * off.get('drift_prone', float('nan')):.1f} % / "
                f"{100 * off.get('below', float('nan')):.1f} %",
            ),
            (
                "water-sensitive cards: coverage mean / least",
                f"{100 * cards['coverage']['mean']:.1f} % / {100 * cards['coverage']['min']:.1f} %"
                f" ({cards['count']} cards)",
            ),
        ]
    return rows


def _status_row(m: dict[str, Any]) -> tuple[str, str]:
    """``status``: finished, or **NOT finished** with the last status, since when and why."""
    if m["finished"]:
        return ("status", "finished")
    status = m.get("status")
    if status is None:
        return ("status", "**NOT finished**")
    why = f": {status['reason']}" if status["reason"] else ""
    return ("status", f"**NOT finished**: {status['final']} since {status['since_s']:.2f} s{why}")


def _table(rows: list[tuple[str, str]], header: tuple[str, str] = ("", "")) -> str:
    lines = [f"| {header[0]} | {header[1]} |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines)


def _markdown(
    m: dict[str, Any], figures: list[Path], *, paper: dict[str, Any] | None, title: str
) -> str:
    parts = [f"# {title}", "", _table(_summary_rows(m), ("metric", "value")), ""]
    if paper is not None:
        po, mo = paper["tracking_mm"]["vs_optimal"], m["tracking_mm"]["vs_optimal"]
        parts += [
            "## The paper's set-up beside this run",
            "",
            "The paper ran MPC and task-space control at 10 Hz with one Jacobian per MPC step "
            "and no feedback between steps (preset `paper`). Same row, same plant:",
            "",
            "| | this run | paper set-up |",
            "|---|---|---|",
            f"| tracking vs p_S* RMS [mm] | {mo['rms']['total']:.2f} | {po['rms']['total']:.2f} |",
            f"| tracking vs p_S* max [mm] | {mo['max']['total']:.2f} | {po['max']['total']:.2f} |",
            f"| row time [s] | {m['duration_s']:.1f} | {paper['duration_s']:.1f} |",
            "",
        ]
    parts += ["## Figures", ""]
    parts += [f"![{f.stem}]({f.name})\n" for f in figures]
    parts += [
        "Data: `metrics.json`, `trajectory.csv` (columns in docs/trajectory.md), "
        "`config.yaml` (the settings of this run), `row.yaml`, `log.json` (status changes); "
        "`vinespray report` redoes this report from them.",
        "",
    ]
    return "\n".join(parts)


def write_run_report(
    run: RunLog,
    out_dir: str | Path,
    *,
    paper_run: RunLog | None = None,
    title: str = "vinespray run",
    bags: bool = False,
    truth: Row | None = None,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Evaluate ``run`` and write its folder: the run log itself
    (:func:`vinespray.runlog.write_log`, so ``vinespray report`` can redo this), the metrics,
    the figures and ``report.md``; ``bags`` adds the run as a ROS 1 bag and MCAP
    (:func:`vinespray.report.bag.write_bags`); ``truth``: the canopy on which the spray is
    measured (the true one, when the run sprayed a detected one). ``progress(fraction)`` follows
    the writing. Files
    in ``out_dir`` that vinespray did not write are kept
    (:func:`vinespray.io_util.atomic_directory`).
    """
    say = progress or (lambda _fraction: None)
    metrics, dep = evaluate(run, truth=truth)
    paper = run_metrics(paper_run) if paper_run is not None else None
    if paper is not None:
        metrics["paper_setup"] = {
            "tracking_mm": paper["tracking_mm"],
            "duration_s": paper["duration_s"],
        }
    with atomic_directory(out_dir, kind="run") as tmp:
        say(0.1)
        write_log(run, tmp)
        say(0.3)
        nominal = metrics["spray"]["nominal_dose_l_per_m2"]
        figures = write_run_figures(
            run, tmp, dep=dep, nominal=nominal, progress=lambda f: say(0.3 + 0.6 * f)
        )
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")
        (tmp / "report.md").write_text(
            _markdown(metrics, figures, paper=paper, title=title), encoding="utf-8"
        )
        if bags:
            from vinespray.report.bag import write_bags

            write_bags(run, tmp, progress=lambda f: say(0.9 + 0.1 * f))
        say(1.0)
    log.info("wrote %s", out_dir)
    return metrics
