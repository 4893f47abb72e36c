"""What a flight process imports: the SITL and the autopilot processes (``mba sitl``, ``mba autopilot``) start
in every lockstep test, campaign case and ground-station session, so libraries they do not fly with stay
out of them: python-control, scipy.signal / stats / interpolate / optimize and matplotlib cost a process
2-5 s of start-up (``python -X importtime -m sitl autopilot --help``), which a test suite of some hundred
flights pays in minutes. Checked in a fresh interpreter, through the command line's parser and a flight
code and simulator of each shipped airframe stepped once."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("control", "scipy.signal", "scipy.stats", "scipy.interpolate", "scipy.optimize", "matplotlib", "h5py",
         "pyarrow", "dask", "jsbsim")

PROBE = f"""
import json, sys
from sitl.jobs.cli import build_parser
build_parser("autopilot"), build_parser("sitl")
import autopilot.process, sitl.executive.process
from autopilot.interface.airframe import load_airframe
from autopilot.flight import FlightCode
from sitl.executive.simulator import Simulator
for name in ("demo3", "hale10"):
    af = load_airframe(name)
    fc, sim = FlightCode(af), Simulator(af, seed=1)
    sim.step(fc.commands)
print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))
"""


def test_the_flight_processes_import_no_design_or_plotting_library():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == [], f"a flight process imports {loaded}"


def test_the_probe_sees_an_import():
    """The probe's method can fail: the design pipeline does import python-control."""
    out = subprocess.run([sys.executable, "-c", "import sys, sitl.design.pipeline; print('control' in sys.modules)"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "True"
