"""Small kinematics of the estimator (docs/conventions.md): angle wrapping, the filters' state holder,
covariance helpers, and the compiled kernels of the quaternion and generic EKF arithmetic (numba, cached)
that the filters share. The rotation conversions and gravity are the contract's
(:mod:`autopilot.interface.frames`, :func:`autopilot.interface.atmosphere.gravity_m_s2`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3

_E3 = np.eye(3)
_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


# --------------------------------------------------------------------------- small kinematics
def _wrap(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class _Gaussian:
    """State ``x`` (n,) and covariance ``P`` (n, n) of one EKF (its arithmetic: the compiled kernels)."""

    __slots__ = ("x", "P")

    def __init__(self, n: int):
        self.x = np.zeros(n)
        self.P = np.eye(n)


def _sym(P: np.ndarray) -> np.ndarray:
    """Symmetric part (P + P^T) / 2 of a covariance (..., n, n); every filter's P is re-symmetrised after
    its predict and updates (_k_sym in the compiled kernels; why: docs/estimator-notes.md, F2)."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


# --------------------------------------------------------------------------- compiled kernels (generic)
# The per-step arithmetic of the filters, written out for the small fixed sizes (numba, cached): the
# same equations as the numpy / filterpy formulation they replaced (round-off aside), without the
# per-call overhead of many small numpy operations.
@njit(cache=True, inline="always", error_model="numpy")
def _k_qexp(vx, vy, vz, out):
    """out[:] = quaternion of the rotation vector (vx, vy, vz) rad; sin(a/2)/a as numpy's sinc gives it."""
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
    """The EKF update with the residual y = z - h(x) given, in place (filterpy's update, Joseph form):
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
def _k_quad(h, P):
    """h^T P h of a vector h (m,) and the leading m x m block of P: the H P H^T of a one-row H."""
    v = 0.0
    for i in range(h.shape[0]):
        for j in range(h.shape[0]):
            v += h[i] * P[i, j] * h[j]
    return v


@njit(cache=True, error_model="numpy")
def _k_sum(a):
    """Sum of every element of an array (in order)."""
    s = 0.0
    for v in a.flat:
        s += v
    return s

