"""The inner-loop law as a discrete state-space system, with saturation handling and bumpless transfer.

The committed controller (``params/controllers/NAME.npz``, :mod:`sitl.design.export`) is the normalised
discrete law

    x[k+1] = A x[k] + B e_n[k],    u_n[k] = C x[k] + D e_n[k],    e_n = D_e^-1 e,   u = D_u u_n

with e the errors (reference minus output, SI) of the named outputs and u the law's inputs (elevator_i,
aileron_i, rudder, thrust: deviations from trim, rad and N).

Saturation (anti-windup, Hanus conditioning for a non-square D): when the limited output u_sat differs
from u, the state is advanced with the error that would have produced u_sat,
e_n + D^+ (u_sat,n - u_n) (D^+ the pseudo-inverse), so the state stays consistent with what the
actuators do. Bumpless transfer: on engagement the state is set to the least-squares solution of
C x = u_now,n - D e_n, so the first output continues the command that was being flown.
"""

from __future__ import annotations

import numpy as np


class InnerLoop:
    """Runs a discrete, normalised, named controller (inputs ``e_<y>``, outputs the law inputs)."""

    def __init__(self, A, B, C, D, inputs: list[str], outputs: list[str], D_u, D_e, dt_s: float,
                 u_min=None, u_max=None):
        self.A, self.B, self.C, self.D = (np.asarray(m, float) for m in (A, B, C, D))
        self.inputs = [s.removeprefix("e_") for s in inputs]
        self.outputs = list(outputs)
        self.du = np.diag(np.asarray(D_u, float)).copy()
        self.de = np.diag(np.asarray(D_e, float)).copy()
        self.dt_s = float(dt_s)
        n_u = len(self.outputs)
        self.u_min = np.full(n_u, -np.inf) if u_min is None else np.asarray(u_min, float)
        self.u_max = np.full(n_u, np.inf) if u_max is None else np.asarray(u_max, float)
        self.D_pinv = np.linalg.pinv(self.D)
        self.C_pinv = np.linalg.pinv(self.C)
        self.x = np.zeros(self.A.shape[0])
        self.saturated = np.zeros(n_u, dtype=bool)

    @classmethod
    def from_file(cls, cf, u_min=None, u_max=None) -> "InnerLoop":
        """From a loaded :class:`sitl.design.export.ControllerFile` (must be discrete)."""
        K = cf.K
        if not K.isdtime(strict=True):
            raise ValueError(f"{cf.path}: the controller is continuous; the autopilot needs the discrete law")
        return cls(K.A, K.B, K.C, K.D, list(K.input_labels), list(K.output_labels), cf.D_u, cf.D_e, float(K.dt),
                   u_min, u_max)

    def errors_vector(self, errors: dict) -> np.ndarray:
        """Normalised error vector from a dict name -> SI error (every input must be present and finite)."""
        e = np.array([errors[name] for name in self.inputs], dtype=float)
        if not np.all(np.isfinite(e)):
            bad = [n for n, v in zip(self.inputs, e) if not np.isfinite(v)]
            raise ValueError(f"non-finite errors for {bad}")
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
        if self.saturated.any():
            en = en + self.D_pinv @ (u_sat / self.du - un)
        self.x = self.A @ self.x + self.B @ en
        return u_sat
