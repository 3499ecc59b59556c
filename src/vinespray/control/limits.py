"""Joint limits of the task-space QP as bounds on the joint velocities, one class each.

:class:`VelocityLimit` is the paper's box on ``qdot``. :class:`PositionLimit` goes beyond the
paper: over one control period ``dt`` a joint may move at most up to ``margin`` inside its range,
``(q_min + margin - q) / dt <= qdot <= (q_max - margin - q) / dt``, so it never runs into a stop.
:func:`combine` clips the position bounds into the velocity bounds (so the box is never empty: a
joint found inside its margin is driven back out at no more than its speed limit).
"""

from __future__ import annotations

import math
import operator

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class VelocityLimit:
    """``-fraction * qdot_max <= qdot <= fraction * qdot_max`` [rad/s]."""

    def __init__(self, qdot_max: ArrayLike, *, fraction: float = 1.0) -> None:
        upper = float(fraction) * np.array(qdot_max, dtype=float)
        self.lower: FloatArray = -upper  # (7,) [rad/s]
        self.upper: FloatArray = upper  # (7,) [rad/s]
        # the same as (2, 7) rows (lower, upper) repeated, for clipping (2, 7) bounds in place
        self._lower2 = np.vstack((self.lower, self.lower))
        self._upper2 = np.vstack((self.upper, self.upper))

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """(lower, upper), each (7,) [rad/s]."""
        return self.lower, self.upper

    def clip(self, box: FloatArray) -> FloatArray:
        """Clip (2, 7) bounds ``box`` (rows lower, upper) into this box, in place."""
        np.maximum(box, self._lower2, out=box)
        np.minimum(box, self._upper2, out=box)
        return box


class PositionLimit:
    """Joint ranges [rad] with a margin, as velocity bounds over one control period."""

    def __init__(self, q_min: ArrayLike, q_max: ArrayLike, *, margin: float) -> None:
        self.q_min = np.array(q_min, dtype=float)  # (7,) [rad]
        self.q_max = np.array(q_max, dtype=float)  # (7,) [rad]
        self.margin = float(margin)  # [rad]
        self._lowest = self.q_min + self.margin
        self._highest = self.q_max - self.margin

    def bounds(self, q: ArrayLike, dt: float, out: FloatArray | None = None) -> FloatArray:
        """(2, 7) [rad/s]: row 0 lower, row 1 upper velocity bound at ``q`` for period ``dt`` [s].

        Written into ``out`` (2, 7) when given.
        """
        if out is None:
            out = np.empty((2, self.q_min.size))
        np.subtract(self._lowest, q, out=out[0])
        np.subtract(self._highest, q, out=out[1])
        out *= 1.0 / dt
        return out


def combine(
    position: PositionLimit, velocity: VelocityLimit, q: ArrayLike, dt: float, out: FloatArray
) -> FloatArray:
    """Joint velocity bounds (2, 7) [rad/s] at ``q`` from both limits, written into ``out``.

    The position bounds are clipped into the velocity box, so the result is never empty: where
    they would ask for more than the speed limit (a joint inside its margin) the speed limit wins.
    """
    return velocity.clip(position.bounds(q, dt, out))


class BoundsCache:
    """:func:`combine` for the control loop, as lists of 7 floats: where every joint is further
    from its margin than its speed limit covers in ``dt`` (nearly always), the bounds are the
    velocity box, returned without computing; elsewhere :func:`combine`."""

    def __init__(self, position: PositionLimit, velocity: VelocityLimit) -> None:
        self.position = position
        self.velocity = velocity
        self._lower = velocity.lower.tolist()
        self._upper = velocity.upper.tolist()
        self._box = np.empty((2, position.q_min.size))
        self._dt = math.nan
        self._safe_low: list[float] = []
        self._safe_high: list[float] = []

    def bounds(
        self, q: FloatArray, q_list: list[float], dt: float
    ) -> tuple[list[float], list[float]]:
        """``(lower, upper)`` [rad/s] at ``q`` (7,) [rad] (``q_list`` the same as a list) for a
        period ``dt`` [s]. The lists are shared: do not modify them."""
        if dt != self._dt:
            # inside (safe_low, safe_high) the position bounds are wider than the speed limits
            self._safe_low = (self.position._lowest - self.velocity.lower * dt).tolist()
            self._safe_high = (self.position._highest - self.velocity.upper * dt).tolist()
            self._dt = dt
        if all(map(operator.lt, self._safe_low, q_list)) and all(
            map(operator.lt, q_list, self._safe_high)
        ):
            return self._lower, self._upper
        box = combine(self.position, self.velocity, q, dt, self._box)
        return box[0].tolist(), box[1].tolist()
