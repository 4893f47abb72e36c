"""The report page of a run: ``report.md`` and ``report.html`` setting each metric against what the paper
reports, with the plots and ``summary.json``; ``python -m sitl.jobs.report RUN_DIR`` rebuilds it (:func:`main`)."""

from __future__ import annotations

import argparse
import html
import json
import math
import sys
from pathlib import Path

import numpy as np

from autopilot.interface.atomic import atomic_write


from sitl.jobs.report.commands import CommandError, load_commands
from sitl.jobs.report.metrics import (AIRSPEED_DROP_LIMIT_M_S, CL_OVER_CLMAX_LIMIT, YAW_RATE_LIMIT_DEG_S, _config,
                                      _flight, _Flight, _metrics, load_truth)
from sitl.jobs.report.plots import plot_flight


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

def _bank_limit_deg() -> float:
    from autopilot.params import BY_NAME

    return float(BY_NAME["BANK_LIM"].default)


BOUNDS: dict[str, dict[str, tuple[str, float, str]]] = {
    _R: {
        "max_local_airspeed_drop_m_s": ("<=", AIRSPEED_DROP_LIMIT_M_S, "paper Sect. 3.1 (AIRSPD_MARGIN)"),
        "max_cl_over_clmax": ("<=", CL_OVER_CLMAX_LIMIT, "paper Sect. 3.1"),
        "max_yaw_rate_deg_s": ("<=", YAW_RATE_LIMIT_DEG_S, "paper Sect. 3.1 (YAW_RATE_MAX)"),
        "max_abs_bank_main_deg": ("<=", _bank_limit_deg(), "design: BANK_LIM (the main aircraft's bank command)"),
    },
    "S1": {"pitch_step_settling_time_s": ("<=", 20.0, "paper Sect. 3.2.2")},
    "S3": {"heading_reach_time_s": ("<=", 160.0, "paper Sect. 3.3, Fig. 9"),
           "max_abs_bank_deg": ("<=", 1.0, "paper Sect. 3.3 (bank command bound)")},
}
"""Per scenario: metric -> (operator, bound, source) of the verdict column; ``requirements`` apply to every
run (the paper's limits and the design's bank limit); a scenario's entry replaces the requirement."""


def bounds_for(paper_reference) -> dict:
    """The verdict bounds of a scenario id ("S1".."S5") or None (the requirements only)."""
    b = dict(BOUNDS[_R])
    if isinstance(paper_reference, str):
        b.update(BOUNDS.get(paper_reference.upper(), {}))
    return b


def verdicts(summary: dict, bounds: dict) -> dict:
    """metric -> {"value", "bound", "source", "pass"} (pass None when the metric is not a finite number)."""
    out = {}
    for k, (op, bound, source) in bounds.items():
        v = summary.get(k)
        ok = None
        if isinstance(v, (int, float)) and math.isfinite(float(v)):
            ok = float(v) <= bound if op == "<=" else float(v) >= bound
        out[k] = {"value": v, "bound": f"{op} {bound:g}", "source": source, "pass": ok}
    return out


def verdict_line(v: dict) -> str:
    """One line: how many bounds pass, and each failure with its value and bound."""
    judged = {k: d for k, d in v.items() if d["pass"] is not None}
    failed = [f"{k} {_fmt(d['value'])} (limit {d['bound']})" for k, d in judged.items() if not d["pass"]]
    head = f"{'PASS' if not failed else 'FAIL'}: {len(judged) - len(failed)} of {len(judged)} bounds met"
    unjudged = len(v) - len(judged)
    return head + (f" ({unjudged} not computed)" if unjudged else "") + (f"; failed: {'; '.join(failed)}"
                                                                         if failed else "")


def _verdict(v: dict, k: str) -> str:
    d = v.get(k)
    if d is None:
        return "-"
    return "n/a" if d["pass"] is None else (f"PASS ({d['bound']})" if d["pass"] else f"**FAIL** ({d['bound']})")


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


def _table_rows(summary: dict, ref: dict, v: dict | None = None) -> list[tuple[str, str, str, str, str]]:
    """(metric, value, paper, source, verdict): the judged metrics first, then the paper's, then the rest."""
    v = v or {}
    keys = [k for k, x in summary.items() if k != "commands" and not isinstance(x, (dict, list))]
    first = list(v) + [k for k in ref if k not in v]
    first = [k for k in first if k in summary] + [k for k in first if k not in summary]
    rows = []
    for k in first + [k for k in keys if k not in first]:
        paper, source = ref.get(k, ("not reported", v[k]["source"] if k in v else ""))
        rows.append((k, _fmt(summary.get(k, "not computed")), paper, source, _verdict(v, k)))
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


