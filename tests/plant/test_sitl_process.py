"""The SITL as a process: lockstep determinism, scheduled faults in the sensor stream, clear failures.

Every test starts ``mba sitl`` with ports on 127.0.0.1 picked for it, talks to it through the project's
AutopilotLink (a stand-in autopilot that answers with the trim controls) and stops it by its PID.
"""

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.link import AutopilotLink
from sitl.analysis.trim import trim

from processes import free_ports, stop

pytestmark = pytest.mark.slow  # whole flights or processes

AF = load_airframe("demo3")
TRIM = trim(AF).controls

SCENARIO = """name = "test"
[wind]
east_m_s = 2.0

[[event]]
t_s = 0.5
type = "turbulence_on"
level = 1.0

[[event]]
t_s = 1.0
type = "gust"
aircraft = [1]
amplitude_m_s = 2.0
length_m = 6.25

[[event]]
t_s = 2.0
type = "sensor_dropout"
sensor = "gps"
aircraft = 2
"""


def start_sitl(tmp_path, *extra, ctl_port=None):
    sitl_port, ap_port, free_ctl = free_ports(3)
    ctl_port = ctl_port or free_ctl
    cmd = [sys.executable, "-m", "sitl", "sitl", "--airframe", "demo3", "--bind", f"127.0.0.1:{sitl_port}",
           "--autopilot", f"127.0.0.1:{ap_port}", "--control-port", str(ctl_port), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    return proc, sitl_port, ap_port


def fly(tmp_path, duration_s, answer_delay_s=0.0, scenario=True, seed=7):
    """Run the SITL in lockstep against the stand-in autopilot; returns (log arrays, frames seen, stderr)."""
    scn = tmp_path / "scn.toml"
    scn.write_text(SCENARIO)
    log = tmp_path / f"truth_{answer_delay_s}.npz"
    extra = ["--duration", str(duration_s), "--seed", str(seed), "--log", str(log), "--timeout", "5"]
    if scenario:
        extra += ["--scenario", str(scn)]
    proc, sitl_port, ap_port = start_sitl(tmp_path, *extra)
    frames = []
    try:
        with AutopilotLink(("127.0.0.1", ap_port), ("127.0.0.1", sitl_port)) as ap:
            deadline = time.monotonic() + 120.0
            while time.monotonic() < deadline:
                fr = ap.receive_frame(10.0 if frames else 60.0)  # the first frame waits for numba compiling
                if fr is None:
                    break
                frames.append(fr)
                if answer_delay_s:
                    time.sleep(answer_delay_s)  # a slow autopilot: lockstep must not care
                ap.send_commands(fr.frame_no, fr.t_us, TRIM)
                if fr.t_us >= round((duration_s - 0.01) * 1e6):
                    break
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 0, err
    with np.load(log) as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, frames, err


def test_lockstep_truth_log_is_bit_identical_at_two_speeds(tmp_path):
    a, frames_a, _ = fly(tmp_path, 3.0)
    b, frames_b, _ = fly(tmp_path, 3.0, answer_delay_s=0.002)
    assert len(frames_a) == len(frames_b) == 300
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    # the scenario really acted: the gust and turbulence moved the formation off its trim
    assert np.abs(a["wind_ned_m_s"][:, :, 2]).max() > 1.0
    assert np.ptp(a["q"][:, 7:]) > 1e-4
    c, _, _ = fly(tmp_path, 3.0, seed=8)
    assert not np.array_equal(a["q"], c["q"])  # another seed, other turbulence


def test_scheduled_dropout_appears_in_the_sensor_stream_at_its_time(tmp_path):
    _, frames, _ = fly(tmp_path, 3.0)
    gps = [(fr.t_us / 1e6, m.id) for fr in frames for m in fr.messages.get("HIL_GPS", [])]
    t_ac2 = [t for t, i in gps if i == 1]
    t_ac3 = [t for t, i in gps if i == 2]
    assert t_ac2 and max(t_ac2) < 2.0 and max(t_ac2) >= 2.0 - 0.2 - 1e-9  # 5 Hz until the dropout
    assert t_ac3 and max(t_ac3) > 2.5  # the other GPS aircraft keeps reporting
    imu = [fr for fr in frames if "HIL_SENSOR" in fr.messages]
    assert len(imu) == len(frames)  # the IMU runs at the frame rate on every aircraft
    assert all(len(fr.messages["HIL_SENSOR"]) == AF.n for fr in imu)


def test_absent_autopilot_ends_the_run_with_a_clear_message(tmp_path):
    proc, _, _ = start_sitl(tmp_path, "--timeout", "1.0", "--duration", "10")
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 3
    assert "is the autopilot running?" in err


def test_malformed_scenario_is_refused_before_the_run(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO.replace('type = "gust"', 'type = "gusty"'))
    proc, _, _ = start_sitl(tmp_path, "--scenario", str(bad), "--timeout", "1")
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 2
    assert f"{bad}:10: event 2" in err and "unknown or missing event type" in err
    assert "lockstep" not in err  # refused before the SITL started


def test_control_channel_injects_a_fault_at_its_time(tmp_path):
    """MBA_SIM_EVENT on the control port: a GPS dropout on aircraft 3 from t = 1 s; malformed ones refused."""
    from autopilot.interface.mavlink import dialect

    (ctl_port,) = free_ports(1)
    proc, sitl_port, ap_port = start_sitl(tmp_path, "--duration", "2.0", "--timeout", "5", ctl_port=ctl_port)
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=190)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    frames = []
    try:
        with AutopilotLink(("127.0.0.1", ap_port), ("127.0.0.1", sitl_port)) as ap:
            first = ap.receive_frame(60.0)
            assert first is not None
            gps_id = 6  # MBA_SENSOR_ID of "gps" (the order of sitl.models.sensors.SENSORS)
            for msg in (mav.mba_sim_event_encode(1_000_000, 6, 2, gps_id, [0.0] * 4),   # dropout, AC3
                        mav.mba_sim_event_encode(0, 6, 99, gps_id, [0.0] * 4)):         # aircraft 99: refused
                tx.sendto(msg.pack(mav), ("127.0.0.1", ctl_port))
            tx.sendto(b"garbage", ("127.0.0.1", ctl_port))
            ap.send_commands(first.frame_no, first.t_us, TRIM)
            while True:
                fr = ap.receive_frame(10.0)
                if fr is None:
                    break
                frames.append(fr)
                ap.send_commands(fr.frame_no, fr.t_us, TRIM)
                if fr.t_us >= 1_990_000:
                    break
        _, err = proc.communicate(timeout=60)
    finally:
        tx.close()
        stop(proc)
    assert proc.returncode == 0, err
    t_ac3 = [fr.t_us / 1e6 for fr in frames for m in fr.messages.get("HIL_GPS", []) if m.id == 2]
    t_ac2 = [fr.t_us / 1e6 for fr in frames for m in fr.messages.get("HIL_GPS", []) if m.id == 1]
    assert t_ac3 and max(t_ac3) < 1.0 and max(t_ac2) > 1.5


