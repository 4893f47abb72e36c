"""Flight report of a SITL run: metrics (``summary.json``), plots in the style of the paper's Figs. 7-9, and
one page ``report.md`` (and ``report.html``) setting each metric against what the paper reports.

Inputs: the ground-truth log of the run (``mba sitl --log FILE``, format in :mod:`sitl.executive.truthlog`), the
ground-station commands flown (``[[command]]`` tables of the scenario file, read by :func:`load_commands`)
and the airframe.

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

Definitions of the metrics (every key carries its unit):

- step responses: the window of a command runs from its time to the next command's of the same axis (or
  the end of the log). Pitch steps: the final value is the mean over the last 10 % of the window (the inner loop leaves a
  steady error, paper Sect. 3.2.2); the *settling time* is the last entry into a band of +-5 % of the
  step (final - initial) around the final value; the *overshoot* is the largest excursion beyond the
  final value in the direction of the step, in % of the step. Heading, altitude and speed steps: the band
  is fixed around the target (+-1 deg, +-1 m, +-0.1 m/s); *reach time* = first entry, *settling time* =
  last entry, overshoot beyond the target.
- shape differences as in the paper (Sect. 3.2): dPhi_i = Phi_main - Phi_i, dTheta_i = Theta_main -
  Theta_i (left side), Theta_right - Theta_i (right side); "neighbour" = between adjacent aircraft; "any" =
  the largest minus the smallest; all of deviations from the trim shape (t = 0).
- local airspeed: every wing strip of the lattice; the drop is relative to its value at t = 0 (trim).
- stall margin: c_l / c_l,max of every wing strip (truth log ``wing_cl_over_clmax``, :mod:`sitl.models.stall`;
  1 = local stall, the paper's requirement 0.9); ``max_cl_over_clmax`` is the largest over the flight and
  every wing strip, with its aircraft (1-based), time and spanwise station; per aircraft in
  ``max_cl_over_clmax_per_aircraft``; time above 0.9 = time during which any wing strip is above 0.9.
- yaw rate: body yaw rate r of the main aircraft (the paper's formation yaw rate); turn rate = d psi/dt.
- surfaces: RMS over every surface of a type and every sample, of the deflection about trim and of its
  rate; aileron = flap_right - flap_left of each aircraft (the paper's xi).
- thrust saturation: any engine commanded (or sitting) at its limit.
- energy: integral of the propulsive power sum_k F_k V_k (thrust times CG true airspeed; the shaft power
  would need a propeller efficiency, which the airframe does not give).

``python -m sitl.jobs.report RUN_DIR`` rebuilds the report of a run folder (see :func:`main`).
"""

from __future__ import annotations

import argparse
import difflib
import html
import io
import json
import math
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.interface.atomic import atomic_write

# --------------------------------------------------------------------------- ground-station commands
COMMAND_TYPES = {"pitch_step": "value_deg", "heading": "value_deg", "altitude": "value_m", "speed": "value_m_s"}
"""Command type -> the key of its value (the unit is in the key)."""
_OPTIONAL = {"pitch_step": {"side"}, "heading": {"relative"}, "altitude": {"relative"}, "speed": {"relative"}}
SIDES = ("both", "left", "right")
_PITCH_STEP_MAX_DEG = 20.0
_ALTITUDE_STEP_MAX_M = 5000.0

# bands of the step-response metrics
PITCH_BAND_FRACTION = 0.05
HEADING_BAND_DEG = 1.0
ALTITUDE_BAND_M = 1.0
SPEED_BAND_M_S = 0.1
FINAL_FRACTION = 0.1

AIRSPEED_DROP_LIMIT_M_S = 1.198  # paper Sect. 3.1
CL_OVER_CLMAX_LIMIT = 0.9  # paper Sect. 3.1: the wing stays below 90 % of C_Lmax
YAW_RATE_LIMIT_DEG_S = 0.64  # paper Sect. 3.1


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


