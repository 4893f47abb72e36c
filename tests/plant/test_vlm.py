"""Vortex-lattice method (sitl/models/vlm.py) against independent theory.

References used as the independent side:
- Tuck (1993), "Some accurate solutions of the lifting surface integral equation", J. Austral. Math. Soc.
  Ser. B 35: flat rectangular plate, C_La = 2 pi - pi/A (ln A + 2.5620) + 1.404/A^2 (ln A + 3.645).
- Helmbold (1942): C_La = 2 pi A / (2 + sqrt(A^2 + 4)) (elliptic loading; exact as A -> infinity).
- Prandtl lifting line solved by Glauert's Fourier method (coded below, independent of the VLM).
- Thin-airfoil theory: flap effectiveness and pitching moment, parabolic camber.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sitl.models import vlm

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import vlm_convergence as conv  # noqa: E402

V, RHO = 10.0, 1.0
Q = 0.5 * RHO * V * V


def tuck(A):
    return 2 * math.pi - math.pi / A * (math.log(A) + 2.5620) + 1.404 / A**2 * (math.log(A) + 3.645)


def helmbold(A):
    return 2 * math.pi * A / (2 + math.sqrt(A * A + 4))


def rect_wing(A, n_span=20, n_chord=2, **kw):
    """Rectangular wing of chord 1 and span A centred on the origin (LE on the y axis)."""
    return vlm.LiftingSurface((0.0, -A / 2, 0.0), (0.0, A / 2, 0.0), 1.0, 1.0, n_chord=n_chord, n_span=n_span,
                              spacing="cosine", **kw)


def elliptic_halves(A, n_span=20, n_chord=2):
    """Elliptic planform (straight quarter-chord line) of span A and area A as two halves."""
    c0 = 4.0 / math.pi
    return [vlm.LiftingSurface((0.0, 0.0, 0.0), (0.0, s * A / 2, 0.0), c0, 0.0, n_chord=n_chord, n_span=n_span,
                               spacing="sine_tip", chord_law="elliptic") for s in (-1.0, 1.0)]


def single(surfaces, **kw):
    return vlm.Lattice([(s, 0) for s in surfaces], np.zeros((1, 3)), **kw)


def body_velocity(alpha, beta=0.0):
    return V * np.array([[math.cos(alpha) * math.cos(beta), math.sin(beta), math.sin(alpha) * math.cos(beta)]])


def lift_drag(lat, alpha, delta=None, omega=(0.0, 0.0, 0.0)):
    v = body_velocity(alpha)
    r = vlm.evaluate(lat, v, np.array([omega], float), None, delta, RHO)
    F = r.force_body[0]
    lift = F[0] * math.sin(alpha) - F[2] * math.cos(alpha)
    drag = -F @ v[0] / V
    return lift, drag, r


def lift_slope(lat, S, da=1e-3):
    (lp, _, _), (lm, _, _) = lift_drag(lat, da), lift_drag(lat, -da)
    return (lp - lm) / (2 * da) / (Q * S)


# --------------------------------------------------------------------------- lift-curve slope
@pytest.mark.parametrize("A", [6.7, 66.8])
def test_lift_slope_rectangular_against_tuck(A):
    # Tuck's accurate lifting-surface solution; the VLM converges to it (cosine spacing, mid-angle
    # collocation): 0.05 % at A = 6.7 with 40 x 4 panels; 0.5 % leaves room for the discretisation.
    a = lift_slope(single([rect_wing(A, 40, 4)]), A)
    assert a == pytest.approx(tuck(A), rel=5e-3)


def test_lift_slope_against_helmbold():
    # Helmbold's formula assumes elliptic loading and tends to lifting-line theory for large A: for the
    # elliptic planform at A = 66.8 the VLM is within 1 % of it. For rectangular wings it is not a
    # rectangular-wing result (the tip loss grows like ln A / A): it lies 7.3 % above Tuck's
    # lifting-surface value at A = 6.7 and 2.2 % at A = 66.8, and the VLM follows Tuck (previous test),
    # so it is checked here only that the VLM's deficit against Helmbold is Tuck's, within 0.5 %.
    A = 66.8
    ell = elliptic_halves(A, 20, 2)
    assert lift_slope(single(ell), sum(s.area for s in ell)) == pytest.approx(helmbold(A), rel=0.01)
    for A, deficit in ((6.7, 0.068), (66.8, 0.0214)):
        assert 1 - tuck(A) / helmbold(A) == pytest.approx(deficit, abs=1e-3)
        a = lift_slope(single([rect_wing(A, 40, 4)]), A)
        assert 1 - a / helmbold(A) == pytest.approx(deficit, abs=5e-3)


# --------------------------------------------------------------------------- induced drag
@pytest.mark.parametrize("A", [6.7, 66.8])
def test_span_efficiency_elliptic(A):
    # An elliptic planform carries elliptic loading: e = C_L^2 / (pi A C_Di) = 1. The near-field
    # Kutta-Joukowski drag with the induced velocity at the bound vortices reproduces it within about
    # 1 % (straight-edged strips approximate the ellipse; one chordwise row keeps all trailing legs
    # starting on the straight quarter-chord line); 2 % tolerance.
    ell = elliptic_halves(A, 20, 1)
    S = sum(s.area for s in ell)
    lift, drag, _ = lift_drag(single(ell), math.radians(2.0))
    CL, CD = lift / (Q * S), drag / (Q * S)
    e = CL * CL / (math.pi * A * CD)
    assert e == pytest.approx(1.0, abs=0.02)


def test_strip_cl_uniform_on_elliptic_wing():
    # Elliptic loading on an elliptic planform means a constant section c_l equal to C_L: within 2 %
    # inboard of 95 % semi-span (the straight-edged tip strips cut off part of the ellipse).
    A = 66.8
    ell = elliptic_halves(A, 16, 1)
    lat = single(ell)
    lift, _, r = lift_drag(lat, math.radians(3.0))
    CL = lift / (Q * sum(s.area for s in ell))
    inner = np.abs(lat.strip_mid[:, 1]) < 0.95 * A / 2
    assert inner.sum() >= 20
    assert np.allclose(r.strip_cl[inner], CL, rtol=0.02)


# --------------------------------------------------------------------------- symmetry
def test_symmetric_formation_has_no_lateral_loads():
    # 3 aircraft with tails tip to tip, outer wings with 2.5 deg dihedral, at zero sideslip: side force,
    # rolling and yawing moment of the formation vanish; mirror-image aircraft carry mirrored loads.
    lat, ref = conv.formation(n=3, counts=conv.Counts(4, 2, 6, 2, 1, 2, 1))
    N = lat.n_owners
    alpha = math.radians(4.0)
    v = np.repeat(body_velocity(alpha), N, axis=0)
    r = vlm.evaluate(lat, v, np.zeros((N, 3)), None, None, RHO)
    F, M = r.force_body, r.moment_body + np.cross(lat.offsets, r.force_body)
    scale_f = np.abs(F[:, 2]).sum()
    scale_m = scale_f * ref["b"]
    assert abs(F[:, 1].sum()) < 1e-11 * scale_f
    assert abs(M[:, 0].sum()) < 1e-11 * scale_m and abs(M[:, 2].sum()) < 1e-11 * scale_m
    mirror = np.array([1.0, -1.0, 1.0])
    assert np.allclose(F[0], mirror * F[2], rtol=0, atol=1e-11 * scale_f)
    assert np.allclose(r.moment_body[0], -mirror * r.moment_body[2], rtol=0, atol=1e-11 * scale_m)
    assert abs(F[1, 1]) < 1e-11 * scale_f


def test_surface_orientation_does_not_matter():
    # One surface left tip -> right tip and two halves from the centre outwards (the left one is
    # re-ordered internally) are the same geometry: identical loads, incidence sense included.
    A = 20.0
    one = vlm.LiftingSurface((0, -A / 2, 0), (0, A / 2, 0), 1, 1, n_chord=2, n_span=8, incidence=0.05,
                             control_chord_fraction=0.3, control_channel=0)
    halves = [vlm.LiftingSurface((0, 0, 0), (0, s * A / 2, 0), 1, 1, n_chord=2, n_span=4, incidence=0.05,
                                 control_chord_fraction=0.3, control_channel=0) for s in (-1, 1)]
    la, lb = single([one]), single(halves)
    d = np.array([0.1])
    _, _, ra = lift_drag(la, 0.02, d, (0.1, 0.02, 0.01))
    _, _, rb = lift_drag(lb, 0.02, d, (0.1, 0.02, 0.01))
    assert np.allclose(ra.force_body, rb.force_body, rtol=1e-10)
    assert np.allclose(ra.moment_body, rb.moment_body, rtol=1e-10, atol=1e-10 * np.abs(ra.moment_body).max())


# --------------------------------------------------------------------------- roll damping
def lifting_line_roll_damping(A, n=80):
    """C_lp of a flat rectangular wing by Prandtl's lifting line (Glauert, a0 = 2 pi):
    sum_n A_n sin(n th) (n mu + sin th) = mu dalpha sin th, y = -(b/2) cos th, dalpha = p y / V."""
    b = 1.0
    c = b / A
    th = (np.arange(n) + 0.5) * math.pi / n
    k = np.arange(1, n + 1)
    mu = 2 * math.pi * c / (4 * b)
    phat = 1.0  # p b / (2 V); dalpha = phat * 2y/b = -phat cos th
    M = np.sin(np.outer(th, k)) * (k[None, :] * mu + np.sin(th)[:, None])
    An = np.linalg.solve(M, mu * (-phat * np.cos(th)) * np.sin(th))
    # Gamma = 2 b V sum A_n sin n th; rolling moment -int y rho V Gamma dy
    #   = rho V^2 b^3/2 int cos(th) sin(th) sum A_n sin(n th) dth = rho V^2 b^3/2 * A_2 pi/4
    L_roll = (b**3) / 2 * An[1] * math.pi / 4  # per rho V^2
    return L_roll / (0.5 * b * c * b)


def test_roll_damping_against_lifting_line():
    # Strip theory: C_lp = -a0/6 = -1.047 for a rectangular wing; the lifting line lowers it by the
    # induced angle. At A = 66.8 lifting line and lifting surface differ only in the tip regions (lift
    # slope 0.6 %, see Tuck), so 2 % on C_lp; and |C_lp| must stay below strip theory.
    A = 66.8
    lat = single([rect_wing(A, 40, 2)])
    phat = 0.01
    p = phat * 2 * V / A
    _, _, r = lift_drag(lat, 0.0, None, (p, 0.0, 0.0))
    clp = r.moment_body[0, 0] / (Q * A * A) / phat
    assert clp < 0
    assert clp == pytest.approx(lifting_line_roll_damping(A), rel=0.02)
    assert abs(clp) < 2 * math.pi / 6


# --------------------------------------------------------------------------- controls and camber
def test_flap_effectiveness_and_moment_against_thin_airfoil():
    # Full-span flap of 25 % chord on a high-AR wing: tau = (dC_L/d delta)/(dC_L/d alpha) against
    # thin-airfoil tau = 1 - (theta_f - sin theta_f)/pi; the lumped-vortex discretisation converges
    # slowly (log singularity at the hinge): 2.5 % low with 16 chordwise panels (4 on the flap), 5 %.
    # dC_m,c/4/d delta = -sin(theta_f)(1 - cos theta_f)/2 (the induced part acts at c/4): 3 %.
    E = 0.25
    lat = single([rect_wing(66.8, 12, 16, control_chord_fraction=E, control_channel=0, control_calibrated=False)])
    th = math.acos(2 * E - 1)
    tau = 1 - (th - math.sin(th)) / math.pi
    d = 1e-3
    (l0, _, r0), (ld, _, rd), (la, _, _) = (lift_drag(lat, 0.0, np.array([0.0])),
                                            lift_drag(lat, 0.0, np.array([d])), lift_drag(lat, d, np.array([0.0])))
    assert ld > l0  # trailing edge down raises the lift
    assert (ld - l0) / (la - l0) == pytest.approx(tau, rel=0.05)
    S = 66.8

    def m_qc(r):
        return (r.moment_body[0] + np.cross([0.25, 0.0, 0.0], r.force_body[0]))[1]

    dcm = (m_qc(rd) - m_qc(r0)) / (Q * S) / d
    assert dcm == pytest.approx(-0.5 * math.sin(th) * (1 - math.cos(th)), rel=0.03)


@pytest.mark.parametrize("n_chord", [2, 4])
def test_calibrated_coarse_flap(n_chord):
    # The 2-D calibration of coarse chordwise lattices carries over to the high-AR wing: dC_L/d delta
    # = tau_thin dC_L/d alpha within 1 % (the 3-D lattice value differs from the 2-D lumped one by 0.3 %).
    E = 0.25
    lat = single([rect_wing(66.8, 12, n_chord, control_chord_fraction=E, control_channel=0)])
    th = math.acos(2 * E - 1)
    d = 1e-3
    l0 = lift_drag(lat, 0.0, np.array([0.0]))[0]
    ratio = (lift_drag(lat, 0.0, np.array([d]))[0] - l0) / (lift_drag(lat, d, np.array([0.0]))[0] - l0)
    assert ratio == pytest.approx(1 - (th - math.sin(th)) / math.pi, rel=0.01)


def test_single_chordwise_panel_uses_flap_effectiveness():
    # With one chordwise panel the hinge is not resolved: the deflection tilts the panel by tau * delta,
    # so the flap works like tau * delta of angle of attack (thin-airfoil value).
    E = 0.25
    lat = single([rect_wing(66.8, 12, 1, control_chord_fraction=E, control_channel=0)])
    th = math.acos(2 * E - 1)
    d = 1e-3
    l0 = lift_drag(lat, 0.0, np.array([0.0]))[0]
    assert (lift_drag(lat, 0.0, np.array([d]))[0] - l0) / (lift_drag(lat, d, np.array([0.0]))[0] - l0) == \
        pytest.approx(1 - (th - math.sin(th)) / math.pi, rel=1e-3)


def test_vertical_tail_side_force_and_rudder_sign():
    # A vertical rectangular surface is a wing turned by 90 deg: its side-force slope per sideslip is
    # -C_La of the same planform (Tuck), and a positive rudder (trailing edge left) pushes it to the right.
    A = 6.7
    fin = vlm.LiftingSurface((0, 0, 0), (0, 0, -A), 1, 1, n_chord=4, n_span=40, spacing="cosine",
                             control_chord_fraction=0.25, control_channel=0)
    lat = single([fin])
    db = 1e-3
    f = [vlm.evaluate(lat, body_velocity(0.0, s * db), np.zeros((1, 3)), None, np.zeros(1), RHO).force_body[0]
         for s in (1, -1)]
    cyb = (f[0][1] - f[1][1]) / (2 * db) / (Q * A)
    assert cyb == pytest.approx(-tuck(A), rel=5e-3)
    fr = vlm.evaluate(lat, body_velocity(0.0), np.zeros((1, 3)), None, np.array([0.05]), RHO).force_body[0]
    assert fr[1] > 0


def test_camber_zero_lift_angle():
    # alpha_0 = -8 deg by tilted normals: C_L(0) = C_La sin(8 deg) ~ C_La * 8 deg (1 %). The parabolic
    # mean line with the same alpha_0 gives the same lift (1 %) and C_m,c/4 = pi alpha_0 / 2 (3 %).
    A = 66.8
    a0 = math.radians(-8.0)
    for camber, nc in (("flat", 1), ("parabolic", 16)):
        lat = single([rect_wing(A, 20, nc, zero_lift_angle=a0, camber=camber)])
        lift, _, r = lift_drag(lat, 0.0)
        assert lift / (Q * A) == pytest.approx(tuck(A) * math.radians(8.0), rel=0.01)
        if camber == "parabolic":
            cm = (r.moment_body[0] + np.cross([0.25, 0.0, 0.0], r.force_body[0]))[1] / (Q * A)
            assert cm == pytest.approx(math.pi * a0 / 2, rel=0.03)


def test_zero_lift_drag_and_stall_flags():
    # At the zero-lift angle the only force is the zero-lift drag cd0 q S along the free stream.
    a0 = math.radians(-3.0)
    s = rect_wing(20.0, 10, 1, zero_lift_angle=a0, cl_max=1.0)
    lat = single([s], s_ref=20.0, cd0=0.01)
    v = body_velocity(a0, 0.1)
    r = vlm.evaluate(lat, v, np.zeros((1, 3)), None, None, RHO)
    assert np.allclose(r.force_body[0], -0.01 * Q * 20.0 * v[0] / V, atol=1e-9)
    assert not r.near_stall.any()
    # strips flagged exactly where c_l > 0.9 cl_max
    _, _, r = lift_drag(lat, math.radians(6.0))
    assert r.near_stall.any() and not r.near_stall.all()
    assert np.array_equal(r.near_stall, r.strip_cl > 0.9)


# --------------------------------------------------------------------------- frozen vs full geometry
def same(a, b, tol):
    """Every field of two VLMResults equal within tol relative to the field's largest entry."""
    for x, y in zip(a, b):
        x, y = np.asarray(x, float), np.asarray(y, float)
        assert np.allclose(x, y, rtol=tol, atol=tol * max(np.abs(y).max(), 1e-300))


