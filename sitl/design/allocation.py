"""The rudder's yaw moment as differential thrust: the gain of the autopilot's yaw allocation
(:mod:`autopilot.allocation`, parameter RUDD_DT_K) from the linear model.

Both inputs enter the main aircraft's yaw equation; at the trim state (x = 0) the yaw acceleration is
r' = b_r,delta delta_r + b_r,T T_diff (rows of B of the linearised formation, r the main aircraft's yaw
rate), so the thrust difference of the same yaw moment per radian of rudder is K = b_r,delta / b_r,T (N/rad).
"""

from __future__ import annotations

import math

from autopilot.interface.airframe import Airframe

from .design_plant import inner_loop_plant


def rudder_thrust_equivalence(lm, af: Airframe) -> dict:
    """{'n_per_rad', 'n_per_deg', 'rudder_yaw_acc_rad_s2_per_rad', 'thrust_diff_yaw_acc_rad_s2_per_n'}: the
    differential thrust (N, each side +-, :func:`autopilot.interface.channels.thrust_side`) whose yaw
    acceleration of the main aircraft at trim equals one radian (degree) of common rudder."""
    G = inner_loop_plant(lm, af, differential_thrust=True)
    ir = list(G.state_labels).index(f"r_{af.root_index + 1}")
    ins = list(G.input_labels)
    b_r = float(G.B[ir, ins.index("rudder")])
    b_t = float(G.B[ir, ins.index("thrust_diff")])
    if b_t == 0.0:
        raise ValueError(f"{af.name}: differential thrust does not yaw the formation (no side engines)")
    k = b_r / b_t
    return {"n_per_rad": k, "n_per_deg": k * math.pi / 180.0, "rudder_yaw_acc_rad_s2_per_rad": b_r,
            "thrust_diff_yaw_acc_rad_s2_per_n": b_t}
