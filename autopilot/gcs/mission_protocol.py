"""The MAVLink mission protocol (mavlink.io "Mission Protocol"), socket-free, flight plans only.

:class:`MissionProtocol` holds the vehicle's :class:`autopilot.mission.Mission`. ``handle(msg, t_s)``
takes one incoming message and returns the messages to send; ``tick(t_s)`` returns the
retransmissions and give-ups that are due. Messages addressed to another system or component are
ignored (target 0 accepted); answers are addressed to the sender.

Upload (ground station -> vehicle), all or nothing:

- MISSION_COUNT n starts it: the vehicle requests item 0, 1, ... n-1 with MISSION_REQUEST_INT, each
  after the previous one arrived, and answers the last with MISSION_ACK. Only then, and only if the
  whole mission validates, does the new mission replace the old one (persisted, ``on_mission_changed``
  called, current item reset to 0 = not started). A refused item or mission, a give-up or a cancel
  keeps the old mission untouched.
- No item within ``retry_s``: the request is sent again, up to ``max_retries`` times; then
  MISSION_ACK MAV_MISSION_OPERATION_CANCELLED (and a STATUSTEXT) ends the upload.
- A repeated earlier item (the ground station retried while our request was on its way) is answered
  with the current request again; an item beyond the one requested ends the upload with
  MAV_MISSION_INVALID_SEQUENCE. MISSION_COUNT again from the same sender restarts the upload (a
  ground station repeats it when the first request was lost); from another sender while one runs:
  MAV_MISSION_DENIED. A MISSION_ACK from the uploader cancels the upload (mavlink.io's cancel).
- The last item repeated after the final ACK (the ACK was lost) gets the same ACK again.
- Results: MAV_MISSION_ACCEPTED; NO_SPACE (more than ``max_items``); UNSUPPORTED (command or
  mission_type); UNSUPPORTED_FRAME; INVALID_PARAM1..4 / INVALID_PARAM5_X / 6_Y / PARAM7 (the field
  at fault, see autopilot.mission); INVALID_SEQUENCE; DENIED (busy); OPERATION_CANCELLED (give-up).
  Every refusal also gets a STATUSTEXT (WARNING) with the reason.
- MISSION_COUNT 0 clears the mission (as MISSION_CLEAR_ALL).
- Legacy MISSION_ITEM (float lat/lon) is accepted as ArduPilot does: once a ground station answers
  with MISSION_ITEM, the rest of that upload is requested with the legacy MISSION_REQUEST (answering in
  kind); coordinates are rounded to 1e-7 deg.

Download (vehicle -> ground station): MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT seq
-> MISSION_ITEM_INT, legacy MISSION_REQUEST seq -> MISSION_ITEM (as ArduPilot); a seq out of range ->
MISSION_ACK MAV_MISSION_INVALID_SEQUENCE. The ground station drives it and re-requests what it
lost, so the vehicle keeps no download state and times nothing out; the final MISSION_ACK from the
ground station needs no answer. Downloaded items carry ``current`` = 1 on the current item only.

MISSION_CLEAR_ALL (mission_type MISSION or ALL): the mission is emptied (the home item stays, as in
ArduPilot, when ``home_item``), MISSION_ACK ACCEPTED; DENIED while another sender uploads.

MISSION_SET_CURRENT seq: answered with MISSION_CURRENT (the new current item; on an out-of-range seq
the unchanged one, plus a STATUSTEXT). MAV_CMD_DO_SET_MISSION_CURRENT is the command-protocol
equivalent (MISSION_SET_CURRENT is deprecated in its favour): :meth:`command_set_current` gives its
MAV_RESULT (FAILED out of range, as common.xml says) and the MISSION_CURRENT to emit.

Geofence and rally plans (mission_type FENCE / RALLY) are not supported: MISSION_COUNT,
MISSION_REQUEST_LIST, MISSION_CLEAR_ALL and item requests of those types are answered with
MISSION_ACK MAV_MISSION_UNSUPPORTED (of the same mission_type).

The owner emits MISSION_CURRENT periodically (:meth:`mission_current_message`) and
MISSION_ITEM_REACHED when navigation reaches an item (:meth:`item_reached_message`).

Persistence (optional): with ``state_dir`` the mission is written atomically to
``<state_dir>/mission.waypoints`` (QGC WPL 110) on every change; :meth:`load` reads it back.
MAV_CMD_PREFLIGHT_STORAGE param2 maps to :meth:`storage_command`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from autopilot.interface.mavlink import dialect as d
from autopilot.mission import Mission, MissionError, MissionItem, validate_item

from .param_protocol import addressed_to, statustext

MISSION_FILE = "mission.waypoints"
"""Name of the mission state file in the state folder."""

RETRY_S = 1.5
"""Default wait for an item before the request is repeated (QGroundControl's and MAVSDK's timeout)."""
MAX_RETRIES = 5
"""Default repeats of a request before the upload is given up."""
MAX_ITEMS = 1000
"""Default largest mission."""
ACK_REPEAT_S = 10.0
"""How long the final ACK of an upload is repeated for a repeated last item."""

_MISSION = d.MAV_MISSION_TYPE_MISSION


@dataclass
class _Upload:
    sysid: int
    compid: int
    count: int
    items: list = field(default_factory=list)
    request_t: float = 0.0
    retries: int = 0
    legacy: bool = False

    @property
    def next_seq(self) -> int:
        return len(self.items)


def _result_name(result: int) -> str:
    entry = d.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name.replace("MAV_MISSION_", "") if entry is not None else str(result)


class MissionProtocol:
    """Mission protocol server for one component.

    ``sysid``/``compid``: this vehicle's ids. ``mission``: the initial mission (default empty).
    ``state_dir``: folder for ``mission.waypoints`` (None: not persisted). ``home_item``: item 0 is
    home (ArduPilot convention; see autopilot.mission). ``speed_range_m_s``: accepted DO_CHANGE_SPEED
    airspeeds. ``check_item(item)``: the owner's further checks of an uploaded or loaded item (e.g.
    altitude limits; raise MissionError with the MAV_MISSION_RESULT). ``on_mission_changed(mission)``:
    after an upload, a clear or a load replaced the mission. ``on_current_changed(seq)``: after a
    ground station changed the current item. ``retry_s``/``max_retries`` may be changed at any time
    (parameters MIS_ITEM_TIMEOUT, MIS_ITEM_RETRIES)."""

    def __init__(self, sysid: int, compid: int, mission: Mission | None = None, state_dir=None, *,
                 home_item: bool = True, max_items: int = MAX_ITEMS, retry_s: float = RETRY_S,
                 max_retries: int = MAX_RETRIES, speed_range_m_s: tuple[float, float] | None = None,
                 check_item: Callable[[MissionItem], None] | None = None,
                 on_mission_changed: Callable[[Mission], None] | None = None,
                 on_current_changed: Callable[[int], None] | None = None):
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.home_item = home_item
        self.speed_range_m_s = speed_range_m_s
        self.mission = mission if mission is not None else Mission((), 0, home_item, speed_range_m_s)
        self.state_dir = Path(state_dir) if state_dir is not None else None
        self.max_items = int(max_items)
        self.retry_s = float(retry_s)
        self.max_retries = int(max_retries)
        self.check_item = check_item
        self.on_mission_changed = on_mission_changed
        self.on_current_changed = on_current_changed
        self._upload: _Upload | None = None
        self._last_ack: tuple | None = None   # (sysid, compid, last seq, result, t_s)

    # -- state ---------------------------------------------------------------------------------
    @property
    def uploading(self) -> bool:
        return self._upload is not None

    @property
    def state_file(self) -> Path | None:
        return self.state_dir / MISSION_FILE if self.state_dir is not None else None

    # -- builders ------------------------------------------------------------------------------
    def mission_current_message(self, mission_state: int | None = None, mission_mode: int = 0):
        """MISSION_CURRENT: the current seq, ``total`` without the home item (65535: no mission), the
        state (default NO_MISSION or NOT_STARTED; the owner passes ACTIVE/PAUSED/COMPLETE) and
        ``mission_mode`` (1 if the vehicle is in its mission mode)."""
        m = self.mission
        if mission_state is None:
            mission_state = d.MISSION_STATE_NOT_STARTED if m.flyable else d.MISSION_STATE_NO_MISSION
        return d.MAVLink_mission_current_message(m.current, m.total, mission_state, mission_mode)

    @staticmethod
    def item_reached_message(seq: int):
        """MISSION_ITEM_REACHED of item ``seq`` (sent once when navigation reaches it)."""
        return d.MAVLink_mission_item_reached_message(int(seq))

    def _ack(self, sysid: int, compid: int, result: int, mission_type: int = _MISSION):
        return d.MAVLink_mission_ack_message(sysid, compid, result, mission_type)

    def _refuse(self, sysid: int, compid: int, result: int, reason: str, mission_type: int = _MISSION) -> list:
        return [self._ack(sysid, compid, result, mission_type)] + statustext(d.MAV_SEVERITY_WARNING, reason)

    def _request(self, up: _Upload):
        cls = d.MAVLink_mission_request_message if up.legacy else d.MAVLink_mission_request_int_message
        return cls(up.sysid, up.compid, up.next_seq, _MISSION)

    # -- the state machine ---------------------------------------------------------------------
    def handle(self, msg, t_s: float) -> list:
        """Messages to send in answer to ``msg`` (received at ``t_s``, s)."""
        kind = msg.get_type()
        handler = self._HANDLERS.get(kind)
        if handler is None or not addressed_to(msg, self.sysid, self.compid):
            return []
        return handler(self, msg, msg.get_srcSystem(), msg.get_srcComponent(), float(t_s))

    def tick(self, t_s: float) -> list:
        """Re-request a missing item, or give the upload up after ``max_retries`` repeats."""
        up = self._upload
        if up is None or t_s - up.request_t < self.retry_s:
            return []
        if up.retries >= self.max_retries:
            self._upload = None
            return self._refuse(up.sysid, up.compid, d.MAV_MISSION_OPERATION_CANCELLED,
                                f"mission upload given up: no item {up.next_seq} "
                                f"after {up.retries + 1} requests; mission unchanged")
        up.retries += 1
        up.request_t = t_s
        return [self._request(up)]

    def _on_count(self, msg, sysid, compid, t_s) -> list:
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype != _MISSION:
            return self._refuse(sysid, compid, d.MAV_MISSION_UNSUPPORTED,
                                f"mission type {mtype} (fence/rally) not supported", mtype)
        up = self._upload
        if up is not None and (up.sysid, up.compid) != (sysid, compid):
            return self._refuse(sysid, compid, d.MAV_MISSION_DENIED,
                                f"mission upload from {up.sysid}/{up.compid} in progress")
        self._upload = None
        count = int(msg.count)
        if count == 0:
            return self._clear(sysid, compid, _MISSION)
        if count > self.max_items:
            return self._refuse(sysid, compid, d.MAV_MISSION_NO_SPACE,
                                f"mission of {count} items: at most {self.max_items}")
        self._upload = _Upload(sysid, compid, count, request_t=t_s)
        self._last_ack = None
        return [self._request(self._upload)]

    def _on_item(self, msg, sysid, compid, t_s) -> list:
        legacy = msg.get_type() == "MISSION_ITEM"
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        seq = int(msg.seq)
        up = self._upload
        if up is None or (up.sysid, up.compid) != (sysid, compid):
            last = self._last_ack
            if (last is not None and last[:3] == (sysid, compid, seq) and t_s - last[4] <= ACK_REPEAT_S):
                return [self._ack(sysid, compid, last[3])]
            if up is not None:
                return []   # an item from another sender while an upload runs: not ours to answer
            if msg.current in (2, 3):
                return self._refuse(sysid, compid, d.MAV_MISSION_UNSUPPORTED,
                                    "guided mission item not supported: use DO_REPOSITION", mtype)
            return self._refuse(sysid, compid, d.MAV_MISSION_ERROR,
                                f"mission item {seq} without an upload (send MISSION_COUNT first)", mtype)
        if mtype != _MISSION:
            self._upload = None
            return self._refuse(sysid, compid, d.MAV_MISSION_UNSUPPORTED,
                                f"item {seq} of mission type {mtype} in a flight-plan upload", mtype)
        if seq < up.next_seq:
            up.request_t = t_s
            return [self._request(up)]
        if seq > up.next_seq:
            self._upload = None
            return self._refuse(sysid, compid, d.MAV_MISSION_INVALID_SEQUENCE,
                                f"mission item {seq} received, {up.next_seq} requested; mission unchanged")
        if legacy:
            up.legacy = True
        try:
            item = MissionItem.from_message(msg)
            validate_item(item, self.speed_range_m_s)
            if self.check_item is not None:
                self.check_item(item)
        except MissionError as exc:
            self._upload = None
            return self._refuse(sysid, compid, exc.result, str(exc))
        up.items.append(item)
        up.retries = 0
        up.request_t = t_s
        if up.next_seq < up.count:
            return [self._request(up)]
        self._upload = None
        try:
            mission = Mission(up.items, 0, self.home_item, self.speed_range_m_s)
        except MissionError as exc:
            self._last_ack = (sysid, compid, seq, exc.result, t_s)
            return self._refuse(sysid, compid, exc.result, f"{exc}; mission unchanged")
        self._last_ack = (sysid, compid, seq, d.MAV_MISSION_ACCEPTED, t_s)
        return [self._ack(sysid, compid, d.MAV_MISSION_ACCEPTED)] + self._replace(mission)

    def _on_ack(self, msg, sysid, compid, t_s) -> list:
        up = self._upload
        if up is not None and (up.sysid, up.compid) == (sysid, compid):
            self._upload = None   # the ground station cancelled its upload; the old mission stays
        return []                 # else: the end of a download, nothing to answer

    def _on_request_list(self, msg, sysid, compid, t_s) -> list:
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype != _MISSION:
            return self._refuse(sysid, compid, d.MAV_MISSION_UNSUPPORTED,
                                f"mission type {mtype} (fence/rally) not supported", mtype)
        return [d.MAVLink_mission_count_message(sysid, compid, len(self.mission), _MISSION)]

    def _on_request(self, msg, sysid, compid, t_s) -> list:
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype != _MISSION:
            return self._refuse(sysid, compid, d.MAV_MISSION_UNSUPPORTED,
                                f"mission type {mtype} (fence/rally) not supported", mtype)
        seq = int(msg.seq)
        if not 0 <= seq < len(self.mission):
            return self._refuse(sysid, compid, d.MAV_MISSION_INVALID_SEQUENCE,
                                f"no mission item {seq} (mission has {len(self.mission)})")
        item = self.mission[seq]
        current = 1 if seq == self.mission.current else 0
        if msg.get_type() == "MISSION_REQUEST":
            return [item.to_item(sysid, compid, current)]
        return [item.to_item_int(sysid, compid, current)]

    def _on_clear(self, msg, sysid, compid, t_s) -> list:
        mtype = int(getattr(msg, "mission_type", 0) or 0)
        if mtype not in (_MISSION, d.MAV_MISSION_TYPE_ALL):
            return self._refuse(sysid, compid, d.MAV_MISSION_UNSUPPORTED,
                                f"mission type {mtype} (fence/rally) not supported", mtype)
        up = self._upload
        if up is not None and (up.sysid, up.compid) != (sysid, compid):
            return self._refuse(sysid, compid, d.MAV_MISSION_DENIED,
                                f"mission upload from {up.sysid}/{up.compid} in progress", mtype)
        self._upload = None
        return self._clear(sysid, compid, mtype)

    def _on_set_current(self, msg, sysid, compid, t_s) -> list:
        return self.set_current(int(msg.seq))[1]

    _HANDLERS = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_ACK": _on_ack,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_CLEAR_ALL": _on_clear,
        "MISSION_SET_CURRENT": _on_set_current,
    }

    # -- changes -------------------------------------------------------------------------------
    def _empty(self) -> Mission:
        keep = self.mission.items[:1] if self.home_item else ()
        return Mission(keep, 0, self.home_item, self.speed_range_m_s)

    def _clear(self, sysid, compid, mtype) -> list:
        return [self._ack(sysid, compid, d.MAV_MISSION_ACCEPTED, mtype)] + self._replace(self._empty())

    def _replace(self, mission: Mission) -> list:
        """Install a validated mission: persist, notify. Messages: a STATUSTEXT if not saved."""
        self.mission = mission
        out = []
        if self.state_dir is not None:
            try:
                self.save()
            except OSError as exc:
                out = statustext(d.MAV_SEVERITY_ERROR, f"mission not saved: {exc.strerror or exc}")
        if self.on_mission_changed is not None:
            self.on_mission_changed(mission)
        return out

    def set_current(self, seq: int, notify: bool = True) -> tuple[bool, list]:
        """Make ``seq`` the current item: (done, [MISSION_CURRENT] (+ STATUSTEXT if refused)).

        ``notify``: call ``on_current_changed`` (False when the owner's navigation advances)."""
        try:
            self.mission.set_current(seq)
        except MissionError as exc:
            return False, [self.mission_current_message()] + statustext(
                d.MAV_SEVERITY_WARNING, f"set current refused: {exc}")
        if notify and self.on_current_changed is not None:
            self.on_current_changed(self.mission.current)
        return True, [self.mission_current_message()]

    def command_set_current(self, param1: float, param2: float = 0.0) -> tuple[int, list]:
        """MAV_CMD_DO_SET_MISSION_CURRENT: (MAV_RESULT, messages). param1 seq (-1: keep the current
        item), param2 1: reset the mission (the owner resets jump counters and a completed state; here
        only the seq). FAILED if out of range or not an integer; always emits MISSION_CURRENT."""
        if not math.isfinite(param1) or param1 != round(param1):
            return d.MAV_RESULT_FAILED, [self.mission_current_message()] + statustext(
                d.MAV_SEVERITY_WARNING, f"set current refused: item {param1!r}")
        seq = int(param1)
        if seq == -1:
            if not self.mission.flyable:
                return d.MAV_RESULT_FAILED, [self.mission_current_message()] + statustext(
                    d.MAV_SEVERITY_WARNING, "set current refused: no mission")
            return d.MAV_RESULT_ACCEPTED, [self.mission_current_message()]
        done, out = self.set_current(seq)
        return (d.MAV_RESULT_ACCEPTED if done else d.MAV_RESULT_FAILED), out

    # -- storage -------------------------------------------------------------------------------
    def save(self) -> None:
        """Write the mission to ``<state_dir>/mission.waypoints`` (atomically)."""
        if self.state_dir is None:
            raise OSError("no state folder to save the mission in")
        self.mission.write_wpl(self.state_file)

    def load(self) -> Mission:
        """Replace the mission by the saved one (MissionError naming the file, line and reason: the
        mission is then unchanged). A missing file is an empty mission."""
        if self.state_dir is None:
            raise MissionError("no state folder to load the mission from")
        if not self.state_file.exists():
            mission = Mission((), 0, self.home_item, self.speed_range_m_s)
        else:
            mission = self._read(self.state_file)
        self._upload = None
        self.mission = mission
        if self.on_mission_changed is not None:
            self.on_mission_changed(mission)
        return mission

    def load_file(self, path) -> Mission:
        """Replace the mission by a WPL file (e.g. from params/missions); persisted if ``state_dir``."""
        mission = self._read(path)
        self._upload = None
        self._replace(mission)
        return mission

    def _read(self, path) -> Mission:
        mission = Mission.read_wpl(path, self.home_item, self.speed_range_m_s)
        if self.check_item is not None:
            for item in mission:
                try:
                    self.check_item(item)
                except MissionError as exc:
                    raise MissionError(f"{path}: item {item.seq}: {exc}", exc.result, item.seq) from None
        return mission

    def storage_command(self, action: float) -> tuple[int, list]:
        """MAV_CMD_PREFLIGHT_STORAGE param2 (PREFLIGHT_STORAGE_MISSION_ACTION): (MAV_RESULT, messages).
        0 read the state file, 1 write it, 2 clear the mission."""
        if not math.isfinite(action) or action != round(action):
            return d.MAV_RESULT_DENIED, statustext(d.MAV_SEVERITY_WARNING, f"storage action {action!r} invalid")
        action = int(action)
        try:
            if action == d.MISSION_READ_PERSISTENT:
                m = self.load()
                return d.MAV_RESULT_ACCEPTED, statustext(d.MAV_SEVERITY_INFO, f"mission loaded ({len(m)} items)")
            if action == d.MISSION_WRITE_PERSISTENT:
                self.save()
                return d.MAV_RESULT_ACCEPTED, statustext(d.MAV_SEVERITY_INFO, "mission saved")
            if action == d.MISSION_RESET_DEFAULT:
                self._upload = None
                return d.MAV_RESULT_ACCEPTED, self._replace(self._empty())
        except (MissionError, OSError) as exc:
            return d.MAV_RESULT_FAILED, statustext(d.MAV_SEVERITY_ERROR, str(exc))
        return d.MAV_RESULT_UNSUPPORTED, statustext(d.MAV_SEVERITY_WARNING,
                                                    f"mission storage action {action} unsupported")
