"""CPU overload: late loops over a window declare it once, recovery clears it once, shedding follows
SCHED_OVR_FS; the real-time scheduler's counters drive it; telemetry slows down and SYS_STATUS counts."""

from __future__ import annotations

import pytest

from autopilot.executive import RealTimeScheduler
from autopilot.overload import OverloadMonitor
from autopilot.params import ParamStore


def _params(**kw):
    p = ParamStore()
    for k, v in kw.items():
        p.set(k, v)
    return p


def _feed(mon, late_pattern, loops, counters):
    """Feed ``loops`` loops; loop i is late (one overrun) when late_pattern(i); returns the changes."""
    out = []
    for i in range(loops):
        if late_pattern(i):
            counters[0] += 1
        c = mon.update(counters[0], counters[1])
        if c is not None:
            out.append((i, c))
    return out


def test_thirty_percent_late_declares_one_overload_and_recovery_clears_it():
    mon = OverloadMonitor(_params(SCHED_OVR_PCT=20.0, SCHED_OVR_WIN=2.0), rate_hz=100.0)
    counters = [0, 0]
    assert _feed(mon, lambda i: False, 400, counters) == []
    changes = _feed(mon, lambda i: i % 10 < 3, 400, counters)  # 30 % late
    assert len(changes) == 1 and changes[0][1][0] == OverloadMonitor.WARNING
    text = changes[0][1][1]
    assert text.startswith("CPU overload: ") and len(text) <= 50  # one STATUSTEXT, not cut
    assert 20 <= int(text.split(": ")[1].split("%")[0]) <= 22  # the share when it crossed SCHED_OVR_PCT
    # declared once the window holds 20 % late loops: after 2/3 of the 200-loop window at 30 %
    assert 120 <= changes[0][0] <= 140
    assert mon.overloaded and mon.shedding
    # 15 % late: between half the threshold and the threshold, the state holds (hysteresis)
    assert _feed(mon, lambda i: i % 20 < 3, 400, counters) == []
    assert mon.overloaded
    rec = _feed(mon, lambda i: False, 400, counters)
    assert len(rec) == 1 and rec[0][1][0] == OverloadMonitor.INFO and not mon.overloaded
    assert mon.entries == 1


def test_missed_deadlines_count_as_late_and_fs_zero_only_announces():
    mon = OverloadMonitor(_params(SCHED_OVR_FS=0, SCHED_OVR_WIN=1.0), rate_hz=100.0)
    counters = [0, 0]
    changes = []
    for i in range(300):
        if i % 2:
            counters[1] += 3  # three deadlines skipped every other loop
        c = mon.update(*counters)
        if c:
            changes.append(c)
    assert len(changes) == 1 and "SCHED_OVR_FS 0" in changes[0][1]
    assert mon.overloaded and not mon.shedding


def test_the_scheduler_counters_drive_it():
    """A fake clock: every third loop's step takes 2.5 periods, so 1/3 of the loops are late."""
    t = [0.0]
    sched = RealTimeScheduler(100.0, clock=lambda: t[0], sleep=lambda s: t.__setitem__(0, t[0] + s))
    mon = OverloadMonitor(_params(), 100.0)
    k = [0]

    def step():
        k[0] += 1
        t[0] += 0.025 if k[0] % 3 == 0 else 0.002

    changes = []
    for _ in range(600):
        sched.run_once(step)
        c = mon.update(sched.stats.overruns, sched.stats.missed)
        if c:
            changes.append(c)
    assert sched.stats.overruns > 0 and sched.stats.missed > 0
    assert [c[0] for c in changes] == [OverloadMonitor.WARNING]
    assert mon.late_share == pytest.approx(2 / 3, abs=0.05)  # the long loop and the one after it are late


def test_shed_telemetry_runs_at_half_rate():
    from autopilot.gcs.telemetry import TelemetryScheduler

    ts = TelemetryScheduler({1: 10.0})
    n_normal = sum(1 in ts.due(i * 0.01) for i in range(1000))
    ts2 = TelemetryScheduler({1: 10.0})
    ts2.slowdown = 2.0
    n_shed = sum(1 in ts2.due(i * 0.01) for i in range(1000))
    assert n_normal == 100 and n_shed == 50
