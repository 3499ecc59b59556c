"""Settings of the lawnmower spray reference (paper section 2.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vinespray.schema import require


@dataclass(frozen=True)
class ReferenceConfig:
    """How the reference for the spray frame covers the foliage band.

    The nozzle's spray pattern sets ``spray_width`` and ``height_offset`` (paper Figure 4).
    """

    spray_width: float = 0.25  # [m] largest distance between neighbouring vertical strokes
    height_offset: float = 0.10  # [m] strokes turn this far inside the foliage boundaries
    speed: float = 0.3  # [m/s] constant speed of the spray frame along the whole path

    def __post_init__(self) -> None:
        for name, zero_ok in (("spray_width", False), ("height_offset", True), ("speed", False)):
            value = getattr(self, name)
            is_number = isinstance(value, int | float) and not isinstance(value, bool)
            require(is_number, name, value, "expected a number")
            in_range = math.isfinite(value) and (value >= 0.0 if zero_ok else value > 0.0)
            what = "must be finite and >= 0" if zero_ok else "must be finite and positive"
            require(in_range, name, value, what)
