"""Wind in NED (m/s) at arbitrary points: steady wind, discrete 1 - cos gusts, continuous turbulence.

:class:`WindField` is the one sampler: ``wind_ned(t_s, points_ned (M,3), aircraft_of_point (M,))`` ->
(M,3) m/s, and :meth:`WindField.wind_and_rate_ned` also returns d/dt of the wind seen by points moving
with given velocities (m/s^2). Gusts and turbulence are frozen in the **air mass**, which moves with the
steady wind W: a point p at time t has air-mass coordinates x_air = p - W t.

Discrete gust (MIL-HDBK-1797 / CS-25.341 shape), penetration s (m) into a gust of length H (m):

    w = U/2 (1 - cos(2 pi s / H))   for 0 <= s <= H,   0 otherwise,   along a unit direction d_g.

* :class:`DiscreteGust`: s = V_ref (t - t0), the same at every selected point (the paper's "vertical
  wind on AC_i" input; duration H / V_ref).
* :class:`TravellingGust`: a gust slab fixed in the air mass behind a plane front with normal n (the
  flight direction); s = n . (x_air - x_front), so every point meets it when it crosses the front: the
  tail of an aircraft, arm l behind the wing, sees it l / V later.

Both act only on the points of the selected aircraft (``aircraft`` = 0-based indices, e.g. (1,) for
AC2; the caller tags every point with its aircraft). The paper's S2 is ``TravellingGust`` (or
``DiscreteGust``) with U = 6.36 m/s, H = 25 chords = 80.61 m, aircraft=(1,): on AC2's points only,
the penetration measured along the flight path, so AC2's tail meets it after AC2's wing.

Continuous turbulence, :class:`DrydenTurbulence`: isotropic Dryden turbulence of MIL-HDBK-1797 above
2000 ft, sigma_u = sigma_v = sigma_w = sigma, L_u = 2 L_v = 2 L_w = 1750 ft (in the handbook's
notation; in isotropic terms one longitudinal scale L = 1750 ft = 533.4 m). Its correlation functions
(von Karman & Howarth; e.g. Etkin, Dynamics of Atmospheric Flight, Ch. 13; Hoblit, Gust Loads on
Aircraft, Ch. 7) are f(r) = exp(-r/L) along the separation and g(r) = (1 - r/(2L)) exp(-r/L) across it,

    R_ij(r) = sigma^2 [ (f - g) r_i r_j / r^2 + g delta_ij ],

whose cosine transforms along the flight path are the handbook's Dryden spectra (:func:`dryden_psd`).
The field is a frozen 2-D field in the horizontal plane of the air mass (Taylor's hypothesis: an
aircraft flying through it at V sees the Dryden time spectra at its actual airspeed), on a grid of
n_x nodes along the initial track (spacing dx, periodic with period n_x dx) by K stations across it
(spacing dy). It is synthesised once per run (Veers' method, as in TurbSim): at every longitudinal
wavenumber k_q the K x K cross-spectral matrix S_q[j, l] (the DFT along the track of R(xi, y_j - y_l)
sampled on the grid) is Cholesky-factored, S_q = A_q A_q^T, the Fourier coefficients are
sqrt(n_x) A_q z_q with z_q seeded complex normal, and an inverse real FFT gives the field. The grid
values therefore have exactly the model covariance (up to the periodic wrap in xi, negligible for
n_x dx >= 8 L), including the spanwise correlation: u and w at two points a lateral distance d apart
correlate as g(d), v as f(d) (g(215 m) = 0.53 for the 215 m span). Samples are bilinear in the grid.

Limits: the u-v cross-correlation at oblique separations ((f - g) xi y / r^2) is neglected (u, v, w are
independent); the field is uniform in altitude; the strip follows the initial track (``heading_rad``),
so it suits straight flight: points beyond the last station (|y| > half width) take the edge value and
the field repeats after n_x dx; structure finer than dx, dy is smoothed (the grid Nyquist frequency
seen at V is V / (2 dx)).

Everything random comes from the ``numpy.random.Generator`` passed in: same seed, same wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
from numba import njit

FT_M = 0.3048
"""Metres per foot."""
SCALE_LENGTH_M = 1750.0 * FT_M
"""Dryden longitudinal scale L = L_u = 2 L_w above 2000 ft (MIL-HDBK-1797, MIL-F-8785C 3.7.2.1): 533.4 m."""
MIN_ALTITUDE_M = 2000.0 * FT_M
"""Lowest altitude of the medium/high-altitude turbulence model (m)."""

# MIL-F-8785C Fig. 7 (reproduced in MIL-HDBK-1797): rms turbulence intensity sigma (ft/s) against
# altitude (ft) for seven probabilities of exceedance; digitised values as tabulated in JSBSim's
# FGWinds.cpp (which cites that figure). The 500 and 1750 ft rows only serve interpolation near 2000 ft.
_POE_ALTITUDE_FT = np.array([500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0,
                             55000.0, 65000.0, 75000.0, 80000.0])
_POE_SIGMA_FT_S = {
    2e-1: (3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-1: (4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-2: (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-3: (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),
    1e-4: (11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1),
    1e-5: (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),
    1e-6: (18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2),
}
LEVELS = {"light": 1e-2, "moderate": 1e-3, "severe": 1e-5}
"""Probability of exceedance of the handbook's named intensities (MIL-F-8785C 3.7.2.1)."""


