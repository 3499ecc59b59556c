"""The task-space MPC (paper section 2.2, eq. 2-12) as condensed QPs solved by DAQP.

Over ``x(1..N)``, ``y(1..N)``, ``u(0..N-1)`` it minimises::

    W_y sum_k ||y(k) - y_d(k)||^2 + sum_k ||diag(w_u) u(k)||^2 + sum_k (w_pAx p_Ax(k))^2

subject to the double-integrator dynamics from ``x(0) = x0``, hard input bounds and state bounds
(soft with an exact L1 penalty, see :class:`~vinespray.mpc.config.MPCConfig`).

The x axis (``a_Bx``, ``a_Ax``) and the z axis (``a_Sz``) do not interact, so each is a QP in its
own accelerations ``U`` (condensed: the states are linear in ``U`` and ``theta = [p0, v0, r]``)::

    minimise 1/2 U' H U + (F theta)' U
    s.t. u_min <= U <= u_max,  x_min - S_theta theta <= S_u U <= x_max - S_theta theta

``H``, ``F``, ``S_u`` and ``S_theta`` are built once per configuration and set up in a
``daqp.Model`` (one per axis); a solve updates only the linear term and the state rows' bounds,
and starts from the previous solve's active set shifted one step (a receding horizon's active set
changes little from one step to the next).

Soft state bounds, exactly: the hard-bounded QP's solution is the L1-penalised one when its
state-bound multipliers are at most ``state_penalty``. When they are not, or the hard bounds
cannot hold (e.g. a measured state outside them), the axis is solved again with explicit slack
variables at a linear cost (a second model, built on first need). DAQP's own soft constraints
are not used: their penalty is quadratic, and with a linear weight and a tiny quadratic one they
returned wrong "optimal" solutions here (daqp 0.11, state_penalty 1e3), as did its implicit warm
start (the active set a model keeps) after such a solve; the warm start is given explicitly.

Unconstrained fast path: an axis whose previous solve had no active bound first computes its
unconstrained optimum (one mat-vec of a gain; on short horizons one mat-vec for both axes); if
that violates no bound it is the answer and DAQP is not called: 45-64 % of the solves on the
closed-loop sequences of ``benchmarks/bench_mpc.py``, each a few times cheaper than a solve
through DAQP's Python interface (that script measures the whole against the previous solver).
"""

from __future__ import annotations

import enum
import logging
import math
import time
from dataclasses import dataclass
from functools import cached_property
from typing import NoReturn

import daqp
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from vinespray.errors import SolverError, VinesprayError
from vinespray.mpc.config import MPCConfig
from vinespray.mpc.model import prediction_matrices, rollout_channels

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

_AXES = ((0, 1), (2,))  # channels (0 base x, 1 arm x, 2 spray z) of the x and the z axis
_ACTIVE, _LOWER = 1, 2  # DAQP constraint sense bits: in the active set, on its lower bound

_DAQP_INF = 1e30  # what DAQP takes for an infinite bound
_DENSE_GAIN_MAX_ENTRIES = 150_000  # above this, an axis' states by integration (long horizons)
_max = np.maximum.reduce  # an array's largest value (ndarray.max without its Python wrapper)


