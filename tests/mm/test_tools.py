"""tools/train.py (loss, checkpoints, --resume with torch>=2.6) and tools/test.py (--out-dir)."""
import json
import os.path as osp
import sys

import numpy as np
import pytest

from tests._deps import require

require('mmdet3d')

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
TINY = osp.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py')

CFG = '''
_base_ = [{tiny!r}]
data_root = {root!r}
cameras = ['CAM_FRONT', 'CAM_BACK']
pipe = [dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
        dict(type='ShelfOccImageAug', final_dim=(32, 64), test_mode=True),
        dict(type='LoadShelfOccLabels'), dict(type='PackShelfOccInputs', keys=['img'])]
train_dataloader = dict(dataset=dict(data_root=data_root, ann_file={ann!r},
                                     cameras=cameras, pipeline=pipe, sequence_file=None))
val_dataloader = dict(dataset=dict(data_root=data_root, ann_file={ann!r},
                                   cameras=cameras, pipeline=pipe, sequence_file=None))
test_dataloader = val_dataloader
model = dict(img_backbone=dict(base_channels=8), img_neck=dict(in_channels=[32, 64], out_channels=16),
             view_transform=dict(in_channels=16, out_channels=8, bev_size=(50, 50)),
             bev_encoder=dict(in_channels=8, out_channels=16, mid_channels=(16, 16)),
             occ_head=dict(in_channels=16, mid_channels=16),
             losses=dict(_delete_=True, ce=dict(type='ShelfOccCrossEntropyLoss')))
train_cfg = dict(max_epochs=1, val_interval={val_interval})
default_hooks = dict(logger=dict(interval=1), checkpoint=dict(interval=1, max_keep_ckpts=3))
'''
# the tiny config's hooks (BEV renders, label quality) are inherited unchanged: no label root restated

# A child config as a user writes it: only the training label root changes.
CHILD = '''
_base_ = [{base!r}]
train_dataloader = dict(dataset=dict(data_prefix=dict(occ={occ!r})))
'''


def _one_scene(tiny_root, tmp_path):
    import pickle
    infos = pickle.load(open(tiny_root / 'infos' / 'tiny_infos.pkl', 'rb'))
    infos['data_list'] = [d for d in infos['data_list'] if d['scene_name'] == 'scene-0000']
    ann = tmp_path / 'one_scene.pkl'
    pickle.dump(infos, open(ann, 'wb'))
    return ann


def _tool(name):
    sys.path.insert(0, osp.join(REPO, 'tools'))
    try:
        return __import__(name)
    finally:
        sys.path.pop(0)


