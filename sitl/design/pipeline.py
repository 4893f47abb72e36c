"""``mba design``: the whole inner- and outer-loop design of the paper (Sect. 3) for an airframe.

Stages (each cached in ``<out>/cache`` under a hash of its inputs, so a re-run is quick):

1. trim and linearise; the inner-loop plant G: the 4 N + 4 paper states, inputs every elevator, every
   aileron xi_i = eta_right,i - eta_left,i (Eq. 19), one common rudder and one common thrust (2 N + 2:
   22 for hale10, the paper counts 21) and a vertical wind on every aircraft (w_gust_i, m/s, down), the
   inner-loop outputs (41 for hale10); normalised by Eqs. 24-26;
2. weights: W_S from Eq. 27 / Table 2 with A read as in :mod:`sitl.design.weights`, W_u from Eq. 28
   (actuator bandwidth 18.95 rad/s), W_A from Eq. 30 or the weight fitted in stage 3;
3. uncertainty (Sect. 3.2.1): the Jacobians of the nonlinear model at ``n_points`` operating points
   spread over the range of interest (airspeed +-1.198 m/s, bank +-2 deg, pitch +-5 deg, every joint
   angle +-2 deg, every rate +-2 deg/s, Latin-hypercube sampled around trim) give the extreme slope of
   every entry of A and B; entries whose extremes differ from the nominal value by more than 0.1 (absolute,
   SI) are uncertain; ``n_models`` random models, uniform between the extremes; sigma_max of every
   model's difference to the nominal plant on the 21 rates x 21 surfaces (normalised), against |w_a|;
4. H-infinity synthesis (SLICOT sb10ad through :mod:`sitl.design.synthesis`);
5. small-gain robust stability sup sigma_max(M) < 1;
6. balanced truncation order by order down to the lowest robustly stable order;
7. outer loops: the bank loop on the full-order path xi_bank -> Phi_main (the paper's root locus on
   the balanced-truncated second-order model is reported alongside), PI gains for the flight code,
   guidance limits;
8. Tustin discretisation at the autopilot rate and the discrete closed-loop check; disk margins of the
   sampled loop (sitl.design.margins) and of the LQR baseline (sitl.design.lqr);
9. export to ``params/controllers/NAME.npz`` with the airframe's configuration hash.

Design configuration: the defaults of :func:`run_design` (weights reading ``'margin'``, synthesis on the
plant with the actuator models, the sb10fd central controller at 1.2 gamma_opt, balanced truncation to at
most 61 states keeping the input disk margin, Tustin at 100 Hz); every choice is written to summary.json
under ``design_choices``. The paper-literal runs are ``a_reading='as_printed'`` or ``'inverse'`` with
``gamma_factor=None``. Why each choice, with the figures and commands: docs/design-notes.md ("Design
configuration").
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
import time
from pathlib import Path

import control as ct
import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.atomic import atomic_write
from sitl.plant import FlightModel
from sitl.analysis.linearize import jacobians, linearize
from . import discretise as dz
from autopilot.interface import controller_file as ex
from . import lqr as lq
from . import margins as mg
from . import normalise as nm
from . import paper_bank_loop as pbl
from . import heading as hd
from . import reduction as rd
from . import robustness as rb
from . import synthesis as sy
from . import uncertainty as un
from . import verdict as vd
from . import weights as wt
from .design_plant import (DIFFERENTIAL_THRUST, GUST_FRONT, control_map, front_plant, inner_loop_plant,
                           law_input_names, order_controller, pack_ss, relabel, unpack_ss)
from .lateral_loops import bank_gain_by_response, bank_path, full_order_bank_limit, heading_gain_search, lateral_paths
from .report_plots import design_plots, margin_plot

DEG = math.pi / 180.0
CACHE_VERSION = "3"
DEFAULT_A_READING = "margin"
"""Reading of Eq. 27 (sitl.design.weights): 'shaped' = yaw-rate hold, integral-like shape differences, slow
airspeed, penalised thrust (weights.SHAPED_SENSITIVITY); 'robust' = 'shaped' without the yaw-rate hold
(weights.ROBUST_SENSITIVITY); 'mixed' = inverse for theta_left/right and V, as printed else."""
DEFAULT_GAMMA_FACTOR = 1.2
"""The controller is the sb10fd central controller at this multiple of the optimal gamma (None: optimum)."""
MAX_ORDER = 61
"""Highest order of the reduced controller (paper: 61)."""
MARGIN_TARGET = 0.5
"""Input disk margin (sampled loop) that the reduced controller must keep."""



RANGE_OF_INTEREST = {
    "airspeed_m_s": 1.198, "bank_deg": 2.0, "pitch_deg": 5.0, "joint_angles_deg": 2.0, "rates_deg_s": 2.0,
    "sampling": "Latin hypercube of n_points around trim (+- the half widths above)",
    "threshold": "0.1 on the SI entries of A and B",
}
"""Half widths of the range of interest for the extreme slopes (stage 3)."""

SLOW_POLE_NOTE = ("stable zero of the spectral factor of the surface control penalty W_u~W_u + w_a~w_a "
                  "(s = -0.004975), placed by the H-infinity controller (eigenvector ~95 % controller states); "
                  "not the spiral/heading mode (heading is not a design state); observable (closed-loop "
                  "residue 0.04-0.4 normalised); kept, since moving it means changing Eq. 28 or Eq. 30")

READING_CHOICES = {
    "margin": "margin: output weights of 'robust' (no yaw-rate hold at DC), input-disturbance channels "
              "weights.INPUT_WEIGHT, control weight boost weights.CONTROL_BOOST, on the plant with actuators; "
              "the input disk margin of the sampled loop is the design target",
    "shaped": "shaped: p, q as printed; r DC 20 at 0.1 rad/s; shape differences DC 100 at 1 rad/s; theta_left/right DC 100 at "
              "0.5 rad/s; V DC 100 at 0.05 rad/s; thrust weight Eq. 28 at 0.5 rad/s x 10 (weights.SHAPED_SENSITIVITY)",
    "robust": "robust: as shaped but r as printed (no yaw-rate hold) and theta_left/right DC 3.3 at 0.5 rad/s "
              "(weights.ROBUST_SENSITIVITY); passes the small-gain test on hale10, its heading loop does not close",
    "mixed": "mixed: inverse (DC 100) on theta_left/right and V, as printed elsewhere",
    "inverse": "inverse: A read as 1/A = 0.01 on every output (DC gain 100)",
    "as_printed": "as_printed: A = 100 as printed (DC gain 0.01: no low-frequency demand)",
}
"""What each reading of Eq. 27 means, for summary.json's ``design_choices``."""

