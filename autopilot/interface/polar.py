"""Section polars: c_l, c_d, c_m(alpha) of an airfoil at one Reynolds number, from a committed table.

Tables live in ``params/polars/*.csv`` and are made by ``tools/section_polar.py`` (NeuralFoil); the header
lines (``# key: value``) name the airfoil, the Reynolds number, the source and the command. Columns:
``alpha_deg, cl, cd, cm_c4, confidence`` on a uniform angle grid (deg at this edge, rad inside).

Between the rows the curves are monotone cubic (PCHIP, C1); outside the table the lattice's strip model
(:mod:`sitl.models.vlm`) extrapolates: below the first row linearly with the first node's slope (c_d held), above
the last row c_l and c_d held. :meth:`SectionPolar.lift_coefficient` is that same curve.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

COLUMNS = ("alpha_deg", "cl", "cd", "cm_c4", "confidence")


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Node slopes dy/dx of the monotone cubic (PCHIP, Fritsch-Butland) through (x, y), x increasing.

    Interior: the weighted harmonic mean of the neighbouring secant slopes m, (w1 + w2) / (w1 / m_(k-1) +
    w2 / m_k) with w1 = 2 h_k + h_(k-1), w2 = h_k + 2 h_(k-1), or 0 at a local extremum (m changes sign or
    vanishes); ends: the three-point formula, set to 0 against the secant's sign and limited to 3 m at a turn.
    (The curve of scipy.interpolate.PchipInterpolator, coded here so that the flight code and the plant need
    not import scipy.interpolate, 0.7 s of every process's start-up; tests compare the two.)"""
    x, y = np.asarray(x, float), np.asarray(y, float)
    h = np.diff(x)
    m = np.diff(y) / h
    if m.size == 1:
        return np.array([m[0], m[0]])
    d = np.zeros_like(y)
    w1, w2 = 2.0 * h[1:] + h[:-1], h[1:] + 2.0 * h[:-1]
    same = (np.sign(m[:-1]) == np.sign(m[1:])) & (m[:-1] != 0.0) & (m[1:] != 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        d[1:-1] = np.where(same, (w1 + w2) / (w1 / m[:-1] + w2 / m[1:]), 0.0)

    def edge(h0, h1, m0, m1):
        d0 = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
        if np.sign(d0) != np.sign(m0):
            return 0.0
        if np.sign(m0) != np.sign(m1) and abs(d0) > abs(3.0 * m0):
            return 3.0 * m0
        return d0

    d[0] = edge(h[0], h[1], m[0], m[1])
    d[-1] = edge(h[-1], h[-2], m[-1], m[-2])
    return d


def pchip(x: np.ndarray, y: np.ndarray, xq) -> np.ndarray:
    """The monotone cubic through (x, y) at ``xq`` (within [x_0, x_-1]): cubic Hermite on each interval with
    the node slopes of :func:`pchip_slopes`, y = h00 y_i + h10 h d_i + h01 y_(i+1) + h11 h d_(i+1)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    d = pchip_slopes(x, y)
    xq = np.asarray(xq, float)
    i = np.clip(np.searchsorted(x, xq, side="right") - 1, 0, x.size - 2)
    h = x[i + 1] - x[i]
    t = (xq - x[i]) / h
    t2, t3 = t * t, t * t * t
    return ((2 * t3 - 3 * t2 + 1) * y[i] + (t3 - 2 * t2 + t) * h * d[i] + (-2 * t3 + 3 * t2) * y[i + 1]
            + (t3 - t2) * h * d[i + 1])


class PolarError(ValueError):
    """A polar table that cannot be used; the message names the file, the line and the reason."""


@dataclass(frozen=True)
class SectionPolar:
    """One airfoil at one Reynolds number; angles in rad, coefficients per unit span on the chord."""

    name: str
    reynolds: float
    source: str
    alpha_rad: np.ndarray = field(repr=False)
    cl: np.ndarray = field(repr=False)
    cd: np.ndarray = field(repr=False)
    cm_c4: np.ndarray = field(repr=False)
    path: Path | None = None

    @property
    def alpha_step_rad(self) -> float:
        return float(self.alpha_rad[1] - self.alpha_rad[0])

    @property
    def cl_max(self) -> float:
        """Largest c_l of the table."""
        return float(self.cl.max())

    @property
    def alpha_cl_max_rad(self) -> float:
        return float(self.alpha_rad[int(np.argmax(self.cl))])

    @property
    def zero_lift_angle_rad(self) -> float:
        """alpha where c_l = 0 (linear interpolation on the rising branch, or extrapolation below)."""
        i = int(np.argmax(self.cl))
        a, c = self.alpha_rad[:i + 1], self.cl[:i + 1]
        if c[0] > 0.0:
            return float(a[0] - c[0] * (a[1] - a[0]) / (c[1] - c[0]))
        return float(np.interp(0.0, c, a))

    @property
    def lift_slope_per_rad(self) -> float:
        """dc_l/dalpha fitted over the linear range c_l in [0.1, 0.6] c_l,max."""
        m = (self.cl >= 0.1 * self.cl_max) & (self.cl <= 0.6 * self.cl_max) & (self.alpha_rad < self.alpha_cl_max_rad)
        return float(np.polyfit(self.alpha_rad[m], self.cl[m], 1)[0])

    @property
    def cm0(self) -> float:
        """c_m about the quarter chord at zero lift."""
        return float(np.interp(self.zero_lift_angle_rad, self.alpha_rad, self.cm_c4))

    def lift_coefficient(self, alpha_rad):
        """c_l(alpha) with the interpolation and extrapolation of the module docstring."""
        a = np.asarray(alpha_rad, float)
        inside = pchip(self.alpha_rad, self.cl, np.clip(a, self.alpha_rad[0], self.alpha_rad[-1]))
        below = self.cl[0] + float(pchip_slopes(self.alpha_rad, self.cl)[0]) * (a - self.alpha_rad[0])
        return np.where(a < self.alpha_rad[0], below, inside)

    def drag_coefficient(self, alpha_rad):
        """Profile drag c_d(alpha), held outside the table."""
        a = np.clip(np.asarray(alpha_rad, float), self.alpha_rad[0], self.alpha_rad[-1])
        return pchip(self.alpha_rad, self.cd, a)

    def drag_at_lift(self, cl: float) -> float:
        """c_d at a lift coefficient on the rising branch (the polar c_d(c_l))."""
        i = int(np.argmax(self.cl))
        return float(np.interp(cl, self.cl[:i + 1], self.cd[:i + 1]))

    def summary(self) -> dict:
        """Named figures of the polar (degrees at this edge)."""
        return {"airfoil": self.name, "reynolds": self.reynolds, "source": self.source,
                "cl_max": self.cl_max, "alpha_cl_max_deg": math.degrees(self.alpha_cl_max_rad),
                "zero_lift_angle_deg": math.degrees(self.zero_lift_angle_rad),
                "lift_slope_per_rad": self.lift_slope_per_rad, "cm0": self.cm0,
                "cd_min": float(self.cd.min()), "table": str(self.path) if self.path else None}


def polars_dir() -> Path:
    """Folder of the polar tables: ``$MBA_PARAMS_DIR/polars`` or the repository's ``params/polars``."""
    params = os.environ.get("MBA_PARAMS_DIR")
    base = Path(params) if params else Path(__file__).resolve().parents[2] / "params"
    return base / "polars"


def load_polar(name_or_path: str | os.PathLike[str]) -> SectionPolar:
    """Read a polar table (a file name in :func:`polars_dir` or a path); refuse a bad one with file:line."""
    path = Path(name_or_path)
    if not path.is_file() and not path.is_absolute():
        path = polars_dir() / path
    if not path.is_file():
        raise PolarError(f"{path}: no such polar table")
    meta: dict[str, str] = {}
    rows: list[list[float]] = []
    header_seen = False
    for lineno, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            meta[key.strip()] = value.strip()
            continue
        if not header_seen:
            cols = tuple(c.strip() for c in line.split(","))
            if cols != COLUMNS:
                raise PolarError(f"{path}:{lineno}: expected the columns {','.join(COLUMNS)}, got {line!r}")
            header_seen = True
            continue
        try:
            values = [float(x) for x in line.split(",")]
        except ValueError:
            raise PolarError(f"{path}:{lineno}: not a row of numbers: {line!r}") from None
        if len(values) != len(COLUMNS) or not all(math.isfinite(v) for v in values):
            raise PolarError(f"{path}:{lineno}: expected {len(COLUMNS)} finite numbers, got {line!r}")
        rows.append(values)
    if len(rows) < 4:
        raise PolarError(f"{path}: {len(rows)} rows; a polar needs at least 4")
    t = np.array(rows)
    step = np.diff(t[:, 0])
    if np.any(step <= 0.0) or np.ptp(step) > 1e-6 * max(1.0, abs(step[0])):
        raise PolarError(f"{path}: the alpha_deg column must rise on a uniform grid")
    if np.any(t[:, 2] <= 0.0):
        bad = int(np.argmax(t[:, 2] <= 0.0))
        raise PolarError(f"{path}: row {bad + 1}: profile drag must be positive")
    try:
        reynolds = float(meta.get("reynolds", "nan"))
    except ValueError:
        reynolds = math.nan
    return SectionPolar(name=meta.get("airfoil", path.stem), reynolds=reynolds, source=meta.get("source", ""),
                        alpha_rad=np.radians(t[:, 0]), cl=t[:, 1].copy(), cd=t[:, 2].copy(), cm_c4=t[:, 3].copy(),
                        path=path)


@functools.lru_cache(maxsize=16)
def load_polar_cached(name_or_path: str) -> SectionPolar:
    """:func:`load_polar`, once per name (the tables are read-only)."""
    return load_polar(name_or_path)
