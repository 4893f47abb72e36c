"""Reusable fuzz generator for MAVLink 2 ground-station inputs (used by tests/gcs/test_gcs_fuzz.py; aim it at
the whole flying autopilot too).

``fuzz_datagrams(count, seed)`` yields ``count`` :class:`FuzzDatagram` s, deterministic for a seed, each
labelled with what a correct receiver must make of it:

- ``valid``: how many CRC-valid MAVLink 2 packets of the project dialect it holds (a receiver without a
  signing key accepts exactly these); ``signed``: how many of those carry a (random, hence wrong)
  signature block; ``clean``: False if it holds anything else (counted once as ``bad`` per datagram).

Kinds (``KINDS``, weights in ``WEIGHTS``): random bytes; random bytes dense with 0xFD markers; truncated
valid frames; single bit flips of valid frames (CRC errors); MAVLink 1 frames; unknown message ids; unknown
incompatibility flags (CRC made right); payloads longer than their message (CRC made right); header-only
stubs; valid frames followed by garbage; several valid frames in one datagram; valid frames of random
messages with out-of-range contents (NaN, inf, extreme integers, bytes that are no text, random ids and
sequence numbers: they must be *accepted* by the transport and survived by the application); the same
with a random signature; and, every ``huge_every`` datagrams, a 60-64 KiB datagram (random, or packed with
fake headers that pass every cheap check but the CRC).

Against the whole autopilot: send ``d.data`` of every ``fuzz_datagrams(n, seed, target=(SYSID, COMPID))``
to its udpin port from a 127.0.0.1 socket (in batches that fit the receive buffer), then check that it
still flies and answers a :class:`GroundStation`.

:class:`GroundStation` is a small pymavlink ground station on a 127.0.0.1 socket for such tests.
"""

from __future__ import annotations

import math
import random
import re
import select
import socket
import struct
import time
from dataclasses import dataclass
from typing import Iterator

from autopilot.interface.mavlink import dialect

MAX_UDP = 65507
"""Largest UDP payload over IPv4 (bytes)."""
TIMEOUT_S = 5.0
"""Default deadline (s) of the waits of the helpers."""

_HEADER = struct.Struct("<BBBBBBBHB")
_CLASSES = sorted(dialect.mavlink_map.values(), key=lambda c: c.id)
_IDS = frozenset(dialect.mavlink_map)
_CODE = re.compile(r"(\d*)([a-zA-Z?])")
_INT_RANGE = {"b": (-128, 127), "B": (0, 255), "h": (-32768, 32767), "H": (0, 65535),
              "i": (-2 ** 31, 2 ** 31 - 1), "I": (0, 2 ** 32 - 1), "q": (-2 ** 63, 2 ** 63 - 1),
              "Q": (0, 2 ** 64 - 1)}
_FLOATS = (math.nan, math.inf, -math.inf, -0.0, 0.0, 3.4e38, -3.4e38, 1e-45, 1.0, -1.0)


@dataclass(frozen=True)
class FuzzDatagram:
    """One fuzz datagram and what a correct receiver must make of it (see the module docstring)."""

    kind: str
    data: bytes
    valid: int = 0
    signed: int = 0
    clean: bool = False


def frame(cls, payload: bytes, *, sysid: int = 255, compid: int = 190, seq: int = 0, flags: int = 0,
          compat: int = 0, signature: bytes = b"", crc_extra: int | None = None) -> bytes:
    """A MAVLink 2 packet of message class ``cls`` with ``payload`` as is (any length <= 255) and a
    correct CRC (unless ``crc_extra`` overrides the message's); ``signature``: 13 bytes when ``flags``
    has the signed bit."""
    head = _HEADER.pack(0xFD, len(payload), flags, compat, seq, sysid, compid, cls.id & 0xFFFF, cls.id >> 16)
    crc = dialect.x25crc(head[1:] + payload)
    crc.accumulate(bytes([cls.crc_extra if crc_extra is None else crc_extra]))
    return head + payload + struct.pack("<H", crc.crc) + signature


