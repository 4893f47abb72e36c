"""autopilot.interface.atmosphere against the published 1976 tables, JSBSim's FGStandardAtmosphere and hydrostatics.

JSBSim (src/models/atmosphere/FGStandardAtmosphere.cpp) takes the altitude above sea level
``position/h-sl-ft`` as geometric, converts it to geopotential with the same r0 = 6 356 766 m and uses
the same 1976 layer table (in ft and deg R, exact conversions of ours), so the comparison is made at
the altitude JSBSim reports, read back after ``run_ic()``. Its constants differ slightly from the
standard's: sea-level pressure 2116.228 psf (101325.55 Pa, +5.4e-6) and molar mass 28.9645 g/mol
instead of 28.9644 (+3.45e-6). With ln p = ln p0 - (M g0 / R*) int dH / T the relative pressure
difference is therefore at most 5.4e-6 + 3.45e-6 ln(p0 / p), and the density, rho = p M / (R* T),
differs by that plus another 3.45e-6; temperatures agree to round-off.
"""

from __future__ import annotations

import math

import jsbsim
import numpy as np
import pytest
from numba import njit

from autopilot.interface import atmosphere as atm

from jsbsim_rigid_body import FT_M, JSBSIM_ROOT, LBF_N, SLUG_KG

PSF_PA = LBF_N / FT_M**2
SLUG_FT3_KG_M3 = SLUG_KG / FT_M**3
JSBSIM_P_SL_REL = 2116.228 * PSF_PA / atm.P0_PA - 1.0  # +5.4e-6
JSBSIM_M_REL = 28.9645e-3 / atm.M0 - 1.0  # +3.45e-6


@pytest.fixture(scope="module")
def jsbsim_fdm():
    """JSBSim with the bare rigid test aircraft on its default (WGS84) earth."""
    fdm = jsbsim.FGFDMExec(str(JSBSIM_ROOT))
    fdm.set_debug_level(0)
    assert fdm.load_model("rigid")
    return fdm


@pytest.mark.parametrize("h_m", [0.0, 11000.0, 20000.0, 30000.0])
def test_matches_jsbsim_standard_atmosphere(jsbsim_fdm, h_m):
    fdm = jsbsim_fdm
    fdm["ic/h-sl-ft"] = h_m / FT_M
    assert fdm.run_ic()
    h_jsb = fdm["position/h-sl-ft"] * FT_M
    assert h_jsb == pytest.approx(h_m, abs=1e-3)
    ours = atm.atmosphere(h_jsb)
    t_jsb = fdm["atmosphere/T-R"] / 1.8
    p_jsb = fdm["atmosphere/P-psf"] * PSF_PA
    rho_jsb = fdm["atmosphere/rho-slugs_ft3"] * SLUG_FT3_KG_M3
    tol_p = abs(JSBSIM_P_SL_REL) + abs(JSBSIM_M_REL) * math.log(atm.P0_PA / ours.pressure_pa) + 1e-7
    assert t_jsb == pytest.approx(ours.temperature_k, rel=1e-8)
    assert p_jsb == pytest.approx(ours.pressure_pa, rel=tol_p)
    assert rho_jsb == pytest.approx(ours.density_kg_m3, rel=tol_p + abs(JSBSIM_M_REL))


# U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table I at geometric altitudes, as printed
# (5 significant figures): altitude m -> (T K, p Pa, rho kg/m^3).
PUBLISHED_GEOMETRIC = {
    -5000.0: (320.68, 1.7776e5, 1.9311),
    0.0: (288.15, 1.01325e5, 1.2250),
    11000.0: (216.77, 2.2700e4, 0.36480),
    20000.0: (216.65, 5.5293e3, 0.088910),
    86000.0: (None, 0.37338, 6.958e-6),  # T: kinetic 186.87 K differs from T_M (module docstring)
}


def _half_last_digit(value: float, significant: int) -> float:
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - significant + 1)


@pytest.mark.parametrize("h_m", sorted(PUBLISHED_GEOMETRIC))
def test_published_table_geometric(h_m):
    t_ref, p_ref, rho_ref = PUBLISHED_GEOMETRIC[h_m]
    ours = atm.atmosphere(h_m)
    if t_ref is not None:
        assert ours.temperature_k == pytest.approx(t_ref, abs=0.005)
    sig = 6 if h_m == 0.0 else 5
    assert ours.pressure_pa == pytest.approx(p_ref, abs=_half_last_digit(p_ref, sig))
    assert ours.density_kg_m3 == pytest.approx(rho_ref, abs=_half_last_digit(rho_ref, 4 if h_m == 86000.0 else 5))


