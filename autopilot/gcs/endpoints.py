"""UDP endpoints of the autopilot towards ground stations (GCS): MAVLink 2, non-blocking, one thread.

Endpoint specs follow MAVProxy / ArduPilot SITL:

- ``udpout:127.0.0.1:14550``: bind an ephemeral port on 127.0.0.1 and send to 127.0.0.1:14550, always
  (that port is where MAVProxy ``--master udp:127.0.0.1:14550`` or QGroundControl listen); any address
  that answers to our port with a valid packet becomes a peer too.
- ``udpin:127.0.0.1:14540`` (``udp:`` is an alias): bind 127.0.0.1:14540 and answer to every remote
  address that sent a valid packet (several ground stations at once, at most ``max_peers`` per
  endpoint: the one heard from least recently is forgotten first). Port 0 binds an ephemeral port
  (:meth:`GcsLinks.address` tells which).

Only 127.0.0.1 is accepted in a spec (``ValueError`` otherwise). Defaults: :data:`DEFAULT_ENDPOINTS`.

Every endpoint has its own pymavlink packer (``srcSystem``/``srcComponent`` from SYSID_THISMAV /
COMPID_THISMAV, its own sequence number, signing ``link_id`` = endpoint index) and speaks MAVLink 2 only.
A *valid* packet is a MAVLink 2 packet of the project dialect (:mod:`autopilot.interface.mavlink`) with a good CRC,
known incompatibility flags and a payload no longer than its message; with signing on
(:class:`~autopilot.gcs.signing.Signing` with a key) it must also carry a good signature and a fresh
timestamp. Nothing ever raises on received data: everything is counted in :attr:`GcsLinks.stats`, one
dict per endpoint:

- ``datagrams_in``: datagrams received; ``packets_in``: valid packets accepted (returned by poll);
- ``bad``: datagrams holding anything else (garbage, truncated or MAVLink 1 frames, CRC errors, unknown
  message ids, oversized payloads, unknown flags), counted once per datagram; its valid packets are
  still used (up to :data:`MAX_PACKETS_PER_DATAGRAM` packets and :data:`MAX_CRC_FAILURES_PER_DATAGRAM`
  CRC failures per datagram: beyond, the rest of the datagram is dropped and it counts as ``bad``);
- ``unsigned_dropped``, ``bad_signature_dropped``, ``replay_dropped``, ``future_dropped`` (a timestamp
  more than a minute ahead of the vehicle's clock): CRC-valid packets refused by the
  signing policy, per packet;
- ``packets_out``: datagrams sent (one packet each, per peer); ``send_errors``: sends the OS refused;
- ``peers``: addresses currently sent to; ``peers_forgotten``: peers dropped to respect ``max_peers``.

A ground station is known by its HEARTBEAT: :attr:`GcsLinks.last_gcs_heartbeat_s` maps the system id of
every GCS (HEARTBEAT.type == MAV_TYPE_GCS, from an accepted packet) to the time of its last heartbeat on
the clock of :meth:`GcsLinks.poll` (``t_s``, default ``time.monotonic()``), for the GCS failsafe.

With a :class:`~autopilot.gcs.tlog.TlogWriter`, every packet sent (once, whatever the number of peers)
and every packet accepted is logged. With signing on, accepted messages have ``get_signed()`` True and
``get_link_id()`` set (they were authenticated).

Fair, bounded intake (a flood from one address cannot crowd out another ground station, nor stall
the flight loop). Every learnt peer gets its own socket, bound to the endpoint's address with
SO_REUSEPORT and connected to the peer: the kernel then queues each peer's datagrams apart (a
connected socket is the better match), so a flooding peer overflows only its own queue, and what a
peer not learnt yet sends (garbage included) waits in the endpoint's own socket. :meth:`GcsLinks.poll`
reads the sockets round-robin, :data:`POLL_BATCH` datagrams at a time, at most ``max_datagrams`` per
socket per call (with a time budget ``budget_s``: :data:`MAX_DATAGRAMS_PER_PEER` per learnt peer), and
stops at its budget; what is left waits in the kernel (whose queue drops
beyond its size). Counted per endpoint: ``capped`` (sockets left with data at their cap) and
``budget_stops`` (polls ended by the budget). A packet's CRC is checked before pymavlink decodes
anything, and a valid packet whose message id is not in ``accept_ids`` is then dropped undecoded
(``unwanted``). The
price: with SO_REUSEPORT another process *of the same user* could bind the port too (one of another
user cannot); a second GcsLinks on a taken udpin port is still refused (a plain probe bind first).

The links belong to one thread: wait on :meth:`GcsLinks.filenos` with ``select`` (or just call
:meth:`GcsLinks.poll` every loop); :meth:`GcsLinks.receive_datagram` feeds bytes without a socket
(replays, fuzzing). ``close()`` (or ``with``) closes the sockets, saves the signing timestamp and closes
the tlog.
"""

