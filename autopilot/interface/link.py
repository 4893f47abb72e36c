"""MAVLink 2 link between the SITL process (physics) and the autopilot process, over UDP on 127.0.0.1.

The autopilot only ever sees what hardware would give it: sensor messages in, actuator messages out.

Frames. Every simulation step the SITL sends one *frame*: the step's messages (HIL_SENSOR, HIL_GPS,
MBA_JOINT_ENCODERS, MBA_TRUTH, HIL_STATE_QUATERNION ...) followed by ``MBA_FRAME`` (frame_no, time_usec,
msg_count, attempt), which closes it. A frame travels as one UDP datagram (so it arrives whole or not at
all; :class:`SitlLink` refuses frames above ``MAX_DATAGRAM_BYTES``). The autopilot answers with one
``MBA_ACTUATOR_COMMANDS`` carrying the frame_no it answers.

Lockstep (ArduPilot / PX4 SITL style): the SITL does not step its physics until the commands for the
frame have arrived (:meth:`SitlLink.wait_commands`); the autopilot's clock is the frame's ``t_us``. A
frame unanswered within ``timeout_s`` is sent again with ``attempt`` + 1, up to ``max_retries`` times,
then :class:`LinkTimeout` is raised. Because the frame carries its attempt, the autopilot tells a SITL
resend (attempt higher than any seen for that frame: its answer was lost, so it re-sends the same
commands without running its control loop again) from a network duplicate (dropped). Real time: the
SITL never waits; :meth:`SitlLink.poll_commands` returns the newest commands, if any.

Addresses: (host, port) tuples or ``"host:port"`` strings; only 127.0.0.1 is accepted, anything else
raises ``ValueError``. Defaults: the SITL binds 127.0.0.1:9002 and sends to the autopilot at
127.0.0.1:9003, which sends back to 9002. Port 0 binds an ephemeral port (``address`` tells which); a
peer of ``None`` must be set (``link.peer = ...``) before sending.

Identities (:mod:`autopilot.interface.mavlink`): system 1 on both ends, component 158 (MAV_COMP_ID_PERIPHERAL) for the
SITL, 1 (MAV_COMP_ID_AUTOPILOT1) for the autopilot; each end drops (counts as ``ignored``) well-formed
messages from any other sender or of a type it does not expect. Datagrams holding anything that is not
a MAVLink 2 packet of the dialect with a valid CRC count as ``bad`` (once per datagram); the valid
packets in them are still used. Nothing ever raises on received data.

Authentication: each end takes datagrams only from its peer's address and port (others are counted
``foreign`` and dropped before decoding: on loopback a source address cannot be forged without root),
and only frames and commands carrying the run's secret link token (``token``, from the 0600 key file of
:mod:`autopilot.interface.link_key`; others count as ``forged``). Why a token and not MAVLink 2 signing:
on 127.0.0.1 nobody but root sees the traffic, and root reads the key file anyway, so a secret in the
frame is as strong as a signature there; it costs one integer compare per datagram (a hale10 frame is
13 to 34 packets: an HMAC-SHA256 for each is a cost per packet), it has no wall-clock
timestamp to go wrong (the ground-station links' signing had exactly that hole), and replays are what
the frame numbers already refuse. A frame is one datagram, and its closing MBA_FRAME carries the token:
the messages of a datagram without a valid close are never used. A token of 0 (no key file) leaves the
link unauthenticated: address and window checks only.

Windows: the autopilot takes a new frame only if its number is at most ``frame_window`` ahead of the
last one and its time advances (strictly) by at most ``max_frame_step_s`` per frame number (the first
frame: number below ``frame_window``, time at most (frame_no + 1) ``max_frame_step_s``); the SITL takes
commands only for frames it has sent and not had answered. Anything else counts ``out_of_window`` and
moves no counter and no clock: a forged frame_no 0xFFFFFFF0 or time_usec 1e12 is never adopted.

In one process (``mba campaign --engine inprocess``, :mod:`sitl.jobs.inprocess`) the same two ends talk
through an in-memory pipe instead of UDP (``pipe=``, one end each of :func:`memory_pipes`): the same
datagrams, packed and parsed the same way, with the same checks; only the socket is gone.

A link belongs to one thread; ``close()`` (or ``with``) closes its socket.
"""

from __future__ import annotations

import io
import select
import socket
import time
from collections import deque
from dataclasses import dataclass, field

from autopilot.interface.mavlink import AUTOPILOT_COMPONENT_ID, MAX_CHANNELS, SITL_COMPONENT_ID, SYSTEM_ID, dialect

