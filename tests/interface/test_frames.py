"""The contract's rotation helpers (autopilot.interface.frames) against each other and closed forms."""

import math

import numpy as np
import pytest

from autopilot.interface import frames as fr


def _angles(rng, n):
    return np.column_stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(-1.5, 1.5, n),
                            rng.uniform(-math.pi, math.pi, n)])


def test_euler_to_dcm_equals_the_dcm_of_euler_to_quat_and_inverts_euler_321():
    for phi, theta, psi in _angles(np.random.default_rng(1), 200):
        C = fr.euler_to_dcm(phi, theta, psi)
        np.testing.assert_allclose(C, fr.quat_to_dcm(fr.euler_to_quat(phi, theta, psi)), atol=1e-14)
        np.testing.assert_allclose(fr.euler_321(C), [phi, theta, psi], atol=1e-12)


@pytest.mark.parametrize("axis", [None, 0, 1, 2])
def test_dcm_to_quat_is_the_unit_quaternion_with_q0_nonnegative_on_every_pivot(axis):
    """Random attitudes (mostly the trace pivot) and rotations of about 3 rad about each axis (trace < 0:
    that diagonal element pivots); the quaternion is unit, q0 >= 0 and gives the DCM back."""
    rng = np.random.default_rng(2)
    for _ in range(100):
        if axis is None:
            C = fr.euler_to_dcm(*_angles(rng, 1)[0])
        else:
            e = np.zeros(3)
            e[axis] = 1.0
            v = e * rng.uniform(2.8, 3.1) + rng.normal(0.0, 0.05, 3)
            a = np.linalg.norm(v)
            C = fr.quat_to_dcm(np.r_[math.cos(a / 2), math.sin(a / 2) * v / a])
            assert np.argmax(np.diag(C)) == axis and np.trace(C) < C[axis, axis]
        q = fr.dcm_to_quat(C)
        assert q[0] >= 0.0
        assert abs(np.dot(q, q) - 1.0) < 1e-15
        np.testing.assert_allclose(fr.quat_to_dcm(q), C, atol=1e-14)


def test_dcm_to_quat_normalises_a_dcm_off_orthonormal():
    C = 1.001 * fr.euler_to_dcm(0.3, -0.2, 2.5)
    q = fr.dcm_to_quat(C)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15
    np.testing.assert_allclose(fr.quat_to_dcm(q), C / 1.001, atol=1e-3)
