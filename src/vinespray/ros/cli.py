"""``vinespray-ros``: run the spray controller or the simulated robot as ROS 1 nodes.

    vinespray-ros controller [ROS remappings and _param:=value ...]
    vinespray-ros sim        [ROS remappings and _param:=value ...]
    vinespray-ros launch sim.launch row:=examples/rows/demo_row.yaml [name:=value ...]
    vinespray-ros launch --help | launch FILE --help
    vinespray-ros launch-dir

``launch`` runs Debian's roslaunch (its Python API) on one of the bundled launch files (or any
path) with the bundled ``vinespray_ros`` package on ``ROS_PACKAGE_PATH`` and this Python for the
nodes. It first checks the arguments against the file's ``<arg>`` list and loads the row and the
configuration as the nodes will (a bad one: exit 2 with a one-line error, before anything
starts); relative paths given as ``row:=``, ``config:=``, ``log_dir:=`` or ``robot_log:=`` are
made absolute (the nodes run in ``ROS_HOME``). The launch ends when the controller node exits
(``exit_when_done:=true``: 0 after the row, 3 on a safe stop it did not resume from), with the
controller's exit code. Errors are one line on stderr, exit code 2 for bad input.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import re
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple
from xml.etree import ElementTree

from vinespray.errors import VinesprayError

LAUNCH_DIR = Path(__file__).with_name("launch")
PATH_ARGS = ("row", "config", "log_dir", "robot_log")
USAGE = "usage: vinespray-ros {controller,sim,launch FILE [ARGS],launch-dir} [ROS args]"
EXIT_BAD_INPUT = 2


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> int:
    sys.stderr.write(f"vinespray-ros: error: {' '.join(message.split())}\n")
    return code


def _absolute_args(args: Sequence[str]) -> list[str]:
    out = []
    for arg in args:
        key, sep, value = arg.partition(":=")
        if sep and key in PATH_ARGS and value and not os.path.isabs(value):
            arg = f"{key}:={os.path.abspath(value)}"
        out.append(arg)
    return out


def _launch_files() -> list[str]:
    return sorted(p.name for p in LAUNCH_DIR.glob("*.launch"))


class LaunchArg(NamedTuple):
    """One ``<arg>`` of a launch file."""

    name: str
    default: str | None  # None: required
    doc: str


class LaunchNode(NamedTuple):
    """One vinespray node of a launch file (``type="vinespray_node"``), as written."""

    name: str
    kind: str  # the first word of its args: "controller" or "sim"
    params: dict[str, str]  # its ``<param name=... value=...>``, ``$(arg ...)`` not substituted
    types: dict[str, str]  # each param's ``type`` ("auto" when it has none)
    when: str  # its ``if`` ("": always)
    unless: str  # its ``unless`` ("": never)
    #: some of its parameters or conditions may come from where the launch check does not read
    #: them (a ``<rosparam>``, a ``<param name="NODE/...">`` outside it, an enclosing
    #: ``<group>``): its settings are not checked
    elsewhere: bool = False


class LaunchFile(NamedTuple):
    """What ``vinespray-ros launch`` needs of a launch file, read from it once."""

    path: Path
    args: tuple[LaunchArg, ...]  # its top-level ``<arg>`` elements
    nodes: tuple[LaunchNode, ...]  # its vinespray nodes

    @property
    def controllers(self) -> tuple[str, ...]:
        """The names of its vinespray controller nodes."""
        return tuple(n.name for n in self.nodes if n.kind == "controller")


def read_launch(path: Path) -> LaunchFile:
    """The launch file at ``path``: its ``<arg>`` list and its vinespray nodes."""
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as exc:
        raise VinesprayError(f"{path}: not a launch file ({exc})") from None
    args = tuple(
        LaunchArg(a.get("name", ""), a.get("default", a.get("value")), a.get("doc", ""))
        for a in root.findall("arg")
    )
    inside = {id(p) for n in root.iter("node") for p in n}
    # a node in a <group> (its if/unless, its ns) is left to check its own settings
    grouped = {id(n) for g in root.iter("group") for n in g.iter("node")}
    loose_rosparam = any(id(e) not in inside for e in root.iter("rosparam"))
    loose = [p.get("name", "").lstrip("/") for p in root.iter("param") if id(p) not in inside]

    def elsewhere(n: ElementTree.Element) -> bool:
        own = f"{n.get('name', '')}/"
        return (
            loose_rosparam
            or id(n) in grouped
            or n.find("rosparam") is not None
            or any(q.startswith(own) for q in loose)
        )

    nodes = tuple(
        LaunchNode(
            name=n.get("name", ""),
            kind=((n.get("args") or "").split() or [""])[0],
            params={p.get("name", ""): p.get("value", "") for p in n.findall("param")},
            types={p.get("name", ""): p.get("type", "auto") for p in n.findall("param")},
            when=n.get("if", ""),
            unless=n.get("unless", ""),
            elsewhere=elsewhere(n),
        )
        for n in root.iter("node")
        if n.get("type") == "vinespray_node"
    )
    return LaunchFile(path, args, nodes)


def launch_help(path: Path | None = None) -> str:
    """``vinespray-ros launch --help``: the usage and each launch file's arguments."""
    lines = [
        "usage: vinespray-ros launch FILE [name:=value ...]",
        "",
        "Runs roslaunch on FILE (a bundled launch file by name, or a path) after checking the",
        "row and configuration; the launch ends when the controller node exits (with",
        "exit_when_done:=true: 0 after the row, 3 on a safe stop it did not resume from), with",
        "the controller's exit code. Exit 2: bad input.",
        "",
    ]
    for file in [path] if path is not None else [LAUNCH_DIR / f for f in _launch_files()]:
        lines.append(f"{file.name}:")
        for arg in read_launch(file).args:
            default = "(required)" if arg.default is None else f"[{arg.default!s}]"
            lines.append(f"  {arg.name + ':=':20s} {arg.doc} {default}".rstrip())
        lines.append("")
    return "\n".join(lines).rstrip()


