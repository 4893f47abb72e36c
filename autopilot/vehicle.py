"""The vehicle as ground stations see it: flight code, flight modes, mission, arming and parameters.

One :meth:`Vehicle.loop` per autopilot period: the estimator runs, the active mode turns the estimate
into a :class:`autopilot.messages.Demand`, the flight code turns that into actuator commands. No I/O:
the process (:mod:`autopilot.process`) feeds sensor samples in, sends commands out and hands ground-
station messages to :mod:`autopilot.gcs.server`.

Arming: the formation is airborne from the first SITL frame (a HALE aircraft is not launched in SITL),
so the vehicle arms itself once its estimate is ready (``FlightCode.ready``), as a mid-air start.
Disarming in flight is refused unless forced (COMPONENT_ARM_DISARM param2 = 21196); disarmed, the
surfaces hold trim and the engines idle at their minimum thrust.
"""

from __future__ import annotations

import time
from collections import deque
from pathlib import Path

import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.channels import CHANNELS_PER_AIRCRAFT, THRUST
from autopilot.interface.mavlink import dialect as d

from .executive import LoopStats
from .flight import FlightCode, law_limits
from .inner_loop import NonFiniteError
from .messages import Demand, GpsSample
from .mission import Mission
from .modes import ModeManager
from .params import ParamStore

VERSION = (0, 2, 0)
"""Flight software version (major, minor, patch), reported in AUTOPILOT_VERSION."""

CAPABILITIES = (d.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | d.MAV_PROTOCOL_CAPABILITY_MISSION_INT | d.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | d.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
"""What AUTOPILOT_VERSION claims: float parameters with integer values float-cast (PARAM_ENCODE_C_CAST, as
ArduPilot), mission and command INT, MAVLink 2. Message signing is supported too (autopilot.gcs.signing)
but common.xml has no capability bit for it."""

_SENSOR_BITS = {"gyro": d.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": d.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                "mag": d.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": d.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
                "airspeed": d.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE, "gps": d.MAV_SYS_STATUS_SENSOR_GPS}
_CONTROL_BITS = (d.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | d.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                 | d.MAV_SYS_STATUS_SENSOR_YAW_POSITION | d.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                 | d.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | d.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                 | d.MAV_SYS_STATUS_AHRS)


def _demand_finite(demand: Demand) -> bool:
    """Whether the values a demand's kind flies on are finite (the others are NaN by default)."""
    if demand.kind == "guidance":
        values = (demand.altitude_m, demand.heading_rad, demand.airspeed_m_s)
    elif demand.kind == "attitude":
        values = (demand.pitch_rad, demand.bank_rad, demand.airspeed_m_s)
    elif demand.kind == "manual":
        values = tuple(demand.manual)
    else:
        return True
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))


