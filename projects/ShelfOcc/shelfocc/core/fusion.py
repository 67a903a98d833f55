"""Point-level building blocks of the label engine (steps 3 to 6): pixel filters, binning of
points into a (possibly rotated) voxel grid, and the confidence filter's keep rules.

Pure numpy/numba; frames follow :mod:`shelfocc.core.geometry`.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .classes import NUM_SEMANTIC
from .grid import VoxelGrid


def depth_edge_mask(depth: np.ndarray, rel_threshold: float) -> np.ndarray:
    """Pixels at depth discontinuities (flying pixels).

    Args:
        depth: ``(H, W)`` z-depth; invalid pixels (<= 0 or non-finite) count as discontinuities
            to every valid neighbour.
        rel_threshold: a pixel is an edge when ``max |d - d_nb| / d`` over its 8 neighbours exceeds it.

    Returns:
        ``(H, W) bool``, True at edges.
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f'depth must be (H, W), got {d.shape}')
    valid = np.isfinite(d) & (d > 0)
    dv = np.where(valid, d, 0.0).astype(np.float32)
    pad = np.pad(dv, 1, mode='edge')
    h, w = d.shape
    worst = np.zeros_like(dv)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            if dy == 1 and dx == 1:
                continue
            nb_ = pad[dy:dy + h, dx:dx + w]
            diff = np.where(nb_ > 0, np.abs(nb_ - dv), np.inf)
            np.maximum(worst, diff, out=worst)
    with np.errstate(divide='ignore', invalid='ignore'):
        rel = worst / np.where(dv > 0, dv, 1.0)
    return valid & (rel > rel_threshold)


def label_border_mask(sem: np.ndarray, class_lut: np.ndarray, radius: int) -> np.ndarray:
    """Pixels of the classes in ``class_lut`` within ``radius`` px (Chebyshev) of another label.

    Args:
        sem: ``(H, W) uint8`` class ids (255 = none).
        class_lut: ``(256,) bool`` classes to test.
        radius: 0 disables the test.

    Returns:
        ``(H, W) bool``, True for pixels to drop.
    """
    sem = np.asarray(sem)
    sel = class_lut[sem]
    if radius <= 0 or not sel.any():
        return np.zeros(sem.shape, dtype=bool)
    import cv2
    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    s16 = sem.astype(np.uint8)
    lo = cv2.erode(s16, k, borderType=cv2.BORDER_REPLICATE)
    hi = cv2.dilate(s16, k, borderType=cv2.BORDER_REPLICATE)
    return sel & ((lo != s16) | (hi != s16))


@nb.njit(cache=True)
def _bin_points(points, labels, rot, trans, lower, inv_vs, nx, ny, nz, hist):
    n = points.shape[0]
    for i in range(n):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        gx = rot[0, 0] * x + rot[0, 1] * y + rot[0, 2] * z + trans[0]
        gy = rot[1, 0] * x + rot[1, 1] * y + rot[1, 2] * z + trans[1]
        gz = rot[2, 0] * x + rot[2, 1] * y + rot[2, 2] * z + trans[2]
        ix = int(np.floor((gx - lower[0]) * inv_vs))
        iy = int(np.floor((gy - lower[1]) * inv_vs))
        iz = int(np.floor((gz - lower[2]) * inv_vs))
        if ix < 0 or iy < 0 or iz < 0 or ix >= nx or iy >= ny or iz >= nz:
            continue
        hist[(ix * ny + iy) * nz + iz, labels[i]] += 1


