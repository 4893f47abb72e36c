"""Flight modes, missions and failsafes flown on a kinematic point mass of the formation.

The model (:class:`PointMass`) flies the Demand's heading with the heading law's first-order response for
small errors (time constant V / (g HDG_K)), its turn rate limited to the yaw-rate limit, its altitude with
a first-order response limited to the pitch limit's climb rate, in a steady wind. It records the turn
rate the demand *asked* for (before the limit), so a demand the formation cannot follow fails the tests.
"""

import math

import numpy as np
import pytest

from autopilot import modes as M
from autopilot import navigation as nav
from autopilot.guidance import yaw_rate_limit
from autopilot.interface.mavlink import dialect as d
from autopilot.messages import Demand, Estimate
from autopilot.mission import Mission, MissionItem
from autopilot.params import ParamStore

HALF_SPAN = 107.635
LAT0, LON0, ALT0 = math.radians(35.0), math.radians(-117.0), 20000.0
DEG = math.pi / 180


class PointMass:
    def __init__(self, p, psi=0.0, v=33.15, wind=(0.0, 0.0), n=0.0, e=0.0, h=ALT0):
        self.p, self.psi, self.v, self.wind = p, psi, v, np.array([wind[0], wind[1], 0.0])
        self.n, self.e, self.h = n, e, h
        self.tau = nav.heading_time_constant(p, v)
        self.r_lim = yaw_rate_limit(p, HALF_SPAN)
        self.max_asked = 0.0
        self.position_valid = True
        self.attitude_valid = True

    def latlon(self):
        return nav.offset_latlon(LAT0, LON0, self.n, self.e, ALT0)

    def estimate(self, t):
        lat, lon = self.latlon()
        z3, z13 = np.zeros(3), np.zeros((1, 3))
        vel = np.array([self.v * math.cos(self.psi) + self.wind[0], self.v * math.sin(self.psi) + self.wind[1], 0.0])
        return Estimate(t, z13, z13, z13, np.array([self.n, self.e, -self.h]), vel, lat, lon, self.h, self.psi,
                        math.atan2(vel[1], vel[0]) % (2 * math.pi), float(np.hypot(vel[0], vel[1])), self.v,
                        self.wind, LAT0, LON0, ALT0, z3, z3, z3, np.zeros(2), self.attitude_valid, True, True,
                        self.position_valid, True, True, True, False, "mag", "pitot",
                        self.attitude_valid and self.position_valid, {})

    def advance(self, dt, demand: Demand):
        if demand.kind == "guidance":
            err = demand.heading_rad - self.psi
            asked = math.atan2(math.sin(err), math.cos(err)) / self.tau
            self.max_asked = max(self.max_asked, abs(asked))
            self.psi = (self.psi + dt * max(-self.r_lim, min(self.r_lim, asked))) % (2 * math.pi)
            climb = self.v * math.sin(self.p.si("PITCH_LIM"))
            self.h += dt * max(-climb, min(climb, (demand.altitude_m - self.h) / 10.0))
            self.v = demand.airspeed_m_s
        self.n += dt * (self.v * math.cos(self.psi) + self.wind[0])
        self.e += dt * (self.v * math.sin(self.psi) + self.wind[1])


class Run:
    """The mode manager on the point mass: ready after 10 s, steps of dt."""

    def __init__(self, p=None, wind=(0.0, 0.0), psi=0.0, mission=None, dt=1.0, **mm):
        self.p = p or ParamStore()
        self.sim = PointMass(self.p, psi=psi, wind=wind)
        self.mm = M.ModeManager(self.p, HALF_SPAN, mission=mission, theta_trim_rad=0.05, **mm)
        self.t, self.dt = 0.0, dt
        self.events, self.reached, self.log = [], [], []
        self.max_cmd_rate = 0.0
        self._last_cmd = None

    def step(self, ready=None):
        est = self.sim.estimate(self.t)
        dem = self.mm.step(self.t, est, self.t >= 10.0 if ready is None else ready)
        if dem.kind == "guidance":
            if self._last_cmd is not None:
                self.max_cmd_rate = max(self.max_cmd_rate, abs(nav.wrap_pi(dem.heading_rad - self._last_cmd)) / self.dt)
            self._last_cmd = dem.heading_rad
        self.events += self.mm.pop_events()
        self.reached += self.mm.pop_reached()
        self.sim.advance(self.dt, dem)
        self.log.append((self.t, self.sim.n, self.sim.e, self.sim.h, self.mm.mode))
        self.t += self.dt
        return dem

    def run(self, seconds, until=None):
        for _ in range(int(round(seconds / self.dt))):
            self.step()
            if until is not None and until(self):
                return True
        return False

    def texts(self):
        self.events += self.mm.pop_events()
        return [t for _, t in self.events]


