"""`mba fly` in lockstep is deterministic with ground-station commands in the loop (issue 16 item 4): the
scripted ground station's commands land on the same frame whatever the wall-clock timing, because the SITL
is held at each command's time while it is sent (:mod:`sitl.jobs.holds`).

Two demo3 flights with the same seed, turbulence and a heading and an altitude command; in the second the
ground station is slowed down (every command it sends waits 0.3 s of wall time first, and it reads
telemetry late), as a loaded machine would. The truth logs must be equal array for array. Without the
holds the same pair differs (the commands land 30 or more frames later in the slowed flight).
"""

from __future__ import annotations

import json
import time

import pytest

from lockstep_pair import truth_equal
from sitl.executive.truthlog import read_truth
from sitl.jobs import autotest
from sitl.jobs.fly import TRUTH_FILE, fly

pytestmark = pytest.mark.slow  # two two-process flights

SCENARIO = """name = "determinism check"
duration_s = 22.0
seed = 3

[[event]]
t_s = 0.0
type = "turbulence_on"
level = 0.3

[[command]]
t_s = 14.0
type = "heading"
value_deg = 10.0
relative = true

[[command]]
t_s = 17.0
type = "altitude"
value_m = 5.0
relative = true
"""


def _fly(tmp_path, name):
    out = fly("demo3", scenario=str(tmp_path / "scenario.toml"), out=str(tmp_path / name), report=False,
              log=lambda s: None)
    assert not out.get("script_error"), out.get("script_error")
    flown = json.loads((tmp_path / name / "gcs.json").read_text())
    return flown, read_truth(tmp_path / name / TRUTH_FILE)


def test_a_slow_ground_station_flies_the_same_flight(tmp_path, monkeypatch):
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    fast, truth_fast = _fly(tmp_path, "fast")

    run_cmd, pump = autotest.GroundStation.run_cmd, autotest.GroundStation.pump

    def slow_run_cmd(self, *a, **k):
        time.sleep(0.3)  # a perturbation of the timing, not a synchronisation
        return run_cmd(self, *a, **k)

    def slow_pump(self, timeout_s=0.1):
        time.sleep(0.002)
        return pump(self, timeout_s)

    monkeypatch.setattr(autotest.GroundStation, "run_cmd", slow_run_cmd)
    monkeypatch.setattr(autotest.GroundStation, "pump", slow_pump)
    slow, truth_slow = _fly(tmp_path, "slow")

    flown = [(c["type"], c["t_planned_s"], c["t_sent_s"]) for c in fast + slow]
    assert [c["type"] for c in fast] == [c["type"] for c in slow] == ["heading", "altitude"], flown
    # each command was sent with the SITL held at the first frame at its time
    assert all(abs(c["t_sent_s"] - c["t_planned_s"]) < 0.011 for c in fast + slow), flown
    assert truth_fast["t_s"].size > 1000
    assert truth_equal(truth_fast, truth_slow) == []


MISSION = ("QGC WPL 110\n0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t40.0000000\t0.0000000\t150.0\t1\n"
           "1\t0\t3\t16\t0.0\t100.0\t0.0\t0.0\t40.0200000\t0.0100000\t0.0\t1\n")
"""demo3: home, then a waypoint 2.2 km north and 0.85 km east (a turn of about 20 deg once in AUTO)."""


def test_a_mission_uploaded_by_a_slow_ground_station_flies_the_same_flight(tmp_path, monkeypatch):
    """`mba fly --mission` in lockstep uploads the mission with the SITL held at MISSION_HOLD_S (a hold set on
    its command line) and sets INITIAL_MODE to AUTO there, so AUTO engages in the loop the estimate becomes
    ready, on every run. Without the hold the same pair was uploaded at 11.0 and 12.9 s and differed in every
    truth array (checked by hand, session 14)."""
    from sitl.jobs.fly import MISSION_HOLD_S

    (tmp_path / "m.waypoints").write_text(MISSION)

    def flight(name):
        out = fly("demo3", mission=str(tmp_path / "m.waypoints"), duration_s=18.0, out=str(tmp_path / name),
                  report=False, log=lambda s: None)
        assert not out.get("script_error"), out.get("script_error")
        return json.loads((tmp_path / name / "gcs.json").read_text()), read_truth(tmp_path / name / TRUTH_FILE)

    fast, truth_fast = flight("fast")
    upload, pump = autotest.GroundStation.upload_mission, autotest.GroundStation.pump

    def slow_upload(self, *a, **k):
        time.sleep(0.5)  # a perturbation of the timing, not a synchronisation
        return upload(self, *a, **k)

    def slow_pump(self, timeout_s=0.1):
        time.sleep(0.002)
        return pump(self, timeout_s)

    monkeypatch.setattr(autotest.GroundStation, "upload_mission", slow_upload)
    monkeypatch.setattr(autotest.GroundStation, "pump", slow_pump)
    slow, truth_slow = flight("slow")
    assert [c["t_sent_s"] for c in fast + slow] == [MISSION_HOLD_S] * 2, fast + slow
    assert fast[0]["t_ack_s"] > MISSION_HOLD_S  # AUTO seen after the hold, when the vehicle became ready
    psi = truth_fast["euler_rad"][:, 1, 2]
    assert abs(psi[-1] - psi[0]) > 0.05  # AUTO turned the formation toward the waypoint
    assert truth_equal(truth_fast, truth_slow) == []
