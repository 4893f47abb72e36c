"""The dense products of the vortex lattice's fast path (:mod:`sitl.models.vlm`): K b, and K split in two
half-size blocks by the lattice's mirror symmetry (:func:`_mirror_split`, :func:`_fast_matvec`)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True)
def _matvec(K, b):
    """K b, four rows at a time (each b[j] loaded once for four products: ~1.4x faster than row by row)."""
    m, n = K.shape
    out = np.empty(m)
    i = 0
    while i + 4 <= m:
        s0 = s1 = s2 = s3 = 0.0
        for j in range(n):
            bj = b[j]
            s0 += K[i, j] * bj
            s1 += K[i + 1, j] * bj
            s2 += K[i + 2, j] * bj
            s3 += K[i + 3, j] * bj
        out[i], out[i + 1], out[i + 2], out[i + 3] = s0, s1, s2, s3
        i += 4
    while i < m:
        s = 0.0
        for j in range(n):
            s += K[i, j] * b[j]
        out[i] = s
        i += 1
    return out


@njit(cache=True)
def _half_matvec(Ks, col_idx, col_sign, row_idx, row_sign, b, out):
    """out += the half of K b that one block of :func:`_mirror_split` gives."""
    m = Ks.shape[1]
    x = np.empty(m)
    for p in range(m):
        x[p] = 0.5 * (b[col_idx[0, p]] + col_sign[p] * b[col_idx[1, p]])
    y = _matvec(Ks, x)
    for r in range(row_idx.shape[1]):
        out[row_idx[0, r]] += y[r]
        if row_idx[1, r] != row_idx[0, r]:
            out[row_idx[1, r]] += row_sign[r] * y[r]


@njit(cache=True)
def _fast_matvec(fm, b, n_out):
    """K b (n_out,) from the mirror split ``fm`` of K (:func:`_mirror_split`)."""
    out = np.zeros(n_out)
    _half_matvec(fm[0], fm[1], fm[2], fm[3], fm[4], b, out)
    _half_matvec(fm[5], fm[6], fm[7], fm[8], fm[9], b, out)
    return out


MIRROR_TOLERANCE = 1e-12
"""Largest |D_out K D_in - K| / max|K| for which :func:`_mirror_split` takes the lattice as mirror-symmetric
(round-off of the assembly is ~1e-14; an asymmetric lattice is off by O(1))."""


def _mirror_map(lat):
    """The lattice's mirror symmetry about the plane y = y_c of the reference common frame (y_c: midway
    between the outermost owner CGs): (perm (n,), s_in (n,), s_out (3n,)) with panel perm[i] the mirror
    image of panel i and s the sign with which a normal-wash (s_in: n0), a circulation (s_in), an induced
    normal velocity (n0) and an induced tangential velocity (e2) map onto the image's; None if no such map
    exists (an asymmetric geometry or wake)."""
    if lat.n_panels == 0 or abs(lat.wake_dir[1]) > 1e-12:
        return None
    yc = 0.5 * (lat.offsets[:, 1].min() + lat.offsets[:, 1].max())
    flip = np.array([1.0, -1.0, 1.0])
    P = lat.offsets[lat.owner] + lat.coll
    image = (P - [0.0, yc, 0.0]) * flip + [0.0, yc, 0.0]
    scale = max(float(np.max(np.abs(P - P.mean(axis=0)))), 1e-300)
    perm = np.empty(lat.n_panels, dtype=np.int64)
    for i in range(lat.n_panels):
        d = np.linalg.norm(P - image[i], axis=1)
        perm[i] = int(np.argmin(d))
        if d[perm[i]] > 1e-9 * scale:
            return None
    if not np.array_equal(perm[perm], np.arange(lat.n_panels)):
        return None
    s_n = np.sum((lat.n0 * flip) * lat.n0[perm], axis=1)
    s_t = np.sum((lat.e2 * flip) * lat.e2[perm], axis=1)
    if np.max(np.abs(np.abs(s_n) - 1.0)) > 1e-9 or np.max(np.abs(np.abs(s_t) - 1.0)) > 1e-9:
        return None
    s_n, s_t = np.sign(s_n), np.sign(s_t)
    return perm, s_n, np.concatenate([s_n, s_n, s_t])


def _half_split(K, perm_in, s_in, perm_out, s_out, parity: float):
    """One half (parity +1: mirror-symmetric inputs, -1: antisymmetric) of :func:`_mirror_split`."""
    n_in, n_out = perm_in.size, perm_out.size
    ci = [(i, perm_in[i]) for i in range(n_in) if i < perm_in[i] or (i == perm_in[i] and s_in[i] == parity)]
    ri = [(r, perm_out[r]) for r in range(n_out) if r < perm_out[r] or (r == perm_out[r] and s_out[r] == parity)]
    col_idx = np.array(ci, dtype=np.int64).reshape(-1, 2).T.copy()
    col_sign = np.array([parity * s_in[a] for a, _ in ci])
    row_idx = np.array(ri, dtype=np.int64).reshape(-1, 2).T.copy()
    row_sign = np.array([parity * s_out[r] for r, _ in ri])
    Ks = K[np.ix_(row_idx[0], col_idx[0])].copy()
    pair = col_idx[0] != col_idx[1]
    Ks[:, pair] += col_sign[pair] * K[np.ix_(row_idx[0], col_idx[1, pair])]
    return np.ascontiguousarray(Ks), col_idx, col_sign, row_idx, row_sign


def _mirror_split(lat, K):
    """K as two half-size blocks (the arguments of :func:`_fast_matvec`), exact for a mirror-symmetric lattice.

    With D_in, D_out the signed permutations of the mirror (:func:`_mirror_map`; involutions), the
    symmetry of the geometry gives K D_in = D_out K. A normal-wash b splits into b+ = (b + D_in b)/2 and
    b- = (b - D_in b)/2; K b+ is D_out-symmetric and K b- antisymmetric, so each is known from one row of
    every mirror pair of outputs and needs one column of every pair of inputs: two products of ~(3n/2 x n/2)
    instead of one of 3n x n (half the work, the same result to round-off). Without a symmetry (or if
    |D_out K D_in - K| exceeds :data:`MIRROR_TOLERANCE` max|K|) the split is the identity map: K whole as
    the symmetric half, nothing in the other."""
    n_out, n = K.shape
    ident = np.arange(n, dtype=np.int64)
    m = _mirror_map(lat)
    if m is not None:
        perm, s_in, s_out = m
        perm_out = np.concatenate([perm + j * n for j in range(n_out // n)])
        mirrored = s_out[:, None] * K[np.ix_(perm_out, perm)] * s_in[None, :]
        if np.max(np.abs(mirrored - K)) > MIRROR_TOLERANCE * np.max(np.abs(K)):
            m = None
    if m is None:
        perm, s_in = ident, np.ones(n)
        perm_out, s_out = np.arange(n_out, dtype=np.int64), np.ones(n_out)
    return _half_split(K, perm, s_in, perm_out, s_out, 1.0) + _half_split(K, perm, s_in, perm_out, s_out, -1.0)
