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



def test_exact_wall_is_kept_wherever_it_sits_in_its_voxel(tmp_path, monkeypatch):
    """At a quarter voxel, the point-wise test keeps an exact wall wherever the wall plane sits inside its
    voxels; read at the voxel centres, a wall near the back of its voxels lies more than a quarter voxel
    behind their centres, and the voxel-centre test drops it for some of the shifts. (The point-wise test
    falls back to the voxel centre where the field around a point is incomplete: the wall's edges.)"""
    tight = {'conf_filter': {'front_voxels': 0.25}}
    worst_voxel = 0.0
    for shift in (0.0, 0.13, 0.27):
        monkeypatch.setattr(ts, 'WALL_X', 36.1 + shift)
        root = tmp_path / f's{shift}'
        point, _ = _wall_rows(root / 'p', merge_overrides(tight, {'conf_filter': {'front_at': 'point'}}), 0.0)
        off, _ = _wall_rows(root / 'off', {'conf_filter': {'front_test': False}}, 0.0)
        voxel, _ = _wall_rows(root / 'v', merge_overrides(tight, {'conf_filter': {'front_at': 'voxel'}}), 0.0)
        assert point.sum() >= 0.9 * off.sum(), (shift, point.sum(), off.sum())
        worst_voxel = max(worst_voxel, 1 - voxel.sum() / off.sum())
    assert worst_voxel > 0.5, worst_voxel
