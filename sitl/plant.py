"""The plant composition: the models of the formation assembled into applied loads and state derivatives.

One load assembly, in two forms side by side: the applied force on every aircraft (body axes, at its CG)
is aerodynamics + weight m C^T [0, 0, g] + thrust along body x (paper Eqs. 12-14; no thrust moment).

- :func:`applied_loads` (numpy) serves :class:`FlightModel` (trim, linearisation, design: controls are
  the actual surface angles and thrusts, no actuator or engine dynamics, as in the paper's linear model)
  and :class:`Plant` (multibody, gravity and engine lags with pluggable extra loads; ``mba bench plant``);
- :func:`_applied_loads` (numba) serves the compiled stage :func:`_stage` and RK4 step :func:`_rk4_plant`
  of the SITL executive (:mod:`sitl.executive.simulator`).

``tests/plant/test_plant_composition.py`` holds the two forms, and the compiled stage and FlightModel,
equal.

:class:`FlightModel` has two state layouts:

- the simulation state (q, u) of docs/conventions.md (root attitude as a quaternion);
- the *Euler state* ``x = [pN, pE, pD, phi, theta, psi, joint angles..., u...]`` (m, rad, m/s, rad/s),
  where the root attitude is 3-2-1 Euler angles; its time derivative uses paper Eq. 10 for the angles.
  Linearisation is done in this layout and then transformed to the paper's states (Eq. 16).

Disturbance inputs are the vertical wind on each aircraft, ``wind_d_k`` (m/s, NED down component,
uniform over that aircraft's panels: an updraft is negative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import njit

from autopilot.interface import frames as fr
from autopilot.interface.airframe import Airframe, formation_mass_geometry
from autopilot.interface.atmosphere import density_kg_m3
from autopilot.interface.channels import CHANNELS_PER_AIRCRAFT, THRUST, channel_names
from sitl.models import multibody as mb
from sitl.models import vlm
from sitl.models.aerodynamics import FormationAero, PanelCounts
from sitl.models.propulsion import EngineModel


def formation_from_airframe(af: Airframe) -> mb.Formation:
    """The multibody tree of an airframe (mass, inertia and wing-tip joint points)."""
    g = formation_mass_geometry(af)
    return mb.Formation.from_arrays(g["mass"], g["inertia"], g["joint_left"], g["joint_right"],
                                    root=af.root_index)


# --------------------------------------------------------------------------- the load assembly
def applied_loads(formation: mb.Formation, q, other_force_body, thrust_n, g_m_s2: float = fr.G0_M_S2) -> np.ndarray:
    """Applied force (N,3) N on every aircraft, body axes at its CG: ``other_force_body`` (aerodynamics or
    any other model, (N,3) N) + weight + thrust ``thrust_n`` (N,) N along body x."""
    force = other_force_body + mb.gravity_loads(formation, q, g_m_s2)
    force[:, 0] += thrust_n
    return force


@njit(cache=True)
def _applied_loads(mass, C, g, delta, force):
    """Compiled :func:`applied_loads`: ``force`` (N,3) + weight m C^T [0, 0, g] + the thrust channels of
    the controls ``delta`` (5 N,), for DCMs body -> NED ``C`` (N,3,3)."""
    n_b = mass.shape[0]
    F = force.copy()
    for k in range(n_b):
        for j in range(3):
            F[k, j] += mass[k] * g * C[k, 2, j]  # weight in body axes, m C^T [0, 0, g]
        F[k, 0] += delta[CHANNELS_PER_AIRCRAFT * k + THRUST]  # thrust along body x through the CG
    return F


# --------------------------------------------------------------------------- compiled step of the executive
@njit(cache=True)
def _stage(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols,
           owner, coll, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord,
           clmax, clmin, n_owner, polar, q, u, delta, wind_ned, rho, g, theta0):
    """qdot, udot, applied force and torque (body axes), strip c_l, the air speed of every panel and the
    polar strips' rotations (started from ``theta0``, :func:`sitl.models.vlm._decamber`)."""
    return _stage_partials(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, owner, coll, mid, nb, hxn,
                           hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord, clmax, clmin, n_owner,
                           polar, q, u, delta, wind_ned, rho, g, theta0)[:8]