from __future__ import annotations

import io
import ipaddress
import socket
import time
from dataclasses import dataclass

from autopilot.interface.mavlink import dialect

from .signing import BAD_SIGNATURE, FUTURE, OK, REPLAY, UNSIGNED, Signing
from .tlog import TlogWriter

HOST = "127.0.0.1"
"""The only host an endpoint binds or sends to."""
DEFAULT_ENDPOINTS = ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14540")
"""Default endpoints: ArduPilot SITL's GCS output and an input for more ground stations."""
MAX_PEERS = 8
"""Default largest number of learnt peers per endpoint."""
MAX_DATAGRAMS_PER_POLL = 1024
"""Default bound on the datagrams read per socket by one poll."""
MAX_DATAGRAMS_PER_PEER = 32
"""Datagrams read from one learnt peer's socket per poll with a time budget (a ground station sends a
few per loop; a flooder's excess waits, then the kernel drops it)."""
POLL_BATCH = 4
"""Datagrams read from one socket before the next socket's turn (round-robin)."""
_REUSEPORT = getattr(socket, "SO_REUSEPORT", None)
MAX_PACKETS_PER_DATAGRAM = 128
"""Packets decoded per datagram at most (a 1500-byte MTU holds <= 125); the rest of a datagram beyond it
is dropped and the datagram counted ``bad``, so that one 64 KiB datagram cannot stall the loop."""
MAX_CRC_FAILURES_PER_DATAGRAM = 64
"""Candidate frames failing the CRC per datagram at most before the rest of the datagram is dropped (it
is ``bad`` anyway): bounds the time a datagram of forged headers costs."""
RECEIVE_BUFFER_BYTES = 1 << 20
"""Socket receive buffer asked for (bytes; the kernel may cap it)."""

_MARKER = dialect.PROTOCOL_MARKER_V2
_HEADER = dialect.HEADER_LEN_V2
_SIGNED = dialect.MAVLINK_IFLAG_SIGNED
_SIG = dialect.MAVLINK_SIGNATURE_BLOCK_LEN
_MAP = dialect.mavlink_map
_MARKER_BYTE = bytes([_MARKER])
_x25crc = dialect.x25crc
_CRC_EXTRA = {msg_id: bytes([cls.crc_extra]) for msg_id, cls in _MAP.items()}
_HEARTBEAT = dialect.MAVLINK_MSG_ID_HEARTBEAT
_GCS = dialect.MAV_TYPE_GCS
_KINDS = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout"}
_STAT_KEYS = ("datagrams_in", "packets_in", "bad", "unsigned_dropped", "bad_signature_dropped",
              "replay_dropped", "future_dropped", "packets_out", "send_errors", "peers", "peers_forgotten", "unwanted",
              "capped", "budget_stops")
_DROPS = {UNSIGNED: "unsigned_dropped", BAD_SIGNATURE: "bad_signature_dropped", REPLAY: "replay_dropped",
          FUTURE: "future_dropped"}


