"""Parametric uncertainty from the nonlinear slopes and its additive bound (paper Sect. 3.2.1, Eqs. 29-30).

An entry of A or B is uncertain when the extreme slope of the nonlinear model over the range of
interest differs from the linearised value by more than a threshold (0.1 in the paper):

    uncertain_ij  <=>  max(|X_lo,ij - X0_ij|, |X_hi,ij - X0_ij|) > threshold,   X in {A, B}

and then varies uniformly in [min(X_lo, X0), max(X_hi, X0)] (an entry may vary one way only).
Random models G_k = C (sI - A_k)^-1 B_k + D are compared with G_0 on the chosen outputs x inputs:

    l(w) = max_k sigma_max(G_k(jw) - G_0(jw)),   required: |w_a(jw)| >= l(w)   (W_A Delta = G_k - G_0)
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.optimize as sopt
from tqdm import tqdm

from .weights import additive_weight


@dataclass(frozen=True)
class UncertainEntries:
    """The uncertain entries of A and B (boolean masks) and their sampling intervals."""

    a0: np.ndarray
    b0: np.ndarray
    a_mask: np.ndarray
    b_mask: np.ndarray
    a_lo: np.ndarray
    a_hi: np.ndarray
    b_lo: np.ndarray
    b_hi: np.ndarray

    @property
    def n_a(self) -> int:
        """Number of uncertain entries of A (paper: 245)."""
        return int(self.a_mask.sum())

    @property
    def n_b(self) -> int:
        """Number of uncertain entries of B (paper: 476)."""
        return int(self.b_mask.sum())

    @property
    def n(self) -> int:
        """Number of uncertain parameters in all (paper: 721)."""
        return self.n_a + self.n_b


def classify(a0, b0, a_lo, a_hi, b_lo, b_hi, threshold: float = 0.1) -> UncertainEntries:
    """Mark entries whose extreme slopes differ from the nominal by more than ``threshold``."""
    a0, b0 = np.asarray(a0, float), np.asarray(b0, float)
    arrays = [np.asarray(x, float) for x in (a_lo, a_hi, b_lo, b_hi)]
    for x, ref, label in zip(arrays, (a0, a0, b0, b0), ("A_lo", "A_hi", "B_lo", "B_hi")):
        if x.shape != ref.shape:
            raise ValueError(f"{label} has shape {x.shape}, expected {ref.shape}")
    a_lo, a_hi, b_lo, b_hi = arrays
    a_mask = np.maximum(abs(a_lo - a0), abs(a_hi - a0)) > threshold
    b_mask = np.maximum(abs(b_lo - b0), abs(b_hi - b0)) > threshold
    return UncertainEntries(a0, b0, a_mask, b_mask, np.minimum(a_lo, a0), np.maximum(a_hi, a0),
                            np.minimum(b_lo, b0), np.maximum(b_hi, b0))


def sample(entries: UncertainEntries, n_models: int = 7210, seed: int = 0) -> np.ndarray:
    """Uniform random values of the uncertain entries, shape (n_models, n): A entries then B entries."""
    lo = np.concatenate([entries.a_lo[entries.a_mask], entries.b_lo[entries.b_mask]])
    hi = np.concatenate([entries.a_hi[entries.a_mask], entries.b_hi[entries.b_mask]])
    return np.random.default_rng(seed).uniform(lo, hi, size=(n_models, lo.size))


def perturbed(entries: UncertainEntries, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The models' (A_k, B_k), shapes (k, n, n) and (k, n, m): nominal with the sampled entries set."""
    values = np.atleast_2d(values)
    a = np.repeat(entries.a0[None], len(values), axis=0)
    b = np.repeat(entries.b0[None], len(values), axis=0)
    a[:, entries.a_mask] = values[:, :entries.n_a]
    b[:, entries.b_mask] = values[:, entries.n_a:]
    return a, b


@dataclass(frozen=True)
class Envelope:
    """sigma_max(G_k - G_0) per model and frequency, shape (n_models, n_omega), and its maximum l(w)."""

    omega: np.ndarray
    sigma: np.ndarray

    @property
    def envelope(self) -> np.ndarray:
        """l(w) = max_k sigma_max(G_k(jw) - G_0(jw))."""
        return self.sigma.max(axis=0)


def _response(a, b, w, c_sel, inputs, in_scale, eye):
    return c_sel @ np.linalg.solve(1j * w * eye - a, b[..., inputs] * in_scale)


def _chunk_sigma(entries: UncertainEntries, values: np.ndarray, c_sel, inputs, in_scale, omega, g0) -> np.ndarray:
    """sigma_max(G_k(jw) - G_0(jw)) (models x frequencies) of one chunk of sampled models (a task)."""
    eye = np.eye(entries.a0.shape[0])
    a, b = perturbed(entries, values)
    out = np.empty((len(values), len(omega)))
    for j, w in enumerate(omega):
        diff = _response(a, b, w, c_sel, inputs, in_scale, eye) - g0[j]
        out[:, j] = np.linalg.svd(diff, compute_uv=False)[:, 0]
    return out


