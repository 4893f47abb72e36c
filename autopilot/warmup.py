"""Compile the flight code's kernels before a real-time clock starts.

The estimator and the shared atmosphere and frame routines are numba kernels (``cache=True``): each is
compiled the first time it runs in a process, or loaded from the cache (``__pycache__``) when it has been
compiled on this machine before. On an empty cache the first estimator step takes seconds (about 14 s for
hale10 on a 2-core machine), and a real-time loop would miss that many deadlines while the SITL flies on.
:func:`warm_up` runs a throwaway :class:`autopilot.flight.FlightCode` (its own estimator and laws; nothing
the vehicle flies is touched) through ``duration_s`` of synthetic samples: a steady, wings-level flight at
the airframe's design point in still ISA air, every sensor every loop and the GPS at SENS_GPS_RATE, under a
guidance demand, so every kernel of a normal loop is compiled or loaded before the clock starts.

Frames: NED earth axes, body x forward, y right, z down; the specific force of a level flight at pitch
theta is f_b = -C_bn g_n = (g sin theta, 0, -g cos theta) (m/s^2).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .estimation.tuning import ROOT_SHIFT_WARMUP_S
from .interface import atmosphere as isa
from .interface.frames import G0_M_S2
from .messages import (AirspeedSample, BaroSample, Demand, EncoderSample, GpsSample, ImuSample)
from .params import ParamStore, cruise_airspeed_m_s

EARTH_FIELD_NED_GAUSS = (0.25, 0.0, 0.40)
"""A mid-latitude earth field (gauss, NED) for the synthetic magnetometers."""
MERIDIAN_RADIUS_EQUATOR_M = 6335439.0
"""WGS-84 meridian radius of curvature at the equator (m): metres north per radian of latitude there."""


def synthetic_samples(af, t_s: float, theta_rad: float, airspeed_m_s: float, gps: bool, rng) -> list:
    """One loop's samples of every aircraft (typed messages as the link delivers them): steady level flight
    north at ``airspeed_m_s`` (m/s), pitch ``theta_rad`` (rad), at the design altitude, no wind, joints at 0;
    a GPS fix on the airframe's GPS aircraft when ``gps``. White noise from ``rng`` (numpy Generator) on
    every value, of about the sensors' own size: the estimator's monitors take a constant value for a frozen
    sensor."""
    h = float(af.design_point.altitude_m)
    p_pa, t_k = float(isa.pressure_pa(h)), float(isa.temperature_k(h))
    rho = p_pa / (287.05287 * t_k)
    st, ct = math.sin(theta_rad), math.cos(theta_rad)
    f_b = (G0_M_S2 * st, 0.0, -G0_M_S2 * ct)
    mn, me, md = EARTH_FIELD_NED_GAUSS
    m_b = (ct * mn - st * md, me, st * mn + ct * md)  # C_bn m_n for a pitch theta about body y
    def noisy(values, sigma):
        return tuple(float(v) for v in np.asarray(values, float) + sigma * rng.standard_normal(len(values)))

    q_pa = 0.5 * rho * airspeed_m_s * airspeed_m_s
    out: list = []
    for k in range(af.n):
        out.append(ImuSample(k, t_s, noisy((0.0, 0.0, 0.0), 1e-4), noisy(f_b, 0.02), noisy(m_b, 1e-3)))
        out.append(BaroSample(k, t_s, noisy((p_pa,), 0.5)[0], t_k))
        out.append(AirspeedSample(k, t_s, noisy((q_pa,), 0.01 * q_pa)[0]))
    if gps:
        lat = airspeed_m_s * t_s / MERIDIAN_RADIUS_EQUATOR_M  # flown north from (0, 0)
        for k in af.formation.gps_aircraft:
            d = noisy((0.0, 0.0, 0.0), 0.5)
            out.append(GpsSample(k - 1, t_s, lat + d[0] / MERIDIAN_RADIUS_EQUATOR_M, d[1] / 6378137.0, h + d[2],
                                 noisy((airspeed_m_s, 0.0, 0.0), 0.05), 3))
    out.append(EncoderSample(t_s, (0.0,) * (2 * (af.n - 1))))
    return out


def warm_up(af, params: ParamStore | None = None, controller_path=None,
            duration_s: float = ROOT_SHIFT_WARMUP_S + 1.0) -> tuple[float, bool]:
    """Fly a throwaway FlightCode of ``af`` (a copy of ``params`` with EKF_SETTLE_S 0; its controller file
    ``controller_path``) through ``duration_s`` of synthetic samples (module docstring); returns the wall
    time it took (s) and whether its laws engaged (so that they ran too). The default duration is the
    estimator's longest warm-up (its root-bias shift test starts after ROOT_SHIFT_WARMUP_S), so that every
    kernel of a nominal loop has run."""
    from .flight import FlightCode

    p = ParamStore.for_airframe(af.name)
    if params is not None:
        p.values.update(params.values)
    p.set("EKF_SETTLE_S", 0.0)  # the laws engage at the first valid estimate, so they are warmed up too
    t0 = time.perf_counter()
    fc = FlightCode(af, p, controller_path=controller_path)
    v = cruise_airspeed_m_s(p, af.design_point.airspeed_m_s)
    demand = Demand("guidance", float(af.design_point.altitude_m), 0.0, v)
    gps_every = max(1, int(round(p["SCHED_LOOP_RATE"] / p["SENS_GPS_RATE"])))
    rng = np.random.default_rng(0)
    for i in range(int(round(duration_s / fc.dt_s))):
        t = i * fc.dt_s
        fc.push(synthetic_samples(af, t, fc.theta_trim, v, gps=i % gps_every == 0, rng=rng))
        fc.step(t, demand)
    return time.perf_counter() - t0, bool(fc.engaged)
