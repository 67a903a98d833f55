"""Colours: a class palette per class list, and the colours of the difference map.

:func:`class_palette_rgb` gives the palette of a :class:`~shelfocc.core.classes.ClassSet`:

* ``occ3d-nuscenes``: the standard Occ3D-nuScenes palette (:data:`OCC3D_PALETTE_RGB`, as published
  with the Occ3D / SurroundOcc visualisers);
* ``occ3d-waymo``: :data:`OCC3D_WAYMO_PALETTE_RGB`, the nuScenes palette's colours given by role
  (vehicle as car, road as driveable_surface, ...; Occ3D publishes no Waymo palette);
* ``sscbench-kitti360``: :data:`SSCBENCH_KITTI360_PALETTE_RGB`, SSCBench's own (SemanticKITTI's)
  colours of its raw labels, through its ``learning_map_inv``;
* any other list (a hand-made one, or a preset's names in another order): colours derived from the
  label ids alone (:func:`derived_palette_rgb`), the same on every run and distinct for up to 255
  labels. A list is a preset's only when its names are the preset's, in order.

Free is white and never drawn. Colours are RGB; every render of :mod:`shelfocc.vis` returns OpenCV
**BGR** ``uint8`` images, so compare pixels with :func:`class_palette_bgr` (or
:data:`OCC3D_PALETTE_BGR`).
"""
from __future__ import annotations

import colorsys

import numpy as np

from shelfocc.core.classes import OCC3D_NUSCENES, OCC3D_WAYMO, SSCBENCH_KITTI360, ClassSet

#: ``(18, 3) uint8`` RGB colour per Occ3D label (17 = free, never drawn).
OCC3D_PALETTE_RGB = np.array([
    [0, 0, 0],          # 0 others
    [255, 120, 50],     # 1 barrier
    [255, 192, 203],    # 2 bicycle
    [255, 255, 0],      # 3 bus
    [0, 150, 245],      # 4 car
    [0, 255, 255],      # 5 construction_vehicle
    [200, 180, 0],      # 6 motorcycle
    [255, 0, 0],        # 7 pedestrian
    [255, 240, 150],    # 8 traffic_cone
    [135, 60, 0],       # 9 trailer
    [160, 32, 240],     # 10 truck
    [255, 0, 255],      # 11 driveable_surface
    [139, 137, 137],    # 12 other_flat
    [75, 0, 75],        # 13 sidewalk
    [150, 240, 80],     # 14 terrain
    [230, 230, 250],    # 15 manmade
    [0, 175, 0],        # 16 vegetation
    [255, 255, 255],    # 17 free
], dtype=np.uint8)
OCC3D_PALETTE_BGR = np.ascontiguousarray(OCC3D_PALETTE_RGB[:, ::-1])

#: ``(16, 3) uint8`` RGB colour per Occ3D-Waymo label (15 = free): the Occ3D-nuScenes colour of the
#: class with the same role; the Waymo-only classes take colours no other Waymo class has.
OCC3D_WAYMO_PALETTE_RGB = np.array([
    [0, 0, 0],          # 0 general_object     (others)
    [0, 150, 245],      # 1 vehicle            (car)
    [255, 0, 0],        # 2 pedestrian         (pedestrian)
    [255, 255, 0],      # 3 sign               (bus's yellow; no nuScenes sign class)
    [160, 32, 240],     # 4 cyclist            (truck's purple; no nuScenes rider class)
    [255, 120, 50],     # 5 traffic_light      (barrier's orange)
    [139, 137, 137],    # 6 pole               (other_flat's grey)
    [255, 240, 150],    # 7 construction_cone  (traffic_cone)
    [255, 192, 203],    # 8 bicycle            (bicycle)
    [200, 180, 0],      # 9 motorcycle         (motorcycle)
    [230, 230, 250],    # 10 building          (manmade)
    [0, 175, 0],        # 11 vegetation        (vegetation)
    [135, 60, 0],       # 12 tree_trunk        (trailer's brown)
    [255, 0, 255],      # 13 road              (driveable_surface)
    [75, 0, 75],        # 14 walkable          (sidewalk)
    [255, 255, 255],    # 15 free
], dtype=np.uint8)

