"""Design weights of the mixed-sensitivity problem (paper Eqs. 27, 28, 30), as named StateSpace.

Every scalar weight is a minimal realisation (one state per first-order factor); MIMO weights are
diagonal, built by :func:`diagonal`.

Sensitivity weight, Eq. 27:  w_S = (s/M + w_BW) / (s + w_BW a),  a = A_eff.
    DC gain 1/a, high-frequency gain 1/M. With ||w_S S||_inf <= 1 the steady error is <= a and the
    sensitivity peak <= M. The paper prints A = 100 (Table 2, "target error"). Two readings:
    'inverse' (default): a = 1/A = 0.01, the Skogestad-Postlethwaite form w_P = (s/M + w_B)/(s + w_B A)
        with A << 1: DC gain 100, steady error <= 1 %.
    'as_printed': a = A = 100: DC gain 0.01, i.e. a permitted steady error of 100 x the normalised
        maximum error - in effect no low-frequency performance demand at all.
    'mixed': per output - 'inverse' for the outputs matching :data:`MIXED_INVERSE_PATTERN` (left/right
        pitch and airspeed: the channels that carry integral action, steady error <= 1 % of the normalised
        maximum), 'as_printed' for the others (the 21 rates, whose plant rows vanish at DC so that
        |S(0)| = 1 whatever the controller - the inverse reading there forces gamma >= 100 sqrt(2) - and the
        17 shape differences, which stay damped but carry no integral demand).
    'shaped', 'robust', 'margin': tables of (w_BW, M, a) per output (SHAPED_SENSITIVITY, ROBUST_SENSITIVITY,
        MARGIN_SENSITIVITY); 'margin' (the pipeline default) adds the disk-margin channel
        (DISK_MARGIN_WEIGHT, DISK_MARGIN_INPUT_SCALE), optional input-disturbance weights (INPUT_WEIGHT,
        :func:`input_weights`) and low-frequency control-weight boosts (CONTROL_BOOST).
Control weight, Eq. 28:  W_u = (s/w_act + 1)^2 / (10 (s/(10 w_act) + 1)^2),  w_act = 18.95 rad/s.
    DC gain 0.1, high-frequency gain 10; rises above the actuator bandwidth. Proper, two states.
    (Eq. 28 is printed below Table 2 of the paper's text; it is used exactly as printed.)
Additive uncertainty weight, Eq. 30:  w_a = (s/0.05) / ((s/0.05 + 1)(s + 1)).  Two states.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import control as ct
import numpy as np
import scipy.linalg as sla

from .normalise import DEG, PAPER_INPUT_MAX, PAPER_OUTPUT_MAX, SHAPE_PATTERN, Maxima, lookup

OMEGA_ACTUATOR = 18.95
"""Actuator bandwidth of every surface (rad/s), paper Sect. 3.2.1."""

PAPER_SENSITIVITY: tuple[tuple[str, tuple[float, float, float]], ...] = (
    (r"[pq]_\d+|r|d(phi|theta)_\d+", (10.0, 1.15, 100.0)),
    (r"theta_(left|right)|V|phi", (5.0, 1.1, 100.0)),
)
"""Table 2 as rules ``(regex, (w_BW rad/s, M, A as printed))`` over the output names of normalise.py."""

A_READINGS = ("inverse", "as_printed", "mixed", "shaped", "robust", "margin")
TABLE_READINGS = ("shaped", "robust", "margin")
"""Readings given by a table of ``(regex, (w_BW, M, a))`` with a used directly (see SHAPED_SENSITIVITY)."""

SHAPED_SENSITIVITY: tuple[tuple[str, tuple[float, float, float]], ...] = (
    (r"[pq]_\d+", (10.0, 1.15, 100.0)),
    (r"r", (0.1, 2.0, 0.05)),
    (r"d(phi|theta)_\d+", (1.0, 2.0, 0.01)),
    (r"theta_(left|right)", (0.5, 1.5, 0.01)),
    (r"V", (0.05, 1.5, 0.01)),
    (r"phi", (0.2, 2.0, 0.01)),
)
"""The 'shaped' reading (the design default since the turbulence and pitch-step divergences): rules
``(regex, (w_BW rad/s, M, a))`` with a used directly (w_S = (s/M + w_BW)/(s + w_BW a), DC gain 1/a):

