"""Check the vehicle against a real MAVProxy: fly hale10 (SITL and autopilot paced at real time, as
``mba fly --speedup 1``), connect MAVProxy to an extra ground-station port and type its commands into
its console, then check what the vehicle did through the scripted ground station (sitl.jobs.autotest).

Usage: pip install MAVProxy && python tools/gcs_mavproxy.py [--mavproxy mavproxy.py] [--out DIR]

Prints one row per check (PASS / FAIL) and exits 1 if any failed. Not a test: MAVProxy pulls in opencv
and vtk (about 850 MB), which the test environment does not carry.

Checks:
1. MAVProxy sees the vehicle and downloads every parameter ("Received N parameters", N = the
   autopilot's count);
2. ``param set LOITER_RAD 4500``: the vehicle's LOITER_RAD becomes 4500;
3. ``wp load FILE`` (params/missions/square_20km.waypoints, QGC WPL 110): the vehicle holds the
   mission, item for item after home (command and position);
4. ``mode LOITER``: the HEARTBEAT's custom mode becomes LOITER (ArduPlane 12);
5. ``mode AUTO``: AUTO (10), flying the uploaded mission (MISSION_CURRENT within it);
6. the parameter download takes under 2 s from MAVProxy's "online system" (its FTP request is refused
   at once, so it falls back to the parameter protocol without waiting for its FTP timeout);
7. no "fence breach" on the console (SYS_STATUS claims no fence);
8. ``mode FBWA`` then ``rc 1 1700``: the formation banks right (ATTITUDE roll above 0.3 deg), ``rc 1 0``
   releases it;
9. ``mode RTL``: RTL (11).

Checks 6-9 are new with issue 17; the same sequences are replayed with pymavlink in
tests/gcs/test_gcs_conformance.py. Run with the real client on 2026-12-21 (session 13, MAVProxy 1.8.75 in
a venv of its own with this project installed editable, hale10 with the hale10 law): all 9 PASS with
``--speedup 0.5`` (parameters 1.13 s after "online system"). The first run, at x1, never saw the vehicle
ready: the autopilot, on its interpreter's first use, was silent after 0.87 s (compiling; see
gcs_check.flight_with_gcs_port) and the formation departed; paced flights at x1 on that loaded 2-core
machine then missed frames and departed after a manoeuvre, which ``--speedup`` is for. That run also showed "cmd 410 refused" on MAVProxy's console at connection and each
mode change (MAV_CMD_GET_HOME_POSITION), since answered with HOME_POSITION.

Usage there: python3 -m venv VENV && VENV/bin/pip install MAVProxy && VENV/bin/pip install -e .;
VENV/bin/python tools/gcs_mavproxy.py --mavproxy VENV/bin/mavproxy.py --speedup 0.5
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from gcs_check import MISSION, Checks, add_speedup_option, flight_with_gcs_port

from autopilot.mission import Mission
from autopilot.params import DEFINITIONS
from sitl.jobs.fly import stop_process


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    beside = Path(sys.executable).parent / "mavproxy.py"  # installed into this interpreter's environment
    p.add_argument("--mavproxy", default=str(beside) if beside.is_file() else shutil.which("mavproxy.py") or "mavproxy.py")
    p.add_argument("--out", help="run folder (default: a temporary one)")
    add_speedup_option(p)
    args = p.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="mba-mavproxy-"))
    n_params = len(DEFINITIONS)
    want = Mission.read_wpl(MISSION).items
    checks, lines = Checks(), []
    with flight_with_gcs_port(out, args.speedup) as (g, port):
        mp = subprocess.Popen([args.mavproxy, f"--master=udpin:127.0.0.1:{port}",
                               "--default-modules=mode,param,wp,cmdlong,rc,fence", f"--state-basedir={out / 'mavproxy'}"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              bufsize=1, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        stamps: list[float] = []

        def read():
            for line in mp.stdout:
                stamps.append(time.monotonic())
                lines.append(line)

        threading.Thread(target=read, daemon=True).start()

        def first(text: str) -> float:
            return next((t for t, x in zip(stamps, lines) if text in x), float("nan"))

        def typed(command: str) -> None:
            mp.stdin.write(command + "\n")
            mp.stdin.flush()

        def parameters():
            g.wait("MAVProxy's parameter download", lambda _: any(f"Received {n_params} parameters" in x for x in lines),
                   60.0)
            return f"all {n_params}"

        def param():
            typed("param set LOITER_RAD 4500")
            g.wait("LOITER_RAD 4500", lambda _: g.get_parameter("LOITER_RAD") == 4500.0, 30.0)
            return "LOITER_RAD = 4500"

        def mission():
            typed(f"wp load {MISSION}")
            g.wait("MAVProxy's upload", lambda _: any("Sent all" in x for x in lines), 60.0)
            got = g.download_mission()
            assert len(got) == len(want), f"{len(got)} items on the vehicle, {len(want)} in the file"
            for a, b in zip(got[1:], want[1:]):  # item 0 is home: the vehicle's own
                assert a.command == b.command and abs(a.x - b.x) < 2 and abs(a.y - b.y) < 2, (a, b)
            return f"{len(got)} items, home and {len(got) - 1} as in the file"

        def quick_parameters():
            took = first(f"Received {n_params} parameters") - first("online system")
            assert took < 2.0, f"{took:.1f} s from 'online system' to the last parameter"
            return f"{took:.2f} s"

        def no_fence_breach():
            assert not any("fence breach" in x.lower() for x in lines), "MAVProxy printed a fence breach"
            return "none printed"

        def rc_override():
            import math

            typed("mode FBWA")
            g.wait_mode("FBWA", timeout_s=30.0)
            typed("rc 1 1700")
            g.wait("bank right", lambda _: (a := g.last.get("ATTITUDE")) is not None and a.roll > math.radians(0.3),
                   60.0)
            typed("rc 1 0")
            typed("mode CRUISE")
            g.wait_mode("CRUISE", timeout_s=30.0)
            return "banked right, released"

        def mode(name: str):
            def change():
                typed(f"mode {name}")
                g.wait_mode(name, timeout_s=30.0)
                return f"HEARTBEAT custom mode {name}"
            return change

        try:
            checks.run("parameters downloaded", parameters)
            checks.run("param set", param)
            checks.run("wp load", mission)
            checks.run("mode LOITER", mode("LOITER"))
            checks.run("mode AUTO", mode("AUTO"))
            checks.run("parameters within 2 s", quick_parameters)
            checks.run("no fence breach", no_fence_breach)
            checks.run("rc 1 1700 in FBWA", rc_override)
            checks.run("mode RTL", mode("RTL"))
        finally:
            mp.stdin.close()
            stop_process(mp, 10.0)
            (out / "mavproxy" / "console.txt").write_text("".join(lines))
    return checks.report(f"MAVProxy console: {out / 'mavproxy' / 'console.txt'}; flight logs: {out / 'flight'}")


if __name__ == "__main__":
    sys.exit(main())
