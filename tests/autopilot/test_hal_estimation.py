"""The flight code's view through MAVLink: SITL sensor messages -> wire -> HAL -> estimator vs truth."""

import math

import numpy as np
import pytest

from autopilot.estimation import Estimator
from autopilot.hal import decode
from autopilot.interface import frames as fr
from autopilot.interface.airframe import load_airframe
from autopilot.interface.mavlink import dialect
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator
from sitl.models import multibody as mb

pytestmark = pytest.mark.slow  # a closed-loop flight through MAVLink


def test_estimate_through_mavlink_matches_the_sitl_truth():
    """20 s of trimmed flight of demo3 (no autopilot yet, so no wind: the open-loop plant is unstable),
    every message packed and parsed again. Bounds from the sensor noise (design basis Sect. 3) with
    margin: attitude 0.5 deg, altitude 2 m, airspeed 0.5 m/s after 10 s of convergence. A unit slip in
    the wire format (hPa, degE7, mm, cm/s, deg C, gauss) breaks them by orders of magnitude.
    """
    af = load_airframe("demo3")
    sim = Simulator(af, seed=3)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    est = Estimator(af, rate_hz=100)
    errors = []
    for i in range(2000):
        samples = sim.sample_sensors()
        wire = b"".join(m.pack(tx) for m in sensor_messages(tx, sim, samples))
        for m in rx.parse_buffer(wire) or []:
            for s in decode(m, af.n):
                est.push(s)
        e = est.step(sim.t_s)
        if sim.t_s >= 10.0:
            C = mb.body_attitudes(sim.formation, sim.q)
            truth = fr.euler_321(C)
            d_att = np.abs(np.angle(np.exp(1j * (e.euler_rad - truth)))).max()
            d_alt = abs(e.altitude_m - (sim.home.alt_m - sim.q[2]))
            d_v = abs(e.airspeed_m_s - sim.truth.airspeed_m_s[af.root_index])
            errors.append((d_att, d_alt, d_v))
        sim.step(sim.trim.controls)
    err = np.array(errors).max(axis=0)
    assert err[0] < math.radians(0.5), err
    assert err[1] < 2.0, err
    assert err[2] < 0.5, err
    assert np.all(np.isfinite(err))
