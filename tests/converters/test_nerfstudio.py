"""nerfstudio transforms.json -> infos: hand-made poses, bad input, and a synthetic round trip through
the label engine that must give the labels of the synthetic sequence's own infos."""
import copy
import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from shelfocc.converters.checks import check_frames, normalize_infos
from shelfocc.converters.nerfstudio import NerfstudioConverterConfig, build_infos, create_nerfstudio_infos
from shelfocc.fileio import InputError, load_labels, load_pickle, write_pickle
from shelfocc.fileio.infos import group_scenes
from shelfocc.synthetic import INFO_STEM, SyntheticConfig, generate
from shelfocc.synthetic import cameras as synth_cameras
from shelfocc.synthetic.nerfstudio_export import export_scene

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOOL = os.path.join(REPO, 'tools', 'create_data.py')

# A forward camera 1.5 m ahead of and 1.5 m above the ego origin, written by hand in both conventions.
# OpenCV mount: right = ego -y, down = ego -z, forward = ego +x (columns).
CAM2EGO_FRONT = [[0, 0, 1, 1.5], [-1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]]
# A left camera: forward = ego +y, right = ego +x, down = ego -z, at (0.5, 0.8, 1.5).
CAM2EGO_LEFT = [[1, 0, 0, 0.5], [0, 0, 1, 0.8], [0, -1, 0, 1.5], [0, 0, 0, 1]]
# Ego pose: at (10, 5, 0), heading along world +y (yaw 90 degrees).
EGO2GLOBAL = [[0, -1, 0, 10], [1, 0, 0, 5], [0, 0, 1, 0], [0, 0, 0, 1]]
# The front camera in the world, OpenGL axes: x right = world +x, y up = world +z, z back = world -y;
# centre = ego2global @ (1.5, 0, 1.5) = (10, 6.5, 1.5).
C2W_GL_FRONT = [[1, 0, 0, 10], [0, 0, -1, 6.5], [0, 1, 0, 1.5], [0, 0, 0, 1]]
# The left camera: forward = world -x, right = world +y, up = world +z, back = world +x;
# centre = (10 - 0.8, 5 + 0.5, 1.5).
C2W_GL_LEFT = [[0, 0, 1, 9.2], [1, 0, 0, 5.5], [0, 1, 0, 1.5], [0, 0, 0, 1]]


def _meta(**top):
    frames = []
    for k in range(2):
        shift = np.eye(4)
        shift[1, 3] = 2.0 * k            # the ego drives 2 m along world +y (its own +x) per keyframe
        for cam, c2w in (('front', C2W_GL_FRONT), ('left', C2W_GL_LEFT)):
            frames.append(dict(file_path=f'images/{cam}/{k:04d}.jpg', transform_matrix=(shift @ c2w).tolist(),
                               camera=cam, timestamp=100.0 + 0.5 * k, frame=k))
    meta = dict(scene_name='hand', fl_x=500.0, fl_y=501.0, cx=320.0, cy=240.5, w=640, h=480,
                rig={'front': dict(cam2ego=CAM2EGO_FRONT), 'left': dict(cam2ego=CAM2EGO_LEFT)}, frames=frames)
    meta.update(top)
    return meta


def test_hand_made_poses():
    out = build_infos(_meta(), '/data/hand', path='/data/hand/transforms.json')
    infos = out['all']
    assert list(out) == ['all'] and len(infos) == 2
    for k, info in enumerate(infos):
        want = np.array(EGO2GLOBAL, dtype=float)
        want[1, 3] += 2.0 * k
        np.testing.assert_allclose(info['ego2global'], want, atol=1e-12)
        for cam, c2e in (('front', CAM2EGO_FRONT), ('left', CAM2EGO_LEFT)):
            ci = info['images'][cam]
            np.testing.assert_allclose(ci['ego2global'], want, atol=1e-12)
            assert ci['cam2ego'] == np.asarray(c2e, dtype=float).tolist()
            assert ci['cam2img'] == [[500.0, 0.0, 320.0], [0.0, 501.0, 240.5], [0.0, 0.0, 1.0]]
            assert ci['img_path'] == f'images/{cam}/{k:04d}.jpg' and (ci['height'], ci['width']) == (480, 640)
            assert ci['timestamp'] == 100_000_000 + 500_000 * k
        assert info['timestamp'] == 100_000_000 + 500_000 * k and info['scene_name'] == 'hand'
        assert 'occ_path' not in info
    assert infos[0]['next'] == infos[1]['token'] and infos[1]['prev'] == infos[0]['token']
    assert infos[0]['token'] != infos[1]['token']
    # deterministic tokens; given sample tokens win
    assert build_infos(_meta(), '/data/hand')['all'][0]['token'] == infos[0]['token']
    meta = _meta()
    for f in meta['frames']:
        f['sample_token'] = f'tok{f["frame"]}'
    assert [i['token'] for i in build_infos(meta, '/data/hand')['all']] == ['tok0', 'tok1']
    # the engine's own parser accepts the infos; the forward camera's optical axis is ego +x
    frames = group_scenes(infos, '/data/hand')['hand']
    cam = frames[0].cameras[0]
    np.testing.assert_allclose(cam.cam2global[:3, 2], [0, 1, 0], atol=1e-12)  # world +y = ego +x
    assert cam.rel_path == 'images/front/0000.jpg'


