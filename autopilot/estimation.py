"""State estimation of the formation: attitude and rates of every aircraft, navigation of the formation.

Flight code: it consumes the typed samples of :mod:`autopilot.messages` and imports only parameters
(:mod:`sitl.airframe`) and the standard atmosphere (:mod:`sitl.atmosphere`); the small kinematics it
needs (quaternions, the joint rotation Rx(phi) Ry(theta), docs/conventions.md) are written out here.

Design (SI, NED, body axes; r = root = main aircraft, c = child, p = its parent)
================================================================================

The joint encoders measure every relative attitude to 0.05 deg resolution, which is far better than
any attitude an aircraft's own accelerometer and magnetometer give. So the formation has one attitude
worth estimating from gravity and the earth field, the root's, and every other aircraft's follows from
it through the joint chain, C_k = C_r A_k with A_k the product of the relative DCMs R_j = Rx(phi) Ry(theta)
from the root out to k. Three filters:

1. **Joint filters** (one per joint, batched numpy EKF; error state x_j = [delta_j, db_c], 6 states):
   relative attitude R_j (child -> parent) and the child's gyro bias b_c. Propagation by both gyros,
   R_dot = R [w_c x] - [w_p x] R, i.e. R <- exp(-[w_p dt x]) R exp([w_c dt x]) with w = gyro - bias,
   error dynamics delta_dot = -[w_c x] delta - db_c + noise. Measurement: the encoder pair, true
   R = R_hat (I + [delta x]), innovation y = vee(R_hat^T Rx(phi_m) Ry(theta_m)), H = [I 0], noise
   sigma_enc^2 (s s^T + e_y e_y^T) + sigma_lock^2 n n^T (s = [cos th, 0, sin th] the relative-roll axis
   in the child, n = s x e_y the locked relative yaw). Comparing the integrated gyro difference with the
   encoders makes every child's gyro bias observable relative to its parent's; the root's bias comes
   from filter 2. Numpy-batched over the joints (filterpy's per-filter overhead times N - 1 would
   exceed the step budget); same equations as filterpy's EKF, covariance update P - K S K^T.

2. **Root attitude filter** (filterpy ExtendedKalmanFilter, multiplicative error state x = [dtheta, db],
   6 states, true C_r = C_hat (I + [dtheta x]), reset to zero after each injection): propagated by the
   root gyro, q <- q (x) exp((w_m - b) dt). All aircraft's accelerometers and magnetometers are fused
   through the encoder chain:

   * accelerometer k, expressed in root axes and corrected for the inertial acceleration a_b:
     y_k = A_k f_k - a_b + g_b, g_b = C_hat^T [0, 0, g(h)]. With GPS, a_b = C_hat^T a_n, a_n the
     derivative of the GPS velocities low-passed over GPS_ACCEL_TAU_S, H = [-[(g_b - a_b) x], 0].
     Without GPS, the flight-path model (constant wind: d/dt V_air,b + w x V_air,b, approximated by
     a_b = w_lp x V_air,b + (Vdot / V) V_air,b with w_lp = low-passed w_m - b, V_air,b = C_hat^T (v - w)
     from navigation and Vdot the filtered derivative of the pitot airspeed, without pitots of
     |v - w|), H = [-[g_b x], [V_air,b x]] (the bias enters through the turn correction). That model
     leaves out d/dt of the sideslip, and the 215 m formation yaws well ahead of its flight path when
     a turn starts (the yaw-rate hold): on hale10's 30 deg turn it put the bank estimate 1.9 deg off
     and the outer baros 3-5 m out of their gates; with the GPS acceleration 0.34 deg. Off-root aircraft also
     feel the joint motion (metres per second squared at the tips): each aircraft's noise adapts to its
     innovation power, R_k = max(sigma_a^2 + ACCEL_MODEL_STD_M_S2^2, <|y_k|^2> / 3), and the aircraft are
     averaged with weights 1 / R_k;
   * magnetometer k as a heading: m_n = C_hat A_k m_k (tilt-compensated), y_k = wrap(atan2(m_nE, m_nN)
     - declination), H = [-m_nE, m_nN, 0] [m_n x] C_hat / |m_n,h|^2 (yaw, plus the small roll coupling
     of the inclined field); sigma = sigma_mag / |m_n,h|; the accepted aircraft are averaged.

   So an update costs the same for N = 1 or 10. With every magnetometer out, the heading comes from the
   GPS: the air velocity (v - wind) must lie in the body x-z plane (zero sideslip), y = -v_b,y,
   H = [v_bz, 0, -v_bx] (v_b = C_hat^T (v - w)). The children's biases are relative to the root's, so a
   root bias correction db moves them along, b_c += A_c^T db.

3. **Navigation filter** (filterpy ExtendedKalmanFilter, x = [p_N, p_E, p_D, v_N, v_E, v_D, w_N, w_E,
   b_baro], 9 states; root CG, horizontal wind, baro altitude offset): accelerometer-driven prediction
   p += v dt + a dt^2/2, v += a dt, a = C_r f_r + [0, 0, g]. Measurements, every aircraft's reduced to the
   root by the kinematics dp_k = sum (C_p r_PJ - C_c r_CJ), dv_k = sum (C_p (w_p x r_PJ) - C_c (w_c x r_CJ))
   along the chain: GPS position and velocity (h = p + dp_k, v + dv_k), baro altitude from
   ``sitl.atmosphere.altitude_from_pressure_m`` (h = h0 - p_D - dp_kD + b_baro), pitot true airspeed
   (V = sqrt(2 q_c / rho), rho = p / (R T); h = |v + dv_k - w|) and synthetic sideslip of the root
   (h = (C_r e_y) . (v - w) = 0). Without GPS it dead-reckons on airspeed, heading and the held wind
   estimate; without pitots the airspeed is |v - w|.

Monitoring
==========
Every sensor row (aircraft or joint) has a monitor: **stale** when no sample came for
``stale_periods`` sample periods; **frozen** when ``frozen_samples`` consecutive samples differ from
their predecessor by less than ``FLAT_FRACTION`` sigma in every component (a live sensor's white noise
makes that practically impossible); the normalised innovation squared (NIS = y^T S^-1 y) of each sample
is tested against the chi-square gate of probability ``GATE_PROBABILITY``; a sample that fails is not
fused, ``reject_samples`` failures in a row latch a **fault** (cleared by as many passes). When every
candidate of a kind fails together, the filter rather than the sensors is judged divergent and the
states that kind measures are reset from it (GPS: navigation restarts on the fixes; accelerometers:
the attitude restarts; magnetometers: the heading; baro: its offset; pitots: the wind). Stale, frozen
or faulted sensors are left out, and the filters fall back on the rest: GPS out -> dead reckoning on
airspeed, heading and the held wind; pitots out -> airspeed |v - w|; magnetometers out -> heading from
the GPS course of the air velocity; a gyro out -> the rate of its nearest neighbour, rotated.

Gyro faults. Each joint is its own kind: a joint whose encoder and gyros disagree persistently is reset
to the encoder and its child's bias covariance re-opened, so a child's bias step is re-learnt within a
second; an aircraft whose every joint was reset within ``FAULT_WINDOW_S`` is blamed (gyro fault), else
the encoder is. A root bias step is absorbed by all children alike (their relative biases
r_c = b_c - A_c^T b_r shift by -A_c^T db): when most children agree on one shift s = median of
A_c (r_c - r_ref,c) with |s| > ``ROOT_SHIFT_RAD_S``, it is moved to the root (b_r -= s, b_c -= A_c^T s)
and the root covariances re-opened (from ``ROOT_SHIFT_WARMUP_S`` after start-up). A gyro is also
flagged while its estimated bias exceeds ``gyro_bias_limit_rad_s`` by more than twice its uncertainty.
Non-finite filter states re-initialise that filter; outputs are never NaN, and invalid quantities are
flagged in the :class:`Estimate`.

Weak points (by design): accelerometer turn-on biases are not estimated (they average over the N
aircraft); unsteady accelerations other than w x V and Vdot (joint motion, phugoid) are treated as
noise; the earth field direction is assumed known (declination parameter); sensor samples are used at
their arrival, without delay compensation; a lost encoder leaves its subtree on the gyro-propagated
relative attitude (drifting with the relative bias error, ~1 deg after 30 s); the filters are
decoupled (no cross-covariance between the root attitude, the joints and navigation).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numba import njit
from scipy.stats import chi2

from autopilot.interface.airframe import Airframe, formation_mass_geometry
from autopilot.interface.atmosphere import G0, R0_EARTH_M, R_AIR, altitude_from_pressure_m, density_kg_m3

from .messages import (AirspeedSample, BaroSample, EncoderSample, Estimate, GpsSample, ImuSample, Sample,
                       SensorHealth)

# --------------------------------------------------------------------------- tuning (assumed, ours)
GATE_PROBABILITY = 0.999
"""Chi-square gate probability of every innovation test."""
_GATE_1DOF = float(chi2.ppf(GATE_PROBABILITY, 1))
FLAT_FRACTION = 0.05 * math.sqrt(2.0)
"""A sample 'repeats' when it differs from the previous one by less than this many sigma per component
(the difference of two live samples has sigma sqrt(2) sigma; P(|d| < 0.05 sqrt 2 sigma) = 0.04)."""
NIS_LOWPASS = 0.05
"""Weight of a new NIS in its low-passed mean (per sample)."""
ACCEL_MODEL_STD_M_S2 = 0.3
"""Unmodelled specific force per aircraft (joint motion, unsteady flight), added to the sensor noise."""
ACCEL_POWER_TAU_S = 5.0
"""Averaging time of the accelerometer innovation power that sets each aircraft's adaptive noise."""
GPS_ACCEL_TAU_S = 2.0
"""Low-pass time constant of the GPS-velocity derivative used as the inertial acceleration in the
accelerometer update (0.1 m/s of velocity noise at 5 Hz gives ~0.16 m/s^2 rms after it)."""
GPS_ACCEL_MAX_GAP_S = 1.0
"""A longer gap between two fixes of a receiver restarts its derivative."""
GPS_ACCEL_SETTLE_S = 2.0 * GPS_ACCEL_TAU_S
"""Running time of a receiver's derivative before it replaces the flight-path model."""
RATE_LOWPASS_TAU_S = 0.2
"""Low-pass time constant of the rates used in the turn correction w x V_air and the lever-arm
velocities w x r (gyro noise times a 100 m arm is 0.2 m/s per sample)."""
AIRSPEED_RATE_TAU_S = 1.0
"""Time constant of the dirty derivative Vdot = (V - V_lp) / tau of the mean pitot airspeed."""
ROOT_BIAS_WALK_FACTOR = 1.0
"""Gyro bias random walk of the root filter / the airframe's (its bias is seen through gravity and the
field only: a larger walk lets unmodelled accelerations leak into the bias)."""
JOINT_BIAS_WALK_FACTOR = 30.0
"""Gyro bias random walk of the joint filters / the airframe's (the encoders see a child's bias well)."""
GYRO_BIAS_INIT_STD_RAD_S = math.radians(0.1)
"""Initial (and re-opened) 1-sigma gyro bias uncertainty."""
ENCODER_NOISE_FACTOR = 2.0
"""Encoder noise / (resolution / sqrt 12): quantisation error is correlated in time, so inflated."""
JOINT_LOCK_STD_RAD = math.radians(0.03)
"""Allowance for relative yaw of a joint (locked in the model)."""
SUBSTITUTE_RATE_STD_RAD_S = math.radians(2.0)
"""Rate noise of an aircraft whose gyro is unusable (rate taken from a neighbour, joint rates unknown)."""
NAV_POSITION_WALK_M_SQRT_S = 0.01
NAV_VELOCITY_WALK_M_S_SQRT_S = 0.2
"""Velocity random walk of the navigation filter: accelerometer bias, attitude error, noise."""
WIND_WALK_M_S_SQRT_S = 0.02
BARO_OFFSET_WALK_M_SQRT_S = 0.01
WIND_INIT_STD_M_S = 3.0
BARO_OFFSET_INIT_STD_M = 3.0
SIDESLIP_STD_RAD = math.radians(2.0)
"""Synthetic sideslip (beta = 0) uncertainty."""
SIDESLIP_PERIOD_S = 0.02
MIN_AIRSPEED_M_S = 5.0
"""Below this air-relative speed, sideslip and airspeed directions are not used."""
ATTITUDE_VALID_STD_RAD = math.radians(2.0)
HEADING_VALID_STD_RAD = math.radians(5.0)
POSITION_VALID_STD_M = 100.0
VELOCITY_VALID_STD_M_S = 2.0
ALTITUDE_VALID_STD_M = 10.0
WIND_VALID_STD_M_S = 2.0
SOURCE_HOLD_S = 1.0
"""A heading source counts as active for this long after its last fused sample."""
FAULT_HOLD_S = 5.0
"""A gyro or encoder is shown faulty for this long after a joint reset was attributed to it."""
ROOT_SHIFT_RAD_S = math.radians(0.1)
"""Common shift of the children's relative gyro biases taken as a root gyro bias step."""
ROOT_SHIFT_TAU_S = 30.0
"""Time constant of the reference relative biases of that test."""
ROOT_SHIFT_WARMUP_S = 10.0
"""The test starts this long after the attitude initialisation (while the biases converge)."""
FAULT_WINDOW_S = 2.0
"""Joint resets this close in time are attributed to one gyro (module docstring)."""
MAG_INIT_WAIT_S = 1.0
"""The attitude waits this long for a magnetometer before it starts without heading."""

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3