def intensity(altitude_m: float, level: str | float) -> float:
    """Turbulence rms sigma (m/s), the same for u, v, w, above 2000 ft (MIL-HDBK-1797 / MIL-F-8785C Fig. 7).

    ``level``: "light", "moderate", "severe" or a probability of exceedance (2e-1, 1e-1, 1e-2 ... 1e-6).
    Linear in altitude between the figure's points. At 20 km (65 617 ft): light 0, moderate 0 (the 1e-3
    curve reaches zero between 55 000 and 65 000 ft), 1e-4: 1.46 m/s, severe (1e-5): 2.38 m/s,
    1e-6: 3.22 m/s.
    """
    poe = LEVELS.get(level) if isinstance(level, str) else float(level)
    if poe not in _POE_SIGMA_FT_S:
        raise ValueError(f"unknown turbulence level {level!r}: use {sorted(LEVELS)} or one of "
                         f"{sorted(_POE_SIGMA_FT_S)} (probability of exceedance)")
    altitude_ft = altitude_m / FT_M
    if not MIN_ALTITUDE_M / FT_M <= altitude_ft <= _POE_ALTITUDE_FT[-1]:
        raise ValueError(f"altitude {altitude_m} m outside the high-altitude model (2000 to 80 000 ft)")
    return float(np.interp(altitude_ft, _POE_ALTITUDE_FT, _POE_SIGMA_FT_S[poe])) * FT_M


def longitudinal_correlation(r_m, scale_length_m: float = SCALE_LENGTH_M):
    """f(r) = exp(-r/L): correlation of the velocity component along the separation."""
    return np.exp(-np.asarray(r_m) / scale_length_m)


def transverse_correlation(r_m, scale_length_m: float = SCALE_LENGTH_M):
    """g(r) = (1 - r/(2L)) exp(-r/L): correlation of a component normal to the separation."""
    r = np.asarray(r_m) / scale_length_m
    return (1.0 - 0.5 * r) * np.exp(-r)


def dryden_psd(component: str, omega_rad_s, sigma_m_s: float, airspeed_m_s: float,
               scale_length_m: float = SCALE_LENGTH_M):
    """One-sided Dryden PSD ((m/s)^2 / (rad/s)) seen at airspeed V, MIL-HDBK-1797 (L_u = L, L_v = L_w = L/2):

    Phi_u = sigma^2 2 L_u / (pi V) / (1 + (L_u w / V)^2),
    Phi_{v,w} = sigma^2 2 L_w / (pi V) (1 + 12 (L_w w / V)^2) / (1 + 4 (L_w w / V)^2)^2.
    """
    w = np.asarray(omega_rad_s, dtype=float)
    if component == "u":
        lu = scale_length_m
        return sigma_m_s**2 * 2.0 * lu / (math.pi * airspeed_m_s) / (1.0 + (lu * w / airspeed_m_s) ** 2)
    if component in ("v", "w"):
        lw = 0.5 * scale_length_m
        x2 = (lw * w / airspeed_m_s) ** 2
        return sigma_m_s**2 * 2.0 * lw / (math.pi * airspeed_m_s) * (1.0 + 12.0 * x2) / (1.0 + 4.0 * x2) ** 2
    raise ValueError(f"component must be 'u', 'v' or 'w', got {component!r}")


