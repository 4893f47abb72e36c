"""Scenario files: timed events for the SITL (gusts, turbulence, sensor and actuator faults).

A scenario is TOML::

    name = "S2 gust"
    duration_s = 120.0              # optional: how long ``mba fly`` runs it
    aero = "polar"                  # optional: aerodynamic model, "linear" | "polar" (--aero overrides it)
    [wind]                          # optional steady wind, NED, m/s
    north_m_s = 0.0
    east_m_s = 5.0
    down_m_s = 0.0

    [[event]]
    t_s = 10.0
    type = "gust"                   # 1 - cos gust entering the formation along its flight path
    aircraft = [2]                  # 1-based; omit for every aircraft
    amplitude_m_s = 6.36            # peak gust speed
    length_m = 80.6                 # gust length H (full 1 - cos wavelength)
    direction = "up"                # up, down, north, east, south, west

    [[event]]
    t_s = 30.0
    type = "turbulence_on"          # Dryden, MIL-HDBK-1797
    level = "moderate"              # light, moderate, severe, or an rms speed in m/s

    [[event]]
    t_s = 90.0
    type = "turbulence_off"

    [[event]]
    t_s = 40.0
    type = "sensor_dropout"         # also sensor_freeze, sensor_bias (needs value), sensor_clear
    sensor = "gps"                  # gyro, accel, mag, baro, temperature, airspeed, gps, encoder
    aircraft = 5

    [[event]]
    t_s = 50.0
    type = "actuator_stuck"         # also actuator_free
    channel = "elevator_3"          # a name of autopilot.interface.channels.channel_names
    value_deg = 2.0                 # optional: stuck at this angle (default: where it is);
                                    # an engine (thrust_k) takes value_n (N) instead

``[[command]]`` tables are ground-station commands (a pitch step, a heading, altitude or speed change)
that ``mba fly`` flies through the autopilot's MAVLink interface; the SITL ignores them and
:func:`sitl.jobs.report.load_commands` checks them.

A malformed file is refused before anything runs with :class:`ScenarioError`, whose message names the
file, the line of the offending event (or key) and the reason.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sitl.models.sensors import SENSORS
DIRECTIONS = {"up": (0.0, 0.0, -1.0), "down": (0.0, 0.0, 1.0), "north": (1.0, 0.0, 0.0),
              "south": (-1.0, 0.0, 0.0), "east": (0.0, 1.0, 0.0), "west": (0.0, -1.0, 0.0)}
LEVELS = ("light", "moderate", "severe")

# per event type: required keys, optional keys (besides t_s and type)
_EVENT_KEYS = {
    "gust": ({"amplitude_m_s", "length_m"}, {"aircraft", "direction"}),
    "turbulence_on": ({"level"}, set()),
    "turbulence_off": (set(), set()),
    "sensor_freeze": ({"sensor", "aircraft"}, set()),
    "sensor_dropout": ({"sensor", "aircraft"}, set()),
    "sensor_clear": ({"sensor", "aircraft"}, set()),
    "sensor_bias": ({"sensor", "aircraft", "value"}, set()),
    "actuator_stuck": ({"channel"}, {"value_deg", "value_n"}),
    "actuator_free": ({"channel"}, set()),
}
_TOP_KEYS = {"name", "description", "duration_s", "wind", "event", "seed", "command", "aero"}

MAX_GUST_M_S = 50.0
"""Largest gust amplitude (m/s, true airspeed): about 3x FAR 25.341's largest reference gust (17.1 m/s EAS at
sea level) and above the aircraft's own airspeed (hale10 33 m/s): beyond it the plant model means nothing."""
GUST_LENGTH_M = (1.0, 100e3)
"""Range of a gust's length H (m)."""
MAX_TURBULENCE_RMS_M_S = 10.0
"""Largest turbulence rms (m/s): above MIL-F-8785C Fig. 7's highest curve (1e-6 exceedance, 9.4 m/s)."""
MAX_WIND_M_S = 60.0
"""Largest steady wind speed (m/s): stratospheric winds at 20 km rarely exceed 40-50 m/s."""
MAX_SENSOR_BIAS = {"gyro": (35.0, "rad/s: a 2000 deg/s gyro's range"), "accel": (160.0, "m/s^2: 16 g"),
                   "mag": (1e-3, "T: 10 gauss"), "baro": (2e4, "Pa"), "temperature": (100.0, "K"),
                   "airspeed": (100.0, "m/s"), "gps": (1e4, "m (position) and m/s (velocity)"),
                   "encoder": (math.pi, "rad")}
"""Largest magnitude of a ``sensor_bias`` value per component, with its unit (SI, as the sensors use)."""
BIAS_WIDTH = {"gyro": 3, "accel": 3, "mag": 3, "baro": 1, "temperature": 1, "airspeed": 1, "gps": 6,
              "encoder": 2}
