"""Throughput of the two flight engines (``mba fly --engine processes | inprocess``) on one case.

``python tools/engine_throughput.py [--airframe demo3] [--scenario S2] [--duration 30] [--seed 3] [--repeat 2]
[--out DIR]`` flies the case ``--repeat`` times on each engine, one flight at a time, alternating the engines
(a shared machine's load falls on both alike), without the report; a fixed seed makes every flight the same.
It prints each flight's wall time (s, start-up included) and one JSON line: per engine the wall times, their
mean, flights per minute and the real-time factor (simulated s per wall s), and the ratio of the means.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ENGINES = ("processes", "inprocess")


def measure(airframe: str, scenario: str, duration_s: float, seed: int, repeat: int, out: Path, log=print) -> dict:
    """Wall time (s) of every flight per engine, and the statistics above."""
    from sitl.jobs.fly import fly, scenarios_dir

    own = scenarios_dir() / airframe / f"{scenario}.toml"  # demo3's S2 is params/scenarios/demo3/S2.toml
    scenario = str(own) if own.is_file() else scenario
    walls: dict[str, list[float]] = {e: [] for e in ENGINES}
    for k in range(repeat):
        for engine in ENGINES:
            t0 = time.monotonic()
            s = fly(airframe, scenario=scenario, duration_s=duration_s, seed=seed, engine=engine, report=False,
                    out=str(out / f"{engine}-{k}"), log=lambda *_: None)
            walls[engine].append(time.monotonic() - t0)
            log(f"{engine} {k + 1}/{repeat}: {walls[engine][-1]:.1f} s wall"
                + (f" (departed at {s['departure_time_s']:g} s)" if s["departed"] else ""))
    res: dict = {"airframe": airframe, "scenario": scenario, "duration_s": duration_s, "seed": seed}
    for e, w in walls.items():
        m = statistics.mean(w)
        res[e] = {"wall_s": [round(x, 2) for x in w], "mean_s": round(m, 2), "flights_per_min": round(60.0 / m, 2),
                  "realtime_factor": round(duration_s / m, 3)}
    res["processes_over_inprocess"] = round(res["processes"]["mean_s"] / res["inprocess"]["mean_s"], 2)
    return res


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--airframe", default="demo3")
    p.add_argument("--scenario", default="S2", help="a name of params/scenarios/AIRFRAME or params/scenarios, "
                   "or a scenario TOML file")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds per flight")
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--repeat", type=int, default=2, help="flights per engine")
    p.add_argument("--out", help="folder for the run folders (default a temporary one, removed)")
    a = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="mba-throughput-") as tmp:
        res = measure(a.airframe, a.scenario, a.duration, a.seed, a.repeat, Path(a.out or tmp),
                      log=lambda s: print(s, file=sys.stderr, flush=True))
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