# --------------------------------------------------------------------------- truth log
def load_truth(truth_log) -> dict:
    """The arrays of a truth log (a path to the .npz, or a dict of arrays as TruthLog.arrays() gives)."""
    if isinstance(truth_log, dict):
        return truth_log
    with np.load(truth_log, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _config(log: dict) -> dict:
    raw = log.get("config_json")
    if raw is None:
        return {}
    try:
        return json.loads(str(np.asarray(raw)[()]))
    except (TypeError, ValueError):
        return {}


def _airframe(airframe, log):
    from autopilot.interface.airframe import Airframe, load_airframe

    if isinstance(airframe, Airframe):
        return airframe
    name = airframe or _config(log).get("airframe")
    if not name:
        raise ValueError("no airframe given and none named in the truth log's config_json")
    return load_airframe(name)


def _commands(commands) -> list[Command]:
    if commands is None:
        return []
    if isinstance(commands, (str, Path)):
        return load_commands(commands)
    return sorted(commands, key=lambda c: c.t_s)


def step_response(t, y, t0: float, t1: float, *, target: float | None = None, band: float | None = None,
                  band_fraction: float = PITCH_BAND_FRACTION, final_fraction: float = FINAL_FRACTION) -> dict:
    """Step metrics of ``y`` over the window [t0, t1]: initial (last sample at or before t0), final (mean of
    the last ``final_fraction`` of the window), the band (``band`` if given, else ``band_fraction`` x |step|)
    around ``target`` (default: the final value); settling = last entry into the band, reach = first entry
    (s after t0; NaN if the band is not reached or left again at the window's end); overshoot beyond the
    reference in the direction of the step (absolute and in % of the step)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    i0 = max(int(np.searchsorted(t, t0 + 1e-9, side="right")) - 1, 0)
    i1 = int(np.searchsorted(t, t1 + 1e-9, side="right"))
    tw, yw = t[i0:i1], y[i0:i1]
    nan = float("nan")
    if tw.size < 2:
        return {"initial": nan, "final": nan, "step": nan, "band": nan, "settling_time_s": nan,
                "reach_time_s": nan, "overshoot": nan, "overshoot_pct": nan}
    initial = float(yw[0])
    n_final = max(1, int(round(final_fraction * tw.size)))
    final = float(yw[-n_final:].mean())
    ref = final if target is None else float(target)
    step = ref - initial
    width = float(band) if band is not None else band_fraction * abs(step)
    inside = np.abs(yw - ref) <= width
    if not inside[-1]:
        settling = nan
    elif inside.all():
        settling = 0.0
    else:
        last_out = int(np.nonzero(~inside)[0][-1])
        settling = float(tw[last_out + 1] - t0)
    reach = float(tw[int(np.argmax(inside))] - t0) if inside.any() else nan
    sgn = 1.0 if step >= 0 else -1.0
    over = max(0.0, float(np.max(sgn * (yw - ref))))
    return {"initial": initial, "final": final, "step": step, "band": width, "settling_time_s": settling,
            "reach_time_s": reach, "overshoot": over, "overshoot_pct": 100.0 * over / abs(step) if step else nan}


def _rms(x) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _time_where(t, mask) -> float:
    """Time (s) during which ``mask`` holds, each sample counting for its step to the next."""
    if t.size < 2:
        return 0.0
    dt = np.diff(t)
    return float(np.sum(dt[np.asarray(mask)[:-1]]))


@dataclass
class _Flight:
    """Derived histories of a run (SI), shared by the metrics and the plots."""

    t: np.ndarray
    n: int
    m: int  # main aircraft index
    r: int  # right pitch reference index
    euler: np.ndarray  # (K, N, 3), deviations not taken
    d_euler: np.ndarray  # (K, N, 3) deviations from t = 0 (yaw unwrapped)
    altitude_m: np.ndarray
    heading_rad: np.ndarray  # main aircraft, unwrapped
    airspeed: np.ndarray  # (K, N)
    wing_speed: np.ndarray  # (K, W)
    wing_owner: np.ndarray  # (W,)
    wing_span_m: np.ndarray  # (W,) spanwise station
    wing_margin: np.ndarray  # (K, W) c_l / c_l,max of the wing strips (NaN where the log has none)
    controls: np.ndarray
    commands: np.ndarray
    names: list
    yaw_rate: np.ndarray  # main aircraft body r
    turn_rate: np.ndarray  # main aircraft d psi / dt
    rates_all: np.ndarray  # (K, N, 3) body rates of every aircraft from the Euler angles
    targets: dict
    cmds: list
    af: object
    events: list
    _log_joint: tuple = (None, None)
    _log_wind: np.ndarray | None = None


def _euler_body_rates(t, euler):
    """Body rates (p, q, r) of every aircraft from the time derivatives of its 3-2-1 angles."""
    phi, th = euler[..., 0], euler[..., 1]
    psi = np.unwrap(euler[..., 2], axis=0)
    if t.size < 2:
        return np.zeros_like(euler)
    dphi, dth, dpsi = (np.gradient(a, t, axis=0) for a in (phi, th, psi))
    p = dphi - dpsi * np.sin(th)
    q = dth * np.cos(phi) + dpsi * np.sin(phi) * np.cos(th)
    r = -dth * np.sin(phi) + dpsi * np.cos(phi) * np.cos(th)
    return np.stack([p, q, r], axis=-1)


_STRIP_MID: dict = {}


def _strip_mid(af):
    """Strip mid points (S,3) in their owner's body axes (m) from the airframe's lattice (cached), or None."""
    if af.config_hash not in _STRIP_MID:
        try:
            from sitl.plant import FlightModel

            _STRIP_MID[af.config_hash] = FlightModel(af).aero.lattice.strip_mid.copy()
        except Exception:  # noqa: BLE001 - a plot axis only: the caller falls back to equal spacing
            _STRIP_MID[af.config_hash] = None
    return _STRIP_MID[af.config_hash]


def _span_stations(af, log, wing_idx, owner) -> np.ndarray:
    """Spanwise station (m, from the formation's centre along the main aircraft's y axis at t = 0) of every wing strip."""
    pos0 = np.asarray(log["position_ned_m"][0], float)
    e0 = np.asarray(log["euler_rad"][0], float)
    m = af.root_index
    psi = e0[m, 2]
    y_cg = -(pos0[:, 0] - pos0[m, 0]) * math.sin(psi) + (pos0[:, 1] - pos0[m, 1]) * math.cos(psi)
    y_cg = y_cg - y_cg.mean()  # from the formation's centre
    n_strips = np.asarray(log["strip_owner"]).size
    mid = _strip_mid(af)
    if mid is not None and mid.shape[0] == n_strips:
        return y_cg[owner] + mid[wing_idx, 1]
    out = np.empty(wing_idx.size)
    for k in np.unique(owner):
        sel = np.nonzero(owner == k)[0]
        out[sel] = y_cg[k] + ((np.arange(sel.size) + 0.5) / sel.size - 0.5) * af.wing.span_m
    return out


def _wing_margins(log: dict, af, wing_idx: np.ndarray, k: int) -> np.ndarray:
    """c_l / c_l,max (K, W) of the wing strips ``wing_idx`` (lattice order): the log's ``wing_cl_over_clmax``
    (spanwise order, ``wing_strips``), else ``strip_cl`` over ``strip_cl_max`` (or the wing's c_l,max for a
    log without it); NaN when the log has neither."""
    n_s = np.asarray(log["strip_owner"]).size
    full = np.full((k, n_s), np.nan)
    if "wing_cl_over_clmax" in log and "wing_strips" in log and np.asarray(log["wing_cl_over_clmax"]).shape[0] == k:
        full[:, np.asarray(log["wing_strips"], int)] = np.asarray(log["wing_cl_over_clmax"], float)
        return full[:, wing_idx]
    if "strip_cl" in log and np.asarray(log["strip_cl"]).shape == (k, n_s):
        cl_max = np.asarray(log["strip_cl_max"], float) if "strip_cl_max" in log else np.full(n_s, af.wing.cl_max)
        return np.asarray(log["strip_cl"], float)[:, wing_idx] / cl_max[wing_idx]
    return full[:, wing_idx]


def _flight(log: dict, commands, airframe) -> _Flight:
    af = _airframe(airframe, log)
    cmds = _commands(commands)
    t = np.asarray(log["t_s"], float)
    euler = np.asarray(log["euler_rad"], float)
    n = euler.shape[1]
    if n != af.n:
        raise ValueError(f"the truth log has {n} aircraft, airframe {af.name} has {af.n}")
    m, r = af.root_index, af.formation.right_pitch_reference - 1
    unwrapped = np.unwrap(euler, axis=0)  # roll and yaw through +-180 deg stay continuous
    d_euler = unwrapped - unwrapped[0]
    pos = np.asarray(log["position_ned_m"], float)
    altitude = af.design_point.altitude_m - pos[:, m, 2]
    heading = unwrapped[:, m, 2]
    airspeed = np.asarray(log["airspeed_m_s"], float)
    owner_all = np.asarray(log["strip_owner"], int)
    is_wing = np.asarray(log["strip_is_wing"], bool)
    wing_idx = np.nonzero(is_wing)[0]
    wing_speed = np.asarray(log["strip_airspeed_m_s"], float)[:, wing_idx]
    u = np.asarray(log["u"], float)
    yaw_rate = u[:, 5]
    ph, th = euler[:, m, 0], euler[:, m, 1]
    turn_rate = (u[:, 4] * np.sin(ph) + u[:, 5] * np.cos(ph)) / np.cos(th)
    targets = command_targets(cmds, t, heading[0], altitude[0], airspeed[0, m])
    events = _config(log).get("events", [])
    return _Flight(t, n, m, r, euler, d_euler, altitude, heading, airspeed, wing_speed, owner_all[wing_idx],
                   _span_stations(af, log, wing_idx, owner_all[wing_idx]), _wing_margins(log, af, wing_idx, t.size),
                   np.asarray(log["controls"], float),
                   np.asarray(log["commands"], float), [str(s) for s in np.asarray(log["control_names"])],
                   yaw_rate, turn_rate, _euler_body_rates(t, euler), targets, cmds, af, events,
                   (np.asarray(log["joint_force_n"], float), np.asarray(log["joint_moment_n_m"], float))
                   if "joint_force_n" in log and "joint_moment_n_m" in log else (None, None),
                   np.asarray(log["wind_ned_m_s"], float) if "wind_ned_m_s" in log else None)


def _channels(f: _Flight, kind: str) -> list[int]:
    return [i for i, s in enumerate(f.names) if s.rsplit("_", 1)[0] == kind]


def _shape_differences(f: _Flight, axis: int) -> np.ndarray:
    """The paper's shape differences (K, N) of deviations from trim; the reference columns are zero."""
    d = f.d_euler[..., axis]
    out = np.zeros_like(d)
    for i in range(f.n):
        if axis == 0:
            ref = f.m
        else:
            ref = f.m if i <= f.m else f.r
        out[:, i] = d[:, ref] - d[:, i]
    return _wrap(out)


def _wrap(a):
    """Angles (rad) to [-pi, pi)."""
    return np.remainder(np.asarray(a) + np.pi, 2 * np.pi) - np.pi


def _deg(x) -> float:
    return float(np.degrees(x))


def _command_windows(f: _Flight):
    """(command, t_start, t_end) with the window ending at the next command of the same axis (heading,
    altitude, speed; a pitch step ends at any command: it hands the pitch back) or the end of the log, so
    a heading capture's overshoot is seen even when an altitude change follows it."""
    cmds = f.cmds
    end = float(f.t[-1]) if f.t.size else 0.0
    for i, c in enumerate(cmds):
        nxt = [d.t_s for d in cmds[i + 1:] if d.t_s > c.t_s
               and (c.type == "pitch_step" or d.type == "pitch_step" or d.type == c.type)]
        yield c, c.t_s, (nxt[0] if nxt else end)


def _command_metrics(f: _Flight) -> list[dict]:
    out = []
    for idx, (c, t0, t1) in enumerate(_command_windows(f)):
        d = {"index": idx + 1, **c.as_dict(), "window_end_s": t1}
        i_t = min(int(np.searchsorted(f.t, t0 + 1e-9)), f.t.size - 1)
        if c.type == "pitch_step":
            per = []
            for k in range(f.n):
                per.append(step_response(f.t, f.euler[:, k, 1], t0, t1))
            left, right = per[f.m], per[f.r]
            d["pitch_step_settling_time_s"] = left["settling_time_s"]
            d["pitch_step_right_settling_time_s"] = right["settling_time_s"]
            d["pitch_step_settling_time_all_s"] = (float("nan") if any(math.isnan(p["settling_time_s"]) for p in per)
                                                   else max(p["settling_time_s"] for p in per))
            d["pitch_step_overshoot_pct"] = left["overshoot_pct"]
            d["pitch_step_right_overshoot_pct"] = right["overshoot_pct"]
            d["pitch_step_overshoot_all_pct"] = float(np.nanmax([p["overshoot_pct"] for p in per]))
            d["pitch_step_change_deg"] = _deg(left["step"])
            cmd_left = f.euler[0, f.m, 1] + f.targets["pitch_left_rad"][i_t]
            cmd_right = f.euler[0, f.r, 1] + f.targets["pitch_right_rad"][i_t]
            d["pitch_step_steady_error_deg"] = _deg(cmd_left - left["final"])
            d["pitch_step_right_steady_error_deg"] = _deg(cmd_right - right["final"])
            out.append(d)
            continue
        if c.type == "heading":
            y, target, band, unit, scale = f.heading_rad, f.targets["heading_rad"][i_t], math.radians(HEADING_BAND_DEG), "deg", math.degrees(1.0)
        elif c.type == "altitude":
            y, target, band, unit, scale = f.altitude_m, f.targets["altitude_m"][i_t], ALTITUDE_BAND_M, "m", 1.0
        else:
            y, target, band, unit, scale = f.airspeed[:, f.m], f.targets["airspeed_m_s"][i_t], SPEED_BAND_M_S, "m_s", 1.0
        s = step_response(f.t, y, t0, t1, target=target, band=band)
        p = c.type
        d[f"{p}_reach_time_s"] = s["reach_time_s"]
        d[f"{p}_settling_time_s"] = s["settling_time_s"]
        d[f"{p}_overshoot_{unit}"] = s["overshoot"] * scale
        d[f"{p}_overshoot_pct"] = s["overshoot_pct"]
        last = float(y[min(int(np.searchsorted(f.t, t1 + 1e-9, "right")) - 1, y.size - 1)])
        d[f"{p}_final_error_{unit}"] = (target - last) * scale if math.isfinite(s["initial"]) else float("nan")
        if p == "heading":
            reach = s["reach_time_s"]
            d["heading_mean_turn_rate_deg_s"] = abs(s["step"]) * scale / reach if reach and not math.isnan(reach) else float("nan")
        d["_settle_end_s"] = t0 + (s["settling_time_s"] if not math.isnan(s["settling_time_s"]) else math.inf)
        out.append(d)
    return out


def metrics(truth_log, commands, airframe) -> dict:
    """The metrics of ``summary.json`` (flat, units in the keys; NaN where undefined; per-command results
    under ``commands``; the first command of each type also flat at the top level)."""
    log = load_truth(truth_log)
    f = _flight(log, commands, airframe)
    return _metrics(f)


def _worst_per_aircraft(f: _Flight) -> np.ndarray:
    """Largest c_l / c_l,max over every aircraft's wing strips (K, N); NaN without data."""
    out = np.full((f.t.size, f.n), np.nan)
    for k in range(f.n):
        sel = f.wing_owner == k
        r = f.wing_margin[:, sel]
        if r.size:
            ok = np.isfinite(r).any(axis=1)
            out[ok, k] = np.nanmax(r[ok], axis=1)
    return out


def _stall_metrics(f: _Flight) -> dict:
    """The stall-margin metrics (module docstring); NaN without strip data."""
    nan = float("nan")
    r = f.wing_margin
    out: dict = {}
    per = []
    if r.size == 0 or not np.isfinite(r).any():
        out.update(max_cl_over_clmax=nan, max_cl_over_clmax_aircraft=nan, max_cl_over_clmax_time_s=nan,
                   max_cl_over_clmax_span_m=nan, trim_max_cl_over_clmax=nan, time_cl_over_clmax_above_0_9_s=nan)
        out["max_cl_over_clmax_per_aircraft"] = per
        return out
    flat = np.where(np.isfinite(r), r, -np.inf)
    i, s = np.unravel_index(int(np.argmax(flat)), r.shape)
    out["max_cl_over_clmax"] = float(r[i, s])
    out["max_cl_over_clmax_aircraft"] = int(f.wing_owner[s]) + 1
    out["max_cl_over_clmax_time_s"] = float(f.t[i])
    out["max_cl_over_clmax_span_m"] = float(f.wing_span_m[s])
    out["trim_max_cl_over_clmax"] = float(np.nanmax(r[0])) if np.isfinite(r[0]).any() else nan
    out["time_cl_over_clmax_above_0_9_s"] = _time_where(f.t, (flat > CL_OVER_CLMAX_LIMIT).any(axis=1))
    for k in range(f.n):
        sel = np.nonzero(f.wing_owner == k)[0]
        rk = flat[:, sel]
        if not sel.size or not np.isfinite(rk).any():
            per.append({"aircraft": k + 1, "max_cl_over_clmax": nan, "time_s": nan, "span_m": nan})
            continue
        ik, sk = np.unravel_index(int(np.argmax(rk)), rk.shape)
        per.append({"aircraft": k + 1, "max_cl_over_clmax": float(rk[ik, sk]), "time_s": float(f.t[ik]),
                    "span_m": float(f.wing_span_m[sel[sk]]),
                    "trim_max_cl_over_clmax": float(np.max(rk[0])) if np.isfinite(rk[0]).any() else nan})
    out["max_cl_over_clmax_per_aircraft"] = per
    return out


def _metrics(f: _Flight) -> dict:
    af, t, m = f.af, f.t, f.m
    out: dict = {"airframe": af.name, "duration_s": float(t[-1] - t[0]) if t.size else 0.0, "samples": int(t.size)}
    # ---------------------------------------------------------------- attitude and shape
    bank, pitch = f.d_euler[..., 0], f.d_euler[..., 1]
    out["max_abs_bank_deg"] = _deg(np.abs(f.euler[..., 0]).max())
    out["max_pitch_change_deg"] = _deg(np.abs(pitch).max())
    for name, dev, axis in (("bank", bank, 0), ("pitch", pitch, 1)):
        rel = _wrap(dev - dev[:, m:m + 1])  # relative to the main aircraft, wrapped
        out[f"max_{name}_difference_neighbour_deg"] = _deg(np.abs(_wrap(np.diff(dev, axis=1))).max()) if f.n > 1 else 0.0
        out[f"max_{name}_difference_any_deg"] = _deg((rel.max(axis=1) - rel.min(axis=1)).max())
        out[f"max_{name}_shape_difference_deg"] = _deg(np.abs(_shape_differences(f, axis)).max())
    out["max_yaw_rate_deg_s"] = _deg(np.abs(f.yaw_rate).max())
    out["max_turn_rate_deg_s"] = _deg(np.abs(f.turn_rate).max())
    out["max_yaw_rate_any_aircraft_deg_s"] = _deg(np.abs(f.rates_all[..., 2]).max())
    out["max_roll_rate_deg_s"] = _deg(np.abs(f.rates_all[..., 0]).max())
    out["max_pitch_rate_deg_s"] = _deg(np.abs(f.rates_all[..., 1]).max())
    # ---------------------------------------------------------------- airspeed
    drop = f.wing_speed[0] - f.wing_speed
    k, s = np.unravel_index(int(np.argmax(drop)), drop.shape)
    out["max_local_airspeed_drop_m_s"] = float(drop[k, s])
    out["max_local_airspeed_drop_aircraft"] = int(f.wing_owner[s]) + 1
    out["max_local_airspeed_drop_span_m"] = float(f.wing_span_m[s])
    out["max_local_airspeed_drop_time_s"] = float(t[k])
    out["local_airspeed_margin_m_s"] = AIRSPEED_DROP_LIMIT_M_S - float(drop[k, s])
    out["min_local_airspeed_m_s"] = float(f.wing_speed.min())
    out["max_local_airspeed_m_s"] = float(f.wing_speed.max())
    out.update(_stall_metrics(f))
    v = f.airspeed[:, m]
    out["max_airspeed_error_m_s"] = float(np.abs(v - f.targets["airspeed_m_s"]).max())
    out["max_airspeed_drop_main_m_s"] = float((v[0] - v).max())
    # ---------------------------------------------------------------- surfaces
    lim = math.radians(af.actuators.limit_deg)
    rate_lim = math.radians(af.actuators.rate_limit_deg_s)
    dev = f.controls - f.controls[0]
    rate = np.gradient(f.controls, t, axis=0) if t.size > 1 else np.zeros_like(f.controls)
    surf_idx = []
    for kind in ("flap_left", "flap_right", "elevator", "rudder"):
        surf_idx += _channels(f, kind)
    groups = {"flap": _channels(f, "flap_left") + _channels(f, "flap_right"), "elevator": _channels(f, "elevator"),
              "rudder": _channels(f, "rudder")}
    for g, idx in groups.items():
        out[f"rms_{g}_deflection_deg"] = _deg(_rms(dev[:, idx]))
        out[f"rms_{g}_rate_deg_s"] = _deg(_rms(rate[:, idx]))
        out[f"max_abs_{g}_deflection_deg"] = _deg(np.abs(f.controls[:, idx]).max())
        out[f"max_{g}_rate_deg_s"] = _deg(np.abs(rate[:, idx]).max())
    fl, fr = _channels(f, "flap_left"), _channels(f, "flap_right")
    xi = f.controls[:, fr] - f.controls[:, fl]
    out["rms_aileron_deflection_deg"] = _deg(_rms(xi - xi[0]))
    out["rms_aileron_rate_deg_s"] = _deg(_rms(np.gradient(xi, t, axis=0))) if t.size > 1 else 0.0
    surf = f.controls[:, surf_idx]
    out["time_surface_at_position_limit_s"] = _time_where(t, (np.abs(surf) >= lim - 1e-6).any(axis=1))
    out["time_surface_at_rate_limit_s"] = _time_where(t, (np.abs(rate[:, surf_idx]) >= 0.99 * rate_lim).any(axis=1))
    # ---------------------------------------------------------------- thrust and energy
    ti = _channels(f, "thrust")
    thrust, tcmd = f.controls[:, ti], f.commands[:, ti]
    e = af.engine
    tol = 1e-6 * max(e.thrust_max_n, 1.0)
    sat = ((tcmd >= e.thrust_max_n - tol) | (tcmd <= e.thrust_min_n + tol)
           | (thrust >= e.thrust_max_n - tol) | (thrust <= e.thrust_min_n + tol))
    out["time_thrust_saturated_s"] = _time_where(t, sat.any(axis=1))
    out["thrust_saturated_fraction"] = out["time_thrust_saturated_s"] / out["duration_s"] if out["duration_s"] else 0.0
    out["max_thrust_n"] = float(thrust.max())
    out["max_thrust_command_n"] = float(tcmd.max())
    out["trim_thrust_n"] = float(thrust[0].mean())
    out["trim_thrust_fraction_of_max"] = out["trim_thrust_n"] / e.thrust_max_n
    power = (thrust * f.airspeed).sum(axis=1)
    energy = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t))) if t.size > 1 else 0.0
    out["thrust_energy_j"] = energy
    out["thrust_energy_above_trim_j"] = energy - float(power[0]) * out["duration_s"]
    out["mean_thrust_power_w"] = energy / out["duration_s"] if out["duration_s"] else float(power[0])
    out["max_thrust_power_w"] = float(power.max())
    out["trim_thrust_power_w"] = float(power[0])
    # ---------------------------------------------------------------- joint loads
    non_root = [k for k in range(f.n) if k != m]
    jf, jm = f._log_joint
    if jf is not None and non_root:
        fn = np.linalg.norm(jf[:, non_root], axis=2)
        mn = np.linalg.norm(jm[:, non_root], axis=2)
        out["max_joint_force_n"] = float(fn.max())
        out["max_joint_force_change_n"] = float(np.linalg.norm(jf[:, non_root] - jf[0, non_root], axis=2).max())
        out["max_joint_moment_n_m"] = float(mn.max())
        out["max_joint_yaw_moment_n_m"] = float(np.abs(jm[:, non_root, 2]).max())
    # ---------------------------------------------------------------- guidance errors and commands
    per = _command_metrics(f)
    hold = f.targets["held"].copy()
    transient_h = np.zeros(t.shape, bool)
    transient_psi = np.zeros(t.shape, bool)
    for d in per:
        end = d.pop("_settle_end_s", None)
        if end is None:
            continue
        win = (t >= d["t_s"] - 1e-9) & (t < end)
        if d["type"] == "altitude":
            transient_h |= win
        elif d["type"] == "heading":
            transient_psi |= win
    h_err = f.altitude_m - f.targets["altitude_m"]
    psi_err = f.heading_rad - f.targets["heading_rad"]
    nan = float("nan")
    sel_h, sel_psi = hold & ~transient_h, hold & ~transient_psi
    out["max_altitude_hold_error_m"] = float(np.abs(h_err[sel_h]).max()) if sel_h.any() else nan
    out["rms_altitude_hold_error_m"] = _rms(h_err[sel_h]) if sel_h.any() else nan
    out["max_heading_hold_error_deg"] = _deg(np.abs(psi_err[sel_psi]).max()) if sel_psi.any() else nan
    out["rms_heading_hold_error_deg"] = _deg(_rms(psi_err[sel_psi])) if sel_psi.any() else nan
    out["final_altitude_error_m"] = float(-h_err[-1]) if hold[-1] else nan
    out["final_heading_error_deg"] = _deg(-psi_err[-1]) if hold[-1] else nan
    out["max_altitude_change_m"] = float(np.abs(f.altitude_m - f.altitude_m[0]).max())
    out["max_heading_change_deg"] = _deg(np.abs(f.heading_rad - f.heading_rad[0]).max())
    # ---------------------------------------------------------------- wind
    w = f._log_wind
    if w is not None:
        out["max_wind_speed_m_s"] = float(np.linalg.norm(w, axis=2).max())
        out["max_vertical_wind_m_s"] = float(np.abs(w[..., 2]).max())
    seen = set()
    for d in per:
        if d["type"] in seen:
            continue
        seen.add(d["type"])
        for key, val in d.items():
            if key.startswith(d["type"] + "_"):
                out[key] = val
    out["commands"] = per
    return out


