"""Tests of the SITL <-> autopilot MAVLink link (autopilot/interface/link.py) over UDP on 127.0.0.1.

Every blocking call has a timeout, synchronisation is by the request-response protocol itself (or by
joining threads), every socket is bound to 127.0.0.1 port 0 and closed, every thread is joined.
"""

from __future__ import annotations

import re
import select
import socket
import threading
import time

import numpy as np
import pytest

from autopilot.interface.link import HOST, AutopilotLink, LinkTimeout, SitlLink
from autopilot.interface.mavlink import AUTOPILOT_COMPONENT_ID, SITL_COMPONENT_ID, SYSTEM_ID, dialect

N = 10
TOKEN = 0x5EC2E7_0F_7E57_0001
"""The link token of the ``pair`` fixture."""
NEW_COUNTS = {"foreign": 0, "forged": 0, "out_of_window": 0}
FRAME_TYPES = {"HIL_SENSOR": N, "HIL_GPS": N, "MBA_JOINT_ENCODERS": 1, "MBA_TRUTH": N, "HIL_STATE_QUATERNION": 1}


def _t_us(k: int) -> int:
    return 1_000_000 + 10_000 * k


def _commands(k: int) -> list[float]:
    """Commands identifying frame k (float32-exact)."""
    return [k + i / 4 for i in range(5 * N)]


def _frame_messages(mav, k: int) -> list:
    """A full N = 10 frame: what the SITL sends every step (values identify frame k)."""
    t = _t_us(k)
    msgs = [mav.hil_sensor_encode(t, 0.0, 0.0, -9.80665, 0.01 * i, 0.0, k * 1e-3, 0.25, 0.0, 0.43, 55.3, 0.2,
                                  20000.0 + i, -56.5, 0x1FFF, id=i) for i in range(N)]
    msgs += [mav.hil_gps_encode(t, 3, 400000000 + k, 100000000 + i, 20000000, 100, 150, 2500, 2500, 0, 0, 0,
                                12, id=i) for i in range(N)]
    msgs.append(mav.mba_joint_encoders_encode(t, [k * 1e-3 + j for j in range(2 * (N - 1))], 2 * (N - 1)))
    msgs += [mav.mba_truth_encode(t, i, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 25.0 * k, 21.5 * (i - 4), -20000.0,
                                  25.0, 0.0, 0.0, 25.0, 0.05, 0.0) for i in range(N)]
    msgs.append(mav.hil_state_quaternion_encode(t, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 400000000, 100000000,
                                                20000000, 2500, 0, 0, 2500, 2500, 0, 0, -1000))
    return msgs


@pytest.fixture
def pair():
    """A lockstep SitlLink and an AutopilotLink on ephemeral ports, pointing at each other."""
    with SitlLink((HOST, 0), None, timeout_s=1.0, max_retries=0, token=TOKEN) as sitl, \
            AutopilotLink((HOST, 0), sitl.address, token=TOKEN) as ap:
        sitl.peer = ap.address
        yield sitl, ap


def test_lockstep_200_frames(pair):
    sitl, ap = pair
    start = time.perf_counter()
    for k in range(200):
        sitl.send_frame(k, _t_us(k), _frame_messages(sitl.mav, k))
        frame = ap.receive_frame(1.0)
        assert (frame.frame_no, frame.t_us, frame.complete) == (k, _t_us(k), True)
        assert {t: len(m) for t, m in frame.messages.items()} == FRAME_TYPES
        assert [m.id for m in frame.messages["HIL_SENSOR"]] == list(range(N))
        assert frame.messages["MBA_JOINT_ENCODERS"][0].angles[0] == pytest.approx(k * 1e-3)
        ap.send_commands(frame.frame_no, frame.t_us, np.array(_commands(k)))
        cmd = sitl.wait_commands(k)
        assert (cmd.frame_no, cmd.time_usec, cmd.count, cmd.commands) == (k, _t_us(k), 5 * N, _commands(k))
        assert (cmd.get_srcSystem(), cmd.get_srcComponent()) == (SYSTEM_ID, AUTOPILOT_COMPONENT_ID)
    elapsed = time.perf_counter() - start
    assert elapsed < 10.0  # ~0.2 s on a laptop: 1 ms per frame of 32 messages, both ends in Python
    assert sitl.stats == {"frames": 200, "resends": 0, "lost": 0, "commands": 200, "duplicates": 0,
                          "datagrams_sent": 200, "datagrams_received": 200, "bad": 0, "ignored": 0, **NEW_COUNTS}
    assert ap.stats == {"frames": 200, "lost": 0, "duplicates": 0, "retries": 0, "incomplete": 0, "commands": 200,
                        "datagrams_sent": 200, "datagrams_received": 200, "bad": 0, "ignored": 0, **NEW_COUNTS}
    assert ap.receive_frame(0.0) is None and sitl.poll_commands() is None


