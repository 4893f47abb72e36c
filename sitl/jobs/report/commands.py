"""Ground-station commands of a scenario file: parsed, checked and turned into targets (SI).

Ground-station commands (TOML, in the scenario file next to the SITL's ``[[event]]`` tables)::

    [[command]]
    t_s = 5.0
    type = "pitch_step"     # left and right pitch command of the inner loop, relative to trim
    value_deg = 5.0
    side = "both"           # optional: both (default), left (AC5's side), right (AC6's side)

    [[command]]
    t_s = 10.0
    type = "heading"        # heading (azimuth) target of the guidance loop
    value_deg = 95.0
    relative = true         # optional (default false): a change of the target in force

    [[command]]
    t_s = 10.0
    type = "altitude"       # altitude target, m (relative: a step)
    value_m = 50.0
    relative = true

    [[command]]
    t_s = 10.0
    type = "speed"          # airspeed target, m/s
    value_m_s = 33.15

The target in force before the first command is the state at the start of the log (the SITL starts in
trim: heading, altitude and airspeed of the main aircraft at t = 0).
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np



COMMAND_TYPES = {"pitch_step": "value_deg", "heading": "value_deg", "altitude": "value_m", "speed": "value_m_s"}
"""Command type -> the key of its value (the unit is in the key)."""
_OPTIONAL = {"pitch_step": {"side"}, "heading": {"relative"}, "altitude": {"relative"}, "speed": {"relative"}}
SIDES = ("both", "left", "right")
_PITCH_STEP_MAX_DEG = 20.0
_ALTITUDE_STEP_MAX_M = 5000.0


class CommandError(ValueError):
    """A command table that cannot be flown: the message names the file, the line and the reason."""


@dataclass(frozen=True)
class Command:
    """One ground-station command (SI: ``value`` in rad for pitch_step and heading, m, m/s)."""

    t_s: float
    type: str
    value: float
    relative: bool = False
    side: str = "both"
    line: int = 0
    source: str = ""

    def describe(self) -> str:
        if self.type in ("pitch_step", "heading"):
            v = f"{math.degrees(self.value):+g} deg" if self.relative or self.type == "pitch_step" else \
                f"{math.degrees(self.value):g} deg"
        else:
            unit = "m" if self.type == "altitude" else "m/s"
            v = f"{self.value:+g} {unit}" if self.relative else f"{self.value:g} {unit}"
        extra = f" ({self.side})" if self.type == "pitch_step" and self.side != "both" else ""
        rel = " change" if self.relative and self.type != "pitch_step" else ""
        return f"t = {self.t_s:g} s: {self.type.replace('_', ' ')}{rel} {v}{extra}"

    def as_dict(self) -> dict:
        d = {"t_s": self.t_s, "type": self.type}
        if self.type in ("pitch_step", "heading"):
            d["value_deg"] = math.degrees(self.value)
        else:
            d[COMMAND_TYPES[self.type]] = self.value
        if self.type == "pitch_step":
            d["side"] = self.side
        else:
            d["relative"] = self.relative
        return d


def _command_lines(text: str) -> list[int]:
    return [i + 1 for i, line in enumerate(text.splitlines()) if re.match(r"\s*\[\[\s*command\s*\]\]", line)]


def _finite(where, key, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CommandError(f"{where}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def parse_commands(text: str, source: str = "<commands>") -> list[Command]:
    """Validate the ``[[command]]`` tables of a scenario's TOML text (other tables are ignored); sorted by time."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CommandError(f"{source}: not valid TOML: {exc}") from None
    raw = data.get("command", [])
    if not isinstance(raw, list):
        raise CommandError(f"{source}: 'command' must be an array of tables [[command]]")
    duration = data.get("duration_s")
    lines = _command_lines(text)
    out: list[Command] = []
    for i, c in enumerate(raw):
        line = lines[i] if i < len(lines) else 0
        where = f"{source}:{line}: command {i + 1}"
        if not isinstance(c, dict):
            raise CommandError(f"{where}: must be a table")
        kind = c.get("type")
        if kind not in COMMAND_TYPES:
            near = difflib.get_close_matches(str(kind), COMMAND_TYPES, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else f" (one of {', '.join(COMMAND_TYPES)})"
            raise CommandError(f"{where}: unknown or missing command type {kind!r}{hint}")
        where = f"{where} ({kind})"
        vkey = COMMAND_TYPES[kind]
        allowed = {"t_s", "type", vkey} | _OPTIONAL[kind]
        for key in c:
            if key not in allowed:
                near = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else f" ({', '.join(sorted(allowed))})"
                raise CommandError(f"{where}: unknown key '{key}'{hint}")
        for key in ("t_s", vkey):
            if key not in c:
                raise CommandError(f"{where}: missing '{key}'")
        t_s = _finite(where, "t_s", c["t_s"])
        if t_s < 0:
            raise CommandError(f"{where}: 't_s' must be >= 0, got {t_s!r}")
        if isinstance(duration, (int, float)) and not isinstance(duration, bool) and t_s > duration:
            raise CommandError(f"{where}: t_s = {t_s:g} s is after the end of the run (duration_s = {duration:g})")
        value = _finite(where, vkey, c[vkey])
        relative = c.get("relative", False)
        if not isinstance(relative, bool):
            raise CommandError(f"{where}: 'relative' must be true or false, got {relative!r}")
        side = c.get("side", "both")
        if side not in SIDES:
            raise CommandError(f"{where}: 'side' must be one of {', '.join(SIDES)}, got {side!r}")
        if kind == "pitch_step":
            if abs(value) > _PITCH_STEP_MAX_DEG:
                raise CommandError(f"{where}: |value_deg| must be <= {_PITCH_STEP_MAX_DEG:g} deg, got {value!r}")
            value = math.radians(value)
        elif kind == "heading":
            if not relative and not -360.0 <= value <= 360.0:
                raise CommandError(f"{where}: an absolute heading must be in -360..360 deg, got {value!r}")
            value = math.radians(value)
        elif kind == "altitude":
            if relative and abs(value) > _ALTITUDE_STEP_MAX_M:
                raise CommandError(f"{where}: an altitude step must be within +-{_ALTITUDE_STEP_MAX_M:g} m, got {value!r}")
            if not relative and value <= 0:
                raise CommandError(f"{where}: an absolute altitude must be > 0 m, got {value!r}")
        elif kind == "speed" and not relative and value <= 0:
            raise CommandError(f"{where}: an absolute airspeed must be > 0 m/s, got {value!r}")
        for prev in out:
            if prev.type == kind and prev.t_s == t_s:
                raise CommandError(f"{where}: a second {kind} command at t_s = {t_s:g} s (the first is on line {prev.line})")
        out.append(Command(t_s, kind, value, relative, side, line, source))
    out.sort(key=lambda c: c.t_s)
    return out


def load_commands(path) -> list[Command]:
    """Read and validate the ``[[command]]`` tables of a scenario file (:class:`CommandError` if malformed)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise CommandError(f"{p}: cannot read: {exc.strerror}") from None
    return parse_commands(text, str(p))


def command_targets(commands, t_s, heading0_rad: float, altitude0_m: float, airspeed0_m_s: float) -> dict:
    """Target histories at the times ``t_s``: heading (rad, unwrapped), altitude (m), airspeed (m/s), the
    pitch-step offsets of the left and right side (rad), and ``held``: False once a pitch step hands the
    pitch to the inner loop (until a later altitude command)."""
    t = np.asarray(t_s, float)
    out = {"heading_rad": np.full(t.shape, heading0_rad), "altitude_m": np.full(t.shape, altitude0_m),
           "airspeed_m_s": np.full(t.shape, airspeed0_m_s), "pitch_left_rad": np.zeros(t.shape),
           "pitch_right_rad": np.zeros(t.shape), "held": np.ones(t.shape, bool)}
    cur = {"heading": heading0_rad, "altitude": altitude0_m, "speed": airspeed0_m_s}
    key = {"heading": "heading_rad", "altitude": "altitude_m", "speed": "airspeed_m_s"}
    for c in sorted(commands, key=lambda c: c.t_s):
        after = t >= c.t_s - 1e-9
        if c.type == "pitch_step":
            if c.side in ("both", "left"):
                out["pitch_left_rad"][after] = c.value
            if c.side in ("both", "right"):
                out["pitch_right_rad"][after] = c.value
            out["held"][after] = False
            continue
        if c.type == "heading" and not c.relative:  # the nearest equivalent of the absolute heading
            cur["heading"] = cur["heading"] + math.remainder(c.value - cur["heading"], 2 * math.pi)
        else:
            cur[c.type] = cur[c.type] + c.value if c.relative else c.value
        out[key[c.type]][after] = cur[c.type]
        if c.type == "altitude":
            out["held"][after] = True
    return out
