"""Multibody plant against conservation laws, closed-form kinematics and a hand-built static case."""

import numpy as np
import pytest

from autopilot.interface import frames as fr

from sitl.models import multibody as mb


def random_formation(rng, n, dihedral=True):
    """A formation with random but physical masses, inertias (with products) and joint points."""
    mass = rng.uniform(50.0, 500.0, n)
    inertia = np.empty((n, 3, 3))
    for k in range(n):
        A = rng.normal(size=(3, 3))
        inertia[k] = A @ A.T * rng.uniform(50, 500) + np.diag(rng.uniform(100, 2000, 3))
    half = rng.uniform(5.0, 12.0, n)
    jl = np.column_stack([rng.uniform(-0.3, 0.1, n), -half, rng.uniform(-0.3, 0.3, n) * dihedral])
    jr = np.column_stack([rng.uniform(-0.3, 0.1, n), half, rng.uniform(-0.3, 0.3, n) * dihedral])
    return mb.Formation.from_arrays(mass, inertia, jl, jr)


def random_state(rng, f, v_scale=20.0, rate_scale=0.5, joint_scale=0.5):
    q = np.zeros(f.n_q)
    q[0:3] = rng.normal(0, 100, 3)
    qt = rng.normal(size=4)
    q[3:7] = qt / np.linalg.norm(qt)
    q[7:] = rng.uniform(-joint_scale, joint_scale, f.n_q - 7)
    u = np.concatenate([rng.normal(0, v_scale, 3), rng.normal(0, rate_scale, f.n_u - 3)])
    return q, u


def integrate(f, q, u, t_end, dt, g=0.0):
    z = np.zeros((f.n, 3))
    for _ in range(int(round(t_end / dt))):
        q, u = mb.rk4_step(f, q, u, z, z, dt, g_m_s2=g)
    return q, u


def centre_of_mass_velocity(f, q, u):
    P, _ = mb.momenta(f, q, u)
    return P / f.mass.sum()


def total_energy(f, q, u, g):
    """Kinetic plus potential energy (J); z is down, so the potential is -m g pD."""
    return mb.kinetic_energy(f, q, u) - g * float(f.mass @ mb.body_positions(f, q)[:, 2])


@pytest.mark.parametrize("n", [1, 2, 3, 10])
def test_free_motion_conserves_momenta_and_energy(n):
    """No gravity, no loads: linear and angular momentum (NED) and kinetic energy are invariants.

    The equations conserve them exactly; RK4 (100 Hz, 20 s, rates up to ~1 rad/s) does not, with a
    global error of order t (w dt)^4 w ~ 1e-8 relative, so 1e-7 bounds it and still catches any
    modelling error (a wrong inertia or lever-arm term changes the momenta at the 1e-3 level).
    """
    rng = np.random.default_rng(n)
    f = random_formation(rng, n)
    q, u = random_state(rng, f, rate_scale=0.1)
    P0, H0 = mb.momenta(f, q, u)
    E0 = mb.kinetic_energy(f, q, u)
    q1, u1 = integrate(f, q, u, 20.0, 0.01)
    P1, H1 = mb.momenta(f, q1, u1)
    E1 = mb.kinetic_energy(f, q1, u1)
    # the motion must be non-trivial (joints actually move) for the test to mean anything
    assert np.abs(q1[7:] - q[7:]).max() > 0.05 if n > 1 else True
    assert np.linalg.norm(P1 - P0) <= 1e-7 * np.linalg.norm(P0)
    assert np.linalg.norm(H1 - H0) <= 1e-7 * np.linalg.norm(H0)
    assert abs(E1 - E0) <= 1e-7 * E0


