"""Airframe parameter files (``params/airframes/*.toml``): schema, validating loader and mass geometry.

The files hold degrees and other edge units, always named in the key (``limit_deg``); the dataclass
fields mirror the keys one to one, and the ``*_rad`` / ``*_t`` properties give the SI values.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

GAUSS_T = 1e-4
"""Tesla per gauss."""


class AirframeError(ValueError):
    """An airframe file (or override) that cannot be accepted; the message names file, key and reason."""


@dataclass(frozen=True)
class Key:
    """Schema entry of one parameter.

    ``kind`` is "float" (int accepted), "int", "str" or "int_list" (non-empty, distinct ints; the bounds
    apply to every element). A bound is a number or the dotted name of another key of the same file.
    """

    kind: str
    unit: str
    doc: str
    gt: float | str | None = None
    ge: float | str | None = None
    lt: float | str | None = None
    le: float | str | None = None
    required: bool = True


_FRACTION = {"gt": 0.0, "lt": 1.0}
_POSITIVE = {"gt": 0.0}
_NONNEGATIVE = {"ge": 0.0}
_AIRCRAFT = {"ge": 1, "le": "formation.n_aircraft"}

SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("str", "-", "short name of the airframe"),
        "description": Key("str", "-", "one-line description"),
    },
    "formation": {
        "n_aircraft": Key("int", "-", "number N of coupled aircraft, numbered 1..N from the left tip", ge=1),
        "main_aircraft": Key("int", "-", "1-based main aircraft: bank, yaw, airspeed, left pitch", **_AIRCRAFT),
        "right_pitch_reference": Key("int", "-", "1-based aircraft giving the right-side pitch", **_AIRCRAFT),
        "gps_aircraft": Key("int_list", "-", "1-based aircraft carrying a GPS receiver", **_AIRCRAFT),
    },
    "design_point": {
        "altitude_m": Key("float", "m", "design altitude above sea level", ge=-500.0, le=86000.0),
        "airspeed_m_s": Key("float", "m/s", "design true airspeed", **_POSITIVE),
        "lift_coefficient": Key("float", "-", "design lift coefficient", gt=0.0, le="wing.cl_max"),
        "max_latitude_deg": Key("float", "deg", "highest mission latitude (north or south)", ge=0.0, le=90.0),
    },
    "wing": {
        "span_m": Key("float", "m", "span of one aircraft's (rectangular) wing", **_POSITIVE),
        "chord_m": Key("float", "m", "wing chord", **_POSITIVE),
        "sweep_deg": Key("float", "deg", "wing sweep", gt=-60.0, lt=60.0),
        "zero_lift_angle_deg": Key("float", "deg", "zero-lift angle of attack of the section", ge=-20.0, le=20.0),
        "cl_max": Key("float", "-", "maximum lift coefficient", gt=0.0, le=5.0),
        "cd0": Key("float", "-", "zero-lift drag coefficient", ge=0.0, lt=1.0),
        "flap_chord_fraction": Key("float", "-", "flap (aileron) chord / wing chord, flap over the half span",
                                   **_FRACTION),
        "outer_dihedral_deg": Key("float", "deg", "dihedral of the outer aircraft (1 and N), tip up",
                                  ge=-30.0, le=30.0),
        "crank_semispan_fraction": Key("float", "-", "crank position / formation semi-span N*span/2",
                                       **_FRACTION),
    },
    "horizontal_tail": {
        "area_m2": Key("float", "m^2", "horizontal tail area", **_POSITIVE),
        "span_m": Key("float", "m", "horizontal tail span", **_POSITIVE),
        "arm_m": Key("float", "m", "tail quarter chord behind the wing quarter chord", **_POSITIVE),
        "elevator_chord_fraction": Key("float", "-", "elevator chord / tail chord", **_FRACTION),
        "height_m": Key("float", "m", "tail plane (and fin root) above the wing plane", ge=0.0, le=100.0),
    },
    "vertical_tail": {
        "area_m2": Key("float", "m^2", "vertical tail area", **_POSITIVE),
        "height_m": Key("float", "m", "vertical tail height", **_POSITIVE),
        "arm_m": Key("float", "m", "fin quarter chord behind the wing quarter chord", **_POSITIVE),
        "rudder_chord_fraction": Key("float", "-", "rudder chord / fin chord", **_FRACTION),
    },
    "mass": {
        "mass_kg": Key("float", "kg", "mass of one aircraft", **_POSITIVE),
        "cg_chord_fraction": Key("float", "-", "CG behind the leading edge / chord, mid span, wing plane",
                                 **_FRACTION),
        "ixx_kg_m2": Key("float", "kg m^2", "roll inertia about the own CG, body axes", **_POSITIVE),
        "iyy_kg_m2": Key("float", "kg m^2", "pitch inertia about the own CG, body axes", **_POSITIVE),
        "izz_kg_m2": Key("float", "kg m^2", "yaw inertia about the own CG, body axes", **_POSITIVE),
        "ixz_kg_m2": Key("float", "kg m^2", "product of inertia Ixz (enters the tensor as -Ixz)"),
    },
    "joint": {
        "chord_fraction": Key("float", "-", "joint point behind the leading edge / chord, at the tip",
                              **_FRACTION),
    },
    "engine": {
        "thrust_min_n": Key("float", "N", "minimum thrust (along body x through the CG)", **_NONNEGATIVE),
        "thrust_max_n": Key("float", "N", "maximum thrust", gt="engine.thrust_min_n"),
        "time_constant_s": Key("float", "s", "first-order thrust lag", **_POSITIVE),
    },
    "actuators": {
        "limit_deg": Key("float", "deg", "symmetric deflection limit of every surface", gt=0.0, le=90.0),
        "rate_limit_deg_s": Key("float", "deg/s", "deflection rate limit", **_POSITIVE),
        "bandwidth_rad_s": Key("float", "rad/s", "natural frequency of the second-order actuator", **_POSITIVE),
        "damping": Key("float", "-", "damping ratio of the second-order actuator", **_POSITIVE),
    },
    "sensors": {
        "imu_rate_hz": Key("float", "Hz", "gyro and accelerometer sample rate", **_POSITIVE),
        "gyro_noise_deg_s": Key("float", "deg/s", "gyro white noise, 1 sigma per sample", **_NONNEGATIVE),
        "gyro_bias_walk_deg_s_per_sqrt_s": Key("float", "deg/s/sqrt(s)", "gyro bias random-walk intensity",
                                               **_NONNEGATIVE),
        "accel_noise_m_s2": Key("float", "m/s^2", "accelerometer white noise, 1 sigma per sample",
                                **_NONNEGATIVE),
        "accel_bias_m_s2": Key("float", "m/s^2", "accelerometer constant bias, 1 sigma per axis",
                               **_NONNEGATIVE),
        "mag_rate_hz": Key("float", "Hz", "magnetometer sample rate", **_POSITIVE),
        "mag_noise_gauss": Key("float", "gauss", "magnetometer white noise, 1 sigma per sample", **_NONNEGATIVE),
        "baro_rate_hz": Key("float", "Hz", "static pressure sample rate", **_POSITIVE),
        "baro_noise_m": Key("float", "m", "static pressure noise as altitude equivalent, 1 sigma",
                            **_NONNEGATIVE),
        "airspeed_rate_hz": Key("float", "Hz", "pitot airspeed sample rate", **_POSITIVE),
        "airspeed_noise_m_s": Key("float", "m/s", "pitot airspeed noise, 1 sigma", **_NONNEGATIVE),
        "gps_rate_hz": Key("float", "Hz", "GPS fix rate", **_POSITIVE),
        "gps_position_noise_m": Key("float", "m", "GPS position noise per axis, 1 sigma", **_NONNEGATIVE),
        "gps_velocity_noise_m_s": Key("float", "m/s", "GPS velocity noise per axis, 1 sigma", **_NONNEGATIVE),
        "encoder_rate_hz": Key("float", "Hz", "joint angle encoder sample rate", **_POSITIVE),
        "encoder_resolution_deg": Key("float", "deg", "joint angle encoder quantisation step", **_NONNEGATIVE),
    },
    "airfoil": {
        "name": Key("str", "-", "wing section (airfoil) name"),
        "polar_file": Key("str", "-", "section polar table in params/polars (tools/section_polar.py)"),
        "reynolds": Key("float", "-", "chord Reynolds number of the polar (design point)", **_POSITIVE),
        "source": Key("str", "-", "where the coordinates and the polar come from"),
    },
    "joint_stops": {
        "roll_deg": Key("float", "deg", "mechanical stop of every joint's relative roll phi, +-", gt=0.0, le=180.0),
        "pitch_deg": Key("float", "deg", "mechanical stop of every joint's relative pitch theta, +-", gt=0.0, le=90.0),
        "source": Key("str", "-", "where the stops come from (paper, design basis, or the assumption)"),
    },
    "reference": {
        "total_span_m": Key("float", "m", "whole-formation span (paper Table 1)", **_POSITIVE),
        "aspect_ratio": Key("float", "-", "whole-formation aspect ratio", **_POSITIVE),
        "total_mass_kg": Key("float", "kg", "whole-formation mass", **_POSITIVE),
        "required_energy_j": Key("float", "J", "required energy", **_POSITIVE),
        "payload_kg": Key("float", "kg", "total payload mass", **_POSITIVE),
        "payload_power_w": Key("float", "W", "required payload power", **_POSITIVE),
    },
}
"""Every key of an airframe file, by section ("" = top level)."""

OPTIONAL_SECTIONS = frozenset({"reference", "airfoil", "joint_stops"})
"""Sections that may be absent; when present, their required keys are required."""
UNHASHED_SECTIONS = frozenset({"joint_stops"})
"""Sections of the plant alone (where the SITL declares a departure), left out of the configuration hash:
the laws do not depend on them, so a committed controller stays valid when they change."""


def _deg(value: float) -> float:
    return math.radians(value)


@dataclass(frozen=True)
class Formation:
    """[formation]; see SCHEMA for the meaning of each field."""

    n_aircraft: int
    main_aircraft: int
    right_pitch_reference: int
    gps_aircraft: tuple[int, ...]


@dataclass(frozen=True)
class DesignPoint:
    """[design_point]."""

    altitude_m: float
    airspeed_m_s: float
    lift_coefficient: float
    max_latitude_deg: float

    @property
    def max_latitude_rad(self) -> float:
        return _deg(self.max_latitude_deg)


@dataclass(frozen=True)
class Wing:
    """[wing], per aircraft."""

    span_m: float
    chord_m: float
    sweep_deg: float
    zero_lift_angle_deg: float
    cl_max: float
    cd0: float
    flap_chord_fraction: float
    outer_dihedral_deg: float
    crank_semispan_fraction: float

    @property
    def sweep_rad(self) -> float:
        return _deg(self.sweep_deg)

    @property
    def zero_lift_angle_rad(self) -> float:
        return _deg(self.zero_lift_angle_deg)

    @property
    def outer_dihedral_rad(self) -> float:
        return _deg(self.outer_dihedral_deg)


@dataclass(frozen=True)
class HorizontalTail:
    """[horizontal_tail]."""

    area_m2: float
    span_m: float
    arm_m: float
    elevator_chord_fraction: float
    height_m: float


@dataclass(frozen=True)
class VerticalTail:
    """[vertical_tail]."""

    area_m2: float
    height_m: float
    arm_m: float
    rudder_chord_fraction: float


@dataclass(frozen=True)
class Mass:
    """[mass], per aircraft."""

    mass_kg: float
    cg_chord_fraction: float
    ixx_kg_m2: float
    iyy_kg_m2: float
    izz_kg_m2: float
    ixz_kg_m2: float


@dataclass(frozen=True)
class Joint:
    """[joint]."""

    chord_fraction: float


@dataclass(frozen=True)
class Engine:
    """[engine]."""

    thrust_min_n: float
    thrust_max_n: float
    time_constant_s: float


@dataclass(frozen=True)
class Actuators:
    """[actuators], every control surface."""

    limit_deg: float
    rate_limit_deg_s: float
    bandwidth_rad_s: float
    damping: float

    @property
    def limit_rad(self) -> float:
        return _deg(self.limit_deg)

    @property
    def rate_limit_rad_s(self) -> float:
        return _deg(self.rate_limit_deg_s)


@dataclass(frozen=True)
class Sensors:
    """[sensors], per aircraft."""

    imu_rate_hz: float
    gyro_noise_deg_s: float
    gyro_bias_walk_deg_s_per_sqrt_s: float
    accel_noise_m_s2: float
    accel_bias_m_s2: float
    mag_rate_hz: float
    mag_noise_gauss: float
    baro_rate_hz: float
    baro_noise_m: float
    airspeed_rate_hz: float
    airspeed_noise_m_s: float
    gps_rate_hz: float
    gps_position_noise_m: float
    gps_velocity_noise_m_s: float
    encoder_rate_hz: float
    encoder_resolution_deg: float

    @property
    def gyro_noise_rad_s(self) -> float:
        return _deg(self.gyro_noise_deg_s)

    @property
    def gyro_bias_walk_rad_s_per_sqrt_s(self) -> float:
        return _deg(self.gyro_bias_walk_deg_s_per_sqrt_s)

    @property
    def mag_noise_t(self) -> float:
        return self.mag_noise_gauss * GAUSS_T

    @property
    def encoder_resolution_rad(self) -> float:
        return _deg(self.encoder_resolution_deg)


@dataclass(frozen=True)
class Airfoil:
    """[airfoil]: the wing section and its polar (used by the 'polar' aerodynamic model)."""

    name: str
    polar_file: str
    reynolds: float
    source: str

    def polar(self):
        """The section polar (:class:`autopilot.interface.polar.SectionPolar`), read once per file."""
        from autopilot.interface.polar import load_polar_cached

        return load_polar_cached(self.polar_file)


AERO_MODELS = ("linear", "polar")
"""Aerodynamic models: 'linear' = the paper's lattice (no stall, one C_D0); 'polar' = strips follow the
section polar of [airfoil] (stall, profile drag per strip; sitl.models.vlm; README, Aerodynamics)."""


@dataclass(frozen=True)
class Reference:
    """[reference]: whole-formation paper numbers, for cross-checks only."""

    total_span_m: float
    aspect_ratio: float
    total_mass_kg: float
    required_energy_j: float
    payload_kg: float
    payload_power_w: float


@dataclass(frozen=True)
class JointStops:
    """[joint_stops]: the relative roll and pitch at which a joint hits its mechanical stop (a departure)."""

    roll_deg: float
    pitch_deg: float
    source: str

    @property
    def roll_rad(self) -> float:
        return _deg(self.roll_deg)

    @property
    def pitch_rad(self) -> float:
        return _deg(self.pitch_deg)


SECTION_CLASSES: dict[str, type] = {
    "formation": Formation,
    "design_point": DesignPoint,
    "wing": Wing,
    "horizontal_tail": HorizontalTail,
    "vertical_tail": VerticalTail,
    "mass": Mass,
    "joint": Joint,
    "engine": Engine,
    "actuators": Actuators,
    "sensors": Sensors,
    "airfoil": Airfoil,
    "reference": Reference,
    "joint_stops": JointStops,
}


@dataclass(frozen=True)
class Airframe:
    """A validated airframe file.

    ``source`` is the file read; ``config_hash`` the sha256 hex of the canonical JSON of the validated
    content (sorted keys, ints given for floats normalised), so comments and layout do not change it.
    """

    name: str
    description: str
    formation: Formation
    design_point: DesignPoint
    wing: Wing
    horizontal_tail: HorizontalTail
    vertical_tail: VerticalTail
    mass: Mass
    joint: Joint
    engine: Engine
    actuators: Actuators
    sensors: Sensors
    airfoil: Airfoil | None
    reference: Reference | None
    source: Path
    config_hash: str
    aero_model: str = "linear"
    """'linear' or 'polar' (AERO_MODELS): a choice of plant model, not of the vehicle, so not hashed;
    'polar' by default when the file has an [airfoil]; :func:`with_aero` picks the other"""
    joint_stops: JointStops | None = None
    """[joint_stops] (None: the joints have no stops; a departure is then only the plant leaving its range)"""

    @property
    def n(self) -> int:
        """Number of aircraft N."""
        return self.formation.n_aircraft

    @property
    def root_index(self) -> int:
        """0-based index of the main (root) aircraft."""
        return self.formation.main_aircraft - 1


def airframes_dir() -> Path:
    """Folder of the shipped airframe files: ``$MBA_PARAMS_DIR/airframes`` or the repository's ``params/airframes``."""
    params = os.environ.get("MBA_PARAMS_DIR")
    base = Path(params) if params else Path(__file__).resolve().parents[2] / "params"
    return base / "airframes"


