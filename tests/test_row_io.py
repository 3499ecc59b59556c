"""Row files: the example rows, strict parsing with one-line errors, exact round trips, fuzzing."""

from __future__ import annotations

import importlib.util
import os
import re
import string
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, Phase, find, given, settings
from hypothesis import strategies as st

from vinespray.errors import RowError, VinesprayError
from vinespray.row import Row, load_row, make_segment, parse_row, row_to_mapping, save_row
from vinespray.row.io import check_keys, finite_number, parse_row_yaml, read_row_csv

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ROWS = EXAMPLES / "rows"

DEMO_YAML = """\
name: demo-row
segments:
  - x:     [0.0, 0.6, 1.2, 1.8]
    lower: [0.50, 0.45, 0.45, 0.50]
    upper: [1.20, 1.45, 1.60, 1.30]
  - x:     [3.2, 3.8, 4.4]
    lower: [0.50, 0.50, 0.50]
    upper: [1.00, 1.10, 1.00]
"""

# VINESPRAY_FUZZ_EXAMPLES=5000 for a long fuzzing session
FUZZ = settings(
    max_examples=int(os.environ.get("VINESPRAY_FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def assert_valid(row: Row) -> None:
    """An independent check that ``row`` obeys every rule of the format."""
    assert row.segments
    for seg in row.segments:
        assert seg.x.size >= 2 and seg.x.size == seg.lower.size == seg.upper.size
        assert np.all(np.isfinite(seg.x)) and np.all(np.diff(seg.x) > 0) and seg.x[0] >= 0
        assert np.all(seg.lower >= 0) and np.all(seg.upper > seg.lower)
    for a, b in zip(row.segments, row.segments[1:], strict=False):
        assert b.start > a.end


# ---------------------------------------------------------------------------- example rows


def test_demo_row_file_is_the_documented_example():
    row = load_row(ROWS / "demo_row.yaml")
    assert row.name == "demo-row"
    assert row == parse_row(yaml.safe_load(DEMO_YAML))
    np.testing.assert_array_equal(row.segments[1].upper, [1.0, 1.1, 1.0])


def test_paper_row_has_the_shape_the_demo_needs():
    row = load_row(ROWS / "paper_row.yaml")
    assert 5 <= len(row.segments) <= 7
    assert 12.0 <= row.length <= 16.0
    gaps = [b - a for a, b in row.gaps()]
    assert all(0.5 <= g <= 1.5 for g in gaps)
    assert row.z_min >= 0.35 and row.z_max <= 1.70
    tops = [float(s.upper.max()) for s in row.segments]
    assert 1.65 <= max(tops) <= 1.70
    assert max(tops) - min(tops) > 0.3  # vines of clearly different heights


def test_paper_row_csv_is_the_same_row():
    assert load_row(ROWS / "paper_row.csv") == load_row(ROWS / "paper_row.yaml")


def test_short_and_long_rows():
    short = load_row(Path(__file__).resolve().with_name("data") / "short_row.yaml")
    assert 1 <= len(short.segments) <= 2 and 2.0 <= short.length <= 3.0
    long = load_row(ROWS / "long_row_50m.yaml")
    assert long.end == 50.0 and long.length > 49.0 and len(long.segments) >= 10
    assert long.z_min >= 0.35 and long.z_max <= 1.70
    assert len(long.gaps()) == len(long.segments) - 1


def test_long_row_file_is_what_the_script_generates():
    spec = importlib.util.spec_from_file_location("make_long_row", EXAMPLES / "make_long_row.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.make_long_row(50) == load_row(ROWS / "long_row_50m.yaml")
    assert module.make_long_row(50) == module.make_long_row(50)
    assert module.make_long_row(7) != module.make_long_row(50)


@pytest.mark.parametrize("path", sorted(ROWS.iterdir()), ids=lambda p: p.name)
def test_every_example_row_has_a_comment_header_and_loads(path):
    assert path.read_text(encoding="utf-8").startswith("# vinespray row file: ")
    assert_valid(load_row(path))


# ------------------------------------------------------------------------------- YAML errors


def test_error_message_names_file_segment_field_index_and_value(tmp_path, monkeypatch):
    write(tmp_path, "rows/a.yaml", DEMO_YAML.replace("[1.00, 1.10, 1.00]", "[1.00, 1.10, 0.4]"))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RowError) as info:
        load_row("rows/a.yaml")
    assert (
        str(info.value)
        == "rows/a.yaml: segments[1].upper[2] = 0.4: must be greater than lower = 0.5"
    )


def _seg(**fields: str) -> str:
    values = {"x": "[0.0, 1.0]", "lower": "[0.5, 0.5]", "upper": "[1.0, 1.2]", **fields}
    return "segments:\n  - " + "\n    ".join(f"{k}: {v}" for k, v in values.items()) + "\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "colour: red\n" + _seg(),
            "colour: unknown key (known keys: version, name, canopy_y, segments)",
        ),
        (_seg(width="1"), "segments[0].width: unknown key (known keys: x, lower, upper)"),
        ("name: r\n", "segments: missing"),
        ("segments: []\n", "segments: empty"),
        ("segments: {x: 1}\n", "segments = a mapping of 1 keys: expected a list of segments"),
        ("segments: [3]\n", "segments[0] = 3: expected a mapping with x, lower, upper"),
        ("segments:\n  - {x: [0, 1], lower: [0.5, 0.5]}\n", "segments[0].upper: missing"),
        (_seg(upper="[1.0, true]"), "segments[0].upper[1] = True: expected a number"),
        (_seg(lower="[0.5, '0.6']"), "segments[0].lower[1] = '0.6': expected a number"),
        (_seg(lower="[0.5, yes]"), "segments[0].lower[1] = True: expected a number"),
        (_seg(x="[0.0, .nan]"), "segments[0].x[1] = nan: must be a finite number"),
        (_seg(upper="[.inf, 1.0]"), "segments[0].upper[0] = inf: must be a finite number"),
        (_seg(x="[0.0, 1" + "0" * 400 + "]"), "segments[0].x[1] = a very large integer: must be"),
        (_seg(x="[0.0, 2020-01-02]"), "segments[0].x[1] = datetime.date(2020, 1, 2): expected"),
        (_seg(x="[0.0, null]"), "segments[0].x[1] = None: expected a number"),
        (_seg(x="0.5"), "segments[0].x = 0.5: expected a list of numbers"),
        (_seg(x="[-1.0, 1.0]"), "segments[0].x[0] = -1.0: must be >= 0"),
        (_seg(lower="[-0.1, 0.5]"), "segments[0].lower[0] = -0.1: must be >= 0"),
        (_seg(upper="[0.4, 1.2]"), "segments[0].upper[0] = 0.4: must be greater than lower"),
        (_seg(x="[1.0, 1.0]"), "segments[0].x[1] = 1.0: must be greater than x[0] = 1.0"),
        (_seg(x="[0.0]", lower="[0.5]", upper="[1.0]"), "segments[0].x: has 1 point(s)"),
        (_seg(lower="[0.5, 0.5, 0.5]"), "segments[0].lower: has 3 values, x has 2"),
        (
            _seg() + "  - {x: [0.5, 2.0], lower: [0.5, 0.5], upper: [1, 1]}\n",
            "segments[1].x[0] = 0.5: overlaps segment 0, which ends at x = 1.0",
        ),
        ("version: 2\n" + _seg(), "version = 2: unsupported row file version"),
        ("version: true\n" + _seg(), "version = True: unsupported row file version"),
        ("name: 12\n" + _seg(), "name = 12: expected a string"),
        ("name: a\nname: b\n" + _seg(), "line 2, column 1: invalid YAML: found duplicate key"),
        ("segments: [\n", "invalid YAML: "),
        ("segments: {x: [0, 1]\n", "invalid YAML: "),
        ("x: 2020-13-45\n", "invalid YAML: month must be in 1..12"),
        ("- 1\n- 2\n", "expected a mapping with a 'segments' list, got a list of 2 items"),
        ("just text\n", "expected a mapping with a 'segments' list, got 'just text'"),
        ("", "empty row file"),
        ("# only a comment\n", "empty row file"),
        ("--- {}\n--- {}\n", "invalid YAML: "),
        ("[" * 1000 + "]" * 1000, "invalid YAML: nested too deeply"),
    ],
)
def test_yaml_errors_are_one_line_and_name_the_place(tmp_path, text, message):
    path = write(tmp_path, "row.yaml", text)
    with pytest.raises(RowError) as info:
        load_row(path)
    text_of_error = str(info.value)
    assert text_of_error.startswith(f"{path}: ")
    assert message in text_of_error
    assert "\n" not in text_of_error


