"""Vortex-lattice method (VLM) for formations of rigid aircraft, with a frozen-geometry fast path.

Geometry is plain data (:class:`~sitl.models.vlm_geometry.LiftingSurface`, panelled by
:mod:`sitl.models.vlm_geometry`); :class:`Lattice` assembles the horseshoe vortices of every owner
(aircraft) once in the reference configuration; :func:`evaluate` gives the loads (body axes of each
owner, N and N m, about its CG) and strip lift coefficients (:class:`VLMResult`) for the owners' velocities
and rates, a per-panel wind and the control deflections (rad), by one dense product with the
precomputed K = [A^-1; Wn A^-1; Wt A^-1]. :func:`solve_full` re-assembles everything in the displaced
geometry as the slow reference. With a section polar the strips are corrected by decambering
(:func:`_decamber`). The model, its equations and its choices: ``docs/vortex-lattice.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg
from numba import njit

from autopilot.interface.polar import pchip_slopes
from sitl.models.vlm_geometry import LiftingSurface, _panel_surface, _unit
from sitl.models.vlm_products import _fast_matvec, _matvec, _mirror_split

FOUR_PI = 4.0 * math.pi


# --------------------------------------------------------------------------- Biot-Savart kernels
@njit(cache=True, inline="always")
def _seg(px, py, pz, ax, ay, az, bx, by, bz, rc2):
    """Velocity at P of a unit vortex segment A->B (Katz & Plotkin Eq. 10.115, optional core)."""
    r1x, r1y, r1z = px - ax, py - ay, pz - az
    r2x, r2y, r2z = px - bx, py - by, pz - bz
    cx = r1y * r2z - r1z * r2y
    cy = r1z * r2x - r1x * r2z
    cz = r1x * r2y - r1y * r2x
    r0x, r0y, r0z = bx - ax, by - ay, bz - az
    r0sq = r0x * r0x + r0y * r0y + r0z * r0z
    den = cx * cx + cy * cy + cz * cz + rc2 * r0sq
    r1 = math.sqrt(r1x * r1x + r1y * r1y + r1z * r1z)
    r2 = math.sqrt(r2x * r2x + r2y * r2y + r2z * r2z)
    if den <= 1e-24 * r0sq * r0sq or r1 == 0.0 or r2 == 0.0:
        return 0.0, 0.0, 0.0
    k = (r0x * (r1x / r1 - r2x / r2) + r0y * (r1y / r1 - r2y / r2) + r0z * (r1z / r1 - r2z / r2)) / (FOUR_PI * den)
    return k * cx, k * cy, k * cz


@njit(cache=True, inline="always")
def _semi(px, py, pz, ax, ay, az, dx, dy, dz, rc2, scale2, growth, free_len, nx, ny, nz):
    """Velocity at P of a unit semi-infinite vortex from A along unit d (vorticity along d). The core
    radius grows by ``growth`` per metre beyond ``free_len`` downstream of A; the grown core acts only on
    the component along the unit normal n of the source's wake sheet (docs/vortex-lattice.md), the in-sheet
    component keeps the core ``rc2`` alone."""
    rx, ry, rz = px - ax, py - ay, pz - az
    r = math.sqrt(rx * rx + ry * ry + rz * rz)
    cx = dy * rz - dz * ry
    cy = dz * rx - dx * rz
    cz = dx * ry - dy * rx
    along = dx * rx + dy * ry + dz * rz
    s = along - free_len
    grown = growth * s if s > 0.0 else 0.0
    den = cx * cx + cy * cy + cz * cz + rc2
    if r == 0.0 or den <= 1e-24 * scale2:
        return 0.0, 0.0, 0.0
    k = (1.0 + along / r) / (FOUR_PI * den)
    if grown > 0.0:
        kn = ((1.0 + along / r) / (FOUR_PI * (den + grown * grown)) - k) * (cx * nx + cy * ny + cz * nz)
        return k * cx + kn * nx, k * cy + kn * ny, k * cz + kn * nz
    return k * cx, k * cy, k * cz


@njit(cache=True)
def _influence(points, dirs, A, B, TA, TB, wake, rc2, growth, free_len, sheet_n):
    """M[i, j] = (velocity at points[i] induced by unit horseshoe j) . dirs[i]   (1/m).

    Horseshoe j: infinity -> TA_j -> A_j -> B_j -> TB_j -> infinity, the semi-infinite legs along the unit
    vector ``wake``; in the reference geometry (wake along the chords) TA->A and B->TB are collinear with
    the legs, so this is the classical horseshoe with straight trailing legs from A and B. ``growth`` and
    ``free_len`` (n,) set the grown core of the semi-infinite legs, which acts only along ``sheet_n`` (n, 3),
    the unit normal of source j's wake sheet (:func:`_semi`)."""
    m = points.shape[0]
    n = A.shape[0]
    out = np.empty((m, n))
    dx, dy, dz = wake[0], wake[1], wake[2]
    for i in range(m):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        ex, ey, ez = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        for j in range(n):
            ax, ay, az = A[j, 0], A[j, 1], A[j, 2]
            bx, by, bz = B[j, 0], B[j, 1], B[j, 2]
            tax, tay, taz = TA[j, 0], TA[j, 1], TA[j, 2]
            tbx, tby, tbz = TB[j, 0], TB[j, 1], TB[j, 2]
            s2 = (bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2
            r = rc2[j]
            fl, nx, ny, nz = free_len[j], sheet_n[j, 0], sheet_n[j, 1], sheet_n[j, 2]
            u1, v1, w1 = _semi(px, py, pz, tax, tay, taz, dx, dy, dz, r, s2, growth, fl, nx, ny, nz)
            u2, v2, w2 = _seg(px, py, pz, tax, tay, taz, ax, ay, az, r)
            u3, v3, w3 = _seg(px, py, pz, ax, ay, az, bx, by, bz, r)
            u4, v4, w4 = _seg(px, py, pz, bx, by, bz, tbx, tby, tbz, r)
            u5, v5, w5 = _semi(px, py, pz, tbx, tby, tbz, dx, dy, dz, r, s2, growth, fl, nx, ny, nz)
            out[i, j] = (ex * (u2 + u3 + u4 + u5 - u1) + ey * (v2 + v3 + v4 + v5 - v1)
                         + ez * (w2 + w3 + w4 + w5 - w1))
    return out


# --------------------------------------------------------------------------- lattice
class Lattice:
    """Horseshoe-vortex lattice of a formation, assembled once in the reference geometry.

    Parameters
    ----------
    surfaces : sequence of (LiftingSurface, owner index) pairs
    offsets : (N, 3) m, CG of every owner in the common frame of the reference configuration
    s_ref : (N,) m^2 or scalar, reference area of each owner for its zero-lift drag (default: area of
        its surfaces with ``cd0_share``)
    cd0 : (N,) or scalar, zero-lift drag coefficient of each owner (default 0)
    wake_dir : unit vector, direction of the trailing legs (downstream) in the common frame (default -x)
    core_fraction : vortex core radius / source strip width (default 0)
    wake_core_growth : growth of the core radius of the semi-infinite legs per metre beyond half a chord
        behind the trailing edge, acting only on the velocity normal to the source's wake sheet (default
        0.1; docs/vortex-lattice.md)
    precompute : build the fast-path matrix K (costs an n^3 inverse; skip for very fine lattices, which
        then use the LU factors in :func:`evaluate`)

    Attributes (n panels, N owners, S strips; per-panel vectors in the owner's body axes, m)
    ----------
    owner (n,); coll, mid, A, B, TA, TB (n, 3): collocation point, Kutta-Joukowski force point on the bound
    vortex, bound-vortex end points and their trailing-edge points, relative to the owner CG; l (n, 3)
    bound vortex B - A; n0 (n, 3) geometric normals; n_base (n, 3) normals with incidence and camber;
    area (n,) m^2; ctrl (n,) channel or -1; gain (n,) rad per unit delta; strip (n,) strip index;
    strip_ptr (S+1,) panel ranges (the panels of a strip are contiguous, leading edge first);
    strip_surface, strip_owner, strip_chord, strip_width, strip_eta (S,), strip_mid (S, 3);
    surfaces, surface_owner; n_panels, n_strips, n_owners, n_controls; s_ref, cd0 (N,);
    aic (n, n) influence matrix, lu its scipy LU factors.
    """

    def __init__(self, surfaces, offsets, s_ref=None, cd0=0.0, wake_dir=(-1.0, 0.0, 0.0),
                 core_fraction=0.0, wake_core_growth=0.1, precompute=True):
        surfaces = list(surfaces)
        self.surfaces = [s for s, _ in surfaces]
        self.surface_owner = np.array([k for _, k in surfaces], dtype=np.int64)
        self.offsets = np.atleast_2d(np.asarray(offsets, float)).copy()
        N = self.offsets.shape[0]
        self.n_owners = N
        self.wake_dir = _unit(np.asarray(wake_dir, float))
        self.core_fraction = float(core_fraction)
        self.wake_core_growth = float(wake_core_growth)
        keys = ("A", "B", "TA", "TB", "coll", "mid", "area", "n0", "nb", "l", "hinge", "ctrl", "gain")
        parts = {k: [] for k in keys}
        owner, strip, share = [], [], []
        strip_ptr, s_surface, s_owner, s_chord, s_eta, s_clmax, s_clmin = [0], [], [], [], [], [], []
        n_strip = 0
        for isurf, (surf, k) in enumerate(surfaces):
            if not 0 <= k < N:
                raise ValueError(f"surface {surf.name!r}: owner {k} outside 0..{N - 1}")
            p = _panel_surface(surf)
            for key in keys:
                parts[key].append(p[key])
            npan = p["A"].shape[0]
            owner.append(np.full(npan, k, dtype=np.int64))
            share.append(np.full(npan, bool(surf.cd0_share)))
            strip.append(n_strip + np.repeat(np.arange(p["n_span"]), p["n_chord"]))
            for _ in range(p["n_span"]):
                strip_ptr.append(strip_ptr[-1] + p["n_chord"])
            s_surface += [isurf] * p["n_span"]
            s_owner += [k] * p["n_span"]
            s_chord.append(p["strip_chord"])
            s_eta.append(p["strip_eta"])
            s_clmax += [surf.cl_max] * p["n_span"]
            s_clmin += [surf.cl_min] * p["n_span"]
            n_strip += p["n_span"]
        cat = {k: np.ascontiguousarray(np.concatenate(v)) for k, v in parts.items()}
        self.A, self.B, self.coll, self.mid = cat["A"], cat["B"], cat["coll"], cat["mid"]
        self.TA, self.TB = cat["TA"], cat["TB"]
        self.area, self.n0, self.l = cat["area"], cat["n0"], cat["l"]
        self.n_base, self.hinge = cat["nb"], cat["hinge"]
        self.ctrl, self.gain = cat["ctrl"].astype(np.int64), cat["gain"]
        self.owner = np.concatenate(owner)
        self.strip = np.concatenate(strip).astype(np.int64)
        self.strip_ptr = np.asarray(strip_ptr, dtype=np.int64)
        self.strip_surface = np.asarray(s_surface, dtype=np.int64)
        self.strip_owner = np.asarray(s_owner, dtype=np.int64)
        self.strip_chord = np.concatenate(s_chord)
        self.strip_eta = np.concatenate(s_eta)
        self.strip_cl_max = np.asarray(s_clmax, float)
        self.strip_cl_min = np.asarray(s_clmin, float)
        self._free_len = np.ascontiguousarray(0.5 * self.strip_chord[self.strip])
        self.strip_width = np.array([np.linalg.norm(self.l[self.strip_ptr[s]]) for s in range(n_strip)])
        self.strip_mid = np.array([self.mid[self.strip_ptr[s]:self.strip_ptr[s + 1]].mean(axis=0)
                                   for s in range(n_strip)]).reshape(-1, 3)
        self.n_panels = self.A.shape[0]
        self.n_strips = n_strip
        self.n_controls = int(self.ctrl.max()) + 1 if self.n_panels else 0
        # rotated-normal pieces for the exact hinge rotation n = nb cos + (h x nb) sin + h (h.nb)(1 - cos)
        self._hxn = np.ascontiguousarray(np.cross(self.hinge, self.n_base))
        self._hhn = np.ascontiguousarray(self.hinge * np.sum(self.hinge * self.n_base, axis=1)[:, None])
        # force directions: e1 = n0, e2 = l^ x n0; KJ pieces e1 x l, e2 x l
        self.e1 = self.n0
        self.e2 = np.ascontiguousarray(np.cross(_unit(self.l), self.n0))
        self._e1xl = np.ascontiguousarray(np.cross(self.e1, self.l))
        self._e2xl = np.ascontiguousarray(np.cross(self.e2, self.l))
        # zero-lift drag weights: cd0_k S_k A_i / A_k  (m^2)
        share = np.concatenate(share)
        self.cd0 = np.broadcast_to(np.asarray(cd0, float), (N,)).copy()
        a_share = np.where(share, self.area, 0.0)
        a_owner = np.bincount(self.owner, weights=a_share, minlength=N)
        self.s_ref = a_owner.copy() if s_ref is None else np.broadcast_to(np.asarray(s_ref, float), (N,)).copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(a_owner[self.owner] > 0, a_share / a_owner[self.owner], 0.0)
        self._cd0w = self.cd0[self.owner] * self.s_ref[self.owner] * w
        self._collect_polars([s for s, _ in surfaces])
        # assembly in the reference geometry
        A_mat, Wn, Wt = _assemble(self, np.repeat(np.eye(3)[None], N, axis=0), self.offsets, self.wake_dir)
        self.aic = A_mat
        self.lu = scipy.linalg.lu_factor(A_mat)
        self._Wn, self._Wt = Wn, Wt
        self._K = None
        self.fast_matrix = None
        self._strip_response()
        if precompute:
            self.precompute()

    def _collect_polars(self, surfaces) -> None:
        """Strips with a section polar, their tables (padded to one length) and the lattice's own section."""
        polars: list = []
        strip_polar = np.full(self.n_strips, -1, dtype=np.int64)
        a0_lat = np.zeros(self.n_strips)
        for s in range(self.n_strips):
            surf = surfaces[self.strip_surface[s]]
            a0_lat[s] = surf.zero_lift_angle
            if surf.polar is None:
                continue
            if not any(surf.polar is p for p in polars):
                polars.append(surf.polar)
            strip_polar[s] = next(i for i, p in enumerate(polars) if p is surf.polar)
            self.strip_cl_max[s] = surf.polar.cl_max
        self.polars = polars
        self.strip_polar = strip_polar
        self.polar_strips = np.flatnonzero(strip_polar >= 0).astype(np.int64)
        m = max((p.alpha_rad.size for p in polars), default=2)
        P = max(len(polars), 1)
        self._pol_a0, self._pol_da = np.zeros(P), np.ones(P)
        self._pol_n = np.full(P, 2, dtype=np.int64)
        self._pol_cl, self._pol_cd = np.zeros((P, m)), np.zeros((P, m))
        self._pol_scl, self._pol_scd = np.zeros((P, m)), np.zeros((P, m))
        for i, p in enumerate(polars):
            k = p.alpha_rad.size
            self._pol_a0[i], self._pol_da[i], self._pol_n[i] = p.alpha_rad[0], p.alpha_step_rad, k
            self._pol_cl[i, :k], self._pol_cd[i, :k] = p.cl, p.cd
            self._pol_cl[i, k:], self._pol_cd[i, k:] = p.cl[-1], p.cd[-1]
            # monotone cubic (PCHIP) node slopes, per rad
            self._pol_scl[i, :k] = pchip_slopes(p.alpha_rad, p.cl)
            self._pol_scd[i, :k] = pchip_slopes(p.alpha_rad, p.cd)
        panel_polar = strip_polar[self.strip] >= 0
        self._cd0w = np.where(panel_polar, 0.0, self._cd0w)  # the polar's c_d replaces the C_D0 share
        self._a0_lat = np.ascontiguousarray(a0_lat[self.polar_strips])
        self._lxn = np.ascontiguousarray(np.cross(_unit(self.l), self.n_base))

    def _strip_response(self) -> None:
        """Strip circulations per unit normal-wash: SK (S_p x n) rows of A^-1 summed over each polar strip,
        H (S_p x S_p) = SK summed over the columns of each polar strip."""
        self._SK, self._H = _strip_matrices(self, lambda E: scipy.linalg.lu_solve(self.lu, E, trans=1).T)

    @property
    def polar_args(self) -> tuple:
        """The section-polar arrays of the compiled kernels (:func:`_decamber`)."""
        return (self.polar_strips, self.strip_polar, self._SK, self._H, self._lxn, self._a0_lat, self._pol_a0,
                self._pol_da, self._pol_n, self._pol_cl, self._pol_cd, self._pol_scl, self._pol_scd, self.area)

    def precompute(self):
        """Build K = [A^-1; Wn A^-1; Wt A^-1] (3n x n) for the fast path from the LU factors, and its
        mirror-symmetric split :attr:`fast_matrix` (:func:`_mirror_split`)."""
        if self._K is None:
            n = self.n_panels
            Ainv = scipy.linalg.lu_solve(self.lu, np.eye(n))
            self._K = np.ascontiguousarray(np.vstack([Ainv, self._Wn @ Ainv, self._Wt @ Ainv]))
            self.fast_matrix = _mirror_split(self, self._K)
        return self._K

    def owner_area(self) -> np.ndarray:
        """Total panel area of every owner (N,) m^2."""
        return np.bincount(self.owner, weights=self.area, minlength=self.n_owners)

    def points_common(self, rotations=None, positions=None, which="coll") -> np.ndarray:
        """Panel points ('coll' or 'mid') in the common frame, for owner rotations (N,3,3) body -> common
        and CG positions (N,3) (default: the reference configuration). Use it to sample a wind field."""
        R = _default_rot(self, rotations)
        p = self.offsets if positions is None else np.asarray(positions, float)
        loc = getattr(self, which)
        return p[self.owner] + np.einsum("nij,nj->ni", R[self.owner], loc)

    def wind_to_body(self, wind_common, rotations) -> np.ndarray:
        """Rotate per-panel wind vectors (n,3) from the common frame into the owner's body axes."""
        R = np.asarray(rotations, float)
        return np.einsum("nji,nj->ni", R[self.owner], np.asarray(wind_common, float))

    def min_leg_clearance(self) -> float:
        """Smallest distance, relative to the strip width, from a collocation point to a trailing leg of
        another surface that passes it downstream (values << 0.5 warn of spurious induced velocities)."""
        P = self.offsets[self.owner] + self.coll
        ends = np.vstack([self.offsets[self.owner] + self.TA, self.offsets[self.owner] + self.TB])
        surf_of_panel = np.repeat(self.strip_surface, np.diff(self.strip_ptr))
        src_surf = np.concatenate([surf_of_panel, surf_of_panel])
        width = np.concatenate([np.linalg.norm(self.l, axis=1)] * 2)
        d = self.wake_dir
        best = np.inf
        for i in range(P.shape[0]):
            r = P[i] - ends
            ahead = r @ d > 0.0
            other = src_surf != surf_of_panel[i]
            h = np.linalg.norm(r - np.outer(r @ d, d), axis=1)
            mask = ahead & other
            if mask.any():
                best = min(best, float(np.min(h[mask] / width[mask])))
        return best


def _strip_matrices(lat: Lattice, solve_transposed):
    """SK (S_p x n) and H (S_p x S_p) of :meth:`Lattice._strip_response`; ``solve_transposed(E)`` returns
    (A^-T E)^T, i.e. E^T A^-1, for the indicator columns E (n x S_p) of the polar strips."""
    ps = lat.polar_strips
    E = np.zeros((lat.n_panels, ps.size))
    for k, s in enumerate(ps):
        E[lat.strip_ptr[s]:lat.strip_ptr[s + 1], k] = 1.0
    SK = solve_transposed(E) if ps.size else np.zeros((0, lat.n_panels))
    return np.ascontiguousarray(SK), np.ascontiguousarray(SK @ E)


def _default_rot(lat, rotations):
    if rotations is None:
        return np.repeat(np.eye(3)[None], lat.n_owners, axis=0)
    return np.asarray(rotations, float)


def _assemble(lat: Lattice, R, p, wake):
    """Influence matrices in a geometry with owner rotations R (N,3,3) body->common, CG positions p."""
    Ro = R[lat.owner]

    def tr(v, with_pos):
        out = np.einsum("nij,nj->ni", Ro, v)
        return np.ascontiguousarray(out + p[lat.owner] if with_pos else out)

    A, B, coll, mid = tr(lat.A, True), tr(lat.B, True), tr(lat.coll, True), tr(lat.mid, True)
    TA, TB = tr(lat.TA, True), tr(lat.TB, True)
    n0, e2 = tr(lat.n0, False), tr(lat.e2, False)
    rc2 = (lat.core_fraction * np.linalg.norm(lat.l, axis=1)) ** 2
    wake = np.ascontiguousarray(_unit(np.asarray(wake, float)))
    g, fl = lat.wake_core_growth, lat._free_len
    # wake-sheet normal of every source: perpendicular to the trailing legs and to its bound vortex
    sn = np.cross(wake[None, :], tr(lat.l, False))
    sn_norm = np.linalg.norm(sn, axis=1, keepdims=True)
    sn = np.ascontiguousarray(np.where(sn_norm > 1e-9 * np.linalg.norm(lat.l, axis=1, keepdims=True),
                                       sn / np.maximum(sn_norm, 1e-300), n0))
    A_mat = _influence(coll, n0, A, B, TA, TB, wake, rc2, g, fl, sn)
    Wn = _influence(mid, n0, A, B, TA, TB, wake, rc2, g, fl, sn)
    Wt = _influence(mid, e2, A, B, TA, TB, wake, rc2, g, fl, sn)
    return A_mat, Wn, Wt


# --------------------------------------------------------------------------- results
class VLMResult(NamedTuple):
    """Loads of one evaluation (owner body axes, SI)."""

    force_body: np.ndarray
    """(N, 3) N, aerodynamic force on every owner (incl. zero-lift drag)"""
    moment_body: np.ndarray
    """(N, 3) N m, aerodynamic moment about every owner's CG"""
    gamma: np.ndarray
    """(n,) m^2/s, panel circulations (positive: force along the lift-positive normal)"""
    strip_cl: np.ndarray
    """(S,) section lift coefficient of every strip, 2 Gamma_strip / (|v| c)"""
    near_stall: np.ndarray
    """(S,) bool, strip c_l above 0.9 cl_max (or below 0.9 cl_min)"""
    force_induced_body: np.ndarray
    """(N, 3) N, part of force_body due to the induced velocity at the bound vortices"""


# --------------------------------------------------------------------------- per-step kernels
@njit(cache=True, inline="always")
def _air(vb, om, r0, r1, r2, wx, wy, wz):
    """v_air = v_body + omega x r - wind."""
    return (vb[0] + om[1] * r2 - om[2] * r1 - wx,
            vb[1] + om[2] * r0 - om[0] * r2 - wy,
            vb[2] + om[0] * r1 - om[1] * r0 - wz)


@njit(cache=True)
def _velocities(owner, coll, mid, v_body, omega, wind):
    n = owner.shape[0]
    vc = np.empty((n, 3))
    vm = np.empty((n, 3))
    for i in range(n):
        o = owner[i]
        a = _air(v_body[o], omega[o], coll[i, 0], coll[i, 1], coll[i, 2], wind[i, 0], wind[i, 1], wind[i, 2])
        b = _air(v_body[o], omega[o], mid[i, 0], mid[i, 1], mid[i, 2], wind[i, 0], wind[i, 1], wind[i, 2])
        vc[i, 0], vc[i, 1], vc[i, 2] = a
        vm[i, 0], vm[i, 1], vm[i, 2] = b
    return vc, vm


@njit(cache=True)
def _rhs(vc, nb, hxn, hhn, ctrl, gain, delta):
    """b_i = v_i . n_i(delta), exact rotation of the normal about the hinge line."""
    n = vc.shape[0]
    b = np.empty(n)
    for i in range(n):
        d0 = vc[i, 0] * nb[i, 0] + vc[i, 1] * nb[i, 1] + vc[i, 2] * nb[i, 2]
        ch = ctrl[i]
        if ch >= 0:
            th = gain[i] * delta[ch]
            c, s = math.cos(th), math.sin(th)
            d1 = vc[i, 0] * hxn[i, 0] + vc[i, 1] * hxn[i, 1] + vc[i, 2] * hxn[i, 2]
            d2 = vc[i, 0] * hhn[i, 0] + vc[i, 1] * hhn[i, 1] + vc[i, 2] * hhn[i, 2]
            b[i] = c * d0 + s * d1 + (1.0 - c) * d2
        else:
            b[i] = d0
    return b


@njit(cache=True)
def _loads(owner, mid, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord, clmax, clmin, n_owner,
           vm, gamma, wn, wt, rho):
    n = owner.shape[0]
    force = np.zeros((n_owner, 3))
    moment = np.zeros((n_owner, 3))
    f_ind = np.zeros((n_owner, 3))
    for i in range(n):
        o = owner[i]
        ux, uy, uz = -vm[i, 0], -vm[i, 1], -vm[i, 2]  # free stream at the bound vortex
        g = rho * gamma[i]
        # rho Gamma (U x l)
        fx = g * (uy * l[i, 2] - uz * l[i, 1])
        fy = g * (uz * l[i, 0] - ux * l[i, 2])
        fz = g * (ux * l[i, 1] - uy * l[i, 0])
        # rho Gamma (w_ind x l) = rho Gamma [(w.e1)(e1 x l) + (w.e2)(e2 x l)]
        ix = g * (wn[i] * e1xl[i, 0] + wt[i] * e2xl[i, 0])
        iy = g * (wn[i] * e1xl[i, 1] + wt[i] * e2xl[i, 1])
        iz = g * (wn[i] * e1xl[i, 2] + wt[i] * e2xl[i, 2])
        # zero-lift drag share along the local free stream
        sp = math.sqrt(ux * ux + uy * uy + uz * uz)
        k = 0.5 * rho * cd0w[i] * sp
        fx += ix + k * ux
        fy += iy + k * uy
        fz += iz + k * uz
        f_ind[o, 0] += ix
        f_ind[o, 1] += iy
        f_ind[o, 2] += iz
        force[o, 0] += fx
        force[o, 1] += fy
        force[o, 2] += fz
        rx, ry, rz = mid[i, 0], mid[i, 1], mid[i, 2]
        moment[o, 0] += ry * fz - rz * fy
        moment[o, 1] += rz * fx - rx * fz
        moment[o, 2] += rx * fy - ry * fx
    ns = strip_chord.shape[0]
    cl = np.empty(ns)
    flag = np.zeros(ns, dtype=np.bool_)
    for s in range(ns):
        gs = 0.0
        vx = vy = vz = 0.0
        for i in range(strip_ptr[s], strip_ptr[s + 1]):
            gs += gamma[i]
            vx += vm[i, 0]
            vy += vm[i, 1]
            vz += vm[i, 2]
        m = strip_ptr[s + 1] - strip_ptr[s]
        sp = math.sqrt(vx * vx + vy * vy + vz * vz) / m
        c = 2.0 * gs / (sp * strip_chord[s]) if sp > 0.0 else 0.0
        cl[s] = c
        flag[s] = (c > 0.9 * clmax[s]) or (c < 0.9 * clmin[s])
    return force, moment, f_ind, cl, flag


DECAMBER_ITERATIONS = 40
"""Most strip iterations of the section-polar correction."""
DECAMBER_TOLERANCE_RAD = 1e-9
"""The iteration stops when no strip rotation changes by more than this (the count depends only on the
inputs, so a step stays deterministic)."""
DECAMBER_RELAXATION = 1.0
"""Relaxation of the strip iteration. With the 2-D update a spanwise-smooth error dies in one step; an
error that alternates from strip to strip decays by about 1 - kappa - (a_p / 2 pi)(1 - kappa) per step
(kappa: the lattice's response to it relative to 2-D, a_p: the polar's local slope), slowly at c_l,max and
still below 1 for the gentle post-stall slopes of the committed polars (>= -2.2 per rad)."""


@njit(cache=True, inline="always")
def _table(a0, da, n, row, slope, alpha):
    """Cubic Hermite interpolation (node slopes ``slope``, per rad) on a uniform grid: C1, so that finite-
    difference Jacobians do not depend on the step; below the grid the first slope, above it held."""
    x = (alpha - a0) / da
    if x <= 0.0:
        return row[0] + (alpha - a0) * slope[0]
    if x >= n - 1:
        return row[n - 1]
    i = int(x)
    t = x - i
    t2 = t * t
    t3 = t2 * t
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * row[i] + (t3 - 2.0 * t2 + t) * da * slope[i]
            + (-2.0 * t3 + 3.0 * t2) * row[i + 1] + (t3 - t2) * da * slope[i + 1])


