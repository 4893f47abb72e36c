"""Outer loops (paper Sect. 3.3, Eqs. 33-36): yaw-rate washout, bank loop, altitude and heading guidance.

    washout            G_W = T_D s / (T_D s + 1),  T_D = 0.2 s, on the yaw-rate feedback (Eq. 33)
    bank loop          d(xi_bank)/dt = K_bank (Phi_cmd - Phi_5),  K_bank = 2 1/s (Eq. 35)
    pitch split        Theta_left,cmd = Theta_cmd + xi_bank,  Theta_right,cmd = Theta_cmd - xi_bank (Eq. 34)
    altitude           Theta_cmd = sat(k_TH (H_cmd - H), 2 deg),  k_TH = 2 deg / 5 m (Eq. 36)
    heading            Phi_cmd = sat(k_PP wrap(Psi_cmd - Psi), Phi_max),  k_PP = 0.25 (Eq. 36)

Bank bound: a coordinated turn has r = g tan(Phi) / V. The yaw-rate limit 0.64 deg/s (an airspeed drop
of at most 1.198 m/s at the tip, 107.6 m from the centre) at V = 33.15 m/s gives Phi = 2.16 deg; the bound
is set for 90 % of the limit, r = 0.576 deg/s -> Phi_max = 1.95 deg. (The paper's 1 deg bound allows only
0.30 deg/s, less than the 0.56 deg/s it reports.)

The dynamic parts are continuous named StateSpace systems; :func:`discrete_outer_loops` gives their
Tustin forms at the autopilot rate. The static laws are pure functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from .discretise import discretise
from .reduction import BalancedController
from autopilot.interface.frames import G0_M_S2 as G

DEG = math.pi / 180.0
T_WASHOUT = 0.2
K_BANK = 2.0
K_THETA_H = 2.0 * DEG / 5.0
PITCH_LIMIT = 2.0 * DEG
K_PHI_PSI = 0.25
YAW_RATE_LIMIT = 0.64 * DEG
V_DESIGN = 33.15
TURN_RATE_FRACTION = 0.9


def coordinated_turn_bank(r: float, v: float, g: float = G) -> float:
    """Bank angle of a coordinated turn at yaw rate r and airspeed v: Phi = atan(r v / g) (rad)."""
    return math.atan(r * v / g)


def coordinated_turn_rate(phi: float, v: float, g: float = G) -> float:
    """Yaw rate of a coordinated turn at bank phi: r = g tan(Phi) / v (rad/s)."""
    return g * math.tan(phi) / v


BANK_LIMIT = coordinated_turn_bank(TURN_RATE_FRACTION * YAW_RATE_LIMIT, V_DESIGN)
"""Bank command bound (rad): the coordinated-turn bank at 90 % of the yaw-rate limit (1.95 deg)."""


def washout(t_d: float = T_WASHOUT, inp: str = "r", out: str = "r_washout") -> ct.StateSpace:
    """Eq. 33: T_D s/(T_D s + 1) = 1 - (1/T_D)/(s + 1/T_D). One state."""
    return ct.ss([[-1.0 / t_d]], [[1.0]], [[-1.0 / t_d]], [[1.0]], inputs=[inp], outputs=[out],
                 states=["x_washout"], name="washout")


def bank_loop(k_bank: float = K_BANK) -> ct.StateSpace:
    """Eq. 35: d(xi_bank)/dt = K_bank (Phi_cmd - Phi_5); inputs phi_cmd, phi_5; output and state xi_bank."""
    return ct.ss([[0.0]], [[k_bank, -k_bank]], [[1.0]], [[0.0, 0.0]], inputs=["phi_cmd", "phi_5"],
                 outputs=["xi_bank"], states=["xi_bank"], name="bank_loop")


def discrete_outer_loops(dt: float = 0.01, t_d: float = T_WASHOUT, k_bank: float = K_BANK
                         ) -> dict[str, ct.StateSpace]:
    """Tustin forms of the washout and the bank loop at sample time ``dt``."""
    return {"washout": discretise(washout(t_d), dt), "bank_loop": discretise(bank_loop(k_bank), dt)}


def pitch_split(theta_cmd: float, xi_bank: float) -> tuple[float, float]:
    """Eq. 34: (Theta_left,cmd, Theta_right,cmd) = (Theta_cmd + xi_bank, Theta_cmd - xi_bank)."""
    return theta_cmd + xi_bank, theta_cmd - xi_bank


def pitch_command(h_cmd: float, h: float, k_th: float = K_THETA_H, limit: float = PITCH_LIMIT) -> float:
    """Eq. 36: Theta_cmd = k_TH (H_cmd - H), saturated at +-limit (rad; 5 m of error gives 2 deg)."""
    return float(np.clip(k_th * (h_cmd - h), -limit, limit))


def bank_command(psi_cmd: float, psi: float, k_pp: float = K_PHI_PSI, limit: float = BANK_LIMIT) -> float:
    """Eq. 36: Phi_cmd = k_PP (Psi_cmd - Psi), heading error wrapped to [-pi, pi), saturated at +-limit."""
    e = (psi_cmd - psi + math.pi) % (2.0 * math.pi) - math.pi
    return float(np.clip(k_pp * e, -limit, limit))


def second_order_model(sys: ct.StateSpace) -> ct.StateSpace:
    """Second-order model of a SISO response (e.g. xi_bank -> Phi_5 with the inner loop closed) by
    balanced truncation with matched DC gain, as the paper does before the root-locus design; when the
    response has more than two unstable poles (the washout makes the bank path diverge slowly), the
    unstable part is kept whole and the model has that order."""
    bal = BalancedController(sys)
    return bal.reduce(min(max(2, bal.n_unstable), bal.n_minimal), "matchdc")


@dataclass(frozen=True)
class BankGainChoice:
    """Root-locus choice of K_bank: the gain, its closed-loop poles, and whether the criterion was met."""

    gain: float
    poles: np.ndarray
    min_damping: float
    decay_rate: float
    criterion_met: bool
    gains: np.ndarray
    loci: np.ndarray


def choose_bank_gain(g2: ct.StateSpace, gains: np.ndarray | None = None, zeta_min: float = 0.7,
                     png: str | Path | None = None) -> BankGainChoice:
    """Root locus of 1 + K G2(s)/s = 0 (bank loop closed around the model G2 from xi_bank to Phi_5).

    Criterion: among the gains whose closed-loop poles are all stable with damping >= zeta_min, the
    one with the fastest slowest pole (largest min -Re p). If none qualifies, the gain with the largest
    minimum damping is returned with ``criterion_met`` False. ``png``: write the root-locus plot there.
    """
    gains = np.logspace(-2, 2, 400) if gains is None else np.asarray(gains, float)
    loop = ct.tf(g2) * ct.tf([1.0], [1.0, 0.0])
    rl = ct.root_locus_map(loop, gains)
    loci = np.asarray(rl.loci)
    zeta = np.where(loci == 0, 1.0, -loci.real / np.maximum(abs(loci), 1e-300)).min(axis=1)
    decay = (-loci.real).min(axis=1)
    ok = (decay > 0.0) & (zeta >= zeta_min)
    i = int(np.argmax(np.where(ok, decay, -np.inf))) if ok.any() else int(np.argmax(zeta))
    choice = BankGainChoice(float(gains[i]), loci[i], float(zeta[i]), float(decay[i]), bool(ok.any()),
                            gains, loci)
    if png is not None:
        _plot_root_locus(choice, zeta_min, Path(png))
    return choice


def _plot_root_locus(choice: BankGainChoice, zeta_min: float, png: Path) -> None:
    """Root-locus PNG: loci over the gain range, open-loop poles, the chosen poles and the damping line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(choice.loci.real, choice.loci.imag, "-", lw=1.2, color="tab:blue")
    ax.plot(choice.loci[0].real, choice.loci[0].imag, "x", color="k", label=f"K = {choice.gains[0]:.3g}")
    ax.plot(choice.poles.real, choice.poles.imag, "o", color="tab:red", label=f"K_bank = {choice.gain:.3g}")
    span = 1.1 * max(abs(choice.loci).max(), 1e-3)
    beta = math.acos(zeta_min)
    for sign in (1, -1):
        ax.plot([0, -span * math.cos(beta)], [0, sign * span * math.sin(beta)], "--", color="grey", lw=0.8)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set(xlabel="Re (1/s)", ylabel="Im (1/s)", title=f"bank loop root locus (zeta >= {zeta_min})")
    ax.legend(loc="best")
    ax.grid(True, lw=0.3)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    plt.close(fig)
