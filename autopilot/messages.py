"""Typed messages between the sensor link and the state estimator, and the estimate it publishes.

Inputs are small frozen dataclasses, one per sensor reading, as the link layer decodes them from
MAVLink (``HIL_SENSOR`` and ``HIL_GPS`` with ``id`` = 0-based aircraft index, ``MBA_JOINT_ENCODERS``).
Units are SI and in the field names, except the magnetometer, which keeps HIL_SENSOR's gauss (only the
field direction is used). Vectors are 3-tuples (or any length-3 sequence) in the aircraft's body axes,
or NED for GPS velocity (docs/conventions.md). A field that the message did not update
(HIL_SENSOR ``fields_updated``) is None (vectors) or NaN (scalars).

The output :class:`Estimate` is published by :meth:`autopilot.estimation.Estimator.step`. Its arrays
are read-only and never contain NaN; a quantity that cannot be estimated is flagged invalid instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

Vec3 = Sequence[float]
"""Three components (x, y, z) of a body-axis or NED vector."""


@dataclass(frozen=True, slots=True)
class ImuSample:
    """HIL_SENSOR inertial fields of aircraft ``aircraft`` (0-based) at ``t_s`` (s): body rates
    ``gyro_rad_s`` (xgyro..zgyro), specific force ``accel_m_s2`` (xacc..zacc) and magnetic field
    ``mag_gauss`` (xmag..zmag); None where not updated."""

    aircraft: int
    t_s: float
    gyro_rad_s: Vec3 | None
    accel_m_s2: Vec3 | None
    mag_gauss: Vec3 | None = None


@dataclass(frozen=True, slots=True)
class BaroSample:
    """HIL_SENSOR static pressure ``pressure_pa`` (abs_pressure, Pa) and static air temperature
    ``temperature_k`` (K; NaN if not updated) of aircraft ``aircraft`` at ``t_s`` (s)."""

    aircraft: int
    t_s: float
    pressure_pa: float
    temperature_k: float = float("nan")


@dataclass(frozen=True, slots=True)
class AirspeedSample:
    """HIL_SENSOR pitot differential pressure ``diff_pressure_pa`` (Pa) = 0.5 rho V|V| of aircraft
    ``aircraft`` at ``t_s`` (s); the estimator turns it into true airspeed with rho = p / (R T) from the
    same aircraft's static pressure and temperature."""

    aircraft: int
    t_s: float
    diff_pressure_pa: float


@dataclass(frozen=True, slots=True)
class GpsSample:
    """HIL_GPS fix of aircraft ``aircraft`` at ``t_s`` (s): geodetic ``lat_rad``, ``lon_rad``, altitude
    above MSL ``alt_m`` and NED velocity ``vel_ned_m_s``; ``fix_type`` as HIL_GPS (< 3: no 3D fix, ignored)."""

    aircraft: int
    t_s: float
    lat_rad: float
    lon_rad: float
    alt_m: float
    vel_ned_m_s: Vec3
    fix_type: int = 3


@dataclass(frozen=True, slots=True)
class EncoderSample:
    """MBA_JOINT_ENCODERS at ``t_s`` (s): ``angles_rad`` (phi, theta) of every non-root aircraft relative
    to its parent, in the order of q[7:] (docs/conventions.md), 2 (N - 1) values; NaN where dropped out."""

    t_s: float
    angles_rad: Sequence[float]


Sample = ImuSample | BaroSample | AirspeedSample | GpsSample | EncoderSample
"""Any input message of the estimator."""


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """Health of one kind of sensor, one entry per row (aircraft; joints for the encoders).

    ``fresh``: a sample arrived within the last SENS_STALE_PER sample periods; ``frozen``: the output
    has repeated (to well below its noise) for ``frozen_samples`` samples; ``fault``: the innovation has
    failed its chi-square gate (EKF_GATE_SIGMA) ``reject_samples`` times in a row; for a gyro: its
    estimated bias is beyond ``gyro_bias_limit_rad_s`` (with 2 sigma margin) or a recent joint
    inconsistency (or, for the main aircraft, a common shift of all relative biases) was attributed to it;
    for an encoder: its joint had to be reset to it and no gyro took the blame. ``used``: fused by the filters this step.
    ``test_ratio``: last normalised innovation squared / gate (< 1 passes); ``nis``: its low-passed mean
    (about the measurement's degrees of freedom when the filter is consistent).
    """

    fresh: np.ndarray
    frozen: np.ndarray
    fault: np.ndarray
    used: np.ndarray
    test_ratio: np.ndarray
    nis: np.ndarray


