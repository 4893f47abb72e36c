"""Sensor suite of every aircraft of the formation, sampled from ground truth (no MAVLink here).

One :class:`SensorSuite` call, :meth:`SensorSuite.sample`, takes the :class:`Truth` of all N aircraft at
one time step and returns the :class:`SensorSamples` due at that time, every sensor vectorised over the
aircraft. Units are SI (rad, m, s, Pa, K, T); the docstring of every record field names the MAVLink field
it is meant for (the mapping module converts units: HIL_SENSOR ``id`` = aircraft index k, 0-based).

Sensors (``SENSORS``; one instance per aircraft, the encoders one per joint):

=============  ================  ======================================================================
name           rate              measurement
=============  ================  ======================================================================
gyro           imu_rate_hz       omega_body + random-walk bias + white noise (rad/s); the bias starts
                                 at 0 at the first sample and walks with sigma = walk * sqrt(elapsed)
accel          imu_rate_hz       specific force (body, m/s^2) + turn-on bias (drawn once per axis,
                                 sigma accel_bias_m_s2) + white noise
mag            mag_rate_hz       earth field ``EARTH_FIELD_NED_T`` in body axes (T) + white noise
baro           baro_rate_hz      static pressure (Pa) + white noise of sigma_p = rho g(h) baro_noise_m,
                                 i.e. baro_noise_m of altitude at the aircraft's altitude
temperature    baro_rate_hz      static air temperature (K) + white noise ``TEMPERATURE_NOISE_K``
airspeed       airspeed_rate_hz  pitot: true airspeed (m/s) + white noise; the differential pressure is
                                 derived from it (incompressible, 0.5 rho V|V|, rho at the altitude)
gps            gps_rate_hz       GPS aircraft only: NED position and velocity + white noise (per axis,
                                 per fix), reported as geodetic (flat earth about ``Truth.home``)
encoder        encoder_rate_hz   joint angles (phi, theta) quantised to encoder_resolution_deg
=============  ================  ======================================================================

Every noise value is 1 sigma per sample at the sensor's own rate. The altitude of aircraft k is
``home.alt_m - position_ned_m[k, 2]`` (geometric, above mean sea level) for the standard atmosphere.

Scheduling (exact integer rule). Time is counted in integer nanoseconds, ``t_ns = round(t_s * 1e9)``,
and each rate is the exact fraction f = a / b (``Fraction(rate_hz).limit_denominator(10**6)``). Sample
j of a sensor is due at t_j = j / f; a call at time t produces the newest due sample, index
``i = floor(t_ns * a / (b * 1e9))``, if i is larger than the last index produced. When the time step
divides the period (in ns) every sample therefore appears at exactly its own time and the rate is
exact. Otherwise a sample is taken at the first call at or after its due time (late by less than one
step; the mean rate is still exact) and, if a step spans more than one period, the skipped indices
produce no sample (the gyro bias still walks over the whole elapsed time). The first call produces
the sample due then, whatever its time.

Faults (:meth:`SensorSuite.freeze`, :meth:`~SensorSuite.bias_step`, :meth:`~SensorSuite.dropout`,
:meth:`~SensorSuite.clear`) act on one sensor of one aircraft (the encoders of aircraft k: its joint
to its parent) from the next sample on. A sensor keeps measuring and drawing noise under every fault,
so faults never change any noise sequence. Per sample: ``out = measured + bias``; a frozen sensor
outputs its previous output instead (its first output if frozen before it has one); a dropped-out
sensor is marked invalid (``valid[k]`` False) and its values must be ignored. Bias steps add up and
are in the units of ``FAULT_VALUE``; derived fields (pressure altitude, differential pressure,
geodetic position, quantisation) are computed after the faults.

Determinism: one ``numpy.random.Generator`` per sensor, child ``SENSORS.index(name)`` of
``SeedSequence(seed).spawn(len(SENSORS))``; ``SENSORS`` is append-only, so no sensor, rate or fault
changes another sensor's noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numba import njit

from autopilot.interface.airframe import Airframe, Sensors
from autopilot.interface.atmosphere import (altitude_from_pressure_m, density_kg_m3, gravity_m_s2, pressure_pa,
                                            temperature_k)

SENSORS = ("gyro", "accel", "mag", "baro", "temperature", "airspeed", "gps", "encoder")
"""Sensor names, in the (append-only) order of their random streams."""

FAULT_VALUE = {
    "gyro": "(3,) rad/s, body axes",
    "accel": "(3,) m/s^2, body axes",
    "mag": "(3,) T, body axes",
    "baro": "() Pa",
    "temperature": "() K",
    "airspeed": "() m/s",
    "gps": "(6,) NED position m then NED velocity m/s",
    "encoder": "(2,) rad, (phi, theta) of the joint, before quantisation",
}
"""Shape and unit of a ``bias_step`` value per sensor; a scalar is broadcast to every component."""

EARTH_FIELD_TOTAL_T = 50e-6
"""Assumed (ours) total intensity of the earth field, 0.5 gauss: the order of the IGRF near 40 deg N."""
EARTH_FIELD_INCLINATION_RAD = math.radians(60.0)
"""Assumed (ours) inclination, field pointing down into the northern hemisphere."""
EARTH_FIELD_DECLINATION_RAD = 0.0
"""Assumed (ours) declination: magnetic north = true north."""
EARTH_FIELD_NED_T = EARTH_FIELD_TOTAL_T * np.array([
    math.cos(EARTH_FIELD_INCLINATION_RAD) * math.cos(EARTH_FIELD_DECLINATION_RAD),
    math.cos(EARTH_FIELD_INCLINATION_RAD) * math.sin(EARTH_FIELD_DECLINATION_RAD),
    math.sin(EARTH_FIELD_INCLINATION_RAD)])
"""Earth field in NED (T): (25.0, 0.0, 43.3) uT; uniform in space (its 1 % drop at 20 km is ignored)."""

TEMPERATURE_NOISE_K = 0.1
"""Assumed (ours) temperature sensor white noise, 1 sigma per sample (K)."""
GPS_FIX_TYPE_3D = 3
"""HIL_GPS fix_type of a valid fix (3D); 0 (no fix) where there is no sample."""
GPS_SATELLITES = 12
"""Assumed (ours) HIL_GPS satellites_visible of a valid fix; 0 where there is no sample."""

WGS84_A_M = 6378137.0
"""WGS-84 semi-major axis (m)."""
WGS84_E2 = 6.69437999014e-3
"""WGS-84 first eccentricity squared."""

HIL_SENSOR_FIELDS_UPDATED = {
    "accel": 0x7,           # xacc, yacc, zacc
    "gyro": 0x38,           # xgyro, ygyro, zgyro
    "mag": 0x1C0,           # xmag, ymag, zmag
    "baro": 0x200 | 0x800,  # abs_pressure, pressure_alt
    "airspeed": 0x400,      # diff_pressure
    "temperature": 0x1000,  # temperature
}
"""HIL_SENSOR ``fields_updated`` bits (MAVLink HIL_SENSOR_UPDATED_FLAGS) set by each sensor's sample."""


