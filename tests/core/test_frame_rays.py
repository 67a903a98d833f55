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