@dataclass(frozen=True)
class EndpointSpec:
    """A parsed endpoint spec: ``kind`` "udpin" or "udpout", and its 127.0.0.1 port."""

    kind: str
    port: int

    @classmethod
    def parse(cls, spec: str) -> "EndpointSpec":
        """``udpin:127.0.0.1:PORT`` (``udp:`` alias; PORT 0 = ephemeral) or ``udpout:127.0.0.1:PORT``."""
        parts = str(spec).split(":")
        if len(parts) != 3 or parts[0] not in _KINDS or not parts[2].isdigit():
            raise ValueError(f"endpoint {spec!r}: expected 'udpin:127.0.0.1:PORT' or 'udpout:127.0.0.1:PORT'")
        kind, host, port = _KINDS[parts[0]], parts[1], int(parts[2])
        if host != HOST:
            raise ValueError(f"endpoint {spec!r}: host {host!r} refused: ground-station links only use {HOST}")
        if not (0 if kind == "udpin" else 1) <= port <= 65535:
            raise ValueError(f"endpoint {spec!r}: port {port} out of range")
        return cls(kind, port)

    def __str__(self) -> str:
        return f"{self.kind}:{HOST}:{self.port}"


@dataclass(frozen=True)
class Received:
    """One accepted message: ``msg`` (pymavlink message of the project dialect), the index of the
    ``endpoint`` it came in on, the remote ``addr`` (host, port) to answer to, and ``t_s`` (poll clock, s)."""

    msg: object
    endpoint: int
    addr: tuple[str, int]
    t_s: float


class _Endpoint:
    def __init__(self, spec: EndpointSpec, index: int, src_system: int, src_component: int):
        self.spec = spec
        self.index = index
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            except OSError:
                pass
            port = spec.port if spec.kind == "udpin" else 0
            if port and _REUSEPORT is not None:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                    probe.bind((HOST, port))  # refuses a port taken by anyone, another autopilot included
            if _REUSEPORT is not None:
                self.sock.setsockopt(socket.SOL_SOCKET, _REUSEPORT, 1)
            self.sock.bind((HOST, port))
            self.sock.setblocking(False)
        except OSError as exc:
            self.sock.close()
            raise OSError(exc.errno, f"ground-station endpoint {spec}: cannot bind: {exc.strerror}") from None
        self.address = self.sock.getsockname()
        self.target = (HOST, spec.port) if spec.kind == "udpout" else None
        self.learnt: dict[tuple[str, int], float] = {}  # peer -> last time heard (poll clock), LRU order
        self.conns: dict[tuple[str, int], socket.socket] = {}  # peer -> its connected socket
        self._turn = 0  # round-robin start
        self._out = io.BytesIO()
        self.mav = dialect.MAVLink(self._out, srcSystem=src_system, srcComponent=src_component)
        self.parser = dialect.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self.stats = dict.fromkeys(_STAT_KEYS, 0)

    def peers(self) -> list[tuple[str, int]]:
        out = [] if self.target is None else [self.target]
        return out + [p for p in self.learnt if p != self.target]

    def pack(self, msg, signing: Signing | None) -> bytes:
        """One packet of ``msg`` from this endpoint's packer (sequence and signature advance)."""
        self._out.seek(0)
        self._out.truncate()
        if signing is not None:
            signing.prepare(self.mav, self.index)
        self.mav.send(msg)
        if signing is not None:
            signing.commit(self.mav)
        return self._out.getvalue()

    def connect(self, addr) -> None:
        """A socket of our own for ``addr`` (see the module docstring); nothing if the OS refuses."""
        if _REUSEPORT is None or addr in self.conns:
            return
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)  # as the endpoint's own
            except OSError:
                pass
            s.setsockopt(socket.SOL_SOCKET, _REUSEPORT, 1)
            s.bind(self.address)
            s.connect(addr)
            s.setblocking(False)
        except OSError:
            s.close()
            return
        self.conns[addr] = s

    def disconnect(self, addr) -> None:
        s = self.conns.pop(addr, None)
        if s is not None:
            s.close()

    def sources(self, cap: int | None) -> list[tuple[socket.socket, int | None]]:
        """(socket, cap) of this poll: the learnt peers' in rotating order."""
        conns = list(self.conns.values())
        if conns:
            self._turn = (self._turn + 1) % len(conns)
            conns = conns[self._turn:] + conns[:self._turn]
        return [(c, cap) for c in conns]

    def close(self) -> None:
        for c in self.conns.values():
            c.close()
        self.conns.clear()
        self.sock.close()

    def sendto(self, data: bytes, addr) -> bool:
        try:
            self.sock.sendto(data, addr)
        except OSError:  # buffer full, ICMP error queued, ...: never fatal for the flight loop
            self.stats["send_errors"] += 1
            return False
        self.stats["packets_out"] += 1
        return True


