"""A frame's own rays as evidence on its dynamic points (the single-frame cleaning of step 5).

The label engine re-introduces dynamic-class points per frame. The frame's rays (all its cameras, so
overlapping cameras check each other) test them: a voxel that the rays pass through more than
``pass_ratio`` times as often as they end in is free at that time, and its dynamic points (flying
pixels in front of and behind objects) go. With sub-voxel masks of the tested points
(:func:`shelfocc.core.subvoxel.subvoxel_masks`) a ray passes a voxel only where it crosses a sub-cell the
points fill, so a ray that skims an object's border voxel is no evidence against the object.

Pure numpy / numba, no file I/O; the label engine's adapter is ``SceneLabeler.dynamic_points``.
"""
from __future__ import annotations

import numpy as np

from shelfocc.core.fusion import confirmed_voxels
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast import count_ray_traversals
from shelfocc.core.subvoxel import subvoxel_masks


def frame_ray_keep(points: np.ndarray, flat: np.ndarray, origins: np.ndarray, origin_ids: np.ndarray,
                   ends: np.ndarray, grid: VoxelGrid, *, end_is_hit: np.ndarray | None = None,
                   ray_band: np.ndarray | None = None, band_abs: float = 0.0, band_rel: float = 0.0,
                   pass_ratio: float = 1.0, sub_div: int = 0, sub_dilate: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Which of a frame's dynamic points its own rays leave standing.

    Args:
        points: ``(N, 3) float32`` the frame's dynamic points in ``grid``'s frame.
        flat: ``(N,) int64`` their flat voxel index in ``grid`` (-1: outside, never kept).
        origins, origin_ids, ends, end_is_hit, ray_band, band_abs, band_rel: the frame's rays in ``grid``'s
            frame, as :func:`~shelfocc.core.raycast.count_ray_traversals` takes them.
        grid: the frame's label grid.
        pass_ratio: a voxel is confirmed when ``hits > 0`` and ``passes <= pass_ratio * hits``.
        sub_div: sub-cells per voxel edge of the sub-voxel test on ``points`` (0: the voxel-level count).
        sub_dilate: sub-cells of dilation of the masks.

    Returns:
        ``(keep (N,) bool, observed (X, Y, Z) bool)``: a point is kept inside the grid where its voxel is
        confirmed or no ray passes or ends there (no evidence either way); ``observed``: the voxels a ray
        passed or ended in.
    """
    points = np.asarray(points, np.float32)
    flat = np.asarray(flat, np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or flat.shape != (len(points),):
        raise ValueError(f'points must be (N, 3) with flat (N,), got {points.shape} and {flat.shape}')
    sub = subvoxel_masks(points, grid, sub_div, sub_dilate) if sub_div else None
    passes, hits = count_ray_traversals(origins, origin_ids, ends, grid, end_is_hit=end_is_hit, band_abs=band_abs,
                                        band_rel=band_rel, ray_band=ray_band, sub_mask=sub, sub_div=sub_div or 4)
    passes, hits = passes.reshape(-1), hits.reshape(-1)
    good = confirmed_voxels(passes, hits, pass_ratio) | ((hits == 0) & (passes == 0))
    inside = flat >= 0
    keep = np.zeros(len(flat), bool)
    keep[inside] = good[flat[inside]]
    return keep, ((passes > 0) | (hits > 0)).reshape(grid.shape)
