"""First occupied voxel along each ray (the casting step of RayIoU), parallel over blocks of rays."""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.checks import _check_occupancy, _check_points
from shelfocc.core.raycast.threads import _numba_threads, _resolve_threads
from shelfocc.core.raycast.walk import _INF, _exit_voxel, _flat_start, _setup, _step, _walk_start

_BLOCK = 2048  # rays per work block


@njit(cache=True, parallel=True, fastmath=False)
def _first_hit_kernel(occ_flat, shape, lower, vs, origins, dirs, hit, dist):
    n_blocks = (origins.shape[0] + _BLOCK - 1) // _BLOCK
    for b in prange(n_blocks):
        _first_hit_block(b * _BLOCK, min((b + 1) * _BLOCK, origins.shape[0]), occ_flat, shape, lower,
                         vs, origins, dirs, hit, dist)


@njit(cache=True, fastmath=False)
def _first_hit_block(r0, r1, occ_flat, shape, lower, vs, origins, dirs, hit, dist):
    """First hits of rays ``r0 .. r1 - 1``."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    for r in range(r0, r1):
        ox = origins[r, 0]
        oy = origins[r, 1]
        oz = origins[r, 2]
        dx = dirs[r, 0]
        dy = dirs[r, 1]
        dz = dirs[r, 2]
        hit[r] = -1
        ok, ix, iy, iz, s_exit = _setup(ox, oy, oz, dx, dy, dz, _INF, lower, vs, nx, ny, nz)
        if not ok:
            dist[r] = np.nan
            continue
        dist[r] = s_exit
        jx, jy, jz = _exit_voxel(ox, oy, oz, dx, dy, dz, s_exit, lower, vs, nx, ny, nz)
        stx, sty, stz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz = _walk_start(
            ox, oy, oz, dx, dy, dz, ix, iy, iz, jx, jy, jz, lower, vs)
        n = rx + ry + rz
        f, mx, my, mz = _flat_start(ix, iy, iz, stx, sty, stz, ny, nz)
        found = False
        for _ in range(n):
            if occ_flat[np.uint64(f)]:
                hit[r] = f
                dist[r] = min(tx, min(ty, tz))  # where the ray leaves this voxel
                found = True
                break
            _ok, f, tx, ty, tz, rx, ry, rz = _step(f, mx, my, mz, tx, ty, tz, dtx, dty, dtz, rx, ry, rz, _INF)
        if not found and occ_flat[np.uint64(f)]:
            hit[r] = f  # the exit voxel; dist stays at the grid exit


def cast_first_hit(occupied: np.ndarray, grid: VoxelGrid, origins: np.ndarray, directions: np.ndarray, *,
                   num_threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """First occupied voxel along each ray.

    Args:
        occupied: ``(X, Y, Z) bool`` occupancy of ``grid``.
        grid: :class:`~shelfocc.core.grid.VoxelGrid`.
        origins: ``(R, 3) float64`` ray origins in the grid's frame (may lie outside the grid: the
            ray then starts where it enters).
        directions: ``(R, 3) float64`` directions (normalised here; must be non-zero).
        num_threads: numba threads to use (default: numba's current setting).

    Returns:
        ``(hit_index (R,) int64`` C-order flat index of the first occupied voxel or -1,
        ``distance (R,) float64``: distance in metres from the origin to where the ray exits
        that voxel, or to where it leaves the grid when nothing is hit; NaN for rays that miss
        the grid entirely).
    """
    occ = _check_occupancy(occupied, grid)
    origins = _check_points('origins', origins, (np.float64,))
    dirs = _check_points('directions', directions, (np.float64,))
    if dirs.shape != origins.shape:
        raise ValueError(f'directions {dirs.shape} and origins {origins.shape} differ in shape')
    norm = np.linalg.norm(dirs, axis=1)
    if not np.all(np.isfinite(origins)) or not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise ValueError('origins/directions: non-finite values or zero-length directions')
    dirs = dirs / norm[:, None]
    hit = np.empty(len(origins), dtype=np.int64)
    dist = np.empty(len(origins), dtype=np.float64)
    with _numba_threads(_resolve_threads(num_threads)):
        _first_hit_kernel(occ.reshape(-1), np.array(grid.shape, dtype=np.int64), grid.lower,
                          grid.voxel_size, origins, dirs, hit, dist)
    return hit, dist