def test_yaml_accepts_optional_keys_ints_and_yaml12_floats(tmp_path):
    text = "version: 1\nname:\n" + _seg(x="[0, 1e-1]", lower="[0.5, 5.0e-1]", upper="[1, 2]")
    row = load_row(write(tmp_path, "r.yml", text))
    assert row.name == ""
    np.testing.assert_array_equal(row.segments[0].x, [0.0, 0.1])
    np.testing.assert_array_equal(row.segments[0].upper, [1.0, 2.0])


def test_parse_row_takes_a_mapping_and_numpy_arrays():
    data = {"segments": [{"x": np.array([0.0, 1.0]), "lower": (0.5, 0.5), "upper": [1, 1.5]}]}
    row = parse_row(data, source="gui")
    assert row.source == "gui" and row.segments[0].upper[1] == 1.5
    with pytest.raises(RowError, match=r"^gui: segments\[0\]\.x\[0\] = True: expected a number$"):
        parse_row(
            {"segments": [{"x": [True, 1.0], "lower": [0, 0], "upper": [1, 1]}]}, source="gui"
        )


def test_shared_number_and_key_checks_raise_the_given_error():
    """finite_number and check_keys serve other strict readers (block files) too: RowError by
    default, the caller's error class when given, the same one-line message either way."""

    class OtherError(VinesprayError):
        pass

    assert finite_number(np.float32(0.5), "f") == 0.5 and finite_number(3, "f") == 3.0
    for error in (RowError, OtherError):
        with pytest.raises(error, match=r"^b\.yaml: f = True: expected a number$"):
            finite_number(True, "b.yaml: f", error=error)
        with pytest.raises(error, match=r"^f = -inf: must be a finite number$"):
            finite_number(float("-inf"), "f", error=error)
        with pytest.raises(error, match=r"^f = a very large integer: must be a finite number$"):
            finite_number(10**400, "f", error=error)
        with pytest.raises(error, match=r"^b\.yaml: v\.3: unknown key \(known keys: a, b\)$"):
            check_keys({"a": 1, 3: 2}, ("a", "b"), "b.yaml: v.", error=error)
    check_keys({"b": 1}, ("a", "b"), "")
    with pytest.raises(RowError, match=r"^c: unknown key"):
        check_keys({"c": 1}, ("a",), "")


