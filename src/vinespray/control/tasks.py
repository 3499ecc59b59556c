"""The two objectives of the task-space QP, one class each (paper eqs. 13-17).

:class:`SprayTask` forms the 4-D desired task velocity ``v_d = (v_x, v_y, v_z, roll rate)`` of the
spray frame (eq. 15) from the MPC's x/z velocities and two P-controllers (eqs. 13, 14);
:class:`PostureTask` forms the desired joint velocity toward the preferred pose (eq. 17).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class SprayTask:
    """4-D spray-frame velocity task: x, y, z linear velocity [m/s] and roll rate [rad/s].

    Tracked exactly whenever the joint velocity bounds allow it (the QP's primary objective).
    """

    def __init__(self, *, k_y: float, k_roll: float) -> None:
        self.k_y = float(k_y)  # [1/s]
        self.k_roll = float(k_roll)  # [1/s]

    def velocity(
        self, *, v_x: float, v_z: float, y: float, y_desired: float, roll: float
    ) -> FloatArray:
        """(4,) v_d: ``v_x``, ``v_z`` [m/s] from the MPC, ``y`` [m] and ``roll`` [rad] measured.

        eq. 13: ``v_y = k_y (y_desired - y)``; eq. 14: ``roll rate = -k_roll roll``.
        """
        return np.array([v_x, self.k_y * (y_desired - y), v_z, -self.k_roll * roll], dtype=float)


class PostureTask:
    """Joint-space task toward the preferred pose ``q_d`` (eq. 17), acting in the task's null
    space."""

    def __init__(self, q_d: ArrayLike, *, k_posture: float) -> None:
        self.q_d: FloatArray = np.array(q_d, dtype=float)  # (7,) [rad]
        self.k_posture = float(k_posture)  # [1/s]

    def velocity(self, q: ArrayLike) -> FloatArray:
        """(7,) [rad/s] ``qdot_d = k_posture (q_d - q)``."""
        qdot_d = self.q_d - np.asarray(q, dtype=float)
        qdot_d *= self.k_posture
        return qdot_d
