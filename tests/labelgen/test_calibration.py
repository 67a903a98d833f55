"""Depth self-calibration in the engine (``calibration``): per-image scale errors of a hand-made scene
are found and undone; exact depths are left as they are."""
import copy

import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.ablations import RELEASE_0_1_0
from shelfocc.labelgen.config import build_config, config_hash, merge_overrides
from shelfocc.labelgen.labeler import SceneLabeler
from shelfocc.labelgen.static_rays import StaticRays

from . import toy_scene as ts

#: per (frame, camera) depth factor of the corrupted caches: +-4 to 6 %, fixed, no pattern the engine knows
FACTORS = {(f, c): 1.0 + s for (f, c), s in zip(
    [(f, c) for f in range(6) for c in ts.CAMS],
    [0.05, -0.04, 0.0, 0.06, -0.05, 0.04, -0.06, 0.0, 0.045, -0.045, 0.0, 0.05])}


def _scaled(f, cam, depth, sem):
    return (depth * FACTORS[(f, cam)]).astype(np.float32), sem


def _labeler(root, corrupt, overrides=None):
    info = ts.make_scene(str(root), n_frames=6, corrupt=corrupt)
    _, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(root)).values()))
    lab = SceneLabeler(build_config(None, overrides), str(root / 'depth'), str(root / 'sem'))
    return lab, frames


def _factors(lab, frames):
    views = [[lab.load_view(f, c) for c in f.cameras] for f in frames]
    stats, fac = lab.calibrate_depth(frames, views)
    return stats, fac, views


def test_scale_errors_are_found_and_exact_depths_kept(tmp_path):
    lab, frames = _labeler(tmp_path / 'scaled', _scaled)
    stats, fac, _ = _factors(lab, frames)
    true = np.array([FACTORS[(i, c.name)] for i, f in enumerate(frames) for c in f.cameras])
    err_before = np.abs(true - 1)
    err_after = np.abs(true * fac - 1)
    assert stats['calib_images'] == len(true)
    # no image is moved away from its true depth; most of the error is gone
    assert np.all(err_after <= err_before + 0.005), np.c_[true, fac]
    assert err_after.mean() < 0.35 * err_before.mean(), (err_after.mean(), err_before.mean())
    # exact depths: no factor reaches half a voxel at the image's range, every image keeps its depths
    lab0, frames0 = _labeler(tmp_path / 'exact', None)
    stats0, fac0, _ = _factors(lab0, frames0)
    assert stats0['calib_applied'] == 0 and np.all(fac0 == 1.0)
    # the rounds converge: the first moves an image by about a voxel (its 6 % at the toy's ranges), each later
    # round by less than the one before, the last by less than half a voxel; on exact depths every round's
    # move stays below half a voxel
    moves = stats['calib_round_moves']
    assert len(moves) == lab.cfg.calibration.iterations and moves[0] > 0.75, moves
    assert all(b < a for a, b in zip(moves, moves[1:])) and moves[-1] < 0.5, moves
    assert max(stats0['calib_round_moves']) < 0.5, stats0['calib_round_moves']


def test_calibrated_wall_sits_where_the_exact_one_does(tmp_path):
    def wall_x(lab, frames):
        labels = next(lab.label_scene(frames))[1]['semantics']
        xs = np.nonzero(labels == CLASS_TO_ID['manmade'])[0]
        return np.bincount(xs, minlength=200)

    exact = wall_x(*_labeler(tmp_path / 'exact', None))
    lab_on, frames = _labeler(tmp_path / 'scaled', _scaled)
    on = wall_x(lab_on, frames)
    off = wall_x(SceneLabeler(build_config(None, {'calibration': {'depth_scale': False}}),
                              str(tmp_path / 'scaled' / 'depth'), str(tmp_path / 'scaled' / 'sem')), frames)
    # the share of wall voxels at the exact wall's x indices: calibrated beats uncalibrated
    rows = exact > 0.1 * exact.max()
    share_on, share_off = on[rows].sum() / on.sum(), off[rows].sum() / off.sum()
    assert share_on > share_off + 0.1, (share_on, share_off)


def test_calibration_is_hashed_and_validated():
    v010 = RELEASE_0_1_0  # 0.1.0's computation
    assert config_hash(build_config(None, v010)) == '901fb170ef86'
    on = config_hash(build_config(None))
    assert on != '901fb170ef86'
    assert config_hash(build_config(None, {'calibration': {'iterations': 2}})) != on
    # its parameters do nothing while it is off: the hash stays 0.1.0's
    off2 = merge_overrides(v010, {'calibration': {'iterations': 2}})
    assert config_hash(build_config(None, off2)) == '901fb170ef86'
    for bad in ({'iterations': 0}, {'pilot_stride': 0}, {'max_dev': 1.5}, {'min_rays': 0}, {'min_cos': 1.5}):
        with pytest.raises(ValueError, match='calibration'):
            build_config(None, {'calibration': bad})


