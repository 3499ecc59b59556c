"""Row files: read and write a :class:`~vinespray.row.model.Row` as YAML or CSV.

YAML, version 1 (heights [m] above the ground, ``x`` [m] along the row)::

    version: 1                  # optional; other versions are rejected
    name: demo-row              # optional, free text
    canopy_y: 0.86              # optional [m]: the canopy's distance from the vehicle's path
    segments:                   # required, at least one, in order along the row
      - x:     [0.0, 0.6, 1.2]  # strictly increasing, >= 0, <= 10 000, at least 2 points
        lower: [0.5, 0.45, 0.5] # lower foliage boundary, >= 0
        upper: [1.2, 1.45, 1.3] # upper foliage boundary, > lower at every point

CSV: optional ``#`` comment lines and blank lines, then the header ``segment,x,lower,upper`` and
one point per line. ``segment`` is the index (0, 1, 2, ...) grouping the points of a segment, in
order. A comment line ``# name: <text>`` before the header gives the row's name, and
``# canopy_y: <number>`` its canopy distance [m].

Every problem (unreadable file, syntax error, wrong type, NaN, bad geometry) raises
:class:`~vinespray.errors.RowError` with a one-line message naming the file, the place (segment,
field and index, or the CSV line) and the value. Files are written atomically, numbers with
``repr`` precision, so ``load_row(save_row(row))`` gives back exactly ``row``.
"""

from __future__ import annotations

import datetime
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vinespray.errors import RowError, VinesprayError
from vinespray.io_util import atomic_write, path_kind, read_text
from vinespray.row.model import (
    Row,
    canopy_y_problem,
    first_overlap,
    make_segment,
    overlap_problem,
    point_problem,
)

FORMAT_VERSION = 1
CSV_HEADER = ("segment", "x", "lower", "upper")
YAML_SUFFIXES = (".yaml", ".yml")
CSV_SUFFIXES = (".csv",)
_TOP_KEYS = ("version", "name", "canopy_y", "segments")
_SEGMENT_KEYS = ("x", "lower", "upper")
_NAME_DIRECTIVE = "name:"
_CANOPY_DIRECTIVE = "canopy_y:"
_MAX_REPR = 60

# ASCII decimal numbers only: no "nan", "inf", underscores or non-ASCII digits.
_CSV_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_CSV_INDEX = re.compile(r"[0-9]+")
# lines end in LF, CRLF or a lone CR (an old Mac's files; YAML reads those too)
_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def show(value: Any) -> str:
    """A short, one-line picture of ``value`` for an error message.

    Containers are described, not printed: YAML aliases can make a small file parse into a
    structure whose ``repr`` is huge.
    """
    if value is None or isinstance(value, bool | float | np.floating | datetime.date):
        return repr(value)
    if isinstance(value, int | np.integer):
        number = int(value)
        return repr(number) if abs(number) < 10**30 else "a very large integer"
    if isinstance(value, str | bytes):
        text = repr(value[: _MAX_REPR + 1])
        return text if len(text) <= _MAX_REPR else text[: _MAX_REPR - 3] + "..."
    if isinstance(value, list | tuple):
        return f"a list of {len(value)} items"
    if isinstance(value, Mapping):
        return f"a mapping of {len(value)} keys"
    return f"a {type(value).__name__}"


def _prefix(source: str | None) -> str:
    return f"{source}: " if source else ""


# ---------------------------------------------------------------------------------------- YAML


class _RowLoader(yaml.SafeLoader):
    """PyYAML's safe loader, stricter about duplicate keys and reading YAML 1.2 floats.

    Plain ``1e3`` is a float in YAML 1.2 but a string in PyYAML's YAML 1.1 rules; here it is a
    float. Quoted ``"1e3"`` stays a string (and is rejected as a number).
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable: the base class reports it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {show(key)}",
                    key_node.start_mark,
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


class _RowDumper(yaml.SafeDumper):
    """PyYAML's safe dumper, quoting the strings that :class:`_RowLoader` would read as floats."""


