"""Tests of the ground-station telemetry log (autopilot/gcs/tlog.py): written by us, read by pymavlink."""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys

import pytest

from autopilot.gcs.endpoints import GcsLinks
from autopilot.gcs.signing import Signing
from autopilot.gcs.tlog import TlogWriter
from autopilot.interface.mavlink import dialect

from gcs_fuzz import GroundStation, poll_until

mavutil = pytest.importorskip("pymavlink.mavutil")


@pytest.fixture
def reader(monkeypatch):
    """mavutil log readers, with the process-wide state mavutil changes (MAVLINK20, dialect) restored."""
    import pymavlink.dialects.v20 as v20

    monkeypatch.setitem(sys.modules, "pymavlink.dialects.v20.mba_project", dialect)
    monkeypatch.setattr(v20, "mba_project", dialect, raising=False)
    had_v2, previous = "MAVLINK20" in os.environ, mavutil.current_dialect
    opened = []

    def open_log(path, project_dialect: bool):
        if project_dialect:
            os.environ["MAVLINK20"] = "1"
            conn = mavutil.mavlink_connection(str(path), dialect="mba_project")
        else:
            conn = mavutil.mavlink_connection(str(path))  # pymavlink's default dialect (ardupilotmega)
        opened.append(conn)
        return conn

    yield open_log
    for conn in opened:
        conn.close()
    if not had_v2:
        os.environ.pop("MAVLINK20", None)
    mavutil.set_dialect(previous)


def _messages(conn) -> list:
    out = []
    while (m := conn.recv_match()) is not None:
        out.append(m)
    return out


def _mav():
    return dialect.MAVLink(None, srcSystem=1, srcComponent=1)


def test_records_are_big_endian_microseconds_then_the_packet(tmp_path):
    path = tmp_path / "a.tlog"
    packet = dialect.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(_mav())
    with TlogWriter(path) as tlog:
        tlog.write(packet, t_unix_s=1_700_000_000.25)
    data = path.read_bytes()
    assert data == struct.pack(">Q", 1_700_000_000_250_000) + packet
    assert (tlog.packets, tlog.bytes, tlog.closed) == (1, len(data), True)
    tlog.write(packet)  # after close: ignored, never raises
    tlog.close()


def test_pymavlink_reads_it_with_default_and_project_dialects(tmp_path, reader):
    path = tmp_path / "flight.tlog"
    mav = _mav()
    t0 = 1_750_000_000.0
    with TlogWriter(path) as tlog:
        for k in range(20):
            tlog.write(dialect.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(mav), t0 + k)
            mav.seq += 1
            tlog.write(dialect.MAVLink_mba_loop_timing_message(
                k, k, 0, 10000, 10500, 10400, 2000, 3000, 2900).pack(mav), t0 + k + 0.5)
            mav.seq += 1
    common = _messages(reader(path, project_dialect=False))
    heartbeats = [m for m in common if m.get_type() == "HEARTBEAT"]
    assert len(heartbeats) == 20
    assert [m._timestamp for m in heartbeats] == pytest.approx([t0 + k for k in range(20)])
    assert all(m.autopilot == 3 and m.get_srcSystem() == 1 for m in heartbeats)
    project = _messages(reader(path, project_dialect=True))
    assert [m.get_type() for m in project] == ["HEARTBEAT", "MBA_LOOP_TIMING"] * 20
    assert [m._timestamp for m in project][1::2] == pytest.approx([t0 + k + 0.5 for k in range(20)])


def test_links_log_both_directions(tmp_path, reader):
    path = tmp_path / "links.tlog"
    with GroundStation(sysid=255) as gcs, \
            GcsLinks([f"udpout:127.0.0.1:{gcs.address[1]}", "udpin:127.0.0.1:0"], src_system=9,
                     tlog=TlogWriter(path)) as links:
        links.send(dialect.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))  # one record, one peer
        (_, addr), = gcs.receive(1)
        gcs.send(gcs.heartbeat(), addr)
        gcs.send_raw(b"garbage is not logged", addr)
        assert len(poll_until(links, 1)) == 1
        gcs.send(gcs.heartbeat(), links.address(1))
        assert len(poll_until(links, 1)) == 1
        links.send(dialect.MAVLink_system_time_message(5, 6))  # one record per endpoint with peers: 2
    got = _messages(reader(path, project_dialect=True))
    assert [(m.get_type(), m.get_srcSystem()) for m in got] == [
        ("HEARTBEAT", 9), ("HEARTBEAT", 255), ("HEARTBEAT", 255), ("SYSTEM_TIME", 9), ("SYSTEM_TIME", 9)]
    assert all(m.get_type() != "BAD_DATA" for m in got)


def test_signed_packets_are_logged_whole(tmp_path, reader):
    path = tmp_path / "signed.tlog"
    key = bytes(range(32))
    with GroundStation(key=key) as gcs, \
            GcsLinks([f"udpout:127.0.0.1:{gcs.address[1]}"], signing=Signing(key), tlog=TlogWriter(path)) as links:
        links.send(dialect.MAVLink_system_time_message(5, 6))
        (m, _), = gcs.receive(1)
        assert m.get_signed()
    data = path.read_bytes()
    assert data[8:] == bytes(m.get_msgbuf())  # signature block included
    got = _messages(reader(path, project_dialect=True))
    assert [x.get_type() for x in got] == ["SYSTEM_TIME"]


def test_flush_interval_and_append(tmp_path):
    path = tmp_path / "b.tlog"
    now = [100.0]
    packet = dialect.MAVLink_system_time_message(1, 2).pack(_mav())
    tlog = TlogWriter(path, flush_interval_s=1.0, clock=lambda: now[0])
    tlog.write(packet)
    assert path.stat().st_size == 0  # buffered
    now[0] += 1.0
    tlog.write(packet)
    assert path.stat().st_size == 2 * (8 + len(packet))  # flushed on the write after the interval
    tlog.close()
    with TlogWriter(path) as again:  # a restart appends
        again.write(packet)
    assert path.stat().st_size == 3 * (8 + len(packet))
    with pytest.raises(ValueError):
        TlogWriter(path, flush_interval_s=-1)


def test_mavlogdump_reads_it(tmp_path):
    script = shutil.which("mavlogdump.py", path=os.path.dirname(sys.executable)) or shutil.which("mavlogdump.py")
    if script is None:
        pytest.skip("mavlogdump.py not installed")
    path = tmp_path / "dump.tlog"
    mav = _mav()
    with TlogWriter(path) as tlog:
        for k in range(3):
            tlog.write(dialect.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(mav), 1_750_000_000.0 + k)
            mav.seq += 1
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    out = subprocess.run([sys.executable, script, "--types", "HEARTBEAT", str(path)], capture_output=True,
                         text=True, timeout=60, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("HEARTBEAT") == 3 and "autopilot : 3" in out.stdout