@njit(cache=True)
def _decamber(polar, b, vc, vm, strip_ptr, strip_chord, theta0):
    """Strip rotations theta (rad) that make every polar strip's lattice c_l equal its polar's c_l(alpha_e).

    Strip s with circulation Gamma_s, air speed V_s and chord c_s has c_l,lat = 2 Gamma_s / (V_s c_s); the
    lattice's own section is thin-airfoil, c_l,lat = 2 pi (alpha_e + theta_s - alpha_0,lat), so the
    effective angle of attack (geometric + induced) is alpha_e = c_l,lat / (2 pi) - theta_s + alpha_0,lat.
    Rotating the strip's normals by theta_s about the bound vortex adds theta_s T_s to its normal-wash,
    T_s = mean over the strip of v_coll . (l^ x n), so Gamma_s = Gamma_s,0 + sum_s' H_ss' T_s' theta_s'.
    Jacobi iteration: theta_s += w (c_l,polar(alpha_e) - c_l,lat) / (2 pi). Returns theta, T and the
    profile drag coefficient c_d(alpha_e) of every polar strip. ``theta0``: the start (a previous solution,
    e.g. the SITL's last stage; length 0: zeros); the answer does not depend on it beyond the tolerance."""
    (ps, spol, SK, H, lxn, a0lat, pa0, pda, pn, pcl, pcd, pscl, pscd, area) = polar
    n_p = ps.shape[0]
    g0 = _matvec(SK, b)
    T = np.empty(n_p)
    V = np.empty(n_p)
    for k in range(n_p):
        s = ps[k]
        t = 0.0
        vx = vy = vz = 0.0
        for i in range(strip_ptr[s], strip_ptr[s + 1]):
            t += vc[i, 0] * lxn[i, 0] + vc[i, 1] * lxn[i, 1] + vc[i, 2] * lxn[i, 2]
            vx += vm[i, 0]
            vy += vm[i, 1]
            vz += vm[i, 2]
        m = strip_ptr[s + 1] - strip_ptr[s]
        T[k] = t / m
        V[k] = math.sqrt(vx * vx + vy * vy + vz * vz) / m
    theta = theta0.copy() if theta0.shape[0] == n_p else np.zeros(n_p)
    y = np.zeros(n_p)
    alpha_e = np.empty(n_p)
    two_pi = 2.0 * math.pi
    g = g0
    warm = theta0.shape[0] == n_p
    for it in range(DECAMBER_ITERATIONS + 1):
        if it > 0 or warm:
            for k in range(n_p):
                y[k] = T[k] * theta[k]
            g = g0 + _matvec(H, y)
        largest = 0.0
        for k in range(n_p):
            s = ps[k]
            c = 2.0 * g[k] / (V[k] * strip_chord[s]) if V[k] > 0.0 else 0.0
            ae = c / two_pi - theta[k] + a0lat[k]
            alpha_e[k] = ae
            i = spol[s]
            d = DECAMBER_RELAXATION * (_table(pa0[i], pda[i], pn[i], pcl[i], pscl[i], ae) - c) / two_pi
            if it < DECAMBER_ITERATIONS:
                theta[k] += d
            largest = max(largest, abs(d))
        if largest < DECAMBER_TOLERANCE_RAD:
            break
    cd = np.empty(n_p)
    for k in range(n_p):
        i = spol[ps[k]]
        cd[k] = pcd[i, 0] if alpha_e[k] < pa0[i] else _table(pa0[i], pda[i], pn[i], pcd[i], pscd[i], alpha_e[k])
    return theta, T, cd


