"""Robustness of a committed inner-loop law over re-trimmed operating points and perturbed airframes.

    python tools/envelope_margins.py [--airframe hale10] [--controller FILE] [--aero polar|linear] [--json]

For every case the airframe is perturbed (design airspeed +-1.198 m/s, altitude +-1 km, mass +-5 %,
CG +-2 % chord), re-trimmed and re-linearised, or its control effectiveness scaled (the B columns of
every surface and the thrust, x0.8 and x1.2, the same trim), and the committed discrete law is closed
around it exactly as the design analyses it (`sitl.design.margins.loop_margins`: actuators, ZOH at the
law's rate; the nominal normalisation). Reported per case: the closed loop's spectral radius (stable if
< 1), the simultaneous disk margins at the plant input and output, and the nu-gap (Vinnicombe) between
the nominal normalised plant and the case's, with the law's generalised stability margin b(P, K) on
the nominal plant: a case with nu-gap < b is certainly stabilised (Vinnicombe's robust stability theorem).
The nu-gap and b are computed on the sampled loop (the plant with actuators, ZOH-discretised, and the
discrete law, on the design's grid up to Nyquist), pointwise: the nu-gap's winding-number condition is
not checked, so "nu-gap < b" is reported as the pointwise bound only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import control as ct
import numpy as np

from autopilot.interface.airframe import load_airframe, with_aero, with_overrides
from sitl.design import discretise as dz
from autopilot.interface import controller_file as ex
from sitl.design import margins as mg
from sitl.design import normalise as nm
from sitl.design import pipeline as pl
from sitl.design import robustness as rb
from sitl.plant import FlightModel
from sitl.analysis.linearize import linearize


def cases(af) -> list[tuple[str, dict, float]]:
    """(name, airframe overrides, control-effectiveness scale)."""
    V, h = af.design_point.airspeed_m_s, af.design_point.altitude_m
    m, x = af.mass.mass_kg, af.mass.cg_chord_fraction
    return [("nominal", {}, 1.0),
            ("V -1.198 m/s", {"design_point.airspeed_m_s": V - 1.198}, 1.0),
            ("V +1.198 m/s", {"design_point.airspeed_m_s": V + 1.198}, 1.0),
            ("h -1 km", {"design_point.altitude_m": h - 1000.0}, 1.0),
            ("h +1 km", {"design_point.altitude_m": h + 1000.0}, 1.0),
            ("mass -5 %", {"mass.mass_kg": 0.95 * m}, 1.0),
            ("mass +5 %", {"mass.mass_kg": 1.05 * m}, 1.0),
            ("CG -2 % chord", {"mass.cg_chord_fraction": x - 0.02}, 1.0),
            ("CG +2 % chord", {"mass.cg_chord_fraction": x + 0.02}, 1.0),
            ("controls x0.8", {}, 0.8),
            ("controls x1.2", {}, 1.2)]


def normalised_plant(af, scale: float = 1.0) -> ct.StateSpace:
    lm = linearize(af, FlightModel(af))
    G = pl.inner_loop_plant(lm, af)
    if scale != 1.0:
        n_u = 2 * af.n + 2
        B, D = G.B.copy(), G.D.copy()
        B[:, :n_u] *= scale
        D[:, :n_u] *= scale
        G = ct.ss(G.A, B, G.C, D, inputs=list(G.input_labels), outputs=list(G.output_labels),
                  states=list(G.state_labels))
    Gn, _, _ = nm.normalise(G, nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
    return Gn


def nu_gap(P1: np.ndarray, P2: np.ndarray) -> float:
    """Pointwise chordal distance sup_w sigma_max((I + P2 P2*)^-1/2 (P2 - P1) (I + P1* P1)^-1/2)."""
    worst = 0.0
    for a, b in zip(P1, P2):
        L = np.linalg.inv(_sqrtm(np.eye(b.shape[0]) + b @ b.conj().T))
        R = np.linalg.inv(_sqrtm(np.eye(a.shape[1]) + a.conj().T @ a))
        worst = max(worst, float(np.linalg.svd(L @ (b - a) @ R, compute_uv=False)[0]))
    return worst


def _sqrtm(H: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(H)
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.conj().T


def stability_margin_b(P: np.ndarray, K: np.ndarray) -> float:
    """b(P, K) = 1 / sup_w || [P; I] (I - K P)^-1 [-K, I] || (positive feedback convention u = K y)."""
    worst = 0.0
    for p, k in zip(P, K):
        m, q = p.shape[1], p.shape[0]
        inv = np.linalg.inv(np.eye(m) - k @ p)
        top = np.vstack([p, np.eye(m)])
        H = top @ inv @ np.hstack([-k, np.eye(m)])
        worst = max(worst, float(np.linalg.svd(H, compute_uv=False)[0]))
    return 1.0 / worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="hale10")
    ap.add_argument("--controller", help="controller file (default params/controllers/AIRFRAME.npz)")
    ap.add_argument("--aero", choices=["linear", "polar"])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    base = with_aero(load_airframe(a.airframe), a.aero)
    cf = ex.load_controller(a.controller or ex.controllers_dir() / f"{base.name}.npz", base.config_hash, base.name)
    controls = [str(u) for u in cf.K.output_labels]
    outputs = [str(e).removeprefix("e_") for e in cf.K.input_labels]
    omega = mg.default_grid(cf.K.dt, 150)
    nominal = None
    rows = []
    for name, over, scale in cases(base):
        t0 = time.perf_counter()
        af = with_aero(with_overrides(base, over), base.aero_model) if over else base
        Gn = normalised_plant(af, scale)
        Ga = mg.actuated_plant(Gn, controls)
        rho = dz.closed_loop_spectral_radius(rb._sub(Ga, outputs, controls), cf.K)
        lmg = mg.loop_margins(Gn, cf.K, controls, outputs, omega=omega)
        g, k = mg.sampled_loop(Gn, cf.K, controls, outputs)
        P = rb.freqresp(g, omega)
        if nominal is None:
            nominal = P
            b = stability_margin_b(nominal, -rb.freqresp(k, omega))  # the law's u = K e, e = r - y: u = -K y
        row = {"case": name, "spectral_radius": float(rho), "stable": bool(rho < 1.0),
               "disk_margin_input": float(lmg.input.alpha), "disk_margin_output": float(lmg.output.alpha),
               "nu_gap_pointwise": float(nu_gap(nominal, P)), "b_PK_nominal": float(b),
               "seconds": round(time.perf_counter() - t0, 1)}
        rows.append(row)
        if not a.json:
            print(f"{name:>15}  rho {rho:.6f} {'stable  ' if rho < 1 else 'UNSTABLE'}  DM_in {row['disk_margin_input']:.3f}"
                  f"  DM_out {row['disk_margin_output']:.3f}  nu-gap {row['nu_gap_pointwise']:.3f} (b {b:.3f})",
                  flush=True)
    if a.json:
        print(json.dumps({"airframe": base.name, "aero": base.aero_model, "cases": rows}))
    return 0 if all(r["stable"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
