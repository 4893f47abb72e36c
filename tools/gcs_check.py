"""Shared parts of the real-ground-station checks (tools/gcs_mavproxy.py, tools/gcs_mavsdk.py): a hale10
flight paced at real time with one extra ground-station port, and a recorder of named checks that
prints them as a PASS / FAIL table."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl.jobs.fly import FlightProcesses, free_udp_ports  # noqa: E402

MISSION = ROOT / "params" / "missions" / "square_20km.waypoints"
"""The mission both checks upload (QGC WPL 110, home line first)."""


@contextlib.contextmanager
def flight_with_gcs_port(out: Path, speedup: float = 1.0):
    """Yield (scripted ground station, UDP port on 127.0.0.1 the autopilot also sends to) once the
    vehicle is armed and its estimate ready; both processes are stopped on exit. ``speedup``: the SITL's
    pace (1: real time). Below 1 on a machine that cannot fly hale10 at real time: paced at x1 the
    autopilot then misses frames, and the formation departs within a manoeuvre (session 13, a 2-core
    machine shared with other flights: lockstep ran at 0.6x; x1 answered 2109 of 2459 frames and departed
    4.5 s after a 30 deg heading change; x0.5 answered all 4000 and passed). The paced SITL does not wait
    for the autopilot: on a cold numba cache (a fresh checkout or interpreter) the autopilot compiles
    for minutes, answers no frame, the formation departs and wait_ready fails (session 13: twice, silent
    after 0.0 s and after 0.85 s). So a 25 s lockstep flight (the SITL waits for the autopilot; past the
    estimate's readiness at 18 s) runs first and warms the cache (``out/warm-up``; 15-40 s of wall time
    once warm, on a loaded machine)."""
    with FlightProcesses("hale10", out / "warm-up", 25.0, truth_log=False, wait=True):
        pass
    port, = free_udp_ports(1)
    with FlightProcesses("hale10", out / "flight", 900.0, truth_log=False, speedup=speedup, wait=False,
                         extra_autopilot_args=("--gcs", f"udpout:127.0.0.1:{port}")) as fp:
        fp.gcs.wait_heartbeat(120.0)
        fp.gcs.wait_ready(120.0)
        yield fp.gcs, port


def add_speedup_option(parser) -> None:
    """``--speedup X`` (default 1: real time) for :func:`flight_with_gcs_port`."""
    parser.add_argument("--speedup", type=float, default=1.0,
                        help="SITL pace, a multiple of real time (default 1; 0.5 on a machine that cannot keep up)")


class Checks:
    """Named checks: ``run(name, fn)`` records (name, passed, fn's text or the failure)."""

    def __init__(self):
        self.rows: list[tuple[str, bool, str]] = []

    def run(self, name: str, fn) -> None:
        print(f"checking {name} ...", flush=True)
        try:
            self.rows.append((name, True, str(fn())))
        except Exception as exc:  # a WaitTimeout, a failed comparison or the ground station's error
            self.rows.append((name, False, f"{type(exc).__name__}: {exc}"))

    def report(self, where: str) -> int:
        """Print the table and ``where`` the logs are; 0 if every check passed, else 1."""
        width = max((len(r[0]) for r in self.rows), default=0)
        for name, ok, detail in self.rows:
            print(f"{name.ljust(width)}  {'PASS' if ok else 'FAIL'}  {detail}")
        print(where)
        return 0 if self.rows and all(ok for _, ok, _ in self.rows) else 1