DESIGN_CHOICES = {
    "bank_loop": "PI on the full-order path with plain yaw feedback (guidance yaw_feedback='coordinated'), "
                 "grid capped at kp 0.05, ki 0.005 (larger gains diverged on the nonlinear plant)",
    "gamma_factor": "sb10fd central controller at 1.2 x gamma_opt (sb10ad): better conditioned than the "
                    "near-optimal one (with the 'mixed' weights on hale10 it took the small-gain peak from 1.71 to 0.55)",
    "regularisation": "none (rank conditions hold)",
    "w_a": "Eq. 30 for synthesis and the small-gain test, as in the paper",
    "discretisation": "Tustin at 100 Hz, no prewarping, no removal of fast poles",
}


def _weight_slow_zero() -> float:
    """The stable root of W_u(s) W_u(-s) + w_a(s) w_a(-s) nearest the origin (rad/s, negative)."""
    wu, wa = ct.ss2tf(wt.control_weight()), ct.ss2tf(wt.additive_weight())
    flip = lambda p: np.array([c * (-1) ** (len(p) - 1 - i) for i, c in enumerate(p)])
    nu, du, na, da = wu.num[0][0], wu.den[0][0], wa.num[0][0], wa.den[0][0]
    poly = np.polyadd(np.polymul(np.polymul(nu, flip(nu)), np.polymul(da, flip(da))),
                      np.polymul(np.polymul(na, flip(na)), np.polymul(du, flip(du))))
    r = np.roots(poly)
    r = r[r.real < 0]
    return float(r[np.argmin(abs(r))].real)


class Cache:
    """Pickle files keyed by a hash of a stage's inputs."""

    def __init__(self, folder: Path | None):
        self.folder = folder
        if folder:
            folder.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def key(stage: str, *parts) -> str:
        h = hashlib.sha256(f"{CACHE_VERSION}:{stage}".encode())
        for p in parts:
            h.update(repr(p).encode() if not isinstance(p, np.ndarray) else p.tobytes())
        return f"{stage}-{h.hexdigest()[:20]}"

    def get(self, key: str):
        if self.folder and (self.folder / f"{key}.pkl").exists():
            with open(self.folder / f"{key}.pkl", "rb") as fh:
                return pickle.load(fh)
        return None

    def put(self, key: str, value) -> None:
        if self.folder:
            tmp = self.folder / f"{key}.pkl.tmp"
            with open(tmp, "wb") as fh:
                pickle.dump(value, fh)
            tmp.replace(self.folder / f"{key}.pkl")


