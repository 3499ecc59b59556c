"""`vinespray compare` end to end: every method runs on the same row and deposition model, the
outputs are written whole, and the targets hold on the bundled rows (kinematic plant)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vinespray.cli import main
from vinespray.config import RunConfig
from vinespray.experiments.compare import (
    LABELS,
    Comparison,
    compare,
    least_waste_at,
    sweep,
)
from vinespray.report.comparison import write_comparison
from vinespray.row import Row, load_row

ROWS = Path(__file__).resolve().parents[1] / "examples" / "rows"
SHORT_ROW = Path(__file__).resolve().with_name("data") / "short_row.yaml"


@pytest.fixture(scope="module")
def short_comparison(short_row: Row) -> Comparison:
    return compare(short_row, RunConfig(), plant="kinematic")


def test_every_method_is_judged_against_one_nominal_dose(short_comparison: Comparison) -> None:
    comp = short_comparison
    assert list(comp.results) == list(LABELS)
    for res in comp.results.values():
        assert res.metrics["nominal_dose_l_per_m2"] == pytest.approx(comp.nominal_dose_l_per_m2)
        assert 0.0 <= res.metrics["waste"] <= 1.0 and res.row_time_s > 0
        # the liquid is what the nozzles delivered: the sum of the deposit plus what missed it
        assert res.deposit.liquid_on_grid_l <= res.metrics["liquid_l"] + 1e-9


def test_where_each_method_wins(short_comparison: Comparison) -> None:
    r = short_comparison.results
    # the booms are fastest; the always-on boom wastes most (it sprays the gaps)
    assert r["boom"].row_time_s < 0.5 * r["vinespray"].row_time_s
    assert r["sensing_boom"].row_time_s == pytest.approx(r["boom"].row_time_s)
    assert r["boom"].metrics["waste"] > 0.4
    assert r["sensing_boom"].metrics["liquid_l"] < r["boom"].metrics["liquid_l"]
    # vinespray covers the foliage and wastes far less than the always-on boom (the
    # canopy-sensing boom, with the same narrow nozzle, wastes less still on this row)
    assert r["vinespray"].metrics["coverage"] >= 0.99
    assert r["vinespray"].metrics["waste"] < 0.5 * r["boom"].metrics["waste"]
    # constant flow is the same run's trajectory
    assert r["vinespray_constant_flow"].row_time_s == r["vinespray"].row_time_s


def test_outputs_are_written_whole(short_comparison: Comparison, tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    write_comparison(short_comparison, out)
    assert sorted(p.name for p in out.iterdir()) == [
        ".vinespray-files.json",
        "comparison.json",
        "comparison.md",
        "dose_maps.png",
    ]
    data = json.loads((out / "comparison.json").read_text())
    assert set(data["methods"]) == set(LABELS)
    text = (out / "comparison.md").read_text()
    for label in LABELS.values():
        assert f"| {label} |" in text
    assert (out / "dose_maps.png").read_bytes()[:4] == b"\x89PNG"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_cli_compare_writes_the_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "cli"
    code = main(["compare", str(SHORT_ROW), "--out", str(out), "--plant",
                 "kinematic", "-q"])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "constant-speed arm" in printed and "canopy-sensing boom" in printed
    assert (out / "comparison.md").exists()
    assert main(["compare", str(tmp_path / "missing.yaml"), "--out", str(out)]) == 2


def test_sweep_points_and_least_waste(short_row: Row) -> None:
    points = sweep(
        short_row, width_scales=(1.0,), offset_scales=(0.85, 1.15), keys=("vinespray", "boom")
    )
    assert len(points) == 4
    vs = [p for p in points if p.key == "vinespray"]
    # larger offsets: strokes and pass farther inside, less waste
    assert vs[1].waste < vs[0].waste
    best = least_waste_at(points, coverage=0.0)
    assert best["vinespray"]["waste"] == pytest.approx(min(p.waste for p in vs))
    assert least_waste_at(points, coverage=1.01)["boom"] is None


@pytest.mark.slow
@pytest.mark.parametrize("row_file", ["demo_row.yaml", "paper_row.yaml"])
def test_targets_on_the_bundled_rows(row_file: str) -> None:
    comp = compare(load_row(ROWS / row_file), RunConfig(), plant="kinematic")
    r = comp.results
    vs = r["vinespray"].metrics
    assert vs["coverage"] >= 0.99 and vs["waste"] <= 0.15 and vs["overdose"] <= 0.05
    arm = r["constant_speed_arm"]
    assert vs["coverage"] >= arm.metrics["coverage"]
    assert r["vinespray"].row_time_s <= 0.75 * arm.row_time_s
    # less waste than the always-on boom; the canopy-sensing boom with the same narrow nozzle
    # wastes less still (the README's comparison says so)
    assert vs["waste"] < 0.5 * r["boom"].metrics["waste"]
    assert np.isfinite(vs["uniformity_cv"])
