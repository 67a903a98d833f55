"""The mask a model trains with is the training label set's own (the engine's), never the GT's.

The GT's ``mask_camera`` is for evaluation only (docs: train with our own visibility mask, evaluate
with the dataset's). Checked on every shipped training config, statically (which transform sets the
loss's mask, which root the training dataset reads) and by building its training dataset on a fixture
whose pseudo-labels carry a mask of their own; and the guard of ``ShelfOccDataset`` that refuses a
training dataset reading the GT root unless ``train_on_gt=True`` says so.
"""
import glob
import logging
import os
import os.path as osp
import re

import numpy as np
import pytest

from tests._deps import require
from tests.mm.test_configs import _retarget

require('mmdet3d')

REPO = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
CONFIGS = sorted(glob.glob(osp.join(REPO, 'configs', 'shelfocc', '*.py')))
# LoadShelfOccLabels reads semantics and masks from the one file the dataset names; any option beyond
# these (a second root, a mask path) would be a way to mix in another set's mask.
LOADER_OPTIONS = {'type', 'train_mask', 'eval_mask', 'grid_shape', 'backend_args'}


@pytest.fixture(scope='module')
def mask_root(tiny_root, tmp_path_factory):
    """The tiny fixture with pseudo-labels whose mask_camera differs from the GT's in every frame.

    ``gts/`` (the GT, linked), ``shelfocc/gts/`` (the GT semantics with the complement of the GT's
    camera mask in the lower 8 layers as their own mask), images, depth and infos linked.
    """
    from shelfocc.fileio import load_labels, save_labels
    root = tmp_path_factory.mktemp('train_masks')
    for name in ('samples', 'infos', 'depth', 'gts'):
        os.symlink(tiny_root / name, root / name)
    for path in sorted((tiny_root / 'gts').glob('*/*/labels.npz')):
        gt = load_labels(str(path))
        own = np.zeros_like(gt['mask_camera'])
        own[:, :, :8] = 1 - gt['mask_camera'][:, :, :8]
        rel = path.relative_to(tiny_root / 'gts')
        save_labels(str(root / 'shelfocc' / 'gts' / rel), gt['semantics'], own, gt['mask_lidar'])
    return root


def _train_part(path):
    """The training-data field of an mmdet3d config name ``{algo}_{comp}_{NxbM-Ne}_{train}[_{test}]``:
    the field after the schedule."""
    fields = osp.basename(path)[:-3].split('_')
    sched = [i for i, f in enumerate(fields) if re.fullmatch(r'\d+xb\d+-\d+e', f)]
    assert len(sched) == 1 and sched[0] + 1 < len(fields), fields
    return fields[sched[0] + 1]


def _label_root(ds):
    return osp.normpath(osp.join(ds.get('data_root') or '', ds.data_prefix.get('occ', 'gts')))


def test_every_shipped_config_trains():
    from mmengine.config import Config
    assert CONFIGS
    for path in CONFIGS:
        assert 'train_dataloader' in Config.fromfile(path), path


@pytest.mark.parametrize('path', CONFIGS, ids=osp.basename)
def test_training_mask_is_the_label_sets_own(path):
    """Statically: the loss's mask comes from the training label file or the visibility transform, and
    only a config that says it trains on the GT (name and ``train_on_gt``) reads the evaluation root."""
    from mmengine.config import Config
    cfg = Config.fromfile(path)
    ds = cfg.train_dataloader.dataset
    pipe = ds.pipeline
    types = [t['type'] for t in pipe]
    assert types.count('LoadShelfOccLabels') == 1, types
    loader = pipe[types.index('LoadShelfOccLabels')]
    assert set(loader) <= LOADER_OPTIONS, sorted(set(loader) - LOADER_OPTIONS)
    setters = [t for t in pipe if t['type'] == 'LoadShelfOccLabels'
               or t['type'] == 'ShelfOccVisibilityMask' and t.get('set_train_mask', True)]
    last = setters[-1]
    if last['type'] == 'LoadShelfOccLabels':
        assert last.get('train_mask', 'mask_camera') == 'mask_camera', last
    eval_roots = {_label_root(cfg[s].dataset) for s in ('val_dataloader', 'test_dataloader') if s in cfg}
    reads_eval_root = _label_root(ds) in eval_roots
    if 'shelfocc' in _train_part(path):
        assert not reads_eval_root and 'shelfocc' in ds.data_prefix['occ']
    else:
        # the one GT-supervised reference: says so in its name and in the dataset
        assert _train_part(path) == 'occ3d-nus' and reads_eval_root
    if reads_eval_root:
        assert ds.get('train_on_gt') is True


