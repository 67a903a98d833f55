"""Visibility transform on a hand-made grid; hooks with a Mock runner."""
import os.path as osp
from unittest.mock import MagicMock

import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')
import torch  # noqa: E402


def test_visibility_wall_hides_what_is_behind(plugin, cam2ego_matrix):
    from shelfocc.mm.datasets.transforms import ShelfOccVisibilityMask
    sem = np.full((200, 200, 16), 17, np.uint8)
    sem[125, 90:110, 0:14] = 15                   # wall at x in [10, 10.4) m, |y| < 4 m, up to 4.6 m
    sem[140, 98:102, 3] = 4                       # a car part behind the wall
    cam = cam2ego_matrix(0.0, 1.6)
    cam[:3, 3] = [0.0, 0.0, 1.6]
    k = np.array([[200.0, 0, 200], [0, 200.0, 100], [0, 0, 1]])
    res = dict(voxel_semantics=sem, cam2grid=cam[None], cam2img=[k],
               img=[np.zeros((200, 400, 3), np.float32)])
    out = ShelfOccVisibilityMask().transform(res)
    vis = out['mask_visible']
    assert vis[125, 100, 5]                       # the wall's face is seen
    assert not vis[140, 100, 3]                   # the car behind it is not
    assert not vis[130, 100, 5]                   # nor the free space behind the wall
    assert vis[110, 100, 5]                       # free space in front of it is
    assert not vis[60, 100, 5]                    # behind the camera: outside the frustum
    assert out['mask_train'] is vis and out['mask_camera'].dtype == np.uint8


def test_visibility_follows_the_free_index(plugin, cam2ego_matrix):
    """The same scene in Occ3D-Waymo ids (free 15, the wall building 10, the car vehicle 1) with the
    dataset's ``free_index``: the mask the Occ3D-nuScenes ids give, voxel for voxel."""
    from shelfocc.mm.datasets.transforms import ShelfOccVisibilityMask
    nus = np.full((200, 200, 16), 17, np.uint8)
    nus[125, 90:110, 0:14] = 15
    nus[140, 98:102, 3] = 4
    way = np.full_like(nus, 15)
    way[nus == 15], way[nus == 4] = 10, 1
    cam = cam2ego_matrix(0.0, 1.6)
    cam[:3, 3] = [0.0, 0.0, 1.6]
    k = np.array([[200.0, 0, 200], [0, 200.0, 100], [0, 0, 1]])

    def mask(sem, **extra):
        res = dict(voxel_semantics=sem, cam2grid=cam[None], cam2img=[k], img=[np.zeros((200, 400, 3), np.float32)],
                   **extra)
        return ShelfOccVisibilityMask().transform(res)['mask_visible']
    ref = mask(nus)
    assert np.array_equal(mask(way, free_index=15), ref) and not ref[140, 100, 3]
    assert not np.array_equal(mask(way), ref)   # read with free 17, Waymo's free voxels would occlude


def _runner(tmp_path, data_root, train_occ='shelfocc/gts', val_occ='gts'):
    """A Mock runner whose config trains on ``train_occ`` and validates on ``val_occ``."""
    from mmengine.config import Config
    runner = MagicMock()
    runner.work_dir = str(tmp_path)
    runner.epoch, runner.iter = 3, 30
    runner.val_dataloader.dataset.data_root = str(data_root)
    ds = lambda occ: dict(dataset=dict(type='ShelfOccDataset', data_root=str(data_root),  # noqa: E731
                                       data_prefix=dict(img='', occ=occ)))
    runner.cfg = Config(dict(train_dataloader=ds(train_occ), val_dataloader=ds(val_occ),
                             test_dataloader=ds(val_occ)))
    return runner


def _output(sem, gt, token, scene):
    from mmdet3d.structures import Det3DDataSample
    from mmengine.structures import BaseDataElement
    ds = Det3DDataSample(metainfo=dict(token=token, scene_name=scene))
    ds.pred_occ = BaseDataElement(semantics=torch.as_tensor(sem))
    ds.eval_ann_info = dict(voxel_semantics=gt, mask_eval=np.ones(gt.shape, bool))
    return ds


