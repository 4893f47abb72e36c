"""Controller order reduction by balanced truncation with the robust-stability stop criterion (Sect. 3.2.1).

As MATLAB's balred: K = K_s + K_u is split into its stable part and its unstable part (poles with
Re >= -1e-8 max(1, |p|)) by an ordered real Schur form and a Sylvester equation
T11 X - X T22 + T12 = 0; K_u is kept whole, K_s is balanced once by the square-root method

    W_c = L_c L_c^T,  W_o = L_o L_o^T (Hammarling factors, SLICOT sb03od),  L_o^T L_c = U Sigma V^T,
    T = L_c V Sigma^-1/2,  T^-1 = Sigma^-1/2 U^T L_o^T   (Sigma: Hankel singular values)

and every order r is read off the one balanced realisation: 'truncate' keeps the leading r_s = r -
n_u states (A11, B1, C1, D); 'matchdc' (MATLAB's default) residualises the others (A11 - A12 A22^-1
A21, ..., D - C2 A22^-1 B2), matching the DC gain. States whose Hankel singular value is below
1e-12 sigma_1 are dropped as non-minimal. Order r runs from n_u + k (the minimal realisation) down to
n_u; the full original controller is checked as well.

:func:`reduce_by_margin` is the alternative stop criterion of the pipeline: the lowest order up to a cap
whose loop keeps a margin (the input disk margin of the sampled loop) at or above a target, found by
bisection over the balanced orders (a margin function of the controller is passed in).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg as sla

from .robustness import RobustStability, SmallGainTest

METHODS = ("truncate", "matchdc")


class BalancedController:
    """Stable/unstable split and balanced realisation of the stable part of K, computed once."""

    def __init__(self, K: ct.StateSpace, offset: float = 1e-8, hsv_tol: float = 1e-12):
        self.K = K
        A, B, C = K.A, K.B, K.C
        n = A.shape[0]
        stable = lambda re, im: re < -offset * max(1.0, np.hypot(re, im))
        T, Z, ns = sla.schur(A, output="real", sort=stable)
        X = sla.solve_sylvester(T[:ns, :ns], -T[ns:, ns:], -T[:ns, ns:])
        shear = np.eye(n)
        shear[:ns, ns:] = X
        inv_shear = np.eye(n)
        inv_shear[:ns, ns:] = -X
        Bz, Cz = inv_shear @ Z.T @ B, C @ Z @ shear
        self.A_u, self.B_u, self.C_u = T[ns:, ns:], Bz[ns:], Cz[:, ns:]
        stable_part = ct.ss(T[:ns, :ns], Bz[:ns], Cz[:, :ns], np.zeros_like(K.D))
        if ns:
            Lc = ct.gram(stable_part, "cf").T
            Lo = ct.gram(stable_part, "of").T
            U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
        else:
            hsv = np.zeros(0)
        k = int(np.sum(hsv > hsv_tol * (hsv[0] if ns else 1.0)))
        self.hsv = hsv
        if k:
            s = hsv[:k] ** -0.5
            Tb = Lc @ Vt[:k].T * s
            Ti = (s[:, None] * U[:, :k].T) @ Lo.T
            self.A_s, self.B_s, self.C_s = Ti @ T[:ns, :ns] @ Tb, Ti @ Bz[:ns], Cz[:, :ns] @ Tb
        else:
            self.A_s, self.B_s, self.C_s = np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0))

    @property
    def n_unstable(self) -> int:
        """Order of the unstable part (always kept)."""
        return self.A_u.shape[0]

    @property
    def n_minimal(self) -> int:
        """Order of the balanced realisation: unstable part + significant Hankel singular values."""
        return self.n_unstable + self.A_s.shape[0]

    def reduce(self, order: int, method: str = "truncate") -> ct.StateSpace:
        """Reduced controller of the given order (n_unstable <= order <= n_minimal), names kept."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not self.n_unstable <= order <= self.n_minimal:
            raise ValueError(f"order must be in [{self.n_unstable}, {self.n_minimal}], got {order}")
        r = order - self.n_unstable
        A, B, C, D = self.A_s, self.B_s, self.C_s, self.K.D
        a, b, c, d = A[:r, :r], B[:r], C[:, :r], D
        if method == "matchdc" and r < A.shape[0]:
            a22_inv_a21 = np.linalg.solve(A[r:, r:], A[r:, :r])
            a22_inv_b2 = np.linalg.solve(A[r:, r:], B[r:])
            a, b = a - A[:r, r:] @ a22_inv_a21, b - A[:r, r:] @ a22_inv_b2
            c, d = c - C[:, r:] @ a22_inv_a21, d - C[:, r:] @ a22_inv_b2
        return ct.ss(sla.block_diag(a, self.A_u), np.vstack([b, self.B_u]), np.hstack([c, self.C_u]), d,
                     inputs=self.K.input_labels, outputs=self.K.output_labels,
                     states=[f"xK_{i}" for i in range(order)], name=f"K{order}")


