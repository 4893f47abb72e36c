"""The discrete inner-loop runner against closed-form responses of small laws."""

import numpy as np
import pytest

from autopilot.inner_loop import InnerLoop


def integrator(ki=2.0, dt=0.01):
    """u = ki/s e by forward Euler plus a proportional part: x+ = x + dt e, u = ki x + 0.5 e."""
    return InnerLoop([[1.0]], [[dt]], [[ki]], [[0.5]], ["e_y"], ["u"], [[1.0]], [[1.0]], dt, [-1.0], [1.0])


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
    """Saturated for a long time, the law recovers at once when the error reverses (no wind-up)."""
    k = integrator()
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
