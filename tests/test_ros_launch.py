"""``vinespray-ros launch`` up to roslaunch, without ROS: the launch file read once, its
arguments checked, and the launch ended by the controller node's exit (roslaunch's Python API
stood in for by a fake that reports the controller's exit at once)."""

from __future__ import annotations

import os
import subprocess
import sys
import types
from pathlib import Path
from typing import Any, ClassVar
from xml.etree import ElementTree

import pytest

from vinespray.ros import cli

ROOT = Path(__file__).resolve().parents[1]
SHORT_ROW = ROOT / "tests" / "data" / "short_row.yaml"


class _FakeParent:
    """roslaunch.parent.ROSLaunchParent: on start, the controller node exits with ``code``."""

    started: ClassVar[list[tuple[str, list[str]]]] = []
    code: ClassVar[int] = 0
    robot_code: ClassVar[int | None] = None  # sim.launch's robot node fails with this first
    after_robot: ClassVar[bool] = False  # and then the controller ends (with ``code``)

    def __init__(self, uuid: str, files: list[tuple[str, list[str]]], **kw: Any) -> None:
        self.files, self.listeners = files, kw["process_listeners"]
        self.runner = types.SimpleNamespace(pm=types.SimpleNamespace(is_shutdown=False))

    def start(self) -> None:
        _FakeParent.started.extend(self.files)
        node = "controller" if "sim.launch" in self.files[0][0] else "spray_controller"
        for listener in self.listeners:
            listener.process_died("sim_robot-1", 0)  # not a controller: the launch goes on
            if _FakeParent.robot_code is not None:
                listener.process_died("robot-1", _FakeParent.robot_code)
                if _FakeParent.robot_code != 0 and not _FakeParent.after_robot:
                    continue  # the controller would wait for its state for ever
            listener.process_died(f"{node}-2", _FakeParent.code)

    def spin_once(self) -> None:
        pass

    def shutdown(self) -> None:
        pass


@pytest.fixture
def fake_roslaunch(monkeypatch: pytest.MonkeyPatch) -> type[_FakeParent]:
    """roslaunch's Python API replaced by :class:`_FakeParent`; the environment restored."""
    modules = {n: types.ModuleType(n) for n in ("core", "parent", "pmon", "rlutil")}
    package = types.ModuleType("roslaunch")
    package.configure_logging = lambda uuid: None  # type: ignore[attr-defined]
    modules["core"].RLException = RuntimeError  # type: ignore[attr-defined]
    modules["parent"].ROSLaunchParent = _FakeParent  # type: ignore[attr-defined]
    modules["pmon"].ProcessListener = object  # type: ignore[attr-defined]
    modules["rlutil"].get_or_generate_uuid = lambda *a: "uuid"  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "roslaunch", package)
    for name, module in modules.items():
        setattr(package, name, module)
        monkeypatch.setitem(sys.modules, f"roslaunch.{name}", module)
    monkeypatch.setattr(cli.shutil, "which", lambda name: f"/usr/bin/{name}")
    for var in ("ROS_PACKAGE_PATH", "VINESPRAY_PYTHON"):
        monkeypatch.setenv(var, "")
    _FakeParent.started, _FakeParent.code, _FakeParent.robot_code = [], 0, None
    _FakeParent.after_robot = False
    return _FakeParent