def ne_of(lat, lon):
    return nav.ned_offset_m(LAT0, LON0, lat, lon, ALT0)


def item(seq, command, north=0.0, east=0.0, z=0.0, frame=d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, **prm):
    if command in (d.MAV_CMD_DO_JUMP, d.MAV_CMD_DO_CHANGE_SPEED, d.MAV_CMD_NAV_RETURN_TO_LAUNCH):
        return MissionItem(seq, frame, command, **prm)
    lat, lon = nav.offset_latlon(LAT0, LON0, north, east, ALT0)
    return MissionItem(seq, frame, command, x=round(math.degrees(lat) * 1e7), y=round(math.degrees(lon) * 1e7),
                       z=z, **prm)


def home_item():
    return MissionItem(0, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, x=350000000, y=-1170000000, z=ALT0)


def r_turn(p):
    return nav.turn_rate_max(p, 33.15, HALF_SPAN)


# ---------------------------------------------------------------------------------------------- modes
def test_mode_numbers_are_arduplanes():
    from pymavlink import mavutil

    table = mavutil.mode_mapping_bynumber(mavutil.mavlink.MAV_TYPE_FIXED_WING)
    for number, name in M.MODE_NAMES.items():
        assert table[number] == name


def test_trim_until_ready_then_the_initial_mode_holds_altitude_and_heading_of_entry():
    r = Run(psi=1.0, law_names=["aileron_1", "elevator_1", "rudder", "thrust"])
    assert r.mm.mode == M.INITIALISING
    for _ in range(5):
        assert r.step().kind == "trim"
    ok, why = r.mm.set_mode(M.CRUISE, r.t)
    assert not ok and "not ready" in why and r.mm.mode == M.INITIALISING
    assert any("not ready" in t for t in r.texts())
    r.run(6)
    assert r.mm.mode == M.CRUISE and r.mm.home is not None
    dem = r.step()
    assert dem.kind == "guidance" and dem.heading_rad == pytest.approx(1.0) and dem.altitude_m == pytest.approx(ALT0)
    assert dem.airspeed_m_s == pytest.approx(33.15)


def test_manual_before_ready_and_stick_mapping():
    names = ["elevator_1", "elevator_2", "aileron_1", "aileron_2", "rudder", "thrust"]
    lo, hi = [-0.1, -0.1, -0.3, -0.3, -0.2, -40.0], [0.2, 0.2, 0.3, 0.3, 0.2, 60.0]
    r = Run(law_names=names, law_limits=(lo, hi))
    r.step()
    assert r.mm.set_mode(M.MANUAL, r.t)[0]
    assert r.mm.manual_input(0.5, 1.0, -1.0, 0.5) == (M.ACCEPTED, "")
    dem = r.step()
    assert dem.kind == "manual"
    # forward stick: elevator TE down (nose down); right roll: xi < 0; right yaw: rudder < 0; idle: thrust low
    assert dem.manual == pytest.approx((0.1, 0.1, -0.3, -0.3, -0.1, -40.0))
    code, why = r.mm.manual_input(1.5, 0, 0, 0)
    assert code == M.DENIED and r.step().manual == pytest.approx(dem.manual)
    r.run(15)
    assert r.mm.mode == M.MANUAL  # the initial mode does not override the pilot's choice


def test_fbwa_centred_sticks_fly_level_at_trim_pitch_and_full_sticks_reach_the_limits():
    r = Run()
    r.run(11)
    assert r.mm.set_mode(M.FBWA, r.t)[0]
    dem = r.step()
    assert dem.kind == "attitude" and dem.pitch_rad == pytest.approx(0.05) and dem.bank_rad == 0.0
    r.mm.manual_input(-1.0, 1.0, 1.0, 0.0)  # full back, full right, full throttle
    dem = r.step()
    assert dem.pitch_rad == pytest.approx(0.05 + 2 * DEG)
    assert 9.80665 * math.tan(dem.bank_rad) / 33.15 <= yaw_rate_limit(r.p, HALF_SPAN)
    assert dem.airspeed_m_s == pytest.approx(33.15 + 1.198)


