"""The flight report: metrics on synthetic truth logs with closed-form answers, the command tables, and a
real short SITL run turned into plots and a report page."""

import json
import math

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.channels import channel_names
from sitl.jobs.report import (Command, CommandError, load_commands, main, metrics, parse_commands, step_response,
                         write_report)

AF = load_airframe("hale10")
N = AF.n
M = AF.root_index  # AC5
R = AF.formation.right_pitch_reference - 1  # AC6
STRIPS_PER_AC = 3
DT = 0.01


def synthetic(t, *, pitch=None, bank=None, yaw=None, controls=None, thrust_cmd=None, airspeed=None, strip_speed=None,
              r_body=None, altitude=None):
    """A truth log of hale10's shape (3 wing strips per aircraft) from given histories; the rest at trim-like
    constants (level, 33.15 m/s, 50 N per engine)."""
    k = t.size
    euler = np.zeros((k, N, 3))
    for i, a in enumerate((bank, pitch, yaw)):
        if a is not None:
            euler[..., i] = a if np.ndim(a) == 2 else np.asarray(a)[:, None]
    pos = np.zeros((k, N, 3))
    pos[:, :, 1] = (np.arange(N) - M) * AF.wing.span_m
    if altitude is not None:
        pos[:, :, 2] = -(np.asarray(altitude) - AF.design_point.altitude_m)[:, None]
    ctrl = np.zeros((k, 5 * N)) if controls is None else controls
    if controls is None:
        ctrl[:, 4::5] = 50.0
    cmd = ctrl.copy()
    if thrust_cmd is not None:
        cmd[:, 4::5] = thrust_cmd
    v = np.full((k, N), AF.design_point.airspeed_m_s) if airspeed is None else airspeed
    n_s = STRIPS_PER_AC * N
    ss = np.full((k, n_s), AF.design_point.airspeed_m_s) if strip_speed is None else strip_speed
    u = np.zeros((k, 6 + 2 * (N - 1)))
    u[:, 0] = AF.design_point.airspeed_m_s
    if r_body is not None:
        u[:, 5] = r_body
    z3 = np.zeros((k, N, 3))
    return {"t_s": t, "q": np.zeros((k, 7 + 2 * (N - 1))), "u": u, "udot": np.zeros_like(u), "euler_rad": euler,
            "position_ned_m": pos, "airspeed_m_s": v, "controls": ctrl, "commands": cmd, "force_body_n": z3,
            "torque_body_n_m": z3, "joint_force_n": z3, "joint_moment_n_m": z3, "strip_cl": np.zeros((k, n_s)),
            "strip_airspeed_m_s": ss, "wind_ned_m_s": z3, "strip_owner": np.repeat(np.arange(N), STRIPS_PER_AC),
            "strip_is_wing": np.ones(n_s, bool), "control_names": np.array(channel_names(N)),
            "config_json": np.array(json.dumps({"airframe": "hale10", "events": []}))}


def time(t_end):
    return np.round(np.arange(0.0, t_end + DT / 2, DT), 10)


# --------------------------------------------------------------------------- step responses
def test_first_order_pitch_step_settles_at_tau_ln20_without_overshoot():
    tau, tc, a = 2.0, 5.0, math.radians(5.0)
    t = time(60.0)
    y = np.where(t >= tc, a * (1.0 - np.exp(-(t - tc) / tau)), 0.0)
    m = metrics(synthetic(t, pitch=y), [Command(tc, "pitch_step", a)], AF)
    assert m["pitch_step_settling_time_s"] == pytest.approx(tau * math.log(20.0), abs=DT + 1e-9)
    assert m["pitch_step_settling_time_all_s"] == pytest.approx(tau * math.log(20.0), abs=DT + 1e-9)
    assert m["pitch_step_overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["pitch_step_change_deg"] == pytest.approx(5.0, rel=1e-6)
    assert m["pitch_step_steady_error_deg"] == pytest.approx(0.0, abs=1e-6)
    assert m["max_pitch_change_deg"] == pytest.approx(5.0, rel=1e-6)


def test_second_order_pitch_step_overshoot_matches_the_damping():
    zeta, wn, tc, a = 0.4, 1.5, 2.0, math.radians(5.0)
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = time(60.0)
    s = np.clip(t - tc, 0.0, None)
    y = a * (1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * s)))
    m = metrics(synthetic(t, pitch=y), [Command(tc, "pitch_step", a)], AF)
    expected = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))  # 25.4 %
    assert m["pitch_step_overshoot_pct"] == pytest.approx(expected, abs=0.05)
    # the 5 % envelope bound: settled by -ln(0.05 sqrt(1 - zeta^2)) / (zeta wn), not before the peak
    assert math.pi / wd < m["pitch_step_settling_time_s"] <= -math.log(0.05 * math.sqrt(1 - zeta ** 2)) / (zeta * wn)


