"""RayIoU: ray set, origin selection and scoring on hand-made scenes.

The ray kernel ``shelfocc.core.raycast.cast_first_hit`` is another module's job. Every scene test
runs twice: with the real kernel (skipped while it is a placeholder) and with the test-only
brute-force reference below (slab intersection of every ray with every
occupied voxel box).
"""
import math
import os

import numpy as np
import pytest

from shelfocc.core import raycast
from shelfocc.core.grid import OCC3D_GRID, VoxelGrid
from shelfocc.core.rayiou import (
    cast_labels,
    lidar_positions,
    pitch_angles,
    ray_counts_from_casts,
    ray_directions,
    ray_origins_from_infos,
    rayiou_counts,
    rayiou_scores,
    select_ray_origins,
    sum_ray_counts,
)

FREE = 17
MANMADE = 15
VEG = 16
GRID = VoxelGrid((-10.0, -10.0, -10.0, 10.0, 10.0, 10.0), 0.5)  # 40 x 40 x 40
ORIGIN = np.array([[0.13, 0.07, 0.21]])
REALDATA = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'shared', 'realdata')


def _slab_exit(lo, hi, o, d):
    """Distance along ``o + t d`` where the ray leaves the box ``[lo, hi]`` (origin inside)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        t = np.where(d > 0, (hi - o) / d, np.where(d < 0, (lo - o) / d, np.inf))
    return t.min(axis=-1)


def reference_cast_first_hit(occupied, grid, origins, directions):
    """Brute force: slab-intersect every ray with every occupied voxel box; the hit is the voxel
    entered first (a non-degenerate overlap), its depth that box's exit distance."""
    vs = grid.voxel_size
    vox = np.argwhere(occupied)
    lo = grid.lower + vox * vs
    hi = lo + vs
    hit = np.full(len(origins), -1, dtype=np.int64)
    dist = _slab_exit(grid.lower, grid.upper, origins, directions)
    flat = np.ravel_multi_index(tuple(vox.T), grid.shape) if len(vox) else np.zeros(0, np.int64)
    for r, (o, d) in enumerate(zip(origins, directions)):
        if not len(vox):
            break
        with np.errstate(divide='ignore', invalid='ignore'):
            t1, t2 = (lo - o) / d, (hi - o) / d
        t1 = np.where(d == 0, np.where((lo <= o) & (o < hi), -np.inf, np.inf), t1)
        t2 = np.where(d == 0, np.where((lo <= o) & (o < hi), np.inf, -np.inf), t2)
        t_in = np.minimum(t1, t2).max(axis=1)
        t_out = np.maximum(t1, t2).min(axis=1)
        ok = (t_out > np.maximum(t_in, 0.0) + 1e-9)
        if ok.any():
            i = np.nonzero(ok)[0][np.argmin(t_in[ok])]
            hit[r], dist[r] = flat[i], t_out[i]
    return hit, dist


@pytest.fixture(params=['kernel', 'reference'])
def caster(request, monkeypatch):
    if request.param == 'reference':
        monkeypatch.setattr(raycast, 'cast_first_hit', reference_cast_first_hit)
    return request.param


def _wall(x_lo, label, grid=GRID):
    """Labels with a wall filling the voxel slab that starts at ``x = x_lo``."""
    sem = np.full(grid.shape, FREE, dtype=np.uint8)
    i = int(round((x_lo - grid.lower[0]) / grid.voxel_size))
    sem[i] = label
    return sem


def _forward_dirs(min_dx=0.8):
    d = ray_directions()
    return d[d[:, 0] > min_dx]


