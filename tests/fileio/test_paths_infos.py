"""The layout rules of ``fileio.paths`` and the one info loader, against hand-written paths."""
import pickle

import numpy as np
import pytest

from shelfocc.fileio import InputError, save_labels
from shelfocc.fileio.infos import CameraView, load_infos
from shelfocc.fileio.paths import cache_path, find_label_files, label_dir, label_path, occ_rel_path, resolve_label_root


def test_label_paths():
    assert label_dir('/r', 'scene-0001', 'tok') == '/r/scene-0001/tok'
    assert label_path('/r', 'scene-0001', 'tok') == '/r/scene-0001/tok/labels.npz'
    assert label_path('rel/gts', 's', 7) == 'rel/gts/s/7/labels.npz'
    assert occ_rel_path('scene-0001', 'tok') == 'gts/scene-0001/tok'
    assert occ_rel_path('s', 't', subdir='occ') == 'occ/s/t'


def test_cache_path():
    assert cache_path('/c', 'samples/CAM_FRONT/a.jpg', 'npz') == '/c/samples/CAM_FRONT/a.npz'
    assert cache_path('/c', 'samples/CAM_FRONT/a.jpg', '.png') == '/c/samples/CAM_FRONT/a.png'
    assert cache_path('/c', 'x.y/b.v2.jpg', 'npz') == '/c/x.y/b.v2.npz'       # only the last suffix goes


def test_camera_view_cache_path():
    cam = CameraView(name='CAM_FRONT', img_path='/data/samples/CAM_FRONT/n0__CAM_FRONT__1.jpg',
                     rel_stem='samples/CAM_FRONT/n0__CAM_FRONT__1', cam2img=np.eye(3), cam2ego=np.eye(4),
                     ego2global=np.eye(4), height=2, width=2)
    assert cam.rel_path == 'samples/CAM_FRONT/n0__CAM_FRONT__1.jpg'
    assert cam.cache_path('/depth', 'npz') == '/depth/samples/CAM_FRONT/n0__CAM_FRONT__1.npz'
    assert cam.cache_path('/sem', '.png') == '/sem/samples/CAM_FRONT/n0__CAM_FRONT__1.png'


def test_find_label_files(tmp_path):
    sem = np.full((200, 200, 16), 17, np.uint8)
    ones = np.ones_like(sem)
    for scene, token in (('s1', 'b'), ('s1', 'a'), ('s0', 'c')):
        save_labels(str(tmp_path / 'gts' / scene / token / 'labels.npz'), sem, ones, ones)
    (tmp_path / 'gts' / 's0' / 'empty').mkdir()
    (tmp_path / 'gts' / 'stray.txt').write_text('x')
    gts = str(tmp_path / 'gts')
    assert resolve_label_root(str(tmp_path)) == gts and resolve_label_root(gts) == gts
    want = {('s0', 'c'): f'{gts}/s0/c/labels.npz', ('s1', 'a'): f'{gts}/s1/a/labels.npz',
            ('s1', 'b'): f'{gts}/s1/b/labels.npz'}
    assert find_label_files(str(tmp_path)) == want == find_label_files(gts)
    with pytest.raises(InputError, match='not found'):
        find_label_files(str(tmp_path / 'nope'))
    with pytest.raises(InputError, match='no <scene>/<token>/labels.npz'):
        find_label_files(str(tmp_path / 'gts' / 's0'))


def _write(path, obj):
    with open(path, 'wb') as f:
        pickle.dump(obj, f)
    return str(path)


def test_load_infos_formats_and_errors(tmp_path):
    a, b = dict(token='a'), dict(token='b')
    assert load_infos(_write(tmp_path / 'v2.pkl', dict(metainfo=dict(v=2), data_list=[a, b]))) == (
        {'v': 2}, [a, b])
    assert load_infos(_write(tmp_path / 'old.pkl', dict(metadata=dict(v=0), infos=[a]))) == ({'v': 0}, [a])
    assert load_infos(_write(tmp_path / 'list.pkl', [b])) == ({}, [b])
    assert load_infos(_write(tmp_path / 'nometa.pkl', dict(data_list=[a]))) == ({}, [a])
    with pytest.raises(InputError, match='bad.pkl.*data_list'):
        load_infos(_write(tmp_path / 'bad.pkl', dict(foo=1)))
    with pytest.raises(InputError, match='missing.pkl: file not found'):
        load_infos(str(tmp_path / 'missing.pkl'))
    (tmp_path / 'junk.pkl').write_bytes(b'not a pickle')
    with pytest.raises(InputError, match='junk.pkl'):
        load_infos(str(tmp_path / 'junk.pkl'))


def test_camera_time_offsets(tmp_path):
    """A camera's ``timestamp`` (integer microseconds, as the frame's) gives its offset from the keyframe; none
    gives 0; a timestamp in another unit or of another frame is refused, naming the camera."""
    from shelfocc.fileio.infos import parse_frame
    eye = np.eye(4).tolist()
    k = [[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]]

    def info(**cam_extra):
        cams = {'CAM_FRONT': dict(img_path='a.jpg', cam2img=k, cam2ego=eye, **cam_extra),
                'CAM_BACK': dict(img_path='b.jpg', cam2img=k, cam2ego=eye)}
        return dict(token='t0', scene_name='s', timestamp=1_532_402_927_647_951, ego2global=eye, images=cams)
    f = parse_frame(info(timestamp=1_532_402_927_612_460), str(tmp_path))
    assert [c.time_offset_us for c in f.cameras] == [-35_491, 0]
    for bad in (1532402927.61246, 1_532_402_928_647_951, 'soon'):  # seconds (mmdet3d), a second off, a string
        with pytest.raises(InputError, match="camera CAM_FRONT: timestamp .*integer microseconds"):
            parse_frame(info(timestamp=bad), str(tmp_path))
    info_s = info()
    info_s['timestamp'] = 1532402927.647951                             # the frame's time in seconds
    with pytest.raises(InputError, match="timestamp must be an integer .*seconds"):
        parse_frame(info_s, str(tmp_path))