def test_a_response_that_never_settles_has_no_settling_time():
    t = time(20.0)
    y = np.where(t >= 1.0, np.sin(3.0 * t) + 1.0, 0.0)
    r = step_response(t, y, 1.0, 20.0)
    assert not math.isnan(r["final"])
    assert math.isnan(r["settling_time_s"]) or r["settling_time_s"] > 15.0


@pytest.mark.slow
def test_heading_step_reach_time_against_the_fixed_band():
    tau, tc, step = 30.0, 10.0, math.radians(95.0)
    t = time(400.0)
    psi = np.where(t >= tc, step * (1 - np.exp(-(t - tc) / tau)), 0.0)
    m = metrics(synthetic(t, yaw=psi), [Command(tc, "heading", step, relative=True)], AF)
    expected = tau * math.log(95.0 / 1.0)  # error 95 e^{-t/tau} reaches the 1 deg band
    assert m["heading_reach_time_s"] == pytest.approx(expected, abs=DT + 1e-6)
    assert m["heading_settling_time_s"] == pytest.approx(expected, abs=DT + 1e-6)
    assert m["heading_overshoot_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["heading_mean_turn_rate_deg_s"] == pytest.approx(95.0 / expected, rel=1e-3)  # step / reach time
    assert m["max_heading_change_deg"] == pytest.approx(95.0 * (1 - math.exp(-390 / tau)), rel=1e-6)
    # the hold error excludes the transient: after settling the error is below the band
    assert m["max_heading_hold_error_deg"] <= 1.0 + 1e-6


def test_altitude_step_overshoot_in_metres():
    zeta, wn, tc, step = 0.5, 0.2, 10.0, 50.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = time(200.0)
    s = np.clip(t - tc, 0.0, None)
    h = AF.design_point.altitude_m + step * (
        1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * s)))
    m = metrics(synthetic(t, altitude=h), [Command(tc, "altitude", step, relative=True)], AF)
    assert m["altitude_overshoot_m"] == pytest.approx(step * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-3)
    assert m["altitude_final_error_m"] == pytest.approx(0.0, abs=0.05)
    assert m["max_altitude_change_m"] > step


# --------------------------------------------------------------------------- activity, energy, limits
def test_sinusoidal_elevator_rms_and_rms_rate():
    a, w = math.radians(2.0), 2.0 * math.pi / 5.0
    t = time(50.0)  # ten periods
    ctrl = np.zeros((t.size, 5 * N))
    ctrl[:, 4::5] = 50.0
    ctrl[:, 2::5] = math.radians(3.0)  # trim elevator: RMS is about trim
    ctrl[:, 2::5] += a * np.sin(w * t)[:, None]
    m = metrics(synthetic(t, controls=ctrl), [], AF)
    assert m["rms_elevator_deflection_deg"] == pytest.approx(math.degrees(a) / math.sqrt(2), rel=2e-3)
    assert m["rms_elevator_rate_deg_s"] == pytest.approx(math.degrees(a * w) / math.sqrt(2), rel=2e-3)
    assert m["max_abs_elevator_deflection_deg"] == pytest.approx(5.0, rel=1e-4)
    assert m["max_elevator_rate_deg_s"] == pytest.approx(math.degrees(a * w), rel=1e-3)
    assert m["rms_flap_deflection_deg"] == 0.0 and m["rms_rudder_rate_deg_s"] == 0.0


