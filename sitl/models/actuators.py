"""Control channels of the formation: 4 N surface actuators and N engines, advanced exactly.

Channels in the order of :mod:`autopilot.interface.channels` (surfaces in rad, engines in N).

Surface actuator (every flap, elevator and rudder): a second-order servo with a rate limit R and a
position limit P, for the command c held constant over a step (zero-order hold):

    r  = clip(c, -P, P)                                   (target, rad)
    x' = v                                                (x deflection rad, v rate rad/s)
    v' = a = w^2 (r - x) - 2 zeta w v                     (linear mode, |v| <= R)
    v  = s R, x' = s R   while s a > 0, s = sign(v)       (rate-saturated mode)
    x  = +-P  =>  v = 0                                   (inelastic stop at the position limit)

i.e. the rate state saturates at +-R (it stays there while the linear law would push it further and
leaves the moment the linear acceleration turns back: at x = r - s 2 zeta R / w) and the position is
clamped at +-P with the rate zeroed when it reaches the stop. The state (x, v) alone decides the mode,
so the model is exactly stateful (no hidden mode flags, save/restore is exact).

Integration is **exact** (event-driven, no sub-stepping error): the linear mode is propagated with the
closed-form underdamped solution (0 < zeta < 1), with e = x - r, sigma = zeta w, wd = w sqrt(1 - zeta^2),
lambda = -sigma + i wd and the complex constant C = e0 - i (v0 + sigma e0) / wd,

    e(t) = Re(C exp(lambda t)),  v(t) = Re(C lambda exp(lambda t)),  a(t) = Re(C lambda^2 exp(lambda t)),

over segments cut at the zeros of v and a (between them x and v are monotone), so a crossing of
|v| = R or |x| = P is detected exactly and located by bisection to machine precision; the
rate-saturated mode is a ramp whose exit point is known in closed form. A step of dt therefore gives the
same state as any split of it into shorter steps with the same command (to round-off).

Engine: first-order lag, solved exactly over the step, dF/dt = (clip(F_cmd, F_min, F_max) - F) / tau,
F(t + dt) = F_c + (F(t) - F_c) exp(-dt / tau).

Faults: :meth:`ActuatorBank.stick` freezes a channel at a value (rate zero) whatever the command;
:meth:`ActuatorBank.unstick` releases it from rest at the held value.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.interface.channels import CHANNELS_PER_AIRCRAFT, SURFACES, THRUST, index_of

_BISECTIONS = 60  # halvings of a segment (<= pi / wd) when locating a crossing: below round-off


@njit(cache=True)
def _re_mode(kr, ki, sig, wd, t):
    """Re(k exp(lambda t)), lambda = -sig + i wd."""
    return math.exp(-sig * t) * (kr * math.cos(wd * t) - ki * math.sin(wd * t))


@njit(cache=True)
def _next_zero(kr, ki, wd):
    """First t > 0 where Re(k exp(lambda t)) = 0 (cos(wd t + arg k) = 0); inf for k = 0."""
    if kr == 0.0 and ki == 0.0:
        return math.inf
    half_period = math.pi / wd
    t = ((0.5 * math.pi - math.atan2(ki, kr)) % math.pi) / wd
    return t + half_period if t <= 1e-12 * half_period else t  # a zero at t = 0 is the present one


@njit(cache=True)
def _crossing(kr, ki, sig, wd, level, t_lo, t_hi):
    """Root of Re(k exp(lambda t)) = level in (t_lo, t_hi], where it is monotone and crosses once."""
    lo, hi = t_lo, t_hi
    f_lo = _re_mode(kr, ki, sig, wd, lo) - level
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        f_mid = _re_mode(kr, ki, sig, wd, mid) - level
        if (f_mid > 0.0) == (f_lo > 0.0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return hi


@njit(cache=True)
def _surface_step(x, v, r, h, w, zeta, rate, limit):
    """Exact (x, v) after h seconds with target r (|r| <= limit); see the module docstring."""
    sig = zeta * w
    wd = w * math.sqrt(1.0 - zeta * zeta)
    half_period = math.pi / wd
    t = 0.0
    # Every pass of this loop ends at an event (rate saturation or release, stop) or at h; between two
    # events lies at least a quarter of a period or a rate ramp, so the bound is generous.
    budget = 16 + 8 * int(h / half_period)
    while t < h:
        budget -= 1
        if budget < 0:
            raise RuntimeError("actuator event loop did not converge")
        a = w * w * (r - x) - 2.0 * zeta * w * v
        s = 1.0 if v > 0.0 else -1.0
        if abs(v) >= rate and s * a > 0.0:
            # Rate-saturated ramp x' = s R until a = 0, i.e. x = r - s 2 zeta R / w.
            x_exit = r - s * 2.0 * zeta * rate / w
            t_exit = s * (x_exit - x) / rate
            v = s * rate
            if t_exit >= h - t:
                x += v * (h - t)
                break
            x = x_exit
            t += t_exit
        # Linear mode from time t: modal constants C (for e), C lambda (v), C lambda^2 (a), kept for the
        # whole stretch; it is cut at the zeros of v and a (spaced pi / wd) so that x and v are
        # monotone on every piece and a crossing shows at the end of its piece.
        e = x - r
        cr, ci = e, -(v + sig * e) / wd
        vr, vi = -sig * cr - wd * ci, wd * cr - sig * ci
        ar, ai = -sig * vr - wd * vi, wd * vr - sig * vi
        span = h - t
        z_v, z_a = _next_zero(vr, vi, wd), _next_zero(ar, ai, wd)
        lo = 0.0
        event = False
        while lo < span:
            hi = min(span, z_v, z_a)
            x_end = r + _re_mode(cr, ci, sig, wd, hi)
            v_end = _re_mode(vr, vi, sig, wd, hi)
            t_event, hit_rate = math.inf, False
            if abs(v_end) > rate:
                t_event = _crossing(vr, vi, sig, wd, math.copysign(rate, v_end), lo, hi)
                hit_rate = True
            if abs(x_end) > limit:
                t_x = _crossing(cr, ci, sig, wd, math.copysign(limit, x_end) - r, lo, hi)
                if t_x < t_event:
                    t_event, hit_rate = t_x, False
            if t_event < math.inf:
                if hit_rate:
                    x, v = r + _re_mode(cr, ci, sig, wd, t_event), math.copysign(rate, v_end)
                else:
                    x, v = math.copysign(limit, x_end), 0.0
                t += t_event
                event = True
                break
            x, v = x_end, v_end
            if hi == z_v:
                z_v += half_period
            if hi == z_a:
                z_a += half_period
            lo = hi
        if not event:
            t = h
    return min(max(x, -limit), limit), v


@njit(cache=True)
def _bank_step(pos, vel, cmd, stuck, h, w, zeta, rate, limit, f_min, f_max, decay):
    """Advance every channel in place: pos (n,5) rad|N, vel (n,4) rad/s, cmd (n,5), stuck (n,5) bool.

    Columns 0..3 are the surfaces, column 4 the engine (the slot order of :data:`autopilot.interface.channels.KINDS`).
    """
    n = pos.shape[0]
    for k in range(n):
        for j in range(4):
            if stuck[k, j]:
                continue
            r = min(max(cmd[k, j], -limit), limit)
            pos[k, j], vel[k, j] = _surface_step(pos[k, j], vel[k, j], r, h, w, zeta, rate, limit)
        if not stuck[k, 4]:
            target = min(max(cmd[k, 4], f_min), f_max)
            pos[k, 4] = target + (pos[k, 4] - target) * decay


class ActuatorBank:
    """All 5 N channels of an N-aircraft formation, vectorised and exact.

    State: ``position`` (N, 5): surface deflections (rad) in columns 0..3 and thrust (N) in column 4;
    ``rate_rad_s`` (N, 4) surface rates; ``stuck`` (N, 5) bool. The flat channel order of
    :func:`autopilot.interface.channels.channel_names` is ``position.ravel()``.
    """

    def __init__(self, n: int, *, limit_rad: float, rate_limit_rad_s: float, bandwidth_rad_s: float,
                 damping: float, thrust_min_n: float, thrust_max_n: float, time_constant_s: float):
        if not 0.0 < damping < 1.0:
            raise ValueError(f"damping must be in (0, 1) (underdamped closed form), got {damping}")
        if min(limit_rad, rate_limit_rad_s, bandwidth_rad_s, time_constant_s) <= 0.0 or thrust_max_n <= thrust_min_n:
            raise ValueError("limits, bandwidth and time constant must be > 0 and thrust_max_n > thrust_min_n")
        self.n = n
        self.limit_rad = float(limit_rad)
        self.rate_limit_rad_s = float(rate_limit_rad_s)
        self.bandwidth_rad_s = float(bandwidth_rad_s)
        self.damping = float(damping)
        self.thrust_min_n = float(thrust_min_n)
        self.thrust_max_n = float(thrust_max_n)
        self.time_constant_s = float(time_constant_s)
        self.position = np.zeros((n, CHANNELS_PER_AIRCRAFT))
        self.position[:, THRUST] = self.thrust_min_n
        self.rate_rad_s = np.zeros((n, len(SURFACES)))
        self.stuck = np.zeros((n, CHANNELS_PER_AIRCRAFT), dtype=np.bool_)

    @classmethod
    def from_airframe(cls, af) -> "ActuatorBank":
        a, e = af.actuators, af.engine
        return cls(af.n, limit_rad=a.limit_rad, rate_limit_rad_s=a.rate_limit_rad_s,
                   bandwidth_rad_s=a.bandwidth_rad_s, damping=a.damping, thrust_min_n=e.thrust_min_n,
                   thrust_max_n=e.thrust_max_n, time_constant_s=e.time_constant_s)

    @property
    def n_channels(self) -> int:
        return CHANNELS_PER_AIRCRAFT * self.n

    def _clip(self, values: np.ndarray) -> np.ndarray:
        """(N, 5) values clipped to the position and thrust limits."""
        out = np.clip(values, -self.limit_rad, self.limit_rad)
        out[:, THRUST] = np.clip(values[:, THRUST], self.thrust_min_n, self.thrust_max_n)
        return out

    def reset(self, values=None) -> None:
        """Rest (rates zero) at ``values`` (5 N,) rad | N, clipped to the limits; default zero / minimum thrust."""
        if values is None:
            self.position[:] = 0.0
            self.position[:, THRUST] = self.thrust_min_n
        else:
            self.position[:] = self._clip(self._as_channels(values))
        self.rate_rad_s[:] = 0.0

    def step(self, dt_s: float, command) -> np.ndarray:
        """Advance all channels exactly by dt_s (s) with ``command`` (5 N,) rad | N held; return :meth:`positions`."""
        cmd = self._as_channels(command)
        _bank_step(self.position, self.rate_rad_s, cmd, self.stuck, float(dt_s), self.bandwidth_rad_s,
                   self.damping, self.rate_limit_rad_s, self.limit_rad, self.thrust_min_n, self.thrust_max_n,
                   math.exp(-dt_s / self.time_constant_s))
        return self.positions()

    def positions(self) -> np.ndarray:
        """Channel outputs (5 N,) in channel order: surfaces rad, engines N (a copy)."""
        return self.position.ravel().copy()

    def stick(self, channel: int | str, value: float | None = None) -> None:
        """Freeze a channel (index or name) at ``value`` (rad, or N for an engine; clipped to its limits).

        ``None`` holds the present value. The rate is zeroed; commands are ignored until :meth:`unstick`.
        """
        k, slot = divmod(self._index(channel), CHANNELS_PER_AIRCRAFT)
        if value is not None:
            lo, hi = ((self.thrust_min_n, self.thrust_max_n) if slot == THRUST
                      else (-self.limit_rad, self.limit_rad))
            self.position[k, slot] = min(max(float(value), lo), hi)
        if slot != THRUST:
            self.rate_rad_s[k, slot] = 0.0
        self.stuck[k, slot] = True

    def unstick(self, channel: int | str) -> None:
        """Release a stuck channel; it restarts from rest at the held value."""
        k, slot = divmod(self._index(channel), CHANNELS_PER_AIRCRAFT)
        self.stuck[k, slot] = False

    def _index(self, channel: int | str) -> int:
        i = index_of(channel) if isinstance(channel, str) else int(channel)
        if not 0 <= i < self.n_channels:
            raise IndexError(f"channel {channel!r} out of range for {self.n} aircraft")
        return i

    def _as_channels(self, values) -> np.ndarray:
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (self.n_channels,):
            raise ValueError(f"expected {self.n_channels} channel values, got shape {arr.shape}")
        return arr.reshape(self.n, CHANNELS_PER_AIRCRAFT)
