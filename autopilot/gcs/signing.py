"""MAVLink 2 message signing of the ground-station links (MAVLink guide, "Message Signing").

Key. :func:`load_key` reads a key file holding either the 32 raw key bytes or a passphrase (UTF-8 text,
one trailing line ending ignored) whose SHA-256 digest is the key: that is the key MAVProxy's
``signing setup PASSPHRASE`` sends to the vehicle, so a ground station set up with the same passphrase
interoperates. A file of exactly 32 bytes is the raw key unless every byte is printable ASCII text (then
it is a passphrase; a random raw key is all-printable with probability < 1e-13). The file is refused
(:class:`SigningError` naming the file and the reason) when it is a symbolic link or not a regular file,
is empty, is not owned by the user running the autopilot, or is readable or writable by group or others
(``chmod 600``).

Policy (:class:`Signing`). With a key, every outgoing packet is signed and every incoming packet must be
signed with the key: unsigned packets (RADIO_STATUS and SETUP_SIGNING included: no exception), packets
whose signature does not match, replays (a timestamp not newer than the last accepted one of the same
stream, or a new stream more than 60 s behind our own timestamp) and packets from the future (a timestamp
more than ``FUTURE_TOLERANCE_S`` = 60 s ahead of the vehicle's clock: the larger of our timestamp and the
wall clock) are dropped and counted by the caller (:meth:`Signing.check` says which). A future timestamp
is never adopted, so it never reaches the state file: a correctly signed packet stamped years ahead cannot
push the vehicle's timestamp, and after a restart lock out a ground station on the true time. Without a key everything is accepted and nothing is signed.

Unlike pymavlink's own check (which records a stream's timestamp before comparing the signature, so one
forged packet carrying a far-future timestamp would lock the real ground station out), the signature is
verified first and only an authentic packet advances its stream's timestamp or ours.

Timestamp: 48 bits in 10 us units since 2015-01-01T00:00:00Z, one counter for every link of the vehicle,
incremented per signed packet and never below the wall clock. It is kept in a state file (JSON, written
atomically) as a *lease*: the file always holds a value above any timestamp used so far (the current
timestamp plus ``LEASE_S``, rewritten at least every ``save_interval_s`` and whenever the lease runs
out), so after a restart (:meth:`Signing.__init__` restores it) timestamps never go back, even if the
wall clock did.

SETUP_SIGNING is not acted on here: it is delivered like any other accepted message, and the command
layer decides whether to apply it (:meth:`Signing.set_key`; with a key in force it can only arrive
signed with that key; without one, any local process could send it).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import time
from pathlib import Path

from autopilot.interface.atomic import atomic_write
from autopilot.interface.private_file import read_private_file
from autopilot.interface.mavlink import dialect

KEY_BYTES = 32
"""Length of a MAVLink 2 signing key (bytes)."""
EPOCH_UNIX_S = 1420070400
"""2015-01-01T00:00:00Z as Unix time (s): origin of the signing timestamp."""
TICKS_PER_S = 100_000
"""Signing timestamp units per second (10 us)."""
MAX_TIMESTAMP = (1 << 48) - 1
"""Largest signing timestamp (48 bits)."""
NEW_STREAM_TOLERANCE_S = 60.0
"""A new stream may start at most this far (s) behind our timestamp (MAVLink guide, ArduPilot, pymavlink)."""
FUTURE_TOLERANCE_S = 60.0
"""A packet's timestamp may be at most this far (s) ahead of the vehicle's clock (the larger of our
timestamp and the wall clock); beyond it the packet is refused and its timestamp never adopted or saved."""
LEASE_S = 30.0
"""Margin (s of timestamp) the state file holds above the current timestamp."""
SAVE_INTERVAL_S = 10.0
"""Default period (s, wall clock) of the state-file rewrite."""

_SIG = dialect.MAVLINK_SIGNATURE_BLOCK_LEN
_PRINTABLE = frozenset(range(0x20, 0x7F)) | {0x09, 0x0A, 0x0D}

OK, UNSIGNED, BAD_SIGNATURE, REPLAY, FUTURE = "ok", "unsigned", "bad_signature", "replay", "future"
"""Results of :meth:`Signing.check`."""


class SigningError(ValueError):
    """A refused key file or signing state file (the message names the file and the reason)."""


def passphrase_key(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase: SHA-256 of its UTF-8 bytes (as MAVProxy's ``signing setup``)."""
    if not passphrase:
        raise SigningError("empty signing passphrase")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def unix_to_ticks(t_unix_s: float) -> int:
    """Signing timestamp (10 us units since 2015-01-01) of a Unix time (s); 0 before 2015."""
    return max(0, int((t_unix_s - EPOCH_UNIX_S) * TICKS_PER_S))


