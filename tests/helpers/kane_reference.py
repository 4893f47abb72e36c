"""Independent symbolic reference model of the multibody plant (sympy KanesMethod).

Built only from ``docs/conventions.md``; it shares no code with ``sitl.models.multibody``.
All parameters (masses, full inertia tensors, joint points), loads and g are symbols, so one
lambdified model per N serves every random test case.  Use :func:`reference_model`.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

import numpy as np
import sympy as sp
from sympy.physics import mechanics as me

# Parameter vector layout per body: m, Ixx, Iyy, Izz, Ixy, Iyz, Izx, joint_left(3), joint_right(3)
N_PAR = 13
# Load vector layout per body: Fx, Fy, Fz, Tx, Ty, Tz (body axes, at / about the CG)
N_LOAD = 6


def root_index(n: int) -> int:
    return (n - 1) // 2


def parent_of(k: int, n: int) -> int | None:
    """Parent index in the tree of docs/conventions.md (None for the root)."""
    r = root_index(n)
    if k == r:
        return None
    return k + 1 if k < r else k - 1


def subtree(k: int, n: int) -> list[int]:
    """Bodies outboard of (and including) non-root body k."""
    r = root_index(n)
    return list(range(0, k + 1)) if k < r else list(range(k, n))


def pack_params(mass, inertia, joint_left, joint_right) -> np.ndarray:
    mass = np.asarray(mass, float)
    inertia = np.asarray(inertia, float)
    jl = np.asarray(joint_left, float)
    jr = np.asarray(joint_right, float)
    rows = []
    for k in range(mass.shape[0]):
        I = inertia[k]
        rows.append([mass[k], I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[2, 0], *jl[k], *jr[k]])
    return np.asarray(rows, float).ravel()


def pack_loads(force_body, torque_body) -> np.ndarray:
    return np.hstack([np.asarray(force_body, float), np.asarray(torque_body, float)]).ravel()


@dataclass
class ReferenceModel:
    n: int
    build_seconds: float
    _mass_matrix: Callable
    _forcing: Callable
    _kin: Callable  # per body: dcm(9) | r_cg NED(3) | a_cg NED(3) | dH/dt body(3) | v body(3) | w body(3)
    _dcm_root: Callable
    _qdot: Callable

    def qdot(self, q, u) -> np.ndarray:
        """Kinematic differential equations solved by KanesMethod (kindiffdict)."""
        return np.asarray(self._qdot(q, u), float).ravel()

    def dcm_root(self, quat) -> np.ndarray:
        """sympy's N.dcm(B_root) for the quaternion (body -> NED)."""
        return np.asarray(self._dcm_root(np.asarray(quat, float)), float)

    def mass_forcing(self, q, u, mass, inertia, joint_left, joint_right,
                     force_body, torque_body, g=0.0):
        p = pack_params(mass, inertia, joint_left, joint_right)
        l = pack_loads(force_body, torque_body)
        M = np.asarray(self._mass_matrix(q, u, p, l, g), float)
        f = np.asarray(self._forcing(q, u, p, l, g), float).ravel()
        return M, f

    def accelerations(self, q, u, mass, inertia, joint_left, joint_right,
                      force_body, torque_body, g=0.0) -> np.ndarray:
        """udot from M(q) udot = f(q, u); g (m/s^2) adds m_k g along NED z."""
        M, f = self.mass_forcing(q, u, mass, inertia, joint_left, joint_right,
                                 force_body, torque_body, g)
        return np.linalg.solve(M, f)

    def body_kinematics(self, q, u, udot, mass, inertia, joint_left, joint_right):
        """Per body: DCM body->NED (N,3,3), CG position rel. root CG in NED (N,3),
        inertial CG acceleration in NED (N,3), dH/dt about the CG in body axes (N,3)."""
        out = self._kin_all(q, u, udot, mass, inertia, joint_left, joint_right)
        return out[:, :9].reshape(self.n, 3, 3), out[:, 9:12], out[:, 12:15], out[:, 15:18]

    def body_velocities(self, q, u, mass, inertia, joint_left, joint_right):
        """Per body: CG velocity rel. NED and angular velocity, both in own body axes (N,3)."""
        out = self._kin_all(q, u, np.zeros(len(u)), mass, inertia, joint_left, joint_right)
        return out[:, 18:21], out[:, 21:24]

    def _kin_all(self, q, u, udot, mass, inertia, joint_left, joint_right):
        p = pack_params(mass, inertia, joint_left, joint_right)
        return np.asarray(self._kin(q, u, udot, p), float).reshape(self.n, 24)

    def joint_loads(self, q, u, udot, mass, inertia, joint_left, joint_right,
                    force_body, torque_body, g=0.0):
        """Force and moment the parent exerts on each non-root body k at its joint point,
        in body k's axes, from the Newton-Euler balance of the subtree outboard of the joint:
        F = sum(m a - F_applied), M_J = sum(r_b/J x (m a - F_applied) + dH/dt - T)."""
        n = self.n
        mass = np.asarray(mass, float)
        jl = np.asarray(joint_left, float)
        jr = np.asarray(joint_right, float)
        C, r, a, hdot = self.body_kinematics(q, u, udot, mass, inertia, jl, jr)
        fb = np.asarray(force_body, float)
        tb = np.asarray(torque_body, float)
        grav = np.array([0.0, 0.0, g])
        # net inertial-minus-applied force and moment about own CG, NED components
        dF = np.array([mass[b] * a[b] - C[b] @ fb[b] - mass[b] * grav for b in range(n)])
        dM = np.array([C[b] @ (hdot[b] - tb[b]) for b in range(n)])
        F = np.zeros((n, 3))
        Mo = np.zeros((n, 3))
        r_root = root_index(n)
        for k in range(n):
            if k == r_root:
                continue
            jp = jr[k] if k < r_root else jl[k]
            rJ = r[k] + C[k] @ jp
            Fn = sum(dF[b] for b in subtree(k, n))
            Mn = sum(np.cross(r[b] - rJ, dF[b]) + dM[b] for b in subtree(k, n))
            F[k] = C[k].T @ Fn
            Mo[k] = C[k].T @ Mn
        return F, Mo


