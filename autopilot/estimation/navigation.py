"""Navigation filter: an EKF of the root CG's position and velocity (NED), the horizontal wind and
the baro altitude offset, driven by the accelerometers; GPS, baro, pitot and synthetic sideslip of every
aircraft reduced to the root by the joint-chain kinematics (docs/estimator-notes.md, "Navigation filter")."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.interface.atmosphere import R_AIR, altitude_from_pressure_m, density_kg_m3

from .kinematics import _ZERO3, _k_ekf_update, _k_inv, _k_quad, _k_sym
from .tuning import (ACCEL_MODEL_STD_M_S2, BARO_OFFSET_INIT_STD_M, BARO_OFFSET_WALK_M_SQRT_S, GPS_ACCEL_MAX_GAP_S, GPS_ACCEL_SETTLE_S,
                     GPS_ACCEL_TAU_S, AIRSPEED_RATE_TAU_S, MIN_AIRSPEED_M_S, NAV_POSITION_WALK_M_SQRT_S,
                     NAV_VELOCITY_WALK_M_S_SQRT_S, SIDESLIP_PERIOD_S, SIDESLIP_STD_RAD, SOURCE_HOLD_S,
                     WIND_INIT_STD_M_S, WIND_WALK_M_S_SQRT_S)


@njit(cache=True, error_model="numpy")
def _k_nav_predict(x, P, u, dt, qp, qv, qw, qb):
    """Navigation prediction x = F x + B u, P = F P F^T + Q (F: p += v dt; B: p += u dt^2/2, v += u dt)."""
    F = np.eye(9)
    for i in range(3):
        F[i, i + 3] = dt
    xn = F @ x
    for i in range(3):
        xn[i] += 0.5 * dt * dt * u[i]
        xn[i + 3] += dt * u[i]
    Pn = (F @ P) @ F.T
    for i in range(3):
        Pn[i, i] += qp
        Pn[i + 3, i + 3] += qv
    Pn[6, 6] += qw
    Pn[7, 7] += qw
    Pn[8, 8] += qb
    x[:] = xn
    P[:, :] = Pn
    _k_sym(P)


@njit(cache=True, error_model="numpy")
def _k_offsets(C, omega, child, parent, r_pj, r_cj, root, dp, dv):
    """Position and velocity of every CG relative to the root CG (NED), summed along the chain."""
    J = child.shape[0]
    d = np.empty((J, 3))
    e = np.empty((J, 3))
    for j in range(J):
        c, p = child[j], parent[j]
        wp, wc, rp, rc = omega[p], omega[c], r_pj[j], r_cj[j]
        up = np.array([wp[1] * rp[2] - wp[2] * rp[1], wp[2] * rp[0] - wp[0] * rp[2], wp[0] * rp[1] - wp[1] * rp[0]])
        uc = np.array([wc[1] * rc[2] - wc[2] * rc[1], wc[2] * rc[0] - wc[0] * rc[2], wc[0] * rc[1] - wc[1] * rc[0]])
        for a in range(3):
            d[j, a] = ((C[p, a, 0] * rp[0] + C[p, a, 1] * rp[1] + C[p, a, 2] * rp[2])
                       - (C[c, a, 0] * rc[0] + C[c, a, 1] * rc[1] + C[c, a, 2] * rc[2]))
            e[j, a] = ((C[p, a, 0] * up[0] + C[p, a, 1] * up[1] + C[p, a, 2] * up[2])
                       - (C[c, a, 0] * uc[0] + C[c, a, 1] * uc[1] + C[c, a, 2] * uc[2]))
    dp[root, :] = 0.0
    dv[root, :] = 0.0
    sp, sv = np.zeros(3), np.zeros(3)
    for k in range(root - 1, -1, -1):  # left children: joint index j = k
        for a in range(3):
            sp[a] += d[k, a]
            sv[a] += e[k, a]
            dp[k, a], dv[k, a] = sp[a], sv[a]
    sp[:] = 0.0
    sv[:] = 0.0
    for k in range(root + 1, dp.shape[0]):  # right children: joint index j = k - 1
        for a in range(3):
            sp[a] += d[k - 1, a]
            sv[a] += e[k - 1, a]
            dp[k, a], dv[k, a] = sp[a], sv[a]


@njit(cache=True, error_model="numpy")
def _k_accel_mean(A, f, rows, r0, acc_power, C, out):
    """out = C sum_k w_k A_k f_k / sum_k w_k (m/s^2, NED) over ``rows``, w_k = 1 / max(r0, acc_power_k);
    False (out untouched) without any row."""
    s, m, w_sum = np.zeros(3), np.zeros(3), 0.0
    for k in range(A.shape[0]):
        if rows[k]:
            w = 1.0 / max(r0, acc_power[k])
            w_sum += w
            for a in range(3):
                s[a] += w * (A[k, a, 0] * f[k, 0] + A[k, a, 1] * f[k, 1] + A[k, a, 2] * f[k, 2])
    if w_sum == 0.0:
        return False
    for a in range(3):
        m[a] = s[a] / w_sum
    for a in range(3):
        out[a] = C[a, 0] * m[0] + C[a, 1] * m[1] + C[a, 2] * m[2]
    return True


@njit(cache=True, error_model="numpy")
def _k_pitot(p, T, q, rho_std, V):
    """V_k = sign(q_k) sqrt(2 |q_k| / rho_k) (m/s), rho_k = p_k / (R T_k) (kg/m^3) from the aircraft's own
    static pressure p (Pa) and temperature T (K), else ``rho_std``; returns whether any row took rho_std."""
    std = False
    for k in range(q.shape[0]):
        if p[k] > 0.0 and T[k] > 0.0:
            rho = p[k] / (R_AIR * T[k])
        else:
            rho, std = rho_std, True
        s = 1.0 if q[k] > 0.0 else -1.0 if q[k] < 0.0 else 0.0 if q[k] == 0.0 else q[k]
        V[k] = s * math.sqrt(2.0 * abs(q[k]) / rho)
    return std


@njit(cache=True, error_model="numpy")
def _k_airspeed_innovation(x, dv, P, sv2, root, V, V_hat, h, nis):
    """V_hat_k = |v + dv_k - (w_N, w_E, 0)| (m/s) of every aircraft, h = [0, 0, 0, u, -u_N, -u_E, 0] with u
    the root's unit air velocity, NIS_k = (V_k - V_hat_k)^2 / (h^T P h + sv2); returns the root's V_hat."""
    u0 = u1 = u2 = 0.0
    for k in range(dv.shape[0]):
        a0, a1, a2 = x[3] + dv[k, 0] - x[6], x[4] + dv[k, 1] - x[7], x[5] + dv[k, 2]
        V_hat[k] = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        if k == root:
            u0, u1, u2 = a0 / V_hat[k], a1 / V_hat[k], a2 / V_hat[k]
    h[3], h[4], h[5], h[6], h[7] = u0, u1, u2, -u0, -u1
    S = _k_quad(h, P) + sv2
    for k in range(dv.shape[0]):
        nis[k] = (V[k] - V_hat[k]) ** 2 / S
    return V_hat[root]


class NavigationFilter:
    """The navigation filter's steps of :class:`autopilot.estimation.Estimator` (its state is the
    estimator's: ``_nav``, ``_nav_ready``, set up by its ``reset``)."""

    def _offsets(self, omega: np.ndarray):
        """Position (N,3) m and velocity (N,3) m/s of every CG relative to the root CG, NED."""
        # d_j = C_p r_PJ - C_c r_CJ, e_j = C_p (w_p x r_PJ) - C_c (w_c x r_CJ), summed from the root out
        dp = np.zeros((self.n, 3))
        dv = np.zeros((self.n, 3))
        if self._joints:
            _k_offsets(self._C, omega, self._child, self._parent, self._r_pj, self._r_cj, self.root, dp, dv)
        return dp, dv

    def _gps_acceleration(self, t: float, a_acc: np.ndarray) -> tuple[np.ndarray, bool]:
        """The inertial acceleration (NED, m/s^2) of the formation, and whether there is one, from the
        usable receivers whose derivative has run for GPS_ACCEL_SETTLE_S (their lever-arm accelerations,
        w' x r + w x (w x r), are mm/s^2 and left out): complementary, a = a_acc + LP(a_gps) - LP(a_acc),
        the GPS velocity's low-passed derivative for the slow part and ``a_acc`` (the usable accelerometers'
        mean C A_k f_k + g, NED: :meth:`_accel_mean_inertial_ned`) for the fast part, both through the same
        filter, so that its lag (GPS_ACCEL_TAU_S) cancels: aircraft k's innovation is then A_k f_k - mean_j
        A_j f_j - C^T (LP(a_acc) - LP(a_gps)), its departure from the others plus the matched-filter
        comparison of the accelerometers with the GPS (as ArduPilot's DCM compares them over each fix); one
        accelerometer's error enters the mean at 1/N, as it entered the weighted update before."""
        rows = self._gps_usable(t) & (self._gps_a_n * self._gps_period_s >= GPS_ACCEL_SETTLE_S) \
            & (t - self._gps_t <= GPS_ACCEL_MAX_GAP_S)
        if not rows.any():
            return _ZERO3, False
        return a_acc + (self._gps_a[rows] - self._acc_lp[rows]).mean(axis=0), True

    def _accel_mean_inertial_ned(self, t: float, C: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The inertial acceleration a = C sum_k w_k A_k f_k / sum_k w_k + g (NED, m/s^2) of the accelerometers
        ``rows`` (default: fresh, not frozen, not faulted, on the chain) with the root DCM ``C``, weighted as
        the accelerometer update weights them, w_k = 1 / max(R0, <|y_k|^2> / 3) (the adaptive noise of the
        last update), so that their fast part cancels in the update's weighted innovation; zero without any."""
        acc = self._mon["accel"]
        if rows is None:
            rows = acc.usable(t) & self._ok
        a = np.zeros(3)
        if _k_accel_mean(self._A, self._accel, rows, self._sa ** 2 + ACCEL_MODEL_STD_M_S2 ** 2, self._acc_power, C, a):
            a[2] += self._gravity()
        return a

    def _restart_gps_acceleration(self) -> None:
        """Restart every receiver's derivative and its accelerometer twin together (an attitude or heading
        re-initialisation: the filtered C f was built with the discarded attitude)."""
        self._gps_a[:], self._acc_lp[:], self._gps_a_n[:] = 0.0, 0.0, 0
        self._acc_int[:], self._acc_int_s[:] = 0.0, 0.0

    def _gps_usable(self, t: float) -> np.ndarray:
        m = self._mon["gps"]
        return m.usable(t)

    def _pitot_airspeeds(self) -> np.ndarray:
        """True airspeed (N,) m/s of every pitot: V = sign(q) sqrt(2 |q| / rho) (_k_pitot)."""
        V = np.empty(self.n)
        if _k_pitot(self._pressure, self._temperature, self._diff, math.nan, V):
            _k_pitot(self._pressure, self._temperature, self._diff, float(density_kg_m3(self._altitude_guess())), V)
        return V

    def _nav_step(self, t: float, dt: float, omega: np.ndarray) -> None:
        if not self._att_ready:
            return
        dp, dv = self._offsets(omega)
        if not self._nav_ready:
            self._nav_init(t, dp, dv)
            return
        nav = self._nav
        C = self._dcm_root()
        acc = self._mon["accel"]
        good = acc.usable(t)
        if good[self.root]:
            f = self._accel[self.root]
        elif good.any():
            f = np.einsum("kab,kb->a", self._A[good], self._accel[good]) / good.sum()
        else:
            f = -C.T @ np.array([0.0, 0.0, self._gravity()])
        a = C @ f + np.array([0.0, 0.0, self._gravity()])
        rx = self._gps_rows  # the accelerometers' mean over each receiver's fix interval (_gps_differentiate)
        self._acc_int[rx] += self._accel_mean_inertial_ned(t, C) * dt
        self._acc_int_s[rx] += dt
        # EKF predict x = F x + B a, P = F P F^T + Q, F = [[I, I dt, 0], [0, I, 0], [0, 0, I]],
        # B = [I dt^2/2; I dt; 0], Q = diag of the walks (_k_nav_predict)
        _k_nav_predict(nav.x, nav.P, a, dt, NAV_POSITION_WALK_M_SQRT_S ** 2 * dt, NAV_VELOCITY_WALK_M_S_SQRT_S ** 2 * dt,
                       WIND_WALK_M_S_SQRT_S ** 2 * dt, BARO_OFFSET_WALK_M_SQRT_S ** 2 * dt)
        self._gps_update(t, dp, dv)
        self._baro_update(t, dp)
        self._airspeed_update(t, dv)
        air = self._mon["airspeed"]
        if not air.usable(t).any() and self._gps_usable(t).any():
            x = nav.x  # no pitot: Vdot from the GPS-aided |v - w| (its high-frequency part is accelerometer)
            self._track_airspeed_rate(t, float(np.linalg.norm(x[3:6] - [x[6], x[7], 0.0])))
        if self._mon["mag"].used.any() or t - self._mag_t < SOURCE_HOLD_S:
            self._sideslip_update(t, C)

    def _nav_init(self, t: float, dp, dv) -> None:
        """Start from the GPS fixes (reduced to the root), wind from pitot and heading, baro offset."""
        gps = self._mon["gps"]
        rows = gps.live(t)
        if not rows.any():
            return
        p = (self._gps_p[rows] - dp[rows]).mean(axis=0)
        v = (self._gps_v[rows] - dv[rows]).mean(axis=0)
        C = self._dcm_root()
        V = self._pitot_airspeeds()
        air = self._mon["airspeed"].fresh(t) & np.isfinite(V)
        wind, wind_std = np.zeros(2), 2.0 * WIND_INIT_STD_M_S
        if air.any() and self._heading_known:
            e = C[:, 0]
            wind = v[:2] - float(V[air].mean()) * e[:2] / max(np.linalg.norm(e[:2]), 1e-6)
            wind_std = WIND_INIT_STD_M_S
        baro = self._mon["baro"].fresh(t) & np.isfinite(self._pressure)
        b = 0.0
        if baro.any():
            alt = np.array([altitude_from_pressure_m(float(x)) for x in self._pressure[baro]]) + dp[baro, 2]
            b = float(alt.mean()) - (self._origin[2] - p[2])
        nav = self._nav
        nav.x = np.concatenate([p, v, wind, [b]])
        nav.P = np.diag([self._sgp ** 2] * 3 + [self._sgv ** 2 + 0.1] * 3 + [wind_std ** 2] * 2
                        + [BARO_OFFSET_INIT_STD_M ** 2])
        self._nav_ready = True

    def _gps_update(self, t: float, dp, dv) -> None:
        gps = self._mon["gps"]
        rows = gps.candidates(t)
        if not rows.any():
            return
        nav = self._nav
        z = np.hstack([self._gps_p - dp, self._gps_v - dv])
        y = z - nav.x[:6]
        R1 = np.diag([self._sgp ** 2] * 3 + [self._sgv ** 2] * 3)
        Si = np.empty((6, 6))
        if _k_inv(nav.P[:6, :6] + R1, Si):
            nis = np.einsum("ka,ab,kb->k", y, Si, y)
        else:  # singular innovation covariance: every fix fails its gate
            nis = np.full(self.n, np.inf)
        accept, diverged = gps.gate(rows, nis)
        if diverged:  # navigation lost (e.g. a long dead-reckoning leg): restart it on the fixes
            self._nav_ready = False
            return
        if accept.any():
            gps.used |= accept
            self._gps_differentiate(accept)
            self._nav_update(z[accept].mean(axis=0) - self._H_gps @ nav.x, self._H_gps, R1 / accept.sum(), gps,
                             accept)

    def _gps_differentiate(self, rows: np.ndarray) -> None:
        """Advance the velocity derivative of the receivers whose new fix passed its gate (a glitch that
        fails it never reaches the accelerometer update): a_k' = (a_raw - a_k) / tau, a_raw = (v - v_prev) / dt,
        and the accelerometers' C f + g averaged over the same interval through the same filter; a gap longer
        than GPS_ACCEL_MAX_GAP_S restarts both."""
        for k in np.flatnonzero(rows):
            t, v = self._gps_fix_t[k], self._gps_v[k]
            dt = t - self._gps_t[k]
            if dt <= 0.0:
                continue
            if dt <= GPS_ACCEL_MAX_GAP_S:
                c = min(dt / GPS_ACCEL_TAU_S, 1.0)
                self._gps_a[k] += c * ((v - self._gps_v_ok[k]) / dt - self._gps_a[k])
                if self._acc_int_s[k] > 0.0:  # the accelerometers' mean over the same interval, same filter
                    self._acc_lp[k] += c * (self._acc_int[k] / self._acc_int_s[k] - self._acc_lp[k])
                self._gps_a_n[k] += 1
            else:
                self._gps_a[k], self._acc_lp[k], self._gps_a_n[k] = 0.0, 0.0, 0
            self._gps_t[k], self._gps_v_ok[k] = t, v
            self._acc_int[k], self._acc_int_s[k] = 0.0, 0.0

    def _baro_update(self, t: float, dp) -> None:
        baro = self._mon["baro"]
        rows = baro.candidates(t) & np.isfinite(self._pressure)
        if not rows.any():
            return
        nav = self._nav
        alt = np.zeros(self.n)
        for k in np.flatnonzero(rows):
            try:
                alt[k] = altitude_from_pressure_m(float(self._pressure[k]))
            except ValueError:
                rows[k] = False
        z = alt + dp[:, 2]
        H = np.zeros((1, 9))
        H[0, 2], H[0, 8] = -1.0, 1.0
        h = self._origin[2] - nav.x[2] + nav.x[8]
        S = _k_quad(H[0], nav.P) + self._sh ** 2
        accept, diverged = baro.gate(rows, (z - h) ** 2 / S)
        if diverged:  # baro offset lost: re-open it
            nav.x[8] += float((z[rows] - h).mean())
            nav.P[8, :] = nav.P[:, 8] = 0.0
            nav.P[8, 8] = BARO_OFFSET_INIT_STD_M ** 2
            return
        if accept.any():
            baro.used |= accept
            x = nav.x
            self._nav_update(np.array([z[accept].mean()]) - np.array([self._origin[2] - x[2] + x[8]]), H,
                             np.array([[self._sh ** 2 / accept.sum()]]), baro, accept)

    def _airspeed_update(self, t: float, dv) -> None:
        air = self._mon["airspeed"]
        V = self._pitot_airspeeds()
        rows = air.candidates(t) & np.isfinite(V)
        if not rows.any():
            return
        nav = self._nav
        # v_air,k = v + dv_k - (w_N, w_E, 0), V_hat,k = |v_air,k|, H = [0, u, -u_N, -u_E, 0] with u the root's
        # v_air / V_hat, S = H P H^T + sv^2, NIS_k = (V_k - V_hat,k)^2 / S (_k_airspeed_innovation)
        V_hat, H, nis = np.empty(self.n), np.zeros((1, 9)), np.empty(self.n)
        Vr = _k_airspeed_innovation(nav.x, dv, nav.P, self._sv ** 2, self.root, V, V_hat, H[0], nis)
        if Vr < MIN_AIRSPEED_M_S:
            return
        usable = rows & ~air.fault
        if usable.any():  # the root's (else the mean) pitot airspeed feeds Vdot of the accelerometer model
            v_src = V[self.root] if usable[self.root] else (V - (V_hat - Vr))[usable].mean()
            self._track_airspeed_rate(t, float(v_src))
        accept, diverged = air.gate(rows, nis)
        if diverged:  # wind lost: re-open it
            nav.P[6:8, :] = 0.0
            nav.P[:, 6:8] = 0.0
            nav.P[6:8, 6:8] = WIND_INIT_STD_M_S ** 2 * np.eye(2)
            return
        if accept.any():
            air.used |= accept
            z = float((V - (V_hat - Vr))[accept].mean())
            self._nav_update(np.array([z - Vr]), H, np.array([[self._sv ** 2 / accept.sum()]]), air, accept)

    def _track_airspeed_rate(self, t: float, v_m_s: float) -> None:
        """Dirty derivative Vdot = (V - V_lp) / tau, V_lp the first-order low pass of the airspeed V."""
        if self._v_lp is None or t - self._v_t > SOURCE_HOLD_S:
            self._v_lp = v_m_s
        a = min((t - self._v_t) / AIRSPEED_RATE_TAU_S, 1.0)
        self._v_lp += a * (v_m_s - self._v_lp)
        self._vdot = (v_m_s - self._v_lp) / AIRSPEED_RATE_TAU_S
        self._v_t = t

    def _sideslip_update(self, t: float, C: np.ndarray) -> None:
        """Synthetic sideslip: the root's air velocity has no body-y component, (C e_y) . (v - w) = 0."""
        if t - self._sideslip_t < SIDESLIP_PERIOD_S:
            return
        nav = self._nav
        x = nav.x
        v_air = x[3:6] - np.array([x[6], x[7], 0.0])
        V = float(np.linalg.norm(v_air))
        if V < MIN_AIRSPEED_M_S:
            return
        self._sideslip_t = t
        e_y = C[:, 1]
        H = np.zeros((1, 9))
        H[0, 3:6] = e_y
        H[0, 6:8] = -e_y[:2]
        yaw_var = _k_quad(C[2], self._att.P)  # (C P_att C^T)_22
        R = np.array([[V ** 2 * (SIDESLIP_STD_RAD ** 2 + yaw_var)]])
        y = -float(e_y @ v_air)
        if y ** 2 / (_k_quad(H[0], nav.P) + R[0, 0]) > self._gate_1dof:
            return
        self._nav_update(np.array([0.0]) - H @ nav.x, H, R, None, None)

    def _nav_update(self, y, H, R, mon: "_Monitor | None", rows) -> bool:
        """The EKF update of the navigation filter with the residual y = z - h(x) given, written
        out for the hot path (_k_ekf_update, same equations, Joseph form). An update that cannot be
        computed is skipped and faults the rows that fed it."""
        if _k_ekf_update(self._nav.x, self._nav.P, H, R, y):
            return True
        if mon is not None:
            mon.fail(rows)
        return False

