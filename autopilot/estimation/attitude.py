"""Root attitude filter: a multiplicative error-state EKF of the main aircraft's attitude and gyro
bias, propagated by its gyro; every aircraft's accelerometer (corrected for the inertial acceleration) and
magnetometer fused through the joint chain; without magnetometers the heading from the GPS course of the air
velocity (docs/estimator-notes.md, "Root attitude filter")."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.interface.atmosphere import gravity_m_s2
from autopilot.interface.frames import dcm_to_quat, euler_321, euler_to_dcm, quat_to_dcm

from .kinematics import _E3, _k_ekf_update, _k_inv, _k_qmul, _k_rot_predict, _wrap
from .tuning import (ACCEL_MODEL_STD_M_S2, ACCEL_POWER_TAU_S, FAULT_HOLD_S, GYRO_BIAS_INIT_STD_RAD_S,
                     MAG_INIT_WAIT_S, MIN_AIRSPEED_M_S, SIDESLIP_PERIOD_S, SIDESLIP_STD_RAD, SOURCE_HOLD_S,
                     SUBSTITUTE_RATE_STD_RAD_S)


@njit(cache=True, error_model="numpy")
def _k_accel_innovation(C, g, v_air, w, vdot, vmin, a_ned, use_a_ned, A, f, P, rows, a, r0, acc_power, y, r_k,
                        nis, H):
    """Accelerometer innovations y_k = A_k f_k - a_b + g_b, adaptive noise r_k (acc_power updated on
    rows), the common H and the NIS of every aircraft (inf: singular S). a_b: with ``use_a_ned`` the
    measured inertial acceleration C^T a_ned, H = [-[(g_b - a_b) x], 0]; else the flight-path model
    w x V_air + (Vdot / V) V_air, H = [-[g_b x], [V_air x]]."""
    gb = np.empty(3)
    for i in range(3):
        gb[i] = C[2, i] * g
    ab = np.empty(3)
    H[:, :] = 0.0
    if use_a_ned:
        for i in range(3):
            ab[i] = C[0, i] * a_ned[0] + C[1, i] * a_ned[1] + C[2, i] * a_ned[2]
        s0, s1, s2 = gb[0] - ab[0], gb[1] - ab[1], gb[2] - ab[2]
        H[0, 1], H[0, 2], H[1, 2] = s2, -s1, s0
        H[1, 0], H[2, 0], H[2, 1] = -s2, s1, -s0
    else:
        V = max(math.sqrt(v_air[0] ** 2 + v_air[1] ** 2 + v_air[2] ** 2), vmin)
        c = vdot / V
        ab[0] = (w[1] * v_air[2] - w[2] * v_air[1]) + c * v_air[0]
        ab[1] = (w[2] * v_air[0] - w[0] * v_air[2]) + c * v_air[1]
        ab[2] = (w[0] * v_air[1] - w[1] * v_air[0]) + c * v_air[2]
        H[0, 1], H[0, 2], H[1, 2] = gb[2], -gb[1], gb[0]
        H[1, 0], H[2, 0], H[2, 1] = -gb[2], gb[1], -gb[0]
        H[0, 4], H[0, 5], H[1, 5] = -v_air[2], v_air[1], -v_air[0]
        H[1, 3], H[2, 3], H[2, 4] = v_air[2], -v_air[1], v_air[0]
    HPH = (H @ P) @ H.T
    S, Si = np.empty((3, 3)), np.empty((3, 3))
    for k in range(A.shape[0]):
        for i in range(3):
            y[k, i] = (A[k, i, 0] * f[k, 0] + A[k, i, 1] * f[k, 1] + A[k, i, 2] * f[k, 2]) - ab[i] + gb[i]
        if rows[k]:
            acc_power[k] += a * ((y[k, 0] * y[k, 0] + y[k, 1] * y[k, 1] + y[k, 2] * y[k, 2]) / 3.0 - acc_power[k])
        r_k[k] = max(r0, acc_power[k])
        for i in range(3):
            for j in range(3):
                S[i, j] = HPH[i, j] + (r_k[k] if i == j else 0.0)
        if _k_inv(S, Si):
            v = 0.0
            for i in range(3):
                for j in range(3):
                    v += y[k, i] * Si[i, j] * y[k, j]
            nis[k] = v
        else:
            nis[k] = np.inf


@njit(cache=True, error_model="numpy")
def _k_mag_innovation(C, A, m, P3, declination, sm2, rows, z, Hk, r_k, nis):
    """Magnetometer headings z_k = wrap(atan2(m_nE, m_nN) - declination), m_n = C A_k m_k, their
    H rows (yaw and roll coupling), noise r_k and NIS; rows cleared where the field is near vertical."""
    mn = np.empty(3)
    av = np.empty(3)
    for k in range(A.shape[0]):
        for i in range(3):
            s = 0.0
            for b in range(3):
                s += C[i, b] * (A[k, b, 0] * m[k, 0] + A[k, b, 1] * m[k, 1] + A[k, b, 2] * m[k, 2])
            mn[i] = s
        h2 = mn[0] ** 2 + mn[1] ** 2
        norm = math.sqrt(mn[0] ** 2 + mn[1] ** 2 + mn[2] ** 2)
        if not h2 > (0.1 * norm) ** 2:
            rows[k] = False
        zk = math.atan2(mn[1], mn[0]) - declination
        z[k] = (zk + math.pi) % (2.0 * math.pi) - math.pi
        av[0], av[1], av[2] = -mn[1] / h2, mn[0] / h2, 0.0 / h2
        # (a^T [m_n x]) C
        t0 = av[1] * mn[2] - av[2] * mn[1]
        t1 = av[2] * mn[0] - av[0] * mn[2]
        t2 = av[0] * mn[1] - av[1] * mn[0]
        for b in range(3):
            Hk[k, b] = t0 * C[0, b] + t1 * C[1, b] + t2 * C[2, b]
        r_k[k] = sm2 / h2
        v = 0.0
        for i in range(3):
            for j in range(3):
                v += Hk[k, i] * P3[i, j] * Hk[k, j]
        nis[k] = z[k] ** 2 / (v + r_k[k])


@njit(cache=True, error_model="numpy")
def _k_rotate_root(q, v):
    """(q (x) exp(v)) normalised and its DCM, as new arrays (v: rotation vector, rad; exp(v) = (cos a/2,
    sin(a/2) v / a), a = |v|; the DCM by frames.quat_to_dcm)."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    s = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    e = np.array([math.cos(0.5 * a), s * v[0], s * v[1], s * v[2]])
    p = np.empty(4)
    _k_qmul(q, e, p)
    n = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2] + p[3] * p[3])
    for i in range(4):
        p[i] = p[i] / n
    C = quat_to_dcm(p)
    return p, C


