"""The design pipeline (sitl.design.pipeline) on demo3 with its default configuration.

The controller is built from the pipeline's own pieces (plant, normalisation, 'shaped' weights, sb10fd
at 1.2 gamma_opt, balanced truncation) so that the checks are quick; one test runs ``run_design``
end to end with fewer random models.
"""

from __future__ import annotations

import json
import math

import control as ct
import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe, with_aero
from sitl.analysis.linearize import linearize
from sitl.design import discretise as dz
from sitl.design import normalise as nm
from sitl.design import design_plant as dp
from sitl.design import lateral_loops as ll
from sitl.design import pipeline as pl
from sitl.design import reduction as rd
from sitl.design import robustness as rb
from sitl.design import synthesis as sy
from sitl.design import weights as wt
from sitl.plant import FlightModel

pytestmark = pytest.mark.slow  # whole flights or processes


def _design_loop(airframe: str, a_reading: str = pl.DEFAULT_A_READING, aero: str | None = None,
                 bank_output: bool = dp.BANK_OUTPUT) -> dict:
    """The pipeline's pieces for ``airframe`` (``aero``: its aerodynamic model, default the airframe's;
    ``bank_output``: the plant with the main aircraft's bank as an output, as the pipeline designs):
    normalised plant, Eq. 30 weight, the sb10fd controller at DEFAULT_GAMMA_FACTOR x gamma_opt for
    ``a_reading``, and the small-gain test."""
    af = with_aero(load_airframe(airframe), aero)
    G = dp.inner_loop_plant(linearize(af, FlightModel(af)), af, bank_output=bank_output)
    n = af.n
    n_law = len(dp.law_input_names(n))
    controls, dist = list(G.input_labels[:n_law]), list(G.input_labels[n_law:])
    Gn, D_u, D_e = nm.normalise(G, nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
    outputs = list(Gn.output_labels)
    surfaces = [controls[i] for i in nm.select(controls, nm.SURFACE_PATTERN)]
    rates = [outputs[i] for i in nm.select(outputs, nm.RATE_PATTERN)]
    W_A = wt.diagonal([dp.relabel(wt.additive_weight(), f"zA_{u}", u) for u in surfaces], name="W_A")
    W_S = wt.sensitivity_weights(outputs, a_reading=a_reading)
    gp = sy.generalized_plant(Gn, W_S, wt.design_control_weights(controls, a_reading), W_A, controls,
                              dist, rates, surfaces)
    g_opt = sy.synthesize(gp).gamma
    K = sy.synthesize(gp, gamma=pl.DEFAULT_GAMMA_FACTOR * g_opt).K
    test = rb.SmallGainTest(Gn, W_A, rates, surfaces, controls, outputs)
    return dict(Gn=Gn, K=K, test=test, controls=controls, outputs=outputs, rates=rates, surfaces=surfaces,
                g_opt=g_opt)


@pytest.fixture(scope="module")
def demo3():
    d = _design_loop("demo3")
    curve = rd.reduction_curve(d["K"], d["test"])
    return dict(d, K_red=curve.controller(curve.lowest_order), curve=curve)


def test_mixed_reading_per_output():
    assert wt.output_reading("V", "mixed") == "inverse"
    assert wt.output_reading("theta_left", "mixed") == "inverse"
    assert wt.output_reading("q_3", "mixed") == "as_printed"
    assert wt.output_reading("dphi_1", "mixed") == "as_printed"
    w = wt.sensitivity_weights(["q_1", "V"], a_reading="mixed")
    dc = np.diag(w.dcgain())
    assert dc == pytest.approx([0.01, 100.0])


def test_slow_pole_is_the_weight_spectral_factor_zero(demo3):
    G_loop = rb._sub(demo3["Gn"], demo3["outputs"], demo3["controls"])
    poles = rb.closed_loop_poles(G_loop, dp.order_controller(demo3["K"], demo3["controls"], demo3["outputs"]))
    assert pl._weight_slow_zero() == pytest.approx(-0.0049751, rel=1e-4)
    # within 1 %: with the main aircraft's bank as an output (pipeline.BANK_OUTPUT) a second slow pole sits
    # 0.5 % from the zero (-0.004998 against -0.004975 on demo3)
    assert poles.real.max() == pytest.approx(pl._weight_slow_zero(), rel=1e-2)


def test_controller_stabilises_the_linear_plant(demo3):
    G_loop = rb._sub(demo3["Gn"], demo3["outputs"], demo3["controls"])
    assert np.sum(G_loop.poles().real > 0) > 0  # the open loop is unstable
    for K in (demo3["K"], demo3["K_red"]):
        poles = rb.closed_loop_poles(G_loop, dp.order_controller(K, demo3["controls"], demo3["outputs"]))
        assert poles.real.max() < -1e-3
    assert demo3["K_red"].nstates < demo3["K"].nstates


def test_robust_stability_and_its_failure_with_an_inflated_weight(demo3):
    rs = demo3["test"].check(demo3["K_red"])
    assert rs.robust and rs.peak < 1.0
    # M = -W_A S_A K S E is linear in W_A: inflating w_a by c scales the peak by c exactly
    Gn, surf = demo3["Gn"], demo3["surfaces"]
    for c, robust in ((0.5 / rs.peak, True), (2.0 / rs.peak, False)):
        W = wt.diagonal([dp.relabel(wt.additive_weight(c), f"zA_{u}", u) for u in surf], name="W_A")
        r = rb.SmallGainTest(Gn, W, demo3["rates"], surf, demo3["controls"], demo3["outputs"]).check(demo3["K_red"])
        assert r.robust is robust
        assert r.peak == pytest.approx(c * rs.peak, rel=1e-3)


def test_discretised_law_matches_the_continuous_one_below_a_tenth_of_the_sample_rate(demo3):
    K_d = dz.discretise(demo3["K_red"])
    cmp = dz.compare(demo3["K_red"], K_d)
    # Tustin reproduces K_c at the warped frequency w_c = (2/T) tan(wT/2): relative frequency error
    # (wT)^2/12 = 3.3 % at a tenth of the sample rate (10 Hz), 0.03 % at 1 Hz. The response error is
    # that times the law's log-slope, which reaches ~2-3 near 10 Hz (the law rolls off above the
    # actuator corner of Eq. 28, 18.95 rad/s, with a double pole): <= 10 % normwise there (measured
    # 8.4 %), entries near their own notches can show more (measured 17 %, 17 deg). At 1 Hz the
    # warping is 100 x smaller: 1e-3 normwise (measured 3e-4).
    assert cmp.normwise_error < 0.10
    assert cmp.magnitude_error < 0.25
    assert cmp.phase_error_deg < 25.0
    low = dz.compare(demo3["K_red"], K_d, f_max=1.0)
    assert low.normwise_error < 1e-3


def test_discrete_closed_loop_is_stable(demo3):
    K_d = dz.discretise(demo3["K_red"])
    Ko = dp.order_controller(K_d, demo3["controls"], demo3["outputs"])
    assert Ko.dt == pytest.approx(0.01)  # the sample time survives the reordering
    G_loop = rb._sub(demo3["Gn"], demo3["outputs"], demo3["controls"])
    rho = dz.closed_loop_spectral_radius(G_loop, Ko)
    assert rho < 1.0
    # the slowest discrete pole is the continuous slow pole mapped by exp(s T)
    poles = rb.closed_loop_poles(G_loop, dp.order_controller(demo3["K_red"], demo3["controls"], demo3["outputs"]))
    assert rho == pytest.approx(np.exp(poles.real.max() * 0.01), abs=1e-4)


def test_run_design_end_to_end(tmp_path):
    s = pl.run_design(load_airframe("demo3"), tmp_path, n_models=300, progress=False, export=False,
                      turn_grids={"kp_grid": (2.0,), "ki_grid": (0.0,), "k_grid": (0.1,)},  # one candidate
                      log=lambda *_: None)
    saved = json.loads((tmp_path / "summary.json").read_text())
    for key in ("gamma", "full_order", "reduced_order", "robust_peak", "closed_loop_max_real", "uncertain_A",
                "uncertain_B", "samples", "gamma_opt", "gamma_factor", "design_choices", "output_readings"):
        assert key in saved
    assert s["robust_peak"] < 1.0 and s["robust_peak_full"] < 1.0
    assert s["reduced_order"] < s["full_order"]
    assert s["closed_loop_max_real"] < 0.0
    assert s["discrete_spectral_radius"] < 1.0
    assert s["gamma"] == pytest.approx(1.2 * s["gamma_opt"])
    assert s["samples"] == 300
    assert abs(saved["yaw_kp"]) == pytest.approx(2.0) and saved["heading_k"] == pytest.approx(0.1)  # the one flown


def test_shaped_reading_holds_the_shape_and_slows_the_airspeed():
    outputs = ["q_1", "dphi_1", "dtheta_2", "theta_left", "V"]
    dc = np.diag(wt.sensitivity_weights(outputs, a_reading="shaped").dcgain())
    assert dc == pytest.approx([0.01, 100.0, 100.0, 100.0, 100.0])
    assert wt.output_reading("dphi_1", "shaped") == "shaped"
    assert pl._steady_error_bound("dphi_1", "shaped") == pytest.approx(0.01)
    wu = wt.design_control_weights(["elevator_1", "thrust"], "shaped")
    assert np.diag(wu.dcgain()) == pytest.approx([0.1, 1.0])  # thrust 10 x Eq. 28, corner 0.5 rad/s
    hf = np.abs(rb.freqresp(wu, [1e5])[0])
    assert np.diag(hf) == pytest.approx([10.0, 100.0], rel=1e-2)


def test_control_weight_scale_multiplies_only_its_channel():
    """The 'margin' reading's scale rules (the main aircraft's elevator, weights.AIRFRAME_TUNING) multiply
    that channel's Eq. 28 weight by the factor at every frequency and leave the others as they were."""
    controls = ["elevator_1", "elevator_2", "thrust"]
    plain = wt.design_control_weights(controls, "margin")
    scaled = wt.design_control_weights(controls, "margin", scale=(("elevator_2", 3.0),))
    w = [1e-3, 0.3, 3.0, 30.0, 1e4]
    a, b = np.abs(rb.freqresp(plain, w)), np.abs(rb.freqresp(scaled, w))
    assert b[:, 1, 1] == pytest.approx(3.0 * a[:, 1, 1], rel=1e-9)
    for i in (0, 2):
        assert b[:, i, i] == pytest.approx(a[:, i, i], rel=1e-9)
    # the readings of the paper's table ignore it (they have no scale rules)
    assert np.abs(rb.freqresp(wt.design_control_weights(controls, "inverse", scale=(("elevator_2", 3.0),)),
                              w)) == pytest.approx(np.abs(rb.freqresp(wt.control_weights(controls), w)))


def test_bank_pi_search_on_a_known_loop():
    """On G = 2/(s + 1) the PI loop is stable for every positive gain; the search picks a pair from the grid
    that meets its own criterion, and the paper's integral limit is the top of the grid."""
    g = ct.ss(ct.tf([2.0], [1.0, 1.0]))
    kps, kis = (0.0, 0.5, 1.0), (0.0, 0.5, 1.0)
    pi = ll.bank_pi_by_response(g, kps=kps, kis=kis)
    assert pi["criterion_met"] and pi["overshoot_pct"] <= 20.0 and 0.8 <= pi["final"] <= 1.2
    assert pi["kp"] in kps and pi["ki"] in kis and pi["ki"] > 0.0  # without ki the final value is 2 kp/(1 + 2 kp)
    assert ll.full_order_bank_limit(g) == pytest.approx(10.0)
    # an integrator around a path with a fast non-minimum-phase lag: only small gains are stable
    g2 = ct.ss(ct.tf([-1.0, 1.0], [1.0, 2.0, 1.0]))
    k = ll.full_order_bank_limit(g2)
    assert 0.0 < k < 10.0
    loop = ct.feedback(ct.series(ct.ss([[0.0]], [[1.0]], [[k]], [[0.0]]), g2), 1)
    assert np.linalg.eigvals(loop.A).real.max() < 0.0


def test_hale10_shaped_reading_fails_the_small_gain_test_on_the_rudder_and_robust_nearly_passes():
    """The claims of weights.ROBUST_SENSITIVITY on the full airframe, on the paper's (linear) aerodynamics:
    with the yaw-rate hold ('shaped') the Eq. 30 peak is far above 1 and lies on the rudder's response to
    r; without it ('robust') the peak falls to about 1 (0.92 on the lattice before the 3-panel tailplane,
    1.04 now, 1.10 on the polar plant): within a quarter of the shaped one. These are claims about the
    paper's 41 outputs: with the bank held as well (pipeline.BANK_OUTPUT) the 'robust' peak is 3.68."""
    d = _design_loop("hale10", "robust", aero="linear", bank_output=False)
    rs_robust = d["test"].check(d["K"])
    assert rs_robust.nominal_stable and rs_robust.peak < 1.2
    d = _design_loop("hale10", "shaped", aero="linear", bank_output=False)
    Gn, K, test, surfaces = d["Gn"], d["K"], d["test"], d["surfaces"]
    rs = test.check(K)
    assert rs.nominal_stable and rs.peak > 1.0 and rs_robust.peak < 0.25 * rs.peak
    w = np.array([rs.frequency])
    g, k = test._G(w), rb.FrequencyResponse(test._ordered(K))(w)
    m = -(test._W(w) @ (test.S_A @ np.linalg.solve(np.eye(len(test.controls)) + k @ g, k @ test.E)))[0]
    u, s, vh = np.linalg.svd(m)
    assert s[0] == pytest.approx(rs.peak, rel=1e-6)
    assert surfaces[int(np.argmax(abs(u[:, 0])))] == "rudder"
    # the reason: the rudder's normalised authority over the formation yaw rate is below |w_a| there
    g_r_rudder = abs(rb.freqresp(Gn, w)[0, list(Gn.output_labels).index("r"), list(Gn.input_labels).index("rudder")])
    assert g_r_rudder < abs(rb.freqresp(wt.additive_weight(), w)[0, 0, 0])


def test_normalisation_maxima_replace_only_the_gusts_and_the_shapes():
    """weights.normalisation_maxima: an airframe without tuning normalises with the paper's D_u and D_e; hale10's
    gust and shape maxima (AIRFRAME_TUNING) change the gusts' and the shape outputs' scale and nothing else."""
    assert wt.normalisation_maxima("demo3") == (nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
    u_max, e_max = wt.normalisation_maxima("hale10")
    tuning = wt.AIRFRAME_TUNING["hale10"]
    inputs = ["elevator_3", "aileron_10", "rudder", "thrust", "w_gust_1", "w_gust_10"]
    outputs = ["q_1", "p_2", "r", "dphi_3", "dtheta_4", "theta_left", "theta_right", "V", "phi"]
    paper_u = [nm.lookup(u, nm.PAPER_INPUT_MAX) for u in inputs]
    paper_e = [nm.lookup(e, nm.PAPER_OUTPUT_MAX) for e in outputs]
    assert [nm.lookup(u, u_max) for u in inputs] == paper_u[:4] + [tuning["gust_max_m_s"]] * 2
    shape = math.radians(tuning["shape_max_deg"])
    assert [nm.lookup(e, e_max) for e in outputs] == pytest.approx(paper_e[:3] + [shape] * 4 + paper_e[7:])
