"""Local stall margin c_l / c_l,max: ground truth of the lattice (truth log, MBA_TRUTH) and the autopilot's
estimate from its sensors (MBA_FORMATION_SHAPE.stall_margin)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.gcs import telemetry
from autopilot.hal import decode
from autopilot.interface.airframe import load_airframe
from autopilot.interface.atmosphere import density_kg_m3
from autopilot.interface.channels import channel_names
from autopilot.interface.mavlink import dialect
from autopilot.stall import StallMarginEstimator
from sitl.executive.process import sensor_messages, truth_messages
from sitl.executive.scenario import parse_scenario
from sitl.executive.simulator import Simulator
from sitl.executive.truthlog import TruthLog
from sitl.models import multibody as mb
from sitl.models.stall import StallMargins

AF = load_airframe("demo3")
N = AF.n


@pytest.fixture(scope="module")
def gust_log():
    """1 s of demo3 at trim controls with a 2 m/s upward 1 - cos gust (6.25 m) on AC1 only at 0.2 s."""
    text = '[[event]]\nt_s = 0.2\ntype = "gust"\naircraft = [1]\namplitude_m_s = 2.0\nlength_m = 6.25\n'
    sim = Simulator(AF, seed=0, scenario=parse_scenario(text, "gust.toml", N, channel_names(N)))
    log = TruthLog(sim)
    trim = sim.trim.controls
    mav = dialect.MAVLink(None)
    truth_msgs = []
    for _ in range(100):
        log.record(sim.truth, trim)
        truth_msgs.append([m for m in truth_messages(mav, sim, 100.0) if m.get_type() == "MBA_TRUTH"])
        sim.step(trim)
    return sim, log.arrays(), truth_msgs


def test_wing_strips_run_left_tip_to_right_tip(gust_log):
    sim, a, _ = gust_log
    lat = sim.lattice
    w = a["wing_strips"]
    names = [lat.surfaces[lat.strip_surface[s]].name for s in w]
    assert all(n.startswith("wing_") for n in names)
    assert w.size == sum(lat.surfaces[s].name.startswith("wing_") for s in lat.strip_surface)
    assert np.all(np.diff(a["wing_strip_y_m"]) > 0)  # strictly spanwise, left to right
    assert np.all(np.diff(a["wing_strip_owner"]) >= 0) and a["wing_strip_owner"][0] == 0
    assert a["wing_strip_owner"][-1] == N - 1
    np.testing.assert_array_equal(a["wing_strip_eta"], lat.strip_eta[w])


def test_logged_margins_are_strip_cl_over_cl_max(gust_log):
    _, a, _ = gust_log
    K = a["t_s"].size
    w = a["wing_strips"]
    ratio = a["strip_cl"][:, w] / a["strip_cl_max"][w]
    assert a["wing_cl_over_clmax"].shape == (K, w.size)
    np.testing.assert_allclose(a["wing_cl_over_clmax"], ratio, rtol=0, atol=0)
    for k in range(N):
        own = a["wing_strip_owner"] == k
        np.testing.assert_array_equal(a["max_cl_over_clmax"][:, k], ratio[:, own].max(axis=1))
        at = a["max_cl_over_clmax_strip"][:, k]
        assert np.all(a["strip_owner"][at] == k) and np.all(a["strip_is_wing"][at])
        np.testing.assert_array_equal(a["strip_cl"][np.arange(K), at] / a["strip_cl_max"][at],
                                      a["max_cl_over_clmax"][:, k])


def test_gust_on_one_aircraft_raises_its_worst_margin_above_its_neighbours(gust_log):
    _, a, _ = gust_log
    worst = a["max_cl_over_clmax"]
    trim = worst[0]
    assert np.all((trim > 0.1) & (trim < 0.5)), trim  # demo3 cruises at C_L 0.27, c_l,max 1.33 (SD7037)
    peak = worst.max(axis=0)
    assert peak[0] > trim[0] + 0.15, (peak, trim)  # 2 m/s at 14 m/s: ~8 deg more angle of attack
    assert peak[0] > 1.5 * peak[1:].max(), peak
    i = int(np.argmax(worst[:, 0]))
    assert 0.2 < a["t_s"][i] < 1.0


def test_mba_truth_carries_the_worst_strip(gust_log):
    _, a, msgs = gust_log
    i = int(np.argmax(a["max_cl_over_clmax"][:, 0]))
    truth = msgs[i]
    assert [m.aircraft for m in truth] == list(range(N))
    pos = {int(s): j for j, s in enumerate(a["wing_strips"])}
    for k, m in enumerate(truth):
        assert m.stall_margin == pytest.approx(a["max_cl_over_clmax"][i, k], rel=1e-6)
        assert m.stall_strip == pos[int(a["max_cl_over_clmax_strip"][i, k])]
    wire = dialect.MAVLink(None)
    back = dialect.MAVLink(None).parse_buffer(truth[0].pack(wire))[0]
    assert back.stall_margin == pytest.approx(truth[0].stall_margin, rel=1e-6)


@pytest.fixture(scope="module")
def steady_flight():
    """3 s of trimmed demo3 (the default, polar plant) through the MAVLink wire and the HAL: from 1.5 s on,
    the autopilot's c_l / c_l,max of every aircraft (accelerometer, pitot, baro, temperature) beside the
    truth's, computed from the truth's aerodynamic force (total applied load minus weight; thrust is along
    body x) and the CG dynamic pressure, and the wing strips' area-weighted mean c_l / c_l,max."""
    sim = Simulator(AF, seed=5)
    tx = dialect.MAVLink(None, srcSystem=1, srcComponent=158)
    rx = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    est = StallMarginEstimator(AF)
    S = AF.wing.span_m * AF.wing.chord_m
    cl_max = AF.airfoil.polar().cl_max
    sm = StallMargins(sim.lattice)
    area = sim.lattice.strip_width[sm.wing_strips] * sim.lattice.strip_chord[sm.wing_strips]
    rows = {"estimate": [], "truth": [], "truth_formation": [], "strips": []}
    for _ in range(300):
        for m in rx.parse_buffer(b"".join(m.pack(tx) for m in sensor_messages(tx, sim, sim.sample_sensors()))) or []:
            for s in decode(m, N):
                est.push(s)
        margin = est.step(sim.t_s).copy()
        if sim.t_s >= 1.5:
            tr = sim.truth
            C = mb.body_attitudes(sim.formation, tr.q)
            aero_z = tr.force_body_n[:, 2] - AF.mass.mass_kg * sim.g_m_s2 * C[:, 2, 2]
            q = 0.5 * density_kg_m3(AF.design_point.altitude_m - tr.q[2]) * tr.airspeed_m_s ** 2
            rows["estimate"].append(margin)
            rows["truth"].append(-aero_z / (q * S) / cl_max)
            rows["truth_formation"].append(-aero_z.sum() / (q * S).sum() / cl_max)
            ratio = sm.ratio(tr.strip_cl)
            rows["strips"].append([np.sum((ratio * area)[sm.owner == k]) / np.sum(area[sm.owner == k])
                                   for k in range(N)])
        sim.step(sim.trim.controls)
    return {k: np.asarray(v, float) for k, v in rows.items()}


