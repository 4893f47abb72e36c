"""The outer lateral loops on the inner closed loop: the paper's bank loop (gain intervals, step and PI
responses; its root locus is :mod:`sitl.design.paper_bank_loop`) and the heading loop with the PI bank
gains (the flight code's cascade, autopilot.guidance.OuterLoops, linear, with its parameters' defaults)."""

from __future__ import annotations

import control as ct
import numpy as np

from autopilot.interface.frames import G0_M_S2 as G0
from autopilot.params import BY_NAME
from sitl.analysis.linearize import paper_state_names

from . import robustness as rb
from .design_plant import order_controller

def _bank_loop(g_bank: ct.StateSpace, k: float) -> ct.StateSpace:
    """Phi_cmd -> Phi_main with dxi/dt = k (Phi_cmd - Phi) around the path xi_bank -> Phi_main."""
    return ct.feedback(ct.series(ct.ss([[0.0]], [[1.0]], [[k]], [[0.0]]), g_bank), 1)


def full_order_bank_limit(g_bank: ct.StateSpace, gains=None, tol: float = 1e-4) -> float:
    """Largest gain of the grid (1/s) of the first interval of gains for which the bank loop
    dxi/dt = k (Phi_cmd - Phi) closed around the full-order path xi_bank -> Phi_main adds no instability
    (see :func:`bank_gain_interval`); 0 if none."""
    return bank_gain_interval(g_bank, gains, tol)[1]


def bank_gain_interval(g_bank: ct.StateSpace, gains=None, tol: float = 1e-4) -> tuple[float, float]:
    """(lowest, highest) gain (1/s) of the first interval of the grid whose full-order bank loop adds no
    instability: its largest real part stays below max(0, that of the path) + ``tol`` ((0, 0) if none).
    With the washout the path keeps a slow divergence (hale10: ~+0.0016 1/s, a yaw/heading mode that
    Phi_main feedback does not reach; the heading law has to), hence the bound relative to the path."""
    gains = np.logspace(-3, 1, 81) if gains is None else np.asarray(gains, float)
    bound = max(0.0, float(np.max(g_bank.poles().real)) if g_bank.nstates else 0.0) + tol
    lo = hi = 0.0
    for k in gains:
        if np.max(np.linalg.eigvals(_bank_loop(g_bank, k).A).real) < bound:
            lo = lo or float(k)
            hi = float(k)
        elif lo:
            break
    return lo, hi


def bank_gain_by_response(g_bank: ct.StateSpace, k_max: float, gains=None, horizon_s: float = 120.0,
                          overshoot_max_pct: float = 20.0) -> dict:
    """The bank-loop gain (1/s) with the fastest 10-90 % rise of Phi_main after a Phi_cmd step among the
    gains up to ``k_max`` whose overshoot stays below ``overshoot_max_pct`` (linear, full order, with
    the washout, over ``horizon_s``); the smallest grid gain if none qualifies."""
    gains = np.logspace(-3, 1, 81) if gains is None else np.asarray(gains, float)
    k_lo, k_hi = bank_gain_interval(g_bank, gains)
    gains = gains[(gains >= k_lo * (1 - 1e-9)) & (gains <= min(k_hi, k_max) * (1 + 1e-9))] if k_hi > 0 else gains[:1]
    t = np.linspace(0.0, horizon_s, 2401)
    best = None
    for k in gains:
        y = np.asarray(ct.step_response(_bank_loop(g_bank, k), t).outputs).reshape(-1)
        final = float(np.mean(y[t >= 0.8 * horizon_s]))
        if not np.isfinite(final) or final <= 0.1:
            continue
        over = 100.0 * (float(y.max()) - final) / final
        if np.any(y >= 0.9 * final) and np.any(y >= 0.1 * final):
            rise = float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)])
        else:
            continue
        row = {"gain": float(k), "rise_s": rise, "overshoot_pct": over, "final": final}
        if over <= overshoot_max_pct and (best is None or rise < best["rise_s"]):
            best = row
    return best or {"gain": float(gains[0]), "rise_s": None, "overshoot_pct": None, "final": None}


