"""Full-state LQR baseline on the inner-loop design plant (same 4 N + 4 states, same 2 N + 2 law inputs).

Bryson weights: Q = diag(1 / x_max^2) over the plant states, R = diag(1 / u_max^2) over the normalised
law inputs (u_max = 1: 10 deg for surfaces, 50 N for thrust, Eqs. 24-26). State maxima
(:data:`BRYSON_STATE_MAX`, SI): pitch and roll rates 5 deg/s, the yaw rate 0.64 deg/s (the yaw-rate limit),
angles (alpha, beta, gamma, Theta, Phi) 5 deg, airspeed 1.198 m/s, as the error normalisation of the
H-infinity design. The gain is the continuous LQR u_n = -K x; it is not flown (it needs every state),
it is the reference for what the plant allows: its disk margins (sitl.design.margins, with the actuators
and the 100 Hz sampling) are reported next to the H-infinity law's.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from .normalise import lookup

DEG = math.pi / 180.0

BRYSON_STATE_MAX: tuple[tuple[str, float], ...] = (
    (r"r_\d+", 0.64 * DEG),
    (r"[pq]_\d+", 5.0 * DEG),
    (r"V_\d+", 1.198),
    (r"(alpha|beta|gamma|Theta|Phi)_\d+", 5.0 * DEG),
)
"""Bryson maxima of the design states (SI), rules ``(regex, max)``."""


def bryson_lqr(G: ct.StateSpace, controls: list[str], state_max=BRYSON_STATE_MAX, input_max: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """(K, closed-loop poles) of the continuous LQR u = -K x for (A, B[:, controls]) of ``G`` (inputs
    normalised) with Q = diag(1/x_max^2), R = I / input_max^2."""
    xmax = np.array([float(lookup(s, state_max)) for s in G.state_labels])
    B = G.B[:, [G.input_index[u] for u in controls]]
    Q = np.diag(1.0 / xmax ** 2)
    R = np.eye(len(controls)) / input_max ** 2
    K, _, poles = ct.lqr(G.A, B, Q, R)
    return np.asarray(K), np.asarray(poles)


def state_feedback_loop(G: ct.StateSpace, K: np.ndarray, controls: list[str], dt: float
                        ) -> tuple[ct.StateSpace, ct.StateSpace]:
    """(plant with every state as output, named after the states; discrete static law u = K e with
    e = r - x at sample time dt) for :func:`sitl.design.margins.loop_margins`."""
    names = list(G.state_labels)
    B = G.B[:, [G.input_index[u] for u in controls]]
    plant = ct.ss(G.A, B, np.eye(G.nstates), np.zeros((G.nstates, len(controls))), inputs=list(controls),
                  outputs=names, states=names)
    law = ct.ss([], [], [], K, dt, inputs=[f"e_{x}" for x in names], outputs=list(controls))
    return plant, law