def bin_points(points: np.ndarray, labels: np.ndarray, src2grid: np.ndarray, grid: VoxelGrid,
               hist: np.ndarray | None = None) -> np.ndarray:
    """Add points to a per-voxel class histogram of ``grid``.

    Args:
        points: ``(N, 3) float32`` points in a source frame (e.g. global).
        labels: ``(N,) uint8`` class ids 0..16.
        src2grid: ``(4, 4)`` transform from the source frame to the grid's frame (e.g. global2ego).
        grid: the target grid; points outside it are ignored.
        hist: optional ``(V, 17) int32`` histogram to add to (in place).

    Returns:
        ``(V, 17) int32`` histogram, ``V = grid.num_voxels`` in C order of ``grid.shape``.
    """
    points = np.ascontiguousarray(points, dtype=np.float32)
    labels = np.ascontiguousarray(labels, dtype=np.uint8)
    if points.ndim != 2 or points.shape[1] != 3 or labels.shape != (points.shape[0],):
        raise ValueError(f'points (N, 3) and labels (N,) expected, got {points.shape}, {labels.shape}')
    if labels.size and labels.max() >= NUM_SEMANTIC:
        raise ValueError('labels must be class ids 0..16')
    if hist is None:
        hist = np.zeros((grid.num_voxels, NUM_SEMANTIC), dtype=np.int32)
    m = np.asarray(src2grid, dtype=np.float64)
    nx, ny, nz = grid.shape
    _bin_points(points, labels, np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]),
                grid.lower, 1.0 / grid.voxel_size, nx, ny, nz, hist)
    return hist


def confirmed_voxels(passes: np.ndarray, hits: np.ndarray, pass_ratio: float = 1.0) -> np.ndarray:
    """Voxels whose evidence confirms them: ``hits > 0`` and ``passes <= pass_ratio * hits``."""
    passes = np.asarray(passes)
    hits = np.asarray(hits)
    return (hits > 0) & (passes <= pass_ratio * hits)


def dense_voxel_mask(flat_idx: np.ndarray, num_voxels: int, min_points: int) -> np.ndarray:
    """``(num_voxels,) bool``: voxels holding at least ``min_points`` of the given points."""
    if min_points <= 1:
        out = np.zeros(num_voxels, dtype=bool)
        out[flat_idx] = True
        return out
    return np.bincount(flat_idx, minlength=num_voxels) >= min_points


def grazing_band(depth: np.ndarray, cam2img: np.ndarray, thickness: float, max_rel: float) -> np.ndarray:
    """Per-pixel extra tolerance band (m) from the local surface orientation.

    A ray meeting a surface at angle ``theta`` to its normal travels ``thickness / cos(theta)``
    inside the slab of that thickness around the surface before it ends: the voxels it crosses there
    hold the surface itself (road under a grazing ray). Normals come from central differences of
    the unprojected depth map; pixels without valid, continuous neighbours get 0.

    Args:
        depth: ``(H, W)`` z-depth (<= 0 or non-finite invalid).
        cam2img: ``(3, 3)`` intrinsics at the map's resolution.
        thickness: slab thickness (m), e.g. one voxel.
        max_rel: cap, as a fraction of the pixel's range.

    Returns:
        ``(H, W) float32`` band in metres, ``<= max_rel * range``.
    """
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    k_inv = np.linalg.inv(np.asarray(cam2img, dtype=np.float64))
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays = np.stack([u, v, np.ones_like(u)], -1) @ k_inv.T
    valid = np.isfinite(d) & (d > 0)
    p = rays * np.where(valid, d, 0)[..., None]
    band = np.zeros((h, w), dtype=np.float32)
    if h < 3 or w < 3:
        return band
    du = p[1:-1, 2:] - p[1:-1, :-2]
    dv = p[2:, 1:-1] - p[:-2, 1:-1]
    n = np.cross(du, dv)
    c = p[1:-1, 1:-1]
    rng = np.linalg.norm(c, axis=-1)
    ok = valid[1:-1, 1:-1] & valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    # neighbours must be continuous: each difference shorter than a quarter of the range
    ok &= (np.linalg.norm(du, axis=-1) < 0.25 * rng) & (np.linalg.norm(dv, axis=-1) < 0.25 * rng)
    with np.errstate(divide='ignore', invalid='ignore'):
        cos = np.abs(np.sum(n * c, -1)) / (np.linalg.norm(n, axis=-1) * rng)
        b = np.minimum(thickness / cos, max_rel * rng)
    band[1:-1, 1:-1] = np.where(ok & np.isfinite(b), b, 0.0)
    return band
