"""Trim and linearisation of the nonlinear formation model, checked against independent balances."""

import numpy as np
import pytest
import scipy.linalg

from autopilot.interface.airframe import load_airframe
from sitl.analysis.linearize import linearize, output_names, paper_states
from sitl.analysis.trim import trim
from sitl.models import multibody as mb
from sitl.plant import FlightModel


@pytest.fixture(scope="module", params=["demo3", "hale10"])
def setup(request):
    af = load_airframe(request.param)
    model = FlightModel(af)
    return af, model, trim(af, model)


def test_trim_balances_forces_and_joint_moments(setup):
    """At trim the summed loads on the whole formation vanish and no joint carries a free-axis moment."""
    af, model, t = setup
    assert t.weight_residual < 1e-8
    force, torque, res = model.loads(t.q, t.u, t.controls, rho_kg_m3=t.rho_kg_m3)
    C = mb.body_attitudes(model.formation, t.q)
    total = sum(C[k] @ force[k] for k in range(af.n))  # NED: aero + thrust + weight
    weight = af.mass.mass_kg * af.n * model.g_m_s2
    assert np.linalg.norm(total) < 1e-8 * weight
    # lift (aero force opposite to gravity) equals weight minus the thrust's vertical share
    aero_ned = sum(C[k] @ res.force_body[k] for k in range(af.n))
    thrust_ned = sum(C[k] @ np.array([t.thrust_n[k], 0.0, 0.0]) for k in range(af.n))
    assert -(aero_ned[2] + thrust_ned[2]) == pytest.approx(weight, rel=1e-8)
    udot = mb.generalized_accelerations(model.formation, t.q, t.u, force, torque)
    FJ, MJ = mb.joint_loads(model.formation, t.q, t.u, udot, force, torque)
    for k in range(af.n):
        if k == model.formation.root:
            continue
        th = t.q[8 + model.formation.slot[k]]
        free_axes = np.array([[np.cos(th), 0.0, np.sin(th)], [0.0, 1.0, 0.0]])
        assert np.all(np.abs(free_axes @ MJ[k]) < 1e-6 * weight * af.wing.span_m)
    # straight and level: mirror-symmetric controls
    n = af.n
    np.testing.assert_allclose(t.elevator_rad, t.elevator_rad[::-1], atol=1e-10)
    np.testing.assert_allclose(t.aileron_rad, -t.aileron_rad[::-1], atol=1e-10)


def test_linearisation_is_insensitive_to_the_step(setup):
    """The default step (1e-5) against one ten times smaller: within 1e-6 (seen 1.7e-7 hale10, 1.0e-7 demo3:
    the strip iteration's noise floor). Ten times larger: within 1e-4, the central difference's h^2 truncation
    error of the section polar's curvature (seen 3.7e-7 hale10, 1.05e-5 demo3, whose SD7037 trims where its
    lift curve bends; the linear lattice 7.6e-9)."""
    af, model, t = setup
    a = linearize(af, model, t, rel_step=1e-5).full
    for step, bound in ((1e-6, 1e-6), (1e-4, 1e-4)):
        b = linearize(af, model, t, rel_step=step).full
        for X, Y in ((a.A, b.A), (a.B, b.B), (a.C, b.C)):
            assert np.linalg.norm(X - Y) <= bound * np.linalg.norm(X), step


def test_signal_names_match_the_paper_layout(setup):
    af, model, t = setup
    lm = linearize(af, model, t)
    n = af.n
    assert lm.reduced.nstates == 4 * n + 4 and lm.full.nstates == 4 * n + 8
    assert list(lm.reduced.output_labels) == output_names(af)
    if af.name == "hale10":
        assert lm.reduced.nstates == 44 and lm.reduced.noutputs == 41
        assert lm.reduced.state_labels[:8] == ["q_5", "alpha_5", "V_5", "gamma_5", "r_5", "beta_5", "p_5", "Phi_5"]
        assert lm.reduced.noutputs == 21 + 9 + 8 + 3


@pytest.mark.slow
def test_linear_model_predicts_the_nonlinear_response():
    """A small initial perturbation: nonlinear RK4 against expm(A t) x0 over 2 s (demo3).

    The difference is second order in the perturbation, so relative to the response it is first order:
    halving the perturbation must halve it (checked: a factor between 1.6 and 2.5; a wrong linear model
    leaves a difference that does not shrink), and at 1e-4 rad / 1e-3 m/s it stays below 1e-3.
    """
    af = load_airframe("demo3")
    model = FlightModel(af)
    t = trim(af, model)
    lm = linearize(af, model, t)
    x_trim = model.euler_state_from_q_u(t.q, t.u)
    rng = np.random.default_rng(1)
    direction = rng.normal(size=x_trim.size)
    direction[0:3] = 0.0  # no position offset (density change would need the altitude state)
    direction[5] = 0.0
    dt, t_end = 0.002, 2.0

    def nonlinear(x0):
        x = x0.copy()
        for _ in range(int(t_end / dt)):
            k1 = model.euler_state_derivative(x, t.controls)
            k2 = model.euler_state_derivative(x + dt / 2 * k1, t.controls)
            k3 = model.euler_state_derivative(x + dt / 2 * k2, t.controls)
            k4 = model.euler_state_derivative(x + dt * k3, t.controls)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    x_nominal = nonlinear(x_trim)  # the trim flight itself moves north
    errors = []
    for eps in (1e-4, 5e-5):
        dx0 = eps * direction
        xp_lin = scipy.linalg.expm(lm.euler_A * t_end) @ dx0
        y_lin = paper_states(model, x_trim + xp_lin) - paper_states(model, x_trim)
        y_nl = paper_states(model, nonlinear(x_trim + dx0)) - paper_states(model, x_nominal)
        errors.append(np.linalg.norm(y_nl - y_lin) / np.linalg.norm(y_nl))
    assert errors[0] < 1e-3
    assert 1.6 < errors[0] / errors[1] < 2.5
