"""The streamed truth log (issue 16, item 6): constant writer memory, the same arrays as the in-memory log,
readable while written, and all but the last chunk kept after a kill -9."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from sitl.analysis.trim import trim
from sitl.executive.simulator import Simulator
from sitl.executive.truthlog import ROW_KEYS, TruthLog, read_departure, read_truth

from processes import stop

AF = load_airframe("demo3")
CHUNK = 40


@pytest.fixture(scope="module")
def flown():
    """A short open-loop demo3 flight: (simulator, truths, commands) of 130 steps."""
    sim = Simulator(AF, seed=3)
    controls = trim(AF, sim.model).controls
    truths, commands = [], []
    for i in range(130):
        c = controls.copy()
        c[2] += 0.01 * np.sin(i / 10.0)  # something that moves
        truths.append(sim.truth)
        commands.append(c)
        sim.step(c)
    return sim, truths, commands


def _write(sim, truths, commands, path, chunk=CHUNK):
    log = TruthLog(sim, path, chunk_rows=chunk)
    for t, c in zip(truths, commands):
        log.record(t, c)
    return log


def test_writer_memory_does_not_grow_with_length(flown, tmp_path):
    sim, truths, commands = flown
    log = TruthLog(sim, tmp_path / "t.h5", chunk_rows=CHUNK)
    sizes = []
    for i in range(12 * CHUNK):
        t = truths[i % len(truths)]
        log.record(t, commands[i % len(commands)])
        if i + 1 in (CHUNK // 2, 3 * CHUNK + 1, 12 * CHUNK - 1):
            sizes.append(log.buffered_bytes)
    memory = TruthLog(sim)
    for t, c in zip(truths, commands):
        memory.record(t, c)
    log.close()
    assert sizes[0] == sizes[1] == sizes[2] > 0, sizes  # a fixed chunk buffer, at 20, 121 and 479 rows
    assert memory.buffered_bytes > 3 * sizes[0]  # the in-memory log holds every row (130 rows here)
    assert read_truth(tmp_path / "t.h5")["t_s"].shape == (12 * CHUNK,)


@pytest.mark.parametrize("suffix", [".h5", ".npz"])
def test_streamed_log_equals_the_in_memory_arrays(flown, tmp_path, suffix):
    sim, truths, commands = flown
    path = tmp_path / f"truth{suffix}"
    log = _write(sim, truths, commands, path)
    log.departure = {"t_s": 1.3, "reason": "joint_stop", "joint": "AC1-AC2 roll", "text": "x"}
    log.close()
    memory = TruthLog(sim)
    for t, c in zip(truths, commands):
        memory.record(t, c)
    memory.departure = log.departure
    want, got = memory.arrays(), read_truth(path)
    assert set(got) == set(want)
    for k, v in want.items():
        assert got[k].shape == v.shape and got[k].dtype.kind == v.dtype.kind, k
        assert np.array_equal(got[k], v), k
    assert read_departure(path) == log.departure
    assert not (tmp_path / "truth.npz.partial.h5").exists()


def test_a_file_is_readable_while_written(flown, tmp_path):
    sim, truths, commands = flown
    path = tmp_path / "live.h5"
    log = _write(sim, truths[:3 * CHUNK + 7], commands[:3 * CHUNK + 7], path)  # 3 chunks flushed, 7 rows buffered
    reader = textwrap.dedent(f"""
        import json, numpy as np
        from sitl.executive.truthlog import read_truth
        z = read_truth({str(path)!r})
        print(json.dumps([int(z["t_s"].shape[0]), float(z["t_s"][-1]), json.loads(str(z["config_json"]))["airframe"]]))
    """)
    r = subprocess.run([sys.executable, "-c", reader], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows, t_last, name = eval(r.stdout.strip().splitlines()[-1])
    assert (rows, name) == (3 * CHUNK, "demo3") and t_last == truths[3 * CHUNK - 1].t_s
    log.close()
    assert read_truth(path)["t_s"].shape == (3 * CHUNK + 7,)


@pytest.mark.slow
def test_kill_9_keeps_every_flushed_chunk(tmp_path):
    path = tmp_path / "killed.h5"
    writer = textwrap.dedent(f"""
        import sys
        from autopilot.interface.airframe import load_airframe
        from sitl.analysis.trim import trim
        from sitl.executive.simulator import Simulator
        from sitl.executive.truthlog import TruthLog
        af = load_airframe("demo3")
        sim = Simulator(af, seed=3)
        c = trim(af, sim.model).controls
        log = TruthLog(sim, {str(path)!r}, chunk_rows={CHUNK})
        for i in range(10 * {CHUNK}):
            log.record(sim.truth, c)
            sim.step(c)
            if log.rows_written and log._filled == 0:
                print(log.rows_written, flush=True)
        sys.stdin.read()  # hold the file open, mid-chunk, until killed
    """)
    proc = subprocess.Popen([sys.executable, "-c", writer], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        seen = 0
        deadline = time.monotonic() + 120.0
        while seen < 3 * CHUNK and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            seen = int(line)
        assert seen >= 3 * CHUNK, proc.stderr.read() if proc.poll() is not None else "no chunk flushed"
        proc.kill()  # SIGKILL by PID: no close, no atexit
        proc.wait(timeout=10)
    finally:
        stop(proc)
    z = read_truth(path)
    k = z["t_s"].shape[0]
    assert k >= seen and k % CHUNK == 0  # every flushed chunk; only the buffered rows are lost
    assert np.all(np.diff(z["t_s"]) > 0) and np.isfinite(z["q"]).all()
    assert read_departure(path) is None
