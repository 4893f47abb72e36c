"""JSBSim single-rigid-body reference for the N = 1 case of sitl.models.multibody (tests/plant/test_jsbsim_single.py).

The aircraft ``tests/data/jsbsim/aircraft/{rigid,rigid_ixz}`` are bare rigid bodies: no aerodynamics,
propulsion or ground contacts; gravity and the body-axis force/moment of ``<external_reactions>`` (at
the CG) are their only loads. They fly on ``tests/data/jsbsim/planet/flat_earth.xml``: a non-rotating
sphere of 1e10 ft radius whose point-mass gravity is g0 = 9.80665 m/s^2 at the start altitude of
20 km, so that JSBSim's earth is, over a few km, the flat, inertial, uniform-gravity earth of
docs/conventions.md (residual effects < 3e-6 relative, see the planet file).

JSBSim's loads are sampled once per frame: a ``run()`` that advances the time from t to t + dt first
integrates with the accelerations computed in the previous frame and then evaluates the loads (and
the new accelerations) at the new state, time t + dt. :func:`simulate` therefore writes the load
history at t + dt before each ``run()`` (and at t = 0 before ``run_ic()``).

Units: JSBSim works in ft, lbf, slug; everything this module returns is SI (m, s, kg, N, rad) in
body axes (x forward, y right, z down) or local NED about the start point.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import jsbsim
import numpy as np

JSBSIM_ROOT = Path(__file__).resolve().parents[1] / "data" / "jsbsim"
PLANET_FILE = JSBSIM_ROOT / "planet" / "flat_earth.xml"
START_ALTITUDE_M = 20000.0
"""Start altitude (m) at which the planet's gravity equals G0_M_S2."""
G0_M_S2 = 9.80665

FT_M = 0.3048
LBF_N = 4.4482216152605
SLUG_KG = LBF_N / FT_M
SLUG_FT2_KG_M2 = SLUG_KG * FT_M**2
LBF_FT_N_M = LBF_N * FT_M

# JSBSim's default integrators are rectangular Euler for the body rates and the attitude (first
# order); Adams-Bashforth 4 (enum value 5 of FGPropagate::eIntegrateType) is used for all four.
ADAMS_BASHFORTH_4 = 5
INTEGRATOR_PROPERTIES = (
    "simulation/integrator/rate/rotational",
    "simulation/integrator/rate/translational",
    "simulation/integrator/position/rotational",
    "simulation/integrator/position/translational",
)


class RigidBody(NamedTuple):
    """A JSBSim aircraft of tests/data/jsbsim/aircraft and the mass properties its XML encodes.

    ``inertia_kg_m2`` is the inertia tensor about the CG in body axes (kg m^2); its off-diagonal
    elements are minus the products of inertia, e.g. ``inertia[0, 2] = -Ixz``, ``Ixz = int x z dm``.
    """

    model: str
    mass_kg: float
    inertia_kg_m2: np.ndarray


RIGID = RigidBody("rigid", 409.0, np.diag([12000.0, 2200.0, 14000.0]))
IXZ_KG_M2 = 1500.0
"""Product of inertia int x z dm (kg m^2) of ``rigid_ixz`` (the tensor element is -IXZ_KG_M2)."""
RIGID_IXZ = RigidBody("rigid_ixz", 409.0, np.array([[12000.0, 0.0, -IXZ_KG_M2],
                                                   [0.0, 2200.0, 0.0],
                                                   [-IXZ_KG_M2, 0.0, 14000.0]]))

Loads = Callable[[float], tuple[np.ndarray, np.ndarray]]
"""Load history: t (s) -> (force (3,) N at the CG, moment (3,) N m about the CG), body axes."""


class Trajectory(NamedTuple):
    """Sampled JSBSim trajectory, K samples from t = 0."""

    t_s: np.ndarray
    """(K,) s."""
    position_ned_m: np.ndarray
    """(K,3) CG position in the local NED frame at the start point (m)."""
    euler_rad: np.ndarray
    """(K,3) 3-2-1 Euler angles [phi, theta, psi] relative to local NED (rad)."""
    velocity_body_m_s: np.ndarray
    """(K,3) CG velocity relative to the (inertial) earth, body axes (m/s)."""
    rates_body_rad_s: np.ndarray
    """(K,3) angular velocity [p, q, r] relative to the earth, body axes (rad/s)."""


def open_fdm(body: RigidBody, dt_s: float) -> jsbsim.FGFDMExec:
    """Load ``body`` on the flat-earth planet with time step ``dt_s`` (s) and Adams-Bashforth 4."""
    fdm = jsbsim.FGFDMExec(str(JSBSIM_ROOT))
    fdm.set_debug_level(0)
    if not fdm.load_model(body.model):
        raise RuntimeError(f"JSBSim could not load {body.model}")
    if not fdm.load_planet(str(PLANET_FILE), False):
        raise RuntimeError(f"JSBSim could not load {PLANET_FILE}")
    fdm["simulation/gravity-model"] = 0  # point mass GM / r^2 (the planet has no J2)
    for prop in INTEGRATOR_PROPERTIES:
        fdm[prop] = ADAMS_BASHFORTH_4
    fdm.set_dt(dt_s)
    return fdm