@njit(cache=True)
def _polar_rhs(polar, b, vc, vm, strip_ptr, strip_chord, cd0w, theta0):
    """Normal-wash with the polar strips' rotations and the per-panel profile-drag weights (m^2)."""
    ps = polar[0]
    area = polar[13]
    cdw = cd0w.copy()
    if ps.shape[0] == 0:
        return b, cdw, np.zeros(0)
    theta, T, cd = _decamber(polar, b, vc, vm, strip_ptr, strip_chord, theta0)
    out = b.copy()
    for k in range(ps.shape[0]):
        s = ps[k]
        for i in range(strip_ptr[s], strip_ptr[s + 1]):
            out[i] += theta[k] * T[k]
            cdw[i] = cd[k] * area[i]
    return out, cdw, theta


@njit(cache=True)
def _step(owner, coll, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord,
          clmax, clmin, n_owner, polar, v_body, omega, wind, delta, rho, theta0):
    """One frozen-geometry evaluation: velocities, RHS, section-polar correction, K b, Kutta-Joukowski loads;
    also the polar strips' rotations (the next call's ``theta0``)."""
    vc, vm = _velocities(owner, coll, mid, v_body, omega, wind)
    return _step_velocities(owner, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord,
                            clmax, clmin, n_owner, polar, vc, vm, delta, rho, theta0)


