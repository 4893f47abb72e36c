"""The campaign report: probabilities of departure and of each criterion failing against the factors,
histograms of the judged metrics, the worst cases with their run folders.

Probabilities are the fraction of cases in a group, with the 95 % Wilson score interval

    p_hat = k / n,   centre = (p_hat + z^2 / 2n) / (1 + z^2 / n),
    half = z sqrt(p_hat (1 - p_hat) / n + z^2 / 4n^2) / (1 + z^2 / n),   z = 1.96,

which stays inside [0, 1] and is honest for the small groups of a campaign (0 of 5 is not "0 %").
A numeric factor with more than ``MAX_LEVELS`` distinct values is binned into that many equal bins; every
other factor with at most ``MAX_LEVELS`` values (the gust's aircraft, a seed list ...) splits the curves.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from autopilot.interface.atomic import atomic_write

MAX_LEVELS = 8
WORST = 10


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """(p_hat, lower, upper) of k successes in n trials (NaN for n = 0)."""
    if n == 0:
        return math.nan, math.nan, math.nan
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return p, max(0.0, c - h), min(1.0, c + h)


def _levels(rows, name):
    vals = [r.get(name) for r in rows if r.get(name) is not None]
    return sorted(set(vals), key=lambda v: (isinstance(v, str), v))


def _bins(rows, name):
    """(label per row, ordered labels, centres): the factor's values, or MAX_LEVELS bins of them."""
    vals = [r.get(name) for r in rows]
    levels = _levels(rows, name)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in levels)
    if numeric and len(levels) > MAX_LEVELS:
        lo, hi = float(min(levels)), float(max(levels))
        edges = np.linspace(lo, hi, MAX_LEVELS + 1)
        idx = [None if v is None else int(min(np.searchsorted(edges, v, side="right") - 1, MAX_LEVELS - 1)) for v in vals]
        centres = 0.5 * (edges[:-1] + edges[1:])
        return idx, list(range(MAX_LEVELS)), centres
    return vals, levels, np.array(levels, dtype=float) if numeric else None


def probability_table(rows: list[dict], x: str, by: str | None, outcome) -> list[dict]:
    """Rows ``{x, by, n, k, p, lo, hi}``: the probability of ``outcome(row)`` per level (or bin) of factor
    ``x``, for each level of ``by`` (None: all cases)."""
    xi, xlevels, centres = _bins(rows, x)
    groups = defaultdict(lambda: [0, 0])
    for r, lx in zip(rows, xi):
        if lx is None:
            continue
        key = (lx, r.get(by) if by else None)
        groups[key][0] += 1
        groups[key][1] += bool(outcome(r))
    out = []
    for (lx, lb), (n, k) in sorted(groups.items(), key=lambda kv: (xlevels.index(kv[0][0]), str(kv[0][1]))):
        p, lo, hi = wilson(k, n)
        xv = float(centres[xlevels.index(lx)]) if centres is not None else lx
        out.append({x: xv, "by": lb, "n": n, "k": k, "p": p, "lo": lo, "hi": hi})
    return out


def _outcomes(spec):
    out = [("departure", lambda r: bool(r.get("departed"))), ("any failure", lambda r: not r.get("passed"))]
    for c in spec.criteria:
        out.append((f"fails {c.label}", lambda r, m=c.metric: not r.get(f"pass_{m}", False)))
    return out


def _plot_probabilities(out_dir: Path, rows, spec, x: str, by: str | None) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outs = _outcomes(spec)
    fig, axes = plt.subplots(len(outs), 1, figsize=(8, 2.6 * len(outs)), sharex=True, squeeze=False)
    for ax, (label, fn) in zip(axes[:, 0], outs):
        table = probability_table(rows, x, by, fn)
        for lb in sorted({t["by"] for t in table}, key=str):
            t = [r for r in table if r["by"] == lb]
            xs = [r[x] for r in t]
            if not all(isinstance(v, (int, float)) for v in xs):
                xs = list(range(len(xs)))
            p = np.array([r["p"] for r in t])
            err = np.array([[r["p"] - r["lo"] for r in t], [r["hi"] - r["p"] for r in t]])
            ax.errorbar(xs, p, yerr=err, marker="o", capsize=3, label=f"{by} = {lb}" if by else "all cases")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("probability")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel(x)
    fig.suptitle(f"{spec.name}: probabilities against {x} (95 % Wilson intervals)")
    fig.tight_layout()
    name = f"probability_{x}{'_by_' + by if by else ''}.png"
    with atomic_write(out_dir / name, "wb") as fh:
        fig.savefig(fh, format="png", dpi=100)
    plt.close(fig)
    return name


