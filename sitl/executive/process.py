"""``mba sitl``: the plant as its own process, talking MAVLink 2 to the autopilot over UDP (127.0.0.1).

Every physics step (100 Hz) is one frame. The SITL sends the sensor samples due at the frame's time
(standard HIL_SENSOR per aircraft with ``id`` = aircraft index, HIL_GPS from the GPS aircraft,
MBA_JOINT_ENCODERS), the ground truth (for logs and tests, not for the estimator) and MBA_FRAME, which
closes the frame. The autopilot answers with MBA_ACTUATOR_COMMANDS for that frame.

Ground truth on the link: HIL_STATE_QUATERNION of the main aircraft in every frame (100 Hz), and
MBA_TRUTH of every aircraft as one snapshot at ``--truth-rate`` (default 10 Hz: the frames whose step
number is a multiple of 10, i.e. t = 0, 0.1, 0.2 ... s; ``--truth-rate 100`` sends it in every frame, as
before). Building, packing and decoding ten MBA_TRUTH per frame cost more than the physics step, and the
complete truth at the physics rate is in the ``--log`` file anyway.

- lockstep (default): physics advances only when the commands for the last frame have arrived; lost
  frames are re-sent and counted, answers for old frames counted and ignored, and an absent or stopped
  autopilot ends the run with a clear message after ``--timeout`` s instead of a deadlock.
- real time: paced to the wall clock times ``--speedup``; the latest commands are used, the last ones
  held when none arrived; steps that fall behind are counted and reported.

Control channel: MBA_SIM_EVENT messages on ``--control`` (default 127.0.0.1:9004) inject sensor and
actuator faults at a given simulation time (gusts and turbulence come from the scenario file, whose wind
field is built before the run).

Authentication (``--link-key FILE``, a 0600 file of :mod:`autopilot.interface.link_key`; ``mba fly``
makes one per run): the link takes only the autopilot's address and frames and commands carrying the
token, and the control channel only events carrying it (others are counted: ``forged``). Without a key
the link checks addresses and windows only and the control channel takes events from anyone (a warning
says so).
"""

from __future__ import annotations

import copy
import json
import math
import select
import signal
import socket
import sys
import time

import numpy as np
from numba import njit

from autopilot.interface.airframe import GAUSS_T, Airframe
from autopilot.interface.channels import CHANNELS_PER_AIRCRAFT, channel_names, control_index
from autopilot.interface.frames import G0_M_S2, dcm_to_quat
from autopilot.interface.link import HOST, LinkTimeout, SitlLink
from autopilot.interface.mavlink import dialect
from autopilot.interface.resources import peak_rss_mib
from sitl.executive import departure
from sitl.executive.scenario import MAX_STUCK_DEG, Event, Scenario, bias_fault
from sitl.executive.simulator import Simulator
from sitl.executive.truthlog import TruthLog
from sitl.models import stall
from sitl.models.sensors import SENSORS, fields_updated

CONTROL_PORT = 9004
TRUTH_RATE_HZ = 10.0
"""Default rate of the MBA_TRUTH snapshots (every aircraft at the same step); ``--truth-rate``."""
_EVENT_NAMES = {1: "gust", 2: "turbulence_on", 3: "turbulence_off", 4: "sensor_freeze", 5: "sensor_bias",
                6: "sensor_dropout", 7: "sensor_clear", 8: "actuator_stuck", 9: "actuator_free"}


