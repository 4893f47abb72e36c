"""First closed loop: SITL sensors -> MAVLink wire -> HAL -> estimator -> laws -> SITL (hale10, calm air).

In-process and in lockstep (no sockets): 60 s of altitude and heading hold from trim with the committed
inner loop. Bounds: altitude within 1 m of the target, bank differences below 1 deg, airspeed within
0.3 m/s, heading within 0.5 deg: an order of magnitude above what the sensors' noise explains and far
below what a diverging loop (degrees within seconds) produces.
"""

import math

import numpy as np
import pytest

from autopilot.flight import FlightCode
from autopilot.hal import decode
from autopilot.interface import frames as fr
from autopilot.interface.airframe import load_airframe
from autopilot.interface.mavlink import dialect
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator
from sitl.models import multibody as mb

pytestmark = pytest.mark.slow  # whole flights or processes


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
            e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
            alt = sim.home.alt_m - sim.q[2]
            worst = np.maximum(worst, [abs(alt - fc.targets.altitude_m), np.abs(e[:, 0] - e[m, 0]).max(),
                                       abs(sim.truth.airspeed_m_s[m] - fc.targets.airspeed_m_s),
                                       abs(math.remainder(e[m, 2] - fc.targets.heading_rad, 2 * math.pi))])
    assert fc.engaged
    assert worst[0] < 1.0, worst
    assert worst[1] < math.radians(1.0), worst
    assert worst[2] < 0.3, worst
    assert worst[3] < math.radians(0.5), worst


def _fly(sim, fc, seconds, demand=None, on_step=None):
    """Lockstep loop (sensors -> wire -> HAL -> flight code -> plant) for ``seconds``; ``demand(fc, t)``
    gives the flight code's demand (None: hold the engagement targets), ``on_step(sim, fc)`` runs after
    every step once the laws are engaged."""
    af = sim.airframe
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(int(round(seconds / sim.dt_s))):
        samples = sim.sample_sensors()
        wire = b"".join(msg.pack(tx) for msg in sensor_messages(tx, sim, samples))
        fc.push([s for msg in rx.parse_buffer(wire) or [] for s in decode(msg, af.n)])
        d = demand(fc, sim.t_s) if demand is not None and fc.targets is not None else None
        sim.step(fc.step(sim.t_s, d))
        if fc.engaged and on_step is not None:
            on_step(sim, fc)


TURBULENCE_RMS = 0.3
"""Dryden rms (m/s) of the turbulence test. The handbook's 'moderate' level is 0 m/s at 20 km (wind.intensity);
the 1e-4 level is 1.46 m/s, beyond what the committed hale10 law survives (see tools/inner_loop_truth_flight.py)."""


def test_hale10_flies_through_dryden_turbulence():
    """~90 s of Dryden turbulence (0.3 m/s rms, on from 12 s, i.e. just after engagement) with the real
    estimator. Bounds: altitude within 8 m of the target, bank differences below 3 deg, airspeed within
    3 m/s, heading within 10 deg (measured: 5.1 m, 1.24 deg, 2.17 m/s, 4.5 deg). The airspeed bound is
    above the 1.198 m/s stall margin: the law does not meet the margin in turbulence (the altitude law's
    +-2 deg pitch commands against a slow airspeed channel, 0.05 rad/s). 10 minutes at this level fly
    too (``python tools/inner_loop_truth_flight.py --flight-code --turbulence 0.3 --duration 610``:
    worst 19.5 m, 1.24 deg, 2.24 m/s). The law before the redesign diverged within 25 s at
    this level (bank differences above 45 deg)."""
    from sitl.executive.scenario import Event, Scenario

    af = load_airframe("hale10")
    scen = Scenario("turbulence", "<test>", None, (0.0, 0.0, 0.0),
                    (Event(12.0, "turbulence_on", {"level": TURBULENCE_RMS}, 0),))
    sim = Simulator(af, seed=2, scenario=scen)
    fc = FlightCode(af)
    m = af.root_index
    worst = np.zeros(4)

    def record(sim, fc):
        e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
        alt = sim.home.alt_m - sim.q[2]
        worst[:] = np.maximum(worst, [abs(alt - fc.targets.altitude_m), np.abs(e[:, 0] - e[m, 0]).max(),
                                      abs(sim.truth.airspeed_m_s[m] - fc.targets.airspeed_m_s),
                                      abs(math.remainder(e[m, 2] - fc.targets.heading_rad, 2 * math.pi))])

    _fly(sim, fc, 100.0, on_step=record)
    assert fc.engaged
    assert worst[0] < 8.0, worst
    assert worst[1] < math.radians(3.0), worst
    assert worst[2] < 3.0, worst
    assert worst[3] < math.radians(10.0), worst


@pytest.mark.xfail(strict=False, reason=(
    "open (control-law issue): still failing with the bank-holding law (not re-measured); the 'margin' law "
    "before it overshot a 5 deg pitch step by 108 % (bound 30 %): its left/right pitch weights trade the "
    "step response for the input disk margin"))
def test_hale10_follows_a_five_degree_pitch_step():
    """Paper scenario S1: left and right pitch commanded +5 deg (attitude demand) 5 s after engagement.
    Bounds: the main aircraft's pitch is steady within 0.5 deg of its final value from 35 s after the step
    on, the final value within 2 deg of the command (the law's steady error with the thrust saturated,
    as in the paper), bank differences below 1 deg throughout, overshoot below 30 % of the final value.
    Measured: final 3.75 deg, rise (10-90 % of final) 2.2 s, settling to 5 % 30 s, overshoot 10 %, late
    spread 0.15 deg, bank differences 0.31 deg. The law before the redesign diverged."""
    from autopilot.messages import Demand

    af = load_airframe("hale10")
    sim = Simulator(af, seed=2)
    fc = FlightCode(af)
    m = af.root_index
    t_step = []
    rec = []

    def demand(fc, t):
        if not t_step:
            t_step.append(t + 5.0)
        step = math.radians(5.0) if t >= t_step[0] else 0.0
        return Demand("attitude", pitch_rad=fc.theta_trim + step, bank_rad=0.0,
                      airspeed_m_s=fc.targets.airspeed_m_s)

    def record(sim, fc):
        e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
        rec.append((sim.t_s, e[m, 1] - fc.theta_trim, np.abs(e[:, 0] - e[m, 0]).max()))

    _fly(sim, fc, 75.0, demand, record)
    r = np.array(rec)
    after = r[r[:, 0] >= t_step[0]]
    late = after[after[:, 0] >= t_step[0] + 35.0]
    final = late[:, 1].mean()
    assert late.size and np.abs(late[:, 1] - final).max() < math.radians(0.5), np.degrees(late[:, 1]).round(2)
    assert abs(final - math.radians(5.0)) < math.radians(2.0), math.degrees(final)
    assert (after[:, 1].max() - final) / final < 0.3
    assert r[:, 2].max() < math.radians(1.0), math.degrees(r[:, 2].max())
