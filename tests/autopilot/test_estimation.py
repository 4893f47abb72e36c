"""Tests of the state estimator (autopilot/estimation/) against the known truth of a synthetic flight.

Truth: a prescribed smooth formation motion, made consistent with the multibody kinematics
(``sitl.models.multibody``): the root flies level through an air mass moving with a constant 5 m/s wind, at
the design airspeed plus a slow +-0.5 m/s variation, zero sideslip and a constant angle of attack
(pitch theta = atan(cos phi tan alpha) keeps the air path level); from ``TURN_START_S`` it rolls, over
``TURN_RAMP_S`` (1 - cos blend), into a coordinated turn at 0.5 deg/s (bank tan phi = V psi_dot / g,
1.7 deg at 33 m/s); every joint oscillates by a few tenths of a degree. Rates, velocities and positions
of every aircraft come from ``body_velocities`` / ``body_positions``; specific forces from a central
difference of the NED velocities, f = C^T (a - g(h)); the root position from Simpson integration.
This truth feeds the real ``sitl.models.sensors.SensorSuite``, whose samples reach the estimator as the typed
messages the link layer produces.

Bounds (after CONVERGED_S), from the noise levels of design-basis Sect. 3:
* roll/pitch 0.5 deg: the accelerometer turn-on bias (0.02 m/s^2 per axis, ~0.12 deg per aircraft,
  ~0.04 deg averaged over N) and the encoder chain (0.014 deg RMS per joint, <= 4 joints) leave
  < 0.2 deg; 0.5 deg leaves room for the unmodelled accelerations of the joint motion.
* heading 2 deg: magnetometer heading noise 0.005 / 0.25 gauss = 1.1 deg per sample, 50 Hz, N aircraft,
  gyro-smoothed, plus tilt coupling through the 60 deg inclination (~1.7 x tilt error).
* altitude 2 m: baro 0.5 m per sample at 50 Hz and GPS 1.5 m at 5 Hz, combined.
* velocity 0.5 m/s: GPS 0.1 m/s per axis at 5 Hz with the accelerometer-driven prediction.
* airspeed 0.5 m/s: pitot 0.1 m/s at 50 Hz on every aircraft.
* wind 1 m/s: wind = v_gps - V_air (heading); 1 deg of heading is 0.58 m/s at 33 m/s.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pytest

from autopilot.estimation import Estimator
from autopilot.interface import frames as fr
from autopilot.interface.airframe import GAUSS_T, load_airframe
from autopilot.interface.atmosphere import G0, R0_EARTH_M
from autopilot.messages import AirspeedSample, BaroSample, EncoderSample, GpsSample, ImuSample
from sitl.models import multibody as mb
from sitl.models.sensors import GeodeticReference, SensorSuite, Truth
from sitl.plant import formation_from_airframe

pytestmark = pytest.mark.slow  # estimator runs over simulated flights

DT_S = 0.01
WIND_NED_M_S = np.array([3.0, -4.0, 0.0])
HEADING0_RAD = math.radians(30.0)
ALPHA_RAD = math.radians(4.0)
TURN_RATE_RAD_S = math.radians(0.5)
TURN_START_S = 60.0
TURN_RAMP_S = 10.0
AIRSPEED_WAVE_M_S = 0.5
AIRSPEED_PERIOD_S = 40.0
SKID_PERIOD_S = 60.0
HOME = GeodeticReference(math.radians(40.0), math.radians(-105.0), 0.0)
CONVERGED_S = 30.0
DEG = math.pi / 180.0


# --------------------------------------------------------------------------- synthetic truth
def _blend(t):
    """Turn blend b(t) in [0, 1] (1 - cos ramp) and its integral B(t) = int b dt from the turn start."""
    s = min(max((t - TURN_START_S) / TURN_RAMP_S, 0.0), 1.0)
    b = 0.5 * (1.0 - math.cos(math.pi * s))
    if t <= TURN_START_S + TURN_RAMP_S:
        B = TURN_RAMP_S * (0.5 * s - math.sin(math.pi * s) / (2.0 * math.pi))
    else:
        B = 0.5 * TURN_RAMP_S + (t - TURN_START_S - TURN_RAMP_S)
    return b, B


class Motion:
    """The prescribed formation motion: root attitude, air velocity and joint angles as functions of t."""

    def __init__(self, af, seed=1, skid_deg=0.0):
        self.af = af
        self.skid = skid_deg * DEG
        self.form = formation_from_airframe(af)
        self.V0 = af.design_point.airspeed_m_s
        self.alt0 = af.design_point.altitude_m
        rng = np.random.default_rng(seed)
        J = af.n - 1
        self.amp = rng.uniform(0.05, 0.3, 2 * J) * DEG
        self.freq = rng.uniform(2 * math.pi / 12.0, 2 * math.pi / 4.0, 2 * J)
        self.phase = rng.uniform(0, 2 * math.pi, 2 * J)
        self.mean = rng.uniform(-0.5, 0.5, 2 * J) * DEG

    def airspeed(self, t):
        return self.V0 + AIRSPEED_WAVE_M_S * math.sin(2 * math.pi * t / AIRSPEED_PERIOD_S)

    def root_dcm(self, t):
        b, B = _blend(t)
        g = G0 * (R0_EARTH_M / (R0_EARTH_M + self.alt0)) ** 2
        phi = math.atan(self.airspeed(t) * TURN_RATE_RAD_S * b / g)
        theta = math.atan(math.cos(phi) * math.tan(ALPHA_RAD))
        psi = HEADING0_RAD + TURN_RATE_RAD_S * B
        return fr.quat_to_dcm(fr.euler_to_quat(phi, theta, psi))

    def sideslip(self, t):
        """Sideslip (rad): 0, or with ``skid_deg`` a slow skid +-skid_deg (period SKID_PERIOD_S)."""
        return self.skid * math.sin(2 * math.pi * t / SKID_PERIOD_S)

    def root_velocity_ned(self, t):
        b = self.sideslip(t)
        v_air_b = self.airspeed(t) * np.array([math.cos(ALPHA_RAD) * math.cos(b), math.sin(b),
                                               math.sin(ALPHA_RAD) * math.cos(b)])
        return self.root_dcm(t) @ v_air_b + WIND_NED_M_S

    def joints(self, t):
        a = self.freq * t + self.phase
        return self.mean + self.amp * np.sin(a), self.amp * self.freq * np.cos(a)

    def state(self, t, p_root):
        """Generalized coordinates and speeds (docs/conventions.md) at t with the root CG at p_root."""
        C = self.root_dcm(t)
        h = 1e-4
        W = C.T @ (self.root_dcm(t + h) - self.root_dcm(t - h)) / (2 * h)
        omega = 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])
        ang, rate = self.joints(t)
        q = np.concatenate([p_root, _quat(C), ang])
        u = np.concatenate([C.T @ self.root_velocity_ned(t), omega, rate])
        return q, u

    def velocities_ned(self, t, p_root):
        q, u = self.state(t, p_root)
        v, w = mb.body_velocities(self.form, q, u)
        C = mb.body_attitudes(self.form, q)
        return np.einsum("kab,kb->ka", C, v), w, C, q


def _quat(C):
    """Quaternion of a DCM (trace branch suffices for these attitudes: |angles| < 90 deg)."""
    w = 0.5 * math.sqrt(1.0 + np.trace(C))
    return np.array([w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w), (C[1, 0] - C[0, 1]) / (4 * w)])


@lru_cache(maxsize=None)
def truth_history(name: str, duration_s: float, skid_deg: float = 0.0) -> tuple:
    """Truth records every DT_S from 0 to duration_s of airframe ``name`` (cached per module)."""
    af = load_airframe(name)
    m = Motion(af, skid_deg=skid_deg)
    p = np.array([0.0, 0.0, HOME.alt_m - m.alt0])
    out = []
    steps = int(round(duration_s / DT_S))
    h = 1e-4
    for i in range(steps + 1):
        t = i * DT_S
        v_ned, w, C, q = m.velocities_ned(t, p)
        a = (m.velocities_ned(t + h, p)[0] - m.velocities_ned(t - h, p)[0]) / (2 * h)
        pos = mb.body_positions(m.form, q)
        alt = HOME.alt_m - pos[:, 2]
        g = G0 * (R0_EARTH_M / (R0_EARTH_M + alt)) ** 2
        f = np.einsum("kba,kb->ka", C, a - g[:, None] * np.array([0.0, 0.0, 1.0]))
        airspeed = np.linalg.norm(v_ned - WIND_NED_M_S, axis=1)
        out.append(Truth(t, pos, v_ned, C, w, f, airspeed, q[7:].copy(), HOME))
        # Simpson step of the root position to the next sample
        v0 = m.root_velocity_ned(t)
        vm = m.root_velocity_ned(t + 0.5 * DT_S)
        v1 = m.root_velocity_ned(t + DT_S)
        p = p + DT_S * (v0 + 4 * vm + v1) / 6.0
    return af, tuple(out)


# --------------------------------------------------------------------------- link stand-in and runs
def messages(samples, n):
    """The typed messages of one SensorSuite call, as the link layer would deliver them (valid rows)."""
    out = []
    g, a, mg = samples.gyro, samples.accel, samples.mag
    for k in range(n):
        gv = tuple(g.value[k]) if g is not None and g.valid[k] else None
        av = tuple(a.value[k]) if a is not None and a.valid[k] else None
        mv = tuple(mg.value[k] / GAUSS_T) if mg is not None and mg.valid[k] else None
        if gv or av or mv:
            out.append(ImuSample(k, samples.t_s, gv, av, mv))
    if samples.baro is not None:
        tk = samples.temperature
        for k in np.flatnonzero(samples.baro.valid):
            temp = float(tk.temperature_k[k]) if tk is not None and tk.valid[k] else float("nan")
            out.append(BaroSample(int(k), samples.t_s, float(samples.baro.pressure_pa[k]), temp))
    if samples.airspeed is not None:
        for k in np.flatnonzero(samples.airspeed.valid):
            out.append(AirspeedSample(int(k), samples.t_s, float(samples.airspeed.diff_pressure_pa[k])))
    if samples.gps is not None:
        s = samples.gps
        for k in np.flatnonzero(s.valid):
            out.append(GpsSample(int(k), samples.t_s, float(s.lat_rad[k]), float(s.lon_rad[k]), float(s.alt_m[k]),
                                 tuple(s.velocity_ned_m_s[k]), int(s.fix_type[k])))
    if samples.encoder is not None:
        e = samples.encoder
        out.append(EncoderSample(samples.t_s, tuple(np.where(e.valid, e.angles_rad, np.nan))))
    return out


@dataclass
class Run:
    """Errors (estimate - truth, root aircraft for the formation quantities) and flags, one row per step."""

    af: object
    t: np.ndarray
    euler_err: np.ndarray      # (T, N, 3) rad, angles wrapped
    pos_err: np.ndarray        # (T, 3) m
    vel_err: np.ndarray        # (T, 3) m/s
    alt_err: np.ndarray        # (T,) m
    airspeed_err: np.ndarray   # (T,) m/s
    wind_err: np.ndarray       # (T,) m/s, horizontal
    bias: np.ndarray           # (T, N, 3) rad/s, estimated
    flags: dict                # name -> (T,) or (T, rows) arrays of Estimate flags and health
    finite: bool               # every output of every step finite
    step_s: np.ndarray         # (T,) wall time of the pushes and the step
    asymmetry: float = 0.0     # largest max|P - P^T| / max|P| of any filter covariance after any step
    yaw_rate_err: np.ndarray | None = None  # (T, 2) rad/s: formation yaw rate, main aircraft's own r, minus truth r


def _finite(e) -> bool:
    arrays = [e.euler_rad, e.rates_body_rad_s, e.gyro_bias_rad_s, e.position_ned_m, e.velocity_ned_m_s,
              e.wind_ned_m_s, e.attitude_std_rad, e.position_std_m, e.velocity_std_m_s, e.wind_std_m_s]
    scalars = [e.lat_rad, e.lon_rad, e.altitude_m, e.heading_rad, e.ground_course_rad, e.ground_speed_m_s,
               e.airspeed_m_s]
    health = [a for h in e.health.values() for a in (h.test_ratio, h.nis)]
    return all(np.all(np.isfinite(a)) for a in arrays + health) and all(map(math.isfinite, scalars))


FLAGS = ("valid", "attitude_valid", "heading_valid", "position_valid", "velocity_valid", "altitude_valid",
         "airspeed_valid", "wind_valid", "dead_reckoning")
HEALTH = (("gps", "fresh"), ("airspeed", "frozen"), ("airspeed", "used"), ("gyro", "fault"), ("accel", "fault"),
          ("mag", "fault"), ("baro", "fault"), ("airspeed", "fault"), ("gps", "fault"), ("encoder", "fault"))


def run(name: str, duration_s: float, faults=(), seed: int = 7, skid_deg: float = 0.0, tamper=None) -> Run:
    """Fly the truth through SensorSuite and the estimator; ``faults``: (t_s, method, sensor, aircraft[, value]);
    ``tamper(msgs)``, if given, may replace the messages of each step before they are pushed."""
    af, history = truth_history(name, TRUTH_S if not skid_deg else duration_s, skid_deg)
    history = history[:int(round(duration_s / DT_S)) + 1]
    n, r = af.n, af.root_index
    suite = SensorSuite.from_airframe(af, seed)
    est = Estimator(af, rate_hz=1.0 / DT_S, origin=(HOME.lat_rad, HOME.lon_rad, HOME.alt_m))
    pending = sorted(faults, key=lambda f: f[0])
    rec = {k: [] for k in ("e", "p", "v", "h", "a", "w", "b", "s", "r")}
    flags = {k: [] for k in FLAGS + ("heading_source", "airspeed_source") + HEALTH}
    finite = True
    asymmetry = 0.0
    for tr in history:
        while pending and pending[0][0] <= tr.t_s + 1e-9:
            _, method, *args = pending.pop(0)
            getattr(suite, method)(*args)
        msgs = messages(suite.sample(tr), n)
        if tamper is not None:
            msgs = tamper(msgs)
        t0 = time.perf_counter()
        for msg in msgs:
            est.push(msg)
        e = est.step(tr.t_s)
        rec["s"].append(time.perf_counter() - t0)
        finite &= _finite(e)
        asymmetry = max(asymmetry, _asymmetry(est))
        for k in FLAGS + ("heading_source", "airspeed_source"):
            flags[k].append(getattr(e, k))
        for k in HEALTH:
            flags[k].append(getattr(e.health[k[0]], k[1]))
        err = e.euler_rad - fr.euler_321(tr.dcm_body_to_ned)
        rec["e"].append((err + np.pi) % (2 * np.pi) - np.pi)
        rec["p"].append(e.position_ned_m - tr.position_ned_m[r])
        rec["v"].append(e.velocity_ned_m_s - tr.velocity_ned_m_s[r])
        rec["h"].append(e.altitude_m - (HOME.alt_m - tr.position_ned_m[r, 2]))
        rec["a"].append(e.airspeed_m_s - tr.airspeed_m_s[r])
        rec["w"].append(np.linalg.norm(e.wind_ned_m_s[:2] - WIND_NED_M_S[:2]))
        rec["b"].append(e.gyro_bias_rad_s)
        r_true = tr.omega_body_rad_s[r, 2]
        rec["r"].append((e.formation_yaw_rate_rad_s - r_true, e.rates_body_rad_s[r, 2] - r_true))
    arr = {k: np.array(v) for k, v in rec.items()}
    return Run(af, np.array([tr.t_s for tr in history]), arr["e"], arr["p"], arr["v"], arr["h"], arr["a"],
               arr["w"], arr["b"], {k: np.array(v) for k, v in flags.items()}, finite, arr["s"], asymmetry, arr["r"])


def _asymmetry(est: Estimator) -> float:
    """Relative antisymmetric part max|P - P^T| / max|P| of the joint, attitude and navigation covariances."""
    out = 0.0
    for P in (est._jP, est._att.P, est._nav.P):
        scale = np.abs(P).max()
        if scale > 0.0:
            out = max(out, float(np.abs(P - np.swapaxes(P, -1, -2)).max() / scale))
    return out


# --------------------------------------------------------------------------- scenarios
NOMINAL_S = 120.0
GPS_OUT_S, GPS_BACK_S = 35.0, 65.0          # both receivers out for 30 s, across the turn entry
CHILD_GYRO_S, CHILD = 75.0, 1               # AC2
CHILD_STEP_RAD_S = np.radians([0.5, -0.5, 0.5])
PITOT_ROOT_S, PITOT_ALL_S = 85.0, 90.0      # main aircraft's pitot frozen, then every pitot
ROOT_GYRO_S = 100.0
ROOT_STEP_RAD_S = np.radians([0.3, 0.3, -0.3])
FAULTED_S = 130.0
TRUTH_S = 130.0
"""Length of the cached truth every run takes its prefix from."""


def _faults(af):
    r, gps = af.root_index, [k - 1 for k in af.formation.gps_aircraft]
    return ([(GPS_OUT_S, "dropout", "gps", k) for k in gps] + [(GPS_BACK_S, "clear", "gps", k) for k in gps]
            + [(CHILD_GYRO_S, "bias_step", "gyro", CHILD, CHILD_STEP_RAD_S),
               (PITOT_ROOT_S, "freeze", "airspeed", r)]
            + [(PITOT_ALL_S, "freeze", "airspeed", k) for k in range(af.n) if k != r]
            + [(ROOT_GYRO_S, "bias_step", "gyro", r, ROOT_STEP_RAD_S)])


@pytest.fixture(scope="module")
def nominal10() -> Run:
    return run("hale10", NOMINAL_S)


@pytest.fixture(scope="module")
def nominal3() -> Run:
    return run("demo3", 90.0)


@pytest.fixture(scope="module")
def faulted() -> Run:
    af = load_airframe("hale10")
    return run("hale10", FAULTED_S, _faults(af))


@pytest.fixture(params=["nominal10", "nominal3"])
def nominal(request) -> Run:
    return request.getfixturevalue(request.param)


def _window(R: Run, t0: float, t1: float = math.inf) -> np.ndarray:
    return (R.t >= t0) & (R.t < t1)


def _first(R: Run, flag: np.ndarray, t0: float) -> float:
    """First time at or after t0 at which ``flag`` (T,) holds; fails if it never does."""
    hits = R.t[_window(R, t0) & flag]
    assert hits.size, f"never flagged after t = {t0} s"
    return float(hits[0])


# --------------------------------------------------------------------------- tests
def test_truth_is_kinematically_consistent():
    """The synthetic truth itself: rates integrate to the attitudes, velocities to the positions, and the
    specific force is gravity plus the turn's w x V (root, steady in the air mass)."""
    af, history = truth_history("hale10", TRUTH_S)
    r = af.root_index
    for i in range(0, len(history) - 1, 997):
        a, b = history[i], history[i + 1]
        W = np.einsum("kba,kbc->kac", a.dcm_body_to_ned, b.dcm_body_to_ned)
        rate = 0.5 * np.stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]], -1) / DT_S
        assert np.abs(rate - 0.5 * (a.omega_body_rad_s + b.omega_body_rad_s)).max() < 1e-5
        dp = (b.position_ned_m - a.position_ned_m) / DT_S
        assert np.abs(dp - 0.5 * (a.velocity_ned_m_s + b.velocity_ned_m_s)).max() < 1e-3
        C = a.dcm_body_to_ned[r]
        v_air_b = C.T @ (a.velocity_ned_m_s[r] - WIND_NED_M_S)
        g = G0 * (R0_EARTH_M / (R0_EARTH_M - a.position_ned_m[r, 2])) ** 2
        f_model = np.cross(a.omega_body_rad_s[r], v_air_b) - C.T @ [0.0, 0.0, g]
        assert np.abs(a.specific_force_body_m_s2[r] - f_model).max() < 0.1  # + dV/dt of the airspeed wave


