"""Parameter protocol state machine: list, read, set accepted/refused, storage, addressing, the wire."""

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as pymav

from autopilot.gcs.param_protocol import PARAMS_FILE, ParamProtocol, from_float32, statustext
from autopilot.interface.mavlink import dialect as d
from autopilot.params import BY_NAME, DEFINITIONS, ParamError, ParamStore

VEHICLE = (1, 1)
GCS = (255, 190)


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def from_gcs(msg, src=GCS):
    """Give ``msg`` the header a ground station's packet would have (source system/component)."""
    msg.pack(d.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
    return msg


def kinds(out):
    return [m.get_type() for m in out]


def texts(out):
    return [m.text for m in out if m.get_type() == "STATUSTEXT"]


@pytest.fixture
def proto(tmp_path):
    return ParamProtocol(ParamStore(), *VEHICLE, state_dir=tmp_path)


def test_full_list_every_parameter_once_with_count_index_and_its_type(proto):
    out = proto.handle(from_gcs(d.MAVLink_param_request_list_message(*VEHICLE)), 0.0)
    n = len(DEFINITIONS)
    assert kinds(out) == ["PARAM_VALUE"] * n
    assert [m.param_index for m in out] == list(range(n))
    assert {m.param_count for m in out} == {n}
    want = {p.name: d.MAV_PARAM_TYPE_INT32 if p.integer else d.MAV_PARAM_TYPE_REAL32 for p in DEFINITIONS}
    assert {m.param_id: m.param_type for m in out} == want
    assert {d.MAV_PARAM_TYPE_INT32, d.MAV_PARAM_TYPE_REAL32} == set(want.values())
    assert [m.param_id for m in out] == [p.name for p in DEFINITIONS]
    for m, p in zip(out, DEFINITIONS):
        assert m.param_value == float(p.default)
    assert proto.tick(1.0) == []


def test_paced_list_continues_in_tick_and_a_new_request_restarts(tmp_path):
    proto = ParamProtocol(ParamStore(), *VEHICLE, burst=5)
    first = proto.handle(from_gcs(d.MAVLink_param_request_list_message(0, 0)), 0.0)   # broadcast
    assert [m.param_index for m in first] == [0, 1, 2, 3, 4]
    got = [m.param_index for m in first] + [m.param_index for m in proto.tick(0.1)]
    restart = proto.handle(from_gcs(d.MAVLink_param_request_list_message(*VEHICLE)), 0.2)
    assert [m.param_index for m in restart] == [0, 1, 2, 3, 4]
    while True:
        more = proto.tick(0.3)
        if not more:
            break
        got += [m.param_index for m in more]
    assert got[:10] == list(range(10)) and got[10:] == list(range(5, len(DEFINITIONS)))


def test_read_by_name_and_by_index_answer_with_the_real_index(proto):
    names = [p.name for p in DEFINITIONS]
    i = names.index("LOITER_RAD")
    by_name = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"LOITER_RAD", -1)), 0.0)
    assert kinds(by_name) == ["PARAM_VALUE"]
    assert by_name[0].param_id == "LOITER_RAD" and by_name[0].param_index == i
    assert by_name[0].param_value == BY_NAME["LOITER_RAD"].default
    by_index = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"", i)), 0.0)
    assert by_index[0].param_id == "LOITER_RAD" and by_index[0].param_index == i
    # the index wins over a name when it is >= 0 (the protocol's rule)
    other = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"BANK_LIM", 0)), 0.0)
    assert other[0].param_id == names[0]


def test_unknown_name_or_index_gets_a_statustext_and_no_value(proto):
    out = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"NO_SUCH", -1)), 0.0)
    assert kinds(out) == ["STATUSTEXT"] and "NO_SUCH" in out[0].text
    assert out[0].severity == d.MAV_SEVERITY_WARNING
    out = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"", 999)), 0.0)
    assert kinds(out) == ["STATUSTEXT"] and "999" in out[0].text


def test_set_accepted_answers_the_new_value_saves_and_calls_the_hook(proto, tmp_path):
    seen = []
    proto.on_set = lambda name, old, new: seen.append((name, old, new))
    old = proto.store["WASHOUT_TD"]
    assert old != 0.3
    # 0.3 arrives as the float32 0.30000001192...: stored as the 0.3 the user typed
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"WASHOUT_TD", 0.3,
                                                            d.MAV_PARAM_TYPE_REAL32)), 0.0)
    assert kinds(out) == ["PARAM_VALUE"]
    assert out[0].param_id == "WASHOUT_TD" and out[0].param_value == pytest.approx(0.3)
    assert out[0].param_index == [p.name for p in DEFINITIONS].index("WASHOUT_TD")
    assert proto.store["WASHOUT_TD"] == 0.3
    assert seen == [("WASHOUT_TD", old, 0.3)]
    assert "WASHOUT_TD,0.3\n" in (tmp_path / PARAMS_FILE).read_text()
    again = ParamStore()
    again.load_parm(tmp_path / PARAMS_FILE)
    assert again["WASHOUT_TD"] == 0.3
    # a repeated PARAM_SET (the ground station's retry) is answered again and changes nothing more
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"WASHOUT_TD", 0.3, 9)), 0.5)
    assert kinds(out) == ["PARAM_VALUE"] and len(seen) == 1