def test_cruise_heading_change_is_flown_within_the_turn_rate_limit():
    r = Run(wind=(3.0, -4.0))
    r.run(11)
    assert r.mm.change_heading(math.radians(95.0)) == (M.ACCEPTED, "")
    assert r.mm.change_altitude(ALT0 + 50.0) == (M.ACCEPTED, "")
    r.run(400)
    assert r.sim.psi == pytest.approx(math.radians(95.0), abs=0.5 * DEG)
    assert r.sim.h == pytest.approx(ALT0 + 50.0, abs=0.5)
    assert r.max_cmd_rate <= r_turn(r.p) * (1 + 1e-9)
    assert r.sim.max_asked <= yaw_rate_limit(r.p, HALF_SPAN)


# ---------------------------------------------------------------------------------------------- AUTO
def three_waypoints():
    wps = [(15000.0, 0.0), (15000.0, 15000.0), (0.0, 20000.0)]
    items = [home_item()] + [item(i + 1, d.MAV_CMD_NAV_WAYPOINT, n, e, 30.0 * (i + 1)) for i, (n, e) in enumerate(wps)]
    return Mission(items), wps


def test_three_waypoint_mission_is_flown_in_order_within_the_turn_limit_then_rtl():
    mission, wps = three_waypoints()
    r = Run(wind=(4.0, 3.0), mission=mission)
    r.run(11)
    assert r.mm.set_mode(M.AUTO, r.t) == (True, "")
    closest = {1: 1e9, 2: 1e9, 3: 1e9}
    for _ in range(4000):
        r.step()
        for seq, (n, e) in enumerate(wps, 1):
            closest[seq] = min(closest[seq], math.hypot(r.sim.n - n, r.sim.e - e))
        if r.mm.mode == M.RTL:
            break
    assert r.reached == [1, 2, 3]
    texts = r.texts()
    assert [t for t in texts if t.startswith("Reached")] == ["Reached waypoint #1", "Reached waypoint #2",
                                                             "Reached waypoint #3"]
    assert "mission complete" in texts and r.mm.mode == M.RTL
    # fly-by turns: the corner is cut by at most R (1 / cos(delta / 2) - 1) < 0.5 R; the last one is flown over
    rmin = nav.min_turn_radius(r.p, 33.15, HALF_SPAN, 5.0)
    assert closest[1] < 0.5 * rmin and closest[2] < 0.5 * rmin
    assert closest[3] < r.p["WP_RADIUS"] + 50.0
    assert r.sim.h == pytest.approx(ALT0 + 90.0, abs=1.0)
    assert r.max_cmd_rate <= r_turn(r.p) * (1 + 1e-9)
    assert r.sim.max_asked <= yaw_rate_limit(r.p, HALF_SPAN)


def test_track_following_holds_the_leg_in_a_crosswind():
    mission = Mission([home_item(), item(1, d.MAV_CMD_NAV_WAYPOINT, 40000.0, 0.0, 0.0)])
    r = Run(wind=(0.0, 8.0), psi=0.0, mission=mission)
    r.sim.e = 2000.0  # start 2 km right of the track home -> wp1 (the leg starts here, then holds its line)
    r.run(11)
    a = (r.sim.n, r.sim.e)  # the leg starts where AUTO is entered
    assert r.mm.set_mode(M.AUTO, r.t)[0]
    r.run(700)
    tn, te = 40000.0 - a[0], -a[1]
    xt = (tn * (r.sim.e - a[1]) - te * (r.sim.n - a[0])) / math.hypot(tn, te)  # right of the leg
    assert abs(xt) < 20.0 and r.mm.xtrack_error_m == pytest.approx(xt, abs=5.0)
    assert r.mm.wp_dist_m == pytest.approx(math.hypot(40000.0 - r.sim.n, r.sim.e), abs=40.0)  # one step before
    assert r.sim.psi > math.pi  # the air moves east: crabbed left (west) of the track
    assert r.mm.alt_error_m == pytest.approx(0.0, abs=1.0)


