"""Tests of the sensor suite (sitl/models/sensors.py): noise statistics, bias models, quantisation, exact rates,
GPS, faults and determinism.

Statistical tolerances are Z = 5 standard errors of the estimate for the sample size n at hand (a
false failure has probability < 1e-6 per check; the seeds are fixed anyway): the mean of n Gaussian
samples of sigma has the standard error sigma / sqrt(n), their standard deviation sigma / sqrt(2 n), and
their variance sigma^2 sqrt(2 / n).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.interface import atmosphere as atm
from autopilot.interface.airframe import GAUSS_T, load_airframe
from sitl.models.sensors import (
    EARTH_FIELD_NED_T,
    HIL_SENSOR_FIELDS_UPDATED,
    SENSORS,
    TEMPERATURE_NOISE_K,
    GeodeticReference,
    SensorSuite,
    Truth,
    fields_updated,
    geodetic_from_ned,
    ned_from_geodetic,
)

Z = 5.0
AF = load_airframe("hale10")
CFG = AF.sensors
N = AF.n
ROOT = AF.root_index
GPS = [k - 1 for k in AF.formation.gps_aircraft]
HOME = GeodeticReference(math.radians(40.0), math.radians(-105.0), 1500.0)
DT_S = 0.01
altitude = np.vectorize(atm.altitude_from_pressure_m)
temperature = np.vectorize(atm.temperature_k)


def random_dcm(rng, n):
    q = rng.standard_normal((n, 4))
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def random_truth(rng, t_s, n=N):
    """A random, physically shaped truth: 19..21 km above MSL, any attitude, joints within +-0.3 rad."""
    pos = rng.uniform(-500.0, 500.0, (n, 3))
    pos[:, 2] = HOME.alt_m - rng.uniform(19000.0, 21000.0, n)
    return Truth(t_s, pos, rng.normal(0.0, 20.0, (n, 3)), random_dcm(rng, n), rng.normal(0.0, 0.3, (n, 3)),
                 rng.normal([0.0, 0.0, -9.8], 2.0, (n, 3)), rng.uniform(20.0, 40.0, n),
                 rng.uniform(-0.3, 0.3, 2 * (n - 1)), HOME)


def level_truth(t_s, n=N, alt_m=20000.0):
    return Truth(t_s, np.tile([0.0, 0.0, HOME.alt_m - alt_m], (n, 1)), np.tile([25.0, 0.0, 0.0], (n, 1)),
                 np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)), np.tile([0.0, 0.0, -9.80665], (n, 1)),
                 np.full(n, 25.0), np.zeros(2 * (n - 1)), HOME)


def primary(name, r):
    """The faulted quantity of a record, rows x components (FAULT_VALUE units)."""
    if name in ("gyro", "accel", "mag"):
        return r.value
    if name == "gps":
        return np.hstack([ned_from_geodetic(HOME, r.lat_rad, r.lon_rad, r.alt_m), r.velocity_ned_m_s])
    if name == "encoder":
        return r.angles_rad.reshape(-1, 2)
    field = {"baro": "pressure_pa", "temperature": "temperature_k", "airspeed": "airspeed_m_s"}[name]
    return getattr(r, field)[:, None]


def run(suite, truths):
    """Samples per sensor: list of (record, truth)."""
    out = {name: [] for name in SENSORS}
    for truth in truths:
        samples = suite.sample(truth)
        for name in SENSORS:
            r = getattr(samples, name)
            if r is not None:
                out[name].append((r, truth))
    return out


@pytest.fixture(scope="module")
def long_run():
    """100 s at 100 Hz of random truth; GPS on every aircraft; gyro walk and accel bias off (tested apart)."""
    cfg = dataclasses.replace(CFG, gyro_bias_walk_deg_s_per_sqrt_s=0.0, accel_bias_m_s2=0.0)
    suite = SensorSuite(cfg, N, range(N), ROOT, seed=7)
    rng = np.random.default_rng(123)
    return run(suite, [random_truth(rng, m * DT_S) for m in range(10000)])


def errors(name, samples):
    """Measurement minus truth, flattened, for every noisy sensor."""
    err = []
    for r, t in samples:
        alt = t.home.alt_m - t.position_ned_m[:, 2]
        err.append({
            "gyro": lambda: r.value - t.omega_body_rad_s,
            "accel": lambda: r.value - t.specific_force_body_m_s2,
            "mag": lambda: r.value - np.einsum("j,kji->ki", EARTH_FIELD_NED_T, t.dcm_body_to_ned),
            "baro_alt": lambda: altitude(r.pressure_pa) - alt,
            "temperature": lambda: r.temperature_k - temperature(alt),
            "airspeed": lambda: r.airspeed_m_s - t.airspeed_m_s,
            "gps_pos": lambda: ned_from_geodetic(HOME, r.lat_rad, r.lon_rad, r.alt_m) - t.position_ned_m,
            "gps_vel": lambda: r.velocity_ned_m_s - t.velocity_ned_m_s,
        }[name]().ravel())
    return np.concatenate(err)


NOISE = {
    "gyro": ("gyro", CFG.gyro_noise_rad_s),
    "accel": ("accel", CFG.accel_noise_m_s2),
    "mag": ("mag", CFG.mag_noise_t),
    "baro_alt": ("baro", CFG.baro_noise_m),
    "temperature": ("temperature", TEMPERATURE_NOISE_K),
    "airspeed": ("airspeed", CFG.airspeed_noise_m_s),
    "gps_pos": ("gps", CFG.gps_position_noise_m),
    "gps_vel": ("gps", CFG.gps_velocity_noise_m_s),
}


@pytest.mark.parametrize("quantity", sorted(NOISE))
def test_noise_mean_and_sigma(long_run, quantity):
    sensor, sigma = NOISE[quantity]
    e = errors(quantity, long_run[sensor])
    n = e.size
    assert n >= 15000
    assert abs(e.mean()) < Z * sigma / math.sqrt(n)
    assert abs(e.std() - sigma) < Z * sigma / math.sqrt(2 * n)


@pytest.mark.parametrize("alt_m", [0.0, 20000.0, 80000.0])
def test_static_pressure_noise_is_half_a_metre_of_altitude(alt_m):
    """200 000 samples: +-0.8 % on sigma, which resolves the 2.5 % drop of g(h) at 80 km."""
    n = 10000
    suite = SensorSuite(CFG, n, [0], 0, seed=3)
    p = []
    for m in range(40):  # 20 samples at 50 Hz
        r = suite.sample(level_truth(m * DT_S, n, alt_m)).baro
        if r is not None:
            p.append(r.pressure_pa)
            assert np.array_equal(r.pressure_alt_m, altitude(r.pressure_pa))
    e = altitude(np.concatenate(p)) - alt_m
    sigma = CFG.baro_noise_m
    assert abs(e.mean()) < Z * sigma / math.sqrt(e.size)
    assert abs(e.std() - sigma) < Z * sigma / math.sqrt(2 * e.size)


def test_airspeed_differential_pressure_matches_the_measured_airspeed(long_run):
    for r, t in long_run["airspeed"][:50]:
        rho = np.vectorize(atm.density_kg_m3)(t.home.alt_m - t.position_ned_m[:, 2])
        np.testing.assert_allclose(r.diff_pressure_pa, 0.5 * rho * r.airspeed_m_s**2, rtol=1e-12)


@pytest.mark.parametrize("dt_s", [0.01, 0.05])
def test_gyro_bias_variance_grows_linearly_with_the_walk_coefficient(dt_s):
    """Noise off, so output - truth is the bias; 6000 independent walks; also with steps skipping samples."""
    n = 2000
    suite = SensorSuite(dataclasses.replace(CFG, gyro_noise_deg_s=0.0), n, [0], 0, seed=11)
    at = {}
    for m in range(round(10.0 / dt_s) + 1):
        r = suite.sample(level_truth(m * dt_s, n)).gyro
        at[round(m * dt_s, 6)] = r.value.ravel().copy()
    assert np.all(at[0.0] == 0.0)
    q = CFG.gyro_bias_walk_rad_s_per_sqrt_s**2
    tol = Z * math.sqrt(2.0 / at[0.0].size)
    for t in (1.0, 2.0, 5.0, 10.0):
        assert abs(np.var(at[t]) / (q * t) - 1.0) < tol
    assert abs(np.var(at[10.0] - at[5.0]) / (q * 5.0) - 1.0) < tol
    assert abs(np.corrcoef(at[5.0], at[10.0] - at[5.0])[0, 1]) < Z / math.sqrt(at[0.0].size)


def test_accelerometer_bias_constant_and_of_the_configured_spread():
    cfg = dataclasses.replace(CFG, accel_noise_m_s2=0.0)
    biases = []
    for seed in range(200):
        suite = SensorSuite(cfg, N, GPS, ROOT, seed=seed)
        b = [suite.sample(level_truth(m * DT_S)).accel.value - level_truth(0.0).specific_force_body_m_s2
             for m in range(3 if seed else 100)]
        assert all(np.array_equal(x, b[0]) for x in b)
        biases.append(b[0].ravel())
    b = np.concatenate(biases)
    sigma = CFG.accel_bias_m_s2
    assert abs(b.mean()) < Z * sigma / math.sqrt(b.size)
    assert abs(b.std() - sigma) < Z * sigma / math.sqrt(2 * b.size)


def test_encoder_quantisation_error_uniform_within_half_a_step(long_run):
    res = CFG.encoder_resolution_rad
    meas = np.concatenate([r.angles_rad for r, _ in long_run["encoder"]])
    err = meas - np.concatenate([t.joint_angles_rad for _, t in long_run["encoder"]])
    n = err.size
    assert np.all(np.abs(err) <= 0.5 * res * (1 + 1e-9))
    np.testing.assert_allclose(meas / res, np.round(meas / res), atol=1e-9)
    assert abs(err.mean()) < Z * res / math.sqrt(12 * n)
    assert abs(err.var() - res**2 / 12) < Z * res**2 * math.sqrt((1 / 80 - 1 / 144) / n)
    counts, _ = np.histogram(err, bins=10, range=(-0.5 * res, 0.5 * res))
    assert np.all(np.abs(counts - n / 10) < Z * math.sqrt(n * 0.1 * 0.9))


@pytest.mark.parametrize("dt_s", [0.01, 0.002])
def test_sample_rates_exact_over_100_s(dt_s):
    """Time steps dividing every period: each sample exactly at index / rate, count = rate * 100 s."""
    suite = SensorSuite.from_airframe(AF, seed=0)
    truth = level_truth(0.0)
    stamps = {name: [] for name in SENSORS}
    for m in range(round(100.0 / dt_s)):
        samples = suite.sample(dataclasses.replace(truth, t_s=m * dt_s))
        for name in SENSORS:
            r = getattr(samples, name)
            if r is not None:
                stamps[name].append((r.index, r.t_s))
    for name in SENSORS:
        rate = suite.rate_hz(name)
        idx, t = np.array(stamps[name]).T
        assert len(idx) == round(rate * 100.0), name
        assert np.array_equal(idx, np.arange(len(idx)))
        np.testing.assert_allclose(t, idx / rate, rtol=0, atol=1e-9)
    assert {n: suite.rate_hz(n) for n in ("gyro", "mag", "gps", "encoder")} == {
        "gyro": CFG.imu_rate_hz, "mag": CFG.mag_rate_hz, "gps": CFG.gps_rate_hz, "encoder": CFG.encoder_rate_hz}


def test_sample_times_with_a_step_not_dividing_the_period():
    """dt = 3 ms: every due sample appears once, at the first step at or after its time."""
    dt_s, steps = 0.003, 10000
    suite = SensorSuite.from_airframe(AF, seed=0)
    truth = level_truth(0.0)
    got = {name: [] for name in SENSORS}
    for m in range(steps):
        samples = suite.sample(dataclasses.replace(truth, t_s=m * dt_s))
        for name in SENSORS:
            if (r := getattr(samples, name)) is not None:
                got[name].append((r.index, r.t_s))
    t_last = (steps - 1) * dt_s
    for name in SENSORS:
        rate = suite.rate_hz(name)
        idx, t = np.array(got[name]).T
        assert np.array_equal(idx, np.arange(math.floor(t_last * rate + 1e-9) + 1))
        delay = t - idx / rate
        assert np.all(delay > -1e-9) and np.all(delay < dt_s - 1e-9)


def test_gps_only_on_the_gps_aircraft_and_back_to_ned():
    suite = SensorSuite.from_airframe(AF, seed=5)
    rng = np.random.default_rng(0)
    mask = np.isin(np.arange(N), GPS)
    fixes = 0
    for m in range(300):
        truth = random_truth(rng, m * DT_S)
        r = suite.sample(truth).gps
        if r is None:
            continue
        fixes += 1
        assert np.array_equal(r.valid, mask)
        assert np.all(np.isnan(r.lat_rad[~mask])) and np.all(r.fix_type[~mask] == 0)
        assert np.all(r.fix_type[mask] == 3) and np.all(r.satellites[mask] == 12)
        np.testing.assert_allclose(r.eph_m[mask], math.sqrt(2) * CFG.gps_position_noise_m)
        np.testing.assert_allclose(r.epv_m[mask], CFG.gps_position_noise_m)
        err = ned_from_geodetic(HOME, r.lat_rad, r.lon_rad, r.alt_m)[mask] - truth.position_ned_m[mask]
        assert np.all(np.abs(err) < Z * CFG.gps_position_noise_m)
    assert fixes == 15
    p = rng.uniform(-5e4, 5e4, (100, 3))
    np.testing.assert_allclose(ned_from_geodetic(HOME, *geodetic_from_ned(HOME, p)), p, rtol=0, atol=1e-8)
    lat, lon, alt = geodetic_from_ned(HOME, [1000.0, 1000.0, -100.0])
    assert lat - HOME.lat_rad == pytest.approx(1000.0 / 6.3695e6, rel=1e-3)  # 1 km north ~ 32.4"
    assert alt == HOME.alt_m + 100.0


def test_magnetometer_field():
    assert np.linalg.norm(EARTH_FIELD_NED_T) / GAUSS_T == pytest.approx(0.5)
    assert math.degrees(math.atan2(EARTH_FIELD_NED_T[2], EARTH_FIELD_NED_T[0])) == pytest.approx(60.0)
    suite = SensorSuite(dataclasses.replace(CFG, mag_noise_gauss=0.0), N, GPS, ROOT)
    truth = random_truth(np.random.default_rng(1), 0.0)
    b = suite.sample(truth).mag.value
    np.testing.assert_allclose(np.einsum("kij,kj->ki", truth.dcm_body_to_ned, b), np.tile(EARTH_FIELD_NED_T, (N, 1)),
                               atol=1e-18)


FAULT_K = {name: (GPS[1] if name == "gps" else 7) for name in SENSORS}
BIAS = {"gyro": [0.01, -0.02, 0.03], "accel": [0.5, 0.0, -0.5], "mag": [1e-6, 2e-6, -3e-6], "baro": 20.0,
        "temperature": 1.5, "airspeed": -2.0, "gps": [10.0, -5.0, 3.0, 0.5, 0.0, -0.5],
        "encoder": [4 * CFG.encoder_resolution_rad, -2 * CFG.encoder_resolution_rad]}


def twin_runs(name, fault):
    """A faulted and a fault-free suite (same seed) over 3 s: fault after the samples of t = 1 s, clear
    after t = 2 s. Returns (faulted, clean) records of ``name`` with their times."""
    suites = [SensorSuite.from_airframe(AF, seed=9) for _ in range(2)]
    rng = np.random.default_rng(4)
    out = [[], []]
    k = FAULT_K[name]
    for m in range(301):
        truth = random_truth(rng, m * DT_S)
        for j, s in enumerate(suites):
            r = getattr(s.sample(truth), name)
            if r is not None:
                out[j].append(r)
        if m == 100:
            fault(suites[0], name, k)
        if m == 200:
            suites[0].clear(name, k)
    return out


def phases(records):
    t = np.array([r.t_s for r in records])
    return t <= 1.0 + 1e-9, (t > 1.0 + 1e-9) & (t <= 2.0 + 1e-9), t > 2.0 + 1e-9


def row_of(name, k):
    return k - (k > ROOT) if name == "encoder" else k


@pytest.mark.parametrize("name", SENSORS)
def test_freeze_holds_the_last_value_and_clear_restores(name):
    faulted, clean = twin_runs(name, SensorSuite.freeze)
    before, during, after = phases(clean)
    row = row_of(name, FAULT_K[name])
    a = [primary(name, r) for r in faulted]
    b = [primary(name, r) for r in clean]
    last = a[np.flatnonzero(before)[-1]][row]
    others = np.arange(len(a[0])) != row
    for j in range(len(a)):
        if during[j]:
            assert np.array_equal(a[j][row], last)
            assert np.array_equal(a[j][others], b[j][others], equal_nan=True)
        else:
            assert np.array_equal(a[j], b[j], equal_nan=True)
    assert sum(during) >= 4
    if name != "encoder":  # random truth: a live (unfaulted) sensor moves
        assert not np.array_equal(b[np.flatnonzero(during)[-1]][row], last)


@pytest.mark.parametrize("name", SENSORS)
def test_bias_step_shifts_from_the_next_sample_and_clear_restores(name):
    faulted, clean = twin_runs(name, lambda s, n, k: s.bias_step(n, k, BIAS[n]))
    _, during, _ = phases(clean)
    row = row_of(name, FAULT_K[name])
    shift = np.zeros_like(primary(name, clean[0]))
    shift[row] = BIAS[name]
    for j in range(len(clean)):
        expected = primary(name, clean[j]) + (shift if during[j] else 0.0)
        np.testing.assert_allclose(primary(name, faulted[j]), expected, rtol=1e-12, atol=1e-9 * np.abs(shift).max())


@pytest.mark.parametrize("name", SENSORS)
def test_dropout_stops_samples_and_clear_restores(name):
    faulted, clean = twin_runs(name, SensorSuite.dropout)
    _, during, _ = phases(clean)
    cols = slice(2 * row_of(name, FAULT_K[name]), 2 * row_of(name, FAULT_K[name]) + 2) if name == "encoder" \
        else FAULT_K[name]
    for j in range(len(clean)):
        expected = clean[j].valid.copy()
        if during[j]:
            assert np.all(expected[cols])
            expected[cols] = False
        assert np.array_equal(faulted[j].valid, expected)
        assert np.array_equal(primary(name, faulted[j]), primary(name, clean[j]), equal_nan=True)


def test_bias_steps_add_up_and_fault_errors():
    suite = SensorSuite.from_airframe(AF, seed=0)
    clean = SensorSuite.from_airframe(AF, seed=0)
    suite.bias_step("baro", 2, 10.0)
    suite.bias_step("baro", 2, 5.0)
    truth = level_truth(0.0)
    assert suite.sample(truth).baro.pressure_pa[2] - clean.sample(truth).baro.pressure_pa[2] == pytest.approx(15.0)
    with pytest.raises(ValueError, match="unknown sensor"):
        suite.freeze("lidar", 0)
    with pytest.raises(ValueError, match="no such sensor"):
        suite.dropout("gps", 0)
    with pytest.raises(ValueError, match="root"):
        suite.freeze("encoder", ROOT)
    with pytest.raises(ValueError, match="outside"):
        suite.freeze("gyro", N)
    with pytest.raises(ValueError):
        suite.bias_step("gyro", 0, [1.0, 2.0])


def all_outputs(suite, truths):
    """Per sensor: (sample times, stacked primary values)."""
    out = run(suite, truths)
    return {name: (np.array([t.t_s for _, t in out[name]]), np.array([primary(name, r) for r, _ in out[name]]))
            for name in SENSORS}


def test_same_seed_same_output_different_seed_different():
    rng = np.random.default_rng(2)
    truths = [random_truth(rng, m * DT_S) for m in range(100)]
    a, b, c = (all_outputs(SensorSuite.from_airframe(AF, seed=s), truths) for s in (42, 42, 43))
    for name in SENSORS:
        assert np.array_equal(a[name][0], c[name][0])
        assert np.array_equal(a[name][1], b[name][1], equal_nan=True)
        noisy = name != "encoder"
        assert np.array_equal(a[name][1], c[name][1], equal_nan=True) != noisy, name


def test_noise_streams_independent_of_other_sensors_and_faults():
    """Changing the magnetometer rate and faulting the accelerometer leave the gyro and GPS noise alone."""
    rng = np.random.default_rng(3)
    truths = [random_truth(rng, m * DT_S) for m in range(100)]
    ref = SensorSuite.from_airframe(AF, seed=1)
    other = SensorSuite(dataclasses.replace(CFG, mag_rate_hz=20.0), N, GPS, ROOT, seed=1)
    for k in range(N):
        other.dropout("accel", k)
        other.bias_step("baro", k, 3.0)
    a, b = all_outputs(ref, truths), all_outputs(other, truths)
    assert a["mag"][0].size == 50 and b["mag"][0].size == 20
    for name in ("gyro", "gps", "temperature", "airspeed"):
        assert np.array_equal(a[name][1], b[name][1], equal_nan=True)


def test_fields_updated_bits():
    suite = SensorSuite.from_airframe(AF, seed=0)
    suite.dropout("mag", 3)
    bits = fields_updated(suite.sample(level_truth(0.0)), N)
    assert np.all(bits[np.arange(N) != 3] == 0x1FFF) and bits[3] == 0x1FFF & ~HIL_SENSOR_FIELDS_UPDATED["mag"]
    assert np.all(fields_updated(suite.sample(level_truth(0.01)), N) == 0x3F)  # IMU only at 10 ms
