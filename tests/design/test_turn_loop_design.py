"""The turn-loop design (sitl.design.heading) against closed-form steady states of a toy inner closed loop.

Toy P(z) (ZOH at 100 Hz): the law holds the bank it reads, Phi' = (phi_ref - b - Phi) / tau_phi, where b is
the bank estimate's bias (the law holds Phi + b at phi_ref; fly_turn passes phi_ref - b), and the yaw rate
answers the bank and the left/right pitch difference, r' = ((g / V) Phi + c xi_bank - r) / T. The yaw rate
is then g Phi / V + c xi at rest and the feed-forward K_F = 0 (what choose_turn_gains computes from the DC
gains). With the heading at rest after S3 (r = 0):
- a turn loop with an integrator (K_I != 0) drives r_cmd - r to 0, so Phi_cmd = 0, the true bank is -b and the
  integrator holds xi = g b / (V c) against it (a skid), the heading error 0;
- a proportional one (K_I = 0): xi = K_P r_cmd, r_cmd = g Phi_cmd / V, 0 = (g / V)(Phi_cmd - b) + c xi, so
  Phi_cmd = b / (1 + c K_P), xi = K_P g Phi_cmd / V, and the heading error Phi_cmd / k.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from autopilot.guidance import OuterLoops
from autopilot.params import ParamStore
from sitl.design import heading as hd

G = 9.80665
V = 14.0
HALF_SPAN = 3.0
TAU_PHI, T_R = 1.0, 2.0


def toy_paths(c: float) -> ct.StateSpace:
    """[Phi, r] from [xi_bank, r_ref, phi_ref] (module docstring), sampled at 100 Hz."""
    A = np.array([[-1.0 / TAU_PHI, 0.0], [G / V / T_R, -1.0 / T_R]])
    B = np.array([[0.0, 0.0, 1.0 / TAU_PHI], [c / T_R, 0.0, 0.0]])
    sys = ct.sample_system(ct.ss(A, B, np.eye(2), np.zeros((2, 3))), 0.01, method="zoh")
    return ct.ss(sys.A, sys.B, sys.C, sys.D, 0.01, inputs=list(hd.REFERENCES), outputs=["Phi_main", "r"])


def fly_biased(paths, kp, ki, heading_k, bias_deg):
    p = ParamStore()
    ol = OuterLoops(p, 0.0, HALF_SPAN, heading_k=heading_k, bank_held=True, yaw_kp=kp, yaw_ki=ki, yaw_ff=0.0)
    return hd.fly_turn(paths, ol, p, V, HALF_SPAN, hd.S3[0], 400.0, bank_bias_rad=math.radians(bias_deg))


@pytest.mark.parametrize("c", [0.05, 0.3])
def test_an_integrating_turn_loop_holds_a_skid_against_a_bank_bias(c):
    b = 0.1
    res = fly_biased(toy_paths(c), kp=2.0, ki=0.3, heading_k=0.25, bias_deg=b)
    expected_xi = G * b / (V * c)  # deg
    assert math.degrees(res.xi[-1]) == pytest.approx(expected_xi, rel=0.02)
    assert math.degrees(res.phi[-1]) == pytest.approx(-b, abs=0.005)  # the true bank: the bias, opposed
    assert math.degrees(res.psi[-1]) == pytest.approx(95.0, abs=0.01)


@pytest.mark.parametrize("c", [0.05, 0.3])
def test_a_proportional_turn_loop_lets_the_heading_law_take_the_bias(c):
    b, kp, k = 0.1, 2.0, 0.25
    res = fly_biased(toy_paths(c), kp=kp, ki=0.0, heading_k=k, bias_deg=b)
    phi_cmd = b / (1.0 + c * kp)  # deg
    assert math.degrees(res.xi[-1]) == pytest.approx(kp * G * phi_cmd / V, rel=0.02)
    assert math.degrees(res.psi[-1]) == pytest.approx(95.0 - phi_cmd / k, abs=0.01)


@pytest.mark.slow
def test_the_choice_rejects_an_integrator_that_skids_against_the_bias():
    """c = 0.05: an integrator holds g b / (V c) = 1.4 deg of xi_bank per 0.1 deg of bias, beyond
    XI_HOLD_PER_BIAS; the proportional loop holds K_P g b / (V (1 + c K_P)) = 0.13 deg and is chosen although
    its S3 settles later under the bias. c = 2: the integrator's hold (0.035 deg) is allowed, and the two
    compete on S3 alone."""
    p = ParamStore()
    weak = hd.choose_turn_gains(toy_paths(0.05), p, V, HALF_SPAN, kp_grid=(2.0,), ki_grid=(0.0, 0.3),
                                k_grid=(0.25,))
    rows = {r["yaw_ki"]: r for r in weak["table"]}
    assert rows[0.3]["bias_xi_hold_deg"] == pytest.approx(G * hd.BANK_BIAS_DEG / (V * 0.05), rel=0.05)  # settling: above it at 300 s
    assert rows[0.0]["bias_xi_hold_deg"] == pytest.approx(2.0 * G * hd.BANK_BIAS_DEG / (V * 1.1), rel=0.02)
    assert weak["yaw_ki"] == 0.0
    strong = hd.choose_turn_gains(toy_paths(2.0), p, V, HALF_SPAN, kp_grid=(2.0,), ki_grid=(0.0, 0.3),
                                  k_grid=(0.25,))
    assert all(r["bias_xi_hold_deg"] <= hd.XI_HOLD_PER_BIAS * hd.BANK_BIAS_DEG for r in strong["table"])
