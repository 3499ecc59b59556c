"""From a scan of a row to its row description: point clouds, foliage detection, the simulated
depth camera. ``read_cloud`` and ``detect_row`` are the public entry points."""

from vinespray.perception.cloud import CloudError, read_cloud
from vinespray.perception.detect import (
    DEFAULT_MIN_GAP,
    DetectConfig,
    Detection,
    DetectionError,
    detect_row,
)

__all__ = [
    "DEFAULT_MIN_GAP",
    "CloudError",
    "DetectConfig",
    "Detection",
    "DetectionError",
    "detect_row",
    "read_cloud",
]
