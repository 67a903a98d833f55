import glob
import os
import pickle

import numpy as np
import pytest

from shelfocc.core.geometry import check_intrinsics, check_rigid, project_points, scale_intrinsics, unproject_depth
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid, covering_grid


def _rot(yaw, pitch=0.0):
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return rz @ ry


def test_unproject_project_round_trip():
    k = np.array([[300., 0, 201.3], [0, 310., 111.7], [0, 0, 1]])
    c2w = np.eye(4)
    c2w[:3, :3] = _rot(0.7, 0.1)
    c2w[:3, 3] = [10, -3, 1.6]
    rng = np.random.default_rng(1)
    depth = rng.uniform(1, 50, (30, 40)).astype(np.float32)
    pts, pix = unproject_depth(depth, k, c2w, dtype=np.float64)
    uv, z = project_points(pts, k, np.linalg.inv(c2w))
    rows, cols = np.divmod(pix, 40)
    np.testing.assert_allclose(uv, np.stack([cols + 0.5, rows + 0.5], 1), atol=1e-6)
    np.testing.assert_allclose(z, depth.reshape(-1), rtol=1e-6)


def test_unproject_closed_form_principal_point():
    k = np.array([[100., 0, 1.5], [0, 100., 0.5], [0, 0, 1]])  # pixel (col 1, row 0) centre = principal pt
    depth = np.zeros((2, 4), np.float32)
    depth[0, 1] = 7.0
    cam2ego = np.array([[0, 0, 1, 1.5], [-1, 0, 0, 0], [0, -1, 0, 1.6], [0, 0, 0, 1.]])  # front cam
    pts, pix = unproject_depth(depth, k, cam2ego, dtype=np.float64)
    assert pix.tolist() == [1]
    np.testing.assert_allclose(pts[0], [8.5, 0, 1.6])  # 7 m straight ahead of a camera at x=1.5


def test_scale_intrinsics_matches_resized_projection():
    k = np.array([[1266.4, 0, 816.3], [0, 1266.4, 491.5], [0, 0, 1]])
    p = np.array([[3.0, -1.0, 20.0]])
    uv, _ = project_points(p, k, np.eye(4))
    uv2, _ = project_points(p, scale_intrinsics(k, 0.25, 0.25), np.eye(4))
    np.testing.assert_allclose(uv2, uv * 0.25)


def test_bad_matrices():
    with pytest.raises(ValueError, match='cam2ego'):
        check_rigid(np.diag([1, 1, -1, 1.]), 'cam2ego')
    with pytest.raises(ValueError, match='non-finite'):
        check_rigid(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match='singular'):
        check_intrinsics(np.zeros((3, 3)))


def test_grid_indexing():
    g = OCC3D_GRID
    assert g.shape == (200, 200, 16)
    idx, inside = g.points_to_indices(np.array([[-40, -40, -1], [39.99, 39.99, 5.39], [40, 0, 0], [0, 0, 0.]]))
    assert idx[0].tolist() == [0, 0, 0] and idx[1].tolist() == [199, 199, 15]
    assert inside.tolist() == [True, True, False, True]
    assert idx[3].tolist() == [100, 100, 2]  # the road (z ~ 0) sits at z index 2
    np.testing.assert_allclose(g.centers()[100, 100, 2], [0.2, 0.2, 0.0], atol=1e-9)
    with pytest.raises(ValueError):
        VoxelGrid((0, 0, 0, 1, 1, 1.1), 0.4)
    cg = covering_grid([0.1, -0.5, 0], [1.0, 0.5, 0.3], 0.4)
    assert cg.pc_range[:3] == (0.0, -0.8, 0.0) and cg.shape == (3, 4, 1)