def test_attitude_accuracy(nominal):
    """Roll/pitch of every aircraft < 0.5 deg and heading < 2 deg after convergence, level and in the turn."""
    m = _window(nominal, CONVERGED_S)
    err = np.abs(nominal.euler_err[m])
    assert err[..., 0].max() < 0.5 * DEG
    assert err[..., 1].max() < 0.5 * DEG
    assert err[..., 2].max() < 2.0 * DEG
    turn = _window(nominal, TURN_START_S, TURN_START_S + 2 * TURN_RAMP_S)
    assert np.abs(nominal.euler_err[turn][..., :2]).max() < 0.5 * DEG


def test_roll_is_not_biased_by_the_turn_entry(nominal):
    """While the turn's lateral acceleration builds up (the roll-in, 1 - cos over TURN_RAMP_S), the mean roll
    error of the main aircraft stays below 0.1 deg. The accelerometers are corrected by the GPS velocity's
    low-passed derivative; uncompensated, its lag tau (GPS_ACCEL_TAU_S, 2 s) reads tau V dr/dt short of the
    centripetal acceleration (0.09 m/s^2 at the ramp's steepest, 0.5 deg of roll) and the roll estimate runs
    low for the whole entry, which the bank hold then flies as extra bank."""
    m = nominal.af.root_index
    entry = _window(nominal, TURN_START_S + 0.25 * TURN_RAMP_S, TURN_START_S + TURN_RAMP_S)
    bias = nominal.euler_err[entry][:, m, 0].mean()
    assert abs(bias) < 0.1 * DEG, f"mean roll error {math.degrees(bias):.3f} deg in the turn entry"


