"""The inner-loop law as a discrete state-space system, with saturation handling and bumpless transfer.

The committed controller (``params/controllers/NAME.npz``, :mod:`autopilot.interface.controller_file`) is the normalised
discrete law

    x[k+1] = A x[k] + B e_n[k],    u_n[k] = C x[k] + D e_n[k],    e_n = D_e^-1 e,   u = D_u u_n

with e the errors (reference minus output, SI) of the named outputs and u the law's inputs (elevator_i,
aileron_i, rudder, thrust: deviations from trim, rad and N).

Saturation (observer-based anti-windup, the default): the limited output u_sat is fed back into the
state as an observer correction,

    x[k+1] = A x[k] + B e_n[k] + L (u_sat,n[k] - u_n[k]),

so while a channel is limited the law runs as the observer x+ = (A - L C) x + (B - L D) e_n + L u_sat,n,
which is stable by the choice of L (the steady Kalman gain of the dual problem: L = A P C^T (C P C^T +
r I)^-1 with P the stabilising solution of the discrete Riccati equation for (A^T, C^T), Q = I, R = r I,
r = ``aw_r``). Unsaturated, the correction is zero and the law is exactly the designed one. The Hanus
conditioning (``anti_windup='hanus'``: the error that would have produced u_sat, e_n + D^+ (u_sat,n -
u_n)) is kept for comparison (why it is not the default: docs/flight-code-notes.md). Bumpless transfer:
on engagement the state is set to the least-squares solution of C x = u_now,n - D e_n, so the first output
continues the command that was being flown.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

ANTI_WINDUP = ("observer", "hanus", "none")


class NonFiniteError(ValueError):
    """A non-finite error reached the law (:meth:`InnerLoop.errors_vector`); the law's state is unchanged.
    :meth:`autopilot.vehicle.Vehicle.loop` answers it by holding the last finite commands."""

    def __init__(self, message: str, what: str = "law input"):
        super().__init__(message)
        self.what = what


def observer_gain(A, C, r: float = 1.0) -> np.ndarray:
    """Anti-windup gain L (n x p) with A - L C stable: the dual steady Kalman gain for Q = I, R = r I."""
    A, C = np.asarray(A, float), np.asarray(C, float)
    n, p = A.shape[0], C.shape[0]
    if n == 0:
        return np.zeros((0, p))
    P = sla.solve_discrete_are(A.T, C.T, np.eye(n), r * np.eye(p))
    return A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + r * np.eye(p))


class InnerLoop:
    """Runs a discrete, normalised, named controller (inputs ``e_<y>``, outputs the law inputs)."""

    def __init__(self, A, B, C, D, inputs: list[str], outputs: list[str], D_u, D_e, dt_s: float,
                 u_min=None, u_max=None, anti_windup: str = "observer", aw_r: float = 1.0):
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"anti_windup must be one of {ANTI_WINDUP}, got {anti_windup!r}")
        self.A, self.B, self.C, self.D = (np.asarray(m, float) for m in (A, B, C, D))
        self.inputs = [s.removeprefix("e_") for s in inputs]
        self.outputs = list(outputs)
        self.du = np.diag(np.asarray(D_u, float)).copy()
        self.de = np.diag(np.asarray(D_e, float)).copy()
        self.dt_s = float(dt_s)
        n_u = len(self.outputs)
        self.u_min = np.full(n_u, -np.inf) if u_min is None else np.asarray(u_min, float)
        self.u_max = np.full(n_u, np.inf) if u_max is None else np.asarray(u_max, float)
        self.anti_windup = anti_windup
        self.D_pinv = np.linalg.pinv(self.D)
        self.C_pinv = np.linalg.pinv(self.C)
        self.L = observer_gain(self.A, self.C, aw_r) if anti_windup == "observer" else None
        self.x = np.zeros(self.A.shape[0])
        self.saturated = np.zeros(n_u, dtype=bool)

    @classmethod
    def from_file(cls, cf, u_min=None, u_max=None, **kw) -> "InnerLoop":
        """From a loaded :class:`autopilot.interface.controller_file.ControllerFile` (must be discrete)."""
        if not cf.dt_s > 0.0:
            raise ValueError(f"{cf.path}: the controller is continuous; the autopilot needs the discrete law")
        return cls(cf.A, cf.B, cf.C, cf.D, list(cf.inputs), list(cf.outputs), cf.D_u, cf.D_e, cf.dt_s,
                   u_min, u_max, **kw)

    def errors_vector(self, errors: dict) -> np.ndarray:
        """Normalised error vector from a dict name -> SI error (every input must be present and finite)."""
        e = np.array([errors[name] for name in self.inputs], dtype=float)
        if not np.all(np.isfinite(e)):
            bad = [n for n, v in zip(self.inputs, e) if not np.isfinite(v)]
            raise NonFiniteError(f"non-finite errors for {bad}")
        return e / self.de

    def engage(self, errors: dict, u_now) -> None:
        """Bumpless transfer: the next output continues ``u_now`` (SI law inputs)."""
        en = self.errors_vector(errors)
        un = np.asarray(u_now, float) / self.du
        self.x = self.C_pinv @ (un - self.D @ en)

    def step(self, errors: dict) -> np.ndarray:
        """One sample: the limited law inputs (SI, order of ``outputs``)."""
        en = self.errors_vector(errors)
        un = self.C @ self.x + self.D @ en
        u = un * self.du
        u_sat = np.clip(u, self.u_min, self.u_max)
        self.saturated = u_sat != u
        x_next = self.A @ self.x
        if self.saturated.any():
            du_n = u_sat / self.du - un
            if self.anti_windup == "observer":
                x_next += self.L @ du_n
            elif self.anti_windup == "hanus":
                en = en + self.D_pinv @ du_n
        self.x = x_next + self.B @ en
        return u_sat
