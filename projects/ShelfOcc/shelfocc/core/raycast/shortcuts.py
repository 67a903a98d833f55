"""Walk-skipping tests of camera visibility, each certain to give the answer of the walk it skips:
the voxels from which every segment to the camera runs through free voxels only, or meets an occupied
one (:func:`_cone_classes`; the free ones contain every box of free voxels around the camera), and a
segment that runs deep through a known occluder (:func:`_passes_deep`)."""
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
