"""MAVLink 2 signing on a flying vehicle: a ground station with the key is answered, every other message
(unsigned, wrong key) is dropped, counted and changes nothing; the vehicle's own messages are signed."""

import os
import time

import pytest

from autopilot.gcs.signing import write_key_file
from autopilot.interface.mavlink import dialect as d

from flight_harness import InProcessFlight
from processes import free_ports
from gcs_fuzz import GroundStation

pytestmark = pytest.mark.slow  # whole flights or processes



def _param_answers(gcs, addr, name: str, value=None) -> list:
    msg = (d.MAVLink_param_request_read_message(1, 1, name.encode(), -1) if value is None else
           d.MAVLink_param_set_message(1, 1, name.encode(), value, d.MAV_PARAM_TYPE_REAL32))
    for _ in range(3):  # a ground station re-sends a parameter request that got no answer
        gcs.send(msg, addr)
        deadline = time.monotonic() + 2.0
        while (left := deadline - time.monotonic()) > 0:
            got = [m for m, _ in gcs.receive(1, timeout_s=left) if m.get_type() == "PARAM_VALUE"]
            if got:
                return got
    return []


def test_signed_vehicle_answers_only_its_key(tmp_path):
    key = os.urandom(32)
    if set(key) <= set(range(32, 127)):
        key = b"\x00" + key[1:]
    key_file = tmp_path / "key.bin"
    write_key_file(key_file, key)
    udpin = free_ports(1)[0]
    f = InProcessFlight(0, endpoints=[f"udpin:127.0.0.1:{udpin}"], signing_key=key_file, state_dir=tmp_path / "state")
    f.start()
    addr = ("127.0.0.1", udpin)
    try:
        with GroundStation(key=key) as good, GroundStation() as plain, GroundStation(key=os.urandom(32)) as wrong:
            got = _param_answers(good, addr, "WP_RADIUS")
            assert got and got[0].param_value == f.vehicle.params["WP_RADIUS"]
            signed = [m for m, _ in good.receive(20, timeout_s=3.0)]
            assert signed and all(m.get_signed() for m in signed)  # the vehicle signs what it sends
            stats0 = f.server.links.stats[0]
            assert _param_answers(plain, addr, "WP_RADIUS", 321.0) == []
            assert _param_answers(wrong, addr, "WP_RADIUS", 322.0) == []
            stats = f.server.links.stats[0]
            assert stats["unsigned_dropped"] > stats0["unsigned_dropped"]
            assert stats["bad_signature_dropped"] > stats0["bad_signature_dropped"]
            assert f.vehicle.params["WP_RADIUS"] == 200.0  # nothing changed
            got = _param_answers(good, addr, "WP_RADIUS", 250.0)
            assert got and got[-1].param_value == 250.0 and f.vehicle.params["WP_RADIUS"] == 250.0
    finally:
        f.stop()
    assert (tmp_path / "state" / "signing.json").is_file()  # the timestamp is kept across restarts
