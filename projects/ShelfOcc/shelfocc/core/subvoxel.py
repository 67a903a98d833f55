"""Sub-voxel evidence of the ray-count filter: where inside its voxel each voxel holds points.

The filter's sub-voxel test (``count_ray_traversals(sub_mask=...)``, ``conf_filter.subvoxel_div``) counts
a pass through a voxel only for rays that cross one of the sub-cells its points fill, so that a ray
skimming a voxel its surface only partly fills is no evidence against it. Pure numpy/numba; frames follow
:mod:`shelfocc.core.geometry` (points in the grid's frame).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from shelfocc.core.grid import VoxelGrid


@nb.njit(cache=True)
def _subvoxel_masks(points, lower, vs, nx, ny, nz, div, dilate, out):
    inv = div / vs
    for i in range(points.shape[0]):
        px = np.float64(points[i, 0]) - lower[0]
        py = np.float64(points[i, 1]) - lower[1]
        pz = np.float64(points[i, 2]) - lower[2]
        fx = px / vs
        fy = py / vs
        fz = pz / vs
        if not (fx >= 0.0 and fy >= 0.0 and fz >= 0.0 and fx < nx and fy < ny and fz < nz):
            continue
        ix, iy, iz = int(fx), int(fy), int(fz)
        cx = max(min(int((px - ix * vs) * inv), div - 1), 0)
        cy = max(min(int((py - iy * vs) * inv), div - 1), 0)
        cz = max(min(int((pz - iz * vs) * inv), div - 1), 0)
        f = (ix * ny + iy) * nz + iz
        m = out[f]
        for ax in range(max(cx - dilate, 0), min(cx + dilate, div - 1) + 1):
            for ay in range(max(cy - dilate, 0), min(cy + dilate, div - 1) + 1):
                for az in range(max(cz - dilate, 0), min(cz + dilate, div - 1) + 1):
                    m |= np.uint64(1) << np.uint64((ax * div + ay) * div + az)
        out[f] = m


def subvoxel_masks(points: np.ndarray, grid: VoxelGrid, div: int = 4, dilate: int = 1) -> np.ndarray:
    """Where inside its voxel each voxel holds points: a bit mask of ``div^3`` sub-cells per voxel.

    Bit ``(cx * div + cy) * div + cz`` of voxel ``f`` is set when a point lies in that sub-cell, or
    within ``dilate`` sub-cells of it (Chebyshev, inside the voxel). The ray-count filter's sub-voxel
    test (``count_ray_traversals(sub_mask=...)``) counts a pass only for rays that cross a set sub-cell.

    Args:
        points: ``(N, 3)`` points in ``grid``'s frame (outside ones are ignored).
        grid: the voxel grid.
        div: sub-cells per voxel edge, 2 to 4 (``div^3 <= 64`` bits).
        dilate: sub-cells of dilation (0 = only the cells the points lie in).

    Returns:
        ``(grid.num_voxels,) uint64``; 0 for voxels without points.
    """
    div, dilate = int(div), int(dilate)
    if not 2 <= div <= 4:
        raise ValueError(f'div must be 2, 3 or 4 (div^3 bits of a uint64), got {div}')
    if dilate < 0:
        raise ValueError(f'dilate must be >= 0, got {dilate}')
    points = np.ascontiguousarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must be (N, 3), got {points.shape}')
    out = np.zeros(grid.num_voxels, dtype=np.uint64)
    nx, ny, nz = grid.shape
    _subvoxel_masks(points, np.asarray(grid.lower, np.float64), float(grid.voxel_size), nx, ny, nz, div,
                    dilate, out)
    return out
