"""Outer loops against their closed forms and limits (paper Sect. 3.3, design basis Sect. 4)."""

import math

import numpy as np
import pytest

from autopilot.guidance import OuterLoops, bank_limit, wrap_pi, yaw_rate_limit
from autopilot.params import ParamStore

HALF_SPAN = 107.635
DEG = math.pi / 180


def loops(bank_k=2.0, yaw_feedback="washout"):
    p = ParamStore()
    p.set("BANK_K", bank_k)  # the paper's gain, for the closed forms below
    return OuterLoops(p, theta_trim_rad=0.05, half_span_m=HALF_SPAN, yaw_feedback=yaw_feedback)


def test_coordinated_yaw_feedback_is_zero_in_a_coordinated_turn():
    ol = loops(yaw_feedback="coordinated")
    phi, v = 2.0 * DEG, 33.15
    r = 9.80665 * math.sin(phi) / v
    c = ol.step(0.01, yaw_rate=r, bank=0.5 * phi, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=phi, airspeed_cmd=v)
    assert c.yaw_rate_washed == pytest.approx(0.0, abs=1e-15)
    c = ol.step(0.01, yaw_rate=0.01, bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=0.0, airspeed_cmd=v)
    assert c.yaw_rate_washed == pytest.approx(0.01)  # wings level: the whole yaw rate is damped
    with pytest.raises(ValueError):
        OuterLoops(ParamStore(), 0.05, HALF_SPAN, yaw_feedback="none")


def test_washout_step_response_is_exp_minus_t_over_td():
    ol = loops(yaw_feedback="washout")
    out = [ol.step(0.01, yaw_rate=0.01, bank=0.0, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=0.0,
                   airspeed_cmd=33.15).yaw_rate_washed for _ in range(100)]
    # exact discretisation: after k steps r_w = r exp(-k dt / T_D), the first sample already one step in
    for k, rw in enumerate(out, 1):
        assert rw == pytest.approx(0.01 * math.exp(-k * 0.01 / 0.2), rel=1e-12)


def test_bank_integrator_and_pitch_split_with_its_limit():
    ol = loops()
    c = None
    for _ in range(100):  # 1 s at 1 deg of bank error: xi = K t e = 2 deg
        c = ol.step(0.01, yaw_rate=0.0, bank=0.0, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=1 * DEG,
                    airspeed_cmd=33.15)
    assert c.xi_bank == pytest.approx(2 * DEG, rel=1e-12)
    assert c.theta_left == pytest.approx(0.05 + 2 * DEG) and c.theta_right == pytest.approx(0.05 - 2 * DEG)
    for _ in range(1000):
        c = ol.step(0.01, yaw_rate=0.0, bank=0.0, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=1 * DEG,
                    airspeed_cmd=33.15)
    assert c.xi_bank == pytest.approx(5 * DEG)  # XI_BANK_LIM, no wind-up beyond it
    c = ol.step(0.01, yaw_rate=0.0, bank=2 * DEG, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=1 * DEG,
                airspeed_cmd=33.15)
    assert c.xi_bank < 5 * DEG  # leaves the limit at once


def test_altitude_law_commands_the_full_two_degrees_at_five_metres():
    ol = loops()
    assert ol.pitch_command(1005.0, 1000.0) == pytest.approx(0.05 + 2 * DEG)
    assert ol.pitch_command(1002.5, 1000.0) == pytest.approx(0.05 + 1 * DEG)
    assert ol.pitch_command(900.0, 1000.0) == pytest.approx(0.05 - 2 * DEG)


