"""Lockstep breakpoints for a scripted ground station: the SITL held at a simulation time while the script
sends its commands, so that they land on the same frame whatever the wall-clock timing.

In lockstep a ground station that waits until telemetry shows the time of its next command and then sends
it lands on whichever frame the autopilot is at when the datagram arrives: a loaded machine, a resend or a
slow telemetry read moves it by frames, and two flights with the same seed differ from there on. With a
hold (MBA_SIM_EVENT_TYPE_HOLD on the SITL's control port, :class:`sitl.executive.process.ControlChannel`)
the SITL stops before the first frame at or after the hold's time and says so; the autopilot, waiting for
that frame, still answers its ground stations; what the script sends then is taken before the held frame's
loop (:func:`autopilot.process._lockstep_loop`); the release lets the SITL go on.

``holds = SitlHolds(control_port, link_token)``; ``holds.request(t_s)`` for every command time while the
simulation is still before it; then, per command, ``with holds.held(t_s, gcs): ...send...``.
"""

from __future__ import annotations

import contextlib
import socket
import time

from autopilot.interface.link import HOST
from autopilot.interface.mavlink import dialect as d


class HoldTimeout(AssertionError):
    """The SITL did not reach (or acknowledge) a hold in time, or it ended first."""


class SitlHolds:
    """Holds on the SITL's control port ``port`` (127.0.0.1), events carrying ``token`` (the run's link
    token; 0 for a SITL without a key)."""

    def __init__(self, port: int, token: int = 0):
        self.port, self.token = int(port), int(token)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.sock.setblocking(False)
        self.mav = d.MAVLink(None, srcSystem=255, srcComponent=d.MAV_COMP_ID_MISSIONPLANNER)
        self.mav.robust_parsing = True
        self.held_at_s: list[float] = []
        """Simulation times (s) of the frames the SITL was held before, in order."""

    @property
    def ack_port(self) -> int:
        """The 127.0.0.1 port the SITL acknowledges holds to (``mba sitl --hold T@PORT``)."""
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.sock.close()

    def _send(self, event: int, t_s: float) -> None:
        m = self.mav.mba_sim_event_encode(int(round(t_s * 1e6)), event, 0, 0, [0.0] * 4, self.token)
        self.sock.sendto(m.pack(self.mav), (HOST, self.port))

    def request(self, t_s: float) -> None:
        """Ask the SITL to hold before the first frame at or after ``t_s`` (s of simulation time)."""
        self._send(d.MBA_SIM_EVENT_TYPE_HOLD, t_s)

    def release(self) -> None:
        self._send(d.MBA_SIM_EVENT_TYPE_RELEASE, 0.0)

    def wait_held(self, t_s: float, gcs, timeout_s: float = 120.0) -> float:
        """Wait (wall ``timeout_s``) until the SITL says it is held at a frame at or after ``t_s``, pumping
        ``gcs`` (a :class:`sitl.jobs.autotest.GroundStation`) meanwhile and draining its telemetry once held
        (its last messages are then those of the frame before the hold); returns the held frame's time (s)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                if not gcs.alive():
                    raise HoldTimeout(f"the simulation ended before the hold at {t_s:g} s") from None
                gcs.pump(0.01)
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "MBA_SIM_EVENT" and m.event == d.MBA_SIM_EVENT_TYPE_HOLD \
                        and m.start_time_usec / 1e6 >= t_s - 1e-6:
                    held = m.start_time_usec / 1e6
                    self.held_at_s.append(held)
                    while gcs.pump(0.02) is not None:  # what was sent before the hold
                        pass
                    return held
        raise HoldTimeout(f"the SITL did not hold at {t_s:g} s within {timeout_s:g} s wall")

    @contextlib.contextmanager
    def held(self, t_s: float, gcs, timeout_s: float = 120.0):
        """The SITL held at ``t_s`` (s) for the block (it yields the held frame's time), released after it."""
        held = self.wait_held(t_s, gcs, timeout_s)
        try:
            yield held
        finally:
            self.release()
