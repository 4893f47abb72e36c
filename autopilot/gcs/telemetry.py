"""Telemetry for ground stations: MAVLink messages built from the vehicle's state, sent at set rates.

Builders take a :class:`autopilot.vehicle.Vehicle` (estimate, mode, mission, commands, loop timing) and
return dialect message objects; the :class:`TelemetryScheduler` decides which are due. Rates are per
message id: a default table (``DEFAULT_RATES_HZ``), changed at run time by MAV_CMD_SET_MESSAGE_INTERVAL
(interval in us; -1 stops a stream, 0 restores the default) and requested once by MAV_CMD_REQUEST_MESSAGE.
The scheduler runs on the vehicle's clock (simulation time in lockstep), so a lockstep flight at 40x
real time sends 40x as many messages per wall second, as ArduPilot's SITL does.

Units at this edge are MAVLink's (degE7, mm, cm/s, cdeg); the vehicle's state is SI.

Servo outputs (SERVO_OUTPUT_RAW, ports 0..3 of 16 channels, channel i = the i-th name of
:func:`autopilot.interface.channels.channel_names`): surfaces 1500 us + 500 us x deflection / ACT limit (trailing edge
down positive), engines 1000 us (thrust_min) .. 2000 us (thrust_max).
"""

from __future__ import annotations

import math
import time

import numpy as np

from autopilot.interface.channels import CHANNELS_PER_AIRCRAFT, THRUST
from autopilot.interface.mavlink import dialect as d

US_NEUTRAL, US_HALF_RANGE = 1500.0, 500.0

DEFAULT_RATES_HZ = {
    d.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    d.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    d.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    d.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    d.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    d.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    d.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    d.MAVLINK_MSG_ID_ALTITUDE: 2.0,
    d.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 2.0,
    d.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 2.0,
    d.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    d.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    d.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    d.MAVLINK_MSG_ID_MBA_FORMATION_SHAPE: 5.0,
    d.MAVLINK_MSG_ID_MBA_LOOP_TIMING: 1.0,
}
"""Default stream rates (Hz) by message id."""

_EPOCH_2015_S = 1420070400.0


def _deg(rad: float) -> float:
    return math.degrees(rad)


def _i(value: float, lo: int, hi: int, default: int = 0) -> int:
    """``value`` rounded and clamped into the field's integer range (NaN -> ``default``)."""
    if not math.isfinite(value):
        return default
    return int(max(lo, min(hi, round(value))))


def _f(value: float) -> float:
    return float(value) if math.isfinite(value) else float("nan")


STICK_MODES = (0, 5)
"""MANUAL and FBWA: the modes that read the sticks (no stick mixing in the others)."""
NAV_MODES = (10, 11, 12, 15)
"""AUTO, RTL, LOITER, GUIDED: ArduPlane says GUIDED_ENABLED in them."""


def base_mode(mode: int, armed: bool) -> int:
    """HEARTBEAT base_mode flags as ArduPlane sets them (with STICK_MIXING 0, as this vehicle mixes no
    sticks into the guidance modes): CUSTOM_MODE_ENABLED always; MANUAL_INPUT in MANUAL and FBWA;
    STABILIZE in every mode but MANUAL and INITIALISING; GUIDED in AUTO, RTL, LOITER and GUIDED (never
    AUTO_ENABLED: ArduPlane does not claim it either); SAFETY_ARMED when armed and not initialising."""
    base = d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mode in STICK_MODES:
        base |= d.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if mode not in (0, 16):
        base |= d.MAV_MODE_FLAG_STABILIZE_ENABLED
    if mode in NAV_MODES:
        base |= d.MAV_MODE_FLAG_GUIDED_ENABLED
    if armed and mode != 16:
        base |= d.MAV_MODE_FLAG_SAFETY_ARMED
    return base


def heartbeat(v) -> d.MAVLink_heartbeat_message:
    """HEARTBEAT: fixed wing, ArduPlane custom mode numbers and base_mode flags (:func:`base_mode`), state;
    the autopilot field says ArduPilot when GCS_APM_COMPAT is 1 (ground stations then use the ArduPlane
    mode table and mission conventions this vehicle follows), generic otherwise."""
    mode = v.modes.mode
    base = base_mode(mode, v.armed)
    autopilot = d.MAV_AUTOPILOT_ARDUPILOTMEGA if v.apm_compat else d.MAV_AUTOPILOT_GENERIC
    return d.MAVLink_heartbeat_message(d.MAV_TYPE_FIXED_WING, autopilot, base, int(mode), v.system_status(), 3)


