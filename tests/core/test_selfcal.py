"""Depth self-calibration (core/selfcal.py) against a hand-made wall seen by rays of known scale errors."""
import numpy as np
import pytest

from shelfocc.core.grid import VoxelGrid
from shelfocc.core.raycast.tsdf import fuse_tsdf
from shelfocc.core.selfcal import ViewMedians, ray_ranges_and_sides, rescaled_ends, surface_offsets, view_scales

VS = 0.4
WALL_X = 10.13


def _wall_rays(factors, n_rays=30000, seed=0):
    """Rays from cameras on the x = 0 plane to the wall x = WALL_X; camera i's depths are scaled by
    ``factors[i]`` (closed form, independent of the engine)."""
    rng = np.random.default_rng(seed)
    n = len(factors)
    origins = np.stack([np.zeros(n), np.linspace(-3, 3, n), rng.uniform(-1, 1, n)], 1)
    ids = rng.integers(0, n, n_rays)
    target = np.stack([np.full(n_rays, WALL_X), rng.uniform(-6, 6, n_rays), rng.uniform(-3, 3, n_rays)], 1)
    o = origins[ids]
    ends = o + (target - o) * np.asarray(factors)[ids, None]
    u = (target - o) / np.linalg.norm(target - o, axis=1)[:, None]
    return origins, ids, ends.astype(np.float32), np.abs(u[:, 0]).astype(np.float32)


def test_view_scales_median_support_and_clip():
    q = np.array([0.01, 0.02, 0.03, np.nan, 0.5, 0.5, -0.4, -0.4, -0.4, 0.1])
    v = np.array([0, 0, 0, 0, 1, 1, 2, 2, 2, 3])
    f, used = view_scales(q, v, 5, min_rays=2, max_dev=0.25)
    assert used.tolist() == [3, 2, 3, 1, 0]
    assert f[0] == pytest.approx(1.02)     # the median of the known offsets (the NaN is not one)
    assert f[1] == pytest.approx(1.25)     # 1.5 clipped
    assert f[2] == pytest.approx(0.75)     # 0.6 clipped
    assert f[3] == 1.0 and f[4] == 1.0     # too few rays: no estimate
    with pytest.raises(ValueError):
        view_scales(q, v[:-1], 5)


def test_offsets_vanish_on_a_consistent_wall_and_measure_a_scaled_camera():
    grid = VoxelGrid((-4.0, -8.0, -4.0, 16.0, 8.0, 4.0), VS)
    mu_rel = 0.15
    origins, ids, ends, cos = _wall_rays(np.ones(8))
    fused = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=mu_rel, free=False)
    q = surface_offsets(fused, grid, origins, ids, ends, cos, mu_abs=VS, mu_rel=mu_rel)
    known = np.isfinite(q)
    assert known.mean() > 0.9
    # the wall sits anywhere inside its voxels: the trilinear field puts every end point on it
    assert np.abs(np.median(q[known])) < 2e-3 and np.percentile(np.abs(q[known]), 90) < 0.01

    # camera 0 measures 6 % short: its end points lie in front of the consensus of the other seven
    factors = np.ones(8)
    factors[0] = 0.94
    origins, ids, ends, cos = _wall_rays(factors)
    fused = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=mu_rel, free=False)
    q = surface_offsets(fused, grid, origins, ids, ends, cos, mu_abs=VS, mu_rel=mu_rel)
    f, _ = view_scales(q, ids, 8, min_rays=100)
    # its factor points the right way, most of the way (its own eighth of the samples pulls it to 1)
    assert 1.03 < f[0] < 1 / 0.94 + 0.005, f
    assert np.all(np.abs(f[1:] - 1) < 0.015), f
    # iterating (re-fusing the corrected depths) converges on the true factor 1 / 0.94
    total = f.copy()
    for _ in range(6):
        e = (origins[ids] + (ends - origins[ids]) * total[ids, None]).astype(np.float32)
        fused = fuse_tsdf(origins, ids, e, grid, cosines=cos, mu_abs=VS, mu_rel=mu_rel, free=False)
        q = surface_offsets(fused, grid, origins, ids, e, cos, mu_abs=VS, mu_rel=mu_rel)
        total *= view_scales(q, ids, 8, min_rays=100)[0]
    assert total[0] * 0.94 == pytest.approx(1.0, abs=0.01), total


