"""The actuator channel layout: the one definition of the order of every control vector.

Per aircraft k = 0..N-1, in this order: left flap, right flap, elevator, rudder, engine; channel index
``5 k + slot``; names ``flap_left_1``, ..., ``thrust_N`` (1-based aircraft numbers, as in the paper).
Surfaces in rad (flaps and elevator trailing edge down positive, rudder trailing edge left positive),
engines in N. ``MBA_ACTUATOR_COMMANDS``, the trim, the truth log and the controller files use this order.
"""

from __future__ import annotations

import numpy as np

SURFACES = ("flap_left", "flap_right", "elevator", "rudder")
"""Surface channel kinds, in their per-aircraft slot order."""
KINDS = SURFACES + ("thrust",)
"""All channel kinds per aircraft, in slot order (slot = position in this tuple)."""
CHANNELS_PER_AIRCRAFT = len(KINDS)
FLAP_L, FLAP_R, ELEVATOR, RUDDER, THRUST = range(CHANNELS_PER_AIRCRAFT)
"""Slots of the channel kinds (``KINDS[slot]``)."""


def channel_names(n: int) -> list[str]:
    """Names of the 5 n channels in order: ``flap_left_1, flap_right_1, elevator_1, rudder_1, thrust_1, ...``."""
    return [f"{kind}_{k + 1}" for k in range(n) for kind in KINDS]


def control_index(k: int, slot: int) -> int:
    """Index of slot ``slot`` (FLAP_L ... THRUST) of aircraft index k (0-based)."""
    return CHANNELS_PER_AIRCRAFT * k + slot


def channel_index(kind: str, k: int) -> int:
    """Channel index of ``kind`` (one of :data:`KINDS`) on aircraft index k (0-based)."""
    if kind not in KINDS:
        raise ValueError(f"unknown channel kind {kind!r}; expected one of {KINDS}")
    if k < 0:
        raise ValueError(f"aircraft index must be >= 0, got {k}")
    return control_index(k, KINDS.index(kind))


def index_of(name: str) -> int:
    """Channel index of a channel name such as ``"elevator_3"`` (1-based aircraft number)."""
    kind, sep, number = name.rpartition("_")
    if not sep or not number.isdigit() or int(number) < 1:
        raise ValueError(f"not a channel name: {name!r} (expected e.g. 'elevator_3')")
    return channel_index(kind, int(number) - 1)


def kind_indices(n: int, kind: str) -> np.ndarray:
    """Channel indices (n,) of ``kind`` on aircraft 0..n-1."""
    return CHANNELS_PER_AIRCRAFT * np.arange(n) + KINDS.index(kind)


def surface_indices(n: int) -> np.ndarray:
    """Channel indices (4 n,) of every surface, in channel order."""
    return np.array([i for i in range(CHANNELS_PER_AIRCRAFT * n) if i % CHANNELS_PER_AIRCRAFT != THRUST])


def thrust_indices(n: int) -> np.ndarray:
    """Channel indices (n,) of the engines."""
    return kind_indices(n, "thrust")


def thrust_side(n: int) -> np.ndarray:
    """Side s_k (n,) of every aircraft for the differential-thrust law input ``thrust_diff`` (N):
    thrust_k = trim_k + thrust + s_k thrust_diff, with s_k = -1 on the left half of the formation (AC1 at
    the left tip, body y < 0), +1 on the right half and 0 for the centre aircraft of an odd n. A positive
    thrust_diff yaws the formation left: N = -sum_k y_k s_k thrust_diff < 0 about body z (down)."""
    k = np.arange(n)
    return np.sign(k + 0.5 - n / 2.0)