@pytest.mark.realtime
def test_realtime_mode_paces_to_the_wall_clock(tmp_path):
    """--realtime --speedup 4: frames 100..299 (1.5 s simulated) take about 0.375 s (bounded loosely)."""
    proc, sitl_port, ap_port = start_sitl(tmp_path, "--realtime", "--speedup", "4", "--duration", "3.0")
    n_frames = 0
    t_first = t_last = None
    try:
        with AutopilotLink(("127.0.0.1", ap_port), ("127.0.0.1", sitl_port)) as ap:
            while True:
                fr = ap.receive_frame(10.0 if n_frames else 60.0)
                if fr is None:
                    break
                n_frames += 1
                if fr.frame_no == 100:
                    t_first = time.monotonic()
                ap.send_commands(fr.frame_no, fr.t_us, TRIM)
                if fr.frame_no == 299:
                    t_last = time.monotonic()
                    break
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 0, err
    assert t_first is not None and t_last is not None, "frames 100 and 299 did not arrive"
    assert 0.3 < t_last - t_first < 2.0  # 0.375 s nominal; never faster than the pacing allows


@pytest.mark.realtime
def test_realtime_mode_holds_its_first_frame_until_the_autopilot_answers(tmp_path):
    """--realtime: the SITL resends frame 0 (attempt 1, 2, ...) every FIRST_FRAME_RESEND_S and sends no
    later frame until the autopilot's first commands arrive, however long its start-up (here 1 s without an
    answer); from that answer the clock runs: frames 1..100 (1 s simulated at x4) follow in about 0.25 s."""
    from sitl.executive.process import FIRST_FRAME_RESEND_S

    proc, sitl_port, ap_port = start_sitl(tmp_path, "--realtime", "--speedup", "4", "--duration", "2.0")
    try:
        with AutopilotLink(("127.0.0.1", ap_port), ("127.0.0.1", sitl_port)) as ap:
            fr = ap.receive_frame(60.0)
            assert fr is not None and fr.frame_no == 0
            silent_until = time.monotonic() + 1.0  # the autopilot's start-up: frames read, none answered
            while (left := silent_until - time.monotonic()) > 0:
                later = ap.receive_frame(left)
                assert later is None, f"frame {later.frame_no} sent before the first answer"
            assert ap.stats["retries"] >= 0.5 / FIRST_FRAME_RESEND_S, ap.stats  # frame 0 resent meanwhile
            ap.send_commands(0, fr.t_us, TRIM)
            t_answer = time.monotonic()
            for k in range(1, 101):
                fr = ap.receive_frame(10.0)
                assert fr is not None and fr.frame_no == k
                ap.send_commands(fr.frame_no, fr.t_us, TRIM)
            t_100 = time.monotonic()
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 0, err
    assert 0.2 < t_100 - t_answer < 1.5  # 0.25 s nominal: the clock started at the answer, not at frame 0