# --------------------------------------------------------------------------- what the paper reports
_R = "requirements"
PAPER_REFERENCE: dict[str, dict[str, tuple[str, str]]] = {
    _R: {
        "max_local_airspeed_drop_m_s": ("<= 1.198 (stall margin at 90 % of C_Lmax)", "Sect. 3.1"),
        "max_cl_over_clmax": ("<= 0.9 (90 % of C_Lmax; here local, every wing strip)", "Sect. 3.1"),
        "max_yaw_rate_deg_s": ("<= 0.64 (1.198 m/s over the half span)", "Sect. 3.1"),
        "trim_thrust_fraction_of_max": ("about 0.5 (engines at half power in steady flight)", "Sect. 3.2.2"),
    },
    "S1": {
        "pitch_step_settling_time_s": ("within 20 (steady value reached)", "Sect. 3.2.2, Fig. 7"),
        "pitch_step_settling_time_all_s": ("all pitch angles respond simultaneously", "Sect. 3.2.2, Fig. 7"),
        "pitch_step_steady_error_deg": ("a steady error occurs (value not given)", "Sect. 3.2.2, Fig. 7"),
        "time_thrust_saturated_s": ("> 0: thrust exceeds the engine limits", "Sect. 3.2.2, Fig. 7"),
        "max_thrust_command_n": ("above the engine limit", "Sect. 3.2.2, Fig. 7"),
        "rms_elevator_deflection_deg": ("low, no high-frequency deflections", "Sect. 3.2.2, Fig. 7"),
        "rms_flap_deflection_deg": ("low amounts and frequencies", "Sect. 3.2.2, Fig. 7"),
        "max_bank_shape_difference_deg": ("very low", "Sect. 3.2.2, Fig. 7"),
        "max_local_airspeed_drop_m_s": ("very low (<= 1.198 required)", "Sect. 3.2.2, Fig. 7; Sect. 3.1"),
    },
    "S2": {
        "max_bank_shape_difference_deg": ("small; bank of AC1 and AC3 move opposite", "Sect. 3.2.2, Fig. 8"),
        "max_pitch_shape_difference_deg": ("small and acceptable", "Sect. 3.2.2, Fig. 8"),
        "max_abs_bank_deg": ("very small", "Sect. 3.2.2, Fig. 8"),
        "max_local_airspeed_drop_m_s": ("very low (<= 1.198 required)", "Sect. 3.2.2, Fig. 8; Sect. 3.1"),
        "max_thrust_power_w": ("thrust changes very low", "Sect. 3.2.2, Fig. 8"),
        "max_abs_flap_deflection_deg": ("very high on AC3 (acceptable at low speed)", "Sect. 3.2.2, Fig. 8"),
        "max_vertical_wind_m_s": ("6.36 (1 - cos gust on AC2, length 25 chords)", "Sect. 3.2.2, Eq. 32"),
    },
    "S3": {
        "heading_reach_time_s": ("about 160 (95 deg command; Fig. 9's caption says 90 deg)", "Sect. 3.3, Fig. 9"),
        "heading_mean_turn_rate_deg_s": ("0.56 (yaw rate)", "Sect. 3.3, Fig. 9"),
        "max_yaw_rate_deg_s": ("0.56 (<= 0.64 required)", "Sect. 3.3, Fig. 9; Sect. 3.1"),
        "heading_overshoot_deg": ("small (value not given)", "Sect. 3.3, Fig. 9"),
        "heading_settling_time_s": ("low-frequency, well-damped oscillations at capture", "Sect. 3.3, Fig. 9"),
        "max_abs_bank_deg": ("<= 1 (bank command bound)", "Sect. 3.3"),
        "max_pitch_difference_any_deg": ("left and right pitch react opposite to each other", "Sect. 3.3, Fig. 9"),
    },
    "S4": {
        "max_pitch_change_deg": ("<= 2 commanded (5 m of error commands 2 deg)", "Sect. 3.3 (S4 itself is ours)"),
    },
    "S5": {},
}
"""Per scenario: metric -> (what the paper reports, where). ``requirements`` apply to every run."""

