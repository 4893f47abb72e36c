"""Navigation geometry and guidance laws against closed forms (autopilot/navigation.py)."""

import math

import pytest

from autopilot import navigation as nav
from autopilot.guidance import yaw_rate_limit
from autopilot.params import ParamStore

DEG = math.pi / 180
HALF_SPAN = 107.635


def test_great_circle_distance_and_bearing_closed_forms():
    # one degree of latitude on the sphere, a quarter meridian, and the equator
    assert nav.gc_distance_m(0.0, 0.0, DEG, 0.0) == pytest.approx(nav.R_EARTH_M * DEG, rel=1e-12)
    assert nav.gc_distance_m(0.0, 0.0, math.pi / 2, 0.0) == pytest.approx(nav.R_EARTH_M * math.pi / 2, rel=1e-12)
    assert nav.gc_distance_m(0.0, 0.0, 0.0, 2 * DEG) == pytest.approx(nav.R_EARTH_M * 2 * DEG, rel=1e-12)
    assert nav.gc_bearing_rad(0.0, 0.0, 0.0, DEG) == pytest.approx(math.pi / 2)
    assert nav.gc_bearing_rad(0.0, 0.0, -DEG, 0.0) == pytest.approx(math.pi)
    assert nav.gc_bearing_rad(0.0, DEG, 0.0, 0.0) == pytest.approx(1.5 * math.pi)
    # going north-east at 45 deg latitude the initial bearing is below 45 deg (great circle bends poleward)
    b = nav.gc_bearing_rad(45 * DEG, 0.0, 45 * DEG, 10 * DEG)
    assert 80 * DEG < b < 90 * DEG


def test_flat_earth_offsets_round_trip_and_agree_with_the_great_circle():
    lat0, lon0 = 48 * DEG, 11 * DEG
    for n, e in ((20000.0, 0.0), (0.0, -20000.0), (14000.0, 14000.0)):
        lat, lon = nav.offset_latlon(lat0, lon0, n, e, 20000.0)
        n2, e2 = nav.ned_offset_m(lat0, lon0, lat, lon, 20000.0)
        assert (n2, e2) == pytest.approx((n, e), abs=1e-6)
        # sphere vs ellipsoid + altitude: within 1 % over 20 km; the bearing within 0.2 deg
        assert nav.gc_distance_m(lat0, lon0, lat, lon) == pytest.approx(math.hypot(n, e), rel=1e-2)
        b = nav.gc_bearing_rad(lat0, lon0, lat, lon)
        assert abs(nav.wrap_pi(b - math.atan2(e, n))) < 0.2 * DEG
    # across the date line the longitude offset wraps
    n, e = nav.ned_offset_m(0.0, math.pi - 1e-4, 0.0, -math.pi + 1e-4)
    assert 0 < e < 2000.0


def test_crab_angle_puts_the_ground_track_on_the_course():
    v = 33.15
    for course in (0.0, 0.7, 2.0, 4.0):
        for wind in ((0.0, 8.0), (-5.0, 3.0), (6.0, 0.0)):
            psi, gs = nav.heading_for_course(course, v, wind)
            vn, ve = v * math.cos(psi) + wind[0], v * math.sin(psi) + wind[1]
            assert math.atan2(ve, vn) == pytest.approx(nav.wrap_pi(course), abs=1e-9)
            assert math.hypot(vn, ve) == pytest.approx(gs, rel=1e-12)
    psi, gs = nav.heading_for_course(0.0, v, (0.0, 10.0))  # wind from the west: head left of north
    assert math.sin(psi) < 0 and gs == pytest.approx(math.sqrt(v * v - 100.0))


def test_track_course_signs_and_lookahead():
    a, b = (0.0, 0.0), (10000.0, 0.0)  # leg north
    course, xt, to_go = nav.track_course((2000.0, 500.0), a, b, 1000.0)  # 500 m right (east) of track
    assert xt == pytest.approx(500.0) and to_go == pytest.approx(8000.0)
    assert nav.wrap_pi(course) == pytest.approx(-math.atan(0.5))  # steer back left
    course, xt, _ = nav.track_course((2000.0, -1e6), a, b, 1000.0)  # far left: nearly perpendicular
    assert xt == pytest.approx(-1e6) and nav.wrap_pi(course) == pytest.approx(math.pi / 2, abs=2e-3)
    course, xt, to_go = nav.track_course((5.0, 5.0), (0.0, 0.0), (0.5, 0.0), 100.0)  # degenerate leg: direct
    assert xt == 0.0 and course == pytest.approx(nav.wrap_2pi(math.atan2(-5.0, -4.5)))


