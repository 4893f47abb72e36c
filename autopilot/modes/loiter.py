"""The guidance modes without a mission: CRUISE (altitude and heading hold), LOITER, RTL and GUIDED (a
circle, or in GUIDED a commanded heading), and the loiter circle they and AUTO's loiter items fly.

Loiter circles are never tighter than the flyable turn rate allows in the present wind
(:func:`autopilot.navigation.min_turn_radius`); a smaller radius asked for is enlarged, with an event.
"""

from __future__ import annotations

import math

from .. import navigation as nav
from ..guidance import wrap_pi
from ..messages import Demand
from .base import ACCEPTED, CRUISE, GUIDED, INFO, LOITER, NOTICE, RTL, TEMP_REJECTED, Mode


class Circle:
    """A loiter: centre (lat, lon rad), asked radius (m), direction (+1 clockwise), altitude (m MSL), and
    its progress: established on the circle (at ``t0``, s), angle swept (rad) since then."""

    __slots__ = ("lat", "lon", "radius", "direction", "alt", "established", "t0", "swept", "gamma", "announced",
                 "approach", "approach_t0", "approach_ahead")

    def __init__(self, lat, lon, radius, direction, alt):
        self.lat, self.lon, self.radius, self.direction, self.alt = lat, lon, abs(radius), direction, alt
        self.established, self.t0, self.swept, self.gamma, self.announced = False, 0.0, 0.0, None, False
        self.approach = False  # fly to the centre first (a target inside its circle: set by fly_to_then_circle)
        self.approach_t0, self.approach_ahead = None, False  # since when (s); the centre has been ahead


def fly_to_then_circle(mm, est, c: Circle) -> Circle:
    """Mark ``c`` to be flown to its centre first when the vehicle is inside its circle (a reposition closer
    than the loiter radius, as ArduPlane flies to the point, then circles it)."""
    radius = max(c.radius, mm.min_radius())
    centre = nav.ned_offset_m(est.lat_rad, est.lon_rad, c.lat, c.lon, est.altitude_m)
    c.approach = math.hypot(*centre) < radius
    return c


def new_circle(mm, lat, lon, radius_m, direction, alt) -> Circle:
    """A circle for ``mm``: ``direction`` None takes LOITER_CCW, radius 0 LOITER_RAD; a radius below the
    flyable one is announced (it is flown at the flyable one)."""
    if direction is None:
        direction = -1 if mm.p["LOITER_CCW"] >= 0.5 else 1
    r = abs(radius_m) if radius_m else mm.p["LOITER_RAD"]
    c = Circle(lat, lon, r, direction, alt)
    rmin = mm.min_radius()
    if r < rmin:
        mm.event(NOTICE, f"loiter radius {r:.0f} m below the {rmin:.0f} m the formation can fly "
                         f"(yaw-rate limit, wind): circling at {rmin:.0f} m")
    return c