def _fly_answering_with_frame_numbers(tmp_path, name, *extra, answer_delay_s=0.0):
    """Lockstep SITL (demo3, 1 s, truth log every frame) against a stand-in autopilot that answers frame k with
    the trim plus k * 1e-4 rad on the first channel, ``answer_delay_s`` of wall time after receiving it;
    returns the logged commands (rows, channels)."""
    log = tmp_path / f"{name}.npz"
    proc, sitl_port, ap_port = start_sitl(tmp_path, "--duration", "1.0", "--log", str(log), "--timeout", "5", *extra)
    try:
        with AutopilotLink(("127.0.0.1", ap_port), ("127.0.0.1", sitl_port)) as ap:
            first = True
            while (fr := ap.receive_frame(60.0 if first else 10.0)) is not None:  # the first waits for numba
                first = False
                u = np.array(TRIM, float)
                u[0] += fr.frame_no * 1e-4
                if answer_delay_s and fr.frame_no % 7 == 0:
                    time.sleep(answer_delay_s)  # a slow autopilot on some frames: the pipeline must not care
                ap.send_commands(fr.frame_no, fr.t_us, u)
                if fr.t_us >= 990_000:
                    break
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 0, err
    with np.load(log) as data:
        return data["commands"]


def test_the_pipelined_lockstep_applies_each_answer_one_frame_later(tmp_path):
    """--pipelined: the step from frame k to k + 1 uses the answer to frame k - 1 (the trim for the first),
    the plain lockstep the answer to frame k itself (the stand-in encodes k in its commands). The pipelined
    stand-in answers some frames 20 ms late (longer than the SITL's own step): which answer acts on which
    step does not depend on the timing, so the flight is as deterministic as the plain lockstep."""
    plain = _fly_answering_with_frame_numbers(tmp_path, "plain")
    piped = _fly_answering_with_frame_numbers(tmp_path, "piped", "--pipelined", answer_delay_s=0.02)
    k = np.arange(plain.shape[0])
    assert np.allclose(plain[:, 0] - TRIM[0], k * 1e-4, atol=1e-7)
    assert piped.shape == plain.shape
    # the first step flies the SITL's own trim, which once (a full-suite run, not reproduced alone) came out
    # 2.4e-5 rad from this process's: a minimum-norm Gauss-Newton trim of an underdetermined system ends at a
    # point of its solution set that a last-bit difference can move; within half an answer step it is no later answer
    assert piped[0, 0] == pytest.approx(TRIM[0], abs=0.5e-4)
    assert np.allclose(piped[1:, 0] - TRIM[0], (k[1:] - 1) * 1e-4, atol=1e-7)
