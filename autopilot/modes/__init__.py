"""Flight modes, mission execution and failsafes, free of I/O: estimate in, :class:`Demand` out.

One class per mode (ArduPlane's ``mode.h``: enter, exit, update -> Demand), on the interface of
:mod:`.base`: the stick modes INITIALISING, MANUAL, FBWA (:mod:`.sticks`); CRUISE, LOITER, RTL, GUIDED
and the loiter circle (:mod:`.loiter`); AUTO, the mission (:mod:`.auto`). :class:`ModeManager`
(:mod:`.manager`) switches between them, runs the failsafes and routes the ground station's commands to the
mode they concern; it owns what the modes share, the guidance targets and their references
(:class:`.targets.GuidanceTargets`, ``mm.targets``), and the modes use only its public interface.
Mode numbers are ArduPlane's ``custom_mode`` numbers, so that pymavlink's ``mode_mapping()`` (fixed wing,
non-PX4), MAVProxy's ``mode NAME`` and MAVSDK name them. Geometry and guidance laws are in
:mod:`autopilot.navigation`.
"""

from .base import (ACCEPTED, AUTO, CRITICAL, CRUISE, DENIED, FAILED, FBWA, GUIDED, INFO, INITIALISING, LOITER,
                   MANUAL, MODE_NAMES, MODE_NUMBERS, NAV_MODES, NOTICE, RTL, TEMP_REJECTED, WARNING, Mode)
from .manager import ModeManager
from .sticks import SURFACE_SCALE_RAD, THRUST_SCALE_N
from .targets import GuidanceTargets

__all__ = ["ACCEPTED", "AUTO", "CRITICAL", "CRUISE", "DENIED", "FAILED", "FBWA", "GUIDED", "INFO", "INITIALISING",
           "LOITER", "MANUAL", "MODE_NAMES", "MODE_NUMBERS", "NAV_MODES", "NOTICE", "RTL", "TEMP_REJECTED",
           "WARNING", "GuidanceTargets", "Mode", "ModeManager", "SURFACE_SCALE_RAD", "THRUST_SCALE_N"]
