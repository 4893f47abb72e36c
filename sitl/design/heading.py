"""Turn and heading loops of a law that holds the bank: designed by flying the flight code's own outer loops.

The inner loop closed around the plant (actuators, ZOH and the discrete law at its rate) is one linear
discrete system from the outer loops' three references to the two signals they read back:

    [Phi_main (rad), r (rad/s)] = P(z) [xi_bank (rad), r_ref (rad/s), phi_ref (rad)]

(theta_left,cmd = +xi_bank, theta_right,cmd = -xi_bank; the yaw rate fed back is r - r_ref; the bank
reference phi_ref). Around it :func:`fly_turn` runs the flight code's outer loops
(:class:`autopilot.guidance.OuterLoops`, limits and anti-windup included) and its heading reference
(:func:`autopilot.navigation.slew_heading`, the profile the guidance modes fly) sample by sample, and
integrates the heading psi' = r. :func:`choose_turn_gains` picks the turn-loop gains (yaw_kp, yaw_ki:
xi_bank from the yaw-rate error) and the heading gain on two manoeuvres, the S3 turn (+95 deg) and a
reversal (+60 deg, then -60 deg after 60 s), against the acceptance limits: within 2 deg of the target
in <= 160 s, overshoot <= 3 deg, yaw rate <= YAW_RATE_MAX; S3 is flown with the turn feed-forward off by
-30 %, 0 and +30 % (:data:`FF_SCALES`) and judged by the worst of the three. So the law the design analyses is the law
the autopilot flies, not a continuous copy of it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import control as ct
import numpy as np

from . import margins as mg
from . import robustness as rb

REFERENCES = ("xi_bank", "r_ref", "phi_ref")
YAW_KP_GRID = (2.0, 5.0, 10.0)
"""|K_P| of the turn loop tried (rad of xi_bank per rad/s of yaw-rate error); the sign is the plant's."""
YAW_KI_GRID = (0.0, 0.03, 0.1, 0.3)
"""|K_I| of the turn loop tried (rad of xi_bank per rad of yaw-angle error)."""
HEADING_K_GRID = (0.1, 0.25)
"""Heading gains tried (rad of bank per rad of heading error; the paper's 0.25, also HDG_K's default cap)."""
FF_SCALES = (0.7, 1.0, 1.3)
"""The feed-forward K_F is flown at these multiples of its model value: the nonlinear plant's steady turn
needs another xi_bank than the linear model's (S3 on the full stack with K_I = 0 turned at 0.4 deg/s for
the first 40 s where the linear model said 0.62), so a candidate is judged by its worst case over them."""


BANK_BIAS_DEG = 0.1
"""Bank-estimate error (deg) the turn loop must tolerate: in a turn the estimator's roll reads within about
0.1 deg of the truth (demo3's S3: -0.07 deg on every aircraft). The law holds its estimate Phi + b (b: estimate
minus truth), so the formation flies b less bank than commanded and turns g b / V slower than the
coordinated rate of the command; a turn loop that integrates that yaw-rate error holds a left/right pitch
difference against it (a skid) instead of letting the heading law take the bank back. On demo3 a K_I that held
0.57 deg of xi_bank per 0.1 deg of bias on the linear loop wound up on the nonlinear plant until the formation
spun (docs/design-notes.md)."""
XI_HOLD_PER_BIAS = 2.0
"""The steady |xi_bank| (deg) a candidate may hold per deg of bank-estimate bias after S3 (``xi_hold_deg``)."""
BIAS_DURATION_S = 300.0
"""S3 flown this long with the bias: a proportional turn loop (K_I = 0) has settled by then. With K_I != 0 the
integrator settles as slowly as K_I is small, always at the same hold: after the turn r = r_cmd = 0, so
Phi_cmd = 0, the true bank is -b and 0 = dc_r,phi (-b) + dc_r,xi xi, i.e. |xi| = |b dc_r,phi / dc_r,xi| (P(z)'s DC
gains); the larger of that and the flown end value is the hold."""