BANK_KP_GRID = (0.0, 0.005, 0.01, 0.02, 0.05)
BANK_KI_GRID = (0.0, 0.0005, 0.001, 0.002, 0.005)
"""Grids of the PI bank-gain search, capped at kp 0.05, ki 0.005 1/s by what flew on the nonlinear plant:
the linear full-order loop of hale10 stays stable up to kp 5 (integral alone: 0.126), but in 0.3 m/s
rms turbulence kp 0.2 / ki 0.01 and the integral 0.01 alone diverged within 160 s even with perfect
feedback (the heading law closes a loop around the bank loop that this analysis leaves out), and with
the real estimator (bank errors of 1-3 deg in turbulence) kp 0.5 .. 5 diverged within 70 s in calm air;
kp 0.05 / ki 0.005 flew 300 s of turbulence and the 95 deg turn."""


def bank_pi_by_response(g_bank: ct.StateSpace, kps=BANK_KP_GRID, kis=BANK_KI_GRID, horizon_s: float = 120.0,
                        overshoot_max_pct: float = 20.0, tol: float = 1e-4) -> dict:
    """PI bank law xi_bank = kp e + ki/s e, e = Phi_cmd - Phi_main, on the full-order path: among the grid
    pairs whose loop is stable (max real part < ``tol``; the -0.005 weight artefact stays), whose step
    response settles within 20 % of the command (final value 0.8 .. 1.2) and overshoots by at most
    ``overshoot_max_pct``, the one with the fastest 10-90 % rise. Falls back on the smallest stable
    pair (or kp = ki = 0) with ``criterion_met`` False."""
    t = np.linspace(0.0, horizon_s, 1201)
    best, fallback = None, None
    for kp in kps:
        for ki in kis:
            if kp == 0.0 and ki == 0.0:
                continue
            loop = ct.feedback(ct.series(ct.ss([[0.0]], [[1.0]], [[ki]], [[kp]]), g_bank), 1)
            max_re = float(np.max(np.linalg.eigvals(loop.A).real))
            if max_re >= tol:
                continue
            y = np.asarray(ct.step_response(loop, t).outputs).reshape(-1)
            final = float(np.mean(y[t >= 0.9 * horizon_s]))
            if not np.isfinite(final) or not 0.8 <= final <= 1.2:
                continue
            over = 100.0 * (float(y.max()) - final) / final
            rise = float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)])
            row = {"kp": float(kp), "ki": float(ki), "rise_s": rise, "overshoot_pct": over, "final": final,
                   "max_real": max_re, "criterion_met": True}
            fallback = fallback or dict(row, criterion_met=False)
            if over <= overshoot_max_pct and (best is None or rise < best["rise_s"]):
                best = row
    return best or fallback or {"kp": 0.0, "ki": 0.0, "rise_s": None, "overshoot_pct": None,
                                "final": None, "max_real": None, "criterion_met": False}


def _loop_with_bank_output(af, G, Gn, K, controls, outputs):
    """The loop broken at the law's error input: (main aircraft number, open loop e -> [y; Phi_main] with
    u = K e and y = Gu u, the unit feedback matrix [I 0] from [y; Phi] to e, number of outputs)."""
    m = af.root_index + 1
    names = paper_state_names(af.n, af.root_index)
    c_phi = np.zeros((1, G.nstates))
    c_phi[0, names.index(f"Phi_{m}")] = 1.0
    Gu = rb._sub(Gn, outputs, controls)
    Kc = order_controller(K, controls, outputs)
    n_y = len(outputs)
    Ka = ct.ss(Kc.A, Kc.B, Kc.C, Kc.D)
    Ga = ct.ss(Gu.A, Gu.B, np.vstack([Gu.C, c_phi]), np.vstack([Gu.D, np.zeros((1, Gu.ninputs))]))
    fb = np.zeros((n_y, n_y + 1))
    fb[:, :n_y] = np.eye(n_y)
    return m, ct.series(Ka, Ga), fb, n_y