def _unit(vector, name: str) -> np.ndarray:
    v = np.asarray(vector, dtype=float).reshape(3)
    norm = float(np.linalg.norm(v))
    if norm == 0.0:
        raise ValueError(f"{name} must be a non-zero vector")
    return v / norm


class _Selection:
    """Membership of each point's aircraft in a set of aircraft indices (None = every point)."""

    def __init__(self, aircraft):
        if aircraft is None:
            self.table = None
        else:
            chosen = np.unique(np.asarray(aircraft, dtype=np.int64))
            if chosen.size == 0 or chosen[0] < 0:
                raise ValueError(f"aircraft must be non-empty 0-based indices, got {aircraft!r}")
            self.table = np.zeros(chosen[-1] + 2, dtype=bool)  # last entry: any larger index
            self.table[chosen] = True

    def mask(self, aircraft_of_point) -> np.ndarray | None:
        """(M,) bool of the points on chosen aircraft, or None when every point is chosen."""
        if self.table is None:
            return None
        if aircraft_of_point is None:
            raise ValueError("this gust acts on chosen aircraft only: pass aircraft_of_point")
        return self.table[np.minimum(aircraft_of_point, self.table.size - 1)]


@dataclass(frozen=True)
class DiscreteGust:
    """1 - cos gust in time: s = V_ref (t - t0) at every selected point; duration H / V_ref.

    ``direction_ned`` (normalised) is the direction of the gust velocity; the default (0, 0, -1) is an
    updraft (it raises the angle of attack for U > 0). ``aircraft``: 0-based indices, None = all points.
    """

    amplitude_m_s: float
    length_m: float
    start_time_s: float
    airspeed_m_s: float
    direction_ned: tuple[float, float, float] = (0.0, 0.0, -1.0)
    aircraft: tuple[int, ...] | None = None

    def __post_init__(self):
        if self.length_m <= 0.0 or self.airspeed_m_s <= 0.0:
            raise ValueError("gust length and reference airspeed must be > 0")
        object.__setattr__(self, "_dir", _unit(self.direction_ned, "direction_ned"))
        object.__setattr__(self, "_sel", _Selection(self.aircraft))

    def _add(self, t_s, x_air, v_air, aircraft_of_point, wind, rate, steady_ned):
        s = self.airspeed_m_s * (t_s - self.start_time_s)
        if not 0.0 <= s <= self.length_m:
            return
        phase = 2.0 * math.pi * s / self.length_m
        mask = self._sel.mask(aircraft_of_point)
        rows = slice(None) if mask is None else mask
        wind[rows] += self.amplitude_m_s * 0.5 * (1.0 - math.cos(phase)) * self._dir
        if rate is not None:
            rate[rows] += self.amplitude_m_s * math.pi / self.length_m * math.sin(phase) * self.airspeed_m_s * self._dir


@dataclass(frozen=True)
class TravellingGust:
    """1 - cos gust slab frozen in the air mass, entered through a plane front.

    The front is normal to ``path_direction_ned`` (the direction of flight through the air mass) and
    passes through ``front_point_ned`` at ``start_time_s``; penetration s = n . (x_air - x_front). To have a
    point p0 moving with ground velocity v reach the front at t0: front_point_ned = p0 + v t0 (for a
    start at t = 0). ``direction_ned``, ``aircraft`` as in :class:`DiscreteGust`.
    """

    amplitude_m_s: float
    length_m: float
    start_time_s: float
    front_point_ned: tuple[float, float, float]
    path_direction_ned: tuple[float, float, float] = (1.0, 0.0, 0.0)
    direction_ned: tuple[float, float, float] = (0.0, 0.0, -1.0)
    aircraft: tuple[int, ...] | None = None

    def __post_init__(self):
        if self.length_m <= 0.0:
            raise ValueError("gust length must be > 0")
        object.__setattr__(self, "_dir", _unit(self.direction_ned, "direction_ned"))
        object.__setattr__(self, "_normal", _unit(self.path_direction_ned, "path_direction_ned"))
        object.__setattr__(self, "_sel", _Selection(self.aircraft))

    def _add(self, t_s, x_air, v_air, aircraft_of_point, wind, rate, steady_ned):
        front_air = np.asarray(self.front_point_ned, dtype=float) - steady_ned * self.start_time_s
        table = self._sel.table
        if table is not None and aircraft_of_point is None:
            raise ValueError("this gust acts on chosen aircraft only: pass aircraft_of_point")
        with_rate = rate is not None
        _travelling_gust(x_air, v_air if with_rate else x_air, front_air, self._normal, self._dir,
                         self.amplitude_m_s, self.length_m,
                         _ALL if table is None else table,
                         _NONE if aircraft_of_point is None else aircraft_of_point,
                         table is not None, wind, rate if with_rate else wind, with_rate)


