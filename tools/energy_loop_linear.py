"""Diagnostic: the flight code's outer loops and inner law on the linear plant, with the law's limits, in
turbulence, for minutes of flight in seconds of wall time.

    python tools/energy_loop_linear.py [--airframe hale10] [--controller FILE] [--turbulence RMS]
        [--seeds 1,2,3] [--duration S] [--set PARAM=VALUE ...] [--altitude-step M] [--every S]

The plant is the linearised formation with its navigation states (``sitl.analysis.linearize``: the
paper's states plus x_N, y_E, H, Psi) in series with the actuator models (``sitl.design.margins.
actuated_plant``), sampled by ZOH at the autopilot rate. Around it, sample by sample, the flight code's own
pieces: :class:`autopilot.guidance.OuterLoops` (altitude, heading and turn laws, with the controller's
design summary), :class:`autopilot.inner_loop.InnerLoop` (the committed discrete law with the law
limits of :func:`autopilot.flight.law_limits` and its anti-windup) and the yaw allocation
(:class:`autopilot.allocation.YawAllocator`: the plant has the ``thrust_diff`` input, with the engines'
lag), fed with the truth (no estimator). The
linear outputs are deviations from trim; the outer loops see absolute airspeed and altitude (trim added).

Turbulence: the SITL's frozen Dryden field (:class:`sitl.models.wind.DrydenTurbulence`, the same
intensity and scale length) sampled at every aircraft's CG as the formation flies through it; only its
vertical component enters (the design plant's gust inputs ``w_gust_k``, the linear model's ``wind_d_k``, m/s down), so the horizontal
gusts' airspeed changes are missing: the nonlinear flights (``mba fly --scenario S5``) remain the judge.

Prints per seed: altitude error (max, rms; m), airspeed range (m/s), time with the thrust at a limit
(%), largest bank difference (deg), heading error (deg), and every ``--every`` seconds a line of the first
seed. What it is for: comparing altitude/airspeed laws (TECS_* parameters) quickly before flying them.
"""

from __future__ import annotations

import argparse
import math
import sys

import control as ct
import numpy as np

from autopilot.allocation import YawAllocator
from autopilot.flight import law_limits
from autopilot.guidance import OuterLoops
from autopilot.inner_loop import InnerLoop
from autopilot.interface.airframe import load_airframe
from autopilot.interface.controller_file import controllers_dir, load_controller
from autopilot.params import ParamStore
from sitl.analysis.linearize import linearize
from sitl.design import margins as mg
from sitl.design.design_plant import inner_loop_plant
from sitl.models.wind import DrydenTurbulence, WindField


def closed_loop_parts(af, controller_path=None):
    """(discrete actuated plant with outputs named as the law's plus H and Psi, controller file, trim)."""
    lm = linearize(af)
    cf = load_controller(controller_path or controllers_dir() / f"{af.name}.npz", af.config_hash, af.name)
    law_names = [str(x) for x in cf.K.output_labels]
    # thrust_diff as a plant input (with the engines' lag) for the yaw allocation, when the law has none
    G = inner_loop_plant(lm, af, bank_output=True, navigation=True, differential_thrust=True)
    Ga = mg.actuated_plant(G, list(dict.fromkeys(law_names + ["thrust_diff"])))
    Gd = ct.sample_system(Ga, float(cf.K.dt), method="zoh")
    return Gd, cf, lm.trim, law_names


