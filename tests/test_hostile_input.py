"""A hostile new user's inputs at the boundaries: every one gets one line naming the field and
the value, exit 2, no traceback; nothing half-written, nothing the user did not ask to replace
removed, no failed run reported as a success. (Each test is a finding of that trial.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from vinespray.cli import main

DATA = Path(__file__).resolve().with_name("data")


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``vinespray ARGS`` in this process: exit code, stdout, stderr."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_error(err: str) -> str:
    """The single ``vinespray: error:`` line of ``err`` (asserting there is nothing else)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vinespray: error: "), err
    return lines[0]


# ----------------------------------------------------------------------------------- rows


@pytest.mark.parametrize("x_end", ["1e300", "1000000"])
def test_a_row_far_longer_than_a_row_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], x_end: str
) -> None:
    """x = 1e300 passed validation and crashed `run` (numpy: maximum allowed size exceeded);
    x = 1e6 (a 1000 km row) passed and simulated for ever."""
    path = tmp_path / "far.yaml"
    path.write_text(f"segments:\n  - x: [0, {x_end}]\n    lower: [0.5, 0.5]\n    upper: [1, 1]\n")
    code, _, err = run_cli(["validate", path], capsys)
    line = one_error(err)
    assert code == 2
    assert f"segments[0].x[1] = {float(x_end)}: must be <= 10000 m" in line
    csv = tmp_path / "far.csv"
    csv.write_text(f"segment,x,lower,upper\n0,0,0.5,1\n0,{x_end},0.5,1\n")
    code, _, err = run_cli(["validate", csv], capsys)
    assert code == 2 and "line 3: segments[0].x[1]" in one_error(err)


# -------------------------------------------------------------------------- where outputs go


def _fake_output(folder: Path, marker: str) -> Path:
    """A folder that holds another command's output (its marker file) and a file of the user."""
    folder.mkdir()
    (folder / marker).write_text("{}")
    (folder / "mine.txt").write_text("the user's")
    return folder


@pytest.mark.parametrize(
    "command",
    [
        ["run", DATA / "short_row.yaml", "--plant", "kinematic", "--no-paper", "-q"],
        ["report", DATA / "short_row.yaml", "-q"],  # (--out is checked before the log)
        ["scan", DATA / "short_row.yaml", "-q"],
        ["detect", DATA / "short_row.yaml"],  # (a row is no cloud: --out is checked first)
        ["mission", DATA / "block_tiny" / "block.yaml", "--workers", "1", "-q"],
        ["tune", DATA / "short_row.yaml", "--trials", "1", "--workers", "1", "-q"],
        ["figure5"],
    ],
    ids=lambda c: str(c[0]),
)
def test_an_output_that_cannot_be_written_is_one_line_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[object]
) -> None:
    """--out under a file (or in /proc, or without permission) was an internal error:
    FileExistsError, NotADirectoryError, FileNotFoundError '/proc/.x.p6vu2633.tmp' (for a run
    after the whole simulation; for detect after the row file was already written)."""
    (tmp_path / "afile").write_text("x")
    name = "row.yaml" if command[0] == "detect" else "out"
    code, _, err = run_cli([*command, "--out", tmp_path / "afile" / name], capsys)
    line = one_error(err)
    assert code == 2
    assert "cannot write" in line and "afile" in line


def test_detect_writes_nothing_when_its_figure_cannot_be_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "afile").write_text("x")
    out = tmp_path / "row.yaml"
    args = ["detect", DATA / "short_row.yaml", "--out", out]
    code, _, err = run_cli([*args, "--figure", tmp_path / "afile" / "f.png"], capsys)
    assert code == 2 and "cannot write" in one_error(err)
    assert not out.exists()
    code, _, err = run_cli([*args, "--figure", tmp_path / "side.jpg"], capsys)
    assert code == 2 and "--figure" in one_error(err) and ".png" in err  # (PNG bytes in a .jpg)


def test_tune_refuses_another_commands_output_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """tune --out RUN_FOLDER wrote study.db, tune.md, trials.csv, ... among a run's files."""
    run_dir = _fake_output(tmp_path / "run", "metrics.json")
    args = ["tune", DATA / "short_row.yaml", "--trials", "1", "--workers", "1", "-q"]
    code, _, err = run_cli([*args, "--out", run_dir], capsys)
    assert code == 2 and "holds the output of 'vinespray run'" in one_error(err)
    assert sorted(p.name for p in run_dir.iterdir()) == ["metrics.json", "mine.txt"]
    # and a study's folder is one that run, scan, ... refuse in turn
    study = _fake_output(tmp_path / "study", "study.db")
    code, _, err = run_cli(["report", DATA, "--out", study, "-q"], capsys)
    assert code == 2 and "holds the output of 'vinespray tune'" in one_error(err)
