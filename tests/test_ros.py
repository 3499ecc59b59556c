"""The controller and the simulated robot as ROS 1 nodes, against a real rosmaster.

Each test starts its own ``rosmaster`` on 127.0.0.1 at a free port (ROS_HOME in the test's tmp
dir), the nodes as subprocesses, and stops every process it started by its process id. The
pure parts (feedback assembly, message conversions) are tested without a master.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from conftest import build
from vinespray.config import RunConfig
from vinespray.controller import Status
from vinespray.report.metrics import run_metrics
from vinespray.report.trajectory import read_trajectory_csv
from vinespray.ros.local import LocalRos
from vinespray.row.io import load_row
from vinespray.sim.loop import simulate

try:
    import rospy  # noqa: F401

    from vinespray.ros import conversions
    from vinespray.ros.feedback import FeedbackAssembler

    ROS = shutil.which("rosmaster") is not None
    WHY = "rosmaster is not on PATH: install ROS 1 with tools/install-ros.sh"
except ImportError as exc:
    ROS = False
    WHY = f"ROS 1 is not installed ({exc}): run tools/install-ros.sh"

pytestmark = [pytest.mark.ros, pytest.mark.skipif(not ROS, reason=WHY)]

ROOT = Path(__file__).resolve().parents[1]
SHORT_ROW = ROOT / "tests" / "data" / "short_row.yaml"
JOINTS = [f"joint_{i}" for i in range(1, 8)]
WAIT = 150.0  # [s] wall-time guard for a whole run (a hung test fails instead of blocking)


# ------------------------------------------------------------------ pure parts (no master)


def _stamp(t: float) -> SimpleNamespace:
    secs = math.floor(t)
    return SimpleNamespace(secs=secs, nsecs=round((t - secs) * 1e9))


def _joint_state(t: float, q: list[float], names: list[str] = JOINTS) -> SimpleNamespace:
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(t)), name=names, position=q)


def _odometry(t: float, x: float, v: float = 0.0) -> SimpleNamespace:
    pose = SimpleNamespace(pose=SimpleNamespace(position=SimpleNamespace(x=x)))
    twist = SimpleNamespace(twist=SimpleNamespace(linear=SimpleNamespace(x=v)))
    return SimpleNamespace(header=SimpleNamespace(stamp=_stamp(t)), pose=pose, twist=twist)


def test_stamps_of_ros1_and_ros2() -> None:
    assert conversions.stamp_to_sec(SimpleNamespace(secs=3, nsecs=250_000_000)) == 3.25
    assert conversions.stamp_to_sec(SimpleNamespace(sec=3, nanosec=500_000_000)) == 3.5


def test_joint_order_picks_and_reorders_joints() -> None:
    order = conversions.JointOrder(JOINTS)
    names = ["gripper", *reversed(JOINTS)]
    msg = SimpleNamespace(name=names, position=[9.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0])
    np.testing.assert_array_equal(order.positions(msg), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    with pytest.raises(ValueError, match="no joint_3"):
        order.positions(SimpleNamespace(name=[j for j in JOINTS if j != "joint_3"], position=[0.0]))
    with pytest.raises(ValueError, match="7 names but 6 positions"):
        order.positions(SimpleNamespace(name=JOINTS, position=[0.0] * 6))


def test_feedback_is_as_old_as_its_oldest_part() -> None:
    fa = FeedbackAssembler(JOINTS, odom_offset=1.5)
    q = [0.1 * i for i in range(7)]
    assert fa.on_joint_state(_joint_state(1.00, q), arrival=0.0) == ""
    assert fa.latest() is None  # no odometry yet
    assert fa.on_odometry(_odometry(0.98, 2.0, 0.2), arrival=0.0) == ""
    fb = fa.latest()
    assert fb is not None
    assert fb.t == pytest.approx(0.98, abs=1e-12)  # the older of the two stamps
    assert (fb.p_base, fb.v_base) == (3.5, 0.2)  # odometry x + offset
    np.testing.assert_array_equal(fb.q, q)
    assert fa.latest() is fb  # unchanged until a new message
    # odometry stops: new joint states do not make the feedback any fresher
    for k in range(1, 5):
        fa.on_joint_state(_joint_state(1.0 + 0.01 * k, q), arrival=0.0)
        assert fa.latest().t == fb.t  # type: ignore[union-attr]


def test_late_and_reordered_messages_are_never_fresh() -> None:
    fa = FeedbackAssembler(JOINTS)
    q = [0.0] * 7
    fa.on_joint_state(_joint_state(2.0, q), arrival=0.0)
    fa.on_odometry(_odometry(2.0, 1.0), arrival=0.0)
    fb = fa.latest()
    late_q = [1.0] * 7
    assert "not newer" in fa.on_joint_state(_joint_state(1.5, late_q), arrival=0.0)
    assert "not newer" in fa.on_joint_state(_joint_state(2.0, late_q), arrival=0.0)  # repeated
    assert "not newer" in fa.on_odometry(_odometry(1.9, -5.0), arrival=0.0)
    assert fa.latest() is fb  # nothing changed: the controller sees no new measurement
    assert fa.rejected == {"joint_states": 2, "odometry": 1}
    assert "no joint_2" in fa.on_joint_state(_joint_state(3.0, q, names=["joint_1"]), arrival=0)
    assert fa.problem.startswith("joint_states: joint state has no joint_2")


def test_the_controller_rejects_what_the_assembler_passes_on() -> None:
    """A NaN position passes the assembler; the controller's monitor stops on it."""
    cfg = RunConfig()
    _, ctl, plant = build(cfg, load_row(SHORT_ROW))
    q0, _, p0, _ = plant.state()
    fa = FeedbackAssembler(JOINTS)
    fa.on_odometry(_odometry(0.01, p0), arrival=0.0)
    fa.on_joint_state(_joint_state(0.01, q0.tolist()), arrival=0.0)
    assert ctl.step(fa.latest(), now=0.01).status is Status.RUNNING
    bad = q0.tolist()
    bad[2] = math.nan
    fa.on_joint_state(_joint_state(0.02, bad), arrival=0.0)
    fa.on_odometry(_odometry(0.02, p0), arrival=0.0)
    cmd = ctl.step(fa.latest(), now=0.02)
    assert cmd.status in (Status.STOPPING, Status.STOPPED)  # at rest already: stopped at once
    assert "NaN" in cmd.reason and not cmd.pump