def test_a_biased_main_accelerometer_is_isolated_and_the_tilt_holds():
    """A 3 m/s^2 bias step on the main aircraft's accelerometer (lateral, at 45 s): its own row is faulted,
    no healthy row ever is, and the main aircraft's roll stays within 0.5 deg of the truth. The GPS
    acceleration's fast part is the accelerometers' weighted mean (each at its update weight), so one
    accelerometer cannot set every other row's innovation: taken from the main aircraft's alone, the nine
    healthy rows were faulted within a second and the faulty one after two."""
    af = load_airframe("hale10")
    r = af.root_index
    R = run("hale10", 60.0, [(45.0, "bias_step", "accel", r, np.array([0.0, 3.0, 0.0]))])
    fault = np.asarray(R.flags[("accel", "fault")])
    after = _window(R, 45.0)
    assert fault[after][:, r].any()
    healthy = np.arange(af.n) != r
    assert not fault[after][:, healthy].any(), np.flatnonzero(fault[after][:, healthy].any(axis=0))
    assert np.abs(R.euler_err[after][:, r, 0]).max() < 0.5 * DEG


def test_formation_yaw_rate_averages_the_gyro_noise_of_every_aircraft(nominal):
    """The formation yaws as one body (joints free in pitch and roll), so the mean of every aircraft's rate
    rotated into the main aircraft's axes has about 1/sqrt(N) of one gyro's noise, and no bias of its own
    (bounds 1.25/sqrt(N) of the main aircraft's own error, 0.01 deg/s of mean), level and in the turn."""
    m = _window(nominal, CONVERGED_S)
    err = nominal.yaw_rate_err[m]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert rms[0] < 1.25 / math.sqrt(nominal.af.n) * rms[1]
    assert abs(err[:, 0].mean()) < 0.01 * DEG