def difference_envelope(entries: UncertainEntries, values: np.ndarray, c: np.ndarray,
                        outputs: list[int], inputs: list[int], omega: np.ndarray | None = None,
                        output_scale: np.ndarray | None = None, input_scale: np.ndarray | None = None,
                        chunk: int = 512, progress: bool = True, mapper=map) -> Envelope:
    """sigma_max of G_k - G_0 restricted to ``outputs`` x ``inputs`` (indices), for all sampled models.

    The normalised plant is compared when scales are given: G = diag(1/output_scale) G diag(input_scale)
    (the D_e, D_u diagonals of the selected signals). Per frequency and chunk of models the batched
    solve (jwI - A_k) X = B_k gives G_k = C X. Default grid: 60 points, 1e-3 .. 1e2 rad/s. The chunks
    are independent tasks of ``mapper`` (builtin ``map`` semantics; e.g. a Dask cluster's, see
    ``mba design --scheduler``).
    """
    omega = np.logspace(-3, 2, 60) if omega is None else np.asarray(omega, float)
    c_sel = np.asarray(c, float)[outputs]
    if output_scale is not None:
        c_sel = c_sel / np.asarray(output_scale, float)[:, None]
    in_scale = np.ones(len(inputs)) if input_scale is None else np.asarray(input_scale, float)
    eye = np.eye(entries.a0.shape[0])
    g0 = [_response(entries.a0, entries.b0, w, c_sel, inputs, in_scale, eye) for w in omega]
    starts = list(range(0, len(values), chunk))
    n = len(starts)
    parts = mapper(_chunk_sigma, [entries] * n, [values[s:s + chunk] for s in starts], [c_sel] * n, [inputs] * n,
                   [in_scale] * n, [omega] * n, [g0] * n)
    sigma = np.empty((len(values), len(omega)))
    with tqdm(total=n, desc="uncertainty envelope", unit="chunk", disable=not progress) as bar:
        for s, part in zip(starts, parts):
            sigma[s:s + chunk] = part
            bar.update()
    return Envelope(omega, sigma)


@dataclass(frozen=True)
class BoundCheck:
    """Whether |w(jw)| >= l(w); ``kind`` of the weight returned: 'given', 'gain' or 'fit<order>'."""

    bounded: bool
    worst_ratio: float
    kind: str
    weight: ct.StateSpace


def magnitude(weight: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """|w(jw)| of a SISO weight."""
    return np.abs(np.asarray(weight(1j * np.asarray(omega))).reshape(-1))


def check_bound(omega: np.ndarray, envelope: np.ndarray, weight: ct.StateSpace,
                fit_order: int | None = None) -> BoundCheck:
    """Check |w| >= l on the grid; if not, return the smallest gain multiple of ``weight`` that bounds
    l (``fit_order`` None) or a fitted weight of that order (1 or 2, see :func:`fit_weight`)."""
    ratio = float(np.max(envelope / magnitude(weight, omega)))
    if ratio <= 1.0 + 1e-9:
        return BoundCheck(True, ratio, "given", weight)
    if fit_order is None:
        scaled = ct.ss(weight.A, weight.B, ratio * weight.C, ratio * weight.D,
                       inputs=weight.input_labels, outputs=weight.output_labels,
                       states=weight.state_labels, name=f"{weight.name}_scaled")
        return BoundCheck(False, ratio, "gain", scaled)
    return BoundCheck(False, ratio, f"fit{fit_order}", fit_weight(omega, envelope, fit_order))


def fit_weight(omega: np.ndarray, envelope: np.ndarray, order: int) -> ct.StateSpace:
    """Tightest stable, minimum-phase overbound w = k prod(s/z_i + 1)/prod(s/p_i + 1) of l(w).

    Corner frequencies are searched (Nelder-Mead on their logarithms, kept within a decade of the
    grid) to minimise the mean log overbound; for each candidate the gain is k = max l/|shape|, so
    the result always bounds l on the grid. ``order`` in {1, 2}.
    """
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order}")
    keep = envelope > 0.0
    w, l = np.asarray(omega)[keep], np.asarray(envelope)[keep]
    s = 1j * w
    lo, hi = np.log(w[0] / 10.0), np.log(w[-1] * 10.0)

    def corners(theta):
        theta = np.clip(theta, lo, hi)
        return np.exp(theta[:order]), np.exp(theta[order:])

    def shape(theta):
        z, p = corners(theta)
        return np.abs(np.prod(s[:, None] / z + 1, axis=1) / np.prod(s[:, None] / p + 1, axis=1))

    def cost(theta):
        log_ratio = np.log(shape(theta)) - np.log(l)
        return np.mean(log_ratio - log_ratio.min())

    peak = np.log(w[np.argmax(l)])
    starts = [np.r_[np.full(order, lo), np.full(order, hi)]
              for lo in (np.log(w[0]), peak - 2.0) for hi in (peak, peak + 2.0, np.log(w[-1]))]
    best = min((sopt.minimize(cost, x0, method="Nelder-Mead",
                              options={"xatol": 1e-4, "fatol": 1e-8, "maxiter": 4000}) for x0 in starts),
               key=lambda r: r.fun)
    z, p = corners(best.x)
    k = float(np.max(l / shape(best.x)))
    num, den = np.array([k]), np.array([1.0])
    for zi in z:
        num = np.polymul(num, [1.0 / zi, 1.0])
    for pi in p:
        den = np.polymul(den, [1.0 / pi, 1.0])
    fitted = ct.tf2ss(num, den)
    template = additive_weight()
    return ct.ss(fitted.A, fitted.B, fitted.C, fitted.D, inputs=template.input_labels,
                 outputs=template.output_labels, states=[f"wfit_x{j}" for j in range(order)],
                 name=f"w_fit{order}")
