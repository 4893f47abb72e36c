"""sitl.models.actuators against the closed forms of a second-order servo, a first-order lag and the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from autopilot.interface import channels as ch
from autopilot.interface.airframe import load_airframe
from sitl.models import actuators as act

AF = load_airframe("hale10")
W = AF.actuators.bandwidth_rad_s
ZETA = AF.actuators.damping
RATE = AF.actuators.rate_limit_rad_s
LIMIT = AF.actuators.limit_rad
TAU = AF.engine.time_constant_s
SIG = ZETA * W
WD = W * math.sqrt(1.0 - ZETA**2)
ELEV = ch.channel_index("elevator", 2)  # elevator of AC3


def bank() -> act.ActuatorBank:
    return act.ActuatorBank.from_airframe(AF)


def command(**values) -> np.ndarray:
    """A zero command with some channels set by name."""
    c = np.zeros(5 * AF.n)
    for name, value in values.items():
        c[ch.index_of(name)] = value
    return c


def run(b: act.ActuatorBank, dt: float, steps: int, cmd, channel: int) -> np.ndarray:
    """Output of one channel at t = dt, 2 dt, ..., steps dt."""
    return np.array([b.step(dt, cmd)[channel] for _ in range(steps)])


def step_response(t: np.ndarray, amplitude: float) -> np.ndarray:
    """Underdamped second-order step response x(t) = A (1 - e^-sigma t (cos wd t + sigma/wd sin wd t))."""
    return amplitude * (1.0 - np.exp(-SIG * t) * (np.cos(WD * t) + SIG / WD * np.sin(WD * t)))


def test_channel_layout():
    names = ch.channel_names(AF.n)
    assert len(names) == 50
    assert names[:5] == ["flap_left_1", "flap_right_1", "elevator_1", "rudder_1", "thrust_1"]
    assert names[-1] == "thrust_10"
    assert [ch.index_of(nm) for nm in names] == list(range(50))
    assert ch.channel_index("rudder", 9) == 48
    assert ch.thrust_indices(AF.n).tolist() == list(range(4, 50, 5))
    assert sorted(ch.surface_indices(AF.n).tolist() + ch.thrust_indices(AF.n).tolist()) == list(range(50))
    assert ch.kind_indices(AF.n, "elevator").tolist() == list(range(2, 50, 5))
    with pytest.raises(ValueError):
        ch.index_of("aileron_2")


def test_small_step_equals_analytic_second_order():
    """A 1 deg step stays linear (peak rate 8.7 A rad/s < 30 deg/s): samples equal the closed form."""
    amp = math.radians(1.0)
    b = bank()
    t = 0.01 * np.arange(1, 101)
    x = run(b, 0.01, 100, command(elevator_3=amp), ELEV)
    np.testing.assert_allclose(x, step_response(t, amp), rtol=0.0, atol=1e-14)


def test_overshoot_and_peak_time():
    """Peak exactly at t_p = pi / wd with overshoot exp(-zeta pi / sqrt(1 - zeta^2)) = 4.6 %."""
    amp = math.radians(1.0)
    t_peak = math.pi / WD
    overshoot = math.exp(-ZETA * math.pi / math.sqrt(1.0 - ZETA**2))
    assert overshoot == pytest.approx(0.04599, abs=1e-5)
    b = bank()
    x = run(b, t_peak / 100, 200, command(elevator_3=amp), ELEV)
    assert int(np.argmax(x)) == 99  # sample 100 is t_p
    assert x[99] == pytest.approx(amp * (1.0 + overshoot), rel=1e-12)
    assert b.rate_rad_s[2, 2] == pytest.approx(0.0, abs=1e-12)  # elevator of AC3 at its extremum


def test_step_is_exact_for_any_split():
    """Exactness, also through rate saturation and the stops: one 0.01 s step == ten 0.001 s steps."""
    rng = np.random.default_rng(5)
    coarse, fine = bank(), bank()
    at_stop = saturated = 0
    for k in range(600):
        if k % 60 == 0:
            cmd = rng.uniform(-0.6, 0.6, 50)
            cmd[ch.thrust_indices(AF.n)] = rng.uniform(-20.0, 120.0, AF.n)
        coarse.step(0.01, cmd)
        for _ in range(10):
            fine.step(0.001, cmd)
        at_stop += np.count_nonzero(np.abs(coarse.position[:, :4]) == LIMIT)
        saturated += np.count_nonzero(np.abs(coarse.rate_rad_s) == RATE)
    np.testing.assert_allclose(coarse.position, fine.position, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(coarse.rate_rad_s, fine.rate_rad_s, rtol=0.0, atol=1e-10)
    assert at_stop > 100 and saturated > 100  # both nonlinear modes were exercised


def test_rate_limit_caps_slope_of_large_step():
    """A 20 deg step slews at exactly 30 deg/s (a linear servo would peak at ~8.7 * 0.35 = 3 rad/s)."""
    b = bank()
    dt = 0.01
    x = run(b, dt, 150, command(elevator_3=LIMIT), ELEV)
    slope = np.diff(np.concatenate([[0.0], x])) / dt
    assert slope.max() <= RATE * (1.0 + 1e-12)
    # The ramp lasts from ~4 ms until x = r - 2 zeta R / w (17.8 deg), i.e. up to t ~ 0.59 s.
    x_exit = LIMIT - 2.0 * ZETA * RATE / W
    on_ramp = slice(5, int(x_exit / RATE / dt) - 1)
    np.testing.assert_allclose(slope[on_ramp], RATE, rtol=1e-12)
    assert x[-1] == pytest.approx(LIMIT, abs=1e-12)


def test_position_never_exceeds_limit():
    """Random and extreme commands; and 18 -> 20 deg, where the linear overshoot would pass 20 deg."""
    rng = np.random.default_rng(7)
    b = bank()
    peak = 0.0
    for k in range(3000):
        if k % int(rng.integers(1, 40)) == 0:
            cmd = rng.choice([-1.0, 1.0], 50) * rng.uniform(0.0, 0.8, 50)
        peak = max(peak, np.abs(b.step(0.01, cmd)[ch.surface_indices(AF.n)]).max())
    assert peak == pytest.approx(LIMIT, rel=1e-12)
    assert peak <= LIMIT

    start = math.radians(18.0)
    b = bank()
    b.reset(command(elevator_3=start))
    linear_peak = LIMIT + (LIMIT - start) * math.exp(-ZETA * math.pi / math.sqrt(1.0 - ZETA**2))
    assert linear_peak > LIMIT + 1e-3  # 20.09 deg without the stop
    x = run(b, 0.01, 100, command(elevator_3=math.radians(40.0)), ELEV)
    assert x.max() <= LIMIT
    assert x[-1] == LIMIT  # rests on the stop


def test_engine_lag_and_thrust_limits():
    b = bank()
    t = 0.01 * np.arange(1, 301)
    i = ch.channel_index("thrust", 4)
    f = run(b, 0.01, 300, command(thrust_5=60.0), i)
    np.testing.assert_allclose(f, 60.0 * (1.0 - np.exp(-t / TAU)), rtol=0.0, atol=1e-11)
    high = run(b, 0.01, 1000, command(thrust_5=250.0), i)
    assert high.max() <= AF.engine.thrust_max_n and high[-1] == pytest.approx(AF.engine.thrust_max_n, abs=1e-6)
    low = run(b, 0.01, 1000, command(thrust_5=-50.0), i)
    assert low.min() >= AF.engine.thrust_min_n and low[-1] == pytest.approx(AF.engine.thrust_min_n, abs=1e-6)


def _gain(omega: float, amp: float = math.radians(0.1), dt: float = 1e-3) -> float:
    """Steady sinusoidal gain (least-squares fit over the last 2 s of 4 s) of the elevator at omega."""
    b = bank()
    n = int(4.0 / dt)
    t_mid = (np.arange(n) + 0.5) * dt  # the held command is the sine at mid-step: a ZOH of gain sinc(w dt/2)
    x = np.array([b.step(dt, command(elevator_3=amp * math.sin(omega * tm)))[ELEV] for tm in t_mid])
    t = (np.arange(n) + 1) * dt
    keep = t >= 2.0
    basis = np.column_stack([np.sin(omega * t[keep]), np.cos(omega * t[keep])])
    coef, *_ = np.linalg.lstsq(basis, x[keep], rcond=None)
    return float(np.hypot(*coef)) / amp / np.sinc(omega * dt / (2.0 * np.pi))


def test_small_signal_bandwidth():
    """|H(jw)| = w_n^2 / |w_n^2 - w^2 + 2 i zeta w_n w|; -3 dB at w_n sqrt(1 - 2 z^2 + sqrt((1 - 2 z^2)^2 + 1))."""
    expected = W * math.sqrt(1.0 - 2.0 * ZETA**2 + math.sqrt((1.0 - 2.0 * ZETA**2) ** 2 + 1.0))
    assert expected / W == pytest.approx(1.01005, abs=1e-5)  # 19.14 rad/s for zeta = 0.7
    for omega in (2.0, 10.0, 30.0):
        exact = W**2 / abs(complex(W**2 - omega**2, 2.0 * ZETA * W * omega))
        assert _gain(omega) == pytest.approx(exact, rel=1e-4)
    measured = brentq(lambda om: _gain(om) - 1.0 / math.sqrt(2.0), 15.0, 25.0, xtol=1e-3)
    assert measured == pytest.approx(expected, rel=2e-4)


def test_stuck_channel_ignores_commands():
    b = bank()
    held = math.radians(5.0)
    b.stick("elevator_3", held)
    b.stick(ch.channel_index("thrust", 0), 0.0)  # dead engine
    rng = np.random.default_rng(3)
    for _ in range(200):
        out = b.step(0.01, rng.uniform(-0.5, 0.5, 50) + 50.0 * (np.arange(50) % 5 == 4))
        assert out[ELEV] == held and out[4] == 0.0
    assert np.abs(out[ch.channel_index("elevator", 3)]) > 0.0  # the others move
    b.unstick("elevator_3")
    x = run(b, 0.01, 300, command(elevator_3=held + math.radians(1.0)), ELEV)
    assert x[-1] == pytest.approx(held + math.radians(1.0), abs=1e-9)
    np.testing.assert_allclose(x[:50] - held, step_response(0.01 * np.arange(1, 51), math.radians(1.0)),
                               atol=1e-14)
    with pytest.raises(IndexError):
        b.stick(50)
