"""tools/check_data.py: each planted trap is flagged on a clean synthetic info set, nothing on the clean
set or on real nuScenes infos."""
import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from shelfocc.converters.checks import check_frames, name_heading, normalize_infos
from shelfocc.fileio import write_pickle
from shelfocc.fileio.infos import load_infos
from shelfocc.synthetic import SyntheticConfig, build_frame_info
from shelfocc.synthetic.scene import SyntheticScene

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOOL = os.path.join(REPO, 'tools', 'check_data.py')
CAMS = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT', 'CAM_BACK_RIGHT')
#: the synthetic rig's mounting heights (synthetic/cameras.py RIG, in CAMS order)
HEIGHTS = (1.51, 1.50, 1.51, 1.58, 1.59, 1.56)


@pytest.fixture(scope='module')
def good():
    """Six keyframes of the synthetic sequence, all six cameras (infos only, nothing rendered)."""
    cfg = SyntheticConfig(num_frames=6)
    scene = SyntheticScene(cfg, 0)
    return [build_frame_info(cfg, scene, 0, k, k) for k in range(cfg.num_frames)]


def _warnings(infos):
    report = check_frames(normalize_infos(infos))
    warns = [f for f in report['findings'] if f['level'] == 'warn']
    assert report['warnings'] == len(warns)
    return warns


def _camera(f):
    return f['where'].split('camera ')[-1] if 'camera ' in f['where'] else None


def _edit_cams(infos, fn):
    out = copy.deepcopy(infos)
    for info in out:
        for cam, ci in info['images'].items():
            ci['cam2ego'] = fn(cam, np.asarray(ci['cam2ego'], dtype=float)).tolist()
    return out


def _opengl(c2e):
    """The mount as an OpenGL camera matrix (y up, z back): the OpenCV y and z columns negated."""
    c2e = c2e.copy()
    c2e[:3, 1:3] *= -1
    return c2e


def test_clean_set_has_no_warning(good):
    assert _warnings(good) == []


def test_name_heading():
    assert name_heading('CAM_FRONT') == 0 and name_heading('CAM_BACK') == 180
    assert name_heading('CAM_FRONT_LEFT') == pytest.approx(45) and name_heading('rear_right') == pytest.approx(-135)
    assert name_heading('cam0') is None and name_heading('left_right') is None


def test_flipped_axes_all_cameras(good):
    warns = _warnings(_edit_cams(good, lambda cam, m: _opengl(m)))
    for cam in CAMS:
        msgs = [f['message'] for f in warns if _camera(f) == cam and f['check'] == 'axes']
        assert any("'down' axis (OpenCV y) is 1" in m for m in msgs), (cam, msgs)   # ~180 deg off
        assert any('looks into the rig' in m for m in msgs), (cam, msgs)


def test_flipped_axes_one_camera(good):
    warns = _warnings(_edit_cams(good, lambda cam, m: _opengl(m) if cam == 'CAM_FRONT' else m))
    assert {_camera(f) for f in warns} == {'CAM_FRONT'}
    assert {'axes', 'names'} <= {f['check'] for f in warns}
    # looking backwards from (1.70, 0.02) with a 65 deg field of view, it sees CAM_BACK at (0.03, 0.00), 1 deg
    # off its axis; CAM_BACK_LEFT / _RIGHT at (1.04, +-0.48) are 35 deg off, outside its half-width of 32 deg
    assert {f['values']['other'] for f in warns if f['check'] == 'centres'} == {'CAM_BACK'}


@pytest.mark.parametrize('pair', [('CAM_FRONT', 'CAM_BACK'), ('CAM_FRONT_LEFT', 'CAM_BACK_RIGHT')])
def test_swapped_cam2ego(good, pair):
    a, b = pair
    mounts = {cam: np.asarray(ci['cam2ego']) for cam, ci in good[0]['images'].items()}
    swap = {a: mounts[b], b: mounts[a]}
    warns = _warnings(_edit_cams(good, lambda cam, m: swap.get(cam, m)))
    assert {(f['check'], _camera(f)) for f in warns} == {('names', a), ('names', b)}


