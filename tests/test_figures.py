"""The report's figures: each is written as a PNG and has the panels, axes and series it should,
and no text in it overlaps other text (titles, tick labels, axis labels, legends).

A short kinematic run gives real data for the run figures; a 50 m row is checked on a run made
from its reference (perfect tracking), which is all the panel layout needs and takes no
simulation. The comparison's dose maps are checked on the short run's deposit under every
method's name, and on a long row's foliage mask as the dose.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread
from matplotlib.transforms import Bbox

from vinespray.assembly import build_run
from vinespray.config import RunConfig
from vinespray.controller.types import Status
from vinespray.evaluation import evaluate, tracking_mask
from vinespray.experiments.compare import LABELS, Comparison, MethodResult, SweepPoint
from vinespray.report import figures as F
from vinespray.report.comparison import dose_maps_figure, tradeoff_figure
from vinespray.row import Row, load_row
from vinespray.runlog import COLUMNS, RunLog, derived_columns
from vinespray.sim.loop import simulate
from vinespray.sim_settings import SimConfig
from vinespray.spray import Deposit
from vinespray.spray.deposition import CanopyGrid, DepositionConfig, foliage_fraction

ROOT = Path(__file__).resolve().parents[1]
LONG_ROW = ROOT / "examples" / "rows" / "long_row_50m.yaml"
RUN_FIGURES = (
    "tracking_reference.png",
    "tracking_optimal.png",
    "x_components.png",
    "orientation.png",
    "solve_times.png",
    "dose.png",
)


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def short_run(short_row: Row) -> RunLog:
    return simulate(RunConfig(sim=SimConfig(plant="kinematic")), short_row)


@pytest.fixture(scope="module")
def short_dose(short_run: RunLog) -> tuple[Deposit, float, dict[str, float]]:
    metrics, dep = evaluate(short_run)
    return dep, metrics["spray"]["nominal_dose_l_per_m2"], metrics["spray"]


@pytest.fixture(scope="module")
def long_row() -> Row:
    return load_row(LONG_ROW)


@pytest.fixture(scope="module")
def long_run(long_row: Row) -> RunLog:
    """A run on the 50 m row that follows its reference exactly (no simulation)."""
    config = RunConfig(sim=SimConfig(plant="kinematic"))
    parts = build_run(config, long_row)
    ref = parts.reference
    tau = np.arange(0.0, ref.duration, 0.1)[1:]
    n = tau.size
    y_ref = np.asarray(ref.position(tau), dtype=float).reshape(n, 2)
    cols: dict[str, Any] = {
        name: np.zeros((n, w)) if w > 1 else np.zeros(n) for name, w in COLUMNS.items()
    }
    p_base = np.convolve(np.pad(y_ref[:, 0], 50, mode="edge"), np.ones(101) / 101, "valid")
    cols.update(
        t=tau.copy(),
        tau=tau,
        p_base_meas=p_base,
        v_base_meas=np.gradient(p_base, tau),
        v_base_cmd=np.gradient(p_base, tau),
        status=np.full(n, float(Status.RUNNING.code)),
        p_spray_meas=np.column_stack([y_ref[:, 0], np.full(n, 0.5), y_ref[:, 1]]),
        p_star=y_ref.copy(),
        p_arm_x_plan=y_ref[:, 0] - p_base,
        mpc_solved=(np.arange(n) % 10 == 0).astype(float),
        mpc_ms=np.where(np.arange(n) % 10 == 0, 0.4, np.nan),
        tsc_ms=np.full(n, 0.05),
    )
    cols.update(derived_columns(cols, arm=parts.arm, reference=ref))
    return RunLog(config=config, row=long_row, reference=ref, columns=cols, finished=True)


def _fake_comparison(row: Row, dep: Deposit, nominal: float, spray: dict[str, float]) -> Comparison:
    results = {
        key: MethodResult(
            key=key, row_time_s=50.0 + i, base_speed_mps=0.1, metrics=dict(spray), deposit=dep
        )
        for i, key in enumerate(LABELS)
    }
    return Comparison(
        row=row,
        config=RunConfig(),
        plant="kinematic",
        nominal_dose_l_per_m2=nominal,
        results=results,
    )


@pytest.fixture(scope="module")
def comparison(short_row: Row, short_dose: tuple[Deposit, float, dict[str, float]]) -> Comparison:
    return _fake_comparison(short_row, *short_dose)


@pytest.fixture(scope="module")
def long_comparison(
    long_row: Row, short_dose: tuple[Deposit, float, dict[str, float]]
) -> Comparison:
    """The 50 m row with the nominal dose on its foliage (a dose map only needs a grid), on
    4 cm cells."""
    template, nominal, spray = short_dose
    grid = CanopyGrid.for_row(long_row, DepositionConfig(cell_size=0.04))  # coarse: fast
    foliage = foliage_fraction(long_row, grid)
    dep = Deposit(
        grid=grid,
        dose=nominal * foliage,
        foliage=foliage,
        liquid_sprayed_l=1.0,
        nozzle=template.nozzle,
    )
    return _fake_comparison(long_row, dep, nominal, spray)


# ----------------------------------------------------------------------------- helpers


def _texts(fig: Any) -> list[tuple[str, Bbox]]:
    """Every visible, non-empty text of ``fig`` (titles, tick labels, axis labels, legend
    texts) with its box in display pixels, and every legend's frame as one box."""
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    out: list[tuple[str, Bbox]] = []

    def add(kind: str, artist: Any) -> None:
        if artist.get_visible() and (not hasattr(artist, "get_text") or artist.get_text()):
            out.append((f"{kind}:{getattr(artist, 'get_text', lambda: '')()}",
                        artist.get_window_extent(renderer)))  # fmt: skip

    if fig._suptitle is not None:
        add("suptitle", fig._suptitle)
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for title in (ax.title, ax._left_title, ax._right_title):
            add("title", title)
        for axis in (ax.xaxis, ax.yaxis):
            add("label", axis.label)
            lo, hi = sorted(axis.get_view_interval())
            span = hi - lo
            locs = axis.get_majorticklocs()
            for loc, tick in zip(locs, axis.get_major_ticks(len(locs)), strict=True):
                if lo - 1e-9 * span <= loc <= hi + 1e-9 * span:  # the ones drawn
                    add("tick", tick.label1)
                    add("tick", tick.label2)
        if ax.get_legend() is not None:
            add("legend", ax.get_legend())
    for legend in fig.legends:
        add("legend", legend)
    return out


