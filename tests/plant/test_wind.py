"""sitl.models.wind against its definitions: 1 - cos gust shape and timing, Dryden spectra, spanwise correlation.

Statistical tolerances: a sample correlation coefficient over a record of length P of processes with
longitudinal correlation rho(xi) has a standard error of about (1 - rho^2) sqrt(int rho^2 dxi / P), at most
sqrt(L / P) for u (int exp(-2|xi|/L) dxi = L). Tolerances below are >= 3.5 of those standard errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from autopilot.interface.airframe import load_airframe
from sitl.models import wind as wd

AF = load_airframe("hale10")
V = AF.design_point.airspeed_m_s
CHORD = AF.wing.chord_m
ARM = AF.horizontal_tail.arm_m
U_S2 = 6.36
H_S2 = 25.0 * CHORD


def formation_points(x_offsets=(0.0, -ARM)):
    """Points at the mid span of every aircraft, at the given x offsets (m); and their aircraft indices."""
    y = (np.arange(AF.n) - 0.5 * (AF.n - 1)) * AF.wing.span_m
    pts = np.array([[x, yk, 0.0] for yk in y for x in x_offsets])
    return pts, np.repeat(np.arange(AF.n), len(x_offsets))


def test_intensity_table():
    """MIL-F-8785C Fig. 7 values at 20 km (65 617 ft), linear between 65 000 and 75 000 ft."""
    frac = (20000.0 / wd.FT_M - 65000.0) / 10000.0
    assert wd.intensity(20000.0, "light") == 0.0
    assert wd.intensity(20000.0, "moderate") == 0.0
    assert wd.intensity(20000.0, "severe") == pytest.approx((7.9 + frac * (6.2 - 7.9)) * wd.FT_M, rel=1e-12)
    assert wd.intensity(20000.0, 1e-4) == pytest.approx(1.4616, abs=1e-4)
    assert wd.intensity(35000.0 * wd.FT_M, "moderate") == pytest.approx(5.0 * wd.FT_M, rel=1e-12)
    with pytest.raises(ValueError):
        wd.intensity(150.0, "moderate")  # low-altitude model not covered
    with pytest.raises(ValueError):
        wd.intensity(20000.0, "strong")


def test_discrete_gust_shape_timing_and_selection():
    t0 = 3.0
    gust = wd.DiscreteGust(U_S2, H_S2, t0, V, aircraft=(1,))
    field = wd.WindField(gusts=[gust])
    pts, ac = formation_points()
    duration = H_S2 / V
    for tau in (-0.01, 0.0, 0.3, 0.5 * duration, 1.7, duration, duration + 0.01):
        w = field.wind_ned(t0 + tau, pts, ac)
        s = V * tau
        expected = 0.5 * U_S2 * (1.0 - math.cos(2.0 * math.pi * s / H_S2)) if 0.0 <= s <= H_S2 else 0.0
        np.testing.assert_allclose(w[ac == 1], [[0.0, 0.0, -expected]] * 2, atol=1e-12)
        assert not w[ac != 1].any()
    assert field.wind_ned(t0 + 0.5 * duration, pts, ac)[ac == 1, 2] == pytest.approx([-U_S2] * 2, rel=1e-14)
    with pytest.raises(ValueError):
        field.wind_ned(t0, pts)  # a gust on chosen aircraft needs the aircraft of every point


@pytest.mark.parametrize("steady", [(0.0, 0.0, 0.0), (-8.0, 3.0, 0.0)])
def test_travelling_gust_tail_meets_it_later(steady):
    """Formation flying north at V through the air: AC2's wing meets the front at t0, its tail ARM / V later."""
    steady = np.array(steady)
    t0 = 4.0
    pts0, ac = formation_points()
    ground_velocity = steady + [V, 0.0, 0.0]
    wing_ac2 = pts0[(ac == 1)][0]
    gust = wd.TravellingGust(U_S2, H_S2, t0, tuple(wing_ac2 + ground_velocity * t0), aircraft=(1,))
    field = wd.WindField(steady_ned=steady, gusts=[gust])
    t = np.arange(0.0, 9.0, 1e-3)
    seen = np.array([field.wind_ned(tk, pts0 + ground_velocity * tk, ac)[:, 2] - steady[2] for tk in t])
    up = -seen
    wing, tail = up[:, 2], up[:, 3]  # AC2's wing and tail points
    t_peak = t0 + 0.5 * H_S2 / V
    assert t[np.argmax(wing)] == pytest.approx(t_peak, abs=1e-3)
    assert t[np.argmax(tail)] == pytest.approx(t_peak + ARM / V, abs=1e-3)
    for tk in (t0 - 0.01, t0 + 0.5, t_peak, t0 + H_S2 / V + 0.01):
        for x_off, column in ((0.0, 2), (-ARM, 3)):
            s = V * (tk - t0) + x_off
            expected = 0.5 * U_S2 * (1.0 - math.cos(2.0 * math.pi * s / H_S2)) if 0.0 <= s <= H_S2 else 0.0
            got = -field.wind_ned(tk, (pts0 + ground_velocity * tk)[[column]], ac[[column]])[0, 2] + steady[2]
            assert got == pytest.approx(expected, abs=1e-9)
    np.testing.assert_array_equal(up[:, np.r_[0:2, 4:2 * AF.n]], 0.0)  # only AC2 sees it