def test_bev_vis_hook_writes_panels(tiny_root, tmp_path, plugin):
    from shelfocc.mm.engine import ShelfOccBEVVisHook
    from shelfocc.vis.palette import BACKGROUND_BGR
    sem = np.full((200, 200, 16), 17, np.uint8)
    sem[190, 10, 4] = 4                           # far ahead (x = +36 m), to the right (y = -36 m)
    runner = _runner(tmp_path, tiny_root)
    # no label_root: the label panel shows what the training dataset reads (data_prefix.occ)
    hook = ShelfOccBEVVisHook(num_samples=1, scale=1)
    assert hook.label_root_for(runner, 'val') == osp.join(str(tiny_root), 'shelfocc/gts')
    hook.before_val_epoch(runner)
    outs = [_output(sem, sem, 'tok00', 'scene-0000'), _output(sem, sem, 'tok01', 'scene-0000')]
    outs[0].set_metainfo(dict(frame_idx=0))
    hook.after_val_iter(runner, 0, None, outs)
    files = list((tmp_path / 'bev_vis').glob('*/*.png'))
    assert [f.name for f in files] == ['000_tok00.png']        # only num_samples samples, frame index first
    import cv2
    fig = cv2.imread(str(files[0]))
    # caption bar (24) + panel titles (24) over prediction | training labels | GT, a legend below
    top = 2 * 24
    assert fig.shape[1] == 3 * 200 + 2 * 4 and fig.shape[0] > top + 200
    panel = fig[top:top + 200]
    # x forward is up, y left is left: the car ahead-right lands top-right of the prediction panel
    assert (panel[199 - 190, 199 - 10] != BACKGROUND_BGR).any()
    assert (panel[190, 10] == BACKGROUND_BGR).all()
    assert (fig[:top] != 0).any() and (fig[top + 200:] != 0).any()   # titles and legend are drawn
    # the label panel is the training label file (pseudo-labels differ from GT at x < 8 m)
    from shelfocc.fileio import load_labels
    from shelfocc.vis import render_bev
    lab = load_labels(str(tiny_root / 'shelfocc' / 'gts' / 'scene-0000' / 'tok00' / 'labels.npz'))
    np.testing.assert_array_equal(fig[top:top + 200, 204:404], render_bev(lab['semantics'], scale=1))
    runner.visualizer.add_image.assert_called_once()
    name, rgb = runner.visualizer.add_image.call_args[0]
    assert name == 'val_000_tok00'
    np.testing.assert_array_equal(rgb, fig[..., ::-1])      # the visualizers get the same image as RGB


def test_bev_vis_hook_label_root_follows_the_config(tmp_path, plugin):
    from shelfocc.mm.engine import ShelfOccBEVVisHook
    runner = _runner(tmp_path, '/data/nus', train_occ='pseudo/v2')
    assert ShelfOccBEVVisHook().label_root_for(runner, 'val') == '/data/nus/pseudo/v2'
    assert ShelfOccBEVVisHook(label_root='other').label_root_for(runner, 'test') == '/data/nus/other'
    assert ShelfOccBEVVisHook(label_root='/abs/x').label_root_for(runner, 'val') == '/abs/x'
    assert ShelfOccBEVVisHook(label_root=False).label_root_for(runner, 'val') is None
    # trained on the GT it is evaluated on: no (duplicate) label panel
    assert ShelfOccBEVVisHook().label_root_for(_runner(tmp_path, '/d', train_occ='gts'), 'val') is None


def test_save_predictions_hook(tmp_path, plugin):
    from shelfocc.fileio import load_labels
    from shelfocc.mm.engine import ShelfOccSavePredictionsHook
    sem = np.random.default_rng(0).integers(0, 18, (200, 200, 16)).astype(np.uint8)
    runner = _runner(tmp_path, tmp_path)
    ShelfOccSavePredictionsHook('pred').after_test_iter(runner, 0, None, [_output(sem, sem, 't', 's')])
    got = load_labels(osp.join(tmp_path, 'pred', 's', 't', 'labels.npz'))
    assert (got['semantics'] == sem).all() and got['mask_camera'].all()


def test_label_quality_hook(tiny_root, tmp_path, plugin):
    from shelfocc.core.metrics import occ3d_confusion, occ3d_scores
    from shelfocc.fileio import load_labels
    from shelfocc.mm.engine import ShelfOccLabelQualityHook
    runner = _runner(tmp_path, tiny_root)
    infos = [dict(scene_name='scene-0000', token=f'tok0{i}') for i in range(3)]
    runner.val_dataloader.dataset.__len__ = lambda self: 3
    runner.val_dataloader.dataset.get_data_info = lambda i: infos[i]
    hook = ShelfOccLabelQualityHook()        # both roots from the config's data_prefix.occ
    assert hook.roots(runner) == (osp.join(str(tiny_root), 'shelfocc/gts'), osp.join(str(tiny_root), 'gts'))
    hook.before_train(runner)
    # independent: one frame at a time, summed by hand
    hist = 0
    for info in infos:
        rel = osp.join(info['scene_name'], info['token'], 'labels.npz')
        g = load_labels(str(tiny_root / 'gts' / rel))
        lab = load_labels(str(tiny_root / 'shelfocc' / 'gts' / rel))
        hist = hist + occ3d_confusion(g['semantics'], lab['semantics'], g['mask_camera'])
    assert hook.scores['miou_17'] == pytest.approx(occ3d_scores(hist)['miou_17'])
    import json

    def strict(name):
        raise ValueError(f'bare {name} in label_quality_val.json')
    rec = json.loads((tmp_path / 'label_quality_val.json').read_text(), parse_constant=strict)
    assert rec['label_root'].endswith('shelfocc/gts') and rec['num_frames'] == 3
    # classes absent from both label sets have no IoU: null, not NaN
    assert rec['scores']['iou']['bus'] is None and not np.isfinite(hook.scores['iou']['bus'])
    # max_frames: the first frames of the dataset only
    capped = ShelfOccLabelQualityHook(label_root='shelfocc/gts', gt_root='gts', max_frames=1)
    capped.before_train(runner)
    rel = osp.join('scene-0000', 'tok00', 'labels.npz')
    g = load_labels(str(tiny_root / 'gts' / rel))
    one = occ3d_scores(occ3d_confusion(g['semantics'], load_labels(str(tiny_root / 'shelfocc' / 'gts' / rel))[
        'semantics'], g['mask_camera']))
    assert capped.scores['miou_17'] == pytest.approx(one['miou_17'])
    # a dataset frame without GT is an error naming it
    from shelfocc.fileio import InputError
    infos[2] = dict(scene_name='scene-0000', token='tok09')
    with pytest.raises(InputError, match='tok09'):
        ShelfOccLabelQualityHook(label_root='shelfocc/gts', gt_root='gts').before_train(runner)
    # explicit roots still win
    explicit = ShelfOccLabelQualityHook(label_root='gts', gt_root='shelfocc/gts', max_frames=1)
    explicit.before_train(runner)
    ref = load_labels(str(tiny_root / 'shelfocc' / 'gts' / rel))        # now the reference
    swapped = occ3d_scores(occ3d_confusion(ref['semantics'], g['semantics'], ref['mask_camera']))
    assert explicit.scores['miou_17'] == pytest.approx(swapped['miou_17'])
    # trained on the GT itself, or no dataloaders in the config: nothing to score, nothing written
    same = _runner(tmp_path / 'same', tiny_root, train_occ='gts')
    quiet = ShelfOccLabelQualityHook()
    quiet.before_train(same)
    assert quiet.scores is None and not (tmp_path / 'same' / 'label_quality_val.json').exists()
    bare = MagicMock()
    bare.cfg = {}
    ShelfOccLabelQualityHook().before_train(bare)
    assert 'nothing to score' in bare.logger.info.call_args[0][0]