_ALL = np.ones(1, dtype=bool)
_NONE = np.zeros(0, dtype=np.int64)


@njit(cache=True)
def _travelling_gust(x_air, v_air, front, normal, direction, amplitude, length, table, aircraft_of_point,
                     selective, wind, rate, with_rate):
    """Add the 1 - cos slab at every chosen point: s = n . (x_air - x_front), w = U/2 (1 - cos(2 pi s / H))."""
    for m in range(x_air.shape[0]):
        if selective and not table[min(aircraft_of_point[m], table.size - 1)]:
            continue
        s = 0.0
        for q in range(3):
            s += normal[q] * (x_air[m, q] - front[q])
        if s < 0.0 or s > length:
            continue
        phase = 2.0 * math.pi * s / length
        value = amplitude * 0.5 * (1.0 - math.cos(phase))
        for q in range(3):
            wind[m, q] += value * direction[q]
        if with_rate:
            s_dot = normal[0] * v_air[m, 0] + normal[1] * v_air[m, 1] + normal[2] * v_air[m, 2]
            slope = amplitude * math.pi / length * math.sin(phase) * s_dot
            for q in range(3):
                rate[m, q] += slope * direction[q]


@njit(cache=True)
def _sample_field(field, dx, y0, dy, x_air, v_air, origin, c, s, wind, rate, gain, gain_rate, with_rate):
    """Add gain * field (and its rate along v_air) at every point; field (n_x, K, 3) = u, v, w."""
    n_x, k_st = field.shape[0], field.shape[1]
    comp = np.empty(3)
    d_x = np.empty(3)
    d_y = np.empty(3)
    for m in range(x_air.shape[0]):
        rx, ry = x_air[m, 0] - origin[0], x_air[m, 1] - origin[1]
        fx = (c * rx + s * ry) / dx  # along track
        fy = (-s * rx + c * ry - y0) / dy  # across track, from the first station
        i = math.floor(fx)
        a = fx - i
        i0 = int(i % n_x)
        i1 = (i0 + 1) % n_x
        inside = 0.0 <= fy <= k_st - 1.0
        fy = min(max(fy, 0.0), k_st - 1.0)
        j0 = min(int(fy), max(k_st - 2, 0))
        j1 = min(j0 + 1, k_st - 1)
        b = fy - j0
        for q in range(3):
            f00, f10 = field[i0, j0, q], field[i1, j0, q]
            f01, f11 = field[i0, j1, q], field[i1, j1, q]
            comp[q] = (1.0 - b) * ((1.0 - a) * f00 + a * f10) + b * ((1.0 - a) * f01 + a * f11)
            d_x[q] = ((1.0 - b) * (f10 - f00) + b * (f11 - f01)) / dx
            d_y[q] = ((1.0 - a) * (f01 - f00) + a * (f11 - f10)) / dy if inside and k_st > 1 else 0.0
        # (u, v, w) along (track, right of track, down) -> NED
        wind[m, 0] += gain * (c * comp[0] - s * comp[1])
        wind[m, 1] += gain * (s * comp[0] + c * comp[1])
        wind[m, 2] += gain * comp[2]
        if with_rate:
            vx = c * v_air[m, 0] + s * v_air[m, 1]
            vy = -s * v_air[m, 0] + c * v_air[m, 1]
            du = gain * (d_x[0] * vx + d_y[0] * vy) + gain_rate * comp[0]
            dv = gain * (d_x[1] * vx + d_y[1] * vy) + gain_rate * comp[1]
            rate[m, 0] += c * du - s * dv
            rate[m, 1] += s * du + c * dv
            rate[m, 2] += gain * (d_x[2] * vx + d_y[2] * vy) + gain_rate * comp[2]


def _correlations(xi_m: np.ndarray, dy_m: np.ndarray, scale_length_m: float) -> dict[str, np.ndarray]:
    """R_uu, R_vv, R_ww / sigma^2 at separations (xi along track, dy across), isotropic Dryden."""
    r = np.hypot(xi_m, dy_m)
    f = longitudinal_correlation(r, scale_length_m)
    g = transverse_correlation(r, scale_length_m)
    r2 = np.where(r > 0.0, r * r, 1.0)
    return {"u": g + (f - g) * xi_m**2 / r2, "v": g + (f - g) * dy_m**2 / r2, "w": g}