PAPER_SCENARIO_NOTE = {
    "S1": "Paper Fig. 7: inner loop alone, left and right pitch command +5 deg.",
    "S2": "Paper Fig. 8: inner loop alone, vertical 1 - cos gust on AC2 (U = 6.36 m/s, 25 chords, 33.15 m/s).",
    "S3": "Paper Fig. 9: guidance loops, heading command 95 deg (the caption says 90 deg).",
    "S4": "Not in the paper (ours): altitude step +50 m with the guidance loops.",
    "S5": "Not in the paper (ours): moderate Dryden turbulence, 10 min, altitude and heading hold.",
}


def paper_reference_for(paper_reference) -> tuple[dict, str]:
    """(metric -> (paper, source), note) of a scenario id ("S1".."S5"), a dict, or None (requirements only)."""
    ref = dict(PAPER_REFERENCE[_R])
    note = ""
    if isinstance(paper_reference, str):
        key = paper_reference.upper()
        if key not in PAPER_REFERENCE:
            raise ValueError(f"unknown paper reference {paper_reference!r} (one of S1..S5)")
        ref.update(PAPER_REFERENCE[key])
        note = PAPER_SCENARIO_NOTE.get(key, "")
    elif isinstance(paper_reference, dict):
        ref.update(paper_reference)
    return ref, note