def test_do_jump_repeats_and_loiter_turns_complete():
    items = [home_item(),
             item(1, d.MAV_CMD_NAV_WAYPOINT, 15000.0, 0.0, 0.0),
             item(2, d.MAV_CMD_NAV_WAYPOINT, 15000.0, 15000.0, 0.0),
             item(3, d.MAV_CMD_DO_JUMP, param1=1, param2=2),
             item(4, d.MAV_CMD_DO_CHANGE_SPEED, param1=0, param2=34.0),
             item(5, d.MAV_CMD_NAV_LOITER_TURNS, 0.0, 0.0, 0.0, param1=1, param3=-4000.0)]
    r = Run(mission=Mission(items))
    r.run(11)
    assert r.mm.mission_start(0, 0) == (M.ACCEPTED, "")
    assert r.mm.mode == M.AUTO and r.mm.current_seq == 1
    r.run(12000, until=lambda s: s.mm.mode != M.AUTO)
    assert r.reached == [1, 2, 1, 2, 1, 2, 5]
    assert r.mm.speed_target_m_s == pytest.approx(34.0)
    assert r.mm.mode == M.RTL
    assert r.sim.max_asked <= yaw_rate_limit(r.p, HALF_SPAN)


def test_auto_refused_without_a_flyable_mission():
    r = Run(mission=Mission())
    r.run(11)
    ok, why = r.mm.set_mode(M.AUTO, r.t)
    assert not ok and "no mission" in why and r.mm.mode == M.CRUISE
    code, why = r.mm.mission_start(0, 0)
    assert code != M.ACCEPTED and r.mm.mode == M.CRUISE
    bad = Mission([home_item(), item(1, d.MAV_CMD_NAV_WAYPOINT, 1000.0, 0.0, 20000.0)])  # 40 km above home
    r.mm.set_mission(bad)
    ok, why = r.mm.set_mode(M.AUTO, r.t)
    assert not ok and "altitude" in why


# ---------------------------------------------------------------------------------------------- loiter, RTL, GUIDED
def circle_stats(log, centre, t_from):
    d = [math.hypot(n - centre[0], e - centre[1]) for t, n, e, h, m in log if t >= t_from]
    return min(d), max(d)


@pytest.mark.parametrize("ccw", [0, 1])
def test_loiter_stays_in_a_band_around_its_radius_in_wind(ccw):
    p = ParamStore()
    p.set("LOITER_CCW", ccw)
    r = Run(p=p, wind=(5.0, 0.0), psi=1.0)
    r.run(11)
    centre = (r.sim.n, r.sim.e)
    assert r.mm.set_mode(M.LOITER, r.t)[0]
    rad = max(p["LOITER_RAD"], nav.min_turn_radius(p, 33.15, HALF_SPAN, 5.0))
    assert any("below" in t for t in r.texts())  # 3000 m is tighter than the formation flies in 5 m/s of wind
    r.run(4000)
    lo, hi = circle_stats(r.log, centre, 2000.0)
    assert rad * 0.97 < lo and hi < rad * 1.03
    assert rad >= 33.15 / yaw_rate_limit(p, HALF_SPAN)
    # direction: the angular momentum about the centre (north x east), clockwise seen from above is positive
    (_, n1, e1, *_), (_, n2, e2, *_) = r.log[-2], r.log[-1]
    h = (n1 - centre[0]) * (e2 - e1) - (e1 - centre[1]) * (n2 - n1)
    assert (h > 0) == (ccw == 0)
    assert r.sim.max_asked <= yaw_rate_limit(p, HALF_SPAN)


def test_rtl_returns_home_and_loiters_at_rtl_altitude():
    p = ParamStore()
    p.set("RTL_ALT", 100.0)
    r = Run(p=p, psi=0.5, wind=(-3.0, 2.0))
    r.run(11)
    home = ne_of(*r.mm.home[:2])
    r.run(900)  # cruise away about 30 km
    assert math.hypot(r.sim.n - home[0], r.sim.e - home[1]) > 25000.0
    assert r.mm.set_mode(M.RTL, r.t)[0]
    r.run(6000)
    rad = nav.min_turn_radius(p, 33.15, HALF_SPAN, math.hypot(3, 2))
    lo, hi = circle_stats(r.log, home, r.t - 1500)
    assert rad * 0.97 < lo and hi < rad * 1.03
    assert r.sim.h == pytest.approx(ALT0 + 100.0, abs=1.0)
    assert "RTL: home reached, loitering" in r.texts()


