"""The spray nozzle: cone geometry, deposition profile, pump timing, and stroke-spacing helpers.

Model
-----
The nozzle sprays a cone of full angle ``spray_angle_deg`` around its spray direction ``d``. The
liquid is distributed over the rays of the cone by a *profile* ``p(u)``, stated the way single
nozzle patterns are usually measured: as the dose on a plane perpendicular to the spray axis, as a
function of the normalised radius ``u = tan(theta) / tan(half_angle)`` in ``[0, 1]`` (``theta`` is
the angle of a ray off the axis; ``u = 1`` is the cone's edge). Because rays are straight, that
description does not depend on the distance of the perpendicular plane, and it fixes the liquid
per solid angle exactly; :mod:`vinespray.spray.deposition` projects it onto the (possibly oblique)
canopy plane with the ``1/r^2`` and obliquity factors. Profiles:

``"uniform"``      ``p = 1`` (an evenly filled disc on a perpendicular plane, a full-cone nozzle);
``"gaussian"``     ``p = exp(-u^2 / (2 sigma^2))``, ``sigma = gaussian_sigma`` relative to the
                   footprint radius, cut at the cone's edge;
``"hollow_cone"``  ``p = exp(-(u - ring_radius)^2 / (2 ring_width^2))``, a ring: hollow-cone
                   nozzles put most liquid in an annulus near the cone's edge.

Defaults and where they come from
---------------------------------
- ``spray_angle_deg = 60``: vineyard and orchard sprayers mostly carry hollow-cone disc-core or
  ceramic-core nozzles rated at 80 deg (e.g. the Albuz ATR 80 series, whose name is its rated
  angle at the catalogue pressures of about 5-10 bar); disc-core nozzles are also made with
  narrower cones (the angle depends on the disc and core). An arm that brings the nozzle to
  0.35 m of the foliage gains from the narrower cone: a 60 deg cone wets a disc of 0.40 m
  diameter there (an 80 deg cone 0.59 m), so less spray passes the foliage's edges. Measured
  with the bundled rows (``vinespray compare``): at 99 % coverage an 80 deg cone wastes about
  14-16 %, a 60 deg cone 10-12 %, at about 1.35x the path length.
- ``flow_l_per_min = 0.2``: chosen for the default dose (200 L/ha LWA = 20 mL/m^2,
  :mod:`vinespray.spray.dose`) so that the flow valve works mid-range: strokes 0.146 m apart at
  0.45 m/s (the strokes' speed, 0.9x the 0.5 m/s cap) take 0.079 L/min, 40 % of 0.2 L/min,
  near the geometric middle (45 %) of the range of a PWM valve from
  ``DepositionConfig.min_flow_scale`` = 20 % to 100 % of the rated flow; the valve follows the
  speed down to 0.23 m/s. 0.2 L/min at 3 bar
  is the ISO 10625 size 005 (size 01 = 0.4 L/min); the small ATR sizes deliver roughly
  0.4-1.0 L/min at 5-10 bar, more than this dose needs at the cap.
- ``profile = "gaussian"`` with ``gaussian_sigma = 0.3``: the dose falls off from the axis to the
  cone's edge, as for full-cone and most patternator-measured single-nozzle patterns; the narrow
  sigma (0.06 m on the canopy) keeps the spray that passes the foliage's edges small (measured
  on demo_row and paper_row, kinematic plant, coverage 99.0-99.7 %: sigma 0.5 wastes 14.4-16.2 %,
  0.35 11.0-12.2 %, 0.3 9.6-10.4 %, at 1.0x, 1.24x and 1.39x the row time of 0.5). The
  hollow-cone ring (``"hollow_cone"``, ``ring_radius = 0.7``, ``ring_width = 0.15``: an annular
  pattern as reported for hollow-cone nozzles on patternators, e.g. Tamagnone, Balsari,
  Marucco, 2014, on 60 hollow-cone nozzle models at 5 bar; assumed shape parameters, not
  measured) evens out only with strokes at most 0.55 R apart (0.11 m,
  :func:`spray_width_for_overlap`), which makes the path 1.3x as long as the default's.
- Waste and its floor: what is not laid on the foliage is the footprint's spill past the
  foliage's edges, so the waste of a row is about ``s P / (A + s P)`` (``P`` the foliage's
  perimeter, ``A`` its area, ``s`` the spill per metre of edge). No path of a nozzle held
  square to the canopy can spill less along a straight edge than
  :func:`vinespray.spray.floor.edge_spill_floor`: 0.014 m per metre of edge for this nozzle at
  coverage (0.5x) and no overdose (2x) everywhere, i.e. 4-5 % waste on the bundled rows and
  about 10 % on rows of small vines (0.6-0.8 m long, thin bands: ``P / A`` about 8 /m against
  3-3.6 /m). The lawnmower, whose turnarounds run along each edge on every other stroke interval
  only, spills about twice that (``benchmarks/dose_targets.py`` prints both per row). Measured
  on the bundled rows and generated ones (kinematic plant): turning the strokes further inside
  (1.15x the offsets), a smaller nozzle (a lower valve floor on the turnarounds), flow scaled by
  the footprint's on-foliage share, offsets that follow the arm's pitch, or strokes running to
  the corners each buy waste with coverage (on the bundled rows about 2 waste points per
  coverage point from the height offset, up to 8 from the end offset; on small vines about 1),
  and the rows of small vines have no coverage to give (99.2-99.4 % with these defaults,
  physics plant). The arm pitches the nozzle with the height (-15 deg at 0.5 m to +45 deg at
  1.7 m: the task space holds position and roll), which adds 0.4-1.0 waste points at no
  coverage gain.
- ``spray_distance = 0.35 m``: the spray frame of the paper's robot lies 0.35 m from the nozzle
  along the spray direction (``vinespray.robot.SprayerConfig``); the 60 deg cone then wets a disc
  of 0.40 m diameter on the canopy. A run configuration requires both to agree.
- Pump timing (``pump_on_delay_s = 0.15``, ``pump_off_delay_s = 0.10``,
  ``flow_time_constant_s = 0.05``): assumed values for a small on/off pump and hose (the paper
  switches the pump from a microcontroller and gives no timing); set them from a measurement.
- Droplet sizes (``droplet_dv50_um = 150``, ``droplet_gsd = 1.6``, a log-normal volume
  distribution): an assumed fine spray, typical of small cone tips at 3-5 bar; used only by the
  virtual water-sensitive-paper cards (:mod:`vinespray.spray.agronomy`). Set them from the
  nozzle's data sheet.
- ``max_throw = 2.0 m``: spray that would land farther than this from the nozzle is counted as
  lost (it would drift or fall); it also bounds the work for grazing nozzle angles.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vinespray.reference.config import ReferenceConfig
from vinespray.schema import require

FloatArray = NDArray[np.float64]
Profile = Literal["uniform", "gaussian", "hollow_cone"]


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


@dataclass(frozen=True)
class NozzleConfig:
    """One spray nozzle and its pump (defaults and their sources: see the module docstring)."""

    flow_l_per_min: float = 0.2  # [L/min] rated flow (valve fully open, at the rated pressure)
    spray_angle_deg: float = 60.0  # [deg] full cone angle
    spray_distance: float = 0.35  # [m] nozzle to spray frame along the spray direction
    profile: Profile = "gaussian"  # deposition profile across the cone
    gaussian_sigma: float = 0.3  # [-] "gaussian": sigma relative to the footprint radius
    ring_radius: float = 0.7  # [-] "hollow_cone": ring centre relative to the footprint radius
    ring_width: float = 0.15  # [-] "hollow_cone": ring sigma relative to the footprint radius
    pump_on_delay_s: float = 0.15  # [s] commanded on -> liquid starts leaving the nozzle
    pump_off_delay_s: float = 0.10  # [s] commanded off -> flow starts to stop
    flow_time_constant_s: float = 0.05  # [s] first-order rise/fall of the flow (0 = a step)
    max_throw: float = 2.0  # [m] spray landing farther than this from the nozzle is lost
    droplet_dv50_um: float = 150.0  # [µm] volume median droplet diameter (water-sensitive cards)
    droplet_gsd: float = 1.6  # [-] geometric standard deviation of the droplet sizes (by volume)

    def __post_init__(self) -> None:
        require(
            _finite(self.flow_l_per_min) and self.flow_l_per_min > 0,
            "flow_l_per_min",
            self.flow_l_per_min,
            "must be a finite number > 0 [L/min]",
        )
        require(
            _finite(self.spray_angle_deg) and 0.0 < self.spray_angle_deg < 170.0,
            "spray_angle_deg",
            self.spray_angle_deg,
            "must be in (0, 170) [deg]",
        )
        require(
            _finite(self.spray_distance) and self.spray_distance > 0,
            "spray_distance",
            self.spray_distance,
            "must be a finite number > 0 [m]",
        )
        require(
            self.profile in ("uniform", "gaussian", "hollow_cone"),
            "profile",
            self.profile,
            "expected 'uniform', 'gaussian' or 'hollow_cone'",
        )
        require(
            _finite(self.gaussian_sigma) and self.gaussian_sigma > 0,
            "gaussian_sigma",
            self.gaussian_sigma,
            "must be a finite number > 0",
        )
        require(
            _finite(self.ring_radius) and 0.0 <= self.ring_radius <= 1.0,
            "ring_radius",
            self.ring_radius,
            "must be in [0, 1]",
        )
        require(
            _finite(self.ring_width) and self.ring_width > 0,
            "ring_width",
            self.ring_width,
            "must be a finite number > 0",
        )
        for name in ("pump_on_delay_s", "pump_off_delay_s", "flow_time_constant_s"):
            value = getattr(self, name)
            require(_finite(value) and value >= 0, name, value, "must be a finite number >= 0 [s]")
        require(
            _finite(self.droplet_dv50_um) and self.droplet_dv50_um > 0,
            "droplet_dv50_um",
            self.droplet_dv50_um,
            "must be a finite number > 0 [µm]",
        )
        require(
            _finite(self.droplet_gsd) and self.droplet_gsd >= 1,
            "droplet_gsd",
            self.droplet_gsd,
            "must be a finite number >= 1",
        )
        require(
            _finite(self.max_throw) and self.max_throw > 0,
            "max_throw",
            self.max_throw,
            "must be a finite number > 0 [m]",
        )

    @property
    def half_angle_rad(self) -> float:
        """[rad] half the full spray angle."""
        return math.radians(self.spray_angle_deg) / 2.0

    @property
    def flow_l_per_s(self) -> float:
        """[L/s] rated flow."""
        return self.flow_l_per_min / 60.0

    def profile_weight(self, u: ArrayLike, *, dtype: type = np.float64) -> NDArray[Any]:
        """Unnormalised profile ``p(u)`` at normalised radii ``u`` (any shape; 0 outside [0, 1],
        NaN stays NaN), computed in ``dtype``."""
        us: NDArray[Any] = np.asarray(u, dtype=dtype)
        if self.profile == "uniform":
            w = np.ones_like(us)
        else:
            centre, sigma = (
                (0.0, self.gaussian_sigma)
                if self.profile == "gaussian"
                else (self.ring_radius, self.ring_width)
            )
            w = us - dtype(centre)
            w *= dtype(1.0 / sigma)
            w *= w
            w *= dtype(-0.5)
            np.exp(w, out=w)
        with np.errstate(invalid="ignore"):
            np.copyto(w, dtype(0.0), where=(us < 0.0) | (us > 1.0))
        return w

    @property
    def profile_norm(self) -> float:
        """``N = 2 * integral_0^1 p(u) u du``: the dose on a perpendicular plane at distance ``h``
        is ``flow * p(u) / (pi R^2 N)`` with ``R = h tan(half_angle)`` (exact, closed forms)."""
        if self.profile == "uniform":
            return 1.0
        if self.profile == "gaussian":
            s2 = self.gaussian_sigma**2
            return 2.0 * s2 * (1.0 - math.exp(-0.5 / s2))
        u0, w = self.ring_radius, self.ring_width
        # integral of (v + u0) exp(-v^2 / 2w^2) dv for v = u - u0 from -u0 to 1 - u0
        a, b = -u0, 1.0 - u0
        first = w * w * (math.exp(-0.5 * (a / w) ** 2) - math.exp(-0.5 * (b / w) ** 2))
        second = (
            u0
            * w
            * math.sqrt(math.pi / 2.0)
            * (math.erf(b / (w * math.sqrt(2.0))) - math.erf(a / (w * math.sqrt(2.0))))
        )
        return 2.0 * (first + second)


def footprint_radius(nozzle: NozzleConfig, *, distance: float | None = None) -> float:
    """[m] radius of the wetted disc on a canopy perpendicular to the spray axis.

    ``distance`` [m] from the nozzle to the canopy defaults to ``nozzle.spray_distance`` (the spray
    frame on the canopy). A tilted nozzle wets an ellipse that is larger than this disc.
    """
    h = nozzle.spray_distance if distance is None else float(distance)
    return h * math.tan(nozzle.half_angle_rad)


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(96)


def pass_profile(nozzle: NozzleConfig, z: ArrayLike, *, speed: float) -> FloatArray:
    """[L/m^2] dose across one straight pass of a nozzle perpendicular to the canopy.

    The nozzle moves at ``speed`` [m/s] at ``nozzle.spray_distance`` from the canopy with the
    pump fully on; ``z`` [m] (any shape) is the distance from the pass's centre line. This is the
    line integral of the footprint along the pass divided by the speed (Gauss-Legendre), an
    independent cross-check of the grid integration and the basis of
    :func:`spray_width_for_overlap`.
    """
    radius = footprint_radius(nozzle)
    return (
        nozzle.flow_l_per_s / (speed * radius) * unit_pass_profile(nozzle, np.asarray(z) / radius)
    )


def unit_pass_profile(nozzle: NozzleConfig, zeta: ArrayLike) -> FloatArray:
    """Pass profile for unit flow, speed and radius at ``zeta = z / R``; integrates to 1."""
    zs = np.abs(np.asarray(zeta, dtype=float))
    half = np.sqrt(np.clip(1.0 - zs**2, 0.0, None))  # half chord of the unit disc
    xi = 0.5 * half[..., None] * (_GL_NODES + 1.0)
    u = np.sqrt(xi**2 + zs[..., None] ** 2)
    chord = half * (nozzle.profile_weight(u) @ _GL_WEIGHTS)  # = 2 * integral_0^half p dxi
    return np.where(zs < 1.0, chord / (math.pi * nozzle.profile_norm), 0.0)


@functools.lru_cache(maxsize=64)
def _profile_table(nozzle: NozzleConfig) -> tuple[FloatArray, FloatArray]:
    zeta = np.linspace(-1.0, 1.0, 4001)
    return zeta, unit_pass_profile(nozzle, zeta)


def stroke_cv(nozzle: NozzleConfig, *, spray_width: float) -> float:
    """Coefficient of variation [-] of the dose summed over parallel passes ``spray_width`` [m]
    apart (an endless lawnmower of perpendicular passes at ``nozzle.spray_distance``).

    Evaluated over one period of the summed pass profile (:func:`pass_profile`).
    """
    radius = footprint_radius(nozzle)
    omega = float(spray_width) / radius
    require(omega > 0 and math.isfinite(omega), "spray_width", spray_width, "must be > 0 [m]")
    zeta_tab, prof_tab = _profile_table(nozzle)
    zeta = (np.arange(400) + 0.5) * (omega / 400)
    k = np.arange(-math.ceil(1.0 / omega) - 1, math.ceil(1.0 / omega) + 2)
    summed = np.interp(zeta[:, None] + k[None, :] * omega, zeta_tab, prof_tab, 0.0, 0.0).sum(1)
    return float(np.std(summed) / np.mean(summed))


@functools.lru_cache(maxsize=64)  # pure function of frozen settings; called per RunConfig
def spray_width_for_overlap(
    nozzle: NozzleConfig, *, overlap: float | None = None, max_cv: float = 0.05
) -> float:
    """[m] stroke spacing (the reference's spray width) for this nozzle and profile.

    With ``overlap`` (a share of the footprint width in ``[0, 1)``) the spacing is
    ``(1 - overlap) * 2 * footprint_radius(nozzle)``. Without it the spacing is the widest one for
    which the summed dose of neighbouring perpendicular passes has a coefficient of variation of
    at most ``max_cv`` (default 5 %) at that spacing and at every narrower one, so a tracking error
    that narrows the strokes does not make the dose uneven (see :func:`stroke_cv`).
    """
    width = 2.0 * footprint_radius(nozzle)
    if overlap is not None:
        require(0.0 <= overlap < 1.0, "overlap", overlap, "must be in [0, 1)")
        return (1.0 - overlap) * width
    require(0.0 < max_cv < 1.0, "max_cv", max_cv, "must be in (0, 1)")
    best = 0.0
    for omega in np.arange(0.02, 2.0 + 1e-9, 0.005):
        if stroke_cv(nozzle, spray_width=omega * width / 2.0) > max_cv:
            break
        best = float(omega * width / 2.0)
    require(best > 0.0, "max_cv", max_cv, "no stroke spacing reaches this uniformity")
    return best


#: Offsets of the default reference (no boundary pass) as shares of the footprint radius ``R``:
#: the strokes turn 0.18 R (0.6 sigma of the default nozzle's profile) inside the upper and lower
#: boundaries and the first and last strokes sit 0.3 R (1 sigma) inside the segment ends; swept
#: on the bundled rows (kinematic plant, flow following the strokes) for coverage >= 99 % at the
#: least waste. The ends take the larger offset: between two turnarounds on the same side the
#: upper and lower edges get only the fading ends of two strokes, the segment ends a whole stroke.
#: The end offset where the summed pass profiles lay exactly 0.5x at the segment's end is 0.343 R
#: (1.14x this one); with it the bundled rows waste 0.3-0.4 points less, but rows of small vines
#: fall to 98.5 % coverage (their ends are a larger share of their outline), so 0.3 R stays. How
#: low waste can go at all: :mod:`vinespray.spray.floor`.
STROKE_OFFSETS_PER_RADIUS = {"height_offset": 0.18, "end_offset": 0.3}

#: Offsets of the edge-covering reference with the boundary pass (an option since the default
#: turned it off: it drives the base backwards) as shares of the footprint radius ``R``: the
#: boundary pass 0.3 R (1 sigma of the default profile) inside the upper and lower boundaries,
#: the segment ends and the corners, the strokes turning 0.6 R inside the boundaries and starting
#: 0.3 R inside the ends. Swept for the default nozzle only (boundary offset 0.2-0.4 R, height
#: offset 0.45-0.75 R, corner offset 0.3-0.45 R; demo_row and paper_row, kinematic plant):
#: coverage 99.9 %, waste 9.2 % and 8.3 %, overdose 3.4 % and 2.4 % (the pass lays 1.5x along
#: the edges), dose CV 0.27 and 0.26. (The shares tuned for the hollow-cone nozzle, 0.75 / 0.6 /
#: 0.85 R, left 16 % of this nozzle's foliage uncovered.)
EDGE_OFFSETS_PER_RADIUS = {
    "boundary_offset": 0.3,
    "corner_offset": 0.3,
    "height_offset": 0.6,
    "end_offset": 0.3,
}
BOUNDARY_SPEED_SHARE = 2.0 / 3.0
"""The boundary pass runs at this share of the path speed: 1.5x the dose along the edges."""


def stroke_geometry(
    nozzle: NozzleConfig, *, boundary_pass: bool = False, offset_scale: float = 1.0
) -> dict[str, float]:
    """The reference's geometry for ``nozzle`` [m], the one derivation of it: ``spray_width``
    (:func:`spray_width_for_overlap`, rounded down to the millimetre), the four offsets (each its
    share of the footprint radius times ``offset_scale`` [-]: the strokes' ``height_offset`` and
    ``end_offset`` from :data:`STROKE_OFFSETS_PER_RADIUS`, or from :data:`EDGE_OFFSETS_PER_RADIUS`
    with the boundary pass, which covers the edges; the boundary pass's own ``boundary_offset``
    and ``corner_offset`` from the latter) and a ``lead_out`` of one footprint radius."""
    require(
        math.isfinite(offset_scale) and offset_scale >= 0.0,
        "offset_scale",
        offset_scale,
        "must be a finite number >= 0",
    )
    radius = footprint_radius(nozzle)
    shares = {**EDGE_OFFSETS_PER_RADIUS}
    if not boundary_pass:
        shares.update(STROKE_OFFSETS_PER_RADIUS)
    out = {name: round(share * radius * offset_scale, 4) for name, share in shares.items()}
    out["spray_width"] = math.floor(spray_width_for_overlap(nozzle) * 1000.0 + 1e-9) / 1000.0
    out["lead_out"] = round(radius, 3)
    return out


def reference_for_nozzle(
    nozzle: NozzleConfig,
    *,
    speed: float | None = None,
    offset_scale: float = 1.0,
    boundary_pass: bool = False,
) -> ReferenceConfig:
    """A reference with the geometry of :func:`stroke_geometry` for ``nozzle``; ``speed`` [m/s]
    is the dose speed (None: auto, from the dose)."""
    geometry: dict[str, Any] = stroke_geometry(
        nozzle, boundary_pass=boundary_pass, offset_scale=offset_scale
    )
    return ReferenceConfig(
        speed=speed,  # type: ignore[arg-type]  # None: auto
        boundary_pass=boundary_pass,
        **geometry,
    )