@pytest.mark.parametrize("n", [3, pytest.param(10, marks=pytest.mark.slow)])
def test_internal_energy_conserved_with_gravity(n):
    """Uniform gravity: the CG falls with g and the internal energy (total minus CG energy) is constant.

    Over 100 s at 100 Hz the only drift is RK4's truncation error (measured: 5e-9 relative for N = 3,
    3.5e-6 for N = 10 whose chain whips up to ~2 rad/s). The test bounds the drift by 1e-5 and checks
    that it is truncation error: halving the step must cut it by more than 10 (RK4: 16). A modelling
    error (a missing gyroscopic or lever-arm term) gives a drift of order one that does not shrink.
    """
    g = fr.G0_M_S2
    rng = np.random.default_rng(10 + n)
    f = random_formation(rng, n)
    q, u = random_state(rng, f, v_scale=5.0, rate_scale=0.1, joint_scale=0.3)
    m = f.mass.sum()

    def internal(q, u):
        vc = centre_of_mass_velocity(f, q, u)
        return mb.kinetic_energy(f, q, u) - 0.5 * m * vc @ vc

    Ei0, E0, vc0 = internal(q, u), total_energy(f, q, u, g), centre_of_mass_velocity(f, q, u)
    drift = {}
    for dt in (0.01, 0.005):
        q1, u1 = integrate(f, q, u, 100.0, dt, g=g)
        drift[dt] = abs(internal(q1, u1) - Ei0) / Ei0
    Ei1, E1, vc1 = internal(q1, u1), total_energy(f, q1, u1, g), centre_of_mass_velocity(f, q1, u1)
    assert drift[0.01] <= 1e-5
    assert drift[0.005] <= drift[0.01] / 10 or drift[0.01] < 1e-10
    assert abs(E1 - E0) <= 1e-5 * Ei0
    np.testing.assert_allclose(vc1 - vc0, [0.0, 0.0, g * 100.0], rtol=0, atol=1e-7 * g * 100.0)


def test_single_body_matches_euler_equations():
    """N = 1 with a body torque: udot equals the closed-form Newton-Euler equations in body axes."""
    rng = np.random.default_rng(5)
    f = random_formation(rng, 1)
    q, u = random_state(rng, f)
    F, T = rng.normal(0, 100, (1, 3)), rng.normal(0, 100, (1, 3))
    ud = mb.generalized_accelerations(f, q, u, F, T)
    v, w, I, m = u[0:3], u[3:6], f.inertia[0], f.mass[0]
    np.testing.assert_allclose(ud[0:3], F[0] / m - np.cross(w, v), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ud[3:6], np.linalg.solve(I, T[0] - np.cross(w, I @ w)), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 10])
def test_joint_points_and_velocities_coincide(n):
    """The shared wing-tip point computed from either neighbour is the same point with the same velocity."""
    rng = np.random.default_rng(20 + n)
    f = random_formation(rng, n)
    for _ in range(20):
        q, u = random_state(rng, f)
        C = mb.body_attitudes(f, q)
        for k in range(n - 1):
            p_left = mb.point_position(f, q, k, f.joint_right[k])
            p_right = mb.point_position(f, q, k + 1, f.joint_left[k + 1])
            np.testing.assert_allclose(p_left, p_right, atol=1e-10)
            v_left = C[k] @ mb.point_velocity(f, q, u, k, f.joint_right[k])
            v_right = C[k + 1] @ mb.point_velocity(f, q, u, k + 1, f.joint_left[k + 1])
            np.testing.assert_allclose(v_left, v_right, atol=1e-10)


def test_joint_rotation_convention():
    """Child attitude is parent @ Rx(phi) @ Ry(theta); relative yaw stays locked for pure phi, theta."""
    rng = np.random.default_rng(3)
    f = random_formation(rng, 3)
    q, _ = random_state(rng, f)
    q[3:7] = fr.euler_to_quat(0.0, 0.0, 0.7)
    q[7:] = 0.0
    phi, theta = 0.3, -0.2
    q[7 + f.slot[0]] = phi
    q[8 + f.slot[0]] = theta
    C = mb.body_attitudes(f, q)
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    Ry = np.array([[np.cos(theta), 0, np.sin(theta)], [0, 1, 0], [-np.sin(theta), 0, np.cos(theta)]])
    np.testing.assert_allclose(C[0], C[1] @ Rx @ Ry, atol=1e-14)
    eul = fr.euler_321(C[0])
    # a roll-then-pitch joint leaves the child's yaw close to the parent's for small angles
    assert abs(eul[2] - 0.7) < abs(phi * theta) + 1e-12


def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(4)
    for _ in range(100):
        e = np.array([rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)])
        C = fr.quat_to_dcm(fr.euler_to_quat(*e))
        np.testing.assert_allclose(fr.euler_321(C), e, atol=1e-12)
        np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-14)