@njit(cache=True, error_model="numpy")
def _k_child_bias_shift(jb, A, child, db):
    """jb_j += A_c^T db for every joint j (child c): the children's biases follow a root bias change."""
    for j in range(child.shape[0]):
        c = child[j]
        for a in range(3):
            jb[j, a] += A[c, 0, a] * db[0] + A[c, 1, a] * db[1] + A[c, 2, a] * db[2]


@njit(cache=True, error_model="numpy")
def _k_gyro_beyond(b, P, jb, jP, child, root, limit, out):
    """out_k = |b_k| - 2 sqrt|var_k| > limit (rad/s): var_r = tr P_bb, a child's tr jP_bb + var_r."""
    var_r = P[3, 3] + P[4, 4] + P[5, 5]
    out[root] = math.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2) - 2.0 * math.sqrt(abs(var_r)) > limit
    for j in range(child.shape[0]):
        var = (jP[j, 3, 3] + jP[j, 4, 4] + jP[j, 5, 5]) + var_r
        norm = math.sqrt(jb[j, 0] ** 2 + jb[j, 1] ** 2 + jb[j, 2] ** 2)
        out[child[j]] = norm - 2.0 * math.sqrt(abs(var)) > limit


@njit(cache=True, error_model="numpy")
def _k_rates(gyro, b, jb, child, root, ok, A, omega):
    """omega_k = gyro_k - bias_k (rad/s; the root's bias b, the children's jb); a row not ``ok`` takes the
    nearest ok row's (the lower on a tie), rotated: A_k^T A_j omega_j; all zero without any ok row."""
    n = gyro.shape[0]
    for i in range(3):
        omega[root, i] = gyro[root, i] - b[i]
    for j in range(child.shape[0]):
        for i in range(3):
            omega[child[j], i] = gyro[child[j], i] - jb[j, i]
    if not ok.any():
        omega[:, :] = 0.0
        return
    for k in range(n):
        if ok[k]:
            continue
        best, jn = n + 1, -1
        for j in range(n):
            if ok[j] and abs(j - k) < best:
                best, jn = abs(j - k), j
        M = A[k].T @ A[jn]
        omega[k, :] = M @ omega[jn]