@njit(cache=True)
def _stage_partials(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols,
                    owner, coll, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord,
                    clmax, clmin, n_owner, polar, q, u, delta, wind_ned, rho, g, theta0):
    """:func:`_stage`, and the kinematics, partial velocities and bias accelerations it was computed with
    (:func:`sitl.models.multibody._partials_and_bias`: once for the lattice's velocities and the equations
    of motion)."""
    P = mb._partials_and_bias(parent, order, slot, r_pj, r_cj, cols, ncols, q, u)
    R, C, v, w, V, W, abar, albar = P
    n_p = owner.shape[0]
    wb = np.empty((n_p, 3))
    for i in range(n_p):
        k = owner[i]
        for j in range(3):
            wb[i, j] = C[k, 0, j] * wind_ned[i, 0] + C[k, 1, j] * wind_ned[i, 1] + C[k, 2, j] * wind_ned[i, 2]
    force, moment, f_ind, gamma, cl, flag, theta = vlm._step(owner, coll, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl,
                                                      e2xl, cd0w, strip_ptr, strip_chord, clmax, clmin, n_owner,
                                                      polar, v, w, wb, delta, rho, theta0)
    F = _applied_loads(mass, C, g, delta, force)
    M, f = mb._mass_matrix_and_forcing_from(mass, inertia, cols, ncols, w, V, W, abar, albar, F, moment)
    udot = mb._cholesky_solve(M, f)
    return mb._qdot(q, u), udot, F, moment, cl, flag, wb, theta, P


@njit(cache=True)
def _rk4_plant(mb_args, vlm_args, q, u, q1d, u1d, d1, d2, w1, rho, g, dt, theta1):
    """RK4 step from the stage-1 derivative (q1d, u1d) at the start; returns (q, u) at the end. The strip
    iteration of every stage starts from the previous stage's rotations (``theta1``: stage 1's)."""
    (mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols) = mb_args
    (owner, coll, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord, clmax,
     clmin, n_owner, polar) = vlm_args
    q2 = q + 0.5 * dt * q1d
    u2 = u + 0.5 * dt * u1d
    q2d, u2d, _, _, _, _, _, th2 = _stage(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, owner, coll,
                                     mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr,
                                     strip_chord, clmax, clmin, n_owner, polar, q2, u2, d1, w1, rho, g, theta1)
    q3 = q + 0.5 * dt * q2d
    u3 = u + 0.5 * dt * u2d
    q3d, u3d, _, _, _, _, _, th3 = _stage(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, owner, coll,
                                     mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr,
                                     strip_chord, clmax, clmin, n_owner, polar, q3, u3, d1, w1, rho, g, th2)
    q4 = q + dt * q3d
    u4 = u + dt * u3d
    q4d, u4d, _, _, _, _, _, _ = _stage(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, owner, coll,
                                     mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr,
                                     strip_chord, clmax, clmin, n_owner, polar, q4, u4, d2, w1, rho, g, th3)
    qn = q + dt / 6.0 * (q1d + 2.0 * q2d + 2.0 * q3d + q4d)
    un = u + dt / 6.0 * (u1d + 2.0 * u2d + 2.0 * u3d + u4d)
    qn[3:7] /= math.sqrt(qn[3] ** 2 + qn[4] ** 2 + qn[5] ** 2 + qn[6] ** 2)
    return qn, un


# --------------------------------------------------------------------------- the Python composition
def aft_panels(lattice) -> tuple[np.ndarray, np.ndarray]:
    """(mask (n,), arm (N,) m): the panels of every aircraft's tail and the tail arm of every aircraft.

    A panel is aft when it lies behind its aircraft's foremost panel by more than half of the aircraft's
    panel spread along body x, and that spread exceeds twice its largest strip chord (an aircraft without
    a tail has no aft panels, arm 0). The arm is the mean body-x distance from the other panels to the
    aft ones: a vertical gust front reaches the tail arm / V after the wing (the design's gust front)."""
    x = lattice.mid[:, 0]
    owner = lattice.owner
    aft = np.zeros(x.size, dtype=bool)
    arm = np.zeros(lattice.n_owners)
    for k in range(lattice.n_owners):
        sel = owner == k
        xk = x[sel]
        chord = float(lattice.strip_chord[lattice.strip_owner == k].max())
        spread = float(xk.max() - xk.min())
        if spread <= 2.0 * chord:
            continue
        a = (xk.max() - xk) > 0.5 * spread
        aft[np.flatnonzero(sel)[a]] = True
        arm[k] = float(xk[~a].mean() - xk[a].mean())
    return aft, arm


