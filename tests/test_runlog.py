"""The run log: the same record for a simulated run and a robot's, written, read back and
turned into the same report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vinespray.cli import main
from vinespray.config import RunConfig
from vinespray.controller import Status
from vinespray.evaluation import evaluate
from vinespray.row.model import Row
from vinespray.runlog import (
    COLUMNS,
    DERIVED_COLUMNS,
    DERIVED_TRUE_COLUMNS,
    TRUE_COLUMNS,
    LogError,
    RunLog,
    read_log,
    write_log,
)
from vinespray.sim.loop import simulate
from vinespray.sim_settings import SimConfig


@pytest.fixture(scope="module")
def run(short_row: Row) -> RunLog:
    return simulate(RunConfig(sim=SimConfig(plant="kinematic")), short_row)


def test_a_simulated_log_has_measured_and_true_columns(run: RunLog) -> None:
    layout = {**COLUMNS, **TRUE_COLUMNS, **DERIVED_COLUMNS, **DERIVED_TRUE_COLUMNS}
    assert set(run.columns) == set(layout)
    n = run.columns["t"].size
    for name, width in layout.items():
        assert run.columns[name].shape == ((n,) if width == 1 else (n, width)), name
    assert run.has_truth and run.best("q") is run.columns["q_true"]
    # exact sensors: what the controller measured is what happened, one step late at most
    used = np.isfinite(run.columns["q_meas"]).all(axis=1)
    np.testing.assert_allclose(run.columns["q_meas"][used], run.columns["q_true"][used])
    assert run.statuses[-1] is Status.FINISHED and run.events[-1].status is Status.FINISHED


def test_a_log_without_truth_uses_the_measurements(run: RunLog) -> None:
    measured = {k: v for k, v in run.columns.items() if not k.endswith("_true")}
    log = RunLog(run.config, run.row, run.reference, measured, run.events, source="ros")
    assert not log.has_truth and log.best("p_spray") is measured["p_spray_meas"]
    m_true, _ = evaluate(run)
    m_meas, _ = evaluate(log)
    # exact sensors: the spray evaluated from the measurements equals the truth's
    assert m_meas["spray"]["coverage"] == pytest.approx(m_true["spray"]["coverage"], abs=2e-3)
    assert m_meas["tracking_mm"] == m_true["tracking_mm"]


def test_write_then_read_gives_the_same_log(run: RunLog, tmp_path: Path) -> None:
    write_log(run, tmp_path)
    back = read_log(tmp_path)
    assert back.config == run.config and back.row == run.row and back.events == run.events
    assert back.finished and back.source == "simulation"
    for name, values in run.columns.items():
        np.testing.assert_allclose(back.columns[name], values, rtol=1e-8, atol=1e-12, err_msg=name)


def test_report_of_a_run_folder_reproduces_its_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row = Path(__file__).resolve().with_name("data") / "short_row.yaml"
    first, second = tmp_path / "run", tmp_path / "again"
    assert main(["run", str(row), "--plant", "kinematic", "--out", str(first), "--no-paper",
                 "-q"]) == 0  # fmt: skip
    assert main(["report", str(first), "--out", str(second), "-q"]) == 0
    a = json.loads((first / "metrics.json").read_text(encoding="utf-8"))
    b = json.loads((second / "metrics.json").read_text(encoding="utf-8"))
    for key in ("spray", "tracking_mm", "base_speed_mps", "limits", "safety", "duration_s"):
        # (the CSV keeps 9 digits: positions to 1e-9 m, so errors agree to 1e-5 mm)
        assert _flat(b[key]) == pytest.approx(_flat(a[key]), rel=1e-6, abs=1e-5), key
    assert (second / "report.md").exists() and (second / "dose.png").exists()


def _flat(value: object, path: str = "") -> dict[str, float]:
    if isinstance(value, dict):
        return {k: v for key, sub in value.items() for k, v in _flat(sub, f"{path}.{key}").items()}
    return {path: float(value)}  # type: ignore[arg-type]


def test_a_folder_that_is_not_a_log_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="absent: no such folder"):
        read_log(tmp_path / "absent")
    (tmp_path / "a_file").write_text("x", encoding="utf-8")
    with pytest.raises(LogError, match="a_file: is a file, not a run's log folder"):
        read_log(tmp_path / "a_file")
    (tmp_path / "a_file").unlink()
    with pytest.raises(LogError, match="not a vinespray run log"):
        read_log(tmp_path)
    (tmp_path / "log.json").write_text("{", encoding="utf-8")
    for name in ("config.yaml", "row.yaml", "trajectory.csv"):
        (tmp_path / name).write_text("", encoding="utf-8")
    with pytest.raises(LogError, match=r"log\.json: not a vinespray run log"):
        read_log(tmp_path)