def test_loiter_vector_field():
    c, r, look = (0.0, 0.0), 3000.0, 3000.0
    course, err, ff = nav.loiter_course((3000.0, 0.0), c, r, +1, look, 33.0)  # north of the centre, on the circle
    assert err == pytest.approx(0.0) and course == pytest.approx(math.pi / 2)  # clockwise: eastwards
    assert ff == pytest.approx(33.0 / 3000.0)
    course, _, ff = nav.loiter_course((3000.0, 0.0), c, r, -1, look, 33.0)
    assert course == pytest.approx(1.5 * math.pi) and ff == pytest.approx(-33.0 / 3000.0)
    course, err, ff = nav.loiter_course((1e7, 0.0), c, r, +1, look, 33.0)  # far north: head for the centre
    assert abs(nav.wrap_pi(course - math.pi)) < 1e-3 and abs(ff) < 1e-5


def test_turn_radius_is_never_tighter_than_the_yaw_rate_limit():
    p = ParamStore()
    r_yaw = yaw_rate_limit(p, HALF_SPAN)
    r_turn = nav.turn_rate_max(p, 33.15, HALF_SPAN)
    assert r_turn <= r_yaw + 1e-15
    assert r_turn == pytest.approx(9.80665 * math.tan(p.si("BANK_LIM")) / 33.15)  # BANK_LIM binds at the defaults
    assert nav.min_turn_radius(p, 33.15, HALF_SPAN) >= 33.15 / r_yaw
    assert nav.min_turn_radius(p, 33.15, HALF_SPAN, 5.0) == pytest.approx(
        nav.TURN_MARGIN * 38.15 ** 2 / (33.15 * r_turn))
    assert nav.heading_time_constant(p, 33.15) == pytest.approx(33.15 / (9.80665 * 0.25))


def test_waypoint_acceptance_and_turn_distance():
    assert nav.turn_distance(3000.0, 0.0) == 0.0
    assert nav.turn_distance(3000.0, math.pi / 2) == pytest.approx(3000.0)
    assert nav.turn_distance(3000.0, -math.pi) == pytest.approx(3000.0)  # capped at 90 deg
    assert nav.waypoint_reached(150.0, 150.0, 200.0)
    assert not nav.waypoint_reached(5000.0, 4000.0, 200.0)
    assert nav.waypoint_reached(5000.0, -1.0, 200.0)  # past the finish line
    assert nav.waypoint_reached(5000.0, 2900.0, 200.0, 3000.0)  # fly-by: the turn begins


@pytest.mark.parametrize("target_deg", [95.0, -60.0, 1.0])
def test_heading_reference_is_a_trapezoid_that_stops_on_the_target(target_deg):
    r_max, acc, dt = 0.62 * DEG, 0.1 * DEG, 0.01
    psi, rate, t = 0.0, 0.0, 0.0
    rates = []
    target = math.radians(target_deg) % (2 * math.pi)
    while t < 400.0:
        psi_new, rate_new = nav.slew_heading(psi, rate, target, r_max, acc, dt)
        assert abs(rate_new) <= r_max + 1e-15
        assert abs(rate_new - rate) <= acc * dt * (1 + 1e-9) or rate_new == 0.0
        psi, rate, t = psi_new, rate_new, t + dt
        rates.append(rate)
        if psi == target and rate == 0.0:
            break
    assert psi == target and rate == 0.0
    theta = abs(math.radians(target_deg))
    # closed form: a trapezoid takes theta / r_max + r_max / acc when it reaches r_max, else 2 sqrt(theta / acc)
    t_closed = theta / r_max + r_max / acc if theta > r_max ** 2 / acc else 2 * math.sqrt(theta / acc)
    assert t == pytest.approx(t_closed, abs=0.3)
    assert max(abs(x) for x in rates) == pytest.approx(min(r_max, math.sqrt(theta * acc)), rel=0.02)


def test_heading_reference_without_an_acceleration_limit_jumps_to_the_turn_rate():
    psi, rate = nav.slew_heading(0.0, 0.0, 1.0, 0.01, 0.0, 0.01)
    assert rate == pytest.approx(0.01) and psi == pytest.approx(1e-4)
