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

Design configuration (the defaults of :func:`run_design`; every choice is also written to summary.json
under ``design_choices``; the paper-literal runs are ``a_reading='as_printed'`` or ``'inverse'`` with
``gamma_factor=None``):

* Weights (``a_reading='margin'``, the default since the input disk margin became the design target):
  the output weights of 'robust' (no yaw-rate hold through the rudder at DC), Eq. 28 (thrust as in
  'shaped'), Eq. 30, and a disk-margin channel (weights.DISK_MARGIN_WEIGHT, DISK_MARGIN_INPUT_SCALE;
  synthesis.with_disk_margin_channel): input disturbances at the 22 law outputs and the output
  w (S_i - I/2), so that gamma bounds the input disk margin from below. The synthesis plant carries the
  actuator models (margins.actuated_plant: second order 18.95 rad/s, zeta 0.7 on every surface channel,
  0.5 s on thrust). The balanced truncation keeps the input disk margin of the sampled loop
  (``margin_target``, order ``max_order`` = 61); the disk margins of the exported law (input and
  output, margins.loop_margins: actuators, ZOH at 100 Hz, the discrete law), of the full-order law and
  of a Bryson full-state LQR (lqr.py) are in summary.json (``disk_margin_input``, ``disk_margins``,
  ``lqr_baseline``) and input_sensitivity.png. The heading gain is designed with the PI bank gains
  (:func:`heading_gain_search`, exported as ``heading_k``): without the yaw-rate hold the formation
  coordinates its turns only below ~0.02 rad/s. Findings and figures: docs/design-notes.md.
* Weights (``a_reading='shaped'``, the default before 'margin', after the turbulence and pitch-step divergences of the
  'mixed' law): weights.SHAPED_SENSITIVITY - rates as printed; the formation yaw rate held at DC (DC gain
  20, 0.1 rad/s); the 17 shape differences integral-like (DC gain 100, 1 rad/s, peak 2); theta_left/right
  DC 100 at 0.5 rad/s; V DC 100 at 0.05 rad/s; thrust control weight Eq. 28 at 0.5 rad/s times 10. Cause
  of the divergences (tools/inner_loop_truth_flight.py, perfect feedback, so not the estimator): with the
  shape differences 'as printed' (DC weight 0.01) nothing held the wing shape at low frequency (1 deg of
  bank difference in 0.03 m/s rms turbulence, 45 deg within 15 s at 0.3 m/s), and the V channel at
  5 rad/s drove the thrust to 0 / 100 N within seconds. hale10: gamma_opt 22.2, order 171, small-gain
  peak against Eq. 30 6.97 at 0.125 rad/s: NOT robustly stable in that sense, so balanced truncation
  stops at the full order. The peak is one direction, the rudder's response to the yaw rate and the
  roll rates: the common rudder moves the formation's yaw rate by only 0.13-0.18 (normalised) at
  0.05-0.1 rad/s, where |w_a| is 0.7-0.9, so the yaw-rate hold this reading needs (without it the
  formation does not coordinate its turns and the heading loop is unstable) cannot pass the test.
  demo3 (rudder -> r 37-42 normalised): small-gain peak 0.41, order 59 -> 33.
* ``a_reading='robust'`` (weights.ROBUST_SENSITIVITY): 'shaped' without the yaw-rate hold and with a
  pitch hold of DC gain 3.3. hale10: gamma_opt 19.4, peak 0.92, balanced truncation to 86 states
  (margin 1.03), and the paper's root locus on the second-order model gives K_bank = 2.61 (criterion
  met; paper 2). But its linear heading loop is unstable for every PI bank gain (the formation yaws
  against its bank: r/Phi_main ~ 0 at low frequency instead of g/V), so no bank gains are exported;
  flown with the integral bank law at 0.56 1/s it turns 24 of 30 deg in 400 s with a 0-3 deg bank
  limit cycle. A design-study option, not the flown default. Other weights tried on hale10 (synthesis
  at 1.2 gamma_opt, peak against Eq. 30): the yaw-rate hold at 0.03 / 0.01 rad/s: 5.9 / 3.6; the rudder
  penalised x10 in W_u: 7.5; the surface uncertainty channel weighted x20 in the synthesis: 3.0, x1000
  (performance ignored): 0.82; the gust inputs scaled x0.1: 2.7.
  The 'mixed' reading of before: inverse on theta_left, theta_right and V, as printed on the rest
  (hale10 gamma_opt 3.50, peak 0.55, but it diverged in 0.3 m/s turbulence).
* Synthesis: sb10ad finds gamma_opt; the controller is the sb10fd central controller at 1.2 gamma_opt
  (``gamma_factor``). With the 'mixed' weights the near-optimal central controller is ill-conditioned
  and, on hale10, not robust against Eq. 30 (small-gain peak 1.71); at 1.2 gamma_opt the peak is 0.55.
* No regularisation (``regularisation=0``): the rank conditions hold on both airframes.
* Uncertainty: range of interest :data:`RANGE_OF_INTEREST` (Latin hypercube around trim); the 0.1
  threshold is applied to the SI (unnormalised) entries of A and B; synthesis and the small-gain test
  use Eq. 30 as the paper does (the sampled envelope exceeds it; reported, not used).
* The slowest closed-loop pole (-0.004975 1/s, identical for every reading, gamma and airframe) is
  not a plant mode: it is the stable zero of the spectral factor of the surface-channel control
  penalty, W_u(s)^~ W_u(s) + w_a(s)^~ w_a(s) = 0 at s = -0.0049751 (|W_u(0)| = 0.1 meets
  |w_a(jw)| ~ w/0.05 at w = 0.005). The H-infinity controller places it there; its eigenvector lies
  ~95 % in controller states, and removing the controller mode just moves a neighbouring one there.
  It is not the spiral/heading mode (heading is not one of the 4 N + 4 design states; the spiral mode
  is stabilised) and it is not unobservable: in the closed loop [r; d] -> [y; u] its residue is
  0.04-0.4 (normalised), a slow tail of a few % of the responses with a 200 s time constant. It is
  kept (requirement "max real part < -0.02" is therefore NOT met): moving it means changing Eq. 28's
  DC gain or Eq. 30's low corner, i.e. leaving the paper's weights; balanced truncation keeps it
  (reduced hale10 controller: -0.0047 +- 0.0006j).
