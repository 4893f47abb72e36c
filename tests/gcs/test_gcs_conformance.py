"""Conformance: the message sequences MAVProxy (1.8.x), QGroundControl (APMFirmwarePlugin) and MAVSDK (4.x,
ArduPilot mode) send, replayed with pymavlink against one short lockstep demo3 flight, checking both the
answer and what the vehicle then does in its telemetry (ATTITUDE, GLOBAL_POSITION_INT, HEARTBEAT).

The sequences are the clients' as read from their sources and seen on the wire (README, "Ground
stations"): MAVProxy asks for ``@PARAM/param.pck`` by FTP before PARAM_REQUEST_LIST and changes modes
with SET_MODE, overrides sticks with RC_CHANNELS_OVERRIDE (unset channels 65535); QGroundControl changes
modes with DO_SET_MODE, changes altitude in GUIDED with SET_POSITION_TARGET_LOCAL_NED (LOCAL_OFFSET_NED,
type mask 0xFFF8, z = -change), goes to a location with DO_REPOSITION and orbits with DO_ORBIT (COMMAND_INT);
MAVSDK reads integer parameters expecting INT32 with the value float-cast (ArduPilot), asks streams
with SET_MESSAGE_INTERVAL (ALTITUDE among them), orbits with DO_ORBIT, holds with LOITER, returns with RTL.
Two slow tests, each covering many commands, on one flight (module fixture).
"""

from __future__ import annotations

import math
import struct
import time

import pytest

from autopilot.interface.mavlink import dialect as d
from autopilot.mission import MissionItem
from autopilot.params import DEFINITIONS

from flight_harness import flying_with_gcs

# realtime: the parameter list within 2 s of wall time (MAVProxy's wait), which the other test worker's flight on
# the second core would take
pytestmark = [pytest.mark.slow, pytest.mark.realtime]


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    state = tmp_path_factory.mktemp("state")
    yield from flying_with_gcs(state, airframe="demo3")


def _statustexts_after(gcs, start, settle_s=2.0):
    """The STATUSTEXTs received after index ``start``, collected for ``settle_s`` more simulated seconds."""
    t_end = gcs.sim_time_s + settle_s
    gcs.wait("statustexts settle", lambda g: g.sim_time_s >= t_end, 30.0)
    return gcs.statustexts[start:]