class SolveStatus(enum.StrEnum):
    """Outcome of a solve."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"  # only possible with hard state bounds
    MAX_ITER = "max_iter"
    NUMERICAL = "numerical_error"


# DAQP's exit flags (2: optimal with a soft slack); the rest (cycling, ...) are numerical.
_EXIT = {1: SolveStatus.OPTIMAL, 2: SolveStatus.OPTIMAL, -1: SolveStatus.INFEASIBLE}
_EXIT |= {-4: SolveStatus.MAX_ITER}


class MPCInputError(VinesprayError, ValueError):
    """``x0`` or ``y_ref`` given to :meth:`TaskSpaceMPC.solve` has a wrong shape or value."""


@dataclass(frozen=True, eq=False)
class Solution:
    """One MPC solve (in the spirit of ``qpsolvers.Solution``).

    Arrays (read-only): ``u`` (N, 3) inputs [m/s^2] at steps ``0..N-1``; ``x`` (N+1, 6) states at
    steps ``0..N`` (``x[0]`` is ``x0``); ``y`` (N, 2) outputs ``[p_Sx, p_Sz]`` [m] at steps
    ``1..N`` (NaN for an axis whose solve failed). ``status`` how the solve ended;
    ``iterations`` DAQP's active-set changes (summed over the axes); ``solve_time_s`` the wall
    time of :meth:`TaskSpaceMPC.solve`; ``slack_max``
    [m or m/s] the largest state-bound violation (0 when every state bound holds to the
    tolerance). ``dual_u`` (N, 3) and ``dual_x`` (N, 6) (aligned with ``x[1:]``) are the
    multipliers of the bounds: the derivative of the optimal criterion (penalty included) with
    respect to the bound's value (0 where free, ``+-state_penalty`` where softened).
    """

    u: FloatArray
    x: FloatArray
    y: FloatArray
    status: SolveStatus
    iterations: int
    solve_time_s: float
    slack_max: float
    _y_ref: FloatArray
    _weights: tuple[float, float, FloatArray]  # W_y, w_pAx^2, w_u^2 (3,)
    _lams: tuple[tuple[_Axis, FloatArray], ...]  # DAQP's multipliers of the axes it solved

    @property
    def found(self) -> bool:
        """True when the solve ended optimal."""
        return self.status is SolveStatus.OPTIMAL

    @cached_property
    def objective(self) -> float:
        """The criterion of eq. 8 (without the penalty of softened state bounds)."""
        w_track, w_arm, w_u2 = self._weights
        e = self.y - self._y_ref
        p_arm = self.x[1:, 1]
        return float(
            w_track * np.vdot(e, e) + np.sum(np.square(self.u) @ w_u2) + w_arm * (p_arm @ p_arm)
        )

    @cached_property
    def _duals(self) -> tuple[FloatArray, FloatArray]:
        n = self.u.shape[0]
        dual_u, dual_x = np.zeros((n, 3)), np.zeros((n, 6))
        for ax, lam in self._lams:
            # DAQP's lam is the derivative of the optimal cost with respect to -bound.
            xs, us, ys = _layout(n)
            flat = np.zeros(ys.stop)
            flat[ax.gather[: ax.n_u]] = -lam[: ax.n_u]
            flat[ax.gather[ax.n_u + ax.rows]] = -lam[ax.n_u :]
            dual_u += flat[us].reshape(n, 3)
            dual_x += flat[xs].reshape(n + 1, 6)[1:]
        for arr in (dual_u, dual_x):
            arr.setflags(write=False)
        return dual_u, dual_x

    @property
    def dual_u(self) -> FloatArray:
        """(N, 3) multipliers of the bounds of ``u``."""
        return self._duals[0]

    @property
    def dual_x(self) -> FloatArray:
        """(N, 6) multipliers of the bounds of ``x[1:]``."""
        return self._duals[1]

    @property
    def n_active(self) -> int:
        """The number of bounds with a nonzero multiplier."""
        return int(np.count_nonzero(self.dual_u) + np.count_nonzero(self.dual_x))


class _Axis:
    """The condensed QP of one axis in a ``daqp.Model``.

    ``U`` (nc N,): its channels' accelerations, channel by channel; ``theta`` (2 nc + N,):
    ``[p0 (nc), v0 (nc), r (N)]``. Its *rows* (3 nc N,) are, per kind (acceleration, position,
    velocity) and channel, N steps: ``[U, S_u U + S_theta theta]``. DAQP sees ``U`` with simple
    bounds and the bounded position and velocity rows (``rows``, (m,) indices into the
    ``S_u U + S_theta theta`` part) as constraints.
    """

    def __init__(self, cfg: MPCConfig, channels: tuple[int, ...], tol: float) -> None:
        n_steps, dt = cfg.horizon, cfg.dt
        nc = len(channels)
        n_u = self.n_u = nc * n_steps
        phi_p, phi_v = prediction_matrices(n_steps, dt)
        eye = np.eye(n_steps)
        steps = dt * np.arange(1, n_steps + 1)
        s_u = np.zeros((2 * n_u, n_u))
        s_theta = np.zeros((2 * n_u, 2 * nc + n_steps))
        for i in range(nc):
            p, v, cols = (slice(j * n_steps, (j + 1) * n_steps) for j in (i, nc + i, i))
            s_u[p, cols], s_u[v, cols] = phi_p, phi_v
            s_theta[p, i], s_theta[p, nc + i], s_theta[v, nc + i] = 1.0, steps, 1.0
        # J = W_y |sum_c p_c - r|^2 + sum_c |w_u,c a_c|^2 + |w_pAx p_Ax|^2
        #   = U' hess U + 2 theta' lin' U + const = 1/2 U' H U + (F theta)' U + const.
        e_u = s_u[:n_u].reshape(nc, n_steps, -1).sum(axis=0)
        e_theta = s_theta[:n_u].reshape(nc, n_steps, -1).sum(axis=0)
        e_theta[:, 2 * nc :] -= eye
        hess = cfg.w_track * (e_u.T @ e_u)
        lin = cfg.w_track * (e_u.T @ e_theta)
        for i, c in enumerate(channels):
            blk = slice(i * n_steps, (i + 1) * n_steps)
            hess[blk, blk] += cfg.w_accel[c] ** 2 * eye
            if c == 1:  # the arm offset
                hess += cfg.w_arm_offset**2 * (s_u[blk].T @ s_u[blk])
                lin += cfg.w_arm_offset**2 * (s_u[blk].T @ s_theta[blk])
        # [F; 0; S_theta] (4 n_u, n_theta): theta's part of the linear term and of the rows
        self.fc_theta = np.vstack((2.0 * lin, np.zeros((n_u, s_theta.shape[1])), s_theta))
        gain_u = -scipy.linalg.cho_solve(scipy.linalg.cho_factor(hess), lin)  # U unconstrained
        # Small horizons: rows from matrices (one mat-vec each); long ones: by integration.
        self.dense = 3 * n_u * s_theta.shape[1] <= _DENSE_GAIN_MAX_ENTRIES
        self.gain_u = gain_u
        if self.dense:
            self.gain = np.vstack((gain_u, s_u @ gain_u + s_theta))  # rows, unconstrained
            self.rows_u = np.vstack((np.eye(n_u), s_u))  # rows = rows_u U + [0; S_theta theta]
        self.dt = dt
        lo = np.array([*cfg.u_min, *cfg.x_min])
        hi = np.array([*cfg.u_max, *cfg.x_max])
        kinds = [3 * kind + c for kind in range(3) for c in channels]  # in [u, x] per block
        self.lo = np.repeat(lo[kinds], n_steps)
        self.hi = np.repeat(hi[kinds], n_steps)
        self.tol = tol
        # DAQP: U in [u_min, u_max]; bounded state rows (p_Bx is free) in their bounds.
        self.rows = np.flatnonzero(np.isfinite(self.lo[n_u:]) | np.isfinite(self.hi[n_u:]))
        r = self.rows
        contiguous = r.size > 0 and r[-1] - r[0] + 1 == r.size
        self.row_sel = slice(int(r[0]), int(r[-1]) + 1) if contiguous else r
        self.s_rows = s_u[self.rows]  # DAQP's constraint matrix
        # DAQP's bounds [upper; lower] (2, n_u + m), their state rows updated in place
        bounds = np.empty((2, n_u + self.rows.size))
        bounds[0] = np.minimum(self.hi[np.r_[:n_u, n_u + self.rows]], _DAQP_INF)
        bounds[1] = np.maximum(self.lo[np.r_[:n_u, n_u + self.rows]], -_DAQP_INF)
        self.upper, self.lower = bounds[0], bounds[1]
        self.x_bounds_now = bounds[:, n_u:]
        self.x_bounds = self.x_bounds_now.copy()  # [x_max; x_min] of the bounded rows
        self.x_hi, self.x_lo = self.x_bounds
        self.sense = np.zeros(self.upper.size, dtype=np.int32)
        self.h = 2.0 * hess
        self.penalty = cfg.state_penalty
        self.slack: daqp.Model | None = None  # built on first need, see _solve_slack
        self.model = daqp.Model()
        exitflag, _ = self.model.setup(
            self.h, np.zeros(n_u), self.s_rows, self.upper, self.lower, self.sense
        )
        if exitflag < 0:
            raise SolverError(f"DAQP set-up of the MPC failed (exit flag {exitflag})")
        self.model.settings = {"primal_tol": tol, "iter_limit": cfg.max_iter}
        self.cold = True  # the next DAQP solve starts from an empty active set
        self.guess = self.sense  # else from this sense (active set), see _shifted
        self.last = np.arange(n_steps - 1, self.sense.size, n_steps)  # each block's last step
        self.channels = channels
        ref_col = 1 if channels == (2,) else 0  # this axis' column of y_ref
        # Columns of theta_all = [x0 (6), y_ref.ravel() (2N)] making this axis' theta.
        self.theta_cols = np.concatenate(
            [list(channels), [3 + c for c in channels], 6 + ref_col + 2 * np.arange(n_steps)]
        ).astype(np.intp)
        self.gather = _axis_gather(channels, n_steps)  # its rows in the flat solution
        self.gather_z = self.gather - 6  # ... in its part after x(0)

    def _rows(self, a: FloatArray, theta: FloatArray, c_all: FloatArray | None) -> FloatArray:
        """The rows (3 nc N,) for accelerations ``a`` (nc N,); ``c_all = [0; S_theta theta]``
        (3 nc N,), which short horizons use (long ones integrate)."""
        if self.dense:
            assert c_all is not None
            return self.rows_u @ a + c_all
        nc = len(self.channels)
        p, v = rollout_channels(theta[:nc], theta[nc : 2 * nc], a.reshape(nc, -1), self.dt)
        return np.concatenate((a, p.reshape(-1), v.reshape(-1)))

    def unconstrained(self, theta_all: FloatArray) -> FloatArray:
        """The rows (3 nc N,) at the unconstrained optimum for ``theta_all = [x0,
        y_ref.ravel()]``."""
        theta = theta_all[self.theta_cols]
        if self.dense:
            return self.gain @ theta
        return self._rows(self.gain_u @ theta, theta, None)

    def violation(self, rows: FloatArray) -> float:
        """How far the rows are outside their bounds (<= 0 inside)."""
        return float(_max(np.maximum(self.lo - rows, rows - self.hi)))

    def solve(self, theta_all: FloatArray) -> tuple[int, int, FloatArray, FloatArray, bool]:
        """DAQP's exit flag, its iterations, the rows (3 nc N,), DAQP's multipliers (n_u + m,)
        and whether state bounds were softened, for ``theta_all = [x0, y_ref.ravel()]``."""
        theta = theta_all[self.theta_cols]
        n_u = self.n_u
        fc = self.fc_theta @ theta  # [F theta, 0, S_theta theta]
        f, c_all = fc[:n_u], fc[n_u:]
        np.subtract(self.x_bounds, c_all[n_u:][self.row_sel], out=self.x_bounds_now)
        warm = not self.cold
        self.model.update(
            f=f, bupper=self.upper, blower=self.lower, sense=self.guess if warm else self.sense
        )
        a, _, exitflag, info = self.model.solve()
        iterations = int(info["iterations"])
        if exitflag < 0 and warm:  # e.g. a guess of dependent rows: start again, cold
            self.model.update(sense=self.sense)
            a, _, exitflag, info = self.model.solve()
            iterations += int(info["iterations"])
        lam = info["lam"]
        lam_x = lam[n_u:]
        price = _max(np.abs(lam_x)) if lam_x.size else 0.0  # of a state bound
        if self.penalty < math.inf and (exitflag < 0 or price > self.penalty):
            # the hard bounds cannot hold, or at a price above the penalty: soften them
            exitflag, more, a, lam = self._solve_slack(f, c_all[n_u:][self.row_sel])
            self.cold = True
            return exitflag, iterations + more, self._result(a, theta, c_all, exitflag), lam, True
        self.cold = exitflag < 0 or not lam.any()  # failed, or nothing active: start afresh
        if not self.cold:
            self.guess = self._shifted(lam)
        return exitflag, iterations, self._result(a, theta, c_all, exitflag), lam, False

    def _result(
        self, a: FloatArray, theta: FloatArray, c_all: FloatArray, exitflag: int
    ) -> FloatArray:
        """The rows of DAQP's solution ``a``; NaN where the solve failed."""
        if exitflag < 0:
            return np.full(3 * self.n_u, math.nan)
        return self._rows(a, theta, c_all)

    def _solve_slack(self, f: FloatArray, c: FloatArray) -> tuple[int, int, FloatArray, FloatArray]:
        """The L1-softened QP with explicit slacks ``s`` (m,) >= 0, one per bounded state row,
        at a linear cost ``state_penalty`` each::

            minimise 1/2 U' H U + f' U + rho sum(s)
            s.t. U in [u_min, u_max], S U - s <= x_max - c, S U + s >= x_min - c

        (its Hessian is singular in ``s``, which DAQP regularises by proximal-point iterations,
        exact at convergence). Returns the exit flag, iterations, ``U`` and the multipliers laid
        out as the hard model's (a row's two sides summed)."""
        n_u, m = self.n_u, self.rows.size
        inf = np.full(m, _DAQP_INF)
        upper = np.concatenate((self.upper[:n_u], inf, self.x_hi - c, inf))
        lower = np.concatenate((self.lower[:n_u], np.zeros(m), -inf, self.x_lo - c))
        f_s = np.concatenate((f, np.full(m, self.penalty)))
        if self.slack is None:
            h = np.zeros((n_u + m, n_u + m))
            h[:n_u, :n_u] = self.h
            s_rows = self.s_rows
            a = np.block([[s_rows, -np.eye(m)], [s_rows, np.eye(m)]])
            self.slack = daqp.Model()
            sense = np.zeros(upper.size, dtype=np.int32)
            self.slack.setup(h, f_s, a, upper, lower, sense)
            self.slack.settings = self.model.settings
        else:
            self.slack.update(f=f_s, bupper=upper, blower=lower)
        x, _, exitflag, info = self.slack.solve()
        lam = info["lam"]
        lam_rows = lam[n_u + m : n_u + 2 * m] + lam[n_u + 2 * m :]
        return exitflag, int(info["iterations"]), x[:n_u], np.concatenate((lam[:n_u], lam_rows))

    def _shifted(self, lam: FloatArray) -> NDArray[np.int32]:
        """The next solve's guess (a DAQP sense array): the bounds active now (multiplier
        nonzero), one step earlier; a bound active at the last step also stays there (a bound
        held to the horizon's end moves with it). A wrong guess only costs iterations."""
        bits = _ACTIVE * (lam != 0.0) + _LOWER * (lam < 0.0)
        guess = np.empty_like(self.sense)
        guess[:-1] = bits[1:]  # (the rows are whole blocks of N steps, in step order)
        guess[self.last] = bits[self.last]  # (the next block's step 0 does not move here)
        return guess


