"""core.raycast.render: a label grid rendered into a camera equals the closed form."""
import numpy as np

from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.render import labels_near_depth, pixel_grid, render_labels

FREE, CAR, ROAD = 17, 4, 11
K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
HW = (80, 100)


def _forward_camera(height=1.0):
    """OpenCV camera at (0, 0, height) of the grid frame, looking along +x."""
    c2g = np.eye(4)
    c2g[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    c2g[:3, 3] = [0.0, 0.0, height]
    return c2g


def _scene():
    g = VoxelGrid()
    sem = np.full(g.shape, FREE, np.uint8)
    sem[:, :, 2] = ROAD                      # ground slab z in [-0.2, 0.2)
    sem[125:130, 95:105, 3:8] = CAR          # box x in [10, 12), y in [-2, 2), z in [0.2, 2.2)
    return g, sem


def test_render_box_and_ground_closed_form():
    g, sem = _scene()
    out = render_labels(sem, g, _forward_camera(), K, HW)
    depth = out['depth'].reshape(HW)
    label = out['label'].reshape(HW)
    u, v = np.meshgrid(np.arange(HW[1]) + 0.5, np.arange(HW[0]) + 0.5)
    x_cam = (u - K[0, 2]) / K[0, 0]          # per unit z-depth: grid y = -x_cam, grid z = 1 - y_cam
    y_cam = (v - K[1, 2]) / K[1, 1]
    # box face x = 10: seen where the ray at z-depth 10 lies inside the face and ahead of the ground
    gy, gz = -x_cam * 10, 1.0 - y_cam * 10
    on_box = (gy >= -2) & (gy < 2) & (gz >= 0.2) & (gz < 2.2)
    # ground top z = 0.2: z-depth t with 1 - y_cam t = 0.2
    with np.errstate(divide='ignore'):
        t_ground = np.where(y_cam > 0, 0.8 / y_cam, np.inf)
    gx_ground = t_ground
    gy_ground = -x_cam * t_ground
    ground_in = (gx_ground < 40) & (np.abs(gy_ground) < 40)
    interior = on_box & (np.abs(np.abs(gy) - 2) > 0.05) & (np.abs(gz - 0.2) > 0.05) & (np.abs(gz - 2.2) > 0.05)
    assert interior.sum() > 50
    assert np.all(label[interior] == CAR)
    np.testing.assert_allclose(depth[interior], 10.0, atol=1e-9)
    ground_only = ~on_box & ground_in & (t_ground < 9.5)
    assert ground_only.sum() > 100
    assert np.all(label[ground_only] == ROAD)
    np.testing.assert_allclose(depth[ground_only], t_ground[ground_only], rtol=1e-9)
    sky = y_cam < -0.3                        # well above the horizon and the box: nothing hit
    assert np.all(label[sky] == -1) and np.all(np.isinf(depth[sky]))
    # the grid exit of a sky ray through the top face z = 5.4 (z-depth (5.4 - 1) / -y_cam), or the far face
    t_top = np.where(y_cam < 0, 4.4 / np.maximum(-y_cam, 1e-12), np.inf)
    t_exit = np.minimum(t_top, 40.0 / np.maximum(np.abs(x_cam), 1e-12))
    t_exit = np.minimum(t_exit, 40.0)
    np.testing.assert_allclose(out['exit_depth'].reshape(HW)[sky], t_exit[sky], rtol=1e-9)


def test_labels_near_depth_ignores_occluders():
    g, sem = _scene()
    sem2 = sem.copy()
    sem2[110, 95:105, 3:8] = CAR            # an occluder at x in [4, 4.4) in front of the box
    pix = pixel_grid(HW, 4)
    c2g = _forward_camera()
    # every pixel asks about the point at z-depth 10.1 (just inside the box face)
    depth = np.full(len(pix), 10.1)
    found = labels_near_depth(sem2, g, c2g, K, HW, pix, depth, 0.3)
    rendered = render_labels(sem2, g, c2g, K, HW, pix)
    u, v = (pix % HW[1]) + 0.5, (pix // HW[1]) + 0.5
    gy, gz = -(u - K[0, 2]) / K[0, 0] * 10.1, 1.0 - (v - K[1, 2]) / K[1, 1] * 10.1
    inside = (np.abs(gy) < 1.9) & (gz > 0.4) & (gz < 2.0)
    assert inside.sum() > 10
    assert np.all(found[inside] == CAR)                       # the box, although occluded
    assert np.all(rendered['depth'][inside] < 4.5)            # the renderer sees the occluder
    assert np.all(found[(gz > 3.0)] == -1)                    # free air above the box
