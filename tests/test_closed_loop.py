"""First closed loop: SITL sensors -> MAVLink wire -> HAL -> estimator -> laws -> SITL (hale10, calm air).

In-process and in lockstep (no sockets): 60 s of altitude and heading hold from trim with the committed
inner loop. Bounds: altitude within 1 m of the target, bank differences below 1 deg, airspeed within
0.3 m/s, heading within 0.5 deg: an order of magnitude above what the sensors' noise explains and far
below what a diverging loop (degrees within seconds) produces.
"""

import math

import numpy as np

from autopilot.flight import FlightCode
from autopilot.hal import decode
from sitl import multibody as mb
from sitl.airframe import load_airframe
from sitl.mavlink import dialect
from sitl.process import sensor_messages
from sitl.simulator import Simulator


def test_hale10_holds_altitude_and_heading_in_calm_air():
    af = load_airframe("hale10")
    sim = Simulator(af, seed=2)
    fc = FlightCode(af)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    m = af.root_index
    worst = np.zeros(4)
    for i in range(6000):
        samples = sim.sample_sensors()
        wire = b"".join(msg.pack(tx) for msg in sensor_messages(tx, sim, samples))
        fc.push([s for msg in rx.parse_buffer(wire) or [] for s in decode(msg, af.n)])
        sim.step(fc.step(sim.t_s))
        if fc.engaged:
            e = mb.euler_321(mb.body_attitudes(sim.formation, sim.q))
            alt = sim.home.alt_m - sim.q[2]
            worst = np.maximum(worst, [abs(alt - fc.targets.altitude_m), np.abs(e[:, 0] - e[m, 0]).max(),
                                       abs(sim.truth.airspeed_m_s[m] - fc.targets.airspeed_m_s),
                                       abs(math.remainder(e[m, 2] - fc.targets.heading_rad, 2 * math.pi))])
    assert fc.engaged
    assert worst[0] < 1.0, worst
    assert worst[1] < math.radians(1.0), worst
    assert worst[2] < 0.3, worst
    assert worst[3] < math.radians(0.5), worst
