"""U.S. Standard Atmosphere 1976 (identical to the ISA below 32 km), -5 km to 86 km geometric altitude.

Inputs are the **geometric** altitude Z above mean sea level (m). The 1976 standard tabulates its
layers in **geopotential** altitude H (m'), the height that has the same potential energy in a uniform
field g0; with the inverse-square gravity g(Z) = g0 (r0 / (r0 + Z))^2 of the standard,

    g0 dH = g(Z) dZ   =>   H = r0 Z / (r0 + Z),   Z = r0 H / (r0 - H),   r0 = 6 356 766 m

(r0 is the standard's effective earth radius at 45 deg 32' 33" latitude, where g = g0 at sea level).

Governing equations, per layer b with base H_b, molecular-scale temperature T_b and lapse rate L_b:

    hydrostatics       dp/dZ = -rho g(Z)   <=>   dp/dH = -rho g0
    ideal gas          rho = p M0 / (R* T)
    temperature        T(H) = T_b + L_b (H - H_b)

whose integral is the pressure law used below (see :func:`_pressure_in_layer`). Between 80 and 86 km
the standard's kinetic temperature differs from the molecular-scale temperature by the ratio
M/M0 (>= 0.99958 at 86 km); this module returns the molecular-scale temperature there (pressure and
density are exact: they depend on T_M only).

Every scalar function is ``numba.njit(cache=True)`` so the flight-dynamics kernels can call it;
:func:`atmosphere` bundles them into an :class:`Atmosphere` record for ordinary Python callers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.interface.frames import G0_M_S2

R_STAR = 8.31432
"""Universal gas constant of the 1976 standard (J / (mol K))."""
M0 = 0.0289644
"""Mean molar mass of sea-level air (kg / mol)."""
G0 = G0_M_S2
"""Standard gravity (m / s^2); also the unit that turns geopotential into geopotential metres."""
R_AIR = R_STAR / M0
"""Specific gas constant of air (J / (kg K)), 287.0531."""
GAMMA = 1.4
"""Ratio of specific heats of air."""
R0_EARTH_M = 6356766.0
"""Effective earth radius for the geometric <-> geopotential conversion (m)."""
T0_K = 288.15
"""Sea-level temperature (K)."""
P0_PA = 101325.0
"""Sea-level pressure (Pa)."""
SUTHERLAND_BETA = 1.458e-6
"""Sutherland's constant beta (kg / (m s K^0.5))."""
SUTHERLAND_S_K = 110.4
"""Sutherland's temperature S (K)."""
Z_MIN_M = -5000.0
"""Lowest geometric altitude of the standard (m)."""
Z_MAX_M = 86000.0
"""Highest geometric altitude covered here (m); top of the geopotential-layer part of the standard."""

# Layer bases: geopotential altitude H_b (m') and lapse rate L_b (K/m'); the last layer ends at
# 84 852 m' (86 km geometric).
_H_BASE = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0])
_LAPSE = np.array([-0.0065, 0.0, 0.001, 0.0028, 0.0, -0.0028, -0.002])
_HGP_MIN = R0_EARTH_M * Z_MIN_M / (R0_EARTH_M + Z_MIN_M)
_HGP_MAX = R0_EARTH_M * Z_MAX_M / (R0_EARTH_M + Z_MAX_M)


def _layer_bases():
    """Base temperatures (K) and pressures (Pa) obtained by chaining the layer laws up from sea level."""
    t = np.empty(_LAPSE.size)
    p = np.empty(_LAPSE.size)
    t[0], p[0] = T0_K, P0_PA
    for b in range(_LAPSE.size - 1):
        dh = _H_BASE[b + 1] - _H_BASE[b]
        t[b + 1] = t[b] + _LAPSE[b] * dh
        if _LAPSE[b] == 0.0:
            p[b + 1] = p[b] * math.exp(-G0 * M0 * dh / (R_STAR * t[b]))
        else:
            p[b + 1] = p[b] * (t[b] / t[b + 1]) ** (G0 * M0 / (R_STAR * _LAPSE[b]))
    return t, p


_T_BASE, _P_BASE = _layer_bases()


class Atmosphere(NamedTuple):
    """Standard-atmosphere state at one altitude (SI units)."""

    temperature_k: float
    pressure_pa: float
    density_kg_m3: float
    speed_of_sound_m_s: float
    dynamic_viscosity_pa_s: float


@njit(cache=True)
def geopotential_altitude_m(h_m):
    """Geopotential altitude H (m') of the geometric altitude h (m): H = r0 h / (r0 + h)."""
    return R0_EARTH_M * h_m / (R0_EARTH_M + h_m)


@njit(cache=True)
def geometric_altitude_m(hgp_m):
    """Geometric altitude Z (m) of the geopotential altitude H (m'): Z = r0 H / (r0 - H)."""
    return R0_EARTH_M * hgp_m / (R0_EARTH_M - hgp_m)


