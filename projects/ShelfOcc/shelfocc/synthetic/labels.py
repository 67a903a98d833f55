"""Occ3D-style GT of one synthetic keyframe: semantics, ``mask_camera`` and ``mask_lidar``.

* ``semantics``: :func:`.voxelize.voxelize` of the solids at the keyframe time in its ego frame.
* ``mask_camera``: the Occ3D rule through :func:`shelfocc.core.raycast.camera_visibility` on the GT
  occupancy, with every camera at its own timestamp (``cam2grid = inv(ego2global_frame) @
  ego2global_cam @ cam2ego``).
* ``mask_lidar``: voxels traversed or hit by one simulated sweep of a 32-beam spinning LiDAR
  (:func:`lidar_rays`, cast against the analytic scene at the keyframe time; rays without a hit
  within range are traversed to the range limit) through
  :func:`shelfocc.core.raycast.count_ray_traversals`.

Choice: the two masks are computed independently; ``mask_camera`` is **not** forced to be a subset
of ``mask_lidar`` (a single sparse sweep misses voxels the cameras see). Real Occ3D accumulates
LiDAR over the whole scene, which makes the subset relation hold there.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from shelfocc.core import raycast
from shelfocc.core.classes import FREE
from shelfocc.core.grid import VoxelGrid
from shelfocc.synthetic.cameras import LIDAR2EGO
from shelfocc.synthetic.voxelize import voxelize

if TYPE_CHECKING:
    from shelfocc.synthetic.config import SyntheticConfig
    from shelfocc.synthetic.scene import SyntheticScene
    from shelfocc.synthetic.views import SceneSnapshot


def lidar_rays(beams: int = 32, azimuths: int = 1800, elev_deg: Sequence[float] = (-30.67, 10.67)) -> np.ndarray:
    """``(beams * azimuths, 3) float64`` unit ray directions in the LiDAR frame (x right, y forward)."""
    el = np.radians(np.linspace(elev_deg[0], elev_deg[1], beams))
    az = np.arange(azimuths) * (2 * np.pi / azimuths)
    e, a = np.meshgrid(el, az, indexing='ij')
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)


def simulate_lidar(snapshot: SceneSnapshot, ego2global: np.ndarray, beams: int, azimuths: int,
                   max_range: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One LiDAR sweep at the snapshot's time.

    Returns:
        ``origin (3,)``, ``ends (N, 3) float64`` and ``hit (N,) bool`` in the **ego** frame: the hit
        point, or the point at ``max_range`` when nothing is hit.
    """
    lidar2global = np.asarray(ego2global) @ LIDAR2EGO
    dirs = lidar_rays(beams, azimuths) @ lidar2global[:3, :3].T
    origin = lidar2global[:3, 3]
    t, _, _, _ = snapshot.cast(origin, dirs, max_range)
    hit = np.isfinite(t)
    rng = np.where(hit, t, max_range)
    ends_global = origin + dirs * rng[:, None]
    g2e = np.linalg.inv(ego2global)
    ends = ends_global @ g2e[:3, :3].T + g2e[:3, 3]
    return LIDAR2EGO[:3, 3].copy(), ends, hit


def frame_labels(scene: SyntheticScene, snapshot: SceneSnapshot, ego2global: np.ndarray, cam2grid: np.ndarray,
                 cam2img: np.ndarray, image_hw: np.ndarray, grid: VoxelGrid, cfg: SyntheticConfig) -> dict:
    """GT of one keyframe.

    Args:
        scene: the :class:`~.scene.SyntheticScene`; snapshot: its :class:`~.views.SceneSnapshot` at
            the keyframe time.
        ego2global: ``(4, 4)`` keyframe ego pose (the grid frame).
        cam2grid: ``(C, 4, 4)``; cam2img: ``(C, 3, 3)`` at image size; image_hw: ``(C, 2)``.
        grid: label grid; cfg: :class:`~.config.SyntheticConfig`.

    Returns:
        ``{'semantics', 'mask_camera', 'mask_lidar'}``, ``grid.shape`` ``uint8``.
    """
    sem = voxelize(snapshot.prims, scene.road, scene.bands, ego2global, grid,
                   samples_per_axis=cfg.samples_per_axis, ground_slab=cfg.ground_slab)
    occupied = sem != FREE
    mask_camera = raycast.camera_visibility(occupied, grid, cam2grid, cam2img, image_hw)
    origin, ends, hit = simulate_lidar(snapshot, ego2global, cfg.lidar_beams, cfg.lidar_azimuths,
                                       cfg.lidar_range)
    passes, hits = raycast.count_ray_traversals(origin[None], np.zeros(len(ends), np.int32),
                                                ends.astype(np.float32), grid, end_is_hit=hit)
    mask_lidar = (passes > 0) | (hits > 0)
    return dict(semantics=sem, mask_camera=mask_camera.astype(np.uint8),
                mask_lidar=mask_lidar.astype(np.uint8))