@pytest.mark.parametrize('dz', [1.0, -1.0])
def test_z_off_by_a_metre(good, dz):
    def shift(cam, m):
        m = m.copy()
        m[2, 3] += dz
        return m
    warns = _warnings(_edit_cams(good, shift))
    assert [f['check'] for f in warns] == ['ground']
    road = float(np.median(HEIGHTS)) + dz - 1.55     # cameras 1.55 m above the road
    assert warns[0]['values']['implied_road_z'] == pytest.approx(road, abs=1e-9)
    assert warns[0]['values']['implied_road_layer'] == int(np.floor((road + 1.0) / 0.4))


def test_reversed_time(good):
    bad = copy.deepcopy(good)
    ts = [i['timestamp'] for i in good]
    t0, t1 = min(ts), max(ts)
    for info in bad:
        info['timestamp'] = t0 + t1 - info['timestamp']
        for ci in info['images'].values():
            ci['timestamp'] = t0 + t1 - ci['timestamp']
    warns = _warnings(bad)
    checks = {(f['check'], f['values'].get('count')) for f in warns}
    assert ('time', 5) in checks                      # all 5 steps go back in file order
    assert ('motion', 5) in checks                    # in time order the ego drives backwards
    assert any('backwards' in f['message'] for f in warns)


def test_sideways_ego_frame(good):
    """An ego frame turned by 90 degrees about z (cameras unchanged in the world): the ego moves along -y."""
    rz = np.array([[0.0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    bad = copy.deepcopy(good)
    for info in bad:
        info['ego2global'] = (np.asarray(info['ego2global']) @ rz).tolist()
        for ci in info['images'].values():
            ci['ego2global'] = (np.asarray(ci['ego2global']) @ rz).tolist()
            ci['cam2ego'] = (rz.T @ np.asarray(ci['cam2ego'])).tolist()
    warns = _warnings(bad)
    assert any(f['check'] == 'motion' and 'sideways' in f['message'] and f['values']['count'] == 5 for f in warns)


def test_cli(good, tmp_path):
    clean, trap = tmp_path / 'clean.pkl', tmp_path / 'trap.pkl'
    write_pickle(str(clean), dict(metainfo={}, data_list=good))
    write_pickle(str(trap), dict(metainfo={}, data_list=_edit_cams(good, lambda cam, m: _opengl(m))))
    r = subprocess.run([sys.executable, TOOL, '--info-file', str(clean), '--out-dir', str(tmp_path / 'c'),
                        '--strict'], capture_output=True, text=True)
    assert r.returncode == 0 and '0 warning(s) over 6 frames' in r.stdout, r.stdout + r.stderr
    for name in ('rig_bev.png', 'rig_side.png', 'trajectory.png'):
        with open(tmp_path / 'c' / name, 'rb') as f:
            assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    r = subprocess.run([sys.executable, TOOL, '--info-file', str(trap), '--out-dir', str(tmp_path / 't'), '--strict',
                        '--data-root', str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 1 and 'WARNING [axes] scene synth-0000, camera CAM_BACK:' in r.stdout
    assert '36 of 36 images not found' in r.stdout      # 6 frames x 6 cameras, none written
    assert '## Warnings' in (tmp_path / 't' / 'report.md').read_text()


@pytest.mark.parametrize('rel', ['mmdetection3d/demo/data/nuscenes/n015-2018-07-24-11-22-45+0800.pkl',
                                 'Occupancy-Vis/demo_data/world-nuscenes_mini_infos_val.pkl'])
def test_real_nuscenes_has_no_warning(realdata, rel):
    path = os.path.join(realdata, rel)
    if not os.path.isfile(path):
        pytest.skip(f'{path} is absent')
    _, infos = load_infos(path)
    report = check_frames(normalize_infos(infos))
    assert [f['message'] for f in report['findings'] if f['level'] == 'warn'] == []
    ground = [f for f in report['findings'] if f['check'] == 'ground']
    assert all(-0.2 < f['values']['implied_road_z'] < 0.2 for f in ground)   # nuScenes: road at ego z ~ 0