* Bank loop: analysed on the full-order inner closed loop with plain yaw-rate feedback, as the autopilot
  flies it (guidance ``yaw_feedback='coordinated'``). The paper's integral law alone around the path
  xi_bank -> Phi_main: stable nowhere on the grid for the committed laws (integral action on r leaves a
  slow real divergence, hale10 +0.0017 1/s); with the washout up to 0.004 (the earlier 'mixed' law).
  The flown gains come from :func:`heading_pi_by_response`: the linear heading loop (heading law,
  PI bank loop, coordinated yaw reference, psi' = r) on grids capped by what flew
  (:data:`BANK_KP_GRID`); exported as ``bank_kp``, ``bank_ki`` (hale10 0.02 / 0, demo3 0 / 0) and used by
  the flight code; flown, hale10 turns 95 deg at up to 0.53 deg/s. The paper's root locus on the
  second-order 'matchdc' model is still drawn and reported (``bank_gain_root_locus``); it does not
  predict the full-order loop.
* Discrete check: the discrete law keeps its sample time through :func:`_order_controller` (before,
  it was dropped, the check sampled the plant with dt = 0 and reported a spurious radius of 1.01);
  the true 100 Hz closed-loop spectral radius is exp(-0.004975 x 0.01) = 0.99995 (the slow pole).
  Controller poles above the Nyquist band (~1000-1700 rad/s, from W_S) are left to Tustin, which
  maps them inside the unit circle.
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
from autopilot.interface.channels import thrust_side
from sitl.plant import FlightModel
from sitl.analysis.linearize import jacobians, linearize, paper_state_names
from . import discretise as dz
from autopilot.interface import controller_file as ex
from . import lqr as lq
from . import margins as mg
from . import normalise as nm
from . import heading as hd
from . import outer_loops as ol
from . import reduction as rd
from . import robustness as rb
from . import synthesis as sy
from . import uncertainty as un
from . import weights as wt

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


def _rename_output(name: str, af: Airframe) -> str:
    m, r = af.root_index + 1, af.formation.right_pitch_reference
    table = {f"r_{m}": "r", f"Theta_{m}": "theta_left", f"Theta_{r}": "theta_right", f"V_{m}": "V"}
    if name in table:
        return table[name]
    if name.startswith("dPhi_"):
        return "dphi_" + name[5:]
    if name.startswith("dTheta_"):
        return "dtheta_" + name[7:]
    return name


DIFFERENTIAL_THRUST = False
"""Whether the law has the differential-thrust input ``thrust_diff`` (N; thrust_k += s_k thrust_diff with
the side s_k = -1/+1 of :func:`autopilot.interface.channels.thrust_side`) beside the common thrust; the
engines' 0.5 s lag is in the design plant. Off by default: on hale10 it lowered the input disk margin or
flew the turns worse on the nonlinear plant (the comparison: docs/design-notes.md, "Differential thrust");
``mba design --differential-thrust`` designs with it."""


def law_input_names(n: int, differential_thrust: bool = DIFFERENTIAL_THRUST) -> list[str]:
    """The law's inputs in order: elevator_1..n, aileron_1..n, rudder, thrust[, thrust_diff]."""
    names = [f"elevator_{k + 1}" for k in range(n)] + [f"aileron_{k + 1}" for k in range(n)] + ["rudder", "thrust"]
    return names + (["thrust_diff"] if differential_thrust else [])


def control_map(n: int, physical_inputs: list[str], differential_thrust: bool = DIFFERENTIAL_THRUST
                ) -> tuple[np.ndarray, list[str]]:
    """Matrix M (5 N + N, n_law + N) from the law's inputs (:func:`law_input_names`) and the N vertical
    gusts to the physical inputs: B_law = B_phys M."""
    idx = {s: i for i, s in enumerate(physical_inputs)}
    names = law_input_names(n, differential_thrust)
    n_law = len(names)
    names += [f"w_gust_{k + 1}" for k in range(n)]
    side = thrust_side(n)
    M = np.zeros((len(physical_inputs), len(names)))
    for k in range(n):
        M[idx[f"elevator_{k + 1}"], k] = 1.0
        M[idx[f"flap_right_{k + 1}"], n + k] = 0.5  # xi = eta_R - eta_L: eta_R = +xi/2, eta_L = -xi/2
        M[idx[f"flap_left_{k + 1}"], n + k] = -0.5
        M[idx[f"rudder_{k + 1}"], 2 * n] = 1.0
        M[idx[f"thrust_{k + 1}"], 2 * n + 1] = 1.0
        if differential_thrust:
            M[idx[f"thrust_{k + 1}"], 2 * n + 2] = side[k]
        M[idx[f"wind_d_{k + 1}"], n_law + k] = 1.0
    return M, names


BANK_OUTPUT = True
"""The design plant has the main aircraft's bank angle as an output (``phi``, rad): the inner loop holds
the bank the heading law commands, with every surface, instead of an outer bank loop through the
left/right pitch difference alone."""


def inner_loop_plant(lm, af: Airframe, bank_output: bool = BANK_OUTPUT,
                     differential_thrust: bool = DIFFERENTIAL_THRUST) -> ct.StateSpace:
    """The design plant (physical units, named) from the reduced linear model: inputs the law's
    (:func:`law_input_names`) then the gusts ``w_gust_k``; ``bank_output``: with the main aircraft's bank
    angle Phi_main as the last output ``phi`` (rad)."""
    red = lm.reduced
    M, names = control_map(af.n, list(red.input_labels), differential_thrust)
    outs = [_rename_output(y, af) for y in red.output_labels]
    C, D = red.C, red.D @ M
    if bank_output:
        C = np.vstack([C, np.eye(1, red.nstates, list(red.state_labels).index(f"Phi_{af.root_index + 1}"))])
        D = np.vstack([D, np.zeros((1, D.shape[1]))])
        outs = outs + ["phi"]
    return ct.ss(red.A, red.B @ M, C, D, states=list(red.state_labels), inputs=names, outputs=outs,
                 name=f"{af.name}_inner")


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
               differential_thrust: bool = DIFFERENTIAL_THRUST, mapper=map, log=print) -> dict:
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
    a Dask cluster's); ``differential_thrust``: the law has the input thrust_diff (:data:`DIFFERENTIAL_THRUST`)."""
    if gamma_factor is not None and gamma_factor < 1.0:
        raise ValueError(f"gamma_factor must be >= 1 (or None for the optimum), got {gamma_factor}")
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
    Gn, D_u, D_e = nm.normalise(G, nm.PAPER_INPUT_MAX, nm.PAPER_OUTPUT_MAX)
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
    W_u = wt.design_control_weights(controls, a_reading, boost=control_boost)
    in_rules = (wt.INPUT_WEIGHT if input_weight is None else input_weight) if a_reading == "margin" else ()
    G_design = mg.actuated_plant(Gn, controls) if actuators else Gn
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
    W_A = wt.diagonal([_relabel(w_a_siso, f"zA_{u}", u) for u in surfaces], name="W_A")

    # 4. synthesis
    t = time.perf_counter()
    key = Cache.key("synthesis", af.config_hash, a_reading, gamma_factor, regularisation,
                    repr(sensitivity or (wt.reading_table(a_reading) if a_reading in wt.TABLE_READINGS else None)),
                    wt.THRUST_BANDWIDTH, wt.THRUST_WEIGHT_GAIN, actuators, repr(in_rules),
                    repr(control_boost if control_boost is not None else wt.CONTROL_BOOST), gamma_start, gtol, w_dm,
                    wt.DISK_MARGIN_INPUT_SCALE, differential_thrust)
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
        syn = {"K": _pack(result.K), "gamma": float(result.gamma), "gamma_opt": gamma_opt,
               "synthesis_call_s": time.perf_counter() - t_syn, "sb10ad_s": t_opt,
               "closed_loop_norm": cl_norm}
        cache.put(key, syn)
    K = _unpack(syn["K"])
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
                   "lowest": low, "K_red": _pack(curve.controller(low) if low is not None else K),
                   "criterion": "small gain (Eq. 30)"}
        else:
            dm = lambda k: mg.loop_margins(Gn, dz.discretise(k, 1.0 / dz.RATE_HZ), controls, outputs,
                                           output=False, omega=mg.default_grid(1.0 / dz.RATE_HZ, 150)).input.alpha
            res_red = rd.reduce_by_margin(K, dm, max_order, margin_target)
            red = {"orders": res_red["orders"], "margins": res_red["margins"], "lowest": res_red["order"],
                   "K_red": _pack(res_red["K"]), "criterion": res_red["criterion"]}
        cache.put(key, red)
    low = red["lowest"]
    K_red = _unpack(red["K_red"])
    rs_red = test.check(K_red)
    times["6 reduction"] = time.perf_counter() - t
    log(f"balanced truncation ({red['criterion']}): order {K_red.nstates} (paper: 61), small-gain margin "
        f"{1 / rs_red.peak:.3f}")
    W_fit = wt.diagonal([_relabel(bound.weight, f"zA_{u}", u) for u in surfaces], name="W_A_fit")
    rs_sampled = rb.SmallGainTest(Gn, W_fit, rates, surfaces, controls, outputs).check(K_red)

    # 7. outer loops: bank gain by root locus on the second-order model xi_bank -> Phi_main
    t = time.perf_counter()
    # the path as flown (autopilot.guidance default yaw_feedback='coordinated': plain yaw-rate feedback,
    # the coordinated-turn reference being a feedforward), and with the paper's washout for comparison
    # the loop analyses use the plant the law was designed on (with the actuators if ``actuators``)
    G_loop = mg.actuated_plant(Gn, controls) if actuators else Gn
    g_bank = _bank_path(lm, af, G_loop, G_loop, D_u, D_e, K_red, controls, outputs, washout_s=None)
    g_bank_wo = _bank_path(lm, af, G_loop, G_loop, D_u, D_e, K_red, controls, outputs)
    g2 = ol.second_order_model(g_bank)
    choice = ol.choose_bank_gain(g2, png=out_dir / "root_locus_bank.png")
    k_stable = full_order_bank_limit(g_bank)
    k_stable_wo = full_order_bank_limit(g_bank_wo)
    bank = bank_gain_by_response(g_bank, k_max=k_stable)
    if "phi" in outputs:  # the law holds the bank: the turn loop replaces the PI bank loop (8a)
        pi = {"kp": 0.0, "ki": 0.0, "heading_k": None, "criterion_met": None, "rise_s": None,
              "overshoot_pct": None, "max_real": None, "note": "not used: the law holds the bank (turn loop, 8a)"}
    else:
        lat = _lateral_paths(lm, af, G_loop, G_loop, D_u, D_e, K_red, controls, outputs)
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
    rho_d = dz.closed_loop_spectral_radius(G_cl, _order_controller(K_d, controls, outputs))
    times["8 discretisation"] = time.perf_counter() - t
    log(f"Tustin at {dz.RATE_HZ:g} Hz: discrete closed-loop spectral radius {rho_d:.6f}")

    # 8a. with the bank held by the law: the turn loop (xi_bank from the yaw-rate error) and the heading
    # gain, chosen by flying the flight code's outer loops on the discrete inner closed loop
    turn = None
    if "phi" in outputs:
        t = time.perf_counter()
        from autopilot.params import ParamStore

        paths = hd.lateral_paths(Gn, K_d, D_e, controls, outputs, f"Phi_{af.root_index + 1}")
        turn = hd.choose_turn_gains(paths, ParamStore(), af.design_point.airspeed_m_s, af.n * af.wing.span_m / 2.0)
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
        worst = min(env_rows, key=lambda r: r["disk_margin_input"])
        log(f"envelope ({en.MARGIN_CASES_DOC}): {sum(r['stable'] for r in env_rows)} of {len(env_rows)} stable, "
            f"input disk margin >= {worst['disk_margin_input']:.3f} ({worst['case']}), output >= "
            f"{min(r['disk_margin_output'] for r in env_rows):.3f}, nu-gap <= "
            f"{max(r['nu_gap_pointwise'] for r in env_rows):.3f} (b {env_rows[0]['b_PK_nominal']:.3f})")
    dmi, dmo = lm_law.input, lm_law.output
    log(f"disk margins (sampled loop, actuators): input {dmi.alpha:.3f} at {dmi.frequency:.3g} rad/s "
        f"{dmi.worst_channels()}, unstructured {dmi.unstructured_alpha:.3f}, input sensitivity peak "
        f"{dmi.sensitivity_peak:.3g} at {dmi.sensitivity_peak_frequency:.3g} rad/s; output {dmo.alpha:.3f} at "
        f"{dmo.frequency:.3g} rad/s {dmo.worst_channels()}; full order input {lm_full.input.alpha:.3f}; LQR "
        f"input {lqr_rec['summary']['disk_margin_input']:.3f}, output {lqr_rec['summary']['disk_margin_output']:.3f}")

    # report
    t = time.perf_counter()
    cl_poles = rb.closed_loop_poles(rb._sub(G_loop, outputs, controls), _order_controller(K_red, controls, outputs))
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
                               + ("; rules overridden by the caller" if sensitivity is not None else "")),
        "slow_pole": {"value": float(cl_poles.real.max()), "weight_spectral_factor_zero": _weight_slow_zero(),
                      "explanation": SLOW_POLE_NOTE},
        "bank_gain": float(bank["gain"]), "bank_gain_root_locus": float(choice.gain),
        "bank_kp": float(pi["kp"]), "bank_ki": float(pi["ki"]), "bank_pi_response": pi,
        "heading_k": float(pi["heading_k"] if turn is None else turn["heading_k"]),
        **({} if turn is None else {"yaw_kp": float(turn["yaw_kp"]), "yaw_ki": float(turn["yaw_ki"]),
                                    "yaw_ff": float(turn["yaw_ff"]), "turn_loop": turn}),
        "bank_gain_full_order_stable_max_washout": float(k_stable_wo),
        "bank_gain_root_locus_order": int(g2.nstates), "bank_step_response": bank, "bank_gain_paper": ol.K_BANK,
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
    _plots(out_dir, G_loop, K_red, W_S, W_u, unc, bound.weight, red, cl_poles, controls, outputs, af)
    _margin_plot(out_dir, lm_law, lqr_rec, af)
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
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _steady_error_bound(y: str, a_reading: str) -> float:
    """Steady error bound (normalised) of output y implied by its sensitivity weight."""
    if a_reading in wt.TABLE_READINGS:
        return wt.shaped_steady_error_bound(y, a_reading)
    return wt.steady_error_bound(100.0, wt.output_reading(y, a_reading))


