"""Stall margin of every aircraft from its own sensors: c_l / c_l,max (flight code).

No aircraft carries a strip c_l sensor, so the autopilot estimates each aircraft's mean lift coefficient
from what it does carry, the accelerometer, the pitot and the baro with its temperature:

    c_l,k = 2 m a_z,k / (rho_k V_k^2 S),  rho_k = p_k / (R T_k),  V_k = sqrt(2 q_c,k / rho_k)

a_z,k = -f_z,k the normal (body -z) specific force of aircraft k's accelerometer (thrust acts along body
x), m its mass, S its wing area (span x chord); the margin is c_l,k / c_l,max with the wing's c_l,max of
the airframe. (rho V^2 / 2 is the pitot's impact pressure, so the density cancels; it is computed as
written so that the airspeed is the pitot's true airspeed.) The normal force includes the tail's load, so
this is the aircraft's lift coefficient over its wing area, not a section value: the worst strip of the
vortex lattice (truth log) lies above it by the spanwise lift distribution.

The raw value is noisy (pitot noise enters twice through V^2), so it is low-passed over
``STALL_LOWPASS_TAU_S``. An aircraft whose accelerometer or pitot has no sample for ``STALL_STALE_S``,
or whose dynamic pressure is below ``MIN_DYNAMIC_PRESSURE_PA``, has no estimate (NaN).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.atmosphere import R_AIR, density_kg_m3

from .messages import AirspeedSample, BaroSample, ImuSample

STALL_LOWPASS_TAU_S = 0.5
"""Time constant of the first-order low pass of every aircraft's c_l estimate (s)."""
STALL_STALE_S = 0.25
"""An accelerometer or pitot sample older than this leaves its aircraft without an estimate (s)."""
MIN_DYNAMIC_PRESSURE_PA = 1.0
"""Below this impact pressure the lift coefficient is not computed (Pa)."""


class StallMarginEstimator:
    """Per-aircraft c_l and c_l / c_l,max from accelerometer, pitot, baro and temperature samples.

    ``push(sample)`` every sample (others are ignored), ``step(t_s)`` once per control period, then
    ``cl`` (N,) and ``margin`` (N,) hold the low-passed estimates (NaN where unknown).
    """

    def __init__(self, af: Airframe):
        self.n = af.n
        self.mass_kg = float(af.mass.mass_kg)
        self.area_m2 = float(af.wing.span_m * af.wing.chord_m)
        # the section's c_l,max: its polar's when the airframe names an airfoil (vehicle data), else the file's
        self.cl_max = float(af.airfoil.polar().cl_max if af.airfoil is not None else af.wing.cl_max)
        self._alt0 = float(af.design_point.altitude_m)
        self.reset()

    def reset(self) -> None:
        n = self.n
        self._fz = np.full(n, np.nan)
        self._qc = np.full(n, np.nan)
        self._p = np.full(n, np.nan)
        self._T = np.full(n, np.nan)
        self._t_acc = np.full(n, -np.inf)
        self._t_air = np.full(n, -np.inf)
        self._t = None
        self.cl = np.full(n, np.nan)
        self.margin = np.full(n, np.nan)

    def push(self, s) -> None:
        k = int(getattr(s, "aircraft", -1))
        if not 0 <= k < self.n:
            return
        if isinstance(s, ImuSample):
            if s.accel_m_s2 is not None and math.isfinite(float(s.accel_m_s2[2])):
                self._fz[k] = float(s.accel_m_s2[2])
                self._t_acc[k] = s.t_s
        elif isinstance(s, AirspeedSample):
            if math.isfinite(s.diff_pressure_pa):
                self._qc[k] = float(s.diff_pressure_pa)
                self._t_air[k] = s.t_s
        elif isinstance(s, BaroSample):
            if math.isfinite(s.pressure_pa) and s.pressure_pa > 0.0:
                self._p[k] = float(s.pressure_pa)
            if math.isfinite(s.temperature_k) and s.temperature_k > 0.0:
                self._T[k] = float(s.temperature_k)

    def density(self) -> np.ndarray:
        """Air density (N,) kg/m^3 of every aircraft: p / (R T) of its own baro and temperature; the
        standard atmosphere at the design altitude where they are missing."""
        own = np.isfinite(self._p) & np.isfinite(self._T)
        rho = np.full(self.n, float(density_kg_m3(self._alt0)))
        rho[own] = self._p[own] / (R_AIR * self._T[own])
        return rho

    def raw_cl(self, t_s: float) -> np.ndarray:
        """Unfiltered c_l (N,) of the latest samples at ``t_s`` (NaN where stale or below the pressure floor)."""
        rho = self.density()
        qc = self._qc
        ok = ((t_s - self._t_acc) <= STALL_STALE_S) & ((t_s - self._t_air) <= STALL_STALE_S) \
            & np.isfinite(self._fz) & (qc > MIN_DYNAMIC_PRESSURE_PA)
        out = np.full(self.n, np.nan)
        v = np.sqrt(2.0 * qc[ok] / rho[ok])  # pitot true airspeed
        out[ok] = 2.0 * self.mass_kg * (-self._fz[ok]) / (rho[ok] * v * v * self.area_m2)
        return out

    def step(self, t_s: float) -> np.ndarray:
        """Advance the low pass to ``t_s`` (s); returns ``margin`` (N,) = c_l / c_l,max."""
        t = float(t_s)
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        raw = self.raw_cl(t)
        a = min(dt / STALL_LOWPASS_TAU_S, 1.0)
        fresh = np.isfinite(raw)
        start = fresh & ~np.isfinite(self.cl)
        self.cl[start] = raw[start]
        keep = fresh & ~start
        self.cl[keep] += a * (raw[keep] - self.cl[keep])
        self.cl[~fresh] = np.nan
        self.margin = self.cl / self.cl_max
        return self.margin