def sensor_messages(mav, sim: Simulator, samples) -> list:
    """MAVLink messages for the sensor samples due now (SI converted to the MAVLink fields' units)."""
    n = sim.airframe.n
    t_us = int(round(sim.t_s * 1e6))
    out = []
    upd = fields_updated(samples, n)
    if np.any(upd):
        z3 = np.zeros((n, 3))
        gyro = (samples.gyro.value if samples.gyro else z3).tolist()
        acc = (samples.accel.value if samples.accel else z3).tolist()
        mag = (samples.mag.value / GAUSS_T if samples.mag else z3).tolist()
        p_hpa = (samples.baro.pressure_pa / 100.0 if samples.baro else np.zeros(n)).tolist()
        p_alt = (samples.baro.pressure_alt_m if samples.baro else np.zeros(n)).tolist()
        dp_hpa = (samples.airspeed.diff_pressure_pa / 100.0 if samples.airspeed else np.zeros(n)).tolist()
        temp_c = (samples.temperature.temperature_k - 273.15 if samples.temperature else np.zeros(n)).tolist()
        encode = mav.hil_sensor_encode
        for k, bits in enumerate(upd.tolist()):
            if bits:
                a, g, m = acc[k], gyro[k], mag[k]
                out.append(encode(t_us, a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2], p_hpa[k], dp_hpa[k],
                                  p_alt[k], temp_c[k], bits, k))
    g = samples.gps
    if g is not None:
        for k in np.flatnonzero(g.valid):
            v = g.velocity_ned_m_s[k]
            speed = float(np.hypot(v[0], v[1]))
            cog = (math.degrees(math.atan2(v[1], v[0])) % 360.0) * 100.0
            out.append(mav.hil_gps_encode(
                t_us, int(g.fix_type[k]), int(round(math.degrees(g.lat_rad[k]) * 1e7)),
                int(round(math.degrees(g.lon_rad[k]) * 1e7)), int(round(g.alt_m[k] * 1000.0)),
                int(min(g.eph_m[k] * 100.0, 65535)), int(min(g.epv_m[k] * 100.0, 65535)),
                int(round(speed * 100.0)), int(round(v[0] * 100.0)), int(round(v[1] * 100.0)),
                int(round(v[2] * 100.0)), int(round(cog)) % 36000, int(g.satellites[k]), int(k), 0))
    e = samples.encoder
    if e is not None and e.valid.any():
        ang = np.zeros(18, dtype=np.float32)
        vals = np.asarray(e.angles_rad[:18], dtype=float).copy()
        vals[~np.asarray(e.valid, dtype=bool)[: vals.size]] = np.nan  # a dropped-out joint is NaN (MBA_JOINT_ENCODERS), the others still go out
        ang[:vals.size] = vals
        out.append(mav.mba_joint_encoders_encode(t_us, ang.tolist(), int(min(e.angles_rad.size, 18))))
    return out


def truth_every_steps(sim: Simulator, truth_rate_hz: float) -> int:
    """Physics steps between two MBA_TRUTH snapshots at ``truth_rate_hz`` (at most the physics rate)."""
    if not 0.0 < truth_rate_hz <= 1.0 / sim.dt_s + 1e-9:
        raise ValueError(f"truth rate {truth_rate_hz} Hz: must be > 0 and at most the physics rate "
                         f"({1.0 / sim.dt_s:g} Hz)")
    return max(1, int(round(1.0 / (truth_rate_hz * sim.dt_s))))


def truth_messages(mav, sim: Simulator, truth_rate_hz: float = TRUTH_RATE_HZ) -> list:
    """HIL_STATE_QUATERNION of the main aircraft and, at the steps of the ``truth_rate_hz`` grid (step
    number a multiple of :func:`truth_every_steps`), MBA_TRUTH of every aircraft."""
    f = sim.formation
    tr = sim.truth
    t_us = int(round(sim.t_s * 1e6))
    pos, C, v, w, vn, acc, _ = sim.body_state()  # computed with the truth
    quat, alpha, beta = _attitude_and_flow_angles(C, v, tr.wind_ned_cg_m_s)
    out = []
    if sim.step_count % truth_every_steps(sim, truth_rate_hz) == 0:
        encode = mav.mba_truth_encode
        airspeed = tr.airspeed_m_s.tolist()
        sm = stall.for_simulator(sim)
        worst, where = sm.worst(sm.ratio(tr.strip_cl))
        at = [int(sm.span_index[s]) if s >= 0 and sm.span_index[s] < 255 else 255 for s in where.tolist()]
        for k, (qk, wk, pk, vk, a, b) in enumerate(zip(quat.tolist(), w.tolist(), pos.tolist(), vn.tolist(),
                                                        alpha.tolist(), beta.tolist())):
            out.append(encode(t_us, k, qk, wk[0], wk[1], wk[2], pk[0], pk[1], pk[2], vk[0], vk[1], vk[2],
                              airspeed[k], a, b, float(worst[k]), at[k]))
    m = f.root
    lat, lon, alt = _geodetic(sim, pos[m])
    out.append(mav.hil_state_quaternion_encode(
        t_us, quat[m].tolist(), *map(float, w[m]), _int(math.degrees(lat) * 1e7, 31), _int(math.degrees(lon) * 1e7, 31),
        _int(alt * 1000.0, 31), *[_int(x * 100.0, 15) for x in vn[m]],
        _int(_indicated(tr.airspeed_m_s[m], alt) * 100.0, 16, False), _int(tr.airspeed_m_s[m] * 100.0, 16, False),
        *[_int(x / G0_M_S2 * 1000.0, 15) for x in (acc[m] - G0_M_S2 * C[m, 2, :])]))
    return out