def test_connect_parameters_streams_modes_and_rc_override(flight):
    f, gcs = flight
    mav = gcs.conn.mav
    # MAVProxy: parameters by FTP first; the NAK comes at once, then the whole list within 2 s
    name = b"@PARAM/param.pck?withdefaults=1"
    header = struct.pack("<HBBBBBBI", 1, 0, 4, len(name), 0, 0, 0, 0) + name  # seq 1, OpenFileRO
    t0 = time.monotonic()
    mav.file_transfer_protocol_send(0, 1, 1, list(header.ljust(251, b"\0")))
    ftp = gcs.wait_message("FILE_TRANSFER_PROTOCOL", 5.0)
    seq, _, opcode, size, req = struct.unpack_from("<HBBBB", bytes(ftp.payload))
    assert (seq, opcode, req, bytes(ftp.payload)[12]) == (2, 129, 4, 10)  # NAK of OpenFileRO: FileNotFound
    params = gcs.fetch_parameters(timeout_s=10.0)
    assert time.monotonic() - t0 < 2.0 and set(params) == {p.name for p in DEFINITIONS}
    # MAVSDK get_param_int / set_param_int: INT32, the value float-cast (ArduPilot's encoding)
    mav.param_request_read_send(1, 1, b"FS_GCS_ACTION", -1)
    pv = gcs.wait_message("PARAM_VALUE", 5.0, lambda m: m.param_id == "FS_GCS_ACTION")
    assert (pv.param_type, pv.param_value) == (d.MAV_PARAM_TYPE_INT32, 1.0)
    mav.param_set_send(1, 1, b"RC_OVERRIDE_TIME", 2.0, d.MAV_PARAM_TYPE_REAL32)
    mav.param_set_send(1, 1, b"FS_GCS_ACTION", 2.0, d.MAV_PARAM_TYPE_INT32)
    pv = gcs.wait_message("PARAM_VALUE", 5.0, lambda m: m.param_id == "FS_GCS_ACTION")
    assert pv.param_value == 2.0 and f.vehicle.params["FS_GCS_ACTION"] == 2.0
    mav.param_set_send(1, 1, b"FS_GCS_ACTION", 1.0, d.MAV_PARAM_TYPE_INT32)
    gcs.wait("FS_GCS_ACTION back", lambda g: f.vehicle.params["FS_GCS_ACTION"] == 1.0, 10.0)
    # MAVSDK asks its streams; ALTITUDE gives Telemetry's altitude_amsl_m
    gcs.run_cmd(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ALTITUDE, 500000)
    alt = gcs.wait_message("ALTITUDE", 5.0)
    assert abs(alt.altitude_amsl - gcs.altitude_m()) < 1.0 and math.isnan(alt.altitude_terrain)
    # MAVProxy's fence module: a fence bit that is not healthy prints "fence breach"
    st = gcs.wait_message("SYS_STATUS", 5.0)
    fence = d.MAV_SYS_STATUS_GEOFENCE
    assert not st.onboard_control_sensors_present & fence and st.onboard_control_sensors_health & fence
    # modes: MAVProxy SET_MODE, QGC and MAVSDK DO_SET_MODE; the HEARTBEAT says it with ArduPlane's flags
    for name_, number, flags, how in (("LOITER", 12, 8 | 16, "set_mode"), ("CRUISE", 7, 16, "command"),
                                      ("GUIDED", 15, 8 | 16, "set_mode"), ("CRUISE", 7, 16, "command")):
        start = len(gcs.statustexts)
        if how == "set_mode":
            mav.set_mode_send(1, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        else:
            gcs.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        gcs.wait_mode(name_, 10.0)
        hb = gcs.wait_message("HEARTBEAT", 5.0)
        assert hb.base_mode == flags | d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | d.MAV_MODE_FLAG_SAFETY_ARMED
    # a refused mode: one COMMAND_ACK, one STATUSTEXT
    start = len(gcs.statustexts)
    gcs.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, want_result=d.MAV_RESULT_DENIED)
    assert len(_statustexts_after(gcs, start)) == 1
    # MAVProxy `mode FBWA` then `rc 1 1700`: the formation banks right; the override given up after 2 s
    mav.set_mode_send(1, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)
    gcs.wait_mode("FBWA", 10.0)
    hb = gcs.wait_message("HEARTBEAT", 5.0)
    assert hb.base_mode & d.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    sent = {"t": -1.0}

    def rc_1_1700(g):  # MAVProxy repeats the override (once a second) until it is cleared
        if g.sim_time_s - sent["t"] >= 1.0:
            mav.rc_channels_override_send(1, 1, 1700, *([65535] * 7))
            sent["t"] = g.sim_time_s
        return g.last["ATTITUDE"].roll > math.radians(0.3)

    gcs.wait("bank right", rc_1_1700, 30.0)
    start = len(gcs.statustexts)
    gcs.wait("override given up", lambda g: any("RC override lost" in t for t in g.statustexts[start:]), 10.0)
    gcs.wait("wings level", lambda g: abs(g.last["ATTITUDE"].roll) < math.radians(0.3), 30.0)
    gcs.change_mode("CRUISE")
    f.check()


