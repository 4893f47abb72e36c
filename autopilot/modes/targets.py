"""The guidance targets the flight modes share, and the references that lead the laws to them.

ArduPlane keeps the like in ``Plane`` (``target_altitude``, ``guided_state.target_heading``); here they are
one :class:`GuidanceTargets`, owned by the :class:`autopilot.modes.ModeManager` and handed to its modes as
``mm.targets``. The modes set the targets; the manager advances the references once per loop
(:meth:`ModeManager.guidance`): the altitude reference ramps to the altitude target at ALT_RATE_MAX, the
heading reference slews to the heading the mode asks for at the flyable turn rate
(:func:`autopilot.navigation.slew_heading`, a trapezoid in the turn rate).

Angles rad (headings from north), altitudes m above MSL, rates per s.
"""

from __future__ import annotations

import math

from .. import navigation as nav
from ..guidance import wrap_pi


class GuidanceTargets:
    """The targets and references of the guidance modes (module docstring). Not thread-safe.

    Targets, set by the modes (kept across mode changes unless a mode's ``enter`` sets them):
    ``altitude_m`` the altitude target (m MSL; NaN: none yet); ``heading_rad`` the heading target (rad
    from north; NaN: none yet), a ground course when ``course`` (the heading then crabs into the wind);
    ``airspeed_m_s`` the airspeed target (m/s; None: the cruise airspeed).

    References, advanced by the manager (read only here): ``altitude_ref_m`` (m MSL; None: the ramp starts
    from the present altitude at the next loop), ``heading_ref_rad`` (the slewed heading command, rad; None:
    none, as in the stick modes) and its rate ``heading_ref_rate_rad_s`` (rad/s).
    """

    __slots__ = ("altitude_m", "heading_rad", "course", "airspeed_m_s", "_alt_ref", "_psi_ref", "_psi_rate")

    def __init__(self) -> None:
        self.altitude_m = float("nan")
        self.heading_rad = float("nan")
        self.course = False
        self.airspeed_m_s: float | None = None
        self._alt_ref: float | None = None
        self._psi_ref: float | None = None
        self._psi_rate = 0.0

    @property
    def altitude_ref_m(self) -> float | None:
        return self._alt_ref

    @property
    def heading_ref_rad(self) -> float | None:
        return self._psi_ref

    @property
    def heading_ref_rate_rad_s(self) -> float:
        return self._psi_rate

    def restart_references(self, heading_rad: float | None) -> None:
        """Entering guidance (from a stick mode, or without a heading reference): the heading reference at
        rest on ``heading_rad`` (rad; None: none), the altitude ramp from the present altitude."""
        self._psi_ref, self._psi_rate = heading_rad, 0.0
        self._alt_ref = None

    def drop_heading_ref(self) -> None:
        """No heading reference (the stick modes fly none; the next slew starts from the present heading)."""
        self._psi_ref = None

    def slew_heading(self, heading_des_rad: float, heading_rad: float, rate_max_rad_s: float,
                     accel_rad_s2: float, dt_s: float) -> float:
        """One step of the heading reference toward ``heading_des_rad`` (rad), starting from the present
        heading ``heading_rad`` without one: the reference (rad, :func:`autopilot.navigation.slew_heading`)."""
        if self._psi_ref is None:
            self._psi_ref, self._psi_rate = heading_rad, 0.0
        self._psi_ref, self._psi_rate = nav.slew_heading(self._psi_ref, self._psi_rate, heading_des_rad,
                                                         rate_max_rad_s, accel_rad_s2, dt_s)
        return self._psi_ref

    def restart_heading_ref(self, heading_des_rad: float, heading_rad: float, yaw_rate_rad_s: float,
                            rate_max_rad_s: float) -> None:
        """A new heading target ``heading_des_rad`` that the reference would have to turn back to (it lies
        behind the reference as seen from the present heading ``heading_rad``: a reversal, or a target
        between the heading and a reference that leads the turn) restarts the reference from the present
        heading, at the present yaw rate ``yaw_rate_rad_s`` (within +-``rate_max_rad_s``) when that turns
        toward the target, else at rest; a target beyond the reference, on the side it leads, keeps it (a
        turn that goes on has no glitch). Without a reference: nothing."""
        if self._psi_ref is None:
            return
        lead = wrap_pi(self._psi_ref - heading_rad)
        if lead * wrap_pi(heading_des_rad - self._psi_ref) < 0.0:
            to_go = wrap_pi(heading_des_rad - heading_rad)
            r, r_max = yaw_rate_rad_s, rate_max_rad_s
            self._psi_ref = heading_rad
            self._psi_rate = max(-r_max, min(r_max, r)) if r * to_go > 0.0 else 0.0

    def ramp_altitude(self, altitude_m: float, rate: float, dt_s: float) -> float:
        """One step of the altitude reference (m MSL) toward the target at ``rate`` (m/s; ALT_RATE_MAX), from
        the present altitude ``altitude_m`` when entering guidance; rate 0 or no target: the target itself."""
        if rate <= 0.0 or not math.isfinite(self.altitude_m):
            self._alt_ref = self.altitude_m
            return self.altitude_m
        ref = altitude_m if self._alt_ref is None or not math.isfinite(self._alt_ref) else self._alt_ref
        self._alt_ref = ref + max(-rate * dt_s, min(rate * dt_s, self.altitude_m - ref))
        return self._alt_ref
