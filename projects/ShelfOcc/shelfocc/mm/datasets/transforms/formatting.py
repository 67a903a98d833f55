"""``PackShelfOccInputs``: ``Pack3DDetInputs`` plus the voxel labels and masks in ``gt_occ``."""
from __future__ import annotations

import numpy as np
import torch
from mmdet3d.datasets.transforms import Pack3DDetInputs
from mmdet3d.registry import TRANSFORMS
from mmengine.structures import BaseDataElement

OCC_KEYS = ('voxel_semantics', 'mask_camera', 'mask_lidar', 'mask_train', 'gt_depth')
META_KEYS = ('img_path', 'ori_shape', 'img_shape', 'pad_shape', 'scale_factor', 'num_views',
             'cam2img', 'ori_cam2img', 'cam2grid', 'cam2ego', 'lidar2cam', 'img_aug_matrix',
             'ego2global', 'lidar2ego', 'scene_name', 'token', 'sample_idx', 'timestamp',
             'frame_idx', 'num_frames', 'prev', 'next', 'label_path', 'scene_ego2global', 'scene_lidar2ego',
             'cam_names', 'box_type_3d', 'num_classes', 'free_index')


@TRANSFORMS.register_module()
class PackShelfOccInputs(Pack3DDetInputs):
    """Pack images as ``inputs['img']`` ``(C, 3, H, W)`` and voxel labels into the data sample.

    Required Keys: those of ``Pack3DDetInputs`` for ``keys``, plus any of ``occ_keys``.

    The packed ``Det3DDataSample`` gets ``gt_occ`` (``BaseDataElement``) with, for each present
    occupancy key, a tensor of shape ``(X, Y, Z)``: ``voxel_semantics`` (uint8 -> int64),
    ``mask_camera``/``mask_lidar`` (uint8), ``mask_train`` (bool), and ``gt_depth`` ``(C, h, w)``
    float32 when ``LoadShelfOccDepth`` ran; ``eval_ann_info`` stays a dict of
    numpy arrays (see ``LoadShelfOccLabels``); the frame's metadata (``meta_keys``) is metainfo.

    Args:
        keys: input keys (default ``('img',)``).
        meta_keys: metainfo keys (default: cameras, poses, sequence order, paths).
        occ_keys: occupancy keys to carry.
    """

    def __init__(self, keys=('img',), meta_keys=META_KEYS, occ_keys=OCC_KEYS):
        super().__init__(keys=tuple(keys), meta_keys=tuple(meta_keys))
        self.occ_keys = tuple(occ_keys)

    def pack_single_results(self, results: dict) -> dict:
        packed = super().pack_single_results(results)
        gt_occ = BaseDataElement()
        for key in self.occ_keys:
            if key in results:
                arr = np.ascontiguousarray(results[key])
                t = torch.from_numpy(arr)
                gt_occ.set_field(t.long() if key == 'voxel_semantics' else t, key)
        packed['data_samples'].gt_occ = gt_occ
        return packed

    def __repr__(self) -> str:
        return f'{super().__repr__()}(occ_keys={self.occ_keys})'
