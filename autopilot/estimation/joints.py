"""Joint filters: one EKF per joint (batched), relative attitude R_j (child -> parent) and the child's gyro
bias, propagated by both gyros and corrected by the encoder pair; the joint chain A_k = C_r^T C_k; the
attribution of joint resets (gyro or encoder fault) and of root gyro bias steps
(docs/estimator-notes.md, "Joint filters")."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.interface.frames import dcm_to_quat

from .kinematics import _E3, _k_dcm, _k_inv, _k_qexp, _k_qmul, _k_rot_predict, _k_sym
from .tuning import (FAULT_HOLD_S, FAULT_WINDOW_S, GYRO_BIAS_INIT_STD_RAD_S, JOINT_LOCK_STD_RAD, ROOT_SHIFT_RAD_S,
                     ROOT_SHIFT_TAU_S, ROOT_SHIFT_WARMUP_S, SUBSTITUTE_RATE_STD_RAD_S)


@njit(cache=True, error_model="numpy")
def _k_joint_predict(jq, jP, omega, sub, child, parent, dt, q_gyro, q_sub, q_bias):
    """Joint filters: R <- exp(-[w_p dt x]) R exp([w_c dt x]) and P = F P F^T + Q (every joint), the
    attitude noise q_gyro, plus q_sub where either aircraft's rate is a substitute (``sub``)."""
    e1, e2, t = np.empty(4), np.empty(4), np.empty(4)
    for j in range(jq.shape[0]):
        c, p = child[j], parent[j]
        _k_qexp(-omega[p, 0] * dt, -omega[p, 1] * dt, -omega[p, 2] * dt, e1)
        _k_qexp(omega[c, 0] * dt, omega[c, 1] * dt, omega[c, 2] * dt, e2)
        _k_qmul(e1, jq[j], t)
        _k_qmul(t, e2, jq[j])
        q_att = q_gyro + (1.0 if (sub[c] or sub[p]) else 0.0) * q_sub
        _k_rot_predict(jP[j], omega[c], dt, q_att, q_bias)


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
def _k_relative_biases(jb, A, child, b, r):
    """r_j = b_c - A_c^T b_r (rad/s): each child's bias relative to the root's."""
    for j in range(child.shape[0]):
        c = child[j]
        for a in range(3):
            r[j, a] = jb[j, a] - (A[c, 0, a] * b[0] + A[c, 1, a] * b[1] + A[c, 2, a] * b[2])


@njit(cache=True, error_model="numpy")
def _k_root_shift(A, child, r, r_ref, s):
    """shift_j = A_c (r_j - r_ref,j) (rad/s, root axes), s = their median per axis (out); returns |s| and
    the number of joints with |shift_j - s| < |s| / 2."""
    J = child.shape[0]
    shift = np.empty((J, 3))
    for j in range(J):
        c = child[j]
        d0, d1, d2 = r[j, 0] - r_ref[j, 0], r[j, 1] - r_ref[j, 1], r[j, 2] - r_ref[j, 2]
        for a in range(3):
            shift[j, a] = A[c, a, 0] * d0 + A[c, a, 1] * d1 + A[c, a, 2] * d2
    for a in range(3):
        s[a] = np.median(shift[:, a].copy())
    size = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    agree = 0
    for j in range(J):
        e = math.sqrt((shift[j, 0] - s[0]) ** 2 + (shift[j, 1] - s[1]) ** 2 + (shift[j, 2] - s[2]) ** 2)
        if e < 0.5 * size:
            agree += 1
    return size, agree


class JointFilters:
    """The joint filters' steps of :class:`autopilot.estimation.Estimator` (their state is the
    estimator's: ``_jq``, ``_jb``, ``_jP``, ``_jready``, set up by its ``reset``)."""

    def _joint_step(self, t: float, dt: float, omega: np.ndarray, sub: np.ndarray) -> None:
        """Predict every initialised joint filter with both gyros; fuse the encoders."""
        J = self._joints
        if J == 0:
            return
        c, p = self._child, self._parent
        ready = self._jready
        if ready.any():
            _k_joint_predict(self._jq, self._jP, omega, sub, c, p, dt, 2.0 * self._sg ** 2 * self._dt_imu * dt,
                             (SUBSTITUTE_RATE_STD_RAD_S * dt) ** 2, self._sbw_joint ** 2 * dt)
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
            self._jq[init] = [dcm_to_quat(R) for R in Rm[init]]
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
            self._jq[j] = dcm_to_quat(Rm[j])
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
        r = np.empty((J, 3))
        _k_relative_biases(self._jb, self._A, self._child, self._b, r)
        if self._r_ref is None or t - self._att_t0 < ROOT_SHIFT_WARMUP_S:  # biases still converging
            self._r_ref = r
            return
        s = np.empty(3)
        size, agree = _k_root_shift(self._A, self._child, r, self._r_ref, s)
        if size > ROOT_SHIFT_RAD_S and agree >= max(2, math.ceil(2 * J / 3)):
            self._b = self._b - s
            self._jb -= np.einsum("jba,b->ja", self._A[self._child], s)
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