@pytest.mark.parametrize("kind", ["missing", "directory", "plain_directory", "not_utf8", "suffix"])
def test_file_problems_are_row_errors_with_the_path(tmp_path, kind):
    if kind == "missing":
        path, what = tmp_path / "nope.yaml", "no such row file"
    elif kind in ("directory", "plain_directory"):  # (a folder without a suffix, too)
        path = tmp_path / ("dir.yaml" if kind == "directory" else "rows")
        what = "is a folder"
        path.mkdir()
    elif kind == "not_utf8":
        path, what = write(tmp_path, "bad.yaml", b"name: \xff\xfe\n"), "not UTF-8"
    else:
        path, what = write(tmp_path, "row.txt", DEMO_YAML), "unknown row file type '.txt'"
    with pytest.raises(RowError) as info:
        load_row(path)
    assert str(info.value).startswith(f"{path}: ") and what in str(info.value)


# -------------------------------------------------------------------------------- CSV errors

CSV_OK = "segment,x,lower,upper\n0,0.0,0.5,1.0\n0,1.0,0.5,1.2\n1,2.0,0.4,1.0\n1,3.0,0.4,1.1\n"


def test_csv_reads_comments_blank_lines_crlf_bom_and_name(tmp_path):
    text = "# a comment\n\n# name:  two words \r\nsegment, x, lower, upper\r\n" + CSV_OK.split(
        "\n", 1
    )[1].replace("\n", "\r\n")
    row = load_row(write(tmp_path, "r.csv", b"\xef\xbb\xbf" + text.encode()))
    assert row.name == " two words "
    assert len(row.segments) == 2
    np.testing.assert_array_equal(row.segments[1].upper, [1.0, 1.1])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no header line segment,x,lower,upper"),
        ("# nothing\n", "no header line"),
        ("x,lower,upper\n0,1,2\n", "line 1: header = 'x,lower,upper': expected segment,x,lower"),
        ("segment,x,lower,upper\n", "no points after the header"),
        (CSV_OK + "1,4.0,0.5\n", "line 6: has 3 values, expected 4"),
        (CSV_OK.replace("1,2.0", "2,2.0"), "line 4: segment = '2': expected 0 or 1"),
        (CSV_OK.replace("0,0.0", "1,0.0"), "line 2: segment = '1': expected 0 (segments"),
        (CSV_OK.replace("1,3.0", "0,3.0"), "line 5: segment = '0': expected 1 or 2"),
        (CSV_OK.replace("1,2.0", "a,2.0"), "line 4: segment = 'a': expected 0 or 1"),
        (CSV_OK.replace("1,2.0", "-1,2.0"), "line 4: segment = '-1': expected"),
        (CSV_OK.replace("0.4,1.1", "0.4,abc"), "line 5: upper = 'abc': expected a number"),
        (CSV_OK.replace("0.4,1.1", "0.4,"), "line 5: upper = '': expected a number"),
        (CSV_OK.replace("0.4,1.1", "0.4,nan"), "line 5: upper = 'nan': must be a finite number"),
        (CSV_OK.replace("0.4,1.1", "0.4,-inf"), "line 5: upper = '-inf': must be a finite"),
        (CSV_OK.replace("0.4,1.1", "0.4,1e999"), "line 5: upper = '1e999': must be a finite"),
        (CSV_OK.replace("0.4,1.1", "0.4,1_1"), "line 5: upper = '1_1': expected a number"),
        (
            CSV_OK.replace("0.4,1.1", "0.4,0.3"),
            "line 5: segments[1].upper[1] = 0.3: must be greater than lower = 0.4",
        ),
        (
            CSV_OK.replace("1,3.0", "1,1.5"),
            "line 5: segments[1].x[1] = 1.5: must be greater than x[0] = 2.0",
        ),
        (CSV_OK.replace("0,0.0,0.5", "0,-1.0,0.5"), "line 2: segments[0].x[0] = -1.0: must be"),
        (CSV_OK + "2,5.0,0.5,1.0\n", "line 6: segments[2] has 1 point, at least 2 are needed"),
        (
            CSV_OK.replace("1,2.0", "1,0.5"),
            "line 4: segments[1].x[0] = 0.5: overlaps segment 0, which ends at x = 1.0",
        ),
        ("# name: a\n# name: b\n" + CSV_OK, "line 2: name given twice (first on line 1)"),
    ],
)
def test_csv_errors_name_the_file_and_line(tmp_path, text, message):
    path = write(tmp_path, "row.csv", text)
    with pytest.raises(RowError) as info:
        load_row(path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_csv_file_problems(tmp_path):
    with pytest.raises(RowError, match="no such row file"):
        read_row_csv(tmp_path / "none.csv")
    with pytest.raises(RowError, match="not UTF-8"):
        load_row(write(tmp_path, "b.csv", b"segment,x,lower,upper\n0,\x80,1,2\n"))


# ------------------------------------------------------------------------- saving, round trip


@st.composite
def rows(draw: st.DrawFn, *, csv_name: bool = False) -> Row:
    """Random valid rows with awkward floats (many digits, tiny and large values)."""
    n_segments = draw(st.integers(1, 4))
    x0 = draw(st.floats(0.0, 50.0))
    segments = []
    for i in range(n_segments):
        n = draw(st.integers(2, 6))
        steps = draw(st.lists(st.floats(1e-3, 5.0), min_size=n - 1, max_size=n - 1))
        x = np.cumsum([x0, *steps])
        lower = np.array(draw(st.lists(st.floats(0.0, 3.0), min_size=n, max_size=n)))
        thick = np.array(draw(st.lists(st.floats(1e-3, 2.0), min_size=n, max_size=n)))
        segments.append(make_segment(x, lower, lower + thick, index=i))
        x0 = float(x[-1]) + draw(st.floats(1e-3, 3.0))
    no_breaks = "\r\n" if csv_name else ""
    alphabet = st.characters(blacklist_categories=("Cs",), blacklist_characters=no_breaks)
    return Row(segments=tuple(segments), name=draw(st.text(alphabet, max_size=12)))


@FUZZ
@given(row=rows(csv_name=True), suffix=st.sampled_from([".yaml", ".yml", ".csv"]))
def test_save_then_load_round_trips_exactly(tmp_path_factory, row, suffix):
    path = tmp_path_factory.mktemp("rt") / f"row{suffix}"
    save_row(row, path, comment="a comment\nover two lines")
    back = load_row(path)
    assert back == row and back.name == row.name
    assert back.source == str(path)


@FUZZ
@given(row=rows())
def test_yaml_round_trips_any_name(tmp_path_factory, row):
    path = tmp_path_factory.mktemp("rt") / "row.yaml"
    save_row(row, path)
    assert load_row(path) == row


def test_row_to_mapping_is_plain_data_and_inverse_of_parse_row():
    row = load_row(ROWS / "paper_row.yaml")
    data = row_to_mapping(row)
    assert data["version"] == 1 and data["name"] == "paper-row"
    assert all(type(v) is float for seg in data["segments"] for v in seg["x"])
    assert parse_row(data) == row
    assert parse_row(yaml.safe_load(yaml.safe_dump(data))) == row


def test_saved_yaml_is_readable_by_plain_pyyaml(tmp_path):
    row = Row(segments=(make_segment([0.0, 1e-5], [1e-7, 0.1 + 0.2], [1e300, 1.0]),))
    save_row(row, tmp_path / "r.yaml")
    data = yaml.safe_load((tmp_path / "r.yaml").read_text(encoding="utf-8"))
    assert data["segments"][0]["x"] == [0.0, 1e-5]
    assert data["segments"][0]["lower"][1] == 0.1 + 0.2


def test_save_problems_leave_existing_files_alone(tmp_path):
    row = load_row(Path(__file__).resolve().with_name("data") / "short_row.yaml")
    with pytest.raises(RowError, match="unknown row file type"):
        save_row(row, tmp_path / "r.json")
    assert not list(tmp_path.iterdir())
    target = tmp_path / "r.csv"
    target.write_text("old", encoding="utf-8")
    two_lines = Row(segments=row.segments, name="a\nb")
    with pytest.raises(RowError, match="must be one line"):
        save_row(two_lines, target)
    with pytest.raises(RowError, match="would read as the row's name"):
        save_row(row, target, comment="name: x")
    bad_text = Row(segments=row.segments, name="\ud800")  # a lone surrogate is not UTF-8
    with pytest.raises(RowError, match="cannot be written as UTF-8"):
        save_row(bad_text, target)
    assert target.read_text(encoding="utf-8") == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]  # no temporary files left


