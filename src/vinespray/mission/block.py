"""Block files: a vineyard block of rows to spray as one mission, read strictly.

YAML, version 1 (lengths [m], times [s], volumes [L]; the block frame has x along the rows, y
across them, and row ``i`` of the list lies along x at ``y = i * row_spacing``)::

    version: 1                 # optional; other versions are rejected
    name: block-a              # optional, free text (default: the file's stem)
    row_spacing: 2.5           # [m] > 0, required (lengths and places: at most 10 km)
    headland: 6.0              # [m] > 0 and >= vehicle.turn_radius, required
    arm_side: right            # right (default) or left: the arm sprays to the vehicle's right
                               #   (left) when it drives along +x
    tank_l: 30.0               # [L] > 0, <= 100 000 (default 30, the paper's robot)
    refill: {x: -6.0, y: 0.0, time_s: 300.0}   # station in the block frame; time_s 0 to 86400
                                               #   (default 300) to refill the tank there
    vehicle: {speed: 0.8, turn_radius: 1.5}    # [m/s] 0.01 to 10 in the headlands, [m] >= 0
    config: run.yaml           # optional run configuration for every pass (see --config)
    rows:                      # required, at least one, in order of increasing y
      - name: r1               # required, unique, one line
        left: r1_left.yaml     # canopy of the side facing +y; optional
        right: r1_right.csv    # canopy of the side facing -y; optional
        config: young.yaml     # optional run configuration for this row's passes

Every path is relative to the block file. A side is a row file (``.yaml``, ``.yml`` or
``.csv``, :mod:`vinespray.row.io`) with x from the row's start (x = 0 at the block frame's
x = 0), whichever way the robot drives it; an absent side is not sprayed (some row must have
one). Every problem raises :class:`BlockError` with one line naming the block file, the field
and the value.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from vinespray.config import RunConfig, load_config
from vinespray.errors import ConfigError, RowError, VinesprayError
from vinespray.io_util import read_text
from vinespray.row.io import (
    CSV_SUFFIXES,
    YAML_SUFFIXES,
    check_keys,
    finite_number,
    load_row,
    show,
    strict_yaml,
)
from vinespray.row.model import X_MAX, Row

FORMAT_VERSION = 1
Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")
SCAN_SUFFIXES = (".ply", ".las", ".laz")
_TOP_KEYS = (
    "version",
    "name",
    "row_spacing",
    "headland",
    "arm_side",
    "tank_l",
    "refill",
    "vehicle",
    "config",
    "rows",
)
_REFILL_KEYS = ("x", "y", "time_s")
_VEHICLE_KEYS = ("speed", "turn_radius")
_ROW_KEYS = ("name", "left", "right", "config")


class BlockError(VinesprayError):
    """A block file is malformed (file, field and value are named)."""


@dataclass(frozen=True)
class Refill:
    """The refill station: where [m] in the block frame and how long a refill takes [s]."""

    x: float
    y: float
    time_s: float = 300.0


@dataclass(frozen=True)
class Vehicle:
    """The vehicle in the headlands: its speed [m/s] and the radius [m] of its turns."""

    speed: float = 0.8
    turn_radius: float = 1.5


@dataclass(frozen=True)
class BlockRow:
    """One row of the block: the canopy of each side (None: not sprayed) and its settings."""

    name: str
    index: int  # position in the block: the row lies at y = index * row_spacing
    left: Row | None = field(default=None, repr=False)
    right: Row | None = field(default=None, repr=False)
    config: RunConfig | None = field(default=None, repr=False)  # None: the block's
    paths: Mapping[str, str] = field(default_factory=dict)  # side -> file as written

    def side(self, side: Side) -> Row | None:
        return self.left if side == "left" else self.right

    @property
    def length_m(self) -> float:
        """[m] from the block frame's x = 0 to the farthest end of either side's canopy."""
        ends = [r.end for r in (self.left, self.right) if r is not None]
        return max(ends, default=0.0)


@dataclass(frozen=True)
class Block:
    """A block of rows and the vehicle, tank and refill station that spray it."""

    name: str
    row_spacing: float  # [m]
    headland: float  # [m]
    rows: tuple[BlockRow, ...]
    refill: Refill
    vehicle: Vehicle = field(default_factory=Vehicle)
    arm_side: Side = "right"
    tank_l: float = 30.0  # [L]
    config: RunConfig | None = field(default=None, repr=False)  # None: the defaults
    source: str | None = None

    @property
    def length_m(self) -> float:
        """[m] the longest row."""
        return max((r.length_m for r in self.rows), default=0.0)

    def row_y(self, index: int) -> float:
        """[m] y of row ``index`` in the block frame."""
        return index * self.row_spacing

    def alley_y(self, alley: int) -> float:
        """[m] y of alley ``alley``: alley ``a`` runs between rows ``a - 1`` and ``a``."""
        return (alley - 0.5) * self.row_spacing


# ----------------------------------------------------------------------------------- reading


#: [m] the farthest a block's lengths and places reach (a row file's x ends there too)
BLOCK_MAX_M = X_MAX
#: [m/s] the vehicle's headland speed: at least this (slower would take years), at most this
SPEED_MIN, SPEED_MAX = 0.01, 10.0
#: [s] the longest refill (a day)
REFILL_MAX_S = 86_400.0
#: [L] the largest tank
TANK_MAX_L = 100_000.0


class _Reader:
    """Checks one block file's fields; every error starts with the file's name."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.base = Path(source).parent

    def fail(self, where: str, value: Any, what: str) -> BlockError:
        return BlockError(f"{self.source}: {where} = {show(value)}: {what}")

    def keys(self, data: Any, known: tuple[str, ...], where: str) -> Mapping[Any, Any]:
        if not isinstance(data, Mapping):
            raise self.fail(where, data, f"expected a mapping with keys {', '.join(known)}")
        prefix = f"{where}." if where else ""
        check_keys(data, known, f"{self.source}: {prefix}", error=BlockError)
        return data

    def number(
        self,
        data: Mapping[Any, Any],
        key: str,
        where: str,
        *,
        default: float | None,
        low: float,
        high: float = BLOCK_MAX_M,
    ) -> float:
        """``data[key]`` as a finite number in [``low``, ``high``]; ``default`` when absent
        (None: required)."""
        at = f"{where}.{key}" if where else key
        if key not in data:
            if default is None:
                raise BlockError(f"{self.source}: {at}: missing")
            return default
        value = data[key]
        out = finite_number(value, f"{self.source}: {at}", error=BlockError)
        if out < low:
            raise self.fail(at, value, f"must be >= {low:g}")
        if out > high:
            raise self.fail(at, value, f"must be <= {high:g}")
        return out

    def positive(
        self,
        data: Mapping[Any, Any],
        key: str,
        where: str,
        *,
        default: float | None,
        high: float = BLOCK_MAX_M,
    ) -> float:
        out = self.number(data, key, where, default=default, low=-math.inf, high=high)
        if out <= 0.0:
            raise self.fail(f"{where}.{key}" if where else key, data[key], "must be > 0")
        return out

    def text(self, data: Mapping[Any, Any], key: str, where: str, default: str | None) -> str:
        at = f"{where}.{key}" if where else key
        if key not in data or data[key] is None:
            if default is None:
                raise BlockError(f"{self.source}: {at}: missing")
            return default
        value = data[key]
        if not isinstance(value, str):
            raise self.fail(at, value, "expected a string (quote it)")
        if any(ord(c) < 32 or ord(c) == 127 for c in value):  # (a line break splits report.md)
            raise self.fail(at, value, "must be one line of text (no control characters)")
        return value

    def path(self, value: Any, at: str) -> Path:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(at, value, "expected a file name (relative to the block file)")
        return self.base / value

    def row_file(self, value: Any, at: str) -> Row:
        path = self.path(value, at)
        suffix = path.suffix.lower()
        if suffix in SCAN_SUFFIXES:
            raise self.fail(at, value, "scans are not read as a row side yet; give a row file")
        if suffix not in YAML_SUFFIXES + CSV_SUFFIXES:
            known = ", ".join(YAML_SUFFIXES + CSV_SUFFIXES)
            raise self.fail(at, value, f"unknown row file type (expected {known})")
        try:
            return load_row(path)
        except RowError as exc:
            raise BlockError(f"{self.source}: {at} = {show(value)}: {exc}") from None

    def config(self, value: Any, at: str) -> RunConfig:
        path = self.path(value, at)
        try:
            return load_config(path)
        except ConfigError as exc:
            raise BlockError(f"{self.source}: {at} = {show(value)}: {exc}") from None


