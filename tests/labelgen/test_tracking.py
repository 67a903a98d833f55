"""Tracked accumulation on the hand-made toy scene (closed-form depth): the moving car, accumulated over its
track, fills more of its true box than one frame does and is not smeared along its path; the parked car is
fused as with the motion split alone; an occlusion gap is filled at the interpolated pose; a frame whose
cameras see through the place the track puts the car gets none of it back; the option is hash-neutral off."""
import os

import numpy as np
import pytest

from shelfocc.core.grid import OCC3D_GRID
from shelfocc.fileio import load_json, load_labels
from shelfocc.labelgen.config import build_config, config_hash
from shelfocc.runs import label_file, run_labels

from . import toy_scene as ts

N_FRAMES = 8
GAP = 4                                  # the frame the car is hidden in (gap / clip scenes)
PARKED = ((np.array([22.0, 4.0, 0.0]), np.array([26.4, 5.8, 1.6])),)
SPLIT = {'motion': {'enabled': True}}
TRACK = {'motion': {'enabled': True}, 'tracking': {'enabled': True}}


def _truth_box(frame, lo, hi):
    """Voxels of the frame's ego grid whose centre lies in the global box (grown by half a voxel)."""
    c = OCC3D_GRID.centers() + [2.0 * frame, 0, 0]
    half = OCC3D_GRID.voxel_size / 2
    return np.all((c > lo - half) & (c < hi + half), axis=-1)


def _run(root, info, name, overrides):
    out = os.path.join(root, name)
    summary = run_labels(os.path.join(root, 'in'), info, os.path.join(root, 'in', 'depth'),
                         os.path.join(root, 'in', 'sem'), out, build_config(None, overrides), progress=False)
    assert not summary['failed'], summary['failed']
    return out, [load_labels(label_file(out, 'toy', f'toy-{f:03d}'))['semantics'] for f in range(N_FRAMES)]


def _car_counts(labs, parked=PARKED):
    """Per frame: car voxels inside the moving car's true box, and car voxels outside every car's box."""
    inside, outside = [], []
    for f, sem in enumerate(labs):
        car = sem == ts.CAR
        box = _truth_box(f, *ts.car_box(f))
        others = np.zeros_like(box)
        for lo, hi in parked:
            others |= _truth_box(f, lo, hi)
        inside.append(int((car & box).sum()))
        outside.append(int((car & ~box & ~others).sum()))
    return np.array(inside), np.array(outside)


@pytest.fixture(scope='module')
def scene(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('tracking'))
    return root, ts.make_scene(os.path.join(root, 'in'), n_frames=N_FRAMES, with_car=True, parked=PARKED)


def test_moving_car_accumulated_not_smeared_parked_car_fused(scene):
    """Against the motion split alone (the moving car per frame) and against the moving car fused like a
    parked one (every object judged stationary: the static map's filter alone against the smear)."""
    root, info = scene
    _, split = _run(root, info, 'split', SPLIT)
    out, track = _run(root, info, 'track', TRACK)
    _, fused = _run(root, info, 'fused', {'motion': {'enabled': True, 'min_score': 0.0, 'min_evidence': 0.0,
                                                     'min_frames': 0}})
    m_split, _ = _car_counts(split)
    m_track, off_track = _car_counts(track)
    m_fused, off_fused = _car_counts(fused)
    print('car voxels in / outside the true boxes: per frame', m_split.sum(), 'tracked', m_track.sum(),
          off_track.sum(), 'fused', m_fused.sum(), off_fused.sum())
    assert m_track.sum() >= 1.15 * m_split.sum(), (m_track, m_split)
    assert off_track.sum() <= 0.15 * m_track.sum(), 'the accumulated car is smeared along its path'
    assert off_track.sum() <= 0.5 * off_fused.sum(), (off_track, off_fused)
    lo, hi = PARKED[0]
    parked = [sum(int(((s == ts.CAR) & _truth_box(f, lo, hi)).sum()) for f, s in enumerate(labs))
              for labs in (split, track)]
    assert parked[1] >= 0.95 * parked[0], parked            # the parked car: fused with the static map as before
    counts = load_json(os.path.join(out, 'meta.json'))['tracking']['total']
    assert counts['accumulated'] >= 1 and counts['points'] > 0
    assert counts['icp_converged'] <= counts['icp_tried']


def test_untracked_class_stays_per_frame(scene):
    """A car when only trucks are tracked: left to the per-frame handling, its labels those of the motion split
    alone, and counted as an object of a class not tracked."""
    root, info = scene
    _, split = _run(root, info, 'split_c', SPLIT)
    out, track = _run(root, info, 'track_trucks', {**TRACK, 'tracking': {'enabled': True, 'classes': ['truck']}})
    for f, (a, b) in enumerate(zip(split, track)):
        assert np.array_equal(a, b), f'frame {f}: {int((a != b).sum())} voxels differ'
    counts = load_json(os.path.join(out, 'meta.json'))['tracking']['total']
    assert counts['other_class'] >= N_FRAMES and counts['tracks'] == 0, counts


