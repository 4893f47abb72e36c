"""Departure: the moment the formation leaves what the plant can represent, after which the SITL ends the run.

The joints of the multibody model are free hinges; a real wing-tip joint has mechanical stops, and the
frozen-geometry lattice and the section polars mean nothing once the formation folds about its joints or
an aircraft flies sideways to the air. A departed formation would otherwise roll through 360 deg about its
joints for the rest of the run. :func:`check` looks at the truth after every step and returns a
:class:`Departure` (time, reason, joint, text) for the first of:

- ``joint_stop``: a joint's relative roll phi or pitch theta at or beyond the airframe's ``[joint_stops]``
  (:class:`autopilot.interface.airframe.JointStops`; none: no stop);
- ``non_finite``: a state or derivative that is not finite (the integration blew up);
- ``angle_of_attack``: an aircraft's CG angle of attack beyond +-:data:`ALPHA_LIMIT_DEG` (the section
  polars end at -8 and +24 deg; the lattice's wake leaves along body x);
- ``model_range``: the plant refused the step (``ValueError`` / ``FloatingPointError`` of the models),
  made by the SITL with :func:`from_error`.

The SITL announces it (a STATUSTEXT to the autopilot, which relays it to the ground stations), records it
in the truth log and ends the run with the reason ("departure at T s: ..."); ``mba fly`` puts
``departed``, ``departure_time_s``, ``departure_reason`` and ``departure_joint`` in summary.json.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

ALPHA_LIMIT_DEG = 45.0
"""Largest CG angle of attack (deg) the plant models represent (polar tables -8..+24 deg, with margin)."""


@dataclass(frozen=True)
class Departure:
    """A departure at ``t_s`` (s): ``reason`` (joint_stop, non_finite, angle_of_attack, model_range),
    ``joint`` ("AC4-AC5 roll", or None), ``text`` (one line with the values)."""

    t_s: float
    reason: str
    joint: str | None
    text: str

    def as_dict(self) -> dict:
        return asdict(self)

    def statustext(self) -> str:
        """At most 50 characters (one MAVLink STATUSTEXT chunk)."""
        where = f" {self.joint}" if self.joint else ""
        return f"DEPARTURE {self.t_s:.2f}s {self.reason}{where}"[:50]


def joint_labels(n: int, root: int) -> list[tuple[int, int]]:
    """(child, parent) 0-based aircraft of every joint in q[7:] order: left of the root a child hangs on
    its right neighbour, right of it on its left one (docs/conventions.md)."""
    return [(k, k + 1 if k < root else k - 1) for k in range(n) if k != root]


def check(sim) -> Departure | None:
    """The departure shown by ``sim``'s current truth, or None (see the module docstring)."""
    t = float(sim.t_s)
    q, u = sim.q, sim.u
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(u)) and np.all(np.isfinite(sim.truth.udot))):
        return Departure(t, "non_finite", None, f"departure at {t:.2f} s: the plant state is not finite")
    af = sim.airframe
    stops = af.joint_stops
    if stops is not None and q.size > 7:
        limit = (stops.roll_rad, stops.pitch_rad)
        at_stop = np.abs(q[7:]) >= np.tile(limit, (q.size - 7) // 2)
        if at_stop.any():
            i = int(np.argmax(at_stop))
            child, parent = joint_labels(af.n, af.root_index)[i // 2]
            joint = f"AC{child + 1}-AC{parent + 1} {('roll', 'pitch')[i % 2]}"
            return Departure(t, "joint_stop", joint,
                             f"departure at {t:.2f} s: joint {joint} {math.degrees(q[7 + i]):+.1f} deg at its "
                             f"stop (+-{math.degrees(limit[i % 2]):g} deg, [joint_stops])")
    _, C, v = sim.body_state()[:3]
    wind = sim.truth.wind_ned_cg_m_s
    v_air = v - np.einsum("kji,kj->ki", C, wind)  # body axes: C^T wind
    alpha = np.degrees(np.arctan2(v_air[:, 2], v_air[:, 0]))
    worst = int(np.argmax(np.abs(alpha)))
    if abs(alpha[worst]) > ALPHA_LIMIT_DEG:
        return Departure(t, "angle_of_attack", None,
                         f"departure at {t:.2f} s: AC{worst + 1} angle of attack {alpha[worst]:+.1f} deg beyond "
                         f"+-{ALPHA_LIMIT_DEG:g} deg (the plant's range)")
    return None


def from_error(t_s: float, exc: Exception) -> Departure:
    """The departure of a step the plant refused (its models' ValueError or FloatingPointError)."""
    return Departure(float(t_s), "model_range", None, f"departure at {t_s:.2f} s: the plant left the model's "
                                                      f"range: {exc}")
