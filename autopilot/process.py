"""``mba autopilot``: the flight code as its own process, on the SITL link (or hardware speaking it).

It sees only MAVLink: HIL_SENSOR, HIL_GPS and MBA_JOINT_ENCODERS in, MBA_ACTUATOR_COMMANDS out. It
refuses, before flying, a controller whose airframe configuration hash does not match (exit 2).

Scheduling (:mod:`autopilot.executive`):

- lockstep (default): one loop per SITL frame, the frame's time is the clock; the SITL waits for the
  answer, so the flight is deterministic and runs as fast as both processes can;
- ``--realtime``: loops on absolute deadlines of the monotonic clock at SCHED_LOOP_RATE; each loop
  queues every frame that arrived since the last one and flies them in time order, each at its own time
  stamp (:func:`consume_frames`: a late loop catches up, so no sensor sample is overwritten unread and
  the discrete laws keep their sample time in frame time), within CATCHUP_BUDGET_PERIODS of wall time
  (the rest waits for the next loop: after a long stall fresh commands go out every few periods while
  the backlog drains), and answers the newest it flew; a loop without a frame repeats the last commands
  and does not run the laws (they are discrete in the sensor time). Counted in the link statistics:
  ``caught_up_frames``, ``catch_up_loops``, ``max_backlog_frames``, ``unflown_frames``, ``merged_frames``
  (beyond MAX_BACKLOG_FRAMES, 0.25 s, the oldest frames are merged: samples pushed, one filter step),
  ``loops_without_frame``, ``overloads`` (autopilot.overload) and ``nonfinite_commands``
  (:meth:`Vehicle.loop`'s guard).
  ``--test-loop-delay`` is a hidden TEST HOOK (:func:`loop_delay_hook`): it delays a fixed pattern of
  loops to starve the loop deterministically.

Ground stations (:mod:`autopilot.gcs.server`): ``--gcs`` endpoints (default ``udpout:127.0.0.1:14550``
and ``udpin:127.0.0.1:14540``), serviced after every loop within a budget of 20 % of the loop period
(:data:`autopilot.gcs.server.BUDGET_FRACTION`: a flood of ground-station traffic cannot stall the loop);
``--no-gcs`` runs without them.
``--state-dir`` keeps parameters, the mission and the signing timestamp across runs; ``--tlog`` logs
every ground-station message; ``--signing-key`` (a file readable by its owner only) turns on MAVLink 2
signing for the ground-station links. ``--link-key`` (a 0600 file of :mod:`autopilot.interface.link_key`,
written by ``mba fly``) authenticates the SITL link: only frames carrying its token are flown.

At the end it prints the loop statistics (loops, overruns, period and compute time) and the link counts.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

from autopilot.interface.airframe import load_airframe
from autopilot.interface.link import HOST, AutopilotLink
from autopilot.interface.resources import peak_rss_mib

from .executive import LockstepClock, RealTimeScheduler
from .hal import decode_frame
from .params import ParamStore
from .vehicle import Vehicle

DEFAULT_GCS = ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14540")


def run(af, *, bind=(HOST, 9003), sitl=(HOST, 9002), duration_s: float | None = None, timeout_s: float = 10.0,
        controller_path=None, realtime: bool = False, gcs=DEFAULT_GCS, state_dir=None, tlog=None,
        signing_key=None, params_file=None, link_token: int = 0, loop_delay: str | None = None,
        log=print) -> dict:
    """Fly until the SITL stops sending (``timeout_s``), ``duration_s`` of frame time, or a signal.
    ``loop_delay``: the test hook of :func:`loop_delay_hook` (real time only)."""
    if loop_delay is not None and not realtime:
        raise ValueError("--test-loop-delay throttles the real-time loop: add --realtime")
    vehicle = build_vehicle(af, controller_path=controller_path, state_dir=state_dir, params_file=params_file)
    if realtime:  # the kernels compiled (or loaded from the numba cache) before the clock starts
        from .warmup import warm_up

        took, engaged = warm_up(af, vehicle.params, controller_path=controller_path)
        log(f"mba autopilot: flight code warmed up in {took:.1f} s on synthetic samples"
            + ("" if engaged else " (its laws did not engage: they compile in flight)"))
    state = vehicle.state_dir
    rate_hz = vehicle.params["SCHED_LOOP_RATE"]  # read-only: FlightCode checked the controller runs at it
    throttle = loop_delay_hook(loop_delay, rate_hz) if loop_delay is not None else None
    stats = vehicle.loop_stats
    server = None
    if gcs:
        from .gcs.server import GroundStationServer

        server = GroundStationServer(vehicle, list(gcs), state_dir=state, tlog_path=tlog, signing_key_path=signing_key)
    stop = {"flag": False}
    old = {s: signal.signal(s, lambda *_: stop.update(flag=True)) for s in (signal.SIGINT, signal.SIGTERM)}
    reason = "SITL stopped sending"
    try:
        with AutopilotLink(bind, sitl, token=link_token) as link:
            fc = vehicle.fc
            log(f"mba autopilot: {af.name}, controller {fc.controller.path.name} (order {fc.controller.nstates}, "
                f"dt {fc.dt_s:g} s), {'real time' if realtime else 'lockstep'}, link {link.address[0]}:"
                f"{link.address[1]} <-> {sitl[0]}:{sitl[1]} ({'authenticated' if link_token else 'NOT authenticated: no --link-key'})"
                + (f", ground stations {', '.join(server.describe())}" if server else ""))
            if throttle is not None:
                log(f"mba autopilot: TEST HOOK --test-loop-delay {loop_delay}: {100 * throttle.share:.0f}% of the "
                    "loops are delayed on purpose")
            if realtime:
                reason = _realtime_loop(vehicle, link, server, stats, stop, duration_s, timeout_s, rate_hz,
                                        throttle=throttle)
            else:
                reason = _lockstep_loop(vehicle, link, server, stats, stop, duration_s, timeout_s, rate_hz)
            if stop["flag"]:
                reason = "stopped by signal"
            result = {"reason": reason, "loop": stats.summary().as_dict(), "link": dict(link.stats),
                      "engaged": fc.engaged, "mode": int(vehicle.modes.mode), "peak_rss_mib": round(peak_rss_mib(), 1)}
            if server is not None:
                result["gcs"] = server.stats()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if server is not None:
            server.close()
    log(f"mba autopilot: {reason} (peak RSS {result.get('peak_rss_mib', 0.0):.1f} MiB); {json.dumps(result['loop'])}")
    return result


def build_vehicle(af, *, controller_path=None, state_dir=None, params_file=None) -> Vehicle:
    """The vehicle of ``af``: the built-in parameter defaults, the airframe's defaults file over them
    (:func:`autopilot.params.airframe_defaults_path`), then the state folder's (checked, :func:`check_state_file`), then
    ``params_file``; the controller file ``controller_path`` (default the airframe's)."""
    params = ParamStore.for_airframe(af.name)
    state = Path(state_dir) if state_dir else None
    if state is not None:
        state.mkdir(parents=True, exist_ok=True)
        if (state / "params.parm").is_file():
            check_state_file(state / "params.parm")
            params.load_parm(state / "params.parm")
        if (state / "mission.waypoints").is_file():
            check_state_file(state / "mission.waypoints")
    if params_file:
        params.load_parm(params_file)
    return Vehicle(af, params, controller_path=controller_path, state_dir=state)


def answer_frame(vehicle, link, clock: LockstepClock, frame) -> float:
    """One lockstep loop: the frame's SITL text relayed, its sensor samples to the estimator, the loop at
    the frame's time, the commands sent back on ``link`` answering it; returns the frame's time (s)."""
    t_s = frame.t_us / 1e6
    relay_sitl_text(vehicle, frame)
    vehicle.push(decode_frame(frame, vehicle.fc.af.n))
    box = {}
    clock.run_once(t_s, lambda: box.update(c=vehicle.loop(t_s)))
    link.send_commands(frame.frame_no, frame.t_us, box["c"])
    return t_s


def relay_sitl_text(vehicle, frame) -> None:
    """STATUSTEXT of the SITL in a frame (a departure of the plant) to the ground stations, prefixed "SITL:"."""
    for m in frame.messages.get("STATUSTEXT", []):
        text = m.text.decode(errors="replace") if isinstance(m.text, bytes) else str(m.text)
        vehicle.event(int(m.severity), f"SITL: {text.rstrip(chr(0))}"[:50])


def check_state_file(path: Path) -> None:
    """Refuse a state file the vehicle could not have written (ParamError naming the file and line): it
    writes them whole, ending in a newline, through a temporary file and a rename, so an empty file or
    one whose last line is cut short is damage. The vehicle then refuses to start rather than fly on
    defaults; delete the file to start from the defaults."""
    from .params import ParamError

    text = path.read_bytes()
    if not text.strip():
        raise ParamError(f"{path}:1: empty state file (delete it to start from the defaults)")
    if not text.endswith(b"\n"):
        line = text.count(b"\n") + 1
        raise ParamError(f"{path}:{line}: truncated state file: its last line is cut short "
                         "(delete it to start from the defaults)")


LOCKSTEP_GCS_DATAGRAMS = 32
"""Datagrams read per ground-station socket per lockstep loop (no wall-clock budget in lockstep: what a
loop takes in does not depend on the machine's speed, so a ground station's command lands on the same
frame on a loaded machine as on an idle one; a flooding peer only slows the simulation)."""


def _lockstep_loop(vehicle, link, server, stats, stop, duration_s, timeout_s, rate_hz) -> str:
    """Lockstep: every frame answered in turn; ground-station input taken before each frame's loop (so a
    command sent while the SITL was held, :class:`sitl.executive.process.ControlChannel`, acts in the held
    frame's loop), telemetry sent after it."""
    clock = LockstepClock(rate_hz, stats)
    first = True
    last = time.monotonic()
    while not stop["flag"]:
        frame = link.receive_frame(0.05)  # short waits: a stop signal is seen within 0.05 s
        if frame is None:
            if time.monotonic() - last > (max(timeout_s, 60.0) if first else timeout_s):
                return "SITL stopped sending"
            if server is not None:  # ground stations are answered while the SITL is paused (or held)
                server.service(vehicle.t_s, max_datagrams=LOCKSTEP_GCS_DATAGRAMS)
            continue
        last = time.monotonic()
        first = False
        if server is not None:  # what arrived since the last frame, before this frame's loop
            server.intake(vehicle.t_s, max_datagrams=LOCKSTEP_GCS_DATAGRAMS)
        t_s = answer_frame(vehicle, link, clock, frame)
        if server is not None:
            server.outflow(t_s)
        if duration_s is not None and t_s >= duration_s:
            return "duration reached"
    return "stopped by signal"


def consume_frames(vehicle, frames):
    """Every frame of ``frames`` (received since the last loop, oldest first: the link refuses a frame
    older than one it has taken) through the flight code in time order, each at its own time stamp:
    its SITL text relayed, its samples pushed, one :meth:`Vehicle.loop` at its time. A late loop thus
    runs the estimator and the discrete laws once per sensor frame, exactly as lockstep does for the same
    frames, instead of once on the newest with the older samples overwritten. Returns the commands of the
    newest frame (the answer that goes out; the older ones are superseded)."""
    n = vehicle.fc.af.n
    commands = None
    for frame in frames:
        relay_sitl_text(vehicle, frame)
        vehicle.push(decode_frame(frame, n))
        commands = vehicle.loop(frame.t_us / 1e6)
    return commands


CATCHUP_BUDGET_PERIODS = 3.0
"""Wall time (loop periods) one real-time loop may spend flying queued frames before it answers the
newest flown and leaves the rest for the next loop: after a long stall the SITL gets fresh commands
every few periods while the backlog drains, instead of none until all of it is flown."""


MAX_BACKLOG_FRAMES = 25
"""Frames (0.25 s at 100 Hz) the real-time loop keeps queued at most. When the flight code cannot keep
up for longer (it costs more than a period per frame: the backlog would grow without bound, and the
commands' delay with it), the frames beyond are merged deliberately: their samples are pushed in time
order (the sensor monitors see every one, with its time stamp) but the filters step once, on the next
frame flown, as before this catch-up existed; counted as ``merged_frames`` and announced (STATUSTEXT
WARNING once per episode)."""


def _realtime_loop(vehicle, link, server, stats, stop, duration_s, timeout_s, rate_hz, *, throttle=None,
                   clock=time.monotonic, sleep=time.sleep, catchup_budget_s: float | None = None,
                   max_backlog: int = MAX_BACKLOG_FRAMES) -> str:
    """``throttle``: the test hook of :func:`loop_delay_hook` (None in flight); ``clock``, ``sleep``: the
    scheduler's (injectable for tests); ``catchup_budget_s``: default CATCHUP_BUDGET_PERIODS periods;
    ``max_backlog``: :data:`MAX_BACKLOG_FRAMES`.

    Every frame received is flown, oldest first (:func:`consume_frames`); a loop flies at least one and
    goes on while frames are queued and its catch-up budget lasts, then answers the newest it flew."""
    from collections import deque

    from .overload import SHED_BUDGET_FACTOR, SHED_TELEMETRY_SLOWDOWN

    sched = RealTimeScheduler(rate_hz, stats, clock=clock, sleep=sleep)
    budget_s = _gcs_budget_s(rate_hz)
    catchup_s = CATCHUP_BUDGET_PERIODS / rate_hz if catchup_budget_s is None else catchup_budget_s
    monitor = vehicle.overload
    pending: deque = deque()  # frames received, not flown yet (oldest first)
    state = {"last_frame_wall": clock(), "frame": None, "commands": None, "reason": None,
             "caught_up": 0, "bursts": 0, "idle": 0, "first": True, "loop": 0, "backlog": 0, "merged": 0,
             "merged_run_until": -math.inf}

    def one_loop():
        start = clock()
        if throttle is not None:
            throttle(state["loop"])
        state["loop"] += 1
        fresh = False
        while (frame := link.receive_frame(0.0)) is not None:
            pending.append(frame)
            fresh = True
        now = clock()
        if fresh:
            state["last_frame_wall"] = now
        if not pending:
            wait = max(timeout_s, 60.0) if state["first"] else timeout_s
            if now - state["last_frame_wall"] > wait:
                state["reason"] = "SITL stopped sending"
            state["idle"] += 1
            if state["frame"] is not None and state["commands"] is not None:
                link.send_commands(state["frame"].frame_no, state["frame"].t_us, state["commands"])
            return
        state["first"] = False
        state["backlog"] = max(state["backlog"], len(pending))
        if len(pending) > max_backlog:  # the flight code cannot keep up: merge the oldest (MAX_BACKLOG_FRAMES)
            if state["merged_run_until"] < now:
                vehicle.event(4, f"real time: {len(pending)} frames queued, merging")  # MAV_SEVERITY_WARNING
            state["merged_run_until"] = now + 1.0
            n = vehicle.fc.af.n
            while len(pending) > max_backlog:
                frame = pending.popleft()
                relay_sitl_text(vehicle, frame)
                vehicle.push(decode_frame(frame, n))
                state["merged"] += 1
        flown = 0
        while pending:
            newest = pending.popleft()
            state["commands"] = consume_frames(vehicle, [newest])
            flown += 1
            if clock() - start > catchup_s:
                break
        state["caught_up"] += flown - 1
        state["bursts"] += flown > 1
        state["frame"] = newest
        t_s = newest.t_us / 1e6
        link.send_commands(newest.frame_no, newest.t_us, state["commands"])
        if server is not None:
            server.service(t_s, budget_s * (SHED_BUDGET_FACTOR if monitor.shedding else 1.0))
        if duration_s is not None and t_s >= duration_s:
            state["reason"] = "duration reached"

    while not stop["flag"] and state["reason"] is None:
        sched.run_once(one_loop)
        change = monitor.update(stats.overruns, stats.missed)  # CPU overload: announce, shed (autopilot.overload)
        if change is not None:
            vehicle.event(*change)
            vehicle.telemetry.slowdown = SHED_TELEMETRY_SLOWDOWN if monitor.shedding else 1.0
    link.stats["caught_up_frames"] = state["caught_up"]  # frames flown in a loop after an older one (late loops)
    link.stats["catch_up_loops"] = state["bursts"]  # loops that flew more than one frame
    link.stats["max_backlog_frames"] = state["backlog"]  # the most frames queued at a loop's start
    link.stats["unflown_frames"] = len(pending)  # received but not flown when the run ended
    link.stats["merged_frames"] = state["merged"]  # pushed without a loop of their own (MAX_BACKLOG_FRAMES)
    link.stats["overloads"] = monitor.entries
    link.stats["loops_without_frame"] = state["idle"]
    link.stats["nonfinite_commands"] = vehicle.nonfinite_commands
    return state["reason"] or "stopped by signal"


def loop_delay_hook(spec: str, rate_hz: float, sleep=time.sleep):
    """TEST HOOK (``mba autopilot --test-loop-delay SPEC``, hidden; real time only): a deterministic CPU
    starvation of the flight loop, independent of the machine's load. ``SPEC`` = ``PERIODS@K1,K2,...%N``:
    loop number i (0, 1, 2, ... since the start) with i mod N in {K1, K2, ...} first sleeps PERIODS loop
    periods, before it reads its frames. ``1.3@2,5,8%10`` delays 30 % of the loops by 13 ms at 100 Hz,
    so each of them overruns (the loop after it starts > SCHED_OVERRUN periods later) and its frames
    queue up. Returns ``throttle(i)``; ValueError on a malformed SPEC."""
    try:
        periods, rest = spec.split("@")
        ks, n = rest.split("%")
        delay_s, every = float(periods) / rate_hz, int(n)
        slots = frozenset(int(k) for k in ks.split(","))
    except ValueError:
        raise ValueError(f"--test-loop-delay {spec!r}: expected PERIODS@K1,K2,...%N, e.g. 1.3@2,5,8%10") from None
    if not (0.0 < delay_s < 10.0 and every >= 1 and slots and all(0 <= k < every for k in slots)):
        raise ValueError(f"--test-loop-delay {spec!r}: PERIODS > 0 (below 10 s), N >= 1, 0 <= K < N")

    def throttle(i: int) -> None:
        if i % every in slots:
            sleep(delay_s)

    throttle.share = len(slots) / every
    return throttle


def _gcs_budget_s(rate_hz: float) -> float:
    """Wall time (s) one ground-station service may take: BUDGET_FRACTION of the loop period."""
    from .gcs.server import BUDGET_FRACTION

    return BUDGET_FRACTION / rate_hz


def main_from_args(args) -> int:
    from autopilot.interface.link_key import load_link_key

    from .params import ParamError

    af = load_airframe(args.airframe)
    gcs = [] if args.no_gcs else (args.gcs or list(DEFAULT_GCS))
    try:
        token = load_link_key(args.link_key) if args.link_key else 0
        stats = run(af, bind=args.bind, sitl=args.sitl, duration_s=args.duration,
                    timeout_s=args.timeout, controller_path=args.controller, realtime=args.realtime, gcs=gcs,
                    state_dir=args.state_dir, tlog=args.tlog, signing_key=args.signing_key,
                    params_file=args.params, link_token=token, loop_delay=getattr(args, "test_loop_delay", None),
                    log=lambda s: print(s, file=sys.stderr, flush=True))
    except (ValueError, ParamError, OSError) as exc:  # includes ControllerMismatch / ControllerFileError
        print(f"mba autopilot: refusing to fly: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(stats))
    return 0 if stats["reason"] in ("SITL stopped sending", "duration reached", "stopped by signal") else 3


def add_arguments(p) -> None:
    from autopilot.interface import argtypes as at

    p.add_argument("--sitl", type=at.address, default=f"{HOST}:9002", help="address of the SITL link (127.0.0.1:PORT)")
    p.add_argument("--bind", type=at.address, default=f"{HOST}:9003",
                   help="address this autopilot listens on (127.0.0.1:PORT)")
    p.add_argument("--controller", help="controller file (default params/controllers/NAME.npz)")
    p.add_argument("--realtime", action="store_true", help="loop on the wall clock (default: lockstep)")
    p.add_argument("--gcs", action="append", metavar="ENDPOINT", type=at.endpoint,
                   help="ground-station endpoint udpout:127.0.0.1:PORT or udpin:127.0.0.1:PORT (repeatable; "
                        f"default {' and '.join(DEFAULT_GCS)})")
    p.add_argument("--no-gcs", action="store_true", help="no ground-station endpoints")
    p.add_argument("--state-dir", help="folder for parameters, mission and signing state across runs")
    p.add_argument("--params", help="a .parm file applied at start (after the state folder's)")
    p.add_argument("--tlog", help="write every ground-station message to this .tlog")
    p.add_argument("--signing-key", help="MAVLink 2 signing key file (32 bytes or a passphrase; mode 0600)")
    p.add_argument("--link-key", help="SITL link key file (mode 0600, written by mba fly)")
    p.add_argument("--duration", type=at.positive, default=None, help="stop after this much frame time (s)")
    p.add_argument("--timeout", type=at.positive, default=10.0, help="seconds without frames before stopping")
    # TEST HOOK, hidden from --help: a deterministic starvation of the real-time loop (loop_delay_hook)
    p.add_argument("--test-loop-delay", metavar="SPEC", default=None, help=argparse.SUPPRESS)
