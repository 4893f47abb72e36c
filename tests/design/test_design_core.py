"""Plant-independent design pipeline (sitl.design) on small plants with known answers.

Plants: ``square4`` (7 states, 4 controls, 4 outputs, 2 disturbances, two unstable real poles; every
output has DC authority) and ``chain_plant(n)`` (a linear n-aircraft chain with the real plant's
signal names and structure: pitch and roll per aircraft, formation yaw rate, airspeed; two unstable
poles; n = 10 has the real plant's 41 outputs, 22 controls and 10 disturbances).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from slycot.exceptions import SlycotArithmeticError

from autopilot.interface import controller_file as ex
from autopilot.params import BY_NAME
from sitl.design import discretise as dz
from sitl.design import normalise as nm
from sitl.design import paper_bank_loop as pbl
from sitl.design import reduction as rd
from sitl.design import robustness as rb
from sitl.design import synthesis as sy
from sitl.design import uncertainty as un
from sitl.design import weights as wt

DEG = math.pi / 180.0


def square4() -> ct.StateSpace:
    """Two pitching bodies, a common roll, airspeed: theta_1, theta_2, phi, V from two elevators, aileron, thrust."""
    xs = ["q_1", "theta_1", "q_2", "theta_2", "p", "phi", "V"]
    us = ["elevator_1", "elevator_2", "aileron", "thrust", "w_gust_1", "w_gust_2"]
    A, B, C = np.zeros((7, 7)), np.zeros((7, 6)), np.zeros((4, 7))
    A[1, 0] = A[3, 2] = A[5, 4] = 1.0
    A[0, 0], A[0, 1], A[0, 3] = -1.0, 0.8, 0.5      # pitch divergence of body 1
    A[2, 2], A[2, 3], A[2, 1] = -1.5, -2.0, 0.5
    A[4, 4], A[4, 5] = -0.8, 0.6                     # roll divergence
    A[6, 6], A[6, 1], A[6, 3] = -0.05, -4.9, -4.9
    B[0, 0], B[2, 1], B[0, 1], B[4, 2], B[6, 3], B[4, 0], B[4, 1] = -5.0, -5.0, -0.5, 3.0, 1 / 400, 0.3, -0.3
    B[0, 4], B[2, 5], B[4, 4], B[4, 5] = -0.05, -0.05, 0.02, -0.02
    C[0, 1] = C[1, 3] = C[2, 5] = C[3, 6] = 1.0
    return ct.ss(A, B, C, 0, inputs=us, outputs=["theta_1", "theta_2", "phi", "V"], states=xs, name="square4")


SQ_CONTROLS = ["elevator_1", "elevator_2", "aileron", "thrust"]
SQ_SURFACES = SQ_CONTROLS[:3]
SQ_DELTA_OUT = ["theta_1", "theta_2", "phi"]
SQ_INPUT_MAX = {"elevator_1": 10 * DEG, "elevator_2": 10 * DEG, "aileron": 10 * DEG, "thrust": 50.0,
                "w_gust_1": 7.0, "w_gust_2": 7.0}
SQ_OUTPUT_MAX = {"theta_1": 5 * DEG, "theta_2": 5 * DEG, "phi": 5 * DEG, "V": 1.198}


def chain_plant(n: int = 3) -> ct.StateSpace:
    """Linear n-aircraft chain named as the real plant (see sitl.design.normalise)."""
    root = (n - 1) // 2
    ids = range(1, n + 1)
    xs = [f"{s}_{i}" for i in ids for s in ("q", "theta", "p", "phi")] + ["r", "V"]
    us = [f"elevator_{i}" for i in ids] + [f"aileron_{i}" for i in ids] + ["rudder", "thrust"]
    ds = [f"w_gust_{i}" for i in ids]
    x, u = {s: k for k, s in enumerate(xs)}, {s: k for k, s in enumerate(us + ds)}
    A, B = np.zeros((len(xs), len(xs))), np.zeros((len(xs), len(us + ds)))
    for i in ids:
        q, t, p, f = (x[f"{s}_{i}"] for s in ("q", "theta", "p", "phi"))
        A[t, q] = A[f, p] = 1.0
        A[q, q], A[q, t], A[p, p] = -1.3, -1.8, -1.0
        B[q, u[f"elevator_{i}"]], B[p, u[f"aileron_{i}"]] = -6.0, 3.0
        B[q, u[f"w_gust_{i}"]], B[p, u[f"w_gust_{i}"]] = -0.05, 0.01 * (i - root - 1)
        for j in (i - 1, i + 1):
            if 1 <= j <= n:
                A[q, x[f"theta_{j}"]] += 0.6
                A[q, t] -= 0.6
                A[q, x[f"q_{j}"]] += 0.1
                A[p, x[f"phi_{j}"]] += 0.5
                A[p, f] -= 0.5
                A[p, x[f"p_{j}"]] += 0.2
                A[p, p] -= 0.2
        A[x["r"], p] += 0.02 * (i - root - 1)
    A[x["q_1"], x["theta_1"]] += 3.3              # pitch divergence of the left tip aircraft
    A[x[f"p_{n}"], x[f"phi_{n}"]] += 2.0          # roll divergence of the right tip aircraft
    A[x["r"], x["r"]], B[x["r"], u["rudder"]] = -0.4, -1.5
    A[x["V"], x["V"]], A[x["V"], x[f"theta_{root + 1}"]], B[x["V"], u["thrust"]] = -0.03, -9.80665, 1 / 400
    left, right = root, min(root + 1, n - 1)
    ys = ([f"q_{i}" for i in ids] + [f"p_{i}" for i in ids] + ["r"] + [f"dphi_{i}" for i in ids if i != root + 1]
          + [f"dtheta_{i}" for i in ids if i < root + 1 or i > right + 1] + ["theta_left", "theta_right", "V"])
    C = np.zeros((len(ys), len(xs)))
    for k, y in enumerate(ys):
        name, _, i = y.partition("_")
        if name in ("q", "p") or y in ("r", "V"):
            C[k, x[y]] = 1.0
        elif name == "dphi":
            C[k, x[f"phi_{root + 1}"]], C[k, x[f"phi_{i}"]] = 1.0, -1.0
        elif name == "dtheta":
            ref = left if int(i) <= root else right
            C[k, x[f"theta_{ref + 1}"]], C[k, x[f"theta_{i}"]] = 1.0, -1.0
        else:
            C[k, x[f"theta_{(left if y == 'theta_left' else right) + 1}"]] = 1.0
    return ct.ss(A, B, C, 0, inputs=us + ds, outputs=ys, states=xs, name=f"chain{n}")


@pytest.fixture(scope="module")
def square_design():
    """Normalised square4, its weights (inverse reading), generalized plant and H-infinity design."""
    Gn, D_u, D_e = nm.normalise(square4(), SQ_INPUT_MAX, SQ_OUTPUT_MAX)
    table = {y: (5.0, 1.1, 100.0) for y in Gn.output_labels}
    W_A = wt.additive_weights(SQ_SURFACES)
    gp = sy.generalized_plant(Gn, wt.sensitivity_weights(Gn.output_labels, table), wt.control_weights(SQ_CONTROLS),
                              W_A, SQ_CONTROLS, ["w_gust_1", "w_gust_2"], SQ_DELTA_OUT, SQ_SURFACES)
    syn = sy.synthesize(gp)
    test = rb.SmallGainTest(Gn, W_A, SQ_DELTA_OUT, SQ_SURFACES, SQ_CONTROLS, list(Gn.output_labels))
    return dict(Gn=Gn, D_u=D_u, D_e=D_e, gp=gp, syn=syn, W_A=W_A, test=test)


@pytest.fixture(scope="module")
def square_reduction(square_design):
    return rd.reduction_curve(square_design["syn"].K, square_design["test"])


# --- weights ---------------------------------------------------------------------------------------

def test_weights_closed_form_gains_and_orders():
    for reading, a_eff in (("inverse", 0.01), ("as_printed", 100.0)):
        w = wt.sensitivity_weight(10.0, 1.15, 100.0, reading)
        assert w.nstates == 1
        assert ct.dcgain(w) == pytest.approx(1.0 / a_eff, rel=1e-12)       # w_BW / (w_BW a)
        assert abs(w(1e9j)) == pytest.approx(1.0 / 1.15, rel=1e-6)          # 1/M
        assert wt.steady_error_bound(100.0, reading) == pytest.approx(a_eff)
    with pytest.raises(ValueError):
        wt.effective_a(100.0, "backwards")
    wu = wt.control_weight()
    assert wu.nstates == 2
    assert ct.dcgain(wu) == pytest.approx(0.1, rel=1e-9)
    assert abs(wu(1e9j)) == pytest.approx(10.0, rel=1e-6)
    assert abs(wu(18.95j)) == pytest.approx(2.0 / (10.0 * 1.01), rel=1e-9)  # |1+j|^2 / (10 |1+0.1j|^2)
    wa = wt.additive_weight()
    assert wa.nstates == 2
    assert abs(ct.dcgain(wa)) < 1e-15 and abs(wa(1e9j)) < 1e-6
    w0 = math.sqrt(0.05)
    assert abs(wa(1j * w0)) == pytest.approx(20 * w0 / math.hypot(1, 20 * w0) / math.hypot(1, w0), rel=1e-12)
    outputs = list(chain_plant(3).output_labels)
    W_S = wt.sensitivity_weights(outputs)
    assert W_S.nstates == len(outputs) and W_S.input_labels == [f"e_{y}" for y in outputs]
    hf = np.diag(W_S.D)
    assert hf[outputs.index("q_1")] == pytest.approx(1 / 1.15) and hf[outputs.index("V")] == pytest.approx(1 / 1.1)
    assert wt.control_weights(SQ_CONTROLS).nstates == 8


# --- normalisation ---------------------------------------------------------------------------------

def test_normalise_paper_rules_on_the_chain():
    G = chain_plant(3)
    Gn, D_u, D_e = nm.normalise(G, nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
    du = dict(zip(G.input_labels, np.diag(D_u)))
    de = dict(zip(G.output_labels, np.diag(D_e)))
    assert du["elevator_2"] == du["aileron_1"] == du["rudder"] == pytest.approx(10 * DEG)
    assert (du["thrust"], du["w_gust_3"]) == (50.0, 7.0)
    assert de["q_1"] == de["p_3"] == pytest.approx(5 * DEG) and de["r"] == pytest.approx(0.64 * DEG)
    assert de["dphi_1"] == de["dtheta_1"] == de["theta_right"] == pytest.approx(5 * DEG)
    assert de["V"] == 1.198
    assert Gn.input_labels == G.input_labels and Gn.output_labels == G.output_labels
    assert Gn.state_labels == G.state_labels
    w = np.array([0.1, 1.0])
    expected = np.linalg.inv(D_e) @ rb.freqresp(G, w) @ D_u
    np.testing.assert_allclose(rb.freqresp(Gn, w), expected, rtol=1e-12)
    assert len(nm.select(G.input_labels, nm.SURFACE_PATTERN)) == 7 and len(nm.select(G.output_labels, nm.RATE_PATTERN)) == 7
    with pytest.raises(KeyError, match="w_gust_1"):
        nm.normalise(G, nm.PAPER_INPUT_MAX[:2], nm.PAPER_OUTPUT_MAX)


# --- uncertainty -----------------------------------------------------------------------------------

def test_uncertainty_envelope_matches_analytic_worst_case():
    a0, b0 = np.array([[-1.0]]), np.array([[2.0, 1.0]])
    entries = un.classify(a0, b0, a0 - 0.5, a0 + 0.3, b0 - [[0.0, 0.05]], b0 + [[0.0, 0.05]])
    assert (entries.n_a, entries.n_b, entries.n) == (1, 0, 1)     # the 0.05 change of B is below 0.1
    values = un.sample(entries, 7210, seed=1)
    assert values.shape == (7210, 1) and values.min() >= -1.5 and values.max() <= -0.7
    omega = np.logspace(-2, 2, 40)
    env = un.difference_envelope(entries, values, np.eye(1), [0], [0], omega, progress=False)
    # |b/(jw - a) - b/(jw - a0)| = |b| |a - a0| / (|jw - a| |jw - a0|), increasing in |a - a0| on each side
    worst = np.max([2.0 * abs(a - (-1.0)) / (np.hypot(omega, a) * np.hypot(omega, 1.0)) for a in (-1.5, -0.7)], axis=0)
    assert np.all(env.envelope <= worst * (1 + 1e-12))
    np.testing.assert_allclose(env.envelope, worst, rtol=2e-3)
    # scaled: normalised plant G_n = G D_u / D_e
    env_n = un.difference_envelope(entries, values, np.eye(1), [0], [0], omega, output_scale=[4.0],
                                   input_scale=[0.5], progress=False)
    np.testing.assert_allclose(env_n.envelope, env.envelope / 8.0, rtol=1e-12)


@pytest.mark.slow
def test_uncertainty_bound_check_and_fit_on_the_chain():
    G = chain_plant(3)
    Gn, D_u, D_e = nm.normalise(G, nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
    rng = np.random.default_rng(3)
    a0, b0 = G.A, G.B
    spread_a = np.where(rng.random(a0.shape) < 0.3, 0.3 * abs(a0) + 0.05, 0.0) * (a0 != 0)
    spread_b = np.where(b0 != 0, 0.2 * abs(b0), 0.0)
    entries = un.classify(a0, b0, a0 - spread_a, a0 + spread_a, b0 - spread_b, b0 + spread_b)
    surf, rates = nm.select(G.input_labels, nm.SURFACE_PATTERN), nm.select(G.output_labels, nm.RATE_PATTERN)
    values = un.sample(entries, 7210, seed=0)
    env = un.difference_envelope(entries, values, G.C, rates, surf, output_scale=np.diag(D_e)[rates],
                                 input_scale=np.diag(D_u)[surf], progress=False)
    assert env.sigma.shape == (7210, 60)
    # the first model, directly
    a1, b1 = un.perturbed(entries, values[:1])
    g1 = ct.ss(a1[0], b1[0] @ D_u, np.linalg.inv(D_e) @ G.C, 0)
    w = env.omega[[10, 40]]
    diff = (rb.freqresp(g1, w) - rb.freqresp(Gn, w))[:, rates][:, :, surf]
    np.testing.assert_allclose(env.sigma[0, [10, 40]], np.linalg.svd(diff, compute_uv=False)[:, 0], rtol=1e-9)
    small = wt.additive_weight(1e-3)
    gain = un.check_bound(env.omega, env.envelope, small)
    assert not gain.bounded and gain.kind == "gain"
    assert np.all(un.magnitude(gain.weight, env.omega) >= env.envelope * (1 - 1e-12))
    assert un.check_bound(env.omega, env.envelope, gain.weight).bounded
    fit = un.check_bound(env.omega, env.envelope, small, fit_order=2)
    assert fit.kind == "fit2" and fit.weight.nstates == 2
    mag = un.magnitude(fit.weight, env.omega)
    assert np.all(mag >= env.envelope * (1 - 1e-9))
    assert np.all(fit.weight.poles().real < 0) and np.all(fit.weight.zeros().real < 0)
    assert np.mean(np.log(mag / env.envelope)) <= np.mean(np.log(un.magnitude(gain.weight, env.omega) / env.envelope))


# --- synthesis and robust stability --------------------------------------------------------------

def test_regularisation_for_a_jw_axis_mode_not_reached_by_the_disturbances():
    G = square4()
    A = G.A.copy()
    A[6, :] = 0.0                       # airspeed a pure integrator of thrust: a pole at 0 that d cannot move
    G = ct.ss(A, G.B, G.C, 0, inputs=G.input_labels, outputs=G.output_labels, states=G.state_labels)
    Gn, _, _ = nm.normalise(G, SQ_INPUT_MAX, SQ_OUTPUT_MAX)
    table = {y: (5.0, 1.1, 100.0) for y in Gn.output_labels}
    args = (Gn, wt.sensitivity_weights(Gn.output_labels, table), wt.control_weights(SQ_CONTROLS),
            wt.additive_weights(SQ_SURFACES), SQ_CONTROLS, ["w_gust_1", "w_gust_2"], SQ_DELTA_OUT, SQ_SURFACES)
    with pytest.raises(SlycotArithmeticError, match="full row rank"):
        sy.synthesize(sy.generalized_plant(*args))
    gp = sy.generalized_plant(*args, regularisation=1e-3)
    assert gp.P.ninputs == 4 + 2 + 3 + 7 + 4 and "zreg_V" in gp.P.output_labels
    syn = sy.synthesize(gp)
    assert rb.closed_loop_poles(Gn, syn.K).real.max() < 0


def test_synthesis_stabilises_and_gamma_is_the_closed_loop_norm(square_design):
    syn, gp, Gn = square_design["syn"], square_design["gp"], square_design["Gn"]
    assert np.isfinite(syn.gamma) and syn.gamma > 0
    assert syn.order == gp.P.nstates == 7 + 4 + 8 + 6
    assert syn.K.input_labels == [f"e_{y}" for y in Gn.output_labels] and syn.K.output_labels == SQ_CONTROLS
    assert rb.closed_loop_poles(Gn, syn.K).real.max() < 0
    assert syn.closed_loop.poles().real.max() < 0
    assert ct.norm(syn.closed_loop, "inf") == pytest.approx(syn.gamma, rel=1e-2)
    sub = sy.synthesize(gp, gamma=1.2 * syn.gamma)
    assert rb.closed_loop_poles(Gn, sub.K).real.max() < 0
    assert ct.norm(sub.closed_loop, "inf") < 1.2 * syn.gamma


@pytest.mark.slow
def test_rate_channels_force_gamma_to_sqrt2_over_a_in_the_inverse_reading():
    """q and p are derivatives of attitudes (G_rate(0) = 0): S_rate(0) = 1 for every K, and r and
    u_Delta both enter e_rate, so ||F_l(P, K)(0)|| >= sqrt(2) |w_S(0)| = 100 sqrt(2)."""
    G = chain_plant(3)
    Gn, _, _ = nm.normalise(G, nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
    controls, surf = list(G.input_labels[:8]), list(G.input_labels[:7])
    rates = [G.output_labels[i] for i in nm.select(G.output_labels, nm.RATE_PATTERN)]
    gammas = {}
    for reading in ("inverse", "as_printed"):
        gp = sy.generalized_plant(Gn, wt.sensitivity_weights(G.output_labels, a_reading=reading),
                                  wt.control_weights(controls), wt.additive_weights(surf), controls,
                                  list(G.input_labels[8:]), rates, surf)
        syn = sy.synthesize(gp)
        assert rb.closed_loop_poles(Gn, syn.K).real.max() < 0
        gammas[reading] = syn.gamma
    assert gammas["inverse"] == pytest.approx(100 * math.sqrt(2), rel=1e-4)
    assert gammas["as_printed"] == pytest.approx(math.sqrt(2) / 1.15, rel=1e-3)  # HF: S -> I, w_S -> 1/M


def test_small_gain_passes_nominal_and_fails_inflated(square_design):
    Gn, K = square_design["Gn"], square_design["syn"].K
    nominal = rb.robust_stability(Gn, K, square_design["W_A"], SQ_DELTA_OUT, SQ_SURFACES)
    assert nominal.nominal_stable and nominal.robust and nominal.margin > 1.0
    inflated = rb.robust_stability(Gn, K, wt.additive_weights(SQ_SURFACES, gain=20.0), SQ_DELTA_OUT, SQ_SURFACES)
    assert not inflated.robust and inflated.peak == pytest.approx(20.0 * nominal.peak, rel=1e-6)
    # M of the derivation equals the u_Delta -> z_A block of F_l(P, K); its exact H-inf norm (SLICOT ab13dd)
    cl = square_design["syn"].closed_loop
    M = cl[[cl.output_index[f"zA_{u}"] for u in SQ_SURFACES], [cl.input_index[f"ud_{y}"] for y in SQ_DELTA_OUT]]
    w = np.logspace(-2, 2, 7)
    np.testing.assert_allclose(np.linalg.svd(rb.freqresp(M, w), compute_uv=False)[:, 0],
                               square_design["test"].sigma_m(K, w), rtol=1e-8)
    assert ct.norm(M, "inf") == pytest.approx(nominal.peak, rel=1e-5)
    sv = rb.loop_singular_values(Gn, K, np.logspace(-3, 3, 50))
    assert set(sv) == {"S", "KS", "T"} and sv["S"].shape == (50, 4)
    assert sv["S"][-1].max() == pytest.approx(1.0, abs=1e-2) and sv["T"][0].min() > 0.5


# --- reduction -------------------------------------------------------------------------------------

def test_reduction_curve_and_lowest_robust_order(square_reduction, square_design):
    cur, K = square_reduction, square_design["syn"].K
    assert cur.orders[0] == K.nstates and list(cur.orders[1:]) == list(range(cur.balanced.n_minimal, -1, -1))
    w = np.logspace(-3, 3, 30)
    full = cur.balanced.reduce(cur.balanced.n_minimal)
    np.testing.assert_allclose(rb.freqresp(full, w), rb.freqresp(K, w), rtol=1e-5, atol=1e-6 * abs(K.D).max())
    low = cur.lowest_order
    assert low is not None and low < K.nstates
    assert square_design["test"].check(cur.controller(low)).robust
    assert not square_design["test"].check(cur.controller(low - 1)).robust
    assert cur.monotone       # for this plant; the flag exists because balanced truncation need not be
    assert np.all(np.diff(cur.balanced.hsv) <= 1e-12 * cur.balanced.hsv[0])


def test_reduction_keeps_the_unstable_part():
    rng = np.random.default_rng(7)
    a_s = np.diag([-0.5, -1.0, -2.0, -4.0, -8.0, -16.0]) + 0.1 * np.triu(rng.normal(size=(6, 6)), 1)
    A = np.block([[a_s, np.ones((6, 2))], [np.zeros((2, 6)), np.array([[0.3, 1.0], [-1.0, 0.3]])]])
    K = ct.ss(A, rng.normal(size=(8, 2)), rng.normal(size=(2, 8)), 0, inputs=["e_a", "e_b"], outputs=["u_a", "u_b"])
    bal = rd.BalancedController(K)
    assert bal.n_unstable == 2
    k2 = bal.reduce(2)
    np.testing.assert_allclose(np.sort_complex(k2.poles()), np.sort_complex([0.3 + 1j, 0.3 - 1j]), atol=1e-10)
    dc = bal.reduce(4, "matchdc")
    assert dc.input_labels == ["e_a", "e_b"]
    with pytest.raises(ValueError):
        bal.reduce(1)


# --- discretisation --------------------------------------------------------------------------------

def test_discretised_law_matches_continuous_below_a_tenth_of_the_sample_rate(square_reduction, square_design):
    K = square_reduction.controller(square_reduction.lowest_order)
    dt = 0.01
    omega = np.logspace(-3, np.log10(2 * np.pi * 10.0), 200)
    for prewarp in (None, 2 * np.pi * 5.0):
        K_d = dz.discretise(K, dt, prewarp)
        assert K_d.dt == dt and K_d.input_labels == K.input_labels
        # Tustin is exact at the warped frequency
        np.testing.assert_allclose(rb.freqresp(K_d, omega), rb.freqresp(K, dz.warped_frequency(omega, dt, prewarp)),
                                   rtol=1e-7, atol=1e-9 * abs(rb.freqresp(K, omega)).max())
        assert dz.closed_loop_spectral_radius(square_design["Gn"], K_d) < 1.0
    # so the error is the warp (w_c/w - 1 ~ (wT)^2/12, 3.3 % at 10 Hz) times the law's log-slope:
    # within 1 % and 3 deg wherever that product is below 1 %; here up to 2 Hz, and 5 % at 10 Hz
    c = dz.compare(K, dz.discretise(K, dt), f_max=2.0)
    assert c.magnitude_error < 0.01 and c.phase_error_deg < 3.0 and c.normwise_error < 0.01
    assert dz.compare(K, dz.discretise(K, dt)).normwise_error < 0.05
    # a law with a flat response near a tenth of the sample rate (the washout T_D s / (T_D s + 1)) meets 1 % there
    a = -1.0 / BY_NAME["WASHOUT_TD"].default
    wash = ct.ss([[a]], [[1.0]], [[a]], [[1.0]])
    c = dz.compare(wash, dz.discretise(wash, dt))
    assert c.magnitude_error < 0.01 and c.phase_error_deg < 3.0


# --- export ----------------------------------------------------------------------------------------

def test_export_round_trip_and_refusals(tmp_path, square_reduction, square_design):
    K_d = dz.discretise(square_reduction.controller(square_reduction.lowest_order), 0.01)
    D_u = square_design["D_u"][np.ix_([0, 1, 2, 3], [0, 1, 2, 3])]
    summary = {"gamma": square_design["syn"].gamma, "order": K_d.nstates, "a_reading": "inverse"}
    path = ex.save_controller("sq", K_d, D_u, square_design["D_e"], summary, "abc123", "square4", tmp_path)
    assert path == tmp_path / "sq.npz" and sorted(p.name for p in tmp_path.iterdir()) == ["sq.npz"]
    loaded = ex.load_controller(path, "abc123")
    w = np.logspace(-2, np.log10(300), 50)
    np.testing.assert_allclose(rb.freqresp(loaded.K, w), rb.freqresp(K_d, w), rtol=1e-12, atol=0)
    assert loaded.K.dt == 0.01 and loaded.K.input_labels == K_d.input_labels and loaded.K.output_labels == K_d.output_labels
    np.testing.assert_array_equal(loaded.D_u, D_u)
    assert loaded.summary == summary and loaded.airframe == "square4"
    with pytest.raises(ex.ControllerMismatch, match="expected .*'hale10'.*fff.*got .*'square4'.*abc123"):
        ex.load_controller(path, "fff", expected_airframe="hale10")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ex.ControllerFileError, match="bad.npz"):
        ex.load_controller(bad, "abc123")
    data = dict(np.load(path))
    data["B"] = data["B"][:, :2]
    np.savez(tmp_path / "short.npz", **data)
    with pytest.raises(ex.ControllerFileError, match=r"short.npz: B has shape"):
        ex.load_controller(tmp_path / "short.npz", "abc123")
    del data["config_hash"]
    np.savez(tmp_path / "nohash.npz", **data)
    with pytest.raises(ex.ControllerFileError, match=r"nohash.npz: missing entries \['config_hash'\]"):
        ex.load_controller(tmp_path / "nohash.npz", "abc123")


# --- the paper's bank loop (the flown outer loops: tests/autopilot/test_guidance.py) -------------------

def test_bank_gain_by_root_locus(tmp_path):
    full = ct.ss(ct.tf([1.5], [1.0, 2.0, 2.0])) * ct.ss(ct.tf([1.0], [0.05, 1.0])) * ct.ss(ct.tf([1.0], [0.02, 1.0]))
    g2 = pbl.second_order_model(full)
    assert g2.nstates == 2 and ct.dcgain(g2) == pytest.approx(ct.dcgain(full), rel=1e-9)
    png = tmp_path / "rl.png"
    choice = pbl.choose_bank_gain(g2, png=png)
    assert choice.criterion_met and choice.min_damping >= 0.7 and choice.decay_rate > 0
    assert png.stat().st_size > 1000
    # the criterion: the next larger gain on the grid breaks the damping bound, all feasible ones are slower
    i = int(np.searchsorted(choice.gains, choice.gain))
    cl_next = choice.loci[i + 1]
    assert (-cl_next.real / abs(cl_next)).min() < 0.7
    zeta = (-choice.loci.real / abs(choice.loci)).min(axis=1)
    feasible = (zeta >= 0.7) & ((-choice.loci.real).min(axis=1) > 0)
    assert (-choice.loci.real).min(axis=1)[feasible].max() == pytest.approx(choice.decay_rate)
    # the closed loop at the chosen gain, built independently
    cl = ct.feedback(choice.gain * ct.tf([1.0], [1.0, 0.0]) * ct.tf(g2), 1)
    np.testing.assert_allclose(np.sort_complex(cl.poles()), np.sort_complex(choice.poles), atol=1e-6)