def test_constant_thrust_power_energy_and_saturation_time():
    t = time(100.0)
    tcmd = np.full((t.size, N), 50.0)
    tcmd[(t >= 10.0) & (t < 20.0), 3] = AF.engine.thrust_max_n + 20.0  # AC4 asks for more than it has
    m = metrics(synthetic(t, thrust_cmd=tcmd), [], AF)
    v = AF.design_point.airspeed_m_s
    assert m["thrust_energy_j"] == pytest.approx(N * 50.0 * v * 100.0, rel=1e-9)
    assert m["mean_thrust_power_w"] == pytest.approx(N * 50.0 * v, rel=1e-9)
    assert m["thrust_energy_above_trim_j"] == pytest.approx(0.0, abs=1e-3)
    assert m["time_thrust_saturated_s"] == pytest.approx(10.0, abs=DT + 1e-9)
    assert m["max_thrust_command_n"] == pytest.approx(120.0)
    assert m["trim_thrust_fraction_of_max"] == pytest.approx(0.5)


def test_stall_margin_metrics_from_strip_cl():
    """Wing strips at c_l 0.5 (c_l,max 1.38); a strip of AC4 peaks at 1.3 x 0.9 c_l,max at 12 s, one of AC2
    at 0.8 at 5 s; a tail strip (not a wing) higher still is left out. Old logs (strip_cl only) and new
    ones (wing_cl_over_clmax) give the same metrics."""
    t = time(20.0)
    n_s = STRIPS_PER_AC * N
    cl_max = AF.wing.cl_max
    cl = np.full((t.size, n_s), 0.5)
    a4, a2, tail = 3 * STRIPS_PER_AC + 1, 1 * STRIPS_PER_AC + 2, 7 * STRIPS_PER_AC
    cl[:, a4] += (1.3 * 0.9 * cl_max - 0.5) * np.exp(-((t - 12.0) / 0.5) ** 2)
    cl[:, a2] += (0.8 * cl_max - 0.5) * np.exp(-((t - 5.0) / 0.5) ** 2)
    cl[:, tail] = 1.2 * cl_max
    log = synthetic(t)
    log["strip_cl"] = cl
    log["strip_is_wing"][tail] = False
    m = metrics(log, [], AF)
    assert m["max_cl_over_clmax"] == pytest.approx(1.17, rel=1e-9)
    assert m["max_cl_over_clmax_aircraft"] == 4
    assert m["max_cl_over_clmax_time_s"] == pytest.approx(12.0)
    assert m["trim_max_cl_over_clmax"] == pytest.approx(0.5 / cl_max, rel=1e-6)
    above = 2 * 0.5 * math.sqrt(math.log((1.3 * 0.9 * cl_max - 0.5) / (0.9 * cl_max - 0.5)))  # width of the peak above 0.9
    assert m["time_cl_over_clmax_above_0_9_s"] == pytest.approx(above, abs=2 * DT)
    per = {d["aircraft"]: d for d in m["max_cl_over_clmax_per_aircraft"]}
    assert per[2]["max_cl_over_clmax"] == pytest.approx(0.8, rel=1e-9) and per[2]["time_s"] == pytest.approx(5.0)
    assert per[8]["max_cl_over_clmax"] == pytest.approx(0.5 / cl_max)  # its tail strip does not count
    # the same through the truth log's own margin arrays (spanwise order, any permutation of the strips)
    wing = np.nonzero(log["strip_is_wing"])[0][::-1]
    log2 = dict(log, wing_strips=wing, wing_cl_over_clmax=cl[:, wing] / cl_max, strip_cl=np.zeros_like(cl))
    m2 = metrics(log2, [], AF)
    for key in ("max_cl_over_clmax", "max_cl_over_clmax_aircraft", "max_cl_over_clmax_time_s",
                "time_cl_over_clmax_above_0_9_s"):
        assert m2[key] == pytest.approx(m[key], rel=1e-12)


