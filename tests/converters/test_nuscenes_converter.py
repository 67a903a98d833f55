"""nuScenes converter against the real raw tables of scene-0916 (../shared/realdata).

References are independent of the converter: matrices rebuilt from the raw JSON with pyquaternion,
the BEVDet infos of Occupancy-Vis (camera-time ego poses), and the annotation's own
``num_lidar_pts`` (points counted by nuScenes inside each box) for the LiDAR chain.
"""
import json
import os
import pickle

import numpy as np
import pytest

from shelfocc.converters import NuScenesConverterConfig, TableReader, build_infos, create_nuscenes_infos
from shelfocc.converters.nuscenes_converter import quaternion_to_matrix
from shelfocc.fileio import InputError
from tests._deps import require

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
REAL = os.path.join(os.path.dirname(REPO), 'shared', 'realdata')
NUS = os.path.join(REAL, 'nuScenes-Minimal-Visualization', 'data')
TABLES = os.path.join(NUS, 'v1.0-mini-extract')
BEVDET = os.path.join(REAL, 'Occupancy-Vis', 'demo_data', 'world-nuscenes_mini_infos_val.pkl')
SCENE = 'scene-0916'

pytestmark = pytest.mark.skipif(not os.path.isdir(TABLES), reason='real nuScenes tables absent')


@pytest.fixture(scope='module')
def infos(tmp_path_factory):
    out = tmp_path_factory.mktemp('nus')
    written = create_nuscenes_infos(NUS, 'v1.0-mini', str(out), table_dir=TABLES, scenes=[SCENE],
                                    cfg=NuScenesConverterConfig(max_sweeps=2, cam_sweeps=True))
    with open(written['val'], 'rb') as f:
        val = pickle.load(f)
    return written, val


def _raw(name):
    with open(os.path.join(TABLES, f'{name}.json')) as f:
        return {r['token']: r for r in json.load(f)}


def _ref_pose(rec):
    Quaternion = require('pyquaternion').Quaternion
    m = np.eye(4)
    m[:3, :3] = Quaternion(rec['rotation']).rotation_matrix
    m[:3, 3] = rec['translation']
    return m


def test_smoke_files_and_split(infos):
    written, val = infos
    assert set(written) == {'all', 'val'}          # scene-0916 is in mini_val
    assert val['metainfo']['split'] == 'val' and val['metainfo']['version'] == 'v1.0-mini'
    dl = val['data_list']
    assert len(dl) == 41
    assert [i['sample_idx'] for i in dl] == list(range(41))
    ts = [i['timestamp'] for i in dl]
    assert ts == sorted(ts) and len({i['token'] for i in dl}) == 41
    assert {i['scene_name'] for i in dl} == {SCENE}
    assert dl[0]['prev'] == '' and dl[-1]['next'] == ''
    assert all(a['next'] == b['token'] and b['prev'] == a['token'] for a, b in zip(dl, dl[1:]))
    assert all('occ_path' not in i for i in dl)     # no Occ3D GT in this extract


def test_calibration_and_poses_match_tables(infos):
    _, val = infos
    sd, cs, ep = _raw('sample_data'), _raw('calibrated_sensor'), _raw('ego_pose')
    for info in val['data_list']:
        lid = sd[info['lidar_points']['sample_data_token']]
        assert lid['sample_token'] == info['token'] and lid['is_key_frame']
        np.testing.assert_allclose(info['ego2global'], _ref_pose(ep[lid['ego_pose_token']]), atol=1e-12)
        np.testing.assert_allclose(info['lidar_points']['lidar2ego'],
                                   _ref_pose(cs[lid['calibrated_sensor_token']]), atol=1e-12)
        assert info['lidar_points']['lidar_path'] == lid['filename']
        for cam, c in info['images'].items():
            rec = sd[c['sample_data_token']]
            assert rec['sample_token'] == info['token'] and rec['is_key_frame']
            assert f'/{cam}/' in rec['filename'] and c['img_path'] == rec['filename']
            np.testing.assert_array_equal(c['cam2img'], cs[rec['calibrated_sensor_token']]['camera_intrinsic'])
            np.testing.assert_allclose(c['cam2ego'], _ref_pose(cs[rec['calibrated_sensor_token']]), atol=1e-12)
            np.testing.assert_allclose(c['ego2global'], _ref_pose(ep[rec['ego_pose_token']]), atol=1e-12)
            assert (c['height'], c['width'], c['timestamp']) == (900, 1600, rec['timestamp'])


