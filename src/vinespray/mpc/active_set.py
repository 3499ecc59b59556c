"""A dual active-set QP solver (Goldfarb-Idnani style) working in the space of bounded outputs.

It solves a strictly convex QP in ``U`` (n,) whose constraints are bounds on ``m`` linear
outputs ``v = S U + v_0``::

    minimise   1/2 U' H U + f' U + sum_{i soft} rho_i * dist(v_i, [lo_i, hi_i])
    subject to lo_i <= v_i <= hi_i   for the hard rows (rho_i = inf)

Stationarity gives ``U = U_unc + H^-1 S' mu`` and ``v = v_unc + D mu`` with the signed
multipliers ``mu`` (> 0 pushes a row up from its lower bound, < 0 down from its upper bound) and
``D = S H^-1 S'`` (m, m), constant. The solver needs only ``D``, the bounds and the outputs at the
unconstrained optimum ``v_unc``; every step is a few operations on vectors of length ``m``.
``mu_i`` is also the sensitivity of the optimal cost to the value of row ``i``'s active bound.

Soft rows carry an exact L1 penalty, which bounds their multipliers: ``|mu_i| <= rho_i``. A row
is *inactive* (``mu_i = 0``, within its bounds), *active* (on a bound, kept as an equality,
``0 <= side * mu_i <= rho_i``) or *saturated* (``mu_i = side * rho_i``: a soft row beyond its
bound, paying ``rho_i`` per unit of violation).

The method keeps a dual-feasible pair (the optimum for the current active set, multipliers in
range) and repairs the most violated optimality condition at each major iteration. It moves one
multiplier along the direction that keeps the active rows on their bounds, until a full step
puts the row on its bound or another active multiplier reaches a limit (0 or ``rho``), which
drops or saturates that row. The dual objective rises at every step, so it ends after finitely
many steps (an iteration limit guards against rounding).

It starts from any guessed active set (warm start). The guess is solved exactly with a Cholesky
factorisation; rows with out-of-range multipliers leave it; a round or two adds every violated
row at once. In the common case that already is the optimum, and the iterations above only
finish the rest. Their final active set is solved afresh, so the result is exact to rounding
(iterative refinement instead, where that set is numerically dependent).

An active set is written as a tuple of *codes*, one per row: ``i`` for row ``i`` on its upper
bound, ``m + i`` on its lower bound. In a closed loop the same guesses come back (a bound held
over many solves, a periodic reference), so the solver remembers, per guess, the set it ended on
when that was another; that set is tried first, as it stands, and taken only if every
optimality condition holds. Remembering changes the work, never the result: any set passing
those checks is the optimum.
"""

from __future__ import annotations

import enum
import math
import operator
from collections import OrderedDict
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Codes = tuple[int, ...]  # an active set: per row, i on its upper bound or m + i on its lower

_DEPENDENT = 1e-11  # a row whose Schur complement is below this fraction of D_pp is dependent
_POLISHES = 5  # exact re-solves of the final active set before giving up
_SINGLE_DROPS = 3  # passes of a guess that drop one row before all out-of-range rows go
_LIST_CHECK = 8  # up to this many rows, multipliers are checked as Python floats (cheaper)
_REMEMBERED_GUESSES = 4096  # guess -> the set it ended on, at most this many
_EMPTY_I = np.zeros(0, dtype=np.intp)
_EMPTY_F = np.zeros(0)
_EMPTY_I.flags.writeable = False
_EMPTY_F.flags.writeable = False
_max = np.maximum.reduce  # an array's largest value (ndarray.max without its Python wrapper)


