"""Navigation geometry and guidance, free of I/O: bearings and distances, track and loiter following.

Earth model. Great-circle bearing and distance (:func:`gc_distance_m`, :func:`gc_bearing_rad`) use a
sphere of the IUGG mean radius :data:`R_EARTH_M` = 6 371 008.8 m. Local offsets (:func:`ned_offset_m`,
:func:`offset_latlon`) are flat-earth, with the WGS-84 meridian and prime-vertical radii at the reference
latitude plus its altitude, as the estimator's NED frame (:mod:`autopilot.estimation`); guidance works in
such a plane centred on the vehicle, so its error grows only with the distance to the target (about
(d / R)^2: 2.5e-5 of the distance at 30 km).

Turning. The formation turns at most at ``r_turn = g tan(bank_limit) / V`` (:func:`turn_rate_max`): the
heading law's bank limit, which is itself within the yaw-rate limit (guidance.yaw_rate_limit,
YAW_RATE_MAX 0.64 deg/s and the local-airspeed margin: about a 3 km turn radius at 33 m/s). Circles and
track captures are laid out for :func:`min_turn_radius` = ``TURN_MARGIN (V + W)^2 / (V r_turn)``: the
heading rate of a ground-track circle of radius R in a wind W peaks downwind at (V + W)^2 / (V R), and the
margin leaves authority for corrections.

Guidance laws (all produce a desired ground course; :func:`heading_for_course` turns it into a heading
with the crab angle of the estimated wind):

- track following (:func:`track_course`): course = track bearing - atan(e / L), e the cross-track error
  (m, right of track positive), L the lookahead (the turn radius): the capture asks at most 0.385 V / L of
  turn rate, and the cross-track error decays with the time constant L / V;
- loiter (:func:`loiter_course`, the vector field of Nelson et al. 2007): course = gamma + lambda (pi/2 +
  atan((d - R) / L)), gamma the bearing from the centre to the vehicle, d its distance, lambda +1 clockwise
  (seen from above), -1 counter-clockwise; far away it points at the centre, on the circle along it. The
  circle's course rate lambda V_g / R is returned as a feed-forward (weighted by cos atan((d - R)/L)), so
  the mode manager can lead the heading by the heading law's lag;
- waypoint acceptance (:func:`waypoint_reached`): within the acceptance radius, or the along-track distance
  to go below the turn distance R tan(min(|delta|, 90 deg) / 2) of the turn delta onto the next leg (a
  fly-by waypoint; 0 without a next leg: the finish line through the waypoint, perpendicular to the leg).

Angles in rad (NED: 0 north, pi/2 east), lengths m, speeds m/s.
"""

from __future__ import annotations

import math

from .guidance import G, bank_limit, wrap_pi

R_EARTH_M = 6371008.8
"""Mean radius of the earth (IUGG), m: great-circle bearing and distance."""
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
TURN_MARGIN = 1.1
"""Circles and captures are laid out for this many times the tightest turn the laws can fly."""
ON_CIRCLE_FRACTION = 0.05
"""A loiter counts as established within max(acceptance radius, this fraction of R) of its circle."""


def wrap_2pi(a: float) -> float:
    """Angle wrapped to [0, 2 pi)."""
    return a % (2.0 * math.pi)


def gc_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Great-circle distance (m) on the sphere of R_EARTH_M (haversine)."""
    s = math.sin(0.5 * (lat2 - lat1)) ** 2 + math.cos(lat1) * math.cos(lat2) * math.sin(0.5 * (lon2 - lon1)) ** 2
    return 2.0 * R_EARTH_M * math.asin(min(1.0, math.sqrt(s)))


def gc_bearing_rad(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Initial great-circle bearing (rad, [0, 2 pi)) from point 1 to point 2."""
    dlon = lon2 - lon1
    y = math.sin(dlon) * math.cos(lat2)
    x = math.cos(lat1) * math.sin(lat2) - math.sin(lat1) * math.cos(lat2) * math.cos(dlon)
    return wrap_2pi(math.atan2(y, x))


def _radii(lat0: float, alt0_m: float) -> tuple[float, float]:
    """Metres per radian of latitude and of longitude at (lat0, alt0) (WGS-84, as the estimator)."""
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(lat0) ** 2)
    return WGS84_A_M * (1.0 - WGS84_E2) / w ** 3 + alt0_m, (WGS84_A_M / w + alt0_m) * math.cos(lat0)


def ned_offset_m(lat0: float, lon0: float, lat: float, lon: float, alt0_m: float = 0.0) -> tuple[float, float]:
    """Flat-earth (north, east) offset (m) of (lat, lon) from (lat0, lon0)."""
    mn, me = _radii(lat0, alt0_m)
    return (lat - lat0) * mn, wrap_pi(lon - lon0) * me


def offset_latlon(lat0: float, lon0: float, north_m: float, east_m: float,
                  alt0_m: float = 0.0) -> tuple[float, float]:
    """The point (lat, lon) at a flat-earth offset (north, east) m from (lat0, lon0)."""
    mn, me = _radii(lat0, alt0_m)
    return lat0 + north_m / mn, wrap_pi(lon0 + east_m / me)


def turn_rate_max(params, airspeed_m_s: float, half_span_m: float) -> float:
    """Largest turn rate the heading law flies (rad/s): coordinated turn at its bank limit."""
    v = max(airspeed_m_s, 1.0)
    return G * math.tan(bank_limit(params, v, half_span_m)) / v