def test_depth_targets(tiny_root, plugin):
    """Depth pixels land in the feature cells of the augmented image; the nearest one wins."""
    from mmdet3d.registry import DATASETS
    ds = DATASETS.build(dict(
        type='ShelfOccDataset', data_root=str(tiny_root), ann_file='infos/tiny_infos.pkl', train_on_gt=True,
        pipeline=[dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
                  dict(type='ShelfOccImageAug', final_dim=(32, 64), test_mode=True),
                  dict(type='LoadShelfOccDepth', depth_root='depth/sim', downsample=16),
                  dict(type='PackShelfOccInputs')]))
    d = ds[0]['data_samples'].gt_occ.gt_depth.numpy()
    assert d.shape == (2, 2, 4)
    # 48x80 image -> x0.8 -> 38x64, crop rows 6..38. Depth map 24x40: pixel (r, c) has its centre
    # at image ((c + .5) * 2, (r + .5) * 2) -> augmented (0.8 u, 38/48 v - 6).
    # the 5 m pixel (15, 30): u = 61 * 0.8 = 48.8 -> column 3; v = 31 * 38/48 - 6 = 18.5 -> row 1
    expect = np.full((2, 4), 10.0)
    expect[1, 3] = 5.0
    assert np.allclose(d[0], expect) and np.allclose(d[1], expect)


def test_depth_loss(plugin):
    from mmdet3d.structures import Det3DDataSample
    from mmengine.structures import BaseDataElement

    from shelfocc.mm.models import ShelfOccLSSViewTransform
    model = MagicMock()
    model.view_transform = ShelfOccLSSViewTransform(4, 2, depth_bins=(1.0, 5.0, 1.0))
    model.depth_loss_weight = 2.0
    from shelfocc.mm.models.shelfocc_net import ShelfOccNet
    probs = torch.softmax(torch.randn(1, 1, 4, 1, 2), dim=2)         # bins centred 1.5 .. 4.5
    ds = Det3DDataSample()
    ds.gt_occ = BaseDataElement(gt_depth=torch.tensor([[[3.2, 0.0]]]))  # bin 2; 0 = no target
    got = ShelfOccNet.depth_loss(model, probs, [ds])
    assert got.item() == pytest.approx(-2.0 * np.log(probs[0, 0, 2, 0, 0].item()), rel=1e-5)


def test_bev_vis_hook_class_list(plugin):
    """The panels' class list: the evaluated dataset's, else the preset a sample's metainfo sizes, else an
    anonymous list of that size (derived palette)."""
    from types import SimpleNamespace

    from shelfocc.core.classes import OCC3D_NUSCENES, OCC3D_WAYMO
    from shelfocc.mm.engine.hooks.bev_vis_hook import class_set_of
    assert class_set_of({}, None) is OCC3D_NUSCENES
    assert class_set_of({'num_classes': 16, 'free_index': 15}, MagicMock()) is OCC3D_WAYMO
    assert class_set_of({'num_classes': 16, 'free_index': 15}, SimpleNamespace(class_set=OCC3D_NUSCENES)) \
        is OCC3D_NUSCENES
    custom = class_set_of({'num_classes': 20, 'free_index': 0})
    assert custom.num_classes == 20 and custom.free == 0 and custom.names[0] == 'free'
