"""The in-process lockstep engine: the SITL and the autopilot's flight code in one Python process, over
the same MAVLink 2 wire as the two processes.

The SITL's loop (:func:`sitl.executive.process.run`) sends every frame (HIL_SENSOR, HIL_GPS,
MBA_JOINT_ENCODERS, the truth messages, MBA_FRAME with the link token) as one datagram into an in-memory
pipe (:func:`autopilot.interface.link.memory_pipes`) instead of a UDP socket; the autopilot's end takes
it with the same :class:`autopilot.interface.link.AutopilotLink` checks and runs one lockstep loop
(:func:`autopilot.process.answer_frame`: decode, estimator, modes, laws), whose MBA_ACTUATOR_COMMANDS go
back the same way; the SITL then steps the plant with them. That is the order of work of the two
processes in lockstep, so the same inputs give the same flight: a bit-identical truth log
(``tests/integration/test_inprocess.py``).

What it leaves out: the ground station (no ground-station script: a scenario's ``[[command]]`` tables and
missions need the processes engine) and the SITL's control port (scenario events, gusts, turbulence and
faults are the SITL's own and fly the same). It saves the two processes' start-up (imports, numba cache
loads) and the UDP round trip of every frame.
"""

from __future__ import annotations

import time
from pathlib import Path

from autopilot.executive import LockstepClock
from autopilot.interface.airframe import load_airframe
from autopilot.interface.link import AutopilotLink, memory_pipes
from autopilot.interface.link_key import new_link_token
from autopilot.process import answer_frame, build_vehicle
from sitl.executive import process as sitl_process


def fly_in_process(airframe: str, run_dir, duration_s: float, *, scenario_file=None, seed: int = 1,
                   aero: str | None = None, plant_airframe: str | None = None, controller=None,
                   truth_log: str | None = None, timeout_s: float = 30.0) -> dict:
    """Fly ``duration_s`` (s) of the scenario in lockstep in this process, as ``mba sitl --lockstep`` (the
    airframe ``plant_airframe`` or ``airframe``, ``aero``, ``seed``, the truth log at ``truth_log``) with
    ``mba autopilot`` (``airframe``, ``controller``, state folder ``run_dir/state``) would. Writes
    ``sitl.log`` and ``autopilot.log`` to ``run_dir``; returns ``sitl`` (the SITL's statistics),
    ``sitl_exit`` (its exit status), ``autopilot`` (the autopilot's final statistics), ``autopilot_exit``,
    ``statustext`` (the vehicle's last 200 messages to ground stations, cut to STATUSTEXT's 50 bytes as a
    ground station reads them) and ``wall_s`` (s)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    af, scen, seed = sitl_process.plant_inputs(str(plant_airframe or airframe), scenario_file and str(scenario_file),
                                               aero, seed)
    vehicle = build_vehicle(load_airframe(airframe), controller_path=controller, state_dir=run_dir / "state")
    clock = LockstepClock(vehicle.params["SCHED_LOOP_RATE"], vehicle.loop_stats)
    token = new_link_token()
    sitl_end, autopilot_end = memory_pipes()
    ap_link = AutopilotLink(token=token, pipe=autopilot_end)
    lines: dict[str, list[str]] = {"sitl": [], "autopilot": []}
    fc = vehicle.fc
    lines["autopilot"].append(
        f"mba autopilot: {fc.af.name}, controller {fc.controller.path.name} (order {fc.controller.nstates}, "
        f"dt {fc.dt_s:g} s), lockstep in process, link {ap_link.address[0]}:{ap_link.address[1]}")

    def answer() -> None:
        """The autopilot's lockstep loop for the frame just sent (none: the frame was refused by the link)."""
        frame = ap_link.receive_frame(0.0)
        if frame is not None:
            answer_frame(vehicle, ap_link, clock, frame)

    try:
        stats = sitl_process.run(af, lockstep=True, seed=seed, scenario=scen, duration_s=duration_s,
                                 control_port=None, timeout_s=timeout_s, log_path=truth_log, link_token=token,
                                 pipe=sitl_end, answer=answer, handle_signals=False, log=lines["sitl"].append)
    finally:
        ap_link.close()
        (run_dir / "sitl.log").write_text("".join(f"{x}\n" for x in lines["sitl"]))
    ap = {"reason": "SITL stopped sending", "loop": vehicle.loop_stats.summary().as_dict(),
          "link": dict(ap_link.stats), "engaged": fc.engaged, "mode": int(vehicle.modes.mode)}
    lines["autopilot"].append(f"mba autopilot: {ap['reason']}; loops {ap['loop']['loops']}; link {ap['link']}")
    (run_dir / "autopilot.log").write_text("".join(f"{x}\n" for x in lines["autopilot"]))
    return {"sitl": stats, "sitl_exit": sitl_process.exit_status(stats), "autopilot": ap, "autopilot_exit": 0,
            "statustext": [text.encode()[:50].decode(errors="ignore") for _, text in vehicle.events],
            "wall_s": time.monotonic() - t0}

