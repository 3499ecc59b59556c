"""Agronomic metrics against hand-computed cases: volume per hectare, deposit statistics,
off-target split, water-sensitive-paper cards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vinespray.row.model import Row, make_segment
from vinespray.spray import CanopyGrid, Deposit, NozzleConfig, foliage_fraction
from vinespray.spray.agronomy import (
    DropletSpectrum,
    agronomic_metrics,
    droplet_density,
    foliage_deposit,
    off_target,
    stain_coverage,
    wsp_cards,
)
from vinespray.spray.dose import DoseConfig, ground_l_per_ha

# one segment 1 m long, foliage from 0.5 to 1.0 m; a 0.1 m grid from x = -0.5 to 1.5, z 0 to 1.5
ROW = Row(segments=(make_segment([0.0, 1.0], [0.5, 0.5], [1.0, 1.0]),))
GRID = CanopyGrid(x_min=-0.5, z_min=0.0, cell_size=0.1, nx=20, nz=15)
FOLIAGE = foliage_fraction(ROW, GRID)


def deposit(dose: np.ndarray, sprayed: float | None = None) -> Deposit:
    on_grid = float(dose.sum() * GRID.cell_area)
    return Deposit(
        grid=GRID,
        dose=dose,
        foliage=FOLIAGE,
        liquid_sprayed_l=on_grid if sprayed is None else sprayed,
        nozzle=NozzleConfig(),
    )


def test_foliage_mask_of_the_fixture():
    assert FOLIAGE.sum() * GRID.cell_area == pytest.approx(0.5)  # 1 m x 0.5 m


def test_uniform_deposit_volume_and_statistics():
    dose = np.where(FOLIAGE > 0, 0.02, 0.0)  # 20 mL/m^2 on the foliage only
    m = agronomic_metrics(deposit(dose), row=ROW, dose=DoseConfig(row_spacing_m=2.5))
    # 0.5 m^2 x 0.02 L/m^2 = 0.01 L over 0.5 m^2 = 200 L/ha LWA
    assert m["applied_l_per_ha_lwa"] == pytest.approx(200.0)
    assert m["on_foliage_l_per_ha_lwa"] == pytest.approx(200.0)
    assert m["target_l_per_ha_lwa"] == pytest.approx(200.0)
    # 0.01 L on a face of a 1 m row, half of 2.5 m of ground: 0.01 / 1.25 m^2 = 80 L/ha
    assert m["applied_l_per_ha_ground"] == pytest.approx(80.0)
    d = m["deposit_ul_per_cm2"]
    assert d["mean"] == pytest.approx(2.0)  # 0.02 L/m^2 = 2 µL/cm^2
    assert d["cv"] == pytest.approx(0.0, abs=1e-12)
    assert d["p5"] == d["p95"] == pytest.approx(2.0)
    assert m["off_target"]["on_foliage"] == pytest.approx(1.0)
    assert m["off_target"]["drift_prone"] == pytest.approx(0.0)


def test_ground_volume_by_hand():
    assert ground_l_per_ha(1.0, row_length_m=10.0, row_spacing_m=2.5) == pytest.approx(800.0)


def test_deposit_percentiles_and_cv_of_two_halves():
    dose = np.zeros(FOLIAGE.shape)
    fol = FOLIAGE > 0
    cols = np.arange(GRID.nx)
    left = fol & (cols[None, :] < 10)  # x < 0.5 m: half the foliage
    dose[left] = 0.01
    dose[fol & ~left] = 0.03
    d = foliage_deposit(deposit(dose))
    assert d["mean"] == pytest.approx(2.0)
    assert d["cv"] == pytest.approx(0.5)  # values 1 and 3 µL/cm^2, equal areas: sd 1, mean 2
    assert d["p10"] == pytest.approx(1.0) and d["p90"] == pytest.approx(3.0)


def test_off_target_split_above_below_gaps_and_off_grid():
    dose = np.zeros(FOLIAGE.shape)
    z = GRID.z
    x = GRID.x
    on_row = (x > 0.0) & (x < 1.0)
    dose[np.ix_(z > 1.0, on_row)] = 0.01  # above: 5 rows x 10 columns x 0.01 m^2 = 0.005 L
    dose[np.ix_(z < 0.5, on_row)] = 0.02  # below: 5 x 10 x 0.01 x 0.02 = 0.01 L
    dose[np.ix_(z < 0.2, x > 1.0)] = 0.05  # beyond the row's end: 2 x 5 x 0.01 x 0.05 = 0.005 L
    sprayed = 0.005 + 0.01 + 0.005 + 0.005  # 0.005 L passed off the grid
    s = off_target(deposit(dose, sprayed), ROW)
    assert s["above"] == pytest.approx(0.2)
    assert s["below"] == pytest.approx(0.4)
    assert s["gaps"] == pytest.approx(0.2)
    assert s["off_grid"] == pytest.approx(0.2)
    assert s["on_foliage"] == pytest.approx(0.0)
    assert s["drift_prone"] == pytest.approx(0.6)


def test_stain_coverage_and_droplet_density_by_hand():
    mono = DropletSpectrum(dv50_um=150.0, gsd=1.0)
    v = 1e-5  # 1 µL/cm^2 = 1e-9 m^3 / 1e-4 m^2
    # stains: 1.5 s^2 V / D = 1.5 * 4 * 1e-5 / 150e-6 = 0.4 of the area; overlap 1 - e^-0.4
    assert float(stain_coverage(v, spectrum=mono, spread_factor=2.0)) == pytest.approx(
        1.0 - math.exp(-0.4)
    )
    # droplets: V / (pi D^3 / 6) per m^2 -> per cm^2
    n = v / (math.pi * 150e-6**3 / 6.0) * 1e-4
    assert float(droplet_density(v, spectrum=mono)) == pytest.approx(n)
    # a spread of sizes: more small droplets per volume, more stain area
    wide = DropletSpectrum(dv50_um=150.0, gsd=1.6)
    assert wide.volume_moment(-1.0) == pytest.approx(math.exp(0.5 * math.log(1.6) ** 2) / 150e-6)
    assert float(stain_coverage(v, spectrum=wide)) > float(stain_coverage(v, spectrum=mono))


def test_cards_lie_on_the_foliage_and_read_its_deposit():
    dose = np.where(FOLIAGE > 0, 0.02, 0.0)
    mono = DropletSpectrum(dv50_um=150.0, gsd=1.0)
    cards = wsp_cards(deposit(dose), spacing_m=(0.2, 0.2), spectrum=mono, spread_factor=2.0)
    # centres at x = -0.4, -0.2, ..., 1.4 and z = 0.1, 0.3, ...: on the foliage (0..1, 0.5..1)
    # a 26 x 76 mm card fits at x = 0.2, 0.4, 0.6, 0.8 (0.0 straddles the segment's start) and
    # z = 0.7, 0.9 (0.5 straddles the lower boundary): 8 cards
    assert cards.x.size == 8
    assert np.all((cards.x > 0.0) & (cards.x < 1.0) & (cards.z > 0.5) & (cards.z < 1.0))
    np.testing.assert_allclose(cards.deposit_ul_cm2, 2.0)
    # 2 µL/cm^2 -> A = 0.8
    np.testing.assert_allclose(cards.coverage, 1.0 - math.exp(-0.8))


def test_metrics_mapping_has_the_cards_summary():
    dose = np.where(FOLIAGE > 0, 0.02, 0.0)
    m = agronomic_metrics(deposit(dose), row=ROW)
    cards = m["wsp_cards"]
    assert cards["count"] == 8
    assert cards["card_mm"] == [26.0, 76.0]
    assert 0.0 < cards["coverage"]["min"] <= cards["coverage"]["mean"] < 1.0
    assert "applied_l_per_ha_ground" not in m  # no row spacing given


def test_metrics_use_the_deposits_own_foliage_area_and_liquid():
    """One source of truth: the foliage area and the liquid on the foliage are the Deposit's
    (``foliage_area_m2``, ``liquid_on_foliage_l``), to the bit, for an uneven deposit."""
    rng = np.random.default_rng(7)
    dose = rng.uniform(0.0, 0.04, FOLIAGE.shape)
    dep = deposit(dose, sprayed=1.2 * float(dose.sum() * GRID.cell_area))
    m = agronomic_metrics(dep, row=ROW)
    assert m["foliage_area_m2"] == dep.foliage_area_m2 == pytest.approx(0.5)
    assert m["on_foliage_l_per_ha_lwa"] == dep.liquid_on_foliage_l / dep.foliage_area_m2 * 1e4
    assert m["off_target"]["on_foliage"] == dep.liquid_on_foliage_l / dep.liquid_sprayed_l
    # by hand: the foliage share of each cell times its dose and area
    on_by_hand = sum(
        FOLIAGE[i, j] * dose[i, j] * GRID.cell_area for i in range(GRID.nz) for j in range(GRID.nx)
    )
    assert dep.liquid_on_foliage_l == pytest.approx(on_by_hand, rel=1e-12)