# --------------------------------------------------------------------------- plots
def _png(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    with atomic_write(path) as fh:
        fh.write(buf.getvalue())


def _marks(ax, f: _Flight) -> None:
    for c in f.cmds:
        ax.axvline(c.t_s, color="0.4", ls="--", lw=0.8)
    for ev in f.events:
        ax.axvline(float(ev[0]), color="tab:red", ls=":", lw=0.8)


def _all_aircraft(ax, f: _Flight, t, y, ylabel, legend=False, skip=()):
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab10")
    for k in range(f.n):
        if k in skip:
            continue
        ax.plot(t, y[:, k], color=cmap(k % 10), lw=1.0, label=f"AC{k + 1}")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _marks(ax, f)
    if legend:
        ax.legend(ncol=min(f.n, 5), fontsize=7, loc="best")


def plot_flight(f: _Flight, out_dir: Path) -> list[str]:
    """One PNG per topic, every aircraft in each (paper Figs. 7-9 style); returns the file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = f.t
    d = np.degrees
    files = []

    def new(rows, title):
        fig, axes = plt.subplots(rows, 1, figsize=(8, 2.4 * rows + 0.6), sharex=True, squeeze=False)
        fig.suptitle(f"{f.af.name}: {title}", fontsize=10)
        return fig, axes[:, 0]

    def done(fig, axes, name):
        axes[-1].set_xlabel("time (s)")
        fig.tight_layout()
        _png(fig, out_dir / name)
        plt.close(fig)
        files.append(name)

    # pitch
    fig, ax = new(2, "pitch angles and pitch differences")
    _all_aircraft(ax[0], f, t, d(f.euler[..., 1]), "pitch Theta (deg)", legend=True)
    if any(c.type == "pitch_step" for c in f.cmds):
        ax[0].plot(t, d(f.euler[0, f.m, 1] + f.targets["pitch_left_rad"]), "k--", lw=1.2, label="cmd left")
        ax[0].plot(t, d(f.euler[0, f.r, 1] + f.targets["pitch_right_rad"]), "k:", lw=1.2, label="cmd right")
        ax[0].legend(ncol=6, fontsize=7)
    _all_aircraft(ax[1], f, t, d(_shape_differences(f, 1)), "dTheta_i (deg)", skip=(f.m, f.r))
    done(fig, ax, "pitch.png")
    # bank
    fig, ax = new(2, "bank angles and bank differences")
    _all_aircraft(ax[0], f, t, d(f.euler[..., 0]), "bank Phi (deg)", legend=True)
    _all_aircraft(ax[1], f, t, d(_shape_differences(f, 0)), "dPhi_i = Phi_main - Phi_i (deg)", skip=(f.m,))
    done(fig, ax, "bank.png")
    # airspeed
    fig, ax = new(2, "airspeed at the CGs and lowest local airspeed along the span")
    _all_aircraft(ax[0], f, t, f.airspeed, "V at CG (m/s)", legend=True)
    drop = f.wing_speed - f.wing_speed[0]
    low = np.stack([drop[:, f.wing_owner == k].min(axis=1) if np.any(f.wing_owner == k) else np.zeros(t.size)
                    for k in range(f.n)], axis=1)
    _all_aircraft(ax[1], f, t, low, "lowest local V - trim (m/s)")
    lim_line = ax[1].axhline(-AIRSPEED_DROP_LIMIT_M_S, color="k", ls="-.", lw=1, label="limit -1.198 m/s")
    ax[1].legend(handles=[lim_line], fontsize=7)
    done(fig, ax, "airspeed.png")
    # local airspeed along the span
    fig, axs = plt.subplots(1, 1, figsize=(8, 3.4))
    order = np.argsort(f.wing_span_m)
    ys = f.wing_span_m[order]
    axs.plot(ys, f.wing_speed[0, order], "k-", lw=1, label="trim (t = 0)")
    axs.plot(ys, f.wing_speed.min(axis=0)[order], "tab:blue", lw=1, label="lowest in the run")
    axs.plot(ys, f.wing_speed.max(axis=0)[order], "tab:orange", lw=1, label="highest in the run")
    axs.plot(ys, f.wing_speed[0, order] - AIRSPEED_DROP_LIMIT_M_S, "k-.", lw=0.8, label="trim - 1.198 m/s")
    axs.set_xlabel("spanwise station from the formation centre (m, at t = 0)")
    axs.set_ylabel("local airspeed (m/s)")
    axs.grid(True, alpha=0.3)
    axs.legend(fontsize=7)
    axs.set_title(f"{f.af.name}: local airspeed along the span (wing strips)", fontsize=10)
    fig.tight_layout()
    _png(fig, out_dir / "airspeed_span.png")
    plt.close(fig)
    files.append("airspeed_span.png")
    # stall margin along the span over time
    if np.isfinite(f.wing_margin).any():
        files.append(plot_stall_margin(f, out_dir))
    # surfaces
    fig, ax = new(4, "control surface deflections")
    for a, kind, label in zip(ax, ("elevator", "flap_left", "flap_right", "rudder"),
                              ("elevator eta (deg)", "left flap (deg)", "right flap (deg)", "rudder zeta (deg)")):
        idx = _channels(f, kind)
        _all_aircraft(a, f, t, d(f.controls[:, idx]), label, legend=(kind == "elevator"))
    done(fig, ax, "surfaces.png")
    # thrust
    fig, ax = new(2, "thrust and propulsive power")
    ti = _channels(f, "thrust")
    _all_aircraft(ax[0], f, t, f.controls[:, ti], "thrust F (N)", legend=True)
    ax[0].plot(t, f.commands[:, ti].max(axis=1), color="k", ls=":", lw=0.8, label="highest command")
    for lim in (f.af.engine.thrust_min_n, f.af.engine.thrust_max_n):
        ax[0].axhline(lim, color="k", ls="-.", lw=0.8)
    power = (f.controls[:, ti] * f.airspeed).sum(axis=1)
    ax[1].plot(t, power / 1e3, "k", lw=1)
    ax[1].set_ylabel("sum F_k V_k (kW)")
    ax[1].grid(True, alpha=0.3)
    _marks(ax[1], f)
    done(fig, ax, "thrust.png")
    # altitude
    fig, ax = new(2, "altitude")
    ax[0].plot(t, f.altitude_m, "k", lw=1.2, label=f"AC{f.m + 1}")
    ax[0].plot(t, f.targets["altitude_m"], "k--", lw=1, label="target")
    ax[0].set_ylabel("altitude H (m)")
    ax[0].legend(fontsize=7)
    ax[0].grid(True, alpha=0.3)
    _marks(ax[0], f)
    climb = np.gradient(f.altitude_m, t) if t.size > 1 else np.zeros(t.size)
    ax[1].plot(t, climb, "k", lw=1)
    ax[1].set_ylabel("climb rate (m/s)")
    ax[1].grid(True, alpha=0.3)
    _marks(ax[1], f)
    done(fig, ax, "altitude.png")
    # heading
    fig, ax = new(2, "heading (azimuth)")
    _all_aircraft(ax[0], f, t, d(f.euler[0, :, 2] + f.d_euler[..., 2]), "heading Psi (deg)", legend=True)
    ax[0].plot(t, d(f.targets["heading_rad"]), "k--", lw=1.2, label="target")
    ax[1].plot(t, d(f.targets["heading_rad"] - f.heading_rad), "k", lw=1)
    ax[1].set_ylabel("Psi_target - Psi_main (deg)")
    ax[1].grid(True, alpha=0.3)
    _marks(ax[1], f)
    done(fig, ax, "heading.png")
    # yaw rate
    fig, ax = new(1, "yaw rate")
    _all_aircraft(ax[0], f, t, d(f.rates_all[..., 2]), "yaw rate r (deg/s)", legend=False)
    ax[0].plot(t, d(f.yaw_rate), "k", lw=1.6, label=f"AC{f.m + 1} (formation)")
    for s in (-1, 1):
        ax[0].axhline(s * YAW_RATE_LIMIT_DEG_S, color="k", ls="-.", lw=0.8)
    ax[0].legend(fontsize=7)
    done(fig, ax, "yaw_rate.png")
    # joint loads
    jf, jm = f._log_joint
    if jf is not None:
        fig, ax = new(2, "joint loads (parent on child, child axes)")
        _all_aircraft(ax[0], f, t, np.linalg.norm(jf, axis=2), "|joint force| (N)", legend=True, skip=(f.m,))
        _all_aircraft(ax[1], f, t, jm[..., 2], "joint yaw moment (N m)", skip=(f.m,))
        done(fig, ax, "joint_loads.png")
    return files


STALL_PLOT_MAX_COLUMNS = 1500
"""Time columns of the span x time map of stall_margin.png (longer logs: the largest value of each block)."""


def plot_stall_margin(f: _Flight, out_dir: Path, name: str = "stall_margin.png") -> str:
    """``stall_margin.png``: c_l / c_l,max of the wing strips along the span over time (map), and the worst
    strip of every aircraft over time with the 0.9 (paper) and 1.0 (stall) lines; returns the file name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = f.t
    order = np.argsort(f.wing_span_m, kind="stable")
    ys = f.wing_span_m[order]
    r = f.wing_margin[:, order]
    block = max(1, int(math.ceil(t.size / STALL_PLOT_MAX_COLUMNS)))
    if block > 1:  # keep the peaks: the largest value of each block of samples
        n_b = t.size // block
        tm = t[:n_b * block].reshape(n_b, block)[:, 0]
        rm = np.nanmax(r[:n_b * block].reshape(n_b, block, -1), axis=1)
    else:
        tm, rm = t, r
    worst = _worst_per_aircraft(f)
    top = max(1.0, float(np.nanmax(r)))
    fig, ax = plt.subplots(2, 1, figsize=(8, 7.0), sharex=True, gridspec_kw={"height_ratios": [3, 2]},
                           layout="constrained")
    fig.suptitle(f"{f.af.name}: local stall margin c_l / c_l,max of the wing strips "
                 f"(white: {CL_OVER_CLMAX_LIMIT:g} contour and joints)", fontsize=10)
    mesh = ax[0].pcolormesh(tm, ys, rm.T, shading="nearest", cmap="viridis", vmin=min(0.0, float(np.nanmin(r))),
                            vmax=top)
    cb = fig.colorbar(mesh, ax=ax[0], location="top", pad=0.02, fraction=0.06, aspect=40)
    cb.set_label("c_l / c_l,max", fontsize=8)
    if np.nanmax(r) > CL_OVER_CLMAX_LIMIT:
        ax[0].contour(tm, ys, rm.T, levels=[CL_OVER_CLMAX_LIMIT], colors="w", linewidths=0.8)
    for k in range(f.n):  # joints between the aircraft
        sel = f.wing_owner[order] == k
        if k and sel.any():
            ax[0].axhline(ys[sel][0] - 0.5 * (ys[sel][0] - ys[np.nonzero(sel)[0][0] - 1]), color="w", lw=0.4, alpha=0.6)
    ax[0].set_ylabel("spanwise station (m, t = 0)")
    _marks(ax[0], f)
    _all_aircraft(ax[1], f, t, worst, "worst strip c_l / c_l,max", legend=True)
    ax[1].axhline(CL_OVER_CLMAX_LIMIT, color="k", ls="-.", lw=0.8)
    ax[1].axhline(1.0, color="tab:red", ls="-", lw=0.8)
    ax[1].set_xlabel("time (s)")
    _png(fig, out_dir / name)
    plt.close(fig)
    return name


# --------------------------------------------------------------------------- the report page
def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.4e}"
    return str(v)