def bank_path(lm, af, G, Gn, D_u, D_e, K, controls, outputs, washout_s: float | None = BY_NAME["WASHOUT_TD"].default
               ) -> ct.StateSpace:
    """SISO inner closed loop from xi_bank (rad: theta_left,cmd = +xi, theta_right,cmd = -xi) to Phi_main,
    with the yaw-rate feedback through the washout T_D s / (T_D s + 1) (``washout_s`` = T_D, s; default
    the flight code's WASHOUT_TD) as autopilot.guidance flies it with ``yaw_feedback='washout'``;
    ``washout_s`` None: plain feedback, the path of the default ``yaw_feedback='coordinated'``, whose yaw
    reference g sin(Phi_cmd)/V is a feedforward that does not change the loop's poles."""
    m, ol_sys, fb, n_y = _loop_with_bank_output(af, G, Gn, K, controls, outputs)
    if washout_s:
        # washout on r: out = r - x, x' = (r - x) / T_D
        i_r = outputs.index("r")
        b = np.zeros((1, n_y + 1))
        b[0, i_r] = 1.0 / washout_s
        c = np.zeros((n_y, 1))
        c[i_r, 0] = -1.0
        H = ct.ss([[-1.0 / washout_s]], b, c, fb)
    else:
        H = ct.ss([], [], [], fb)
    cl = ct.feedback(ol_sys, H, sign=-1)  # r -> [y; Phi] with e = r - H y
    r = np.zeros((n_y, 1))
    de = np.diag(D_e)
    r[outputs.index("theta_left"), 0] = 1.0 / de[outputs.index("theta_left")]
    r[outputs.index("theta_right"), 0] = -1.0 / de[outputs.index("theta_right")]
    sel = np.zeros((1, n_y + 1))
    sel[0, -1] = 1.0
    sys = ct.ss(cl.A, cl.B @ r, sel @ cl.C, sel @ cl.D @ r, inputs=["xi_bank"], outputs=[f"Phi_{m}"])
    return ct.minreal(sys, verbose=False) if sys.nstates > 0 else sys


def lateral_paths(lm, af, G, Gn, D_u, D_e, K, controls, outputs) -> ct.StateSpace:
    """Inner closed loop (plain yaw-rate feedback) from [xi_bank (rad), r_ref (rad/s)] to [Phi_main (rad),
    r (rad/s)]: theta_left,cmd = +xi, theta_right,cmd = -xi, the yaw-rate reference r_ref."""
    m, ol_sys, fb, n_y = _loop_with_bank_output(af, G, Gn, K, controls, outputs)
    cl = ct.feedback(ol_sys, ct.ss([], [], [], fb), sign=-1)
    de = np.diag(D_e)
    i_l, i_r, i_y = outputs.index("theta_left"), outputs.index("theta_right"), outputs.index("r")
    r = np.zeros((n_y, 2))
    r[i_l, 0], r[i_r, 0], r[i_y, 1] = 1.0 / de[i_l], -1.0 / de[i_r], 1.0 / de[i_y]
    sel = np.zeros((2, n_y + 1))
    sel[0, -1] = 1.0
    sel[1, i_y] = de[i_y]
    return ct.ss(cl.A, cl.B @ r, sel @ cl.C, sel @ cl.D @ r, inputs=["xi_bank", "r_ref"], outputs=[f"Phi_{m}", "r"])


def heading_loop(paths: ct.StateSpace, kp: float, ki: float, k_psi: float, airspeed_m_s: float) -> ct.StateSpace:
    """psi_cmd -> [psi, Phi_main] with the outer loops of autopilot.guidance (unlimited, linear): heading law
    Phi_cmd = k_psi (psi_cmd - psi), PI bank loop xi = kp e + x_i, x_i' = ki e, e = Phi_cmd - Phi, the
    coordinated-turn yaw reference r_ref = (g / V) Phi_cmd, and psi' = r (small angles)."""
    A, B, C, D = paths.A, paths.B, paths.C, paths.D
    n = A.shape[0]
    c = G0 / airspeed_m_s
    # u = [xi, r_ref] = N z + m Phi + q psi_cmd,   z = [x, x_i, psi]
    N = np.zeros((2, n + 2))
    N[0, n], N[0, n + 1], N[1, n + 1] = 1.0, -kp * k_psi, -c * k_psi
    mv = np.array([[-kp], [0.0]])
    q = np.array([[kp * k_psi], [c * k_psi]])
    C1 = np.hstack([C[:1], np.zeros((1, 2))])
    den = 1.0 - (D[:1] @ mv).item()
    Cz = (C1 + D[:1] @ N) / den  # Phi = Cz z + dq psi_cmd
    dq = (D[:1] @ q).item() / den
    U, Uq = N + mv @ Cz, q + mv * dq
    a = np.zeros((n + 2, n + 2))
    a[:n, :n] = A
    a[:n] += B @ U
    a[n] = ki * (-k_psi * np.eye(1, n + 2, n + 1)[0] - Cz[0])
    a[n + 1] = np.hstack([C[1:2], np.zeros((1, 2))])[0] + (D[1:2] @ U)[0]
    b = np.vstack([B @ Uq, [[ki * (k_psi - dq)]], D[1:2] @ Uq])
    cc = np.vstack([np.eye(1, n + 2, n + 1), Cz])
    return ct.ss(a, b, cc, np.array([[0.0], [dq]]), inputs=["psi_cmd"], outputs=["psi", paths.output_labels[0]])