def lateral_paths(Gn: ct.StateSpace, K: ct.StateSpace, D_e: np.ndarray, controls: list[str],
                  outputs: list[str], main_bank_state: str) -> ct.StateSpace:
    """The discrete inner closed loop P(z) from [xi_bank, r_ref, phi_ref] (rad, rad/s, rad) to
    [Phi_main (rad), r (rad/s)], on the plant with actuators, sampled by ZOH at K's rate (K discrete,
    inputs e_<y> in ``outputs`` order, normalised by ``D_e``)."""
    dt = K.dt
    Ga = mg.actuated_plant(Gn, controls)
    Gs = rb._sub(Ga, outputs, controls)
    iphi = list(Ga.state_labels).index(main_bank_state)
    C = np.vstack([Gs.C, np.eye(1, Gs.nstates, iphi)])
    D = np.vstack([Gs.D, np.zeros((1, Gs.ninputs))])
    gd = ct.sample_system(ct.ss(Gs.A, Gs.B, C, D), dt, method="zoh")
    k = rb._sub(K, controls, [f"e_{y}" for y in outputs])
    kd = ct.ss(k.A, k.B, k.C, k.D, dt)
    ny = len(outputs)
    loop = ct.feedback(ct.series(kd, gd), ct.ss([], [], [], np.hstack([np.eye(ny), np.zeros((ny, 1))]), dt),
                       sign=-1)
    de = np.diag(D_e) if np.ndim(D_e) == 2 else np.asarray(D_e)
    de = dict(zip(outputs, de))
    R = np.zeros((ny, 3))
    R[outputs.index("theta_left"), 0] = 1.0 / de["theta_left"]
    R[outputs.index("theta_right"), 0] = -1.0 / de["theta_right"]
    R[outputs.index("r"), 1] = 1.0 / de["r"]
    if "phi" in outputs:
        R[outputs.index("phi"), 2] = 1.0 / de["phi"]
    S = np.zeros((2, ny + 1))
    S[0, -1] = 1.0
    S[1, outputs.index("r")] = de["r"]
    return ct.ss(loop.A, loop.B @ R, S @ loop.C, S @ loop.D @ R, dt, inputs=list(REFERENCES),
                 outputs=["Phi_main", "r"])


@dataclass(frozen=True)
class TurnResult:
    """One manoeuvre flown on P(z): time (s), heading, bank, yaw rate and xi_bank histories (rad, rad/s)."""

    t: np.ndarray
    psi: np.ndarray
    phi: np.ndarray
    r: np.ndarray
    xi: np.ndarray
    target_rad: float

    def metrics(self, band_deg: float = 2.0) -> dict:
        """Settling (last entry into the band around the final target, s), overshoot beyond it in the
        direction of the last turn (deg), largest |r| (deg/s), largest |Phi| and |xi| (deg)."""
        psi = np.degrees(self.psi)
        tgt = math.degrees(self.target_rad)
        out = np.nonzero(np.abs(psi - tgt) > band_deg)[0]
        if out.size == 0:
            t_in = 0.0
        elif out[-1] + 1 < self.t.size:
            t_in = float(self.t[out[-1] + 1])
        else:
            t_in = math.inf
        sign = 1.0 if tgt >= psi[0] else -1.0
        over = max(0.0, float(np.max(sign * (psi - tgt))))
        return {"settle_s": t_in, "overshoot_deg": over, "yaw_rate_max_deg_s": float(np.degrees(np.abs(self.r).max())),
                "bank_max_deg": float(np.degrees(np.abs(self.phi).max())),
                "xi_max_deg": float(np.degrees(np.abs(self.xi).max())), "final_deg": float(psi[-1]),
                "xi_final_deg": float(np.degrees(abs(self.xi[-1])))}