def test_offsets_unknown_outside_saturated_or_grazing():
    grid = VoxelGrid((-4.0, -8.0, -4.0, 16.0, 8.0, 4.0), VS)
    origins, ids, ends, cos = _wall_rays(np.ones(4), n_rays=5000)
    fused = fuse_tsdf(origins, ids, ends, grid, cosines=cos, mu_abs=VS, mu_rel=0.15, free=False)
    probe = np.array([[WALL_X, 0.0, 0.0], [WALL_X, 0.0, 0.0], [WALL_X - 5.0, 0.0, 0.0], [40.0, 0.0, 0.0]],
                     np.float32)
    c = np.array([1.0, 0.2, 1.0, 1.0], np.float32)
    q = surface_offsets(fused, grid, origins, np.zeros(4, np.int64), probe, c, mu_abs=VS, mu_rel=0.15)
    assert np.isfinite(q[0]) and abs(q[0]) < 0.01
    assert np.isnan(q[1])      # too grazing (min_cos 0.5)
    assert np.isnan(q[2])      # 5 m in front of the wall: no samples there
    assert np.isnan(q[3])      # outside the grid


def test_field_at_reproduces_a_linear_field():
    """Trilinear interpolation is exact on a linear field; unsampled centres and points beyond the
    outermost centres give NaN."""
    from shelfocc.core.selfcal import field_at
    grid = VoxelGrid((-1.0, 0.0, -0.5, 2.2, 2.4, 1.1), 0.4)       # 8 x 6 x 4
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing='ij'), -1)
    centres = grid.lower + (idx + 0.5) * grid.voxel_size
    lin = centres @ np.array([0.3, -0.7, 1.1]) + 0.25
    fused = dict(weight=np.full(grid.shape, 2.0), sdf=2.0 * lin, count=np.full(grid.shape, 3, np.int32))
    rng = np.random.default_rng(0)
    lo, hi = grid.lower + 0.5 * grid.voxel_size, grid.upper - 0.5 * grid.voxel_size
    pts = rng.uniform(lo, hi - 1e-6, (500, 3))
    np.testing.assert_allclose(field_at(fused, grid, pts), pts @ np.array([0.3, -0.7, 1.1]) + 0.25, atol=1e-5)
    out = np.array([[grid.lower[0] + 0.1, 1.0, 0.3], [1.0, 1.0, grid.upper[2] - 0.05]])
    assert np.isnan(field_at(fused, grid, out)).all()
    fused['count'][3, 2, 1] = 0
    near = centres[3, 2, 1] + np.array([0.05, 0.05, 0.05])
    assert np.isnan(field_at(fused, grid, near[None]))[0]
    assert np.isfinite(field_at(fused, grid, near[None], min_samples=0))[0]


def test_mean_field_is_read_like_the_fused_dict():
    """The readers give the same values from a field formed once (mean_field) as from the fused dict; the
    mean is sdf / weight, 0 without samples."""
    from shelfocc.core.selfcal import field_at, mean_field
    grid = VoxelGrid((-1.0, 0.0, -0.5, 2.2, 2.4, 1.1), 0.4)
    rng = np.random.default_rng(2)
    weight = rng.integers(0, 4, grid.shape).astype(np.float32)
    fused = dict(weight=weight, sdf=(weight * rng.uniform(-0.3, 0.3, grid.shape)).astype(np.float32),
                 count=weight.astype(np.int32))
    field = mean_field(fused, grid)
    has = weight.reshape(-1) > 0
    np.testing.assert_array_equal(field[0][~has], 0)
    np.testing.assert_allclose(field[0][has], (fused['sdf'] / np.where(weight > 0, weight, 1)).reshape(-1)[has],
                               rtol=1e-6)
    pts = rng.uniform(grid.lower, grid.upper, (400, 3)).astype(np.float32)
    at = field_at(field, grid, pts)
    np.testing.assert_array_equal(at, field_at(fused, grid, pts))
    origins = np.array([[0.5, -3.0, 0.3]])
    ids = np.zeros(400, np.int32)
    cos = np.ones(400, np.float32)
    kw = dict(mu_abs=VS, mu_rel=0.15, min_samples=1, saturation=10.0)  # offsets wherever the field is known
    q = surface_offsets(field, grid, origins, ids, pts, cos, **kw)
    np.testing.assert_array_equal(q, surface_offsets(fused, grid, origins, ids, pts, cos, **kw))
    assert np.isfinite(at).sum() > 20 and np.isfinite(q).sum() > 20   # the comparisons are not of NaNs alone
    with pytest.raises(ValueError, match='mean field'):
        field_at((field[0][:-1], field[1]), grid, pts)


