"""Every PNG is written by :func:`vinespray.report.figures.save_figure` (atomically, cropped,
the figure closed): its ``dpi`` option, and the writers outside the report package (the
mission map, the tune figure, the detection figure) going through it."""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from vinespray.config import RunConfig
from vinespray.report import figures
from vinespray.row import Row, make_segment

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) [px] from the PNG's IHDR chunk."""
    data = path.read_bytes()[:24]
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def _figure(*, width_in: float = 4.0, height_in: float = 2.0) -> Any:
    fig, ax = figures.pyplot().subplots(figsize=(width_in, height_in))
    ax.plot([0, 1], [0, 1])
    fig.tight_layout()
    return fig


def test_save_figure_writes_at_the_dpi_it_is_given(tmp_path: Path) -> None:
    plt = figures.pyplot()
    sizes = {}
    for dpi in (50, 100):
        fig = _figure()
        path = figures.save_figure(fig, str(tmp_path / f"at_{dpi}.png"), dpi=dpi)
        assert path == tmp_path / f"at_{dpi}.png" and not plt.fignum_exists(fig.number)
        sizes[dpi] = png_size(path)
    assert figures.save_figure(_figure(), tmp_path / "default.png") == tmp_path / "default.png"
    assert png_size(tmp_path / "default.png") == pytest.approx(
        tuple(figures.DPI / 100 * s for s in sizes[100]), rel=0.03
    )
    for dpi, (width, height) in sizes.items():  # cropped: never larger than the 4 x 2 in figure
        assert 0.8 * 4 * dpi <= width <= 4 * dpi and 0.8 * 2 * dpi <= height <= 2 * dpi
    assert sizes[100] == pytest.approx((2 * sizes[50][0], 2 * sizes[50][1]), rel=0.03)


def test_a_failed_save_leaves_the_old_png(tmp_path: Path) -> None:
    path = tmp_path / "fig.png"
    figures.save_figure(_figure(), path)
    before = path.read_bytes()
    fig = _figure()

    def broken(fh: Any, **kw: Any) -> None:
        fh.write(PNG_SIGNATURE)
        raise RuntimeError("disk full")

    fig.savefig = broken
    with pytest.raises(RuntimeError, match="disk full"):
        figures.save_figure(fig, path)
    assert not figures.pyplot().fignum_exists(fig.number)  # closed all the same
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def _mission_map(path: Path) -> None:
    from vinespray.mission.block import load_block
    from vinespray.mission.plan import plan, route
    from vinespray.mission.report import write_map

    block = load_block(ROOT / "tests" / "data" / "block_tiny" / "block.yaml")
    passes = plan(block)
    doc = {
        "passes": [{"order": i, "coverage": 0.99 - 0.01 * i} for i in range(len(passes))],
        "totals": {"time_s": 200.0, "liquid_l": 0.08, "refills": 0},
        "complete": True,
        "failed": [],
    }
    write_map(block, passes, route(block, passes, []), doc, path)


def _tune_figure(path: Path) -> None:
    from vinespray.mission.tune import TrialResult, TuneResult, _write_figure

    rows = [[{"time_s": 37.3, "coverage": 0.995, "waste": 0.13}]]
    rows += [[{"time_s": 34.0 + i, "coverage": 0.985 + 0.01 * i, "waste": 0.09}] for i in range(2)]
    trials = [TrialResult(i, {}, r, RunConfig()) for i, r in enumerate(rows)]
    _write_figure(TuneResult(trials, ["short"], RunConfig()), path)


def _detection_figure(path: Path) -> None:
    from vinespray.perception import detect_row
    from vinespray.perception.figure import write_detection_figure
    from vinespray.perception.synthetic import synthetic_cloud

    row = Row(segments=(make_segment([0.3, 0.8, 1.3], [0.55, 0.5, 0.55], [1.1, 1.3, 1.1]),))
    points = synthetic_cloud(row)
    write_detection_figure(path, points, detect_row(points), truth=row)


@pytest.mark.parametrize(
    ("write", "dpi"),
    [(_mission_map, 120), (_tune_figure, 120), (_detection_figure, figures.DPI)],
    ids=["mission-map", "tune", "detection"],
)
def test_the_png_writers_save_through_save_figure(
    write: Callable[[Path], None], dpi: float, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[Path, float]] = []
    save = figures.save_figure

    def recording(fig: Any, path: Any, **kw: Any) -> Path:
        calls.append((Path(path), kw.get("dpi", figures.DPI)))
        return save(fig, path, **kw)

    monkeypatch.setattr(figures, "save_figure", recording)
    path = tmp_path / "out" / "fig.png"
    write(path)
    assert calls == [(path, dpi)]
    width, height = png_size(path)
    assert width > 400 and height > 300
    assert figures.pyplot().get_fignums() == []  # closed
    assert [p.name for p in path.parent.iterdir()] == ["fig.png"]  # no temporary file left