@njit(cache=True, error_model="numpy")
def _k_weighted_mean(y, r, rows, z):
    """z = sum_k y_k / r_k / sum_k 1 / r_k over ``rows`` (out); returns sum_k 1 / r_k."""
    w_sum = 0.0
    z[:] = 0.0
    for k in range(y.shape[0]):
        if rows[k]:
            w = 1.0 / r[k]
            w_sum += w
            for i in range(3):
                z[i] += w * y[k, i]
    for i in range(3):
        z[i] /= w_sum
    return w_sum


class AttitudeFilter:
    """The root attitude filter's steps of :class:`autopilot.estimation.Estimator` (its state is the
    estimator's: ``_q``, ``_b``, ``_att``, set up by its ``reset``)."""

    def _rates(self, t: float):
        """Bias-corrected body rates (N,3); rows without a usable gyro take a neighbour's, rotated."""
        m = self._mon["gyro"]
        ok = m.live(t)
        m.used[:] = ok
        omega = np.empty((self.n, 3))
        _k_rates(self._gyro, self._b, self._jb, self._child, self.root, ok, self._A, omega)
        return omega, ~ok

    def _set_q(self, q) -> None:
        """Set the root quaternion (normalised) and its DCM."""
        self._q = q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        self._Cr = quat_to_dcm(self._q)

    def _dcm_root(self) -> np.ndarray:
        return self._Cr

    def _gravity(self) -> float:
        return gravity_m_s2(self._altitude_guess())

    def _attitude_init(self, t: float) -> None:
        """Tilt from the root accelerometer, heading from the mean tilt-compensated field of all aircraft."""
        ok = self._ok
        acc = self._mon["accel"]
        if not acc.live(t)[self.root]:
            return
        f = self._accel[self.root]
        phi, theta = math.atan2(-f[1], -f[2]), math.atan2(f[0], math.hypot(f[1], f[2]))
        mag = self._mon["mag"]
        mrows = mag.live(t) & ok
        if not mrows.any() and t - self._t_start < MAG_INIT_WAIT_S:
            return
        C0 = euler_to_dcm(phi, theta, 0.0)
        psi = 0.0
        if mrows.any():
            m_l = np.einsum("ab,kbc,kc->ka", C0, self._A[mrows], self._mag[mrows])
            psi = float(_wrap(self._declination - np.arctan2(m_l[:, 1], m_l[:, 0]).mean()))
        self._set_q(dcm_to_quat(euler_to_dcm(phi, theta, psi)))
        self._restart_gps_acceleration()
        self._att.x = np.zeros(6)
        yaw_std = math.radians(5.0) if mrows.any() else math.pi
        self._att.P = np.diag([math.radians(2.0) ** 2] * 2 + [yaw_std ** 2] + [GYRO_BIAS_INIT_STD_RAD_S ** 2] * 3)
        self._heading_known = bool(mrows.any())
        self._att_ready = True
        self._att_t0 = t

    def _attitude_step(self, t: float, dt: float, omega: np.ndarray, sub: np.ndarray) -> None:
        att, r = self._att, self.root
        w = omega[r]
        self._q, self._Cr = _k_rotate_root(self._q, w * dt)
        q_att = self._sg ** 2 * self._dt_imu * dt + (SUBSTITUTE_RATE_STD_RAD_S * dt) ** 2 * float(sub[r])
        # EKF predict P = F P F^T + Q, F = [[I - [w dt x], -I dt], [0, I]], Q = diag(q_att, walk); the error
        # state x is zero between updates (reset by every injection), so F x = 0 stays.
        _k_rot_predict(att.P, w, dt, q_att, self._sbw_root ** 2 * dt)
        ok = self._ok
        if t - self._v_t > SOURCE_HOLD_S:
            self._vdot = 0.0
        self._accel_update(t, ok)
        mag = self._mon["mag"]
        if (mag.usable(t) & ok).any():
            self._mag_update(t, ok)
        else:
            self._course_update(t)
        # A gyro is faulty when its bias is beyond the limit with confidence (2 sigma of the error norm;
        # a child's absolute bias carries the root's uncertainty too).
        beyond = np.empty(self.n, dtype=np.bool_)
        _k_gyro_beyond(self._b, att.P, self._jb, self._jP, self._child, r, self._bias_limit, beyond)
        self._mon["gyro"].fault = beyond | (t - self._blame_t < FAULT_HOLD_S)

    def _inject(self) -> None:
        """Move the error state into the nominal quaternion and bias; reset it to zero. The children's
        biases are estimated relative to the root's (joint filters), so they move with it: b_c += A_c^T db."""
        dx = self._att.x
        self._q, self._Cr = _k_rotate_root(self._q, dx[:3])
        self._b = self._b + dx[3:]
        _k_child_bias_shift(self._jb, self._A, self._child, dx[3:])
        self._att.x = np.zeros(6)

    def _accel_update(self, t: float, ok: np.ndarray) -> None:
        acc = self._mon["accel"]
        rows = acc.candidates(t) & ok
        if not rows.any():
            return
        C = self._dcm_root()
        v_air = self._air_velocity_body(C)
        # g_b = C^T [0, 0, g], a_b = w_lp x V_air + (Vdot / V) V_air, y_k = A_k f_k - a_b + g_b,
        # H = [-[g_b x], [V_air x]], S_k = H P H^T + r_k I (_k_accel_innovation). Adaptive noise: an
        # aircraft whose innovation power exceeds the model (joint motion far out on the wing) is weighted
        # down, R_k = max(R0, <|y_k|^2> / 3), <.> over ACCEL_POWER_TAU_S.
        r0 = self._sa ** 2 + ACCEL_MODEL_STD_M_S2 ** 2
        a = min(self._step_s / ACCEL_POWER_TAU_S, 1.0)
        n = self.n
        y, r_k, nis, H = np.empty((n, 3)), np.empty(n), np.empty(n), np.empty((3, 6))
        a_ned, use_a_ned = self._gps_acceleration(t, self._accel_mean_inertial_ned(t, C, rows))
        _k_accel_innovation(C, self._gravity(), v_air, self._w_lp[self.root], self._vdot, MIN_AIRSPEED_M_S,
                            a_ned, use_a_ned,
                            self._A, self._accel, self._att.P, rows, a, r0, self._acc_power, y, r_k, nis, H)
        accept, diverged = acc.gate(rows, nis)
        if diverged:  # tilt lost: restart the attitude
            self._att_ready = False
            return
        if accept.any():
            acc.used |= accept
            z = np.empty(3)
            w_sum = _k_weighted_mean(y, r_k, accept, z)
            if self._att_update(z, H, _E3 / w_sum, acc, accept):
                self._inject()

    def _att_update(self, z, H, R, mon: "_Monitor", rows: np.ndarray) -> bool:
        """The EKF update of the root attitude filter with h(x) = H x (x = 0 between updates, so
        the residual is z), written out (_k_ekf_update). An update that cannot be computed (singular
        innovation covariance, non-finite result) is skipped and faults the rows that fed it."""
        if _k_ekf_update(self._att.x, self._att.P, H, R, z - H @ self._att.x):
            return True
        mon.fail(rows)
        return False

    def _air_velocity_body(self, C: np.ndarray) -> np.ndarray:
        """Air velocity of the root in its body axes: C^T (v - w) from navigation, else pitot along x."""
        if self._nav_ready:
            x = self._nav.x
            return C.T @ np.array([x[3] - x[6], x[4] - x[7], x[5]])
        V = self._pitot_airspeeds()
        good = self._mon["airspeed"].fresh(self._t) & np.isfinite(V)
        return np.array([float(V[good].mean()) if good.any() else 0.0, 0.0, 0.0])

    def _mag_update(self, t: float, ok: np.ndarray) -> None:
        mag = self._mon["mag"]
        rows = mag.candidates(t) & ok
        if not rows.any():
            return
        C = self._dcm_root()
        # m_n = C A_k m_k, h2 = |m_n,h|^2 (rows with a near-vertical field dropped), z_k = wrap(atan2(m_nE,
        # m_nN) - declination), H_k = [-m_nE, m_nN, 0] [m_n x] C / h2, r_k = sigma_m^2 / h2 (_k_mag_innovation)
        n = self.n
        z, Hk, r_k, nis = np.empty(n), np.empty((n, 3)), np.empty(n), np.empty(n)
        _k_mag_innovation(C, self._A, self._mag, np.ascontiguousarray(self._att.P[:3, :3]), self._declination,
                          self._sm ** 2, rows, z, Hk, r_k, nis)
        if not rows.any():
            return
        accept, diverged = mag.gate(rows, nis)
        if diverged:  # heading lost: re-initialise it from the magnetometers, keep tilt and biases
            phi, theta, psi = euler_321(C)
            self._set_q(dcm_to_quat(euler_to_dcm(phi, theta, psi - float(z[rows].mean()))))
            self._restart_gps_acceleration()
            self._att.P[:3, :3] += C.T @ np.diag([0.0, 0.0, math.radians(5.0) ** 2]) @ C
            return
        if accept.any():
            mag.used |= accept
            n_acc = accept.sum()
            H = np.zeros((1, 6))
            H[0, :3] = Hk[accept].mean(axis=0)
            if self._att_update(np.array([z[accept].mean()]), H, np.array([[r_k[accept].mean() / n_acc]]),
                                mag, accept):
                self._inject()
                self._mag_t = t
                self._heading_known = True

    def _course_update(self, t: float) -> None:
        """No magnetometer: heading from the GPS-aided air velocity, which must have zero sideslip."""
        if not (self._nav_ready and self._gps_usable(t).any() and t - self._sideslip_t >= SIDESLIP_PERIOD_S):
            return
        C = self._dcm_root()
        v_b = self._air_velocity_body(C)
        V = float(np.linalg.norm(v_b))
        if V < MIN_AIRSPEED_M_S:
            return
        self._sideslip_t = t
        Pn = self._nav.P
        H = np.zeros((1, 6))
        H[0, :3] = [v_b[2], 0.0, -v_b[0]]
        R = np.array([[(V * SIDESLIP_STD_RAD) ** 2 + Pn[3, 3] + Pn[4, 4] + Pn[6, 6] + Pn[7, 7]]])
        y = -v_b[1]
        if y ** 2 / (H @ self._att.P @ H.T + R)[0, 0] > self._gate_1dof and self._heading_known:
            return
        if not _k_ekf_update(self._att.x, self._att.P, H, R, np.array([y]) - H @ self._att.x):
            self._att.x = np.zeros(6)
            return
        self._inject()
        self._course_t = t
        self._heading_known = True

