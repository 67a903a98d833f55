"""Exact voxel ray traversal (Amanatides & Woo) kernels: ray counting, visibility, first hits.

PLACEHOLDER: the API below is the contract; the numba implementation is being written.
"""
from __future__ import annotations


def count_ray_traversals(origins, origin_ids, ends, grid, *, end_is_hit=None, band_abs=0.0,
                         band_rel=0.0, num_threads=None):
    """Count per voxel the rays that pass through it and the rays that end in it.

    Args:
        origins: ``(M, 3) float64`` ray origins (camera centres) in the grid's frame.
        origin_ids: ``(N,) int32`` index into ``origins`` of each ray.
        ends: ``(N, 3) float32`` ray end points (unprojected pixels) in the grid's frame.
        grid: :class:`~shelfocc.core.grid.VoxelGrid` (any range; the traversal clips each segment
            to the grid box).
        end_is_hit: optional ``(N,) bool``; False for rays truncated by a range limit, whose end
            voxel gets a pass-free "no hit" (nothing is counted there). Default all True.
        band_abs, band_rel: tolerance band before the end point, ``band = band_abs + band_rel * L``
            with ``L = |end - origin|``: a voxel the ray leaves at distance greater than ``L - band``
            gets no pass. 0, 0 reproduces OctoMap's computeRayKeys + end key exactly.

    Returns:
        ``(passes, hits)``, two ``int32`` arrays of ``grid.shape``.
    """
    raise NotImplementedError


def camera_visibility(occupied, grid, cam2grid, cam2img, image_hw, *, max_range=None):
    """Camera visibility of every voxel of a label grid (voxel-centre sampling).

    A voxel is visible when its centre projects inside the image of at least one camera (z > 0)
    and the segment from that camera's centre to the voxel centre crosses no occupied voxel
    before the voxel itself (the first occupied voxel on a ray is visible).

    Args:
        occupied: ``(X, Y, Z) bool`` occupancy of ``grid``.
        cam2grid: ``(C, 4, 4)`` camera-to-grid-frame transforms.
        cam2img: ``(C, 3, 3)`` intrinsics; image_hw: ``(C, 2) int`` image height and width.

    Returns:
        ``(X, Y, Z) bool``.
    """
    raise NotImplementedError


def cast_first_hit(occupied, grid, origins, directions):
    """First occupied voxel along each ray.

    Args:
        occupied: ``(X, Y, Z) bool``; origins ``(R, 3)`` and unit directions ``(R, 3)`` float64 in
            the grid's frame.

    Returns:
        ``(hit_index (R,) int64`` C-order flat index of the first occupied voxel or -1,
        ``distance (R,) float64``: where the ray exits that voxel, or where it leaves the grid
        when nothing is hit).
    """
    raise NotImplementedError
