"""What a mission writes: ``mission.json``, ``report.md`` and ``map.png`` (the block from above).

Each file is written atomically; the pass files under ``passes/`` stay for ``--resume``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vinespray.io_util import atomic_write
from vinespray.mission.block import Block
from vinespray.mission.mission import MISSION_JSON, MissionResult
from vinespray.mission.plan import Leg, Pass

MAP_PNG = "map.png"
REPORT_MD = "report.md"
COVERAGE_RANGE = (0.95, 1.0)  # the map's colour scale


def write_mission(mission: MissionResult, out: str | Path) -> list[Path]:
    """Write ``mission.json``, ``report.md`` and ``map.png`` of ``mission`` into ``out``; the
    map draws the mission's own passes and legs (not planned again)."""
    out = Path(out)
    doc = mission.doc
    paths = [out / MISSION_JSON, out / REPORT_MD, out / MAP_PNG]
    with atomic_write(paths[0]) as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")
    write_map(mission.block, mission.passes, mission.legs, doc, paths[2])
    with atomic_write(paths[1]) as fh:
        fh.write(report_markdown(doc))
    return paths


def _hms(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


def report_markdown(doc: dict[str, Any]) -> str:
    """``report.md``: the totals, the map, the passes and what went wrong."""
    b, t = doc["block"], doc["totals"]
    lines = [
        f"# Mission: {b['name']}",
        "",
        f"{b['rows']} rows up to {b['length_m']:.1f} m long, {b['row_spacing']:g} m apart; arm on "
        f"the {b['arm_side']}; {b['tank_l']:g} L tank, refill station at "
        f"({b['refill']['x']:g}, {b['refill']['y']:g}) m, {b['refill']['time_s']:g} s a refill; "
        f"headland speed {b['vehicle']['speed']:g} m/s, turn radius "
        f"{b['vehicle']['turn_radius']:g} m.",
        "",
    ]
    if not doc["complete"]:
        lines += [
            f"**Incomplete: {len(doc['failed'])} pass(es) failed; the totals leave them out.**",
            "",
        ]
    lines += [
        "| total | value |",
        "|---|---|",
        f"| mission time | {t['time_s']:.0f} s ({_hms(t['time_s'])}) |",
        f"| spraying (passes) | {t['spray_time_s']:.0f} s |",
        f"| headland turns | {t['turn_time_s']:.0f} s |",
        f"| refill trips ({t['refills']}) | {t['refill_time_s']:.0f} s |",
        f"| to and from the station | {t['transit_time_s']:.0f} s |",
        f"| headland driving | {t['headland_m']:.0f} m |",
        f"| liquid | {t['liquid_l']:.2f} L |",
        f"| leaf wall area | {t['leaf_wall_area_m2']:.1f} m² |",
        f"| dose | {t['l_per_ha_lwa']:.0f} L/ha of leaf wall |",
        "",
        f"![the block from above]({MAP_PNG})",
        "",
        "| # | row | side | alley | drive | time [s] | liquid [L] | coverage | waste | refill "
        "before |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in doc["passes"]:
        if "error" in p:
            cells = "failed | | | "
        else:
            cells = (
                f"{p['time_s']:.1f} | {p['liquid_l']:.2f} | {100 * p['coverage']:.1f} % | "
                f"{100 * p['waste']:.1f} % "
            )
        lines.append(
            f"| {p['order']} | {p['row']} | {p['side']} | {p['alley']} | {p['direction']} | "
            f"{cells}| {'yes' if p['refill_before'] else ''} |"
        )
    if doc["failed"]:
        lines += ["", "## Failed passes", ""]
        lines += [f"- {f['row']}/{f['side']}: {f['error']}" for f in doc["failed"]]
    if doc["warnings"]:
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in doc["warnings"]]
    run = doc.get("run")
    if run:
        lines += [
            "",
            f"Simulated on {run['executor']} in {run['wall_time_s']:.1f} s "
            f"({run['passes_simulated']} passes simulated, {run['passes_reused']} reused).",
        ]
    return "\n".join(lines) + "\n"


def write_map(
    block: Block,
    passes: Sequence[Pass],
    legs: Sequence[Leg],
    doc: dict[str, Any],
    path: Path,
) -> None:
    """The block seen from above: rows, each pass coloured by its coverage with an arrow in its
    direction (grey: failed), the headland route and the refill trips."""
    from matplotlib.colors import Normalize

    from vinespray.report.figures import pyplot, save_figure

    plt = pyplot()

    results = {p["order"]: p for p in doc["passes"]}
    r = block.vehicle.turn_radius
    xlim = (min(block.refill.x, -r) - 2.0, max(block.length_m + r, block.refill.x) + 1.0)
    ylim = (
        min(block.alley_y(0), block.refill.y) - r - 0.5,
        max(block.alley_y(len(block.rows)), block.refill.y) + r + 0.5,
    )
    width = 11.0
    height = min(max(0.85 * width * (ylim[1] - ylim[0]) / (xlim[1] - xlim[0]) + 1.6, 3.5), 16.0)
    fig, ax = plt.subplots(figsize=(width, height))
    cmap = plt.get_cmap("RdYlGn")
    norm = Normalize(*COVERAGE_RANGE)
    for row in block.rows:
        y = block.row_y(row.index)
        ax.plot([0, row.length_m], [y, y], color="saddlebrown", lw=1.0, zorder=1)
        for side, dy in (("left", 1), ("right", -1)):
            canopy = row.side(side)  # type: ignore[arg-type]
            if canopy is None:
                continue
            for seg in canopy.segments:
                ax.plot(
                    [seg.start, seg.end],
                    [y + dy * 0.12, y + dy * 0.12],
                    color="darkgreen",
                    lw=2.5,
                    solid_capstyle="butt",
                    zorder=2,
                )
        ax.text(-0.4, y, row.name, ha="right", va="center", fontsize=7)
    offset = 0.18 * block.row_spacing
    for i, p in enumerate(passes):
        r = results[i]
        colour = "0.6" if "error" in r else cmap(norm(r["coverage"]))
        # drawn on the half of the alley next to the row it sprays
        sprays_below = p.side == "left"
        y = p.y_m + (-offset if sprays_below else offset)
        ax.annotate(
            "",
            xy=(p.x_end_m, y),
            xytext=(p.x_start_m, y),
            arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 2.2, "mutation_scale": 12},
            zorder=3,
        )
        ax.text(
            0.5 * p.length_m,
            y,
            str(i),
            fontsize=6,
            ha="center",
            va="center",
            zorder=4,
            bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7},
        )
    for leg in legs:
        xs, ys = zip(*leg.path, strict=True)
        if leg.kind == "refill":
            ax.plot(xs, ys, color="tab:blue", lw=1.2, ls=":", zorder=2)
        else:
            ax.plot(xs, ys, color="0.35", lw=0.8, ls="--", zorder=2)
    ax.plot(block.refill.x, block.refill.y, marker="s", ms=9, color="tab:blue", zorder=5)
    ax.annotate(
        "refill",
        (block.refill.x, block.refill.y),
        xytext=(4, -12),
        textcoords="offset points",
        fontsize=8,
        color="tab:blue",
    )
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="coverage of the pass", fraction=0.03, pad=0.01)
    ax.plot([], [], color="0.35", lw=0.8, ls="--", label="headland route")
    ax.plot([], [], color="tab:blue", lw=1.2, ls=":", label="refill trip")
    ax.plot([], [], color="darkgreen", lw=2.5, label="canopy sprayed")
    fig.legend(loc="lower center", ncol=3, fontsize=8, frameon=False)
    t = doc["totals"]
    ax.set_title(
        f"{block.name}: {len(passes)} passes, {t['time_s'] / 3600:.2f} h, {t['liquid_l']:.1f} L, "
        f"{t['refills']} refill{'s' if t['refills'] != 1 else ''}"
        + ("" if doc["complete"] else f" — {len(doc['failed'])} failed")
    )
    ax.set_xlabel("x along the rows [m]")
    ax.set_ylabel("y across the rows [m]")
    ax.set_aspect("equal")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    fig.tight_layout(rect=(0.0, 0.04, 1.0, 1.0))
    save_figure(fig, path, dpi=120)
