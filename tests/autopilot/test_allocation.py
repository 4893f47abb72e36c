"""The yaw allocation (autopilot.allocation): the rudder command beyond the travel as differential thrust."""

import math

import numpy as np
import pytest

from autopilot.allocation import YawAllocator, split_rudder
from autopilot.interface.airframe import load_airframe
from autopilot.params import ParamStore


def test_within_the_travel_the_rudder_is_flown_alone_and_beyond_it_the_excess_becomes_thrust():
    lim = math.radians(20.0)
    assert split_rudder(0.1, lim, 50.0, 30.0) == (0.1, 0.0)
    r, t = split_rudder(math.radians(30.0), lim, 50.0, 30.0)
    assert r == lim and t == pytest.approx(50.0 * math.radians(10.0))
    r, t = split_rudder(-math.radians(80.0), lim, 50.0, 30.0)
    assert r == -lim and t == -30.0  # the thrust difference at its limit
    assert split_rudder(math.radians(30.0), lim, 0.0, 30.0) == (lim, 0.0)  # off: the rudder clipped, nothing else


def test_with_a_travel_share_the_differential_comes_between_the_first_part_of_the_travel_and_the_rest():
    """RUDD_DT_TRAVEL f: rudder to f lim, then the differential to its limit, then the rest of the rudder."""
    lim, k, t_max, f = math.radians(20.0), 50.0, 3.0, 0.75
    assert split_rudder(0.5 * f * lim, lim, k, t_max, f) == (0.5 * f * lim, 0.0)
    r, t = split_rudder(f * lim + 1.0 / k, lim, k, t_max, f)  # 1 N of differential, rudder held at f lim
    assert r == pytest.approx(f * lim) and t == pytest.approx(1.0)
    r, t = split_rudder(-(f * lim + t_max / k + 0.01), lim, k, t_max, f)  # differential at its limit
    assert t == -t_max and r == pytest.approx(-(f * lim + 0.01))
    r, t = split_rudder(lim + t_max / k + 1.0, lim, k, t_max, f)
    assert (r, t) == (lim, t_max)  # the whole authority used
    for cmd in np.linspace(-(lim + t_max / k), lim + t_max / k, 41):  # the yaw moment is kept inside it
        r, t = split_rudder(float(cmd), lim, k, t_max, f)
        assert r + t / k == pytest.approx(float(cmd))
    assert split_rudder(lim, lim, 0.0, t_max, f) == (lim, 0.0)  # off: the whole travel, nothing else


def _allocator(k_n_per_deg, t_max_n):
    af = load_airframe("demo3")
    p = ParamStore()
    p.set("RUDD_DT_K", k_n_per_deg)
    p.set("RUDD_DT_MAX", t_max_n)
    trim = np.zeros(5 * af.n)
    trim[4::5] = 1.0  # engines 0..2 N: 1 N of room both ways
    lo, hi = [-0.2, -1.0], [0.2, 1.5]
    return af, YawAllocator(af, p, ["rudder", "thrust"], trim, lo, hi), lo, hi


def test_the_law_sees_the_extended_rudder_and_the_differential_takes_the_room_the_common_thrust_leaves():
    af, al, lo, hi = _allocator(0.1, 1.0)  # 0.1 N/deg, at most 1 N
    assert af.engine.thrust_max_n - 1.0 >= 1.0 and 1.0 - af.engine.thrust_min_n >= 1.0
    k = 0.1 * 180.0 / math.pi
    lo1, hi1 = al.law_limits()
    assert hi1[0] == pytest.approx(hi[0] + 1.0 / k) and lo1[0] == pytest.approx(lo[0] - 1.0 / k)
    assert (lo1[1], hi1[1]) == (lo[1], hi[1])  # the common thrust keeps its limits
    lim = af.actuators.limit_rad
    u, t = al.split([lim + 0.5 / k, 0.3])
    assert u[0] == lim and t == pytest.approx(0.5) and u[1] == 0.3
    # common thrust at 1.0 + 0.8 N: 0.2 N of room left above it on every engine
    u, t = al.split([lim + 0.5 / k, 0.8])
    assert u[0] == lim and t == pytest.approx(min(af.engine.thrust_max_n - 1.8, 1.8 - af.engine.thrust_min_n))
    u, t = al.split([-(lim + 0.5 / k), -1.0])  # at the engines' minimum: nothing left
    assert u[0] == -lim and t == 0.0
    lo3, hi3 = al.law_limits()  # and the law's rudder is back at its travel until the engines have room
    assert (lo3[0], hi3[0]) == (lo[0], hi[0])


def test_the_differential_is_bounded_by_the_engines_room_around_trim_and_off_without_both_parameters():
    af, al, _, _ = _allocator(0.1, 100.0)
    assert al.gains()[1] == pytest.approx(min(af.engine.thrust_max_n - 1.0, 1.0 - af.engine.thrust_min_n))
    _, off, lo, hi = _allocator(0.0, 1.0)
    assert not off.enabled
    assert [list(x) for x in off.law_limits()] == [lo, hi]
    assert off.split([1.0, 0.0])[1] == 0.0