def fly(af, Gd, cf, tr, law_names, params, *, turbulence=0.0, seed=1, duration_s=600.0, t_on_s=20.0,
        altitude_step_m=0.0, every_s=0.0):
    dt = float(cf.K.dt)
    s = cf.summary
    trim_u = np.asarray(s["trim_controls"], float)
    lo, hi = law_limits(af, law_names, trim_u)
    law = InnerLoop.from_file(cf, lo, hi)
    alloc = YawAllocator(af, params, law_names, trim_u, lo, hi)
    outer = OuterLoops.from_summary(params, 0.0, af.n * af.wing.span_m / 2.0, s, cf.K.input_labels)
    v0, h0 = float(tr.airspeed_m_s), 0.0
    outs = list(Gd.output_labels)
    iy = {y: i for i, y in enumerate(outs)}
    ins = list(Gd.input_labels)
    iu = [ins.index(u) for u in law_names]
    i_td = None if "thrust_diff" in law_names else ins.index("thrust_diff")
    iw = [ins.index(f"w_gust_{k + 1}") for k in range(af.n)]
    A, B, C, D = Gd.A, Gd.B, Gd.C, Gd.D
    x = np.zeros(A.shape[0])
    u_in = np.zeros(B.shape[1])
    m = af.root_index
    y_k = (np.arange(af.n) - m) * af.wing.span_m  # lateral offset of each CG from the root (m)
    field = WindField(turbulence=DrydenTurbulence(turbulence, np.random.default_rng(seed),
                                                  length_m=v0 * (duration_s + 60.0) + 4000.0),
                      turbulence_windows=((t_on_s, math.inf),)) if turbulence > 0.0 else None
    law_in = [n.removeprefix("e_") for n in cf.K.input_labels]
    it = law_names.index("thrust")
    rows = []
    engaged = False
    h_prev = h0
    for k in range(int(round(duration_s / dt))):
        t = k * dt
        if field is not None:  # the CGs fly north through the frozen field at the trim airspeed
            pts = np.column_stack([np.full(af.n, v0 * t), y_k, np.zeros(af.n)])
            u_in[iw] = field.wind_ned(t, pts)[:, 2]
        y = C @ x + D @ u_in
        V, H, psi = v0 + y[iy["V"]], h0 + y[iy["H"]], y[iy["Psi"]]
        hdot = (H - h_prev) / dt if k else 0.0
        h_prev = H
        h_cmd = h0 + (altitude_step_m if t >= t_on_s else 0.0)
        theta_cmd = outer.pitch_command(h_cmd, H, v0, V)
        bank_cmd = outer.bank_command(0.0, psi, V, dt)
        oc = outer.step(dt, yaw_rate=float(y[iy["r"]]), bank=float(y[iy["phi"]]), airspeed_m_s=V, theta_cmd=theta_cmd,
                        bank_cmd=bank_cmd, airspeed_cmd=v0, altitude_error_m=h_cmd - H, climb_rate_m_s=hdot)
        meas = {n: float(y[iy[n]]) for n in law_in}
        meas["r"] = oc.yaw_rate_washed
        ref = {n: 0.0 for n in law_in} | {"theta_left": oc.theta_left, "theta_right": oc.theta_right,
                                           "V": oc.airspeed - v0, "phi": oc.bank_ref}
        err = {n: ref[n] - meas[n] for n in law_in}
        if not engaged:
            law.engage(err, np.zeros(len(law_names)))
            engaged = True
        law.u_min, law.u_max = alloc.law_limits()
        u, t_diff = alloc.split(law.step(err))
        u_in[iu] = u
        if i_td is not None:
            u_in[i_td] = t_diff
        dphi = max(abs(y[iy[n]]) for n in outs if n.startswith("dphi_"))
        rows.append((t, H - h_cmd, V, u[it] + trim_u[4], bool(law.saturated[it]), dphi, psi, oc.airspeed, theta_cmd))
        if every_s and k % int(round(every_s / dt)) == 0:
            print(f"  t {t:6.1f}  dH {H - h_cmd:7.2f}  V {V:6.2f}  V_ref {oc.airspeed:6.2f}  T {u[it] + trim_u[4]:6.1f}  "
                  f"theta_cmd {math.degrees(theta_cmd):5.2f}  dPhi {math.degrees(dphi):5.2f}  psi {math.degrees(psi):6.2f}  "
                  f"Phi_cmd {math.degrees(oc.bank_cmd):5.2f}  Phi {math.degrees(y[iy['phi']]):5.2f}  "
                  f"r {math.degrees(y[iy['r']]):6.3f}  xi {math.degrees(oc.xi_bank):5.2f}  "
                  f"rudder {math.degrees(u[law_names.index('rudder')]):6.1f}  T_diff {t_diff:5.1f}  "
                  f"limited {int(law.saturated.sum())}")
        x = A @ x + B @ u_in
        if not np.all(np.isfinite(x)) or abs(H - h_cmd) > 1e4:
            break
    return np.array(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="hale10")
    ap.add_argument("--controller")
    ap.add_argument("--turbulence", type=float, default=0.5)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--altitude-step", type=float, default=0.0)
    ap.add_argument("--every", type=float, default=0.0)
    ap.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE")
    a = ap.parse_args(argv)
    af = load_airframe(a.airframe)
    Gd, cf, tr, law_names = closed_loop_parts(af, a.controller)
    p = ParamStore.for_airframe(af.name)
    for kv in a.set:
        name, value = kv.split("=")
        p.set(name, float(value))
    print(f"{af.name}: trim {float(tr.airspeed_m_s):.2f} m/s, turbulence {a.turbulence} m/s rms, params {a.set}")
    for i, seed in enumerate(int(x) for x in a.seeds.split(",")):
        r = fly(af, Gd, cf, tr, law_names, p, turbulence=a.turbulence, seed=seed, duration_s=a.duration,
                altitude_step_m=a.altitude_step, every_s=a.every if i == 0 else 0.0)
        on = r[:, 0] >= 20.0
        dh, V = r[on, 1], r[on, 2]
        print(f"seed {seed}: {r[-1, 0]:.0f} s  altitude error max {np.abs(dh).max():6.2f} m rms {np.sqrt(np.mean(dh ** 2)):5.2f}"
              f"  airspeed {V.min():6.2f}..{V.max():6.2f} m/s  thrust at a limit {100 * r[on, 4].mean():4.1f} %"
              f"  bank difference <= {math.degrees(r[on, 5].max()):5.2f} deg  heading <= {math.degrees(np.abs(r[on, 6]).max()):5.2f} deg",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
