"""Every parameter is read by the code it describes: live (a change changes behaviour, each one probed
below), read at start (marked, and read when the flight code and its ground-station server start), or
read-only (SCHED_LOOP_RATE, checked against the controller)."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot import modes as M
from autopilot.allocation import YawAllocator
from autopilot.estimation import Estimator
from autopilot.flight import FlightCode
from autopilot.gcs.server import GroundStationServer
from autopilot.guidance import OuterLoops
from autopilot.hal import decode
from autopilot.mission import Mission
from autopilot.params import BY_NAME, DEFINITIONS, ParamError, ParamStore
from autopilot.vehicle import Vehicle
from autopilot.interface.airframe import load_airframe
from autopilot.interface.mavlink import dialect
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator
from test_modes import ALT0, HALF_SPAN, PointMass, home_item, item

ROOT = Path(__file__).resolve().parents[2] / "autopilot"


def _string_constants() -> set[str]:
    """Every string literal of the flight code, less the definitions table itself."""
    found = set()
    for path in ROOT.rglob("*.py"):
        tree = ast.parse(path.read_text())
        skip = set()
        if path.name == "params.py":
            for node in tree.body:
                if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "DEFINITIONS":
                    skip = {id(n) for n in ast.walk(node)}
        found |= {n.value for n in ast.walk(tree)
                  if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in skip}
    return found


class RecordingStore(ParamStore):
    """A ParamStore that records the names read."""

    def __init__(self):
        super().__init__()
        self.read = set()

    def __getitem__(self, name):
        self.read.add(name)
        return super().__getitem__(name)

    def si(self, name):
        self.read.add(name)
        return super().si(name)


def test_every_parameter_is_read_by_the_flight_code():
    """A parameter that no code reads is a promise nothing keeps: its name must appear in the flight code
    (other than in the table)."""
    literals = _string_constants()
    unread = [p.name for p in DEFINITIONS if p.name not in literals]
    assert not unread, f"parameters read nowhere in autopilot/: {unread}"


def test_read_at_start_parameters_are_marked_and_read_at_start():
    """Every parameter marked read-at-start (or read-only) says so in its description and is read while
    the vehicle and its ground-station server are built; one read there but not marked must be read
    again in the loop, or be applied when the parameter protocol changes it, so a change takes effect."""
    p = RecordingStore()
    v = Vehicle(load_airframe("demo3"), p)
    server = GroundStationServer(v, ["udpin:127.0.0.1:0"])
    server.close()
    at_start = set(p.read)
    for d in DEFINITIONS:
        if d.at_start or d.readonly:
            assert d.name in at_start, f"{d.name} is marked read at start but not read when the vehicle starts"
        assert ("read at start" in d.doc) == d.at_start and ("read-only" in d.doc) == d.readonly
    p.read.clear()
    for k in range(3):
        v.loop(0.01 * k)
    applied = {"MIS_ITEM_TIMEOUT": (4.0, lambda: server.missions.retry_s),
               "MIS_ITEM_RETRIES": (7.0, lambda: server.missions.max_retries)}
    for name, (value, seen) in applied.items():
        server.params.set(name, value)
        assert seen() == value, name
    unmarked = {n for n in at_start if not BY_NAME[n].at_start and not BY_NAME[n].readonly}
    assert unmarked <= p.read | set(applied), f"read at start only, not marked: {sorted(unmarked - p.read)}"


def test_loop_rate_is_read_only_and_fixed_by_the_controller():
    p = ParamStore()
    assert BY_NAME["SCHED_LOOP_RATE"].readonly
    with pytest.raises(ParamError, match="read-only"):
        p.set("SCHED_LOOP_RATE", 50)
    assert p.set("SCHED_LOOP_RATE", 100) == 100.0
    fc = FlightCode(load_airframe("demo3"), p)
    assert fc.dt_s * p["SCHED_LOOP_RATE"] == pytest.approx(1.0)
    p.values["SCHED_LOOP_RATE"] = 50.0  # as if stored: a controller at another rate is refused
    with pytest.raises(ValueError, match="SCHED_LOOP_RATE"):
        FlightCode(load_airframe("demo3"), p)


@pytest.fixture(scope="module")
def feed():
    """4 s of demo3's trimmed flight as typed samples per step (through the wire), then 1 s of silence
    (every sensor stale at its default rates and SENS_STALE_PER)."""
    af = load_airframe("demo3")
    sim = Simulator(af, seed=5)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    steps = []
    for _ in range(400):
        wire = b"".join(m.pack(tx) for m in sensor_messages(tx, sim, sim.sample_sensors()))
        steps.append((sim.t_s, [s for m in rx.parse_buffer(wire) or [] for s in decode(m, af.n)]))
        sim.step(sim.trim.controls)
    t_end = sim.t_s
    steps += [(t_end + 0.01 * k, []) for k in range(1, 101)]
    return af, steps


def _fingerprint(af, steps, params, change_at=None):
    est = Estimator(af, params, rate_hz=100.0)
    out = []
    for i, (t, samples) in enumerate(steps):
        if change_at is not None and i == change_at[0]:
            params.set(*change_at[1:])
        for s in samples:
            est.push(s)
        e = est.step(t)
        out.append(np.concatenate([e.euler_rad.ravel(), e.position_ned_m, e.velocity_ned_m_s, e.attitude_std_rad,
                                   e.position_std_m, e.wind_ned_m_s] + [np.asarray(h.fresh, float) for h in
                                   e.health.values()] + [h.test_ratio for h in e.health.values()]))
    return np.array(out)


ESTIMATOR_CHANGES = {"EKF_GATE_SIGMA": 2.0, "SENS_STALE_PER": 80.0} | {
    d.name: 1.0 if d.name.startswith("SENS_") else 4.0 * d.default
    for d in DEFINITIONS if d.name.startswith(("EKF_", "SENS_")) and d.at_start}


@pytest.fixture(scope="module")
def base(feed):
    return _fingerprint(*feed, ParamStore())


@pytest.mark.parametrize("name", sorted(ESTIMATOR_CHANGES))
def test_each_estimator_parameter_changes_the_estimate(feed, base, name):
    """Each of the estimator's parameters, set away from its default, changes the published estimate
    (noise figures x4: the gains; rates at 1 Hz and SENS_STALE_PER 80: staleness in the final silence;
    EKF_GATE_SIGMA 2: the test ratios); the live ones also when set in flight (at 2 s)."""
    af, steps = feed
    p = ParamStore()
    p.set(name, ESTIMATOR_CHANGES[name])
    assert not np.array_equal(_fingerprint(af, steps, p), base), name
    if not BY_NAME[name].at_start:
        changed = _fingerprint(af, steps, ParamStore(), change_at=(200, name, ESTIMATOR_CHANGES[name]))
        assert np.array_equal(changed[:200], base[:200]) and not np.array_equal(changed, base), name


def test_default_noise_figures_are_the_design_basis_sensors():
    """The estimator's defaults equal the design basis's sensor figures (the SITL's [sensors] of both
    airframes), so flights are those of before the figures became parameters."""
    p = ParamStore()
    for name in ("hale10", "demo3"):
        s = load_airframe(name).sensors
        assert p.si("EKF_GYRO_NSE") == s.gyro_noise_rad_s and p.si("EKF_GBIAS_NSE") == s.gyro_bias_walk_rad_s_per_sqrt_s
        assert (p["EKF_ACC_NSE"], p["EKF_MAG_NSE"], p["EKF_ALT_NSE"], p["EKF_EAS_NSE"], p["EKF_POS_NSE"],
                p["EKF_VEL_NSE"]) == (s.accel_noise_m_s2, s.mag_noise_gauss, s.baro_noise_m, s.airspeed_noise_m_s,
                                      s.gps_position_noise_m, s.gps_velocity_noise_m_s)
        assert p.si("EKF_ENC_RES") == s.encoder_resolution_rad
        assert (p["SENS_IMU_RATE"], p["SENS_MAG_RATE"], p["SENS_BARO_RATE"], p["SENS_ARSP_RATE"], p["SENS_GPS_RATE"],
                p["SENS_ENC_RATE"]) == (s.imu_rate_hz, s.mag_rate_hz, s.baro_rate_hz, s.airspeed_rate_hz,
                                        s.gps_rate_hz, s.encoder_rate_hz)
    assert math.erf(p["EKF_GATE_SIGMA"] / math.sqrt(2.0)) == 0.999  # the gate probability of before


# ---------------------------------------------------------------------------------------------- the rest
# Every other live parameter, set away from its default, changes what the code it describes puts out: the
# outer loops (a large and a small heading error, an altitude error), the flight modes on the point mass of
# test_modes (initial mode, commands, a mission, the GCS and position failsafes, loiter, RTL), the flight
# code's readiness. MIS_ITEM_* are applied by the parameter protocol (test above).

def _outer_probe(p):
    """The outer loops of a law without and with the bank held (turn loop) over heading steps."""
    out = []
    for err, held in ((0.3, False), (0.01, False), (0.3, True)):
        ol = (OuterLoops(p, 0.05, HALF_SPAN, bank_held=True, yaw_kp=-10.0, yaw_ki=-0.1, yaw_ff=-0.85) if held
              else OuterLoops(p, 0.05, HALF_SPAN, yaw_feedback="washout", bank_kp=1.0))
        for k in range(60):  # the heading error steps down at k = 30 (the turn's airspeed feed-forward ends)
            theta = ol.pitch_command(20002.0, 20000.0, 33.15, 33.0)
            bank = ol.bank_command((err if k < 30 else 0.0) + 0.0001 * k, 0.0, 33.15, 0.01)
            c = ol.step(0.01, yaw_rate=0.01, bank=0.0, airspeed_m_s=33.15, theta_cmd=theta, bank_cmd=bank,
                        airspeed_cmd=33.15, altitude_error_m=2.0, climb_rate_m_s=0.1)
            out.append(list(vars(c).values()))
    return np.array(out)


def _mode_probe(p):
    sim = PointMass(ParamStore())
    mission = Mission([home_item(), item(1, dialect.MAV_CMD_NAV_WAYPOINT, north=3000.0),
                       item(2, dialect.MAV_CMD_NAV_WAYPOINT, north=3000.0, east=3000.0),
                       item(3, dialect.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    mm = M.ModeManager(p, HALF_SPAN, mission=mission, theta_trim_rad=0.05)
    rows, texts = [], []
    for k in range(330):
        t = float(k)
        sim.position_valid = not 300 <= k < 306
        if 11 <= k < 150:
            mm.gcs_heartbeat(t)
        dem = mm.step(t, sim.estimate(t), t >= 10.0)
        if k == 12:
            texts += [str(mm.change_speed(mm.cruise_airspeed_m_s + 1.0)), str(mm.change_altitude(ALT0 + 100.0))]
        if k == 15:
            texts.append(str(mm.mission_start(0, 0)))
        if k == 260:
            texts.append(str(mm.set_mode(M.RTL)))
        texts += [f"{t:g} {text}" for _, text in mm.pop_events()]
        rows.append([mm.mode, dem.heading_rad or 0.0, dem.altitude_m or 0.0, dem.airspeed_m_s or 0.0])
        sim.advance(1.0, dem)
    return np.array(rows), texts


def _wind_probe(p):
    """AUTO along a 3 km leg north while the wind steps from calm to 5 m/s from the east at 40 s: the
    headings guidance demands (the crab into the wind it uses)."""
    sim = PointMass(ParamStore())
    mission = Mission([home_item(), item(1, dialect.MAV_CMD_NAV_WAYPOINT, north=30000.0)])
    mm = M.ModeManager(p, HALF_SPAN, mission=mission, theta_trim_rad=0.05)
    rows = []
    for k in range(120):
        t = float(k)
        sim.wind = np.array([0.0, -5.0 if k >= 40 else 0.0, 0.0])
        mm.gcs_heartbeat(t)
        dem = mm.step(t, sim.estimate(t), t >= 10.0)
        if k == 12:
            mm.mission_start(0, 0)
        rows.append([mm.mode, dem.heading_rad or 0.0])
        sim.advance(1.0, dem)
    return np.array(rows)


def _rc_probe(p):
    """RC_CHANNELS_OVERRIDE with a distinct value on every channel, each second from 12 to 24 s, in FBWA
    then (from 18 s) MANUAL; the demands until 50 s (the override given up after RC_OVERRIDE_TIME)."""
    sim = PointMass(ParamStore())
    names = ("aileron", "elevator", "rudder", "thrust")
    mm = M.ModeManager(p, HALF_SPAN, theta_trim_rad=0.05, law_names=names,
                       law_limits=([-0.1, -0.1, -0.1, -20.0], [0.1, 0.1, 0.1, 20.0]))
    pwm = [1100 + 50 * k for k in range(18)]
    rows, texts = [], []
    for k in range(50):
        t = float(k)
        dem = mm.step(t, sim.estimate(t), t >= 10.0)
        if k == 11:
            texts.append(str(mm.set_mode(M.FBWA)))
        if k == 18:
            texts.append(str(mm.set_mode(M.MANUAL)))
        if 12 <= k <= 24:
            texts.append(str(mm.rc_override(pwm, t)))
        texts += [f"{t:g} {text}" for _, text in mm.pop_events()]
        rows.append([mm.mode, dem.pitch_rad, dem.bank_rad, dem.airspeed_m_s, *(dem.manual or (0.0,) * 4)])
    return np.nan_to_num(np.array(rows, float)), texts


def _alloc_probe(p):
    """The yaw allocation of demo3 (autopilot.allocation): the law's limits and the rudder/differential-
    thrust split of rudder commands from inside the travel (0.3 of 0.35 rad) to well beyond it."""
    af = load_airframe("demo3")
    names = ["rudder", "thrust"]
    trim = np.zeros(5 * af.n)
    trim[4::5] = 0.5 * (af.engine.thrust_min_n + af.engine.thrust_max_n)
    al = YawAllocator(af, p, names, trim, [-0.3, -1.0], [0.3, 1.0])
    rows = []
    for d in np.concatenate([np.linspace(-2.0, 2.0, 9), np.linspace(-0.3, 0.3, 5)]):  # beyond and inside
        lo, hi = al.law_limits()
        u, t_diff = al.split([d, 0.0])
        rows.append([*lo, *hi, *u, t_diff])
    return np.array(rows)


def _ready_probe(p, feed):
    af, steps = feed
    fc = FlightCode(af, p)
    ready = []
    for t, samples in steps:
        fc.push(samples)
        fc.estimate(t)
        ready.append(fc.ready)
    return np.array(ready)


LIVE_CHANGES = {
    "WASHOUT_TD": 1.0, "BANK_K": 1.0, "BANK_LIM": 1.0, "XI_BANK_LIM": 0.5, "PITCH_LIM": 1.0, "ALT_ERR_FULL": 20.0,
    "HDG_K": 0.05, "HDG_FF": 0.0, "TURN_V_FF": 0.0, "AIRSPD_DEC": 0.0, "TURN_ACC": 0.0, "YAW_RATE_MAX": 0.1, "AIRSPD_MARGIN": 0.2,
    "AIRSPD_CRUISE": 30.0, "LOITER_RAD": 8000.0, "WP_RADIUS": 2000.0, "FS_GCS_TIMEOUT": 20.0,
    "FS_POS_TIMEOUT": 10.0, "FS_GCS_ACTION": 2, "INITIAL_MODE": 12, "LOITER_CCW": 1, "RTL_ALT": 100.0,
    "AIRSPD_DEV_MAX": 0.5, "NAV_ALT_MIN": 20200.0, "NAV_ALT_MAX": 20050.0, "EKF_SETTLE_S": 0.0,
    "ALT_RATE_MAX": 0.0, "TECS_SPDWEIGHT": 1.0, "TECS_THR_HGT": 1.0, "TECS_THR_HDOT": 10.0, "TECS_THR_VLIM": 0.5, "RCMAP_ROLL": 5, "RCMAP_PITCH": 6, "RCMAP_THROTTLE": 7, "RCMAP_YAW": 8, "RC_OVERRIDE_TIME": 20.0,
    "RUDD_DT_K": 2.0, "RUDD_DT_MAX": 0.2, "RUDD_DT_TRAVEL": 0.6, "BANK_REF_TAU": 5.0, "YAW_I_BAND": 0.01,
    "BANK_REF_TAU_OUT": 20.0, "NAV_WIND_TAU": 0.0}
_ALLOC = {"RUDD_DT_K", "RUDD_DT_MAX", "RUDD_DT_TRAVEL"}  # act only when both K and MAX are set
_RC = {"RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW", "RC_OVERRIDE_TIME"}
_OUTER = {"WASHOUT_TD", "BANK_K", "BANK_LIM", "XI_BANK_LIM", "PITCH_LIM", "ALT_ERR_FULL", "HDG_K", "HDG_FF",
          "TURN_V_FF", "AIRSPD_DEC", "YAW_RATE_MAX", "AIRSPD_MARGIN", "TECS_SPDWEIGHT", "TECS_THR_HGT",
          "TECS_THR_HDOT", "TECS_THR_VLIM", "BANK_REF_TAU", "YAW_I_BAND", "BANK_REF_TAU_OUT"}
_NEEDS_THR_HGT = {"TECS_THR_HDOT", "TECS_THR_VLIM"}  # act through TECS_THR_HGT (0 by default)
_NEEDS_REF_TAU = {"BANK_REF_TAU_OUT"}  # acts only with a bank-reference lag (BANK_REF_TAU, 0 by default)


def test_every_live_parameter_has_a_behaviour_probe():
    """A new live parameter needs a probe here (or in ESTIMATOR_CHANGES), or a read-at-start mark."""
    live = {d.name for d in DEFINITIONS if not (d.at_start or d.readonly)}
    assert live - set(ESTIMATOR_CHANGES) - {"MIS_ITEM_TIMEOUT", "MIS_ITEM_RETRIES"} == set(LIVE_CHANGES)


@pytest.mark.parametrize("name", sorted(LIVE_CHANGES))
def test_each_live_parameter_changes_behaviour(feed, name):
    def probe(p):
        if name in _OUTER:
            return _outer_probe(p), []
        if name == "EKF_SETTLE_S":
            return _ready_probe(p, feed), []
        if name in _RC:
            return _rc_probe(p)
        if name in _ALLOC:
            return _alloc_probe(p), []
        if name == "NAV_WIND_TAU":
            return _wind_probe(p), []
        return _mode_probe(p)

    def base():
        p = ParamStore()
        if name in _NEEDS_THR_HGT:
            p.set("TECS_THR_HGT", 1.0)
        if name in _NEEDS_REF_TAU:
            p.set("BANK_REF_TAU", 5.0)
        if name in _ALLOC:
            p.set("RUDD_DT_K", 1.0)
            p.set("RUDD_DT_MAX", 0.5)
        return p

    a, ta = probe(base())
    p = base()
    p.set(name, LIVE_CHANGES[name])
    b, tb = probe(p)
    assert not (np.array_equal(a, b) and ta == tb), f"{name} = {LIVE_CHANGES[name]} changed nothing"
