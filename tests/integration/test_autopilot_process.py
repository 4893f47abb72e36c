"""The SITL and the autopilot as two processes in lockstep over MAVLink; a mismatched controller refused."""

import json
import subprocess
import sys

import numpy as np
import pytest

from autopilot.interface.controller_file import controllers_dir

from processes import free_ports, stop

pytestmark = pytest.mark.slow  # whole flights or processes


def test_two_processes_fly_hale10_level_for_40_s(tmp_path):
    sitl_port, ap_port, ctl_port = free_ports(3)
    log = tmp_path / "truth.npz"
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "sitl", "--airframe", "hale10", "--bind",
                             f"127.0.0.1:{sitl_port}", "--autopilot", f"127.0.0.1:{ap_port}", "--control-port",
                             str(ctl_port), "--duration", "40", "--timeout", "30", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    ap = subprocess.Popen([sys.executable, "-m", "sitl", "autopilot", "--airframe", "hale10", "--sitl",
                           f"127.0.0.1:{sitl_port}", "--bind", f"127.0.0.1:{ap_port}", "--timeout", "5", "--no-gcs"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        _, sitl_err = sitl.communicate(timeout=300)
        _, ap_err = ap.communicate(timeout=60)
    finally:
        stop(sitl)
        stop(ap)
    assert sitl.returncode == 0, sitl_err
    assert ap.returncode == 0, ap_err
    stats = json.loads(ap_err.strip().splitlines()[-1].split("; ", 1)[1])
    assert stats["loops"] == 4000 and stats["overruns"] == 0  # one loop per 10 ms frame, none lost
    with np.load(log) as d:
        h = -d["q"][:, 2]
        e = d["euler_rad"]
    assert np.abs(h).max() < 1.5  # altitude held (the autopilot holds the altitude it first estimated)
    assert np.abs(e[:, :, 0] - e[:, 4:5, 0]).max() < np.radians(2.0)  # wing shape held (1.5 deg seen)


def test_a_mismatched_controller_is_refused_before_flying(tmp_path):
    other = controllers_dir() / "demo3.npz"
    ap = subprocess.run([sys.executable, "-m", "sitl", "autopilot", "--airframe", "hale10", "--controller",
                         str(other), "--timeout", "1"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert ap.returncode == 2
    assert "refusing to fly" in ap.stderr and "config hash" in ap.stderr
