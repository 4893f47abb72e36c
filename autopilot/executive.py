"""The flight code's fixed-rate executive: absolute deadlines and ArduPilot-style performance statistics.

Real time: loop k starts at t0 + k T on the monotonic clock (absolute deadlines, so jitter does not
accumulate); a loop that ends after its successor's deadline is late, and the schedule skips to the
next deadline still ahead (the skipped ones are counted as missed). Lockstep: the loop runs once per
simulator frame and its clock is the frame's time, so there is nothing to wait for.

Statistics (:class:`LoopStats`), as ArduPilot's performance monitor: loop count, overruns (a loop whose
period exceeds ``overrun_factor`` periods, default 1.2), missed deadlines, and the mean, maximum and
99th percentile of the period and of the compute time, over a sliding window.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LoopSummary:
    """Performance of the last window of loops (s), and counters since the start."""

    loops: int
    overruns: int
    missed: int
    period_mean_s: float
    period_max_s: float
    period_p99_s: float
    compute_mean_s: float
    compute_max_s: float
    compute_p99_s: float

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class LoopStats:
    """Counts loops and overruns; keeps a window of periods and compute times."""

    def __init__(self, period_s: float, overrun_factor: float = 1.2, window: int = 6000):
        self.period_s = float(period_s)
        self.overrun_factor = float(overrun_factor)
        self.loops = 0
        self.overruns = 0
        self.missed = 0
        self._periods: deque[float] = deque(maxlen=window)
        self._compute: deque[float] = deque(maxlen=window)

    def record(self, period_s: float | None, compute_s: float) -> None:
        """One loop: its period (None for the first) and its compute time (s)."""
        self.loops += 1
        self._compute.append(compute_s)
        if period_s is not None:
            self._periods.append(period_s)
            if period_s > self.overrun_factor * self.period_s:
                self.overruns += 1

    def summary(self) -> LoopSummary:
        p = np.asarray(self._periods) if self._periods else np.array([math.nan])
        c = np.asarray(self._compute) if self._compute else np.array([math.nan])
        return LoopSummary(self.loops, self.overruns, self.missed, float(p.mean()), float(p.max()),
                           float(np.percentile(p, 99)), float(c.mean()), float(c.max()), float(np.percentile(c, 99)))


class RealTimeScheduler:
    """Absolute-deadline pacing at ``rate_hz`` on a monotonic clock (injectable for tests)."""

    def __init__(self, rate_hz: float, stats: LoopStats | None = None, clock=time.monotonic, sleep=time.sleep):
        if not rate_hz > 0:
            raise ValueError("the loop rate must be > 0")
        self.period_s = 1.0 / rate_hz
        self.stats = stats or LoopStats(self.period_s)
        self.clock, self.sleep = clock, sleep
        self._next: float | None = None
        self._last_start: float | None = None

    def run_once(self, step) -> None:
        """Wait for the next deadline, run ``step()`` and record the loop."""
        now = self.clock()
        if self._next is None:
            self._next = now
        if now < self._next:
            self.sleep(self._next - now)
        start = self.clock()
        period = None if self._last_start is None else start - self._last_start
        self._last_start = start
        step()
        end = self.clock()
        self.stats.record(period, end - start)
        self._next += self.period_s
        if end > self._next:  # late: skip to the next deadline still ahead
            skipped = math.floor((end - self._next) / self.period_s) + 1
            self.stats.missed += skipped
            self._next += skipped * self.period_s


class LockstepClock:
    """The simulator's time as the flight code's clock; one loop per frame."""

    def __init__(self, rate_hz: float, stats: LoopStats | None = None, clock=time.perf_counter):
        self.period_s = 1.0 / rate_hz
        self.stats = stats or LoopStats(self.period_s)
        self.clock = clock
        self._last_t: float | None = None
        self.t_s = 0.0

    def run_once(self, t_s: float, step) -> None:
        """Run ``step()`` for the frame at simulation time ``t_s`` (s); the period is simulated time."""
        period = None if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        self.t_s = t_s
        start = self.clock()
        step()
        self.stats.record(period, self.clock() - start)
