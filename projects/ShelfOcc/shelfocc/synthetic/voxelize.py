"""Ground-truth voxel semantics of a synthetic scene on an ego-frame grid (numba).

Rule (documented choice): each voxel holds ``n^3`` sub-samples on a lattice that reaches to 1 %
of the voxel edge from its faces (``n = samples_per_axis``, default 3). A sample takes the class
of the solid that contains it (objects over manmade/vegetation over ground when solids overlap).
The voxel is occupied when any sample is inside a solid, and takes the class with most samples
(ties: the higher-priority class). The near-face samples make every surface that cuts a voxel
noticeably mark it, like LiDAR points do in Occ3D, so rendered pixels land in voxels of their class.

The ground is a slab ``(top - ground_slab, top]`` under the height field of :mod:`.road`; with the
default 0.2 m both the road (top 0) and the sidewalk (top 0.15) fill z index 2 only
(``[-0.2, 0.2)`` on the Occ3D grid) when the ego stands on the ground. Each xy sample of a column
votes for the ground once (its highest sample inside the slab), so a voxel that straddles a curb
goes to the class covering most of its footprint, whatever the slab thickness.
"""
from __future__ import annotations

import numba
import numpy as np
from numba import prange

from shelfocc.core.classes import FREE, NUM_SEMANTIC
from shelfocc.core.grid import VoxelGrid
from shelfocc.synthetic.primitives import BOX, BR, CLS, CX, CY, CZ, HX, HY, HZ, TYPE, contains, to_local
from shelfocc.synthetic.road import ground_at

#: Overlap priority by class id (higher wins): objects 0..10 > manmade, vegetation > flat classes.
PRIORITY = np.array([3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 1, 1, 1, 1, 2, 2], dtype=np.int64)


def sample_offsets(n: int, voxel_size: float) -> np.ndarray:
    """``(n,) float64`` sub-sample offsets from the voxel centre (m)."""
    if n < 1:
        raise ValueError(f'samples_per_axis must be >= 1, got {n}')
    if n == 1:
        return np.zeros(1)
    return (np.linspace(0.01, 0.99, n) - 0.5) * voxel_size


@numba.njit(cache=True)
def _prim_ranges(prims, rot, trans, lower, vs, shape):
    """``(P, 6) int64`` clipped voxel index box ``i0, i1, j0, j1, k0, k1`` of each solid."""
    out = np.empty((prims.shape[0], 6), dtype=np.int64)
    for p in range(prims.shape[0]):
        # primitive centre in the ego frame (rot is ego2global's rotation)
        gx, gy, gz = prims[p, CX] - trans[0], prims[p, CY] - trans[1], prims[p, CZ] - trans[2]
        ex = rot[0, 0] * gx + rot[1, 0] * gy + rot[2, 0] * gz
        ey = rot[0, 1] * gx + rot[1, 1] * gy + rot[2, 1] * gz
        ez = rot[0, 2] * gx + rot[1, 2] * gy + rot[2, 2] * gz
        br, hz = prims[p, BR], prims[p, HZ]
        if abs(rot[2, 2]) < 1.0 - 1e-9:  # tilted ego: bound by the sphere around the solid
            br = hz = np.sqrt(br * br + hz * hz)
        out[p, 0] = max(int(np.floor((ex - br - lower[0]) / vs)), 0)
        out[p, 1] = min(int(np.floor((ex + br - lower[0]) / vs)), shape[0] - 1)
        out[p, 2] = max(int(np.floor((ey - br - lower[1]) / vs)), 0)
        out[p, 3] = min(int(np.floor((ey + br - lower[1]) / vs)), shape[1] - 1)
        out[p, 4] = max(int(np.floor((ez - hz - lower[2]) / vs)), 0)
        out[p, 5] = min(int(np.floor((ez + hz - lower[2]) / vs)), shape[2] - 1)
    return out


@numba.njit(parallel=True, cache=True)
def _mark_prims(prims, rot, trans, lower, vs, shape, offs, prio, sample_cls):
    n = offs.shape[0]
    half = 0.5 * vs
    rng = _prim_ranges(prims, rot, trans, lower, vs, shape)
    reach = np.sqrt(3.0) * np.abs(offs).max() * 1.001
    for i in prange(shape[0]):  # x slabs in parallel: no two threads touch one voxel
        cx = lower[0] + i * vs + half
        for p in range(prims.shape[0]):
            if i < rng[p, 0] or i > rng[p, 1] or rng[p, 2] > rng[p, 3] or rng[p, 4] > rng[p, 5]:
                continue
            cls = int(prims[p, CLS])
            pr = prio[cls]
            row = prims[p]
            for j in range(rng[p, 2], rng[p, 3] + 1):
                cy = lower[1] + j * vs + half
                for k in range(rng[p, 4], rng[p, 5] + 1):
                    cz = lower[2] + k * vs + half
                    # cull with the sample cloud's bounding sphere in the solid's local frame
                    wx = rot[0, 0] * cx + rot[0, 1] * cy + rot[0, 2] * cz + trans[0]
                    wy = rot[1, 0] * cx + rot[1, 1] * cy + rot[1, 2] * cz + trans[1]
                    wz = rot[2, 0] * cx + rot[2, 1] * cy + rot[2, 2] * cz + trans[2]
                    lx, ly, lz = to_local(row, wx, wy, wz)
                    lx, ly, lz = abs(lx), abs(ly), abs(lz)
                    if lx > row[HX] + reach or ly > row[HY] + reach or lz > row[HZ] + reach:
                        continue
                    if (int(row[TYPE]) == BOX and lx < row[HX] - reach and ly < row[HY] - reach
                            and lz < row[HZ] - reach):
                        n_in = 8
                    else:
                        # solids are convex: when the 8 outermost samples are inside, all are
                        n_in = 0
                        for a in (0, n - 1):
                            for b in (0, n - 1):
                                for c in (0, n - 1):
                                    if _inside(row, rot, trans, cx + offs[a], cy + offs[b], cz + offs[c]):
                                        n_in += 1
                    q = 0
                    for a in range(n):
                        for b in range(n):
                            for c in range(n):
                                if n_in == 8 or _inside(row, rot, trans, cx + offs[a], cy + offs[b],
                                                        cz + offs[c]):
                                    old = sample_cls[i, j, k, q]
                                    if old == 255 or prio[old] < pr:
                                        sample_cls[i, j, k, q] = cls
                                q += 1


