"""The Occ3D-nuScenes class table and the class groups ShelfOcc uses."""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

OCC3D_CLASSES = (
    'others', 'barrier', 'bicycle', 'bus', 'car', 'construction_vehicle', 'motorcycle',
    'pedestrian', 'traffic_cone', 'trailer', 'truck', 'driveable_surface', 'other_flat',
    'sidewalk', 'terrain', 'manmade', 'vegetation', 'free')
NUM_CLASSES = 18          # with free
NUM_SEMANTIC = 17         # 0..16
FREE = 17                 # label of empty voxels
IGNORE = 255              # "no class" in semantic maps (sky, unknown)

#: Classes of things that move (prior work's split).
DYNAMIC_CLASSES = ('bicycle', 'bus', 'car', 'construction_vehicle', 'motorcycle', 'pedestrian',
                   'trailer', 'truck')
#: The 15 classes of the ShelfOcc / GaussianFlowOcc tables: all but ``others`` and ``other_flat``.
EVAL15_CLASSES = tuple(c for c in OCC3D_CLASSES[:17] if c not in ('others', 'other_flat'))

CLASS_TO_ID = {name: i for i, name in enumerate(OCC3D_CLASSES)}


def class_ids(names: Iterable[str]) -> np.ndarray:
    """``(K,) int64`` ids of class names; raises ``KeyError`` naming an unknown class."""
    out = []
    for n in names:
        if n not in CLASS_TO_ID:
            raise KeyError(f'unknown Occ3D class {n!r}; known: {", ".join(OCC3D_CLASSES)}')
        out.append(CLASS_TO_ID[n])
    return np.array(out, dtype=np.int64)


def class_mask(names: Iterable[str]) -> np.ndarray:
    """``(NUM_CLASSES,) bool`` lookup table, True for the named classes."""
    lut = np.zeros(NUM_CLASSES, dtype=bool)
    lut[class_ids(names)] = True
    return lut
