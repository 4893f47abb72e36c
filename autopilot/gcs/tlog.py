"""Telemetry log of the ground-station links in MAVProxy's ``.tlog`` format.

Every record is an 8-byte big-endian count of microseconds since the Unix epoch (wall clock) followed by
one raw MAVLink packet exactly as it went on (or came off) the wire, signature block included. pymavlink
reads it (``mavutil.mavlink_connection("flight.tlog")``, ``mavlogdump.py flight.tlog``); the project's
MBA messages need the project dialect (:mod:`autopilot.interface.mavlink`), common messages decode with pymavlink's
default dialect.

The file is opened for appending (a restart continues the same log), buffered, flushed at least every
``flush_interval_s`` (on the next write after it elapsed) and on :meth:`TlogWriter.close`.
A writer belongs to one thread.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append-only ``.tlog`` writer. ``path``: the log file (parent folders created);
    ``flush_interval_s`` (s): longest time a record stays in the buffer (while writes go on);
    ``clock``: Unix time (s), for tests."""

    def __init__(self, path, flush_interval_s: float = 1.0, clock=time.time):
        if flush_interval_s < 0:
            raise ValueError("flush_interval_s must be >= 0")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "ab", buffering=64 * 1024)
        self.flush_interval_s = flush_interval_s
        self._clock = clock
        self._flushed_at = clock()
        self.packets = 0
        """Records written."""
        self.bytes = 0
        """Bytes written (stamps included)."""

    @property
    def closed(self) -> bool:
        return self._fh.closed

    def write(self, packet: bytes | bytearray, t_unix_s: float | None = None) -> None:
        """Append one raw MAVLink packet stamped with ``t_unix_s`` (s since the Unix epoch; None: now).
        Ignored after :meth:`close`."""
        if self._fh.closed:
            return
        now = self._clock()
        t = now if t_unix_s is None else t_unix_s
        self._fh.write(_STAMP.pack(max(0, int(round(t * 1e6)))))
        self._fh.write(packet)
        self.packets += 1
        self.bytes += _STAMP.size + len(packet)
        if now - self._flushed_at >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Push buffered records to the operating system."""
        if not self._fh.closed:
            self._fh.flush()
            self._flushed_at = self._clock()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
