"""Disk margins (sitl.design.margins) against closed-form cases."""

import math

import control as ct
import numpy as np
import pytest

from sitl.design import margins as mg


def test_integrator_loop_has_disk_margin_two():
    # L = k/s: S - I/2 = (s - k) / (2 (s + k)), |.| = 1/2 at every frequency -> alpha = 2 (GM [0, inf], PM 90)
    d = mg.disk_margins(ct.ss(ct.tf([3.0], [1.0, 0.0])))
    assert d.alpha == pytest.approx(2.0, rel=1e-6)
    assert d.gain_margin[0] == pytest.approx(0.0, abs=1e-6) and math.isinf(d.gain_margin[1])
    assert d.phase_margin_deg == pytest.approx(90.0, rel=1e-6)


def test_first_order_loop_closed_form():
    # L = k/(s + 1), k = 4: |(1 - L)/(2 (1 + L))| = |s - 3| / (2 |s + 5|): sup at w -> inf is 1/2 ... and
    # at DC 3/10; so alpha = 2 on a continuous grid; with L = k constant < 1: alpha = 2 (1 + k) / (1 - k)
    d = mg.disk_margins(ct.ss([], [], [], [[0.5]]), omega=np.logspace(-2, 2, 50))
    assert d.alpha == pytest.approx(2.0 * 1.5 / 0.5, rel=1e-9)
    # second order L = 1/(s (s + 1)): alpha = 1 / sup |1/(1 + L) - 1/2|, computed directly
    L = ct.tf([1.0], [1.0, 1.0, 0.0])
    w = np.logspace(-3, 3, 20001)
    l = np.array([complex(L(1j * x)) for x in w])
    alpha = 1.0 / np.max(np.abs(1.0 / (1.0 + l) - 0.5))
    d = mg.disk_margins(ct.ss(L))
    assert d.alpha == pytest.approx(alpha, rel=1e-3)
    assert d.gain_margin[1] == pytest.approx((1 + alpha / 2) / (1 - alpha / 2), rel=1e-2)


def test_diagonal_mimo_equals_worst_siso():
    L1, L2 = ct.tf([1.0], [1.0, 1.0, 0.0]), ct.tf([5.0], [1.0, 2.0, 0.0])
    L = ct.ss(ct.tf([[L1.num[0][0], [0.0]], [[0.0], L2.num[0][0]]], [[L1.den[0][0], [1.0]], [[1.0], L2.den[0][0]]]))
    d = mg.disk_margins(L)
    a1, a2 = mg.disk_margins(ct.ss(L1)).alpha, mg.disk_margins(ct.ss(L2)).alpha
    assert d.alpha == pytest.approx(min(a1, a2), rel=1e-3)
    assert d.unstructured_alpha == pytest.approx(min(a1, a2), rel=1e-3)
    assert sorted(d.loop_at_a_time.values()) == pytest.approx(sorted([a1, a2]), rel=1e-3)


def _satellite(a: float = 10.0) -> ct.StateSpace:
    """Doyle's spinning satellite, K = I (Skogestad & Postlethwaite, Example 3.12)."""
    den = [1.0, 0.0, a * a]
    return ct.ss(ct.tf([[[1.0, -a * a], [a, a]], [[-a, -a], [1.0, -a * a]]], [[den, den], [den, den]]))


def test_spinning_satellite_multiloop_margin_is_tiny():
    d = mg.disk_margins(_satellite())
    # loop at a time: alpha = 2 on each channel (GM infinite, PM 90 deg)
    assert all(v == pytest.approx(2.0, rel=1e-3) for v in d.loop_at_a_time.values())
    # simultaneous (MATLAB diskmargin: 0.0997, GM [0.905, 1.105], PM +-5.70 deg)
    assert d.alpha == pytest.approx(0.09975, rel=2e-3)
    assert d.alpha_lower_bound_mu == pytest.approx(d.alpha, rel=1e-3)  # mu bounds meet (two channels)
    assert d.gain_margin == pytest.approx((0.905, 1.105), abs=1e-3)
    assert d.phase_margin_deg == pytest.approx(5.71, abs=0.01)
    assert d.nominally_stable


