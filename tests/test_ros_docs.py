"""The ``vinespray-ros launch`` commands that README.md and docs/ros.md show: each one that runs
the bundled simulated robot passes the launch's argument check and ends by itself (the text
says the launch ends when the controller finishes: only ``exit_when_done:=true`` does that)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vinespray.ros import cli

ROOT = Path(__file__).resolve().parents[1]
DOCS = (ROOT / "README.md", ROOT / "docs" / "ros.md")


def _sim_launch_commands(path: Path) -> list[list[str]]:
    """The arguments after ``vinespray-ros launch sim.launch`` of each shell line in the
    file's ``sh`` blocks whose row exists in the repository (runnable as shown; not the
    examples of a bad row), continuation lines joined."""
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", path.read_text(encoding="utf-8"), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = line.split("#")[0].split(";")[0].split()
            command = bool(words) and words[0].endswith("vinespray-ros")
            if command and words[1:3] == ["launch", "sim.launch"]:
                rows = [w.partition(":=")[2] for w in words if w.startswith("row:=")]
                if rows and (ROOT / rows[0]).is_file():
                    commands.append(words[3:])
    return commands


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_the_shown_sim_launch_commands_end_with_the_row(
    path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)  # the commands' relative paths are the repository's
    commands = _sim_launch_commands(path)
    assert commands, f"{path.name} shows no runnable sim.launch command"
    for args in commands:
        file, values = cli._parse_launch(["sim.launch", *args])
        cli.check_launch_inputs(values)
        assert cli._launch_bool(values.get("exit_when_done")) is True, (path.name, args)
    # without the argument the controller holds after the row, as the text says
    defaults = {a.name: a.default for a in file.args}
    assert cli._launch_bool(defaults["exit_when_done"]) is False
