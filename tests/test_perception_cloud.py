"""Point cloud files: every format, the transform, bad input, a fuzzed XYZ parser."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vinespray.perception.cloud import (
    CloudError,
    parse_xyz,
    read_cloud,
    read_transform,
    write_ply,
)

PTS = np.random.default_rng(0).uniform([0, 0, 0], [3, 2, 2], (500, 3))


def test_ply_binary_and_ascii(tmp_path):
    for binary in (True, False):
        path = tmp_path / f"c{binary}.ply"
        write_ply(path, PTS, binary=binary)
        np.testing.assert_allclose(read_cloud(path), PTS, atol=1e-6)


def _write_las(path):
    """``PTS`` as a LAS or LAZ file (by the suffix), millimetre scale."""
    laspy = pytest.importorskip("laspy")
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = PTS[:, 0], PTS[:, 1], PTS[:, 2]
    las.write(str(path))


def test_las_and_laz(tmp_path):
    for suffix in (".las", ".laz"):
        path = tmp_path / f"c{suffix}"
        _write_las(path)
        np.testing.assert_allclose(read_cloud(path), PTS, atol=1e-3)


def test_pcd_ascii_and_binary(tmp_path):
    from pypcd4 import Encoding, PointCloud

    pc = PointCloud.from_xyz_points(PTS.astype(np.float32))
    for enc in (Encoding.ASCII, Encoding.BINARY, Encoding.BINARY_COMPRESSED):
        path = tmp_path / f"c_{enc.value}.pcd"
        pc.save(path, encoding=enc)
        np.testing.assert_allclose(read_cloud(path), PTS, atol=1e-5)


def test_xyz_text_whitespace_commas_comments(tmp_path):
    text = "# a scan\n\n" + "".join(
        f"{x} {y}\t{z}\n" if i % 2 else f"{x},{y},{z} # a comment\n"
        for i, (x, y, z) in enumerate(PTS)
    )
    (tmp_path / "c.xyz").write_text(text)
    np.testing.assert_allclose(read_cloud(tmp_path / "c.xyz"), PTS)


def test_scan_folder_and_transform(tmp_path):
    write_ply(tmp_path / "scan" / "cloud.ply", PTS)
    m = np.eye(4)
    m[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    m[:3, 3] = [1.0, 2.0, 3.0]
    (tmp_path / "t.txt").write_text("\n".join(" ".join(map(str, r)) for r in m) + "\n")
    got = read_cloud(tmp_path / "scan", transform=tmp_path / "t.txt")
    np.testing.assert_allclose(got, PTS @ m[:3, :3].T + m[:3, 3], atol=1e-6)
    np.testing.assert_array_equal(read_transform(tmp_path / "t.txt"), m)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n", "four lines of four numbers"),
        ("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "not a proper rotation"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "must be 0 0 0 1"),
        ("1 0 0 a\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "matrix of numbers"),
    ],
)
def test_bad_transform(tmp_path, text, message):
    (tmp_path / "t.txt").write_text(text)
    with pytest.raises(CloudError, match=message):
        read_transform(tmp_path / "t.txt")


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("e.xyz", "# nothing\n", "no points"),
        ("n.xyz", "0 1 2\n1 nan 2\n", "NaN"),
        ("mm.xyz", "0 860 500\n15000 900 1800\n", "millimetres"),
        ("bad.xyz", "0 1 2\n1 2\n", "line 2: has 2 value"),
        ("bad2.xyz", "0 1 2\n1 x 2\n", "line 2: y = 'x': expected a number"),
        ("b.ply", "not a ply", "not a readable PLY"),
        ("b.pcd", "garbage", "not a readable PCD"),
        ("b.las", "garbage", "not a readable LAS"),
        ("b.xyz", b"\xff\xfe\x00", "not UTF-8"),
        ("c.obj", "v 1 2 3", "unknown point cloud type"),
    ],
)
def test_bad_files_get_one_line_errors(tmp_path, name, content, message):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(CloudError, match=message) as info:
        read_cloud(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(CloudError, match="no such file"):
        read_cloud(tmp_path / "none.ply")
    with pytest.raises(CloudError, match="not a scan folder"):
        read_cloud(tmp_path)


number = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(number, number, number), min_size=1, max_size=30),
    st.sampled_from([" ", "\t", ",", " , ", "  "]),
    st.booleans(),
)
def test_fuzz_xyz_round_trip(points, sep, comments):
    lines = [sep.join(repr(v) for v in p) for p in points]
    if comments:
        lines = ["# header", *[f"{ln} # c" for ln in lines], ""]
    got = parse_xyz("\n".join(lines))
    np.testing.assert_array_equal(got, np.array(points, dtype=float))


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_fuzz_xyz_never_crashes(text):
    try:
        out = parse_xyz(text)
    except CloudError as exc:
        assert "\n" not in str(exc)
    else:
        assert out.ndim == 2 and out.shape[1] == 3


# ------------------------------------------------------------------- each file is read once


def _write_every_format(tmp_path):
    """The paths of ``PTS`` in each binary format and as XYZ text."""
    from pypcd4 import Encoding, PointCloud

    paths = []
    for binary in (True, False):
        paths.append(tmp_path / f"c{binary}.ply")
        write_ply(paths[-1], PTS, binary=binary)
    pc = PointCloud.from_xyz_points(PTS.astype(np.float32))
    for enc in (Encoding.ASCII, Encoding.BINARY, Encoding.BINARY_COMPRESSED):
        paths.append(tmp_path / f"c_{enc.value}.pcd")
        pc.save(paths[-1], encoding=enc)
    for suffix in (".las", ".laz"):
        paths.append(tmp_path / f"c{suffix}")
        _write_las(paths[-1])
    paths.append(tmp_path / "c.xyz")
    paths[-1].write_text("".join(f"{x} {y} {z}\n" for x, y, z in PTS))
    return paths


def test_each_cloud_file_is_opened_once(tmp_path, monkeypatch):
    """The readers hand the library the file they opened: no second read of the same file
    (the errors' check and the library's read were two)."""
    import builtins
    import io

    paths = _write_every_format(tmp_path)
    opened: list[str] = []
    real_open = builtins.open

    def spy_open(file, *args, **kwargs):
        opened.append(str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", spy_open)
    monkeypatch.setattr(io, "open", spy_open)  # what pathlib's read_bytes opens with
    for path in paths:
        opened.clear()
        got = read_cloud(path)
        assert opened.count(str(path)) == 1, (path.name, opened)
        np.testing.assert_allclose(got, PTS, atol=1e-3)


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".las", ".xyz"])
def test_unreadable_and_folder_errors_are_unchanged(tmp_path, suffix):
    """Opening the file for the library gives the one-line errors reading its bytes gave."""
    with pytest.raises(CloudError, match=rf"^{tmp_path / ('none' + suffix)}: no such file$"):
        read_cloud(tmp_path / f"none{suffix}")
    (tmp_path / "a_file").write_text("")
    inside = tmp_path / "a_file" / f"c{suffix}"
    with pytest.raises(CloudError, match=rf"^{inside}: cannot read: Not a directory$"):
        read_cloud(inside)


# ------------------------------------------------------------ text files: io_util.read_text


@pytest.mark.parametrize("read", [read_cloud, read_transform], ids=["xyz", "transform"])
def test_non_utf8_text_is_one_line_naming_the_byte(tmp_path, read):
    path = tmp_path / "t.xyz"
    path.write_bytes(b"0 1 2\n1 2 \xff\n")
    with pytest.raises(CloudError) as info:
        read(path)
    assert str(info.value) == f"{path}: byte 10: not UTF-8 text"


def test_text_files_may_start_with_a_byte_order_mark(tmp_path):
    (tmp_path / "c.xyz").write_bytes(b"\xef\xbb\xbf0 1 2\n3 4 5\n")
    np.testing.assert_array_equal(read_cloud(tmp_path / "c.xyz"), [[0, 1, 2], [3, 4, 5]])
    (tmp_path / "t.txt").write_bytes(b"\xef\xbb\xbf" + b"1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    np.testing.assert_array_equal(read_transform(tmp_path / "t.txt"), np.eye(4))


def test_missing_or_folder_transform_is_named(tmp_path):
    with pytest.raises(CloudError, match=r": no such transform file$"):
        read_transform(tmp_path / "none.txt")
    with pytest.raises(CloudError, match=r": is a folder, not a transform file$"):
        read_transform(tmp_path)
