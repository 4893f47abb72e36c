"""The command layer without a flight: position targets (QGroundControl's "Change altitude", MAVSDK's and
pymavlink's SET_POSITION_TARGET_*), DO_ORBIT, one STATUSTEXT per refusal, the FTP refusal, the HEARTBEAT
flags, on a mode manager fed a fixed estimate (the flights are in test_gcs_conformance.py)."""

import math
import struct

import numpy as np
import pytest
from pymavlink.mavftp_op import FTP_OP, OP_Ack, OP_Nack, OP_OpenFileRO, OP_ResetSessions

from autopilot import modes as M
from autopilot import navigation as nav
from autopilot.gcs import ftp
from autopilot.gcs.commands import CommandHandler
from autopilot.gcs.telemetry import base_mode
from autopilot.interface.mavlink import dialect as d
from autopilot.messages import Estimate
from autopilot.params import ParamStore

LAT0, LON0, ALT0 = math.radians(35.0), math.radians(-117.0), 20000.0
HALF_SPAN = 107.635


def estimate(t, psi=0.3, alt=ALT0):
    z3, z13 = np.zeros(3), np.zeros((1, 3))
    vel = np.array([33.15 * math.cos(psi), 33.15 * math.sin(psi), 0.0])
    return Estimate(t, z13, z13, z13, np.array([0.0, 0.0, -alt]), vel, LAT0, LON0, alt, psi, psi, 33.15, 33.15,
                    z3, LAT0, LON0, ALT0, z3, z3, z3, np.zeros(2), True, True, True, True, True, True, True, False,
                    "mag", "pitot", True, {})


class StubVehicle:
    """What the command layer reads of a vehicle: ids, the mode manager, the last estimate, STATUSTEXT."""

    sysid, compid = 1, 1

    def __init__(self):
        self.params = ParamStore()
        self.modes = M.ModeManager(self.params, HALF_SPAN, theta_trim_rad=0.05)
        self.t_s = 0.0
        self.est = None
        self.fc = self
        for k in range(12):
            self.step(float(k))

    @property
    def last_estimate(self):
        return self.est

    def step(self, t):
        self.t_s, self.est = t, estimate(t)
        self.modes.step(t, self.est, t >= 10.0)

    def statustext(self, severity, text):
        return d.MAVLink_statustext_message(severity, text.encode()[:50])


def from_gcs(msg):
    msg.pack(d.MAVLink(None, srcSystem=255, srcComponent=190))
    return msg


def local_ned(frame, mask, x=0.0, y=0.0, z=0.0):
    return from_gcs(d.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, x, y, z,
                                                                    0, 0, 0, 0, 0, 0, 0, 0))


def global_int(frame, mask, lat_deg, lon_deg, alt):
    return from_gcs(d.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, mask, round(lat_deg * 1e7),
                                                                     round(lon_deg * 1e7), alt, 0, 0, 0, 0, 0, 0,
                                                                     0, 0))


def texts(replies, v):
    """STATUSTEXTs of the command layer's replies plus those the mode manager queued."""
    return [m.text for m in replies if m.get_type() == "STATUSTEXT"] + [t for _, t in v.modes.pop_events()]


@pytest.fixture
def vehicle():
    v = StubVehicle()
    assert v.modes.mode == M.CRUISE
    v.modes.pop_events()
    return v


def test_qgc_change_altitude_local_offset_ned_in_guided(vehicle):
    v, h = vehicle, CommandHandler(vehicle)
    qgc = local_ned(d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, z=-15.0)
    out = h.handle(qgc)  # CRUISE: refused, announced, nothing changes
    assert len(texts(out, v)) == 1 and "GUIDED" in out[0].text and v.modes.altitude_target_m == ALT0
    assert v.modes.set_mode(M.GUIDED, v.t_s)[0]
    v.modes.pop_events()
    assert h.handle(qgc) == []
    assert v.modes.altitude_target_m == pytest.approx(ALT0 + 15.0)
    assert h.handle(local_ned(d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, z=5.0)) == []  # offsets add up
    assert v.modes.altitude_target_m == pytest.approx(ALT0 + 10.0)
    v.modes.pop_events()
    for bad in (local_ned(d.MAV_FRAME_BODY_NED, 0xFFF8, z=-15.0),                     # a frame not taken
                local_ned(d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFFF, z=-15.0),            # nothing to use
                local_ned(d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, z=math.nan),
                local_ned(d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, z=-1e6)):
        assert len(texts(h.handle(bad), v)) == 1
        assert v.modes.altitude_target_m == pytest.approx(ALT0 + 10.0)


