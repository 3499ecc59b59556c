"""Solvers of the task-space QP (7 joint velocities, 4 task rows, box bounds).

The paper's eq. 18 weighs the task against the posture. Here the task is the **primary**
objective, so that a reachable task velocity is followed exactly and the posture acts only in the
task's null space. With ``J`` (4, 7), task ``v`` (4,), posture velocity ``d`` (7,) and bounds
``lb <= x <= ub``, each solve is

1. *Task scaling* (beyond the paper): with ``m = sqrt(det(J J^T))`` below ``manipulability_min``
   the task is shrunk, ``v <- (m / manipulability_min) v``, so that joint speeds stay moderate
   near a singularity instead of rising to the bounds.
2. *Exact tracking* when it is feasible::

       min 1/2 ||x - d||^2   s.t.   J x = v,   lb <= x <= ub          (P1)

   status ``"tracked"``: ``J x = v`` to rounding (residual <= 1e-10).
3. Otherwise (no ``x`` in the bounds reaches ``v``) the paper's weighted problem::

       min ||J x - v||^2 + w_p ||x - d||^2   s.t.   lb <= x <= ub      (P2, eq. 18)

   status ``"saturated"``.

``ActiveSetSolver`` ("active_set", the default) solves P1 with a dual active-set method
(Goldfarb-Idnani) specialised to bounds: start from the projection of ``d`` onto ``J x = v``
(one 4 x 4 Cholesky solve, the whole solve when no bound is active), then add the most violated
bound, dropping bounds whose multiplier would turn negative, until all bounds hold; this ends in
finitely many steps and proves P1 infeasible when a violated bound cannot be reached. P2 is a
strictly convex box QP on the 7 x 7 normal matrix ``J^T J + w_p I``, solved by a primal
active-set method started from the clipped unconstrained minimiser (Newton steps through 4 x 4
solves with the Woodbury identity). ``ClarabelSolver``
("clarabel") solves the same two problems with the Clarabel interior-point solver, as a reference.
"""

from __future__ import annotations

import logging
import math
import operator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from vinespray.errors import SolverError

FloatArray = NDArray[np.float64]
#: joint velocity bounds (7,) [rad/s]: an array or, cheaper on the hot path, a list of floats
Bounds = FloatArray | list[float]
log = logging.getLogger(__name__)

TRACKED = "tracked"
SATURATED = "saturated"

_RESIDUAL_TOL = 1e-10  # [m/s, rad/s] J x = v holds to this for status "tracked"
_BOUND_TOL = 1e-12  # [rad/s] a bound violated by more than this is added to the active set
_RHO_EPS = 1e-7  # [-] a violated bound that moves less than this per unit multiplier is stuck
_RATE_EPS = 1e-14
#: [-] exact tracking is given up when a squared pivot of J_F J_F^T falls below this times the
#: trace of J J^T: the free joints then barely reach a task direction (near a singularity or the
#: edge of the reachable set) and the equality solve would lose its accuracy.
_CONDITION_FLOOR = 1e-8
_PIVOT_FLOOR = 1e-14  # [-] relative floor of the Cholesky pivots of J_F J_F^T


@dataclass
class SolveInfo:
    """What the last solve did (overwritten by each solve)."""

    status: str = TRACKED  # "tracked" (J x = v exactly) or "saturated" (eq. 18 fallback)
    iterations: int = 0  # active-set changes
    manipulability: float = 0.0  # sqrt(det(J J^T)) [-]
    task_scale: float = 1.0  # [-] factor applied to v (1 unless near a singularity)
    reason: str = ""  # why exact tracking was given up, for logs


class QPSolver(Protocol):
    """What the controller needs of a solver."""

    name: str
    info: SolveInfo

    def solve(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: Bounds, ub: Bounds
    ) -> FloatArray:
        """(7,) joint velocities [rad/s], always a new array (the caller may keep it)."""
        ...


def problem_data(
    jac: FloatArray, v: FloatArray, d: FloatArray, lb: Bounds, ub: Bounds, w_p: float
) -> dict[str, Any]:
    """Copies of one QP's data, kept by :class:`SolverError` for inspection."""
    return {
        "J": np.array(jac, dtype=float),
        "v": np.array(v, dtype=float),
        "qdot_d": np.array(d, dtype=float),
        "lower": np.array(lb, dtype=float),
        "upper": np.array(ub, dtype=float),
        "w_p": w_p,
    }


