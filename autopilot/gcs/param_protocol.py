"""The MAVLink parameter protocol (mavlink.io "Parameter Protocol"), socket-free.

:class:`ParamProtocol` serves an :class:`autopilot.params.ParamStore`: ``handle(msg, t_s)`` takes one
incoming message and returns the messages to send; ``tick(t_s)`` returns what is due without one
(the rest of a paced parameter list). Messages addressed to another system or component are ignored
(target 0 is a broadcast and accepted). PARAM_VALUE has no target (the protocol broadcasts it); the
STATUSTEXT and PARAM_ERROR that explain a refusal go to every ground station as well (STATUSTEXT
has no target; PARAM_ERROR is addressed to the requester).

Behaviour:

- PARAM_REQUEST_LIST: every parameter as PARAM_VALUE, in ``DEFINITIONS`` order (``param_index`` =
  position there, ``param_count`` = their number), with its type as ArduPilot announces it: an integer
  parameter MAV_PARAM_TYPE_INT32, the others REAL32 (``ParamDef.mav_type``). The value field is the
  value float-cast (3 is sent as 3.0, not as the bytes of the int32), as ArduPilot sends it and as
  MAVSDK reads an ArduPilot vehicle; pymavlink and MAVProxy read the float. Names of 16 characters
  fill the field without a NUL, as the protocol says. A new request restarts the list. ``burst`` > 0 paces the list: that
  many per ``handle``/``tick`` call (0: all at once).
- PARAM_REQUEST_READ: ``param_index`` >= 0 reads by index, -1 (any negative) by name. Either way the
  answer carries the real index. An unknown name or index gets no PARAM_VALUE (there is no value to
  send) but a STATUSTEXT (WARNING) saying so (and a PARAM_ERROR DOES_NOT_EXIST if ``param_error``).
- PARAM_SET: the value (a float32 on the wire, read back as the shortest decimal with the same
  float32, so "0.2" is stored as 0.2) is checked by ``ParamStore.check`` and by the owner's
  ``validate(name, value)`` hook (which may raise ParamError, e.g. "not while armed"). Accepted:
  stored, the state file saved (atomically), ``on_set(name, old, new)`` called, PARAM_VALUE with the
  new value (stored through ``ParamStore.set``). Refused (out of range, non-finite, a fraction for an
  integer parameter, a read-only parameter, vetoed):
  nothing changes, PARAM_VALUE with the OLD value (so the ground station sees that the write failed,
  as QGroundControl and MAVProxy check) and a STATUSTEXT (WARNING) with the reason. An unknown name:
  STATUSTEXT only (older ground stations then time out, as they do with ArduPilot). A failed save
  keeps the new value in memory and reports a STATUSTEXT (ERROR). The ``param_type`` a ground
  station sends is not used: the value field is read as a float, as ArduPilot does, so a set with
  the announced INT32 type and one with REAL32 (older ground stations) give the same value.

PARAM_ERROR (new in common.xml) is off by default (``param_error=False``): ground stations whose
dialect lacks it count it as a bad packet.

Storage (MAV_CMD_PREFLIGHT_STORAGE param1, :meth:`ParamProtocol.storage_command`): 0 load the state
file, 1 save it, 2 (and 4) reset to the defaults; :meth:`save`, :meth:`load`, :meth:`reset_defaults`
are the same for the owner. The state file is ``<state_dir>/params.parm`` (MAVProxy/Mission Planner
``.parm`` format).
"""

from __future__ import annotations

import itertools
import math
import struct
from pathlib import Path
from typing import Callable

from autopilot.interface.mavlink import dialect as d
from autopilot.params import BY_NAME, DEFINITIONS, ParamError, ParamStore

PARAMS_FILE = "params.parm"
"""Name of the parameter state file in the state folder."""

STATUSTEXT_LEN = 50
"""Characters in one STATUSTEXT (longer texts are sent in chunks, MAVLink 2 ``id``/``chunk_seq``)."""

_chunk_ids = itertools.count(1)


