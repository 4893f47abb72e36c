"""The estimator's compiled kernels against independent plain-numpy (and scipy) statements of the same
equations on random inputs: the EKF update (Joseph form), the root quaternion propagation, the weighted
inertial acceleration, the pitot airspeeds, the gyro bias-limit test and the published Euler angles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from autopilot.estimation.attitude import (_k_child_bias_shift, _k_gyro_beyond, _k_rates, _k_rotate_root,
                                          _k_weighted_mean)
from autopilot.estimation.estimator import _k_publish
from autopilot.estimation.kinematics import _k_ekf_update, _k_quad, _k_sum
from autopilot.estimation.navigation import _k_accel_mean, _k_pitot
from autopilot.interface.atmosphere import R_AIR

RNG = np.random.default_rng(20261221)


def _spd(n: int) -> np.ndarray:
    M = RNG.normal(size=(n, n))
    return M @ M.T + 0.1 * np.eye(n)


def _dcms(n: int) -> np.ndarray:
    return Rotation.random(n, random_state=7).as_matrix()


@pytest.mark.parametrize("n,m", [(6, 1), (6, 3), (9, 1), (9, 6)])
def test_ekf_update_is_the_joseph_form(n, m):
    """x + K y and (I - K H) P (I - K H)^T + K R K^T with K = P H^T (H P H^T + R)^-1 (numpy.linalg)."""
    for _ in range(20):
        P, R = _spd(n), _spd(m)
        H, x, y = RNG.normal(size=(m, n)), RNG.normal(size=n), RNG.normal(size=m)
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        I_KH = np.eye(n) - K @ H
        P_ref = I_KH @ P @ I_KH.T + K @ R @ K.T
        xk, Pk = x.copy(), P.copy()
        assert _k_ekf_update(xk, Pk, H, R, y)
        np.testing.assert_allclose(xk, x + K @ y, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(Pk, 0.5 * (P_ref + P_ref.T), rtol=1e-9, atol=1e-12 * np.abs(P_ref).max())


def test_ekf_update_equals_filterpys():
    """The same update by filterpy's ExtendedKalmanFilter (an independent implementation: the estimator used
    it before its update was compiled), measurement z = H x + y so that its residual is y."""
    from filterpy.kalman import ExtendedKalmanFilter

    for n, m in ((6, 1), (6, 3), (9, 2)):
        P, R = _spd(n), _spd(m)
        H, x, y = RNG.normal(size=(m, n)), RNG.normal(size=n), RNG.normal(size=m)
        ekf = ExtendedKalmanFilter(dim_x=n, dim_z=m)
        ekf.x, ekf.P = x.copy(), P.copy()
        ekf.update(H @ x + y, HJacobian=lambda _x: H, Hx=lambda xx: H @ xx, R=R)
        xk, Pk = x.copy(), P.copy()
        assert _k_ekf_update(xk, Pk, H, R, y)
        np.testing.assert_allclose(xk, ekf.x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(Pk, 0.5 * (ekf.P + ekf.P.T), rtol=1e-9, atol=1e-12 * np.abs(ekf.P).max())


def test_ekf_update_refuses_a_singular_innovation():
    P, H = np.zeros((6, 6)), np.zeros((3, 6))
    x = RNG.normal(size=6)
    x0, P0 = x.copy(), P.copy()
    assert not _k_ekf_update(x, P, H, np.zeros((3, 3)), RNG.normal(size=3))
    assert np.array_equal(x, x0) and np.array_equal(P, P0)


def test_root_rotation_is_the_composed_rotation():
    """C(q (x) exp(v)) = C(q) C(v), C(v) the rotation of the rotation vector v (scipy), |q| = 1."""
    for v in list(RNG.normal(scale=0.3, size=(50, 3))) + [np.zeros(3), np.array([1e-14, 0.0, 0.0])]:
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        p, C = _k_rotate_root(q, v)
        ref = Rotation.from_quat(np.r_[q[1:], q[0]]).as_matrix() @ Rotation.from_rotvec(v).as_matrix()
        np.testing.assert_allclose(C, ref, atol=1e-13)
        assert abs(np.linalg.norm(p) - 1.0) < 1e-15


def test_accel_mean_and_bias_shift():
    n = 10
    A, C, f = _dcms(n), _dcms(1)[0], RNG.normal(size=(n, 3))
    power, rows = RNG.uniform(0.0, 2.0, n), RNG.uniform(size=n) < 0.7
    rows[0] = True
    out = np.zeros(3)
    assert _k_accel_mean(A, f, rows, 0.5, power, C, out)
    w = 1.0 / np.maximum(0.5, power[rows])
    ref = C @ (np.einsum("k,kab,kb->a", w, A[rows], f[rows]) / w.sum())
    np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-13)
    assert not _k_accel_mean(A, f, np.zeros(n, dtype=bool), 0.5, power, C, out)

    child = np.array([0, 1, 2, 3, 5, 6, 7, 8, 9])
    jb, db = RNG.normal(size=(9, 3)), RNG.normal(size=3)
    ref = jb + np.einsum("jba,b->ja", A[child], db)
    _k_child_bias_shift(jb, A, child, db)
    np.testing.assert_allclose(jb, ref, rtol=1e-14, atol=1e-15)


def test_pitot_airspeeds():
    """V = sign(q) sqrt(2 |q| / rho), rho = p / (R T) where the aircraft has both, else the given one."""
    p, T = RNG.uniform(5e4, 1e5, 8), RNG.uniform(220.0, 300.0, 8)
    p[2], T[5] = np.nan, -1.0
    q = RNG.normal(scale=200.0, size=8)
    q[3] = 0.0
    V = np.empty(8)
    assert _k_pitot(p, T, q, 1.1, V)
    own = np.isfinite(p) & (T > 0)
    rho = np.where(own, p / (R_AIR * T), 1.1)
    np.testing.assert_allclose(V, np.sign(q) * np.sqrt(2.0 * np.abs(q) / rho), rtol=1e-14)
    assert not _k_pitot(np.full(2, 9e4), np.full(2, 280.0), np.ones(2), math.nan, np.empty(2))


def test_gyro_bias_limit():
    n, root = 10, 4
    child = np.array([k for k in range(n) if k != root])
    b, jb = RNG.normal(scale=0.01, size=3), RNG.normal(scale=0.01, size=(9, 3))
    P, jP = _spd(6) * 1e-6, np.array([_spd(6) for _ in range(9)]) * 1e-6
    out = np.empty(n, dtype=bool)
    _k_gyro_beyond(b, P, jb, jP, child, root, 0.005, out)
    bias, var = np.empty((n, 3)), np.empty(n)
    bias[root], bias[child] = b, jb
    var[root] = np.trace(P[3:, 3:])
    var[child] = np.trace(jP[:, 3:, 3:], axis1=1, axis2=2) + var[root]
    assert np.array_equal(out, np.linalg.norm(bias, axis=1) - 2.0 * np.sqrt(var) > 0.005)


def test_published_arrays():
    """Euler angles 3-2-1 (phi = atan2(C21, C22), theta = -asin C20, psi = atan2(C10, C00)), rates, biases,
    yaw std sqrt(e_z^T C P C^T e_z), the formation yaw rate mean (A_k w_k)_z; non-finite entries 0."""
    n, root = 5, 2
    child = np.array([0, 1, 3, 4])
    C, A = _dcms(n), _dcms(n)
    w, b, jb = RNG.normal(size=(n, 3)), RNG.normal(size=3), RNG.normal(size=(4, 3))
    sub = np.array([False, True, False, False, True])
    P, x, Pd = _spd(6), RNG.normal(size=9), RNG.uniform(size=9)
    x[1] = np.nan
    out, std = np.empty(9 * n + 20), np.empty(3)
    yaw_rate, heading, finite = _k_publish(C, A, w, sub, b, jb, child, root, P, x, Pd, out, std)
    eul = Rotation.from_matrix(C).as_euler("ZYX")[:, ::-1]  # intrinsic z-y-x: psi, theta, phi
    np.testing.assert_allclose(out[:3 * n].reshape(-1, 3), eul, atol=1e-12)
    np.testing.assert_allclose(out[3 * n:6 * n].reshape(-1, 3), w, rtol=0, atol=0)
    bias = np.empty((n, 3))
    bias[root], bias[child] = b, jb
    assert np.array_equal(out[6 * n:9 * n].reshape(-1, 3), bias)
    assert heading == pytest.approx(eul[root, 2], abs=1e-12) and not finite
    assert yaw_rate == pytest.approx(np.mean([(A[k] @ w[k])[2] for k in range(n) if not sub[k]]), rel=1e-13)
    yaw_var = (C[root] @ P[:3, :3] @ C[root].T)[2, 2]
    np.testing.assert_allclose(std, np.sqrt([P[0, 0], P[1, 1], yaw_var]), rtol=1e-13)
    tail = out[9 * n:]
    assert tail[1] == 0.0 and tail[8] == 0.0 and np.array_equal(tail[[0, 2, 3, 4, 5, 6, 7]], x[[0, 2, 3, 4, 5, 6, 7]])
    assert np.array_equal(tail[9:12], std) and np.array_equal(tail[12:20], Pd[:8])


def test_rates_with_substitutes():
    """omega = gyro - bias; a row without a usable gyro takes the nearest usable row's rate (the lower on
    a tie) in its own axes, A_k^T A_j omega_j; all zero when no gyro is usable."""
    n, root = 7, 3
    child = np.array([0, 1, 2, 4, 5, 6])
    gyro, b, jb, A = RNG.normal(size=(n, 3)), RNG.normal(size=3), RNG.normal(size=(6, 3)), _dcms(n)
    ok = np.array([False, True, False, True, False, True, False])
    omega = np.empty((n, 3))
    _k_rates(gyro, b, jb, child, root, ok, A, omega)
    bias = np.empty((n, 3))
    bias[root], bias[child] = b, jb
    ref = gyro - bias
    for k, j in ((0, 1), (2, 1), (4, 3), (6, 5)):
        ref[k] = A[k].T @ A[j] @ (gyro[j] - bias[j])
    np.testing.assert_allclose(omega, ref, rtol=1e-13, atol=1e-14)
    _k_rates(gyro, b, jb, child, root, np.zeros(n, dtype=bool), A, omega)
    assert not omega.any()


def test_weighted_mean_and_quadratic_form():
    y, r = RNG.normal(size=(6, 3)), RNG.uniform(0.5, 2.0, 6)
    rows = np.array([True, False, True, True, False, True])
    z = np.empty(3)
    w_sum = _k_weighted_mean(y, r, rows, z)
    w = 1.0 / r[rows]
    np.testing.assert_allclose(z, (w[:, None] * y[rows]).sum(axis=0) / w.sum(), rtol=1e-14)
    assert w_sum == pytest.approx(w.sum(), rel=1e-15)
    P, h = _spd(9), RNG.normal(size=9)
    assert _k_quad(h, P) == pytest.approx(h @ P @ h, rel=1e-12)
    assert _k_quad(h[:3], P) == pytest.approx(h[:3] @ P[:3, :3] @ h[:3], rel=1e-12)
    assert _k_sum(P) == pytest.approx(P.sum(), rel=1e-13) and _k_sum(np.array([1e308, 1e308])) == math.inf
