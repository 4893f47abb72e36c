"""Lattice artefacts of sitl/models/vlm.py that once moved the flight model: the grown wake core and the mesh.

- The growing core of the trailing legs (``wake_core_growth``) must not cut the sidewash a fin feels in
  roll: one hale10 aircraft with tails against AeroSandbox's VortexLatticeMethod on identical flat-plate
  geometry (independent implementation, no wake core), lateral derivatives within 5 %.
- The trimmed formation's pitching moment must not depend on the lattice: the default lattice against a
  fine one at the same state (trim of the default model), |dC_m| < 0.002, for hale10 and demo3.
"""

import math

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe, with_aero, with_overrides
from sitl.analysis.trim import trim
from sitl.jobs.bench import formation_variant
from sitl.models import vlm
from sitl.models.aerodynamics import FormationAero, PanelCounts, aircraft_surfaces
from sitl.plant import FlightModel

V, ALPHA = 30.0, math.radians(5.0)
STEP_BETA, STEP_RATE = math.radians(1.0), 0.01  # beta (rad) and nondimensional rate (p b / 2V) steps
LATERAL = ("CYb", "Clb", "Cnb", "CYp", "Clp", "Cnp", "CYr", "Clr", "Cnr")
# single aircraft: both wing halves are formation tips (sine spacing to the tip); 16 strips per half put
# a 1 m strip under the fin, where C_Yp (fin sidewash in roll) depends on the discrete legs
SINGLE_COUNTS = PanelCounts(wing_span_half=16, wing_chord=4, htail_span_half=8, htail_chord=4, vtail_span=8,
                            vtail_chord=4)
FINE = PanelCounts(wing_span_half=8, wing_chord=6, htail_span_half=6, htail_chord=4, vtail_span=6, vtail_chord=4)


def _single_aircraft():
    """One hale10 aircraft, flat plates (zero-lift angle 0: AeroSandbox meshes the real plates)."""
    af = with_aero(with_overrides(formation_variant(load_airframe("hale10"), 1), {"wing.zero_lift_angle_deg": 0.0}),
                   "linear")  # flat plates, as AeroSandbox meshes them
    return af, aircraft_surfaces(af, 0, 0.0, SINGLE_COUNTS)


def _coefficients(F, M, alpha, qS, b, c):
    return {"CL": (F[0] * math.sin(alpha) - F[2] * math.cos(alpha)) / qS, "CY": F[1] / qS,
            "Cl": M[0] / (qS * b), "Cm": M[1] / (qS * c), "Cn": M[2] / (qS * b)}


def _lateral_derivatives(fn, b):
    """Central differences of fn(beta=, p=, r=) (rates in rad/s) -> dict of coefficients."""
    w = STEP_RATE * 2.0 * V / b
    out = {}
    for name, key, h, scale in (("b", "beta", STEP_BETA, STEP_BETA), ("p", "p", w, STEP_RATE),
                                ("r", "r", w, STEP_RATE)):
        cp, cm = fn(**{key: h}), fn(**{key: -h})
        for k in ("CY", "Cl", "Cn"):
            out[k + name] = (cp[k] - cm[k]) / (2.0 * scale)
    return out


def _ours(lat, af, beta=0.0, p=0.0, q=0.0, r=0.0):
    rho = 1.0
    v = V * np.array([[math.cos(ALPHA) * math.cos(beta), math.sin(beta), math.sin(ALPHA) * math.cos(beta)]])
    res = vlm.evaluate(lat, v, np.array([[p, q, r]]), None, None, rho)
    qS = 0.5 * rho * V * V * af.wing.span_m * af.wing.chord_m
    return _coefficients(res.force_body[0], res.moment_body[0], ALPHA, qS, af.wing.span_m, af.wing.chord_m)


def _asb_airplane(asb, surfaces, af):
    def geometry_axes(p):  # body (x fwd, z down) -> AeroSandbox geometry axes (x aft, z up)
        return [-float(p[0]), float(p[1]), -float(p[2])]

    wings = [asb.Wing(name=s.name, symmetric=False, xsecs=[
        asb.WingXSec(xyz_le=geometry_axes(s.root_le), chord=s.root_chord, airfoil=asb.Airfoil("naca0012")),
        asb.WingXSec(xyz_le=geometry_axes(s.tip_le), chord=s.tip_chord, airfoil=asb.Airfoil("naca0012"))])
        for s in surfaces]
    return asb.Airplane(wings=wings, xyz_ref=[0.0, 0.0, 0.0], s_ref=af.wing.span_m * af.wing.chord_m,
                        b_ref=af.wing.span_m, c_ref=af.wing.chord_m)


