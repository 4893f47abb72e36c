"""AUTO: the mission (:mod:`autopilot.mission`) flown from its current item: NAV_WAYPOINT (track
following, fly-by turns), NAV_LOITER_UNLIM / _TURNS / _TIME, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED,
DO_JUMP; at its end RTL."""

from __future__ import annotations

import math

from autopilot.interface.mavlink import dialect as d

from .. import navigation as nav
from ..guidance import wrap_pi
from ..messages import Demand
from .base import ACCEPTED, AUTO, CRITICAL, DENIED, GUIDED, INFO, LOITER, NOTICE, RTL, TEMP_REJECTED, Mode, finite
from .loiter import Circle, fly_circle, new_circle

RELATIVE_FRAMES = (d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_POSITION_FRAMES = (d.MAV_FRAME_GLOBAL, d.MAV_FRAME_GLOBAL_INT) + RELATIVE_FRAMES
_WP, _LUNLIM, _LTURNS, _LTIME, _RTL = (d.MAV_CMD_NAV_WAYPOINT, d.MAV_CMD_NAV_LOITER_UNLIM,
                                       d.MAV_CMD_NAV_LOITER_TURNS, d.MAV_CMD_NAV_LOITER_TIME,
                                       d.MAV_CMD_NAV_RETURN_TO_LAUNCH)
_JUMP, _SPEED = d.MAV_CMD_DO_JUMP, d.MAV_CMD_DO_CHANGE_SPEED
_NAV_CMDS = (_WP, _LUNLIM, _LTURNS, _LTIME, _RTL)
_LOITERS = (_LUNLIM, _LTURNS, _LTIME)


class Auto(Mode):
    """The mission of ``mm.mission`` (any object with ``items`` and ``current``; ``start_seq`` /
    ``set_current`` honoured when present). Its progress: the jump counters, the leg's start, the item
    being flown and its target (lat, lon rad, alt m MSL), the loiter circle of a loiter item."""

    number = AUTO
    needs_position = True

    def __init__(self, mm):
        super().__init__(mm)
        self.jumps: dict[int, int] = {}
        self.leg_start: tuple[float, float] | None = None
        self.item_seq: int | None = None
        self.target: tuple[float, float, float] | None = None
        self.circle: Circle | None = None
        self.done = False

    def why_not(self) -> str | None:
        return super().why_not() or self.mission_problem()

    def enter(self, est) -> None:
        self.begin()

    def exit(self) -> None:
        self.circle = None

    def update(self, est, dt: float) -> Demand:
        return self.mm.guidance(est, dt, self.heading(est))

    # ------------------------------------------------------------------ the mission commands
    def mission_changed(self) -> None:
        """A new mission in ``mm.mission`` (after an upload or a clear): jump counters reset; in AUTO the leg
        restarts from here at the new mission's current item, or the manager switches to LOITER when it
        cannot be flown."""
        mm = self.mm
        self.jumps = {}
        self.item_seq = None
        if mm.mode == AUTO:
            why = self.mission_problem()
            if why is None:
                self.begin()
            else:
                mm.enter_or_cruise(LOITER, f"mission changed: {why}")

    def start(self, first: int = 0, last: int = 0) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: AUTO from ``first`` (0: the current item, or the start after the end).

        ``last`` is accepted only as 0 or the last item (the mission runs to its end)."""
        mm = self.mm
        if not finite(first, last) or first != int(first) or last != int(last):
            return mm.refuse(DENIED, "mission start: items must be integers")
        first, last = int(first), int(last)
        if mm.mission is None or not getattr(mm.mission, "items", None):
            return mm.refuse(DENIED, "mission start: no mission")
        n = len(mm.mission.items)
        if not 0 <= first < n:
            return mm.refuse(DENIED, f"mission start: no item {first}")
        if last not in (0, n - 1) and not (last >= n):
            return mm.refuse(DENIED, "mission start: only the whole mission can run (last item 0)")
        why = self.why_not()
        if why is not None:
            return mm.refuse(TEMP_REJECTED if "not ready" in why or "no position" in why else DENIED,
                             f"mission start refused: {why}")
        self.jumps = {}
        self.set_mission_current(max(first, self.start_seq()))
        if mm.mode == AUTO:
            self.begin()
            mm.event(NOTICE, f"mission restarted at item {mm.current_seq}")
        else:
            mm.enter(AUTO, "by the ground station")
        return ACCEPTED, ""

    def set_current(self, seq: int) -> tuple[int, str]:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: the next item; in AUTO the leg restarts from here."""
        mm = self.mm
        if not finite(seq) or seq != int(seq):
            return mm.refuse(DENIED, "set current: item must be an integer")
        seq = int(seq)
        if mm.mission is None or not 0 <= seq < len(getattr(mm.mission, "items", ())):
            return mm.refuse(DENIED, f"set current: no item {seq}")
        if seq < self.start_seq():
            seq = self.start_seq()  # item 0 is home: restart
            self.jumps = {}
        self.set_mission_current(seq)
        if mm.mode == AUTO and mm.estimate is not None:
            self.begin()
        mm.event(INFO, f"mission: current item {seq}")
        return ACCEPTED, ""

    # ------------------------------------------------------------------ the mission
    def start_seq(self) -> int:
        return int(getattr(self.mm.mission, "start_seq", 0))

    def set_mission_current(self, seq: int) -> None:
        ms = self.mm.mission
        setter = getattr(ms, "set_current", None)
        if setter is not None:
            setter(seq)
        else:
            ms.current = seq

    def mission_problem(self) -> str | None:
        """Why the mission cannot be flown (None: it can)."""
        mm = self.mm
        items = list(getattr(mm.mission, "items", ()) or ())
        start = self.start_seq()
        if not items or not any(it.command in _NAV_CMDS for it in items[start:]):
            return "no mission"
        lo, hi = mm.p["NAV_ALT_MIN"], mm.p["NAV_ALT_MAX"]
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
                if it.frame in RELATIVE_FRAMES and mm.home is None:
                    return f"item {it.seq}: relative altitude without home"
                alt = self.item_alt(it)
                if not (finite(alt) and lo <= alt <= hi):
                    return f"item {it.seq}: altitude outside NAV_ALT_MIN..NAV_ALT_MAX"
            if it.command == _JUMP and not 0 <= int(it.param1) < len(items):
                return f"item {it.seq}: jump target {int(it.param1)} out of range"
        return None

    def item_alt(self, it) -> float:
        home = self.mm.home
        return float(it.z) + (home[2] if it.frame in RELATIVE_FRAMES and home is not None else 0.0)

    def begin(self) -> None:
        """Start or resume the mission at its current item, the leg starting from here."""
        mm = self.mm
        if mm.current_seq < self.start_seq():
            self.set_mission_current(self.start_seq())
        est = mm.estimate
        self.leg_start = (est.lat_rad, est.lon_rad)
        self.item_seq = None

    def item_target(self, it, est) -> tuple[float, float, float]:
        if it.command == _RTL:
            home = self.mm.home
            return home[0], home[1], self.mm.rtl_altitude()
        if it.x == 0 and it.y == 0:
            lat, lon = est.lat_rad, est.lon_rad
        else:
            lat, lon = math.radians(it.x * 1e-7), math.radians(it.y * 1e-7)
        return lat, lon, self.item_alt(it)

    def next_nav(self, seq: int):
        items = self.mm.mission.items
        for j in range(seq + 1, len(items)):
            if items[j].command in _NAV_CMDS:
                return items[j]
            if items[j].command == _JUMP:
                return None
        return None

    def advance(self, seq: int, reached: bool) -> None:
        mm = self.mm
        if reached:
            mm.item_reached(seq)
        self.item_seq = None
        self.set_current_safe(seq + 1)

    def set_current_safe(self, seq: int) -> None:
        if seq < len(self.mm.mission.items):
            self.set_mission_current(seq)
        else:
            self.done = True

    def heading(self, est) -> float:
        """The heading of this loop; executes DO items and advances the mission (at its end, or without a
        navigation item, the manager switches to RTL or LOITER and this is that mode's heading)."""
        mm = self.mm
        self.done = False
        items = mm.mission.items
        for _ in range(2 * len(items) + 2):
            seq = mm.current_seq
            if self.done or seq >= len(items):
                break
            it = items[seq]
            if it.command == _JUMP:
                self.do_jump(it)
                continue
            if it.command == _SPEED:
                self.do_speed(it)
                self.advance(seq, reached=False)
                continue
            if self.item_seq != seq:
                self.item_seq = seq
                self.target = self.item_target(it, est)
                self.circle = None
                if it.command in _LOITERS:
                    r = it.param3
                    self.circle = new_circle(mm, self.target[0], self.target[1], abs(r) or mm.p["LOITER_RAD"],
                                             (-1 if r < 0 else 1) if r else None, self.target[2])
                mm.event(INFO, f"mission: item {seq}")
            done, heading = self.fly_item(it, est)
            if not done:
                return heading
            mm.event(INFO, f"Reached waypoint #{seq}" if it.command == _WP else f"Reached command #{seq}")
            self.advance(seq, reached=True)
            if it.command != _WP:
                self.leg_start = (est.lat_rad, est.lon_rad)
        else:
            mm.event(CRITICAL, "mission: DO_JUMP loop without a navigation item")
        if self.done or mm.current_seq >= len(items):
            mm.event(NOTICE, "mission complete")
            mm.enter_or_cruise(RTL, "mission complete")
        elif mm.mode == AUTO:
            mm.enter_or_cruise(LOITER, "mission: no navigation item")
        if mm.mode in (LOITER, RTL, GUIDED):
            return mm.active.heading(est)
        hdg = mm.targets.heading_rad
        return hdg if math.isfinite(hdg) else est.heading_rad

    def do_jump(self, it) -> None:
        seq = it.seq
        if seq not in self.jumps:
            self.jumps[seq] = int(it.param2)
        left = self.jumps[seq]
        if left == 0:
            self.advance(seq, reached=False)
            return
        if left > 0:
            self.jumps[seq] = left - 1
        self.mm.event(INFO, f"mission: jump to item {int(it.param1)}"
                            + ("" if left < 0 else f" ({left - 1} jumps left)"))
        self.item_seq = None
        self.set_mission_current(int(it.param1))

    def do_speed(self, it) -> None:
        mm = self.mm
        speed = float(it.param2)
        if speed == -2.0:
            mm.targets.airspeed_m_s = None
            mm.event(INFO, f"mission: airspeed {mm.speed_target_m_s:.2f} m/s (default)")
            return
        if speed == -1.0:
            return
        est = mm.estimate
        if int(it.param1) == 1 and est is not None and est.wind_valid:  # ground speed: less the tail wind
            w = est.wind_ned_m_s
            speed -= float(w[0] * math.cos(est.heading_rad) + w[1] * math.sin(est.heading_rad))
        code, reason = mm.change_speed(speed)
        if code == ACCEPTED:
            mm.event(INFO, f"mission: airspeed {speed:.2f} m/s")

    def fly_item(self, it, est) -> tuple[bool, float]:
        """(done, heading) of the current navigation item."""
        mm = self.mm
        lat, lon, alt = self.target
        mm.targets.altitude_m = alt
        if self.circle is not None:
            c = self.circle
            heading = fly_circle(mm, est, c)
            if not c.established:
                return False, heading
            if it.command == _LTURNS:
                return c.swept >= 2.0 * math.pi * max(float(it.param1), 0.0), heading
            if it.command == _LTIME:
                return mm.time_s - c.t0 >= max(float(it.param1), 0.0), heading
            return False, heading
        v, wind = mm.airspeed(est), mm.wind(est)
        look = mm.min_radius()
        b = nav.ned_offset_m(est.lat_rad, est.lon_rad, lat, lon, est.altitude_m)
        a = nav.ned_offset_m(est.lat_rad, est.lon_rad, *self.leg_start, est.altitude_m)
        course, xtrack, to_go = nav.track_course((0.0, 0.0), a, b, look)
        heading, _ = nav.heading_for_course(course, v, wind)
        dist = math.hypot(*b)
        mm.wp_dist_m, mm.xtrack_error_m = dist, xtrack
        mm.target_bearing_rad = nav.wrap_2pi(math.atan2(b[1], b[0]))
        accept = float(it.param2) if it.command == _WP and it.param2 > 0 else mm.p["WP_RADIUS"]
        turn = 0.0
        nxt = self.next_nav(it.seq)
        if nxt is not None and not (nxt.command != _RTL and nxt.x == 0 and nxt.y == 0):
            c = self.item_target(nxt, est)
            n = nav.ned_offset_m(est.lat_rad, est.lon_rad, c[0], c[1], est.altitude_m)
            leg_in = math.atan2(b[1] - a[1], b[0] - a[0])
            leg_out = math.atan2(n[1] - b[1], n[0] - b[0])
            if math.hypot(n[0] - b[0], n[1] - b[1]) > 1.0:
                turn = nav.turn_distance(look, wrap_pi(leg_out - leg_in))
        if nav.waypoint_reached(dist, to_go, accept, turn):
            if it.command == _WP:
                self.leg_start = (lat, lon)
            return True, heading
        return False, heading