def _overlaps(fig: Any) -> list[tuple[str, str]]:
    """Pairs of texts of ``fig`` whose boxes intersect (by more than a pixel)."""
    boxes = _texts(fig)
    bad = []
    for (name_a, a), (name_b, b) in itertools.combinations(boxes, 2):
        if a.width <= 0 or b.width <= 0:
            continue
        if name_a.startswith("legend") and name_b.startswith("legend"):
            continue
        w = min(a.x1, b.x1) - max(a.x0, b.x0)
        h = min(a.y1, b.y1) - max(a.y0, b.y0)
        if w > 1.0 and h > 1.0:
            bad.append((name_a, name_b))
    return bad


def _lines(ax: Any) -> dict[str, Any]:
    return {line.get_label(): line for line in ax.get_lines()}


def _close(fig: Any) -> None:
    F.pyplot().close(fig)


# ----------------------------------------------------------------------------- run figures


def test_every_run_figure_is_written_as_a_png(
    short_run: RunLog, short_dose: tuple[Deposit, float, dict[str, float]], tmp_path: Path
) -> None:
    dep, nominal, _ = short_dose
    seen: list[float] = []
    paths = F.write_run_figures(short_run, tmp_path, dep=dep, nominal=nominal,
                                progress=seen.append)  # fmt: skip
    assert [p.name for p in paths] == list(RUN_FIGURES)
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        pixels = imread(path)
        assert pixels.shape[0] > 200 and pixels.shape[1] > 400, path.name
        assert pixels.std() > 0.05, f"{path.name} is blank"
    assert seen[-1] == 1.0 and len(seen) == len(RUN_FIGURES)


@pytest.mark.parametrize(("against", "target"), [("reference", "reference"), ("optimal", "plan")])
def test_the_reference_is_drawn_on_top_of_the_measured_path(
    short_run: RunLog, against: str, target: str
) -> None:
    fig = F.tracking_figure(short_run, against=against)
    (ax,) = fig.axes
    lines = _lines(ax)
    measured = lines[r"measured $p_S$"]
    (ref,) = [line for label, line in lines.items() if target in label and "off" not in label]
    assert ref.get_zorder() > measured.get_zorder()
    assert ref.get_linewidth() < measured.get_linewidth()  # the wide one stays visible around
    assert measured.get_alpha() is not None and measured.get_alpha() < 1.0
    # the lines break where tracking is not judged instead of joining far samples
    judged = tracking_mask(short_run)
    assert (~judged).any()
    assert np.array_equal(np.isnan(np.asarray(measured.get_xdata(), dtype=float)), ~judged)
    assert not _overlaps(fig)
    _close(fig)