def slew_heading(psi_rad: float, rate_rad_s: float, target_rad: float, rate_max_rad_s: float,
                 accel_rad_s2: float, dt_s: float) -> tuple[float, float]:
    """One step of the heading reference toward ``target_rad``: (heading rad in [0, 2 pi), rate rad/s).

    The rate is limited to +-rate_max and changes by at most accel dt per step (a trapezoidal profile:
    it brakes at the rate sqrt(2 accel |remaining|) so the reference stops on the target); accel <= 0:
    no acceleration limit (the rate jumps to +-rate_max)."""
    rem = wrap_pi(target_rad - psi_rad)
    if accel_rad_s2 <= 0.0:
        step = max(-rate_max_rad_s * dt_s, min(rate_max_rad_s * dt_s, rem))
        return wrap_2pi(psi_rad + step), step / dt_s
    v_stop = math.copysign(min(rate_max_rad_s, math.sqrt(2.0 * accel_rad_s2 * abs(rem))), rem)
    rate = rate_rad_s + max(-accel_rad_s2 * dt_s, min(accel_rad_s2 * dt_s, v_stop - rate_rad_s))
    if abs(rem) <= abs(rate) * dt_s:
        return wrap_2pi(target_rad), 0.0
    return wrap_2pi(psi_rad + rate * dt_s), rate


def min_turn_radius(params, airspeed_m_s: float, half_span_m: float, wind_m_s: float = 0.0) -> float:
    """Tightest ground circle (m) guidance lays out: TURN_MARGIN (V + W)^2 / (V r_turn)."""
    v = max(airspeed_m_s, 1.0)
    return TURN_MARGIN * (v + abs(wind_m_s)) ** 2 / (v * turn_rate_max(params, v, half_span_m))


def heading_time_constant(params, airspeed_m_s: float) -> float:
    """Time constant (s) of the heading loop for small errors: Phi = HDG_K e, psi' = g Phi / V."""
    return max(airspeed_m_s, 1.0) / (G * params["HDG_K"])


def heading_for_course(course_rad: float, airspeed_m_s: float, wind_ne=(0.0, 0.0)) -> tuple[float, float]:
    """(heading, ground speed): the heading whose air velocity plus the wind lies along ``course_rad``.

    sin(psi - chi) = (w_n sin chi - w_e cos chi) / V; a cross wind beyond the airspeed is met at 90 deg
    (the ground speed along the course is then what is left, possibly negative).
    """
    v = max(airspeed_m_s, 1.0)
    wn, we = float(wind_ne[0]), float(wind_ne[1])
    s = (wn * math.sin(course_rad) - we * math.cos(course_rad)) / v
    crab = math.asin(max(-1.0, min(1.0, s)))
    gs = v * math.cos(crab) + wn * math.cos(course_rad) + we * math.sin(course_rad)
    return wrap_2pi(course_rad + crab), gs


def track_course(p_ne, a_ne, b_ne, lookahead_m: float) -> tuple[float, float, float]:
    """Track following from a to b: (course, cross-track error right of track, along-track distance to go).

    A leg shorter than 1 m is flown direct to b (cross-track 0)."""
    dn, de = b_ne[0] - a_ne[0], b_ne[1] - a_ne[1]
    length = math.hypot(dn, de)
    if length < 1.0:
        to_n, to_e = b_ne[0] - p_ne[0], b_ne[1] - p_ne[1]
        return wrap_2pi(math.atan2(to_e, to_n)), 0.0, math.hypot(to_n, to_e)
    tn, te = dn / length, de / length
    rn, re = p_ne[0] - a_ne[0], p_ne[1] - a_ne[1]
    xtrack = tn * re - te * rn
    to_go = tn * (b_ne[0] - p_ne[0]) + te * (b_ne[1] - p_ne[1])
    course = math.atan2(te, tn) - math.atan(xtrack / max(lookahead_m, 1.0))
    return wrap_2pi(course), xtrack, to_go


def loiter_course(p_ne, c_ne, radius_m: float, direction: int, lookahead_m: float,
                  ground_speed_m_s: float) -> tuple[float, float, float]:
    """Loiter vector field: (course, radial error d - R, course-rate feed-forward rad/s).

    ``direction`` +1 clockwise (right turns), -1 counter-clockwise. At the centre itself the bearing is
    taken as north."""
    rn, re = p_ne[0] - c_ne[0], p_ne[1] - c_ne[1]
    d = math.hypot(rn, re)
    gamma = math.atan2(re, rn) if d > 1e-6 else 0.0
    lam = 1.0 if direction >= 0 else -1.0
    err = d - radius_m
    x = err / max(lookahead_m, 1.0)
    course = gamma + lam * (0.5 * math.pi + math.atan(x))
    ff = lam * max(ground_speed_m_s, 0.0) / max(radius_m, 1.0) / math.sqrt(1.0 + x * x)
    return wrap_2pi(course), err, ff


def turn_distance(turn_radius_m: float, turn_angle_rad: float) -> float:
    """Distance before a fly-by waypoint at which the turn onto the next leg starts: R tan(|delta|/2),
    |delta| capped at 90 deg."""
    return turn_radius_m * math.tan(0.5 * min(abs(turn_angle_rad), 0.5 * math.pi))


def waypoint_reached(dist_m: float, to_go_m: float, accept_radius_m: float, turn_dist_m: float = 0.0) -> bool:
    """Reached: within the acceptance radius, or the along-track distance to go at or below the turn
    distance (0: the finish line through the waypoint)."""
    return dist_m <= accept_radius_m or to_go_m <= max(turn_dist_m, 0.0)
