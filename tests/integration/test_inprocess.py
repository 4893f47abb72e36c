"""The in-process lockstep engine (sitl.jobs.inprocess): the in-memory link (fast), the spec and command-line
checks (fast), and one demo3 case with a gust, turbulence and a sensor fault flown on both engines: the
same metrics and a bit-identical truth log (slow)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from autopilot.interface.argtypes import UsageError
from autopilot.interface.link import AutopilotLink, SitlLink, memory_pipes
from sitl.jobs.campaign import SpecError, load_spec

TOKEN = 0x1234_5678_9ABC_DEF1

# laws engage at ~10 s (EKF_SETTLE_S); then turbulence, a gust on AC1 and a gyro bias on AC3, all SITL events
TEMPLATE = """name = "inprocess identity"
duration_s = 22.0
seed = 3

[[event]]
t_s = 12.0
type = "turbulence_on"
level = 0.3

[[event]]
t_s = 14.0
type = "gust"
aircraft = [1]
amplitude_m_s = 1.5
length_m = 6.25
direction = "up"

[[event]]
t_s = 17.0
type = "sensor_bias"
sensor = "gyro"
aircraft = 3
value = [0.004, 0.0, 0.0]
"""

SPEC = """name = "engines"
airframe = "demo3"
template = "template.toml"
metrics = ["max_bank_difference_any_deg", "max_local_airspeed_drop_m_s", "max_cl_over_clmax",
           "max_altitude_hold_error_m"]

[engine]
kind = "inprocess"

[[factor]]
name = "amplitude_m_s"
set = "event.2.amplitude_m_s"
values = [1.5]
"""


def _write(tmp_path, spec=SPEC, template=TEMPLATE):
    (tmp_path / "template.toml").write_text(template)
    p = tmp_path / "spec.toml"
    p.write_text(spec)
    return p


# ------------------------------------------------------------------ the in-memory link
def test_memory_link_carries_frames_and_commands_with_the_link_checks():
    a, b = memory_pipes()
    sitl = SitlLink(token=TOKEN, pipe=a, timeout_s=0.01, max_retries=0)
    ap = AutopilotLink(token=TOKEN, pipe=b)
    assert ap.receive_frame(1.0) is None  # nothing sent: an in-memory end never waits
    hb = sitl.mav.heartbeat_encode(0, 0, 0, 0, 0)
    sitl.send_frame(0, 0, [hb])
    frame = ap.receive_frame(0.0)
    assert frame.frame_no == 0 and frame.complete and [m.get_type() for m in frame.messages["HEARTBEAT"]] == ["HEARTBEAT"]
    ap.send_commands(0, 0, [0.5, -0.25])
    cm = sitl.wait_commands(0)
    assert list(cm.commands[:2]) == [0.5, -0.25] and sitl.stats["commands"] == 1 and sitl.stats["lost"] == 0
    # a frame without the token is refused by the same checks as over UDP
    impostor = SitlLink(token=TOKEN + 2, pipe=a)
    impostor.send_frame(1, 10_000, [])
    assert ap.receive_frame(0.0) is None and ap.stats["forged"] == 1
    # an unanswered frame: LinkTimeout after its resends, not a wait
    sitl.send_frame(2, 20_000, [])
    with pytest.raises(TimeoutError):
        sitl.wait_commands(2)


# ------------------------------------------------------------------ the spec and the command line
def test_spec_engine_kind_is_read_and_checked(tmp_path):
    assert load_spec(_write(tmp_path)).engine == "inprocess"
    assert load_spec(_write(tmp_path, SPEC.replace("[engine]\nkind = \"inprocess\"\n", ""))).engine == "processes"
    with pytest.raises(SpecError, match=r"spec\.toml:8: engine kind 'threads': one of processes, inprocess"):
        load_spec(_write(tmp_path, SPEC.replace('kind = "inprocess"', 'kind = "threads"')))
    with pytest.raises(SpecError, match=r"spec\.toml:7: \[engine\] takes kind"):
        load_spec(_write(tmp_path, SPEC.replace('kind = "inprocess"', 'kind = "inprocess"\nworkers = 2')))


def test_inprocess_engine_refuses_ground_station_commands(tmp_path):
    from sitl.jobs.campaign import run_campaign
    from sitl.jobs.fly import fly

    with_command = TEMPLATE + '\n[[command]]\nt_s = 15.0\ntype = "heading"\nvalue_deg = 10.0\nrelative = true\n'
    with pytest.raises(SpecError, match=r"spec\.toml:8: .*template.toml has 1 \[\[command\]\].*processes engine"):
        load_spec(_write(tmp_path, template=with_command))
    spec = _write(tmp_path, SPEC.replace("[engine]\nkind = \"inprocess\"\n", ""), with_command)
    with pytest.raises(SpecError, match=r"spec\.toml: --engine inprocess: .*\[\[command\]\]"):
        run_campaign(spec, tmp_path / "out", engine="inprocess", progress=False, log=lambda *_: None)
    with pytest.raises(UsageError, match="in-process engine .* ground-station command"):
        fly("hale10", scenario="demo", engine="inprocess", out=str(tmp_path / "run"))


# ------------------------------------------------------------------ identity of the engines
def _differences(a: dict, b: dict) -> list[str]:
    """Names of the truth-log arrays that are not bit-identical (missing keys included)."""
    out = sorted(set(a) ^ set(b))
    for k in sorted(set(a) & set(b)):
        x, y = np.asarray(a[k]), np.asarray(b[k])
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            out.append(k)
    return out


_FLY_BOTH = """
import json, shutil, sys
from pathlib import Path
from sitl.jobs.campaign.case import run_case
from sitl.jobs.campaign.engine import plan
from sitl.jobs.campaign.spec import load_spec

