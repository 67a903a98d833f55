"""Palettes follow the class list: a preset's own, derived from the ids for any other list; renders,
legends and tools/visualize_labels.py use the labels' list (hand-made grids, pixels read back)."""
import json
import os

import cv2
import numpy as np
import pytest

from shelfocc.core.classes import OCC3D_NUSCENES, OCC3D_WAYMO, SSCBENCH_KITTI360, ClassSet
from shelfocc.fileio import InputError, save_labels
from shelfocc.vis import render_bev, render_voxels_3d
from shelfocc.vis.compose import class_legend
from shelfocc.vis.figures import frame_figures
from shelfocc.vis.palette import (
    BACKGROUND_BGR,
    OCC3D_PALETTE_RGB,
    class_palette_bgr,
    class_palette_rgb,
    derived_palette_rgb,
)
from shelfocc.vis.runner import visualize_label_dirs

#: Occ3D-Waymo class -> the Occ3D-nuScenes class of the same role, whose colour it takes.
SAME_ROLE = {'general_object': 'others', 'vehicle': 'car', 'pedestrian': 'pedestrian',
             'construction_cone': 'traffic_cone', 'bicycle': 'bicycle', 'motorcycle': 'motorcycle',
             'building': 'manmade', 'vegetation': 'vegetation', 'road': 'driveable_surface',
             'walkable': 'sidewalk', 'free': 'free'}
#: A hand-made list with free = 0 (the SSC convention) and 5 classes.
SSC_LIKE = ClassSet('ssc-like', ('empty', 'car', 'road', 'building', 'tree', 'pole'), 0, ('car',))


def _distinct(palette):
    return len({tuple(int(v) for v in row) for row in palette}) == len(palette)


def test_nuscenes_preset_is_the_occ3d_palette():
    pal = class_palette_rgb(OCC3D_NUSCENES)
    np.testing.assert_array_equal(pal, OCC3D_PALETTE_RGB)
    np.testing.assert_array_equal(class_palette_rgb(), OCC3D_PALETTE_RGB)          # the default list
    np.testing.assert_array_equal(pal[OCC3D_NUSCENES.names.index('car')], [0, 150, 245])
    np.testing.assert_array_equal(class_palette_bgr(OCC3D_NUSCENES), OCC3D_PALETTE_RGB[:, ::-1])


def test_waymo_preset_palette_by_role():
    way, nus = class_palette_rgb(OCC3D_WAYMO), class_palette_rgb(OCC3D_NUSCENES)
    assert way.shape == (16, 3) and way.dtype == np.uint8 and _distinct(way)
    for w, n in SAME_ROLE.items():
        np.testing.assert_array_equal(way[OCC3D_WAYMO.names.index(w)], nus[OCC3D_NUSCENES.names.index(n)], err_msg=w)
    np.testing.assert_array_equal(way[15], [255, 255, 255])


# SSCBench kitti_360_benchmark.yaml: color_map (BGR) of the raw labels of learning_map_inv 1..18
SSCBENCH_BGR = {10: (245, 150, 100), 11: (245, 230, 100), 15: (150, 60, 30), 18: (180, 30, 80), 20: (255, 0, 0),
                30: (30, 30, 255), 40: (255, 0, 255), 44: (255, 150, 255), 48: (75, 0, 75), 49: (75, 0, 175),
                50: (0, 200, 255), 51: (50, 120, 255), 70: (0, 175, 0), 72: (80, 240, 150), 80: (150, 240, 255),
                81: (0, 0, 255), 52: (0, 150, 255), 99: (255, 255, 50)}
SSCBENCH_INV = (10, 11, 15, 18, 20, 30, 40, 44, 48, 49, 50, 51, 70, 72, 80, 81, 52, 99)


def test_kitti360_preset_palette_is_sscbench_colour_map():
    bgr = class_palette_bgr(SSCBENCH_KITTI360)
    assert bgr.shape == (19, 3) and _distinct(bgr)
    for label, raw in enumerate(SSCBENCH_INV, start=1):
        np.testing.assert_array_equal(bgr[label], SSCBENCH_BGR[raw], err_msg=SSCBENCH_KITTI360.names[label])
    np.testing.assert_array_equal(bgr[0], [255, 255, 255])                       # empty = free, white


def test_derived_palette_for_other_lists():
    pal = class_palette_rgb(SSC_LIKE)
    assert pal.shape == (6, 3) and _distinct(pal)
    np.testing.assert_array_equal(pal[0], [255, 255, 255])                        # free (id 0) white
    np.testing.assert_array_equal(pal, class_palette_rgb(SSC_LIKE))               # deterministic
    renamed = ClassSet('other', ('a', 'b', 'c', 'd', 'e', 'f'), 0)
    np.testing.assert_array_equal(class_palette_rgb(renamed), pal)                # ids alone decide
    # the Waymo names out of order are not the preset: derived colours
    names = list(OCC3D_WAYMO.names)
    names[1], names[2] = names[2], names[1]
    shuffled = class_palette_rgb(ClassSet('occ3d-waymo', tuple(names), 15))
    np.testing.assert_array_equal(shuffled, derived_palette_rgb(16, 15))
    for n in (2, 19, 100, 255):
        big = derived_palette_rgb(n, n - 1)
        assert _distinct(big), n
        # no colour can be taken for free (white) or the background of empty columns
        other = np.delete(big, n - 1, axis=0).astype(int)
        assert np.abs(other - 255).max(axis=1).min() > 20 and np.abs(other - 40).max(axis=1).min() > 20
    assert np.linalg.norm(pal[1:, None].astype(float) - pal[None, 1:], axis=2)[~np.eye(5, dtype=bool)].min() > 30
    with pytest.raises(ValueError, match='2..255 labels'):
        derived_palette_rgb(1, 0)