def load_key(path) -> bytes:
    """The 32-byte signing key of a key file (raw key or passphrase; see the module docstring)."""
    path = Path(path)
    data = read_private_file(path, "signing key file", 64 * 1024 + 1, SigningError)
    if not data:
        raise SigningError(f"signing key file {path}: empty")
    if len(data) == KEY_BYTES and not set(data) <= _PRINTABLE:
        return data
    if len(data) > 64 * 1024:
        raise SigningError(f"signing key file {path}: larger than 64 KiB: not a key or a passphrase")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SigningError(f"signing key file {path}: neither {KEY_BYTES} raw bytes nor a UTF-8 "
                           f"passphrase ({len(data)} bytes)") from None
    for ending in ("\r\n", "\n", "\r"):
        if text.endswith(ending):
            text = text[: -len(ending)]
            break
    if not text:
        raise SigningError(f"signing key file {path}: empty passphrase")
    return passphrase_key(text)


def write_key_file(path, key: bytes) -> None:
    """Write a 32-byte raw key to ``path`` with mode 0600 (atomically). Refuses a key that
    :func:`load_key` would read back as a passphrase (all printable)."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
    if set(key) <= _PRINTABLE:
        raise ValueError("an all-printable key would be read back as a passphrase: write the passphrase")
    with atomic_write(path, "wb", permissions=0o600) as fh:
        fh.write(bytes(key))


class Signing:
    """Signing key, timestamp and stream table shared by every ground-station link of the vehicle.

    ``key``: 32 bytes, or None (signing off: :meth:`check` accepts everything, nothing is signed).
    ``state_path``: the timestamp state file (None: not persisted; the timestamp then starts at the wall
    clock). ``save_interval_s`` (s): period of the state-file rewrite. ``clock``: Unix time (s), for tests.
    A state file that exists but cannot be read raises :class:`SigningError` (refusing to guess a
    timestamp that might go back).
    """

    def __init__(self, key: bytes | None = None, state_path=None, save_interval_s: float = SAVE_INTERVAL_S,
                 clock=time.time):
        if key is not None and len(key) != KEY_BYTES:
            raise SigningError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
        if save_interval_s <= 0 or save_interval_s >= LEASE_S:
            raise ValueError(f"save_interval_s must be in (0, {LEASE_S}) s")
        self.key = None if key is None else bytes(key)
        self.state_path = None if state_path is None else Path(state_path)
        self.save_interval_s = save_interval_s
        self._clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}  # (link_id, sysid, compid) -> last timestamp
        restored = self._restore()
        self._next = max(restored, unix_to_ticks(clock()))
        """Next timestamp to use (10 us units): above every one used or accepted so far."""
        self._lease = 0  # timestamp up to which the state file covers us
        self._saved_at = -float("inf")
        self.saves = 0
        """Number of state-file writes."""
        if self.state_path is not None:
            self.save()

    @classmethod
    def from_files(cls, key_path=None, state_path=None, **kwargs) -> "Signing":
        """Signing with the key of ``key_path`` (None: signing off) and the timestamp of ``state_path``."""
        return cls(None if key_path is None else load_key(key_path), state_path, **kwargs)

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Change the key at run time (in memory only: the key file is not rewritten), e.g. from an
        accepted SETUP_SIGNING: None or 32 zero bytes turn signing off. The stream table is cleared; our
        timestamp becomes at least ``initial_timestamp`` (10 us units since 2015-01-01), unless that is more
        than ``FUTURE_TOLERANCE_S`` ahead of the vehicle's clock (then it is ignored)."""
        if key is not None and len(key) != KEY_BYTES:
            raise SigningError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
        self.key = None if key is None or not any(key) else bytes(key)
        self._streams.clear()
        ahead = max(self._next, unix_to_ticks(self._clock())) + int(FUTURE_TOLERANCE_S * TICKS_PER_S)
        if 0 <= initial_timestamp <= min(MAX_TIMESTAMP, ahead):  # a far-future start is not adopted either
            self._next = max(self._next, int(initial_timestamp))

    @property
    def enabled(self) -> bool:
        """True when a key is configured."""
        return self.key is not None

    @property
    def timestamp(self) -> int:
        """The next timestamp to be used (10 us units since 2015-01-01)."""
        return self._next

    # --- state file ---------------------------------------------------------------------------------

    def _restore(self) -> int:
        if self.state_path is None or not self.state_path.exists():
            return 0
        try:
            value = json.loads(self.state_path.read_text())["timestamp_10us"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SigningError(f"signing state file {self.state_path}: unreadable ({exc}); remove it only if "
                               "the wall clock is known to be right") from None
        if not isinstance(value, int) or not 0 <= value <= MAX_TIMESTAMP:
            raise SigningError(f"signing state file {self.state_path}: timestamp_10us {value!r} out of range")
        return value

    def save(self) -> None:
        """Write the lease (current timestamp + ``LEASE_S``) to the state file (no-op without one)."""
        if self.state_path is None:
            return
        lease = min(self._next + int(LEASE_S * TICKS_PER_S), MAX_TIMESTAMP)
        with atomic_write(self.state_path, "w", permissions=0o600) as fh:
            json.dump({"timestamp_10us": lease, "saved_unix_s": round(self._clock(), 3),
                       "comment": "MAVLink 2 signing timestamp lease (10 us units since 2015-01-01)"}, fh)
        self._lease = lease
        self._saved_at = self._clock()
        self.saves += 1

    def maybe_save(self) -> None:
        """Rewrite the state file if ``save_interval_s`` passed since the last write."""
        if self.state_path is not None and self._clock() - self._saved_at >= self.save_interval_s:
            self.save()

    def close(self) -> None:
        """Persist the timestamp (call at shutdown)."""
        self.save()

    # --- outgoing -----------------------------------------------------------------------------------

    def prepare(self, mav, link_id: int) -> None:
        """Set up the pymavlink packer ``mav`` to sign the next packets on ``link_id`` (0..255); call
        :meth:`commit` after packing. Does nothing (and packets go unsigned) without a key."""
        if self.key is None:
            mav.signing.sign_outgoing = False
            return
        ts = max(self._next, unix_to_ticks(self._clock()))
        if self.state_path is not None and ts + 1 >= self._lease:
            self._next = ts
            self.save()  # never sign beyond what a restart would restore
        mav.signing.secret_key = self.key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = ts

    def commit(self, mav) -> None:
        """Take back the timestamp the packer advanced (pymavlink adds 1 per signed packet)."""
        if self.key is not None:
            self._next = max(self._next, mav.signing.timestamp)

    # --- incoming -----------------------------------------------------------------------------------

    def check(self, frame: bytes | bytearray, signed: bool, src_system: int, src_component: int) -> str:
        """Verdict on one CRC-valid MAVLink 2 packet ``frame`` (whole packet, signature block included
        when ``signed``): ``OK``, ``UNSIGNED``, ``BAD_SIGNATURE``, ``REPLAY`` or ``FUTURE``. Always ``OK``
        without a key. Only an accepted packet advances its stream's timestamp and ours."""
        if self.key is None:
            return OK
        if not signed:
            return UNSIGNED
        link_id = frame[-_SIG]
        ts = int.from_bytes(frame[-_SIG + 1:-6], "little")
        digest = hashlib.sha256(self.key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(frame[-6:])):
            return BAD_SIGNATURE
        now = max(self._next, unix_to_ticks(self._clock()))
        if ts > now + FUTURE_TOLERANCE_S * TICKS_PER_S:
            return FUTURE
        stream = (link_id, src_system, src_component)
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                return REPLAY
        elif ts + NEW_STREAM_TOLERANCE_S * TICKS_PER_S < self._next:
            return REPLAY
        self._streams[stream] = ts
        self._next = max(self._next, ts)
        return OK