def random_inputs(lat, rng):
    N = lat.n_owners
    vb = np.array([30.0, 0.0, 2.0]) + rng.normal(0, 1.0, (N, 3))
    om = rng.normal(0, 0.05, (N, 3))
    wind = rng.normal(0, 0.5, (lat.n_panels, 3))
    delta = rng.normal(0, 0.05, lat.n_controls)
    return vb, om, wind, delta


def test_frozen_equals_full_reassembly_at_reference_geometry():
    lat, _ = conv.formation(n=3)
    rng = np.random.default_rng(1)
    args = random_inputs(lat, rng)
    same(vlm.evaluate(lat, *args, rho=0.3), vlm.solve_full(lat, *args, rho=0.3), 1e-10)
    err = vlm.frozen_geometry_error(lat, *args, rho=0.3)
    assert err["force"] < 1e-10 and err["moment"] < 1e-10


def test_full_reassembly_invariant_under_rigid_motion():
    # Turning and shifting the whole formation (wake included) changes nothing in body axes: checks the
    # frame transformations of solve_full independently of the frozen path.
    lat, _ = conv.formation(n=3)
    rng = np.random.default_rng(2)
    args = random_inputs(lat, rng)
    ang = rng.normal(0, 0.5, 3)
    Kx = np.array([[0, -ang[2], ang[1]], [ang[2], 0, -ang[0]], [-ang[1], ang[0], 0]])
    from scipy.linalg import expm
    R = expm(Kx)
    rots = np.repeat(R[None], lat.n_owners, axis=0)
    pos = lat.offsets @ R.T + np.array([100.0, -50.0, 7.0])
    a = vlm.evaluate(lat, *args, rho=0.3)
    b = vlm.solve_full(lat, *args, rho=0.3, rotations=rots, positions=pos, wake_dir=R @ lat.wake_dir)
    same(a, b, 1e-9)