HOST = "127.0.0.1"
"""The only host the link binds or sends to."""
SITL_PORT = 9002
"""Default UDP port the SITL binds (the autopilot's peer)."""
AUTOPILOT_PORT = 9003
"""Default UDP port the autopilot binds (the SITL's peer)."""
MAX_DATAGRAM_BYTES = 65507
"""Largest UDP payload over IPv4 (bytes): the largest frame."""

_MARKER_V2 = dialect.PROTOCOL_MARKER_V2
_HEADER_V2 = dialect.HEADER_LEN_V2
_SIGNED = dialect.MAVLINK_IFLAG_SIGNED
_SIGNATURE = dialect.MAVLINK_SIGNATURE_BLOCK_LEN


class LinkTimeout(TimeoutError):
    """No answer from the peer within the configured time (after every retry)."""


def _address(addr, what: str, allow_port_zero: bool) -> tuple[str, int]:
    """Validated (host, port) from a tuple or ``"host:port"``; only 127.0.0.1 is accepted."""
    if isinstance(addr, str):
        host, sep, port = addr.rpartition(":")
        if not sep or not port.isdigit():
            raise ValueError(f"{what} address {addr!r}: expected '127.0.0.1:PORT'")
        addr = (host, int(port))
    host, port = addr
    if host != HOST:
        raise ValueError(f"{what} address {host!r} refused: the SITL link only uses {HOST} (loopback)")
    if not isinstance(port, int) or not (0 if allow_port_zero else 1) <= port <= 65535:
        raise ValueError(f"{what} port {port!r} out of range")
    return host, port


@dataclass
class Frame:
    """One frame received by the autopilot.

    ``messages`` maps a message type (``"HIL_SENSOR"``) to its messages in arrival order, MBA_FRAME
    excluded. It holds MBA_TRUTH and HIL_STATE_QUATERNION too, for logging: the estimator must not use
    them. ``complete`` is False when the count of messages differs from MBA_FRAME.msg_count (messages
    lost or mixed up on the way).
    """

    frame_no: int
    t_us: int
    messages: dict[str, list] = field(default_factory=dict)
    complete: bool = True


class MemoryPipe:
    """One end of an in-memory datagram pipe (:func:`memory_pipes`): datagrams keep their order and are
    never lost. Receiving never waits: in one thread nothing can arrive during a wait, so a lockstep
    caller lets the peer answer before it waits for the answer."""

    def __init__(self, address: tuple[str, str], peer: tuple[str, str], inbox: deque, outbox: deque):
        self.address, self.peer = address, peer
        self._inbox, self._outbox = inbox, outbox

    def send(self, data: bytes) -> None:
        self._outbox.append((bytes(data), self.address))

    def receive(self) -> tuple[bytes, tuple[str, str]] | None:
        """The oldest datagram and its sender's address, or None."""
        return self._inbox.popleft() if self._inbox else None


def memory_pipes() -> tuple[MemoryPipe, MemoryPipe]:
    """The SITL end and the autopilot end of one in-memory link (``SitlLink(pipe=...)``, ``AutopilotLink(pipe=...)``)."""
    to_sitl, to_autopilot = deque(), deque()
    sitl, autopilot = ("memory", "sitl"), ("memory", "autopilot")
    return MemoryPipe(sitl, autopilot, to_sitl, to_autopilot), MemoryPipe(autopilot, sitl, to_autopilot, to_sitl)