def list_airframes() -> list[str]:
    """Names (file stems) of the airframes in :func:`airframes_dir`, sorted."""
    folder = airframes_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def load_airframe(name_or_path: str | os.PathLike[str]) -> Airframe:
    """Load and validate an airframe: a bare name ("hale10") from :func:`airframes_dir`, or a path."""
    path = _resolve(name_or_path)
    if path.is_dir():
        raise AirframeError(f"{path}: is a folder, not an airframe file (give a name of {airframes_dir()} "
                            "or a .toml file)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise AirframeError(f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise AirframeError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        content = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        at = re.search(r"at line (\d+), column (\d+)", str(exc))
        where = f"{path}:{at.group(1)}:{at.group(2)}" if at else str(path)
        raise AirframeError(f"{where}: TOML syntax error: {exc}") from None
    return _build(content, path, str(path), text)


def with_overrides(airframe: Airframe, overrides: Mapping[str, Any]) -> Airframe:
    """A copy of ``airframe`` with values replaced by dotted key ({"formation.n_aircraft": 3}), re-validated."""
    content = _content(airframe)
    origin = f"{airframe.source} (with overrides)"
    for dotted, value in overrides.items():
        section, _, key = dotted.rpartition(".")
        if section and section not in SCHEMA:
            raise AirframeError(f"{origin}: {dotted}: unknown section [{section}]{_suggest(section, SCHEMA)}")
        target = content.setdefault(section, {}) if section else content
        target[key] = value
    built = _build(content, airframe.source, origin)
    return with_aero(built, airframe.aero_model) if built.airfoil is not None else built


def formation_mass_geometry(af: Airframe) -> dict[str, np.ndarray]:
    """Mass properties and joint points of every aircraft for the dynamics.

    Returns ``mass`` (N,) kg; ``inertia`` (N, 3, 3) kg m^2 about each CG in its body axes,
    [[Ixx, 0, -Ixz], [0, Iyy, 0], [-Ixz, 0, Izz]]; ``joint_left``, ``joint_right`` (N, 3) m, each
    aircraft's left / right wing-tip joint point relative to its CG in its body axes; ``wing_roll_rad`` (N,)
    the roll of each wing about body x (right tip down positive): +dihedral for aircraft 1, -dihedral for
    aircraft N when N >= 3, else 0. Body axes stay level; only the wing plane is tilted.

    Raises NotImplementedError for a dihedral whose crank does not sit at the joint inboard of the outer
    aircraft (e.g. hale10's 0.8 with N = 3: set ``wing.crank_semispan_fraction`` to (N-2)/N or the
    dihedral to 0).
    """
    n = af.n
    half_span_m = af.wing.span_m / 2.0
    x_m = -(af.joint.chord_fraction - af.mass.cg_chord_fraction) * af.wing.chord_m
    ixz = af.mass.ixz_kg_m2
    tensor = np.array([[af.mass.ixx_kg_m2, 0.0, -ixz], [0.0, af.mass.iyy_kg_m2, 0.0], [-ixz, 0.0, af.mass.izz_kg_m2]])
    roll = _wing_roll_rad(af)
    y_m = half_span_m * np.cos(roll)
    z_m = half_span_m * np.sin(roll)
    xs = np.full(n, x_m)
    return {
        "mass": np.full(n, af.mass.mass_kg),
        "inertia": np.repeat(tensor[np.newaxis], n, axis=0),
        "joint_left": np.column_stack([xs, -y_m, -z_m]),
        "joint_right": np.column_stack([xs, y_m, z_m]),
        "wing_roll_rad": roll,
    }


def _wing_roll_rad(af: Airframe) -> np.ndarray:
    """Wing roll (N,) rad of every aircraft; see :func:`formation_mass_geometry`."""
    n, span_m = af.n, af.wing.span_m
    roll = np.zeros(n)
    gamma = af.wing.outer_dihedral_rad
    if n < 3 or gamma == 0.0:
        return roll
    crank_m = af.wing.crank_semispan_fraction * n * span_m / 2.0
    inner_joint_m = (n / 2.0 - 1.0) * span_m
    if not math.isclose(crank_m, inner_joint_m, rel_tol=0.0, abs_tol=1e-6 * span_m):
        raise NotImplementedError(
            f"{af.source}: wing.crank_semispan_fraction = {af.wing.crank_semispan_fraction:g} puts the crank "
            f"{crank_m:.6g} m from the centre, not at the joint inboard of the outer aircraft "
            f"({inner_joint_m:.6g} m, fraction {(n - 2) / n:.6g}); only a dihedral of the whole outer "
            f"aircraft is modelled")
    roll[0], roll[-1] = gamma, -gamma
    return roll


def _resolve(name_or_path: str | os.PathLike[str]) -> Path:
    text = os.fspath(name_or_path)
    if isinstance(name_or_path, os.PathLike) or "/" in text or os.sep in text or text.endswith(".toml"):
        return Path(text)
    path = airframes_dir() / f"{text}.toml"
    if not path.is_file():
        known = list_airframes()
        raise AirframeError(f"{path}: no airframe named '{text}'{_suggest(text, known)} (known: {', '.join(known)})")
    return path


def _suggest(word: str, candidates) -> str:
    match = difflib.get_close_matches(word, list(candidates), n=1)
    return f"; did you mean '{match[0]}'?" if match else ""


def _content(af: Airframe) -> dict[str, Any]:
    """The validated content of ``af`` as a plain dict (the form that is hashed)."""
    content: dict[str, Any] = {"name": af.name, "description": af.description}
    for section in SECTION_CLASSES:
        obj = getattr(af, section)
        if obj is not None:
            content[section] = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(obj).items()}
    return content


