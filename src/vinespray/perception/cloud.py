"""Point clouds from files: PLY, PCD, LAS/LAZ, XYZ text and scan folders, into the row frame.

The **row frame**: ``x`` [m] along the row (the row starts at x = 0), ``y`` [m] horizontal
across it, positive from the vehicle's path (y = 0) toward the canopy, ``z`` [m] up. A cloud in
another frame is brought into it with a 4x4 row-from-sensor matrix (:func:`read_transform`).

Readers (the field's libraries, not hand-written parsers, except for plain text):

- ``.ply`` (ascii and binary): plyfile, the ``vertex`` element's ``x``, ``y``, ``z``;
- ``.pcd`` (ascii, binary, binary_compressed): pypcd4, fields ``x``, ``y``, ``z``;
- ``.las`` / ``.laz``: laspy (LAZ needs its ``lazrs`` backend: the optional extra ``las``);
- ``.xyz`` / ``.txt`` / ``.csv``: text, ``x y z`` per line (whitespace or commas; further
  columns are ignored), ``#`` comment lines and blank lines skipped. numpy's ``loadtxt`` reads it;
  a file it refuses is read again line by line to name the line that is wrong;
- a folder written by ``vinespray scan``: its ``cloud.ply`` (already in the row frame).

Every problem raises :class:`CloudError` with a one-line message naming the file and the place.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import re
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from vinespray.errors import VinesprayError, squash
from vinespray.io_util import open_binary, path_kind, read_text

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

PLY_SUFFIXES = (".ply",)
PCD_SUFFIXES = (".pcd",)
LAS_SUFFIXES = (".las", ".laz")
TEXT_SUFFIXES = (".xyz", ".txt", ".csv")
#: the scan folder's fused cloud (see docs/scan.md)
SCAN_CLOUD = "cloud.ply"
#: [m] a cloud in metres spans less than this; more means millimetres (or another unit)
MAX_EXTENT_M = 200.0
#: [m] no point of a cloud in the row frame lies farther from its origin (a row file's x ends
#: at 10 km, :data:`vinespray.row.model.X_MAX`)
MAX_ROW_FRAME_M = 10_000.0


class CloudError(VinesprayError):
    """A point cloud or a transform file cannot be used (file, place and value named)."""


_FOLDER = f"is a directory without {SCAN_CLOUD}"


def _open(path: Path) -> contextlib.AbstractContextManager[IO[bytes]]:
    """The file open for its reader library, which reads it once (a missing or unreadable
    file: the one-line errors of :func:`vinespray.io_util.read_bytes`). A file object, not an
    ``io.BytesIO`` of the bytes: plyfile memory-maps a real file but reads a BytesIO value by
    value (measured with plyfile 1.1: 0.9 s instead of 1 ms for 200 000 binary points)."""
    return open_binary(path, what="file", error=CloudError, folder=_FOLDER)


# ------------------------------------------------------------------------------------- text

_SPLIT = re.compile(r"[\s,]+")
#: a number as numpy's loadtxt reads one (ASCII digits, no "_" as Python's float allows; NaN
#: and inf are read, then named by check_points)
_NUMBER = re.compile(
    r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|nan|inf|infinity)", re.IGNORECASE
)


def _number(cell: str) -> float:
    """``cell`` as a float; ValueError unless it is a plain decimal number (see _NUMBER)."""
    if not _NUMBER.fullmatch(cell):
        raise ValueError(cell)
    return float(cell)


def parse_xyz(text: str, *, source: str = "<text>") -> FloatArray:
    """(n, 3) points from XYZ text: ``x y z`` per line, whitespace or commas between numbers,
    further columns ignored, ``#`` comments (whole lines or after the numbers) and blank lines
    skipped. Raises :class:`CloudError` naming the first bad line."""
    body = text.replace(",", " ")
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            data = np.loadtxt(io.StringIO(body), comments="#", ndmin=2, dtype=float)
        if data.size == 0:
            return np.empty((0, 3))
        if data.shape[1] >= 3:
            return np.ascontiguousarray(data[:, :3], dtype=np.float64)
    except ValueError:
        pass
    return _parse_xyz_lines(text, source)


def _parse_xyz_lines(text: str, source: str) -> FloatArray:
    """The slow reader that names the line: only runs on a file ``loadtxt`` refused."""
    rows: list[list[float]] = []
    width = None
    for number, line in enumerate(text.splitlines(), start=1):
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        cells = [c for c in _SPLIT.split(content) if c]
        at = f"{source}: line {number}"
        if len(cells) < 3:
            raise CloudError(f"{at}: has {len(cells)} value(s), expected x y z")
        if width is not None and len(cells) != width:
            raise CloudError(f"{at}: has {len(cells)} values, the lines before have {width}")
        width = len(cells)
        values = []
        for name, cell in zip("xyz", cells[:3], strict=True):
            try:
                values.append(_number(cell))
            except ValueError:
                shown = repr(cell[:30])
                raise CloudError(f"{at}: {name} = {shown}: expected a number") from None
        for cell in cells[3:]:
            try:
                _number(cell)
            except ValueError:
                raise CloudError(f"{at}: {cell[:30]!r}: expected a number") from None
        rows.append(values)
    if not rows:
        return np.empty((0, 3))
    return np.array(rows, dtype=np.float64)


def _read_text_cloud(path: Path) -> FloatArray:
    return parse_xyz(read_text(path, what="file", error=CloudError), source=str(path))


# ------------------------------------------------------------------------------ binary formats


def _read_ply(path: Path) -> FloatArray:
    import plyfile

    with _open(path) as fh:
        _check_ply_counts(fh, path)
        try:
            ply = plyfile.PlyData.read(fh)
        except Exception as exc:  # plyfile raises PlyParseError, ValueError, struct.error, ...
            raise CloudError(f"{path}: not a readable PLY file ({_one_line(exc)})") from None
    try:
        vertex = ply["vertex"]
    except KeyError:
        raise CloudError(f"{path}: PLY file has no 'vertex' element") from None
    names = vertex.data.dtype.names or ()
    missing = [k for k in "xyz" if k not in names]
    if missing:
        raise CloudError(f"{path}: PLY vertex has no {', '.join(missing)} (has {', '.join(names)})")
    for prop in vertex.properties:
        if prop.name in ("x", "y", "z") and isinstance(prop, plyfile.PlyListProperty):
            raise CloudError(
                f"{path}: PLY vertex property {prop.name} is a list, expected one number per point"
            )
    return np.column_stack([np.asarray(vertex[k], dtype=np.float64) for k in "xyz"])


_PLY_ELEMENT = re.compile(rb"^element\s+(\S+)\s+(\S+)\s*$", re.MULTILINE)


def _check_ply_counts(fh: IO[bytes], path: Path) -> None:
    """Refuse an element count that is not a whole number >= 0 before plyfile sees it: a
    binary file's ``element vertex -1`` without properties makes numpy's memmap divide by zero,
    which kills the process (SIGFPE: plyfile 1.1, numpy 2). Reads the header's first 64 kB."""
    head = fh.read(65536)
    fh.seek(0)
    head = head.split(b"end_header", 1)[0]
    for name, count in _PLY_ELEMENT.findall(head):
        if not count.isdigit():
            raise CloudError(
                f"{path}: not a readable PLY file (element {name.decode(errors='replace')!r} "
                f"count {count.decode(errors='replace')[:20]!r}: expected a whole number >= 0)"
            )


