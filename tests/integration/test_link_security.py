"""The SITL link under attack and through a bad network: a short lockstep demo3 flight (``mba sitl`` and
``mba autopilot`` as processes, no ground station, a per-run link key) gives the same truth log, array
for array, as an undisturbed flight with the same seed

- while another local process sends the attacks of issue 16: a forged MBA_FRAME far ahead (frame_no
  0xFFFFFFF0, time_usec 1e12) to the autopilot's link port, forged MBA_ACTUATOR_COMMANDS over a window
  of frame numbers to the SITL's port (some of both with the real token, as if it had leaked: the
  address check alone refuses them), forged MBA_SIM_EVENT (a NaN and a real gyro bias) to the control
  port; every one is counted where it was dropped;
- through a relay that drops, duplicates and reorders datagrams both ways (the SITL re-sends after
  50 ms).
"""

from __future__ import annotations

import socket
import time

import pytest

from autopilot.interface.mavlink import AUTOPILOT_COMPONENT_ID, SITL_COMPONENT_ID, SYSTEM_ID, dialect
from sitl.models.sensors import SENSORS

from lockstep_pair import fly_pair, truth_equal

pytestmark = pytest.mark.slow  # two-process flights

DURATION_S = 3.0
SEED = 5


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The undisturbed flight."""
    return fly_pair(tmp_path_factory.mktemp("clean"), DURATION_S, SEED, name="clean")


def _attack(ports, token):
    """Send the forged datagrams (paced: no receive buffer overflows) and return how many went where."""
    sitl_mav = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=SITL_COMPONENT_ID)
    ap_mav = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=AUTOPILOT_COMPONENT_ID)
    tool = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=190)
    gyro = SENSORS.index("gyro")
    frames = [dialect.MAVLink_mba_frame_message(0xFFFFFFF0 - i, 10**12, 0, 0, tok).pack(sitl_mav)
              for i in range(50) for tok in (0, token)]
    commands = [dialect.MAVLink_mba_actuator_commands_message(f, 0, [0.5] * 50, 15, tok).pack(ap_mav)
                for f in range(0, 300) for tok in (0, token)]
    events = [dialect.MAVLink_mba_sim_event_message(0, 5, k, gyro, bias, tok).pack(tool)
              for k in range(3) for bias in ([float("nan")] * 4, [0.5, 0.0, 0.0, 0.0]) for tok in (0, token ^ 1)]
    plan = ([(d, ports["autopilot"]) for d in frames] + [(d, ports["sitl"]) for d in commands]
            + [(d, ports["control"]) for d in events])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        attacker.bind(("127.0.0.1", 0))
        for i, (data, port) in enumerate(plan):
            attacker.sendto(data, ("127.0.0.1", port))
            if i % 10 == 9:
                time.sleep(0.005)  # pacing, not synchronisation: about 2,000 datagrams/s
    return {"frames": len(frames), "commands": len(commands), "events": len(events)}


@pytest.mark.realtime  # counts what the kernel drops from a full socket: not beside another flight
def test_attacks_change_nothing_and_are_counted(clean, tmp_path):
    hit = fly_pair(tmp_path, DURATION_S, SEED, attack=_attack, name="attacked")
    sent = hit["attack"]
    assert truth_equal(clean["truth"], hit["truth"]) == []
    # every forged datagram read is counted; on a loaded machine the kernel drops some from a full socket
    # queue, or some land after the receiver stopped reading (CI, session 10: 566 of 600; session 14: 526 of
    # 600), so at most all and at least 80 % of them (what must hold exactly is above and below: the same
    # flight, nothing forged taken)
    for got, n in ((hit["autopilot"]["link"]["foreign"], sent["frames"]), (hit["sitl"]["foreign"], sent["commands"]),
                   (hit["control"]["forged"], sent["events"])):
        assert 0.8 * n <= got <= n, (got, n)
    ap, sitl = hit["autopilot"]["link"], hit["sitl"]
    assert ap["frames"] == sitl["frames"] == sitl["commands"] == round(DURATION_S * 100)
    assert ap["lost"] == ap["out_of_window"] == ap["duplicates"] == 0
    assert sitl["out_of_window"] == sitl["forged"] == 0  # nothing forged got past the address check
    assert hit["autopilot"]["engaged"]


def test_an_event_with_the_token_is_applied(clean, tmp_path):
    """The control: the same gyro bias with the run's token is taken and changes the flight (so the
    forged ones above would have)."""
    def real_event(ports, token):
        tool = dialect.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=190)
        ev = dialect.MAVLink_mba_sim_event_message(1_500_000, 5, 0, SENSORS.index("gyro"), [0.5, 0.0, 0.0, 0.0], token)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(ev.pack(tool), ("127.0.0.1", ports["control"]))

    run = fly_pair(tmp_path, DURATION_S, SEED, attack=real_event, name="event")
    assert run["control"] == {"rejected": 0, "forged": 0}
    assert "euler_rad" in truth_equal(clean["truth"], run["truth"])


def test_lockstep_is_deterministic_through_drops_duplicates_and_reordering(clean, tmp_path):
    bad = fly_pair(tmp_path, DURATION_S, SEED, relay={"drop": 7, "dup": 5, "hold": 11}, resend_s=0.05,
                   name="relayed")
    relay = bad["relay"]
    for counts in (relay.dropped, relay.duplicated, relay.reordered):
        assert min(counts.values()) > 0, counts
    assert truth_equal(clean["truth"], bad["truth"]) == []
    ap, sitl = bad["autopilot"]["link"], bad["sitl"]
    assert sitl["resends"] > 0 and sitl["duplicates"] > 0 and ap["retries"] > 0 and ap["duplicates"] > 0
    assert ap["frames"] == sitl["commands"] == round(DURATION_S * 100)
