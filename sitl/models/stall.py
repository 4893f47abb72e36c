"""Local stall margin of the wing strips: c_l / c_l,max (ground truth, from the vortex lattice).

The stall margin of a strip is its section lift coefficient over its maximum, ``c_l / c_l,max``
(:attr:`sitl.models.vlm.VLMResult.strip_cl` over :attr:`sitl.models.vlm.Lattice.strip_cl_max`); 1 is the local stall,
the paper's requirement (Sect. 3.1) keeps it below 0.9. Only wing strips count (strips of the surfaces
whose name starts with ``wing_``); the tails' strips are left out. The worst strip of an aircraft is the
one with the largest c_l / c_l,max over its wing strips.

Wing strips are taken in spanwise order, from the left tip of the formation (aircraft 0's left wing
tip) to the right tip: sorted by the spanwise coordinate of their mid point in the reference geometry
(owner offset + strip mid point, common frame y).
"""

from __future__ import annotations

import numpy as np


def is_wing_surface(name: str) -> bool:
    """True for a wing surface (``wing_left_1``, ``wing_right_1``, ...)."""
    return name.startswith("wing_")


class StallMargins:
    """Spanwise order of a lattice's wing strips and the margins of one strip c_l vector.

    Attributes: ``wing_strips`` (W,) lattice strip indices, left tip -> right tip; ``owner`` (W,) their
    aircraft; ``eta`` (W,) their station on their surface (:attr:`sitl.models.vlm.Lattice.strip_eta`);
    ``y_m`` (W,) spanwise coordinate of their mid point in the reference geometry (m, common frame);
    ``span_index`` (S,) position of every lattice strip in that order (-1: not a wing strip).
    """

    def __init__(self, lattice):
        lat = lattice
        self.lattice = lat
        wing = np.array([is_wing_surface(lat.surfaces[s].name) for s in lat.strip_surface], dtype=bool)
        idx = np.nonzero(wing)[0]
        y = lat.offsets[lat.strip_owner[idx], 1] + lat.strip_mid[idx, 1]
        order = np.argsort(y, kind="stable")
        self.wing_strips = idx[order].astype(np.int64)
        self.owner = lat.strip_owner[self.wing_strips].astype(np.int64)
        self.eta = np.asarray(lat.strip_eta, float)[self.wing_strips]
        self.y_m = y[order]
        self.n = int(lat.n_owners)
        self.span_index = np.full(lat.n_strips, -1, dtype=np.int64)  # lattice strip -> spanwise position
        self.span_index[self.wing_strips] = np.arange(self.wing_strips.size)
        groups = [np.nonzero(self.owner == k)[0] for k in range(self.n)]
        width = max([g.size for g in groups], default=0)
        self._group = np.zeros((self.n, max(width, 1)), dtype=np.int64)  # spanwise positions of every aircraft
        self._member = np.zeros((self.n, max(width, 1)), dtype=bool)
        for k, g in enumerate(groups):
            self._group[k, :g.size], self._member[k, :g.size] = g, True
        self._has = self._member.any(axis=1)

    def ratio(self, strip_cl, strip_cl_max=None) -> np.ndarray:
        """c_l / c_l,max (W,) of the wing strips in spanwise order (``strip_cl`` (S,) of the lattice;
        ``strip_cl_max`` (S,) default: the lattice's)."""
        cl_max = self.lattice.strip_cl_max if strip_cl_max is None else strip_cl_max
        w = self.wing_strips
        return np.asarray(strip_cl, float)[w] / np.asarray(cl_max, float)[w]

    def worst(self, ratio) -> tuple[np.ndarray, np.ndarray]:
        """Largest c_l / c_l,max of every aircraft (N,) and the lattice strip where it occurs (N,; -1 and
        NaN for an aircraft without wing strips), from the spanwise ``ratio`` (W,) of :meth:`ratio`."""
        ratio = np.asarray(ratio, float)
        if not ratio.size:
            return np.full(self.n, np.nan), np.full(self.n, -1, dtype=np.int64)
        vals = np.where(self._member, ratio[self._group], -np.inf)
        j = np.argmax(vals, axis=1)
        pos = self._group[np.arange(self.n), j]
        worst = np.where(self._has, ratio[pos], np.nan)
        where = np.where(self._has, self.wing_strips[pos], -1)
        return worst, where


def for_simulator(sim) -> StallMargins:
    """The :class:`StallMargins` of a :class:`sitl.executive.simulator.Simulator`'s lattice (built once, kept on it)."""
    sm = getattr(sim, "_stall_margins", None)
    if sm is None or sm.lattice is not sim.lattice:
        sm = StallMargins(sim.lattice)
        sim._stall_margins = sm
    return sm
