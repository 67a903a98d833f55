"""frame_ray_keep: a frame's rays against its dynamic points, on hand-made rays along +x."""
import numpy as np
import pytest

from shelfocc.core.frame_rays import frame_ray_keep
from shelfocc.core.grid import VoxelGrid

GRID = VoxelGrid((0.0, -2.0, -2.0, 24.0, 2.0, 2.0), 0.4)  # 60 x 10 x 10; voxel y index 5 spans y 0.0 .. 0.4


def scene():
    """An object's border voxel (25, 5, 5), which its points fill only at y < 0.1 (the lowest of 4 sub-cell rows),
    one flying point at x = 5.05 in the row y 0.3 .. 0.4, and a point no ray comes near. One ray ends on the
    object; three rays at y = 0.35 skim the object's voxel (in the row its points leave empty) and go through
    the flying point's sub-cell to a background wall at x = 20.05; one ray ends on the flying point."""
    obj = np.array([[10.05, 0.02 + 0.02 * i, 0.05] for i in range(3)], np.float32)
    flying = np.array([[5.05, 0.35, 0.05]], np.float32)
    alone = np.array([[22.05, -1.5, -1.5]], np.float32)
    points = np.concatenate([obj, flying, alone])
    origins = np.array([[0.0, 0.05, 0.05], [0.0, 0.35, 0.05]])
    ends = np.array([[10.05, 0.05, 0.05]] + [[20.05, 0.35, 0.05]] * 3 + [[5.05, 0.35, 0.05]], np.float32)
    ids = np.array([0, 1, 1, 1, 1], np.int32)
    idx, ok = GRID.points_to_indices(points)
    assert ok.all() and idx[:3].tolist() == [[25, 5, 5]] * 3 and idx[3].tolist() == [12, 5, 5]
    return points, GRID.flat_index(idx).astype(np.int64), origins, ids, ends


def test_subvoxel_test_keeps_the_skimmed_border_and_drops_the_flying_point():
    points, flat, origins, ids, ends = scene()
    keep, observed = frame_ray_keep(points, flat, origins, ids, ends, GRID, pass_ratio=1.0, sub_div=4)
    assert keep.tolist() == [True, True, True, False, True]
    assert observed[25, 5, 5] and observed[12, 5, 5] and not observed[55, 1, 1]


def test_voxel_level_test_drops_the_border_too():
    points, flat, origins, ids, ends = scene()
    keep, _ = frame_ray_keep(points, flat, origins, ids, ends, GRID, pass_ratio=1.0)
    assert keep.tolist() == [False, False, False, False, True]   # 3 passes against 1 hit in the border voxel
    keep, _ = frame_ray_keep(points, flat, origins, ids, ends, GRID, pass_ratio=3.0)
    # ratio 3 (0.1.0's): the border stays (3 passes <= 3 x 1 hit); the flying point's voxel is also passed, at the
    # voxel level, by the ray to the object: 4 passes > 3
    assert keep.tolist() == [True, True, True, False, True]


def test_points_outside_the_grid_are_dropped_and_shapes_checked():
    points, flat, origins, ids, ends = scene()
    flat = flat.copy()
    flat[4] = -1
    keep, _ = frame_ray_keep(points, flat, origins, ids, ends, GRID, sub_div=4)
    assert not keep[4]
    with pytest.raises(ValueError, match='flat'):
        frame_ray_keep(points, flat[:3], origins, ids, ends, GRID)


def _camera(rng, grid):
    """A pinhole camera inside ``grid`` looking horizontally along a random yaw: ``(cam2grid, cam2img, hw)``."""
    yaw = rng.uniform(-np.pi, np.pi)
    fwd, left = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    c2g = np.eye(4)
    c2g[:3, 0], c2g[:3, 1], c2g[:3, 2] = -left, [0, 0, -1.0], fwd  # OpenCV axes
    c2g[:3, 3] = rng.uniform(grid.lower + [4, 2, 0.5], grid.upper - [4, 2, 0.5])
    h, w = 60, 100
    k = np.array([[50.0, 0, w / 2], [0, 50.0, h / 2], [0, 0, 1]])
    return c2g, k, (h, w)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_rays_left_out_change_no_decision(seed):
    # several cameras, every pixel's ray to a random depth; dynamic points on some of the rays' ends (surfaces),
    # flying in free space, and next to a camera (a voxel across its image plane): the rays rays_near_voxels
    # leaves out walk through none of the points' voxels, so the decisions stay the same
    from shelfocc.core.frame_rays import rays_near_voxels
    from shelfocc.core.fusion import flat_voxel_index
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((0.0, -8.0, -2.0, 40.0, 8.0, 4.4), 0.4)
    cams, origins, ends, ids = [], [], [], []
    for c in range(3):
        c2g, k, (h, w) = _camera(rng, grid)
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        rays = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3) @ np.linalg.inv(k).T
        d = rng.uniform(1.0, 30.0, len(rays))[:, None]
        ends.append(((rays * d) @ c2g[:3, :3].T + c2g[:3, 3]).astype(np.float32))
        ids.append(np.full(len(rays), c, np.int32))
        origins.append(c2g[:3, 3])
        cams.append((np.linalg.inv(c2g), k, (h, w)))
    ends, ids, origins = np.concatenate(ends), np.concatenate(ids), np.array(origins)
    pts = np.concatenate([ends[rng.choice(len(ends), 300, replace=False)],
                          rng.uniform(grid.lower, grid.upper, (200, 3)).astype(np.float32),
                          (origins[1] + [0.05, 0.05, 0.05])[None].astype(np.float32)])
    flat = flat_voxel_index(pts, grid).astype(np.int64)
    near = rays_near_voxels(np.unique(flat[flat >= 0]), grid, cams, ids, ends)
    assert near[ids == 1].all()            # a point next to camera 1: all its rays are walked
    assert 0.05 < near[ids != 1].mean() < 0.9
    for sub_div in (0, 4):
        a, _ = frame_ray_keep(pts, flat, origins, ids, ends, grid, pass_ratio=1.0, sub_div=sub_div)
        b, _ = frame_ray_keep(pts, flat, origins, ids, ends, grid, pass_ratio=1.0, sub_div=sub_div, cams=cams)
        np.testing.assert_array_equal(a, b)
        assert 0 < a.sum() < len(a)
