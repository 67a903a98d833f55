"""The README's commands in their order, as a new user runs them, on the tiny synthetic sequence:

1. ``tools/demo.py`` (what ``make demo`` runs) with its default ``--out-dir``;
2. ``tools/train.py`` for a few iterations with a child config that changes only the label root
   (``data_prefix.occ``) of a config inheriting the shipped tiny config, whose data root is what
   ``configs/_base_/datasets/shelfocc-synthetic.py`` names;
3. ``tools/test.py`` on the checkpoint.

Every command runs in a fresh working directory, so relative paths resolve as they do for a user
in a fresh clone (regression: make demo wrote its labels where no shipped config read them).
"""
import json
import os.path as osp
import pickle
import subprocess
import sys

import pytest

from tests._deps import require

require('mmdet3d')

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
TINY = osp.join(REPO, 'configs', 'shelfocc', 'lss-c2h_r18-tiny_1xb1-16e_shelfocc-synth_synth.py')
DATASET_BASE = osp.join(REPO, 'configs', '_base_', 'datasets', 'shelfocc-synthetic.py')

# Test-size settings for the tiny synthetic sequence (2 cameras, 120x200 images) and a small
# network; no label root and no data root: those stay the shipped config's.
SMALL = '''
_base_ = [{tiny!r}]
cameras = ['CAM_FRONT', 'CAM_BACK_LEFT']
train_pipeline = [dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
                  dict(type='ShelfOccImageAug', final_dim=(32, 64), resize_lim=(0.95, 1.05)),
                  dict(type='LoadShelfOccLabels', train_mask='mask_camera'),
                  dict(type='PackShelfOccInputs', keys=['img'])]
test_pipeline = [dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=2),
                 dict(type='ShelfOccImageAug', final_dim=(32, 64), test_mode=True),
                 dict(type='LoadShelfOccLabels', eval_mask='mask_camera'),
                 dict(type='PackShelfOccInputs', keys=['img'])]
train_dataloader = dict(dataset=dict(cameras=cameras, pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(cameras=cameras, pipeline=test_pipeline))
test_dataloader = val_dataloader
model = dict(img_backbone=dict(base_channels=8), img_neck=dict(in_channels=[32, 64], out_channels=16),
             view_transform=dict(in_channels=16, out_channels=8, bev_size=(50, 50)),
             bev_encoder=dict(in_channels=8, out_channels=16, mid_channels=(16, 16)),
             occ_head=dict(in_channels=16, mid_channels=16))
train_cfg = dict(max_epochs=1, val_interval=1)
param_scheduler = [dict(type='ConstantLR', factor=1.0, by_epoch=False, begin=0, end=1)]
default_hooks = dict(logger=dict(interval=1), checkpoint=dict(interval=1))
'''
# The README's retargeting: only the training label root changes (here: to the demo's naive labels,
# relative to the shipped data root work_dirs/demo/synthetic/).
CHILD = '''
_base_ = ['./small.py']
train_dataloader = dict(dataset=dict(data_prefix=dict(occ='../labels/naive/gts')))
'''


def _run(args, cwd, timeout=900):
    res = subprocess.run([sys.executable] + args, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f'{args[0]} failed ({res.returncode}):\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}'
    return res


def test_readme_sequence_demo_train_test(tmp_path):
    from mmengine.config import Config

    from shelfocc.core.metrics import occ3d_confusion, occ3d_scores
    from shelfocc.fileio import load_labels
    from shelfocc.fileio.paths import label_path
    cwd = tmp_path / 'clone'
    cwd.mkdir()
    # 1. make demo (tiny sequence, two variants): default --out-dir, as the Makefile runs it
    out = _run([osp.join(REPO, 'tools', 'demo.py'), '--synthetic-config',
                osp.join(REPO, 'configs', 'synthetic', 'tiny.py'), '--frames', '4',
                '--variants', 'full', 'naive', '--vis-frames', '1', '--no-results'], cwd).stdout
    assert 'labels the training configs read' in out
    # the shipped dataset config reads exactly what the demo wrote
    base = Config.fromfile(DATASET_BASE)
    ds = base.train_dataloader.dataset
    data_root = osp.join(cwd, ds.data_root)
    with open(osp.join(data_root, ds.ann_file), 'rb') as fh:
        train = pickle.load(fh)['data_list']
    assert len(train) == 3                        # frames 0, 1, 2 (frame 3 is val)
    for info in train:
        assert osp.isfile(label_path(osp.join(data_root, ds.data_prefix.occ), info['scene_name'], info['token']))
    val_ds = base.val_dataloader.dataset
    with open(osp.join(data_root, val_ds.ann_file), 'rb') as fh:
        val = pickle.load(fh)['data_list']
    assert len(val) == 1
    # 2. train with the child config that changes only the label root
    (cwd / 'small.py').write_text(SMALL.format(tiny=TINY))
    (cwd / 'child.py').write_text(CHILD)
    child = Config.fromfile(str(cwd / 'child.py'))
    small = Config.fromfile(str(cwd / 'small.py'))
    assert small.train_dataloader.dataset.data_prefix.occ == 'shelfocc/gts'    # the shipped root
    child.train_dataloader.dataset.data_prefix.occ = 'shelfocc/gts'
    assert child.to_dict() == small.to_dict()                  # nothing else differs
    train_out = _run([osp.join(REPO, 'tools', 'train.py'), 'child.py', '--work-dir', 'work_dirs/child'], cwd)
    work = cwd / 'work_dirs' / 'child'
    assert (work / 'epoch_1.pth').is_file()
    # the hooks followed the one knob: the label quality is that of the naive labels on the val frame
    q = json.loads((work / 'label_quality_val.json').read_text())
    naive = osp.join(data_root, '../labels/naive/gts')
    assert osp.normpath(q['label_root']) == osp.normpath(naive)
    v = val[0]
    gt = load_labels(label_path(osp.join(data_root, 'gts'), v['scene_name'], v['token']))
    lab = load_labels(label_path(naive, v['scene_name'], v['token']))
    expect = occ3d_scores(occ3d_confusion(gt['semantics'], lab['semantics'], gt['mask_camera']))
    assert q['scores']['miou_17'] == pytest.approx(expect['miou_17'])
    assert [p.name for p in work.glob('bev_vis/val_1/*.png')] == [f'003_{v["token"]}.png']  # frame 3
    # training progress reached the console (mmengine's logger writes to stdout/stderr)
    console = train_out.stdout + train_out.stderr
    assert 'Epoch(train)' in console and 'loss:' in console
    # 3. test the checkpoint
    _run([osp.join(REPO, 'tools', 'test.py'), 'child.py', 'work_dirs/child/epoch_1.pth',
          '--work-dir', 'work_dirs/child_test', '--out-dir', 'pred', '--json', 'metrics.json'], cwd)
    metrics = json.loads((cwd / 'metrics.json').read_text())
    assert 'occ/mIoU' in metrics and 'ray/RayIoU' in metrics
    preds = sorted((cwd / 'pred').glob('*/*/labels.npz'))
    assert [p.parent.name for p in preds] == [v['token']]