def test_attitude_accuracy_in_a_skid():
    """A slowly varying sideslip (+-3 deg, 60 s period: the formation yawing ahead of its flight path, as
    hale10 does when a turn starts): roll/pitch still < 0.5 deg and heading < 2 deg. The flight-path model
    of the inertial acceleration (w x V_air + Vdot/V V_air) leaves out d/dt of the sideslip, 0.3 m/s^2
    here, and erred by 1.8 deg of roll and 2.8 deg of heading; the GPS-velocity derivative does not."""
    R = run("hale10", 100.0, skid_deg=3.0)
    err = np.abs(R.euler_err[_window(R, CONVERGED_S)])
    assert err[..., 0].max() < 0.5 * DEG
    assert err[..., 1].max() < 0.5 * DEG
    assert err[..., 2].max() < 2.0 * DEG


def test_gps_velocity_glitch_in_the_turn():
    """One GPS fix of the root with its velocity 20 m/s off (in the turn): the fix fails its gate, and the
    GPS-velocity derivative that feeds the accelerometer update must not take it either (taken, the
    low-passed derivative jumps by 10 m/s^2, and the attitude was 4.6 deg off and flagged invalid).
    Attitude stays < 0.5 deg and valid."""
    af = load_airframe("hale10")
    r = af.root_index
    done = []

    def glitch(msgs):
        out = []
        for m in msgs:
            if not done and isinstance(m, GpsSample) and m.aircraft == r and m.t_s >= TURN_START_S + 15.0:
                m = dataclasses.replace(m, vel_ned_m_s=tuple(np.add(m.vel_ned_m_s, (20.0, 0.0, 0.0))))
                done.append(m.t_s)
            out.append(m)
        return out

    R = run("hale10", TURN_START_S + 40.0, tamper=glitch)
    assert done
    err = np.abs(R.euler_err[_window(R, CONVERGED_S)])
    assert err[..., :2].max() < 0.5 * DEG, np.degrees(err[..., :2].max())
    assert R.flags["attitude_valid"][_window(R, CONVERGED_S)].all()