def test_train_resume_test(tiny_root, tmp_path, plugin, capsys):
    import pickle

    import torch
    ann = _one_scene(tiny_root, tmp_path)
    cfg = tmp_path / 'cfg.py'
    cfg.write_text(CFG.format(tiny=TINY, root=str(tiny_root), ann=str(ann), val_interval=10))
    work = tmp_path / 'work'
    train = _tool('train')
    train.main([str(cfg), '--work-dir', str(work)])
    assert (work / 'epoch_1.pth').is_file() and (work / 'label_quality_val.json').is_file()
    q = json.loads((work / 'label_quality_val.json').read_text())
    # the fixture's pseudo-labels differ from GT only where x < 8 m on the ground (13 vs 11)
    assert 0.0 < q['scores']['miou_17'] < 1.0
    # torch >= 2.6: a plain weights_only load of an mmengine checkpoint fails, ours resumes
    if 'weights_only' in str(torch.load.__doc__):
        with pytest.raises(pickle.UnpicklingError):
            torch.load(work / 'epoch_1.pth', weights_only=True)
    train.main([str(cfg), '--work-dir', str(work), '--resume',
                '--cfg-options', 'train_cfg.max_epochs=2'])
    ck = torch.load(work / 'epoch_2.pth', weights_only=False, map_location='cpu')
    assert ck['meta']['epoch'] == 2 and ck['meta']['iter'] == 6         # 3 frames x 2 epochs
    test = _tool('test')
    out = tmp_path / 'pred'
    metrics = test.main([str(cfg), str(work / 'epoch_2.pth'), '--work-dir', str(tmp_path / 'tw'),
                         '--out-dir', str(out), '--json', str(tmp_path / 'm.json')])
    assert 'occ/mIoU' in metrics and 'ray/RayIoU' in metrics
    # every convention printed under its name (17, 15 with removal, 17 x 17/15; RayIoU 17 and 15)
    printed = capsys.readouterr().out
    for key in ('occ/mIoU_17', 'occ/mIoU_15', 'occ/mIoU_17_sum_over_15', 'occ/IoU', 'ray/RayIoU_17@1',
                'ray/RayIoU_17@2', 'ray/RayIoU_17@4', 'ray/RayIoU_17', 'ray/RayIoU_15'):
        line = [x for x in printed.splitlines() if x.endswith(f'[{key}]')]
        assert len(line) == 1 and f'{metrics[key]:.2f}' in line[0], key
    assert metrics['occ/mIoU_17_sum_over_15'] == pytest.approx(metrics['occ/mIoU_17'] * 17 / 15)
    from shelfocc.fileio import load_labels
    files = sorted(out.glob('*/*/labels.npz'))
    assert len(files) == 3
    pred = load_labels(str(files[0]))['semantics']
    assert pred.shape == (200, 200, 16) and pred.max() <= 17
    assert json.loads((tmp_path / 'm.json').read_text())['occ/mIoU'] == pytest.approx(metrics['occ/mIoU'])
    assert np.isfinite(metrics['occ/IoU'])


def test_child_config_changing_only_the_label_root_trains(tiny_root, tmp_path, plugin):
    """Retargeting is one knob: the dataset, the label-quality hook and the BEV renders all follow
    ``train_dataloader.dataset.data_prefix.occ`` (regression: the hooks kept the old root)."""
    import cv2

    from shelfocc.core.metrics import occ3d_confusion, occ3d_scores
    from shelfocc.fileio import load_labels, save_labels
    from shelfocc.vis import render_bev
    alt = tmp_path / 'alt_labels'                 # another label set, outside the data root
    tokens = [f'tok0{i}' for i in range(3)]
    hist = 0
    for tok in tokens:
        g = load_labels(str(tiny_root / 'gts' / 'scene-0000' / tok / 'labels.npz'))
        sem = g['semantics'].copy()
        sem[:, :30, 2] = 16                          # vegetation where GT has ground, y < -28 m
        save_labels(str(alt / 'scene-0000' / tok / 'labels.npz'), sem, g['mask_camera'], g['mask_lidar'])
        hist = hist + occ3d_confusion(g['semantics'], sem, g['mask_camera'])
    base = tmp_path / 'base.py'
    base.write_text(CFG.format(tiny=TINY, root=str(tiny_root), ann=str(_one_scene(tiny_root, tmp_path)),
                               val_interval=1))
    child = tmp_path / 'child.py'
    child.write_text(CHILD.format(base=str(base), occ=str(alt)))
    work = tmp_path / 'work'
    _tool('train').main([str(child), '--work-dir', str(work)])
    assert (work / 'epoch_1.pth').is_file()
    q = json.loads((work / 'label_quality_val.json').read_text())
    assert q['label_root'] == str(alt) and q['gt_root'] == osp.join(str(tiny_root), 'gts')
    assert q['scores']['miou_17'] == pytest.approx(occ3d_scores(hist)['miou_17'])
    # the validation renders show the child's labels in the middle panel
    figs = sorted(work.glob('bev_vis/val_1/*.png'))
    assert figs and figs[0].name == '000_tok00.png'            # frame index, then token
    fig = cv2.imread(str(figs[0]))
    lab = load_labels(str(alt / 'scene-0000' / 'tok00' / 'labels.npz'))['semantics']
    panel = render_bev(lab, scale=2)
    top = 2 * 24                                  # caption and panel titles
    np.testing.assert_array_equal(fig[top:top + 400, 404:804], panel)