def _launch_path(name: str) -> Path:
    """A bundled launch file by name, or a path."""
    path = LAUNCH_DIR / name if (LAUNCH_DIR / name).is_file() else Path(name)
    if not path.is_file():
        raise VinesprayError(f"{name}: no such launch file (bundled: {', '.join(_launch_files())})")
    return path


def _parse_launch(args: Sequence[str]) -> tuple[LaunchFile, dict[str, str]]:
    """The launch file and its ``name:=value`` arguments (paths made absolute), checked."""
    file, rest = read_launch(_launch_path(args[0])), _absolute_args(args[1:])
    path, known = file.path, {a.name: a for a in file.args}
    values: dict[str, str] = {}
    for arg in rest:
        key, sep, value = arg.partition(":=")
        if not sep:
            raise VinesprayError(f"{arg!r}: expected name:=value (see vinespray-ros launch --help)")
        if key not in known:
            raise VinesprayError(
                f"{key}:={value}: {path.name} has no argument {key!r} (it has {', '.join(known)})"
            )
        values[key] = value
    for spec in known.values():
        if spec.default is None and spec.name not in values:
            raise VinesprayError(f"{path.name} needs {spec.name}:=... ({spec.doc})")
    _check_lockstep(file, values)
    _check_real_time_factor(file, values)
    _check_node_settings(file, values)
    return file, values


def _launch_bool(value: str | None) -> bool | None:
    """``value`` as roslaunch reads a boolean (``if="$(arg sim)"``): true/1, false/0 in any
    case; None for anything else (roslaunch or the node reports that)."""
    word = (value or "").strip().lower()
    return True if word in ("true", "1") else False if word in ("false", "0") else None


def _arg_values(file: LaunchFile, values: dict[str, str], *names: str) -> list[str] | None:
    """The values of the arguments ``names`` (given, else the file's defaults); None when the
    file lacks one of them."""
    defaults = {a.name: a.default for a in file.args}
    if any(name not in defaults for name in names):
        return None
    return [values.get(name, defaults[name]) or "" for name in names]


def _shown(name: str, value: str, values: dict[str, str]) -> str:
    """``name:=value`` as an error message names it, ``(the default)`` when not given."""
    return f"{name}:={value}" + ("" if name in values else " (the default)")


