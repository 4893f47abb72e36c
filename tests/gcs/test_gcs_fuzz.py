"""Fuzz of the ground-station endpoints: >= 100 000 malformed, truncated, random, MAVLink 1, oversized and
valid-but-out-of-range datagrams (tests/helpers/gcs_fuzz.py) thrown at an endpoint over UDP on 127.0.0.1.

Nothing may raise, every datagram must be counted as what it is, and a valid message sent afterwards must
still get through (both ways). Bounded: the whole run must take under 60 s. The datagrams go in batches
that fit the socket's receive buffer, each batch drained (select with a deadline) before the next, so that
the kernel never drops one and the counts are exact.
"""

from __future__ import annotations

import select
import socket
import time

import pytest

from autopilot.gcs.endpoints import GcsLinks
from autopilot.gcs.signing import Signing
from autopilot.interface.mavlink import dialect

from gcs_fuzz import KINDS, GroundStation, fuzz_datagrams, poll_until

N_FUZZ = 100_000
BUDGET_S = 60.0
KEY = bytes(range(32))


def _expected(datagrams) -> dict[str, int]:
    return {"datagrams_in": len(datagrams), "valid": sum(d.valid for d in datagrams),
            "signed": sum(d.signed for d in datagrams), "bad": sum(not d.clean for d in datagrams)}


@pytest.mark.slow
def test_fuzz_over_udp_then_valid_traffic_flows():
    start = time.monotonic()
    datagrams = list(fuzz_datagrams(N_FUZZ, seed=2024))
    assert {d.kind for d in datagrams} == set(KINDS)
    expected = _expected(datagrams)
    received = []
    with GcsLinks(["udpin:127.0.0.1:0"], src_system=1, src_component=1) as links, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fuzzer:
        fuzzer.bind(("127.0.0.1", 0))
        dest = links.address(0)
        t_send = time.monotonic()
        sent = batch_bytes = 0

        def drain(deadline_s: float = 10.0) -> None:
            deadline = time.monotonic() + deadline_s
            while links.stats[0]["datagrams_in"] < sent:
                remaining = deadline - time.monotonic()
                assert remaining > 0, f"{sent - links.stats[0]['datagrams_in']} datagrams lost in the kernel"
                select.select(links.filenos(), [], [], remaining)
                received.extend(links.poll(max_datagrams=None))

        for d in datagrams:
            if batch_bytes + len(d.data) > 96_000 or sent - links.stats[0]["datagrams_in"] >= 64:
                drain()
                batch_bytes = 0
            fuzzer.sendto(d.data, dest)
            sent += 1
            batch_bytes += len(d.data) + 512  # the kernel's bookkeeping per datagram, roughly
        drain()
        elapsed_udp = time.monotonic() - t_send
        s = links.stats[0]
        assert s["datagrams_in"] == expected["datagrams_in"] == N_FUZZ
        assert s["packets_in"] == len(received) == expected["valid"]
        assert s["bad"] == expected["bad"]
        assert s["unsigned_dropped"] == s["bad_signature_dropped"] == s["replay_dropped"] == 0
        assert all(isinstance(str(r.msg), str) for r in received)  # what a logger would do to them
        print(f"\nfuzz over UDP: {N_FUZZ} datagrams in {elapsed_udp:.1f} s ({N_FUZZ / elapsed_udp:.0f}/s), "
              f"{expected['valid']} valid packets accepted, {expected['bad']} bad datagrams counted")

        with GroundStation(sysid=77) as gcs:
            gcs.send(gcs.heartbeat(), dest)
            got = poll_until(links, 1)
            assert [(r.msg.get_type(), r.msg.get_srcSystem(), r.addr) for r in got] == [("HEARTBEAT", 77, gcs.address)]
            assert 77 in links.last_gcs_heartbeat_s
            assert links.send(dialect.MAVLink_system_time_message(1, 2)) == 2  # the fuzzer taught its address too
            (m, _), = gcs.receive(1)
            assert m.get_type() == "SYSTEM_TIME" and m.get_srcSystem() == 1
    assert time.monotonic() - start < BUDGET_S


@pytest.mark.slow
def test_fuzz_with_signing_drops_everything_unauthentic():
    datagrams = list(fuzz_datagrams(20_000, seed=7))
    expected = _expected(datagrams)
    with GcsLinks(["udpin:127.0.0.1:0"], signing=Signing(KEY)) as links:
        t0 = time.perf_counter()
        got = [r for d in datagrams for r in links.receive_datagram(0, d.data, ("127.0.0.1", 40000), t_s=1.0)]
        rate = len(datagrams) / (time.perf_counter() - t0)
        s = links.stats[0]
        assert got == [] and s["packets_in"] == 0 and links.peers(0) == [] and links.last_gcs_heartbeat_s == {}
        assert s["unsigned_dropped"] == expected["valid"] - expected["signed"]
        assert s["bad_signature_dropped"] == expected["signed"]
        assert s["bad"] == expected["bad"] and s["replay_dropped"] == 0
        print(f"\nin-process fuzz with signing: {rate:.0f} datagrams/s")
        with GroundStation(key=KEY) as gcs:
            gcs.send(gcs.heartbeat(), links.address(0))
            assert len(poll_until(links, 1)) == 1


def test_generator_is_deterministic():
    a = [d.data for d in fuzz_datagrams(300, seed=3)]
    b = [d.data for d in fuzz_datagrams(300, seed=3)]
    c = [d.data for d in fuzz_datagrams(300, seed=4)]
    assert a == b and a != c
