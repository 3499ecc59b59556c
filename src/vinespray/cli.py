"""The vinespray command line: run, report, compare, validate, config, figure5, scan, detect,
edit, mission and tune.

Every error a user can cause is reported as one line on stderr with a non-zero exit code (2 for
bad input), never a traceback (set ``VINESPRAY_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

# One BLAS thread: the controller's matrices are small, and BLAS threads on a 2-core machine
# only add latency (set before numpy is first imported; the user's own setting wins).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from vinespray import __version__  # noqa: E402
from vinespray.errors import ConfigError, VinesprayError, one_line, squash  # noqa: E402

if TYPE_CHECKING:
    from vinespray.config import RunConfig
    from vinespray.row.model import Row

log = logging.getLogger("vinespray")

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1
EXIT_RUN_FAILED = 1  # the run did not finish, or (with --strict) went wrong
# (vinespray.evaluation.run_problems)

#: modules that add their own sub-commands: each has ``register(subparsers)``, which adds its
#: parsers with ``set_defaults(func=handler)``, ``handler(args) -> exit code``; they import
#: their heavy dependencies inside the handler, so ``vinespray --help`` stays fast
FEATURE_COMMANDS: tuple[str, ...] = (
    "vinespray.perception.commands",
    "vinespray.web.cli",
    "vinespray.mission.commands",
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(EXIT_BAD_INPUT)


class Progress:
    """A one-line progress bar on a terminal; silent when stderr is not a terminal."""

    def __init__(self, label: str, *, enabled: bool) -> None:
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self._t0 = time.perf_counter()

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        width = 30
        done = round(width * fraction)
        elapsed = time.perf_counter() - self._t0
        sys.stderr.write(
            f"\r{self.label} [{'#' * done}{'.' * (width - done)}] {100 * fraction:5.1f} % "
            f"{elapsed:5.1f} s"
        )
        sys.stderr.flush()

    def restart(self, label: str) -> None:
        """Start over for the next stage (``label``) on the same line."""
        self.label = label
        self._t0 = time.perf_counter()
        self(0.0)

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def _preset(args: argparse.Namespace) -> str:
    """``--preset`` (default "default"); with ``--config`` the file's own, so both is an error."""
    if args.preset is not None and getattr(args, "config", None):
        raise ConfigError(
            f"--preset {args.preset} with --config {args.config}: a configuration file starts "
            f"from its own preset; write 'preset: {args.preset}' in it, or drop one of the two"
        )
    return args.preset or "default"


def _load(args: argparse.Namespace) -> tuple[Row, RunConfig]:
    """The row and the settings of a command (``run``, ``compare``, ``validate``), whose
    warnings it says here, once (the command derives the settings again, silently)."""
    from vinespray.config import run_config, say_warnings
    from vinespray.row.io import load_row

    row = load_row(args.row)
    config = run_config(args.config, preset=_preset(args))
    if getattr(args, "plant", None):
        import dataclasses

        config = config.replace(sim=dataclasses.replace(config.sim, plant=args.plant))
    say_warnings(config)
    return row, config


def _canopy_from_row(row: Row, config: RunConfig) -> RunConfig:
    """``config`` with the canopy's distance from the path that the row records (a detected
    row does), warning when the configured one differs."""
    import dataclasses

    canopy_y = row.canopy_y
    if canopy_y is None:
        return config
    configured = config.robot.canopy_y
    if abs(canopy_y - configured) > 0.01:
        log.warning(
            "%s: the canopy is %.3f m from the path (canopy_y), robot.canopy_y = %.3f m: "
            "spraying at the row's",
            row.source or row.display_name,
            canopy_y,
            configured,
        )
    return config.replace(robot=dataclasses.replace(config.robot, canopy_y=float(canopy_y)))


def _warn_row(row: Row, config: RunConfig) -> None:
    from vinespray.feasibility import check_row

    for warning in check_row(row, config):
        log.warning("%s", warning)


def _summary(name: str, metrics: dict[str, Any], out: str) -> str:
    spray = metrics.get("spray", {})
    ref = metrics["tracking_mm"]["vs_reference"]["rms"]["total"]
    opt = metrics["tracking_mm"]["vs_optimal"]["rms"]["total"]
    state = "finished" if metrics["finished"] else "NOT finished"
    cover = (
        f"coverage {100 * spray['coverage']:.1f} %, waste {100 * spray['waste']:.1f} %, "
        if spray
        else ""
    )
    return (
        f"{name}: {state} in {metrics['duration_s']:.1f} s, {cover}tracking {ref:.1f} mm RMS vs "
        f"the reference ({opt:.2f} vs the plan), {metrics['realtime_factor']:.0f}x real time "
        f"-> {out}/report.md"
    )


