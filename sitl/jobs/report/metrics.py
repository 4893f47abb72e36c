"""Metrics of a flight from its ground-truth log (``summary.json``; every key carries its unit).

Definitions of the metrics (every key carries its unit):

- step responses: the window of a command runs from its time to the next command's of the same axis (or
  the end of the log). Pitch steps: the final value is the mean over the last 10 % of the window (the inner loop leaves a
  steady error, paper Sect. 3.2.2); the *settling time* is the last entry into a band of +-5 % of the
  step (final - initial) around the final value; the *overshoot* is the largest excursion beyond the
  final value in the direction of the step, in % of the step. Heading, altitude and speed steps: the band
  is fixed around the target (+-1 deg, +-1 m, +-0.1 m/s); *reach time* = first entry, *settling time* =
  last entry, provided the response then stays in the band for at least ``SETTLE_DWELL_S`` (20 s) before
  the window ends (else NaN: not shown to have settled; a climb that enters the band just before the
  end of the log has not settled), overshoot beyond the target. Heading errors are wrapped to +-180 deg.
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
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.jobs.report.commands import Command, command_targets, load_commands

# bands of the step-response metrics
PITCH_BAND_FRACTION = 0.05
HEADING_BAND_DEG = 1.0
ALTITUDE_BAND_M = 1.0
SPEED_BAND_M_S = 0.1
FINAL_FRACTION = 0.1
SETTLE_DWELL_S = 20.0
"""A target-band response (heading, altitude, speed) has settled only if it stays in its band this long."""

AIRSPEED_DROP_LIMIT_M_S = 1.198  # paper Sect. 3.1
CL_OVER_CLMAX_LIMIT = 0.9  # paper Sect. 3.1: the wing stays below 90 % of C_Lmax
YAW_RATE_LIMIT_DEG_S = 0.64  # paper Sect. 3.1


# --------------------------------------------------------------------------- truth log
def load_truth(truth_log) -> dict:
    """The arrays of a truth log (a path to the .h5 or .npz, or a dict of arrays as TruthLog.arrays() gives)."""
    if isinstance(truth_log, dict):
        return truth_log
    from sitl.executive.truthlog import read_truth

    return read_truth(truth_log)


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
                  band_fraction: float = PITCH_BAND_FRACTION, final_fraction: float = FINAL_FRACTION,
                  dwell_s: float = 0.0) -> dict:
    """Step metrics of ``y`` over the window [t0, t1]: initial (last sample at or before t0), final (mean of
    the last ``final_fraction`` of the window), the band (``band`` if given, else ``band_fraction`` x |step|)
    around ``target`` (default: the final value); settling = last entry into the band, reach = first entry
    (s after t0; NaN if the band is not reached or left again at the window's end, and settling NaN too
    when the last entry leaves less than ``dwell_s`` of the window in the band); overshoot beyond the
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
        if tw[-1] - tw[last_out + 1] < dwell_s:
            settling = nan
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


def _max_pair_difference(a) -> float:
    """Largest |wrap(a_i - a_j)| over every pair of columns and every row of ``a`` (K, N) (rad): the largest
    angle between any two aircraft, never more than pi (max - min of wrapped angles can reach 2 pi)."""
    a = np.asarray(a, float)
    best = 0.0
    for i in range(a.shape[1] - 1):
        best = max(best, float(np.abs(_wrap(a[:, i + 1:] - a[:, i:i + 1])).max()))
    return best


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
        if c.type == "heading":  # the heading as the nearest turn to the target (no 360 deg errors)
            y = target + _wrap(y - target)
        s = step_response(f.t, y, t0, t1, target=target, band=band, dwell_s=SETTLE_DWELL_S)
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
    out["max_abs_bank_main_deg"] = _deg(np.abs(f.euler[:, m, 0]).max())  # the bank the laws command (BANK_LIM)
    out["max_pitch_change_deg"] = _deg(np.abs(pitch).max())
    for name, dev, axis in (("bank", bank, 0), ("pitch", pitch, 1)):
        out[f"max_{name}_difference_neighbour_deg"] = _deg(np.abs(_wrap(np.diff(dev, axis=1))).max()) if f.n > 1 else 0.0
        out[f"max_{name}_difference_any_deg"] = _deg(_max_pair_difference(dev))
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
    psi_err = _wrap(f.heading_rad - f.targets["heading_rad"])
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
