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

from vinespray.evaluation import evaluate, run_metrics
from vinespray.io_util import atomic_directory
from vinespray.report.figures import write_run_figures
from vinespray.row.model import Row
from vinespray.runlog import RunLog, write_log

log = logging.getLogger(__name__)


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
