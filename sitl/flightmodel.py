"""The nonlinear flight model used by trim, linearisation and the design toolchain.

It couples the multibody equations (:mod:`sitl.models.multibody`), the formation vortex lattice
(:mod:`sitl.models.aerodynamics`), gravity, thrust and the atmosphere, with the controls taken as the actual
surface angles and thrusts (actuator and engine dynamics are left out, as in the paper's linear model).

Two state layouts:

- the simulation state (q, u) of docs/conventions.md (root attitude as a quaternion);
- the *Euler state* ``x = [pN, pE, pD, phi, theta, psi, joint angles..., u...]`` (m, rad, m/s, rad/s),
  where the root attitude is 3-2-1 Euler angles; its time derivative uses paper Eq. 10 for the angles.
  Linearisation is done in this layout and then transformed to the paper's states (Eq. 16).

Disturbance inputs are the vertical wind on each aircraft, ``wind_d_k`` (m/s, NED down component,
uniform over that aircraft's panels: an updraft is negative).
"""

from __future__ import annotations

import numpy as np

from sitl.models import multibody as mb
from sitl.models.aerodynamics import THRUST, FormationAero, PanelCounts, control_names
from autopilot.interface.airframe import Airframe
from autopilot.interface.atmosphere import density_kg_m3
from .plant import formation_from_airframe


class FlightModel:
    """Nonlinear formation model of an airframe (loads and accelerations for given controls and wind)."""

    def __init__(self, af: Airframe, counts: PanelCounts | None = None, g_m_s2: float = mb.G0_M_S2):
        self.airframe = af
        self.formation = formation_from_airframe(af)
        self.aero = FormationAero(af, self.formation, counts)
        self.g_m_s2 = g_m_s2
        self.n = af.n
        self.control_names = control_names(af.n)
        self._panel_owner = self.aero.lattice.owner

    # ------------------------------------------------------------------ loads and accelerations
    def wind_body_from_vertical(self, q, wind_d_m_s) -> np.ndarray:
        """Per-panel body-axis wind (n,3) of a vertical (NED down) wind per aircraft, (N,) m/s."""
        C = mb.body_attitudes(self.formation, q)
        w = np.asarray(wind_d_m_s, float)
        # body components of [0, 0, w] = w * (third row of C)
        return (C[:, 2, :] * w[:, None])[self._panel_owner]

    def loads(self, q, u, controls, wind_body_panels=None, rho_kg_m3: float | None = None):
        """(force_body (N,3) N, torque_body (N,3) N m, aerodynamic result) of all applied loads."""
        controls = np.asarray(controls, float)
        rho = density_kg_m3(-q[2]) if rho_kg_m3 is None else rho_kg_m3
        res = self.aero.evaluate(q, u, controls, rho, wind_body_panels)
        force = res.force_body + mb.gravity_loads(self.formation, q, self.g_m_s2)
        force[:, 0] += controls[THRUST::5]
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
        q[3:7] = mb.euler_to_quat(x[3], x[4], x[5])
        n_j = f.n_q - 7
        q[7:] = x[6:6 + n_j]
        u = x[6 + n_j:].copy()
        return q, u

    def euler_state_from_q_u(self, q, u) -> np.ndarray:
        eul = mb.euler_321(mb.quat_to_dcm(np.asarray(q[3:7], float)))
        return np.concatenate([q[0:3], eul, q[7:], u])

    def euler_state_derivative(self, x, controls, wind_d_m_s=None) -> np.ndarray:
        """dx/dt of the Euler state for controls (5 N,) and vertical wind per aircraft (N,) m/s."""
        q, u = self.q_u_from_euler_state(x)
        wind = None if wind_d_m_s is None else self.wind_body_from_vertical(q, wind_d_m_s)
        ud = self.accelerations(q, u, controls, wind)
        phi, theta = x[3], x[4]
        p, qq, r = u[3], u[4], u[5]
        sp, cp, tt, ct = np.sin(phi), np.cos(phi), np.tan(theta), np.cos(theta)
        # paper Eq. 10 (3-2-1 Euler angle rates from body rates)
        eul_dot = [p + sp * tt * qq + cp * tt * r, cp * qq - sp * r, (sp * qq + cp * r) / ct]
        C = mb.quat_to_dcm(q[3:7])
        return np.concatenate([C @ u[0:3], eul_dot, u[6:], ud])