# ---------------------------------------------------------------------------------- fuzzing

_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.dates(),
)
_keys = st.sampled_from(["version", "name", "segments", "x", "lower", "upper", "other", 1])
_yamlish = st.recursive(
    _scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=6), st.dictionaries(_keys, children, max_size=5)
    ),
    max_leaves=40,
)


def _one_in(n: int) -> st.SearchStrategy[bool]:
    return st.sampled_from([True] + [False] * (n - 1))


@st.composite
def _segment_like(draw: st.DrawFn, x0: float) -> dict[object, object]:
    """A mostly plausible segment from ``x0`` (x increasing, upper above lower), with the odd
    wrong value, key or length, so the fuzzing reaches the geometry checks and valid rows."""
    n = draw(st.sampled_from([1, 2, 2, 3, 3, 4]))
    x = [x0]
    for _ in range(n - 1):
        x.append(x[-1] + draw(st.floats(-0.05, 1.0)))
    lower = draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    upper = [v + draw(st.floats(-0.05, 1.0)) for v in lower]
    seg: dict[object, object] = {"x": x, "lower": lower, "upper": upper}
    while draw(_one_in(4)):
        key = draw(st.sampled_from(["x", "lower", "upper"]))
        values = list(seg[key])  # type: ignore[call-overload]
        if values and draw(st.booleans()):
            values[draw(st.integers(0, len(values) - 1))] = draw(_scalars)
        else:
            values.append(draw(st.floats()))
        seg[key] = values
    if draw(_one_in(10)):
        seg[draw(_keys)] = draw(_scalars)
    return seg


