"""Geometry of the vortex lattice: planar trapezoidal lifting surfaces and their panels, strips, hinge
lines and control gains (owner body axes, m; angles rad). The model: ``docs/vortex-lattice.md``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass
class LiftingSurface:
    """A planar trapezoidal (or rectangular) lifting surface in its owner's body axes.

    Lengths in m, angles in rad. ``root_le``/``tip_le`` are the leading-edge points (relative to the
    owner's CG, owner body axes x fwd, y right, z down); the chords are laid off aft along -x. A vertical
    tail is just root and tip points differing in z.
    """

    root_le: Sequence[float]
    tip_le: Sequence[float]
    root_chord: float
    tip_chord: float
    incidence: float = 0.0
    """rotation of the normals about the span axis at the root, rad (positive raises the lift)"""
    twist: float = 0.0
    """additional incidence at the tip relative to the root, linear in span fraction, rad"""
    n_chord: int = 1
    n_span: int = 4
    spacing: str = "uniform"
    """spanwise spacing: 'uniform', 'cosine' (both ends clustered), 'sine_tip', 'sine_root'"""
    control_chord_fraction: float = 0.0
    """control-surface chord / local chord (hinge line at 1 - fraction); 0: none"""
    control_channel: int = -1
    """index into the control vector delta that deflects this surface, -1: none"""
    control_gain: float = 1.0
    """deflection angle = gain * delta[channel] (use -1 to reverse a channel's sense)"""
    control_calibrated: bool = True
    """scale the deflection by tau_thin(E) / tau_lattice(E), so that the chordwise lattice reproduces the
    thin-airfoil flap lift (2-D lumped-vortex value; with one chordwise panel this is tau_thin itself)"""
    zero_lift_angle: float = 0.0
    """section zero-lift angle alpha_0, rad (cambered sections: negative)"""
    camber: str = "flat"
    """'flat': every normal tilted by -alpha_0 (paper); 'parabolic': local slope of a parabolic mean
    line with the same alpha_0 (adds the section's C_m0 = pi alpha_0 / 2)"""
    chord_law: str = "linear"
    """'linear' (trapezoid) or 'elliptic': c = root_chord sqrt(1 - eta^2) (tip_chord ignored) with a straight
    quarter-chord line (root_chord/4 behind root_le, parallel to the leading-edge line) (for validation cases)"""
    cl_max: float = math.inf
    cl_min: float = -math.inf
    cd0_share: bool = True
    """carries a share (by area) of its owner's zero-lift drag (ignored with a polar)"""
    polar: object = None
    """section polar (:class:`autopilot.interface.polar.SectionPolar`): strip lift follows it past the linear range and
    the profile drag comes from it (docs/vortex-lattice.md); None: the linear lattice"""
    name: str = ""

    @property
    def area(self) -> float:
        """Planform area of the trapezoid (m^2)."""
        d = np.asarray(self.tip_le, float) - np.asarray(self.root_le, float)
        if self.chord_law == "elliptic":
            return 0.25 * math.pi * self.root_chord * math.hypot(d[1], d[2])
        return 0.5 * (self.root_chord + self.tip_chord) * math.hypot(d[1], d[2])


def _stations(n: int, spacing: str) -> np.ndarray:
    return _spacing_map(np.linspace(0.0, 1.0, n + 1), spacing)


def _spacing_map(t: np.ndarray, spacing: str) -> np.ndarray:
    """Span fraction eta(t) of the parameter t in [0, 1] for a spacing law."""
    if spacing == "uniform":
        return t
    if spacing == "cosine":
        return 0.5 * (1.0 - np.cos(np.pi * t))
    if spacing == "sine_tip":
        return np.sin(0.5 * np.pi * t)
    if spacing == "sine_root":
        return 1.0 - np.cos(0.5 * np.pi * t)
    raise ValueError(f"unknown spanwise spacing {spacing!r}")


def flap_effectiveness(fraction: float) -> float:
    """Thin-airfoil flap effectiveness tau = d alpha_eff / d delta for a flap of chord fraction E:
    tau = 1 - (theta_f - sin theta_f)/pi, cos theta_f = 2 E - 1."""
    th = math.acos(2.0 * fraction - 1.0)
    return 1.0 - (th - math.sin(th)) / math.pi


def lumped_flap_effectiveness(xi: np.ndarray, first: int) -> float:
    """2-D flap effectiveness of a chordwise lumped-vortex lattice with panel edges ``xi`` (chord
    fractions) whose panels first.. are deflected: vortices at 1/4, collocation at 3/4 of each panel,
    sum_j Gamma_j / (2 pi (xc_i - xv_j)) = theta_i V, tau = sum Gamma(flap) / sum Gamma(alpha)."""
    d = np.diff(xi)
    xv, xc = xi[:-1] + 0.25 * d, xi[:-1] + 0.75 * d
    A = 1.0 / (2.0 * math.pi * (xc[:, None] - xv[None, :]))
    rhs = np.zeros(d.size)
    rhs[first:] = 1.0
    return float(np.linalg.solve(A, rhs).sum() / np.linalg.solve(A, np.ones(d.size)).sum())


def _chord_stations(n_chord: int, fraction: float) -> tuple[np.ndarray, int]:
    """Chordwise panel edges (chord fractions) and the index of the first control panel (n_chord if
    none). The hinge line is a panel edge when n_chord >= 2."""
    if fraction <= 0.0 or n_chord == 1:
        return np.linspace(0.0, 1.0, n_chord + 1), n_chord
    nf = min(n_chord - 1, max(1, int(round(fraction * n_chord))))
    main = np.linspace(0.0, 1.0 - fraction, n_chord - nf + 1)
    flap = np.linspace(1.0 - fraction, 1.0, nf + 1)
    return np.concatenate([main, flap[1:]]), n_chord - nf


def _rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of rows of v about unit rows of axis by angle (rad)."""
    c = np.cos(angle)[:, None]
    s = np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, axis=1)[:, None] * (1.0 - c)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _panel_surface(surf: LiftingSurface) -> dict[str, np.ndarray]:
    """Panels of one surface in its owner's axes (no owner offset)."""
    if surf.n_chord < 1 or surf.n_span < 1:
        raise ValueError(f"surface {surf.name!r}: n_chord and n_span must be >= 1")
    root = np.asarray(surf.root_le, float)
    tip = np.asarray(surf.tip_le, float)
    eta = _stations(surf.n_span, surf.spacing)
    # collocation stations at the image of the parameter mid-points (the mid-angle for cosine spacing,
    # as in Multhopp / semicircle quadrature): converges much faster than mid-strip for clustered grids
    eta_c = _spacing_map((np.arange(surf.n_span) + 0.5) / surf.n_span, surf.spacing)
    le = root[None, :] + eta[:, None] * (tip - root)[None, :]
    if surf.chord_law == "linear":
        chord = surf.root_chord + eta * (surf.tip_chord - surf.root_chord)
    elif surf.chord_law == "elliptic":
        chord = surf.root_chord * np.sqrt(np.clip(1.0 - eta * eta, 0.0, None))
        qc = le[:, 0] - 0.25 * surf.root_chord  # straight quarter-chord line (chords run aft, -x)
        le[:, 0] = qc + 0.25 * chord
    else:
        raise ValueError(f"unknown chord law {surf.chord_law!r}")
    inc = surf.incidence + eta * surf.twist
    aft = np.array([-1.0, 0.0, 0.0])
    # orientation rule (docs/vortex-lattice.md): lift-positive normal up for horizontal, right for vertical
    n_try = np.cross(aft, tip - root)
    if np.linalg.norm(n_try) == 0.0:
        raise ValueError(f"surface {surf.name!r}: leading edge parallel to x")
    flip = (n_try[2] > 0.0) if abs(n_try[2]) >= abs(n_try[1]) else (n_try[1] < 0.0)
    if flip:
        eta, le, chord, inc, eta_c = eta[::-1], le[::-1], chord[::-1], inc[::-1], eta_c[::-1]
    xi, first_cs = _chord_stations(surf.n_chord, surf.control_chord_fraction)
    has_cs = surf.control_channel >= 0 and surf.control_chord_fraction > 0.0
    ns, nc = surf.n_span, surf.n_chord

    def point(k, x):  # point on the mean surface at span station k, chord fraction x
        return le[k] + x * chord[k] * aft

    P1, P2, P3, P4 = (np.empty((ns, nc, 3)) for _ in range(4))
    for k in range(ns):
        for m in range(nc):
            P1[k, m] = point(k, xi[m])
            P2[k, m] = point(k + 1, xi[m])
            P3[k, m] = point(k + 1, xi[m + 1])
            P4[k, m] = point(k, xi[m + 1])
    P1, P2, P3, P4 = (p.reshape(-1, 3) for p in (P1, P2, P3, P4))
    A = P1 + 0.25 * (P4 - P1)
    B = P2 + 0.25 * (P3 - P2)
    # trailing-edge points of the strip edges: the trailing legs follow the surface to the trailing edge
    TA = np.repeat(le[:-1] + chord[:-1, None] * aft, nc, axis=0)
    TB = np.repeat(le[1:] + chord[1:, None] * aft, nc, axis=0)
    f = np.repeat((eta_c - eta[:-1]) / (eta[1:] - eta[:-1]), nc)[:, None]
    coll = (1.0 - f) * (P1 + 0.75 * (P4 - P1)) + f * (P2 + 0.75 * (P3 - P2))
    cross = np.cross(P3 - P1, P2 - P4)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    n0 = _unit(cross)
    l_vec = B - A
    l_hat = _unit(l_vec)
    # base rotation of the normals (incidence + twist, camber), about the bound-vortex direction
    inc_strip = 0.5 * (inc[:-1] + inc[1:])
    xi_c = 0.5 * (xi[:-1] + xi[1:]) + 0.25 * np.diff(xi)  # collocation chord fraction of each panel
    if surf.camber == "flat":
        cam = np.full(nc, -surf.zero_lift_angle)
    elif surf.camber == "parabolic":
        # thin airfoil: z = 4 h x (1 - x), alpha_0 = -2 h, local nose-up slope -dz/dx = 2 alpha_0 (1 - 2 x)
        cam = 2.0 * surf.zero_lift_angle * (1.0 - 2.0 * xi_c)
    else:
        raise ValueError(f"unknown camber model {surf.camber!r}")
    base = (inc_strip[:, None] + cam[None, :]).reshape(-1)
    nb = _rotate(n0, l_hat, base)
    # control surfaces: hinge axis and gain (with one chordwise panel: thin-airfoil effectiveness tau)
    ctrl = np.full(ns * nc, -1, dtype=np.int64)
    gain = np.zeros(ns * nc)
    hinge = l_hat.copy()
    if has_cs:
        E = surf.control_chord_fraction
        h_pts = np.array([point(k, 1.0 - E) for k in range(ns + 1)])
        h_dir = _unit(h_pts[1:] - h_pts[:-1])
        cs = np.zeros((ns, nc), bool)
        if nc == 1:
            cs[:, 0] = True
            g = surf.control_gain * flap_effectiveness(E)
        else:
            cs[:, first_cs:] = True
            g = surf.control_gain
            if surf.control_calibrated:
                g *= flap_effectiveness(E) / lumped_flap_effectiveness(xi, first_cs)
        cs = cs.reshape(-1)
        ctrl[cs] = surf.control_channel
        gain[cs] = g
        hinge = np.repeat(h_dir, nc, axis=0)
    # strip chord at the collocation station (strip c_l = 2 Gamma / (|v| c) is evaluated there)
    if surf.chord_law == "elliptic":
        strip_chord = surf.root_chord * np.sqrt(np.clip(1.0 - eta_c * eta_c, 0.0, None))
    else:
        strip_chord = surf.root_chord + eta_c * (surf.tip_chord - surf.root_chord)
    return dict(A=A, B=B, TA=TA, TB=TB, coll=coll, mid=A + f * (B - A), area=area, n0=n0, nb=nb, l=l_vec,
                hinge=hinge, ctrl=ctrl, gain=gain, strip_chord=strip_chord, n_span=ns, n_chord=nc,
                strip_eta=0.5 * (eta[:-1] + eta[1:]))
