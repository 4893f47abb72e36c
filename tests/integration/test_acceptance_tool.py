"""tools/acceptance.py without flights: the pass/fail logic on synthetic metrics, the truth-log helpers on
synthetic histories, and every scenario file the tool names (they parse; the gusts hit the right aircraft)."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.channels import channel_names
from sitl.executive.scenario import load_scenario
from sitl.jobs.report import load_commands

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("acceptance_tool", ROOT / "tools" / "acceptance.py")
acc = importlib.util.module_from_spec(_spec)
sys.modules["acceptance_tool"] = acc  # its dataclasses look their module up
_spec.loader.exec_module(acc)

ALL = [(af, case) for af in ("hale10", "demo3") for case in acc.cases_for(af)]


def status(rows, name):
    """Status of the first row whose check starts with ``name``."""
    return next(r["status"] for r in rows if r["check"].startswith(name))


# --------------------------------------------------------------------------- scenario files
@pytest.mark.parametrize("airframe,case", ALL)
def test_every_scenario_file_the_tool_names_parses(airframe, case):
    af = load_airframe(airframe)
    path = acc.scenario_file(airframe, case)
    assert path.is_file(), path
    s = load_scenario(path, af.n, channel_names(af.n))
    cmds = load_commands(path)
    assert s.duration_s and s.seed is not None
    assert all(20.0 <= e.t_s <= s.duration_s for e in s.events) and all(20.0 <= c.t_s < s.duration_s for c in cmds)
    assert acc.CASES[case].quick_duration_s < s.duration_s


@pytest.mark.parametrize("airframe,case,aircraft", [
    ("hale10", "S2", (1,)), ("hale10", "S2_AC1", (0,)), ("hale10", "S2_AC5", (4,)),
    ("demo3", "S2", (1,)), ("demo3", "S2_AC1", (0,)), ("demo3", "S2_AC3", (2,))])
def test_gusts_hit_the_right_aircraft_with_the_scaled_size(airframe, case, aircraft):
    af = load_airframe(airframe)
    s = load_scenario(acc.scenario_file(airframe, case), af.n, channel_names(af.n))
    (e,) = s.events
    assert e.type == "gust" and e.params["aircraft"] == aircraft  # 0-based
    assert e.params["direction_ned"] == (0.0, 0.0, -1.0)
    assert e.params["length_m"] == pytest.approx(25.0 * af.wing.chord_m)
    assert e.params["amplitude_m_s"] == pytest.approx(6.36 * af.design_point.airspeed_m_s / 33.15, abs=1e-3)
    assert af.root_index == (4 if airframe == "hale10" else 1)  # S2_AC5 / demo3 S2: the root


def test_demo3_has_its_own_gusts_and_turbulence_and_shares_the_rest():
    for case in ("S2", "S2_AC1", "S2_AC3", "S5_1p5"):
        assert acc.scenario_file("demo3", case).parent.name == "demo3"
    for case in ("S1", "S3", "S3_reversal"):
        assert acc.scenario_file("demo3", case) == acc.scenario_file("hale10", case)
    af = load_airframe("demo3")
    on = load_scenario(acc.scenario_file("demo3", "S5_1p5"), af.n, channel_names(af.n)).events[0]
    assert on.params["level"] == pytest.approx(1.5 * 14.0 / 33.15, abs=1e-3)


def test_reversal_goes_to_60_deg_on_the_other_side_of_the_original_heading():
    c1, c2 = load_commands(acc.scenario_file("hale10", "S3_reversal"))
    assert c1.relative and c2.relative and c1.t_s < c2.t_s
    assert math.degrees(c1.value) == pytest.approx(60.0)
    assert math.degrees(c1.value + c2.value) == pytest.approx(-60.0)  # relative commands add up (sitl/jobs/fly.py)
    af = load_airframe("hale10")
    s5 = load_scenario(acc.scenario_file("hale10", "S5_1p5"), af.n, channel_names(af.n))
    assert s5.events[0].params["level"] == 1.5 and s5.events[1].t_s - s5.events[0].t_s == 600.0


# --------------------------------------------------------------------------- judge on synthetic metrics
BASE = {"planned_s": 1000.0, "flown_s": 1000.0, "departed": False}


def test_s1_pass_and_fail():
    good = dict(BASE, command_t_s=20.0, pitch_settling_time_s=15.0, max_bank_difference_deg=0.4,
                time_thrust_saturated_s=12.0)
    rows = acc.judge("S1", good)
    assert acc.verdict(rows) == "PASS" and status(rows, "thrust") == "INFO"  # saturation allowed
    assert acc.verdict(acc.judge("S1", dict(good, pitch_settling_time_s=25.0))) == "FAIL"
    assert acc.verdict(acc.judge("S1", dict(good, pitch_settling_time_s=math.nan))) == "FAIL"  # never steady
    assert acc.verdict(acc.judge("S1", dict(good, max_bank_difference_deg=1.01))) == "FAIL"


def test_s2_limits_and_departure_fail_with_its_time():
    good = dict(BASE, gust_end_t_s=22.4, max_bank_difference_deg=5.9, bank_recovery_s=29.0,
                max_time_surface_at_limit_s=1.5)
    assert acc.verdict(acc.judge("S2", good)) == "PASS"
    assert status(acc.judge("S2", dict(good, max_bank_difference_deg=6.2)), "bank difference") == "FAIL"
    assert status(acc.judge("S2", dict(good, bank_recovery_s=31.0)), "bank difference <") == "FAIL"
    assert status(acc.judge("S2", dict(good, max_time_surface_at_limit_s=2.5)), "surface") == "FAIL"
    dep = acc.judge("S2", dict(good, departed=True, departure_time_s=31.25, departure_reason="exit 3",
                               flown_s=31.25, bank_recovery_s=math.nan, max_bank_difference_deg=120.0))
    assert acc.verdict(dep) == "FAIL"
    assert dep[0]["check"] == "no departure" and dep[0]["status"] == "FAIL" and dep[0]["value"] == 31.25
    assert "31.25" in dep[0]["note"]
    assert status(dep, "bank difference <") == "FAIL"  # its window was not flown, whatever the short log says
    assert acc.verdict(acc.judge("S2", dict(good, flown_s=40.0, bank_recovery_s=1.0))) == "FAIL"  # stopped early
    assert "31.25" in acc.table([{"case": "S2", "what": "x", "duration_s": 80.0, "checks": dep, "result": "FAIL"}])


def test_s3_and_reversal():
    good = dict(BASE, command_t_s=[20.0], heading_settling_s=150.0, heading_overshoot_deg=2.0,
                max_yaw_rate_deg_s=0.6, max_local_airspeed_drop_m_s=1.1)
    assert acc.verdict(acc.judge("S3", good)) == "PASS"
    for key, bad in (("heading_settling_s", 161.0), ("heading_overshoot_deg", 3.5), ("max_yaw_rate_deg_s", 0.65),
                     ("max_local_airspeed_drop_m_s", 1.2), ("heading_settling_s", math.nan)):
        assert acc.verdict(acc.judge("S3", dict(good, **{key: bad}))) == "FAIL", key
    rev = dict(good, command_t_s=[20.0, 60.0], reversal_lag_s=4.0, abs_final_heading_error_deg=1.0)
    assert acc.verdict(acc.judge("S3_reversal", rev)) == "PASS"
    assert acc.verdict(acc.judge("S3_reversal", dict(rev, reversal_lag_s=12.0))) == "FAIL"
    assert acc.verdict(acc.judge("S3_reversal", dict(rev, reversal_lag_s=math.nan))) == "FAIL"  # never turned back


def test_s5_limits():
    good = dict(BASE, max_bank_difference_turbulence_deg=4.0, max_altitude_deviation_m=29.0,
                max_heading_deviation_deg=4.9, turbulence_s=600.0)
    assert acc.verdict(acc.judge("S5", good)) == "PASS"
    for key, bad in (("max_bank_difference_turbulence_deg", 5.1), ("max_altitude_deviation_m", 31.0),
                     ("max_heading_deviation_deg", 5.5)):
        assert acc.verdict(acc.judge("S5", dict(good, **{key: bad}))) == "FAIL", key


def test_quick_runs_skip_windows_not_flown_but_never_pass_them():
    short = dict(BASE, planned_s=50.0, flown_s=50.0, command_t_s=[20.0], heading_settling_s=math.nan,
                 heading_overshoot_deg=0.0, max_yaw_rate_deg_s=0.5, max_local_airspeed_drop_m_s=0.3)
    rows = acc.judge("S3", short)
    assert status(rows, "within") == "SKIP" and status(rows, "yaw rate") == "PASS"
    assert acc.verdict(rows) == "SKIP"
    rows = acc.judge("S3", dict(short, departed=True, departure_time_s=40.0))
    assert acc.verdict(rows) == "FAIL" and status(rows, "within") == "FAIL"


# --------------------------------------------------------------------------- truth-log helpers
def test_bank_difference_is_wrapped_and_from_trim():
    k = 5
    euler = np.zeros((k, 3, 3))
    euler[:, :, 0] = np.radians([10.0, 10.0, 10.0])  # trim bank is not a difference
    euler[-1, 2, 0] = np.radians(10.0 + 4.0)
    euler[-1, 0, 0] = np.radians(10.0 - 1.0)
    bd = acc.bank_difference_history(euler)
    assert bd[:-1] == pytest.approx(0.0) and bd[-1] == pytest.approx(5.0)
    # a bank through +-180 deg (unwrapped in time) and a difference of 350 deg wraps to 10 deg
    e = np.zeros((3, 2, 3))
    e[:, 0, 0] = np.radians([170.0, 179.0, -175.0])
    e[:, 1, 0] = np.radians([170.0, 179.0, 175.0])
    assert acc.bank_difference_history(e)[-1] == pytest.approx(10.0)


def test_surface_time_at_limit_per_channel_and_thrust_ignored():
    t = np.arange(0.0, 5.01, 0.01)
    names = ["flap_left_1", "elevator_1", "thrust_1"]
    c = np.zeros((t.size, 3))
    c[:, 2] = 100.0
    c[(t >= 1.0) & (t < 2.5), 0] = math.radians(20.0)
    c[(t >= 3.0) & (t < 3.5), 1] = -math.radians(20.0)
    c[(t >= 4.0) & (t < 4.5), 0] = -math.radians(20.0)
    s, ch = acc.time_at_limit_per_channel(t, c, names, 20.0)
    assert ch == "flap_left_1" and s == pytest.approx(2.0, abs=0.02)


def test_band_settling_and_json_is_strict():
    t = np.arange(0.0, 100.0, 1.0)
    err = np.where(t < 50, 10.0, np.where(t < 60, 1.0, np.where(t < 62, 3.0, 0.5)))
    settle, reach = acc._band_settling(t, err, 2.0, 20.0)
    assert settle == pytest.approx(42.0) and reach == pytest.approx(30.0)
    assert math.isnan(acc._band_settling(t, np.full(t.size, 5.0), 2.0, 0.0)[0])
    assert acc._jsonable({"a": [math.nan, math.inf, np.float64(1.5)]}) == {"a": [None, "inf", 1.5]}


def test_acceptance_json_is_written_atomically(tmp_path):
    acc.write_json(tmp_path / "acceptance.json", {"x": math.nan})
    assert (tmp_path / "acceptance.json").read_text().strip().startswith("{")
    assert [p.name for p in tmp_path.iterdir()] == ["acceptance.json"]  # no temporary file left


def test_bank_differences_are_the_papers_against_the_main_aircraft():
    """Neighbours of the main aircraft banked +3 and -3 deg: dPhi_i of Eq. 18 is 3 deg, any pair 6 deg;
    wrapped across +-180 deg."""
    euler = np.zeros((2, 3, 3))
    euler[1, :, 0] = np.radians([3.0, 0.0, -3.0])
    assert acc.shape_difference_history(euler, 1)[1] == pytest.approx(3.0)
    assert acc.bank_difference_history(euler)[1] == pytest.approx(6.0)
    euler[:, :, 0] += np.radians(178.0)
    assert acc.shape_difference_history(euler, 1)[1] == pytest.approx(3.0)
