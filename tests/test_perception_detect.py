"""Foliage detection against ground truth: synthetic clouds of known rows with each kind of
clutter, bad input, and the real LiDAR scan."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from vinespray.perception import CloudError, DetectionError, detect_row, read_cloud
from vinespray.perception.detect import DetectConfig
from vinespray.perception.synthetic import Clutter, synthetic_cloud
from vinespray.row import Row, load_row, make_segment

ROOT = Path(__file__).resolve().parents[1]
ROWS = ROOT / "examples" / "rows"
REAL = (
    Path(
        os.environ.get(
            "VINESPRAY_REAL_SCANS",
            Path(__file__).resolve().parents[2] / "shared/data/real-scans",
        )
    )
    / "protolidar-grapevine"
)


def boundary_errors(true: Row, found: Row) -> tuple[float, float]:
    """RMS [m] of the lower and upper boundary errors over the true foliage, and the share of
    the true foliage's length where nothing was found."""
    xs = np.concatenate([np.linspace(s.start + 0.01, s.end - 0.01, 400) for s in true.segments])
    lt, ut = true.band(xs)
    ld, ud = found.band(xs)
    ok = np.isfinite(ld)
    e = np.concatenate(((ld - lt)[ok], (ud - ut)[ok]))
    return float(np.sqrt(np.mean(e**2))), float((~ok).mean())


def assert_matches(true: Row, found: Row, *, rms: float = 0.02, ends: float = 0.05) -> None:
    assert len(found.segments) == len(true.segments), "a vine was missed or invented"
    for a, b in zip(true.segments, found.segments, strict=True):
        assert abs(a.start - b.start) <= ends and abs(a.end - b.end) <= ends
    err, missed = boundary_errors(true, found)
    assert missed == 0.0
    assert err <= rms, f"boundary RMS {100 * err:.2f} cm"


SHORT = Row(
    segments=(
        make_segment([0.3, 0.8, 1.3], [0.55, 0.5, 0.55], [1.1, 1.3, 1.1]),
        make_segment([1.9, 2.4, 2.8], [0.5, 0.48, 0.55], [1.0, 1.2, 1.05]),
    ),
    name="short",
)


@pytest.mark.parametrize(
    "clutter",
    [
        Clutter(),
        Clutter(slope_x=0.08, slope_y=0.05),
        Clutter(bumps=0.04),
        Clutter(weeds=3000.0),
        Clutter(next_row=1.8),
        Clutter(next_row=3.0),
        Clutter(holes=3),
        Clutter(noise=0.006),
        Clutter(outliers=0.01),
        Clutter(missing=0.03),
        Clutter(posts=1.1),  # posts in the gap, inside the vines and 0.2 m from an end
        Clutter(trunks=True, wires=(0.5, 0.8, 1.1, 1.3)),
    ],
    ids=[
        "default",
        "slope",
        "bumps",
        "weeds",
        "next-row-1.8",
        "next-row-3",
        "holes",
        "noise",
        "outliers",
        "missing",
        "posts",
        "wires-at-boundaries",
    ],
)
def test_each_kind_of_clutter_on_a_short_row(clutter):
    det = detect_row(synthetic_cloud(SHORT, clutter, seed=3), name="short")
    assert det.row.name == "short"
    # outliers next to the band and patches of missing returns at its edges move the
    # boundaries most (measured: 3.0 and 2.6 cm RMS on this sparse synthetic cloud)
    worst = clutter.outliers > 0 or clutter.missing > 0
    assert_matches(SHORT, det.row, rms=0.032 if worst else 0.025)
    assert abs(det.canopy_y - clutter.canopy_y) < 0.03
    assert det.canopy_y == det.row.canopy_y  # one source: the detected row
    assert det.x.shape == det.density.shape == det.depth.shape
    assert np.all((det.density >= 0) & (det.density <= 1))


def test_every_bundled_row_with_all_clutter_at_once():
    for path in sorted(ROWS.glob("*.yaml")):
        row = load_row(path)
        if row.length > 20:
            row = Row(segments=tuple(s for s in row.segments if s.end < 16), name=row.name)
        clutter = Clutter(slope_x=0.05, bumps=0.03, weeds=2000.0, next_row=2.2, holes=1)
        det = detect_row(synthetic_cloud(row, clutter, seed=1))
        assert_matches(row, det.row, rms=0.025)


def test_breakpoints_only_where_the_boundary_bends():
    flat = Row(segments=(make_segment([0.5, 3.5], [0.5, 0.5], [1.3, 1.3]),))
    det = detect_row(synthetic_cloud(flat, Clutter(), seed=0))
    # leaf-level roughness still adds breakpoints (13 measured on 3 m; one per cm would be 300)
    assert det.row.segments[0].x.size <= 16, det.row.segments[0].x
    assert_matches(flat, det.row)


