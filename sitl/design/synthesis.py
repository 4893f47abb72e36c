"""Generalized plant of the mixed-sensitivity problem (paper Fig. 4, Eq. 23) and H-infinity synthesis.

Plant (normalised, Eq. 26): x' = A x + B_u u + B_d d,  y = C x + D_u u + D_d d. The additive
uncertainty (Eq. 29) acts from the uncertain inputs u_A = S_A u to the uncertain outputs:

    y_P = y + E u_Delta,   z_A = W_A S_A u,   u_Delta = Delta z_A

with E the columns of I selecting the uncertain outputs and S_A the rows of I selecting the uncertain
inputs. The controller sees the tracking errors, u = K e:

    exogenous inputs  w = [r, d, u_Delta]      (inputs named r_<y>, <d>, ud_<y>)
    control inputs    u                        (the plant's control names)
    exogenous outputs z = [W_S e, W_u u, W_A S_A u]   (zS_<y>, zu_<u>, zA_<u>)
    measurements      e = r - y_P              (e_<y>)

Synthesis minimises gamma in ||F_l(P, K)||_inf < gamma (Eq. 23) with SLICOT sb10ad (the routine
behind ``control.hinfsyn``; gamma bisection, then the central controller of order n_P), or, for a
given gamma, with sb10fd. Optional regularisation (the usual fix when the jw-axis rank conditions (A3)/(A4) fail, e.g.
plant poles on or near the imaginary axis not reached by d): a fictitious input eps I into every
plant state (inputs reg_<x>) and a fictitious output eps I of every plant state (zreg_<x>).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg as sla
import slycot
from slycot.exceptions import SlycotArithmeticError


@dataclass(frozen=True)
class GeneralizedPlant:
    """P of Fig. 4 with its partition: the last ``n_con`` inputs are u, the last ``n_meas`` outputs e."""

    P: ct.StateSpace
    n_meas: int
    n_con: int
    outputs: tuple[str, ...]
    controls: tuple[str, ...]
    disturbances: tuple[str, ...]
    delta_outputs: tuple[str, ...]
    delta_inputs: tuple[str, ...]
    regularisation: float


def generalized_plant(G: ct.StateSpace, W_S: ct.StateSpace, W_u: ct.StateSpace, W_A: ct.StateSpace,
                      controls: list[str], disturbances: list[str], delta_outputs: list[str],
                      delta_inputs: list[str], regularisation: float = 0.0) -> GeneralizedPlant:
    """Assemble P (see module docstring). W_S is n_y x n_y over G's outputs, W_u over ``controls``,
    W_A over ``delta_inputs`` (the rows of Delta are ``delta_outputs``)."""
    ys, us, ds = list(G.output_labels), list(controls), list(disturbances)
    iu = [G.input_index[u] for u in us]
    idd = [G.input_index[d] for d in ds]
    E = np.eye(len(ys))[:, [G.output_index[y] for y in delta_outputs]]
    S_A = np.eye(len(us))[[us.index(u) for u in delta_inputs]]
    for W, n_in, label in ((W_S, len(ys), "W_S"), (W_u, len(us), "W_u"), (W_A, len(delta_inputs), "W_A")):
        if W.ninputs != n_in or W.noutputs != n_in:
            raise ValueError(f"{label} must be {n_in} x {n_in}, got {W.noutputs} x {W.ninputs}")
    A, C = G.A, G.C
    Bu, Bd, Du, Dd = G.B[:, iu], G.B[:, idd], G.D[:, iu], G.D[:, idd]
    nx, ny, nu, nd, nD = A.shape[0], len(ys), len(us), len(ds), E.shape[1]
    nr = nx if regularisation > 0.0 else 0
    Z = np.zeros

    a = sla.block_diag(A, W_S.A, W_u.A, W_A.A)
    a[nx:nx + W_S.nstates, :nx] = -W_S.B @ C
    # input columns: r, d, u_Delta, reg, u
    b_x = np.hstack([Z((nx, ny)), Bd, Z((nx, nD)), regularisation * np.eye(nx)[:, :nr], Bu])
    b_s = W_S.B @ np.hstack([np.eye(ny), -Dd, -E, Z((ny, nr)), -Du])
    b_u = np.hstack([Z((W_u.nstates, ny + nd + nD + nr)), W_u.B])
    b_a = np.hstack([Z((W_A.nstates, ny + nd + nD + nr)), W_A.B @ S_A])
    b = np.vstack([b_x, b_s, b_u, b_a])
    e_row = np.hstack([np.eye(ny), -Dd, -E, Z((ny, nr)), -Du])
    c = np.vstack([
        np.hstack([-W_S.D @ C, W_S.C, Z((ny, W_u.nstates + W_A.nstates))]),
        np.hstack([Z((nu, nx + W_S.nstates)), W_u.C, Z((nu, W_A.nstates))]),
        np.hstack([Z((nD, nx + W_S.nstates + W_u.nstates)), W_A.C]),
        np.hstack([regularisation * np.eye(nx)[:nr], Z((nr, a.shape[0] - nx))]),
        np.hstack([-C, Z((ny, a.shape[0] - nx))]),
    ])
    d = np.vstack([
        W_S.D @ e_row,
        np.hstack([Z((nu, ny + nd + nD + nr)), W_u.D]),
        np.hstack([Z((nD, ny + nd + nD + nr)), W_A.D @ S_A]),
        Z((nr, ny + nd + nD + nr + nu)),
        e_row,
    ])
    xs = list(G.state_labels)
    P = ct.ss(a, b, c, d, name="P",
              inputs=[f"r_{y}" for y in ys] + ds + [f"ud_{y}" for y in delta_outputs]
              + [f"reg_{x}" for x in xs[:nr]] + us,
              outputs=[f"zS_{y}" for y in ys] + [f"zu_{u}" for u in us] + [f"zA_{u}" for u in delta_inputs]
              + [f"zreg_{x}" for x in xs[:nr]] + [f"e_{y}" for y in ys],
              states=xs + list(W_S.state_labels) + list(W_u.state_labels) + list(W_A.state_labels))
    return GeneralizedPlant(P, ny, nu, tuple(ys), tuple(us), tuple(ds), tuple(delta_outputs),
                            tuple(delta_inputs), regularisation)


@dataclass(frozen=True)
class Synthesis:
    """H-infinity controller u = K e (inputs e_<y>, outputs the controls), closed loop F_l(P, K), gamma."""

    K: ct.StateSpace
    closed_loop: ct.StateSpace
    gamma: float
    rcond: np.ndarray

    @property
    def order(self) -> int:
        """Controller order (= order of P for the central controller; paper: 191)."""
        return self.K.nstates


def with_input_disturbance(G: ct.StateSpace, controls: list[str], W_I: ct.StateSpace,
                           prefix: str = "di_") -> ct.StateSpace:
    """G with extra inputs ``di_<u>`` that add W_I(s) di to the control inputs ``controls`` (the
    input-disturbance / input-multiplicative-uncertainty channels: with them in w and W_u u in z the
    synthesis bounds W_u T_i W_I, T_i = K G (I + K G)^-1 the input complementary sensitivity, and through
    the error outputs W_S S_o G W_I). W_I is diagonal over ``controls`` (inputs and outputs in that order);
    its states are appended to G's (names wI_...)."""
    iu = [G.input_index[u] for u in controls]
    nx, nw = G.nstates, W_I.nstates
    A = np.block([[G.A, G.B[:, iu] @ W_I.C], [np.zeros((nw, nx)), W_I.A]])
    B = np.block([[G.B, G.B[:, iu] @ W_I.D], [np.zeros((nw, G.ninputs)), W_I.B]])
    C = np.hstack([G.C, G.D[:, iu] @ W_I.C])
    D = np.hstack([G.D, G.D[:, iu] @ W_I.D])
    return ct.ss(A, B, C, D, inputs=list(G.input_labels) + [prefix + u for u in controls],
                 outputs=list(G.output_labels), states=list(G.state_labels) + [f"wI_x{i}" for i in range(nw)],
                 name=G.name)


