"""The flight code's warm-up (autopilot.warmup): after it, a flight on the SITL's own sensor messages compiles
nothing more, so a real-time loop does not pay the numba compilation (or cache loading) after its clock starts.

Each case runs in a fresh interpreter (a numba dispatcher keeps its compiled signatures for the life of the
process): it counts the compiled signatures of every numba kernel the autopilot's modules define, warms up
(or not), counts again, then flies a FlightCode for 12 s of demo3 on the plant's sensor messages (wire format,
decoded by the HAL) under a guidance demand and counts a third time. Without the warm-up that flight compiles
kernels (the check can fail); with it, none.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r'''
import importlib, json, pkgutil, sys
from numba.core.registry import CPUDispatcher
import autopilot
from autopilot.flight import FlightCode
from autopilot.hal import decode
from autopilot.interface.airframe import load_airframe
from autopilot.interface.mavlink import dialect
from autopilot.messages import Demand
from autopilot.params import ParamStore
from autopilot.warmup import warm_up
from sitl.executive.process import sensor_messages
from sitl.executive.simulator import Simulator

def kernels():
    out = {}
    for m in pkgutil.walk_packages(autopilot.__path__, "autopilot."):
        if m.name.endswith(("__main__", "process")):
            continue
        mod = importlib.import_module(m.name)
        for k, v in vars(mod).items():
            if isinstance(v, CPUDispatcher) and v.__module__ == mod.__name__:
                out[f"{mod.__name__}.{k}"] = len(v.signatures)
    return out

af = load_airframe("demo3")
before = kernels()
engaged = None
if sys.argv[1] == "warm":
    _, engaged = warm_up(af)
warm = kernels()
sim = Simulator(af, seed=3)
p = ParamStore.for_airframe(af.name)
p.set("EKF_SETTLE_S", 1.0)
fc = FlightCode(af, p)
tx, rx = dialect.MAVLink(None, srcSystem=1, srcComponent=158), dialect.MAVLink(None, srcSystem=1, srcComponent=1)
demand = Demand("guidance", af.design_point.altitude_m, 0.0, af.design_point.airspeed_m_s)
for _ in range(1200):
    wire = b"".join(msg.pack(tx) for msg in sensor_messages(tx, sim, sim.sample_sensors()))
    fc.push([s for msg in rx.parse_buffer(wire) or [] for s in decode(msg, af.n)])
    sim.step(fc.step(sim.t_s, demand))
after = kernels()
print(json.dumps({"engaged_warm": engaged, "engaged_flight": fc.engaged, "by_warmup": sum(warm.values()) - sum(before.values()),
                  "new_in_flight": {k: after[k] - warm.get(k, 0) for k in after if after[k] != warm.get(k, 0)}}))
'''


def _run(mode: str) -> dict:
    r = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_after_the_warm_up_a_flight_compiles_no_kernel():
    cold = _run("cold")
    assert cold["engaged_flight"] and cold["new_in_flight"], cold  # without it the flight compiles: the check bites
    warm = _run("warm")
    assert warm["engaged_warm"] and warm["engaged_flight"], warm
    assert warm["by_warmup"] > 0 and warm["new_in_flight"] == {}, warm