def test_energy_balance_pitch_law_leaves_a_total_energy_deficit_to_the_thrust():
    """TECS_SPDWEIGHT 1: a height deficit dH with a speed deficit of the same specific energy ((V_ref^2 -
    V^2) / 2 = g dH: a total-energy deficit, the thrust's to answer) commands the trim pitch; the height
    deficit alone, or a speed surplus of that energy alone, commands half the height-only law's pitch up."""
    v, g = 33.15, 9.80665
    p = ParamStore()
    p.set("TECS_SPDWEIGHT", 1.0)
    ol = OuterLoops(p, theta_trim_rad=0.05, half_span_m=HALF_SPAN)
    dh = 2.0
    assert ol.pitch_command(1000.0 + dh, 1000.0, v, math.sqrt(v * v - 2 * g * dh)) == pytest.approx(0.05, abs=1e-12)
    assert ol.pitch_command(1000.0 + dh, 1000.0, v, v) == pytest.approx(0.05 + 0.5 * 0.4 * dh * DEG)
    assert ol.pitch_command(1000.0, 1000.0, v, math.sqrt(v * v + 2 * g * dh)) == pytest.approx(0.05 + 0.5 * 0.4 * dh * DEG)
    p.set("TECS_SPDWEIGHT", 2.0)  # the speed alone: a height error commands nothing
    assert ol.pitch_command(1000.0 + dh, 1000.0, v, v) == pytest.approx(0.05, abs=1e-12)
    p.set("TECS_SPDWEIGHT", 0.0)  # the height alone, whatever the speed
    assert ol.pitch_command(1000.0 + dh, 1000.0, v, v - 3.0) == ol.pitch_command(1000.0 + dh, 1000.0)


def test_height_error_moves_the_airspeed_reference_by_its_energy_within_the_limit():
    v, g = 33.15, 9.80665
    p = ParamStore()
    p.set("TECS_THR_HGT", 0.5)
    p.set("TECS_THR_VLIM", 1.0)
    ol = OuterLoops(p, theta_trim_rad=0.05, half_span_m=HALF_SPAN)
    kw = dict(yaw_rate=0.0, bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=0.0, airspeed_cmd=v)
    assert ol.step(0.01, altitude_error_m=2.0, **kw).airspeed == pytest.approx(v + 0.5 * g * 2.0 / v, rel=1e-12)
    assert ol.step(0.01, altitude_error_m=-50.0, **kw).airspeed == pytest.approx(v - 1.0, rel=1e-12)
    p.set("TECS_THR_HGT", 0.0)
    assert ol.step(0.01, altitude_error_m=-50.0, **kw).airspeed == v


def test_a_climb_without_an_altitude_hold_leaves_the_airspeed_reference():
    """An attitude demand (no altitude held: altitude_error_m None) climbing at 1 m/s: the total-energy term
    is off, so the airspeed reference is the command; holding an altitude, the climb rate's damping lowers it
    by TECS_THR_HGT (g/V) TECS_THR_HDOT dH/dt (S1 climbed at full thrust with the reference 2 m/s low)."""
    v, g = 33.15, 9.80665
    p = ParamStore()
    for k, x in (("TECS_THR_HGT", 0.5), ("TECS_THR_HDOT", 2.0), ("TECS_THR_VLIM", 5.0)):
        p.set(k, x)
    kw = dict(yaw_rate=0.0, bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=0.0, airspeed_cmd=v, climb_rate_m_s=1.0)
    ol = OuterLoops(p, theta_trim_rad=0.05, half_span_m=HALF_SPAN)
    assert ol.step(0.01, altitude_error_m=None, **kw).airspeed == v
    assert ol.step(0.01, altitude_error_m=0.0, **kw).airspeed == pytest.approx(v - 0.5 * g * 2.0 / v, rel=1e-12)


def test_heading_law_wraps_and_respects_the_yaw_rate_limit():
    ol = loops()
    p = ParamStore()
    r_max = yaw_rate_limit(p, HALF_SPAN)
    assert r_max == pytest.approx(min(0.64 * DEG, 1.198 / HALF_SPAN))
    lim = bank_limit(p, 33.15, HALF_SPAN)
    assert 9.80665 * math.tan(lim) / 33.15 <= r_max + 1e-12  # a coordinated turn at the limit bank
    assert ol.bank_command(10 * DEG, 0.0, 33.15) == pytest.approx(lim)
    assert ol.bank_command(179 * DEG, -179 * DEG, 33.15) == pytest.approx(-0.25 * 2 * DEG)  # the short way
    assert ol.bank_command(-178 * DEG, 178 * DEG, 33.15) == pytest.approx(0.25 * 4 * DEG)
    assert ol.bank_command(0.1, 0.0, 33.15) == pytest.approx(0.25 * 0.1)  # HDG_K within the limit
    assert wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    # the bound: BANK_LIM at 33.15 m/s (the coordinated turn at r_max would bank 2.155 deg), the
    # coordinated-turn bank at r_max where that is lower; with the margin and BANK_LIM out of the way,
    # the turn at YAW_RATE_MAX (0.64 deg/s) banks 2.163 deg
    assert lim == pytest.approx(2.1 * DEG)
    assert bank_limit(p, 30.0, HALF_SPAN) == pytest.approx(math.atan(r_max * 30.0 / 9.80665), rel=1e-12)
    p.set("AIRSPD_MARGIN", 10.0)
    p.set("BANK_LIM", 10.0)
    assert math.degrees(bank_limit(p, 33.15, HALF_SPAN)) == pytest.approx(2.163, abs=1e-3)