def test_position_targets_reposition_in_guided(vehicle):
    v, h = vehicle, CommandHandler(vehicle)
    v.modes.set_mode(M.GUIDED, v.t_s)
    lat, lon = nav.offset_latlon(LAT0, LON0, 8000.0, 3000.0, ALT0)
    out = h.handle(global_int(d.MAV_FRAME_GLOBAL_INT, 0x0DF8, math.degrees(lat), math.degrees(lon), ALT0 + 30.0))
    assert out == []
    c = v.modes._guided.circle
    assert (c.lat, c.lon) == pytest.approx((lat, lon), abs=1e-8) and v.modes.altitude_target_m == ALT0 + 30.0
    out = h.handle(global_int(d.MAV_FRAME_GLOBAL_INT, 0x0DFB, 0, 0, ALT0 + 50.0))  # z only: altitude
    assert out == [] and v.modes.altitude_target_m == ALT0 + 50.0 and v.modes._guided.circle is c
    h.handle(local_ned(d.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, x=6000.0, y=-2000.0, z=0.0))  # an offset
    v.modes.pop_events()
    c = v.modes._guided.circle
    assert nav.ned_offset_m(LAT0, LON0, c.lat, c.lon, ALT0) == pytest.approx((6000.0, -2000.0), abs=0.5)
    before = (c.lat, c.lon, v.modes.altitude_target_m)
    assert len(texts(h.handle(global_int(d.MAV_FRAME_GLOBAL_INT, 0x0DF8, 95.0, 0.0, ALT0)), v)) == 1
    assert len(texts(h.handle(global_int(d.MAV_FRAME_LOCAL_NED, 0x0DF8, 35.0, 0.0, ALT0)), v)) == 1
    assert (c.lat, c.lon, v.modes.altitude_target_m) == before and v.modes._guided.circle is c


def test_do_orbit_enlarges_a_small_radius_and_announces_it(vehicle):
    v, h = vehicle, CommandHandler(vehicle)
    lat, lon = nav.offset_latlon(LAT0, LON0, 10000.0, 0.0, ALT0)
    cmd = from_gcs(d.MAVLink_command_int_message(1, 1, d.MAV_FRAME_GLOBAL, d.MAV_CMD_DO_ORBIT, 0, 0, -500.0,
                                                 math.nan, math.nan, 0, round(math.degrees(lat) * 1e7),
                                                 round(math.degrees(lon) * 1e7), ALT0 + 20.0))
    out = h.handle(cmd)
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == d.MAV_RESULT_ACCEPTED
    assert v.modes.mode == M.GUIDED
    c = v.modes._guided.circle
    assert c.direction == -1 and c.radius == 500.0 and v.modes.altitude_target_m == ALT0 + 20.0
    flyable = v.modes.min_radius()
    assert flyable > 500.0
    assert any(f"{flyable:.0f} m" in t for t in texts(out, v))  # the radius flown is announced
    # the centre unset (NaN in a COMMAND_LONG): the present position; a radius beyond 100 km refused
    out = h.handle(from_gcs(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_DO_ORBIT, 0, 6000.0, math.nan,
                                                           math.nan, 0, math.nan, math.nan, math.nan)))
    assert out[0].result == d.MAV_RESULT_ACCEPTED
    assert (v.modes._guided.circle.lat, v.modes._guided.circle.direction) == (LAT0, 1)
    v.modes.pop_events()
    out = h.handle(from_gcs(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_DO_ORBIT, 0, 2e5, 0, 0, 0, 0, 0, 0)))
    assert out[0].result == d.MAV_RESULT_DENIED and len(texts(out, v)) == 1


