"""What every flight mode shares: the mode numbers, the command results, the :class:`Mode` interface.

A mode (ArduPlane's ``mode.h``) is entered, updated once per loop and exited; its ``update`` returns the
:class:`autopilot.messages.Demand` the control laws hold, and it answers the ground station's requests
that concern it (altitude, heading, airspeed changes; GUIDED its target point, AUTO the mission commands)
with ``(MAV_RESULT, reason)``. Modes act on their :class:`ModeManager` (``mm``) through its public
interface only: the targets every mode shares and their references (``mm.targets``,
:class:`.targets.GuidanceTargets`), ``mm.estimate``, ``mm.ready``, ``mm.time_s``, home, the sticks, and the
calls ``mm.refuse``, ``mm.enter``, ``mm.guidance``, ``mm.restart_slew``, ``mm.item_reached``. Angles rad,
lengths m, altitudes m above MSL, times s.
"""

from __future__ import annotations

import math

from autopilot.interface.mavlink import dialect as d

MANUAL, FBWA, CRUISE, AUTO, RTL, LOITER, GUIDED, INITIALISING = 0, 5, 7, 10, 11, 12, 15, 16
MODE_NAMES = {MANUAL: "MANUAL", FBWA: "FBWA", CRUISE: "CRUISE", AUTO: "AUTO", RTL: "RTL", LOITER: "LOITER",
              GUIDED: "GUIDED", INITIALISING: "INITIALISING"}
"""Supported modes by ArduPlane custom_mode number (pymavlink mode_mapping_apm)."""
MODE_NUMBERS = {v: k for k, v in MODE_NAMES.items()}
NAV_MODES = (AUTO, RTL, LOITER, GUIDED)
"""Modes that need a position estimate."""

ACCEPTED, TEMP_REJECTED, DENIED, FAILED = (d.MAV_RESULT_ACCEPTED, d.MAV_RESULT_TEMPORARILY_REJECTED,
                                           d.MAV_RESULT_DENIED, d.MAV_RESULT_FAILED)
INFO, NOTICE, WARNING, CRITICAL = (d.MAV_SEVERITY_INFO, d.MAV_SEVERITY_NOTICE, d.MAV_SEVERITY_WARNING,
                                   d.MAV_SEVERITY_CRITICAL)


def finite(*xs) -> bool:
    """All of ``xs`` are finite numbers."""
    try:
        return all(math.isfinite(float(x)) for x in xs)
    except (TypeError, ValueError):
        return False


class Mode:
    """One flight mode of a :class:`autopilot.modes.ModeManager` ``mm``.

    Class attributes: ``number`` (ArduPlane custom_mode), ``guidance`` (it flies the guidance demand: a
    slewed heading command, an altitude and an airspeed; False for the stick modes), ``needs_position``.
    The ``change_*`` requests come with arguments the manager has checked (finite, within the limits);
    by default a mode refuses an altitude or heading change and takes an airspeed change.
    """

    number = -1
    guidance = True
    needs_position = False

    def __init__(self, mm):
        self.mm = mm

    @property
    def name(self) -> str:
        return MODE_NAMES[self.number]

    def why_not(self) -> str | None:
        """Why the mode cannot be entered now (None: it can): a ready estimate, and for the navigation
        modes a position and home."""
        mm = self.mm
        if not mm.ready or mm.estimate is None:
            return f"{self.name}: estimate not ready"
        if self.needs_position:
            if not mm.estimate.position_valid:
                return f"{self.name}: no position estimate"
            if mm.home is None:
                return f"{self.name}: no home"
        return None

    def enter(self, est) -> None:
        """Set up the mode's targets from the estimate ``est`` (called only with one)."""

    def exit(self) -> None:
        """Leave the mode (its own targets are dropped)."""

    def update(self, est, dt: float):
        """The demand of this loop (``dt``: s since the last loop)."""
        raise NotImplementedError

    def change_altitude(self, alt_m: float) -> tuple[int, str]:
        """DO_CHANGE_ALTITUDE / GUIDED_CHANGE_ALTITUDE: hold ``alt_m`` (m MSL)."""
        return self.mm.refuse(DENIED, f"change altitude: not in {self.name} (CRUISE, LOITER, GUIDED, RTL)")

    def change_heading(self, heading_rad: float, course: bool) -> tuple[int, str]:
        """GUIDED_CHANGE_HEADING: hold ``heading_rad`` (``course``: as ground course)."""
        return self.mm.refuse(DENIED, f"change heading: not in {self.name} (CRUISE or GUIDED)")

    def change_speed(self, airspeed_m_s: float) -> tuple[int, str]:
        """DO_CHANGE_SPEED: fly ``airspeed_m_s`` (m/s), kept across modes."""
        self.mm.targets.airspeed_m_s = float(airspeed_m_s)
        return ACCEPTED, ""
