"""Modal analysis of the linear formation model: frequency, damping and identity of every mode.

Each eigenvector is made dimensionless (angles and rates in rad, rad/s; the airspeed divided by the
trim speed) and split into the energy shares of state groups: the main aircraft's longitudinal states
(alpha, V, gamma, q), its lateral states (beta, r, p, Phi), the pitch (q_i, Theta_i) and the roll
(p_i, Phi_i) of the other aircraft. A mode's pitch and bank along the span are the eigenvector's
Theta_k and Phi_k of every aircraft (Theta_m = alpha_m + gamma_m for the main aircraft at wings level).

Identification ("coherent": the aircraft move together, the magnitude of the mean of their complex
amplitudes is at least 0.7 of their mean magnitude). Every mode is first a pitch linkage or a roll
linkage mode, whichever of the pitch (main longitudinal + other aircraft's pitch) or roll (main lateral +
other aircraft's bank) energy is larger; then the classical names go to the modes that fit them best:

- phugoid: the complex mode below 2 sqrt(2) g / V with the largest airspeed share;
- short period: the complex mode with coherent pitch and the largest main-longitudinal share;
- Dutch roll: the complex mode with the largest sideslip + yaw-rate share;
- spiral: the slowest real mode with coherent bank below 0.5 rad/s; roll: the fastest remaining one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.interface.frames import G0_M_S2


@dataclass
class Mode:
    """One eigenvalue (a complex pair counted once) and its identity."""

    eigenvalue: complex
    frequency_rad_s: float
    damping: float
    kind: str
    shares: dict
    pitch_shape: np.ndarray
    bank_shape: np.ndarray

    def as_dict(self) -> dict:
        return {"re": float(self.eigenvalue.real), "im": float(self.eigenvalue.imag),
                "frequency_rad_s": self.frequency_rad_s, "damping": self.damping, "kind": self.kind,
                "stable": bool(self.eigenvalue.real < 0), "shares": {k: round(v, 4) for k, v in self.shares.items()},
                "pitch_amplitude": np.abs(self.pitch_shape).round(5).tolist(),
                "pitch_phase_deg": np.degrees(np.angle(self.pitch_shape)).round(2).tolist(),
                "bank_amplitude": np.abs(self.bank_shape).round(5).tolist(),
                "bank_phase_deg": np.degrees(np.angle(self.bank_shape)).round(2).tolist()}


def _coherent(shape: np.ndarray) -> bool:
    mag = np.abs(shape)
    return bool(mag.mean() > 0 and abs(shape.mean()) >= 0.7 * mag.mean())


def analyse(A: np.ndarray, state_names: list[str], n: int, main: int, v_trim_m_s: float) -> list[Mode]:
    """Modes of the 4 N + 4 paper-state matrix A (names from :func:`sitl.analysis.linearize.paper_state_names`)."""
    idx = {s: i for i, s in enumerate(state_names)}
    m = main + 1
    scale = np.ones(len(state_names))
    scale[idx[f"V_{m}"]] = 1.0 / v_trim_m_s
    eigvals, vecs = np.linalg.eig(A)
    modes = []
    for lam, vec in zip(eigvals, vecs.T):
        if lam.imag < -1e-9:
            continue
        v = vec * scale
        e = np.abs(v) ** 2
        e = e / e.sum()
        grp = {"main_long": [f"alpha_{m}", f"V_{m}", f"gamma_{m}", f"q_{m}"],
               "main_lat": [f"beta_{m}", f"r_{m}", f"p_{m}", f"Phi_{m}"],
               "pitch": [s for s in state_names if s.startswith(("q_", "Theta_")) and not s.endswith(f"_{m}")],
               "roll": [s for s in state_names if s.startswith(("p_", "Phi_")) and not s.endswith(f"_{m}")]}
        shares = {g: float(sum(e[idx[s]] for s in names)) for g, names in grp.items()}
        shares["airspeed"] = float(e[idx[f"V_{m}"]])
        shares["beta_r"] = float(e[idx[f"beta_{m}"]] + e[idx[f"r_{m}"]])
        pitch = np.array([v[idx[f"alpha_{m}"]] + v[idx[f"gamma_{m}"]] if k == main else v[idx[f"Theta_{k + 1}"]]
                          for k in range(n)])
        bank = np.array([v[idx[f"Phi_{k + 1}"]] for k in range(n)])
        ref = pitch if np.abs(pitch).max() >= np.abs(bank).max() else bank
        kref = int(np.argmax(np.abs(ref)))
        rot = np.exp(-1j * np.angle(ref[kref])) / max(np.abs(ref[kref]), 1e-300)
        pitch, bank = pitch * rot, bank * rot
        wn = float(abs(lam))
        zeta = float(-lam.real / wn) if wn > 0 else 1.0
        kind = "pitch linkage" if shares["pitch"] + shares["main_long"] >= shares["roll"] + shares["main_lat"] \
            else "roll linkage"
        modes.append(Mode(complex(lam), wn, zeta, kind, shares, pitch, bank))
    _name_classical(modes, v_trim_m_s)
    modes.sort(key=lambda md: (-md.eigenvalue.real, md.frequency_rad_s))
    return modes


def _name_classical(modes: list[Mode], v_trim_m_s: float, g: float = G0_M_S2) -> None:
    """Give the classical names to the modes that fit them best (rules in the module docstring)."""
    cplx = [md for md in modes if abs(md.eigenvalue.imag) > 1e-9]
    real = [md for md in modes if abs(md.eigenvalue.imag) <= 1e-9]
    free = lambda group: [md for md in group if md.kind.endswith("linkage")]  # noqa: E731
    cand = [md for md in free(cplx) if md.frequency_rad_s < 2.0 * np.sqrt(2.0) * g / v_trim_m_s]
    if cand:
        max(cand, key=lambda md: md.shares["airspeed"]).kind = "phugoid"
    cand = [md for md in free(cplx) if _coherent(md.pitch_shape)]
    if cand:
        max(cand, key=lambda md: md.shares["main_long"]).kind = "short period"
    cand = free(cplx)
    if cand:
        max(cand, key=lambda md: md.shares["beta_r"]).kind = "Dutch roll"
    cand = [md for md in free(real) if _coherent(md.bank_shape) and md.frequency_rad_s < 0.5]
    if cand:
        min(cand, key=lambda md: md.frequency_rad_s).kind = "spiral"
    cand = [md for md in free(real) if _coherent(md.bank_shape)]
    if cand:
        max(cand, key=lambda md: md.frequency_rad_s).kind = "roll"


def format_mode_table(modes: list[Mode]) -> str:
    lines = [f"{'#':>3} {'re':>9} {'im':>9} {'omega_rad_s':>11} {'zeta':>7} {'stable':>6}  kind"]
    for i, md in enumerate(modes, 1):
        lines.append(f"{i:>3} {md.eigenvalue.real:>9.4f} {md.eigenvalue.imag:>9.4f} {md.frequency_rad_s:>11.4f} "
                     f"{md.damping:>7.3f} {('yes' if md.eigenvalue.real < 0 else 'NO'):>6}  {md.kind}")
    return "\n".join(lines)


def plot_modes(modes: list[Mode], eigs: np.ndarray, out_dir, title: str) -> list[str]:
    """Pole map (paper Fig. 2 analogue) and mode-shape plots as PNG files; returns the file paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(7, 5))
    kinds = sorted({md.kind for md in modes})
    for kind in kinds:
        sel = [md.eigenvalue for md in modes if md.kind == kind]
        lam = np.array(sel + [np.conj(x) for x in sel if abs(x.imag) > 1e-9])
        ax.plot(lam.real, lam.imag, "x", ms=8, label=kind)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("real part (1/s)")
    ax.set_ylabel("imaginary part (rad/s)")
    ax.set_title(f"{title}: eigenvalues ({int(np.sum(eigs.real > 1e-9))} unstable)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out / "pole_map.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    files.append(str(p))
    n = modes[0].pitch_shape.size
    ac = np.arange(1, n + 1)
    for i, md in enumerate(modes, 1):
        fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        axes[0].plot(ac, np.abs(md.pitch_shape), "o-", label="pitch Theta")
        axes[0].plot(ac, np.abs(md.bank_shape), "s-", label="bank Phi")
        axes[0].set_ylabel("amplitude (normalised)")
        axes[0].legend(fontsize=8)
        axes[1].plot(ac, np.degrees(np.angle(md.pitch_shape)), "o-")
        axes[1].plot(ac, np.degrees(np.angle(md.bank_shape)), "s-")
        axes[1].set_ylabel("phase (deg)")
        axes[1].set_xlabel("aircraft (1 = left tip)")
        for a in axes:
            a.grid(True, alpha=0.3)
        fig.suptitle(f"mode {i}: {md.kind}, lambda = {md.eigenvalue.real:.4f} {md.eigenvalue.imag:+.4f}j")
        fig.tight_layout()
        p = out / f"mode_{i:02d}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        files.append(str(p))
    return files
