"""The task-space MPC (paper section 2.2, eq. 2-12), solved exactly and fast.

Over ``x(1..N)``, ``y(1..N)``, ``u(0..N-1)`` it minimises::

    W_y sum_k ||y(k) - y_d(k)||^2 + sum_k ||diag(w_u) u(k)||^2 + sum_k (w_pAx p_Ax(k))^2

subject to the double-integrator dynamics from ``x(0) = x0``, hard input bounds and state bounds
(soft with an exact L1 penalty, see :class:`~vinespray.mpc.config.MPCConfig`).

How it is fast: the x axis (``a_Bx``, ``a_Ax``) and the z axis (``a_Sz``) do not interact, so each
is a separate condensed QP in its inputs only. Its Hessian is constant, so at construction the
unconstrained optimum is turned into a gain (one mat-vec per solve maps ``(x0, y_ref)`` to the
whole trajectory) and the bounded rows' response to their multipliers, ``D = S H^-1 S'``, is
precomputed. A solve computes the unconstrained trajectory and checks every bound; in the common
case nothing is violated and that is the exact answer. Otherwise the dual active-set method of
:mod:`vinespray.mpc.active_set` runs on the axis that needs it, warm started from the previous
solve's active set shifted by one step, and ends with an exact solve on the final active set. In
the closed loop that guess, or the set the same guess ended on before (the solver remembers it),
is usually the optimum: one Cholesky solve.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NoReturn

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from vinespray.errors import SolverError, VinesprayError
from vinespray.mpc.active_set import ActiveSetResult, Codes, DualActiveSet, Guess, SolveStatus
from vinespray.mpc.config import MPCConfig
from vinespray.mpc.model import prediction_matrices, rollout_channels

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

# One solve's numbers live in one flat array ``out`` (6 (N+1) + 3 N + 2 N,): the states
# x(0..N) row by row, then the inputs u(0..N-1), then the outputs y(1..N); ``Solution.x``, ``.u``
# and ``.y`` are reshaped views of it. Each axis works on its own rows, gathered from ``out``:
# per channel of the axis its accelerations a(0..N-1), positions p(1..N), velocities v(1..N).
_AXES = ((0, 1), (2,))  # channels (0 base x, 1 arm x, 2 spray z) of the x and the z axis
_DENSE_GAIN_MAX_ENTRIES = 600_000  # above this, per-axis input gains and a rollout
_EMPTY_I = np.zeros(0, dtype=np.intp)
_EMPTY_I.flags.writeable = False
_max = np.maximum.reduce  # an array's largest value (ndarray.max without its Python wrapper)


def _layout(n: int) -> tuple[slice, slice, slice]:
    """Slices of ``out`` holding x(0..N), u(0..N-1) and y(1..N)."""
    x = slice(0, 6 * (n + 1))
    u = slice(x.stop, x.stop + 3 * n)
    y = slice(u.stop, u.stop + 2 * n)
    return x, u, y


def _axis_gather(channels: tuple[int, ...], n: int) -> NDArray[np.intp]:
    """Indices into ``out`` of an axis' rows: per kind (a, p, v), per channel, per step."""
    _, u, _ = _layout(n)
    k = np.arange(n)
    parts = []
    for kind in range(3):
        for c in channels:
            if kind == 0:
                parts.append(u.start + 3 * k + c)  # a_c(k), k = 0..N-1
            else:
                parts.append(6 * (k + 1) + 3 * (kind - 1) + c)  # p_c / v_c at step k + 1
    return np.concatenate(parts).astype(np.intp)


class MPCInputError(VinesprayError, ValueError):
    """``x0`` or ``y_ref`` given to :meth:`TaskSpaceMPC.solve` has a wrong shape or value."""


