"""Trim held in the SITL executive, with and without steady wind."""

import copy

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


TURBULENT_GUST = """
[[event]]
t_s = 0.0
type = "turbulence_on"
level = 1.0

[[event]]
t_s = 0.3
type = "gust"
aircraft = [2]
amplitude_m_s = 4.0
length_m = 30.0
direction = "up"
"""


@pytest.mark.slow  # ~10 s: compiles the separate (uncached) reference path
def test_fused_step_equals_the_separate_rk4_and_truth_evaluation():
    """The compiled step with the truth at its end (_step_truth) against a reference put together from the
    separate pieces: the RK4 kernel, then the wind sampled by WindField in Python, the density, the stage,
    and the truth's joint loads, accelerations and air speeds from the public multibody functions. Dryden
    turbulence and a gust with perturbed commands over 60 steps: the two must agree to round-off."""
    from autopilot.interface.atmosphere import density_kg_m3
    from sitl.models import multibody as mb
    from sitl.plant import _rk4_plant, _stage

    af = load_airframe("demo3")
    scn = parse_scenario(TURBULENT_GUST, "tg.toml", af.n, channel_names(af.n))
    s = Simulator(af, seed=3, scenario=scn)
    f, lat = s.formation, s.lattice
    rng = np.random.default_rng(5)
    moved = 0.0
    for k in range(60):
        cmd = s.trim.controls + rng.normal(0.0, 0.03, s.trim.controls.size)
        q0, u0, theta0 = s.q.copy(), s.u.copy(), s._theta.copy()
        q1d, u1d, _ = s._stage1
        pos0, C0, vn0 = s._kin[0], s._kin[1], s._kin[4]
        bank = copy.deepcopy(s.actuators)
        s.sample_sensors()
        truth = s.step(cmd)
        # the reference, piece by piece from the same start and the same actuator outputs
        d1, d2 = bank.step(s.dt_s / 2, cmd), bank.step(s.dt_s / 2, cmd)
        t_mid, t_end = s.t_s - s.dt_s / 2, s.t_s
        pts_mid = mb.body_poses(f, q0)[0] + s.dt_s / 2 * vn0
        pts_mid = pts_mid[lat.owner] + np.einsum("nij,nj->ni", C0[lat.owner], lat.coll)
        w1 = s.wind.wind_ned(t_mid, pts_mid, lat.owner)
        rho = density_kg_m3(s._alt0 - q0[2])
        q, u = _rk4_plant(s._mb_args, s._vlm_args, q0, u0, q1d, u1d, d1, d2, w1, rho, s.g_m_s2, s.dt_s, theta0)
        pos, C = mb.body_poses(f, q)
        w0 = s.wind.wind_ned(t_end, pos[lat.owner] + np.einsum("nij,nj->ni", C[lat.owner], lat.coll), lat.owner)
        qd, ud, F, T, cl, flag, wb, theta = _stage(*s._mb_args, *s._vlm_args, q, u, d2, w0,
                                                   density_kg_m3(s._alt0 - q[2]), s.g_m_s2, theta0)
        FJ, MJ = mb.joint_loads(f, q, u, ud, F, T)
        a, _ = mb.body_accelerations(f, q, u, ud)
        v, w = mb.body_velocities(f, q, u)
        for got, ref in ((truth.q, q), (truth.u, u), (truth.udot, ud), (truth.force_body_n, F),
                         (truth.torque_body_n_m, T), (truth.joint_force_n, FJ), (truth.joint_moment_n_m, MJ),
                         (truth.strip_cl, cl), (s._theta, theta), (s._kin[0], pos), (s._kin[1], C),
                         (s._kin[5], a), (s._kin[6], a - s.g_m_s2 * C[:, 2, :]),
                         (s._kin[4], np.einsum("kij,kj->ki", C, v)), (s._kin[3], w)):
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * max(np.abs(ref).max(), 1.0))
        mean_wind = np.array([w0[lat.owner == i].mean(axis=0) for i in range(af.n)])
        np.testing.assert_allclose(truth.wind_ned_cg_m_s, mean_wind, rtol=1e-12, atol=1e-12)
        moved = max(moved, float(np.abs(w0).max()))
    assert moved > 0.5  # the wind was really sampled (turbulence and gust), not the steady path