def fly_turn(paths: ct.StateSpace, outer, params, airspeed_m_s: float, half_span_m: float,
             commands: tuple[tuple[float, float], ...], duration_s: float, bank_bias_rad: float = 0.0) -> TurnResult:
    """Fly heading ``commands`` ((time s, target rad), ...) from heading 0 on P(z) with the flight code's
    outer loops ``outer`` and heading reference; returns the histories (the true bank). With
    ``bank_bias_rad`` b the bank estimate reads Phi + b: the law holds Phi + b at its bank reference and
    the outer loops read it."""
    from autopilot import navigation as nav

    A, B, C, D = paths.A, paths.B, paths.C, paths.D
    dt = float(paths.dt)
    n = int(round(duration_s / dt))
    x = np.zeros(A.shape[0])
    y = np.zeros(2)
    psi = psi_cmd = rate = 0.0
    target = 0.0
    outer.reset(0.0)
    hist = np.zeros((n, 5))
    cmds = sorted(commands)
    for i in range(n):
        t = i * dt
        while cmds and t >= cmds[0][0]:
            target = cmds.pop(0)[1]
        r_max = nav.turn_rate_max(params, airspeed_m_s, half_span_m)
        psi_cmd, rate = nav.slew_heading(psi_cmd, rate, target, r_max, params.si("TURN_ACC"), dt)
        phi, r = y
        bank_cmd = outer.bank_command(psi_cmd, psi, airspeed_m_s, dt)
        oc = outer.step(dt, yaw_rate=r, bank=phi + bank_bias_rad, airspeed_m_s=airspeed_m_s, theta_cmd=0.0,
                        bank_cmd=bank_cmd, airspeed_cmd=airspeed_m_s)
        u = np.array([oc.xi_bank, r - oc.yaw_rate_washed, oc.bank_ref - bank_bias_rad])
        y = C @ x + D @ u
        x = A @ x + B @ u
        psi += dt * y[1]
        hist[i] = (t, psi, y[0], y[1], oc.xi_bank)
    wrapped = math.atan2(math.sin(target), math.cos(target))
    return TurnResult(hist[:, 0], hist[:, 1], hist[:, 2], hist[:, 3], hist[:, 4], wrapped)


S3 = (((0.0, math.radians(95.0)),), 200.0)
REVERSAL = (((0.0, math.radians(60.0)), (60.0, math.radians(-60.0))), 320.0)
LIMITS = {"settle_s": 160.0, "overshoot_deg": 3.0}


