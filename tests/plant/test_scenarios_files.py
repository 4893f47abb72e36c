"""The reference scenario files S1..S5 and the demonstration mission: the SITL part loads through
sitl.executive.scenario, the ground-station part through sitl.jobs.report.load_commands, and they say what the design
basis (Sect. 5) and the paper ask for."""

import math
from pathlib import Path

import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.channels import channel_names
from sitl.executive import scenario as sc
from sitl.jobs.report import load_commands

FOLDER = Path(__file__).resolve().parents[2] / "params" / "scenarios"
NAMES = ["S1", "S2", "S3", "S4", "S5", "demo"]
AF = load_airframe("hale10")


def sitl_scenario(name):
    path = FOLDER / f"{name}.toml"
    try:
        return sc.load_scenario(path, AF.n, channel_names(AF.n))
    except sc.ScenarioError as exc:
        if "unknown key 'command'" in str(exc):
            pytest.fail("sitl/executive/scenario.py must accept the [[command]] tables of the ground station: "
                        f"add 'command' to _TOP_KEYS ({exc})")
        raise


@pytest.mark.parametrize("name", NAMES)
def test_every_file_loads_through_sitl_scenario_and_load_commands(name):
    s = sitl_scenario(name)
    cmds = load_commands(FOLDER / f"{name}.toml")
    assert s.duration_s and s.duration_s > 0
    assert all(0 <= e.t_s <= s.duration_s for e in s.events)
    assert all(0 <= c.t_s <= s.duration_s for c in cmds)
    # the autopilot engages about 10 s after the start: nothing happens before 20 s
    assert all(e.t_s >= 20.0 for e in s.events) and all(c.t_s >= 20.0 for c in cmds)
    assert s.seed is not None


def test_s1_pitch_step_of_5_deg_on_both_sides():
    (c,) = load_commands(FOLDER / "S1.toml")
    assert (c.type, c.side) == ("pitch_step", "both")
    assert c.value == pytest.approx(math.radians(5.0))
    assert sitl_scenario("S1").events == ()
    assert sitl_scenario("S1").duration_s - c.t_s >= 40.0  # paper: steady within 20 s


def test_s2_gust_on_ac2_only_25_chords_at_6_36():
    (e,) = sitl_scenario("S2").events
    assert e.type == "gust"
    assert e.params["aircraft"] == (1,)  # 0-based AC2
    assert e.params["amplitude_m_s"] == pytest.approx(6.36)
    assert e.params["length_m"] == pytest.approx(25.0 * AF.wing.chord_m)
    assert e.params["direction_ned"] == (0.0, 0.0, -1.0)
    assert load_commands(FOLDER / "S2.toml") == []


def test_s3_heading_95_deg_and_s4_altitude_50_m():
    (h,) = load_commands(FOLDER / "S3.toml")
    assert (h.type, h.relative) == ("heading", True) and h.value == pytest.approx(math.radians(95.0))
    assert sitl_scenario("S3").duration_s - h.t_s >= 200.0  # paper: about 160 s
    (a,) = load_commands(FOLDER / "S4.toml")
    assert (a.type, a.relative, a.value) == ("altitude", True, 50.0)


def test_s5_ten_minutes_of_dryden_turbulence_that_is_not_zero_at_20_km():
    from sitl.models.wind import intensity

    on, off = sitl_scenario("S5").events
    assert (on.type, off.type) == ("turbulence_on", "turbulence_off")
    level = on.params["level"]
    sigma = intensity(AF.design_point.altitude_m, level) if isinstance(level, str) else level
    assert intensity(AF.design_point.altitude_m, "moderate") < sigma <= intensity(AF.design_point.altitude_m, "severe")
    assert off.t_s - on.t_s == pytest.approx(600.0)
    assert load_commands(FOLDER / "S5.toml") == []


def test_demo_is_a_heading_change_then_an_altitude_change():
    h, a = load_commands(FOLDER / "demo.toml")
    assert (h.type, a.type) == ("heading", "altitude") and h.t_s < a.t_s
    assert sitl_scenario("demo").events == ()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S2", "S5"])
def test_the_simulator_takes_the_wind_scenarios(name):
    from sitl.executive.simulator import Simulator

    sim = Simulator(AF, seed=0, scenario=sitl_scenario(name))
    assert sim.wind.gusts or sim.wind.turbulence is not None