@pytest.mark.parametrize("name, value, reason", [
    ("BANK_LIM", 100.0, "outside"),
    ("BANK_LIM", float("nan"), "not finite"),
    ("BANK_LIM", float("inf"), "not finite"),
    ("FS_GCS_ACTION", 1.5, "integer"),
])
def test_set_refused_echoes_the_old_value_with_a_statustext_and_changes_nothing(proto, tmp_path, name,
                                                                                 value, reason):
    seen = []
    proto.on_set = lambda *a: seen.append(a)
    old = proto.store[name]
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, name.encode(), value, 9)), 0.0)
    assert kinds(out) == ["PARAM_VALUE", "STATUSTEXT"]
    assert out[0].param_id == name and out[0].param_value == old
    assert out[1].severity == d.MAV_SEVERITY_WARNING and reason in out[1].text and name in out[1].text
    assert proto.store[name] == old and seen == []
    assert not (tmp_path / PARAMS_FILE).exists()


def test_set_vetoed_by_the_owner_and_unknown_name(proto):
    def veto(name, value):
        if name == "SYSID_THISMAV":
            raise ParamError("SYSID_THISMAV: not while armed")
    proto.validate = veto
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"SYSID_THISMAV", 7.0, 9)), 0.0)
    assert kinds(out) == ["PARAM_VALUE", "STATUSTEXT"] and out[0].param_value == BY_NAME["SYSID_THISMAV"].default
    assert "armed" in out[1].text and proto.store["SYSID_THISMAV"] == BY_NAME["SYSID_THISMAV"].default
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"NO_SUCH", 1.0, 9)), 0.0)
    assert kinds(out) == ["STATUSTEXT"] and "NO_SUCH" in out[0].text


def test_param_error_is_sent_to_the_requester_when_enabled():
    proto = ParamProtocol(ParamStore(), *VEHICLE, param_error=True)
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"BANK_LIM", 100.0, 9)), 0.0)
    assert kinds(out) == ["PARAM_VALUE", "STATUSTEXT", "PARAM_ERROR"]
    assert (out[2].target_system, out[2].target_component) == GCS
    assert out[2].error == d.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE and out[2].param_id == "BANK_LIM"
    out = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"NO_SUCH", -1)), 0.0)
    assert kinds(out) == ["STATUSTEXT", "PARAM_ERROR"] and out[1].error == d.MAV_PARAM_ERROR_DOES_NOT_EXIST


def test_messages_for_another_system_or_component_are_ignored(proto):
    assert proto.handle(from_gcs(d.MAVLink_param_request_list_message(2, 1)), 0.0) == []
    assert proto.handle(from_gcs(d.MAVLink_param_request_list_message(1, 158)), 0.0) == []
    assert proto.handle(from_gcs(d.MAVLink_param_set_message(2, 0, b"BANK_LIM", 1.0, 9)), 0.0) == []
    assert proto.store["BANK_LIM"] == BY_NAME["BANK_LIM"].default
    assert proto.handle(from_gcs(d.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), 0.0) == []


def test_save_load_defaults_and_the_storage_command(proto, tmp_path):
    default = float(BY_NAME["LOITER_RAD"].default)
    a, b = default + 1000.0, default + 2000.0
    proto.store.set("LOITER_RAD", a)
    result, _ = proto.storage_command(d.PARAM_WRITE_PERSISTENT)
    assert result == d.MAV_RESULT_ACCEPTED
    result, out = proto.storage_command(d.PARAM_RESET_FACTORY_DEFAULT)
    assert result == d.MAV_RESULT_ACCEPTED and proto.store["LOITER_RAD"] == default
    assert [m.param_id for m in out if m.get_type() == "PARAM_VALUE"] == ["LOITER_RAD"]
    assert f"LOITER_RAD,{default:.9g}\n" in (tmp_path / PARAMS_FILE).read_text()   # defaults saved
    proto.store.set("LOITER_RAD", a)
    proto.save()
    proto.store.set("LOITER_RAD", b)
    out = proto.load()
    assert proto.store["LOITER_RAD"] == a
    assert [(m.param_id, m.param_value) for m in out] == [("LOITER_RAD", a)]
    # a bad state file: refused with file and line, nothing changes
    (tmp_path / PARAMS_FILE).write_text(f"LOITER_RAD {b:g}\nBANK_LIM 99\n")
    result, out = proto.storage_command(d.PARAM_READ_PERSISTENT)
    assert result == d.MAV_RESULT_FAILED and proto.store["LOITER_RAD"] == a
    with pytest.raises(ParamError, match=rf"{PARAMS_FILE}:2: BANK_LIM"):
        proto.load()
    assert proto.storage_command(3)[0] == d.MAV_RESULT_UNSUPPORTED
    assert ParamProtocol(ParamStore(), *VEHICLE).storage_command(1)[0] == d.MAV_RESULT_FAILED