@dataclass(frozen=True, slots=True)
class GeodeticReference:
    """Origin of the NED frame: geodetic latitude, longitude (rad) and altitude above MSL (m)."""

    lat_rad: float
    lon_rad: float
    alt_m: float

    def meters_per_rad(self) -> tuple[float, float]:
        """Flat-earth scales (m/rad) north (meridian radius) and east ((prime-vertical radius) cos lat)."""
        s2 = math.sin(self.lat_rad) ** 2
        w = math.sqrt(1.0 - WGS84_E2 * s2)
        north = WGS84_A_M * (1.0 - WGS84_E2) / w**3 + self.alt_m
        east = (WGS84_A_M / w + self.alt_m) * math.cos(self.lat_rad)
        return north, east


def geodetic_from_ned(ref: GeodeticReference, position_ned_m: np.ndarray):
    """Flat-earth latitude (rad), longitude (rad), altitude above MSL (m) of NED positions (..., 3) m."""
    north, east = ref.meters_per_rad()
    p = np.asarray(position_ned_m, dtype=float)
    return ref.lat_rad + p[..., 0] / north, ref.lon_rad + p[..., 1] / east, ref.alt_m - p[..., 2]


def ned_from_geodetic(ref: GeodeticReference, lat_rad, lon_rad, alt_m) -> np.ndarray:
    """Inverse of :func:`geodetic_from_ned`: NED position (..., 3) m."""
    north, east = ref.meters_per_rad()
    return np.stack([(np.asarray(lat_rad) - ref.lat_rad) * north, (np.asarray(lon_rad) - ref.lon_rad) * east,
                     ref.alt_m - np.asarray(alt_m, dtype=float)], axis=-1)


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth of all N aircraft at one time step (SI, NED, body axes per docs/conventions.md)."""

    t_s: float
    position_ned_m: np.ndarray            # (N, 3) CG position relative to ``home``
    velocity_ned_m_s: np.ndarray          # (N, 3) CG velocity
    dcm_body_to_ned: np.ndarray           # (N, 3, 3) v_ned = C @ v_body
    omega_body_rad_s: np.ndarray          # (N, 3) angular velocity relative to NED, body axes
    specific_force_body_m_s2: np.ndarray  # (N, 3) inertial acceleration minus gravity, body axes, at the CG
    airspeed_m_s: np.ndarray              # (N,) true airspeed at the pitot
    joint_angles_rad: np.ndarray          # (2(N-1),) (phi, theta) of every non-root aircraft, as in q[7:]
    home: GeodeticReference


@dataclass(frozen=True, slots=True)
class Sample:
    """Common fields: truth time of the sample (s), sample number j (due at j / rate), validity per row.

    ``valid[k]`` is False where the sensor delivers nothing (dropout, or no GPS on aircraft k); such
    values are to be ignored (never sent). Rows are aircraft (encoders: non-root aircraft).
    """

    t_s: float
    index: int
    valid: np.ndarray


@dataclass(frozen=True, slots=True)
class VectorSample(Sample):
    """Three body axes per aircraft, ``value`` (N, 3): gyro rad/s -> HIL_SENSOR xgyro..zgyro (rad/s);
    accel m/s^2 -> xacc..zacc (m/s^2); mag T -> xmag..zmag (gauss = value / GAUSS_T)."""

    value: np.ndarray


@dataclass(frozen=True, slots=True)
class BaroSample(Sample):
    """Static pressure ``pressure_pa`` (N,) -> HIL_SENSOR abs_pressure (hPa = Pa / 100), and the standard
    atmosphere altitude of that pressure ``pressure_alt_m`` (N,) -> pressure_alt (m)."""

    pressure_pa: np.ndarray
    pressure_alt_m: np.ndarray


@dataclass(frozen=True, slots=True)
class TemperatureSample(Sample):
    """Static air temperature ``temperature_k`` (N,) -> HIL_SENSOR temperature (degC = K - 273.15)."""

    temperature_k: np.ndarray


@dataclass(frozen=True, slots=True)
class AirspeedSample(Sample):
    """Pitot: measured true airspeed ``airspeed_m_s`` (N,) and the matching differential pressure
    ``diff_pressure_pa`` (N,) = 0.5 rho V|V| -> HIL_SENSOR diff_pressure (hPa = Pa / 100)."""

    airspeed_m_s: np.ndarray
    diff_pressure_pa: np.ndarray


@dataclass(frozen=True, slots=True)
class GpsSample(Sample):
    """GPS fix, rows of all N aircraft, NaN (and invalid) on aircraft without a receiver -> HIL_GPS:
    ``lat_rad``, ``lon_rad`` (N,) -> lat, lon (degE7); ``alt_m`` (N,) above MSL -> alt (mm);
    ``velocity_ned_m_s`` (N, 3) -> vn, ve, vd (cm/s) (and vel, cog); ``fix_type``, ``satellites`` (N,)
    -> fix_type, satellites_visible; ``eph_m`` = sqrt(2) sigma_pos (RMS horizontal error) and
    ``epv_m`` = sigma_pos -> eph, epv (cm); HIL_GPS id = aircraft index."""

    lat_rad: np.ndarray
    lon_rad: np.ndarray
    alt_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    fix_type: np.ndarray
    satellites: np.ndarray
    eph_m: np.ndarray
    epv_m: np.ndarray


@dataclass(frozen=True, slots=True)
class EncoderSample(Sample):
    """Quantised joint angles ``angles_rad`` (2(N-1),) in the order of q[7:]; ``valid`` (2(N-1),)."""

    angles_rad: np.ndarray


@dataclass(slots=True)
class SensorSamples:
    """Everything sampled at one call: a record per sensor that had a sample due, else None."""

    t_s: float
    gyro: VectorSample | None = None
    accel: VectorSample | None = None
    mag: VectorSample | None = None
    baro: BaroSample | None = None
    temperature: TemperatureSample | None = None
    airspeed: AirspeedSample | None = None
    gps: GpsSample | None = None
    encoder: EncoderSample | None = None


def fields_updated(samples: SensorSamples, n_aircraft: int) -> np.ndarray:
    """HIL_SENSOR ``fields_updated`` (N,) int64 per aircraft: bits of the valid samples in ``samples``."""
    bits = np.zeros(n_aircraft, dtype=np.int64)
    for name, mask in HIL_SENSOR_FIELDS_UPDATED.items():
        record = getattr(samples, name)
        if record is not None:
            bits |= np.where(record.valid, mask, 0)
    return bits


@njit(cache=True)
def _air(alt_m):
    """Standard-atmosphere pressure (Pa), density (kg/m^3), temperature (K) and gravity (m/s^2)."""
    n = alt_m.size
    p, rho, t, g = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        p[k] = pressure_pa(alt_m[k])
        rho[k] = density_kg_m3(alt_m[k])
        t[k] = temperature_k(alt_m[k])
        g[k] = gravity_m_s2(alt_m[k])
    return p, rho, t, g


@njit(cache=True)
def _pressure_altitude(p_pa):
    out = np.empty(p_pa.size)
    for k in range(p_pa.size):
        out[k] = altitude_from_pressure_m(p_pa[k])
    return out


class _Sensor:
    """Schedule, random stream and fault state of one sensor over its rows (aircraft or joints)."""

    name = ""
    needs_air = False

    def __init__(self, rate_hz: float, rows: int, width: int, rng: np.random.Generator,
                 present: np.ndarray | None = None):
        f = Fraction(rate_hz).limit_denominator(10**6)
        self._num, self._den_ns = f.numerator, f.denominator * 10**9
        self.period_s = f.denominator / f.numerator
        self.rng = rng
        self.last_index: int | None = None
        self.present = np.ones(rows, dtype=bool) if present is None else present
        self.present.flags.writeable = False
        self._frozen = np.zeros(rows, dtype=bool)
        self._dropped = np.zeros(rows, dtype=bool)
        self._bias = np.zeros((rows, width))
        self._faulty = False
        self._held: np.ndarray | None = None

    def due(self, t_s: float) -> int | None:
        """Index of the sample due at ``t_s`` if it is new, else None (module docstring)."""
        i = round(t_s * 1e9) * self._num // self._den_ns
        return None if self.last_index is not None and i <= self.last_index else i

    def sample(self, truth: Truth, air, i: int) -> Sample:
        value, valid = self._faults(self._measure(truth, air, i))
        self.last_index = i
        return self._record(truth, air, i, value, valid)

    def fault(self, row: int, frozen=None, dropped=None, bias=None, clear=False) -> None:
        if not self.present[row]:
            raise ValueError(f"{self.name}: no such sensor on this aircraft")
        if clear:
            self._frozen[row] = self._dropped[row] = False
            self._bias[row] = 0.0
        if frozen is not None:
            self._frozen[row] = frozen
        if dropped is not None:
            self._dropped[row] = dropped
        if bias is not None:
            self._bias[row] += np.broadcast_to(np.asarray(bias, dtype=float), self._bias.shape[1:])
        self._faulty = bool(self._frozen.any() or self._dropped.any() or self._bias.any())

    def _faults(self, value: np.ndarray):
        valid = self.present
        if self._faulty:
            value = value + self._bias
            if self._held is not None:
                value[self._frozen] = self._held[self._frozen]
            valid = valid & ~self._dropped
        self._held = value
        return value, valid

    def _measure(self, truth: Truth, air, i: int) -> np.ndarray:
        raise NotImplementedError

    def _record(self, truth: Truth, air, i: int, value: np.ndarray, valid: np.ndarray) -> Sample:
        raise NotImplementedError


class _Gyro(_Sensor):
    name = "gyro"

    def __init__(self, cfg: Sensors, n: int, rng):
        super().__init__(cfg.imu_rate_hz, n, 3, rng)
        self._sigma = cfg.gyro_noise_rad_s
        self._walk = cfg.gyro_bias_walk_rad_s_per_sqrt_s
        self.bias_rad_s = np.zeros((n, 3))

    def _measure(self, truth, air, i):
        draw = self.rng.standard_normal((2,) + self.bias_rad_s.shape)
        if self.last_index is not None:
            self.bias_rad_s = self.bias_rad_s + self._walk * math.sqrt((i - self.last_index) * self.period_s) * draw[0]
        return truth.omega_body_rad_s + self.bias_rad_s + self._sigma * draw[1]

    def _record(self, truth, air, i, value, valid):
        return VectorSample(truth.t_s, i, valid, value)


class _Accel(_Sensor):
    name = "accel"

    def __init__(self, cfg: Sensors, n: int, rng):
        super().__init__(cfg.imu_rate_hz, n, 3, rng)
        self._sigma = cfg.accel_noise_m_s2
        self.bias_m_s2 = cfg.accel_bias_m_s2 * rng.standard_normal((n, 3))

    def _measure(self, truth, air, i):
        noise = self._sigma * self.rng.standard_normal(self.bias_m_s2.shape)
        return truth.specific_force_body_m_s2 + self.bias_m_s2 + noise

    def _record(self, truth, air, i, value, valid):
        return VectorSample(truth.t_s, i, valid, value)


class _Mag(_Sensor):
    name = "mag"

    def __init__(self, cfg: Sensors, n: int, rng, field_ned_t: np.ndarray):
        super().__init__(cfg.mag_rate_hz, n, 3, rng)
        self._sigma = cfg.mag_noise_t
        self._field = np.asarray(field_ned_t, dtype=float)

    def _measure(self, truth, air, i):
        # b_body = C^T b_ned for every aircraft, written as the row vector b_ned^T C.
        return self._field @ truth.dcm_body_to_ned + self._sigma * self.rng.standard_normal((self.present.size, 3))

    def _record(self, truth, air, i, value, valid):
        return VectorSample(truth.t_s, i, valid, value)


class _Baro(_Sensor):
    name = "baro"
    needs_air = True

    def __init__(self, cfg: Sensors, n: int, rng):
        super().__init__(cfg.baro_rate_hz, n, 1, rng)
        self._sigma_m = cfg.baro_noise_m

    def _measure(self, truth, air, i):
        p, rho, _, g = air
        return (p + rho * g * self._sigma_m * self.rng.standard_normal(p.size))[:, None]

    def _record(self, truth, air, i, value, valid):
        return BaroSample(truth.t_s, i, valid, value[:, 0], _pressure_altitude(value[:, 0]))


class _Temperature(_Sensor):
    name = "temperature"
    needs_air = True

    def __init__(self, cfg: Sensors, n: int, rng, noise_k: float):
        super().__init__(cfg.baro_rate_hz, n, 1, rng)
        self._sigma = noise_k

    def _measure(self, truth, air, i):
        t = air[2]
        return (t + self._sigma * self.rng.standard_normal(t.size))[:, None]

    def _record(self, truth, air, i, value, valid):
        return TemperatureSample(truth.t_s, i, valid, value[:, 0])


class _Airspeed(_Sensor):
    name = "airspeed"
    needs_air = True

    def __init__(self, cfg: Sensors, n: int, rng):
        super().__init__(cfg.airspeed_rate_hz, n, 1, rng)
        self._sigma = cfg.airspeed_noise_m_s

    def _measure(self, truth, air, i):
        v = truth.airspeed_m_s
        return (v + self._sigma * self.rng.standard_normal(v.size))[:, None]

    def _record(self, truth, air, i, value, valid):
        v = value[:, 0]
        return AirspeedSample(truth.t_s, i, valid, v, 0.5 * air[1] * v * np.abs(v))


class _Gps(_Sensor):
    name = "gps"

    def __init__(self, cfg: Sensors, n: int, rng, gps_indices):
        present = np.zeros(n, dtype=bool)
        present[list(gps_indices)] = True
        super().__init__(cfg.gps_rate_hz, n, 6, rng, present)
        self._rows = np.flatnonzero(present)
        self._sigma = np.repeat([cfg.gps_position_noise_m, cfg.gps_velocity_noise_m_s], 3)
        self._eph_m = math.sqrt(2.0) * cfg.gps_position_noise_m
        self._epv_m = cfg.gps_position_noise_m

    def _measure(self, truth, air, i):
        value = np.full((self.present.size, 6), np.nan)
        r = self._rows
        noise = self._sigma * self.rng.standard_normal((r.size, 6))
        value[r, :3] = truth.position_ned_m[r] + noise[:, :3]
        value[r, 3:] = truth.velocity_ned_m_s[r] + noise[:, 3:]
        return value

    def _record(self, truth, air, i, value, valid):
        lat, lon, alt = geodetic_from_ned(truth.home, value[:, :3])
        return GpsSample(truth.t_s, i, valid, lat, lon, alt, value[:, 3:], np.where(valid, GPS_FIX_TYPE_3D, 0),
                         np.where(valid, GPS_SATELLITES, 0), np.where(valid, self._eph_m, np.nan),
                         np.where(valid, self._epv_m, np.nan))


class _Encoder(_Sensor):
    name = "encoder"

    def __init__(self, cfg: Sensors, n: int, rng):
        super().__init__(cfg.encoder_rate_hz, n - 1, 2, rng)
        self._step = cfg.encoder_resolution_rad

    def _measure(self, truth, air, i):
        return truth.joint_angles_rad.reshape(-1, 2)

    def _record(self, truth, air, i, value, valid):
        angles = value.reshape(-1)
        if self._step > 0.0:
            angles = self._step * np.round(angles / self._step)
        return EncoderSample(truth.t_s, i, np.repeat(valid, 2), angles)


class SensorSuite:
    """All sensors of all N aircraft; see the module docstring for models, scheduling and faults.

    ``gps_indices`` are 0-based aircraft indices; ``root_index`` (0-based) fixes the joint order of the
    encoders (docs/conventions.md). ``seed`` is the root seed of every random stream.
    """

    def __init__(self, cfg: Sensors, n_aircraft: int, gps_indices, root_index: int, seed: int = 0,
                 earth_field_ned_t: np.ndarray = EARTH_FIELD_NED_T, temperature_noise_k: float = TEMPERATURE_NOISE_K):
        self.n = n_aircraft
        self.root_index = root_index
        rngs = dict(zip(SENSORS, (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(len(SENSORS)))))
        n = n_aircraft
        self._sensors = {s.name: s for s in (
            _Gyro(cfg, n, rngs["gyro"]),
            _Accel(cfg, n, rngs["accel"]),
            _Mag(cfg, n, rngs["mag"], earth_field_ned_t),
            _Baro(cfg, n, rngs["baro"]),
            _Temperature(cfg, n, rngs["temperature"], temperature_noise_k),
            _Airspeed(cfg, n, rngs["airspeed"]),
            _Gps(cfg, n, rngs["gps"], gps_indices),
            _Encoder(cfg, n, rngs["encoder"]),
        )}
        self._list = tuple(self._sensors.values())

    @classmethod
    def from_airframe(cls, af: Airframe, seed: int = 0, **kw) -> "SensorSuite":
        """Suite with the airframe's [sensors], N, GPS aircraft (1-based in the file) and root."""
        return cls(af.sensors, af.n, [k - 1 for k in af.formation.gps_aircraft], af.root_index, seed, **kw)

    def rate_hz(self, sensor: str) -> float:
        """Sample rate of ``sensor`` (Hz), as scheduled (exact fraction)."""
        return 1.0 / self._get(sensor).period_s

    def sample(self, truth: Truth) -> SensorSamples:
        """The samples due at ``truth.t_s`` (module docstring, scheduling)."""
        t = truth.t_s
        due = [(s, i) for s in self._list if (i := s.due(t)) is not None]
        air = None
        if any(s.needs_air for s, _ in due):
            air = _air(truth.home.alt_m - truth.position_ned_m[:, 2])
        out = SensorSamples(t)
        for s, i in due:
            setattr(out, s.name, s.sample(truth, air, i))
        return out

    def freeze(self, sensor: str, aircraft: int) -> None:
        """Hold the last output of ``sensor`` on aircraft index ``aircraft`` (0-based) from the next sample."""
        self._get(sensor).fault(self._row(sensor, aircraft), frozen=True)

    def bias_step(self, sensor: str, aircraft: int, value) -> None:
        """Add ``value`` (``FAULT_VALUE[sensor]``) to the output of ``sensor`` on ``aircraft`` from the next sample."""
        self._get(sensor).fault(self._row(sensor, aircraft), bias=value)

    def dropout(self, sensor: str, aircraft: int) -> None:
        """Stop the samples of ``sensor`` on ``aircraft`` (``valid`` False) from the next sample."""
        self._get(sensor).fault(self._row(sensor, aircraft), dropped=True)

    def clear(self, sensor: str, aircraft: int) -> None:
        """Remove every fault of ``sensor`` on ``aircraft`` from the next sample."""
        self._get(sensor).fault(self._row(sensor, aircraft), clear=True)

    def _get(self, sensor: str) -> _Sensor:
        try:
            return self._sensors[sensor]
        except KeyError:
            raise ValueError(f"unknown sensor {sensor!r}; one of {', '.join(SENSORS)}") from None

    def _row(self, sensor: str, aircraft: int) -> int:
        if not 0 <= aircraft < self.n:
            raise ValueError(f"aircraft index {aircraft} outside 0..{self.n - 1}")
        if sensor != "encoder":
            return aircraft
        if aircraft == self.root_index:
            raise ValueError("encoder: the root aircraft has no joint to a parent")
        return aircraft - (aircraft > self.root_index)
