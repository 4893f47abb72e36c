"""The fixed-rate executive with an injected clock: deadlines, overruns and missed loops exactly."""

import pytest

from autopilot.executive import LockstepClock, LoopStats, RealTimeScheduler


class FakeClock:
    """A clock that only moves when the code sleeps or 'computes'."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t

    def sleep(self, dt):
        assert dt >= 0
        self.t += dt


def test_absolute_deadlines_give_exact_periods_without_drift():
    clk = FakeClock()
    sch = RealTimeScheduler(100.0, clock=clk, sleep=clk.sleep)

    def step():
        clk.t += 0.003  # 3 ms of work
    for _ in range(1000):
        sch.run_once(step)
    s = sch.stats.summary()
    assert s.loops == 1000 and s.overruns == 0 and s.missed == 0
    assert s.period_mean_s == pytest.approx(0.01, abs=1e-12) and s.period_max_s == pytest.approx(0.01, abs=1e-9)
    assert s.compute_mean_s == pytest.approx(0.003, abs=1e-12)
    assert clk.t == pytest.approx(100.0 + 999 * 0.01 + 0.003, abs=1e-9)  # no accumulated drift


def test_a_forced_slow_loop_is_counted_as_overrun_and_missed_deadlines():
    clk = FakeClock()
    sch = RealTimeScheduler(100.0, clock=clk, sleep=clk.sleep)
    work = iter([0.002] * 10 + [0.035] + [0.002] * 10)
    for _ in range(21):
        sch.run_once(lambda: setattr(clk, "t", clk.t + next(work)))
    s = sch.stats.summary()
    # the 35 ms loop ends 3.5 periods after it started: the next three deadlines are missed, and the
    # loop after it starts 40 ms after the slow one started (period 4 T > 1.2 T: one overrun)
    assert s.missed == 3
    assert s.overruns == 1
    assert s.period_max_s == pytest.approx(0.04, abs=1e-9)
    assert s.compute_max_s == pytest.approx(0.035, abs=1e-12)


def test_lockstep_periods_are_simulated_time():
    ck = LockstepClock(100.0)
    for k in range(50):
        ck.run_once(k * 0.01, lambda: None)
    ck.run_once(0.49 + 0.03, lambda: None)  # two lost frames: a 30 ms step
    s = ck.stats.summary()
    assert s.loops == 51 and s.overruns == 1
    assert s.period_mean_s == pytest.approx((49 * 0.01 + 0.03) / 50)


def test_stats_require_a_positive_rate():
    with pytest.raises(ValueError):
        RealTimeScheduler(0.0)
    assert LoopStats(0.01).summary().loops == 0