def sys_status(v) -> d.MAVLink_sys_status_message:
    """SYS_STATUS: sensors present / enabled / healthy from the estimator's health; load from the loop
    (mean compute time in 0.1 % of the period), errors_count1 its overruns and errors_count2 its missed
    deadlines since the start (mod 2^16; autopilot.overload), errors_count3 the loops whose non-finite
    commands were replaced by the last finite ones (autopilot.vehicle.Vehicle.loop).

    No geofence: its bit is neither present nor enabled but healthy, as ArduPilot sends it without a
    fence (MAVProxy announces "fence breach" when a fence bit turns unhealthy)."""
    present, healthy = v.sensor_bits()
    healthy |= d.MAV_SYS_STATUS_GEOFENCE
    loop = v.loop_summary()
    load = 0 if not math.isfinite(loop.compute_mean_s) else loop.compute_mean_s / v.fc.dt_s * 1000.0
    return d.MAVLink_sys_status_message(present, present, healthy, _i(load, 0, 65535), 0, -1, -1,
                                        0, 0, loop.overruns & 0xFFFF, loop.missed & 0xFFFF,
                                        getattr(v, "nonfinite_commands", 0) & 0xFFFF, 0)


def system_time(v) -> d.MAVLink_system_time_message:
    return d.MAVLink_system_time_message(int(time.time() * 1e6), _i(v.t_s * 1000.0, 0, 2**32 - 1))


def attitude(v):
    est = v.fc.last_estimate
    if est is None:
        return None
    m = v.fc.af.root_index
    e, w = est.euler_rad[m], est.rates_body_rad_s[m]
    return d.MAVLink_attitude_message(v.time_boot_ms(), float(e[0]), float(e[1]), float(e[2]),
                                      float(w[0]), float(w[1]), float(w[2]))


def global_position_int(v):
    est = v.fc.last_estimate
    if est is None or not est.position_valid:
        return None
    home_alt = v.modes.home[2] if v.modes.home is not None else est.origin_alt_m
    vel = est.velocity_ned_m_s
    return d.MAVLink_global_position_int_message(
        v.time_boot_ms(), _i(_deg(est.lat_rad) * 1e7, -900000000, 900000000),
        _i(_deg(est.lon_rad) * 1e7, -1800000000, 1800000000), _i(est.altitude_m * 1e3, -2**31, 2**31 - 1),
        _i((est.altitude_m - home_alt) * 1e3, -2**31, 2**31 - 1), _i(vel[0] * 100, -32768, 32767),
        _i(vel[1] * 100, -32768, 32767), _i(vel[2] * 100, -32768, 32767),
        _i(_deg(est.heading_rad) % 360.0 * 100, 0, 35999))


def gps_raw_int(v):
    g = v.last_gps
    if g is None:
        return d.MAVLink_gps_raw_int_message(0, d.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, 65535, 65535, 65535, 65535, 0)
    vel = np.asarray(g.vel_ned_m_s, float)
    cog = _deg(math.atan2(vel[1], vel[0])) % 360.0
    return d.MAVLink_gps_raw_int_message(
        int(g.t_s * 1e6), int(g.fix_type), _i(_deg(g.lat_rad) * 1e7, -900000000, 900000000),
        _i(_deg(g.lon_rad) * 1e7, -1800000000, 1800000000), _i(g.alt_m * 1e3, -2**31, 2**31 - 1),
        65535, 65535, _i(math.hypot(vel[0], vel[1]) * 100, 0, 65534), _i(cog * 100, 0, 35999),
        255)  # satellites: unknown (HIL_GPS carries no count to the flight code)


def vfr_hud(v):
    est = v.fc.last_estimate
    if est is None:
        return None
    af = v.fc.af
    t = np.asarray(v.fc.commands[THRUST::CHANNELS_PER_AIRCRAFT], float)
    throttle = (t.mean() - af.engine.thrust_min_n) / (af.engine.thrust_max_n - af.engine.thrust_min_n) * 100
    return d.MAVLink_vfr_hud_message(_f(est.airspeed_m_s), _f(est.ground_speed_m_s),
                                     _i(_deg(est.heading_rad) % 360.0, 0, 359), _i(throttle, 0, 100),
                                     _f(est.altitude_m), _f(-est.velocity_ned_m_s[2]))


