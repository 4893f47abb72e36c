"""Mission protocol state machine: upload/download, lost requests, aborts, refusals, clear, set current."""

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as pymav

from autopilot.gcs.mission_protocol import MISSION_FILE, MissionProtocol
from autopilot.interface.mavlink import dialect as d
from autopilot.mission import Mission, MissionError, MissionItem

VEHICLE = (1, 1)
GCS = (255, 190)
OTHER_GCS = (254, 190)
MISSIONS = Path(__file__).resolve().parents[2] / "params" / "missions"
SQUARE = MISSIONS / "square_20km.waypoints"


def from_gcs(msg, src=GCS):
    msg.pack(d.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
    return msg


def kinds(out):
    return [m.get_type() for m in out]


def acks(out):
    return [m.type for m in out if m.get_type() == "MISSION_ACK"]


def wp(seq, lat=40.0, lon=0.0, alt=20000.0, command=d.MAV_CMD_NAV_WAYPOINT, frame=d.MAV_FRAME_GLOBAL, **kw):
    return MissionItem(seq, frame, command, x=round(lat * 1e7), y=round(lon * 1e7), z=alt, **kw)


def small_mission(n=3):
    return Mission([wp(i, 40.0 + 0.1 * i) for i in range(n)])


def upload(proto, mission, t0=0.0, src=GCS):
    """Upload ``mission`` as a ground station does; returns the final answer."""
    out = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, len(mission)), src), t0)
    for k, item in enumerate(mission):
        (req,) = out
        assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == k
        assert (req.target_system, req.target_component) == src
        out = proto.handle(from_gcs(item.to_item_int(*VEHICLE), src), t0 + 0.01 * (k + 1))
    return out


def download(proto, t0=0.0):
    (count,) = proto.handle(from_gcs(d.MAVLink_mission_request_list_message(*VEHICLE)), t0)
    assert count.get_type() == "MISSION_COUNT" and (count.target_system, count.target_component) == GCS
    msgs = []
    for seq in range(count.count):
        (item,) = proto.handle(from_gcs(d.MAVLink_mission_request_int_message(*VEHICLE, seq)), t0)
        assert item.get_type() == "MISSION_ITEM_INT" and item.seq == seq
        msgs.append(item)
    assert proto.handle(from_gcs(d.MAVLink_mission_ack_message(*VEHICLE, d.MAV_MISSION_ACCEPTED)), t0) == []
    return msgs


@pytest.fixture
def proto(tmp_path):
    return MissionProtocol(*VEHICLE, state_dir=tmp_path)


def test_upload_download_round_trip_of_a_wpl_file(proto, tmp_path):
    changed = []
    proto.on_mission_changed = changed.append
    mission = Mission.read_wpl(SQUARE)
    out = upload(proto, mission)
    assert kinds(out) == ["MISSION_ACK"] and acks(out) == [d.MAV_MISSION_ACCEPTED]
    assert (out[0].target_system, out[0].target_component) == GCS
    assert proto.mission == mission and changed == [proto.mission] and not proto.uploading
    assert (tmp_path / MISSION_FILE).read_text() == SQUARE.read_text()   # persisted, atomically
    msgs = download(proto)
    assert [m.current for m in msgs] == [1] + [0] * (len(mission) - 1)     # current 0: not started
    back = Mission([MissionItem.from_message(m) for m in msgs])
    back.write_wpl(tmp_path / "back.waypoints")
    assert (tmp_path / "back.waypoints").read_text() == SQUARE.read_text()
    assert proto.tick(100.0) == []


