"""The generated synthetic root: info contract, GT/geometry consistency, determinism, resume."""
import dataclasses
import json
import os

import numpy as np
import pytest

from shelfocc import fileio as sio
from shelfocc.core.classes import CLASS_TO_ID, FREE, OCC3D_CLASSES
from shelfocc.core.geometry import check_intrinsics, check_rigid, scale_intrinsics, unproject_depth
from shelfocc.core.grid import OCC3D_GRID
from shelfocc.synthetic import INFO_STEM, SyntheticConfig, generate, load_config

TINY = SyntheticConfig(num_frames=3, cameras=('CAM_FRONT', 'CAM_BACK_LEFT'), image_hw=(120, 200),
                       map_hw=(60, 100), lidar_azimuths=900, val_every=3)
ROOT_CFG = os.path.join(os.path.dirname(__file__), '..', '..', 'configs', 'synthetic')


@pytest.fixture(scope='module')
def root(tmp_path_factory):
    out = str(tmp_path_factory.mktemp('synth'))
    summary = generate(TINY, out, progress=False)
    return out, summary


def _infos(out, split=''):
    obj = sio.load_pickle(os.path.join(out, 'infos', f'{INFO_STEM}{split}.pkl'))
    return obj['metainfo'], obj['data_list']


def test_smoke_layout(root):
    out, summary = root
    assert summary['frames'] == 3 and summary['views_rendered'] == 6 and not summary['skipped']
    for sub in ('samples/CAM_FRONT', 'depth/gt/samples/CAM_FRONT', 'semantics/gt/samples/CAM_BACK_LEFT',
                'depth/sim/samples/CAM_FRONT', 'semantics/sim/samples/CAM_FRONT', 'gts'):
        assert os.path.isdir(os.path.join(out, sub)), sub
    assert os.path.isfile(os.path.join(out, 'meta.json'))


def test_info_contract(root):
    out, _ = root
    meta, infos = _infos(out)
    assert meta['dataset'] == 'shelfocc-synthetic' and tuple(meta['classes']) == OCC3D_CLASSES
    assert len(infos) == 3 and len({i['token'] for i in infos}) == 3
    ts = [i['timestamp'] for i in infos]
    assert ts == sorted(ts) and np.all(np.diff(ts) == 500_000)
    for k, info in enumerate(infos):
        for key in ('token', 'scene_name', 'timestamp', 'ego2global', 'images', 'occ_path', 'lidar_points',
                    'sample_idx', 'prev', 'next'):
            assert key in info, key
        e2g = check_rigid(info['ego2global'])
        assert e2g[2, 3] == 0.0 and np.allclose(e2g[2, :3], [0, 0, 1])  # flat world, ego on the ground
        check_rigid(info['lidar_points']['lidar2ego'])
        assert info['occ_path'] == f'gts/{info["scene_name"]}/{info["token"]}'
        assert info['prev'] == (infos[k - 1]['token'] if k else '')
        assert info['next'] == (infos[k + 1]['token'] if k < 2 else '')
        assert set(info['images']) == set(TINY.cameras)
        for cam, ci in info['images'].items():
            assert ci['img_path'].startswith(f'samples/{cam}/') and ci['img_path'].endswith('.jpg')
            assert (ci['height'], ci['width']) == TINY.image_hw
            img = sio.image_size(os.path.join(out, ci['img_path']))
            assert img == TINY.image_hw
            k_img = check_intrinsics(ci['cam2img'])
            assert k_img[0, 0] == pytest.approx(1266.0 * 200 / 1600, rel=0.01) or cam == 'CAM_BACK'
            check_rigid(ci['cam2ego'])
            cam_e2g = check_rigid(ci['ego2global'])
            # the camera fires at its own time: its ego pose differs from the keyframe's
            assert ci['timestamp'] != info['timestamp']
            # (ego on the straight at 7 m/s: displaced by speed * time offset)
            dt = (ci['timestamp'] - info['timestamp']) * 1e-6
            moved = np.linalg.norm(cam_e2g[:3, 3] - e2g[:3, 3])
            assert moved == pytest.approx(TINY.ego_speed * abs(dt), rel=1e-3) and moved > 0
            lidar2cam = np.linalg.inv(ci['cam2ego']) @ np.linalg.inv(cam_e2g) @ e2g @ np.asarray(
                info['lidar_points']['lidar2ego'])
            np.testing.assert_allclose(ci['lidar2cam'], lidar2cam, atol=1e-9)
        lab = sio.load_labels(os.path.join(out, info['occ_path'], 'labels.npz'))
        assert lab['mask_camera'].any() and lab['mask_lidar'].any()