def test_a_long_row_is_drawn_in_panels_of_at_most_8_m(long_run: RunLog) -> None:
    fig = F.tracking_figure(long_run, against="reference")
    row = long_run.row
    assert len(fig.axes) == math.ceil((row.end - row.start + 0.2) / F.PANEL_WIDTH)
    spans = [ax.get_xlim() for ax in fig.axes]
    assert all(b - a <= F.PANEL_WIDTH + 1e-9 for a, b in spans)
    assert spans[0][0] <= row.start and spans[-1][1] >= row.end  # the whole row is shown
    # panels are as wide as they are tall at the row's scale: 1 m in x = 1 m in z
    assert {ax.get_aspect() for ax in fig.axes} == {1.0}
    assert not _overlaps(fig)
    _close(fig)


def test_x_components_are_three_panels_without_a_twin_axis(short_run: RunLog) -> None:
    fig = F.x_components_figure(short_run)
    ax_p, ax_a, ax_v = fig.axes
    boxes = [ax.get_position() for ax in fig.axes]
    assert all(a.y0 >= b.y1 for a, b in itertools.pairwise(boxes))  # stacked, not on top
    assert {r"measured $p_{S,x}$", r"reference $p_{S,x}$", r"base $p_{B,x}$"} <= set(_lines(ax_p))
    assert r"arm $p_{A,x}$" in _lines(ax_a)
    assert {"base speed", "commanded"} <= set(_lines(ax_v))
    ref, meas = _lines(ax_p)[r"reference $p_{S,x}$"], _lines(ax_p)[r"measured $p_{S,x}$"]
    assert ref.get_zorder() > meas.get_zorder()
    # the arm panel's scale is the arm's (tenths of a metre), not the row's
    assert np.ptp(ax_a.get_ylim()) < 0.25 * np.ptp(ax_p.get_ylim())
    assert not _overlaps(fig)
    _close(fig)


def test_long_runs_split_time_into_panels(long_run: RunLog) -> None:
    duration = float(long_run.columns["t"][-1] - long_run.columns["t"][0])
    windows = math.ceil(duration / F.TIME_PANEL)
    assert windows > 1
    fig = F.x_components_figure(long_run)
    assert len(fig.axes) == 3 * windows
    assert not _overlaps(fig)
    _close(fig)
    fig = F.orientation_figure(long_run)
    assert len(fig.axes) == windows
    assert all(np.ptp(ax.get_xlim()) <= F.TIME_PANEL + 1e-6 for ax in fig.axes)
    _close(fig)


def test_solve_time_histograms_have_their_own_count_axes(short_run: RunLog) -> None:
    fig = F.solve_times_figure(short_run)
    ax_t, ax_mpc, ax_tsc = fig.axes
    assert ax_t.get_yscale() == "log"
    for ax, name in ((ax_mpc, "MPC"), (ax_tsc, "task-space QP")):
        assert ax.get_title().startswith(name)
        assert ax.get_xscale() == "log"
        heights = [p.get_height() for p in ax.patches]
        # each histogram fills its own axes: the tallest bar reaches most of the way up
        assert max(heights) > 0.8 * ax.get_ylim()[1]
        assert any(label.startswith("median") for label in _lines(ax))
    solved = short_run.columns["mpc_solved"] > 0
    assert sum(p.get_height() for p in ax_mpc.patches) == pytest.approx(solved.sum(), abs=2)
    assert not _overlaps(fig)
    _close(fig)


def _colorbar(fig: Any) -> Any:
    (cax,) = [ax for ax in fig.axes if hasattr(ax, "_colorbar")]
    return cax


def _check_dose_colorbar(fig: Any, nominal: float) -> None:
    cax = _colorbar(fig)
    assert "mL/m$^2$" in cax.get_ylabel()
    labels = {t.get_text(): t.get_position()[1] for t in cax.get_yticklabels()}
    (nominal_label,) = [text for text in labels if "nominal" in text]
    assert labels[nominal_label] == pytest.approx(1e3 * nominal)
    assert cax.get_ylim()[1] == pytest.approx(1e3 * F.DOSE_VMAX * nominal)


