"""Walk-skipping tests of camera visibility, each certain to give the answer of the walk it skips:
the voxels from which every segment to the camera runs through free voxels only, or meets an occupied
one (:func:`_cone_classes`; the free ones contain every box of free voxels around the camera; for grids
of at most 64 layers :func:`_cone_columns` computes the same classes a column of voxels at a time, as bit
masks), and a segment that runs deep through a known occluder (:func:`_passes_deep`)."""
from __future__ import annotations

import numpy as np
from numba import njit

from shelfocc.core.raycast.walk import _INF

_DEEP = 1e-6  # depth (in voxels) of a segment inside a known occluder for camera_visibility to skip its walk


@njit(cache=True)
def _axis_order(c, n):
    """``(n,) int64`` the indices ``0..n-1`` with ``c`` first, then outwards: ``c, c+1, ..., n-1, c-1, ..., 0``
    (every index after its neighbour towards ``c``)."""
    out = np.empty(n, np.int64)
    at = 0
    for i in range(c, n):
        out[at] = i
        at += 1
    for i in range(c - 1, -1, -1):
        out[at] = i
        at += 1
    return out


#: :func:`_cone_classes`: a voxel from whose every point every segment to the camera is free, or blocked
CONE_FREE = 1
CONE_HIDDEN = 2


@njit(cache=True)
def _cone_classes(occ, cix, ciy, ciz, out):
    """Mark in ``out (X, Y, Z) uint8`` (zeros on entry) the voxels from whose every point every segment
    to any point of the camera's voxel ``c`` crosses only free voxels of ``occ`` (:data:`CONE_FREE`), or
    crosses an occupied one (:data:`CONE_HIDDEN`); the voxel ``c`` itself is never checked (a segment
    ending in it is not blocked by it) and is marked free. Neither: 0.

    A segment from a point of voxel ``w`` to a point of ``c`` leaves ``w`` towards ``c`` on each axis
    where they differ and never moves on the others, and a walk of it steps from voxel to face
    neighbour (:mod:`shelfocc.core.raycast.walk`), so the next voxel is one of ``w``'s face neighbours
    towards ``c``: ``w + sx``, ``w + sy``, ``w + sz``, ``s`` the sign of ``c - w`` on each axis where it is
    not 0. Hence, by induction outwards from ``c``:

    * free: ``w`` is free and its face neighbours towards ``c`` are marked free (``c`` counts as free);
    * hidden: each face neighbour towards ``c`` is occupied (and not ``c``) or marked hidden; ``w``'s own
      state does not matter (a target's voxel is not checked).

    One pass, three reads per voxel, in an order where each voxel comes after its neighbours towards ``c``.
    """
    nx, ny, nz = occ.shape
    ox = _axis_order(cix, nx)
    oy = _axis_order(ciy, ny)
    oz = _axis_order(ciz, nz)
    for a in range(nx):
        i = ox[a]
        sx = 1 if i < cix else (-1 if i > cix else 0)
        for b in range(ny):
            j = oy[b]
            sy = 1 if j < ciy else (-1 if j > ciy else 0)
            for c in range(nz):
                k = oz[c]
                sz = 1 if k < ciz else (-1 if k > ciz else 0)
                if sx == 0 and sy == 0 and sz == 0:
                    out[i, j, k] = CONE_FREE
                    continue
                free = not occ[i, j, k]
                hidden = True
                if sx != 0:
                    m = out[i + sx, j, k]
                    free = free and m == CONE_FREE
                    hidden = m == CONE_HIDDEN or (m != CONE_FREE and occ[i + sx, j, k])
                if sy != 0:
                    m = out[i, j + sy, k]
                    free = free and m == CONE_FREE
                    hidden = hidden and (m == CONE_HIDDEN or (m != CONE_FREE and occ[i, j + sy, k]))
                if sz != 0:
                    m = out[i, j, k + sz]
                    free = free and m == CONE_FREE
                    hidden = hidden and (m == CONE_HIDDEN or (m != CONE_FREE and occ[i, j, k + sz]))
                out[i, j, k] = CONE_FREE if free else (CONE_HIDDEN if hidden else 0)


#: layers of a column :func:`_cone_columns` packs into one ``uint64``
COLUMN_BITS = 64
_ONE = np.uint64(1)
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)


@njit(cache=True)
def _low_bits(n):
    """``uint64`` with bits ``0 .. n - 1`` set (``0 <= n <= 64``)."""
    if n >= 64:
        return _ALL
    return (_ONE << np.uint64(n)) - _ONE


@njit(cache=True)
def _reverse_bits(x):
    """``x`` (``uint64``) with bit ``k`` moved to bit ``63 - k``."""
    for shift, mask in ((1, 0x5555555555555555), (2, 0x3333333333333333), (4, 0x0F0F0F0F0F0F0F0F),
                        (8, 0x00FF00FF00FF00FF), (16, 0x0000FFFF0000FFFF)):
        sh, m = np.uint64(shift), np.uint64(mask)
        x = ((x >> sh) & m) | ((x & m) << sh)
    return (x >> np.uint64(32)) | (x << np.uint64(32))


@njit(cache=True)
def _smear_down(x):
    """``x`` (``uint64``, not 0) with every bit below its highest set bit set too."""
    for shift in (1, 2, 4, 8, 16, 32):
        x |= x >> np.uint64(shift)
    return x


@njit(cache=True)
def _runs_with_seed(p, g):
    """The bits of the runs of ``p`` at or above a bit of ``g`` (``g`` within ``p``) in the same run: the
    recurrence ``h(k) = p(k) & (g(k) | h(k - 1))`` for all ``k`` at once. Adding ``g`` to ``p`` carries from
    each seed up through its run (flipping it) and stops at the run's end; a second seed in the run keeps its
    own bit, hence ``| g``."""
    return ((p ^ (p + g)) & p) | g


