"""The design report's metric table: each figure of a design's summary against the paper's bound or the
acceptance limit of the control-law issue, with a verdict column (PASS, FAIL, or INFO where there is no
bound), written as ``report.md`` beside ``summary.json``.

The limits (:data:`LIMITS`): the input disk margin of the sampled loop (actuators, ZOH, the discrete law)
at least 0.5; the controller order at most 61 (the paper's); the discrete closed loop stable; every
envelope case stable with an input disk margin of at least 0.5 (when stage 8c ran); the linear S3
prediction of the turn loop (within 2 deg after at most 160 s, overshoot at most 3 deg, yaw rate at most
0.64 deg/s) and the reversal's yaw rate; the design's wall time at most 300 s. The paper's small-gain
criterion against Eq. 30 (peak below 1) is shown for comparison, not judged: it predicts nothing on these
plants (docs/design-notes.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

LIMITS = {
    "disk_margin_input": (">=", 0.5),
    "reduced_order": ("<=", 61),
    "discrete_spectral_radius": ("<", 1.0),
    "envelope_stable_fraction": (">=", 1.0),
    "envelope_disk_margin_input_min": (">=", 0.5),
    "s3_settle_s": ("<=", 160.0),
    "s3_overshoot_deg": ("<=", 3.0),
    "s3_yaw_rate_deg_s": ("<=", 0.64),
    "reversal_yaw_rate_deg_s": ("<=", 0.64),
    "design_wall_s": ("<=", 300.0),
}
"""Metric -> (operator, bound)."""

WHAT = {
    "disk_margin_input": ("simultaneous input disk margin, sampled loop", "-", "issue 14, item 2"),
    "disk_margin_output": ("simultaneous output disk margin, sampled loop", "-", "issue 14, item 2 (reported)"),
    "reduced_order": ("controller order", "states", "paper (61); issue 14, item 4"),
    "discrete_spectral_radius": ("discrete closed-loop spectral radius at the law's rate", "-", "stability"),
    "envelope_stable_fraction": ("envelope cases stable", "fraction", "issue 14, item 3"),
    "envelope_disk_margin_input_min": ("smallest input disk margin over the envelope", "-", "issue 14, item 3"),
    "s3_settle_s": ("linear S3: within 2 deg of 95 deg after", "s", "issue 14, item 7 (paper ~160 s)"),
    "s3_overshoot_deg": ("linear S3: heading overshoot", "deg", "issue 14, item 7"),
    "s3_yaw_rate_deg_s": ("linear S3: largest yaw rate", "deg/s", "issue 14, item 7 (paper 0.64)"),
    "reversal_yaw_rate_deg_s": ("linear reversal: largest yaw rate", "deg/s", "issue 14, item 7"),
    "robust_peak": ("small-gain peak against Eq. 30", "-", "paper Sect. 3.2.3: < 1 (comparison only, not judged)"),
    "lqr_disk_margin_input": ("LQR baseline: input disk margin", "-", "issue 14, item 6 (reference)"),
    "lqr_disk_margin_output": ("LQR baseline: output disk margin", "-", "issue 14, item 6 (reference)"),
    "design_wall_s": ("design wall time, this run", "s", "issue 14, item 8"),
}


@dataclass(frozen=True)
class Row:
    metric: str
    value: float | None
    op: str
    bound: float | None
    status: str  # PASS, FAIL, INFO, n/a


def _judge(value, op: str | None, bound) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if op is None:
        return "INFO"
    ok = {"<=": value <= bound, ">=": value >= bound, "<": value < bound, ">": value > bound}[op]
    return "PASS" if ok else "FAIL"


def metrics(summary: dict) -> dict:
    """The judged figures of a design summary (None where the design did not compute one)."""
    turn = summary.get("turn_loop") or {}
    s3, rev = turn.get("s3") or {}, turn.get("reversal") or {}
    env = summary.get("envelope") or None
    lqr = summary.get("lqr_baseline") or {}
    out = {
        "disk_margin_input": summary.get("disk_margin_input"),
        "disk_margin_output": summary.get("disk_margin_output"),
        "reduced_order": summary.get("reduced_order"),
        "discrete_spectral_radius": summary.get("discrete_spectral_radius"),
        "envelope_stable_fraction": (sum(bool(r.get("stable")) for r in env) / len(env)) if env else None,
        # over the cases that trimmed (one that did not has no figure, None, and is not stable above)
        "envelope_disk_margin_input_min": (min((float(r["disk_margin_input"]) for r in env
                                                if r.get("disk_margin_input") is not None), default=None)
                                           if env else None),
        "s3_settle_s": s3.get("settle_s"),
        "s3_overshoot_deg": s3.get("overshoot_deg"),
        "s3_yaw_rate_deg_s": s3.get("yaw_rate_max_deg_s"),
        "reversal_yaw_rate_deg_s": rev.get("yaw_rate_max_deg_s"),
        "robust_peak": summary.get("robust_peak"),
        "lqr_disk_margin_input": lqr.get("disk_margin_input"),
        "lqr_disk_margin_output": lqr.get("disk_margin_output"),
        "design_wall_s": (summary.get("stage_times_s") or {}).get("total"),
    }
    if turn and s3 and s3.get("settle_s") is None:
        out["s3_settle_s"] = float("inf")  # the linear S3 never settled within 2 deg
    return out


def rows(summary: dict) -> list[Row]:
    """One row per figure of :func:`metrics`, judged against :data:`LIMITS`."""
    out = []
    for name, value in metrics(summary).items():
        op, bound = LIMITS.get(name, (None, None))
        v = None if value is None else float(value)
        out.append(Row(name, v, op or "", bound, _judge(v, op, bound)))
    return out


def verdict(rs: list[Row]) -> str:
    """One line: PASS when every bounded figure passes, else FAIL with the failing metrics."""
    failed = [r.metric for r in rs if r.status == "FAIL"]
    judged = [r for r in rs if r.status in ("PASS", "FAIL")]
    head = "PASS" if not failed else "FAIL"
    tail = f": failed {', '.join(failed)}" if failed else ""
    return f"{head}: {len(judged) - len(failed)} of {len(judged)} bounds met{tail}"


def markdown(summary: dict) -> str:
    """The report page: the metric table with its verdict column."""
    rs = rows(summary)
    lines = [f"# Design of {summary.get('airframe', '?')}: metrics against the bounds", "",
             f"**Verdict: {verdict(rs)}**", "",
             "| metric | value | unit | bound | source | verdict |", "| --- | --- | --- | --- | --- | --- |"]
    for r in rs:
        what, unit, source = WHAT.get(r.metric, (r.metric, "", ""))
        value = "-" if r.value is None else f"{r.value:.4g}"
        bound = f"{r.op} {r.bound:g}" if r.op else "-"
        lines.append(f"| {what} (`{r.metric}`) | {value} | {unit} | {bound} | {source} | {r.status} |")
    return "\n".join(lines) + "\n"
