"""Acceptance of #16 item 3 (graceful real time): a real-time flight of demo3 (SITL and autopilot at
speedup 1, not lockstep) with the autopilot starved so that about 30 % of its loops overrun holds the
attitude of every aircraft within 2 deg of the same flight unstarved.

The starvation is the autopilot's hidden TEST HOOK ``--test-loop-delay 1.3@2,5,8%10``
(:func:`autopilot.process.loop_delay_hook`): loops 2, 5 and 8 of every 10 first sleep 1.3 loop periods
(13 ms), a fixed pattern independent of the machine's load, so each of them overruns whatever else runs.
Same seed, same scenario (light turbulence, 0.3 m/s rms from 2 s). A pair in which the machine itself
stalled a process for longer than MACHINE_STALL_S is flown again. What is asserted is what a loaded
2-core machine holds: the overrun share the pattern forces (at least 25 %, so the test fails if the hook
does nothing), the deadline accounting (loops + missed deadlines = the schedule's rate), every frame
flown (late loops catch up: ``caught_up_frames``), the overload announced over MAVLink (STATUSTEXT, and
SYS_STATUS errors_count1 = overruns), nothing non-finite, and the attitude comparison; not strict timing.
"""

from __future__ import annotations

import json
import select
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from autopilot.interface.link_key import write_link_key
from autopilot.interface.mavlink import dialect

from processes import free_ports, stop

pytestmark = [pytest.mark.slow, pytest.mark.realtime]  # two real-time flights of 30 s (up to three pairs on a stalling machine)

HOST = "127.0.0.1"
DURATION_S = 30.0
MACHINE_STALL_S = 0.3
"""A loop period longer than this is the machine's doing, not the hook's (whose loops last at most its
13 ms plus the 30 ms catch-up budget, autopilot.process.CATCHUP_BUDGET_PERIODS): on a heavily loaded VM
a process is sometimes not scheduled for 0.5-0.7 s, and a jointed formation flying on commands held that
long in turbulence can depart whatever its autopilot does. A pair of flights in which either saw such a
stall is flown again (at most ATTEMPTS pairs; if none is clean the test is skipped, saying so)."""
ATTEMPTS = 3
SEED = 4
THROTTLE = "1.3@2,5,8%10"
SCENARIO = """name = "light turbulence"
[[event]]
t_s = 2.0
type = "turbulence_on"
level = 0.3
"""


class GroundStation:
    """A listening ground station on 127.0.0.1 (the autopilot's ``udpout`` endpoint), in a thread:
    keeps every STATUSTEXT and the largest SYS_STATUS error counts."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.port = self.sock.getsockname()[1]
        self.texts: list[str] = []
        self.errors = [0, 0, 0]
        self._mav = dialect.MAVLink(None)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            ready, _, _ = select.select([self.sock], [], [], 0.2)
            if not ready:
                continue
            try:
                data = self.sock.recv(65535)
                msgs = self._mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a garbled datagram is not the test's business
                continue
            for m in msgs:
                if m.get_type() == "STATUSTEXT":
                    t = m.text
                    self.texts.append((t.decode(errors="replace") if isinstance(t, bytes) else str(t)).rstrip("\0"))
                elif m.get_type() == "SYS_STATUS":
                    self.errors = [max(a, b) for a, b in zip(self.errors, (m.errors_count1, m.errors_count2,
                                                                          m.errors_count3))]

    def close(self):
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()


def fly_realtime(tmp: Path, name: str, loop_delay: str | None = None) -> dict:
    """One real-time flight; returns the truth arrays, the autopilot's JSON, the SITL's log and the
    ground station's view. Both processes are stopped by their PIDs, bounded in time."""
    p_sitl, p_ap, p_ctl = free_ports(3)
    key = tmp / f"{name}.key"
    write_link_key(key)
    scen = tmp / "light.toml"
    scen.write_text(SCENARIO)
    parm = tmp / f"{name}.parm"
    parm.write_text("EKF_SETTLE_S 1.0\n")
    log = tmp / f"{name}.npz"
    py = [sys.executable, "-m", "sitl"]
    sitl_cmd = py + ["sitl", "--airframe", "demo3", "--realtime", "--speedup", "1", "--bind", f"{HOST}:{p_sitl}",
                     "--autopilot", f"{HOST}:{p_ap}", "--control-port", str(p_ctl), "--duration", f"{DURATION_S:g}",
                     "--seed", str(SEED), "--scenario", str(scen), "--timeout", "60", "--log", str(log),
                     "--link-key", str(key)]
    gcs = GroundStation()
    ap_cmd = py + ["autopilot", "--airframe", "demo3", "--realtime", "--gcs", f"udpout:{HOST}:{gcs.port}",
                   "--bind", f"{HOST}:{p_ap}", "--sitl", f"{HOST}:{p_sitl}", "--timeout", "5", "--json",
                   "--params", str(parm), "--link-key", str(key)]
    if loop_delay:
        ap_cmd += ["--test-loop-delay", loop_delay]
    with open(tmp / f"{name}.sitl.err", "w") as sitl_err, open(tmp / f"{name}.ap.err", "w") as ap_err:
        ap = subprocess.Popen(ap_cmd, stdout=subprocess.PIPE, stderr=ap_err, text=True, cwd=tmp)
        sitl = subprocess.Popen(sitl_cmd, stdout=subprocess.DEVNULL, stderr=sitl_err, text=True, cwd=tmp)
        try:
            sitl.wait(timeout=DURATION_S + 240)
            ap_out, _ = ap.communicate(timeout=60)
        finally:
            stop(sitl)
            stop(ap)
            gcs.close()
    sitl_text = (tmp / f"{name}.sitl.err").read_text()
    ap_text = (tmp / f"{name}.ap.err").read_text()
    assert sitl.returncode == 0, sitl_text[-3000:] + ap_text[-3000:]
    assert ap.returncode == 0, ap_text[-3000:]
    with np.load(log) as data:
        truth = {k: data[k] for k in ("t_s", "euler_rad", "q", "commands")}
    return {"truth": truth, "ap": json.loads(ap_out.strip().splitlines()[-1]), "sitl": sitl_text, "gcs": gcs}


