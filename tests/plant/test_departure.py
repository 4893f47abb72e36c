"""A departure is an event (issue 16, item 8): a joint at its stop, a non-finite state or an angle of attack
beyond the plant's range is detected, announced on the link, recorded in the truth log and ends the run
cleanly; a calm run does not depart."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.link import AutopilotLink
from sitl.analysis.trim import trim
from sitl.executive import departure
from sitl.executive.simulator import Simulator
from sitl.executive.truthlog import read_departure
from sitl.jobs.fly import departure_summary

from processes import free_ports, stop

AF = load_airframe("demo3")


@pytest.fixture(scope="module")
def sim():
    return Simulator(AF, seed=1)


def test_stops_are_in_the_airframe_with_their_source():
    for name in ("demo3", "hale10"):
        stops = load_airframe(name).joint_stops
        assert stops is not None and 0 < stops.roll_deg <= 180 and 0 < stops.pitch_deg <= 90
        assert "assumed" in stops.source
    assert load_airframe("hale10").config_hash == str(np.load(
        load_airframe("hale10").source.parents[1] / "controllers" / "hale10.npz")["config_hash"]), \
        "the stops are not hashed: the committed law stays valid"


def test_trim_does_not_depart(sim):
    assert departure.check(sim) is None


@pytest.mark.parametrize("index, value_deg, joint", [(7, 31.0, "AC1-AC2 roll"), (8, -20.5, "AC1-AC2 pitch"),
                                                     (10, 21.0, "AC3-AC2 pitch")])
def test_a_joint_at_its_stop_is_a_departure(sim, index, value_deg, joint):
    q0 = sim.q.copy()
    try:
        sim.q[index] = math.radians(value_deg)
        dep = departure.check(sim)
    finally:
        sim.q[:] = q0
    assert dep is not None and dep.reason == "joint_stop" and dep.joint == joint
    assert f"{value_deg:+.1f} deg" in dep.text and len(dep.statustext()) <= 50


def test_within_the_stops_or_without_stops_no_departure(sim):
    q0 = sim.q.copy()
    try:
        sim.q[7] = math.radians(29.0)
        assert departure.check(sim) is None
        sim.q[7] = math.radians(31.0)
        free = dataclasses.replace(AF, joint_stops=None)
        sim.airframe, af = free, sim.airframe
        try:
            assert departure.check(sim) is None
        finally:
            sim.airframe = af
    finally:
        sim.q[:] = q0


def test_non_finite_state_is_a_departure(sim):
    u0 = sim.u.copy()
    try:
        sim.u[3] = math.nan
        dep = departure.check(sim)
    finally:
        sim.u[:] = u0
    assert dep is not None and dep.reason == "non_finite"


def test_angle_of_attack_beyond_the_range_is_a_departure():
    s = Simulator(AF, seed=1)
    speed = float(np.linalg.norm(s.u[0:3]))
    s.u[0:3] = speed * np.array([math.cos(math.radians(60.0)), 0.0, math.sin(math.radians(60.0))])
    s.truth = s._evaluate_truth()
    dep = departure.check(s)
    assert dep is not None and dep.reason == "angle_of_attack" and "+60" in dep.text.replace("+59.9", "+60")


def test_summary_fields_from_the_log_or_the_relayed_statustext(tmp_path):
    log = tmp_path / "truth.npz"
    dep = departure.Departure(12.3, "joint_stop", "AC1-AC2 pitch", "departure at 12.30 s: joint AC1-AC2 pitch")
    np.savez(log, departure_json=np.array(json.dumps(dep.as_dict())))
    s = departure_summary(log, [])
    assert (s["departed"], s["departure_time_s"], s["departure_joint"]) == (True, 12.3, "AC1-AC2 pitch")
    assert s["departure_reason"] == dep.text
    s = departure_summary(tmp_path / "none.npz", ["armed", "SITL: " + dep.statustext()])
    assert (s["departed"], s["departure_time_s"], s["departure_joint"]) == (True, 12.3, "AC1-AC2 pitch")
    assert departure_summary(tmp_path / "none.npz", ["armed"])["departed"] is False


GUST = """name = "departs"
[[event]]
t_s = 0.3
type = "gust"
aircraft = [1]
amplitude_m_s = 12.0
length_m = 6.25
"""


def _run_sitl(tmp_path, duration_s, scenario: str | None):
    """The SITL in lockstep against a stand-in autopilot answering with trim: (exit code, stderr, frames)."""
    sitl_port, ap_port, ctl_port = free_ports(3)
    log = tmp_path / "truth.npz"
    cmd = [sys.executable, "-m", "sitl", "sitl", "--airframe", "demo3", "--bind", f"127.0.0.1:{sitl_port}",
           "--autopilot", f"127.0.0.1:{ap_port}", "--control-port", str(ctl_port), "--duration", str(duration_s),
           "--log", str(log), "--timeout", "5"]
    if scenario:
        (tmp_path / "s.toml").write_text(scenario)
        cmd += ["--scenario", str(tmp_path / "s.toml")]
    controls = trim(AF).controls
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    frames = []
    try:
        with AutopilotLink(("127.0.0.1", ap_port), ("127.0.0.1", sitl_port)) as ap:
            deadline = time.monotonic() + 120.0
            while time.monotonic() < deadline and proc.poll() is None:
                fr = ap.receive_frame(10.0 if frames else 60.0)
                if fr is None:
                    break
                frames.append(fr)
                ap.send_commands(fr.frame_no, fr.t_us, controls)
        _, err = proc.communicate(timeout=30)
    finally:
        stop(proc)
    return proc.returncode, err, frames, log


@pytest.mark.slow
def test_sitl_ends_a_departing_run_cleanly_and_announces_it(tmp_path):
    rc, err, frames, log = _run_sitl(tmp_path, 20.0, GUST)
    assert rc == 0, err
    assert "departure at" in err and "Traceback" not in err
    texts = [m.text for fr in frames for m in fr.messages.get("STATUSTEXT", [])]
    assert len(texts) == 1 and texts[0].startswith("DEPARTURE"), texts
    dep = read_departure(log)
    assert dep is not None and dep["t_s"] < 20.0 and dep["reason"] in ("joint_stop", "angle_of_attack")
    assert frames[-1].t_us == round(dep["t_s"] * 1e6)
    with np.load(log) as z:
        assert z["t_s"][-1] < dep["t_s"]  # the run stopped there: no spinning plant logged after it
    calm = tmp_path / "calm"
    calm.mkdir()
    calm_rc, _, calm_frames, calm_log = _run_sitl(calm, 1.0, None)
    assert calm_rc == 0 and read_departure(calm_log) is None
    assert not any(fr.messages.get("STATUSTEXT") for fr in calm_frames)
