"""Run logs as ROS 1 bags and MCAP: read back by independent readers (rosbags' own reader, the
``mcap`` library, Debian's ``rosbag`` under /usr/bin/python3) with the right topics, counts,
types and values."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from vinespray.config import RunConfig
from vinespray.controller import Status
from vinespray.report import bag
from vinespray.row.io import load_row
from vinespray.runlog import RunLog
from vinespray.sim.loop import simulate
from vinespray.sim_settings import FaultConfig

rosbags = pytest.importorskip("rosbags", reason="the bag writer needs the rosbags library")
from rosbags.rosbag1 import Reader as Ros1Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT_ROW = ROOT / "tests" / "data" / "short_row.yaml"
DEBIAN_PYTHON = Path("/usr/bin/python3")
PER_STEP = (
    "/joint_states",
    "/odom",
    "/joint_group_velocity_controller/command",
    "/cmd_vel",
    "/pump",
)
POINTS = ("/vinespray/spray_position", "/vinespray/spray_target", "/vinespray/reference_point")


@pytest.fixture(scope="module")
def run() -> RunLog:
    """3 s of the short row with a stop request at 1 s (so the status changes)."""
    cfg = RunConfig()
    sim = dataclasses.replace(
        cfg.sim,
        plant="kinematic",
        max_duration=3.0,
        faults=(FaultConfig(kind="stop", start=1.0, duration=0.5),),
    )
    return simulate(cfg.replace(sim=sim), load_row(SHORT_ROW))


PROGRESS: list[float] = []


@pytest.fixture(scope="module")
def bags(run: RunLog, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return bag.write_bags(run, tmp_path_factory.mktemp("bags"), progress=PROGRESS.append)


def _ros1_messages(path: Path) -> dict[str, list[tuple[int, object]]]:
    ts = get_typestore(Stores.ROS1_NOETIC)
    out: dict[str, list[tuple[int, object]]] = {}
    with Ros1Reader(path) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, ts.deserialize_ros1(raw, conn.msgtype)))
    return out


def test_writes_both_files_and_nothing_else(bags: list[Path]) -> None:
    assert [p.name for p in bags] == ["run.bag", "run.mcap"]
    assert sorted(p.name for p in bags[0].parent.iterdir()) == ["run.bag", "run.mcap"]
    assert bags[0].read_bytes().startswith(b"#ROSBAG V2.0\n")
    assert bags[1].read_bytes()[:8] == b"\x89MCAP0\r\n"  # the MCAP magic


def test_ros1_bag_topics_counts_and_values(run: RunLog, bags: list[Path]) -> None:
    c = run.columns
    n = c["t"].size
    msgs = _ros1_messages(bags[0])
    assert set(msgs) == set(bag.TYPES)
    for topic in PER_STEP:
        assert len(msgs[topic]) == n, topic
    assert len(msgs["/vinespray/reference"]) == len(msgs["/vinespray/foliage"]) == 1
    # visualisation at its own low rates: points at POINT_RATE, the plan at VIZ_RATE
    duration = c["t"][-1] - c["t"][0]
    n_points = duration * bag.POINT_RATE + 1
    for topic in (POINTS[0], POINTS[2]):
        assert len(msgs[topic]) == pytest.approx(n_points, abs=1), topic
    assert len(msgs[POINTS[1]]) < n_points  # no p_S* while stopped (NaN)
    assert len(msgs["/vinespray/plan"]) == pytest.approx(duration * bag.VIZ_RATE + 1, abs=1)
    t_pt = np.array([t for t, _ in msgs["/vinespray/spray_position"]]) * 1e-9
    k = np.searchsorted(c["t"], t_pt - 1e-9)
    np.testing.assert_allclose(t_pt, c["t"][k], atol=1e-9)
    xyz = np.array([[m.point.x, m.point.y, m.point.z] for _, m in msgs[POINTS[0]]])
    np.testing.assert_array_equal(xyz, c["p_spray_meas"][k])
    # values and stamps, message by message
    stamps = np.array([t for t, _ in msgs["/joint_states"]]) * 1e-9
    np.testing.assert_allclose(stamps, c["t"], atol=1e-9)
    q = np.array([m.position for _, m in msgs["/joint_states"]])
    np.testing.assert_array_equal(q, c["q_true"])
    assert list(msgs["/joint_states"][0][1].name) == [f"joint_{i}" for i in range(1, 8)]
    qdot = np.array([m.data for _, m in msgs["/joint_group_velocity_controller/command"]])
    np.testing.assert_array_equal(qdot, c["qdot_cmd"])
    v = np.array([m.linear.x for _, m in msgs["/cmd_vel"]])
    np.testing.assert_array_equal(v, c["v_base_cmd"])
    pump = np.array([m.data for _, m in msgs["/pump"]])
    np.testing.assert_array_equal(pump, c["pump"] > 0.5)
    odom = msgs["/odom"][5][1]
    assert odom.pose.pose.position.x == c["p_base_true"][5]
    assert odom.twist.twist.linear.x == c["v_base_true"][5]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    # the foliage band: one closed outline per segment, in the canopy plane
    markers = msgs["/vinespray/foliage"][0][1].markers
    assert len(markers) == len(run.row.segments)
    pts = markers[0].points
    seg = run.row.segments[0]
    assert (pts[0].x, pts[0].z) == (pts[-1].x, pts[-1].z) == (seg.x[0], seg.lower[0])
    assert {p.y for p in pts} == {run.config.robot.canopy_y}


def test_plan_path_is_the_planned_spray_positions_ahead(run: RunLog, bags: list[Path]) -> None:
    """Without recorded plans, each /vinespray/plan path is p_S* over the next MPC horizon."""
    c = run.columns
    mpc = run.config.mpc
    for t_ns, path in _ros1_messages(bags[0])["/vinespray/plan"]:
        t = t_ns * 1e-9
        xz = np.array([[p.pose.position.x, p.pose.position.z] for p in path.poses])
        assert path.header.frame_id == "odom"
        assert {p.pose.position.y for p in path.poses} == {run.config.robot.canopy_y}
        expected = []
        for j in range(mpc.horizon + 1):  # the step at or after each MPC step ahead
            k = int(np.searchsorted(c["t"], t + j * mpc.dt - 1e-9))
            if k < c["t"].size and np.isfinite(c["p_star"][k]).all():
                expected.append(c["p_star"][k])
        np.testing.assert_array_equal(xz, np.array(expected).reshape(-1, 2))


def test_recorded_plans_are_written_as_given(run: RunLog, tmp_path: Path) -> None:
    plans = [(0.5, np.array([[1.0, 0.6], [1.1, 0.7]])), (1.25, np.array([[2.0, 0.8]]))]
    path = bag.write_ros1_bag(run, tmp_path / "run.bag", plans=plans)
    got = _ros1_messages(path)["/vinespray/plan"]
    assert [t for t, _ in got] == [500_000_000, 1_250_000_000]
    xz = [[(p.pose.position.x, p.pose.position.z) for p in m.poses] for _, m in got]
    assert xz == [[(1.0, 0.6), (1.1, 0.7)], [(2.0, 0.8)]]


def test_files_are_compressed_and_progress_is_reported(run: RunLog, bags: list[Path]) -> None:
    data = bags[0].read_bytes()  # each chunk record's header names its compression
    assert b"compression=bz2" in data and b"compression=none" not in data
    mcap_reader = pytest.importorskip("mcap.reader", reason="needs the mcap library")
    with open(bags[1], "rb") as fh:
        summary = mcap_reader.make_reader(fh).get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    # the progress goes up from 0 to 1 in small steps
    assert PROGRESS[-1] == 1.0 and PROGRESS == sorted(PROGRESS)
    assert len(PROGRESS) >= 50 and np.diff(PROGRESS).max() <= 0.05


def test_start_time_shifts_every_stamp(run: RunLog, tmp_path: Path) -> None:
    start = 1_700_000_000.25  # [s] a wall-clock ROS time
    path = bag.write_ros1_bag(run, tmp_path / "run.bag", start_time=start)
    msgs = _ros1_messages(path)
    t_ns, first = msgs["/odom"][3]
    expected_ns = 1_700_000_000_250_000_000 + round(run.columns["t"][3] * 1e9)
    assert t_ns == expected_ns
    stamp = first.header.stamp
    assert stamp.sec * 1_000_000_000 + stamp.nanosec == expected_ns


def test_diagnostics_follow_the_status(run: RunLog, bags: list[Path]) -> None:
    msgs = _ros1_messages(bags[0])["/diagnostics"]
    times = np.array([t for t, _ in msgs]) * 1e-9
    entries = [m.status[0] for _, m in msgs]
    # every status change of the run is logged at its time, with its reason
    assert len(run.events) >= 3  # stopping, stopped, running again
    for t_event, status_enum, _fault, reason in run.events:
        status = status_enum.value
        i = int(np.argmin(np.abs(times - t_event)))
        assert abs(times[i] - t_event) < 1e-9
        values = {kv.key: kv.value for kv in entries[i].values}
        assert (values["status"], values["reason"]) == (status, reason)
    stopping = [e for e in entries if {kv.key: kv.value for kv in e.values}["status"] == "stopping"]
    assert stopping and all(e.level == 2 for e in stopping)  # ERROR
    assert "stop requested" in stopping[0].message
    # and at least every 1 / STATUS_RATE in between
    dt, period = run.config.controller.control_dt, 1.0 / bag.STATUS_RATE
    assert np.diff(times).max() <= period + dt + 1e-9
    assert times[-1] >= run.columns["t"][-1] - period - dt
    assert Status.STOPPED.value in {e.status.value for e in run.events}


def test_mcap_read_by_the_mcap_library(run: RunLog, bags: list[Path]) -> None:
    reader_mod = pytest.importorskip("mcap.reader", reason="needs the mcap library")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    counts: dict[str, int] = {}
    q = []
    with open(bags[1], "rb") as fh:
        reader = reader_mod.make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.id: s for s in summary.schemas.values()}
        channels = {ch.topic: ch for ch in summary.channels.values()}
        assert set(channels) == set(bag.TYPES)
        for topic, ch in channels.items():
            assert ch.message_encoding == "cdr"
            schema = schemas[ch.schema_id]
            assert schema.encoding == "ros2msg"
            assert schema.name == bag.TYPES[topic]
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/joint_states":
                msg = ts.deserialize_cdr(message.data, "sensor_msgs/msg/JointState")
                assert message.log_time == round(msg.header.stamp.sec * 1e9) + int(
                    msg.header.stamp.nanosec
                )
                q.append(msg.position)
    n = run.columns["t"].size
    assert all(counts[topic] == n for topic in PER_STEP)
    assert counts["/vinespray/plan"] > 0
    np.testing.assert_array_equal(np.array(q), run.columns["q_true"])


def test_mcap_read_by_rosbags(run: RunLog, bags: list[Path]) -> None:
    from rosbags.rosbag2 import Reader

    try:
        reader = Reader(bags[1])
    except Exception as exc:  # rosbags < 0.11 reads rosbag2 directories only
        pytest.skip(f"this rosbags cannot open a bare .mcap file: {exc}")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    v = []
    with reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _, raw in reader.messages():
            if conn.topic == "/cmd_vel":
                v.append(ts.deserialize_cdr(raw, conn.msgtype).linear.x)
    n = run.columns["t"].size
    assert all(counts[topic] == n for topic in PER_STEP)
    np.testing.assert_array_equal(np.array(v), run.columns["v_base_cmd"])


def _debian_rosbag_available() -> bool:
    if not DEBIAN_PYTHON.exists():
        return False
    probe = subprocess.run(
        [str(DEBIAN_PYTHON), "-c", "import rosbag, sensor_msgs.msg"],
        capture_output=True,
        check=False,
    )
    return probe.returncode == 0


needs_rosbag = pytest.mark.skipif(
    not _debian_rosbag_available(),
    reason="Debian's rosbag (python3-rosbag, tools/install-ros.sh) is not installed",
)

READ_WITH_ROSBAG = """
import json, sys
import rosbag
from sensor_msgs.msg import JointState
from nav_msgs.msg import Odometry
with rosbag.Bag(sys.argv[1]) as b:
    info = b.get_type_and_topic_info()
    topics = {t: [v.msg_type, v.message_count] for t, v in info.topics.items()}
    first = next(b.read_messages(topics=["/joint_states"]))[1]
    odom = next(b.read_messages(topics=["/odom"]))[1]
    md5 = {"JointState": [first._md5sum, JointState._md5sum],
           "Odometry": [odom._md5sum, Odometry._md5sum]}
    print(json.dumps({"topics": topics, "q0": list(first.position), "md5": md5,
                      "start": b.get_start_time(), "end": b.get_end_time()}))
