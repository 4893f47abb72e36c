"""The mode manager: switches flight modes, runs the failsafes, routes the ground station's commands.

:class:`ModeManager` turns the estimate into what the control laws hold (:class:`autopilot.messages.Demand`)
once per loop by the active mode's ``update`` (one class per mode: :mod:`.sticks`, :mod:`.loiter`,
:mod:`.auto`). A ground-station command is checked here for what holds in every mode (finite, within the
parameter limits) and handled by the mode it concerns (the active mode; GUIDED for a reposition, AUTO for
the mission commands), which answers ``(MAV_RESULT, reason)``; events ``(severity, text)`` are queued for
STATUSTEXT. The manager holds what the modes share and hands it to them through its public interface:
the guidance targets and their references (``targets``, :class:`.targets.GuidanceTargets`), the last
``estimate``, its readiness and loop time (``ready``, ``time_s``), home, the sticks (held in every mode),
the telemetry of the guidance, and the calls a mode makes (``refuse``, ``enter``, ``restart_slew``,
``guidance``, ``item_reached``). No mode touches a private attribute of the manager
(tests/interface/test_layering.py checks it).

Every heading the guidance modes command is slewed at the turn rate the heading law can fly (g tan(bank
limit) / V, within YAW_RATE_MAX): a heading step becomes a turn at the largest rate, never a demand the
formation cannot follow. The modes, how to enter them and the failsafes are tabled in README.md
("Flight modes").

Angles rad, lengths m, altitudes m above MSL unless stated (the command layer converts frames), times s.
"""

from __future__ import annotations

import math

from .. import navigation as nav
from ..messages import Demand, Estimate
from ..params import cruise_airspeed_m_s
from .auto import Auto
from .base import (ACCEPTED, AUTO, CRITICAL, CRUISE, DENIED, GUIDED, INFO, INITIALISING, LOITER,
                   MODE_NAMES, NAV_MODES, NOTICE, RTL, TEMP_REJECTED, WARNING, Mode, finite)