def test_command_and_status_messages() -> None:
    from vinespray.controller import Command

    cmd = Command(t=1.0, v_base=0.2, qdot=np.arange(7.0), pump=True, status=Status.RUNNING)
    qdot, twist, pump = conversions.command_msgs(cmd)
    assert list(qdot.data) == list(range(7)) and qdot.layout.dim[0].size == 7
    assert (twist.linear.x, twist.angular.z, pump.data) == (0.2, 0.0, True)
    np.testing.assert_array_equal(conversions.joint_velocities(qdot, 7), np.arange(7.0))
    qdot.data[3] = math.nan
    with pytest.raises(ValueError, match="NaN"):
        conversions.joint_velocities(qdot, 7)
    import rospy as rp

    diag = conversions.diagnostics_msg(
        rp.Time(1), Status.STOPPED, "stale feedback", {"tau_s": 1.25}, hardware_id="/c"
    )
    entry = diag.status[0]
    assert (entry.level, entry.message) == (entry.ERROR, "stopped: stale feedback")
    assert conversions.parse_diagnostics(diag) == {
        "status": "stopped",
        "reason": "stale feedback",
        "tau_s": "1.25",
    }


def test_node_settings_from_parameters() -> None:
    from vinespray.errors import ConfigError
    from vinespray.ros.settings import ControllerNodeSettings, SimNodeSettings, from_params

    got = from_params(
        ControllerNodeSettings, {"row": "r.yaml", "joints": [f"j{i}" for i in range(7)]}
    )
    assert got.joints == tuple(f"j{i}" for i in range(7)) and got.status_rate == 10.0
    with pytest.raises(ConfigError, match=r"parameter ~joints .*expected 7 names"):
        from_params(ControllerNodeSettings, {"row": "r.yaml", "joints": ["a"]})
    with pytest.raises(ConfigError, match=r"parameter ~lockstep_timeout: unknown key"):
        from_params(ControllerNodeSettings, {"row": "r.yaml", "lockstep_timeout": 1.0})
    with pytest.raises(ConfigError, match=r"parameter ~row = '': a row file is required"):
        from_params(SimNodeSettings, {})
    with pytest.raises(ConfigError, match=r"parameter ~bag = True: needs ~log_dir"):
        from_params(ControllerNodeSettings, {"row": "r.yaml", "bag": True})


