"""The SITL's compiled plant path against the reference flight model, and trim held in the SITL."""

import numpy as np

from sitl.models import vlm
import pytest

from sitl.models import multibody as mb
from sitl.models.aerodynamics import control_names
from autopilot.interface.airframe import load_airframe
from autopilot.interface.atmosphere import density_kg_m3
from sitl.executive.scenario import parse_scenario
from sitl.executive.simulator import Simulator, _stage


@pytest.fixture(scope="module")
def sim():
    return Simulator(load_airframe("demo3"), seed=0)


def test_compiled_stage_equals_the_flight_model(sim):
    """Random state, controls and per-panel wind: the SITL's kernel and FlightModel give the same udot."""
    rng = np.random.default_rng(4)
    f, model = sim.formation, sim.model
    for _ in range(5):
        q, u = sim.trim.q.copy(), sim.trim.u.copy()
        q[3:7] = mb.euler_to_quat(*rng.normal(0, 0.1, 3))
        q[7:] = rng.normal(0, 0.05, q.size - 7)
        u = u + rng.normal(0, 0.3, u.size)
        c = sim.trim.controls + rng.normal(0, 0.02, sim.trim.controls.size)
        wind_ned = rng.normal(0, 1.0, (sim.lattice.n_panels, 3))
        rho = float(density_kg_m3(150.0 - q[2]))
        qd, ud, F, T, cl, flag, wb, theta = _stage(*sim._mb_args, *sim._vlm_args, q, u, c, wind_ned, rho,
                                                   model.g_m_s2, vlm.NO_START)
        C = mb.body_attitudes(f, q)
        wind_body = np.einsum("nji,nj->ni", C[sim.lattice.owner], wind_ned)
        ref = model.accelerations(q, u, c, wind_body, rho_kg_m3=rho)
        np.testing.assert_allclose(ud, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
        # a warm start of the strip iteration (as the SITL's stages use) lands on the same answer
        warm = _stage(*sim._mb_args, *sim._vlm_args, q, u, c, wind_ned, rho, model.g_m_s2,
                      theta + rng.normal(0.0, 0.01, theta.size))[1]
        np.testing.assert_allclose(warm, ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())
        np.testing.assert_allclose(qd, mb.kinematics_rates(f, q, u), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("wind", ["", "[wind]\nnorth_m_s = -5.0\neast_m_s = 3.0\n"])
def test_trim_is_held_in_the_sitl_with_and_without_steady_wind(wind):
    """Trim commands, 2 s: the formation keeps its attitude, shape and airspeed (steady wind: relative
    to the air mass, so the start is in trim too)."""
    af = load_airframe("demo3")
    scn = parse_scenario(wind, "w.toml", af.n, control_names(af.n)) if wind else None
    s = Simulator(af, seed=0, scenario=scn)
    q0 = s.q.copy()
    for _ in range(200):
        s.step(s.trim.controls)
    assert np.abs(s.q[3:] - q0[3:]).max() < 1e-6
    np.testing.assert_allclose(s.truth.airspeed_m_s, af.design_point.airspeed_m_s, rtol=1e-6)
    assert abs(s.q[2] - q0[2]) < 1e-4  # level
