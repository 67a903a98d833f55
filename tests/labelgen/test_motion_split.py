"""The motion-aware split on the hand-made toy scene (closed-form depth): a parked car is fused over the
sequence, a moving one is not smeared; instance maps drive the split where they exist."""
import os

import numpy as np
import pytest

from shelfocc.core.grid import OCC3D_GRID
from shelfocc.fileio import load_json, load_labels, save_instances
from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.config import build_config
from shelfocc.labelgen.labeler import SceneLabeler
from shelfocc.labelgen.motion import split_motion
from shelfocc.runs import label_file, run_labels

from . import toy_scene as ts

N_FRAMES = 8
ON = {'motion': {'enabled': True}}  # the split is opt-in
PARKED = ((np.array([22.0, 4.0, 0.0]), np.array([26.4, 5.8, 1.6])),)


def _truth_box(frame, lo, hi):
    """Voxels of the frame's ego grid whose centre lies in the global box (grown by half a voxel)."""
    c = OCC3D_GRID.centers() + [2.0 * frame, 0, 0]
    half = OCC3D_GRID.voxel_size / 2
    return np.all((c > lo - half) & (c < hi + half), axis=-1)


@pytest.fixture(scope='module')
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp('motion')
    info = ts.make_scene(str(root / 'in'), n_frames=N_FRAMES, with_car=True, parked=PARKED)
    return root, info


def _labels(scene, name, overrides=None):
    root, info = scene
    out = str(root / name)
    summary = run_labels(str(root / 'in'), info, str(root / 'in' / 'depth'), str(root / 'in' / 'sem'), out,
                         build_config(None, overrides or ON), progress=False)
    assert not summary['failed'], summary['failed']
    return out, [load_labels(label_file(out, 'toy', f'toy-{f:03d}'))['semantics'] for f in range(N_FRAMES)]


def _views(scene, cfg):
    root, info = scene
    _, infos = load_infos(info)
    frames = list(group_scenes(infos, str(root / 'in')).values())[0]
    lab = SceneLabeler(cfg, str(root / 'in' / 'depth'), str(root / 'in' / 'sem'))
    return lab, frames, [[lab.load_view(f, c) for c in f.cameras] for f in frames]


def _split_of_points(views, frames):
    """Per view: (parked-car points still dynamic, parked-car points, moving-car points still dynamic, moving)."""
    lo, hi = PARKED[0]
    out = np.zeros(4, int)
    for fi, fv in enumerate(views):
        mlo, mhi = ts.car_box(fi)
        for v in fv:
            car = v.labels == ts.CAR
            near = lambda a, b: np.all((v.points > a - 0.3) & (v.points < b + 0.3), axis=1)  # noqa: E731
            p, m = car & near(lo, hi), car & near(mlo, mhi)
            out += [int((v.dynamic & p).sum()), int(p.sum()), int((v.dynamic & m).sum()), int(m.sum())]
    return out


def test_parked_car_static_moving_car_dynamic(scene):
    cfg = build_config(None, ON)
    lab, frames, views = _views(scene, cfg)
    stats = split_motion(lab, frames, views)
    p_dyn, p_all, m_dyn, m_all = _split_of_points(views, frames)
    assert p_all > 500 and m_all > 500
    # all of the parked car but slivers: a 3D component of a few points that the other frames' rays skim past
    # (each such frame votes 'free') stays per frame, the safe side
    assert p_dyn <= 0.001 * p_all, 'the parked car stays per frame'
    assert m_dyn == m_all, 'the moving car was fused with the static map'
    assert stats['motion_stationary'] >= 1 and stats['motion_points_static'] == p_all - p_dyn


def test_parked_car_fused_moving_car_not_smeared(scene):
    out_on, on = _labels(scene, 'on')
    _, off = _labels(scene, 'off', {'motion': {'enabled': False}})
    lo, hi = PARKED[0]

    def counts(labs, box_of):
        inside = outside = truth = 0
        for f, sem in enumerate(labs):
            t = _truth_box(f, *box_of(f))
            car = sem == ts.CAR
            inside += int((car & t).sum())
            truth += int(t.sum())
            outside += int((car & ~t & ~_truth_box(f, lo, hi) & ~_truth_box(f, *ts.car_box(f))).sum())
        return inside, outside, truth
    # the parked car: every frame gets what all frames saw of it
    p_on, _, p_truth = counts(on, lambda f: (lo, hi))
    p_off, _, _ = counts(off, lambda f: (lo, hi))
    assert p_on > 1.3 * p_off
    # no car voxels away from both cars (no smear), and the moving car as without the split
    m_on, out_on_n, _ = counts(on, ts.car_box)
    m_off, _, _ = counts(off, ts.car_box)
    assert out_on_n <= 0.05 * (p_on + m_on)
    assert m_on >= 0.9 * m_off
    meta = load_json(os.path.join(out_on, 'meta.json'))
    assert 'motion' in meta['config']


