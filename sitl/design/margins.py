"""Disk margins of a MIMO feedback loop: loop-at-a-time, simultaneous (multiloop, structured) and unstructured.

Definitions (as MATLAB's ``diskmargin`` with balanced skew sigma = 0). For the negative-feedback loop
with loop transfer L (square, n channels), S = (I + L)^-1, T = L S, each channel i is multiplied by

    f_i = (1 + delta_i / 2) / (1 - delta_i / 2),   |delta_i| < alpha,   delta_i complex

(one scalar per channel). The loop stays stable for every such perturbation iff it is nominally stable
and alpha <= alpha_max with

    alpha_max = 1 / sup_w mu_Delta(M(jw)),   M = S - I/2 = (S - T)/2,   Delta = diag(delta_1..delta_n).

* simultaneous (multiloop) margin: mu over diagonal complex Delta. mu is bracketed per frequency:
  upper bound min_D sigma_max(D M D^-1) over positive diagonal D (Osborne balancing as the start, then
  BFGS on log D with the exact gradient sigma (|u|^2 - |v|^2) of the largest singular value; for n <= 3
  complex scalars the bound equals mu), lower bound max over unitary diagonal Q of rho(Q M) (local
  ascent from the phases of the upper bound's singular vectors, and the largest diagonal |M_ii|);
  the reported margin is 1 / upper bound (guaranteed), the lower bound's margin brackets it;
* unstructured margin: 1 / sup sigma_max(M) (any full complex perturbation matrix of that size);
* loop-at-a-time margin of channel i: 1 / sup |M_ii| (only that channel perturbed, the others closed).

Each margin alpha implies the gain margin [(1 - alpha/2)/(1 + alpha/2), (1 + alpha/2)/(1 - alpha/2)]
(upper end infinite for alpha >= 2) and the phase margin +-2 atan(alpha/2).

The loop is analysed at the plant input (broken at the law outputs, L = K G) and at the plant output
(broken at the measured outputs, L = G K), in discrete time when the systems are discrete (frequency
grid up to the Nyquist frequency pi/dt). :func:`sampled_loop` builds the sampled plant the flight code
sees: the continuous plant with actuators (:func:`actuated_plant`: second order w, zeta on every
surface channel, first order tau on thrust), ZOH-sampled at the controller's sample time. The SITL and
the flight code apply the commands computed from the samples at t over [t, t + dt] (autopilot.flight,
sitl.process lockstep), so there is no extra one-sample delay; ``delay_samples`` adds one if needed.

The worst direction is the channel weighting of the mu maximiser at the worst frequency: |x_i| of the
eigenvector of Q M for the largest |eigenvalue| (normalised to max 1).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.optimize as sopt

from .robustness import FrequencyResponse


def gain_margin(alpha: float) -> tuple[float, float]:
    """Gain interval [(1 - a/2)/(1 + a/2), (1 + a/2)/(1 - a/2)] implied by disk margin a (sigma = 0)."""
    h = alpha / 2.0
    lo = max(0.0, (1.0 - h) / (1.0 + h))
    hi = math.inf if h >= 1.0 - 1e-9 else (1.0 + h) / (1.0 - h)
    return lo, hi


def phase_margin_deg(alpha: float) -> float:
    """Phase margin +-2 atan(a/2) (deg) implied by disk margin a (sigma = 0)."""
    return math.degrees(2.0 * math.atan(alpha / 2.0))


def _osborne(M: np.ndarray, iters: int = 60) -> np.ndarray:
    """Log diagonal scaling x (D = diag(exp x)) balancing the row and column norms of the off-diagonal
    |M| (Osborne's balancing, all indices updated at once with half steps)."""
    A = np.abs(M) ** 2
    np.fill_diagonal(A, 0.0)
    n = A.shape[0]
    x = np.zeros(n)
    for _ in range(iters):
        e2 = np.exp(2.0 * x)
        r = (A / e2[None, :]).sum(axis=1) * e2  # squared row norms of D |M| D^-1
        c = (A * e2[:, None]).sum(axis=0) / e2  # squared column norms
        ok = (r > 1e-300) & (c > 1e-300)
        step = np.where(ok, 0.25 * np.log(np.where(ok, c, 1.0) / np.where(ok, r, 1.0)), 0.0)
        x += 0.5 * step
        if np.abs(step).max() < 1e-4:
            break
    return x


def mu_upper(M: np.ndarray, x0: np.ndarray | None = None, refine: bool = True
             ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Upper bound min_D sigma_max(D M D^-1) of mu over diagonal complex scalars.

    Returns (bound, log D, left and right singular vectors of D M D^-1)."""
    n = M.shape[0]
    if n == 1:
        return float(abs(M[0, 0])), np.zeros(1), np.ones(1, complex), np.ones(1, complex)
    x = _osborne(M) if x0 is None else np.asarray(x0, float).copy()

    def f(x):
        e = np.exp(x)
        N = (e[:, None] * M) / e[None, :]
        U, s, Vh = np.linalg.svd(N)
        u, v = U[:, 0], Vh[0].conj()
        return s[0], s[0] * (np.abs(u) ** 2 - np.abs(v) ** 2)

    if refine:
        res = sopt.minimize(f, x, jac=True, method="BFGS", options={"gtol": 1e-6, "maxiter": 200})
        x = res.x if res.fun <= f(x)[0] else x
    e = np.exp(x)
    N = (e[:, None] * M) / e[None, :]
    U, s, Vh = np.linalg.svd(N)
    return float(s[0]), x, U[:, 0], Vh[0].conj()


def mu_lower(M: np.ndarray, u: np.ndarray | None = None, v: np.ndarray | None = None,
             x: np.ndarray | None = None, iters: int = 60) -> tuple[float, np.ndarray]:
    """Lower bound max_Q rho(Q M) (Q unitary diagonal) by local ascent; returns (bound, channel weights).

    Start: Q from the phases of the upper bound's singular vectors (D-scaled: v_i / u_i unscaled) and
    the identity; then a fixed-point power iteration on the phases."""
    n = M.shape[0]

    def rho(phases):
        w, V = np.linalg.eig(np.exp(1j * phases)[:, None] * M)
        k = int(np.argmax(np.abs(w)))
        return float(abs(w[k])), V[:, k]

    starts = [np.zeros(n)]
    if u is not None and v is not None:
        e = np.ones(n) if x is None else np.exp(x)
        # N = D M D^-1, N v = s u  ->  M (D^-1 v) = s D^-1 u: choose Q so that Q (D^-1 u) ~ (D^-1 v)
        a, b = v / e, u / e
        starts.append(np.angle(a) - np.angle(b))
    best, best_vec = -1.0, np.ones(n)
    for ph in starts:
        r, vec = rho(ph)
        # power iteration: x <- Q M x with Q aligning the phases of M x to those of x
        xv = vec
        for _ in range(iters):
            y = M @ xv
            ph_new = np.angle(xv) - np.angle(np.where(abs(y) > 1e-300, y, 1.0))
            r_new, vec_new = rho(ph_new)
            if r_new <= r * (1 + 1e-9):
                break
            r, ph, xv = r_new, ph_new, vec_new
        if r > best:
            best, best_vec = r, xv
    diag = np.abs(np.diag(M))
    if diag.max() > best:
        i = int(np.argmax(diag))
        best, best_vec = float(diag[i]), np.eye(n)[i]
    w = np.abs(best_vec)
    return best, w / max(w.max(), 1e-300)


@dataclass
class DiskMargins:
    """Disk margins of one loop (see the module docstring); ``*_alpha`` are the disk sizes."""

    alpha: float  # simultaneous, from the mu upper bound (guaranteed)
    alpha_lower_bound_mu: float  # 1 / mu lower bound: the true simultaneous margin lies in [alpha, this]
    frequency: float  # worst frequency (rad/s)
    direction: dict[str, float]  # channel weights of the mu maximiser at the worst frequency (max 1)
    unstructured_alpha: float
    unstructured_frequency: float
    loop_at_a_time: dict[str, float]  # alpha per channel
    loop_at_a_time_frequency: dict[str, float]
    sensitivity_peak: float  # sup sigma_max(S)
    sensitivity_peak_frequency: float
    nominally_stable: bool
    omega: np.ndarray = field(repr=False)
    mu_upper: np.ndarray = field(repr=False)
    sigma_m: np.ndarray = field(repr=False)
    sigma_s: np.ndarray = field(repr=False)  # singular values of S, (n_omega, n)

    @property
    def gain_margin(self) -> tuple[float, float]:
        return gain_margin(self.alpha)

    @property
    def phase_margin_deg(self) -> float:
        return phase_margin_deg(self.alpha)

    def worst_channels(self, k: int = 6, threshold: float = 0.3) -> list[str]:
        """The channels of the worst direction with weight >= ``threshold``, largest first (at most k)."""
        ranked = sorted(self.direction.items(), key=lambda kv: -kv[1])
        return [c for c, w in ranked[:k] if w >= threshold]

    def summary(self) -> dict:
        """JSON-ready record."""
        lat_min = min(self.loop_at_a_time, key=self.loop_at_a_time.get)
        gm = self.gain_margin
        return {"alpha": self.alpha, "alpha_mu_lower_bound": self.alpha_lower_bound_mu,
                "frequency_rad_s": self.frequency, "worst_direction": self.worst_channels(),
                "direction_weights": {k: round(v, 3) for k, v in self.direction.items() if v >= 0.05},
                "gain_margin": [gm[0], gm[1] if math.isfinite(gm[1]) else None],
                "phase_margin_deg": self.phase_margin_deg,
                "unstructured_alpha": self.unstructured_alpha, "unstructured_frequency_rad_s": self.unstructured_frequency,
                "loop_at_a_time_min": {"channel": lat_min, "alpha": self.loop_at_a_time[lat_min],
                                       "frequency_rad_s": self.loop_at_a_time_frequency[lat_min]},
                "sensitivity_peak": self.sensitivity_peak,
                "sensitivity_peak_frequency_rad_s": self.sensitivity_peak_frequency,
                "nominally_stable": self.nominally_stable}


def default_grid(dt: float | None, n: int = 300) -> np.ndarray:
    """Log grid from 1e-5 rad/s to 0.999 x Nyquist (discrete) or 1e3 rad/s (continuous)."""
    top = 0.999 * math.pi / dt if dt else 1e3
    return np.logspace(-5, math.log10(top), n)


def _closed_loop_stable(L: ct.StateSpace) -> bool:
    """Stability of the unit negative feedback around L (square)."""
    n = L.ninputs
    F = np.linalg.inv(np.eye(n) + L.D)
    A = L.A - L.B @ F @ L.C
    if A.shape[0] == 0:
        return True
    ev = np.linalg.eigvals(A)
    if L.isdtime(strict=True):
        return bool(np.max(np.abs(ev)) < 1.0)
    return bool(np.max(ev.real) < 0.0)


def disk_margins(L: ct.StateSpace, channels: list[str] | None = None, omega: np.ndarray | None = None,
                 refine_peak: bool = True, max_refine: int = 40) -> DiskMargins:
    """Disk margins of the negative-feedback loop around the square loop transfer L (continuous or
    discrete). ``channels``: names of the loop channels (default L's input names); at most
    ``max_refine`` grid points get the BFGS refinement of the upper bound (in decreasing order of their
    Osborne bound; the others keep that bound, so the result stays a guaranteed margin)."""
    dt = L.dt if L.isdtime(strict=True) else None
    omega = default_grid(dt) if omega is None else np.asarray(omega, float)
    channels = list(channels or L.input_labels)
    n = L.ninputs
    fr = FrequencyResponse(L)
    stable = _closed_loop_stable(L)

    def m_of(w):
        l = fr(np.atleast_1d(w))
        S = np.linalg.inv(np.eye(n)[None] + l)
        return S - 0.5 * np.eye(n)[None], S

    Mw, Sw = m_of(omega)
    sig_m = np.linalg.svd(Mw, compute_uv=False)[:, 0]
    sig_s = np.linalg.svd(Sw, compute_uv=False)
    diag = np.abs(np.diagonal(Mw, axis1=1, axis2=2))
    # upper bound on every grid point: Osborne scaling (cheap, valid); then BFGS refinement of the points
    # in decreasing order of that bound until the next one cannot beat the best refined value
    mu_up = np.empty(omega.size)
    for k in range(omega.size):
        mu_up[k] = mu_upper(Mw[k], refine=False)[0]
    best = 0.0
    for j, k in enumerate(np.argsort(-mu_up)):
        if mu_up[k] <= best or j >= max_refine:  # beyond max_refine the Osborne values stay (still bounds)
            break
        mu_up[k] = mu_upper(Mw[k])[0]
        best = max(best, mu_up[k])
    k = int(np.argmax(mu_up))
    w_peak, peak = float(omega[k]), float(mu_up[k])
    if refine_peak:
        lo = omega[max(k - 1, 0)]
        hi = omega[min(k + 1, omega.size - 1)]
        res = sopt.minimize_scalar(lambda lw: -mu_upper(m_of(np.exp(lw))[0][0])[0],
                                   bounds=(np.log(lo), np.log(hi)), method="bounded", options={"xatol": 1e-4})
        if -res.fun > peak:
            peak, w_peak = float(-res.fun), float(np.exp(res.x))
    Mp = m_of(w_peak)[0][0]
    ub, xs, u, v = mu_upper(Mp)
    lb, weights = mu_lower(Mp, u, v, xs)
    # the lower bound at the peak of the upper bound may be beaten elsewhere: check the loop-at-a-time peak
    lb = max(lb, float(diag.max()))
    lat = {c: (1.0 / diag[:, i].max() if diag[:, i].max() > 0 else math.inf) for i, c in enumerate(channels)}
    lat_w = {c: float(omega[int(np.argmax(diag[:, i]))]) for i, c in enumerate(channels)}
    ks = int(np.argmax(sig_s[:, 0]))
    km = int(np.argmax(sig_m))
    alpha = 1.0 / peak if stable else 0.0
    return DiskMargins(alpha=alpha, alpha_lower_bound_mu=(1.0 / lb if stable else 0.0), frequency=w_peak,
                       direction={c: float(w) for c, w in zip(channels, weights)},
                       unstructured_alpha=(1.0 / sig_m.max() if stable else 0.0),
                       unstructured_frequency=float(omega[km]), loop_at_a_time=lat, loop_at_a_time_frequency=lat_w,
                       sensitivity_peak=float(sig_s[ks, 0]), sensitivity_peak_frequency=float(omega[ks]),
                       nominally_stable=stable, omega=omega, mu_upper=mu_up, sigma_m=sig_m, sigma_s=sig_s)


def actuated_plant(G: ct.StateSpace, controls: list[str], omega_act: float = 18.95, zeta: float = 0.7,
                   thrust_tau_s: float = 0.5, thrust_pattern: str = r"thrust(_diff)?") -> ct.StateSpace:
    """G (continuous, named) in series with the actuators on ``controls`` (its inputs of those names):
    second order w^2/(s^2 + 2 zeta w s + w^2) on every surface channel, 1/(tau s + 1) on the engine channels
    (names matching ``thrust_pattern``: the common and the differential thrust). The
    other inputs of G pass directly. Names kept; actuator states act_<u>_x0/x1."""
    blocks_a, blocks_b, blocks_c, names = [], [], [], []
    for u in G.input_labels:
        if u not in controls:
            continue
        if re.fullmatch(thrust_pattern, u):
            a, b, c = np.array([[-1.0 / thrust_tau_s]]), np.array([[1.0 / thrust_tau_s]]), np.array([[1.0]])
        else:
            w = omega_act
            a = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])
            b = np.array([[0.0], [w * w]])
            c = np.array([[1.0, 0.0]])
        blocks_a.append(a)
        blocks_b.append(b)
        blocks_c.append(c)
        names += [f"act_{u}_x{j}" for j in range(a.shape[0])]
    import scipy.linalg as sla
    Aa, Ba, Ca = sla.block_diag(*blocks_a), sla.block_diag(*blocks_b), sla.block_diag(*blocks_c)
    iu = [G.input_index[u] for u in controls]
    io = [i for i in range(G.ninputs) if G.input_labels[i] not in controls]
    nx, na = G.nstates, Aa.shape[0]
    A = np.block([[G.A, G.B[:, iu] @ Ca], [np.zeros((na, nx)), Aa]])
    B = np.zeros((nx + na, G.ninputs))
    B[:nx, io] = G.B[:, io]
    B[nx:, iu] = Ba
    C = np.hstack([G.C, G.D[:, iu] @ Ca])
    D = G.D.copy()
    D[:, iu] = 0.0
    return ct.ss(A, B, C, D, inputs=list(G.input_labels), outputs=list(G.output_labels),
                 states=list(G.state_labels) + names, name=f"{G.name}_act")


def delay(n_channels: int, samples: int, dt: float) -> ct.StateSpace:
    """Discrete delay of ``samples`` samples on ``n_channels`` channels (identity for 0)."""
    if samples == 0:
        return ct.ss([], [], [], np.eye(n_channels), dt)
    n = n_channels * samples
    A = np.zeros((n, n))
    A[n_channels:, :-n_channels] = np.eye(n - n_channels)
    B = np.zeros((n, n_channels))
    B[:n_channels] = np.eye(n_channels)
    C = np.zeros((n_channels, n))
    C[:, -n_channels:] = np.eye(n_channels)
    return ct.ss(A, B, C, np.zeros((n_channels, n_channels)), dt)


@dataclass
class LoopMargins:
    """Disk margins at the plant input and output of one law."""

    input: DiskMargins
    output: DiskMargins | None

    def summary(self) -> dict:
        i, o = self.input, self.output
        if o is None:
            return {"disk_margin_input": i.alpha, "disk_margin_input_frequency_rad_s": i.frequency,
                    "disk_margin_input_direction": i.worst_channels(), "input": i.summary()}
        return {"disk_margin_input": i.alpha, "disk_margin_input_frequency_rad_s": i.frequency,
                "disk_margin_input_direction": i.worst_channels(),
                "disk_margin_output": o.alpha, "disk_margin_output_frequency_rad_s": o.frequency,
                "disk_margin_output_direction": o.worst_channels(),
                "input": i.summary(), "output": o.summary()}


def sampled_loop(Gn: ct.StateSpace, K: ct.StateSpace, controls: list[str], outputs: list[str],
                 actuators: bool = True, delay_samples: int = 0, **act) -> tuple[ct.StateSpace, ct.StateSpace]:
    """(G_d, K_d): the plant restricted to ``controls`` -> ``outputs`` (with actuators, ZOH-sampled at
    K's sample time, plus ``delay_samples`` samples of input delay) and K (inputs e_<y> in ``outputs``
    order, outputs in ``controls`` order; sampled by Tustin if continuous with dt given in ``act``)."""
    from .robustness import _sub

    Ga = actuated_plant(Gn, controls, **act) if actuators else Gn
    Gs = _sub(Ga, outputs, controls)
    k = _sub(K, controls, [f"e_{y}" for y in outputs])
    if not K.isdtime(strict=True):
        return Gs, k
    dt = K.dt
    k = ct.ss(k.A, k.B, k.C, k.D, dt, inputs=k.input_labels, outputs=k.output_labels)
    gd = ct.sample_system(ct.ss(Gs.A, Gs.B, Gs.C, Gs.D), dt, method="zoh")
    if delay_samples:
        gd = ct.series(delay(len(controls), delay_samples, dt), gd)
    gd = ct.ss(gd.A, gd.B, gd.C, gd.D, dt, inputs=list(controls), outputs=list(outputs))
    return gd, k


def loop_margins(Gn: ct.StateSpace, K: ct.StateSpace, controls: list[str], outputs: list[str],
                 actuators: bool = True, delay_samples: int = 0, omega: np.ndarray | None = None,
                 output: bool = True, **act) -> LoopMargins:
    """Disk margins at the plant input (L = K G, channels ``controls``) and output (L = G K, channels
    ``outputs``) of the loop u = K e, e = r - y (the law's sign convention: L = K G with negative
    feedback); ``output`` False skips the output loop."""
    g, k = sampled_loop(Gn, K, controls, outputs, actuators, delay_samples, **act)
    Li = ct.series(g, k)  # u -> y -> u: K G
    Lo = ct.series(k, g)  # e -> u -> y: G K
    Li = ct.ss(Li.A, Li.B, Li.C, Li.D, Li.dt, inputs=list(controls), outputs=list(controls))
    Lo = ct.ss(Lo.A, Lo.B, Lo.C, Lo.D, Lo.dt, inputs=list(outputs), outputs=list(outputs))
    return LoopMargins(disk_margins(Li, list(controls), omega),
                       disk_margins(Lo, list(outputs), omega) if output else None)