def _asb(asb, airplane, beta=0.0, p=0.0, q=0.0, r=0.0):
    import aerosandbox.numpy as anp

    op = asb.OperatingPoint(atmosphere=asb.Atmosphere(altitude=0.0), velocity=V, alpha=math.degrees(ALPHA),
                            beta=math.degrees(beta), p=p, q=q, r=r)
    # 48 cosine-spaced strips per wing half (its collocation at mid-panel converges slowly: C_L is 1 %
    # above the limit with 32, ours within 0.1 % with 16), uniform chordwise panels as ours
    out = asb.VortexLatticeMethod(airplane, op, spanwise_resolution=48, chordwise_resolution=4,
                                  spanwise_spacing_function=anp.cosspace,
                                  chordwise_spacing_function=anp.linspace).run()
    qS = 0.5 * float(op.atmosphere.density()) * V * V * airplane.s_ref
    return _coefficients(np.asarray(out["F_b"], float), np.asarray(out["M_b"], float), ALPHA, qS,
                         airplane.b_ref, airplane.c_ref)


@pytest.mark.slow
def test_single_aircraft_lateral_derivatives_against_aerosandbox():
    asb = pytest.importorskip("aerosandbox")
    af, surfaces = _single_aircraft()
    lat = vlm.Lattice([(s, 0) for s in surfaces], np.zeros((1, 3)), cd0=0.0)
    airplane = _asb_airplane(asb, surfaces, af)
    # same geometry: lift and pitching moment (tail arm, tail in the wing's downwash) first
    a, b = _ours(lat, af), _asb(asb, airplane)
    assert a["CL"] == pytest.approx(b["CL"], rel=0.02)
    assert a["Cm"] == pytest.approx(b["Cm"], rel=0.05)
    ours = _lateral_derivatives(lambda **k: _ours(lat, af, **k), af.wing.span_m)
    ref = _lateral_derivatives(lambda **k: _asb(asb, airplane, **k), af.wing.span_m)
    errors = {k: ours[k] / ref[k] - 1.0 for k in LATERAL}
    bad = {k: f"{100 * e:+.1f} % (ours {ours[k]:.5f}, AeroSandbox {ref[k]:.5f})"
           for k, e in errors.items() if abs(e) > 0.05}
    assert not bad, bad


def _formation_cm(aero, t):
    """C_m of the whole formation about its centre (all aircraft share the root's axes at trim)."""
    res = aero.evaluate(t.q, t.u, t.controls, t.rho_kg_m3)
    off = aero.offsets_m
    M = (res.moment_body + np.cross(off - off.mean(axis=0), res.force_body)).sum(axis=0)
    af = aero.airframe
    qS = 0.5 * t.rho_kg_m3 * t.airspeed_m_s ** 2 * af.n * aero.s_wing_m2
    return M[1] / (qS * af.wing.chord_m)


@pytest.mark.parametrize("name, aero", [
    ("hale10", "polar"), ("hale10", "linear"), ("demo3", "linear"),
    # demo3 with its SD7037 section: dC_m 0.00036 (0.0045 with the FX 63-137, which trimmed it at alpha_e
    # -5.5 deg near the bottom of its polar table, where the strip correction is large)
    ("demo3", "polar"),
])
@pytest.mark.slow
def test_trimmed_pitching_moment_is_mesh_converged(name, aero):
    af = with_aero(load_airframe(name), aero)
    model = FlightModel(af)
    t = trim(af, model)
    fine = FormationAero(af, model.formation, FINE, precompute=False)
    cm_default, cm_fine = _formation_cm(model.aero, t), _formation_cm(fine, t)
    assert abs(cm_default) < 1e-6  # trimmed
    assert abs(cm_fine - cm_default) < 0.002, (cm_default, cm_fine)
