"""The paper's Figure 5 and Table 1 as an experiment: how the criterion weights split the x
motion between base and arm.

One MPC problem (paper eq. 8) is solved for each of Table 1's weight sets (a), (b), (c) on the
same reference: the lawnmower pattern of one segment of vines (1 m long, strokes 0.25 m apart,
0.3 m/s), from rest at the pattern's first vertex, with a horizon that covers the whole pattern
plus a short hold at its end. Like the figure, it shows the criterion alone: the bounds are off
unless ``bounded=True`` (with the default bounds, (a) and (b) both hold the arm at its 0.3 m
limit). Expected, as the paper says: from (a) to (c) the arm moves less and the base accelerates
more; (b) lets the base follow the slow, global motion and the arm the fast, local steps.
:mod:`vinespray.report.figure5` draws and tabulates the cases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vinespray.mpc import FIGURE5_WEIGHT_SETS, MPCConfig, TaskSpaceMPC
from vinespray.reference import LawnmowerReference, lawnmower
from vinespray.row import Row, make_segment

FloatArray = NDArray[np.float64]
LABELS = tuple(FIGURE5_WEIGHT_SETS)  # ("a", "b", "c")


@dataclass(frozen=True, eq=False)
class Figure5Case:
    """One weight set's solution. Arrays over steps ``0..N`` (``a_bx``: ``0..N-1``)."""

    label: str
    config: MPCConfig
    t: FloatArray  # (N+1,) [s]
    ref_x: FloatArray  # (N+1,) [m] desired p_Sx (step 0: the start)
    p_sx: FloatArray  # (N+1,) [m] spray frame along the row, p_Bx + p_Ax
    p_ax: FloatArray  # (N+1,) [m] arm offset along the row
    p_bx: FloatArray  # (N+1,) [m] base along the row
    a_bx: FloatArray  # (N,) [m/s^2] base acceleration

    @property
    def peak_arm_offset(self) -> float:
        """[m] largest |p_Ax|."""
        return float(np.abs(self.p_ax).max())

    @property
    def peak_base_accel(self) -> float:
        """[m/s^2] largest |a_Bx|."""
        return float(np.abs(self.a_bx).max())

    @property
    def rms_error_x(self) -> float:
        """[m] RMS of p_Sx - desired p_Sx over steps 1..N."""
        e = self.p_sx[1:] - self.ref_x[1:]
        return float(np.sqrt(np.mean(e * e)))


def figure5_reference(*, speed: float = 0.3, spray_width: float = 0.25) -> LawnmowerReference:
    """The lawnmower reference of one 1 m segment of vines (foliage 0.45-1.3 m)."""
    segment = make_segment([0.5, 0.8, 1.2, 1.5], [0.5, 0.45, 0.45, 0.5], [1.1, 1.3, 1.3, 1.1])
    row = Row((segment,), name="figure5")
    return lawnmower(row, spray_width=spray_width, height_offset=0.1, speed=speed)


def figure5_cases(
    *, bounded: bool = False, dt: float = 0.1, hold_s: float = 2.0
) -> dict[str, Figure5Case]:
    """Solve the Figure 5 problem for Table 1's weight sets; keyed by ``"a"``, ``"b"``, ``"c"``.

    ``hold_s`` [s]: how long the horizon runs past the end of the pattern.
    """
    ref = figure5_reference()
    n = math.ceil(ref.duration / dt + hold_s / dt)
    y_ref = ref.window(0.0, n, dt)
    start = ref.position(0.0)
    x0 = np.array([start[0], 0.0, start[1], 0.0, 0.0, 0.0])
    free: dict[str, Any] = {}
    if not bounded:
        inf = math.inf
        free = {"x_min": (-inf,) * 6, "x_max": (inf,) * 6, "u_min": (-inf,) * 3}
        free["u_max"] = (inf,) * 3
    t = dt * np.arange(n + 1, dtype=np.float64)
    cases = {}
    for label in LABELS:
        cfg = MPCConfig.figure5(label, horizon=n, dt=dt, **free)
        sol = TaskSpaceMPC(cfg).solve(x0, y_ref)
        cases[label] = Figure5Case(
            label=label,
            config=cfg,
            t=t,
            ref_x=np.concatenate(([start[0]], y_ref[:, 0])),
            p_sx=sol.x[:, 0] + sol.x[:, 1],
            p_ax=sol.x[:, 1].copy(),
            p_bx=sol.x[:, 0].copy(),
            a_bx=sol.u[:, 0].copy(),
        )
    return cases