_E3 = np.eye(3)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False
_I3 = np.arange(3)
_NEXT, _NEXT2 = np.array([1, 2, 0]), np.array([2, 0, 1])
"""Cyclic successors i + 1, i + 2 of the axes: (a x b)_i = a_i+1 b_i+2 - a_i+2 b_i+1; the vee of the
antisymmetric part of D is v_i = (D[i+2, i+1] - D[i+1, i+2]) / 2."""


# --------------------------------------------------------------------------- small kinematics
def _skew(v):
    """[v x] of vectors (..., 3) -> (..., 3, 3)."""
    S = np.zeros(v.shape + (3,))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return S


_CROSS_M = np.zeros((3, 3, 3))
_CROSS_M[_I3, _NEXT, _NEXT2], _CROSS_M[_I3, _NEXT2, _NEXT] = 1.0, -1.0
_CROSS_M = _CROSS_M.reshape(3, 9).T.copy()
"""Levi-Civita symbol as a (9, 3) matrix: (a x b) = (a b^T).ravel() @ _CROSS_M."""


def _cross(a, b):
    """Cross products of vectors (J, 3)."""
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 9) @ _CROSS_M


def _qmul1(a, b):
    """Hamilton product of two quaternions (4,) with float arithmetic (the root's, every step)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _dcm1(q):
    """DCM (3, 3) of one unit quaternion (4,) with float arithmetic."""
    a, b, c, d = q
    return np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                     [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                     [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])


# The batched versions are one matrix product each: the Hamilton product is bilinear,
# (a (x) b)_k = sum_ij T_ijk a_i b_j, and the DCM quadratic, C = sum_kl M_kl q_k q_l; T and M are
# read off the scalar formulas above on the basis quaternions.
_BASIS = np.eye(4)
_QMUL_T = np.array([[_qmul1(_BASIS[i], _BASIS[j]) for j in range(4)] for i in range(4)]).reshape(16, 4)
_DCM_M = np.array([[0.5 * (_dcm1(_BASIS[k] + _BASIS[l]) - _dcm1(_BASIS[k]) - _dcm1(_BASIS[l])) if k != l
                    else _dcm1(_BASIS[k]) for l in range(4)] for k in range(4)]).reshape(16, 9)


def _qmul(a, b):
    """Hamilton product of quaternions (J, 4), scalar first."""
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 16) @ _QMUL_T


def _qexp(v):
    """Quaternions (J, 4) of the rotation vectors v (J, 3) rad."""
    a = np.sqrt(np.einsum("ji,ji->j", v, v))
    out = np.empty((v.shape[0], 4))
    out[:, 0] = np.cos(0.5 * a)
    out[:, 1:] = v * (0.5 * np.sinc(a / (2.0 * np.pi)))[:, None]
    return out


def _dcm(q):
    """DCMs (J, 3, 3) of quaternions (J, 4), normalised first: v_to = C v_from."""
    q = q / np.sqrt(np.einsum("ji,ji->j", q, q))[:, None]
    return ((q[:, :, None] * q[:, None, :]).reshape(-1, 16) @ _DCM_M).reshape(-1, 3, 3)


def _qexp1(v):
    """Quaternion (4,) of one rotation vector (3,) rad."""
    x, y, z = v
    a = math.sqrt(x * x + y * y + z * z)
    s = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    return (math.cos(0.5 * a), s * x, s * y, s * z)


# Rx(phi) Ry(theta) = [[ct, 0, st], [sp st, cp, -sp ct], [-cp st, sp, cp ct]] is bilinear in
# x = (cp, sp, 1) and u = (ct, st, 1): R_ab = sum_ij _JOINT_M[3 i + j, 3 a + b] x_i u_j.
_JOINT_M = np.zeros((9, 9))
for _entry, _xi, _uj, _sign in ((0, 2, 0, 1), (2, 2, 1, 1), (3, 1, 1, 1), (4, 0, 2, 1), (5, 1, 0, -1),
                                (6, 0, 1, -1), (7, 1, 2, 1), (8, 0, 0, 1)):
    _JOINT_M[3 * _xi + _uj, _entry] = _sign


def _joint_dcm(phi, theta):
    """Child -> parent DCMs Rx(phi) Ry(theta) (docs/conventions.md) of angle arrays (J,), (J, 3, 3)."""
    x = np.ones((phi.size, 3))
    u = np.ones((phi.size, 3))
    x[:, 0], x[:, 1], u[:, 0], u[:, 1] = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    return ((x[:, :, None] * u[:, None, :]).reshape(-1, 9) @ _JOINT_M).reshape(-1, 3, 3)


def _quat_from_dcm(C):
    """Quaternion (4,) of one DCM (Shepperd's method)."""
    t = np.trace(C)
    i = int(np.argmax([t, C[0, 0], C[1, 1], C[2, 2]]))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + t)
        q = [w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w), (C[1, 0] - C[0, 1]) / (4 * w)]
    else:
        j, k = (i % 3) + 1, ((i + 1) % 3) + 1
        r = 0.5 * math.sqrt(max(1.0 + 2.0 * C[i - 1, i - 1] - t, 1e-300))
        q = [0.0] * 4
        q[i] = r
        q[0] = (C[k - 1, j - 1] - C[j - 1, k - 1]) / (4 * r)
        q[j] = (C[j - 1, i - 1] + C[i - 1, j - 1]) / (4 * r)
        q[k] = (C[k - 1, i - 1] + C[i - 1, k - 1]) / (4 * r)
    q = np.array(q)
    return q / np.linalg.norm(q)