def _markdown(summary: dict, ref: dict, note: str, files: list[str], f: _Flight, title: str, v: dict) -> str:
    lines = [f"# Flight report: {title}", "", f"Airframe `{f.af.name}`, {summary['duration_s']:.1f} s simulated, "
             f"{summary['samples']} samples.", "", f"**Verdict: {verdict_line(v)}**", ""]
    if note:
        lines += [note, ""]
    if summary.get("departure_reason"):
        lines += [f"**Departed**: {summary['departure_reason']} (the SITL ended the run there).", ""]
    if f.cmds:
        lines += ["Ground-station commands:", ""] + [f"- {c.describe()}" for c in f.cmds] + [""]
    if f.events:
        lines += ["SITL events:", ""] + [f"- t = {float(e[0]):g} s: {e[1]}" for e in f.events] + [""]
    lines += ["Dashed grey lines: commands; dotted red lines: SITL events. Definitions of the metrics: "
              "`sitl/jobs/report/`.", "", "## Metrics against the paper", "",
              "The verdict column judges the paper's bounds and the design limits (`BOUNDS` in "
              "`sitl/jobs/report/page.py`); '-': no bound.", "",
              "| metric | this run | paper | source | verdict |", "| --- | --- | --- | --- | --- |"]
    lines += [f"| `{k}` | {x} | {p} | {s} | {w} |" for k, x, p, s, w in _table_rows(summary, ref, v)]
    lines += _stall_markdown(summary)
    if summary.get("commands"):
        lines += ["", "## Per command", ""]
        for d in summary["commands"]:
            body = ", ".join(f"`{k}` = {_fmt(v)}" for k, v in d.items() if k not in ("index", "type", "t_s"))
            lines.append(f"- command {d['index']} ({d['type']} at {d['t_s']:g} s): {body}")
    lines += ["", "## Plots", ""]
    for name in files:
        lines += [f"![{name[:-4]}]({name})", ""]
    lines += ["## Verdict", "", verdict_line(v)]
    return "\n".join(lines) + "\n"


def _html(summary: dict, ref: dict, note: str, files: list[str], f: _Flight, title: str, v: dict) -> str:
    e = html.escape
    rows = "\n".join(f"<tr><td><code>{e(k)}</code></td><td>{e(x)}</td><td>{e(p)}</td><td>{e(s)}</td>"
                     f"<td>{e(w.replace('**', ''))}</td></tr>" for k, x, p, s, w in _table_rows(summary, ref, v))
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
            f"<p><b>Verdict: {e(verdict_line(v))}</b></p>\n"
            + (f"<p>{e(note)}</p>\n" if note else "")
            + (f"<p>Ground-station commands:</p><ul>{cmds}</ul>\n" if cmds else "")
            + (f"<p>SITL events:</p><ul>{evs}</ul>\n" if evs else "")
            + "<h2>Metrics against the paper</h2>\n<table><tr><th>metric</th><th>this run</th><th>paper</th>"
            f"<th>source</th><th>verdict</th></tr>\n{rows}\n</table>\n{stall}<h2>Plots</h2>\n{imgs}\n</body></html>\n")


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
    dep = json.loads(str(log.get("departure_json", "null")))  # sitl.executive.departure, None: no departure
    summary.update(departed=dep is not None, departure_time_s=dep and dep["t_s"],
                   departure_reason=dep and dep["text"], departure_joint=dep and dep.get("joint"))
    ref, note = paper_reference_for(paper_reference)
    files = plot_flight(f, out)
    title = title or (paper_reference if isinstance(paper_reference, str) else Path(str(truth_log_path)).stem
                      if not isinstance(truth_log_path, dict) else "run")
    v = verdicts(summary, bounds_for(paper_reference))
    data = _jsonable(summary)
    data["paper_reference"] = {k: {"paper": p, "source": s} for k, (p, s) in ref.items()}
    data["verdicts"] = _jsonable(v)
    data["verdict"] = verdict_line(v)
    data["files"] = files + ["report.md", "report.html", "summary.json"]
    with atomic_write(out / "summary.json", "w") as fh:
        json.dump(data, fh, indent=1, allow_nan=False)
    with atomic_write(out / "report.md", "w") as fh:
        fh.write(_markdown(summary, ref, note, files, f, title, v))
    with atomic_write(out / "report.html", "w") as fh:
        fh.write(_html(summary, ref, note, files, f, title, v))
    return data


def scenario_id(path) -> str | None:
    """"S1".."S5" if a scenario file's name is one of the reference scenarios, else None."""
    stem = Path(str(path)).stem.upper()
    return stem if stem in PAPER_SCENARIO_NOTE else None


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.jobs.report RUN_DIR [--log FILE] [--scenario FILE] [--airframe NAME] [--paper S1..S5|none]``.

    Defaults: the log is ``RUN_DIR/truth.h5`` or ``RUN_DIR/truth.npz`` (else the only ``*.h5`` or ``*.npz``
    in RUN_DIR); the scenario (for the
    commands) is ``RUN_DIR/scenario.toml`` if present, else the path in the log's ``config_json``; the
    airframe is the log's; the paper reference is the scenario's name if it is S1..S5."""
    p = argparse.ArgumentParser(prog="python -m sitl.jobs.report", description="rebuild the flight report of a run folder")
    p.add_argument("run_dir")
    p.add_argument("--log", help="truth log .h5 or .npz (default RUN_DIR/truth.h5, else RUN_DIR/truth.npz)")
    p.add_argument("--scenario", help="scenario TOML with the [[command]] tables flown")
    p.add_argument("--airframe", help="airframe name or TOML path (default: the log's)")
    p.add_argument("--paper", help="paper reference S1..S5, or none (default: from the scenario's name)")
    a = p.parse_args(argv)
    run = Path(a.run_dir)
    try:
        log_path = Path(a.log) if a.log else next(
            (run / n for n in ("truth.h5", "truth.npz") if (run / n).exists()), None)
        if log_path is None:
            found = sorted(run.glob("*.h5")) + sorted(run.glob("*.npz"))
            if len(found) != 1:
                raise FileNotFoundError(f"{run}: no truth.h5 or truth.npz and {len(found)} .h5/.npz files (give --log)")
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
    print(f"report in {run.resolve()}/: {', '.join(summary['files'])}")
    print(f"verdict: {summary['verdict']}")
    return 0