* pitch and roll rates: Table 2 as printed (a = 100; |S(0)| = 1 on them anyway);
* the formation yaw rate: DC gain 20 (steady error <= 5 % of 0.64 deg/s), bandwidth 0.1 rad/s. Heading
  is not a design state, so r can be held at DC, and it must be: without it the inner loop lets the
  formation yaw against its bank (xi_bank > 0 banks hale10 right and yaws it left, differential lift
  and drag over the 215 m span beating the common rudder), the heading law then drives the heading
  away (a 95 deg command ended at -143 deg) and in turbulence the heading ran away within 5 minutes.
  With it, and the coordinated-turn yaw reference of autopilot.guidance, the formation turns the right
  way at the yaw-rate limit;
* the 17 shape differences: integral-like, DC gain 100 (steady error <= 1 % of 5 deg), bandwidth 1 rad/s
  and peak 2. As printed (DC gain 0.01) the shape was held by nothing at low frequency: bank
  differences of 1 deg in 0.03 m/s rms turbulence, growing to 45 deg at 0.3 m/s;
* left/right pitch: DC gain 100, bandwidth 0.5 rad/s (Table 2: 5 rad/s, beyond what the elevators
  reach through the formation's pitch dynamics);
* airspeed: DC gain 100, bandwidth 0.05 rad/s: held by thrust (engine lag 0.5 s, 0..100 N around a
  trim of ~59 N) at low frequency only; at 5 rad/s (Table 2) the law chased every gust with thrust and
  saturated the engine at 0 and 100 N within seconds of turbulence onset.
"""
ROBUST_SENSITIVITY: tuple[tuple[str, tuple[float, float, float]], ...] = (
    (r"[pq]_\d+", (10.0, 1.15, 100.0)),
    (r"r", (10.0, 1.15, 100.0)),
    (r"d(phi|theta)_\d+", (1.0, 2.0, 0.01)),
    (r"theta_(left|right)", (0.5, 1.5, 0.3)),
    (r"V", (0.05, 1.5, 0.01)),
    (r"phi", (0.2, 2.0, 0.01)),
)
"""The 'robust' reading: 'shaped' without the yaw-rate hold (r as printed, Table 2) and with a softer pitch
hold (DC gain 3.3, steady error <= 30 % of 5 deg). On hale10 it passes the small-gain test against Eq. 30
(peak 0.92 at 0.074 rad/s, balanced truncation to 86 states) where 'shaped' does not (peak 6.97 at
0.125 rad/s, almost all of it rudder <- yaw rate and roll rates). The reason is the plant: the common
rudder moves the formation's yaw rate by only 0.13-0.18 (normalised) at 0.05-0.1 rad/s (demo3: 37-42),
where |w_a| is 0.7-0.9, so holding r there needs |K S| on (rudder, r) of about 1/0.15 and the small-gain
test cannot pass. Without the hold the formation does not coordinate its turns (linear r/Phi_main ~ 0 at
low frequency instead of g/V): the heading loop around this law is unstable for every bank gain, so it
is a design-study option, not the flown default."""

MARGIN_SENSITIVITY: tuple[tuple[str, tuple[float, float, float]], ...] = (
    (r"[pq]_\d+", (10.0, 1.15, 100.0)),
    (r"r", (10.0, 1.15, 100.0)),
    (r"d(phi|theta)_\d+", (1.0, 2.0, 0.01)),
    (r"theta_(left|right)", (0.5, 1.5, 1e-4)),
    (r"V", (0.05, 1.5, 0.01)),
    (r"phi", (0.2, 2.0, 0.01)),
)
"""The 'margin' reading (the design default since the input disk margin became the target): the output
weights of 'robust' (no yaw-rate hold through the rudder at DC; shape differences and airspeed held)
but left/right pitch integral-like (DC gain 1e4: with gamma ~50-60 a DC gain of 3.3 left 89 % of a pitch
command as steady error, hale10 flew a 5 deg step to 0.8 deg), used together with the input-disturbance channels :data:`INPUT_WEIGHT` and the control
weight boost :data:`CONTROL_BOOST` (see :func:`input_weights`, :func:`design_control_weights`)."""

INPUT_WEIGHT: tuple[tuple[str, tuple[float, float, float]], ...] = ()
"""Input-disturbance channels of the 'margin' reading: rules ``(regex over the law inputs, (k_lo, k_hi,
w_c))``, w_I = (k_hi s + k_lo w_c)/(s + w_c) (DC gain k_lo, high-frequency gain k_hi, corner w_c rad/s),
normalised units. With them the synthesis bounds W_u T_i w_I (T_i the input complementary sensitivity):
large k_lo forces loop gain on the slow unstable modes, which the law otherwise stabilises with a loop
gain of barely more than one (input disk margin 0.14-0.3 at DC on hale10). Empty by default: the
disk-margin channel (:data:`DISK_MARGIN_WEIGHT`) does this job directly; e.g.
``(("(elevator|aileron)_\\d+|rudder|thrust", (30.0, 3.0, 0.5)),)`` gave 0.31 (worst at 10 rad/s)."""

DISK_MARGIN_WEIGHT: float | None = 15.0
"""Weight w of the disk-margin channel of the 'margin' reading (sitl.design.synthesis.with_disk_margin_channel):
input disturbances c dm_<u> (c = :data:`DISK_MARGIN_INPUT_SCALE`) and the outputs (w / c)(u + c dm/2), i.e.
w (S_i - I/2) from dm in the closed loop, so that ||F_l(P, K)|| <= gamma guarantees an input disk margin
>= w / gamma (unstructured, hence also simultaneous); None: no channel."""
DISK_MARGIN_INPUT_SCALE: float = 15.0
"""Split c of the disk-margin channel: the plant sees input disturbances c dm, the control signal is
penalised by w / c. With c = 1 (w = 15) the flat control penalty 15 made the law too weak for the S2 gust
(hale10: gamma 641-820, departure 19 s after the gust); with c = w the control penalty is 1 and the
margin channel is carried by the input disturbances (hale10: gamma 51, input disk margin 0.77)."""

CONTROL_BOOST: tuple[tuple[str, tuple[float, float]], ...] = ()
"""Low-frequency boost of the control weight in the 'margin' reading: rules ``(regex, (b, w0))``, W_u times
(s + b w0)/(s + w0) (DC gain x b, unchanged above w0): washes a channel out at DC (e.g. the rudder)."""

ENGINE_CHANNELS = ("thrust", "thrust_diff")
"""The law inputs that the engines fly (common and differential thrust, N): the thrust control weight."""
THRUST_BANDWIDTH = 0.5
"""Corner (rad/s) of the thrust control weight in the 'shaped' reading (Eq. 28 with w_act = 0.5 rad/s)."""
THRUST_WEIGHT_GAIN = 10.0
"""Gain of the thrust control weight in the 'shaped' reading (DC 1, high frequency 100: thrust is the
scarcest control, +-50 N of margin around trim, and slow)."""

MIXED_INVERSE_PATTERN = r"theta_(left|right)|V"
"""Outputs read 'inverse' (integral action) in the 'mixed' reading; the others are read 'as_printed'."""


def output_reading(name: str, a_reading: str = "inverse", inverse_pattern: str = MIXED_INVERSE_PATTERN) -> str:
    """The reading ('inverse', 'as_printed' or, under 'shaped', 'shaped') used for output ``name``."""
    if a_reading not in A_READINGS:
        raise ValueError(f"a_reading must be one of {A_READINGS}, got {a_reading!r}")
    if a_reading in TABLE_READINGS:
        return a_reading
    if a_reading != "mixed":
        return a_reading
    return "inverse" if re.fullmatch(inverse_pattern, name) else "as_printed"

ParamTable = Mapping[str, tuple[float, float, float]] | Sequence[tuple[str, tuple[float, float, float]]]


def effective_a(a: float, a_reading: str = "inverse") -> float:
    """The constant a in the denominator s + w_BW a of Eq. 27: 1/A ('inverse') or A ('as_printed')."""
    if a_reading not in A_READINGS[:2]:
        raise ValueError(f"a_reading must be one of {A_READINGS}, got {a_reading!r}")
    return 1.0 / a if a_reading == "inverse" else a


def steady_error_bound(a: float, a_reading: str = "inverse") -> float:
    """Steady error bound 1/|w_S(0)| = a implied by ||w_S S|| <= 1 (normalised units)."""
    return effective_a(a, a_reading)


def _siso(num: Sequence[float], den: Sequence[float], name: str, inp: str, out: str) -> ct.StateSpace:
    """Minimal SISO realisation of num/den (coprime, proper) with named signals."""
    sys = ct.tf2ss(num, den)
    n = sys.nstates
    return ct.ss(sys.A, sys.B, sys.C, sys.D, inputs=[inp], outputs=[out],
                 states=[f"{name}_x{j}" for j in range(n)], name=name)


def sensitivity_weight(w_bw: float, m: float, a: float, a_reading: str = "inverse",
                       inp: str = "e", out: str = "zS") -> ct.StateSpace:
    """Eq. 27: w_S = (s/M + w_BW)/(s + w_BW a), a = effective_a(A, a_reading). One state."""
    a_eff = effective_a(a, a_reading)
    return _siso([1.0 / m, w_bw], [1.0, w_bw * a_eff], f"wS_{inp}", inp, out)


def control_weight(w_act: float = OMEGA_ACTUATOR, inp: str = "u", out: str = "zu") -> ct.StateSpace:
    """Eq. 28: W_u = (s/w_act + 1)^2 / (10 (s/(10 w_act) + 1)^2); DC gain 0.1, HF gain 10. Two states."""
    num = np.polymul([1.0 / w_act, 1.0], [1.0 / w_act, 1.0])
    den = 10.0 * np.polymul([0.1 / w_act, 1.0], [0.1 / w_act, 1.0])
    return _siso(num, den, f"wu_{inp}", inp, out)


def additive_weight(gain: float = 1.0, w_low: float = 0.05, w_high: float = 1.0,
                    inp: str = "u", out: str = "zA") -> ct.StateSpace:
    """Eq. 30 (times ``gain``): w_a = gain (s/w_low) / ((s/w_low + 1)(s/w_high + 1)). Two states."""
    num = [gain / w_low, 0.0]
    den = np.polymul([1.0 / w_low, 1.0], [1.0 / w_high, 1.0])
    return _siso(num, den, f"wa_{inp}", inp, out)


def diagonal(weights: Sequence[ct.StateSpace], name: str = "W") -> ct.StateSpace:
    """Block-diagonal MIMO weight diag(w_1, ..., w_n); signal and state names taken from the parts."""
    return ct.ss(sla.block_diag(*(w.A for w in weights)), sla.block_diag(*(w.B for w in weights)),
                 sla.block_diag(*(w.C for w in weights)), sla.block_diag(*(w.D for w in weights)),
                 inputs=[w.input_labels[0] for w in weights],
                 outputs=[w.output_labels[0] for w in weights],
                 states=[s for w in weights for s in w.state_labels], name=name)


def reading_table(a_reading: str) -> tuple[tuple[str, tuple[float, float, float]], ...]:
    """The rules of a table reading ('shaped', 'robust' or 'margin')."""
    if a_reading not in TABLE_READINGS:
        raise ValueError(f"{a_reading!r} is not a table reading {TABLE_READINGS}")
    return {"shaped": SHAPED_SENSITIVITY, "robust": ROBUST_SENSITIVITY, "margin": MARGIN_SENSITIVITY}[a_reading]


def shaped_steady_error_bound(name: str, a_reading: str = "shaped") -> float:
    """Steady error bound a (normalised) of output ``name`` in a table reading ('shaped', 'robust')."""
    return float(lookup(name, reading_table(a_reading))[2])


def sensitivity_weights(outputs: Sequence[str], params: ParamTable | None = None,
                        a_reading: str = "inverse", inverse_pattern: str = MIXED_INVERSE_PATTERN) -> ct.StateSpace:
    """Diagonal W_S over ``outputs`` (inputs e_<y>, outputs zS_<y>); per-output (w_BW, M, A) from
    ``params`` (dict or rules, default Table 2 :data:`PAPER_SENSITIVITY`); ``a_reading`` 'mixed' reads
    the outputs matching ``inverse_pattern`` 'inverse' and the others 'as_printed'."""
    if a_reading in TABLE_READINGS:
        table = reading_table(a_reading) if params is None else params
        ws = []
        for y in outputs:
            w_bw, m, a = lookup(y, table)
            ws.append(_siso([1.0 / m, w_bw], [1.0, w_bw * a], f"wS_e_{y}", f"e_{y}", f"zS_{y}"))
        return diagonal(ws, name="W_S")
    table = PAPER_SENSITIVITY if params is None else params
    rows = [tuple(lookup(y, table)) for y in outputs]
    return diagonal([sensitivity_weight(*p, a_reading=output_reading(y, a_reading, inverse_pattern),
                                        inp=f"e_{y}", out=f"zS_{y}")
                     for y, p in zip(outputs, rows)], name="W_S")


def control_weights(controls: Sequence[str], w_act: float = OMEGA_ACTUATOR, thrust_bandwidth: float | None = None,
                    thrust_gain: float = 1.0) -> ct.StateSpace:
    """Diagonal W_u over ``controls`` (inputs u names, outputs zu_<u>), Eq. 28 on every channel; the
    engine channels (:data:`ENGINE_CHANNELS`) with corner ``thrust_bandwidth`` (default w_act) and times
    ``thrust_gain``."""
    ws = []
    for u in controls:
        engine = u in ENGINE_CHANNELS
        w = control_weight(thrust_bandwidth or w_act if engine else w_act, inp=u, out=f"zu_{u}")
        if engine and thrust_gain != 1.0:
            w = ct.ss(w.A, w.B, thrust_gain * w.C, thrust_gain * w.D, inputs=w.input_labels,
                      outputs=w.output_labels, states=w.state_labels, name=w.name)
        ws.append(w)
    return diagonal(ws, name="W_u")


AIRFRAME_TUNING: dict[str, dict[str, float | bool]] = {
    "hale10": {"main_elevator_weight": 3.0, "gust_max_m_s": 2.0, "shape_max_deg": 3.0},
}
"""Per-airframe design choices of the pipeline (sitl.design.pipeline.run_design's defaults for that airframe;
an airframe not listed takes main_elevator_weight 1, design_plant.GUST_FRONT and the paper's maxima):

* ``gust_max_m_s``, ``shape_max_deg``: the normalisation's D_u of the vertical gusts (paper 7 m/s) and D_e of
  the shape outputs dphi_i, dtheta_i and theta_left/right (paper 5 deg), :func:`normalisation_maxima`. With
  the paper's, hale10's law met S2 on the aircraft the acceptance names (AC1, AC2, AC5) but not on AC4-AC7
  (the gust on AC7 took a joint to its pitch stop on the full stack) and lost the formation in 1.5 m/s rms
  turbulence; a gust of 2 m/s normalised (3.5x heavier) and the shapes held to 3 deg: every aircraft's
  gust within 6.3 deg of bank difference with truth feedback, 7.5 m/s gusts without a departure
  (docs/design-notes.md, "Gusts on every aircraft");

* ``main_elevator_weight``: factor on the main aircraft's elevator weight in the 'margin' reading (the
  pipeline passes ``scale=((f"elevator_{m}", factor),)``). The main aircraft's pitch is the law's pitch
  reference (theta_left), so a gust on it drew the whole pitch correction from its own elevator: hale10's S2
  gust on AC5 asked for -44 deg of elevator_5 (its travel from trim: -16.5 deg), and the saturated law let
  the bank differences reach 8.1-8.5 deg (5.6 deg with unlimited surfaces). Weighted 3x, the law spreads the
  correction over the neighbours' surfaces: 5.7 deg with truth feedback (5.95 on the full stack), the other
  gusts and the disk margins unchanged. demo3's root gust saturates nothing (it is not what limits its 11 deg)
  and its tips got worse with it (docs/design-notes.md, "The root gust");
* ``gust_front``: the gusts of the synthesis plant are fronts (design_plant.with_gust_front); no airframe
  takes them by default (design_plant.GUST_FRONT says why)."""


def airframe_tuning(name: str, key: str, default):
    """The airframe's design choice ``key`` from :data:`AIRFRAME_TUNING`, else ``default``."""
    return AIRFRAME_TUNING.get(name, {}).get(key, default)


def normalisation_maxima(name: str) -> tuple[Maxima, Maxima]:
    """The D_u and D_e rules (normalise.normalise) the design of airframe ``name`` normalises with: the
    paper's (normalise.PAPER_INPUT_MAX, PAPER_OUTPUT_MAX), the gusts' and the shape outputs' maxima replaced
    by the airframe's ``gust_max_m_s`` (m/s) and ``shape_max_deg`` (deg) of :data:`AIRFRAME_TUNING` where it
    has them. The exported law carries its D_u and D_e, so the flight code needs nothing of this."""
    gust = airframe_tuning(name, "gust_max_m_s", None)
    shape = airframe_tuning(name, "shape_max_deg", None)
    u_max = tuple((p, float(gust) if gust is not None and p.startswith("w_gust") else v) for p, v in PAPER_INPUT_MAX)
    e_max = tuple((p, float(shape) * DEG if shape is not None and p == SHAPE_PATTERN else v)
                  for p, v in PAPER_OUTPUT_MAX)
    return u_max, e_max


def design_control_weights(controls: Sequence[str], a_reading: str,
                           boost: Sequence[tuple[str, tuple[float, float]]] | None = None,
                           scale: Sequence[tuple[str, float]] = ()) -> ct.StateSpace:
    """W_u of the pipeline: Eq. 28 on every channel; in the table readings the thrust channel is
    Eq. 28 at :data:`THRUST_BANDWIDTH` times :data:`THRUST_WEIGHT_GAIN`; in 'margin' the channels
    matching ``boost`` (default :data:`CONTROL_BOOST`) are multiplied by (s + b w0)/(s + w0) and those
    matching ``scale`` rules ``(regex, factor)`` by the factor."""
    if a_reading not in TABLE_READINGS:
        return control_weights(controls)
    W = control_weights(controls, thrust_bandwidth=THRUST_BANDWIDTH, thrust_gain=THRUST_WEIGHT_GAIN)
    rules = (CONTROL_BOOST if boost is None else boost) if a_reading == "margin" else ()
    scale = tuple(scale) if a_reading == "margin" else ()
    if not rules and not scale:
        return W
    parts = []
    for i, u in enumerate(controls):
        j = slice(2 * i, 2 * i + 2)  # control_weights: two states per channel, block diagonal
        w = ct.ss(W.A[j, j], W.B[j, i:i + 1], W.C[i:i + 1, j], W.D[i:i + 1, i:i + 1])
        for pattern, (b, w0) in rules:
            if re.fullmatch(pattern, u):
                w = ct.series(ct.ss(ct.tf([1.0, b * w0], [1.0, w0])), w)
        for pattern, factor in scale:
            if re.fullmatch(pattern, u):
                w = ct.ss(w.A, w.B, factor * w.C, factor * w.D)
        parts.append(ct.ss(w.A, w.B, w.C, w.D, inputs=[u], outputs=[f"zu_{u}"],
                           states=[f"wu_{u}_x{k}" for k in range(w.nstates)]))
    return diagonal(parts, name="W_u")


def input_weights(controls: Sequence[str], rules: ParamTable | None = None) -> ct.StateSpace:
    """Diagonal w_I over ``controls`` (inputs di_<u>, outputs <u>) from ``rules`` (default
    :data:`INPUT_WEIGHT`): w_I = (k_hi s + k_lo w_c)/(s + w_c), or the constant k_lo if k_lo = k_hi."""
    rules = INPUT_WEIGHT if rules is None else rules
    ws = []
    for u in controls:
        k_lo, k_hi, wc = lookup(u, rules)
        if k_lo == k_hi:
            ws.append(ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[float(k_lo)]],
                            inputs=[f"di_{u}"], outputs=[u], name=f"wI_{u}"))
        else:
            ws.append(_siso([k_hi, k_lo * wc], [1.0, wc], f"wI_{u}", f"di_{u}", u))
    return diagonal(ws, name="W_I")


def additive_weights(inputs: Sequence[str], gain: float = 1.0) -> ct.StateSpace:
    """Diagonal W_A = w_a I over the uncertain ``inputs`` (outputs zA_<u>), Eq. 30 times ``gain``."""
    return diagonal([additive_weight(gain, inp=u, out=f"zA_{u}") for u in inputs], name="W_A")