class DrydenTurbulence:
    """Frozen, spanwise-correlated isotropic Dryden field (see the module docstring for the method).

    ``sigma_m_s``: rms of every component (e.g. :func:`intensity`); ``rng``: seeded generator (consumed
    here); the strip starts at ``origin_ned`` (air-mass coordinates, e.g. the root CG at t = 0) and runs
    along ``heading_rad`` for ``length_m`` (rounded up to a fast FFT size, then periodic), with stations
    every ``dy_m`` over +-``half_width_m`` across it and nodes every ``dx_m`` along it.
    """

    def __init__(self, sigma_m_s: float, rng: np.random.Generator, *, scale_length_m: float = SCALE_LENGTH_M,
                 origin_ned=(0.0, 0.0, 0.0), heading_rad: float = 0.0, length_m: float = 24000.0,
                 half_width_m: float = 130.0, dx_m: float = 1.0, dy_m: float = 4.0):
        if sigma_m_s < 0.0 or min(scale_length_m, dx_m, dy_m) <= 0.0 or half_width_m < 0.0:
            raise ValueError("sigma must be >= 0; scale length and spacings > 0; half width >= 0")
        if length_m < 8.0 * scale_length_m:
            raise ValueError(f"length_m = {length_m} m: use at least 8 scale lengths ({8 * scale_length_m} m) "
                             "so that the periodic field keeps the model covariance")
        self.sigma_m_s = float(sigma_m_s)
        self.scale_length_m = float(scale_length_m)
        self.origin_ned = np.asarray(origin_ned, dtype=float).reshape(3)
        self.heading_rad = float(heading_rad)
        self.dx_m, self.dy_m = float(dx_m), float(dy_m)
        self.n_x = scipy.fft.next_fast_len(math.ceil(length_m / dx_m), real=True)
        k_st = math.ceil(2.0 * half_width_m / dy_m) + 1
        self.y_stations_m = dy_m * (np.arange(k_st) - 0.5 * (k_st - 1))
        self.field = self._synthesise(rng)

    @property
    def period_m(self) -> float:
        """Length after which the field repeats along the track (m)."""
        return self.n_x * self.dx_m

    def _synthesise(self, rng: np.random.Generator) -> np.ndarray:
        n_x, k_st = self.n_x, self.y_stations_m.size
        xi = self.dx_m * np.arange(n_x)
        xi = np.minimum(xi, n_x * self.dx_m - xi)[:, None]  # periodic (minimum-image) separation
        corr = _correlations(xi, (self.y_stations_m - self.y_stations_m[0])[None, :], self.scale_length_m)
        toeplitz = np.abs(np.arange(k_st)[:, None] - np.arange(k_st)[None, :])
        n_q = n_x // 2 + 1
        field = np.empty((n_x, k_st, 3))
        for q_comp, name in enumerate("uvw"):
            spectrum = scipy.fft.rfft(corr[name], axis=0).real  # S_q[|j - l|], (n_q, K)
            noise = rng.standard_normal((n_q, k_st, 2))
            z = (noise[..., 0] + 1j * noise[..., 1]) / math.sqrt(2.0)
            z[0] = 0.0  # zero-mean field
            if n_x % 2 == 0:
                z[-1] = noise[-1, :, 0]  # the Nyquist coefficient is real
            coef = np.zeros((n_q, k_st), dtype=complex)
            for lo in range(1, n_q, 1024):
                hi = min(lo + 1024, n_q)
                try:
                    chol = np.linalg.cholesky(spectrum[lo:hi][:, toeplitz])
                except np.linalg.LinAlgError as exc:
                    raise ValueError("cross-spectral matrix not positive definite: lengthen length_m") from exc
                coef[lo:hi] = np.einsum("qjl,ql->qj", chol, z[lo:hi])
            field[:, :, q_comp] = scipy.fft.irfft(math.sqrt(n_x) * self.sigma_m_s * coef, n=n_x, axis=0)
        return field

    def _add(self, x_air, v_air, wind, rate, gain, gain_rate):
        with_rate = rate is not None
        _sample_field(self.field, self.dx_m, self.y_stations_m[0], self.dy_m, x_air,
                      v_air if with_rate else x_air, self.origin_ned, math.cos(self.heading_rad),
                      math.sin(self.heading_rad), wind, rate if with_rate else wind, gain, gain_rate, with_rate)


