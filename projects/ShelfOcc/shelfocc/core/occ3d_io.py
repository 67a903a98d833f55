"""Validation of Occ3D-format label arrays (``semantics``, ``mask_lidar``, ``mask_camera``).

Pure: arrays in, arrays out. File reading and writing live in :mod:`shelfocc.fileio`.
"""
from __future__ import annotations

import numpy as np

from shelfocc.core.classes import NUM_CLASSES

LABEL_KEYS = ('semantics', 'mask_lidar', 'mask_camera')
OCC3D_SHAPE = (200, 200, 16)


def check_labels(labels: dict, shape: tuple[int, ...] = OCC3D_SHAPE, where: str = 'labels',
                 num_classes: int = NUM_CLASSES) -> dict:
    """Check an Occ3D label dict; returns ``{key: uint8 array}``.

    Raises ``ValueError``/``KeyError`` naming ``where`` and the key on a missing key, a shape other
    than ``shape``, a non-integer dtype, class ids of ``num_classes`` or above (Occ3D-nuScenes: 18,
    free included) or masks other than 0/1.
    """
    out = {}
    for key in LABEL_KEYS:
        if key not in labels:
            raise KeyError(f'{where}: missing key {key!r} (has {sorted(labels)})')
        arr = np.asarray(labels[key])
        if tuple(arr.shape) != tuple(shape):
            raise ValueError(f'{where}: {key} has shape {arr.shape}, expected {tuple(shape)}')
        if arr.dtype == bool:
            arr = arr.astype(np.uint8)
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f'{where}: {key} has dtype {arr.dtype}, expected uint8')
        hi = num_classes - 1 if key == 'semantics' else 1
        if arr.size and (arr.min() < 0 or arr.max() > hi):
            raise ValueError(f'{where}: {key} has values outside 0..{hi} '
                             f'(min {arr.min()}, max {arr.max()})')
        out[key] = arr.astype(np.uint8, copy=False)
    return out