def _roslaunch_recorded(monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """roslaunch replaced by a recorder of its arguments (it would start ROS): the list it
    appends each launch's ``name:=value`` arguments to."""
    started: list[list[str]] = []
    monkeypatch.setattr(cli, "_run_roslaunch", lambda file, argv: started.append(argv) or 0)
    monkeypatch.setattr(cli.shutil, "which", lambda name: f"/usr/bin/{name}")
    return started


def _launch_command(tmp_path: Path, args: list[str]) -> subprocess.CompletedProcess[str]:
    """``vinespray-ros launch ARGS`` as a process, with no roslaunch on its PATH, so that a
    launch that passes the argument check by mistake fails at once instead of starting ROS."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "ROS_HOME": str(tmp_path)}
    return subprocess.run(
        [sys.executable, "-m", "vinespray.ros.cli", "launch", *args],
        env=env | {"PATH": str(Path(sys.executable).parent)},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_the_bundled_launch_files_name_their_controller_nodes() -> None:
    assert cli.read_launch(cli.LAUNCH_DIR / "sim.launch").controllers == ("controller",)
    paper = cli.read_launch(cli.LAUNCH_DIR / "paper_robot.launch")
    assert paper.controllers == ("spray_controller",)
    assert {"row", "sim", "lockstep"} <= {a.name for a in paper.args}


def test_a_launch_reads_its_file_once_and_ends_with_the_controller(
    fake_roslaunch: type[_FakeParent], monkeypatch: pytest.MonkeyPatch
) -> None:
    parsed: list[str] = []
    parse = ElementTree.parse

    def counting_parse(source: Any, *args: Any) -> Any:
        parsed.append(str(source))
        return parse(source, *args)

    monkeypatch.setattr(cli.ElementTree, "parse", counting_parse)
    fake_roslaunch.code = 3
    code = cli.launch(["paper_robot.launch", f"row:={SHORT_ROW}", "sim:=true"])
    assert code == 3  # the controller's exit code, not the other node's 0
    assert parsed == [str(cli.LAUNCH_DIR / "paper_robot.launch")]
    assert fake_roslaunch.started == [
        (str(cli.LAUNCH_DIR / "paper_robot.launch"), [f"row:={SHORT_ROW}", "sim:=true"])
    ]


def _refused(capsys: pytest.CaptureFixture[str], fake: type[_FakeParent], args: list[str]) -> str:
    """The one line ``vinespray-ros launch FILE row:=(none) ARGS...`` fails with (exit 2),
    before anything starts and before the row is read."""
    code = cli.main(["launch", args[0], "row:=/no/such/row.yaml", *args[1:]])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1, lines
    assert fake.started == []
    return lines[0]


@pytest.mark.parametrize(
    ("given", "sim"),
    [
        (["lockstep:=true"], "sim:=false (the default)"),
        (["lockstep:=true", "sim:=false"], "sim:=false in"),
        (["lockstep:=1", "sim:=0"], "sim:=0 in"),
        (["sim:=False", "lockstep:=TRUE"], "sim:=False in"),
    ],
)
def test_lockstep_on_hardware_is_a_one_line_error(
    fake_roslaunch: type[_FakeParent],
    capsys: pytest.CaptureFixture[str],
    given: list[str],
    sim: str,
) -> None:
    """Each control step would wait ~lockstep_timeout for a simulator that is not there: the
    launch refuses before anything starts (and before the row is even read)."""
    line = _refused(capsys, fake_roslaunch, ["paper_robot.launch", *given])
    lockstep = next(a for a in given if a.startswith("lockstep"))
    assert line.startswith(f"vinespray-ros: error: {lockstep} with {sim}"), line
    assert "paper_robot.launch" in line and "sim:=true" in line


@pytest.mark.parametrize(
    ("launch_file", "given"),
    [
        ("paper_robot.launch", ["lockstep:=true", "sim:=true"]),
        ("paper_robot.launch", ["lockstep:=false"]),
        ("paper_robot.launch", ["sim:=true"]),
        ("sim.launch", ["lockstep:=true"]),  # always the simulated robot: no sim argument
    ],
)
def test_lockstep_with_the_simulated_robot_launches(
    fake_roslaunch: type[_FakeParent], launch_file: str, given: list[str]
) -> None:
    assert cli.launch([launch_file, f"row:={SHORT_ROW}", *given]) == 0
    assert [argv for _, argv in fake_roslaunch.started] == [[f"row:={SHORT_ROW}", *given]]


def test_lockstep_on_hardware_exits_non_zero_from_the_command_line(tmp_path: Path) -> None:
    """The real command."""
    args = ["paper_robot.launch", f"row:={SHORT_ROW}", "lockstep:=true", "sim:=false"]
    done = _launch_command(tmp_path, args)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.splitlines() == [
        "vinespray-ros: error: lockstep:=true with sim:=false in paper_robot.launch: on hardware"
        " each control step would wait ~lockstep_timeout for a simulated robot that is not there"
        " (give sim:=true, or lockstep:=false)"
    ]


@pytest.mark.parametrize(
    ("given", "lockstep"),
    [
        (["real_time_factor:=0"], "lockstep:=false (the default)"),
        (["real_time_factor:=0.0", "lockstep:=false"], "lockstep:=false in"),
        (["lockstep:=0", "real_time_factor:=0"], "lockstep:=0 in"),
        (["real_time_factor:=0", "lockstep:=maybe"], "lockstep:=maybe in"),
    ],
)
def test_fastest_without_lockstep_is_a_one_line_error(
    fake_roslaunch: type[_FakeParent],
    capsys: pytest.CaptureFixture[str],
    given: list[str],
    lockstep: str,
) -> None:
    """As fast as it can, the simulated robot's clock runs ahead of a controller that cannot
    keep up, which then stops on feedback stamped in the future and never finishes: the launch
    refuses before anything starts (and before the row is read), naming what to give."""
    line = _refused(capsys, fake_roslaunch, ["sim.launch", *given])
    factor = next(a for a in given if a.startswith("real_time_factor"))
    assert line.startswith(f"vinespray-ros: error: {factor} with {lockstep}"), line
    assert "sim.launch" in line and "give lockstep:=true" in line, line


@pytest.mark.parametrize(
    "given",
    [
        ["real_time_factor:=0", "lockstep:=true"],
        ["real_time_factor:=0", "lockstep:=1"],
        ["real_time_factor:=2.5"],
        ["real_time_factor:=1", "lockstep:=false"],
    ],
)
def test_fastest_with_lockstep_and_other_factors_launch(
    fake_roslaunch: type[_FakeParent], given: list[str]
) -> None:
    assert cli.launch(["sim.launch", f"row:={SHORT_ROW}", *given]) == 0
    assert [argv for _, argv in fake_roslaunch.started] == [[f"row:={SHORT_ROW}", *given]]


def test_the_launch_help_says_fastest_needs_lockstep(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["launch", "sim.launch", "--help"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "real_time_factor:=" in x)
    assert "0: fastest, only with lockstep:=true" in line, line


def test_fastest_without_lockstep_exits_non_zero_from_the_command_line(tmp_path: Path) -> None:
    """The real command."""
    done = _launch_command(tmp_path, ["sim.launch", f"row:={SHORT_ROW}", "real_time_factor:=0"])
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.splitlines() == [
        "vinespray-ros: error: real_time_factor:=0 with lockstep:=false (the default) in"
        " sim.launch: the simulated robot would run ahead of the controller's clock and the"
        " controller stop safely on feedback stamped in the future (give lockstep:=true with"
        " real_time_factor:=0, or a real_time_factor above 0 such as 1)"
    ]


def test_the_robot_node_started_by_hand_refuses_fastest_without_lockstep() -> None:
    from vinespray.errors import ConfigError
    from vinespray.ros.settings import SimNodeSettings, from_params

    with pytest.raises(ConfigError) as error:
        from_params(SimNodeSettings, {"row": "r.yaml", "real_time_factor": 0.0})
    assert str(error.value) == (
        "parameter ~real_time_factor = 0.0 with ~lockstep = False: the simulated robot would run"
        " ahead of the controller's clock and the controller stop safely on feedback stamped in"
        " the future (give ~lockstep: true with ~real_time_factor: 0, or a ~real_time_factor"
        " above 0 such as 1)"
    )
    params = {"row": "r.yaml", "real_time_factor": 0.0, "lockstep": True}
    fast = from_params(SimNodeSettings, params)
    assert fast.real_time_factor == 0.0


ROBOT_LAUNCH = """<launch>
  <arg name="row"/>
  <arg name="speed" default="1" doc="sim seconds per wall second"/>
  <arg name="step_by_step" default="false"/>
  <arg name="second" default="false"/>
  <node pkg="vinespray_ros" type="vinespray_node" name="robot" args="sim">
    <param name="row" value="$(arg row)"/>
    <param name="real_time_factor" value="$(arg speed)"/>
    <param name="lockstep" value="$(arg step_by_step)"/>
  </node>
  <node pkg="vinespray_ros" type="vinespray_node" name="spray_controller" args="controller">
    <param name="row" value="$(arg row)"/>
  </node>
  <node if="$(arg second)" pkg="vinespray_ros" type="vinespray_node" name="fast" args="sim">
    <param name="row" value="$(arg row)"/>
    <param name="real_time_factor" value="0"/>
  </node>
</launch>
"""


@pytest.mark.parametrize(
    ("given", "line"),
    [
        (
            ["speed:=0"],
            "speed:=0 with step_by_step:=false (the default) in robots.launch: the simulated robot"
            " would run ahead of the controller's clock and the controller stop safely on feedback"
            " stamped in the future (give step_by_step:=true with speed:=0, or a speed above 0"
            " such as 1)",
        ),
        (
            ["second:=true"],
            "fast's ~real_time_factor = 0 with fast's ~lockstep = False (the node's default) in"
            " robots.launch: the simulated robot would run ahead of the controller's clock and the"
            " controller stop safely on feedback stamped in the future (give fast's ~lockstep: true"
            " with fast's ~real_time_factor: 0, or a ~real_time_factor above 0 such as 1)",
        ),
        (["speed:=0", "step_by_step:=true"], None),
        (["second:=false"], None),  # the node that would be too fast is not started
        (
            ["speed:=fast"],  # not a number: the robot node's own settings say so, before it starts
            "robots.launch: the robot node's parameter ~real_time_factor = 'fast': expected a"
            " number (set by speed:=fast)",
        ),
    ],
)
def test_the_launch_checks_the_robot_nodes_own_rule_on_what_the_file_gives_them(
    fake_roslaunch: type[_FakeParent],
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    given: list[str],
    line: str | None,
) -> None:
    """The rule is the robot node's (``vinespray.ros.settings``), applied to the parameters
    the launch file sets from its arguments, whatever their names: not a second copy of it
    that knows sim.launch."""
    path = tmp_path / "robots.launch"
    path.write_text(ROBOT_LAUNCH)
    code = cli.main(["launch", str(path), f"row:={SHORT_ROW}", *given])
    errors = capsys.readouterr().err.splitlines()
    if line is None:
        assert code == 0 and len(fake_roslaunch.started) == 1, errors
    else:
        assert code == 2 and errors == [f"vinespray-ros: error: {line}"]
        assert fake_roslaunch.started == []


@pytest.mark.parametrize(
    ("given", "line"),
    [
        (
            ["plant:=wheels"],
            "sim.launch: the robot node's parameter ~plant = 'wheels': expected one of '',"
            " 'kinematic', 'physics' (set by plant:=wheels)",
        ),
        (
            ["real_time_factor:=fast"],
            "sim.launch: the robot node's parameter ~real_time_factor = 'fast': expected a number"
            " (set by real_time_factor:=fast)",
        ),
        (
            ["exit_when_done:=maybe"],
            "sim.launch: the controller node's parameter ~exit_when_done = 'maybe': expected true"
            " or false (set by exit_when_done:=maybe)",
        ),
    ],
)
def test_a_bad_node_setting_is_refused_before_anything_starts(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    given: list[str],
    line: str,
) -> None:
    """Each node's settings are built from what the launch file gives it (typed as roslaunch
    types them): a robot node that died of a bad one would leave the controller waiting for its
    first state for ever, the launch hanging."""
    pytest.importorskip("roslaunch.loader", reason="ROS 1's roslaunch types the parameters")

    def started(*args: object) -> int:
        raise AssertionError("roslaunch started")

    monkeypatch.setattr(cli, "_run_roslaunch", started)
    monkeypatch.setattr(cli.shutil, "which", lambda name: f"/usr/bin/{name}")
    code = cli.main(["launch", "sim.launch", f"row:={SHORT_ROW}", *given])
    assert code == 2
    assert capsys.readouterr().err.splitlines() == [f"vinespray-ros: error: {line}"]


def test_good_node_settings_reach_roslaunch(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("roslaunch.loader", reason="ROS 1's roslaunch types the parameters")
    started = _roslaunch_recorded(monkeypatch)
    given = ["plant:=physics", "real_time_factor:=2", "exit_when_done:=true", "bag:=false"]
    assert cli.main(["launch", "sim.launch", f"row:={SHORT_ROW}", *given]) == 0
    assert started == [[f"row:={SHORT_ROW}", *given]]


def test_a_simulated_robot_that_dies_ends_the_launch(
    fake_roslaunch: type[_FakeParent],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A controller that never had the robot's state would wait for it for ever: the launch
    gives it ``ROBOT_GRACE_S`` to end by itself (with exit_when_done it stops and exits 3),
    then ends with exit 1 and a line naming the robot node and its code."""
    monkeypatch.setattr(cli, "ROBOT_GRACE_S", 0.3)
    fake_roslaunch.robot_code = 1
    assert cli.launch(["sim.launch", f"row:={SHORT_ROW}"]) == cli.EXIT_ROBOT_DIED == 1
    assert capsys.readouterr().err.splitlines() == [
        "vinespray-ros: the simulated robot (robot) died with code 1 and the controller did not"
        " end within 0.3 s (the robot's output above says why); the launch is shut down"
    ]
    fake_roslaunch.after_robot, fake_roslaunch.code = True, 3  # the controller's own stop
    assert cli.launch(["sim.launch", f"row:={SHORT_ROW}"]) == 3
    fake_roslaunch.robot_code, fake_roslaunch.code = 0, 0  # a robot that ends cleanly: goes on
    assert cli.launch(["sim.launch", f"row:={SHORT_ROW}"]) == 0


