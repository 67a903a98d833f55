"""The TSDF static fusion (core/raycast/tsdf.py) against a hand-made plane seen by noisy rays."""
import numpy as np

from shelfocc.core import fusion
from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast import count_ray_traversals
from shelfocc.core.raycast.tsdf import estimate_relative_noise, fuse_tsdf, tsdf_surface

VS = 0.4
WALL_X = 10.1  # the wall plane x = 10.1 (inside voxel x index (10.1 + 4) / 0.4 = 35)


def _wall_scene(seed=0, sigma_rel=0.02, n_cams=12, n_rays=4000, n_behind=300):
    """A wall x = WALL_X seen from cameras on the x = 0 plane; depth noise relative to range; plus
    points scattered 0.45 to 0.75 m behind the wall (inside the truncation, 3 to 5 voxels of
    noise beyond the 2 % depth noise), on rays of their own."""
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((-4.0, -8.0, -4.0, 16.0, 8.0, 4.0), VS)
    origins = np.stack([np.zeros(n_cams), rng.uniform(-3, 3, n_cams), rng.uniform(-1, 1, n_cams)], 1)
    ids = rng.integers(0, n_cams, n_rays).astype(np.int32)
    target = np.stack([np.full(n_rays, WALL_X), rng.uniform(-6, 6, n_rays), rng.uniform(-3, 3, n_rays)], 1)
    o = origins[ids]
    dirs = target - o
    length = np.linalg.norm(dirs, axis=1)
    u = dirs / length[:, None]
    cos = np.abs(u[:, 0])  # the wall's normal is x
    noisy = length * (1 + sigma_rel * rng.standard_normal(n_rays))
    ends = o + u * noisy[:, None]
    # points scattered behind the wall (noise the ray-count filter never sees passed)
    bid = rng.integers(0, n_cams, n_behind).astype(np.int32)
    btarget = np.stack([np.full(n_behind, WALL_X), rng.uniform(-5, 5, n_behind), rng.uniform(-2, 2, n_behind)], 1)
    bo = origins[bid]
    bu = (btarget - bo) / np.linalg.norm(btarget - bo, axis=1)[:, None]
    extra = rng.uniform(0.45, 0.75, n_behind) / np.abs(bu[:, 0])
    bends = bo + bu * (np.linalg.norm(btarget - bo, axis=1) + extra)[:, None]
    all_ends = np.concatenate([ends, bends]).astype(np.float32)
    all_ids = np.concatenate([ids, bid])
    all_cos = np.concatenate([cos, np.abs(bu[:, 0])]).astype(np.float32)
    behind = np.r_[np.zeros(n_rays, bool), np.ones(n_behind, bool)]
    return grid, origins, all_ids, all_ends, all_cos, behind


