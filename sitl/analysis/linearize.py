"""Numerical linearisation of the nonlinear formation model about trim, in the paper's states.

The model is differentiated by central differences in the Euler state of :mod:`sitl.plant`
(x = [pN, pE, pD, phi, theta, psi, joint angles, u]) and then transformed, with the Jacobian T of the
map to the paper's states, A_p = T A T^-1, B_p = T B, C_p = C T^-1. Paper states (Eq. 16), main
aircraft m (AC5 for hale10):

    [q_m, alpha_m, V_m, gamma_m, r_m, beta_m, p_m, Phi_m, (q_i, Theta_i, p_i, Phi_i) for i != m]

(44 for N = 10, 4 N + 4 in general; the paper's relative yaw angles DeltaPsi_i are not states here: the
joints lock the relative yaw, so they are functions of the joint angles). The navigation states
``x_N, y_E, H, Psi_m`` (m, m, m, rad) complete the full set. Rates in rad/s, angles in rad, V in m/s.

Inputs: the 5 N physical controls (:func:`autopilot.interface.channels.channel_names`: surface angles in rad,
thrust in N) and the vertical wind on every aircraft ``wind_d_k`` (m/s, NED down). Outputs: the
inner-loop set of design basis Sect. 4 (41 for hale10): pitch and roll rate of every aircraft and the
main aircraft's yaw rate, the bank differences dPhi_i = Phi_m - Phi_i, the pitch differences
dTheta_i = Theta_m - Theta_i left of the main aircraft and Theta_r - Theta_i right of the right pitch
reference r, the left pitch Theta_m, the right pitch Theta_r and the airspeed V_m.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from autopilot.interface import frames as fr

from autopilot.interface.airframe import Airframe
from sitl.analysis.trim import TrimResult, trim
from sitl.models import multibody as mb
from sitl.plant import FlightModel


def paper_state_names(n: int, main: int) -> list[str]:
    """Names of the 4 N + 4 paper states (Eq. 16) for N aircraft, main aircraft index ``main`` (0-based)."""
    m = main + 1
    names = [f"q_{m}", f"alpha_{m}", f"V_{m}", f"gamma_{m}", f"r_{m}", f"beta_{m}", f"p_{m}", f"Phi_{m}"]
    for k in range(n):
        if k != main:
            names += [f"q_{k + 1}", f"Theta_{k + 1}", f"p_{k + 1}", f"Phi_{k + 1}"]
    return names


def navigation_state_names(main: int) -> list[str]:
    return ["x_N", "y_E", "H", f"Psi_{main + 1}"]


def output_names(af: Airframe) -> list[str]:
    """Inner-loop outputs of design basis Sect. 4 for the airframe."""
    n, m, r = af.n, af.root_index, af.formation.right_pitch_reference - 1
    names = [f"q_{k + 1}" for k in range(n)] + [f"p_{k + 1}" for k in range(n)] + [f"r_{m + 1}"]
    names += [f"dPhi_{k + 1}" for k in range(n) if k != m]
    names += [f"dTheta_{k + 1}" for k in range(n) if k < m or k > r]
    names += [f"Theta_{m + 1}"] + ([f"Theta_{r + 1}"] if r != m else []) + [f"V_{m + 1}"]
    return names


def wind_names(n: int) -> list[str]:
    return [f"wind_d_{k + 1}" for k in range(n)]


def _aircraft_kinematics(model: FlightModel, x):
    """Euler angles (N,3) [phi, theta, psi], body rates (N,3) and root quantities from the Euler state."""
    q, u = model.q_u_from_euler_state(x)
    C = mb.body_attitudes(model.formation, q)
    eul = fr.euler_321(C)
    v, w = mb.body_velocities(model.formation, q, u)
    return q, u, C, eul, v, w


def paper_states(model: FlightModel, x) -> np.ndarray:
    """The paper's states followed by the navigation states, from the Euler state."""
    f = model.formation
    m = f.root
    q, u, C, eul, v, w = _aircraft_kinematics(model, x)
    vb = v[m]
    V = float(np.linalg.norm(vb))
    alpha = np.arctan2(vb[2], vb[0])
    beta = np.arcsin(vb[1] / V)
    v_down = (C[m] @ vb)[2]
    gamma = np.arcsin(-v_down / V)
    out = [w[m, 1], alpha, V, gamma, w[m, 2], beta, w[m, 0], eul[m, 0]]
    for k in range(f.n):
        if k != m:
            out += [w[k, 1], eul[k, 1], w[k, 0], eul[k, 0]]
    return np.array(out + [x[0], x[1], -x[2], eul[m, 2]])


def outputs(model: FlightModel, x) -> np.ndarray:
    """Inner-loop outputs (order of :func:`output_names`) from the Euler state."""
    af = model.airframe
    n, m, r = af.n, af.root_index, af.formation.right_pitch_reference - 1
    q, u, C, eul, v, w = _aircraft_kinematics(model, x)
    y = list(w[:, 1]) + list(w[:, 0]) + [w[m, 2]]
    y += [eul[m, 0] - eul[k, 0] for k in range(n) if k != m]
    y += [(eul[m, 1] if k < m else eul[r, 1]) - eul[k, 1] for k in range(n) if k < m or k > r]
    y += [eul[m, 1]] + ([eul[r, 1]] if r != m else []) + [float(np.linalg.norm(v[m]))]
    return np.array(y)


@dataclass
class LinearModel:
    """Linear model about trim (SI): full paper-state model and its 44-state (4 N + 4) reduction."""

    trim: TrimResult
    full: control.StateSpace
    reduced: control.StateSpace
    euler_A: np.ndarray
    euler_B: np.ndarray
    transform: np.ndarray

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.reduced.A)


