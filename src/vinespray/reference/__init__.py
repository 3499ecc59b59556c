"""The lawnmower reference for the spray frame (paper section 2.1).

``lawnmower(row, ...)`` builds the path over the foliage band (:mod:`.pattern`) and times it
(:mod:`.trajectory`): as fast as the limits allow (:mod:`.timing`) or at a constant speed::

    ref = lawnmower(row, spray_width=0.25, height_offset=0.1, speed=0.3, start=None)
    ref.window(t0, n, dt)  # (n, 2) [m] the MPC's y_ref
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from vinespray.errors import ConfigError
from vinespray.reference.config import ReferenceConfig
from vinespray.reference.pattern import SprayPath, lawnmower_path
from vinespray.reference.timing import PathLimits, SpeedProfile, speed_profile
from vinespray.reference.trajectory import LawnmowerReference
from vinespray.row.model import Row
from vinespray.schema import require


def _start_point(start: Sequence[float] | None) -> tuple[float, float] | None:
    if start is None:
        return None
    try:
        x, z = (float(v) for v in start)
    except (TypeError, ValueError):
        raise ConfigError(f"start = {start!r}: expected (x, z) [m] or None") from None
    require(math.isfinite(x) and math.isfinite(z), "start", start, "must be finite")
    return x, z


def lawnmower(
    row: Row,
    *,
    config: ReferenceConfig | None = None,
    spray_width: float | None = None,
    height_offset: float | None = None,
    speed: float | None = None,
    start: Sequence[float] | None = None,
) -> LawnmowerReference:
    """The lawnmower reference over ``row``.

    Settings come from ``config`` (default :class:`ReferenceConfig()`); ``spray_width`` [m],
    ``height_offset`` [m] and ``speed`` [m/s], when given, override its fields. ``start``
    ``(x, z)`` [m]: where the spray frame is at rest before the first segment; the reference
    then begins with a straight lead-in from there to the first vertex, pump off.
    """
    cfg = config if config is not None else ReferenceConfig()
    overrides: dict[str, Any] = {
        name: value
        for name, value in (
            ("spray_width", spray_width),
            ("height_offset", height_offset),
            ("speed", speed),
        )
        if value is not None
    }
    if overrides:
        cfg = dataclasses.replace(cfg, **overrides)
    cfg = cfg.with_defaults()
    path = lawnmower_path(row, cfg, start=_start_point(start))
    limits = cfg.limits if cfg.timing == "profile" else None
    return LawnmowerReference(
        path, speed=cfg.speed, config=cfg, limits=limits, path_speed=cfg.path_speed
    )


__all__ = [
    "LawnmowerReference",
    "PathLimits",
    "ReferenceConfig",
    "SpeedProfile",
    "SprayPath",
    "lawnmower",
    "lawnmower_path",
    "speed_profile",
]