def test_tsdf_surface_on_the_plane_and_removes_points_behind():
    grid, origins, ids, ends, cos, behind = _wall_scene()
    fused = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.04, stats=True)
    # voxels of enough samples (the engine also needs conf_filter.min_points points in a voxel)
    surf = tsdf_surface(fused['weight'], fused['sdf']) & (fused['count'] >= 5)
    xs = np.nonzero(surf)[0]
    assert len(xs) > 300
    # the fused surface sits at the true plane within a voxel: x centres within VS of WALL_X
    # (but for a few voxels at the rim of the view, seen by few and oblique rays)
    centres = grid.lower[0] + (xs + 0.5) * VS
    assert np.mean(np.abs(centres - WALL_X) <= VS) > 0.97, np.unique(centres, return_counts=True)
    # and mostly one voxel thick: the wall's own voxel (x index 35)
    assert np.mean(xs == int((WALL_X - grid.lower[0]) // VS)) > 0.85
    flat = fusion.flat_voxel_index(ends, grid)
    kept = (flat >= 0) & surf.reshape(-1)[np.maximum(flat, 0)]
    assert kept[behind].mean() < 0.06           # the points behind the wall are removed
    assert kept[~behind].mean() > 0.6           # most wall points are kept
    # the paper's ray-count filter keeps the points behind (no other ray passes them)
    passes, hits = count_ray_traversals(origins, ids, ends, grid, band_abs=0.4, band_rel=0.04)
    keep_rc = fusion.confirmed_points(flat, np.zeros(len(ends), np.uint8), passes, hits, np.ones(17), 1)
    assert keep_rc[behind].mean() > 0.5


def test_tsdf_free_and_noise_estimate():
    grid, origins, ids, ends, cos, behind = _wall_scene(sigma_rel=0.03, n_behind=0, n_rays=20000)
    fused = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.15, stats=True)
    sigma, n = estimate_relative_noise(fused)
    assert n > 50
    assert 0.02 < sigma < 0.04, sigma
    # voxels well in front of the wall are free, none behind it is
    ix_wall = int((WALL_X - grid.lower[0]) // VS)
    assert fused['free'][ix_wall - 8].sum() > 0
    assert fused['free'][ix_wall + 8:].sum() == 0
    # a ray that only carves (is_hit False) gives no samples
    f2 = fuse_tsdf(origins, ids, ends, grid, is_hit=np.zeros(len(ends), bool), mu_abs=VS)
    assert f2['weight'].sum() == 0 and f2['count'].sum() == 0 and f2['free'].sum() > 0


def test_tsdf_surface_of_a_diagonal_plane_is_closed():
    # D = signed distance to the plane x + y = 0.3 (exact): every voxel the plane crosses is surface
    grid = VoxelGrid((-4.0, -4.0, -0.4, 4.0, 4.0, 0.4), VS)
    c = grid.lower + (np.indices(grid.shape).transpose(1, 2, 3, 0) + 0.5) * VS
    d = ((c[..., 0] + c[..., 1]) - 0.3) / np.sqrt(2)
    w = (np.abs(d) < 1.0).astype(np.float32)
    surf = tsdf_surface(w, (d * w).astype(np.float32))
    crosses = np.abs(d) <= VS / 2 * np.sqrt(2)
    inner = np.zeros(grid.shape, bool)
    inner[2:-2, 2:-2] = True
    assert np.array_equal(surf & inner, crosses & inner)


def test_tsdf_fields_do_not_depend_on_the_thread_count():
    """The fused fields are bit for bit the same on one thread and on several (the SDF samples are summed in
    fixed point, exactly, in any order), after a call on a bigger grid, and additive: the rays fused camera by
    camera sum to the whole (to the float32 rounding of each camera's field)."""
    from shelfocc.core.raycast.tsdf import SDF_QUANTUM
    grid, origins, ids, ends, cos, _behind = _wall_scene(n_rays=40000, n_behind=3000)
    # a bigger grid first: its per-part sums, kept between calls (threads.kept_zeros), serve the calls below
    big = VoxelGrid(tuple(grid.lower - 2.0) + tuple(grid.upper + 2.0), grid.voxel_size)
    fuse_tsdf(origins, ids, ends, big, cosines=cos, mu_abs=VS, mu_rel=0.04, num_threads=2)
    one = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.04, num_threads=1)
    for threads in (2, 3):
        many = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.04, num_threads=threads)
        for k in ('weight', 'sdf', 'count', 'free'):
            assert np.array_equal(one[k], many[k]), (threads, k)
    # the 12 cameras' rays fused one camera at a time in float64 give the same sums (a different grouping)
    ref = np.zeros(grid.shape)
    for c in range(len(origins)):
        sel = ids == c
        ref += fuse_tsdf(origins, ids[sel], ends[sel], grid, cosines=cos[sel], mu_abs=VS, mu_rel=0.04,
                         num_threads=1)['sdf'].astype(np.float64)
    tol = 1e-6 * np.abs(ref) + SDF_QUANTUM
    assert np.all(np.abs(one['sdf'] - ref) <= tol)
    assert one['count'].sum() > 100000


def test_tsdf_band_only_walk_gives_the_same_samples():
    """``free=False`` walks only the bands: the same samples as the whole walk (to the rounding of the shifted
    start), on any thread count, and no free observations."""
    grid, origins, ids, ends, cos, _behind = _wall_scene(n_rays=20000, n_behind=2000)
    whole = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.04)
    for threads in (1, 2):
        band = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.04, free=False,
                         num_threads=threads)
        assert band['free'].dtype == np.int32 and not band['free'].any() and whole['free'].sum() > 0
        assert band['count'].dtype == np.int32
        same = band['count'] == whole['count']
        assert same.mean() > 0.999 and band['count'].sum() > 10000
        np.testing.assert_array_equal(band['weight'], band['count'].astype(np.float32))
        np.testing.assert_allclose(band['sdf'][same], whole['sdf'][same], atol=1e-4 * band['count'].max())
