"""Tests of the ground-station UDP endpoints (autopilot/gcs/endpoints.py), pymavlink as the ground station.

Every socket is bound to 127.0.0.1 (ephemeral ports), every wait is a select() with a deadline (no sleeps
as synchronisation), every socket is closed.
"""

from __future__ import annotations

import socket
import sys

import pytest

from autopilot.gcs.endpoints import DEFAULT_ENDPOINTS, MAX_PACKETS_PER_DATAGRAM, EndpointSpec, GcsLinks
from autopilot.interface.mavlink import dialect

from gcs_fuzz import GroundStation, poll_stat, poll_until

TIMEOUT_S = 5.0


def test_endpoint_specs():
    assert DEFAULT_ENDPOINTS == ("udpout:127.0.0.1:14550", "udpin:127.0.0.1:14540")
    assert EndpointSpec.parse("udpout:127.0.0.1:14550") == EndpointSpec("udpout", 14550)
    assert EndpointSpec.parse("udpin:127.0.0.1:0") == EndpointSpec("udpin", 0)
    assert EndpointSpec.parse("udp:127.0.0.1:14540") == EndpointSpec("udpin", 14540)
    assert str(EndpointSpec("udpin", 5)) == "udpin:127.0.0.1:5"
    for bad in ("udpin:0.0.0.0:14550", "udpout:localhost:14550", "udpout:192.168.1.2:14550", "tcp:127.0.0.1:5760",
                "udpout:127.0.0.1:0", "udpin:127.0.0.1:70000", "udpin:127.0.0.1", "udpin:127.0.0.1:x", ""):
        with pytest.raises(ValueError):
            EndpointSpec.parse(bad)
    with pytest.raises(ValueError, match="127.0.0.1"):
        GcsLinks(["udpin:0.0.0.0:0"])
    with pytest.raises(ValueError, match="out of range"):
        GcsLinks(["udpin:127.0.0.1:0"], src_system=0)
    with pytest.raises(ValueError):
        GcsLinks([])


def test_bind_conflict_names_the_endpoint():
    with GcsLinks(["udpin:127.0.0.1:0"]) as a:
        port = a.address(0)[1]
        with pytest.raises(OSError, match=f"udpin:127.0.0.1:{port}"):
            GcsLinks(["udpout:127.0.0.1:9", f"udpin:127.0.0.1:{port}"])


def test_udpout_like_ardupilot_sitl():
    """MAVProxy --master udp:127.0.0.1:PORT listens; the vehicle sends to it first; it answers."""
    with GroundStation() as gcs, \
            GcsLinks([f"udpout:127.0.0.1:{gcs.address[1]}"], src_system=7, src_component=1) as links:
        assert links.peers(0) == [gcs.address] and links.stats[0]["peers"] == 1
        assert links.send(gcs.heartbeat(dialect.MAV_TYPE_FIXED_WING)) == 1
        (m, addr), = gcs.receive(1)
        assert m.get_type() == "HEARTBEAT" and (m.get_srcSystem(), m.get_srcComponent()) == (7, 1)
        assert addr == links.address(0)
        gcs.send(gcs.heartbeat(), addr)
        r, = poll_until(links, 1, t_s=123.5)
        assert (r.msg.get_type(), r.endpoint, r.addr, r.t_s) == ("HEARTBEAT", 0, gcs.address, 123.5)
        assert links.last_gcs_heartbeat_s == {255: 123.5}
        assert links.gcs_heartbeat_age_s(125.0) == pytest.approx(1.5)
        assert links.peers(0) == [gcs.address]  # the target answered: still one peer
        s = links.stats[0]
        assert (s["datagrams_in"], s["packets_in"], s["packets_out"], s["bad"], s["peers"]) == (1, 1, 1, 0, 1)


def test_udpin_several_ground_stations():
    with GcsLinks(["udpin:127.0.0.1:0"], src_system=1, src_component=1) as links, \
            GroundStation(sysid=250) as a, GroundStation(sysid=251) as b, GroundStation(sysid=252) as c:
        ping = dialect.MAVLink_system_time_message(1, 2)
        assert links.send(ping) == 0 and links.peers(0) == []  # nobody to answer yet
        for gcs in (a, b, c):
            gcs.send(gcs.heartbeat(), links.address(0))
        got = poll_until(links, 3, t_s=10.0)
        assert sorted(r.msg.get_srcSystem() for r in got) == [250, 251, 252]
        assert sorted(links.peers(0)) == sorted([a.address, b.address, c.address])
        assert links.last_gcs_heartbeat_s == {250: 10.0, 251: 10.0, 252: 10.0}
        assert links.send(ping) == 3
        for gcs in (a, b, c):
            (m, _), = gcs.receive(1)
            assert m.get_type() == "SYSTEM_TIME" and m.get_seq() == 0
        # answer one only: the others' next message is the following broadcast (seq 2, not 1)
        assert links.send_to(0, b.address, dialect.MAVLink_system_time_message(3, 4))
        assert links.send(ping) == 3
        assert [m.get_seq() for m, _ in b.receive(2)] == [1, 2]
        assert [m.get_seq() for m, _ in a.receive(1)] == [2] and [m.get_seq() for m, _ in c.receive(1)] == [2]
        s = links.stats[0]
        assert (s["packets_in"], s["packets_out"], s["peers"], s["bad"], s["send_errors"]) == (3, 7, 3, 0, 0)
        with pytest.raises(ValueError, match="loopback"):
            links.send_to(0, ("10.0.0.1", 14550), ping)