@njit(cache=True)
def _step_velocities(owner, mid, nb, hxn, hhn, ctrl, gain, fm, l, e1xl, e2xl, cd0w, strip_ptr, strip_chord,
                     clmax, clmin, n_owner, polar, vc, vm, delta, rho, theta0):
    b0 = _rhs(vc, nb, hxn, hhn, ctrl, gain, delta)
    b, cdw, theta = _polar_rhs(polar, b0, vc, vm, strip_ptr, strip_chord, cd0w, theta0)
    n = owner.shape[0]
    sol = _fast_matvec(fm, b, 3 * n)
    gamma = sol[:n]
    force, moment, f_ind, cl, flag = _loads(owner, mid, l, e1xl, e2xl, cdw, strip_ptr, strip_chord, clmax,
                                            clmin, n_owner, vm, gamma, sol[n:2 * n], sol[2 * n:], rho)
    return force, moment, f_ind, gamma, cl, flag, theta


# --------------------------------------------------------------------------- public evaluation
def _wind(lat: Lattice, wind):
    if wind is None:
        return np.zeros((lat.n_panels, 3))
    w = np.asarray(wind, float)
    if w.shape == (3,):
        return np.ascontiguousarray(np.broadcast_to(w, (lat.n_panels, 3)))
    return np.ascontiguousarray(w)


