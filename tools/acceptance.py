"""Acceptance flights: every case flown on the full stack, judged against the acceptance limits.

Usage: python tools/acceptance.py [--airframe hale10|demo3] [--cases S1,S2,...] [--controller FILE]
                                  [--aero linear|polar] [--out DIR] [--quick]

Each case is one ``sitl.jobs.fly.fly(...)`` flight (SITL and autopilot as two processes in lockstep, estimator
and MAVLink in the loop, the scripted ground station flying the scenario's commands). The tool reads the
run's ``summary.json`` metrics (sitl.jobs.report.metrics) and computes what they lack from its ``truth.h5``
(sitl.executive.truthlog), prints a PASS/FAIL table and writes ``acceptance.json`` into the output folder
(atomically: a temporary file, then a rename). Exit code 0 when every case passes, 1 otherwise.

Cases (scenario files in params/scenarios/; demo3 takes params/scenarios/demo3/NAME.toml where it exists:
the gusts and the turbulence scaled to its size, the rest is the same file):

| case | scenario | limits |
| --- | --- | --- |
| S1 | +5 deg pitch step | steady within 20 s (all aircraft; thrust saturation allowed, reported); bank differences <= 1 deg |
| S2, S2_AC1, S2_AC5 | 1 - cos gust on AC2 / AC1 (tip) / AC5 (root) | bank difference <= 6 deg; below 0.5 deg within 30 s after the gust; no surface at its limit for more than 2 s |
| S3 | heading +95 deg | within 2 deg of the target in <= 160 s (settled there); overshoot <= 3 deg; yaw rate <= 0.64 deg/s; local airspeed drop <= 1.198 m/s |
| S3_reversal | +60 deg, then original - 60 deg while turning | starts turning back within 10 s (the lag: second command -> yaw rate changes sign); overshoot, yaw rate, airspeed drop as S3; within 2 deg of the final target at the end |
| S5_1p5 | Dryden 1.5 m/s rms, 10 min | bank differences <= 5 deg; altitude within +-30 m; heading within +-5 deg |

demo3 (3 aircraft): S2_AC5 has no meaning (demo3's root, AC2, is S2 itself); it flies S2_AC3 (the other tip)
instead. Its gust: 6.36 x 14 / 33.15 = 2.686 m/s over 25 chords of 0.25 m; its turbulence 1.5 x 14 / 33.15
= 0.633 m/s rms. Its limits are hale10's (the angles, times and the autopilot's 0.64 deg/s and 1.198 m/s
parameters are the same on both airframes).

Every case also checks "no departure": the SITL's departure (a joint at its stop or the plant leaving its
range: summary.json's ``departed``, sitl.executive.departure) or bank differences beyond 90 deg is a FAIL
with its time. Definitions (ours, where the limits leave a choice):

* bank differences: the paper's dPhi_i = Phi_main - Phi_i (Eq. 18), deviations from the first sample (trim),
  the largest over the aircraft at each time, wrapped to +-180 deg (as sitl.jobs.report's
  max_bank_shape_difference_deg). The largest difference between any two aircraft (sitl.jobs.report's
  max_bank_difference_any_deg, up to twice as large when neighbours of the main aircraft move opposite)
  is reported beside it and decides a departure (beyond 90 deg);
* S2 "after the gust": from the gust's end on the aircraft it hits (onset + length / design airspeed); the time
  is that of the last sample with a bank difference above 0.5 deg; "at its limit": |deflection| >= limit_deg of
  the airframe's [actuators], the time counted per surface channel (cumulative over the flight), the worst one;
* S1 "steady": sitl.jobs.report's pitch_step_settling_time_all_s (every aircraft's pitch within 5 % of the step
  around its final value, last entry into that band);
* S3 heading: the main aircraft's true heading; the original heading is its mean over the 5 s before the first
  command; "within 2 deg in <= 160 s": the last entry into the 2 deg band after the command (stays there);
  overshoot: beyond the target in the direction of the turn; yaw rate: the main aircraft's body r
  (sitl.jobs.report's max_yaw_rate_deg_s); airspeed drop: sitl.jobs.report's max_local_airspeed_drop_m_s
  (every wing strip);
* S5 altitude and heading: the main aircraft's, from their values at turbulence onset, over the turbulence.

``--quick``: shortened durations (a smoke run of the whole chain); a criterion whose window was not flown
is SKIP (never PASS), and the case's result is then at best SKIP.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from autopilot.interface.atomic import atomic_write  # noqa: E402

SCENARIOS = ROOT / "params" / "scenarios"

LIMITS = {
    "S1_settling_s": 20.0,
    "S1_bank_difference_deg": 1.0,
    "S2_bank_difference_deg": 6.0,
    "S2_recovered_bank_difference_deg": 0.5,
    "S2_recovery_s": 30.0,
    "S2_surface_at_limit_s": 2.0,
    "S3_band_deg": 2.0,
    "S3_settling_s": 160.0,
    "S3_overshoot_deg": 3.0,
    "S3_yaw_rate_deg_s": 0.64,
    "S3_airspeed_drop_m_s": 1.198,
    "S3_reversal_lag_s": 10.0,
    "S5_bank_difference_deg": 5.0,
    "S5_altitude_m": 30.0,
    "S5_heading_deg": 5.0,
    "departure_bank_difference_deg": 90.0,
}
"""The acceptance limits (the issue's); every airframe's."""


@dataclass(frozen=True)
class Case:
    name: str
    kind: str  # S1 | S2 | S3 | S3_reversal | S5
    quick_duration_s: float
    what: str


CASES = {
    "S1": Case("S1", "S1", 46.0, "+5 deg pitch step"),
    "S2": Case("S2", "S2", 55.0, "1 - cos gust on AC2"),
    "S2_AC1": Case("S2_AC1", "S2", 55.0, "1 - cos gust on AC1 (tip)"),
    "S2_AC5": Case("S2_AC5", "S2", 55.0, "1 - cos gust on AC5 (root)"),
    "S2_AC3": Case("S2_AC3", "S2", 55.0, "1 - cos gust on AC3 (demo3: the other tip)"),
    "S3": Case("S3", "S3", 50.0, "heading +95 deg"),
    "S3_reversal": Case("S3_reversal", "S3_reversal", 75.0, "heading +60, then original - 60 deg"),
    "S5_1p5": Case("S5_1p5", "S5", 50.0, "Dryden turbulence 1.5 m/s rms (scaled), 10 min"),
}
AIRFRAME_CASES = {
    "hale10": ["S1", "S2", "S2_AC1", "S2_AC5", "S3", "S3_reversal", "S5_1p5"],
    "demo3": ["S1", "S2", "S2_AC1", "S2_AC3", "S3", "S3_reversal", "S5_1p5"],
}


def cases_for(airframe: str) -> list[str]:
    return list(AIRFRAME_CASES.get(airframe, AIRFRAME_CASES["hale10"]))


def scenario_file(airframe: str, case: str) -> Path:
    """params/scenarios/AIRFRAME/CASE.toml where it exists (demo3's scaled gusts), else params/scenarios/CASE.toml."""
    own = SCENARIOS / airframe / f"{case}.toml"
    return own if own.is_file() else SCENARIOS / f"{case}.toml"


# --------------------------------------------------------------------------- metrics from the truth log
def _wrap_deg(a):
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


def bank_difference_history(euler_rad: np.ndarray) -> np.ndarray:
    """Largest bank difference (deg) between any two aircraft at every sample, deviations from the first
    sample, wrapped to +-180 deg. ``euler_rad``: (K, N, 3)."""
    phi = np.degrees(np.unwrap(np.asarray(euler_rad, float)[..., 0], axis=0))
    d = phi - phi[0]
    out = np.zeros(d.shape[0])
    for i in range(d.shape[1]):
        out = np.maximum(out, np.abs(_wrap_deg(d - d[:, i:i + 1])).max(axis=1))
    return out


def shape_difference_history(euler_rad: np.ndarray, root: int) -> np.ndarray:
    """The paper's bank differences (Eq. 18): the largest |dPhi_i| = |Phi_main - Phi_i| (deg) at every
    sample, deviations from the first sample, wrapped to +-180 deg. ``euler_rad``: (K, N, 3)."""
    phi = np.degrees(np.unwrap(np.asarray(euler_rad, float)[..., 0], axis=0))
    d = phi - phi[0]
    return np.abs(_wrap_deg(d[:, root:root + 1] - d)).max(axis=1)


def time_at_limit_per_channel(t, controls, names, limit_deg) -> tuple[float, str]:
    """(s, channel) the surface longest at its position limit, cumulative over the flight."""
    t = np.asarray(t, float)
    if t.size < 2:
        return 0.0, ""
    lim = math.radians(limit_deg) - 1e-6
    dt = np.diff(t)
    best, which = 0.0, ""
    for j, n in enumerate(names):
        if str(n).startswith("thrust"):
            continue
        at = np.abs(np.asarray(controls)[:-1, j]) >= lim
        s = float(dt[at].sum())
        if s > best:
            best, which = s, str(n)
    return best, which


def _num(x) -> float:
    """A metric of summary.json as a float (its NaN are written as null)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _last_time_above(t, y, level, t_from) -> float:
    """Seconds after ``t_from`` of the last sample with ``y`` above ``level`` (0 if none after t_from)."""
    sel = (t >= t_from) & (y > level)
    return float(t[sel][-1] - t_from) if sel.any() else 0.0


def _band_settling(t, err, band, t0) -> tuple[float, float]:
    """(settling, reach) s after t0 of |err| <= band: last entry (NaN if outside at the end), first entry."""
    sel = t >= t0
    tw, ew = t[sel], np.abs(err[sel])
    if tw.size == 0:
        return math.nan, math.nan
    inside = ew <= band
    reach = float(tw[int(np.argmax(inside))] - t0) if inside.any() else math.nan
    if not inside[-1]:
        return math.nan, reach
    if inside.all():
        return 0.0, reach
    return float(tw[int(np.nonzero(~inside)[0][-1]) + 1] - t0), reach


def _departure_time_from_log(run_dir: Path) -> float | None:
    try:
        text = (run_dir / "sitl.log").read_text()
    except OSError:
        return None
    m = re.search(r"left the model's range at ([0-9.]+) s", text)
    return float(m.group(1)) if m else None


def _why_not_flown(run_dir: Path, summary: dict) -> str:
    """The autopilot's refusal, else the SITL's last word, else the harness error."""
    for name, key in (("autopilot.log", "refusing to fly"), ("sitl.log", "mba sitl: ")):
        try:
            lines = [ln.strip() for ln in (run_dir / name).read_text().splitlines() if key in ln]
        except OSError:
            continue
        if lines:
            return lines[-1][:300]
    return str(summary.get("harness_error") or summary.get("script_error") or "unknown")


def _command_times(summary: dict, planned: list) -> list[float]:
    """Simulated times the commands were sent (summary metrics, else gcs.json, else planned)."""
    cm = (summary.get("metrics") or {}).get("commands") or []
    if cm:
        return [float(c["t_s"]) for c in cm]
    try:
        flown = json.loads((Path(summary["run_dir"]) / "gcs.json").read_text())
        if flown:
            return [float(c["t_sent_s"]) for c in flown]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return [c.t_s for c in planned]


def case_metrics(case: Case, summary: dict, log: dict, af, scen, commands, flown_planned_s: float) -> dict:
    """The metrics the judge needs (flat; NaN where undefined). ``log``: truth arrays, may be empty."""
    nan = math.nan
    rep = summary.get("metrics") or {}
    run_dir = Path(summary.get("run_dir", "."))
    out: dict = {"planned_s": flown_planned_s, "sitl_exit": summary.get("sitl_exit"),
                 "script_error": summary.get("script_error")}
    if not log or "t_s" not in log or np.asarray(log["t_s"]).size < 2:
        out.update(flown_s=0.0, departed=True, departure_time_s=nan, flew=False,
                   departure_reason="no flight (empty or missing truth log): " + _why_not_flown(run_dir, summary))
        return out
    t = np.asarray(log["t_s"], float)
    euler = np.asarray(log["euler_rad"], float)
    m = af.root_index
    out["flown_s"] = float(t[-1])
    bd_any = bank_difference_history(euler)
    bd = shape_difference_history(euler, m)  # judged: the paper's dPhi_i against the main aircraft
    out["max_bank_difference_deg"] = float(bd.max())
    out["max_bank_difference_any_pair_deg"] = float(bd_any.max())
    # departure
    lim = LIMITS["departure_bank_difference_deg"]
    reasons, times = [], []
    if summary.get("departed"):  # the SITL's departure record (a joint at its stop, the plant out of range)
        times.append(float(summary["departure_time_s"]))
        reasons.append(str(summary["departure_reason"]))
    elif summary.get("sitl_exit") == 3:
        td = _departure_time_from_log(run_dir)
        times.append(td if td is not None else float(t[-1]))
        reasons.append(f"plant left its range at {times[-1]:.2f} s (SITL exit 3)")
    if (bd_any > lim).any():
        times.append(float(t[int(np.argmax(bd_any > lim))]))
        reasons.append(f"bank difference beyond {lim:g} deg at {times[-1]:.2f} s")
    out["departed"] = bool(reasons)
    out["departure_time_s"] = min(times) if times else nan
    out["departure_reason"] = "; ".join(reasons)
    heading = np.degrees(np.unwrap(euler[:, m, 2]))
    cmd_t = _command_times(summary, commands)
    if case.kind == "S1":
        out["pitch_settling_time_s"] = _num(rep.get("pitch_step_settling_time_all_s"))
        out["time_thrust_saturated_s"] = _num(rep.get("time_thrust_saturated_s"))
        out["command_t_s"] = cmd_t[0] if cmd_t else nan
    elif case.kind == "S2":
        gust = [e for e in scen.events if e.type == "gust"][0]
        t_end = gust.t_s + gust.params["length_m"] / af.design_point.airspeed_m_s
        out["gust_t_s"], out["gust_end_t_s"] = gust.t_s, t_end
        out["gust_aircraft"] = [a + 1 for a in gust.params["aircraft"]]
        out["bank_recovery_s"] = (_last_time_above(t, bd, LIMITS["S2_recovered_bank_difference_deg"], t_end)
                                  if t[-1] > t_end else nan)
        out["bank_difference_at_end_deg"] = float(bd[-1])
        s, ch = time_at_limit_per_channel(t, log["controls"], [str(n) for n in log["control_names"]],
                                          af.actuators.limit_deg)
        out["max_time_surface_at_limit_s"], out["surface_longest_at_limit"] = s, ch
    elif case.kind in ("S3", "S3_reversal"):
        t0 = cmd_t[0] if cmd_t else nan
        pre = (t >= t0 - 5.0) & (t <= t0)
        h0 = float(heading[pre].mean()) if pre.any() else float(heading[0])
        steps = [c.value for c in commands]
        target = h0 + math.degrees(sum(steps))  # relative commands add up (sitl/jobs/fly.py)
        t_last = cmd_t[-1] if cmd_t else nan
        err = heading - target
        settle, reach = _band_settling(t, err, LIMITS["S3_band_deg"], t_last)
        out.update(command_t_s=cmd_t, original_heading_deg=h0, target_heading_deg=target,
                   heading_settling_s=settle, heading_reach_s=reach,
                   final_heading_error_deg=float(_wrap_deg(heading[-1] - target)))
        sgn = math.copysign(1.0, target - float(np.interp(t_last, t, heading))) if math.isfinite(t_last) else 1.0
        after = t >= t_last
        out["heading_overshoot_deg"] = float(max(0.0, (sgn * err[after]).max())) if after.any() else nan
        r_main = math.degrees(float(np.abs(np.asarray(log["u"], float)[:, 5]).max()))  # = sitl.jobs.report's
        out["max_yaw_rate_deg_s"] = _num(rep.get("max_yaw_rate_deg_s", r_main))
        if "strip_airspeed_m_s" in log and "strip_is_wing" in log:  # = sitl.jobs.report's, also without a report
            v = np.asarray(log["strip_airspeed_m_s"], float)[:, np.asarray(log["strip_is_wing"], bool)]
            drop = float((v[0] - v).max())
        else:
            drop = nan
        out["max_local_airspeed_drop_m_s"] = _num(rep.get("max_local_airspeed_drop_m_s", drop))
        if case.kind == "S3_reversal":
            r = np.asarray(log["u"], float)[:, 5]
            k2 = int(np.searchsorted(t, t_last))
            if len(cmd_t) < 2 or k2 >= t.size:
                out["reversal_lag_s"] = nan
            else:
                new_dir = sgn  # the way to the final target, seen at the second command
                turned = np.nonzero(r[k2:] * new_dir > 0)[0]
                out["reversal_lag_s"] = float(t[k2 + turned[0]] - t_last) if turned.size else nan
                out["yaw_rate_at_reversal_deg_s"] = math.degrees(float(r[k2]))
    elif case.kind == "S5":
        on = [e.t_s for e in scen.events if e.type == "turbulence_on"]
        off = [e.t_s for e in scen.events if e.type == "turbulence_off"]
        t_on, t_off = (on[0] if on else 0.0), (off[0] if off else math.inf)
        win = (t >= t_on) & (t <= t_off)
        alt = af.design_point.altitude_m - np.asarray(log["position_ned_m"], float)[:, m, 2]
        k_on = min(int(np.searchsorted(t, t_on)), t.size - 1)
        out["turbulence_s"] = float(min(t[-1], t_off) - t_on)
        out["max_bank_difference_turbulence_deg"] = float(bd[win].max()) if win.any() else nan
        out["max_altitude_deviation_m"] = float(np.abs(alt[win] - alt[k_on]).max()) if win.any() else nan
        out["max_heading_deviation_deg"] = (float(np.abs(_wrap_deg(heading[win] - heading[k_on])).max())
                                            if win.any() else nan)
    return out


# --------------------------------------------------------------------------- the judge (no flights)
def _check(name, value, op, limit, unit="", needs_s=None, planned_s=None, flown_s=None, info=False) -> dict:
    """One row: PASS/FAIL of ``value op limit``; SKIP when the window it needs (up to ``needs_s``, simulated
    time) is not in the planned flight (``--quick``), FAIL when it was planned but not flown (a departure);
    NaN (undefined: e.g. never settled) is FAIL; ``info`` rows have no verdict."""
    v = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    note = ""
    if info:
        status = "INFO"
    elif needs_s is not None and planned_s is not None and planned_s + 1e-6 < needs_s:
        status = "SKIP"
    elif needs_s is not None and flown_s is not None and flown_s + 0.1 < needs_s:
        status = "FAIL"  # planned but not flown (a departure, a flight that stopped early)
        note = f"window to {needs_s:.4g} s not flown (flown to {flown_s:.4g} s)"
    elif not math.isfinite(v):
        status = "FAIL"
    else:
        status = "PASS" if (v <= limit if op == "<=" else v >= limit) else "FAIL"
    row = {"check": name, "value": v, "op": op, "limit": limit, "unit": unit, "status": status}
    if note:
        row["note"] = note
    return row


def judge(kind: str, met: dict, limits: dict = LIMITS) -> list[dict]:
    """The checks of a case (list of rows, see :func:`_check`) from its metrics (:func:`case_metrics`)."""
    L = limits
    planned = met.get("planned_s", math.inf)
    flown = met.get("flown_s", 0.0)
    rows = []
    departed = bool(met.get("departed"))
    t_dep = met.get("departure_time_s", math.nan)
    when = "did not fly" if met.get("flew") is False else f"departed at {t_dep:.2f} s"
    dep = {"check": "no departure", "value": t_dep if departed else math.nan, "op": "", "limit": math.nan,
           "unit": "s", "status": "FAIL" if departed else "PASS",
           "note": f"{when}: {met.get('departure_reason', '')}" if departed else ""}
    rows.append(dep)

    def c(name, key, op, lim, unit="", needs=None, info=False):
        rows.append(_check(name, met.get(key, math.nan), op, lim, unit, needs_s=needs, planned_s=planned,
                           flown_s=flown, info=info))

    if kind == "S1":
        t0 = met.get("command_t_s", 20.0)
        c("steady within (all pitch angles)", "pitch_settling_time_s", "<=", L["S1_settling_s"], "s",
          needs=t0 + L["S1_settling_s"] + 5.0)
        c("bank difference", "max_bank_difference_deg", "<=", L["S1_bank_difference_deg"], "deg")
        c("thrust saturated (allowed)", "time_thrust_saturated_s", "<=", math.inf, "s", info=True)
    elif kind == "S2":
        t_end = met.get("gust_end_t_s", 20.0)
        c("bank difference", "max_bank_difference_deg", "<=", L["S2_bank_difference_deg"], "deg")
        c(f"bank difference < {L['S2_recovered_bank_difference_deg']:g} deg after the gust", "bank_recovery_s", "<=",
          L["S2_recovery_s"], "s", needs=t_end + L["S2_recovery_s"])
        c("surface at its limit", "max_time_surface_at_limit_s", "<=", L["S2_surface_at_limit_s"], "s")
    elif kind in ("S3", "S3_reversal"):
        cmds = met.get("command_t_s") or [20.0]
        t_last = cmds[-1] if isinstance(cmds, list) else cmds
        if kind == "S3":
            c(f"within {L['S3_band_deg']:g} deg of the target", "heading_settling_s", "<=", L["S3_settling_s"], "s",
              needs=t_last + L["S3_settling_s"] + 10.0)
        else:
            c("reversal lag (yaw rate changes sign)", "reversal_lag_s", "<=", L["S3_reversal_lag_s"], "s",
              needs=t_last + L["S3_reversal_lag_s"])
            c(f"final heading error (within {L['S3_band_deg']:g} deg)", "abs_final_heading_error_deg", "<=",
              L["S3_band_deg"], "deg", needs=t_last + L["S3_settling_s"] + 10.0)
        c("heading overshoot", "heading_overshoot_deg", "<=", L["S3_overshoot_deg"], "deg",
          needs=t_last + L["S3_settling_s"] + 10.0)
        c("yaw rate", "max_yaw_rate_deg_s", "<=", L["S3_yaw_rate_deg_s"], "deg/s")
        c("local airspeed drop", "max_local_airspeed_drop_m_s", "<=", L["S3_airspeed_drop_m_s"], "m/s")
    elif kind == "S5":
        c("bank difference", "max_bank_difference_turbulence_deg", "<=", L["S5_bank_difference_deg"], "deg")
        c("altitude deviation", "max_altitude_deviation_m", "<=", L["S5_altitude_m"], "m")
        c("heading deviation", "max_heading_deviation_deg", "<=", L["S5_heading_deg"], "deg")
        rows.append(_check("turbulence flown", met.get("turbulence_s", math.nan), ">=", 600.0, "s",
                           needs_s=620.0, planned_s=planned, flown_s=flown))
    else:
        raise ValueError(f"unknown case kind {kind!r}")
    if departed:  # a departed flight passes nothing it did not fly
        for r in rows[1:]:
            if r["status"] == "SKIP":
                r["status"] = "FAIL"
    return rows


def verdict(rows: list[dict]) -> str:
    """FAIL if any row fails, else SKIP if any was skipped, else PASS."""
    st = {r["status"] for r in rows}
    return "FAIL" if "FAIL" in st else "SKIP" if "SKIP" in st else "PASS"


def _prepare(met: dict) -> dict:
    if "final_heading_error_deg" in met:
        met["abs_final_heading_error_deg"] = abs(met["final_heading_error_deg"])
    return met


# --------------------------------------------------------------------------- flying
def fly_case(airframe: str, name: str, out_dir: Path, *, quick: bool, controller=None, aero=None, log=print) -> dict:
    from sitl.jobs import fly as flymod
    from autopilot.interface.channels import channel_names as control_names
    from autopilot.interface.airframe import load_airframe
    from sitl.jobs.report import load_commands, load_truth
    from sitl.executive.scenario import load_scenario

    case = CASES[name]
    af = load_airframe(airframe)
    path = scenario_file(airframe, name)
    scen = load_scenario(path, af.n, control_names(af.n))
    commands = load_commands(path)
    duration = case.quick_duration_s if quick else scen.duration_s
    commands = [c for c in commands if c.t_s < duration]
    run_dir = out_dir / f"{af.name}-{name}"
    res = {"case": name, "kind": case.kind, "what": case.what, "scenario": str(path.relative_to(ROOT)),
           "run_dir": str(run_dir), "duration_s": duration}
    t_wall = time.monotonic()
    summary: dict = {"run_dir": str(run_dir)}
    try:
        summary = flymod.fly(airframe, scenario=str(path), out=str(run_dir), duration_s=duration,
                             seed=scen.seed if scen.seed is not None else 1, controller=controller, aero=aero,
                             log=lambda s: None)
    except Exception as exc:  # noqa: BLE001 - a flight that crashed the harness is a FAIL row, not a crash
        summary["harness_error"] = f"{type(exc).__name__}: {exc}"
        summary["sitl_exit"] = None
        res["harness_traceback"] = traceback.format_exc()
        log(f"acceptance: {name}: fly() raised {summary['harness_error']} (judged on what was logged)")
    summary.setdefault("sitl_exit", None)
    if summary.get("sitl_exit") is None and (run_dir / "sitl.log").is_file() and _departure_time_from_log(run_dir):
        summary["sitl_exit"] = 3
    res["wall_s"] = time.monotonic() - t_wall
    res["aero"] = summary.get("aero")
    res["sitl_exit"], res["script_error"] = summary.get("sitl_exit"), summary.get("script_error")
    if "harness_error" in summary:
        res["harness_error"] = summary["harness_error"]
    log_arrays = {}
    truth = next((run_dir / n for n in ("truth.h5", "truth.npz") if (run_dir / n).is_file()), None)
    if truth is not None:
        try:
            log_arrays = load_truth(truth)
        except Exception as exc:  # noqa: BLE001
            res["truth_error"] = str(exc)
    try:
        met = case_metrics(case, summary, log_arrays, af, scen, commands, duration)
        rows = judge(case.kind, _prepare(met))
    except Exception as exc:  # noqa: BLE001 - an analysis bug is a FAIL row, the other cases still fly
        res["analysis_traceback"] = traceback.format_exc()
        log(f"acceptance: {name}: analysis failed: {type(exc).__name__}: {exc}")
        met = {"analysis_error": f"{type(exc).__name__}: {exc}"}
        rows = [{"check": "analysis", "value": math.nan, "op": "", "limit": math.nan, "unit": "",
                 "status": "FAIL", "note": met["analysis_error"]}]
    res.update(metrics=met, checks=rows, result=verdict(rows))
    return res


def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        if math.isinf(v):
            return "inf"
        return f"{v:.3g}"
    return str(v)


def table(results: list[dict]) -> str:
    lines = [f"{'case':<12} {'check':<44} {'value':>9} {'limit':>12}  result",
             "-" * 88]
    for r in results:
        for row in r["checks"]:
            lim = "" if row["status"] == "INFO" or not row["op"] else f"{row['op']} {_fmt(row['limit'])} {row['unit']}".strip()
            note = f"  ({row['note']})" if row.get("note") else ""
            lines.append(f"{r['case']:<12} {row['check'][:44]:<44} {_fmt(row['value']):>9} {lim:>12}  "
                         f"{row['status']}{note}")
        lines.append(f"{r['case']:<12} {'=> ' + r['result']:<44}   ({r['what']}; {r['duration_s']:g} s, "
                     f"wall {r.get('wall_s', 0):.0f} s)")
    return "\n".join(lines)


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def write_json(path: Path, data: dict) -> None:
    with atomic_write(path, "w") as fh:
        json.dump(_jsonable(data), fh, indent=1, allow_nan=False)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--airframe", default="hale10", choices=sorted(AIRFRAME_CASES))
    p.add_argument("--cases", help="comma-separated cases (default: all of the airframe's)")
    p.add_argument("--controller", help="controller file for the autopilot (default params/controllers/AIRFRAME.npz)")
    p.add_argument("--aero", choices=("linear", "polar"), help="plant aerodynamics (default: scenario's / airframe's)")
    p.add_argument("--out", help="output folder (default runs/acceptance-AIRFRAME-TIME)")
    p.add_argument("--quick", action="store_true", help="shortened durations (smoke run; long windows are SKIP)")
    a = p.parse_args(argv)
    names = [c.strip() for c in a.cases.split(",") if c.strip()] if a.cases else cases_for(a.airframe)
    allowed = cases_for(a.airframe)
    bad = [n for n in names if n not in allowed]
    if bad:
        p.error(f"case(s) {', '.join(bad)} not for {a.airframe} (have: {', '.join(allowed)})")
    out = Path(a.out) if a.out else ROOT / "runs" / f"acceptance-{a.airframe}-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    head = {"airframe": a.airframe, "cases": names, "controller": a.controller, "aero": a.aero, "quick": a.quick,
            "limits": LIMITS, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    results = []
    for n in names:
        print(f"acceptance: flying {a.airframe} {n} ...", flush=True)
        r = fly_case(a.airframe, n, out, quick=a.quick, controller=a.controller, aero=a.aero)
        results.append(r)
        print(f"acceptance: {n}: {r['result']} (wall {r['wall_s']:.0f} s)", flush=True)
        write_json(out / "acceptance.json", {**head, "results": results, "result": "running"})
    overall = "FAIL" if any(r["result"] == "FAIL" for r in results) else \
        "SKIP" if any(r["result"] == "SKIP" for r in results) else "PASS"
    write_json(out / "acceptance.json", {**head, "results": results, "result": overall})
    print(table(results))
    print(f"acceptance: {a.airframe}: {overall}; {out / 'acceptance.json'}")
    return 0 if overall == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())
