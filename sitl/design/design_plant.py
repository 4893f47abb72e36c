"""The inner-loop design plant: the law's inputs mapped onto the physical controls, the paper's outputs
renamed, the main aircraft's bank as an output; and the named state-space helpers of the design."""

from __future__ import annotations

import control as ct
import numpy as np

from autopilot.interface.airframe import Airframe
from autopilot.interface.channels import thrust_side

from . import robustness as rb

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
                     differential_thrust: bool = DIFFERENTIAL_THRUST, navigation: bool = False) -> ct.StateSpace:
    """The design plant (physical units, named) from the reduced linear model: inputs the law's
    (:func:`law_input_names`) then the gusts ``w_gust_k``; ``bank_output``: with the main aircraft's bank
    angle Phi_main as the last output ``phi`` (rad). ``navigation``: from the full model instead, with its
    navigation states, and the outputs ``H`` (m) and ``Psi`` (rad, the main aircraft's heading) last."""
    red = lm.full if navigation else lm.reduced
    M, names = control_map(af.n, list(red.input_labels), differential_thrust)
    outs = [_rename_output(y, af) for y in red.output_labels]
    C, D = red.C, red.D @ M
    extra = ([(f"Phi_{af.root_index + 1}", "phi")] if bank_output else []) + \
        ([("H", "H"), (f"Psi_{af.root_index + 1}", "Psi")] if navigation else [])
    for state, out in extra:
        C = np.vstack([C, np.eye(1, red.nstates, list(red.state_labels).index(state))])
        D = np.vstack([D, np.zeros((1, D.shape[1]))])
        outs = outs + [out]
    return ct.ss(red.A, red.B @ M, C, D, states=list(red.state_labels), inputs=names, outputs=outs,
                 name=f"{af.name}_inner")


GUST_FRONT = False
"""Whether the synthesis plant's gusts ``w_gust_k`` are fronts, as the SITL flies them
(sitl.models.wind.TravellingGust): the wing meets the gust first and the tail tail-arm / V later (hale10:
8.46 m, 0.255 s; demo3 0.80 m, 0.057 s), instead of a uniform wind on the whole aircraft
(:func:`with_gust_front`), for an airframe without its own choice in sitl.design.weights.AIRFRAME_TUNING.
Off: the front model matches the nonlinear plant's gust response (tests/design/test_gust_front.py) where the
uniform wind does not, but the laws designed with it flew worse. hale10's (with the main elevator x3) took
the root gust to 5.63 deg on the full stack (uniform: 5.95) yet departed in 1.5 m/s rms turbulence on 3 of 3
flights (98.8-229.9 s), where session 11's law departed on 1 of the same 3 (307.9 s) and the uniform-gust law
with the same weight on 2 (254.0, 324.8 s); demo3's flew the turn loop's
S3 into a 4.6 deg/s spin on the linear loop (docs/design-notes.md, "The root gust"). ``mba design --gusts
front`` designs with it."""


def with_gust_front(G: ct.StateSpace, b_tail: np.ndarray, delay_s: np.ndarray) -> ct.StateSpace:
    """G with every gust ``w_gust_k`` a front: the tail's share ``b_tail[:, k]`` of its column (the tail's
    vertical wind alone, sitl.analysis.linearize.tail_wind_columns, over G's states) arrives ``delay_s[k]``
    after the wing's, through a first-order Pade delay exp(-s tau) ~ (1 - s tau / 2) / (1 + s tau / 2) =
    -1 + 2 / (1 + s tau / 2). With the Pade state x_k (x_k' = -(2 / tau) x_k + (4 / tau) w_k, tail wind
    x_k - w_k): x' = A x + (B_w - 2 b_tail) w_k + b_tail x_k. An aircraft without a tail (delay 0) keeps
    its column. States ``front_k`` appended."""
    ins = list(G.input_labels)
    A, B = G.A, G.B.copy()
    rows, new_states = [], []
    for k in range(b_tail.shape[1]):
        tau = float(delay_s[k])
        if tau <= 0.0:
            continue
        j = ins.index(f"w_gust_{k + 1}")
        B[:, j] -= 2.0 * b_tail[:, k]
        rows.append((k, j, tau))
        new_states.append(f"front_{k + 1}")
    nx, nf = A.shape[0], len(rows)
    An = np.zeros((nx + nf, nx + nf))
    An[:nx, :nx] = A
    Bn = np.vstack([B, np.zeros((nf, B.shape[1]))])
    for i, (k, j, tau) in enumerate(rows):
        An[:nx, nx + i] = b_tail[:, k]
        An[nx + i, nx + i] = -2.0 / tau
        Bn[nx + i, j] = 4.0 / tau
    Cn = np.hstack([G.C, np.zeros((G.noutputs, nf))])
    return ct.ss(An, Bn, Cn, G.D, states=list(G.state_labels) + new_states, inputs=ins,
                 outputs=list(G.output_labels), name=G.name)


def front_plant(G: ct.StateSpace, lm, model, af: Airframe) -> ct.StateSpace:
    """:func:`with_gust_front` of the design plant G (reduced states, physical units) of ``lm``: the tail
    columns from the nonlinear model, the delays tail arm / design airspeed."""
    from sitl.analysis.linearize import tail_wind_columns

    k = G.nstates
    b_tail = tail_wind_columns(model, lm)[:k]
    return with_gust_front(G, b_tail, model.tail_arm_m / af.design_point.airspeed_m_s)


def pack_ss(sys: ct.StateSpace) -> dict:
    """Picklable form of a named state-space system."""
    return {"A": sys.A, "B": sys.B, "C": sys.C, "D": sys.D, "inputs": list(sys.input_labels),
            "outputs": list(sys.output_labels), "dt": sys.dt}


def unpack_ss(d: dict) -> ct.StateSpace:
    return ct.ss(d["A"], d["B"], d["C"], d["D"], d["dt"], inputs=d["inputs"], outputs=d["outputs"])


def relabel(w: ct.StateSpace, out: str, inp: str) -> ct.StateSpace:
    return ct.ss(w.A, w.B, w.C, w.D, inputs=[inp], outputs=[out], states=[f"{out}_x{i}" for i in range(w.nstates)])


def order_controller(K: ct.StateSpace, controls, outputs) -> ct.StateSpace:
    """K with inputs e_<y> in ``outputs`` order and outputs in ``controls`` order; keeps K's sample time
    (rb._sub builds a continuous system: the discrete law lost its dt here before, so the discrete
    closed-loop check sampled the plant with dt = 0 and reported a spurious spectral radius > 1)."""
    k = rb._sub(K, controls, [f"e_{y}" for y in outputs])
    if K.isdtime(strict=True):
        k = ct.ss(k.A, k.B, k.C, k.D, K.dt, inputs=k.input_labels, outputs=k.output_labels, states=k.state_labels,
                  name=k.name)
    return k