def _delta(lat: Lattice, delta):
    if delta is None:
        return np.zeros(max(lat.n_controls, 1))
    d = np.asarray(delta, float)
    if d.shape[0] < lat.n_controls:
        raise ValueError(f"delta has {d.shape[0]} entries, the lattice uses {lat.n_controls} channels")
    return d


def panel_air_velocity(lat: Lattice, v_body, omega_body, wind_body=None):
    """Velocity of every collocation point and bound-vortex midpoint relative to the air (n,3) m/s,
    owner body axes: v = v_body[owner] + omega_body[owner] x r - wind (wind per panel, owner axes)."""
    return _velocities(lat.owner, lat.coll, lat.mid, np.ascontiguousarray(v_body, dtype=float),
                       np.ascontiguousarray(omega_body, dtype=float), _wind(lat, wind_body))


NO_START = np.zeros(0)
"""``theta0`` of a cold start of the strip iteration."""


def _result(out):
    force, moment, f_ind, gamma, cl, flag = out[:6]
    return VLMResult(force, moment, gamma, cl, flag, f_ind)


def evaluate(lat: Lattice, v_body, omega_body, wind_body=None, delta=None, rho=1.225) -> VLMResult:
    """Aerodynamic loads with the frozen reference geometry (fast path).

    v_body, omega_body : (N, 3) CG velocity relative to the earth (m/s) and angular velocity (rad/s) of
        every owner in its body axes; wind_body : (n, 3) wind velocity at every panel in its owner's body
        axes (m/s), (3,) for uniform, or None; delta : control vector (rad); rho : air density (kg/m^3).
    """
    vb = np.ascontiguousarray(v_body, dtype=float)
    om = np.ascontiguousarray(omega_body, dtype=float)
    if lat._K is None:
        vc, vm = panel_air_velocity(lat, vb, om, wind_body)
        return evaluate_velocities(lat, vc, vm, delta, rho)
    return _result(_step(lat.owner, lat.coll, lat.mid, lat.n_base, lat._hxn, lat._hhn, lat.ctrl, lat.gain,
                         lat.fast_matrix, lat.l, lat._e1xl, lat._e2xl, lat._cd0w, lat.strip_ptr, lat.strip_chord,
                         lat.strip_cl_max, lat.strip_cl_min, lat.n_owners, lat.polar_args, vb, om,
                         _wind(lat, wind_body), _delta(lat, delta), float(rho), NO_START))