def _plot_histograms(out_dir: Path, rows, spec) -> str | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    crit = [c for c in spec.criteria if any(isinstance(r.get(c.metric), (int, float)) and not isinstance(r.get(c.metric), bool)
                                            for r in rows)]
    if not crit:
        return None
    fig, axes = plt.subplots(len(crit), 1, figsize=(8, 2.4 * len(crit)), squeeze=False)
    for ax, c in zip(axes[:, 0], crit):
        v = np.array([r[c.metric] for r in rows if isinstance(r.get(c.metric), (int, float))], float)
        v = v[np.isfinite(v)]
        ax.hist(v, bins=min(30, max(5, v.size // 3)), color="0.5")
        if isinstance(c.limit, (int, float)) and not isinstance(c.limit, bool):
            ax.axvline(c.limit, color="r", ls="--", label=f"limit {c.op} {c.limit}")
            ax.legend(fontsize=7)
        ax.set_title(f"{c.metric}: min {v.min():.3g}, median {np.median(v):.3g}, max {v.max():.3g} ({v.size} cases)"
                     if v.size else c.metric, fontsize=9)
    fig.tight_layout()
    with atomic_write(out_dir / "histograms.png", "wb") as fh:
        fig.savefig(fh, format="png", dpi=100)
    plt.close(fig)
    return "histograms.png"


def _excess(r, c) -> float:
    """How far a row is beyond a numeric criterion, relative to the limit (positive: fails)."""
    v = r.get(c.metric)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not isinstance(c.limit, (int, float)):
        return -math.inf
    scale = abs(c.limit) or 1.0
    return (v - c.limit) / scale if c.op in ("le", "lt") else (c.limit - v) / scale if c.op in ("ge", "gt") else -math.inf


def write_report(out_dir, spec, rows: list[dict]) -> Path:
    """``DIR/report.md`` with the plots; returns its path."""
    out_dir = Path(out_dir)
    n = len(rows)
    lines = [f"# Campaign: {spec.name}", "", f"Airframe {spec.airframe}, template {spec.template_path.name}, "
             f"{n} cases (results: `{out_dir / 'results.parquet'}`).", ""]
    k_dep = sum(bool(r.get("departed")) for r in rows)
    k_fail = sum(not r.get("passed") for r in rows)
    k_err = sum(r.get("error") is not None for r in rows)
    for label, k in (("departed", k_dep), ("failed any criterion (or errored)", k_fail), ("errored", k_err)):
        p, lo, hi = wilson(k, n)
        lines.append(f"- {label}: {k} of {n} ({100 * p:.1f} %, 95 % interval {100 * lo:.1f}-{100 * hi:.1f} %)"
                     if n else f"- {label}: no cases")
    lines += ["", "## Criteria", "", "| criterion | failed | probability (95 % interval) |", "| --- | --- | --- |"]
    for c in spec.criteria:
        k = sum(not r.get(f"pass_{c.metric}", False) for r in rows)
        p, lo, hi = wilson(k, n)
        lines.append(f"| {c.label} | {k} of {n} | {p:.3f} ({lo:.3f}-{hi:.3f}) |")
    factors = [f.name for f in spec.factors]
    small = [f for f in factors if 1 < len(_levels(rows, f)) <= MAX_LEVELS and f != "seed"]
    plots = []
    if rows:
        for x in factors:
            if len(_levels(rows, x)) < 2:
                continue
            others = [b for b in small if b != x]
            plots.append(_plot_probabilities(out_dir, rows, spec, x, others[0] if others else None))
        h = _plot_histograms(out_dir, rows, spec)
        if h:
            plots.append(h)
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    lines += ["", "## Worst cases", ""]
    for c in spec.criteria:
        worst = sorted(rows, key=lambda r: _excess(r, c), reverse=True)[:WORST]
        worst = [r for r in worst if _excess(r, c) > -math.inf]
        if not worst:
            continue
        lines += [f"### {c.label}", "", "| case | " + " | ".join(factors) + f" | {c.metric} | pass | run folder |",
                  "| --- |" + " --- |" * (len(factors) + 3)]
        for r in worst:
            fv = " | ".join(str(r.get(f)) for f in factors)
            v = r.get(c.metric)
            lines.append(f"| `{r['case_id']}` | {fv} | {v:.4g} | {'PASS' if r.get(f'pass_{c.metric}') else 'FAIL'} | "
                         f"[{r['case_id']}]({Path(r['run_dir']).resolve()}) |")
        lines.append("")
    errs = [r for r in rows if r.get("error")]
    if errs:
        lines += ["## Errors", ""] + [f"- `{r['case_id']}`: {r['error']}" for r in errs[:20]]
    lines += ["", f"Re-fly any case with its report: `mba fly --case {out_dir}/cases/CASE_ID`.", ""]
    path = out_dir / "report.md"
    with atomic_write(path, "w") as fh:
        fh.write("\n".join(lines))
    return path
