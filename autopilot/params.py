"""Autopilot parameters: every one defined once, with name, unit, range, default and description.

Names follow the MAVLink limit of 16 characters. Values are stored as floats; an ``integer`` parameter
holds integral values only and is announced as MAV_PARAM_TYPE_INT32 (:attr:`ParamDef.mav_type`, the
value float-cast as ArduPilot sends it), every other one as REAL32. Angles are in degrees at this edge
(as ground stations show them) and converted to SI by the modules that read them (``ParamStore.si``).

Files: MAVProxy/Mission Planner ``.parm`` text, one ``NAME VALUE`` (or ``NAME,VALUE``) per line, ``#``
comments. A bad file is refused with the file, the line and the reason, and changes nothing; saving
writes a temporary file and renames it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from autopilot.interface.atomic import atomic_write


@dataclass(frozen=True)
class ParamDef:
    """One parameter: name (<= 16 chars), unit, inclusive range, default, description.

    ``at_start``: the code reads it once, when the flight code starts (a change takes effect at the next
    start); ``readonly``: fixed (its default), every other value refused. Both are said in :attr:`doc`."""

    name: str
    unit: str
    min: float
    max: float
    default: float
    description: str
    integer: bool = False
    at_start: bool = False
    readonly: bool = False

    @property
    def mav_type(self) -> int:
        """The MAV_PARAM_TYPE announced: INT32 for an integer parameter, REAL32 otherwise (ArduPilot
        announces its storage width, INT8/INT16/INT32; one width here, as every value fits INT32 and
        MAVSDK's ``get_param_int`` reads INT32)."""
        return MAV_PARAM_TYPE_INT32 if self.integer else MAV_PARAM_TYPE_REAL32

    @property
    def doc(self) -> str:
        """The description with how the code reads it (read at start, read-only)."""
        tags = [t for t, on in (("read-only", self.readonly), ("read at start", self.at_start)) if on]
        return self.description + (f" ({', '.join(tags)})" if tags else "")


DEG = math.pi / 180.0
MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32 = 6, 9
"""common.xml MAV_PARAM_TYPE values (kept here: the parameter table imports no MAVLink)."""
GATE_SIGMA_0999 = 3.2905267314918945
"""The gate in standard deviations whose two-sided normal probability is 0.999 (norm.isf(0.0005))."""

DEFINITIONS: tuple[ParamDef, ...] = (
    ParamDef("SYSID_THISMAV", "-", 1, 255, 1, "MAVLink system id of the vehicle", True, at_start=True),
    ParamDef("COMPID_THISMAV", "-", 1, 255, 1, "MAVLink component id of the autopilot", True, at_start=True),
    ParamDef("SCHED_LOOP_RATE", "Hz", 10, 400, 100, "rate of the flight-code loop; the committed discrete "
             "controller's sample time fixes it (a controller of another rate is refused)", True, readonly=True),
    ParamDef("SCHED_OVERRUN", "-", 1.0, 5.0, 1.2, "a loop longer than this many periods is an overrun",
             at_start=True),
    ParamDef("SCHED_OVR_PCT", "%", 1.0, 100.0, 20.0, "share of late loops (overrun or missed deadline) over "
             "SCHED_OVR_WIN that declares a CPU overload (cleared below half of it; autopilot.overload)",
             at_start=True),
    ParamDef("SCHED_OVR_WIN", "s", 0.1, 60.0, 2.0, "window of the late-loop share", at_start=True),
    ParamDef("SCHED_OVR_FS", "-", 0, 1, 1, "on a CPU overload: 0 announce only, 1 announce and shed "
             "ground-station work (a quarter of its time budget, telemetry at half rate)", True, at_start=True),
    ParamDef("WASHOUT_TD", "s", 0.01, 10.0, 0.2, "time constant of the yaw-rate washout T_D s/(T_D s+1)"),
    ParamDef("BANK_K", "1/s", 0.0, 20.0, 0.0, "bank loop integral gain dxi_bank/dt = K (Phi_cmd - Phi), used "
             "only with a controller file without PI bank gains (mba design: bank_kp, bank_ki); the paper's 2 "
             "destabilises the committed inner loops, and any K > 0 leaves a slow divergence on hale10"),
    ParamDef("BANK_LIM", "deg", 0.1, 10.0, 2.1, "largest bank command (its coordinated turn, 0.62 deg/s at "
             "hale10's 33.15 m/s, also sets the heading reference's turn rate; both within YAW_RATE_MAX)"),
    ParamDef("XI_BANK_LIM", "deg", 0.1, 10.0, 5.0, "largest differential pitch command xi_bank"),
    ParamDef("YAW_I_BAND", "deg/s", 0.0, 5.0, 0.0, "integral separation of the turn loop (a law that holds the "
             "bank): its integrator runs only while the yaw-rate error is within this band, so a turn entry or "
             "reversal does not wind it up; 0: always"),
    ParamDef("BANK_REF_TAU", "s", 0.0, 200.0, 0.0, "time constant of the lag on the turn feed-forward in the bank "
             "reference a law that holds the bank is given under guidance (Phi_cmd - Phi_ff + LP(Phi_ff); the "
             "heading feedback is never lagged): the law's own yaw-rate channel banks the formation in a turn "
             "entry, and the sum then overshoots Phi_cmd; 0: Phi_cmd itself. Stick (FBWA) bank commands are "
             "never shaped"),
    ParamDef("BANK_REF_TAU_OUT", "s", 0.0, 200.0, 0.0, "time constant of the same lag while the turn "
             "feed-forward's magnitude falls (the turn's stop, a reversal's first half): the lagged share then "
             "decays toward the feed-forward (toward 0 when its sign changes) with this; 0: it follows at once. "
             "A lag as long on the stop as on the entry holds the law's bank reference up for BANK_REF_TAU after "
             "the heading reference has stopped, while the turn loop stops the yaw: a skid"),
    ParamDef("RUDD_DT_K", "N/deg", 0.0, 100.0, 0.0, "yaw allocation: the rudder command beyond the rudder's "
             "travel is flown as differential thrust, this many N (each side, +-) per degree beyond it (the "
             "thrust difference of the same yaw moment; sitl.design.allocation); 0: off (autopilot.allocation)"),
    ParamDef("RUDD_DT_MAX", "N", 0.0, 1000.0, 0.0, "largest differential thrust of the yaw allocation (each "
             "side's change; within the room the common thrust leaves the engines, which keeps priority); 0: off"),
    ParamDef("RUDD_DT_TRAVEL", "-", 0.5, 1.0, 1.0, "share of the rudder's travel the yaw allocation flies before "
             "the differential thrust takes over; the rest of the travel follows the differential's limit (a "
             "reserve off the stop while the engines have room); 1: the differential only beyond the whole travel"),
    ParamDef("PITCH_LIM", "deg", 0.1, 10.0, 2.0, "largest pitch command about trim (altitude law, FBWA stick); "
             "hale10's 40 N of spare thrust per engine sustain only a 0.58 deg climb: beyond it pitch trades airspeed"),
    ParamDef("ALT_ERR_FULL", "m", 0.5, 100.0, 5.0, "altitude error that commands the full pitch limit"),
    ParamDef("TECS_SPDWEIGHT", "-", 0.0, 2.0, 0.0, "speed weight w of the pitch law (as ArduPilot's TECS): pitch "
             "corrects the energy balance (2 - w) dH - w (V/g) dV over 2; 0: pitch holds height only, 1: height "
             "and speed equally, 2: speed only"),
    ParamDef("TECS_THR_HGT", "-", 0.0, 2.0, 0.0, "share of the height error the airspeed loop (thrust) answers: "
             "the inner loop's airspeed reference rises by TECS_THR_HGT (g/V) dH, the total-energy error as a "
             "speed, within TECS_THR_VLIM"),
    ParamDef("TECS_THR_HDOT", "s", 0.0, 100.0, 0.0, "damping of the height term TECS_THR_HGT: it answers the "
             "height error ahead by this time at the present climb rate, dH - TECS_THR_HDOT dH/dt (neither term acts "
             "under an attitude demand, which holds no altitude)"),
    ParamDef("TECS_THR_VLIM", "m/s", 0.0, 10.0, 1.0, "largest change of the airspeed reference from the height "
             "error (TECS_THR_HGT)"),
    ParamDef("ALT_RATE_MAX", "m/s", 0.0, 20.0, 0.25, "largest climb or descent rate of the altitude reference: a "
             "new altitude target is approached along a ramp at this rate, within what the spare thrust sustains "
             "(hale10: about 0.34 m/s), so the climb does not trade the airspeed margin; 0: the target is a step"),
    ParamDef("HDG_K", "-", 0.01, 5.0, 0.25, "heading law gain: Phi_cmd = HDG_K (Psi_cmd - Psi)"),
    ParamDef("HDG_FF", "-", 0.0, 2.0, 1.0, "turn feed-forward on the bank command: + HDG_FF x the bank of a "
             "coordinated turn at the heading reference's rate, atan(r_ref V / g)"),
    ParamDef("TURN_V_FF", "-", 0.0, 2.0, 1.0, "turn feed-forward on the airspeed reference: + TURN_V_FF x half "
             "span x the coordinated yaw rate at the commanded bank (keeps the inner wing tip's airspeed)"),
    ParamDef("AIRSPD_DEC", "m/s/s", 0.0, 10.0, 0.01, "largest rate at which the airspeed reference comes back "
             "down (after a turn's feed-forward or a lower speed command); 0: no limit"),
    ParamDef("NAV_WIND_TAU", "s", 0.0, 3600.0, 120.0, "time constant of the lag on the wind estimate guidance "
             "crabs into (track following, loiter): the estimator reads sideslip as wind, and an unfiltered crab "
             "closes a heading -> skid -> wind loop (hale10's mission legs oscillated, 80 s period); 0: the "
             "estimate itself"),
    ParamDef("TURN_ACC", "deg/s/s", 0.0, 10.0, 0.1, "largest change of the heading reference's rate (its turn "
             "starts and stops in YAW_RATE_MAX / TURN_ACC seconds); 0: the rate jumps to the turn rate"),
    ParamDef("YAW_RATE_MAX", "deg/s", 0.05, 5.0, 0.64, "largest formation yaw rate (local-airspeed margin)"),
    ParamDef("AIRSPD_MARGIN", "m/s", 0.1, 10.0, 1.198, "allowed drop of local airspeed anywhere on the span"),
    ParamDef("AIRSPD_CRUISE", "m/s", 0.0, 100.0, 0.0, "commanded true airspeed; 0: the airframe's design airspeed "
             "(hale10 33.15, demo3 14)"),
    ParamDef("LOITER_RAD", "m", 10.0, 100000.0, 4000.0, "loiter radius (enlarged to what the yaw-rate and bank limits allow in the wind)"),
    ParamDef("WP_RADIUS", "m", 1.0, 10000.0, 200.0, "distance at which a waypoint counts as reached"),
    ParamDef("FS_GCS_TIMEOUT", "s", 0.5, 600.0, 5.0, "ground-station heartbeat loss before the failsafe"),
    ParamDef("FS_POS_TIMEOUT", "s", 0.0, 60.0, 3.0, "position estimate invalid this long before AUTO, GUIDED, "
             "LOITER and RTL fall back to CRUISE (short navigation-filter restarts are flown through)"),
    ParamDef("FS_GCS_ACTION", "-", 0, 2, 1, "GCS failsafe: 0 continue, 1 loiter, 2 return to launch", True),
    ParamDef("EKF_SETTLE_S", "s", 0.0, 120.0, 10.0, "estimates valid this long before the laws engage"),
    # estimation (autopilot/estimation/): gates, monitors, and the sensors' noise and rates as the
    # estimator assumes them (datasheet-like figures, 1 sigma per sample at the sensor's rate)
    ParamDef("EKF_GATE_SIGMA", "-", 1.0, 20.0, GATE_SIGMA_0999, "innovation gate in standard deviations: "
             "an innovation of k dof is refused when its NIS exceeds the chi-square quantile of the probability "
             "P(|N(0,1)| < EKF_GATE_SIGMA) (default: probability 0.999)"),
    ParamDef("SENS_STALE_PER", "-", 1.0, 100.0, 3.0, "sensor stale after this many missed sample periods "
             "(of the sensor's own rate)"),
    ParamDef("EKF_GYRO_NSE", "deg/s", 0.0001, 10.0, 0.1, "gyro white noise", at_start=True),
    ParamDef("EKF_GBIAS_NSE", "deg/s/sqrt(s)", 0.0, 1.0, 0.001, "gyro bias random-walk intensity", at_start=True),
    ParamDef("EKF_ACC_NSE", "m/s^2", 0.0001, 10.0, 0.05, "accelerometer white noise", at_start=True),
    ParamDef("EKF_MAG_NSE", "gauss", 0.00001, 1.0, 0.005, "magnetometer white noise", at_start=True),
    ParamDef("EKF_ALT_NSE", "m", 0.001, 100.0, 0.5, "barometric altitude noise (static pressure as altitude)",
             at_start=True),
    ParamDef("EKF_EAS_NSE", "m/s", 0.001, 10.0, 0.1, "pitot airspeed noise", at_start=True),
    ParamDef("EKF_POS_NSE", "m", 0.01, 100.0, 1.5, "GPS position noise", at_start=True),
    ParamDef("EKF_VEL_NSE", "m/s", 0.001, 10.0, 0.1, "GPS velocity noise", at_start=True),
    ParamDef("EKF_ENC_RES", "deg", 0.0001, 5.0, 0.05, "joint encoder resolution (quantisation step)",
             at_start=True),
    ParamDef("SENS_IMU_RATE", "Hz", 1, 1000, 100, "IMU (gyro, accelerometer) sample rate", True, at_start=True),
    ParamDef("SENS_MAG_RATE", "Hz", 1, 1000, 50, "magnetometer sample rate", True, at_start=True),
    ParamDef("SENS_BARO_RATE", "Hz", 1, 1000, 50, "barometer sample rate", True, at_start=True),
    ParamDef("SENS_ARSP_RATE", "Hz", 1, 1000, 50, "pitot sample rate", True, at_start=True),
    ParamDef("SENS_GPS_RATE", "Hz", 1, 100, 5, "GPS fix rate", True, at_start=True),
    ParamDef("SENS_ENC_RATE", "Hz", 1, 1000, 100, "joint encoder sample rate", True, at_start=True),
    # mission protocol (autopilot/gcs/mission_protocol.py)
    ParamDef("MIS_ITEM_TIMEOUT", "s", 0.2, 30.0, 1.5, "mission upload: wait for an item before requesting it again"),
    ParamDef("MIS_ITEM_RETRIES", "-", 0, 20, 5, "mission upload: repeated requests before the upload is given up",
             True),
    # flight modes and navigation (autopilot/modes/, autopilot/navigation.py)
    ParamDef("INITIAL_MODE", "-", 0, 15, 7, "mode engaged once the estimate is ready: 0 MANUAL, 5 FBWA, "
             "7 CRUISE, 10 AUTO, 11 RTL, 12 LOITER, 15 GUIDED (ArduPlane numbers)", True),
    ParamDef("LOITER_CCW", "-", 0, 1, 0, "loiter direction: 0 clockwise, 1 counter-clockwise "
             "(mission items and reposition: the sign of their radius)", True),
    ParamDef("RTL_ALT", "m", -1.0, 30000.0, -1.0, "return-to-launch altitude above home; "
             "negative: keep the altitude of entry"),
    ParamDef("AIRSPD_DEV_MAX", "m/s", 0.0, 10.0, 1.198, "largest commanded airspeed change from "
             "AIRSPD_CRUISE (the design's range of interest)"),
    ParamDef("NAV_ALT_MIN", "m", -500.0, 50000.0, 0.0, "lowest altitude (MSL) a command or mission may ask"),
    ParamDef("NAV_ALT_MAX", "m", -500.0, 50000.0, 30000.0, "highest altitude (MSL) a command or mission may ask"),
    # stick input by RC_CHANNELS_OVERRIDE (autopilot/modes/manager.py): ArduPilot's channel map and timeout
    ParamDef("RCMAP_ROLL", "-", 1, 18, 1, "RC_CHANNELS_OVERRIDE channel of the roll stick", True),
    ParamDef("RCMAP_PITCH", "-", 1, 18, 2, "RC_CHANNELS_OVERRIDE channel of the pitch stick (high PWM: "
             "stick back, nose up)", True),
    ParamDef("RCMAP_THROTTLE", "-", 1, 18, 3, "RC_CHANNELS_OVERRIDE channel of the throttle (1500 us: trim "
             "thrust in MANUAL, the speed target in FBWA)", True),
    ParamDef("RCMAP_YAW", "-", 1, 18, 4, "RC_CHANNELS_OVERRIDE channel of the rudder", True),
    ParamDef("RC_OVERRIDE_TIME", "s", -1.0, 120.0, 3.0, "RC override given up this long after the last "
             "RC_CHANNELS_OVERRIDE (the sticks centred, announced); -1: never; 0: overrides ignored"),
    ParamDef("GCS_APM_COMPAT", "-", 0, 1, 1, "1: HEARTBEAT says ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA), so ground "
             "stations use ArduPlane mode names and send a home item at mission seq 0; 0: generic autopilot, no "
             "home item", True, at_start=True),
)

BY_NAME = {p.name: p for p in DEFINITIONS}


class ParamError(ValueError):
    """A refused parameter value or file (the message says which and why)."""


def cruise_airspeed_m_s(params, design_airspeed_m_s: float) -> float:
    """AIRSPD_CRUISE, or the airframe's design airspeed (m/s) when it is 0."""
    v = params["AIRSPD_CRUISE"]
    return float(v) if v > 0 else float(design_airspeed_m_s)


def airframe_defaults_path(airframe_name: str) -> Path:
    """``params/airframes/NAME.parm``: the airframe's own parameter defaults, applied over the built-in ones
    (as ArduPilot SITL's ``Tools/autotest/default_params/<frame>.parm``); the file need not exist."""
    from autopilot.interface.airframe import airframes_dir

    return airframes_dir() / f"{airframe_name}.parm"


class ParamStore:
    """Current values of every parameter (degrees at this edge), validated on every change."""

    def __init__(self):
        self.values = {p.name: float(p.default) for p in DEFINITIONS}

    @classmethod
    def for_airframe(cls, airframe_name: str) -> "ParamStore":
        """The built-in defaults with the airframe's defaults file over them (:func:`airframe_defaults_path`;
        a bad file is refused naming file, line and reason)."""
        store = cls()
        path = airframe_defaults_path(airframe_name)
        if path.is_file():
            store.load_parm(path)
        return store

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def si(self, name: str) -> float:
        """The value in SI: degrees -> rad (deg, deg/s, deg/s/sqrt(s): rad, rad/s, rad/s/sqrt(s))."""
        p = BY_NAME[name]
        v = self.values[name]
        return v * DEG if p.unit.startswith("deg") else v

    def check(self, name: str, value) -> float:
        """The value as stored, or ParamError saying why it is refused."""
        if name not in BY_NAME:
            raise ParamError(f"unknown parameter {name!r}")
        p = BY_NAME[name]
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{name}: not a number: {value!r}") from None
        if not math.isfinite(v):
            raise ParamError(f"{name}: not finite")
        if not p.min <= v <= p.max:
            raise ParamError(f"{name}: {v:g} outside {p.min:g}..{p.max:g} {p.unit}")
        if p.integer and v != round(v):
            raise ParamError(f"{name}: must be an integer, got {v:g}")
        if p.readonly and v != p.default:
            raise ParamError(f"{name}: read-only ({p.default:g} {p.unit})")
        return v

    def set(self, name: str, value) -> float:
        """Check and store one value (ParamError, changing nothing, if refused); returns it as stored."""
        v = self.check(name, value)
        self.values[name] = v
        return v

    def load_parm(self, path) -> int:
        """Load a .parm file: all lines are checked first, then applied (nothing half-applied)."""
        pending = self.read_parm(path)
        self.values.update(pending)
        return len(pending)

    def read_parm(self, path) -> dict[str, float]:
        """Check a .parm file and return its values by name, changing nothing (ParamError naming the
        file, the line and the reason)."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ParamError(f"{path}: cannot read: {exc.strerror}") from None
        pending = {}
        for i, line in enumerate(text.splitlines(), 1):
            body = line.split("#", 1)[0].strip()
            if not body:
                continue
            parts = [s for s in re.split(r"[\s,]+", body) if s]
            if len(parts) != 2:
                raise ParamError(f"{path}:{i}: expected 'NAME VALUE', got {line.strip()!r}")
            try:
                pending[parts[0]] = self.check(parts[0], parts[1])
            except ParamError as exc:
                raise ParamError(f"{path}:{i}: {exc}") from None
        return pending

    def save_parm(self, path) -> None:
        """Write every parameter as a .parm file (temporary file, then rename); each value in the shortest
        form that reads back exactly (9 significant digits, more only when needed)."""
        with atomic_write(path, "w") as fh:
            for p in DEFINITIONS:
                v = self.values[p.name]
                text = f"{v:.9g}"
                fh.write(f"{p.name},{text if float(text) == v else repr(v)}\n")


def reference_markdown() -> str:
    """The parameter reference table for the README, generated from the definitions."""
    rows = ["| name | type | unit | range | default | description |", "| --- | --- | --- | --- | --- | --- |"]
    for p in DEFINITIONS:
        kind = "INT32" if p.integer else "REAL32"
        rows.append(f"| `{p.name}` | {kind} | {p.unit} | {p.min:g} .. {p.max:g} | {p.default:g} | {p.doc} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(reference_markdown())