def _int(x: float, bits: int, signed: bool = True) -> int:
    """``x`` rounded and clamped to a MAVLink integer field of ``bits`` value bits (a departed plant's
    speeds outgrow int16 cm/s: the truth message saturates instead of ending the run)."""
    hi = (1 << bits) - 1
    lo = -(1 << bits) if signed else 0
    return int(max(lo, min(hi, round(x)))) if math.isfinite(x) else 0


def _indicated(tas_m_s: float, alt_m: float) -> float:
    """Equivalent (indicated, no compressibility) airspeed: TAS sqrt(rho / rho0) (m/s)."""
    from autopilot.interface.atmosphere import density_kg_m3

    return tas_m_s * math.sqrt(density_kg_m3(alt_m) / density_kg_m3(0.0))


def _geodetic(sim, p_ned):
    from sitl.models.sensors import geodetic_from_ned

    lat, lon, alt = geodetic_from_ned(sim.home, np.asarray(p_ned)[None, :])
    return float(np.ravel(lat)[0]), float(np.ravel(lon)[0]), float(np.ravel(alt)[0])


@njit(cache=True)
def _attitude_and_flow_angles(C, v, wind_ned):
    """Quaternion (N, 4) of every body -> NED DCM (frames.dcm_to_quat), angle of attack and sideslip (N,) rad of
    the CG velocity relative to the air (wind_ned (N, 3) in NED)."""
    n = C.shape[0]
    quat = np.empty((n, 4))
    alpha = np.empty(n)
    beta = np.empty(n)
    for k in range(n):
        quat[k] = dcm_to_quat(C[k])
        va = np.empty(3)
        for i in range(3):
            va[i] = v[k, i] - (C[k, 0, i] * wind_ned[k, 0] + C[k, 1, i] * wind_ned[k, 1] + C[k, 2, i] * wind_ned[k, 2])
        alpha[k] = math.atan2(va[2], va[0])
        speed = math.sqrt(va[0] * va[0] + va[1] * va[1] + va[2] * va[2])
        beta[k] = math.asin(max(-1.0, min(1.0, va[1] / max(speed, 1e-9))))
    return quat, alpha, beta