def orbit_int(frame, z, lat_rad, lon_rad, radius=100.0):
    """DO_ORBIT as MAVSDK's Action.do_orbit sends it: COMMAND_INT, radius, speed, yaw behaviour, param4
    unset (NaN), the centre in 1e7 degrees, z."""
    return from_gcs(d.MAVLink_command_int_message(1, 1, frame, d.MAV_CMD_DO_ORBIT, 0, 0, radius, 10.0, 0.0,
                                                  math.nan, round(math.degrees(lat_rad) * 1e7),
                                                  round(math.degrees(lon_rad) * 1e7), z))


def test_do_orbit_mavsdk_msl_altitude_in_the_relative_frame(vehicle):
    """MAVSDK's do_orbit: frame GLOBAL_RELATIVE_ALT (3) with the MSL altitude in z (home 20 km MSL: as
    relative 40 km, out of NAV_ALT_MIN..MAX): taken as MSL, announced, GUIDED orbiting there. A correct
    relative z is still relative; a z out of range either way is refused with one STATUSTEXT, the vehicle
    unchanged."""
    v, h = vehicle, CommandHandler(vehicle)
    assert v.modes.home[2] == ALT0
    lat, lon = nav.offset_latlon(LAT0, LON0, 2000.0, 0.0, ALT0)
    # out of range both ways (35 km MSL; 55 km relative), in either relative frame: refused, nothing changes
    for frame in (d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        out = h.handle(orbit_int(frame, 35000.0, lat, lon))
        assert out[0].get_type() == "COMMAND_ACK" and out[0].result == d.MAV_RESULT_DENIED
        said = texts(out, v)
        assert len(said) == 1 and "35000" in said[0] and "MSL or rel" in said[0], said
        assert v.modes.mode == M.CRUISE and v.modes.altitude_target_m == ALT0
    out = h.handle(orbit_int(d.MAV_FRAME_GLOBAL_RELATIVE_ALT, -25000.0, lat, lon))  # -25 km MSL, -5 km relative
    assert out[0].result == d.MAV_RESULT_DENIED and len(texts(out, v)) == 1 and v.modes.mode == M.CRUISE
    # MAVSDK's exact sequence: accepted, GUIDED, the centre and the MSL altitude, announced
    out = h.handle(orbit_int(d.MAV_FRAME_GLOBAL_RELATIVE_ALT, ALT0 - 0.2, lat, lon))
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == d.MAV_RESULT_ACCEPTED
    said = texts(out, v)
    assert any("taken as MSL" in t for t in said), said
    assert v.modes.mode == M.GUIDED
    c = v.modes._guided.circle
    assert nav.ned_offset_m(LAT0, LON0, c.lat, c.lon, ALT0) == pytest.approx((2000.0, 0.0), abs=0.5)
    assert v.modes.altitude_target_m == pytest.approx(ALT0 - 0.2, abs=1e-3)
    # a correct relative altitude (QGC's way): +500 m above home, honoured as relative, no MSL notice
    out = h.handle(orbit_int(d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 500.0, lat, lon, radius=6000.0))
    assert out[0].result == d.MAV_RESULT_ACCEPTED
    assert not any("MSL" in t for t in texts(out, v))
    assert v.modes.altitude_target_m == pytest.approx(ALT0 + 500.0)
    # MSL frames are read as MSL: 21 km accepted, 35 km refused, the target unchanged
    out = h.handle(orbit_int(d.MAV_FRAME_GLOBAL_INT, 21000.0, lat, lon, radius=6000.0))
    assert out[0].result == d.MAV_RESULT_ACCEPTED and v.modes.altitude_target_m == pytest.approx(21000.0)
    v.modes.pop_events()
    out = h.handle(orbit_int(d.MAV_FRAME_GLOBAL, 35000.0, lat, lon, radius=6000.0))
    assert out[0].result == d.MAV_RESULT_DENIED and len(texts(out, v)) == 1
    assert v.modes.mode == M.GUIDED and v.modes.altitude_target_m == pytest.approx(21000.0)


def test_get_home_position_answered_with_home_position(vehicle):
    """MAVProxy sends MAV_CMD_GET_HOME_POSITION (410) at connection and at every mode change: ACCEPTED and
    HOME_POSITION, no STATUSTEXT (it was refused as unsupported, one STATUSTEXT on its console each time)."""
    v, h = vehicle, CommandHandler(vehicle)
    out = h.handle(from_gcs(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0,
                                                           0)))
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == d.MAV_RESULT_ACCEPTED
    home = [m for m in out if m.get_type() == "HOME_POSITION"]
    assert len(home) == 1 and home[0].altitude == round(ALT0 * 1e3) and not texts(out, v)