def test_real_nuscenes_calibration_projects_lidar_into_images(realdata):
    """mmdet3d v2 info of scene-0061: LiDAR points moved LiDAR->ego->cam land in the images."""
    root = os.path.join(realdata, 'mmdetection3d', 'demo', 'data', 'nuscenes')
    info = pickle.load(open(glob.glob(os.path.join(root, '*.pkl'))[0], 'rb'))['data_list'][0]
    scan = np.fromfile(glob.glob(os.path.join(root, '*LIDAR_TOP*.bin'))[0], np.float32).reshape(-1, 5)[:, :3]
    lidar2ego = np.asarray(info['lidar_points']['lidar2ego'])
    ego = scan @ lidar2ego[:3, :3].T + lidar2ego[:3, 3]
    assert abs(np.median(ego[np.abs(ego[:, 0]) < 10][:, 2])) < 0.6  # ground near ego z = 0
    total = 0
    for cam, ci in info['images'].items():
        cam2ego = check_rigid(ci['cam2ego'])
        k = check_intrinsics(ci['cam2img'])
        uv, z = project_points(ego, k, np.linalg.inv(cam2ego))
        front = z > 1
        inside = front & (uv[:, 0] >= 0) & (uv[:, 0] < 1600) & (uv[:, 1] >= 0) & (uv[:, 1] < 900)
        assert inside.sum() > 1000, cam
        total += inside.sum()
        # unprojecting those pixels at their z-depth with the real K returns the points to within
        # the half-pixel quantisation of the pixel centre
        sel = np.flatnonzero(inside)
        r, c = np.floor(uv[sel, 1]).astype(int), np.floor(uv[sel, 0]).astype(int)
        _, first = np.unique(r * 1600 + c, return_index=True)
        sel, r, c = sel[first], r[first], c[first]
        depth = np.zeros((900, 1600), np.float32)
        depth[r, c] = z[sel]
        pts, pix = unproject_depth(depth, k, cam2ego, dtype=np.float64)
        order = np.argsort(r * 1600 + c)
        err = np.linalg.norm(pts - ego[sel][order], axis=1)
        assert np.all(err <= z[sel][order] * 0.71 / k[0, 0] + 1e-4)
    assert total > 20000


def test_closed_form_inverses():
    m = np.eye(4)
    m[:3, :3] = _rot(1.1, -0.3)
    m[:3, 3] = [3, -2, 0.5]
    from shelfocc.core.geometry import invert_intrinsics, invert_rigid
    np.testing.assert_allclose(invert_rigid(m) @ m, np.eye(4), atol=1e-12)
    k = np.array([[1266.4, 0.7, 816.3], [0, 1260.1, 491.5], [0, 0, 1]])
    np.testing.assert_allclose(invert_intrinsics(k) @ k, np.eye(3), atol=1e-12)


def test_cam2grid_hand_computed():
    """Keyframe ego at global (10, 0, 0) facing global +y; cameras exposed 1 m further on, or turned."""
    from shelfocc.core.geometry import cam2grid
    e2g = np.array([[0, -1, 0, 10], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.]])       # yaw 90 deg
    cam2ego = np.array([[0, 0, 1, 1.5], [-1, 0, 0, 0], [0, -1, 0, 1.6], [0, 0, 0, 1.]])  # front camera
    moved = e2g.copy()
    moved[1, 3] = 1.0                       # 1 m along global +y = 1 m forward along the ego x axis
    turned = np.array([[-1, 0, 0, 10], [0, -1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.]])  # yaw 180 deg
    # camera-time ego moved 1 m forward: the camera sits 1 m further along the keyframe's x
    expect_moved = np.array([[0, 0, 1, 2.5], [-1, 0, 0, 0], [0, -1, 0, 1.6], [0, 0, 0, 1.]])
    # camera-time ego turned 90 deg left: camera x (ego -y) -> keyframe +x, camera z (ego +x) ->
    # keyframe +y, the mount (1.5, 0, 1.6) -> (0, 1.5, 1.6)
    expect_turned = np.array([[1, 0, 0, 0], [0, 0, 1, 1.5], [0, -1, 0, 1.6], [0, 0, 0, 1.]])
    for rigid in (True, False):
        got = cam2grid(e2g, np.stack([moved, turned]), np.stack([cam2ego, cam2ego]), rigid=rigid)
        assert got.shape == (2, 4, 4) and got.dtype == np.float64
        np.testing.assert_allclose(got[0], expect_moved, atol=1e-12)
        np.testing.assert_allclose(got[1], expect_turned, atol=1e-12)
    # one camera: (4, 4) in, (4, 4) out; the keyframe's own pose gives cam2ego back
    np.testing.assert_allclose(cam2grid(e2g, e2g, cam2ego), cam2ego, atol=1e-12)
    # no camera pose: cam2ego itself, exactly, as a copy
    same = cam2grid(e2g, None, cam2ego[None])
    assert same.shape == (1, 4, 4) and np.array_equal(same[0], cam2ego)
    same[0, 0, 0] = 5.0
    assert cam2ego[0, 0] == 0.0


def test_cam2grid_checks_shapes():
    from shelfocc.core.geometry import cam2grid
    eye = np.eye(4)
    with pytest.raises(ValueError, match='ego2global'):
        cam2grid(np.eye(3), eye, eye)
    with pytest.raises(ValueError, match='cam2ego'):
        cam2grid(eye, None, np.eye(3))
    with pytest.raises(ValueError, match='cam_ego2global'):
        cam2grid(eye, np.stack([eye, eye]), np.stack([eye, eye, eye]))