def test_wire_upload_and_download_between_pymavlink_common_and_the_project_dialect():
    gcs_tx = pymav.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
    gcs_rx = pymav.MAVLink(None)
    veh_rx = d.MAVLink(None)
    veh_tx = d.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
    proto = MissionProtocol(*VEHICLE)

    def exchange(msg, t):
        (incoming,) = veh_rx.parse_buffer(msg.pack(gcs_tx))
        out = []
        for reply in proto.handle(incoming, t):
            out += gcs_rx.parse_buffer(reply.pack(veh_tx)) or []
        return out

    mission = Mission.read_wpl(SQUARE)
    (req,) = exchange(pymav.MAVLink_mission_count_message(*VEHICLE, len(mission), 0), 0.0)
    for item in mission:
        assert (req.get_type(), req.seq, req.target_system, req.target_component) == (
            "MISSION_REQUEST_INT", item.seq, *GCS)
        msg = pymav.MAVLink_mission_item_int_message(*VEHICLE, item.seq, item.frame, item.command, 0,
                                                     item.autocontinue, item.param1, item.param2,
                                                     item.param3, item.param4, item.x, item.y, item.z, 0)
        (req,) = exchange(msg, 0.1)
    assert req.get_type() == "MISSION_ACK" and req.type == pymav.MAV_MISSION_ACCEPTED
    (count,) = exchange(pymav.MAVLink_mission_request_list_message(*VEHICLE, 0), 1.0)
    assert count.count == len(mission) and count.get_srcSystem() == VEHICLE[0]
    got = [exchange(pymav.MAVLink_mission_request_int_message(*VEHICLE, s, 0), 1.0)[0] for s in range(count.count)]
    assert Mission([MissionItem.from_message(m) for m in got]) == mission
    assert got[3].x == 401800000 and got[3].y == 2345000 and got[3].z == 20000.0


def test_lost_request_is_repeated_after_the_timeout_then_the_upload_completes(proto):
    mission = small_mission(3)
    proto.retry_s, proto.max_retries = 1.5, 5
    (req,) = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 3)), 10.0)
    (req,) = proto.handle(from_gcs(mission[0].to_item_int(*VEHICLE)), 10.1)
    assert req.seq == 1                              # ... and this request is lost
    assert proto.tick(11.0) == [] and proto.tick(11.5) == []
    (again,) = proto.tick(11.6)
    assert again.get_type() == "MISSION_REQUEST_INT" and again.seq == 1
    assert proto.tick(12.0) == []                    # the next repeat waits another retry_s
    (req,) = proto.handle(from_gcs(mission[1].to_item_int(*VEHICLE)), 12.1)
    assert req.seq == 2
    out = proto.handle(from_gcs(mission[2].to_item_int(*VEHICLE)), 12.2)
    assert acks(out) == [d.MAV_MISSION_ACCEPTED] and proto.mission == mission


def test_an_upload_nobody_answers_is_given_up_and_the_old_mission_stays(proto):
    old = small_mission(2)
    assert acks(upload(proto, old)) == [d.MAV_MISSION_ACCEPTED]
    proto.retry_s, proto.max_retries = 1.0, 3
    proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 4)), 0.0)
    repeats = []
    t = 0.0
    for _ in range(20):
        t += 0.5
        repeats += proto.tick(t)
        if not proto.uploading:
            break
    assert kinds(repeats)[:4] == ["MISSION_REQUEST_INT"] * 3 + ["MISSION_ACK"]
    assert {m.seq for m in repeats[:3]} == {0} and acks(repeats) == [d.MAV_MISSION_OPERATION_CANCELLED]
    assert "given up" in "".join(m.text for m in repeats[4:]) and t == pytest.approx(4.0)
    assert proto.mission == old and proto.tick(100.0) == []


def test_aborted_upload_keeps_the_old_mission_and_busy_uploads_are_denied(proto):
    old = small_mission(3)
    upload(proto, old)
    new = Mission.read_wpl(SQUARE)
    proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, len(new))), 0.0)
    proto.handle(from_gcs(new[0].to_item_int(*VEHICLE)), 0.1)
    (req,) = proto.handle(from_gcs(new[1].to_item_int(*VEHICLE)), 0.2)
    # another ground station may neither upload nor clear meanwhile
    out = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 2), OTHER_GCS), 0.3)
    assert acks(out) == [d.MAV_MISSION_DENIED] and (out[0].target_system, out[0].target_component) == OTHER_GCS
    out = proto.handle(from_gcs(d.MAVLink_mission_clear_all_message(*VEHICLE), OTHER_GCS), 0.3)
    assert acks(out) == [d.MAV_MISSION_DENIED]
    assert proto.handle(from_gcs(new[2].to_item_int(*VEHICLE), OTHER_GCS), 0.3) == []
    assert proto.uploading
    # the uploader cancels (MISSION_ACK during its upload): nothing half-written
    assert proto.handle(from_gcs(d.MAVLink_mission_ack_message(*VEHICLE, d.MAV_MISSION_OPERATION_CANCELLED)),
                        0.4) == []
    assert not proto.uploading and proto.mission == old
    assert len(download(proto)) == 3
    # an item out of sequence ends an upload too
    proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, len(new))), 1.0)
    out = proto.handle(from_gcs(new[2].to_item_int(*VEHICLE)), 1.1)
    assert acks(out) == [d.MAV_MISSION_INVALID_SEQUENCE] and not proto.uploading and proto.mission == old