def _bank_loop(g_bank: ct.StateSpace, k: float) -> ct.StateSpace:
    """Phi_cmd -> Phi_main with dxi/dt = k (Phi_cmd - Phi) around the path xi_bank -> Phi_main."""
    return ct.feedback(ct.series(ct.ss([[0.0]], [[1.0]], [[k]], [[0.0]]), g_bank), 1)


def full_order_bank_limit(g_bank: ct.StateSpace, gains=None, tol: float = 1e-4) -> float:
    """Largest gain of the grid (1/s) of the first interval of gains for which the bank loop
    dxi/dt = k (Phi_cmd - Phi) closed around the full-order path xi_bank -> Phi_main adds no instability
    (see :func:`bank_gain_interval`); 0 if none."""
    return bank_gain_interval(g_bank, gains, tol)[1]


def bank_gain_interval(g_bank: ct.StateSpace, gains=None, tol: float = 1e-4) -> tuple[float, float]:
    """(lowest, highest) gain (1/s) of the first interval of the grid whose full-order bank loop adds no
    instability: its largest real part stays below max(0, that of the path) + ``tol`` ((0, 0) if none).
    With the washout the path keeps a slow divergence (hale10: ~+0.0016 1/s, a yaw/heading mode that
    Phi_main feedback does not reach; the heading law has to), hence the bound relative to the path."""
    gains = np.logspace(-3, 1, 81) if gains is None else np.asarray(gains, float)
    bound = max(0.0, float(np.max(g_bank.poles().real)) if g_bank.nstates else 0.0) + tol
    lo = hi = 0.0
    for k in gains:
        if np.max(np.linalg.eigvals(_bank_loop(g_bank, k).A).real) < bound:
            lo = lo or float(k)
            hi = float(k)
        elif lo:
            break
    return lo, hi


