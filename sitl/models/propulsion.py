"""Engines: one per aircraft, thrust along body x through the CG (paper Eq. 14), first-order lag.

    dF/dt = (clip(F_cmd, F_min, F_max) - F) / tau           (N/s)

No thrust moment (the thrust line passes through the CG, paper Eq. 12).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EngineModel:
    """Thrust limits (N) and lag time constant (s), the same for every aircraft."""

    thrust_min_n: float
    thrust_max_n: float
    time_constant_s: float

    @classmethod
    def from_airframe(cls, af) -> "EngineModel":
        e = af.engine
        return cls(e.thrust_min_n, e.thrust_max_n, e.time_constant_s)

    def thrust_rate(self, thrust_n: np.ndarray, command_n: np.ndarray) -> np.ndarray:
        """dF/dt (N/s) of every engine for the commanded thrust (clipped to the limits)."""
        target = np.clip(command_n, self.thrust_min_n, self.thrust_max_n)
        return (target - thrust_n) / self.time_constant_s