def test_float32_values_come_back_as_typed_and_long_statustexts_are_chunked():
    assert from_float32(f32(0.2)) == 0.2 and from_float32(f32(1.198)) == 1.198
    assert from_float32(f32(33.15)) == 33.15 and math.isnan(from_float32(float("nan")))
    chunks = statustext(d.MAV_SEVERITY_INFO, "x" * 120)
    assert [len(c.text) for c in chunks] == [50, 50, 20]
    assert len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]
    assert [len(c.text) for c in statustext(4, "y" * 100)] == [50, 50, 0]
    assert statustext(4, "short")[0].id == 0


def test_wire_list_and_set_through_pymavlink_common_and_the_project_dialect(tmp_path):
    """A ground station speaking pymavlink's own common.xml, the vehicle the project dialect."""
    gcs_tx = pymav.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
    gcs_rx = pymav.MAVLink(None)
    veh_rx = d.MAVLink(None)
    veh_tx = d.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
    proto = ParamProtocol(ParamStore(), *VEHICLE, state_dir=tmp_path)

    def exchange(msg):
        (incoming,) = veh_rx.parse_buffer(msg.pack(gcs_tx))
        assert (incoming.get_srcSystem(), incoming.get_srcComponent()) == GCS
        out = []
        for reply in proto.handle(incoming, 0.0):
            raw = reply.pack(veh_tx)
            out += gcs_rx.parse_buffer(raw) or []
            if reply.get_type() == "PARAM_VALUE" and len(reply.param_id) == 16:
                # a 16-character name fills the field, no NUL (the payload carries it verbatim)
                assert reply.param_id.encode() in raw
        return out

    values = exchange(pymav.MAVLink_param_request_list_message(*VEHICLE))
    assert [m.param_id for m in values] == [p.name for p in DEFINITIONS]
    assert any(len(m.param_id) == 16 for m in values)
    assert {m.get_srcSystem() for m in values} == {VEHICLE[0]}
    out = exchange(pymav.MAVLink_param_set_message(*VEHICLE, b"MIS_ITEM_TIMEOUT", 2.5,
                                                   pymav.MAV_PARAM_TYPE_REAL32))
    assert [(m.param_id, m.param_value) for m in out] == [("MIS_ITEM_TIMEOUT", 2.5)]
    out = exchange(pymav.MAVLink_param_set_message(*VEHICLE, b"MIS_ITEM_TIMEOUT", 99.0, 9))
    assert [m.get_type() for m in out] == ["PARAM_VALUE", "STATUSTEXT"] and out[0].param_value == 2.5
    out = exchange(pymav.MAVLink_param_request_read_message(*VEHICLE, b"MIS_ITEM_TIMEOUT", -1))
    assert out[0].param_id == "MIS_ITEM_TIMEOUT" and out[0].param_value == 2.5


@pytest.mark.parametrize("sent_type", [d.MAV_PARAM_TYPE_INT32, d.MAV_PARAM_TYPE_REAL32, d.MAV_PARAM_TYPE_INT8])
def test_an_integer_parameter_is_announced_int32_float_cast_and_set_with_either_type(proto, sent_type):
    """ArduPilot's encoding (MAVSDK reads an ArduPilot vehicle so): the value field is the integer as a float
    (2 -> 2.0, not the bytes of int32 2), and a PARAM_SET's value is read as a float whatever its type."""
    out = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"FS_GCS_ACTION", -1)), 0.0)
    assert (out[0].param_type, out[0].param_value) == (d.MAV_PARAM_TYPE_INT32, 1.0)
    raw = struct.unpack("<i", struct.pack("<f", out[0].param_value))[0]
    assert raw != 1  # float-cast, not bytewise
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"FS_GCS_ACTION", 2.0, sent_type)), 0.0)
    assert kinds(out) == ["PARAM_VALUE"] and out[0].param_type == d.MAV_PARAM_TYPE_INT32
    assert out[0].param_value == 2.0 and proto.store["FS_GCS_ACTION"] == 2.0
    out = proto.handle(from_gcs(d.MAVLink_param_set_message(*VEHICLE, b"FS_GCS_ACTION", 2.5, sent_type)), 0.0)
    assert kinds(out) == ["PARAM_VALUE", "STATUSTEXT"] and out[0].param_value == 2.0  # refused, old value
    out = proto.handle(from_gcs(d.MAVLink_param_request_read_message(*VEHICLE, b"WP_RADIUS", -1)), 0.0)
    assert out[0].param_type == d.MAV_PARAM_TYPE_REAL32