_YAML12_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
for _cls in (_RowLoader, _RowDumper):
    _cls.yaml_implicit_resolvers = {
        k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_FLOAT, list("-+0123456789"))


def _yaml_error(
    path: str, exc: Exception, error: type[VinesprayError] = RowError
) -> VinesprayError:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    what = problem if problem else type(exc).__name__
    if not problem and str(exc):
        what = str(exc)
    return error(f"{path}: {where}invalid YAML: {' '.join(str(what).split())}")


def strict_yaml(text: str, *, source: str, error: type[VinesprayError] = RowError) -> Any:
    """Parse YAML text strictly (duplicate keys refused, YAML 1.2 floats); a syntax error is
    raised as ``error`` naming ``source``, the line and the column."""
    try:
        return yaml.load(text, Loader=_RowLoader)  # a SafeLoader subclass
    except RecursionError:
        raise error(f"{source}: invalid YAML: nested too deeply") from None
    except Exception as exc:  # PyYAML raises YAMLError but also ValueError etc. on bad input
        raise _yaml_error(source, exc, error) from None


def finite_number(value: Any, where: str, *, error: type[VinesprayError] = RowError) -> float:
    """A YAML number as a finite float; bools, strings and everything else are rejected.

    ``where`` names the field in the one-line ``error`` (``f"{where} = {value}: ..."``); it
    carries any file prefix, e.g. ``"block.yaml: refill.x"``.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | float | np.integer | np.floating
    ):
        raise error(f"{where} = {show(value)}: expected a number")
    try:
        out = float(value)
    except OverflowError:
        raise error(f"{where} = {show(value)}: must be a finite number") from None
    if not math.isfinite(out):
        raise error(f"{where} = {out}: must be a finite number")
    return out


def _numbers(values: Any, where: str) -> list[float]:
    if isinstance(values, np.ndarray) and values.ndim == 1:
        values = values.tolist()
    if not isinstance(values, list | tuple):
        raise RowError(f"{where} = {show(values)}: expected a list of numbers")
    return [finite_number(v, f"{where}[{j}]") for j, v in enumerate(values)]


def check_keys(
    data: Mapping[Any, Any],
    known: tuple[str, ...],
    where: str,
    *,
    error: type[VinesprayError] = RowError,
) -> None:
    """Reject the first key of ``data`` not in ``known`` as a one-line ``error``; ``where`` is
    the prefix of the key's name (file and parent field, e.g. ``"block.yaml: refill."``)."""
    for key in data:
        if key not in known:
            name = key if isinstance(key, str) else show(key)
            raise error(f"{where}{name}: unknown key (known keys: {', '.join(known)})")


def parse_row(data: object, *, source: str | None = None) -> Row:
    """Build a :class:`Row` from a parsed YAML mapping (``version``, ``name``, ``segments``).

    ``source`` (usually the file name) starts every error message.
    """
    name, canopy_y, fields = _yaml_fields(data, source)
    segments = [make_segment(**f, index=i, source=source) for i, f in enumerate(fields)]
    return Row(segments=tuple(segments), name=name, source=source, canopy_y=canopy_y)