def altitude(v):
    """ALTITUDE (m): monotonic and AMSL the estimated altitude, local above the estimator's origin, relative
    above home; no terrain (NaN)."""
    est = v.fc.last_estimate
    if est is None or not math.isfinite(est.altitude_m):
        return None
    home_alt = v.modes.home[2] if v.modes.home is not None else est.origin_alt_m
    return d.MAVLink_altitude_message(_i(est.t_s * 1e6, 0, 2**63 - 1), _f(est.altitude_m), _f(est.altitude_m),
                                      _f(est.altitude_m - est.origin_alt_m), _f(est.altitude_m - home_alt),
                                      float("nan"), float("nan"))


def nav_controller_output(v):
    oc, mm = v.fc.last_outer, v.modes
    nav_roll = _deg(oc.bank_cmd) if oc is not None else 0.0
    nav_pitch = _deg(oc.theta_cmd) if oc is not None else 0.0
    return d.MAVLink_nav_controller_output_message(
        _f(nav_roll), _f(nav_pitch), _i(_deg(mm.nav_bearing_rad), -32768, 32767),
        _i(_deg(mm.target_bearing_rad), -32768, 32767), _i(mm.wp_dist_m, 0, 65535), _f(mm.alt_error_m),
        _f(v.airspeed_error_m_s()), _f(mm.xtrack_error_m))


def servo_output_raw(v) -> list:
    """SERVO_OUTPUT_RAW for every actuator channel, 16 per message (port 0, 1, ...)."""
    af = v.fc.af
    c = np.asarray(v.fc.commands, float)
    us = np.empty(c.size)
    surf = np.ones(c.size, bool)
    surf[THRUST::CHANNELS_PER_AIRCRAFT] = False
    us[surf] = US_NEUTRAL + US_HALF_RANGE * c[surf] / af.actuators.limit_rad
    span = af.engine.thrust_max_n - af.engine.thrust_min_n
    us[~surf] = 1000.0 + 1000.0 * (c[~surf] - af.engine.thrust_min_n) / span
    out = []
    t_us = _i(v.t_s * 1e6, 0, 2**32 - 1)
    for port in range(math.ceil(c.size / 16)):
        vals = [_i(x, 0, 65535) for x in us[16 * port:16 * port + 16]]
        vals += [0] * (16 - len(vals))
        out.append(d.MAVLink_servo_output_raw_message(t_us, port, *vals))
    return out


def home_position(v):
    h = v.modes.home
    if h is None:
        return None
    return d.MAVLink_home_position_message(_i(_deg(h[0]) * 1e7, -900000000, 900000000),
                                           _i(_deg(h[1]) * 1e7, -1800000000, 1800000000),
                                           _i(h[2] * 1e3, -2**31, 2**31 - 1), 0.0, 0.0, 0.0,
                                           [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.t_s * 1e6))


def extended_sys_state(v):
    return d.MAVLink_extended_sys_state_message(d.MAV_VTOL_STATE_UNDEFINED, d.MAV_LANDED_STATE_IN_AIR)


def mission_current(v):
    """MISSION_CURRENT: seq, total without the home item (65535: no mission), state, mission mode."""
    m, mm = v.mission, v.modes
    if not m.flyable:
        return d.MAVLink_mission_current_message(0, 65535, d.MISSION_STATE_NO_MISSION, 0)
    auto = mm.mode == 10
    state = d.MISSION_STATE_ACTIVE if auto else d.MISSION_STATE_PAUSED if mm.current_seq > m.start_seq \
        else d.MISSION_STATE_NOT_STARTED
    return d.MAVLink_mission_current_message(max(0, int(mm.current_seq)), m.total, state, int(auto))


