"""``ShelfOccVisibilityMask``: the camera visibility mask computed on the fly by ray casting."""
from __future__ import annotations

import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS

from shelfocc.core.classes import FREE
from shelfocc.core.grid import OCC3D_RANGE, OCC3D_VOXEL_SIZE, VoxelGrid


def _views_hw(results: dict, num_views: int) -> np.ndarray:
    """``(C, 2) int64`` current image height and width of every view."""
    if isinstance(results.get('img'), list):
        return np.array([im.shape[:2] for im in results['img']], dtype=np.int64)
    hw = np.asarray(results['img_shape'][:2], dtype=np.int64)
    return np.tile(hw, (num_views, 1))


@TRANSFORMS.register_module()
class ShelfOccVisibilityMask(BaseTransform):
    """Recompute the camera visibility mask from the loaded labels and the frame's cameras.

    A voxel is visible when its centre lies in some camera's image and the ray from that camera
    reaches it before any other occupied voxel (the Occ3D camera-mask rule;
    :func:`shelfocc.core.raycast.camera_visibility`). Put it after the geometric image
    augmentation so the mask follows the augmented intrinsics, for datasets that ship no mask.

    Required Keys:

    - voxel_semantics (np.uint8, ``(X, Y, Z)``)
    - cam2grid (np.float64, ``(C, 4, 4)``): camera to keyframe-ego (grid) frame
    - cam2img (list of C ``(3, 3)`` arrays): current intrinsics (after resizing/cropping)
    - img (list of C ``(H, W, 3)`` arrays) or img_shape ``(H, W)``
    - free_index (int), optional: label of free voxels (``ShelfOccDataset`` sets it; default 17)

    Modified Keys:

    - mask_camera (np.uint8) when ``out_key='mask_camera'``
    - mask_train (np.bool_) when ``set_train_mask`` (default True)

    Added Keys:

    - mask_visible (np.bool_, ``(X, Y, Z)``): the computed mask, always

    Args:
        pc_range, voxel_size: the label grid (default Occ3D).
        out_key: ``'mask_camera'`` to replace the loaded camera mask, or None to keep it.
        set_train_mask: also supervise with the computed mask.
    """

    def __init__(self, pc_range=OCC3D_RANGE, voxel_size=OCC3D_VOXEL_SIZE, out_key='mask_camera',
                 set_train_mask=True):
        self.grid = VoxelGrid(tuple(pc_range), voxel_size)
        if out_key not in ('mask_camera', None):
            raise ValueError(f"out_key must be 'mask_camera' or None, got {out_key!r}")
        self.out_key = out_key
        self.set_train_mask = set_train_mask

    def transform(self, results: dict) -> dict:
        from shelfocc.core.raycast import camera_visibility
        sem = results['voxel_semantics']
        if tuple(sem.shape) != self.grid.shape:
            raise ValueError(f'sample {results.get("token", "?")!r}: labels of shape {sem.shape} '
                             f'do not match the grid {self.grid.shape}')
        cam2grid = np.asarray(results['cam2grid'], dtype=np.float64)
        cam2img = np.stack([np.asarray(k, dtype=np.float64)[:3, :3] for k in results['cam2img']])
        hw = _views_hw(results, len(cam2grid))
        free = int(results.get('free_index', FREE))
        vis = np.asarray(camera_visibility(sem != free, self.grid, cam2grid, cam2img, hw), dtype=bool)
        results['mask_visible'] = vis
        if self.out_key == 'mask_camera':
            results['mask_camera'] = vis.astype(np.uint8)
        if self.set_train_mask:
            results['mask_train'] = vis
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(pc_range={self.grid.pc_range}, '
                f'voxel_size={self.grid.voxel_size}, out_key={self.out_key!r}, '
                f'set_train_mask={self.set_train_mask})')