def _rate_accounting(loop: dict) -> float:
    """Deadlines per second of the run: loops run plus deadlines skipped over the elapsed time."""
    return (loop["loops"] + loop["missed"]) / (loop["period_mean_s"] * loop["loops"])


def test_a_starved_real_time_flight_holds_attitude_within_2_deg_of_an_unstarved_one(tmp_path):
    stalls = []
    for attempt in range(ATTEMPTS):
        calm = fly_realtime(tmp_path, f"unthrottled{attempt}")
        starved = fly_realtime(tmp_path, f"throttled{attempt}", THROTTLE)
        worst_period = max(calm["ap"]["loop"]["period_max_s"], starved["ap"]["loop"]["period_max_s"])
        if worst_period <= MACHINE_STALL_S:
            break
        stalls.append(round(worst_period, 3))
    else:
        pytest.skip(f"the machine stalled the autopilot in every pair (longest loop periods {stalls} s > "
                    f"{MACHINE_STALL_S} s): no clean comparison")
    print(f"attempts {attempt + 1} (machine stalls before: {stalls})")
    _check(calm, starved)


def _check(calm, starved):
    ta, tb = calm["truth"], starved["truth"]
    n = min(len(ta["t_s"]), len(tb["t_s"]))
    assert n >= 0.99 * DURATION_S * 100  # neither flight departed (a departure ends the SITL's run)
    assert np.array_equal(ta["t_s"][:n], tb["t_s"][:n])  # the same 10 ms physics grid
    for run in (ta, tb):
        for k in ("euler_rad", "q", "commands"):
            assert np.all(np.isfinite(run[k])), k  # nothing non-finite, in the plant or the commands
    ap_a, ap_b = calm["ap"], starved["ap"]
    for ap in (ap_a, ap_b):
        assert ap["engaged"] and ap["reason"] == "SITL stopped sending"
        assert ap["link"]["nonfinite_commands"] == 0
        # deadline accounting (robust under load): every 10 ms deadline was met by a loop or counted missed
        assert abs(_rate_accounting(ap["loop"]) - 100.0) < 2.0, ap["loop"]
        # every frame the SITL sent was flown (late loops catch up); a loaded machine may lose a few datagrams
        assert ap["link"]["lost"] <= 0.01 * ap["link"]["frames"], ap["link"]
        assert ap["link"]["unflown_frames"] <= 5, ap["link"]
        # frames merged (a backlog beyond MAX_BACKLOG_FRAMES: 0.25 s) only after the machine's own stalls
        assert ap["link"]["merged_frames"] <= 0.05 * ap["link"]["frames"], ap["link"]

    loop_b = ap_b["loop"]
    share = loop_b["overruns"] / loop_b["loops"]
    share_a = ap_a["loop"]["overruns"] / ap_a["loop"]["loops"]
    print(f"overruns: throttled {share:.3f} of {loop_b['loops']} loops (missed {loop_b['missed']}, longest period "
          f"{loop_b['period_max_s']:.3f} s), unthrottled {share_a:.3f} (longest {ap_a['loop']['period_max_s']:.3f} s); "
          f"caught-up frames {ap_b['link']['caught_up_frames']} in {ap_b['link']['catch_up_loops']} loops, "
          f"max backlog {ap_b['link']['max_backlog_frames']}, merged {ap_b['link']['merged_frames']} "
          f"(unthrottled: caught up {ap_a['link']['caught_up_frames']}, merged {ap_a['link']['merged_frames']})")
    assert 0.25 <= share <= 0.75, loop_b  # the pattern forces 30 % (more on a loaded machine)
    assert share >= share_a + 0.15  # the hook did it, not the machine
    assert ap_b["link"]["caught_up_frames"] >= 0.2 * loop_b["loops"]  # the late loops' frames were flown
    assert ap_b["link"]["overloads"] >= 1
    # announced to the ground station: STATUSTEXT on entry, SYS_STATUS counting the overruns
    gcs = starved["gcs"]
    assert any(t.startswith("CPU overload: ") for t in gcs.texts), gcs.texts
    assert gcs.errors[0] >= 0.5 * loop_b["overruns"]  # errors_count1: the overruns (SYS_STATUS at ~1 Hz: not the last)

    # the attitude of every aircraft within 2 deg of the unstarved flight over the whole flight
    diff = np.degrees(np.abs(ta["euler_rad"][:n, :, :2] - tb["euler_rad"][:n, :, :2]))
    worst = float(diff.max())
    print(f"worst roll/pitch difference {worst:.3f} deg (roll {diff[..., 0].max():.3f}, pitch "
          f"{diff[..., 1].max():.3f}); attitude range unthrottled roll "
          f"{np.degrees(np.abs(ta['euler_rad'][:n, :, 0]).max()):.2f} deg")
    assert worst < 2.0