def _read_pcd(path: Path) -> FloatArray:
    from pypcd4 import PointCloud

    with _open(path) as fh:
        try:
            with warnings.catch_warnings():  # numpy's "input contained no data": said below
                warnings.simplefilter("ignore", UserWarning)
                pc = PointCloud.from_fileobj(fh)  # type: ignore[arg-type]  # any binary file
        except MemoryError:
            raise CloudError(
                f"{path}: not a readable PCD file (its header's POINTS, WIDTH or HEIGHT is more "
                "than fits in memory: a damaged header?)"
            ) from None
        except Exception as exc:  # pypcd4 raises ValueError, pydantic errors, ...
            raise CloudError(f"{path}: not a readable PCD file ({_pcd_problem(exc)})") from None
    missing = [k for k in "xyz" if k not in pc.fields]
    if missing:
        raise CloudError(f"{path}: PCD has no field {', '.join(missing)}")
    points = np.asarray(pc.numpy(("x", "y", "z")), dtype=np.float64).reshape(-1, 3)
    if points.shape[0] != pc.metadata.points:  # (pypcd4 reads the lines an ascii file has)
        raise CloudError(
            f"{path}: the header says POINTS {pc.metadata.points}, the file holds "
            f"{points.shape[0]} (cut short, or a wrong header?)"
        )
    return points