def bank_gain_by_response(g_bank: ct.StateSpace, k_max: float, gains=None, horizon_s: float = 120.0,
                          overshoot_max_pct: float = 20.0) -> dict:
    """The bank-loop gain (1/s) with the fastest 10-90 % rise of Phi_main after a Phi_cmd step among the
    gains up to ``k_max`` whose overshoot stays below ``overshoot_max_pct`` (linear, full order, with
    the washout, over ``horizon_s``); the smallest grid gain if none qualifies."""
    gains = np.logspace(-3, 1, 81) if gains is None else np.asarray(gains, float)
    k_lo, k_hi = bank_gain_interval(g_bank, gains)
    gains = gains[(gains >= k_lo * (1 - 1e-9)) & (gains <= min(k_hi, k_max) * (1 + 1e-9))] if k_hi > 0 else gains[:1]
    t = np.linspace(0.0, horizon_s, 2401)
    best = None
    for k in gains:
        y = np.asarray(ct.step_response(_bank_loop(g_bank, k), t).outputs).reshape(-1)
        final = float(np.mean(y[t >= 0.8 * horizon_s]))
        if not np.isfinite(final) or final <= 0.1:
            continue
        over = 100.0 * (float(y.max()) - final) / final
        if np.any(y >= 0.9 * final) and np.any(y >= 0.1 * final):
            rise = float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)])
        else:
            continue
        row = {"gain": float(k), "rise_s": rise, "overshoot_pct": over, "final": final}
        if over <= overshoot_max_pct and (best is None or rise < best["rise_s"]):
            best = row
    return best or {"gain": float(gains[0]), "rise_s": None, "overshoot_pct": None, "final": None}