def test_yaw_rate_airspeed_drop_and_shape_differences():
    t = time(30.0)
    r = math.radians(0.5) * np.sin(0.3 * t)
    ss = np.full((t.size, STRIPS_PER_AC * N), AF.design_point.airspeed_m_s)
    j = 2 * STRIPS_PER_AC + 1  # a strip of AC3
    ss[:, j] -= 0.8 * np.exp(-((t - 7.0) / 0.5) ** 2)
    bank = np.outer(np.sin(0.5 * t), np.radians(np.arange(N) * 0.1))  # linear across the span
    m = metrics(synthetic(t, r_body=r, strip_speed=ss, bank=bank), [], AF)
    assert m["max_yaw_rate_deg_s"] == pytest.approx(0.5, rel=1e-4)
    assert m["max_local_airspeed_drop_m_s"] == pytest.approx(0.8, rel=1e-9)
    assert m["max_local_airspeed_drop_aircraft"] == 3
    assert m["max_local_airspeed_drop_time_s"] == pytest.approx(7.0)
    assert m["local_airspeed_margin_m_s"] == pytest.approx(1.198 - 0.8)
    assert m["max_bank_difference_neighbour_deg"] == pytest.approx(0.1, rel=1e-3)
    assert m["max_bank_difference_any_deg"] == pytest.approx(0.9, rel=1e-3)
    assert m["max_bank_shape_difference_deg"] == pytest.approx(0.5, rel=1e-3)  # |Phi_5 - Phi_10|
    assert m["max_pitch_difference_any_deg"] == 0.0


def test_bank_differences_wrap_through_180_deg():
    t = time(2.0)
    bank = np.zeros((t.size, N))
    bank[:, 0] = np.linspace(math.radians(175.0), math.radians(185.0), t.size)
    bank[:, 0] = np.remainder(bank[:, 0] + math.pi, 2 * math.pi) - math.pi  # as logged: within +-180
    bank[:, 1] = bank[:, 0]
    m = metrics(synthetic(t, bank=bank), [], AF)
    assert m["max_bank_difference_neighbour_deg"] == pytest.approx(10.0, rel=1e-6)


def test_the_bank_difference_of_any_pair_is_wrapped():
    """AC4 rolls to +179.8 deg and AC8 to -179.8 deg (a departed flight): at the end they are 0.4 deg apart,
    and no pair is ever more than 180 deg apart (max - min of the wrapped banks would say 359.6)."""
    t = time(2.0)
    bank = np.zeros((t.size, N))
    bank[:, 3] = np.linspace(0.0, math.radians(179.8), t.size)
    bank[:, 7] = -bank[:, 3]
    m = metrics(synthetic(t, bank=bank), [], AF)
    assert 179.0 < m["max_bank_difference_any_deg"] <= 180.0 + 1e-9


def test_a_climb_that_reaches_its_band_at_the_end_has_not_settled():
    """A slow climb entering the +-1 m band 5 s before the log ends: a reach time, no settling time; the
    same climb 30 s earlier settles at its reach time (it stays in the band longer than the dwell)."""
    t = time(200.0)
    for t_reach, settled in ((195.0, False), (165.0, True)):
        alt = AF.design_point.altitude_m + np.minimum(t, t_reach) / t_reach * 49.0 + np.maximum(t - t_reach, 0) * 0.02
        m = metrics(synthetic(t, altitude=alt), [Command(0.0, "altitude", 50.0, relative=True)], AF)
        assert m["altitude_reach_time_s"] == pytest.approx(t_reach, abs=0.05)
        assert math.isnan(m["altitude_settling_time_s"]) != settled


# --------------------------------------------------------------------------- command tables
GOOD = """duration_s = 100.0
[[event]]
t_s = 1.0
type = "turbulence_off"

[[command]]
t_s = 30.0
type = "altitude"
value_m = 50.0
relative = true

[[command]]
t_s = 10.0
type = "pitch_step"
value_deg = 5.0
"""


