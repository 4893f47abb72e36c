"""The stick modes, without guidance: INITIALISING (trim), MANUAL (sticks to the law inputs) and FBWA
(sticks to pitch, bank and airspeed). Sticks: MANUAL_CONTROL / RC override, -1..1 (:meth:`ModeManager.manual_input`)."""

from __future__ import annotations

import math

from ..guidance import bank_limit
from ..messages import Demand
from .base import DENIED, FBWA, INITIALISING, MANUAL, Mode

SURFACE_SCALE_RAD = 10.0 * math.pi / 180.0
THRUST_SCALE_N = 50.0
"""Full stick without law limits given: the normalisation of the design (10 deg, 50 N)."""


class Initialising(Mode):
    """Trim commands, laws off, until the estimate has been valid for EKF_SETTLE_S (the manager then
    engages INITIAL_MODE)."""

    number = INITIALISING
    guidance = False

    def why_not(self) -> str | None:
        return f"mode {self.number} not supported"

    def update(self, est, dt: float) -> Demand:
        return Demand("trim")


class Manual(Mode):
    """The sticks straight to the law inputs around trim: aileron on every aircraft, common elevator,
    rudder, thrust (full stick: the law's limit, or 10 deg / 50 N without limits)."""

    number = MANUAL
    guidance = False

    def why_not(self) -> str | None:
        return None if self.mm.law_names else "MANUAL: the law inputs are not known"

    def change_speed(self, airspeed_m_s: float) -> tuple[int, str]:
        return self.mm.refuse(DENIED, f"change speed: not in {self.name}")

    def update(self, est, dt: float) -> Demand:
        self.mm.targets.drop_heading_ref()
        return Demand("manual", manual=self.law_inputs())

    def law_inputs(self) -> tuple:
        """The law inputs (rad; thrust N) of the present sticks, in ``mm.law_names`` order."""
        mm = self.mm
        x, y, z, r = mm.sticks
        lo, hi = (mm.law_limits if mm.law_limits is not None else (None, None))
        out = []
        for i, name in enumerate(mm.law_names):
            if name.startswith("aileron"):
                s = -y  # xi = eta_right - eta_left > 0 rolls left: right stick -> xi < 0
            elif name.startswith("elevator"):
                s = x   # stick forward -> trailing edge down -> nose down
            elif name == "rudder":
                s = -r  # trailing edge left positive yaws left: right pedal -> negative
            elif name == "thrust":
                s = z
            else:
                s = 0.0
            if lo is None:
                full = THRUST_SCALE_N if name == "thrust" else SURFACE_SCALE_RAD
                out.append(s * full)
            else:
                out.append(s * (hi[i] if s >= 0 else -lo[i]))
        return tuple(out)


class Fbwa(Mode):
    """Attitude: pitch stick -> pitch within +-PITCH_LIM about trim, roll stick -> bank within the bank
    limit, throttle stick -> airspeed within +-AIRSPD_DEV_MAX of the speed target."""

    number = FBWA
    guidance = False

    def update(self, est, dt: float) -> Demand:
        mm = self.mm
        mm.targets.drop_heading_ref()
        x, y, z, _ = mm.sticks
        lim = mm.p.si("PITCH_LIM")
        bank = bank_limit(mm.p, mm.airspeed(est), mm.half_span_m)
        v = mm.speed_target_m_s + z * mm.p["AIRSPD_DEV_MAX"]
        mm.alt_error_m = 0.0
        return Demand("attitude", pitch_rad=mm.theta_trim - x * lim, bank_rad=y * bank, airspeed_m_s=v)
