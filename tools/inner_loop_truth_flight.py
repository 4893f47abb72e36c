"""Diagnostic: fly the committed inner-loop law on the nonlinear plant with perfect (truth) feedback.

Usage: python tools/inner_loop_truth_flight.py [--airframe hale10] [--duration 60] [--step-deg 0.2]
                                               [--step-at 10] [--washout]

No estimator, no MAVLink, no outer loops: the SITL executive (sitl.simulator) is stepped in-process and
the law (params/controllers/NAME.npz, autopilot.inner_loop) sees the true outputs. A left/right pitch
step of ``--step-deg`` is commanded at ``--step-at`` s; every 5 s a line shows altitude change, airspeed,
main-aircraft pitch and bank, the largest bank difference, thrust and elevator of aircraft 1. The law's
outputs are limited to what the actuators can do around trim (anti-windup in the law).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from autopilot.flight import law_limits, mix
from autopilot.inner_loop import InnerLoop
from sitl import multibody as mb
from sitl.airframe import load_airframe
from sitl.design import export as ex
from sitl.simulator import Simulator


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--airframe", default="hale10")
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--step-deg", type=float, default=0.2)
    p.add_argument("--step-at", type=float, default=10.0)
    p.add_argument("--washout", action="store_true", help="yaw rate through T_D s/(T_D s + 1), T_D = 0.2 s")
    a = p.parse_args()
    af = load_airframe(a.airframe)
    n, m, rr = af.n, af.root_index, af.formation.right_pitch_reference - 1
    cf = ex.load_controller(ex.controllers_dir() / f"{af.name}.npz", af.config_hash, af.name)
    trim = np.array(cf.summary["trim_controls"])
    names = [str(x) for x in cf.K.output_labels]
    law = InnerLoop.from_file(cf, *law_limits(af, names, trim))
    sim = Simulator(af, seed=1)
    dt, t_d, x_w = sim.dt_s, 0.2, 0.0
    theta0, v0 = sim.trim.alpha_rad, sim.trim.airspeed_m_s
    engaged = False
    for i in range(int(a.duration / dt)):
        C = mb.body_attitudes(sim.formation, sim.q)
        e = mb.euler_321(C)
        v, w = mb.body_velocities(sim.formation, sim.q, sim.u)
        y = {f"q_{k + 1}": w[k, 1] for k in range(n)} | {f"p_{k + 1}": w[k, 0] for k in range(n)}
        x_w += dt * (w[m, 2] - x_w) / t_d
        y["r"] = w[m, 2] - x_w if a.washout else w[m, 2]
        for k in range(n):
            if k != m:
                y[f"dphi_{k + 1}"] = e[m, 0] - e[k, 0]
            if k < m:
                y[f"dtheta_{k + 1}"] = e[m, 1] - e[k, 1]
            if k > rr:
                y[f"dtheta_{k + 1}"] = e[rr, 1] - e[k, 1]
        y["theta_left"], y["theta_right"], y["V"] = e[m, 1], e[rr, 1], sim.truth.airspeed_m_s[m]
        theta_cmd = theta0 + (math.radians(a.step_deg) if sim.t_s >= a.step_at else 0.0)
        ref = {k: 0.0 for k in y} | {"theta_left": theta_cmd, "theta_right": theta_cmd, "V": v0}
        err = {k: ref[k] - y[k] for k in y}
        if not engaged:
            law.engage(err, np.zeros(len(names)))
            engaged = True
        c = mix(trim, names, law.step(err))
        if not np.all(np.isfinite(c)):
            print(f"t = {sim.t_s:.2f} s: the law's output is no longer finite")
            return
        sim.step(c)
        if i % int(5.0 / dt) == 0:
            dphi = max((abs(y[k]) for k in y if k.startswith("dphi")), default=0.0)
            print(f"t {sim.t_s:6.1f} s  dH {-sim.q[2]:8.2f} m  V {y['V']:.3f} m/s  theta {math.degrees(e[m, 1]):7.3f}  "
                  f"phi {math.degrees(e[m, 0]):7.3f}  max dphi {math.degrees(dphi):7.3f} deg  "
                  f"thrust {c[4]:6.2f} N  elevator_1 {math.degrees(c[2]):6.2f} deg")


if __name__ == "__main__":
    main()
