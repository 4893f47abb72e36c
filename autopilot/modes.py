"""Flight modes, mission execution and failsafes, free of I/O: estimate in, :class:`Demand` out.

:class:`ModeManager` turns the estimate into what the control laws hold (:class:`autopilot.messages.Demand`)
once per loop, executes the mission (:mod:`autopilot.mission`), answers the ground station's commands
with ``(MAV_RESULT, reason)`` and queues ``(severity, text)`` events for STATUSTEXT. Geometry and guidance
laws are in :mod:`autopilot.navigation`. Mode numbers are ArduPlane's ``custom_mode`` numbers, so that
pymavlink's ``mode_mapping()`` (fixed wing, non-PX4), MAVProxy's ``mode NAME`` and MAVSDK name them.

Every heading the guidance modes command is slewed at the turn rate the heading law can fly (g tan(bank
limit) / V, within YAW_RATE_MAX): a heading step becomes a turn at the largest rate, never a demand the
formation cannot follow. Loiter circles are never tighter than that turn rate allows in the present wind
(:func:`autopilot.navigation.min_turn_radius`); a smaller radius asked for is enlarged, with an event.

The modes, how to enter them and the failsafes are tabled in README.md ("Flight modes").

Angles rad, lengths m, altitudes m above MSL unless stated (the command layer converts frames), times s.
"""

from __future__ import annotations

import math

from autopilot.interface.mavlink import dialect as d

from .guidance import bank_limit, wrap_pi
from .messages import Demand, Estimate
from .params import cruise_airspeed_m_s
from . import navigation as nav

MANUAL, FBWA, CRUISE, AUTO, RTL, LOITER, GUIDED, INITIALISING = 0, 5, 7, 10, 11, 12, 15, 16
MODE_NAMES = {MANUAL: "MANUAL", FBWA: "FBWA", CRUISE: "CRUISE", AUTO: "AUTO", RTL: "RTL", LOITER: "LOITER",
              GUIDED: "GUIDED", INITIALISING: "INITIALISING"}
"""Supported modes by ArduPlane custom_mode number (pymavlink mode_mapping_apm)."""
MODE_NUMBERS = {v: k for k, v in MODE_NAMES.items()}
NAV_MODES = (AUTO, RTL, LOITER, GUIDED)
"""Modes that need a position estimate."""

ACCEPTED, TEMP_REJECTED, DENIED, FAILED = (d.MAV_RESULT_ACCEPTED, d.MAV_RESULT_TEMPORARILY_REJECTED,
                                           d.MAV_RESULT_DENIED, d.MAV_RESULT_FAILED)
INFO, NOTICE, WARNING, CRITICAL = (d.MAV_SEVERITY_INFO, d.MAV_SEVERITY_NOTICE, d.MAV_SEVERITY_WARNING,
                                   d.MAV_SEVERITY_CRITICAL)

