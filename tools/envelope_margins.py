"""Robustness of a committed inner-loop law over re-trimmed operating points and perturbed airframes.

    python tools/envelope_margins.py [--airframe hale10] [--controller FILE] [--aero polar|linear]
                                     [--workers N | --scheduler tcp://HOST:PORT] [--json]

(The computation is sitl.design.envelope, which `mba design --envelope` runs as a stage of the design.)

For every case the airframe is perturbed (design airspeed +-1.198 m/s, altitude +-1 km, mass +-5 %,
CG +-2 % chord), re-trimmed and re-linearised, or its control effectiveness scaled (the B columns of
every surface and the thrust, x0.8 and x1.2, the same trim), and the committed discrete law is closed
around it exactly as the design analyses it (`sitl.design.margins.loop_margins`: actuators, ZOH at the
law's rate; the nominal normalisation). Reported per case: the closed loop's spectral radius (stable if
< 1), the simultaneous disk margins at the plant input and output, and the nu-gap (Vinnicombe) between
the nominal normalised plant and the case's, with the law's generalised stability margin b(P, K) on
the nominal plant: a case with nu-gap < b is certainly stabilised (Vinnicombe's robust stability theorem).
The nu-gap and b are computed on the sampled loop (the plant with actuators, ZOH-discretised, and the
discrete law, on the design's grid up to Nyquist), pointwise: the nu-gap's winding-number condition is
not checked, so "nu-gap < b" is reported as the pointwise bound only.
"""

from __future__ import annotations

import argparse
import json
import sys

from autopilot.interface import controller_file as ex
from autopilot.interface.airframe import load_airframe, with_aero
from sitl.design.envelope import envelope_margins


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="hale10")
    ap.add_argument("--controller", help="controller file (default params/controllers/AIRFRAME.npz)")
    ap.add_argument("--aero", choices=["linear", "polar"])
    ap.add_argument("--workers", type=int, help="spread the cases over a local Dask cluster of this many workers")
    ap.add_argument("--scheduler", help="spread the cases over this Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    base = with_aero(load_airframe(a.airframe), a.aero)
    cf = ex.load_controller(a.controller or ex.controllers_dir() / f"{base.name}.npz", base.config_hash, base.name)
    controls = [str(u) for u in cf.K.output_labels]
    outputs = [str(e).removeprefix("e_") for e in cf.K.input_labels]
    from sitl.jobs.campaign.engine import dask_mapper

    with dask_mapper(a.workers, a.scheduler) as mapper:
        rows = envelope_margins(base, cf.K, controls, outputs, mapper=mapper)
    if a.json:
        print(json.dumps({"airframe": base.name, "aero": base.aero_model, "cases": rows}))
    else:
        for r in rows:
            print(f"{r['case']:>15}  rho {r['spectral_radius']:.6f} {'stable  ' if r['stable'] else 'UNSTABLE'}  "
                  f"DM_in {r['disk_margin_input']:.3f}  DM_out {r['disk_margin_output']:.3f}  nu-gap "
                  f"{r['nu_gap_pointwise']:.3f} (b {r['b_PK_nominal']:.3f})  {r['seconds']} s"
                  + (f"  NOT TRIMMED: {r['error']}" if r.get("error") else ""))
    return 0 if all(r["stable"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