def test_pi_bank_loop_proportional_part_and_no_wind_up():
    p = ParamStore()
    ol = OuterLoops(p, 0.05, HALF_SPAN, bank_kp=1.5, bank_ki=0.1)
    c = ol.step(0.01, yaw_rate=0.0, bank=0.0, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=1 * DEG,
                airspeed_cmd=33.15)
    assert c.xi_bank == pytest.approx(1.5 * DEG + 0.01 * 0.1 * DEG)  # kp e + ki e dt after one step
    for _ in range(100000):  # a long, large bank error: the sum sits at XI_BANK_LIM
        c = ol.step(0.01, yaw_rate=0.0, bank=0.0, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=4 * DEG,
                    airspeed_cmd=33.15)
    assert c.xi_bank == pytest.approx(5 * DEG)
    assert ol.xi_bank == pytest.approx(0.01 * 0.1 * DEG)  # the sum was limited from the start: no integration
    c = ol.step(0.01, yaw_rate=0.0, bank=0.0, airspeed_m_s=33.15, theta_cmd=0.05, bank_cmd=-1 * DEG,
                airspeed_cmd=33.15)
    assert c.xi_bank < 0.0  # the error reverses: the command follows at once


def test_turn_feed_forward_keeps_the_inner_tip_airspeed():
    """In a coordinated turn at the commanded bank the inner tip flies at V - r b/2 (r = g sin(Phi)/V):
    the airspeed reference rises by exactly that, and not at all with TURN_V_FF = 0 or wings level."""
    V, phi = 33.15, math.radians(1.5)
    ol = loops()
    oc = ol.step(0.01, yaw_rate=0.0, bank=phi, airspeed_m_s=V, theta_cmd=0.05, bank_cmd=phi, airspeed_cmd=V)
    r = 9.80665 * math.sin(phi) / V
    assert oc.airspeed == pytest.approx(V + HALF_SPAN * r, rel=1e-12)
    assert oc.airspeed - HALF_SPAN * r == pytest.approx(V)  # the inner tip at the commanded airspeed
    level = loops().step(0.01, yaw_rate=0.0, bank=0.0, airspeed_m_s=V, theta_cmd=0.05, bank_cmd=0.0,
                         airspeed_cmd=V)
    assert level.airspeed == V
    p = ParamStore()
    p.set("TURN_V_FF", 0.0)
    off = OuterLoops(p, 0.05, HALF_SPAN).step(0.01, yaw_rate=0.0, bank=phi, airspeed_m_s=V, theta_cmd=0.05,
                                              bank_cmd=phi, airspeed_cmd=V)
    assert off.airspeed == V


