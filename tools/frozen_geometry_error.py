"""Error of the frozen-geometry vortex lattice against full re-assembly at displaced joints.

Usage: python tools/frozen_geometry_error.py [--airframe hale10] [--json]

Cases at the design point (trim alpha, trim controls), joint angles of +-a with alternating signs
along each half of the chain, so that every aircraft's attitude differs from the main aircraft's by 0
or a: 'roll' (relative roll only), 'pitch' (relative pitch only), 'both'. Prints the largest per-aircraft
force and moment difference relative to the largest aircraft load, and the largest strip c_l difference.
"""

from __future__ import annotations

import argparse
import json
import math

from autopilot.interface.airframe import load_airframe
from sitl.analysis.trim import trim
from sitl.plant import FlightModel


def cases(af, model, t, angles_deg=(5.0, 10.0)):
    f = model.formation
    rows = []
    for a_deg in angles_deg:
        a = math.radians(a_deg)
        for kind in ("roll", "pitch", "both"):
            q = t.q.copy()
            for k in range(af.n):
                if k == f.root:
                    continue
                s = f.slot[k]
                sign = 1.0 if abs(k - f.root) % 2 else -1.0
                if kind in ("roll", "both"):
                    q[7 + s] = sign * a
                if kind in ("pitch", "both"):
                    q[8 + s] = sign * a
            err = model.aero.frozen_geometry_error(q, t.u, t.controls, t.rho_kg_m3)
            rows.append({"joint_angle_deg": a_deg, "case": kind, "force_rel": round(err["force"], 5),
                         "moment_rel": round(err["moment"], 5), "strip_cl_abs": round(err["strip_cl"], 5)})
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--airframe", default="hale10")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    af = load_airframe(args.airframe)
    model = FlightModel(af)
    rows = cases(af, model, trim(af, model))
    if args.json:
        print(json.dumps(rows))
        return
    print(f"frozen-geometry error, {af.name} ({model.aero.n_panels} panels)")
    print(f"{'angle_deg':>9} {'case':>6} {'force_rel':>10} {'moment_rel':>11} {'strip_cl_abs':>13}")
    for r in rows:
        print(f"{r['joint_angle_deg']:>9.1f} {r['case']:>6} {r['force_rel']:>10.5f} {r['moment_rel']:>11.5f} "
              f"{r['strip_cl_abs']:>13.5f}")


if __name__ == "__main__":
    main()
