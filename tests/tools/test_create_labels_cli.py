"""tools/create_shelfocc_labels.py: resume, overwrite, ablation flags and bad input."""
import json
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from shelfocc.fileio import load_labels, save_depth, save_semantics, write_pickle

from ..labelgen import toy_scene as ts

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOOL = os.path.join(REPO, 'tools', 'create_shelfocc_labels.py')


def _cli(root, out, *extra):
    cmd = [sys.executable, TOOL, '--data-root', str(root), '--info-file', str(root / 'infos.pkl'),
           '--depth-root', str(root / 'depth'), '--semantic-root', str(root / 'sem'), '--out-dir', str(out),
           '--quiet', *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope='module')
def two_scenes(tmp_path_factory):
    root = tmp_path_factory.mktemp('in')
    a = ts.make_scene(str(root), n_frames=2, scene='sa')
    infos_a = pickle.load(open(a, 'rb'))['data_list']
    ts.make_scene(str(root), n_frames=2, scene='sb', with_car=True)
    infos_b = pickle.load(open(a, 'rb'))['data_list']
    write_pickle(a, {'metainfo': {}, 'data_list': infos_a + infos_b})
    return root


def _status(out, scene):
    return json.load(open(os.path.join(out, 'status', f'{scene}.json')))


def test_run_resume_overwrite(two_scenes, tmp_path):
    out = tmp_path / 'out'
    r = _cli(two_scenes, out)
    assert r.returncode == 0, r.stderr
    assert 'finished: 2' in r.stdout
    lab = load_labels(str(out / 'gts' / 'sb' / 'sb-001' / 'labels.npz'))
    assert lab['semantics'].shape == (200, 200, 16) and lab['semantics'].dtype == np.uint8
    infos = pickle.load(open(out / 'shelfocc_infos.pkl', 'rb'))
    assert [i['occ_path'] for i in infos['data_list']][:1] == ['gts/sa/sa-000']
    meta = json.load(open(out / 'meta.json'))
    assert meta['config']['temporal'] is True and meta['scenes_finished'] == ['sa', 'sb']
    # resume: complete scenes are skipped; a scene with a missing label file is redone
    os.remove(out / 'gts' / 'sa' / 'sa-001' / 'labels.npz')
    r = _cli(two_scenes, out)
    assert 'finished: 1, skipped (complete): 1' in r.stdout, r.stdout
    assert os.path.isfile(out / 'gts' / 'sa' / 'sa-001' / 'labels.npz')
    r = _cli(two_scenes, out, '--overwrite', '--scenes', 'sb')
    assert 'finished: 1, skipped (complete): 0' in r.stdout
    # another configuration into the same folder is refused
    r = _cli(two_scenes, out, '--no-temporal')
    assert r.returncode == 2 and 'another configuration' in r.stderr
    assert not [f for _, _, fs in os.walk(out) for f in fs if f.endswith('.tmp')]


def test_ablation_flags_change_config(two_scenes, tmp_path):
    out = tmp_path / 'abl'
    r = _cli(two_scenes, out, '--no-temporal', '--no-dynamic', '--no-conf-filter', '--scenes', 'sa',
             '--cfg-options', 'voting.min_points=2')
    assert r.returncode == 0, r.stderr
    cfg = json.load(open(out / 'meta.json'))['config']
    assert cfg['temporal'] is False and cfg['dynamic']['enabled'] is False
    assert cfg['conf_filter']['enabled'] is False and cfg['voting']['min_points'] == 2


def _broken_copy(src, dst, edit):
    """Copy the toy inputs and apply ``edit(root)``."""
    import shutil
    shutil.copytree(src, dst)
    edit(dst)
    return dst


def _cache(root, kind, scene, cam, f):
    ext = '.npz' if kind == 'depth' else '.png'
    return root / kind / 'samples' / cam / f'{scene}_{cam}_{f}{ext}'


@pytest.mark.parametrize('case,needle', [
    ('missing_depth', 'depth file not found'),
    ('shape_mismatch', 'both must match'),
    ('int_depth', 'dtype'),
    ('bad_class', 'class ids [20]'),
    ('corrupt_png', 'unreadable semantic PNG'),
])
def test_bad_cache_files_fail_the_scene_with_a_clear_error(two_scenes, tmp_path, case, needle):
    def edit(root):
        d = _cache(root, 'depth', 'sb', 'CAM_FRONT', 1)
        s = _cache(root, 'sem', 'sb', 'CAM_FRONT', 1)
        if case == 'missing_depth':
            os.remove(d)
        elif case == 'shape_mismatch':
            save_semantics(str(s), np.zeros((10, 10), np.uint8))
        elif case == 'int_depth':
            np.savez(str(d), depth=np.ones((ts.H, ts.W), np.int32))
        elif case == 'bad_class':
            save_semantics(str(s), np.full((ts.H, ts.W), 20, np.uint8))
        elif case == 'corrupt_png':
            s.write_bytes(b'not a png')
    root = _broken_copy(two_scenes, tmp_path / 'in', edit)
    out = tmp_path / 'out'
    r = _cli(root, out)
    assert r.returncode == 1
    assert needle in r.stderr and 'sb' in r.stderr and 'CAM_FRONT' in r.stderr, r.stderr
    st = _status(out, 'sb')
    assert st['state'] == 'failed' and 'sb-001' in st['error']
    assert _status(out, 'sa')['state'] == 'finished'          # the other scene is unaffected
    infos = pickle.load(open(out / 'shelfocc_infos.pkl', 'rb'))['data_list']
    assert {i['scene_name'] for i in infos} == {'sa'}           # failed scenes are not offered for training