def evaluate_velocities(lat: Lattice, v_coll, v_mid, delta=None, rho=1.225) -> VLMResult:
    """As :func:`evaluate`, from the air-relative velocities (n,3) of the collocation points and of the
    bound-vortex midpoints in the owners' body axes (see :func:`panel_air_velocity`)."""
    vc = np.ascontiguousarray(v_coll, dtype=float)
    vm = np.ascontiguousarray(v_mid, dtype=float)
    d = _delta(lat, delta)
    if lat._K is not None:
        return _result(_step_velocities(lat.owner, lat.mid, lat.n_base, lat._hxn, lat._hhn, lat.ctrl, lat.gain,
                                        lat.fast_matrix, lat.l, lat._e1xl, lat._e2xl, lat._cd0w, lat.strip_ptr,
                                        lat.strip_chord, lat.strip_cl_max, lat.strip_cl_min, lat.n_owners,
                                        lat.polar_args, vc, vm, d, float(rho), NO_START))
    b, cdw, _ = _polar_rhs(lat.polar_args, _rhs(vc, lat.n_base, lat._hxn, lat._hhn, lat.ctrl, lat.gain, d), vc, vm,
                           lat.strip_ptr, lat.strip_chord, lat._cd0w, NO_START)
    gamma = scipy.linalg.lu_solve(lat.lu, b)
    return _result(_finish(lat, lat.mid, lat.l, lat._e1xl, lat._e2xl, vm, gamma, lat._Wn @ gamma,
                           lat._Wt @ gamma, rho, cdw))


