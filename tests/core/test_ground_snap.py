"""Height-field prior on the ground (core/ground.py: snap_to_column_median) against hand-made columns,
and in the engine against the toy scene's road under depth noise."""
import zlib

import numpy as np
import pytest

from shelfocc.core.classes import CLASS_TO_ID
from shelfocc.core.ground import snap_to_column_median
from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.ablations import RELEASE_0_1_0
from shelfocc.labelgen.config import build_config, config_hash, merge_overrides
from shelfocc.labelgen.labeler import SceneLabeler
from tests.labelgen import toy_scene as ts


def test_columns_take_their_median_height():
    pts = np.array([
        [0.1, 0.1, 0.10], [0.2, 0.3, 0.15], [0.3, 0.2, 0.20], [0.35, 0.05, 0.55],   # column (0, 0): median 0.175
        [0.1, 0.1, 3.00],                                                          # same column, 2.8 m above
        [0.5, 0.1, 0.30], [0.6, 0.2, 0.40], [0.7, 0.3, 0.90],                      # column (1, 0): median 0.4
        [0.2, 0.2, 0.70],                                                          # not selected
    ], np.float32)
    sel = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0], bool)
    out = snap_to_column_median(pts, sel, cell=0.4, max_offset=0.8)
    # the column (0, 0) median over its five selected heights is 0.2; (1, 0)'s is 0.4
    assert out[:4, 2] == pytest.approx([0.2] * 4)
    assert out[4, 2] == pytest.approx(3.0)           # another surface: farther than max_offset, kept
    assert out[5:8, 2] == pytest.approx([0.4] * 3)
    assert out[8, 2] == pytest.approx(0.7)           # not a ground point
    assert np.array_equal(out[:, :2], pts[:, :2])    # only heights change
    assert np.array_equal(snap_to_column_median(pts, np.zeros(9, bool), 0.4, 0.8), pts)
    with pytest.raises(ValueError):
        snap_to_column_median(pts, sel[:-1], 0.4, 0.8)


def _brute_force_snap(pts, sel, cell, max_offset):
    out = pts.copy()
    cols = {}
    for i in np.flatnonzero(sel):
        cols.setdefault(tuple(np.floor(pts[i, :2].astype(np.float64) / cell).astype(int)), []).append(i)
    for members in cols.values():
        med = np.median(pts[members, 2].astype(np.float64))
        for i in members:
            if abs(float(pts[i, 2]) - med) <= max_offset:
                out[i, 2] = np.float32(med)
    return out


@pytest.mark.parametrize('far_outlier', [False, True])   # dense columns (counting sort) and sparse ones (argsort)
def test_column_medians_match_brute_force(far_outlier):
    rng = np.random.default_rng(7)
    pts = np.stack([rng.uniform(-2, 2, 3000), rng.uniform(-1, 3, 3000), rng.normal(0, 0.3, 3000)], 1)
    pts[::50, 2] += 2.0                                        # a second surface above some columns
    if far_outlier:
        pts[0, :2] = [5000.0, -4000.0]
    pts = pts.astype(np.float32)
    sel = rng.random(3000) < 0.8
    out = snap_to_column_median(pts, sel, cell=0.4, max_offset=0.8)
    assert np.array_equal(out, _brute_force_snap(pts, sel, 0.4, 0.8))


def _road_layers(root, overrides):
    def noisy(f, cam, depth, sem):
        rng = np.random.default_rng(zlib.crc32(f'{f}/{cam}'.encode()))
        return (depth * (1 + 0.08 * rng.standard_normal(depth.shape))).astype(np.float32), sem
    info = ts.make_scene(str(root), corrupt=noisy)
    _, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(root)).values()))
    sem = next(SceneLabeler(build_config(None, overrides), str(root / 'depth'), str(root / 'sem'))
               .label_scene(frames))[1]['semantics']
    return np.bincount(np.nonzero(sem == ts.ROAD)[2], minlength=16)


def test_noisy_road_is_one_layer_with_the_prior(tmp_path):
    on = _road_layers(tmp_path / 'on', {})
    off = _road_layers(tmp_path / 'off', {'ground': {'snap': False}})
    # the road z = 0 is the ego grid's layer 2 ([-0.2, 0.2) m)
    assert on[2] / on.sum() > 0.97, on
    assert on[2] / on.sum() > off[2] / off.sum() + 0.03, (on, off)
    assert on[2] >= 0.97 * off[2]   # the layer itself is kept


def test_ground_snap_is_hashed_only_when_on():
    assert config_hash(build_config(None, RELEASE_0_1_0)) == '901fb170ef86'  # 0.1.0
    assert config_hash(build_config(None, merge_overrides(RELEASE_0_1_0, {'ground': {'max_offset': 2.0}}))) \
        == '901fb170ef86'
    assert config_hash(build_config(None, merge_overrides(RELEASE_0_1_0, {'ground': {'snap': True}}))) \
        != '901fb170ef86'
    with pytest.raises(ValueError, match='ground'):
        build_config(None, {'ground': {'classes': ('road',)}})
    assert CLASS_TO_ID['sidewalk'] in [CLASS_TO_ID[c] for c in build_config(None).ground.classes]