def test_commands_parse_to_si_sorted_by_time():
    c = parse_commands(GOOD, "c.toml")
    assert [x.type for x in c] == ["pitch_step", "altitude"]
    assert c[0].value == pytest.approx(math.radians(5.0)) and c[0].side == "both" and c[0].line == 12
    assert c[1].relative and c[1].value == 50.0 and c[1].line == 6
    assert parse_commands("name = 'x'\n", "c.toml") == []


@pytest.mark.parametrize("table, reason", [
    ('type = "heading"\nvalue_deg = 10.0', "missing 't_s'"),
    ('t_s = 1.0\ntype = "bank"\nvalue_deg = 10.0', "unknown or missing command type 'bank'"),
    ('t_s = 1.0\ntype = "heading"\nvalue_m = 10.0', "unknown key 'value_m'"),
    ('t_s = 1.0\ntype = "heading"\nvalu_deg = 10.0', "did you mean 'value_deg'"),
    ('t_s = 1.0\ntype = "altitude"', "missing 'value_m'"),
    ('t_s = 1.0\ntype = "pitch_step"\nvalue_deg = 5.0\nside = "middle"', "'side' must be one of"),
    ('t_s = 1.0\ntype = "pitch_step"\nvalue_deg = 45.0', "<= 20"),
    ('t_s = 1.0\ntype = "heading"\nvalue_deg = 5.0\nrelative = 1', "'relative' must be true or false"),
    ('t_s = 500.0\ntype = "heading"\nvalue_deg = 5.0', "after the end of the run"),
    ('t_s = -1.0\ntype = "heading"\nvalue_deg = 5.0', "'t_s' must be >= 0"),
    ('t_s = 1.0\ntype = "speed"\nvalue_m_s = -3.0', "must be > 0 m/s"),
    ('t_s = 1.0\ntype = "altitude"\nvalue_m = "high"', "must be a finite number"),
])
def test_malformed_commands_are_refused_with_file_line_and_reason(table, reason):
    text = f"duration_s = 100.0\n\n[[command]]\nt_s = 0.0\ntype = \"speed\"\nvalue_m_s = 33.0\n\n[[command]]\n{table}\n"
    with pytest.raises(CommandError) as exc:
        parse_commands(text, "bad.toml")
    assert str(exc.value).startswith("bad.toml:8: command 2")
    assert reason in str(exc.value)


def test_load_commands_names_an_unreadable_file(tmp_path):
    with pytest.raises(CommandError, match="cannot read"):
        load_commands(tmp_path / "missing.toml")