class Vehicle:
    """Flight code + modes + mission + arming of one airframe; ``loop(t_s)`` once per period."""

    def __init__(self, af: Airframe, params: ParamStore | None = None, controller_path=None,
                 state_dir: Path | None = None):
        from .gcs.telemetry import TelemetryScheduler

        self.params = params or ParamStore.for_airframe(af.name)
        self.fc = FlightCode(af, self.params, controller_path=controller_path)
        self.apm_compat = bool(self.params["GCS_APM_COMPAT"])
        self.mission = Mission(home_item=self.apm_compat)
        fc = self.fc
        self.modes = ModeManager(self.params, af.n * af.wing.span_m / 2.0, mission=self.mission,
                                 theta_trim_rad=fc.theta_trim, law_names=fc.names,
                                 law_limits=law_limits(af, fc.names, fc.trim),
                                 design_airspeed_m_s=af.design_point.airspeed_m_s)
        self.telemetry = TelemetryScheduler()
        from .overload import OverloadMonitor

        self.overload = OverloadMonitor(self.params, self.params["SCHED_LOOP_RATE"])
        """CPU overload of the real-time loop (autopilot.overload; fed by autopilot.process)."""
        self.state_dir = Path(state_dir) if state_dir else None
        self.armed = False
        self._disarmed_by_gcs = False
        self._bad: dict[str, np.ndarray] = {}
        self.t_s = 0.0
        self.last_gps: GpsSample | None = None
        self.loop_stats = LoopStats(self.fc.dt_s, self.params["SCHED_OVERRUN"])  # the executive records
        self.events: deque[tuple[int, str]] = deque(maxlen=200)
        self.nonfinite_commands = 0
        """Loops whose commands were not finite and were replaced by the last finite ones (:meth:`loop`)."""
        self._nonfinite_run = 0
        self._last_finite: np.ndarray | None = None
        self._boot = time.monotonic()

    @property
    def sysid(self) -> int:
        return int(self.params["SYSID_THISMAV"])

    @property
    def compid(self) -> int:
        return int(self.params["COMPID_THISMAV"])

    # ------------------------------------------------------------------ the loop
    def push(self, samples) -> None:
        """Sensor samples of this frame (autopilot.messages) to the estimator."""
        for s in samples:
            if isinstance(s, GpsSample) and s.aircraft == self.fc.af.root_index:
                self.last_gps = s
        self.fc.push(samples)

    def loop(self, t_s: float) -> np.ndarray:
        """One period at ``t_s`` (s): estimate, mode, laws; returns the 5 N actuator commands, always finite.

        The guard of the actuators: a command vector with a non-finite value (or a non-finite error
        refused by the law, :class:`autopilot.inner_loop.NonFiniteError`) never goes out. Instead the last
        finite commands are held (trim before any), the law is disengaged so that it re-engages bumplessly
        from them on the next finite loop (its outer loops reset), ``nonfinite_commands`` counts the loop,
        and a STATUSTEXT (CRITICAL) says so once per episode, another (INFO) when the commands are finite
        again. A flight mode's demand with a non-finite value it flies on (:func:`_demand_finite`) is
        refused the same way before it reaches the laws (whose limits would turn a NaN into a limit)."""
        try:
            c = self._loop(t_s)
            why = "" if np.all(np.isfinite(c)) else "command"
        except NonFiniteError as exc:
            c, why = None, exc.what
        if not why:
            if self._nonfinite_run:
                self.event(d.MAV_SEVERITY_INFO, f"commands finite again after {self._nonfinite_run} loops")
                self._nonfinite_run = 0
            self._last_finite = c.copy()
            return c
        self.nonfinite_commands += 1
        if not self._nonfinite_run:
            self.event(d.MAV_SEVERITY_CRITICAL, f"non-finite {why}: holding last commands")
        self._nonfinite_run += 1
        held = (self._last_finite if self._last_finite is not None else self.fc.trim).copy()
        fc = self.fc
        fc.commands, fc.engaged = held.copy(), False
        fc.outer.reset(0.0)
        return held

    def _loop(self, t_s: float) -> np.ndarray:
        self.t_s = t_s
        est = self.fc.estimate(t_s)
        ready = self.fc.ready
        if ready and not self.armed and not self._disarmed_by_gcs:
            self.armed = True
            self.event(d.MAV_SEVERITY_INFO, "armed: estimate ready, laws engaging")
        self._announce_health(est)
        demand = self.modes.step(t_s, est, ready)
        for sev, text in self.modes.pop_events():
            self.event(sev, text)
        if not _demand_finite(demand):
            raise NonFiniteError(f"non-finite {demand}", what="demand")
        if not self.armed:
            c = self.fc.step(t_s, Demand("trim")).copy()
            if self._disarmed_by_gcs:
                c[THRUST::CHANNELS_PER_AIRCRAFT] = self.fc.af.engine.thrust_min_n
            return c
        return self.fc.step(t_s, demand)

    def pop_reached(self) -> list[int]:
        """Mission items reached since the last call (for MISSION_ITEM_REACHED)."""
        return self.modes.pop_reached()

    def set_mission(self, mission: Mission) -> None:
        """A new mission (uploaded or cleared) replaces the one flown."""
        self.mission = mission
        self.modes.set_mission(mission)

    def _announce_health(self, est) -> None:
        """STATUSTEXT when a sensor of an aircraft goes bad (stale, frozen, failing its innovation gate)
        and when it recovers; the estimator has already left it out."""
        for name, h in est.health.items():
            bad = ~h.fresh | h.frozen | h.fault
            old = self._bad.get(name)
            self._bad[name] = bad.copy()
            if old is None or old.shape != bad.shape or not self.fc.ready:
                continue  # the state at start-up is the reference, not news
            what = "joint" if name == "encoder" else "aircraft"
            for k in np.flatnonzero(bad & ~old):
                why = "stale" if not h.fresh[k] else "frozen" if h.frozen[k] else "inconsistent"
                self.event(d.MAV_SEVERITY_WARNING, f"{name} {what} {k + 1}: {why}, not used")
            for k in np.flatnonzero(old & ~bad):
                self.event(d.MAV_SEVERITY_INFO, f"{name} {what} {k + 1}: healthy again")

    # ------------------------------------------------------------------ arming
    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.armed:
            return True, ""
        if not self.fc.ready:
            return False, "estimate not ready"
        self.armed, self._disarmed_by_gcs = True, False
        self.event(d.MAV_SEVERITY_INFO, "armed")
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, ""
        if not force:
            return False, "in flight: disarming stops the engines (force with param2 = 21196)"
        self.armed, self._disarmed_by_gcs = False, True
        self.event(d.MAV_SEVERITY_CRITICAL, "disarmed in flight by the ground station: engines idle")
        return True, ""

    # ------------------------------------------------------------------ what telemetry reads
    def event(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for the ground stations."""
        self.events.append((int(severity), text))

    def statustext(self, severity: int, text: str):
        return d.MAVLink_statustext_message(int(severity), text.encode()[:50])

    def time_boot_ms(self) -> int:
        return int(self.t_s * 1000.0) & 0xFFFFFFFF

    def loop_summary(self):
        return self.loop_stats.summary()

    def system_status(self) -> int:
        est = self.fc.last_estimate
        if est is None or not self.fc.ready:
            return d.MAV_STATE_BOOT if est is None else d.MAV_STATE_CALIBRATING
        if not est.attitude_valid:
            return d.MAV_STATE_EMERGENCY
        if getattr(self.modes, "failsafe", False):
            return d.MAV_STATE_CRITICAL
        return d.MAV_STATE_ACTIVE if self.armed else d.MAV_STATE_STANDBY

    def sensor_bits(self) -> tuple[int, int]:
        """SYS_STATUS (present, healthy) bit masks from the estimator's sensor health."""
        est = self.fc.last_estimate
        present = sum(_SENSOR_BITS.values()) | _CONTROL_BITS
        if est is None:
            return present, 0
        healthy = 0
        for name, bit in _SENSOR_BITS.items():
            h = est.health.get(name)
            if h is not None and bool(np.all(h.fresh & ~h.fault)):
                healthy |= bit
        if self.armed and est.attitude_valid:
            healthy |= _CONTROL_BITS & ~d.MAV_SYS_STATUS_AHRS
        if est.attitude_valid:
            healthy |= d.MAV_SYS_STATUS_AHRS
        return present, healthy

    def airspeed_error_m_s(self) -> float:
        est, oc = self.fc.last_estimate, self.fc.last_outer
        if est is None or oc is None:
            return 0.0
        return float(oc.airspeed - est.airspeed_m_s)

    def autopilot_version(self):
        v = VERSION[0] << 24 | VERSION[1] << 16 | VERSION[2] << 8 | 255  # FIRMWARE_VERSION_TYPE_OFFICIAL
        cfg = bytes.fromhex(self.fc.af.config_hash[:16]) if len(self.fc.af.config_hash) >= 16 else bytes(8)
        return d.MAVLink_autopilot_version_message(CAPABILITIES, v, 0, 0, 0, list(cfg), [0] * 8, [0] * 8, 0, 0,
                                                   int.from_bytes(cfg, "big"))
