"""Output folders: a command replaces only its own kind of output, never another command's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vinespray.errors import VinesprayError
from vinespray.io_util import MANIFEST, atomic_directory, check_replaceable, output_kind


def _write(out: Path, kind: str, files: dict[str, str]) -> None:
    with atomic_directory(out, kind=kind) as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8")


def test_same_kind_replaces_its_own_files_and_keeps_the_users(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _write(out, "run", {"metrics.json": "{}", "old.png": "x"})
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    _write(out, "run", {"metrics.json": '{"new": 1}'})
    assert json.loads((out / MANIFEST).read_text()) == {"kind": "run", "files": ["metrics.json"]}
    assert not (out / "old.png").exists()  # the previous run's, not written again
    assert (out / "notes.txt").read_text() == "mine"
    assert output_kind(out) == "run"


@pytest.mark.parametrize(
    ("first", "marker", "second"),
    [
        ("scan", "scan.json", "run"),
        ("compare", "comparison.json", "run"),
        ("run", "metrics.json", "scan"),
    ],
)
def test_another_commands_output_is_refused_and_left_whole(
    tmp_path: Path, first: str, marker: str, second: str
) -> None:
    out = tmp_path / "out"
    _write(out, first, {marker: "{}", "cloud.ply": "data"})
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(VinesprayError) as info:
        check_replaceable(out, kind=second)
    assert f"holds the output of 'vinespray {first}'" in str(info.value)
    with pytest.raises(VinesprayError):
        _write(out, second, {"metrics.json": "{}"})
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left


def test_a_folder_without_manifest_is_known_by_its_marker(tmp_path: Path) -> None:
    # an older vinespray's output, or a mission's (which writes no manifest)
    out = tmp_path / "mission"
    out.mkdir()
    (out / "mission.json").write_text("{}", encoding="utf-8")
    (out / "report.md").write_text("the mission's", encoding="utf-8")
    assert output_kind(out) == "mission"
    with pytest.raises(VinesprayError, match="'vinespray mission'"):
        check_replaceable(out, kind="run")
    assert (out / "report.md").read_text() == "the mission's"
    empty = tmp_path / "empty"
    empty.mkdir()
    check_replaceable(empty, kind="run")  # an empty folder is anyone's
    check_replaceable(tmp_path / "absent", kind="run")
