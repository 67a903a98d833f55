"""A label grid rendered into a pinhole camera: per pixel the z-depth and class of the first occupied voxel.

The rays are cast with :func:`~shelfocc.core.raycast.first_hit.cast_first_hit` (the shared DDA walk);
the depth reported is where the ray *enters* the hit voxel (the surface the camera sees), found in
closed form from the voxel's box (slab test), and converted from distance along the ray to z-depth
(the convention of the depth caches: ``point = depth * K^-1 [u + 0.5, v + 0.5, 1]``).
"""
from __future__ import annotations

import numpy as np

from shelfocc.core.classes import FREE
from shelfocc.core.geometry import check_intrinsics, invert_intrinsics
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.first_hit import cast_first_hit


def pixel_grid(hw: tuple, stride: int = 1) -> np.ndarray:
    """``(N,) int64`` flat indices ``row * W + col`` of every ``stride``-th pixel (rows and columns),
    offset by ``stride // 2`` so that the samples sit in the middle of their cells."""
    h, w = int(hw[0]), int(hw[1])
    s = max(int(stride), 1)
    rows = np.arange(s // 2, h, s)
    cols = np.arange(s // 2, w, s)
    return (rows[:, None] * w + cols[None, :]).reshape(-1).astype(np.int64)


def render_labels(semantics: np.ndarray, grid: VoxelGrid, cam2grid: np.ndarray, cam2img: np.ndarray,
                  hw: tuple, pixels: np.ndarray | None = None, *, free: int = FREE,
                  num_threads: int | None = None) -> dict:
    """Render a semantic voxel grid into a camera.

    Args:
        semantics: ``(X, Y, Z)`` integer labels of ``grid``; ``free`` marks empty voxels.
        grid: the grid of ``semantics`` (its frame is the frame of ``cam2grid``'s output).
        cam2grid: ``(4, 4)`` camera-to-grid transform (OpenCV camera axes: x right, y down, z forward).
        cam2img: ``(3, 3)`` intrinsics at the resolution ``hw``.
        hw: ``(H, W)`` of the image the pixels index.
        pixels: ``(N,)`` flat pixel indices ``row * W + col`` (default: every pixel).
        free: the empty label.
        num_threads: numba threads for the cast.

    Returns:
        ``{'pixels': (N,) int64, 'depth': (N,) float64`` z-depth of the entry into the first
        occupied voxel (``inf`` where nothing is hit), ``'label': (N,) int16`` its class (``-1``: no
        hit), ``'exit_depth': (N,) float64`` z-depth where the ray leaves the grid (NaN where the ray
        misses the grid), ``'ray_norm': (N,) float64`` ``|K^-1 [u, v, 1]|`` (distance along the ray
        = z-depth * ray_norm)}.
    """
    sem = np.asarray(semantics)
    if sem.shape != grid.shape:
        raise ValueError(f'semantics: expected grid shape {grid.shape}, got {sem.shape}')
    c2g = np.asarray(cam2grid, dtype=np.float64)
    if c2g.shape != (4, 4):
        raise ValueError(f'cam2grid: expected (4, 4), got {c2g.shape}')
    h, w = int(hw[0]), int(hw[1])
    pix = pixel_grid((h, w)) if pixels is None else np.asarray(pixels, dtype=np.int64).reshape(-1)
    if pix.size and (pix.min() < 0 or pix.max() >= h * w):
        raise ValueError(f'pixels: indices outside the {w}x{h} image')
    k_inv = invert_intrinsics(check_intrinsics(cam2img))
    uv1 = np.stack([(pix % w) + 0.5, (pix // w) + 0.5, np.ones(len(pix))], axis=1)
    rays_cam = uv1 @ k_inv.T
    ray_norm = np.linalg.norm(rays_cam, axis=1)
    dirs = rays_cam @ c2g[:3, :3].T / ray_norm[:, None]
    origins = np.broadcast_to(c2g[:3, 3], dirs.shape).copy()
    occupied = sem != free
    hit, _dist = cast_first_hit(occupied, grid, origins, dirs, num_threads=num_threads)
    n = len(pix)
    depth = np.full(n, np.inf)
    label = np.full(n, -1, dtype=np.int16)
    got = hit >= 0
    if got.any():
        f = hit[got]
        nx, ny, nz = grid.shape
        idx = np.stack([f // (ny * nz), (f // nz) % ny, f % nz], axis=1)
        lo = grid.lower + idx * grid.voxel_size
        hi = lo + grid.voxel_size
        o, d = origins[got], dirs[got]
        with np.errstate(divide='ignore', invalid='ignore'):
            a = (lo - o) / d
            b = (hi - o) / d
        near = np.where(d != 0, np.minimum(a, b), -np.inf)
        t_enter = np.maximum(near.max(axis=1), 0.0)
        depth[got] = t_enter / ray_norm[got]
        label[got] = sem.reshape(-1)[f]
    with np.errstate(divide='ignore', invalid='ignore'):
        a = (grid.lower - origins) / dirs
        b = (grid.upper - origins) / dirs
    inside_axis = (origins >= grid.lower) & (origins < grid.upper)
    far = np.where(dirs != 0, np.maximum(a, b), np.where(inside_axis, np.inf, -np.inf))
    near = np.where(dirs != 0, np.minimum(a, b), np.where(inside_axis, -np.inf, np.inf))
    t_in, t_out = np.maximum(near.max(axis=1), 0.0), far.min(axis=1)
    exit_depth = np.where(t_out > t_in, t_out, np.nan) / ray_norm
    return dict(pixels=pix, depth=depth, label=label, exit_depth=exit_depth, ray_norm=ray_norm)


def labels_near_depth(semantics: np.ndarray, grid: VoxelGrid, cam2grid: np.ndarray, cam2img: np.ndarray,
                      hw: tuple, pixels: np.ndarray, depth: np.ndarray, tol: np.ndarray, *, samples: int = 5,
                      free: int = FREE) -> np.ndarray:
    """Class of the occupied voxel nearest to each pixel's point ``depth`` along its ray, within ``tol``.

    The ray of pixel ``p`` is sampled at z-depths ``depth + k * tol / (samples // 2)`` for ``k = 0, -1,
    1, -2, 2, ...`` (``samples`` odd, nearest first); the first sample in an occupied voxel gives the
    class. No occlusion test: this asks "is the observed surface point in the labels", whatever lies
    in front of it.

    Args:
        semantics, grid, cam2grid, cam2img, hw: as :func:`render_labels`.
        pixels: ``(N,)`` flat pixel indices.
        depth: ``(N,)`` z-depths of the points.
        tol: ``(N,)`` or scalar z-depth tolerance.
        samples: samples per ray (odd, >= 1).

    Returns:
        ``(N,) int16`` class, ``-1`` where every sample is free or outside the grid.
    """
    sem = np.asarray(semantics)
    if sem.shape != grid.shape:
        raise ValueError(f'semantics: expected grid shape {grid.shape}, got {sem.shape}')
    w = int(hw[1])
    pix = np.asarray(pixels, dtype=np.int64).reshape(-1)
    depth = np.asarray(depth, dtype=np.float64).reshape(-1)
    tol = np.broadcast_to(np.asarray(tol, dtype=np.float64), depth.shape)
    c2g = np.asarray(cam2grid, dtype=np.float64)
    k_inv = invert_intrinsics(check_intrinsics(cam2img))
    uv1 = np.stack([(pix % w) + 0.5, (pix // w) + 0.5, np.ones(len(pix))], axis=1)
    dirs = (uv1 @ k_inv.T) @ c2g[:3, :3].T  # per unit z-depth
    half = max(int(samples), 1) // 2
    ks = [0] + [s * k for k in range(1, half + 1) for s in (-1, 1)]
    out = np.full(len(pix), -1, dtype=np.int16)
    todo = np.ones(len(pix), dtype=bool)
    for k in ks:
        z = depth + (k / half if half else 0.0) * tol
        pts = c2g[:3, 3] + dirs * z[:, None]
        idx, ok = grid.points_to_indices(pts)
        ok &= todo
        if not ok.any():
            continue
        i = np.flatnonzero(ok)
        lab = sem[idx[i, 0], idx[i, 1], idx[i, 2]]
        occ = lab != free
        out[i[occ]] = lab[occ]
        todo[i[occ]] = False
    return out
