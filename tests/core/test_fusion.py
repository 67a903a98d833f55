import numpy as np
import pytest

from shelfocc.core import fusion
from shelfocc.core.classes import CLASS_TO_ID, NUM_SEMANTIC
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid


def test_depth_edge_mask_on_a_step():
    d = np.full((6, 8), 10.0, np.float32)
    d[:, 4:] = 20.0
    d[0, 0] = 0  # invalid pixel: its valid neighbours see an edge
    m = fusion.depth_edge_mask(d, 0.1)
    assert m[:, 3].all() and m[:, 4].all()          # both sides of the step
    assert not m[2:, :3].any() and not m[:, 5:].any()
    assert m[0, 1] and m[1, 0] and not m[0, 0]       # next to the hole; the hole itself is not valid


def _edge_reference(d, thr, side, radius):
    """Per-pixel loop over the (2 radius + 1)^2 window (replicated borders)."""
    h, w = d.shape
    valid = np.isfinite(d) & (d > 0)
    out = np.zeros((h, w), bool)
    for r in range(h):
        for c in range(w):
            if not valid[r, c]:
                continue
            worst = 0.0
            for rr in range(r - radius, r + radius + 1):
                for cc in range(c - radius, c + radius + 1):
                    q = d[min(max(rr, 0), h - 1), min(max(cc, 0), w - 1)]
                    if not (np.isfinite(q) and q > 0):
                        worst = np.inf if side == 'both' else worst
                    elif side == 'both':
                        worst = max(worst, abs(q - d[r, c]) / d[r, c])
                    else:
                        worst = max(worst, (d[r, c] - q) / d[r, c])
            out[r, c] = worst > thr
    return out


@pytest.mark.parametrize('side,radius', [('both', 1), ('both', 2), ('far', 1), ('far', 2)])
def test_depth_edge_mask_matches_reference(side, radius):
    rng = np.random.default_rng(radius)
    d = rng.uniform(5, 30, (9, 11)).astype(np.float32)
    d[rng.random((9, 11)) < 0.1] = 0
    d[2, 3] = np.nan
    np.testing.assert_array_equal(fusion.depth_edge_mask(d, 0.2, side, radius), _edge_reference(d, 0.2, side, radius))


def test_spikes_are_isolated_near_pixels():
    d = np.full((7, 7), 20.0, np.float32)
    d[3, 3] = 10.0                                   # a lone near pixel (a mixed pixel in the model)
    d[1:3, 0:2] = 12.0                               # a 2x2 near patch: a surface, not a spike
    far = fusion.depth_edge_mask(d, 0.1, 'far')
    spiky = fusion.depth_edge_mask(d, 0.1, 'far', spikes=True)
    assert not far[3, 3] and spiky[3, 3]
    assert not spiky[1:3, 0:2].any()
    assert np.array_equal(spiky & ~far, np.eye(7, dtype=bool) & (np.arange(7) == 3)[:, None])


def test_far_side_edges_keep_the_occluder():
    d = np.full((6, 8), 20.0, np.float32)
    d[:, :4] = 10.0                                  # the occluder on the left
    d[0, 7] = 0                                      # a hole (sky) beside the background
    m = fusion.depth_edge_mask(d, 0.1, 'far')
    assert m[:, 4].all() and not m[:, :4].any()      # the occluded side goes, the silhouette stays
    assert not m[:, 5:].any()                        # the hole is no discontinuity for 'far'
    m2 = fusion.depth_edge_mask(d, 0.1, 'far', radius=2)
    assert m2[:, 4:6].all() and not m2[:, 6:].any()
    with pytest.raises(ValueError, match='side'):
        fusion.depth_edge_mask(d, 0.1, 'near')


def test_label_border_mask():
    car, road = CLASS_TO_ID['car'], CLASS_TO_ID['driveable_surface']
    sem = np.full((9, 9), road, np.uint8)
    sem[2:7, 2:7] = car
    lut = np.zeros(256, bool)
    lut[car] = True
    m = fusion.label_border_mask(sem, lut, 1)
    expect = np.zeros((9, 9), bool)
    expect[2:7, 2:7] = True
    expect[3:6, 3:6] = False                      # ring of width 1 inside the car
    assert np.array_equal(m, expect)
    assert not fusion.label_border_mask(sem, lut, 0).any()


def _grazing_reference(d, k, thickness, max_rel):
    """Plain-numpy reference: central-difference normals of the unprojected map."""
    h, w = d.shape
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    p = (np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(k).T) * d[..., None]
    out = np.zeros((h, w))
    for r in range(1, h - 1):
        for c in range(1, w - 1):
            du, dv, q = p[r, c + 1] - p[r, c - 1], p[r + 1, c] - p[r - 1, c], p[r, c]
            rng = np.linalg.norm(q)
            if min(d[r, c], d[r, c + 1], d[r, c - 1], d[r + 1, c], d[r - 1, c]) <= 0:
                continue
            if max(np.linalg.norm(du), np.linalg.norm(dv)) >= 0.25 * rng:
                continue
            n = np.cross(du, dv)
            cos = abs(n @ q) / (np.linalg.norm(n) * rng)
            out[r, c] = min(thickness / cos, max_rel * rng)
    return out