@pytest.mark.parametrize(
    "text", ["1", "0", "1.0", "-2", "1e3", "1_000", "1.5e-3", "true", "False", "TRUE", " true",
             "yes", "", "wheels", "nan", "0x10", "07", "inf", "1.", ".5"],
)  # fmt: skip
def test_launch_values_are_typed_as_roslaunch_types_them(text: str) -> None:
    loader = pytest.importorskip("roslaunch.loader", reason="compared with ROS 1's roslaunch")
    want = loader.convert_value(text, "auto")
    got = cli.launch_value(text)
    assert type(got) is type(want) and (got == want or (got != got and want != want)), (got, want)


TYPED_LAUNCH = """<launch>
  <arg name="row"/>
  <arg name="offset" default="0.0"/>
  <arg name="speed" default="1"/>
  <node pkg="vinespray_ros" type="vinespray_node" name="robot" args="sim">
    <param name="row" value="$(arg row)"/>
    <param name="real_time_factor" type="double" value="$(arg speed)"/>
  </node>
  <node pkg="vinespray_ros" type="vinespray_node" name="spray_controller" args="controller">
    <param name="row" type="str" value="$(arg row)"/>
    <param name="odom_offset" type="double" value="$(arg offset)"/>
  </node>
</launch>
"""


@pytest.mark.parametrize(
    "given",
    [
        ["offset:=1e3"],  # type="double": roslaunch gives 1000.0, which the node takes
        ["speed:=2e0"],
        ["offset:=far"],  # not a double: roslaunch itself refuses it, naming the param
    ],
)
def test_a_params_own_type_is_the_one_the_check_types_it_by(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    given: list[str],
) -> None:
    """``<param type="double">`` is typed as roslaunch types it (``convert_value(text,
    "double")``), not as one without a type: odom_offset:=1e3 was refused as the text '1e3'
    ('expected a number') although roslaunch gives the node 1000.0."""
    started = _roslaunch_recorded(monkeypatch)
    path = tmp_path / "typed.launch"
    path.write_text(TYPED_LAUNCH)
    code = cli.main(["launch", str(path), f"row:={SHORT_ROW}", *given])
    errors = capsys.readouterr().err.splitlines()
    assert code == 0 and len(started) == 1, errors


