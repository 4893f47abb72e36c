"""The ground-station interface of a flying vehicle, driven by a scripted pymavlink ground station.

One lockstep hale10 flight (tests/helpers/flight_harness.py) serves the tests of this module in order, as
ArduPilot's autotest flies many checks in one SITL: parameters listed, set and refused; a mission
uploaded and downloaded; modes changed; an altitude command followed; commands refused with the right
MAV_RESULT and no change; the ground-station port fuzzed while flying; heartbeat loss and its failsafe.
"""

from __future__ import annotations

import math
import time

import pytest

from autopilot.interface.mavlink import dialect as d
from autopilot.mission import Mission, MissionItem
from autopilot.params import DEFINITIONS
from sitl.jobs.autotest import CommandRefused

from flight_harness import flying_with_gcs

pytestmark = pytest.mark.slow  # in-process flights with a ground station



@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    state = tmp_path_factory.mktemp("state")
    yield from flying_with_gcs(state, tlog=state / "gcs.tlog")


def test_heartbeat_says_fixed_wing_in_cruise_and_armed(flight):
    f, gcs = flight
    hb = gcs.wait_message("HEARTBEAT", 5.0)
    assert hb.type == d.MAV_TYPE_FIXED_WING and hb.autopilot == d.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 7  # CRUISE
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    gcs.run_cmd(d.MAV_CMD_REQUEST_MESSAGE, d.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ver = gcs.wait_message("AUTOPILOT_VERSION", 5.0)
    for bit in (d.MAV_PROTOCOL_CAPABILITY_MISSION_INT, d.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                d.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, d.MAV_PROTOCOL_CAPABILITY_MAVLINK2):
        assert ver.capabilities & bit
    assert not ver.capabilities & d.MAV_PROTOCOL_CAPABILITY_FTP  # nothing claimed that is not there


def test_telemetry_streams_arrive(flight):
    f, gcs = flight
    for kind in ("SYS_STATUS", "SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "VFR_HUD",
                 "NAV_CONTROLLER_OUTPUT", "EXTENDED_SYS_STATE", "MBA_FORMATION_SHAPE", "MBA_LOOP_TIMING",
                 "MISSION_CURRENT", "HOME_POSITION"):
        gcs.wait_message(kind, 12.0)
    ports = set()
    for _ in range(8):
        ports.add(gcs.wait_message("SERVO_OUTPUT_RAW", 5.0).port)
    assert ports == {0, 1, 2, 3}  # 50 channels, 16 per message
    shape = gcs.wait_message("MBA_FORMATION_SHAPE", 2.0)
    assert shape.count == 9 and 30.0 < shape.min_airspeed < 36.0
    truth = f.truth()
    pos = gcs.wait_message("GLOBAL_POSITION_INT", 2.0)
    assert abs(pos.alt / 1e3 - truth["alt_m"]) < 5.0  # the estimate agrees with the truth


def test_parameters_are_listed_set_and_refused(flight):
    f, gcs = flight
    params = gcs.fetch_parameters()
    assert set(params) == {p.name for p in DEFINITIONS}
    assert gcs.set_parameter("WP_RADIUS", 250.0) == 250.0
    assert f.vehicle.params["WP_RADIUS"] == 250.0
    start = len(gcs.statustexts)
    assert gcs.set_parameter("WP_RADIUS", 1e9) == 250.0  # out of range: the old value echoed
    gcs.wait("refusal statustext", lambda g: len(g.statustexts) > start, 10.0)
    assert "WP_RADIUS" in " ".join(gcs.statustexts[start:])
    assert gcs.set_parameter("WP_RADIUS", math.nan) == 250.0
    assert f.vehicle.params["WP_RADIUS"] == 250.0


def _square(lat0: float, lon0: float, alt: float) -> list:
    home = MissionItem(0, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                       int(lat0 * 1e7), int(lon0 * 1e7), alt)
    items = [home]
    for i, (dn, de) in enumerate(((0.1, 0.0), (0.1, 0.1), (0.0, 0.1)), start=1):
        items.append(MissionItem(i, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                 int((lat0 + dn) * 1e7), int((lon0 + de) * 1e7), alt))
    items.append(MissionItem(4, d.MAV_FRAME_MISSION, d.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 0, 0, 0, 0, 0, 0, 0))
    return items


def test_mission_upload_and_download(flight):
    f, gcs = flight
    pos = gcs.wait_message("GLOBAL_POSITION_INT", 5.0)
    items = _square(pos.lat / 1e7, pos.lon / 1e7, pos.alt / 1e3)
    gcs.upload_mission(items)
    got = gcs.download_mission()
    assert [(m.seq, m.command, m.x, m.y) for m in got] == [(i.seq, i.command, i.x, i.y) for i in items]
    assert f.vehicle.mission.total == 4
    bad = list(items)
    bad[2] = MissionItem(2, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 950000000, 0, 20000.0)
    with pytest.raises(CommandRefused):
        gcs.upload_mission(bad)  # latitude 95 deg: refused, the old mission kept
    assert [m.x for m in Mission(f.vehicle.mission.items).items] == [i.x for i in items]


def test_auto_flies_the_mission_to_its_first_waypoint(flight):
    f, gcs = flight
    pos = gcs.wait_message("GLOBAL_POSITION_INT", 5.0)
    lat, lon, alt = pos.lat / 1e7, pos.lon / 1e7, pos.alt / 1e3
    items = [MissionItem(0, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, int(lat * 1e7),
                         int(lon * 1e7), alt)]
    for seq, (dn, de) in enumerate(((0.015, 0.0), (0.03, 0.02)), start=1):  # 1.7 km ahead, then a turn
        items.append(MissionItem(seq, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                 int((lat + dn) * 1e7), int((lon + de) * 1e7), alt))
    gcs.upload_mission(items)
    gcs.change_mode("AUTO")
    reached = gcs.wait_message("MISSION_ITEM_REACHED", 150.0, lambda m: m.seq == 1)
    assert reached.seq == 1 and f.vehicle.modes.mode == 10
    gcs.change_mode("CRUISE")


def test_refused_commands_change_nothing(flight):
    f, gcs = flight
    mode = f.vehicle.modes.mode
    target = f.vehicle.modes.altitude_target_m
    cases = [
        (d.MAV_CMD_DO_CHANGE_ALTITUDE, (math.nan, 0), d.MAV_RESULT_DENIED),
        (d.MAV_CMD_DO_CHANGE_ALTITUDE, (1e7, 0), d.MAV_RESULT_DENIED),
        (d.MAV_CMD_DO_SET_MODE, (1, 3), d.MAV_RESULT_DENIED),  # 3 is no mode of this vehicle
        (d.MAV_CMD_DO_SET_MODE, (0, 7), d.MAV_RESULT_DENIED),  # no CUSTOM_MODE_ENABLED flag
        (d.MAV_CMD_GUIDED_CHANGE_HEADING, (1, 400), d.MAV_RESULT_DENIED),
        (d.MAV_CMD_DO_CHANGE_SPEED, (0, 500), d.MAV_RESULT_DENIED),
        (d.MAV_CMD_COMPONENT_ARM_DISARM, (0, 0), d.MAV_RESULT_DENIED),  # disarm in flight, not forced
        (d.MAV_CMD_DO_SET_MISSION_CURRENT, (99,), d.MAV_RESULT_FAILED),
        (31999, (), d.MAV_RESULT_UNSUPPORTED),
    ]
    for command, params, want in cases:
        start = len(gcs.statustexts)
        gcs.run_cmd(command, *params, want_result=want)
        gcs.wait(f"statustext for {command}", lambda g: len(g.statustexts) > start, 10.0)
    assert f.vehicle.modes.mode == mode and f.vehicle.armed
    assert f.vehicle.modes.altitude_target_m == target


def test_a_retransmitted_command_is_executed_once(flight):
    f, gcs = flight
    executed = f.server.commands.executed
    for confirmation in (0, 1):
        gcs.conn.mav.command_long_send(1, 1, d.MAV_CMD_GET_MESSAGE_INTERVAL, confirmation,
                                       d.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
        ack = gcs.wait_message("COMMAND_ACK", 5.0, lambda m: m.command == d.MAV_CMD_GET_MESSAGE_INTERVAL)
        assert ack.result == d.MAV_RESULT_ACCEPTED
    assert f.server.commands.executed == executed + 1 and f.server.commands.retransmissions >= 1


def test_message_interval_changes_a_stream(flight):
    f, gcs = flight
    gcs.run_cmd(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_VFR_HUD, 200000)  # 5 Hz
    gcs.run_cmd(d.MAV_CMD_GET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_VFR_HUD)
    msg = gcs.wait_message("MESSAGE_INTERVAL", 5.0, lambda m: m.message_id == d.MAVLINK_MSG_ID_VFR_HUD)
    assert msg.interval_us == 200000
    gcs.run_cmd(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_VFR_HUD, 10, want_result=d.MAV_RESULT_DENIED)


def test_altitude_command_is_followed(flight):
    f, gcs = flight
    alt0 = gcs.altitude_m()
    gcs.change_altitude(alt0 + 8.0)
    gcs.wait_altitude(alt0 + 6.5, alt0 + 9.5, timeout_s=120.0, minimum_duration_s=5.0)
    assert abs(f.truth()["alt_m"] - (alt0 + 8.0)) < 3.0  # the truth agrees with the telemetry


def test_modes_change_and_loiter_follows_the_limits(flight):
    f, gcs = flight
    start = len(gcs.statustexts)
    gcs.change_mode("LOITER")
    gcs.wait("LOITER announced", lambda g: any("LOITER" in t for t in g.statustexts[start:]), 10.0)
    gcs.change_mode("CRUISE")
    for _ in range(20):
        shape = gcs.wait_message("MBA_FORMATION_SHAPE", 5.0)
        assert shape.max_yaw_rate <= math.radians(0.64) * 1.5


def test_fuzzing_the_ground_station_port_while_flying_changes_nothing(flight):
    from gcs_fuzz import fuzz_datagrams

    f, gcs = flight
    before = dict(f.vehicle.params.values)
    mode, mission = f.vehicle.modes.mode, list(f.vehicle.mission.items)
    state_changing = {"SET_MODE", "MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MANUAL_CONTROL",
                      "RC_CHANNELS_OVERRIDE", "COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "MISSION_ITEM",
                      "MISSION_ITEM_INT", "SETUP_SIGNING", "MISSION_ACK", "PARAM_REQUEST_LIST",
                      "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"}
    sent = skipped = 0
    addr = gcs.peers()[0]  # the autopilot's port that talks to us
    sock = gcs.conn.port
    links = f.server.links

    def drain(deadline_s: float = 5.0):  # batches that fit the socket buffer: wait until the vehicle read them
        t_end = time.monotonic() + deadline_s
        while links.stats[0]["datagrams_in"] < received0 + sent and time.monotonic() < t_end:
            gcs.pump(0.002)
    received0, bad0 = links.stats[0]["datagrams_in"], links.stats[0]["bad"]
    expected_bad = 0
    for dg in fuzz_datagrams(100_000, seed=11, target=(1, 1)):
        if dg.valid:
            parser = d.MAVLink(None)  # one per datagram, as the vehicle's decoder is (no state carried over)
            parser.robust_parsing = True
            kinds = {m.get_type() for m in parser.parse_buffer(dg.data) or []}
            if kinds & state_changing:  # valid, in-range commands would rightly be obeyed
                skipped += 1
                continue
        sock.sendto(dg.data, addr)
        sent += 1
        expected_bad += not dg.clean
        if sent % 256 == 0:
            drain()
    drain()
    assert sent > 90_000
    # the out-of-range commands of the state-changing kinds, each of which must be refused
    for value in (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38):
        for command in (d.MAV_CMD_DO_CHANGE_ALTITUDE, d.MAV_CMD_DO_SET_MODE, d.MAV_CMD_GUIDED_CHANGE_HEADING,
                        d.MAV_CMD_DO_CHANGE_SPEED, d.MAV_CMD_DO_REPOSITION, d.MAV_CMD_MISSION_START,
                        d.MAV_CMD_DO_SET_MISSION_CURRENT, d.MAV_CMD_SET_MESSAGE_INTERVAL,
                        d.MAV_CMD_PREFLIGHT_STORAGE, d.MAV_CMD_COMPONENT_ARM_DISARM):
            gcs.conn.mav.command_long_send(1, 1, command, 0, value, value, value, value, value, value, value)
        for name in ("WP_RADIUS", "BANK_K", "SCHED_LOOP_RATE"):
            gcs.conn.mav.param_set_send(1, 1, name.encode(), value, d.MAV_PARAM_TYPE_REAL32)
        gcs.pump(0.0)
    gcs.wait_message("HEARTBEAT", 10.0)
    t = f.truth()
    gcs.wait("flight goes on", lambda g: f.truth()["t_s"] > t["t_s"] + 5.0, 20.0)
    f.check()
    assert f.vehicle.params.values == before
    assert f.vehicle.modes.mode == mode and f.vehicle.armed
    now = list(f.vehicle.mission.items)
    assert now == mission, [(a, b) for a, b in zip(now, mission) if a != b]
    assert f.truth()["bank_diff_deg"] < 5.0
    stats = links.stats[0]
    assert stats["datagrams_in"] - received0 >= 0.99 * sent  # (the kernel may drop a few under load)
    assert stats["bad"] - bad0 >= 0.98 * expected_bad  # the malformed datagrams reached the decoder and were counted
    gcs.run_cmd(d.MAV_CMD_GET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE)  # still answering


def test_heartbeat_loss_triggers_and_clears_the_failsafe(flight):
    f, gcs = flight
    gcs.change_mode("CRUISE")
    gcs.send_heartbeats = False
    text = gcs.wait_statustext("ailsafe", timeout_s=30.0)
    gcs.wait_mode("LOITER", 5.0)  # FS_GCS_ACTION 1
    assert f.vehicle.modes.gcs_failsafe
    gcs.send_heartbeats = True
    gcs.wait("failsafe cleared", lambda g: not f.vehicle.modes.gcs_failsafe, 20.0)
    assert "ailsafe" in text
    gcs.change_mode("CRUISE")