def test_rays_are_built_once_and_scaled_with_the_views(tmp_path):
    """The calibration's rays, rescaled with its views, are the ones the static fusion would build from the
    calibrated views, bit for bit; the fusion takes them over and releases them."""
    lab, frames = _labeler(tmp_path, corrupt=_scaled)
    stats, fac, views = _factors(lab, frames)
    assert stats['calib_applied'] > 0
    flat = [v for fv in views for v in fv]
    kept = lab._rays
    assert kept is not None and kept.matches(flat, lab.cfg.conf_filter.dynamic_rays_carve)
    fresh = StaticRays.build(copy.deepcopy(flat), lab.cfg.conf_filter.dynamic_rays_carve)
    for a, b in zip(kept.arrays(), fresh.arrays()):
        assert (a is None and b is None) or np.array_equal(a, b)
    assert np.shares_memory(flat[1].points, kept.ends)               # the views hold their segments, no copy
    assert lab.static_rays(flat) is kept and lab._rays is None      # taken over once, then released
    views[0][0].points = views[0][0].points.copy()                   # a replaced array: not the same rays
    assert not kept.matches(flat, lab.cfg.conf_filter.dynamic_rays_carve)


@pytest.mark.parametrize('chunk', [1, 3, 7, 64])
def test_every_kth_hit_chunked_is_the_plain_selection(monkeypatch, chunk):
    from shelfocc.labelgen import calibration
    monkeypatch.setattr(calibration, '_CHUNK', chunk)
    rng = np.random.default_rng(chunk)
    for n in (0, 1, 2, 7, 8, 9, 200):
        hit = rng.random(n) < 0.6
        for k in (1, 2, 3, 8):
            got = calibration._every_kth_hit(hit, k)
            assert got.dtype == np.int32 and np.array_equal(got, np.flatnonzero(hit)[k - 1::k]), (n, k)


def test_pilot_strides_grow_with_the_rays_per_image():
    """The pilots keep the rays per image of ``inputs.pilot_reference_rays``: the base stride up to it, times
    ``ceil(rays per image / it)`` above; 0 keeps the base everywhere."""
    cfg = build_config()
    lab = SceneLabeler(cfg, '.', '.')
    ref = cfg.inputs.pilot_reference_rays
    assert lab.pilot_stride(8, 240 * 225 * 400, 240) == 8           # 225 x 400 maps: the strides as given
    assert lab.pilot_stride(8, 240 * ref, 240) == 8
    assert lab.pilot_stride(8, 240 * ref + 1, 240) == 16
    assert lab.pilot_stride(4, 240 * 450 * 800, 240) == 4 * 4        # 360,000 rays per image: 4 x 90,000
    assert lab.pilot_stride(0, 10, 1) == 1
    cfg.inputs.pilot_reference_rays = 0
    assert lab.pilot_stride(8, 240 * 450 * 800, 240) == 8


def test_fused_objects_do_not_drive_the_calibration(tmp_path):
    """With the motion split a parked car joins the static points; by default the depth factors are still those
    of the static classes alone (the same as without the split), and with ``calibrate_on_objects`` the car's
    points change them."""
    from shelfocc.labelgen.motion import split_motion
    parked = ((np.array([20.0, 3.0, 0.0]), np.array([24.4, 4.8, 1.6])),)
    info = ts.make_scene(str(tmp_path), n_frames=6, corrupt=_scaled, parked=parked)
    _, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(tmp_path)).values()))

    def factors(overrides, split):
        lab = SceneLabeler(build_config(None, overrides), str(tmp_path / 'depth'), str(tmp_path / 'sem'))
        views = [[lab.load_view(f, c) for c in f.cameras] for f in frames]
        stats = split_motion(lab, frames, views) if split else {}
        return stats, lab.calibrate_depth(frames, views)[1]
    _, alone = factors({}, False)
    stats, split = factors({'motion': {'enabled': True}}, True)
    _, with_car = factors({'motion': {'enabled': True, 'calibrate_on_objects': True}}, True)
    assert stats['motion_stationary'] >= 1 and stats['motion_points_static'] > 1000, stats
    np.testing.assert_array_equal(split, alone)
    assert np.abs(with_car - alone).max() > 1e-4, np.c_[alone, with_car]
