"""COMMAND_LONG / COMMAND_INT (and the legacy SET_MODE message) from ground stations.

Every command addressed to this vehicle is answered by one COMMAND_ACK; a refusal also gets a
STATUSTEXT saying why, and changes nothing. Results: ACCEPTED; DENIED (non-finite or out-of-range
parameter, invalid target); TEMPORARILY_REJECTED (not now: e.g. the estimate is not ready);
UNSUPPORTED (a command this vehicle does not implement); FAILED (it was tried and did not work).

Retransmissions: a COMMAND_LONG with ``confirmation`` > 0 that repeats one already executed from the
same sender (same command and parameters, within ``RETRY_WINDOW_S`` of wall time) is answered with the
earlier result and not executed again. A COMMAND_INT has no confirmation field; an identical one from
the same sender within the window is treated the same way.

Commands (parameters as in the MAVLink common set; altitudes in m, frame GLOBAL = above MSL,
GLOBAL_RELATIVE_ALT = above home):

=============================  ===============================================================
DO_SET_MODE (176)              param1 base mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2
                               custom mode (ArduPlane numbers, see autopilot.modes)
COMPONENT_ARM_DISARM (400)     param1 1 arm / 0 disarm; disarming in flight needs param2 = 21196
DO_CHANGE_ALTITUDE (186)       param1 altitude, param2 frame
GUIDED_CHANGE_ALTITUDE (43001) param7 altitude (COMMAND_INT frame)
GUIDED_CHANGE_HEADING (43002)  param1 0 course over ground / 1 heading, param2 deg (0..360)
DO_CHANGE_SPEED (178)          param1 0 airspeed / 1 ground speed (converted to airspeed along the
                               heading with the wind estimate), param2 m/s (-1: no change)
GUIDED_CHANGE_SPEED (43000)    param1 0 airspeed, param2 m/s
DO_REPOSITION (192)            param3 loiter radius (0: default; negative: counter-clockwise), x/y
                               lat/lon, z altitude (NaN: keep): fly there in GUIDED and loiter
NAV_RETURN_TO_LAUNCH (20)      switch to RTL
NAV_LOITER_UNLIM (17)          switch to LOITER
MISSION_START (300)            param1 first item, param2 last item (0: to the end): AUTO
DO_SET_MISSION_CURRENT (224)   param1 item
SET_MESSAGE_INTERVAL (511)     param1 message id, param2 interval us (-1 off, 0 default)
GET_MESSAGE_INTERVAL (510)     param1 message id: answered by MESSAGE_INTERVAL
REQUEST_MESSAGE (512)          param1 message id: sent once
GET_HOME_POSITION (410)        HOME_POSITION sent once (deprecated for REQUEST_MESSAGE 242; MAVProxy
                               sends it at connection and at each mode change)
REQUEST_AUTOPILOT_CAPABILITIES param1 1: AUTOPILOT_VERSION
(520)
PREFLIGHT_STORAGE (245)        param1 0 load parameters from the state folder, 1 save, 2 defaults
DO_ORBIT (34)                  param1 radius (m; negative counter-clockwise, 0 or NaN LOITER_RAD),
                               x/y centre (NaN, or INT32_MAX as COMMAND_INT: the present position),
                               z altitude (NaN: keep; in GLOBAL_RELATIVE_ALT a z out of range above
                               home but in range as MSL is MSL, announced: MAVSDK's do_orbit):
                               GUIDED, circle the centre
=============================  ===============================================================

Position targets (no COMMAND_ACK exists for them: each one refused gets a STATUSTEXT saying why, and
changes nothing), taken in GUIDED as ArduPlane takes them:

- SET_POSITION_TARGET_GLOBAL_INT, frame GLOBAL(_INT) or GLOBAL_RELATIVE_ALT(_INT): with x and y (the
  type mask's X/Y_IGNORE bits clear) fly to lat_int/lon_int and circle it, at alt when Z is not
  ignored (else the present target), as DO_REPOSITION; with only z, change the altitude target.
- SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_OFFSET_NED (7) or BODY_OFFSET_NED (9; x forward, y right):
  z is an offset (NED: -15 climbs 15 m) from the present altitude target, as QGroundControl's "Change
  altitude" sends it (type mask 0xFFF8, x = y = 0); a non-zero x/y offset from the present position
  is a reposition there. LOCAL_NED (1): x/y/z from the estimator's origin.
- Velocity, acceleration and yaw fields are not used; a message with none of x, y, z set is refused.
"""

