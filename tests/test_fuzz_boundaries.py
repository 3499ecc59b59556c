"""Fuzzed readers the other fuzz tests do not reach: binary PLY and PCD headers and bodies,
transform files and run logs. Each gives its result or its one-line error, nothing else."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vinespray.errors import VinesprayError

FUZZ = settings(
    max_examples=int(os.environ.get("VINESPRAY_FUZZ_EXAMPLES", "120")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

PLY_TYPES = ["float", "double", "uchar", "int", "short", "float32", "int8", "uint", "junk"]
counts = st.one_of(st.integers(-3, 40), st.just(10**12), st.text(max_size=4))


def _assert_cloud_or_one_line(path: Path) -> None:
    from vinespray.perception.cloud import CloudError, read_points

    try:
        points = read_points(path)
    except CloudError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
    else:
        assert points.ndim == 2 and points.shape[1] == 3 and points.dtype == np.float64


@FUZZ
@given(
    fmt=st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian", "nonsense"]),
    count=counts,
    props=st.lists(
        st.tuples(st.sampled_from(["x", "y", "z", "w", "x"]), st.sampled_from(PLY_TYPES)),
        max_size=5,
    ),
    listprop=st.booleans(),
    body=st.binary(max_size=300) | st.text(max_size=300).map(str.encode),
)
def test_fuzzed_ply_gives_points_or_one_line(
    tmp_path: Path,
    fmt: str,
    count: object,
    props: list[tuple[str, str]],
    listprop: bool,
    body: bytes,
) -> None:
    lines = ["ply", f"format {fmt} 1.0", f"element vertex {count}"]
    for name, kind in props:
        lines.append(
            f"property list uchar {kind} {name}" if listprop else f"property {kind} {name}"
        )
    lines.append("end_header")
    path = tmp_path / "c.ply"
    path.write_bytes(("\n".join(lines) + "\n").encode() + body)
    _assert_cloud_or_one_line(path)


@FUZZ
@given(
    fields=st.sampled_from(["x y z", "x y", "x y z rgb", "a b c", "", "x x z"]),
    size=st.sampled_from(["4 4 4", "8 8 8", "4 4", "0 0 0", "4 4 4 4", "x"]),
    kind=st.sampled_from(["F F F", "I I I", "U U U", "F F", "Q Q Q", "F F F F"]),
    count=st.sampled_from(["1 1 1", "2 1 1", "0 0 0", "1 1 1 1"]),
    width=counts,
    height=st.sampled_from([1, 0, 2, -1]),
    points=counts,
    data=st.sampled_from(["ascii", "binary", "binary_compressed", "other"]),
    body=st.binary(max_size=300) | st.text(max_size=300).map(str.encode),
)
def test_fuzzed_pcd_gives_points_or_one_line(
    tmp_path: Path,
    fields: str,
    size: str,
    kind: str,
    count: str,
    width: object,
    height: int,
    points: object,
    data: str,
    body: bytes,
) -> None:
    header = (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {kind}\nCOUNT {count}\n"
        f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n"
    )
    path = tmp_path / "c.pcd"
    path.write_bytes(header.encode() + body)
    _assert_cloud_or_one_line(path)


cell = st.one_of(
    st.sampled_from(["0", "1", "-1", "nan", "inf", "1e308", "0x1", "1_0", "", "a", "1,2"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@FUZZ
@given(rows=st.lists(st.lists(cell, max_size=5), max_size=6), sep=st.sampled_from([" ", ",", "\t"]))
def test_fuzzed_transform_gives_a_rigid_matrix_or_one_line(
    tmp_path: Path, rows: list[list[str]], sep: str
) -> None:
    from vinespray.perception.cloud import CloudError, read_transform

    path = tmp_path / "T.txt"
    path.write_text("\n".join(sep.join(r) for r in rows) + "\n")
    try:
        m = read_transform(path)
    except CloudError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
    else:
        assert m.shape == (4, 4) and np.isfinite(m).all()
        assert np.allclose(m[:3, :3].T @ m[:3, :3], np.eye(3), atol=1e-6)


# -------------------------------------------------------------------------------- run logs

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 10**20) | st.floats() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)
META_KEYS = ["version", "finished", "source", "wall_time_s", "extra", "events", "other"]
EVENT_KEYS = ["t", "status", "fault", "reason"]


@FUZZ
@given(
    key=st.sampled_from(META_KEYS + [f"events[0].{k}" for k in EVENT_KEYS]),
    value=json_values,
)
def test_fuzzed_log_json_gives_its_fields_or_one_line(
    tmp_path: Path, key: str, value: object
) -> None:
    from vinespray.runlog import LogError, _read_meta

    meta = {
        "version": 1,
        "source": "simulation",
        "finished": True,
        "wall_time_s": 1.0,
        "events": [{"t": 0.0, "status": "running", "fault": None, "reason": ""}],
    }
    if key.startswith("events[0]."):
        meta["events"][0][key.split(".")[1]] = value  # type: ignore[index]
    else:
        meta[key] = value
    path = tmp_path / "log.json"
    path.write_text(json.dumps(meta))
    try:
        out = _read_meta(path)
    except LogError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
    else:
        assert isinstance(out["finished"], bool) and isinstance(out["extra"], dict)
        assert all(np.isfinite(e.t) for e in out["events"])


@FUZZ
@given(
    cells=st.lists(
        st.tuples(
            st.integers(0, 9), st.sampled_from(["t", "tau", "status", "pump", "q_meas_1"]), cell
        ),
        max_size=4,
    ),
    cut=st.integers(0, 2000),
)
def test_fuzzed_trajectory_gives_columns_or_one_line(
    tmp_path: Path, cells: list[tuple[int, str, str]], cut: int
) -> None:
    from vinespray.runlog import COLUMNS, LogError, _check_columns, _read_trajectory, _unflatten
    from vinespray.trajectory_csv import write_trajectory_csv

    k = 10
    columns = {n: np.zeros(k) if w == 1 else np.zeros((k, w)) for n, w in COLUMNS.items()}
    columns["t"] = columns["tau"] = 0.01 * np.arange(k)
    path = tmp_path / "trajectory.csv"
    write_trajectory_csv(columns, path)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    for step, name, value in cells:
        row = lines[step + 1].split(",")
        row[header.index(name)] = value
        lines[step + 1] = ",".join(row)
    text = "\n".join(lines) + "\n"
    path.write_text(text[: len(text) - cut] if cut < len(text) else "")
    try:
        flat = _read_trajectory(path)
        out = _unflatten(flat, path)
        _check_columns(out, path)
    except LogError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
    except VinesprayError:
        raise
    else:
        assert np.isfinite(out["t"]).all() and (np.diff(out["t"]) > 0).all()
        assert set(np.unique(out["status"])) <= set(range(5))


def test_the_fuzzed_readers_reach_good_input(tmp_path: Path) -> None:
    """The strategies can make a readable PLY (so the fuzz is not all errors)."""
    from vinespray.perception.cloud import read_points

    path = tmp_path / "c.ply"
    path.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n1 2 3\n"
    )
    assert read_points(path).tolist() == [[1.0, 2.0, 3.0]]


# ------------------------------------------------------------------------- the editor's API

path_texts = st.one_of(
    st.text(max_size=30),
    st.lists(
        st.sampled_from(
            [
                "..",
                ".",
                "a",
                "b.yaml",
                "r.csv",
                "",
                "~",
                "/",
                "\\",
                "C:",
                "%2e%2e",
                "link",
                "x\x00y",
                "a" * 300,
            ]
        ),
        max_size=5,
    ).map("/".join),
)
bodies = st.one_of(
    st.none(),
    json_values,
    st.fixed_dictionaries({"path": path_texts | json_values}),
    st.fixed_dictionaries({"out": path_texts | json_values}),
)


@FUZZ
@given(call=st.sampled_from(["/api/open", "/api/save", "/api/simulate"]), body=bodies)
def test_fuzzed_editor_calls_answer_one_line_and_stay_in_the_folder(
    tmp_path_factory: pytest.TempPathFactory, call: str, body: object
) -> None:
    from starlette.testclient import TestClient

    from vinespray.row.io import load_row
    from vinespray.web.app import create_app
    from vinespray.web.jobs import Jobs
    from vinespray.web.session import EditorSession

    base = tmp_path_factory.mktemp("fuzz")
    root = base / "work"
    root.mkdir()
    data = Path(__file__).resolve().with_name("data") / "short_row.yaml"
    (root / "b.yaml").write_bytes(data.read_bytes())
    (root / "link").symlink_to(base)  # a link out of the folder
    session = EditorSession(root, row=load_row(root / "b.yaml"), path=root / "b.yaml")
    good = {
        "finished": True,
        "tracking_mm": {"vs_reference": {"rms": {"total": 1.0}}},
        "spray": {"coverage": 0.99},
    }
    jobs = Jobs(runner=lambda *args: good)  # (a good run's metrics: what run_problems reads)
    app = create_app(session, token="t", runs_dir=base / "runs", jobs=jobs)
    client = TestClient(app, headers={"Authorization": "Bearer t"}, raise_server_exceptions=False)
    res = client.post(call, content=json.dumps(body))
    assert res.status_code in (200, 400, 403, 404, 422), res.text
    if res.status_code != 200:
        message = res.json()["error"]
        assert isinstance(message, str) and "\n" not in message
    outside = sorted(p.name for p in base.iterdir())
    assert outside in (["work"], ["runs", "work"]), outside  # nothing written beside the folder