def test_repeated_item_and_repeated_count_and_a_lost_final_ack(proto):
    mission = small_mission(3)
    (req,) = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 3)), 0.0)
    (req,) = proto.handle(from_gcs(mission[0].to_item_int(*VEHICLE)), 0.1)
    (again,) = proto.handle(from_gcs(mission[0].to_item_int(*VEHICLE)), 0.2)   # GCS retried item 0
    assert req.seq == again.seq == 1
    (restart,) = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 3)), 0.3)
    assert restart.seq == 0                                                    # COUNT again: restart
    out = upload(proto, mission, 0.4)
    assert acks(out) == [d.MAV_MISSION_ACCEPTED]
    # the ACK was lost: the ground station sends the last item again and gets the ACK again
    out = proto.handle(from_gcs(mission[2].to_item_int(*VEHICLE)), 2.0)
    assert kinds(out) == ["MISSION_ACK"] and acks(out) == [d.MAV_MISSION_ACCEPTED]
    # an item out of any upload is an error
    out = proto.handle(from_gcs(mission[1].to_item_int(*VEHICLE)), 3.0)
    assert acks(out) == [d.MAV_MISSION_ERROR]


@pytest.mark.parametrize("bad, result, words", [
    (wp(1, command=d.MAV_CMD_NAV_LAND), d.MAV_MISSION_UNSUPPORTED, "NAV_LAND not supported"),
    (wp(1, frame=d.MAV_FRAME_LOCAL_NED), d.MAV_MISSION_UNSUPPORTED_FRAME, "frame 1"),
    (wp(1, lat=91.0), d.MAV_MISSION_INVALID_PARAM5_X, "latitude"),
    (wp(1, lon=-181.0), d.MAV_MISSION_INVALID_PARAM6_Y, "longitude"),
    (wp(1, alt=float("nan")), d.MAV_MISSION_INVALID_PARAM7, "altitude"),
    (wp(1, param1=-1.0), d.MAV_MISSION_INVALID_PARAM1, "hold time"),
    (wp(1, command=d.MAV_CMD_NAV_LOITER_TIME, param3=float("inf")), d.MAV_MISSION_INVALID_PARAM3, "radius"),
    (MissionItem(1, d.MAV_FRAME_MISSION, d.MAV_CMD_DO_CHANGE_SPEED, param1=2, param2=5),
     d.MAV_MISSION_INVALID_PARAM1, "speed type"),
])
def test_an_invalid_item_is_refused_with_its_result_and_the_old_mission_stays(proto, bad, result, words):
    old = small_mission(2)
    upload(proto, old)
    proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 3)), 0.0)
    proto.handle(from_gcs(wp(0).to_item_int(*VEHICLE)), 0.1)
    out = proto.handle(from_gcs(bad.to_item_int(*VEHICLE)), 0.2)
    assert kinds(out)[0] == "MISSION_ACK" and acks(out) == [result]
    assert set(kinds(out)[1:]) == {"STATUSTEXT"}                       # long reasons come in chunks
    assert words in "".join(m.text for m in out[1:]) and out[1].severity == d.MAV_SEVERITY_WARNING
    assert not proto.uploading and proto.mission == old
    assert proto.tick(10.0) == []


def test_a_bad_jump_target_is_found_when_the_upload_completes(proto):
    items = [wp(0), wp(1), MissionItem(2, d.MAV_FRAME_MISSION, d.MAV_CMD_DO_JUMP, param1=7, param2=1)]
    out = upload(proto, items)
    assert acks(out) == [d.MAV_MISSION_INVALID_PARAM1] and "jump target 7" in out[1].text
    assert len(proto.mission) == 0