def formation_shape(v):
    """MBA_FORMATION_SHAPE: neighbour bank and pitch differences, local airspeeds along the span and the
    stall margin c_l / c_l,max of every aircraft from its own sensors (:mod:`autopilot.stall`)."""
    est = v.fc.last_estimate
    if est is None:
        return None
    n = v.fc.af.n
    e = est.euler_rad
    bank = np.full(9, np.nan)
    pitch = np.full(9, np.nan)
    bank[:n - 1] = np.diff(e[:, 0])
    pitch[:n - 1] = np.diff(e[:, 1])
    local = np.full(10, np.nan)
    local[:n] = local_airspeeds(v)
    stall = np.full(10, np.nan)
    sm = getattr(v.fc, "stall", None)
    if sm is not None:
        stall[:n] = sm.margin[:n]
    return d.MAVLink_mba_formation_shape_message(int(est.t_s * 1e6), bank.tolist(), pitch.tolist(),
                                                 float(np.nanmin(local)),
                                                 float(np.abs(est.rates_body_rad_s[:, 2]).max()), n - 1,
                                                 local.tolist(), stall.tolist())


def local_airspeeds(v) -> np.ndarray:
    """Estimated true airspeed of every aircraft (m/s): V - r y_k, y_k spanwise from the formation centre."""
    est = v.fc.last_estimate
    af = v.fc.af
    y = (np.arange(af.n) - (af.n - 1) / 2.0) * af.wing.span_m
    r = float(est.rates_body_rad_s[af.root_index, 2])
    return est.airspeed_m_s - r * y


def loop_timing(v):
    s = v.loop_summary()

    def us(x):
        return _i(x * 1e6, 0, 2**32 - 1)

    return d.MAVLink_mba_loop_timing_message(int(v.t_s * 1e6), s.loops, s.overruns, us(s.period_mean_s),
                                             us(s.period_max_s), us(s.period_p99_s), us(s.compute_mean_s),
                                             us(s.compute_max_s), us(s.compute_p99_s))


BUILDERS = {
    d.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    d.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    d.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    d.MAVLINK_MSG_ID_ATTITUDE: attitude,
    d.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    d.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    d.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    d.MAVLINK_MSG_ID_ALTITUDE: altitude,
    d.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    d.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    d.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    d.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    d.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    d.MAVLINK_MSG_ID_MBA_FORMATION_SHAPE: formation_shape,
    d.MAVLINK_MSG_ID_MBA_LOOP_TIMING: loop_timing,
}
"""Message id -> builder(vehicle) returning a message, a list of messages, or None (nothing to say)."""


def build(msg_id: int, v) -> list:
    """The messages of ``msg_id`` now (an empty list when the vehicle has nothing to say)."""
    out = BUILDERS[msg_id](v)
    return [] if out is None else out if isinstance(out, list) else [out]


class TelemetryScheduler:
    """Which streams are due at vehicle time ``t_s``; intervals set per message id."""

    def __init__(self, rates_hz: dict | None = None):
        self.interval_s = {k: 1.0 / r for k, r in (rates_hz or DEFAULT_RATES_HZ).items() if r > 0}
        self._next: dict[int, float] = {}
        self.slowdown = 1.0
        """Every interval times this (autopilot.overload sheds telemetry by 2 while the CPU is overloaded)."""

    def set_interval(self, msg_id: int, interval_us: float) -> tuple[bool, str]:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 default, else the interval in us (>= 1 ms)."""
        if msg_id not in BUILDERS:
            return False, f"message {msg_id} is not a stream of this vehicle"
        if not math.isfinite(interval_us) or not (interval_us in (-1, 0) or 1000 <= interval_us <= 60e6):
            return False, f"interval {interval_us} us out of range (-1, 0 or 1000..60e6)"
        if interval_us == -1:
            self.interval_s.pop(msg_id, None)
        elif interval_us == 0:
            rate = DEFAULT_RATES_HZ.get(msg_id, 0.0)
            if rate > 0:
                self.interval_s[msg_id] = 1.0 / rate
            else:
                self.interval_s.pop(msg_id, None)
        else:
            self.interval_s[msg_id] = interval_us / 1e6
        self._next.pop(msg_id, None)
        return True, ""

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL's answer: the interval (us), -1 when the stream is off."""
        s = self.interval_s.get(msg_id)
        return -1 if s is None else int(round(s * 1e6))

    def due(self, t_s: float) -> list[int]:
        """The message ids due at ``t_s`` (s, vehicle time); each is rescheduled one interval on."""
        out = []
        for msg_id, dt in self.interval_s.items():
            dt = dt * self.slowdown
            nxt = self._next.get(msg_id)
            if nxt is None or t_s >= nxt:
                out.append(msg_id)
                self._next[msg_id] = (t_s if nxt is None or t_s - nxt > dt else nxt) + dt
        return out
