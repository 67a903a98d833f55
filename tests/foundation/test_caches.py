"""Cache writers: layout, resolution, resume, meta guard; image enumeration from infos."""
import json
import os
import sys

import cv2
import numpy as np
import pytest

from shelfocc.core.classes import IGNORE
from shelfocc.fileio import InputError, load_depth, load_semantics
from shelfocc.foundation import CacheConfig, image_records, write_depth_cache, write_semantic_cache
from shelfocc.foundation.base import SegmentationResult
from shelfocc.foundation.caches import depth_windows

CAMS = ('CAM_FRONT', 'CAM_BACK')


def _pose(x):
    m = np.eye(4)
    m[0, 3] = x
    return m.tolist()


@pytest.fixture
def root(tmp_path):
    infos = []
    for s in range(2):
        for f in range(3):
            token = f's{s}f{f}'
            images = {}
            for c, cam in enumerate(CAMS):
                name = f'{token}_{cam}.jpg'
                os.makedirs(tmp_path / 'samples' / cam, exist_ok=True)
                img = np.full((30, 40, 3), 10 * f + c, np.uint8)
                cv2.imwrite(str(tmp_path / 'samples' / cam / name), img)
                # bare file name for CAM_BACK: the default prefix samples/<cam> applies
                images[cam] = dict(img_path=name if cam == 'CAM_BACK' else f'samples/{cam}/{name}',
                                   cam2img=[[20, 0, 20], [0, 20, 15], [0, 0, 1]], cam2ego=_pose(c),
                                   ego2global=_pose(100 + f + 0.01 * c), height=30, width=40,
                                   timestamp=1000 * f + c)
            infos.append(dict(token=token, scene_name=f'scene-{s}', timestamp=1000 * f,
                              ego2global=_pose(100 + f), images=images))
    return str(tmp_path), infos[::-1]                       # unordered on purpose


class StubSegmenter:
    """Label = camera index + 1 everywhere but a 255 border; counts calls."""

    def __init__(self, tag='a'):
        self.calls = 0
        self.tag = tag

    def segment(self, image, out_hw):
        self.calls += 1
        lab = np.full(out_hw, int(image[0, 0, 0]) % 17, np.uint8)
        lab[0] = IGNORE
        return SegmentationResult(lab, np.ones(out_hw, np.float32), np.zeros((0, 4)), np.zeros(0), np.zeros(0))

    def describe(self):
        return {'kind': 'stub', 'tag': self.tag}


class StubDepth:
    def __init__(self, window):
        self.window = window
        self.calls = []

    def predict(self, images, cam2img, cam2world, out_hw):
        self.calls.append(len(images))
        d = np.stack([np.full(out_hw, 5.0 + c2w[0, 3], np.float32) for c2w in cam2world])
        return d, np.ones_like(d)

    def describe(self):
        return {'kind': 'stub-depth', 'window': self.window}


def test_records_order_paths_and_poses(root):
    data_root, infos = root
    recs = image_records(infos, data_root)
    assert len(recs) == 12
    # scenes in first-seen order (as the engine groups them), frames by timestamp within a scene
    assert [r.scene for r in recs] == ['scene-1'] * 6 + ['scene-0'] * 6
    assert [r.timestamp for r in recs[:6]] == [0, 1, 1000, 1001, 2000, 2001]
    back = [r for r in recs if r.camera == 'CAM_BACK' and r.scene == 'scene-0'][0]
    assert back.rel == 'samples/CAM_BACK/s0f0_CAM_BACK.jpg'
    # cam2global = ego2global (camera time) @ cam2ego: x = 100 + f + 0.01 * c + c
    assert back.cam2global[0, 3] == pytest.approx(100 + 0 + 0.01 + 1)
    assert len(image_records(infos, data_root, scenes=['scene-1'], cameras=['CAM_FRONT'])) == 3
    bad = [dict(infos[0])]
    del bad[0]['ego2global']
    with pytest.raises(InputError, match='ego2global'):
        image_records(bad, data_root, where='x.pkl')