@dataclass(frozen=True, eq=False)
class Solution:
    """One MPC solve (in the spirit of ``qpsolvers.Solution``).

    Arrays: ``u`` (N, 3) inputs [m/s^2] at steps ``0..N-1``; ``x`` (N+1, 6) states at steps
    ``0..N`` (``x[0]`` is ``x0``); ``y`` (N, 2) outputs ``[p_Sx, p_Sz]`` [m] at steps ``1..N``.
    The arrays are read-only. ``objective`` is the criterion of eq. 8 (without the penalty of
    softened state bounds), computed from them on first access; ``slack_max`` [m or m/s] the
    largest state-bound violation (0 when every state bound holds); ``n_active`` the number of
    bounds in the solution's active set; ``iterations`` the dual active-set steps taken (0 when the
    unconstrained optimum or the warm-started guess was it).

    ``active_u`` (N, 3) and ``active_x`` (N, 6) (aligned with ``x[1:]``) mark the bounds:
    ``-1``/``+1`` on the lower/upper bound, ``-2``/``+2`` beyond it (a softened state bound),
    ``0`` free. ``dual_u``, ``dual_x`` (same shapes) are the multipliers: the derivative of the
    optimal criterion with respect to the active bound's value (0 where free,
    ``+-state_penalty`` where softened). These four are computed on first access.
    """

    u: FloatArray
    x: FloatArray
    y: FloatArray
    status: SolveStatus
    iterations: int
    solve_time_s: float
    slack_max: float
    n_active: int
    # (W_y, weights of out[6:] squared, out[6:], y_ref.ravel()): what the objective needs
    _criterion: tuple[float, FloatArray, FloatArray, FloatArray] = field(repr=False)
    _bounds: tuple[tuple[IntArray, ActiveSetResult], ...] = field(default=(), repr=False)

    @property
    def found(self) -> bool:
        """True when the solve ended optimal."""
        return self.status is SolveStatus.OPTIMAL

    @cached_property
    def objective(self) -> float:
        """The criterion of eq. 8 (without the penalty of softened state bounds)."""
        w_track, weight, z, y_ref = self._criterion
        e = self.y.reshape(-1) - y_ref
        return float(w_track * np.vdot(e, e) + np.vdot(weight, z * z))

    @cached_property
    def _codes_duals(self) -> tuple[NDArray[np.int8], FloatArray]:
        """Codes and multipliers laid out like ``out`` (x, u, y)."""
        n = self.u.shape[0]
        size = _layout(n)[2].stop
        codes = np.zeros(size, dtype=np.int8)
        duals = np.zeros(size)
        for gather, res in self._bounds:
            codes[gather[res.active]] = -res.side
            duals[gather[res.active]] = res.mu_active
            codes[gather[res.saturated]] = -2 * res.saturated_side
            duals[gather[res.saturated]] = res.mu_saturated
        return codes, duals

    def _part(self, arr: Any, which: str) -> Any:
        n = self.u.shape[0]
        x, u, _ = _layout(n)
        if which == "u":
            return arr[u].reshape(n, 3)
        return arr[x].reshape(n + 1, 6)[1:]

    @property
    def active_u(self) -> NDArray[np.int8]:
        """(N, 3) bound codes of ``u``."""
        return self._part(self._codes_duals[0], "u")

    @property
    def active_x(self) -> NDArray[np.int8]:
        """(N, 6) bound codes of ``x[1:]``."""
        return self._part(self._codes_duals[0], "x")

    @property
    def dual_u(self) -> FloatArray:
        """(N, 3) multipliers of the bounds of ``u``."""
        return self._part(self._codes_duals[1], "u")

    @property
    def dual_x(self) -> FloatArray:
        """(N, 6) multipliers of the bounds of ``x[1:]``."""
        return self._part(self._codes_duals[1], "x")