@st.composite
def _segments_like(draw: st.DrawFn) -> list[dict[object, object]]:
    x0 = draw(st.floats(-0.1, 2.0))
    segments = []
    for _ in range(draw(st.sampled_from([0, 1, 1, 2, 2, 3]))):
        segments.append(draw(_segment_like(x0)))
        x0 += draw(st.floats(2.0, 5.0))  # a segment spans up to 3 m: they may overlap
    return segments


@st.composite
def _row_like(draw: st.DrawFn) -> dict[str, object]:
    data: dict[str, object] = {"segments": draw(_segments_like())}
    if draw(st.booleans()):
        data["version"] = draw(st.sampled_from([1, 1, 1, 2, True, "1"]))
    if draw(st.booleans()):
        data["name"] = draw(_scalars if draw(_one_in(4)) else st.text())
    return data


def _parse_or_row_error(parse) -> None:
    try:
        row = parse()
    except RowError as exc:
        assert "\n" not in str(exc)
    else:
        assert_valid(row)


@FUZZ
@given(data=st.one_of(_yamlish, _row_like()))
def test_parse_row_fuzz_gives_a_row_or_row_error(data):
    _parse_or_row_error(lambda: parse_row(data, source="fuzz"))


@FUZZ
@given(data=_row_like())
def test_yaml_text_fuzz_gives_a_row_or_row_error(data):
    text = yaml.safe_dump(data, allow_unicode=True)
    _parse_or_row_error(lambda: parse_row_yaml(text, source="fuzz.yaml"))