def statustext(severity: int, text: str) -> list:
    """STATUSTEXT message(s) for ``text``: one if it fits 50 characters, else MAVLink 2 chunks sharing a
    non-zero ``id`` (the last one shorter than 50 characters, an empty one if needed)."""
    raw = text.encode("ascii", errors="replace")
    if len(raw) <= STATUSTEXT_LEN:
        return [d.MAVLink_statustext_message(severity, raw)]
    chunk_id = next(_chunk_ids) % 65535 + 1
    chunks = [raw[i:i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    return [d.MAVLink_statustext_message(severity, c, chunk_id, k) for k, c in enumerate(chunks)]


def addressed_to(msg, sysid: int, compid: int) -> bool:
    """True if ``msg`` (with target_system/target_component) is for this component (0: broadcast)."""
    ts = getattr(msg, "target_system", 0)
    tc = getattr(msg, "target_component", 0)
    return ts in (0, sysid) and tc in (0, compid)


def param_name(field) -> str:
    """A param_id field (str or bytes, NUL-padded or a full 16 characters) as a name."""
    if isinstance(field, (bytes, bytearray)):
        field = bytes(field).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(field).split("\x00", 1)[0]


def from_float32(v: float) -> float:
    """The shortest decimal with the same float32 as ``v`` (the value a ground station typed)."""
    v = float(v)
    if not math.isfinite(v):
        return v
    try:
        target = struct.pack("<f", v)
    except OverflowError:
        return v
    for digits in range(1, 10):
        c = float(f"{v:.{digits}g}")
        try:
            if struct.pack("<f", c) == target:
                return c
        except OverflowError:
            continue
    return v


class ParamProtocol:
    """Parameter protocol server for one component.

    ``store``: the parameters; ``sysid``/``compid``: this vehicle's ids; ``state_dir``: folder of the
    state file (None: no file; ``save``/``load`` then refuse). ``save``: replaces the default saver
    (``store.save_parm(<state_dir>/params.parm)``), called with no arguments after each accepted
    change if ``autosave``. ``validate(name, value)``: may raise ParamError to refuse a value.
    ``on_set(name, old, new)``: called after a value changed (PARAM_SET, load, defaults)."""

    def __init__(self, store: ParamStore, sysid: int, compid: int, state_dir=None, *,
                 save: Callable[[], None] | None = None,
                 validate: Callable[[str, float], None] | None = None,
                 on_set: Callable[[str, float, float], None] | None = None,
                 autosave: bool = True, burst: int = 0, param_error: bool = False):
        self.store = store
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.state_dir = Path(state_dir) if state_dir is not None else None
        self._saver = save
        self.validate = validate
        self.on_set = on_set
        self.autosave = autosave
        self.burst = int(burst)
        self.param_error = param_error
        self.names = [p.name for p in DEFINITIONS]
        self.index = {n: i for i, n in enumerate(self.names)}
        self._queue: list[int] = []

    # -- messages ------------------------------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.names)

    @property
    def state_file(self) -> Path | None:
        return self.state_dir / PARAMS_FILE if self.state_dir is not None else None

    def value_message(self, name: str):
        """PARAM_VALUE of parameter ``name`` (its type, the value float-cast, its index, the count)."""
        return d.MAVLink_param_value_message(name.encode("ascii"), float(self.store[name]),
                                             BY_NAME[name].mav_type, self.count, self.index[name])

    def _error(self, msg, name: str, index: int, code: int) -> list:
        if not self.param_error:
            return []
        return [d.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                              name.encode("ascii", errors="replace")[:16], index, code)]

    # -- the state machine ---------------------------------------------------------------------
    def handle(self, msg, t_s: float) -> list:
        """Messages to send in answer to ``msg`` (received at ``t_s``, s)."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return []
        if not addressed_to(msg, self.sysid, self.compid):
            return []
        if kind == "PARAM_REQUEST_LIST":
            self._queue = list(range(self.count))
            return self._drain()
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        return self._set_from(msg)

    def tick(self, t_s: float) -> list:
        """The next part of a paced parameter list (nothing else is timed)."""
        return self._drain()

    def _drain(self) -> list:
        n = len(self._queue) if self.burst <= 0 else min(self.burst, len(self._queue))
        out = [self.value_message(self.names[i]) for i in self._queue[:n]]
        del self._queue[:n]
        return out

    def _read(self, msg) -> list:
        index = int(msg.param_index)
        if index >= 0:
            if index < self.count:
                return [self.value_message(self.names[index])]
            return (statustext(d.MAV_SEVERITY_WARNING, f"no parameter index {index} (count {self.count})")
                    + self._error(msg, "", index, d.MAV_PARAM_ERROR_DOES_NOT_EXIST))
        name = param_name(msg.param_id)
        if name in self.index:
            return [self.value_message(name)]
        return (statustext(d.MAV_SEVERITY_WARNING, f"unknown parameter {name!r}")
                + self._error(msg, name, -1, d.MAV_PARAM_ERROR_DOES_NOT_EXIST))

    def _set_from(self, msg) -> list:
        name = param_name(msg.param_id)
        if name not in self.index:
            return (statustext(d.MAV_SEVERITY_WARNING, f"unknown parameter {name!r}")
                    + self._error(msg, name, -1, d.MAV_PARAM_ERROR_DOES_NOT_EXIST))
        out, error = self.set(name, from_float32(msg.param_value))
        if error is not None:
            out += self._error(msg, name, self.index[name], d.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        return out

    # -- changes -------------------------------------------------------------------------------
    def set(self, name: str, value) -> tuple[list, str | None]:
        """Set one parameter as PARAM_SET does: (messages to send, reason if refused else None).

        Refused: nothing changes, PARAM_VALUE with the old value and a STATUSTEXT with the reason."""
        if name not in self.index:
            reason = f"unknown parameter {name!r}"
            return statustext(d.MAV_SEVERITY_WARNING, reason), reason
        old = self.store[name]
        try:
            new = self.store.check(name, value)
            if self.validate is not None and new != old:
                self.validate(name, new)
            if new != old:
                self.store.set(name, new)
        except ParamError as exc:
            reason = str(exc)
            return [self.value_message(name)] + statustext(d.MAV_SEVERITY_WARNING, f"refused {reason}"), reason
        out = []
        if new != old:
            out += self._autosave()
            if self.on_set is not None:
                self.on_set(name, old, new)
        return [self.value_message(name)] + out, None

    def _autosave(self) -> list:
        if not self.autosave or (self._saver is None and self.state_dir is None):
            return []
        try:
            self.save()
        except (OSError, ParamError) as exc:
            return statustext(d.MAV_SEVERITY_ERROR, f"parameters not saved: {exc}")
        return []

    def _apply(self, values: dict[str, float]) -> list:
        """Apply checked values (vetoes first: all or nothing); PARAM_VALUE of each changed one."""
        changed = {n: v for n, v in values.items() if self.store[n] != v}
        if self.validate is not None:
            for n, v in changed.items():
                self.validate(n, v)
        old = {n: self.store[n] for n in changed}
        for n, v in changed.items():
            self.store.set(n, v)
        if self.on_set is not None:
            for n, v in changed.items():
                self.on_set(n, old[n], v)
        return [self.value_message(n) for n in self.names if n in changed]

    # -- storage -------------------------------------------------------------------------------
    def save(self) -> None:
        """Write every parameter to the state file (atomically); ParamError without a state folder."""
        if self._saver is not None:
            self._saver()
            return
        if self.state_dir is None:
            raise ParamError("no state folder to save the parameters in")
        self.store.save_parm(self.state_file)

    def load(self) -> list:
        """Load the state file (checked as a whole first: a bad file changes nothing, ParamError with
        the file, line and reason). Returns PARAM_VALUE of every parameter that changed (the protocol
        announces changes); the owner sends them."""
        if self.state_dir is None:
            raise ParamError("no state folder to load the parameters from")
        return self._apply(self.store.read_parm(self.state_file))

    def reset_defaults(self) -> list:
        """Every parameter to its default (saved if ``autosave``); PARAM_VALUE of the changed ones."""
        out = self._apply({p.name: float(p.default) for p in DEFINITIONS})
        return out + (self._autosave() if out else [])

    def storage_command(self, action: float) -> tuple[int, list]:
        """MAV_CMD_PREFLIGHT_STORAGE param1 (PREFLIGHT_STORAGE_PARAMETER_ACTION): (MAV_RESULT, messages).

        0 READ: load the state file; 1 WRITE: save it; 2 RESET_FACTORY_DEFAULT and 4 RESET_ALL_DEFAULT:
        defaults; 3 (sensor calibration: none here) and others: UNSUPPORTED."""
        if not math.isfinite(action) or action != round(action):
            return d.MAV_RESULT_DENIED, statustext(d.MAV_SEVERITY_WARNING, f"storage action {action!r} invalid")
        action = int(action)
        try:
            if action == d.PARAM_READ_PERSISTENT:
                out = self.load()
                return d.MAV_RESULT_ACCEPTED, out + statustext(
                    d.MAV_SEVERITY_INFO, f"parameters loaded ({len(out)} changed)")
            if action == d.PARAM_WRITE_PERSISTENT:
                self.save()
                return d.MAV_RESULT_ACCEPTED, statustext(d.MAV_SEVERITY_INFO, "parameters saved")
            if action in (d.PARAM_RESET_FACTORY_DEFAULT, d.PARAM_RESET_ALL_DEFAULT):
                return d.MAV_RESULT_ACCEPTED, self.reset_defaults() + statustext(
                    d.MAV_SEVERITY_INFO, "parameters reset to defaults")
        except (ParamError, OSError) as exc:
            return d.MAV_RESULT_FAILED, statustext(d.MAV_SEVERITY_ERROR, str(exc))
        return d.MAV_RESULT_UNSUPPORTED, statustext(d.MAV_SEVERITY_WARNING,
                                                    f"parameter storage action {action} unsupported")
