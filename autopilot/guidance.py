"""Outer loops of the paper's cascade (Sect. 3.3): washout, bank loop, altitude and heading laws.

Per loop of period dt (discretised exactly for the first-order parts):

- yaw rate fed to the inner loop: the paper's washout (``yaw_feedback='washout'``)
  r_fed = T_D s / (T_D s + 1) r (x' = (r - x)/T_D, r_fed = r - x; exact: x += (1 - exp(-dt/T_D)) (r - x));
  or (``yaw_feedback='coordinated'``, the default) the yaw rate relative to that of a coordinated turn at the
  commanded bank, r_fed = r - g sin(Phi_cmd) / V (the commanded bank, not the estimated one). Why the
  default is not the paper's washout: docs/flight-code-notes.md;
- bank: with a law designed with the main aircraft's bank as an output (``bank_held``: the controller's
  inputs include ``e_phi``), the inner loop holds Phi_main at Phi_cmd with every surface, and the
  left/right pitch difference turns the formation: xi_bank = K_P e_r + x_i, dx_i/dt = K_I e_r, e_r =
  r_cmd - r, r_cmd = g tan(Phi_cmd) / V (the yaw rate of a coordinated turn at the commanded bank),
  plus the feed-forward K_F r_cmd (``yaw_ff``: the xi_bank that gives r_cmd in the steady turn),
  |xi_bank| <= XI_BANK_LIM with conditional integration, and only while |e_r| <= YAW_I_BAND (integral
  separation: a turn entry or reversal does not wind it up). K_P, K_I come from the controller's design
  summary (``yaw_kp``, ``yaw_ki``; negative on hale10: a higher left wing, xi > 0, yaws the formation
  left by its differential drag). The yaw rate fed to the inner loop is then r - r_cmd. Under guidance
  the law's bank reference is Phi_cmd - Phi_ff + LP(Phi_ff), the heading law's turn feed-forward Phi_ff
  through a first-order lag of BANK_REF_TAU (a 2-DOF prefilter: the heading feedback is never lagged, so
  the heading hold in turbulence is unchanged; a stick command is passed at once): fed r - r_cmd, the law
  banks the formation by itself while the yaw rate builds up (hale10: 1.27 rad of bank per rad/s of that
  error at 15 s, 0.8 deg in a turn entry), so an unshaped reference adds to it and the bank, then the yaw
  rate, overshoots (docs/design-notes.md). Only the entry is lagged so: while |Phi_ff| falls (the turn's
  stop, a reversal's first half) the lagged share decays toward Phi_ff with BANK_REF_TAU_OUT (0: at once;
  through 0 first when the sign changes), since a share held up after the heading reference has stopped
  keeps the formation banked while the turn loop stops the yaw (a skid, the bank overshooting).
  Otherwise (a law without ``e_phi``, e.g. the paper-literal design readings) the paper's bank loop:
  xi_bank = K_P (Phi_cmd - Phi_main) + x_i, dx_i/dt = K_I (Phi_cmd - Phi_main), the same limit; K_P, K_I
  from the summary (``bank_kp``, ``bank_ki``) or K_P = 0, K_I = BANK_K (Eq. 35).
  theta_left,cmd = theta_cmd + xi_bank, theta_right,cmd = theta_cmd - xi_bank;
- turn feed-forward: the airspeed reference rises by TURN_V_FF x (half span) x g sin(Phi_cmd) / V, the
  speed the inner wing tip loses in a coordinated turn at the commanded bank; it comes back down no faster
  than AIRSPD_DEC (m/s^2), so the slow airspeed loop does not undershoot the cruise speed at the end of a
  turn (rises are not limited: a faster reference is the safe side);
- altitude law, energy-shared as TECS (Lambregts) in this cascade, where pitch and airspeed are inner-loop
  references and thrust is the inner loop's: the specific energies in metres, dH = H_cmd - H and dK = (V_ref^2 -
  V^2) / 2g ~ (V/g) dV; pitch corrects their balance, theta_cmd = theta_trim + k_TH e_B / 2, e_B = (2 - w)
  dH - w dK (w = TECS_SPDWEIGHT: 0 the height alone, 1 both alike, 2 the speed alone), |theta_cmd -
  theta_trim| <= PITCH_LIM, k_TH = PITCH_LIM / ALT_ERR_FULL; and the inner loop's airspeed reference rises
  by TECS_THR_HGT (g/V) (dH - TECS_THR_HDOT dH/dt) (within TECS_THR_VLIM; the climb-rate term damps the
  energy loop, whose thrust integrates the airspeed error), so that the thrust answers the total-energy error dH + dK
  rather than the speed error alone; not under an attitude demand (FBWA, S1), which holds no altitude.
  Why: hale10's 30 N of spare thrust per engine sustain a climb of only ~0.25 m/s, so a height error held by pitch alone is paid in airspeed, which the slow
  thrust loop restores late: in turbulence the two swing against each other with a period of ~250 s
  (docs/design-notes.md);
- heading law: Phi_cmd = HDG_FF atan(r_ref V / g) + k wrap(Psi_cmd - Psi), the first term the turn
  feed-forward (r_ref: the rate of the slewed heading reference), k = HDG_K, capped by the controller's
  designed heading gain
  (``heading_k`` of the design summary, chosen with the PI bank gains on the linear heading loop) when
  it has one, |Phi_cmd| <= min(BANK_LIM, Phi_r) where Phi_r is the
  bank of a coordinated turn at the yaw-rate limit, tan Phi_r = r_max V / g, and r_max = min(YAW_RATE_MAX,
  AIRSPD_MARGIN / half span): the local airspeed never drops more than the margin.

All angles in rad, rates rad/s, lengths m; parameters from :class:`autopilot.params.ParamStore`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .interface.frames import G0_M_S2 as G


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
    """References for the inner loop (rad, m/s) and the yaw rate it feeds back (rad/s; the name is kept
    from the washout: it is r - g sin(Phi)/V by default, see the module docstring)."""

    theta_left: float
    theta_right: float
    airspeed: float
    yaw_rate_washed: float
    theta_cmd: float
    bank_cmd: float
    xi_bank: float
    bank_ref: float = 0.0
    """The inner law's bank reference (rad): bank_cmd with its turn feed-forward lagged by BANK_REF_TAU
    (module docstring)."""


class OuterLoops:
    """Washout, bank or turn loop, altitude and heading laws with their limits (states: washout, xi_bank's
    integrator, the previous heading reference)."""

    def __init__(self, params, theta_trim_rad: float, half_span_m: float, yaw_feedback: str = "coordinated",
                 bank_kp: float = 0.0, bank_ki: float | None = None, heading_k: float | None = None,
                 bank_held: bool = False, yaw_kp: float = 0.0, yaw_ki: float = 0.0, yaw_ff: float = 0.0):
        if yaw_feedback not in ("coordinated", "washout"):
            raise ValueError(f"yaw_feedback must be 'coordinated' or 'washout', got {yaw_feedback!r}")
        self.yaw_feedback = yaw_feedback
        self.bank_kp = float(bank_kp)
        self.bank_ki = None if bank_ki is None else float(bank_ki)
        self.heading_k = None if heading_k is None else float(heading_k)
        self.bank_held = bool(bank_held)
        self.yaw_kp, self.yaw_ki, self.yaw_ff = float(yaw_kp), float(yaw_ki), float(yaw_ff)
        self.p = params
        self.theta_trim = float(theta_trim_rad)
        self.half_span_m = float(half_span_m)
        self.x_wash = 0.0
        self.ff_lag: float | None = None
        self.bank_ff, self.bank_lim = 0.0, math.inf
        self.xi_bank = 0.0
        self._psi_ref_prev: float | None = None
        self._v_ref: float | None = None

    @classmethod
    def from_summary(cls, params, theta_trim_rad: float, half_span_m: float, summary: dict, law_inputs
                     ) -> "OuterLoops":
        """The outer loops designed with a law: gains from its design summary, ``bank_held`` when the law
        takes the bank error ``e_phi`` (or ``phi``)."""
        ki = summary.get("bank_ki")
        hk = summary.get("heading_k")
        held = any(str(x) in ("e_phi", "phi") for x in law_inputs)
        return cls(params, theta_trim_rad, half_span_m, bank_kp=float(summary.get("bank_kp", 0.0)),
                   bank_ki=None if ki is None else float(ki), heading_k=None if hk is None else float(hk),
                   bank_held=held, yaw_kp=float(summary.get("yaw_kp", 0.0)), yaw_ki=float(summary.get("yaw_ki", 0.0)),
                   yaw_ff=float(summary.get("yaw_ff", 0.0)))

    def reset(self, yaw_rate_rad_s: float = 0.0) -> None:
        """Start without a transient: washout state at the present yaw rate, no differential pitch."""
        self.x_wash = float(yaw_rate_rad_s)
        self.ff_lag = None
        self.xi_bank = 0.0
        self._psi_ref_prev = None
        self._v_ref = None

    def pitch_command(self, h_cmd_m: float, h_m: float, airspeed_cmd_m_s: float | None = None,
                      airspeed_m_s: float | None = None) -> float:
        """Altitude law (rad): theta_trim + k_TH e_B / 2 within PITCH_LIM, e_B = (2 - w) dH - w (V_ref^2 -
        V^2) / 2g the energy-balance error in metres (w = TECS_SPDWEIGHT; dH = H_cmd - H, m; V the airspeed,
        V_ref the last loop's airspeed reference, turn feed-forward included, or ``airspeed_cmd_m_s``, m/s).
        w = 0: the height alone (the airspeed unused)."""
        lim = self.p.si("PITCH_LIM")
        k_th = lim / self.p["ALT_ERR_FULL"]
        w = self.p["TECS_SPDWEIGHT"]
        e_b = 2.0 * (h_cmd_m - h_m)
        if w > 0.0 and airspeed_m_s is not None:
            v_ref = self._v_ref if self._v_ref is not None else airspeed_cmd_m_s
            if v_ref is not None:  # specific kinetic energy error (V_ref^2 - V^2) / 2g, m
                e_b = (2.0 - w) * (h_cmd_m - h_m) - w * (v_ref * v_ref - airspeed_m_s * airspeed_m_s) / (2.0 * G)
        return self.theta_trim + max(-lim, min(lim, 0.5 * k_th * e_b))

    def bank_command(self, psi_cmd_rad: float, psi_rad: float, airspeed_m_s: float, dt_s: float | None = None
                     ) -> float:
        """Heading law with the turn feed-forward: Phi_cmd = Phi_ff + k wrap(Psi_cmd - Psi), Phi_ff =
        HDG_FF atan(r_ref V / g), r_ref the rate of the (slewed) heading reference over ``dt_s`` (None: no
        feed-forward), limited to the yaw-rate limit; the sum within the bank limit."""
        lim = bank_limit(self.p, airspeed_m_s, self.half_span_m)
        k = self.p["HDG_K"] if self.heading_k is None else min(self.p["HDG_K"], self.heading_k)
        ff = 0.0
        if dt_s and self._psi_ref_prev is not None:
            r_max = yaw_rate_limit(self.p, self.half_span_m)
            r_ref = max(-r_max, min(r_max, wrap_pi(psi_cmd_rad - self._psi_ref_prev) / dt_s))
            ff = self.p["HDG_FF"] * math.atan(r_ref * max(airspeed_m_s, 1.0) / G)
        self._psi_ref_prev = psi_cmd_rad if dt_s else None
        self.bank_ff, self.bank_lim = ff, lim  # for the bank reference's shaping (step)
        return max(-lim, min(lim, ff + k * wrap_pi(psi_cmd_rad - psi_rad)))

    def step(self, dt_s: float, *, yaw_rate: float, bank: float, airspeed_m_s: float, theta_cmd: float,
             bank_cmd: float, airspeed_cmd: float, altitude_error_m: float | None = None,
             climb_rate_m_s: float = 0.0, shape_bank: bool = True) -> OuterCommands:
        """One loop: washout and the xi_bank integrator advanced by ``dt_s``; the inner-loop references.
        ``altitude_error_m`` (H_cmd - H, m) and ``climb_rate_m_s`` (dH/dt, m/s up) move the airspeed
        reference the inner loop sees by TECS_THR_HGT (g/V) (dH - TECS_THR_HDOT dH/dt) (module docstring);
        ``altitude_error_m`` None: no altitude is held (an attitude demand), and neither term acts (a climb
        flown by pitch must not lower the airspeed reference through its climb rate)."""
        v = max(airspeed_m_s, 1.0)
        a = 1.0 - math.exp(-dt_s / self.p["WASHOUT_TD"])
        self.x_wash += a * (yaw_rate - self.x_wash)
        if self.bank_held:
            r_cmd = G * math.tan(bank_cmd) / v  # coordinated turn at the commanded bank
            r_w = yaw_rate - r_cmd
            kp, ki, err = self.yaw_kp, self.yaw_ki, r_cmd - yaw_rate
            ff = self.yaw_ff * r_cmd
        else:
            r_w = yaw_rate - self.x_wash if self.yaw_feedback == "washout" else yaw_rate - G * math.sin(bank_cmd) / v
            kp = self.bank_kp
            ki = self.p["BANK_K"] if self.bank_ki is None else self.bank_ki
            err = bank_cmd - bank
            ff = 0.0
        lim = self.p.si("XI_BANK_LIM")
        p_part = ff + kp * err
        band = self.p.si("YAW_I_BAND")
        if self.bank_held and band > 0.0 and abs(err) > band:
            ki = 0.0  # integral separation: the turn loop's integrator only trims the steady turn
        x_new = max(-lim, min(lim, self.xi_bank + dt_s * ki * err))  # self.xi_bank: the integrator state
        if abs(p_part + x_new) > lim and abs(x_new) > abs(self.xi_bank):
            x_new = self.xi_bank  # conditional integration: no wind-up while the sum is limited
        self.xi_bank = x_new
        xi = max(-lim, min(lim, p_part + self.xi_bank))
        # turn feed-forward: the inner wing tip flies at V - r b/2, so the reference rises by r b/2 at the
        # coordinated yaw rate of the commanded bank, r = g sin(Phi_cmd) / V
        r_coord = G * math.sin(bank_cmd) / v
        v_ref = airspeed_cmd + self.p["TURN_V_FF"] * self.half_span_m * abs(r_coord)
        if self._v_ref is not None and self.p["AIRSPD_DEC"] > 0.0:
            v_ref = max(v_ref, self._v_ref - self.p["AIRSPD_DEC"] * dt_s)  # decreases rate-limited only
        self._v_ref = v_ref
        k_e = self.p["TECS_THR_HGT"]
        if k_e > 0.0 and altitude_error_m is not None:  # total-energy error as a speed (thrust answers height)
            v_lim = self.p["TECS_THR_VLIM"]
            dh = altitude_error_m - self.p["TECS_THR_HDOT"] * climb_rate_m_s
            v_ref = v_ref + max(-v_lim, min(v_lim, k_e * G * dh / v))
        # the law's bank reference (2-DOF: only the command's turn feed-forward is shaped, the heading
        # feedback never): Phi_ref = Phi_cmd - Phi_ff + LP(Phi_ff), LP a first-order lag of BANK_REF_TAU
        # (exact) while |Phi_ff| grows and of BANK_REF_TAU_OUT while it falls, within the bank limit;
        # Phi_cmd itself for a stick command or BANK_REF_TAU = 0
        tau = self.p["BANK_REF_TAU"]
        if not shape_bank or tau <= 0.0:
            self.ff_lag = None
            bank_ref = bank_cmd
        else:
            ff, lag = self.bank_ff, self.ff_lag
            if lag is None:
                lag = ff
            elif lag * ff < 0.0 or abs(ff) < abs(lag):  # the magnitude falls: decays with BANK_REF_TAU_OUT
                inner = ff if lag * ff > 0.0 else 0.0  # through 0 first when the sign changes
                tau_out = self.p["BANK_REF_TAU_OUT"]
                lag = inner + (lag - inner) * (math.exp(-dt_s / tau_out) if tau_out > 0.0 else 0.0)
            else:
                lag += (1.0 - math.exp(-dt_s / tau)) * (ff - lag)
            self.ff_lag = lag
            bank_ref = max(-self.bank_lim, min(self.bank_lim, bank_cmd - self.bank_ff + self.ff_lag))
        return OuterCommands(theta_cmd + xi, theta_cmd - xi, v_ref, r_w, theta_cmd, bank_cmd, xi, bank_ref)