class ControlChannel:
    """MBA_SIM_EVENT receiver on 127.0.0.1: faults injected at a simulation time, and lockstep holds.

    A hold (MBA_SIM_EVENT_TYPE_HOLD at ``start_time_usec``) is a breakpoint: :meth:`due_hold` tells the run
    loop when the frame at or after its time is next, the loop acknowledges it to the sender (the same
    event sent back, stamped with the held frame's time) and waits in :meth:`wait_release` until an
    MBA_SIM_EVENT_TYPE_RELEASE arrives. A ground station that sends a command while the SITL is held thus
    has it taken by the autopilot before that frame's loop, whatever the wall-clock timing (``mba fly``
    flies its scenario commands so in lockstep). A release while nothing is held is refused (counted)."""

    def __init__(self, port: int, n_aircraft: int, root: int, token: int = 0, holds=()):
        """``holds``: (simulation time s, acknowledgement port on 127.0.0.1) of holds set at start (``mba sitl
        --hold``), so that a hold early in the flight cannot arrive after its time."""
        self.token = token
        self.forged = 0
        """Events without the link token (a SITL started with a key)."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, port))
        self.sock.setblocking(False)
        self.mav = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
        self.mav.robust_parsing = True
        self.n = n_aircraft
        self.root = root
        self.rejected = 0
        self.holds: list[tuple[float, tuple]] = sorted((float(t), (HOST, int(p))) for t, p in holds)
        """Pending holds: (simulation time s, sender address), in time order."""
        self._pending: list[Event] = []  # events that arrived while held
        self._released = False

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def poll(self) -> list[Event]:
        """The fault events received since the last call (holds are registered, not returned)."""
        self._drain()
        events, self._pending = self._pending, []
        return events

    def _drain(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # an ICMP error of an earlier acknowledgement: nothing to read
                continue
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # malformed datagram: counted, never fatal
                self.rejected += 1
                continue
            for m in msgs:
                if self.token and m.get_type() == "MBA_SIM_EVENT" and m.link_token != self.token:
                    self.forged += 1
                elif m.get_type() == "MBA_SIM_EVENT" and m.event == dialect.MBA_SIM_EVENT_TYPE_HOLD:
                    self.holds.append((m.start_time_usec / 1e6, addr))
                    self.holds.sort(key=lambda h: h[0])
                elif m.get_type() == "MBA_SIM_EVENT" and m.event == dialect.MBA_SIM_EVENT_TYPE_RELEASE:
                    self._released = True
                else:
                    ev = self._event(m)
                    if ev is None:
                        self.rejected += 1
                    else:
                        self._pending.append(ev)

    def due_hold(self, t_s: float) -> bool:
        """True if a hold is due at the frame of time ``t_s`` (s): the earliest hold at or before it is then
        acknowledged to its sender (MBA_SIM_EVENT_TYPE_HOLD stamped ``t_s``) and removed (several due at
        once are held one after the other at the same frame)."""
        self._drain()
        if self._released:  # a release with nothing held: refused
            self._released = False
            self.rejected += 1
        if not self.holds or self.holds[0][0] > t_s + 1e-9:
            return False
        _, addr = self.holds.pop(0)
        ack = self.mav.mba_sim_event_encode(int(round(t_s * 1e6)), dialect.MBA_SIM_EVENT_TYPE_HOLD, 0, 0,
                                            [0.0] * 4, self.token).pack(self.mav)
        try:
            self.sock.sendto(ack, addr)
        except OSError:
            pass
        return True

    def wait_release(self, timeout_s: float, stop=lambda: False) -> bool:
        """Block until a release arrives (True), ``timeout_s`` s pass or ``stop()`` (False)."""
        deadline = time.monotonic() + timeout_s
        while not stop():
            self._drain()
            if self._released:
                self._released = False
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            select.select([self.sock], [], [], min(left, 0.2))
        return False

    def _event(self, m) -> Event | None:
        if m.get_type() != "MBA_SIM_EVENT":
            return None
        if not all(math.isfinite(x) for x in m.params):
            return None  # a NaN or infinite bias or value is refused, never applied
        kind = _EVENT_NAMES.get(m.event)
        if kind is None or not kind.startswith(("sensor_", "actuator_")) or not 0 <= m.aircraft < self.n:
            return None
        t = m.start_time_usec / 1e6
        if kind.startswith("sensor_"):
            if not 0 <= m.channel < len(SENSORS):
                return None
            p = {"sensor": SENSORS[m.channel], "aircraft": int(m.aircraft)}
            if kind == "sensor_bias":
                width = {"gyro": 3, "accel": 3, "mag": 3, "encoder": 2, "gps": 3}.get(SENSORS[m.channel], 1)
                p["value"] = [float(x) for x in m.params[:width]]
                if bias_fault(SENSORS[m.channel], p["value"], check_width=False) is not None:  # NaN or beyond the physical bound
                    return None
            if kind.startswith("sensor_") and SENSORS[m.channel] == "encoder" and m.aircraft == self.root:
                return None  # the root aircraft has no joint (and no encoder)
        else:
            if not 0 <= m.channel < 5:
                return None
            p = {"channel": channel_names(self.n)[control_index(m.aircraft, m.channel)]}
            if kind == "actuator_stuck" and m.params[1] > 0.5:
                if not abs(m.params[0]) <= math.radians(MAX_STUCK_DEG):  # NaN or beyond a surface's travel
                    return None
                p["value_rad"] = float(m.params[0])
        return Event(t, kind, p, 0)

    def close(self) -> None:
        self.sock.close()


FIRST_ANSWER_WAIT_S = 120.0
"""Real time: the longest the SITL holds its first frame for the autopilot's first answer (s; at least the
link's timeout). The autopilot compiles its kernels before its clock starts (:mod:`autopilot.warmup`): tens
of seconds on an empty numba cache, about a second on a warm one."""
FIRST_FRAME_RESEND_S = 0.1
"""Real time: the period (s) at which the held first frame is resent until the autopilot answers."""


def _first_answer(link, wait_s: float, stopped, log):
    """Real time: resend the first frame every FIRST_FRAME_RESEND_S until the autopilot's first commands arrive
    (returned) or ``wait_s`` passes (None; the clock then starts anyway, announced): a paced flight does not
    fly on uncontrolled through the autopilot's start-up."""
    start, attempt = time.monotonic(), 0
    while not stopped() and time.monotonic() - start < wait_s:
        if attempt:
            link.resend_frame(min(attempt, 255))  # MBA_FRAME.attempt is a uint8
        attempt += 1
        resend_at = time.monotonic() + FIRST_FRAME_RESEND_S
        while time.monotonic() < resend_at:
            cm = link.poll_commands()
            if cm is not None:
                if time.monotonic() - start > 1.0:
                    log(f"mba sitl: the autopilot answered after {time.monotonic() - start:.1f} s; the clock starts")
                return cm
            time.sleep(0.002)
    if not stopped():
        log(f"mba sitl: no answer from the autopilot in {wait_s:g} s; the clock starts anyway")
    return None


