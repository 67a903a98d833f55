"""Rendering one camera view or a LiDAR sweep of a synthetic scene at a given time."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from shelfocc.core.geometry import check_intrinsics, pixel_rays
from shelfocc.synthetic.render import SKY_ID, build_bins, cast_rays
from shelfocc.synthetic.shade import GROUND_COLORS, SUN, shade


class SceneSnapshot:
    """The solids of a scene at one time, binned for ray casting.

    Args:
        scene: a :class:`~.scene.SyntheticScene`.
        t: time in seconds since the first keyframe.
    """

    def __init__(self, scene, t: float):
        self.scene = scene
        self.t = t
        self.prims = scene.primitives_at(t)
        self.objects = scene.objects_at(t)
        self.meta, self.start, self.items = build_bins(self.prims)

    def cast(self, origin: np.ndarray, dirs: np.ndarray,
             t_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cast global rays; see :func:`.render.cast_rays` (``origin (3,)``, ``dirs (N, 3)``)."""
        return cast_rays(np.ascontiguousarray(origin, dtype=np.float64),
                         np.ascontiguousarray(dirs, dtype=np.float64), float(t_max), self.prims,
                         self.meta, self.start, self.items, self.scene.road, self.scene.bands)

    def render(self, cam2global: np.ndarray, cam2img: np.ndarray, hw: Sequence[int],
               max_depth: float, instances: bool = False) -> tuple:
        """Render a pinhole view.

        Args:
            cam2global: ``(4, 4)`` OpenCV camera -> global.
            cam2img: ``(3, 3)`` intrinsics at size ``hw``.
            hw: ``(H, W)`` render size.
            max_depth: z-depth beyond which hits count as sky.

        Returns:
            ``depth (H, W) float32`` z-depth (0 = sky), ``sem (H, W) uint8`` (255 = sky),
            ``rgb (H, W, 3) uint8``; with ``instances`` also ``inst (H, W) uint16``: the perfect instance
            map, one id per solid seen (1.. in order of the scene's object ids), 0 on the ground and sky.
        """
        h, w = int(hw[0]), int(hw[1])
        rays = pixel_rays(check_intrinsics(cam2img), h, w).reshape(-1, 3)  # z = 1: t is z-depth
        dirs = rays @ np.asarray(cam2global, dtype=np.float64)[:3, :3].T
        origin = np.asarray(cam2global, dtype=np.float64)[:3, 3]
        t, cls, pid, normal = self.cast(origin, dirs, max_depth)
        rgb = shade(origin, dirs, t, pid, normal, cls, self.prims, self.scene.road, GROUND_COLORS, SUN)
        depth = np.where(pid == SKY_ID, 0.0, t).astype(np.float32).reshape(h, w)
        sem = cls.reshape(h, w)
        img = np.clip(rgb.reshape(h, w, 3) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        if not instances:
            return depth, sem, img
        obj = np.where(pid >= 0, self.objects[np.maximum(pid, 0)], 0)
        ids, inv = np.unique(obj, return_inverse=True)
        inst = (inv + (1 if ids[0] > 0 else 0)).astype(np.uint16).reshape(h, w)  # 0 stays 0
        return depth, sem, img, inst
