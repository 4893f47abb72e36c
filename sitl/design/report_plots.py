"""The design report's plots (PNG): sensitivities against the weights, the uncertainty envelope, poles,
input sensitivity and margins, responses."""

from __future__ import annotations

import control as ct
import numpy as np

from . import robustness as rb
from . import uncertainty as un
from . import weights as wt
from .design_plant import order_controller

def design_plots(out_dir, Gn, K, W_S, W_u, unc, w_a, red, cl_poles, controls, outputs, af) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    omega = np.logspace(-3, 3, 300)
    Gu = rb._sub(Gn, outputs, controls)
    Kc = order_controller(K, controls, outputs)
    sv = rb.loop_singular_values(Gu, Kc, omega)
    ws = np.array([1.0 / max(abs(x), 1e-300) for x in np.abs(rb.freqresp(W_S, omega)[:, 0, 0])])
    wu = 1.0 / np.abs(rb.freqresp(W_u, omega)[:, 0, 0])
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, key, bound, title in ((axes[0], "S", ws, "S and 1/|W_S|"), (axes[1], "KS", wu, "KS and 1/|W_u|"),
                                  (axes[2], "T", None, "T")):
        ax.loglog(omega, sv[key].max(axis=1), label=f"sigma_max({key})")
        ax.loglog(omega, sv[key].min(axis=1), "--", label=f"sigma_min({key})")
        if bound is not None:
            ax.loglog(omega, bound, "k:", label="weight bound")
        ax.set_xlabel("frequency (rad/s)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "sensitivities.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for s in unc["sigma50"]:
        ax.loglog(unc["omega"], s, color="0.6", lw=0.6)
    ax.loglog(unc["omega"], un.magnitude(w_a, unc["omega"]), "r", lw=2, label="bound of the samples")
    ax.loglog(unc["omega"], un.magnitude(wt.additive_weight(1.0), unc["omega"]), "k--", label="Eq. 30")
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("sigma_max(G_k - G_0)")
    ax.set_title(f"{af.name}: 50 of {unc['n_models']} perturbed models (paper Fig. 6)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "uncertainty_fig6.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(cl_poles.real, cl_poles.imag, "x")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("real part (1/s)")
    ax.set_ylabel("imaginary part (rad/s)")
    ax.set_title("closed-loop poles (reduced controller)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "closed_loop_poles.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(red["orders"], red["margins"], ".-")
    ax.axhline(1.0, color="r", lw=0.8)
    ax.set_xlabel("controller order")
    ax.set_ylabel("robust-stability margin 1 / sup sigma_max(M)")
    ax.set_title("balanced truncation")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "margin_vs_order.png", dpi=110)
    plt.close(fig)
    response_plots(out_dir, Gu, Gn, Kc, controls, outputs, af)


def margin_plot(out_dir, lm_law, lqr_rec, af) -> None:
    """input_sensitivity.png: singular values of the input sensitivity S_i and the mu upper bound of
    S_i - I/2 (1 / disk margin) of the sampled loop, with the LQR baseline's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
    d = lm_law.input
    axes[0].semilogx(d.omega, 20 * np.log10(d.sigma_s), color="0.6", lw=0.6)
    axes[0].semilogx(d.omega, 20 * np.log10(d.sigma_s[:, 0]), "b", lw=1.5, label="sigma_max(S_i), H-infinity law")
    axes[0].semilogx(lqr_rec["omega"], 20 * np.log10(lqr_rec["sigma_s"][:, 0]), "g--", label="sigma_max(S_i), LQR")
    axes[0].set_ylabel("dB")
    axes[0].set_title(f"{af.name}: input sensitivity (sampled loop with actuators)")
    for ax, (w, mu, lab, style) in zip([axes[1]] * 3, ((d.omega, d.mu_upper, "mu(S_i - I/2), H-inf law", "b"),
                                                        (d.omega, d.sigma_m, "sigma_max(S_i - I/2), H-inf law", "b:"),
                                                        (lqr_rec["omega"], lqr_rec["mu"], "mu(S_i - I/2), LQR", "g--"))):
        ax.loglog(w, mu, style, label=lab)
    axes[1].axhline(2.0, color="r", lw=0.8, label="disk margin 0.5")
    axes[1].set_title(f"input disk margin {d.alpha:.3f} at {d.frequency:.3g} rad/s (1 / peak of mu)")
    for ax in axes:
        ax.set_xlabel("frequency (rad/s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "input_sensitivity.png", dpi=110)
    plt.close(fig)


def response_plots(out_dir, Gu, Gn, Kc, controls, outputs, af) -> None:
    """Linear closed-loop responses: 5 deg left/right pitch step; 1 - cos gust on aircraft 2."""
    import matplotlib.pyplot as plt

    n_y = len(outputs)
    ol_sys = ct.series(ct.ss(Kc.A, Kc.B, Kc.C, Kc.D), ct.ss(Gu.A, Gu.B, Gu.C, Gu.D))
    cl = ct.feedback(ol_sys, np.eye(n_y), sign=-1)  # r -> y (normalised)
    t = np.linspace(0.0, 30.0, 1501)
    r = np.zeros((n_y, t.size))
    r[outputs.index("theta_left")] = 1.0  # 5 deg normalised
    r[outputs.index("theta_right")] = 1.0
    y = ct.forced_response(cl, t, r).outputs
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name in ("theta_left", "theta_right", "V"):
        axes[0].plot(t, y[outputs.index(name)] * (5.0 if name != "V" else 1.198), label=name)
    for name in [o for o in outputs if o.startswith("dtheta_")]:
        axes[1].plot(t, y[outputs.index(name)] * 5.0, label=name)
    axes[0].set_ylabel("deg (V: m/s)")
    axes[1].set_ylabel("pitch differences (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7)
    axes[0].set_title("linear closed loop: 5 deg pitch step (left and right)")
    fig.tight_layout()
    fig.savefig(out_dir / "response_pitch_step.png", dpi=110)
    plt.close(fig)
    # gust on aircraft 2: closed loop from w_gust_2 to y with u = -K y
    d_name = "w_gust_2" if "w_gust_2" in Gn.input_labels else Gn.input_labels[-1]
    Gd = rb._sub(Gn, outputs, [d_name])
    A = np.block([[Gu.A - Gu.B @ Kc.D @ Gu.C, -Gu.B @ Kc.C], [Kc.B @ Gu.C, Kc.A]])
    B = np.vstack([Gd.B, np.zeros((Kc.nstates, 1))])
    C = np.hstack([Gu.C, np.zeros((n_y, Kc.nstates))])
    sys = ct.ss(A, B, C, Gd.D)  # Gd.D = 0: the wind acts through the dynamics only
    V = 33.15
    H = 25 * 3.2245
    w = np.where(t * V <= H, 0.5 * (1 - np.cos(2 * np.pi * t * V / H)), 0.0) * (6.36 / 7.0)
    y = ct.forced_response(sys, t, -w[None, :]).outputs  # updraft: NED down wind negative
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name in [o for o in outputs if o.startswith("dphi_")]:
        axes[0].plot(t, y[outputs.index(name)] * 5.0, label=name)
    for name in [o for o in outputs if o.startswith("dtheta_")]:
        axes[1].plot(t, y[outputs.index(name)] * 5.0, label=name)
    axes[0].set_ylabel("bank differences (deg)")
    axes[1].set_ylabel("pitch differences (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(fontsize=6, ncol=3)
    axes[0].set_title(f"linear closed loop: 1 - cos gust 6.36 m/s on aircraft 2 ({d_name})")
    fig.tight_layout()
    fig.savefig(out_dir / "response_gust_ac2.png", dpi=110)
    plt.close(fig)