@njit(cache=True)
def gravity_m_s2(h_m):
    """Gravity of the standard (m/s^2) at the geometric altitude h (m): g0 (r0 / (r0 + h))^2."""
    return G0 * (R0_EARTH_M / (R0_EARTH_M + h_m)) ** 2


@njit(cache=True)
def _layer(hgp_m):
    """Index b of the layer holding geopotential altitude H (m'); a boundary belongs to the upper layer."""
    if not (_HGP_MIN <= hgp_m <= _HGP_MAX):
        raise ValueError("altitude outside the -5 km .. 86 km range of the standard atmosphere")
    b = 0
    while b < _LAPSE.size - 1 and hgp_m >= _H_BASE[b + 1]:
        b += 1
    return b


@njit(cache=True)
def _temperature_in_layer(b, hgp_m):
    # Linear (lapse-rate) temperature profile in geopotential altitude: T = T_b + L_b (H - H_b).
    return _T_BASE[b] + _LAPSE[b] * (hgp_m - _H_BASE[b])


@njit(cache=True)
def _pressure_in_layer(b, hgp_m):
    # Integral of dp/p = -g0 M0 dH / (R* T(H)) across the layer:
    #   gradient layer (L_b != 0):  p = p_b (T_b / T)^(g0 M0 / (R* L_b))
    #   isothermal layer (L_b = 0): p = p_b exp(-g0 M0 (H - H_b) / (R* T_b))
    if _LAPSE[b] == 0.0:
        return _P_BASE[b] * math.exp(-G0 * M0 * (hgp_m - _H_BASE[b]) / (R_STAR * _T_BASE[b]))
    t = _temperature_in_layer(b, hgp_m)
    return _P_BASE[b] * (_T_BASE[b] / t) ** (G0 * M0 / (R_STAR * _LAPSE[b]))


@njit(cache=True)
def temperature_k(h_m):
    """Temperature (K) at geometric altitude ``h_m`` (m)."""
    hgp = geopotential_altitude_m(h_m)
    return _temperature_in_layer(_layer(hgp), hgp)


@njit(cache=True)
def pressure_pa(h_m):
    """Static pressure (Pa) at geometric altitude ``h_m`` (m)."""
    hgp = geopotential_altitude_m(h_m)
    return _pressure_in_layer(_layer(hgp), hgp)


@njit(cache=True)
def density_kg_m3(h_m):
    """Air density (kg/m^3) at geometric altitude ``h_m`` (m), from the ideal gas law rho = p / (R T)."""
    hgp = geopotential_altitude_m(h_m)
    b = _layer(hgp)
    return _pressure_in_layer(b, hgp) / (R_AIR * _temperature_in_layer(b, hgp))


@njit(cache=True)
def speed_of_sound_m_s(h_m):
    """Speed of sound (m/s) at geometric altitude ``h_m`` (m): a = sqrt(gamma R T)."""
    return math.sqrt(GAMMA * R_AIR * temperature_k(h_m))


@njit(cache=True)
def dynamic_viscosity_pa_s(h_m):
    """Dynamic viscosity (Pa s) at geometric altitude ``h_m`` (m), Sutherland: mu = beta T^1.5 / (T + S)."""
    t = temperature_k(h_m)
    return SUTHERLAND_BETA * t ** 1.5 / (t + SUTHERLAND_S_K)


@njit(cache=True)
def altitude_from_pressure_m(p_pa):
    """Geometric altitude (m) at which the standard pressure equals ``p_pa`` (Pa); inverse of pressure_pa.

    The layer laws of :func:`_pressure_in_layer` solved for H:
      gradient layer:   H = H_b + (T_b / L_b) ((p / p_b)^(-R* L_b / (g0 M0)) - 1)
      isothermal layer: H = H_b - (R* T_b / (g0 M0)) ln(p / p_b)
    then converted to geometric altitude.
    """
    if not (pressure_pa(Z_MAX_M) <= p_pa <= pressure_pa(Z_MIN_M)):
        raise ValueError("pressure outside the -5 km .. 86 km range of the standard atmosphere")
    b = 0
    while b < _LAPSE.size - 1 and p_pa <= _P_BASE[b + 1]:
        b += 1
    if _LAPSE[b] == 0.0:
        hgp = _H_BASE[b] - R_STAR * _T_BASE[b] / (G0 * M0) * math.log(p_pa / _P_BASE[b])
    else:
        hgp = _H_BASE[b] + _T_BASE[b] / _LAPSE[b] * (
            (p_pa / _P_BASE[b]) ** (-R_STAR * _LAPSE[b] / (G0 * M0)) - 1.0)
    return geometric_altitude_m(hgp)


def atmosphere(h_m: float) -> Atmosphere:
    """Full standard-atmosphere state at geometric altitude ``h_m`` (m above mean sea level)."""
    h = float(h_m)
    return Atmosphere(temperature_k(h), pressure_pa(h), density_kg_m3(h), speed_of_sound_m_s(h),
                      dynamic_viscosity_pa_s(h))
