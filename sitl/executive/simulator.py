"""The SITL executive: one fixed-step driver of the plant's models (JSBSim style).

Models, each with one job: actuators (:mod:`sitl.models.actuators`), wind (:mod:`sitl.models.wind`), aerodynamics
(:mod:`sitl.models.vlm` through :mod:`sitl.models.aerodynamics`), gravity and thrust, the multibody equations
(:mod:`sitl.models.multibody`), the atmosphere (:mod:`autopilot.interface.atmosphere`) and the sensors (:mod:`sitl.models.sensors`).
Scenario events (:mod:`sitl.executive.scenario`) are applied at the first step at or after their time.

One step of ``dt_s`` (default 0.01 s):

1. the actuators advance exactly over the step in two halves, giving the surface angles and thrusts at
   the start, middle and end of the step;
2. the wind is sampled at every vortex-lattice collocation point at the start and the middle of the
   step (points moved on with their velocity);
3. classical RK4 of the multibody state with the loads re-evaluated at every stage (stage 1: start
   controls and wind; stages 2, 3: middle; stage 4: end controls, middle wind), compiled into numba
   kernels; the root quaternion is renormalised.

Stage 1 is the exact state derivative at the start of the step; it is computed once, at the end of the
previous step, and gives the truth at that time (accelerations for the accelerometers, joint loads,
local airspeeds). The kinematics computed with the truth (poses, velocities, accelerations:
:meth:`Simulator.body_state`) serve the sensors, the truth messages and the mid-step wind points, so no
step computes them twice. The wind field is compiled into arrays at construction and sampled at the
panels by one kernel (``_wind``: the kernels of :mod:`sitl.models.wind` in :class:`~sitl.models.wind.WindField`'s
order, bit-identical to it); a steady wind needs no sampling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from autopilot.interface.airframe import Airframe
from autopilot.interface.atmosphere import density_kg_m3
from autopilot.interface.channels import index_of
from sitl.analysis.trim import trim
from sitl.executive.scenario import Scenario
from sitl.models import multibody as mb
from sitl.models import vlm
from sitl.models.actuators import ActuatorBank
from sitl.models.sensors import GeodeticReference, SensorSuite, Truth
from sitl.models.wind import DrydenTurbulence, TravellingGust, WindField, _sample_field, _travelling_gust, intensity
from sitl.plant import FlightModel, _rk4_plant, _stage_partials


# --------------------------------------------------------------------------- truth air data
@njit(cache=True)
def _air_data(owner, mid, strip_ptr, n_b, C, v, w, wind_body, wind_ned):
    """Local airspeed of every strip (mean over its panels' bound vortices), mean wind over every
    aircraft's panels (NED) and the true airspeed at every CG with that wind (m/s)."""
    n_p = owner.shape[0]
    speed = np.empty(n_p)
    wind_cg = np.zeros((n_b, 3))
    count = np.zeros(n_b)
    for i in range(n_p):
        k = owner[i]
        r = mid[i]
        vx = v[k, 0] + w[k, 1] * r[2] - w[k, 2] * r[1] - wind_body[i, 0]
        vy = v[k, 1] + w[k, 2] * r[0] - w[k, 0] * r[2] - wind_body[i, 1]
        vz = v[k, 2] + w[k, 0] * r[1] - w[k, 1] * r[0] - wind_body[i, 2]
        speed[i] = math.sqrt(vx * vx + vy * vy + vz * vz)
        for j in range(3):
            wind_cg[k, j] += wind_ned[i, j]
        count[k] += 1.0
    n_s = strip_ptr.shape[0] - 1
    strip_speed = np.empty(n_s)
    for s in range(n_s):
        a, b = strip_ptr[s], strip_ptr[s + 1]
        strip_speed[s] = speed[a:b].mean()
    airspeed = np.empty(n_b)
    for k in range(n_b):
        for j in range(3):
            wind_cg[k, j] /= max(count[k], 1.0)
        ax = v[k, 0] - (C[k, 0, 0] * wind_cg[k, 0] + C[k, 1, 0] * wind_cg[k, 1] + C[k, 2, 0] * wind_cg[k, 2])
        ay = v[k, 1] - (C[k, 0, 1] * wind_cg[k, 0] + C[k, 1, 1] * wind_cg[k, 1] + C[k, 2, 1] * wind_cg[k, 2])
        az = v[k, 2] - (C[k, 0, 2] * wind_cg[k, 0] + C[k, 1, 2] * wind_cg[k, 1] + C[k, 2, 2] * wind_cg[k, 2])
        airspeed[k] = math.sqrt(ax * ax + ay * ay + az * az)
    return strip_speed, wind_cg, airspeed


# --------------------------------------------------------------------------- wind at the panels
@njit(cache=True, inline="always")
def _row_dot(C, k, j, x, i):
    """(C[k] @ x[i])[j], summed in the order of numpy's einsum for these shapes (0 + 2, then 1): the NED
    points and velocities stay bit-identical to those of the numpy expressions they replace."""
    return (C[k, j, 0] * x[i, 0] + C[k, j, 2] * x[i, 2]) + C[k, j, 1] * x[i, 1]


@njit(cache=True)
def _panel_points(pos, C, owner, coll):
    """NED position of every collocation point."""
    n = owner.shape[0]
    pts = np.empty((n, 3))
    for i in range(n):
        k = owner[i]
        for j in range(3):
            pts[i, j] = pos[k, j] + _row_dot(C, k, j, coll, i)
    return pts


@njit(cache=True)
def _wind(wind_args, pts, t_s, owner, turb_on, gain, gain_rate):
    """WindField.wind_ned(t_s, pts, owner) for steady wind, travelling gusts and Dryden turbulence
    (the same kernels of sitl.models.wind, called in the same order)."""
    vecs, gusts, gust_sc, g_table, g_sel, field, sc = wind_args
    steady, origin = vecs[0], vecs[1]
    g_front, g_normal, g_dir = gusts[0], gusts[1], gusts[2]
    g_amp, g_len = gust_sc[0], gust_sc[1]
    dx, y0, dy, c, s = sc[0], sc[1], sc[2], sc[3], sc[4]
    n = pts.shape[0]
    x_air = np.empty((n, 3))  # air-mass coordinates
    wind = np.empty((n, 3))
    for i in range(n):
        for j in range(3):
            x_air[i, j] = pts[i, j] - steady[j] * t_s
            wind[i, j] = steady[j]
    for k in range(g_amp.shape[0]):
        _travelling_gust(x_air, x_air, g_front[k], g_normal[k], g_dir[k], g_amp[k], g_len[k], g_table[k], owner,
                         g_sel[k], wind, wind, False)
    if turb_on:
        _sample_field(field, dx, y0, dy, x_air, x_air, origin, c, s, wind, wind, gain, gain_rate, False)
    return wind


# --------------------------------------------------------------------------- compiled truth and step
@njit(cache=True)
def _truth_stage(mb_args, vlm_args, q, u, c, wind_ned, rho, g, theta0):
    """The stage-1 derivative at (q, u) with controls ``c`` and the wind (NED) at the panels, and everything
    the truth record adds to it in one call: (qdot, udot, force and torque (body axes), strip c_l, polar
    strip rotations, joint force and moment, DCMs body -> NED, v and omega (body), v NED, CG acceleration
    and specific force (body), strip airspeeds, mean wind at every aircraft (NED), CG true airspeeds)."""
    (mass, inertia, parent, order, slot, r_pj, r_cj, cols, ncols) = mb_args
    owner, mid, strip_ptr = vlm_args[0], vlm_args[2], vlm_args[13]
    qd, ud, F, T, cl, flag, wb, theta, P = _stage_partials(mass, inertia, parent, order, slot, r_pj, r_cj, cols,
                                                          ncols, *vlm_args, q, u, c, wind_ned, rho, g, theta0)
    R, C, v, w, V, W, abar, albar = P
    FJ, MJ = mb._joint_loads_from(mass, inertia, parent, order, r_pj, r_cj, cols, ncols, R, w, V, W, abar, albar,
                                  ud, F, T)
    n_b = mass.shape[0]
    strip_speed, wind_cg, airspeed = _air_data(owner, mid, strip_ptr, n_b, C, v, w, wb, wind_ned)
    a, _ = mb._accelerations_from(cols, ncols, V, W, abar, albar, ud)
    vn = np.empty((n_b, 3))
    spec = np.empty((n_b, 3))
    for k in range(n_b):
        for i in range(3):
            vn[k, i] = C[k, i, 0] * v[k, 0] + C[k, i, 1] * v[k, 1] + C[k, i, 2] * v[k, 2]
            spec[k, i] = a[k, i] - g * C[k, 2, i]  # inertial acceleration - gravity, body axes
    return qd, ud, F, T, cl, theta, FJ, MJ, C, v, w, vn, a, spec, strip_speed, wind_cg, airspeed


@njit(cache=True)
def _step_truth(mb_args, vlm_args, wind_args, sampled, steady, turb, q, u, q1d, u1d, d1, d2, w1, rho, g, dt,
                theta, t_end, alt0):
    """One RK4 step (:func:`sitl.plant._rk4_plant`) and the truth at its end (:func:`_truth_stage`) in one
    call: the wind at the end's collocation points (``sampled`` False: the steady wind (NED) alone, else
    ``_wind`` with ``turb`` = (on, gain, gain rate) at ``t_end``), the density at the end's altitude
    (alt0 - pD) and the end controls ``d2``. The strip iteration of the truth starts from ``theta`` (the last
    truth's), as :meth:`Simulator._evaluate_truth` does. Returns (q, u, NED CG positions, the outputs of
    :func:`_truth_stage`)."""
    qn, un = _rk4_plant(mb_args, vlm_args, q, u, q1d, u1d, d1, d2, w1, rho, g, dt, theta)
    pos, C = mb._positions(mb_args[2], mb_args[3], mb_args[4], mb_args[5], mb_args[6], qn)
    owner, coll = vlm_args[0], vlm_args[1]
    if sampled:
        w0 = _wind(wind_args, _panel_points(pos, C, owner, coll), t_end, owner, turb[0] != 0.0, turb[1], turb[2])
    else:
        w0 = np.empty((owner.shape[0], 3))
        for i in range(owner.shape[0]):
            for j in range(3):
                w0[i, j] = steady[j]
    rho_end = density_kg_m3(alt0 - qn[2])
    return (qn, un, pos) + _truth_stage(mb_args, vlm_args, qn, un, d2, w0, rho_end, g, theta)


def _check_events(scenario: Scenario, af: Airframe) -> None:
    """Refuse, before the run, events that the sensors or actuators cannot take (file, line, reason)."""
    from sitl.executive.scenario import ScenarioError

    vector = {"gyro", "accel", "mag"}
    for ev in scenario.events:
        where = f"{scenario.source}:{ev.line}: event {ev.type}"
        p = ev.params
        if ev.type.startswith("sensor_"):
            if p["sensor"] == "encoder" and p["aircraft"] == af.root_index:
                raise ScenarioError(f"{where}: the main aircraft has no joint encoder (it is the root)")
            if ev.type == "sensor_bias":
                want = 3 if p["sensor"] in vector else 6 if p["sensor"] == "gps" else 2 if p["sensor"] == "encoder" else 1
                if len(p["value"]) not in (1, want):
                    raise ScenarioError(f"{where}: a {p['sensor']} bias needs {want} value(s), got {len(p['value'])}")
        if ev.type == "actuator_stuck" and p["channel"].startswith("thrust") and "value_rad" in p:
            raise ScenarioError(f"{where}: an engine sticks at a thrust: use value_n, not value_deg")


# --------------------------------------------------------------------------- executive
@dataclass
class StepTruth:
    """Ground truth at the start of a step (SI; body axes unless named)."""

    t_s: float
    q: np.ndarray
    u: np.ndarray
    udot: np.ndarray
    force_body_n: np.ndarray
    torque_body_n_m: np.ndarray
    joint_force_n: np.ndarray
    joint_moment_n_m: np.ndarray
    controls: np.ndarray
    strip_cl: np.ndarray
    strip_airspeed_m_s: np.ndarray
    airspeed_m_s: np.ndarray
    wind_ned_cg_m_s: np.ndarray


class Simulator:
    """The nonlinear plant of an airframe with actuators, wind, scenario events and sensors."""

    def __init__(self, af: Airframe, seed: int = 0, scenario: Scenario | None = None, dt_s: float = 0.01,
                 home=GeodeticReference(math.radians(40.0), 0.0, 0.0)):
        self.airframe = af
        self.dt_s = float(dt_s)
        self.seed = int(seed)
        self.scenario = scenario
        self.model = FlightModel(af)
        self.formation = self.model.formation
        self.lattice = self.model.aero.lattice
        self.trim = trim(af, self.model)
        self.actuators = ActuatorBank.from_airframe(af)
        self.actuators.reset(self.trim.controls)
        self.q = self.trim.q.copy()
        self.u = self.trim.u.copy()
        self.t_s = 0.0
        self.step_count = 0
        self.g_m_s2 = self.model.g_m_s2
        self.home = GeodeticReference(home.lat_rad, home.lon_rad, af.design_point.altitude_m)
        self.q[0:3] = 0.0  # NED origin at the home point, altitude in home.alt_m
        self._alt0 = float(af.design_point.altitude_m)
        steady = np.asarray(scenario.steady_wind_ned_m_s if scenario else (0.0, 0.0, 0.0), float)
        # start in trim relative to the air: u is the velocity relative to the ground
        self.u[0:3] += mb.body_attitudes(self.formation, self.q)[self.formation.root].T @ steady
        if scenario:
            _check_events(scenario, af)
        rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(2)[1])
        self.wind = self._build_wind(rng)
        self.sensors = SensorSuite.from_airframe(af, seed=self.seed)
        self._events = list(scenario.events) if scenario else []
        self._mb_args = self.formation._all()
        lat = self.lattice
        lat.precompute()
        self._vlm_args = (lat.owner, lat.coll, lat.mid, lat.n_base, lat._hxn, lat._hhn, lat.ctrl, lat.gain,
                          lat.fast_matrix, lat.l, lat._e1xl, lat._e2xl, lat._cd0w, lat.strip_ptr, lat.strip_chord,
                          lat.strip_cl_max, lat.strip_cl_min, lat.n_owners, lat.polar_args)
        self._wing_strips = np.array([lat.surfaces[s].name.startswith("wing") for s in lat.strip_surface])
        self._theta = vlm.NO_START  # polar strips' rotations of the last truth evaluation (warm start)
        self.applied_events: list[tuple[float, str]] = []
        self._wind_args = self._compile_wind(self.wind)
        self._wind_compiled = self.wind
        self.truth = self._evaluate_truth()

    # ------------------------------------------------------------------ construction
    def _panel_points_ned(self, q) -> np.ndarray:
        pos, C = mb.body_poses(self.formation, q)
        lat = self.lattice
        return pos[lat.owner] + np.einsum("nij,nj->ni", C[lat.owner], lat.coll)

    def _build_wind(self, rng) -> WindField:
        s = self.scenario
        steady = s.steady_wind_ned_m_s if s else (0.0, 0.0, 0.0)
        if s is None:
            return WindField(steady)
        C = mb.body_attitudes(self.formation, self.q)
        v_ground = C[self.formation.root] @ self.u[0:3]
        v_air = v_ground - np.asarray(steady)
        path = v_air / np.linalg.norm(v_air)  # the gust front is crossed along the path through the air
        pts = self._panel_points_ned(self.q)
        gusts, windows, sigma = [], [], None
        on_t = None
        for ev in s.events:
            if ev.type == "gust":
                sel = np.isin(self.lattice.owner, ev.params["aircraft"])
                lead = pts[sel][np.argmax(pts[sel] @ path)]  # the chosen aircraft's foremost panel point
                gusts.append(TravellingGust(ev.params["amplitude_m_s"], ev.params["length_m"], ev.t_s,
                                            tuple(lead + v_ground * ev.t_s), tuple(path),
                                            ev.params["direction_ned"], ev.params["aircraft"]))
            elif ev.type == "turbulence_on":
                lv = ev.params["level"]
                level_sigma = intensity(self._alt0, lv) if isinstance(lv, str) else float(lv)
                if sigma is not None and level_sigma != sigma:
                    raise ValueError(f"{s.source}:{ev.line}: one turbulence level per scenario "
                                     f"({sigma} m/s already, {level_sigma} m/s here)")
                sigma = level_sigma
                on_t = ev.t_s if on_t is None else on_t
            elif ev.type == "turbulence_off" and on_t is not None:
                windows.append((on_t, ev.t_s))
                on_t = None
        if on_t is not None:
            windows.append((on_t, math.inf))
        turb = None
        if windows and sigma and sigma > 0.0:
            heading = math.atan2(path[1], path[0])
            turb = DrydenTurbulence(sigma, rng, origin_ned=tuple(self.q[0:3]), heading_rad=heading)
        return WindField(steady, gusts, turb, windows or ((-math.inf, math.inf),))

    # ------------------------------------------------------------------ events
    def _apply_events(self) -> None:
        while self._events and self._events[0].t_s <= self.t_s + 1e-9:
            ev = self._events.pop(0)
            p = ev.params
            if ev.type == "sensor_freeze":
                self.sensors.freeze(p["sensor"], p["aircraft"])
            elif ev.type == "sensor_dropout":
                self.sensors.dropout(p["sensor"], p["aircraft"])
            elif ev.type == "sensor_clear":
                self.sensors.clear(p["sensor"], p["aircraft"])
            elif ev.type == "sensor_bias":
                val = p["value"]
                self.sensors.bias_step(p["sensor"], p["aircraft"], val[0] if len(val) == 1 else np.array(val))
            elif ev.type == "actuator_stuck":
                self.actuators.stick(index_of(p["channel"]), p.get("value_rad", p.get("value_n")))
            elif ev.type == "actuator_free":
                self.actuators.unstick(index_of(p["channel"]))
            self.applied_events.append((self.t_s, ev.type))

    # ------------------------------------------------------------------ stepping
    @staticmethod
    def _compile_wind(wind: WindField) -> tuple | None:
        """The wind field as the arrays of ``_wind`` (steady wind, travelling gusts, Dryden field); None for
        other parts (sampled by WindField itself)."""
        if not all(isinstance(gu, TravellingGust) for gu in wind.gusts) or not (
                wind.turbulence is None or isinstance(wind.turbulence, DrydenTurbulence)):
            return None
        steady = wind.steady_ned.copy()
        n_g = len(wind.gusts)
        tables = [gu._sel.table for gu in wind.gusts]
        width = max([t.size for t in tables if t is not None], default=1)
        front, normal, direction = np.zeros((n_g, 3)), np.zeros((n_g, 3)), np.zeros((n_g, 3))
        amplitude, length = np.zeros(n_g), np.zeros(n_g)
        table = np.zeros((n_g, width), dtype=bool)  # padded with False: "any larger index" stays False
        selective = np.zeros(n_g, dtype=bool)
        for i, gu in enumerate(wind.gusts):
            front[i] = np.asarray(gu.front_point_ned, dtype=float) - steady * gu.start_time_s  # in the air mass
            normal[i], direction[i] = gu._normal, gu._dir
            amplitude[i], length[i] = gu.amplitude_m_s, gu.length_m
            if tables[i] is not None:
                selective[i] = True
                table[i, :tables[i].size] = tables[i]
        tu = wind.turbulence
        if tu is None:
            field, origin, sc = np.zeros((1, 1, 3)), np.zeros(3), [1.0, 0.0, 1.0, 1.0, 0.0]
        else:
            field, origin = tu.field, tu.origin_ned
            sc = [tu.dx_m, tu.y_stations_m[0], tu.dy_m, math.cos(tu.heading_rad), math.sin(tu.heading_rad)]
        return (np.stack([steady, origin]), np.ascontiguousarray(np.stack([front, normal, direction])),
                np.stack([amplitude, length]), table, selective, field, np.array(sc, dtype=float))

    def _turbulence_at(self, t_s: float) -> tuple[bool, float, float]:
        """(turbulence sampled, gain, gain rate) at t_s, as WindField decides."""
        if self.wind.turbulence is None:
            return False, 0.0, 0.0
        gain, rate = self.wind.turbulence_gain(t_s)
        return gain > 0.0 or rate != 0.0, gain, rate

    def _wind_at_points(self, t_s, pos, C, v_ned=None, ahead_s: float = 0.0) -> np.ndarray:
        """Wind (NED) at every collocation point of bodies at positions pos (N,3) m, moved on by ahead_s (s)
        with their CG velocities v_ned (N,3) m/s if given, attitudes C (N,3,3)."""
        if self.wind is not self._wind_compiled:  # a wind field set after construction
            self._wind_args, self._wind_compiled = self._compile_wind(self.wind), self.wind
        lat = self.lattice
        if not self.wind.gusts and self.wind.turbulence is None:  # steady: the same everywhere
            return np.repeat(self.wind.steady_ned[None, :], lat.owner.shape[0], axis=0)
        if v_ned is not None:
            pos = pos + ahead_s * v_ned
        pts = _panel_points(pos, C, lat.owner, lat.coll)
        if self._wind_args is None:
            return np.ascontiguousarray(self.wind.wind_ned(t_s, pts, lat.owner))
        return _wind(self._wind_args, pts, t_s, lat.owner, *self._turbulence_at(t_s))

    def _evaluate_truth(self) -> StepTruth:
        """Truth at the current time from a zero-length look at the stage-1 derivative."""
        c = self.actuators.positions()
        pos, C = mb.body_poses(self.formation, self.q)
        w0 = self._wind_at_points(self.t_s, pos, C)
        rho = density_kg_m3(self._alt0 - self.q[2])
        return self._truth_record(c, pos, _truth_stage(self._mb_args, self._vlm_args, self.q, self.u, c, w0, rho,
                                                       self.g_m_s2, self._theta))

    def _truth_record(self, controls, pos, out) -> StepTruth:
        """The truth and the kinematics of :meth:`body_state` from the output of :func:`_truth_stage`."""
        qd, ud, F, T, cl, theta, FJ, MJ, C, v, w, vn, a, spec, strip_speed, wind_cg, airspeed = out
        self._theta = theta  # the next look starts from it (deterministic: the same sequence, the same start)
        self._stage1 = (qd, ud, controls)
        self._truth_state = (self.q, self.u)
        self._kin = (pos, C, v, w, vn, a, spec)
        return StepTruth(self.t_s, self.q.copy(), self.u.copy(), ud, F, T, FJ, MJ, controls.copy(), cl,
                         strip_speed, airspeed, wind_cg)

    def body_state(self):
        """Kinematics of every aircraft at the truth's time, computed with it (read only): NED positions
        (N,3) m, DCMs body -> NED (N,3,3), v body (N,3) m/s, omega body (N,3) rad/s, v NED (N,3) m/s, CG
        inertial acceleration body (N,3) m/s^2, specific force body (N,3) m/s^2."""
        return self._kin

    def sensor_truth(self) -> Truth:
        """The sensors' view of the current truth (specific force = inertial acceleration - gravity)."""
        pos, C, v, w, vn, acc, spec = self._kin
        return Truth(t_s=self.t_s, position_ned_m=pos, velocity_ned_m_s=vn, dcm_body_to_ned=C, omega_body_rad_s=w,
                     specific_force_body_m_s2=spec, airspeed_m_s=self.truth.airspeed_m_s,
                     joint_angles_rad=self.q[7:].copy(), home=self.home)

    def sample_sensors(self):
        """Sensor samples due now (events due at this time act first, so a fault shows from its time)."""
        self._apply_events()
        return self.sensors.sample(self.sensor_truth())

    def step(self, commands) -> StepTruth:
        """Advance one step with the actuator commands (5 N,) held; returns the truth at the new time."""
        commands = np.asarray(commands, float)
        if commands.shape != (5 * self.airframe.n,) or not np.isfinite(commands).all():
            raise ValueError(f"actuator commands must be {5 * self.airframe.n} finite values")
        self._apply_events()
        dt = self.dt_s
        q1d, u1d, c_truth = self._stage1
        q_truth, u_truth = self._truth_state
        if (self.q is not q_truth or self.u is not u_truth
                or not (c_truth == self.actuators.position.ravel()).all()):  # an event moved a surface
            self.truth = self._evaluate_truth()
            q1d, u1d, _ = self._stage1
        d1 = self.actuators.step(dt / 2, commands)
        d2 = self.actuators.step(dt / 2, commands)
        pos, C, vn = self._kin[0], self._kin[1], self._kin[4]
        # the points move on with their CG's velocity (rotation over dt/2 neglected)
        w1 = self._wind_at_points(self.t_s + dt / 2, pos, C, vn, dt / 2)
        rho = density_kg_m3(self._alt0 - self.q[2])
        t_end = (self.step_count + 1) * dt
        if self._wind_args is None:  # a wind field sampled in Python: the RK4 step and the truth apart
            self.q, self.u = _rk4_plant(self._mb_args, self._vlm_args, self.q, self.u, q1d, u1d, d1, d2, w1,
                                        rho, self.g_m_s2, dt, self._theta)
            self.step_count += 1
            self.t_s = t_end
            self.truth = self._evaluate_truth()
            return self.truth
        sampled = bool(self.wind.gusts) or self.wind.turbulence is not None
        on, gain, rate = self._turbulence_at(t_end)
        out = _step_truth(self._mb_args, self._vlm_args, self._wind_args, sampled,
                          np.asarray(self.wind.steady_ned, dtype=float), (float(on), float(gain), float(rate)),
                          self.q, self.u, q1d, u1d, d1, d2, w1, rho, self.g_m_s2, dt, self._theta, t_end,
                          self._alt0)
        self.q, self.u = out[0], out[1]
        self.step_count += 1
        self.t_s = t_end
        self.truth = self._truth_record(d2, out[2], out[3:])
        return self.truth
