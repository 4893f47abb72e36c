"""A flood of the ground-station port from one peer cannot starve the flight loop nor crowd out another
ground station (``sitl.jobs.flood``, the set-up of ``mba bench flood``, shorter): the second ground
station's heartbeats keep arriving (no GCS failsafe), every command it sends is answered, and the
100 Hz real-time loop keeps about its rate. The strict figures (p99 period error) are the benchmark's.
"""

import pytest

from autopilot.interface.airframe import load_airframe
from sitl.jobs.flood import _frames, flood_case

pytestmark = [pytest.mark.slow, pytest.mark.realtime]  # three processes, seconds of real time


def test_a_flooding_peer_does_not_starve_the_loop_or_the_other_ground_station():
    af = load_airframe("demo3")
    row = flood_case(af, _frames(af, 1.0), rate=50_000.0, duration_s=4.0)
    assert row["offered_per_s"] > 20_000, row  # the flood really ran (a loaded machine sends less)
    assert row["datagrams_read"] > 1_000, row  # and reached the endpoint
    answered, sent = map(int, row["cmds_answered"].split("/"))
    assert sent >= 3 and answered == sent, row
    assert not row["gcs_failsafe"], row
    # the heartbeats kept arriving: the largest gap the vehicle saw is the sender's own largest gap between
    # sends (1 s on an idle machine, more when the sender is starved) plus a margin for a starved vehicle
    # loop; a heartbeat lost to the flood adds a whole second. (CI's 3.49 s of session 10 was the bench
    # counting from the station's first heartbeat across the flooder's start-up, fixed in session 13.)
    assert 0.9 < row["hb_send_gap_max_s"] and row["hb_gap_max_s"] < row["hb_send_gap_max_s"] + 0.9, row
    assert row["rate_hz"] > 80.0, row  # 100 Hz nominal; loose for a loaded 2-core machine