def test_navigation_accuracy(nominal):
    """Altitude < 2 m, velocity < 0.5 m/s per axis, airspeed < 0.5 m/s, wind within 1 m/s of the 5 m/s."""
    m = _window(nominal, CONVERGED_S)
    assert np.abs(nominal.alt_err[m]).max() < 2.0
    assert np.abs(nominal.vel_err[m]).max() < 0.5
    assert np.abs(nominal.airspeed_err[m]).max() < 0.5
    assert nominal.wind_err[m].max() < 1.0
    assert np.abs(nominal.pos_err[m]).max() < 3 * 1.5  # GPS 1.5 m per axis, filtered


def test_nominal_flags(nominal):
    """After convergence everything is valid, GPS-aided, from the magnetometers and pitots; no sensor is
    ever flagged faulty (start-up transients included)."""
    m = _window(nominal, CONVERGED_S)
    f = nominal.flags
    for k in FLAGS[:-1]:
        assert f[k][m].all(), k
    assert not f["dead_reckoning"][m].any()
    assert (f["heading_source"][m] == "mag").all() and (f["airspeed_source"][m] == "pitot").all()
    for k in HEALTH[3:]:
        assert not f[k].any(), k


def test_never_nan(nominal10, nominal3, faulted):
    assert nominal10.finite and nominal3.finite and faulted.finite


