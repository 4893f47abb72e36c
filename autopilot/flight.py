"""One loop of the flight code, free of I/O: estimate -> guidance -> inner loop -> mixing.

Inputs are typed sensor samples (:mod:`autopilot.messages`), outputs the 5 N physical actuator commands
(rad; thrust N) in the order of :func:`autopilot.interface.channels.channel_names`. The inner-loop law comes from
the committed controller of the airframe; it is refused when its configuration hash does not match.

Mixing (paper Eq. 19 and Sect. 3.2): elevator_k = trim + delta_e,k; flap_left,k = trim - xi_k / 2,
flap_right,k = trim + xi_k / 2 (xi_k = eta_right - eta_left); one common rudder and one common thrust
change added to every aircraft's trim, and (if the law has it) a differential thrust thrust_diff added
with the side s_k of :func:`autopilot.interface.channels.thrust_side` (-1 left, +1 right half). The law's inputs are limited to what the actuators can reach
around trim, with anti-windup in the law; a rudder command beyond the rudder's travel is flown as
differential thrust when RUDD_DT_K is set (:mod:`autopilot.allocation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.interface.channels import (CHANNELS_PER_AIRCRAFT, ELEVATOR, FLAP_L, FLAP_R, RUDDER, THRUST, channel_names,
                                          control_index, thrust_side)
from autopilot.interface.airframe import Airframe
from autopilot.interface.controller_file import controllers_dir, load_controller

from .allocation import YawAllocator
from .estimation import Estimator
from .guidance import OuterLoops
from .inner_loop import InnerLoop
from .messages import Demand, Estimate
from .params import ParamStore, cruise_airspeed_m_s
from .stall import StallMarginEstimator


def law_limits(af: Airframe, names: list[str], trim: np.ndarray):
    """Bounds (lo, hi) of the law's inputs (deviations from trim) from the actuator and engine limits;
    thrust_diff alone within every engine's limits (the engines clip the sum with the common thrust)."""
    lim = af.actuators.limit_rad
    thrust = trim[THRUST::CHANNELS_PER_AIRCRAFT]
    lo, hi = [], []
    for name in names:
        if name == "thrust":
            lo.append(af.engine.thrust_min_n - float(thrust.max()))
            hi.append(af.engine.thrust_max_n - float(thrust.min()))
        elif name == "thrust_diff":
            s = thrust_side(af.n)
            side = s != 0.0
            room = min(float(np.min(af.engine.thrust_max_n - thrust[side])),
                       float(np.min(thrust[side] - af.engine.thrust_min_n))) if side.any() else 0.0
            lo.append(-room)
            hi.append(room)
        elif name == "rudder":
            lo.append(-lim)
            hi.append(lim)
        else:
            k = int(name.split("_")[1]) - 1
            if name.startswith("elevator"):
                lo.append(-lim - trim[control_index(k, ELEVATOR)])
                hi.append(lim - trim[control_index(k, ELEVATOR)])
            else:
                t = max(abs(trim[control_index(k, FLAP_L)]), abs(trim[control_index(k, FLAP_R)]))
                lo.append(-2.0 * (lim - t))
                hi.append(2.0 * (lim - t))
    return lo, hi


def mix(trim: np.ndarray, names: list[str], law_u, thrust_diff_n: float = 0.0) -> np.ndarray:
    """Physical commands (5 N,) from the law's inputs (deviations, named by ``names``) around ``trim``;
    ``thrust_diff_n``: a differential thrust (N, by side) besides the law's (the yaw allocation's)."""
    d = dict(zip(names, law_u))
    c = np.array(trim, dtype=float)
    n = c.size // CHANNELS_PER_AIRCRAFT
    t_diff = d.get("thrust_diff", 0.0) + thrust_diff_n  # a law with the differential-thrust input (off by default)
    if t_diff:
        c[THRUST::CHANNELS_PER_AIRCRAFT] += thrust_side(n) * t_diff
    for k in range(n):
        c[control_index(k, ELEVATOR)] += d[f"elevator_{k + 1}"]
        c[control_index(k, FLAP_L)] -= 0.5 * d[f"aileron_{k + 1}"]
        c[control_index(k, FLAP_R)] += 0.5 * d[f"aileron_{k + 1}"]
        c[control_index(k, RUDDER)] += d["rudder"]
        c[control_index(k, THRUST)] += d["thrust"]
    return c