def test_guided_targets_orbit_heading_mission_and_rtl(flight):
    f, gcs = flight
    mav = gcs.conn.mav
    # a position target outside GUIDED: refused with one STATUSTEXT, nothing changes
    target0 = f.vehicle.modes.altitude_target_m
    start = len(gcs.statustexts)
    mav.set_position_target_local_ned_send(0, 1, 1, d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, 0, 0, -15.0,
                                           0, 0, 0, 0, 0, 0, 0, 0)
    # the refusal first (within 60 simulated seconds), then 2 s more for any other; the announcement of the
    # previous test's change to CRUISE can arrive after its heartbeat, in this window, and is not counted
    gcs.wait("the refusal", lambda g: any("refused" in t for t in g.statustexts[start:]), 60.0)
    texts = [t for t in _statustexts_after(gcs, start) if not t.startswith("mode ")]
    assert len(texts) == 1 and "GUIDED" in texts[0] and f.vehicle.modes.altitude_target_m == target0
    # QGC "Change altitude": DO_SET_MODE GUIDED, then LOCAL_OFFSET_NED z = -15 m: the vehicle climbs 15 m
    gcs.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    gcs.wait_mode("GUIDED")
    alt0 = gcs.altitude_m()
    mav.set_position_target_local_ned_send(0, 1, 1, d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, 0, 0, -15.0,
                                           0, 0, 0, 0, 0, 0, 0, 0)
    gcs.wait_altitude(alt0 + 13.0, alt0 + 17.0, timeout_s=150.0)
    assert f.vehicle.modes.altitude_target_m == pytest.approx(alt0 + 15.0, abs=1.0)
    # MAVSDK / QGC orbit: DO_ORBIT (COMMAND_INT, centre 2 km ahead, radius 50 m: enlarged, announced)
    pos = gcs.last["GLOBAL_POSITION_INT"]
    hdg = math.radians(pos.hdg / 100.0)
    lat, lon = pos.lat / 1e7 + 2000.0 * math.cos(hdg) / 111320.0, \
        pos.lon / 1e7 + 2000.0 * math.sin(hdg) / (111320.0 * math.cos(math.radians(pos.lat / 1e7)))
    start = len(gcs.statustexts)
    gcs.run_cmd_int(d.MAV_CMD_DO_ORBIT, 50.0, math.nan, math.nan, math.nan, round(lat * 1e7), round(lon * 1e7),
                    math.nan)
    texts = _statustexts_after(gcs, start)
    assert any("loiter radius 50 m below" in t for t in texts), texts
    circle = f.vehicle.modes._guided.circle
    assert circle.radius == 50.0 and circle.direction == 1
    # DO_ORBIT in frame GLOBAL_RELATIVE_ALT (3) as MAVSDK's do_orbit shapes it (speed 10, yaw behaviour 3)
    # with a correct altitude above home: honoured as relative, no MSL notice; a z out of range either way
    # (35 km) refused with one STATUSTEXT, nothing changes. MAVSDK's own z, the MSL altitude, is also a
    # valid relative one at demo3's low home (read as relative, the documented limit): its MSL reading is
    # tested at a 20 km home (tests/gcs/test_gcs_guided_targets.py) and with the real client on hale10.
    home = f.vehicle.modes.home[2]
    rel = gcs.altitude_m() - home + 20.0
    start = len(gcs.statustexts)
    gcs.run_cmd_int(d.MAV_CMD_DO_ORBIT, 100.0, 10.0, 3.0, math.nan, round(lat * 1e7), round(lon * 1e7), rel,
                    frame=d.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    texts = _statustexts_after(gcs, start)
    assert not any("taken as MSL" in t for t in texts), texts
    assert f.vehicle.modes.altitude_target_m == pytest.approx(home + rel, abs=0.01)
    start = len(gcs.statustexts)
    gcs.run_cmd_int(d.MAV_CMD_DO_ORBIT, 100.0, 10.0, 3.0, math.nan, round(lat * 1e7), round(lon * 1e7), 35000.0,
                    frame=d.MAV_FRAME_GLOBAL_RELATIVE_ALT, want_result=d.MAV_RESULT_DENIED)
    texts = _statustexts_after(gcs, start)
    assert len(texts) == 1 and "MSL or rel" in texts[0], texts
    assert f.vehicle.modes.altitude_target_m == pytest.approx(home + rel, abs=0.01)
    # QGC "Go to location": DO_REPOSITION (COMMAND_INT): GUIDED flies toward it (NAV_CONTROLLER_OUTPUT)
    lat2, lon2 = pos.lat / 1e7 - 0.05, pos.lon / 1e7
    gcs.reposition(lat2, lon2, math.nan)
    nav_out = gcs.wait_message("NAV_CONTROLLER_OUTPUT", 5.0)
    assert abs((nav_out.target_bearing - 180 + 180) % 360 - 180) < 10.0 and nav_out.wp_dist > 5000
    # change heading (GUIDED_CHANGE_HEADING) in CRUISE: +20 deg seen in telemetry
    gcs.change_mode("CRUISE")
    h0 = gcs.heading_deg()
    gcs.change_heading(h0 + 20.0)
    gcs.wait_heading((h0 + 20.0) % 360.0, accuracy_deg=3.0, timeout_s=200.0)
    # MAVSDK mission upload + start, then MAVProxy `rtl` (SET_MODE 11) and MAVSDK hold (LOITER)
    pos = gcs.last["GLOBAL_POSITION_INT"]
    alt = gcs.altitude_m()
    items = [MissionItem(0, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, pos.lat, pos.lon, alt)]
    items += [MissionItem(1, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, pos.lat + 100000,
                          pos.lon, alt)]
    gcs.upload_mission(items)
    gcs.run_cmd(d.MAV_CMD_MISSION_START, 0, 0)
    gcs.wait_mode("AUTO", 10.0)
    mav.set_mode_send(1, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 11)
    gcs.wait_mode("RTL", 10.0)
    gcs.run_cmd(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
    gcs.wait_mode("LOITER", 10.0)
    gcs.change_mode("CRUISE")
    f.check()