def test_static_case_joint_loads_balance_applied_loads():
    """Loads chosen by hand so that the bent formation is in equilibrium; the joints carry them.

    Each outer aircraft gets an arbitrary force and a torque whose moment about its joint point has no
    component about the two free joint axes; the root gets what closes the balance of the whole. Then
    udot = 0 and each joint load equals minus the outer aircraft's load reduced to the joint point.
    """
    g = fr.G0_M_S2
    rng = np.random.default_rng(7)
    f = random_formation(rng, 3)
    q, _ = random_state(rng, f, joint_scale=0.4)
    u = np.zeros(f.n_u)
    C = mb.body_attitudes(f, q)
    W = mb.gravity_loads(f, q, g)
    F = np.zeros((3, 3))
    T = np.zeros((3, 3))
    expect_F = np.zeros((3, 3))
    expect_M = np.zeros((3, 3))
    net_F = np.zeros(3)
    net_M = np.zeros(3)  # about the root CG, NED axes
    pos = mb.body_positions(f, q)
    for k in (0, 2):
        th = q[8 + f.slot[k]]
        free = np.column_stack([[np.cos(th), 0.0, np.sin(th)], [0.0, 1.0, 0.0]])  # child axes
        carried = np.cross(free[:, 0], free[:, 1])
        carried /= np.linalg.norm(carried)
        Fk = rng.normal(0, 500, 3)
        MJ = rng.normal(0, 500) * carried  # moment about the joint point, only on the locked axis
        rj = f.r_cj[k]
        T[k] = MJ - np.cross(-rj, Fk)  # moment about the joint = (r_cg - r_j) x F + T
        F[k] = Fk - W[k]  # Fk is the total force; gravity is added back below
        expect_F[k] = -Fk
        expect_M[k] = -MJ
        net_F += C[k] @ (F[k] + W[k])
        net_M += np.cross(pos[k] - pos[1], C[k] @ (F[k] + W[k])) + C[k] @ T[k]
    F[1] = C[1].T @ (-net_F) - W[1]
    T[1] = C[1].T @ (-net_M)
    Ftot = F + W
    ud = mb.generalized_accelerations(f, q, u, Ftot, T)
    np.testing.assert_allclose(ud, 0.0, atol=1e-10)
    FJ, MJ = mb.joint_loads(f, q, u, ud, Ftot, T)
    np.testing.assert_allclose(FJ[[0, 2]], expect_F[[0, 2]], rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(MJ[[0, 2]], expect_M[[0, 2]], rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(FJ[1], 0.0, atol=1e-8)


def test_bad_formation_is_refused():
    with pytest.raises(ValueError, match="mass"):
        mb.Formation.from_arrays([-1.0], np.eye(3)[None], [[0, -1, 0]], [[0, 1, 0]])
    with pytest.raises(ValueError, match="positive definite"):
        mb.Formation.from_arrays([1.0], -np.eye(3)[None], [[0, -1, 0]], [[0, 1, 0]])


def test_body_accelerations_match_the_derivative_of_the_ned_velocity():
    """a_k (body axes) equals d/dt of C_k v_k (NED), by central differences along the motion."""
    rng = np.random.default_rng(8)
    f = random_formation(rng, 3)
    q, u = random_state(rng, f, rate_scale=0.3)
    F, T = rng.normal(0, 200, (3, 3)), rng.normal(0, 200, (3, 3))
    ud = mb.generalized_accelerations(f, q, u, F, T)
    a, alpha = mb.body_accelerations(f, q, u, ud)
    h = 1e-4

    def v_ned(sign):
        qs, us = mb.rk4_step(f, q, u, F, T, sign * h)
        C = mb.body_attitudes(f, qs)
        v, w = mb.body_velocities(f, qs, us)
        return np.einsum("kij,kj->ki", C, v), np.einsum("kij,kj->ki", C, w)

    (vp, wp), (vm, wm) = v_ned(1.0), v_ned(-1.0)
    C = mb.body_attitudes(f, q)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", C, a), (vp - vm) / (2 * h), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", C, alpha), (wp - wm) / (2 * h), rtol=1e-6, atol=1e-6)
