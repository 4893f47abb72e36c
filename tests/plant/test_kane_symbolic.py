"""sitl.models.multibody against an independent sympy KanesMethod reference (tests/helpers/kane_reference.py).

Error measure everywhere: ||x_num - x_ref|| / max(||x_ref||, floor), floor = 1 in SI units
(m/s^2 & rad/s^2 for udot, N for forces, N m for moments).
"""
from __future__ import annotations

import numpy as np
import pytest

from kane_reference import parent_of, reference_model, root_index

pytestmark = pytest.mark.slow  # symbolic Kane references (sympy)

G = 9.80665
N_CASES = 100
TOL_UDOT = 1e-9
TOL_JOINT = 1e-8
FLOOR = 1.0


def rel_err(x, ref, floor=FLOOR):
    return float(np.linalg.norm(np.asarray(x) - np.asarray(ref)) / max(np.linalg.norm(ref), floor))


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def quat_dcm(qt):
    """Body -> NED DCM of a scalar-first unit quaternion (v_ned = q (x) v (x) q*)."""
    w, x, y, z = qt
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def random_rotation(rng):
    qt = rng.normal(size=4)
    return quat_dcm(qt / np.linalg.norm(qt))


def random_case(rng, n):
    """Random physically valid formation, state and loads."""
    mass = rng.uniform(1.0, 500.0, n)
    inertia = np.empty((n, 3, 3))
    for k in range(n):
        s = mass[k] * rng.uniform(0.05, 3.0, 3) ** 2      # principal second moments
        R = random_rotation(rng)                            # -> products of inertia
        inertia[k] = R @ np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]]) @ R.T
    jl = np.column_stack([rng.uniform(-0.5, 0.5, n), -rng.uniform(1.0, 8.0, n), rng.uniform(-0.3, 0.3, n)])
    jr = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(1.0, 8.0, n), rng.uniform(-0.3, 0.3, n)])
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = np.concatenate([rng.normal(0, 100, 3), quat, rng.uniform(-0.6, 0.6, 2 * (n - 1))])
    u = np.concatenate([
        [rng.uniform(5.0, 30.0)], np.clip(rng.normal(0, 3, 2), -30, 30),
        np.clip(rng.normal(0, 0.5, 3 + 2 * (n - 1)), -1.0, 1.0),
    ])
    force = rng.normal(size=(n, 3)) * mass[:, None] * 5.0
    torque = rng.normal(size=(n, 3)) * np.trace(inertia, axis1=1, axis2=2)[:, None]
    return dict(mass=mass, inertia=inertia, jl=jl, jr=jr, q=q, u=u, force=force, torque=torque)


@pytest.fixture(scope="module", params=[2, 3], ids=["N2", "N3"])
def setup(request):
    n = request.param
    rng = np.random.default_rng(1234 + n)
    return n, reference_model(n), [random_case(rng, n) for _ in range(N_CASES)]


def ref_udot(ref, c, g=0.0):
    return ref.accelerations(c["q"], c["u"], c["mass"], c["inertia"], c["jl"], c["jr"],
                             c["force"], c["torque"], g)


def ref_joint(ref, c, udot, g=0.0):
    return ref.joint_loads(c["q"], c["u"], udot, c["mass"], c["inertia"], c["jl"], c["jr"],
                           c["force"], c["torque"], g)


def free_axis_components(moment_child, theta):
    """Joint moment about the child's y axis and about the parent's x axis (in child axes)."""
    return moment_child[1], moment_child[0] * np.cos(theta) + moment_child[2] * np.sin(theta)


def joint_angles(q, n):
    nonroot = [k for k in range(n) if k != root_index(n)]
    return {k: (q[7 + 2 * i], q[8 + 2 * i]) for i, k in enumerate(nonroot)}


# ----------------------------------------------------------------------------------------------
# Self-checks of the reference (do not involve sitl.models.multibody)
# ----------------------------------------------------------------------------------------------

def test_reference_builds_fast(setup):
    n, ref, _ = setup
    assert ref.build_seconds < 30.0


