"""``conf_filter.front_test``: static points a voxel or more in front of the consensus surface of all rays are
dropped; the toy scene's wall (closed-form depth) under depth noise, against the exact wall's voxels."""
import zlib

import numpy as np
import pytest

from shelfocc.fileio.infos import group_scenes, load_infos
from shelfocc.labelgen.ablations import RELEASE_0_1_0
from shelfocc.labelgen.config import build_config, config_hash, merge_overrides
from shelfocc.labelgen.labeler import SceneLabeler

from . import toy_scene as ts


def _wall_rows(root, overrides, sigma):
    def noisy(f, cam, depth, sem):
        rng = np.random.default_rng(zlib.crc32(f'{f}/{cam}/{sigma}'.encode()))
        return (depth * (1 + sigma * rng.standard_normal(depth.shape))).astype(np.float32), sem
    info = ts.make_scene(str(root), n_frames=6, corrupt=noisy if sigma else None)
    _, infos = load_infos(info)
    frames = next(iter(group_scenes(infos, str(root)).values()))
    lab = SceneLabeler(build_config(None, overrides), str(root / 'depth'), str(root / 'sem'))
    frame, labels, stats = next(lab.label_scene(frames))
    xs = np.nonzero(labels['semantics'] == ts.WALL)[0]
    return np.bincount(xs, minlength=200), stats


def test_noise_in_front_of_the_wall_is_dropped(tmp_path):
    exact, _ = _wall_rows(tmp_path / 'exact', {}, 0.0)
    wall = np.flatnonzero(exact > 0.1 * exact.max())
    on, stats = _wall_rows(tmp_path / 'on', {}, 0.05)
    off, _ = _wall_rows(tmp_path / 'off', {'conf_filter': {'front_test': False}}, 0.05)
    assert stats['front_dropped'] > 0
    # wall voxels more than one row in front of the exact wall's rows (towards the cameras, lower x)
    front_on, front_off = on[:wall.min() - 1].sum(), off[:wall.min() - 1].sum()
    assert front_on < 0.5 * front_off, (front_on, front_off)
    # the wall's own rows stay
    assert on[wall].sum() >= 0.9 * off[wall].sum(), (on[wall], off[wall])


def test_exact_wall_is_kept(tmp_path):
    on, stats = _wall_rows(tmp_path / 'on', {}, 0.0)
    off, _ = _wall_rows(tmp_path / 'off', {'conf_filter': {'front_test': False}}, 0.0)
    assert on.sum() >= 0.98 * off.sum(), (on.sum(), off.sum())


def test_front_test_hash_and_validation():
    assert config_hash(build_config(None, merge_overrides(RELEASE_0_1_0, {'conf_filter': {'front_voxels': 2.0}}))) \
        == '901fb170ef86'
    assert config_hash(build_config(None, {'conf_filter': {'front_voxels': 2.0}})) != config_hash(build_config(None))
    with pytest.raises(ValueError, match='front_voxels'):
        build_config(None, {'conf_filter': {'front_voxels': 0.0}})
