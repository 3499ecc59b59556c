"""The ``vinespray mission`` and ``vinespray tune`` sub-commands (``register`` is the CLI hook).

Heavy modules (the simulator, Ray, Optuna, matplotlib) are imported inside the handlers.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

log = logging.getLogger(__name__)

EXIT_FAILED_PASS = 1
EXIT_NO_BEST = 1  # tune: no trial meets the quality bar (no best.yaml written)


def _executor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=int,
        help="local worker processes (default: the number of cores; 1: no worker processes)",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run on Ray instead: 'auto' (this machine's cluster), an address (host:port, "
        "ray://...), or 'local' (a cluster started for the run); needs vinespray[ray]",
    )
    p.add_argument("--config", help="run configuration (YAML) for every simulation")
    p.add_argument(
        "--plant",
        choices=("kinematic", "physics"),
        default="kinematic",
        help="simulated plant (default: kinematic)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def register(sub: Any) -> None:
    """Add ``mission`` and ``tune`` to the ``vinespray`` sub-commands."""
    p = sub.add_parser("mission", help="spray a whole block: plan, simulate every pass, report")
    p.add_argument("block", help="block file (YAML)")
    p.add_argument("--out", required=True, help="output directory (kept for --resume)")
    p.add_argument(
        "--resume", action="store_true", help="reuse the passes a previous run of --out finished"
    )
    _executor_options(p)
    p.set_defaults(func=cmd_mission)

    p = sub.add_parser(
        "tune", help="search MPC weights and reference settings for the least row time"
    )
    p.add_argument("rows", nargs="+", help="row files (.yaml or .csv)")
    p.add_argument("--trials", type=int, required=True, help="trials in the study (in total)")
    p.add_argument("--out", required=True, help="output directory (holds the resumable study)")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    _executor_options(p)
    p.set_defaults(func=cmd_tune)


def _progress(label: str, quiet: bool) -> Any:
    from vinespray.cli import Progress

    return Progress(label, enabled=not quiet)


def _executor(args: argparse.Namespace) -> Any:
    from vinespray.mission.executors import make_executor

    return make_executor(workers=args.workers, ray=args.ray)


def cmd_mission(args: argparse.Namespace) -> int:
    from vinespray.config import load_config
    from vinespray.mission.block import load_block
    from vinespray.mission.mission import config_warnings, run_mission
    from vinespray.mission.report import write_mission

    block = load_block(args.block)
    config = load_config(args.config) if args.config else None
    for message in config_warnings(block, config=config):
        log.warning("%s", message)
    executor = _executor(args)
    progress = _progress(f"{block.name}: passes", args.quiet)
    try:
        mission = run_mission(
            block,
            args.out,
            executor=executor,
            resume=args.resume,
            config=config,
            plant=args.plant,
            progress=progress,
        )
    finally:
        progress.close()
    write_mission(mission, args.out)
    doc = mission.doc
    t = doc["totals"]
    run = doc["run"]
    n_failed = len(doc["failed"])
    status = "" if doc["complete"] else f"INCOMPLETE, {n_failed} pass(es) failed (left out): "
    print(
        f"{block.name}: {status}{len(doc['passes'])} passes, {t['time_s'] / 3600:.2f} h "
        f"(spraying {t['spray_time_s'] / 3600:.2f} h, turns {t['turn_time_s'] / 60:.1f} min, "
        f"{t['refills']} refills {t['refill_time_s'] / 60:.1f} min, to and from the station "
        f"{t['transit_time_s'] / 60:.1f} min), {t['liquid_l']:.1f} L, "
        f"{t['l_per_ha_lwa']:.0f} L/ha leaf wall; {run['passes_simulated'] - n_failed} simulated, "
        f"{run['passes_reused']} reused, {run['wall_time_s']:.1f} s on {run['executor']} "
        f"-> {args.out}/report.md"
    )
    for failed in doc["failed"]:
        sys.stderr.write(
            f"vinespray: pass {failed['row']}/{failed['side']} failed: {failed['error']}\n"
        )
    for warning in doc["warnings"]:  # (in report.md too, but "0 refills" must not stand alone)
        log.warning("%s", warning)
    return 0 if doc["complete"] else EXIT_FAILED_PASS


def cmd_tune(args: argparse.Namespace) -> int:
    from vinespray.config import load_config, say_warnings
    from vinespray.mission.tune import run_tune, write_tune
    from vinespray.row.io import load_row

    rows = [load_row(path) for path in args.rows]
    config = load_config(args.config) if args.config else None
    if config is not None:
        say_warnings(config)  # (the trials' settings derived from it say nothing)
    executor = _executor(args)
    progress = _progress("tune: trials", args.quiet)
    try:
        result = run_tune(
            rows,
            args.out,
            trials=args.trials,
            executor=executor,
            config=config,
            plant=args.plant,
            seed=args.seed,
            progress=progress,
        )
    finally:
        progress.close()
    write_tune(result, args.out)
    print(result.summary() + f" -> {args.out}/tune.md")
    return 0 if result.best is not None else EXIT_NO_BEST  # (no best.yaml: nothing to run)