def test_reference_frames_follow_conventions(setup):
    """Root DCM = Hamilton quaternion DCM; child DCM = C_parent Rx(phi) Ry(theta)."""
    n, ref, cases = setup
    for c in cases[:10]:
        C, r, _, _ = ref.body_kinematics(c["q"], c["u"], np.zeros_like(c["u"]), c["mass"],
                                         c["inertia"], c["jl"], c["jr"])
        Cr = quat_dcm(c["q"][3:7])
        np.testing.assert_allclose(ref.dcm_root(c["q"][3:7]), Cr, atol=1e-13)
        np.testing.assert_allclose(C[root_index(n)], Cr, atol=1e-13)
        for k, (phi, th) in joint_angles(c["q"], n).items():
            p = parent_of(k, n)
            np.testing.assert_allclose(C[k], C[p] @ rx(phi) @ ry(th), atol=1e-13)
            # joint points coincide
            jp_par, jp_ch = (c["jl"][p], c["jr"][k]) if k < p else (c["jr"][p], c["jl"][k])
            np.testing.assert_allclose(r[p] + C[p] @ jp_par, r[k] + C[k] @ jp_ch, atol=1e-12)


def test_reference_newton_euler_consistency(setup):
    """Reference udot satisfies whole-system Newton-Euler and leaves the free joint axes unloaded."""
    n, ref, cases = setup
    for c in cases:
        for g in (0.0, G):
            ud = ref_udot(ref, c, g)
            C, r, a, hdot = ref.body_kinematics(c["q"], c["u"], ud, c["mass"], c["inertia"],
                                                c["jl"], c["jr"])
            dF = c["mass"][:, None] * (a - np.array([0, 0, g])) - np.einsum("kij,kj->ki", C, c["force"])
            dM = np.einsum("kij,kj->ki", C, hdot - c["torque"]) + np.cross(r, dF)
            scale_F = np.abs(dF).sum() + np.linalg.norm(c["mass"] * g)
            assert np.linalg.norm(dF.sum(0)) <= 1e-9 * max(scale_F, 1.0)
            assert np.linalg.norm(dM.sum(0)) <= 1e-9 * max(np.abs(dM).sum(), 1.0)
            F, M = ref_joint(ref, c, ud, g)
            for k, (phi, th) in joint_angles(c["q"], n).items():
                m1, m2 = free_axis_components(M[k], th)
                assert abs(m1) <= 1e-9 * max(np.linalg.norm(M[k]), FLOOR)
                assert abs(m2) <= 1e-9 * max(np.linalg.norm(M[k]), FLOOR)


# ----------------------------------------------------------------------------------------------
# sitl.models.multibody against the reference
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def mb():
    return pytest.importorskip("sitl.models.multibody")


def formation(mb, c):
    return mb.Formation.from_arrays(c["mass"], c["inertia"], c["jl"], c["jr"])


def test_generalized_accelerations_match_reference(setup, mb):
    n, ref, cases = setup
    errs = []
    for i, c in enumerate(cases):
        ud = mb.generalized_accelerations(formation(mb, c), c["q"], c["u"], c["force"], c["torque"])
        errs.append(rel_err(ud, ref_udot(ref, c)))
    worst = int(np.argmax(errs))
    assert errs[worst] < TOL_UDOT, f"N={n} case {worst}: rel err {errs[worst]:.3e}"


def test_gravity_loads_match_reference(setup, mb):
    """gravity_loads = m g C_k^T e_z with the reference DCMs."""
    n, ref, cases = setup
    for c in cases[:20]:
        C, _, _, _ = ref.body_kinematics(c["q"], c["u"], np.zeros_like(c["u"]), c["mass"],
                                         c["inertia"], c["jl"], c["jr"])
        expect = c["mass"][:, None] * G * C[:, 2, :]  # C^T e_z = third row of C
        got = mb.gravity_loads(formation(mb, c), c["q"])
        assert rel_err(got, expect) < 1e-12


def test_generalized_accelerations_with_gravity(setup, mb):
    n, ref, cases = setup
    errs = []
    for c in cases:
        fm = formation(mb, c)
        fg = c["force"] + mb.gravity_loads(fm, c["q"], g_m_s2=G)
        ud = mb.generalized_accelerations(fm, c["q"], c["u"], fg, c["torque"])
        errs.append(rel_err(ud, ref_udot(ref, c, G)))
    worst = int(np.argmax(errs))
    assert errs[worst] < TOL_UDOT, f"N={n} case {worst}: rel err {errs[worst]:.3e}"