def _table_rows(summary: dict, ref: dict) -> list[tuple[str, str, str, str]]:
    keys = [k for k, v in summary.items() if k != "commands" and not isinstance(v, (dict, list))]
    first = [k for k in ref if k in summary] + [k for k in ref if k not in summary]
    rows = []
    for k in first + [k for k in keys if k not in ref]:
        paper, source = ref.get(k, ("not reported", ""))
        rows.append((k, _fmt(summary.get(k, "not computed")), paper, source))
    return rows


def _stall_rows(summary: dict) -> list[tuple[str, str, str, str]]:
    return [(str(d["aircraft"]), _fmt(d.get("max_cl_over_clmax")), _fmt(d.get("time_s")), _fmt(d.get("span_m")))
            for d in summary.get("max_cl_over_clmax_per_aircraft", [])]


def _stall_markdown(summary: dict) -> list[str]:
    rows = _stall_rows(summary)
    if not rows:
        return []
    lines = ["", "## Local stall margin", "",
             f"Largest c_l / c_l,max of any wing strip: {_fmt(summary.get('max_cl_over_clmax'))} (AC"
             f"{_fmt(summary.get('max_cl_over_clmax_aircraft'))} at t = {_fmt(summary.get('max_cl_over_clmax_time_s'))} s, "
             f"station {_fmt(summary.get('max_cl_over_clmax_span_m'))} m); the paper's limit is "
             f"{CL_OVER_CLMAX_LIMIT:g}, 1 is the local stall. Per aircraft (worst wing strip):", "",
             "| aircraft | max c_l / c_l,max | time (s) | spanwise station (m) |", "| --- | --- | --- | --- |"]
    lines += [f"| AC{a} | {v} | {t} | {y} |" for a, v, t, y in rows]
    return lines