_RELATIVE_FRAMES = (d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_POSITION_FRAMES = (d.MAV_FRAME_GLOBAL, d.MAV_FRAME_GLOBAL_INT) + _RELATIVE_FRAMES
_WP, _LUNLIM, _LTURNS, _LTIME, _RTL = (d.MAV_CMD_NAV_WAYPOINT, d.MAV_CMD_NAV_LOITER_UNLIM,
                                       d.MAV_CMD_NAV_LOITER_TURNS, d.MAV_CMD_NAV_LOITER_TIME,
                                       d.MAV_CMD_NAV_RETURN_TO_LAUNCH)
_JUMP, _SPEED = d.MAV_CMD_DO_JUMP, d.MAV_CMD_DO_CHANGE_SPEED
_NAV_CMDS = (_WP, _LUNLIM, _LTURNS, _LTIME, _RTL)
_LOITERS = (_LUNLIM, _LTURNS, _LTIME)
SURFACE_SCALE_RAD = 10.0 * math.pi / 180.0
THRUST_SCALE_N = 50.0
"""Full stick without law limits given: the normalisation of the design (10 deg, 50 N)."""


def _finite(*xs) -> bool:
    try:
        return all(math.isfinite(float(x)) for x in xs)
    except (TypeError, ValueError):
        return False


class _Circle:
    """A loiter: centre (lat, lon rad), asked radius (m), direction (+1 clockwise), altitude (m MSL)."""

    __slots__ = ("lat", "lon", "radius", "direction", "alt", "established", "t0", "swept", "gamma", "announced")

    def __init__(self, lat, lon, radius, direction, alt):
        self.lat, self.lon, self.radius, self.direction, self.alt = lat, lon, abs(radius), direction, alt
        self.established, self.t0, self.swept, self.gamma, self.announced = False, 0.0, 0.0, None, False


class ModeManager:
    """The flight modes of one vehicle (module docstring). Not thread-safe: call from the loop.

    ``params``: :class:`autopilot.params.ParamStore`; ``half_span_m``: the formation's half span (yaw-
    rate limit); ``mission``: an :class:`autopilot.mission.Mission` (any object with ``items`` and
    ``current``; ``start_seq`` / ``home_item`` honoured when present); ``theta_trim_rad``: trim pitch
    (FBWA centre); ``law_names`` / ``law_limits`` (lo, hi lists): the inner loop's inputs and bounds
    (``FlightCode.names``, ``flight.law_limits``) for MANUAL's stick mapping; ``design_airspeed_m_s``:
    the airframe's design airspeed, the cruise speed when AIRSPD_CRUISE is 0.
    """

    def __init__(self, params, half_span_m: float, mission=None, *, theta_trim_rad: float = 0.0,
                 law_names=(), law_limits=None, design_airspeed_m_s: float = 33.15):
        self.p = params
        self.design_airspeed_m_s = float(design_airspeed_m_s)
        self.half_span_m = float(half_span_m)
        self.mission = mission
        self.theta_trim = float(theta_trim_rad)
        self.law_names = [str(n) for n in law_names]
        self.law_limits = law_limits
        self._mode = INITIALISING
        self._events: list[tuple[int, str]] = []
        self._reached: list[int] = []
        self.home: tuple[float, float, float] | None = None
        self.reached_seq = -1
        self._est: Estimate | None = None
        self._ready = False
        self._t = None
        self._psi_cmd: float | None = None
        self._alt = float("nan")
        self._hdg = float("nan")
        self._hdg_course = False
        self._speed: float | None = None
        self._circle: _Circle | None = None
        self._guided_heading = False
        self._sticks = (0.0, 0.0, 0.0, 0.0)
        self._pos_bad_since: float | None = None
        self._gcs_last: float | None = None
        self.gcs_failsafe = False
        self.position_failsafe = False
        self._att_ok: bool | None = None
        self._pos_ok: bool | None = None
        self._mission_done = False
        # AUTO
        self._last_seq: int | None = None
        self._jumps: dict[int, int] = {}
        self._leg_start: tuple[float, float] | None = None
        self._item_seq: int | None = None
        self._target: tuple[float, float, float] | None = None
        # telemetry
        self.nav_bearing_rad = 0.0
        self.target_bearing_rad = 0.0
        self.wp_dist_m = 0.0
        self.alt_error_m = 0.0
        self.xtrack_error_m = 0.0

    # ------------------------------------------------------------------ telemetry
    @property
    def mode(self) -> int:
        """The active mode (ArduPlane custom_mode number)."""
        return self._mode

    @property
    def mode_name(self) -> str:
        return MODE_NAMES[self._mode]

    @property
    def failsafe(self) -> bool:
        """A failsafe is active (GCS heartbeat lost, or navigation lost its position)."""
        return self.gcs_failsafe or self.position_failsafe

    @property
    def current_seq(self) -> int:
        return int(self.mission.current) if self.mission is not None else 0

    @property
    def cruise_airspeed_m_s(self) -> float:
        """AIRSPD_CRUISE, or the design airspeed when it is 0 (m/s)."""
        return cruise_airspeed_m_s(self.p, self.design_airspeed_m_s)

    @property
    def speed_target_m_s(self) -> float:
        return self.cruise_airspeed_m_s if self._speed is None else self._speed

    @property
    def altitude_target_m(self) -> float:
        return self._alt

    def pop_events(self) -> list[tuple[int, str]]:
        """Queued (MAV_SEVERITY, text) for STATUSTEXT, oldest first; the queue is emptied."""
        ev, self._events = self._events, []
        return ev

    def pop_reached(self) -> list[int]:
        """Mission items reached (seq) since the last call, for MISSION_ITEM_REACHED."""
        r, self._reached = self._reached, []
        return r

    def _event(self, severity: int, text: str) -> None:
        self._events.append((int(severity), text))

    def _refuse(self, code: int, reason: str) -> tuple[int, str]:
        self._event(WARNING, reason)
        return code, reason

    # ------------------------------------------------------------------ mode changes
    def _possible(self, mode: int) -> str | None:
        """Why ``mode`` cannot be entered now (None: it can)."""
        if mode not in MODE_NAMES or mode == INITIALISING:
            return f"mode {mode} not supported"
        if mode == MANUAL:
            return None if self.law_names else "MANUAL: the law inputs are not known"
        if not self._ready or self._est is None:
            return f"{MODE_NAMES[mode]}: estimate not ready"
        if mode in NAV_MODES:
            if not self._est.position_valid:
                return f"{MODE_NAMES[mode]}: no position estimate"
            if self.home is None:
                return f"{MODE_NAMES[mode]}: no home"
        if mode == AUTO:
            return self._mission_problem()
        return None

    def set_mode(self, mode, t_s: float | None = None) -> tuple[bool, str]:
        """Ground-station mode change (DO_SET_MODE / SET_MODE): (ok, reason); refused changes nothing."""
        try:
            mode = int(mode)
        except (TypeError, ValueError, OverflowError):
            return False, self._refuse(DENIED, f"mode {mode!r} not a number")[1]
        if mode == self._mode:
            return True, f"already in {MODE_NAMES[mode]}"
        why = self._possible(mode)
        if why is not None:
            return False, self._refuse(DENIED, f"mode change refused: {why}")[1]
        self._enter(mode, "by the ground station")
        return True, ""

    def _enter(self, mode: int, why: str) -> None:
        """Switch to ``mode`` (checked by the caller) and set up its targets from the estimate."""
        est = self._est
        old = self._mode
        if old in (MANUAL, FBWA, INITIALISING) or self._psi_cmd is None:
            self._psi_cmd = est.heading_rad if est is not None else None
        if est is not None and (old in (MANUAL, FBWA, INITIALISING) or not math.isfinite(self._alt)):
            self._alt = est.altitude_m
        self._mode = mode
        self._circle, self._guided_heading = None, False
        if est is not None:
            if mode == CRUISE:
                self._alt, self._hdg, self._hdg_course = est.altitude_m, est.heading_rad, False
            elif mode == LOITER:
                self._alt = est.altitude_m
                self._circle = self._new_circle(est.lat_rad, est.lon_rad, self.p["LOITER_RAD"], None, self._alt)
            elif mode == GUIDED:
                self._alt = est.altitude_m
                self._circle = self._new_circle(est.lat_rad, est.lon_rad, self.p["LOITER_RAD"], None, self._alt)
            elif mode == RTL:
                self._circle = self._new_circle(self.home[0], self.home[1], self.p["LOITER_RAD"], None,
                                                self._rtl_alt())
            elif mode == AUTO:
                self._auto_begin()
        self._event(NOTICE if why.startswith("by") else WARNING, f"mode {MODE_NAMES[mode]} ({why})")

    def _enter_or_cruise(self, mode: int, why: str) -> None:
        """Failsafe switch: ``mode`` if possible, else CRUISE (heading hold), else stay (announced)."""
        if mode == self._mode:
            return
        if self._possible(mode) is None:
            self._enter(mode, why)
        elif self._possible(CRUISE) is None:
            if self._mode != CRUISE:
                self._enter(CRUISE, why + f"; {MODE_NAMES[mode]} impossible: {self._possible(mode)}")
        else:
            self._event(CRITICAL, f"{why}: no mode possible, staying in {self.mode_name}")

    def _rtl_alt(self) -> float:
        rel = self.p["RTL_ALT"]
        if rel >= 0 and self.home is not None:
            return self.home[2] + rel
        return self._alt if math.isfinite(self._alt) else self._est.altitude_m

    def _new_circle(self, lat, lon, radius_m, direction, alt) -> _Circle:
        if direction is None:
            direction = -1 if self.p["LOITER_CCW"] >= 0.5 else 1
        r = abs(radius_m) if radius_m else self.p["LOITER_RAD"]
        c = _Circle(lat, lon, r, direction, alt)
        rmin = self._min_radius()
        if r < rmin:
            self._event(NOTICE, f"loiter radius {r:.0f} m below the {rmin:.0f} m the formation can fly "
                                f"(yaw-rate limit, wind): circling at {rmin:.0f} m")
        return c

    # ------------------------------------------------------------------ the loop
    def step(self, t_s: float, est: Estimate | None, ready: bool) -> Demand:
        """One loop at ``t_s`` (s): the demand for the control laws (``ready``: FlightCode.ready)."""
        dt = 0.0 if self._t is None else max(0.0, min(1.0, t_s - self._t))
        self._t = t_s
        self._est, self._ready = est, bool(ready) and est is not None
        if est is None:
            return Demand("trim")
        if self.home is None and self._ready and est.position_valid:
            self.home = (est.lat_rad, est.lon_rad, est.altitude_m)
            self._event(INFO, f"home set: {math.degrees(est.lat_rad):.7f} {math.degrees(est.lon_rad):.7f} "
                              f"{est.altitude_m:.1f} m")
        if self._att_ok is None:
            self._att_ok, self._pos_ok = est.attitude_valid, est.position_valid
        if self._mode == INITIALISING:
            if not self._ready:
                self._att_ok, self._pos_ok = est.attitude_valid, est.position_valid
                return Demand("trim")
            self._engage_initial()
        self._watch_estimate(est)
        self._watch_gcs(t_s)
        return self._demand(est, dt)

    def _engage_initial(self) -> None:
        want = int(self.p["INITIAL_MODE"])
        why = self._possible(want) if want in MODE_NAMES else f"mode {want} not supported"
        if why is None:
            self._enter(want, "initial mode")
        else:
            self._event(WARNING, f"INITIAL_MODE {want}: {why}; CRUISE instead")
            self._enter(CRUISE, "initial mode")

    def _watch_estimate(self, est: Estimate) -> None:
        if est.attitude_valid != self._att_ok:
            self._att_ok = est.attitude_valid
            self._event(CRITICAL if not est.attitude_valid else NOTICE,
                        "attitude estimate lost: laws hold the last commands" if not est.attitude_valid
                        else "attitude estimate back")
        pos_valid = est.position_valid
        if not pos_valid:  # a short loss (a navigation-filter restart on the next fixes) is ridden through
            self._pos_bad_since = self._t if self._pos_bad_since is None else self._pos_bad_since
            pos_valid = self._t - self._pos_bad_since < self.p["FS_POS_TIMEOUT"]
        else:
            self._pos_bad_since = None
        if pos_valid != self._pos_ok:
            self._pos_ok = pos_valid
            if not pos_valid:
                if self._mode in NAV_MODES:
                    self.position_failsafe = True
                    self._alt = self._alt if math.isfinite(self._alt) else est.altitude_m
                    alt, psi = self._alt, est.heading_rad
                    self._enter(CRUISE, "failsafe: position estimate lost, heading hold")
                    self._alt, self._hdg = alt, psi
                else:
                    self._event(WARNING, "position estimate lost")
            else:
                self.position_failsafe = False
                self._event(NOTICE, f"position estimate back (staying in {self.mode_name})")

    def gcs_heartbeat(self, t_s: float) -> None:
        """A ground-station HEARTBEAT arrived at ``t_s`` (s, the loop's clock)."""
        if not _finite(t_s):
            return
        self._gcs_last = float(t_s)
        if self.gcs_failsafe:
            self.gcs_failsafe = False
            self._event(NOTICE, f"GCS failsafe cleared: staying in {self.mode_name} until the GCS changes mode")

    def _watch_gcs(self, t_s: float) -> None:
        if self._gcs_last is None or self.gcs_failsafe:
            return
        timeout = self.p["FS_GCS_TIMEOUT"]
        if t_s - self._gcs_last <= timeout:
            return
        self.gcs_failsafe = True
        action = int(self.p["FS_GCS_ACTION"])
        why = f"failsafe: GCS heartbeat lost for {timeout:g} s"
        if action == 0:
            self._event(CRITICAL, f"{why}: continuing in {self.mode_name}")
        elif action == 1:
            if self._mode in (LOITER, RTL):
                self._event(CRITICAL, f"{why}: staying in {self.mode_name}")
            else:
                self._event(CRITICAL, why)
                self._enter_or_cruise(LOITER, why)
        else:
            if self._mode == RTL:
                self._event(CRITICAL, f"{why}: staying in RTL")
            else:
                self._event(CRITICAL, why)
                self._enter_or_cruise(RTL, why)

    # ------------------------------------------------------------------ demands
    def _airspeed(self, est) -> float:
        return est.airspeed_m_s if est.airspeed_valid and est.airspeed_m_s > 1.0 else self.speed_target_m_s

    def _wind(self, est) -> tuple[float, float]:
        if not est.wind_valid:
            return 0.0, 0.0
        return float(est.wind_ned_m_s[0]), float(est.wind_ned_m_s[1])

    def _min_radius(self) -> float:
        est = self._est
        v = self.speed_target_m_s if est is None else self._airspeed(est)
        w = 0.0 if est is None else math.hypot(*self._wind(est))
        return nav.min_turn_radius(self.p, v, self.half_span_m, w)

    def _restart_slew(self, heading_des: float) -> None:
        """A new heading target that lies on the other side of the present heading from the slewed command
        (a reversal while the command leads the turn) restarts the slew from the present heading, so the
        formation turns the new way at once instead of first following the old command back."""
        est = self._est
        if self._psi_cmd is None or est is None:
            return
        lead = wrap_pi(self._psi_cmd - est.heading_rad)
        if lead * wrap_pi(heading_des - est.heading_rad) < 0.0:
            self._psi_cmd, self._psi_rate = est.heading_rad, 0.0

    def _guidance(self, est, dt: float, heading_des: float) -> Demand:
        """Slew the heading command toward ``heading_des`` at the flyable turn rate; the guidance demand."""
        if self._psi_cmd is None:
            self._psi_cmd, self._psi_rate = est.heading_rad, 0.0
        rate = nav.turn_rate_max(self.p, self._airspeed(est), self.half_span_m)
        self._psi_cmd, self._psi_rate = nav.slew_heading(self._psi_cmd, getattr(self, "_psi_rate", 0.0), heading_des,
                                                         rate, self.p.si("TURN_ACC"), dt)
        self.nav_bearing_rad = self._psi_cmd
        self.alt_error_m = self._alt - est.altitude_m
        return Demand("guidance", altitude_m=self._alt, heading_rad=self._psi_cmd,
                      airspeed_m_s=self.speed_target_m_s)

    def _demand(self, est: Estimate, dt: float) -> Demand:
        m = self._mode
        if m == MANUAL:
            self._psi_cmd = None
            return Demand("manual", manual=self._manual_vector())
        if m == FBWA:
            self._psi_cmd = None
            x, y, z, _ = self._sticks
            lim = self.p.si("PITCH_LIM")
            bank = bank_limit(self.p, self._airspeed(est), self.half_span_m)
            v = self.speed_target_m_s + z * self.p["AIRSPD_DEV_MAX"]
            self.alt_error_m = 0.0
            return Demand("attitude", pitch_rad=self.theta_trim - x * lim, bank_rad=y * bank, airspeed_m_s=v)
        if m == CRUISE or (m == GUIDED and self._guided_heading):
            hdg = self._hdg
            if self._hdg_course:
                hdg = nav.heading_for_course(self._hdg, self._airspeed(est), self._wind(est))[0]
            self.target_bearing_rad, self.wp_dist_m, self.xtrack_error_m = self._hdg, 0.0, 0.0
            return self._guidance(est, dt, hdg)
        if m in (LOITER, RTL, GUIDED):
            return self._guidance(est, dt, self._loiter(est, self._circle))
        if m == AUTO:
            return self._guidance(est, dt, self._auto(est))
        raise AssertionError(m)

    def _manual_vector(self) -> tuple:
        x, y, z, r = self._sticks
        lo, hi = (self.law_limits if self.law_limits is not None else (None, None))
        out = []
        for i, name in enumerate(self.law_names):
            if name.startswith("aileron"):
                s = -y  # xi = eta_right - eta_left > 0 rolls left: right stick -> xi < 0
            elif name.startswith("elevator"):
                s = x   # stick forward -> trailing edge down -> nose down
            elif name == "rudder":
                s = -r  # trailing edge left positive yaws left: right pedal -> negative
            elif name == "thrust":
                s = z
            else:
                s = 0.0
            if lo is None:
                full = THRUST_SCALE_N if name == "thrust" else SURFACE_SCALE_RAD
                out.append(s * full)
            else:
                out.append(s * (hi[i] if s >= 0 else -lo[i]))
        return tuple(out)

    # ------------------------------------------------------------------ loiter
    def _loiter(self, est, c: _Circle) -> float:
        """Heading toward/along the circle ``c``; updates telemetry and the circle's progress."""
        v, wind = self._airspeed(est), self._wind(est)
        radius = max(c.radius, self._min_radius())
        look = self._min_radius()
        p = nav.ned_offset_m(est.lat_rad, est.lon_rad, c.lat, c.lon, est.altitude_m)
        centre = p  # the centre relative to the vehicle
        course, err, _ = nav.loiter_course((0.0, 0.0), centre, radius, c.direction, look, 0.0)
        heading, gs = nav.heading_for_course(course, v, wind)
        _, _, ff = nav.loiter_course((0.0, 0.0), centre, radius, c.direction, look, gs)
        h2, _ = nav.heading_for_course(course + 1e-3, v, wind)
        dpsi_dchi = wrap_pi(h2 - heading) / 1e-3
        lead = ff * dpsi_dchi * nav.heading_time_constant(self.p, v)
        self._alt = c.alt
        self.wp_dist_m = math.hypot(*centre)
        self.target_bearing_rad = nav.wrap_2pi(math.atan2(centre[1], centre[0]))
        self.xtrack_error_m = err
        gamma = math.atan2(-centre[1], -centre[0])
        if not c.established and abs(err) <= max(self.p["WP_RADIUS"], nav.ON_CIRCLE_FRACTION * radius):
            c.established, c.t0, c.gamma = True, self._t, gamma
        elif c.established:
            c.swept += c.direction * wrap_pi(gamma - c.gamma)
            c.gamma = gamma
        if c.established and not c.announced and self._mode in (RTL, GUIDED):
            c.announced = True
            self._event(INFO, "RTL: home reached, loitering" if self._mode == RTL
                        else "GUIDED: target reached, loitering")
        return nav.wrap_2pi(heading + lead)

    # ------------------------------------------------------------------ AUTO
    def set_mission(self, mission) -> None:
        """A new mission (after an upload or a clear): jump counters reset; AUTO restarts its leg from
        here at the new mission's current item, or switches to LOITER when it cannot fly it."""
        self.mission = mission
        self._jumps = {}
        self._item_seq = None
        if self._mode == AUTO:
            why = self._mission_problem()
            if why is None:
                self._auto_begin()
            else:
                self._enter_or_cruise(LOITER, f"mission changed: {why}")

    def _start_seq(self) -> int:
        return int(getattr(self.mission, "start_seq", 0))

    def _set_mission_current(self, seq: int) -> None:
        setter = getattr(self.mission, "set_current", None)
        if setter is not None:
            setter(seq)
        else:
            self.mission.current = seq

    def _mission_problem(self) -> str | None:
        """Why the mission cannot be flown (None: it can)."""
        ms = self.mission
        items = list(getattr(ms, "items", ()) or ())
        start = self._start_seq()
        if not items or not any(it.command in _NAV_CMDS for it in items[start:]):
            return "no mission"
        lo, hi = self.p["NAV_ALT_MIN"], self.p["NAV_ALT_MAX"]
        for it in items[start:]:
            if it.command not in _NAV_CMDS + (_JUMP, _SPEED):
                return f"item {it.seq}: command {it.command} not supported"
            if it.command in (_WP,) + _LOITERS:
                if it.frame not in _POSITION_FRAMES:
                    return f"item {it.seq}: frame {it.frame} not supported"
                if it.x == 0 and it.y == 0 and it.command == _WP:
                    continue
                if not (abs(it.x) <= 900000000 and abs(it.y) <= 1800000000):
                    return f"item {it.seq}: position out of range"
                if it.frame in _RELATIVE_FRAMES and self.home is None:
                    return f"item {it.seq}: relative altitude without home"
                alt = self._item_alt(it)
                if not (_finite(alt) and lo <= alt <= hi):
                    return f"item {it.seq}: altitude outside NAV_ALT_MIN..NAV_ALT_MAX"
            if it.command == _JUMP and not 0 <= int(it.param1) < len(items):
                return f"item {it.seq}: jump target {int(it.param1)} out of range"
        return None

    def _item_alt(self, it) -> float:
        return float(it.z) + (self.home[2] if it.frame in _RELATIVE_FRAMES and self.home is not None else 0.0)

    def _auto_begin(self) -> None:
        """Start or resume the mission at its current item, the leg starting from here."""
        if self.current_seq < self._start_seq():
            self._set_mission_current(self._start_seq())
        est = self._est
        self._leg_start = (est.lat_rad, est.lon_rad)
        self._item_seq = None

    def _item_target(self, it, est) -> tuple[float, float, float]:
        if it.command == _RTL:
            return self.home[0], self.home[1], self._rtl_alt()
        if it.x == 0 and it.y == 0:
            lat, lon = est.lat_rad, est.lon_rad
        else:
            lat, lon = math.radians(it.x * 1e-7), math.radians(it.y * 1e-7)
        return lat, lon, self._item_alt(it)

    def _next_nav(self, seq: int):
        items = self.mission.items
        for j in range(seq + 1, len(items)):
            if items[j].command in _NAV_CMDS:
                return items[j]
            if items[j].command == _JUMP:
                return None
        return None

    def _advance(self, seq: int, reached: bool) -> None:
        if reached:
            self.reached_seq = seq
            self._reached.append(seq)
        self._item_seq = None
        self._set_mission_current_safe(seq + 1)

    def _set_mission_current_safe(self, seq: int) -> None:
        if seq < len(self.mission.items):
            self._set_mission_current(seq)
        else:
            self._mission_done = True

    def _auto(self, est) -> float:
        """The heading of this loop in AUTO; executes DO items and advances the mission."""
        self._mission_done = False
        items = self.mission.items
        for _ in range(2 * len(items) + 2):
            seq = self.current_seq
            if self._mission_done or seq >= len(items):
                break
            it = items[seq]
            if it.command == _JUMP:
                self._do_jump(it)
                continue
            if it.command == _SPEED:
                self._do_speed(it)
                self._advance(seq, reached=False)
                continue
            if self._item_seq != seq:
                self._item_seq = seq
                self._target = self._item_target(it, est)
                self._circle = None
                if it.command in _LOITERS:
                    r = it.param3
                    self._circle = self._new_circle(self._target[0], self._target[1], abs(r) or self.p["LOITER_RAD"],
                                                    (-1 if r < 0 else 1) if r else None, self._target[2])
                self._event(INFO, f"mission: item {seq}")
            done, heading = self._fly_item(it, est)
            if not done:
                return heading
            self._event(INFO, f"Reached waypoint #{seq}" if it.command == _WP else f"Reached command #{seq}")
            self._advance(seq, reached=True)
            if it.command != _WP:
                self._leg_start = (est.lat_rad, est.lon_rad)
        else:
            self._event(CRITICAL, "mission: DO_JUMP loop without a navigation item")
        if self._mission_done or self.current_seq >= len(items):
            self._event(NOTICE, "mission complete")
            self._enter_or_cruise(RTL, "mission complete")
        elif self._mode == AUTO:
            self._enter_or_cruise(LOITER, "mission: no navigation item")
        if self._mode in (LOITER, RTL, GUIDED):
            return self._loiter(est, self._circle)
        return self._hdg if math.isfinite(self._hdg) else est.heading_rad

    def _do_jump(self, it) -> None:
        seq = it.seq
        if seq not in self._jumps:
            self._jumps[seq] = int(it.param2)
        left = self._jumps[seq]
        if left == 0:
            self._advance(seq, reached=False)
            return
        if left > 0:
            self._jumps[seq] = left - 1
        self._event(INFO, f"mission: jump to item {int(it.param1)}"
                          + ("" if left < 0 else f" ({left - 1} jumps left)"))
        self._item_seq = None
        self._set_mission_current(int(it.param1))

    def _do_speed(self, it) -> None:
        speed = float(it.param2)
        if speed == -2.0:
            self._speed = None
            self._event(INFO, f"mission: airspeed {self.speed_target_m_s:.2f} m/s (default)")
            return
        if speed == -1.0:
            return
        est = self._est
        if int(it.param1) == 1 and est is not None and est.wind_valid:  # ground speed: less the tail wind
            speed -= float(est.wind_ned_m_s[0] * math.cos(est.heading_rad) + est.wind_ned_m_s[1] * math.sin(est.heading_rad))
        code, reason = self.change_speed(speed)
        if code == ACCEPTED:
            self._event(INFO, f"mission: airspeed {speed:.2f} m/s")

    def _fly_item(self, it, est) -> tuple[bool, float]:
        """(done, heading) of the current navigation item."""
        lat, lon, alt = self._target
        self._alt = alt
        if self._circle is not None:
            c = self._circle
            heading = self._loiter(est, c)
            if not c.established:
                return False, heading
            if it.command == _LTURNS:
                return c.swept >= 2.0 * math.pi * max(float(it.param1), 0.0), heading
            if it.command == _LTIME:
                return self._t - c.t0 >= max(float(it.param1), 0.0), heading
            return False, heading
        v, wind = self._airspeed(est), self._wind(est)
        look = self._min_radius()
        b = nav.ned_offset_m(est.lat_rad, est.lon_rad, lat, lon, est.altitude_m)
        a = nav.ned_offset_m(est.lat_rad, est.lon_rad, *self._leg_start, est.altitude_m)
        course, xtrack, to_go = nav.track_course((0.0, 0.0), a, b, look)
        heading, _ = nav.heading_for_course(course, v, wind)
        dist = math.hypot(*b)
        self.wp_dist_m, self.xtrack_error_m = dist, xtrack
        self.target_bearing_rad = nav.wrap_2pi(math.atan2(b[1], b[0]))
        accept = float(it.param2) if it.command == _WP and it.param2 > 0 else self.p["WP_RADIUS"]
        turn = 0.0
        nxt = self._next_nav(it.seq)
        if nxt is not None and not (nxt.command != _RTL and nxt.x == 0 and nxt.y == 0):
            c = self._item_target(nxt, est)
            n = nav.ned_offset_m(est.lat_rad, est.lon_rad, c[0], c[1], est.altitude_m)
            leg_in = math.atan2(b[1] - a[1], b[0] - a[0])
            leg_out = math.atan2(n[1] - b[1], n[0] - b[0])
            if math.hypot(n[0] - b[0], n[1] - b[1]) > 1.0:
                turn = nav.turn_distance(look, wrap_pi(leg_out - leg_in))
        if nav.waypoint_reached(dist, to_go, accept, turn):
            if it.command == _WP:
                self._leg_start = (lat, lon)
            return True, heading
        return False, heading

    def mission_start(self, first: int = 0, last: int = 0) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: AUTO from ``first`` (0: the current item, or the start after the end).

        ``last`` is accepted only as 0 or the last item (the mission runs to its end)."""
        if not _finite(first, last) or first != int(first) or last != int(last):
            return self._refuse(DENIED, "mission start: items must be integers")
        first, last = int(first), int(last)
        if self.mission is None or not getattr(self.mission, "items", None):
            return self._refuse(DENIED, "mission start: no mission")
        n = len(self.mission.items)
        if not 0 <= first < n:
            return self._refuse(DENIED, f"mission start: no item {first}")
        if last not in (0, n - 1) and not (last >= n):
            return self._refuse(DENIED, "mission start: only the whole mission can run (last item 0)")
        why = self._possible(AUTO)
        if why is not None:
            return self._refuse(TEMP_REJECTED if "not ready" in why or "no position" in why else DENIED,
                                f"mission start refused: {why}")
        self._jumps = {}
        if first >= self._start_seq():
            self._set_mission_current(first)
        else:
            self._set_mission_current(self._start_seq())
        if self._mode == AUTO:
            self._auto_begin()
            self._event(NOTICE, f"mission restarted at item {self.current_seq}")
        else:
            self._enter(AUTO, "by the ground station")
        return ACCEPTED, ""

    def set_current(self, seq: int) -> tuple[int, str]:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: the next item; in AUTO the leg restarts from here."""
        if not _finite(seq) or seq != int(seq):
            return self._refuse(DENIED, "set current: item must be an integer")
        seq = int(seq)
        if self.mission is None or not 0 <= seq < len(getattr(self.mission, "items", ())):
            return self._refuse(DENIED, f"set current: no item {seq}")
        if seq < self._start_seq():
            seq = self._start_seq()  # item 0 is home: restart
            self._jumps = {}
        self._set_mission_current(seq)
        if self._mode == AUTO and self._est is not None:
            self._auto_begin()
        self._event(INFO, f"mission: current item {seq}")
        return ACCEPTED, ""

    # ------------------------------------------------------------------ commands
    def change_altitude(self, alt_m: float) -> tuple[int, str]:
        """DO_CHANGE_ALTITUDE / GUIDED_CHANGE_ALTITUDE: the held altitude (m MSL) in CRUISE, LOITER,
        GUIDED and RTL."""
        if not _finite(alt_m):
            return self._refuse(DENIED, "change altitude: not finite")
        lo, hi = self.p["NAV_ALT_MIN"], self.p["NAV_ALT_MAX"]
        if not lo <= alt_m <= hi:
            return self._refuse(DENIED, f"change altitude: {alt_m:.0f} m outside {lo:.0f}..{hi:.0f} m")
        if self._mode not in (CRUISE, LOITER, GUIDED, RTL):
            return self._refuse(DENIED, f"change altitude: not in {self.mode_name} (CRUISE, LOITER, GUIDED, RTL)")
        self._alt = float(alt_m)
        if self._circle is not None:
            self._circle.alt = float(alt_m)
        self._event(INFO, f"altitude target {alt_m:.1f} m")
        return ACCEPTED, ""

    def change_heading(self, heading_rad: float, course: bool = False) -> tuple[int, str]:
        """GUIDED_CHANGE_HEADING: hold ``heading_rad`` (``course``: as ground course, crab from the wind
        estimate) in CRUISE, or in GUIDED (which then holds heading instead of its point)."""
        if not _finite(heading_rad) or abs(heading_rad) > 4 * math.pi:
            return self._refuse(DENIED, "change heading: not a finite angle")
        if self._mode not in (CRUISE, GUIDED):
            return self._refuse(DENIED, f"change heading: not in {self.mode_name} (CRUISE or GUIDED)")
        self._hdg, self._hdg_course = nav.wrap_2pi(float(heading_rad)), bool(course)
        self._restart_slew(self._hdg)
        if self._mode == GUIDED:
            self._guided_heading, self._circle = True, None
        self._event(INFO, f"{'course' if course else 'heading'} target {math.degrees(self._hdg):.1f} deg")
        return ACCEPTED, ""

    def change_speed(self, airspeed_m_s: float) -> tuple[int, str]:
        """DO_CHANGE_SPEED (airspeed): within AIRSPD_CRUISE +- AIRSPD_DEV_MAX; kept across modes."""
        if not _finite(airspeed_m_s):
            return self._refuse(DENIED, "change speed: not finite")
        v0, dv = self.cruise_airspeed_m_s, self.p["AIRSPD_DEV_MAX"]
        if not v0 - dv <= airspeed_m_s <= v0 + dv:
            return self._refuse(DENIED, f"change speed: {airspeed_m_s:.2f} m/s outside {v0 - dv:.2f}..{v0 + dv:.2f}")
        if self._mode == MANUAL:
            return self._refuse(DENIED, "change speed: not in MANUAL")
        self._speed = float(airspeed_m_s)
        return ACCEPTED, ""

    def reposition(self, lat_rad: float, lon_rad: float, alt_m: float | None = None,
                   radius_m: float | None = None) -> tuple[int, str]:
        """DO_REPOSITION: GUIDED, fly to (lat, lon) and loiter there at ``alt_m`` (m MSL; None or NaN: the
        present altitude target) with ``radius_m`` (None or 0: LOITER_RAD; negative: counter-clockwise)."""
        keep_alt = alt_m is None or (isinstance(alt_m, float) and math.isnan(alt_m))
        if not _finite(lat_rad, lon_rad) or not (keep_alt or _finite(alt_m)):
            return self._refuse(DENIED, "reposition: not finite")
        if radius_m is not None and (not _finite(radius_m) or abs(radius_m) > 100000.0):
            return self._refuse(DENIED, "reposition: radius not finite or beyond 100 km")
        if abs(lat_rad) > math.pi / 2 or abs(lon_rad) > math.pi:
            return self._refuse(DENIED, "reposition: position out of range")
        lo, hi = self.p["NAV_ALT_MIN"], self.p["NAV_ALT_MAX"]
        if not keep_alt and not lo <= alt_m <= hi:
            return self._refuse(DENIED, f"reposition: altitude {alt_m:.0f} m outside {lo:.0f}..{hi:.0f} m")
        if self._mode != GUIDED:
            why = self._possible(GUIDED)
            if why is not None:
                return self._refuse(TEMP_REJECTED, f"reposition refused: {why}")
            self._enter(GUIDED, "reposition")
        elif not self._est.position_valid:
            return self._refuse(TEMP_REJECTED, "reposition refused: no position estimate")
        alt = self._alt if keep_alt else float(alt_m)
        direction = None if not radius_m else (-1 if radius_m < 0 else 1)
        self._guided_heading = False
        self._alt = alt
        self._circle = self._new_circle(float(lat_rad), float(lon_rad), abs(radius_m or 0.0), direction, alt)
        self._event(INFO, f"GUIDED: to {math.degrees(lat_rad):.6f} {math.degrees(lon_rad):.6f} {alt:.0f} m")
        return ACCEPTED, ""

    def manual_input(self, x: float, y: float, z: float, r: float, t_s: float | None = None) -> tuple[int, str]:
        """MANUAL_CONTROL / RC override sticks, normalised -1..1: x pitch (forward = nose down), y roll
        (right), z throttle (0 = trim thrust in MANUAL, the speed target in FBWA; +-1 the limits: a 0..1000
        MANUAL_CONTROL throttle maps as (z - 500) / 500, an RC channel as (pwm - 1500) / 500), r yaw
        (right). Held until the next input (``t_s`` is accepted for the caller's convenience)."""
        if not _finite(x, y, z, r):
            return self._refuse(DENIED, "manual input: not finite")
        if max(abs(x), abs(y), abs(z), abs(r)) > 1.0:
            return self._refuse(DENIED, "manual input: outside -1..1")
        self._sticks = (float(x), float(y), float(z), float(r))
        return ACCEPTED, ""
