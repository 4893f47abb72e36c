"""Robustness of a discrete inner-loop law over re-trimmed operating points and perturbed airframes.

For every case the airframe is perturbed (design airspeed +-1.198 m/s, altitude +-1 km, mass +-5 %,
CG +-2 % chord), re-trimmed and re-linearised, or its control effectiveness scaled (the B and D columns
of every surface and the thrust, x0.8 and x1.2, the same trim), and the law is closed around it exactly
as the design analyses it (:func:`sitl.design.margins.loop_margins`: actuators, ZOH at the law's rate; the
nominal normalisation). Per case: the closed loop's spectral radius (stable if < 1), the simultaneous disk
margins at the plant input and output, and the pointwise nu-gap (Vinnicombe) between the nominal and the
case's sampled plant, with the law's generalised stability margin b(P, K) on the nominal plant: a case
with nu-gap < b is stabilised (robust stability theorem; the winding-number condition is not checked,
so this is the pointwise bound only).

Each case is independent (its own trim and linearisation: most of the cost), so :func:`envelope_margins`
takes a ``mapper`` with the semantics of the builtin ``map`` (ordered results): ``map`` runs them here,
``mba design --scheduler`` / ``--workers`` passes one that spreads them over a Dask cluster.
"""

from __future__ import annotations

import time

import control as ct
import numpy as np

MARGIN_CASES_DOC = "nominal, V +-1.198 m/s, h +-1 km, mass +-5 %, CG +-2 % chord, controls x0.8 / x1.2"


def cases(af) -> list[tuple[str, dict, float]]:
    """(name, airframe overrides, control-effectiveness scale) of the envelope (the altitude no lower than
    sea level: demo3 flies at 150 m)."""
    V, h = af.design_point.airspeed_m_s, af.design_point.altitude_m
    m, x = af.mass.mass_kg, af.mass.cg_chord_fraction
    return [("nominal", {}, 1.0),
            ("V -1.198 m/s", {"design_point.airspeed_m_s": V - 1.198}, 1.0),
            ("V +1.198 m/s", {"design_point.airspeed_m_s": V + 1.198}, 1.0),
            (f"h -{min(h, 1000.0) / 1000:g} km", {"design_point.altitude_m": max(h - 1000.0, 0.0)}, 1.0),
            ("h +1 km", {"design_point.altitude_m": h + 1000.0}, 1.0),
            ("mass -5 %", {"mass.mass_kg": 0.95 * m}, 1.0),
            ("mass +5 %", {"mass.mass_kg": 1.05 * m}, 1.0),
            ("CG -2 % chord", {"mass.cg_chord_fraction": x - 0.02}, 1.0),
            ("CG +2 % chord", {"mass.cg_chord_fraction": x + 0.02}, 1.0),
            ("controls x0.8", {}, 0.8),
            ("controls x1.2", {}, 1.2)]


def normalised_plant(af, scale: float = 1.0) -> ct.StateSpace:
    """The design plant of ``af`` re-trimmed and re-linearised, its controls scaled by ``scale``, normalised."""
    from sitl.analysis.linearize import linearize
    from sitl.plant import FlightModel

    from . import design_plant as dp
    from . import normalise as nm
    from . import weights as wt

    lm = linearize(af, FlightModel(af))
    G = dp.inner_loop_plant(lm, af)
    if scale != 1.0:
        n_u = sum(not u.startswith("w_gust_") for u in G.input_labels)  # the law's inputs, then the gusts
        B, D = G.B.copy(), G.D.copy()
        B[:, :n_u] *= scale
        D[:, :n_u] *= scale
        G = ct.ss(G.A, B, G.C, D, inputs=list(G.input_labels), outputs=list(G.output_labels),
                  states=list(G.state_labels))
    Gn, _, _ = nm.normalise(G, *wt.normalisation_maxima(af.name))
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
        m = p.shape[1]
        inv = np.linalg.inv(np.eye(m) - k @ p)
        H = np.vstack([p, np.eye(m)]) @ inv @ np.hstack([-k, np.eye(m)])
        worst = max(worst, float(np.linalg.svd(H, compute_uv=False)[0]))
    return 1.0 / worst


def evaluate_case(base_af, name: str, overrides: dict, scale: float, K, controls: list[str], outputs: list[str],
                  omega: np.ndarray) -> dict:
    """One case (a picklable task): its row and the sampled plant's frequency response (``"P"``)."""
    from autopilot.interface.airframe import AirframeError, with_aero, with_overrides

    from . import discretise as dz
    from . import margins as mg
    from . import robustness as rb

    t0 = time.perf_counter()
    try:
        af = with_aero(with_overrides(base_af, overrides), base_af.aero_model) if overrides else base_af
        Gn = normalised_plant(af, scale)
    except (RuntimeError, AirframeError) as exc:  # no trim at this operating point: a finding, not a crash
        return {"case": name, "spectral_radius": float("nan"), "stable": False, "disk_margin_input": float("nan"),
                "disk_margin_output": float("nan"), "seconds": round(time.perf_counter() - t0, 1), "P": None,
                "K_response": None, "error": str(exc)}
    Ga = mg.actuated_plant(Gn, controls)
    rho = dz.closed_loop_spectral_radius(rb._sub(Ga, outputs, controls), K)
    lmg = mg.loop_margins(Gn, K, controls, outputs, omega=omega)
    g, k = mg.sampled_loop(Gn, K, controls, outputs)
    return {"case": name, "spectral_radius": float(rho), "stable": bool(rho < 1.0),
            "disk_margin_input": float(lmg.input.alpha), "disk_margin_output": float(lmg.output.alpha),
            "seconds": round(time.perf_counter() - t0, 1), "P": rb.freqresp(g, omega),
            "K_response": rb.freqresp(k, omega) if name == "nominal" else None, "error": None}


def envelope_margins(base_af, K, controls: list[str], outputs: list[str], mapper=map, n_omega: int = 150) -> list[dict]:
    """Rows of every case of :func:`cases` (see the module docstring), the nu-gap against the nominal case
    and b(P, K) of the nominal loop; ``mapper(fn, *iterables)`` runs the cases (builtin ``map`` semantics)."""
    from . import margins as mg

    omega = mg.default_grid(K.dt, n_omega)
    cs = cases(base_af)
    n = len(cs)
    rows = list(mapper(evaluate_case, [base_af] * n, [c[0] for c in cs], [c[1] for c in cs], [c[2] for c in cs],
                       [K] * n, [controls] * n, [outputs] * n, [omega] * n))
    nominal = rows[0]
    if nominal["P"] is None:
        raise RuntimeError(f"the nominal {base_af.name} does not trim: {nominal['error']}")
    b = stability_margin_b(nominal["P"], -nominal["K_response"])  # the law's u = K e, e = r - y: u = -K y
    out = []
    for r in rows:
        gap = float(nu_gap(nominal["P"], r["P"])) if r["P"] is not None else float("nan")
        out.append({k: v for k, v in r.items() if k not in ("P", "K_response")}
                   | {"nu_gap_pointwise": gap, "b_PK_nominal": float(b)})
    return out
