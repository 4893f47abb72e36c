"""CPU overload: persistent late loops detected, announced and answered by shedding ground-station work.

The real-time executive (:class:`autopilot.executive.RealTimeScheduler`) counts a loop whose period
exceeds SCHED_OVERRUN periods as an overrun and every skipped deadline as missed. A loop is *late* here
if either count grew during it. Over the last SCHED_OVR_WIN seconds of loops, the share of late loops
declares an overload when it reaches SCHED_OVR_PCT and clears it when it falls below half of that
(hysteresis, so a load near the threshold does not toggle the state every loop). As ArduPilot reports a
slow main loop, the vehicle says so: a STATUSTEXT (WARNING) on entry with the share, one (INFO) on
recovery, and SYS_STATUS carries the load and the counts (autopilot.gcs.telemetry: ``load`` the mean
compute time in 0.1 % of the period, ``errors_count1`` overruns, ``errors_count2`` missed deadlines).

With SCHED_OVR_FS = 1 (the default) the overload is answered deliberately: the ground-station service
gets a quarter of its time budget (:data:`SHED_BUDGET_FACTOR`) and every telemetry stream goes out at
half its rate (:data:`SHED_TELEMETRY_SLOWDOWN`), so the loop keeps its time for the estimator and the
laws; SCHED_OVR_FS = 0 only announces. Every sensor sample is still consumed in time order when a loop
is late (autopilot.process.consume_frames: every queued frame is flown at its own time stamp).
"""

from __future__ import annotations

from collections import deque

SHED_BUDGET_FACTOR = 0.25
"""Share of the ground-station service's time budget kept while overloaded and shedding."""
SHED_TELEMETRY_SLOWDOWN = 2.0
"""Telemetry intervals are multiplied by this while overloaded and shedding."""


class OverloadMonitor:
    """Late-loop share over a sliding window, the overload state, and what the loop should do about it.

    ``update(overruns, missed)`` once per loop with the scheduler's counters (totals since the start);
    returns ``None`` or the STATUSTEXT ``(severity, text)`` of a state change. ``shedding``: whether the
    ground-station work is being shed now."""

    WARNING, INFO = 4, 6  # MAV_SEVERITY

    def __init__(self, params, rate_hz: float):
        self.threshold = float(params["SCHED_OVR_PCT"]) / 100.0
        self.window = max(1, int(round(float(params["SCHED_OVR_WIN"]) * rate_hz)))
        self.action = int(params["SCHED_OVR_FS"])
        self._late: deque[bool] = deque(maxlen=self.window)
        self._n_late = 0
        self._last = (0, 0)
        self.overloaded = False
        self.entries = 0

    @property
    def late_share(self) -> float:
        """Share of late loops in the window (0 before the first loop)."""
        return self._n_late / len(self._late) if self._late else 0.0

    @property
    def shedding(self) -> bool:
        return self.overloaded and self.action >= 1

    def update(self, overruns: int, missed: int):
        late = overruns > self._last[0] or missed > self._last[1]
        self._last = (overruns, missed)
        if len(self._late) == self.window:
            self._n_late -= self._late[0]
        self._late.append(late)
        self._n_late += late
        if len(self._late) < self.window:
            return None
        share = self.late_share
        if not self.overloaded and share >= self.threshold:
            self.overloaded = True
            self.entries += 1
            what = ", GCS work shed" if self.action >= 1 else " (SCHED_OVR_FS 0)"
            return self.WARNING, f"CPU overload: {100 * share:.0f}% loops late{what}"
        if self.overloaded and share < 0.5 * self.threshold:
            self.overloaded = False
            return self.INFO, f"CPU load normal: {100 * share:.0f}% loops late"
        return None
