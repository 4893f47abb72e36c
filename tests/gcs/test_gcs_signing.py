"""Tests of MAVLink 2 signing on the ground-station links (autopilot/gcs/signing.py), pymavlink as the GCS.

Sockets on 127.0.0.1 ephemeral ports, waits bounded by deadlines, key and state files in tmp_path.
"""

from __future__ import annotations

import hashlib
import json
import os
import time

import pytest

from autopilot.gcs import signing as signing_mod
from autopilot.gcs.endpoints import GcsLinks
from autopilot.gcs.signing import (EPOCH_UNIX_S, TICKS_PER_S, Signing, SigningError, load_key, passphrase_key,
                                   unix_to_ticks, write_key_file)
from autopilot.interface.mavlink import dialect

from gcs_fuzz import GroundStation, poll_stat, poll_until

KEY = bytes(range(32))  # has non-printable bytes: a raw key
OTHER_KEY = hashlib.sha256(b"not the key").digest()


def _key_file(tmp_path, content: bytes, mode: int = 0o600, name: str = "gcs.key"):
    path = tmp_path / name
    path.write_bytes(content)
    os.chmod(path, mode)
    return path


def _signature_timestamp(packet: bytes) -> int:
    return int.from_bytes(packet[-12:-6], "little")


# --- key files ----------------------------------------------------------------------------------------

def test_key_file_raw_and_passphrase(tmp_path):
    assert load_key(_key_file(tmp_path, KEY)) == KEY
    # MAVProxy's `signing setup PASSPHRASE`: the key is SHA-256 of the passphrase
    expected = hashlib.sha256(b"correct horse battery staple").digest()
    assert passphrase_key("correct horse battery staple") == expected
    assert load_key(_key_file(tmp_path, b"correct horse battery staple\n", name="a")) == expected
    assert load_key(_key_file(tmp_path, b"correct horse battery staple", name="b")) == expected
    assert load_key(_key_file(tmp_path, b"correct horse battery staple\r\n", name="c")) == expected
    printable32 = b"0123456789abcdef0123456789abcdef"  # 32 printable bytes: a passphrase, not a raw key
    assert load_key(_key_file(tmp_path, printable32, name="d")) == hashlib.sha256(printable32).digest()
    write_key_file(tmp_path / "e", OTHER_KEY if not set(OTHER_KEY) <= set(range(32, 127)) else KEY)
    assert os.stat(tmp_path / "e").st_mode & 0o777 == 0o600
    assert len(load_key(tmp_path / "e")) == 32
    with pytest.raises(ValueError):
        write_key_file(tmp_path / "f", b"*" * 32)  # would read back as a passphrase


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o620, 0o602, 0o644, 0o666])
def test_key_file_open_to_others_is_refused(tmp_path, mode):
    path = _key_file(tmp_path, KEY, mode)
    with pytest.raises(SigningError, match=rf"{path}.*mode {mode:04o}.*chmod 600"):
        load_key(path)


def test_key_file_refusals(tmp_path):
    with pytest.raises(SigningError, match="empty"):
        load_key(_key_file(tmp_path, b"", name="empty"))
    with pytest.raises(SigningError, match="empty passphrase"):
        load_key(_key_file(tmp_path, b"\n", name="newline"))
    with pytest.raises(SigningError, match="cannot open"):
        load_key(tmp_path / "missing")
    os.mkfifo(tmp_path / "fifo", 0o600)
    with pytest.raises(SigningError, match="regular file"):  # and does not block waiting for a writer
        load_key(tmp_path / "fifo")
    (tmp_path / "dir").mkdir(mode=0o700)
    with pytest.raises(SigningError, match="regular file|cannot open"):
        load_key(tmp_path / "dir")
    with pytest.raises(SigningError, match="UTF-8"):
        load_key(_key_file(tmp_path, b"\xff\xfe\x00" * 20, name="binary"))
    os.symlink(_key_file(tmp_path, KEY, name="real"), tmp_path / "link")
    with pytest.raises(SigningError, match="cannot open"):  # symlinks are not followed
        load_key(tmp_path / "link")


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to give a file to another user")
def test_key_file_of_another_user_is_refused(tmp_path):
    path = _key_file(tmp_path, KEY)
    os.chown(path, 65534, -1)
    with pytest.raises(SigningError, match=rf"{path}.*owned by uid 65534"):
        load_key(path)


# --- links ------------------------------------------------------------------------------------------

@pytest.fixture
def signed_links(tmp_path):
    signing = Signing(KEY, tmp_path / "signing.json")
    with GcsLinks(["udpin:127.0.0.1:0"], src_system=1, src_component=1, signing=signing) as links:
        yield links


