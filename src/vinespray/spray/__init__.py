"""Spray deposition on the canopy plane and the run's coverage, waste and uniformity metrics.

Typical use, after a simulated run::

    dep = deposit(t, p_world_spray, d_world_spray, pump_on, row=row, canopy_y=y_canopy)
    metrics = spray_metrics(dep, reference_speed=0.3, spray_width=0.3).as_dict()

``deposit`` also takes (K, N, 3) poses and (K, N) pump states for N nozzles (boom baselines).
The dose the user asks for and the reference settings derived from it are in :mod:`.dose`
(``DoseConfig``, ``resolve_reference``); what agronomists read, in :mod:`.agronomy`::

    agronomic_metrics(dep, row=row, dose=config.dose)  # L/ha LWA, µL/cm^2, drift, WSP cards
"""

from vinespray.spray.agronomy import agronomic_metrics
from vinespray.spray.deposition import (
    CanopyGrid,
    Deposit,
    DepositionConfig,
    deposit,
    foliage_fraction,
)
from vinespray.spray.dose import DoseConfig, resolve_reference
from vinespray.spray.floor import edge_spill_floor, foliage_perimeter, waste_floor
from vinespray.spray.flow import SprayInputError, modulated_flow, nozzle_flow
from vinespray.spray.metrics import SprayMetrics, nominal_dose, spray_metrics
from vinespray.spray.nozzle import (
    NozzleConfig,
    footprint_radius,
    pass_profile,
    reference_for_nozzle,
    spray_width_for_overlap,
    stroke_cv,
)

__all__ = [
    "CanopyGrid",
    "Deposit",
    "DepositionConfig",
    "DoseConfig",
    "NozzleConfig",
    "SprayInputError",
    "SprayMetrics",
    "agronomic_metrics",
    "deposit",
    "edge_spill_floor",
    "foliage_fraction",
    "foliage_perimeter",
    "footprint_radius",
    "modulated_flow",
    "nominal_dose",
    "nozzle_flow",
    "pass_profile",
    "reference_for_nozzle",
    "resolve_reference",
    "spray_metrics",
    "spray_width_for_overlap",
    "stroke_cv",
    "waste_floor",
]