def parse_block(data: object, *, source: str) -> Block:
    """Build a :class:`Block` from a parsed YAML mapping; row files are read relative to
    ``source`` (the block file's path, which also starts every error message)."""
    rd = _Reader(source)
    top = rd.keys(data, _TOP_KEYS, "")
    if "version" in top:
        version = top["version"]
        if isinstance(version, bool) or version != FORMAT_VERSION:
            raise rd.fail(
                "version", version, f"unsupported (this vinespray reads {FORMAT_VERSION})"
            )
    name = rd.text(top, "name", "", Path(source).stem)
    spacing = rd.positive(top, "row_spacing", "", default=None)
    headland = rd.positive(top, "headland", "", default=None)
    arm_side = top.get("arm_side", "right")
    if arm_side not in SIDES:
        raise rd.fail("arm_side", arm_side, "expected 'left' or 'right'")
    tank = rd.positive(top, "tank_l", "", default=30.0, high=TANK_MAX_L)
    if "refill" not in top:
        raise BlockError(f"{source}: refill: missing (a mapping with x, y and time_s)")
    ref = rd.keys(top["refill"], _REFILL_KEYS, "refill")
    refill = Refill(
        x=rd.number(ref, "x", "refill", default=None, low=-BLOCK_MAX_M),
        y=rd.number(ref, "y", "refill", default=None, low=-BLOCK_MAX_M),
        time_s=rd.number(ref, "time_s", "refill", default=300.0, low=0.0, high=REFILL_MAX_S),
    )
    given = top.get("vehicle")  # absent or null: the defaults; anything else must be a mapping
    veh = rd.keys({} if given is None else given, _VEHICLE_KEYS, "vehicle")
    vehicle = Vehicle(
        speed=rd.number(
            veh, "speed", "vehicle", default=Vehicle.speed, low=SPEED_MIN, high=SPEED_MAX
        ),
        turn_radius=rd.number(veh, "turn_radius", "vehicle", default=Vehicle.turn_radius, low=0.0),
    )
    if headland < vehicle.turn_radius:
        raise rd.fail(
            "headland",
            top["headland"],
            f"must be >= vehicle.turn_radius = {vehicle.turn_radius:g} m (room for a turn)",
        )
    config = rd.config(top["config"], "config") if top.get("config") is not None else None
    raw_rows = top.get("rows")
    if not isinstance(raw_rows, list) or not raw_rows:
        raise rd.fail("rows", raw_rows, "expected a list of at least one row")
    rows: list[BlockRow] = []
    seen: dict[str, int] = {}
    for i, raw in enumerate(raw_rows):
        where = f"rows[{i}]"
        entry = rd.keys(raw, _ROW_KEYS, where)
        row_name = rd.text(entry, "name", where, None)
        if not row_name.strip():
            raise rd.fail(f"{where}.name", row_name, "must not be empty")
        if row_name in seen:
            raise rd.fail(f"{where}.name", row_name, f"already the name of rows[{seen[row_name]}]")
        seen[row_name] = i
        sides: dict[str, Row] = {}
        paths: dict[str, str] = {}
        for side in SIDES:
            value = entry.get(side)
            if value is not None:
                sides[side] = rd.row_file(value, f"{where}.{side}")
                paths[side] = value
        row_config = None
        if entry.get("config") is not None:
            row_config = rd.config(entry["config"], f"{where}.config")
        rows.append(
            BlockRow(
                name=row_name,
                index=i,
                left=sides.get("left"),
                right=sides.get("right"),
                config=row_config,
                paths=paths,
            )
        )
    if not any(r.left or r.right for r in rows):
        raise rd.fail("rows", raw_rows, "no row has a side to spray (give left or right files)")
    return Block(
        name=name,
        row_spacing=spacing,
        headland=headland,
        rows=tuple(rows),
        refill=refill,
        vehicle=vehicle,
        arm_side=arm_side,
        tank_l=tank,
        config=config,
        source=source,
    )


def load_block(path: str | os.PathLike[str]) -> Block:
    """Read a block file and the row files it names (see the module docstring)."""
    source = str(path)
    text = read_text(path, what="block file", error=BlockError)
    data = strict_yaml(text, source=source, error=BlockError)  # duplicate keys refused
    if data is None:
        raise BlockError(f"{source}: empty block file (expected a mapping with 'rows')")
    return parse_block(data, source=source)
