"""From a scan of a row to its row description: point clouds, foliage detection, the simulated
depth camera. ``read_cloud`` and ``detect_row`` are the public entry points.

The names below are loaded on first use, so that ``vinespray --help`` (which imports the CLI
hook :mod:`vinespray.perception.commands`) does not import numpy and scipy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from vinespray.perception.defaults import DEFAULT_MIN_GAP

if TYPE_CHECKING:
    from vinespray.perception.cloud import CloudError, read_cloud
    from vinespray.perception.detect import DetectConfig, Detection, DetectionError, detect_row

_WHERE = {
    "CloudError": "vinespray.perception.cloud",
    "read_cloud": "vinespray.perception.cloud",
    "DetectConfig": "vinespray.perception.detect",
    "Detection": "vinespray.perception.detect",
    "DetectionError": "vinespray.perception.detect",
    "detect_row": "vinespray.perception.detect",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'vinespray.perception' has no attribute {name!r}")


__all__ = [
    "DEFAULT_MIN_GAP",
    "CloudError",
    "DetectConfig",
    "Detection",
    "DetectionError",
    "detect_row",
    "read_cloud",
]
