"""Equations of motion of N wing-tip-coupled rigid aircraft by Kane's method.

The formation is a tree: the root (main) aircraft has 6 DoF, every other aircraft hangs on its
neighbour through a universal joint at the shared wing tip (relative roll and pitch free, relative yaw
and translation locked). Frames, the joint convention and the layout of the generalized coordinates
``q`` and speeds ``u`` are defined in ``docs/conventions.md``; in short

    q = [pN, pE, pD, q0, q1, q2, q3, (phi_k, theta_k) for every non-root k]      (m, -, rad)
    u = [u, v, w, p, q, r, (phidot_k, thetadot_k) for every non-root k]          (m/s, rad/s)

Kane's equations (paper Eqs. 1-5) are evaluated numerically. Every body's CG velocity and angular
velocity are linear in the generalized speeds,

    v_k = V_k(q) u,   omega_k = W_k(q) u        (body-k axes; V_k, W_k are the partial velocities),

and their inertial accelerations are a_k = V_k udot + abar_k, alpha_k = W_k udot + alphabar_k, where
the bias terms abar, alphabar are what remains for udot = 0. Kane's equations F_r + F*_r = 0 with

    F_r  =  sum_k V_k[:, r] . F_k + W_k[:, r] . T_k                                  (Eq. 4)
    F*_r = -sum_k V_k[:, r] . m_k a_k + W_k[:, r] . (I_k alpha_k + omega_k x I_k omega_k)   (Eqs. 2-3)

give the linear system  M(q) udot = f(q, u, loads)  with

    M = sum_k m_k V_k^T V_k + W_k^T I_k W_k
    f = sum_k V_k^T (F_k - m_k abar_k) + W_k^T (T_k - I_k alphabar_k - omega_k x I_k omega_k),

which is solved by Cholesky (M is symmetric positive definite). Partial velocities and bias terms are
propagated from the root outwards (for child C of parent P with relative DCM R = Rx(phi) Ry(theta),
child -> parent):

    omega_C = R^T omega_P + phidot s + thetadot e_y,           s = R^T e_x = [cos theta, 0, sin theta]
    v_C     = R^T (v_P + omega_P x r_PJ) + omega_C x (-r_CJ)
    alphabar_C = R^T alphabar_P + phidot (R^T omega_P) x s + thetadot omega_C x e_y
    abar_C     = R^T (abar_P + alphabar_P x r_PJ + omega_P x (omega_P x r_PJ))
                 + alphabar_C x (-r_CJ) + omega_C x (omega_C x (-r_CJ))

with r_PJ, r_CJ the joint point relative to the parent's and the child's CG in their own axes. Only the
columns of u that move a body (root speeds and the joints between it and the root) are visited.

All kernels are compiled with numba; the Python functions below are thin, documented wrappers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from autopilot.interface.frames import G0_M_S2, euler_to_quat, joint_dcm, quat_to_dcm


# --------------------------------------------------------------------------- small vector kernels
# 3-vectors inside the hot kernels are tuples (kept in registers by numba, no heap allocation).
@njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True, inline="always")
def _vec(x, i):
    """Row i of an (n,3) array as a tuple."""
    return (x[i, 0], x[i, 1], x[i, 2])


@njit(cache=True, inline="always")
def _col(X, k, c):
    """Column c of X[k] (X of shape (n, 3, m)) as a tuple."""
    return (X[k, 0, c], X[k, 1, c], X[k, 2, c])


@njit(cache=True, inline="always")
def _matT_vec(R, x):
    """R^T x for a 3x3 array R and a 3-tuple x."""
    return (R[0, 0] * x[0] + R[1, 0] * x[1] + R[2, 0] * x[2],
            R[0, 1] * x[0] + R[1, 1] * x[1] + R[2, 1] * x[2],
            R[0, 2] * x[0] + R[1, 2] * x[1] + R[2, 2] * x[2])


@njit(cache=True, inline="always")
def _mat_vec(R, x):
    """R x for a 3x3 array R and a 3-tuple x."""
    return (R[0, 0] * x[0] + R[0, 1] * x[1] + R[0, 2] * x[2],
            R[1, 0] * x[0] + R[1, 1] * x[1] + R[1, 2] * x[2],
            R[2, 0] * x[0] + R[2, 1] * x[1] + R[2, 2] * x[2])


@njit(cache=True, inline="always")
def _put(x, i, a):
    x[i, 0] = a[0]
    x[i, 1] = a[1]
    x[i, 2] = a[2]


@njit(cache=True, inline="always")
def _put_col(X, k, c, a):
    X[k, 0, c] = a[0]
    X[k, 1, c] = a[1]
    X[k, 2, c] = a[2]


# --------------------------------------------------------------------------- core kernels
@njit(cache=True)
def _kinematics(parent, order, slot, r_pj, r_cj, q, u):
    """Relative and absolute DCMs, body velocities and rates of every body (body axes)."""
    n_b = parent.shape[0]
    R = np.empty((n_b, 3, 3))
    C = np.empty((n_b, 3, 3))
    v = np.empty((n_b, 3))
    w = np.empty((n_b, 3))
    root = order[0]
    R[root] = np.eye(3)
    C[root] = quat_to_dcm(q[3:7])
    _put(v, root, (u[0], u[1], u[2]))
    _put(w, root, (u[3], u[4], u[5]))
    for idx in range(1, n_b):
        k = order[idx]
        p = parent[k]
        j = slot[k]
        th = q[8 + j]
        Rk = joint_dcm(q[7 + j], th)
        R[k] = Rk
        C[k] = C[p] @ Rk
        wp = _vec(w, p)
        s = (np.cos(th), 0.0, np.sin(th))
        wk = _add(_add(_matT_vec(Rk, wp), _scale(u[6 + j], s)), (0.0, u[7 + j], 0.0))
        _put(w, k, wk)
        vj = _add(_vec(v, p), _cross(wp, _vec(r_pj, k)))
        _put(v, k, _sub(_matT_vec(Rk, vj), _cross(wk, _vec(r_cj, k))))
    return R, C, v, w


@njit(cache=True)
def _partials_and_bias(parent, order, slot, r_pj, r_cj, cols, ncols, q, u):
    """Partial velocities V, W (n_b, 3, n_u) and bias accelerations abar, alphabar (n_b, 3)."""
    n_b = parent.shape[0]
    n_u = u.shape[0]
    R, C, v, w = _kinematics(parent, order, slot, r_pj, r_cj, q, u)
    V = np.zeros((n_b, 3, n_u))
    W = np.zeros((n_b, 3, n_u))
    abar = np.empty((n_b, 3))
    albar = np.empty((n_b, 3))
    root = order[0]
    for i in range(3):
        V[root, i, i] = 1.0
        W[root, i, 3 + i] = 1.0
    _put(abar, root, _cross(_vec(w, root), _vec(v, root)))
    _put(albar, root, (0.0, 0.0, 0.0))
    ey = (0.0, 1.0, 0.0)
    for idx in range(1, n_b):
        k = order[idx]
        p = parent[k]
        j = slot[k]
        Rk = R[k]
        th = q[8 + j]
        s = (np.cos(th), 0.0, np.sin(th))
        rp = _vec(r_pj, k)
        rc = _vec(r_cj, k)
        # partial velocities over the columns that move the parent
        for cc in range(ncols[p]):
            c = cols[p, cc]
            wp = _col(W, p, c)
            vjp = _sub(_col(V, p, c), _cross(rp, wp))
            wk = _matT_vec(Rk, wp)
            _put_col(W, k, c, wk)
            _put_col(V, k, c, _add(_matT_vec(Rk, vjp), _cross(rc, wk)))
        # the two joint columns of k itself
        _put_col(W, k, 6 + j, s)
        _put_col(V, k, 6 + j, _cross(rc, s))
        _put_col(W, k, 7 + j, ey)
        _put_col(V, k, 7 + j, _cross(rc, ey))
        # bias accelerations
        wp = _vec(w, p)
        wk = _vec(w, k)
        alp = _vec(albar, p)
        al = _add(_add(_matT_vec(Rk, alp), _scale(u[6 + j], _cross(_matT_vec(Rk, wp), s))),
                  _scale(u[7 + j], _cross(wk, ey)))
        _put(albar, k, al)
        aj = _add(_add(_vec(abar, p), _cross(alp, rp)), _cross(wp, _cross(wp, rp)))
        _put(abar, k, _sub(_sub(_matT_vec(Rk, aj), _cross(al, rc)), _cross(wk, _cross(wk, rc))))
    return R, C, v, w, V, W, abar, albar


@njit(cache=True)
def _cholesky_solve(M, f):
    """Solve M x = f for symmetric positive-definite M (in-place Cholesky on a copy)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 0.0:
            raise ValueError("mass matrix not positive definite")
        L[j, j] = np.sqrt(s)
        inv = 1.0 / L[j, j]
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s * inv
    y = np.empty(n)
    for i in range(n):
        s = f[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def _mass_matrix_and_forcing(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, F, T):
    R, C, v, w, V, W, abar, albar = _partials_and_bias(parent, order, slot, r_pj, r_cj, cols, ncols, q, u)
    M, f = _mass_matrix_and_forcing_from(mass, inertia, cols, ncols, w, V, W, abar, albar, F, T)
    return M, f, R, C, v, w, V, W, abar, albar


@njit(cache=True)
def _mass_matrix_and_forcing_from(mass, inertia, cols, ncols, w, V, W, abar, albar, F, T):
    """M and f of M udot = f from the partial velocities and bias accelerations of :func:`_partials_and_bias`."""
    n_b = mass.shape[0]
    n_u = V.shape[2]
    M = np.zeros((n_u, n_u))
    f = np.zeros(n_u)
    IW = np.empty((3, n_u))
    for k in range(n_b):
        m = mass[k]
        I = inertia[k]
        wk = _vec(w, k)
        fl = _sub(_vec(F, k), _scale(m, _vec(abar, k)))
        tl = _sub(_sub(_vec(T, k), _mat_vec(I, _vec(albar, k))), _cross(wk, _mat_vec(I, wk)))
        nc = ncols[k]
        for a in range(nc):
            c = cols[k, a]
            iw = _mat_vec(I, _col(W, k, c))
            IW[0, a] = iw[0]
            IW[1, a] = iw[1]
            IW[2, a] = iw[2]
        for a in range(nc):
            ca = cols[k, a]
            va0, va1, va2 = V[k, 0, ca], V[k, 1, ca], V[k, 2, ca]
            wa0, wa1, wa2 = W[k, 0, ca], W[k, 1, ca], W[k, 2, ca]
            f[ca] += va0 * fl[0] + va1 * fl[1] + va2 * fl[2] + wa0 * tl[0] + wa1 * tl[1] + wa2 * tl[2]
            for b in range(a + 1):
                cb = cols[k, b]
                val = m * (va0 * V[k, 0, cb] + va1 * V[k, 1, cb] + va2 * V[k, 2, cb])
                val += wa0 * IW[0, b] + wa1 * IW[1, b] + wa2 * IW[2, b]
                M[ca, cb] += val
                if ca != cb:
                    M[cb, ca] += val
    return M, f


@njit(cache=True)
def _udot(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, F, T):
    M, f, R, C, v, w, V, W, abar, albar = _mass_matrix_and_forcing(
        mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, F, T)
    return _cholesky_solve(M, f)


@njit(cache=True)
def _gravity(mass, parent, order, slot, q, g):
    """Body-axis gravity force on every body (N); only attitudes are needed."""
    n_b = parent.shape[0]
    C = np.empty((n_b, 3, 3))
    Fg = np.empty((n_b, 3))
    root = order[0]
    C[root] = quat_to_dcm(q[3:7])
    for idx in range(1, n_b):
        k = order[idx]
        j = slot[k]
        C[k] = C[parent[k]] @ joint_dcm(q[7 + j], q[8 + j])
    for k in range(n_b):
        # F_body = m C^T [0, 0, g]   (paper Eq. 13 rotated into body axes)
        Fg[k, 0] = mass[k] * g * C[k, 2, 0]
        Fg[k, 1] = mass[k] * g * C[k, 2, 1]
        Fg[k, 2] = mass[k] * g * C[k, 2, 2]
    return Fg


@njit(cache=True)
def _qdot(q, u):
    """Kinematic differential equations (docs/conventions.md)."""
    qd = np.empty(q.shape[0])
    C = quat_to_dcm(q[3:7])
    vn = _mat_vec(C, (u[0], u[1], u[2]))
    qd[0] = vn[0]
    qd[1] = vn[1]
    qd[2] = vn[2]
    a, b, c, d = q[3], q[4], q[5], q[6]
    p, qq, r = u[3], u[4], u[5]
    # quat_dot = 0.5 * quat (x) [0, p, q, r]
    qd[3] = 0.5 * (-b * p - c * qq - d * r)
    qd[4] = 0.5 * (a * p + c * r - d * qq)
    qd[5] = 0.5 * (a * qq + d * p - b * r)
    qd[6] = 0.5 * (a * r + b * qq - c * p)
    qd[7:] = u[6:]
    return qd


@njit(cache=True)
def _rk4(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, F, T, dt, g):
    """One classical RK4 step; F, T held constant, gravity g (m/s^2) re-evaluated at every stage."""
    k1q = _qdot(q, u)
    k1u = _udot(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u,
                F + _gravity(mass, parent, order, slot, q, g), T)
    q2 = q + 0.5 * dt * k1q
    u2 = u + 0.5 * dt * k1u
    k2q = _qdot(q2, u2)
    k2u = _udot(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q2, u2,
                F + _gravity(mass, parent, order, slot, q2, g), T)
    q3 = q + 0.5 * dt * k2q
    u3 = u + 0.5 * dt * k2u
    k3q = _qdot(q3, u3)
    k3u = _udot(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q3, u3,
                F + _gravity(mass, parent, order, slot, q3, g), T)
    q4 = q + dt * k3q
    u4 = u + dt * k3u
    k4q = _qdot(q4, u4)
    k4u = _udot(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q4, u4,
                F + _gravity(mass, parent, order, slot, q4, g), T)
    qn = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    un = u + dt / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
    qn[3:7] /= np.sqrt(qn[3] ** 2 + qn[4] ** 2 + qn[5] ** 2 + qn[6] ** 2)
    return qn, un


@njit(cache=True)
def _joint_loads(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, udot, F, T):
    """Joint force/moment on every child from its parent (child axes, at the joint point).

    Newton-Euler balance from the leaves inwards (body k, children c, R_c = child->k DCM):
        F_J,k = m_k a_k - F_k + sum_c R_c F_J,c
        M_J,k = I_k alpha_k + omega_k x I_k omega_k - T_k - r_CJ,k x F_J,k
                + sum_c (R_c M_J,c + r_PJ,c x R_c F_J,c)
    The root row holds the residual of the root's balance (zero up to round-off).
    """
    R, C, v, w, V, W, abar, albar = _partials_and_bias(parent, order, slot, r_pj, r_cj, cols, ncols, q, u)
    return _joint_loads_from(mass, inertia, parent, order, r_pj, r_cj, cols, ncols, R, w, V, W, abar, albar, udot,
                             F, T)


@njit(cache=True)
def _joint_loads_from(mass, inertia, parent, order, r_pj, r_cj, cols, ncols, R, w, V, W, abar, albar, udot, F, T):
    """:func:`_joint_loads` from the output of :func:`_partials_and_bias`."""
    n_b = parent.shape[0]
    FJ = np.zeros((n_b, 3))
    MJ = np.zeros((n_b, 3))
    for idx in range(n_b - 1, -1, -1):
        k = order[idx]
        a = _vec(abar, k)
        al = _vec(albar, k)
        for cc in range(ncols[k]):
            c = cols[k, cc]
            a = _add(a, _scale(udot[c], _col(V, k, c)))
            al = _add(al, _scale(udot[c], _col(W, k, c)))
        I = inertia[k]
        wk = _vec(w, k)
        fk = _sub(_scale(mass[k], a), _vec(F, k))
        mk = _sub(_add(_mat_vec(I, al), _cross(wk, _mat_vec(I, wk))), _vec(T, k))
        for c in range(n_b):
            if parent[c] == k:
                fc = _mat_vec(R[c], _vec(FJ, c))
                fk = _add(fk, fc)
                mk = _add(mk, _add(_mat_vec(R[c], _vec(MJ, c)), _cross(_vec(r_pj, c), fc)))
        if parent[k] >= 0:
            mk = _sub(mk, _cross(_vec(r_cj, k), fk))
        _put(FJ, k, fk)
        _put(MJ, k, mk)
    return FJ, MJ


# --------------------------------------------------------------------------- public objects
@dataclass(frozen=True, eq=False)
class Formation:
    """Mass geometry and tree topology of N wing-tip-coupled aircraft (plain arrays, SI units).

    Attributes: ``mass`` (N,) kg; ``inertia`` (N,3,3) kg m^2 about each CG in its body axes;
    ``joint_left``/``joint_right`` (N,3) m, wing-tip joint points relative to each CG in its body axes;
    ``root`` index of the 6-DoF aircraft; ``parent`` (N,) parent index (-1 for the root); ``order``
    (N,) bodies root first, parents before children; ``slot`` (N,) offset of a body's two joint
    coordinates after the root's (q[7 + slot], u[6 + slot]); ``r_pj``/``r_cj`` (N,3) m, the joint to the
    parent in the parent's / own axes; ``cols``/``ncols``: the generalized speeds that move each body.
    """

    mass: np.ndarray
    inertia: np.ndarray
    joint_left: np.ndarray
    joint_right: np.ndarray
    root: int
    parent: np.ndarray
    order: np.ndarray
    slot: np.ndarray
    r_pj: np.ndarray
    r_cj: np.ndarray
    cols: np.ndarray
    ncols: np.ndarray

    @property
    def n(self) -> int:
        """Number of aircraft."""
        return int(self.mass.shape[0])

    @property
    def n_q(self) -> int:
        """Number of generalized coordinates, 7 + 2 (N - 1)."""
        return 7 + 2 * (self.n - 1)

    @property
    def n_u(self) -> int:
        """Number of generalized speeds, 6 + 2 (N - 1)."""
        return 6 + 2 * (self.n - 1)

    @classmethod
    def from_arrays(cls, mass, inertia, joint_left, joint_right, root: int | None = None) -> "Formation":
        """Build the tree; ``root`` defaults to the middle aircraft, index (N-1)//2."""
        mass = np.ascontiguousarray(mass, dtype=float)
        n = mass.shape[0]
        inertia = np.ascontiguousarray(inertia, dtype=float).reshape(n, 3, 3)
        jl = np.ascontiguousarray(joint_left, dtype=float).reshape(n, 3)
        jr = np.ascontiguousarray(joint_right, dtype=float).reshape(n, 3)
        if n < 1:
            raise ValueError("a formation needs at least one aircraft")
        if np.any(mass <= 0) or not np.all(np.isfinite(mass)):
            raise ValueError("every mass must be positive and finite")
        for k in range(n):
            if not np.allclose(inertia[k], inertia[k].T) or np.any(np.linalg.eigvalsh(inertia[k]) <= 0):
                raise ValueError(f"inertia of aircraft {k + 1} is not symmetric positive definite")
        root = (n - 1) // 2 if root is None else int(root)
        if not 0 <= root < n:
            raise ValueError(f"root index {root} outside 0..{n - 1}")
        parent = np.full(n, -1, dtype=np.int64)
        order = [root] + list(range(root - 1, -1, -1)) + list(range(root + 1, n))
        slot = np.full(n, -1, dtype=np.int64)
        r_pj = np.zeros((n, 3))
        r_cj = np.zeros((n, 3))
        s = 0
        for k in range(n):
            if k == root:
                continue
            slot[k] = s
            s += 2
            if k < root:  # hangs on its right neighbour: own right tip = neighbour's left tip
                parent[k] = k + 1
                r_pj[k], r_cj[k] = jl[k + 1], jr[k]
            else:  # hangs on its left neighbour
                parent[k] = k - 1
                r_pj[k], r_cj[k] = jr[k - 1], jl[k]
        n_u = 6 + 2 * (n - 1)
        cols = np.zeros((n, n_u), dtype=np.int64)
        ncols = np.zeros(n, dtype=np.int64)
        for k in order:
            if k == root:
                active = list(range(6))
            else:
                active = list(cols[parent[k], : ncols[parent[k]]]) + [6 + slot[k], 7 + slot[k]]
            ncols[k] = len(active)
            cols[k, : len(active)] = active
        return cls(mass, inertia, jl, jr, root, parent, np.array(order, dtype=np.int64), slot,
                   r_pj, r_cj, cols, ncols)

    def _topo(self):
        return self.parent, self.order, self.slot, self.r_pj, self.r_cj

    def _all(self):
        return (self.mass, self.inertia, self.parent, self.order, self.slot, self.r_pj, self.r_cj,
                self.cols, self.ncols)

    def joint_names(self) -> list[str]:
        """Names of the joint coordinates in q/u order, e.g. ``phi_1`` (aircraft 1 relative roll)."""
        names = []
        for k in range(self.n):
            if k != self.root:
                names += [f"phi_{k + 1}", f"theta_{k + 1}"]
        return names

    def reference_state(self, position_ned_m=(0.0, 0.0, 0.0), euler_rad=(0.0, 0.0, 0.0),
                        velocity_body_m_s=(0.0, 0.0, 0.0)):
        """Coordinates and speeds of the rigid formation (all joint angles zero) in a given pose."""
        q = np.zeros(self.n_q)
        q[0:3] = position_ned_m
        q[3:7] = euler_to_quat(*euler_rad)
        u = np.zeros(self.n_u)
        u[0:3] = velocity_body_m_s
        return q, u


def _as_loads(formation: Formation, force_body, torque_body):
    F = np.ascontiguousarray(force_body, dtype=float).reshape(formation.n, 3)
    T = np.ascontiguousarray(torque_body, dtype=float).reshape(formation.n, 3)
    return F, T


def generalized_accelerations(formation: Formation, q, u, force_body, torque_body) -> np.ndarray:
    """Time derivative of the generalized speeds, udot (m/s^2, rad/s^2), layout of ``u``.

    ``force_body`` (N,3) N and ``torque_body`` (N,3) N m are the applied loads on every aircraft, at and
    about its CG, in its body axes. Gravity is not added here (see :func:`gravity_loads`).
    """
    F, T = _as_loads(formation, force_body, torque_body)
    return _udot(*formation._all(), np.asarray(q, float), np.asarray(u, float), F, T)


def mass_matrix(formation: Formation, q) -> np.ndarray:
    """Generalized mass matrix M(q) (kg, kg m, kg m^2 blocks), n_u x n_u."""
    z = np.zeros((formation.n, 3))
    M, *_ = _mass_matrix_and_forcing(*formation._all(), np.asarray(q, float), np.zeros(formation.n_u), z, z)
    return M


def gravity_loads(formation: Formation, q, g_m_s2: float = G0_M_S2) -> np.ndarray:
    """Weight of every aircraft in its body axes (N,3) N: m_k C_k^T [0, 0, g]."""
    return _gravity(formation.mass, formation.parent, formation.order, formation.slot,
                    np.asarray(q, float), float(g_m_s2))


def kinematics_rates(formation: Formation, q, u) -> np.ndarray:
    """qdot from the kinematic differential equations (docs/conventions.md)."""
    return _qdot(np.asarray(q, float), np.asarray(u, float))


def rk4_step(formation: Formation, q, u, force_body, torque_body, dt: float, g_m_s2: float = 0.0):
    """Advance (q, u) by one classical RK4 step of ``dt`` s with the applied loads held constant.

    Gravity (``g_m_s2`` > 0) is re-evaluated at every stage from the attitude; the root quaternion is
    renormalised at the end of the step. Returns the new (q, u).
    """
    F, T = _as_loads(formation, force_body, torque_body)
    return _rk4(*formation._all(), np.asarray(q, float), np.asarray(u, float), F, T, float(dt), float(g_m_s2))


def body_attitudes(formation: Formation, q) -> np.ndarray:
    """DCM body -> NED of every aircraft, (N,3,3)."""
    R, C, v, w = _kinematics(*formation._topo(), np.asarray(q, float), np.zeros(formation.n_u))
    return C


@njit(cache=True)
def _positions(parent, order, slot, r_pj, r_cj, q):
    R, C, v, w = _kinematics(parent, order, slot, r_pj, r_cj, q, np.zeros(6 + 2 * (parent.shape[0] - 1)))
    pos = np.empty((parent.shape[0], 3))
    pos[order[0]] = q[0:3]
    for idx in range(1, parent.shape[0]):
        k = order[idx]
        p = parent[k]
        a = _mat_vec(C[p], _vec(r_pj, k))
        b = _mat_vec(C[k], _vec(r_cj, k))
        for i in range(3):
            pos[k, i] = pos[p, i] + a[i] - b[i]
    return pos, C


def body_positions(formation: Formation, q) -> np.ndarray:
    """NED position of every aircraft's CG (N,3) m: p_C = p_P + C_P r_PJ - C_C r_CJ."""
    return _positions(*formation._topo(), np.asarray(q, float))[0]


def body_poses(formation: Formation, q):
    """(NED CG positions (N,3) m, DCMs body -> NED (N,3,3)) of every aircraft in one call."""
    return _positions(*formation._topo(), np.asarray(q, float))


def body_velocities(formation: Formation, q, u):
    """CG velocity relative to NED and angular velocity of every aircraft, each in its own body axes.

    Returns ``(v_body (N,3) m/s, omega_body (N,3) rad/s)``.
    """
    R, C, v, w = _kinematics(*formation._topo(), np.asarray(q, float), np.asarray(u, float))
    return v, w


def point_position(formation: Formation, q, k: int, r_body_m) -> np.ndarray:
    """NED position (m) of body-fixed point(s) ``r_body_m`` ((3,) or (M,3), from CG of aircraft k, its axes)."""
    C = body_attitudes(formation, q)[k]
    return body_positions(formation, q)[k] + np.asarray(r_body_m, float) @ C.T


def point_velocity(formation: Formation, q, u, k: int, r_body_m) -> np.ndarray:
    """Velocity relative to NED of body-fixed point(s) of aircraft k, in k's body axes (m/s): v + w x r."""
    v, w = body_velocities(formation, q, u)
    r = np.asarray(r_body_m, float)
    return v[k] + np.cross(w[k], r)


def joint_loads(formation: Formation, q, u, udot, force_body, torque_body):
    """Reaction loads carried by every joint.

    Returns ``(force (N,3) N, moment (N,3) N m)``: for each non-root aircraft k, the force and the
    moment its parent exerts on it through the joint, applied at the joint point, in k's body axes.
    ``force_body``/``torque_body`` must be the same total applied loads (gravity included if it acted)
    that produced ``udot``. The root's row holds the residual of its own balance (zero up to round-off).
    """
    F, T = _as_loads(formation, force_body, torque_body)
    return _joint_loads(*formation._all(), np.asarray(q, float), np.asarray(u, float),
                        np.asarray(udot, float), F, T)


def kinetic_energy(formation: Formation, q, u) -> float:
    """Kinetic energy (J) = 0.5 u^T M(q) u."""
    u = np.asarray(u, float)
    return 0.5 * float(u @ mass_matrix(formation, q) @ u)


def momenta(formation: Formation, q, u):
    """Linear momentum (kg m/s) and angular momentum about the NED origin (kg m^2/s), both in NED."""
    C = body_attitudes(formation, q)
    pos = body_positions(formation, q)
    v, w = body_velocities(formation, q, u)
    P = np.zeros(3)
    H = np.zeros(3)
    for k in range(formation.n):
        vn = C[k] @ v[k]
        P += formation.mass[k] * vn
        H += np.cross(pos[k], formation.mass[k] * vn) + C[k] @ (formation.inertia[k] @ w[k])
    return P, H


@njit(cache=True)
def _accelerations(parent, order, slot, r_pj, r_cj, cols, ncols, q, u, udot):
    R, C, v, w, V, W, abar, albar = _partials_and_bias(parent, order, slot, r_pj, r_cj, cols, ncols, q, u)
    return _accelerations_from(cols, ncols, V, W, abar, albar, udot)


@njit(cache=True)
def _accelerations_from(cols, ncols, V, W, abar, albar, udot):
    """CG and angular accelerations (body axes) from the output of :func:`_partials_and_bias`."""
    n_b = abar.shape[0]
    a = abar.copy()
    al = albar.copy()
    for k in range(n_b):
        for cc in range(ncols[k]):
            c = cols[k, cc]
            for i in range(3):
                a[k, i] += V[k, i, c] * udot[c]
                al[k, i] += W[k, i, c] * udot[c]
    return a, al


def body_accelerations(formation: Formation, q, u, udot):
    """Inertial acceleration of every CG (m/s^2) and angular acceleration (rad/s^2), each in its body axes.

    ``a_k = V_k udot + abar_k``; an accelerometer at the CG measures ``a_k - C_k^T [0, 0, g]``.
    """
    return _accelerations(*formation._topo(), formation.cols, formation.ncols, np.asarray(q, float),
                          np.asarray(u, float), np.asarray(udot, float))
