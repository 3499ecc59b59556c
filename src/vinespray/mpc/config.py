"""Settings of the task-space MPC (paper section 2.2): horizon, step, criterion weights, bounds.

State ``x = [p_Bx, p_Ax, p_Sz, v_Bx, v_Ax, v_Sz]`` ([m], [m/s]), input
``u = [a_Bx, a_Ax, a_Sz]`` ([m/s^2]), output ``y = [p_Bx + p_Ax, p_Sz]`` [m]. The weights sit inside
the norms of the criterion (paper eq. 8-10), so ``w_accel[0] = 80`` costs ``6400 * a_Bx^2``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vinespray.schema import require

INF = math.inf

STATE_NAMES = ("p_Bx", "p_Ax", "p_Sz", "v_Bx", "v_Ax", "v_Sz")
INPUT_NAMES = ("a_Bx", "a_Ax", "a_Sz")

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]

#: The paper's Table 1 (Figure 5 a, b, c): tracking weight ``W_y``, input weights
#: ``(w_aBx, w_aAx, w_aSz)`` and arm offset weight ``w_pAx``.
FIGURE5_WEIGHT_SETS: Mapping[str, Mapping[str, Any]] = {
    "a": {"w_track": 800.0, "w_accel": (800.0, 4.0, 4.0), "w_arm_offset": 0.5},
    "b": {"w_track": 800.0, "w_accel": (80.0, 8.0, 8.0), "w_arm_offset": 1.0},
    "c": {"w_track": 800.0, "w_accel": (8.0, 16.0, 16.0), "w_arm_offset": 2.0},
}


def _check_vector(name: str, values: tuple[float, ...], size: int) -> None:
    require(
        isinstance(values, tuple) and len(values) == size,
        name,
        values,
        f"expected a tuple of {size} numbers",
    )
    for i, v in enumerate(values):
        require(
            isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v),
            f"{name}[{i}]",
            v,
            "expected a number (math.inf for unbounded)",
        )


MAX_HORIZON = 2000
"""Longest MPC horizon [steps]: the condensed QP grows as N^2 (N = 400 already takes about 4 ms a
solve, ``benchmarks/bench_mpc.py``); a longer one is almost surely a typo."""


@dataclass(frozen=True)
class MPCConfig:
    """Task-space MPC settings. Defaults are the paper's experiments (section 3).

    Default bounds (SI units; ``math.inf`` means unbounded):

    ========  ===========  ===========
    quantity  min          max
    ========  ===========  ===========
    p_Bx      -inf         +inf         [m] base along the row: free
    p_Ax      -0.3         0.3          [m] arm offset along the row
    p_Sz      0.2          1.9          [m] spray frame height above the ground
    v_Bx      -0.5         0.5          [m/s]
    v_Ax      -0.5         0.5          [m/s]
    v_Sz      -0.5         0.5          [m/s]
    a_Bx      -0.3         0.3          [m/s^2]
    a_Ax      -1.5         1.5          [m/s^2]
    a_Sz      -1.5         1.5          [m/s^2]
    ========  ===========  ===========

    Input bounds are hard. State bounds are soft with an exact L1 penalty: a violation of ``s``
    [m or m/s] at one step costs ``state_penalty * s``. When the hard-bounded problem is feasible
    and its multipliers are below ``state_penalty`` (always so in practice with the default), the
    solution is exactly the hard-bounded one; when it is not (e.g. a measured state outside its
    bounds), the solver still returns the least-violating solution and reports the violation.
    ``state_penalty = math.inf`` makes the state bounds hard (a problem can then be infeasible).
    """

    horizon: int = 40  # N, prediction steps
    dt: float = 0.1  # T [s], step
    w_track: float = 800.0  # W_y, output tracking weight [1/m^2]
    w_accel: Vec3 = (80.0, 8.0, 8.0)  # (w_aBx, w_aAx, w_aSz) input weights [s^2/m]
    w_arm_offset: float = 1.0  # w_pAx, arm displacement weight [1/m]
    x_min: Vec6 = (-INF, -0.3, 0.2, -0.5, -0.5, -0.5)  # [m, m, m, m/s, m/s, m/s]
    x_max: Vec6 = (INF, 0.3, 1.9, 0.5, 0.5, 0.5)  # [m, m, m, m/s, m/s, m/s]
    u_min: Vec3 = (-0.3, -1.5, -1.5)  # [m/s^2]
    u_max: Vec3 = (0.3, 1.5, 1.5)  # [m/s^2]
    state_penalty: float = 1.0e6  # rho, L1 cost per [m] or [m/s] of state-bound violation
    max_iter: int = 2000  # active-set changes per solve before giving up

    def __post_init__(self) -> None:
        h = self.horizon
        require(isinstance(h, int) and not isinstance(h, bool), "horizon", h, "expected an integer")
        require(1 <= h <= MAX_HORIZON, "horizon", h, f"expected 1 to {MAX_HORIZON} steps")
        m = self.max_iter
        require(
            isinstance(m, int) and not isinstance(m, bool) and m >= 1,
            "max_iter",
            m,
            "expected an integer >= 1",
        )
        for name in ("dt", "w_track", "w_arm_offset", "state_penalty"):
            v = getattr(self, name)
            require(
                isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v),
                name,
                v,
                "expected a number",
            )
        require(math.isfinite(self.dt) and self.dt > 0, "dt", self.dt, "must be finite and > 0")
        require(
            math.isfinite(self.w_track) and self.w_track >= 0,
            "w_track",
            self.w_track,
            "must be finite and >= 0",
        )
        require(
            math.isfinite(self.w_arm_offset) and self.w_arm_offset >= 0,
            "w_arm_offset",
            self.w_arm_offset,
            "must be finite and >= 0",
        )
        require(self.state_penalty > 0, "state_penalty", self.state_penalty, "must be > 0")
        _check_vector("w_accel", self.w_accel, 3)
        for i, w in enumerate(self.w_accel):
            require(
                math.isfinite(w) and w > 0,
                f"w_accel[{i}]",
                w,
                "must be finite and > 0 (keeps the QP strictly convex)",
            )
        for name, size in (("x_min", 6), ("x_max", 6), ("u_min", 3), ("u_max", 3)):
            _check_vector(name, getattr(self, name), size)
        for lo_name, hi_name, strict in (("x_min", "x_max", False), ("u_min", "u_max", True)):
            lows, highs = getattr(self, lo_name), getattr(self, hi_name)
            for i, (lo, hi) in enumerate(zip(lows, highs, strict=True)):
                require(lo < INF, f"{lo_name}[{i}]", lo, "must be < inf")
                require(hi > -INF, f"{hi_name}[{i}]", hi, "must be > -inf")
                ok = lo < hi if strict else lo <= hi
                require(ok, f"{hi_name}[{i}]", hi, f"must be {'>' if strict else '>='} {lo}")
        # Tuples of floats, whatever numbers came in.
        for name in ("w_accel", "x_min", "x_max", "u_min", "u_max"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        for name in ("dt", "w_track", "w_arm_offset", "state_penalty"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @classmethod
    def figure5(cls, label: str, **changes: Any) -> MPCConfig:
        """The paper's Table 1 weight set ``label`` (``"a"``, ``"b"`` or ``"c"``), other fields
        default or as given in ``changes``."""
        require(
            label in FIGURE5_WEIGHT_SETS,
            "figure5 label",
            label,
            f"expected one of {', '.join(map(repr, FIGURE5_WEIGHT_SETS))}",
        )
        return cls(**{**FIGURE5_WEIGHT_SETS[label], **changes})

    def replace(self, **changes: Any) -> MPCConfig:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)