def _markdown(summary: dict, ref: dict, note: str, files: list[str], f: _Flight, title: str) -> str:
    lines = [f"# Flight report: {title}", "", f"Airframe `{f.af.name}`, {summary['duration_s']:.1f} s simulated, "
             f"{summary['samples']} samples.", ""]
    if note:
        lines += [note, ""]
    if f.cmds:
        lines += ["Ground-station commands:", ""] + [f"- {c.describe()}" for c in f.cmds] + [""]
    if f.events:
        lines += ["SITL events:", ""] + [f"- t = {float(e[0]):g} s: {e[1]}" for e in f.events] + [""]
    lines += ["Dashed grey lines: commands; dotted red lines: SITL events. Definitions of the metrics: "
              "`sitl/report.py`.", "", "## Metrics against the paper", "",
              "| metric | this run | paper | source |", "| --- | --- | --- | --- |"]
    lines += [f"| `{k}` | {v} | {p} | {s} |" for k, v, p, s in _table_rows(summary, ref)]
    lines += _stall_markdown(summary)
    if summary.get("commands"):
        lines += ["", "## Per command", ""]
        for d in summary["commands"]:
            body = ", ".join(f"`{k}` = {_fmt(v)}" for k, v in d.items() if k not in ("index", "type", "t_s"))
            lines.append(f"- command {d['index']} ({d['type']} at {d['t_s']:g} s): {body}")
    lines += ["", "## Plots", ""]
    for name in files:
        lines += [f"![{name[:-4]}]({name})", ""]
    return "\n".join(lines) + "\n"