def _finish(lat, mid, l, e1xl, e2xl, vm, gamma, wn, wt, rho, cdw=None):
    cdw = lat._cd0w if cdw is None else cdw
    force, moment, f_ind, cl, flag = _loads(lat.owner, mid, l, e1xl, e2xl, cdw, lat.strip_ptr,
                                            lat.strip_chord, lat.strip_cl_max, lat.strip_cl_min, lat.n_owners,
                                            np.ascontiguousarray(vm), gamma, wn, wt, float(rho))
    return force, moment, f_ind, gamma, cl, flag


def solve_full(lat: Lattice, v_body, omega_body, wind_body=None, delta=None, rho=1.225, rotations=None,
               positions=None, wake_dir=None) -> VLMResult:
    """Slow reference: re-assemble and solve in the displaced geometry.

    rotations : (N, 3, 3) owner body -> common frame (default identity); positions : (N, 3) m, owner CGs in
    the common frame (default the reference offsets); wake_dir : trailing-leg direction in the common
    frame (default the lattice's). Other inputs and the result exactly as in :func:`evaluate` (owner body
    axes); at the reference geometry both agree to round-off.
    """
    R = _default_rot(lat, rotations)
    p = lat.offsets if positions is None else np.asarray(positions, float)
    wake = lat.wake_dir if wake_dir is None else wake_dir
    A_mat, Wn, Wt = _assemble(lat, R, p, wake)
    vc, vm = panel_air_velocity(lat, v_body, omega_body, wind_body)
    # the tangency and KJ terms are frame invariant: normals, velocities and l rotate together with the
    # owner, so they are evaluated in owner axes; only the influence matrices see the displacement
    b = _rhs(vc, lat.n_base, lat._hxn, lat._hhn, lat.ctrl, lat.gain, _delta(lat, delta))
    polar = lat.polar_args
    if lat.polar_strips.size:  # the strip response of the displaced geometry
        SK, H = _strip_matrices(lat, lambda E: np.linalg.solve(A_mat.T, E).T)
        polar = polar[:2] + (SK, H) + polar[4:]
    b, cdw, _ = _polar_rhs(polar, b, vc, vm, lat.strip_ptr, lat.strip_chord, lat._cd0w, NO_START)
    gamma = np.linalg.solve(A_mat, b)
    return _result(_finish(lat, lat.mid, lat.l, lat._e1xl, lat._e2xl, vm, gamma, Wn @ gamma, Wt @ gamma, rho,
                           cdw))