class _Endpoint:
    """UDP socket on 127.0.0.1 (or, with ``pipe``, an in-memory :class:`MemoryPipe`; ``bind`` and ``peer``
    unused) with a MAVLink 2 encoder/decoder of the dialect."""

    def __init__(self, bind, peer, component: int, expected_sender: int, stats: dict[str, int], token: int,
                 pipe: MemoryPipe | None = None):
        self._pipe = pipe
        self.sock = None
        if pipe is not None:
            self._peer = pipe.peer
        else:
            bind = _address(bind, "bind", allow_port_zero=True)
            self._peer = None if peer is None else _address(peer, "peer", allow_port_zero=False)
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                self.sock.bind(bind)
            except OSError:
                self.sock.close()
                raise
        self._out = io.BytesIO()
        self.mav = dialect.MAVLink(self._out, srcSystem=SYSTEM_ID, srcComponent=component)
        """Encoder of this end (``mav.hil_sensor_encode(...)`` builds messages; seq counts packets)."""
        self._sender = (SYSTEM_ID, expected_sender)
        if not 0 <= int(token) < 1 << 64:
            raise ValueError(f"link token {token}: must be a 64-bit unsigned integer (0: no token)")
        self.token = int(token)
        """The run's link token (0: unauthenticated link)."""
        self.stats = {**stats, "datagrams_sent": 0, "datagrams_received": 0, "bad": 0, "ignored": 0,
                      "foreign": 0, "forged": 0, "out_of_window": 0}
        """Counters, see the class docstring."""

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) actually bound (an in-memory end: its pipe's address)."""
        return self._pipe.address if self._pipe is not None else self.sock.getsockname()

    @property
    def peer(self) -> tuple[str, int] | None:
        """Where datagrams are sent."""
        return self._peer

    @peer.setter
    def peer(self, addr) -> None:
        self._peer = _address(addr, "peer", allow_port_zero=False)

    def _send(self, messages) -> None:
        """Pack ``messages`` (seq advancing) into one datagram and send it to the peer."""
        if self._peer is None:
            raise RuntimeError("no peer address: set link.peer before sending")
        self._out.seek(0)
        self._out.truncate()
        for m in messages:
            self.mav.send(m)
        data = self._out.getvalue()
        if len(data) > MAX_DATAGRAM_BYTES:
            raise ValueError(f"{len(data)} bytes do not fit one UDP datagram ({MAX_DATAGRAM_BYTES})")
        if self._pipe is not None:
            self._pipe.send(data)
        else:
            self.sock.sendto(data, self._peer)
        self.stats["datagrams_sent"] += 1

    def _receive(self, timeout_s: float) -> list | None:
        """Messages of the next datagram from the expected sender (None if none within timeout_s; an
        in-memory end never waits)."""
        if self._pipe is not None:
            got = self._pipe.receive()
            if got is None:
                return None
            data, source = got
        else:
            try:
                ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
                if not ready:
                    return None
                data, source = self.sock.recvfrom(65535)
            except (ConnectionResetError, ConnectionRefusedError):
                return []  # an ICMP error for an earlier datagram (some platforms report it on receive)
        if source != self._peer:  # checked before decoding: a flood from elsewhere costs one compare
            self.stats["foreign"] += 1
            return []
        self.stats["datagrams_received"] += 1
        messages, bad = self._decode(data)
        self.stats["bad"] += bad
        accepted = [m for m in messages if (m.get_srcSystem(), m.get_srcComponent()) == self._sender]
        self.stats["ignored"] += len(messages) - len(accepted)
        return accepted

    def _decode(self, data: bytes) -> tuple[list, bool]:
        """MAVLink 2 packets of one datagram, and whether anything else was in it."""
        messages, bad, i = [], False, 0
        while i < len(data):
            if data[i] != _MARKER_V2:
                bad = True
                i = data.find(bytes([_MARKER_V2]), i)
                if i < 0:
                    break
                continue
            if i + 3 > len(data):
                bad = True
                break
            end = i + _HEADER_V2 + data[i + 1] + 2 + (_SIGNATURE if data[i + 2] & _SIGNED else 0)
            if data[i + 2] & ~_SIGNED or end > len(data):
                bad, i = True, i + 1
                continue
            try:
                m = self.mav.decode(bytearray(data[i:end]))
            except dialect.MAVError:
                bad, i = True, i + 1
                continue
            if isinstance(m, dialect.MAVLink_unknown):
                bad = True  # unknown ids are not CRC-checked: treat as garbage
            else:
                messages.append(m)
            i = end
        return messages, bad

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self.sock is not None:
            self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SitlLink(_Endpoint):
    """The SITL end: sends frames, receives actuator commands.

    ``timeout_s`` (s) is the wait for an answer per transmission of a frame; a lockstep
    :meth:`wait_commands` therefore gives up after ``timeout_s * (1 + max_retries)``.

    ``stats``: ``frames`` sent (first transmissions), ``resends`` (retransmissions), ``lost``
    (transmissions unanswered within ``timeout_s``: every resend and every LinkTimeout), ``commands``
    accepted, ``duplicates`` (commands for a frame already answered or older than the one awaited:
    ignored), ``bad`` (malformed datagrams), ``ignored`` (well-formed messages from another sender or of
    another type), ``foreign`` (datagrams from another address), ``forged`` (commands without the link
    token), ``out_of_window`` (commands answering a frame not sent yet), ``datagrams_sent``,
    ``datagrams_received`` (from the peer).
    """

    def __init__(self, bind=(HOST, SITL_PORT), peer=(HOST, AUTOPILOT_PORT), lockstep: bool = True,
                 timeout_s: float = 1.0, max_retries: int = 3, token: int = 0, pipe: MemoryPipe | None = None):
        if timeout_s <= 0 or max_retries < 0:
            raise ValueError("timeout_s must be > 0 and max_retries >= 0")
        super().__init__(bind, peer, SITL_COMPONENT_ID, AUTOPILOT_COMPONENT_ID,
                         {"frames": 0, "resends": 0, "lost": 0, "commands": 0, "duplicates": 0}, token, pipe)
        self.lockstep = lockstep
        self.timeout_s = timeout_s
        self.max_retries = max_retries
        self._frame: tuple[int, int, list] | None = None  # last frame sent: frame_no, t_us, messages
        self._answered = -1  # newest frame_no whose commands were accepted

    def send_frame(self, frame_no: int, t_us: int, messages) -> None:
        """Send ``messages`` (MAVLink message objects) then MBA_FRAME(frame_no, t_us) as one datagram."""
        frame = (frame_no, t_us, list(messages))
        self._transmit(frame, 0)
        self._frame = frame
        self.stats["frames"] += 1

    def resend_frame(self, attempt: int) -> None:
        """Send the last frame again as attempt ``attempt`` (> 0; the autopilot counts it a retry and resends
        its answer, if it has one), e.g. the real-time SITL's first frame until the autopilot answers."""
        if self._frame is None:
            raise ValueError("no frame sent yet")
        self._transmit(self._frame, int(attempt))
        self.stats["resends"] += 1

    def _transmit(self, frame, attempt: int) -> None:
        frame_no, t_us, messages = frame
        self._send([*messages, dialect.MAVLink_mba_frame_message(frame_no, t_us, len(messages), attempt, self.token)])

    def wait_commands(self, frame_no: int):
        """MBA_ACTUATOR_COMMANDS answering ``frame_no`` (the last frame sent); lockstep only.

        Resends the frame after every ``timeout_s`` without an answer, up to ``max_retries`` times, then
        raises :class:`LinkTimeout`.
        """
        if not self.lockstep:
            raise RuntimeError("wait_commands is for lockstep links; use poll_commands in real time")
        if self._frame is None or self._frame[0] != frame_no:
            raise ValueError(f"frame {frame_no} is not the last frame sent")
        start = time.monotonic()
        for attempt in range(self.max_retries + 1):
            if attempt:
                self._transmit(self._frame, attempt)
                self.stats["resends"] += 1
            deadline = time.monotonic() + self.timeout_s
            while (remaining := deadline - time.monotonic()) > 0:
                messages = self._receive(remaining)
                if messages is None:
                    break
                found = self._accept(messages, frame_no, frame_no)
                if found is not None:
                    return found
            self.stats["lost"] += 1
        raise LinkTimeout(f"no actuator commands for frame {frame_no} after {time.monotonic() - start:.2f} s "
                          f"(frame sent {self.max_retries + 1}x to {self._peer[0]}:{self._peer[1]}): "
                          "is the autopilot running?")

    def poll_commands(self):
        """Newest MBA_ACTUATOR_COMMANDS received since the last call, or None; never blocks."""
        newest = None
        sent = -1 if self._frame is None else self._frame[0]
        while (messages := self._receive(0.0)) is not None:
            found = self._accept(messages, 0, sent)
            newest = newest if found is None else found
        return newest

    def _accept(self, messages, oldest: int, newest: int):
        """Newest commands among ``messages`` answering a frame in [oldest, newest] not answered yet
        (None if none); counts the others."""
        found = None
        for m in messages:
            if not isinstance(m, dialect.MAVLink_mba_actuator_commands_message):
                self.stats["ignored"] += 1
            elif m.link_token != self.token:
                self.stats["forged"] += 1
            elif m.frame_no <= self._answered or m.frame_no < oldest:
                self.stats["duplicates"] += 1
            elif m.frame_no > newest:
                self.stats["out_of_window"] += 1
            else:
                self._answered = m.frame_no
                self.stats["commands"] += 1
                found = m
        return found


class AutopilotLink(_Endpoint):
    """The autopilot end: receives frames, sends actuator commands.

    Frames whose frame_no is not newer than the last frame returned are never returned again: a network
    copy counts as a ``duplicate``; a SITL resend of the last frame (higher attempt) counts as a
    ``retry`` and is answered with the commands already sent for it, if any.

    ``stats``: ``frames`` returned, ``lost`` (frames skipped: gaps in frame_no), ``duplicates``,
    ``retries``, ``incomplete`` (frames returned with ``complete`` False), ``commands`` sent, ``bad``,
    ``ignored`` (well-formed messages from another sender or not for the autopilot), ``foreign``
    (datagrams from another address), ``forged`` (datagrams without a closing MBA_FRAME carrying the link
    token), ``out_of_window`` (frames too far ahead in number or time, see the module docstring),
    ``datagrams_sent``, ``datagrams_received`` (from the peer).
    """

    def __init__(self, bind=(HOST, AUTOPILOT_PORT), peer=(HOST, SITL_PORT), token: int = 0,
                 frame_window: int = 1000, max_frame_step_s: float = 1.0, pipe: MemoryPipe | None = None):
        if frame_window < 1 or not max_frame_step_s > 0:
            raise ValueError("frame_window must be >= 1 and max_frame_step_s > 0")
        super().__init__(bind, peer, AUTOPILOT_COMPONENT_ID, SITL_COMPONENT_ID,
                         {"frames": 0, "lost": 0, "duplicates": 0, "retries": 0, "incomplete": 0,
                          "commands": 0}, token, pipe)
        self.frame_window = int(frame_window)
        self.max_frame_step_us = int(round(max_frame_step_s * 1e6))
        self._last: tuple[int, int, int] | None = None  # frame_no, highest attempt and t_us of the last frame returned
        self._answer = None  # last MBA_ACTUATOR_COMMANDS sent

    def receive_frame(self, timeout_s: float) -> Frame | None:
        """The next new frame, or None if none is complete within ``timeout_s`` (s; 0 never blocks)."""
        deadline = time.monotonic() + timeout_s
        while True:
            messages = self._receive(deadline - time.monotonic())
            if messages is None:
                return None
            frame = self._assemble(messages)
            if frame is not None:
                return frame

    def _assemble(self, messages) -> Frame | None:
        """The new frame a datagram's messages make, if they make one (a frame is one datagram)."""
        close = next((i for i in range(len(messages) - 1, -1, -1)
                      if isinstance(messages[i], dialect.MAVLink_mba_frame_message)), None)
        if close is None or messages[close].link_token != self.token:
            self.stats["forged"] += bool(messages)
            return None
        m = messages[close]
        pending = [p for p in messages[:close] if not isinstance(p, (dialect.MAVLink_mba_actuator_commands_message,
                                                                     dialect.MAVLink_mba_frame_message))]
        self.stats["ignored"] += len(messages) - 1 - len(pending)  # commands, extra closes, anything after the close
        if self._last is not None and m.frame_no <= self._last[0]:
            if m.frame_no == self._last[0] and m.attempt > self._last[1] and m.time_usec == self._last[2]:
                self._last = (m.frame_no, m.attempt, m.time_usec)
                self.stats["retries"] += 1
                if self._answer is not None and self._answer.frame_no == m.frame_no:
                    self._send([self._answer])
            else:
                self.stats["duplicates"] += 1
            return None
        if self._last is None:  # the first frame: the SITL's clock starts at 0 with frame 0
            gap, step_us, first = m.frame_no + 1, m.time_usec, True
        else:
            gap, step_us, first = m.frame_no - self._last[0], m.time_usec - self._last[2], False
        if gap > self.frame_window or not (0 if first else 1) <= step_us <= gap * self.max_frame_step_us:
            self.stats["out_of_window"] += 1
            return None
        self.stats["lost"] += gap - 1
        self._last = (m.frame_no, m.attempt, m.time_usec)
        frame = Frame(m.frame_no, m.time_usec, complete=len(pending) == m.msg_count)
        for p in pending:
            frame.messages.setdefault(p.get_type(), []).append(p)
        self.stats["frames"] += 1
        self.stats["incomplete"] += not frame.complete
        return frame

    def send_commands(self, frame_no: int, t_us: int, commands) -> None:
        """Send MBA_ACTUATOR_COMMANDS answering ``frame_no``: ``commands`` (<= 50 values, rad and N, in
        ``autopilot.interface.channels.channel_names`` order) at autopilot time ``t_us`` (us)."""
        values = [float(c) for c in commands]
        if len(values) > MAX_CHANNELS:
            raise ValueError(f"{len(values)} commands: at most {MAX_CHANNELS}")
        self._answer = dialect.MAVLink_mba_actuator_commands_message(
            frame_no, t_us, values + [0.0] * (MAX_CHANNELS - len(values)), len(values), self.token)
        self._send([self._answer])
        self.stats["commands"] += 1