def test_rates_match_finite_differences():
    """wind_and_rate_ned: d/dt of the wind seen by moving points (gust + ramped turbulence), at cell interiors."""
    turb = wd.DrydenTurbulence(1.5, np.random.default_rng(4), heading_rad=0.4, length_m=4500.0,
                               half_width_m=40.0, origin_ned=(10.0, -5.0, 0.0))
    gust = wd.TravellingGust(3.0, 40.0, 0.0, (0.0, 0.0, 0.0), path_direction_ned=(math.cos(0.4), math.sin(0.4), 0.0),
                             direction_ned=(0.3, 0.0, -1.0))
    field = wd.WindField(steady_ned=(2.0, -1.0, 0.0), gusts=[gust], turbulence=turb,
                         turbulence_windows=((0.0, 100.0),), turbulence_ramp_s=20.0)
    rng = np.random.default_rng(0)
    t = 7.0
    # points at cell centres of the strip (xi, y) so that +-h stays inside one bilinear cell
    xi = (rng.integers(0, 30, 200) + 0.5) * turb.dx_m
    y = turb.y_stations_m[0] + (rng.integers(0, turb.y_stations_m.size - 1, 200) + 0.5) * turb.dy_m
    c, s = math.cos(0.4), math.sin(0.4)
    x_air = turb.origin_ned + np.column_stack([c * xi - s * y, s * xi + c * y, np.zeros_like(xi)])
    pts = x_air + field.steady_ned * t
    vel = rng.normal(0.0, 5.0, (200, 3)) + [30.0, 5.0, 0.0]
    w, rate = field.wind_and_rate_ned(t, pts, vel)
    h = 1e-5
    fd = (field.wind_ned(t + h, pts + vel * h) - field.wind_ned(t - h, pts - vel * h)) / (2.0 * h)
    np.testing.assert_allclose(rate, fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(w, field.wind_ned(t, pts), rtol=0.0, atol=0.0)
    assert np.abs(rate).max() > 0.1


def test_turbulence_windows():
    turb = wd.DrydenTurbulence(2.0, np.random.default_rng(1), length_m=4500.0, half_width_m=20.0)
    pts = np.array([[0.0, 0.0, 0.0], [100.0, 5.0, 0.0]])
    base = wd.WindField(steady_ned=(1.0, 0.0, 0.0), turbulence=turb).wind_ned(50.0, pts)
    field = wd.WindField(steady_ned=(1.0, 0.0, 0.0), turbulence=turb, turbulence_windows=((10.0, 40.0), (45.0, 60.0)),
                         turbulence_ramp_s=4.0)
    np.testing.assert_array_equal(field.wind_ned(5.0, pts), [[1.0, 0.0, 0.0]] * 2)
    np.testing.assert_array_equal(field.wind_ned(42.0, pts), [[1.0, 0.0, 0.0]] * 2)
    np.testing.assert_array_equal(field.wind_ned(50.0, pts), base)
    gain, _ = field.turbulence_gain(12.0)
    assert gain == pytest.approx(0.5)  # half way up the 4 s ramp
    np.testing.assert_allclose(field.wind_ned(12.0, pts) - [1.0, 0.0, 0.0],
                               0.5 * (wd.WindField(turbulence=turb).wind_ned(12.0, pts - [12.0, 0.0, 0.0])), atol=1e-15)


@pytest.fixture(scope="module")
def long_line_series():
    """One point flying at V along a single-station 1049 km field, sampled at 50 Hz; sigma 1.5 m/s."""
    sigma = 1.5
    turb = wd.DrydenTurbulence(sigma, np.random.default_rng(2024), length_m=2.0**20, half_width_m=0.0)
    fs = 50.0
    x = np.arange(0.0, turb.period_m, V / fs)
    pts = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    return sigma, fs, wd.WindField(turbulence=turb).wind_ned(0.0, pts)  # frozen: a series in x / V


@pytest.mark.parametrize("column,component", [(0, "u"), (1, "v"), (2, "w")])
def test_dryden_psd_and_variance(long_line_series, column, component):
    """Welch PSD of the series against the MIL-HDBK-1797 Dryden form, band by band, and its variance."""
    sigma, fs, series = long_line_series
    sample = series[:, column]
    assert sample.var() == pytest.approx(sigma**2, rel=0.10)  # standard error ~3 %, see the module docstring
    f, pxx = welch(sample, fs=fs, nperseg=2**15)
    model = 2.0 * math.pi * wd.dryden_psd(component, 2.0 * math.pi * f, sigma, V)  # per Hz, one-sided
    edges = [0.01, 0.03, 0.1, 0.3, 1.0, 2.0]  # Hz; the Dryden break is near V / (2 pi L) = 0.01 Hz
    for lo, hi in zip(edges[:-1], edges[1:]):
        band = (f >= lo) & (f < hi)
        # >= 600 independent frequencies per band: ~4 % scatter; grid smoothing < 2.5 % at 2 Hz
        assert pxx[band].mean() / model[band].mean() == pytest.approx(1.0, abs=0.15), (component, lo, hi)


def _station_correlation(turb, field, separations):
    """Sample correlation of each component between stations a given distance apart (averaged over pairs)."""
    xi = np.arange(0.0, turb.period_m, 2.0)
    ys = turb.y_stations_m
    pts = np.column_stack([np.tile(xi, ys.size), np.repeat(ys, xi.size), np.zeros(xi.size * ys.size)])
    w = field.wind_ned(0.0, pts).reshape(ys.size, xi.size, 3)
    out = {}
    for d in separations:
        lag = int(round(d / turb.dy_m))
        a, b = w[: ys.size - lag], w[lag:]
        num = (a * b).sum(axis=(0, 1))
        out[d] = num / np.sqrt((a * a).sum(axis=(0, 1)) * (b * b).sum(axis=(0, 1)))
    return out


@pytest.mark.parametrize("scale,dy,half_width,length,separations,tol", [
    (50.0, 5.0, 50.0, 2.0**18, (5.0, 20.0, 50.0, 100.0), 0.05),       # scaled: d / L = 0.1 ... 2
    (wd.SCALE_LENGTH_M, 0.5 * 215.27, 0.5 * 215.27, 2.0**19, (107.635, 215.27), 0.08),  # the HALE span
])
@pytest.mark.slow
def test_spanwise_correlation(scale, dy, half_width, length, separations, tol):
    """u and w across the span correlate as g(d) = (1 - d/2L) e^(-d/L), v as f(d) = e^(-d/L)."""
    turb = wd.DrydenTurbulence(1.0, np.random.default_rng(11), scale_length_m=scale, length_m=length,
                               half_width_m=half_width, dy_m=dy)
    rho = _station_correlation(turb, wd.WindField(turbulence=turb), separations)
    for d in separations:
        g = float(wd.transverse_correlation(d, scale))
        f = float(wd.longitudinal_correlation(d, scale))
        np.testing.assert_allclose(rho[d], [g, f, g], atol=tol, err_msg=f"d = {d} m")
    assert float(wd.transverse_correlation(215.27)) == pytest.approx(0.533, abs=1e-3)


@pytest.mark.slow
def test_seed_determinism():
    pts, ac = formation_points()
    kw = dict(length_m=4500.0, half_width_m=120.0)

    def sample(seed):
        turb = wd.DrydenTurbulence(1.5, np.random.default_rng(seed), **kw)
        return wd.WindField(turbulence=turb).wind_ned(12.3, pts + [400.0, 0.0, 0.0], ac)

    a, b, c = sample(7), sample(7), sample(8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1


def test_dryden_psd_integrates_to_variance():
    """The one-sided spectra integrate to sigma^2 (definition check of dryden_psd)."""
    for comp in "uvw":
        total, _ = quad(lambda om: wd.dryden_psd(comp, om, 1.3, V), 0.0, np.inf, limit=200)
        assert total == pytest.approx(1.3**2, rel=1e-6)
