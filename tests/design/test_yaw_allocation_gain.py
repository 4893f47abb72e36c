"""The yaw allocation's gain from the linear model (sitl.design.allocation) against a rigid-formation yaw
balance, and hale10's committed RUDD_DT_K against it."""

import math

import numpy as np
import pytest

from autopilot.allocation import split_rudder
from autopilot.interface.airframe import formation_mass_geometry, load_airframe
from autopilot.interface.channels import thrust_side
from autopilot.params import ParamStore
from sitl.analysis.linearize import linearize
from sitl.design.allocation import rudder_thrust_equivalence


@pytest.mark.parametrize("name", ["demo3", "hale10"])
def test_differential_thrust_yaws_the_formation_as_one_body(name):
    """Thrust along body x through each CG (paper Eq. 14): N = -sum s_k y_k T_diff about the formation's
    centre; the joints are free in pitch and roll only, so the formation yaws as one body, r' = N / I_zz with
    I_zz = sum (I_zz,k + m_k y_k^2) (level trim: Ixz and the dihedral's few cm left out: within 2 %)."""
    af = load_airframe(name)
    g = formation_mass_geometry(af)
    y = (np.arange(af.n) - (af.n - 1) / 2.0) * af.wing.span_m
    izz = float(np.sum(g["inertia"][:, 2, 2] + g["mass"] * y ** 2))
    expected = -float(np.sum(thrust_side(af.n) * y)) / izz
    eq = rudder_thrust_equivalence(linearize(af), af)
    assert eq["thrust_diff_yaw_acc_rad_s2_per_n"] == pytest.approx(expected, rel=0.02)
    assert eq["n_per_deg"] == pytest.approx(eq["n_per_rad"] * math.pi / 180.0)


def test_hale10s_allocation_keeps_the_yaw_moment_of_the_rudder_command_beyond_its_travel():
    """With the committed RUDD_DT_K (params/airframes/hale10.parm), rudder at its limit plus the allocated
    differential thrust give the main aircraft's yaw acceleration the law's unclipped rudder asks for."""
    af = load_airframe("hale10")
    p = ParamStore.for_airframe("hale10")
    assert p["RUDD_DT_K"] > 0.0
    eq = rudder_thrust_equivalence(linearize(af), af)
    lim = af.actuators.limit_rad
    for cmd in (1.5 * lim, -2.0 * lim):
        r, t = split_rudder(cmd, lim, p["RUDD_DT_K"] * 180.0 / math.pi, 1e9)
        got = eq["rudder_yaw_acc_rad_s2_per_rad"] * r + eq["thrust_diff_yaw_acc_rad_s2_per_n"] * t
        assert got == pytest.approx(eq["rudder_yaw_acc_rad_s2_per_rad"] * cmd, rel=0.01)