"""Components of a bias value per sensor (a single value is applied to every component)."""
MAX_STUCK_DEG = 90.0
"""Largest angle (deg) a surface may be stuck at."""
MAX_STUCK_THRUST_N = 1e4
"""Largest thrust (N) an engine may be stuck at."""


class ScenarioError(ValueError):
    """A scenario file that cannot be used: the message says file, line and reason."""


@dataclass(frozen=True)
class Event:
    """One timed event (SI: angles in rad, speeds in m/s); ``aircraft`` are 0-based indices."""

    t_s: float
    type: str
    params: dict
    line: int


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    duration_s: float | None
    steady_wind_ned_m_s: tuple[float, float, float]
    events: tuple[Event, ...] = field(default_factory=tuple)
    seed: int | None = None
    aero: str | None = None
    """aerodynamic model of the plant ('linear' | 'polar'); None: the airframe's default"""


def _event_lines(text: str) -> list[int]:
    return [i + 1 for i, line in enumerate(text.splitlines()) if re.match(r"\s*\[\[\s*event\s*\]\]", line)]


def _key_line(text: str, key: str) -> int:
    for i, line in enumerate(text.splitlines()):
        if re.match(rf"\s*\[?\s*{re.escape(key)}\s*[=\]]", line):
            return i + 1
    return 0


def _number(where, key, value, positive=False, nonneg=False, at_most=None, at_least=None, why="") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(f"{where}: '{key}' must be > 0, got {value!r}")
    if nonneg and value < 0:
        raise ScenarioError(f"{where}: '{key}' must be >= 0, got {value!r}")
    if at_most is not None and abs(value) > at_most:
        raise ScenarioError(f"{where}: '{key}' = {value!r} is beyond the physical bound |{key}| <= {at_most:g}"
                            + (f" ({why})" if why else ""))
    if at_least is not None and value < at_least:
        raise ScenarioError(f"{where}: '{key}' = {value!r} is below the bound {at_least:g}" + (f" ({why})" if why else ""))
    return float(value)


def bias_fault(sensor: str, values, check_width: bool = True) -> str | None:
    """Why a bias of ``values`` (SI) on ``sensor`` is refused (None: accepted): the width and the bounds of
    :data:`MAX_SENSOR_BIAS`. Shared by scenario files and the SITL's control channel."""
    width = BIAS_WIDTH[sensor]
    if check_width and len(values) not in (1, width):
        return f"a {sensor} bias has 1 or {width} components, got {len(values)}"
    bound, unit = MAX_SENSOR_BIAS[sensor]
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f"bias {v!r} is not a finite number"
        if abs(v) > bound:
            return f"bias {v!r} is beyond the physical bound |value| <= {bound:g} {unit}"
    return None


def _aircraft(where, value, n: int, allow_list: bool) -> tuple[int, ...]:
    items = value if (allow_list and isinstance(value, list)) else [value]
    out = []
    for a in items:
        if isinstance(a, bool) or not isinstance(a, int) or not 1 <= a <= n:
            raise ScenarioError(f"{where}: 'aircraft' must be {'a list of ' if allow_list else ''}1-based "
                                f"aircraft number{'s' if allow_list else ''} in 1..{n}, got {value!r}")
        out.append(a - 1)
    return tuple(out)


