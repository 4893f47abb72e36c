"""Missions: items as MISSION_ITEM_INT carries them, validation with reasons, QGC WPL 110 files.

A :class:`MissionItem` holds the fields of MISSION_ITEM_INT: latitude and longitude ``x``/``y`` in
degrees x 1e7 (int) for the global frames, altitude ``z`` in m. A :class:`Mission` is a validated,
immutable sequence of items with ``seq`` = list index, plus the index of the current item; it is never
half-built: the constructor refuses the whole mission (:class:`MissionError` with the item, the reason
and the MAV_MISSION_RESULT a ground station is answered with).

Supported commands (anything else is refused with MAV_MISSION_UNSUPPORTED):

=====================  ====================================================================
NAV_WAYPOINT (16)      p1 hold s (>= 0), p2 acceptance radius m (>= 0; 0: WP_RADIUS),
                       p3 pass radius and p4 yaw ignored; x/y/z position
NAV_LOITER_UNLIM (17)  p3 radius m (0: LOITER_RAD; < 0 counter-clockwise); x/y/z
NAV_LOITER_TURNS (18)  p1 turns (> 0), p3 radius m as above; x/y/z
NAV_LOITER_TIME (19)   p1 time s (>= 0), p3 radius m as above; x/y/z
NAV_RETURN_TO_LAUNCH   no parameters
(20)
DO_CHANGE_SPEED (178)  p1 speed type 0 airspeed / 1 ground speed, p2 m/s (> 0; -1 no change,
                       -2 default), p3 throttle ignored
DO_JUMP (177)          p1 target seq (an existing item, not the jump itself nor the home
                       item), p2 repeat count (integer >= -1; -1 forever)
=====================  ====================================================================

Frames: position items need MAV_FRAME_GLOBAL (altitude above mean sea level),
MAV_FRAME_GLOBAL_RELATIVE_ALT (above home) or their deprecated _INT twins (same meaning; kept as
received so that a download returns what was uploaded). Items without a position (RTL, DO_*)
accept those frames and MAV_FRAME_MISSION (2), which QGroundControl uses for them. Latitude within
+-90 deg, longitude within +-180 deg, altitude within ``ALT_RANGE_M``; every used value finite
(a ground station's NaN in a parameter this vehicle ignores, e.g. the waypoint yaw, is accepted).

Home: as in ArduPilot (and so in MAVProxy's ``wp load``/``wp save`` and QGC's WPL files), item 0 is
the home location when ``home_item`` is True (the default): it is stored and sent back like any item,
it is never flown, the mission proper starts at seq 1 (:attr:`Mission.start_seq`), and
MISSION_CURRENT's ``total`` leaves it out. ``current`` 0 means "not started" (ArduPilot reports 0
then too). With ``home_item`` False every item is flown and the mission starts at seq 0 (the
convention of QGroundControl and MAVSDK towards a PX4 or generic autopilot, which they do not send
a home item to).

QGC WPL 110 file: the header line ``QGC WPL 110``, then one item per line, 12 fields separated by
tabs (any whitespace is read, as MAVProxy does): ``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z
AUTOCONTINUE``, X/Y in degrees for the global frames (written with 7 decimals, exactly the int
field), parameters and Z rounded to float32 on reading (the wire's precision, so a file and its
upload compare equal); blank lines and lines starting with ``#`` are
skipped. Line i after the header is item seq i (the home item first); the index column must count up
from 0 (MAVProxy silently renumbers; a misnumbered file is refused here since DO_JUMP targets would
silently change). The CURRENT column is written as 1 on the mission's current item and ignored on
reading (a mission read from a file is not started). Errors name the file, the line and the reason;
writing is atomic (:func:`autopilot.interface.atomic.atomic_write`).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from autopilot.interface.atomic import atomic_write
from autopilot.interface.mavlink import dialect as d

WPL_HEADER = "QGC WPL 110"

GLOBAL_FRAMES = (d.MAV_FRAME_GLOBAL, d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_INT,
                 d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
"""Frames with a latitude/longitude position (x, y in degrees x 1e7 in MISSION_ITEM_INT)."""
RELATIVE_ALT_FRAMES = (d.MAV_FRAME_GLOBAL_RELATIVE_ALT, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
"""Frames whose altitude is above home (the others: above mean sea level)."""

POSITION_COMMANDS = (d.MAV_CMD_NAV_WAYPOINT, d.MAV_CMD_NAV_LOITER_UNLIM, d.MAV_CMD_NAV_LOITER_TURNS,
                     d.MAV_CMD_NAV_LOITER_TIME)
"""Supported commands with a position (x, y, z)."""
NAV_COMMANDS = POSITION_COMMANDS + (d.MAV_CMD_NAV_RETURN_TO_LAUNCH,)
"""Supported navigation commands (the others are DO_* actions executed on the way)."""
SUPPORTED_COMMANDS = NAV_COMMANDS + (d.MAV_CMD_DO_CHANGE_SPEED, d.MAV_CMD_DO_JUMP)

ALT_RANGE_M = (-1000.0, 60000.0)
"""Accepted item altitude (m, either frame)."""

_MAX_SEQ = 65535


class MissionError(ValueError):
    """A refused mission, item or file. ``result`` is the MAV_MISSION_RESULT to answer a ground
    station with, ``seq`` the item (None: the mission as a whole or the file)."""

    def __init__(self, message: str, result: int = d.MAV_MISSION_ERROR, seq: int | None = None):
        super().__init__(message)
        self.result = result
        self.seq = seq


def _is_global(frame: int) -> bool:
    return frame in GLOBAL_FRAMES


@dataclass(frozen=True)
class MissionItem:
    """One mission item, the fields of MISSION_ITEM_INT (x, y: degrees x 1e7 in the global frames)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = d.MAV_MISSION_TYPE_MISSION

    # -- positions -----------------------------------------------------------------------------
    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def relative_alt(self) -> bool:
        """True if ``z`` is above home, False if above mean sea level."""
        return self.frame in RELATIVE_ALT_FRAMES

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    @property
    def has_position(self) -> bool:
        return self.command in POSITION_COMMANDS

    def x_float(self) -> float:
        """``x`` as MISSION_ITEM and WPL files carry it: degrees in a global frame, else the raw value."""
        return self.x * 1e-7 if _is_global(self.frame) else float(self.x)

    def y_float(self) -> float:
        return self.y * 1e-7 if _is_global(self.frame) else float(self.y)

    # -- messages ------------------------------------------------------------------------------
    @classmethod
    def from_message(cls, msg) -> "MissionItem":
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float degrees, rounded to 1e-7 deg).

        Raises MissionError (MAV_MISSION_INVALID_PARAM5_X/6_Y) if a legacy x/y is not finite or
        does not fit the int32 field."""
        legacy = msg.get_type() == "MISSION_ITEM"
        x, y = msg.x, msg.y
        if legacy:
            x = _float_to_int_coord(msg.frame, msg.x, "x", d.MAV_MISSION_INVALID_PARAM5_X, msg.seq)
            y = _float_to_int_coord(msg.frame, msg.y, "y", d.MAV_MISSION_INVALID_PARAM6_Y, msg.seq)
        return cls(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
                   current=int(msg.current), autocontinue=int(msg.autocontinue),
                   param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
                   param4=float(msg.param4), x=int(x), y=int(y), z=float(msg.z),
                   mission_type=int(getattr(msg, "mission_type", 0) or 0))

    def to_item_int(self, target_system: int, target_component: int, current: int | None = None):
        """This item as a MISSION_ITEM_INT to the given target (``current`` overrides the flag)."""
        return d.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current if current is None else current, self.autocontinue, self.param1,
            self.param2, self.param3, self.param4, self.x, self.y, self.z, self.mission_type)

    def to_item(self, target_system: int, target_component: int, current: int | None = None):
        """This item as a legacy MISSION_ITEM (float x/y: degrees in a global frame)."""
        return d.MAVLink_mission_item_message(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current if current is None else current, self.autocontinue, self.param1,
            self.param2, self.param3, self.param4, self.x_float(), self.y_float(), self.z,
            self.mission_type)


def _float_to_int_coord(frame: int, value: float, name: str, result: int, seq) -> int:
    v = float(value)
    if not math.isfinite(v):
        raise MissionError(f"item {seq}: {name} not finite", result, seq)
    iv = round(v * 1e7) if _is_global(frame) else round(v)
    if not -2**31 <= iv < 2**31:
        raise MissionError(f"item {seq}: {name} {v:g} does not fit MISSION_ITEM_INT", result, seq)
    return int(iv)


# -- validation --------------------------------------------------------------------------------

def _name(command: int) -> str:
    entry = d.enums["MAV_CMD"].get(command)
    return entry.name.replace("MAV_CMD_", "") if entry is not None else str(command)


def _finite(item: MissionItem, index: int, what: str) -> float:
    v = getattr(item, f"param{index}")
    if not math.isfinite(v):
        raise MissionError(f"item {item.seq} {_name(item.command)}: {what} (param{index}) not finite",
                           getattr(d, f"MAV_MISSION_INVALID_PARAM{index}"), item.seq)
    return v


def _no_inf(item: MissionItem, index: int) -> None:
    """An ignored parameter may be NaN (ground stations send it for "unused"), never infinite."""
    if math.isinf(getattr(item, f"param{index}")):
        raise MissionError(f"item {item.seq} {_name(item.command)}: param{index} infinite",
                           getattr(d, f"MAV_MISSION_INVALID_PARAM{index}"), item.seq)


def _bad(item: MissionItem, index: int, reason: str) -> MissionError:
    return MissionError(f"item {item.seq} {_name(item.command)}: {reason}",
                        getattr(d, f"MAV_MISSION_INVALID_PARAM{index}"), item.seq)


def validate_item(item: MissionItem, speed_range_m_s: tuple[float, float] | None = None) -> None:
    """Raise MissionError (with the MAV_MISSION_RESULT) if this vehicle cannot fly ``item``.

    ``speed_range_m_s``: if given, the accepted DO_CHANGE_SPEED airspeeds. Checks that need the
    whole mission (DO_JUMP targets) are in :meth:`Mission.validate`."""
    seq, cmd = item.seq, item.command
    if item.mission_type != d.MAV_MISSION_TYPE_MISSION:
        raise MissionError(f"item {seq}: mission_type {item.mission_type} is not a flight plan",
                           d.MAV_MISSION_UNSUPPORTED, seq)
    if cmd not in SUPPORTED_COMMANDS:
        raise MissionError(f"item {seq}: command {_name(cmd)} not supported", d.MAV_MISSION_UNSUPPORTED, seq)
    if item.has_position:
        if not _is_global(item.frame):
            raise MissionError(f"item {seq} {_name(cmd)}: frame {item.frame} not supported "
                               "(GLOBAL or GLOBAL_RELATIVE_ALT)", d.MAV_MISSION_UNSUPPORTED_FRAME, seq)
        if not -900_000_000 <= item.x <= 900_000_000:
            raise MissionError(f"item {seq} {_name(cmd)}: latitude {item.lat_deg:.7g} outside +-90 deg",
                               d.MAV_MISSION_INVALID_PARAM5_X, seq)
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            raise MissionError(f"item {seq} {_name(cmd)}: longitude {item.lon_deg:.7g} outside +-180 deg",
                               d.MAV_MISSION_INVALID_PARAM6_Y, seq)
        if not math.isfinite(item.z):
            raise MissionError(f"item {seq} {_name(cmd)}: altitude not finite", d.MAV_MISSION_INVALID_PARAM7, seq)
        if not ALT_RANGE_M[0] <= item.z <= ALT_RANGE_M[1]:
            raise MissionError(f"item {seq} {_name(cmd)}: altitude {item.z:g} m outside "
                               f"{ALT_RANGE_M[0]:g}..{ALT_RANGE_M[1]:g} m", d.MAV_MISSION_INVALID_PARAM7, seq)
    elif not (_is_global(item.frame) or item.frame == d.MAV_FRAME_MISSION):
        raise MissionError(f"item {seq} {_name(cmd)}: frame {item.frame} not supported "
                           "(MISSION, GLOBAL or GLOBAL_RELATIVE_ALT)", d.MAV_MISSION_UNSUPPORTED_FRAME, seq)

    if cmd == d.MAV_CMD_NAV_WAYPOINT:
        if _finite(item, 1, "hold time") < 0:
            raise _bad(item, 1, f"hold time {item.param1:g} s negative")
        if _finite(item, 2, "acceptance radius") < 0:
            raise _bad(item, 2, f"acceptance radius {item.param2:g} m negative")
        _no_inf(item, 3), _no_inf(item, 4)
    elif cmd in (d.MAV_CMD_NAV_LOITER_UNLIM, d.MAV_CMD_NAV_LOITER_TURNS, d.MAV_CMD_NAV_LOITER_TIME):
        if cmd == d.MAV_CMD_NAV_LOITER_TURNS and not _finite(item, 1, "turns") > 0:
            raise _bad(item, 1, f"turns {item.param1:g} not positive")
        if cmd == d.MAV_CMD_NAV_LOITER_TIME and _finite(item, 1, "time") < 0:
            raise _bad(item, 1, f"loiter time {item.param1:g} s negative")
        if cmd == d.MAV_CMD_NAV_LOITER_UNLIM:
            _no_inf(item, 1)
        _finite(item, 3, "radius")
        _no_inf(item, 2), _no_inf(item, 4)
    elif cmd == d.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        for i in (1, 2, 3, 4):
            _no_inf(item, i)
    elif cmd == d.MAV_CMD_DO_CHANGE_SPEED:
        kind = _finite(item, 1, "speed type")
        if kind not in (d.SPEED_TYPE_AIRSPEED, d.SPEED_TYPE_GROUNDSPEED):
            raise _bad(item, 1, f"speed type {kind:g} not supported (0 airspeed, 1 ground speed)")
        v = _finite(item, 2, "speed")
        if v not in (-1.0, -2.0):
            if not v > 0:
                raise _bad(item, 2, f"speed {v:g} m/s not positive (-1 no change, -2 default)")
            if speed_range_m_s is not None and kind == d.SPEED_TYPE_AIRSPEED and not (
                    speed_range_m_s[0] <= v <= speed_range_m_s[1]):
                raise _bad(item, 2, f"airspeed {v:g} m/s outside {speed_range_m_s[0]:g}.."
                                    f"{speed_range_m_s[1]:g} m/s")
        _no_inf(item, 3), _no_inf(item, 4)
    elif cmd == d.MAV_CMD_DO_JUMP:
        target = _finite(item, 1, "target")
        if target != round(target) or target < 0:
            raise _bad(item, 1, f"jump target {target:g} not a sequence number")
        repeat = _finite(item, 2, "repeat count")
        if repeat != round(repeat) or repeat < -1:
            raise _bad(item, 2, f"repeat count {repeat:g} not an integer >= -1")
        _no_inf(item, 3), _no_inf(item, 4)


# -- the mission -------------------------------------------------------------------------------

class Mission:
    """A validated sequence of items (``seq`` = index) and the current item. Immutable items; the
    current index changes only through :meth:`set_current`."""

    def __init__(self, items: Iterable[MissionItem] = (), current: int = 0, home_item: bool = True,
                 speed_range_m_s: tuple[float, float] | None = None):
        self.items: tuple[MissionItem, ...] = tuple(items)
        self.home_item = bool(home_item)
        self.speed_range_m_s = speed_range_m_s
        self.validate()
        self.current = 0
        if self.items or current:
            self.set_current(current)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self):
        return iter(self.items)

    def __getitem__(self, seq: int) -> MissionItem:
        return self.items[seq]

    def __eq__(self, other) -> bool:
        return (isinstance(other, Mission) and self.items == other.items
                and self.home_item == other.home_item)

    def __repr__(self) -> str:
        return f"Mission({len(self.items)} items, current={self.current}, home_item={self.home_item})"

    def validate(self) -> None:
        """Raise MissionError for the first item this vehicle cannot fly, or a bad DO_JUMP target."""
        n = len(self.items)
        if n > _MAX_SEQ:
            raise MissionError(f"{n} items: more than {_MAX_SEQ}", d.MAV_MISSION_NO_SPACE)
        for i, item in enumerate(self.items):
            if item.seq != i:
                raise MissionError(f"item at position {i} has seq {item.seq}", d.MAV_MISSION_INVALID_SEQUENCE, i)
            validate_item(item, self.speed_range_m_s)
        for item in self.items:
            if item.command == d.MAV_CMD_DO_JUMP:
                target = int(item.param1)
                if target >= n:
                    raise _bad(item, 1, f"jump target {target} beyond the last item {n - 1}")
                if target == item.seq:
                    raise _bad(item, 1, "jump to itself")
                if self.home_item and target == 0:
                    raise _bad(item, 1, "jump to the home item 0")

    # -- the current item ----------------------------------------------------------------------
    @property
    def start_seq(self) -> int:
        """The first item flown: 1 with a home item (if there is one after it), else 0."""
        return 1 if self.home_item and len(self.items) > 1 else 0

    @property
    def flyable(self) -> bool:
        """True if there is something to fly (an item besides the home item)."""
        return len(self.items) > (1 if self.home_item else 0)

    @property
    def total(self) -> int:
        """MISSION_CURRENT ``total``: the items without the home item; 65535 if no mission."""
        if not self.flyable:
            return _MAX_SEQ
        return len(self.items) - (1 if self.home_item else 0)

    def set_current(self, seq: int) -> int:
        """Make item ``seq`` current (0 with a home item: not started / restart). MissionError if out
        of range."""
        seq = int(seq)
        if not 0 <= seq < len(self.items):
            raise MissionError(f"no item {seq} (mission has {len(self.items)})", d.MAV_MISSION_INVALID_SEQUENCE, seq)
        self.current = seq
        return seq

    def with_home(self, lat_e7: int, lon_e7: int, alt_m: float) -> "Mission":
        """A copy with item 0 set to the home location (home-item missions; inserted if empty)."""
        if not self.home_item:
            raise MissionError("this mission has no home item")
        home = MissionItem(0, d.MAV_FRAME_GLOBAL, d.MAV_CMD_NAV_WAYPOINT, x=int(lat_e7), y=int(lon_e7),
                           z=float(alt_m))
        items = (home,) + self.items[1:]
        return Mission(items, self.current, True, self.speed_range_m_s)

    # -- files ---------------------------------------------------------------------------------
    @classmethod
    def read_wpl(cls, path, home_item: bool = True,
                 speed_range_m_s: tuple[float, float] | None = None) -> "Mission":
        """Read a QGC WPL 110 file; MissionError naming the file, the line and the reason."""
        path = Path(path)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise MissionError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
        return cls.parse_wpl(text, str(path), home_item, speed_range_m_s)

    @classmethod
    def parse_wpl(cls, text: str, name: str = "<mission>", home_item: bool = True,
                  speed_range_m_s: tuple[float, float] | None = None) -> "Mission":
        lines = text.splitlines()
        header_at = None
        items: list[MissionItem] = []
        line_of: dict[int, int] = {}
        for lineno, raw in enumerate(lines, 1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            if header_at is None:
                if line.split() != WPL_HEADER.split():
                    raise MissionError(f"{name}:{lineno}: expected the header {WPL_HEADER!r}, got {line[:40]!r}")
                header_at = lineno
                continue
            item = _parse_wpl_line(line, name, lineno, len(items))
            line_of[item.seq] = lineno
            items.append(item)
        if header_at is None:
            raise MissionError(f"{name}:1: empty file, expected the header {WPL_HEADER!r}")
        try:
            return cls(items, 0, home_item, speed_range_m_s)
        except MissionError as exc:
            where = line_of.get(exc.seq, header_at)
            raise MissionError(f"{name}:{where}: {exc}", exc.result, exc.seq) from None

    def format_wpl(self) -> str:
        rows = [WPL_HEADER]
        for it in self.items:
            current = 1 if it.seq == self.current else 0
            rows.append("\t".join([str(it.seq), str(current), str(it.frame), str(it.command),
                                   _fmt(it.param1), _fmt(it.param2), _fmt(it.param3), _fmt(it.param4),
                                   _fmt_xy(it, it.x), _fmt_xy(it, it.y), _fmt(it.z), str(it.autocontinue)]))
        return "\n".join(rows) + "\n"

    def write_wpl(self, path) -> None:
        """Write a QGC WPL 110 file atomically (temporary file, then rename)."""
        with atomic_write(path, "w") as fh:
            fh.write(self.format_wpl())


def f32(v: float) -> float:
    """``v`` rounded to the nearest float32 (what the float fields of the messages carry)."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def _fmt(v: float) -> str:
    """Shortest text that reads back as the same value; a float32 value (as every parameter from the
    wire is) as the shortest text that rounds to the same float32 (0.2, not 0.20000000298...)."""
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if v == round(v) and abs(v) < 1e15:
        return f"{v:.1f}"
    if f32(v) == v:
        for digits in range(1, 10):
            text = f"{v:.{digits}g}"
            if f32(float(text)) == v:
                return text
    return repr(float(v))