def mass_properties(fdm: jsbsim.FGFDMExec) -> tuple[float, np.ndarray]:
    """Mass (kg) and body-axis inertia tensor (kg m^2) as JSBSim holds them.

    ``inertia/ixz-slugs_ft2`` is JSBSim's tensor element (1,3) itself (the XML ``ixz`` with the default
    negated_crossproduct_inertia="true"); test_jsbsim_single checks this against the angular
    acceleration JSBSim produces.
    """
    g = fdm.get_property_value
    inertia = np.array([[g("inertia/ixx-slugs_ft2"), 0.0, g("inertia/ixz-slugs_ft2")],
                        [0.0, g("inertia/iyy-slugs_ft2"), 0.0],
                        [g("inertia/ixz-slugs_ft2"), 0.0, g("inertia/izz-slugs_ft2")]])
    return g("inertia/mass-slugs") * SLUG_KG, inertia * SLUG_FT2_KG_M2


def set_loads(fdm: jsbsim.FGFDMExec, force_body_n, torque_body_n_m) -> None:
    """Write the external body-axis force (N) at the CG and moment (N m) about it."""
    fdm["external_reactions/force/magnitude"] = 1.0
    fdm["external_reactions/moment/magnitude-lbsft"] = 1.0
    for axis, value in zip("xyz", force_body_n):
        fdm[f"external_reactions/force/{axis}"] = value / LBF_N
    for axis, value in zip("lmn", torque_body_n_m):
        fdm[f"external_reactions/moment/{axis}"] = value / LBF_FT_N_M


def set_initial_state(fdm: jsbsim.FGFDMExec, euler_rad, velocity_body_m_s, rates_body_rad_s) -> None:
    """Initial conditions at latitude = longitude = 0, START_ALTITUDE_M; attitude first, so that the
    body velocities set afterwards are kept as given."""
    fdm["ic/lat-geod-deg"] = 0.0
    fdm["ic/long-gc-deg"] = 0.0
    fdm["ic/h-sl-ft"] = START_ALTITUDE_M / FT_M
    for name, value in zip(("phi-rad", "theta-rad", "psi-true-rad"), euler_rad):
        fdm[f"ic/{name}"] = value
    for axis, value in zip("uvw", velocity_body_m_s):
        fdm[f"ic/{axis}-fps"] = value / FT_M
    for axis, value in zip("pqr", rates_body_rad_s):
        fdm[f"ic/{axis}-rad_sec"] = value


def _ecef_to_ned(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Rotation matrix ECEF -> local NED at geodetic latitude/longitude (a sphere here)."""
    sl, cl = np.sin(lat_rad), np.cos(lat_rad)
    so, co = np.sin(lon_rad), np.cos(lon_rad)
    return np.array([[-sl * co, -sl * so, cl],
                     [-so, co, 0.0],
                     [-cl * co, -cl * so, -sl]])


def _ecef_m(fdm: jsbsim.FGFDMExec) -> np.ndarray:
    return np.array([fdm[f"position/ecef-{c}-ft"] for c in "xyz"]) * FT_M


def _sample(fdm: jsbsim.FGFDMExec, ecef0_m: np.ndarray, t_ecef_ned: np.ndarray):
    return (fdm.get_sim_time(),
            t_ecef_ned @ (_ecef_m(fdm) - ecef0_m),
            [fdm[f"attitude/{a}-rad"] for a in ("phi", "theta", "psi")],
            [fdm[f"velocities/{a}-fps"] * FT_M for a in "uvw"],
            [fdm[f"velocities/{a}-rad_sec"] for a in "pqr"])


def simulate(body: RigidBody, euler_rad, velocity_body_m_s, rates_body_rad_s, loads: Loads,
             duration_s: float, dt_s: float) -> Trajectory:
    """Fly ``body`` from the given initial attitude (rad), body velocity (m/s) and body rates (rad/s)
    under the load history ``loads`` (plus gravity) for ``duration_s`` s; one sample per JSBSim frame."""
    fdm = open_fdm(body, dt_s)
    set_initial_state(fdm, euler_rad, velocity_body_m_s, rates_body_rad_s)
    set_loads(fdm, *loads(0.0))
    if not fdm.run_ic():
        raise RuntimeError("JSBSim run_ic failed")
    ecef0 = _ecef_m(fdm)
    t_ecef_ned = _ecef_to_ned(fdm["position/lat-geod-rad"], fdm["position/long-gc-rad"])
    samples = [_sample(fdm, ecef0, t_ecef_ned)]
    for k in range(int(round(duration_s / dt_s))):
        set_loads(fdm, *loads((k + 1) * dt_s))
        fdm.run()
        samples.append(_sample(fdm, ecef0, t_ecef_ned))
    t, pos, euler, vel, rates = (np.array(x, dtype=float) for x in zip(*samples))
    return Trajectory(t, pos, euler, vel, rates)