def test_grazing_band_closed_form_ground_plane():
    # camera 1.6 m above a flat ground, looking horizontally (OpenCV: y down)
    k = np.array([[100.0, 0, 40], [0, 100.0, 20], [0, 0, 1]])
    h, w = 40, 80
    v = np.arange(h) + 0.5
    depth = np.zeros((h, w), np.float32)
    below = v > 20
    depth[below] = (1.6 * 100.0 / (v[below] - 20))[:, None]   # z-depth of the ground row
    band = fusion.grazing_band(depth, k, 0.4, 0.25)
    u = np.arange(w) + 0.5
    for r in range(30, h - 1):  # rows nearer the horizon fail the continuity test by design
        for c in (10, 40, 70):
            ray = np.array([(u[c] - 40) / 100, (v[r] - 20) / 100, 1.0]) * depth[r, c]
            rng = np.linalg.norm(ray)
            cos = 1.6 / rng                      # normal is vertical: cos = height / range
            assert band[r, c] == pytest.approx(min(0.4 / cos, 0.25 * rng), rel=2e-3)
    rng_ = np.random.default_rng(0)
    noisy = depth * rng_.uniform(0.97, 1.03, depth.shape).astype(np.float32)
    noisy[rng_.random(depth.shape) < 0.1] = 0
    np.testing.assert_allclose(fusion.grazing_band(noisy, k, 0.4, 0.25),
                               _grazing_reference(noisy.astype(np.float64), k, 0.4, 0.25), rtol=1e-5, atol=1e-6)


def test_grazing_bands_several_pairs_match_brute_force():
    # one pass over the normals for several (thickness, cap) pairs, each the brute-force band
    rng = np.random.default_rng(5)
    k = np.array([[60.0, 0, 31], [0, 60.0, 17], [0, 0, 1]])
    depth = 8.0 + np.cumsum(rng.normal(0, 0.2, (36, 64)), axis=1)
    depth[rng.random(depth.shape) < 0.08] = 0
    depth[3, 5] = -1.0
    pairs = [(0.4, 0.25), (1.0, 1e9), (0.2, 0.05)]
    out = fusion.grazing_bands(depth, k, pairs)
    assert out.shape == (3,) + depth.shape and out.dtype == np.float32
    for q, (t, m) in enumerate(pairs):
        np.testing.assert_allclose(out[q], _grazing_reference(depth, k, t, m), rtol=1e-5, atol=1e-6)
    assert fusion.grazing_bands(depth, k, []).shape == (0,) + depth.shape


