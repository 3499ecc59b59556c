"""The MPC's prediction model (paper eq. 2-5): three decoupled double integrators.

Channels ``c = 0, 1, 2`` are the base along the row (B, x), the arm along the row (A, x) and the
spray frame height (S, z). With step ``T`` [s], per channel::

    p(k+1) = p(k) + T v(k) + T^2/2 a(k),    v(k+1) = v(k) + T a(k)

so over a horizon of ``N`` steps (``k = 1..N``, inputs ``a(0..N-1)``)::

    v(k) = v(0) + T sum_{j<k} a(j)
    p(k) = p(0) + k T v(0) + T^2 sum_{j<k} (k - j - 1/2) a(j)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def system_matrices(dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, B, C)`` of paper eq. 4-5: ``A`` (6, 6), ``B`` (6, 3), ``C`` (2, 6)."""
    eye = np.eye(3)
    a = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    b = np.vstack([0.5 * dt * dt * eye, dt * eye])
    c = np.array([[1.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    return a, b, c


def prediction_matrices(horizon: int, dt: float) -> tuple[FloatArray, FloatArray]:
    """``(Phi_p, Phi_v)``, each (N, N): positions and velocities at steps ``1..N`` caused by one
    channel's accelerations ``a(0..N-1)`` from a state at rest at the origin."""
    k = np.arange(1, horizon + 1, dtype=float)[:, None]
    j = np.arange(horizon, dtype=float)[None, :]
    before = j < k
    phi_p = np.where(before, dt * dt * (k - j - 0.5), 0.0)
    phi_v = np.where(before, dt, 0.0)
    return phi_p, phi_v


def rollout_channels(
    p0: FloatArray, v0: FloatArray, a: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities ``(p, v)`` at steps ``1..N`` of independent double integrators.

    ``p0``, ``v0``: (c,) initial positions [m] and velocities [m/s]; ``a``: (c, N) accelerations
    [m/s^2] at steps ``0..N-1``. Returns two (c, N) arrays.
    """
    n = a.shape[1]
    c = np.cumsum(a, axis=1)
    v = v0[:, None] + dt * c
    cc = np.cumsum(c, axis=1)
    cc -= 0.5 * c
    p = p0[:, None] + np.outer(v0, dt * np.arange(1, n + 1)) + (dt * dt) * cc
    return p, v


def criterion(
    x: FloatArray,
    u: FloatArray,
    y_ref: FloatArray,
    *,
    w_track: float,
    w_accel: tuple[float, float, float],
    w_arm_offset: float,
) -> float:
    """Value of the paper's criterion (eq. 8) for a trajectory.

    ``x``: (N+1, 6) states at steps ``0..N`` (step 0 is not weighted); ``u``: (N, 3) inputs at
    steps ``0..N-1``; ``y_ref``: (N, 2) desired output at steps ``1..N``.
    """
    xs = x[1:]
    e_x = xs[:, 0] + xs[:, 1] - y_ref[:, 0]
    e_z = xs[:, 2] - y_ref[:, 1]
    w_u2 = np.square(np.asarray(w_accel, dtype=float))
    return float(
        w_track * (e_x @ e_x + e_z @ e_z)
        + np.sum(np.square(u) * w_u2)
        + w_arm_offset**2 * (xs[:, 1] @ xs[:, 1])
    )
