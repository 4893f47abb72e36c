"""The plant executive: one small driver that runs the models of the formation (JSBSim style).

Models, each with one job: mass geometry and equations of motion (:mod:`sitl.models.multibody`), gravity,
engines (:mod:`sitl.models.propulsion`), atmosphere (:mod:`autopilot.interface.atmosphere`) and, through ``extra_loads``,
anything that produces body-axis forces and torques (aerodynamics). The full state is
``x = [q, u, thrust_n]`` (docs/conventions.md for q and u; thrust of every engine in N); it is advanced
by fixed-step classical RK4 with every model re-evaluated at each stage and the controls held.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from sitl.models import multibody as mb
from autopilot.interface.airframe import Airframe, formation_mass_geometry
from sitl.models.propulsion import EngineModel

LoadsFn = Callable[[float, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(t_s, q, u) -> (force_body (N,3) N, torque_body (N,3) N m) of an extra model."""


def formation_from_airframe(af: Airframe) -> mb.Formation:
    """The multibody tree of an airframe (mass, inertia and wing-tip joint points)."""
    g = formation_mass_geometry(af)
    return mb.Formation.from_arrays(g["mass"], g["inertia"], g["joint_left"], g["joint_right"],
                                    root=af.root_index)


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
    g_m_s2: float = mb.G0_M_S2
    extra_loads: list[LoadsFn] = field(default_factory=list)

    @classmethod
    def from_airframe(cls, af: Airframe, **kw) -> "Plant":
        return cls(formation_from_airframe(af), EngineModel.from_airframe(af), **kw)

    def loads(self, t_s: float, q: np.ndarray, u: np.ndarray, thrust_n: np.ndarray):
        """Total applied force and torque on every aircraft (body axes, at the CG)."""
        force = mb.gravity_loads(self.formation, q, self.g_m_s2) + self.engine.loads(thrust_n)
        torque = np.zeros_like(force)
        for model in self.extra_loads:
            f, m = model(t_s, q, u)
            force = force + f
            torque = torque + m
        return force, torque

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