# --------------------------------------------------------------- 4 x 4 algebra, plain floats
# A symmetric 4 x 4 matrix is a flat list of its lower triangle: 00, 10, 11, 20, 21, 22, 30, 31,
# 32, 33. Plain Python floats beat numpy calls at this size.
_Chol = tuple[float, float, float, float, float, float, float, float, float, float]


def _lower_triangle(m: list[list[float]]) -> list[float]:
    return [
        m[0][0],
        m[1][0],
        m[1][1],
        m[2][0],
        m[2][1],
        m[2][2],
        m[3][0],
        m[3][1],
        m[3][2],
        m[3][3],
    ]


def _rank1(m: list[float], c: tuple[float, ...], sign: float) -> None:
    """``m += sign * c c^T`` in place (``m`` a flat lower triangle)."""
    c0, c1, c2, c3 = c[0] * sign, c[1] * sign, c[2] * sign, c[3] * sign
    m[0] += c0 * c[0]
    m[1] += c1 * c[0]
    m[2] += c1 * c[1]
    m[3] += c2 * c[0]
    m[4] += c2 * c[1]
    m[5] += c2 * c[2]
    m[6] += c3 * c[0]
    m[7] += c3 * c[1]
    m[8] += c3 * c[2]
    m[9] += c3 * c[3]


def _cholesky4(m: list[float], floor: float, shift: float = 0.0) -> _Chol:
    """Cholesky factor of ``m + shift I`` (flat lower triangles, row by row).

    Pivots are floored at ``floor`` > 0, so a rank-deficient ``m`` still gets a finite factor.
    """
    l00 = math.sqrt(max(m[0] + shift, floor))
    l10 = m[1] / l00
    l20 = m[3] / l00
    l30 = m[6] / l00
    l11 = math.sqrt(max(m[2] + shift - l10 * l10, floor))
    l21 = (m[4] - l20 * l10) / l11
    l31 = (m[7] - l30 * l10) / l11
    l22 = math.sqrt(max(m[5] + shift - l20 * l20 - l21 * l21, floor))
    l32 = (m[8] - l30 * l20 - l31 * l21) / l22
    l33 = math.sqrt(max(m[9] + shift - l30 * l30 - l31 * l31 - l32 * l32, floor))
    return (l00, l10, l11, l20, l21, l22, l30, l31, l32, l33)


def _min_pivot(c: _Chol) -> float:
    return min(c[0], c[2], c[5], c[9])


def _cho_solve4(c: _Chol, r: list[float] | tuple[float, ...]) -> list[float]:
    """Solve ``L L^T y = r`` with the factor of :func:`_cholesky4`."""
    l00, l10, l11, l20, l21, l22, l30, l31, l32, l33 = c
    z0 = r[0] / l00
    z1 = (r[1] - l10 * z0) / l11
    z2 = (r[2] - l20 * z0 - l21 * z1) / l22
    z3 = (r[3] - l30 * z0 - l31 * z1 - l32 * z2) / l33
    y3 = z3 / l33
    y2 = (z2 - l32 * y3) / l22
    y1 = (z1 - l21 * y2 - l31 * y3) / l11
    y0 = (z0 - l10 * y1 - l20 * y2 - l30 * y3) / l00
    return [y0, y1, y2, y3]


def task_scale(manipulability: float, manipulability_min: float) -> float:
    """[-] factor on the task velocity: 1 above ``manipulability_min``, linear to 0 below."""
    if manipulability >= manipulability_min:
        return 1.0
    return manipulability / manipulability_min