def test_guided_reposition_reaches_the_point_and_loiters_there():
    r = Run(psi=2.0)
    r.run(11)
    lat, lon = nav.offset_latlon(LAT0, LON0, -12000.0, 9000.0, ALT0)
    assert r.mm.reposition(lat, lon, ALT0 + 40.0, 5000.0) == (M.ACCEPTED, "")
    assert r.mm.mode == M.GUIDED
    r.run(4000)
    target = ne_of(lat, lon)
    lo, hi = circle_stats(r.log, target, r.t - 1000)
    assert 5000.0 * 0.97 < lo and hi < 5000.0 * 1.03
    assert r.sim.h == pytest.approx(ALT0 + 40.0, abs=1.0)
    assert "GUIDED: target reached, loitering" in r.texts()
    # heading hold in GUIDED
    assert r.mm.change_heading(math.radians(10.0)) == (M.ACCEPTED, "")
    r.run(600)
    assert r.sim.psi == pytest.approx(math.radians(10.0), abs=0.5 * DEG)


def test_guided_without_target_loiters_in_place():
    r = Run()
    r.run(11)
    centre = (r.sim.n, r.sim.e)
    assert r.mm.set_mode(M.GUIDED, r.t)[0]
    r.run(3000)
    rad = max(r.p["LOITER_RAD"], nav.min_turn_radius(r.p, 33.15, HALF_SPAN))
    lo, hi = circle_stats(r.log, centre, r.t - 1000)
    assert rad * 0.97 < lo and hi < rad * 1.03


# ---------------------------------------------------------------------------------------------- failsafes
@pytest.mark.parametrize("action,mode", [(0, M.CRUISE), (1, M.LOITER), (2, M.RTL)])
def test_gcs_failsafe_after_the_timeout_and_clears_staying_in_mode(action, mode):
    p = ParamStore()
    p.set("FS_GCS_ACTION", action)
    r = Run(p=p, dt=0.5)
    r.run(60)  # no heartbeat ever seen: no failsafe
    assert r.mm.mode == M.CRUISE and not r.mm.failsafe
    r.mm.gcs_heartbeat(r.t)
    t_hb = r.t
    while r.t <= t_hb + p["FS_GCS_TIMEOUT"]:
        r.step()
        assert not r.mm.gcs_failsafe
    r.step()
    assert r.mm.gcs_failsafe and r.mm.mode == mode
    assert any("GCS heartbeat lost" in t for t in r.texts())
    r.run(30)
    r.mm.gcs_heartbeat(r.t)
    assert not r.mm.gcs_failsafe and r.mm.mode == mode
    assert any("cleared" in t and "until the GCS changes mode" in t for t in r.texts())
    r.run(5)
    assert r.mm.mode == mode
    r.mm.gcs_heartbeat(r.t)
    assert r.mm.set_mode(M.FBWA, r.t)[0] and r.mm.mode == M.FBWA


def test_position_loss_falls_back_to_cruise_heading_hold():
    mission, _ = three_waypoints()
    r = Run(mission=mission)
    r.run(11)
    assert r.mm.set_mode(M.AUTO, r.t)[0]
    r.run(100)
    r.sim.position_valid = False
    r.run(2)  # shorter than FS_POS_TIMEOUT (3 s): a navigation-filter restart is flown through
    assert r.mm.mode == M.AUTO and not r.mm.failsafe
    r.sim.position_valid = True
    r.step()
    r.sim.position_valid = False
    r.run(4)  # invalid from the first of these steps: 3 s later the fallback
    assert r.mm.mode == M.CRUISE and r.mm.failsafe
    assert any("position estimate lost" in t for t in r.texts())
    ok, why = r.mm.set_mode(M.LOITER, r.t)
    assert not ok and "position" in why
    psi = r.sim.psi
    r.run(100)
    assert r.sim.psi == pytest.approx(psi, abs=0.2 * DEG)
    r.sim.position_valid = True
    r.step()
    assert r.mm.mode == M.CRUISE and not r.mm.failsafe
    assert r.mm.set_mode(M.AUTO, r.t)[0]


def test_attitude_loss_is_announced():
    r = Run()
    r.run(11)
    r.sim.attitude_valid = False
    r.step(ready=False)
    assert any("attitude estimate lost" in t for t in r.texts())
    assert not r.mm.set_mode(M.LOITER, r.t)[0]


