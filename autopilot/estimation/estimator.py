"""The estimator: sample intake, the order of the filters in a step, the validity flags and the published
:class:`autopilot.messages.Estimate` (the filters: :mod:`.joints`, :mod:`.attitude`, :mod:`.navigation`)."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit

from autopilot.interface.airframe import Airframe, formation_mass_geometry
from autopilot.interface.atmosphere import G0, R_AIR, altitude_from_pressure_m, density_kg_m3

from ..messages import (AirspeedSample, BaroSample, EncoderSample, Estimate, GpsSample, ImuSample, Sample)
from ..params import ParamStore
from .attitude import AttitudeFilter
from .joints import JointFilters
from .kinematics import WGS84_A_M, WGS84_E2, _Gaussian, _k_sum
from .monitor import _Monitor, gate_value, health
from .navigation import NavigationFilter
from .tuning import (ALTITUDE_VALID_STD_M, ATTITUDE_VALID_STD_RAD, ENCODER_NOISE_FACTOR, HEADING_VALID_STD_RAD,
                     JOINT_BIAS_WALK_FACTOR, POSITION_VALID_STD_M, RATE_LOWPASS_TAU_S, ROOT_BIAS_WALK_FACTOR,
                     SOURCE_HOLD_S, VELOCITY_VALID_STD_M_S, WIND_VALID_STD_M_S)


@njit(cache=True, error_model="numpy")
def _k_publish(C, A, omega, sub, b, jb, child, root, P, x, Pd, out, std):
    """The estimate's arrays in one buffer, non-finite entries 0: out = [euler_321(C_k) (N,3), omega (N,3),
    gyro biases (N,3) (the root's b, the children's jb), x[0:6] (position m, velocity m/s), wind (x_6,
    x_7, 0) m/s, std, Pd[0:8]]; std = attitude std (rad) sqrt|P_00|, sqrt|P_11|, sqrt|(C_r P C_r^T)_22|.
    Returns the formation yaw rate (rad/s: mean of (A_k omega_k)_z over the aircraft not in ``sub``, else
    the root's omega_z), the root's yaw (rad) and whether C and x are finite."""
    n = C.shape[0]
    finite = True
    for k in range(n):
        for a in range(3):
            for c in range(3):
                finite = finite and math.isfinite(C[k, a, c])
        s20 = C[k, 2, 0]
        if s20 > 1.0:
            s20 = 1.0
        elif s20 < -1.0:
            s20 = -1.0
        out[3 * k] = math.atan2(C[k, 2, 1], C[k, 2, 2])
        out[3 * k + 1] = -math.asin(s20)
        out[3 * k + 2] = math.atan2(C[k, 1, 0], C[k, 0, 0])
    heading = out[3 * root + 2]
    total, used = 0.0, 0
    for k in range(n):
        if not sub[k]:
            total += A[k, 2, 0] * omega[k, 0] + A[k, 2, 1] * omega[k, 1] + A[k, 2, 2] * omega[k, 2]
            used += 1
    yaw_rate = total / used if used else omega[root, 2]
    for k in range(n):
        for i in range(3):
            out[3 * n + 3 * k + i] = omega[k, i]
    for i in range(3):
        out[6 * n + 3 * root + i] = b[i]
    for j in range(child.shape[0]):
        for i in range(3):
            out[6 * n + 3 * child[j] + i] = jb[j, i]
    yaw_var = 0.0
    for i in range(3):
        for j in range(3):
            yaw_var += C[root, 2, i] * P[i, j] * C[root, 2, j]
    std[0], std[1], std[2] = math.sqrt(abs(P[0, 0])), math.sqrt(abs(P[1, 1])), math.sqrt(abs(yaw_var))
    base = 9 * n
    for i in range(9):
        finite = finite and math.isfinite(x[i])
    for i in range(6):
        out[base + i] = x[i]
    out[base + 6], out[base + 7], out[base + 8] = x[6], x[7], 0.0
    for i in range(3):
        out[base + 9 + i] = std[i]
    for i in range(8):
        out[base + 12 + i] = Pd[i]
    for i in range(out.shape[0]):
        if not math.isfinite(out[i]):
            out[i] = 0.0
    return yaw_rate, heading, finite


class Estimator(JointFilters, AttitudeFilter, NavigationFilter):
    """Attitude of every aircraft and navigation of the formation from typed sensor samples.

    ``Estimator(airframe, params, rate_hz)``: ``push(sample)`` any :data:`autopilot.messages.Sample` as it
    arrives, ``step(t_s)`` once per control period (``rate_hz``) -> :class:`Estimate`, ``reset()``.
    ``params``: :class:`autopilot.params.ParamStore` (None: the defaults); the sensors' noise and rates
    (EKF_*_NSE, EKF_ENC_RES, SENS_*_RATE) are read here, at start; EKF_GATE_SIGMA and SENS_STALE_PER at
    every step. ``origin``: NED origin (lat_rad, lon_rad, alt_m); None takes the first GPS fix.
    ``mag_declination_rad``: assumed declination of the earth field (magnetic north east of true north).
    ``frozen_samples``, ``reject_samples``, ``gyro_bias_limit_rad_s``: the monitor's limits
    (:mod:`autopilot.estimation.monitor`). The filters: docs/estimator-notes.md.
    """

    def __init__(self, airframe: Airframe, params: ParamStore | None = None, rate_hz: float = 100.0,
                 origin: tuple[float, float, float] | None = None, mag_declination_rad: float = 0.0,
                 frozen_samples: int = 10, reject_samples: int = 20,
                 gyro_bias_limit_rad_s: float = math.radians(0.2)):
        af = airframe
        self.p = p = params if params is not None else ParamStore()
        self.n = n = af.n
        self.root = r = af.root_index
        self._gps_rows = np.zeros(n, dtype=bool)  # the aircraft with a GPS receiver
        self._gps_rows[[k - 1 for k in af.formation.gps_aircraft]] = True
        self.rate_hz = float(rate_hz)
        self._step_s = 1.0 / self.rate_hz
        self._origin_cfg = None if origin is None else tuple(float(v) for v in origin)
        self._declination = float(mag_declination_rad)
        self._bias_limit = float(gyro_bias_limit_rad_s)

        # Tree: joint j (order of q[7:]) belongs to child aircraft child[j]; parent[j] its parent.
        geo = formation_mass_geometry(af)
        jl, jr = geo["joint_left"], geo["joint_right"]
        self._child = np.array([k for k in range(n) if k != r], dtype=np.int64)
        self._parent = np.where(self._child < r, self._child + 1, self._child - 1)
        self._r_pj = np.array([jl[p] if c < r else jr[p] for c, p in zip(self._child, self._parent)]).reshape(-1, 3)
        self._r_cj = np.array([jr[c] if c < r else jl[c] for c in self._child]).reshape(-1, 3)
        self._chain_order = [k for k in range(r - 1, -1, -1)] + [k for k in range(r + 1, n)]
        self._joints = n - 1
        self._H_gps = np.hstack([np.eye(6), np.zeros((6, 3))])
        self._adjacent = [np.flatnonzero((self._child == k) | (self._parent == k)) for k in range(n)]
        self._order_arr = np.array(self._chain_order, dtype=np.int64)
        self._slot_arr = np.full(n, -1, dtype=np.int64)
        self._slot_arr[self._child] = np.arange(n - 1)

        # Sensor noise (1 sigma per sample at the sensor's rate) and rates: parameters, read at start.
        imu_hz = p["SENS_IMU_RATE"]
        self._dt_imu = 1.0 / imu_hz
        self._sg = p.si("EKF_GYRO_NSE")
        self._sbw_root = ROOT_BIAS_WALK_FACTOR * p.si("EKF_GBIAS_NSE")
        self._sbw_joint = JOINT_BIAS_WALK_FACTOR * p.si("EKF_GBIAS_NSE")
        self._sa = p["EKF_ACC_NSE"]
        self._sm = p["EKF_MAG_NSE"]
        self._sh = p["EKF_ALT_NSE"]
        self._sv = p["EKF_EAS_NSE"]
        self._sgp, self._sgv = p["EKF_POS_NSE"], p["EKF_VEL_NSE"]
        self._gps_period_s = 1.0 / p["SENS_GPS_RATE"]
        self._se = ENCODER_NOISE_FACTOR * p.si("EKF_ENC_RES") / math.sqrt(12.0)
        self._monitor_cfg = (p["SENS_STALE_PER"], p["EKF_GATE_SIGMA"])
        mon = dict(stale_periods=self._monitor_cfg[0], gate_sigma=self._monitor_cfg[1], frozen_samples=frozen_samples,
                   reject_samples=reject_samples, step_s=self._step_s)
        self._mon = {
            "gyro": _Monitor(n, imu_hz, 0, **mon),
            "accel": _Monitor(n, imu_hz, 3, **mon),
            "mag": _Monitor(n, p["SENS_MAG_RATE"], 1, **mon),
            "baro": _Monitor(n, p["SENS_BARO_RATE"], 1, **mon),
            "airspeed": _Monitor(n, p["SENS_ARSP_RATE"], 1, **mon),
            "gps": _Monitor(n, p["SENS_GPS_RATE"], 6, **mon),
            "encoder": _Monitor(n - 1, p["SENS_ENC_RATE"], 3, **mon),
        }
        self._gate_1dof = gate_value(self._monitor_cfg[1], 1)
        self._mon_gyro, self._mon_accel, self._mon_mag = self._mon["gyro"], self._mon["accel"], self._mon["mag"]
        self._handlers: dict[type, Callable] = {ImuSample: self._on_imu, BaroSample: self._on_baro,
                                                AirspeedSample: self._on_airspeed, GpsSample: self._on_gps,
                                                EncoderSample: self._on_encoder}
        self.reset()

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget every sample and estimate (configuration and a given origin are kept)."""
        n, J = self.n, self._joints
        for m in self._mon.values():
            m.reset()
        self._origin = self._origin_cfg
        self._t: float | None = None
        self._t_start: float | None = None
        self._gyro = np.zeros((n, 3))
        self._accel = np.zeros((n, 3))
        self._mag = np.zeros((n, 3))
        self._pressure = np.full(n, np.nan)
        self._temperature = np.full(n, np.nan)
        self._diff = np.zeros(n)
        self._gps_p = np.zeros((n, 3))
        self._gps_v = np.zeros((n, 3))
        self._gps_fix_t = np.full(n, -np.inf)  # time of the last fix (s)
        self._gps_t = np.full(n, -np.inf)  # time of the last fix that passed its gate (s)
        self._gps_v_ok = np.zeros((n, 3))  # its velocity (m/s, NED)
        self._gps_a = np.zeros((n, 3))  # low-passed derivative of the gated GPS velocities (m/s^2, NED)
        self._gps_a_n = np.zeros(n, dtype=int)  # fixes in that derivative since its last restart
        # the accelerometers' inertial acceleration C f + g (NED, m/s^2) through the same filter as each
        # receiver's derivative: its integral since that receiver's last gated fix, and the filtered value
        self._acc_int = np.zeros((n, 3))
        self._acc_int_s = np.zeros(n)
        self._acc_lp = np.zeros((n, 3))
        self._enc = np.zeros(2 * J)
        # joint filters
        self._jq = np.tile([1.0, 0.0, 0.0, 0.0], (J, 1))
        self._jb = np.zeros((J, 3))
        self._jP = np.zeros((J, 6, 6))
        self._jready = np.zeros(J, dtype=bool)
        self._jw = (np.zeros((J, 3, 3)), np.zeros((J, 3)), np.zeros((J, 3, 3)), np.zeros((J, 3, 3)), np.zeros(J))
        self._blame_t = np.full(n, -np.inf)
        self._r_ref: np.ndarray | None = None
        # root attitude filter
        self._att = _Gaussian(6)
        self._set_q(np.array([1.0, 0.0, 0.0, 0.0]))
        self._b = np.zeros(3)
        self._att_ready = False
        self._att_t0 = -np.inf
        self._heading_known = False
        self._w_lp = np.zeros((n, 3))
        self._acc_power = np.zeros(n)
        self._v_lp: float | None = None
        self._v_t = -np.inf
        self._vdot = 0.0
        self._mag_t = -np.inf
        self._course_t = -np.inf
        # navigation filter
        self._nav = _Gaussian(9)
        self._nav_ready = False
        self._sideslip_t = -np.inf
        self._C = np.tile(np.eye(3), (n, 1, 1))
        self._A = np.tile(np.eye(3), (n, 1, 1))
        self._eye_n = np.tile(np.eye(3), (n, 1, 1))  # the published attitude before the filter has one
        self._zero9 = np.zeros(9)  # ... and the navigation state and std before navigation
        self._pd_unknown = np.full(9, 1e6)

    def push(self, sample: Sample) -> None:
        """Accept one typed sample (messages module); non-finite values count as missing."""
        handler = self._handlers.get(type(sample))
        if handler is None:
            raise TypeError(f"not an estimator sample: {type(sample).__name__}")
        handler(sample)

    def _configure_monitors(self) -> None:
        """Apply SENS_STALE_PER and EKF_GATE_SIGMA to every monitor (when they changed)."""
        cfg = (self.p["SENS_STALE_PER"], self.p["EKF_GATE_SIGMA"])
        if cfg != self._monitor_cfg:
            self._monitor_cfg = cfg
            for m in self._mon.values():
                m.configure(*cfg)
            self._gate_1dof = gate_value(cfg[1], 1)

    def step(self, t_s: float) -> Estimate:
        """Advance every filter to ``t_s`` (s), fuse the samples pushed since the last step, publish."""
        self._configure_monitors()
        t = float(t_s)
        dt = self._step_s if self._t is None else min(max(t - self._t, 0.0), 10.0 * self._step_s)
        self._t = t
        if self._t_start is None:
            self._t_start = t
        for m in self._mon.values():
            m.used[:] = False
        omega, sub = self._rates(t)
        self._w_lp += min(dt / RATE_LOWPASS_TAU_S, 1.0) * (omega - self._w_lp)
        self._joint_step(t, dt, omega, sub)
        self._A, self._ok = self._chain()
        self._recenter_biases(t, dt)
        if self._att_ready:
            self._attitude_step(t, dt, omega, sub)
        else:
            self._attitude_init(t)
        self._C = self._dcm_root() @ self._A
        self._nav_step(t, dt, self._w_lp)
        self._check_finite()
        for m in self._mon.values():
            m.new[:] = False
        return self._publish(t, omega, sub)

    # ------------------------------------------------------------------ sample intake
    def _row(self, k) -> int:
        k = int(k)
        if not 0 <= k < self.n:
            raise ValueError(f"aircraft index {k} outside 0..{self.n - 1}")
        return k

    def _on_imu(self, s: ImuSample) -> None:
        k = self._row(s.aircraft)
        isfinite = math.isfinite
        for value, store, mon, sigma in ((s.gyro_rad_s, self._gyro, self._mon_gyro, self._sg),
                                         (s.accel_m_s2, self._accel, self._mon_accel, self._sa),
                                         (s.mag_gauss, self._mag, self._mon_mag, self._sm)):
            if value is not None and len(value) == 3:
                v = (float(value[0]), float(value[1]), float(value[2]))
                if isfinite(v[0]) and isfinite(v[1]) and isfinite(v[2]):
                    store[k] = v
                    mon.observe(k, s.t_s, v, sigma)

    def _density(self, k: int) -> float:
        """Air density (kg/m^3) at aircraft k: p / (R T) from its own sensors, else the standard value."""
        p, T = self._pressure[k], self._temperature[k]
        if p > 0.0 and T > 0.0:
            return p / (R_AIR * T)
        return float(density_kg_m3(self._altitude_guess()))

    def _altitude_guess(self) -> float:
        if self._nav_ready:
            return self._origin[2] - self._nav.x[2]
        p = self._pressure[np.isfinite(self._pressure)]
        return float(altitude_from_pressure_m(float(p.mean()))) if p.size else 0.0

    def _on_baro(self, s: BaroSample) -> None:
        k = self._row(s.aircraft)
        p = float(s.pressure_pa)
        if math.isfinite(s.temperature_k) and s.temperature_k > 0.0:
            self._temperature[k] = float(s.temperature_k)
        if math.isfinite(p) and p > 0.0:
            self._pressure[k] = p
            sigma_pa = self._density(k) * G0 * self._sh
            self._mon["baro"].observe(k, s.t_s, (p,), sigma_pa)

    def _on_airspeed(self, s: AirspeedSample) -> None:
        k = self._row(s.aircraft)
        q = float(s.diff_pressure_pa)
        if math.isfinite(q):
            self._diff[k] = q
            rho = self._density(k)
            sigma_pa = rho * math.sqrt(2.0 * abs(q) / rho) * self._sv
            self._mon["airspeed"].observe(k, s.t_s, (q,), sigma_pa)

    def _on_gps(self, s: GpsSample) -> None:
        k = self._row(s.aircraft)
        v = np.asarray(s.vel_ned_m_s, dtype=float)
        fix = (s.lat_rad, s.lon_rad, s.alt_m)
        if s.fix_type < 3 or not (all(map(math.isfinite, fix)) and v.shape == (3,) and np.all(np.isfinite(v))):
            return
        if self._origin is None:
            self._origin = tuple(float(x) for x in fix)
        p = self._ned(*fix)
        self._gps_p[k], self._gps_v[k], self._gps_fix_t[k] = p, v, s.t_s
        self._mon["gps"].observe(k, s.t_s, tuple(p), self._sgp)

    def _on_encoder(self, s: EncoderSample) -> None:
        a = np.asarray(s.angles_rad, dtype=float)
        if a.shape != (2 * self._joints,):
            raise ValueError(f"encoder sample needs {2 * self._joints} angles, got {a.shape}")
        m = self._mon["encoder"]
        ok = np.isfinite(a).reshape(-1, 2).all(axis=1)
        self._enc = np.where(np.repeat(ok, 2), a, self._enc)
        m.last_t[ok] = s.t_s
        m.new[ok] = True
        m._fresh_t = None

    def _meters_per_rad(self) -> tuple[float, float]:
        lat0, _, alt0 = self._origin
        w = math.sqrt(1.0 - WGS84_E2 * math.sin(lat0) ** 2)
        return WGS84_A_M * (1.0 - WGS84_E2) / w ** 3 + alt0, (WGS84_A_M / w + alt0) * math.cos(lat0)

    def _ned(self, lat_rad, lon_rad, alt_m) -> np.ndarray:
        """Flat-earth NED position (m) of a geodetic point relative to the origin."""
        north, east = self._meters_per_rad()
        lat0, lon0, alt0 = self._origin
        return np.array([(lat_rad - lat0) * north, (lon_rad - lon0) * east, alt0 - alt_m])

    # ------------------------------------------------------------------ health and output
    def _check_finite(self) -> None:
        """Re-initialise any filter whose state or covariance is no longer finite (a sum is non-finite
        exactly when an element is, short of overflow)."""
        if not math.isfinite(_k_sum(self._jq) + _k_sum(self._jb) + _k_sum(self._jP)):
            self._jq = np.tile([1.0, 0.0, 0.0, 0.0], (self._joints, 1))
            self._jb[:] = 0.0
            self._jP[:] = 0.0
            self._jready[:] = False
            self._att_ready = False
        if not math.isfinite(_k_sum(self._q) + _k_sum(self._b) + _k_sum(self._att.P)):
            self._set_q(np.array([1.0, 0.0, 0.0, 0.0]))
            self._b = np.zeros(3)
            self._att.x, self._att.P = np.zeros(6), np.eye(6)
            self._att_ready = False
        if not math.isfinite(_k_sum(self._nav.x) + _k_sum(self._nav.P)):
            self._nav.x, self._nav.P = np.zeros(9), np.eye(9)
            self._nav_ready = False

    def _publish(self, t: float, omega: np.ndarray, sub: np.ndarray) -> Estimate:
        """The estimate at ``t`` (s); the arrays from _k_publish. The formation yaw rate is the mean over the
        aircraft with a usable gyro of (A_k omega_k)_z: the joints are free in pitch and roll only, so the
        formation yaws as one body and the mean has 1/sqrt(N) of one gyro's noise."""
        C = self._C if self._att_ready else self._eye_n
        nav_ok = self._nav_ready
        x = self._nav.x if nav_ok else self._zero9
        pd = np.sqrt(np.abs(np.diag(self._nav.P))) if nav_ok else self._pd_unknown
        out, std = np.empty(9 * self.n + 20), np.empty(3)
        yaw_rate, heading, finite_cx = _k_publish(C, self._A, omega, sub, self._b, self._jb, self._child, self.root,
                                                  self._att.P, x, pd, out, std)
        out.flags.writeable = False
        x, Pd, std = x.tolist(), pd.tolist(), std.tolist()  # Python floats for the scalar logic below
        att_valid = self._att_ready and max(std[0], std[1]) < ATTITUDE_VALID_STD_RAD
        heading_valid = att_valid and self._heading_known and std[2] < HEADING_VALID_STD_RAD
        t_mag, t_course = t - self._mag_t, t - self._course_t
        heading_source = "mag" if t_mag < SOURCE_HOLD_S else "gps_course" if t_course < SOURCE_HOLD_S else "gyro"

        gps_ok = self._gps_usable(t).any()
        air_ok = self._mon["airspeed"].usable(t).any()
        baro_ok = self._mon["baro"].usable(t).any()
        origin = self._origin if self._origin is not None else (0.0, 0.0, 0.0)
        if nav_ok:
            airspeed = math.sqrt((x[3] - x[6]) ** 2 + (x[4] - x[7]) ** 2 + x[5] ** 2)
            altitude = origin[2] - x[2]
        else:
            V = self._pitot_airspeeds()
            fresh = self._mon["airspeed"].fresh(t) & np.isfinite(V)
            airspeed = float(V[fresh].mean()) if fresh.any() else 0.0
            p = self._pressure[self._mon["baro"].fresh(t) & np.isfinite(self._pressure)]
            altitude = float(altitude_from_pressure_m(float(p.mean()))) if p.size else 0.0
        wind_valid = nav_ok and max(Pd[6], Pd[7]) < WIND_VALID_STD_M_S
        airspeed_source = "pitot" if air_ok else "gps_wind" if (nav_ok and gps_ok and wind_valid) else "none"
        position_valid = nav_ok and max(Pd[0], Pd[1]) < POSITION_VALID_STD_M
        velocity_valid = nav_ok and max(Pd[3:6]) < VELOCITY_VALID_STD_M_S
        altitude_valid = (nav_ok and (baro_ok or gps_ok) and math.hypot(Pd[2], Pd[8]) < ALTITUDE_VALID_STD_M) or \
            (not nav_ok and baro_ok)
        lat, lon = origin[0], origin[1]
        if self._origin is not None:
            north, east = self._meters_per_rad()
            lat, lon = origin[0] + x[0] / north, origin[1] + x[1] / east
        values = [heading, airspeed, altitude, lat, lon]
        finite = all(map(math.isfinite, values)) and finite_cx
        clean = [v if math.isfinite(v) else 0.0 for v in values]
        n3, b = 3 * self.n, 9 * self.n
        return Estimate(
            t_s=t,
            euler_rad=out[:n3].reshape(-1, 3),
            rates_body_rad_s=out[n3:2 * n3].reshape(-1, 3),
            formation_yaw_rate_rad_s=yaw_rate if math.isfinite(yaw_rate) else 0.0,
            gyro_bias_rad_s=out[2 * n3:b].reshape(-1, 3),
            position_ned_m=out[b:b + 3],
            velocity_ned_m_s=out[b + 3:b + 6],
            lat_rad=clean[3],
            lon_rad=clean[4],
            altitude_m=clean[2],
            heading_rad=clean[0],
            ground_course_rad=math.atan2(x[4], x[3]) if finite else 0.0,
            ground_speed_m_s=math.hypot(x[3], x[4]) if finite else 0.0,
            airspeed_m_s=clean[1],
            wind_ned_m_s=out[b + 6:b + 9],
            origin_lat_rad=origin[0],
            origin_lon_rad=origin[1],
            origin_alt_m=origin[2],
            attitude_std_rad=out[b + 9:b + 12],
            position_std_m=out[b + 12:b + 15],
            velocity_std_m_s=out[b + 15:b + 18],
            wind_std_m_s=out[b + 18:b + 20],
            attitude_valid=bool(att_valid and finite),
            heading_valid=bool(heading_valid and finite),
            velocity_valid=bool(velocity_valid and finite),
            position_valid=bool(position_valid and finite),
            altitude_valid=bool(altitude_valid and finite),
            airspeed_valid=bool(finite and airspeed_source != "none"),
            wind_valid=bool(wind_valid and finite),
            dead_reckoning=bool(nav_ok and not gps_ok),
            heading_source=heading_source,
            airspeed_source=airspeed_source,
            valid=bool(finite and att_valid and velocity_valid and position_valid and altitude_valid),
            health=health(self._mon, t),
        )