def run(af: Airframe, *, lockstep: bool = True, speedup: float = 1.0, seed: int = 0,
        scenario: Scenario | None = None, duration_s: float | None = None, bind=(HOST, 9002),
        peer=(HOST, 9003), control_port: int | None = CONTROL_PORT, timeout_s: float = 10.0, resend_s: float = 1.0,
        log_path: str | None = None, truth_rate_hz: float = TRUTH_RATE_HZ, link_token: int = 0, pipe=None,
        answer=None, handle_signals: bool = True, pipelined: bool = False, holds=(), log=print) -> dict:
    """Run the SITL until ``duration_s`` (or the scenario's), the autopilot goes away, or SIGINT/SIGTERM.

    In one process (:mod:`sitl.jobs.inprocess`): ``pipe`` (an in-memory
    :class:`autopilot.interface.link.MemoryPipe`) instead of the UDP socket, ``answer()`` called after every
    frame is sent, before its commands are awaited (the autopilot's loop on the other end of the pipe;
    lockstep only), ``control_port`` None (no control channel) and ``handle_signals`` False (a worker
    thread cannot install signal handlers).

    ``pipelined`` (lockstep only): frame k is sent, then the plant steps from k to k + 1 with the commands
    that answered frame k - 1 (the trim's before the first answer) and samples frame k + 1, while the
    autopilot computes frame k's commands; they are awaited after that and act over [k + 1, k + 2]. One
    frame of delay (dt), as on hardware where the commands of a loop leave at its end; the two processes
    use the two cores; deterministic as the plain lockstep (each step's commands are fixed by the frames
    before it, whatever the timing). The truth log records the commands each step used.

    ``holds``: lockstep holds set at start, (simulation time s, 127.0.0.1 port their acknowledgement goes to)
    (:class:`ControlChannel`)."""
    if not lockstep and not (math.isfinite(speedup) and speedup > 0.0):
        raise ValueError(f"speed-up {speedup!r}: must be finite and > 0")
    if answer is not None and not lockstep:
        raise ValueError("an in-process autopilot (answer) flies in lockstep only")
    if pipelined and not lockstep:
        raise ValueError("a pipelined lockstep is a lockstep: drop --realtime")
    sim = Simulator(af, seed=seed, scenario=scenario)
    truth_every_steps(sim, truth_rate_hz)  # refuse a bad rate before binding anything
    duration = duration_s if duration_s is not None else (scenario.duration_s if scenario else None)
    truth_log = TruthLog(sim, log_path)  # streamed to the file as the run goes (None: not recorded)
    stop = {"flag": False}

    def _stop(*_):
        stop["flag"] = True

    # compile the per-frame kernels before the clock starts (a cold numba cache takes seconds)
    sensor_messages(dialect.MAVLink(None), sim, copy.deepcopy(sim.sensors).sample(sim.sensor_truth()))
    try:
        per = min(resend_s, timeout_s)
        link = SitlLink(bind, peer, lockstep=lockstep, timeout_s=per,
                        max_retries=max(0, int(math.ceil(timeout_s / per - 1e-9)) - 1), token=link_token, pipe=pipe)
    except OSError as exc:
        truth_log.close()
        raise OSError(f"cannot bind the SITL link to {bind[0]}:{bind[1]}: {exc.strerror}") from None
    try:
        control = None if control_port is None else ControlChannel(control_port, af.n, af.root_index, link_token,
                                                                   holds if lockstep else ())
    except OSError as exc:
        link.close()
        truth_log.close()
        raise OSError(f"cannot bind the control channel to {HOST}:{control_port}: {exc.strerror}") from None
    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)} if handle_signals else {}
    mav = link.mav
    commands = sim.trim.controls.copy()
    behind = 0
    reason = "duration reached"
    t_wall0 = time.monotonic()
    to = link.peer
    log(f"mba sitl: {af.name}, {'lockstep' if lockstep else f'real time x{speedup:g}'}, seed {seed}, "
        f"link {link.address[0]}:{link.address[1]} -> {to[0]}:{to[1]}, "
        + (f"control port {control.port}, " if control is not None else "no control channel, ")
        + ("authenticated (link key)" if link_token else "NOT authenticated (no --link-key: any local process "
           "can send events to the control port)"))

    def exchange(frame_no: int, t_us: int, msgs):
        """Send a frame and, in lockstep, return its answer (LinkTimeout after every resend)."""
        link.send_frame(frame_no, t_us, msgs)
        if answer is not None:
            answer()
        return link.wait_commands(frame_no) if lockstep else None

    def next_frame():
        """The sensor and truth messages of the present state, and its time (us)."""
        msgs = sensor_messages(mav, sim, sim.sample_sensors()) + truth_messages(mav, sim, truth_rate_hz)
        return msgs, int(round(sim.t_s * 1e6))

    try:
        frame = 0
        ahead = None  # pipelined: the next frame, sampled while the autopilot computed the last one's commands
        while not stop["flag"] and (duration is None or sim.t_s < duration - 1e-9):
            released = True
            while released and lockstep and control is not None and control.due_hold(sim.t_s):
                released = control.wait_release(timeout_s, lambda: stop["flag"])
            if not released:
                reason = f"held at {sim.t_s:.2f} s for {timeout_s:g} s without a release"
                break
            for ev in control.poll() if control is not None else ():
                sim._events.append(ev)
                sim._events.sort(key=lambda e: e.t_s)
            msgs, t_us = ahead if ahead is not None else next_frame()
            ahead = None
            if pipelined:  # frame k sent; the plant steps with the commands of frame k - 1 meanwhile
                link.send_frame(frame, t_us, msgs)
                if answer is not None:
                    answer()
                if log_path:
                    truth_log.record(sim.truth, commands)
                try:
                    sim.step(commands)
                    dep = departure.check(sim)
                except (ValueError, FloatingPointError) as exc:
                    dep = departure.from_error(sim.t_s, exc)
                if dep is None and (duration is None or sim.t_s < duration - 1e-9):
                    ahead = next_frame()
                try:
                    commands = _commands(link.wait_commands(frame), af.n, commands)
                except LinkTimeout as exc:
                    reason = str(exc)
                    break
                frame += 1
                if dep is not None:
                    reason = dep.text
                    log(f"mba sitl: {reason}")
                    _announce(link, exchange, sim, frame, dep)
                    truth_log.departure = dep.as_dict()
                    break
                continue
            if lockstep:
                try:
                    cm = exchange(frame, t_us, msgs)
                except LinkTimeout as exc:
                    reason = str(exc)
                    break
                commands = _commands(cm, af.n, commands)
            else:
                exchange(frame, t_us, msgs)
                if frame == 0:  # the clock starts when the autopilot answers (its start-up is not flown through)
                    cm = _first_answer(link, max(timeout_s, FIRST_ANSWER_WAIT_S), lambda: stop["flag"], log)
                    t_wall0 = time.monotonic()
                else:
                    cm = link.poll_commands()
                if cm is not None:
                    commands = _commands(cm, af.n, commands)
                target = t_wall0 + (sim.t_s + sim.dt_s) / speedup
                lag = target - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
                elif lag < -sim.dt_s / speedup:
                    behind += 1
                    if behind in (1, 10, 100, 1000) or behind % 10000 == 0:
                        log(f"mba sitl: cannot keep up with x{speedup:g}: {behind} steps late "
                            f"({-lag * 1000:.1f} ms behind)")
            if log_path:
                truth_log.record(sim.truth, commands)
            try:
                sim.step(commands)
                dep = departure.check(sim)
            except (ValueError, FloatingPointError) as exc:  # the plant left the model's range: a result
                dep = departure.from_error(sim.t_s, exc)
            if dep is not None:
                frame += 1
                reason = dep.text
                log(f"mba sitl: {reason}")
                _announce(link, exchange, sim, frame, dep)
                truth_log.departure = dep.as_dict()
                break
            if frame == 0 and not lockstep:  # re-anchor after the first step (its kernels compile)
                t_wall0 = time.monotonic() - sim.t_s / speedup
            frame += 1
        if stop["flag"]:
            reason = "stopped by signal"
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        link.close()
        if control is not None:
            control.close()
    rejected, forged = (control.rejected, control.forged) if control is not None else (0, 0)
    stats = {"reason": reason, "departure": truth_log.departure, "t_s": sim.t_s, "frames": frame, "late_steps": behind,
             "wall_s": time.monotonic() - t_wall0, "link": dict(link.stats),
             "control_rejected": rejected, "control_forged": forged, "events": sim.applied_events}
    if log_path:
        truth_log.close()
        stats["log"] = str(log_path)
    stats["peak_rss_mib"] = round(peak_rss_mib(), 1)
    log(f"mba sitl: {reason}; {sim.t_s:.2f} s simulated in {stats['wall_s']:.2f} s, peak RSS {stats['peak_rss_mib']:.1f} "
        f"MiB; link {json.dumps(stats['link'])}; control {json.dumps({'rejected': rejected, 'forged': forged})}")
    return stats


