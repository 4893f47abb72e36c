"""Diagnostic: fly the committed inner-loop law on the nonlinear plant with perfect (truth) feedback.

Usage: python tools/inner_loop_truth_flight.py [--airframe hale10] [--flight-code [--pitch-step DEG] [--heading-step DEG] [--truth-feedback]]
                                                [--duration 60] [--step-deg 0.2]
                                               [--step-at 10] [--washout] [--turbulence RMS]
                                               [--turbulence-at 5] [--seed 1] [--ideal-actuators]
                                               [--controller PATH] [--every 5] [--bank-k 0]

No estimator, no MAVLink, no outer loops: the SITL executive (sitl.executive.simulator) is stepped in-process and
the law (params/controllers/NAME.npz, autopilot.inner_loop) sees the true outputs. A left/right pitch
step of ``--step-deg`` is commanded at ``--step-at`` s; ``--turbulence RMS`` switches on Dryden
turbulence of that rms (m/s) at ``--turbulence-at`` s. Every ``--every`` s a line shows altitude change,
airspeed, main-aircraft pitch and bank, the largest bank and pitch differences, thrust, elevator of
aircraft 1 and the share of law outputs that were limited. At the end: the worst deviations.
``--scenario FILE`` flies a scenario file's events (S2: the 1 - cos gust on AC2) and reports the gust
metrics (largest bank difference, last time above 0.5 deg, longest surface time at a position limit).
``--ideal-actuators`` (diagnosis only) lifts the surface rate and position limits of the simulated
actuators (the law's own limits stay).

``--flight-code``: fly the whole flight code instead (autopilot.flight.FlightCode: sensors -> MAVLink
wire -> HAL -> estimator -> outer loops -> inner loop, in lockstep as tests/integration/test_closed_loop.py), holding
the altitude and heading of engagement, with ``--pitch-step DEG`` (attitude demand 5 s after
engagement), ``--heading-step DEG`` (guidance demand 5 s after engagement) and ``--turbulence RMS``
(on at 12 s); ``--truth-feedback`` replaces the estimate by the truth (attitudes, rates, airspeed,
altitude, heading) to separate estimator problems from law problems. Prints the worst altitude, bank
difference, airspeed and heading deviations, the worst roll/pitch estimate error of any aircraft
(``att_est_err_deg``), the pitch-step metrics (the main aircraft's; ``settle_all_s``: every aircraft within 5 %
of the step around its final value, as the acceptance's S1) and the largest heading rate.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from autopilot.flight import law_limits, mix
from autopilot.inner_loop import InnerLoop
from autopilot.interface import controller_file as ex
from autopilot.interface import frames as fr
from autopilot.interface.airframe import load_airframe, with_aero
from sitl.executive.scenario import Event, Scenario
from sitl.executive.simulator import Simulator
from sitl.models import multibody as mb


def turbulence_scenario(rms_m_s: float, t_on_s: float = 0.0) -> Scenario:
    """A scenario with Dryden turbulence of rms ``rms_m_s`` (m/s) from ``t_on_s``."""
    return Scenario("turbulence", "<inner_loop_truth_flight>", None, (0.0, 0.0, 0.0),
                    (Event(t_on_s, "turbulence_on", {"level": float(rms_m_s)}, 0),))


def truth_outputs(sim: Simulator, n: int, m: int, rr: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """The inner loop's named outputs from the simulator's truth (yaw rate unwashed), Euler angles, rates."""
    C = mb.body_attitudes(sim.formation, sim.q)
    e = fr.euler_321(C)
    _, w = mb.body_velocities(sim.formation, sim.q, sim.u)
    y = {f"q_{k + 1}": w[k, 1] for k in range(n)} | {f"p_{k + 1}": w[k, 0] for k in range(n)}
    y["r"] = w[m, 2]
    for k in range(n):
        if k != m:
            y[f"dphi_{k + 1}"] = e[m, 0] - e[k, 0]
        if k < m:
            y[f"dtheta_{k + 1}"] = e[m, 1] - e[k, 1]
        if k > rr:
            y[f"dtheta_{k + 1}"] = e[rr, 1] - e[k, 1]
    y["theta_left"], y["theta_right"], y["V"] = e[m, 1], e[rr, 1], sim.truth.airspeed_m_s[m]
    y["phi"] = e[m, 0]
    return y, e, w


def fly(airframe: str = "hale10", duration: float = 60.0, step_deg: float = 0.0, step_at: float = 10.0,
        washout: bool = False, turbulence: float = 0.0, turbulence_at: float = 5.0, seed: int = 1,
        ideal_actuators: bool = False, controller=None, every: float = 5.0, bank_k: float = 0.0, log=print,
        scenario: str | None = None) -> dict:
    """Fly and return the worst deviations (after ``step_at``/``turbulence_at`` as relevant).

    ``scenario``: a scenario file (e.g. params/scenarios/S2.toml) whose events the plant flies (instead of
    ``turbulence``); the result then has ``gust`` metrics from the first event on: the largest bank
    difference (deg), when it last exceeded 0.5 deg (s after the event), and the longest time any surface
    (physical channel) sat at its position limit (s)."""
    af = load_airframe(airframe)
    n, m, rr = af.n, af.root_index, af.formation.right_pitch_reference - 1
    cf = ex.load_controller(controller or ex.controllers_dir() / f"{af.name}.npz", af.config_hash, af.name)
    trim = np.array(cf.summary["trim_controls"])
    names = [str(x) for x in cf.K.output_labels]
    law = InnerLoop.from_file(cf, *law_limits(af, names, trim))
    af_sim = af
    if ideal_actuators:
        af_sim = dataclasses.replace(af, actuators=dataclasses.replace(af.actuators, limit_deg=89.0,
                                                                       rate_limit_deg_s=1e5))
    if scenario:
        from autopilot.interface.channels import channel_names
        from sitl.executive.scenario import load_scenario

        scen = load_scenario(scenario, n, channel_names(n))
        t_event = min(ev.t_s for ev in scen.events)
        af_sim = with_aero(af_sim, scen.aero)  # the scenario's aerodynamic model, as mba fly flies it
    else:
        scen = turbulence_scenario(turbulence, turbulence_at) if turbulence else None
        t_event = None
    sim = Simulator(af_sim, seed=seed, scenario=scen)
    lim_rad = af.actuators.limit_rad
    surf_idx = np.array([i for i in range(5 * n) if i % 5 != 4])
    at_limit_s = np.zeros(surf_idx.size)
    longest_limit_s = 0.0
    gust = {"max_dphi_deg": 0.0, "last_above_0p5_deg_s": 0.0}
    dt, t_d, x_w = sim.dt_s, 0.2, 0.0
    theta0, v0 = sim.trim.alpha_rad, sim.trim.airspeed_m_s
    h0 = -sim.q[2]
    engaged = False
    xi_bank = 0.0
    n_sat = n_steps = 0
    worst = {"dH_m": 0.0, "dphi_deg": 0.0, "dtheta_deg": 0.0, "dV_m_s": 0.0, "phi_deg": 0.0}
    hist = {"t": [], "theta_left": [], "theta_right": []}
    diverged = None
    for i in range(int(round(duration / dt))):
        y, e, w = truth_outputs(sim, n, m, rr)
        x_w += dt * (w[m, 2] - x_w) / t_d
        if washout:
            y["r"] = w[m, 2] - x_w
        theta_cmd = theta0 + (math.radians(step_deg) if sim.t_s >= step_at else 0.0)
        xi_bank += dt * bank_k * (0.0 - e[m, 0])  # bank hold (paper Eq. 35) when bank_k > 0
        ref = {k: 0.0 for k in y} | {"theta_left": theta_cmd + xi_bank, "theta_right": theta_cmd - xi_bank, "V": v0}
        err = {k: ref[k] - y[k] for k in y}
        if not engaged:
            law.engage(err, np.zeros(len(names)))
            engaged = True
        try:
            c = mix(trim, names, law.step(err))
        except ValueError:
            c = np.full(5 * n, np.nan)
        n_sat += int(law.saturated.any())
        sat_count = law.saturated.astype(int) if n_steps == 0 else sat_count + law.saturated
        n_steps += 1
        dphi = max((abs(y[k]) for k in y if k.startswith("dphi")), default=0.0)
        dth = max((abs(y[k]) for k in y if k.startswith("dtheta")), default=0.0)
        if not np.all(np.isfinite(c)) or dphi > math.radians(45.0) or abs(e[m, 1]) > math.radians(45.0):
            diverged = sim.t_s
            log(f"t = {sim.t_s:.2f} s: diverged (law output finite: {bool(np.all(np.isfinite(c)))}, "
                f"max dphi {math.degrees(dphi):.1f} deg, theta {math.degrees(e[m, 1]):.1f} deg)")
            break
        if sim.t_s >= min(step_at if step_deg else math.inf, turbulence_at if turbulence else math.inf, 1.0):
            worst["dH_m"] = max(worst["dH_m"], abs(-sim.q[2] - h0))
            worst["dphi_deg"] = max(worst["dphi_deg"], math.degrees(dphi))
            worst["dtheta_deg"] = max(worst["dtheta_deg"], math.degrees(dth))
            worst["dV_m_s"] = max(worst["dV_m_s"], abs(y["V"] - v0))
            worst["phi_deg"] = max(worst["phi_deg"], abs(math.degrees(e[m, 0])))
        hist["t"].append(sim.t_s)
        hist["theta_left"].append(e[m, 1] - theta0)
        hist["theta_right"].append(e[rr, 1] - theta0)
        if t_event is not None and sim.t_s >= t_event:
            gust["max_dphi_deg"] = max(gust["max_dphi_deg"], math.degrees(dphi))
            if dphi > math.radians(0.5):
                gust["last_above_0p5_deg_s"] = sim.t_s - t_event
        sim.step(c)
        pos = sim.actuators.positions()[surf_idx]
        at = np.abs(pos) >= lim_rad * (1.0 - 1e-6)
        at_limit_s = np.where(at, at_limit_s + dt, 0.0)
        longest_limit_s = max(longest_limit_s, float(at_limit_s.max()))
        if every and i % int(round(every / dt)) == 0:
            log(f"t {sim.t_s:6.1f} s  dH {-sim.q[2] - h0:8.2f} m  V {y['V']:.3f} m/s  theta {math.degrees(e[m, 1]):7.3f}  "
                f"phi {math.degrees(e[m, 0]):7.3f}  max dphi {math.degrees(dphi):6.3f}  max dtheta {math.degrees(dth):6.3f} deg  "
                f"thrust {c[4]:6.2f} N  elevator_1 {math.degrees(c[2]):6.2f} deg  limited {n_sat / max(n_steps, 1):.2f}")
    gust["longest_surface_at_limit_s"] = longest_limit_s
    out = {"limited_channels": {nm: round(int(c) / max(n_steps, 1), 3) for nm, c in zip(names, sat_count) if c},
           "surfaces": {"longest_at_limit_s": longest_limit_s},
           "diverged_at_s": diverged, "worst": worst, "limited_fraction": n_sat / max(n_steps, 1),
           "history": {k: np.array(v) for k, v in hist.items()}}
    if t_event is not None:
        out["gust"] = gust
    if step_deg:
        out["step"] = step_metrics(out["history"]["t"], out["history"]["theta_left"], step_at, math.radians(step_deg))
    return out


def step_metrics(t, y, t0: float, size: float) -> dict:
    """Rise time (10-90 %), 5 % settling time (from the step), overshoot (%) and final value of a step."""
    t, y = np.asarray(t), np.asarray(y)
    sel = t >= t0
    t, y = t[sel] - t0, y[sel]
    if t.size < 2:
        return {}
    final = float(np.mean(y[t >= t[-1] - 2.0]))
    try:
        t10 = t[np.argmax(y >= 0.1 * size)]
        t90 = t[np.argmax(y >= 0.9 * size)] if np.any(y >= 0.9 * size) else math.nan
    except ValueError:
        t10 = t90 = math.nan
    out_band = np.abs(y - final) > 0.05 * abs(size)
    settle = float(t[np.nonzero(out_band)[0][-1]]) if out_band.any() else 0.0
    return {"rise_s": float(t90 - t10), "settle_s": settle, "overshoot_pct": float(100.0 * (y.max() - final) / size),
            "final_deg": math.degrees(final)}


def feed_truth(fc, sim) -> None:
    """Make the flight code ``fc`` fly on the simulator's truth: its estimator's attitude, body rates,
    airspeed, altitude and heading replaced by the plant's (the rest of the estimate is kept)."""
    import dataclasses as dc

    m = sim.airframe.root_index
    real = fc.estimator.step

    def truth_step(t):
        est = real(t)
        e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
        _, w = mb.body_velocities(sim.formation, sim.q, sim.u)
        return dc.replace(est, euler_rad=e, rates_body_rad_s=w, airspeed_m_s=float(sim.truth.airspeed_m_s[m]),
                          altitude_m=float(sim.home.alt_m - sim.q[2]), heading_rad=float(e[m, 2]))
    fc.estimator.step = truth_step