def test_splits_partition_by_frame_index(root):
    out, _ = root
    _, all_infos = _infos(out)
    _, train = _infos(out, '_train')
    _, val = _infos(out, '_val')
    assert [i['frame_idx'] for i in val] == [2]  # val_every = 3
    assert sorted(i['token'] for i in train + val) == sorted(i['token'] for i in all_infos)


def _views(out):
    _, infos = _infos(out)
    for info in infos:
        g2e = np.linalg.inv(np.asarray(info['ego2global']))
        lab = sio.load_labels(os.path.join(out, info['occ_path'], 'labels.npz'))
        for _cam, ci in info['images'].items():
            stem = os.path.splitext(ci['img_path'])[0]
            depth, _ = sio.load_depth(os.path.join(out, 'depth', 'gt', stem + '.npz'))
            sem = sio.load_semantics(os.path.join(out, 'semantics', 'gt', stem + '.png'))
            yield info, ci, g2e, lab, depth, sem


def test_perfect_depth_lands_in_voxels_of_the_pixel_class(root):
    out, _ = root
    agree = total = 0
    for _info, ci, g2e, lab, depth, sem in _views(out):
        assert depth.shape == sem.shape == TINY.map_hw
        assert ((depth == 0) == (sem == 255)).all()  # sky: no depth, no class
        k = scale_intrinsics(ci['cam2img'], depth.shape[1] / ci['width'], depth.shape[0] / ci['height'])
        cam2frame = g2e @ np.asarray(ci['ego2global']) @ np.asarray(ci['cam2ego'])
        valid = (depth > 0) & (depth < 20.0)
        pts, pix = unproject_depth(depth, k, cam2frame, valid=valid, dtype=np.float64)
        idx, inside = OCC3D_GRID.points_to_indices(pts)
        gt = lab['semantics'][tuple(idx[inside].T)]
        agree += int((gt == sem.reshape(-1)[pix[inside]]).sum())
        total += int(inside.sum())
    assert total > 1000
    assert agree / total >= 0.95, f'only {agree / total:.3f} of pixels match their voxel class'


def test_gt_road_at_z_index_2(root):
    out, _ = root
    _, infos = _infos(out)
    road = CLASS_TO_ID['driveable_surface']
    for info in infos:
        sem = sio.load_labels(os.path.join(out, info['occ_path'], 'labels.npz'))['semantics']
        ks = np.nonzero(sem == road)[2]
        assert ks.size > 1000 and (ks == 2).all()
        # the ego stands on its lane: the voxels under the rear axle are road, above free
        # (grid centre: x, y index 100)
        assert sem[100, 100, 2] == road and (sem[100, 100, :2] == FREE).all()
        flat = np.isin(sem, [CLASS_TO_ID[c] for c in ('driveable_surface', 'sidewalk', 'terrain')])
        assert (np.nonzero(flat)[2] == 2).all()


def test_masks_follow_their_rules(root):
    out, _ = root
    for _info, _ci, _g2e, lab, _depth, _sem in _views(out):
        occ = lab['semantics'] != FREE
        cam = lab['mask_camera'].astype(bool)
        # the camera sees only a fraction of the grid, and some of it is occupied
        assert 0.001 < cam.mean() < 0.5 and (cam & occ).any()
        # voxels deep inside solid buildings are never seen by the cameras
        assert not (cam & occ & np.roll(occ, 1, 0) & np.roll(occ, -1, 0) & np.roll(occ, 1, 1)
                    & np.roll(occ, -1, 1) & np.roll(occ, 1, 2) & np.roll(occ, -1, 2))[1:-1, 1:-1, 1:-1].any()
        assert lab['mask_lidar'].mean() > 0.01