from __future__ import annotations

import math
import time

from autopilot.interface.mavlink import dialect as d
from autopilot.navigation import offset_latlon as nav_offset

from .telemetry import BUILDERS

_INT32_MAX = 2**31 - 1
RETRY_WINDOW_S = 3.0
"""Wall-clock window (s) within which a repeated command is a retransmission."""
FORCE_DISARM_MAGIC = 21196
ALT_RANGE_M = (-500.0, 50000.0)
"""Altitudes a command may ask for (m above MSL); the mode manager may narrow it."""

class Refusal(Exception):
    """A command refused: ``result`` (MAV_RESULT) and the reason for the STATUSTEXT; ``announced``: the
    mode manager has already queued its STATUSTEXT (one per refusal, not two)."""

    def __init__(self, result: int, reason: str, announced: bool = False):
        super().__init__(reason)
        self.result, self.reason, self.announced = result, reason, announced


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise Refusal(d.MAV_RESULT_DENIED, f"{name} is not a finite number")
    return float(value)


def _outcome(result) -> tuple[int, str]:
    """Normalise what a mode-manager call returns: (bool ok, reason) or (MAV_RESULT, reason)."""
    ok, reason = result
    if isinstance(ok, bool):
        return (d.MAV_RESULT_ACCEPTED if ok else d.MAV_RESULT_DENIED), reason
    return int(ok), reason