def slope_extremes(af: Airframe, model: FlightModel, lm, n_points: int, seed: int = 0, progress: bool = True,
                   differential_thrust: bool = DIFFERENTIAL_THRUST):
    """Extreme slopes (min, max) of every entry of the inner-loop A and B (the law's inputs) over the
    range of interest."""
    from tqdm import tqdm

    tr = lm.trim
    x0 = model.euler_state_from_q_u(tr.q, tr.u)
    names = model.euler_state_names()
    half = np.zeros(x0.size)
    V = af.design_point.airspeed_m_s
    for i, s in enumerate(names):
        if s in ("phi",):
            half[i] = 2.0 * DEG
        elif s == "theta":
            half[i] = 5.0 * DEG
        elif s.startswith(("phi_", "theta_")):
            half[i] = 2.0 * DEG
        elif s in ("p", "q", "r") or s.endswith("dot"):
            half[i] = 2.0 * DEG
    iu = names.index("u")
    rng = np.random.default_rng(seed)
    # Latin hypercube over the box; the airspeed as a scale of the root velocity
    lhs = (rng.permuted(np.tile(np.arange(n_points), (x0.size + 1, 1)), axis=1).T + rng.random((n_points, x0.size + 1)))
    lhs = 2.0 * lhs / n_points - 1.0
    k = 4 * af.n + 4
    M, _ = control_map(af.n, model.control_names + [f"wind_d_{j + 1}" for j in range(af.n)], differential_thrust)
    n_law = len(law_input_names(af.n, differential_thrust))
    A_lo = A_hi = B_lo = B_hi = None
    it = tqdm(range(n_points), desc="uncertainty: slopes", disable=not progress, leave=False)
    for p in it:
        x = x0 + lhs[p, :x0.size] * half
        x[iu:iu + 3] *= (V + 1.198 * lhs[p, -1]) / V
        _, _, _, (Ap, Bp, _) = jacobians(model, x, tr.controls)
        a, b = Ap[:k, :k], (Bp @ M)[:k, :n_law]
        A_lo = a if A_lo is None else np.minimum(A_lo, a)
        A_hi = a if A_hi is None else np.maximum(A_hi, a)
        B_lo = b if B_lo is None else np.minimum(B_lo, b)
        B_hi = b if B_hi is None else np.maximum(B_hi, b)
    return A_lo, A_hi, B_lo, B_hi