class ActiveSetSolver:
    """Exact-tracking dual active-set solver with the eq. 18 box-QP fallback (module doc)."""

    name = "active_set"

    def __init__(self, *, w_p: float, manipulability_min: float, max_iterations: int) -> None:
        self.w_p = float(w_p)
        self.manipulability_min = float(manipulability_min)
        self.max_iterations = int(max_iterations)
        self.info = SolveInfo()
        self._m = np.empty((4, 4))

    def solve(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: Bounds, ub: Bounds
    ) -> FloatArray:
        """(7,) joint velocities [rad/s] for ``J`` (4, 7), ``v`` (4,), ``d`` (7,), bounds (7,)."""
        info = self.info
        mfull = _lower_triangle(np.dot(jac, jac.T, out=self._m).tolist())
        trace = mfull[0] + mfull[2] + mfull[5] + mfull[9]
        floor = _PIVOT_FLOOR * trace + 1e-300
        chol = _cholesky4(mfull, floor)
        manip = chol[0] * chol[2] * chol[5] * chol[9]
        scale = task_scale(manip, self.manipulability_min)
        info.manipulability = manip
        info.task_scale = scale
        info.iterations = 0
        info.reason = ""
        if scale < 1.0:
            v = v * scale
        lam = _cho_solve4(chol, (np.dot(jac, d) - v).tolist())
        x = d - np.dot(lam, jac)  # projection of d onto J x = v
        xl = x.tolist()
        if not math.isfinite(sum(xl)):
            raise SolverError(
                "task-space QP: non-finite joint velocities (non-finite input?)",
                problem=problem_data(jac, v, d, lb, ub, self.w_p),
            )
        lbl = lb if isinstance(lb, list) else lb.tolist()
        ubl = ub if isinstance(ub, list) else ub.tolist()
        if all(map(operator.le, lbl, xl)) and all(map(operator.le, xl, ubl)):
            info.status = TRACKED  # the common case: no bound in the way
            return x
        touching = False
        for i in range(7):
            xi = xl[i]
            if xi > ubl[i] or xi < lbl[i]:
                if xi > ubl[i] + _BOUND_TOL or xi < lbl[i] - _BOUND_TOL:
                    break
                touching = True  # within rounding of a bound: clip below
        else:
            info.status = TRACKED
            if touching:
                np.clip(x, lb, ub, out=x)
            return x
        cols = list(zip(*jac.tolist(), strict=True))  # the 7 columns of J
        out = self._active_set(jac, v, d, lbl, ubl, mfull, cols, floor, xl, lam)
        if out is None:
            info.status = SATURATED
            log.debug("task not trackable (%s): eq. 18 fallback", info.reason)
            return self._weighted(jac, v, d, lbl, ubl, mfull, cols, floor)
        info.status = TRACKED
        return out

    # ------------------------------------------------------------------ exact tracking (P1)
    def _active_set(
        self,
        jac: FloatArray,
        v: FloatArray,
        d: FloatArray,
        lbl: list[float],
        ubl: list[float],
        mfull: list[float],
        cols: list[tuple[float, ...]],
        floor: float,
        x: list[float],
        lam: list[float],
    ) -> FloatArray | None:
        """Goldfarb-Idnani from the equality-constrained start ``x``; None if P1 is infeasible.

        Active bounds fix joints; ``m_free`` = J_F J_F^T of the free joints is kept up to date by
        rank-1 changes. Adding bound ``p`` follows the path of its multiplier ``t``: ``x``, the
        task multipliers ``lam`` and the active multipliers change linearly in ``t`` until ``x_p``
        meets its bound (full step) or an active multiplier reaches zero (partial step: drop it).
        """
        info = self.info
        cond_floor = _CONDITION_FLOOR * (mfull[0] + mfull[2] + mfull[5] + mfull[9])
        m_free = mfull[:]
        active: dict[int, list[float]] = {}  # joint -> [side (+1 upper, -1 lower), bound, mult]
        iterations = 0
        while True:
            p = -1
            worst = _BOUND_TOL
            sp = 0.0
            for i in range(7):
                if i in active:
                    continue
                over = x[i] - ubl[i]
                under = lbl[i] - x[i]
                if over > worst:
                    p, worst, sp = i, over, 1.0
                elif under > worst:
                    p, worst, sp = i, under, -1.0
            if p < 0:
                break
            bp = ubl[p] if sp > 0.0 else lbl[p]
            t_p = 0.0
            while True:
                iterations += 1
                info.iterations = iterations
                if iterations > self.max_iterations:
                    info.reason = "iteration limit"
                    return None
                chol = _cholesky4(m_free, floor)
                if _min_pivot(chol) ** 2 < cond_floor:
                    info.reason = "free joints nearly singular"
                    return None
                cp = cols[p]
                w = _cho_solve4(chol, cp)
                w0, w1, w2, w3 = w
                rho = 1.0 - (cp[0] * w0 + cp[1] * w1 + cp[2] * w2 + cp[3] * w3)
                # fixing p must leave 4 free joints for the 4 task rows
                reachable = rho > _RHO_EPS and len(active) < 3
                t_full = sp * (x[p] - bp) / rho if reachable else math.inf
                jtw = np.dot(w, jac).tolist()  # J_j . w for every joint j
                t_part = math.inf
                drop = -1
                for i, entry in active.items():
                    rate = entry[0] * sp * jtw[i]  # d(multiplier_i)/dt
                    if rate < -_RATE_EPS and entry[2] / -rate < t_part:
                        t_part = entry[2] / -rate
                        drop = i
                if t_full == math.inf and drop < 0:
                    info.reason = f"bound of joint {p + 1} unreachable"
                    return None
                t = min(t_full, t_part)
                st = sp * t
                for j in range(7):
                    if j not in active:
                        x[j] += st * jtw[j]
                x[p] -= st
                for a in range(4):
                    lam[a] -= st * w[a]
                for i, entry in active.items():
                    entry[2] += t * entry[0] * sp * jtw[i]
                t_p += t
                if t_full <= t_part:
                    x[p] = bp
                    active[p] = [sp, bp, t_p]
                    _rank1(m_free, cp, -1.0)
                    break
                x[drop] = active.pop(drop)[1]
                _rank1(m_free, cols[drop], 1.0)
        # polish: solve the final active set afresh, so that J x = v holds to rounding
        y = d.copy()
        for i, entry in active.items():
            y[i] = entry[1]
        lam = _cho_solve4(_cholesky4(m_free, floor), (np.dot(jac, y) - v).tolist())
        step = np.dot(lam, jac)
        for i in active:
            step[i] = 0.0
        out = np.array(
            [min(max(a, lo), hi) for a, lo, hi in zip((y - step).tolist(), lbl, ubl, strict=True)]
        )
        residual = np.abs(np.dot(jac, out) - v).max()
        if not residual <= _RESIDUAL_TOL:
            info.reason = f"residual {residual:.3g}"
            return None
        return out

    # -------------------------------------------------------------- eq. 18 fallback (P2)
    def _weighted(
        self,
        jac: FloatArray,
        v: FloatArray,
        d: FloatArray,
        lbl: list[float],
        ubl: list[float],
        mfull: list[float],
        cols: list[tuple[float, ...]],
        floor: float,
    ) -> FloatArray:
        """Primal active-set method for the box QP of eq. 18, ``H = J^T J + w_p I``.

        Newton steps on the free joints use the Woodbury form
        ``H_FF^-1 r = (r - J_F^T (w_p I + J_F J_F^T)^-1 J_F r) / w_p`` (a 4 x 4 solve).
        """
        info = self.info
        w_p = self.w_p
        # start: the unconstrained minimiser d + J^T (J J^T + w_p I)^-1 (v - J d), clipped
        lam = _cho_solve4(_cholesky4(mfull, floor, w_p), (v - np.dot(jac, d)).tolist())
        xl = [
            min(max(a, lo), hi)
            for a, lo, hi in zip((d + np.dot(lam, jac)).tolist(), lbl, ubl, strict=True)
        ]
        x = np.array(xl)
        fixed = [xl[i] <= lbl[i] or xl[i] >= ubl[i] for i in range(7)]
        m_free = mfull[:]
        for i in range(7):
            if fixed[i]:
                _rank1(m_free, cols[i], -1.0)
        at_minimum = False  # x minimises the QP with the fixed joints held
        grad_tol = _BOUND_TOL * (1.0 + w_p * float(np.abs(d).max()) + float(np.abs(v).max()))
        for _ in range(self.max_iterations):
            info.iterations += 1
            grad = (np.dot(np.dot(jac, x) - v, jac) + w_p * (x - d)).tolist()  # H x + g
            if at_minimum or all(fixed):
                # release the bound whose multiplier has the wrong sign (the most)
                worst, release = grad_tol, -1
                for i in range(7):
                    if fixed[i] and ubl[i] > lbl[i]:
                        pull = grad[i] if xl[i] >= ubl[i] else -grad[i]  # > 0: wants inside
                        if pull > worst:
                            worst, release = pull, i
                if release < 0:
                    return x
                fixed[release] = False
                _rank1(m_free, cols[release], 1.0)
                at_minimum = False
                continue
            # Newton step on the free joints: step_F = -H_FF^-1 grad_F
            r = [0.0 if fixed[i] else grad[i] for i in range(7)]
            y = _cho_solve4(_cholesky4(m_free, floor, w_p), np.dot(jac, r).tolist())
            jty = np.dot(y, jac).tolist()
            step = [0.0 if fixed[i] else (jty[i] - r[i]) / w_p for i in range(7)]
            alpha, block = 1.0, -1
            for i in range(7):
                s = step[i]
                if s != 0.0:
                    room = ubl[i] - xl[i] if s > 0.0 else lbl[i] - xl[i]
                    if room < alpha * s if s > 0.0 else room > alpha * s:
                        alpha, block = max(room / s, 0.0), i
            for i in range(7):
                xl[i] += alpha * step[i]
            if block >= 0:
                xl[block] = ubl[block] if step[block] > 0.0 else lbl[block]
                fixed[block] = True
                _rank1(m_free, cols[block], -1.0)
            else:
                at_minimum = True
            # rounding of the step must not leave the box
            xl = [min(max(a, lo), hi) for a, lo, hi in zip(xl, lbl, ubl, strict=True)]
            x = np.array(xl)
        raise SolverError(
            f"eq. 18 box QP did not converge in {self.max_iterations} iterations",
            problem=problem_data(jac, v, d, np.array(lbl), np.array(ubl), w_p),
        )