@pytest.mark.parametrize("command, params", [
    (d.MAV_CMD_DO_SET_MODE, (1, 3)),                      # refused by the mode manager
    (d.MAV_CMD_DO_CHANGE_ALTITUDE, (1e5, 0)),             # refused by the command layer
    (d.MAV_CMD_DO_CHANGE_SPEED, (0, 50.0)),               # the manager
    (d.MAV_CMD_COMPONENT_ARM_DISARM, (2, 0)),             # the command layer
    (31999, ()),                                          # unsupported
])
def test_every_refusal_gets_one_statustext(vehicle, command, params):
    p = list(params) + [0.0] * (7 - len(params))
    out = CommandHandler(vehicle).handle(from_gcs(d.MAVLink_command_long_message(1, 1, command, 0, *p)))
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result != d.MAV_RESULT_ACCEPTED
    assert len(texts(out, vehicle)) == 1


def ftp_request(op: FTP_OP):
    payload = list(bytes(op.pack()).ljust(251, b"\0"))
    return from_gcs(d.MAVLink_file_transfer_protocol_message(0, 1, 1, payload))


def parse(reply) -> FTP_OP:
    raw = bytes(reply.payload)
    seq, session, opcode, size, req, burst, _, offset = struct.unpack_from("<HBBBBBBI", raw)
    return FTP_OP(seq, session, opcode, size, req, burst, offset, raw[12:12 + size])


def test_ftp_is_refused_at_once_so_mavproxy_falls_back_to_the_parameter_protocol():
    name = b"@PARAM/param.pck?withdefaults=1"
    (r,) = ftp.reply(ftp_request(FTP_OP(7, 0, OP_OpenFileRO, len(name), 0, 0, 0, name)), 1, 1)
    op = parse(r)
    assert (op.seq, op.opcode, op.req_opcode, op.size, op.payload[0]) == (8, OP_Nack, OP_OpenFileRO, 1, 10)
    assert (r.target_system, r.target_component) == (255, 190)
    (r,) = ftp.reply(ftp_request(FTP_OP(9, 0, OP_ResetSessions, 0, 0, 0, 0, None)), 1, 1)
    assert (parse(r).opcode, parse(r).req_opcode) == (OP_Ack, OP_ResetSessions)
    other = from_gcs(d.MAVLink_file_transfer_protocol_message(0, 2, 1, list(bytes(251))))
    assert ftp.reply(other, 1, 1) == []  # another vehicle's
    assert ftp.reply(from_gcs(d.MAVLink_file_transfer_protocol_message(0, 1, 1, list(parse_ack()))), 1, 1) == []


def parse_ack() -> bytes:
    return bytes(FTP_OP(1, 0, OP_Ack, 0, OP_OpenFileRO, 0, 0, None).pack()).ljust(251, b"\0")


# ArduPlane's HEARTBEAT base_mode per mode with STICK_MIXING 0 (its GCS_MAVLINK_Plane::base_mode), armed:
# 128 armed, 64 manual input, 16 stabilize, 8 guided, 1 custom mode
ARDUPLANE = {M.MANUAL: 128 | 64 | 1, M.FBWA: 128 | 64 | 16 | 1, M.CRUISE: 128 | 16 | 1, M.AUTO: 128 | 16 | 8 | 1,
             M.RTL: 128 | 16 | 8 | 1, M.LOITER: 128 | 16 | 8 | 1, M.GUIDED: 128 | 16 | 8 | 1}


@pytest.mark.parametrize("mode", sorted(ARDUPLANE))
def test_heartbeat_flags_are_arduplanes(mode):
    assert base_mode(mode, True) == ARDUPLANE[mode]
    assert base_mode(mode, False) == ARDUPLANE[mode] & ~128
    assert base_mode(M.INITIALISING, True) == 1
