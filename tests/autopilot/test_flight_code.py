"""The flight code's loop: controller refused for another configuration, trim held until the estimates settle."""

import numpy as np
import pytest

from autopilot.flight import FlightCode, law_limits
from autopilot.interface.airframe import load_airframe, with_overrides
from autopilot.interface.controller_file import ControllerMismatch


def test_a_controller_of_another_configuration_is_refused_with_a_clear_message():
    af = with_overrides(load_airframe("demo3"), {"mass.mass_kg": 1.7})
    with pytest.raises(ControllerMismatch, match="config hash"):
        FlightCode(af)


def test_trim_is_held_until_the_estimates_have_settled():
    af = load_airframe("demo3")
    fc = FlightCode(af)
    for k in range(50):  # no sensor data at all: nothing valid, nothing engaged
        c = fc.step(0.01 * k)
    assert not fc.engaged
    np.testing.assert_array_equal(c, fc.trim)


def test_law_limits_keep_every_surface_within_its_travel():
    af = load_airframe("hale10")
    fc = FlightCode(af)
    lo, hi = law_limits(af, fc.names, fc.trim)
    lim = af.actuators.limit_rad
    for name, a, b in zip(fc.names, lo, hi):
        if name.startswith("elevator"):
            k = int(name.split("_")[1]) - 1
            assert fc.trim[5 * k + 2] + a == pytest.approx(-lim) and fc.trim[5 * k + 2] + b == pytest.approx(lim)
        if name.startswith("aileron"):
            k = int(name.split("_")[1]) - 1
            assert max(abs(fc.trim[5 * k]), abs(fc.trim[5 * k + 1])) + b / 2 == pytest.approx(lim)


def test_mixing_splits_the_aileron_and_shares_rudder_and_thrust():
    from autopilot.flight import mix

    names = ["elevator_1", "elevator_2", "aileron_1", "aileron_2", "rudder", "thrust"]
    trim = np.arange(10, dtype=float)
    c = mix(trim, names, [0.1, 0.2, 0.4, -0.6, 0.05, 3.0])
    delta = c - trim
    np.testing.assert_allclose(delta, [-0.2, 0.2, 0.1, 0.05, 3.0, 0.3, -0.3, 0.2, 0.05, 3.0])