class WindField:
    """Steady wind + gusts + turbulence, sampled at points; turbulence switched by time windows.

    ``steady_ned`` (m/s) also carries the air mass in which gusts and turbulence are frozen.
    ``turbulence_windows``: (t_on_s, t_off_s) pairs, sorted and disjoint (default: always on); each edge is
    a 1 - cos ramp of ``turbulence_ramp_s`` (0 = a hard switch).
    """

    def __init__(self, steady_ned=(0.0, 0.0, 0.0), gusts=(), turbulence: DrydenTurbulence | None = None,
                 turbulence_windows=((-math.inf, math.inf),), turbulence_ramp_s: float = 0.0):
        self.steady_ned = np.asarray(steady_ned, dtype=float).reshape(3)
        self.gusts = tuple(gusts)
        self.turbulence = turbulence
        self.turbulence_windows = tuple((float(a), float(b)) for a, b in turbulence_windows)
        self.turbulence_ramp_s = float(turbulence_ramp_s)
        ends = [t for w in self.turbulence_windows for t in w]
        if ends != sorted(ends) or any(b - a < 2.0 * self.turbulence_ramp_s for a, b in self.turbulence_windows):
            raise ValueError("turbulence windows must be sorted, disjoint and longer than two ramps")

    def turbulence_gain(self, t_s: float) -> tuple[float, float]:
        """Turbulence on/off factor in [0, 1] at t_s and its time derivative (1/s)."""
        ramp = self.turbulence_ramp_s
        for on, off in self.turbulence_windows:
            if on <= t_s <= off:
                if ramp > 0.0 and t_s - on < ramp:
                    phase = math.pi * (t_s - on) / ramp
                    return 0.5 * (1.0 - math.cos(phase)), 0.5 * math.pi / ramp * math.sin(phase)
                if ramp > 0.0 and off - t_s < ramp:
                    phase = math.pi * (off - t_s) / ramp
                    return 0.5 * (1.0 - math.cos(phase)), -0.5 * math.pi / ramp * math.sin(phase)
                return 1.0, 0.0
        return 0.0, 0.0

    def wind_ned(self, t_s: float, points_ned, aircraft_of_point=None) -> np.ndarray:
        """Wind (M,3) m/s NED at points_ned (M,3) m; aircraft_of_point (M,) 0-based (for gusts on chosen aircraft)."""
        return self._evaluate(t_s, points_ned, None, aircraft_of_point)[0]

    def wind_and_rate_ned(self, t_s: float, points_ned, velocity_ned, aircraft_of_point=None):
        """Wind (M,3) m/s and its rate of change (M,3) m/s^2 seen by points moving with velocity_ned (M,3) m/s."""
        return self._evaluate(t_s, points_ned, velocity_ned, aircraft_of_point)

    def _evaluate(self, t_s, points_ned, velocity_ned, aircraft_of_point):
        points = np.asarray(points_ned, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"points_ned must have shape (M, 3), got {points.shape}")
        if aircraft_of_point is not None:
            aircraft_of_point = np.asarray(aircraft_of_point, dtype=np.int64)
            bad_shape = aircraft_of_point.shape != (points.shape[0],)
            if bad_shape or (aircraft_of_point.size and aircraft_of_point.min() < 0):
                raise ValueError("aircraft_of_point must have shape (M,) and hold 0-based aircraft indices")
        x_air = points - self.steady_ned * t_s  # air-mass coordinates
        wind = np.empty_like(points)
        wind[:] = self.steady_ned
        rate = v_air = None
        if velocity_ned is not None:
            v_air = np.asarray(velocity_ned, dtype=float) - self.steady_ned
            if v_air.shape != points.shape:
                raise ValueError("velocity_ned must have the shape of points_ned")
            rate = np.zeros_like(points)
        for gust in self.gusts:
            gust._add(t_s, x_air, v_air, aircraft_of_point, wind, rate, self.steady_ned)
        if self.turbulence is not None:
            gain, gain_rate = self.turbulence_gain(t_s)
            if gain > 0.0 or gain_rate != 0.0:
                self.turbulence._add(np.ascontiguousarray(x_air), v_air, wind, rate, gain, gain_rate)
        return wind, rate