def test_matches_bevdet_camera_time_infos(infos):
    if not os.path.isfile(BEVDET):
        pytest.skip('Occupancy-Vis infos absent')
    with open(BEVDET, 'rb') as f:
        ref = {i['token']: i for i in pickle.load(f)['infos']}
    _, val = infos
    for info in val['data_list']:
        r = ref[info['token']]
        assert r['occ_path'].endswith(f'gts/{SCENE}/{info["token"]}')
        np.testing.assert_allclose(np.array(info['ego2global'])[:3, 3], r['ego2global_translation'], atol=1e-9)
        np.testing.assert_allclose(info['lidar_points']['lidar2ego'],
                                   _ref_pose(dict(rotation=r['lidar2ego_rotation'],
                                                  translation=r['lidar2ego_translation'])), atol=1e-9)
        for cam, c in info['images'].items():
            rc = r['cams'][cam]
            assert c['sample_data_token'] == rc['sample_data_token'] and c['timestamp'] == rc['timestamp']
            np.testing.assert_allclose(c['cam2img'], rc['cam_intrinsic'], atol=1e-9)
            np.testing.assert_allclose(c['cam2ego'], _ref_pose(dict(rotation=rc['sensor2ego_rotation'],
                                       translation=rc['sensor2ego_translation'])), atol=1e-9)
            np.testing.assert_allclose(c['ego2global'], _ref_pose(dict(rotation=rc['ego2global_rotation'],
                                       translation=rc['ego2global_translation'])), atol=1e-9)
        # the camera-time pose differs from the LiDAR-time pose (the trap the contract avoids)
        front = np.array(info['images']['CAM_FRONT']['ego2global'])
        assert np.linalg.norm(front[:3, 3] - np.array(info['ego2global'])[:3, 3]) > 1e-3 or \
            info['images']['CAM_FRONT']['timestamp'] == info['timestamp']


def _points_in_box(pts_global, ann):
    Quaternion = require('pyquaternion').Quaternion
    box2global = np.eye(4)
    box2global[:3, :3] = Quaternion(ann['rotation']).rotation_matrix
    box2global[:3, 3] = ann['translation']
    local = (pts_global - box2global[:3, 3]) @ box2global[:3, :3]
    width, length, height = ann['size']            # nuScenes box size order: w, l, h
    return np.all(np.abs(local) <= np.array([length, width, height]) / 2, axis=1)


def test_lidar_projects_into_images_and_onto_objects(infos):
    _, val = infos
    anns = [a for a in _raw('sample_annotation').values()]
    checked = 0
    for info in val['data_list']:
        path = os.path.join(NUS, info['lidar_points']['lidar_path'])
        if not os.path.isfile(path):
            continue
        pts = np.fromfile(path, dtype=np.float32).reshape(-1, 5)[:, :3].astype(np.float64)
        lidar2global = np.array(info['ego2global']) @ np.array(info['lidar_points']['lidar2ego'])
        pg = pts @ lidar2global[:3, :3].T + lidar2global[:3, 3]
        # LiDAR chain: nuScenes' own per-box point counts are reproduced
        mine = [a for a in anns if a['sample_token'] == info['token'] and a['num_lidar_pts'] >= 20]
        assert len(mine) >= 3
        on_objects = np.zeros(len(pg), dtype=bool)
        for a in mine:
            inside = _points_in_box(pg, a)
            assert abs(int(inside.sum()) - a['num_lidar_pts']) <= max(2, 0.05 * a['num_lidar_pts'])
            on_objects |= inside
        # camera chain: every point ahead of some camera lands inside that camera's image,
        # and the object points are seen by some camera
        seen = np.zeros(len(pg), dtype=bool)
        for cam, c in info['images'].items():
            g2c = np.linalg.inv(np.array(c['ego2global']) @ np.array(c['cam2ego']))
            pc = pg @ g2c[:3, :3].T + g2c[:3, 3]
            z = pc[:, 2]
            with np.errstate(divide='ignore', invalid='ignore'):
                uv = pc @ np.array(c['cam2img']).T
                uv = uv[:, :2] / uv[:, 2:]
            inside = (z > 1) & (uv[:, 0] >= 0) & (uv[:, 0] < c['width']) & (uv[:, 1] >= 0) & (uv[:, 1] < c['height'])
            assert inside.sum() > 2000, cam
            seen |= inside
        far = np.linalg.norm(pts[:, :2], axis=1) > 3
        assert seen[far].mean() > 0.7      # 6 cameras: all azimuths, but a narrower vertical FoV
        assert seen[on_objects].mean() > 0.75  # objects right beside the car sit below the FoV
        checked += 1
    assert checked == 3