spec_path, out = sys.argv[1], Path(sys.argv[2])
spec = load_spec(spec_path)
(case,) = plan(spec, Path(spec_path).parent / "camp")
run = Path(case["dir"]) / "run"
result = {}
for engine in ("processes", "inprocess"):
    settings = {"report": False, "metrics": spec.metrics, "keep_logs": True, "engine": engine}
    row = run_case(case["dir"], spec.airframe, case["id"], case["factors"], case["flight"], settings)
    row.pop("wall_s")
    shutil.copy(run / "truth.h5", out / f"truth-{engine}.h5")
    result[engine] = {"row": row, "summary": json.loads((run / "summary.json").read_text()),
                      "tlog": (run / "autopilot.tlog").is_file()}
(out / "both.json").write_text(json.dumps(result))
"""


def _fly_both(spec_path):
    """The spec's one case flown on each engine in the same case folder (the truth log records the scenario's
    path), in a fresh interpreter as `mba fly` and a new campaign worker run it (this test process has run
    other tests' code before: see the README's campaign section): per engine its results row, truth log,
    summary and whether an autopilot.tlog was written."""
    import subprocess
    import sys

    from sitl.executive.truthlog import read_truth

    out = Path(spec_path).parent / "both"
    out.mkdir()
    subprocess.run([sys.executable, "-c", _FLY_BOTH, str(spec_path), str(out)], check=True, timeout=600,
                   cwd=Path(__file__).resolve().parents[2])
    result = json.loads((out / "both.json").read_text())
    engines = ("processes", "inprocess")
    rows = {e: result[e]["row"] for e in engines}
    logs = {e: read_truth(out / f"truth-{e}.h5") for e in engines}
    summaries = {e: result[e]["summary"] for e in engines}
    tlog = {e: result[e]["tlog"] for e in engines}
    return load_spec(spec_path), rows, logs, summaries, tlog


@pytest.mark.slow
def test_both_engines_fly_a_case_to_a_bit_identical_truth_log(tmp_path):
    spec, rows, logs, summaries, tlog = _fly_both(_write(tmp_path))
    assert rows["processes"]["error"] is None and rows["inprocess"]["error"] is None, rows
    p, i = logs["processes"], logs["inprocess"]
    # the flight did something: 22 s at 100 Hz, laws engaged, the events applied, the gust felt by AC1
    assert p["t_s"].size == 2200 and summaries["inprocess"]["autopilot"]["engaged"]
    assert summaries["processes"]["engine"] == "processes" and summaries["inprocess"]["engine"] == "inprocess"
    assert tlog == {"processes": True, "inprocess": False}  # the two-process stack really ran, then the other
    assert "armed: estimate ready, laws engaging" in summaries["inprocess"]["statustext"]
    assert np.ptp(i["wind_ned_m_s"][1200:1400, 1]) > 0.0  # turbulence from 12 s
    assert np.ptp(i["wind_ned_m_s"][1400:1500, 0, 2]) > 0.5  # the gust on AC1 at 14 s
    # identical: every array of the truth log, bit for bit, and so every metric and the verdicts
    assert _differences(p, i) == []
    assert all(isinstance(rows["inprocess"].get(k), float) for k in spec.metrics)
    assert rows["processes"] == rows["inprocess"]  # every metric, the departure, the error
    # the comparison sees a difference of one ulp in one command
    nudged = dict(i, commands=i["commands"].copy())
    nudged["commands"][1500, 0] = np.nextafter(nudged["commands"][1500, 0], np.inf)
    assert _differences(p, nudged) == ["commands"]


@pytest.mark.slow
def test_both_engines_fly_a_perturbed_plant_to_the_same_departure(tmp_path):
    """Linear aerodynamics and the CG at 60 % chord on the plant only: demo3 departs before its laws engage
    (the ground-station script of the processes engine never sees it ready: a result, not the row's error).
    (With the FX 63-137 section, linear aerodynamics and 5 % more mass were enough: the two models' trims
    were 7 deg apart; with the SD7037 they agree within 1.1 deg and that plant flies on.)"""
    spec = SPEC.replace("[engine]\nkind = \"inprocess\"\n", "") + \
        '\n[[factor]]\nname = "cg"\nset = "airframe.mass.cg_chord_fraction"\nvalues = [0.6]\n' \
        '\n[[factor]]\nname = "aero"\nset = "aero"\nvalues = ["linear"]\n'
    _, rows, logs, _, _ = _fly_both(_write(tmp_path, spec))
    assert rows["inprocess"]["departed"] and rows["inprocess"]["departure_time_s"] < 10.0, rows["inprocess"]
    assert rows["processes"] == rows["inprocess"] and rows["inprocess"]["error"] is None
    assert _differences(logs["processes"], logs["inprocess"]) == []


@pytest.mark.slow
def test_an_inprocess_campaign_flies_in_a_dask_worker_thread(tmp_path):
    """A Dask worker runs its task in a thread (no signal handlers there): the in-process engine flies."""
    from sitl.jobs.campaign import read_results, run_campaign

    gust = 'duration_s = 15.0\n\n[[event]]\nt_s = 13.0\ntype = "gust"\naircraft = [1]\namplitude_m_s = 1.0\n' \
        'length_m = 6.25\ndirection = "up"\n'
    spec = _write(tmp_path, SPEC.replace('set = "event.2.', 'set = "event.1.'), gust)
    s = run_campaign(spec, tmp_path / "camp", workers=1, progress=False, log=lambda *_: None)
    (row,) = read_results(tmp_path / "camp")
    assert s["flown"] == 1 and row["error"] is None, row["error"]
    assert isinstance(row["max_bank_difference_any_deg"], float) and row["sitl_exit"] == 0
    assert json.loads((Path(row["run_dir"]) / "summary.json").read_text())["engine"] == "inprocess"