def run_design(af: Airframe, out_dir: Path, *, n_points: int = 24, n_models: int = 7210,
               a_reading: str = DEFAULT_A_READING, gamma_factor: float | None = DEFAULT_GAMMA_FACTOR,
               regularisation: float = 0.0, seed: int = 0, progress: bool = True, export: bool = True,
               export_dir: Path | None = None, sensitivity: wt.ParamTable | None = None,
               actuators: bool = True, input_weight: wt.ParamTable | None = None,
               control_boost=None, disk_margin_weight: float | None | str = "default", max_order: int | None = MAX_ORDER, margin_target: float = MARGIN_TARGET,
               gamma_start: float = 100.0, gtol: float = 0.02, envelope: bool = False,
               differential_thrust: bool = DIFFERENTIAL_THRUST, gust_front: bool | None = None,
               main_elevator_weight: float | None = None, turn_grids: dict | None = None, mapper=map,
               log=print) -> dict:
    """Run the pipeline; writes the report folder and (if ``export``) params/controllers/NAME.npz.

    Defaults are the configuration of the module docstring ("Design configuration"); the paper-literal
    choices are ``a_reading='as_printed'`` (or ``'inverse'``) with ``gamma_factor=None`` (the central
    controller at the optimal gamma). ``export_dir``: where NAME.npz goes (default params/controllers);
    ``sensitivity``: the table reading's rules ``(regex, (w_BW, M, a))`` instead of weights' table;
    ``actuators``: synthesis on the plant with the actuator models (sitl.design.margins.actuated_plant);
    ``input_weight`` / ``control_boost`` / ``disk_margin_weight``: the 'margin' reading's input-disturbance
    rules, control-weight boost and disk-margin channel weight (defaults weights.INPUT_WEIGHT,
    weights.CONTROL_BOOST, weights.DISK_MARGIN_WEIGHT); ``max_order``, ``margin_target``: balanced
    truncation to ``max_order`` (None: the paper's small-gain criterion, lowest robustly stable order) if
    its sampled loop keeps the input disk margin >= ``margin_target`` (or the full order's, if lower),
    else to the next order up (steps of 10) that does (the lowest such order flew the S2 gust worse:
    hale10 order 52, margin 0.52, 6.8 deg of bank difference against 5.5 at full order); ``gamma_start``, ``gtol``: the
    first upper gamma and the tolerance of the gamma bisection (relative in the 'margin' reading, sb10ad's
    GTOL otherwise); ``envelope``: also stage 8c, the law's stability, disk margins and nu-gap at re-trimmed
    operating points and perturbed airframes (sitl.design.envelope; summary ``envelope``); ``mapper``: runs
    the independent tasks of stages 3 and 8c (builtin ``map`` semantics; ``mba design --scheduler`` passes
    a Dask cluster's); ``differential_thrust``: the law has the input thrust_diff (:data:`DIFFERENTIAL_THRUST`);
    ``gust_front``: the synthesis plant's gusts are fronts, the tail meeting them tail arm / V after the wing
    (sitl.design.design_plant.with_gust_front; False: a uniform vertical wind on the aircraft);
    ``turn_grids``: the turn-loop stage's candidate grids (``kp_grid``, ``ki_grid``, ``k_grid`` of
    :func:`sitl.design.heading.choose_turn_gains`; None: its defaults; a test's one candidate keeps the stage
    run at a fraction of its time, 106 s of demo3's 132 s with the defaults);
    ``main_elevator_weight``: the factor on the main aircraft's elevator weight; None (both): the airframe's
    choice in weights.AIRFRAME_TUNING (else GUST_FRONT and 1)."""
    if gamma_factor is not None and gamma_factor < 1.0:
        raise ValueError(f"gamma_factor must be >= 1 (or None for the optimum), got {gamma_factor}")
    if gust_front is None:
        gust_front = bool(wt.airframe_tuning(af.name, "gust_front", GUST_FRONT))
    if main_elevator_weight is None:
        main_elevator_weight = float(wt.airframe_tuning(af.name, "main_elevator_weight", 1.0))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = Cache(out_dir / "cache")
    times = {}
    t0 = time.perf_counter()

    # 1. trim, linearise, inner-loop plant, normalisation
    model = FlightModel(af)
    lm = linearize(af, model)
    G = inner_loop_plant(lm, af, differential_thrust=differential_thrust)
    n = af.n
    n_law = len(law_input_names(n, differential_thrust))
    controls = list(G.input_labels[:n_law])
    disturbances = list(G.input_labels[n_law:])
    u_max, e_max = wt.normalisation_maxima(af.name)
    Gn, D_u, D_e = nm.normalise(G, u_max, e_max)
    outputs = list(Gn.output_labels)
    surfaces = [controls[i] for i in nm.select(controls, nm.SURFACE_PATTERN)]
    rates = [outputs[i] for i in nm.select(outputs, nm.RATE_PATTERN)]
    times["1 trim and linearise"] = time.perf_counter() - t0

    # 3. uncertainty (before the weights: it decides W_A)
    t = time.perf_counter()
    key = Cache.key("uncertainty", af.config_hash, n_points, n_models, seed, differential_thrust)
    unc = cache.get(key)
    if unc is None:
        A_lo, A_hi, B_lo, B_hi = slope_extremes(af, model, lm, n_points, seed, progress, differential_thrust)
        entries = un.classify(G.A, G.B[:, :n_law], A_lo, A_hi, B_lo, B_hi, threshold=0.1)
        values = un.sample(entries, n_models, seed=seed)
        i_rates = [outputs.index(y) for y in rates]
        i_surf = [controls.index(u) for u in surfaces]
        env = un.difference_envelope(entries, values, G.C, i_rates, i_surf, output_scale=np.diag(D_e)[i_rates],
                                     input_scale=np.diag(D_u)[i_surf], progress=progress, mapper=mapper)
        unc = {"n_a": entries.n_a, "n_b": entries.n_b, "omega": env.omega, "envelope": env.envelope,
               "sigma50": env.sigma[:50], "n_models": int(values.shape[0])}
        cache.put(key, unc)
    paper_wa = wt.additive_weight(1.0)
    bound = un.check_bound(unc["omega"], unc["envelope"], paper_wa)
    times["3 uncertainty"] = time.perf_counter() - t
    factor = float(np.max(unc["envelope"] / un.magnitude(paper_wa, unc["omega"])))
    log(f"uncertain entries: {unc['n_a']} of A, {unc['n_b']} of B (paper: 245, 476); {unc['n_models']} models; "
        f"w_a of Eq. 30 {'bounds' if bound.bounded else 'does not bound'} the differences "
        f"(largest envelope / |w_a| = {factor:.3g})")
    # synthesis and the robustness proof use Eq. 30 as the paper does; the sampled envelope is reported
    # against it, and the fitted bound's small-gain peak as well (robust_peak_sampled)
    w_a_siso = paper_wa

    # 2. weights
    W_S = wt.sensitivity_weights(outputs, params=sensitivity, a_reading=a_reading)
    main_elevator = (f"elevator_{af.root_index + 1}", main_elevator_weight)
    W_u = wt.design_control_weights(controls, a_reading, boost=control_boost,
                                    scale=(main_elevator,) if main_elevator_weight != 1.0 else ())
    in_rules = (wt.INPUT_WEIGHT if input_weight is None else input_weight) if a_reading == "margin" else ()
    # the gusts the synthesis sees: fronts (the tail after the wing) as the SITL flies them, or uniform
    Gn_gust = nm.normalise(front_plant(G, lm, model, af), u_max, e_max)[0] \
        if gust_front else Gn
    G_design = mg.actuated_plant(Gn_gust, controls) if actuators else Gn_gust
    design_disturbances = list(disturbances)
    if in_rules:
        G_design = sy.with_input_disturbance(G_design, controls, wt.input_weights(controls, in_rules))
        design_disturbances += [f"di_{u}" for u in controls]
    w_dm = (wt.DISK_MARGIN_WEIGHT if disk_margin_weight == "default" else disk_margin_weight) \
        if a_reading == "margin" else None
    if w_dm:
        c_dm = wt.DISK_MARGIN_INPUT_SCALE
        unit = wt.diagonal([ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[c_dm]], inputs=[f"dm_{u}"],
                                  outputs=[u]) for u in controls])
        G_design = sy.with_input_disturbance(G_design, controls, unit, prefix="dm_")
        design_disturbances += [f"dm_{u}" for u in controls]
    W_A = wt.diagonal([relabel(w_a_siso, f"zA_{u}", u) for u in surfaces], name="W_A")

    # 4. synthesis
    t = time.perf_counter()
    key = Cache.key("synthesis", af.config_hash, a_reading, gamma_factor, regularisation,
                    repr(sensitivity or (wt.reading_table(a_reading) if a_reading in wt.TABLE_READINGS else None)),
                    wt.THRUST_BANDWIDTH, wt.THRUST_WEIGHT_GAIN, actuators, repr(in_rules),
                    repr(control_boost if control_boost is not None else wt.CONTROL_BOOST), gamma_start, gtol, w_dm,
                    wt.DISK_MARGIN_INPUT_SCALE, differential_thrust, gust_front, main_elevator_weight)
    syn = cache.get(key)
    if syn is None:
        gp = sy.generalized_plant(G_design, W_S, W_u, W_A, controls, design_disturbances, rates, surfaces,
                                  regularisation=regularisation)
        if w_dm:
            gp = sy.with_disk_margin_channel(gp, w_dm, prefix="dm_", input_scale=wt.DISK_MARGIN_INPUT_SCALE)
        t_syn = time.perf_counter()
        if a_reading == "margin":  # bisection over sb10ad JOB = 4 (several times faster at this order)
            gamma_opt, result = sy.gamma_bisection(gp, gamma_hi=gamma_start, rtol=gtol)
        else:
            result = sy.synthesize(gp, gamma_start=gamma_start, gtol=gtol)  # sb10ad: the optimal gamma
            gamma_opt = float(result.gamma)
        t_opt = time.perf_counter() - t_syn
        if gamma_factor is not None:  # the better-conditioned central controller at factor x optimum
            result = sy.synthesize(gp, gamma=gamma_factor * gamma_opt, suboptimal_routine="sb10ad")
        cl_norm = float(_hinf_norm_grid(result.closed_loop))
        syn = {"K": pack_ss(result.K), "gamma": float(result.gamma), "gamma_opt": gamma_opt,
               "synthesis_call_s": time.perf_counter() - t_syn, "sb10ad_s": t_opt,
               "closed_loop_norm": cl_norm}
        cache.put(key, syn)
    K = unpack_ss(syn["K"])
    times["4 synthesis"] = time.perf_counter() - t
    log(f"H-infinity: gamma {syn['gamma']:.4g} (optimum {syn['gamma_opt']:.4g}, ||F_l(P,K)|| {syn['closed_loop_norm']:.4g}), "
        f"controller order {K.nstates} (synthesis calls {syn['synthesis_call_s']:.1f} s)")

    # 5. robust stability
    t = time.perf_counter()
    test = rb.SmallGainTest(mg.actuated_plant(Gn, controls) if actuators else Gn, W_A, rates, surfaces, controls,
                            outputs)
    rs = test.check(K)
    times["5 robust stability"] = time.perf_counter() - t
    log(f"small gain: peak {rs.peak:.4f} at {rs.frequency:.3g} rad/s, margin {1 / rs.peak:.3f}, "
        f"nominal closed loop max real part {rs.max_real_pole:.4g}")

    # 6. balanced truncation: the paper's small-gain criterion, or (max_order given) the input disk margin
    t = time.perf_counter()
    key = Cache.key("reduction", key, max_order, margin_target, "cap")
    red = cache.get(key)
    if red is None:
        if max_order is None:
            curve = rd.reduction_curve(K, test)
            low = curve.lowest_order
            red = {"orders": [int(o) for o in curve.orders], "margins": [float(m) for m in curve.margins],
                   "lowest": low, "K_red": pack_ss(curve.controller(low) if low is not None else K),
                   "criterion": "small gain (Eq. 30)"}
        else:
            dm = lambda k: mg.loop_margins(Gn, dz.discretise(k, 1.0 / dz.RATE_HZ), controls, outputs,
                                           output=False, omega=mg.default_grid(1.0 / dz.RATE_HZ, 150)).input.alpha
            res_red = rd.reduce_by_margin(K, dm, max_order, margin_target)
            red = {"orders": res_red["orders"], "margins": res_red["margins"], "lowest": res_red["order"],
                   "K_red": pack_ss(res_red["K"]), "criterion": res_red["criterion"]}
        cache.put(key, red)
    low = red["lowest"]
    K_red = unpack_ss(red["K_red"])
    rs_red = test.check(K_red)
    times["6 reduction"] = time.perf_counter() - t
    log(f"balanced truncation ({red['criterion']}): order {K_red.nstates} (paper: 61), small-gain margin "
        f"{1 / rs_red.peak:.3f}")
    W_fit = wt.diagonal([relabel(bound.weight, f"zA_{u}", u) for u in surfaces], name="W_A_fit")
    rs_sampled = rb.SmallGainTest(Gn, W_fit, rates, surfaces, controls, outputs).check(K_red)

    # 7. outer loops: bank gain by root locus on the second-order model xi_bank -> Phi_main
    t = time.perf_counter()
    # the path as flown (autopilot.guidance default yaw_feedback='coordinated': plain yaw-rate feedback,
    # the coordinated-turn reference being a feedforward), and with the paper's washout for comparison
    # the loop analyses use the plant the law was designed on (with the actuators if ``actuators``)
    G_loop = mg.actuated_plant(Gn, controls) if actuators else Gn
    g_bank = bank_path(lm, af, G_loop, G_loop, D_u, D_e, K_red, controls, outputs, washout_s=None)
    g_bank_wo = bank_path(lm, af, G_loop, G_loop, D_u, D_e, K_red, controls, outputs)
    g2 = pbl.second_order_model(g_bank)
    choice = pbl.choose_bank_gain(g2, png=out_dir / "root_locus_bank.png")
    k_stable = full_order_bank_limit(g_bank)
    k_stable_wo = full_order_bank_limit(g_bank_wo)
    bank = bank_gain_by_response(g_bank, k_max=k_stable)
    if "phi" in outputs:  # the law holds the bank: the turn loop replaces the PI bank loop (8a)
        pi = {"kp": 0.0, "ki": 0.0, "heading_k": None, "criterion_met": None, "rise_s": None,
              "overshoot_pct": None, "max_real": None, "note": "not used: the law holds the bank (turn loop, 8a)"}
    else:
        lat = lateral_paths(lm, af, G_loop, G_loop, D_u, D_e, K_red, controls, outputs)
        pi = heading_gain_search(lat, af.design_point.airspeed_m_s)
    times["7 outer loops"] = time.perf_counter() - t
    log(f"bank gain: root locus on the reduced model (order {g2.nstates}) gives {choice.gain:.3g} 1/s "
        f"(criterion {'met' if choice.criterion_met else 'NOT met'}; paper 2); the full-order integral bank "
        f"loop adds no unstable pole up to {k_stable:.3g} 1/s ({k_stable_wo:.3g} with the washout); "
        f"by its step response {bank['gain']:.3g} 1/s (rise {bank['rise_s']} s, overshoot "
        f"{bank['overshoot_pct']} %); PI with the heading law and the coordinated yaw reference: kp {pi['kp']:.3g}, ki {pi['ki']:.3g} 1/s (criterion "
        f"{'met' if pi['criterion_met'] else 'NOT met'}: rise {pi['rise_s']} s, overshoot {pi['overshoot_pct']} %, "
        f"max real part {pi['max_real']} 1/s, heading step response)")

    # 8. discretisation
    t = time.perf_counter()
    K_d = dz.discretise(K_red, dt=1.0 / dz.RATE_HZ)
    G_cl = rb._sub(G_loop, outputs, controls)
    rho_d = dz.closed_loop_spectral_radius(G_cl, order_controller(K_d, controls, outputs))
    times["8 discretisation"] = time.perf_counter() - t
    log(f"Tustin at {dz.RATE_HZ:g} Hz: discrete closed-loop spectral radius {rho_d:.6f}")

    # 8a. with the bank held by the law: the turn loop (xi_bank from the yaw-rate error) and the heading
    # gain, chosen by flying the flight code's outer loops on the discrete inner closed loop
    turn = None
    if "phi" in outputs:
        t = time.perf_counter()
        from autopilot.params import ParamStore

        paths = hd.lateral_paths(Gn, K_d, D_e, controls, outputs, f"Phi_{af.root_index + 1}")
        # with the airframe's parameter defaults (params/airframes/NAME.parm), the outer loops it will fly
        turn = hd.choose_turn_gains(paths, ParamStore.for_airframe(af.name), af.design_point.airspeed_m_s,
                                    af.n * af.wing.span_m / 2.0, **(turn_grids or {}))
        times["8a turn loop"] = time.perf_counter() - t
        log(f"turn loop: xi_bank = {turn['yaw_ff']:.3g} r_cmd + {turn['yaw_kp']:.3g} e_r + {turn['yaw_ki']:.3g} "
            f"int e_r, heading gain {turn['heading_k']:.3g} (limits {'met' if turn['criterion_met'] else 'NOT met'}): "
            f"S3 within 2 deg after {turn['s3']['settle_s']} s, overshoot {turn['s3']['overshoot_deg']:.2f} deg, "
            f"yaw rate {turn['s3']['yaw_rate_max_deg_s']:.3f} deg/s; reversal yaw rate "
            f"{turn['reversal']['yaw_rate_max_deg_s']:.3f} deg/s")

    # 8b. disk margins of the sampled loop (actuators, ZOH at the law's rate) and of the LQR baseline
    t = time.perf_counter()
    lm_law = mg.loop_margins(Gn, K_d, controls, outputs)
    lm_full = mg.loop_margins(Gn, dz.discretise(K, 1.0 / dz.RATE_HZ), controls, outputs, output=False)
    key_lqr = Cache.key("lqr", af.config_hash, repr(lq.BRYSON_STATE_MAX))
    lqr_rec = cache.get(key_lqr)
    if lqr_rec is None:
        K_lqr, lqr_poles = lq.bryson_lqr(Gn, controls)
        plant_x, law_x = lq.state_feedback_loop(Gn, K_lqr, controls, 1.0 / dz.RATE_HZ)
        lm_lqr = mg.loop_margins(plant_x, law_x, controls, list(plant_x.output_labels))
        lqr_rec = {"summary": lm_lqr.summary(), "max_real": float(lqr_poles.real.max()),
                   "omega": lm_lqr.input.omega, "sigma_s": lm_lqr.input.sigma_s, "mu": lm_lqr.input.mu_upper}
        cache.put(key_lqr, lqr_rec)
    times["8b disk margins"] = time.perf_counter() - t
    env_rows = None
    if envelope:  # 8c. the law over the envelope: re-trimmed operating points, perturbed airframes
        from . import envelope as en

        t = time.perf_counter()
        env_rows = en.envelope_margins(af, K_d, controls, outputs, mapper=mapper)
        times["8c envelope"] = time.perf_counter() - t
        # a case that does not trim has no figures (NaN): None in the summary (JSON), left out of the minima
        env_rows = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()}
                    for r in env_rows]
        done = [r for r in env_rows if r.get("error") is None] or env_rows[:1]
        worst = min(done, key=lambda r: r["disk_margin_input"])
        untrimmed = [r["case"] for r in env_rows if r.get("error") is not None]
        log(f"envelope ({en.MARGIN_CASES_DOC}): {sum(r['stable'] for r in env_rows)} of {len(env_rows)} stable, "
            f"input disk margin >= {worst['disk_margin_input']:.3f} ({worst['case']}), output >= "
            f"{min(r['disk_margin_output'] for r in done):.3f}, nu-gap <= "
            f"{max(r['nu_gap_pointwise'] for r in done):.3f} (b {env_rows[0]['b_PK_nominal']:.3f})"
            + (f"; not trimmed: {', '.join(untrimmed)}" if untrimmed else ""))
    dmi, dmo = lm_law.input, lm_law.output
    log(f"disk margins (sampled loop, actuators): input {dmi.alpha:.3f} at {dmi.frequency:.3g} rad/s "
        f"{dmi.worst_channels()}, unstructured {dmi.unstructured_alpha:.3f}, input sensitivity peak "
        f"{dmi.sensitivity_peak:.3g} at {dmi.sensitivity_peak_frequency:.3g} rad/s; output {dmo.alpha:.3f} at "
        f"{dmo.frequency:.3g} rad/s {dmo.worst_channels()}; full order input {lm_full.input.alpha:.3f}; LQR "
        f"input {lqr_rec['summary']['disk_margin_input']:.3f}, output {lqr_rec['summary']['disk_margin_output']:.3f}")

    # report
    t = time.perf_counter()
    cl_poles = rb.closed_loop_poles(rb._sub(G_loop, outputs, controls), order_controller(K_red, controls, outputs))
    summary = {
        "airframe": af.name, "config_hash": af.config_hash, "gamma": syn["gamma"], "full_order": int(K.nstates),
        "reduced_order": int(K_red.nstates), "robust_peak": float(rs_red.peak), "robust_peak_full": float(rs.peak),
        "closed_loop_max_real": float(cl_poles.real.max()), "uncertain_A": int(unc["n_a"]),
        "uncertain_B": int(unc["n_b"]), "samples": int(unc["n_models"]), "w_a_bounds_samples": bool(bound.bounded),
        "envelope_over_w_a": factor, "sampled_bound": bound.kind, "robust_peak_sampled": float(rs_sampled.peak),
        "a_reading": a_reading, "gamma_opt": syn["gamma_opt"], "gamma_factor": gamma_factor,
        "closed_loop_norm_grid": syn["closed_loop_norm"], "regularisation": regularisation,
        "output_readings": {y: wt.output_reading(y, a_reading) for y in outputs},
        "steady_error_bound": {y: _steady_error_bound(y, a_reading) for y in outputs},
        "integral_outputs": [y for y in outputs if _steady_error_bound(y, a_reading) < 1.0],
        "threshold": {"value": 0.1, "applied_to": "SI entries of A and B (not normalised)"},
        "range_of_interest": RANGE_OF_INTEREST,
        "design_choices": dict(DESIGN_CHOICES, a_reading=READING_CHOICES[a_reading]
                               + ("; rules overridden by the caller" if sensitivity is not None else ""),
                               gusts="fronts: the tail meets a gust tail arm / V after the wing (first-order Pade)"
                               if gust_front else "uniform vertical wind on the whole aircraft",
                               main_elevator_weight=f"W_u of elevator_{af.root_index + 1} x {main_elevator_weight:g}"),
        "slow_pole": {"value": float(cl_poles.real.max()), "weight_spectral_factor_zero": _weight_slow_zero(),
                      "explanation": SLOW_POLE_NOTE},
        "bank_gain": float(bank["gain"]), "bank_gain_root_locus": float(choice.gain),
        "bank_kp": float(pi["kp"]), "bank_ki": float(pi["ki"]), "bank_pi_response": pi,
        "heading_k": float(pi["heading_k"] if turn is None else turn["heading_k"]),
        **({} if turn is None else {"yaw_kp": float(turn["yaw_kp"]), "yaw_ki": float(turn["yaw_ki"]),
                                    "yaw_ff": float(turn["yaw_ff"]), "turn_loop": turn}),
        "bank_gain_full_order_stable_max_washout": float(k_stable_wo),
        "bank_gain_root_locus_order": int(g2.nstates), "bank_step_response": bank, "bank_gain_paper": pbl.K_BANK_PAPER,
        "bank_gain_criterion_met": bool(choice.criterion_met), "bank_gain_full_order_stable_max": float(k_stable), "discrete_spectral_radius": float(rho_d),
        "sample_time_s": 1.0 / dz.RATE_HZ, "plant_states": int(G.nstates), "inputs": controls,
        "trim_controls": [float(c) for c in lm.trim.controls], "control_names": list(model.control_names),
        "trim_alpha_rad": float(lm.trim.alpha_rad), "trim_airspeed_m_s": float(lm.trim.airspeed_m_s),
        "trim_altitude_m": float(lm.trim.altitude_m),
        "disturbances": disturbances, "outputs": outputs, "open_loop_unstable": int(np.sum(G.poles().real > 1e-9)),
        "margin_vs_order": {"orders": red["orders"], "margins": red["margins"], "criterion": red["criterion"]},
        **{k: v for k, v in lm_law.summary().items() if k not in ("input", "output")},
        "disk_margins": {"input": dmi.summary(), "output": dmo.summary(),
                         "full_order_input": lm_full.input.summary(), "target_input": margin_target,
                         "loop": "sampled at the law's rate: plant with actuators (2nd order 18.95 rad/s, zeta 0.7; "
                                 "thrust 0.5 s) by ZOH, the exported discrete law; no extra compute delay "
                                 "(commands from the samples at t are applied over [t, t + dt])"},
        "lqr_baseline": dict(lqr_rec["summary"], closed_loop_max_real=lqr_rec["max_real"],
                             weights="Bryson: sitl.design.lqr.BRYSON_STATE_MAX, R = I (normalised inputs)"),
        "design_plant": {"actuators": actuators, "differential_thrust": bool(differential_thrust),
                         "input_weight": [list(r) for r in in_rules],
                         "disk_margin_weight": w_dm, "disk_margin_input_scale": wt.DISK_MARGIN_INPUT_SCALE,
                         "control_boost": [list(r) for r in (control_boost if control_boost is not None
                                                             else wt.CONTROL_BOOST)] if a_reading == "margin" else []},
        "stage_times_s": None,
        "envelope": env_rows,
    }
    G_plot = mg.actuated_plant(Gn_gust, controls) if actuators else Gn_gust  # its gust response: the fronts
    design_plots(out_dir, G_plot, K_red, W_S, W_u, unc, bound.weight, red, cl_poles, controls, outputs, af)
    margin_plot(out_dir, lm_law, lqr_rec, af)
    times["report"] = time.perf_counter() - t
    if export:
        summary_export = {k: v for k, v in summary.items() if k not in ("margin_vs_order",)}
        summary_export["disk_margins"] = {k: v for k, v in summary["disk_margins"].items()}
        nc = len(controls)
        path = ex.save_controller(af.name, K_d, D_u[:nc, :nc], D_e, summary_export, af.config_hash, af.name,
                                  folder=export_dir)
        summary["controller_file"] = str(path)
    times["total"] = time.perf_counter() - t0
    summary["stage_times_s"] = {k: round(v, 2) for k, v in times.items()}
    summary["synthesis_call_s"] = round(syn["synthesis_call_s"], 2)
    for name, text in (("summary.json", json.dumps(summary, indent=1)), ("report.md", vd.markdown(summary))):
        with atomic_write(out_dir / name, "w") as fh:  # report.md: the metric table with its verdict column
            fh.write(text)
    log(f"design verdict: {vd.verdict(vd.rows(summary))} ({out_dir / 'report.md'})")
    return summary


def _steady_error_bound(y: str, a_reading: str) -> float:
    """Steady error bound (normalised) of output y implied by its sensitivity weight."""
    if a_reading in wt.TABLE_READINGS:
        return wt.shaped_steady_error_bound(y, a_reading)
    return wt.steady_error_bound(100.0, wt.output_reading(y, a_reading))


def _hinf_norm_grid(sys: ct.StateSpace, omega: np.ndarray = np.logspace(-4, 4, 800)) -> float:
    """sup sigma_max over a log grid (a check of the achieved gamma, not a certified norm)."""
    return float(np.linalg.svd(rb.freqresp(sys, omega), compute_uv=False)[:, 0].max())