def test_the_dose_figure_is_cropped_in_ml_per_m2_with_contrasting_boundaries(
    short_run: RunLog, short_dose: tuple[Deposit, float, dict[str, float]]
) -> None:
    dep, nominal, _ = short_dose
    fig = F.dose_figure(dep, short_run, nominal=nominal)
    _check_dose_colorbar(fig, nominal)
    ax_map = fig.axes[0]
    (image,) = ax_map.get_images()
    assert np.nanmax(image.get_array()) == pytest.approx(1e3 * dep.dose.max())
    # cropped: less than the whole grid, but all the foliage and liquid
    z0, z1 = dep.grid.extent[2:]
    zlo, zhi = ax_map.get_ylim()
    assert zhi - zlo < 0.8 * (z1 - z0)
    assert zlo <= short_run.row.z_min and zhi >= short_run.row.z_max
    band = [line for line in ax_map.get_lines() if line.get_path_effects()]
    assert len(band) == 2 * len(short_run.row.segments)
    assert {line.get_color() for line in band} == {"white"}
    assert not _overlaps(fig)
    _close(fig)


def test_a_long_dose_map_is_split_like_the_tracking_figure(
    long_run: RunLog, long_comparison: Comparison
) -> None:
    dep = long_comparison.results["vinespray"].deposit
    nominal = long_comparison.nominal_dose_l_per_m2
    fig = F.dose_figure(dep, long_run, nominal=nominal)
    maps = [ax for ax in fig.axes if ax.get_images()]
    assert len(maps) == len(F._panels(*F.dose_window(dep, nominal=nominal)[:2]))
    assert len(maps) >= 6
    # the fitted height leaves no empty band: each map fills its cell
    for ax in maps:
        cell, box = ax.get_position(original=True), ax.get_position()
        assert box.height > 0.9 * cell.height and box.width > 0.9 * cell.width
    assert not _overlaps(fig)
    _close(fig)


# ----------------------------------------------------------------------------- comparison


def test_the_dose_maps_show_every_method_on_one_ml_per_m2_scale(comparison: Comparison) -> None:
    fig = dose_maps_figure(comparison)
    maps = [ax for ax in fig.axes if ax.get_images()]
    assert len(maps) == len(LABELS)
    assert [ax.get_title().split(":")[0] for ax in maps] == list(LABELS.values())
    _check_dose_colorbar(fig, comparison.nominal_dose_l_per_m2)
    assert len({tuple(np.round(ax.get_position().bounds[2:], 6)) for ax in maps}) == 1  # one size
    for ax in maps:  # no margins between the panel and its cell
        cell, box = ax.get_position(original=True), ax.get_position()
        assert box.height > 0.9 * cell.height and box.width > 0.9 * cell.width
    assert not _overlaps(fig)
    _close(fig)


def test_the_dose_maps_of_a_long_row_stretch_height_and_say_so(
    long_comparison: Comparison,
) -> None:
    fig = dose_maps_figure(long_comparison)
    maps = [ax for ax in fig.axes if ax.get_images()]
    assert len(maps) == len(LABELS)
    assert len({round(ax.get_position().x0, 3) for ax in maps}) == 1  # one column
    assert "stretched" in maps[0].get_ylabel()
    assert not _overlaps(fig)
    _close(fig)


def test_the_tradeoff_figure() -> None:
    keys = ("vinespray", "constant_speed_arm", "boom", "sensing_boom")
    points = [
        SweepPoint(
            key=k,
            width_scale=w,
            offset_scale=o,
            spray_width=0.1 * w,
            row_time_s=10.0 * (i + 1) / w,
            coverage=0.9 + 0.02 * w,
            waste=0.1 * o + 0.1 * i,
            overdose=0.0,
            liquid_l=0.5,
        )
        for i, k in enumerate(keys)
        for w, o in itertools.product((0.8, 1.0, 1.25), (0.85, 1.15))
    ]
    fig = tradeoff_figure(points)
    ax_w, ax_t = fig.axes
    assert ax_t.get_yscale() == "log"
    legend = [t.get_text() for t in ax_w.get_legend().get_texts()]
    assert legend == [*(LABELS[k] for k in keys), "99 % coverage"]
    markers = [line for line in ax_w.get_lines() if line.get_linestyle() == "None"]
    assert [len(line.get_xdata()) for line in markers] == [6] * len(keys)
    assert not _overlaps(fig)
    _close(fig)


def test_figure5_draws_the_reference_on_top() -> None:
    from vinespray.experiments.figure5 import figure5_cases
    from vinespray.report.figure5 import figure5_figure

    fig = figure5_figure(figure5_cases())
    for ax in fig.axes[:3]:
        lines = _lines(ax)
        ref, p_sx = lines["reference $p_{S,x}$"], lines["$p_{S,x}$"]
        assert ref.get_zorder() > max(line.get_zorder() for line in ax.get_lines() if line != ref)
        assert ref.get_linewidth() < p_sx.get_linewidth()
    assert not _overlaps(fig)
    _close(fig)
