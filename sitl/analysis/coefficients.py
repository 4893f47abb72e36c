"""``mba aero``: total and per-aircraft aerodynamic coefficients at a rigid operating point.

Operating point: the rigid formation (joint angles zero) at the airframe's design altitude and speed,
angle of attack alpha and sideslip beta, zero rates and controls. Coefficients: force coefficients on
the wing area (per aircraft S, total N S), C_L and C_D in wind axes, C_Y along body y; moments in body
axes about each aircraft's CG (per aircraft) or the formation's mean CG (total), C_l and C_n on the span
(b per aircraft, N b total), C_m on the chord.
"""

from __future__ import annotations

import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.atmosphere import density_kg_m3
from sitl.plant import FlightModel


def rigid_coefficients(af: Airframe, alpha_rad: float, beta_rad: float = 0.0, model: FlightModel | None = None) -> dict:
    model = model or FlightModel(af)
    f = model.formation
    V = af.design_point.airspeed_m_s
    h = af.design_point.altitude_m
    rho = float(density_kg_m3(h))
    v_body = V * np.array([np.cos(alpha_rad) * np.cos(beta_rad), np.sin(beta_rad), np.sin(alpha_rad) * np.cos(beta_rad)])
    q, u = f.reference_state(position_ned_m=(0, 0, -h), velocity_body_m_s=v_body)
    res = model.aero.evaluate(q, u, np.zeros(5 * af.n), rho)
    qbar = 0.5 * rho * V * V
    S, b, c = model.aero.s_wing_m2, af.wing.span_m, af.wing.chord_m
    ca, sa, cb, sb = np.cos(alpha_rad), np.sin(alpha_rad), np.cos(beta_rad), np.sin(beta_rad)
    drag_dir = -v_body / V
    lift_dir = np.array([sa, 0.0, -ca])

    def coeffs(F, M, s_ref, b_ref):
        return {"CL": float(F @ lift_dir / (qbar * s_ref)), "CD": float(F @ drag_dir / (qbar * s_ref)),
                "CY": float(F[1] / (qbar * s_ref)), "Cl": float(M[0] / (qbar * s_ref * b_ref)),
                "Cm": float(M[1] / (qbar * s_ref * c)), "Cn": float(M[2] / (qbar * s_ref * b_ref))}

    pos = model.aero.offsets_m
    centre = pos.mean(axis=0)
    M_tot = res.moment_body.sum(axis=0) + np.cross(pos - centre, res.force_body).sum(axis=0)
    total = coeffs(res.force_body.sum(axis=0), M_tot, S * af.n, b * af.n)
    total["L_over_D"] = total["CL"] / total["CD"]
    per = [dict(aircraft=k + 1, **coeffs(res.force_body[k], res.moment_body[k], S, b)) for k in range(af.n)]
    from sitl.analysis.trim import stall_margin

    margin = stall_margin(model, res.strip_cl)
    return {"airframe": af.name, "aero_model": af.aero_model, "alpha_deg": float(np.degrees(alpha_rad)),
            "beta_deg": float(np.degrees(beta_rad)), "airspeed_m_s": V, "altitude_m": h, "rho_kg_m3": rho,
            "panels": model.aero.n_panels, "CL": total["CL"], "CD": total["CD"], "Cm": total["Cm"],
            "total": total, "per_aircraft": per, "strip_cl_max": float(res.strip_cl.max()),
            "near_stall_strips": int(res.near_stall.sum()), "max_cl_over_clmax": margin["max_cl_over_clmax"],
            "max_cl_over_clmax_aircraft": margin["aircraft"], "max_cl_over_clmax_y_m": margin["y_m"]}


def format_coefficients(r: dict) -> str:
    keys = ["CL", "CD", "CY", "Cl", "Cm", "Cn"]
    lines = [f"{r['airframe']}: alpha {r['alpha_deg']:.2f} deg, beta {r['beta_deg']:.2f} deg, "
             f"{r['airspeed_m_s']:.2f} m/s at {r['altitude_m']:.0f} m, {r['panels']} panels",
             f"{'':>9}" + "".join(f"{k:>10}" for k in keys)]
    lines.append(f"{'total':>9}" + "".join(f"{r['total'][k]:>10.5f}" for k in keys) + f"   L/D {r['total']['L_over_D']:.2f}")
    for p in r["per_aircraft"]:
        lines.append(f"{'AC' + str(p['aircraft']):>9}" + "".join(f"{p[k]:>10.5f}" for k in keys))
    lines.append(f"largest strip c_l {r['strip_cl_max']:.3f}, {r['near_stall_strips']} strips above 0.9 c_l,max; "
                 f"largest c_l/c_l,max {r['max_cl_over_clmax']:.3f} (AC{r['max_cl_over_clmax_aircraft']}, "
                 f"y = {r['max_cl_over_clmax_y_m']:+.1f} m); aerodynamic model {r['aero_model']}")
    return "\n".join(lines)
