"""Graceful real time (#16 item 3), in process: a late real-time loop flies every queued frame in time
order at its own time stamp (the flight code ends exactly where feeding the frames on time leaves it), and
no non-finite number reaches the actuators (held, counted, announced; the laws re-engage after it).

The frames are the SITL's own sensor messages (sitl.executive.process.sensor_messages) of an open-loop
demo3 flight at trim, packed and parsed as on the link; the real-time loop runs against a stand-in link
that delivers them in bursts, with the scheduler's sleep removed (no wall-clock dependence).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.link import Frame
from autopilot.interface.mavlink import dialect
from autopilot.messages import AirspeedSample, BaroSample, Demand, EncoderSample, GpsSample, ImuSample
from autopilot.params import ParamStore
from autopilot.process import _realtime_loop, consume_frames, loop_delay_hook
from autopilot.vehicle import Vehicle
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator

AF = load_airframe("demo3")
N_FRAMES = 180  # 1.8 s: the laws engage at about 1 s (EKF_SETTLE_S 0.5), so the catch-up runs them too


def _vehicle() -> Vehicle:
    p = ParamStore()
    p.set("EKF_SETTLE_S", 0.5)
    return Vehicle(AF, p)


@pytest.fixture(scope="module")
def frames():
    """The SITL's frames of an open-loop flight at trim (commands do not feed back: every vehicle sees
    the same frames)."""
    sim = Simulator(AF, seed=11)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for k in range(N_FRAMES):
        msgs = sensor_messages(tx, sim, sim.sample_sensors())
        f = Frame(k, int(round(sim.t_s * 1e6)))
        for m in rx.parse_buffer(b"".join(m.pack(tx) for m in msgs)) or []:
            f.messages.setdefault(m.get_type(), []).append(m)
        out.append(f)
        sim.step(sim.trim.controls)
    return out


def _on_time(frames):
    """Lockstep reference: one loop per frame as it arrives; the estimate and commands after each."""
    v = _vehicle()
    est, cmd = [], []
    for f in frames:
        cmd.append(consume_frames(v, [f]).copy())
        est.append(v.fc.last_estimate)
    return v, est, cmd


class BurstLink:
    """Stand-in AutopilotLink: loop i receives ``bursts[i]`` frames (0: none), then ``tail`` loops none,
    then the run stops."""

    def __init__(self, frames, sizes, stop, tail=0):
        self.bursts, i = [], 0
        for n in sizes:
            self.bursts.append(frames[i:i + n])
            i += n
        assert i == len(frames)
        self.bursts += [[] for _ in range(tail)]
        self.stop, self.loop, self.pos = stop, 0, 0
        self.sent = []
        self.stats = {}

    def receive_frame(self, timeout_s):
        if self.loop >= len(self.bursts):
            self.stop["flag"] = True
            return None
        burst = self.bursts[self.loop]
        if self.pos < len(burst):
            self.pos += 1
            return burst[self.pos - 1]
        self.loop, self.pos = self.loop + 1, 0
        return None

    def send_commands(self, frame_no, t_us, commands):
        self.sent.append((frame_no, t_us, np.array(commands, float)))


def _burst_sizes(total):
    """On time, then stalls: bursts of 2..12 frames and loops without a frame, a fixed pattern."""
    pattern = [1, 1, 1, 0, 2, 1, 5, 0, 0, 1, 3, 1, 12, 1, 0, 4, 1, 1, 7, 2]
    sizes, left = [], total
    while left:
        for n in pattern:
            n = min(n, left)
            sizes.append(n)
            left -= n
            if not left:
                break
    return sizes


def test_a_late_loop_flies_every_queued_frame_in_time_order_and_ends_where_on_time_does(frames):
    ref, ref_est, ref_cmd = _on_time(frames)
    assert ref.fc.engaged  # the laws ran in the reference: the comparison covers them

    v = _vehicle()
    looped, imu_t = [], []
    real_loop, real_push = v.loop, v.push
    v.loop = lambda t: looped.append(t) or real_loop(t)
    v.push = lambda s: imu_t.extend(x.t_s for x in s if isinstance(x, ImuSample)) or real_push(s)
    stop = {"flag": False}
    sizes = _burst_sizes(len(frames))
    link = BurstLink(frames, sizes, stop)
    reason = _realtime_loop(v, link, None, v.loop_stats, stop, None, 1e9, 100.0, sleep=lambda s: None,
                            catchup_budget_s=math.inf)  # a loop flies all it has (the default budget: below)
    assert reason == "stopped by signal"  # the stand-in link's end

    frame_t = [f.t_us / 1e6 for f in frames]
    assert looped == frame_t  # every frame flown once, in time order, at its own time stamp
    all_imu = sorted(m.time_usec / 1e6 for f in frames for m in f.messages["HIL_SENSOR"])
    assert imu_t == all_imu and len(imu_t) == AF.n * len(frames)  # every IMU sample consumed, in order
    bursts = [n for n in sizes if n]
    assert link.stats["caught_up_frames"] == len(frames) - len(bursts)
    assert link.stats["catch_up_loops"] == sum(n > 1 for n in sizes)
    assert link.stats["loops_without_frame"] == sizes.count(0) + 1  # and the last loop, which stops the run
    # the estimate and the laws end exactly where feeding the frames on time leaves them
    assert v.fc.engaged and v.fc.last_estimate.t_s == ref_est[-1].t_s
    for name in ("euler_rad", "rates_body_rad_s", "gyro_bias_rad_s", "position_ned_m", "velocity_ned_m_s"):
        assert np.array_equal(getattr(v.fc.last_estimate, name), getattr(ref_est[-1], name)), name
    assert np.array_equal(v.fc.law.x, ref.fc.law.x)
    # each loop answered its newest frame with the commands on-time flying gives at that frame (a loop
    # without a frame repeats the last answer)
    newest = (np.cumsum(sizes)[np.array(sizes) > 0] - 1).tolist()
    first_answers = {}
    for no, t_us, c in link.sent:
        first_answers.setdefault(no, (t_us, c))
    assert list(first_answers) == newest
    for no, (t_us, c) in first_answers.items():
        assert t_us == frames[no].t_us and np.array_equal(c, ref_cmd[no]), no


def test_a_long_backlog_is_flown_over_several_loops_each_answering_the_newest_it_flew(frames):
    """With no catch-up budget every loop flies one frame: the backlog of the bursts waits for the next
    loops (none dropped, order kept; no bound on it here) and every loop answers the frame it flew."""
    ref, ref_est, ref_cmd = _on_time(frames)
    v = _vehicle()
    stop = {"flag": False}
    link = BurstLink(frames, _burst_sizes(len(frames)), stop, tail=len(frames))
    _realtime_loop(v, link, None, v.loop_stats, stop, None, 1e9, 100.0, sleep=lambda s: None, catchup_budget_s=0.0,
                   max_backlog=10**9)
    first_answers = {}
    for no, t_us, c in link.sent:
        first_answers.setdefault(no, c)
    assert list(first_answers) == list(range(len(frames)))  # every frame flown and answered, in order
    assert all(np.array_equal(c, ref_cmd[no]) for no, c in first_answers.items())
    assert link.stats["caught_up_frames"] == 0 and link.stats["unflown_frames"] == 0
    assert link.stats["max_backlog_frames"] >= 12
    assert np.array_equal(v.fc.last_estimate.euler_rad, ref_est[-1].euler_rad)


def test_a_backlog_beyond_its_bound_is_merged_deliberately_counted_and_announced(frames):
    """One frame flown per loop against 2.2 arriving: the queue would grow without bound; beyond
    max_backlog the oldest are merged (samples pushed in order, no loop of their own)."""
    v = _vehicle()
    pushed = []
    real_push = v.push
    v.push = lambda s: pushed.extend(x.t_s for x in s if isinstance(x, ImuSample)) or real_push(s)
    stop = {"flag": False}
    link = BurstLink(frames, _burst_sizes(len(frames)), stop, tail=len(frames))
    _realtime_loop(v, link, None, v.loop_stats, stop, None, 1e9, 100.0, sleep=lambda s: None, catchup_budget_s=0.0,
                   max_backlog=8)
    st = link.stats
    assert st["merged_frames"] > 0 and st["unflown_frames"] == 0
    flown = {no for no, _, _ in link.sent}
    assert len(flown) + st["merged_frames"] == len(frames)  # every frame flown or merged, none lost
    answered = list(dict.fromkeys(no for no, _, _ in link.sent))
    assert answered == sorted(answered)  # in time order
    assert pushed == sorted(pushed) and len(pushed) == AF.n * len(frames)  # every sample pushed, in order
    assert st["max_backlog_frames"] <= 8 + 12  # bounded: the bound plus one burst
    assert any(t.endswith("frames queued, merging") for _, t in v.events)


def test_loop_delay_hook_delays_its_pattern_only():
    slept = []
    hook = loop_delay_hook("1.3@2,5,8%10", 100.0, sleep=slept.append)
    for i in range(100):
        hook(i)
    assert len(slept) == 30 and all(s == pytest.approx(0.013) for s in slept)
    assert hook.share == pytest.approx(0.3)
    for bad in ("1.3", "x@1%10", "1.3@10%10", "0@1%10", "1.3@%10"):
        with pytest.raises(ValueError, match="test-loop-delay"):
            loop_delay_hook(bad, 100.0)


def test_the_loop_delay_hook_is_hidden_and_refused_in_lockstep():
    import argparse

    from autopilot.process import add_arguments, run

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert "test-loop-delay" not in parser.format_help()  # a test hook, not a flight option
    assert parser.parse_args(["--test-loop-delay", "1.3@2,5,8%10"]).test_loop_delay == "1.3@2,5,8%10"
    with pytest.raises(ValueError, match="add --realtime"):
        run(AF, realtime=False, loop_delay="1.3@2,5,8%10", gcs=())


# ---------------------------------------------------------------------------- non-finite numbers
def _fly(v, frames, k0, k1, t_offset=0.0, edit=None):
    """Loops of frames[k0:k1] through ``v``; returns the commands of each (all must be finite)."""
    out = []
    for f in frames[k0:k1]:
        t = f.t_us / 1e6 + t_offset
        from autopilot.hal import decode_frame

        s = decode_frame(f, AF.n)
        if edit is not None:
            s = [edit(x) for x in s]
        if t_offset:
            s = [dataclasses.replace(x, t_s=x.t_s + t_offset) for x in s]
        v.push(s)
        c = v.loop(t)
        assert c.shape == (5 * AF.n,) and np.all(np.isfinite(c)), f.frame_no
        out.append(c.copy())
    return out


def _estimate_finite(est):
    for f in dataclasses.fields(est):
        val = getattr(est, f.name)
        if isinstance(val, (float, np.ndarray)) and not isinstance(val, bool):
            assert np.all(np.isfinite(np.asarray(val, float))), f.name


def test_a_non_finite_command_is_never_sent_the_last_is_held_counted_announced_and_the_laws_reengage(frames):
    v = _vehicle()
    _fly(v, frames, 0, 120)
    assert v.fc.engaged and v.nonfinite_commands == 0
    last = v.fc.commands.copy()
    real_step = v.fc.law.step
    v.fc.law.step = lambda err: np.full(len(v.fc.names), np.nan)  # a law gone non-finite
    held = _fly(v, frames, 120, 125)
    assert all(np.array_equal(c, last) for c in held)  # the last finite commands, nothing else
    assert v.nonfinite_commands == 5 and not v.fc.engaged
    texts = [t for _, t in v.events]
    assert texts.count("non-finite command: holding last commands") == 1  # once per episode
    v.fc.law.step = real_step
    after = _fly(v, frames, 125, 140)
    assert v.fc.engaged and v.nonfinite_commands == 5
    assert "commands finite again after 5 loops" in [t for _, t in v.events]
    assert np.max(np.abs(after[0] - last)) < 0.01  # bumpless: re-engaged from the held commands
    from autopilot.gcs.telemetry import sys_status

    assert sys_status(v).errors_count3 == 5  # SYS_STATUS counts them for the ground station


def test_a_non_finite_demand_holds_the_last_commands_instead_of_ending_the_flight(frames):
    v = _vehicle()
    _fly(v, frames, 0, 120)
    last = v.fc.commands.copy()
    real = v.modes.step
    v.modes.step = lambda t, est, ready: Demand("guidance", math.nan, est.heading_rad, est.airspeed_m_s)
    # refused before the laws (whose pitch limit would make a NaN altitude error a full climb): no exception
    held = _fly(v, frames, 120, 124)
    assert all(np.array_equal(c, last) for c in held) and v.nonfinite_commands == 4
    assert "non-finite demand: holding last commands" in [t for _, t in v.events]
    v.modes.step = real
    _fly(v, frames, 124, 140)
    assert v.fc.engaged


def test_a_non_finite_law_input_is_refused_by_the_law_and_held(frames):
    v = _vehicle()
    _fly(v, frames, 0, 120)
    last = v.fc.commands.copy()
    real = v.fc.outputs
    v.fc.outputs = lambda est, r: real(est, r) | {"q_1": math.nan}  # an estimate output gone NaN
    held = _fly(v, frames, 120, 123)
    assert all(np.array_equal(c, last) for c in held) and v.nonfinite_commands == 3
    assert "non-finite law input: holding last commands" in [t for _, t in v.events]
    v.fc.outputs = real
    _fly(v, frames, 123, 135)
    assert v.fc.engaged


def test_before_any_finite_command_the_guard_holds_trim(frames):
    v = _vehicle()
    v.fc.step = lambda t, demand=None: np.full(5 * AF.n, np.inf)
    c = _fly(v, frames, 0, 3)
    assert all(np.array_equal(x, v.fc.trim) for x in c) and v.nonfinite_commands == 3


F32_MAX = float(np.finfo(np.float32).max)  # the largest value a MAVLink float field carries


def _absurd(kind):
    def edit(s):
        if kind == "gyro" and isinstance(s, ImuSample):
            return dataclasses.replace(s, gyro_rad_s=(F32_MAX, -F32_MAX, F32_MAX))
        if kind == "accel" and isinstance(s, ImuSample):
            return dataclasses.replace(s, accel_m_s2=(F32_MAX, F32_MAX, -F32_MAX))
        if kind == "mag" and isinstance(s, ImuSample):
            return dataclasses.replace(s, mag_gauss=(F32_MAX, 0.0, -F32_MAX))
        if kind == "nan" and isinstance(s, ImuSample):
            return dataclasses.replace(s, gyro_rad_s=(math.nan, math.inf, 0.0), accel_m_s2=(-math.inf, 0.0, 0.0))
        if kind == "baro" and isinstance(s, BaroSample):
            return dataclasses.replace(s, pressure_pa=F32_MAX, temperature_k=F32_MAX)
        if kind == "airspeed" and isinstance(s, AirspeedSample):
            return dataclasses.replace(s, diff_pressure_pa=-F32_MAX)
        if kind == "gps" and isinstance(s, GpsSample):
            return dataclasses.replace(s, alt_m=F32_MAX, vel_ned_m_s=(F32_MAX, -F32_MAX, F32_MAX))
        if kind == "encoder" and isinstance(s, EncoderSample):
            return dataclasses.replace(s, angles_rad=tuple(F32_MAX for _ in s.angles_rad))
        return s
    return edit


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow inside the filters is expected here
def test_the_estimator_stays_finite_under_absurd_samples_long_gaps_and_time_going_back(frames):
    """Each sensor in turn at the float32 limit (or non-finite) for 5 frames, a 1000 s gap, time going
    back: no exception, every estimate field finite, every command finite (_fly asserts it)."""
    v = _vehicle()
    _fly(v, frames, 0, 110)
    k = 110
    for kind in ("gyro", "accel", "mag", "nan", "baro", "airspeed", "gps", "encoder"):
        _fly(v, frames, k, k + 5, edit=_absurd(kind))
        _estimate_finite(v.fc.last_estimate)
        _fly(v, frames, k + 5, k + 8)
        _estimate_finite(v.fc.last_estimate)
        k += 8
    assert k <= 175
    _fly(v, frames, k, k + 3, t_offset=1000.0)  # a long gap: the filters' step is bounded (10 periods)
    _estimate_finite(v.fc.last_estimate)
    _fly(v, frames, 0, 3)  # time going back (a restarted SITL): dt 0, nothing non-finite
    _estimate_finite(v.fc.last_estimate)
