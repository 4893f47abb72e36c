"""Disk margins of a committed inner-loop law with 0, 1, ... samples of extra command delay.

The pipelined lockstep (`mba sitl --pipelined`, `mba fly --pipelined`) applies the commands that answer
frame k from frame k + 1 on: one sample (dt) of delay the plain lockstep does not have and the design plant
does not model (`sitl.design.margins`: "no extra one-sample delay"). This prints what that delay costs the
committed law, analysed exactly as the design does (`sitl.design.margins.loop_margins`: actuators, ZOH at
the law's rate, the loop broken at every law input at once, then at every measured output), with
``delay_samples`` = 0, 1, ... (a pure delay of that many samples on every law output).

    python tools/delay_margins.py --airframe hale10 [--samples 0,1,2] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys

from autopilot.interface import controller_file as ex
from autopilot.interface.airframe import load_airframe, with_aero
from sitl.design import margins as mg
from sitl.design.envelope import normalised_plant


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="hale10")
    ap.add_argument("--controller", help="controller file (default params/controllers/AIRFRAME.npz)")
    ap.add_argument("--aero", choices=["linear", "polar"])
    ap.add_argument("--samples", default="0,1", help="comma-separated extra delays in samples (default 0,1)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    base = with_aero(load_airframe(a.airframe), a.aero)
    cf = ex.load_controller(a.controller or ex.controllers_dir() / f"{base.name}.npz", base.config_hash, base.name)
    controls = [str(u) for u in cf.K.output_labels]
    outputs = [str(e).removeprefix("e_") for e in cf.K.input_labels]
    Gn = normalised_plant(base, 1.0)
    omega = mg.default_grid(cf.K.dt, 300)
    rows = []
    for n in (int(x) for x in a.samples.split(",")):
        lm = mg.loop_margins(Gn, cf.K, controls, outputs, delay_samples=n, omega=omega)
        rows.append({"delay_samples": n, "delay_s": n * cf.K.dt,
                     "disk_margin_input": lm.input.alpha, "input_frequency_rad_s": lm.input.frequency,
                     "nominally_stable": lm.input.nominally_stable,
                     "disk_margin_output": lm.output.alpha, "output_frequency_rad_s": lm.output.frequency,
                     "input_phase_margin_deg": lm.input.phase_margin_deg,
                     "input_gain_margin": lm.input.gain_margin})
    if a.json:
        print(json.dumps({"airframe": base.name, "aero": base.aero_model, "rows": rows}))
    else:
        print(f"{base.name} ({base.aero_model}), controller {cf.path.name}: simultaneous disk margins")
        for r in rows:
            lo, hi = r["input_gain_margin"]
            print(f"  delay {r['delay_samples']} sample(s) ({1e3 * r['delay_s']:.0f} ms): input {r['disk_margin_input']:.3f} "
                  f"at {r['input_frequency_rad_s']:.3g} rad/s (gain x{lo:.2f}..x{hi:.2f}, phase +-"
                  f"{r['input_phase_margin_deg']:.1f} deg), output {r['disk_margin_output']:.3f} at "
                  f"{r['output_frequency_rad_s']:.3g} rad/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
