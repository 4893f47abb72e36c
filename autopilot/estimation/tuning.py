"""Tuning of the estimator: our assumed figures (the sensors' noise and rates are parameters,
:mod:`autopilot.params`: EKF_*_NSE, SENS_*_RATE)."""

import math

FLAT_FRACTION = 0.05 * math.sqrt(2.0)
"""A sample 'repeats' when it differs from the previous one by less than this many sigma per component
(the difference of two live samples has sigma sqrt(2) sigma; P(|d| < 0.05 sqrt 2 sigma) = 0.04)."""
NIS_LOWPASS = 0.05
"""Weight of a new NIS in its low-passed mean (per sample)."""
ACCEL_MODEL_STD_M_S2 = 0.3
"""Unmodelled specific force per aircraft (joint motion, unsteady flight), added to the sensor noise."""
ACCEL_POWER_TAU_S = 5.0
"""Averaging time of the accelerometer innovation power that sets each aircraft's adaptive noise."""
GPS_ACCEL_TAU_S = 2.0
"""Low-pass time constant of the GPS-velocity derivative used as the inertial acceleration in the
accelerometer update (0.1 m/s of velocity noise at 5 Hz gives ~0.16 m/s^2 rms after it)."""
GPS_ACCEL_MAX_GAP_S = 1.0
"""A longer gap between two fixes of a receiver restarts its derivative."""
GPS_ACCEL_SETTLE_S = 2.0 * GPS_ACCEL_TAU_S
"""Running time of a receiver's derivative before it replaces the flight-path model."""
RATE_LOWPASS_TAU_S = 0.2
"""Low-pass time constant of the rates used in the turn correction w x V_air and the lever-arm
velocities w x r (gyro noise times a 100 m arm is 0.2 m/s per sample)."""
AIRSPEED_RATE_TAU_S = 1.0
"""Time constant of the dirty derivative Vdot = (V - V_lp) / tau of the mean pitot airspeed."""
ROOT_BIAS_WALK_FACTOR = 1.0
"""Gyro bias random walk of the root filter / the airframe's (its bias is seen through gravity and the
field only: a larger walk lets unmodelled accelerations leak into the bias)."""
JOINT_BIAS_WALK_FACTOR = 30.0
"""Gyro bias random walk of the joint filters / the airframe's (the encoders see a child's bias well)."""
GYRO_BIAS_INIT_STD_RAD_S = math.radians(0.1)
"""Initial (and re-opened) 1-sigma gyro bias uncertainty."""
ENCODER_NOISE_FACTOR = 2.0
"""Encoder noise / (resolution / sqrt 12): quantisation error is correlated in time, so inflated."""
JOINT_LOCK_STD_RAD = math.radians(0.03)
"""Allowance for relative yaw of a joint (locked in the model)."""
SUBSTITUTE_RATE_STD_RAD_S = math.radians(2.0)
"""Rate noise of an aircraft whose gyro is unusable (rate taken from a neighbour, joint rates unknown)."""
NAV_POSITION_WALK_M_SQRT_S = 0.01
NAV_VELOCITY_WALK_M_S_SQRT_S = 0.2
"""Velocity random walk of the navigation filter: accelerometer bias, attitude error, noise."""
WIND_WALK_M_S_SQRT_S = 0.02
BARO_OFFSET_WALK_M_SQRT_S = 0.01
WIND_INIT_STD_M_S = 3.0
BARO_OFFSET_INIT_STD_M = 3.0
SIDESLIP_STD_RAD = math.radians(2.0)
"""Synthetic sideslip (beta = 0) uncertainty."""
SIDESLIP_PERIOD_S = 0.02
MIN_AIRSPEED_M_S = 5.0
"""Below this air-relative speed, sideslip and airspeed directions are not used."""
ATTITUDE_VALID_STD_RAD = math.radians(2.0)
HEADING_VALID_STD_RAD = math.radians(5.0)
POSITION_VALID_STD_M = 100.0
VELOCITY_VALID_STD_M_S = 2.0
ALTITUDE_VALID_STD_M = 10.0
WIND_VALID_STD_M_S = 2.0
SOURCE_HOLD_S = 1.0
"""A heading source counts as active for this long after its last fused sample."""
FAULT_HOLD_S = 5.0
"""A gyro or encoder is shown faulty for this long after a joint reset was attributed to it."""
ROOT_SHIFT_RAD_S = math.radians(0.1)
"""Common shift of the children's relative gyro biases taken as a root gyro bias step."""
ROOT_SHIFT_TAU_S = 30.0
"""Time constant of the reference relative biases of that test."""
ROOT_SHIFT_WARMUP_S = 10.0
"""The test starts this long after the attitude initialisation (while the biases converge)."""
FAULT_WINDOW_S = 2.0
"""Joint resets this close in time are attributed to one gyro (module docstring)."""
MAG_INIT_WAIT_S = 1.0
