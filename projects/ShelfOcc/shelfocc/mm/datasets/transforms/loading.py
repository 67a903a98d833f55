"""``LoadShelfOccLabels``: read an Occ3D ``labels.npz`` into the pipeline results."""
from __future__ import annotations

import io

import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS
from mmengine.fileio import get

from shelfocc.core.classes import NUM_CLASSES
from shelfocc.core.occ3d_io import OCC3D_SHAPE, check_labels
from shelfocc.fileio import NPZ_ERRORS, InputError

MASK_CHOICES = ('mask_camera', 'mask_lidar', 'none')


@TRANSFORMS.register_module()
class LoadShelfOccLabels(BaseTransform):
    """Load voxel labels and masks of one frame, choosing the supervising and the evaluating mask.

    Required Keys:

    - label_path (str): ``<occ root>/<scene_name>/<token>/labels.npz`` (set by ``ShelfOccDataset``)
    - token (str), optional, for error messages
    - num_classes (int), optional (``ShelfOccDataset`` sets it from its ``class_list``; default 18):
      labels must lie below it

    Added Keys:

    - voxel_semantics (np.uint8, ``(X, Y, Z)``): labels 0..17, 17 = free (Occ3D-nuScenes; another
      class list's ids), axes ``[x, y, z]`` in the keyframe's ego frame
    - mask_camera, mask_lidar (np.uint8, ``(X, Y, Z)``): 0/1 masks as stored
    - mask_train (np.bool_, ``(X, Y, Z)``): the mask the loss uses (``train_mask``; all True for
      ``'none'``)
    - eval_ann_info (dict): ``voxel_semantics``, ``mask_camera``, ``mask_lidar`` and ``mask_eval``
      (np.bool_, the ``eval_mask``), for metrics

    Args:
        train_mask: ``'mask_camera'`` (default), ``'mask_lidar'`` or ``'none'``.
        eval_mask: the same choices, default ``'mask_camera'`` (the official protocol).
        grid_shape: expected ``(X, Y, Z)``; default Occ3D's ``(200, 200, 16)``.
        backend_args: mmengine file backend arguments.
    """

    def __init__(self, train_mask: str = 'mask_camera', eval_mask: str = 'mask_camera',
                 grid_shape=OCC3D_SHAPE, backend_args=None):
        for name, v in (('train_mask', train_mask), ('eval_mask', eval_mask)):
            if v not in MASK_CHOICES:
                raise ValueError(f'{name} must be one of {MASK_CHOICES}, got {v!r}')
        self.train_mask = train_mask
        self.eval_mask = eval_mask
        self.grid_shape = tuple(int(v) for v in grid_shape)
        self.backend_args = backend_args

    def _mask(self, labels: dict, choice: str) -> np.ndarray:
        if choice == 'none':
            return np.ones(self.grid_shape, dtype=bool)
        return labels[choice].astype(bool)

    def transform(self, results: dict) -> dict:
        path = results['label_path']
        where = f'sample {results.get("token", "?")!r}: {path}'
        try:
            data = get(path, backend_args=self.backend_args)
        except FileNotFoundError:
            raise InputError(f'{where}: label file not found') from None
        try:
            with np.load(io.BytesIO(data)) as z:
                raw = {k: z[k] for k in z.files}
        except NPZ_ERRORS as e:
            raise InputError(f'{where}: unreadable label file ({e})') from None
        try:
            labels = check_labels(raw, shape=self.grid_shape, where=where,
                                  num_classes=int(results.get('num_classes', NUM_CLASSES)))
        except (KeyError, ValueError) as e:
            raise InputError(str(e).strip('"')) from None
        results['voxel_semantics'] = labels['semantics']
        results['mask_camera'] = labels['mask_camera']
        results['mask_lidar'] = labels['mask_lidar']
        results['mask_train'] = self._mask(labels, self.train_mask)
        results['eval_ann_info'] = dict(
            voxel_semantics=labels['semantics'], mask_camera=labels['mask_camera'],
            mask_lidar=labels['mask_lidar'], mask_eval=self._mask(labels, self.eval_mask))
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(train_mask={self.train_mask!r}, '
                f'eval_mask={self.eval_mask!r}, grid_shape={self.grid_shape})')
