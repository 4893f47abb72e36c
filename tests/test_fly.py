"""The main job end to end: ``mba fly`` starts both processes, flies a scripted scenario over MAVLink,
stops them and writes the run folder (logs, summary, report)."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

from pymavlink import mavutil


def test_mba_fly_writes_a_run_folder_with_a_report(tmp_path):
    scen = tmp_path / "short.toml"
    scen.write_text('name = "short"\nduration_s = 50.0\n\n[[command]]\nt_s = 25.0\ntype = "altitude"\n'
                    'value_m = 4.0\nrelative = true\n')
    out = tmp_path / "run"
    # the committed law under another name, to see that --controller reaches the autopilot
    ctl = tmp_path / "law_under_test.npz"
    shutil.copyfile(Path(__file__).parents[1] / "params" / "controllers" / "hale10.npz", ctl)
    r = subprocess.run([sys.executable, "-m", "sitl", "fly", "--airframe", "hale10", "--scenario", str(scen),
                        "--out", str(out), "--controller", str(ctl), "--json"], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["script_error"] is None and summary["sitl_exit"] == 0
    assert json.loads((out / "summary.json").read_text())["scenario"] == "short"
    flown = json.loads((out / "gcs.json").read_text())
    assert [c["type"] for c in flown] == ["altitude"] and 25.0 <= flown[0]["t_sent_s"] < 30.0
    for name in ("truth.npz", "autopilot.tlog", "report.md", "report.html", "altitude.png", "pitch.png",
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