def fly_circle(mm, est, c: Circle, arrival: str | None = None) -> float:
    """Heading (rad) toward/along the circle ``c``; updates the telemetry and the circle's progress, and
    announces ``arrival`` once the circle is established."""
    v, wind = mm.airspeed(est), mm.wind(est)
    radius = max(c.radius, mm.min_radius())
    look = mm.min_radius()
    centre = nav.ned_offset_m(est.lat_rad, est.lon_rad, c.lat, c.lon, est.altitude_m)  # from the vehicle
    if c.approach:  # straight to the centre; the circle once it is reached, passed or a lap time is over
        dist, bearing = math.hypot(*centre), math.atan2(centre[1], centre[0])
        ahead = abs(wrap_pi(bearing - est.ground_course_rad)) < 0.5 * math.pi
        c.approach_t0 = mm.time_s if c.approach_t0 is None else c.approach_t0
        lap_s = 2.0 * math.pi * radius / max(v, 1.0)
        if dist <= mm.p["WP_RADIUS"] or (c.approach_ahead and not ahead) or mm.time_s - c.approach_t0 > lap_s:
            c.approach = False
            mm.event(INFO, "point reached: circling it")
        else:
            c.approach_ahead |= ahead
            mm.targets.altitude_m = c.alt
            mm.wp_dist_m, mm.target_bearing_rad, mm.xtrack_error_m = dist, nav.wrap_2pi(bearing), 0.0
            return nav.heading_for_course(bearing, v, wind)[0]
    course, err, _ = nav.loiter_course((0.0, 0.0), centre, radius, c.direction, look, 0.0)
    heading, gs = nav.heading_for_course(course, v, wind)
    _, _, ff = nav.loiter_course((0.0, 0.0), centre, radius, c.direction, look, gs)
    h2, _ = nav.heading_for_course(course + 1e-3, v, wind)
    dpsi_dchi = wrap_pi(h2 - heading) / 1e-3
    lead = ff * dpsi_dchi * nav.heading_time_constant(mm.p, v)
    mm.targets.altitude_m = c.alt
    mm.wp_dist_m = math.hypot(*centre)
    mm.target_bearing_rad = nav.wrap_2pi(math.atan2(centre[1], centre[0]))
    mm.xtrack_error_m = err
    gamma = math.atan2(-centre[1], -centre[0])
    if not c.established and abs(err) <= max(mm.p["WP_RADIUS"], nav.ON_CIRCLE_FRACTION * radius):
        c.established, c.t0, c.gamma = True, mm.time_s, gamma
    elif c.established:
        c.swept += c.direction * wrap_pi(gamma - c.gamma)
        c.gamma = gamma
    if c.established and not c.announced and arrival is not None:
        c.announced = True
        mm.event(INFO, arrival)
    return nav.wrap_2pi(heading + lead)


def set_altitude(mm, alt_m: float, circle: Circle | None = None) -> tuple[int, str]:
    """Take the altitude target ``alt_m`` (m MSL; also the altitude of ``circle``)."""
    mm.targets.altitude_m = float(alt_m)
    if circle is not None:
        circle.alt = float(alt_m)
    mm.event(INFO, f"altitude target {alt_m:.1f} m")
    return ACCEPTED, ""


def set_heading(mm, heading_rad: float, course: bool) -> tuple[int, str]:
    """Take the heading target ``heading_rad`` (``course``: as ground course); restart the slew when the
    new target lies behind the heading reference (:meth:`ModeManager.restart_slew`)."""
    tg = mm.targets
    tg.heading_rad, tg.course = nav.wrap_2pi(float(heading_rad)), bool(course)
    mm.restart_slew(tg.heading_rad)
    mm.event(INFO, f"{'course' if course else 'heading'} target {math.degrees(tg.heading_rad):.1f} deg")
    return ACCEPTED, ""


def hold_heading(mm, est, dt: float) -> Demand:
    """The guidance demand holding ``mm``'s heading target (as ground course: crabbed into the wind)."""
    tg = mm.targets
    hdg = tg.heading_rad
    if tg.course:
        hdg = nav.heading_for_course(tg.heading_rad, mm.airspeed(est), mm.wind(est))[0]
    mm.target_bearing_rad, mm.wp_dist_m, mm.xtrack_error_m = tg.heading_rad, 0.0, 0.0
    return mm.guidance(est, dt, hdg)


class Cruise(Mode):
    """Altitude and heading hold: those of entry, changed by the ground station (altitude, heading or
    course, airspeed)."""

    number = CRUISE

    def enter(self, est) -> None:
        tg = self.mm.targets
        tg.altitude_m, tg.heading_rad, tg.course = est.altitude_m, est.heading_rad, False

    def change_altitude(self, alt_m: float) -> tuple[int, str]:
        return set_altitude(self.mm, alt_m)

    def change_heading(self, heading_rad: float, course: bool) -> tuple[int, str]:
        return set_heading(self.mm, heading_rad, course)

    def update(self, est, dt: float) -> Demand:
        return hold_heading(self.mm, est, dt)