def test_the_airspeed_reference_comes_down_at_airspd_dec_and_rises_at_once():
    """After a turn the feed-forward's increment is taken back at AIRSPD_DEC (m/s^2), reaching the commanded
    airspeed after increment / AIRSPD_DEC seconds and never going below it; a rise is not limited."""
    V, phi, dt = 33.15, math.radians(2.0), 0.01
    ol = loops()
    dec = ol.p["AIRSPD_DEC"]
    turn = ol.step(dt, yaw_rate=0.0, bank=phi, airspeed_m_s=V, theta_cmd=0.05, bank_cmd=phi, airspeed_cmd=V)
    rise = turn.airspeed - V
    assert rise == pytest.approx(HALF_SPAN * 9.80665 * math.sin(phi) / V, rel=1e-12)  # at once
    refs = [ol.step(dt, yaw_rate=0.0, bank=0.0, airspeed_m_s=V, theta_cmd=0.05, bank_cmd=0.0,
                    airspeed_cmd=V).airspeed for _ in range(int(1.5 * rise / dec / dt))]
    assert np.diff([turn.airspeed] + refs).min() == pytest.approx(-dec * dt, rel=1e-9)
    assert min(refs) == V
    n_down = next(i for i, v in enumerate(refs) if v == V) + 1
    assert n_down * dt == pytest.approx(rise / dec, abs=2 * dt)


def test_heading_feed_forward_banks_for_the_reference_rate():
    """A heading reference slewing at r_ref, flown on track (no heading error): the bank command is that
    of the coordinated turn, atan(r_ref V / g); none without dt or with HDG_FF = 0."""
    V, r_ref, dt = 33.15, math.radians(0.4), 0.01
    ol = loops()
    ol.p.set("HDG_FF", 1.0)
    psi = 0.3
    ol.bank_command(psi, psi, V, dt)
    cmd = ol.bank_command(psi + r_ref * dt, psi + r_ref * dt, V, dt)
    assert cmd == pytest.approx(math.atan(r_ref * V / 9.80665), rel=1e-9)
    assert ol.bank_command(0.5, 0.5, V) == 0.0
    p = ParamStore()
    p.set("HDG_FF", 0.0)
    off = OuterLoops(p, 0.05, HALF_SPAN)
    off.bank_command(psi, psi, V, dt)
    assert off.bank_command(psi + r_ref * dt, psi + r_ref * dt, V, dt) == 0.0


def test_turn_loop_of_a_bank_holding_law_feeds_forward_and_integrates_the_yaw_rate_error():
    p = ParamStore()
    v = 33.15
    ol = OuterLoops(p, 0.05, HALF_SPAN, bank_held=True, yaw_kp=-10.0, yaw_ki=-0.1, yaw_ff=-0.85)
    phi = 2.0 * DEG
    r_cmd = 9.80665 * math.tan(phi) / v  # the coordinated turn at the commanded bank
    c = ol.step(0.01, yaw_rate=r_cmd, bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=phi, airspeed_cmd=v)
    # on the commanded yaw rate: no error, xi is the feed-forward alone; the yaw rate fed back is r - r_cmd
    assert c.xi_bank == pytest.approx(-0.85 * r_cmd, rel=1e-12)
    assert c.yaw_rate_washed == pytest.approx(0.0, abs=1e-15)
    assert c.theta_left - c.theta_right == pytest.approx(2.0 * c.xi_bank)
    # a yaw-rate shortfall e_r for T seconds: xi = ff + kp e_r + ki e_r T (the bank error plays no part)
    ol.reset()
    e_r = 0.001
    for k in range(1, 201):
        c = ol.step(0.01, yaw_rate=r_cmd - e_r, bank=-5 * DEG, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=phi,
                    airspeed_cmd=v)
        assert c.xi_bank == pytest.approx(-0.85 * r_cmd - 10.0 * e_r - 0.1 * e_r * 0.01 * k, rel=1e-9)
    # saturated at XI_BANK_LIM: the integrator stops (conditional integration), the sum stays at the limit
    lim = p.si("XI_BANK_LIM")
    for _ in range(2000):
        c = ol.step(0.01, yaw_rate=r_cmd - 0.01, bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=phi,
                    airspeed_cmd=v)
    assert c.xi_bank == pytest.approx(-lim)
    held = ol.xi_bank
    c = ol.step(0.01, yaw_rate=r_cmd - 0.01, bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=phi, airspeed_cmd=v)
    assert ol.xi_bank == held


