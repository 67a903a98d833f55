"""count_ray_traversals against OctoMap (pyoctomap) on one camera scan.

OctoMap's ``insertPointCloud`` (no max range, no discretisation, lazy evaluation off) marks the
``computeRayKeys`` voxels of every ray free and every end voxel occupied (occupied wins within one
scan). On a grid aligned with OctoMap's keys (voxel boundaries at multiples of the resolution)
that must be exactly "hits > 0" and "passes > 0 and no hit" of count_ray_traversals.
"""
import numpy as np

from shelfocc.core.grid import covering_grid
from shelfocc.core.raycast import count_ray_traversals
from tests._deps import require

pyoctomap = require('pyoctomap')

RES = 0.4


def camera_scan(h=150, w=600, seed=0):
    """One wide camera (``h * w`` rays) 1.5 m above a ground plane at z = 0.05, random walls
    2..25 m away per column; the origin and the ends are float32 values (as OctoMap stores them)."""
    rng = np.random.default_rng(seed)
    origin = np.array([0.3, 0.1, 1.5], dtype=np.float32).astype(np.float64)
    f = 0.5 * w / np.tan(np.radians(50))  # 100 degree horizontal field of view
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x_cam = np.stack([(u - w / 2) / f, (v - h / 2) / f, np.ones_like(u)], -1)  # z = 1 rays (OpenCV)
    yaw = np.radians(31.0)
    fwd, left = np.array([np.cos(yaw), np.sin(yaw), 0]), np.array([-np.sin(yaw), np.cos(yaw), 0])
    cam2grid = np.stack([-left, [0, 0, -1.0], fwd], 1)  # columns: camera x, y, z in the grid frame
    rays = x_cam @ cam2grid.T
    depth = np.where(rays[..., 2] < 0, (origin[2] - 0.05) / np.maximum(-rays[..., 2], 1e-9), np.inf)
    depth = np.minimum(depth, rng.uniform(2.0, 25.0, size=w)[None, :])
    ends = (origin + rays * depth[..., None]).reshape(-1, 3).astype(np.float32)
    return origin, ends


def octomap_state(tree, grid):
    """``(X, Y, Z) int8`` state of the tree's leaves over ``grid``: -1 unknown, 0 free, 1 occupied
    (pruned leaves are expanded to ``RES`` voxels)."""
    state = np.full(grid.shape, -1, dtype=np.int8)
    for leaf in tree.begin_leafs():
        size = leaf.getSize()
        lo = np.asarray(leaf.getCoordinate()) - size / 2
        i0 = np.round((lo - grid.lower) / RES).astype(int)
        n = int(round(size / RES))
        assert np.all(i0 >= 0) and np.all(i0 + n <= grid.shape), f'leaf {lo} outside the test grid'
        state[i0[0]:i0[0] + n, i0[1]:i0[1] + n, i0[2]:i0[2] + n] = 1 if tree.isNodeOccupied(leaf) else 0
    return state


def test_matches_octomap_insert_point_cloud():
    origin, ends = camera_scan()
    tree = pyoctomap.OcTree(RES)
    tree.insertPointCloud(ends.astype(np.float64), origin, max_range=-1.0, lazy_eval=False, discretize=False)
    # a key-aligned grid covering the scan, with a margin of one pruned node
    pts = np.concatenate([ends, origin[None]])
    grid = covering_grid(pts.min(0) - 2, pts.max(0) + 2, RES, anchor=(0.0, 0.0, 0.0))
    passes, hits = count_ray_traversals(origin[None], np.zeros(len(ends), np.int32), ends, grid)
    state = octomap_state(tree, grid)
    ours = np.full(grid.shape, -1, dtype=np.int8)
    ours[passes > 0] = 0
    ours[hits > 0] = 1
    assert (state == 1).sum() > 1000 and (state == 0).sum() > 10000
    np.testing.assert_array_equal(ours, state)
