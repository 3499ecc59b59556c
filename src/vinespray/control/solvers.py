"""Solvers of the task-space QP (7 joint velocities, 4 task rows, box bounds).

The paper's eq. 18 weighs the task against the posture. Here the task is the **primary**
objective, so that a reachable task velocity is followed exactly and the posture acts only in the
task's null space. With ``J`` (4, 7), task ``v`` (4,), posture velocity ``d`` (7,) and bounds
``lb <= x <= ub``, a solve is two QPs at most:

1. *Exact tracking* when it is feasible::

       min 1/2 ||x - d||^2   s.t.   J x = v,   lb <= x <= ub          (P1)

   status :attr:`TaskStatus.TRACKED`: ``J x = v`` to rounding. DAQP keeps the task rows as
   equality constraints, so its exit flag 1 (solved) is the test: measured on 15,000 random,
   near-singular and closed-loop inputs, the residual was then at most 2.5e-14 (Clarabel, an
   interior-point method, is checked against a residual tolerance instead).
2. Otherwise (no ``x`` in the bounds reaches ``v``) the paper's weighted problem::

       min ||J x - v||^2 + w_p ||x - d||^2   s.t.   lb <= x <= ub      (P2, eq. 18)

   status :attr:`TaskStatus.SATURATED`.

:class:`DaqpSolver` ("daqp", the default) solves both with DAQP, a dual active-set solver in C,
through one ``daqp.Model`` per problem: set up once, then updated with each step's ``J``, ``d``,
``v`` and bounds (measured a little faster than a fresh ``daqp.solve`` per call). DAQP's
hierarchical QPs were not used: a hierarchy (bounds, then ``J x = v`` as a soft level, the
posture as the cost) gives "the task as well as possible, then the posture", which is not eq. 18
(that trades task error against posture with ``w_p``), and it holds the task level only to
DAQP's soft-constraint tolerance. Measured on 300 random hard inputs: 8e-5 rad/s from P1 where
the task is trackable (task residual 3e-6), up to 2.1 rad/s from P2 where it is not.
:class:`ClarabelSolver` ("clarabel") solves the same two problems with the Clarabel
interior-point solver, as a reference.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from typing import Any, NamedTuple, Protocol

import daqp
import numpy as np
from numpy.typing import NDArray

from vinespray.errors import SolverError

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)

_PRIMAL_TOL = 1e-12  # [rad/s] DAQP's tolerance on the bounds (the result is clipped into them)


class TaskStatus(enum.StrEnum):
    """Outcome of a task-space QP solve."""

    TRACKED = "tracked"  # J qdot = v exactly, the posture in the task's null space (P1)
    SATURATED = "saturated"  # v not reachable within the bounds: eq. 18 (P2)


class QPSolution(NamedTuple):
    """One solve (the shape of the MPC's ``Solution``: status, iterations, solve time)."""

    qdot: FloatArray  # (7,) [rad/s] joint velocities, a new array
    status: TaskStatus
    iterations: int  # active-set iterations of the solves made (P1, and P2 if it ran)
    solve_time_s: float  # [s] wall time of the solves


def problem_data(
    jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray, w_p: float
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


class QPSolver(Protocol):
    """What :class:`TwoStageSolver` needs of a QP library."""

    name: str

    def exact(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        """P1: (x with ``J x = v`` to rounding, or None when that cannot be had, iterations,
        why not solved)."""
        ...

    def weighted(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        """P2: (x or None on failure, iterations, why not solved)."""
        ...


class TwoStageSolver:
    """P1 when feasible, else P2 (module doc), on top of one QP library's ``exact`` and
    ``weighted`` solves."""

    def __init__(self, backend: QPSolver, *, w_p: float) -> None:
        self.backend = backend
        self.name = backend.name
        self.w_p = float(w_p)

    def solve(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> QPSolution:
        """Joint velocities for ``J`` (4, 7), ``v`` (4,), ``d`` (7,) and bounds (7,) [rad/s].

        Raises :class:`~vinespray.errors.SolverError` (with ``.problem``) on non-finite input
        or when eq. 18 cannot be solved.
        """
        t0 = time.perf_counter()
        x, iterations, reason = self.backend.exact(jac, v, d, lb, ub)
        if x is not None:
            np.minimum(np.maximum(x, lb, out=x), ub, out=x)  # within the solver's tolerance
            # x . x (one BLAS call; np.isfinite(x).all() measured 3.5 us slower per solve) is
            # finite iff every entry is: x lies within the (velocity-limited) bounds
            if math.isfinite(x.dot(x)):
                return QPSolution(x, TaskStatus.TRACKED, iterations, time.perf_counter() - t0)
            reason = "non-finite joint velocities"
        log.debug("task not trackable (%s): eq. 18 fallback", reason)
        x, more, reason = self.backend.weighted(jac, v, d, lb, ub)
        if x is not None:
            x = np.minimum(np.maximum(x, lb), ub)  # (np.clip: the same, slower)
        if x is None or not np.isfinite(x).all():  # (after the clip: NaN bounds come through it)
            if x is not None:
                reason = "non-finite joint velocities (non-finite input?)"
            raise SolverError(
                f"task-space QP: {self.name} could not solve eq. 18: {reason}",
                problem=problem_data(jac, v, d, lb, ub, self.w_p),
            )
        return QPSolution(x, TaskStatus.SATURATED, iterations + more, time.perf_counter() - t0)


class DaqpSolver:
    """P1 and P2 with DAQP, one ``daqp.Model`` each (set up once, updated every solve)."""

    name = "daqp"

    def __init__(self, *, w_p: float, max_iterations: int) -> None:
        self.w_p = float(w_p)
        self._eye = np.eye(7)
        settings = {"primal_tol": _PRIMAL_TOL, "iter_limit": int(max_iterations)}
        # P1: the 7 bounds are DAQP's simple bounds, then the 4 task rows as equalities (sense 5);
        # (11,) upper [ub, v] and lower [lb, v], rewritten by each solve
        self._exact_upper, self._exact_lower = np.ones(11), -np.ones(11)
        sense = np.array([0] * 7 + [5] * 4, dtype=np.intc)
        self._exact = self._model(
            np.eye(4, 7), self._exact_upper, self._exact_lower, sense, settings
        )
        # P2: only the simple bounds
        self._box_upper, self._box_lower = np.ones(7), -np.ones(7)
        no_rows = np.zeros((0, 7))
        self._weighted = self._model(no_rows, self._box_upper, self._box_lower, None, settings)

    def _model(
        self,
        a: FloatArray,
        upper: FloatArray,
        lower: FloatArray,
        sense: NDArray[np.intc] | None,
        settings: dict[str, float],
    ) -> Any:
        model = daqp.Model()
        flag, _ = model.setup(self._eye, np.zeros(7), a, upper, lower, sense)
        if flag < 0:
            raise SolverError(f"DAQP set-up failed with exit flag {flag}")
        model.settings = settings
        return model

    @staticmethod
    def _result(model: Any) -> tuple[FloatArray | None, int, str]:
        x, _, flag, info = model.solve()
        if flag == 1:
            return x, int(info["iterations"]), ""
        return None, int(info["iterations"]), f"DAQP exit flag {flag}"

    def exact(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        upper, lower = self._exact_upper, self._exact_lower
        upper[:7], upper[7:], lower[:7], lower[7:] = ub, v, lb, v
        self._exact.update(f=-d, A=jac, bupper=upper, blower=lower)
        return self._result(self._exact)

    def weighted(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        self._box_upper[:], self._box_lower[:] = ub, lb
        hessian = jac.T @ jac + self.w_p * self._eye
        f = -(v @ jac + self.w_p * d)
        self._weighted.update(H=hessian, f=f, bupper=self._box_upper, blower=self._box_lower)
        return self._result(self._weighted)


class ClarabelSolver:
    """P1 and P2 with the Clarabel interior-point solver (slow; a reference)."""

    name = "clarabel"
    residual_tol = 1e-7  # [m/s, rad/s] J x = v must hold to this for status "tracked"

    def __init__(self, *, w_p: float, max_iterations: int) -> None:
        import clarabel  # optional dependency, imported only when this solver is chosen
        import scipy.sparse as sparse

        self._clarabel = clarabel
        self._sparse = sparse
        self.w_p = float(w_p)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_iter = max(50, max_iterations)
        settings.tol_gap_abs = 1e-12
        settings.tol_gap_rel = 1e-12
        settings.tol_feas = 1e-12
        self._settings = settings
        eye = np.eye(7)
        self._box = sparse.csc_matrix(np.vstack((eye, -eye)))

    def _run(
        self, p: FloatArray, q: FloatArray, a: Any, b: FloatArray, cones: list
    ) -> tuple[FloatArray | None, int, str]:
        sparse = self._sparse
        solver = self._clarabel.DefaultSolver(
            sparse.triu(sparse.csc_matrix(p), format="csc"), q, a, b, cones, self._settings
        )
        sol = solver.solve()
        status = self._clarabel.SolverStatus
        ok = sol.status in (status.Solved, status.AlmostSolved)
        return (np.array(sol.x) if ok else None), int(sol.iterations), str(sol.status)

    def exact(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        clarabel = self._clarabel
        a = self._sparse.vstack((self._sparse.csc_matrix(jac), self._box), format="csc")
        cones = [clarabel.ZeroConeT(4), clarabel.NonnegativeConeT(14)]
        x, iterations, reason = self._run(np.eye(7), -d, a, np.concatenate((v, ub, -lb)), cones)
        if x is not None:
            residual = np.abs(jac @ np.minimum(np.maximum(x, lb), ub) - v).max()
            if not residual <= self.residual_tol:  # (NaN on non-finite input)
                return None, iterations, f"residual {residual:.3g}"
        return x, iterations, reason

    def weighted(
        self, jac: FloatArray, v: FloatArray, d: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        p = jac.T @ jac + self.w_p * np.eye(7)
        cones = [self._clarabel.NonnegativeConeT(14)]
        q = -(v @ jac + self.w_p * d)
        return self._run(p, q, self._box, np.concatenate((ub, -lb)), cones)


SOLVERS: dict[str, type[DaqpSolver] | type[ClarabelSolver]] = {
    DaqpSolver.name: DaqpSolver,
    ClarabelSolver.name: ClarabelSolver,
}


def make_solver(name: str, *, w_p: float, max_iterations: int) -> TwoStageSolver:
    """The two-stage solver on the library registered under ``name`` ("daqp" or "clarabel")."""
    try:
        cls = SOLVERS[name]
    except KeyError:
        raise SolverError(f"unknown solver {name!r} (known: {', '.join(SOLVERS)})") from None
    return TwoStageSolver(cls(w_p=w_p, max_iterations=max_iterations), w_p=w_p)