def test_refusals_change_nothing():
    mission, _ = three_waypoints()
    r = Run(mission=mission)
    r.run(11)
    before = (r.mm.mode, r.mm.altitude_target_m, r.mm.speed_target_m_s, r.mm.current_seq)
    dem = r.step()
    r.sim.advance(-1.0, dem)  # undo the model's step so the next demand is comparable
    r.t -= 1.0
    refusals = [
        r.mm.set_mode(3, r.t), r.mm.set_mode("x", r.t), r.mm.set_mode(M.INITIALISING, r.t),
        r.mm.change_altitude(float("nan")), r.mm.change_altitude(1e6), r.mm.change_altitude(float("inf")),
        r.mm.change_speed(float("nan")), r.mm.change_speed(50.0), r.mm.change_speed(10.0),
        r.mm.change_heading(float("nan")),
        r.mm.reposition(2.0, 0.0, ALT0), r.mm.reposition(LAT0, LON0, float("inf")),
        r.mm.reposition(LAT0, LON0, ALT0, float("nan")), r.mm.reposition(float("nan"), LON0, ALT0),
        r.mm.manual_input(float("nan"), 0, 0, 0), r.mm.manual_input(0, 0, 0, -1.01),
        r.mm.set_current(17), r.mm.set_current(-1), r.mm.mission_start(9, 0), r.mm.mission_start(1.5, 0),
    ]
    for res in refusals:
        assert (res[0] is False or (res[0] is not True and res[0] != M.ACCEPTED)) and res[1]
    assert (r.mm.mode, r.mm.altitude_target_m, r.mm.speed_target_m_s, r.mm.current_seq) == before
    assert r.step() == dem
    assert sum(1 for sev, _ in r.events if sev == M.WARNING) >= len(refusals) - 1
    # mode-dependent refusals
    r.mm.set_mode(M.FBWA, r.t)
    assert r.mm.change_altitude(ALT0 + 10)[0] == M.DENIED and r.mm.change_heading(1.0)[0] == M.DENIED


def test_a_reversed_heading_command_turns_the_new_way_at_once():
    """+60 deg, then -60 deg while the slewed command leads the lagging formation: the next demand lies
    on the new side of the present heading (the slew restarts there) and the turn reverses in one step."""
    r = Run(dt=0.5)
    r.run(11)
    assert r.mm.change_heading(math.radians(60.0))[0] == M.ACCEPTED
    r.run(40, until=lambda run: run.sim.psi > math.radians(20.0))
    lead = nav.wrap_pi(r.mm.targets.heading_ref_rad - r.sim.psi)
    assert lead > math.radians(1.0)  # the command leads the turn: the case that used to lag
    assert r.mm.change_heading(math.radians(-60.0))[0] == M.ACCEPTED
    psi0 = r.sim.psi
    dem = r.step()
    assert nav.wrap_pi(dem.heading_rad - psi0) <= 0.0
    r.step()
    assert nav.wrap_pi(r.sim.psi - psi0) < 0.0
    # a new target on the same side keeps the lead (no glitch in a turn that goes on)
    r2 = Run(dt=0.5)
    r2.run(11)
    r2.mm.change_heading(math.radians(60.0))
    r2.run(40, until=lambda run: run.sim.psi > math.radians(20.0))
    before = r2.mm.targets.heading_ref_rad
    r2.mm.change_heading(math.radians(90.0))
    assert r2.mm.targets.heading_ref_rad == before


def test_one_class_per_mode_behind_the_manager():
    """Every supported mode is its own Mode object (enter, exit, update), and the manager's demand is the
    active mode's update: a mode class swapped in for CRUISE flies instead of the heading hold."""
    r = Run()
    modes = r.mm._modes
    assert sorted(modes) == sorted(M.MODE_NAMES) and len({type(m) for m in modes.values()}) == len(modes)
    assert all(isinstance(m, M.Mode) and m.number == n for n, m in modes.items())
    r.run(12.0)
    assert r.mm.mode == M.CRUISE

    class Probe(M.Mode):
        number = M.CRUISE

        def update(self, est, dt):
            return Demand("trim")

    r.mm._modes[M.CRUISE] = r.mm._active = Probe(r.mm)
    assert r.mm.step(r.t, r.sim.estimate(r.t), True).kind == "trim"


