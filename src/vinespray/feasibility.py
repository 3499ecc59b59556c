"""Can the robot spray this row? Decided before a run, never discovered mid-row.

:func:`check_row` raises :class:`~vinespray.errors.FeasibilityError` for rows the robot cannot do
(foliage the spray frame cannot reach) and returns warnings for rows it handles with a documented
fallback (bands too thin for two strokes: one pass at mid-band; segments narrower than the
stroke spacing: a single stroke; a reference shorter than the MPC horizon: the plan holds the end).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vinespray.errors import FeasibilityError
from vinespray.row.model import Row

if TYPE_CHECKING:
    from vinespray.config import RunConfig


def check_row(row: Row, config: RunConfig) -> list[str]:
    """Warnings for ``row`` under ``config``; raises FeasibilityError if it cannot be sprayed."""
    ref = config.reference
    mpc = config.mpc
    z_lo, z_hi = mpc.x_min[2], mpc.x_max[2]
    where = f"{row.source}: " if row.source else ""
    warnings: list[str] = []
    for i, seg in enumerate(row.segments):
        top = float(seg.upper.max()) - ref.height_offset
        bottom = float(seg.lower.min()) + ref.height_offset
        if top > z_hi:
            raise FeasibilityError(
                f"{where}segments[{i}]: strokes reach up to {top:.3f} m, above what the spray "
                f"frame can reach ({z_hi} m, mpc.x_max[2])"
            )
        if bottom < z_lo:
            raise FeasibilityError(
                f"{where}segments[{i}]: strokes reach down to {bottom:.3f} m, below what the "
                f"spray frame can reach ({z_lo} m, mpc.x_min[2])"
            )
        thin = float((seg.upper - seg.lower).min())
        if thin < 2.0 * ref.height_offset:
            warnings.append(
                f"{where}segments[{i}]: the foliage is only {thin:.3f} m high somewhere, too "
                f"little for strokes that turn {ref.height_offset:g} m inside both edges "
                "(reference.height_offset): one pass along the middle sprays it there"
            )
        if seg.length < ref.spray_width:
            warnings.append(
                f"{where}segments[{i}]: {seg.length:.3f} m long, shorter than the spray width "
                f"({ref.spray_width} m): strokes only at its two ends"
            )
    horizon_s = mpc.horizon * mpc.dt
    if row.length / ref.path_speed < horizon_s:
        warnings.append(
            f"{where}the row ({row.length:.2f} m) takes less than the MPC horizon "
            f"({horizon_s:.1f} s) at {ref.path_speed:g} m/s: the plan holds the reference's end"
        )
    return warnings