class ClarabelSolver:
    """The same P1 / P2 logic with the Clarabel interior-point solver (slow; a reference)."""

    name = "clarabel"

    def __init__(self, *, w_p: float, manipulability_min: float, max_iterations: int) -> None:
        import clarabel  # optional dependency, imported only when this solver is chosen
        import scipy.sparse as sparse

        self._clarabel = clarabel
        self._sparse = sparse
        self.w_p = float(w_p)
        self.manipulability_min = float(manipulability_min)
        self.info = SolveInfo()
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_iter = max(50, max_iterations)
        settings.tol_gap_abs = 1e-12
        settings.tol_gap_rel = 1e-12
        settings.tol_feas = 1e-12
        self._settings = settings
        eye = np.eye(7)
        self._box = sparse.csc_matrix(np.vstack((eye, -eye)))

    def _run(self, p: FloatArray, q: FloatArray, a: Any, b: FloatArray, cones: list) -> Any:
        sparse = self._sparse
        solver = self._clarabel.DefaultSolver(
            sparse.triu(sparse.csc_matrix(p), format="csc"), q, a, b, cones, self._settings
        )
        return solver.solve()

    def solve(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: Bounds, ub: Bounds
    ) -> FloatArray:
        """(7,) joint velocities [rad/s]; same contract as :meth:`ActiveSetSolver.solve`."""
        clarabel = self._clarabel
        status = clarabel.SolverStatus
        info = self.info
        manip = math.sqrt(max(float(np.linalg.det(jac @ jac.T)), 0.0))
        scale = task_scale(manip, self.manipulability_min)
        info.manipulability, info.task_scale, info.iterations = manip, scale, 0
        v = v * scale
        lb, ub = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
        bounds = np.concatenate((ub, -lb))
        a = self._sparse.vstack((self._sparse.csc_matrix(jac), self._box), format="csc")
        cones = [clarabel.ZeroConeT(4), clarabel.NonnegativeConeT(14)]
        sol = self._run(np.eye(7), -d, a, np.concatenate((v, bounds)), cones)
        if sol.status in (status.Solved, status.AlmostSolved):
            x = np.clip(np.array(sol.x), lb, ub)
            if np.abs(jac @ x - v).max() <= 1e-7:
                info.status, info.iterations, info.reason = TRACKED, int(sol.iterations), ""
                return x
        info.reason = str(sol.status)
        p = jac.T @ jac + self.w_p * np.eye(7)
        sol = self._run(2.0 * p, -2.0 * (jac.T @ v + self.w_p * d), self._box, bounds,
                        [clarabel.NonnegativeConeT(14)])  # fmt: skip
        if sol.status not in (status.Solved, status.AlmostSolved):
            raise SolverError(
                f"clarabel could not solve eq. 18: {sol.status}",
                problem=problem_data(jac, v, d, lb, ub, self.w_p),
            )
        info.status, info.iterations = SATURATED, int(sol.iterations)
        return np.clip(np.array(sol.x), lb, ub)


SOLVERS: dict[str, type[ActiveSetSolver] | type[ClarabelSolver]] = {
    ActiveSetSolver.name: ActiveSetSolver,
    ClarabelSolver.name: ClarabelSolver,
}


def make_solver(
    name: str, *, w_p: float, manipulability_min: float, max_iterations: int
) -> ActiveSetSolver | ClarabelSolver:
    """The solver registered under ``name`` ("active_set" or "clarabel")."""
    try:
        cls = SOLVERS[name]
    except KeyError:
        raise SolverError(f"unknown solver {name!r} (known: {', '.join(SOLVERS)})") from None
    return cls(w_p=w_p, manipulability_min=manipulability_min, max_iterations=max_iterations)