def _values(rng: random.Random, fmt: str) -> list:
    values = []
    for count, code in _CODE.findall(fmt.lstrip("<")):
        n = int(count) if count else 1
        if code == "s":
            values.append(bytes(rng.randrange(256) for _ in range(n)))
            continue
        for _ in range(n):
            if code in "fd":
                values.append(rng.choice(_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6))
            else:
                lo, hi = _INT_RANGE[code]
                values.append(rng.choice((lo, hi, 0, 1, hi // 2)) if rng.random() < 0.5 else rng.randint(lo, hi))
    return values


def _flat_index(cls, field: str) -> int | None:
    """Index of ``field`` among the values of ``cls.unpacker`` (wire order, arrays expanded, strings one)."""
    if field not in cls.ordered_fieldnames:
        return None
    k = 0
    for name, n in zip(cls.ordered_fieldnames, cls.array_lengths):
        if name == field:
            return k
        k += 1 if n == 0 or cls.fieldtypes[cls.fieldnames.index(name)] == "char" else n
    return None


def out_of_range_payload(rng: random.Random, cls, target: tuple[int, int] | None = None) -> bytes:
    """A full-length payload of ``cls`` with extreme or random field values (floats may be NaN/inf),
    trailing zeros stripped (at least one byte kept) as MAVLink 2 senders do. ``target``: (system,
    component) written to target_system / target_component when the message has them."""
    values = _values(rng, cls.unpacker.format)
    if target is not None:
        for field, value in zip(("target_system", "target_component"), target):
            k = _flat_index(cls, field)
            if k is not None:
                values[k] = value
    payload = cls.unpacker.pack(*values)
    end = len(payload)
    while end > 1 and payload[end - 1] == 0:
        end -= 1
    return payload[:end]


def valid_frame(rng: random.Random, signed: bool = False, target: tuple[int, int] | None = None) -> bytes:
    """A CRC-valid MAVLink 2 packet of a random message of the dialect, random ids and contents;
    ``signed``: with a random 13-byte signature block; ``target``: (system, component) the message is
    addressed to if it has target fields (else random)."""
    cls = rng.choice(_CLASSES)
    sig = bytes(rng.randrange(256) for _ in range(13)) if signed else b""
    return frame(cls, out_of_range_payload(rng, cls, target), sysid=rng.randrange(256), compid=rng.randrange(256),
                 seq=rng.randrange(256), flags=1 if signed else 0, signature=sig)


def _random(rng, n):
    return rng.randbytes(n)


def _marker_dense(rng, n):
    return bytes(0xFD if rng.random() < 0.3 else rng.randrange(256) for _ in range(n))


def _gen_random(rng):
    return FuzzDatagram("random", _random(rng, rng.randint(1, 300)))


def _gen_markers(rng):
    return FuzzDatagram("markers", _marker_dense(rng, rng.randint(1, 300)))


def _gen_truncated(rng):
    f = valid_frame(rng, signed=rng.random() < 0.3)
    return FuzzDatagram("truncated", f[:rng.randint(1, len(f) - 1)])


def _gen_bitflip(rng):
    f = bytearray(valid_frame(rng))
    k = rng.randrange(1, len(f))  # the marker stays: the frame must be found, then refused
    f[k] ^= 1 << rng.randrange(8)
    return FuzzDatagram("bitflip", bytes(f))


def _gen_mavlink1(rng):
    cls = rng.choice([c for c in _CLASSES if c.id < 256])
    payload = out_of_range_payload(rng, cls)[: 255]
    head = struct.pack("<BBBBBB", 0xFE, len(payload), rng.randrange(256), 255, 190, cls.id)
    crc = dialect.x25crc(head[1:] + payload)
    crc.accumulate(bytes([cls.crc_extra]))
    return FuzzDatagram("mavlink1", head + payload + struct.pack("<H", crc.crc))


def _gen_unknown_id(rng):
    msg_id = rng.randrange(1 << 24)
    while msg_id in _IDS:
        msg_id = rng.randrange(1 << 24)
    payload = _random(rng, rng.randint(1, 255))
    head = _HEADER.pack(0xFD, len(payload), 0, 0, 0, 255, 190, msg_id & 0xFFFF, msg_id >> 16)
    crc = dialect.x25crc(head[1:] + payload)
    crc.accumulate(bytes([rng.randrange(256)]))
    return FuzzDatagram("unknown_id", head + payload + struct.pack("<H", crc.crc))


def _gen_bad_flags(rng):
    cls = rng.choice(_CLASSES)
    flags = rng.randrange(2, 256)
    sig = bytes(13) if flags & 1 else b""
    return FuzzDatagram("bad_flags", frame(cls, out_of_range_payload(rng, cls), flags=flags, signature=sig))


def _gen_oversized(rng):
    small = [c for c in _CLASSES if c.unpacker.size < 255]
    cls = rng.choice(small)
    payload = cls.unpacker.pack(*_values(rng, cls.unpacker.format))
    payload += _random(rng, rng.randint(1, 255 - len(payload)))
    return FuzzDatagram("oversized", frame(cls, payload))


def _gen_stub(rng):
    return FuzzDatagram("stub", bytes([0xFD]) + _random(rng, rng.randint(0, 11)))


def _gen_valid_garbage(rng):
    return FuzzDatagram("valid+garbage", valid_frame(rng) + _random(rng, rng.randint(1, 40)), valid=1)


def _gen_multi(rng):
    k = rng.randint(2, 8)
    return FuzzDatagram("multi", b"".join(valid_frame(rng) for _ in range(k)), valid=k, clean=True)


def _gen_valid(rng, target=None):
    aimed = target if target is not None and rng.random() < 0.5 else None
    return FuzzDatagram("valid_out_of_range", valid_frame(rng, target=aimed), valid=1, clean=True)


def _gen_signed(rng):
    return FuzzDatagram("signed_random", valid_frame(rng, signed=True), valid=1, signed=1, clean=True)


def _gen_huge(rng):
    if rng.random() < 0.5:
        return FuzzDatagram("huge_random", _random(rng, rng.randint(60000, MAX_UDP)))
    # fake HEARTBEAT headers with a zero-length payload and a wrong CRC, back to back: every cheap
    # check passes, only the CRC refuses them (worst case for the decoder's time per datagram)
    fake = _HEADER.pack(0xFD, 0, 0, 0, 0, 1, 1, 0, 0) + b"\x00\x00"
    n = MAX_UDP // len(fake)
    return FuzzDatagram("huge_fake_headers", fake * n)


GENERATORS = {
    "random": _gen_random, "markers": _gen_markers, "truncated": _gen_truncated, "bitflip": _gen_bitflip,
    "mavlink1": _gen_mavlink1, "unknown_id": _gen_unknown_id, "bad_flags": _gen_bad_flags,
    "oversized": _gen_oversized, "stub": _gen_stub, "valid+garbage": _gen_valid_garbage, "multi": _gen_multi,
    "valid_out_of_range": _gen_valid, "signed_random": _gen_signed,
}
KINDS = tuple(GENERATORS) + ("huge_random", "huge_fake_headers")
"""Every kind of datagram the generator makes."""
WEIGHTS = {"random": 10, "markers": 8, "truncated": 10, "bitflip": 10, "mavlink1": 6, "unknown_id": 6,
           "bad_flags": 5, "oversized": 5, "stub": 4, "valid+garbage": 6, "multi": 4,
           "valid_out_of_range": 20, "signed_random": 6}


def fuzz_datagrams(count: int, seed: int = 0, huge_every: int = 2000,
                   target: tuple[int, int] | None = None) -> Iterator[FuzzDatagram]:
    """``count`` fuzz datagrams (deterministic for ``seed``); one in ``huge_every`` is 60-64 KiB.
    ``target``: (system, component) of the vehicle: half the valid out-of-range messages that have target
    fields are then addressed to it (COMMAND_LONG, PARAM_SET, MISSION_ITEM_INT ... reach its handlers)."""
    rng = random.Random(seed)
    kinds, weights = list(WEIGHTS), list(WEIGHTS.values())
    for k in range(count):
        if huge_every and k % huge_every == huge_every - 1:
            yield _gen_huge(rng)
        else:
            kind = rng.choices(kinds, weights)[0]
            yield _gen_valid(rng, target) if kind == "valid_out_of_range" else GENERATORS[kind](rng)


class GroundStation:
    """A pymavlink ground station on a UDP socket bound to 127.0.0.1 (``port`` 0: ephemeral), MAVLink 2
    with the project dialect; ``key`` (32 bytes) signs what it sends on ``link_id`` and makes it verify
    what it receives (pymavlink's own check). Every wait is bounded by a deadline."""

    def __init__(self, port: int = 0, sysid: int = 255, compid: int = 190, key: bytes | None = None,
                 link_id: int = 0, timestamp: int | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.address = self.sock.getsockname()
        self.mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rejected = 0
        """Received packets pymavlink refused (bad signature, unsigned with a key, ...)."""
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = (int((time.time() - 1420070400) * 100_000)
                                          if timestamp is None else timestamp)

    def pack(self, msg) -> bytes:
        """One packet of ``msg`` (sequence and signing timestamp advance)."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def send(self, msg, addr) -> bytes:
        """Pack ``msg`` and send it to ``addr``; the bytes sent."""
        data = self.pack(msg)
        self.sock.sendto(data, addr)
        return data

    def send_raw(self, data: bytes, addr) -> None:
        self.sock.sendto(data, addr)

    def heartbeat(self, mav_type: int = dialect.MAV_TYPE_GCS):
        return dialect.MAVLink_heartbeat_message(mav_type, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)

    def receive(self, count: int = 1, timeout_s: float = 5.0) -> list:
        """At least ``count`` messages (msg, addr) within ``timeout_s`` (fewer if the deadline passes)."""
        out = []
        deadline = time.monotonic() + timeout_s
        while len(out) < count and (remaining := deadline - time.monotonic()) > 0:
            if not select.select([self.sock], [], [], remaining)[0]:
                break
            data, addr = self.sock.recvfrom(65535)
            for i in range(len(data)):
                try:
                    m = self.mav.parse_char(data[i:i + 1])
                except dialect.MAVError:
                    self.rejected += 1
                    continue
                if m is not None:
                    out.append((m, addr))
        return out

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def poll_until(links, count: int, timeout_s: float = TIMEOUT_S, t_s=None) -> list:
    """Poll until ``count`` messages arrived or the deadline passed (waiting in select, not sleeping)."""
    out: list = []
    deadline = time.monotonic() + timeout_s
    while True:
        out += links.poll(t_s)
        remaining = deadline - time.monotonic()
        if len(out) >= count or remaining <= 0:
            return out
        select.select(links.filenos(), [], [], remaining)


def poll_stat(links, endpoint: int, key: str, value: int, timeout_s: float = TIMEOUT_S) -> list:
    """Poll until stats[endpoint][key] reaches ``value`` (or the deadline passes); the messages received."""
    out = []
    deadline = time.monotonic() + timeout_s
    while links.stats[endpoint][key] < value and (remaining := deadline - time.monotonic()) > 0:
        select.select(links.filenos(), [], [], remaining)
        out += links.poll()
    return out