class _Axis:
    """Condensed QP of one axis. Its inputs ``U`` are its channels' accelerations, stacked; its
    rows ``v`` (3 nc N) are, per kind (acceleration, position, velocity) and channel, N steps."""

    def __init__(self, cfg: MPCConfig, channels: tuple[int, ...], tol: float) -> None:
        n_steps, dt = cfg.horizon, cfg.dt
        nc = len(channels)
        n = nc * n_steps
        phi_p, phi_v = prediction_matrices(n_steps, dt)
        w_u = np.asarray(cfg.w_accel)[list(channels)]
        w_p = np.array([cfg.w_arm_offset if c == 1 else 0.0 for c in channels])
        # theta = [p0 (nc), v0 (nc), r (N)]; rows v = s_u U + s_theta theta.
        self.n_theta = 2 * nc + n_steps
        ref_col = 0 if channels[0] != 2 else 1  # this axis' column of y_ref
        eye = np.eye(n_steps)
        s_u = np.zeros((3 * n, n))
        s_theta = np.zeros((3 * n, self.n_theta))
        for i in range(nc):
            cols = slice(i * n_steps, (i + 1) * n_steps)
            for kind, phi in enumerate((eye, phi_p, phi_v)):
                rows = slice((kind * nc + i) * n_steps, (kind * nc + i + 1) * n_steps)
                s_u[rows, cols] = phi
                if kind == 1:
                    s_theta[rows, i] = 1.0
                    s_theta[rows, nc + i] = dt * np.arange(1, n_steps + 1)
                elif kind == 2:
                    s_theta[rows, nc + i] = 1.0
        pos = slice(nc * n_steps, 2 * nc * n_steps)
        # Criterion J = W_y |E v_pos - r|^2 + |w_u a|^2 + |w_p p|^2 with E summing the channels.
        sum_ch = np.hstack([eye] * nc)
        e_u = sum_ch @ s_u[pos]
        e_theta = sum_ch @ s_theta[pos]
        e_theta[:, 2 * nc :] -= eye
        hess = cfg.w_track * (e_u.T @ e_u)
        lin = cfg.w_track * (e_u.T @ e_theta)
        for i in range(nc):
            blk = slice(i * n_steps, (i + 1) * n_steps)
            p_rows = slice((nc + i) * n_steps, (nc + i + 1) * n_steps)
            hess[blk, blk] += w_u[i] ** 2 * eye
            hess += w_p[i] ** 2 * (s_u[p_rows].T @ s_u[p_rows])
            lin += w_p[i] ** 2 * (s_u[p_rows].T @ s_theta[p_rows])
        # J = U' hess U + 2 U' lin theta + const, so H = 2 hess and U_unc = -hess^-1 lin theta.
        chol = scipy.linalg.cholesky(hess, lower=True)
        self.gain_u = -scipy.linalg.cho_solve((chol, True), lin)  # (n, n_theta)
        self.gain_v = s_u @ self.gain_u + s_theta  # (3n, n_theta): rows at the optimum
        # D = S H^-1 S' = W'W / 2 with W = L^-1 S'.
        w = scipy.linalg.solve_triangular(chol, s_u.T, lower=True)
        d = 0.5 * (w.T @ w)
        lows = np.array([*cfg.u_min, *cfg.x_min])
        highs = np.array([*cfg.u_max, *cfg.x_max])
        kinds = [(kind, c) for kind in range(3) for c in channels]
        # Index into [u_min, x_min] of each block: a_c -> c, p_c -> 3 + c, v_c -> 6 + c.
        where = np.array([3 * kind + c for kind, c in kinds])
        lo = np.repeat(lows[where], n_steps)
        hi = np.repeat(highs[where], n_steps)
        rho = np.repeat(
            [math.inf if kind == 0 else cfg.state_penalty for kind, _ in kinds], n_steps
        )
        self.qp = DualActiveSet(d, lo, hi, rho, tol=tol, max_iter=cfg.max_iter)
        self.channels = channels
        self.n_steps = n_steps
        self.gather = _axis_gather(channels, n_steps)  # its rows in ``out``
        self.gather_z = self.gather - 6  # its rows in ``out[6:]``
        # Per row: the same bound one step earlier (-1 at step 0). Per code (a row on one of its
        # bounds, see vinespray.mpc.active_set): what it becomes in the next solve's guess, the
        # code one step earlier and, at the last step, itself; in ascending order, so a shifted
        # ascending set stays ascending.
        step = np.arange(3 * n) % n_steps
        self.row_earlier = np.where(step > 0, np.arange(3 * n) - 1, -1).astype(np.intp)
        self.code_next: list[Codes] = [
            (c - 1,) * (s > 0) + (c,) * (s == n_steps - 1)
            for c, s in enumerate(np.tile(step, 2).tolist())
        ]
        # This axis' output y(1..N) (column 0: the sum of its channels' positions, 1: height)
        # in ``out``, and where its channels' positions p(1..N) sit in its rows.
        y_slice = _layout(n_steps)[2]
        self.y_slice = slice(y_slice.start + ref_col, y_slice.stop, 2)
        self.p_slices = tuple(slice((nc + i) * n_steps, (nc + i + 1) * n_steps) for i in range(nc))
        # Columns of theta_all = [x0 (6), y_ref.ravel() (2N)] making this axis' theta.
        self.theta_cols = np.concatenate(
            [list(channels), [3 + c for c in channels], 6 + ref_col + 2 * np.arange(n_steps)]
        ).astype(np.intp)
        self.warm: ActiveSetResult | None = None

    def warm_start(self) -> tuple[Codes, IntArray, IntArray]:
        """The previous active set (as codes) and saturated rows and sides, shifted one step
        earlier; nothing without a previous solve. A bound active at the last step also stays
        active there: the end-of-horizon bound moves with the horizon's end (e.g. the arm
        offset reaching its bound at the end), a bound held over the whole horizon stays held.
        A wrong guess costs exact re-solves, never accuracy."""
        prev = self.warm
        if prev is None:
            return (), _EMPTY_I, _EMPTY_I
        codes = prev.codes
        if codes is None:
            codes = self.qp.codes(prev.active, prev.side)
        succ = self.code_next
        guess = tuple([s for c in codes for s in succ[c]])
        saturated, saturated_side = prev.saturated, prev.saturated_side
        if saturated.size:
            earlier = self.row_earlier[saturated]
            keep = earlier >= 0
            saturated, saturated_side = earlier[keep], saturated_side[keep]
        return guess, saturated, saturated_side

    def warm_guess(self) -> Guess | None:
        """:meth:`warm_start` as a :class:`~vinespray.mpc.active_set.Guess` (``None`` without
        a previous solve)."""
        if self.warm is None:
            return None
        codes, saturated, saturated_side = self.warm_start()
        c = np.array(codes, dtype=np.intp)
        m = self.qp.m
        return Guess(c % m, np.where(c >= m, 1, -1).astype(np.intp), saturated, saturated_side)

    def write_outputs(self, out: FloatArray, v: FloatArray) -> None:
        """Fill this axis' column of y(1..N) in ``out`` from its rows ``v`` (3 nc N,)."""
        y = out[self.y_slice]
        p = self.p_slices
        if len(p) == 2:
            np.add(v[p[0]], v[p[1]], out=y)
        else:
            y[...] = v[p[0]]


