"""BEV renders: sizes, orientation (x forward up, y left left), colours, difference map, mask overlay."""
import numpy as np
import pytest

from shelfocc.core.grid import OCC3D_GRID
from shelfocc.vis import (
    DIFF_BGR,
    OCC3D_PALETTE_BGR,
    OCC3D_PALETTE_RGB,
    render_bev,
    render_diff,
    render_mask_overlay,
    top_voxels,
)
from shelfocc.vis.palette import BACKGROUND_BGR, OUTSIDE_BGR

CAR, PED, ROAD, FREE = 4, 7, 11, 17


def _empty(shape=(10, 6, 4)):
    return np.full(shape, FREE, np.uint8)


def test_palette():
    assert OCC3D_PALETTE_RGB.shape == (18, 3)
    np.testing.assert_array_equal(OCC3D_PALETTE_BGR[CAR], [245, 150, 0])  # car: RGB (0, 150, 245)
    np.testing.assert_array_equal(OCC3D_PALETTE_BGR[PED], [0, 0, 255])    # pedestrian: red


def test_sizes():
    assert render_bev(np.full(OCC3D_GRID.shape, FREE, np.uint8), scale=3).shape == (600, 600, 3)
    img = render_bev(_empty(), scale=2)
    assert img.shape == (20, 12, 3) and img.dtype == np.uint8
    assert np.all(img == BACKGROUND_BGR)


def test_hand_made_grid_orientation():
    sem = _empty()
    sem[8, 1, 2] = CAR   # far forward (x high), on the right (y low)
    sem[1, 5, 0] = PED   # behind, on the left
    img = render_bev(sem, scale=1, shade=False)
    np.testing.assert_array_equal(img[10 - 1 - 8, 6 - 1 - 1], OCC3D_PALETTE_BGR[CAR])
    np.testing.assert_array_equal(img[10 - 1 - 1, 6 - 1 - 5], OCC3D_PALETTE_BGR[PED])
    assert (np.any(img != BACKGROUND_BGR, axis=2)).sum() == 2
    # scale: each cell is a scale x scale block
    big = render_bev(sem, scale=3, shade=False)
    assert np.all(big[3:6, 12:15] == OCC3D_PALETTE_BGR[CAR])


def test_world_points_land_in_the_right_quadrant():
    sem = np.full(OCC3D_GRID.shape, FREE, np.uint8)
    (i, j, k), = OCC3D_GRID.points_to_indices(np.array([[30.0, 20.0, 0.5]]))[0]  # forward-left
    sem[i, j, k] = CAR
    (i, j, k), = OCC3D_GRID.points_to_indices(np.array([[-30.0, -20.0, 0.5]]))[0]  # behind-right
    sem[i, j, k] = PED
    img = render_bev(sem, scale=2, shade=False)
    car = np.argwhere(np.all(img == OCC3D_PALETTE_BGR[CAR], axis=2))
    ped = np.argwhere(np.all(img == OCC3D_PALETTE_BGR[PED], axis=2))
    assert np.all(car < 200)                       # upper-left quadrant: forward is up, left is left
    assert np.all(ped >= 200)                      # lower-right
    # 5 px per metre: the voxel x in [30, 30.4) spans image rows 200 - 5 * 30.4 = 48 to 200 - 150 = 50
    assert sorted(set(car[:, 0])) == [48, 49]
    # y in [20, 20.4) spans columns 200 - 5 * 20.4 = 98 to 100
    assert sorted(set(car[:, 1])) == [98, 99]


def test_highest_voxel_wins_and_height_shading():
    sem = _empty()
    sem[5, 2, 1] = ROAD
    sem[5, 2, 3] = CAR           # above the road: drawn, full brightness (top layer)
    sem[2, 2, 0] = CAR           # bottom layer: 0.45 of the colour
    label, z = top_voxels(sem)
    assert label[5, 2] == CAR and z[5, 2] == 3 and label[0, 0] == -1 and z[0, 0] == -1
    img = render_bev(sem, scale=1)
    np.testing.assert_array_equal(img[10 - 1 - 5, 6 - 1 - 2], OCC3D_PALETTE_BGR[CAR])
    np.testing.assert_array_equal(img[10 - 1 - 2, 6 - 1 - 2],
                                  np.round(OCC3D_PALETTE_BGR[CAR] * 0.45).astype(np.uint8))
    # a mask hides the car: the road shows
    mask = np.ones_like(sem)
    mask[5, 2, 3] = 0
    img = render_bev(sem, mask=mask, scale=1, shade=False)
    np.testing.assert_array_equal(img[10 - 1 - 5, 6 - 1 - 2], OCC3D_PALETTE_BGR[ROAD])


def test_diff_map_categories():
    gt, pred = _empty(), _empty()
    gt[1, 1, 0] = pred[1, 1, 0] = ROAD                       # correct
    gt[2, 1, 0], pred[2, 1, 0] = CAR, PED                    # wrong class
    pred[3, 1, 1] = CAR                                      # false occupied
    gt[4, 1, 1] = CAR                                        # missed
    gt[5, 1, 0] = pred[5, 1, 0] = ROAD                       # correct road below ...
    gt[5, 1, 2] = PED                                        # ... a missed pedestrian on top
    gt[6, 1, 0], pred[6, 1, 0] = ROAD, CAR                   # outside the mask
    mask = np.ones_like(gt)
    mask[6] = 0
    img, counts = render_diff(gt, pred, mask, scale=1)
    px = lambda i, j: img[10 - 1 - i, 6 - 1 - j]  # noqa: E731
    np.testing.assert_array_equal(px(1, 1), DIFF_BGR[0])
    np.testing.assert_array_equal(px(2, 1), DIFF_BGR[1])
    np.testing.assert_array_equal(px(3, 1), DIFF_BGR[2])
    np.testing.assert_array_equal(px(4, 1), DIFF_BGR[3])
    np.testing.assert_array_equal(px(5, 1), DIFF_BGR[3])
    np.testing.assert_array_equal(px(6, 1), OUTSIDE_BGR)
    np.testing.assert_array_equal(px(0, 0), BACKGROUND_BGR)  # masked, free in both
    assert list(counts) == [2, 1, 1, 2]


def test_mask_overlay_dims_outside():
    sem = np.full((10, 10, 4), FREE, np.uint8)
    sem[:, :, 0] = ROAD
    mask = np.zeros_like(sem)
    mask[:5, :, 0] = 1   # the rear half (x low) is camera-visible
    img = render_mask_overlay(sem, mask, scale=4, dim=0.3)
    road = OCC3D_PALETTE_BGR[ROAD] * 0.45
    inside = img[4 * (10 - 1 - 1) + 2, 4 * 5 + 2]   # cell (1, 4): rear, inside the mask
    outside = img[4 * (10 - 1 - 8) + 2, 4 * 5 + 2]  # cell (8, 4): forward, outside
    np.testing.assert_array_equal(inside, np.round(road).astype(np.uint8))
    np.testing.assert_array_equal(outside, np.round(np.round(road) * 0.3).astype(np.uint8))
    assert np.any(np.all(img == 255, axis=2))  # the white outline
    with pytest.raises(ValueError, match='mask shape'):
        render_mask_overlay(sem, mask[:, :, :2])


def test_bad_input():
    with pytest.raises(ValueError, match='3-D'):
        render_bev(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match='gt shape'):
        render_diff(_empty(), _empty((10, 6, 3)))