def test_the_bank_reference_lags_only_the_turn_feed_forward_and_never_a_stick_command():
    """BANK_REF_TAU tau: under guidance the law's bank reference is Phi_cmd - Phi_ff + LP(Phi_ff). With the
    heading reference still, Phi_ff = 0 and the reference is the command itself, however large the heading
    error (the heading feedback is never lagged); once the reference slews at a constant rate, Phi_ff steps to
    HDG_FF atan(r V / g) and its share of the reference follows Phi_ff (1 - exp(-t / tau)); a stick command
    (shape_bank False) is passed at once; tau = 0 is the command itself. The turn loop's yaw-rate reference
    stays the coordinated rate of the command."""
    p = ParamStore()
    tau, v, dt = 30.0, 33.15, 0.01
    p.set("BANK_REF_TAU", tau)
    ol = OuterLoops(p, 0.05, HALF_SPAN, bank_held=True, yaw_kp=-10.0, yaw_ki=0.0, yaw_ff=-0.85)
    kw = dict(airspeed_m_s=v, theta_cmd=0.05, airspeed_cmd=v)
    for _ in range(100):  # reference still, 3 deg of heading error: Phi_ref = Phi_cmd
        phi = ol.bank_command(0.0, -3.0 * DEG, v, dt)
        c = ol.step(dt, yaw_rate=0.0, bank=0.0, bank_cmd=phi, **kw)
        assert c.bank_ref == phi and phi == pytest.approx(p["HDG_K"] * 3.0 * DEG)
    r_ref = 0.2 * DEG  # then the reference slews at 0.2 deg/s, the heading 3 deg behind it
    ff = p["HDG_FF"] * math.atan(r_ref * v / 9.80665)
    psi_cmd = 0.0
    for k in range(1, 3001):
        psi_cmd += r_ref * dt
        phi = ol.bank_command(psi_cmd, psi_cmd - 3.0 * DEG, v, dt)
        c = ol.step(dt, yaw_rate=0.0, bank=0.0, bank_cmd=phi, **kw)
        assert phi == pytest.approx(ff + p["HDG_K"] * 3.0 * DEG, rel=1e-6)
        if k % 1000 == 0:
            assert c.bank_ref == pytest.approx(phi - ff + ff * (1.0 - math.exp(-dt * k / tau)), rel=1e-6)
    assert c.yaw_rate_washed == pytest.approx(-9.80665 * math.tan(phi) / v, rel=1e-9)  # r_cmd of Phi_cmd
    c = ol.step(dt, yaw_rate=0.0, bank=0.0, bank_cmd=-phi, shape_bank=False, **kw)
    assert c.bank_ref == -phi
    p.set("BANK_REF_TAU", 0.0)
    c = ol.step(dt, yaw_rate=0.0, bank=0.0, bank_cmd=phi, **kw)
    assert c.bank_ref == phi


def test_the_bank_references_lag_unwinds_with_bank_ref_tau_out_when_the_feed_forward_falls():
    """BANK_REF_TAU_OUT: once the turn feed-forward Phi_ff falls (the turn's stop), its lagged share decays
    toward it as exp(-t / tau_out) (closed form of the exact first-order step), at once for tau_out = 0; a
    sign change (a reversal) takes it through 0 first, and the new turn's share then rises with BANK_REF_TAU
    again; tau_out = tau is the symmetric lag."""
    v, dt, tau = 33.15, 0.01, 30.0
    G = 9.80665

    def fly(tau_out, rates_deg_s, steps):
        p = ParamStore()
        p.set("BANK_REF_TAU", tau)
        p.set("BANK_REF_TAU_OUT", tau_out)
        ol = OuterLoops(p, 0.05, HALF_SPAN, bank_held=True, yaw_kp=-10.0, yaw_ki=0.0, yaw_ff=-0.85)
        kw = dict(airspeed_m_s=v, theta_cmd=0.05, airspeed_cmd=v)
        psi, out = 0.0, []
        ol.bank_command(psi, psi, v, dt)
        for r_deg, n in zip(rates_deg_s, steps):
            for _ in range(n):
                psi += math.radians(r_deg) * dt
                phi = ol.bank_command(psi, psi, v, dt)  # no heading error: Phi_cmd = Phi_ff
                c = ol.step(dt, yaw_rate=0.0, bank=0.0, bank_cmd=phi, **kw)
                out.append((phi, c.bank_ref - phi + ol.bank_ff, ol.bank_ff))  # (Phi_cmd, LP(Phi_ff), Phi_ff)
        return out

    ff = lambda r_deg: ParamStore()["HDG_FF"] * math.atan(math.radians(r_deg) * v / G)
    n_in, n_out = 6000, 1000  # 60 s at 0.6 deg/s, then 10 s at 0.2 deg/s
    for tau_out in (0.0, 5.0, tau):
        out = fly(tau_out, (0.0, 0.6, 0.2), (10, n_in, n_out))[10:]  # at rest first: the lag starts at 0
        lag_in = out[n_in - 1][1]
        assert lag_in == pytest.approx(ff(0.6) * (1.0 - math.exp(-n_in * dt / tau)), rel=1e-3)
        for k in (1, 300, 999):
            lag = out[n_in + k][1]
            if tau_out == 0.0:
                assert lag == pytest.approx(ff(0.2), rel=1e-9)
            else:  # lag_in (1.75 deg) is above ff(0.2) (0.68 deg): it decays toward it all along
                want = ff(0.2) + (lag_in - ff(0.2)) * math.exp(-(k + 1) * dt / tau_out)
                assert lag == pytest.approx(want, rel=1e-6)
    out = fly(0.0, (0.0, 0.6, -0.6), (10, n_in, 1000))[10:]  # a reversal: through 0, then the new turn's lag from 0
    lag = out[n_in + 999][1]
    assert lag == pytest.approx(ff(-0.6) * (1.0 - math.exp(-1000 * dt / tau)), rel=1e-3)