def _pack(sys: ct.StateSpace) -> dict:
    """Picklable form of a named state-space system."""
    return {"A": sys.A, "B": sys.B, "C": sys.C, "D": sys.D, "inputs": list(sys.input_labels),
            "outputs": list(sys.output_labels), "dt": sys.dt}


def _unpack(d: dict) -> ct.StateSpace:
    return ct.ss(d["A"], d["B"], d["C"], d["D"], d["dt"], inputs=d["inputs"], outputs=d["outputs"])


def _relabel(w: ct.StateSpace, out: str, inp: str) -> ct.StateSpace:
    return ct.ss(w.A, w.B, w.C, w.D, inputs=[inp], outputs=[out], states=[f"{out}_x{i}" for i in range(w.nstates)])


def _order_controller(K: ct.StateSpace, controls, outputs) -> ct.StateSpace:
    """K with inputs e_<y> in ``outputs`` order and outputs in ``controls`` order; keeps K's sample time
    (rb._sub builds a continuous system: the discrete law lost its dt here before, so the discrete
    closed-loop check sampled the plant with dt = 0 and reported a spurious spectral radius > 1)."""
    k = rb._sub(K, controls, [f"e_{y}" for y in outputs])
    if K.isdtime(strict=True):
        k = ct.ss(k.A, k.B, k.C, k.D, K.dt, inputs=k.input_labels, outputs=k.output_labels, states=k.state_labels,
                  name=k.name)
    return k


BANK_KP_GRID = (0.0, 0.005, 0.01, 0.02, 0.05)
BANK_KI_GRID = (0.0, 0.0005, 0.001, 0.002, 0.005)
"""Grids of the PI bank-gain search, capped at kp 0.05, ki 0.005 1/s by what flew on the nonlinear plant:
the linear full-order loop of hale10 stays stable up to kp 5 (integral alone: 0.126), but in 0.3 m/s
rms turbulence kp 0.2 / ki 0.01 and the integral 0.01 alone diverged within 160 s even with perfect
feedback (the heading law closes a loop around the bank loop that this analysis leaves out), and with
the real estimator (bank errors of 1-3 deg in turbulence) kp 0.5 .. 5 diverged within 70 s in calm air;
kp 0.05 / ki 0.005 flew 300 s of turbulence and the 95 deg turn."""


def bank_pi_by_response(g_bank: ct.StateSpace, kps=BANK_KP_GRID, kis=BANK_KI_GRID, horizon_s: float = 120.0,
                        overshoot_max_pct: float = 20.0, tol: float = 1e-4) -> dict:
    """PI bank law xi_bank = kp e + ki/s e, e = Phi_cmd - Phi_main, on the full-order path: among the grid
    pairs whose loop is stable (max real part < ``tol``; the -0.005 weight artefact stays), whose step
    response settles within 20 % of the command (final value 0.8 .. 1.2) and overshoots by at most
    ``overshoot_max_pct``, the one with the fastest 10-90 % rise. Falls back on the smallest stable
    pair (or kp = ki = 0) with ``criterion_met`` False."""
    t = np.linspace(0.0, horizon_s, 1201)
    best, fallback = None, None
    for kp in kps:
        for ki in kis:
            if kp == 0.0 and ki == 0.0:
                continue
            loop = ct.feedback(ct.series(ct.ss([[0.0]], [[1.0]], [[ki]], [[kp]]), g_bank), 1)
            max_re = float(np.max(np.linalg.eigvals(loop.A).real))
            if max_re >= tol:
                continue
            y = np.asarray(ct.step_response(loop, t).outputs).reshape(-1)
            final = float(np.mean(y[t >= 0.9 * horizon_s]))
            if not np.isfinite(final) or not 0.8 <= final <= 1.2:
                continue
            over = 100.0 * (float(y.max()) - final) / final
            rise = float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)])
            row = {"kp": float(kp), "ki": float(ki), "rise_s": rise, "overshoot_pct": over, "final": final,
                   "max_real": max_re, "criterion_met": True}
            fallback = fallback or dict(row, criterion_met=False)
            if over <= overshoot_max_pct and (best is None or rise < best["rise_s"]):
                best = row
    return best or fallback or {"kp": 0.0, "ki": 0.0, "rise_s": None, "overshoot_pct": None,
                                "final": None, "max_real": None, "criterion_met": False}


def _hinf_norm_grid(sys: ct.StateSpace, omega: np.ndarray = np.logspace(-4, 4, 800)) -> float:
    """sup sigma_max over a log grid (a check of the achieved gamma, not a certified norm)."""
    return float(np.linalg.svd(rb.freqresp(sys, omega), compute_uv=False)[:, 0].max())


