"""What the page draws behind the row: a photo of the row side, or the side view of a scan.

A photo is served as it is; the page scales and places it from the operator's clicks (two points
a known distance apart and the ground line). A scan is read with :mod:`vinespray.perception`
(imported only when a scan is given) and sent as its side view: ``x`` along the row and height
``z`` of a subsample of its points, with the row its boundaries were detected as.
"""

from __future__ import annotations

import importlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vinespray.errors import VinesprayError
from vinespray.row.model import Row

log = logging.getLogger(__name__)

#: photo types the page can show, by suffix
IMAGE_TYPES = {
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".webp": "image/webp",
    ".gif": "image/gif",
    ".bmp": "image/bmp",
    ".svg": "image/svg+xml",
}
#: at most this many scan points are sent to the page (a random subsample, fixed seed)
MAX_SIDE_POINTS = 40_000


@dataclass(frozen=True)
class Background:
    """``kind`` is "none", "image" or "scan"; ``image`` the photo's path; for a scan,
    ``x``/``z`` ``(k,)`` [m] its side view and ``detected`` the row found in it."""

    kind: str = "none"
    image: Path | None = None
    x: tuple[float, ...] = ()
    z: tuple[float, ...] = ()
    detected: Row | None = None
    name: str = ""

    def view(self, image_url: str | None) -> dict[str, Any]:
        """The JSON the page reads (the photo by URL)."""
        from vinespray.row.io import row_to_mapping

        out: dict[str, Any] = {"kind": self.kind, "name": self.name}
        if self.kind == "image":
            out["image_url"] = image_url
        if self.kind == "scan":
            out["points"] = {"x": list(self.x), "z": list(self.z)}
            out["detected"] = row_to_mapping(self.detected) if self.detected else None
        return out


def photo(path: str | Path) -> Background:
    """A photo of the row side as background; checked to exist and be of a known type."""
    image = Path(path)
    if image.suffix.lower() not in IMAGE_TYPES:
        known = ", ".join(IMAGE_TYPES)
        raise VinesprayError(f"--image {image}: unknown image type (expected one of {known})")
    from vinespray.io_util import path_kind, read_bytes

    found = path_kind(image, what="photo", error=VinesprayError)  # (a name too long: one line)
    if found == "folder":
        raise VinesprayError(f"--image {image}: is a folder, not a photo")
    if found == "missing":
        raise VinesprayError(f"--image {image}: no such file")
    head = read_bytes(image, what="photo", error=VinesprayError)[:64]
    kind = IMAGE_TYPES[image.suffix.lower()]
    if not _looks_like(head, kind):
        name = kind.split("/")[1].split("+")[0].upper()
        raise VinesprayError(
            f"--image {image}: not {'an' if name == 'SVG' else 'a'} {name} image (its first "
            "bytes are not one's); the browser could not show it"
        )
    return Background(kind="image", image=image.resolve(), name=image.name)


#: the first bytes of each image type the page shows
_SIGNATURES = {
    "image/png": (b"\x89PNG\r\n\x1a\n",),
    "image/jpeg": (b"\xff\xd8\xff",),
    "image/gif": (b"GIF87a", b"GIF89a"),
    "image/bmp": (b"BM",),
}


def _looks_like(head: bytes, kind: str) -> bool:
    """Whether the file's first bytes ``head`` are those of an image of MIME type ``kind``."""
    if kind == "image/webp":
        return head[:4] == b"RIFF" and head[8:12] == b"WEBP"
    if kind == "image/svg+xml":  # text: an XML declaration, a comment or the <svg> element
        return head.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"<")
    return head.startswith(_SIGNATURES[kind])


def scan(path: str | Path, *, seed: int = 0) -> Background:
    """A scan's side view and its detected row (:func:`vinespray.perception.read_cloud` and
    :func:`~vinespray.perception.detect_row`)."""
    try:
        perception = importlib.import_module("vinespray.perception")
    except ImportError as exc:
        raise VinesprayError(
            f"--scan {path}: reading scans needs vinespray.perception ({exc})"
        ) from None
    points = np.asarray(perception.read_cloud(path), dtype=float)  # (n, 3) row frame [m]
    detection = perception.detect_row(points, name=Path(path).stem)
    side = points[:, [0, 2]]
    side = side[np.all(np.isfinite(side), axis=1)]
    if len(side) > MAX_SIDE_POINTS:
        pick = np.random.default_rng(seed).choice(len(side), MAX_SIDE_POINTS, replace=False)
        side = side[np.sort(pick)]
    side = np.round(side, 4)  # 0.1 mm: plenty for a view, a third of the JSON
    log.info("scan %s: %d points shown", path, len(side))
    return Background(
        kind="scan",
        x=tuple(side[:, 0].tolist()),
        z=tuple(side[:, 1].tolist()),
        detected=detection.row,
        name=Path(path).name,
    )