def test_gps_dropout(faulted):
    """Both receivers out for 30 s: flagged within 1 s, dead reckoning on airspeed, heading and wind keeps
    the position error below 15 m (wind error ~0.2 m/s plus heading ~0.3 deg x 33 m/s, over 30 s), and
    the fixes are taken back without a jump after they return."""
    R, f = faulted, faulted.flags
    out = _window(R, GPS_OUT_S + 1.0, GPS_BACK_S)
    assert f["dead_reckoning"][out].all() and not f[("gps", "fresh")][out].any()
    first = _first(R, f["dead_reckoning"], GPS_OUT_S)
    assert first - GPS_OUT_S <= 1.0
    horizontal = np.linalg.norm(R.pos_err[:, :2], axis=1)
    assert horizontal[out].max() < 15.0
    assert f["position_valid"][out].all() and f["velocity_valid"][out].all()
    assert np.abs(R.vel_err[out]).max() < 0.5 and np.abs(R.alt_err[out]).max() < 2.0
    back = _window(R, GPS_BACK_S + 5.0, CHILD_GYRO_S)
    assert not f["dead_reckoning"][back].any() and horizontal[back].max() < 3.0


def test_frozen_airspeed(faulted):
    """The main aircraft's pitot frozen: detected within 0.5 s and dropped; every pitot frozen: the
    airspeed becomes |v - w| from GPS and the wind estimate, still within 0.5 m/s."""
    R, f, r = faulted, faulted.flags, faulted.af.root_index
    frozen = f[("airspeed", "frozen")][:, r]
    first = _first(R, frozen, PITOT_ROOT_S)
    assert first - PITOT_ROOT_S <= 0.5
    m = _window(R, first, PITOT_ALL_S)
    assert frozen[m].all() and not f[("airspeed", "used")][m, r].any()
    assert not frozen[_window(R, 0.0, PITOT_ROOT_S)].any()
    allm = _window(R, PITOT_ALL_S + 1.0)
    assert f[("airspeed", "frozen")][allm].all()
    assert (f["airspeed_source"][allm] == "gps_wind").all() and f["airspeed_valid"][allm].all()
    assert np.abs(R.airspeed_err[_window(R, PITOT_ROOT_S)]).max() < 0.5