"""


@needs_rosbag
def test_debian_rosbag_reads_the_bag(run: RunLog, bags: list[Path]) -> None:
    out = subprocess.run(
        [str(DEBIAN_PYTHON), "-c", READ_WITH_ROSBAG, str(bags[0])],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    got = json.loads(out.stdout)
    n = run.columns["t"].size
    for topic in PER_STEP:
        assert got["topics"][topic][1] == n
    assert got["topics"]["/joint_states"][0] == "sensor_msgs/JointState"
    assert got["topics"]["/cmd_vel"][0] == "geometry_msgs/Twist"
    assert got["topics"]["/diagnostics"][0] == "diagnostic_msgs/DiagnosticArray"
    # the bag's definitions are ROS's own standard messages (same MD5 as Debian's)
    for ours, debian in got["md5"].values():
        assert ours == debian
    assert got["q0"] == run.columns["q_true"][0].tolist()
    assert got["start"] == pytest.approx(run.columns["t"][0])
    assert got["end"] == pytest.approx(run.columns["t"][-1])


@pytest.mark.skipif(shutil.which("rosbag") is None, reason="the rosbag command is not installed")
def test_rosbag_info_command(bags: list[Path]) -> None:
    out = subprocess.run(
        ["rosbag", "info", "--yaml", str(bags[0])],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    import yaml

    info = yaml.safe_load(out.stdout)
    topics = {t["topic"]: t["messages"] for t in info["topics"]}
    assert set(topics) == set(bag.TYPES)
    assert info["messages"] == sum(topics.values())


def test_a_failed_write_leaves_nothing(
    run: RunLog, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = bag.run_messages

    def broken(r: RunLog, m: object, **kw: float):  # type: ignore[no-untyped-def]
        for i, item in enumerate(original(r, m, **kw)):  # type: ignore[arg-type]
            if i == 500:
                raise RuntimeError("disk full")
            yield item

    monkeypatch.setattr(bag, "run_messages", broken)
    (tmp_path / "run.bag").write_bytes(b"previous")
    with pytest.raises(RuntimeError, match="disk full"):
        bag.write_bags(run, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.bag"]
    assert (tmp_path / "run.bag").read_bytes() == b"previous"