def test_per_frame_intrinsics_3x4_and_splits():
    meta = _meta()
    del meta['fl_x']
    for f in meta['frames']:
        f['fl_x'] = 400.0 + f['frame']
        f['transform_matrix'] = f['transform_matrix'][:3]
    meta['frames'].append(dict(meta['frames'][0], frame=2, timestamp=101.0))
    meta['frames'].append(dict(meta['frames'][1], frame=2, timestamp=101.0))
    infos = build_infos(meta, '/r')['all']
    assert [i['images']['left']['cam2img'][0][0] for i in infos] == [400.0, 401.0, 400.0]
    out = build_infos(meta, '/r', NerfstudioConverterConfig(split_by='interval', val_every=2))
    assert [len(out[s]) for s in ('all', 'train', 'val')] == [3, 2, 1]
    assert out['val'][0]['token'] == infos[1]['token'] and out['val'][0]['sample_idx'] == 0
    meta['val_filenames'] = ['images/front/0001.jpg', 'images/left/0001.jpg']
    meta['train_filenames'] = ['images/front/0000.jpg', 'images/left/0000.jpg']
    out = build_infos(meta, '/r', NerfstudioConverterConfig(split_by='filenames'))
    assert [i['token'] for i in out['val']] == [infos[1]['token']]
    assert [i['token'] for i in out['train']] == [infos[0]['token'], infos[2]['token']]
    meta['val_filenames'] = ['images/front/0001.jpg']
    with pytest.raises(InputError, match='keyframe 1: its images are in different splits'):
        build_infos(meta, '/r', NerfstudioConverterConfig(split_by='filenames'))
    # a bare file name stays relative to the root (not the engine's samples/{cam} prefix): caches key on it
    meta = _meta()
    meta['frames'][0]['file_path'] = 'f0.jpg'
    meta['frames'][1]['file_path'] = os.path.join('/r', 'sub', 'l0.jpg')      # absolute, under the root
    info = build_infos(meta, '/r')['all'][0]
    assert info['images']['front']['img_path'] == './f0.jpg' and info['images']['left']['img_path'] == 'sub/l0.jpg'
    cams = group_scenes([info], '/r')['hand'][0].cameras
    assert [c.rel_path for c in cams] == ['f0.jpg', 'sub/l0.jpg'] and cams[0].img_path == '/r/./f0.jpg'
    # the reference camera sets the sample's pose: 'left' gives the same ego pose here
    out = build_infos(_meta(), '/r', NerfstudioConverterConfig(ref_camera='left'))
    np.testing.assert_allclose(out['all'][0]['ego2global'], EGO2GLOBAL, atol=1e-12)


def _edit(fn):
    meta = _meta()
    fn(meta)
    return meta