def test_child_gyro_bias_step(faulted):
    """A 0.87 deg/s bias step on AC2's gyro: flagged within 5 s, estimated within 0.1 deg/s (the noise of
    the fast joint bias walk plus the gyro's own walk) after 10 s; the attitudes never leave their bounds."""
    R, g = faulted, faulted.flags[("gyro", "fault")]
    assert not g[_window(R, 0.0, CHILD_GYRO_S)].any()
    first = _first(R, g[:, CHILD], CHILD_GYRO_S)
    assert first - CHILD_GYRO_S <= 5.0
    m = _window(R, CHILD_GYRO_S + 10.0, ROOT_GYRO_S)
    assert np.abs(R.bias[m, CHILD] - CHILD_STEP_RAD_S).max() < 0.1 * DEG
    m = _window(R, CHILD_GYRO_S, ROOT_GYRO_S)
    assert np.abs(R.euler_err[m][..., :2]).max() < 0.5 * DEG and np.abs(R.euler_err[m][..., 2]).max() < 2 * DEG


def test_root_gyro_bias_step(faulted):
    """A 0.52 deg/s bias step on the main aircraft's gyro: seen as a common shift of all children's
    relative biases, moved to the root, flagged within 10 s and estimated within 0.05 deg/s (+ walk)
    after 15 s; attitude errors stay below 1 deg (roll/pitch) and 2 deg (heading) meanwhile."""
    R, r = faulted, faulted.af.root_index
    g = R.flags[("gyro", "fault")][:, r]
    first = _first(R, g, ROOT_GYRO_S)
    assert first - ROOT_GYRO_S <= 10.0
    assert np.abs(R.bias[_window(R, ROOT_GYRO_S + 15.0), r] - ROOT_STEP_RAD_S).max() < 0.07 * DEG
    m = _window(R, ROOT_GYRO_S)
    assert np.abs(R.euler_err[m][..., :2]).max() < 1.0 * DEG and np.abs(R.euler_err[m][..., 2]).max() < 2 * DEG


