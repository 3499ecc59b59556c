"""Coverage, waste, overdose and uniformity of a deposit, against the design (nominal) dose.

The nominal dose [L/m^2] is what a nozzle at its rated flow lays down when its strokes are
``spray_width`` apart and it moves at ``reference_speed``: ``flow / (reference_speed *
spray_width)``. For a boom, use one nozzle's flow and the nozzle spacing as ``spray_width``.
All shares are over the foliage area weighted by each cell's foliage fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinespray.schema import require
from vinespray.spray.deposition import Deposit
from vinespray.spray.nozzle import NozzleConfig

COVERED = 0.5
"""A foliage cell counts as covered at this share of the nominal dose or more."""
OVERDOSED = 2.0
"""A foliage cell counts as overdosed above this multiple of the nominal dose."""


@dataclass(frozen=True)
class SprayMetrics:
    """Quality of one run's deposit (all shares in [0, 1])."""

    coverage: float  # share of the foliage area with at least COVERED x the nominal dose
    waste: float  # share of the liquid sprayed that did not land on the foliage
    overdose: float  # share of the foliage area above OVERDOSED x the nominal dose
    uniformity_cv: float  # coefficient of variation of the dose over the foliage (NaN if none)
    liquid_l: float  # [L] liquid sprayed in the run
    nominal_dose_l_per_m2: float  # [L/m^2] the design dose

    def as_dict(self) -> dict[str, float]:
        """The metrics as a plain mapping with exactly these six keys."""
        return {
            "coverage": self.coverage,
            "waste": self.waste,
            "overdose": self.overdose,
            "uniformity_cv": self.uniformity_cv,
            "liquid_l": self.liquid_l,
            "nominal_dose_l_per_m2": self.nominal_dose_l_per_m2,
        }


def nominal_dose(nozzle: NozzleConfig, *, reference_speed: float, spray_width: float) -> float:
    """[L/m^2] ``flow / (reference_speed * spray_width)`` for speed [m/s] and width [m]."""
    require(
        math.isfinite(reference_speed) and reference_speed > 0,
        "reference_speed",
        reference_speed,
        "must be a finite number > 0 [m/s]",
    )
    require(
        math.isfinite(spray_width) and spray_width > 0,
        "spray_width",
        spray_width,
        "must be a finite number > 0 [m]",
    )
    return float(nozzle.flow_l_per_s / (reference_speed * spray_width))


def spray_metrics(
    dep: Deposit,
    *,
    reference_speed: float,
    spray_width: float,
    nominal: float | None = None,
) -> SprayMetrics:
    """Metrics of ``dep`` against the nominal dose of ``reference_speed`` [m/s] and
    ``spray_width`` [m], or against ``nominal`` [L/m^2] when given (to judge several methods by
    one dose).

    Waste counts everything sprayed that is not on the foliage: above, below, in gaps, beyond the
    segment ends, off the grid and off the plane; with nothing sprayed it is 0. The CV is NaN
    when no liquid reached the foliage.
    """
    if nominal is None:
        nominal = nominal_dose(dep.nozzle, reference_speed=reference_speed, spray_width=spray_width)
    w = dep.foliage
    area = float(w.sum())
    require(area > 0, "foliage", area, "the grid holds no foliage")
    dose = dep.dose
    coverage = float(w[dose >= COVERED * nominal].sum() / area)
    overdose = float(w[dose > OVERDOSED * nominal].sum() / area)
    mean = float((w * dose).sum() / area)
    if mean > 0:
        cv = math.sqrt(max(float((w * (dose - mean) ** 2).sum() / area), 0.0)) / mean
    else:
        cv = math.nan
    sprayed = dep.liquid_sprayed_l
    waste = (
        float(np.clip(1.0 - dep.liquid_on_foliage_l / sprayed, 0.0, 1.0)) if sprayed > 0 else 0.0
    )
    return SprayMetrics(
        coverage=coverage,
        waste=waste,
        overdose=overdose,
        uniformity_cv=cv,
        liquid_l=sprayed,
        nominal_dose_l_per_m2=nominal,
    )
