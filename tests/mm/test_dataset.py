"""ShelfOccDataset and the pipeline transforms on the tiny fixture."""
import pickle

import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')


def _pipeline(final_dim=(32, 64), vis=False):
    p = [dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
         dict(type='ShelfOccImageAug', final_dim=final_dim, test_mode=True),
         dict(type='LoadShelfOccLabels')]
    if vis:
        p.append(dict(type='ShelfOccVisibilityMask'))
    p.append(dict(type='PackShelfOccInputs'))
    return p


def _dataset(root, **kw):
    from mmdet3d.registry import DATASETS
    # these tests read the fixture's GT root in training mode: explicitly (see test_training_masks.py)
    cfg = dict(type='ShelfOccDataset', data_root=str(root), ann_file='infos/tiny_infos.pkl',
               pipeline=_pipeline(), train_on_gt=True)
    cfg.update(kw)
    return DATASETS.build(cfg)


def test_smoke_sequence_order(tiny_root, plugin):
    ds = _dataset(tiny_root, load_scene_poses=True)
    assert len(ds) == 6
    infos = [ds.get_data_info(i) for i in range(6)]
    by_tok = {i['token']: i for i in infos}
    # the file lists frames out of order; frame_idx/prev/next follow the timestamps
    assert [by_tok[f'tok0{f}']['frame_idx'] for f in range(3)] == [0, 1, 2]
    assert by_tok['tok00']['prev'] == '' and by_tok['tok00']['next'] == 'tok01'
    assert by_tok['tok01']['prev'] == 'tok00' and by_tok['tok02']['next'] == ''
    assert by_tok['tok12']['num_frames'] == 3
    e2g = by_tok['tok01']['scene_ego2global']
    assert e2g.shape == (3, 4, 4) and np.allclose(e2g[1][:3, 3], [5.0, 0.0, 0.0])
    info = by_tok['tok01']
    assert info['label_path'] == str(tiny_root / 'gts' / 'scene-0000' / 'tok01' / 'labels.npz')
    assert info['images']['CAM_FRONT']['img_path'].startswith(str(tiny_root / 'samples' / 'CAM_FRONT'))


def test_cam2grid_uses_camera_time_pose(tiny_root, plugin):
    ds = _dataset(tiny_root)
    info = [ds.get_data_info(i) for i in range(6) if ds.get_data_info(i)['token'] == 'tok02'][0]
    raw = [d for d in pickle.load(open(tiny_root / 'infos/tiny_infos.pkl', 'rb'))['data_list']
           if d['token'] == 'tok02'][0]
    cam = raw['images']['CAM_FRONT']
    expect = np.linalg.inv(raw['ego2global']) @ cam['ego2global'] @ cam['cam2ego']
    assert np.allclose(info['cam2grid'][0], expect)
    # lidar2cam filled in for LoadMultiViewImageFromFiles
    assert np.allclose(info['images']['CAM_FRONT']['lidar2cam'],
                       np.linalg.inv(cam['cam2ego']) @ raw['lidar_points']['lidar2ego'])


def test_label_root_is_a_setting(tiny_root, plugin):
    ds = _dataset(tiny_root, data_prefix=dict(occ='shelfocc/gts'))
    item = ds[0]
    tok = item['data_samples'].metainfo['token']
    from shelfocc.fileio import load_labels
    scene = item['data_samples'].metainfo['scene_name']
    ref = load_labels(str(tiny_root / 'shelfocc' / 'gts' / scene / tok / 'labels.npz'))
    got = item['data_samples'].gt_occ.voxel_semantics.numpy()
    assert (got == ref['semantics']).all()


