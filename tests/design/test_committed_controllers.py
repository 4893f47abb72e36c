"""The committed controllers (params/controllers/NAME.npz) still belong to their airframes.

Fails when an airframe's configuration changed after its controller was designed (the hash no longer
matches: re-run ``mba design --airframe NAME``), and when the committed discrete law no longer
stabilises the airframe's current linear model, with the actuator models it was designed on, at its
sample time, or its simultaneous input disk margin (sampled loop) falls below the design target.
"""

from __future__ import annotations

import pytest

from autopilot.interface import controller_file as ex
from autopilot.interface.airframe import load_airframe
from sitl.analysis.linearize import linearize
from sitl.design import discretise as dz
from sitl.design import margins as mg
from sitl.design import normalise as nm
from sitl.design import design_plant as dp
from sitl.design import pipeline as pl
from sitl.design import robustness as rb
from sitl.design import weights as wt
from sitl.plant import FlightModel

pytestmark = pytest.mark.slow  # whole flights or processes


@pytest.mark.parametrize("name", ["demo3", "hale10"])
def test_committed_controller_matches_its_airframe(name):
    af = load_airframe(name)
    path = ex.controllers_dir() / f"{name}.npz"
    assert path.exists(), f"no committed controller for {name}: run mba design --airframe {name}"
    cf = ex.load_controller(path, af.config_hash, af.name)  # raises ControllerMismatch if stale
    assert cf.K.isdtime(strict=True) and cf.K.dt == pytest.approx(0.01)
    assert len(cf.summary["trim_controls"]) == 5 * af.n
    # the flight code's outer loops take their gains from the design summary: with a law that holds the
    # bank (input e_phi), the turn loop through the pitch difference, whose gains have the sign of the
    # plant's r / xi_bank (a stabilising loop), and the heading gain
    s = cf.summary
    if "e_phi" in cf.K.input_labels:
        turn = s["turn_loop"]
        assert s["yaw_kp"] * turn["r_xi_dc"] > 0.0 and s["yaw_ki"] * turn["r_xi_dc"] >= 0.0
        assert 0.0 < s["heading_k"] <= 0.5
        assert turn["s3"]["settle_s"] is not None and turn["s3"]["overshoot_deg"] <= 3.0
    else:
        assert s["bank_kp"] >= 0.0 and s["bank_ki"] >= 0.0
        assert s["bank_pi_response"]["criterion_met"]
    other = load_airframe("demo3" if name == "hale10" else "hale10")
    with pytest.raises(ex.ControllerMismatch, match="config hash"):
        ex.load_controller(path, other.config_hash, other.name)
    lm = linearize(af, FlightModel(af))
    G = dp.inner_loop_plant(lm, af)
    Gn, _, _ = nm.normalise(G, *wt.normalisation_maxima(name))
    controls = [str(u) for u in cf.K.output_labels]
    outputs = [str(e).removeprefix("e_") for e in cf.K.input_labels]
    # the law is designed on the plant with the actuators (sitl.design.margins.actuated_plant), as it flies
    Ga = mg.actuated_plant(Gn, controls)
    rho = dz.closed_loop_spectral_radius(rb._sub(Ga, outputs, controls), cf.K)
    assert rho < 1.0
    # the input disk margin recorded in the summary is that of this law on the current plant
    dm = mg.loop_margins(Gn, cf.K, controls, outputs, output=False, omega=mg.default_grid(cf.K.dt, 150)).input
    assert dm.alpha == pytest.approx(cf.summary["disk_margin_input"], rel=0.05)
    assert dm.alpha >= min(pl.MARGIN_TARGET, cf.summary["disk_margins"]["full_order_input"]["alpha"]) * 0.95