def _loop_with_bank_output(af, G, Gn, K, controls, outputs):
    """The loop broken at the law's error input: (main aircraft number, open loop e -> [y; Phi_main] with
    u = K e and y = Gu u, the unit feedback matrix [I 0] from [y; Phi] to e, number of outputs)."""
    m = af.root_index + 1
    names = paper_state_names(af.n, af.root_index)
    c_phi = np.zeros((1, G.nstates))
    c_phi[0, names.index(f"Phi_{m}")] = 1.0
    Gu = rb._sub(Gn, outputs, controls)
    Kc = _order_controller(K, controls, outputs)
    n_y = len(outputs)
    Ka = ct.ss(Kc.A, Kc.B, Kc.C, Kc.D)
    Ga = ct.ss(Gu.A, Gu.B, np.vstack([Gu.C, c_phi]), np.vstack([Gu.D, np.zeros((1, Gu.ninputs))]))
    fb = np.zeros((n_y, n_y + 1))
    fb[:, :n_y] = np.eye(n_y)
    return m, ct.series(Ka, Ga), fb, n_y


def _bank_path(lm, af, G, Gn, D_u, D_e, K, controls, outputs, washout_s: float | None = ol.T_WASHOUT
               ) -> ct.StateSpace:
    """SISO inner closed loop from xi_bank (rad: theta_left,cmd = +xi, theta_right,cmd = -xi) to Phi_main,
    with the yaw-rate feedback through the washout T_D s / (T_D s + 1) as the autopilot flies it by
    default (autopilot.guidance, ``yaw_feedback='washout'``; ``washout_s`` None: plain feedback, which is
    also the path of ``yaw_feedback='coordinated'``, whose yaw reference g sin(Phi_cmd)/V is a
    feedforward that does not change the loop's poles)."""
    m, ol_sys, fb, n_y = _loop_with_bank_output(af, G, Gn, K, controls, outputs)
    if washout_s:
        # washout on r: out = r - x, x' = (r - x) / T_D
        i_r = outputs.index("r")
        b = np.zeros((1, n_y + 1))
        b[0, i_r] = 1.0 / washout_s
        c = np.zeros((n_y, 1))
        c[i_r, 0] = -1.0
        H = ct.ss([[-1.0 / washout_s]], b, c, fb)
    else:
        H = ct.ss([], [], [], fb)
    cl = ct.feedback(ol_sys, H, sign=-1)  # r -> [y; Phi] with e = r - H y
    r = np.zeros((n_y, 1))
    de = np.diag(D_e)
    r[outputs.index("theta_left"), 0] = 1.0 / de[outputs.index("theta_left")]
    r[outputs.index("theta_right"), 0] = -1.0 / de[outputs.index("theta_right")]
    sel = np.zeros((1, n_y + 1))
    sel[0, -1] = 1.0
    sys = ct.ss(cl.A, cl.B @ r, sel @ cl.C, sel @ cl.D @ r, inputs=["xi_bank"], outputs=[f"Phi_{m}"])
    return ct.minreal(sys, verbose=False) if sys.nstates > 0 else sys


def _lateral_paths(lm, af, G, Gn, D_u, D_e, K, controls, outputs) -> ct.StateSpace:
    """Inner closed loop (plain yaw-rate feedback) from [xi_bank (rad), r_ref (rad/s)] to [Phi_main (rad),
    r (rad/s)]: theta_left,cmd = +xi, theta_right,cmd = -xi, the yaw-rate reference r_ref."""
    m, ol_sys, fb, n_y = _loop_with_bank_output(af, G, Gn, K, controls, outputs)
    cl = ct.feedback(ol_sys, ct.ss([], [], [], fb), sign=-1)
    de = np.diag(D_e)
    i_l, i_r, i_y = outputs.index("theta_left"), outputs.index("theta_right"), outputs.index("r")
    r = np.zeros((n_y, 2))
    r[i_l, 0], r[i_r, 0], r[i_y, 1] = 1.0 / de[i_l], -1.0 / de[i_r], 1.0 / de[i_y]
    sel = np.zeros((2, n_y + 1))
    sel[0, -1] = 1.0
    sel[1, i_y] = de[i_y]
    return ct.ss(cl.A, cl.B @ r, sel @ cl.C, sel @ cl.D @ r, inputs=["xi_bank", "r_ref"], outputs=[f"Phi_{m}", "r"])


def heading_loop(paths: ct.StateSpace, kp: float, ki: float, k_psi: float, airspeed_m_s: float) -> ct.StateSpace:
    """psi_cmd -> [psi, Phi_main] with the outer loops of autopilot.guidance (unlimited, linear): heading law
    Phi_cmd = k_psi (psi_cmd - psi), PI bank loop xi = kp e + x_i, x_i' = ki e, e = Phi_cmd - Phi, the
    coordinated-turn yaw reference r_ref = (g / V) Phi_cmd, and psi' = r (small angles)."""
    A, B, C, D = paths.A, paths.B, paths.C, paths.D
    n = A.shape[0]
    c = ol.G / airspeed_m_s
    # u = [xi, r_ref] = N z + m Phi + q psi_cmd,   z = [x, x_i, psi]
    N = np.zeros((2, n + 2))
    N[0, n], N[0, n + 1], N[1, n + 1] = 1.0, -kp * k_psi, -c * k_psi
    mv = np.array([[-kp], [0.0]])
    q = np.array([[kp * k_psi], [c * k_psi]])
    C1 = np.hstack([C[:1], np.zeros((1, 2))])
    den = 1.0 - (D[:1] @ mv).item()
    Cz = (C1 + D[:1] @ N) / den  # Phi = Cz z + dq psi_cmd
    dq = (D[:1] @ q).item() / den
    U, Uq = N + mv @ Cz, q + mv * dq
    a = np.zeros((n + 2, n + 2))
    a[:n, :n] = A
    a[:n] += B @ U
    a[n] = ki * (-k_psi * np.eye(1, n + 2, n + 1)[0] - Cz[0])
    a[n + 1] = np.hstack([C[1:2], np.zeros((1, 2))])[0] + (D[1:2] @ U)[0]
    b = np.vstack([B @ Uq, [[ki * (k_psi - dq)]], D[1:2] @ Uq])
    cc = np.vstack([np.eye(1, n + 2, n + 1), Cz])
    return ct.ss(a, b, cc, np.array([[0.0], [dq]]), inputs=["psi_cmd"], outputs=["psi", paths.output_labels[0]])


