"""Colours: the standard Occ3D-nuScenes class palette and the colours of the difference map.

Colours are given in RGB (as published with the Occ3D / SurroundOcc visualisers); every render of
:mod:`shelfocc.vis` returns OpenCV **BGR** ``uint8`` images, so use :data:`OCC3D_PALETTE_BGR`
when comparing pixels.
"""
from __future__ import annotations

import numpy as np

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
