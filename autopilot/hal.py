"""Hardware abstraction: MAVLink sensor messages in, typed samples out (the flight code's only view).

HIL_SENSOR (``id`` = aircraft index) gives an :class:`ImuSample` every time and, as its
``fields_updated`` bits say, a :class:`BaroSample` and an :class:`AirspeedSample`; HIL_GPS gives a
:class:`GpsSample`; MBA_JOINT_ENCODERS an :class:`EncoderSample`. Units are converted to SI here
(hPa -> Pa, degE7 -> rad, mm -> m, cm/s -> m/s, deg C -> K). Truth messages are ignored: the flight code
cannot tell SITL from hardware.
"""

from __future__ import annotations

import math

from .messages import AirspeedSample, BaroSample, EncoderSample, GpsSample, ImuSample

# HIL_SENSOR fields_updated bits (MAVLink HIL_SENSOR_UPDATED_FLAGS)
ACC = 0b111
GYRO = 0b111 << 3
MAG = 0b111 << 6
ABS_PRESSURE = 1 << 9
DIFF_PRESSURE = 1 << 10
TEMPERATURE = 1 << 12


def decode(msg, n_aircraft: int) -> list:
    """Typed samples of one MAVLink message (empty for anything that is not a sensor message)."""
    kind = msg.get_type()
    if kind == "HIL_SENSOR":
        k = int(msg.id)
        if not 0 <= k < n_aircraft:
            return []
        t = msg.time_usec / 1e6
        f = int(msg.fields_updated)
        out = [ImuSample(k, t, (msg.xgyro, msg.ygyro, msg.zgyro) if f & GYRO else None,
                         (msg.xacc, msg.yacc, msg.zacc) if f & ACC else None,
                         (msg.xmag, msg.ymag, msg.zmag) if f & MAG else None)]
        if f & ABS_PRESSURE:
            temp = msg.temperature + 273.15 if f & TEMPERATURE else math.nan
            out.append(BaroSample(k, t, msg.abs_pressure * 100.0, temp))
        if f & DIFF_PRESSURE:
            out.append(AirspeedSample(k, t, msg.diff_pressure * 100.0))
        return out
    if kind == "HIL_GPS":
        k = int(msg.id)
        if not 0 <= k < n_aircraft or msg.fix_type < 3:
            return []
        return [GpsSample(k, msg.time_usec / 1e6, math.radians(msg.lat / 1e7), math.radians(msg.lon / 1e7),
                          msg.alt / 1000.0, (msg.vn / 100.0, msg.ve / 100.0, msg.vd / 100.0), int(msg.fix_type))]
    if kind == "MBA_JOINT_ENCODERS":
        return [EncoderSample(msg.time_usec / 1e6, tuple(msg.angles[: msg.count]))]
    return []


def decode_frame(frame, n_aircraft: int) -> list:
    """All typed samples of a link frame (``frame.messages`` maps message types to lists)."""
    out = []
    for kind in ("HIL_SENSOR", "HIL_GPS", "MBA_JOINT_ENCODERS"):
        for m in frame.messages.get(kind, []):
            out.extend(decode(m, n_aircraft))
    return out