def test_the_turn_loop_integrates_only_within_yaw_i_band():
    """YAW_I_BAND: beyond the band the integrator holds (xi = ff + kp e_r exactly), within it it integrates
    ki e_r dt; 0: always. The proportional part and the feed-forward are the same either way."""
    p = ParamStore()
    v, phi = 33.15, 2.0 * DEG
    r_cmd = 9.80665 * math.tan(phi) / v
    p.set("YAW_I_BAND", 0.05)
    band = 0.05 * DEG
    kw = dict(bank=0.0, airspeed_m_s=v, theta_cmd=0.05, bank_cmd=phi, airspeed_cmd=v)
    ol = OuterLoops(p, 0.05, HALF_SPAN, bank_held=True, yaw_kp=-1.0, yaw_ki=-0.1, yaw_ff=-0.85)
    for _ in range(100):  # 2 x the band off the command: no integration
        c = ol.step(0.01, yaw_rate=r_cmd - 2.0 * band, **kw)
    assert ol.xi_bank == 0.0 and c.xi_bank == pytest.approx(-0.85 * r_cmd - 2.0 * band, rel=1e-12)
    for k in range(1, 101):  # half the band off: integrates
        c = ol.step(0.01, yaw_rate=r_cmd - 0.5 * band, **kw)
    assert ol.xi_bank == pytest.approx(-0.1 * 0.5 * band * 1.0, rel=1e-9)
    p.set("YAW_I_BAND", 0.0)
    ol.reset()
    for _ in range(100):
        ol.step(0.01, yaw_rate=r_cmd - 2.0 * band, **kw)
    assert ol.xi_bank == pytest.approx(-0.1 * 2.0 * band * 1.0, rel=1e-9)


def test_outer_loops_from_a_design_summary_hold_the_bank_only_for_a_law_with_a_bank_input():
    s = {"bank_kp": 0.02, "bank_ki": 0.001, "heading_k": 0.1, "yaw_kp": -5.0, "yaw_ki": -0.03, "yaw_ff": -0.8}
    held = OuterLoops.from_summary(ParamStore(), 0.05, HALF_SPAN, s, ["e_q_1", "e_phi"])
    assert held.bank_held and (held.yaw_kp, held.yaw_ki, held.yaw_ff) == (-5.0, -0.03, -0.8)
    paper = OuterLoops.from_summary(ParamStore(), 0.05, HALF_SPAN, s, ["e_q_1", "e_r"])
    assert not paper.bank_held and (paper.bank_kp, paper.bank_ki, paper.heading_k) == (0.02, 0.001, 0.1)