@numba.njit(cache=True)
def _inside(row, rot, trans, px, py, pz):
    """Is the ego-frame point inside the (global) solid ``row``?"""
    wx = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + trans[0]
    wy = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + trans[1]
    wz = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + trans[2]
    return contains(row, wx, wy, wz)


@numba.njit(parallel=True, cache=True)
def _mark_ground(road, bands, rot, trans, lower, vs, shape, offs, slab, prio, sample_cls):
    nx, ny, nz = shape[0], shape[1], shape[2]
    n = offs.shape[0]
    half = 0.5 * vs
    top_max = 0.0
    top_min = 0.0
    yaw_only = abs(rot[2, 2]) > 1.0 - 1e-9
    for b in range(bands.shape[0]):
        top_max = max(top_max, bands[b, 4])
        top_min = min(top_min, bands[b, 4])
    for i in prange(nx):
        for j in range(ny):
            cx = lower[0] + i * vs + half
            cy = lower[1] + j * vs + half
            for a in range(n):
                for b in range(n):
                    px, py = cx + offs[a], cy + offs[b]
                    if yaw_only:  # the ground class depends on xy only
                        wx0 = rot[0, 0] * px + rot[0, 1] * py + trans[0]
                        wy0 = rot[1, 0] * px + rot[1, 1] * py + trans[1]
                        cls0, top0, s0, d0 = ground_at(road, bands, wx0, wy0)
                    voted = False
                    for k in range(nz - 1, -1, -1):
                        if voted:
                            break
                        cz = lower[2] + k * vs + half
                        # yaw-only pose: world z = ego z + trans z, skip layers far from the ground
                        if yaw_only and (cz + half + trans[2] <= top_min - slab or
                                         cz - half + trans[2] > top_max):
                            continue
                        for c in range(n - 1, -1, -1):  # top down: one vote per xy sample
                            if voted:
                                break
                            pz = cz + offs[c]
                            wx = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + trans[0]
                            wy = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + trans[1]
                            wz = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + trans[2]
                            if wz > top_max or wz <= top_min - slab:
                                continue
                            if yaw_only:
                                cls, top = cls0, top0
                            else:
                                cls, top, s1, d1 = ground_at(road, bands, wx, wy)
                            if top - slab < wz <= top:
                                voted = True
                                q = (a * n + b) * n + c
                                old = sample_cls[i, j, k, q]
                                if old == 255 or prio[old] < prio[cls]:
                                    sample_cls[i, j, k, q] = cls


@numba.njit(parallel=True, cache=True)
def _majority(sample_cls, prio, num_sem, free):
    nx, ny, nz, ns = sample_cls.shape
    out = np.empty((nx, ny, nz), dtype=np.uint8)
    for i in prange(nx):
        counts = np.zeros(num_sem, dtype=np.int64)
        for j in range(ny):
            for k in range(nz):
                counts[:] = 0
                any_hit = False
                for q in range(ns):
                    c = sample_cls[i, j, k, q]
                    if c != 255:
                        counts[c] += 1
                        any_hit = True
                if not any_hit:
                    out[i, j, k] = free
                    continue
                best = 0
                for c in range(1, num_sem):
                    if counts[c] > counts[best] or (counts[c] == counts[best] and prio[c] > prio[best]):
                        best = c
                out[i, j, k] = best
    return out


def voxelize(prims: np.ndarray, road: np.ndarray, bands: np.ndarray, ego2global: np.ndarray,
             grid: VoxelGrid, samples_per_axis: int = 3, ground_slab: float = 0.2) -> np.ndarray:
    """Voxel semantics of the scene in an ego frame.

    Args:
        prims: ``(P, NCOL) float64`` solids (global frame) at the keyframe time.
        road, bands: packed road arrays of the scene.
        ego2global: ``(4, 4)`` pose of the grid's (ego) frame.
        grid: the label grid, e.g. ``OCC3D_GRID``.

    Returns:
        ``grid.shape`` ``uint8`` labels 0..16, 17 (``FREE``) for empty voxels.
    """
    e2g = np.asarray(ego2global, dtype=np.float64)
    rot, trans = np.ascontiguousarray(e2g[:3, :3]), np.ascontiguousarray(e2g[:3, 3])
    shape = np.array(grid.shape, dtype=np.int64)
    offs = sample_offsets(samples_per_axis, grid.voxel_size)
    sample_cls = np.full(tuple(grid.shape) + (len(offs) ** 3,), 255, dtype=np.uint8)
    lower = grid.lower
    _mark_prims(np.ascontiguousarray(prims, dtype=np.float64), rot, trans, lower, grid.voxel_size,
                shape, offs, PRIORITY, sample_cls)
    _mark_ground(road, bands, rot, trans, lower, grid.voxel_size, shape, offs, float(ground_slab),
                 PRIORITY, sample_cls)
    return _majority(sample_cls, PRIORITY, NUM_SEMANTIC, FREE)