class LossyRelay:
    """UDP relay between the SITL and the autopilot on 127.0.0.1.

    Per direction ("down" SITL -> autopilot, "up" autopilot -> SITL) it numbers the datagrams 1, 2, ...
    and drops every 7th, sends every 5th twice (back to back), forwards the others once; the 35th is
    dropped. ``sitl_side`` is the SITL's peer, ``autopilot_side`` the autopilot's.
    """

    def __init__(self, sitl_addr, autopilot_addr):
        self.sitl_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.autopilot_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sitl_side.bind((HOST, 0))
        self.autopilot_side.bind((HOST, 0))
        self.route = {self.sitl_side: ("down", self.autopilot_side, autopilot_addr),
                      self.autopilot_side: ("up", self.sitl_side, sitl_addr)}
        self.count = {"down": 0, "up": 0}
        self.dropped = {"down": 0, "up": 0}
        self.duplicated = {"down": 0, "up": 0}
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            ready, _, _ = select.select(list(self.route), [], [], 0.01)
            for sock in ready:
                data = sock.recv(65535)
                direction, out, dest = self.route[sock]
                self.count[direction] += 1
                n = self.count[direction]
                if n % 7 == 0:
                    self.dropped[direction] += 1
                    continue
                copies = 2 if n % 5 == 0 else 1
                self.duplicated[direction] += copies - 1
                for _ in range(copies):
                    out.sendto(data, dest)

    def close(self) -> None:
        self.sitl_side.close()
        self.autopilot_side.close()


def _autopilot_loop(ap: AutopilotLink, stop: threading.Event, errors: list) -> None:
    """Answer every new frame at once until stopped."""
    try:
        while not stop.is_set():
            frame = ap.receive_frame(0.01)
            if frame is not None:
                ap.send_commands(frame.frame_no, frame.t_us, _commands(frame.frame_no))
    except BaseException as e:  # reported by the main thread
        errors.append(e)


@pytest.mark.slow
def test_lockstep_through_lossy_duplicating_relay():
    """Exact accounting: a lost datagram (either way) costs the SITL one timeout and one resend; a resend
    whose frame the autopilot already has (its answer was lost) is a retry it answers from its cache;
    every duplicated datagram is one duplicate at the receiving end. This holds as long as no answer
    takes longer than timeout_s = 0.1 s on loopback (typical round trip: 0.1 ms)."""
    frames = 200
    with SitlLink((HOST, 0), None, timeout_s=0.1, max_retries=10) as sitl, \
            AutopilotLink((HOST, 0), None) as ap:
        relay = LossyRelay(sitl.address, ap.address)
        sitl.peer, ap.peer = relay.sitl_side.getsockname(), relay.autopilot_side.getsockname()
        stop, errors = threading.Event(), []
        threads = [threading.Thread(target=relay.run),
                   threading.Thread(target=_autopilot_loop, args=(ap, stop, errors))]
        try:
            for t in threads:
                t.start()
            for k in range(frames):
                sitl.send_frame(k, _t_us(k), _frame_messages(sitl.mav, k))
                cmd = sitl.wait_commands(k)
                assert (cmd.frame_no, cmd.commands[:5 * N]) == (k, _commands(k))
        finally:
            stop.set()
            relay.stop.set()
            for t in threads:
                t.join(5.0)
            relay.close()
        assert not any(t.is_alive() for t in threads) and not errors
        # the relay has sent everything: collect the last duplicates
        assert sitl.poll_commands() is None and ap.receive_frame(0.0) is None

    drops = relay.dropped["down"] + relay.dropped["up"]
    assert min(relay.dropped.values()) > 0 and min(relay.duplicated.values()) > 0
    assert relay.count["down"] == frames + sitl.stats["resends"] == sitl.stats["datagrams_sent"]
    assert relay.count["up"] == ap.stats["datagrams_sent"] == frames + ap.stats["retries"]
    # a late answer (slower than timeout_s on a loaded machine) costs one extra resend, which the
    # autopilot answers again as a retry, and the SITL then sees one extra (old) answer: the relations
    # below hold exactly either way, and with no late answer late == 0
    late = sitl.stats["resends"] - drops
    assert sitl.stats["lost"] == sitl.stats["resends"] and 0 <= late <= 10
    assert sitl.stats["duplicates"] == relay.duplicated["up"] + late
    assert sitl.stats["commands"] == frames and sitl.stats["bad"] == sitl.stats["ignored"] == 0
    assert ap.stats["duplicates"] == relay.duplicated["down"]
    assert ap.stats["retries"] == relay.dropped["up"] + late
    assert ap.stats["frames"] == ap.stats["commands"] == frames
    assert ap.stats["lost"] == ap.stats["incomplete"] == ap.stats["bad"] == 0