def _pcd_problem(exc: Exception) -> str:
    """pypcd4's reason, the header fields it lacks named for a header it could not validate
    (pydantic's message is many lines with a link)."""
    errors = getattr(exc, "errors", None)
    if callable(errors):
        try:
            fields = [str(e["loc"][0]).upper() for e in errors() if e.get("loc")]
        except Exception:  # not pydantic's ValidationError after all
            fields = []
        if fields:
            return f"its header lacks or has a bad {', '.join(dict.fromkeys(fields))}"
    return _one_line(exc)


def _read_las(path: Path) -> FloatArray:
    try:
        import laspy
    except ImportError:
        raise CloudError(
            f"{path}: reading LAS/LAZ needs laspy: pip install 'vinespray[las]'"
        ) from None
    with _open(path) as fh, _quiet("laspy"):
        try:
            las = laspy.read(fh)
        except laspy.errors.LaspyException as exc:
            text = _one_line(exc)
            lower = text.lower()
            if "backend" in lower or ("laz" in lower and "decompress" in lower):
                raise CloudError(
                    f"{path}: reading LAZ needs a laspy backend: pip install 'vinespray[las]'"
                ) from None
            raise CloudError(f"{path}: not a readable LAS/LAZ file ({text})") from None
        except Exception as exc:
            raise CloudError(f"{path}: not a readable LAS/LAZ file ({_one_line(exc)})") from None
    if len(las.points) != las.header.point_count:
        raise CloudError(
            f"{path}: the header says {las.header.point_count} points, the file holds "
            f"{len(las.points)} (cut short?)"
        )
    return np.column_stack(
        [np.asarray(las.x, dtype=np.float64), np.asarray(las.y), np.asarray(las.z)]
    ).astype(np.float64)


@contextlib.contextmanager
def _quiet(logger: str) -> Iterator[None]:
    """A library's own log messages held back while it reads (laspy logs "Could only read 0 of
    the requested 5000 points" as an error: a second line beside the one vinespray gives)."""
    lib = logging.getLogger(logger)
    level = lib.level
    lib.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        lib.setLevel(level)


def _one_line(exc: BaseException) -> str:
    """The library's message on one line, cut at 200 characters (its type when it has none)."""
    return squash(exc)[:200] or type(exc).__name__


# ---------------------------------------------------------------------------- transform, checks