@pytest.mark.parametrize("mode, takes", [
    (M.CRUISE, {"altitude", "heading", "speed"}), (M.LOITER, {"altitude", "speed"}),
    (M.RTL, {"altitude", "speed"}), (M.GUIDED, {"altitude", "heading", "speed"}), (M.AUTO, {"speed"}),
    (M.FBWA, {"speed"}), (M.MANUAL, set())])
def test_each_mode_answers_the_ground_station_requests_it_takes(mode, takes):
    """Altitude, heading and airspeed changes with valid arguments are the active mode's to take or refuse;
    a refusal changes nothing."""
    mission, _ = three_waypoints()
    r = Run(mission=mission, law_names=["aileron_1", "elevator_1", "rudder", "thrust"])
    r.run(11)
    assert r.mm.set_mode(mode, r.t)[0] is True and r.mm.mode == mode
    before = (r.mm.altitude_target_m, r.mm.targets.heading_rad, r.mm.speed_target_m_s)
    got = {"altitude": r.mm.change_altitude(ALT0 + 20.0), "heading": r.mm.change_heading(1.0),
           "speed": r.mm.change_speed(r.mm.cruise_airspeed_m_s + 0.5)}
    assert {k for k, (code, _) in got.items() if code == M.ACCEPTED} == takes
    assert all(code == M.DENIED and M.MODE_NAMES[mode] in why for k, (code, why) in got.items() if k not in takes)
    after = (r.mm.altitude_target_m, r.mm.targets.heading_rad, r.mm.speed_target_m_s)
    for i, k in enumerate(("altitude", "heading", "speed")):
        assert (after[i] != before[i]) == (k in takes)


def test_the_manager_checks_the_arguments_and_the_active_mode_answers():
    """A mode of its own (a probe in place of CRUISE) gets the altitude change once the manager has found
    it finite and within NAV_ALT_MIN..NAV_ALT_MAX, and its answer is the command's."""
    r = Run()
    r.run(12.0)
    asked = []

    class Probe(M.Mode):
        number = M.CRUISE

        def update(self, est, dt):
            return Demand("trim")

        def change_altitude(self, alt_m):
            asked.append(alt_m)
            return M.FAILED, "probe"

    r.mm._modes[M.CRUISE] = r.mm._active = Probe(r.mm)
    assert r.mm.change_altitude(float("nan"))[0] == M.DENIED and r.mm.change_altitude(1e6)[0] == M.DENIED
    assert r.mm.change_altitude(ALT0 + 5.0) == (M.FAILED, "probe") and asked == [ALT0 + 5.0]


def test_a_target_between_the_heading_and_a_leading_command_turns_back_at_once():
    """+60 deg; while the command leads the turn, a target between the heading and the command: the slew
    restarts from the present heading (the old command would first carry the turn on past the target)."""
    r = Run(dt=0.5)
    r.run(11)
    r.mm.change_heading(math.radians(60.0))
    r.run(60, until=lambda run: run.sim.psi > math.radians(20.0))
    psi0 = r.sim.psi
    assert nav.wrap_pi(r.mm.targets.heading_ref_rad - psi0) > math.radians(1.0)
    target = psi0 + math.radians(0.5)
    assert r.mm.change_heading(target)[0] == M.ACCEPTED
    assert r.mm.targets.heading_ref_rad == r.mm.estimate.heading_rad  # from the present heading (the last estimate's)
    beyond = []
    for _ in range(240):
        r.step()
        beyond.append(nav.wrap_pi(r.sim.psi - target))
    assert abs(beyond[-1]) < math.radians(0.3)
    assert max(beyond) < math.radians(2.0)  # the old command would have carried it on toward 60 deg


