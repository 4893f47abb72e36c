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


def test_differential_thrust_pushes_the_right_half_and_yaws_left():
    from autopilot.flight import mix
    from autopilot.interface.channels import thrust_side

    names = ["elevator_1", "elevator_2", "elevator_3", "aileron_1", "aileron_2", "aileron_3", "rudder", "thrust",
             "thrust_diff"]
    trim = np.zeros(15)
    c = mix(trim, names, [0.0] * 7 + [1.0, 4.0])
    np.testing.assert_allclose(c[4::5], [1.0 - 4.0, 1.0, 1.0 + 4.0])  # AC1 left tip, AC2 centre, AC3 right
    y = np.array([-1.0, 0.0, 1.0])  # spanwise positions, body y right
    assert -np.sum(y * thrust_side(3) * 4.0) < 0.0  # N = -sum y_k F_x,k about body z (down): yaws left


def test_the_flight_mixer_is_the_design_plants_control_map():
    """Two codings of one mixing: autopilot.flight.mix (what flies) and sitl.design.pipeline.control_map (what
    the law was designed for) must move every physical channel alike, differential thrust included."""
    from autopilot.flight import mix
    from autopilot.interface.channels import channel_names
    from sitl.design.design_plant import control_map

    n = 4
    phys = channel_names(n) + [f"wind_d_{k + 1}" for k in range(n)]
    M, names = control_map(n, phys, differential_thrust=True)
    law = [s for s in names if not s.startswith("w_gust_")]
    u = np.random.default_rng(3).normal(size=len(law))
    trim = np.random.default_rng(4).normal(size=5 * n)
    np.testing.assert_allclose(mix(trim, law, u) - trim, (M[:5 * n, :len(law)] @ u), atol=1e-12)


def test_differential_thrust_limits_keep_both_sides_within_the_engine_range():
    af = load_airframe("hale10")
    fc = FlightCode(af)
    names = list(fc.names) + (["thrust_diff"] if "thrust_diff" not in fc.names else [])
    lo, hi = law_limits(af, names, fc.trim)
    i = names.index("thrust_diff")
    t = fc.trim[4::5]
    assert lo[i] == -hi[i] and hi[i] > 0.0
    assert np.all(t + hi[i] <= af.engine.thrust_max_n + 1e-9) and np.all(t - hi[i] >= af.engine.thrust_min_n - 1e-9)
    assert np.any(np.isclose(t + hi[i], af.engine.thrust_max_n)) or np.any(np.isclose(t - hi[i], af.engine.thrust_min_n))