# ------------------------------------------------------------------ processes


PROBE = r"""
import json, sys, time
import rospy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from vinespray.ros.conversions import parse_diagnostics, stamp_to_sec

inject_at = float(sys.argv[1])  # [s] tau at which to inject stale messages (<0: never)
rospy.init_node("probe", anonymous=True)
out = open(sys.argv[2], "a", buffering=1)
pub_j = rospy.Publisher("joint_states", JointState, queue_size=20)
pub_o = rospy.Publisher("odom", Odometry, queue_size=20)
state = {"injected": inject_at < 0}

def on_status(msg):
    values = parse_diagnostics(msg)
    if values is None:
        return
    entry = msg.status[0]
    values.update(level=int(entry.level), message=entry.message, t=stamp_to_sec(msg.header.stamp))
    out.write(json.dumps(values) + "\n")
    if not state["injected"] and float(values["tau_s"]) >= inject_at:
        state["injected"] = True
        for _ in range(100):  # wait for the controller's subscriptions
            if pub_j.get_num_connections() and pub_o.get_num_connections():
                break
            time.sleep(0.02)
        old = rospy.Time(0, 500_000_000)  # stamped 0.5 s: long before now
        for _ in range(5):
            js = JointState(name=["joint_%d" % i for i in range(1, 8)], position=[0.0] * 7)
            js.header.stamp = old
            od = Odometry()
            od.header.stamp = old
            od.pose.pose.position.x = -5.0
            pub_j.publish(js)
            pub_o.publish(od)
        out.write(json.dumps({"injected": 5}) + "\n")

rospy.Subscriber("diagnostics", DiagnosticArray, on_status, queue_size=50)
rospy.spin()
"""


class RosSystem(LocalRos):
    """A private rosmaster and the processes a test starts against it."""

    def __init__(self, tmp: Path, *, sim_time: bool) -> None:
        super().__init__(tmp, sim_time=sim_time, python_path=str(ROOT / "src"))
        self.tmp = tmp

    def probe(self, *, inject_at: float = -1.0) -> Path:
        path = self.tmp / "status.jsonl"
        self.start("probe", [sys.executable, "-c", PROBE, str(inject_at), str(path)])
        return path


@pytest.fixture
def ros_sim_time(tmp_path: Path) -> Iterator[RosSystem]:
    """A rosmaster with /use_sim_time true (the robot node publishes /clock)."""
    yield from _system(tmp_path, sim_time=True)


@pytest.fixture
def ros_wall_time(tmp_path: Path) -> Iterator[RosSystem]:
    """A rosmaster on wall time (no /clock)."""
    yield from _system(tmp_path, sim_time=False)


def _system(tmp_path: Path, *, sim_time: bool) -> Iterator[RosSystem]:
    system = RosSystem(tmp_path, sim_time=sim_time)
    try:
        yield system
    finally:
        system.close()


