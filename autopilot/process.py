"""``mba autopilot``: the flight code as its own process, on the SITL link (or hardware speaking it).

It sees only MAVLink: HIL_SENSOR, HIL_GPS and MBA_JOINT_ENCODERS in, MBA_ACTUATOR_COMMANDS out, one
answer per frame; in lockstep its clock is the frame time (:class:`autopilot.executive.LockstepClock`).
It refuses, before flying, a controller whose airframe configuration hash does not match (exit 2).
At the end it prints the loop statistics (loops, overruns, period and compute time).

Not here yet (open issues): real-time scheduling against the wall clock, modes, failsafes and the
ground-station services.
"""

from __future__ import annotations

import json
import signal
import sys

from sitl.airframe import load_airframe
from sitl.link import HOST, AutopilotLink

from .executive import LockstepClock
from .flight import FlightCode
from .hal import decode_frame


def run(af, *, bind=(HOST, 9003), sitl=(HOST, 9002), duration_s: float | None = None, timeout_s: float = 10.0,
        controller_path=None, log=print) -> dict:
    """Fly until the SITL stops sending (``timeout_s``), ``duration_s`` of frame time, or a signal."""
    fc = FlightCode(af, controller_path=controller_path)
    clock = LockstepClock(1.0 / fc.dt_s)
    stop = {"flag": False}
    old = {s: signal.signal(s, lambda *_: stop.update(flag=True)) for s in (signal.SIGINT, signal.SIGTERM)}
    reason = "SITL stopped sending"
    try:
        with AutopilotLink(bind, sitl) as link:
            log(f"mba autopilot: {af.name}, controller {fc.controller.path.name} (order {fc.controller.K.nstates}, "
                f"dt {fc.dt_s:g} s), link {link.address[0]}:{link.address[1]} <-> {sitl[0]}:{sitl[1]}")
            first = True
            while not stop["flag"]:
                frame = link.receive_frame(max(timeout_s, 60.0) if first else timeout_s)
                if frame is None:
                    break
                first = False
                t_s = frame.t_us / 1e6
                fc.push(decode_frame(frame, af.n))
                clock.run_once(t_s, lambda: None)
                commands = fc.step(t_s)
                link.send_commands(frame.frame_no, frame.t_us, commands)
                if duration_s is not None and t_s >= duration_s:
                    reason = "duration reached"
                    break
            if stop["flag"]:
                reason = "stopped by signal"
            stats = {"reason": reason, "loop": clock.stats.summary().as_dict(), "link": dict(link.stats),
                     "engaged": fc.engaged}
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    log(f"mba autopilot: {reason}; {json.dumps(stats['loop'])}")
    return stats


def main_from_args(args) -> int:
    from .params import ParamError

    af = load_airframe(args.airframe)
    try:
        stats = run(af, bind=_addr(args.bind), sitl=_addr(args.sitl), duration_s=args.duration,
                    timeout_s=args.timeout, controller_path=args.controller,
                    log=lambda s: print(s, file=sys.stderr, flush=True))
    except (ValueError, ParamError) as exc:  # includes ControllerMismatch / ControllerFileError
        print(f"mba autopilot: refusing to fly: {exc}", file=sys.stderr)
        return 2
    return 0 if stats["reason"] in ("SITL stopped sending", "duration reached", "stopped by signal") else 3


def _addr(text: str):
    host, _, port = text.rpartition(":")
    return (host or HOST, int(port))


def add_arguments(p) -> None:
    p.add_argument("--sitl", default=f"{HOST}:9002", help="address of the SITL link")
    p.add_argument("--bind", default=f"{HOST}:9003", help="address this autopilot listens on")
    p.add_argument("--controller", help="controller file (default params/controllers/NAME.npz)")
    p.add_argument("--duration", type=float, default=None, help="stop after this much frame time (s)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds without frames before stopping")