def cmd_run(args: argparse.Namespace) -> int:
    from vinespray.config import paper_config, paper_reference
    from vinespray.io_util import check_replaceable
    from vinespray.report.run_report import write_run_report
    from vinespray.row.io import load_row
    from vinespray.sim.loop import simulate

    row, config = _load(args)
    truth = load_row(args.truth) if args.truth else None
    check_replaceable(args.out, kind="run")  # before minutes of simulation, not after
    config = _canopy_from_row(row, config)
    _warn_row(row, config)
    name = row.display_name
    progress = Progress(f"spraying {name}", enabled=not args.quiet)
    try:
        run = simulate(config, row, progress=progress)
        paper_run = None
        if not args.no_paper and config.preset != "paper":
            # the paper's reference, MPC, gains and rates on this robot, plant and nozzle
            paper = paper_config().replace(
                sim=config.sim,
                robot=config.robot,
                nozzle=config.nozzle,
                deposition=config.deposition,
                reference=paper_reference(config.nozzle),
            )
            progress.restart("paper set-up (10 Hz)")
            paper_run = simulate(paper, row, progress=progress)
        progress.restart("writing the report")
        metrics = write_run_report(
            run,
            args.out,
            paper_run=paper_run,
            title=f"vinespray run: {name}",
            bags=args.bag,
            truth=truth,
            progress=progress,
        )
    finally:
        progress.close()
    print(_summary(name, metrics, args.out))
    from vinespray.evaluation import run_problems

    problems = run_problems(metrics, config)
    for problem in problems:
        log.warning("%s", problem)
    return _exit_code(metrics, problems, strict=args.strict)


def cmd_report(args: argparse.Namespace) -> int:
    from vinespray.io_util import check_replaceable
    from vinespray.report.run_report import write_run_report
    from vinespray.runlog import read_log

    check_replaceable(args.out, kind="run")
    run = read_log(args.log_dir)
    name = run.row.display_name
    progress = Progress("writing the report", enabled=not args.quiet)
    try:
        metrics = write_run_report(
            run, args.out, title=f"vinespray {run.source} run: {name}", progress=progress
        )
    finally:
        progress.close()
    print(_summary(name, metrics, args.out))
    from vinespray.evaluation import run_problems

    problems = run_problems(metrics, run.config)
    for problem in problems:
        log.warning("%s", problem)
    return _exit_code(metrics, problems, strict=args.strict)


def _exit_code(metrics: dict[str, Any], problems: list[str], *, strict: bool) -> int:
    """A run that did not finish never exits 0; one that finished but went wrong otherwise
    (``problems``: coverage, tracking) exits 1 only when ``strict``."""
    if not metrics["finished"] or (problems and strict):
        return EXIT_RUN_FAILED
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from vinespray.experiments.compare import compare, sweep
    from vinespray.io_util import check_replaceable
    from vinespray.report.comparison import write_comparison

    row, config = _load(args)
    check_replaceable(args.out, kind="compare")
    _warn_row(row, config)
    quiet = args.quiet or not sys.stderr.isatty()

    def say(label: str) -> None:
        if not quiet:
            sys.stderr.write(f"vinespray compare: {label}\n")

    comp = compare(row, config, progress=say)
    points = sweep(row, comp.config, progress=say) if args.sweep else None
    say("writing the comparison")
    write_comparison(comp, args.out, sweep_points=points)
    for res in comp.results.values():
        m = res.metrics
        print(
            f"{res.label:28s} {res.row_time_s:7.1f} s {m['liquid_l']:6.3f} L coverage "
            f"{100 * m['coverage']:5.1f} % waste {100 * m['waste']:5.1f} % overdose "
            f"{100 * m['overdose']:5.1f} %"
        )
    print(f"-> {args.out}/comparison.md")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    row, config = _load(args)
    _warn_row(row, config)
    print(
        f"{args.row}: ok, {len(row.segments)} segment(s), {row.length:.2f} m, "
        f"{row.foliage_area:.2f} m² of foliage between {row.z_min:.2f} and {row.z_max:.2f} m"
    )
    return 0


def cmd_config(args: argparse.Namespace) -> int:
    from vinespray.config import (
        config_to_yaml,
        load_config,
        preset_config,
        run_config,
        say_warnings,
    )

    if args.check:
        say_warnings(load_config(args.check))
        print(f"{args.check}: ok")
        return 0
    if args.resolved:
        config = run_config(args.config, preset=_preset(args))
        say_warnings(config)
        sys.stdout.write(config_to_yaml(config))
        return 0
    if args.config:
        raise ConfigError("config: --config goes with --resolved (or use --check FILE)")
    sys.stdout.write(config_to_yaml(preset_config(_preset(args)), derived_as_auto=True))
    return 0


