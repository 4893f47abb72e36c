"""The per-run secret of the SITL link: a 64-bit link token in a key file of mode 0600.

``mba fly`` makes one per run (:func:`write_link_key`, in a private temporary folder) and hands its path
to ``mba sitl`` and ``mba autopilot`` (``--link-key FILE``), never the token itself (a command line is
readable by every user of the machine; a 0600 file only by its owner). Every MBA_FRAME,
MBA_ACTUATOR_COMMANDS and MBA_SIM_EVENT then carries the token (field ``link_token``), and each end
drops, as forged, whatever does not (:mod:`autopilot.interface.link`).

File format: one line, the token as 16 hexadecimal digits (nonzero). :func:`load_link_key` refuses a
file that is not a regular file owned by this user with mode 0600 or stricter, or whose content is not
such a line, with :class:`LinkKeyError` naming the file and the reason.
"""

from __future__ import annotations

import secrets
from pathlib import Path

from autopilot.interface.atomic import atomic_write
from autopilot.interface.private_file import read_private_file

TOKEN_BITS = 64
"""Bits of a link token (the MAVLink field is uint64)."""


class LinkKeyError(ValueError):
    """A refused link key file (the message names the file and the reason)."""


def new_link_token() -> int:
    """A random nonzero token of :data:`TOKEN_BITS` bits from the operating system's CSPRNG."""
    return secrets.randbits(TOKEN_BITS) | 1


def write_link_key(path, token: int | None = None) -> int:
    """Write ``token`` (default a new one) to ``path`` with mode 0600, atomically; returns the token."""
    token = new_link_token() if token is None else int(token)
    if not 0 < token < 1 << TOKEN_BITS:
        raise ValueError(f"a link token is a nonzero {TOKEN_BITS}-bit integer, got {token}")
    with atomic_write(path, "w", permissions=0o600) as fh:
        fh.write(f"{token:016x}\n")
    return token


def load_link_key(path) -> int:
    """The token of a link key file written by :func:`write_link_key`."""
    path = Path(path)
    data = read_private_file(path, "link key file", 64, LinkKeyError)
    text = data.decode("ascii", "replace").strip()
    if len(text) != TOKEN_BITS // 4 or any(c not in "0123456789abcdefABCDEF" for c in text) or int(text, 16) == 0:
        raise LinkKeyError(f"link key file {path}: line 1: expected a nonzero token of {TOKEN_BITS // 4} hexadecimal "
                           "digits (as mba fly writes it)")
    return int(text, 16)
