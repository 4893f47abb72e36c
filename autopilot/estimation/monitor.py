"""Sensor monitoring: staleness, flat-line (frozen) detection and the chi-square innovation gate of every
sensor row (aircraft or joint); a row failing its gate ``limit`` times in a row latches a fault."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.special import gammaincinv

from ..messages import SensorHealth
from .tuning import FLAT_FRACTION, NIS_LOWPASS


def gate_value(sigma: float, dof: int) -> float:
    """Chi-square gate of an innovation with ``dof`` degrees of freedom for a gate of ``sigma`` standard
    deviations: the quantile of the probability P(|N(0,1)| < sigma) = erf(sigma / sqrt 2).

    chi2 with k dof is Gamma(k / 2, scale 2): its quantile is 2 P^-1(k / 2, p), P the regularised lower
    incomplete gamma function (scipy.special, not scipy.stats: 1 s less of an autopilot's start-up)."""
    if not dof:
        return math.inf
    return float(2.0 * gammaincinv(0.5 * dof, math.erf(sigma / math.sqrt(2.0))))


@njit(cache=True, error_model="numpy")
def _k_gate(rows, nis, gate_value, lowpass, test_ratio, nis_lp, reject, passes, fault, limit, per_row,
            reset_t, t_s, ok, div):
    """_Monitor.gate on arrays, in place (see there); ok, div: outputs. Returns the divergence (one bool)."""
    n = rows.shape[0]
    for i in range(n):
        ok[i] = False
        div[i] = False
        if rows[i]:
            v = nis[i] if math.isfinite(nis[i]) else 1e12
            r = v / gate_value
            test_ratio[i] = r
            nis_lp[i] += lowpass * (v - nis_lp[i])
            if r < 1.0:
                ok[i] = True
                reject[i] = 0
                passes[i] += 1
            else:
                reject[i] += 1
                passes[i] = 0
    if per_row:
        for i in range(n):
            if rows[i] and reject[i] >= limit:
                div[i] = True
                reject[i] = 0
                reset_t[i] = t_s
        return False
    any_row, every = False, True
    for i in range(n):
        if reject[i] >= limit:
            fault[i] = True
        if passes[i] >= limit:
            fault[i] = False
        if rows[i]:
            any_row = True
            if reject[i] < limit:
                every = False
    diverged = any_row and every
    if diverged:
        for i in range(n):
            if rows[i]:
                fault[i] = False
                reject[i] = 0
    for i in range(n):
        ok[i] = ok[i] and not fault[i]
    return diverged


# --------------------------------------------------------------------------- monitoring
class _Monitor:
    """Staleness, flat-line and innovation-gate bookkeeping of one sensor kind over its rows (``rate_hz``:
    the sensor's sample rate; ``dof``: of its innovation, 0 for no gate; ``step_s``: the loop period)."""

    def __init__(self, rows: int, rate_hz: float, dof: int, stale_periods: float, gate_sigma: float,
                 frozen_samples: int, reject_samples: int, step_s: float):
        self.rate_hz, self.dof, self.step_s = float(rate_hz), int(dof), float(step_s)
        self.frozen_samples = frozen_samples
        self.limit = reject_samples
        self.rows = rows
        self.configure(stale_periods, gate_sigma)
        self.reset()

    def configure(self, stale_periods: float, gate_sigma: float) -> None:
        """Stale after ``stale_periods`` sample periods (plus half a loop); gate of ``gate_sigma``
        standard deviations (:func:`gate_value`)."""
        self.stale_s = stale_periods / self.rate_hz + 0.5 * self.step_s
        self.gate_value = gate_value(gate_sigma, self.dof)
        self._fresh_t = None

    def reset(self) -> None:
        n = self.rows
        self.last_t = np.full(n, -np.inf)
        self.prev: list[tuple | None] = [None] * n
        self.flat = np.zeros(n, dtype=np.int64)
        self.new = np.zeros(n, dtype=bool)
        self.reject = np.zeros(n, dtype=np.int64)
        self.passes = np.zeros(n, dtype=np.int64)
        self.fault = np.zeros(n, dtype=bool)
        self.used = np.zeros(n, dtype=bool)
        self.test_ratio = np.zeros(n)
        self.nis = np.zeros(n)
        self.reset_t = np.full(n, -np.inf)
        self.failed_updates = 0
        self._fresh_t, self._fresh_v = None, None
        self._frozen_v = None

    def observe(self, row: int, t_s: float, value: tuple, sigma: float) -> None:
        """Record a sample (tuple of floats); a repeat if every component moved by < FLAT_FRACTION sigma."""
        limit = FLAT_FRACTION * sigma
        prev = self.prev[row]
        flat = sigma > 0.0 and prev is not None
        if flat:
            for a, b in zip(value, prev):
                if not abs(a - b) < limit:
                    flat = False
                    break
        if flat:
            self.flat[row] += 1
        elif self.flat[row]:
            self.flat[row] = 0
        self.prev[row] = value
        self.last_t[row] = t_s
        self.new[row] = True
        self._fresh_t = self._frozen_v = None

    def fresh(self, t_s: float) -> np.ndarray:
        """Rows with a sample within stale_s of t_s (cached until the next sample or another t_s; the
        array is shared: never modify it)."""
        if t_s != self._fresh_t:
            self._fresh_v = t_s - self.last_t <= self.stale_s
            self._fresh_t = t_s
        return self._fresh_v

    def _thawed(self) -> np.ndarray:
        """~frozen, cached with it until the next sample (shared: never modify)."""
        if self._frozen_v is None:
            self._frozen_v = self.flat >= self.frozen_samples
            self._thawed_v = ~self._frozen_v
        return self._thawed_v

    @property
    def frozen(self) -> np.ndarray:
        """Rows whose last ``frozen_samples`` samples repeated (cached until the next sample; shared)."""
        self._thawed()
        return self._frozen_v

    def live(self, t_s: float) -> np.ndarray:
        """Rows fresh and not frozen (a new array)."""
        return self.fresh(t_s) & self._thawed()

    def usable(self, t_s: float) -> np.ndarray:
        """Rows fresh, not frozen and not faulted (a new array)."""
        return self.fresh(t_s) & self._thawed() & ~self.fault

    def candidates(self, t_s: float) -> np.ndarray:
        """Rows with a new, fresh, not frozen sample (faulted rows included, to let them recover)."""
        return self.new & self.fresh(t_s) & self._thawed()

    def gate(self, rows: np.ndarray, nis: np.ndarray, per_row: bool = False, t_s: float = 0.0):
        """Test the NIS of ``rows``; returns (rows to fuse, divergence). Divergence: every candidate has
        failed ``limit`` times in a row (one bool), or with ``per_row`` each row on its own (mask; its
        time is kept in ``reset_t``)."""
        # A non-finite NIS (degenerate innovation) counts as 1e12: it fails, and stays finite. Rows pass
        # with NIS / gate < 1; reject / passes count failures / passes in a row; without per_row, a row
        # latches a fault at ``limit`` rejections and clears it at ``limit`` passes (_k_gate).
        ok, div = np.empty(self.rows, dtype=bool), np.empty(self.rows, dtype=bool)
        diverged = _k_gate(np.ascontiguousarray(rows, dtype=np.bool_), np.asarray(nis, dtype=np.float64),
                           self.gate_value, NIS_LOWPASS, self.test_ratio, self.nis, self.reject, self.passes,
                           self.fault, self.limit, per_row, self.reset_t, float(t_s), ok, div)
        if per_row:
            return ok, div
        return ok, bool(diverged)

    def fail(self, rows: np.ndarray) -> None:
        """A fused update of ``rows`` could not be computed (singular innovation covariance, non-finite
        result): it was skipped; the rows are not used and latch a fault at once (cleared by ``limit``
        passes, as a gate fault); ``failed_updates`` counts such updates."""
        self.failed_updates += 1
        self.used[rows] = False
        self.fault[rows] = True
        self.reject[rows] = self.limit
        self.passes[rows] = 0


def health(monitors: dict, t_s: float) -> dict:
    """{name: SensorHealth at ``t_s``} of the monitors: one read-only copy per row count and dtype of all
    their arrays, the fields views of it (read-only too, and they cannot be made writeable)."""
    out = {}
    for rows in {m.rows for m in monitors.values()}:
        group = [(name, m) for name, m in monitors.items() if m.rows == rows]
        b = np.array([a for _, m in group for a in (m.fresh(t_s), m.frozen, m.fault, m.used)])
        f = np.array([a for _, m in group for a in (m.test_ratio, m.nis)])
        b.flags.writeable = False
        f.flags.writeable = False
        for i, (name, _) in enumerate(group):
            out[name] = SensorHealth(b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3], f[2 * i], f[2 * i + 1])
    return {name: out[name] for name in monitors}
