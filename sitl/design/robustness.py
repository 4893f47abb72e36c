"""Nominal and robust stability of the loop u = K e, e = r - y (paper Eq. 31), and loop singular values.

Additive uncertainty (Eq. 29) on the uncertain block of the plant: y = G u + E Delta W_A S_A u, with E
selecting the uncertain outputs and S_A the uncertain inputs. Cutting the loop at Delta (its output
u_Delta enters y, its input is z_A = W_A S_A u) and setting r = 0:

    u = K e = -K (G u + E u_Delta)  =>  u = -(I + K G)^-1 K E u_Delta
    M = z_A / u_Delta = -W_A S_A (I + K G)^-1 K E = -W_A S_A K S E,   S = (I + G K)^-1

Small gain: the loop is robustly stable for every stable ||Delta||_inf <= 1 iff it is nominally
stable and sup_w sigma_max(M(jw)) < 1. The supremum is taken over a log grid (2000 points), the
frequencies of lightly damped closed-loop poles, and a bounded refinement around the grid peak.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.optimize as sopt

DEFAULT_GRID = np.logspace(-4, 3, 2000)
"""Default frequency grid (rad/s) of the small-gain test."""


class FrequencyResponse:
    """H(jw) (or H(e^{jw dt}) for a discrete system) of a state-space system, shape (n_omega, p, m).

    A is diagonalised once (H = C V diag(1/(s - lambda)) V^-1 B + D) when its eigenvectors are well
    conditioned (cond(V) < 1e8); otherwise (sI - A) X = B is solved per frequency (batched).
    """

    def __init__(self, sys: ct.StateSpace):
        self.A, self.B, self.C, self.D = sys.A, sys.B, sys.C, sys.D
        self.dt = sys.dt if sys.isdtime(strict=True) else None
        self.modal = None
        if self.A.shape[0]:
            lam, V = np.linalg.eig(self.A)
            if np.linalg.cond(V) < 1e8:
                self.modal = (lam, self.C @ V, np.linalg.solve(V, self.B))

    def __call__(self, omega: np.ndarray) -> np.ndarray:
        omega = np.atleast_1d(np.asarray(omega, float))
        s = 1j * omega if self.dt is None else np.exp(1j * omega * self.dt)
        if self.A.shape[0] == 0:
            return np.broadcast_to(self.D.astype(complex), (len(s),) + self.D.shape).copy()
        if self.modal is not None:
            lam, cv, vb = self.modal
            return (cv[None] / (s[:, None] - lam)[:, None, :]) @ vb + self.D
        n = self.A.shape[0]
        x = np.linalg.solve(s[:, None, None] * np.eye(n) - self.A, np.broadcast_to(self.B, (len(s),) + self.B.shape))
        return self.C @ x + self.D


def freqresp(sys: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """Frequency response of ``sys`` on ``omega`` (rad/s), shape (n_omega, p, m); see FrequencyResponse."""
    return FrequencyResponse(sys)(omega)


def _sub(G: ct.StateSpace, outputs, inputs) -> ct.StateSpace:
    """G restricted to the named outputs and inputs, names kept."""
    io = [G.output_index[y] for y in outputs]
    ii = [G.input_index[u] for u in inputs]
    return ct.ss(G.A, G.B[:, ii], G.C[io], G.D[np.ix_(io, ii)], inputs=list(inputs), outputs=list(outputs),
                 states=G.state_labels, name=G.name)


def loop_plant(G: ct.StateSpace, K: ct.StateSpace) -> ct.StateSpace:
    """The part of G in the loop with K: outputs y for K's inputs e_<y>, inputs K's outputs."""
    outputs = [e.removeprefix("e_") for e in K.input_labels]
    return _sub(G, outputs, K.output_labels)


def closed_loop_poles(G: ct.StateSpace, K: ct.StateSpace) -> np.ndarray:
    """Poles of the loop u = K e, e = r - y (G restricted by :func:`loop_plant`)."""
    g = loop_plant(G, K)
    F = np.linalg.inv(np.eye(K.noutputs) + K.D @ g.D)
    # u = F (Ck xk - Dk C x) for r = 0;  y = C x + D u
    u_x, u_k = -F @ K.D @ g.C, F @ K.C
    y_x, y_k = g.C + g.D @ u_x, g.D @ u_k
    a = np.block([[g.A + g.B @ u_x, g.B @ u_k], [-K.B @ y_x, K.A - K.B @ y_k]])
    return np.linalg.eigvals(a)


@dataclass(frozen=True)
class RobustStability:
    """Result of the small-gain test: peak of sigma_max(M), its frequency, margin = 1/peak."""

    peak: float
    frequency: float
    nominal_stable: bool
    max_real_pole: float

    @property
    def margin(self) -> float:
        """1/peak (> 1 means robustly stable when nominally stable); 0 if nominally unstable."""
        return 1.0 / self.peak if self.nominal_stable else 0.0

    @property
    def robust(self) -> bool:
        """Nominally stable and sup sigma_max(M) < 1."""
        return self.nominal_stable and self.peak < 1.0


class SmallGainTest:
    """Robust-stability test for a fixed plant and uncertainty weight; G and W_A are evaluated once on
    the grid so that many controllers (e.g. every reduced order) can be checked cheaply."""

    def __init__(self, G: ct.StateSpace, W_A: ct.StateSpace, delta_outputs: list[str],
                 delta_inputs: list[str], controls: list[str], outputs: list[str],
                 omega: np.ndarray = DEFAULT_GRID):
        self.G = _sub(G, outputs, controls)
        self.W_A = W_A
        self.controls, self.outputs = list(controls), list(outputs)
        self.E = np.eye(len(outputs))[:, [outputs.index(y) for y in delta_outputs]]
        self.S_A = np.eye(len(controls))[[controls.index(u) for u in delta_inputs]]
        self.omega = np.asarray(omega, float)
        self._G, self._W = FrequencyResponse(self.G), FrequencyResponse(W_A)
        self._g, self._w = self._G(self.omega), self._W(self.omega)

    def _sigma_m(self, k_resp: FrequencyResponse, omega: np.ndarray | None) -> np.ndarray:
        """sigma_max(M(jw)) on ``omega`` (None: the test grid) for a controller's response."""
        if omega is None:
            g, w, omega = self._g, self._w, self.omega
        else:
            g, w = self._G(omega), self._W(omega)
        k = k_resp(omega)
        ks = np.linalg.solve(np.eye(len(self.controls)) + k @ g, k @ self.E)
        m = -w @ (self.S_A @ ks)
        return np.linalg.svd(m, compute_uv=False)[:, 0]

    def sigma_m(self, K: ct.StateSpace, omega: np.ndarray | None = None) -> np.ndarray:
        """sigma_max(M(jw)) on ``omega`` (default: the test grid)."""
        return self._sigma_m(FrequencyResponse(self._ordered(K)), omega)

    def check(self, K: ct.StateSpace) -> RobustStability:
        """Nominal stability and sup_w sigma_max(M(jw)) (grid, lightly damped pole frequencies, refinement)."""
        K = self._ordered(K)
        k_resp = FrequencyResponse(K)
        poles = closed_loop_poles(self.G, K)
        max_re = float(poles.real.max())
        damping = -poles.real / np.maximum(abs(poles), 1e-300)
        extra = abs(poles.imag[(damping < 0.3) & (abs(poles.imag) > 0)])
        sig = self._sigma_m(k_resp, None)
        peak, w_peak = float(sig.max()), float(self.omega[sig.argmax()])
        if extra.size:
            sig_x = self._sigma_m(k_resp, extra)
            if sig_x.max() > peak:
                peak, w_peak = float(sig_x.max()), float(extra[sig_x.argmax()])
        lo, hi = np.log(w_peak / 1.05), np.log(w_peak * 1.05)
        res = sopt.minimize_scalar(lambda lw: -self._sigma_m(k_resp, np.array([np.exp(lw)]))[0],
                                   bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
        if -res.fun > peak:
            peak, w_peak = float(-res.fun), float(np.exp(res.x))
        return RobustStability(peak, w_peak, max_re < 0.0, max_re)

    def _ordered(self, K: ct.StateSpace) -> ct.StateSpace:
        """K with inputs e_<y> in the test's output order and outputs in its control order."""
        return _sub(K, self.controls, [f"e_{y}" for y in self.outputs])


def robust_stability(G: ct.StateSpace, K: ct.StateSpace, W_A: ct.StateSpace, delta_outputs: list[str],
                     delta_inputs: list[str], omega: np.ndarray = DEFAULT_GRID) -> RobustStability:
    """Small-gain test sup sigma_max(M) < 1 for the loop of G (named) and K (inputs e_<y>)."""
    outputs = [e.removeprefix("e_") for e in K.input_labels]
    return SmallGainTest(G, W_A, delta_outputs, delta_inputs, list(K.output_labels), outputs, omega).check(K)


def loop_singular_values(G: ct.StateSpace, K: ct.StateSpace, omega: np.ndarray = DEFAULT_GRID
                         ) -> dict[str, np.ndarray]:
    """Singular values (n_omega, k) of S = (I + G K)^-1, K S and T = G K S = I - S, for plots."""
    g, k = freqresp(loop_plant(G, K), omega), freqresp(K, omega)
    s = np.linalg.inv(np.eye(g.shape[1]) + g @ k)
    sv = lambda x: np.linalg.svd(x, compute_uv=False)
    return {"S": sv(s), "KS": sv(k @ s), "T": sv(g @ k @ s)}