class GcsLinks:
    """The ground-station endpoints of the vehicle (see the module docstring).

    ``endpoints``: specs (:data:`DEFAULT_ENDPOINTS`); ``src_system``, ``src_component``: our MAVLink
    identity (SYSID_THISMAV, COMPID_THISMAV); ``signing``: a :class:`Signing` (None or keyless: no
    signing); ``tlog``: a :class:`TlogWriter` or None; ``max_peers``: learnt peers kept per endpoint.
    ``accept_ids``: message ids worth decoding (None: all); other valid packets are dropped undecoded
    (``unwanted``). ``close()`` (or ``with``) closes the sockets, persists the signing timestamp and closes
    the tlog.
    """

    def __init__(self, endpoints=DEFAULT_ENDPOINTS, src_system: int = 1, src_component: int = 1,
                 signing: Signing | None = None, tlog: TlogWriter | None = None, max_peers: int = MAX_PEERS,
                 accept_ids=None):
        if not (1 <= int(src_system) <= 255 and 1 <= int(src_component) <= 255):
            raise ValueError(f"MAVLink ids out of range 1..255: system {src_system}, component {src_component}")
        if max_peers < 1:
            raise ValueError("max_peers must be >= 1")
        specs = [EndpointSpec.parse(s) if not isinstance(s, EndpointSpec) else s for s in endpoints]
        if not specs:
            raise ValueError("no ground-station endpoint")
        self.src_system, self.src_component = int(src_system), int(src_component)
        self.signing = signing
        """The :class:`Signing` given (its timestamp is saved by poll and close), or None; its key may
        change at run time (:meth:`Signing.set_key`), the links follow."""
        self.tlog = tlog
        self.max_peers = max_peers
        self._accept = None if accept_ids is None else frozenset(int(i) for i in accept_ids)
        self._eps: list[_Endpoint] = []
        try:
            for i, spec in enumerate(specs):
                self._eps.append(_Endpoint(spec, i, self.src_system, self.src_component))
        except OSError:
            self._close_sockets()
            raise
        self.last_gcs_heartbeat_s: dict[int, float] = {}
        """System id of each ground station -> time (poll clock, s) of its last HEARTBEAT."""
        self._closed = False

    # --- introspection ------------------------------------------------------------------------------

    @property
    def specs(self) -> list[EndpointSpec]:
        """The endpoints, in index order."""
        return [ep.spec for ep in self._eps]

    def address(self, endpoint: int) -> tuple[str, int]:
        """The (host, port) endpoint ``endpoint`` is bound to."""
        return self._eps[endpoint].address

    def peers(self, endpoint: int) -> list[tuple[str, int]]:
        """Addresses :meth:`send` sends to on ``endpoint`` (udpout: the target first)."""
        return self._eps[endpoint].peers()

    def filenos(self) -> list[int]:
        """File descriptors of the sockets, to wait on with ``select`` before :meth:`poll`."""
        return [s.fileno() for ep in self._eps for s in (ep.sock, *ep.conns.values()) if s.fileno() >= 0]

    @property
    def stats(self) -> list[dict[str, int]]:
        """Counters of every endpoint (copies; see the module docstring)."""
        out = []
        for ep in self._eps:
            s = dict(ep.stats)
            s["peers"] = len(ep.peers())
            out.append(s)
        return out

    def gcs_heartbeat_age_s(self, t_s: float | None = None) -> float | None:
        """Time (s) since the newest GCS heartbeat of any system at ``t_s`` (poll clock; default
        ``time.monotonic()``), or None if no ground station was ever heard."""
        if not self.last_gcs_heartbeat_s:
            return None
        return (time.monotonic() if t_s is None else t_s) - max(self.last_gcs_heartbeat_s.values())

    def _signer(self) -> Signing | None:
        """The signing in force (None: signing off)."""
        return self.signing if self.signing is not None and self.signing.enabled else None

    # --- receive ------------------------------------------------------------------------------------

    def poll(self, t_s: float | None = None, max_datagrams: int | None = MAX_DATAGRAMS_PER_POLL,
             budget_s: float | None = None) -> list[Received]:
        """Accepted messages pending on every endpoint, without blocking: the sockets read round-robin
        (module docstring), at most ``max_datagrams`` datagrams per socket (None: no bound; with a budget
        at most :data:`MAX_DATAGRAMS_PER_PEER` from each learnt peer's), until ``budget_s`` (s of
        ``time.perf_counter``; None: no budget) is spent. ``t_s``: time of this poll (s) on the clock of
        ``last_gcs_heartbeat_s`` (default ``time.monotonic()``). Never raises on received data."""
        if self._closed:
            return []
        t = time.monotonic() if t_s is None else float(t_s)
        deadline = None if budget_s is None else time.perf_counter() + budget_s
        out: list[Received] = []
        per_peer = max_datagrams if budget_s is None else min(MAX_DATAGRAMS_PER_PEER, max_datagrams or MAX_DATAGRAMS_PER_PEER)
        active = [[ep, sock, cap, 0] for ep in self._eps
                  for sock, cap in (*ep.sources(per_peer), (ep.sock, max_datagrams))]
        while active:
            for entry in list(active):
                ep, sock, cap, n = entry
                done = False
                for _ in range(POLL_BATCH):
                    if cap is not None and n >= cap:
                        ep.stats["capped"] += 1
                        done = True
                        break
                    try:
                        data, addr = sock.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        done = True
                        break
                    except (ConnectionRefusedError, ConnectionResetError):  # ICMP error of an earlier send
                        n += 1
                        continue
                    except OSError:
                        done = True
                        break
                    n += 1
                    self._datagram(ep, data, addr, t, out)
                entry[3] = n
                if done:
                    active.remove(entry)
                if deadline is not None and time.perf_counter() > deadline:
                    if active:
                        ep.stats["budget_stops"] += 1
                    active = []
                    break
        if self.signing is not None:
            self.signing.maybe_save()
        return out

    def receive_datagram(self, endpoint: int, data: bytes, addr: tuple[str, int],
                         t_s: float | None = None) -> list[Received]:
        """Process ``data`` as if it had arrived on ``endpoint`` from ``addr`` (no socket involved): for
        replaying captures and for fuzzing the decoder at full speed. Same counting as :meth:`poll`."""
        out: list[Received] = []
        self._datagram(self._eps[endpoint], bytes(data), addr, time.monotonic() if t_s is None else t_s, out)
        return out

    def _datagram(self, ep: _Endpoint, data: bytes, addr, t: float, out: list) -> None:
        stats = ep.stats
        stats["datagrams_in"] += 1
        n, i, bad = len(data), 0, False
        budget_packets, budget_crc = MAX_PACKETS_PER_DATAGRAM, MAX_CRC_FAILURES_PER_DATAGRAM
        signing, parser = self._signer(), ep.parser
        while i < n:
            if data[i] != _MARKER:
                bad = True
                i = data.find(_MARKER_BYTE, i + 1)
                if i < 0:
                    break
                continue
            if i + _HEADER > n:
                bad = True
                break
            mlen, flags = data[i + 1], data[i + 2]
            if flags & ~_SIGNED:
                bad, i = True, i + 1
                continue
            signed = bool(flags & _SIGNED)
            end = i + _HEADER + mlen + 2 + (_SIG if signed else 0)
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            cls = _MAP.get(msg_id)
            if end > n or cls is None or mlen > cls.unpacker.size:
                bad, i = True, i + 1
                continue
            crc_at = i + _HEADER + mlen
            crc = _x25crc(data[i + 1:crc_at])
            crc.accumulate(_CRC_EXTRA[cls.id])
            if crc.crc != data[crc_at] | data[crc_at + 1] << 8:  # cheap rejection before pymavlink's decode
                bad, i, budget_crc = True, i + 1, budget_crc - 1
                if budget_crc <= 0:
                    break
                continue
            if self._accept is not None and msg_id not in self._accept:  # valid, but not ours to decode
                stats["unwanted"] += 1
                i = end
                continue
            if budget_packets <= 0:
                bad = True
                break
            budget_packets -= 1
            frame = bytearray(data[i:end])
            try:
                m = parser.decode(frame)
            except Exception:  # MAVError (CRC, length) or anything a hostile payload provokes: never raise
                bad, i = True, i + 1
                continue
            i = end
            if signing is not None:
                verdict = signing.check(frame, signed, m.get_srcSystem(), m.get_srcComponent())
                if verdict != OK:
                    stats[_DROPS[verdict]] += 1
                    continue
                m._signed, m._link_id = True, frame[-_SIG]  # authenticated: msg.get_signed() is True
            stats["packets_in"] += 1
            self._learn(ep, addr, t)
            if cls.id == _HEARTBEAT and m.type == _GCS:
                self.last_gcs_heartbeat_s[m.get_srcSystem()] = t
            if self.tlog is not None:
                self.tlog.write(frame)
            out.append(Received(m, ep.index, addr, t))
        if bad:
            stats["bad"] += 1

    def _learn(self, ep: _Endpoint, addr, t: float) -> None:
        learnt = ep.learnt
        if addr in learnt:
            del learnt[addr]  # re-inserted last: dict order is least recently heard first
        else:
            if len(learnt) >= self.max_peers:
                old = next(iter(learnt))
                del learnt[old]
                ep.disconnect(old)
                ep.stats["peers_forgotten"] += 1
            ep.connect(addr)
        learnt[addr] = t

    # --- send ---------------------------------------------------------------------------------------

    def send(self, msg) -> int:
        """Send ``msg`` to every peer of every endpoint (packed once per endpoint); the number of
        datagrams sent. Endpoints without peers are skipped (no sequence number used)."""
        if self._closed:
            return 0
        sent, signer = 0, self._signer()
        for ep in self._eps:
            peers = ep.peers()
            if not peers:
                continue
            data = ep.pack(msg, signer)
            if self.tlog is not None:
                self.tlog.write(data)
            for addr in peers:
                sent += ep.sendto(data, addr)
        return sent

    def send_to(self, endpoint: int, addr: tuple[str, int], msg) -> bool:
        """Send ``msg`` on ``endpoint`` to ``addr`` only (a loopback (host, port), e.g. a
        :attr:`Received.addr`); False if the OS refused it."""
        host, port = addr
        if not ipaddress.ip_address(host).is_loopback or not 1 <= int(port) <= 65535:
            raise ValueError(f"address {addr!r} refused: ground-station links stay on the loopback")
        if self._closed:
            return False
        ep = self._eps[endpoint]
        data = ep.pack(msg, self._signer())
        if self.tlog is not None:
            self.tlog.write(data)
        return ep.sendto(data, (host, int(port)))

    # --- life cycle ---------------------------------------------------------------------------------

    def _close_sockets(self) -> None:
        for ep in self._eps:
            ep.close()

    def close(self) -> None:
        """Close the sockets, persist the signing timestamp, close the tlog (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._close_sockets()
        if self.signing is not None:
            self.signing.close()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