class CircleMode(Mode):
    """A mode flying one circle (``circle``), announcing ``arrival`` when established on it."""

    needs_position = True
    arrival: str | None = None

    def __init__(self, mm):
        super().__init__(mm)
        self.circle: Circle | None = None

    def exit(self) -> None:
        self.circle = None

    def change_altitude(self, alt_m: float) -> tuple[int, str]:
        return set_altitude(self.mm, alt_m, self.circle)

    def heading(self, est) -> float:
        """The heading of this loop toward/along the circle."""
        return fly_circle(self.mm, est, self.circle, self.arrival)

    def update(self, est, dt: float) -> Demand:
        return self.mm.guidance(est, dt, self.heading(est))


class Loiter(CircleMode):
    """Circles the point of entry at LOITER_RAD (LOITER_CCW), at the altitude of entry."""

    number = LOITER

    def enter(self, est) -> None:
        mm = self.mm
        mm.targets.altitude_m = est.altitude_m
        self.circle = new_circle(mm, est.lat_rad, est.lon_rad, mm.p["LOITER_RAD"], None, mm.targets.altitude_m)


class Rtl(CircleMode):
    """Flies to home and circles it at RTL_ALT above home (negative: the altitude of entry)."""

    number = RTL
    arrival = "RTL: home reached, loitering"

    def enter(self, est) -> None:
        mm = self.mm
        self.circle = new_circle(mm, mm.home[0], mm.home[1], mm.p["LOITER_RAD"], None, mm.rtl_altitude())


class Guided(CircleMode):
    """Circles a commanded point (DO_REPOSITION, DO_ORBIT, SET_POSITION_TARGET_*; at entry: where it is),
    or holds a commanded heading (GUIDED_CHANGE_HEADING, ``heading_hold``) and altitude. A point closer
    than the circle's radius is flown to first, then circled (:func:`fly_to_then_circle`)."""

    number = GUIDED
    arrival = "GUIDED: target reached, loitering"

    def __init__(self, mm):
        super().__init__(mm)
        self.heading_hold = False

    def enter(self, est) -> None:
        mm = self.mm
        mm.targets.altitude_m = est.altitude_m
        self.circle = new_circle(mm, est.lat_rad, est.lon_rad, mm.p["LOITER_RAD"], None, mm.targets.altitude_m)

    def exit(self) -> None:
        self.circle, self.heading_hold = None, False

    def change_heading(self, heading_rad: float, course: bool) -> tuple[int, str]:
        self.heading_hold, self.circle = True, None
        return set_heading(self.mm, heading_rad, course)

    def reposition(self, lat: float, lon: float, alt_m: float | None, radius_m: float | None) -> tuple[int, str]:
        """DO_REPOSITION and the position targets (arguments checked by the manager, which has switched to
        GUIDED): fly to (lat, lon) (rad) and circle it at ``alt_m`` (m MSL; None: the present altitude
        target) with ``radius_m`` (None or 0: LOITER_RAD; negative: counter-clockwise)."""
        mm = self.mm
        if not mm.estimate.position_valid:
            return mm.refuse(TEMP_REJECTED, "reposition refused: no position estimate")
        alt = mm.targets.altitude_m if alt_m is None else float(alt_m)
        direction = None if not radius_m else (-1 if radius_m < 0 else 1)
        mm.targets.altitude_m = alt
        self.heading_hold = False
        self.circle = new_circle(mm, lat, lon, abs(radius_m or 0.0), direction, alt)
        fly_to_then_circle(mm, mm.estimate, self.circle)
        mm.event(INFO, f"GUIDED: to {math.degrees(lat):.6f} {math.degrees(lon):.6f} {alt:.0f} m")
        return ACCEPTED, ""

    def update(self, est, dt: float) -> Demand:
        if self.heading_hold:
            return hold_heading(self.mm, est, dt)
        return super().update(est, dt)
