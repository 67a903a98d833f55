"""COLMAP text model + rig file -> infos: hand-written quaternions, camera models, the metric-scale check,
bad input, and the synthetic sequence written as a COLMAP model against its own nuScenes-style infos."""
import copy
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from shelfocc.converters.colmap import ColmapConverterConfig, build_colmap_infos
from shelfocc.converters.nerfstudio import build_infos
from shelfocc.fileio import InputError, load_pickle, write_pickle
from shelfocc.synthetic import SyntheticConfig, build_frame_info
from shelfocc.synthetic.colmap_export import export_colmap, matrix_to_quaternion
from shelfocc.synthetic.scene import SyntheticScene
from tests.converters.test_nerfstudio import CAM2EGO_FRONT, CAM2EGO_LEFT, EGO2GLOBAL, _meta

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOOL = os.path.join(REPO, 'tools', 'create_data.py')
H = float(np.sqrt(0.5))

# The hand-made rig of test_nerfstudio (front camera at ego (1.5, 0, 1.5), left at (0.5, 0.8, 1.5); the
# ego at (10, 5, 0) heading along world +y, 2 m further along it per keyframe), as COLMAP writes it.
# front (right = world +x, down = world -z, forward = world +y): world->camera R has those axes as rows,
# R = [[1, 0, 0], [0, 0, -1], [0, 1, 0]], a +90 deg turn about x: q = (cos 45, sin 45, 0, 0);
# centre (10, 6.5 + 2k, 1.5), so t = -R c = (-10, 1.5, -6.5 - 2k).
# left: R = [[0, 1, 0], [0, 0, -1], [-1, 0, 0]] (forward = world -x): q = (0.5, 0.5, 0.5, -0.5);
# centre (9.2, 5.5 + 2k, 1.5), so t = (-5.5 - 2k, 1.5, 9.2).
CAMERAS_TXT = """# Camera list with one line of data per camera:
#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
1 PINHOLE 640 480 500 501 320 240.5
2 OPENCV 640 480 500 501 320 240.5 0 0 0 0
"""


def _images_txt(k_scale=1.0, shift=0.0):
    lines = ['# Image list with two lines of data per image:',
             '#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME']
    for k in range(2):
        s = k_scale
        lines += [f'{2 * k + 1} {H} {H} 0 0 {-10 * s} {1.5 * s} {(-6.5 - 2 * k) * s + shift} 1 '
                  f'images/front/{k:04d}.jpg',
                  '100.5 200.25 -1 300 400 7',
                  f'{2 * k + 2} 0.5 0.5 0.5 -0.5 {(-5.5 - 2 * k) * s} {1.5 * s} {9.2 * s} 2 images/left/{k:04d}.jpg',
                  '']
    return '\n'.join(lines) + '\n'


RIG = {'scene_name': 'hand', 'fps': 2.0,
       'rig': {'front': {'cam2ego': CAM2EGO_FRONT}, 'left': {'cam2ego': CAM2EGO_LEFT}}}


def _model(tmp_path, cameras=CAMERAS_TXT, images=None, rig=None):
    model = tmp_path / 'sparse'
    model.mkdir(exist_ok=True)
    (model / 'cameras.txt').write_text(cameras)
    (model / 'images.txt').write_text(_images_txt() if images is None else images)
    (tmp_path / 'rig.json').write_text(json.dumps(RIG if rig is None else rig))
    return str(model), str(tmp_path / 'rig.json')