def test_bin_points_and_batch_match_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-50, 60, (20000, 3)).astype(np.float32)
    pts[:, 2] = rng.uniform(-2, 7, 20000)
    lab = rng.integers(0, NUM_SEMANTIC, 20000).astype(np.uint8)
    mats = []
    for yaw, t in [(0.0, [0, 0, 0]), (0.7, [-8, 3, 0.2]), (-2.0, [30, -1, -0.3])]:
        m = np.eye(4)
        m[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        m[:3, 3] = t
        mats.append(m)
    batch = fusion.bin_points_batch(fusion.TiledPoints(pts, lab, tile=3.2), np.stack(mats), OCC3D_GRID)
    for m, hist in zip(mats, batch):
        q = pts.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        idx = np.floor((q - OCC3D_GRID.lower) / 0.4).astype(int)
        ok = np.all((idx >= 0) & (idx < [200, 200, 16]), 1)
        ref = np.zeros((200 * 200 * 16, NUM_SEMANTIC), int)
        np.add.at(ref, (np.ravel_multi_index(idx[ok].T, (200, 200, 16)), lab[ok]), 1)
        assert np.array_equal(hist, ref)
        assert np.array_equal(fusion.bin_points(pts, lab, m, OCC3D_GRID), ref)
    buf = np.full((4, OCC3D_GRID.num_voxels, NUM_SEMANTIC), 7, np.int32)  # a dirty buffer, one frame too many
    into = fusion.bin_points_batch(fusion.TiledPoints(pts, lab, tile=3.2), np.stack(mats), OCC3D_GRID, out=buf)
    assert np.shares_memory(into, buf) and np.array_equal(into, batch) and (buf[3] == 7).all()
    with pytest.raises(ValueError, match='out must be'):
        fusion.bin_points_batch(fusion.TiledPoints(pts, lab, tile=3.2), np.stack(mats), OCC3D_GRID, out=buf[:2])


def test_flat_voxel_index_matches_grid_rule():
    g = VoxelGrid((-2, -2, -1, 2, 2, 1), 0.5)
    pts = np.array([[-2, -2, -1], [1.999, 1.999, 0.999], [2, 0, 0], [0, 0, 0], [-2.001, 0, 0]], np.float32)
    idx, inside = g.points_to_indices(pts)
    flat = fusion.flat_voxel_index(pts, g)
    assert np.array_equal(flat >= 0, inside)
    assert np.array_equal(flat[inside], g.flat_index(idx[inside]))


def test_confirmed_and_dense():
    passes = np.array([0, 3, 3, 5, 0])
    hits = np.array([0, 3, 2, 5, 1])
    assert fusion.confirmed_voxels(passes, hits).tolist() == [False, True, False, True, True]
    assert fusion.dense_voxel_mask(np.array([0, 0, 0, 2, 2, 4]), 5, 2).tolist() == [True, False, True, False, False]


def test_confirmed_points_matches_numpy_rule():
    rng = np.random.default_rng(7)
    nv = 50
    passes = rng.integers(0, 6, nv).astype(np.int32)
    hits = rng.integers(0, 4, nv).astype(np.int32)
    flat = rng.integers(-1, nv, 3000)
    labels = rng.integers(0, NUM_SEMANTIC, 3000).astype(np.uint8)
    ratio = rng.uniform(0.5, 3, NUM_SEMANTIC)
    keep = fusion.confirmed_points(flat, labels, passes, hits, ratio, 4)
    f = np.where(flat < 0, 0, flat)
    ref = (flat >= 0) & (hits[f] > 0) & (passes[f] <= ratio[labels] * hits[f])
    counts = np.bincount(f[ref], minlength=nv)
    ref &= counts[f] >= 4
    assert np.array_equal(keep, ref) and 0 < keep.sum() < len(keep)


def test_confirmed_points_per_class_floor_by_hand():
    # voxel 0: 2 road points (class 11) and 1 manmade point (15), voxel 1: 3 manmade points, voxel 2: 1 road point;
    # no passes; floors: road 2, every other class 4. A voxel's count is of its kept points of every class.
    flat = np.array([0, 0, 0, 1, 1, 1, 2])
    labels = np.array([11, 11, 15, 15, 15, 15, 11], np.uint8)
    hits = np.array([3, 3, 1], np.int32)
    floor = np.full(NUM_SEMANTIC, 4)
    floor[11] = 2
    keep = fusion.confirmed_points(flat, labels, np.zeros(3, np.int32), hits, np.ones(NUM_SEMANTIC), floor)
    assert keep.tolist() == [True, True, False, False, False, False, False]
    # one floor for every class is the scalar rule
    same = fusion.confirmed_points(flat, labels, np.zeros(3, np.int32), hits, np.ones(NUM_SEMANTIC),
                                   np.full(NUM_SEMANTIC, 3))
    assert same.tolist() == [True, True, True, True, True, True, False]
    with pytest.raises(ValueError, match='one floor per class'):
        fusion.confirmed_points(flat, labels, np.zeros(3, np.int32), hits, np.ones(NUM_SEMANTIC), floor[:5])


def test_flat_voxel_index_into_int32_out():
    g = VoxelGrid((-2, -2, -1, 2, 2, 1), 0.5)
    pts = np.random.default_rng(3).uniform(-2.5, 2.5, (500, 3)).astype(np.float32)
    out = np.full(500, 7, np.int32)
    assert fusion.flat_voxel_index(pts, g, out=out) is out
    assert np.array_equal(out, fusion.flat_voxel_index(pts, g))
    for bad in (np.zeros(500, np.float32), np.zeros(499, np.int32)):
        with pytest.raises(ValueError, match='out must be'):
            fusion.flat_voxel_index(pts, g, out=bad)


def test_bin_points_skip_equals_binning_the_rest():
    """``bin_points(skip=mask)`` gives the histogram of ``points[~mask]``; a mask of the wrong length is refused."""
    rng = np.random.default_rng(4)
    pts = rng.uniform(-45, 45, (5000, 3)).astype(np.float32)
    lab = rng.integers(0, NUM_SEMANTIC, 5000).astype(np.uint8)
    skip = rng.random(5000) < 0.4
    m = np.eye(4)
    m[:3, 3] = [1.5, -2.0, 0.3]
    assert np.array_equal(fusion.bin_points(pts, lab, m, OCC3D_GRID, skip=skip),
                          fusion.bin_points(pts[~skip], lab[~skip], m, OCC3D_GRID))
    assert not fusion.bin_points(pts[:0], lab[:0], m, OCC3D_GRID, skip=skip[:0]).any()
    with pytest.raises(ValueError, match='skip'):
        fusion.bin_points(pts, lab, m, OCC3D_GRID, skip=skip[:10])