def _yaml_fields(
    data: object, source: str | None
) -> tuple[str, float | None, list[dict[str, list[float]]]]:
    """The structure of a parsed YAML row: its name, canopy_y and per segment its ``x``,
    ``lower`` and ``upper`` numbers (the geometry is not checked here)."""
    pre = _prefix(source)
    if not isinstance(data, Mapping):
        raise RowError(f"{pre}expected a mapping with a 'segments' list, got {show(data)}")
    check_keys(data, _TOP_KEYS, pre)
    if "version" in data:
        version = data["version"]
        if isinstance(version, bool) or version != FORMAT_VERSION:
            raise RowError(
                f"{pre}version = {show(version)}: unsupported row file version "
                f"(this vinespray reads version {FORMAT_VERSION})"
            )
    name = data.get("name")
    if name is None:
        name = ""
    elif not isinstance(name, str):
        raise RowError(f"{pre}name = {show(name)}: expected a string (quote it)")
    canopy_y = None
    if "canopy_y" in data:
        canopy_y = finite_number(data["canopy_y"], f"{pre}canopy_y")
        problem = canopy_y_problem(canopy_y)
        if problem is not None:
            raise RowError(f"{pre}canopy_y = {problem}")
    if "segments" not in data:
        raise RowError(f"{pre}segments: missing (a list of at least one segment is needed)")
    raw = data["segments"]
    if not isinstance(raw, list | tuple):
        raise RowError(f"{pre}segments = {show(raw)}: expected a list of segments")
    if not raw:
        raise RowError(f"{pre}segments: empty, at least one segment is needed")
    segments = []
    for i, seg in enumerate(raw):
        where = f"{pre}segments[{i}]"
        if not isinstance(seg, Mapping):
            raise RowError(f"{where} = {show(seg)}: expected a mapping with x, lower, upper")
        check_keys(seg, _SEGMENT_KEYS, f"{where}.")
        fields = {}
        for key in _SEGMENT_KEYS:
            if key not in seg:
                raise RowError(f"{where}.{key}: missing")
            fields[key] = _numbers(seg[key], f"{where}.{key}")
        segments.append(fields)
    return name, canopy_y, segments


def row_to_mapping(row: Row) -> dict[str, Any]:
    """The row as plain data (``version``, ``name``, ``canopy_y`` when the row has one,
    ``segments``), the inverse of :func:`parse_row`. Numbers are Python floats."""
    out: dict[str, Any] = {"version": FORMAT_VERSION, "name": row.name}
    if row.canopy_y is not None:
        out["canopy_y"] = float(row.canopy_y)
    out["segments"] = [
        {key: [float(v) for v in getattr(seg, key)] for key in _SEGMENT_KEYS}
        for seg in row.segments
    ]
    return out


def _comment_lines(comment: str | None) -> list[str]:
    if not comment:
        return []
    return [f"# {line}".rstrip() for line in comment.splitlines()]


def _yaml_text(row: Row, comment: str | None) -> str:
    data = row_to_mapping(row)
    for allow_unicode in (True, False):
        body = yaml.dump(
            data,
            Dumper=_RowDumper,
            sort_keys=False,
            default_flow_style=None,
            allow_unicode=allow_unicode,
            width=1 << 30,
        )
        # PyYAML writes some line-break characters (U+0085) unescaped when allowed to write
        # Unicode, and they read back as spaces; then the name is written all escaped.
        if yaml.load(body, Loader=_RowLoader)["name"] == row.name:
            break
    return "".join(f"{line}\n" for line in _comment_lines(comment)) + body


# ----------------------------------------------------------------------------------------- CSV


def _csv_number(text: str, where: str) -> float:
    if _CSV_NUMBER.fullmatch(text):
        out = float(text)
        if math.isfinite(out):
            return out
        raise RowError(f"{where} = {show(text)}: must be a finite number")
    try:
        not_finite = not math.isfinite(float(text))
    except ValueError:
        not_finite = False
    what = "must be a finite number" if not_finite else "expected a number"
    raise RowError(f"{where} = {show(text)}: {what}")


