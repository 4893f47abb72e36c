"""The design plant's gust front (sitl.design.design_plant.with_gust_front) against the nonlinear plant
flying the SITL's travelling gust (sitl.models.wind.TravellingGust) open loop at trim: the front reproduces
the plant's small-gust response, a uniform vertical wind on the whole aircraft does not."""

import math

import control as ct
import numpy as np
import pytest

from autopilot.interface.airframe import load_airframe
from autopilot.interface.channels import channel_names
from sitl.analysis.linearize import linearize, output_names, outputs
from sitl.design import design_plant as dp
from sitl.executive.scenario import load_scenario
from sitl.executive.simulator import Simulator
from sitl.plant import FlightModel, aft_panels

AMPLITUDE_M_S = 0.02  # small: the linear models' range
T_ON_S = 0.3


def _scenario(tmp_path, aircraft: int, length_m: float):
    p = tmp_path / "gust.toml"
    p.write_text(f'name = "front"\ndescription = "small gust"\nduration_s = 5.0\nseed = 1\n[[event]]\n'
                 f't_s = {T_ON_S}\ntype = "gust"\naircraft = [{aircraft}]\namplitude_m_s = {AMPLITUDE_M_S}\n'
                 f'length_m = {length_m}\ndirection = "up"\n')
    return p


def test_aft_panels_are_the_tail():
    lat = FlightModel(load_airframe("demo3")).aero.lattice
    aft, arm = aft_panels(lat)
    x = lat.mid[:, 0]
    for k in range(lat.n_owners):
        sel = lat.owner == k
        # every aft panel lies behind every forward one, by more than a wing chord on average
        assert x[sel & aft].max() < x[sel & ~aft].min()
        assert arm[k] > 2.0 * lat.strip_chord[lat.strip_owner == k].max()


@pytest.mark.parametrize("name, aircraft, chords", [("demo3", 1, 25.0)])
def test_front_plant_matches_the_nonlinear_gust_response(tmp_path, name, aircraft, chords):
    af = load_airframe(name)
    model = FlightModel(af)
    lm = linearize(af, model)
    G = dp.inner_loop_plant(lm, af)
    Gf = dp.front_plant(G, lm, model, af)
    chord = float(model.aero.lattice.strip_chord.max())
    length = chords * chord
    sim = Simulator(af, seed=1, scenario=load_scenario(str(_scenario(tmp_path, aircraft, length)), af.n,
                                                       channel_names(af.n)))
    names = output_names(af)
    y0 = outputs(model, model.euler_state_from_q_u(sim.q, sim.u))
    V = af.design_point.airspeed_m_s
    duration = 1.5 * length / V + 0.5
    ts, ys = [], []
    for _ in range(int(duration / sim.dt_s)):
        ts.append(sim.t_s)
        ys.append(outputs(model, model.euler_state_from_q_u(sim.q, sim.u)) - y0)
        sim.step(sim.trim.controls)
    ts, ys = np.array(ts), np.array(ys)
    # the front reaches the aircraft's foremost panel at T_ON_S; the linear wing input is at the forward
    # panels' mean position
    lat, k = model.aero.lattice, aircraft - 1
    x = lat.mid[:, 0]
    lag = (x[lat.owner == k].max() - x[(lat.owner == k) & ~model.panel_aft].mean()) / V
    s = (ts - T_ON_S - lag) * V
    w = np.where((s > 0) & (s < length), -0.5 * AMPLITUDE_M_S * (1 - np.cos(2 * math.pi * s / length)), 0.0)
    checked = [y for y in names if y.startswith(("q_", "p_"))]
    err = {}
    for label, sys in (("uniform", G), ("front", Gf)):
        j = list(sys.input_labels).index(f"w_gust_{aircraft}")
        rows = [list(sys.output_labels).index(dp._rename_output(y, af)) for y in checked]
        lin = ct.forced_response(sys[rows, j], ts - ts[0], w).outputs
        nl = ys[:, [names.index(y) for y in checked]].T
        err[label] = float(np.linalg.norm(lin - nl) / np.linalg.norm(nl))
    assert err["front"] < 0.1, err
    assert err["front"] < 0.5 * err["uniform"], err


def test_an_aircraft_without_a_tail_keeps_its_gust_column():
    G = ct.ss([[-1.0]], [[1.0, 2.0]], [[1.0]], [[0.0, 0.0]], inputs=["u", "w_gust_1"], outputs=["y"],
              states=["x"])
    same = dp.with_gust_front(G, np.array([[0.5]]), np.array([0.0]))
    assert same.nstates == 1 and np.allclose(same.B, G.B)
    # with a tail: DC gain unchanged (the delay has gain 1 at DC), one Pade state more
    front = dp.with_gust_front(G, np.array([[0.5]]), np.array([0.2]))
    assert front.nstates == 2
    assert ct.dcgain(front[0, 1]) == pytest.approx(ct.dcgain(G[0, 1]))