def test_both_endpoints_with_mavutil(monkeypatch):
    """pymavlink's mavutil as MAVProxy on each endpoint: `udpin:` on our udpout target, `udpout:` to our
    udpin port; heartbeats flow both ways."""
    mavutil = pytest.importorskip("pymavlink.mavutil")
    import pymavlink.dialects.v20 as v20

    monkeypatch.setenv("MAVLINK20", "1")
    monkeypatch.setitem(sys.modules, "pymavlink.dialects.v20.mba_project", dialect)
    monkeypatch.setattr(v20, "mba_project", dialect, raising=False)
    previous = mavutil.current_dialect
    listen = sender = None
    try:
        listen = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, dialect="mba_project")
        port = listen.port.getsockname()[1]
        with GcsLinks([f"udpout:127.0.0.1:{port}", "udpin:127.0.0.1:0"], src_system=3) as links:
            sender = mavutil.mavlink_connection(f"udpout:127.0.0.1:{links.address(1)[1]}", source_system=254,
                                                dialect="mba_project")
            sender.mav.heartbeat_send(dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            got = poll_until(links, 1)
            assert [(r.endpoint, r.msg.get_srcSystem()) for r in got] == [(1, 254)]
            assert links.send(dialect.MAVLink_heartbeat_message(dialect.MAV_TYPE_FIXED_WING,
                                                                dialect.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3)) == 2
            for conn in (listen, sender):
                m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=TIMEOUT_S)
                assert m is not None and m.get_srcSystem() == 3 and m.type == dialect.MAV_TYPE_FIXED_WING
            listen.mav.heartbeat_send(dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            got = poll_until(links, 1)
            assert [(r.endpoint, r.msg.get_srcSystem()) for r in got] == [(0, 255)]
            assert set(links.last_gcs_heartbeat_s) == {254, 255}
            assert [s["packets_in"] for s in links.stats] == [1, 1]
            assert [s["bad"] for s in links.stats] == [0, 0]
    finally:
        for conn in (listen, sender):
            if conn is not None:
                conn.close()
        monkeypatch.delenv("MAVLINK20")
        mavutil.set_dialect(previous)


def test_only_gcs_heartbeats_count_and_bad_data_teaches_nothing():
    with GcsLinks(["udpin:127.0.0.1:0"]) as links, GroundStation(sysid=42) as gcs:
        dest = links.address(0)
        gcs.send_raw(b"\x00garbage\xfd\x01", dest)
        v1 = dialect.MAVLink(None, 42, 190)
        gcs.send_raw(gcs.heartbeat().pack(v1, force_mavlink1=True), dest)
        poll_stat(links, 0, "datagrams_in", 2)
        assert links.stats[0]["bad"] == 2 and links.peers(0) == [] and links.last_gcs_heartbeat_s == {}
        gcs.send(gcs.heartbeat(dialect.MAV_TYPE_QUADROTOR), dest)
        assert len(poll_until(links, 1, t_s=5.0)) == 1
        assert links.last_gcs_heartbeat_s == {} and links.gcs_heartbeat_age_s(6.0) is None
        assert links.peers(0) == [gcs.address]  # any valid packet teaches the address
        gcs.send(gcs.heartbeat(), dest)
        assert len(poll_until(links, 1, t_s=7.0)) == 1
        assert links.last_gcs_heartbeat_s == {42: 7.0} and links.gcs_heartbeat_age_s(9.0) == pytest.approx(2.0)


def test_max_peers_forgets_least_recently_heard():
    with GcsLinks(["udpin:127.0.0.1:0"], max_peers=2) as links, \
            GroundStation(sysid=1) as a, GroundStation(sysid=2) as b, GroundStation(sysid=3) as c:
        for gcs in (a, b, a, c):  # a heard again after b: b is the least recent when c comes
            gcs.send(gcs.heartbeat(), links.address(0))
            assert len(poll_until(links, 1)) == 1
        assert links.peers(0) == [a.address, c.address]
        assert links.stats[0]["peers_forgotten"] == 1


def test_one_huge_datagram_is_bounded():
    with GcsLinks(["udpin:127.0.0.1:0"]) as links, GroundStation() as gcs:
        data = b"".join(gcs.pack(gcs.heartbeat()) for _ in range(500))  # 500 x 21 bytes in one datagram
        gcs.send_raw(data, links.address(0))
        got = poll_until(links, MAX_PACKETS_PER_DATAGRAM)
        assert len(got) == MAX_PACKETS_PER_DATAGRAM
        s = links.stats[0]
        assert (s["datagrams_in"], s["packets_in"], s["bad"]) == (1, MAX_PACKETS_PER_DATAGRAM, 1)


def test_close_is_idempotent_and_final():
    links = GcsLinks(["udpin:127.0.0.1:0", "udpout:127.0.0.1:9"])
    fds = links.filenos()
    assert len(fds) == 2
    links.close()
    links.close()
    assert links.poll() == [] and links.send(dialect.MAVLink_system_time_message(1, 2)) == 0
    assert links.filenos() == []


def test_icmp_errors_do_not_raise():
    """Sending to a closed port on the loopback: the ICMP error never raises, later traffic still flows."""
    dead = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dead.bind(("127.0.0.1", 0))
    port = dead.getsockname()[1]
    dead.close()
    with GcsLinks([f"udpout:127.0.0.1:{port}", "udpin:127.0.0.1:0"]) as links, GroundStation() as gcs:
        for _ in range(3):
            links.send(gcs.heartbeat())
            links.poll()
        gcs.send(gcs.heartbeat(), links.address(1))
        assert len(poll_until(links, 1)) == 1
        s = links.stats
        assert s[0]["packets_out"] + s[0]["send_errors"] == 3  # a refused send is counted, never raised
