"""Every parameter is read by the code it describes: live (a change takes effect), read at start (marked,
and read when the flight code starts), or read-only; the estimator's figures change its estimate."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.estimation import Estimator
from autopilot.flight import FlightCode
from autopilot.gcs.server import GroundStationServer
from autopilot.hal import decode
from autopilot.params import BY_NAME, DEFINITIONS, ParamError, ParamStore
from autopilot.vehicle import Vehicle
from sitl.airframe import load_airframe
from sitl.mavlink import dialect
from sitl.process import sensor_messages
from sitl.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1] / "autopilot"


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