def test_covariances_stay_symmetric(nominal10, faulted):
    """The covariances stay symmetric over the whole 130 s faulted flight (and the nominal one): without
    re-symmetrisation the antisymmetric part of the joint filters' P - K S K^T grew ~x10 per 10 s, to
    order one after ~2 minutes."""
    assert nominal10.asymmetry < 1e-12 and faulted.asymmetry < 1e-12, (nominal10.asymmetry, faulted.asymmetry)


def test_degenerate_covariances_never_raise():
    """Exactly singular innovation covariances (every filter's covariance made rank one, and a step with
    dt = 0 so that the prediction keeps it) skip the updates instead of raising: the encoders fail their
    gate, outputs stay finite, and the estimator recovers in flight."""
    af, history = truth_history("hale10", TRUTH_S)
    suite = SensorSuite.from_airframe(af, 7)
    est = Estimator(af, rate_hz=1.0 / DT_S, origin=(HOME.lat_rad, HOME.lon_rad, HOME.alt_m))
    steps = int(round(20.0 / DT_S))
    for tr in history[:steps]:
        for msg in messages(suite.sample(tr), af.n):
            est.push(msg)
        e = est.step(tr.t_s)
    assert e.valid
    big = 1e300  # S = big * ones + R rounds to big * ones: rank one, exactly singular
    est._jP[:] = 0.0
    est._jP[:, :3, :3] = big
    est._att.P = np.zeros((6, 6))
    est._att.P[:3, :3] = big
    est._nav.P = np.zeros((9, 9))
    est._nav.P[:6, :6] = big
    t_prev = history[steps - 1].t_s
    for tr in history[steps:steps + 50]:  # the next samples, stepped at the previous time: dt = 0
        for msg in messages(suite.sample(tr), af.n):
            est.push(msg)
        e = est.step(t_prev)
        assert _finite(e)
        if tr is history[steps]:
            assert (e.health["encoder"].test_ratio > 1.0).all()
    for tr in history[steps + 50:steps + 1500]:
        for msg in messages(suite.sample(tr), af.n):
            est.push(msg)
        e = est.step(tr.t_s)
        assert _finite(e)
    assert e.attitude_valid and e.altitude_valid


def test_api_and_invalid_inputs():
    """Before any sample everything is invalid but finite; NaN samples are ignored; unknown types and
    wrong encoder lengths are refused; reset forgets; the origin defaults to the first fix."""
    af = load_airframe("demo3")
    est = Estimator(af)
    e = est.step(0.0)
    assert not (e.valid or e.attitude_valid or e.position_valid or e.airspeed_valid) and _finite(e)
    nan3 = (math.nan,) * 3
    est.push(ImuSample(0, 0.01, nan3, nan3, nan3))
    est.push(BaroSample(1, 0.01, math.nan, math.nan))
    est.push(AirspeedSample(1, 0.01, math.inf))
    est.push(GpsSample(1, 0.01, math.nan, 0.0, 100.0, (0.0, 0.0, 0.0)))
    est.push(EncoderSample(0.01, (math.nan,) * 4))
    e = est.step(0.01)
    assert _finite(e) and not e.attitude_valid and not e.health["gyro"].fresh.any()
    with pytest.raises(TypeError):
        est.push("not a sample")
    with pytest.raises(ValueError):
        est.push(EncoderSample(0.02, (0.0,) * 3))
    with pytest.raises(ValueError):
        est.push(ImuSample(3, 0.02, (0.0,) * 3, None))
    est.push(GpsSample(1, 0.02, 0.7, -1.8, 150.0, (14.0, 0.0, 0.0)))
    e = est.step(0.02)
    assert (e.origin_lat_rad, e.origin_lon_rad, e.origin_alt_m) == (0.7, -1.8, 150.0)
    est.reset()
    e = est.step(0.03)
    assert not e.health["gps"].fresh.any() and e.origin_alt_m == 0.0