HEADING_K_GRID = (ol.K_PHI_PSI, 0.1, 0.05, 0.02)
"""Heading-law gains tried, largest first (paper 0.25): the first whose linear heading loop meets the
criterion of :func:`heading_pi_by_response` is exported as ``heading_k`` with its PI bank gains."""


def heading_gain_search(paths: ct.StateSpace, airspeed_m_s: float, k_grid=HEADING_K_GRID,
                        horizon_s: float = 600.0) -> dict:
    """The largest heading gain of ``k_grid`` (and its PI bank gains) whose linear heading loop meets the
    criterion; without the yaw-rate hold the inner loop coordinates turns only below ~0.02 rad/s (adverse
    yaw above), so the paper's 0.25 closes no loop there. Returns heading_pi_by_response's dict with
    ``heading_k`` (the last gain tried and ``criterion_met`` False if none qualifies)."""
    row = {}
    for k in k_grid:
        row = heading_pi_by_response(paths, k, airspeed_m_s, horizon_s=horizon_s if k < ol.K_PHI_PSI else 300.0)
        row["heading_k"] = float(k)
        if row["criterion_met"]:
            return row
    return row


def heading_pi_by_response(paths: ct.StateSpace, k_psi: float, airspeed_m_s: float, kps=None, kis=None,
                           horizon_s: float = 300.0, overshoot_max_pct: float = 20.0, tol: float = 1e-4) -> dict:
    """The PI bank gains (grids :data:`BANK_KP_GRID`, :data:`BANK_KI_GRID`) whose linear heading loop
    (:func:`heading_loop`) is stable (max real part < ``tol``), settles within 20 % and overshoots by at
    most ``overshoot_max_pct``, with the fastest 10-90 % heading rise; ``criterion_met`` False (and the
    stable pair with the smallest max real part, or kp = ki = 0) if none qualifies."""
    kps = BANK_KP_GRID if kps is None else kps
    kis = BANK_KI_GRID if kis is None else kis
    t = np.linspace(0.0, horizon_s, 1501)
    best, stable = None, None
    for kp in kps:
        for ki in kis:
            sys = heading_loop(paths, kp, ki, k_psi, airspeed_m_s)
            if ki == 0.0:  # the integrator state is then decoupled (a pole at 0 of nothing): drop it
                keep = [j for j in range(sys.nstates) if j != paths.nstates]
                sys = ct.ss(sys.A[np.ix_(keep, keep)], sys.B[keep], sys.C[:, keep], sys.D)
            max_re = float(np.max(np.linalg.eigvals(sys.A).real))
            row = {"kp": float(kp), "ki": float(ki), "max_real": max_re, "rise_s": None, "overshoot_pct": None,
                   "final": None, "criterion_met": False}
            if max_re >= tol:
                continue
            y = np.asarray(ct.step_response(sys, t).outputs)[0].reshape(-1)
            final = float(np.mean(y[t >= 0.9 * horizon_s]))
            if stable is None or max_re < stable["max_real"]:
                stable = row
            if not 0.8 <= final <= 1.2:
                continue
            over = 100.0 * (float(y.max()) - final) / final
            rise = float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)])
            # (criterion_met only within the overshoot bound: the fallback row is this same dict)
            row.update(rise_s=rise, overshoot_pct=over, final=final, criterion_met=over <= overshoot_max_pct)
            if over <= overshoot_max_pct and (best is None or rise < best["rise_s"]):
                best = row
    return best or stable or {"kp": 0.0, "ki": 0.0, "max_real": None, "rise_s": None, "overshoot_pct": None,
                              "final": None, "criterion_met": False}