def synthesize(gp: GeneralizedPlant, gamma: float | None = None, gamma_start: float = 1e4,
               gtol: float = 1e-3, suboptimal_routine: str = "sb10fd") -> Synthesis:
    """H-infinity controller for P: optimal (``gamma`` None) or suboptimal at the given ``gamma``.

    Optimal: SLICOT sb10ad by bisection (JOB = 1) from ``gamma_start`` (raised x100 until admissible)
    to within GTOL = ``gtol``; the controller is the central one at the last admissible gamma.
    ``control.hinfsyn`` calls the same routine with fixed settings (gamma0 = 1e100, bisection then
    scanning, GTOL = sqrt(eps)); on the test plants that scan ends so close to the optimum that the
    controller is ill-conditioned (X-Riccati rcond ~ 1e-19, ||F_l(P, K)|| ~26 x gamma) and it is ~100 x
    slower, so sb10ad is called directly. Suboptimal: sb10fd at ``gamma`` (MATLAB hinfsyn's gamTry), or
    with ``suboptimal_routine='sb10ad'`` its JOB = 4 (same central controller, several times faster on
    the 200-state plants).
    """
    P = gp.P
    n, m, p = P.nstates, P.ninputs, P.noutputs
    if gamma is None:
        g0 = gamma_start
        while True:
            try:
                out = slycot.sb10ad(n, m, p, gp.n_con, gp.n_meas, g0, P.A, P.B, P.C, P.D, job=1, gtol=gtol)
                break
            except SlycotArithmeticError as exc:
                if exc.info not in (6, 7, 8, 12) or g0 > 1e12:
                    raise
                g0 *= 100.0
        gam, (ak, bk, ck, dk), rcond = out[0], out[1:5], out[9]
    elif suboptimal_routine == "sb10ad":  # JOB = 4: the central controller at the given gamma only
        out = slycot.sb10ad(n, m, p, gp.n_con, gp.n_meas, gamma, P.A, P.B, P.C, P.D, job=4)
        gam, (ak, bk, ck, dk), rcond = gamma, out[1:5], out[9]
    else:
        ak, bk, ck, dk, rcond = slycot.sb10fd(n, m, p, gp.n_con, gp.n_meas, gamma, P.A, P.B, P.C, P.D)
        gam = gamma
    K = ct.ss(ak, bk, ck, dk, inputs=list(P.output_labels[-gp.n_meas:]),
              outputs=list(gp.controls), states=[f"xK_{i}" for i in range(ak.shape[0])], name="K")
    return Synthesis(K, lft(P, K), float(gam), np.asarray(rcond))


