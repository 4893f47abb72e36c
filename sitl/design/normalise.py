"""Plant normalisation (paper Eqs. 24-26) and signal selection by name.

    G_n = D_e^-1 G D_u,   D_u = diag(u_max,l) over the general inputs [u d],   D_e = diag(e_max,k)

All maxima are SI (rad, rad/s, m/s, N). A maximum is given either as a mapping ``name -> max`` or as
a sequence of rules ``(regex, max)``: the first rule whose pattern matches the whole name wins, and a
name that no rule matches is refused.

Signal names assumed by the paper rules below (``i`` = aircraft number 1..10):

    inputs   elevator_i, aileron_i (xi_i = eta_right,i - eta_left,i, Eq. 19), rudder (common),
             thrust (common command, N per engine), w_gust_i (vertical wind on aircraft i)
    outputs  q_i, p_i (pitch and roll rate), r (formation yaw rate), dphi_i (Eq. 18),
             dtheta_i (Eq. 17), theta_left (Theta_5), theta_right (Theta_6), V (airspeed of AC5)

The count is 22 control inputs (10 elevators, 10 ailerons, 1 rudder, 1 thrust: the paper says 21),
10 disturbances and 41 outputs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence

import control as ct
import numpy as np

Maxima = Mapping[str, float] | Sequence[tuple[str, float]]

DEG = math.pi / 180.0

PAPER_INPUT_MAX: tuple[tuple[str, float], ...] = (
    (r"(elevator|aileron)_\d+|rudder", 10.0 * DEG),
    (r"thrust(_diff)?", 50.0),
    (r"w_gust_\d+", 7.0),
)
"""D_u (paper Sect. 3.2.1): 10 deg for every surface, 50 N for thrust, 7 m/s for the vertical gusts; ours:
50 N for the differential thrust (by side)."""

SHAPE_PATTERN = r"d(phi|theta)_\d+|theta_(left|right)"
"""The shape outputs: shape differences (Eqs. 17-18) and the left/right pitch."""

PAPER_OUTPUT_MAX: tuple[tuple[str, float], ...] = (
    (r"[pq]_\d+", 5.0 * DEG),
    (r"r", 0.64 * DEG),
    (SHAPE_PATTERN, 5.0 * DEG),
    (r"V", 1.198),
    (r"phi", 2.0 * DEG),
)
"""D_e (paper Sect. 3.2.1): 5 deg/s pitch/roll rates, 0.64 deg/s yaw rate, 5 deg shape differences and
left/right pitch, 1.198 m/s airspeed; ours: 2 deg of main-aircraft bank (about the bank limit of a turn
at the yaw-rate limit)."""

SURFACE_PATTERN = r"(elevator|aileron)_\d+|rudder"
"""The 21 aerodynamic surface inputs that carry the additive uncertainty (Sect. 3.2.1)."""

RATE_PATTERN = r"[pq]_\d+|r"
"""The 21 rate outputs that carry the additive uncertainty (Sect. 3.2.1)."""


def select(names: Iterable[str], pattern: str) -> list[int]:
    """Indices of the names that match ``pattern`` as a whole, in order."""
    rx = re.compile(pattern)
    return [i for i, n in enumerate(names) if rx.fullmatch(n)]


def lookup(name: str, table: Mapping[str, object] | Sequence[tuple[str, object]]) -> object:
    """The value for ``name``: dict entry, or the value of the first rule ``(regex, value)`` matching it."""
    if isinstance(table, Mapping):
        if name not in table:
            raise KeyError(f"no value given for signal {name!r}")
        return table[name]
    for pattern, value in table:
        if re.fullmatch(pattern, name):
            return value
    raise KeyError(f"no rule matches signal {name!r}")


def maxima_vector(names: Sequence[str], maxima: Maxima) -> np.ndarray:
    """The maximum of every name (see :func:`lookup`); each must be > 0."""
    out = np.array([float(lookup(n, maxima)) for n in names])
    bad = [n for n, v in zip(names, out) if not v > 0.0]
    if bad:
        raise ValueError(f"maxima must be > 0: {bad}")
    return out


def normalise(sys: ct.StateSpace, input_max: Maxima, output_max: Maxima
              ) -> tuple[ct.StateSpace, np.ndarray, np.ndarray]:
    """Eq. 26: return ``(G_n, D_u, D_e)`` with G_n = D_e^-1 G D_u; signal and state names preserved."""
    d_u = np.diag(maxima_vector(sys.input_labels, input_max))
    d_e = np.diag(maxima_vector(sys.output_labels, output_max))
    inv_e = np.diag(1.0 / np.diag(d_e))
    g_n = ct.ss(sys.A, sys.B @ d_u, inv_e @ sys.C, inv_e @ sys.D @ d_u,
                inputs=sys.input_labels, outputs=sys.output_labels, states=sys.state_labels,
                name=f"{sys.name}_n")
    return g_n, d_u, d_e


def denormalise_controller(k_n: ct.StateSpace, d_u: np.ndarray, d_e: np.ndarray) -> ct.StateSpace:
    """Controller in SI from the normalised one: K = D_u K_n D_e^-1 (D_u over its outputs, D_e its inputs)."""
    inv_e = np.diag(1.0 / np.diag(d_e))
    return ct.ss(k_n.A, k_n.B @ inv_e, d_u @ k_n.C, d_u @ k_n.D @ inv_e, inputs=k_n.input_labels,
                 outputs=k_n.output_labels, states=k_n.state_labels, name=f"{k_n.name}_si")