def _check_lockstep(file: LaunchFile, values: dict[str, str]) -> None:
    """``lockstep:=true`` needs the bundled simulated robot (``sim:=true`` in a file that can
    run on hardware): with the real robot each control step would wait ``~lockstep_timeout``
    for a simulator's state that never comes."""
    pair = _arg_values(file, values, "lockstep", "sim")
    if pair is None:
        return
    lockstep, sim = pair
    if _launch_bool(lockstep) and _launch_bool(sim) is False:
        raise VinesprayError(
            f"lockstep:={lockstep} with {_shown('sim', sim, values)} in {file.path.name}: on"
            " hardware each control step would wait ~lockstep_timeout for a simulated robot"
            " that is not there (give sim:=true, or lockstep:=false)"
        )


_ARG = re.compile(r"\$\(arg ([^)\s]+)\)")


def _substituted(text: str, file: LaunchFile, values: dict[str, str]) -> str | None:
    """``text`` with each ``$(arg name)`` replaced as roslaunch will; None when it holds another
    substitution (``$(find ...)``, ...) or an argument the file lacks (roslaunch reports that)."""
    defaults = {a.name: a.default for a in file.args}
    if any(name not in defaults for name in _ARG.findall(text)):
        return None
    out = _ARG.sub(lambda m: values.get(m[1], defaults[m[1]]) or "", text)
    return None if "$(" in out else out


def _started(node: LaunchNode, file: LaunchFile, values: dict[str, str]) -> bool:
    """Whether roslaunch starts ``node`` (its ``if`` and ``unless``; an unclear one: yes)."""
    when = _substituted(node.when, file, values) if node.when else "true"
    unless = _substituted(node.unless, file, values) if node.unless else "false"
    return _launch_bool(when) is not False and _launch_bool(unless) is not True


def _setting_arg(node: LaunchNode, field: str) -> str | None:
    """The launch argument that alone sets ``node``'s ``~field``, if one does."""
    found = _ARG.fullmatch(node.params.get(field, "").strip())
    return found[1] if found else None


@dataclasses.dataclass(frozen=True)
class _ArgNaming:
    """A robot node's settings named, in an error, by the launch arguments that set them
    (:class:`vinespray.ros.settings.Naming`)."""

    file: LaunchFile
    values: dict[str, str]
    node: LaunchNode
    defaults: dict[str, Any]  # the node's settings when the file does not set them

    @property
    def where(self) -> str:
        return f" in {self.file.path.name}"

    def _arg(self, field: str) -> str | None:
        return _setting_arg(self.node, field)

    def name(self, field: str) -> str:
        return self._arg(field) or f"~{field}"

    def given(self, field: str) -> str:
        arg = self._arg(field)
        if arg is not None:
            (value,) = _arg_values(self.file, self.values, arg) or [""]
            return _shown(arg, value, self.values)
        if field in self.node.params:
            return f"{self.node.name}'s ~{field} = {self.node.params[field]}"
        return f"{self.node.name}'s ~{field} = {self.defaults[field]!r} (the node's default)"

    def give(self, field: str, value: str) -> str:
        arg = self._arg(field)
        return f"{arg}:={value}" if arg is not None else f"{self.node.name}'s ~{field}: {value}"


def _check_real_time_factor(file: LaunchFile, values: dict[str, str]) -> None:
    """The robot node's own rule (``real_time_factor`` 0 needs ``lockstep``:
    :func:`vinespray.ros.settings.require_lockstep_when_fastest`) on the values the launch would
    give each robot node it starts, so that the launch fails before anything starts, naming
    the launch arguments."""
    from vinespray.ros.settings import SimNodeSettings, require_lockstep_when_fastest

    defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(SimNodeSettings)}
    for node in file.nodes:
        if node.kind != "sim" or node.elsewhere or not _started(node, file, values):
            continue
        given = {f: node.params[f] for f in ("real_time_factor", "lockstep") if f in node.params}
        raw = {field: _substituted(text, file, values) for field, text in given.items()}
        if None in raw.values():
            continue  # a substitution only roslaunch can make
        factor, lockstep = raw.get("real_time_factor"), raw.get("lockstep")
        try:
            fastest = float(factor) if factor is not None else float(defaults["real_time_factor"])
        except ValueError:
            continue  # not a number: the robot node names it
        require_lockstep_when_fastest(
            real_time_factor=fastest,
            lockstep=(
                _launch_bool(lockstep) is True if lockstep is not None else defaults["lockstep"]
            ),
            naming=_ArgNaming(file, values, node, defaults),
        )


