"""Bad input is refused up front: one line naming the argument or the file (and its line), exit 2, no
traceback, nothing started (issue 16, item 5)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.interface.airframe import AirframeError, airframes_dir, load_airframe
from autopilot.interface.channels import channel_names
from autopilot.interface.controller_file import ControllerFileError, controllers_dir, load_controller
from autopilot.interface.mavlink import dialect
from autopilot.params import ParamError
from autopilot.process import check_state_file
from sitl.executive.scenario import MAX_GUST_M_S, MAX_TURBULENCE_RMS_M_S, ScenarioError, parse_scenario
from sitl.jobs.cli import build_parser, main
from sitl.models.sensors import SENSORS
from tests.helpers.processes import stop

BAD_ARGS = [
    ["sitl", "--realtime", "--speedup", "0"],
    ["sitl", "--realtime", "--speedup", "-1"],
    ["sitl", "--realtime", "--speedup", "nan"],
    ["sitl", "--realtime", "--speedup", "1e12"],
    ["sitl", "--duration", "-5"],
    ["sitl", "--duration", "nan"],
    ["sitl", "--duration", "inf"],
    ["sitl", "--timeout", "0"],
    ["sitl", "--control-port", "70000"],
    ["sitl", "--control-port", "0"],
    ["sitl", "--bind", "10.9.9.9:1"],
    ["sitl", "--autopilot", "127.0.0.1:99999"],
    ["sitl", "--truth-rate", "nan"],
    ["sitl", "--truth-rate", "1000"],
    ["sitl", "--seed", "-1"],
    ["sitl", "--log", "truth.txt"],
    ["sitl", "--log", "/nonexistent-folder/truth.h5"],
    ["sitl", "--hold", "5"],
    ["sitl", "--hold", "-1@5000"],
    ["sitl", "--hold", "nan@5000"],
    ["sitl", "--hold", "5@0"],
    ["sitl", "--hold", "5@x"],
    ["fly", "--speedup", "0"],
    ["fly", "--speedup", "nan"],
    ["fly", "--duration", "-5"],
    ["fly", "--duration", "nan"],
    ["autopilot", "--bind", "10.9.9.9:1"],
    ["autopilot", "--sitl", "127.0.0.1:x"],
    ["autopilot", "--gcs", "udpout:1.2.3.4:14550"],
    ["autopilot", "--gcs", "udpout:127.0.0.1:70000"],
    ["autopilot", "--duration", "0"],
    ["aero", "--alpha", "nan"],
    ["aero", "--alpha", "1e9"],
    ["design", "--points", "0"],
    ["design", "--gamma-factor", "0.5"],
]


@pytest.mark.parametrize("argv", BAD_ARGS, ids=[" ".join(a) for a in BAD_ARGS])
def test_a_bad_number_is_one_line_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"mba {argv[0]}: error: argument {argv[-2]}" in err


def test_good_numbers_pass():
    a = build_parser().parse_args(["sitl", "--realtime", "--speedup", "2.5", "--duration", "3", "--bind",
                                   "127.0.0.1:9100", "--control-port", "9104"])
    assert (a.speedup, a.duration, a.bind, a.control_port) == (2.5, 3.0, ("127.0.0.1", 9100), 9104)
    assert build_parser().parse_args(["sitl"]).bind == ("127.0.0.1", 9002)  # the default goes through the check


def test_pipelined_in_real_time_is_refused(capsys):
    assert main(["sitl", "--airframe", "demo3", "--realtime", "--pipelined", "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--pipelined is a lockstep mode" in err


def test_speedup_in_lockstep_is_refused(capsys):
    assert main(["sitl", "--airframe", "demo3", "--lockstep", "--speedup", "4", "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ignored in lockstep" in err


BAD_MISSION = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t20000\t1\n1\t0\t3\t16\t0\t0\t0\tbad\n"


def test_fly_with_a_bad_mission_is_refused_before_any_process(tmp_path, capsys):
    bad = tmp_path / "bad.waypoints"
    bad.write_text(BAD_MISSION)
    t0 = time.monotonic()
    assert main(["fly", "--airframe", "demo3", "--mission", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert time.monotonic() - t0 < 5.0
    err = capsys.readouterr().err.strip()
    assert err == f"mba fly: error: {bad}:3: expected 12 fields (INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z " \
                  "AUTOCONTINUE), got 8"
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_fly_with_a_bad_mission_exits_2_at_once(tmp_path):
    bad = tmp_path / "bad.waypoints"
    bad.write_text(BAD_MISSION)
    out = tmp_path / "run"
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "fly", "--airframe", "demo3", "--mission", str(bad),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    wall = time.monotonic() - t0
    assert proc.returncode == 2, err
    assert f"{bad}:3: expected 12 fields" in err and "Traceback" not in err
    assert not out.exists(), "no process was started, no run folder made"
    assert wall < 60.0  # the import of the project, nothing else (about 3 s on an idle machine; the old failure took 195 s)


def test_truncated_controller_names_the_file(tmp_path, capsys):
    trunc = tmp_path / "demo3.npz"
    trunc.write_bytes((controllers_dir() / "demo3.npz").read_bytes()[:3000])
    af = load_airframe("demo3")
    with pytest.raises(ControllerFileError, match=f"{trunc}: cannot be read"):
        load_controller(trunc, af.config_hash, af.name)
    assert main(["fly", "--airframe", "demo3", "--controller", str(trunc), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(trunc) in err
    assert not (tmp_path / "run").exists()


def _scenario(body: str):
    return parse_scenario(body, "s.toml", 3, channel_names(3))


@pytest.mark.parametrize("body, bound", [
    ("[[event]]\nt_s = 1\ntype = \"gust\"\namplitude_m_s = 1e6\nlength_m = 80\n", f"{MAX_GUST_M_S:g}"),
    ("[[event]]\nt_s = 1\ntype = \"gust\"\namplitude_m_s = 5\nlength_m = 1e9\n", "100000"),
    ("[[event]]\nt_s = 1\ntype = \"turbulence_on\"\nlevel = 100.0\n", f"{MAX_TURBULENCE_RMS_M_S:g}"),
    ("[wind]\neast_m_s = 500.0\n", "60"),
    ("[[event]]\nt_s = 1\ntype = \"sensor_bias\"\nsensor = \"gyro\"\naircraft = 1\nvalue = 1e9\n", "35"),
    ("[[event]]\nt_s = 1\ntype = \"sensor_bias\"\nsensor = \"gyro\"\naircraft = 1\nvalue = [1, 2]\n", "3"),
    ("[[event]]\nt_s = 1\ntype = \"actuator_stuck\"\nchannel = \"elevator_1\"\nvalue_deg = 400\n", "90"),
    ("[[event]]\nt_s = 1\ntype = \"actuator_stuck\"\nchannel = \"thrust_1\"\nvalue_n = 1e9\n", "10000"),
])
def test_scenario_values_beyond_physical_bounds_are_refused_with_the_bound(body, bound):
    with pytest.raises(ScenarioError) as exc:
        _scenario(body)
    msg = str(exc.value)
    assert msg.startswith("s.toml:") and bound in msg, msg


def test_scenario_values_within_bounds_pass():
    s = _scenario("[wind]\neast_m_s = 20.0\n[[event]]\nt_s = 1\ntype = \"gust\"\namplitude_m_s = 30\n"
                  "length_m = 80\n[[event]]\nt_s = 2\ntype = \"turbulence_on\"\nlevel = 1.5\n")
    assert s.steady_wind_ned_m_s[1] == 20.0 and s.events[0].params["amplitude_m_s"] == 30.0


def test_control_channel_refuses_non_finite_and_huge_fault_values():
    from sitl.executive.process import ControlChannel

    ch = ControlChannel(0, 3, 1)
    try:
        mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        gyro = SENSORS.index("gyro")

        def bias(values):
            return mav.mba_sim_event_encode(0, 5, 0, gyro, list(values) + [0.0] * (4 - len(values)))

        assert ch._event(bias([0.01, 0.0, 0.0])) is not None
        assert ch._event(bias([math.nan, 0.0, 0.0])) is None
        assert ch._event(bias([1e9, 0.0, 0.0])) is None
        stuck = mav.mba_sim_event_encode(0, 8, 0, 1, [math.radians(400.0), 1.0, 0.0, 0.0])
        assert ch._event(stuck) is None
    finally:
        ch.close()


def test_a_bad_scenario_command_is_one_line(tmp_path, capsys):
    scen = tmp_path / "cmd.toml"
    scen.write_text('name = "x"\nduration_s = 5\n[[command]]\nt_s = 1.0\ntype = "heading"\n')
    assert main(["fly", "--airframe", "demo3", "--scenario", str(scen), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"mba fly: error: {scen}:3: command 1 (heading): missing") and len(err.splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_damaged_state_files_are_refused_with_file_and_line(tmp_path, capsys):
    state = tmp_path / "state"
    state.mkdir()
    parm = state / "params.parm"
    parm.write_text("")
    with pytest.raises(ParamError, match=f"{parm}:1: empty state file"):
        check_state_file(parm)
    parm.write_text("WP_RADIUS,300\nFS_GCS_TIM")
    with pytest.raises(ParamError, match=f"{parm}:2: truncated"):
        check_state_file(parm)
    assert main(["autopilot", "--airframe", "demo3", "--state-dir", str(state), "--no-gcs"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{parm}:2" in err
    parm.unlink()
    wp = state / "mission.waypoints"
    wp.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t20000\t1\n1\t0\t3\t16\t0\t0\t0\t0\t47.1")
    assert main(["autopilot", "--airframe", "demo3", "--state-dir", str(state), "--no-gcs"]) == 2
    assert f"{wp}:3: truncated" in capsys.readouterr().err


def test_airframe_folder_is_a_clear_error(capsys):
    with pytest.raises(AirframeError, match="is a folder"):
        load_airframe(airframes_dir())
    assert main(["trim", "--airframe", str(airframes_dir())]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_airframe_errors_carry_the_line(tmp_path):
    text = (airframes_dir() / "demo3.toml").read_text()
    lines = text.splitlines()
    section = ""
    target = None
    for i, line in enumerate(lines):
        if line.strip().startswith("["):
            section = line.split("#")[0].strip()
        elif section == "[wing]" and line.split("=")[0].strip() == "span_m":
            target = i
    lines[target] = "span_m = -3.0"
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(AirframeError, match=rf"{bad}:{target + 1}: wing.span_m: non-physical"):
        load_airframe(bad)
    bad.write_text("name = \"x\"\n[wing\n")
    with pytest.raises(AirframeError, match=rf"{bad}:2:\d+: TOML syntax error"):
        load_airframe(bad)
    missing = "\n".join(l for l in text.splitlines() if l.split("=")[0].strip() != "chord_fraction") + "\n"
    bad.write_text(missing)
    header = next(i for i, l in enumerate(missing.splitlines(), 1) if l.split("#")[0].strip() == "[joint]")
    with pytest.raises(AirframeError, match=rf"{bad}:{header}: joint.chord_fraction: missing"):
        load_airframe(bad)
