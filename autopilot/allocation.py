"""Yaw allocation: the rudder command beyond the rudder's travel flown as differential thrust.

The inner law commands one common rudder deflection delta_r (rad, deviation from trim). On hale10 the
rudder is weak (20 deg of it yaws the formation at 0.036 deg/s^2) and in turbulence the law asks for more
than its travel; saturated, the loop the law was designed for is broken and the formation wanders off its
heading (docs/design-notes.md, "Yaw allocation"). Differential thrust gives the same yaw moment per newton
at 1/RUDD_DT_K of a degree, so the part of the command beyond the travel is flown by it (a daisy chain, as
ArduPlane's RUDD_DT_GAIN flies rudder as differential thrust on twins, but only beyond the travel, so that
within it the designed loop is unchanged):

    a = clip(delta_r, -f lim, f lim),   T_diff = clip(K (delta_r - a), -T_max, T_max),
    delta_r,phys = clip(delta_r - T_diff / K, -lim, lim)

(f = RUDD_DT_TRAVEL: the share of the travel flown before the differential takes over; the rest of the
travel comes after it, so the rudder keeps a reserve off its stop while the engines have room)

with K = RUDD_DT_K (N per rad here; N/deg in the parameter) the thrust difference of equal yaw moment,
N_delta_r / N_T_diff (``sitl.design.allocation.rudder_thrust_equivalence`` from the linear model), and each
engine's thrust T_k += s_k T_diff (s_k = -1 left half, +1 right half, 0 the middle aircraft of an odd
formation: :func:`autopilot.interface.channels.thrust_side`). The law sees a rudder limit of lim + T_max / K
(its anti-windup then knows the extended authority). The common thrust keeps priority (the altitude and
airspeed laws need it): the differential takes only the room the engines have left both ways around the
common command this loop, T_max = min(RUDD_DT_MAX, T_max,eng - T_k, T_k - T_min,eng).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.channels import THRUST, CHANNELS_PER_AIRCRAFT, thrust_side


def split_rudder(rudder_cmd_rad: float, rudder_lim_rad: float, k_n_per_rad: float, t_diff_max_n: float,
                 travel: float = 1.0) -> tuple[float, float]:
    """(rudder deflection within +-``rudder_lim_rad`` (rad), differential thrust (N)): the rudder up to
    ``travel`` x its limit, then the differential thrust up to ``t_diff_max_n``, then the rest of the rudder's
    travel (a three-stage daisy chain; ``travel`` = 1: the thrust only beyond the whole travel)."""
    first = max(0.0, min(1.0, travel)) * rudder_lim_rad
    a = max(-first, min(first, rudder_cmd_rad))
    if k_n_per_rad <= 0.0 or t_diff_max_n <= 0.0:
        return max(-rudder_lim_rad, min(rudder_lim_rad, rudder_cmd_rad)), 0.0
    t = max(-t_diff_max_n, min(t_diff_max_n, k_n_per_rad * (rudder_cmd_rad - a)))
    rest = rudder_cmd_rad - a - t / k_n_per_rad
    return max(-rudder_lim_rad, min(rudder_lim_rad, a + rest)), t


class YawAllocator:
    """The rudder/differential-thrust split of one airframe with its parameters (RUDD_DT_K, RUDD_DT_MAX,
    RUDD_DT_TRAVEL: read every loop, so a PARAM_SET takes effect at the next loop)."""

    def __init__(self, af: Airframe, params, names: list[str], trim: np.ndarray, base_lo, base_hi):
        self.p = params
        self.names = list(names)
        self.rudder_lim_rad = float(af.actuators.limit_rad)
        self.side = thrust_side(af.n)
        self.i_rudder = self.names.index("rudder") if "rudder" in self.names else None
        self.i_thrust = self.names.index("thrust") if "thrust" in self.names else None
        self.base_lo, self.base_hi = np.asarray(base_lo, float), np.asarray(base_hi, float)
        self.thrust_trim_n = np.asarray(trim, float)[THRUST::CHANNELS_PER_AIRCRAFT][self.side != 0.0]
        self.t_min_n, self.t_max_n = float(af.engine.thrust_min_n), float(af.engine.thrust_max_n)
        self.t_room_n = self.room(0.0)
        self.t_diff_n = 0.0
        self._room_now_n = self.t_room_n  # the room the last loop's common thrust left (N)

    def room(self, common_n: float) -> float:
        """Differential thrust (N) every side engine can take both ways around trim + ``common_n``."""
        if self.thrust_trim_n.size == 0:
            return 0.0
        t = self.thrust_trim_n + common_n
        return max(0.0, min(float(np.min(self.t_max_n - t)), float(np.min(t - self.t_min_n))))

    @property
    def enabled(self) -> bool:
        return (self.i_rudder is not None and "thrust_diff" not in self.names and self.p["RUDD_DT_K"] > 0.0
                and self.p["RUDD_DT_MAX"] > 0.0 and self.side.any())

    def gains(self) -> tuple[float, float]:
        """(K in N/rad, T_max in N): T_max within what every side engine can move both ways around trim."""
        return self.p["RUDD_DT_K"] * 180.0 / math.pi, min(self.p["RUDD_DT_MAX"], self.t_room_n)

    def law_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The law's bounds this loop: the rudder's extended by T_max / K, T_max within the room the last
        loop's common thrust left (so the anti-windup sees a rudder at its travel when the engines have none)."""
        lo, hi = self.base_lo.copy(), self.base_hi.copy()
        if not self.enabled:
            return lo, hi
        k, t_max = self.gains()
        ext = min(t_max, self._room_now_n) / k
        lo[self.i_rudder], hi[self.i_rudder] = lo[self.i_rudder] - ext, hi[self.i_rudder] + ext
        return lo, hi

    def split(self, law_u) -> tuple[np.ndarray, float]:
        """(law inputs with the rudder within its travel, differential thrust N) from the law's output; the
        differential within the room the law's common thrust leaves this loop."""
        u = np.array(law_u, dtype=float)
        if not self.enabled:
            self.t_diff_n = 0.0
            return u, 0.0
        k, t_max = self.gains()
        if self.i_thrust is not None:
            self._room_now_n = self.room(float(u[self.i_thrust]))
            t_max = min(t_max, self._room_now_n)
        u[self.i_rudder], self.t_diff_n = split_rudder(float(u[self.i_rudder]), self.rudder_lim_rad, k, t_max,
                                                       self.p["RUDD_DT_TRAVEL"])
        return u, self.t_diff_n

    def reset(self) -> None:
        self.t_diff_n = 0.0
        self._room_now_n = self.t_room_n