#: ``(19, 3) uint8`` RGB colour per SSCBench-KITTI-360 label (0 = empty, white here as free everywhere):
#: ``color_map`` of SSCBench's ``kitti_360_benchmark.yaml`` (BGR there) for the raw label each id
#: stands for (``learning_map_inv``: 1 -> 10 car, 2 -> 11 bicycle, ...).
SSCBENCH_KITTI360_PALETTE_RGB = np.array([
    [255, 255, 255],    # 0 empty (free)
    [100, 150, 245],    # 1 car            (raw 10)
    [100, 230, 245],    # 2 bicycle        (11)
    [30, 60, 150],      # 3 motorcycle     (15)
    [80, 30, 180],      # 4 truck          (18)
    [0, 0, 255],        # 5 other-vehicle  (20)
    [255, 30, 30],      # 6 person         (30)
    [255, 0, 255],      # 7 road           (40)
    [255, 150, 255],    # 8 parking        (44)
    [75, 0, 75],        # 9 sidewalk       (48)
    [175, 0, 75],       # 10 other-ground  (49)
    [255, 200, 0],      # 11 building      (50)
    [255, 120, 50],     # 12 fence         (51)
    [0, 175, 0],        # 13 vegetation    (70)
    [150, 240, 80],     # 14 terrain       (72)
    [255, 240, 150],    # 15 pole          (80)
    [255, 0, 0],        # 16 traffic-sign  (81)
    [255, 150, 0],      # 17 other-structure (52)
    [50, 255, 255],     # 18 other-object  (99)
], dtype=np.uint8)

#: Colour of the free label in every palette (never drawn).
FREE_RGB = (255, 255, 255)
#: Preset class lists with their own palette: ``(class list, (C, 3) uint8 RGB)``.
PRESET_PALETTES = ((OCC3D_NUSCENES, OCC3D_PALETTE_RGB), (OCC3D_WAYMO, OCC3D_WAYMO_PALETTE_RGB),
                   (SSCBENCH_KITTI360, SSCBENCH_KITTI360_PALETTE_RGB))

_GOLDEN = 0.6180339887498949


def derived_palette_rgb(num_classes: int, free: int) -> np.ndarray:
    """A palette made from the label ids alone, for class lists without a preset palette.

    The ``k``-th non-free label takes hue ``k * 0.618 mod 1`` (golden-ratio steps, so neighbouring ids
    differ strongly), saturation cycling over (0.85, 0.55, 0.7) and value over (0.95, 0.75, 0.6) every
    three labels; free is white. No colour is near white or the dark-grey background.

    Args:
        num_classes: labels, free included (2..255).
        free: the free label id.

    Returns:
        ``(num_classes, 3) uint8`` RGB, rows distinct.
    """
    if not 2 <= num_classes <= 255 or not 0 <= free < num_classes:
        raise ValueError(f'need 2..255 labels and a free id among them, got {num_classes} and {free}')
    out = np.empty((num_classes, 3), dtype=np.uint8)
    k = 0
    for label in range(num_classes):
        if label == free:
            out[label] = FREE_RGB
            continue
        rgb = colorsys.hsv_to_rgb((k * _GOLDEN) % 1.0, (0.85, 0.55, 0.7)[k % 3], (0.95, 0.75, 0.6)[(k // 3) % 3])
        out[label] = np.round(np.array(rgb) * 255.0)
        k += 1
    return out


def class_palette_rgb(class_set: ClassSet | None = None) -> np.ndarray:
    """``(num_classes, 3) uint8`` RGB colour per label of ``class_set`` (default Occ3D-nuScenes).

    A preset list (same names in the same order) gets its palette (:data:`PRESET_PALETTES`), any
    other list :func:`derived_palette_rgb`.
    """
    class_set = class_set or OCC3D_NUSCENES
    for preset, palette in PRESET_PALETTES:
        if class_set.names == preset.names and class_set.free == preset.free:
            return palette.copy()
    return derived_palette_rgb(class_set.num_classes, class_set.free)


def class_palette_bgr(class_set: ClassSet | None = None) -> np.ndarray:
    """:func:`class_palette_rgb` in OpenCV channel order (what the renders hold)."""
    return np.ascontiguousarray(class_palette_rgb(class_set)[:, ::-1])

#: Background of columns without any drawn voxel (BGR).
BACKGROUND_BGR = np.array([40, 40, 40], dtype=np.uint8)
#: Columns outside the evaluation mask in a difference map (BGR).
OUTSIDE_BGR = np.array([0, 0, 0], dtype=np.uint8)

#: Difference-map categories (index -> name) and their BGR colours.
DIFF_CATEGORIES = ('correct', 'wrong_class', 'false_occupied', 'missed')
DIFF_BGR = np.array([
    [80, 200, 60],      # correct: green
    [0, 200, 255],      # wrong class: amber
    [60, 60, 230],      # false occupied (GT free, label occupied): red
    [230, 140, 30],     # missed (GT occupied, label free): blue
], dtype=np.uint8)
