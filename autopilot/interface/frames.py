"""Frames and constants shared by the flight code and the plant (``docs/conventions.md``).

NED earth frame; body axes x forward, y right, z down; attitudes as DCMs body -> NED or unit quaternions
[q0, q1, q2, q3] (scalar first, body -> NED); 3-2-1 Euler angles roll phi, pitch theta, yaw psi (rad);
a joint's child -> parent rotation Rx(phi) Ry(theta) (relative roll, then relative pitch).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

G0_M_S2 = 9.80665
"""Standard gravity (m/s^2), along +z of NED."""


@njit(cache=True)
def quat_to_dcm(qt):
    """DCM body -> NED of the unit quaternion qt = [q0, q1, q2, q3] (scalar first)."""
    a, b, c, d = qt[0], qt[1], qt[2], qt[3]
    C = np.empty((3, 3))
    C[0, 0] = a * a + b * b - c * c - d * d
    C[0, 1] = 2.0 * (b * c - a * d)
    C[0, 2] = 2.0 * (b * d + a * c)
    C[1, 0] = 2.0 * (b * c + a * d)
    C[1, 1] = a * a - b * b + c * c - d * d
    C[1, 2] = 2.0 * (c * d - a * b)
    C[2, 0] = 2.0 * (b * d - a * c)
    C[2, 1] = 2.0 * (c * d + a * b)
    C[2, 2] = a * a - b * b - c * c + d * d
    return C


@njit(cache=True)
def joint_dcm(phi, theta):
    """Child -> parent DCM Rx(phi) @ Ry(theta)."""
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    R = np.empty((3, 3))
    R[0, 0] = ct
    R[0, 1] = 0.0
    R[0, 2] = st
    R[1, 0] = sp * st
    R[1, 1] = cp
    R[1, 2] = -sp * ct
    R[2, 0] = -cp * st
    R[2, 1] = sp
    R[2, 2] = cp * ct
    return R


def euler_321(C) -> np.ndarray:
    """3-2-1 Euler angles [roll phi, pitch theta, yaw psi] (rad) of DCM(s) body -> NED, shape (...,3)."""
    C = np.asarray(C, float)
    phi = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    theta = -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0))
    psi = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    return np.stack([phi, theta, psi], axis=-1)


def euler_to_quat(phi: float, theta: float, psi: float) -> np.ndarray:
    """Quaternion (scalar first, body -> NED) of 3-2-1 Euler angles roll phi, pitch theta, yaw psi (rad)."""
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def euler_to_dcm(phi: float, theta: float, psi: float) -> np.ndarray:
    """DCM body -> NED of 3-2-1 Euler angles roll phi, pitch theta, yaw psi (rad)."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cs, ss = math.cos(psi), math.sin(psi)
    return np.array([[ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss],
                     [ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs],
                     [-st, sf * ct, cf * ct]])


@njit(cache=True)
def dcm_to_quat(C) -> np.ndarray:
    """Unit quaternion (scalar first, q0 >= 0) of a body -> NED DCM: Shepperd's method, pivoting on the
    largest of the trace and the diagonal, then normalised (a DCM a little off orthonormal still gives a
    unit quaternion)."""
    t = C[0, 0] + C[1, 1] + C[2, 2]
    i, best = 0, t  # 0: the trace; 1..3: that diagonal element (the first largest)
    for a in range(3):
        if C[a, a] > best:
            i, best = a + 1, C[a, a]
    q = np.empty(4)
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + t)
        q[0] = w
        q[1] = (C[2, 1] - C[1, 2]) / (4.0 * w)
        q[2] = (C[0, 2] - C[2, 0]) / (4.0 * w)
        q[3] = (C[1, 0] - C[0, 1]) / (4.0 * w)
    else:
        j, k = (i % 3) + 1, ((i + 1) % 3) + 1
        r = 0.5 * math.sqrt(max(1.0 + 2.0 * C[i - 1, i - 1] - t, 1e-300))
        q[i] = r
        q[0] = (C[k - 1, j - 1] - C[j - 1, k - 1]) / (4.0 * r)
        q[j] = (C[j - 1, i - 1] + C[i - 1, j - 1]) / (4.0 * r)
        q[k] = (C[k - 1, i - 1] + C[i - 1, k - 1]) / (4.0 * r)
    n = math.sqrt(np.dot(q, q))  # np.dot as numpy's norm sums (the same bits as np.linalg.norm)
    if q[0] < 0.0:
        n = -n
    for a in range(4):
        q[a] = q[a] / n
    return q