def _build(n: int) -> ReferenceModel:
    import time

    t0 = time.perf_counter()
    t = me.dynamicsymbols._t
    r = root_index(n)
    nonroot = [k for k in range(n) if k != r]

    pos = me.dynamicsymbols("pN pE pD")
    quat = me.dynamicsymbols("q0:4")
    ang = {k: me.dynamicsymbols(f"phi{k} theta{k}") for k in nonroot}
    uvw = me.dynamicsymbols("u v w")
    pqr = me.dynamicsymbols("p q r")
    angd = {k: me.dynamicsymbols(f"phid{k} thetad{k}") for k in nonroot}
    qs = list(pos) + list(quat) + [a for k in nonroot for a in ang[k]]
    us = list(uvw) + list(pqr) + [a for k in nonroot for a in angd[k]]

    par = sp.symbols(f"par0:{N_PAR * n}")
    lod = sp.symbols(f"load0:{N_LOAD * n}")
    g = sp.Symbol("g")

    NED = me.ReferenceFrame("NED")
    O = me.Point("O")
    O.set_vel(NED, 0)

    frames: dict[int, me.ReferenceFrame] = {}
    cgs: dict[int, me.Point] = {}

    # root
    B = me.ReferenceFrame(f"B{r}")
    B.orient_quaternion(NED, quat)
    B.set_ang_vel(NED, pqr[0] * B.x + pqr[1] * B.y + pqr[2] * B.z)
    P = O.locatenew(f"CG{r}", pos[0] * NED.x + pos[1] * NED.y + pos[2] * NED.z)
    P.set_vel(NED, uvw[0] * B.x + uvw[1] * B.y + uvw[2] * B.z)
    frames[r], cgs[r] = B, P

    def jl(k):
        b = N_PAR * k
        return par[b + 7], par[b + 8], par[b + 9]

    def jr(k):
        b = N_PAR * k
        return par[b + 10], par[b + 11], par[b + 12]

    def vec(F, c):
        return c[0] * F.x + c[1] * F.y + c[2] * F.z

    order = sorted(nonroot, key=lambda k: abs(k - r))  # parents before children
    for k in order:
        pk = parent_of(k, n)
        Fp, Pp = frames[pk], cgs[pk]
        phi, th = ang[k]
        phid, thd = angd[k]
        Fi = me.ReferenceFrame(f"I{k}")
        Fi.orient_axis(Fp, Fp.x, phi)
        Fi.set_ang_vel(Fp, phid * Fp.x)
        Fc = me.ReferenceFrame(f"B{k}")
        Fc.orient_axis(Fi, Fi.y, th)
        Fc.set_ang_vel(Fi, thd * Fi.y)
        if k < r:   # hangs on right neighbour: parent's left tip = child's right tip
            jp_par, jp_child = jl(pk), jr(k)
        else:       # hangs on left neighbour: parent's right tip = child's left tip
            jp_par, jp_child = jr(pk), jl(k)
        J = Pp.locatenew(f"J{k}", vec(Fp, jp_par))
        J.v2pt_theory(Pp, NED, Fp)
        C = J.locatenew(f"CG{k}", -vec(Fc, jp_child))
        C.v2pt_theory(J, NED, Fc)
        frames[k], cgs[k] = Fc, C

    bodies, loads = [], []
    for k in range(n):
        b = N_PAR * k
        Fk = frames[k]
        m = par[b]
        Ik = me.inertia(Fk, par[b + 1], par[b + 2], par[b + 3], par[b + 4], par[b + 5], par[b + 6])
        bodies.append(me.RigidBody(f"AC{k}", cgs[k], Fk, m, (Ik, cgs[k])))
        L = lod[N_LOAD * k: N_LOAD * (k + 1)]
        loads.append((cgs[k], vec(Fk, L[:3]) + m * g * NED.z))
        loads.append((Fk, vec(Fk, L[3:])))

    # kinematic differential equations (docs/conventions.md)
    Croot = NED.dcm(B)
    pdot = Croot * sp.Matrix(uvw)
    q0, q1, q2, q3 = quat
    p_, q_, r_ = pqr
    qd = [sp.Rational(1, 2) * (-q1 * p_ - q2 * q_ - q3 * r_),
          sp.Rational(1, 2) * (q0 * p_ + q2 * r_ - q3 * q_),
          sp.Rational(1, 2) * (q0 * q_ + q3 * p_ - q1 * r_),
          sp.Rational(1, 2) * (q0 * r_ + q1 * q_ - q2 * p_)]
    kd = [pos[i].diff(t) - pdot[i] for i in range(3)]
    kd += [quat[i].diff(t) - qd[i] for i in range(4)]
    for k in nonroot:
        kd += [ang[k][0].diff(t) - angd[k][0], ang[k][1].diff(t) - angd[k][1]]

    kane = me.KanesMethod(NED, q_ind=qs, u_ind=us, kd_eqs=kd)
    kane.kanes_equations(bodies, loads)
    Mm = kane.mass_matrix
    fo = kane.forcing
    kdmap = kane.kindiffdict()

    # per-body kinematics for the joint-load balance
    uds = sp.symbols(f"ud0:{len(us)}")
    udmap = {us[i].diff(t): uds[i] for i in range(len(us))}
    kin = []
    for k in range(n):
        Fk = frames[k]
        b = N_PAR * k
        Ik = me.inertia(Fk, par[b + 1], par[b + 2], par[b + 3], par[b + 4], par[b + 5], par[b + 6])
        w = Fk.ang_vel_in(NED)
        al = Fk.ang_acc_in(NED)
        hdot = (Ik.dot(al) + w.cross(Ik.dot(w))).to_matrix(Fk)
        acc = cgs[k].acc(NED).to_matrix(NED)
        rr = cgs[k].pos_from(cgs[r]).to_matrix(NED)
        dcm = NED.dcm(Fk)
        vb = cgs[k].vel(NED).to_matrix(Fk)
        wb = w.to_matrix(Fk)
        kin += list(dcm) + list(rr) + list(acc) + list(hdot) + list(vb) + list(wb)
    kin = sp.Matrix(kin).xreplace(udmap).xreplace(kdmap)

    # plain symbols for lambdify
    qsym = sp.symbols(f"qq0:{len(qs)}")
    usym = sp.symbols(f"uu0:{len(us)}")
    plain = dict(zip(qs, qsym)) | dict(zip(us, usym))

    def clean(expr):
        expr = expr.xreplace(kdmap).xreplace(plain)
        bad = [a for a in expr.atoms(sp.Derivative, sp.core.function.AppliedUndef)]
        if bad:
            raise RuntimeError(f"unresolved time functions in reference model: {bad[:5]}")
        return expr

    Mm, fo, kin = clean(Mm), clean(fo), clean(kin)
    args = [list(qsym), list(usym), list(par), list(lod), g]
    f_M = sp.lambdify(args, Mm, "numpy", cse=True)
    f_f = sp.lambdify(args, fo, "numpy", cse=True)
    f_k = sp.lambdify([list(qsym), list(usym), list(uds), list(par)], kin, "numpy", cse=True)
    f_d = sp.lambdify([list(qsym[3:7])], clean(sp.Matrix(Croot)), "numpy")
    f_q = sp.lambdify([list(qsym), list(usym)], clean(sp.Matrix([kdmap[x.diff(t)] for x in qs])),
                      "numpy")
    return ReferenceModel(n, time.perf_counter() - t0, f_M, f_f, f_k, f_d, f_q)


@functools.lru_cache(maxsize=None)
def reference_model(n: int) -> ReferenceModel:
    """Cached symbolic reference model for n bodies (n >= 2)."""
    return _build(n)