@pytest.mark.parametrize('path', CONFIGS, ids=osp.basename)
def test_built_training_dataset_reads_its_own_mask(path, mask_root, plugin):
    """Built on the fixture: every frame's loss mask is its training label file's mask_camera; for the
    ShelfOcc configs that is the pseudo-labels' own mask, which differs from the GT's."""
    from mmdet3d.registry import DATASETS
    from mmengine.config import Config

    from shelfocc.fileio import load_labels
    cfg = Config.fromfile(path)
    ds_cfg = cfg.train_dataloader.dataset
    _retarget(ds_cfg, mask_root)
    ds = DATASETS.build(ds_cfg)
    assert not ds.test_mode
    on_gt = 'shelfocc' not in _train_part(path)
    for i in range(len(ds)):
        info = ds.get_data_info(i)
        item = ds[i]
        mask = item['data_samples'].gt_occ.mask_train.numpy()
        own = load_labels(info['label_path'])['mask_camera'].astype(bool)
        gt = load_labels(str(mask_root / 'gts' / info['scene_name'] / info['token'] / 'labels.npz'))
        np.testing.assert_array_equal(mask, own)
        assert np.array_equal(mask, gt['mask_camera'].astype(bool)) == on_gt


def _dataset(root, **kw):
    from mmdet3d.registry import DATASETS
    cfg = dict(type='ShelfOccDataset', data_root=str(root), ann_file='infos/tiny_infos.pkl', cameras=['CAM_FRONT'],
               pipeline=[dict(type='LoadShelfOccLabels'), dict(type='PackShelfOccInputs', keys=[])])
    cfg.update(kw)
    return DATASETS.build(cfg)


def test_training_on_the_gt_root_is_refused(mask_root, plugin):
    from shelfocc.fileio import InputError
    # data_prefix.occ left at its default 'gts' (the GT the infos' occ_path names), and named explicitly
    for kw in ({}, dict(data_prefix=dict(occ='gts')), dict(data_prefix=dict(occ=str(mask_root / 'gts')))):
        with pytest.raises(InputError, match="mask_camera is for evaluation only.*train_on_gt=True"):
            _dataset(mask_root, **kw)
    # the same folder under another name (a symbolic link) is still the GT
    os.symlink(mask_root / 'gts', mask_root / 'gts_alias')
    with pytest.raises(InputError, match='are the GT'):
        _dataset(mask_root, data_prefix=dict(occ='gts_alias'))
    # occ_path written BEVDet-style relative to the working directory ('./data/nuscenes/gts/...')
    import pickle
    infos = pickle.load(open(mask_root / 'infos' / 'tiny_infos.pkl', 'rb'))
    rel = osp.relpath(mask_root / 'gts', os.getcwd())
    for d in infos['data_list']:
        d['occ_path'] = './' + osp.join(rel, d['scene_name'], d['token'])
    bevdet = mask_root / 'bevdet_infos.pkl'
    pickle.dump(infos, open(bevdet, 'wb'))
    with pytest.raises(InputError, match='are the GT'):
        _dataset(mask_root, ann_file=str(bevdet), data_prefix=dict(occ='gts'))


def test_training_on_the_gt_needs_the_opt_in_and_warns(mask_root, plugin):
    from mmengine.logging import MMLogger
    logger = MMLogger.get_current_instance()
    seen = []
    handler = logging.Handler()
    handler.emit = lambda rec: seen.append((rec.levelno, rec.getMessage()))
    logger.addHandler(handler)
    try:
        _dataset(mask_root, train_on_gt=True)
        _dataset(mask_root, data_prefix=dict(occ='shelfocc/gts'), train_on_gt=True)
    finally:
        logger.removeHandler(handler)
    warned = [m for lvl, m in seen if lvl == logging.WARNING and 'TRAINING ON THE GT' in m]
    assert len(warned) == 1 and str(mask_root / 'gts') in warned[0]     # the pseudo-label set: no warning


def test_evaluation_and_label_sets_are_not_affected(mask_root, plugin):
    # validation and testing read the GT (that is what it is for)
    ds = _dataset(mask_root, test_mode=True)
    assert ds.get_data_info(0)['label_path'].startswith(str(mask_root / 'gts'))
    # training on a label set reads that set's own mask
    ds = _dataset(mask_root, data_prefix=dict(occ='shelfocc/gts'))
    info = ds.get_data_info(0)
    from shelfocc.fileio import load_labels
    own = load_labels(info['label_path'])['mask_camera'].astype(bool)
    np.testing.assert_array_equal(ds[0]['data_samples'].gt_occ.mask_train.numpy(), own)


def test_the_dataset_base_config_alone_does_not_train_on_the_gt(mask_root, plugin):
    """``_base_/datasets/occ3d-nus.py`` trains on ``gts``: used without a retarget (or the explicit
    opt-in of the GT reference config) its training dataset is refused, not silently built."""
    from mmdet3d.registry import DATASETS
    from mmengine.config import Config

    from shelfocc.fileio import InputError
    cfg = Config.fromfile(osp.join(REPO, 'configs', '_base_', 'datasets', 'occ3d-nus.py'))
    ds_cfg = cfg.train_dataloader.dataset
    _retarget(ds_cfg, mask_root)
    with pytest.raises(InputError, match='are the GT'):
        DATASETS.build(ds_cfg)