def read_transform(path: str | os.PathLike[str]) -> FloatArray:
    """(4, 4) row-from-sensor rigid transform from a text file: four lines of four numbers
    (whitespace or commas, ``#`` comments). The last line must be ``0 0 0 1`` and the rotation
    proper (orthonormal, determinant +1, to 1e-6)."""
    source = Path(path)
    text = read_text(source, what="transform file", error=CloudError)
    lines = [ln.split("#", 1)[0] for ln in text.splitlines()]
    rows = [[c for c in _SPLIT.split(ln.strip()) if c] for ln in lines if ln.strip()]
    if len(rows) != 4 or any(len(r) != 4 for r in rows):
        raise CloudError(f"{source}: expected a 4x4 matrix: four lines of four numbers")
    try:
        m = np.array([[_number(c) for c in r] for r in rows])
    except ValueError:
        raise CloudError(f"{source}: expected a 4x4 matrix of numbers") from None
    if not np.all(np.isfinite(m)):
        raise CloudError(f"{source}: the matrix has a non-finite number")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise CloudError(f"{source}: last line = {m[3].tolist()}: must be 0 0 0 1")
    rot = m[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
        raise CloudError(
            f"{source}: the 3x3 rotation is not a proper rotation (orthonormal, det +1); "
            "scale the cloud to metres before, not in the transform"
        )
    return m


def apply_transform(points: FloatArray, transform: FloatArray) -> FloatArray:
    """(n, 3) points mapped by the (4, 4) row-from-sensor ``transform``."""
    return points @ transform[:3, :3].T + transform[:3, 3]


def check_points(points: FloatArray, *, source: str) -> None:
    """Raise :class:`CloudError` for an empty cloud, NaN/inf coordinates or a cloud that is not
    in metres (spanning more than ``MAX_EXTENT_M``: millimetres, most likely)."""
    if points.ndim != 2 or points.shape[1] != 3:
        raise CloudError(f"{source}: expected (n, 3) points, got shape {points.shape}")
    if points.shape[0] == 0:
        raise CloudError(f"{source}: the cloud has no points")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise CloudError(
            f"{source}: point {i} = {points[i].tolist()}: NaN or infinite coordinate "
            f"({int(bad.sum())} such points); remove them (no-return points?)"
        )
    lo = np.percentile(points, 1.0, axis=0)
    hi = np.percentile(points, 99.0, axis=0)
    span = float(np.max(hi - lo))
    if span > MAX_EXTENT_M:
        raise CloudError(
            f"{source}: the points span {span:.0f} units: the cloud is not in metres "
            f"(millimetres? scale it by 0.001); a row's scan spans less than {MAX_EXTENT_M:.0f} m"
        )


def read_points(path: str | os.PathLike[str]) -> FloatArray:
    """(n, 3) float64 points of a cloud file or scan folder, in the file's own frame, unchecked."""
    source = Path(path)
    if path_kind(source, what="file", error=CloudError) == "folder":
        cloud = source / SCAN_CLOUD
        if not cloud.is_file():
            raise CloudError(f"{source}: is a directory without {SCAN_CLOUD} (not a scan folder)")
        return _read_ply(cloud)
    suffix = source.suffix.lower()
    if suffix in PLY_SUFFIXES:
        return _read_ply(source)
    if suffix in PCD_SUFFIXES:
        return _read_pcd(source)
    if suffix in LAS_SUFFIXES:
        return _read_las(source)
    if suffix in TEXT_SUFFIXES:
        return _read_text_cloud(source)
    if not source.exists():
        raise CloudError(f"{source}: no such file")
    known = ", ".join(PLY_SUFFIXES + PCD_SUFFIXES + LAS_SUFFIXES + TEXT_SUFFIXES)
    raise CloudError(f"{source}: unknown point cloud type {suffix!r} (expected {known})")


def read_cloud(
    path: str | os.PathLike[str], *, transform: FloatArray | str | os.PathLike[str] | None = None
) -> FloatArray:
    """(n, 3) float64 points [m] in the row frame from a cloud file or a scan folder.

    ``transform``: a (4, 4) row-from-sensor matrix, or the path of a file holding one
    (:func:`read_transform`); None when the cloud is already in the row frame. Raises
    :class:`CloudError` on an empty or unreadable file, NaN coordinates or a cloud not in metres.
    """
    points = read_points(path)
    source = str(path)
    # NaN and units are checked on the file's own numbers, before any transform
    check_points(points, source=source)
    if transform is not None:
        matrix = (
            np.asarray(transform, dtype=float)
            if isinstance(transform, np.ndarray)
            else read_transform(transform)
        )
        if matrix.shape != (4, 4):
            raise CloudError(f"transform: expected a 4x4 matrix, got shape {matrix.shape}")
        with np.errstate(over="ignore", invalid="ignore"):
            points = apply_transform(points, matrix)
        far = float(np.max(np.abs(points))) if np.isfinite(points).all() else math.inf
        if far > MAX_ROW_FRAME_M:
            where = transform if isinstance(transform, str | os.PathLike) else "transform"
            raise CloudError(
                f"{where}: puts the cloud up to {far:.3g} m from the row frame's origin (more "
                f"than {MAX_ROW_FRAME_M:g} m: the translation is not in metres?)"
            )
    log.info("%s: %d points", source, points.shape[0])
    return np.ascontiguousarray(points, dtype=np.float64)


# -------------------------------------------------------------------------------------- writing


def write_ply(path: str | os.PathLike[str], points: FloatArray, *, binary: bool = True) -> None:
    """Write (n, 3) points as a PLY file (float32 x, y, z; binary little-endian or ascii),
    atomically, with plyfile."""
    import plyfile

    from vinespray.io_util import atomic_write

    pts = np.asarray(points, dtype=np.float32)
    vertex = np.empty(pts.shape[0], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    vertex["x"], vertex["y"], vertex["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    element = plyfile.PlyElement.describe(vertex, "vertex")
    data = plyfile.PlyData([element], text=not binary, comments=["vinespray row frame [m]"])
    with atomic_write(path, mode="wb") as fh:
        data.write(fh)


__all__ = [
    "CloudError",
    "apply_transform",
    "check_points",
    "parse_xyz",
    "read_cloud",
    "read_points",
    "read_transform",
    "write_ply",
]
