"""The paper's bank loop (Sect. 3.3, Eq. 35) and its root-locus gain, an analysis reported for comparison.

    bank loop    d(xi_bank)/dt = K_bank (Phi_cmd - Phi_main),  K_bank = 2 1/s in the paper (Eq. 35)

``mba design`` (stage 7) reduces the inner closed loop's path xi_bank -> Phi_main to a second-order model, as
the paper does, and picks K_bank on the root locus of 1 + K G2(s)/s; the summary reports that gain
(``bank_gain_root_locus``) beside the paper's (``bank_gain_paper``). It is not the law that flies.

The flown outer loops (washout or coordinated yaw feedback, bank or turn loop, pitch split, altitude and
heading laws, limits) are :class:`autopilot.guidance.OuterLoops` with the parameters of
:mod:`autopilot.params`; there is no second copy in the design. The design analyses them on the linear
inner closed loop (:mod:`sitl.design.lateral_loops`: the bank path with plain yaw-rate feedback or the
WASHOUT_TD washout, the PI bank gains with the heading law, HDG_K the largest heading gain tried) and flies the class itself on the
discrete inner closed loop (:mod:`sitl.design.heading`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from .reduction import BalancedController

K_BANK_PAPER = 2.0
"""The paper's bank-loop gain K_bank (1/s, Eq. 35), reported as ``bank_gain_paper``. Not the flight code's
BANK_K (default 0: the paper's 2 destabilises the committed inner loops, see autopilot.params)."""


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
