"""labelgen.quality: the GT-free estimate prefers clean labels to labels with floaters or missing surfaces."""
import os

import numpy as np

from shelfocc.core.grid import VoxelGrid
from shelfocc.fileio import save_labels
from shelfocc.labelgen.quality import estimate_label_quality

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
    # closed-form labels still lose precision on the grazing road (held-out rays skim the slab top)
    assert scores['clean']['score'] > 0.5
    assert scores['floaters']['score'] < scores['clean']['score'] - 0.1
    assert scores['removed']['score'] < scores['clean']['score'] - 0.1
    assert scores['floaters']['voxel_precision'] < scores['clean']['voxel_precision']
    assert scores['removed']['voxel_recall'] < scores['clean']['voxel_recall']
    assert scores['removed']['miss_rate'] > scores['clean']['miss_rate']