class FlightModel:
    """Nonlinear formation model of an airframe (loads and accelerations for given controls and wind)."""

    def __init__(self, af: Airframe, counts: PanelCounts | None = None, g_m_s2: float = fr.G0_M_S2):
        self.airframe = af
        self.formation = formation_from_airframe(af)
        self.aero = FormationAero(af, self.formation, counts)
        self.g_m_s2 = g_m_s2
        self.n = af.n
        self.control_names = channel_names(af.n)
        self._panel_owner = self.aero.lattice.owner
        self.panel_aft, self.tail_arm_m = aft_panels(self.aero.lattice)

    # ------------------------------------------------------------------ loads and accelerations
    def wind_body_from_vertical(self, q, wind_d_m_s, tail_d_m_s=None) -> np.ndarray:
        """Per-panel body-axis wind (n,3) of a vertical (NED down) wind per aircraft, (N,) m/s; with
        ``tail_d_m_s`` (N,) m/s, the aft panels (:attr:`panel_aft`: the tail) take that wind instead."""
        C = mb.body_attitudes(self.formation, q)
        w = np.asarray(wind_d_m_s, float)[self._panel_owner]
        if tail_d_m_s is not None:
            w = np.where(self.panel_aft, np.asarray(tail_d_m_s, float)[self._panel_owner], w)
        # body components of [0, 0, w] = w * (third row of C)
        return C[:, 2, :][self._panel_owner] * w[:, None]

    def loads(self, q, u, controls, wind_body_panels=None, rho_kg_m3: float | None = None):
        """(force_body (N,3) N, torque_body (N,3) N m, aerodynamic result) of all applied loads."""
        controls = np.asarray(controls, float)
        rho = density_kg_m3(-q[2]) if rho_kg_m3 is None else rho_kg_m3
        res = self.aero.evaluate(q, u, controls, rho, wind_body_panels)
        force = applied_loads(self.formation, q, res.force_body, controls[THRUST::CHANNELS_PER_AIRCRAFT], self.g_m_s2)
        return force, res.moment_body, res

    def accelerations(self, q, u, controls, wind_body_panels=None, rho_kg_m3: float | None = None):
        """udot (layout of u) for controls (5 N,) and an optional per-panel body wind."""
        force, torque, _ = self.loads(q, u, controls, wind_body_panels, rho_kg_m3)
        return mb.generalized_accelerations(self.formation, q, u, force, torque)

    # ------------------------------------------------------------------ Euler state
    @property
    def n_x(self) -> int:
        """Length of the Euler state: 6 + 2 (N-1) coordinates + 6 + 2 (N-1) speeds."""
        return 2 * self.formation.n_u

    def euler_state_names(self) -> list[str]:
        f = self.formation
        speeds = ["u", "v", "w", "p", "q", "r"] + [f"{j}dot" for j in f.joint_names()]
        return ["pN", "pE", "pD", "phi", "theta", "psi"] + f.joint_names() + speeds

    def q_u_from_euler_state(self, x):
        x = np.asarray(x, float)
        f = self.formation
        q = np.empty(f.n_q)
        q[0:3] = x[0:3]
        q[3:7] = fr.euler_to_quat(x[3], x[4], x[5])
        n_j = f.n_q - 7
        q[7:] = x[6:6 + n_j]
        u = x[6 + n_j:].copy()
        return q, u

    def euler_state_from_q_u(self, q, u) -> np.ndarray:
        eul = fr.euler_321(fr.quat_to_dcm(np.asarray(q[3:7], float)))
        return np.concatenate([q[0:3], eul, q[7:], u])

    def euler_state_derivative(self, x, controls, wind_d_m_s=None, tail_d_m_s=None) -> np.ndarray:
        """dx/dt of the Euler state for controls (5 N,) and vertical wind per aircraft (N,) m/s (on the
        tail, :attr:`panel_aft`, ``tail_d_m_s`` (N,) m/s instead when given)."""
        q, u = self.q_u_from_euler_state(x)
        if wind_d_m_s is None and tail_d_m_s is not None:
            wind_d_m_s = np.zeros(self.n)
        wind = None if wind_d_m_s is None else self.wind_body_from_vertical(q, wind_d_m_s, tail_d_m_s)
        ud = self.accelerations(q, u, controls, wind)
        phi, theta = x[3], x[4]
        p, qq, r = u[3], u[4], u[5]
        sp, cp, tt, ct = np.sin(phi), np.cos(phi), np.tan(theta), np.cos(theta)
        # paper Eq. 10 (3-2-1 Euler angle rates from body rates)
        eul_dot = [p + sp * tt * qq + cp * tt * r, cp * qq - sp * r, (sp * qq + cp * r) / ct]
        C = fr.quat_to_dcm(q[3:7])
        return np.concatenate([C @ u[0:3], eul_dot, u[6:], ud])


