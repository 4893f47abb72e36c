"""The discrete inner-loop runner against closed-form responses of small laws."""

import numpy as np
import pytest

from autopilot.inner_loop import InnerLoop


def integrator(ki=2.0, dt=0.01, anti_windup="observer"):
    """u = ki/s e by forward Euler plus a proportional part: x+ = x + dt e, u = ki x + 0.5 e."""
    return InnerLoop([[1.0]], [[dt]], [[ki]], [[0.5]], ["e_y"], ["u"], [[1.0]], [[1.0]], dt, [-1.0], [1.0],
                     anti_windup=anti_windup)


def test_unsaturated_law_matches_the_difference_equation():
    k = integrator()
    e = 0.1
    u = [k.step({"y": e})[0] for _ in range(50)]
    expect = [2.0 * 0.01 * e * i + 0.5 * e for i in range(50)]
    np.testing.assert_allclose(u, expect, rtol=1e-12)


def test_normalisation_scales_errors_and_outputs():
    k = InnerLoop([[0.0]], [[0.0]], [[0.0]], [[1.0]], ["e_y"], ["u"], [[10.0]], [[2.0]], 0.01)
    assert k.step({"y": 4.0})[0] == pytest.approx(10.0 * 4.0 / 2.0)


def test_anti_windup_keeps_the_state_consistent_with_the_limit():
    """Hanus conditioning: saturated for a long time, the law recovers at once when the error reverses."""
    k = integrator(anti_windup="hanus")
    for _ in range(1000):
        u = k.step({"y": 1.0})[0]
    assert u == 1.0 and k.saturated[0]
    # conditioned: the realisable error e_r = e + D^+ (u_sat - u) = 2 - 4 x vanishes at x = 0.5, where the
    # state alone gives the limit (C x = 1)
    assert k.x[0] == pytest.approx(0.5, abs=1e-6)
    u_rev = k.step({"y": -1.0})[0]
    assert u_rev < 1.0  # leaves the limit immediately
    plain = InnerLoop([[1.0]], [[0.01]], [[2.0]], [[0.5]], ["e_y"], ["u"], [[1.0]], [[1.0]], 0.01)
    for _ in range(1000):
        plain.step({"y": 1.0})
    assert plain.step({"y": -1.0})[0] > 10.0  # without limits the state has wound up


def test_bumpless_engagement_continues_the_current_command():
    k = integrator()
    k.engage({"y": 0.2}, [0.7])
    assert k.step({"y": 0.2})[0] == pytest.approx(0.7)


def test_missing_or_non_finite_error_is_refused():
    k = integrator()
    with pytest.raises(KeyError):
        k.step({})
    with pytest.raises(ValueError, match="non-finite"):
        k.step({"y": float("nan")})


def test_observer_anti_windup_bounds_the_state_and_recovers_at_once():
    """Observer form x+ = A x + B e + L (u_sat - u): A - L C is stable, the state stays near the one that
    gives the limit while saturated, and the output leaves the limit as soon as the error reverses."""
    k = integrator()
    assert abs(1.0 - k.L[0, 0] * 2.0) < 1.0  # A - L C stable
    for _ in range(5000):
        u = k.step({"y": 1.0})[0]
    assert u == 1.0 and k.saturated[0]
    # steady while limited: u - u_sat = dt e / L, i.e. C x + D e stays within a few % of the limit
    assert 2.0 * k.x[0] + 0.5 == pytest.approx(1.0 + 0.01 / k.L[0, 0], rel=1e-6)
    assert k.step({"y": -1.0})[0] < 1.0
    plain = integrator(anti_windup="none")
    for _ in range(5000):
        plain.step({"y": 1.0})
    assert plain.x[0] == pytest.approx(50.0)  # without anti-windup the state winds up (dt e per step)


def test_observer_anti_windup_of_one_limited_channel_leaves_the_others_sane():
    """A law with a tiny D (like the H-infinity law, sigma_max(D) ~ 0.02): limiting one output must not
    throw the other outputs around (the Hanus correction D^+ (u_sat - u) is 1/sigma_min(D) large)."""
    A = np.diag([0.999, 0.998])
    B = 0.01 * np.eye(2)
    C = np.array([[1.0, 0.2], [0.1, 1.0]])
    D = 1e-3 * np.array([[1.0, 0.5], [0.5, 1.0]])
    runs = {}
    for aw in ("observer", "hanus"):
        k = InnerLoop(A, B, C, D, ["e_a", "e_b"], ["u1", "u2"], np.eye(2), np.eye(2), 0.01, [-0.1, -10.0],
                      [0.1, 10.0], anti_windup=aw)
        u2 = [k.step({"a": 1.0, "b": 0.0})[1] for _ in range(2000)]
        runs[aw] = np.abs(u2).max()
    assert runs["observer"] < 1.0  # the unlimited channel stays near its own small response
    assert runs["hanus"] > 5.0 * runs["observer"]


def test_unknown_anti_windup_is_refused():
    with pytest.raises(ValueError, match="anti_windup"):
        integrator(anti_windup="clamp")
