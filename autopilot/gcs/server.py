"""The ground-station services of the vehicle, serviced once per autopilot loop.

:meth:`GroundStationServer.service` reads every pending message of every endpoint
(:mod:`autopilot.gcs.endpoints`), hands it to the service that owns it and sends the answers back to the
ground station that asked:

- HEARTBEAT of a ground station -> the GCS failsafe's clock (:class:`autopilot.modes.ModeManager`);
- PARAM_* -> :mod:`autopilot.gcs.param_protocol`; MISSION_* -> :mod:`autopilot.gcs.mission_protocol`;
- COMMAND_LONG, COMMAND_INT, SET_MODE -> :mod:`autopilot.gcs.commands`;
- MANUAL_CONTROL and RC_CHANNELS_OVERRIDE -> the sticks of MANUAL and FBWA;
- SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED -> GUIDED's target (:mod:`autopilot.gcs.commands`);
- FILE_TRANSFER_PROTOCOL -> an immediate refusal (:mod:`autopilot.gcs.ftp`: no file system).

Then it broadcasts to every ground station the STATUSTEXTs the vehicle queued, MISSION_ITEM_REACHED for
items reached, and the telemetry streams that are due (:mod:`autopilot.gcs.telemetry`). All times are
the vehicle's clock (the SITL's time in lockstep): the heartbeat-loss failsafe counts simulated seconds.

Ground-station work cannot starve the flight loop: reading and answering stop after ``budget_s`` (the
caller gives :data:`BUDGET_FRACTION` of its loop period; what was read and not answered in time is
answered first next time, from a backlog of at most :data:`BACKLOG` messages whose oldest are dropped,
counted ``backlog_dropped``; nothing new is read while a backlog remains), at most
:data:`MAX_STATUSTEXT_PER_SERVICE` STATUSTEXTs go out per call (the rest wait in the vehicle's bounded
queue), the endpoints are read round-robin per peer
with a cap per peer (:mod:`autopilot.gcs.endpoints`: one flooding ground station cannot crowd out
another's heartbeats and commands), and packets of a type no service handles are dropped before they
are decoded (:data:`ACCEPTED_IDS`). The outgoing part (STATUSTEXT, telemetry, heartbeats) always runs.
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path

from autopilot.interface.mavlink import dialect as d

from . import ftp
from .commands import CommandHandler
from .endpoints import GcsLinks
from .mission_protocol import MissionProtocol
from .param_protocol import ParamProtocol
from .signing import Signing
from .telemetry import build
from .tlog import TlogWriter

_PARAM = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}
_MISSION = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
            "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"}
_COMMANDS = {"COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"}
_INPUT = {"MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE", "FILE_TRANSFER_PROTOCOL"}
ACCEPTED_IDS = frozenset(getattr(d, f"MAVLINK_MSG_ID_{name}")
                         for name in ("HEARTBEAT", *_INPUT, *_PARAM, *_MISSION, *_COMMANDS))
"""Message ids the services handle: only these are decoded."""
BUDGET_FRACTION = 0.2
"""Share of the loop period the flight loop gives :meth:`GroundStationServer.service` (at most)."""
BACKLOG = 256
"""Messages read but not answered within the budget, kept for the next service at most."""
MAX_STATUSTEXT_PER_SERVICE = 8
"""STATUSTEXTs sent per service at most (a flood of refused commands cannot flood the ground stations)."""


class GroundStationServer:
    """Endpoints + parameter, mission and command services + telemetry for one :class:`Vehicle`."""

    def __init__(self, vehicle, endpoints, state_dir: Path | None = None, tlog_path=None, signing_key_path=None):
        self.v = vehicle
        state = Path(state_dir) if state_dir else None
        self.signing = Signing.from_files(signing_key_path, state / "signing.json" if state else None)
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        self.links = GcsLinks(endpoints, vehicle.sysid, vehicle.compid, signing=self.signing, tlog=self.tlog,
                              accept_ids=ACCEPTED_IDS)
        self.params = ParamProtocol(vehicle.params, vehicle.sysid, vehicle.compid, state_dir=state,
                                    on_set=self._param_changed)
        p = vehicle.params
        self.missions = MissionProtocol(vehicle.sysid, vehicle.compid, vehicle.mission, state_dir=state,
                                        home_item=vehicle.apm_compat, retry_s=p["MIS_ITEM_TIMEOUT"],
                                        max_retries=int(p["MIS_ITEM_RETRIES"]),
                                        on_mission_changed=vehicle.set_mission,
                                        on_current_changed=vehicle.modes.set_current)
        if self.missions.state_file is not None and self.missions.state_file.is_file():
            # a damaged saved mission is refused with its file and line (MissionError): the vehicle does
            # not start, rather than fly without the mission it was given
            vehicle.set_mission(self.missions.load())
        self.commands = CommandHandler(vehicle, params=self.params, missions=self.missions)
        self.handled = {"param": 0, "mission": 0, "command": 0, "manual": 0, "heartbeat": 0, "other": 0,
                        "backlog_dropped": 0}
        self._backlog: deque = deque()

    def _param_changed(self, name: str, old: float, new: float) -> None:
        if name == "MIS_ITEM_TIMEOUT":
            self.missions.retry_s = float(new)
        elif name == "MIS_ITEM_RETRIES":
            self.missions.max_retries = int(new)

    def describe(self) -> list[str]:
        return [f"{spec} (bound {self.links.address(i)[1]})" for i, spec in enumerate(self.links.specs)]

    def service(self, t_s: float, budget_s: float | None = None, max_datagrams: int | None = None) -> None:
        """:meth:`intake`, then :meth:`outflow` at vehicle time ``t_s`` (s)."""
        self.intake(t_s, budget_s, max_datagrams)
        self.outflow(t_s)

    def intake(self, t_s: float, budget_s: float | None = None, max_datagrams: int | None = None) -> None:
        """Read and answer what is pending at vehicle time ``t_s`` (s): within ``budget_s`` s of wall time
        (the real-time loop), or with no budget (None) every datagram read, at most ``max_datagrams`` per
        socket (None: the endpoints' default), as lockstep does so that what it takes in one loop does not
        depend on the machine's speed."""
        deadline = None if budget_s is None else time.perf_counter() + budget_s
        if not self._backlog:
            if budget_s is None:
                self._backlog.extend(self.links.poll(t_s, **({} if max_datagrams is None else
                                                              {"max_datagrams": max_datagrams})))
            else:
                self._backlog.extend(self.links.poll(t_s, budget_s=budget_s / 2))
        self._answer(t_s, deadline)

    def _answer(self, t_s: float, deadline: float | None) -> None:
        v = self.v
        while self._backlog and (deadline is None or time.perf_counter() < deadline):
            rx = self._backlog.popleft()
            msg = rx.msg
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                if msg.type == d.MAV_TYPE_GCS:
                    v.modes.gcs_heartbeat(t_s)
                self.handled["heartbeat"] += 1
                continue
            if kind in _PARAM:
                replies = self.params.handle(msg, t_s)
                self.handled["param"] += 1
            elif kind in _MISSION:
                replies = self.missions.handle(msg, t_s)
                self.handled["mission"] += 1
            elif kind in _COMMANDS:
                replies = self.commands.handle(msg)
                self.handled["command"] += 1
            elif kind == "FILE_TRANSFER_PROTOCOL":
                replies = ftp.reply(msg, v.sysid, v.compid)
                self.handled["other"] += 1
            elif kind == "MANUAL_CONTROL":
                replies = []
                if msg.target == v.sysid:
                    v.modes.manual_input(msg.x / 1000.0, msg.y / 1000.0, (msg.z - 500.0) / 500.0, msg.r / 1000.0, t_s)
                self.handled["manual"] += 1
            elif kind == "RC_CHANNELS_OVERRIDE":
                replies = []
                if msg.target_system == v.sysid and msg.target_component in (0, v.compid):
                    v.modes.rc_override([getattr(msg, f"chan{k}_raw") for k in range(1, 19)], t_s)
                self.handled["manual"] += 1
            else:
                self.handled["other"] += 1
                continue
            for r in replies:
                self._send_to(rx, r)
        while len(self._backlog) > BACKLOG:
            self._backlog.popleft()
            self.handled["backlog_dropped"] += 1

    def outflow(self, t_s: float) -> None:
        """Send what is due at vehicle time ``t_s`` (s): protocol retries, mission items reached, STATUSTEXTs
        and telemetry."""
        v = self.v
        for r in self.params.tick(t_s) + self.missions.tick(t_s):
            self.links.send(r)
        for seq in v.pop_reached():
            self.links.send(d.MAVLink_mission_item_reached_message(seq))
        for _ in range(min(len(v.events), MAX_STATUSTEXT_PER_SERVICE)):
            sev, text = v.events.popleft()
            self.links.send(v.statustext(sev, text))
        for msg_id in v.telemetry.due(t_s):
            for m in build(msg_id, v):
                self.links.send(m)

    def _send_to(self, rx, msg) -> None:
        """Answers go to the asker; STATUSTEXT to everyone (every ground station shows refusals)."""
        if msg.get_type() == "STATUSTEXT":
            self.links.send(msg)
        else:
            self.links.send_to(rx.endpoint, rx.addr, msg)

    def stats(self) -> dict:
        return {"endpoints": self.links.stats, "handled": dict(self.handled),
                "commands_executed": self.commands.executed, "retransmissions": self.commands.retransmissions}

    def close(self) -> None:
        """Close the endpoints (which also closes the tlog and saves the signing timestamp)."""
        self.links.close()
