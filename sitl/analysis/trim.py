"""Trim in straight, level, wings-level flight at the airframe's design point.

Trim condition: flat formation (all joint angles zero, the planar wing the paper finds optimal),
every aircraft at the same pitch theta = alpha (flight-path angle zero), root velocity
``V [cos alpha, 0, sin alpha]`` in body axes, all rates zero, rudders zero, the same thrust on every
engine. Equations: every generalized acceleration zero (root velocity and rates, both angles of every
joint: all joint moments balanced): 2 N + 4. Unknowns: alpha, the common thrust, and every elevator,
left and right flap: 3 N + 2. The roll joints are free, so each aircraft's lift must nearly equal its
weight and act near its CG; symmetric flaps alone leave that nearly singular (the joint roll balances
then almost fix the total lift), so both flaps of every aircraft are free and the system is
underdetermined. It is solved by Gauss-Newton with a central-difference Jacobian and minimum-norm steps
(limited to 20 deg, halved until the residual falls) from zero deflections at the alpha where lift balances weight: the trim closest to the undeflected
formation. Tolerance: every acceleration below 1e-12 (g or rad/s^2); required weight residual 1e-8.
At most 400 iterations (was 80): the nearly singular roll-joint direction makes the convergence slow
and uneven (the backtracking accepts any decrease); demo3's nominal trim takes 59, its envelope points
88-199 (V +1.198 m/s: largest acceleration still 0.11 after 80). A trim that converged within 80 is the
same to the bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.atmosphere import density_kg_m3
from autopilot.interface.channels import ELEVATOR, FLAP_L, FLAP_R, THRUST, control_index
from sitl.plant import FlightModel


@dataclass
class TrimResult:
    """Trimmed operating point (SI) and performance figures."""

    airframe: str
    altitude_m: float
    airspeed_m_s: float
    rho_kg_m3: float
    alpha_rad: float
    pitch_rad: np.ndarray
    elevator_rad: np.ndarray
    flap_rad: np.ndarray
    aileron_rad: np.ndarray
    thrust_n: np.ndarray
    q: np.ndarray
    u: np.ndarray
    controls: np.ndarray
    lift_coefficient: float
    drag_coefficient: float
    lift_to_drag: float
    power_required_w: float
    weight_residual: float
    max_udot: np.ndarray
    strip_cl_max: float
    near_stall_strips: int
    iterations: int
    aero_model: str = "linear"
    max_cl_over_clmax: float = float("nan")
    """largest wing-strip c_l / c_l,max (the section's: the polar's, or the airframe's for 'linear')"""
    max_cl_over_clmax_aircraft: int = 0
    """1-based aircraft of that strip"""
    max_cl_over_clmax_y_m: float = float("nan")
    """span station of that strip, m right of the formation centre (reference geometry)"""
    profile_drag_coefficient: float = float("nan")
    """(drag - induced drag) / (q S): the lattice's profile drag, to compare with the airframe's C_D0"""

    def as_dict(self) -> dict:
        """JSON-ready summary in the units of the trim table (degrees at the edge)."""
        return {
            "airframe": self.airframe, "altitude_m": self.altitude_m, "airspeed_m_s": self.airspeed_m_s,
            "rho_kg_m3": self.rho_kg_m3, "alpha_deg": float(np.degrees(self.alpha_rad)),
            "pitch_deg": np.degrees(self.pitch_rad).tolist(), "elevator_deg": np.degrees(self.elevator_rad).tolist(),
            "flap_deg": np.degrees(self.flap_rad).tolist(),
            "aileron_deg": np.degrees(self.aileron_rad).tolist(), "thrust_n": self.thrust_n.tolist(),
            "CL": self.lift_coefficient, "CD": self.drag_coefficient, "L_over_D": self.lift_to_drag,
            "power_required_w": self.power_required_w, "weight_residual": self.weight_residual,
            "strip_cl_max": self.strip_cl_max, "near_stall_strips": self.near_stall_strips,
            "iterations": self.iterations, "aero_model": self.aero_model,
            "max_cl_over_clmax": self.max_cl_over_clmax,
            "max_cl_over_clmax_aircraft": self.max_cl_over_clmax_aircraft,
            "max_cl_over_clmax_y_m": self.max_cl_over_clmax_y_m,
            "profile_drag_coefficient": self.profile_drag_coefficient,
        }


def _state(model: FlightModel, alpha: float, V: float, h: float):
    q, u = model.formation.reference_state(position_ned_m=(0.0, 0.0, -h), euler_rad=(0.0, alpha, 0.0),
                                           velocity_body_m_s=(V * np.cos(alpha), 0.0, V * np.sin(alpha)))
    return q, u


def _controls(n: int, elevator, flap_left, flap_right, thrust) -> np.ndarray:
    c = np.zeros(5 * n)
    for k in range(n):
        c[control_index(k, ELEVATOR)] = elevator[k]
        c[control_index(k, FLAP_L)] = flap_left[k]
        c[control_index(k, FLAP_R)] = flap_right[k]
        c[control_index(k, THRUST)] = thrust
    return c


def trim(af: Airframe, model: FlightModel | None = None, altitude_m: float | None = None,
         airspeed_m_s: float | None = None, tol: float = 1e-12, max_iter: int = 400) -> TrimResult:
    """Trim the formation in straight level flight (defaults: the airframe's design point)."""
    model = model or FlightModel(af)
    n = af.n
    h = af.design_point.altitude_m if altitude_m is None else altitude_m
    V = af.design_point.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
    rho = density_kg_m3(h)
    g = model.g_m_s2
    W = af.mass.mass_kg * n * g
    thrust_unit = W / n / 100.0  # thrust unknown in units of 1 % of an aircraft's weight (scaling)
    n_z = 2 + 3 * n

    def unpack(z):
        return z[0], z[1] * thrust_unit, z[2:2 + n], z[2 + n:2 + 2 * n], z[2 + 2 * n:]

    scale = np.ones(model.formation.n_u)
    scale[0:3] = g  # translational accelerations in units of g; angular ones in rad/s^2

    def residual(z):
        alpha, thrust, elev, fl, fr = unpack(z)
        q, u = _state(model, alpha, V, h)
        return model.accelerations(q, u, _controls(n, elev, fl, fr, thrust), rho_kg_m3=rho) / scale

    z = np.zeros(n_z)
    z[1] = 100.0 / 90.0  # D/W ~ 1/90 per aircraft (HALE class L/D)
    # start: the alpha at which the undeflected formation's root w-acceleration vanishes (secant)
    a0, a1 = 0.0, np.radians(3.0)
    for _ in range(6):
        z[0] = a0
        w0 = residual(z)[2]
        z[0] = a1
        w1 = residual(z)[2]
        a0, a1 = a1, a1 - w1 * (a1 - a0) / (w1 - w0)
        if abs(a1 - a0) < 1e-6:
            break
    z[0] = a1
    it = 0
    for it in range(1, max_iter + 1):
        r = residual(z)
        J = np.empty((r.size, n_z))
        for j in range(n_z):
            zp, zm = z.copy(), z.copy()
            zp[j] += 1e-6
            zm[j] -= 1e-6
            J[:, j] = (residual(zp) - residual(zm)) / 2e-6
        # minimum-norm Gauss-Newton step (underdetermined: the trim closest to the start), limited
        step = np.linalg.lstsq(J, -r, rcond=1e-10)[0]
        step *= min(1.0, np.radians(20.0) / max(np.max(np.abs(step)), 1e-300))
        norm0 = np.linalg.norm(r)
        for _ in range(30):  # backtracking: accept the first step that reduces the residual
            r_new = residual(z + step)
            if np.linalg.norm(r_new) < norm0:
                break
            step = 0.5 * step
        z = z + step
        if np.max(np.abs(r_new)) < tol:
            break
    else:
        raise RuntimeError(f"trim of {af.name} did not converge in {max_iter} iterations "
                           f"(largest acceleration {np.max(np.abs(residual(z))):.3g})")
    alpha, thrust, elev, fl, fr = unpack(z)
    flap = 0.5 * (fl + fr)
    q, u = _state(model, alpha, V, h)
    controls = _controls(n, elev, fl, fr, thrust)
    udot = residual(z) * scale
    force, torque, res = model.loads(q, u, controls, rho_kg_m3=rho)
    aero_total = res.force_body.sum(axis=0)  # all aircraft share the root's axes at trim
    ca, sa = np.cos(alpha), np.sin(alpha)
    lift = -(aero_total[2] * ca - aero_total[0] * sa)
    drag = -(aero_total[0] * ca + aero_total[2] * sa)
    qS = 0.5 * rho * V * V * model.aero.s_wing_m2 * n
    m_total = af.mass.mass_kg * n
    weight_residual = float(np.linalg.norm(m_total * udot[0:3]) / W)
    ind = res.force_induced_body.sum(axis=0)
    profile = drag + (ind[0] * ca + ind[2] * sa)
    margin = stall_margin(model, res.strip_cl)
    return TrimResult(
        airframe=af.name, altitude_m=h, airspeed_m_s=V, rho_kg_m3=float(rho), alpha_rad=float(alpha),
        pitch_rad=np.full(n, alpha), elevator_rad=np.asarray(elev), flap_rad=np.asarray(flap),
        aileron_rad=np.asarray(fr - fl),
        thrust_n=np.full(n, thrust), q=q, u=u, controls=controls, lift_coefficient=float(lift / qS),
        drag_coefficient=float(drag / qS), lift_to_drag=float(lift / drag), power_required_w=float(thrust * n * V),
        weight_residual=weight_residual, max_udot=udot, strip_cl_max=float(res.strip_cl.max()),
        near_stall_strips=int(res.near_stall.sum()), iterations=it, aero_model=af.aero_model,
        max_cl_over_clmax=margin["max_cl_over_clmax"], max_cl_over_clmax_aircraft=margin["aircraft"],
        max_cl_over_clmax_y_m=margin["y_m"], profile_drag_coefficient=float(profile / qS))


def stall_margin(model: FlightModel, strip_cl: np.ndarray) -> dict:
    """Largest wing-strip c_l / c_l,max, its 1-based aircraft and span station (m right of the centre)."""
    from sitl.models.stall import StallMargins

    sm = StallMargins(model.aero.lattice)
    ratio = sm.ratio(strip_cl)
    i = int(np.argmax(ratio))
    return {"max_cl_over_clmax": float(ratio[i]), "aircraft": int(sm.owner[i]) + 1, "y_m": float(sm.y_m[i])}


def format_trim_table(t: TrimResult) -> str:
    """The trim table: pitch, elevator, flap and thrust per aircraft, then C_L, L/D, power."""
    lines = [f"trim of {t.airframe} at {t.altitude_m:.0f} m, {t.airspeed_m_s:.2f} m/s (rho {t.rho_kg_m3:.5f} kg/m^3)",
             f"{'aircraft':>8} {'pitch_deg':>10} {'elevator_deg':>13} {'flap_deg':>9} {'aileron_deg':>12} {'thrust_N':>9}"]
    for k in range(t.pitch_rad.size):
        lines.append(f"{k + 1:>8} {np.degrees(t.pitch_rad[k]):>10.4f} {np.degrees(t.elevator_rad[k]):>13.4f} "
                     f"{np.degrees(t.flap_rad[k]):>9.4f} {np.degrees(t.aileron_rad[k]):>12.4f} {t.thrust_n[k]:>9.3f}")
    lines += [f"alpha {np.degrees(t.alpha_rad):.4f} deg   C_L {t.lift_coefficient:.4f}   C_D {t.drag_coefficient:.5f}"
              f"   L/D {t.lift_to_drag:.2f}   power required {t.power_required_w / 1000:.3f} kW",
              f"largest strip c_l {t.strip_cl_max:.3f} ({t.near_stall_strips} strips above 0.9 c_l,max); "
              f"largest c_l/c_l,max {t.max_cl_over_clmax:.3f} on AC{t.max_cl_over_clmax_aircraft} at "
              f"y = {t.max_cl_over_clmax_y_m:+.1f} m",
              f"aerodynamic model {t.aero_model}: profile drag C_D,p {t.profile_drag_coefficient:.5f}   "
              f"weight residual {t.weight_residual:.2e}   Newton iterations {t.iterations}"]
    return "\n".join(lines)
