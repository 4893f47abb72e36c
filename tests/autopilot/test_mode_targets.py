"""The guidance targets the modes share (:class:`autopilot.modes.targets.GuidanceTargets`): the altitude
ramp and the heading reference, on their own (the flights through the manager are in test_modes.py)."""

import math

import pytest

from autopilot import navigation as nav
from autopilot.modes.targets import GuidanceTargets


def test_the_altitude_reference_ramps_from_the_present_altitude_at_the_rate():
    t = GuidanceTargets()
    assert math.isnan(t.ramp_altitude(100.0, 0.25, 1.0))  # no target yet: none
    t.altitude_m = 110.0
    refs = [t.ramp_altitude(100.0 + 0.01 * k, 0.25, 1.0) for k in range(50)]
    assert refs[0] == pytest.approx(100.25) and refs[1] == pytest.approx(100.5)  # from the first altitude on
    assert refs[-1] == 110.0 and t.altitude_ref_m == 110.0  # and stops on the target
    t.altitude_m = 90.0
    assert t.ramp_altitude(110.0, 0.0, 1.0) == 90.0  # rate 0: the target itself
    t.restart_references(None)
    assert t.altitude_ref_m is None and t.ramp_altitude(95.0, 0.5, 2.0) == pytest.approx(94.0)


def test_the_heading_reference_slews_from_the_present_heading_and_restarts_behind_it():
    t = GuidanceTargets()
    assert t.heading_ref_rad is None
    psi = t.slew_heading(1.0, 0.2, 0.01, 0.0, 1.0)  # no acceleration limit: the rate at once
    assert psi == pytest.approx(0.21) and t.heading_ref_rate_rad_s == pytest.approx(0.01)
    assert psi == nav.slew_heading(0.2, 0.0, 1.0, 0.01, 0.0, 1.0)[0]
    t.restart_heading_ref(1.2, 0.2, 0.0, 0.01)  # beyond the reference on the side it leads: kept
    assert t.heading_ref_rad == psi
    t.restart_heading_ref(0.205, 0.2, 0.004, 0.003)  # between the heading and the reference: restarted
    assert t.heading_ref_rad == 0.2 and t.heading_ref_rate_rad_s == 0.003  # at the yaw rate, within the limit
    t.slew_heading(1.0, 0.2, 0.01, 0.0, 1.0)  # leading the heading again
    t.restart_heading_ref(-1.0, 0.2, 0.004, 0.01)  # a reversal, the yaw rate turning away from it: from rest
    assert t.heading_ref_rad == 0.2 and t.heading_ref_rate_rad_s == 0.0
    t.drop_heading_ref()
    assert t.heading_ref_rad is None
    t.restart_heading_ref(-1.0, 0.2, 0.004, 0.01)  # without a reference: nothing
    assert t.heading_ref_rad is None
