"""Section polars in the lattice: the table against NeuralFoil, the strip correction against an
independent nonlinear lifting line on the same polar, exact reduction to the linear lattice, profile drag,
and the trim stall margin of the shipped airframes."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize as so

from autopilot.interface.airframe import AirframeError, load_airframe, with_aero
from autopilot.interface.polar import PolarError, SectionPolar, load_polar, pchip, pchip_slopes, polars_dir
from sitl.analysis.trim import trim
import sitl.models.vlm as vlm
from sitl.plant import FlightModel

POLAR = "fx63137_re669k.csv"


def nonlinear_lifting_line(cl_of_alpha, span_m, chord_m, alpha_rad, n=80):
    """Prandtl's lifting line with a nonlinear section: horseshoes between cosine-spaced stations, control
    points midway; c_l(alpha - alpha_i) = 2 Gamma / (V c) solved by Newton (fsolve), V = 1. Returns
    C_L, the section c_l and the effective angles of attack."""
    th = np.linspace(0.0, math.pi, n + 1)
    yb = -0.5 * span_m * np.cos(th)
    yc = 0.5 * (yb[:-1] + yb[1:])
    # downwash (positive down) at yc of unit trailing-vortex pairs: w = Gamma/(4 pi) (1/(y - y_a) - 1/(y - y_b))
    D = (1.0 / (yc[:, None] - yb[None, :-1]) - 1.0 / (yc[:, None] - yb[None, 1:])) / (4.0 * math.pi)

    def alpha_eff(G):
        return alpha_rad - D @ G

    def residual(G):
        return cl_of_alpha(alpha_eff(G)) - 2.0 * G / chord_m

    G0 = 0.5 * chord_m * cl_of_alpha(alpha_rad) * np.sqrt(np.clip(1.0 - (2.0 * yc / span_m) ** 2, 0.05, 1.0))
    G = so.fsolve(residual, G0, xtol=1e-12)
    assert np.max(np.abs(residual(G))) < 1e-8
    return float(np.sum(G * np.diff(yb)) * 2.0 / (span_m * chord_m)), 2.0 * G / chord_m, alpha_eff(G)


def wing_lattice(polar, span_m=67.0, chord_m=1.0, n_span=60, zero_lift_deg=-8.0):
    s = vlm.LiftingSurface((0.0, -span_m / 2, 0.0), (0.0, span_m / 2, 0.0), chord_m, chord_m, n_chord=2,
                           n_span=n_span, spacing="cosine", zero_lift_angle=math.radians(zero_lift_deg), polar=polar)
    return vlm.Lattice([(s, 0)], np.zeros((1, 3)), cd0=0.0)


def lift_coefficient(lat, alpha_rad, span_m=67.0, chord_m=1.0):
    v = np.array([[math.cos(alpha_rad), 0.0, math.sin(alpha_rad)]])
    r = vlm.evaluate(lat, v, np.zeros((1, 3)), None, None, 2.0)  # q = 1 Pa
    lift = -r.force_body[0, 2] * math.cos(alpha_rad) + r.force_body[0, 0] * math.sin(alpha_rad)
    drag = r.force_body[0, 0] * -math.cos(alpha_rad) - r.force_body[0, 2] * math.sin(alpha_rad)
    return lift / (span_m * chord_m), drag / (span_m * chord_m), r


ROOT = Path(__file__).resolve().parents[2]
TABLES = sorted(f.name for f in (ROOT / "params/polars").glob("*.csv"))


def _coordinates(table: str) -> np.ndarray:
    """The Selig coordinates the table was made from: the --airfoil of the command in its header."""
    cmd = next(line for line in (ROOT / "params/polars" / table).read_text().splitlines()
               if line.startswith("# command:"))
    dat = ROOT / re.search(r"--airfoil (\S+)", cmd).group(1)
    return np.array([[float(x) for x in line.split()] for line in dat.read_text().splitlines()[1:]
                     if len(line.split()) == 2])


def _thin_airfoil_zero_lift_angle(coords: np.ndarray) -> float:
    """Inviscid thin-airfoil theory on the section's mean line (half-sum of the surfaces):
    alpha_L0 = -(1/pi) int_0^pi dz_c/dx (cos theta - 1) dtheta, x = (1 - cos theta) / 2."""
    i = int(np.argmin(coords[:, 0]))
    upper, lower = coords[:i + 1][::-1], coords[i:]
    th = np.linspace(0.0, math.pi, 4001)
    x = 0.5 * (1.0 - np.cos(th))
    zc = 0.5 * (np.interp(x, upper[:, 0], upper[:, 1]) + np.interp(x, lower[:, 0], lower[:, 1]))
    dz_dx = np.gradient(zc, th)[1:-1] / (0.5 * np.sin(th[1:-1]))
    return float(-np.trapezoid(dz_dx * (np.cos(th[1:-1]) - 1.0), th[1:-1]) / math.pi)


@pytest.mark.parametrize("table", TABLES)
def test_committed_table_is_what_neuralfoil_gives(table):
    nf = pytest.importorskip("neuralfoil")
    p = load_polar(table)
    alpha = np.degrees(p.alpha_rad[::8])
    r = nf.get_aero_from_coordinates(coordinates=_coordinates(table), alpha=alpha, Re=p.reynolds, n_crit=9.0,
                                     model_size="xlarge")
    np.testing.assert_allclose(p.cl[::8], r["CL"], atol=2e-6)
    np.testing.assert_allclose(p.cd[::8], r["CD"], rtol=1e-4)


@pytest.mark.parametrize("table", TABLES)
def test_zero_lift_angle_is_the_thin_airfoil_one_less_the_boundary_layer_decambering(table):
    """Thin-airfoil theory on the committed coordinates (independent of NeuralFoil) gives the inviscid
    zero-lift angle (SD7037 -3.26 deg, FX 63-137 -9.44 deg); the viscous polar's lies above it, by at most
    2.5 deg (the boundary layer's decambering; seen 0.14 deg for the SD7037, 1.8-2.3 deg for the aft-loaded
    FX 63-137)."""
    p = load_polar(table)
    a_thin = _thin_airfoil_zero_lift_angle(_coordinates(table))
    assert a_thin < p.zero_lift_angle_rad < a_thin + math.radians(2.5), (math.degrees(a_thin),
                                                                          math.degrees(p.zero_lift_angle_rad))


@pytest.mark.parametrize("source", ["tables", "random"])
def test_the_monotone_cubic_is_scipys_pchip(source):
    """pchip / pchip_slopes (coded so that no process imports scipy.interpolate) against
    scipy.interpolate.PchipInterpolator: the committed polar tables, and random data with extrema, flat runs
    and uneven spacing; values between the nodes and the node slopes."""
    from scipy.interpolate import PchipInterpolator

    rng = np.random.default_rng(3)
    if source == "tables":
        cases = [(p.alpha_rad, c) for f in sorted(polars_dir().glob("*.csv")) for p in [load_polar(f)]
                 for c in (p.cl, p.cd, p.cm_c4)]
    else:
        cases = []
        for n in (2, 3, 4, 7, 30):
            x = np.cumsum(rng.uniform(0.1, 2.0, n))
            y = rng.normal(size=n)
            y[n // 2:n // 2 + 2] = y[n // 2]  # a flat run
            cases.append((x, y))
    assert cases
    for x, y in cases:
        ref = PchipInterpolator(x, y)
        xq = np.linspace(x[0], x[-1], 7 * x.size + 1)
        np.testing.assert_allclose(pchip(x, y, xq), ref(xq), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pchip_slopes(x, y), ref.derivative()(x), rtol=1e-12, atol=1e-12)


def test_polar_figures_are_those_of_a_cambered_high_lift_section():
    p = load_polar(POLAR)
    assert 1.5 < p.cl_max < 2.1 and 10.0 < math.degrees(p.alpha_cl_max_rad) < 18.0
    assert -9.0 < math.degrees(p.zero_lift_angle_rad) < -6.0
    assert 5.5 < p.lift_slope_per_rad < 7.5
    assert p.cm0 < -0.1


def test_demo3_wing_figures_are_those_of_its_polar():
    """demo3's [wing] zero-lift angle, c_l,max and cd0 (the lattice's own section and the linear model) are
    read off its [airfoil] polar (the file says so); the design c_l sits in the polar's drag bucket, on the
    linear part of the lift curve, well above the table's first row (the FX 63-137 it replaced trimmed at
    -5.5 deg section angle, 0.5 deg above its first row, at 1.8 x its minimum drag)."""
    af = load_airframe("demo3")
    p = af.airfoil.polar()
    assert af.wing.zero_lift_angle_deg == pytest.approx(math.degrees(p.zero_lift_angle_rad), abs=0.05)
    assert af.wing.cl_max == pytest.approx(p.cl_max, abs=0.01)
    cl = af.design_point.lift_coefficient
    assert af.wing.cd0 == pytest.approx(p.drag_at_lift(cl), rel=0.01)
    assert p.drag_at_lift(cl) < 1.1 * p.cd.min()
    i = int(np.argmax(p.cl))
    alpha_design = float(np.interp(cl, p.cl[:i + 1], p.alpha_rad[:i + 1]))
    assert alpha_design > p.alpha_rad[0] + math.radians(2.5)


@pytest.mark.parametrize("bad, reason", [
    ("alpha_deg,cl,cd,cm_c4,confidence\n0,0.1,0.01,-0.1,1\n1,x,0.01,-0.1,1\n", ":3: not a row of numbers"),
    ("alpha,cl\n0,0.1\n", ":1: expected the columns"),
    ("alpha_deg,cl,cd,cm_c4,confidence\n" + "".join(f"{a},0.1,0.01,-0.1,1\n" for a in (0, 1, 3, 4)), "uniform grid"),
])
def test_a_bad_polar_table_is_refused_with_file_and_line(tmp_path, bad, reason):
    f = tmp_path / "bad.csv"
    f.write_text(bad)
    with pytest.raises(PolarError, match=reason):
        load_polar(f)


def test_polar_lattice_matches_a_nonlinear_lifting_line_through_stall():
    """High aspect ratio (67, the formation's), where lifting-line theory holds: C_L within 5 % from 0 deg
    to c_l,max (seen: within 1.6 %), then C_L falls past the stall as the lifting line's does."""
    p = load_polar(POLAR)
    lat = wing_lattice(p)
    a_stall = p.alpha_cl_max_rad
    alphas = np.radians(np.arange(0.0, math.degrees(a_stall) + 0.1, 2.0))
    for a in alphas:
        CL, _, _ = lift_coefficient(lat, a)
        CL_llt, _, _ = nonlinear_lifting_line(p.lift_coefficient, 67.0, 1.0, a)
        assert CL == pytest.approx(CL_llt, rel=0.05), math.degrees(a)
    CL_peak = max(lift_coefficient(lat, a_stall + math.radians(d))[0] for d in (0.0, 1.0, 2.0))
    CL_post, _, _ = lift_coefficient(lat, a_stall + math.radians(6.0))
    llt_peak = max(nonlinear_lifting_line(p.lift_coefficient, 67.0, 1.0, a_stall + math.radians(d))[0]
                   for d in (0.0, 1.0, 2.0))
    llt_post = nonlinear_lifting_line(p.lift_coefficient, 67.0, 1.0, a_stall + math.radians(6.0))[0]
    assert CL_post < CL_peak and llt_post < llt_peak
    assert CL_post / CL_peak == pytest.approx(llt_post / llt_peak, abs=0.02)
    # the linear lattice knows no stall
    assert lift_coefficient(wing_lattice(None), a_stall + math.radians(6.0))[0] > 1.15 * CL_post


def test_a_thin_airfoil_polar_leaves_the_linear_lattice_unchanged():
    """A polar that is exactly the lattice's own section (2 pi, same alpha_0) needs no correction."""
    a = np.radians(np.arange(-10.0, 30.5, 0.5))
    a0 = math.radians(-8.0)
    thin = SectionPolar("thin", 1e6, "2 pi (alpha - alpha_0)", a, 2.0 * math.pi * (a - a0), np.full(a.size, 1e-9),
                        np.zeros(a.size))
    for alpha in np.radians([-2.0, 3.0, 9.0]):
        CL_p, _, rp = lift_coefficient(wing_lattice(thin, span_m=20.0, n_span=30), alpha, span_m=20.0)
        CL_l, _, rl = lift_coefficient(wing_lattice(None, span_m=20.0, n_span=30), alpha, span_m=20.0)
        assert CL_p == pytest.approx(CL_l, rel=1e-9)
        np.testing.assert_allclose(rp.strip_cl, rl.strip_cl, rtol=1e-9)


def test_profile_drag_is_the_polar_drag_at_the_lifting_line_angles():
    """Drag minus induced drag equals the integral of c_d(alpha_e) from the lifting line (same polar)."""
    p = load_polar(POLAR)
    span, alpha = 67.0, math.radians(4.0)
    lat = wing_lattice(p)
    _, D, r = lift_coefficient(lat, alpha)
    D_ind = -(r.force_induced_body[0, 0] * math.cos(alpha) + r.force_induced_body[0, 2] * math.sin(alpha)) / span
    _, _, ae = nonlinear_lifting_line(p.lift_coefficient, span, 1.0, alpha)
    th = np.linspace(0.0, math.pi, 81)
    dy = np.diff(-0.5 * span * np.cos(th))
    cd_llt = float(np.sum(p.drag_coefficient(ae) * dy) / span)
    assert D - D_ind == pytest.approx(cd_llt, rel=0.03)


@pytest.mark.parametrize("name", ["hale10", "demo3"])
def test_trim_keeps_every_strip_below_ninety_percent_of_cl_max(name):
    af = load_airframe(name)
    assert af.aero_model == "polar"
    t = trim(af)
    d = t.as_dict()
    assert d["max_cl_over_clmax"] <= 0.9
    assert d["max_cl_over_clmax_aircraft"] in range(1, af.n + 1)
    # independent: lift / (q S) of the formation is the weight's share
    m = FlightModel(af)
    W = af.n * af.mass.mass_kg * 9.80665
    q = 0.5 * t.rho_kg_m3 * t.airspeed_m_s ** 2
    assert t.lift_coefficient == pytest.approx(W / (q * af.n * af.wing.span_m * af.wing.chord_m), rel=0.02)
    lat = m.aero.lattice
    np.testing.assert_allclose(lat.strip_cl_max[lat.polar_strips], af.airfoil.polar().cl_max)


def test_the_model_switch():
    af = load_airframe("hale10")
    lin = with_aero(af, "linear")
    assert lin.aero_model == "linear" and lin.config_hash == af.config_hash
    assert FlightModel(lin).aero.lattice.polar_strips.size == 0
    assert FlightModel(af).aero.lattice.polar_strips.size == 2 * af.n * 4
    with pytest.raises(AirframeError, match="unknown aerodynamic model"):
        with_aero(af, "viscous")
    bare = dataclasses.replace(af, airfoil=None, aero_model="linear")
    with pytest.raises(AirframeError, match="needs an \\[airfoil\\]"):
        with_aero(bare, "polar")