def _announce(link, exchange, sim, frame: int, dep) -> None:
    """Send the departure as a STATUSTEXT (severity CRITICAL) in one last frame (``exchange``), so the
    autopilot relays it to its ground stations; in lockstep wait (bounded by the link's timeout) for that
    frame's answer."""
    text = dep.statustext().encode()
    try:
        exchange(frame, int(round(sim.t_s * 1e6)), [link.mav.statustext_encode(dialect.MAV_SEVERITY_CRITICAL, text)])
    except LinkTimeout:
        pass


def _commands(msg, n: int, previous: np.ndarray) -> np.ndarray:
    c = np.asarray(msg.commands[:CHANNELS_PER_AIRCRAFT * n], dtype=float)
    if c.size != CHANNELS_PER_AIRCRAFT * n or not np.all(np.isfinite(c)):
        return previous  # malformed: keep the last good commands
    return c


def plant_inputs(airframe: str, scenario: str | None, aero: str | None, seed: int | None):
    """The SITL's airframe (with ``aero``, else the scenario's aerodynamics), scenario (None without a file)
    and seed (``seed``, else the scenario's, else 0) from the command line's values."""
    from autopilot.interface.airframe import load_airframe, with_aero
    from autopilot.interface.channels import channel_names
    from sitl.executive.scenario import load_scenario

    af = load_airframe(airframe)
    scen = load_scenario(scenario, af.n, channel_names(af.n)) if scenario else None
    af = with_aero(af, aero or (scen.aero if scen else None))
    seed = seed if seed is not None else (scen.seed if scen and scen.seed is not None else 0)
    return af, scen, seed