@pytest.mark.parametrize('case,needle', [
    ('singular_k', 'cam2img'),
    ('nan_pose', 'ego2global'),
    ('no_cameras', 'no cameras'),
    ('no_scene', 'scene_name'),
    ('dup_token', 'duplicate token'),
])
def test_bad_infos_are_refused_before_any_work(two_scenes, tmp_path, case, needle):
    def edit(root):
        data = pickle.load(open(root / 'infos.pkl', 'rb'))
        info = data['data_list'][1]
        if case == 'singular_k':
            info['images']['CAM_FRONT']['cam2img'] = np.zeros((3, 3)).tolist()
        elif case == 'nan_pose':
            info['ego2global'] = np.full((4, 4), np.nan).tolist()
        elif case == 'no_cameras':
            info['images'] = {}
        elif case == 'no_scene':
            del info['scene_name']
        elif case == 'dup_token':
            info['token'] = data['data_list'][0]['token']
        write_pickle(str(root / 'infos.pkl'), data)
    root = _broken_copy(two_scenes, tmp_path / 'in', edit)
    r = _cli(root, tmp_path / 'out')
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not os.path.exists(tmp_path / 'out' / 'gts')


def test_nan_and_inf_depth_are_invalid_pixels(two_scenes, tmp_path):
    def edit(root):
        d = _cache(root, 'depth', 'sa', 'CAM_FRONT', 0)
        depth = np.load(d)['depth']
        depth[:20] = np.nan
        depth[20:40] = np.inf
        save_depth(str(d), depth)
    root = _broken_copy(two_scenes, tmp_path / 'in', edit)
    r = _cli(root, tmp_path / 'out', '--scenes', 'sa')
    assert r.returncode == 0, r.stderr


def test_workers_give_the_same_labels(two_scenes, tmp_path):
    serial, parallel = tmp_path / 'serial', tmp_path / 'parallel'
    assert _cli(two_scenes, serial).returncode == 0
    r = _cli(two_scenes, parallel, '--workers', '2')
    assert r.returncode == 0 and 'finished: 2' in r.stdout, r.stderr
    for scene, n in (('sa', 2), ('sb', 2)):
        for f in range(n):
            a = load_labels(str(serial / 'gts' / scene / f'{scene}-{f:03d}' / 'labels.npz'))
            b = load_labels(str(parallel / 'gts' / scene / f'{scene}-{f:03d}' / 'labels.npz'))
            assert all(np.array_equal(a[k], b[k]) for k in a)
    assert pickle.load(open(serial / 'shelfocc_infos.pkl', 'rb'))['data_list'] == \
        pickle.load(open(parallel / 'shelfocc_infos.pkl', 'rb'))['data_list']


@pytest.mark.parametrize('extra,needle', [
    (['--cfg-options', 'conf_filter.min_points=abc'],
     "error: --cfg-options: conf_filter.min_points must be an integer, got 'abc' (str)"),
    (['--cfg-options', 'conf_filter.band_rel=wide'],
     "error: --cfg-options: conf_filter.band_rel must be a number, got 'wide' (str)"),
    (['--cfg-options', 'temporal=3'], 'error: --cfg-options: temporal must be true or false, got 3 (int)'),
    (['--cfg-options', 'conf_filter.min_pointz=2'],
     'error: --cfg-options: unknown config key conf_filter.min_pointz; known keys of conf_filter: enabled,'),
    (['--cfg-options', 'nope=1'], 'error: --cfg-options: unknown config key nope; known keys at the top level:'),
    (['--workers', '0'], 'error: --workers must be at least 1, got 0'),
])
def test_bad_options_are_refused_with_the_key_named(two_scenes, tmp_path, extra, needle):
    r = _cli(two_scenes, tmp_path / 'out', *extra)
    assert r.returncode == 2 and r.stderr.startswith(needle), r.stderr
    assert "'min_pointz'" not in r.stderr and '"' not in r.stderr.splitlines()[0]    # no stray quotes
    assert 'Traceback' not in r.stderr and not os.path.exists(tmp_path / 'out' / 'gts')


def test_missing_data_root_is_refused(two_scenes, tmp_path):
    cmd = [sys.executable, TOOL, '--data-root', str(tmp_path / 'no_such_root'), '--info-file',
           str(two_scenes / 'infos.pkl'), '--depth-root', str(two_scenes / 'depth'), '--semantic-root',
           str(two_scenes / 'sem'), '--out-dir', str(tmp_path / 'out'), '--quiet']
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and r.stderr.strip() == f'error: --data-root {tmp_path / "no_such_root"}: no such folder'


def test_all_nan_camera_is_warned_about(two_scenes, tmp_path):
    def edit(root):
        d = _cache(root, 'depth', 'sa', 'CAM_FRONT', 0)
        save_depth(str(d), np.full_like(np.load(d)['depth'], np.nan))
    root = _broken_copy(two_scenes, tmp_path / 'in', edit)
    r = _cli(root, tmp_path / 'out', '--scenes', 'sa')
    assert r.returncode == 0, r.stderr
    d = _cache(root, 'depth', 'sa', 'CAM_FRONT', 0)
    warned = [ln for ln in r.stderr.splitlines() if 'no valid depth pixel' in ln]
    assert warned and str(d) in warned[0] and 'CAM_FRONT' in warned[0], r.stderr
    assert all(str(_cache(root, 'depth', 'sa', 'CAM_FRONT', 1)) not in ln for ln in warned)   # only that one