LoadsFn = Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(t_s, q, u) -> (force_body (N,3) N, torque_body (N,3) N m) of an extra model."""


@dataclass
class PlantState:
    """Time (s), generalized coordinates and speeds, and the thrust of every engine (N)."""

    t_s: float
    q: np.ndarray
    u: np.ndarray
    thrust_n: np.ndarray


@dataclass
class Plant:
    """Multibody formation with gravity and engines; more load models plug in through ``extra_loads``."""

    formation: mb.Formation
    engine: EngineModel
    g_m_s2: float = fr.G0_M_S2
    extra_loads: list[LoadsFn] = field(default_factory=list)

    @classmethod
    def from_airframe(cls, af: Airframe, **kw) -> "Plant":
        return cls(formation_from_airframe(af), EngineModel.from_airframe(af), **kw)

    def loads(self, t_s: float, q: np.ndarray, u: np.ndarray, thrust_n: np.ndarray):
        """Total applied force and torque on every aircraft (body axes, at the CG)."""
        other = np.zeros((self.formation.n, 3))
        torque = np.zeros_like(other)
        for model in self.extra_loads:
            f, m = model(t_s, q, u)
            other = other + f
            torque = torque + m
        return applied_loads(self.formation, q, other, thrust_n, self.g_m_s2), torque

    def derivatives(self, t_s: float, q, u, thrust_n, thrust_command_n):
        """(qdot, udot, thrust rate) of the full state."""
        force, torque = self.loads(t_s, q, u, thrust_n)
        return (mb.kinematics_rates(self.formation, q, u),
                mb.generalized_accelerations(self.formation, q, u, force, torque),
                self.engine.thrust_rate(thrust_n, thrust_command_n))

    def step(self, s: PlantState, dt_s: float, thrust_command_n) -> PlantState:
        """One RK4 step of ``dt_s`` with the thrust command held; the quaternion is renormalised."""
        cmd = np.broadcast_to(np.asarray(thrust_command_n, float), s.thrust_n.shape)
        h = dt_s
        k1 = self.derivatives(s.t_s, s.q, s.u, s.thrust_n, cmd)
        k2 = self.derivatives(s.t_s + h / 2, s.q + h / 2 * k1[0], s.u + h / 2 * k1[1], s.thrust_n + h / 2 * k1[2], cmd)
        k3 = self.derivatives(s.t_s + h / 2, s.q + h / 2 * k2[0], s.u + h / 2 * k2[1], s.thrust_n + h / 2 * k2[2], cmd)
        k4 = self.derivatives(s.t_s + h, s.q + h * k3[0], s.u + h * k3[1], s.thrust_n + h * k3[2], cmd)
        q = s.q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        q[3:7] /= np.linalg.norm(q[3:7])
        u = s.u + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        thrust = s.thrust_n + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        return PlantState(s.t_s + h, q, u, thrust)