def _csv_groups(
    text: str, source: str
) -> tuple[str, float | None, list[tuple[list[list[float]], list[int]]]]:
    """The structure of a CSV row file: its name, canopy_y and per segment its points
    ``[x, lower, upper]`` and the file line of each (the geometry is not checked here)."""
    name = ""
    name_line = 0
    canopy_y: float | None = None
    canopy_line = 0
    header_seen = False
    # per segment: its points and the file line of each
    groups: list[tuple[list[list[float]], list[int]]] = []
    for number, line in enumerate(_LINE_BREAK.split(text), start=1):
        stripped = line.strip()
        at = f"{source}: line {number}"
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped[1:].strip()
            if not header_seen and body.startswith(_NAME_DIRECTIVE):
                if name_line:
                    raise RowError(f"{at}: name given twice (first on line {name_line})")
                name_line = number
                name = line.split(_NAME_DIRECTIVE, 1)[1].removeprefix(" ")
            elif not header_seen and body.startswith(_CANOPY_DIRECTIVE):
                if canopy_line:
                    raise RowError(f"{at}: canopy_y given twice (first on line {canopy_line})")
                canopy_line = number
                value = _csv_number(body[len(_CANOPY_DIRECTIVE) :].strip(), f"{at}: canopy_y")
                bad = canopy_y_problem(value)
                if bad is not None:
                    raise RowError(f"{at}: canopy_y = {bad}")
                canopy_y = value
            continue
        cells = [c.strip() for c in line.split(",")]
        if not header_seen:
            if tuple(cells) != CSV_HEADER:
                raise RowError(f"{at}: header = {show(line)}: expected {','.join(CSV_HEADER)}")
            header_seen = True
            continue
        if len(cells) != len(CSV_HEADER):
            raise RowError(
                f"{at}: has {len(cells)} values, expected {len(CSV_HEADER)} "
                f"({','.join(CSV_HEADER)})"
            )
        index_text = cells[0]
        expected = [len(groups) - 1, len(groups)] if groups else [0]
        if not _CSV_INDEX.fullmatch(index_text) or int(index_text) not in expected:
            allowed = " or ".join(map(str, expected))
            raise RowError(
                f"{at}: segment = {show(index_text)}: expected {allowed} "
                "(segments are numbered 0, 1, 2, ... in order)"
            )
        point = [
            _csv_number(cell, f"{at}: {key}")
            for key, cell in zip(CSV_HEADER[1:], cells[1:], strict=True)
        ]
        if int(index_text) == len(groups):
            groups.append(([], []))
        groups[-1][0].append(point)
        groups[-1][1].append(number)
    if not header_seen:
        raise RowError(f"{source}: no header line {','.join(CSV_HEADER)} (empty file?)")
    if not groups:
        raise RowError(f"{source}: no points after the header, at least one segment is needed")
    return name, canopy_y, groups


def _parse_csv(text: str, source: str) -> Row:
    name, canopy_y, groups = _csv_groups(text, source)
    segments = []
    for i, (points, lines) in enumerate(groups):
        arr = np.array(points, dtype=float)
        x, lower, upper = arr[:, 0], arr[:, 1], arr[:, 2]
        if x.size < 2:
            raise RowError(
                f"{source}: line {lines[0]}: segments[{i}] has 1 point, at least 2 are needed"
            )
        problem = point_problem(x, lower, upper)
        if problem is not None:
            key, j, what = problem
            raise RowError(f"{source}: line {lines[j]}: segments[{i}].{key}[{j}] = {what}")
        segments.append(make_segment(x, lower, upper, index=i, source=source))
    i_bad = first_overlap(tuple(segments))
    if i_bad is not None:
        raise RowError(
            f"{source}: line {groups[i_bad][1][0]}: segments[{i_bad}].x[0] = "
            f"{overlap_problem(tuple(segments), i_bad)}"
        )
    return Row(segments=tuple(segments), name=name, source=source, canopy_y=canopy_y)


def _csv_text(row: Row, comment: str | None, source: str) -> str:
    if "\n" in row.name or "\r" in row.name:
        raise RowError(f"{source}: name = {show(row.name)}: a CSV row name must be one line")
    lines = _comment_lines(comment)
    for line in lines:
        body = line[1:].strip()
        if body.startswith(_NAME_DIRECTIVE) or body.startswith(_CANOPY_DIRECTIVE):
            what = "name" if body.startswith(_NAME_DIRECTIVE) else "canopy_y"
            raise RowError(
                f"{source}: comment line {show(line)} would read as the row's {what}; reword it"
            )
    if row.name:
        lines.append(f"# {_NAME_DIRECTIVE} {row.name}")
    if row.canopy_y is not None:
        lines.append(f"# {_CANOPY_DIRECTIVE} {float(row.canopy_y)!r}")
    lines.append(",".join(CSV_HEADER))
    for i, seg in enumerate(row.segments):
        for x, lo, up in zip(seg.x, seg.lower, seg.upper, strict=True):
            lines.append(f"{i},{float(x)!r},{float(lo)!r},{float(up)!r}")
    return "".join(f"{line}\n" for line in lines)