# ----------------------------------------------------------------------------- ray set
def test_ray_directions_count_and_schedule():
    p = pitch_angles()
    assert p.shape == (39,)
    for k in range(10):
        assert p[k] == pytest.approx(-(math.pi / 2 - math.atan(k + 1)), abs=1e-12)
    assert p[0] == pytest.approx(-math.pi / 4)
    step = math.atan(10) - math.atan(9)
    np.testing.assert_allclose(np.diff(p[9:]), step, atol=1e-12)
    assert p[-1] >= 0.21 > p[-2]
    d = ray_directions()
    assert d.shape == (14040, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    # pitch-major; azimuth 0 deg = +x, 90 deg = +y (ego: x forward, y left)
    c = math.cos(p[0])
    np.testing.assert_allclose(d[0], [c, 0.0, math.sin(p[0])], atol=1e-12)
    np.testing.assert_allclose(d[90], [0.0, c, math.sin(p[0])], atol=1e-12)
    np.testing.assert_allclose(d[360 * 38 + 180, 2], math.sin(p[38]), atol=1e-12)


# ----------------------------------------------------------------------------- origins
def _poses(positions_global, yaw):
    out = []
    for t in positions_global:
        m = np.eye(4)
        m[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
        m[:3, 3] = t
        out.append(m)
    return np.stack(out)


def _lidar2ego():
    m = np.eye(4)
    m[:3, 3] = [0.9, 0.0, 1.8]
    return m


def test_origin_selection_rotated_ego():
    # ego heading +90 deg (global +y), 10 m per keyframe along global +y: in the ego frame of
    # keyframe 5 keyframe i sits at x = 10 (i - 5) and its LiDAR at x + 0.9, z 1.8.
    e2g = _poses([[100.0, 50.0 + 10 * i, 3.0] for i in range(11)], math.pi / 2)
    org = select_ray_origins(e2g, _lidar2ego(), 5)
    # |x| < 39: i - 5 in -3..3 (x = -29.1 .. 30.9); i = 1 gives -39.1, i = 9 gives 40.9
    expected = np.array([[10 * (i - 5) + 0.9, 0.0, 1.8] for i in range(2, 9)])
    np.testing.assert_allclose(org, expected, atol=1e-9)


def test_origin_selection_takes_eight_evenly():
    e2g = _poses([[2.0 * i, -7.0, 0.0] for i in range(30)], 0.0)
    org = select_ray_origins(e2g, np.stack([_lidar2ego()] * 30), 10)
    # all 30 LiDAR positions (x = 2 (i - 10) + 0.9 in -19.1 .. 38.9) pass; round(linspace(0, 29, 8))
    picked = [0, 4, 8, 12, 17, 21, 25, 29]
    expected = np.array([[2.0 * (i - 10) + 0.9, 0.0, 1.8] for i in picked])
    np.testing.assert_allclose(org, expected, atol=1e-9)
    assert len(select_ray_origins(e2g[:5], _lidar2ego(), 0)) == 5


def test_origin_selection_bad_input():
    with pytest.raises(ValueError):
        select_ray_origins(np.eye(4), _lidar2ego(), 0)
    with pytest.raises(IndexError):
        select_ray_origins(np.stack([np.eye(4)] * 3), _lidar2ego(), 3)


# ----------------------------------------------------------------------------- counting
def test_counts_from_casts_hand_made():
    #            GT free (dropped)  |  car ok  |  car, far  | car vs bus | free vs car
    gl = np.array([17, 17, 4, 4, 4, 4])
    pl = np.array([4, 17, 4, 4, 3, 17])
    gd = np.array([5.0, 9.0, 10.0, 10.0, 10.0, 10.0])
    pd = np.array([5.0, 9.0, 10.5, 13.0, 10.0, 40.0])
    c = ray_counts_from_casts(pl, pd, gl, gd)
    assert c.shape == (5, 18)
    assert c[0, 4] == 4 and c[0].sum() == 4         # N_gt
    assert c[1, 4] == 2 and c[1, 3] == 1 and c[1].sum() == 4  # N_pred: free-GT ray dropped
    assert c[2, 4] == 1 and c[3, 4] == 1 and c[4, 4] == 2     # TP @1 @2 @4 (errors 0.5, 3.0)
    s = rayiou_scores(c)
    assert s['iou'][1.0]['car'] == pytest.approx(1 / (4 + 2 - 1))
    assert s['iou'][4.0]['car'] == pytest.approx(2 / (4 + 2 - 2))
    assert s['iou'][1.0]['bus'] == 0.0
    assert np.isnan(s['iou'][1.0]['truck'])
    assert s['rayiou'][1.0] == pytest.approx((0.2 + 0.0) / 2)
    assert s['rayiou'][4.0] == pytest.approx((0.5 + 0.0) / 2)
    assert s['mrayiou'] == pytest.approx((0.1 + 0.1 + 0.25) / 3)
    assert s['num_rays'] == 4


def test_sum_of_records_equals_counts_over_the_set():
    rng = np.random.default_rng(0)
    arrays = [(rng.integers(0, 18, 50), rng.random(50) * 9, rng.integers(0, 18, 50), rng.random(50) * 9)
              for _ in range(4)]
    total = sum_ray_counts(ray_counts_from_casts(*a) for a in arrays)
    whole = ray_counts_from_casts(*[np.concatenate(x) for x in zip(*arrays)])
    np.testing.assert_array_equal(total, whole)


# ----------------------------------------------------------------------------- scenes
def _wall_depth(x_lo, o, d, grid=GRID):
    """Closed form: exit distance of the wall voxel that a ray enters through the plane ``x_lo``."""
    t_in = (x_lo - o[0]) / d[:, 0]
    p = o + t_in[:, None] * d
    v = np.floor((p - grid.lower) / grid.voxel_size)
    v[:, 0] = round((x_lo - grid.lower[0]) / grid.voxel_size)
    lo = grid.lower + v * grid.voxel_size
    return _slab_exit(lo, lo + grid.voxel_size, o, d)


def test_wall_distance_closed_form(caster):
    dirs = _forward_dirs()
    labels, dist = cast_labels(_wall(4.0, MANMADE), ORIGIN, dirs, GRID)
    assert np.all(labels == MANMADE)
    np.testing.assert_allclose(dist, _wall_depth(4.0, ORIGIN[0], dirs), atol=1e-6)
    # a ray that leaves through the back face is at (4.5 - x0) / d_x
    back = np.isclose(_wall_depth(4.0, ORIGIN[0], dirs), (4.5 - ORIGIN[0, 0]) / dirs[:, 0])
    assert back.sum() > 100
    labels, dist = cast_labels(np.full(GRID.shape, FREE, np.uint8), ORIGIN, dirs[:5], GRID)
    assert np.all(labels == FREE)
    np.testing.assert_allclose(dist, (10.0 - ORIGIN[0, 0]) / dirs[:5, 0], atol=1e-6)


def test_wall_shifted_by_1p5m(caster):
    dirs = _forward_dirs()  # d_x > 0.8
    o = ORIGIN[0]
    # rays leaving both walls through the back face: depth error exactly 1.5 / d_x in [1.5, 1.875)
    back = (np.isclose(_wall_depth(4.0, o, dirs), (4.5 - o[0]) / dirs[:, 0])
            & np.isclose(_wall_depth(5.5, o, dirs), (6.0 - o[0]) / dirs[:, 0]))
    clean = dirs[back]
    assert len(clean) > 100
    gt, pred = _wall(4.0, MANMADE), _wall(5.5, MANMADE)
    c = rayiou_counts(pred, gt, ORIGIN, GRID, directions=clean)
    n = len(clean)
    assert c[0, MANMADE] == n and c[1, MANMADE] == n
    assert list(c[2:, MANMADE]) == [0, n, n]
    s = rayiou_scores(c)
    assert s['rayiou'] == {1.0: 0.0, 2.0: 1.0, 4.0: 1.0}
    assert s['mrayiou'] == pytest.approx(2 / 3)
    assert s['rayiou_15'] == s['rayiou']
    # all forward rays: TP counts follow the closed-form depths of the hit voxels
    c = rayiou_counts(pred, gt, ORIGIN, GRID, directions=dirs)
    err = np.abs(_wall_depth(5.5, o, dirs) - _wall_depth(4.0, o, dirs))
    assert err.min() > 1.0  # nothing within 1 m
    assert list(c[2:, MANMADE]) == [np.sum(err < t) for t in (1.0, 2.0, 4.0)]
    assert c[4, MANMADE] == len(dirs)


def test_class_mismatch_scores_zero(caster):
    dirs = _forward_dirs()
    s = rayiou_scores(rayiou_counts(_wall(4.0, VEG), _wall(4.0, MANMADE), ORIGIN, GRID, directions=dirs))
    assert s['iou'][4.0]['manmade'] == 0.0 and s['iou'][4.0]['vegetation'] == 0.0
    assert s['mrayiou'] == 0.0


def test_free_gt_rays_dropped(caster):
    dirs = ray_directions()[::9]  # both hemispheres
    gt = _wall(4.0, MANMADE)
    pred = gt.copy()
    pred[_wall(-6.0, VEG) == VEG] = VEG  # a wall behind the ego, where GT is free
    c = rayiou_counts(pred, gt, ORIGIN, GRID, directions=dirs)
    assert c[1, VEG] == 0  # every ray that sees the extra wall has a free GT label
    assert c[0, MANMADE] > 0 and c[0].sum() == c[0, MANMADE]
    s = rayiou_scores(c)
    assert np.isnan(s['iou'][1.0]['vegetation'])
    assert s['mrayiou'] == 1.0


def test_several_origins_are_concatenated(caster):
    dirs = _forward_dirs()[::3]
    origins = np.vstack([ORIGIN, ORIGIN + [1.0, 0.0, 0.0]])  # second origin 1 m closer
    c = rayiou_counts(_wall(5.5, MANMADE), _wall(4.0, MANMADE), origins, GRID, directions=dirs)
    assert c[0, MANMADE] == 2 * len(dirs)
    errs = np.concatenate([np.abs(_wall_depth(5.5, o, dirs) - _wall_depth(4.0, o, dirs)) for o in origins])
    assert list(c[2:, MANMADE]) == [np.sum(errs < t) for t in (1.0, 2.0, 4.0)]
    one_by_one = sum_ray_counts(rayiou_counts(_wall(5.5, MANMADE), _wall(4.0, MANMADE), o[None], GRID,
                                              directions=dirs) for o in origins)
    np.testing.assert_array_equal(c, one_by_one)


def test_no_origins_gives_empty_record():
    c = rayiou_counts(_wall(5.5, MANMADE), _wall(4.0, MANMADE), np.zeros((0, 3)), GRID)
    assert c.shape == (5, 18) and not c.any()
    assert np.isnan(rayiou_scores(c)['mrayiou'])


def test_bad_input():
    with pytest.raises(ValueError, match='shape'):
        rayiou_counts(np.zeros((2, 2, 2), np.uint8), np.zeros((2, 2, 3), np.uint8), ORIGIN, GRID)
    with pytest.raises(ValueError, match='outside'):
        rayiou_counts(np.full(GRID.shape, 18, np.uint8), _wall(4.0, MANMADE), ORIGIN, GRID)
    with pytest.raises(ValueError, match='counts shape'):
        rayiou_scores(np.zeros((4, 18)))


def test_real_frame_against_itself():
    path = os.path.join(REALDATA, 'Occupancy-Vis', 'demo_data', '3D_occupancy_data.npz')
    if not os.path.isfile(path):
        pytest.skip('real Occ3D label not available')
    with np.load(path) as z:
        sem = z['semantics']
    origins = np.array([[0.94, 0.0, 1.84], [-10.0, 0.3, 1.84], [12.0, -0.5, 1.84]])
    s = rayiou_scores(rayiou_counts(sem, sem, origins, OCC3D_GRID))
    assert s['mrayiou'] == 1.0 and s['num_rays'] > 0.5 * 3 * 14040


def test_real_scene_origins_follow_the_ego_trajectory():
    """scene-0916 (BEVDet-style infos): the next keyframe's LiDAR sits where the recorded ego
    trajectory (``gt_ego_fut_trajs``: per-step (right, forward) displacement in the LiDAR frame)
    puts it, plus the LiDAR mounting offset."""
    import pickle
    path = os.path.join(REALDATA, 'Occupancy-Vis', 'demo_data', 'world-nuscenes_mini_infos_val.pkl')
    if not os.path.isfile(path):
        pytest.skip('real nuScenes infos not available')
    with open(path, 'rb') as f:
        infos = pickle.load(f)['infos']
    v2 = [dict(token=i['token'], scene_name=i['occ_path'].rstrip('/').split('/')[-2],
               timestamp=i['timestamp'], ego2global=i['global_from_ego'],
               lidar_points=dict(lidar2ego=i['ego_from_sensor']))
          for i in infos]
    scene = sorted((i for i in infos if 'scene-0916' in i['occ_path']), key=lambda i: i['timestamp'])
    k = 5
    cand = lidar_positions_of(scene, k)
    right, fwd = scene[k]['gt_ego_fut_trajs'][0]
    l2e = np.asarray(scene[k]['ego_from_sensor'])[:3, 3]
    np.testing.assert_allclose(cand[k], l2e, atol=1e-9)                 # own LiDAR
    np.testing.assert_allclose(cand[k + 1, :2], [l2e[0] + fwd, -right], atol=0.1)
    assert abs(cand[k + 1, 2] - l2e[2]) < 0.1
    origins = ray_origins_from_infos(v2)
    assert set(origins) == {i['token'] for i in infos}
    for o in origins.values():
        assert 1 <= len(o) <= 8 and np.all(np.abs(o[:, :2]) < 39)
        assert np.all((o[:, 2] > -1.0) & (o[:, 2] < 5.4))  # inside the grid's height (hilly scene)


def lidar_positions_of(frames, k):
    return lidar_positions(np.stack([f['global_from_ego'] for f in frames]),
                           np.stack([f['ego_from_sensor'] for f in frames]), k)