@dataclass
class Targets:
    """What the guidance holds: altitude (m above MSL), heading (rad), airspeed (m/s)."""

    altitude_m: float
    heading_rad: float
    airspeed_m_s: float


class FlightCode:
    """Estimation, outer loops, inner loop and mixing of one airframe at the autopilot rate."""

    def __init__(self, af: Airframe, params: ParamStore | None = None, controller_path=None):
        self.af = af
        self.p = params or ParamStore.for_airframe(af.name)
        path = controller_path or controllers_dir() / f"{af.name}.npz"
        self.controller = load_controller(path, af.config_hash, af.name)  # refuses another configuration
        s = self.controller.summary
        self.trim = np.asarray(s["trim_controls"], float)
        if self.trim.size != CHANNELS_PER_AIRCRAFT * af.n or list(s.get("control_names", channel_names(af.n))) != channel_names(af.n):
            raise ValueError(f"{path}: its trim does not fit the {af.n} aircraft of {af.name}")
        self.names = list(self.controller.outputs)
        lo, hi = law_limits(af, self.names, self.trim)
        self.law = InnerLoop.from_file(self.controller, lo, hi)
        self.yaw_alloc = YawAllocator(af, self.p, self.names, self.trim, lo, hi)
        self.dt_s = self.law.dt_s
        rate_hz = self.p["SCHED_LOOP_RATE"]
        if abs(rate_hz * self.dt_s - 1.0) > 1e-9:
            raise ValueError(f"{path}: its sample time {self.dt_s:g} s is not the loop period of SCHED_LOOP_RATE "
                             f"{rate_hz:g} Hz")
        self.theta_trim = float(s["trim_alpha_rad"])
        self.estimator = Estimator(af, self.p, rate_hz=rate_hz)
        self.stall = StallMarginEstimator(af)  # c_l / c_l,max per aircraft, for the telemetry only
        # the outer loops designed with this law (mba design's summary: turn or bank loop gains, heading gain)
        self.outer = OuterLoops.from_summary(self.p, self.theta_trim, af.n * af.wing.span_m / 2.0, s,
                                             self.controller.inputs)
        self.targets: Targets | None = None
        self.engaged = False
        self.commands = self.trim.copy()
        self.last_estimate: Estimate | None = None
        self._valid_since: float | None = None
        self._ready = False
        self._estimated_at: float | None = None
        self.last_outer = None
        m = af.root_index
        self._m, self._r = m, af.formation.right_pitch_reference - 1

    def push(self, samples) -> None:
        for s in samples:
            self.estimator.push(s)
            self.stall.push(s)

    def outputs(self, est: Estimate, yaw_rate_fed: float) -> dict:
        """The inner loop's named outputs from the estimate (rad, rad/s, m/s)."""
        n, m, r = self.af.n, self._m, self._r
        e, w = est.euler_rad, est.rates_body_rad_s
        y = {f"q_{k + 1}": float(w[k, 1]) for k in range(n)} | {f"p_{k + 1}": float(w[k, 0]) for k in range(n)}
        y["r"] = yaw_rate_fed
        for k in range(n):
            if k != m:
                y[f"dphi_{k + 1}"] = float(e[m, 0] - e[k, 0])
            if k < m:
                y[f"dtheta_{k + 1}"] = float(e[m, 1] - e[k, 1])
            if k > r:
                y[f"dtheta_{k + 1}"] = float(e[r, 1] - e[k, 1])
        y["theta_left"], y["theta_right"], y["V"] = float(e[m, 1]), float(e[r, 1]), float(est.airspeed_m_s)
        y["phi"] = float(e[m, 0])  # the main aircraft's bank, for a law designed with it (BANK_OUTPUT)
        return y

    @property
    def ready(self) -> bool:
        """True once the estimate has been valid for EKF_SETTLE_S: the laws may engage."""
        return self._ready

    def estimate(self, t_s: float) -> Estimate:
        """Run the estimator to ``t_s`` (s) and update ``ready``; :meth:`step` at the same time reuses it,
        so a flight mode can decide its demand on this loop's estimate."""
        est = self.estimator.step(t_s)
        self.stall.step(t_s)
        self.last_estimate, self._estimated_at = est, t_s
        valid = est.attitude_valid and est.altitude_valid and est.heading_valid and est.airspeed_valid
        if not valid:
            self._valid_since = None
        elif self._valid_since is None:
            self._valid_since = t_s
        self._ready = valid and t_s - self._valid_since >= self.p["EKF_SETTLE_S"]
        if self.targets is None and self._ready:
            self.targets = Targets(est.altitude_m, est.heading_rad,
                                   cruise_airspeed_m_s(self.p, self.af.design_point.airspeed_m_s))
        return est

    def step(self, t_s: float, demand: Demand | None = None) -> np.ndarray:
        """One loop at time ``t_s`` (s): the actuator commands (5 N,).

        ``demand`` comes from the flight mode (:mod:`autopilot.modes`); without one the laws hold the
        altitude and heading of the moment they engaged at AIRSPD_CRUISE (``targets``). Whatever the
        demand, the laws only run on a trustworthy estimate: before it the trim commands are held, and a
        lost attitude estimate holds the last commands.
        """
        est = self.last_estimate if self._estimated_at == t_s else self.estimate(t_s)
        m = self._m
        if demand is None:
            demand = (Demand("trim") if self.targets is None else
                      Demand("guidance", self.targets.altitude_m, self.targets.heading_rad, self.targets.airspeed_m_s))
        if demand.kind == "manual":
            self.engaged = False
            self.commands = mix(self.trim, self.names, np.asarray(demand.manual, float))
            return self.commands
        if demand.kind == "trim" or (not self.engaged and not self._ready) or not est.attitude_valid:
            if demand.kind == "trim":
                self.engaged = False
                self.commands = self.trim.copy()
            return self.commands  # nothing trustworthy to fly on: hold the last (trim) commands
        if demand.kind == "guidance":
            theta_cmd = self.outer.pitch_command(demand.altitude_m, est.altitude_m, demand.airspeed_m_s,
                                                 est.airspeed_m_s)
            dh = demand.altitude_m - est.altitude_m
            bank_cmd = self.outer.bank_command(demand.heading_rad, est.heading_rad, est.airspeed_m_s, self.dt_s)
        elif demand.kind == "attitude":
            theta_cmd, bank_cmd, dh = float(demand.pitch_rad), float(demand.bank_rad), None  # no altitude held
            self.outer.bank_command(est.heading_rad, est.heading_rad, est.airspeed_m_s)  # forget the reference
        else:
            raise ValueError(f"unknown demand kind {demand.kind!r}")
        if not self.engaged:  # engaging: the outer loops start from the present state (bank reference included)
            self.outer.reset(float(est.formation_yaw_rate_rad_s))
        oc = self.outer.step(self.dt_s, yaw_rate=float(est.formation_yaw_rate_rad_s), bank=float(est.euler_rad[m, 0]),
                             airspeed_m_s=est.airspeed_m_s, theta_cmd=theta_cmd, bank_cmd=bank_cmd,
                             airspeed_cmd=demand.airspeed_m_s, altitude_error_m=dh,
                             climb_rate_m_s=-float(est.velocity_ned_m_s[2]), shape_bank=demand.kind == "guidance")
        self.last_outer = oc
        y = self.outputs(est, oc.yaw_rate_washed)
        ref = {k: 0.0 for k in y} | {"theta_left": oc.theta_left, "theta_right": oc.theta_right, "V": oc.airspeed,
                                     "phi": oc.bank_ref}
        err = {k: ref[k] - y[k] for k in y}
        if not self.engaged:
            u0 = self.commands_to_law(self.commands)
            self.law.engage(err, u0)
            self.yaw_alloc.reset()
            self.engaged = True
        self.law.u_min, self.law.u_max = self.yaw_alloc.law_limits()
        u, t_diff = self.yaw_alloc.split(self.law.step(err))
        c = mix(self.trim, self.names, u, t_diff)
        if t_diff:
            eng = self.af.engine
            c[THRUST::CHANNELS_PER_AIRCRAFT] = np.clip(c[THRUST::CHANNELS_PER_AIRCRAFT], eng.thrust_min_n, eng.thrust_max_n)
        self.commands = c
        return self.commands

    def commands_to_law(self, commands: np.ndarray) -> np.ndarray:
        """The law inputs (deviations from trim, in ``names`` order) that reproduce ``commands`` as far as
        the mixer can (least squares over the mixer's linear map): bumpless engagement from any mode."""
        n = len(self.names)
        base = mix(self.trim, self.names, np.zeros(n))
        cols = np.stack([mix(self.trim, self.names, np.eye(n)[i]) - base for i in range(n)], axis=1)
        return np.linalg.lstsq(cols, np.asarray(commands, float) - base, rcond=None)[0]