def read_row_csv(path: str | os.PathLike[str]) -> Row:
    """Load a row from a CSV file (see the module docstring for the format)."""
    source = str(path)
    return _parse_csv(_read_text(path), source)


def write_row_csv(row: Row, path: str | os.PathLike[str], *, comment: str | None = None) -> None:
    """Write ``row`` as CSV, atomically; ``comment`` becomes ``#`` lines at the top."""
    _write_bytes(path, _csv_text(row, comment, str(path)))


# ------------------------------------------------------------------------------- files, suffix


def _read_text(path: str | os.PathLike[str]) -> str:
    return read_text(path, what="row file", error=RowError)


def _write_bytes(path: str | os.PathLike[str], text: str) -> None:
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise RowError(f"{path}: cannot be written as UTF-8: {exc.reason}") from None
    with atomic_write(path, mode="wb") as fh:
        fh.write(data)


def _kind(path: str | os.PathLike[str]) -> str:
    suffix = Path(path).suffix.lower()
    if suffix in YAML_SUFFIXES:
        return "yaml"
    if suffix in CSV_SUFFIXES:
        return "csv"
    known = ", ".join(YAML_SUFFIXES + CSV_SUFFIXES)
    raise RowError(f"{path}: unknown row file type {suffix!r} (expected {known})")


def parse_row_yaml(text: str, *, source: str) -> Row:
    """Build a row from YAML text; ``source`` names it in error messages."""
    data = strict_yaml(text, source=source)
    if data is None:
        raise RowError(f"{source}: empty row file (expected a mapping with 'segments')")
    return parse_row(data, source=source)


def load_row(path: str | os.PathLike[str]) -> Row:
    """Load a row file, YAML (``.yaml``/``.yml``) or CSV (``.csv``) by its suffix."""
    if path_kind(path, what="row file", error=RowError) == "folder":
        raise RowError(f"{path}: is a folder, not a row file")
    kind = _kind(path)
    if kind == "csv":
        return read_row_csv(path)
    return parse_row_yaml(_read_text(path), source=str(path))


def row_draft(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The points of a row file that :func:`load_row` refuses for its geometry (a lower
    boundary above the upper, x not increasing, ...), for an editor to show so that they can be
    fixed: ``{"name", "segments": [{"x", "lower", "upper"}]}`` when the file has the format's
    structure (YAML: segments of equally long lists of finite numbers; CSV: its header and
    numbered points), else None. The readers' own structural passes decide (the geometry checks
    are what is left out)."""
    suffix = Path(path).suffix.lower()
    try:
        if path_kind(path, what="row file", error=RowError) == "folder":
            return None
        if suffix in CSV_SUFFIXES:
            name, _, groups = _csv_groups(_read_text(path), str(path))
            keys = CSV_HEADER[1:]
            fields = [
                {k: [p[j] for p in points] for j, k in enumerate(keys)} for points, _ in groups
            ]
        elif suffix in YAML_SUFFIXES:
            name, _, fields = _yaml_fields(strict_yaml(_read_text(path), source=str(path)), None)
        else:
            return None
    except RowError:
        return None
    # the editor draws points: every field of a segment as long as its x
    if any(len({len(v) for v in f.values()}) != 1 for f in fields):
        return None
    return {"name": name, "segments": fields}


def save_row(row: Row, path: str | os.PathLike[str], *, comment: str | None = None) -> None:
    """Write ``row`` atomically as YAML or CSV (by suffix); ``comment`` becomes ``#`` lines at
    the top. Numbers keep full precision: :func:`load_row` gives back an equal row."""
    kind = _kind(path)
    if kind == "csv":
        write_row_csv(row, path, comment=comment)
    else:
        _write_bytes(path, _yaml_text(row, comment))


__all__ = [
    "CSV_HEADER",
    "FORMAT_VERSION",
    "check_keys",
    "finite_number",
    "load_row",
    "parse_row",
    "parse_row_yaml",
    "read_row_csv",
    "row_draft",
    "row_to_mapping",
    "save_row",
    "write_row_csv",
]