def _hidden_scene(root, see_through):
    """The moving car alone; in frame GAP its pixels show sky (nothing observed) or, with ``see_through``,
    what lies behind it (its place observed free)."""
    def corrupt(frame, cam, depth, sem):
        if frame != GAP:
            return depth, sem
        d_bg, s_bg = ts.render(ts.ego2global(2.0 * frame) @ ts.cam2ego(ts.CAMS[cam]))
        car = sem == ts.CAR
        depth, sem = depth.copy(), sem.copy()
        depth[car] = d_bg[car] if see_through else 0.0
        sem[car] = s_bg[car] if see_through else 255
        return depth, sem
    return ts.make_scene(os.path.join(root, 'in'), n_frames=N_FRAMES, with_car=True, corrupt=corrupt)


def test_occlusion_gap_filled_and_free_space_clips(tmp_path):
    """Hidden in frame GAP, the car is put back there at the pose interpolated between its neighbours (the
    per-frame handling has nothing); where that frame's rays pass through its place, it is not."""
    info = _hidden_scene(str(tmp_path / 'gap'), see_through=False)
    _, per_frame = _run(str(tmp_path / 'gap'), info, 'split', SPLIT)
    _, gap = _run(str(tmp_path / 'gap'), info, 'track', TRACK)
    info = _hidden_scene(str(tmp_path / 'clip'), see_through=True)
    _, clip = _run(str(tmp_path / 'clip'), info, 'track', TRACK)
    pf, _ = _car_counts(per_frame, parked=())
    g_in, g_out = _car_counts(gap, parked=())
    c_in, _ = _car_counts(clip, parked=())
    assert pf[GAP] == 0
    neighbours = np.median(g_in[[GAP - 1, GAP + 1]])
    assert g_in[GAP] >= 0.5 * neighbours > 0, g_in
    assert g_out[GAP] <= g_in[GAP] / 3                      # mostly inside its true box
    assert c_in[GAP] <= 0.2 * g_in[GAP], (c_in, g_in)


def test_tracking_is_hash_neutral_off_and_validated():
    base = config_hash(build_config(None))
    assert config_hash(build_config(None, {'tracking': {'min_support': 5, 'voxel': 0.3}})) == base
    single = config_hash(build_config(None, {'temporal': False}))   # one frame at a time: nothing to track
    assert config_hash(build_config(None, {'tracking': {'enabled': True}, 'temporal': False})) == single
    assert config_hash(build_config(None, {'tracking': {'enabled': True}})) != base
    on = config_hash(build_config(None, {'tracking': {'enabled': True}}))
    assert config_hash(build_config(None, {'tracking': {'enabled': True, 'min_support': 3}})) != on
    with pytest.raises(ValueError, match='tracking'):
        build_config(None, {'tracking': {'min_frames': 1}})
    with pytest.raises(ValueError, match='tracking.classes'):
        build_config(None, {'tracking': {'classes': 'car'}})


def test_camera_times_put_the_tracked_car_at_the_keyframe_time(tmp_path):
    """Cameras firing 150 and 60 ms before the keyframe see the moving car (4 m/s) 0.6 and 0.24 m short of
    where it is at the keyframe's time, which the labels describe: placed along its track at the keyframe
    time, more of the labelled car lies in its keyframe-time box and less outside it than with every
    observation taken at the keyframe's time."""
    offsets = {'CAM_FRONT': -150_000, 'CAM_FRONT_LEFT': -60_000}
    info = ts.make_scene(str(tmp_path / 'in'), n_frames=N_FRAMES, with_car=True, cam_offsets_us=offsets)
    out, timed = _run(str(tmp_path), info, 'timed', TRACK)
    _, keyed = _run(str(tmp_path), info, 'keyed', {**TRACK, 'tracking': {'enabled': True, 'camera_times': False}})
    t_in, t_out = _car_counts(timed, parked=())
    k_in, k_out = _car_counts(keyed, parked=())
    print('car voxels in / outside the keyframe-time box: camera times', t_in.sum(), t_out.sum(),
          'keyframe times', k_in.sum(), k_out.sum())
    assert t_in.sum() >= 1.03 * k_in.sum() and t_out.sum() <= 0.85 * k_out.sum(), (t_in, t_out, k_in, k_out)
    counts = load_json(os.path.join(out, 'meta.json'))['tracking']['total']
    assert counts['points_to_key_time'] > 0, counts


def test_merge_views_joins_instances_that_share_a_voxel_across_views():
    """``labelgen.tracking._merge_views``: instances of two views sharing a voxel become one; instances of one
    view sharing a voxel stay apart; -1 stays -1 (hand-made)."""
    from shelfocc.labelgen.tracking import _merge_views
    #            inst 0 (view 0)   inst 1 (view 1)   inst 2 (view 0)   inst 3 (view 1)   none
    inst = np.array([0, 0, 1, 1, 2, 2, 3, -1])
    flat = np.array([10, 11, 11, 12, 20, 21, 30, 10])
    view = np.array([0, 0, 1, 1, 0, 0, 1, 0])
    # a second view-0 instance in voxel 20 (same view as inst 2): not merged
    inst = np.r_[inst, 4]
    flat = np.r_[flat, 20]
    view = np.r_[view, 0]
    out, m = _merge_views(inst, flat, view, 5)
    assert m == 4
    assert out[0] == out[2] and len({out[0], out[4], out[6], out[8]}) == 4 and out[7] == -1