BAD = {
    'missing_intrinsic': (lambda m: m.pop('fl_y'), r"frames\[0\] \(camera front\): missing key 'fl_y'"),
    'missing_frame_key': (lambda m: m['frames'][2].pop('timestamp'), r"frames\[2\]: missing key 'timestamp'"),
    'non_rigid': (lambda m: m['frames'][1].update(transform_matrix=np.diag([2.0, 2, 2, 1]).tolist()),
                  r"frames\[1\] \(camera left\): transform_matrix: .*not a proper rotation"),
    'reflection': (lambda m: m['frames'][3].update(transform_matrix=np.diag([1.0, 1, -1, 1]).tolist()),
                   r"frames\[3\] \(camera left\): transform_matrix"),
    'missing_camera': (lambda m: m['frames'].pop(3), r"keyframe 1 \(frames\[2\]\): misses camera\(s\) \['left'\]"),
    'duplicate_camera': (lambda m: m['frames'][1].update(camera='front'),
                         r"frames\[1\]: camera 'front' appears twice in keyframe 0 \(also frames\[0\]\)"),
    'unknown_camera': (lambda m: m['frames'][2].update(camera='rear'),
                       r"frames\[2\]: key 'camera' is 'rear', not a camera of the rig"),
    'no_rig': (lambda m: m.pop('rig'), "missing key 'rig'"),
    'bad_rig': (lambda m: m['rig']['left'].update(cam2ego=np.diag([1.0, 1, 1, 2]).tolist()),
                r"rig\['left'\]: cam2ego: bottom row"),
    'distortion': (lambda m: m.update(k1=0.1), r"frames\[0\] \(camera front\): key 'k1' is a non-zero distortion"),
    'fisheye': (lambda m: m.update(camera_model='OPENCV_FISHEYE'), 'not a pinhole model'),
    'outside_root': (lambda m: m['frames'][0].update(file_path='../x.jpg'), r"frames\[0\].*outside the root"),
    'frame_not_int': (lambda m: m['frames'][0].update(frame='0'), r"frames\[0\].*key 'frame' must be an integer"),
    'token_mismatch': (lambda m: m['frames'][0].update(sample_token='a'), 'disagree on sample_token'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_input(case):
    edit, msg = BAD[case]
    with pytest.raises(InputError, match=msg) as e:
        build_infos(_edit(edit), '/r', path='/r/transforms.json')
    assert str(e.value).startswith('/r/transforms.json: ')


def test_cli_writes_atomically_and_reports_errors(tmp_path):
    root = tmp_path / 'root'
    root.mkdir()
    (root / 'transforms.json').write_text(json.dumps(_meta()))
    out = tmp_path / 'out'
    r = subprocess.run([sys.executable, TOOL, 'nerfstudio', '--root', str(root), '--out-dir', str(out),
                        '--split-by', 'interval', '--val-every', '2'], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(out)) == [f'shelfocc_nerfstudio_infos_{s}.pkl' for s in ('all', 'train', 'val')]
    obj = load_pickle(str(out / 'shelfocc_nerfstudio_infos_all.pkl'))
    assert obj['metainfo']['dataset'] == 'nerfstudio' and obj['metainfo']['cameras'] == ['front', 'left']
    (root / 'transforms.json').write_text(json.dumps(_edit(lambda m: m['frames'].pop(0))))
    r = subprocess.run([sys.executable, TOOL, 'nerfstudio', '--root', str(root), '--out-dir', str(tmp_path / 'o2')],
                       capture_output=True, text=True)
    assert r.returncode == 2 and 'transforms.json: keyframe 0 (frames[0]): misses camera(s)' in r.stderr
    assert not os.path.exists(tmp_path / 'o2')


# -- the synthetic round trip ------------------------------------------------------------------
TINY = SyntheticConfig(num_frames=3, cameras=('CAM_FRONT', 'CAM_BACK_LEFT'), image_hw=(120, 200),
                       map_hw=(60, 100), lidar_azimuths=900)


def _labels(root, info_file, out):
    from shelfocc.runs import run_labels
    from shelfocc.runs.options import engine_config_from
    summary = run_labels(root, info_file, os.path.join(root, 'depth', 'sim'), os.path.join(root, 'semantics', 'sim'),
                         out, engine_config_from(None, {}), progress=False)
    assert summary['finished'] and not summary['failed'], summary
    return out


def _round_trip(root, tmp_path, reference_infos, caplog):
    """Export the synthetic root to transforms.json, convert it, label both info sets, compare."""
    info_file = os.path.join(root, 'infos', f'{INFO_STEM}.pkl')
    export_scene(info_file, root)
    with caplog.at_level('WARNING', logger='shelfocc.converters.nerfstudio'):
        written = create_nerfstudio_infos(root, str(tmp_path / 'conv'))
    assert not caplog.records, [r.getMessage() for r in caplog.records]
    conv = load_pickle(written['all'])['data_list']
    ref_file = str(tmp_path / 'ref.pkl')
    write_pickle(ref_file, dict(metainfo={}, data_list=reference_infos))
    assert [i['token'] for i in conv] == [i['token'] for i in reference_infos]
    for a, b in zip(conv, reference_infos):
        assert a['occ_path'] == b['occ_path'] and a['timestamp'] == b['timestamp']
        np.testing.assert_allclose(a['ego2global'], b['ego2global'], rtol=0, atol=1e-12)
        for cam, ci in b['images'].items():
            assert a['images'][cam]['img_path'] == ci['img_path']
            assert a['images'][cam]['cam2img'] == ci['cam2img'] and a['images'][cam]['cam2ego'] == ci['cam2ego']
            np.testing.assert_allclose(a['images'][cam]['ego2global'], ci['ego2global'], rtol=0, atol=1e-12)
    assert check_frames(normalize_infos(conv))['warnings'] == 0           # tools/check_data.py finds nothing
    out_conv = _labels(root, written['all'], str(tmp_path / 'lab_conv'))
    out_ref = _labels(root, ref_file, str(tmp_path / 'lab_ref'))
    for info in reference_infos:
        a = load_labels(os.path.join(out_conv, info['occ_path'], 'labels.npz'))
        b = load_labels(os.path.join(out_ref, info['occ_path'], 'labels.npz'))
        assert (b['semantics'] != 17).sum() > 500 and b['mask_camera'].sum() > 10_000   # real labels
        for key in ('semantics', 'mask_camera', 'mask_lidar'):
            np.testing.assert_array_equal(a[key], b[key], err_msg=f'{info["token"]} {key}')
    # the evaluation: both label sets against the synthetic GT, and a brute-force count over the GT camera mask
    from shelfocc.scoring import evaluate_label_dirs
    res = [evaluate_label_dirs(os.path.join(out, 'gts'), os.path.join(root, 'gts'), progress=False)
           for out in (out_conv, out_ref)]
    ref = np.zeros((18, 18), np.int64)
    for info in reference_infos:
        gt = load_labels(os.path.join(root, info['occ_path'], 'labels.npz'))
        lab = load_labels(os.path.join(out_conv, info['occ_path'], 'labels.npz'))['semantics']
        sel = gt['mask_camera'].astype(bool)
        np.add.at(ref, (gt['semantics'][sel].astype(np.int64), lab[sel].astype(np.int64)), 1)
    assert res[0]['num_frames'] == len(reference_infos) and not res[0]['missing']
    assert np.array_equal(res[0]['confusion'], ref) and res[0]['confusion'] == res[1]['confusion']
    assert res[0]['occ3d'] == res[1]['occ3d']
    occ_tp, fp, fn = ref[:17, :17].sum(), ref[17, :17].sum(), ref[:17, 17].sum()    # occupied vs free
    assert occ_tp > 0 and res[0]['occ3d']['geo_iou'] == pytest.approx(occ_tp / (occ_tp + fp + fn))


def test_synthetic_round_trip_synchronised_rig(tmp_path, monkeypatch, caplog):
    """A rig whose cameras fire at the keyframe time: every camera's ego pose is the keyframe's, so the
    converted infos must give exactly the labels of the synthetic sequence's own, unmodified infos."""
    synced = {n: dataclasses.replace(s, time_offset_us=0) for n, s in synth_cameras.RIG_BY_NAME.items()}
    monkeypatch.setattr(synth_cameras, 'RIG_BY_NAME', synced)
    root = str(tmp_path / 'synth')
    generate(TINY, root, progress=False)
    own = load_pickle(os.path.join(root, 'infos', f'{INFO_STEM}.pkl'))['data_list']
    for info in own:
        for ci in info['images'].values():
            assert ci['ego2global'] == info['ego2global'] and ci['timestamp'] == info['timestamp']
    _round_trip(root, tmp_path, own, caplog)


def test_synthetic_round_trip_staggered_rig(tmp_path, caplog):
    """The nuScenes-like rig, cameras firing 0.5 to 43 ms before the LiDAR keyframe. Without a LiDAR the
    converter puts a sample in its reference camera's ego frame (CAM_FRONT here, the rig's first): the
    reference is the synthetic infos with each frame's pose and timestamp moved to that camera's."""
    root = str(tmp_path / 'synth')
    generate(TINY, root, progress=False)
    own = load_pickle(os.path.join(root, 'infos', f'{INFO_STEM}.pkl'))['data_list']
    ref = copy.deepcopy(own)
    for info in ref:
        front = info['images']['CAM_FRONT']
        assert front['timestamp'] != info['timestamp']
        info['ego2global'], info['timestamp'] = front['ego2global'], front['timestamp']
    _round_trip(root, tmp_path, ref, caplog)


def test_swapped_rig_mounts_are_caught_by_check_data(tmp_path, caplog):
    """A rig with two cameras' cam2ego swapped converts (every matrix is valid) but the two cameras then imply
    ego poses metres away from the reference camera's: check_data flags it."""
    root = str(tmp_path / 'synth')
    generate(TINY, root, progress=False)
    path = export_scene(os.path.join(root, 'infos', f'{INFO_STEM}.pkl'), root)
    meta = json.load(open(path))
    rig = meta['rig']
    rig['CAM_FRONT'], rig['CAM_BACK_LEFT'] = rig['CAM_BACK_LEFT'], rig['CAM_FRONT']
    with caplog.at_level('WARNING', logger='shelfocc.converters.nerfstudio'):
        infos = build_infos(meta, root)['all']
    warned = [r.getMessage() for r in caplog.records]
    assert len(warned) == 3 and all('(camera CAM_BACK_LEFT, keyframe' in m and 'a wrong cam2ego' in m for m in warned)
    report = check_frames(normalize_infos(infos))
    assert any(f['check'] == 'time' and "camera's ego pose is farther" in f['message'] for f in report['findings'])
    assert {f['where'].split('camera ')[-1] for f in report['findings'] if f['check'] == 'names'} == {
        'CAM_FRONT', 'CAM_BACK_LEFT'}