def _html(summary: dict, ref: dict, note: str, files: list[str], f: _Flight, title: str) -> str:
    e = html.escape
    rows = "\n".join(f"<tr><td><code>{e(k)}</code></td><td>{e(v)}</td><td>{e(p)}</td><td>{e(s)}</td></tr>"
                     for k, v, p, s in _table_rows(summary, ref))
    cmds = "".join(f"<li>{e(c.describe())}</li>" for c in f.cmds)
    evs = "".join(f"<li>t = {float(x[0]):g} s: {e(str(x[1]))}</li>" for x in f.events)
    imgs = "\n".join(f'<p><img src="{e(n)}" alt="{e(n)}" style="max-width:100%"></p>' for n in files)
    stall = "".join(f"<tr><td>AC{e(a)}</td><td>{e(v)}</td><td>{e(t)}</td><td>{e(y)}</td></tr>"
                    for a, v, t, y in _stall_rows(summary))
    stall = ("<h2>Local stall margin</h2>\n<table><tr><th>aircraft</th><th>max c_l / c_l,max</th><th>time (s)</th>"
             f"<th>spanwise station (m)</th></tr>\n{stall}\n</table>\n") if stall else ""
    return (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{e(title)}</title>"
            "<style>body{font-family:sans-serif;max-width:60em;margin:auto}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}</style></head><body>\n"
            f"<h1>Flight report: {e(title)}</h1>\n<p>Airframe <code>{e(f.af.name)}</code>, "
            f"{summary['duration_s']:.1f} s simulated, {summary['samples']} samples.</p>\n"
            + (f"<p>{e(note)}</p>\n" if note else "")
            + (f"<p>Ground-station commands:</p><ul>{cmds}</ul>\n" if cmds else "")
            + (f"<p>SITL events:</p><ul>{evs}</ul>\n" if evs else "")
            + "<h2>Metrics against the paper</h2>\n<table><tr><th>metric</th><th>this run</th><th>paper</th>"
            f"<th>source</th></tr>\n{rows}\n</table>\n{stall}<h2>Plots</h2>\n{imgs}\n</body></html>\n")


def write_report(run_dir, truth_log_path, commands, airframe, paper_reference=None, title: str | None = None) -> dict:
    """Write ``summary.json``, the PNG plots, ``report.md`` and ``report.html`` into ``run_dir`` (atomic
    writes). ``commands``: Command list or a scenario file path; ``airframe``: Airframe, name or None (the
    log's); ``paper_reference``: "S1".."S5", a dict metric -> (paper, source), or None. Returns the summary
    with ``files``: the names written."""
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = load_truth(truth_log_path)
    f = _flight(log, commands, airframe)
    summary = _metrics(f)
    ref, note = paper_reference_for(paper_reference)
    files = plot_flight(f, out)
    title = title or (paper_reference if isinstance(paper_reference, str) else Path(str(truth_log_path)).stem
                      if not isinstance(truth_log_path, dict) else "run")
    data = _jsonable(summary)
    data["paper_reference"] = {k: {"paper": p, "source": s} for k, (p, s) in ref.items()}
    data["files"] = files + ["report.md", "report.html", "summary.json"]
    with atomic_write(out / "summary.json", "w") as fh:
        json.dump(data, fh, indent=1, allow_nan=False)
    with atomic_write(out / "report.md", "w") as fh:
        fh.write(_markdown(summary, ref, note, files, f, title))
    with atomic_write(out / "report.html", "w") as fh:
        fh.write(_html(summary, ref, note, files, f, title))
    return data


def scenario_id(path) -> str | None:
    """"S1".."S5" if a scenario file's name is one of the reference scenarios, else None."""
    stem = Path(str(path)).stem.upper()
    return stem if stem in PAPER_SCENARIO_NOTE else None


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.jobs.report RUN_DIR [--log FILE] [--scenario FILE] [--airframe NAME] [--paper S1..S5|none]``.

    Defaults: the log is ``RUN_DIR/truth.npz`` (else the only ``*.npz`` in RUN_DIR); the scenario (for the
    commands) is ``RUN_DIR/scenario.toml`` if present, else the path in the log's ``config_json``; the
    airframe is the log's; the paper reference is the scenario's name if it is S1..S5."""
    p = argparse.ArgumentParser(prog="python -m sitl.jobs.report", description="rebuild the flight report of a run folder")
    p.add_argument("run_dir")
    p.add_argument("--log", help="truth log .npz (default RUN_DIR/truth.npz)")
    p.add_argument("--scenario", help="scenario TOML with the [[command]] tables flown")
    p.add_argument("--airframe", help="airframe name or TOML path (default: the log's)")
    p.add_argument("--paper", help="paper reference S1..S5, or none (default: from the scenario's name)")
    a = p.parse_args(argv)
    run = Path(a.run_dir)
    try:
        log_path = Path(a.log) if a.log else run / "truth.npz"
        if not a.log and not log_path.exists():
            found = sorted(run.glob("*.npz"))
            if len(found) != 1:
                raise FileNotFoundError(f"{run}: no truth.npz and {len(found)} .npz files (give --log)")
            log_path = found[0]
        log = load_truth(log_path)
        scen = a.scenario
        if scen is None:
            scen = run / "scenario.toml" if (run / "scenario.toml").exists() else _config(log).get("scenario")
        commands = load_commands(scen) if scen else []
        paper = a.paper if a.paper else (scenario_id(scen) if scen else None)
        paper = None if paper and paper.lower() == "none" else paper
        title = f"{Path(str(scen)).stem}" if scen else log_path.stem
        summary = write_report(run, log, commands, a.airframe, paper, title=title)
    except (CommandError, ValueError, OSError) as exc:
        print(f"python -m sitl.jobs.report: error: {exc}", file=sys.stderr)
        return 2
    print(f"report in {run}/: {', '.join(summary['files'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