def test_right_key_accepted_and_replies_signed(signed_links):
    links = signed_links
    with GroundStation(sysid=200, key=KEY) as gcs:
        gcs.send(gcs.heartbeat(), links.address(0))
        r, = poll_until(links, 1)
        assert r.msg.get_type() == "HEARTBEAT" and r.msg.get_signed() and r.msg.get_link_id() == 0
        assert links.peers(0) == [gcs.address] and 200 in links.last_gcs_heartbeat_s
        links.send(dialect.MAVLink_system_time_message(1, 2))
        (m, _), = gcs.receive(1)  # the GCS has the key and no unsigned callback: pymavlink verifies
        assert m.get_type() == "SYSTEM_TIME" and m.get_signed() and m.get_link_id() == 0
        assert gcs.rejected == 0
        s = links.stats[0]
        assert (s["packets_in"], s["unsigned_dropped"], s["bad_signature_dropped"], s["replay_dropped"]) == (1, 0, 0, 0)


def test_unsigned_wrong_key_and_replays_dropped(signed_links):
    links = signed_links
    dest = links.address(0)
    with GroundStation(sysid=201) as unsigned, GroundStation(sysid=202, key=OTHER_KEY) as wrong, \
            GroundStation(sysid=203, key=KEY, link_id=5) as good, \
            GroundStation(sysid=204, key=KEY, timestamp=unix_to_ticks(time.time() - 120.0)) as stale:
        unsigned.send(unsigned.heartbeat(), dest)
        unsigned.send(dialect.MAVLink_radio_status_message(1, 2, 3, 4, 5, 6, 7), dest)  # no exception
        unsigned.send(dialect.MAVLink_setup_signing_message(1, 1, [0] * 32, 0), dest)  # no exception
        wrong.send(wrong.heartbeat(), dest)
        packet = good.send(good.heartbeat(), dest)
        assert len(poll_until(links, 1)) == 1
        good.send_raw(packet, dest)  # the same packet again: its timestamp is not newer
        stale.send(stale.heartbeat(), dest)  # a new stream 120 s behind us
        poll_stat(links, 0, "datagrams_in", 7)
        s = links.stats[0]
        assert (s["datagrams_in"], s["packets_in"], s["unsigned_dropped"], s["bad_signature_dropped"],
                s["replay_dropped"], s["bad"]) == (7, 1, 3, 1, 2, 0)
        assert links.peers(0) == [good.address] and set(links.last_gcs_heartbeat_s) == {203}


def test_forged_future_timestamp_does_not_lock_out(signed_links):
    """A wrongly signed packet claiming a far-future timestamp must not advance the stream (pymavlink's
    own check would, locking the real ground station out)."""
    links = signed_links
    now = unix_to_ticks(time.time())
    with GroundStation(sysid=205, key=OTHER_KEY, timestamp=now + 10**9) as forger, \
            GroundStation(sysid=205, key=KEY) as real:
        forger.send(forger.heartbeat(), links.address(0))
        poll_stat(links, 0, "datagrams_in", 1)
        assert links.stats[0]["bad_signature_dropped"] == 1
        real.send(real.heartbeat(), links.address(0))
        assert len(poll_until(links, 1)) == 1


def test_correctly_signed_future_timestamp_is_refused_and_never_saved(tmp_path):
    """A packet signed with the right key but stamped 10 years ahead is dropped (future_dropped), the
    vehicle's timestamp and signing.json do not move, and a ground station on the true time still gets in,
    also after a restart. One 59 s ahead (within the minute) is accepted."""
    state = tmp_path / "signing.json"
    signing = Signing(KEY, state)
    now = unix_to_ticks(time.time())
    ten_years = 10 * 365 * 86400 * TICKS_PER_S
    with GcsLinks(["udpin:127.0.0.1:0"], src_system=1, src_component=1, signing=signing) as links, \
            GroundStation(sysid=206, key=KEY, timestamp=now + ten_years) as future, \
            GroundStation(sysid=207, key=KEY) as real:
        future.send(future.heartbeat(), links.address(0))
        poll_stat(links, 0, "datagrams_in", 1)
        assert (links.stats[0]["future_dropped"], links.stats[0]["packets_in"]) == (1, 0)
        assert signing.timestamp < now + 120 * TICKS_PER_S
        signing.save()
        assert json.loads(state.read_text())["timestamp_10us"] < now + ten_years // 2
        real.send(real.heartbeat(), links.address(0))
        assert len(poll_until(links, 1)) == 1
    signing.set_key(KEY, initial_timestamp=now + ten_years)  # SETUP_SIGNING's start: not adopted either
    assert signing.timestamp < now + 120 * TICKS_PER_S
    signing.close()
    restarted = Signing(KEY, state)
    assert restarted.timestamp < now + 120 * TICKS_PER_S
    with GcsLinks(["udpin:127.0.0.1:0"], signing=restarted) as links, \
            GroundStation(sysid=208, key=KEY) as after, \
            GroundStation(sysid=209, key=KEY, timestamp=unix_to_ticks(time.time() + 59.0)) as near:
        after.send(after.heartbeat(), links.address(0))
        near.send(near.heartbeat(), links.address(0))
        assert len(poll_until(links, 2)) == 2 and links.stats[0]["future_dropped"] == 0