def fly_flight_code(airframe: str = "hale10", duration: float = 100.0, turbulence: float = 0.0,
                    pitch_step_deg: float | None = None, heading_step_deg: float | None = None,
                    truth_feedback: bool = False, seed: int = 2, every: float = 0.0, log=print,
                    controller=None) -> dict:
    """The whole flight code in lockstep (see the module docstring); returns the worst deviations."""
    from autopilot.flight import FlightCode
    from autopilot.hal import decode
    from autopilot.messages import Demand
    from autopilot.params import ParamStore
    from autopilot.interface.mavlink import dialect
    from sitl.executive.process import sensor_messages

    af = load_airframe(airframe)
    m = af.root_index
    sim = Simulator(af, seed=seed, scenario=turbulence_scenario(turbulence, 12.0) if turbulence else None)
    p = ParamStore.for_airframe(af.name)  # the airframe's parameter defaults, as the autopilot flies

    fc = FlightCode(af, p, controller_path=controller)
    if truth_feedback:
        feed_truth(fc, sim)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    worst = {"dH_m": 0.0, "dphi_deg": 0.0, "dV_m_s": 0.0, "dpsi_deg": 0.0, "phi_deg": 0.0, "att_est_err_deg": 0.0}
    t_eng, diverged, rows = None, None, []
    for i in range(int(round(duration / sim.dt_s))):
        samples = sim.sample_sensors()
        wire = b"".join(msg.pack(tx) for msg in sensor_messages(tx, sim, samples))
        fc.push([s for msg in rx.parse_buffer(wire) or [] for s in decode(msg, af.n)])
        demand = None
        if fc.targets is not None and t_eng is not None:
            tg = fc.targets
            on = sim.t_s >= t_eng + 5.0
            if pitch_step_deg is not None:
                demand = Demand("attitude", pitch_rad=fc.theta_trim + (math.radians(pitch_step_deg) if on else 0.0),
                                bank_rad=0.0, airspeed_m_s=tg.airspeed_m_s)
            elif heading_step_deg is not None:
                demand = Demand("guidance", tg.altitude_m,
                                tg.heading_rad + (math.radians(heading_step_deg) if on else 0.0), tg.airspeed_m_s)
        sim.step(fc.step(sim.t_s, demand))
        if not fc.engaged:
            continue
        t_eng = sim.t_s if t_eng is None else t_eng
        e = fr.euler_321(mb.body_attitudes(sim.formation, sim.q))
        dphi = float(np.abs(e[:, 0] - e[m, 0]).max())
        psi_ref = fc.targets.heading_rad + (math.radians(heading_step_deg or 0.0) if sim.t_s >= t_eng + 5.0 else 0.0)
        dev = {"dH_m": abs(sim.home.alt_m - sim.q[2] - fc.targets.altitude_m) if pitch_step_deg is None else 0.0,
               "dphi_deg": math.degrees(dphi), "dV_m_s": abs(sim.truth.airspeed_m_s[m] - fc.targets.airspeed_m_s),
               "dpsi_deg": abs(math.degrees(math.remainder(e[m, 2] - psi_ref, 2 * math.pi)))
               if heading_step_deg is None else 0.0, "phi_deg": abs(math.degrees(e[m, 0])),
               "att_est_err_deg": math.degrees(float(np.abs(fc.last_estimate.euler_rad[:, :2] - e[:, :2]).max()))}
        worst = {k: max(worst[k], v) for k, v in dev.items()}
        rows.append((sim.t_s, e[m, 1] - fc.theta_trim, e[m, 2], *e[:, 1]))
        if every and i % int(round(every / sim.dt_s)) == 0:
            log(f"t {sim.t_s:6.1f} s  " + "  ".join(f"{k} {v:7.2f}" for k, v in dev.items()))
        if dphi > math.radians(45.0) or not np.all(np.isfinite(sim.q)):
            diverged = sim.t_s
            break
    out = {"diverged_at_s": diverged, "worst": worst}
    h = np.array(rows)
    if pitch_step_deg is not None and h.size:
        a = h[h[:, 0] >= t_eng + 5.0]
        t, y = a[:, 0] - t_eng - 5.0, a[:, 1]
        fin = float(y[t >= t[-1] - 10.0].mean())
        band = np.abs(y - fin) > 0.05 * abs(fin)
        out["step"] = {"final_deg": math.degrees(fin),
                       "rise_s": float(t[np.argmax(y >= 0.9 * fin)] - t[np.argmax(y >= 0.1 * fin)]),
                       "settle_s": float(t[np.nonzero(band)[0][-1]]) if band.any() else 0.0,
                       "overshoot_pct": float(100.0 * (y.max() - fin) / fin)}
        # every aircraft within 5 % of the step around its final value (the acceptance's S1 band)
        th = a[:, 3:]
        off = np.abs(th - th[t >= t[-1] - 10.0].mean(axis=0)) > 0.05 * math.radians(pitch_step_deg)
        out["step"]["settle_all_s"] = float(t[np.nonzero(off.any(axis=1))[0][-1]]) if off.any() else 0.0
    if heading_step_deg is not None and h.size > 3:
        psi = np.unwrap(h[:, 2])
        out["heading"] = {"change_deg": math.degrees(psi[-1] - psi[0]),
                          "max_rate_deg_s": math.degrees(float(np.max(np.abs(np.gradient(psi, h[:, 0])))))}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--airframe", default="hale10")
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--step-deg", type=float, default=0.2)
    p.add_argument("--step-at", type=float, default=10.0)
    p.add_argument("--washout", action="store_true", help="yaw rate through T_D s/(T_D s + 1), T_D = 0.2 s")
    p.add_argument("--turbulence", type=float, default=0.0, help="Dryden rms (m/s); 0: calm air")
    p.add_argument("--turbulence-at", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--ideal-actuators", action="store_true")
    p.add_argument("--controller", default=None)
    p.add_argument("--every", type=float, default=5.0)
    p.add_argument("--bank-k", type=float, default=0.0, help="bank hold dxi/dt = K (0 - Phi_main), 1/s")
    p.add_argument("--flight-code", action="store_true", help="fly the whole flight code (estimator, outer loops)")
    p.add_argument("--pitch-step", type=float, default=None, help="--flight-code: attitude pitch step (deg)")
    p.add_argument("--heading-step", type=float, default=None, help="--flight-code: heading step (deg)")
    p.add_argument("--truth-feedback", action="store_true", help="--flight-code: the truth instead of the estimate")
    p.add_argument("--scenario", default=None, help="fly this scenario file's events (e.g. params/scenarios/S2.toml)")
    a = p.parse_args()
    if a.flight_code:
        r = fly_flight_code(a.airframe, a.duration, a.turbulence, a.pitch_step, a.heading_step, a.truth_feedback,
                            a.seed if a.seed != 1 else 2, a.every, controller=a.controller)
        print({k: (v if not isinstance(v, dict) else {kk: round(vv, 3) for kk, vv in v.items()}) for k, v in r.items()})
        return
    r = fly(a.airframe, a.duration, a.step_deg, a.step_at, a.washout, a.turbulence, a.turbulence_at, a.seed,
            a.ideal_actuators, a.controller, a.every, a.bank_k, scenario=a.scenario)
    print("diverged at", r["diverged_at_s"], "worst", {k: round(v, 3) for k, v in r["worst"].items()},
          "limited fraction", round(r["limited_fraction"], 3))
    print("limited share per channel", r["limited_channels"])
    if "gust" in r:
        print("gust", {k: round(v, 3) for k, v in r["gust"].items()})
    print("longest surface time at a position limit (s)", round(r["surfaces"]["longest_at_limit_s"], 2))
    if "step" in r:
        print("step", {k: round(v, 3) for k, v in r["step"].items()})


if __name__ == "__main__":
    main()