def _jacobian(fun, x0, steps) -> np.ndarray:
    f0 = fun(x0)
    J = np.empty((f0.size, x0.size))
    for j in range(x0.size):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += steps[j]
        xm[j] -= steps[j]
        J[:, j] = (fun(xp) - fun(xm)) / (2 * steps[j])
    return J


def state_steps(model: FlightModel, rel: float = 1e-5) -> np.ndarray:
    """Perturbation of every Euler-state component: rel x (1 m, 1 rad, 10 m/s or 1 rad/s)."""
    f = model.formation
    n_j = f.n_q - 7
    s = np.concatenate([np.full(3, 1.0), np.full(3, 1.0), np.full(n_j, 1.0), np.full(3, 10.0),
                        np.full(3, 1.0), np.full(n_j, 1.0)])
    return rel * s


def jacobians(model: FlightModel, x0: np.ndarray, c0: np.ndarray, rel_step: float = 1e-5):
    """Central-difference Jacobians at the Euler state x0 and controls c0 (any point, not only trim).

    Returns (A, B) in the Euler state, the transform T to the paper's states, and (A_p, B_p, C_p) in the
    paper's states (A_p = T A T^-1, B_p = T B, C_p = C T^-1); B covers the 5 N controls and the N winds.
    """
    n = model.n
    w0 = np.zeros(n)
    dx = state_steps(model, rel_step)
    A = _jacobian(lambda x: model.euler_state_derivative(x, c0, w0), x0, dx)
    du = np.where(np.arange(5 * n) % 5 == 4, rel_step * 10.0, rel_step)  # thrust step in N
    Bc = _jacobian(lambda c: model.euler_state_derivative(x0, c, w0), c0, du)
    Bw = _jacobian(lambda w: model.euler_state_derivative(x0, c0, w), w0, np.full(n, rel_step * 10.0))
    B = np.hstack([Bc, Bw])
    T = _jacobian(lambda x: paper_states(model, x), x0, dx)
    Tinv = np.linalg.inv(T)
    Cx = _jacobian(lambda x: outputs(model, x), x0, dx)
    return A, B, T, (T @ A @ Tinv, T @ B, Cx @ Tinv)


def linearize(af: Airframe, model: FlightModel | None = None, trim_result: TrimResult | None = None,
              rel_step: float = 1e-5) -> LinearModel:
    """Linearise the formation about its trim by central differences (relative step ``rel_step``)."""
    model = model or FlightModel(af)
    tr = trim_result or trim(af, model)
    n = af.n
    x0 = model.euler_state_from_q_u(tr.q, tr.u)
    A, B, T, (Ap, Bp, Cp) = jacobians(model, x0, tr.controls.copy(), rel_step)
    names_x = paper_state_names(n, af.root_index) + navigation_state_names(af.root_index)
    names_u = model.control_names + wind_names(n)
    names_y = output_names(af)
    D = np.zeros((Cp.shape[0], Bp.shape[1]))
    full = control.ss(Ap, Bp, Cp, D, states=names_x, inputs=names_u, outputs=names_y, name=f"{af.name}_full")
    k = 4 * n + 4
    reduced = control.ss(Ap[:k, :k], Bp[:k], Cp[:, :k], D, states=names_x[:k], inputs=names_u,
                         outputs=names_y, name=f"{af.name}_reduced")
    return LinearModel(tr, full, reduced, A, B, T)


def tail_wind_columns(model: FlightModel, lm: LinearModel, rel_step: float = 1e-5) -> np.ndarray:
    """B of the vertical wind on every aircraft's tail alone (:attr:`sitl.plant.FlightModel.panel_aft`),
    (n_paper_states + 4, N) in the paper's states: the part of ``wind_d_k``'s column that a gust front
    brings tail arm / V later than the wing (sitl.design.design_plant.with_gust_front)."""
    tr, n = lm.trim, model.n
    x0 = model.euler_state_from_q_u(tr.q, tr.u)
    c0 = tr.controls.copy()
    Bt = _jacobian(lambda w: model.euler_state_derivative(x0, c0, np.zeros(n), w), np.zeros(n),
                   np.full(n, rel_step * 10.0))
    return lm.transform @ Bt


def eigen_summary(eigs: np.ndarray, tol: float = 1e-9) -> dict:
    """Counts of real and complex eigenvalues and of unstable ones (complex pairs counted once)."""
    real = eigs[np.abs(eigs.imag) <= tol]
    cplx = eigs[eigs.imag > tol]
    return {"n_real": int(real.size), "n_real_unstable": int(np.sum(real.real > tol)),
            "n_complex_pairs": int(cplx.size), "n_complex_unstable": int(np.sum(cplx.real > tol)),
            "n_unstable": int(np.sum(eigs.real > tol))}


def save_npz(lm: LinearModel, path) -> None:
    """Write the linear model to ``path`` (npz; written to a temporary file, then renamed)."""
    from autopilot.interface.atomic import atomic_write

    with atomic_write(path) as fh:
        np.savez(fh, A=lm.full.A, B=lm.full.B, C=lm.full.C, D=lm.full.D,
                 states=np.array(lm.full.state_labels), inputs=np.array(lm.full.input_labels),
                 outputs=np.array(lm.full.output_labels), n_reduced=4 * lm.trim.pitch_rad.size + 4,
                 trim_controls=lm.trim.controls, trim_q=lm.trim.q, trim_u=lm.trim.u)