class SolveStatus(enum.StrEnum):
    """Outcome of a solve."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"  # only possible with hard state bounds
    MAX_ITER = "max_iter"
    NUMERICAL = "numerical_error"


class ActiveSetResult(NamedTuple):
    """The end of a solve.

    ``active`` (k,) rows on a bound, ``side`` (k,) +1 lower / -1 upper, ``mu_active`` (k,) their
    multipliers; ``saturated`` (s,) soft rows beyond their bound on ``saturated_side`` (s,), held
    at ``mu_saturated = side * rho``; ``v`` (m,) the outputs. ``codes``: the active set as
    ascending codes (see the module's docstring), ``None`` if not given.
    """

    status: SolveStatus
    iterations: int
    active: IntArray
    side: IntArray
    mu_active: FloatArray
    saturated: IntArray
    saturated_side: IntArray
    mu_saturated: FloatArray
    v: FloatArray
    codes: Codes | None = None


class Guess(NamedTuple):
    """A guessed active set, for inspection (:meth:`DualActiveSet.solve` takes it as codes):
    ``active`` rows on ``side`` (+1 lower, -1 upper) and ``saturated`` soft rows beyond their
    bound on ``saturated_side``; all (k,) int arrays."""

    active: IntArray
    side: IntArray
    saturated: IntArray
    saturated_side: IntArray


class _Start(NamedTuple):
    act: IntArray  # (k,) rows held on a bound
    side: IntArray  # (k,)
    mu: FloatArray  # (k,) their multipliers
    rows: FloatArray  # (k, m) D[act]
    chol: FloatArray  # (k, k) upper Cholesky factor of D[act, act]
    sat: IntArray
    sat_side: IntArray
    v: FloatArray
    codes: Codes | None  # the active set as ascending codes, if known


class _ActiveRows:
    """The active rows in growable buffers: indices, sides, ``q = side * mu`` (in ``[0, rho]``),
    ``rho``, the rows of ``D`` and the inverse of ``D[A, A]``, which is kept by bordering (add)
    and Schur-complement (remove) updates."""

    def __init__(self, d: FloatArray, rho: FloatArray) -> None:
        self.d = d
        self.rho_all = rho
        self.k = 0
        self.inv = np.zeros((0, 0))
        cap = min(d.shape[0], 32)
        self.idx = np.zeros(cap, dtype=np.intp)
        self.side = np.zeros(cap, dtype=np.intp)
        self.q = np.zeros(cap)
        self.rho = np.zeros(cap)
        self.rows = np.zeros((cap, d.shape[0]))

    def _grow(self, need: int) -> None:
        cap = min(max(need, 2 * self.idx.size), self.d.shape[0])
        k = self.k
        for name in ("idx", "side", "q", "rho", "rows"):
            old = getattr(self, name)
            new = np.zeros((cap, *old.shape[1:]), dtype=old.dtype)
            new[:k] = old[:k]
            setattr(self, name, new)

    def load(self, st: _Start, inv: FloatArray) -> None:
        k = st.act.size
        if self.idx.size < k:
            self._grow(k)
        self.idx[:k] = st.act
        self.side[:k] = st.side
        self.q[:k] = st.side * st.mu
        self.rho[:k] = self.rho_all[st.act]
        self.rows[:k] = st.rows
        self.inv = inv
        self.k = k

    def mu(self) -> FloatArray:
        k = self.k
        return self.side[:k] * self.q[:k]

    def add(self, p: int, side: int, q: float, r: FloatArray, curv: float) -> None:
        """Append row ``p``; ``r = inv @ D[A, p]`` and ``curv = D_pp - D[p, A] @ r``."""
        k = self.k
        if k == self.idx.size:
            self._grow(k + 1)
        self.idx[k] = p
        self.side[k] = side
        self.q[k] = q
        self.rho[k] = self.rho_all[p]
        self.rows[k] = self.d[p]
        inv = np.empty((k + 1, k + 1))
        w = r / curv
        np.add(self.inv, w[:, None] * r, out=inv[:k, :k])
        np.negative(w, out=inv[:k, k])
        inv[k, :k] = inv[:k, k]
        inv[k, k] = 1.0 / curv
        self.inv = inv
        self.k = k + 1

    def remove(self, j: int) -> None:
        """Remove the row at position ``j`` (the last row moves into its place)."""
        last = self.k - 1
        inv = self.inv
        if j != last:
            for arr in (self.idx, self.side, self.q, self.rho):
                arr[j] = arr[last]
            self.rows[j] = self.rows[last]
            perm = np.arange(self.k)
            perm[j], perm[last] = last, j
            inv = inv[perm][:, perm]
        b = inv[:last, last]
        self.inv = inv[:last, :last] - (b / inv[last, last])[:, None] * b
        self.k = last


def _inverse_from_cholesky(chol: FloatArray) -> FloatArray:
    """``A^-1`` from the upper Cholesky factor of ``A`` (k, k)."""
    inv, info = lapack.dpotrs(chol, np.eye(chol.shape[0]), lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"dpotrs failed (info {info})")
    return inv


class DualActiveSet:
    """Solver for one family of QPs sharing ``D`` and the bounds; only ``v_unc`` changes.

    ``d``: (m, m) symmetric positive semidefinite ``S H^-1 S'``; ``lo``, ``hi``: (m,) bounds
    (``lo <= hi``, infinite allowed); ``rho``: (m,) L1 penalty of each row (``inf`` = hard).
    ``tol``: feasibility tolerance in the units of the outputs.
    """

    def __init__(
        self,
        d: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        rho: FloatArray,
        *,
        tol: float = 1e-9,
        max_iter: int = 2000,
    ) -> None:
        self.d = np.ascontiguousarray(d, dtype=float)
        self.diag = np.ascontiguousarray(np.diag(self.d))
        self.lo = np.ascontiguousarray(lo, dtype=float)
        self.hi = np.ascontiguousarray(hi, dtype=float)
        self.rho = np.ascontiguousarray(rho, dtype=float)
        self.tol = tol
        self.max_iter = max_iter
        self._act = _ActiveRows(self.d, self.rho)
        m = self.m = self.d.shape[0]
        self._bound = np.concatenate((self.hi, self.lo))  # per code: the bound it holds
        self._row_of = np.concatenate((np.arange(m), np.arange(m))).astype(np.intp)
        self._side_of = np.repeat(np.array([-1, 1], dtype=np.intp), m)
        # guess -> the set it ended on; oldest first (an OrderedDict forgets it in O(1))
        self._ends: OrderedDict[Codes, Codes] = OrderedDict()

    def codes(self, active: IntArray, side: IntArray) -> Codes:
        """The active set ``active``, ``side`` (k,) as ascending codes."""
        return tuple(sorted((active + self.m * (side > 0)).tolist()))

    def violation(self, v: FloatArray) -> FloatArray:
        """(m,) how far each row is outside its bounds (<= 0 inside)."""
        return np.maximum(self.lo - v, v - self.hi)

    def _inside(self, v: FloatArray, rows: IntArray, side: IntArray) -> FloatArray:
        """For saturated rows: how far they are back inside their violated bound (<= 0 right)."""
        return np.where(side > 0, v[rows] - self.lo[rows], self.hi[rows] - v[rows])

    # -- guessed active sets, solved exactly ----------------------------------------------------

    def _consistent(
        self,
        v_unc: FloatArray,
        act: IntArray,
        side: IntArray,
        sat: IntArray,
        sat_side: IntArray,
        *,
        strict: bool = False,
        rows: FloatArray | None = None,
        codes: Codes | None = None,
        bound: FloatArray | None = None,
    ) -> _Start | None:
        """Solve a guessed active set exactly; rows whose multiplier is out of range leave it (to
        inactive, or saturated) until the rest is consistent (``strict``: ``None`` instead).
        ``None`` when the guess holds dependent rows (``D[A, A]`` not positive definite).
        ``rows``: ``D[act]`` if the caller has it at hand (a large ``D`` is mostly out of the
        CPU's caches), a copy this method may change; ``codes``: the guess as ascending codes,
        ``bound`` (k,) the bounds its rows are held on, if the caller has them."""
        d, rho = self.d, self.rho
        base = v_unc + (sat_side * rho[sat]) @ d[sat] if sat.size else v_unc
        # Row i is held on its lower (side +1) or upper (side -1) bound: D[A, A] mu = rhs.
        if bound is None:
            bound = self._bound[act + self.m * (side > 0)]
        rhs = bound - base[act]
        rho_a = rho[act]
        if rows is None:
            rows = d[act]  # a fresh copy, reordered in place as rows leave
        passes = 0
        while act.size:
            chol, mu, info = lapack.dposv(rows[:, act], rhs)
            if info != 0:
                return None
            # All multipliers in range, q = side * mu in [0, rho]? (The common case, cheap.)
            if act.size <= _LIST_CHECK:
                ql = list(map(operator.mul, mu.tolist(), side.tolist()))
                if min(ql) >= 0.0 and min(map(operator.sub, rho_a.tolist(), ql)) >= 0.0:
                    v = base + mu @ rows
                    return _Start(act, side, mu, rows, chol, sat, sat_side, v, codes)
            q = side * mu
            # How far each multiplier is out of its range [0, rho] (<= 0 in range).
            bad = np.maximum(-q, q - rho_a)
            j = int(bad.argmax())
            if bad[j] <= 0.0:
                return _Start(act, side, mu, rows, chol, sat, sat_side, base + mu @ rows, codes)
            if strict:
                return None
            codes = None
            # The row furthest out of range leaves (saturated if above rho, else inactive); after
            # a few such passes, all rows out of range leave at once (bounds the work).
            passes += 1
            if passes <= _SINGLE_DROPS:
                act, side, rho_a = act.copy(), side.copy(), rho_a.copy()
                if q[j] > rho_a[j]:
                    sat = np.append(sat, act[j])
                    sat_side = np.append(sat_side, side[j])
                    shift = (side[j] * rho_a[j]) * rows[j]
                    base = base + shift
                    rhs = rhs - shift[act]
                # Row j leaves: the last row takes its place (the order does not matter).
                last = act.size - 1
                for arr in (act, side, rhs, rho_a, rows):
                    arr[j] = arr[last]
                act, side, rhs, rho_a, rows = (
                    act[:last],
                    side[:last],
                    rhs[:last],
                    rho_a[:last],
                    rows[:last],
                )
                continue
            high = q > rho_a
            if high.any():
                sat = np.concatenate((sat, act[high]))
                sat_side = np.concatenate((sat_side, side[high]))
                shift = (side[high] * rho_a[high]) @ rows[high]
                base = base + shift
                rhs = rhs - shift[act]
            keep = bad <= 0.0
            act, side, rhs, rho_a, rows = act[keep], side[keep], rhs[keep], rho_a[keep], rows[keep]
        no_rows = d[_EMPTY_I]
        return _Start(
            _EMPTY_I, _EMPTY_I, _EMPTY_F, no_rows, no_rows, sat, sat_side, base.copy(), ()
        )

    def _start_violations(self, st: _Start) -> tuple[FloatArray, bool]:
        """(m,) how far each condition of ``st`` is violated (as :meth:`_violations`), and
        whether they all hold to the tolerance. Most often there is no saturated row and every
        row is within its bounds, the active ones to rounding: then they are not masked out (one
        operation less). A saturated row must stay beyond its bound (its multiplier is the
        penalty): within its bounds it is a violated condition, so it is always checked."""
        viol = np.maximum(self.lo - st.v, st.v - self.hi)
        if not st.sat.size and (not viol.size or _max(viol) <= self.tol):
            return viol, True
        if st.act.size:
            viol[st.act] = -math.inf
        if st.sat.size:
            viol[st.sat] = self._inside(st.v, st.sat, st.sat_side)
        return viol, bool(_max(viol) <= self.tol)

    # -- the method ----------------------------------------------------------------------------

    def forget(self) -> None:
        """Forget where guesses ended (which only saves work)."""
        self._ends.clear()

    def solve(
        self,
        v_unc: FloatArray,
        codes: Codes = (),
        saturated: IntArray = _EMPTY_I,
        saturated_side: IntArray = _EMPTY_I,
        *,
        rounds: int = 3,
    ) -> ActiveSetResult:
        """Solve for the outputs at the unconstrained optimum ``v_unc`` (m,), warm started from
        the active set ``codes`` (ascending) and the soft rows ``saturated`` (s,) beyond their
        bound on ``saturated_side`` (s,).

        The guess is solved exactly; then up to ``rounds`` times every violated row joins it at
        once (rows with out-of-range multipliers leave it). If that has not found the optimum,
        the dual active-set iterations finish from the last consistent guess. A guess (without
        saturated rows) seen before first tries the set it ended on then. Without a guess
        (``codes`` empty, nothing saturated) it starts cold.
        """
        if not codes or saturated.size:
            return self._solve(v_unc, codes, saturated, saturated_side, rounds)
        end = self._ends.get(codes)
        if end is not None:
            res = self._solve_as_is(v_unc, end)
            if res is not None:
                return res
        res = self._solve(v_unc, codes, saturated, saturated_side, rounds)
        ended = res.codes
        if res.status is SolveStatus.OPTIMAL and ended and not res.saturated.size:
            if ended != codes:
                if end is None and len(self._ends) >= _REMEMBERED_GUESSES:
                    self._ends.popitem(last=False)
                self._ends[codes] = ended
            elif end is not None:
                del self._ends[codes]
        return res

    def _guess(
        self, v_unc: FloatArray, codes: Codes, sat: IntArray, sat_side: IntArray, *, strict: bool
    ) -> _Start | None:
        """:meth:`_consistent` for the active set ``codes`` (ascending)."""
        c = np.array(codes, dtype=np.intp)
        act, side, bound = self._row_of[c], self._side_of[c], self._bound[c]
        return self._consistent(
            v_unc, act, side, sat, sat_side, strict=strict, codes=codes, bound=bound
        )

    def _solve_as_is(self, v_unc: FloatArray, codes: Codes) -> ActiveSetResult | None:
        """The optimum if the active set ``codes`` is optimal as it stands (no row leaves or
        joins it), else ``None``."""
        st = self._guess(v_unc, codes, _EMPTY_I, _EMPTY_I, strict=True)
        if st is None or not self._start_violations(st)[1]:
            return None
        return self._result(st)

    def _result(self, st: _Start) -> ActiveSetResult:
        """An optimal solve ending on ``st``."""
        mu_sat = st.sat_side * self.rho[st.sat] if st.sat.size else _EMPTY_F
        return ActiveSetResult(
            SolveStatus.OPTIMAL, 0, st.act, st.side, st.mu, st.sat, st.sat_side, mu_sat, st.v,
            self.codes(st.act, st.side) if st.codes is None else st.codes,
        )  # fmt: skip

    def _solve(
        self, v_unc: FloatArray, codes: Codes, sat: IntArray, sat_side: IntArray, rounds: int
    ) -> ActiveSetResult:
        """:meth:`solve` without the remembered ends."""
        tol = self.tol
        st = self._guess(v_unc, codes, sat, sat_side, strict=False)
        if st is None:  # a dependent guess: start cold
            st = self._consistent(v_unc, _EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_I)
            assert st is not None
        viol, ok = self._start_violations(st)
        for attempt in range(rounds + 1):
            if ok:
                return self._result(st)  # the guess is the optimum, solved exactly
            if attempt == rounds:
                break
            new = (viol > tol).nonzero()[0]
            new_side = np.where(st.v[new] < self.lo[new], 1, -1)
            sat, sat_side = st.sat, st.sat_side
            if sat.size and (back := np.isin(sat, new)).any():
                # Saturated rows back inside their bound become active on their own side.
                side_of = dict(zip(sat.tolist(), sat_side.tolist(), strict=True))
                new_side = np.array(
                    [side_of.get(i, sd) for i, sd in zip(new.tolist(), new_side, strict=True)]
                )
                sat, sat_side = sat[~back], sat_side[~back]
            grown = self._consistent(
                v_unc,
                np.concatenate((st.act, new)),
                np.concatenate((st.side, new_side)),
                sat,
                sat_side,
            )
            if grown is None:
                break
            st = grown
            viol, ok = self._start_violations(st)
        self._act.load(st, _inverse_from_cholesky(st.chol) if st.act.size else np.zeros((0, 0)))
        sat_map = dict(zip(st.sat.tolist(), st.sat_side.tolist(), strict=True))
        status, iterations, v = self._iterate(v_unc, st.v, viol, sat_map)
        a = self._act
        k = a.k
        s_idx = np.fromiter(sat_map.keys(), dtype=np.intp, count=len(sat_map))
        s_side = np.fromiter(sat_map.values(), dtype=np.intp, count=len(sat_map))
        idx, side = a.idx[:k].copy(), a.side[:k].copy()
        return ActiveSetResult(
            status, iterations, idx, side, a.mu(), s_idx, s_side, s_side * self.rho[s_idx], v,
            self.codes(idx, side),
        )  # fmt: skip

    def _violations(self, v: FloatArray, sat: dict[int, int]) -> FloatArray:
        viol = self.violation(v)
        k = self._act.k
        if k:
            viol[self._act.idx[:k]] = -math.inf
        if sat:
            s_idx = np.fromiter(sat.keys(), dtype=np.intp, count=len(sat))
            s_side = np.fromiter(sat.values(), dtype=np.intp, count=len(sat))
            viol[s_idx] = self._inside(v, s_idx, s_side)
        return viol

    def _iterate(
        self, v_unc: FloatArray, v: FloatArray, viol: FloatArray, sat: dict[int, int]
    ) -> tuple[SolveStatus, int, FloatArray]:
        d, lo, hi, rho, diag, tol = self.d, self.lo, self.hi, self.rho, self.diag, self.tol
        act = self._act
        inf = math.inf
        iterations = 0
        polishes = 0
        while True:
            p = int(viol.argmax())
            if viol[p] <= tol:
                v, ok = self._polish(v_unc, sat)
                polishes += 1
                if ok or polishes > _POLISHES:
                    return (SolveStatus.OPTIMAL if ok else SolveStatus.NUMERICAL), iterations, v
                viol = self._violations(v, sat)
                continue
            # The condition to repair: row p ends on side s_p; q_p = s_p * mu_p moves by dq_p.
            rho_p = float(rho[p])
            if p in sat:  # saturated but back inside: q_p falls from rho towards its bound
                s_p = sat.pop(p)
                q_p, dq_p = rho_p, -1.0
            else:  # violated: q_p rises from 0
                s_p = 1 if v[p] < lo[p] else -1
                q_p, dq_p = 0.0, 1.0
            sigma = s_p * dq_p  # direction of mu_p
            b_p = float(lo[p] if s_p > 0 else hi[p])
            d_p = d[p]
            diag_p = float(diag[p])
            while True:
                iterations += 1
                if iterations > self.max_iter:
                    if q_p >= rho_p:
                        sat[p] = s_p
                    return SolveStatus.MAX_ITER, iterations, v
                k = act.k
                if k:
                    b_a = d_p[act.idx[:k]]
                    r = act.inv @ b_a
                    curv = diag_p - float(b_a @ r)
                    dv = d_p - r @ act.rows[:k]  # d v / d mu_p
                else:
                    r = _EMPTY_F
                    curv = diag_p
                    dv = d_p.copy()
                gap = abs(b_p - float(v[p]))
                t_full = gap / curv if curv > _DEPENDENT * diag_p else inf
                own = q_p if dq_p < 0.0 else rho_p - q_p  # until q_p reaches 0 or rho
                t, event = (t_full, 0) if t_full <= own else (own, 1)
                if k:
                    # Active q fall at rate g = sigma * side * r: drop at 0, saturate at rho.
                    g = act.side[:k] * r
                    if sigma < 0.0:
                        np.negative(g, out=g)
                    q = act.q[:k]
                    num = np.where(g > 0.0, q, q - act.rho[:k])
                    t_blk = np.full(k, inf)
                    np.divide(num, g, out=t_blk, where=g != 0.0)
                    j = int(t_blk.argmin())
                    if t_blk[j] < t:
                        t = max(float(t_blk[j]), 0.0)
                        event = 2 if g[j] > 0.0 else 3
                if t == inf:
                    if q_p >= rho_p:
                        sat[p] = s_p
                    return SolveStatus.INFEASIBLE, iterations, v
                dv *= sigma * t
                v += dv
                if k:
                    q -= t * g
                q_p += dq_p * t
                if event == 0:  # p reaches its bound and joins the active set
                    act.add(p, s_p, q_p, r, curv)
                    break
                if event == 1:  # q_p reached rho (p saturates) or 0 (p is inactive)
                    if dq_p > 0.0:
                        sat[p] = s_p
                    break
                j_row, j_side = int(act.idx[j]), int(act.side[j])
                act.remove(j)
                if event == 3:
                    sat[j_row] = j_side
            viol = self._violations(v, sat)

    def _polish(self, v_unc: FloatArray, sat: dict[int, int]) -> tuple[FloatArray, bool]:
        """Solve the final active set afresh (Cholesky), so the result is exact: rows whose
        multiplier came out of range leave, and ``ok`` tells whether every condition holds; if
        not, the kept state is reloaded for more iterations. A numerically dependent set falls
        back to iterative refinement with the kept inverse."""
        act = self._act
        k = act.k
        s_idx = np.fromiter(sat.keys(), dtype=np.intp, count=len(sat))
        s_side = np.fromiter(sat.values(), dtype=np.intp, count=len(sat))
        st = self._consistent(
            v_unc,
            act.idx[:k].copy(),
            act.side[:k].copy(),
            s_idx,
            s_side,
            rows=act.rows[:k].copy(),
        )
        if st is None:
            return self._refine(v_unc, sat)
        ok = self._start_violations(st)[1]
        changed = st.act.size != k or st.sat.size != s_idx.size
        if changed or not ok:
            inv = _inverse_from_cholesky(st.chol) if st.act.size else np.zeros((0, 0))
        else:
            inv = act.inv
        act.load(st, inv)
        sat.clear()
        sat.update(zip(st.sat.tolist(), st.sat_side.tolist(), strict=True))
        return st.v, ok

    def _refine(self, v_unc: FloatArray, sat: dict[int, int]) -> tuple[FloatArray, bool]:
        """For a numerically dependent active set: recompute the outputs from scratch and put the
        active rows on their bounds by iterative refinement (the kept inverse, then least
        squares). The primal result is unique even where the multipliers are not; ``ok`` when
        every row is within the tolerance."""
        d, rho = self.d, self.rho
        act = self._act
        k = act.k
        if sat:
            s_idx = np.fromiter(sat.keys(), dtype=np.intp, count=len(sat))
            s_side = np.fromiter(sat.values(), dtype=np.intp, count=len(sat))
            base = v_unc + (s_side * rho[s_idx]) @ d[s_idx]
        else:
            base = v_unc
        if k == 0:
            v = base.copy()
            res_max = 0.0
        else:
            idx = act.idx[:k]
            rows = act.rows[:k]
            side = act.side[:k]
            target = np.where(side > 0, self.lo[idx], self.hi[idx])
            mu = act.mu()
            v = base + mu @ rows
            for attempt in range(4):
                res = target - v[idx]
                res_max = float(np.abs(res).max())
                if res_max <= 1e-3 * self.tol:
                    break
                if attempt < 2:
                    mu += act.inv @ res
                else:
                    mu += np.linalg.lstsq(rows[:, idx], res, rcond=1e-13)[0]
                v = base + mu @ rows
                res_max = float(np.abs(target - v[idx]).max())
            act.q[:k] = side * mu
        viol = self._violations(v, sat)
        return v, bool(viol.max() <= self.tol and res_max <= self.tol)