@dataclass(frozen=True, slots=True)
class Estimate:
    """State estimate at ``t_s`` (s). Per aircraft (rows k = 0..N-1): 3-2-1 Euler angles ``euler_rad``
    (roll, pitch, yaw), bias-corrected body rates ``rates_body_rad_s`` and the estimated gyro biases
    ``gyro_bias_rad_s``. Formation (main aircraft CG): NED ``position_ned_m`` relative to the origin
    (``origin_lat_rad``, ``origin_lon_rad``, ``origin_alt_m``), ``lat_rad``, ``lon_rad``, ``altitude_m``
    above MSL, ``velocity_ned_m_s``, ``ground_speed_m_s``, ``ground_course_rad``, ``heading_rad`` (main
    aircraft yaw), true ``airspeed_m_s``, ``wind_ned_m_s`` (down component 0).

    1-sigma uncertainties: ``attitude_std_rad`` (roll, pitch, yaw of the main aircraft),
    ``position_std_m``, ``velocity_std_m_s`` (NED), ``wind_std_m_s`` (N, E).

    Flags: ``*_valid`` per quantity; ``dead_reckoning`` (no usable GPS: position from airspeed, heading
    and wind); ``heading_source`` ("mag", "gps_course" or "gyro"); ``airspeed_source`` ("pitot",
    "gps_wind" = |v - wind| without pitot, or "none"); ``valid`` = attitude, velocity, position and
    altitude all valid. ``health`` maps "gyro", "accel", "mag", "baro", "airspeed", "gps", "encoder" to
    their :class:`SensorHealth`. ``formation_yaw_rate_rad_s``: the formation's yaw rate (rad/s, main
    aircraft's body z), the mean of every usable gyro's rate in the main aircraft's axes (the formation
    yaws as one body), what the turn loop and the inner law's r channel fly on.
    """

    t_s: float
    euler_rad: np.ndarray
    rates_body_rad_s: np.ndarray
    gyro_bias_rad_s: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    lat_rad: float
    lon_rad: float
    altitude_m: float
    heading_rad: float
    ground_course_rad: float
    ground_speed_m_s: float
    airspeed_m_s: float
    wind_ned_m_s: np.ndarray
    origin_lat_rad: float
    origin_lon_rad: float
    origin_alt_m: float
    attitude_std_rad: np.ndarray
    position_std_m: np.ndarray
    velocity_std_m_s: np.ndarray
    wind_std_m_s: np.ndarray
    attitude_valid: bool
    heading_valid: bool
    velocity_valid: bool
    position_valid: bool
    altitude_valid: bool
    airspeed_valid: bool
    wind_valid: bool
    dead_reckoning: bool
    heading_source: str
    airspeed_source: str
    valid: bool
    health: Mapping[str, SensorHealth]
    formation_yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True, slots=True)
class Demand:
    """What the active flight mode asks of the control laws this loop (published by autopilot.modes).

    ``kind`` selects the path through the cascade:

    - ``"guidance"``: altitude and heading laws hold ``altitude_m`` (m above MSL), ``heading_rad``
      (true heading, rad, NED: 0 north, pi/2 east) and ``airspeed_m_s`` (true airspeed, m/s);
    - ``"attitude"``: the inner loop holds the formation's pitch ``pitch_rad`` (rad, of the reference
      aircraft, absolute, not relative to trim) and the bank loop the bank ``bank_rad`` (rad, right wing
      down positive) at ``airspeed_m_s``;
    - ``"manual"``: no laws; ``manual`` holds the law inputs (deviations from trim, rad / N, in the order
      of the controller's input names) passed straight to the mixer;
    - ``"trim"``: no laws; the trim commands are held (before the estimate is trustworthy, or disarmed).
    """

    kind: str
    altitude_m: float = float("nan")
    heading_rad: float = float("nan")
    airspeed_m_s: float = float("nan")
    pitch_rad: float = float("nan")
    bank_rad: float = float("nan")
    manual: tuple = ()