def test_timeout_without_autopilot():
    """Nobody answers: 1 + max_retries transmissions, each waited for timeout_s, then LinkTimeout."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind((HOST, 0))
        with SitlLink((HOST, 0), silent.getsockname(), timeout_s=0.1, max_retries=2) as sitl:
            sitl.send_frame(0, 0, [])
            start = time.monotonic()
            with pytest.raises(LinkTimeout, match=r"^no actuator commands for frame 0 after 0\.[0-9]+ s .*"
                                                  r"is the autopilot running\?$"):
                sitl.wait_commands(0)
            elapsed = time.monotonic() - start
            assert 0.3 <= elapsed < 3.0  # 0.3 s nominal; loose above for a loaded machine
            assert sitl.stats["lost"] == 3 and sitl.stats["resends"] == 2
        silent.setblocking(False)
        rx = dialect.MAVLink(None)
        attempts = [rx.decode(bytearray(silent.recv(65535))).attempt for _ in range(3)]
        assert attempts == [0, 1, 2]
        with pytest.raises(BlockingIOError):
            silent.recv(65535)


def _packet(component: int, msg) -> bytes:
    return msg.pack(dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=component))


def test_garbage_is_counted_and_ignored(pair):
    """Garbage from the peer's own address is counted bad (the valid packets of a datagram still used);
    messages of other senders or types are counted ignored; nothing raises."""
    sitl, ap = pair
    good_cmd = _packet(AUTOPILOT_COMPONENT_ID,
                       dialect.MAVLink_mba_actuator_commands_message(0, 0, [1.0] * 50, 50, TOKEN))
    good_frame = _packet(SITL_COMPONENT_ID, dialect.MAVLink_mba_frame_message(0, 0, 0, 0, TOKEN))
    rng = np.random.default_rng(7)

    def corrupt(packet: bytes, at: int) -> bytes:
        b = bytearray(packet)
        b[at] ^= 0x5A
        return bytes(b)

    unknown = bytearray(good_frame)
    unknown[7:10] = (999_999).to_bytes(3, "little")  # message id not in the dialect
    garbage = [b"", b"\x00", bytes(rng.integers(0, 256, 300, dtype=np.uint8)), b"\xfd", b"\xfd\x05\x00",
               good_cmd[:-1], good_frame[:-3], corrupt(good_cmd, 20), corrupt(good_frame, 12), bytes(unknown),
               b"\xfe\x09\x00\x01\x01\x00" + bytes(11),  # a MAVLink 1 heartbeat
               corrupt(good_frame, 2)]  # incompatibility flags we do not know
    others = [_packet(SITL_COMPONENT_ID, dialect.MAVLink_mba_actuator_commands_message(0, 0, [0.0] * 50, 0, TOKEN)),
              _packet(AUTOPILOT_COMPONENT_ID, dialect.MAVLink_mba_frame_message(0, 0, 0, 0, TOKEN))]
    sitl.send_frame(0, 5, [])
    for data in garbage + others:  # from each end's own socket: the peer's address
        sitl.sock.sendto(data, ap.address)
        ap.sock.sendto(data, sitl.address)
    frame = ap.receive_frame(1.0)
    assert (frame.frame_no, frame.t_us, frame.messages, frame.complete) == (0, 5, {}, True)
    ap.send_commands(0, 5, [1.0])
    assert sitl.wait_commands(0).commands[:1] == [1.0]
    # a datagram mixing garbage and a valid frame: counted bad, the frame still used
    sitl.sock.sendto(b"junk" + _packet(SITL_COMPONENT_ID, dialect.MAVLink_mba_frame_message(1, 6, 0, 0, TOKEN)),
                     ap.address)
    sitl.send_frame(1, 6, [])
    frame = ap.receive_frame(1.0)
    assert (frame.frame_no, frame.t_us) == (1, 6)
    assert ap.receive_frame(0.0) is None  # the real frame 1 is a duplicate now
    ap.send_commands(1, 6, [2.0])
    assert sitl.wait_commands(1).commands[:1] == [2.0]
    n_bad = len(garbage) - 1  # the empty datagram holds nothing wrong
    assert sitl.stats["bad"] == n_bad and ap.stats["bad"] == n_bad + 1
    assert sitl.stats["ignored"] == len(others)
    # for the autopilot the frame of the wrong sender is ignored; the commands, a datagram without a
    # closing MBA_FRAME, are forged
    assert ap.stats["ignored"] == ap.stats["forged"] == 1
    assert ap.stats["duplicates"] == 1 and ap.stats["frames"] == 2
    assert sitl.stats["foreign"] == ap.stats["foreign"] == sitl.stats["forged"] == 0


def test_forged_frames_and_commands_move_nothing(pair):
    """The attacks of issue 16: a frame far ahead (frame_no 0xFFFFFFF0, time_usec 1e12) and commands over
    a window of frame numbers, sent from another address, from the peer's address without the token, and
    (a compromised token) with a jump in frame number or time: every one counted and dropped, and the
    real frames and commands go on as if nothing had been sent."""
    sitl, ap = pair
    tx = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=SITL_COMPONENT_ID)
    tx_ap = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=AUTOPILOT_COMPONENT_ID)
    far = [dialect.MAVLink_mba_frame_message(0xFFFFFFF0, 10**12, 0, 0, t).pack(tx) for t in (0, TOKEN + 1, TOKEN)]
    for k in range(3):
        sitl.send_frame(k, _t_us(k), _frame_messages(sitl.mav, k))
        frame = ap.receive_frame(1.0)
        assert (frame.frame_no, frame.t_us) == (k, _t_us(k))
        ap.send_commands(k, frame.t_us, _commands(k))
        assert sitl.wait_commands(k).commands[:5 * N] == _commands(k)
    counts = {name: dict(link.stats) for name, link in (("sitl", sitl), ("ap", ap))}
    forged_cmds = [dialect.MAVLink_mba_actuator_commands_message(f, 0, [1.0] * 50, 50, t).pack(tx_ap)
                   for f in range(3, 40) for t in (0, TOKEN + 1)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
        intruder.bind((HOST, 0))
        for data in far:
            intruder.sendto(data, ap.address)            # foreign: dropped before decoding
            sitl.sock.sendto(data, ap.address)           # the peer's address: wrong token, then out of window
        for data in forged_cmds:
            intruder.sendto(data, sitl.address)
            ap.sock.sendto(data, sitl.address)
        ahead = _packet(SITL_COMPONENT_ID, dialect.MAVLink_mba_frame_message(3, 10**12, 0, 0, TOKEN))
        sitl.sock.sendto(ahead, ap.address)              # the next number with a time jump: out of window
        for k in range(3, 6):
            sitl.send_frame(k, _t_us(k), _frame_messages(sitl.mav, k))
            frame = ap.receive_frame(1.0)
            assert (frame.frame_no, frame.t_us, frame.complete) == (k, _t_us(k), True)
            ap.send_commands(k, frame.t_us, _commands(k))
            assert sitl.wait_commands(k).commands[:5 * N] == _commands(k)
    # the forged commands for frames 3..5 came before the real ones: had one been taken, a real one
    # would have been a duplicate
    assert sitl.stats["foreign"] - counts["sitl"]["foreign"] == len(forged_cmds)
    assert sitl.stats["forged"] - counts["sitl"]["forged"] == len(forged_cmds)
    assert ap.stats["foreign"] - counts["ap"]["foreign"] == len(far)
    assert ap.stats["forged"] - counts["ap"]["forged"] == 2
    assert ap.stats["out_of_window"] - counts["ap"]["out_of_window"] == 2
    for key in ("lost", "duplicates", "retries", "incomplete"):
        assert ap.stats[key] == counts["ap"][key] == 0, key
    for key in ("lost", "duplicates", "resends", "out_of_window"):
        assert sitl.stats[key] == counts["sitl"][key] == 0, key
    assert ap.stats["frames"] == sitl.stats["commands"] == 6


def test_fuzzed_frames_never_crash(pair):
    """Every single-byte corruption of a frame datagram is detected (CRC, framing or flags)."""
    sitl, ap = pair
    rng = np.random.default_rng(1)
    tx = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=SITL_COMPONENT_ID)
    n = 200
    for k in range(n):
        msgs = _frame_messages(tx, k)[:3] + [dialect.MAVLink_mba_frame_message(k, _t_us(k), 3, 0, TOKEN)]
        data = bytearray(b"".join(m.pack(tx) for m in msgs))
        data[rng.integers(len(data))] ^= int(rng.integers(1, 256))
        sitl.sock.sendto(bytes(data), ap.address)
        frame = ap.receive_frame(0.0)
        assert frame is None or not frame.complete
    for k in (n, n + 1):  # the second clean frame is clean of any leftover
        sitl.sock.sendto(dialect.MAVLink_mba_frame_message(k, _t_us(k), 0, 0, TOKEN).pack(tx), ap.address)
        last = ap.receive_frame(1.0)
    assert last.frame_no == n + 1 and last.complete
    assert ap.stats["bad"] == n


def test_real_time_mode_and_frame_gaps():
    with SitlLink((HOST, 0), None, lockstep=False) as sitl, AutopilotLink((HOST, 0), sitl.address) as ap:
        sitl.peer = ap.address
        with pytest.raises(RuntimeError, match="lockstep"):
            sitl.wait_commands(0)
        assert sitl.poll_commands() is None
        for k in (0, 1, 2, 5):  # frames 3 and 4 never sent: lost for the autopilot
            sitl.send_frame(k, _t_us(k), [])
        frames = [ap.receive_frame(1.0).frame_no for _ in range(4)]
        assert frames == [0, 1, 2, 5] and ap.stats["lost"] == 2
        ap.send_commands(2, 0, [2.0])
        ap.send_commands(5, 0, [5.0])
        ap.send_commands(0, 0, [0.0])  # late answer to an older frame
        ap.send_commands(6, 0, [6.0])  # answers a frame not sent yet
        got, deadline = [], time.monotonic() + 1.0
        while (sitl.stats["datagrams_received"] < 4) and time.monotonic() < deadline:
            cmd = sitl.poll_commands()
            if cmd is not None:
                got.append(cmd.frame_no)
        assert got[-1] == 5 and set(got) <= {2, 5}
        assert sitl.stats["duplicates"] == 1 and sitl.stats["out_of_window"] == 1
        assert sitl.poll_commands() is None


def test_addresses_other_than_loopback_are_refused():
    for bad in (("0.0.0.0", 0), ("192.168.1.10", 9002), ("localhost", 9002), "::1:9002", "10.0.0.1:9003"):
        with pytest.raises(ValueError, match=re.escape("only uses 127.0.0.1")):
            SitlLink(bind=bad)
        with pytest.raises(ValueError, match=re.escape("only uses 127.0.0.1")):
            AutopilotLink((HOST, 0), peer=bad)
    with pytest.raises(ValueError, match="port"):
        SitlLink((HOST, 0), (HOST, 0))
    with SitlLink("127.0.0.1:0", None) as sitl:
        assert sitl.address[0] == HOST
        with pytest.raises(ValueError, match="127.0.0.1"):
            sitl.peer = ("8.8.8.8", 53)
        with pytest.raises(RuntimeError, match="peer"):
            sitl.send_frame(0, 0, [])
    assert sitl.sock.fileno() == -1  # closed by the context manager


def test_oversized_inputs_are_refused(pair):
    sitl, ap = pair
    with pytest.raises(ValueError, match="datagram"):
        sitl.send_frame(0, 0, _frame_messages(sitl.mav, 0) * 30)
    with pytest.raises(ValueError, match="at most 50"):
        ap.send_commands(0, 0, [0.0] * 51)
    assert sitl.stats["datagrams_sent"] == ap.stats["datagrams_sent"] == 0