def launch_value(text: str, kind: str = "auto") -> Any:
    """A ``<param value=...>`` typed as roslaunch types a parameter of ``type=kind``
    (``roslaunch.loader.convert_value(text, kind)``; ``auto`` without a type): for ``auto`` a
    float when it has a dot, an int when it reads as one (no underscores), true/false in any case
    a bool, else the string; ``str``, ``int``, ``double``, ``bool`` (true/false/1/0) and ``yaml``
    as named. ValueError where roslaunch refuses the value (it says so itself). Written here
    rather than imported so that the launch check is the same with and without ROS's Python
    packages; ``tests/test_ros_launch.py`` compares it with roslaunch's."""
    kind = kind.lower()
    if kind == "auto":
        try:
            if "." in text:
                return float(text)
            if "_" not in text:
                return int(text)
        except ValueError:
            pass
        word = text.lower()
        return word == "true" if word in ("true", "false") else text
    if kind in ("str", "string"):
        return text
    if kind == "int":
        return int(text)
    if kind == "double":
        return float(text)
    if kind in ("bool", "boolean"):
        flag = _launch_bool(text)  # (as roslaunch reads if= too)
        if flag is None:
            raise ValueError(f"{text!r} is not a bool")
        return flag
    if kind == "yaml":
        import yaml

        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(str(exc)) from None
    raise ValueError(f"unknown type {kind!r}")


def _check_node_settings(file: LaunchFile, values: dict[str, str]) -> None:
    """Each vinespray node the launch starts gets its settings built from the parameters the
    launch file gives it (``$(arg ...)`` substituted and typed as roslaunch does), so that a bad
    one (``plant:=wheels``) fails before anything starts, naming the launch argument: a robot
    node that died of it would leave the controller waiting for its first state for ever."""
    from vinespray.ros.settings import ControllerNodeSettings, SimNodeSettings, from_params

    kinds: dict[str, type[Any]] = {"sim": SimNodeSettings, "controller": ControllerNodeSettings}
    for node in file.nodes:
        if node.kind not in kinds or node.elsewhere or not _started(node, file, values):
            continue  # (a node whose settings the file also gives elsewhere: it checks them)
        texts = {field: _substituted(text, file, values) for field, text in node.params.items()}
        if None in texts.values():
            continue  # a substitution only roslaunch can make: the node checks its settings
        try:
            params = {
                field: launch_value(text, node.types[field])
                for field, text in texts.items()
                if text
            }
        except ValueError:
            continue  # a value its type refuses: roslaunch names it before the node starts
        try:
            from_params(kinds[node.kind], params)
        except VinesprayError as exc:
            set_by = [
                _shown(arg, values.get(arg, texts[field] or ""), values)
                for field in node.params
                if (arg := _setting_arg(node, field)) is not None and f"~{field} " in f"{exc} "
            ]
            by = f" (set by {', '.join(set_by)})" if set_by else ""
            raise VinesprayError(f"{file.path.name}: the {node.name} node's {exc}{by}") from None


def check_launch_inputs(values: dict[str, str]) -> None:
    """Load the row and the configuration named by a launch's arguments, as the nodes will;
    a bad one raises the :class:`VinesprayError` the node would have died of."""
    from vinespray.config import run_config
    from vinespray.row.io import load_row

    if values.get("row"):
        load_row(values["row"])
    run_config(values.get("config") or "")


def launch(args: Sequence[str]) -> int:
    """Run roslaunch on a bundled launch file (by name) or a path, until the controller exits."""
    if not args or args[0] in ("-h", "--help"):
        print(launch_help())
        return 0
    if any(a in ("-h", "--help") for a in args[1:]):
        print(launch_help(_launch_path(args[0])))
        return 0
    file, values = _parse_launch(args)
    check_launch_inputs(values)
    if shutil.which("roslaunch") is None:
        raise VinesprayError("roslaunch not found: install ROS 1 (tools/install-ros.sh)")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(
        p for p in (str(LAUNCH_DIR.parent), os.environ.get("ROS_PACKAGE_PATH", "")) if p
    )
    os.environ["VINESPRAY_PYTHON"] = sys.executable
    return _run_roslaunch(file, [f"{k}:={v}" for k, v in values.items()])