def with_disk_margin_channel(gp: GeneralizedPlant, weight: float, prefix: str = "di_", input_scale: float = 1.0
                             ) -> GeneralizedPlant:
    """gp with the outputs zdm_<u> = (weight / c) (u + c d_u / 2) added before the measurements, d_u the
    inputs ``prefix<u>`` of a plant built by :func:`with_input_disturbance` with W_I = c I (c =
    ``input_scale``). From d_u the closed loop maps to zdm by weight (S_i - I/2), S_i = (I + K G)^-1 the
    input sensitivity, whose peak is 1 / the unstructured input disk margin (balanced skew;
    sitl.design.margins): ||F_l(P, K)|| <= gamma then gives an input disk margin >= weight / gamma. The
    split matters for the other channels: the control signal itself is penalised by weight / c (from the
    references and gusts), the plant sees input disturbances of size c."""
    P = gp.P
    ins = list(P.input_labels)
    id_ = [ins.index(prefix + u) for u in gp.controls]
    iu = [ins.index(u) for u in gp.controls]
    nu = len(gp.controls)
    c = np.zeros((nu, P.nstates))
    d = np.zeros((nu, P.ninputs))
    d[np.arange(nu), id_] = 0.5 * weight
    d[np.arange(nu), iu] = weight / input_scale
    nz = P.noutputs - gp.n_meas
    C = np.vstack([P.C[:nz], c, P.C[nz:]])
    D = np.vstack([P.D[:nz], d, P.D[nz:]])
    outs = list(P.output_labels[:nz]) + [f"zdm_{u}" for u in gp.controls] + list(P.output_labels[nz:])
    Pn = ct.ss(P.A, P.B, C, D, inputs=ins, outputs=outs, states=list(P.state_labels), name=P.name)
    return GeneralizedPlant(Pn, gp.n_meas, gp.n_con, gp.outputs, gp.controls, gp.disturbances, gp.delta_outputs,
                            gp.delta_inputs, gp.regularisation)


