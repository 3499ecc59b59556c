"""Forward kinematics and the 4-D task Jacobian of the Gen3 with its sprayer.

All quantities are in the **arm-base frame** (Kinova's base frame, z up, canopy on +y) unless a
name says ``world``; the world frame is the arm-base frame shifted by the vehicle position along x
and the mount offset (no rotation): ``p_world = p_arm + (base_x, 0, 0) + mount_offset``.

**Roll of the spray frame.** With the spray frame axes ``x_s, y_s, z_s`` (``z_s`` = spray
direction) expressed in the arm-base frame and ``e_z`` the upward vertical::

    roll = atan2(x_s . e_z, y_s . e_z)

i.e. the rotation about the spray direction that takes the *level* frame (``x_s`` horizontal,
``y_s`` in the vertical plane through ``z_s`` and pointing up-ish) to the current one; roll = 0 is
level and positive roll is a right-handed turn about ``z_s``. It is undefined only when the spray
direction is vertical. The Jacobian's 4th row is the exact derivative ``d roll / dq``; for an
angular velocity ``w`` of the spray frame::

    d roll / dt = w . ((b x_s - a y_s) x e_z) / (a^2 + b^2),  a = x_s . e_z,  b = y_s . e_z

which equals the angular velocity component along the spray direction, ``w . z_s``, whenever the
spray direction is horizontal (and differs from it by a pitch/yaw coupling when it is tilted).

Implementation: MuJoCo's ``mj_kinematics`` + ``mj_comPos`` + ``mj_jacSite`` on a kept ``MjData`` of
the arm-only model; results are written into preallocated buffers.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vinespray.robot.config import RobotConfig
from vinespray.robot.model import (
    FLANGE_SITE,
    SPRAY_SITE,
    kinematic_model,
    load_model,
    model_xml,
    template_limits,
)

FloatArray = NDArray[np.float64]

#: Below this value of (x_s . e_z)^2 + (y_s . e_z)^2 the spray direction is treated as vertical:
#: roll is then ill-defined and the roll row falls back to the spin rate w . z_s.
_VERTICAL_EPS = 1e-9


def manipulability(jac: FloatArray) -> float:
    """sqrt(det(J J^T)) [-] of a task Jacobian ``jac`` (4, 7) (mixed units: the roll row is in
    rad/rad); 0 at a singularity, NaN when ``jac`` is not finite.

    The product of the diagonal of the Cholesky factor of ``J J^T`` (MuJoCo's in-place
    ``mju_cholFactor``): measured 9 us per control step faster than ``np.linalg.det`` here,
    the same to 1e-12 relative.
    """
    gram = jac.dot(jac.T)  # (4, 4) J J^T
    if not math.isfinite(gram.sum()):
        return math.nan  # bad data, not a singularity
    rank = mujoco.mju_cholFactor(gram, 1e-30)  # in place: its Cholesky factor L (lower)
    return math.prod(gram.diagonal().tolist()) if rank == 4 else 0.0  # prod diag L = sqrt det


def _pose(xpos: FloatArray, xmat: FloatArray) -> FloatArray:
    out = np.eye(4)
    out[:3, :3] = xmat.reshape(3, 3)
    out[:3, 3] = xpos
    return out


class Gen3Sprayer:
    """Kinematics of the Kinova Gen3 7-DoF holding the spray stick.

    ``q`` is always the (7,) vector of arm joint angles [rad]. Methods return fresh arrays, except
    :meth:`evaluate`, the fast path for controllers, which returns views of internal buffers that
    the next call overwrites.
    """

    def __init__(self, config: RobotConfig | None = None) -> None:
        self.config = config or RobotConfig()
        self._model = kinematic_model(self.config)
        self._data = mujoco.MjData(self._model)
        self._qpos = self._data.qpos
        self._spray_id = int(self._model.site(SPRAY_SITE).id)
        self._flange_id = int(self._model.site(FLANGE_SITE).id)
        self._p_spray = self._data.site_xpos[self._spray_id]
        self._r_spray = self._data.site_xmat[self._spray_id]
        self._jac = np.zeros((4, 7))
        self._jacp = self._jac[:3]
        self._jacr = np.zeros((3, 7))
        self._roll_weights = np.zeros(3)  # roll row = weights @ angular Jacobian
        self._roll_row = self._jac[3]
        mount = np.array(self.config.mount_offset, dtype=float)
        mount.setflags(write=False)
        self.mount_offset: FloatArray = mount
        self.limits = template_limits()
        self.q_min: FloatArray = self.limits.q_min
        self.q_max: FloatArray = self.limits.q_max
        self.qdot_max: FloatArray = self.limits.qdot_max
        self.tau_max: FloatArray = self.limits.tau_max
        self.q_preferred: FloatArray = self.limits.q_preferred
        self.n_joints = int(self._model.njnt)

    # ----------------------------------------------------------------------------- model
    def physics_model(self) -> mujoco.MjModel:
        """A fresh full model (vehicle + arm + actuators) built from the same settings."""
        return load_model(self.config)

    def model_xml(self) -> str:
        """The patched MJCF of the full model."""
        return model_xml(self.config)

    # ------------------------------------------------------------------------ fast path
    def _set(self, q: ArrayLike) -> None:
        self._qpos[:] = q
        mujoco.mj_kinematics(self._model, self._data)

    def _roll_and_row(self) -> float:
        """Roll [rad] of the current state; fills the Jacobian's roll row (needs ``_jacr``)."""
        r = self._r_spray.tolist()  # row-major: column 0 = x_s, column 1 = y_s, column 2 = z_s
        a = r[6]
        b = r[7]
        n2 = a * a + b * b
        w = self._roll_weights
        if n2 < _VERTICAL_EPS:
            w[0] = r[2]
            w[1] = r[5]
            w[2] = r[8]
        else:
            w[0] = (b * r[3] - a * r[4]) / n2
            w[1] = (a * r[1] - b * r[0]) / n2
            w[2] = 0.0
        np.dot(w, self._jacr, out=self._roll_row)
        return math.atan2(a, b)

    def evaluate(self, q: ArrayLike) -> tuple[FloatArray, float, FloatArray]:
        """Spray position (3,) [m], roll [rad] and task Jacobian (4, 7) at ``q`` in one pass.

        The arrays are internal buffers, overwritten by the next call: copy them to keep them.
        """
        self._qpos[:] = q
        model, data = self._model, self._data
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, self._jacp, self._jacr, self._spray_id)
        roll = self._roll_and_row()
        return self._p_spray, roll, self._jac

    # ---------------------------------------------------------------------- public API
    def flange_pose(self, q: ArrayLike) -> FloatArray:
        """(4, 4) homogeneous pose of the tool flange in the arm-base frame."""
        self._set(q)
        i = self._flange_id
        return _pose(self._data.site_xpos[i], self._data.site_xmat[i])

    def spray_pose(self, q: ArrayLike) -> FloatArray:
        """(4, 4) pose of the spray frame in the arm-base frame (z axis = spray direction)."""
        self._set(q)
        return _pose(self._p_spray, self._r_spray)

    def spray_position(self, q: ArrayLike) -> FloatArray:
        """(3,) [m] spray frame origin in the arm-base frame."""
        self._set(q)
        return self._p_spray.copy()

    def spray_point_direction(self, q: ArrayLike) -> tuple[list[float], list[float]]:
        """Spray frame origin [m] and unit spray direction in the arm-base frame, as plain lists
        of 3 floats, from one forward-kinematics pass (cheap, for logging every step)."""
        self._set(q)
        r = self._r_spray
        return self._p_spray.tolist(), [float(r[2]), float(r[5]), float(r[8])]

    def spray_direction(self, q: ArrayLike) -> FloatArray:
        """(3,) unit spray direction (the spray frame's z axis) in the arm-base frame."""
        self._set(q)
        return self._r_spray.reshape(3, 3)[:, 2].copy()

    def roll(self, q: ArrayLike) -> float:
        """[rad] roll of the spray frame about the spray direction (0 = level, module doc)."""
        self._set(q)
        r = self._r_spray
        return math.atan2(float(r[6]), float(r[7]))

    def task_jacobian(self, q: ArrayLike) -> FloatArray:
        """(4, 7) J4D: ``[v_x, v_y, v_z, d roll/dt] = J4D @ qdot`` (arm-base frame).

        Rows in [m/s] and [rad/s] per [rad/s] of joint speed.
        """
        return self.evaluate(q)[2].copy()

    def spray_jacobian(self, q: ArrayLike) -> FloatArray:
        """(6, 7) geometric Jacobian of the spray frame: ``[v; w] = J @ qdot`` (arm-base frame)."""
        self.evaluate(q)
        return np.vstack((self._jacp, self._jacr))

    def manipulability(self, q: ArrayLike) -> float:
        """sqrt(det(J4D J4D^T)) at ``q`` (:func:`manipulability`)."""
        return manipulability(self.evaluate(q)[2])

    # ------------------------------------------------------------------------- frames
    def arm_base_world(self, base_x: float = 0.0) -> FloatArray:
        """(3,) [m] arm-base origin in the world for the vehicle at ``base_x`` [m]."""
        return self.mount_offset + np.array([base_x, 0.0, 0.0])

    def to_world(self, p_arm: ArrayLike, base_x: float = 0.0) -> FloatArray:
        """Points (..., 3) [m] from the arm-base frame to the world (a translation)."""
        return np.asarray(p_arm, dtype=float) + self.arm_base_world(base_x)

    def to_arm(self, p_world: ArrayLike, base_x: float = 0.0) -> FloatArray:
        """Points (..., 3) [m] from the world to the arm-base frame."""
        return np.asarray(p_world, dtype=float) - self.arm_base_world(base_x)

    def spray_pose_world(self, q: ArrayLike, base_x: float = 0.0) -> FloatArray:
        """(4, 4) pose of the spray frame in the world for the vehicle at ``base_x`` [m]."""
        pose = self.spray_pose(q)
        pose[:3, 3] += self.arm_base_world(base_x)
        return pose
