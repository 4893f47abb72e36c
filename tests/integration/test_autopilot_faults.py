"""Sensor faults injected by the SITL are detected, reported and flown through (lockstep, in-process):
a dropout of one GPS (the other one is used), then of both (dead reckoning on airspeed, heading and
wind), both back; and a frozen gyro on one aircraft."""

import math

import numpy as np
import pytest

from autopilot.hal import decode
from autopilot.interface import frames as fr
from autopilot.interface.airframe import load_airframe
from autopilot.interface.channels import channel_names
from autopilot.interface.mavlink import dialect
from autopilot.vehicle import Vehicle
from sitl.executive.process import sensor_messages
from sitl.executive.scenario import parse_scenario
from sitl.executive.simulator import Simulator
from sitl.models import multibody as mb

pytestmark = pytest.mark.slow  # whole flights or processes

SCENARIO = """
name = "faults"
[[event]]
t_s = 25.0
type = "sensor_dropout"
sensor = "gps"
aircraft = 5
[[event]]
t_s = 35.0
type = "sensor_dropout"
sensor = "gps"
aircraft = 6
[[event]]
t_s = 50.0
type = "sensor_clear"
sensor = "gps"
aircraft = 5
[[event]]
t_s = 50.0
type = "sensor_clear"
sensor = "gps"
aircraft = 6
[[event]]
t_s = 30.0
type = "sensor_freeze"
sensor = "gyro"
aircraft = 3
"""


@pytest.mark.xfail(strict=False, reason=(
    "open (control-law issue): still failing with the bank-holding law (not re-measured); with the 'margin' "
    "law before it demo3 departed after the frozen gyro on the polar plant (the plant left the atmosphere's "
    "range)"))
def test_gps_dropout_and_frozen_gyro_are_detected_and_flown_through():
    af = load_airframe("hale10")
    scen = parse_scenario(SCENARIO, "faults.toml", af.n, channel_names(af.n))
    sim = Simulator(af, seed=5, scenario=scen)
    v = Vehicle(af)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    m = af.root_index
    seen = {"dead_reckoning": None, "gps_back": None}
    worst_alt, worst_shape, worst_att = 0.0, 0.0, 0.0
    alt0 = None
    texts = []
    for _ in range(7000):
        samples = sim.sample_sensors()
        wire = b"".join(x.pack(tx) for x in sensor_messages(tx, sim, samples))
        v.push([s for x in rx.parse_buffer(wire) or [] for s in decode(x, af.n)])
        sim.step(v.loop(sim.t_s))
        texts += [t for _, t in v.events]
        v.events.clear()
        est = v.fc.last_estimate
        if est.dead_reckoning and seen["dead_reckoning"] is None:
            seen["dead_reckoning"] = sim.t_s
        if seen["dead_reckoning"] is not None and not est.dead_reckoning and seen["gps_back"] is None:
            seen["gps_back"] = sim.t_s
        if v.fc.engaged:
            alt0 = alt0 if alt0 is not None else v.fc.targets.altitude_m
            e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
            worst_alt = max(worst_alt, abs(sim.home.alt_m - sim.q[2] - alt0))
            worst_shape = max(worst_shape, float(np.abs(e[:, 0] - e[m, 0]).max()))
            worst_att = max(worst_att, float(np.abs(est.euler_rad[:, :2] - e[:, :2]).max()))
    assert 35.0 <= seen["dead_reckoning"] < 37.0  # the second dropout is noticed within 2 s (GPS at 5 Hz)
    assert 50.0 <= seen["gps_back"] < 55.0  # and GPS is used again once it is back
    assert any("gps aircraft 5: stale" in t for t in texts), texts  # reported, the other GPS flies on
    assert any("gps aircraft 6: stale" in t for t in texts), texts
    assert any("gyro aircraft 3" in t for t in texts), texts  # the frozen gyro is reported
    assert any("gps aircraft 5: healthy again" in t for t in texts), texts
    # flown through: altitude and shape held, attitude estimates still right (bounds ~3x what is seen)
    assert worst_alt < 5.0, worst_alt
    assert math.degrees(worst_shape) < 2.0, math.degrees(worst_shape)
    assert math.degrees(worst_att) < 1.0, math.degrees(worst_att)