def test_deterministic_and_resumable(root, tmp_path):
    out, _ = root
    again = str(tmp_path / 'again')
    generate(TINY, again, progress=False)
    for rel in ('samples/CAM_FRONT', 'depth/sim/samples/CAM_FRONT', 'semantics/sim/samples/CAM_BACK_LEFT'):
        for name in sorted(os.listdir(os.path.join(out, rel))):
            a, b = os.path.join(out, rel, name), os.path.join(again, rel, name)
            if name.endswith('.npz'):
                np.testing.assert_array_equal(sio.load_depth(a)[0], sio.load_depth(b)[0])
            else:
                assert open(a, 'rb').read() == open(b, 'rb').read(), name
    _, infos = _infos(out)
    lab_a = sio.load_labels(os.path.join(out, infos[1]['occ_path'], 'labels.npz'))
    lab_b = sio.load_labels(os.path.join(again, infos[1]['occ_path'], 'labels.npz'))
    for key in lab_a:
        np.testing.assert_array_equal(lab_a[key], lab_b[key])
    # complete: skipped; a removed file is regenerated; another seed differs
    assert generate(TINY, again, progress=False)['skipped']
    os.remove(os.path.join(again, 'meta.json'))
    victim = os.path.join(again, infos[0]['occ_path'], 'labels.npz')
    os.remove(victim)
    s = generate(TINY, again, progress=False)
    assert s['views_rendered'] == 0 and os.path.isfile(victim)
    other = generate(dataclasses.replace(TINY, seed=5), str(tmp_path / 'seed5'), progress=False)
    assert other['frames'] == 3
    with pytest.raises(sio.InputError, match='different config'):
        generate(dataclasses.replace(TINY, seed=5), again, progress=False)
    # an interrupted root (incomplete marker) resumes with its config and refuses another one
    meta_path = os.path.join(again, 'meta.json')
    meta = json.load(open(meta_path))
    meta['complete'] = False
    sio.write_json(meta_path, meta)
    with pytest.raises(sio.InputError, match='different config'):
        generate(dataclasses.replace(TINY, seed=5), again, progress=False)
    s = generate(TINY, again, progress=False)
    assert not s['skipped'] and s['views_rendered'] == 0 and json.load(open(meta_path))['complete']


def test_config_files_load():
    cfg = load_config(os.path.join(ROOT_CFG, 'default.py'))
    assert cfg == SyntheticConfig()
    tiny = load_config(os.path.join(ROOT_CFG, 'tiny.py'), num_frames=2)
    assert tiny.num_frames == 2 and tiny.map_hw == (60, 100)


def test_bad_config_key_names_it(tmp_path):
    p = tmp_path / 'bad.py'
    p.write_text('num_frame = 3\n')
    with pytest.raises(sio.InputError, match=f"^{p}: unknown SyntheticConfig keys ..num_frame"):
        load_config(str(p))


def test_resimulate_fm_reproduces_generate(root, tmp_path):
    out, _ = root
    d_out, s_out = str(tmp_path / 'd'), str(tmp_path / 's')
    from shelfocc.synthetic import resimulate_fm
    assert resimulate_fm(out, TINY.fm, d_out, s_out, seed=TINY.seed) == 6
    _, infos = _infos(out)
    stem = os.path.splitext(infos[1]['images']['CAM_FRONT']['img_path'])[0]
    a, ca = sio.load_depth(os.path.join(out, 'depth', 'sim', stem + '.npz'))
    b, cb = sio.load_depth(os.path.join(d_out, stem + '.npz'))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(sio.load_semantics(os.path.join(out, 'semantics', 'sim', stem + '.png')),
                                  sio.load_semantics(os.path.join(s_out, stem + '.png')))


def test_two_scenes(tmp_path):
    cfg = dataclasses.replace(TINY, num_scenes=2, num_frames=2, cameras=('CAM_FRONT',), simulate_fm=False)
    out = str(tmp_path / 'two')
    generate(cfg, out, progress=False)
    _, infos = _infos(out)
    assert [i['scene_name'] for i in infos] == ['synth-0000', 'synth-0000', 'synth-0001', 'synth-0001']
    assert len({i['token'] for i in infos}) == 4
    assert infos[1]['next'] == '' and infos[2]['prev'] == ''  # links stay within a scene
    assert infos[2]['timestamp'] > infos[1]['timestamp']
    imgs = [open(os.path.join(out, i['images']['CAM_FRONT']['img_path']), 'rb').read() for i in (infos[0], infos[2])]
    assert imgs[0] != imgs[1]  # each scene has its own layout
    assert not os.path.isdir(os.path.join(out, 'depth', 'sim'))
