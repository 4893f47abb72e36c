"""Scenario files: valid ones convert to SI, malformed ones are refused with file, line and reason."""

import math

import pytest

from autopilot.interface.channels import channel_names
from sitl.executive.scenario import ScenarioError, parse_scenario

GOOD = """name = "test"
duration_s = 60.0
[wind]
east_m_s = 5.0

[[event]]
t_s = 10.0
type = "gust"
aircraft = [2]
amplitude_m_s = 6.36
length_m = 80.6

[[event]]
t_s = 5.0
type = "actuator_stuck"
channel = "elevator_3"
value_deg = 2.0

[[event]]
t_s = 20.0
type = "sensor_bias"
sensor = "gyro"
aircraft = 4
value = [0.01, 0.0, 0.0]
"""


def parse(text):
    return parse_scenario(text, "scn.toml", 10, channel_names(10))


def test_valid_scenario_converts_to_si_and_sorts_events():
    s = parse(GOOD)
    assert s.duration_s == 60.0 and s.steady_wind_ned_m_s == (0.0, 5.0, 0.0)
    assert [e.type for e in s.events] == ["actuator_stuck", "gust", "sensor_bias"]
    gust = s.events[1]
    assert gust.params["aircraft"] == (1,) and gust.params["direction_ned"] == (0.0, 0.0, -1.0)
    assert s.events[0].params["value_rad"] == pytest.approx(math.radians(2.0))
    assert s.events[2].params["aircraft"] == 3
    assert gust.line == 6


@pytest.mark.parametrize("change, line, reason", [
    (("amplitude_m_s = 6.36", "amplitud_m_s = 6.36"), 6, "unknown key 'amplitud_m_s'"),
    (("amplitude_m_s = 6.36", "amplitude_m_s = -1"), 6, "must be > 0"),
    (('type = "gust"', 'type = "gusty"'), 6, "unknown or missing event type"),
    (("aircraft = [2]", "aircraft = [11]"), 6, "1..10"),
    (('channel = "elevator_3"', 'channel = "elevator_33"'), 13, "unknown channel"),
    (('sensor = "gyro"', 'sensor = "lidar"'), 19, "'sensor' must be one of"),
    (("t_s = 20.0", "t_s = -3"), 19, "must be >= 0"),
    (("duration_s = 60.0", "duration = 60.0"), 2, "unknown key 'duration'"),
    (("length_m = 80.6", "length_m = nan"), 6, "finite number"),
])
def test_malformed_scenarios_are_refused_with_file_line_and_reason(change, line, reason):
    bad = GOOD.replace(*change)
    assert bad != GOOD
    with pytest.raises(ScenarioError) as err:
        parse(bad)
    msg = str(err.value)
    assert msg.startswith(f"scn.toml:{line}")
    assert reason in msg


def test_toml_syntax_error_is_refused():
    with pytest.raises(ScenarioError, match="scn.toml: not valid TOML"):
        parse(GOOD + "\n[[event]\n")