def _fmt_xy(item: MissionItem, v: int) -> str:
    if _is_global(item.frame):
        sign = "-" if v < 0 else ""
        return f"{sign}{abs(v) // 10_000_000}.{abs(v) % 10_000_000:07d}"   # exact, no binary rounding
    return f"{float(v):.1f}"


def _parse_wpl_line(line: str, name: str, lineno: int, expected_seq: int) -> MissionItem:
    fields = line.split()
    where = f"{name}:{lineno}"
    if len(fields) != 12:
        raise MissionError(f"{where}: expected 12 fields (INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z "
                           f"AUTOCONTINUE), got {len(fields)}", seq=expected_seq)

    def integer(i: int, what: str, lo: int, hi: int) -> int:
        try:
            v = int(fields[i])
        except ValueError:
            raise MissionError(f"{where}: {what} {fields[i]!r} not an integer", seq=expected_seq) from None
        if not lo <= v <= hi:
            raise MissionError(f"{where}: {what} {v} outside {lo}..{hi}", seq=expected_seq)
        return v

    def number(i: int, what: str) -> float:
        try:
            return float(fields[i])
        except ValueError:
            raise MissionError(f"{where}: {what} {fields[i]!r} not a number", seq=expected_seq) from None

    seq = integer(0, "index", 0, _MAX_SEQ - 1)
    if seq != expected_seq:
        raise MissionError(f"{where}: index {seq} out of order, expected {expected_seq}", d.MAV_MISSION_INVALID_SEQUENCE,
                           expected_seq)
    current = integer(1, "current", 0, 1)
    frame = integer(2, "frame", 0, 255)
    command = integer(3, "command", 0, 65535)
    params = [f32(number(4 + k, f"param{k + 1}")) for k in range(4)]
    x = _float_to_int_coord_file(frame, number(8, "x/latitude"), where, "x/latitude", seq)
    y = _float_to_int_coord_file(frame, number(9, "y/longitude"), where, "y/longitude", seq)
    z = f32(number(10, "z/altitude"))
    autocontinue = integer(11, "autocontinue", 0, 1)
    return MissionItem(seq, frame, command, current, autocontinue, *params, x=x, y=y, z=z)


def _float_to_int_coord_file(frame: int, v: float, where: str, what: str, seq: int) -> int:
    if not math.isfinite(v):
        raise MissionError(f"{where}: {what} not finite", seq=seq)
    iv = round(v * 1e7) if _is_global(frame) else round(v)
    if not -2**31 <= iv < 2**31:
        raise MissionError(f"{where}: {what} {v:g} out of range", seq=seq)
    return int(iv)


def items_from_messages(msgs: Sequence) -> list[MissionItem]:
    """MissionItems from MISSION_ITEM_INT / MISSION_ITEM messages (in order)."""
    return [MissionItem.from_message(m) for m in msgs]


__all__ = ["MissionItem", "Mission", "MissionError", "validate_item", "WPL_HEADER", "GLOBAL_FRAMES",
           "RELATIVE_ALT_FRAMES", "NAV_COMMANDS", "POSITION_COMMANDS", "SUPPORTED_COMMANDS", "ALT_RANGE_M",
           "items_from_messages", "f32"]
