"""Reading a secret from a file only its owner can read (signing keys, the SITL link key)."""

from __future__ import annotations

import os
import stat
from pathlib import Path


def read_private_file(path, what: str, max_bytes: int, error: type[Exception]) -> bytes:
    """Up to ``max_bytes`` of ``path``, refused with ``error("<what> <path>: <reason>")`` unless it is a
    regular file (not a symbolic link; checked on the descriptor actually opened, so no rename can race
    the check) owned by this user with no group or other permission bits."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise error(f"{what} {path}: cannot open: {exc.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise error(f"{what} {path}: not a regular file")
    with os.fdopen(fd, "rb") as fh:
        if st.st_uid != os.geteuid():
            raise error(f"{what} {path}: owned by uid {st.st_uid}, not by this user (uid {os.geteuid()})")
        if st.st_mode & 0o077:
            raise error(f"{what} {path}: mode {stat.S_IMODE(st.st_mode):04o} lets group or others read or "
                        f"write it; run chmod 600 {path}")
        return fh.read(max_bytes)