def gamma_bisection(gp: GeneralizedPlant, gamma_hi: float = 1e3, rtol: float = 0.02, max_iter: int = 40,
                    lo_ratio: float = 20.0) -> tuple[float, Synthesis]:
    """Smallest admissible gamma to relative tolerance ``rtol`` by bisection (in log gamma) over the
    suboptimal problem (sb10ad JOB = 4 at each trial: feasible iff the routine returns a controller
    with a stable closed loop); ``gamma_hi`` is raised x10 until admissible. Returns (gamma, its
    central controller); the search starts on [gamma_hi / lo_ratio, gamma_hi]. Each trial costs one pair of Riccati solves, so this is several times faster
    than sb10ad's own bisection (JOB = 1) on the 200-state plants."""

    def trial(g):
        try:
            syn = synthesize(gp, gamma=g, suboptimal_routine="sb10ad")
        except (SlycotArithmeticError, ValueError, np.linalg.LinAlgError):
            return None
        if syn.closed_loop.nstates and np.max(np.linalg.eigvals(syn.closed_loop.A).real) >= 0.0:
            return None
        return syn

    hi, best = gamma_hi, None
    for _ in range(12):
        best = trial(hi)
        if best is not None:
            break
        hi *= 10.0
    if best is None:
        raise ValueError(f"no admissible gamma up to {hi:g}")
    lo = hi / lo_ratio
    for _ in range(max_iter):
        if hi / lo < 1.0 + rtol:
            break
        mid = float(np.sqrt(lo * hi))
        syn = trial(mid)
        if syn is None:
            lo = mid
        else:
            hi, best = mid, syn
    return hi, best


def lft(P: ct.StateSpace, K: ct.StateSpace) -> ct.StateSpace:
    """Lower LFT F_l(P, K): K's inputs are P's last K.ninputs outputs, K's outputs P's last K.noutputs
    inputs; returns the map from the remaining inputs to the remaining outputs, names kept."""
    nm, nc = K.ninputs, K.noutputs
    nw, nz = P.ninputs - nc, P.noutputs - nm
    A, B1, B2 = P.A, P.B[:, :nw], P.B[:, nw:]
    C1, C2 = P.C[:nz], P.C[nz:]
    D11, D12, D21, D22 = P.D[:nz, :nw], P.D[:nz, nw:], P.D[nz:, :nw], P.D[nz:, nw:]
    # u = Ck xk + Dk v, v = C2 x + D21 w + D22 u  ->  u = F (Ck xk + Dk C2 x + Dk D21 w)
    F = np.linalg.inv(np.eye(nc) - K.D @ D22)
    u_x, u_k, u_w = F @ K.D @ C2, F @ K.C, F @ K.D @ D21
    v_x, v_k, v_w = C2 + D22 @ u_x, D22 @ u_k, D21 + D22 @ u_w
    a = np.block([[A + B2 @ u_x, B2 @ u_k], [K.B @ v_x, K.A + K.B @ v_k]])
    b = np.vstack([B1 + B2 @ u_w, K.B @ v_w])
    c = np.hstack([C1 + D12 @ u_x, D12 @ u_k])
    d = D11 + D12 @ u_w
    return ct.ss(a, b, c, d, inputs=list(P.input_labels[:nw]), outputs=list(P.output_labels[:nz]),
                 states=list(P.state_labels) + list(K.state_labels), name="F_l(P,K)")
