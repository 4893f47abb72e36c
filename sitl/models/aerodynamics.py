"""Aerodynamics of the whole formation: one vortex lattice over every aircraft's wing and tails.

Geometry of aircraft k in its body axes (origin at its CG; x fwd, y right, z down), from the airframe:

- wing: two rectangular halves (left flap, right flap: the full half span, ``flap_chord_fraction`` of
  the chord), leading edge ``cg_chord_fraction * chord`` ahead of the CG, in a plane through the CG rolled
  by ``wing_roll_rad[k]`` about body x (the outer aircraft's dihedral), section zero-lift angle by tilting
  the normals (paper Sect. 2.2);
- horizontal tail: two rectangular halves of ``area/span`` chord, quarter chord ``arm_m`` behind the wing
  quarter chord, ``height_m`` above the wing plane, elevator of ``elevator_chord_fraction`` chord;
- vertical tail: rectangle of ``area/height`` chord rising ``height_m`` from the tail plane, same arm,
  rudder of ``rudder_chord_fraction`` chord.

Control channels follow :func:`autopilot.interface.channels.channel_names`: per aircraft ``flap_left, flap_right, elevator, rudder,
thrust`` (rad, rad, rad, rad, N). Signs: flaps and elevator trailing edge down positive, rudder trailing
edge left positive (side force to the right, nose-left yaw moment), as in the usual flight-mechanics
convention. The zero-lift drag C_D0 q S_wing of every aircraft is spread over its wing panels along the
local free stream.

The influence matrix is frozen at the reference configuration (all joint angles zero): each aircraft's
kinematics and the wind act at every panel where it is, but mutual induction uses the reference geometry
(:func:`frozen_geometry_error` measures what that costs at displaced joints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.interface.airframe import Airframe, formation_mass_geometry
from autopilot.interface.channels import ELEVATOR, FLAP_L, FLAP_R, RUDDER, control_index
from sitl.models import multibody as mb
from sitl.models import vlm

@dataclass(frozen=True)
class PanelCounts:
    """Panels per surface (defaults from the convergence study, ``tools/vlm_convergence.py``).

    Wing halves: ``wing_span_half`` x ``wing_chord``, uniform so that they meet the neighbour's panels at
    the joints (``tip_span`` on the two halves at the formation tips, sine spacing towards the tip;
    0: as the others). Tailplane halves ``htail_span_half`` x ``htail_chord``, cosine (clustered at the fin
    junction, where the tailplane is the fin's end plate). Fin ``vtail_span`` x ``vtail_chord``, cosine.
    Three chordwise tailplane panels put the elevator hinge on a panel edge with one panel behind it
    (why: ``docs/vortex-lattice.md``, *Panel counts*).
    """

    wing_span_half: int = 4
    wing_chord: int = 2
    tip_span: int = 0
    htail_span_half: int = 2
    htail_chord: int = 3
    vtail_span: int = 3
    vtail_chord: int = 1


def aircraft_surfaces(af: Airframe, k: int, wing_roll_rad: float, counts: PanelCounts):
    """Lifting surfaces of aircraft index k in its body axes, each with its control channel."""
    w, ht, vt = af.wing, af.horizontal_tail, af.vertical_tail
    polar = af.airfoil.polar() if af.aero_model == "polar" else None
    c = w.chord_m
    x_le = af.mass.cg_chord_fraction * c
    half = w.span_m / 2.0
    span_dir = np.array([0.0, math.cos(wing_roll_rad), math.sin(wing_roll_rad)])
    centre = np.array([x_le, 0.0, 0.0])
    surfaces = []
    for side, sign, channel in (("left", -1.0, FLAP_L), ("right", 1.0, FLAP_R)):
        outer = (k == 0 and side == "left") or (k == af.n - 1 and side == "right")
        surfaces.append(vlm.LiftingSurface(
            root_le=centre, tip_le=centre + sign * half * span_dir, root_chord=c, tip_chord=c,
            n_chord=counts.wing_chord,
            n_span=(counts.tip_span or counts.wing_span_half) if outer else counts.wing_span_half,
            spacing="sine_tip" if outer else "uniform", control_chord_fraction=w.flap_chord_fraction,
            control_channel=control_index(k, channel), zero_lift_angle=w.zero_lift_angle_rad,
            cl_max=polar.cl_max if polar else w.cl_max, cd0_share=True, polar=polar, name=f"wing_{side}_{k + 1}"))
    x_qc_wing = x_le - 0.25 * c
    c_ht = ht.area_m2 / ht.span_m
    x_le_ht = x_qc_wing - ht.arm_m + 0.25 * c_ht
    z_ht = -ht.height_m
    for side, sign in (("left", -1.0), ("right", 1.0)):
        surfaces.append(vlm.LiftingSurface(
            root_le=(x_le_ht, 0.0, z_ht), tip_le=(x_le_ht, sign * ht.span_m / 2, z_ht), root_chord=c_ht,
            tip_chord=c_ht, n_chord=counts.htail_chord, n_span=counts.htail_span_half, spacing="cosine",
            control_chord_fraction=ht.elevator_chord_fraction, control_channel=control_index(k, ELEVATOR),
            cd0_share=False, name=f"htail_{side}_{k + 1}"))
    c_vt = vt.area_m2 / vt.height_m
    x_le_vt = x_qc_wing - vt.arm_m + 0.25 * c_vt
    surfaces.append(vlm.LiftingSurface(
        root_le=(x_le_vt, 0.0, z_ht), tip_le=(x_le_vt, 0.0, z_ht - vt.height_m), root_chord=c_vt, tip_chord=c_vt,
        n_chord=counts.vtail_chord, n_span=counts.vtail_span, spacing="cosine",
        control_chord_fraction=vt.rudder_chord_fraction, control_channel=control_index(k, RUDDER),
        cd0_share=False, name=f"fin_{k + 1}"))
    return surfaces


class FormationAero:
    """Vortex lattice of the formation of an airframe, with per-step evaluation from the multibody state."""

    def __init__(self, af: Airframe, formation: mb.Formation, counts: PanelCounts | None = None,
                 precompute: bool = True):
        self.airframe = af
        self.formation = formation
        self.counts = counts or PanelCounts()
        roll = formation_mass_geometry(af)["wing_roll_rad"]
        surfaces = [(s, k) for k in range(af.n) for s in aircraft_surfaces(af, k, roll[k], self.counts)]
        q_ref, _ = formation.reference_state()
        self.offsets_m = mb.body_positions(formation, q_ref)
        s_wing = af.wing.span_m * af.wing.chord_m
        self.s_wing_m2 = s_wing
        self.lattice = vlm.Lattice(surfaces, self.offsets_m, s_ref=s_wing, cd0=af.wing.cd0, precompute=precompute)
        self.n_controls = 5 * af.n

    @property
    def n_panels(self) -> int:
        return self.lattice.n_panels

    def evaluate(self, q, u, controls, rho_kg_m3: float, wind_body_panels=None) -> vlm.VLMResult:
        """Aerodynamic loads on every aircraft (body axes, about each CG) for the multibody state.

        ``controls`` (5 N,) in the order of :func:`autopilot.interface.channels.channel_names` (surface angles in rad; thrust ignored
        here); ``wind_body_panels`` (n,3) m/s wind at each collocation point in its owner's body axes, a
        (3,) uniform body-axis wind, or None.
        """
        v, w = mb.body_velocities(self.formation, q, u)
        return vlm.evaluate(self.lattice, v, w, wind_body_panels, np.asarray(controls, float), rho_kg_m3)

    def evaluate_body(self, v_body, omega_body, controls, rho_kg_m3: float, wind_body_panels=None):
        """As :meth:`evaluate` from body velocities (N,3) m/s and rates (N,3) rad/s of every aircraft."""
        return vlm.evaluate(self.lattice, v_body, omega_body, wind_body_panels, np.asarray(controls, float),
                            rho_kg_m3)

    def frozen_geometry_error(self, q, u, controls, rho_kg_m3: float) -> dict:
        """Frozen-lattice loads against full re-assembly in the displaced geometry of q."""
        C = mb.body_attitudes(self.formation, q)
        pos = mb.body_positions(self.formation, q)
        C_root = C[self.formation.root]
        # common frame of the lattice = root body axes at the reference: express the geometry there
        R = np.einsum("ji,njk->nik", C_root, C)
        p = (pos - pos[self.formation.root]) @ C_root + self.offsets_m[self.formation.root]
        v, w = mb.body_velocities(self.formation, q, u)
        return vlm.frozen_geometry_error(self.lattice, v, w, None, np.asarray(controls, float), rho_kg_m3,
                                         rotations=R, positions=p)
