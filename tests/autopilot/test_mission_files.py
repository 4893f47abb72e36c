"""Missions and QGC WPL 110 files: the examples, round trips, validation, errors naming file and line."""

import math
from pathlib import Path

import pytest

from autopilot.interface.mavlink import dialect as d
from autopilot.mission import Mission, MissionError, MissionItem, validate_item

MISSIONS = Path(__file__).resolve().parents[2] / "params" / "missions"
HEADER = "QGC WPL 110\n"
HOME = "0\t1\t0\t16\t0\t0\t0\t0\t40.0\t0.0\t20000\t1\n"


def write(tmp_path, text, name="m.waypoints"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.waypoints")), ids=lambda p: p.name)
def test_example_missions_load_validate_and_write_back_identically(path, tmp_path):
    mission = Mission.read_wpl(path)
    assert mission.flyable and mission.start_seq == 1 and mission.current == 0
    assert mission[0].command == d.MAV_CMD_NAV_WAYPOINT and mission[0].frame == d.MAV_FRAME_GLOBAL
    assert all(it.seq == i for i, it in enumerate(mission))
    out = tmp_path / path.name
    mission.write_wpl(out)
    assert out.read_text() == path.read_text()
    assert Mission.read_wpl(out) == mission


def test_square_example_contents():
    m = Mission.read_wpl(MISSIONS / "square_20km.waypoints")
    assert len(m) == 9 and m.total == 8
    assert (m[3].x, m[3].y, m[3].z) == (401800000, 2345000, 20000.0)
    assert m[3].lat_deg == pytest.approx(40.18) and not m[3].relative_alt
    assert m[1].command == d.MAV_CMD_DO_CHANGE_SPEED and m[1].param2 == pytest.approx(33.15)
    assert m[6].command == d.MAV_CMD_DO_JUMP and int(m[6].param1) == 2
    assert [it.is_nav for it in m] == [True, False, True, True, True, True, False, True, True]


def test_mavproxy_style_file_with_spaces_comments_and_eight_decimals(tmp_path):
    text = ("QGC WPL 110\n# saved by MAVProxy\n\n"
            "0 1 0 16 0.000000 0.000000 0.000000 0.000000 -35.36326100 149.16523000 584.090000 1\n"
            "1\t0\t3\t22\t15.000000\t0.000000\t0.000000\t0.000000\t-35.36126100\t149.16523000\t40.0\t1\n")
    path = write(tmp_path, text)
    with pytest.raises(MissionError, match=r"m\.waypoints:5: item 1: command NAV_TAKEOFF not supported") as e:
        Mission.read_wpl(path)
    assert e.value.result == d.MAV_MISSION_UNSUPPORTED
    path = write(tmp_path, text.replace("\t22\t15.000000", "\t16\t15.000000"))
    m = Mission.read_wpl(path)
    assert (m[0].x, m[0].y) == (-353632610, 1491652300) and m[0].z == pytest.approx(584.09)
    assert m[1].relative_alt and m[1].param1 == 15.0 and m[1].z == 40.0
    m.write_wpl(tmp_path / "again.waypoints")
    assert Mission.read_wpl(tmp_path / "again.waypoints") == m
    assert "\t-35.3632610\t149.1652300\t" in (tmp_path / "again.waypoints").read_text()


@pytest.mark.parametrize("body, line, words", [
    ("", 1, "empty file"),
    ("QGC WPL 100\n", 1, "expected the header"),
    (HEADER + HOME + "1\t0\t0\t16\t0\t0\t0\n", 3, "expected 12 fields"),
    (HEADER + HOME + "1\t0\t0\t16\t0\t0\tabc\t0\t40.1\t0\t20000\t1\n", 3, "param3 'abc' not a number"),
    (HEADER + HOME + "2\t0\t0\t16\t0\t0\t0\t0\t40.1\t0\t20000\t1\n", 3, "index 2 out of order, expected 1"),
    (HEADER + HOME + "1\t0\t0\t16\t0\t0\t0\t0\t40.1\t0\t20000\t7\n", 3, "autocontinue 7 outside 0..1"),
    (HEADER + HOME + "# note\n1\t0\t0\t16\t0\t0\t0\t0\t95.5\t0\t20000\t1\n", 4, "latitude 95.5 outside +-90 deg"),
    (HEADER + HOME + "1\t0\t0\t16\t0\t0\t0\t0\t40.1\tnan\t20000\t1\n", 3, "y/longitude not finite"),
    (HEADER + HOME + "1\t0\t1\t16\t0\t0\t0\t0\t40.1\t0\t20000\t1\n", 3, "frame 1 not supported"),
    (HEADER + HOME + "1\t0\t0\t16\t0\t0\t0\t0\t40.1\t0\tinf\t1\n", 3, "altitude not finite"),
    (HEADER + HOME + "1\t0\t0\t16\t0\t0\t0\t0\t40.1\t0\t20000\t1\n2\t0\t2\t177\t9\t1\t0\t0\t0\t0\t0\t1\n",
     4, "jump target 9 beyond the last item 2"),
    (HEADER + HOME + "1\t0\t2\t177\t0\t1\t0\t0\t0\t0\t0\t1\n", 3, "jump to the home item"),
])
def test_file_errors_name_the_file_the_line_and_the_reason(tmp_path, body, line, words):
    path = write(tmp_path, body, "bad.waypoints")
    with pytest.raises(MissionError) as e:
        Mission.read_wpl(path)
    assert str(e.value).startswith(f"{path}:{line}: ") and words in str(e.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(MissionError, match=r"nothing\.waypoints: cannot read"):
        Mission.read_wpl(tmp_path / "nothing.waypoints")


def test_write_is_atomic_and_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "keep.waypoints"
    m = Mission.read_wpl(MISSIONS / "square_20km.waypoints")
    m.write_wpl(path)
    before = path.read_text()
    monkeypatch.setattr(Mission, "format_wpl", lambda self: (_ for _ in ()).throw(RuntimeError("disk")))
    with pytest.raises(RuntimeError):
        Mission([]).write_wpl(path)
    assert path.read_text() == before and [p.name for p in tmp_path.iterdir()] == ["keep.waypoints"]


def test_header_only_file_is_an_empty_mission_and_current_is_written(tmp_path):
    m = Mission.read_wpl(write(tmp_path, HEADER))
    assert len(m) == 0 and not m.flyable and m.total == 65535
    m = Mission.read_wpl(MISSIONS / "square_20km.waypoints")
    m.set_current(4)
    lines = m.format_wpl().splitlines()
    assert [ln.split("\t")[1] for ln in lines[1:]] == ["0", "0", "0", "0", "1", "0", "0", "0", "0"]
    with pytest.raises(MissionError, match="no item 9"):
        m.set_current(9)
    assert m.current == 4


def test_item_validation_rules():
    ok = MissionItem(1, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, d.MAV_CMD_NAV_WAYPOINT, param4=math.nan,
                     x=400000000, y=0, z=100.0)
    validate_item(ok)                                          # NaN yaw (MAVSDK, QGC): ignored
    with pytest.raises(MissionError, match="param4 infinite"):
        validate_item(MissionItem(1, 0, 16, param4=math.inf, x=400000000, z=1.0))
    with pytest.raises(MissionError, match="turns 0 not positive") as e:
        validate_item(MissionItem(1, 0, d.MAV_CMD_NAV_LOITER_TURNS, param1=0.0, x=1, z=1.0))
    assert e.value.result == d.MAV_MISSION_INVALID_PARAM1
    rtl = MissionItem(2, d.MAV_FRAME_MISSION, d.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    validate_item(rtl)
    with pytest.raises(MissionError, match="frame 1 not supported") as e:
        validate_item(MissionItem(2, d.MAV_FRAME_LOCAL_NED, d.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    assert e.value.result == d.MAV_MISSION_UNSUPPORTED_FRAME
    speed = MissionItem(3, d.MAV_FRAME_MISSION, d.MAV_CMD_DO_CHANGE_SPEED, param1=0, param2=40.0)
    validate_item(speed)
    with pytest.raises(MissionError, match="outside 30..36"):
        validate_item(speed, speed_range_m_s=(30.0, 36.0))
    validate_item(MissionItem(3, 2, d.MAV_CMD_DO_CHANGE_SPEED, param1=0, param2=-1.0), (30.0, 36.0))
    with pytest.raises(MissionError, match="not positive"):
        validate_item(MissionItem(3, 2, d.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=0.0))
    with pytest.raises(MissionError, match="repeat count 1.5"):
        validate_item(MissionItem(3, 2, d.MAV_CMD_DO_JUMP, param1=1, param2=1.5))
    with pytest.raises(MissionError, match="not a flight plan") as e:
        validate_item(MissionItem(0, 0, 16, mission_type=d.MAV_MISSION_TYPE_FENCE))
    assert e.value.result == d.MAV_MISSION_UNSUPPORTED
    with pytest.raises(MissionError, match="jump to itself"):
        Mission([MissionItem(0, 0, 16, z=1.0), MissionItem(1, 2, d.MAV_CMD_DO_JUMP, param1=1, param2=1)])
    # without a home item every item is flown and a jump to 0 is fine
    bare = Mission([MissionItem(0, 0, 16, z=1.0), MissionItem(1, 2, d.MAV_CMD_DO_JUMP, param1=0, param2=-1)],
                   home_item=False)
    assert bare.start_seq == 0 and bare.total == 2


def test_legacy_item_conversion_and_home_replacement():
    it = MissionItem(1, d.MAV_FRAME_GLOBAL, 16, x=401234567, y=-1234567, z=20000.0)
    legacy = it.to_item(1, 1)
    assert legacy.x == pytest.approx(40.1234567) and legacy.y == pytest.approx(-0.1234567)
    assert MissionItem.from_message(legacy) == it
    wire = d.MAVLink(None).parse_buffer(legacy.pack(d.MAVLink(None, srcSystem=255, srcComponent=190)))[0]
    back = MissionItem.from_message(wire)                      # float32 on the wire: ~0.4 m
    assert abs(back.x - it.x) < 50 and abs(back.y - it.y) < 50
    m = Mission.read_wpl(MISSIONS / "square_20km.waypoints").with_home(401000000, 1000000, 19000.0)
    assert (m[0].x, m[0].y, m[0].z) == (401000000, 1000000, 19000.0) and len(m) == 9
    with pytest.raises(MissionError):
        Mission([], home_item=False).with_home(0, 0, 0.0)