@njit(cache=True)
def _pack_columns(occ, out):
    """``out[i, j]`` (``uint64``): bit ``k`` set where ``occ[i, j, k]`` (``Z <= 64``)."""
    nx, ny, nz = occ.shape
    for i in range(nx):
        for j in range(ny):
            m = np.uint64(0)
            for k in range(nz):
                if occ[i, j, k]:
                    m |= _ONE << np.uint64(k)
            out[i, j] = m


@njit(cache=True)
def _cone_columns(occ_bits, nz, cix, ciy, ciz, free_bits, hidden_bits, out):
    """:func:`_cone_classes` of camera voxel ``c`` (same ``out``), a column ``(i, j)`` of ``nz <= 64`` voxels at
    a time: ``occ_bits (X, Y) uint64`` the occupancy packed by :func:`_pack_columns`; ``free_bits``,
    ``hidden_bits`` ``(X, Y) uint64`` scratch, left holding the classes as bit masks.

    The rule per voxel is :func:`_cone_classes`'s. Its terms along x and y read the neighbour columns towards
    ``c`` (done before it, in the same outward order), the whole column at once. Along z the rule is a
    recurrence outward from layer ``ciz``: free is the run of ``~occ & free_xy`` that starts next to ``ciz``
    (while ``ciz`` itself is free): upwards the trailing ones of the shifted column (``u & ~(u + 1)``, a
    carry), downwards the layers above the highest break (:func:`_smear_down`); hidden,
    ``h(k) = t_xy(k) & (h(k -/+ 1) | d(k -/+ 1))`` with ``d`` the occupied voxels not free, is
    :func:`_runs_with_seed` upwards and on the bit-reversed column downwards.
    """
    nx, ny = occ_bits.shape
    ox = _axis_order(cix, nx)
    oy = _axis_order(ciy, ny)
    col = _low_bits(nz)
    zc = np.uint64(ciz)
    cbit = _ONE << zc
    above = col & ~_low_bits(ciz + 1)  # layers > ciz
    below = _low_bits(ciz)             # layers < ciz
    flip = np.uint64(64 - nz)          # bit-reversed columns shifted down to bits 0 .. nz - 1
    for a in range(nx):
        i = ox[a]
        sx = 1 if i < cix else (-1 if i > cix else 0)
        for b in range(ny):
            j = oy[b]
            sy = 1 if j < ciy else (-1 if j > ciy else 0)
            occ = occ_bits[i, j]
            free_xy = col  # the terms of the neighbours towards c along x and y (none: all layers pass)
            hid_xy = col
            if sx != 0:
                n_free = free_bits[i + sx, j]
                free_xy &= n_free
                hid_xy &= hidden_bits[i + sx, j] | (~n_free & occ_bits[i + sx, j])
            if sy != 0:
                n_free = free_bits[i, j + sy]
                free_xy &= n_free
                hid_xy &= hidden_bits[i, j + sy] | (~n_free & occ_bits[i, j + sy])
            cam_column = sx == 0 and sy == 0
            cand = ~occ & free_xy
            free = np.uint64(0)
            if cam_column or cand & cbit:  # layer ciz (the camera's voxel itself is free), then outward
                free = cbit
                if ciz + 1 < 64:
                    up = (cand & above) >> (zc + _ONE)
                    free |= ((up & ~(up + _ONE)) << (zc + _ONE)) & above
                breaks = ~cand & below
                free |= below & ~_smear_down(breaks) if breaks else below
            hidden = cbit if (not cam_column and hid_xy & cbit) else np.uint64(0)
            seed = (~free & occ) | hidden  # d, and h at layer ciz
            hidden |= _runs_with_seed(hid_xy & above, hid_xy & above & (seed << _ONE)) & above
            p = _reverse_bits(hid_xy & below) >> flip
            hidden |= _reverse_bits(_runs_with_seed(p, p & ((_reverse_bits(seed) >> flip) << _ONE)) << flip) & below
            free_bits[i, j] = free
            hidden_bits[i, j] = hidden
            for k in range(nz):
                bit = _ONE << np.uint64(k)
                out[i, j, k] = CONE_FREE if free & bit else (CONE_HIDDEN if hidden & bit else 0)


@njit(cache=True, fastmath=False)
def _passes_deep(px, py, pz, ivx, ivy, ivz, wx, wy, wz, lower, vs):
    """Whether the segment ``p + s d``, ``0 <= s <= 1`` (``iv = 1 / d`` per axis, inf where
    ``d == 0``) crosses voxel ``w`` shrunk by ``_DEEP * vs`` on every side over a positive length.
    Such a segment runs at least ``_DEEP * vs`` (4e-7 m for 0.4 m voxels) inside ``w``, far beyond
    the walk's rounding (relative 1e-13 of the segment parameter), so the walk of that segment
    certainly visits ``w``."""
    m = _DEEP * vs
    s0 = 0.0
    s1 = 1.0
    for a in range(3):
        if a == 0:
            p, iv, w = px, ivx, wx
        elif a == 1:
            p, iv, w = py, ivy, wy
        else:
            p, iv, w = pz, ivz, wz
        lo = lower[a] + w * vs + m
        hi = lower[a] + (w + 1) * vs - m
        if iv == _INF:  # not moving along this axis
            if not (p > lo and p < hi):
                return False
            continue
        u0 = (lo - p) * iv
        u1 = (hi - p) * iv
        if u0 > u1:
            u0, u1 = u1, u0
        if u0 > s0:
            s0 = u0
        if u1 < s1:
            s1 = u1
    return s1 > s0
