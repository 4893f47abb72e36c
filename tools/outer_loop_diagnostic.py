"""Diagnostic: the flight code's outer loops on the nonlinear plant, logged signal by signal.

    python tools/outer_loop_diagnostic.py [--airframe hale10] [--aero polar|linear] [--controller FILE]
        [--truth-feedback] [--heading-step DEG] [--turbulence RMS] [--seed N] [--duration S] [--every S]
        [--from S] [--set PARAM=VALUE ...] [--yaw-kp K] [--yaw-ki K] [--yaw-ff K]
        [--freeze-rudder] [--differential-thrust N_PER_DEG_S]

The whole flight code (estimator, outer loops, inner loop, mixer) flies the SITL's plant in lockstep in
one process over the SITL's sensor wire format, as ``tools/inner_loop_truth_flight.py --flight-code``
does, with a guidance demand whose heading is slewed by the flight modes' own trapezoid
(``autopilot.navigation.slew_heading``, ``turn_rate_max``) towards ``--heading-step`` degrees, 5 s after
engagement, and Dryden turbulence of ``--turbulence`` m/s rms from 12 s. Every ``--every`` seconds it
prints (deg, deg/s, m, N; t from engagement): heading change and its reference, the yaw rate (truth and
estimate) and the coordinated-turn rate command r_cmd = g tan(Phi_cmd)/V, the bank command and bank,
xi_bank and its integrator, airspeed, the largest bank difference, altitude change, rudder and thrust
commands, pitch, and the number of law inputs at their limits.

Experiments (not flight code): ``--yaw-kp/--yaw-ki/--yaw-ff`` replace the turn loop's gains, ``--set``
any parameter; ``--freeze-rudder`` holds every rudder at trim whatever the law commands;
``--differential-thrust K`` adds an outer yaw damper by thrust, Delta T_k = -K e_r y_k / y_tip (N per deg/s
of yaw-rate error, linear over the span, within the engine limits).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from inner_loop_truth_flight import feed_truth, turbulence_scenario  # noqa: E402

from autopilot import navigation as nav  # noqa: E402
from autopilot.guidance import wrap_pi  # noqa: E402
from autopilot.flight import FlightCode  # noqa: E402
from autopilot.hal import decode  # noqa: E402
from autopilot.interface import frames as fr  # noqa: E402
from autopilot.interface.airframe import load_airframe, with_aero  # noqa: E402
from autopilot.interface.channels import CHANNELS_PER_AIRCRAFT, RUDDER, THRUST  # noqa: E402
from autopilot.interface.frames import G0_M_S2  # noqa: E402
from autopilot.interface.mavlink import dialect  # noqa: E402
from autopilot.messages import Demand  # noqa: E402
from autopilot.params import ParamStore  # noqa: E402
from sitl.executive.process import sensor_messages  # noqa: E402
from sitl.executive.simulator import Simulator  # noqa: E402
from sitl.models import multibody as mb  # noqa: E402
from sitl.models import stall as stall_model  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="hale10")
    ap.add_argument("--aero", choices=["linear", "polar"])
    ap.add_argument("--controller")
    ap.add_argument("--truth-feedback", action="store_true", help="the truth instead of the estimate")
    ap.add_argument("--heading-step", type=float, default=0.0, help="heading change (deg), 5 s after engagement")
    ap.add_argument("--turbulence", type=float, default=0.0, help="Dryden rms (m/s) from 12 s")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--every", type=float, default=5.0)
    ap.add_argument("--from", dest="t_from", type=float, default=0.0, help="print from this simulated time (s)")
    ap.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE")
    ap.add_argument("--yaw-kp", type=float)
    ap.add_argument("--yaw-ki", type=float)
    ap.add_argument("--yaw-ff", type=float)
    ap.add_argument("--freeze-rudder", action="store_true")
    ap.add_argument("--differential-thrust", type=float, default=0.0, metavar="N_PER_DEG_S")
    ap.add_argument("--estimate-errors", action="store_true",
                    help="also print each aircraft's roll, pitch and yaw-rate estimate minus the truth (deg, deg/s)")
    a = ap.parse_args(argv)

    af = with_aero(load_airframe(a.airframe), a.aero) if a.aero else load_airframe(a.airframe)
    m = af.root_index
    sim = Simulator(af, seed=a.seed, scenario=turbulence_scenario(a.turbulence, 12.0) if a.turbulence else None)
    p = ParamStore.for_airframe(af.name)
    for kv in a.set:
        k, v = kv.split("=")
        p.set(k, float(v))
    fc = FlightCode(af, p, controller_path=a.controller)
    for name, value in (("yaw_kp", a.yaw_kp), ("yaw_ki", a.yaw_ki), ("yaw_ff", a.yaw_ff)):
        if value is not None:
            setattr(fc.outer, name, value)
    print(f"turn loop: yaw_ff {fc.outer.yaw_ff:.3g}, yaw_kp {fc.outer.yaw_kp:.3g}, yaw_ki {fc.outer.yaw_ki:.3g}, "
          f"heading_k {fc.outer.heading_k}, bank held {fc.outer.bank_held}")
    if a.truth_feedback:
        feed_truth(fc, sim)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    half_span = af.n * af.wing.span_m / 2.0
    y_rel = (np.arange(af.n) - (af.n - 1) / 2.0) / ((af.n - 1) / 2.0)  # -1 left tip .. +1 right tip
    rud, thr = slice(RUDDER, None, CHANNELS_PER_AIRCRAFT), slice(THRUST, None, CHANNELS_PER_AIRCRAFT)
    stall = stall_model.for_simulator(sim)
    t_eng = psi_ref = psi0 = h0 = None
    track = []  # (t from engagement s, heading change deg, r deg/s, Phi_main deg) of the main aircraft (truth)
    rate = 0.0
    every = max(1, int(round(a.every / sim.dt_s)))
    for i in range(int(round(a.duration / sim.dt_s))):
        wire = b"".join(msg.pack(tx) for msg in sensor_messages(tx, sim, sim.sample_sensors()))
        fc.push([s for msg in rx.parse_buffer(wire) or [] for s in decode(msg, af.n)])
        demand = None
        if fc.targets is not None and t_eng is not None:
            tg = fc.targets
            if psi_ref is None:
                psi_ref = psi0 = tg.heading_rad
            if sim.t_s >= t_eng + 5.0:
                goal = tg.heading_rad + math.radians(a.heading_step)
                psi_ref, rate = nav.slew_heading(psi_ref, rate, goal,
                                                 nav.turn_rate_max(p, fc.last_estimate.airspeed_m_s, half_span),
                                                 p.si("TURN_ACC"), fc.dt_s)
            demand = Demand("guidance", tg.altitude_m, psi_ref, tg.airspeed_m_s)
        cmd = fc.step(sim.t_s, demand)
        lo, est = fc.last_outer, fc.last_estimate
        if fc.engaged and lo is not None and (a.differential_thrust or a.freeze_rudder):
            cmd = cmd.copy()
            if a.differential_thrust:
                e_r = G0_M_S2 * math.tan(lo.bank_cmd) / max(est.airspeed_m_s, 1.0) - float(est.rates_body_rad_s[m, 2])
                cmd[thr] = np.clip(cmd[thr] - a.differential_thrust * math.degrees(e_r) * y_rel,
                                   af.engine.thrust_min_n, af.engine.thrust_max_n)
            if a.freeze_rudder:
                cmd[rud] = fc.trim[rud]
        sim.step(cmd)
        if not fc.engaged:
            continue
        if t_eng is None:
            t_eng, h0 = sim.t_s, float(-sim.q[2])
        if psi0 is None:
            continue
        e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
        _, w = mb.body_velocities(sim.formation, sim.q, sim.u)
        turn = math.degrees(wrap_pi(e[m, 2] - psi0))
        track.append((sim.t_s - t_eng, turn, math.degrees(w[m, 2]), math.degrees(e[m, 0])))
        if i % every or sim.t_s < a.t_from:
            continue
        r_cmd = G0_M_S2 * math.tan(lo.bank_cmd) / max(est.airspeed_m_s, 1.0)
        clr = stall.worst(stall.ratio(sim.truth.strip_cl))[0]  # worst wing strip's c_l / c_l,max per aircraft
        d = math.degrees
        print(f"t {sim.t_s - t_eng:6.1f} s  psi {d(e[m, 2] - psi0):7.2f} ref {d(psi_ref - psi0):7.2f}  r {d(w[m, 2]):6.3f} "
              f"(est {d(est.rates_body_rad_s[m, 2]):6.3f}) r_cmd {d(r_cmd):6.3f}  Phi_cmd {d(lo.bank_cmd):5.2f} "
              f"Phi {d(e[m, 0]):5.2f}  xi {d(lo.xi_bank):6.3f} (int {d(fc.outer.xi_bank):6.3f})  V "
              f"{sim.truth.airspeed_m_s[m]:6.2f}  dPhi_max {d(np.abs(e[:, 0] - e[m, 0]).max()):5.2f}  dH "
              f"{-sim.q[2] - h0:7.1f}  rudder {d(fc.commands[RUDDER]):6.1f}  thrust {fc.commands[THRUST]:5.1f}  "
              f"dT {0.5 * (fc.commands[thr][-1] - fc.commands[thr][0]):6.1f}  theta {d(e[m, 1]):5.2f}  "
              f"c_l/c_l,max {clr.max():4.2f} (AC{int(np.argmax(clr)) + 1})  limited {int(fc.law.saturated.sum())}",
              flush=True)
        if a.estimate_errors:
            err = np.degrees(est.euler_rad - e)
            err[:, 2] = np.degrees(np.angle(np.exp(1j * (est.euler_rad[:, 2] - e[:, 2]))))
            er = np.degrees(est.rates_body_rad_s - w)
            print("    estimate - truth: roll " + " ".join(f"{x:6.3f}" for x in err[:, 0]) + " | pitch "
                  + " ".join(f"{x:6.3f}" for x in err[:, 1]) + " | yaw " + " ".join(f"{x:6.3f}" for x in err[:, 2])
                  + " | r " + " ".join(f"{x:6.3f}" for x in er[:, 2]), flush=True)
    if track and a.heading_step:
        tt, turn, r, phi = (np.array(x) for x in zip(*track))
        off = np.abs(turn - a.heading_step) > 2.0
        settle = tt[np.flatnonzero(off)[-1] + 1] - 5.0 if off.any() and off.nonzero()[0][-1] + 1 < tt.size else None
        over = (turn - a.heading_step).max() if a.heading_step > 0 else (a.heading_step - turn).max()
        print(f"summary: within 2 deg of the step {settle if settle is None else round(settle, 1)} s after it; "
              f"overshoot {max(over, 0.0):.2f} deg; largest |r| {np.abs(r).max():.3f} deg/s; largest |Phi_main| "
              f"{np.abs(phi).max():.2f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