def main_from_args(args) -> int:
    from autopilot.interface.argtypes import UsageError

    if args.speedup is not None and not args.realtime:
        raise UsageError("--speedup paces real time only: it is ignored in lockstep (add --realtime, or drop it)")
    if args.pipelined and args.realtime:
        raise UsageError("--pipelined is a lockstep mode: drop --realtime")
    from autopilot.interface.link_key import LinkKeyError, load_link_key

    try:
        token = load_link_key(args.link_key) if args.link_key else 0
    except LinkKeyError as exc:
        print(f"mba sitl: {exc}", file=sys.stderr)
        return 2
    af, scen, seed = plant_inputs(args.airframe, args.scenario, getattr(args, "aero", None), args.seed)
    stats = run(af, lockstep=not args.realtime, speedup=args.speedup or 1.0, seed=seed, scenario=scen,
                duration_s=args.duration, bind=args.bind, peer=args.autopilot,
                control_port=args.control_port, timeout_s=args.timeout, resend_s=args.resend, log_path=args.log,
                truth_rate_hz=args.truth_rate, link_token=token, pipelined=args.pipelined, holds=args.hold,
                log=lambda s: print(s, file=sys.stderr, flush=True))
    return exit_status(stats)


def exit_status(stats: dict) -> int:
    """``mba sitl``'s exit status for the statistics of :func:`run`: 0 for a run that ended cleanly (its
    duration, a signal, or a departure: a result of the flight, recorded in the log), 3 otherwise."""
    if stats["departure"] is not None:
        return 0
    return 0 if stats["reason"] in ("duration reached", "stopped by signal") else 3