class CommandHandler:
    """Executes commands on a :class:`autopilot.vehicle.Vehicle`; returns the replies to send."""

    def __init__(self, vehicle, params=None, missions=None, clock=time.monotonic):
        self.v = vehicle
        self.params, self.missions = params, missions
        self.clock = clock
        self._recent: dict[tuple, tuple[float, int]] = {}
        self.executed = 0
        self.retransmissions = 0

    # ------------------------------------------------------------------ entry points
    def handle(self, msg) -> list:
        """Replies (COMMAND_ACK, STATUSTEXT, requested messages) to one received message."""
        kind = msg.get_type()
        if kind == "SET_MODE":
            if msg.target_system != self.v.sysid:
                return []
            cmd = CommandArgs(d.MAV_CMD_DO_SET_MODE, [float(msg.base_mode), float(msg.custom_mode), 0, 0, 0, 0, 0],
                              d.MAV_FRAME_GLOBAL, False)
            return self._run(msg, cmd, key=None)
        if kind in ("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"):
            if msg.target_system not in (0, self.v.sysid) or msg.target_component not in (0, self.v.compid):
                return []
            return self.position_target(msg)
        if kind not in ("COMMAND_LONG", "COMMAND_INT"):
            return []
        if msg.target_system not in (0, self.v.sysid) or msg.target_component not in (0, self.v.compid):
            return []
        if kind == "COMMAND_LONG":
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
            cmd = CommandArgs(msg.command, params, d.MAV_FRAME_GLOBAL, False)
            retry = msg.confirmation > 0
        else:
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
            cmd = CommandArgs(msg.command, params, msg.frame, True)
            retry = True
        key = (msg.get_srcSystem(), msg.get_srcComponent(), kind, msg.command, cmd.frame, tuple(params))
        return self._run(msg, cmd, key=key, is_retry=retry)

    def _run(self, msg, cmd, key, is_retry: bool = False) -> list:
        now = self.clock()
        self._recent = {k: v for k, v in self._recent.items() if now - v[0] < RETRY_WINDOW_S}
        if key is not None and is_retry and key in self._recent:
            self.retransmissions += 1
            return [self._ack(msg, cmd.command, self._recent[key][1])]
        extra: list = []
        try:
            extra = self.execute(cmd) or []
            result = d.MAV_RESULT_ACCEPTED
        except Refusal as exc:
            result = exc.result
            extra = [] if exc.announced else [self.v.statustext(d.MAV_SEVERITY_WARNING,
                                                                f"cmd {cmd.command} refused: {exc.reason}")]
        if key is not None:
            self._recent[key] = (now, result)
        self.executed += 1
        return [self._ack(msg, cmd.command, result)] + extra

    def position_target(self, msg) -> list:
        """SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED in GUIDED (module docstring): the STATUSTEXT of a
        refusal, or nothing (the mode manager announces what it accepts)."""
        try:
            self._position_target(msg)
        except Refusal as exc:
            self.executed += 1
            return [] if exc.announced else [self.v.statustext(d.MAV_SEVERITY_WARNING,
                                                               f"pos target refused: {exc.reason}")]
        self.executed += 1
        return []

    def _position_target(self, msg) -> None:
        v, mask = self.v, int(msg.type_mask)
        use_xy = not mask & (d.POSITION_TARGET_TYPEMASK_X_IGNORE | d.POSITION_TARGET_TYPEMASK_Y_IGNORE)
        use_z = not mask & d.POSITION_TARGET_TYPEMASK_Z_IGNORE
        if not (use_xy or use_z):
            raise Refusal(d.MAV_RESULT_DENIED, "type mask ignores x, y and z")
        if v.modes.mode != 15:
            raise Refusal(d.MAV_RESULT_DENIED, f"only in GUIDED (now {v.modes.mode_name})")
        frame = int(msg.coordinate_frame)
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            if frame not in (d.MAV_FRAME_GLOBAL, d.MAV_FRAME_GLOBAL_INT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                raise Refusal(d.MAV_RESULT_DENIED, f"frame {frame} (GLOBAL, RELATIVE_ALT)")
            alt = self._altitude(float(msg.alt), frame, v) if use_z else float("nan")
            if use_xy:
                lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
                if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                    raise Refusal(d.MAV_RESULT_DENIED, f"position {lat}, {lon} deg out of range")
                self._apply(v.modes.reposition(math.radians(lat), math.radians(lon), alt, None))
            else:
                self._apply(v.modes.change_altitude(alt))
            return
        x, y, z = (_finite(n, float(getattr(msg, n))) for n in ("x", "y", "z"))
        est = v.fc.last_estimate
        if est is None or not est.position_valid:
            raise Refusal(d.MAV_RESULT_TEMPORARILY_REJECTED, "no position estimate")
        if frame in (d.MAV_FRAME_LOCAL_OFFSET_NED, d.MAV_FRAME_BODY_OFFSET_NED):
            base = v.modes.altitude_target_m
            alt = (base if math.isfinite(base) else est.altitude_m) - z
            if frame == d.MAV_FRAME_BODY_OFFSET_NED:
                c, s_ = math.cos(est.heading_rad), math.sin(est.heading_rad)
                x, y = c * x - s_ * y, s_ * x + c * y
            north, east, lat0, lon0, alt0 = x, y, est.lat_rad, est.lon_rad, est.altitude_m
            use_xy = use_xy and (x != 0.0 or y != 0.0)
        elif frame == d.MAV_FRAME_LOCAL_NED:
            alt = est.origin_alt_m - z
            north, east, lat0, lon0, alt0 = x, y, est.origin_lat_rad, est.origin_lon_rad, est.origin_alt_m
        else:
            raise Refusal(d.MAV_RESULT_DENIED, f"frame {frame} (7, 9 or 1)")
        if not use_z:
            alt = float("nan")
        elif not ALT_RANGE_M[0] <= alt <= ALT_RANGE_M[1]:
            raise Refusal(d.MAV_RESULT_DENIED, f"altitude {alt:.0f} m out of range")
        if use_xy:
            if max(abs(north), abs(east)) > 1e6:
                raise Refusal(d.MAV_RESULT_DENIED, "offset beyond 1000 km")
            lat, lon = nav_offset(lat0, lon0, north, east, alt0)
            self._apply(v.modes.reposition(lat, lon, alt, None))
        elif use_z:
            self._apply(v.modes.change_altitude(alt))
        else:
            raise Refusal(d.MAV_RESULT_DENIED, "a zero offset with z ignored changes nothing")

    def _ack(self, msg, command: int, result: int):
        return d.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    # ------------------------------------------------------------------ the commands
    def execute(self, c: "CommandArgs") -> list:
        """Run one command; raise :class:`Refusal` to refuse it. Returns extra messages to send."""
        v, p = self.v, c.params
        handler = _HANDLERS.get(c.command)
        if handler is None:
            raise Refusal(d.MAV_RESULT_UNSUPPORTED, "not supported by this vehicle")
        return handler(self, v, c, p) or []

    def _set_mode(self, v, c, p):
        base, custom = _finite("base mode", p[0]), _finite("custom mode", p[1])
        if not int(base) & d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or custom != int(custom) or custom < 0:
            raise Refusal(d.MAV_RESULT_DENIED, "expected base mode with CUSTOM_MODE_ENABLED and an integer "
                                               "custom mode (ArduPlane numbers)")
        self._apply(v.modes.set_mode(int(custom), v.t_s))

    def _arm(self, v, c, p):
        want, force = _finite("param1", p[0]), _finite("param2", p[1])
        if want not in (0.0, 1.0):
            raise Refusal(d.MAV_RESULT_DENIED, "param1 must be 1 (arm) or 0 (disarm)")
        self._apply(v.arm(force == FORCE_DISARM_MAGIC) if want == 1.0 else v.disarm(force == FORCE_DISARM_MAGIC))

    def _altitude(self, alt: float, frame: int, v) -> float:
        alt = _finite("altitude", alt)
        if frame in (d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            if v.modes.home is None:
                raise Refusal(d.MAV_RESULT_TEMPORARILY_REJECTED, "no home yet for a relative altitude")
            alt += v.modes.home[2]
        elif frame not in (d.MAV_FRAME_GLOBAL, d.MAV_FRAME_GLOBAL_INT):
            raise Refusal(d.MAV_RESULT_DENIED, f"frame {frame} not supported (GLOBAL or GLOBAL_RELATIVE_ALT)")
        if not ALT_RANGE_M[0] <= alt <= ALT_RANGE_M[1]:
            raise Refusal(d.MAV_RESULT_DENIED, f"altitude {alt:.0f} m outside {ALT_RANGE_M[0]:.0f}..{ALT_RANGE_M[1]:.0f} m")
        return alt

    def _change_altitude(self, v, c, p):
        self._apply(v.modes.change_altitude(self._altitude(p[0], int(_finite("frame", p[1])), v)))

    def _guided_altitude(self, v, c, p):
        self._apply(v.modes.change_altitude(self._altitude(p[6], c.frame if c.is_int else d.MAV_FRAME_GLOBAL, v)))

    def _guided_heading(self, v, c, p):
        kind, deg = _finite("heading type", p[0]), _finite("heading", p[1])
        if kind not in (0.0, 1.0):
            raise Refusal(d.MAV_RESULT_DENIED, "heading type must be 0 (course over ground) or 1 (heading)")
        if not 0.0 <= deg <= 360.0:
            raise Refusal(d.MAV_RESULT_DENIED, f"heading {deg} deg outside 0..360")
        self._apply(v.modes.change_heading(math.radians(deg), course=kind == 0.0))

    def _change_speed(self, v, c, p):
        kind, speed = _finite("speed type", p[0]), _finite("speed", p[1])
        if kind not in (0.0, 1.0):
            raise Refusal(d.MAV_RESULT_DENIED, "speed type must be 0 (airspeed) or 1 (ground speed)")
        if speed == -1.0 or speed == -2.0:
            return
        if speed <= 0:
            raise Refusal(d.MAV_RESULT_DENIED, f"speed {speed} m/s must be positive")
        if kind == 1.0:  # ground speed: the airspeed that gives it along the present heading in the present wind
            est = v.fc.last_estimate
            if est is None or not est.wind_valid:
                raise Refusal(d.MAV_RESULT_TEMPORARILY_REJECTED, "no wind estimate to convert a ground speed")
            tail = est.wind_ned_m_s[0] * math.cos(est.heading_rad) + est.wind_ned_m_s[1] * math.sin(est.heading_rad)
            speed -= float(tail)
        self._apply(v.modes.change_speed(speed))

    def _reposition(self, v, c, p):
        radius = _finite("loiter radius", p[2])
        if c.is_int:
            lat, lon = p[4] / 1e7, p[5] / 1e7
            frame = c.frame
        else:
            lat, lon = _finite("latitude", p[4]), _finite("longitude", p[5])
            frame = d.MAV_FRAME_GLOBAL
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise Refusal(d.MAV_RESULT_DENIED, f"position {lat}, {lon} deg out of range")
        alt = self._altitude(p[6], frame, v) if math.isfinite(p[6]) else float("nan")
        self._apply(v.modes.reposition(math.radians(lat), math.radians(lon), alt, radius or None))

    def _orbit(self, v, c, p):
        """DO_ORBIT: GUIDED, circle the centre (x/y; NaN, or INT32_MAX in a COMMAND_INT: the present
        position) at |param1| (NaN or 0: LOITER_RAD; the sign the direction, negative counter-clockwise;
        a radius below the flyable one is enlarged to it, announced) at z (NaN: keep). param2 (speed),
        param3 (yaw behaviour) and param4 (orbits: circled until the next command) are not used.

        The altitude's frame (:meth:`_orbit_altitude`): a COMMAND_LONG's param7 is MSL and a COMMAND_INT's
        z is read in its frame, as common.xml labels DO_ORBIT's param7 ("Center point altitude (MSL) (if
        no MAV_FRAME specified) / Z coordinate according to MAV_FRAME") and as for every other command
        here, with one exception for MAVSDK: in GLOBAL_RELATIVE_ALT(_INT) a z that
        is out of NAV_ALT_MIN..NAV_ALT_MAX as an altitude above home but within it as MSL is taken as
        MSL, and a STATUSTEXT says so.

        Why: MAVSDK's ``Action.do_orbit(..., absolute_altitude_m)`` sends COMMAND_INT with its default
        frame GLOBAL_RELATIVE_ALT and the MSL altitude in z (mavlink/MAVSDK
        src/mavsdk/plugins/action/action_impl.cpp, src/mavsdk/core/mavlink_command_sender.h). It is
        written for PX4, which ignores a COMMAND_INT's frame (z copied to param7,
        src/modules/mavlink/mavlink_receiver.cpp) and, for a fixed wing, loiters at param7 as MSL
        (src/modules/navigator/navigator_main.cpp). ArduPlane does not implement DO_ORBIT (its
        COMMAND_INT handler answers UNSUPPORTED) and honours the frame of the commands it does take
        (DO_REPOSITION: relative plus home). Taking PX4's reading outright would misread a client that
        sends a correct relative altitude (20 km too low at this vehicle's airborne home); honouring the
        frame alone refuses MAVSDK (its 20 km MSL read as 40 km). The exception changes nothing for a
        correct relative z (it is in range, so honoured) and only rescues a value that would otherwise
        be refused. Its limit: an MSL altitude that is also a valid altitude above home is read as
        relative. At hale10's 20 km home that is an MSL z below 10 km (NAV_ALT_MAX - home), which no
        orbit of it asks for; at demo3's low home (about 150 m) every MSL z MAVSDK would send is also a
        valid relative one and is flown a home altitude too high, unannounced: pass MAVSDK the altitude
        above home there. A client that sends the altitude above home in frame 3 is read right at any
        home."""
        radius = p[0] if math.isfinite(p[0]) else 0.0
        if abs(radius) > 100000.0:
            raise Refusal(d.MAV_RESULT_DENIED, f"orbit radius {radius:.0f} m beyond 100 km")
        unset = (not math.isfinite(p[4]) or not math.isfinite(p[5])) if not c.is_int else \
            (p[4] == _INT32_MAX or p[5] == _INT32_MAX)
        if unset:
            est = v.fc.last_estimate
            if est is None or not est.position_valid:
                raise Refusal(d.MAV_RESULT_TEMPORARILY_REJECTED, "orbit: no position estimate for the centre")
            lat, lon = math.degrees(est.lat_rad), math.degrees(est.lon_rad)
        else:
            lat, lon = (p[4] / 1e7, p[5] / 1e7) if c.is_int else (p[4], p[5])
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise Refusal(d.MAV_RESULT_DENIED, f"orbit centre {lat}, {lon} deg out of range")
        alt, note = self._orbit_altitude(v, c, p[6])
        self._apply(v.modes.reposition(math.radians(lat), math.radians(lon), alt, radius or None))
        return [v.statustext(d.MAV_SEVERITY_NOTICE, note)] if note else []

    def _orbit_altitude(self, v, c, z: float) -> tuple[float, str]:
        """DO_ORBIT's altitude (m MSL; NaN: keep) and the STATUSTEXT announcing an MSL reading of a
        relative-frame z ("" if none); see :meth:`_orbit`. Refused (DENIED) when out of range either way."""
        if not math.isfinite(z):
            return float("nan"), ""
        frame = c.frame if c.is_int else d.MAV_FRAME_GLOBAL
        if frame not in (d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return self._altitude(z, frame, v), ""
        if v.modes.home is None:
            raise Refusal(d.MAV_RESULT_TEMPORARILY_REJECTED, "no home yet for a relative altitude")
        rel = z + v.modes.home[2]
        lo, hi = v.modes.p["NAV_ALT_MIN"], v.modes.p["NAV_ALT_MAX"]
        if lo <= rel <= hi:
            return rel, ""
        if lo <= z <= hi:
            return z, f"orbit: z {z:.0f} m taken as MSL (not above home)"
        # one STATUSTEXT (within its 50 characters), queued by the mode manager as its refusals are
        self._apply(v.modes.refuse(d.MAV_RESULT_DENIED, f"orbit: z {z:.0f} m outside {lo:.0f}..{hi:.0f} as MSL or rel"))

    def _rtl(self, v, c, p):
        self._apply(v.modes.set_mode(11, v.t_s))

    def _loiter(self, v, c, p):
        self._apply(v.modes.set_mode(12, v.t_s))

    def _mission_start(self, v, c, p):
        first, last = _finite("first item", p[0]), _finite("last item", p[1])
        if first < 0 or last < 0 or first != int(first) or last != int(last):
            raise Refusal(d.MAV_RESULT_DENIED, "first and last item must be non-negative integers")
        self._apply(v.modes.mission_start(int(first), int(last)))

    def _set_current(self, v, c, p):
        if self.missions is None:
            raise Refusal(d.MAV_RESULT_UNSUPPORTED, "no mission service")
        code, msgs = self.missions.command_set_current(p[0], p[1])
        if code != d.MAV_RESULT_ACCEPTED:
            raise Refusal(code, "item out of range or no mission")
        return msgs

    def _message_interval(self, v, c, p):
        msg_id, interval = _finite("message id", p[0]), _finite("interval", p[1])
        if msg_id != int(msg_id):
            raise Refusal(d.MAV_RESULT_DENIED, "message id must be an integer")
        ok, reason = v.telemetry.set_interval(int(msg_id), interval)
        if not ok:
            raise Refusal(d.MAV_RESULT_DENIED, reason)

    def _get_interval(self, v, c, p):
        msg_id = _finite("message id", p[0])
        return [d.MAVLink_message_interval_message(int(msg_id), v.telemetry.interval_us(int(msg_id)))]

    def _request_message(self, v, c, p):
        msg_id = _finite("message id", p[0])
        if msg_id == d.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [v.autopilot_version()]
        if msg_id == d.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self._get_interval(v, c, [p[1]])
        if int(msg_id) not in BUILDERS:
            raise Refusal(d.MAV_RESULT_DENIED, f"message {msg_id:.0f} cannot be requested")
        from .telemetry import build
        out = build(int(msg_id), v)
        if not out:
            raise Refusal(d.MAV_RESULT_TEMPORARILY_REJECTED, "no data for that message yet")
        return out

    def _get_home(self, v, c, p):
        return self._request_message(v, c, [float(d.MAVLINK_MSG_ID_HOME_POSITION)] + p[1:])

    def _capabilities(self, v, c, p):
        return [v.autopilot_version()]

    def _storage(self, v, c, p):
        """PREFLIGHT_STORAGE: param1 parameters (0 load, 1 save, 2/4 defaults), param2 mission (0 load,
        1 save, 2 clear; -1 or absent: nothing)."""
        if self.params is None:
            raise Refusal(d.MAV_RESULT_UNSUPPORTED, "no parameter service")
        out = []
        code, msgs = self.params.storage_command(p[0])
        out += msgs
        if code != d.MAV_RESULT_ACCEPTED:
            raise Refusal(code, "; ".join(m.text for m in msgs if m.get_type() == "STATUSTEXT") or "refused")
        if self.missions is not None and p[1] in (0.0, 1.0, 2.0):
            code, msgs = self.missions.storage_command(p[1])
            out += msgs
            if code != d.MAV_RESULT_ACCEPTED:
                raise Refusal(code, "mission storage failed")
        return out

    def _apply(self, result, announced: bool | None = None) -> None:
        """Turn a (ok or MAV_RESULT, reason) outcome into a refusal when it is not ACCEPTED. The mode
        manager announces its own refusals (``announced`` None: the outcome came from it when its event
        queue holds the reason); the vehicle's arming does not."""
        code, reason = _outcome(result)
        if code != d.MAV_RESULT_ACCEPTED:
            if announced is None:
                announced = bool(reason) and self.v.modes.queued(reason)
            raise Refusal(code, reason or "refused", announced=bool(announced and reason))


class CommandArgs:
    """A command in one shape for LONG and INT: id, 7 parameters, frame, and whether it was an INT."""

    __slots__ = ("command", "params", "frame", "is_int")

    def __init__(self, command: int, params, frame: int, is_int: bool):
        self.command, self.params, self.frame, self.is_int = int(command), [float(x) for x in params], int(frame), is_int


_HANDLERS = {
    d.MAV_CMD_DO_SET_MODE: CommandHandler._set_mode,
    d.MAV_CMD_COMPONENT_ARM_DISARM: CommandHandler._arm,
    d.MAV_CMD_DO_CHANGE_ALTITUDE: CommandHandler._change_altitude,
    d.MAV_CMD_GUIDED_CHANGE_ALTITUDE: CommandHandler._guided_altitude,
    d.MAV_CMD_GUIDED_CHANGE_HEADING: CommandHandler._guided_heading,
    d.MAV_CMD_DO_CHANGE_SPEED: CommandHandler._change_speed,
    d.MAV_CMD_GUIDED_CHANGE_SPEED: CommandHandler._change_speed,
    d.MAV_CMD_DO_REPOSITION: CommandHandler._reposition,
    d.MAV_CMD_DO_ORBIT: CommandHandler._orbit,
    d.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandHandler._rtl,
    d.MAV_CMD_NAV_LOITER_UNLIM: CommandHandler._loiter,
    d.MAV_CMD_MISSION_START: CommandHandler._mission_start,
    d.MAV_CMD_DO_SET_MISSION_CURRENT: CommandHandler._set_current,
    d.MAV_CMD_SET_MESSAGE_INTERVAL: CommandHandler._message_interval,
    d.MAV_CMD_GET_MESSAGE_INTERVAL: CommandHandler._get_interval,
    d.MAV_CMD_REQUEST_MESSAGE: CommandHandler._request_message,
    d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandHandler._capabilities,
    d.MAV_CMD_GET_HOME_POSITION: CommandHandler._get_home,
    d.MAV_CMD_PREFLIGHT_STORAGE: CommandHandler._storage,
}