def test_pipeline_shapes_and_intrinsics(tiny_root, plugin):
    ds = _dataset(tiny_root)
    item = ds[0]
    img = item['inputs']['img']
    assert tuple(img.shape) == (2, 3, 32, 64)
    sample = item['data_samples']
    gt = sample.gt_occ
    assert tuple(gt.voxel_semantics.shape) == (200, 200, 16)
    assert gt.mask_train.dtype.is_floating_point is False and gt.mask_train.dtype == __import__('torch').bool
    assert (gt.mask_train.numpy() == gt.mask_camera.numpy().astype(bool)).all()
    assert sample.eval_ann_info['mask_eval'].dtype == bool
    # 48x80 -> scale max(32/48, 64/80) = 0.8 -> 38x64, crop bottom-aligned (bot_pct 0): y0 = 38-32
    k = np.asarray(sample.metainfo['cam2img'][0])
    assert np.allclose(k, [[60 * 0.8, 0, 40 * 0.8], [0, 60 * 38 / 48, 24 * 38 / 48 - 6], [0, 0, 1]])


def test_image_aug_keeps_projection(tiny_root, plugin):
    """A 3D point projects onto the same image content before and after resize+crop."""
    from shelfocc.mm.datasets.transforms import ShelfOccImageAug
    rng = np.random.default_rng(1)
    img = np.zeros((90, 160, 3), np.float32)
    img[40:50, 100:110] = 1.0                       # a bright square centred at (105, 45)
    k = np.array([[100.0, 0, 80], [0, 100.0, 45], [0, 0, 1]])
    aug = ShelfOccImageAug(final_dim=(48, 96), resize_lim=(0.9, 1.2), bot_pct_lim=(0.0, 0.2))
    checked = 0
    for _ in range(5):
        np.random.seed(int(rng.integers(1e6)))
        out = aug.transform(dict(img=[img], cam2img=[k]))
        # a camera point that projects to the square's centre in the original image
        p = np.linalg.inv(k) @ np.array([105.0, 45.0, 1.0]) * 7.0
        uv = out['cam2img'][0] @ p
        u, v = uv[:2] / uv[2]
        res = out['img'][0]
        ys, xs = np.nonzero(res[..., 0] > 0.5)
        if len(xs) == 0:
            continue
        assert abs(xs.mean() + 0.5 - u) < 1.0 and abs(ys.mean() + 0.5 - v) < 1.0
        checked += 1
    assert checked >= 3, 'the crops left the square out of most images: nothing was compared'


def test_bad_infos(tiny_root, tmp_path, plugin):
    from shelfocc.fileio import InputError
    infos = pickle.load(open(tiny_root / 'infos/tiny_infos.pkl', 'rb'))
    del infos['data_list'][1]['scene_name']
    bad = tmp_path / 'bad.pkl'
    pickle.dump(infos, open(bad, 'wb'))
    with pytest.raises(InputError, match=r"sample 'tok00'.*scene_name"):
        _dataset(tiny_root, ann_file=str(bad))
    infos = pickle.load(open(tiny_root / 'infos/tiny_infos.pkl', 'rb'))
    del infos['data_list'][0]['occ_path']
    pickle.dump(infos, open(bad, 'wb'))
    with pytest.raises(InputError, match=r"sample 'tok02'.*occ_path"):
        _dataset(tiny_root, ann_file=str(bad))


def test_missing_and_bad_label_files(tiny_root, tmp_path, plugin):
    from shelfocc.fileio import InputError
    from shelfocc.mm.datasets.transforms import LoadShelfOccLabels
    t = LoadShelfOccLabels()
    with pytest.raises(InputError, match=r"sample 'x'.*nope.*not found"):
        t.transform(dict(label_path=str(tmp_path / 'nope' / 'labels.npz'), token='x'))
    p = tmp_path / 'l.npz'
    z = np.zeros((200, 200, 16), np.uint8)
    np.savez(p, semantics=z[:, :, :8], mask_camera=z, mask_lidar=z)
    with pytest.raises(InputError, match=r"sample 'y'.*semantics has shape"):
        t.transform(dict(label_path=str(p), token='y'))
    sem = z.copy()
    sem[0, 0, 0] = 40
    np.savez(p, semantics=sem, mask_camera=z, mask_lidar=z)
    with pytest.raises(InputError, match=r"values outside 0..17"):
        t.transform(dict(label_path=str(p), token='y'))
    np.savez(p, semantics=z.astype(np.float32), mask_camera=z, mask_lidar=z)
    with pytest.raises(InputError, match=r"dtype float32"):
        t.transform(dict(label_path=str(p), token='y'))


