"""Trim held in the SITL executive, with and without steady wind."""

import numpy as np

import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.channels import channel_names
from sitl.executive.scenario import parse_scenario
from sitl.executive.simulator import Simulator


@pytest.mark.parametrize("wind", ["", "[wind]\nnorth_m_s = -5.0\neast_m_s = 3.0\n"])
def test_trim_is_held_in_the_sitl_with_and_without_steady_wind(wind):
    """Trim commands, 2 s: the formation keeps its attitude, shape and airspeed (steady wind: relative
    to the air mass, so the start is in trim too)."""
    af = load_airframe("demo3")
    scn = parse_scenario(wind, "w.toml", af.n, channel_names(af.n)) if wind else None
    s = Simulator(af, seed=0, scenario=scn)
    q0 = s.q.copy()
    for _ in range(200):
        s.step(s.trim.controls)
    assert np.abs(s.q[3:] - q0[3:]).max() < 1e-6
    np.testing.assert_allclose(s.truth.airspeed_m_s, af.design_point.airspeed_m_s, rtol=1e-6)
    assert abs(s.q[2] - q0[2]) < 1e-4  # level