def test_semantic_cache_layout_resume_and_guard(root, tmp_path):
    data_root, infos = root
    recs = image_records(infos, data_root)
    out = str(tmp_path / 'sem')
    seg = StubSegmenter()
    assert write_semantic_cache(recs, seg, CacheConfig(data_root, out, map_scale=0.5, progress=False)) == \
        dict(done=12, skipped=0)
    sem = load_semantics(os.path.join(out, 'samples/CAM_BACK/s1f2_CAM_BACK.png'))
    assert sem.shape == (15, 20) and (sem[0] == IGNORE).all() and (sem[1:] == (20 + 1) % 17).all()
    os.remove(os.path.join(out, 'samples/CAM_FRONT/s0f1_CAM_FRONT.png'))
    assert write_semantic_cache(recs, seg, CacheConfig(data_root, out, progress=False)) == dict(done=1, skipped=11)
    assert seg.calls == 13
    assert not [f for _, _, fs in os.walk(out) for f in fs if f.endswith('.tmp')]
    with pytest.raises(InputError, match='other settings'):
        write_semantic_cache(recs, StubSegmenter('b'), CacheConfig(data_root, out, progress=False))
    with pytest.raises(InputError, match='map_size'):
        write_semantic_cache(recs, seg, CacheConfig(data_root, out, map_size=(10, 10), progress=False))
    cfg = CacheConfig(data_root, out, map_size=(10, 12), overwrite=True, progress=False)
    assert write_semantic_cache(recs, StubSegmenter('b'), cfg)['done'] == 12
    assert load_semantics(os.path.join(out, 'samples/CAM_BACK/s1f2_CAM_BACK.png')).shape == (10, 12)


def test_depth_cache_windows_and_resume(root, tmp_path):
    data_root, infos = root
    recs = image_records(infos, data_root)
    wins = depth_windows(recs, 4)
    assert [len(w) for w in wins] == [4, 2, 4, 2]             # never across scenes
    assert all(len({r.scene for r in w}) == 1 for w in wins)
    out = str(tmp_path / 'depth')
    est = StubDepth(4)
    write_depth_cache(recs, est, CacheConfig(data_root, out, progress=False))
    assert est.calls == [4, 2, 4, 2]
    d, c = load_depth(os.path.join(out, 'samples/CAM_BACK/s0f2_CAM_BACK.npz'))
    assert d.shape == (15, 20) and d[0, 0] == pytest.approx(5.0 + 102.01 + 1) and c is not None
    os.remove(os.path.join(out, 'samples/CAM_FRONT/s1f2_CAM_FRONT.npz'))
    counts = write_depth_cache(recs, est, CacheConfig(data_root, out, progress=False))
    assert est.calls[4:] == [2] and counts == dict(done=1, skipped=11)   # only that window reruns


def test_wrong_image_size_is_reported(root, tmp_path):
    data_root, infos = root
    cv2.imwrite(os.path.join(data_root, 'samples/CAM_FRONT/s0f0_CAM_FRONT.jpg'), np.zeros((8, 8, 3), np.uint8))
    recs = image_records(infos, data_root)
    counts = write_semantic_cache(recs, StubSegmenter(), CacheConfig(data_root, str(tmp_path / 'x'), progress=False))
    (path, msg), = counts['failed'].items()                 # named; the other images are done
    assert path.endswith('s0f0_CAM_FRONT.jpg') and msg.startswith(path) and 'info says 40x30' in msg
    assert counts['done'] == 11