@dataclass(frozen=True)
class ReductionCurve:
    """Robust stability of every order (descending), and the lowest order reached before the first
    failure going down from the full order (the paper's stop criterion)."""

    orders: np.ndarray
    results: tuple[RobustStability, ...]
    balanced: BalancedController
    method: str

    @property
    def margins(self) -> np.ndarray:
        """1/sup sigma_max(M) per order (0 where nominally unstable)."""
        return np.array([r.margin for r in self.results])

    @property
    def robust(self) -> np.ndarray:
        """Robustly stable per order."""
        return np.array([r.robust for r in self.results])

    @property
    def lowest_order(self) -> int | None:
        """Lowest order with every order from the full one down to it robustly stable (None if the
        full controller is not)."""
        ok = self.robust
        if not ok[0]:
            return None
        first_fail = int(np.argmin(ok)) if not ok.all() else len(ok)
        return int(self.orders[first_fail - 1])

    @property
    def monotone(self) -> bool:
        """True if robust stability, once lost going down in order, is never regained."""
        ok = self.robust
        return not any(ok[i + 1] and not ok[i] for i in range(len(ok) - 1))

    def controller(self, order: int) -> ct.StateSpace:
        """The controller of that order (the original one at the full order)."""
        return self.balanced.K if order == self.orders[0] else self.balanced.reduce(order, self.method)


def reduction_curve(K: ct.StateSpace, test: SmallGainTest, method: str = "truncate") -> ReductionCurve:
    """Balance K once, then check robust stability at the full order and every order n_minimal .. n_u."""
    bal = BalancedController(K)
    orders = [K.nstates] + [r for r in range(bal.n_minimal, bal.n_unstable - 1, -1) if r != K.nstates]
    results = tuple(test.check(K if r == K.nstates else bal.reduce(r, method)) for r in orders)
    return ReductionCurve(np.array(orders), results, bal, method)


def reduce_by_margin(K: ct.StateSpace, margin, max_order: int, target: float, method: str = "truncate",
                     lowest: bool = False) -> dict:
    """Order ``max_order`` if margin(K_r) >= min(target, margin(K)) there (0 for an unstable loop), else
    the orders above it upwards in steps of 10 up to the full order; with ``lowest`` the lowest order
    r <= ``max_order`` that keeps the margin, by bisection between n_unstable and ``max_order`` (assumes
    the margin grows with the order). Returns dict(order, K, orders, margins, criterion)."""
    bal = BalancedController(K)
    full = margin(K)
    goal = min(target, full)
    tried: dict[int, float] = {}

    def ok(r: int) -> bool:
        if r not in tried:
            tried[r] = margin(K if r >= bal.n_minimal else bal.reduce(r, method))
        return tried[r] >= goal

    hi = min(max_order, bal.n_minimal)
    while not ok(hi) and hi < bal.n_minimal:
        hi = min(hi + 10, bal.n_minimal)
    lo = bal.n_unstable
    if lowest and ok(hi):
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid
    order = hi if ok(hi) else K.nstates
    K_r = K if order >= bal.n_minimal else bal.reduce(order, method)
    rows = sorted(tried.items(), reverse=True)
    return {"order": int(K_r.nstates), "K": K_r, "orders": [int(r) for r, _ in rows],
            "margins": [float(m) for _, m in rows],
            "criterion": f"input disk margin >= {goal:.3g} (target {target:g}, full order {full:.3g}), "
                         f"{'lowest order' if lowest else 'order'} <= {max_order}"}
