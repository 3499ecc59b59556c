"""The dose warnings: a configuration is built and derived silently; each command says each of
its configuration's warnings once, where its run starts (``vinespray.config.say_warnings``)."""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path

import pytest
import yaml

from vinespray.cli import main
from vinespray.config import RunConfig, config_from_mapping, load_config
from vinespray.errors import ConfigError
from vinespray.mission.block import load_block
from vinespray.mission.mission import config_warnings
from vinespray.reference.config import ReferenceConfig

DATA = Path(__file__).resolve().with_name("data")
SHORT_ROW = DATA / "short_row.yaml"
TINY = DATA / "block_tiny" / "block.yaml"
#: a pinned stroke spacing the default nozzle cannot lay the dose on at the strokes' top speed
WIDE = "reference: {spray_width: 0.4}\n"
NEEDLE = "lays the dose only up to"
#: runs cut short: a command's warnings are said before its runs, their length does not matter
SHORT = "sim: {max_duration: 0.5, plant: kinematic}\n"


def _said(caplog: pytest.LogCaptureFixture, needle: str = NEEDLE) -> list[str]:
    return [r.getMessage() for r in caplog.records if needle in r.getMessage()]


def test_building_and_deriving_a_configuration_logs_nothing(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.DEBUG)
    config = RunConfig(reference=ReferenceConfig(speed=0.3))
    for i in range(5):
        robot = dataclasses.replace(config.robot, canopy_y=config.robot.canopy_y + 0.01 * i)
        config = config.replace(robot=robot)
        config = config.replace(sim=dataclasses.replace(config.sim, plant="kinematic"))
    again = config_from_mapping(yaml.safe_load(WIDE))
    assert caplog.records == []
    messages = config.warnings()  # the warnings are still there, asked for
    assert len(messages) == 2 and "remove reference.speed" in messages[0]
    assert NEEDLE in messages[1] and NEEDLE in again.warnings()[0]
    assert RunConfig().warnings() == []


def test_a_bad_setting_errors_before_any_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # a pinned speed that misses the dose beside a cap the arm cannot reach: the error only
    path = tmp_path / "bad.yaml"
    path.write_text("reference: {speed: 0.3, max_speed: 5.0}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"reference\.max_speed = 5"):
        load_config(path)
    assert main(["config", "--check", str(path)]) == 2
    assert main(["validate", str(SHORT_ROW), "--config", str(path)]) == 2
    assert _said(caplog) == [] and _said(caplog, "remove reference.speed") == []


@pytest.mark.parametrize(
    "command",
    [
        ["config", "--check", "{cfg}"],
        ["config", "--resolved", "--config", "{cfg}"],
        ["validate", str(SHORT_ROW), "--config", "{cfg}"],
    ],
)
def test_a_check_says_each_warning_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, command: list[str]
) -> None:
    cfg = tmp_path / "wide.yaml"
    cfg.write_text(WIDE, encoding="utf-8")
    assert main([a.format(cfg=cfg) for a in command]) == 0
    assert len(_said(caplog)) == 1


def test_compare_says_each_warning_once(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    # compare derives five configurations from the file (plant, paper, constant speed, ...)
    cfg = tmp_path / "wide.yaml"
    cfg.write_text(WIDE + SHORT, encoding="utf-8")
    out = tmp_path / "cmp"
    assert main(["compare", str(SHORT_ROW), "--config", str(cfg), "--out", str(out), "-q"]) == 0
    assert len(_said(caplog)) == 1
    assert (out / "comparison.md").is_file()


def test_tune_says_each_warning_once(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    # every trial derives its settings from the file, and the study reads them back
    pytest.importorskip("optuna")
    cfg = tmp_path / "wide.yaml"
    cfg.write_text(WIDE + SHORT, encoding="utf-8")
    args = ["tune", str(SHORT_ROW), "--trials", "2", "--out", str(tmp_path / "t")]
    code = main([*args, "--config", str(cfg), "--workers", "1", "-q"])
    assert code == (0 if (tmp_path / "t" / "best.yaml").is_file() else 1)  # (the bar met?)
    assert len(_said(caplog)) == 1


def _block(tmp_path: Path, configs: dict[str, str], *, block_config: str | None = None) -> Path:
    """The tiny test block (rows a and b) in ``tmp_path``, row ``name`` with the configuration
    text ``configs[name]`` and the block with ``block_config``."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    block = yaml.safe_load(TINY.read_text(encoding="utf-8"))
    for row in block["rows"]:
        for side in ("left", "right"):
            if side in row:
                row[side] = str(TINY.parent / row[side])
        if row["name"] in configs:
            (tmp_path / f"{row['name']}.yaml").write_text(configs[row["name"]], encoding="utf-8")
            row["config"] = f"{row['name']}.yaml"
    if block_config is not None:
        (tmp_path / "block_config.yaml").write_text(block_config, encoding="utf-8")
        block["config"] = "block_config.yaml"
    path = tmp_path / "block.yaml"
    path.write_text(yaml.safe_dump(block), encoding="utf-8")
    return path


def test_a_mission_says_a_warning_once_naming_the_rows_it_is_for(tmp_path: Path) -> None:
    # row a's own file pins the width; b has the block's (silent) settings
    only_a = config_warnings(load_block(_block(tmp_path / "1", {"a": WIDE})))
    assert len(only_a) == 1 and only_a[0].startswith("row a: nozzle.flow_l_per_min")
    # both rows' own files: the same fix in two files, one line naming both
    both = load_block(_block(tmp_path / "2", {"a": WIDE, "b": WIDE}))
    assert [m.split(":")[0] for m in config_warnings(both)] == ["rows a, b"]
    # the block's file (or --config) is every row's: said as it is, once
    block = load_block(_block(tmp_path / "3", {}, block_config=WIDE))
    (msg,) = config_warnings(block)
    assert msg.startswith("nozzle.flow_l_per_min") and NEEDLE in msg
    assert config_warnings(block, config=RunConfig()) == []  # --config replaces every row's
    # the block's file for b and a's own file for a: two files to mend, two lines
    mixed = load_block(_block(tmp_path / "4", {"a": WIDE}, block_config=WIDE))
    heads = sorted(m.split(":")[0] for m in config_warnings(mixed))
    assert heads == ["nozzle.flow_l_per_min = 0.2", "row a"]


def test_the_mission_command_says_each_rows_warning_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # two rows, three passes, each configuration derived again for every pass's plant and seed
    block = _block(tmp_path / "b", {"a": WIDE + SHORT, "b": SHORT})
    code = main(["mission", str(block), "--out", str(tmp_path / "m"), "--workers", "1", "-q"])
    assert code == 1  # (the passes are cut short: they did not finish)
    (msg,) = _said(caplog)
    assert msg.startswith("row a: ")


def test_the_editor_says_each_warning_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    uvicorn = pytest.importorskip("uvicorn")
    monkeypatch.setattr(uvicorn.Server, "run", lambda self, sockets=None: None)  # no serving
    cfg = tmp_path / "wide.yaml"
    cfg.write_text(WIDE, encoding="utf-8")
    (tmp_path / "short_row.yaml").write_text(SHORT_ROW.read_text(encoding="utf-8"))
    cwd = Path.cwd()
    os.chdir(tmp_path)
    try:
        assert main(["edit", "short_row.yaml", "--config", str(cfg), "--no-browser"]) == 0
    finally:
        os.chdir(cwd)
    assert len(_said(caplog)) == 1
