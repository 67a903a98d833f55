"""Class lists of the label grids (:class:`ClassSet`) and the Occ3D-nuScenes groups ShelfOcc uses.

A :class:`ClassSet` is the class list of one label convention: the name of every label id (free
included), the free id, the classes of things that move, and which classes the main mIoU averages.
Presets (:data:`CLASS_SETS`):

* ``occ3d-nuscenes`` (the default): ids 0..16 as nuScenes-lidarseg's 16 classes plus ``others``,
  17 = free (Occ3D README, "Occ3D-nuScenes": "classes 0 - 17 ... The label 17 category represents
  free"; github.com/Tsinghua-MARS-Lab/Occ3D). Dynamic: prior work's split (bicycle, bus, car,
  construction_vehicle, motorcycle, pedestrian, trailer, truck).
* ``occ3d-waymo``: the 15 classes 0..14 ``TYPE_GENERALOBJECT, TYPE_VEHICLE, TYPE_PEDESTRIAN,
  TYPE_SIGN, TYPE_CYCLIST, TYPE_TRAFFIC_LIGHT, TYPE_POLE, TYPE_CONSTRUCTION_CONE, TYPE_BICYCLE,
  TYPE_MOTORCYCLE, TYPE_BUILDING, TYPE_VEGETATION, TYPE_TREE_TRUNK, TYPE_ROAD, TYPE_WALKABLE``, 15 =
  free (same README, "Occ3D-Waymo"; its released files store free as 23, which its loaders map to
  15). Names here are lower case without ``TYPE_``. Dynamic: vehicle, pedestrian, cyclist, bicycle,
  motorcycle (the movable things, as the nuScenes split).
* ``sscbench-kitti360``: SSCBench-KITTI-360's 19 labels, 0 = empty and 1..18 ``car, bicycle,
  motorcycle, truck, other-vehicle, person, road, parking, sidewalk, other-ground, building, fence,
  vegetation, terrain, pole, traffic-sign, other-structure, other-object`` (github.com/ai4ce/SSCBench,
  ``method/MonoScene/monoscene/data/kitti_360/kitti_360_benchmark.yaml``: ``nbr_classes: 19``,
  ``learning_map_inv``; label 0 is "unlabeled", which semantic scene completion scores as empty).
  Free is id 0 here, not the last id. The mean is over the 18 classes. Dynamic: car, bicycle,
  motorcycle, truck, other-vehicle, person.

The module constants below (``OCC3D_CLASSES``, ``FREE``, ...) are the Occ3D-nuScenes set's.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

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


@dataclass(frozen=True)
class ClassSet:
    """The class list of a label convention, validated at construction.

    Attributes:
        name: preset name (or a free-form name of a custom list).
        names: name of every label id, free included: ``names[i]`` is label ``i``. At most 255
            labels (labels are uint8; 255 is "no class" in semantic maps).
        free: label id of empty voxels.
        dynamic: names of the classes of things that move (not free).
        averaged: names of the classes the main mIoU averages; empty means every class but free.
    """

    name: str
    names: tuple
    free: int
    dynamic: tuple = ()
    averaged: tuple = ()

    def __post_init__(self):
        names = tuple(str(n) for n in self.names)
        where = f'class list {self.name!r}'
        if not 2 <= len(names) <= IGNORE:
            raise ValueError(f'{where}: needs 2..{IGNORE} labels (free included), got {len(names)}')
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup or any(not n for n in names):
            raise ValueError(f'{where}: names must be unique and non-empty (repeated: {dup})')
        if isinstance(self.free, bool) or not isinstance(self.free, (int, np.integer)) \
                or not 0 <= int(self.free) < len(names):
            raise ValueError(f'{where}: free id must be an integer in 0..{len(names) - 1}, got {self.free!r}')
        object.__setattr__(self, 'names', names)
        object.__setattr__(self, 'free', int(self.free))
        for key in ('dynamic', 'averaged'):
            sel = tuple(getattr(self, key))
            bad = sorted(set(sel) - set(self.semantic_names))
            if bad:
                raise ValueError(f'{where}: {key} names {bad} are not classes of the list '
                                 f'({", ".join(self.semantic_names)})')
            object.__setattr__(self, key, sel)

    @property
    def num_classes(self) -> int:
        """Number of labels, free included (the confusion matrix is ``num_classes`` square)."""
        return len(self.names)

    @property
    def semantic_ids(self) -> tuple:
        """Ids of every label but free, ascending."""
        return tuple(i for i in range(len(self.names)) if i != self.free)

    @property
    def semantic_names(self) -> tuple:
        return tuple(self.names[i] for i in self.semantic_ids)

    @property
    def hist_width(self) -> int:
        """Columns of a per-voxel class histogram: one per label id up to the last non-free one."""
        return max(self.semantic_ids) + 1

    @property
    def averaged_ids(self) -> tuple:
        """Ids the main mIoU averages (every non-free class unless ``averaged`` names some)."""
        return self.ids(self.averaged) if self.averaged else self.semantic_ids

    def ids(self, names: Iterable[str], what: str = 'class') -> tuple:
        """Ids of non-free class names; ``KeyError`` naming an unknown one and the list."""
        out = []
        for n in names:
            if n not in self.names or self.names.index(n) == self.free:
                raise KeyError(f'unknown {what} {n!r} for class list {self.name!r}; known: '
                               f'{", ".join(self.semantic_names)}')
            out.append(self.names.index(n))
        return tuple(out)

    def mask(self, names: Iterable[str]) -> np.ndarray:
        """``(num_classes,) bool`` lookup table, True for the named classes."""
        lut = np.zeros(self.num_classes, dtype=bool)
        lut[list(self.ids(names))] = True
        return lut

    def to_dict(self) -> dict:
        """JSON-ready record (what ``meta.json`` keeps)."""
        return {'name': self.name, 'names': list(self.names), 'free': self.free,
                'dynamic': list(self.dynamic), 'averaged': [self.names[i] for i in self.averaged_ids]}


OCC3D_NUSCENES = ClassSet('occ3d-nuscenes', OCC3D_CLASSES, FREE, DYNAMIC_CLASSES)
OCC3D_WAYMO = ClassSet(
    'occ3d-waymo',
    ('general_object', 'vehicle', 'pedestrian', 'sign', 'cyclist', 'traffic_light', 'pole',
     'construction_cone', 'bicycle', 'motorcycle', 'building', 'vegetation', 'tree_trunk', 'road',
     'walkable', 'free'),
    15, ('vehicle', 'pedestrian', 'cyclist', 'bicycle', 'motorcycle'))

SSCBENCH_KITTI360 = ClassSet(
    'sscbench-kitti360',
    ('empty', 'car', 'bicycle', 'motorcycle', 'truck', 'other-vehicle', 'person', 'road', 'parking',
     'sidewalk', 'other-ground', 'building', 'fence', 'vegetation', 'terrain', 'pole', 'traffic-sign',
     'other-structure', 'other-object'),
    0, ('car', 'bicycle', 'motorcycle', 'truck', 'other-vehicle', 'person'))

#: The class-list presets by name.
CLASS_SETS = {s.name: s for s in (OCC3D_NUSCENES, OCC3D_WAYMO, SSCBENCH_KITTI360)}


def get_class_set(name: str) -> ClassSet:
    """The preset :class:`ClassSet` called ``name``; ``KeyError`` listing the presets."""
    if name not in CLASS_SETS:
        raise KeyError(f'unknown class list preset {name!r}; presets: {", ".join(CLASS_SETS)}')
    return CLASS_SETS[name]


def class_ids(names: Iterable[str], class_set: ClassSet = OCC3D_NUSCENES) -> np.ndarray:
    """``(K,) int64`` ids of class names; raises ``KeyError`` naming an unknown class."""
    return np.array(class_set.ids(names), dtype=np.int64)


def class_mask(names: Iterable[str], class_set: ClassSet = OCC3D_NUSCENES) -> np.ndarray:
    """``(num_classes,) bool`` lookup table, True for the named classes."""
    return class_set.mask(names)