def test_sensor_estimate_matches_the_formation_mean_cl_in_steady_flight(steady_flight):
    """The joint forces cancel over the formation, so the mean of the aircraft's estimates is the truth's
    total aerodynamic lift / (N q S) / c_l,max: within 1 % (pitot noise 0.1 m/s at 14 m/s, 1.4 % per sample
    in V^2, low-passed over 0.5 s; 0.4 % seen)."""
    f = steady_flight
    assert np.all(np.isfinite(f["estimate"]))
    rel = np.abs(f["estimate"].mean(axis=1) / f["truth_formation"] - 1.0)
    assert rel.max() < 0.01, rel.max()


@pytest.mark.xfail(strict=True, reason=(
    "open (trim, not sensors): the trim leaves joint shear, which the accelerometers cannot tell from lift: "
    "trimmed demo3 (SD7037) carries lift / weight - 1 = +2.4, -4.7, +2.4 % on AC1-3 (polar plant; linear "
    "+3.2, -6.4, +3.2 %), and every accelerometer reads the common load factor, so the estimate is 1.8-5.7 % "
    "off each aircraft's own lift / (q S), 3.7-5.0 % off its strips' mean (with the FX 63-137: 3.6-8.6 % on "
    "the linear plant, 2.5-6 % on the polar one). Needs a trim without joint shear (each aircraft carrying its "
    "own weight) or a joint-load sensor"))
def test_sensor_estimate_matches_each_aircrafts_truth_cl_in_steady_flight(steady_flight):
    """Each aircraft's estimate against its own truth lift / (q S) / c_l,max: within 2 %; and within 4 % of
    its wing strips' area-weighted mean c_l / c_l,max (the tail's load is in the estimate, not in the strips)."""
    f = steady_flight
    rel = np.abs(f["estimate"] / f["truth"] - 1.0)
    mean_err = np.abs(f["estimate"] / f["strips"] - 1.0)
    assert rel.max() < 0.02, rel.max(axis=0)
    assert mean_err.max() < 0.04, mean_err.max(axis=0)


def test_estimate_is_nan_without_a_pitot_sample():
    est = StallMarginEstimator(AF)
    from autopilot.messages import BaroSample, ImuSample
    for k in range(N):
        est.push(ImuSample(k, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, -9.8)))
        est.push(BaroSample(k, 0.0, 99500.0, 287.0))
    assert np.all(np.isnan(est.step(0.0)))


def test_formation_shape_sends_the_estimated_stall_margin():
    stall = SimpleNamespace(margin=np.array([0.2, 0.25, 0.3]))
    est = SimpleNamespace(t_s=1.0, euler_rad=np.zeros((N, 3)), rates_body_rad_s=np.zeros((N, 3)), airspeed_m_s=14.0)
    v = SimpleNamespace(fc=SimpleNamespace(last_estimate=est, af=AF, stall=stall))
    msg = telemetry.formation_shape(v)
    back = dialect.MAVLink(None).parse_buffer(msg.pack(dialect.MAVLink(None)))[0]
    np.testing.assert_allclose(back.stall_margin[:N], stall.margin, rtol=1e-6)
    assert np.all(np.isnan(back.stall_margin[N:]))
