"""`vinespray run DETECTED --truth TRUE`: the spray measured on the true canopy."""

from __future__ import annotations

import json
from pathlib import Path

from vinespray.cli import main
from vinespray.row.io import load_row, save_row
from vinespray.row.model import Row, make_segment

SHORT_ROW = Path(__file__).resolve().with_name("data") / "short_row.yaml"


def test_spray_is_measured_on_the_truth(tmp_path: Path) -> None:
    sprayed = load_row(SHORT_ROW)
    # the truth: the same vines, the second one 0.3 m longer than the row that was sprayed
    last = sprayed.segments[-1]
    longer = make_segment([*last.x[:-1], last.x[-1] + 0.3], last.lower, last.upper)
    truth = tmp_path / "truth.yaml"
    save_row(Row((*sprayed.segments[:-1], longer), name="truth"), truth)
    base = ["run", str(SHORT_ROW), "--plant", "kinematic", "--no-paper", "-q"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    assert main([*base, "--out", str(tmp_path / "b"), "--truth", str(truth)]) == 0
    a = json.loads((tmp_path / "a" / "metrics.json").read_text(encoding="utf-8"))
    b = json.loads((tmp_path / "b" / "metrics.json").read_text(encoding="utf-8"))
    assert b["canopy"] == {"sprayed": str(SHORT_ROW), "truth": str(truth)}
    assert a["canopy"]["truth"] is None
    # the tracking is the same run's; the 0.3 m the sprayer never saw are missed
    assert b["tracking_mm"] == a["tracking_mm"]
    assert b["spray"]["coverage"] < a["spray"]["coverage"] - 0.05
