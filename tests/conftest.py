"""Shared set-up of the test rooms: the helper modules of ``tests/helpers`` (flight harness, ground
station, processes, independent references) are importable from every room; and, under pytest-xdist, the
machine's two cores shared so that a test marked ``realtime`` runs alone.

Why: the suite runs on two workers (pyproject.toml's addopts), which suits lockstep flights (a flight's two
processes take turns on one core) but not a flight paced to the wall clock, whose deadlines the other
worker's flight would take. Every test holds a shared lock on ``machine`` while it runs (its fixtures'
set-up included); a ``realtime`` test holds it exclusively. A ``gate`` lock in front keeps a waiting
``realtime`` test from being starved: it takes the gate exclusively, so the other worker's next test waits
at the gate until it has flown. Without xdist (``-n 0``) nothing is locked."""

import fcntl
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))


@contextmanager
def _flock(path: Path, mode: int):
    with open(path, "a") as fh:
        fcntl.flock(fh, mode)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextmanager
def _machine_share(item):
    run = getattr(item.config, "workerinput", {}).get("testrunuid")
    if run is None:  # not an xdist worker
        yield
        return
    base = Path(tempfile.gettempdir()) / f"mba-tests-{run}"
    base.mkdir(exist_ok=True)
    gate, machine = base / "gate.lock", base / "machine.lock"
    if item.get_closest_marker("realtime"):
        with _flock(gate, fcntl.LOCK_EX), _flock(machine, fcntl.LOCK_EX):
            yield
    else:
        with open(machine, "a") as fh:
            with _flock(gate, fcntl.LOCK_SH):
                fcntl.flock(fh, fcntl.LOCK_SH)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    with _machine_share(item):
        yield

