"""Command-line value checks: argparse ``type=`` validators shared by every ``mba`` subcommand.

Each returns the converted value or raises :class:`argparse.ArgumentTypeError`, which argparse turns into
one line ``mba CMD: error: argument --X: REASON`` and exit status 2, before anything starts. Numbers
must be finite; times and factors positive; ports 1-65535; addresses are loopback only (the SITL link
and the ground-station endpoints bind and send on 127.0.0.1 alone, :mod:`autopilot.interface.link`).
"""

from __future__ import annotations

import argparse
import math

LOOPBACK = "127.0.0.1"
MAX_SPEEDUP = 1000.0
"""Largest pacing factor accepted: beyond it nothing is paced (use lockstep, which runs as fast as it goes)."""


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
    return value


def finite(text: str) -> float:
    """Any finite number."""
    return _float(text)


def positive(text: str) -> float:
    """A finite number > 0 (a duration in s, a timeout in s, a rate in Hz)."""
    value = _float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text}: must be > 0")
    return value


def speedup(text: str) -> float:
    """A pacing factor: finite, > 0 and at most :data:`MAX_SPEEDUP`."""
    value = _float(text)
    if not 0.0 < value <= MAX_SPEEDUP:
        raise argparse.ArgumentTypeError(f"{text}: a speed-up must be > 0 and at most {MAX_SPEEDUP:g} "
                                         "(lockstep runs as fast as it can)")
    return value


def angle_deg(text: str) -> float:
    """An angle of attack or sideslip in degrees, within +-90."""
    value = _float(text)
    if not -90.0 <= value <= 90.0:
        raise argparse.ArgumentTypeError(f"{text}: an angle must be within -90..90 deg")
    return value


def int_at_least(low: int):
    """A validator of integers >= ``low``."""

    def check(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{text}: must be >= {low}")
        return value

    check.__name__ = f"integer >= {low}"
    return check


def port(text: str) -> int:
    """A UDP port 1-65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text}: a port must be within 1..65535")
    return value


def address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` or ``:PORT`` with HOST 127.0.0.1 (``localhost`` is taken as it): (host, port).
    Other hosts are refused: the links of this project stay on the loopback."""
    host, sep, port_text = str(text).rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {LOOPBACK}:PORT")
    host = host or LOOPBACK
    if host == "localhost":
        host = LOOPBACK
    if host != LOOPBACK:
        raise argparse.ArgumentTypeError(f"{text}: host {host!r} refused: the links only use {LOOPBACK} "
                                         "(loopback)")
    return host, port(port_text)


def endpoint(text: str) -> str:
    """A ground-station endpoint (``udpin:127.0.0.1:PORT`` or ``udpout:127.0.0.1:PORT``), checked by
    :meth:`autopilot.gcs.endpoints.EndpointSpec.parse` rules (kept here: the contract imports no flight code)."""
    parts = str(text).split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udp", "udpout"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected udpin:{LOOPBACK}:PORT or udpout:{LOOPBACK}:PORT")
    if parts[1] != LOOPBACK:
        raise argparse.ArgumentTypeError(f"{text}: host {parts[1]!r} refused: ground-station links only use "
                                         f"{LOOPBACK}")
    try:
        value = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {parts[2]!r} is not a port number") from None
    if not (0 if parts[0] != "udpout" else 1) <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text}: port must be within 1..65535 (0 for an ephemeral udpin)")
    return text


class UsageError(ValueError):
    """Arguments that are each valid but do not go together (``mba`` prints one line, exit 2)."""