def parse_scenario(text: str, source: str, n_aircraft: int, channel_names: list[str]) -> Scenario:
    """Validate and convert a scenario's TOML text (see the module docstring)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    for key in data:
        if key not in _TOP_KEYS:
            near = difflib.get_close_matches(key, _TOP_KEYS, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ScenarioError(f"{source}:{_key_line(text, key)}: unknown key '{key}'{hint}")
    duration = data.get("duration_s")
    if duration is not None:
        duration = _number(f"{source}:{_key_line(text, 'duration_s')}", "duration_s", duration, positive=True,
                           at_most=1e7, why="s")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ScenarioError(f"{source}:{_key_line(text, 'seed')}: 'seed' must be a non-negative integer")
    aero = data.get("aero")
    if aero is not None and aero not in ("linear", "polar"):
        raise ScenarioError(f"{source}:{_key_line(text, 'aero')}: 'aero' must be \"linear\" or \"polar\", got {aero!r}")
    wind = data.get("wind", {})
    if not isinstance(wind, dict):
        raise ScenarioError(f"{source}:{_key_line(text, 'wind')}: 'wind' must be a table")
    where = f"{source}:{_key_line(text, 'wind')}"
    for key in wind:
        if key not in ("north_m_s", "east_m_s", "down_m_s"):
            raise ScenarioError(f"{where}: unknown wind key '{key}' (north_m_s, east_m_s, down_m_s)")
    steady = tuple(_number(where, k, wind.get(k, 0.0)) for k in ("north_m_s", "east_m_s", "down_m_s"))
    if math.hypot(*steady) > MAX_WIND_M_S:
        raise ScenarioError(f"{where}: steady wind of {math.hypot(*steady):g} m/s is beyond the physical bound "
                            f"{MAX_WIND_M_S:g} m/s (stratospheric winds at 20 km rarely exceed 40-50 m/s)")
    raw = data.get("event", [])
    if not isinstance(raw, list):
        raise ScenarioError(f"{source}:{_key_line(text, 'event')}: 'event' must be an array of tables [[event]]")
    lines = _event_lines(text)
    events = []
    for i, ev in enumerate(raw):
        line = lines[i] if i < len(lines) else 0
        where = f"{source}:{line}: event {i + 1}"
        if not isinstance(ev, dict):
            raise ScenarioError(f"{where}: must be a table")
        kind = ev.get("type")
        if kind not in _EVENT_KEYS:
            near = difflib.get_close_matches(str(kind), _EVENT_KEYS, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else f" (one of {', '.join(_EVENT_KEYS)})"
            raise ScenarioError(f"{where}: unknown or missing event type {kind!r}{hint}")
        where = f"{where} ({kind})"
        if "t_s" not in ev:
            raise ScenarioError(f"{where}: missing 't_s' (event time, s)")
        t_s = _number(where, "t_s", ev["t_s"], nonneg=True)
        required, optional = _EVENT_KEYS[kind]
        for key in ev:
            if key not in required | optional | {"t_s", "type"}:
                near = difflib.get_close_matches(key, required | optional, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                raise ScenarioError(f"{where}: unknown key '{key}'{hint}")
        for key in required:
            if key not in ev:
                raise ScenarioError(f"{where}: missing '{key}'")
        p: dict = {}
        if kind == "gust":
            p["amplitude_m_s"] = _number(where, "amplitude_m_s", ev["amplitude_m_s"], positive=True,
                                         at_most=MAX_GUST_M_S, why="m/s; 3x FAR 25.341's largest reference gust")
            p["length_m"] = _number(where, "length_m", ev["length_m"], positive=True, at_least=GUST_LENGTH_M[0],
                                    at_most=GUST_LENGTH_M[1], why="m")
            d = ev.get("direction", "up")
            if d not in DIRECTIONS:
                raise ScenarioError(f"{where}: 'direction' must be one of {', '.join(DIRECTIONS)}, got {d!r}")
            p["direction_ned"] = DIRECTIONS[d]
            p["aircraft"] = (_aircraft(where, ev["aircraft"], n_aircraft, True) if "aircraft" in ev
                             else tuple(range(n_aircraft)))
        elif kind == "turbulence_on":
            lv = ev["level"]
            if isinstance(lv, str):
                if lv not in LEVELS:
                    raise ScenarioError(f"{where}: 'level' must be one of {', '.join(LEVELS)} or an rms speed")
            else:
                lv = _number(where, "level", lv, positive=True, at_most=MAX_TURBULENCE_RMS_M_S,
                             why="m/s rms; MIL-F-8785C's highest curve is 9.4 m/s")
            p["level"] = lv
        elif kind.startswith("sensor_"):
            if ev["sensor"] not in SENSORS:
                raise ScenarioError(f"{where}: 'sensor' must be one of {', '.join(SENSORS)}, got {ev['sensor']!r}")
            p["sensor"] = ev["sensor"]
            p["aircraft"] = _aircraft(where, ev["aircraft"], n_aircraft, False)[0]
            if kind == "sensor_bias":
                val = ev["value"]
                vals = val if isinstance(val, list) else [val]
                p["value"] = [_number(where, "value", v) for v in vals]
                why = bias_fault(p["sensor"], p["value"])
                if why:
                    raise ScenarioError(f"{where}: {why}")
        elif kind.startswith("actuator_"):
            if ev["channel"] not in channel_names:
                near = difflib.get_close_matches(str(ev["channel"]), channel_names, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                raise ScenarioError(f"{where}: unknown channel {ev['channel']!r}{hint}")
            p["channel"] = ev["channel"]
            if "value_deg" in ev:
                p["value_rad"] = math.radians(_number(where, "value_deg", ev["value_deg"], at_most=MAX_STUCK_DEG,
                                                      why="deg"))
            if "value_n" in ev:
                if not str(ev["channel"]).startswith("thrust"):
                    raise ScenarioError(f"{where}: value_n is for thrust channels; surfaces take value_deg")
                p["value_n"] = _number(where, "value_n", ev["value_n"], nonneg=True, at_most=MAX_STUCK_THRUST_N,
                                       why="N")
        events.append(Event(t_s, kind, p, line))
    events.sort(key=lambda e: e.t_s)
    return Scenario(str(data.get("name", Path(source).stem)), source, duration, steady, tuple(events), seed, aero)


def load_scenario(path, n_aircraft: int, channel_names: list[str]) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read: {exc.strerror}") from None
    return parse_scenario(text, str(p), n_aircraft, channel_names)