def test_discrete_loop_and_unstable_loop():
    # sampled satellite: close to the continuous value
    d = mg.disk_margins(ct.sample_system(_satellite(), 0.01, "zoh"))
    assert d.alpha == pytest.approx(0.0994, abs=1e-3)
    # unstable closed loop (L = -2/(s + 1): 1 + L has a zero at s = 1) -> alpha 0
    assert mg.disk_margins(ct.ss(ct.tf([-2.0], [1.0, 1.0]))).alpha == 0.0


def test_mu_bounds_bracket_on_random_matrices():
    rng = np.random.default_rng(0)
    for _ in range(5):
        M = rng.normal(size=(6, 6)) + 1j * rng.normal(size=(6, 6))
        ub = mg.mu_upper(M)[0]
        lb = mg.mu_lower(M, *mg.mu_upper(M)[2:], mg.mu_upper(M)[1])[0]
        assert lb <= ub * (1 + 1e-9)
        assert ub <= np.linalg.svd(M, compute_uv=False)[0] * (1 + 1e-9)
        assert lb >= max(abs(np.diag(M))) * (1 - 1e-12)


def test_actuated_plant_and_sampled_loop():
    G = ct.ss([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], inputs=["thrust", "w"], outputs=["y"])
    Ga = mg.actuated_plant(G, ["thrust"])
    assert Ga.nstates == 2 and Ga.input_labels == ["thrust", "w"]
    assert abs(complex(Ga(0.0)[0, 0]) - 1.0) < 1e-12
    K = ct.ss([], [], [], [[1.0]], 0.01, inputs=["e_y"], outputs=["thrust"])
    lm = mg.loop_margins(G, K, ["thrust"], ["y"])
    # SISO: input and output margins coincide
    assert lm.input.alpha == pytest.approx(lm.output.alpha, rel=1e-6)
    assert set(lm.summary()) >= {"disk_margin_input", "disk_margin_output", "disk_margin_input_direction"}


def test_disk_margin_channel_is_w_times_input_sensitivity_minus_half():
    """synthesis.with_disk_margin_channel: from dm the closed loop is w (S_i - I/2), and gamma bounds
    the unstructured input disk margin from below (alpha >= w / gamma)."""
    from sitl.design import synthesis as sy
    from sitl.design import weights as wt
    from sitl.design.robustness import FrequencyResponse

    G = ct.ss([[-1.0, 0.0], [1.0, -0.5]], [[1.0, 0.3], [0.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]], np.zeros((2, 2)),
              inputs=["u1", "w"], outputs=["y1", "y2"])
    c, w = 4.0, 2.0
    unit = wt.diagonal([ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[c]], inputs=["dm_u1"],
                              outputs=["u1"])])
    Gd = sy.with_input_disturbance(G, ["u1"], unit, prefix="dm_")
    W_S = wt.sensitivity_weights(["y1", "y2"], params={"y1": (1.0, 2.0, 100.0), "y2": (1.0, 2.0, 100.0)},
                                 a_reading="as_printed")
    W_u = wt.control_weights(["u1"])
    W_A = wt.diagonal([ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1e-3]], inputs=["u1"],
                             outputs=["zA_u1"])])
    gp = sy.generalized_plant(Gd, W_S, W_u, W_A, ["u1"], ["w", "dm_u1"], ["y1"], ["u1"])
    gp = sy.with_disk_margin_channel(gp, w, prefix="dm_", input_scale=c)
    gamma, syn = sy.gamma_bisection(gp, gamma_hi=100.0, rtol=0.01)
    cl = syn.closed_loop
    om = np.logspace(-2, 2, 30)
    h = FrequencyResponse(cl)(om)[:, list(cl.output_labels).index("zdm_u1"), list(cl.input_labels).index("dm_u1")]
    g = FrequencyResponse(ct.ss(G.A, G.B[:, :1], G.C, G.D[:, :1]))(om)
    k = FrequencyResponse(syn.K)(om)
    s_i = 1.0 / (1.0 + (k @ g)[:, 0, 0])
    assert np.allclose(h, w * (s_i - 0.5), rtol=1e-6, atol=1e-9)
    assert gamma >= 0.5 * w  # D11 = w/2: the channel alone needs gamma >= w/2
    L = ct.series(ct.ss(G.A, G.B[:, :1], G.C, G.D[:, :1]), syn.K)
    assert mg.disk_margins(L).unstructured_alpha >= w / (1.01 * gamma)
