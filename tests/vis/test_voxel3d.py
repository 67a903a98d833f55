"""3D voxel view: size, empty grid, colours and occlusion (painter's order)."""
import numpy as np

from shelfocc.core.grid import VoxelGrid
from shelfocc.vis import OrthoView, fit_view, render_voxels_3d
from shelfocc.vis.palette import BACKGROUND_BGR, OCC3D_PALETTE_BGR

GRID = VoxelGrid((-4.0, -4.0, -1.0, 4.0, 4.0, 2.2), 0.4)  # 20 x 20 x 8
CAR, PED, FREE = 4, 7, 17


def _empty():
    return np.full(GRID.shape, FREE, np.uint8)


def _pixel(view, point):
    uv, _ = view.project(np.array([point]))
    return int(np.floor(uv[0, 1])), int(np.floor(uv[0, 0]))


def test_view_axes_are_orthonormal():
    v = OrthoView(azimuth_deg=200.0, elevation_deg=40.0)
    right, up = v.axes()
    d = v.to_camera
    np.testing.assert_allclose([right @ up, right @ d, up @ d], 0.0, atol=1e-12)
    np.testing.assert_allclose([np.linalg.norm(right), np.linalg.norm(up)], 1.0)
    assert up[2] > 0 and right[2] == 0   # world up is image up; right is horizontal


def test_size_and_empty_grid():
    img = render_voxels_3d(_empty(), GRID, image_hw=(120, 160))
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert np.all(img == BACKGROUND_BGR)


def test_fit_view_keeps_the_grid_inside():
    view = fit_view(GRID, (120, 160))
    lo, hi = GRID.lower, GRID.upper
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    uv, _ = view.project(corners)
    assert uv[:, 0].min() >= 0 and uv[:, 0].max() <= 160 and uv[:, 1].min() >= 0 and uv[:, 1].max() <= 120


def test_top_face_colour_and_occlusion():
    view = fit_view(GRID, (240, 320))
    sem = _empty()
    a = np.array([10, 10, 2])
    sem[tuple(a)] = CAR
    top_centre = GRID.lower + (a + [0.5, 0.5, 1.0]) * GRID.voxel_size
    img = render_voxels_3d(sem, GRID, image_hw=(240, 320), view=view)
    np.testing.assert_array_equal(img[_pixel(view, top_centre)], OCC3D_PALETTE_BGR[CAR])  # top: unshaded
    assert np.any(np.all(img != BACKGROUND_BGR, axis=2))
    # a pedestrian voxel one step towards the camera (-x, same y, +z) hides the car's top centre:
    # the view ray from that point (direction to_camera ~ (-0.72, -0.26, 0.64)) passes through it
    d = view.to_camera
    assert d[0] < -0.5 and d[2] > 0.5 and abs(d[1]) < 0.4
    sem[tuple(a + [-1, 0, 1])] = PED
    img = render_voxels_3d(sem, GRID, image_hw=(240, 320), view=view)
    b, g, r = img[_pixel(view, top_centre)]
    assert b == 0 and g == 0 and r > 100   # a (shaded) pedestrian red, not car blue


def test_mask_and_hidden_voxels():
    view = fit_view(GRID, (240, 320))
    sem = _empty()
    sem[5:15, 5:15, 0:3] = CAR
    full = render_voxels_3d(sem, GRID, image_hw=(240, 320), view=view)
    mask = np.zeros_like(sem)
    img = render_voxels_3d(sem, GRID, image_hw=(240, 320), view=view, mask=mask)
    assert np.all(img == BACKGROUND_BGR) and np.any(full != BACKGROUND_BGR)
