"""The paper's Figure 5 / Table 1: what the weight sets do to the base and arm motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vinespray.experiments.figure5 import figure5_cases, figure5_reference
from vinespray.io_util import MANIFEST
from vinespray.report.figure5 import PNG_NAME, TABLE_NAME, write_figure5


@pytest.fixture(scope="module")
def cases():
    return figure5_cases()


def test_weights_are_table1(cases) -> None:
    got = {k: (c.config.w_track, c.config.w_accel, c.config.w_arm_offset) for k, c in cases.items()}
    assert got == {
        "a": (800.0, (800.0, 4.0, 4.0), 0.5),
        "b": (800.0, (80.0, 8.0, 8.0), 1.0),
        "c": (800.0, (8.0, 16.0, 16.0), 2.0),
    }


def test_from_a_to_c_arm_moves_less_and_base_accelerates_more(cases) -> None:
    a, b, c = cases["a"], cases["b"], cases["c"]
    assert a.peak_arm_offset > b.peak_arm_offset > c.peak_arm_offset
    assert a.peak_base_accel < b.peak_base_accel < c.peak_base_accel
    # the extremes of the paper: (a) the base hardly moves, (c) the arm hardly moves
    assert np.ptp(a.p_bx) < 0.05 * np.ptp(a.p_sx)
    assert c.peak_arm_offset < 0.05 * np.ptp(c.p_sx)


def test_every_case_starts_at_rest_and_follows_the_reference(cases) -> None:
    ref = figure5_reference()
    for case in cases.values():
        np.testing.assert_allclose(case.p_sx, case.p_bx + case.p_ax, atol=1e-12)
        assert case.p_ax[0] == 0.0 and case.p_bx[0] == ref.position(0.0)[0]
        assert case.t[-1] >= ref.duration  # the horizon covers the whole pattern
        # tracks the pattern (strokes 0.25 m apart) to a few centimetres
        assert case.rms_error_x < 0.05
        assert abs(case.p_sx[-1] - ref.vertices[-1, 0]) < 0.05


def test_write_figure5(tmp_path: Path, cases) -> None:
    paths = write_figure5(tmp_path / "out", cases=cases)
    assert [p.name for p in paths] == [PNG_NAME, TABLE_NAME]
    png = paths[0].read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 20_000
    table = paths[1].read_text()
    assert "| w_aBx | 800 | 80 | 8 |" in table
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == sorted([PNG_NAME, TABLE_NAME, MANIFEST])  # (its own output folder)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    again = write_figure5(tmp_path / "out", cases=cases)  # an earlier figure5 is replaced
    assert again == paths and again[1].read_text() == table