def test_lu_path_equals_fast_path():
    lat, _ = conv.formation(n=3)
    slow, _ = conv.formation(n=3, precompute=False)
    args = random_inputs(lat, np.random.default_rng(3))
    same(vlm.evaluate(lat, *args, rho=0.3), vlm.evaluate(slow, *args, rho=0.3), 1e-10)


@pytest.mark.parametrize("n", [2, 3])
def test_mirror_split_product_equals_the_dense_product(n):
    # The symmetric formation takes the half-size split; an asymmetric lattice (a fin off the mirror
    # plane of a single wing) keeps K whole. Both against the dense K b for inputs of no symmetry.
    lat, _ = conv.formation(n=n)
    fin = vlm.LiftingSurface((0.2, 0.7, 0.0), (0.2, 0.7, -0.6), 0.3, 0.2, n_chord=2, n_span=3)
    odd = single([rect_wing(6.0, n_span=8), fin])
    rng = np.random.default_rng(4)
    for lattice, split in ((lat, True), (odd, False)):
        K = lattice.precompute()
        fm = lattice.fast_matrix
        assert (fm[0].size + fm[5].size < 0.6 * K.size) == split
        for _ in range(3):
            b = rng.normal(size=K.shape[1])
            ref = K @ b
            np.testing.assert_allclose(vlm._fast_matvec(fm, b, K.shape[0]), ref, rtol=0, atol=1e-13 * np.abs(ref).max())


# --------------------------------------------------------------------------- convergence and speed
def test_default_panel_count_converged():
    # Cheap version of tools/vlm_convergence.py: the default lattice against a 7x finer one, within 1 %.
    alpha, beta = math.radians(5.0), math.radians(2.0)
    lat, ref = conv.formation(counts=conv.DEFAULT)
    fine, _ = conv.formation(counts=conv.Counts(16, 2, 16, 4, 2, 4, 2), precompute=False)
    a = conv.coefficients(lat, ref, alpha, beta)
    b = conv.coefficients(fine, ref, alpha, beta)
    for k in ("CL", "CDi", "Cl", "Cm"):
        assert a[k] == pytest.approx(b[k], rel=0.01), k
