"""Hashes of a closed-loop flight, for checking that a refactoring changed no bit of the flight code's output.

Usage: PYTHONPATH=<tree> python tools/flight_hashes.py [--airframe demo3] [--duration 90] [--save FILE.pkl]
       PYTHONPATH=<tree> python tools/flight_hashes.py --airframe demo3 --replay FILE.pkl OUT.npy

The SITL executive and the vehicle (estimator, modes, laws) in lockstep over the MAVLink sensor wire, as
tests/helpers/flight_harness.py, with ground-station requests at fixed times (altitude, heading and airspeed
changes, LOITER, a reposition, FBWA sticks, CRUISE; some refused on purpose). Prints SHA-256 of every
loop's estimate (all fields), of the actuator commands, of the events and of the final plant state. Run it
on two trees (``PYTHONPATH=/path/to/main`` and the branch) and compare. ``--save`` keeps the sensor frames
and estimates (pickle); ``--replay`` feeds those frames to a fresh estimator (open loop: no plant feedback,
so a rounding difference in the estimator does not grow through the flight), prints the hash of its
estimates and saves their Euler angles, position, velocity, wind, altitude and airspeed (rows per loop).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import pickle

import numpy as np

from autopilot.hal import decode
from autopilot.interface.airframe import load_airframe
from autopilot.interface.mavlink import dialect
from autopilot.params import ParamStore
from autopilot.vehicle import Vehicle
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator


def _requests(mm) -> dict:
    """Ground-station requests by loop number (100 Hz)."""
    return {4000: lambda: mm.change_altitude(mm.altitude_target_m + 30.0),
            4500: lambda: mm.change_heading(mm._est.heading_rad + 1.0),
            5000: lambda: mm.change_speed(mm.cruise_airspeed_m_s + 1.0),
            5500: lambda: mm.set_mode(12),
            6000: lambda: mm.change_altitude(mm.altitude_target_m - 20.0),
            6200: lambda: mm.change_heading(0.3),  # refused in LOITER
            6500: lambda: mm.reposition(mm._est.lat_rad + 2e-5, mm._est.lon_rad + 3e-5, None, 300.0),
            7500: lambda: mm.change_heading(2.0, course=True),
            8000: lambda: mm.set_mode(5),
            8200: lambda: mm.manual_input(0.1, 0.2, 0.1, 0.0),
            8500: lambda: mm.change_altitude(1000.0),  # refused in FBWA
            8800: lambda: mm.set_mode(7)}


def _digest(h, x) -> None:
    if isinstance(x, np.ndarray):
        h.update(np.ascontiguousarray(x).tobytes())
    elif isinstance(x, float):
        h.update(np.float64(x).tobytes())
    elif isinstance(x, dict):
        h.update(repr(sorted((k, repr(v)) for k, v in x.items())).encode())
    else:
        h.update(repr(x).encode())


def fly(airframe: str, duration_s: float, save=None) -> dict:
    af = load_airframe(airframe)
    sim = Simulator(af, seed=3)
    v = Vehicle(af, ParamStore())
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    h_est, h_cmd = hashlib.sha256(), hashlib.sha256()
    requests, results, events, frames, ests = _requests(v.modes), [], [], [], []
    k = 0
    while sim.t_s < duration_s - 1e-9:
        wire = b"".join(m.pack(tx) for m in sensor_messages(tx, sim, sim.sample_sensors()))
        samples = [s for m in rx.parse_buffer(wire) or [] for s in decode(m, af.n)]
        v.push(samples)
        if k in requests and v.modes._est is not None:
            results.append(requests[k]())
        c = v.loop(sim.t_s)
        est = v.modes._est
        for f in dataclasses.fields(est):
            _digest(h_est, getattr(est, f.name))
        _digest(h_cmd, np.asarray(c, float))
        events.extend(v.events)
        v.events.clear()
        if save:
            frames.append(samples)
            ests.append((est.t_s, np.array(est.euler_rad), np.array(est.position_ned_m),
                         np.array(est.velocity_ned_m_s)))
        sim.step(c)
        k += 1
    if save:
        with open(save, "wb") as fh:
            pickle.dump({"frames": frames, "ests": ests, "events": events}, fh)
    return {"loops": k, "mode": v.modes.mode_name, "results": results,
            "estimates": h_est.hexdigest(), "commands": h_cmd.hexdigest(),
            "events": hashlib.sha256(repr(events).encode()).hexdigest(),
            "final_state": hashlib.sha256(np.asarray(sim.q, float).tobytes()).hexdigest()}


def replay(airframe: str, path, out) -> str:
    from autopilot.estimation import Estimator

    af = load_airframe(airframe)
    with open(path, "rb") as fh:
        d = pickle.load(fh)
    est, h, rows = Estimator(af, ParamStore(), rate_hz=100.0), hashlib.sha256(), []
    for samples, rec in zip(d["frames"], d["ests"]):
        for s in samples:
            est.push(s)
        e = est.step(rec[0])
        for f in dataclasses.fields(e):
            _digest(h, getattr(e, f.name))
        rows.append(np.concatenate([np.ravel(e.euler_rad), e.position_ned_m, e.velocity_ned_m_s, e.wind_ned_m_s,
                                    [e.altitude_m, e.airspeed_m_s]]))
    np.save(out, np.array(rows))
    return h.hexdigest()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--airframe", default="demo3")
    p.add_argument("--duration", type=float, default=90.0, help="simulated seconds")
    p.add_argument("--save", default=None, help="pickle of the sensor frames and estimates")
    p.add_argument("--replay", nargs=2, metavar=("IN_PKL", "OUT_NPY"), help="open-loop estimator replay")
    a = p.parse_args()
    if a.replay:
        print("replayed estimates:", replay(a.airframe, *a.replay))
        return
    for key, val in fly(a.airframe, a.duration, a.save).items():
        print(f"{key}: {val}")


if __name__ == "__main__":
    main()
