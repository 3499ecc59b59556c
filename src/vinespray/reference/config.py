"""Settings of the lawnmower spray reference (paper section 2.1, with optional edge coverage)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vinespray.schema import require


@dataclass(frozen=True)
class ReferenceConfig:
    """How the reference for the spray frame covers the foliage band.

    The nozzle's spray pattern sets ``spray_width`` and ``height_offset`` (paper Figure 4). The
    defaults are the plain lawnmower of the paper; :func:`vinespray.spray.reference_for_nozzle`
    derives the stroke spacing and every offset from a nozzle's footprint, with the boundary pass
    on (the run configuration's default).

    Edge coverage (off by default): with ``boundary_pass`` each segment is first sprayed once
    around, ``boundary_offset`` inside its upper and lower boundaries and ``corner_offset``
    inside its ends and its four corners, at ``boundary_speed``; the strokes follow. That pass
    puts the liquid the edge cells need just inside the edge, so the strokes can turn farther
    inside (``height_offset``, ``end_offset``) and less spray lands beyond the foliage. With
    ``lead_out`` the path leaves the last segment level to ``lead_out`` past the row's end, so the
    spray frame comes to rest outside the foliage (the pump follows the foliage under the spray
    frame: a reference that ended inside it would spray in place until the robot stops).
    """

    spray_width: float = 0.25  # [m] largest distance between neighbouring vertical strokes
    height_offset: float = 0.10  # [m] strokes turn this far inside the foliage boundaries
    speed: float = 0.3  # [m/s] speed of the spray frame along the path (the strokes, the gaps)
    end_offset: float = 0.0  # [m] the first and last strokes this far inside the segment's ends
    boundary_pass: bool = False  # spray once around each segment before its strokes
    boundary_offset: float = 0.2  # [m] that pass this far inside the upper and lower boundaries
    corner_offset: float = 0.15  # [m] ... and this far inside the segment's ends and corners
    boundary_speed: float | None = None  # [m/s] speed along that pass (None: ``speed``)
    lead_out: float = 0.0  # [m] the path ends this far past the row's end, level, pump off

    def __post_init__(self) -> None:
        for name, zero_ok in (
            ("spray_width", False),
            ("height_offset", True),
            ("speed", False),
            ("end_offset", True),
            ("boundary_offset", True),
            ("corner_offset", True),
            ("lead_out", True),
        ):
            value = getattr(self, name)
            is_number = isinstance(value, int | float) and not isinstance(value, bool)
            require(is_number, name, value, "expected a number")
            in_range = math.isfinite(value) and (value >= 0.0 if zero_ok else value > 0.0)
            what = "must be finite and >= 0" if zero_ok else "must be finite and positive"
            require(in_range, name, value, what)
        require(
            isinstance(self.boundary_pass, bool),
            "boundary_pass",
            self.boundary_pass,
            "expected true or false",
        )
        v = self.boundary_speed
        if v is not None:
            is_number = isinstance(v, int | float) and not isinstance(v, bool)
            require(
                is_number and math.isfinite(v) and v > 0.0,
                "boundary_speed",
                v,
                "must be finite and positive (or None for the path speed)",
            )

    @property
    def boundary_speed_or_speed(self) -> float:
        """[m/s] the speed along the boundary pass."""
        return self.speed if self.boundary_speed is None else float(self.boundary_speed)