HEADING_K_GRID = (BY_NAME["HDG_K"].default, 0.1, 0.05, 0.02)
"""Heading-law gains tried, largest first (the flight code's HDG_K, 0.25 as the paper's; the flown gain is
min(HDG_K, heading_k)): the first whose linear heading loop meets the
criterion of :func:`heading_pi_by_response` is exported as ``heading_k`` with its PI bank gains."""


def heading_gain_search(paths: ct.StateSpace, airspeed_m_s: float, k_grid=HEADING_K_GRID,
                        horizon_s: float = 600.0) -> dict:
    """The largest heading gain of ``k_grid`` (and its PI bank gains) whose linear heading loop meets the
    criterion; without the yaw-rate hold the inner loop coordinates turns only below ~0.02 rad/s (adverse
    yaw above), so the paper's 0.25 closes no loop there. Returns heading_pi_by_response's dict with
    ``heading_k`` (the last gain tried and ``criterion_met`` False if none qualifies)."""
    row = {}
    for k in k_grid:
        row = heading_pi_by_response(paths, k, airspeed_m_s, horizon_s=horizon_s if k < HEADING_K_GRID[0] else 300.0)
        row["heading_k"] = float(k)
        if row["criterion_met"]:
            return row
    return row


def heading_pi_by_response(paths: ct.StateSpace, k_psi: float, airspeed_m_s: float, kps=None, kis=None,
                           horizon_s: float = 300.0, overshoot_max_pct: float = 20.0, tol: float = 1e-4) -> dict:
    """The PI bank gains (grids :data:`BANK_KP_GRID`, :data:`BANK_KI_GRID`) whose linear heading loop
    (:func:`heading_loop`) is stable (max real part < ``tol``), settles within 20 % and overshoots by at
    most ``overshoot_max_pct``, with the fastest 10-90 % heading rise; ``criterion_met`` False (and the
    stable pair with the smallest max real part, or kp = ki = 0) if none qualifies."""
    kps = BANK_KP_GRID if kps is None else kps
    kis = BANK_KI_GRID if kis is None else kis
    t = np.linspace(0.0, horizon_s, 1501)
    best, stable = None, None
    for kp in kps:
        for ki in kis:
            sys = heading_loop(paths, kp, ki, k_psi, airspeed_m_s)
            if ki == 0.0:  # the integrator state is then decoupled (a pole at 0 of nothing): drop it
                keep = [j for j in range(sys.nstates) if j != paths.nstates]
                sys = ct.ss(sys.A[np.ix_(keep, keep)], sys.B[keep], sys.C[:, keep], sys.D)
            max_re = float(np.max(np.linalg.eigvals(sys.A).real))
            row = {"kp": float(kp), "ki": float(ki), "max_real": max_re, "rise_s": None, "overshoot_pct": None,
                   "final": None, "criterion_met": False}
            if max_re >= tol:
                continue
            y = np.asarray(ct.step_response(sys, t).outputs)[0].reshape(-1)
            final = float(np.mean(y[t >= 0.9 * horizon_s]))
            if stable is None or max_re < stable["max_real"]:
                stable = row
            if not 0.8 <= final <= 1.2:
                continue
            over = 100.0 * (float(y.max()) - final) / final
            rise = float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)])
            # (criterion_met only within the overshoot bound: the fallback row is this same dict)
            row.update(rise_s=rise, overshoot_pct=over, final=final, criterion_met=over <= overshoot_max_pct)
            if over <= overshoot_max_pct and (best is None or rise < best["rise_s"]):
                best = row
    return best or stable or {"kp": 0.0, "ki": 0.0, "max_real": None, "rise_s": None, "overshoot_pct": None,
                              "final": None, "criterion_met": False}