def test_count_limits_clear_and_fence_or_rally_unsupported(proto):
    proto.max_items = 5
    out = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 6)), 0.0)
    assert acks(out) == [d.MAV_MISSION_NO_SPACE] and not proto.uploading
    for mtype in (d.MAV_MISSION_TYPE_FENCE, d.MAV_MISSION_TYPE_RALLY):
        for msg in (d.MAVLink_mission_count_message(*VEHICLE, 3, mtype),
                    d.MAVLink_mission_request_list_message(*VEHICLE, mtype),
                    d.MAVLink_mission_request_int_message(*VEHICLE, 0, mtype),
                    d.MAVLink_mission_clear_all_message(*VEHICLE, mtype)):
            out = proto.handle(from_gcs(msg), 0.0)
            assert acks(out) == [d.MAV_MISSION_UNSUPPORTED] and out[0].mission_type == mtype
    upload(proto, small_mission(3))
    out = proto.handle(from_gcs(d.MAVLink_mission_clear_all_message(*VEHICLE)), 1.0)
    assert acks(out) == [d.MAV_MISSION_ACCEPTED]
    assert proto.mission.items == small_mission(3).items[:1]          # the home item stays
    assert not proto.mission.flyable and len(download(proto)) == 1
    upload(proto, small_mission(3))
    out = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 0)), 2.0)   # COUNT 0 clears
    assert acks(out) == [d.MAV_MISSION_ACCEPTED] and len(proto.mission) == 1
    # without a home item a clear empties the mission
    bare = MissionProtocol(*VEHICLE, home_item=False)
    upload(bare, Mission(small_mission(2).items, home_item=False))
    bare.handle(from_gcs(d.MAVLink_mission_clear_all_message(*VEHICLE, d.MAV_MISSION_TYPE_ALL)), 0.0)
    assert len(bare.mission) == 0 and bare.mission_current_message().total == 65535


def test_download_out_of_range_and_addressing(proto):
    upload(proto, small_mission(2))
    out = proto.handle(from_gcs(d.MAVLink_mission_request_int_message(*VEHICLE, 2)), 0.0)
    assert acks(out) == [d.MAV_MISSION_INVALID_SEQUENCE]
    assert proto.handle(from_gcs(d.MAVLink_mission_request_list_message(2, 1)), 0.0) == []
    assert proto.handle(from_gcs(d.MAVLink_mission_request_list_message(1, 158)), 0.0) == []
    assert kinds(proto.handle(from_gcs(d.MAVLink_mission_request_list_message(0, 0)), 0.0)) == ["MISSION_COUNT"]
    assert proto.handle(from_gcs(d.MAVLink_mission_count_message(3, 1, 2)), 0.0) == [] and not proto.uploading


def test_legacy_mission_item_upload_is_answered_in_kind(proto):
    mission = small_mission(3)
    (req,) = proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 3)), 0.0)
    assert req.get_type() == "MISSION_REQUEST_INT"
    for item in mission:
        out = proto.handle(from_gcs(item.to_item(*VEHICLE)), 0.1)
        if item.seq < 2:
            assert kinds(out) == ["MISSION_REQUEST"] and out[0].seq == item.seq + 1
    assert acks(out) == [d.MAV_MISSION_ACCEPTED]
    assert [it.x for it in proto.mission] == [it.x for it in mission]
    (legacy,) = proto.handle(from_gcs(d.MAVLink_mission_request_message(*VEHICLE, 1)), 1.0)
    assert legacy.get_type() == "MISSION_ITEM" and legacy.x == pytest.approx(40.1)
    bad = d.MAVLink_mission_item_message(*VEHICLE, 0, 0, 16, 0, 1, 0, 0, 0, 0, float("nan"), 0.0, 100.0)
    proto.handle(from_gcs(d.MAVLink_mission_count_message(*VEHICLE, 1)), 2.0)
    assert acks(proto.handle(from_gcs(bad), 2.1)) == [d.MAV_MISSION_INVALID_PARAM5_X]