def test_a_reposition_inside_the_loiter_radius_flies_to_the_point_then_circles_it():
    """A point 1.5 km away, 43 deg right, LOITER_RAD 4 km: the first turn is to the right, the formation
    passes close to the point, then circles it at the radius (ArduPlane's behaviour)."""
    r = Run(psi=0.0)
    r.run(11)
    n0, e0 = r.sim.n, r.sim.e
    bearing = math.radians(43.0)
    lat, lon = nav.offset_latlon(LAT0, LON0, n0 + 1500.0 * math.cos(bearing), e0 + 1500.0 * math.sin(bearing), ALT0)
    assert r.mm.reposition(lat, lon, ALT0, None) == (M.ACCEPTED, "")
    r.run(20)
    assert nav.wrap_pi(r.sim.psi) > math.radians(5.0)  # turning right, toward the point
    target = ne_of(lat, lon)
    r.run(4000)
    closest = min(math.hypot(n - target[0], e - target[1]) for t, n, e, h, m in r.log)
    assert closest < 1000.0
    assert any("point reached" in t for t in r.texts())
    rad = max(r.p["LOITER_RAD"], nav.min_turn_radius(r.p, 33.15, HALF_SPAN))
    lo, hi = circle_stats(r.log, target, r.t - 1000)
    assert rad * 0.97 < lo and hi < rad * 1.03


def test_rc_override_is_the_sticks_in_fbwa_and_manual_until_it_times_out():
    """MAVProxy's `rc 1 1800` (RC_CHANNELS_OVERRIDE, channel 1 at 1800 us): FBWA banks right by 0.6 of the
    bank limit; pitch channel high = nose up; ignored channels (65535) keep their stick, released ones (0)
    centre it; RC_OVERRIDE_TIME s
    after the last override the sticks centre, announced; RCMAP_ROLL moves the roll stick to another channel."""
    r = Run(dt=0.5, law_names=("aileron", "elevator", "rudder", "thrust"),
            law_limits=([-0.1, -0.1, -0.1, -20.0], [0.1, 0.1, 0.1, 20.0]))
    r.run(11)
    assert r.mm.set_mode(M.FBWA, r.t)[0]
    assert r.mm.rc_override([1800] + [0] * 17, r.t) == (M.ACCEPTED, "")
    dem = r.step()
    full = dem.bank_rad / 0.6
    assert dem.bank_rad > 0.0 and dem.pitch_rad == pytest.approx(0.05)
    r.mm.rc_override([65535, 1700, 65535, 65535] + [0] * 14, r.t)  # pitch only: roll kept (65535: ignore)
    dem = r.step()
    assert dem.bank_rad == pytest.approx(0.6 * full) and dem.pitch_rad > 0.05
    r.mm.rc_override([0, 65535, 65535, 65535] + [0] * 14, r.t)  # `rc 1 0`: roll released, centred
    assert r.step().bank_rad == 0.0
    r.mm.rc_override([1800] + [65535] * 17, r.t)
    assert r.mm.rc_override([3000] + [0] * 17, r.t)[0] == M.DENIED  # out of range: nothing changes
    assert r.step().bank_rad == pytest.approx(0.6 * full)
    r.run(r.p["RC_OVERRIDE_TIME"] + 1.0)
    assert r.step().bank_rad == 0.0 and any("RC override lost" in t for t in r.texts())
    r.p.set("RCMAP_ROLL", 5)
    r.mm.rc_override([1800, 1500, 1500, 1500, 1200] + [0] * 13, r.t)
    assert r.step().bank_rad == pytest.approx(-0.6 * full)
    assert r.mm.set_mode(M.MANUAL, r.t)[0]
    r.mm.rc_override([65535, 65535, 65535, 1750] + [0] * 14, r.t)  # yaw channel: rudder (right pedal -> negative)
    assert r.step().manual[2] == pytest.approx(-0.5 * 0.1)


def test_guidance_crabs_into_the_wind_estimate_through_a_lag_of_nav_wind_tau():
    """The wind guidance uses (ModeManager.wind) starts at the first valid estimate (a steady wind is crabbed
    into at once) and follows a change as 1 - exp(-t / NAV_WIND_TAU) (the exact first-order step); 0 is the
    estimate itself. The point mass's estimate is its true wind."""
    for tau in (120.0, 0.0):
        p = ParamStore()
        p.set("NAV_WIND_TAU", tau)
        r = Run(p, wind=(0.0, -3.0))
        r.step()
        assert r.mm.wind(r.sim.estimate(r.t)) == pytest.approx((0.0, -3.0))
        r.sim.wind = np.array([2.0, -3.0, 0.0])  # a 2 m/s wind from the south joins
        for _ in range(60):
            r.t += r.dt
            r.step()
        want = 2.0 * (1.0 - math.exp(-60.0 / tau)) if tau else 2.0
        assert r.mm.wind(r.sim.estimate(r.t)) == pytest.approx((want, -3.0), abs=1e-9)
