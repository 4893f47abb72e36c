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


@njit(cache=True)
def dcm_to_quat(C) -> np.ndarray:
    """Quaternion (scalar first) of a body -> NED DCM (Shepperd's method)."""
    q = np.zeros(4)
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q[0] = 0.25 * s
        q[1] = (C[2, 1] - C[1, 2]) / s
        q[2] = (C[0, 2] - C[2, 0]) / s
        q[3] = (C[1, 0] - C[0, 1]) / s
    else:
        i = 0  # the first largest diagonal element
        if C[1, 1] > C[i, i]:
            i = 1
        if C[2, 2] > C[i, i]:
            i = 2
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + C[i, i] - C[j, j] - C[k, k])
        q[0] = (C[k, j] - C[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (C[j, i] + C[i, j]) / s
        q[1 + k] = (C[k, i] + C[i, k]) / s
    if q[0] < 0:
        for i in range(4):
            q[i] = -q[i]
    return q