def _plots(out_dir, Gn, K, W_S, W_u, unc, w_a, red, cl_poles, controls, outputs, af) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    omega = np.logspace(-3, 3, 300)
    Gu = rb._sub(Gn, outputs, controls)
    Kc = _order_controller(K, controls, outputs)
    sv = rb.loop_singular_values(Gu, Kc, omega)
    ws = np.array([1.0 / max(abs(x), 1e-300) for x in np.abs(rb.freqresp(W_S, omega)[:, 0, 0])])
    wu = 1.0 / np.abs(rb.freqresp(W_u, omega)[:, 0, 0])
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, key, bound, title in ((axes[0], "S", ws, "S and 1/|W_S|"), (axes[1], "KS", wu, "KS and 1/|W_u|"),
                                  (axes[2], "T", None, "T")):
        ax.loglog(omega, sv[key].max(axis=1), label=f"sigma_max({key})")
        ax.loglog(omega, sv[key].min(axis=1), "--", label=f"sigma_min({key})")
        if bound is not None:
            ax.loglog(omega, bound, "k:", label="weight bound")
        ax.set_xlabel("frequency (rad/s)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "sensitivities.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for s in unc["sigma50"]:
        ax.loglog(unc["omega"], s, color="0.6", lw=0.6)
    ax.loglog(unc["omega"], un.magnitude(w_a, unc["omega"]), "r", lw=2, label="bound of the samples")
    ax.loglog(unc["omega"], un.magnitude(wt.additive_weight(1.0), unc["omega"]), "k--", label="Eq. 30")
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("sigma_max(G_k - G_0)")
    ax.set_title(f"{af.name}: 50 of {unc['n_models']} perturbed models (paper Fig. 6)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "uncertainty_fig6.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(cl_poles.real, cl_poles.imag, "x")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("real part (1/s)")
    ax.set_ylabel("imaginary part (rad/s)")
    ax.set_title("closed-loop poles (reduced controller)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "closed_loop_poles.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(red["orders"], red["margins"], ".-")
    ax.axhline(1.0, color="r", lw=0.8)
    ax.set_xlabel("controller order")
    ax.set_ylabel("robust-stability margin 1 / sup sigma_max(M)")
    ax.set_title("balanced truncation")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "margin_vs_order.png", dpi=110)
    plt.close(fig)
    _responses(out_dir, Gu, Gn, Kc, controls, outputs, af)


def _margin_plot(out_dir, lm_law, lqr_rec, af) -> None:
    """input_sensitivity.png: singular values of the input sensitivity S_i and the mu upper bound of
    S_i - I/2 (1 / disk margin) of the sampled loop, with the LQR baseline's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
    d = lm_law.input
    axes[0].semilogx(d.omega, 20 * np.log10(d.sigma_s), color="0.6", lw=0.6)
    axes[0].semilogx(d.omega, 20 * np.log10(d.sigma_s[:, 0]), "b", lw=1.5, label="sigma_max(S_i), H-infinity law")
    axes[0].semilogx(lqr_rec["omega"], 20 * np.log10(lqr_rec["sigma_s"][:, 0]), "g--", label="sigma_max(S_i), LQR")
    axes[0].set_ylabel("dB")
    axes[0].set_title(f"{af.name}: input sensitivity (sampled loop with actuators)")
    for ax, (w, mu, lab, style) in zip([axes[1]] * 3, ((d.omega, d.mu_upper, "mu(S_i - I/2), H-inf law", "b"),
                                                        (d.omega, d.sigma_m, "sigma_max(S_i - I/2), H-inf law", "b:"),
                                                        (lqr_rec["omega"], lqr_rec["mu"], "mu(S_i - I/2), LQR", "g--"))):
        ax.loglog(w, mu, style, label=lab)
    axes[1].axhline(2.0, color="r", lw=0.8, label="disk margin 0.5")
    axes[1].set_title(f"input disk margin {d.alpha:.3f} at {d.frequency:.3g} rad/s (1 / peak of mu)")
    for ax in axes:
        ax.set_xlabel("frequency (rad/s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "input_sensitivity.png", dpi=110)
    plt.close(fig)


def _responses(out_dir, Gu, Gn, Kc, controls, outputs, af) -> None:
    """Linear closed-loop responses: 5 deg left/right pitch step; 1 - cos gust on aircraft 2."""
    import matplotlib.pyplot as plt

    n_y = len(outputs)
    ol_sys = ct.series(ct.ss(Kc.A, Kc.B, Kc.C, Kc.D), ct.ss(Gu.A, Gu.B, Gu.C, Gu.D))
    cl = ct.feedback(ol_sys, np.eye(n_y), sign=-1)  # r -> y (normalised)
    t = np.linspace(0.0, 30.0, 1501)
    r = np.zeros((n_y, t.size))
    r[outputs.index("theta_left")] = 1.0  # 5 deg normalised
    r[outputs.index("theta_right")] = 1.0
    y = ct.forced_response(cl, t, r).outputs
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name in ("theta_left", "theta_right", "V"):
        axes[0].plot(t, y[outputs.index(name)] * (5.0 if name != "V" else 1.198), label=name)
    for name in [o for o in outputs if o.startswith("dtheta_")]:
        axes[1].plot(t, y[outputs.index(name)] * 5.0, label=name)
    axes[0].set_ylabel("deg (V: m/s)")
    axes[1].set_ylabel("pitch differences (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7)
    axes[0].set_title("linear closed loop: 5 deg pitch step (left and right)")
    fig.tight_layout()
    fig.savefig(out_dir / "response_pitch_step.png", dpi=110)
    plt.close(fig)
    # gust on aircraft 2: closed loop from w_gust_2 to y with u = -K y
    d_name = "w_gust_2" if "w_gust_2" in Gn.input_labels else Gn.input_labels[-1]
    Gd = rb._sub(Gn, outputs, [d_name])
    A = np.block([[Gu.A - Gu.B @ Kc.D @ Gu.C, -Gu.B @ Kc.C], [Kc.B @ Gu.C, Kc.A]])
    B = np.vstack([Gd.B, np.zeros((Kc.nstates, 1))])
    C = np.hstack([Gu.C, np.zeros((n_y, Kc.nstates))])
    sys = ct.ss(A, B, C, Gd.D)  # Gd.D = 0: the wind acts through the dynamics only
    V = 33.15
    H = 25 * 3.2245
    w = np.where(t * V <= H, 0.5 * (1 - np.cos(2 * np.pi * t * V / H)), 0.0) * (6.36 / 7.0)
    y = ct.forced_response(sys, t, -w[None, :]).outputs  # updraft: NED down wind negative
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name in [o for o in outputs if o.startswith("dphi_")]:
        axes[0].plot(t, y[outputs.index(name)] * 5.0, label=name)
    for name in [o for o in outputs if o.startswith("dtheta_")]:
        axes[1].plot(t, y[outputs.index(name)] * 5.0, label=name)
    axes[0].set_ylabel("bank differences (deg)")
    axes[1].set_ylabel("pitch differences (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(fontsize=6, ncol=3)
    axes[0].set_title(f"linear closed loop: 1 - cos gust 6.36 m/s on aircraft 2 ({d_name})")
    fig.tight_layout()
    fig.savefig(out_dir / "response_gust_ac2.png", dpi=110)
    plt.close(fig)