@pytest.mark.parametrize('order', ['sorted', 'shuffled'])
def test_view_medians_match_per_view_numpy(order):
    """Per-view medians (NaN ignored) against a loop over the views; ids sorted (the engine's rays) or not."""
    rng = np.random.default_rng(5)
    ids = np.sort(rng.integers(0, 7, 5000)) if order == 'sorted' else rng.integers(0, 7, 5000)
    ids[ids == 3] = 4                                  # a view without values
    values = rng.normal(size=5000).astype(np.float32)
    values[rng.random(5000) < 0.2] = np.nan
    med, n = ViewMedians(ids, 7)(values)
    for v in range(7):
        vals = values[ids == v][np.isfinite(values[ids == v])].astype(np.float64)
        assert n[v] == len(vals)
        assert (np.isnan(med[v]) and not len(vals)) or med[v] == np.median(vals)


def test_rescaled_ends_are_numpy_bit_for_bit():
    rng = np.random.default_rng(6)
    origins = rng.uniform(-50, 50, (5, 3)).astype(np.float32)
    ids = rng.integers(0, 5, 1000).astype(np.int32)
    ends = rng.uniform(-80, 80, (1000, 3)).astype(np.float32)
    f = rng.uniform(0.9, 1.1, 5).astype(np.float32)
    idx = rng.choice(1000, 300, replace=False)
    o = origins[ids[idx]]
    ref = o + f[ids[idx], None] * (ends[idx] - o)
    out = rescaled_ends(origins, ids, ends, idx, f)
    assert out.dtype == np.float32 and np.array_equal(out.view(np.uint32), ref.view(np.uint32))
    with pytest.raises(ValueError, match='float32'):
        rescaled_ends(origins.astype(np.float64), ids, ends, idx, f)


def test_ray_ranges_and_sides_match_numpy_bit_for_bit():
    rng = np.random.default_rng(3)
    origins = rng.normal(0, 20, (7, 3)).astype(np.float32)
    ends = (rng.normal(0, 30, (5000, 3)) + 40).astype(np.float32)
    ids = rng.integers(0, 7, 5000).astype(np.int32)
    x_axis = rng.normal(0, 1, (7, 3)).astype(np.float32)
    idx = np.flatnonzero(rng.random(5000) < 0.4).astype(np.int32)
    rngs, right = ray_ranges_and_sides(origins, ids, ends, idx, x_axis)
    vec = ends[idx] - origins[ids[idx]]
    assert rngs.dtype == np.float32 and np.array_equal(rngs, np.linalg.norm(vec, axis=1))
    assert np.array_equal(right, np.einsum('ij,ij->i', vec, x_axis[ids[idx]]) > 0)
    # a ray along the camera's x axis is right of the optical axis, one against it left
    o = np.zeros((1, 3), np.float32)
    e = np.array([[3.0, 0, 4.0], [-3.0, 0, 4.0]], np.float32)
    r, s = ray_ranges_and_sides(o, np.zeros(2, np.int32), e, np.arange(2), np.array([[1.0, 0, 0]], np.float32))
    assert np.allclose(r, 5.0) and s.tolist() == [True, False]
    with pytest.raises(ValueError, match='x_axis'):
        ray_ranges_and_sides(o, np.zeros(2, np.int32), e, np.arange(2), np.ones((2, 3), np.float32))
