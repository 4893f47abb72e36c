"""The main job end to end: ``mba fly`` starts both processes, flies a scripted scenario over MAVLink,
stops them and writes the run folder (logs, summary, report)."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.slow  # whole flights or processes


def test_mba_fly_writes_a_run_folder_with_a_report(tmp_path):
    scen = tmp_path / "short.toml"
    scen.write_text('name = "short"\nduration_s = 50.0\n\n[[command]]\nt_s = 25.0\ntype = "altitude"\n'
                    'value_m = 4.0\nrelative = true\n')
    out = tmp_path / "run"
    # the committed law under another name, to see that --controller reaches the autopilot
    ctl = tmp_path / "law_under_test.npz"
    shutil.copyfile(Path(__file__).parents[2] / "params" / "controllers" / "hale10.npz", ctl)
    r = subprocess.run([sys.executable, "-m", "sitl", "fly", "--airframe", "hale10", "--scenario", str(scen),
                        "--out", str(out), "--controller", str(ctl), "--json"], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["script_error"] is None and summary["sitl_exit"] == 0
    assert json.loads((out / "summary.json").read_text())["scenario"] == "short"
    flown = json.loads((out / "gcs.json").read_text())
    assert [c["type"] for c in flown] == ["altitude"] and 25.0 <= flown[0]["t_sent_s"] < 30.0
    for name in ("truth.h5", "autopilot.tlog", "report.md", "report.html", "altitude.png", "pitch.png",
                 "bank.png", "sitl.log", "autopilot.log"):
        assert (out / name).is_file(), name
    assert "altitude.png" in (out / "report.md").read_text()
    assert "controller law_under_test.npz" in (out / "autopilot.log").read_text()
    loop = summary["autopilot"]["loop"]
    assert loop["loops"] == 5000 and loop["overruns"] == 0  # lockstep: one loop per 10 ms frame
    m = summary["metrics"]
    assert math.isfinite(m["max_yaw_rate_deg_s"]) and m["max_yaw_rate_deg_s"] < 0.64
    # the ground-station log reads with pymavlink (common messages with its default dialect)
    log = mavutil.mavlink_connection(str(out / "autopilot.tlog"))
    kinds = set()
    while (msg := log.recv_match()) is not None:
        kinds.add(msg.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "COMMAND_ACK"} <= kinds
    # the local stall margin: truth in the log and the report, the autopilot's estimate in its telemetry
    assert "stall_margin.png" in (out / "report.md").read_text() and (out / "stall_margin.png").is_file()
    assert 0.0 < m["max_cl_over_clmax"] < 2.0 and 1 <= m["max_cl_over_clmax_aircraft"] <= 10
    _estimate_follows_the_truth_mean_cl(out)


def _tlog_messages(path, kind):
    """Messages ``kind`` of a tlog (8-byte time stamp + MAVLink 2 packet per record) in the project dialect."""
    from autopilot.interface.mavlink import dialect

    mav = dialect.MAVLink(None)
    data, i, out = Path(path).read_bytes(), 0, []
    while i + 8 + 12 <= len(data):
        p = data[i + 8:]
        n = 12 + p[1] + (13 if p[2] & 1 else 0)
        msg = mav.parse_char(bytearray(p[:n])) if p[0] == 0xFD else None
        if msg is not None and msg.get_type() == kind:
            out.append(msg)
        i += 8 + n
    return out


def _estimate_follows_the_truth_mean_cl(out):
    """MBA_FORMATION_SHAPE.stall_margin (accelerometer, pitot, baro of every aircraft) against the truth's
    lift / (q S) / c_l,max of every aircraft at the same time, in cruise before the altitude command
    (10-25 s): within 6 % (4 % seen on AC2: the estimate is low-passed over 0.5 s, the truth is not, and the
    outer aircraft move on their joints)."""
    import numpy as np

    from autopilot.interface import frames as fr

    from sitl.models import multibody as mb
    from autopilot.interface.airframe import load_airframe
    from autopilot.interface.atmosphere import density_kg_m3
    from sitl.plant import FlightModel

    af = load_airframe("hale10")
    shapes = [m for m in _tlog_messages(out / "autopilot.tlog", "MBA_FORMATION_SHAPE") if 10.0 <= m.time_usec / 1e6 <= 25.0]
    assert len(shapes) > 20
    from sitl.executive.truthlog import read_truth

    z = read_truth(out / "truth.h5")
    t, q, force, v = z["t_s"], z["q"], z["force_body_n"], z["airspeed_m_s"]
    formation = FlightModel(af).formation
    S = af.wing.span_m * af.wing.chord_m
    rel = []
    for msg in shapes:
        i = int(np.argmin(np.abs(t - msg.time_usec / 1e6)))
        C = mb.body_attitudes(formation, q[i])
        aero_z = force[i, :, 2] - af.mass.mass_kg * fr.G0_M_S2 * C[:, 2, 2]
        cl = -aero_z / (0.5 * density_kg_m3(af.design_point.altitude_m - q[i, 2]) * v[i] ** 2 * S)
        rel.append(np.asarray(msg.stall_margin[:af.n]) / (cl / af.airfoil.polar().cl_max) - 1.0)
    rel = np.abs(rel)
    assert np.all(np.isfinite(rel)) and rel.max() < 0.06, rel.max(axis=0)