def _layout(n: int) -> tuple[slice, slice, slice]:
    """Slices of the flat solution (6 (N+1) + 3 N + 2 N,) holding x(0..N), u(0..N-1) and
    y(1..N)."""
    x = slice(0, 6 * (n + 1))
    u = slice(x.stop, x.stop + 3 * n)
    return x, u, slice(u.stop, u.stop + 2 * n)


def _axis_gather(channels: tuple[int, ...], n: int) -> NDArray[np.intp]:
    """Indices into the flat solution of an axis' rows: per kind (a, p, v), per channel, per
    step."""
    u = _layout(n)[1]
    k = np.arange(n)
    parts = [u.start + 3 * k + c for c in channels]  # a_c(k), k = 0..N-1
    parts += [6 * (k + 1) + 3 * kind + c for kind in (0, 1) for c in channels]  # p_c, v_c(k+1)
    return np.concatenate(parts).astype(np.intp)


class TaskSpaceMPC:
    """The paper's task-space MPC for one configuration; keep it and call :meth:`solve`.

    Construction builds and sets up the condensed QPs (``O(N^3)``); :meth:`solve` warm starts
    from the previous solve's active set. Call :meth:`reset` to forget it (a stale warm start
    only costs work, never accuracy).

    A failed solve (iteration limit, numerical trouble, or an infeasible problem when the state
    bounds are hard) raises :class:`~vinespray.errors.SolverError` whose ``problem`` holds
    ``x0``, ``y_ref``, ``status`` and ``iterations``; with ``check=False`` the
    :class:`Solution` is returned instead, with ``found`` False and its status.
    """

    def __init__(self, cfg: MPCConfig | None = None, *, tol: float = 1e-9) -> None:
        self.cfg = cfg if cfg is not None else MPCConfig()
        self.tol = tol
        self._axes = tuple(_Axis(self.cfg, channels, tol) for channels in _AXES)
        # Short horizons: out[6:] (x(1..N), u, y) at the unconstrained optimum = gain @ theta.
        self._gain: FloatArray | None = None
        n = self.cfg.horizon
        xs, _, ys = _layout(n)
        if all(ax.dense for ax in self._axes):
            gain = np.zeros((ys.stop, 6 + 2 * n))
            for ax in self._axes:
                gain[np.ix_(ax.gather, ax.theta_cols)] = ax.gain
            p_rows = np.arange(6, xs.stop, 6)  # p_Bx(k), k = 1..N
            gain[ys.start : ys.stop : 2] = gain[p_rows] + gain[p_rows + 1]
            gain[ys.start + 1 : ys.stop : 2] = gain[p_rows + 2]
            self._gain = gain[6:]
            lo, hi = np.full(ys.stop, -math.inf), np.full(ys.stop, math.inf)
            for ax in self._axes:
                lo[ax.gather], hi[ax.gather] = ax.lo, ax.hi
            self._lo, self._hi = lo[6:], hi[6:]
        self._weights = (
            self.cfg.w_track,
            self.cfg.w_arm_offset**2,
            np.square(np.array(self.cfg.w_accel)),
        )

    @property
    def horizon(self) -> int:
        """N, prediction steps."""
        return self.cfg.horizon

    def reset(self) -> None:
        """Forget the warm start (which only saves work: the solutions do not depend on it)."""
        for ax in self._axes:
            ax.cold = True

    def solve(
        self, x0: ArrayLike, y_ref: ArrayLike, *, warm_start: bool = True, check: bool = True
    ) -> Solution:
        """Solve the MPC from state ``x0`` (6,) for the desired output ``y_ref`` (N, 2)
        ``[p_Sx, p_Sz]`` [m] at steps ``1..N``; ``warm_start=False`` starts from an empty
        active set.

        Raises :class:`MPCInputError` for a wrong shape or a non-finite value, and
        :class:`~vinespray.errors.SolverError` when the solve fails (unless ``check=False``).
        """
        t_start = time.perf_counter()
        x0a, yra, theta = self._parse(x0, y_ref)
        n = self.cfg.horizon
        xs, us, ys = _layout(n)
        out = np.empty(ys.stop)
        out[:6] = x0a
        status = SolveStatus.OPTIMAL
        iterations = 0
        slack_max = 0.0
        lams: list[tuple[_Axis, FloatArray]] = []
        axes = self._axes
        if not warm_start:
            for ax in axes:
                ax.cold = True
        # An axis whose last solve had active bounds goes to DAQP at once; the others check
        # their unconstrained optimum first (short horizons: all in one mat-vec).
        gain = self._gain if all(ax.cold for ax in axes) else None
        if gain is not None:
            z = out[6:]
            np.dot(gain, theta, out=z)
            viol = np.maximum(self._lo - z, z - self._hi)
            if _max(viol) <= self.tol:
                violated: list[bool] = [False] * len(axes)
            else:
                violated = [_max(viol[ax.gather_z]) > self.tol for ax in axes]
        else:
            violated = []
            for ax in axes:
                if ax.cold:
                    rows = ax.unconstrained(theta)
                    out[ax.gather] = rows
                violated.append(not ax.cold or ax.violation(rows) > self.tol)
        for ax, bad in zip(axes, violated, strict=True):
            if not bad:
                continue  # the unconstrained optimum: nothing active, the next guess
            exitflag, iters, rows, lam, softened = ax.solve(theta)
            out[ax.gather] = rows
            lams.append((ax, lam))
            iterations += iters
            if softened and (viol_ax := ax.violation(rows)) > self.tol:
                slack_max = max(slack_max, viol_ax)
            if _EXIT.get(exitflag) is not SolveStatus.OPTIMAL:
                status = _EXIT.get(exitflag, SolveStatus.NUMERICAL)
        if lams or gain is None:
            x = out[xs].reshape(n + 1, 6)
            y = out[ys].reshape(n, 2)
            np.add(x[1:, 0], x[1:, 1], out=y[:, 0])
            y[:, 1] = x[1:, 2]
        out.setflags(write=False)  # the solution's arrays are read-only views of out
        x, y = out[xs].reshape(n + 1, 6), out[ys].reshape(n, 2)
        sol = Solution(
            u=out[us].reshape(n, 3),
            x=x,
            y=y,
            status=status,
            iterations=iterations,
            solve_time_s=time.perf_counter() - t_start,
            slack_max=slack_max,
            _y_ref=yra,
            _weights=self._weights,
            _lams=tuple(lams),
        )
        if status is not SolveStatus.OPTIMAL:
            log.warning("MPC solve ended %s after %d iterations", status.value, iterations)
            if check:
                raise SolverError(
                    f"MPC solve failed: {status.value} after {iterations} iterations",
                    problem={
                        "x0": x0a.copy(),
                        "y_ref": yra.copy(),
                        "status": status.value,
                        "iterations": iterations,
                    },
                )
        return sol

    def _parse(self, x0: ArrayLike, y_ref: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``x0`` (6,), ``y_ref`` (N, 2) and ``theta = [x0, y_ref.ravel()]`` (6 + 2N,), new
        arrays."""
        n = self.cfg.horizon
        try:
            x0a = np.array(x0, dtype=np.float64)
            yra = np.array(y_ref, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MPCInputError(f"x0/y_ref: expected arrays of numbers ({exc})") from None
        if x0a.shape != (6,):
            raise MPCInputError(f"x0: shape {x0a.shape}, expected (6,)")
        if yra.shape != (n, 2):
            raise MPCInputError(f"y_ref: shape {yra.shape}, expected ({n}, 2) for horizon {n}")
        theta = np.concatenate((x0a, yra.reshape(-1)))
        if not np.isfinite(theta).all():
            self._check_finite(theta)
        return x0a, yra, theta

    @staticmethod
    def _check_finite(theta: FloatArray) -> NoReturn:
        """Raise :class:`MPCInputError` naming the first non-finite value of ``theta``."""
        i = int(np.argmin(np.isfinite(theta)))
        where = f"x0[{i}]" if i < 6 else f"y_ref[{(i - 6) // 2}, {(i - 6) % 2}]"
        raise MPCInputError(f"{where} = {theta[i]}: must be finite")