_yaml_chars = st.sampled_from([*"[]{}:,-#&*!|>'\"%@` \n\t.0123456789abexyz", "\x00", "é"])


@FUZZ
@given(text=st.one_of(st.text(), st.text(_yaml_chars, max_size=80)))
def test_random_text_as_yaml_gives_row_error(text):
    _parse_or_row_error(lambda: parse_row_yaml(text, source="fuzz.yaml"))


_csv_cells = st.sampled_from(
    ["0", "1", "2", "0.5", "1.5", "-1", "nan", "inf", "1e999", "", " ", "x", "1.2.3", "#"]
)
_csv_lines = st.one_of(
    st.lists(_csv_cells, min_size=1, max_size=5).map(",".join),
    st.sampled_from(["segment,x,lower,upper", "# name: r", "", "\r"]),
    st.text(string.printable, max_size=10),
)


@st.composite
def _csv_like(draw: st.DrawFn) -> str:
    """CSV text from plausible segments (see :func:`_segment_like`) mixed with random lines."""
    lines = ["segment,x,lower,upper"] if draw(st.integers(0, 9)) else []
    for i, seg in enumerate(draw(_segments_like())):
        columns = [seg.get(key, []) for key in ("x", "lower", "upper")]
        columns = [c if isinstance(c, list) else [c] for c in columns]
        for j in range(max(map(len, columns))):
            cells = [str(c[j]) if j < len(c) else "" for c in columns]
            lines.append(",".join([str(i), *cells]))
    for _ in range(draw(st.integers(0, 2))):
        lines.insert(draw(st.integers(0, len(lines))), draw(_csv_lines))
    return "\n".join(lines)


@FUZZ
@given(text=_csv_like(), raw=st.binary(max_size=60), suffix=st.sampled_from([".csv", ".yaml"]))
def test_random_files_give_a_row_or_row_error(tmp_path_factory, text, raw, suffix):
    folder = tmp_path_factory.mktemp("fuzz")
    for i, content in enumerate([text.encode(), raw]):
        path = folder / f"f{i}{suffix}"
        path.write_bytes(content)
        _parse_or_row_error(lambda path=path: load_row(path))


def _parses(parse) -> bool:
    try:
        parse()
    except RowError:
        return False
    return True


def test_fuzz_strategies_reach_valid_rows(tmp_path):
    """The structured fuzz inputs can make valid rows, so they test more than the first check."""
    fast = settings(max_examples=2000, database=None, phases=[Phase.generate])  # no shrinking
    data = find(_row_like(), lambda d: _parses(lambda: parse_row(d)), settings=fast)
    assert_valid(parse_row(data))
    path = tmp_path / "f.csv"

    def csv_parses(text: str) -> bool:
        path.write_text(text, encoding="utf-8")
        return _parses(lambda: load_row(path))

    find(_csv_like(), csv_parses, settings=fast)


# ------------------------------------------------------------------------- canopy_y (optional)


def test_canopy_y_round_trips_in_yaml_and_csv(tmp_path):
    row = load_row(ROWS / "demo_row.yaml")
    assert row.canopy_y is None and "canopy_y" not in row_to_mapping(row)
    with_y = Row(segments=row.segments, name=row.name, canopy_y=0.8625)
    assert with_y != row
    for name in ("r.yaml", "r.csv"):
        save_row(with_y, tmp_path / name, comment="detected")
        back = load_row(tmp_path / name)
        assert back == with_y and back.canopy_y == 0.8625
    assert "# canopy_y: 0.8625\n" in (tmp_path / "r.csv").read_text()
    assert parse_row(yaml.safe_load(DEMO_YAML + "canopy_y: 1\n")).canopy_y == 1.0