def cmd_figure5(args: argparse.Namespace) -> int:
    from vinespray.report.figure5 import write_figure5

    for path in write_figure5(Path(args.out)):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vinespray", description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--version", action="version", version=f"vinespray {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def with_preset(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--preset",
            help="settings to start from when no --config is given: a preset of "
            "vinespray.config.PRESETS (default, paper; an unknown name lists them); a --config "
            "file names its own ('preset:' in it)",
        )

    def with_strict(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--strict",
            action="store_true",
            help="exit 1 also when the finished run went wrong (coverage < 90 %%, off its "
            "reference); a run that did not finish always exits 1",
        )

    def with_row(p: argparse.ArgumentParser) -> None:
        p.add_argument("row", help="row description (.yaml or .csv)")
        p.add_argument("--config", help="run configuration (YAML); default: built-in defaults")
        with_preset(p)

    def with_simulation(p: argparse.ArgumentParser) -> None:
        with_row(p)
        p.add_argument("--out", required=True, help="output directory (replaced when complete)")
        p.add_argument("--plant", choices=("physics", "kinematic"), help="override sim.plant")

    p = sub.add_parser("run", help="spray a row in simulation and write the report")
    with_simulation(p)
    p.add_argument(
        "--no-paper",
        action="store_true",
        help="skip the comparison run with the paper's 10 Hz set-up",
    )
    p.add_argument(
        "--bag",
        action="store_true",
        help="also write the run as a ROS 1 bag and MCAP (run.bag, run.mcap)",
    )
    p.add_argument(
        "--truth",
        metavar="ROW",
        help="measure the spray on this canopy (the true one) instead of the sprayed row",
    )
    with_strict(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "report", help="the report of a run log (a run's --out folder or a ROS ~log_dir)"
    )
    p.add_argument("log_dir", help="folder with log.json, trajectory.csv, config.yaml, row.yaml")
    p.add_argument("--out", required=True, help="output directory")
    with_strict(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser(
        "compare", help="vinespray beside a constant-speed arm and two booms on one row"
    )
    with_simulation(p)
    p.add_argument(
        "--sweep",
        action="store_true",
        help="also sweep spray width and edge offsets for every method (kinematic plant, minutes)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("validate", help="check a row file (and a configuration) without running")
    with_row(p)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser(
        "config", help="print the default configuration, what a run would use, or check a file"
    )
    p.add_argument(
        "--print-defaults",
        action="store_true",
        help="print every setting as YAML with its unit; derived ones as auto (the default)",
    )
    p.add_argument(
        "--resolved",
        action="store_true",
        help="print every setting a run would use (with --config FILE: that file's)",
    )
    p.add_argument("--config", metavar="FILE", help="with --resolved: the file to resolve")
    with_preset(p)
    p.add_argument("--check", metavar="FILE", help="validate a configuration file")
    p.set_defaults(func=cmd_config)

    p = sub.add_parser("figure5", help="reproduce the paper's Figure 5 and Table 1")
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=cmd_figure5)

    for module in FEATURE_COMMANDS:
        importlib.import_module(module).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    for level in (logging.DEBUG, logging.INFO, logging.WARNING, logging.ERROR):
        logging.addLevelName(level, logging.getLevelName(level).lower())
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="vinespray: %(levelname)s: %(message)s",
    )
    func: Callable[[argparse.Namespace], int] = args.func
    debug = os.environ.get("VINESPRAY_DEBUG") == "1"
    # a kill (SIGTERM) ends a command as Ctrl-C does: workers stopped, nothing half-written
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        return func(args)
    except VinesprayError as exc:
        if debug:
            raise
        sys.stderr.write(f"vinespray: error: {squash(exc)}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        killed = isinstance(exc, Terminated)
        sys.stderr.write(f"vinespray: {'terminated' if killed else 'interrupted'}\n")
        return 128 + (signal.SIGTERM if killed else signal.SIGINT)
    except Exception as exc:  # a bug: still one line for the user
        if debug:
            raise
        sys.stderr.write(
            f"vinespray: internal error: {one_line(exc)} (set VINESPRAY_DEBUG=1 for a traceback)\n"
        )
        return EXIT_INTERNAL
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class Terminated(KeyboardInterrupt):
    """The process was sent SIGTERM (handled as an interrupt)."""


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated


if __name__ == "__main__":
    raise SystemExit(main())