def test_20_km_values():
    """20 km geometric: T 216.65 K, rho 0.08891 kg/m^3, p 5529.3 Pa; the often quoted 5474.9 Pa is the
    pressure at 20 km *geopotential* (20 063 m geometric), the base of the isothermal-to-inversion layer."""
    ours = atm.atmosphere(20000.0)
    assert ours.temperature_k == pytest.approx(216.65, abs=1e-9)
    assert ours.density_kg_m3 == pytest.approx(0.08891, abs=5e-6)
    assert ours.pressure_pa == pytest.approx(5529.3, abs=0.05)
    assert atm.pressure_pa(atm.geometric_altitude_m(20000.0)) == pytest.approx(5474.889, abs=5e-4)
    assert ours.speed_of_sound_m_s == pytest.approx(295.07, abs=0.005)
    assert ours.dynamic_viscosity_pa_s == pytest.approx(1.4216e-5, abs=5e-10)


# Layer-base values of the standard (its Table 4): geopotential m' -> (T_M K, p Pa).
PUBLISHED_BASES = {
    11000.0: (216.65, 22632.06),
    20000.0: (216.65, 5474.889),
    32000.0: (228.65, 868.0187),
    47000.0: (270.65, 110.9063),
    51000.0: (270.65, 66.93887),
    71000.0: (214.65, 3.956420),
    84852.0: (186.946, 0.3733836),
}


@pytest.mark.parametrize("hgp_m", sorted(PUBLISHED_BASES))
def test_published_layer_bases(hgp_m):
    t_ref, p_ref = PUBLISHED_BASES[hgp_m]
    z = atm.geometric_altitude_m(hgp_m)
    assert atm.temperature_k(z) == pytest.approx(t_ref, abs=5e-4)
    assert atm.pressure_pa(z) == pytest.approx(p_ref, abs=_half_last_digit(p_ref, 7))


def test_sea_level_transport_properties():
    ours = atm.atmosphere(0.0)
    assert ours.speed_of_sound_m_s == pytest.approx(340.29, abs=0.005)
    assert ours.dynamic_viscosity_pa_s == pytest.approx(1.7894e-5, abs=5e-10)


def test_hydrostatic_equilibrium():
    """dp/dZ = -rho g(Z), g = g0 (r0 / (r0 + Z))^2, by central differences (step 1 m: truncation
    ~ (dZ / scale height)^2 / 6 < 1e-8, round-off ~ 1e-12)."""
    dz = 1.0
    for z in np.linspace(-4900.0, 85900.0, 181):
        dpdz = (atm.pressure_pa(z + dz) - atm.pressure_pa(z - dz)) / (2 * dz)
        g = atm.G0 * (atm.R0_EARTH_M / (atm.R0_EARTH_M + z)) ** 2
        assert dpdz == pytest.approx(-atm.density_kg_m3(z) * g, rel=1e-7), z


def test_pressure_altitude_round_trip():
    for z in np.concatenate([np.linspace(-5000.0, 86000.0, 911),
                             [atm.geometric_altitude_m(h) for h in PUBLISHED_BASES]]):
        assert atm.altitude_from_pressure_m(atm.pressure_pa(z)) == pytest.approx(z, abs=1e-6)
    for p in np.geomspace(atm.pressure_pa(85999.0), atm.pressure_pa(-4999.0), 500):
        assert atm.pressure_pa(atm.altitude_from_pressure_m(p)) == pytest.approx(p, rel=1e-12)


def test_out_of_range_raises():
    for bad in (-5001.0, 86001.0):
        with pytest.raises(ValueError):
            atm.density_kg_m3(bad)
    with pytest.raises(ValueError):
        atm.altitude_from_pressure_m(0.1)


@njit
def _jitted_caller(h_m):
    return (atm.density_kg_m3(h_m), atm.temperature_k(h_m), atm.pressure_pa(h_m),
            atm.speed_of_sound_m_s(h_m), atm.dynamic_viscosity_pa_s(h_m),
            atm.altitude_from_pressure_m(atm.pressure_pa(h_m)))


def test_callable_from_numba():
    ours = atm.atmosphere(20000.0)
    rho, t, p, a, mu, h = _jitted_caller(20000.0)
    assert (rho, t, p, a, mu) == (ours.density_kg_m3, ours.temperature_k, ours.pressure_pa,
                                  ours.speed_of_sound_m_s, ours.dynamic_viscosity_pa_s)
    assert h == pytest.approx(20000.0, abs=1e-6)
