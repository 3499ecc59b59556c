"""Joint limits of the task-space QP as bounds on the joint velocities, one class each.

:class:`VelocityLimit` is the paper's box on ``qdot``. :class:`PositionLimit` goes beyond the
paper: over one control period ``dt`` a joint may move at most up to ``margin`` inside its range,
``(q_min + margin - q) / dt <= qdot <= (q_max - margin - q) / dt``, so it never runs into a stop.
:func:`combine` clips the position bounds into the velocity bounds (so the box is never empty: a
joint found inside its margin is driven back out at no more than its speed limit).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class VelocityLimit:
    """``-fraction * qdot_max <= qdot <= fraction * qdot_max`` [rad/s]."""

    def __init__(self, qdot_max: ArrayLike, *, fraction: float = 1.0) -> None:
        self.upper: FloatArray = float(fraction) * np.array(qdot_max, dtype=float)  # (7,)
        self.lower: FloatArray = -self.upper  # (7,) [rad/s]

    def clip(self, qdot: ArrayLike) -> FloatArray:
        """``qdot`` (..., 7) [rad/s] clipped into this box (a new array)."""
        return np.minimum(np.maximum(qdot, self.lower), self.upper)


class PositionLimit:
    """Joint ranges [rad] with a margin, as velocity bounds over one control period."""

    def __init__(self, q_min: ArrayLike, q_max: ArrayLike, *, margin: float) -> None:
        self.q_min = np.array(q_min, dtype=float)  # (7,) [rad]
        self.q_max = np.array(q_max, dtype=float)  # (7,) [rad]
        self.margin = float(margin)  # [rad]
        self.lowest = self.q_min + self.margin  # (7,) [rad] the lowest angle a joint may reach
        self.highest = self.q_max - self.margin  # (7,) [rad] the highest
        self._period_s, self._period = math.nan, np.zeros(0)  # [s] the last dt, (7,) filled with it

    def bounds(self, q: ArrayLike, dt: float) -> tuple[FloatArray, FloatArray]:
        """(lower, upper), each (7,) [rad/s]: the velocity bounds at ``q`` for period ``dt`` [s]."""
        q = np.asarray(q, dtype=float)
        if dt != self._period_s:  # kept as an array: array / array is ~2 us faster per call here
            self._period_s, self._period = dt, np.full(self.q_min.shape, float(dt))
        return (self.lowest - q) / self._period, (self.highest - q) / self._period


def combine(
    position: PositionLimit, velocity: VelocityLimit, q: ArrayLike, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Joint velocity bounds (lower, upper), each (7,) [rad/s], at ``q`` from both limits.

    The position bounds are clipped into the velocity box, so the result is never empty: where
    they would ask for more than the speed limit (a joint inside its margin) the speed limit wins.
    """
    lower, upper = position.bounds(q, dt)
    return velocity.clip(lower), velocity.clip(upper)
