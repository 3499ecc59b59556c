"""The ``vinespray`` command line: run, compare, validate, config, figure5.

Every error a user can cause is reported as one line on stderr with a non-zero exit code (2 for
bad input), never a traceback (set ``VINESPRAY_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

# One BLAS thread: the controller's matrices are small, and BLAS threads on a 2-core machine
# only add latency (set before numpy is first imported; the user's own setting wins).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from vinespray import __version__  # noqa: E402
from vinespray.errors import VinesprayError  # noqa: E402

if TYPE_CHECKING:
    from vinespray.config import RunConfig
    from vinespray.row.model import Row

log = logging.getLogger("vinespray")

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1

#: modules that add their own sub-commands: each has ``register(subparsers)``, which adds its
#: parsers with ``set_defaults(func=handler)``, ``handler(args) -> exit code``; they import
#: their heavy dependencies inside the handler, so ``vinespray --help`` stays fast
FEATURE_COMMANDS: tuple[str, ...] = ("vinespray.mission.commands",)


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

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def _load(args: argparse.Namespace) -> tuple[Row, RunConfig]:
    from vinespray.config import PRESETS, load_config
    from vinespray.row.io import load_row

    row = load_row(args.row)
    config = load_config(args.config) if args.config else PRESETS[args.preset]()
    return row, config


def cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from vinespray.config import paper_config, paper_reference
    from vinespray.feasibility import check_row
    from vinespray.io_util import check_replaceable
    from vinespray.report.run_report import write_run_report
    from vinespray.sim.loop import simulate

    row, config = _load(args)
    check_replaceable(args.out)  # before minutes of simulation, not after
    if args.plant:
        config = config.replace(sim=dataclasses.replace(config.sim, plant=args.plant))
    for warning in check_row(row, config):
        log.warning("%s", warning)
    progress = Progress(f"spraying {row.name or args.row}", enabled=not args.quiet)
    try:
        run = simulate(config, row, progress=progress)
        paper_run = None
        if not args.no_paper:
            paper = paper_config()
            # the paper's reference, MPC, gains and rates on this robot, plant and nozzle
            paper = paper.replace(
                sim=config.sim,
                robot=config.robot,
                nozzle=config.nozzle,
                deposition=config.deposition,
                reference=paper_reference(config.nozzle),
            )
            progress.label = "paper set-up (10 Hz)"
            paper_run = simulate(paper, row, progress=progress)
    finally:
        progress.close()
    metrics = write_run_report(
        run,
        args.out,
        paper_run=paper_run,
        title=f"vinespray run: {row.name or Path(args.row).stem}",
        bags=args.bag,
    )
    opt = metrics["tracking_mm"]["vs_optimal"]
    speed = metrics["base_speed_mps"]
    spray = metrics["spray"]
    print(
        f"{row.name or args.row}: {'finished' if metrics['finished'] else 'NOT finished'} in "
        f"{metrics['duration_s']:.1f} s, tracking vs p_S* {opt['rms']['total']:.2f} mm RMS "
        f"({opt['max']['total']:.2f} max), base {speed['gaps_mean']:.2f} m/s in gaps vs "
        f"{speed['tallest_foliage_mean']:.2f} in the tallest foliage, coverage "
        f"{100 * spray['coverage']:.1f} %, waste {100 * spray['waste']:.1f} %, "
        f"{metrics['realtime_factor']:.0f}x real time -> {args.out}/report.md"
    )
    return 0 if metrics["finished"] else 3


def cmd_compare(args: argparse.Namespace) -> int:
    from vinespray.feasibility import check_row
    from vinespray.io_util import check_replaceable
    from vinespray.report.compare import compare, sweep, write_comparison

    row, config = _load(args)
    check_replaceable(args.out)
    for warning in check_row(row, config):
        log.warning("%s", warning)
    quiet = args.quiet or not sys.stderr.isatty()

    def say(label: str) -> None:
        if not quiet:
            sys.stderr.write(f"vinespray compare: {label}\n")

    comp = compare(row, config, plant=args.plant, progress=say)
    points = sweep(row, comp.config, progress=say) if args.sweep else None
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
    from vinespray.feasibility import check_row

    row, config = _load(args)
    warnings = check_row(row, config)
    for w in warnings:
        print(f"warning: {w}")
    print(
        f"{args.row}: ok, {len(row.segments)} segment(s), {row.length:.2f} m, "
        f"{row.foliage_area:.2f} m² of foliage between {row.z_min:.2f} and {row.z_max:.2f} m"
    )
    return 0


def cmd_config(args: argparse.Namespace) -> int:
    from vinespray.config import PRESETS, config_to_yaml, load_config

    if args.check:
        load_config(args.check)
        print(f"{args.check}: ok")
        return 0
    sys.stdout.write(config_to_yaml(PRESETS[args.preset]()))
    return 0


def cmd_figure5(args: argparse.Namespace) -> int:
    from vinespray.report.figure5 import write_figure5

    for path in write_figure5(Path(args.out)):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vinespray", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"vinespray {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log more")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def with_row(p: argparse.ArgumentParser) -> None:
        p.add_argument("row", help="row description (.yaml or .csv)")
        p.add_argument("--config", help="run configuration (YAML); default: built-in defaults")
        p.add_argument(
            "--preset",
            choices=("default", "paper"),
            default="default",
            help="settings to start from when no --config is given",
        )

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
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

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

    p = sub.add_parser("config", help="print the default configuration, or check a file")
    p.add_argument("--print-defaults", action="store_true", help="print every setting as YAML")
    p.add_argument("--preset", choices=("default", "paper"), default="default")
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
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="vinespray: %(levelname)s: %(message)s",
    )
    func: Callable[[argparse.Namespace], int] = args.func
    debug = os.environ.get("VINESPRAY_DEBUG") == "1"
    try:
        return func(args)
    except VinesprayError as exc:
        if debug:
            raise
        sys.stderr.write(f"vinespray: error: {' '.join(str(exc).split())}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("vinespray: interrupted\n")
        return 130
    except Exception as exc:  # a bug: still one line for the user
        if debug:
            raise
        sys.stderr.write(
            f"vinespray: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
            "(set VINESPRAY_DEBUG=1 for a traceback)\n"
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