def _tool():
    import importlib.util
    path = os.path.join(os.path.dirname(__file__), '..', '..', 'tools', 'run_foundation_models.py')
    spec = importlib.util.spec_from_file_location('run_foundation_models_cli', path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cli_semantics_and_depth_with_tiny_models(root, tmp_path, tiny_models, small_vocab, monkeypatch, capsys):
    from shelfocc.fileio import write_pickle
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    data_root, infos = root
    info_file = str(tmp_path / 'infos.pkl')
    write_pickle(info_file, {'metainfo': {}, 'data_list': infos})
    tool = _tool()
    common = ['--data-root', data_root, '--info-file', info_file, '--scenes', 'scene-0', '--device', 'cpu',
              '--map-size', '12', '16', '--quiet']
    sem = str(tmp_path / 'sem')
    assert tool.main(['semantics', '--out-root', sem, '--vocabulary', small_vocab, '--no-sky-grounding',
                      '--grounding-dino', tiny_models['grounding_dino'], '--sam', tiny_models['sam']] + common) == 0
    assert '6 images written, 0 already done' in capsys.readouterr().out
    dep = str(tmp_path / 'dep')
    assert tool.main(['depth', '--out-root', dep, '--model', 'depth-anything',
                      '--checkpoint', tiny_models['depth_anything']] + common) == 0
    for rec in image_records(infos, data_root, scenes=['scene-0']):
        stem = os.path.splitext(rec.rel)[0]
        assert load_semantics(os.path.join(sem, stem + '.png')).shape == (12, 16)
        assert load_depth(os.path.join(dep, stem + '.npz'))[0].shape == (12, 16)
    with open(os.path.join(sem, 'meta.json')) as f:
        meta = json.load(f)
    assert meta['sky_grounding'] is False and meta['map_size'] == [12, 16]
    monkeypatch.setitem(sys.modules, 'mapanything', None)
    assert tool.main(['depth', '--out-root', dep, '--model', 'mapanything'] + common) == 2
    assert 'git clone' in capsys.readouterr().err


def test_cli_reference_protocol_writes_the_same_semantics(root, tmp_path, tiny_models, small_vocab, monkeypatch):
    from shelfocc.fileio import write_pickle
    from shelfocc.foundation import grounded_sam
    monkeypatch.setenv('HF_HUB_OFFLINE', '1')
    data_root, infos = root
    info_file = str(tmp_path / 'infos.pkl')
    write_pickle(info_file, {'metainfo': {}, 'data_list': infos})
    rng = np.random.default_rng(0)
    for rec in image_records(infos, data_root, scenes=['scene-0']):         # textured, not uniform frames
        cv2.imwrite(os.path.join(data_root, rec.rel), rng.integers(0, 256, (30, 40, 3), dtype=np.uint8))
    shared_calls = []
    orig = grounded_sam.gd_detect_shared
    monkeypatch.setattr(grounded_sam, 'gd_detect_shared', lambda *a, **k: shared_calls.append(1) or orig(*a, **k))
    tool = _tool()
    args = ['semantics', '--data-root', data_root, '--info-file', info_file, '--scenes', 'scene-0', '--device', 'cpu',
            '--map-size', '12', '16', '--quiet', '--vocabulary', small_vocab, '--box-threshold', '0.05',
            '--grounding-dino', tiny_models['grounding_dino'], '--sam', tiny_models['sam']]
    assert tool.main(args + ['--out-root', str(tmp_path / 'ref'), '--reference-protocol']) == 0
    assert shared_calls == []
    assert tool.main(args + ['--out-root', str(tmp_path / 'shared')]) == 0
    assert len(shared_calls) == 1 + 6     # first-image check, then 6 images x 1 batch (3 prompts, batch 8)
    labelled = 0
    for rec in image_records(infos, data_root, scenes=['scene-0']):
        stem = os.path.splitext(rec.rel)[0] + '.png'
        ref = load_semantics(os.path.join(tmp_path, 'ref', stem))
        got = load_semantics(os.path.join(tmp_path, 'shared', stem))
        np.testing.assert_array_equal(got, ref)
        labelled += int((ref != IGNORE).sum())
    assert labelled > 0


def test_resume_makes_damaged_cache_files_again(root, tmp_path):
    """A cache file cut short (an interrupted copy) is not trusted by the next run: made again, the same."""
    data_root, infos = root
    recs = image_records(infos, data_root)
    sem, dep = str(tmp_path / 'sem'), str(tmp_path / 'dep')
    seg, est = StubSegmenter(), StubDepth(1)
    write_semantic_cache(recs, seg, CacheConfig(data_root, sem, progress=False))
    write_depth_cache(recs, est, CacheConfig(data_root, dep, progress=False))
    for path in (os.path.join(sem, 'samples/CAM_FRONT/s0f1_CAM_FRONT.png'),
                 os.path.join(dep, 'samples/CAM_BACK/s1f0_CAM_BACK.npz')):
        good = open(path, 'rb').read()
        with open(path, 'wb') as f:
            f.write(good[:len(good) - 1])
        if path.endswith('.png'):
            assert write_semantic_cache(recs, seg, CacheConfig(data_root, sem, progress=False)) == \
                dict(done=1, skipped=11)
        else:
            assert write_depth_cache(recs, est, CacheConfig(data_root, dep, progress=False)) == \
                dict(done=1, skipped=11)
        assert open(path, 'rb').read() == good
    assert seg.calls == 13 and len(est.calls) == 13


def test_a_cut_off_jpeg_is_named_and_the_other_images_are_done(root, tmp_path):
    """A decoder fills a cut-off JPEG with grey without an error: the cache writer refuses that image,
    naming it, and writes the others."""
    data_root, infos = root
    img = os.path.join(data_root, 'samples/CAM_FRONT/s0f1_CAM_FRONT.jpg')
    data = open(img, 'rb').read()
    with open(img, 'wb') as f:
        f.write(data[:-2])                                  # the end-of-image marker lost
    assert cv2.imread(img) is not None                      # what the decoder alone would have used
    recs = image_records(infos, data_root)
    out = str(tmp_path / 'sem')
    counts = write_semantic_cache(recs, StubSegmenter(), CacheConfig(data_root, out, progress=False))
    assert counts['done'] == 11 and list(counts['failed']) == [img]
    assert 'JPEG cut short' in counts['failed'][img] and 's0f1' in counts['failed'][img]
    assert not os.path.exists(os.path.join(out, 'samples/CAM_FRONT/s0f1_CAM_FRONT.png'))
    counts = write_depth_cache(recs, StubDepth(2), CacheConfig(data_root, str(tmp_path / 'dep'), progress=False))
    assert list(counts['failed']) == [img] and counts['done'] == 10     # its window of two is left out
