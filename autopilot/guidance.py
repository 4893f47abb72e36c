"""Outer loops of the paper's cascade (Sect. 3.3): washout, bank loop, altitude and heading laws.

Per loop of period dt (discretised exactly for the first-order parts):

- washout on the formation yaw rate fed to the inner loop: r_w = T_D s / (T_D s + 1) r
  (x' = (r - x)/T_D, r_w = r - x; exact: x += (1 - exp(-dt/T_D)) (r - x));
- bank loop: d(xi_bank)/dt = K_bank (Phi_cmd - Phi_main), |xi_bank| <= XI_BANK_LIM (the integrator stops
  at the limit: anti-windup); theta_left,cmd = theta_cmd + xi_bank, theta_right,cmd = theta_cmd - xi_bank;
- altitude law: theta_cmd = theta_trim + k_TH (H_cmd - H), |theta_cmd - theta_trim| <= PITCH_LIM, with
  k_TH = PITCH_LIM / ALT_ERR_FULL (5 m of error commands the full 2 deg);
- heading law: Phi_cmd = HDG_K wrap(Psi_cmd - Psi), |Phi_cmd| <= min(BANK_LIM, Phi_r) where Phi_r is the
  bank of a coordinated turn at the yaw-rate limit, tan Phi_r = r_max V / g, and r_max = min(YAW_RATE_MAX,
  AIRSPD_MARGIN / half span): the local airspeed never drops more than the margin.

All angles in rad, rates rad/s, lengths m; parameters from :class:`autopilot.params.ParamStore`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def yaw_rate_limit(params, half_span_m: float) -> float:
    """Largest formation yaw rate (rad/s): the parameter and the local-airspeed margin over the half span."""
    return min(params.si("YAW_RATE_MAX"), params["AIRSPD_MARGIN"] / half_span_m)


def bank_limit(params, airspeed_m_s: float, half_span_m: float) -> float:
    """Largest bank command (rad): BANK_LIM and the coordinated-turn bank at the yaw-rate limit."""
    r_max = yaw_rate_limit(params, half_span_m)
    return min(params.si("BANK_LIM"), math.atan(r_max * max(airspeed_m_s, 1.0) / G))


@dataclass
class OuterCommands:
    """References for the inner loop (rad, m/s) and the washed-out yaw rate it feeds back (rad/s)."""

    theta_left: float
    theta_right: float
    airspeed: float
    yaw_rate_washed: float
    theta_cmd: float
    bank_cmd: float
    xi_bank: float


class OuterLoops:
    """Washout, bank loop, altitude and heading laws with their limits (states: washout, xi_bank)."""

    def __init__(self, params, theta_trim_rad: float, half_span_m: float):
        self.p = params
        self.theta_trim = float(theta_trim_rad)
        self.half_span_m = float(half_span_m)
        self.x_wash = 0.0
        self.xi_bank = 0.0

    def reset(self, yaw_rate_rad_s: float = 0.0) -> None:
        """Start without a transient: washout state at the present yaw rate, no differential pitch."""
        self.x_wash = float(yaw_rate_rad_s)
        self.xi_bank = 0.0

    def pitch_command(self, h_cmd_m: float, h_m: float) -> float:
        lim = self.p.si("PITCH_LIM")
        k_th = lim / self.p["ALT_ERR_FULL"]
        return self.theta_trim + max(-lim, min(lim, k_th * (h_cmd_m - h_m)))

    def bank_command(self, psi_cmd_rad: float, psi_rad: float, airspeed_m_s: float) -> float:
        lim = bank_limit(self.p, airspeed_m_s, self.half_span_m)
        return max(-lim, min(lim, self.p["HDG_K"] * wrap_pi(psi_cmd_rad - psi_rad)))

    def step(self, dt_s: float, *, yaw_rate: float, bank: float, airspeed_m_s: float, theta_cmd: float,
             bank_cmd: float, airspeed_cmd: float) -> OuterCommands:
        """One loop: washout and bank integrator advanced by ``dt_s``; returns the inner-loop references."""
        a = 1.0 - math.exp(-dt_s / self.p["WASHOUT_TD"])
        self.x_wash += a * (yaw_rate - self.x_wash)
        r_w = yaw_rate - self.x_wash
        lim = self.p.si("XI_BANK_LIM")
        self.xi_bank = max(-lim, min(lim, self.xi_bank + dt_s * self.p["BANK_K"] * (bank_cmd - bank)))
        return OuterCommands(theta_cmd + self.xi_bank, theta_cmd - self.xi_bank, airspeed_cmd, r_w, theta_cmd,
                             bank_cmd, self.xi_bank)