def test_mask_choices(tiny_root, plugin):
    from shelfocc.mm.datasets.transforms import LoadShelfOccLabels
    path = str(tiny_root / 'gts' / 'scene-0000' / 'tok00' / 'labels.npz')
    r = LoadShelfOccLabels(train_mask='mask_lidar', eval_mask='none').transform(dict(label_path=path))
    assert (r['mask_train'] == r['mask_lidar'].astype(bool)).all()
    assert r['eval_ann_info']['mask_eval'].all()
    with pytest.raises(ValueError, match='train_mask'):
        LoadShelfOccLabels(train_mask='mask_cam')


def test_sequence_file_gives_scene_order_of_a_split(tiny_root, tmp_path, plugin):
    """A split holding frames 0 and 2 of a scene keeps the true order, neighbours and poses."""
    infos = pickle.load(open(tiny_root / 'infos/tiny_infos.pkl', 'rb'))
    infos['data_list'] = [d for d in infos['data_list'] if d['token'] in ('tok00', 'tok02')]
    split = tmp_path / 'split.pkl'
    pickle.dump(infos, open(split, 'wb'))
    ds = _dataset(tiny_root, ann_file=str(split), sequence_file='infos/tiny_infos.pkl',
                  load_scene_poses=True)
    by_tok = {ds.get_data_info(i)['token']: ds.get_data_info(i) for i in range(len(ds))}
    assert by_tok['tok02']['frame_idx'] == 2 and by_tok['tok02']['prev'] == 'tok01'
    assert by_tok['tok00']['next'] == 'tok01' and by_tok['tok00']['num_frames'] == 3
    assert by_tok['tok02']['scene_ego2global'].shape == (3, 4, 4)
    # without it, the split is its own sequence
    ds = _dataset(tiny_root, ann_file=str(split))
    by_tok = {ds.get_data_info(i)['token']: ds.get_data_info(i) for i in range(len(ds))}
    assert by_tok['tok02']['frame_idx'] == 1 and by_tok['tok02']['prev'] == 'tok00'


def test_no_per_category_instance_table(tiny_root, plugin):
    """mmdet3d's table of box instances per category (all zeros for occupancy) is not logged;
    the dataset's own line is, and lazy_init still defers loading."""
    import logging

    from mmengine.logging import MMLogger
    logger = MMLogger.get_current_instance()
    seen = []
    handler = logging.Handler()
    handler.emit = lambda rec: seen.append(rec.getMessage())
    logger.addHandler(handler)
    try:
        ds = _dataset(tiny_root)
        lazy = _dataset(tiny_root, lazy_init=True)
    finally:
        logger.removeHandler(handler)
    assert len(ds) == 6 and not lazy._fully_initialized
    assert not [m for m in seen if 'instances per category' in m]
    assert [m for m in seen if m.startswith('ShelfOccDataset: 6 frames in 2 scenes')]


def test_class_list_sets_metainfo_and_checks_labels(tiny_root, plugin):
    """class_list='occ3d-waymo': metainfo and items carry its 16 labels and free 15; the fixture's
    Occ3D-nuScenes GT (free 17) is refused, naming the file."""
    from shelfocc.core.classes import OCC3D_WAYMO
    from shelfocc.fileio import InputError
    ds = _dataset(tiny_root, class_list='occ3d-waymo')
    assert ds.metainfo['classes'] == OCC3D_WAYMO.names and ds.metainfo['free_index'] == 15
    assert ds.metainfo['class_list'] == 'occ3d-waymo'
    info = ds.get_data_info(0)
    assert info['num_classes'] == 16 and info['free_index'] == 15
    with pytest.raises(InputError, match=r'labels.npz: semantics has values outside 0..15'):
        ds[0]
    default = _dataset(tiny_root)
    assert default.metainfo['class_list'] == 'occ3d-nuscenes' and default.get_data_info(0)['num_classes'] == 18
