"""Loop rate of the autopilot on the wall clock: SITL and autopilot in real time at speedup 1, and a
forced slow loop counted as an overrun with its missed deadlines.

Bounds are what a loaded 2-core machine holds (deadline rate within 1 %, missed deadlines below the overload threshold
SCHED_OVR_PCT); the strict numbers (p99 period
error, jitter) are measured by ``mba bench autopilot``, not asserted here.
"""

import json
import subprocess
import sys
import time

import pytest

from autopilot.executive import RealTimeScheduler

from processes import free_ports, stop

pytestmark = [pytest.mark.slow, pytest.mark.realtime]  # processes on the wall clock


def test_real_time_at_speedup_1_holds_the_loop_rate(tmp_path):
    sitl_port, ap_port, ctl_port = free_ports(3)
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "sitl", "--airframe", "hale10", "--realtime", "--speedup",
                             "1", "--bind", f"127.0.0.1:{sitl_port}", "--autopilot", f"127.0.0.1:{ap_port}",
                             "--control-port", str(ctl_port), "--duration", "25", "--timeout", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    ap = subprocess.Popen([sys.executable, "-m", "sitl", "autopilot", "--airframe", "hale10", "--realtime", "--no-gcs",
                           "--sitl", f"127.0.0.1:{sitl_port}", "--bind", f"127.0.0.1:{ap_port}", "--timeout", "3",
                           "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        _, sitl_err = sitl.communicate(timeout=120)
        ap_out, ap_err = ap.communicate(timeout=60)
    finally:
        stop(sitl)
        stop(ap)
    assert sitl.returncode == 0, sitl_err
    assert ap.returncode == 0, ap_err
    stats = json.loads(ap_out.strip().splitlines()[-1])
    loop = stats["loop"]
    # deadline accounting: every 10 ms deadline of the run was either met by a loop or counted as missed
    # (skipped, not run late), so loops + missed over the elapsed time is the schedule's rate, within 1 %
    elapsed_s = loop["period_mean_s"] * loop["loops"]
    assert abs((loop["loops"] + loop["missed"]) / elapsed_s - 100.0) < 1.0, loop
    # a loaded 2-core machine misses some deadlines: 1.1 % seen in CI while a loop flew only the newest frame,
    # 5-13 % at load 1.4-4 since it flies every queued frame (#16 item 3: a loop that finds two frames of the
    # free-running SITL clock flies both); the bound is the vehicle's own overload threshold SCHED_OVR_PCT
    # (20 %: beyond it the autopilot declares an overload), a starved loop misses far more
    assert loop["missed"] <= 0.20 * (loop["loops"] + loop["missed"]), loop
    assert loop["loops"] >= 0.92 * 100 * 25  # about every 10 ms of the run (start-up aside)
    # the laws ran on the SITL's frames: two free-running 100 Hz clocks, so some loops find no new frame
    # (they repeat the last commands) and the next finds two (the older one is skipped); 11 % seen
    assert stats["link"]["frames"] > 0.8 * loop["loops"]
    assert stats["engaged"]


def test_a_forced_slow_loop_is_counted_as_an_overrun_with_its_missed_deadlines():
    sched = RealTimeScheduler(100.0)
    k = {"i": 0}

    def step():
        k["i"] += 1
        if k["i"] == 50:
            t_end = time.monotonic() + 0.045  # one loop of 45 ms: busy, not a sleep (it is the load)
            while time.monotonic() < t_end:
                pass
    for _ in range(100):
        sched.run_once(step)
    s = sched.stats.summary()
    assert s.overruns >= 1  # the loop after the slow one starts >= 45 ms after it
    assert s.missed >= 4  # deadlines 10, 20, 30, 40 ms after its start were skipped
    assert s.period_max_s >= 0.045 and s.compute_max_s >= 0.045
    assert s.loops == 100