def test_quaternions_are_world_to_camera():
    """The hand-written quaternions above against the rotations they stand for (and the exporter's inverse)."""
    from shelfocc.converters.colmap import world2cam_matrix
    front = world2cam_matrix([H, H, 0, 0], [0, 0, 0])[:3, :3]
    np.testing.assert_allclose(front, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
    left = world2cam_matrix([0.5, 0.5, 0.5, -0.5], [0, 0, 0])[:3, :3]
    np.testing.assert_allclose(left, [[0, 1, 0], [0, 0, -1], [-1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(matrix_to_quaternion(left), [0.5, 0.5, 0.5, -0.5], atol=1e-15)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q) * np.sign(q[0])
        np.testing.assert_allclose(matrix_to_quaternion(world2cam_matrix(q, [0, 0, 0])[:3, :3]), q, atol=1e-12)


def test_hand_made_model_equals_the_nerfstudio_reading(tmp_path):
    model, rig = _model(tmp_path)
    infos = build_colmap_infos(model, rig, '/data/hand')['all']
    assert len(infos) == 2
    for k, info in enumerate(infos):
        want = np.array(EGO2GLOBAL, dtype=float)
        want[1, 3] += 2.0 * k
        np.testing.assert_allclose(info['ego2global'], want, atol=1e-12)
        for cam in ('front', 'left'):
            ci = info['images'][cam]
            np.testing.assert_allclose(ci['ego2global'], want, atol=1e-12)
            assert ci['cam2img'] == [[500.0, 0.0, 320.0], [0.0, 501.0, 240.5], [0.0, 0.0, 1.0]]
            assert ci['img_path'] == f'images/{cam}/{k:04d}.jpg' and ci['timestamp'] == 500_000 * k
    # the same rig and poses as a transforms.json (timestamps frame / fps): the same infos
    meta = _meta()
    for f in meta['frames']:
        f['timestamp'] = 0.5 * f['frame']
    ref = build_infos(meta, '/data/hand')['all']
    assert [i['token'] for i in infos] == [i['token'] for i in ref]
    for a, b in zip(infos, ref):
        assert a['scene_name'] == b['scene_name'] == 'hand' and a['prev'] == b['prev'] and a['next'] == b['next']
        for cam in ('front', 'left'):
            ai, bi = a['images'][cam], b['images'][cam]
            np.testing.assert_allclose(ai.pop('ego2global'), bi.pop('ego2global'), atol=1e-12)
            assert ai == bi


def test_simple_pinhole_listed_images_and_tokens(tmp_path):
    cams = '1 SIMPLE_PINHOLE 640 480 500 320 240.5\n2 PINHOLE 640 480 500 500 320 240.5\n'
    images = _images_txt().replace('images/front/0001.jpg', 'odd name with spaces.png')
    rig = dict(RIG, images={'odd name with spaces.png': {'camera': 'front', 'frame': 1, 'timestamp': 0.5,
                                                         'sample_token': 't1'},
                            'images/front/0000.jpg': {'camera': 'front', 'frame': 0, 'sample_token': 't0'},
                            'images/left/0000.jpg': {'camera': 'left', 'frame': 0, 'sample_token': 't0'},
                            'images/left/0001.jpg': {'camera': 'left', 'frame': 1, 'sample_token': 't1'}})
    model, rig_file = _model(tmp_path, cams, images, rig)
    infos = build_colmap_infos(model, rig_file, '/r')['all']
    assert [i['token'] for i in infos] == ['t0', 't1']
    assert infos[1]['images']['front']['img_path'] == './odd name with spaces.png'
    assert infos[0]['images']['front']['cam2img'][1][1] == 500.0                   # SIMPLE_PINHOLE: fy = f


def test_metric_scale_check(tmp_path, caplog):
    model, rig = _model(tmp_path, images=_images_txt(k_scale=0.5))      # a model at half the metric size
    with pytest.raises(InputError, match=r"images.txt: the model is not metric: its camera baselines are 0.5 "
                                         r"times the rig's cam2ego baselines; .* pass scale=2$"):
        build_colmap_infos(model, rig, '/r')
    fixed = build_colmap_infos(model, rig, '/r', ColmapConverterConfig(scale=2.0))['all']
    want = np.array(EGO2GLOBAL, dtype=float)
    np.testing.assert_allclose(fixed[0]['ego2global'], want, atol=1e-12)
    assert build_colmap_infos(model, rig, '/r', ColmapConverterConfig(scale_tol=None))['all']
    # one camera moved 0.3 m along its own axis breaks the baselines: refused as well (0.3 / 1.28 m off)
    model, rig = _model(tmp_path, images=_images_txt(shift=0.3))
    with pytest.raises(InputError, match='not metric'):
        build_colmap_infos(model, rig, '/r')


def _bad(tmp_path, cameras=CAMERAS_TXT, images=None, rig=None):
    model, rig_file = _model(tmp_path, cameras, images, rig)
    return lambda: build_colmap_infos(model, rig_file, '/r')


BAD = {
    'distortion': (dict(cameras=CAMERAS_TXT.replace('0 0 0 0', '0.1 0 0 0')),
                   r'cameras.txt:4: OPENCV distortion k1, k2, p1, p2 = \[0.1, 0.0, 0.0, 0.0\] is not zero'),
    'fisheye': (dict(cameras='1 OPENCV_FISHEYE 640 480 500 501 320 240 0 0 0 0\n'),
                r'cameras.txt:1: camera model OPENCV_FISHEYE is not read'),
    'radial': (dict(cameras='1 SIMPLE_RADIAL 640 480 500 320 240 0.01\n'), 'camera model SIMPLE_RADIAL is not read'),
    'param_count': (dict(cameras='1 PINHOLE 640 480 500 501 320\n'),
                    r'cameras.txt:1: PINHOLE takes 4 parameters, got 3'),
    'unknown_camera_id': (dict(images=_images_txt().replace(' 2 images/left/0001', ' 7 images/left/0001')),
                          r"image 4 'images/left/0001.jpg' \(.*images.txt:9\): CAMERA_ID 7 is not in"),
    'non_unit_quaternion': (dict(images=_images_txt().replace('0.5 0.5 0.5 -0.5', '1 1 1 -1', 1)),
                            r'images.txt:5: image 2: quaternion .* is not unit length'),
    'short_line': (dict(images='1 1 0 0 0 0 0 0 1\n\n'), r'images.txt:1: expected IMAGE_ID QW QX QY QZ TX TY TZ'),
    'name_pattern': (dict(images=_images_txt().replace('images/left/0001.jpg', 'left_0001.jpg')),
                     r"'left_0001.jpg'.*: the name is not <camera>/<frame>.<ext>"),
    'no_fps': (dict(rig={k: v for k, v in RIG.items() if k != 'fps'}), r'no timestamp: give "fps"'),
    'unknown_rig_camera': (dict(images=_images_txt().replace('images/left/0001', 'images/rear/0001')),
                           r"rig camera 'rear' is not a camera of the rig \['front', 'left'\]"),
    'missing_camera': (dict(images='\n'.join(_images_txt().split('\n')[:-3]) + '\n'),
                       r"keyframe 1 \(image 3 'images/front/0001.jpg' .*\): misses camera\(s\) \['left'\]"),
    'duplicate_name': (dict(images=_images_txt().replace('images/left/0001', 'images/left/0000')),
                       r"images.txt:9: image 'images/left/0000.jpg' appears twice \(also line 5\)"),
    'no_rig': (dict(rig={'fps': 2.0}), r"rig.json: missing key 'rig'"),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_input(tmp_path, case):
    kwargs, msg = BAD[case]
    with pytest.raises(InputError, match=msg):
        _bad(tmp_path, **kwargs)()


def test_binary_model_is_named(tmp_path):
    (tmp_path / 'rig.json').write_text(json.dumps(RIG))
    with pytest.raises(InputError, match='cameras.txt: not found .*model_converter --output_type TXT'):
        build_colmap_infos(str(tmp_path), str(tmp_path / 'rig.json'), '/r')


def test_synthetic_model_gives_the_synthetic_infos(tmp_path, caplog):
    """Six keyframes of the synthetic sequence, all six cameras (nuScenes-like staggered rig), written as a
    COLMAP model: the converted infos are the sequence's own with each sample's pose and timestamp moved to
    its reference camera's (CAM_FRONT, the rig's first), to float tolerance."""
    cfg = SyntheticConfig(num_frames=6)
    scene = SyntheticScene(cfg, 0)
    own = [build_frame_info(cfg, scene, 0, k, k) for k in range(cfg.num_frames)]
    info_file = str(tmp_path / 'own.pkl')
    write_pickle(info_file, dict(metainfo={}, data_list=own))
    model, rig = export_colmap(info_file, str(tmp_path / 'sparse'))
    with caplog.at_level('INFO', logger='shelfocc.converters.colmap'):
        conv = build_colmap_infos(model, rig, str(tmp_path))['all']
    factor = [r.getMessage() for r in caplog.records if 'metric scale check passed' in r.getMessage()]
    assert len(factor) == 1 and not any(r.levelname == 'WARNING' for r in caplog.records), caplog.text
    ref = copy.deepcopy(own)
    for info in ref:
        front = info['images']['CAM_FRONT']
        info['ego2global'], info['timestamp'] = front['ego2global'], front['timestamp']
    assert [i['token'] for i in conv] == [i['token'] for i in ref]
    for a, b in zip(conv, ref):
        assert a['timestamp'] == b['timestamp'] and a['scene_name'] == b['scene_name']
        np.testing.assert_allclose(a['ego2global'], b['ego2global'], rtol=0, atol=1e-9)
        assert list(a['images']) == list(b['images'])
        for cam, ci in b['images'].items():
            ai = a['images'][cam]
            assert ai['img_path'] == ci['img_path'] and ai['timestamp'] == ci['timestamp']
            assert (ai['height'], ai['width']) == (ci['height'], ci['width'])
            np.testing.assert_allclose(ai['cam2img'], ci['cam2img'], rtol=0, atol=1e-12)
            np.testing.assert_allclose(ai['cam2ego'], ci['cam2ego'], rtol=0, atol=1e-12)
            np.testing.assert_allclose(ai['ego2global'], ci['ego2global'], rtol=0, atol=1e-9)
    from shelfocc.converters.checks import check_frames, normalize_infos
    assert check_frames(normalize_infos(conv))['warnings'] == 0
    # the same model 1.3 times too large: the ego moves up to 0.4 m between the staggered cameras, which the
    # check removes before comparing baselines, so the factor comes out as 1.3
    lines = open(os.path.join(model, 'images.txt')).read().split('\n')
    for i, line in enumerate(lines):
        tok = line.split(' ', 9)
        if len(tok) == 10 and not line.startswith('#'):
            tok[5:8] = [repr(1.3 * float(v)) for v in tok[5:8]]
            lines[i] = ' '.join(tok)
    with open(os.path.join(model, 'images.txt'), 'w') as f:
        f.write('\n'.join(lines))
    with pytest.raises(InputError, match="baselines are 1.3 times the rig's"):
        build_colmap_infos(model, rig, str(tmp_path))


def test_cli(tmp_path):
    model, rig = _model(tmp_path)
    out = tmp_path / 'out'
    r = subprocess.run([sys.executable, TOOL, 'colmap', '--model', model, '--rig', rig, '--root', str(tmp_path),
                        '--out-dir', str(out), '--split-by', 'interval', '--val-every', '2'],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(out)) == [f'shelfocc_colmap_infos_{s}.pkl' for s in ('all', 'train', 'val')]
    obj = load_pickle(str(out / 'shelfocc_colmap_infos_all.pkl'))
    assert obj['metainfo']['dataset'] == 'colmap' and obj['metainfo']['cameras'] == ['front', 'left']
    model, rig = _model(tmp_path, images=_images_txt(k_scale=0.5))
    r = subprocess.run([sys.executable, TOOL, 'colmap', '--model', model, '--rig', rig, '--root', str(tmp_path),
                        '--out-dir', str(tmp_path / 'o2')], capture_output=True, text=True)
    assert r.returncode == 2 and 'the model is not metric' in r.stderr and not os.path.exists(tmp_path / 'o2')