def test_builtin_reader_api_and_errors(tmp_path):
    nusc = TableReader(TABLES)
    scene = next(s for s in nusc.scene if s['name'] == SCENE)
    first = nusc.get('sample', scene['first_sample_token'])
    assert set(first['data']) >= {'LIDAR_TOP', 'CAM_FRONT', 'CAM_BACK'}
    with pytest.raises(InputError, match='sample_data'):
        nusc.get('sample_data', 'nope')
    with pytest.raises(InputError, match='scene-9999'):
        build_infos(nusc, NUS, 'v1.0-mini', scenes=['scene-9999'])
    with pytest.raises(InputError, match='scene.json'):
        TableReader(str(tmp_path))


def test_sweeps_are_previous_non_keyframes(infos):
    _, val = infos
    sd = _raw('sample_data')
    info = val['data_list'][5]
    sweeps = info['lidar_sweeps']
    assert len(sweeps) == 2
    tok = info['lidar_points']['sample_data_token']
    for s in sweeps:                                 # newest first, following the prev chain
        tok = sd[tok]['prev']
        assert s['sample_data_token'] == tok and not sd[tok]['is_key_frame']
        assert s['timestamp'] < info['timestamp']
    assert len(info['cam_sweeps']['CAM_FRONT']) == 2


def test_quaternion_closed_form():
    # 90 deg about z: (w, x, y, z) = (cos 45, 0, 0, sin 45)
    r = quaternion_to_matrix([np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
    np.testing.assert_allclose(r, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    with pytest.raises(ValueError, match='unit'):
        quaternion_to_matrix([1, 1, 0, 0])


def test_devkit_and_builtin_reader_agree(tmp_path):
    """With the four missing tables stubbed (in tmp), nuscenes-devkit loads; both give the same infos."""
    require('nuscenes')
    import shutil
    tables = tmp_path / 'v1.0-mini'
    shutil.copytree(TABLES, tables)
    scenes = json.loads((tables / 'scene.json').read_text())
    logs = [dict(token=s['log_token'], logfile='', vehicle='', date_captured='', location='unknown') for s in scenes]
    (tables / 'log.json').write_text(json.dumps(logs))
    (tables / 'map.json').write_text(json.dumps([dict(token='m', log_tokens=[lg['token'] for lg in logs],
                                                      category='semantic_prior', filename='')]))
    for t in ('attribute', 'visibility'):
        (tables / f'{t}.json').write_text('[]')
    from shelfocc.converters import load_tables
    dev = load_tables(str(tmp_path), 'v1.0-mini')
    assert type(dev).__name__ == 'NuScenes'
    own = load_tables(str(tmp_path), 'v1.0-mini', use_devkit=False)
    assert isinstance(own, TableReader)
    cfg = NuScenesConverterConfig(max_sweeps=1)
    a = build_infos(dev, str(tmp_path), 'v1.0-mini', cfg, scenes=[SCENE], progress=False)
    b = build_infos(own, str(tmp_path), 'v1.0-mini', cfg, scenes=[SCENE], progress=False)
    assert pickle.dumps(a) == pickle.dumps(b)


def test_check_files_names_the_missing_file():
    nusc = TableReader(TABLES)
    with pytest.raises(InputError, match=r'file .*samples/.* not found'):
        build_infos(nusc, NUS, 'v1.0-mini', NuScenesConverterConfig(check_files=True), scenes=[SCENE],
                    progress=False)


def test_occ_path_only_where_gt_exists(tmp_path):
    nusc = TableReader(TABLES)
    scene = next(s for s in nusc.scene if s['name'] == SCENE)
    token = scene['first_sample_token']
    gt = tmp_path / 'gts' / SCENE / token
    gt.mkdir(parents=True)
    (gt / 'labels.npz').write_bytes(b'')
    infos = build_infos(nusc, str(tmp_path), 'v1.0-mini', scenes=[SCENE], progress=False)['val']
    with_occ = [i for i in infos if 'occ_path' in i]
    assert len(with_occ) == 1 and with_occ[0]['token'] == token
    assert with_occ[0]['occ_path'] == f'gts/{SCENE}/{token}'


def test_infos_parse_with_the_engine_and_cache_enumeration(infos):
    from shelfocc.fileio.infos import group_scenes
    from shelfocc.foundation import image_records
    _, val = infos
    frames = group_scenes(val['data_list'], NUS, where='val.pkl')[SCENE]
    assert len(frames) == 41 and all(len(f.cameras) == 6 for f in frames)
    recs = image_records(val['data_list'], NUS)
    assert len(recs) == 246 and recs[0].rel.startswith('samples/CAM_')
    info = val['data_list'][0]
    cam = info['images'][recs[0].camera]
    np.testing.assert_allclose(recs[0].cam2global, np.array(cam['ego2global']) @ np.array(cam['cam2ego']))