@pytest.mark.parametrize(
    ("value", "what"),
    [
        ("-0.2", "-0.2: must be a distance in (0, 10.0] m"),
        ("0", "0.0: must be a distance"),
        ("11", "11.0: must be a distance"),
        (".nan", "nan: must be"),
        ("true", "True: expected a number"),
        ("'0.9'", "'0.9': expected a number"),
        ("[0.9]", "a list of 1 items: expected a number"),
    ],
)
def test_bad_canopy_y_in_yaml_is_named(tmp_path, value, what):
    path = write(tmp_path, "r.yaml", DEMO_YAML + f"canopy_y: {value}\n")
    with pytest.raises(RowError) as info:
        load_row(path)
    assert str(info.value).startswith(f"{path}: canopy_y = ")
    assert what in str(info.value)


@pytest.mark.parametrize(
    ("line", "what"),
    [
        ("# canopy_y: abc", "line 1: canopy_y = 'abc': expected a number"),
        ("# canopy_y: nan", "line 1: canopy_y = 'nan': must be a finite number"),
        ("# canopy_y: -1", "line 1: canopy_y = -1.0: must be a distance"),
        ("# canopy_y: 1\n# canopy_y: 1", "line 2: canopy_y given twice (first on line 1)"),
    ],
)
def test_bad_canopy_y_in_csv_is_named(tmp_path, line, what):
    path = write(tmp_path, "r.csv", f"{line}\nsegment,x,lower,upper\n0,0,0.5,1\n0,1,0.5,1\n")
    with pytest.raises(RowError, match=re.escape(what)):
        load_row(path)


def test_canopy_y_in_the_model_is_checked_and_a_comment_cannot_fake_it(tmp_path):
    seg = make_segment([0.0, 1.0], [0.5, 0.5], [1.0, 1.0])
    with pytest.raises(RowError, match=r"canopy_y = inf: must be a distance"):
        Row(segments=(seg,), canopy_y=float("inf"))
    assert Row(segments=(seg,), canopy_y=np.float32(0.5)).canopy_y == 0.5
    with pytest.raises(RowError, match="would read as the row's canopy_y"):
        save_row(Row(segments=(seg,)), tmp_path / "r.csv", comment="canopy_y: 3")


def test_row_draft_gives_the_points_of_a_file_with_broken_geometry(tmp_path):
    from vinespray.row.io import row_draft

    broken = write(
        tmp_path, "b.yaml", "name: n\nsegments:\n  - {x: [0, 1], lower: [1, 1], upper: [2, 0]}\n"
    )
    assert row_draft(broken) == {
        "name": "n",
        "segments": [{"x": [0.0, 1.0], "lower": [1.0, 1.0], "upper": [2.0, 0.0]}],
    }
    for text in (
        "segments: 5\n",  # no structure
        "segments:\n  - {x: [0, 1], lower: [1], upper: [2, 3]}\n",  # lengths differ
        "segments:\n  - {x: [0, 1], lower: [1, true], upper: [2, 3]}\n",  # not a number
        "segments:\n  - {x: [0, 1], lower: [1, .nan], upper: [2, 3]}\n",
        "segments:\n  - {x: [0, 1], lower: [1, 1], upper: [2, 3], extra: 1}\n",
        "segments: []\n",
        "[",
    ):
        assert row_draft(write(tmp_path, "x.yaml", text)) is None, text
    csv_text = "# name: c\nsegment,x,lower,upper\n0,0,1,2\n0,1,1,0\n"
    assert row_draft(write(tmp_path, "c.csv", csv_text)) == {
        "name": "c",
        "segments": [{"x": [0.0, 1.0], "lower": [1.0, 1.0], "upper": [2.0, 0.0]}],
    }
    assert row_draft(write(tmp_path, "x.csv", "segment,x,lower,upper\n")) is None  # no points
    assert row_draft(write(tmp_path, "y.csv", "segment,x,lower,upper\n0,a,1,2\n")) is None
    assert row_draft(write(tmp_path, "z.txt", "segments: []\n")) is None
    assert row_draft(tmp_path) is None