def test_min_gap_splits_or_joins():
    row = Row(
        segments=(
            make_segment([0.5, 1.5], [0.5, 0.5], [1.2, 1.2]),
            make_segment([1.75, 2.8], [0.5, 0.5], [1.2, 1.2]),
        )
    )
    pts = synthetic_cloud(row, Clutter(), seed=2)
    assert len(detect_row(pts, min_gap=0.2).row.segments) == 2
    assert len(detect_row(pts).row.segments) == 1  # the 0.25 m gap is below the default 0.3
    # the configuration's min_gap holds unless min_gap is given
    assert len(detect_row(pts, config=DetectConfig(min_gap=0.2)).row.segments) == 2


def test_bad_input_gets_one_line_errors():
    with pytest.raises(CloudError, match="no points"):
        detect_row(np.empty((0, 3)))
    with pytest.raises(CloudError, match="NaN"):
        detect_row(np.array([[0.0, 1.0, np.nan]]))
    mm = synthetic_cloud(SHORT, Clutter(), seed=0) * 1000.0
    with pytest.raises(CloudError, match="millimetres"):
        detect_row(mm)
    ground_only = np.random.default_rng(0).uniform([0, 0, 0], [3, 2, 0.02], (5000, 3))
    with pytest.raises(DetectionError, match="no row found"):
        detect_row(ground_only)
    with pytest.raises(DetectionError, match="no row found"):
        detect_row(np.array([[-1.0, 1.0, 1.0]] * 10))


@pytest.mark.skipif(not (REAL / "row_frame.xyz").is_file(), reason=f"real scan not at {REAL}")
def test_the_real_lidar_scan():
    pts = read_cloud(REAL / "row_frame.xyz")
    assert pts.shape == (6616, 3)
    det = detect_row(pts)
    assert len(det.row.segments) == 1
    seg = det.row.segments[0]
    assert seg.start < 0.1 and seg.end > 1.8  # the whole 1.9 m, no gap
    assert np.all((seg.lower >= 0.45) & (seg.lower <= 0.80)), seg.lower
    assert np.all((seg.upper >= 1.05) & (seg.upper <= 1.85)), seg.upper
    # the ground, trunk returns and the tractor's points (y near 0) are not foliage
    assert 0.45 <= det.y_window[0] and det.canopy_y > 0.5


def test_a_detection_keeps_canopy_y_once_in_its_row():
    """``Detection.canopy_y`` is the row's, not a second field that could disagree with it."""
    import dataclasses

    from vinespray.perception.detect import Detection

    assert "canopy_y" not in {f.name for f in dataclasses.fields(Detection)}
    det = detect_row(synthetic_cloud(SHORT, Clutter(), seed=2))
    moved = dataclasses.replace(det, row=dataclasses.replace(det.row, canopy_y=1.25))
    assert (det.canopy_y, moved.canopy_y) == (det.row.canopy_y, 1.25)


def test_cli_detect_with_a_transform_and_csv_output(tmp_path, capsys):
    from vinespray.cli import main
    from vinespray.perception.cloud import write_ply

    pts_row = synthetic_cloud(SHORT, Clutter(), seed=5)
    # a sensor frame: turned 90 deg about z and shifted; row_from_sensor maps it back
    row_from_sensor = np.eye(4)
    row_from_sensor[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    row_from_sensor[:3, 3] = [0.4, -0.2, 1.1]
    r, t = row_from_sensor[:3, :3], row_from_sensor[:3, 3]
    write_ply(tmp_path / "sensor.ply", (pts_row - t) @ r)
    (tmp_path / "T.txt").write_text(
        "# row from sensor\n" + "\n".join(", ".join(map(str, line)) for line in row_from_sensor)
    )
    out = tmp_path / "found.csv"
    args = ["detect", str(tmp_path / "sensor.ply"), "--out", str(out), "--min-gap", "0.3"]
    assert main([*args, "--transform", str(tmp_path / "T.txt")]) == 0
    found = load_row(out)
    assert_matches(SHORT, found, rms=0.025)
    assert found.canopy_y == pytest.approx(0.86, abs=0.03)
    assert (tmp_path / "found.canopy.csv").exists()
    # without the transform the cloud is not a row seen from its path
    assert main(args) != 0 or len(load_row(out).segments) != len(SHORT.segments)
    # a folder where a file goes is one line, before the cloud is read
    (tmp_path / "figs").mkdir()
    assert main([*args, "--figure", str(tmp_path / "figs")]) == 2
