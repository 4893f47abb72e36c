"""N = 1 case of sitl.models.multibody against a JSBSim rigid body (tests/helpers/jsbsim_rigid_body.py), 30 s.

Both sides fly the same initial state (tumbling at up to 0.3 rad/s, so the gyroscopic terms matter)
under the same smooth body-axis force and moment history plus gravity, JSBSim at its 1/120 s frame
with Adams-Bashforth 4, sitl.models.multibody with rk4_step at the same step and the loads taken at mid-step.

Error budget (measured differences in brackets, all below 1/5 of the tolerance):
- JSBSim's planet (see flat_earth.xml): g grows by 2 dh / r = 2.7e-6 over the 4.2 km fall, worth
  ~4e-3 m of position and ~4e-4 m/s of velocity after 30 s [2e-3 m, 3.6e-4 m/s];
- integration truncation of both sides at dt = 1/120 s, second order through the load sampling:
  attitude [1.6e-4 deg, 4x smaller at dt/2], body rates [4.3e-7 rad/s];
- body-axis velocities also carry the attitude error times the speed (2.8e-6 rad x 260 m/s).
For scale: a 1e-4 error in Ixx gives 0.04 deg / 0.13 m/s, loads taken at the start of each step
instead of mid-step 0.12 deg / 0.25 m/s, a 1e-5 error in g 0.04 m / 2.4e-3 m/s.
"""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.interface import frames as fr

from sitl.models import multibody as mb

import jsbsim_rigid_body as jrb

DT_S = 1.0 / 120.0
DURATION_S = 30.0
EULER0_RAD = np.array([0.1, 0.05, 0.3])
VELOCITY0_M_S = np.array([10.0, 1.0, 0.5])
RATES0_RAD_S = np.array([0.05, -0.04, 0.2])

TOL_POSITION_PER_DISTANCE = 5e-6  # x path length (4.2 km): 2 cm
TOL_EULER_DEG = 2e-3
TOL_VELOCITY_M_S = 2e-3
TOL_RATES_RAD_S = 5e-6


def loads(t_s: float):
    """Applied body-axis force (N) at the CG and moment (N m) about it at time t (s)."""
    force = np.array([200.0 + 150.0 * np.sin(0.4 * t_s), 80.0 * np.cos(0.3 * t_s),
                      -300.0 + 250.0 * np.sin(0.25 * t_s)])
    moment = np.array([300.0 * np.sin(0.5 * t_s), 100.0 * np.cos(0.7 * t_s), 200.0 * np.sin(0.3 * t_s)])
    return force, moment


def formation_of(body: jrb.RigidBody) -> mb.Formation:
    return mb.Formation.from_arrays(np.array([body.mass_kg]), body.inertia_kg_m2[None],
                                    np.zeros((1, 3)), np.zeros((1, 3)))


@pytest.mark.parametrize("body", [jrb.RIGID, jrb.RIGID_IXZ], ids=lambda b: b.model)
def test_jsbsim_mass_properties_match_the_specification(body):
    fdm = jrb.open_fdm(body, DT_S)
    assert fdm.run_ic()
    mass, inertia = jrb.mass_properties(fdm)
    assert mass == pytest.approx(body.mass_kg, rel=1e-7)
    np.testing.assert_allclose(inertia, body.inertia_kg_m2, rtol=0, atol=1e-7 * body.inertia_kg_m2.max())


@pytest.mark.parametrize("body", [jrb.RIGID, jrb.RIGID_IXZ], ids=lambda b: b.model)
def test_jsbsim_accelerations_from_rest(body):
    """From rest: JSBSim's accelerations equal F/m + g and J^-1 M of the specified tensor (this pins
    the sign of the XML ixz and the planet's gravity, independently of sitl.models.multibody)."""
    force = np.array([120.0, -80.0, 50.0])
    moment = np.array([900.0, -300.0, 400.0])
    fdm = jrb.open_fdm(body, DT_S)
    jrb.set_initial_state(fdm, np.zeros(3), np.zeros(3), np.zeros(3))
    jrb.set_loads(fdm, force, moment)
    assert fdm.run_ic()
    linear = np.array([fdm[f"accelerations/{a}dot-ft_sec2"] for a in "uvw"]) * jrb.FT_M
    angular = np.array([fdm[f"accelerations/{a}dot-rad_sec2"] for a in "pqr"])
    np.testing.assert_allclose(linear, force / body.mass_kg + [0.0, 0.0, jrb.G0_M_S2], rtol=1e-7)
    np.testing.assert_allclose(angular, np.linalg.solve(body.inertia_kg_m2, moment), rtol=1e-7)


def _multibody_trajectory(body: jrb.RigidBody, n_steps: int):
    """Positions (m), Euler angles (rad), body velocities (m/s) and rates (rad/s) from sitl.models.multibody."""
    formation = formation_of(body)
    q, u = formation.reference_state(euler_rad=EULER0_RAD, velocity_body_m_s=VELOCITY0_M_S)
    u[3:6] = RATES0_RAD_S
    qs, us = [q], [u]
    for k in range(n_steps):
        force, moment = loads((k + 0.5) * DT_S)
        q, u = mb.rk4_step(formation, q, u, force[None], moment[None], DT_S, fr.G0_M_S2)
        qs.append(q)
        us.append(u)
    qs, us = np.array(qs), np.array(us)
    euler = np.array([fr.euler_321(mb.body_attitudes(formation, qk)[0]) for qk in qs])
    return qs[:, 0:3], euler, us[:, 0:3], us[:, 3:6]


@pytest.mark.slow
@pytest.mark.parametrize("body", [jrb.RIGID, jrb.RIGID_IXZ], ids=lambda b: b.model)
def test_trajectory_matches_jsbsim(body):
    ref = jrb.simulate(body, EULER0_RAD, VELOCITY0_M_S, RATES0_RAD_S, loads, DURATION_S, DT_S)
    assert ref.t_s[-1] == pytest.approx(DURATION_S)
    position, euler, velocity, rates = _multibody_trajectory(body, len(ref.t_s) - 1)

    path_m = np.sum(np.linalg.norm(np.diff(ref.position_ned_m, axis=0), axis=1))
    assert np.abs(ref.euler_rad[:, 1]).max() < np.radians(60.0)  # Euler angles well defined
    d_euler = (euler - ref.euler_rad + np.pi) % (2.0 * np.pi) - np.pi
    assert np.degrees(np.abs(d_euler)).max() < TOL_EULER_DEG
    assert np.abs(rates - ref.rates_body_rad_s).max() < TOL_RATES_RAD_S
    assert np.abs(velocity - ref.velocity_body_m_s).max() < TOL_VELOCITY_M_S
    assert np.linalg.norm(position - ref.position_ned_m, axis=1).max() < TOL_POSITION_PER_DISTANCE * path_m
