"""The one load assembly of sitl.plant: its Python and compiled forms, and the compiled stage of the
executive against FlightModel, on random states, controls and winds."""

import numpy as np
import pytest

from autopilot.interface import frames as fr
from autopilot.interface.airframe import load_airframe
from autopilot.interface.atmosphere import density_kg_m3
from autopilot.interface.channels import THRUST, CHANNELS_PER_AIRCRAFT
from sitl.executive.simulator import Simulator
from sitl.models import multibody as mb
from sitl.models import vlm
from sitl.plant import Plant, _applied_loads, _stage, applied_loads


@pytest.fixture(scope="module")
def sim():
    return Simulator(load_airframe("demo3"), seed=0)


def _random_state(sim, rng):
    q, u = sim.trim.q.copy(), sim.trim.u.copy()
    q[3:7] = fr.euler_to_quat(*rng.normal(0, 0.1, 3))
    q[7:] = rng.normal(0, 0.05, q.size - 7)
    return q, u + rng.normal(0, 0.3, u.size)


def test_compiled_load_assembly_equals_the_python_one(sim):
    """Random attitudes, aerodynamic forces and controls: _applied_loads (numba) == applied_loads (numpy),
    and both add the weight along NED down and the thrust along body x."""
    rng = np.random.default_rng(7)
    f = sim.formation
    for _ in range(5):
        q, _ = _random_state(sim, rng)
        aero = rng.normal(0.0, 100.0, (f.n, 3))
        c = rng.normal(0.0, 30.0, CHANNELS_PER_AIRCRAFT * f.n)
        C = mb.body_attitudes(f, q)
        compiled = _applied_loads(f.mass, C, sim.g_m_s2, c, aero)
        python = applied_loads(f, q, aero, c[THRUST::CHANNELS_PER_AIRCRAFT], sim.g_m_s2)
        np.testing.assert_allclose(compiled, python, rtol=1e-13, atol=1e-9)
        # independent truth: rotate the force to NED, take out the weight and the thrust
        ned = np.einsum("kij,kj->ki", C, python - aero)
        weight = np.zeros((f.n, 3))
        weight[:, 2] = f.mass * sim.g_m_s2
        thrust_ned = C[:, :, 0] * c[THRUST::CHANNELS_PER_AIRCRAFT, None]
        np.testing.assert_allclose(ned, weight + thrust_ned, rtol=1e-12, atol=1e-9)


def test_plant_adds_extra_loads_through_the_same_assembly(sim):
    """Plant.loads = applied_loads of the summed extra models and the engines' thrust; torques summed."""
    rng = np.random.default_rng(3)
    f = sim.formation
    extra_f, extra_m = rng.normal(0, 50.0, (2, f.n, 3)), rng.normal(0, 20.0, (2, f.n, 3))
    plant = Plant.from_airframe(sim.airframe, extra_loads=[lambda t, q, u, i=i: (extra_f[i], extra_m[i])
                                                           for i in range(2)])
    q, u = _random_state(sim, rng)
    thrust = rng.uniform(0.0, 100.0, f.n)
    force, torque = plant.loads(0.0, q, u, thrust)
    np.testing.assert_allclose(force, applied_loads(f, q, extra_f.sum(0), thrust, plant.g_m_s2), rtol=1e-13,
                               atol=1e-9)
    np.testing.assert_allclose(torque, extra_m.sum(0), rtol=1e-13)


def test_compiled_stage_equals_the_flight_model(sim):
    """Random state, controls and per-panel wind: the SITL's kernel and FlightModel give the same udot."""
    rng = np.random.default_rng(4)
    f, model = sim.formation, sim.model
    for _ in range(5):
        q, u = _random_state(sim, rng)
        c = sim.trim.controls + rng.normal(0, 0.02, sim.trim.controls.size)
        wind_ned = rng.normal(0, 1.0, (sim.lattice.n_panels, 3))
        rho = float(density_kg_m3(150.0 - q[2]))
        qd, ud, F, T, cl, flag, wb, theta = _stage(*sim._mb_args, *sim._vlm_args, q, u, c, wind_ned, rho,
                                                   model.g_m_s2, vlm.NO_START)
        C = mb.body_attitudes(f, q)
        wind_body = np.einsum("nji,nj->ni", C[sim.lattice.owner], wind_ned)
        ref = model.accelerations(q, u, c, wind_body, rho_kg_m3=rho)
        np.testing.assert_allclose(ud, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
        force, torque, _ = model.loads(q, u, c, wind_body, rho_kg_m3=rho)
        np.testing.assert_allclose(F, force, rtol=1e-10, atol=1e-9 * np.abs(force).max())
        np.testing.assert_allclose(T, torque, rtol=1e-10, atol=1e-9 * np.abs(torque).max())
        # a warm start of the strip iteration (as the SITL's stages use) lands on the same answer
        warm = _stage(*sim._mb_args, *sim._vlm_args, q, u, c, wind_ned, rho, model.g_m_s2,
                      theta + rng.normal(0.0, 0.01, theta.size))[1]
        np.testing.assert_allclose(warm, ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())
        np.testing.assert_allclose(qd, mb.kinematics_rates(f, q, u), rtol=1e-12, atol=1e-14)