from .loiter import Cruise, Guided, Loiter, Rtl
from .sticks import Fbwa, Initialising, Manual
from .targets import GuidanceTargets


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
        self._modes: dict[int, Mode] = {m.number: m for m in (
            Initialising(self), Manual(self), Fbwa(self), Cruise(self), Auto(self), Rtl(self), Loiter(self),
            Guided(self))}
        self._auto: Auto = self._modes[AUTO]
        self._guided: Guided = self._modes[GUIDED]
        self._active: Mode = self._modes[INITIALISING]
        self._events: list[tuple[int, str]] = []
        self._reached: list[int] = []
        self.home: tuple[float, float, float] | None = None
        self.reached_seq = -1
        self._est: Estimate | None = None
        self._ready = False
        self._t = None
        self._wind_lp: tuple[float, float] | None = None  # the guidance's wind (m/s N, E), _filter_wind
        self.targets = GuidanceTargets()
        self._sticks = (0.0, 0.0, 0.0, 0.0)
        self._rc_last: float | None = None  # time of the last RC_CHANNELS_OVERRIDE (s), None: none active
        self._pos_bad_since: float | None = None
        self._gcs_last: float | None = None
        self.gcs_failsafe = False
        self.position_failsafe = False
        self._att_ok: bool | None = None
        self._pos_ok: bool | None = None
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
        return self._active.number

    @property
    def active(self) -> Mode:
        """The active mode's object."""
        return self._active

    @property
    def mode_name(self) -> str:
        return MODE_NAMES[self.mode]

    @property
    def estimate(self) -> Estimate | None:
        """The estimate of the last loop (None: none yet, or the last loop had none)."""
        return self._est

    @property
    def ready(self) -> bool:
        """The last loop's estimate was ready (FlightCode.ready)."""
        return self._ready

    @property
    def time_s(self) -> float | None:
        """The time of the last loop (s, the loop's clock; None: no loop yet)."""
        return self._t

    @property
    def sticks(self) -> tuple[float, float, float, float]:
        """The sticks (x pitch, y roll, z throttle, r yaw; -1..1, :meth:`manual_input`)."""
        return self._sticks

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
        """The airspeed target, or the cruise airspeed without one (m/s)."""
        v = self.targets.airspeed_m_s
        return self.cruise_airspeed_m_s if v is None else v

    @property
    def altitude_target_m(self) -> float:
        """The altitude target (m MSL; NaN: none yet)."""
        return self.targets.altitude_m

    def pop_events(self) -> list[tuple[int, str]]:
        """Queued (MAV_SEVERITY, text) for STATUSTEXT, oldest first; the queue is emptied."""
        ev, self._events = self._events, []
        return ev

    def pop_reached(self) -> list[int]:
        """Mission items reached (seq) since the last call, for MISSION_ITEM_REACHED."""
        r, self._reached = self._reached, []
        return r

    def event(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT."""
        self._events.append((int(severity), text))

    def queued(self, text: str) -> bool:
        """A STATUSTEXT with exactly ``text`` is queued (the command layer then does not repeat a refusal)."""
        return any(t == text for _, t in self._events)

    def refuse(self, code: int, reason: str) -> tuple[int, str]:
        """A refused command: ``reason`` queued as a WARNING; the answer ``(code, reason)`` (MAV_RESULT)."""
        self.event(WARNING, reason)
        return code, reason

    def item_reached(self, seq: int) -> None:
        """Mission item ``seq`` reached: ``reached_seq``, and queued for :meth:`pop_reached`."""
        self.reached_seq = seq
        self._reached.append(seq)

    # ------------------------------------------------------------------ mode changes
    def _possible(self, mode: int) -> str | None:
        """Why ``mode`` cannot be entered now (None: it can)."""
        m = self._modes.get(mode)
        if m is None:
            return f"mode {mode} not supported"
        return m.why_not()

    def set_mode(self, mode, t_s: float | None = None) -> tuple[bool, str]:
        """Ground-station mode change (DO_SET_MODE / SET_MODE): (ok, reason); refused changes nothing."""
        try:
            mode = int(mode)
        except (TypeError, ValueError, OverflowError):
            return False, self.refuse(DENIED, f"mode {mode!r} not a number")[1]
        if mode == self.mode:
            return True, f"already in {MODE_NAMES[mode]}"
        why = self._possible(mode)
        if why is not None:
            return False, self.refuse(DENIED, f"mode change refused: {why}")[1]
        self.enter(mode, "by the ground station")
        return True, ""

    def enter(self, mode: int, why: str) -> None:
        """Switch to ``mode`` (checked by the caller: :meth:`set_mode`, :meth:`enter_or_cruise` check it;
        announced with ``why``): leaving a stick mode restarts the references (the heading reference from
        the estimate's heading) and takes the altitude target from the estimate; the new mode sets up its
        targets from the estimate."""
        est = self._est
        old = self._active
        tg = self.targets
        if not old.guidance or tg.heading_ref_rad is None:
            tg.restart_references(est.heading_rad if est is not None else None)
        if est is not None and (not old.guidance or not math.isfinite(tg.altitude_m)):
            tg.altitude_m = est.altitude_m
        old.exit()
        self._active = new = self._modes[mode]
        if est is not None:
            new.enter(est)
        self.event(NOTICE if why.startswith("by") else WARNING, f"mode {MODE_NAMES[mode]} ({why})")

    def enter_or_cruise(self, mode: int, why: str) -> None:
        """Failsafe switch: ``mode`` if possible, else CRUISE (heading hold), else stay (announced)."""
        if mode == self.mode:
            return
        if self._possible(mode) is None:
            self.enter(mode, why)
        elif self._possible(CRUISE) is None:
            if self.mode != CRUISE:
                self.enter(CRUISE, why + f"; {MODE_NAMES[mode]} impossible: {self._possible(mode)}")
        else:
            self.event(CRITICAL, f"{why}: no mode possible, staying in {self.mode_name}")

    def rtl_altitude(self) -> float:
        """RTL_ALT above home, or (negative) the present altitude target (m MSL)."""
        rel = self.p["RTL_ALT"]
        if rel >= 0 and self.home is not None:
            return self.home[2] + rel
        alt = self.targets.altitude_m
        return alt if math.isfinite(alt) else self._est.altitude_m

    # ------------------------------------------------------------------ the loop
    def step(self, t_s: float, est: Estimate | None, ready: bool) -> Demand:
        """One loop at ``t_s`` (s): the demand for the control laws (``ready``: FlightCode.ready)."""
        dt = 0.0 if self._t is None else max(0.0, min(1.0, t_s - self._t))
        self._t = t_s
        self._est, self._ready = est, bool(ready) and est is not None
        if est is None:
            return Demand("trim")
        self._filter_wind(est, dt)
        if self.home is None and self._ready and est.position_valid:
            self.home = (est.lat_rad, est.lon_rad, est.altitude_m)
            self.event(INFO, f"home set: {math.degrees(est.lat_rad):.7f} {math.degrees(est.lon_rad):.7f} "
                             f"{est.altitude_m:.1f} m")
        if self._att_ok is None:
            self._att_ok, self._pos_ok = est.attitude_valid, est.position_valid
        if self.mode == INITIALISING:
            if not self._ready:
                self._att_ok, self._pos_ok = est.attitude_valid, est.position_valid
                return Demand("trim")
            self._engage_initial()
        self._watch_estimate(est)
        self._watch_gcs(t_s)
        self._watch_rc(t_s)
        return self._active.update(est, dt)

    def _engage_initial(self) -> None:
        want = int(self.p["INITIAL_MODE"])
        why = self._possible(want) if want in MODE_NAMES else f"mode {want} not supported"
        if why is None:
            self.enter(want, "initial mode")
        else:
            self.event(WARNING, f"INITIAL_MODE {want}: {why}; CRUISE instead")
            self.enter(CRUISE, "initial mode")

    def _watch_estimate(self, est: Estimate) -> None:
        if est.attitude_valid != self._att_ok:
            self._att_ok = est.attitude_valid
            self.event(CRITICAL if not est.attitude_valid else NOTICE,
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
                if self.mode in NAV_MODES:
                    self.position_failsafe = True
                    tg = self.targets
                    tg.altitude_m = tg.altitude_m if math.isfinite(tg.altitude_m) else est.altitude_m
                    alt, psi = tg.altitude_m, est.heading_rad
                    self.enter(CRUISE, "failsafe: position estimate lost, heading hold")
                    tg.altitude_m, tg.heading_rad = alt, psi
                else:
                    self.event(WARNING, "position estimate lost")
            else:
                self.position_failsafe = False
                self.event(NOTICE, f"position estimate back (staying in {self.mode_name})")

    def gcs_heartbeat(self, t_s: float) -> None:
        """A ground-station HEARTBEAT arrived at ``t_s`` (s, the loop's clock)."""
        if not finite(t_s):
            return
        self._gcs_last = float(t_s)
        if self.gcs_failsafe:
            self.gcs_failsafe = False
            self.event(NOTICE, f"GCS failsafe cleared: staying in {self.mode_name} until the GCS changes mode")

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
            self.event(CRITICAL, f"{why}: continuing in {self.mode_name}")
        elif action == 1:
            if self.mode in (LOITER, RTL):
                self.event(CRITICAL, f"{why}: staying in {self.mode_name}")
            else:
                self.event(CRITICAL, why)
                self.enter_or_cruise(LOITER, why)
        else:
            if self.mode == RTL:
                self.event(CRITICAL, f"{why}: staying in RTL")
            else:
                self.event(CRITICAL, why)
                self.enter_or_cruise(RTL, why)

    # ------------------------------------------------------------------ what the modes share
    def airspeed(self, est) -> float:
        """The estimated airspeed, or the speed target without one (m/s)."""
        return est.airspeed_m_s if est.airspeed_valid and est.airspeed_m_s > 1.0 else self.speed_target_m_s

    def wind(self, est) -> tuple[float, float]:
        """The horizontal wind guidance crabs into and lays its circles out for (north, east; m/s): the
        estimate through a first-order lag of NAV_WIND_TAU (:meth:`_filter_wind`), zero without one."""
        if not est.wind_valid or self._wind_lp is None:
            return 0.0, 0.0
        return self._wind_lp

    def _filter_wind(self, est, dt: float) -> None:
        """Advance the guidance's wind by one loop of ``dt`` s: w_lp += (1 - exp(-dt / tau)) (w_est - w_lp),
        from the first valid estimate. Why a lag: the estimator reads the formation's sideslip as wind (its
        synthetic zero-sideslip update), so an unfiltered crab correction closes a loop heading -> skid ->
        wind estimate -> crab -> heading; on hale10's straight mission legs it oscillated with a period of about
        80 s (sideslip +-8 deg, heading +-7 deg, the rudder banging between its stops). A steady skid read as
        wind is still corrected (at DC the crab puts the course on the track)."""
        if not est.wind_valid:
            self._wind_lp = None
            return
        w = (float(est.wind_ned_m_s[0]), float(est.wind_ned_m_s[1]))
        tau = self.p["NAV_WIND_TAU"]
        if self._wind_lp is None or tau <= 0.0:
            self._wind_lp = w
            return
        a = 1.0 - math.exp(-dt / tau)
        self._wind_lp = (self._wind_lp[0] + a * (w[0] - self._wind_lp[0]), self._wind_lp[1] + a * (w[1] - self._wind_lp[1]))

    def min_radius(self) -> float:
        """The tightest circle the formation can fly now (m; :func:`autopilot.navigation.min_turn_radius`)."""
        est = self._est
        v = self.speed_target_m_s if est is None else self.airspeed(est)
        w = 0.0 if est is None else math.hypot(*self.wind(est))
        return nav.min_turn_radius(self.p, v, self.half_span_m, w)

    def restart_slew(self, heading_des: float) -> None:
        """A new heading target ``heading_des`` (rad) that the heading reference would have to turn back to
        restarts the slew from the present heading, at the main (middle) aircraft's yaw rate when that turns
        toward the target (:meth:`.targets.GuidanceTargets.restart_heading_ref`), so the formation turns
        toward the new target at once instead of first following the old reference. Without an estimate:
        nothing."""
        est = self._est
        if est is None:
            return
        rates = est.rates_body_rad_s
        r = float(rates[(rates.shape[0] - 1) // 2, 2])
        self.targets.restart_heading_ref(heading_des, est.heading_rad, r,
                                         nav.turn_rate_max(self.p, self.airspeed(est), self.half_span_m))

    def guidance(self, est, dt: float, heading_des: float) -> Demand:
        """The guidance demand of this loop (``dt`` s): the heading reference slewed toward ``heading_des``
        (rad) at the flyable turn rate and TURN_ACC, the altitude reference ramped toward the target at
        ALT_RATE_MAX (so a climb asks no more than the spare thrust sustains), the airspeed target."""
        tg = self.targets
        rate = nav.turn_rate_max(self.p, self.airspeed(est), self.half_span_m)
        psi = tg.slew_heading(heading_des, est.heading_rad, rate, self.p.si("TURN_ACC"), dt)
        self.nav_bearing_rad = psi
        self.alt_error_m = tg.altitude_m - est.altitude_m
        return Demand("guidance", altitude_m=tg.ramp_altitude(est.altitude_m, self.p["ALT_RATE_MAX"], dt),
                      heading_rad=psi, airspeed_m_s=self.speed_target_m_s)

    # ------------------------------------------------------------------ commands (to the mode they concern)
    def set_mission(self, mission) -> None:
        """A new mission (after an upload or a clear): AUTO's :meth:`.auto.Auto.mission_changed`."""
        self.mission = mission
        self._auto.mission_changed()

    def mission_start(self, first: int = 0, last: int = 0) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: AUTO from ``first`` (:meth:`.auto.Auto.start`)."""
        return self._auto.start(first, last)

    def set_current(self, seq: int) -> tuple[int, str]:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: the next item (:meth:`.auto.Auto.set_current`)."""
        return self._auto.set_current(seq)

    def change_altitude(self, alt_m: float) -> tuple[int, str]:
        """DO_CHANGE_ALTITUDE / GUIDED_CHANGE_ALTITUDE: ``alt_m`` (m MSL) within NAV_ALT_MIN..NAV_ALT_MAX, to
        the active mode (CRUISE, LOITER, GUIDED and RTL take it)."""
        if not finite(alt_m):
            return self.refuse(DENIED, "change altitude: not finite")
        lo, hi = self.p["NAV_ALT_MIN"], self.p["NAV_ALT_MAX"]
        if not lo <= alt_m <= hi:
            return self.refuse(DENIED, f"change altitude: {alt_m:.0f} m outside {lo:.0f}..{hi:.0f} m")
        return self._active.change_altitude(alt_m)

    def change_heading(self, heading_rad: float, course: bool = False) -> tuple[int, str]:
        """GUIDED_CHANGE_HEADING: ``heading_rad`` (``course``: as ground course, crab from the wind estimate)
        to the active mode (CRUISE holds it, GUIDED then holds it instead of its point)."""
        if not finite(heading_rad) or abs(heading_rad) > 4 * math.pi:
            return self.refuse(DENIED, "change heading: not a finite angle")
        return self._active.change_heading(heading_rad, course)

    def change_speed(self, airspeed_m_s: float) -> tuple[int, str]:
        """DO_CHANGE_SPEED (airspeed): within AIRSPD_CRUISE +- AIRSPD_DEV_MAX, to the active mode (all but
        MANUAL take it; kept across modes)."""
        if not finite(airspeed_m_s):
            return self.refuse(DENIED, "change speed: not finite")
        v0, dv = self.cruise_airspeed_m_s, self.p["AIRSPD_DEV_MAX"]
        if not v0 - dv <= airspeed_m_s <= v0 + dv:
            return self.refuse(DENIED, f"change speed: {airspeed_m_s:.2f} m/s outside {v0 - dv:.2f}..{v0 + dv:.2f}")
        return self._active.change_speed(airspeed_m_s)

    def reposition(self, lat_rad: float, lon_rad: float, alt_m: float | None = None,
                   radius_m: float | None = None) -> tuple[int, str]:
        """DO_REPOSITION: switch to GUIDED, which flies to (lat, lon) and loiters there at ``alt_m`` (m MSL;
        None or NaN: the present altitude target) with ``radius_m`` (None or 0: LOITER_RAD; negative:
        counter-clockwise; :meth:`.loiter.Guided.reposition`)."""
        keep_alt = alt_m is None or (isinstance(alt_m, float) and math.isnan(alt_m))
        if not finite(lat_rad, lon_rad) or not (keep_alt or finite(alt_m)):
            return self.refuse(DENIED, "reposition: not finite")
        if radius_m is not None and (not finite(radius_m) or abs(radius_m) > 100000.0):
            return self.refuse(DENIED, "reposition: radius not finite or beyond 100 km")
        if abs(lat_rad) > math.pi / 2 or abs(lon_rad) > math.pi:
            return self.refuse(DENIED, "reposition: position out of range")
        lo, hi = self.p["NAV_ALT_MIN"], self.p["NAV_ALT_MAX"]
        if not keep_alt and not lo <= alt_m <= hi:
            return self.refuse(DENIED, f"reposition: altitude {alt_m:.0f} m outside {lo:.0f}..{hi:.0f} m")
        if self.mode != GUIDED:
            why = self._possible(GUIDED)
            if why is not None:
                return self.refuse(TEMP_REJECTED, f"reposition refused: {why}")
            self.enter(GUIDED, "reposition")
        return self._guided.reposition(float(lat_rad), float(lon_rad), None if keep_alt else float(alt_m), radius_m)

    # ------------------------------------------------------------------ the sticks (held in every mode)
    def rc_override(self, pwm_us, t_s: float) -> tuple[int, str]:
        """RC_CHANNELS_OVERRIDE: ``pwm_us`` the chan1..chanN raw values (us) at ``t_s`` (s). The sticks are
        the channels RCMAP_ROLL, _PITCH, _THROTTLE, _YAW as (pwm - 1500) / 500 (pitch: high PWM = stick
        back = nose up). As common.xml says: on channels 1-8, 65535 leaves that stick as it was and 0
        releases it (centred: there is no radio behind the override); on channels 9-18, 0 and 65535 leave
        it and 65534 releases it. Given up RC_OVERRIDE_TIME s after the last one (:meth:`_watch_rc`)."""
        if self.p["RC_OVERRIDE_TIME"] == 0:
            return DENIED, "RC override: disabled (RC_OVERRIDE_TIME 0)"
        sticks = list(self._sticks)
        used = False
        for axis, name, sign in ((1, "RCMAP_ROLL", 1.0), (0, "RCMAP_PITCH", -1.0), (2, "RCMAP_THROTTLE", 1.0),
                                 (3, "RCMAP_YAW", 1.0)):
            k = int(self.p[name]) - 1
            if k >= len(pwm_us):
                continue
            ignore, release = ((65535,), 0) if k < 8 else ((0, 65535), 65534)
            if pwm_us[k] in ignore:
                continue
            if pwm_us[k] == release:
                sticks[axis], used = 0.0, True
                continue
            if not 800 <= pwm_us[k] <= 2200:
                return self.refuse(DENIED, f"RC override: channel {k + 1} at {pwm_us[k]} us outside 800..2200")
            sticks[axis] = sign * max(-1.0, min(1.0, (float(pwm_us[k]) - 1500.0) / 500.0))
            used = True
        if not used:
            return ACCEPTED, ""
        if self._rc_last is None:
            self.event(INFO, "RC override active")
        self._rc_last = float(t_s)
        return self.manual_input(*sticks)

    def _watch_rc(self, t_s: float) -> None:
        timeout = self.p["RC_OVERRIDE_TIME"]
        if self._rc_last is None or timeout < 0 or t_s - self._rc_last <= timeout:
            return
        self._rc_last = None
        self._sticks = (0.0, 0.0, 0.0, 0.0)
        self.event(WARNING, f"RC override lost for {timeout:g} s: sticks centred")

    def manual_input(self, x: float, y: float, z: float, r: float, t_s: float | None = None) -> tuple[int, str]:
        """MANUAL_CONTROL / RC override sticks, normalised -1..1: x pitch (forward = nose down), y roll
        (right), z throttle (0 = trim thrust in MANUAL, the speed target in FBWA; +-1 the limits: a 0..1000
        MANUAL_CONTROL throttle maps as (z - 500) / 500, an RC channel as (pwm - 1500) / 500), r yaw
        (right). Held until the next input (``t_s`` is accepted for the caller's convenience)."""
        if not finite(x, y, z, r):
            return self.refuse(DENIED, "manual input: not finite")
        if max(abs(x), abs(y), abs(z), abs(r)) > 1.0:
            return self.refuse(DENIED, "manual input: outside -1..1")
        self._sticks = (float(x), float(y), float(z), float(r))
        return ACCEPTED, ""