#: exit code of a launch whose simulated robot node failed and whose controller did not end
#: within :data:`ROBOT_GRACE_S` after it
EXIT_ROBOT_DIED = 1
#: [s] wall time a controller gets to end by itself after the simulated robot failed (with
#: ``exit_when_done`` it stops on stale feedback and exits 3 within about 4 s); a controller
#: that never had a state from the robot would otherwise wait for one for ever
ROBOT_GRACE_S = 10.0


def _run_roslaunch(file: LaunchFile, argv: list[str]) -> int:
    """roslaunch's own parent process (its Python API), ended when a controller node exits, or
    when a simulated robot node fails before it (:data:`EXIT_ROBOT_DIED`): none of the nodes is
    ``required`` (whose exit roslaunch reports as a "REQUIRED process has died!" failure banner
    even when it finished cleanly)."""
    try:
        import roslaunch
        import roslaunch.core
        import roslaunch.parent
        import roslaunch.pmon
        import roslaunch.rlutil
    except ImportError as exc:  # the roslaunch program, but not its Python package, here
        raise VinesprayError(
            f"ROS 1 is not available ({exc}); install it with tools/install-ros.sh"
        ) from None

    path, controllers = file.path, file.controllers
    robots = tuple(n.name for n in file.nodes if n.kind == "sim")
    ended: list[int] = []
    died: list[tuple[str, int, float]] = []  # a failed simulated robot: node, exit code, when

    class _Listener(roslaunch.pmon.ProcessListener):
        def process_died(self, process_name: str, exit_code: int | None) -> None:
            node, code = process_name.rsplit("-", 1)[0], 0 if exit_code is None else int(exit_code)
            if node in controllers:
                ended.append(code)
            elif node in robots and code != 0:
                died.append((node, code, time.monotonic()))

    try:
        uuid = roslaunch.rlutil.get_or_generate_uuid(None, False)
        roslaunch.configure_logging(uuid)
        parent = roslaunch.parent.ROSLaunchParent(
            uuid, [(str(path), argv)], process_listeners=[_Listener()]
        )
        parent.start()
    except roslaunch.core.RLException as exc:  # a broken launch file, a master it cannot reach
        raise VinesprayError(f"roslaunch {path.name}: {exc}") from None
    try:
        while not ended and not parent.runner.pm.is_shutdown:
            if died and time.monotonic() - died[0][2] > ROBOT_GRACE_S:
                break
            parent.spin_once()
            time.sleep(0.05)
    finally:
        parent.shutdown()
    if died and not ended:  # the controller would wait for the robot's state for ever
        node, code, _ = died[0]
        sys.stderr.write(
            f"vinespray-ros: the simulated robot ({node}) died with code {code} and the"
            f" controller did not end within {ROBOT_GRACE_S:g} s (the robot's output above says"
            " why); the launch is shut down\n"
        )
        return EXIT_ROBOT_DIED
    if ended:
        from vinespray.ros.stops import EXIT_STOPPED

        code = ended[0]
        how = "cleanly" if code == 0 else f"code {code}"
        if code == EXIT_STOPPED:
            how += ": it stopped safely before the end of the row, its log says why"
        sys.stderr.write(f"vinespray-ros: the controller exited ({how}); the launch is shut down\n")
        return code
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vinespray-ros``; returns the exit code."""
    full = list(sys.argv if argv is None else ["vinespray-ros", *argv])
    words = [a for a in full[1:] if ":=" not in a]
    if words and words[0] == "launch":
        try:
            return launch(full[full.index("launch") + 1 :])
        except VinesprayError as exc:
            return _fail(str(exc))
        except KeyboardInterrupt:
            return 130
    if not words or words[0] in ("-h", "--help"):
        print(__doc__ if words else USAGE)
        return 0 if words else EXIT_BAD_INPUT
    command = words[0]
    if command == "launch-dir":
        print(LAUNCH_DIR)
        return 0
    if command not in ("controller", "sim"):
        return _fail(f"unknown command {command!r}; {USAGE}")
    logging.basicConfig(level=logging.INFO, format="vinespray: %(levelname)s: %(message)s")
    try:
        import rospy  # noqa: F401
    except ImportError as exc:
        return _fail(f"ROS 1 is not available ({exc}); install it with tools/install-ros.sh")
    try:
        if command == "controller":
            from vinespray.ros.controller_node import main as node_main
        else:
            from vinespray.ros.sim_node import main as node_main
        return node_main(full)
    except VinesprayError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
