"""Benchmarks (``mba bench ...``): print a table, or one JSON object with ``--json``.

Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import json
from pathlib import Path
import math
import time

import numpy as np
from numba import njit

from autopilot.interface.airframe import load_airframe, with_overrides
from sitl.models import multibody as mb
from sitl.models import vlm
from sitl.plant import Plant, PlantState


@njit(cache=True)
def _udot_loop(n, mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, F, T):
    acc = 0.0
    for _ in range(n):
        acc += mb._udot(mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols, q, u, F, T)[0]
    return acc


def formation_variant(base, n: int):
    """The airframe with n aircraft; the outer aircraft keep their dihedral (crank at the outer joints)."""
    over = {"formation.n_aircraft": n, "formation.main_aircraft": (n - 1) // 2 + 1,
            "formation.right_pitch_reference": min(n, (n - 1) // 2 + 2),
            "formation.gps_aircraft": [(n - 1) // 2 + 1]}
    if n >= 3:
        over["wing.crank_semispan_fraction"] = (n - 2) / n
    else:
        over["wing.outer_dihedral_deg"] = 0.0
    return with_overrides(base, over)


def _best_time_s(fn, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@njit(cache=True)
def _lattice_loop(n, vlm_args, v, w, wind_body, delta, rho, theta):
    acc = 0.0
    for _ in range(n):
        acc += vlm._step(*vlm_args, v, w, wind_body, delta, rho, theta)[0][0, 0]
    return acc


def _best_step_s(step, steps: int, batches: int) -> float:
    """Wall time of one call of ``step``: the best of ``batches`` batches of ``steps`` calls (the machine's
    load falls on the slower batches)."""
    best = math.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def bench_c172x(dt_s: float = 0.01, frames: int = 1000, batches: int = 5) -> dict:
    """JSBSim's c172x trimmed in level flight (3000 ft, 100 kt) at 100 Hz: the yardstick of every real-time
    factor of ``mba bench`` (a whole one-aircraft flight model with tables; measured in the same run, so
    that the ratios compare between machines). Best of ``batches`` batches of ``frames`` frames."""
    import jsbsim

    import tempfile

    jsbsim.FGJSBBase().debug_lvl = 0  # no banner on stdout (the --json output)
    with tempfile.TemporaryDirectory(prefix="mba-bench-jsbsim-") as tmp:
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        fdm.set_output_path(tmp)  # the model's output directive writes a CSV: not into the working directory
        fdm.load_model("c172x")
        fdm.disable_output()
        fdm.set_dt(dt_s)
        fdm["ic/h-sl-ft"], fdm["ic/vc-kts"] = 3000.0, 100.0
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1
        fdm["fcs/mixture-cmd-norm"] = 1.0
        fdm.run()
        fdm.do_trim(1)
        step = _best_step_s(fdm.run, frames, batches)
        del fdm
    return {"case": "JSBSim c172x (trimmed, 100 Hz)", "step_us": round(step * 1e6, 1), "rtf": round(dt_s / step, 1)}


def _fit_exponent(n, cost) -> float:
    """p of the least-squares fit cost = a N^p (log-log)."""
    return float(np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(cost, float)), 1)[0])


def bench_scaling(airframe: str = "hale10", sizes=(1, 2, 3, 5, 10, 20), steps: int = 20, rounds: int = 15) -> list[dict]:
    """The plant's cost per 100 Hz step against the number of aircraft N (airframes generated from the
    airframe's aircraft, :func:`formation_variant`): one evaluation of the generalized accelerations and one
    of the vortex lattice (each inside compiled code), and the whole step with the sensors (Simulator.step
    and sample_sensors from Python: four stages of both, the truth and the sensors). The sizes are timed in
    alternation, ``rounds`` times, best of the rounds, so that a burst of load on the machine falls on all of
    them; the last row is the exponent p of the fitted growth cost ~ N^p."""
    from sitl.executive.simulator import Simulator

    base = load_airframe(airframe)
    cases = []
    for n in sizes:
        sim = Simulator(formation_variant(base, n))
        cmd = sim.trim.controls
        for _ in range(3):
            sim.sample_sensors()
            sim.step(cmd)
        f, lat = sim.formation, sim.lattice
        F, T = sim.truth.force_body_n, sim.truth.torque_body_n_m
        v, w = mb.body_velocities(f, sim.q, sim.u)
        lattice_in = (sim._vlm_args, v, w, np.zeros((lat.n_panels, 3)), sim.actuators.positions(), 0.1, sim._theta)
        accel_in = (*f._all(), sim.q.copy(), sim.u.copy(), F, T)
        _udot_loop(1, *accel_in)
        _lattice_loop(1, *lattice_in)
        cases.append((sim, cmd, accel_in, lattice_in, max(50, 5000 // lat.n_panels)))
    best = {n: [math.inf] * 3 for n in sizes}
    for _ in range(rounds):
        for n, (sim, cmd, accel_in, lattice_in, calls) in zip(sizes, cases):
            t0 = time.perf_counter()
            _udot_loop(calls, *accel_in)
            t1 = time.perf_counter()
            _lattice_loop(calls, *lattice_in)
            t2 = time.perf_counter()
            for _ in range(steps):
                sim.sample_sensors()
                sim.step(cmd)
            t3 = time.perf_counter()
            b = best[n]
            best[n] = [min(b[0], (t1 - t0) / calls), min(b[1], (t2 - t1) / calls), min(b[2], (t3 - t2) / steps)]
    rows = []
    for n, (sim, *_) in zip(sizes, cases):
        accel, lattice, whole = best[n]
        rows.append({"N": n, "panels": sim.lattice.n_panels, "accel_us": round(accel * 1e6, 2),
                     "lattice_us": round(lattice * 1e6, 2), "step_us": round(whole * 1e6, 1),
                     "rtf": round(sim.dt_s / whole, 1)})
    fit = {k: round(_fit_exponent([r["N"] for r in rows], [r[k] for r in rows]), 2)
           for k in ("panels", "accel_us", "lattice_us", "step_us")}
    rows.append({"N": "fit N^p", **fit, "rtf": "-"})
    return rows


def bench_startup(airframe: str = "hale10") -> list[dict]:
    """Start-up of a plant (import, Simulator construction with its trim, one step with the sensors) in a
    fresh interpreter: with an empty numba cache (every kernel compiled: a first run) and again with the
    cache that run left (``cache=True``: what every later run, test and process pays)."""
    import os
    import subprocess
    import sys
    import tempfile

    code = ("import time; t0 = time.perf_counter()\n"
            "from autopilot.interface.airframe import load_airframe\n"
            "from sitl.executive.simulator import Simulator\n"
            f"s = Simulator(load_airframe({airframe!r})); s.sample_sensors(); s.step(s.trim.controls)\n"
            "print(time.perf_counter() - t0)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="mba-bench-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for case in ("first run (empty numba cache)", "cached (numba cache=True)"):
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            rows.append({"case": case, "in_process_s": round(float(out.stdout.split()[-1]), 2),
                         "with_interpreter_s": round(time.perf_counter() - t0, 2)})
        # each process's command line to its parsed arguments: the imports every test flight pays twice
        for command in ("sitl", "autopilot"):
            best = math.inf
            for _ in range(3):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "sitl", command, "--help"], env=env, capture_output=True,
                               check=True)
                best = min(best, time.perf_counter() - t0)
            rows.append({"case": f"mba {command} --help (its imports; best of 3)", "in_process_s": "-",
                         "with_interpreter_s": round(best, 2)})
    return rows


def bench_plant(airframe: str = "hale10", sizes=(1, 3, 10), sim_s: float = 20.0) -> list[dict]:
    """Generalized-acceleration evaluation time and RK4 real-time factor at 100 Hz for each N."""
    rows = []
    rng = np.random.default_rng(0)
    base = load_airframe(airframe)
    for n in sizes:
        af = formation_variant(base, n)
        plant = Plant.from_airframe(af)
        f = plant.formation
        q, u = f.reference_state(velocity_body_m_s=(base.design_point.airspeed_m_s, 0.0, 0.0))
        q[7:] = rng.normal(0.0, 0.05, f.n_q - 7)
        u[3:] = rng.normal(0.0, 0.05, f.n_u - 3)
        F = mb.gravity_loads(f, q)
        T = np.zeros((n, 3))
        mb.generalized_accelerations(f, q, u, F, T)
        calls = 20000
        _udot_loop(1, *f._all(), q, u, F, T)
        kernel_us = _best_time_s(lambda: _udot_loop(calls, *f._all(), q, u, F, T)) / calls * 1e6
        py_us = _best_time_s(lambda: [mb.generalized_accelerations(f, q, u, F, T) for _ in range(2000)]) / 2000 * 1e6
        # the engines carry the weight's longitudinal share: a representative, non-trivial step
        state = PlantState(0.0, q.copy(), u.copy(), np.full(n, 50.0))
        dt = 0.01
        steps = int(sim_s / dt)
        plant.step(state, dt, 50.0)
        t0 = time.perf_counter()
        for _ in range(steps):
            state = plant.step(state, dt, 50.0)
        wall = time.perf_counter() - t0
        rows.append({"N": n, "eval_us": round(py_us, 2), "eval_kernel_us": round(kernel_us, 2),
                     "rk4_step_us": round(wall / steps * 1e6, 1), "rtf": round(sim_s / wall, 1)})
    return rows


def bench_aero(airframe: str = "hale10") -> list[dict]:
    """One evaluation of all formation forces (vortex lattice, frozen geometry) and one SITL step, for
    each aerodynamic model of the airframe. The models are timed in alternation, best of many short
    batches, so that load on the machine does not fall on one of them: the section-polar correction's
    cost is the difference (``vs_linear``: step time relative to the linear model's)."""
    from sitl.models.aerodynamics import FormationAero
    from autopilot.interface.airframe import AERO_MODELS, with_aero
    from autopilot.interface.atmosphere import density_kg_m3
    from sitl.plant import formation_from_airframe
    from sitl.executive.simulator import Simulator

    base = load_airframe(airframe)
    models = AERO_MODELS if base.airfoil is not None else ("linear",)
    setups = {}
    for m in models:
        af = with_aero(base, m)
        f = formation_from_airframe(af)
        aero = FormationAero(af, f)
        V = af.design_point.airspeed_m_s
        q, u = f.reference_state(euler_rad=(0.0, 0.05, 0.0), velocity_body_m_s=(V, 0.0, 0.05 * V))
        rho = density_kg_m3(af.design_point.altitude_m)
        c = np.zeros(5 * af.n)
        v, w = mb.body_velocities(f, q, u)
        aero.evaluate_body(v, w, c, rho)
        sim = Simulator(af)
        cmd = sim.trim.controls
        for _ in range(20):
            sim.step(cmd)
        setups[m] = (af, aero, (v, w, c, rho), sim, cmd)
    best_eval = {m: math.inf for m in models}
    best_step = {m: math.inf for m in models}
    for _ in range(40):
        for m, (af, aero, (v, w, c, rho), sim, cmd) in setups.items():
            t0 = time.perf_counter()
            for _ in range(100):
                aero.evaluate_body(v, w, c, rho)
            best_eval[m] = min(best_eval[m], (time.perf_counter() - t0) / 100)
            t0 = time.perf_counter()
            for _ in range(20):
                sim.step(cmd)
            best_step[m] = min(best_step[m], (time.perf_counter() - t0) / 20)
    rows = []
    for m, (af, aero, _, sim, _) in setups.items():
        rows.append({"aero": m, "N": af.n, "panels": aero.n_panels, "aero_eval_us": round(best_eval[m] * 1e6, 2),
                     "sim_step_us": round(best_step[m] * 1e6, 1), "sim_rtf": round(sim.dt_s / best_step[m], 1),
                     "vs_linear": round(best_step[m] / best_step[models[0]], 3)})
    return rows


def bench_sitl(airframe: str = "hale10", sim_s: float = 5.0) -> list[dict]:
    """Real-time factor of the full plant at 100 Hz (dynamics, aerodynamics, actuators, wind, sensors),
    without the link, and with the MAVLink link to a stand-in autopilot thread answering every frame."""
    import threading

    from autopilot.interface.link import AutopilotLink, SitlLink
    from sitl.executive.process import sensor_messages, truth_messages
    from sitl.executive.simulator import Simulator

    af = load_airframe(airframe)
    rows = []
    sim = Simulator(af)
    cmd = sim.trim.controls
    steps = int(sim_s / sim.dt_s)
    sim.sample_sensors()
    sim.step(cmd)

    def step():
        sim.sample_sensors()
        sim.step(cmd)
    best = _best_step_s(step, steps // 5, 5)
    rows.append({"case": "plant+sensors", "step_us": round(best * 1e6, 1),
                 "rtf": round(sim.dt_s / best, 1)})
    rows.append(_bench_truth_log(sim, cmd, steps))
    sim = Simulator(af)
    with SitlLink(("127.0.0.1", 0), None, lockstep=True, timeout_s=2.0) as sl, \
            AutopilotLink(("127.0.0.1", 0), sl.address) as ap:
        sl.peer = ap.address
        done = threading.Event()

        def autopilot():
            while not done.is_set():
                fr = ap.receive_frame(0.5)
                if fr is not None:
                    ap.send_commands(fr.frame_no, fr.t_us, cmd)

        th = threading.Thread(target=autopilot, daemon=True)
        th.start()
        t0 = time.perf_counter()
        for frame in range(steps):
            samples = sim.sample_sensors()
            sl.send_frame(frame, int(round(sim.t_s * 1e6)), sensor_messages(sl.mav, sim, samples)
                          + truth_messages(sl.mav, sim))
            sl.wait_commands(frame)
            sim.step(cmd)
        wall = time.perf_counter() - t0
        done.set()
        th.join(timeout=5.0)
    rows.append({"case": "with MAVLink link", "step_us": round(wall / steps * 1e6, 1), "rtf": round(sim_s / wall, 1)})
    return rows


def _bench_truth_log(sim, cmd, steps: int) -> dict:
    """Cost per step of the streamed truth log (sitl.executive.truthlog: a row into the chunk buffer, a
    chunk written and flushed every CHUNK_ROWS steps), the same truth recorded ``steps`` times."""
    import tempfile
    from pathlib import Path

    from sitl.executive.truthlog import TruthLog

    with tempfile.TemporaryDirectory() as tmp:
        log = TruthLog(sim, Path(tmp) / "bench.h5")
        t0 = time.perf_counter()
        for _ in range(steps):
            log.record(sim.truth, cmd)
        wall = time.perf_counter() - t0
        log.close()
    return {"case": f"truth log (HDF5, {log.buffered_bytes / 1e6:.2f} MB buffer)",
            "step_us": round(wall / steps * 1e6, 1), "rtf": round(sim.dt_s * steps / wall, 1)}


def bench_autopilot(airframe: str = "hale10", compute_s: float = 20.0, jitter_s: float = 60.0) -> list[dict]:
    """Flight-code compute time per loop (estimation + laws + mixing, hale10 in-process flight) and the
    real-time loop's period jitter at 100 Hz (absolute deadlines on the monotonic clock)."""
    from autopilot.executive import RealTimeScheduler
    from autopilot.flight import FlightCode
    from autopilot.hal import decode

    from autopilot.interface.mavlink import dialect
    from sitl.executive.process import sensor_messages
    from sitl.executive.simulator import Simulator

    af = load_airframe(airframe)
    sim = Simulator(af, seed=2)
    fc = FlightCode(af)
    tx, rx = dialect.MAVLink(None, srcSystem=1, srcComponent=158), dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    times, frames = [], []
    for _ in range(int(compute_s / sim.dt_s)):
        wire = b"".join(m.pack(tx) for m in sensor_messages(tx, sim, sim.sample_sensors()))
        samples = [x for m in rx.parse_buffer(wire) or [] for x in decode(m, af.n)]
        frames.append(samples)
        t0 = time.perf_counter()
        fc.push(samples)
        c = fc.step(sim.t_s)
        times.append(time.perf_counter() - t0)
        sim.step(c)
    t = np.asarray(times[len(times) // 2:]) * 1e3  # engaged half
    rows = [{"case": "compute per loop (ms)", "mean": round(float(t.mean()), 3), "p99": round(float(np.percentile(t, 99)), 3),
             "max": round(float(t.max()), 3), "overruns": "-"}]
    sch = RealTimeScheduler(100.0)
    k = {"i": 0}

    def step():  # replay the recorded frames through a fresh flight code: realistic work per loop
        fc.push(frames[k["i"] % len(frames)])
        fc.step(sim.t_s + k["i"] * 0.01)
        k["i"] += 1
    for _ in range(int(jitter_s * 100)):
        sch.run_once(step)
    sm = sch.stats.summary()
    err = lambda x: round((x - 0.01) * 1e3, 3)  # noqa: E731
    rows.append({"case": f"period error at 100 Hz over {jitter_s:g} s (ms)", "mean": err(sm.period_mean_s),
                 "p99": err(sm.period_p99_s), "max": err(sm.period_max_s), "overruns": sm.overruns})
    return rows


def bench_closed_loop(airframe: str = "hale10", sim_s: float = 60.0, commands: int = 200) -> list[dict]:
    """Both processes in lockstep with MAVLink and a ground station (``mba fly``'s set-up): simulated
    seconds per wall second once the laws are engaged, and the ground-station command latency
    (COMMAND_LONG GET_MESSAGE_INTERVAL to its COMMAND_ACK, wall time); then the same window in the
    pipelined lockstep (``mba sitl --pipelined``: the plant steps while the autopilot computes)."""
    rows = _closed_loop(airframe, sim_s, commands, pipelined=False)
    piped = _closed_loop(airframe, sim_s, 0, pipelined=True)
    return rows[:1] + [dict(piped[0], case=piped[0]["case"].replace("lockstep", "pipelined lockstep"))] + rows[1:]


def _closed_loop(airframe: str, sim_s: float, commands: int, pipelined: bool) -> list[dict]:
    import tempfile

    from sitl.jobs.fly import FlightProcesses
    from autopilot.interface.mavlink import dialect as d

    with tempfile.TemporaryDirectory(prefix="mba-bench-") as tmp:
        with FlightProcesses(airframe, Path(tmp), duration_s=sim_s + 60.0, truth_log=False, wait=False,
                             pipelined=pipelined) as fp:
            g = fp.gcs
            g.wait_heartbeat(120.0)
            g.wait_ready(120.0)
            t_sim0, t_wall0 = g.sim_time_s, time.monotonic()
            g.wait("bench window", lambda x: x.sim_time_s >= t_sim0 + sim_s, sim_s + 30.0)
            speed = (g.sim_time_s - t_sim0) / (time.monotonic() - t_wall0)
            lat = []
            for _ in range(commands):
                t0 = time.perf_counter()
                g.run_cmd(d.MAV_CMD_GET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE)
                lat.append(time.perf_counter() - t0)
        rss = {"autopilot": fp.autopilot_stats.get("peak_rss_mib", float("nan")),
               "SITL": _logged_peak_rss_mib(Path(tmp) / "sitl.log")}
    lat_ms = np.asarray(lat if lat else [math.nan]) * 1e3
    return [{"case": f"closed loop, lockstep, 2 processes + GCS, {sim_s:g} s simulated", "value": round(speed, 2),
             "unit": "x real time", "target": {"hale10": ">= 50", "demo3": ">= 100"}.get(airframe, "-")},
            {"case": f"GCS command latency p50 ({commands} COMMAND_LONG)", "value": round(float(np.median(lat_ms)), 2),
             "unit": "ms", "target": "-"},
            {"case": "GCS command latency p99", "value": round(float(np.percentile(lat_ms, 99)), 2), "unit": "ms",
             "target": "-"}] + [
            {"case": f"peak memory of the {who} process (RSS)", "value": mib, "unit": "MiB", "target": "-"}
            for who, mib in rss.items()]


def _logged_peak_rss_mib(path: Path) -> float:
    """The peak RSS (MiB) that ``mba sitl``'s last line in ``path`` reports (NaN if none)."""
    import re

    found = re.findall(r"peak RSS ([0-9.]+) MiB", path.read_text(errors="replace")) if path.is_file() else []
    return float(found[-1]) if found else float("nan")


def bench_design(airframe: str = "hale10") -> list[dict]:
    """``mba design`` from an empty cache (nothing exported): the wall time of every stage, and of the
    H-infinity synthesis calls alone (sb10ad for gamma_opt, then sb10fd at 1.2 gamma_opt)."""
    import tempfile

    from sitl.design.pipeline import run_design

    with tempfile.TemporaryDirectory(prefix="mba-bench-design-") as tmp:
        s = run_design(load_airframe(airframe), Path(tmp), progress=False, export=False, log=lambda _: None)
    rows = [{"case": f"stage {k}" if k != "total" else "whole pipeline", "value": v, "unit": "s",
             "target": "<= 300" if k == "total" else "-"} for k, v in s["stage_times_s"].items()]
    rows.append({"case": "synthesis calls alone (sb10ad + sb10fd)", "value": s["synthesis_call_s"], "unit": "s",
                 "target": "-"})
    return rows


def _against_c172x(results: dict, c172x_rtf: float) -> None:
    """Add vs_c172x (real-time factor / JSBSim c172x's, measured in the same run) next to every speed: the
    rtf (or sim_rtf) of a row, or its value when its unit is 'x real time'; '-' on the other rows of a table
    that has speeds."""
    def speed(r):
        if r.get("unit") == "x real time":
            return r["value"]
        return next((r[k] for k in ("rtf", "sim_rtf") if k in r), None)

    for name, rows in results.items():
        if name == "c172x" or not any(isinstance(speed(r), (int, float)) for r in rows):
            continue
        for r in rows:
            v = speed(r)
            r["vs_c172x"] = round(v / c172x_rtf, 3) if isinstance(v, (int, float)) else "-"


def print_table(title: str, rows: list[dict]) -> None:
    keys = list(rows[0])
    widths = [max(len(k), *(len(str(r[k])) for r in rows)) for k in keys]
    print(title)
    print("  ".join(k.rjust(w) for k, w in zip(keys, widths)))
    for r in rows:
        print("  ".join(str(r[k]).rjust(w) for k, w in zip(keys, widths)))


def run(what: str, as_json: bool, airframe: str = "hale10") -> int:
    """Entry point of ``mba bench``."""
    results = {}
    if what in ("plant", "sitl", "scaling", "closedloop", "all"):  # the speeds, and their yardstick
        results["c172x"] = [bench_c172x()]
    if what in ("plant", "all"):
        results["plant"] = bench_plant(airframe)
        results["aero"] = bench_aero(airframe)
    if what in ("sitl", "all"):
        results["sitl"] = bench_sitl(airframe)
    if what in ("scaling", "all"):
        results["scaling"] = bench_scaling(airframe)
    if what in ("startup", "all"):
        results["startup"] = bench_startup(airframe)
    if what in ("autopilot", "all"):
        results["autopilot"] = bench_autopilot(airframe)
    if what in ("closedloop", "all"):
        results["closedloop"] = bench_closed_loop(airframe)
    if what in ("design", "all"):
        results["design"] = bench_design(airframe)
    if what in ("robustness", "all"):
        from sitl.jobs.robustness import bench_robustness

        results["robustness"] = bench_robustness()
    if what in ("flood", "all"):
        from sitl.jobs.flood import bench_flood

        results["flood"] = bench_flood(airframe)
    if "c172x" in results:
        _against_c172x(results, results["c172x"][0]["rtf"])
    if as_json:
        print(json.dumps({"rows": results["plant"], "aero": results["aero"], "c172x": results["c172x"]}
                         if what == "plant" else results))
    else:
        titles = {"plant": "multibody (eval_us = one generalized-acceleration evaluation from Python, "
                           "eval_kernel_us = inside compiled code; rtf = simulated / wall time of 100 Hz RK4 "
                           "with gravity and engines)",
                  "aero": "aerodynamics and full plant (aero_eval_us = all formation forces, frozen lattice; "
                          "sim_step_us / sim_rtf = one 100 Hz SITL physics step: actuators, wind, RK4 with "
                          "the lattice at every stage, truth)",
                  "design": "the design pipeline from an empty cache (mba design, nothing exported)",
                  "robustness": "a lockstep demo3 flight (30 s simulated) while 1,000,000 forged, replayed and "
                                "garbage datagrams hit its four ports, against the same flight undisturbed",
                  "flood": "the autopilot's 100 Hz real-time loop (vehicle + ground-station service within 20 % of "
                           "the period) while one peer floods its ground-station port and a ground station sends "
                           "heartbeats and a command every second (err = period - 10 ms)",
                  "closedloop": "SITL and autopilot processes in lockstep over MAVLink with a ground station",
                  "autopilot": "the flight code (compute per 100 Hz loop; period error of the real-time loop)",
                  "c172x": "the yardstick, measured in this run: JSBSim's c172x (vs_c172x in the other tables = "
                           "their real-time factor / this one)",
                  "scaling": "the plant against N (airframes from hale10's aircraft): accel_us = one evaluation of "
                             "the generalized accelerations, lattice_us = one of the vortex lattice (both inside "
                             "compiled code), step_us = the whole 100 Hz step with sensors; best of batches",
                  "startup": "a fresh interpreter to the first step of the plant (import, Simulator with its trim, "
                             "one step), with an empty numba cache and then with that cache; and each process's "
                             "command line to its parsed arguments",
                  "sitl": "the SITL at 100 Hz (step_us per physics step, plant+sensors: best of 5 batches; rtf = simulated / "
                          "wall time); the "
                          "link case includes the MAVLink frames to a stand-in autopilot thread in this process"}
        for name, rows in results.items():
            where = "" if name == "c172x" else f", airframe {'demo3' if name == 'robustness' else airframe}"
            print_table(f"mba bench {name}{where}: {titles[name]}", rows)
    return 0