def test_set_current_and_do_set_mission_current(proto):
    seen = []
    proto.on_current_changed = seen.append
    upload(proto, Mission.read_wpl(SQUARE))
    (cur,) = proto.handle(from_gcs(d.MAVLink_mission_set_current_message(*VEHICLE, 3)), 0.0)
    assert cur.get_type() == "MISSION_CURRENT" and cur.seq == 3 and cur.total == 8
    assert proto.mission.current == 3 and seen == [3]
    assert [m.current for m in download(proto)].index(1) == 3
    out = proto.handle(from_gcs(d.MAVLink_mission_set_current_message(*VEHICLE, 9)), 0.0)
    assert kinds(out) == ["MISSION_CURRENT", "STATUSTEXT"] and out[0].seq == 3 and seen == [3]
    result, out = proto.command_set_current(5.0, 0.0)
    assert result == d.MAV_RESULT_ACCEPTED and out[0].seq == 5 and seen == [3, 5]
    result, out = proto.command_set_current(42.0)
    assert result == d.MAV_RESULT_FAILED and out[0].seq == 5
    result, out = proto.command_set_current(-1.0, 1.0)
    assert result == d.MAV_RESULT_ACCEPTED and out[0].seq == 5
    assert proto.command_set_current(float("nan"))[0] == d.MAV_RESULT_FAILED
    done, _ = proto.set_current(6, notify=False)
    assert done and seen == [3, 5]
    # a new upload starts again from "not started"
    upload(proto, Mission.read_wpl(SQUARE))
    assert proto.mission.current == 0 and proto.mission.start_seq == 1


def test_mission_current_and_item_reached_builders(proto):
    m = proto.mission_current_message()
    assert (m.seq, m.total, m.mission_state) == (0, 65535, d.MISSION_STATE_NO_MISSION)
    upload(proto, Mission.read_wpl(SQUARE))
    m = proto.mission_current_message()
    assert (m.seq, m.total, m.mission_state) == (0, 8, d.MISSION_STATE_NOT_STARTED)
    m = proto.mission_current_message(d.MISSION_STATE_ACTIVE, 1)
    assert (m.mission_state, m.mission_mode) == (d.MISSION_STATE_ACTIVE, 1)
    r = proto.item_reached_message(4)
    assert r.get_type() == "MISSION_ITEM_REACHED" and r.seq == 4
    for msg in (m, r):                                  # they encode
        assert d.MAVLink(None).parse_buffer(msg.pack(d.MAVLink(None, srcSystem=1, srcComponent=1)))


def test_persisted_mission_loads_back_and_the_storage_command(tmp_path):
    proto = MissionProtocol(*VEHICLE, state_dir=tmp_path)
    upload(proto, Mission.read_wpl(SQUARE))
    fresh = MissionProtocol(*VEHICLE, state_dir=tmp_path)
    assert len(fresh.mission) == 0
    result, _ = fresh.storage_command(d.MISSION_READ_PERSISTENT)
    assert result == d.MAV_RESULT_ACCEPTED and fresh.mission == proto.mission
    result, _ = fresh.storage_command(d.MISSION_RESET_DEFAULT)
    assert result == d.MAV_RESULT_ACCEPTED and len(fresh.mission) == 1
    assert len(Mission.read_wpl(tmp_path / MISSION_FILE)) == 1
    (tmp_path / MISSION_FILE).write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t0\t100\t1\n")
    result, out = fresh.storage_command(d.MISSION_READ_PERSISTENT)
    assert result == d.MAV_RESULT_FAILED and len(fresh.mission) == 1
    with pytest.raises(MissionError, match=rf"{MISSION_FILE}:2: .*latitude"):
        fresh.load()


def test_the_owner_check_refuses_items(proto):
    def ceiling(item):
        if item.has_position and item.z > 25000:
            raise MissionError(f"item {item.seq}: altitude {item.z:g} m above NAV_ALT_MAX",
                               d.MAV_MISSION_INVALID_PARAM7, item.seq)
    proto.check_item = ceiling
    out = upload(proto, Mission([wp(0), wp(1, alt=26000.0)]))
    assert acks(out) == [d.MAV_MISSION_INVALID_PARAM7] and "NAV_ALT_MAX" in out[1].text
    assert len(proto.mission) == 0
