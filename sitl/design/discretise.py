"""Discretisation of continuous control laws at the autopilot rate (default 100 Hz) and its checks.

Method: Tustin (bilinear) s = (2/T)(z - 1)/(z + 1), or with prewarping at w_p:
s = (w_p / tan(w_p T/2)) (z - 1)/(z + 1). Tustin maps the imaginary axis onto the unit circle, so the
discrete law reproduces the continuous one exactly at a warped frequency,

    K_d(e^{jwT}) = K_c(j w_c),   w_c = (2/T) tan(wT/2)   (plain)   or  w_p tan(wT/2)/tan(w_pT/2),

and keeps stability. The relative frequency error w_c/w - 1 ~ (wT)^2/12 is 3.3 % at a tenth of the
sample rate (wT = 0.2 pi), and the response error is that times the local log-slope of K_c, i.e.
within 1 % in magnitude and a few degrees in phase where the law is not steeper than ~ 0.3 decade per
decade (phase changing by less than ~ 1 rad per decade); prewarping at the crossover makes it exact there.
The plant is sampled by zero-order hold for the discrete closed-loop check.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .robustness import freqresp, loop_plant

RATE_HZ = 100.0
"""Autopilot rate (Hz)."""


def discretise(K: ct.StateSpace, dt: float = 1.0 / RATE_HZ, prewarp_frequency: float | None = None
               ) -> ct.StateSpace:
    """Tustin discretisation (prewarped at ``prewarp_frequency`` rad/s if given); signal names kept."""
    kd = ct.sample_system(K, dt, method="tustin", prewarp_frequency=prewarp_frequency)
    return ct.ss(kd.A, kd.B, kd.C, kd.D, dt, inputs=K.input_labels, outputs=K.output_labels,
                 states=K.state_labels, name=f"{K.name}_d")


def warped_frequency(omega: np.ndarray, dt: float, prewarp_frequency: float | None = None) -> np.ndarray:
    """The continuous frequency w_c that the Tustin law reproduces at discrete frequency w."""
    omega = np.asarray(omega, float)
    if prewarp_frequency is None:
        return 2.0 / dt * np.tan(omega * dt / 2.0)
    return prewarp_frequency * np.tan(omega * dt / 2.0) / np.tan(prewarp_frequency * dt / 2.0)


def closed_loop_spectral_radius(G: ct.StateSpace, K_d: ct.StateSpace) -> float:
    """Spectral radius of the loop u = K_d e, e = r - y, with G (named, continuous) ZOH-sampled at K_d.dt."""
    g = ct.sample_system(loop_plant(G, K_d), K_d.dt, method="zoh")
    F = np.linalg.inv(np.eye(K_d.noutputs) + K_d.D @ g.D)
    u_x, u_k = -F @ K_d.D @ g.C, F @ K_d.C
    y_x, y_k = g.C + g.D @ u_x, g.D @ u_k
    a = np.block([[g.A + g.B @ u_x, g.B @ u_k], [-K_d.B @ y_x, K_d.A - K_d.B @ y_k]])
    return float(abs(np.linalg.eigvals(a)).max())


@dataclass(frozen=True)
class ResponseComparison:
    """Discrete vs continuous law on ``omega``: worst relative magnitude and phase errors (deg) over
    the significant entries (|K_ij| >= 1e-3 max |K|), and the normwise relative error."""

    omega: np.ndarray
    magnitude_error: float
    phase_error_deg: float
    normwise_error: float


def compare(K_c: ct.StateSpace, K_d: ct.StateSpace, f_max: float | None = None, n: int = 400
            ) -> ResponseComparison:
    """Compare K_d(e^{jwT}) with K_c(jw) for w up to 2 pi f_max (default a tenth of the sample rate)."""
    f_max = 0.1 / K_d.dt if f_max is None else f_max
    omega = np.logspace(-3, np.log10(2.0 * np.pi * f_max), n)
    hc, hd = freqresp(K_c, omega), freqresp(K_d, omega)
    significant = abs(hc) >= 1e-3 * abs(hc).max(axis=(1, 2), keepdims=True)
    mag = abs(abs(hd) / np.where(significant, abs(hc), 1.0) - 1.0)
    phase = abs(np.angle(hd / np.where(significant, hc, 1.0), deg=True))
    normwise = np.linalg.norm(hd - hc, 2, axis=(1, 2)) / np.linalg.norm(hc, 2, axis=(1, 2))
    return ResponseComparison(omega, float(mag[significant].max()), float(phase[significant].max()),
                              float(normwise.max()))
