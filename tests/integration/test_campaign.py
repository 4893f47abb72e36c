"""mba campaign: the spec, the cases and their keys, the report's statistics (fast); a real Dask
scheduler and two workers flying a small demo3 campaign, one worker killed mid-way (slow)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest

from sitl.jobs.campaign import SpecError, case_id, expand_cases, judge, load_spec, materialise, toml_dumps
from sitl.jobs.campaign.report import probability_table, wilson

SPEC = """name = "t"
airframe = "demo3"
template = "S2"
duration_s = 12.0
metrics = ["max_bank_difference_any_deg"]

[sampling]
draws = 3
seed = 7

[[factor]]
name = "amplitude_m_s"
set = "event.1.amplitude_m_s"
values = [0.1, 0.2]

[[factor]]
name = "seed"
set = "seed"
uniform_int = [0, 1000]

[[criterion]]
metric = "max_bank_difference_any_deg"
le = 6.0
"""


def _spec(tmp_path, text=SPEC, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_cases_are_the_grid_times_the_draws_and_reproducible(tmp_path):
    spec = load_spec(_spec(tmp_path))
    a, b = expand_cases(spec), expand_cases(load_spec(_spec(tmp_path)))
    assert len(a) == 2 * 3
    assert [c["factors"] for c in a] == [c["factors"] for c in b]
    assert sorted({c["factors"]["amplitude_m_s"] for c in a}) == [0.1, 0.2]
    assert all(0 <= c["factors"]["seed"] <= 1000 for c in a)
    f = materialise(spec, a[0]["factors"])
    assert f["scenario"]["event"][0]["amplitude_m_s"] == a[0]["factors"]["amplitude_m_s"]
    assert f["seed"] == a[0]["factors"]["seed"] and f["scenario"]["duration_s"] == 12.0


def test_case_id_follows_the_flight_not_the_order(tmp_path):
    spec = load_spec(_spec(tmp_path))
    f = materialise(spec, {"amplitude_m_s": 0.1, "seed": 3})
    g = materialise(spec, {"amplitude_m_s": 0.1, "seed": 3})
    assert case_id(spec, f) == case_id(spec, g)
    assert case_id(spec, f) != case_id(spec, materialise(spec, {"amplitude_m_s": 0.1, "seed": 4}))
    assert case_id(spec, f) != case_id(spec, materialise(spec, {"amplitude_m_s": 0.2, "seed": 3}))


@pytest.mark.parametrize("bad, line, words", [
    ('speed = 3\n', 1, "unknown key 'speed'"),
    ('[[factor]]\nname = "x"\nset = "event.9.amplitude_m_s"\nvalues = [1]\n', 1, "no event 9"),
    ('[[factor]]\nname = "x"\nset = "gravity"\nvalues = [1]\n', 1, "is not event.N.KEY"),
    ('[[factor]]\nname = "x"\nset = "seed"\nvalues = [1]\nuniform = [0, 1]\n', 1, "exactly one of"),
    ('[[factor]]\nname = "x"\nset = "seed"\nuniform = [5, 1]\n', 1, "lower bound 5 above upper 1"),
    ('[[criterion]]\nmetric = "m"\nbelow = 3\n', 1, "exactly one of"),
])
def test_a_bad_spec_names_the_file_and_line(tmp_path, bad, line, words):
    base = 'airframe = "demo3"\ntemplate = "S2"\n'
    p = _spec(tmp_path, base + bad)
    with pytest.raises(SpecError) as e:
        load_spec(p)
    assert f"{p}:{line + 2}:" in str(e.value) and words in str(e.value)


def test_missing_template_and_airframe_are_refused(tmp_path):
    with pytest.raises(SpecError, match="template scenario 'S99' not found"):
        load_spec(_spec(tmp_path, 'airframe = "demo3"\ntemplate = "S99"\n'))
    with pytest.raises(SpecError, match="airframe 'nope'"):
        load_spec(_spec(tmp_path, 'airframe = "nope"\ntemplate = "S2"\n'))


def test_toml_round_trip_of_a_scenario(tmp_path):
    spec = load_spec(_spec(tmp_path))
    scen = materialise(spec, {"amplitude_m_s": 0.2, "seed": 5})["scenario"] | {"wind": {"east_m_s": 1.5}}
    assert tomllib.loads(toml_dumps(scen)) == scen
    with pytest.raises(ValueError):
        toml_dumps({"x": math.nan})


def test_wilson_interval_closed_form():
    # k = 0: the upper bound is z^2 / (n + z^2) (the centre equals the half width)
    p, lo, hi = wilson(0, 5)
    assert p == 0.0 and lo == 0.0 and hi == pytest.approx(1.96 ** 2 / (5 + 1.96 ** 2), rel=1e-12)
    # symmetric about 1/2 for k = n/2, and k and n - k mirror each other
    p, lo, hi = wilson(10, 20)
    assert lo + hi == pytest.approx(1.0) and p == 0.5
    assert wilson(3, 10)[1] == pytest.approx(1.0 - wilson(7, 10)[2])
    assert all(math.isnan(x) for x in wilson(0, 0))


def test_probabilities_count_the_groups(tmp_path):
    spec = load_spec(_spec(tmp_path))
    rows = [judge({"case_id": str(i), "amplitude_m_s": a, "seed": i, "max_bank_difference_any_deg": b,
                   "departed": b > 90, "error": None}, spec)
            for i, (a, b) in enumerate([(0.1, 1.0), (0.1, 7.0), (0.2, 8.0), (0.2, 120.0), (0.2, 2.0)])]
    assert [r["passed"] for r in rows] == [True, False, False, False, True]
    t = probability_table(rows, "amplitude_m_s", None, lambda r: not r["passed"])
    assert [(x["amplitude_m_s"], x["n"], x["k"]) for x in t] == [(0.1, 2, 1), (0.2, 3, 2)]
    dep = probability_table(rows, "amplitude_m_s", None, lambda r: r["departed"])
    assert [x["k"] for x in dep] == [0, 1]
    # list-valued factors (a gust's aircraft) are grouped like the parquet column holds them
    rows2 = [judge({"case_id": str(i), "aircraft": [k], "amplitude_m_s": 1.0, "max_bank_difference_any_deg": 1.0,
                    "error": None}, spec) for i, k in enumerate([1, 2, 2])]
    t2 = probability_table(rows2, "amplitude_m_s", "aircraft", lambda r: not r["passed"])
    assert sorted((x["by"], x["n"]) for x in t2) == [("[1]", 1), ("[2]", 2)]
    # a row that errored fails even if its metrics pass
    assert judge({"case_id": "e", "max_bank_difference_any_deg": 0.0, "error": "boom"}, spec)["passed"] is False


def _descendants(pid: int) -> list[int]:
    import psutil

    try:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _kill(pids):
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.slow
def test_campaign_on_a_real_scheduler_survives_a_killed_worker(tmp_path):
    from tests.helpers.processes import stop

    from sitl.jobs.campaign import read_results, run_campaign

    spec = _spec(tmp_path, SPEC.replace("draws = 3", "draws = 2"))
    import socket

    with socket.socket() as s:  # a free TCP port of 127.0.0.1 for the scheduler
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    sched = subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                                 "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}"],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for i in range(2)]
    out = tmp_path / "camp"
    result: dict = {}
    killed: list[int] = []
    try:
        t = threading.Thread(target=lambda: result.update(run_campaign(
            spec, out, scheduler=f"tcp://127.0.0.1:{port}", progress=False, log=lambda *_: None)), daemon=True)
        t.start()
        # kill worker 0 (and the flight it is flying) once it runs a flight: a SITL among its descendants
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline and not killed:
            kids = _descendants(workers[0].pid)
            import psutil

            if any("sitl" in " ".join(psutil.Process(k).cmdline()) for k in kids if psutil.pid_exists(k)):
                killed = [workers[0].pid] + kids
                _kill(killed)
            time.sleep(0.2)
        assert killed, "worker 0 never flew a case"
        t.join(timeout=600.0)
        assert not t.is_alive(), "the campaign did not finish"
        rows = read_results(out)
        assert len(rows) == 4 and result["cases"] == 4
        assert all(r["error"] is None for r in rows), [r["error"] for r in rows]
        assert all(isinstance(r["max_bank_difference_any_deg"], float) for r in rows)
        assert "95 % interval" in (out / "report.md").read_text()
        # resume: nothing left to fly, the same rows
        again = run_campaign(spec, out, scheduler=f"tcp://127.0.0.1:{port}", resume=True, progress=False,
                             log=lambda *_: None)
        assert again["flown"] == 0 and again["skipped"] == 4
        assert sorted(r["case_id"] for r in read_results(out)) == sorted(r["case_id"] for r in rows)
    finally:
        for w in workers:
            _kill(_descendants(w.pid))
            stop(w)
        stop(sched)
