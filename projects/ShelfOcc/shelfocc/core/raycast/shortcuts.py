"""Walk-skipping tests of camera visibility, each certain to give the answer of the walk it skips:
a box of free voxels around the camera (:func:`_free_box`) and a segment that runs deep through a
known occluder (:func:`_passes_deep`)."""
from __future__ import annotations

import numpy as np
from numba import njit

from shelfocc.core.raycast.walk import _INF

_DEEP = 1e-6  # depth (in voxels) of a segment inside a known occluder for camera_visibility to skip its walk


@njit(cache=True)
def _free_box(occ, cix, ciy, ciz):
    """``(6,) int64`` inclusive index ranges ``x0, x1, y0, y1, z0, z1`` of a box around voxel
    ``c`` whose other voxels are all free: grown one layer at a time, each side in turn, while the
    new layer is free (a maximal box, not the largest)."""
    nx, ny, nz = occ.shape
    b = np.array([cix, cix, ciy, ciy, ciz, ciz], dtype=np.int64)
    grow = True
    while grow:
        grow = False
        for side in range(6):
            a = side // 2
            n = nx if a == 0 else (ny if a == 1 else nz)
            layer = b[side] - 1 if side % 2 == 0 else b[side] + 1
            if layer < 0 or layer >= n:
                continue
            lo = b.copy()
            lo[2 * a] = layer
            lo[2 * a + 1] = layer
            free = True
            for x in range(lo[0], lo[1] + 1):
                for y in range(lo[2], lo[3] + 1):
                    for z in range(lo[4], lo[5] + 1):
                        if occ[x, y, z]:
                            free = False
                            break
                    if not free:
                        break
                if not free:
                    break
            if free:
                b[side] = layer
                grow = True
    return b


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