def _truth_rate(text: str) -> float:
    import argparse

    from autopilot.interface.argtypes import positive

    rate = positive(text)
    if rate > 100.0 + 1e-9:
        raise argparse.ArgumentTypeError(f"{text}: at most the physics rate, 100 Hz")
    return rate


def _hold(text: str) -> tuple[float, int]:
    import argparse

    t, sep, port = text.partition("@")
    try:
        t_s, p = float(t), int(port)
    except ValueError:
        t_s, p = math.nan, -1
    if not sep or not (math.isfinite(t_s) and t_s >= 0.0) or not 1 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"{text}: T@PORT, T >= 0 s of simulation time, PORT 1..65535")
    return t_s, p


def _log_path(text: str) -> str:
    import argparse

    from pathlib import Path

    if not text.endswith((".h5", ".hdf5", ".npz")):
        raise argparse.ArgumentTypeError(f"{text}: a truth log is .h5 (streamed HDF5) or .npz")
    if not Path(text).resolve().parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no folder {Path(text).resolve().parent}")
    return text


def add_arguments(p) -> None:
    from autopilot.interface import argtypes as at

    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="physics waits for the autopilot (default)")
    mode.add_argument("--realtime", action="store_true", help="paced to the wall clock times --speedup")
    p.add_argument("--pipelined", action="store_true", help="lockstep, the plant stepping while the autopilot "
                   "computes: the commands answering frame k act from frame k + 1 on (one frame of delay, as on "
                   "hardware; deterministic)")
    p.add_argument("--speedup", type=at.speedup, default=None,
                   help=f"real-time pacing factor, > 0 and <= {at.MAX_SPEEDUP:g} (--realtime only; default 1)")
    p.add_argument("--seed", type=at.int_at_least(0), default=None, help="random seed (sensors, turbulence)")
    p.add_argument("--scenario", help="scenario TOML file (events, wind)")
    p.add_argument("--duration", type=at.positive, default=None, help="simulated seconds to run (default: "
                   "scenario's, else until the autopilot stops)")
    p.add_argument("--bind", type=at.address, default=f"{HOST}:9002", help="SITL link address (127.0.0.1:PORT)")
    p.add_argument("--autopilot", type=at.address, default=f"{HOST}:9003",
                   help="autopilot link address (127.0.0.1:PORT)")
    p.add_argument("--control-port", type=at.port, default=CONTROL_PORT, help="UDP port of the event channel")
    p.add_argument("--timeout", type=at.positive, default=10.0,
                   help="seconds without autopilot answers before giving up")
    p.add_argument("--log", type=_log_path, help="write the ground-truth log here: .h5 (streamed HDF5, readable while written) "
                   "or .npz (converted at the end); sitl.executive.truthlog")
    p.add_argument("--truth-rate", type=_truth_rate, default=TRUTH_RATE_HZ,
                   help=f"MBA_TRUTH snapshot rate in Hz (default {TRUTH_RATE_HZ:g}; 100 = every frame)")
    p.add_argument("--hold", type=_hold, action="append", default=[], metavar="T@PORT",
                   help="lockstep: hold before the first frame at or after T s of simulation time until a release, "
                        "acknowledged to 127.0.0.1:PORT (as an MBA_SIM_EVENT HOLD on the control port, but set at "
                        "start); repeatable")
    p.add_argument("--resend", type=at.positive, default=1.0, help="lockstep: seconds without an answer before a "
                   "frame is sent again (default 1)")
    p.add_argument("--link-key", help="link key file (mode 0600, written by mba fly): authenticates the link and "
                   "the control port")
