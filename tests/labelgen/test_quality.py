"""labelgen.quality: the GT-free estimate prefers clean labels to labels with floaters or missing surfaces."""
import os

import numpy as np
import pytest

from shelfocc.core.grid import VoxelGrid
from shelfocc.fileio import save_labels
from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.quality import QualityConfig, estimate_label_quality, heldout_voxels, load_views

from . import toy_scene as ts

N_FRAMES, STEP = 5, 2.0


def _clean_labels(frame):
    """Closed-form labels of the toy scene in the ego frame of ``frame``: road slab, wall."""
    g = VoxelGrid()
    sem = np.full(g.shape, 17, np.uint8)
    sem[:, :, 2] = ts.ROAD                                 # z = 0 lies in the voxel [-0.2, 0.2)
    ix = int(np.floor((ts.WALL_X - STEP * frame - g.lower[0]) / g.voxel_size))
    j0, j1 = [int(np.floor((y - g.lower[1]) / g.voxel_size)) for y in (-15.0, 15.0)]
    k1 = int(np.floor((4.0 - g.lower[2]) / g.voxel_size))
    sem[ix, j0:j1, 2:k1] = ts.WALL
    return sem


def _write(root, make):
    for f in range(N_FRAMES):
        sem = make(f)
        mask = np.ones(sem.shape, np.uint8)
        save_labels(os.path.join(root, 'gts', 'toy', f'toy-{f:03d}', 'labels.npz'), sem, mask, mask)
    return root


def test_floaters_and_missing_surface_score_lower(tmp_path):
    info = ts.make_scene(str(tmp_path / 'in'), n_frames=N_FRAMES, step=STEP)
    rng = np.random.default_rng(0)

    def floaters(f):
        sem = _clean_labels(f)
        n = 1500                                           # in the free space the cameras look through
        x = rng.integers(105, 180, n)
        y = rng.integers(70, 130, n)
        z = rng.integers(4, 10, n)
        sem[x, y, z] = ts.WALL
        return sem

    def removed(f):
        sem = _clean_labels(f)
        sem[sem == ts.WALL] = 17                           # the wall is gone
        return sem

    args = (str(tmp_path / 'in'), info, str(tmp_path / 'in' / 'depth'), str(tmp_path / 'in' / 'sem'))
    scores = {}
    for name, make in (('clean', _clean_labels), ('floaters', floaters), ('removed', removed)):
        res = estimate_label_quality(*args, _write(str(tmp_path / name), make))
        assert 0.0 <= res['score'] <= 1.0
        assert set(res['scenes']) == {'toy'} and res['scenes']['toy']['frames_scored'] == N_FRAMES
        scores[name] = res
    # closed-form labels: the held-out rays that skim the road slab are no evidence against it
    assert scores['clean']['score'] > 0.75
    assert scores['floaters']['score'] < scores['clean']['score'] - 0.1
    assert scores['removed']['score'] < scores['clean']['score'] - 0.1
    assert scores['floaters']['voxel_precision'] < scores['clean']['voxel_precision']
    assert scores['removed']['voxel_recall'] < scores['clean']['voxel_recall']
    assert scores['removed']['miss_rate'] > scores['clean']['miss_rate']


def test_grazing_rays_do_not_clear_the_road(tmp_path):
    """The held-out observation of the toy scene against its closed form: in front of the wall, within its
    extent, every road voxel the held-out rays observe is occupied once each ray gets the grazing band (it
    travels ``voxel / cos`` inside the road's slab); without the band, rays to farther road pass low through
    nearer road voxels and call them free."""
    info = ts.make_scene(str(tmp_path / 'in'), n_frames=N_FRAMES, step=STEP)
    _meta, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(tmp_path / 'in')).values()))
    g, t = VoxelGrid(), 2
    wall_ix = int(np.floor((ts.WALL_X - STEP * t - g.lower[0]) / g.voxel_size))
    y = g.lower[1] + (np.arange(g.shape[1]) + 0.5) * g.voxel_size
    road = _clean_labels(t) == ts.ROAD
    road[wall_ix:] = False                                  # behind the wall
    road[:, np.abs(y) > 15.0 - g.voxel_size] = False        # beyond its ends
    free = {}
    for band in (0.0, 0.25):
        cfg = QualityConfig(grazing_max_rel=band)
        views = load_views(frames, str(tmp_path / 'in' / 'depth'), str(tmp_path / 'in' / 'sem'), cfg)
        state, _cls = heldout_voxels([v for o in (-2, -1, 1, 2) for v in views[t + o]], frames[t].ego2global, g, cfg)
        assert (road & (state == 1)).sum() > 1000           # the road is observed
        free[band] = int((road & (state == 0)).sum())
    assert free[0.25] == 0
    assert free[0.0] > 1000


def _car_voxels(frame, at):
    """``(X, Y, Z) bool`` voxels of grid ``frame`` (ego frame) whose centres lie in the car box of keyframe ``at``."""
    g = VoxelGrid()
    lo, hi = ts.car_box(at)
    c = g.centers() + np.array([STEP * frame, 0.0, 0.0])  # ego frame -> global: the ego is at x = STEP * frame
    return np.all((c > lo) & (c < hi), axis=-1)


def test_a_moving_object_under_each_dynamic_rule(tmp_path):
    """A car moving 2 m a keyframe across the toy scene; labels with the car where it is at each keyframe, without
    it, and smeared along its whole path. ``dynamic='all'`` (the default): every held-out pixel counts, so the
    car where it is scores as its absence (the other keyframes saw the road there) and the smear above both;
    ``'own_frame'``: frame ``t``'s own car pixels say where the car is, and the right labels win; ``'exclude'``:
    the car voxels are left out, and the three score alike (the static scene is the same)."""
    root = str(tmp_path / 'in')
    info = ts.make_scene(root, n_frames=N_FRAMES, step=STEP, with_car=True)

    def at_frame(f):
        sem = _clean_labels(f)
        sem[_car_voxels(f, f)] = ts.CAR
        return sem

    def smeared(f):
        sem = _clean_labels(f)
        for g in range(N_FRAMES):
            sem[_car_voxels(f, g)] = ts.CAR
        return sem

    assert 100 < _car_voxels(0, 0).sum() < 300
    args = (root, info, os.path.join(root, 'depth'), os.path.join(root, 'sem'))
    sets = {name: _write(str(tmp_path / name), make)
            for name, make in (('at_frame', at_frame), ('removed', _clean_labels), ('smeared', smeared))}
    score = {mode: {k: estimate_label_quality(*args, d, cfg=QualityConfig(dynamic=mode))['score']
                    for k, d in sets.items()} for mode in ('all', 'own_frame', 'exclude')}
    assert abs(score['all']['at_frame'] - score['all']['removed']) < 0.005
    assert score['all']['smeared'] > score['all']['at_frame'] + 0.01
    assert score['own_frame']['at_frame'] > score['own_frame']['removed'] + 0.02
    assert score['own_frame']['at_frame'] > score['own_frame']['smeared'] + 0.02
    ex = list(score['exclude'].values())
    assert max(ex) - min(ex) < 0.01, score['exclude']
    with pytest.raises(ValueError, match='dynamic'):
        QualityConfig(dynamic='some')