def _euler(C):
    """3-2-1 Euler angles [roll, pitch, yaw] (rad) of DCMs body -> NED (..., 3, 3)."""
    return np.stack([np.arctan2(C[..., 2, 1], C[..., 2, 2]), -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0)),
                     np.arctan2(C[..., 1, 0], C[..., 0, 0])], -1)


def _euler_dcm(phi, theta, psi):
    """DCM body -> NED of 3-2-1 Euler angles (rad)."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cs, ss = math.cos(psi), math.sin(psi)
    return np.array([[ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss],
                     [ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs],
                     [-st, sf * ct, cf * ct]])


def _wrap(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _gravity_m_s2(alt_m: float) -> float:
    """Gravity at altitude h (m): g0 (r0 / (r0 + h))^2 (the standard atmosphere's law)."""
    return G0 * (R0_EARTH_M / (R0_EARTH_M + alt_m)) ** 2


def _filterpy_update(kf: ExtendedKalmanFilter, z, H, hx: Callable, R) -> bool:
    """kf.update(z, H, hx, R) that never raises: a singular innovation covariance (LinAlgError) or a
    non-finite result leaves the filter as it was and returns False."""
    x, P = kf.x, kf.P
    try:
        kf.update(z, lambda _: H, hx, R)
    except (np.linalg.LinAlgError, ValueError):
        kf.x, kf.P = x, P
        return False
    if not (np.isfinite(kf.x).all() and np.isfinite(kf.P).all()):
        kf.x, kf.P = x, P
        return False
    kf.P = _sym(kf.P)
    return True


def _sym(P: np.ndarray) -> np.ndarray:
    """Symmetric part (P + P^T) / 2 of a covariance (..., n, n). The covariance updates are symmetric
    only up to round-off; left alone, the antisymmetric part of the joint filters' P - K S K^T grows
    about x10 per 10 s of flight (an unstable mode of the update of a non-symmetric P) and reaches
    order one within minutes, so every filter's P is re-symmetrised after its predict and updates
    (_k_sym in the compiled kernels)."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def _ro(a) -> np.ndarray:
    """Read-only, NaN-free copy of an array."""
    out = np.array(a)
    # (a sum is non-finite when an element is, or on overflow; nan_to_num leaves finite values alone)
    if out.dtype.kind == "f" and not math.isfinite(out.sum()):
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
    out.flags.writeable = False
    return out


# --------------------------------------------------------------------------- compiled kernels
# The per-step arithmetic of the filters, written out for the small fixed sizes (numba, cached): the
# same equations as the numpy / filterpy formulation they replace (round-off aside), without the
# per-call overhead of many small numpy operations.
@njit(cache=True, inline="always", error_model="numpy")
def _k_qexp(vx, vy, vz, out):
    """out[:] = quaternion of the rotation vector (vx, vy, vz) (as _qexp: sin(a/2)/a via sinc)."""
    a = math.sqrt(vx * vx + vy * vy + vz * vz)
    x = a / (2.0 * math.pi)
    if x == 0.0:
        s = 0.5
    else:
        y = math.pi * x
        s = 0.5 * (math.sin(y) / y)
    out[0] = math.cos(0.5 * a)
    out[1] = vx * s
    out[2] = vy * s
    out[3] = vz * s


@njit(cache=True, inline="always", error_model="numpy")
def _k_qmul(a, b, out):
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw


@njit(cache=True, inline="always", error_model="numpy")
def _k_dcm(q, C):
    """C[:] = DCM of the quaternion q, normalised first."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    a, b, c, d = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    C[0, 0] = a * a + b * b - c * c - d * d
    C[0, 1] = 2 * (b * c - a * d)
    C[0, 2] = 2 * (b * d + a * c)
    C[1, 0] = 2 * (b * c + a * d)
    C[1, 1] = a * a - b * b + c * c - d * d
    C[1, 2] = 2 * (c * d - a * b)
    C[2, 0] = 2 * (b * d - a * c)
    C[2, 1] = 2 * (c * d + a * b)
    C[2, 2] = a * a - b * b - c * c + d * d


@njit(cache=True, inline="always", error_model="numpy")
def _k_sym(P):
    """P[:] = (P + P^T) / 2 in place (see _sym)."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v


@njit(cache=True, error_model="numpy")
def _k_inv(S, Si):
    """Si[:] = S^-1 by Gauss-Jordan elimination with partial pivoting; False (Si untouched) when S is
    singular or not finite."""
    m = S.shape[0]
    M = np.empty((m, 2 * m))
    for i in range(m):
        for j in range(m):
            v = S[i, j]
            if not math.isfinite(v):
                return False
            M[i, j] = v
            M[i, m + j] = 1.0 if i == j else 0.0
    for c in range(m):
        p, best = c, abs(M[c, c])
        for i in range(c + 1, m):
            if abs(M[i, c]) > best:
                p, best = i, abs(M[i, c])
        if best == 0.0:
            return False
        if p != c:
            for j in range(2 * m):
                M[c, j], M[p, j] = M[p, j], M[c, j]
        d = M[c, c]
        for j in range(2 * m):
            M[c, j] /= d
        for i in range(m):
            if i != c:
                f = M[i, c]
                if f != 0.0:
                    for j in range(2 * m):
                        M[i, j] -= f * M[c, j]
    for i in range(m):
        for j in range(m):
            v = M[i, m + j]
            if not math.isfinite(v):
                return False
            Si[i, j] = v
    return True


@njit(cache=True, error_model="numpy")
def _k_ekf_update(x, P, H, R, y):
    """filterpy's ExtendedKalmanFilter.update with the residual y = z - h(x) given, in place:
    S = H P H^T + R, K = P H^T S^-1, x += K y, P = (I - K H) P (I - K H)^T + K R K^T (Joseph form).
    Returns False and leaves x, P untouched when S is singular or the result is not finite."""
    n, m = P.shape[0], H.shape[0]
    PHT = P @ H.T
    S = H @ PHT + R
    SI = np.empty((m, m))
    if not _k_inv(S, SI):
        return False
    K = PHT @ SI
    x_new = x + K @ y
    I_KH = np.eye(n) - K @ H
    P_new = (I_KH @ P) @ I_KH.T + (K @ R) @ K.T
    for i in range(n):
        if not math.isfinite(x_new[i]):
            return False
        for j in range(n):
            if not math.isfinite(P_new[i, j]):
                return False
    x[:] = x_new
    P[:, :] = P_new
    _k_sym(P)
    return True


@njit(cache=True, error_model="numpy")
def _k_rot_predict(P, w, dt, q_att, q_bias):
    """P = F P F^T + Q of the 6-state rotation error [delta, db]: F = [[I - [w dt x], -I dt], [0, I]],
    Q = diag(q_att, q_bias)."""
    F = np.eye(6)
    wx, wy, wz = w[0] * dt, w[1] * dt, w[2] * dt
    F[0, 1], F[0, 2], F[1, 2] = wz, -wy, wx
    F[1, 0], F[2, 0], F[2, 1] = -wz, wy, -wx
    F[0, 3] = F[1, 4] = F[2, 5] = -dt
    Pn = (F @ P) @ F.T
    for i in range(3):
        Pn[i, i] += q_att
        Pn[i + 3, i + 3] += q_bias
    P[:, :] = Pn
    _k_sym(P)


@njit(cache=True, error_model="numpy")
def _k_joint_predict(jq, jP, wc, wp, dt, q_att, q_bias):
    """Joint filters: R <- exp(-[w_p dt x]) R exp([w_c dt x]) and P = F P F^T + Q (every joint)."""
    e1, e2, t = np.empty(4), np.empty(4), np.empty(4)
    for j in range(jq.shape[0]):
        _k_qexp(-wp[j, 0] * dt, -wp[j, 1] * dt, -wp[j, 2] * dt, e1)
        _k_qexp(wc[j, 0] * dt, wc[j, 1] * dt, wc[j, 2] * dt, e2)
        _k_qmul(e1, jq[j], t)
        _k_qmul(t, e2, jq[j])
        _k_rot_predict(jP[j], wc[j], dt, q_att[j], q_bias)


@njit(cache=True, error_model="numpy")
def _k_joint_innovation(jq, jP, enc, se2, sl2, Rm, y, S, Si, nis):
    """Encoder DCMs Rm = Rx(phi) Ry(theta), innovations y = vee(R_hat^T Rm), their covariance S and
    inverse Si, NIS (inf where S is singular)."""
    D, Ch = np.empty((3, 3)), np.empty((3, 3))
    for j in range(jq.shape[0]):
        phi, theta = enc[2 * j], enc[2 * j + 1]
        cp, sp, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        R = Rm[j]
        R[0, 0], R[0, 1], R[0, 2] = ct, 0.0, st
        R[1, 0], R[1, 1], R[1, 2] = sp * st, cp, -(sp * ct)
        R[2, 0], R[2, 1], R[2, 2] = -(cp * st), sp, cp * ct
        _k_dcm(jq[j], Ch)
        for a in range(3):
            for b in range(3):
                D[a, b] = Ch[0, a] * R[0, b] + Ch[1, a] * R[1, b] + Ch[2, a] * R[2, b]
        y[j, 0] = 0.5 * (D[2, 1] - D[1, 2])
        y[j, 1] = 0.5 * (D[0, 2] - D[2, 0])
        y[j, 2] = 0.5 * (D[1, 0] - D[0, 1])
        for a in range(3):
            for b in range(3):
                S[j, a, b] = jP[j, a, b]
        S[j, 0, 0] += se2 * ct * ct + sl2 * st * st
        S[j, 2, 2] += se2 * st * st + sl2 * ct * ct
        S[j, 0, 2] += (se2 - sl2) * ct * st
        S[j, 2, 0] += (se2 - sl2) * ct * st
        S[j, 1, 1] += se2
        if _k_inv(S[j], Si[j]):
            v = 0.0
            for a in range(3):
                for b in range(3):
                    v += y[j, a] * Si[j, a, b] * y[j, b]
            nis[j] = v
        else:
            nis[j] = np.inf
            Si[j, :, :] = 0.0


@njit(cache=True, error_model="numpy")
def _k_joint_update(jq, jb, jP, y, S, Si, accept):
    """Accepted joints: K = P[:, :3] S^-1, x = K y, P -= K S K^T, R_hat <- R_hat exp(dx), b += db;
    every joint quaternion re-normalised."""
    e, t = np.empty(4), np.empty(4)
    for j in range(jq.shape[0]):
        if accept[j]:
            P = jP[j]
            K = np.zeros((6, 3))
            for a in range(6):
                for b in range(3):
                    K[a, b] = P[a, 0] * Si[j, 0, b] + P[a, 1] * Si[j, 1, b] + P[a, 2] * Si[j, 2, b]
            dx = K @ y[j]
            P[:, :] = P - (K @ S[j]) @ K.T
            _k_sym(P)
            _k_qexp(dx[0], dx[1], dx[2], e)
            _k_qmul(jq[j], e, t)
            jq[j] = t
            jb[j, 0] += dx[3]
            jb[j, 1] += dx[4]
            jb[j, 2] += dx[5]
        q = jq[j]
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        q[0] /= n
        q[1] /= n
        q[2] /= n
        q[3] /= n


@njit(cache=True, error_model="numpy")
def _k_chain(jq, jready, order, slot, parent, root, A, ok):
    """A_k = A_parent R_j from the root out (R_j the joint DCMs); ok: whole chain initialised."""
    for a in range(3):
        for b in range(3):
            A[root, a, b] = 1.0 if a == b else 0.0
    ok[root] = True
    R = np.empty((3, 3))
    for k in order:
        j = slot[k]
        p = parent[j]
        _k_dcm(jq[j], R)
        for a in range(3):
            for b in range(3):
                A[k, a, b] = A[p, a, 0] * R[0, b] + A[p, a, 1] * R[1, b] + A[p, a, 2] * R[2, b]
        ok[k] = ok[p] and jready[j]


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
def _k_gate(rows, nis, gate_value, lowpass, test_ratio, nis_lp, reject, passes, fault, limit, per_row,
            reset_t, t_s, ok, div):
    """_Monitor.gate on arrays, in place (see there); ok, div: outputs. Returns the divergence (one bool)."""
    n = rows.shape[0]
    for i in range(n):
        ok[i] = False
        div[i] = False
        if rows[i]:
            v = nis[i] if math.isfinite(nis[i]) else 1e12
            r = v / gate_value
            test_ratio[i] = r
            nis_lp[i] += lowpass * (v - nis_lp[i])
            if r < 1.0:
                ok[i] = True
                reject[i] = 0
                passes[i] += 1
            else:
                reject[i] += 1
                passes[i] = 0
    if per_row:
        for i in range(n):
            if rows[i] and reject[i] >= limit:
                div[i] = True
                reject[i] = 0
                reset_t[i] = t_s
        return False
    any_row, every = False, True
    for i in range(n):
        if reject[i] >= limit:
            fault[i] = True
        if passes[i] >= limit:
            fault[i] = False
        if rows[i]:
            any_row = True
            if reject[i] < limit:
                every = False
    diverged = any_row and every
    if diverged:
        for i in range(n):
            if rows[i]:
                fault[i] = False
                reject[i] = 0
    for i in range(n):
        ok[i] = ok[i] and not fault[i]
    return diverged


# --------------------------------------------------------------------------- monitoring
class _Monitor:
    """Staleness, flat-line and innovation-gate bookkeeping of one sensor kind over its rows."""

    def __init__(self, rows: int, rate_hz: float, dof: int, stale_periods: int,
                 frozen_samples: int, reject_samples: int, step_s: float):
        self.stale_s = stale_periods / rate_hz + 0.5 * step_s
        self.gate_value = float(chi2.ppf(GATE_PROBABILITY, dof)) if dof else math.inf
        self.frozen_samples = frozen_samples
        self.limit = reject_samples
        self.rows = rows
        self.reset()

    def reset(self) -> None:
        n = self.rows
        self.last_t = np.full(n, -np.inf)
        self.prev: list[tuple | None] = [None] * n
        self.flat = np.zeros(n, dtype=np.int64)
        self.new = np.zeros(n, dtype=bool)
        self.reject = np.zeros(n, dtype=np.int64)
        self.passes = np.zeros(n, dtype=np.int64)
        self.fault = np.zeros(n, dtype=bool)
        self.used = np.zeros(n, dtype=bool)
        self.test_ratio = np.zeros(n)
        self.nis = np.zeros(n)
        self.reset_t = np.full(n, -np.inf)
        self.failed_updates = 0
        self._fresh_t, self._fresh_v = None, None

    def observe(self, row: int, t_s: float, value: tuple, sigma: float) -> None:
        """Record a sample (tuple of floats); a repeat if every component moved by < FLAT_FRACTION sigma."""
        limit = FLAT_FRACTION * sigma
        prev = self.prev[row]
        flat = sigma > 0.0 and prev is not None
        if flat:
            for a, b in zip(value, prev):
                if not abs(a - b) < limit:
                    flat = False
                    break
        if flat:
            self.flat[row] += 1
        else:
            self.flat[row] = 0
        self.prev[row] = value
        self.last_t[row] = t_s
        self.new[row] = True
        self._fresh_t = None

    def fresh(self, t_s: float) -> np.ndarray:
        """Rows with a sample within stale_s of t_s (cached until the next sample or another t_s; the
        array is shared: never modify it)."""
        if t_s != self._fresh_t:
            self._fresh_v = t_s - self.last_t <= self.stale_s
            self._fresh_t = t_s
        return self._fresh_v

    @property
    def frozen(self) -> np.ndarray:
        return self.flat >= self.frozen_samples

    def candidates(self, t_s: float) -> np.ndarray:
        """Rows with a new, fresh, not frozen sample (faulted rows included, to let them recover)."""
        return self.new & self.fresh(t_s) & ~self.frozen

    def gate(self, rows: np.ndarray, nis: np.ndarray, per_row: bool = False, t_s: float = 0.0):
        """Test the NIS of ``rows``; returns (rows to fuse, divergence). Divergence: every candidate has
        failed ``limit`` times in a row (one bool), or with ``per_row`` each row on its own (mask; its
        time is kept in ``reset_t``)."""
        # A non-finite NIS (degenerate innovation) counts as 1e12: it fails, and stays finite. Rows pass
        # with NIS / gate < 1; reject / passes count failures / passes in a row; without per_row, a row
        # latches a fault at ``limit`` rejections and clears it at ``limit`` passes (_k_gate).
        ok, div = np.empty(self.rows, dtype=bool), np.empty(self.rows, dtype=bool)
        diverged = _k_gate(np.ascontiguousarray(rows, dtype=np.bool_), np.asarray(nis, dtype=np.float64),
                           self.gate_value, NIS_LOWPASS, self.test_ratio, self.nis, self.reject, self.passes,
                           self.fault, self.limit, per_row, self.reset_t, float(t_s), ok, div)
        if per_row:
            return ok, div
        return ok, bool(diverged)

    def fail(self, rows: np.ndarray) -> None:
        """A fused update of ``rows`` could not be computed (singular innovation covariance, non-finite
        result): it was skipped; the rows are not used and latch a fault at once (cleared by ``limit``
        passes, as a gate fault); ``failed_updates`` counts such updates."""
        self.failed_updates += 1
        self.used[rows] = False
        self.fault[rows] = True
        self.reject[rows] = self.limit
        self.passes[rows] = 0

    def health(self, t_s: float) -> SensorHealth:
        # one read-only copy per dtype; the fields are views of it (read-only too, and they cannot be
        # made writeable)
        b = np.array((self.fresh(t_s), self.frozen, self.fault, self.used))
        f = np.array((self.test_ratio, self.nis))
        b.flags.writeable = False
        f.flags.writeable = False
        return SensorHealth(b[0], b[1], b[2], b[3], f[0], f[1])


# --------------------------------------------------------------------------- estimator
class Estimator:
    """Attitude of every aircraft and navigation of the formation from typed sensor samples.

    ``Estimator(airframe, rate_hz)``: ``push(sample)`` any :data:`autopilot.messages.Sample` as it
    arrives, ``step(t_s)`` once per control period (``rate_hz``) -> :class:`Estimate`, ``reset()``.
    ``origin``: NED origin (lat_rad, lon_rad, alt_m); None takes the first GPS fix.
    ``mag_declination_rad``: assumed declination of the earth field (magnetic north east of true north).
    See the module docstring for the filters and the monitoring parameters.
    """

    def __init__(self, airframe: Airframe, rate_hz: float = 100.0, origin: tuple[float, float, float] | None = None,
                 mag_declination_rad: float = 0.0, stale_periods: int = 3, frozen_samples: int = 10,
                 reject_samples: int = 20, gyro_bias_limit_rad_s: float = math.radians(0.2)):
        af = airframe
        s = af.sensors
        self.n = n = af.n
        self.root = r = af.root_index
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
        self._slot = {int(c): j for j, c in enumerate(self._child)}
        self._chain_order = [k for k in range(r - 1, -1, -1)] + [k for k in range(r + 1, n)]
        self._joints = n - 1
        self._H_gps = np.hstack([np.eye(6), np.zeros((6, 3))])
        self._adjacent = [np.flatnonzero((self._child == k) | (self._parent == k)) for k in range(n)]
        self._order_arr = np.array(self._chain_order, dtype=np.int64)
        self._slot_arr = np.full(n, -1, dtype=np.int64)
        self._slot_arr[self._child] = np.arange(n - 1)

        # Sensor noise (1 sigma per sample) and rates from the airframe.
        self._dt_imu = 1.0 / s.imu_rate_hz
        self._sg = s.gyro_noise_rad_s
        self._sbw_root = ROOT_BIAS_WALK_FACTOR * s.gyro_bias_walk_rad_s_per_sqrt_s
        self._sbw_joint = JOINT_BIAS_WALK_FACTOR * s.gyro_bias_walk_rad_s_per_sqrt_s
        self._sa = s.accel_noise_m_s2
        self._sm = s.mag_noise_gauss
        self._sh = s.baro_noise_m
        self._sv = s.airspeed_noise_m_s
        self._sgp, self._sgv = s.gps_position_noise_m, s.gps_velocity_noise_m_s
        self._gps_period_s = 1.0 / s.gps_rate_hz
        self._se = ENCODER_NOISE_FACTOR * s.encoder_resolution_rad / math.sqrt(12.0)
        mon = dict(stale_periods=stale_periods, frozen_samples=frozen_samples, reject_samples=reject_samples,
                   step_s=self._step_s)
        self._mon = {
            "gyro": _Monitor(n, s.imu_rate_hz, 0, **mon),
            "accel": _Monitor(n, s.imu_rate_hz, 3, **mon),
            "mag": _Monitor(n, s.mag_rate_hz, 1, **mon),
            "baro": _Monitor(n, s.baro_rate_hz, 1, **mon),
            "airspeed": _Monitor(n, s.airspeed_rate_hz, 1, **mon),
            "gps": _Monitor(n, s.gps_rate_hz, 6, **mon),
            "encoder": _Monitor(n - 1, s.encoder_rate_hz, 3, **mon),
        }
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
        att = ExtendedKalmanFilter(dim_x=6, dim_z=3)
        att.x = np.zeros(6)
        self._att = att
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
        nav = ExtendedKalmanFilter(dim_x=9, dim_z=6)
        nav.x = np.zeros(9)
        self._nav = nav
        self._nav_ready = False
        self._sideslip_t = -np.inf
        self._C = np.tile(np.eye(3), (n, 1, 1))
        self._A = np.tile(np.eye(3), (n, 1, 1))

    def push(self, sample: Sample) -> None:
        """Accept one typed sample (messages module); non-finite values count as missing."""
        handler = self._handlers.get(type(sample))
        if handler is None:
            raise TypeError(f"not an estimator sample: {type(sample).__name__}")
        handler(sample)

    def step(self, t_s: float) -> Estimate:
        """Advance every filter to ``t_s`` (s), fuse the samples pushed since the last step, publish."""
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
        return self._publish(t, omega)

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
            if value is not None:
                v = tuple(map(float, value))
                if len(v) == 3 and isfinite(v[0]) and isfinite(v[1]) and isfinite(v[2]):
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

    # ------------------------------------------------------------------ attitude
    def _rates(self, t: float):
        """Bias-corrected body rates (N,3); rows without a usable gyro take a neighbour's, rotated."""
        m = self._mon["gyro"]
        ok = m.fresh(t) & ~m.frozen
        m.used[:] = ok
        bias = np.empty((self.n, 3))
        bias[self.root] = self._b
        bias[self._child] = self._jb
        omega = self._gyro - bias
        sub = ~ok
        if sub.any() and ok.any():
            good = np.flatnonzero(ok)
            for k in np.flatnonzero(sub):
                j = good[np.argmin(np.abs(good - k))]
                omega[k] = self._A[k].T @ self._A[j] @ omega[j]
        elif not ok.any():
            omega[:] = 0.0
        return omega, sub

    def _joint_step(self, t: float, dt: float, omega: np.ndarray, sub: np.ndarray) -> None:
        """Predict every initialised joint filter with both gyros; fuse the encoders."""
        J = self._joints
        if J == 0:
            return
        c, p = self._child, self._parent
        ready = self._jready
        if ready.any():
            q_att = 2.0 * self._sg ** 2 * self._dt_imu * dt + (sub[c] | sub[p]) * (SUBSTITUTE_RATE_STD_RAD_S * dt) ** 2
            _k_joint_predict(self._jq, self._jP, omega[c], omega[p], dt, q_att, self._sbw_joint ** 2 * dt)
        m = self._mon["encoder"]
        blamed = t - self._blame_t < FAULT_HOLD_S
        m.fault = (t - m.reset_t < FAULT_HOLD_S) & ~blamed[c] & ~blamed[p]
        new = m.new.copy()
        if not new.any():
            return
        Rm, y, S, Si, nis = self._jw
        _k_joint_innovation(self._jq, self._jP, self._enc, self._se ** 2, JOINT_LOCK_STD_RAD ** 2, Rm, y, S, Si, nis)
        init = new & ~ready
        if init.any():
            self._jq[init] = [_quat_from_dcm(R) for R in Rm[init]]
            self._jb[init] = 0.0
            self._jP[init] = np.diag([self._se ** 2] * 3 + [GYRO_BIAS_INIT_STD_RAD_S ** 2] * 3)
            self._jready |= init
        rows = new & ready & ~init
        if not rows.any():
            return
        # (_k_joint_innovation, from the covariance before any (re-)initialisation of this step, as
        # before: R = se^2 (s s^T + e_y e_y^T) + sl^2 n n^T, s = (c, 0, s_th), n = (-s_th, 0, c))
        # Every joint is its own kind: a persistent failure resets that joint (gyro and encoder disagree)
        # and re-opens the child's bias, which a gyro bias step then re-learns quickly.
        accept, diverged = m.gate(rows, nis, per_row=True, t_s=t)
        for j in np.flatnonzero(diverged):
            self._jq[j] = _quat_from_dcm(Rm[j])
            self._jP[j] = np.diag([self._se ** 2] * 3 + [GYRO_BIAS_INIT_STD_RAD_S ** 2] * 3)
        if diverged.any():
            self._blame(t, m.reset_t)
        m.used |= accept
        if not accept.any():
            return
        _k_joint_update(self._jq, self._jb, self._jP, y, S, Si, accept)

    def _blame(self, t: float, reset_t: np.ndarray) -> None:
        """Attribute joint resets: an aircraft whose every joint was reset within FAULT_WINDOW_S has a
        gyro fault (a leaf: when its parent's other joints are consistent)."""
        recent = t - reset_t < FAULT_WINDOW_S
        for k, adj in enumerate(self._adjacent):
            if not adj.size or not recent[adj].all() or t - self._blame_t[k] < FAULT_WINDOW_S:
                continue
            if adj.size == 1:
                p = self._parent[adj[0]]
                if recent[np.setdiff1d(self._adjacent[p], adj)].any():
                    continue
            self._blame_t[k] = t

    def _recenter_biases(self, t: float, dt: float) -> None:
        """Root gyro bias steps. The joint filters see only relative biases r_c = b_c - A_c^T b_r; a step
        of the root bias makes every child absorb it, r_c -> r_c - A_c^T db. When most children's
        A_c (r_c - r_ref,c) agree on one shift s (|s| > ROOT_SHIFT_RAD_S), it is the root's: b_r -= s,
        b_c -= A_c^T s (r unchanged), the root attitude and bias covariances are re-opened. r_ref follows
        r with ROOT_SHIFT_TAU_S otherwise."""
        J = self._joints
        if J < 2 or not (self._jready.all() and self._att_ready):
            return
        Ac = self._A[self._child]
        r = self._jb - np.einsum("jba,b->ja", Ac, self._b)
        if self._r_ref is None or t - self._att_t0 < ROOT_SHIFT_WARMUP_S:  # biases still converging
            self._r_ref = r
            return
        shift = np.einsum("jab,jb->ja", Ac, r - self._r_ref)
        s = np.median(shift, axis=0)
        size = float(np.linalg.norm(s))
        agree = np.linalg.norm(shift - s, axis=1) < 0.5 * size
        if size > ROOT_SHIFT_RAD_S and agree.sum() >= max(2, math.ceil(2 * J / 3)):
            self._b = self._b - s
            self._jb -= np.einsum("jba,b->ja", Ac, s)
            P = self._att.P
            P[:3, :3] += (size * FAULT_WINDOW_S) ** 2 * _E3
            P[3:, :] = P[:, 3:] = 0.0
            P[3:, 3:] = GYRO_BIAS_INIT_STD_RAD_S ** 2 * _E3
            self._blame_t[self.root] = t
            self._r_ref = r
        else:
            self._r_ref = self._r_ref + min(dt / ROOT_SHIFT_TAU_S, 1.0) * (r - self._r_ref)

    def _chain(self):
        """Root-relative DCMs A_k = C_r^T C_k (N,3,3), products of the joint DCMs from the root out, and
        the aircraft whose whole joint chain to the root is initialised (N,)."""
        A = np.empty((self.n, 3, 3))
        ok = np.zeros(self.n, dtype=bool)
        _k_chain(self._jq, self._jready, self._order_arr, self._slot_arr, self._parent, self.root, A, ok)
        return A, ok

    def _set_q(self, q) -> None:
        """Set the root quaternion (normalised) and its DCM."""
        self._q = q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        self._Cr = _dcm1(self._q)

    def _dcm_root(self) -> np.ndarray:
        return self._Cr

    def _gravity(self) -> float:
        return _gravity_m_s2(self._altitude_guess())

    def _attitude_init(self, t: float) -> None:
        """Tilt from the root accelerometer, heading from the mean tilt-compensated field of all aircraft."""
        ok = self._ok
        acc = self._mon["accel"]
        if not (acc.fresh(t) & ~acc.frozen)[self.root]:
            return
        f = self._accel[self.root]
        phi, theta = math.atan2(-f[1], -f[2]), math.atan2(f[0], math.hypot(f[1], f[2]))
        mag = self._mon["mag"]
        mrows = mag.fresh(t) & ~mag.frozen & ok
        if not mrows.any() and t - self._t_start < MAG_INIT_WAIT_S:
            return
        C0 = _euler_dcm(phi, theta, 0.0)
        psi = 0.0
        if mrows.any():
            m_l = np.einsum("ab,kbc,kc->ka", C0, self._A[mrows], self._mag[mrows])
            psi = float(_wrap(self._declination - np.arctan2(m_l[:, 1], m_l[:, 0]).mean()))
        self._set_q(_quat_from_dcm(_euler_dcm(phi, theta, psi)))
        self._att.x = np.zeros(6)
        yaw_std = math.radians(5.0) if mrows.any() else math.pi
        self._att.P = np.diag([math.radians(2.0) ** 2] * 2 + [yaw_std ** 2] + [GYRO_BIAS_INIT_STD_RAD_S ** 2] * 3)
        self._heading_known = bool(mrows.any())
        self._att_ready = True
        self._att_t0 = t

    def _attitude_step(self, t: float, dt: float, omega: np.ndarray, sub: np.ndarray) -> None:
        att, r = self._att, self.root
        w = omega[r]
        self._set_q(_qmul1(self._q, _qexp1(w * dt)))
        q_att = self._sg ** 2 * self._dt_imu * dt + (SUBSTITUTE_RATE_STD_RAD_S * dt) ** 2 * float(sub[r])
        # filterpy's predict with F = [[I - [w dt x], -I dt], [0, I]], Q = diag(q_att, walk); the error
        # state x is zero between updates (reset by every injection), so F x = 0 stays.
        _k_rot_predict(att.P, w, dt, q_att, self._sbw_root ** 2 * dt)
        ok = self._ok
        if t - self._v_t > SOURCE_HOLD_S:
            self._vdot = 0.0
        self._accel_update(t, ok)
        mag = self._mon["mag"]
        if (mag.fresh(t) & ~mag.frozen & ~mag.fault & ok).any():
            self._mag_update(t, ok)
        else:
            self._course_update(t)
        # A gyro is faulty when its bias is beyond the limit with confidence (2 sigma of the error norm;
        # a child's absolute bias carries the root's uncertainty too).
        bias, var = np.empty((self.n, 3)), np.empty(self.n)
        bias[r], var[r] = self._b, np.trace(att.P[3:, 3:])
        bias[self._child] = self._jb
        var[self._child] = np.trace(self._jP[:, 3:, 3:], axis1=1, axis2=2) + var[r]
        beyond = np.linalg.norm(bias, axis=1) - 2.0 * np.sqrt(np.abs(var)) > self._bias_limit
        self._mon["gyro"].fault = beyond | (t - self._blame_t < FAULT_HOLD_S)

    def _inject(self) -> None:
        """Move the error state into the nominal quaternion and bias; reset it to zero. The children's
        biases are estimated relative to the root's (joint filters), so they move with it: b_c += A_c^T db."""
        dx = self._att.x
        self._set_q(_qmul1(self._q, _qexp1(dx[:3])))
        self._b = self._b + dx[3:]
        if self._joints:
            self._jb += np.einsum("jba,b->ja", self._A[self._child], dx[3:])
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
        a_ned, use_a_ned = self._gps_acceleration(t)
        _k_accel_innovation(C, self._gravity(), v_air, self._w_lp[self.root], self._vdot, MIN_AIRSPEED_M_S,
                            a_ned, use_a_ned,
                            self._A, self._accel, self._att.P, rows, a, r0, self._acc_power, y, r_k, nis, H)
        accept, diverged = acc.gate(rows, nis)
        if diverged:  # tilt lost: restart the attitude
            self._att_ready = False
            return
        if accept.any():
            acc.used |= accept
            w = 1.0 / r_k[accept]
            z = (w[:, None] * y[accept]).sum(axis=0) / w.sum()
            if self._att_update(z, H, _E3 / w.sum(), acc, accept):
                self._inject()

    def _att_update(self, z, H, R, mon: "_Monitor", rows: np.ndarray) -> bool:
        """filterpy's EKF update of the root attitude filter with h(x) = H x (x = 0 between updates, so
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
            phi, theta, psi = _euler(C)
            self._set_q(_quat_from_dcm(_euler_dcm(phi, theta, psi - float(z[rows].mean()))))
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
        if y ** 2 / (H @ self._att.P @ H.T + R)[0, 0] > _GATE_1DOF and self._heading_known:
            return
        if not _filterpy_update(self._att, np.array([y]), H, lambda x: H @ x, R):
            self._att.x = np.zeros(6)
            return
        self._inject()
        self._course_t = t
        self._heading_known = True

    # ------------------------------------------------------------------ navigation
    def _offsets(self, omega: np.ndarray):
        """Position (N,3) m and velocity (N,3) m/s of every CG relative to the root CG, NED."""
        # d_j = C_p r_PJ - C_c r_CJ, e_j = C_p (w_p x r_PJ) - C_c (w_c x r_CJ), summed from the root out
        dp = np.zeros((self.n, 3))
        dv = np.zeros((self.n, 3))
        if self._joints:
            _k_offsets(self._C, omega, self._child, self._parent, self._r_pj, self._r_cj, self.root, dp, dv)
        return dp, dv

    def _gps_acceleration(self, t: float) -> tuple[np.ndarray, bool]:
        """The inertial acceleration (NED, m/s^2) of the formation from the GPS velocities, and whether
        there is one: the mean low-passed derivative of the usable receivers whose derivative has run for
        GPS_ACCEL_SETTLE_S (their lever-arm accelerations, w' x r + w x (w x r), are mm/s^2 and left out)."""
        rows = self._gps_usable(t) & (self._gps_a_n * self._gps_period_s >= GPS_ACCEL_SETTLE_S) \
            & (t - self._gps_t <= GPS_ACCEL_MAX_GAP_S)
        if not rows.any():
            return _ZERO3, False
        return self._gps_a[rows].mean(axis=0), True

    def _gps_usable(self, t: float) -> np.ndarray:
        m = self._mon["gps"]
        return m.fresh(t) & ~m.frozen & ~m.fault

    def _pitot_airspeeds(self) -> np.ndarray:
        """True airspeed (N,) m/s of every pitot: V = sign(q) sqrt(2 |q| / rho)."""
        p, T = self._pressure, self._temperature
        own = (p > 0.0) & (T > 0.0)
        rho = np.where(own, p / (R_AIR * np.where(own, T, 1.0)), 1.0)
        if not own.all():
            rho[~own] = density_kg_m3(self._altitude_guess())
        return np.sign(self._diff) * np.sqrt(2.0 * np.abs(self._diff) / rho)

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
        good = acc.fresh(t) & ~acc.frozen & ~acc.fault
        if good[self.root]:
            f = self._accel[self.root]
        elif good.any():
            f = np.einsum("kab,kb->a", self._A[good], self._accel[good]) / good.sum()
        else:
            f = -C.T @ np.array([0.0, 0.0, self._gravity()])
        a = C @ f + np.array([0.0, 0.0, self._gravity()])
        # filterpy's predict(u=a) with F = [[I, I dt, 0], [0, I, 0], [0, 0, I]], B = [I dt^2/2; I dt; 0],
        # Q = diag of the walks (_k_nav_predict)
        _k_nav_predict(nav.x, nav.P, a, dt, NAV_POSITION_WALK_M_SQRT_S ** 2 * dt, NAV_VELOCITY_WALK_M_S_SQRT_S ** 2 * dt,
                       WIND_WALK_M_S_SQRT_S ** 2 * dt, BARO_OFFSET_WALK_M_SQRT_S ** 2 * dt)
        self._gps_update(t, dp, dv)
        self._baro_update(t, dp)
        self._airspeed_update(t, dv)
        air = self._mon["airspeed"]
        if not (air.fresh(t) & ~air.frozen & ~air.fault).any() and self._gps_usable(t).any():
            x = nav.x  # no pitot: Vdot from the GPS-aided |v - w| (its high-frequency part is accelerometer)
            self._track_airspeed_rate(t, float(np.linalg.norm(x[3:6] - [x[6], x[7], 0.0])))
        if self._mon["mag"].used.any() or t - self._mag_t < SOURCE_HOLD_S:
            self._sideslip_update(t, C)

    def _nav_init(self, t: float, dp, dv) -> None:
        """Start from the GPS fixes (reduced to the root), wind from pitot and heading, baro offset."""
        gps = self._mon["gps"]
        rows = gps.fresh(t) & ~gps.frozen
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
            if not _filterpy_update(nav, z[accept].mean(axis=0), self._H_gps, lambda x: self._H_gps @ x,
                                    R1 / accept.sum()):
                gps.fail(accept)

    def _gps_differentiate(self, rows: np.ndarray) -> None:
        """Advance the velocity derivative of the receivers whose new fix passed its gate (a glitch that
        fails it never reaches the accelerometer update): a_k' = (a_raw - a_k) / tau, a_raw = (v - v_prev) / dt;
        a gap longer than GPS_ACCEL_MAX_GAP_S restarts it."""
        for k in np.flatnonzero(rows):
            t, v = self._gps_fix_t[k], self._gps_v[k]
            dt = t - self._gps_t[k]
            if dt <= 0.0:
                continue
            if dt <= GPS_ACCEL_MAX_GAP_S:
                self._gps_a[k] += min(dt / GPS_ACCEL_TAU_S, 1.0) * ((v - self._gps_v_ok[k]) / dt - self._gps_a[k])
                self._gps_a_n[k] += 1
            else:
                self._gps_a[k], self._gps_a_n[k] = 0.0, 0
            self._gps_t[k], self._gps_v_ok[k] = t, v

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
        S = (H @ nav.P @ H.T)[0, 0] + self._sh ** 2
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
        x = nav.x
        w3 = np.array([x[6], x[7], 0.0])
        v_air = x[3:6] + dv - w3
        V_hat = np.linalg.norm(v_air, axis=1)
        Vr = V_hat[self.root]
        if Vr < MIN_AIRSPEED_M_S:
            return
        u = v_air[self.root] / Vr
        usable = rows & ~air.fault
        if usable.any():  # the root's (else the mean) pitot airspeed feeds Vdot of the accelerometer model
            v_src = V[self.root] if usable[self.root] else (V - (V_hat - Vr))[usable].mean()
            self._track_airspeed_rate(t, float(v_src))
        H = np.zeros((1, 9))
        H[0, 3:6] = u
        H[0, 6:8] = -u[:2]
        S = (H @ nav.P @ H.T)[0, 0] + self._sv ** 2
        accept, diverged = air.gate(rows, (V - V_hat) ** 2 / S)
        if diverged:  # wind lost: re-open it
            nav.P[6:8, :] = 0.0
            nav.P[:, 6:8] = 0.0
            nav.P[6:8, 6:8] = WIND_INIT_STD_M_S ** 2 * np.eye(2)
            return
        if accept.any():
            air.used |= accept
            z = float((V - (V_hat - Vr))[accept].mean())
            x = nav.x
            self._nav_update(np.array([z]) - np.array([np.linalg.norm(x[3:6] - [x[6], x[7], 0.0])]), H,
                             np.array([[self._sv ** 2 / accept.sum()]]), air, accept)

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
        yaw_var = float((C @ self._att.P[:3, :3] @ C.T)[2, 2])
        R = np.array([[V ** 2 * (SIDESLIP_STD_RAD ** 2 + yaw_var)]])
        y = -float(e_y @ v_air)
        if y ** 2 / ((H @ nav.P @ H.T)[0, 0] + R[0, 0]) > _GATE_1DOF:
            return
        self._nav_update(np.array([0.0]) - H @ nav.x, H, R, None, None)

    def _nav_update(self, y, H, R, mon: "_Monitor | None", rows) -> bool:
        """filterpy's EKF update of the navigation filter with the residual y = z - h(x) given, written
        out for the hot path (_k_ekf_update, same equations, Joseph form). An update that cannot be
        computed is skipped and faults the rows that fed it."""
        if _k_ekf_update(self._nav.x, self._nav.P, H, R, y):
            return True
        if mon is not None:
            mon.fail(rows)
        return False

    # ------------------------------------------------------------------ health and output
    def _check_finite(self) -> None:
        """Re-initialise any filter whose state or covariance is no longer finite (a sum is non-finite
        exactly when an element is, short of overflow)."""
        if not math.isfinite(self._jq.sum() + self._jb.sum() + self._jP.sum()):
            self._jq = np.tile([1.0, 0.0, 0.0, 0.0], (self._joints, 1))
            self._jb[:] = 0.0
            self._jP[:] = 0.0
            self._jready[:] = False
            self._att_ready = False
        if not math.isfinite(self._q.sum() + self._b.sum() + self._att.P.sum()):
            self._set_q(np.array([1.0, 0.0, 0.0, 0.0]))
            self._b = np.zeros(3)
            self._att.x, self._att.P = np.zeros(6), np.eye(6)
            self._att_ready = False
        if not math.isfinite(self._nav.x.sum() + self._nav.P.sum()):
            self._nav.x, self._nav.P = np.zeros(9), np.eye(9)
            self._nav_ready = False

    def _publish(self, t: float, omega: np.ndarray) -> Estimate:
        C = self._C if self._att_ready else np.tile(np.eye(3), (self.n, 1, 1))
        bias = np.empty((self.n, 3))
        bias[self.root] = self._b
        bias[self._child] = self._jb
        Cr = C[self.root]
        Pa = self._att.P[:3, :3]
        yaw_var = float((Cr @ Pa @ Cr.T)[2, 2])
        att_std = np.sqrt(np.abs([Pa[0, 0], Pa[1, 1], yaw_var]))
        att_valid = self._att_ready and max(att_std[0], att_std[1]) < ATTITUDE_VALID_STD_RAD
        heading_valid = att_valid and self._heading_known and att_std[2] < HEADING_VALID_STD_RAD
        heading = float(_euler(Cr)[2])
        t_mag, t_course = t - self._mag_t, t - self._course_t
        heading_source = "mag" if t_mag < SOURCE_HOLD_S else "gps_course" if t_course < SOURCE_HOLD_S else "gyro"

        nav_ok = self._nav_ready
        x = self._nav.x if nav_ok else np.zeros(9)
        Pd = np.sqrt(np.abs(np.diag(self._nav.P))) if nav_ok else np.full(9, 1e6)
        gps_ok = self._gps_usable(t).any()
        air_ok = (self._mon["airspeed"].fresh(t) & ~self._mon["airspeed"].frozen & ~self._mon["airspeed"].fault).any()
        baro_ok = (self._mon["baro"].fresh(t) & ~self._mon["baro"].frozen & ~self._mon["baro"].fault).any()
        origin = self._origin if self._origin is not None else (0.0, 0.0, 0.0)
        pos, vel = x[0:3], x[3:6]
        wind = np.array([x[6], x[7], 0.0])
        if nav_ok:
            airspeed = float(np.linalg.norm(vel - wind))
            altitude = origin[2] - pos[2]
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
            lat, lon = origin[0] + pos[0] / north, origin[1] + pos[1] / east
        values = [heading, airspeed, altitude, lat, lon]
        finite = all(map(math.isfinite, values)) and np.all(np.isfinite(C)) and np.all(np.isfinite(x))
        clean = [v if math.isfinite(v) else 0.0 for v in values]
        return Estimate(
            t_s=t,
            euler_rad=_ro(_euler(C)),
            rates_body_rad_s=_ro(omega),
            gyro_bias_rad_s=_ro(bias),
            position_ned_m=_ro(pos),
            velocity_ned_m_s=_ro(vel),
            lat_rad=clean[3],
            lon_rad=clean[4],
            altitude_m=clean[2],
            heading_rad=clean[0],
            ground_course_rad=float(math.atan2(vel[1], vel[0])) if finite else 0.0,
            ground_speed_m_s=float(math.hypot(vel[0], vel[1])) if finite else 0.0,
            airspeed_m_s=clean[1],
            wind_ned_m_s=_ro(wind),
            origin_lat_rad=origin[0],
            origin_lon_rad=origin[1],
            origin_alt_m=origin[2],
            attitude_std_rad=_ro(att_std),
            position_std_m=_ro(Pd[0:3]),
            velocity_std_m_s=_ro(Pd[3:6]),
            wind_std_m_s=_ro(Pd[6:8]),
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
            health={name: m.health(t) for name, m in self._mon.items()},
        )