def frozen_geometry_error(lat: Lattice, v_body, omega_body, wind_body=None, delta=None, rho=1.225,
                          rotations=None, positions=None, wake_dir=None) -> dict[str, float]:
    """Difference between the frozen fast path and the re-assembled reference at a displaced geometry.

    Returns max over owners of |dF| / max|F| and |dM| / max|M| (norms over the 3 components), and the
    largest strip c_l difference; also both results under 'frozen' and 'full'."""
    fr = evaluate(lat, v_body, omega_body, wind_body, delta, rho)
    fu = solve_full(lat, v_body, omega_body, wind_body, delta, rho, rotations, positions, wake_dir)
    fscale = np.max(np.linalg.norm(fu.force_body, axis=1))
    mscale = np.max(np.linalg.norm(fu.moment_body, axis=1))
    return {
        "force": float(np.max(np.linalg.norm(fr.force_body - fu.force_body, axis=1)) / fscale),
        "moment": float(np.max(np.linalg.norm(fr.moment_body - fu.moment_body, axis=1)) / mscale),
        "strip_cl": float(np.max(np.abs(fr.strip_cl - fu.strip_cl))),
        "frozen": fr,
        "full": fu,
    }


def warmup() -> None:
    """Compile (or load from cache) every numba kernel on a tiny lattice."""
    s = LiftingSurface((0.0, -1.0, 0.0), (0.0, 1.0, 0.0), 0.3, 0.3, n_chord=2, n_span=2,
                       control_chord_fraction=0.25, control_channel=0)
    lat = Lattice([(s, 0)], np.zeros((1, 3)), cd0=0.01)
    v = np.array([[10.0, 0.0, 1.0]])
    w = np.zeros((1, 3))
    evaluate(lat, v, w, None, np.array([0.01]), 1.2)
    vc, vm = panel_air_velocity(lat, v, w)
    evaluate_velocities(lat, vc, vm, np.array([0.01]), 1.2)
    solve_full(lat, v, w, None, np.array([0.01]), 1.2)
