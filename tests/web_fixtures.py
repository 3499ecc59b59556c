"""Files the editor's tests start from: a plain PNG photo and a PLY scan of a small row."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

import vinespray

#: the source folder of the vinespray under test, for the ``vinespray edit`` processes
SRC = str(Path(vinespray.__file__).resolve().parents[1])


def write_png(path: Path, width: int, height: int) -> None:
    """A ``width`` x ``height`` pixel PNG: green foliage over a brown ground strip."""
    rows = []
    for v in range(height):
        colour = b"\x5c\xa8\x40" if v < 0.8 * height else b"\x8a\x6a\x43"
        rows.append(b"\x00" + colour * width)

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(b"".join(rows)))
        + chunk(b"IEND", b"")
    )


def write_row_scan(path: Path, *, n: int = 30_000, seed: int = 2) -> None:
    """A PLY point cloud in the row frame (x along the row, y across it from the vehicle's path,
    z up [m]) of flat ground and two vines like ``tests/data/short_row.yaml`` (x in 0.3..1.3 and
    1.9..2.8, heights 0.55..1.1) whose foliage is 0.9..1.1 m from the path."""
    from plyfile import PlyData, PlyElement

    rng = np.random.default_rng(seed)
    x = rng.uniform(0.3, 2.8, n)
    x = x[(x < 1.3) | (x > 1.9)]
    foliage = np.column_stack([x, rng.uniform(0.9, 1.1, len(x)), rng.uniform(0.55, 1.1, len(x))])
    ground = np.column_stack(
        [rng.uniform(-0.5, 3.5, n // 2), rng.uniform(0.0, 2.0, n // 2), np.zeros(n // 2)]
    )
    points = np.concatenate([foliage, ground])
    vertex = np.zeros(len(points), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    PlyData([PlyElement.describe(vertex, "vertex")]).write(str(path))