def choose_turn_gains(paths: ct.StateSpace, params, airspeed_m_s: float, half_span_m: float,
                      kp_grid=YAW_KP_GRID, ki_grid=YAW_KI_GRID, k_grid=HEADING_K_GRID) -> dict:
    """The turn-loop and heading gains of the grids that fly S3 and the reversal within the limits, and S3
    with the bank estimate biased by +-BANK_BIAS_DEG holding at most XI_HOLD_PER_BIAS x the bias of
    xi_bank after it (``bias``, ``xi_hold_deg``: BIAS_DURATION_S), with the smallest S3 settling time
    (ties: the smaller gains); if none does (``criterion_met`` False), the one with the smallest :func:`shortfall`. The turn-loop sign is
    that of the plant's DC gain r / xi_bank; the feed-forward ``yaw_ff`` is the xi_bank of the steady turn."""
    from autopilot.guidance import OuterLoops

    dc = np.real(paths(np.exp(1j * 1e-7 * paths.dt)))
    sign = float(np.sign(dc[1, 0])) or 1.0
    # feed-forward: in the steady turn r = dc_r,phi (V/g) r_cmd + dc_r,rref r_cmd + dc_r,xi xi = r_cmd
    ff = (1.0 - dc[1, 2] * airspeed_m_s / 9.80665 - dc[1, 1]) / dc[1, 0]
    r_lim = math.degrees(params.si("YAW_RATE_MAX"))
    hold_integrating = BANK_BIAS_DEG * abs(dc[1, 2] / dc[1, 0])  # deg: an integrator's hold (BIAS_DURATION_S)
    rows = []
    for kp, ki, hk in itertools.product(kp_grid, ki_grid, k_grid):
        row = {"yaw_kp": sign * kp, "yaw_ki": sign * ki or 0.0, "heading_k": hk, "yaw_ff": ff}
        def outer(scale=1.0):
            return OuterLoops(params, 0.0, half_span_m, heading_k=hk, bank_held=True, yaw_kp=sign * kp,
                              yaw_ki=sign * ki, yaw_ff=scale * ff)

        for name, (cmds, dur) in (("s3", S3), ("reversal", REVERSAL)):
            runs = []
            for scale in (FF_SCALES if name == "s3" else (1.0,)):
                runs.append(fly_turn(paths, outer(scale), params, airspeed_m_s, half_span_m, cmds, dur).metrics())
            # the worst case over the feed-forward errors, criterion by criterion
            row[name] = {k: (min if k == "final_deg" else max)(m[k] for m in runs) for k in runs[0]}
        runs = [fly_turn(paths, outer(), params, airspeed_m_s, half_span_m, S3[0], BIAS_DURATION_S,
                         bank_bias_rad=b * math.radians(BANK_BIAS_DEG)).metrics() for b in (1.0, -1.0)]
        row["bias"] = {k: (min if k == "final_deg" else max)(m[k] for m in runs) for k in runs[0]}
        row["bias"]["xi_hold_deg"] = max(row["bias"]["xi_final_deg"], hold_integrating if ki else 0.0)
        row["criterion_met"] = (all(row[c]["settle_s"] <= (LIMITS["settle_s"] if c == "s3" else math.inf)
                                    and row[c]["overshoot_deg"] <= LIMITS["overshoot_deg"]
                                    and row[c]["yaw_rate_max_deg_s"] <= r_lim for c in ("s3", "reversal"))
                                and row["bias"]["xi_hold_deg"] <= XI_HOLD_PER_BIAS * BANK_BIAS_DEG)
        rows.append(row)
    for r in rows:
        r["cost"] = shortfall(r, r_lim)
    ok = [r for r in rows if r["criterion_met"]]
    best = min(ok or rows, key=lambda r: (r["cost"], r["s3"]["settle_s"], abs(r["yaw_kp"]), abs(r["yaw_ki"])))
    table = [{k: r[k] for k in ("yaw_kp", "yaw_ki", "heading_k", "cost", "criterion_met")}
             | {f"{c}_{m}": r[c][m] for c in ("s3", "reversal") for m in ("settle_s", "overshoot_deg", "yaw_rate_max_deg_s", "xi_max_deg")}
             | {"bias_xi_hold_deg": r["bias"]["xi_hold_deg"], "bias_settle_s": r["bias"]["settle_s"]}
             for r in rows]
    return _json_safe(best | {"r_xi_dc": float(dc[1, 0]), "phi_ref_dc": float(dc[0, 2]), "candidates": len(rows),
                              "meeting_limits": len(ok), "table": table})


def _json_safe(x):
    """The dict with every non-finite float (a manoeuvre that never settles: inf) as None."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def shortfall(row: dict, yaw_rate_limit_deg_s: float) -> float:
    """How far a candidate misses the limits (0 when it meets them): S3 settling beyond 160 s per 10 s,
    overshoot beyond 3 deg per deg, yaw rate beyond the limit per 1 %, summed over S3 and the reversal
    (whose settling is not limited), and the xi_bank held against the bank-estimate bias beyond
    XI_HOLD_PER_BIAS x BANK_BIAS_DEG per 0.1 deg."""
    cost = 0.0
    if "bias" in row:
        cost += max(0.0, row["bias"]["xi_hold_deg"] - XI_HOLD_PER_BIAS * BANK_BIAS_DEG) / 0.1
    for case in ("s3", "reversal"):
        m = row[case]
        if case == "s3":
            cost += max(0.0, min(m["settle_s"], 1e3) - LIMITS["settle_s"]) / 10.0
        cost += max(0.0, m["overshoot_deg"] - LIMITS["overshoot_deg"])
        cost += max(0.0, m["yaw_rate_max_deg_s"] / yaw_rate_limit_deg_s - 1.0) * 100.0
    return cost