def test_instance_maps_drive_the_split(scene, tmp_path):
    """With instance maps (one mask per car, from the closed-form boxes) the split follows the masks; with
    ``motion.instance_maps`` off the maps are not read and 3D components give the same decision."""
    root, info = scene
    cfg = build_config(None, ON)
    lab, frames, views = _views(scene, cfg)
    # write instance maps: 1 = moving car, 2 = parked car, from the closed-form boxes
    for fi, f in enumerate(frames):
        for cam in f.cameras:
            c2g = f.ego2global @ cam.cam2ego
            mlo, mhi = ts.car_box(fi)
            d_m, _ = ts.render(c2g, mlo, mhi)
            d_all, sem = ts.render(c2g, mlo, mhi, boxes=PARKED)
            d_p, _ = ts.render(c2g, boxes=PARKED)
            inst = np.zeros(sem.shape, np.uint16)
            car = sem == ts.CAR
            inst[car & np.isclose(d_all, d_m)] = 1
            inst[car & np.isclose(d_all, d_p) & ~np.isclose(d_all, d_m)] = 2
            save_instances(cam.cache_path(str(root / 'in' / 'sem'), 'inst.png'), inst)
    try:
        lab, frames, views = _views(scene, cfg)
        assert all(v.instance is not None for fv in views for v in fv)
        stats = split_motion(lab, frames, views)
        assert stats['motion_instances_from_maps'] == stats['motion_instances'] > 0
        p_dyn, p_all, m_dyn, m_all = _split_of_points(views, frames)
        assert p_dyn == 0 and m_dyn == m_all
        # instance maps off: the same decision from 3D components
        cfg2 = build_config(None, {'motion': {'enabled': True, 'instance_maps': False}})
        lab2, frames2, views2 = _views(scene, cfg2)
        assert all(v.instance is None for fv in views2 for v in fv)
        stats2 = split_motion(lab2, frames2, views2)
        assert stats2['motion_instances_from_maps'] == 0
        got = _split_of_points(views2, frames2).tolist()  # the masks' decision, but for slivers (see above)
        assert got[1:] == [p_all, m_all, m_all] and got[0] <= 0.001 * p_all, got
    finally:
        for f in frames:
            for cam in f.cameras:
                os.remove(cam.cache_path(str(root / 'in' / 'sem'), 'inst.png'))


def test_frame_clip_removes_the_smear_of_a_mover_judged_stationary(scene):
    """Every object judged stationary (the evidence thresholds at zero), the moving car is fused over its whole
    path; each frame's cameras see the road where the car is not at that frame's time, so with ``frame_clip``
    that part of the smear goes (what the two forward cameras cannot see, behind the car or beside them,
    stays), and the parked car, which the frames' rays end on, keeps every voxel."""
    fuse_all = {'enabled': True, 'min_score': 0.0, 'min_evidence': 0.0, 'min_frames': 0}
    _, clip = _labels(scene, 'clip_on', {'motion': fuse_all})
    _, keep = _labels(scene, 'clip_off', {'motion': {**fuse_all, 'frame_clip': False}})
    lo, hi = PARKED[0]

    def counts(labs):
        smear = parked = 0
        for f, sem in enumerate(labs):
            car = sem == ts.CAR
            on_parked = _truth_box(f, lo, hi)
            parked += int((car & on_parked).sum())
            smear += int((car & ~on_parked & ~_truth_box(f, *ts.car_box(f))).sum())
        return smear, parked
    s_clip, p_clip = counts(clip)
    s_keep, p_keep = counts(keep)
    print('car voxels outside both cars / on the parked car: frame_clip', s_clip, p_clip, 'without', s_keep, p_keep)
    assert s_keep > 100 and s_clip <= 0.65 * s_keep, (s_clip, s_keep)
    assert p_clip >= 0.98 * p_keep, (p_clip, p_keep)


def test_stationary_oracle_replaces_the_decisions(scene):
    """``SceneLabeler.stationary_oracle`` (diagnostics) decides in place of the evidence: all moving keeps the
    parked car per frame; a wrong shape is refused."""
    cfg = build_config(None, ON)
    lab, frames, views = _views(scene, cfg)
    calls = []

    def none_stationary(frames_, ggrid, flat, inst, frame, n):
        calls.append((len(frames_), len(flat) == len(inst) == len(frame), n))
        return np.zeros(n, bool)
    lab.stationary_oracle = none_stationary
    stats = split_motion(lab, frames, views)
    p_dyn, p_all, m_dyn, m_all = _split_of_points(views, frames)
    assert p_all > 500 and p_dyn == p_all and m_dyn == m_all
    assert stats['motion_stationary'] == 0 and calls == [(N_FRAMES, True, stats['motion_instances'])]
    assert stats['motion_oracle_agrees'] < stats['motion_instances']  # the evidence found the parked car
    lab, frames, views = _views(scene, cfg)
    lab.stationary_oracle = lambda *a: np.zeros(1, bool)
    with pytest.raises(ValueError, match='stationary_oracle'):
        split_motion(lab, frames, views)


def test_vote_is_validated_and_hashed():
    from shelfocc.labelgen.config import config_hash
    with pytest.raises(ValueError, match='motion.vote'):
        build_config(None, {'motion': {'enabled': True, 'vote': 'mean'}})
    on = config_hash(build_config(None, ON))
    assert config_hash(build_config(None, {'motion': {'enabled': True, 'vote': 'pooled'}})) != on
    # off, the split's keys do not enter the hash
    assert config_hash(build_config(None, {'motion': {'vote': 'pooled'}})) == config_hash(build_config(None))