def test_render_bev_uses_the_list_colours_and_free_label():
    sem = np.full((4, 3, 2), 15, np.uint8)                   # Waymo free
    sem[0, 0, 0] = OCC3D_WAYMO.names.index('road')            # 13: road in Waymo, sidewalk in nuScenes
    sem[3, 2, 1] = 17                                         # past the Waymo list: not drawn
    img = render_bev(sem, scale=1, shade=False, class_set=OCC3D_WAYMO)
    road_bgr = class_palette_rgb(OCC3D_WAYMO)[13][::-1]
    np.testing.assert_array_equal(img[4 - 1 - 0, 3 - 1 - 0], road_bgr)
    np.testing.assert_array_equal(road_bgr, [255, 0, 255])   # magenta, driveable_surface's colour
    assert (np.any(img != BACKGROUND_BGR, axis=2)).sum() == 1  # free (15) and 17 are empty columns
    nus = render_bev(sem, scale=1, shade=False)               # read as nuScenes: 15 is manmade, drawn
    np.testing.assert_array_equal(nus[3, 2], OCC3D_PALETTE_RGB[15][::-1])     # on top of the 13
    sem[0, 0, 1] = 17
    np.testing.assert_array_equal(render_bev(sem, scale=1, shade=False)[3, 2], OCC3D_PALETTE_RGB[13][::-1])
    assert (np.any(nus != BACKGROUND_BGR, axis=2)).sum() == 12
    # free = 0: label 0 is empty, label 5 takes the derived colour
    ssc = np.zeros((2, 2, 2), np.uint8)
    ssc[1, 1, 0] = 5
    img = render_bev(ssc, scale=1, shade=False, class_set=SSC_LIKE)
    np.testing.assert_array_equal(img[0, 0], class_palette_bgr(SSC_LIKE)[5])
    assert (np.any(img != BACKGROUND_BGR, axis=2)).sum() == 1


def test_legend_and_3d_follow_the_list():
    leg = class_legend(300, class_set=SSC_LIKE)
    assert leg.shape[0] == 3 * 18 + 4                         # 5 classes (free left out), 2 columns
    # the swatch of entry k (row k // 2, column k % 2): its fill at (y + row_h / 2, x + 6)
    for k, label in enumerate(SSC_LIKE.semantic_ids):
        r, q = divmod(k, 2)
        np.testing.assert_array_equal(leg[r * 18 + 2 + 9, q * 150 + 4 + 6], class_palette_bgr(SSC_LIKE)[label])
    from shelfocc.core.grid import VoxelGrid
    grid = VoxelGrid((0.0, 0.0, 0.0, 2.0, 2.0, 2.0), 1.0)
    sem = np.zeros((2, 2, 2), np.uint8)
    sem[0, 0, 0] = 3
    img = render_voxels_3d(sem, grid, image_hw=(80, 80), class_set=SSC_LIKE)
    top = class_palette_bgr(SSC_LIKE)[3]                      # top faces keep the palette colour
    assert np.all(img == top, axis=2).sum() > 20
    assert not np.any(np.all(img == OCC3D_PALETTE_RGB[3][::-1], axis=2))


def test_visualize_label_set_of_another_list(tmp_path):
    """A label set whose meta.json records Occ3D-Waymo: the figures use its palette and free label; ids
    outside its list are refused naming the file."""
    root = tmp_path / 'set'
    sem = np.full((200, 200, 16), 15, np.uint8)
    sem[:, :, 2] = OCC3D_WAYMO.names.index('road')
    mask = np.ones_like(sem)
    save_labels(str(root / 'gts' / 'sc' / 'tok' / 'labels.npz'), sem, mask, mask)
    (root / 'meta.json').write_text(json.dumps({
        'classes': OCC3D_WAYMO.to_dict(),
        'grid': {'pc_range': [-40, -40, -1, 40, 40, 5.4], 'voxel_size': 0.4, 'shape': [200, 200, 16]}}))
    paths = visualize_label_dirs(str(root / 'gts'), str(tmp_path / 'vis'), with_3d=False, progress=False, scale=1)
    bev = cv2.imread([p for p in paths if p.endswith('_bev.png')][0])
    road = np.round(class_palette_bgr(OCC3D_WAYMO)[13] * (0.45 + 0.55 * 2 / 15)).astype(np.uint8)
    np.testing.assert_array_equal(bev[24 + 10, 10], road)     # below the title bar: the shaded road
    figs = frame_figures({'semantics': sem, 'mask_camera': mask}, with_3d=False, scale=1, class_set=OCC3D_WAYMO)
    np.testing.assert_array_equal(figs['bev'], bev)
    sem[0, 0, 0] = 16                                         # not a Waymo label
    save_labels(str(root / 'gts' / 'sc' / 'tok' / 'labels.npz'), sem, mask, mask)
    with pytest.raises(InputError, match=r'tok/labels.npz.*outside 0..15'):
        visualize_label_dirs(str(root / 'gts'), str(tmp_path / 'vis2'), with_3d=False, progress=False)
    os.remove(root / 'meta.json')                             # without a record: Occ3D-nuScenes, 16 is drawn
    assert visualize_label_dirs(str(root / 'gts'), str(tmp_path / 'vis3'), with_3d=False, progress=False)