@pytest.mark.parametrize(
    ("text", "kind"),
    [("1e3", "double"), ("7", "double"), ("1", "str"), ("x", "string"), ("12", "int"),
     ("TRUE", "bool"), ("0", "boolean"), (" true ", "bool"), ("[1, 2]", "yaml")],
)  # fmt: skip
def test_typed_launch_values_are_typed_as_roslaunch_types_them(text: str, kind: str) -> None:
    loader = pytest.importorskip("roslaunch.loader", reason="compared with ROS 1's roslaunch")
    want = loader.convert_value(text, kind)
    got = cli.launch_value(text, kind)
    assert type(got) is type(want) and got == want, (got, want)


ROSPARAM_LAUNCH = """<launch>
  <arg name="row"/>
  <param name="controller/log_dir" value="{log_dir}"/>
  <node pkg="vinespray_ros" type="vinespray_node" name="robot" args="sim">
    <param name="row" value="$(arg row)"/>
    <param name="real_time_factor" value="0"/>
    <rosparam>lockstep: true</rosparam>
  </node>
  <node pkg="vinespray_ros" type="vinespray_node" name="controller" args="controller">
    <param name="row" value="$(arg row)"/>
    <param name="bag" value="true"/>
  </node>
</launch>
"""


def test_settings_the_file_gives_elsewhere_are_not_taken_for_the_defaults(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A node's ~lockstep from a <rosparam>, or its ~log_dir from a <param name="NODE/...">
    outside it, is set by roslaunch: the check took the node's default (false, "") and refused
    the valid file ('robot's ~real_time_factor = 0 with robot's ~lockstep = False (the node's
    default)', '~bag = True: needs ~log_dir'), exit 2."""
    started = _roslaunch_recorded(monkeypatch)
    path = tmp_path / "rosparam.launch"
    path.write_text(ROSPARAM_LAUNCH.format(log_dir=tmp_path / "log"))
    code = cli.main(["launch", str(path), f"row:={SHORT_ROW}"])
    assert code == 0 and len(started) == 1, capsys.readouterr().err


GROUP_LAUNCH = """<launch>
  <arg name="row"/>
  <arg name="fast" default="false"/>
  <group if="$(arg fast)">
    <node pkg="vinespray_ros" type="vinespray_node" name="robot" args="sim">
      <param name="row" value="$(arg row)"/>
      <param name="real_time_factor" value="0"/>
    </node>
  </group>
  <node pkg="vinespray_ros" type="vinespray_node" name="controller" args="controller">
    <param name="row" value="$(arg row)"/>
  </node>
</launch>
"""


def test_a_node_in_a_group_is_left_to_check_its_own_settings(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """The group's ``if`` is false: roslaunch does not start the too-fast robot; the check,
    which reads a node's own if/unless only, must not refuse the file for it."""
    started = _roslaunch_recorded(monkeypatch)
    path = tmp_path / "group.launch"
    path.write_text(GROUP_LAUNCH)
    code = cli.main(["launch", str(path), f"row:={SHORT_ROW}"])
    assert code == 0 and len(started) == 1, capsys.readouterr().err