# --------------------------------------------------------------------------- a real short run
@pytest.mark.slow
def test_write_report_of_a_short_sitl_run(tmp_path):
    """hale10 held at trim commands for 3 s through a gust on AC2: PNGs, report.md referencing them, summary.json;
    the same again through ``python -m sitl.jobs.report RUN_DIR``."""
    from sitl.executive.scenario import parse_scenario
    from sitl.executive.simulator import Simulator
    from sitl.executive.truthlog import TruthLog

    text = '[[event]]\nt_s = 0.5\ntype = "gust"\naircraft = [2]\namplitude_m_s = 6.36\nlength_m = 80.6125\n'
    scn = parse_scenario(text, "gust.toml", N, channel_names(N))
    sim = Simulator(AF, seed=0, scenario=scn)
    log = TruthLog(sim)
    trim = sim.trim.controls
    for _ in range(300):
        log.record(sim.truth, trim)
        sim.step(trim)
    log_path = log.save(tmp_path / "truth.npz")
    cmd_file = tmp_path / "scenario.toml"
    cmd_file.write_text('[[command]]\nt_s = 1.0\ntype = "heading"\nvalue_deg = 10.0\nrelative = true\n')
    run = tmp_path / "run"
    summary = write_report(run, log_path, load_commands(cmd_file), AF, "S2")
    md = (run / "report.md").read_text()
    pngs = [n for n in summary["files"] if n.endswith(".png")]
    assert {"pitch.png", "bank.png", "airspeed.png", "surfaces.png", "thrust.png", "altitude.png", "heading.png",
            "yaw_rate.png"} <= set(pngs)
    for name in pngs:
        assert (run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in md
    assert "| `max_vertical_wind_m_s` |" in md and "Sect. 3.2.2, Eq. 32" in md and "not reported" in md
    data = json.loads((run / "summary.json").read_text())
    assert "| verdict |" in md and f"**Verdict: {data['verdict']}**" in md and md.rstrip().endswith(data["verdict"])
    assert data["max_vertical_wind_m_s"] == pytest.approx(6.36, abs=0.5)  # mean over AC2's panels
    assert data["max_local_airspeed_drop_m_s"] > 0.0
    assert "stall_margin.png" in pngs and "## Local stall margin" in md and "| `max_cl_over_clmax` |" in md
    assert data["max_cl_over_clmax_aircraft"] == 2  # the gust is on AC2
    assert 0.3 < data["trim_max_cl_over_clmax"] < data["max_cl_over_clmax"]
    assert len(data["max_cl_over_clmax_per_aircraft"]) == N and 0.5 < data["max_cl_over_clmax_time_s"] <= 3.0
    assert data["commands"][0]["type"] == "heading"
    assert (run / "report.html").read_text().count("<img") == len(pngs)
    assert not list(run.glob(".*.tmp"))
    # rebuild from the run folder (log and scenario found there), no paper scenario
    assert main([str(tmp_path), "--paper", "none"]) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["commands"][0]["heading_final_error_deg"] is not None
    assert "Paper Fig. 8" not in (tmp_path / "report.md").read_text()


def test_the_verdict_column_judges_the_paper_bounds_and_the_design_limits():
    """The demo's 1.51 m/s local airspeed drop (limit 1.198) fails and is named in the one-line verdict; a
    metric not computed is 'n/a', not a pass; S3 judges the bank against the paper's 1 deg."""
    from sitl.jobs.report.page import bounds_for, verdict_line, verdicts

    summary = {"max_local_airspeed_drop_m_s": 1.51, "max_cl_over_clmax": 0.8, "max_yaw_rate_deg_s": 0.5,
               "max_abs_bank_main_deg": 1.5, "max_abs_bank_deg": 1.5}
    v = verdicts(summary, bounds_for(None))
    assert v["max_local_airspeed_drop_m_s"]["pass"] is False and v["max_yaw_rate_deg_s"]["pass"] is True
    assert v["max_abs_bank_main_deg"]["pass"] is True  # within BANK_LIM, 2.1 deg
    line = verdict_line(v)
    assert line.startswith("FAIL: 3 of 4") and "max_local_airspeed_drop_m_s 1.51 (limit <= 1.198)" in line
    v3 = verdicts(dict(summary, max_local_airspeed_drop_m_s=1.0, heading_reach_time_s=float("nan")), bounds_for("S3"))
    assert v3["max_abs_bank_deg"]["pass"] is False and v3["heading_reach_time_s"]["pass"] is None
    assert verdict_line(v3).startswith("FAIL: 4 of 5 bounds met (1 not computed)")
    ok = verdicts(dict(summary, max_local_airspeed_drop_m_s=1.0), bounds_for(None))
    assert metrics(synthetic(time(1.0)), [], AF)["max_abs_bank_main_deg"] == 0.0
    assert verdict_line(ok) == "PASS: 4 of 4 bounds met"


def test_the_fly_progress_bar_follows_simulated_time_and_counts_commands(capsys):
    """mba fly's bar: the simulated time read from the clock, the commands done in its postfix, the lines
    above it on stderr; disabled (--json) it prints nothing."""
    from sitl.jobs.fly import Progress

    clock = {"t": 0.0}
    p = Progress(100.0, 2, enabled=True, period_s=0.01).start(lambda: clock["t"])
    clock["t"] = 42.0
    p.command("t = 20 s: heading change +30 deg: accepted")
    p.close()
    assert p.bar.n == pytest.approx(42.0) and p.done == 1
    err = capsys.readouterr()
    assert "heading change +30 deg" in err.err and "commands 1/2" in err.err and err.out == ""
    q = Progress(100.0, 1, enabled=False).start(lambda: 10.0)
    q.command("silent")
    q.close()
    assert capsys.readouterr() == ("", "")
