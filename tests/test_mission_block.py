"""Block files: the strict reader, its one-line errors, and a fuzzed reader."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vinespray.errors import RowError
from vinespray.mission.block import BlockError, load_block, parse_block
from vinespray.row.io import parse_row

DATA = Path(__file__).parent / "data"
TINY = DATA / "block_tiny" / "block.yaml"
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "blocks" / "block_a" / "block.yaml"


def base() -> dict[str, Any]:
    return {
        "name": "b",
        "row_spacing": 2.5,
        "headland": 6.0,
        "arm_side": "right",
        "tank_l": 30.0,
        "refill": {"x": -6.0, "y": 0.0, "time_s": 300.0},
        "vehicle": {"speed": 0.8, "turn_radius": 1.5},
        "rows": [{"name": "r1", "left": "short_row.yaml", "right": "short_row.yaml"}],
    }


def parse(data: Any) -> Any:
    return parse_block(data, source=str(DATA / "block.yaml"))


def test_bundled_blocks_load() -> None:
    tiny = load_block(TINY)
    assert tiny.name == "block-tiny" and [r.name for r in tiny.rows] == ["a", "b"]
    assert tiny.rows[0].left is not None and tiny.rows[1].left is None
    assert tiny.rows[0].length_m == pytest.approx(2.8)
    example = load_block(EXAMPLE)
    assert len(example.rows) == 12
    assert all(20.0 <= r.length_m <= 32.0 for r in example.rows)
    assert example.tank_l == 30.0 and example.arm_side == "right"


def test_paths_are_relative_to_the_block_file(tmp_path: Path) -> None:
    shutil.copy(DATA / "short_row.yaml", tmp_path / "side.yaml")
    text = yaml.safe_dump({**base(), "rows": [{"name": "r1", "left": "side.yaml"}]})
    (tmp_path / "sub").mkdir()
    (tmp_path / "block.yaml").write_text(text)
    block = load_block(tmp_path / "block.yaml")
    assert block.rows[0].left is not None and block.rows[0].right is None
    assert block.rows[0].paths == {"left": "side.yaml"}


def test_defaults() -> None:
    data = base()
    for key in ("name", "arm_side", "tank_l", "vehicle"):
        del data[key]
    del data["refill"]["time_s"]
    block = parse(data)
    assert block.name == "block" and block.arm_side == "right" and block.tank_l == 30.0
    assert block.refill.time_s == 300.0 and block.vehicle.speed == 0.8


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": 1}, "colour: unknown key"),
        ({"refill": {"x": 0, "y": 0, "when": 1}}, "refill.when: unknown key"),
        ({"vehicle": {"speed": 1, "wheels": 4}}, "vehicle.wheels: unknown key"),
        ({"rows": [{"name": "r1", "middle": "x.yaml"}]}, "rows[0].middle: unknown key"),
        ({"row_spacing": 0}, "row_spacing = 0: must be > 0"),
        ({"row_spacing": "2.5"}, "row_spacing = '2.5': expected a number"),
        ({"headland": 1.0}, "headland = 1.0: must be >= vehicle.turn_radius = 1.5"),
        ({"tank_l": float("nan")}, "tank_l = nan: must be a finite number"),
        ({"tank_l": True}, "tank_l = True: expected a number"),
        ({"tank_l": 10**400}, "tank_l = a very large integer: must be a finite number"),
        ({"refill": {"x": float("inf"), "y": 0}}, "refill.x = inf: must be a finite number"),
        ({"refill": {"x": 0, "y": [1]}}, "refill.y = a list of 1 items: expected a number"),
        ({7: 1}, "7: unknown key (known keys: version, name, row_spacing, "),
        ({"arm_side": "up"}, "arm_side = 'up': expected 'left' or 'right'"),
        ({"version": 2}, "version = 2: unsupported"),
        ({"refill": {"y": 0}}, "refill.x: missing"),
        ({"refill": {"x": 0, "y": 0, "time_s": -1}}, "refill.time_s = -1: must be >= 0"),
        ({"vehicle": {"speed": -1}}, "vehicle.speed = -1: must be >= 0.01"),
        ({"vehicle": 0}, "vehicle = 0: expected a mapping"),
        ({"vehicle": []}, "vehicle = a list of 0 items: expected a mapping"),
        ({"rows": []}, "rows = a list of 0 items: expected a list of at least one row"),
        ({"rows": [{"left": "short_row.yaml"}]}, "rows[0].name: missing"),
        (
            {"rows": [{"name": "a"}, {"name": "a"}]},
            "rows[1].name = 'a': already the name of rows[0]",
        ),
        ({"rows": [{"name": "a", "left": "nope.yaml"}]}, "rows[0].left = 'nope.yaml': "),
        ({"rows": [{"name": "a", "left": "scan.ply"}]}, "scans are not read as a row side yet"),
        ({"rows": [{"name": "a", "left": "x.txt"}]}, "unknown row file type"),
        ({"rows": [{"name": "a", "left": 3}]}, "rows[0].left = 3: expected a file name"),
        ({"config": "missing.yaml"}, "config = 'missing.yaml': "),
    ],
)
def test_errors_name_file_field_and_value(change: dict[str, Any], message: str) -> None:
    data = {**base(), **change}
    with pytest.raises(BlockError) as info:
        parse(data)
    text = str(info.value)
    assert message in text
    assert text.startswith(str(DATA / "block.yaml") + ": ")
    assert "\n" not in text


def test_number_and_key_errors_match_the_row_files() -> None:
    """Block and row files share one number check and one key check (vinespray.row.io): the
    same bad value reads the same after the file and field names, only the error class differs."""
    for value in (True, "2.5", float("nan"), float("-inf"), 10**400, None, [1.0]):
        with pytest.raises(BlockError) as block_info:
            parse({**base(), "tank_l": value})
        with pytest.raises(RowError) as row_info:
            parse_row({"canopy_y": value, "segments": []}, source="r.yaml")
        block_tail = str(block_info.value).split(": tank_l = ", 1)[1]
        row_tail = str(row_info.value).split(": canopy_y = ", 1)[1]
        assert block_tail == row_tail
    with pytest.raises(BlockError) as block_info:
        parse({**base(), "refill": {"x": 0, "y": 0, "colour": 1}})
    assert str(block_info.value).endswith("refill.colour: unknown key (known keys: x, y, time_s)")


def test_missing_required() -> None:
    for key in ("row_spacing", "headland", "refill", "rows"):
        data = base()
        del data[key]
        with pytest.raises(BlockError, match=key):
            parse(data)


def test_row_file_error_is_passed_on(tmp_path: Path) -> None:
    (tmp_path / "bad.yaml").write_text("segments: [{x: [0, 1], lower: [0.5, 0.5], upper: [1]}]")
    (tmp_path / "block.yaml").write_text(
        yaml.safe_dump({**base(), "rows": [{"name": "r", "right": "bad.yaml"}]})
    )
    with pytest.raises(BlockError, match=r"rows\[0\]\.right = 'bad\.yaml': .*bad\.yaml.*upper"):
        load_block(tmp_path / "block.yaml")


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(BlockError, match="no such block file"):
        load_block(tmp_path / "none.yaml")
    (tmp_path / "dup.yaml").write_text("name: a\nname: b\n")
    with pytest.raises(BlockError, match="duplicate key"):
        load_block(tmp_path / "dup.yaml")
    (tmp_path / "empty.yaml").write_text("")
    with pytest.raises(BlockError, match="empty block file"):
        load_block(tmp_path / "empty.yaml")
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(BlockError, match="not UTF-8"):
        load_block(tmp_path / "bin.yaml")


# ---------------------------------------------------------------------------------- fuzzing

values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**40), 10**40)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(["short_row.yaml", "left", "right", "x.csv", "scan.las"]),
    lambda children: (
        st.lists(children, max_size=3)
        | st.dictionaries(st.text(max_size=8) | st.sampled_from(list(base())), children, max_size=3)
    ),
    max_leaves=8,
)


def _mutate(data: dict[str, Any], path: list[str | int], value: Any) -> dict[str, Any]:
    """``data`` with the value at ``path`` (into the first mappings/lists that exist) replaced."""
    out: Any = yaml.safe_load(yaml.safe_dump(data))
    node = out
    for key in path[:-1]:
        nxt = node[key] if isinstance(node, dict) and key in node else None
        if isinstance(node, list) and isinstance(key, int) and key < len(node):
            nxt = node[key]
        if not isinstance(nxt, dict | list):
            break
        node = nxt
    last = path[-1]
    if isinstance(node, dict):
        node[last if isinstance(last, str) else str(last)] = value
    elif isinstance(node, list) and node:
        node[0] = value
    return out  # type: ignore[no-any-return]


fields = st.sampled_from(
    [
        ["row_spacing"],
        ["headland"],
        ["arm_side"],
        ["tank_l"],
        ["name"],
        ["version"],
        ["config"],
        ["refill"],
        ["refill", "x"],
        ["refill", "time_s"],
        ["vehicle"],
        ["vehicle", "turn_radius"],
        ["rows"],
        ["rows", 0],
        ["rows", 0, "name"],
        ["rows", 0, "left"],
        ["rows", 0, "right"],
        ["extra"],
    ]
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=fields, value=values)
def test_fuzzed_fields_give_a_block_or_one_line(path: list[str | int], value: Any) -> None:
    data = _mutate(base(), path, value)
    try:
        block = parse(data)
    except BlockError as exc:
        text = str(exc)
        assert text.startswith(str(DATA / "block.yaml") + ": ") and "\n" not in text
    else:
        assert block.row_spacing > 0 and block.headland >= block.vehicle.turn_radius
        assert all(r.name for r in block.rows)


@settings(max_examples=100, deadline=None)
@given(text=st.text(max_size=200) | st.binary(max_size=100).map(lambda b: b.decode("latin-1")))
def test_fuzzed_text_never_escapes(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "block.yaml"
    path.write_text(text, encoding="utf-8")
    try:
        load_block(path)
    except BlockError as exc:
        assert "\n" not in str(exc)
