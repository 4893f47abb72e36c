"""``mba bench flood``: the autopilot's 100 Hz real-time loop while one peer floods its ground-station
port and another ground station keeps flying it.

The loop is the autopilot's: recorded sensor frames of the airframe replayed into a :class:`Vehicle`
(estimation, modes, laws), then :meth:`GroundStationServer.service` within its budget (20 % of the
period), on :class:`RealTimeScheduler` deadlines. Two other processes (so that neither takes the
autopilot's interpreter lock):

- the *flooder*: from one address, ``rate`` datagrams/s (bursts every millisecond) of a mix of valid
  packets the services handle (PARAM_REQUEST_READ of no parameter, COMMAND_LONG of no command), valid
  packets they do not (ATTITUDE), non-GCS heartbeats and garbage;
- the *ground station*: HEARTBEAT (MAV_TYPE_GCS, system 255) every second, and a COMMAND_LONG
  (REQUEST_MESSAGE of AUTOPILOT_VERSION) every second, each waited for its COMMAND_ACK for 1 s.

Printed per case: loop rate, period error (mean, p99, max: the actual period minus 10 ms), overruns,
the 99th percentile of the time the vehicle (estimation, modes, laws) and the ground-station service
took per loop (ms), the ground station's heartbeats sent, its largest heartbeat gap seen by the vehicle
(s, against FS_GCS_TIMEOUT) and its own largest gap between sends (s: 1 s unless the machine starves it),
commands answered, and whether the GCS failsafe fired.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
import time

import numpy as np

HOST = "127.0.0.1"
GCS_SYSID = 255
FLOOD_SYSID = 250


def _flooder(port: int, rate: float, duration_s: float, conn) -> None:
    """Send ``rate`` datagrams/s to 127.0.0.1:``port`` for ``duration_s``; report the count sent."""
    from autopilot.interface.mavlink import dialect as d

    mav = d.MAVLink(None, srcSystem=FLOOD_SYSID, srcComponent=190)
    mix = [d.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1).pack(mav),
           d.MAVLink_command_long_message(1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
           d.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav),
           d.MAVLink_heartbeat_message(d.MAV_TYPE_GENERIC, d.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(mav),
           b"\xfd\x09\x00\x00\x00" + os.urandom(40)]
    per_ms = max(1, int(round(rate / 1000.0)))
    sent = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((HOST, 0))
        t0 = time.monotonic()
        tick = t0
        while tick - t0 < duration_s:
            for i in range(per_ms):
                try:
                    s.sendto(mix[(sent + i) % len(mix)], (HOST, port))
                except OSError:
                    pass
            sent += per_ms
            tick += 0.001
            lag = tick - time.monotonic()
            if lag > 0:
                time.sleep(lag)
        conn.send({"sent": sent, "wall_s": time.monotonic() - t0})


def _ground_station(port: int, duration_s: float, conn) -> None:
    """Heartbeats and one command per second to 127.0.0.1:``port``; report what was answered."""
    from autopilot.interface.mavlink import dialect as d

    mav = d.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=190)
    rx = d.MAVLink(None)
    rx.robust_parsing = True
    hb = d.MAVLink_heartbeat_message(d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0, d.MAV_STATE_ACTIVE, 3)
    out = {"heartbeats": 0, "commands": 0, "answered": 0, "latency_max_s": 0.0, "hb_send_gap_max_s": 0.0}
    last_hb = None
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((HOST, 0))
        s.settimeout(0.05)
        s.sendto(hb.pack(mav), (HOST, port))
        conn.send("up")
        conn.recv()  # the vehicle heard us: go
        t0 = time.monotonic()
        next_hb = t0
        while time.monotonic() - t0 < duration_s:
            now = time.monotonic()
            if now >= next_hb:
                s.sendto(hb.pack(mav), (HOST, port))
                out["heartbeats"] += 1
                if last_hb is not None:  # this process's own lateness (a starved sender, not the vehicle)
                    out["hb_send_gap_max_s"] = max(out["hb_send_gap_max_s"], now - last_hb)
                last_hb = now
                next_hb += 1.0
                cmd = d.MAVLink_command_long_message(1, 1, d.MAV_CMD_REQUEST_MESSAGE, 0,
                                                     d.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
                s.sendto(cmd.pack(mav), (HOST, port))
                out["commands"] += 1
                t_cmd, acked = time.monotonic(), False
                while not acked and time.monotonic() - t_cmd < 1.0:
                    try:
                        data = s.recv(65535)
                    except (socket.timeout, OSError):
                        continue
                    for m in rx.parse_buffer(data) or []:
                        if m.get_type() == "COMMAND_ACK" and m.command == d.MAV_CMD_REQUEST_MESSAGE:
                            acked = True
                if acked:
                    out["answered"] += 1
                    out["latency_max_s"] = max(out["latency_max_s"], time.monotonic() - t_cmd)
            try:
                s.recv(65535)  # telemetry: drained
            except (socket.timeout, OSError):
                pass
    conn.send(out)


def _frames(af, seconds: float) -> list:
    """Sensor samples of ``seconds`` of trimmed flight, frame by frame (from the plant, over the wire)."""
    from autopilot.hal import decode
    from autopilot.interface.mavlink import dialect
    from sitl.executive.process import sensor_messages
    from sitl.executive.simulator import Simulator

    sim = Simulator(af, seed=2)
    tx, rx = dialect.MAVLink(None, srcSystem=1, srcComponent=158), dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for _ in range(int(round(seconds / sim.dt_s))):
        wire = b"".join(m.pack(tx) for m in sensor_messages(tx, sim, sim.sample_sensors()))
        frames.append([x for m in rx.parse_buffer(wire) or [] for x in decode(m, af.n)])
        sim.step(sim.trim.controls)
    return frames


def flood_case(af, frames, rate: float, duration_s: float) -> dict:
    """One case: the loop for ``duration_s`` under a flood of ``rate`` datagrams/s (0: none)."""
    from autopilot.executive import RealTimeScheduler
    from autopilot.gcs.server import BUDGET_FRACTION, GroundStationServer
    from autopilot.params import ParamStore
    from autopilot.vehicle import Vehicle

    vehicle = Vehicle(af, ParamStore())
    server = GroundStationServer(vehicle, ["udpin:127.0.0.1:0"])
    port = server.links.address(0)[1]
    ctx = mp.get_context("spawn")
    gcs_here, gcs_there = ctx.Pipe()
    fl_here, fl_there = ctx.Pipe()
    gcs = ctx.Process(target=_ground_station, args=(port, duration_s, gcs_there), daemon=True)
    flooder = ctx.Process(target=_flooder, args=(port, rate, duration_s, fl_there), daemon=True) if rate else None
    sched = RealTimeScheduler(100.0)
    budget = BUDGET_FRACTION / 100.0
    k = {"i": 0}
    t0 = time.monotonic()
    gap = {"go": 0.0, "max": 0.0}
    spent = {"vehicle": [], "gcs": []}

    def loop():
        t = time.monotonic() - t0
        c0 = time.perf_counter()
        vehicle.push(frames[k["i"] % len(frames)])
        vehicle.loop(t)
        c1 = time.perf_counter()
        server.service(t, budget)
        spent["vehicle"].append(c1 - c0)
        spent["gcs"].append(time.perf_counter() - c1)
        k["i"] += 1
        hb = server.links.last_gcs_heartbeat_s.get(GCS_SYSID)
        if hb is not None:  # the gap since the last heartbeat, or since "go" (the station waited for it)
            gap["max"] = max(gap["max"], t - max(hb, gap["go"]))

    try:
        gcs.start()
        if not gcs_here.poll(60.0):
            raise RuntimeError("the ground-station process did not start")
        gcs_here.recv()
        deadline = time.monotonic() + 10.0
        while (GCS_SYSID not in server.links.last_gcs_heartbeat_s or k["i"] < 300) and time.monotonic() < deadline:
            sched.run_once(loop)  # and warm up: the first loops compile
        if flooder is not None:
            flooder.start()
            time.sleep(0.5)  # the flooder's interpreter starting (no synchronisation needed: a benchmark)
        sched = RealTimeScheduler(100.0)
        spent = {"vehicle": [], "gcs": []}
        gap["max"], gap["go"] = 0.0, time.monotonic() - t0
        gcs_here.send("go")
        t_start = time.monotonic()
        while time.monotonic() - t_start < duration_s:
            sched.run_once(loop)
        g = gcs_here.recv() if gcs_here.poll(10.0) else {}
        f = fl_here.recv() if flooder is not None and fl_here.poll(10.0) else {"sent": 0, "wall_s": duration_s}
    finally:
        for p in (gcs, flooder):
            if p is not None and p.pid is not None:  # started
                p.join(5.0)
                if p.is_alive():
                    p.terminate()
                    p.join(5.0)
        server.close()
    sm = sched.stats.summary()
    st = server.links.stats[0]
    timeout = vehicle.params["FS_GCS_TIMEOUT"]
    return {"case": f"flood {rate:,.0f}/s" if rate else "no flood",
            "offered_per_s": round(f["sent"] / max(f["wall_s"], 1e-9)),
            "loops": sm.loops, "rate_hz": round(sm.loops / max(sm.loops * sm.period_mean_s, 1e-9), 2),
            "err_mean_ms": round((sm.period_mean_s - 0.01) * 1e3, 3),
            "err_p99_ms": round((sm.period_p99_s - 0.01) * 1e3, 3),
            "err_max_ms": round((sm.period_max_s - 0.01) * 1e3, 3), "overruns": sm.overruns,
            "vehicle_ms_p99": round(float(np.percentile(spent["vehicle"], 99)) * 1e3, 2),
            "gcs_ms_p99": round(float(np.percentile(spent["gcs"], 99)) * 1e3, 2),
            "gcs_ms_max": round(max(spent["gcs"]) * 1e3, 2),
            "hb_sent": g.get("heartbeats", 0), "hb_gap_max_s": round(gap["max"], 2),
            "hb_send_gap_max_s": round(g.get("hb_send_gap_max_s", 0.0), 2),
            "cmds_answered": f"{g.get('answered', 0)}/{g.get('commands', 0)}",
            "datagrams_read": st["datagrams_in"], "budget_stops": st["budget_stops"], "capped": st["capped"],
            "gcs_failsafe": bool(vehicle.modes.gcs_failsafe or gap["max"] > timeout)}


def bench_flood(airframe: str = "hale10", rate: float = 100_000.0, duration_s: float = 10.0) -> list[dict]:
    """The loop without a flood, then under ``rate`` datagrams/s from one peer."""
    from autopilot.interface.airframe import load_airframe

    af = load_airframe(airframe)
    frames = _frames(af, 2.0)
    return [flood_case(af, frames, 0.0, min(5.0, duration_s)), flood_case(af, frames, rate, duration_s)]