class TaskSpaceMPC:
    """The paper's task-space MPC for one configuration; keep it and call :meth:`solve`.

    Construction factors the QP once (``O(N^3)``; for ``N = 400`` about a second and ~60 MB).
    :meth:`solve` is cheap and warm starts from the previous solve; it also remembers where
    recent guesses ended. Call :meth:`reset` to forget both; a stale warm start or memory only
    costs work, never accuracy.

    A failed solve (iteration limit, numerical trouble, or an infeasible problem when the state
    bounds are hard) raises :class:`~vinespray.errors.SolverError` whose ``problem`` holds
    ``x0``, ``y_ref``, ``status`` and ``iterations``; with ``check=False`` the
    :class:`Solution` is returned instead, with ``found`` False and its status.
    """

    def __init__(self, cfg: MPCConfig | None = None, *, tol: float = 1e-9) -> None:
        self.cfg = cfg if cfg is not None else MPCConfig()
        cfg = self.cfg
        n = cfg.horizon
        self.tol = tol
        self._axes = tuple(_Axis(cfg, channels, tol) for channels in _AXES)
        xs, us, ys = _layout(n)
        self._slices = (xs, us, ys)
        size = ys.stop
        n_theta = 6 + 2 * n
        self._dense = size * n_theta <= _DENSE_GAIN_MAX_ENTRIES
        lo = np.full(size, -math.inf)
        hi = np.full(size, math.inf)
        for ax in self._axes:
            lo[ax.gather] = ax.qp.lo
            hi[ax.gather] = ax.qp.hi
        self._lo, self._hi = lo[6:], hi[6:]  # out[6:], the part a solve computes
        weight = np.zeros(size)
        weight[us] = np.tile(np.square(np.asarray(cfg.w_accel)), n)
        weight[6 + 1 : xs.stop : 6] = cfg.w_arm_offset**2
        self._weight = weight[6:]
        if self._dense:
            # out[6:] = gain @ [x0, y_ref.ravel()]: the whole unconstrained trajectory.
            gain = np.zeros((size, n_theta))
            for ax in self._axes:
                gain[np.ix_(ax.gather, ax.theta_cols)] = ax.gain_v
            p_rows = np.arange(6, xs.stop, 6)  # p_Bx(k), k = 1..N
            gain[ys.start : ys.stop : 2] = gain[p_rows] + gain[p_rows + 1]
            gain[ys.start + 1 : ys.stop : 2] = gain[p_rows + 2]
            self._gain = np.ascontiguousarray(gain[6:])
        log.debug("TaskSpaceMPC(N=%d): dense gain %s", n, self._dense)

    # -- public --------------------------------------------------------------------------------

    @property
    def horizon(self) -> int:
        """N, prediction steps."""
        return self.cfg.horizon

    def reset(self) -> None:
        """Forget the warm start and the active sets remembered from earlier solves (which only
        save work: the solutions do not depend on them)."""
        for ax in self._axes:
            ax.warm = None
            ax.qp.forget()

    def solve(
        self, x0: ArrayLike, y_ref: ArrayLike, *, warm_start: bool = True, check: bool = True
    ) -> Solution:
        """Solve the MPC from state ``x0`` (6,) for the desired output ``y_ref`` (N, 2)
        ``[p_Sx, p_Sz]`` [m] at steps ``1..N``.

        Raises :class:`MPCInputError` for a wrong shape or a non-finite value, and
        :class:`~vinespray.errors.SolverError` when the solve fails (unless ``check=False``).
        """
        t_start = time.perf_counter()
        x0a, theta = self._parse(x0, y_ref)
        out = np.empty(self._slices[2].stop)
        out[:6] = x0a
        z = out[6:]
        if self._dense:
            np.dot(self._gain, theta, out=z)
        else:
            for ax in self._axes:
                out[ax.gather] = self._rollout_axis(ax, theta)
            self._outputs(out)
        viol = np.maximum(self._lo - z, z - self._hi)
        if _max(viol) <= self.tol:
            for ax in self._axes:
                ax.warm = None
            return self._finish(out, theta, t_start, SolveStatus.OPTIMAL, 0, ())
        return self._solve_constrained(out, viol, theta, t_start, warm_start, check)

    # -- internals -----------------------------------------------------------------------------

    def _parse(self, x0: ArrayLike, y_ref: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``x0`` (6,) and ``theta = [x0, y_ref.ravel()]`` (6 + 2N,), a new array."""
        n = self.cfg.horizon
        try:
            x0a = np.asarray(x0, dtype=np.float64)
            yra = np.asarray(y_ref, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MPCInputError(f"x0/y_ref: expected arrays of numbers ({exc})") from None
        if x0a.shape != (6,):
            raise MPCInputError(f"x0: shape {x0a.shape}, expected (6,)")
        if yra.shape != (n, 2):
            raise MPCInputError(f"y_ref: shape {yra.shape}, expected ({n}, 2) for horizon {n}")
        theta = np.concatenate((x0a, yra.reshape(-1)))
        if not np.isfinite(theta).all():
            self._check_finite(theta)
        return x0a, theta

    @staticmethod
    def _check_finite(theta: FloatArray) -> NoReturn:
        """Raise :class:`MPCInputError` naming the first non-finite value of ``theta``."""
        i = int(np.argmin(np.isfinite(theta)))
        where = f"x0[{i}]" if i < 6 else f"y_ref[{(i - 6) // 2}, {(i - 6) % 2}]"
        raise MPCInputError(f"{where} = {theta[i]}: must be finite")

    def _outputs(self, out: FloatArray) -> None:
        """Fill y(1..N) of ``out`` from its states."""
        xs, _, ys = self._slices
        x = out[xs].reshape(-1, 6)[1:]
        y = out[ys].reshape(-1, 2)
        np.add(x[:, 0], x[:, 1], out=y[:, 0])
        y[:, 1] = x[:, 2]

    def _rollout_axis(self, ax: _Axis, theta: FloatArray) -> FloatArray:
        """One axis' rows (3 nc N) at its unconstrained optimum: its inputs from the gain, the
        states by integrating them (cheaper than a full-trajectory gain for long horizons)."""
        th = theta[ax.theta_cols]
        nc = len(ax.channels)
        a = (ax.gain_u @ th).reshape(nc, ax.n_steps)
        p, v = rollout_channels(th[:nc], th[nc : 2 * nc], a, self.cfg.dt)
        return np.concatenate((a, p, v)).reshape(-1)

    def _solve_constrained(
        self,
        out: FloatArray,
        viol: FloatArray,
        theta: FloatArray,
        t_start: float,
        warm_start: bool,
        check: bool,
    ) -> Solution:
        results: list[tuple[_Axis, ActiveSetResult]] = []
        status = SolveStatus.OPTIMAL
        iterations = 0
        axes = self._axes
        # Some axis is violated: the first (x, the one usually violated) when no other was, so
        # the axes are checked from the last.
        for i in range(len(axes) - 1, -1, -1):
            ax = axes[i]
            if (results or i > 0) and _max(viol[ax.gather_z]) <= self.tol:
                ax.warm = None
                continue
            codes, sat, sat_side = ax.warm_start() if warm_start else ((), _EMPTY_I, _EMPTY_I)
            rows = ax.gather
            res = ax.qp.solve(out[rows], codes, sat, sat_side)
            iterations += res.iterations
            if res.status is not SolveStatus.OPTIMAL:
                status = res.status
            ax.warm = res if res.status is SolveStatus.OPTIMAL else None
            results.append((ax, res))
            out[rows] = res.v
            ax.write_outputs(out, res.v)
        sol = self._finish(out, theta, t_start, status, iterations, results)
        if status is not SolveStatus.OPTIMAL:
            log.warning("MPC solve ended %s after %d iterations", status.value, iterations)
        if check and status is not SolveStatus.OPTIMAL:
            n = self.cfg.horizon
            raise SolverError(
                f"MPC solve failed: {status.value} after {iterations} iterations",
                problem={
                    "x0": theta[:6].copy(),
                    "y_ref": theta[6:].reshape(n, 2).copy(),
                    "status": status.value,
                    "iterations": iterations,
                },
            )
        return sol

    def _finish(
        self,
        out: FloatArray,
        theta: FloatArray,
        t_start: float,
        status: SolveStatus,
        iterations: int,
        results: Sequence[tuple[_Axis, ActiveSetResult]],
    ) -> Solution:
        n = self.cfg.horizon
        xs, us, ys = self._slices
        slack_max = 0.0
        n_active = 0
        bounds = []
        for ax, res in results:
            n_active += res.active.size + res.saturated.size
            bounds.append((ax.gather, res))
            if res.saturated.size:
                zi = ax.gather[res.saturated]
                over = np.maximum(self._lo[zi - 6] - out[zi], out[zi] - self._hi[zi - 6])
                slack_max = max(slack_max, float(over.max()))
        out.setflags(write=False)  # the solution's arrays are a record: read-only views of out
        return Solution(
            u=out[us].reshape(n, 3),
            x=out[xs].reshape(n + 1, 6),
            y=out[ys].reshape(n, 2),
            status=status,
            iterations=iterations,
            solve_time_s=time.perf_counter() - t_start,
            slack_max=slack_max,
            n_active=n_active,
            _bounds=tuple(bounds),
            _criterion=(self.cfg.w_track, self._weight, out[6:], theta[6:]),
        )