def _statuses(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def _wait_for(what: str, condition: Any, system: RosSystem, timeout: float = WAIT) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = condition()
        if result:
            return result
        for name, proc in system.procs.items():
            if name in ("controller", "master") and proc.poll() not in (None, 0):
                raise AssertionError(f"{name} died while waiting for {what}: {system.output(name)}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}; controller: {system.output('controller')}")


def _in_process() -> tuple[Any, dict[str, Any]]:
    cfg = RunConfig()
    cfg = cfg.replace(sim=dataclasses.replace(cfg.sim, plant="kinematic"))
    run = simulate(cfg, load_row(SHORT_ROW))
    return run, run_metrics(run)


def _print_latency(label: str, ros: dict[str, Any], robot_ms: np.ndarray) -> None:
    lat, step = ros["latency_ms"], ros["step_ms"]
    rt = robot_ms[np.isfinite(robot_ms)]
    print(
        f"\n{label}: feedback in -> commands out in the controller "
        f"{lat['median']:.2f} ms median, {lat['p99']:.2f} p99, {lat['max']:.2f} max "
        f"(step {step['median']:.2f} ms median); robot state out -> commands in "
        f"{np.median(rt):.2f} ms median, {np.percentile(rt, 99):.2f} p99, {rt.max():.2f} max "
        f"over {ros['steps']} steps"
    )


# ------------------------------------------------------------------ the whole row over ROS


def test_short_row_over_ros_matches_the_in_process_run(
    ros_sim_time: RosSystem, tmp_path: Path
) -> None:
    system = ros_sim_time
    log_dir, robot_log = tmp_path / "run", tmp_path / "robot.npz"
    status = system.probe(inject_at=3.0)
    system.node(
        "robot", "sim", f"_row:={SHORT_ROW}", "_plant:=kinematic", "_lockstep:=true",
        f"_log:={robot_log}",
    )  # fmt: skip
    bags = importlib.util.find_spec("rosbags") is not None
    controller = system.node(
        "controller", "controller", f"_row:={SHORT_ROW}", f"_log_dir:={log_dir}",
        "_exit_when_done:=true", f"_bag:={str(bags).lower()}",
    )  # fmt: skip
    _wait_for("the row to finish", lambda: controller.poll() is not None, system)
    assert controller.returncode == 0, system.output("controller")
    assert system.stop("robot") == 0, system.output("robot")

    run, expected = _in_process()
    got = json.loads((log_dir / "metrics.json").read_text())
    assert got["finished"]
    assert got["duration_s"] == pytest.approx(expected["duration_s"], abs=0.1)
    speed, speed_ref = got["base_speed_mps"], expected["base_speed_mps"]
    for key in ("mean", "gaps_mean", "tallest_foliage_mean"):
        assert speed[key] == pytest.approx(speed_ref[key], rel=0.01), key
    # tracking as the controller measured it: the same within 1 mm RMS (over ROS, a step
    # sometimes runs on the previous step's state: feedback and clock arrive on two topics)
    for against in ("vs_optimal", "vs_reference"):
        rms = got["tracking_mm"][against]["rms"]["total"]
        rms_ref = expected["tracking_mm"][against]["rms"]["total"]
        assert abs(rms - rms_ref) <= 1.0, (against, rms, rms_ref)
    assert got["safety"]["stops"] == 0 and sum(got["limits"].values()) == 0

    # the robot's true spray path: the in-process one, up to the later start: within 0.5 mm RMS
    # and 5 mm at worst (a step that ran on the previous state is corrected by the next ones)
    robot = np.load(robot_log)
    arm, _, _ = build(run.config, run.row)
    p = np.array([arm.spray_position(q) for q in robot["q"]]) + arm.mount_offset
    p[:, 0] += robot["p_base"]
    dt = run.config.controller.control_dt
    errors = []
    for shift in range(10):
        idx = np.searchsorted(run.columns["t"], robot["t"] - shift * dt - 1e-9)
        ok = idx < run.columns["t"].size
        e = np.linalg.norm(p[ok] - run.columns["p_spray"][idx[ok]], axis=1)
        errors.append((float(np.sqrt(np.mean(e**2))), float(e.max())))
    rms, worst = min(errors)
    assert rms <= 0.5e-3 and worst <= 5e-3, errors
    # the pump topic, as the robot received it, follows the foliage under the spray frame
    inside = run.row.contains(p[:, 0], p[:, 2])
    pump = robot["pump"] > 0.5
    assert 0.2 < pump.mean() < 0.95
    assert (pump == inside).mean() >= 0.99

    # stale messages injected mid-row were rejected, and the status said so
    statuses = _statuses(status)
    assert {"injected": 5} in statuses
    last = [s for s in statuses if "status" in s][-1]
    assert last["status"] == "finished" and last["level"] == 0
    assert int(last["rejected_joint_states"]) >= 5 and int(last["rejected_odometry"]) >= 5
    if bags:  # the ROS run's log also went into a ROS 1 bag and an MCAP file
        assert got["bags"] == [str(log_dir / "run.bag"), str(log_dir / "run.mcap")]
        from rosbags.rosbag1 import Reader

        with Reader(log_dir / "run.bag") as bag:
            counts = {c.topic: c.msgcount for c in bag.connections}
        assert counts["/joint_states"] == got["ros"]["steps"]
    _print_latency("lockstep, sim time", got["ros"], robot["command_ms"])
    print(f"true spray path vs in-process: {1e3 * rms:.3f} mm RMS, {1e3 * worst:.3f} mm max")


@pytest.mark.parametrize("clock", ["sim_time", "wall_time"])
def test_robot_killed_mid_row_stops_the_controller(
    clock: str, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    system: RosSystem = request.getfixturevalue(f"ros_{clock}")
    sim_time = clock == "sim_time"
    log_dir, robot_log = tmp_path / "run", tmp_path / "robot.npz"
    status = system.probe()
    robot_args = [f"_row:={SHORT_ROW}", "_plant:=kinematic", f"_log:={robot_log}"]
    if sim_time:
        robot_args.append("_lockstep:=true")
    else:
        robot_args.append("_publish_clock:=false")
    system.node("robot", "sim", *robot_args)
    system.node("controller", "controller", f"_row:={SHORT_ROW}", f"_log_dir:={log_dir}")

    def mid_row() -> bool:
        return any(float(s.get("tau_s", 0)) >= 3.0 for s in _statuses(status))

    _wait_for("the controller to spray 3 s of the row", mid_row, system)
    seen = len(_statuses(status))
    system.stop("robot", sig=signal.SIGKILL)

    def stopped() -> dict[str, Any] | None:
        done = [s for s in _statuses(status)[seen:] if s.get("status") == "stopped"]
        return done[-1] if done else None

    final = _wait_for("the controller to stop", stopped, system, timeout=60.0)
    assert final["reason"].startswith("stale feedback"), final
    assert final["level"] == 2  # ERROR
    if sim_time:  # the robot took /clock with it: the controller kept time on its own
        assert final["clock"].startswith("stopped")
    assert system.stop("controller") == 0, system.output("controller")
    # a late MPC solve is late on the clock the controller runs on
    deadline = "MPC deadline on the " + ("ROS clock" if sim_time else "wall clock")
    assert deadline in system.output("controller"), system.output("controller")

    # the controller's own log: it stopped at its first step with feedback older than the time-out
    c = read_trajectory_csv(log_dir / "trajectory.csv")
    timing = read_trajectory_csv(log_dir / "timing.csv")
    events = json.loads((log_dir / "events.json").read_text())
    codes = {s: i for i, s in enumerate(Status)}
    status_col = c["status"].astype(int)
    running = status_col <= codes[Status.DEGRADED]
    k_stop = int(np.nonzero(running)[0].max()) + 1  # the first step of the final stop
    stopping = (codes[Status.STOPPING], codes[Status.STOPPED])
    assert np.isin(status_col[k_stop:], stopping).all()
    assert c["tau"][k_stop] >= 3.0
    timeout = RunConfig().controller.safety.feedback_timeout
    age = timing["t"] - timing["fb_t"]
    assert age[k_stop] > timeout
    assert (age[:k_stop][np.isfinite(age[:k_stop])] <= timeout + 1e-6).all()  # CSV rounding
    stop_events = [e for e in events if e[1] == "stopping" and e[0] > c["t"][k_stop] - 1e-6]
    assert stop_events[0][0] == pytest.approx(c["t"][k_stop])
    assert stop_events[0][2].startswith("stale feedback")
    # no step after the robot's death used a measurement it had not sent
    robot = np.load(robot_log) if robot_log.exists() else None
    assert robot is None  # SIGKILL: the robot could not write its log
    assert np.nanmax(timing["fb_t"][k_stop:]) == np.nanmax(timing["fb_t"][: k_stop + 1])
    # safe stop: pump off, base and joints ramp down to rest and stay there
    after = slice(k_stop, None)
    assert not c["pump"][after].any()
    v = np.abs(c["v_base_cmd"][after])
    assert (np.diff(v) <= 1e-12).all()
    qdot = np.column_stack([c[f"qdot_cmd_{i}"] for i in range(1, 8)])[after]
    assert (np.diff(np.abs(qdot).max(axis=1)) <= 1e-12).all()
    assert v[-1] == 0.0 and not qdot[-1].any()
    reaction = timing["t"][k_stop] - np.nanmax(timing["fb_t"][: k_stop + 1])
    print(
        f"\n{clock}: robot killed at tau {c['tau'][k_stop]:.2f} s; the controller stopped "
        f"{reaction:.3f} s (controller time) after its last measurement"
    )


def test_bad_parameters_are_one_line_errors(ros_wall_time: RosSystem) -> None:
    for name, args, message in (
        ("c1", ["controller"], "parameter ~row = '': a row file is required"),
        ("s1", ["sim", f"_row:={SHORT_ROW}", "_plant:=wheels"], "parameter ~plant = 'wheels'"),
        ("c2", ["controller", "_row:=/no/such/row.yaml"], "/no/such/row.yaml"),
    ):
        proc = ros_wall_time.node(name, *args)
        assert proc.wait(60) == 2
        errors = [line for line in ros_wall_time.output(name).splitlines() if "error" in line]
        assert len(errors) == 1 and message in errors[0], errors
        assert "Traceback" not in ros_wall_time.output(name)


# ------------------------------------------------------------------ launch files

CALL = r"""
import sys
import rospy
from std_srvs.srv import Trigger
rospy.wait_for_service(sys.argv[1], timeout=30)
print(rospy.ServiceProxy(sys.argv[1], Trigger)().message)
"""


def _call(system: RosSystem, service: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", CALL, service],
        env=system.env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return out.stdout.strip()


def _launch(system: RosSystem, *args: str) -> subprocess.Popen[bytes]:
    argv = [sys.executable, "-m", "vinespray.ros.cli", "launch", *args]
    return system.start("launch", argv)


TINY_ROW = """\
version: 1
name: tiny-row
segments:
  - x:     [0.30, 0.60]
    lower: [0.60, 0.60]
    upper: [0.90, 0.95]
"""


def test_sim_launch_file_runs_the_whole_row(ros_sim_time: RosSystem, tmp_path: Path) -> None:
    system = ros_sim_time
    row, log_dir = tmp_path / "tiny_row.yaml", tmp_path / "run"
    row.write_text(TINY_ROW)
    proc = _launch(
        system, "sim.launch", f"row:={row}", "lockstep:=true", f"log_dir:={log_dir}",
        "exit_when_done:=true",
    )  # fmt: skip
    _wait_for("roslaunch to end with the row", lambda: proc.poll() is not None, system)
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert metrics["finished"], system.output("launch")
    cfg = RunConfig()
    expected = simulate(
        cfg.replace(sim=dataclasses.replace(cfg.sim, plant="kinematic")), load_row(row)
    )
    assert metrics["duration_s"] == pytest.approx(expected.sim_time_s, abs=0.1)
    assert metrics["row"]["name"] == "tiny-row"


def test_paper_launch_file_uses_the_robot_names(ros_sim_time: RosSystem) -> None:
    system = ros_sim_time
    status = system.probe()  # listens on /diagnostics (not remapped)
    _launch(system, "paper_robot.launch", f"row:={SHORT_ROW}", "sim:=true", "plant:=kinematic")
    _wait_for(
        "the controller to run",
        lambda: any(float(s.get("tau_s", 0)) > 0.5 for s in _statuses(status)),
        system,
    )
    code, _, (pubs, subs, _) = system.master.getSystemState("/local")
    assert code == 1
    published = {topic: set(nodes) for topic, nodes in pubs}
    subscribed = {topic: set(nodes) for topic, nodes in subs}
    for topic in (
        "/my_gen3/joint_group_velocity_controller/command",
        "/viv/viv_velocity_controller/cmd_vel",
        "/sprayer/pump",
    ):
        assert "/spray_controller" in published[topic], topic
        assert "/sim_robot" in subscribed[topic], topic
    for topic in ("/my_gen3/joint_states", "/viv/viv_velocity_controller/odom"):
        assert "/sim_robot" in published[topic], topic
        assert "/spray_controller" in subscribed[topic], topic
    # the stop service stops it safely, the resume service lets it go on
    seen = len(_statuses(status))
    assert "stopping safely" in _call(system, "/spray_controller/stop")
    final = _wait_for(
        "the stop",
        lambda: [s for s in _statuses(status)[seen:] if s.get("status") == "stopped"],
        system,
    )[-1]
    assert final["reason"] == "stop requested over ROS (~stop)" and final["pump"] == "False"
    seen = len(_statuses(status))
    assert "resuming" in _call(system, "/spray_controller/resume")
    _wait_for(
        "the controller to resume",
        lambda: any(s.get("status") == "running" for s in _statuses(status)[seen:]),
        system,
    )
    assert system.stop("launch") == 0, system.output("launch")