@pytest.mark.parametrize("g", [0.0, G], ids=["nograv", "grav"])
def test_joint_loads_match_reference(setup, mb, g):
    n, ref, cases = setup
    if not hasattr(mb, "joint_loads"):
        pytest.skip("sitl.models.multibody.joint_loads not implemented")
    r = root_index(n)
    for i, c in enumerate(cases):
        fm = formation(mb, c)
        fb = c["force"] + (mb.gravity_loads(fm, c["q"], g_m_s2=g) if g else 0.0)
        ud = ref_udot(ref, c, g)
        F_ref, M_ref = ref_joint(ref, c, ud, g)
        F, M = mb.joint_loads(fm, c["q"], c["u"], ud, fb, c["torque"])
        F, M = np.asarray(F), np.asarray(M)
        assert F.shape == (n, 3) and M.shape == (n, 3)
        # root row: zero up to round-off (a residual of the whole-system balance is acceptable)
        assert np.linalg.norm(F[r]) <= TOL_JOINT * max(np.abs(F_ref).max(), FLOOR), "root force row"
        assert np.linalg.norm(M[r]) <= TOL_JOINT * max(np.abs(M_ref).max(), FLOOR), "root moment row"
        for k, (phi, th) in joint_angles(c["q"], n).items():
            ef, em = rel_err(F[k], F_ref[k]), rel_err(M[k], M_ref[k])
            assert ef < TOL_JOINT, f"N={n} case {i} body {k}: force rel err {ef:.3e}"
            assert em < TOL_JOINT, f"N={n} case {i} body {k}: moment rel err {em:.3e}"
            scale = max(np.linalg.norm(M_ref[k]), FLOOR)
            for comp in free_axis_components(M[k], th):
                assert abs(comp) <= TOL_JOINT * scale, f"N={n} case {i} body {k}: free-axis moment"


def test_mass_matrix_matches_reference(setup, mb):
    n, ref, cases = setup
    if not hasattr(mb, "mass_matrix"):
        pytest.skip("sitl.models.multibody.mass_matrix not implemented")
    for i, c in enumerate(cases[:20]):
        M_ref, _ = ref.mass_forcing(c["q"], c["u"], c["mass"], c["inertia"], c["jl"], c["jr"],
                                    c["force"], c["torque"])
        e = rel_err(mb.mass_matrix(formation(mb, c), c["q"]), M_ref)
        assert e < TOL_UDOT, f"N={n} case {i}: mass matrix rel err {e:.3e}"


def test_kinematics_match_reference(setup, mb):
    """qdot, body DCMs, CG positions and body velocities/rates against the symbolic tree."""
    n, ref, cases = setup
    for i, c in enumerate(cases[:20]):
        fm = formation(mb, c)
        if hasattr(mb, "kinematics_rates"):
            e = rel_err(mb.kinematics_rates(fm, c["q"], c["u"]), ref.qdot(c["q"], c["u"]))
            assert e < 1e-12, f"N={n} case {i}: qdot rel err {e:.3e}"
        C, r, _, _ = ref.body_kinematics(c["q"], c["u"], np.zeros_like(c["u"]), c["mass"],
                                         c["inertia"], c["jl"], c["jr"])
        if hasattr(mb, "body_attitudes"):
            assert rel_err(mb.body_attitudes(fm, c["q"]), C) < 1e-12, f"N={n} case {i}: DCMs"
        if hasattr(mb, "body_positions"):
            e = rel_err(mb.body_positions(fm, c["q"]), r + c["q"][0:3])
            assert e < 1e-12, f"N={n} case {i}: CG positions rel err {e:.3e}"
        if hasattr(mb, "body_velocities"):
            v_ref, w_ref = ref.body_velocities(c["q"], c["u"], c["mass"], c["inertia"], c["jl"], c["jr"])
            v, w = mb.body_velocities(fm, c["q"], c["u"])
            assert rel_err(v, v_ref) < 1e-12, f"N={n} case {i}: CG velocities"
            assert rel_err(w, w_ref) < 1e-12, f"N={n} case {i}: angular velocities"