def test_no_key_accepts_everything(tmp_path):
    with GcsLinks(["udpin:127.0.0.1:0"], signing=Signing(None, tmp_path / "s.json")) as links, \
            GroundStation(sysid=1) as plain, GroundStation(sysid=2, key=KEY) as signed:
        plain.send(plain.heartbeat(), links.address(0))
        signed.send(signed.heartbeat(), links.address(0))
        assert len(poll_until(links, 2)) == 2
        links.send(dialect.MAVLink_system_time_message(1, 2))
        (m, _), = plain.receive(1)
        assert not m.get_signed() and m.get_header().incompat_flags == 0


# --- timestamp ----------------------------------------------------------------------------------------

class Clock:
    def __init__(self, t: float):
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_timestamp_is_wall_clock_and_restored_across_restart(tmp_path):
    state = tmp_path / "signing.json"
    clock = Clock(time.time())  # the GCS (pymavlink) refuses a new stream > 60 s behind its own clock
    with GroundStation(key=KEY) as gcs:
        s1 = Signing(KEY, state, clock=clock)
        assert s1.timestamp == unix_to_ticks(clock.t)
        with GcsLinks([f"udpout:127.0.0.1:{gcs.address[1]}"], signing=s1) as links:
            for _ in range(5):
                links.send(dialect.MAVLink_system_time_message(1, 2))
            got = gcs.receive(5)
        assert [m.get_signed() for m, _ in got] == [True] * 5 and gcs.rejected == 0
        last = _signature_timestamp(got[-1][0].get_msgbuf())
        assert last == unix_to_ticks(clock.t) + 4  # +1 per packet while the clock stands still
        saved = json.loads(state.read_text())["timestamp_10us"]
        assert saved > last
        clock.t -= 86400.0  # the wall clock went back a day between the runs
        s2 = Signing.from_files(_key_file(tmp_path, KEY), state, clock=clock)
        assert s2.timestamp >= saved > last
        with GcsLinks([f"udpout:127.0.0.1:{gcs.address[1]}"], signing=s2) as links:
            links.send(dialect.MAVLink_system_time_message(1, 2))
            (m, _), = gcs.receive(1)  # the same GCS stream table: a timestamp going back would be refused
        assert m.get_signed() and gcs.rejected == 0 and _signature_timestamp(m.get_msgbuf()) > last
        clock.t += 10 * 86400.0  # now the wall clock is far ahead of the state file: it wins
        assert Signing(KEY, state, clock=clock).timestamp == unix_to_ticks(clock.t)


def test_lease_always_covers_the_timestamps_used(tmp_path, monkeypatch):
    monkeypatch.setattr(signing_mod, "LEASE_S", 0.002)  # 200 ticks: a save every ~200 packets
    state = tmp_path / "signing.json"
    clock = Clock(EPOCH_UNIX_S + 1.0e8)
    s = Signing(KEY, state, save_interval_s=0.001, clock=clock)
    mav = dialect.MAVLink(None, 1, 1)
    saves0 = s.saves
    for _ in range(1000):
        s.prepare(mav, 0)
        packet = dialect.MAVLink_system_time_message(1, 2).pack(mav)
        s.commit(mav)
        assert json.loads(state.read_text())["timestamp_10us"] > _signature_timestamp(packet)
    assert 4 <= s.saves - saves0 <= 6
    clock.t += 0.0011
    s.maybe_save()
    assert s.saves - saves0 >= 5


def test_bad_state_file_is_refused(tmp_path):
    state = tmp_path / "signing.json"
    state.write_text("{not json")
    with pytest.raises(SigningError, match=rf"{state}.*unreadable"):
        Signing(KEY, state)
    state.write_text(json.dumps({"timestamp_10us": -5}))
    with pytest.raises(SigningError, match="out of range"):
        Signing(KEY, state)


def test_units():
    assert unix_to_ticks(EPOCH_UNIX_S + 1.5) == int(1.5 * TICKS_PER_S)
    assert unix_to_ticks(0.0) == 0


def test_key_change_at_run_time(tmp_path):
    signing = Signing(None)
    with GcsLinks(["udpin:127.0.0.1:0"], signing=signing) as links, \
            GroundStation(sysid=9) as plain, GroundStation(sysid=10, key=KEY) as signed:
        plain.send(plain.heartbeat(), links.address(0))
        assert len(poll_until(links, 1)) == 1
        ahead = unix_to_ticks(time.time()) + 30 * TICKS_PER_S  # within the 60 s a new stream may lag
        signing.set_key(KEY, initial_timestamp=ahead)  # e.g. from an accepted SETUP_SIGNING
        assert signing.enabled and signing.timestamp >= ahead
        plain.send(plain.heartbeat(), links.address(0))
        signed.send(signed.heartbeat(), links.address(0))
        got = poll_until(links, 1)
        poll_stat(links, 0, "datagrams_in", 3)
        assert [r.msg.get_srcSystem() for r in got] == [10] and links.stats[0]["unsigned_dropped"] == 1
        signing.set_key(bytes(32))  # all zeros: off
        assert not signing.enabled
        plain.send(plain.heartbeat(), links.address(0))
        assert len(poll_until(links, 1)) == 1
        with pytest.raises(SigningError):
            signing.set_key(b"short")