class _Invalid(Exception):
    """A refused value: dotted key and reason (turned into AirframeError with the file by _build)."""

    def __init__(self, dotted: str, reason: str):
        super().__init__(dotted, reason)
        self.dotted, self.reason = dotted, reason


def key_line(text: str, dotted: str) -> int:
    """1-based line of ``dotted`` ("section.key", "key" at the top level, or "section") in an airframe
    file's TOML ``text``: the key's own line, else its section's header; 0 when neither is there."""
    section, _, key = dotted.split("/")[0].rpartition(".")
    if not section and key in SCHEMA and key:
        section, key = key, ""
    current, header = "", 0
    for i, line in enumerate(text.splitlines(), 1):
        m = re.match(r"\s*\[\s*([A-Za-z0-9_.-]+)\s*\]", line)
        if m:
            current = m.group(1)
            if current == section:
                header = i
            continue
        if key and current == section and re.match(rf"\s*{re.escape(key)}\s*=", line):
            return i
    return header


def _build(content: Mapping[str, Any], source: Path, origin: str, text: str | None = None) -> Airframe:
    try:
        clean = _validate(content)
    except _Invalid as exc:
        line = key_line(text, exc.dotted) if text is not None else 0
        raise AirframeError(f"{origin}{f':{line}' if line else ''}: {exc.dotted}: {exc.reason}") from None
    hashed = {k: v for k, v in clean.items() if k not in UNHASHED_SECTIONS}
    digest = hashlib.sha256(
        json.dumps(hashed, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()).hexdigest()
    sections = {}
    for section, cls in SECTION_CLASSES.items():
        values = clean.get(section)
        sections[section] = None if values is None else cls(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    if sections["airfoil"] is not None:
        from autopilot.interface.polar import PolarError

        try:
            sections["airfoil"].polar()
        except PolarError as exc:
            raise AirframeError(f"{origin}: airfoil.polar_file: {exc}") from None
    return Airframe(name=clean["name"], description=clean["description"], **sections,
                    source=source, config_hash=digest,
                    aero_model="polar" if sections["airfoil"] is not None else "linear")


def with_aero(airframe: Airframe, model: str | None) -> Airframe:
    """The airframe with the aerodynamic model ``model`` ('linear' | 'polar'; None: unchanged)."""
    if model is None or model == airframe.aero_model:
        return airframe
    if model not in AERO_MODELS:
        raise AirframeError(f"unknown aerodynamic model {model!r}: expected one of {', '.join(AERO_MODELS)}")
    if model == "polar" and airframe.airfoil is None:
        raise AirframeError(f"{airframe.source}: the 'polar' aerodynamic model needs an [airfoil] section")
    return dataclasses.replace(airframe, aero_model=model)


def _validate(content: Mapping[str, Any]) -> dict[str, Any]:
    """Check ``content`` against SCHEMA; return it with normalised types (int -> float where float)."""
    top = SCHEMA[""]
    for key, value in content.items():
        if key in top:
            continue
        if key not in SCHEMA:
            raise _Invalid(key, f"unknown section or key{_suggest(key, [*top, *(s for s in SCHEMA if s)])}")
        if not isinstance(value, Mapping):
            raise _Invalid(key, f"expected a table [{key}], got {type(value).__name__} {value!r}")
    clean: dict[str, Any] = {}
    for section, keys in SCHEMA.items():
        if not section:
            table, prefix = {k: v for k, v in content.items() if k in top}, ""
        elif section in content:
            table, prefix = content[section], f"{section}."
        elif section in OPTIONAL_SECTIONS:
            continue
        else:
            raise _Invalid(section, f"missing required section [{section}]")
        out = {}
        for key, value in table.items():
            if key not in keys:
                raise _Invalid(prefix + key, f"unknown key in [{section}]{_suggest_key(key, section)}")
            out[key] = _coerce(value, keys[key], prefix + key)
        for key, spec in keys.items():
            if spec.required and key not in out:
                raise _Invalid(prefix + key, f"missing required key ({spec.doc}, {spec.unit})")
        if section:
            clean[section] = out
        else:
            clean.update(out)
    for section, keys in SCHEMA.items():
        for key, value in (clean.get(section, {}) if section else {}).items():
            _check_bounds(value, keys[key], f"{section}.{key}", clean)
    _check_inertia(clean["mass"])
    return clean


def _suggest_key(key: str, section: str) -> str:
    """Closest key of ``section``, else the closest key of any section (dotted)."""
    hint = _suggest(key, SCHEMA[section])
    if hint:
        return hint
    dotted = {k: f"{s}.{k}" for s, keys in SCHEMA.items() if s and s != section for k in keys}
    match = difflib.get_close_matches(key, list(dotted), n=1)
    return f"; did you mean '{dotted[match[0]]}'?" if match else ""


def _coerce(value: Any, spec: Key, dotted: str) -> Any:
    """Type-check one value; int is accepted (and converted) where float is expected, bool never."""
    got = f"got {type(value).__name__} {value!r}"
    if spec.kind == "str":
        if not isinstance(value, str):
            raise _Invalid(dotted, f"wrong type: expected a string, {got}")
        return value
    if spec.kind == "int_list":
        if not isinstance(value, (list, tuple)) or not value or any(
                isinstance(v, bool) or not isinstance(v, int) for v in value):
            raise _Invalid(dotted, f"wrong type: expected a non-empty list of integers, {got}")
        if len(set(value)) != len(value):
            raise _Invalid(dotted, f"entries must be distinct, {got}")
        return list(value)
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Invalid(dotted, f"wrong type: expected an integer, {got}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(dotted, f"wrong type: expected a number ({spec.unit}), {got}")
    if not math.isfinite(value):
        raise _Invalid(dotted, f"non-physical value: must be finite, {got}")
    return float(value)


_BOUND_TESTS = {
    "gt": (">", lambda v, b: v > b),
    "ge": (">=", lambda v, b: v >= b),
    "lt": ("<", lambda v, b: v < b),
    "le": ("<=", lambda v, b: v <= b),
}


def _check_bounds(value: Any, spec: Key, dotted: str, clean: Mapping[str, Any]) -> None:
    for name, (symbol, test) in _BOUND_TESTS.items():
        bound = getattr(spec, name)
        if bound is None:
            continue
        if isinstance(bound, str):
            ref_section, ref_key = bound.split(".")
            limit = clean[ref_section][ref_key]
            text = f"{bound} = {limit}"
        else:
            limit, text = bound, f"{bound}"
        for v in value if isinstance(value, list) else [value]:
            if not test(v, limit):
                raise _Invalid(dotted, f"non-physical value {v!r}: must be {symbol} {text} ({spec.doc}, {spec.unit})")


def _check_inertia(mass: Mapping[str, float]) -> None:
    """The inertia tensor must be positive definite with principal moments obeying the triangle inequality."""
    ixz = mass["ixz_kg_m2"]
    tensor = np.array([[mass["ixx_kg_m2"], 0.0, -ixz], [0.0, mass["iyy_kg_m2"], 0.0], [-ixz, 0.0, mass["izz_kg_m2"]]])
    p = np.linalg.eigvalsh(tensor)
    if p[0] <= 0.0 or p[0] + p[1] < p[2] * (1.0 - 1e-9):
        raise _Invalid("mass.ixx_kg_m2/iyy_kg_m2/izz_kg_m2/ixz_kg_m2",
                       f"non-physical inertia tensor, principal moments {p.tolist()} kg m^2 "
                       "(need all > 0 and each <= the sum of the other two)")
