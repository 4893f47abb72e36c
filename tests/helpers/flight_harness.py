"""An in-process lockstep flight for ground-station tests: simulator, MAVLink sensor wire, vehicle and
ground-station server in one background thread; the test talks to it over 127.0.0.1 UDP like any GCS.

The thread runs frames as fast as it can (one loop per 10 ms frame of simulated time: lockstep, so
the flight is the same whatever the machine's load); ``stop()`` ends it and joins it with a deadline.
A failure inside the thread is kept in ``error`` and re-raised by ``stop()`` and ``check()``.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from autopilot.gcs.server import GroundStationServer
from autopilot.hal import decode
from autopilot.interface import frames as fr
from autopilot.interface.airframe import load_airframe
from autopilot.interface.mavlink import dialect
from autopilot.params import ParamStore
from autopilot.vehicle import Vehicle
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator
from sitl.models import multibody as mb


class InProcessFlight:
    """hale10 (or another airframe) flying in lockstep with its ground-station endpoints."""

    def __init__(self, gcs_port: int, airframe: str = "hale10", seed: int = 3, state_dir=None, tlog=None,
                 signing_key=None, params: dict | None = None, endpoints=None, max_time_s: float = 3600.0):
        self.af = load_airframe(airframe)
        self.sim = Simulator(self.af, seed=seed)
        store = ParamStore()
        for k, v in (params or {}).items():
            store.set(k, v)
        self.vehicle = Vehicle(self.af, store, state_dir=state_dir)
        self.server = GroundStationServer(self.vehicle, endpoints or [f"udpout:127.0.0.1:{gcs_port}"],
                                          state_dir=state_dir, tlog_path=tlog, signing_key_path=signing_key)
        self.max_time_s = float(max_time_s)
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="in-process-flight", daemon=True)
        self.worst_alt_dev_m = 0.0
        self.altitude0_m = self.sim.home.alt_m - float(self.sim.q[2])
        self._follower = None
        self._lead_s = math.inf

    def follow(self, clock, lead_s: float = 3.0) -> "InProcessFlight":
        """Pace the flight to a reader: step only while the simulated time ``clock()`` (s) that the reader has
        seen is within ``lead_s`` of the plant's. Without it the thread runs free, and a ground station that
        stops reading for a while (between tests, waiting for a lock) falls minutes behind, its socket buffer
        fills and datagrams are lost (a STATUSTEXT in three .ci/run runs, sessions 15-16)."""
        self._follower, self._lead_s = clock, float(lead_s)
        return self

    # ------------------------------------------------------------------ the flight
    def _run(self) -> None:
        tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
        rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        n = self.af.n
        try:
            while not self._stop.is_set() and self.sim.t_s < self.max_time_s:
                if self._follower is not None and self.sim.t_s - self._follower() > self._lead_s:
                    self._stop.wait(0.0005)  # the reader is behind: wait for it (or for stop)
                    continue
                samples = self.sim.sample_sensors()
                wire = b"".join(m.pack(tx) for m in sensor_messages(tx, self.sim, samples))
                self.vehicle.push([s for m in rx.parse_buffer(wire) or [] for s in decode(m, n)])
                commands = self.vehicle.loop(self.sim.t_s)
                self.sim.step(commands)
                self.server.service(self.sim.t_s)
                if not np.all(np.isfinite(self.sim.q)):
                    raise FloatingPointError(f"the plant state went non-finite at {self.sim.t_s:.2f} s")
        except BaseException as exc:  # kept for the test thread
            self.error = exc

    def start(self) -> "InProcessFlight":
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 30.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise TimeoutError("the flight thread did not stop")
        self.server.close()
        self.check()

    def check(self) -> None:
        if self.error is not None:
            raise self.error

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # ------------------------------------------------------------------ ground truth (read by tests)
    def truth(self) -> dict:
        """Altitude above MSL (m), heading (deg, 0..360) of the main aircraft, largest bank difference (deg)."""
        q = self.sim.q.copy()
        e = fr.euler_321(mb.body_attitudes(self.sim.formation, q))
        m = self.af.root_index
        return {"t_s": self.sim.t_s, "alt_m": self.sim.home.alt_m - float(q[2]),
                "heading_deg": float(np.degrees(e[m, 2]) % 360.0),
                "bank_diff_deg": float(np.degrees(np.abs(e[:, 0] - e[m, 0]).max()))}


def flying_with_gcs(state_dir, **flight_kw):
    """Generator for a module fixture: an :class:`InProcessFlight` (``flight_kw``) on a free port with a
    scripted ground station that has seen it ready; yields ``(flight, gcs)``, stops both after."""
    from sitl.jobs.autotest import GroundStation

    from processes import free_ports

    port = free_ports(1)[0]
    gcs = GroundStation(f"udpin:127.0.0.1:{port}", wall_timeout_s=240.0)
    f = InProcessFlight(port, state_dir=state_dir, **flight_kw)
    f.follow(lambda: gcs.sim_time_s).start()
    gcs.alive = lambda: f.alive
    try:
        gcs.wait_heartbeat(60.0)
        gcs.wait_ready(60.0)
        yield f, gcs
    finally:
        gcs.close()
        f.stop()
